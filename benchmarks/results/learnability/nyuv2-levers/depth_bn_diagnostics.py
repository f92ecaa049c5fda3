"""Do a Joint run's depth BatchNorm statistics hold nyuv2 back? Three test-set abs_rel per domain.

    python benchmarks/results/learnability/nyuv2-levers/depth_bn_diagnostics.py RUN_DIR DATA_ROOT

* ``as trained``: eval mode, the running statistics of training (a mixture of the four domains);
* ``depth BN re-estimated on nyuv2``: nyuv2 only, after every BatchNorm layer of the depth network was reset
  and re-estimated (cumulative average, train mode, no gradient) on the nyuv2 training images alone;
* ``balanced batch statistics``: every test pair of images normalised with the statistics of its own batch,
  completed with two training images of each other domain (the 2-per-domain mixture of a balanced batch).
"""

from __future__ import annotations

import copy
import sys

import numpy as np
import torch

from minidepthcl.data.tasks import TaskSource
from minidepthcl.diagnostics import synthetic_task_of_run
from minidepthcl.evaluation.evaluate import evaluate_task, predict_depth
from minidepthcl.experiment import load_run, select_model
from minidepthcl.models import DepthPoseModel
from minidepthcl.ops import metrics

DOMAINS = ("vkitti2", "kitti", "nyuv2", "cityscapes")


def batch_statistics_abs_rel(
    model: DepthPoseModel,
    tests: dict[str, TaskSource],
    trains: dict[str, TaskSource],
    name: str,
    min_depth: float,
    max_depth: float,
    rng: np.random.Generator,
) -> float:
    """Mean abs_rel of ``name``'s test set, each pair of images in a batch with 2 of every other domain."""
    task, errors = tests[name], []
    net = copy.deepcopy(model).train()  # batch statistics; the copy's running statistics are thrown away
    for start in range(0, len(task), 2):
        b = task.batch(np.arange(start, min(start + 2, len(task))))
        images = b["frames"][:, 1].float() / 255
        others = [
            trains[d].batch(rng.choice(len(trains[d]), 2, replace=False))["frames"][:, 1].float() / 255
            for d in DOMAINS
            if d != name
        ]
        with torch.no_grad():
            pred = predict_depth(net, torch.cat([images, *others]), min_depth, max_depth)[: len(images)]
        e = metrics.depth_errors(
            b["depth"].double(), pred.double(), task.eval.min_depth, task.eval.max_depth, crop=task.eval.crop
        )
        errors.append(e["abs_rel"].numpy())
    return float(np.concatenate(errors).mean())


def main() -> None:
    torch.set_num_threads(1)
    run = load_run(sys.argv[1])
    model, t = select_model(run, "working"), run.config.train
    tests = {d: synthetic_task_of_run(run, d, "test", sys.argv[2], with_depth=True) for d in DOMAINS}
    trains = {d: synthetic_task_of_run(run, d, "train", sys.argv[2]) for d in DOMAINS}
    trained = {
        d: evaluate_task(model, tests[d], min_depth=t.min_depth, max_depth=t.max_depth) for d in DOMAINS
    }
    print("as trained:", {d: round(trained[d]["abs_rel"], 4) for d in DOMAINS})
    recalibrated = copy.deepcopy(model)
    for layer in recalibrated.depth.modules():
        if isinstance(layer, torch.nn.BatchNorm2d):
            layer.reset_running_stats()
            layer.momentum = None
    recalibrated.train()
    with torch.no_grad():
        for start in range(0, len(trains["nyuv2"]), 8):
            frames = trains["nyuv2"].batch(np.arange(start, min(start + 8, len(trains["nyuv2"]))))["frames"]
            recalibrated.forward_depth(frames[:, 1].float() / 255)
    nyu = evaluate_task(recalibrated, tests["nyuv2"], min_depth=t.min_depth, max_depth=t.max_depth)
    print(f"depth BN re-estimated on nyuv2: nyuv2 {nyu['abs_rel']:.4f}")
    rng = np.random.default_rng(0)
    mixed = {
        d: batch_statistics_abs_rel(model, tests, trains, d, t.min_depth, t.max_depth, rng) for d in DOMAINS
    }
    print("balanced batch statistics:", {d: round(v, 4) for d, v in mixed.items()})


if __name__ == "__main__":
    main()
