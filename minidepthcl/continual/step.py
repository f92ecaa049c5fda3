"""One training step's losses: ``L_total = L_depth(X_B u X_M) + beta L_STC(X_M)`` (eq. total_general_loss).

This is the whole method in one function (:func:`compute_losses`); the trainer only decides which rows exist
(stream and memory), when STC is on (warm-up) and what happens after the backward pass (optimiser, EMA,
reservoir). The ground-truth diagnostics are objectives of their own that the trainer may select instead
(``continual/oracle.py``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from minidepthcl.config import RunConfig
from minidepthcl.data.augment import color_jitter, flip_batch, flip_images, flip_intrinsics, flip_pose
from minidepthcl.models import DepthPoseModel
from minidepthcl.ops import objective


@dataclass(frozen=True)
class LossSettings:
    """The loss hyper-parameters of a run (``TrainConfig`` and ``MethodConfig`` fields)."""

    rho: float = 0.85
    smoothness_weight: float = 1e-3
    min_depth: float = 0.1
    max_depth: float = 100.0
    padding: str = "zeros"
    automask: bool = True
    depth_scale: float = 0.0
    beta: float = 0.0
    stc_crop: bool = True
    context_bn: str = "eval"  # MethodConfig.context_bn
    stc_pass: str = "shared"  # MethodConfig.stc_pass

    @classmethod
    def of(cls, cfg: RunConfig) -> LossSettings:
        """The settings of a run's configuration."""
        m, t = cfg.method, cfg.train
        return cls(
            rho=t.rho,
            smoothness_weight=t.smoothness_weight,
            min_depth=t.min_depth,
            max_depth=t.max_depth,
            padding=t.padding,
            automask=t.automask,
            depth_scale=t.depth_scale,
            beta=m.beta,
            stc_crop=m.stc_crop,
            context_bn=m.context_bn,
            stc_pass=m.stc_pass,
        )


@dataclass
class StepInputs:
    """A batch ready for the networks and the losses.

    Attributes:
        net_frames: ``(N, 3, 3, H, W)`` float, colour-jittered: what the networks see.
        loss_frames: ``(N, 3, 3, H, W)`` float, un-jittered: what the losses compare.
        K: ``(N, 3, 3)`` intrinsics (flipped with the frames).
        n_memory: the last ``n_memory`` rows are the memory batch X_M.
        gt_T: ``(N, 2, 4, 4)`` ground-truth ``T_{s<-t}`` (flipped with the frames), or None: only read by
            the ``diagnostics.oracle_pose`` objective (``continual/oracle.py``).
        gt_depth: ``(N, 1, H, W)`` ground-truth depth of the targets (flipped), or None: only read by the
            ``diagnostics.oracle_depth`` objective.
        flips: ``(N,)`` bool, the rows that were mirrored (all False without ``flip``), or None.
        raw_K: ``(N, 3, 3)`` the intrinsics before the flip, or None (the memory-only STC pass flips anew).
    """

    net_frames: torch.Tensor
    loss_frames: torch.Tensor
    K: torch.Tensor
    n_memory: int
    gt_T: torch.Tensor | None = None
    gt_depth: torch.Tensor | None = None
    flips: np.ndarray | None = None
    raw_K: torch.Tensor | None = None


def prepare_inputs(
    stream: dict[str, torch.Tensor],
    memory: dict[str, torch.Tensor] | None,
    rng: np.random.Generator,
    jitter: bool,
    flip: bool,
    device: torch.device | str = "cpu",
    with_poses: bool = False,
    with_depth: bool = False,
) -> StepInputs:
    """Concatenate X_B and X_M, move to ``device``, augment (flip all frames, jitter the network inputs).

    With ``with_poses`` / ``with_depth`` (the ``diagnostics.oracle_*`` objectives) the stream's
    ground-truth poses (``gt_T``) / target depth (``depth``) come along, flipped with the frames, where the
    stream has them and there is no memory batch (the buffer keeps neither); otherwise they are None.
    """
    parts = [stream] if memory is None else [stream, memory]
    frames, K = torch.cat([p["frames"] for p in parts]), torch.cat([p["K"] for p in parts])
    if torch.device(device).type == "cuda":  # pinned host memory: the copies below run asynchronously
        frames, K = frames.pin_memory(), K.pin_memory()
    frames = frames.to(device, non_blocking=True)
    K = K.to(device, non_blocking=True).float()
    frames = frames.float().div_(255.0)
    n = frames.shape[0]
    # Draw flips and jitter factors unconditionally so the random stream does not depend on the switches.
    flips = rng.random(n) < 0.5
    gt_T = stream.get("gt_T") if with_poses and memory is None else None
    gt_depth = stream.get("depth") if with_depth and memory is None else None
    gt_T = None if gt_T is None else gt_T.to(device).float()
    gt_depth = None if gt_depth is None else gt_depth.to(device).float()
    raw_K = K
    if flip:
        frames, K = flip_batch(frames, K, flips)
        gt_T = None if gt_T is None else flip_pose(gt_T, flips)
        gt_depth = None if gt_depth is None else flip_images(gt_depth, flips)
    net_frames = color_jitter(frames, rng) if jitter else frames
    n_memory = 0 if memory is None else int(memory["frames"].shape[0])
    applied = flips if flip else np.zeros(n, bool)
    return StepInputs(net_frames, frames, K, n_memory, gt_T, gt_depth, applied, raw_K)


def predict(model: Callable[..., Any], frames: torch.Tensor, K: torch.Tensor, autocast: torch.dtype | None):
    """Depth for the target (frame index 1) and ``T_{s<-t}`` for the sources (0, 2); learned K if enabled.

    ``model`` is a :class:`DepthPoseModel`, its DistributedDataParallel wrapper (hence the call of
    ``forward``) or anything called as they are (the ground-truth pose of ``continual/oracle.py``). With
    ``autocast`` the networks run in that precision; the losses always see float32.
    """
    target, sources = frames[:, 1], frames[:, [0, 2]]
    with torch.autocast(frames.device.type, dtype=autocast or torch.float32, enabled=autocast is not None):
        disps, pose = model(target, sources)
    disps, T = [d.float() for d in disps], pose.T.float()
    return disps, T, (K if pose.K is None else pose.K.float())


@contextmanager
def _mode(model: nn.Module, train: bool) -> Iterator[nn.Module]:
    """``model`` in train (``True``) or eval mode inside the block, its previous mode restored after."""
    was_training = model.training
    model.train(train)
    try:
        yield model
    finally:
        model.train(was_training)


def _synthesized(disps, T, K, sources: torch.Tensor, settings: LossSettings) -> torch.Tensor:
    """A model's synthesised targets ``(n_scales, B, S, 3, H, W)``, made as :func:`objective.depth_loss` makes
    the working model's (one code path: ``warp_depths`` then ``synthesize_targets``)."""
    H, W = sources.shape[-2:]
    _, depths = objective.warp_depths(
        disps, H, W, settings.min_depth, settings.max_depth, settings.depth_scale
    )
    return objective.synthesize_targets(sources, depths, K, T, padding=settings.padding)


def memory_rows(
    inputs: StepInputs, flips: np.ndarray | None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The memory rows ``(net_frames, loss_frames, K)``, mirrored by ``flips`` ``(M,)`` instead of the flips
    of the combined pass (None: as they were). Mirroring the jittered frames again is the jitter of the same
    sample (one set of factors per sample, spatially uniform)."""
    m = inputs.n_memory
    net, loss, K = inputs.net_frames[-m:], inputs.loss_frames[-m:], inputs.K[-m:]
    if flips is None:
        return net, loss, K
    again = np.asarray(flips, bool) ^ inputs.flips[-m:]  # mirroring twice is the identity, exactly
    return (
        flip_images(net, again),
        flip_images(loss, again),
        flip_intrinsics(inputs.raw_K[-m:], flips, net.shape[-1]),
    )


def memory_flips(
    settings: LossSettings, n_memory: int, flip: bool, rng: np.random.Generator
) -> np.ndarray | None:
    """The memory-only STC pass's own mirroring of X_M ``(n_memory,)`` bool (``stc_pass = "memory"``, the
    authors' flip; all False without ``data.flip``), drawn from ``rng`` only then; None where that pass does
    not run (no memory rows, the shared pass, or no STC)."""
    if n_memory == 0 or settings.stc_pass != "memory" or settings.beta <= 0:
        return None
    return (rng.random(n_memory) < 0.5) if flip else np.zeros(n_memory, bool)


def compute_losses(
    working: Callable[..., Any],
    context: DepthPoseModel | None,
    inputs: StepInputs,
    settings: LossSettings,
    use_stc: bool,
    rng: np.random.Generator | None,
    autocast: torch.dtype | None = None,
    memory_flips: np.ndarray | None = None,
) -> dict[str, torch.Tensor]:
    """``L_total = L_depth(X_B u X_M) + beta L_STC(X_M)`` (eq. total_general_loss): forward the working model
    (and the context model on X_M when STC is on) and build the losses.

    Two options follow the authors' code (``MethodConfig.context_bn`` / ``stc_pass``, docs/errata.md 27, 29):

    * ``settings.context_bn == "train"``: the context model runs in train mode (the memory batch's own
      BatchNorm statistics; its running statistics updated by this pass) on every memory batch, STC on or
      not (its statistics come only from these passes);
    * ``settings.stc_pass == "memory"`` (with ``beta > 0``): the working model runs a second time on the
      memory rows alone, mirrored by ``memory_flips``, and the STC compares these targets; on every memory
      batch, in the STC warm-up without gradient (it then only updates BatchNorm statistics).

    Args:
        working: the working model WM (train mode, gradients on), possibly wrapped in DDP.
        context: the context model CM; only used when ``use_stc`` (or with ``context_bn == "train"``).
        inputs: the prepared batch.
        settings: loss hyper-parameters.
        use_stc: apply ``beta L_STC(X_M)`` this step (after warm-up, with a memory batch, beta > 0).
        rng: generator of Algorithm 1's crop windows.
        autocast: run the networks in this reduced precision (``torch.bfloat16`` / ``torch.float16``).
        memory_flips: ``(M,)`` bool, the mirroring of the memory-only pass (None: that of the combined pass).

    Returns:
        dict with ``total`` (to backpropagate), ``depth`` (L_depth = L_Task), ``stc``, ``photometric``,
        ``smoothness`` (scalars).
    """
    frames, loss_frames = inputs.net_frames, inputs.loss_frames
    disps, T, K = predict(working, frames, inputs.K, autocast)
    out = objective.depth_loss(
        loss_frames[:, 1],
        loss_frames[:, [0, 2]],
        disps,
        K,
        T,
        rho=settings.rho,
        smoothness_weight=settings.smoothness_weight,
        min_depth=settings.min_depth,
        max_depth=settings.max_depth,
        padding=settings.padding,
        automask=settings.automask,
        depth_scale=settings.depth_scale,
    )
    task = out["loss"]
    stc = torch.zeros((), device=task.device, dtype=task.dtype)
    m = inputs.n_memory
    stc_on = use_stc and m > 0 and context is not None and settings.beta > 0
    memory_pass = settings.stc_pass == "memory" and m > 0 and context is not None and settings.beta > 0
    context_pass = context is not None and m > 0 and (stc_on or settings.context_bn == "train")
    net_m, loss_m, K_m = memory_rows(inputs, memory_flips if memory_pass else None)
    if memory_pass:
        with torch.set_grad_enabled(stc_on and torch.is_grad_enabled()):
            wm_disps, wm_T, wm_K = predict(working, net_m, K_m, autocast)
            synth_working = (
                _synthesized(wm_disps, wm_T, wm_K, loss_m[:, [0, 2]], settings) if stc_on else None
            )
    else:
        synth_working = out["warped"][:, -m:] if stc_on else None  # the combined pass's memory rows, reused
    if context_pass:
        with torch.no_grad(), _mode(context, settings.context_bn == "train"):
            cm_disps, cm_T, cm_K = predict(context, net_m, K_m, autocast)
            # the context model's targets are made as the working model's: one code path
            synth_context = (
                _synthesized(cm_disps, cm_T, cm_K, loss_m[:, [0, 2]], settings) if stc_on else None
            )
    if stc_on:
        order = (2, 0, 1, 3, 4, 5)  # (n_scales, M, S, C, H, W) -> Algorithm 1's (n_s, n_scales, M, C, H, W)
        stc = objective.stc_loss_in_windows(
            synth_context.permute(order), synth_working.permute(order), rng, settings.stc_crop, settings.rho
        )
    total = objective.total_loss(task, stc, settings.beta) if use_stc else task
    return {
        "total": total,
        "depth": task.detach(),
        "stc": stc.detach(),
        "photometric": torch.as_tensor(out["photometric"]).detach(),
        "smoothness": torch.as_tensor(out["smoothness"]).detach(),
    }
