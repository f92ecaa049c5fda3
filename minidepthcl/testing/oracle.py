"""The reference as an oracle: property-test your own implementation against :mod:`minidepthcl.reference`.

:func:`assert_matches_reference` draws inputs for a reference function from the registered strategies
(:data:`minidepthcl.testing.strategies.INPUTS`), calls the reference and your function on them, converts both
results to NumPy and compares them; when they differ, hypothesis shrinks the inputs and the ``AssertionError``
names the smallest counterexample it found, the output that differs and the largest difference.
"""

from __future__ import annotations

import copy
import importlib
import inspect
import sys
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from minidepthcl.testing.strategies import INPUTS, Seed

__all__ = ["assert_close", "assert_matches_reference", "reference_function", "to_numpy"]


class MismatchError(AssertionError):
    """Raised (inside the hypothesis run) when the function under test and the reference disagree."""


def reference_function(name: str) -> Callable[..., Any]:
    """The reference function called ``name`` (``"module.function"``, e.g. ``"warp.view_synthesis"``)."""
    module, _, func = name.rpartition(".")
    if not module or not func:
        raise ValueError(f"name: expected 'module.function' (e.g. 'warp.view_synthesis'), got {name!r}")
    try:
        return getattr(importlib.import_module(f"minidepthcl.reference.{module}"), func)
    except (ImportError, AttributeError):
        raise ValueError(f"name: no reference function {name!r}; registered: {sorted(INPUTS)}") from None


def _is_tensor(x: Any) -> bool:
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def to_numpy(x: Any) -> Any:
    """Tensors, arrays and Python numbers -> NumPy arrays (floats as float64), recursively through tuples,
    lists and dicts; ``None`` stays ``None``."""
    if x is None:
        return None
    if _is_tensor(x):
        x = x.detach().cpu()
        if x.is_floating_point():
            x = x.double()
        return x.numpy()
    if isinstance(x, Mapping):
        return {k: to_numpy(v) for k, v in x.items()}
    if isinstance(x, tuple | list):
        return tuple(to_numpy(v) for v in x)
    arr = np.asarray(x)
    return arr.astype(np.float64) if np.issubdtype(arr.dtype, np.floating) else arr


def _dtype_name(dtype: Any) -> str:
    if dtype is None:
        return "float64"
    if _is_tensor_dtype(dtype):
        return str(dtype).removeprefix("torch.")
    return np.dtype(dtype).name


def _is_tensor_dtype(dtype: Any) -> bool:
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(dtype, torch.dtype)


def _materialise(value: Any, backend: str, dtype: str, device: Any, *, for_reference: bool = False) -> Any:
    """Drawn value -> argument: ``Seed`` -> fresh Generator, float arrays -> ``dtype`` on the backend.

    For the reference, float arrays are rounded to ``dtype`` and back to float64, so that a float32
    implementation is compared on the very inputs it received.
    """
    if isinstance(value, Seed):
        return value.generator()
    if isinstance(value, np.ndarray):
        if np.issubdtype(value.dtype, np.floating):
            if for_reference:
                return value.astype(dtype).astype(np.float64)
            if backend == "torch":
                import torch

                return torch.tensor(value, dtype=getattr(torch, dtype), device=device)
            return value.astype(dtype)
        if backend == "torch" and not for_reference:
            import torch

            return torch.from_numpy(value.copy()).to(device)
        return value.copy()
    if isinstance(value, Mapping):
        return {
            k: _materialise(v, backend, dtype, device, for_reference=for_reference) for k, v in value.items()
        }
    if isinstance(value, list):
        return [_materialise(v, backend, dtype, device, for_reference=for_reference) for v in value]
    return copy.deepcopy(value)


def _call(fn: Callable[..., Any], signature: inspect.Signature, kwargs: dict[str, Any]) -> tuple[Any, list]:
    """Call ``fn`` with the reference's positional parameters positionally (in the reference's order) and the
    rest by keyword, so that the function under test may name its parameters differently."""
    args, kw, positional = [], {}, True
    for param in signature.parameters.values():
        if param.name not in kwargs:
            positional = False
            continue
        if positional and param.kind in (param.POSITIONAL_ONLY, param.POSITIONAL_OR_KEYWORD):
            args.append(kwargs[param.name])
        else:
            kw[param.name] = kwargs[param.name]
    return fn(*args, **kw), args


def _describe(case: Mapping[str, Any]) -> str:
    lines = []
    for key, value in case.items():
        if isinstance(value, np.ndarray):
            if value.size <= 64:
                body = np.array2string(value, precision=6, threshold=64, max_line_width=110).replace(
                    "\n", "\n    "
                )
                lines.append(f"  {key}: shape {value.shape}, dtype {value.dtype}:\n    {body}")
            else:
                finite = value[np.isfinite(value)] if np.issubdtype(value.dtype, np.floating) else value
                rng = f"range [{finite.min():.6g}, {finite.max():.6g}]" if finite.size else "no finite values"
                lines.append(f"  {key}: shape {value.shape}, dtype {value.dtype}, {rng}")
        elif isinstance(value, list) and value and isinstance(value[0], np.ndarray):
            lines.append(f"  {key}: list of {len(value)} arrays, shapes {[v.shape for v in value]}")
        elif isinstance(value, Mapping):
            lines.append(f"  {key}: dict with keys {list(value)}")
        else:
            lines.append(f"  {key}: {value!r}")
    return "\n".join(lines)


def assert_close(user: Any, ref: Any, rtol: float, atol: float, path: str = "output") -> None:
    """Compare NumPy-converted outputs recursively: same structure and shapes, bools and integers exactly,
    floats with ``|user - ref| <= atol + rtol |ref|`` (NaN equal to NaN). Raises ``AssertionError``."""
    if ref is None or user is None:
        if not (ref is None and user is None):
            raise MismatchError(f"{path}: user returned {_brief(user)}, reference returned {_brief(ref)}")
        return
    if isinstance(ref, Mapping):
        if not isinstance(user, Mapping) or set(user) != set(ref):
            keys = sorted(user) if isinstance(user, Mapping) else type(user).__name__
            raise MismatchError(f"{path}: user returned keys {keys}, reference returned keys {sorted(ref)}")
        for key in ref:
            assert_close(user[key], ref[key], rtol, atol, f"{path}[{key!r}]")
        return
    if isinstance(ref, tuple):
        if not isinstance(user, tuple) or len(user) != len(ref):
            raise MismatchError(
                f"{path}: user returned {_brief(user)}, reference returned a {len(ref)}-tuple"
            )
        for i, (u, r) in enumerate(zip(user, ref)):
            assert_close(u, r, rtol, atol, f"{path}[{i}]")
        return
    user, ref = np.asarray(user), np.asarray(ref)
    if user.shape != ref.shape:
        raise MismatchError(f"{path}: user shape {user.shape}, reference shape {ref.shape}")
    if ref.dtype == bool or not np.issubdtype(ref.dtype, np.floating):
        wrong = user != ref
        if wrong.any():
            idx = tuple(int(i) for i in np.argwhere(wrong)[0])
            raise MismatchError(
                f"{path}: {int(wrong.sum())} of {ref.size} entries differ "
                f"(exact comparison, dtype {ref.dtype}); "
                f"first at index {idx}: user {user[idx].item()!r}, reference {ref[idx].item()!r}"
            )
        return
    user = user.astype(np.float64)
    nan_ok = np.isnan(user) & np.isnan(ref)
    excess = np.where(nan_ok, 0.0, np.abs(user - ref) - (atol + rtol * np.abs(ref)))
    excess = np.where(np.isnan(excess), np.inf, excess)
    if (excess > 0).any():
        idx = np.unravel_index(int(np.argmax(excess)), ref.shape)
        diff = np.where(nan_ok, 0.0, np.abs(user - ref))
        raise MismatchError(
            f"{path}: {int((excess > 0).sum())} of {ref.size} entries differ from the reference; "
            f"max |user - reference| = {np.nanmax(np.where(np.isnan(diff), np.inf, diff)):.6g} "
            f"(allowed: atol={atol:g} + rtol={rtol:g} * |reference|); worst at index "
            f"{tuple(int(i) for i in idx)}: user {user[idx].item()!r}, reference {ref[idx].item()!r}"
        )


def _brief(x: Any) -> str:
    if x is None:
        return "None"
    if isinstance(x, np.ndarray):
        return f"an array of shape {x.shape}"
    return type(x).__name__


def assert_matches_reference(
    user_fn: Callable[..., Any],
    name: str,
    *,
    backend: str = "numpy",
    rtol: float = 1e-7,
    atol: float = 1e-9,
    max_examples: int = 50,
    dtype: Any = None,
    device: Any = "cpu",
    inputs: st.SearchStrategy[dict[str, Any]] | None = None,
    strategy_kwargs: Mapping[str, Any] | None = None,
    extra_kwargs: Mapping[str, Any] | None = None,
    compare: Callable[[Any, Any, dict[str, Any]], None] | None = None,
    match_errors: bool = True,
    match_messages: bool = False,
    derandomize: bool = True,
) -> None:
    """Property-test ``user_fn`` against the reference function ``name``; raise ``AssertionError`` if they
    differ.

    Inputs come from ``strategies.INPUTS[name]`` (or ``inputs``). Both functions receive equal copies (float
    arrays as NumPy, or as tensors with ``backend="torch"``; every ``rng`` argument as a fresh, equally seeded
    ``numpy.random.Generator``), are called with the reference's positional parameters positionally, and their
    results are compared with :func:`assert_close` after :func:`to_numpy`. If ``user_fn`` returns ``None``
    where the reference returns a value, it is taken to work in place and its first argument is compared.

    Args:
        user_fn: the implementation under test.
        name: ``"module.function"`` of :mod:`minidepthcl.reference` (see ``strategies.INPUTS``).
        backend: ``"numpy"`` (arrays) or ``"torch"`` (tensors on ``device``).
        rtol: relative tolerance.
        atol: absolute tolerance.
        max_examples: hypothesis examples to try.
        dtype: floating dtype given to ``user_fn`` (NumPy or Torch dtype or name; default float64). The
            reference always runs in float64, on the inputs rounded to ``dtype``.
        device: Torch device for ``backend="torch"``.
        inputs: a strategy of keyword-argument dicts replacing the registered one.
        strategy_kwargs: keyword arguments for the registered strategy factory (e.g. ``{"max_angle": 0.1}``).
        extra_kwargs: extra keyword arguments passed to ``user_fn`` only (e.g. ``{"dtype": torch.float64}``).
        compare: ``compare(user_out, ref_out, case)`` replacing :func:`assert_close` (outputs already
        converted
            to NumPy, ``case`` the reference's inputs); raise ``AssertionError`` on a mismatch.
        match_errors: where the reference raises, require ``user_fn`` to raise the same exception type.
        match_messages: ... and the same message (``torch.`` dtype prefixes ignored).
        derandomize: deterministic example generation (reproducible in CI).

    Raises:
        AssertionError: with the first differing output, the largest difference, the (shrunk) inputs and
            hypothesis's "Falsifying example" note.
    """
    if backend not in ("numpy", "torch"):
        raise ValueError(f"backend: expected 'numpy' or 'torch', got {backend!r}")
    ref_fn = reference_function(name)
    if inputs is None:
        if name not in INPUTS:
            raise ValueError(
                f"name: no registered strategy for {name!r}; pass inputs=... (registered: {sorted(INPUTS)})"
            )
        inputs = INPUTS[name](**dict(strategy_kwargs or {}))
    signature = inspect.signature(ref_fn)
    dtype_name = _dtype_name(dtype)
    extra = dict(extra_kwargs or {})

    def one_example(case: dict[str, Any]) -> None:
        ref_case = _materialise(case, "numpy", dtype_name, device, for_reference=True)
        user_case = _materialise(case, backend, dtype_name, device)
        try:
            ref_out, _ = _call(ref_fn, signature, ref_case)
        except Exception as ref_error:
            # Invalid input for the reference: the user's function must reject it too.
            if not match_errors:
                return
            try:
                _call(lambda *a, **k: user_fn(*a, **k, **extra), signature, user_case)
            except Exception as user_error:
                if type(user_error) is not type(ref_error):
                    raise MismatchError(
                        f"{name}: reference raised {type(ref_error).__name__}({ref_error}), "
                        f"user raised {type(user_error).__name__}({user_error})"
                    ) from None
                if match_messages and str(user_error).replace("torch.", "") != str(ref_error):
                    raise MismatchError(
                        f"{name}: different messages:\n  reference: {ref_error}\n  user:      {user_error}"
                    ) from None
                return
            raise MismatchError(
                f"{name}: reference raised {type(ref_error).__name__}({ref_error}), user returned normally"
            ) from None
        try:
            user_out, user_args = _call(lambda *a, **k: user_fn(*a, **k, **extra), signature, user_case)
        except Exception as error:
            raise MismatchError(
                f"{name}: user function raised {type(error).__name__}: {error}\n"
                f"Inputs:\n{_describe(ref_case)}"
            ) from error
        if user_out is None and ref_out is not None and user_args:
            user_out = user_args[0]  # in-place implementation (e.g. ema_update_)
        try:
            if compare is not None:
                compare(to_numpy(user_out), to_numpy(ref_out), ref_case)
            else:
                assert_close(to_numpy(user_out), to_numpy(ref_out), rtol, atol, name)
        except AssertionError as error:
            raise MismatchError(f"{error}\nInputs:\n{_describe(ref_case)}") from None

    run = settings(
        max_examples=max_examples,
        deadline=None,
        derandomize=derandomize,
        database=None,
        print_blob=False,
        # No "explain" phase: it would list the oracle's own lines.
        phases=[Phase.explicit, Phase.generate, Phase.target, Phase.shrink],
        suppress_health_check=[
            HealthCheck.too_slow,
            HealthCheck.data_too_large,
            HealthCheck.filter_too_much,
            HealthCheck.large_base_example,
        ],
    )(given(case=inputs)(one_example))
    try:
        run()
    except MismatchError as error:
        notes = [n for n in getattr(error, "__notes__", []) if n]
        message = "\n".join(
            [f"{name} does not match the reference (smallest counterexample found):", str(error)]
        )
        if notes:
            message += "\n" + "\n".join(notes)
        raise AssertionError(message) from error.__cause__
