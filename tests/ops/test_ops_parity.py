"""ops == reference for every public function, on hypothesis inputs (tolerances: see ops_helpers)."""

from __future__ import annotations

import pytest
import torch
from ops_helpers import (
    DEVICES,
    DTYPES,
    MAX_EXAMPLES,
    compare_depth_errors,
    compare_depth_loss,
    compare_min_reprojection,
    compare_project,
    compare_synthesize_targets,
    compare_view_synthesis,
    tol,
)

from minidepthcl import ops
from minidepthcl.testing import INPUTS, assert_close, assert_matches_reference

#: name -> (f64 tolerance, f32 tolerance) or a comparator factory ``dtype -> compare``.
SPECIAL = {
    "camera.project": compare_project,
    "warp.view_synthesis": compare_view_synthesis,
    "objective.synthesize_targets": compare_synthesize_targets,
    "photometric.min_reprojection": compare_min_reprojection,
    "objective.depth_loss": compare_depth_loss,
    "metrics.depth_errors": compare_depth_errors,
}
F32_TOLERANCE = {
    "photometric.ssim": 1e-3,
    "photometric.photometric_error": 2e-4,
    "objective.stc_map": 2e-4,
}
FEWER_EXAMPLES = {"objective.depth_loss": 25, "photometric.min_reprojection": 30, "photometric.ssim": 30}


def _ops_function(name: str):
    module, func = name.split(".")
    return getattr(getattr(ops, module), func)


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", DTYPES, ids=str)
@pytest.mark.parametrize("name", sorted(INPUTS))
def test_matches_reference(name: str, dtype: torch.dtype, device: str) -> None:
    compare = SPECIAL[name](dtype) if name in SPECIAL else None
    t = tol(dtype, 1e-10, F32_TOLERANCE.get(name, 1e-5))
    assert_matches_reference(
        _ops_function(name),
        name,
        backend="torch",
        dtype=dtype,
        device=device,
        rtol=t,
        atol=t,
        compare=compare,
        max_examples=FEWER_EXAMPLES.get(name, MAX_EXAMPLES),
        # pixel_grid makes its own tensor: ask for the dtype / device under test (keyword-only extras).
        extra_kwargs={"dtype": dtype, "device": device} if name == "camera.pixel_grid" else None,
        match_messages=True,
    )


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
def test_depth_loss_paper_configuration(dtype: torch.dtype) -> None:
    """Four scales, two sources, automasking on, the paper's rho and lambda: the configuration training
    uses."""
    assert_matches_reference(
        ops.objective.depth_loss,
        "objective.depth_loss",
        backend="torch",
        dtype=dtype,
        compare=compare_depth_loss(dtype),
        max_examples=10,
        strategy_kwargs={"n_scales": 4},
    )


@pytest.mark.parametrize(
    "name", ["warp.view_synthesis", "objective.synthesize_targets", "objective.depth_loss"]
)
def test_debug_mode_path_matches_reference(name: str) -> None:
    """In debug mode the composite functions take the reference's per-scale / per-source route: same
    values."""
    compare = SPECIAL[name](torch.float64)
    with ops.debug_mode():
        assert_matches_reference(
            _ops_function(name), name, backend="torch", compare=compare, max_examples=10, match_messages=True
        )


def test_stc_map_accepts_leading_dimensions() -> None:
    """Extra over the reference: ``(n_s, n_scales, B, C, H, W)`` in one call equals the flattened call."""
    g = torch.Generator().manual_seed(0)
    a, b = (
        torch.rand(2, 4, 3, 3, 5, 6, generator=g, dtype=torch.float64),
        torch.rand(2, 4, 3, 3, 5, 6, generator=g),
    )
    b = b.double()
    batched = ops.objective.stc_map(a, b)
    flat = ops.objective.stc_map(a.flatten(0, 2), b.flatten(0, 2))
    assert batched.shape == (2, 4, 3, 1, 5, 6)
    assert_close(batched.flatten(0, 2).numpy(), flat.numpy(), 0, 0)
    with pytest.raises(ValueError, match="leading dimensions"):
        ops.objective.stc_map(a, b[:1])


@pytest.mark.parametrize("dtype", DTYPES, ids=str)
@pytest.mark.parametrize(("H", "W"), [(48, 160), (2, 3), (5, 7), (9, 4)])
@pytest.mark.parametrize("seed", range(4))
def test_stc_loss_in_windows_is_bitwise_the_composition(
    dtype: torch.dtype, H: int, W: int, seed: int
) -> None:
    """The windowed STC (what training runs) equals ``stc_loss(stc_map(...))`` exactly: the value and the
    working model's gradient, windows at the image edges included (small maps put them there)."""
    import numpy as np

    g = torch.Generator().manual_seed(seed)
    context = torch.rand(2, 4, 3, 3, H, W, generator=g, dtype=dtype)
    working = torch.rand(2, 4, 3, 3, H, W, generator=g, dtype=dtype).requires_grad_()
    composed = ops.objective.stc_loss(ops.objective.stc_map(context, working), np.random.default_rng(seed))
    windowed = ops.objective.stc_loss_in_windows(context, working, np.random.default_rng(seed))
    assert torch.equal(composed, windowed)
    (grad_composed,) = torch.autograd.grad(composed, working)
    (grad_windowed,) = torch.autograd.grad(windowed, working)
    assert torch.equal(grad_composed, grad_windowed)
    no_crop = ops.objective.stc_loss_in_windows(context, working, crop=False)
    assert torch.equal(no_crop, ops.objective.stc_map(context, working).mean())
