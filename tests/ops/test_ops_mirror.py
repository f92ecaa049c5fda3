"""ops mirrors the reference: every public function of every reference module, same parameters, same order.

Documented extras (the only differences allowed):

* keyword-only parameters: ``camera.pixel_grid(..., *, device=None, dtype=None)``;
* functions: ``warp.synthesis_grid`` (the batched projection shared by view synthesis and
  ``objective.synthesize_targets``), ``memory.ema_update_`` / ``memory.ema_step_`` (in place, on modules or
  state dicts: what the trainer uses), ``objective.stc_loss_in_windows`` (``stc_loss`` of ``stc_map``, the map
  computed inside Algorithm 1's windows only).
"""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

MODULES = ["camera", "warp", "photometric", "smoothness", "objective", "memory", "metrics"]
EXTRA_FUNCTIONS = {
    "warp": {"synthesis_grid"},
    "memory": {"ema_update_", "ema_step_"},
    "objective": {"stc_loss_in_windows"},
}
EXTRA_KEYWORD_ONLY = {("camera", "pixel_grid"): {"device", "dtype"}}


def _public_functions(module) -> dict[str, object]:
    return {
        name: fn
        for name, fn in vars(module).items()
        if inspect.isfunction(fn)
        and not name.startswith("_")
        and fn.__module__.startswith("minidepthcl.")
        and (fn.__module__ == module.__name__ or name in getattr(module, "__all__", ()))
    }


def _modules(name: str):
    return importlib.import_module(f"minidepthcl.reference.{name}"), importlib.import_module(
        f"minidepthcl.ops.{name}"
    )


@pytest.mark.parametrize("module", MODULES)
def test_every_reference_function_is_mirrored_with_the_same_parameters(module: str) -> None:
    ref, mirror = _modules(module)
    ref_functions = {n: f for n, f in _public_functions(ref).items() if f.__module__ == ref.__name__}
    assert ref_functions, module
    for name, ref_fn in ref_functions.items():
        assert hasattr(mirror, name), f"ops.{module}.{name} is missing"
        ref_params = list(inspect.signature(ref_fn).parameters.values())
        ops_params = [
            p
            for p in inspect.signature(getattr(mirror, name)).parameters.values()
            if p.name not in EXTRA_KEYWORD_ONLY.get((module, name), set())
        ]
        assert [p.name for p in ops_params] == [p.name for p in ref_params], f"ops.{module}.{name}"
        assert [p.kind for p in ops_params] == [p.kind for p in ref_params], f"ops.{module}.{name}"
        assert [p.default for p in ops_params] == [p.default for p in ref_params], f"ops.{module}.{name}"
    for name, extra in EXTRA_KEYWORD_ONLY.items():
        if name[0] == module:
            params = inspect.signature(getattr(mirror, name[1])).parameters
            assert all(params[p].kind is inspect.Parameter.KEYWORD_ONLY for p in extra)


@pytest.mark.parametrize("module", MODULES)
def test_no_undocumented_extras(module: str) -> None:
    ref, mirror = _modules(module)
    extras = set(_public_functions(mirror)) - set(_public_functions(ref))
    assert extras == EXTRA_FUNCTIONS.get(module, set()), f"undocumented extras in ops.{module}: {extras}"
    assert set(mirror.__all__) >= set(_public_functions(ref)), "every mirrored name is in __all__"


def test_constants_are_the_reference_constants() -> None:
    from minidepthcl.ops import camera, metrics, photometric
    from minidepthcl.reference import camera as rcam
    from minidepthcl.reference import metrics as rmet
    from minidepthcl.reference import photometric as rphot

    assert camera.PROJECTION_EPS is rcam.PROJECTION_EPS
    assert (photometric.SSIM_C1, photometric.SSIM_C2) == (rphot.SSIM_C1, rphot.SSIM_C2)
    assert metrics.METRIC_NAMES is rmet.METRIC_NAMES
    assert metrics.LOWER_IS_BETTER is rmet.LOWER_IS_BETTER
    assert metrics.GARG_CROP is rmet.GARG_CROP


def test_scalar_functions_are_shared_not_copied() -> None:
    """Random and scalar decisions are the reference's own functions (same draws from the same generator)."""
    from minidepthcl import ops
    from minidepthcl.reference import memory, metrics, objective

    assert ops.objective.crop_window is objective.crop_window
    assert ops.memory.reservoir_slot is memory.reservoir_slot
    assert ops.memory.ema_alpha is memory.ema_alpha
    for name in ("final_average", "overall_average", "stability", "plasticity", "spto", "forgetting"):
        assert getattr(ops.metrics, name) is getattr(metrics, name)


@pytest.mark.parametrize(
    "module",
    [
        *(f"minidepthcl.ops.{m}" for m in MODULES),
        "minidepthcl.ops",
        "minidepthcl.ops._debug",
        "minidepthcl.testing",
        "minidepthcl.testing.strategies",
        "minidepthcl.testing.oracle",
    ],
)
def test_docstring_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0
