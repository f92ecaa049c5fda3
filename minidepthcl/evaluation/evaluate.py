"""The CUDE depth evaluation: per-image median scaling, the task's GT range, mean over the test set."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch
import torch.nn.functional as F

from minidepthcl.data.tasks import TaskSource
from minidepthcl.errors import ConfigError, DataError
from minidepthcl.models import DepthPoseModel
from minidepthcl.ops import camera, metrics


@contextmanager
def eval_mode(model: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """``model`` in eval mode inside the block, its previous mode restored on the way out, error or not
    (an evaluation that raises halfway must not leave a training model with frozen BatchNorm)."""
    was_training = model.training
    model.eval()
    try:
        yield model
    finally:
        model.train(was_training)


@torch.no_grad()
def predict_depth(
    model: DepthPoseModel, images: torch.Tensor, min_depth: float = 0.1, max_depth: float = 100.0
) -> torch.Tensor:
    """Depth ``(B, 1, H, W)`` of the finest decoder scale for images ``(B, 3, H, W)`` in [0, 1]."""
    disp = model.forward_depth(images)[0]
    if disp.shape[-2:] != images.shape[-2:]:
        disp = F.interpolate(disp, size=images.shape[-2:], mode="bilinear", align_corners=False)
    return camera.disp_to_depth(disp, min_depth, max_depth)[1]


@torch.no_grad()
def predict_test_set(
    model: DepthPoseModel,
    task: TaskSource,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
    indices: np.ndarray | None = None,
) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
    """``(gt, pred)`` batches of test images ``indices`` (default: all), both ``(B, 1, H, W)`` on ``device``:
    the GT depth and the model's depth resized to the GT resolution. The model is in eval mode while the
    batches are drawn, then restored."""
    indices = np.arange(len(task)) if indices is None else np.asarray(indices)
    with eval_mode(model):
        for start in range(0, len(indices), batch_size):
            batch = task.batch(indices[start : start + batch_size])
            if "depth" not in batch:
                raise DataError(f"task: {task.name} has no ground-truth depth (a test split is needed)")
            images = batch["frames"][:, 1].to(device).float().div_(255.0)
            pred = predict_depth(model, images, min_depth, max_depth)
            gt = batch["depth"].to(device)
            if pred.shape[-2:] != gt.shape[-2:]:
                pred = F.interpolate(pred, size=gt.shape[-2:], mode="bilinear", align_corners=False)
            yield gt, pred


def per_image_errors(
    model: DepthPoseModel,
    task: TaskSource,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
    indices: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The 7 depth metrics of every test image (``indices``: a subset, e.g. one rank's shard).

    Predictions (:func:`predict_test_set`) are median-scaled per image and clamped to the task's range
    ``task.eval`` (docs/design.md, "The CUDE protocol and metrics").
    """
    per_image: dict[str, list[np.ndarray]] = {name: [np.zeros(0)] for name in metrics.METRIC_NAMES}
    done = 0
    for gt, pred in predict_test_set(model, task, device, batch_size, min_depth, max_depth, indices):
        try:
            errors = metrics.depth_errors(
                gt.double(), pred.double(), task.eval.min_depth, task.eval.max_depth, crop=task.eval.crop
            )
        except ValueError as exc:
            if not str(exc).startswith("gt: "):
                raise
            # a GT image with no valid pixel (e.g. a real dataset's empty lidar frame) is the data's fault
            raise DataError(
                f"data: task {task.name!r}, test images {done}-{done + len(gt) - 1} of the split: {exc}"
            ) from None
        done += len(gt)
        for name in metrics.METRIC_NAMES:
            per_image[name].append(errors[name].cpu().numpy())
    return {name: np.concatenate(v) for name, v in per_image.items()}


def evaluate_task(
    model: DepthPoseModel,
    task: TaskSource,
    device: torch.device | str = "cpu",
    batch_size: int = 16,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
) -> dict[str, float]:
    """Mean of the 7 depth metrics over a test set (:func:`per_image_errors`)."""
    errors = per_image_errors(model, task, device, batch_size, min_depth, max_depth)
    return {name: float(v.mean()) for name, v in errors.items()}


def evaluate_tasks(
    model: DepthPoseModel,
    tasks: list[TaskSource],
    device: torch.device | str = "cpu",
    batch_size: int = 16,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
) -> list[dict[str, float]]:
    """:func:`evaluate_task` on every test set: one row of the task-wise matrices A."""
    return [evaluate_task(model, t, device, batch_size, min_depth, max_depth) for t in tasks]


def quantile_bins(values: np.ndarray, bins: int) -> tuple[np.ndarray, np.ndarray]:
    """Equal-count bins of 1D ``values`` (e.g. the GT depth of pooled pixels): the ``bins + 1`` edges (the
    quantiles) and each value's bin in ``0 .. bins - 1`` (the maximum goes in the last bin)."""
    if not isinstance(bins, int) or bins < 1:
        raise ConfigError(f"bins: expected an integer >= 1, got {bins!r}")
    values = np.asarray(values)
    edges = np.quantile(values, np.linspace(0, 1, bins + 1))
    return edges, np.clip(np.searchsorted(edges, values, side="right") - 1, 0, bins - 1)


def bin_means(edges: np.ndarray, which: np.ndarray, columns: dict[str, np.ndarray]) -> list[dict[str, float]]:
    """One row per bin of :func:`quantile_bins` of the GT depth: its edges ``gt_from`` / ``gt_to``, its share
    of the pixels (``pixels``) and the mean of every column over them (NaN for a bin that ties left empty)."""
    rows = []
    for k in range(len(edges) - 1):
        inside = which == k
        row = {"gt_from": float(edges[k]), "gt_to": float(edges[k + 1]), "pixels": float(inside.mean())}
        for name, col in columns.items():
            row[name] = float(np.asarray(col)[inside].mean()) if inside.any() else float("nan")
        rows.append(row)
    return rows


@torch.no_grad()
def predict_poses(
    model: DepthPoseModel, task: TaskSource, device: str = "cpu", batch_size: int = 16
) -> tuple[torch.Tensor, torch.Tensor]:
    """The pose network's ``T_{s<-t}`` and the ground truth for every triplet of ``task`` (eval mode).

    Returns:
        ``(predicted, gt)``, both ``(N, S, 4, 4)`` float64 on the CPU, sources in the order (t-1, t+1).

    Raises:
        DataError: the task has no ground-truth poses.
    """
    predicted, gt = [], []
    with eval_mode(model):
        for start in range(0, len(task), batch_size):
            b = task.batch(np.arange(start, min(start + batch_size, len(task))))
            if "gt_T" not in b:
                raise DataError(f"data: task {task.name!r} has no ground-truth poses")
            frames = b["frames"].to(device).float() / 255
            predicted.append(model.forward_pose(frames[:, 1], frames[:, [0, 2]]).T.double().cpu())
            gt.append(b["gt_T"].double())
    return torch.cat(predicted), torch.cat(gt)


def pose_errors(predicted: torch.Tensor, gt: torch.Tensor, min_motion: float = 1e-3) -> dict[str, np.ndarray]:
    """Per-pair errors of relative poses ``(..., 4, 4)`` (flattened to ``(P,)``), the GT's convention.

    Returns:
        ``moving``: the pairs whose GT translation is at least ``min_motion`` (the translation figures are
        only meaningful there); ``cos``: cosine between predicted and GT translation; ``gt_over_pred``:
        ``|t_gt| / |t_pred|`` (the scale the networks chose); ``rot_deg``: geodesic angle of
        ``R_pred^T R_gt`` in degrees; ``t_pred``, ``t_gt``: the translations ``(P, 3)``.
    """
    p, g = predicted.reshape(-1, 4, 4).double(), gt.reshape(-1, 4, 4).double()
    tp, tg = p[:, :3, 3], g[:, :3, 3]
    R = p[:, :3, :3].transpose(1, 2) @ g[:, :3, :3]
    angle = torch.arccos(((R.diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1))
    return {
        "moving": (tg.norm(dim=1) >= min_motion).numpy(),
        "cos": F.cosine_similarity(tp, tg, dim=1).numpy(),
        "gt_over_pred": (tg.norm(dim=1) / tp.norm(dim=1).clamp(min=1e-9)).numpy(),
        "rot_deg": torch.rad2deg(angle).numpy(),
        "t_pred": tp.numpy(),
        "t_gt": tg.numpy(),
    }
