"""Torch mirror of :mod:`minidepthcl.reference.memory` (reservoir slot, EMA context model; Method, eq. ema).

:func:`reservoir_slot` and :func:`ema_alpha` are scalar decisions on the NumPy generator and are re-exported
from the reference unchanged. The EMA itself runs in place on the context model's tensors:

* :func:`ema_update_` / :func:`ema_step_` (extras, the ones the trainer uses) take an ``nn.Module`` (its
  parameters and buffers) or a state dict of tensors and update the context **in place** under
  ``torch.no_grad()``, with one fused ``torch._foreach_lerp_`` over all floating-point tensors; non-float
  buffers (BatchNorm's ``num_batches_tracked``) are copied from the working
  model.
* :func:`ema_update` / :func:`ema_step` mirror the reference's out-of-place signatures on state dicts of
  tensors (a new dict; the inputs are not modified).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import Tensor, nn

from minidepthcl.ops._debug import all_finite, debug_enabled
from minidepthcl.reference._checks import (
    check_finite,
    check_generator,
    check_nonnegative_int,
    check_unit_interval,
)
from minidepthcl.reference.memory import ema_alpha, reservoir_slot

__all__ = ["ema_alpha", "ema_step", "ema_step_", "ema_update", "ema_update_", "reservoir_slot"]

State = nn.Module | Mapping[str, Tensor]


def _tensors(name: str, state: State) -> dict[str, Tensor]:
    if isinstance(state, nn.Module):
        return {**dict(state.named_parameters()), **dict(state.named_buffers())}
    if not isinstance(state, Mapping):
        raise TypeError(f"{name}: expected a dict of arrays (a state dict), got {type(state).__name__}")
    return dict(state)


def _check_state_dicts(context: State, working: State) -> tuple[list[Tensor], list[Tensor], list[tuple]]:
    """The reference's ``_check_state_dicts`` (same messages); returns (float ctx, float wm, non-float
    pairs)."""
    ctx, wm = _tensors("context", context), _tensors("working", working)
    missing = [k for k in wm if k not in ctx]
    extra = [k for k in ctx if k not in wm]
    if missing or extra:
        raise ValueError(
            f"context, working: keys differ; missing from context: {missing}, extra in context: {extra}"
        )
    float_ctx, float_wm, other = [], [], []
    for key, c in ctx.items():
        w = wm[key]
        if tuple(c.shape) != tuple(w.shape):
            raise ValueError(
                f"working[{key!r}]: expected shape {tuple(c.shape)} (as in context), got {tuple(w.shape)}"
            )
        c_float, w_float = c.is_floating_point(), w.is_floating_point()
        if c_float != w_float:
            raise ValueError(
                f"working[{key!r}]: dtype {w.dtype} does not match context dtype {c.dtype} "
                "(both floating point or both not)"
            )
        if c_float:
            if debug_enabled():
                check_finite(f"context[{key!r}]", all_finite(c))
                check_finite(f"working[{key!r}]", all_finite(w))
            float_ctx.append(c)
            # lerp needs matching dtypes and devices (e.g. a float64 context of a float32 working model).
            float_wm.append(w if (w.dtype, w.device) == (c.dtype, c.device) else w.to(c))
        else:
            other.append((c, w))
    return float_ctx, float_wm, other


def ema_update_(context: State, working: State, alpha_n: float) -> State:
    """In-place EMA step: ``theta_CM <- alpha_n theta_CM + (1 - alpha_n) theta_WM`` (eq. ema).

    Same rule as :func:`minidepthcl.reference.memory.ema_update` on floating-point parameters and buffers; the
    arithmetic runs in the context tensors' dtype (the reference mixes in float64, then rounds to that dtype).

    Args:
        context: the context model (``nn.Module``: parameters and buffers) or its state dict of tensors
            (``module.state_dict()`` shares storage with the module, so updating it updates the module).
        working: the working model or its state dict, same names, shapes and float-ness.
        alpha_n: EMA coefficient in [0, 1] (:func:`ema_alpha`).

    Returns:
        ``context`` (updated in place).
    """
    check_unit_interval("alpha_n", alpha_n)
    float_ctx, float_wm, other = _check_state_dicts(context, working)
    with torch.no_grad():
        if float_ctx:
            # lerp(c, w, 1 - a) = a c + (1 - a) w in one pass over c and w (mul_ + add_ would take two);
            # torch's lerp is exact at both ends (a = 0 copies w, the first EMA step; a = 1 keeps c).
            torch._foreach_lerp_(float_ctx, float_wm, 1.0 - float(alpha_n))
        for c, w in other:
            c.copy_(w)
    return context


def ema_step_(
    context: State,
    working: State,
    step: int,
    rng: np.random.Generator,
    alpha: float = 0.999,
    nu: float = 0.05,
) -> bool:
    """In-place context-model update after one optimiser step, :func:`minidepthcl.reference.memory.ema_step`.

    Exactly one draw per call: ``rng.random() < nu``; if True, ``ema_update_(context, working,
    ema_alpha(step, alpha))``.

    Args:
        context: context model or its state dict (updated in place).
        working: working model or its state dict.
        step: global step counter n >= 0.
        rng: ``numpy.random.Generator``.
        alpha: EMA cap in [0, 1].
        nu: update probability in [0, 1].

    Returns:
        Whether the update happened.
    """
    check_nonnegative_int("step", step)
    check_generator("rng", rng)
    check_unit_interval("alpha", alpha)
    check_unit_interval("nu", nu)
    _check_state_dicts(context, working)
    if rng.random() < nu:
        ema_update_(context, working, ema_alpha(step, alpha))
        return True
    return False


def _copy(state: Mapping[str, Tensor]) -> dict[str, Tensor]:
    if not isinstance(state, Mapping):
        raise TypeError(f"context: expected a dict of arrays (a state dict), got {type(state).__name__}")
    return {key: value.detach().clone() for key, value in state.items()}


def ema_update(
    context: Mapping[str, Tensor], working: Mapping[str, Tensor], alpha_n: float
) -> dict[str, Tensor]:
    """Torch mirror of :func:`minidepthcl.reference.memory.ema_update` (out of place, on state dicts).

    Args:
        context: state dict of the context model.
        working: state dict of the working model.
        alpha_n: EMA coefficient in [0, 1].

    Returns:
        A new dict of new tensors; the inputs are not modified.
    """
    check_unit_interval("alpha_n", alpha_n)
    _check_state_dicts(context, working)
    return ema_update_(_copy(context), working, alpha_n)


def ema_step(
    context: Mapping[str, Tensor],
    working: Mapping[str, Tensor],
    step: int,
    rng: np.random.Generator,
    alpha: float = 0.999,
    nu: float = 0.05,
) -> tuple[dict[str, Tensor], bool]:
    """Torch mirror of :func:`minidepthcl.reference.memory.ema_step` (out of place, on state dicts).

    Returns:
        ``(new_context, updated)``.
    """
    check_nonnegative_int("step", step)
    check_generator("rng", rng)
    check_unit_interval("alpha", alpha)
    check_unit_interval("nu", nu)
    _check_state_dicts(context, working)
    new = _copy(context)
    if rng.random() < nu:
        return ema_update_(new, working, ema_alpha(step, alpha)), True
    return new, False
