"""Hypothesis strategies for the quantities of ``docs/conventions.md``: the inputs ``tests/ops`` uses.

Every strategy draws **NumPy float64** arrays in the reference's conventions (batched NCHW, pixel centres at
integers, ``T = T_{s<-t}``); :func:`minidepthcl.testing.assert_matches_reference` converts them to tensors for
a Torch implementation. Building blocks:

* :func:`shapes` ``(B, H, W)``; :func:`intrinsics` ``(B, 3, 3)``; :func:`axisangles`, :func:`translations`
  ``(B, 3)``; :func:`poses` ``(B, 4, 4)``; :func:`depth_maps` ``(B, 1, H, W)`` (log-uniform in
  ``[min_depth, max_depth]``); :func:`images` ``(B, C, H, W)`` in [0, 1]; :func:`disparities` (sigmoid
  outputs); :func:`pixel_coordinates` ``(B, 2, Ho, Wo)``; :func:`seeds` (for ``rng`` arguments).
* One composite per reference function, ``<function>_inputs()``, drawing a ``dict`` of its keyword
  arguments (``view_synthesis_inputs()`` -> ``{"source", "depth", "K", "T", "padding"}``). ``rng`` arguments
  are drawn as :class:`Seed` and become a fresh ``numpy.random.Generator`` for every call, so the reference
  and the implementation under test make the same draws. :data:`INPUTS` maps ``"module.function"`` to them.

Array contents shrink well: a field (image, depth map, ...) is drawn as one of ``"constant"`` (its value is a
shrinkable float), ``"smooth"`` (a bilinear surface from a 2x2 grid) or ``"random"`` (i.i.d. per element from
a drawn seed); hypothesis shrinks towards constant fields, small shapes, zero rotation and zero translation.

>>> from hypothesis import given
>>> @given(view_synthesis_inputs())
... def test_shapes(case):
...     assert case["source"].shape[0] == case["depth"].shape[0] == case["K"].shape[0] == case["T"].shape[0]
>>> test_shapes()
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st

from minidepthcl.reference.camera import backproject, pose_to_matrix
from minidepthcl.reference.metrics import GARG_CROP
from minidepthcl.reference.warp import resize_bilinear

__all__ = [
    "INPUTS",
    "Seed",
    "axisangles",
    "backproject_inputs",
    "bilinear_sample_inputs",
    "crop_intrinsics_inputs",
    "crop_window_inputs",
    "depth_errors_inputs",
    "depth_loss_inputs",
    "depth_maps",
    "disp_to_depth_inputs",
    "disparities",
    "ema_alpha_inputs",
    "ema_step_inputs",
    "ema_update_inputs",
    "fields",
    "images",
    "intrinsics",
    "min_reprojection_inputs",
    "normalise_depth_scale_inputs",
    "photometric_error_inputs",
    "pixel_coordinates",
    "pixel_grid_inputs",
    "pose_to_matrix_inputs",
    "poses",
    "project_inputs",
    "reservoir_slot_inputs",
    "resize_bilinear_inputs",
    "rotation_from_axisangle_inputs",
    "scale_intrinsics_inputs",
    "seeds",
    "shapes",
    "smoothness_loss_inputs",
    "ssim_inputs",
    "stc_loss_inputs",
    "stc_map_inputs",
    "synthesize_targets_inputs",
    "task_matrices",
    "total_loss_inputs",
    "transform_points_inputs",
    "translations",
    "upsampled_depths_inputs",
    "valid_mask_inputs",
    "view_synthesis_inputs",
    "warp_depths_inputs",
]

_SEED = st.integers(0, 2**32 - 1)
_FINITE = {"allow_nan": False, "allow_infinity": False}


@dataclass(frozen=True)
class Seed:
    """A drawn seed standing for an ``rng`` argument; :meth:`generator` makes a fresh Generator from it."""

    value: int

    def generator(self) -> np.random.Generator:
        return np.random.default_rng(self.value)


def seeds() -> st.SearchStrategy[Seed]:
    """Seeds for ``rng`` arguments (each call of the function under test gets its own fresh generator)."""
    return st.builds(Seed, _SEED)


def shapes(
    min_batch: int = 1,
    max_batch: int = 3,
    min_height: int = 2,
    max_height: int = 9,
    min_width: int = 2,
    max_width: int = 11,
) -> st.SearchStrategy[tuple[int, int, int]]:
    """``(B, H, W)``: batch sizes from 1 and odd as well as even image sizes (>= 2 for sampling and SSIM)."""
    return st.tuples(
        st.integers(min_batch, max_batch),
        st.integers(min_height, max_height),
        st.integers(min_width, max_width),
    )


@st.composite
def fields(
    draw: st.DrawFn, shape: tuple[int, ...], low: float, high: float, log: bool = False, modes=None
) -> np.ndarray:
    """A float64 array of ``shape`` with values in ``[low, high]`` (log-uniform if ``log``).

    ``modes`` (default all three, in shrinking order): ``"constant"``, ``"smooth"`` (bilinear from a 2x2 grid;
    ``shape`` must then be 4-D NCHW), ``"random"`` (i.i.d.).
    """
    modes = modes or (("constant", "smooth", "random") if len(shape) == 4 else ("constant", "random"))
    mode = draw(st.sampled_from(modes))
    if mode == "constant":
        u = np.full(shape, draw(st.floats(0.0, 1.0, **_FINITE)))
    else:
        rng = np.random.default_rng(draw(_SEED))
        if mode == "smooth":
            u = resize_bilinear(rng.random((*shape[:2], 2, 2)), shape[2], shape[3])
        else:
            u = rng.random(shape)
    if log:
        return np.exp(math.log(low) + (math.log(high) - math.log(low)) * u)
    return low + (high - low) * u


def images(batch: int, channels: int, height: int, width: int) -> st.SearchStrategy[np.ndarray]:
    """``(B, C, H, W)`` images in [0, 1]."""
    return fields((batch, channels, height, width), 0.0, 1.0)


def depth_maps(
    batch: int, height: int, width: int, min_depth: float = 0.1, max_depth: float = 100.0
) -> st.SearchStrategy[np.ndarray]:
    """``(B, 1, H, W)`` z-depth in metres, log-uniform in ``[min_depth, max_depth]`` (0.1 .. 100 m)."""
    return fields((batch, 1, height, width), min_depth, max_depth, log=True)


def disparities(batch: int, height: int, width: int) -> st.SearchStrategy[np.ndarray]:
    """``(B, 1, H, W)`` sigmoid outputs in [0, 1] (the depth network's raw disparity)."""
    return fields((batch, 1, height, width), 0.0, 1.0)


def _vectors(batch: int, bound: float) -> st.SearchStrategy[np.ndarray]:
    component = st.floats(-bound, bound, **_FINITE)
    return st.lists(st.tuples(component, component, component), min_size=batch, max_size=batch).map(
        lambda rows: np.array(rows, dtype=np.float64).reshape(batch, 3)
    )


def axisangles(batch: int, max_angle: float = 0.3) -> st.SearchStrategy[np.ndarray]:
    """``(B, 3)`` rotation vectors with ``|w| <= max_angle`` radians (shrinks to exactly zero rotation)."""
    return _vectors(batch, max_angle / math.sqrt(3.0))


def translations(batch: int, max_translation: float = 3.0) -> st.SearchStrategy[np.ndarray]:
    """``(B, 3)`` translations in metres, each component in ``[-max_translation, max_translation]``."""
    return _vectors(batch, max_translation)


def poses(batch: int, max_angle: float = 0.3, max_translation: float = 3.0) -> st.SearchStrategy[np.ndarray]:
    """``(B, 4, 4)`` rigid transforms ``T_{s<-t}`` (Rodrigues rotation, translation in metres)."""
    return st.tuples(axisangles(batch, max_angle), translations(batch, max_translation)).map(
        lambda wt: pose_to_matrix(*wt)
    )


@st.composite
def intrinsics(
    draw: st.DrawFn,
    batch: int,
    height: int,
    width: int,
    min_focal: float = 0.3,
    max_focal: float = 1.5,
    max_offset: float = 0.1,
    max_skew: float = 0.05,
) -> np.ndarray:
    """``(B, 3, 3)`` pinhole ``K = [[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.

    ``fx, fy`` in ``[min_focal W, max_focal W]``; principal point within ``max_offset`` (fraction of the size)
    of the image centre ``((W-1)/2, (H-1)/2)``; skew ``s`` in ``[-max_skew W, max_skew W]`` (shrinks to 0).
    """
    focal = st.floats(min_focal * width, max_focal * width, **_FINITE)
    offset = st.floats(-max_offset, max_offset, **_FINITE)
    skew = st.one_of(st.just(0.0), st.floats(-max_skew * width, max_skew * width, **_FINITE))
    rows = draw(st.lists(st.tuples(focal, focal, offset, offset, skew), min_size=batch, max_size=batch))
    K = np.zeros((batch, 3, 3))
    for b, (fx, fy, dx, dy, s) in enumerate(rows):
        K[b] = [[fx, s, (width - 1) / 2 + dx * width], [0.0, fy, (height - 1) / 2 + dy * height], [0, 0, 1]]
    return K


@st.composite
def pixel_coordinates(
    draw: st.DrawFn, batch: int, height: int, width: int, out_height: int, out_width: int, margin: float = 1.5
) -> np.ndarray:
    """``(B, 2, Ho, Wo)`` sample coordinates (u, v) in ``[-margin, W - 1 + margin] x [-margin, H - 1 +
    margin]``.

    Modes: ``"random"`` (i.i.d.), ``"integer"`` (exact pixel centres, where bilinear weights are 0 / 1) and
    ``"shift"`` (the pixel grid shifted by one drawn offset, like a translation).
    """
    mode = draw(st.sampled_from(["shift", "integer", "random"]))
    shape = (batch, out_height, out_width)
    rng = np.random.default_rng(draw(_SEED))
    lo_u, hi_u, lo_v, hi_v = -margin, width - 1 + margin, -margin, height - 1 + margin
    if mode == "shift":
        du = draw(st.floats(-margin, margin, **_FINITE))
        dv = draw(st.floats(-margin, margin, **_FINITE))
        v, u = np.meshgrid(
            np.linspace(0, height - 1, out_height), np.linspace(0, width - 1, out_width), indexing="ij"
        )
        shifted = np.stack([np.broadcast_to(u + du, shape), np.broadcast_to(v + dv, shape)], axis=1)
        return shifted + 0.0  # no -0.0 in counterexamples
    u = lo_u + (hi_u - lo_u) * rng.random(shape)
    v = lo_v + (hi_v - lo_v) * rng.random(shape)
    if mode == "integer":
        u, v = np.round(u), np.round(v)
    return np.stack([u, v], axis=1) + 0.0  # no -0.0 (np.round(-0.3)) in counterexamples


def _padding() -> st.SearchStrategy[str]:
    return st.sampled_from(["zeros", "border"])


def _rho() -> st.SearchStrategy[float]:
    return st.one_of(st.just(0.85), st.floats(0.0, 1.0, **_FINITE))


# --------------------------------------------------------------------------------------------- camera


@st.composite
def pixel_grid_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``camera.pixel_grid``."""
    return {"height": draw(st.integers(1, 12)), "width": draw(st.integers(1, 12))}


@st.composite
def _camera_case(
    draw: st.DrawFn, max_angle: float, max_translation: float, min_depth: float, max_depth: float
):
    B, H, W = draw(shapes())
    K = draw(intrinsics(B, H, W))
    return (
        B,
        H,
        W,
        K,
        draw(poses(B, max_angle, max_translation)),
        draw(depth_maps(B, H, W, min_depth, max_depth)),
    )


@st.composite
def backproject_inputs(draw: st.DrawFn, min_depth: float = 0.1, max_depth: float = 100.0) -> dict[str, Any]:
    """Inputs of ``camera.backproject``: ``depth``, ``K_inv`` (the inverse of a drawn pinhole ``K``)."""
    B, H, W = draw(shapes())
    return {
        "depth": draw(depth_maps(B, H, W, min_depth, max_depth)),
        "K_inv": np.linalg.inv(draw(intrinsics(B, H, W))),
    }


@st.composite
def transform_points_inputs(
    draw: st.DrawFn, max_angle: float = 0.3, max_translation: float = 3.0
) -> dict[str, Any]:
    """Inputs of ``camera.transform_points``: ``points`` (in [-10, 10] m), ``T``."""
    B, H, W = draw(shapes())
    return {
        "points": draw(fields((B, 3, H, W), -10.0, 10.0)),
        "T": draw(poses(B, max_angle, max_translation)),
    }


@st.composite
def project_inputs(
    draw: st.DrawFn,
    max_angle: float = 0.3,
    max_translation: float = 3.0,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
) -> dict[str, Any]:
    """Inputs of ``camera.project``: backprojected ``points`` of a drawn depth map, ``K``, ``T``."""
    *_, K, T, depth = draw(_camera_case(max_angle, max_translation, min_depth, max_depth))
    return {"points": backproject(depth, np.linalg.inv(K)), "K": K, "T": T}


@st.composite
def rotation_from_axisangle_inputs(draw: st.DrawFn, max_angle: float = math.pi) -> dict[str, Any]:
    """Inputs of ``camera.rotation_from_axisangle``: from tiny angles (the Taylor branch) to ``max_angle``."""
    B = draw(st.integers(1, 4))
    scale = draw(st.sampled_from([1.0, 1e-4, 1e-2]))  # 1e-4: |w|^2 around the 1e-8 branch threshold
    return {"axisangle": draw(axisangles(B, max_angle * scale))}


@st.composite
def pose_to_matrix_inputs(
    draw: st.DrawFn, max_angle: float = 0.3, max_translation: float = 3.0
) -> dict[str, Any]:
    """Inputs of ``camera.pose_to_matrix``: ``axisangle``, ``translation``, ``invert``."""
    B = draw(st.integers(1, 4))
    return {
        "axisangle": draw(axisangles(B, max_angle)),
        "translation": draw(translations(B, max_translation)),
        "invert": draw(st.booleans()),
    }


@st.composite
def scale_intrinsics_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``camera.scale_intrinsics``: ``K``, ``sx``, ``sy`` in [0.1, 4]."""
    B, H, W = draw(shapes())
    factor = st.floats(0.1, 4.0, **_FINITE)
    return {"K": draw(intrinsics(B, H, W)), "sx": draw(factor), "sy": draw(factor)}


@st.composite
def crop_intrinsics_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``camera.crop_intrinsics``: ``K``, integer ``top``, ``left``."""
    B, H, W = draw(shapes())
    return {
        "K": draw(intrinsics(B, H, W)),
        "top": draw(st.integers(0, H - 1)),
        "left": draw(st.integers(0, W - 1)),
    }


@st.composite
def _depth_range(draw: st.DrawFn) -> tuple[float, float]:
    if draw(st.booleans()):
        return 0.1, 100.0
    lo = draw(st.floats(0.01, 1.0, **_FINITE))
    return lo, draw(st.floats(2.0 * lo, 200.0, **_FINITE))


@st.composite
def disp_to_depth_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``camera.disp_to_depth``: ``disp``, ``min_depth``, ``max_depth``."""
    B, H, W = draw(shapes())
    lo, hi = draw(_depth_range())
    return {"disp": draw(disparities(B, H, W)), "min_depth": lo, "max_depth": hi}


# ----------------------------------------------------------------------------------------------- warp


@st.composite
def bilinear_sample_inputs(draw: st.DrawFn, margin: float = 1.5) -> dict[str, Any]:
    """Inputs of ``warp.bilinear_sample``: ``image`` (1-3 channels), ``pix``, ``padding``."""
    B, H, W = draw(shapes())
    C = draw(st.integers(1, 3))
    Ho, Wo = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    return {
        "image": draw(images(B, C, H, W)),
        "pix": draw(pixel_coordinates(B, H, W, Ho, Wo, margin)),
        "padding": draw(_padding()),
    }


@st.composite
def view_synthesis_inputs(
    draw: st.DrawFn,
    max_angle: float = 0.3,
    max_translation: float = 3.0,
    min_depth: float = 0.1,
    max_depth: float = 100.0,
) -> dict[str, Any]:
    """Inputs of ``warp.view_synthesis``: ``source``, ``depth``, ``K``, ``T``, ``padding``."""
    B, H, W, K, T, depth = draw(_camera_case(max_angle, max_translation, min_depth, max_depth))
    return {"source": draw(images(B, 3, H, W)), "depth": depth, "K": K, "T": T, "padding": draw(_padding())}


@st.composite
def resize_bilinear_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``warp.resize_bilinear``: ``x`` of any size >= 1, output ``height``, ``width`` (up or
    down)."""
    B, h, w = draw(shapes(min_height=1, min_width=1))
    C = draw(st.integers(1, 3))
    return {
        "x": draw(fields((B, C, h, w), -1.0, 1.0)),
        "height": draw(st.integers(1, 16)),
        "width": draw(st.integers(1, 16)),
    }


# ---------------------------------------------------------------------------------------- photometric


@st.composite
def _image_pair(draw: st.DrawFn, lead: tuple[int, ...], H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """Two images: independent, equal, or the second a small perturbation of the first (SSIM near 1)."""
    C = 3
    x = draw(fields((int(np.prod(lead)), C, H, W), 0.0, 1.0)).reshape(*lead, C, H, W)
    mode = draw(st.sampled_from(["perturbed", "equal", "independent"]))
    if mode == "equal":
        return x, x.copy()
    if mode == "independent":
        return x, draw(fields((int(np.prod(lead)), C, H, W), 0.0, 1.0)).reshape(x.shape)
    noise = np.random.default_rng(draw(_SEED)).normal(0.0, draw(st.sampled_from([1e-2, 1e-4])), x.shape)
    return x, np.clip(x + noise, 0.0, 1.0)


@st.composite
def ssim_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``photometric.ssim``: ``x``, ``y``."""
    B, H, W = draw(shapes())
    x, y = draw(_image_pair((B,), H, W))
    return {"x": x, "y": y}


@st.composite
def photometric_error_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``photometric.photometric_error``: ``target``, ``pred``, ``rho``."""
    B, H, W = draw(shapes())
    x, y = draw(_image_pair((B,), H, W))
    return {"target": x, "pred": y, "rho": draw(_rho())}


@st.composite
def min_reprojection_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``photometric.min_reprojection``; includes exact ties (a warped source equal to its unwarped
    source, or a static source equal to the target) and ``sources=None``."""
    B, H, W = draw(shapes())
    S = draw(st.integers(1, 3))
    target = draw(images(B, 3, H, W))
    warped = draw(fields((B * S, 3, H, W), 0.0, 1.0)).reshape(B, S, 3, H, W)
    mode = draw(st.sampled_from(["independent", "none", "tie", "static"]))
    if mode == "none":
        sources = None
    elif mode == "tie":
        sources = warped.copy()  # identity == reprojection everywhere: every pixel is masked
    elif mode == "static":
        sources = np.repeat(target[:, None], S, axis=1)  # identity error 0
    else:
        sources = draw(fields((B * S, 3, H, W), 0.0, 1.0)).reshape(B, S, 3, H, W)
    return {"target": target, "warped": warped, "sources": sources, "rho": draw(_rho())}


@st.composite
def smoothness_loss_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``smoothness.smoothness_loss``: ``disp`` (inverse depth in [0.01, 10]), ``image``."""
    B, H, W = draw(shapes())
    return {"disp": draw(fields((B, 1, H, W), 0.01, 10.0, log=True)), "image": draw(images(B, 3, H, W))}


# ------------------------------------------------------------------------------------------ objective


@st.composite
def _disp_pyramid(draw: st.DrawFn, B: int, H: int, W: int, n_scales: int) -> list[np.ndarray]:
    """Sigmoid outputs at ``H / 2^i`` (rounded up), finest first, as a decoder emits them."""
    return [draw(disparities(B, -(-H // 2**i), -(-W // 2**i))) for i in range(n_scales)]


@st.composite
def upsampled_depths_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.upsampled_depths``."""
    B, H, W = draw(shapes())
    lo, hi = draw(_depth_range())
    disps = draw(_disp_pyramid(B, H, W, draw(st.integers(1, 4))))
    return {"disps": disps, "height": H, "width": W, "min_depth": lo, "max_depth": hi}


@st.composite
def normalise_depth_scale_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.normalise_depth_scale``: ``(n_scales, B, 1, H, W)`` inverse depths, a depth."""
    B, H, W = draw(shapes())
    n = draw(st.integers(1, 4))
    inv = 1.0 / draw(depth_maps(n * B, H, W)).reshape(n, B, 1, H, W)
    return {"inv_depths": inv, "mean_depth": draw(st.floats(0.1, 50.0, **_FINITE))}


@st.composite
def warp_depths_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.warp_depths``: those of ``upsampled_depths`` and a ``depth_scale`` (0: off)."""
    kwargs = draw(upsampled_depths_inputs())
    return {**kwargs, "depth_scale": draw(st.sampled_from([0.0, 0.5, 3.0, 20.0]))}


@st.composite
def synthesize_targets_inputs(
    draw: st.DrawFn, max_angle: float = 0.3, max_translation: float = 3.0
) -> dict[str, Any]:
    """Inputs of ``objective.synthesize_targets``: ``(B, S)`` sources and poses, ``(n_scales, B)`` depths."""
    B, H, W = draw(shapes(max_batch=2))
    S, n = draw(st.integers(1, 2)), draw(st.integers(1, 3))
    T = np.stack([draw(poses(B, max_angle, max_translation)) for _ in range(S)], axis=1)
    depths = draw(depth_maps(n * B, H, W)).reshape(n, B, 1, H, W)
    return {
        "sources": draw(images(B * S, 3, H, W)).reshape(B, S, 3, H, W),
        "depths": depths,
        "K": draw(intrinsics(B, H, W)),
        "T": T,
        "padding": draw(_padding()),
    }


@st.composite
def depth_loss_inputs(
    draw: st.DrawFn, max_angle: float = 0.3, max_translation: float = 3.0, n_scales: int | None = None
) -> dict[str, Any]:
    """Inputs of ``objective.depth_loss`` (every argument, including the switches)."""
    B, H, W = draw(shapes(max_batch=2))
    S = draw(st.integers(1, 2))
    n = n_scales if n_scales is not None else draw(st.integers(1, 4))
    lo, hi = draw(_depth_range())
    T = np.stack([draw(poses(B, max_angle, max_translation)) for _ in range(S)], axis=1)
    return {
        "target": draw(images(B, 3, H, W)),
        "sources": draw(images(B * S, 3, H, W)).reshape(B, S, 3, H, W),
        "disps": draw(_disp_pyramid(B, H, W, n)),
        "K": draw(intrinsics(B, H, W)),
        "T": T,
        "rho": draw(_rho()),
        "smoothness_weight": draw(st.sampled_from([1e-3, 1.0, 0.0])),
        "min_depth": lo,
        "max_depth": hi,
        "padding": draw(_padding()),
        "automask": draw(st.booleans()),
        "depth_scale": draw(st.sampled_from([0.0, 0.0, 3.0])),
    }


@st.composite
def stc_map_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.stc_map``: ``(N, 3, H, W)`` context / working syntheses, ``rho``."""
    B, H, W = draw(shapes())
    x, y = draw(_image_pair((B,), H, W))
    return {"synth_context": x, "synth_working": y, "rho": draw(_rho())}


@st.composite
def crop_window_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.crop_window``: ``height``, ``width`` (1 .. 200), ``rng``."""
    return {"height": draw(st.integers(1, 200)), "width": draw(st.integers(1, 200)), "rng": draw(seeds())}


@st.composite
def stc_loss_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.stc_loss``: ``(n_s, n_scales, B, 1, H, W)`` maps, ``rng``, ``crop``."""
    n_s, n = draw(st.integers(1, 2)), draw(st.integers(1, 4))
    B, H, W = draw(shapes(min_height=1, min_width=1))
    maps = draw(fields((n_s * n * B, 1, H, W), 0.0, 1.0)).reshape(n_s, n, B, 1, H, W)
    return {"stc_maps": maps, "rng": draw(seeds()), "crop": draw(st.booleans())}


@st.composite
def total_loss_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``objective.total_loss``."""
    value = st.floats(0.0, 10.0, **_FINITE)
    return {"task_loss": draw(value), "stc": draw(value), "beta": draw(st.one_of(st.just(0.1), value))}


# --------------------------------------------------------------------------------------------- memory


@st.composite
def reservoir_slot_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``memory.reservoir_slot``."""
    return {"n_seen": draw(st.integers(0, 1000)), "capacity": draw(st.integers(0, 50)), "rng": draw(seeds())}


@st.composite
def ema_alpha_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``memory.ema_alpha``."""
    return {
        "step": draw(st.integers(0, 10**6)),
        "alpha": draw(st.one_of(st.just(0.999), st.floats(0.0, 1.0))),
    }


@st.composite
def _state_dicts(draw: st.DrawFn) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    shapes_ = {"conv.weight": (2, 3, 3, 3), "bn.running_mean": (2,), "fc.bias": (4,)}
    rng = np.random.default_rng(draw(_SEED))
    context = {k: rng.normal(size=s) for k, s in shapes_.items()}
    working = {k: rng.normal(size=s) for k, s in shapes_.items()}
    context["bn.num_batches_tracked"] = np.array(draw(st.integers(0, 100)))
    working["bn.num_batches_tracked"] = np.array(draw(st.integers(0, 100)))
    return context, working


@st.composite
def ema_update_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``memory.ema_update``: two state dicts (float weights and an integer buffer), ``alpha_n``."""
    context, working = draw(_state_dicts())
    return {"context": context, "working": working, "alpha_n": draw(st.floats(0.0, 1.0))}


@st.composite
def ema_step_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``memory.ema_step``."""
    context, working = draw(_state_dicts())
    return {
        "context": context,
        "working": working,
        "step": draw(st.integers(0, 5000)),
        "rng": draw(seeds()),
        "alpha": draw(st.one_of(st.just(0.999), st.floats(0.0, 1.0))),
        "nu": draw(st.sampled_from([0.05, 0.5, 1.0, 0.0])),
    }


# -------------------------------------------------------------------------------------------- metrics


@st.composite
def depth_errors_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``metrics.depth_errors``: GT with invalid pixels (0, negative, NaN, inf, out of range) and at
    least one valid pixel inside the crop per image; a positive prediction; crop None / "garg" / fractions."""
    B, H, W = draw(shapes(max_height=12, max_width=14))
    lo, hi = draw(st.sampled_from([(1e-3, 80.0), (0.1, 10.0), (0.5, 200.0)]))
    gt = draw(depth_maps(B, H, W, lo / 2, hi * 1.5))
    rng = np.random.default_rng(draw(_SEED))
    invalid = rng.random(gt.shape) < draw(st.sampled_from([0.0, 0.3]))
    gt[invalid] = rng.choice([0.0, -1.0, np.nan, np.inf], size=int(invalid.sum()))
    crop = draw(st.sampled_from([None, "garg", (0.25, 1.0, 0.0, 0.75)]))
    top, _, left, _ = GARG_CROP if crop == "garg" else (crop or (0.0, 1.0, 0.0, 1.0))
    gt[:, 0, int(top * H), int(left * W)] = math.sqrt(lo * hi)  # one valid pixel per image inside the crop
    pred = draw(depth_maps(B, H, W, 0.05, 150.0))
    return {
        "gt": gt,
        "pred": pred,
        "min_depth": lo,
        "max_depth": hi,
        "median_scaling": draw(st.booleans()),
        "crop": crop,
    }


@st.composite
def valid_mask_inputs(draw: st.DrawFn) -> dict[str, Any]:
    """Inputs of ``metrics.valid_mask``: the GT, range and crop of :func:`depth_errors_inputs`."""
    case = draw(depth_errors_inputs())
    return {key: case[key] for key in ("gt", "min_depth", "max_depth", "crop")}


@st.composite
def task_matrices(draw: st.DrawFn, min_tasks: int = 1, max_tasks: int = 5) -> np.ndarray:
    """``(n_t, n_t)`` task-wise matrices: values in [0, 10] on and below the diagonal, NaN above."""
    n = draw(st.integers(min_tasks, max_tasks))
    A = draw(fields((n, n), 0.0, 10.0))
    A[np.triu_indices(n, 1)] = np.nan
    return A


def _matrix_inputs(min_tasks: int, with_direction: bool = False) -> Callable[[], st.SearchStrategy[dict]]:
    def inputs() -> st.SearchStrategy[dict]:
        if with_direction:
            return st.fixed_dictionaries({"A": task_matrices(min_tasks), "lower_is_better": st.booleans()})
        return st.fixed_dictionaries({"A": task_matrices(min_tasks)})

    return inputs


#: ``"module.function"`` -> strategy factory drawing that reference function's keyword arguments.
INPUTS: dict[str, Callable[..., st.SearchStrategy[dict[str, Any]]]] = {
    "camera.pixel_grid": pixel_grid_inputs,
    "camera.backproject": backproject_inputs,
    "camera.transform_points": transform_points_inputs,
    "camera.project": project_inputs,
    "camera.rotation_from_axisangle": rotation_from_axisangle_inputs,
    "camera.pose_to_matrix": pose_to_matrix_inputs,
    "camera.scale_intrinsics": scale_intrinsics_inputs,
    "camera.crop_intrinsics": crop_intrinsics_inputs,
    "camera.disp_to_depth": disp_to_depth_inputs,
    "warp.bilinear_sample": bilinear_sample_inputs,
    "warp.view_synthesis": view_synthesis_inputs,
    "warp.resize_bilinear": resize_bilinear_inputs,
    "photometric.ssim": ssim_inputs,
    "photometric.photometric_error": photometric_error_inputs,
    "photometric.min_reprojection": min_reprojection_inputs,
    "smoothness.smoothness_loss": smoothness_loss_inputs,
    "objective.upsampled_depths": upsampled_depths_inputs,
    "objective.normalise_depth_scale": normalise_depth_scale_inputs,
    "objective.warp_depths": warp_depths_inputs,
    "objective.synthesize_targets": synthesize_targets_inputs,
    "objective.depth_loss": depth_loss_inputs,
    "objective.stc_map": stc_map_inputs,
    "objective.crop_window": crop_window_inputs,
    "objective.stc_loss": stc_loss_inputs,
    "objective.total_loss": total_loss_inputs,
    "memory.reservoir_slot": reservoir_slot_inputs,
    "memory.ema_alpha": ema_alpha_inputs,
    "memory.ema_update": ema_update_inputs,
    "memory.ema_step": ema_step_inputs,
    "metrics.depth_errors": depth_errors_inputs,
    "metrics.valid_mask": valid_mask_inputs,
    "metrics.final_average": _matrix_inputs(1),
    "metrics.overall_average": _matrix_inputs(1),
    "metrics.plasticity": _matrix_inputs(1),
    "metrics.stability": _matrix_inputs(2),
    "metrics.spto": _matrix_inputs(2),
    "metrics.backward_transfer": _matrix_inputs(2, with_direction=True),
    "metrics.forgetting": _matrix_inputs(2, with_direction=True),
}
