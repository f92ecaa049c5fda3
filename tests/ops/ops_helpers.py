"""Shared settings, tolerances and comparators of the ops parity tests (imported by the tests in this folder).

Tolerances (``ops`` vs ``reference``; the reference always runs in float64 on the same, rounded, inputs):

* float64: ``rtol = atol = 1e-10`` for every function.
* float32, measured over 200 hypothesis examples per function (max error in brackets) and set with a margin:

  - geometry, sampling, resizing, smoothness, STC loss, EMA: ``rtol = atol = 1e-5`` (<= 2.8e-5 absolute on
    values up to ~500, i.e. ~1e-7 relative);
  - ``camera.project``: relative to ``1 + |p|``, 1e-4 (1.3e-5), on points at least 1 cm in front of the
    source camera: closer, the rounding of z (~1e-7 m) is amplified by ``1/z`` and any bound is arbitrary;
  - ``view_synthesis`` / ``synthesize_targets`` / ``depth_loss["warped"]``: 1e-4 (3e-6 / 4.8e-6) on target
    pixels whose point lies >= 1 cm in front of the source camera (same reason: a [0, 1] image sampled
    bilinearly changes by at most the coordinate error, which is tiny except near the camera plane);
  - ``ssim``: 1e-3 (4.3e-4). ``E[x^2] - E[x]^2`` cancels: its float32 rounding (~1e-7) divided by
    ``sigma_x + sigma_y + C2`` (>= C2 = 9e-4) bounds the SSIM error by ~5e-4 on flat windows;
  - ``photometric_error``, ``min_reprojection``, ``stc_map``, ``depth_loss`` maps and loss: 2e-4 (5.4e-5;
    the SSIM error times rho / 2);
  - boolean automasks are compared where the reference's distance from the decision boundary
    ``|reproj - ident - AUTOMASK_TIE_TOLERANCE|`` exceeds the error bound (1e-9 in float64, 4e-4 in float32):
    exactly on the boundary rounding decides, in both implementations;
  - ``depth_errors``: 1e-4 relative; the threshold accuracies may differ by the fraction of pixels whose
    ``max(gt/pred, pred/gt)`` lies within 1e-4 (relative) of ``1.25^k``.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, settings

from minidepthcl.reference import camera as rcam
from minidepthcl.reference import photometric as rphot
from minidepthcl.reference.metrics import valid_mask
from minidepthcl.testing import assert_close

DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA")),
]
DTYPES = [torch.float64, torch.float32]

#: Examples per property in the default run (deterministic: derandomize=True, no database).
MAX_EXAMPLES = 50

#: For tests written with @given directly.
PARITY = settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

NEAR_PLANE = 1e-2  # metres: pixels closer than this to the source camera plane are not compared in float32


def tol(dtype: torch.dtype, f64: float = 1e-10, f32: float = 1e-5) -> float:
    return f64 if dtype == torch.float64 else f32


def source_depth(depth: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """z of every target pixel's point in the source camera ``(B, 1, H, W)``, from the reference."""
    return rcam.transform_points(rcam.backproject(depth, np.linalg.inv(K)), T)[:, 2:3]


def assert_close_where(user: np.ndarray, ref: np.ndarray, where: np.ndarray, atol: float, path: str) -> None:
    where = np.broadcast_to(where, ref.shape)
    assert_close(np.where(where, user, 0.0), np.where(where, ref, 0.0), 0.0, atol, path)


def compare_project(dtype: torch.dtype):
    """``camera.project``: error relative to ``1 + |p|`` where the point is >= 1 cm in front (float32)."""
    bound = tol(dtype, 1e-10, 1e-4)
    min_z = 0.0 if dtype == torch.float64 else NEAR_PLANE

    def compare(user, ref, case):
        z = rcam.transform_points(case["points"], case["T"])[:, 2:3]
        scale = 1.0 + np.abs(ref)
        assert_close_where(
            user / scale, ref / scale, z >= min_z, bound, "camera.project (relative to 1 + |p|)"
        )

    return compare


def compare_view_synthesis(dtype: torch.dtype):
    """``warp.view_synthesis``: 1e-10 (float64) / 1e-4 where z_s >= 1 cm (float32)."""
    if dtype == torch.float64:
        return lambda user, ref, case: assert_close(user, ref, 1e-10, 1e-10, "warp.view_synthesis")

    def compare(user, ref, case):
        z = source_depth(case["depth"], case["K"], case["T"])
        assert_close_where(user, ref, z >= NEAR_PLANE, 1e-4, "warp.view_synthesis")

    return compare


def _synthesis_mask(depths: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """``(n, B, S, 1, H, W)``: target pixels >= 1 cm in front of each source camera."""
    n, S = depths.shape[0], T.shape[1]
    return (
        np.stack([np.stack([source_depth(depths[i], K, T[:, j]) for j in range(S)], 1) for i in range(n)])
        >= NEAR_PLANE
    )


def compare_synthesize_targets(dtype: torch.dtype):
    if dtype == torch.float64:
        return lambda user, ref, case: assert_close(user, ref, 1e-10, 1e-10, "objective.synthesize_targets")

    def compare(user, ref, case):
        mask = _synthesis_mask(case["depths"], case["K"], case["T"])
        assert_close_where(user, ref, mask, 1e-4, "objective.synthesize_targets")

    return compare


def _identity_margin(target: np.ndarray, warped: np.ndarray, sources: np.ndarray, rho: float) -> np.ndarray:
    """Distance ``|reproj - ident - AUTOMASK_TIE_TOLERANCE|`` of every pixel ``(B, 1, H, W)`` from the mask's
    decision boundary, from the reference (warped, sources ``(B, S, C, H, W)``)."""
    reproj, _ = rphot.min_reprojection(target, warped, None, rho)
    S = sources.shape[1]
    ident = np.min([rphot.photometric_error(target, sources[:, j], rho) for j in range(S)], axis=0)
    return np.abs(reproj - ident - rphot.AUTOMASK_TIE_TOLERANCE)


def compare_min_reprojection(dtype: torch.dtype):
    err = tol(dtype, 1e-10, 2e-4)
    margin = tol(dtype, 1e-9, 4e-4)

    def compare(user, ref, case):
        assert_close(user[0], ref[0], err, err, "photometric.min_reprojection[0] (loss_map)")
        if case["sources"] is None:
            assert_close(user[1], ref[1], 0, 0, "photometric.min_reprojection[1] (automask)")
            return
        decided = _identity_margin(case["target"], case["warped"], case["sources"], case["rho"]) > margin
        assert_close(user[1] & decided, ref[1] & decided, 0, 0, "photometric.min_reprojection[1] (automask)")

    return compare


def compare_depth_loss(dtype: torch.dtype):
    err = tol(dtype, 1e-10, 2e-4)
    margin = tol(dtype, 1e-9, 4e-4)

    def compare(user, ref, case):
        for key in ("loss", "photometric", "smoothness", "loss_maps"):
            assert_close(user[key], ref[key], err, err, f"objective.depth_loss[{key!r}]")
        assert_close(user["depths"], ref["depths"], tol(dtype), tol(dtype), "objective.depth_loss['depths']")
        if dtype == torch.float64:
            assert_close(user["warped"], ref["warped"], 1e-10, 1e-10, "objective.depth_loss['warped']")
        else:
            mask = _synthesis_mask(ref["depths"], case["K"], case["T"])
            assert_close_where(user["warped"], ref["warped"], mask, 1e-4, "objective.depth_loss['warped']")
        if not case["automask"]:
            assert_close(user["automasks"], ref["automasks"], 0, 0, "objective.depth_loss['automasks']")
            return
        for i in range(ref["warped"].shape[0]):
            decided = (
                _identity_margin(case["target"], ref["warped"][i], case["sources"], case["rho"]) > margin
            )
            assert_close(
                user["automasks"][i] & decided,
                ref["automasks"][i] & decided,
                0,
                0,
                f"objective.depth_loss['automasks'][{i}]",
            )

    return compare


def compare_depth_errors(dtype: torch.dtype):
    if dtype == torch.float64:
        return lambda user, ref, case: assert_close(user, ref, 1e-10, 1e-10, "metrics.depth_errors")

    def compare(user, ref, case):
        for key in ("abs_rel", "sq_rel", "rmse", "rmse_log"):
            assert_close(user[key], ref[key], 1e-4, 1e-6, f"metrics.depth_errors[{key!r}]")
        near = _threshold_slack(case)
        for k in (1, 2, 3):
            key = f"a{k}"
            assert np.all(np.abs(user[key] - ref[key]) <= near[k] + 1e-6), (key, user[key], ref[key], near[k])

    return compare


def _threshold_slack(case) -> dict[int, np.ndarray]:
    """Per image, the fraction of valid pixels whose threshold ratio is within 1e-4 of ``1.25^k``."""
    gt, pred, lo, hi = case["gt"], case["pred"], case["min_depth"], case["max_depth"]
    B = gt.shape[0]
    valid = valid_mask(gt, lo, hi, case["crop"])
    slack = {k: np.zeros(B) for k in (1, 2, 3)}
    for b in range(B):
        g, p = gt[b, 0][valid[b, 0]], pred[b, 0][valid[b, 0]]
        if case["median_scaling"]:
            p = p * (np.median(g) / np.median(p))
        p = np.clip(p, lo, hi)
        ratio = np.maximum(g / p, p / g)
        for k in (1, 2, 3):
            slack[k][b] = np.mean(np.abs(ratio / 1.25**k - 1.0) < 1e-4)
    return slack
