"""How far off is a trained run's pose network, and in which direction? Its ``T_{s<-t}`` against the GT poses.

On the training or test triplets of one synthetic task of a run directory (``minidepthcl train`` /
``reproduce`` output), with the final weights, for each source (t-1, t+1) and both pooled:

* the **angle between the predicted and the GT translation** (deg; pose health's cosine as an angle), the
  median ``|t_gt| / |t_pred|`` (the scale the networks chose) and the rotation error (geodesic angle, deg);
* the translation's **heading**, split into its lateral ``atan2(x, z)`` and vertical ``atan2(y, z)`` parts
  (deg, camera frame: x right, y down, z forward; each pair oriented so that the GT moves forward): the
  spread of the GT's and of the prediction's heading, the least-squares **slope and intercept** of predicted
  on GT heading (1 and 0 for a perfect pose network; a slope of 0: the heading is ignored, the prediction a
  constant direction), and the mean and spread of the error.

A depth network trained against a pose whose heading is off learns depth that fits that pose, not the scene:
the heading figures say whether the pose network resolves where the camera moves. Pairs whose GT translation
is under 1 mm (a parked car) are left out of every translation figure.

With ``--magnitude`` (needs the GT depth of the split) also the **translation magnitude against the depth the
warp uses**: a depth map and a translation warp consistently with the scene when both carry the same scale,
``|t_pred| = s |t_gt|`` with ``s`` the target's own depth scale, ``median(D_warp / z_gt)`` over its pixels
(``D_warp``: the finest decoder scale through ``objective.warp_depths`` with the run's ``depth_scale``, so
each map normalised as in training). Per pair, ``log(|t_pred| / (s |t_gt|))``: its median (a bias the
min-reprojection can absorb) and its spread (``sd``, and the median absolute deviation: pair-to-pair
inconsistency, which no depth map can absorb), and the least-squares slope of ``log |t_pred|`` on
``log (s |t_gt|)`` (1 for a consistent pose network; below 1: the magnitude does not follow the motion).

    python benchmarks/pose_breakdown.py runs/nyuv2 --split train [--magnitude]

Writes ``pose.json`` and ``pose.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from minidepthcl.data.tasks import TaskSource
from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic, synthetic_task_of_run
from minidepthcl.evaluation.evaluate import eval_mode, pose_errors, predict_poses
from minidepthcl.experiment import Run
from minidepthcl.models import DepthPoseModel
from minidepthcl.ops import objective

SOURCES = ("t-1", "t+1")


def headings(t: np.ndarray, forward: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lateral ``atan2(x, z)`` and vertical ``atan2(y, z)`` heading (deg) of translations ``(P, 3)``, each
    first multiplied by ``forward`` (``(P,)``, +1 or -1: the orientation that makes the GT move forward)."""
    t = t * forward[:, None]
    return np.degrees(np.arctan2(t[:, 0], t[:, 2])), np.degrees(np.arctan2(t[:, 1], t[:, 2]))


def heading_fit(gt: np.ndarray, pred: np.ndarray) -> dict[str, float]:
    """Spread of GT and predicted heading (deg), least-squares ``pred = slope gt + intercept``, the error."""
    err = pred - gt
    if len(gt) > 1 and gt.std() > 0:
        slope, intercept = np.polyfit(gt, pred, 1)
    else:  # no spread in the GT heading: no slope to fit
        slope, intercept = float("nan"), float("nan")
    return {
        "gt_sd": float(gt.std()),
        "pred_sd": float(pred.std()),
        "slope": float(slope),
        "intercept": float(intercept),
        "error_mean": float(err.mean()),
        "error_sd": float(err.std()),
    }


def pair_breakdown(predicted: torch.Tensor, gt: torch.Tensor) -> dict[str, Any]:
    """The figures of the module docstring for relative poses ``(P, 4, 4)`` (predicted, GT)."""
    e = pose_errors(predicted, gt)
    m = e["moving"]
    row: dict[str, Any] = {"pairs": len(m), "moving": int(m.sum())}
    row["rot_err_deg"] = float(e["rot_deg"].mean())
    if not m.any():
        return row
    forward = np.where(e["t_gt"][m, 2] < 0, -1.0, 1.0)
    lat_gt, vert_gt = headings(e["t_gt"][m], forward)
    lat_pred, vert_pred = headings(e["t_pred"][m], forward)
    row["angle_deg"] = float(np.degrees(np.arccos(np.clip(e["cos"][m], -1, 1))).mean())
    row["gt_over_pred"] = float(np.median(e["gt_over_pred"][m]))
    row["lateral"] = heading_fit(lat_gt, lat_pred)
    row["vertical"] = heading_fit(vert_gt, vert_pred)
    row["gt_vertical_mean"] = float(vert_gt.mean())
    return row


@torch.no_grad()
def depth_scales(
    model: DepthPoseModel,
    task: TaskSource,
    min_depth: float,
    max_depth: float,
    depth_scale: float,
    batch_size: int = 16,
) -> np.ndarray:
    """``(N,)`` per target frame: ``median(D_warp / z_gt)`` over its pixels with GT depth (``z_gt > 0``).

    ``D_warp``: the depth the warp of training uses (``objective.warp_depths``, finest scale, eval mode).
    """
    scales = []
    with eval_mode(model):
        for start in range(0, len(task), batch_size):
            b = task.batch(np.arange(start, min(start + batch_size, len(task))))
            images = b["frames"][:, 1].float() / 255
            H, W = images.shape[-2:]
            _, depths = objective.warp_depths(
                model.forward_depth(images), H, W, min_depth, max_depth, depth_scale
            )
            z = b["depth"].double()
            d = depths[0].double()
            if d.shape[-2:] != z.shape[-2:]:
                d = F.interpolate(d, size=z.shape[-2:], mode="bilinear", align_corners=False)
            for di, zi in zip(d, z, strict=True):
                valid = zi > 0
                scales.append(float(torch.median(di[valid] / zi[valid])))
    return np.asarray(scales)


def magnitude_fit(predicted: torch.Tensor, gt: torch.Tensor, scales: np.ndarray) -> dict[str, float]:
    """The magnitude figures of the module docstring for ``(N, 4, 4)`` pairs and the targets' ``scales``."""
    e = pose_errors(predicted, gt)
    m = e["moving"]
    if not m.any():
        return {}
    expected = np.log(np.linalg.norm(e["t_gt"][m], axis=1) * scales[m])
    got = np.log(np.maximum(np.linalg.norm(e["t_pred"][m], axis=1), 1e-12))
    err = got - expected
    slope = float(np.polyfit(expected, got, 1)[0]) if m.sum() > 1 and expected.std() > 0 else float("nan")
    return {
        "log_error_median": float(np.median(err)),
        "log_error_sd": float(err.std()),
        "log_error_mad": float(np.median(np.abs(err - np.median(err)))),
        "expected_log_sd": float(expected.std()),
        "slope": slope,
    }


def magnitude_breakdown(predicted: torch.Tensor, gt: torch.Tensor, scales: np.ndarray) -> dict[str, Any]:
    """Per source and pooled :func:`magnitude_fit` of ``(N, 2, 4, 4)`` transforms and ``(N,)`` scales."""
    rows = {name: magnitude_fit(predicted[:, k], gt[:, k], scales) for k, name in enumerate(SOURCES)}
    rows["both"] = magnitude_fit(predicted.flatten(0, 1), gt.flatten(0, 1), np.repeat(scales, len(SOURCES)))
    return rows


def pose_breakdown(predicted: torch.Tensor, gt: torch.Tensor) -> dict[str, Any]:
    """Per source and pooled (``"both"``) :func:`pair_breakdown` of ``(N, 2, 4, 4)`` transforms."""
    if predicted.shape != gt.shape or predicted.shape[1:] != (len(SOURCES), 4, 4):
        raise ValueError(
            "predicted, gt: expected two (N, 2, 4, 4) arrays, got "
            f"{tuple(predicted.shape)} and {tuple(gt.shape)}"
        )
    rows = {name: pair_breakdown(predicted[:, k], gt[:, k]) for k, name in enumerate(SOURCES)}
    rows["both"] = pair_breakdown(predicted.flatten(0, 1), gt.flatten(0, 1))
    return rows


def to_markdown(report: dict[str, Any]) -> str:
    r = report
    lines = [
        f"# Pose breakdown: {r['run']} ({r['model']} model), {r['task']} {r['split']}, "
        f"{r['triplets']} triplets",
        "",
        "Heading in degrees (camera frame, the GT moving forward); slope and intercept of predicted on GT "
        "heading (1 and 0: a perfect pose network).",
        "",
        "| source | moving pairs | angle to GT t | rot err | GT/pred scale | lateral: GT sd / pred sd | "
        "slope | intercept | error mean / sd | vertical: GT sd / pred sd | slope | intercept | "
        "error mean / sd |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, row in r["sources"].items():
        if "lateral" not in row:
            lines.append(f"| {name} | 0 | -- | {row['rot_err_deg']:.2f} | -- |" + " -- |" * 8)
            continue
        cells = [name, str(row["moving"]), f"{row['angle_deg']:.1f}", f"{row['rot_err_deg']:.2f}"]
        cells.append(f"{row['gt_over_pred']:.2f}")
        for part in ("lateral", "vertical"):
            h = row[part]
            cells += [f"{h['gt_sd']:.1f} / {h['pred_sd']:.1f}", f"{h['slope']:.2f}", f"{h['intercept']:+.1f}"]
            cells.append(f"{h['error_mean']:+.1f} / {h['error_sd']:.1f}")
        lines.append("| " + " | ".join(cells) + " |")
    if "magnitude" in r:
        lines += [
            "",
            "Translation magnitude against the warp's depth scale s of the target: "
            "log(|t_pred| / (s |t_gt|)) (0: consistent); slope of log |t_pred| on log (s |t_gt|) "
            "(1: the magnitude follows the motion).",
            "",
            "| source | log error median | sd | MAD | sd of log (s abs t_gt) | slope |",
            "|---|---|---|---|---|---|",
        ]
        for name, row in r["magnitude"].items():
            if not row:
                lines.append(f"| {name} |" + " -- |" * 5)
                continue
            lines.append(
                f"| {name} | {row['log_error_median']:+.3f} | {row['log_error_sd']:.3f} | "
                f"{row['log_error_mad']:.3f} | {row['expected_log_sd']:.3f} | {row['slope']:.2f} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = diagnostic_parser(__doc__)
    p.add_argument("--task", help="the synthetic task (default: the run's last)")
    p.add_argument("--split", choices=("train", "test"), default="train")
    p.add_argument(
        "--magnitude", action="store_true", help="also the translation magnitude (module docstring)"
    )
    args = p.parse_args(argv)

    def build(run: Run, model: DepthPoseModel) -> dict[str, Any]:
        task = synthetic_task_of_run(run, args.task, args.split, args.data_root, with_depth=args.magnitude)
        predicted, gt = predict_poses(model, task)
        report = {
            "task": task.name,
            "split": args.split,
            "triplets": len(task),
            "sources": pose_breakdown(predicted, gt),
        }
        if args.magnitude:
            t = run.config.train
            scales = depth_scales(model, task, t.min_depth, t.max_depth, t.depth_scale)
            report["magnitude"] = magnitude_breakdown(predicted, gt, scales)
        return report

    return run_diagnostic(args, "pose", build, to_markdown)


if __name__ == "__main__":
    sys.exit(main())
