"""Does the self-supervised loss prefer the true depth, and how far from it did a trained run stop?

For one synthetic task of a run directory (``minidepthcl train`` / ``reproduce`` output), on its training
split by default (where the run was fit), this evaluates the run's photometric term: the per-pixel minimum
reprojection error over (t-1, t+1) with automasking (Supplementary, eq. photometric_loss and the automask), at
the input resolution, with the run's rho, padding and depth range, no smoothness. With the **ground-truth
pose** it is evaluated under

* **the GT depth**, and the GT depth with its log range scaled about each image's median by an exponent ``e``
  (``median * (gt / median)^e``: 0 is a constant depth, < 1 a compressed map, 1 the truth);
* **the run's prediction**, scaled per image to the GT median (the CUDE metric's scaling), and the straight
  path from it to the truth in log depth (``pred^(1 - l) gt^l``): a loss falling monotonically along the
  path means the truth is downhill of the prediction, not behind a barrier;
* and by GT-depth quantile: the loss under the truth and under the prediction, and the prediction's mean
  ``log(pred / gt)``.

With it come the run's own abs_rel on the same images (the CUDE metric), and the loss the run actually
reached: its own depth with its own pose (eval mode), the objective it was minimising (with
``train.depth_scale > 0`` the depth the warp of training used: each map scale-normalised to harmonic mean
``depth_scale``, since its pose network's translation is in those units). If that is well above
the loss under the truth, the network did not find the minimum the loss has; if the truth were not the
minimum, the loss itself would be at fault. Every mean is over the pixels with a GT depth (street domains:
the sky beyond the 80 m of GT is left out, as the metrics leave it).

    python benchmarks/loss_alignment.py runs/nyuv2 --task nyuv2

Writes ``alignment.json`` and ``alignment.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic, synthetic_task_of_run
from minidepthcl.errors import ConfigError
from minidepthcl.evaluation.evaluate import bin_means, eval_mode, quantile_bins
from minidepthcl.experiment import Run
from minidepthcl.models import DepthPoseModel
from minidepthcl.ops import metrics, objective, photometric

EXPONENTS = (0.0, 0.5, 0.7, 0.85, 1.0, 1.15, 1.3)
PATH = (0.0, 0.25, 0.5, 0.75, 1.0)


def photometric_maps(
    frames: torch.Tensor,
    K: torch.Tensor,
    T: torch.Tensor,
    depth: torch.Tensor,
    rho: float = 0.85,
    padding: str = "zeros",
    automask: bool = True,
    chunk: int = 32,
) -> torch.Tensor:
    """The photometric term's per-pixel loss ``(N, H, W)`` (float64) of warping with ``depth`` and ``T``:
    :func:`~minidepthcl.ops.objective.synthesize_targets` and
    :func:`~minidepthcl.ops.photometric.min_reprojection`, what ``depth_loss`` computes at each scale.

    Args:
        frames: ``(N, 3, 3, H, W)`` float in [0, 1], (t-1, t, t+1).
        K: ``(N, 3, 3)`` intrinsics; T: ``(N, 2, 4, 4)`` ``T_{s<-t}`` for (t-1, t+1).
        depth: ``(N, 1, H, W)`` depth in metres, > 0.
    """
    out = []
    for s in range(0, len(frames), chunk):
        f = frames[s : s + chunk].float()
        target, sources = f[:, 1], f[:, [0, 2]]
        d = depth[s : s + chunk].float()[None]  # one "scale"
        warped = objective.synthesize_targets(
            sources, d, K[s : s + chunk].float(), T[s : s + chunk].float(), padding
        )
        loss_map, _ = photometric.min_reprojection(target, warped[0], sources if automask else None, rho)
        out.append(loss_map[:, 0].double())
    return torch.cat(out)


def _per_image_median(x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """The median of every image's valid pixels, ``(N, 1, 1, 1)``."""
    return torch.stack([x[i][valid[i]].median() for i in range(len(x))])[:, None, None, None]


def alignment(
    frames: torch.Tensor,
    K: torch.Tensor,
    gt_T: torch.Tensor,
    gt: torch.Tensor,
    pred: torch.Tensor | None = None,
    pred_T: torch.Tensor | None = None,
    pred_warp: torch.Tensor | None = None,
    exponents: Sequence[float] = EXPONENTS,
    path: Sequence[float] = PATH,
    bins: int = 5,
    valid: torch.Tensor | None = None,
    **loss: Any,
) -> dict[str, Any]:
    """The report of the module docstring for one task's triplets.

    Every loss and ratio is a mean over the ``valid`` pixels; the others (e.g. sky beyond the GT range) are
    still warped with the depth ``gt`` gives them but do not count.

    Args:
        frames, K: as for :func:`photometric_maps`; gt_T: ``(N, 2, 4, 4)`` ground-truth ``T_{s<-t}``.
        gt: ``(N, 1, H, W)`` GT depth, > 0 everywhere (invalid pixels filled, clamped to the depth range).
        pred: ``(N, 1, H, W)`` the run's depth, or None (then only the GT rows).
        pred_T: ``(N, 2, 4, 4)`` the run's own pose, or None.
        pred_warp: ``(N, 1, H, W)`` the depth the run's own pose goes with (its scale-normalised depth when
            it trained with ``depth_scale > 0``); None: ``pred``.
        exponents, path: the GT log-range exponents and the prediction-to-GT path steps.
        bins: GT-depth quantile bins (of the valid pixels).
        valid: ``(N, 1, H, W)`` bool, the pixels with a GT depth; None: all.
        loss: ``rho``, ``padding``, ``automask`` of :func:`photometric_maps`.
    """
    gt = gt.double()
    valid = torch.ones_like(gt, dtype=torch.bool) if valid is None else valid.bool()
    if not bool((gt > 0).all()):
        raise ConfigError("gt: expected depth > 0 everywhere (clamp it to the depth range first)")
    if not bool(valid.flatten(1).any(1).all()):
        raise ConfigError("valid: expected at least one valid pixel in every image")
    v = valid[:, 0]
    edges, which = quantile_bins(gt[:, 0][v].numpy(), bins)

    def mean_loss(T: torch.Tensor, depth: torch.Tensor) -> float:
        return float(photometric_maps(frames, K, T, depth, **loss)[v].mean())

    median = _per_image_median(gt, valid)
    gt_maps = photometric_maps(frames, K, gt_T, gt, **loss)
    report: dict[str, Any] = {
        "images": len(gt),
        "valid_pixels": float(valid.double().mean()),
        "gt_loss": float(gt_maps[v].mean()),
        "gt_exponent": [
            {"exponent": float(e), "loss": mean_loss(gt_T, median * (gt / median) ** e)} for e in exponents
        ],
    }
    if pred is None:
        return report
    pred = pred.double()
    scaled = pred * median / _per_image_median(pred, valid)
    report["pred_path"] = [
        {"step": float(step), "loss": mean_loss(gt_T, scaled ** (1 - step) * gt**step)} for step in path
    ]
    pred_maps = photometric_maps(frames, K, gt_T, scaled, **loss)
    report["pred_loss"] = float(pred_maps[v].mean())
    if pred_T is not None:
        report["own_pose_loss"] = mean_loss(pred_T, pred if pred_warp is None else pred_warp.double())
    columns = {"gt_loss": gt_maps, "pred_loss": pred_maps, "log_ratio": (scaled / gt)[:, 0].log()}
    report["by_depth"] = bin_means(edges, which, {k: c[v].numpy() for k, c in columns.items()})
    return report


def run_alignment(
    model: DepthPoseModel,
    task: Any,
    loss: dict[str, Any],
    depth_range: tuple[float, float] = (0.1, 100.0),
    batch_size: int = 32,
    depth_scale: float = 0.0,
    **kw: Any,
) -> dict[str, Any]:
    """:func:`alignment` of ``model`` on every triplet of ``task`` (a synthetic task with depth and poses).

    ``loss`` holds :func:`photometric_maps`' settings; ``depth_range`` is the model's ``disp_to_depth``
    range, ``depth_scale`` the run's ``train.depth_scale`` (the own-pose loss warps with the depth
    ``objective.warp_depths`` gives, as training did). The GT's invalid pixels (0: sky beyond the GT range,
    ...) are left out of every mean and warped as far as the range allows; the GT is clamped to the range, the
    depths a prediction can take.
    """
    b = task.batch(np.arange(len(task)))
    if "depth" not in b or "gt_T" not in b:
        raise ConfigError(f"task: {task.name} needs ground-truth depth and poses (synthetic data)")
    frames = b["frames"].float().div_(255.0)
    H, W = frames.shape[-2:]
    preds, warps, poses = [], [], []
    with eval_mode(model), torch.no_grad():
        for s in range(0, len(frames), batch_size):
            f = frames[s : s + batch_size]
            disps = model.forward_depth(f[:, 1])[:1]  # the finest scale, as the metric reads it
            preds.append(objective.warp_depths(disps, H, W, *depth_range)[1][0])
            warps.append(objective.warp_depths(disps, H, W, *depth_range, depth_scale)[1][0])
            poses.append(model.forward_pose(f[:, 1], f[:, [0, 2]]).T)
    valid = b["depth"] > 0
    gt = torch.where(valid, b["depth"].double(), depth_range[1]).clamp(*depth_range)
    preds, poses = torch.cat(preds), torch.cat(poses)
    warp = None if depth_scale == 0 else torch.cat(warps)
    report = alignment(frames, b["K"], b["gt_T"], gt, preds, poses, warp, valid=valid, **kw, **loss)
    ev = task.eval  # the run's own metric on this split: how well it fits the images it was trained on
    errors = metrics.depth_errors(
        b["depth"].double(), preds.double(), ev.min_depth, ev.max_depth, crop=ev.crop
    )
    return {"abs_rel": float(errors["abs_rel"].mean()), **report}


def to_markdown(report: dict[str, Any]) -> str:
    r = report
    lines = [
        f"# Loss alignment: {r['run']} ({r['model']} model), {r['task']} {r['split']}, "
        f"{r['images']} triplets, the {100 * r['valid_pixels']:.0f} % of pixels with a GT depth",
        "",
        f"The run's abs_rel on these images: {r['abs_rel']:.3f}. Photometric term with the GT pose: GT "
        f"depth {r['gt_loss']:.4f}; the run's depth (median-scaled) {r['pred_loss']:.4f}. With its own pose "
        f"the run reached {r['own_pose_loss']:.4f}.",
        "",
        "| GT log range x | " + " | ".join(f"{e['exponent']:g}" for e in r["gt_exponent"]) + " |",
        "|---|" + "---|" * len(r["gt_exponent"]),
        "| loss | " + " | ".join(f"{e['loss']:.4f}" for e in r["gt_exponent"]) + " |",
        "",
        "| prediction -> GT | " + " | ".join(f"{p['step']:g}" for p in r["pred_path"]) + " |",
        "|---|" + "---|" * len(r["pred_path"]),
        "| loss | " + " | ".join(f"{p['loss']:.4f}" for p in r["pred_path"]) + " |",
        "",
        "| GT depth (m) | pixels | loss, GT depth | loss, prediction | mean log(pred / gt) |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {d['gt_from']:.2f}-{d['gt_to']:.2f} | {d['pixels']:.2f} | {d['gt_loss']:.4f} | "
        f"{d['pred_loss']:.4f} | {d['log_ratio']:+.3f} |"
        for d in r["by_depth"]
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = diagnostic_parser(__doc__)
    p.add_argument("--task", help="the synthetic task (default: the run's last)")
    p.add_argument("--split", choices=("train", "test"), default="train")
    p.add_argument("--bins", type=int, default=5, help="GT-depth quantile bins (default 5)")
    args = p.parse_args(argv)

    def build(run: Run, model: DepthPoseModel) -> dict[str, Any]:
        cfg = run.config
        task = synthetic_task_of_run(run, args.task, args.split, args.data_root, with_depth=True)
        t = cfg.train
        loss = {"rho": t.rho, "padding": t.padding, "automask": t.automask}
        depth_range = (cfg.model.min_depth, cfg.model.max_depth)
        report = {"task": task.name, "split": args.split}
        return report | run_alignment(
            model, task, loss, depth_range, bins=args.bins, depth_scale=t.depth_scale
        )

    return run_diagnostic(args, "alignment", build, to_markdown)


if __name__ == "__main__":
    sys.exit(main())
