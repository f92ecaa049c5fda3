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

    python benchmarks/pose_breakdown.py runs/nyuv2 --split train

Writes ``pose.json`` and ``pose.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import torch

from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic, synthetic_task_of_run
from minidepthcl.evaluation.evaluate import pose_errors, predict_poses
from minidepthcl.experiment import Run
from minidepthcl.models import DepthPoseModel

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
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = diagnostic_parser(__doc__)
    p.add_argument("--task", help="the synthetic task (default: the run's last)")
    p.add_argument("--split", choices=("train", "test"), default="train")
    args = p.parse_args(argv)

    def build(run: Run, model: DepthPoseModel) -> dict[str, Any]:
        task = synthetic_task_of_run(run, args.task, args.split, args.data_root)
        predicted, gt = predict_poses(model, task)
        return {
            "task": task.name,
            "split": args.split,
            "triplets": len(task),
            "sources": pose_breakdown(predicted, gt),
        }

    return run_diagnostic(args, "pose", build, to_markdown)


if __name__ == "__main__":
    sys.exit(main())
