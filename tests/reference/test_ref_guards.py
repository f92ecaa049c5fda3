"""Every input guard of minidepthcl.reference: the error type and a message naming the argument."""

from __future__ import annotations

import re

import numpy as np
import pytest

from minidepthcl.reference import camera, memory, metrics, objective, photometric, smoothness, warp

rng = np.random.default_rng(0)
IMG = rng.random((1, 3, 4, 5))
SRC = rng.random((1, 2, 3, 4, 5))
DEPTH = np.full((1, 1, 4, 5), 2.0)
K = np.array([[[4.0, 0, 2.0], [0, 4.0, 1.5], [0, 0, 1]]])
T1 = np.eye(4)[None]
T2 = np.tile(np.eye(4), (1, 2, 1, 1))
DISPS = [np.full((1, 1, 4, 5), 0.5), np.full((1, 1, 2, 2), 0.5)]
MAPS = np.ones((2, 4, 1, 1, 4, 5))
A = np.array([[0.5, np.nan], [0.4, 0.6]])
STATE = {"w": np.ones(3), "n": np.array(1)}


def with_nan(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=np.float64)
    x.flat[0] = np.nan
    return x


def replaced(x: np.ndarray, value: float) -> np.ndarray:
    x = np.array(x, dtype=np.float64)
    x.flat[0] = value
    return x


def bad_K() -> np.ndarray:
    k = K.copy()
    k[0, 2] = [0, 1, 1]  # projective last row
    return k


def bad_T() -> np.ndarray:
    t = T1.copy()
    t[0, 3, 0] = 1.0
    return t


CASES = [
    # camera ----------------------------------------------------------------------------------------------
    ("pixel_grid height", lambda: camera.pixel_grid(0, 3), ValueError, "height"),
    ("pixel_grid width", lambda: camera.pixel_grid(2, 2.0), ValueError, "width"),
    (
        "backproject ndim",
        lambda: camera.backproject(DEPTH[0], np.linalg.inv(K)),
        ValueError,
        "depth: expected 4",
    ),
    (
        "backproject K_inv batch",
        lambda: camera.backproject(DEPTH, np.tile(K, (2, 1, 1))),
        ValueError,
        "K_inv",
    ),
    ("backproject depth <= 0", lambda: camera.backproject(-DEPTH, np.linalg.inv(K)), ValueError, "depth"),
    (
        "backproject depth NaN",
        lambda: camera.backproject(with_nan(DEPTH), K),
        ValueError,
        "depth: contains NaN",
    ),
    ("backproject depth int", lambda: camera.backproject(DEPTH.astype(int), K), TypeError, "depth"),
    ("project K not pinhole", lambda: camera.project(np.ones((1, 3, 2, 2)), bad_K(), T1), ValueError, "K"),
    ("project T last row", lambda: camera.project(np.ones((1, 3, 2, 2)), K, bad_T()), ValueError, "T"),
    ("project points shape", lambda: camera.project(np.ones((1, 4, 2, 2)), K, T1), ValueError, "points"),
    (
        "pose axisangle shape",
        lambda: camera.pose_to_matrix(np.zeros((1, 4)), np.zeros((1, 3))),
        ValueError,
        "axisangle",
    ),
    (
        "pose translation batch",
        lambda: camera.pose_to_matrix(np.zeros((1, 3)), np.zeros((2, 3))),
        ValueError,
        "translation",
    ),
    (
        "pose axisangle inf",
        lambda: camera.pose_to_matrix(np.full((1, 3), np.inf), np.zeros((1, 3))),
        ValueError,
        "axisangle",
    ),
    ("scale_intrinsics sx", lambda: camera.scale_intrinsics(K, 0.0, 1.0), ValueError, "sx"),
    ("scale_intrinsics sy", lambda: camera.scale_intrinsics(K, 1.0, np.nan), ValueError, "sy"),
    ("disp_to_depth range", lambda: camera.disp_to_depth(DEPTH, 10.0, 1.0), ValueError, "min_depth"),
    # warp ------------------------------------------------------------------------------------------------
    (
        "bilinear padding",
        lambda: warp.bilinear_sample(IMG, np.zeros((1, 2, 1, 1)), "reflect"),
        ValueError,
        "padding",
    ),
    (
        "bilinear tiny image",
        lambda: warp.bilinear_sample(IMG[..., :1], np.zeros((1, 2, 1, 1))),
        ValueError,
        "image",
    ),
    (
        "bilinear pix NaN",
        lambda: warp.bilinear_sample(IMG, with_nan(np.zeros((1, 2, 1, 1)))),
        ValueError,
        "pix",
    ),
    ("bilinear pix channels", lambda: warp.bilinear_sample(IMG, np.zeros((1, 3, 1, 1))), ValueError, "pix"),
    (
        "view_synthesis K singular",
        lambda: warp.view_synthesis(IMG, DEPTH, np.zeros((1, 3, 3)), T1),
        ValueError,
        "K",
    ),
    (
        "view_synthesis depth size",
        lambda: warp.view_synthesis(IMG, DEPTH[..., :3], K, T1),
        ValueError,
        "depth",
    ),
    ("resize height", lambda: warp.resize_bilinear(IMG, 0, 3), ValueError, "height"),
    # photometric -----------------------------------------------------------------------------------------
    ("ssim shapes", lambda: photometric.ssim(IMG, IMG[..., :4]), ValueError, "y"),
    ("ssim tiny", lambda: photometric.ssim(IMG[..., :1], IMG[..., :1]), ValueError, "x: height and width"),
    ("ssim int", lambda: photometric.ssim(IMG.astype(np.int64), IMG), TypeError, "x"),
    ("ssim NaN", lambda: photometric.ssim(IMG, with_nan(IMG)), ValueError, "y: contains NaN"),
    ("photometric rho range", lambda: photometric.photometric_error(IMG, IMG, 1.5), ValueError, "rho"),
    ("photometric rho type", lambda: photometric.photometric_error(IMG, IMG, "0.85"), TypeError, "rho"),
    ("photometric pred shape", lambda: photometric.photometric_error(IMG, IMG[0]), ValueError, "pred"),
    ("min_reprojection warped", lambda: photometric.min_reprojection(IMG, IMG, None), ValueError, "warped"),
    (
        "min_reprojection S=0",
        lambda: photometric.min_reprojection(IMG, SRC[:, :0], None),
        ValueError,
        "warped",
    ),
    (
        "min_reprojection sources",
        lambda: photometric.min_reprojection(IMG, SRC, SRC[:, :1]),
        ValueError,
        "sources",
    ),
    (
        "min_reprojection NaN",
        lambda: photometric.min_reprojection(IMG, SRC, with_nan(SRC)),
        ValueError,
        "sources",
    ),
    (
        "min_reprojection warped NaN",
        lambda: photometric.min_reprojection(IMG, with_nan(SRC), SRC),
        ValueError,
        "warped",
    ),
    # smoothness ------------------------------------------------------------------------------------------
    ("smoothness disp <= 0", lambda: smoothness.smoothness_loss(DEPTH * 0, IMG), ValueError, "disp"),
    ("smoothness disp NaN", lambda: smoothness.smoothness_loss(with_nan(DEPTH), IMG), ValueError, "disp"),
    ("smoothness image size", lambda: smoothness.smoothness_loss(DEPTH, IMG[..., :4]), ValueError, "image"),
    ("smoothness disp channels", lambda: smoothness.smoothness_loss(IMG, IMG), ValueError, "disp"),
    ("smoothness tiny", lambda: smoothness.smoothness_loss(DEPTH[..., :1], IMG[..., :1]), ValueError, "disp"),
    # objective -------------------------------------------------------------------------------------------
    ("upsampled empty", lambda: objective.upsampled_depths([], 4, 5), ValueError, "disps"),
    ("upsampled single array", lambda: objective.upsampled_depths(DISPS[0], 4, 5), TypeError, "disps"),
    (
        "upsampled range",
        lambda: objective.upsampled_depths([DISPS[0] + 1], 4, 5),
        ValueError,
        re.escape("disps[0]"),
    ),
    (
        "upsampled batch",
        lambda: objective.upsampled_depths([DISPS[0], np.ones((2, 1, 2, 2)) / 2], 4, 5),
        ValueError,
        re.escape("disps[1]"),
    ),
    (
        "upsampled NaN",
        lambda: objective.upsampled_depths([with_nan(DISPS[0])], 4, 5),
        ValueError,
        re.escape("disps[0]"),
    ),
    ("upsampled width", lambda: objective.upsampled_depths(DISPS, 4, 0), ValueError, "width"),
    (
        "upsampled depth range",
        lambda: objective.upsampled_depths(DISPS, 4, 5, 1.0, 1.0),
        ValueError,
        "min_depth",
    ),
    ("normalise scale", lambda: objective.normalise_depth_scale(DEPTH[None], 0.0), ValueError, "mean_depth"),
    ("normalise NaN scale", lambda: objective.normalise_depth_scale(DEPTH[None], np.nan), ValueError, "mean"),
    ("normalise shape", lambda: objective.normalise_depth_scale(DEPTH, 3.0), ValueError, "inv_depths"),
    (
        "normalise non-positive",
        lambda: objective.normalise_depth_scale(0 * DEPTH[None], 3.0),
        ValueError,
        "inv_depths: must be strictly positive",
    ),
    ("normalise NaN", lambda: objective.normalise_depth_scale(with_nan(DEPTH)[None], 3.0), ValueError, "inv"),
    (
        "warp_depths depth_scale",
        lambda: objective.warp_depths(DISPS, 4, 5, depth_scale=-1.0),
        ValueError,
        "depth_scale",
    ),
    (
        "warp_depths NaN scale",
        lambda: objective.warp_depths(DISPS, 4, 5, depth_scale=np.nan),
        TypeError,
        "depth_scale",
    ),
    ("warp_depths empty", lambda: objective.warp_depths([], 4, 5, depth_scale=3.0), ValueError, "disps"),
    (
        "depth_loss depth_scale",
        lambda: objective.depth_loss(IMG, SRC, DISPS, K, T2, depth_scale=-1.0),
        ValueError,
        "depth_scale",
    ),
    ("synthesize T", lambda: objective.synthesize_targets(SRC, DEPTH[None], K, T1), ValueError, "T"),
    ("synthesize depths", lambda: objective.synthesize_targets(SRC, DEPTH, K, T2), ValueError, "depths"),
    (
        "synthesize padding",
        lambda: objective.synthesize_targets(SRC, DEPTH[None], K, T2, "edge"),
        ValueError,
        "padding",
    ),
    (
        "depth_loss weight",
        lambda: objective.depth_loss(IMG, SRC, DISPS, K, T2, smoothness_weight=-1.0),
        ValueError,
        "smoothness_weight",
    ),
    (
        "depth_loss automask",
        lambda: objective.depth_loss(IMG, SRC, DISPS, K, T2, automask="yes"),
        TypeError,
        "automask",
    ),
    (
        "depth_loss sources",
        lambda: objective.depth_loss(IMG, SRC[..., :3], DISPS, K, T2),
        ValueError,
        "sources",
    ),
    ("depth_loss K", lambda: objective.depth_loss(IMG, SRC, DISPS, K[0], T2), ValueError, "K"),
    ("depth_loss rho", lambda: objective.depth_loss(IMG, SRC, DISPS, K, T2, rho=-0.1), ValueError, "rho"),
    ("stc_map shapes", lambda: objective.stc_map(IMG, IMG[:, :2]), ValueError, "synth_working"),
    ("stc_map NaN", lambda: objective.stc_map(with_nan(IMG), IMG), ValueError, "synth_context"),
    ("crop_window rng None", lambda: objective.crop_window(4, 5, None), TypeError, "rng"),
    (
        "crop_window RandomState",
        lambda: objective.crop_window(4, 5, np.random.RandomState(0)),
        TypeError,
        "rng",
    ),
    ("crop_window height", lambda: objective.crop_window(0, 5, rng), ValueError, "height"),
    ("crop_window width float", lambda: objective.crop_window(4, 5.0, rng), TypeError, "width"),
    ("stc_loss rng missing", lambda: objective.stc_loss(MAPS), ValueError, "rng"),
    ("stc_loss rng type", lambda: objective.stc_loss(MAPS, 42), TypeError, "rng"),
    ("stc_loss ndim", lambda: objective.stc_loss(MAPS[0], rng), ValueError, "stc_maps"),
    ("stc_loss empty", lambda: objective.stc_loss(MAPS[:0], rng), ValueError, "stc_maps"),
    ("stc_loss NaN", lambda: objective.stc_loss(with_nan(MAPS), rng), ValueError, "stc_maps"),
    ("stc_loss crop", lambda: objective.stc_loss(MAPS, rng, crop=1), TypeError, "crop"),
    ("total_loss beta", lambda: objective.total_loss(1.0, 1.0, beta=-0.1), ValueError, "beta"),
    ("total_loss beta inf", lambda: objective.total_loss(1.0, 1.0, beta=np.inf), TypeError, "beta"),
    ("total_loss task NaN", lambda: objective.total_loss(np.nan, 1.0), ValueError, "task_loss"),
    ("total_loss stc type", lambda: objective.total_loss(1.0, "1"), TypeError, "stc"),
    # memory ----------------------------------------------------------------------------------------------
    ("reservoir n_seen", lambda: memory.reservoir_slot(-1, 5, rng), ValueError, "n_seen"),
    ("reservoir capacity", lambda: memory.reservoir_slot(3, -1, rng), ValueError, "capacity"),
    ("reservoir capacity float", lambda: memory.reservoir_slot(3, 5.0, rng), TypeError, "capacity"),
    ("reservoir n_seen bool", lambda: memory.reservoir_slot(True, 5, rng), TypeError, "n_seen"),
    ("reservoir rng", lambda: memory.reservoir_slot(0, 5, np.random.RandomState(0)), TypeError, "rng"),
    ("ema_alpha step", lambda: memory.ema_alpha(-1), ValueError, "step"),
    ("ema_alpha alpha", lambda: memory.ema_alpha(3, alpha=1.5), ValueError, "alpha"),
    (
        "ema_update keys",
        lambda: memory.ema_update({"w": np.ones(3)}, STATE, 0.5),
        ValueError,
        re.escape("missing from context: ['n']"),
    ),
    (
        "ema_update extra",
        lambda: memory.ema_update(STATE, {"w": np.ones(3)}, 0.5),
        ValueError,
        re.escape("extra in context: ['n']"),
    ),
    (
        "ema_update shape",
        lambda: memory.ema_update(STATE, {"w": np.ones(4), "n": np.array(1)}, 0.5),
        ValueError,
        re.escape("working['w']"),
    ),
    (
        "ema_update dtype",
        lambda: memory.ema_update(STATE, {"w": np.ones(3, int), "n": np.array(1)}, 0.5),
        ValueError,
        re.escape("working['w']"),
    ),
    (
        "ema_update NaN",
        lambda: memory.ema_update(STATE, {"w": with_nan(np.ones(3)), "n": np.array(1)}, 0.5),
        ValueError,
        re.escape("working['w']: contains NaN"),
    ),
    ("ema_update alpha_n", lambda: memory.ema_update(STATE, STATE, 1.01), ValueError, "alpha_n"),
    ("ema_update not a dict", lambda: memory.ema_update([np.ones(3)], STATE, 0.5), TypeError, "context"),
    ("ema_step nu", lambda: memory.ema_step(STATE, STATE, 1, rng, nu=2.0), ValueError, "nu"),
    ("ema_step rng", lambda: memory.ema_step(STATE, STATE, 1, None), TypeError, "rng"),
    ("ema_step step", lambda: memory.ema_step(STATE, STATE, 1.5, rng), TypeError, "step"),
    (
        "ema_step keys even without update",
        lambda: memory.ema_step(STATE, {"w": np.ones(3)}, 1, rng, nu=0.0),
        ValueError,
        "keys differ",
    ),
    # metrics ---------------------------------------------------------------------------------------------
    (
        "depth_errors pred shape",
        lambda: metrics.depth_errors(DEPTH, DEPTH[..., :3], 0.1, 80),
        ValueError,
        "pred",
    ),
    ("depth_errors gt ndim", lambda: metrics.depth_errors(DEPTH[0], DEPTH[0], 0.1, 80), ValueError, "gt"),
    (
        "depth_errors pred <= 0",
        lambda: metrics.depth_errors(DEPTH, replaced(DEPTH, 0.0), 0.1, 80),
        ValueError,
        "pred",
    ),
    (
        "depth_errors pred NaN",
        lambda: metrics.depth_errors(DEPTH, with_nan(DEPTH), 0.1, 80),
        ValueError,
        "pred",
    ),
    ("depth_errors range", lambda: metrics.depth_errors(DEPTH, DEPTH, 80, 10), ValueError, "min_depth"),
    (
        "depth_errors crop name",
        lambda: metrics.depth_errors(DEPTH, DEPTH, 0.1, 80, crop="eigen"),
        ValueError,
        "crop",
    ),
    (
        "depth_errors crop tuple",
        lambda: metrics.depth_errors(DEPTH, DEPTH, 0.1, 80, crop=(0.5, 0.4, 0, 1)),
        ValueError,
        "crop",
    ),
    (
        "depth_errors crop length",
        lambda: metrics.depth_errors(DEPTH, DEPTH, 0.1, 80, crop=(0.1, 0.9)),
        ValueError,
        "crop",
    ),
    (
        "depth_errors median_scaling",
        lambda: metrics.depth_errors(DEPTH, DEPTH, 0.1, 80, median_scaling=None),
        TypeError,
        "median_scaling",
    ),
    ("valid_mask gt ndim", lambda: metrics.valid_mask(DEPTH[0], 0.1, 80), ValueError, "gt"),
    ("valid_mask range", lambda: metrics.valid_mask(DEPTH, 80, 10), ValueError, "min_depth"),
    ("valid_mask crop name", lambda: metrics.valid_mask(DEPTH, 0.1, 80, crop="eigen"), ValueError, "crop"),
    ("valid_mask no valid", lambda: metrics.valid_mask(DEPTH * 100, 0.1, 80), ValueError, "gt: image 0"),
    (
        "depth_errors no valid",
        lambda: metrics.depth_errors(DEPTH * 100, DEPTH, 0.1, 80),
        ValueError,
        "gt: image 0",
    ),
    ("final_average not square", lambda: metrics.final_average(np.ones((2, 3))), ValueError, "A"),
    ("overall_average 3D", lambda: metrics.overall_average(np.ones((2, 2, 2))), ValueError, "A"),
    (
        "plasticity NaN below",
        lambda: metrics.plasticity(np.array([[0.5, 0.1], [np.nan, 0.6]])),
        ValueError,
        "A .on or below the diagonal.: contains NaN",
    ),
    ("plasticity strings", lambda: metrics.plasticity(np.array([["a"]])), TypeError, "A"),
    ("stability one task", lambda: metrics.stability(np.ones((1, 1))), ValueError, "A: expected at least 2"),
    ("spto one task", lambda: metrics.spto(np.ones((1, 1))), ValueError, "A"),
    ("spto negative", lambda: metrics.spto(np.array([[0.5, np.nan], [-0.4, 0.6]])), ValueError, "A"),
    ("backward_transfer flag", lambda: metrics.backward_transfer(A, "lower"), TypeError, "lower_is_better"),
    ("forgetting flag", lambda: metrics.forgetting(A, None), TypeError, "lower_is_better"),
    ("forgetting one task", lambda: metrics.forgetting(np.ones((1, 1)), True), ValueError, "A"),
]


@pytest.mark.parametrize(("call", "error", "match"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_guard(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_every_public_function_has_a_guard_case():
    # a crude completeness check: each public function of the new modules appears in at least one case
    import inspect

    source = inspect.getsource(inspect.getmodule(test_guard))
    for module in (photometric, smoothness, objective, memory, metrics):
        for name, fn in vars(module).items():
            if inspect.isfunction(fn) and fn.__module__ == module.__name__ and not name.startswith("_"):
                assert f"{module.__name__.rsplit('.', 1)[1]}.{name}(" in source, name
