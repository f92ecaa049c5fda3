"""How well a model with learned intrinsics (paper Tables 3 and 7) recovers each domain's camera.

The paper's question is whether forgetting is reduced *without* knowing K, so next to the CL numbers a
learned-K run says how far its K is from the true one. On the test triplets of a task, the learned ``K`` of
each triplet (the intrinsics head on the pose network, in the pixel coordinates of the network's input, as
the data's ``K``) is compared with the data's own ``K``:

* focal lengths: the median relative error ``|f_pred / f_true - 1|`` of ``fx`` and ``fy``;
* principal point: the median absolute error of ``cx`` and ``cy`` in pixels;
* the mean learned ``(fx, fy, cx, cy)`` and the true ones (constant per domain in data_synth).

Medians, because a few triplets with little motion give the head almost no signal and would dominate a mean.
"""

from __future__ import annotations

import numpy as np
import torch

from minidepthcl.data.tasks import TaskSource
from minidepthcl.errors import ConfigError
from minidepthcl.evaluation.evaluate import eval_mode
from minidepthcl.models import DepthPoseModel

#: The four pinhole parameters, in the order of :func:`k_params`.
PARAMS = ("fx", "fy", "cx", "cy")


def k_params(K: torch.Tensor) -> np.ndarray:
    """``(N, 3, 3)`` pinhole matrices -> ``(N, 4)`` float64 ``(fx, fy, cx, cy)``."""
    K = K.double()
    return torch.stack([K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]], -1).numpy()


def predict_intrinsics(
    model: DepthPoseModel, task: TaskSource, batch_size: int = 16
) -> tuple[np.ndarray, np.ndarray]:
    """Learned and true ``(fx, fy, cx, cy)`` of every triplet of ``task``, both ``(N, 4)`` (eval mode).

    Raises:
        ConfigError: the model has no intrinsics head (``model.learn_intrinsics=false``).
    """
    learned, true = [], []
    with eval_mode(model), torch.no_grad():
        for start in range(0, len(task), batch_size):
            b = task.batch(np.arange(start, min(start + batch_size, len(task))))
            frames = b["frames"].float() / 255
            K = model.forward_pose(frames[:, 1], frames[:, [0, 2]]).K
            if K is None:
                raise ConfigError("run: this run does not learn intrinsics (model.learn_intrinsics=false)")
            learned.append(k_params(K))
            true.append(k_params(b["K"]))
    return np.concatenate(learned), np.concatenate(true)


def intrinsics_errors(learned: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """The module docstring's figures for ``(N, 4)`` learned and true ``(fx, fy, cx, cy)``."""
    rel = np.abs(learned[:, :2] / true[:, :2] - 1.0)
    px = np.abs(learned[:, 2:] - true[:, 2:])
    row = {
        "fx_rel_err": float(np.median(rel[:, 0])),
        "fy_rel_err": float(np.median(rel[:, 1])),
        "cx_err_px": float(np.median(px[:, 0])),
        "cy_err_px": float(np.median(px[:, 1])),
    }
    for i, name in enumerate(PARAMS):
        row[f"{name}_learned"] = float(learned[:, i].mean())
        row[f"{name}_true"] = float(true[:, i].mean())
    return row


def task_intrinsics(model: DepthPoseModel, tasks: dict[str, TaskSource]) -> dict[str, dict[str, float]]:
    """Per task name: its triplet count and :func:`intrinsics_errors` of ``model`` on it."""
    return {
        name: {"triplets": len(task), **intrinsics_errors(*predict_intrinsics(model, task))}
        for name, task in tasks.items()
    }
