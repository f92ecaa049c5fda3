"""Does a Joint run's pose network follow the nyuv2 heading better with nyuv2-only BatchNorm statistics?

    python benchmarks/results/learnability/nyuv2-levers/bn_recalibration.py RUN_DIR DATA_ROOT

Prints the lateral heading slope (``benchmarks/pose_breakdown.py``) on the nyuv2 training triplets twice: with
the run's final weights as trained, and after the running statistics of every BatchNorm layer of the pose
network were reset and re-estimated (cumulative average, train mode, no gradient) on those triplets alone.
"""

from __future__ import annotations

import copy
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[3]))  # benchmarks/
from pose_breakdown import pose_breakdown

from minidepthcl.diagnostics import synthetic_task_of_run
from minidepthcl.evaluation.evaluate import predict_poses
from minidepthcl.experiment import load_run, select_model


def report(model: torch.nn.Module, task, label: str) -> None:
    lateral = pose_breakdown(*predict_poses(model, task))["both"]["lateral"]
    print(f"{label}: lateral slope {lateral['slope']:.2f}, error sd {lateral['error_sd']:.1f} deg")


def main() -> None:
    run_dir, root = sys.argv[1], sys.argv[2]
    run = load_run(run_dir)
    model = select_model(run, "working")
    task = synthetic_task_of_run(run, "nyuv2", "train", root)
    report(model, task, "as trained")
    recalibrated = copy.deepcopy(model)
    for layer in recalibrated.pose.modules():
        if isinstance(layer, torch.nn.BatchNorm2d):
            layer.reset_running_stats()
            layer.momentum = None  # a cumulative average over every batch below
    recalibrated.train()
    with torch.no_grad():
        for start in range(0, len(task), 8):
            frames = task.batch(np.arange(start, min(start + 8, len(task))))["frames"].float() / 255
            recalibrated.forward_pose(frames[:, 1], frames[:, [0, 2]])
    report(recalibrated, task, "pose BatchNorm re-estimated on nyuv2")


if __name__ == "__main__":
    main()
