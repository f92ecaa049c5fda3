"""Input checks shared by the NumPy reference and the Torch mirror.

The shape checks are duck-typed (they only read ``.shape``), so :mod:`minidepthcl.ops` calls the very same
functions and raises the very same messages. Value checks (finite, positive) take the array module's answer as
an argument, because they are cheap in NumPy but force a device sync in Torch (``ops`` runs them only in debug
mode).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

ShapeSpec = Sequence[int | str | None]


def _fmt(spec: ShapeSpec) -> str:
    return "(" + ", ".join("*" if s is None else str(s) for s in spec) + ")"


def check_shape(name: str, x: Any, spec: ShapeSpec, dims: dict[str, int] | None = None) -> dict[str, int]:
    """Check that ``x.shape`` matches ``spec``.

    ``spec`` entries: an int (exact size), ``None`` (any size) or a letter (any size, but the same letter must
    have the same size everywhere it is used, across calls sharing ``dims``). Returns the letter bindings.

    >>> check_shape("depth", np.zeros((2, 1, 3, 4)), ("B", 1, "H", "W"))
    {'B': 2, 'H': 3, 'W': 4}
    """
    dims = {} if dims is None else dims
    shape = getattr(x, "shape", None)
    if shape is None:
        raise TypeError(f"{name}: expected an array of shape {_fmt(spec)}, got {type(x).__name__}")
    shape = tuple(int(s) for s in shape)
    if len(shape) != len(spec):
        raise ValueError(f"{name}: expected {len(spec)} dimensions {_fmt(spec)}, got shape {shape}")
    for axis, (size, want) in enumerate(zip(shape, spec)):
        if want is None:
            continue
        if isinstance(want, str):
            if want in dims and dims[want] != size:
                raise ValueError(
                    f"{name}: dimension {axis} ({want}) is {size}, expected {dims[want]} to match the other "
                    f"inputs; expected shape "
                    f"{_fmt([dims.get(w, w) if isinstance(w, str) else w for w in spec])}, got {shape}"
                )
            dims[want] = size
        elif size != want:
            raise ValueError(f"{name}: expected shape {_fmt(spec)}, got {shape}")
    return dims


def check_finite(name: str, all_finite: bool) -> None:
    """Raise ``ValueError`` if ``all_finite`` is False."""
    if not all_finite:
        raise ValueError(f"{name}: contains NaN or infinite values")


def check_positive(name: str, all_positive: bool, what: str = "depth in metres") -> None:
    """Raise ``ValueError`` if ``all_positive`` is False; ``what`` says what the values are."""
    if not all_positive:
        raise ValueError(f"{name}: must be strictly positive everywhere ({what})")


def check_float(name: str, x: Any) -> None:
    """Raise ``TypeError`` unless ``x`` has a floating-point dtype (NumPy or Torch)."""
    dtype = getattr(x, "dtype", None)
    is_float = getattr(dtype, "is_floating_point", None)
    if is_float is None:
        try:
            is_float = np.issubdtype(dtype, np.floating)
        except TypeError:
            is_float = False
    if not is_float:
        raise TypeError(f"{name}: expected a floating-point array, got dtype {dtype}")


def check_unit_interval(name: str, value: float, *, closed: bool = True) -> None:
    """Raise ``ValueError`` unless ``0 <= value <= 1`` (a weight such as rho)."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value):
        raise TypeError(f"{name}: expected a finite number in [0, 1], got {value!r}")
    if not (0.0 <= value <= 1.0):
        raise ValueError(f"{name}: expected a number in [0, 1], got {value!r}")


def check_nonnegative(name: str, value: float) -> None:
    """Raise unless ``value`` is a finite number >= 0 (a loss weight such as beta)."""
    if not isinstance(value, int | float) or isinstance(value, bool) or not np.isfinite(value):
        raise TypeError(f"{name}: expected a finite number >= 0, got {value!r}")
    if value < 0:
        raise ValueError(f"{name}: expected a number >= 0, got {value!r}")


def check_padding(padding: str) -> None:
    """Raise unless ``padding`` is one of the supported out-of-image modes."""
    if padding not in ("zeros", "border"):
        raise ValueError(f"padding: expected 'zeros' or 'border', got {padding!r}")


def check_intrinsics_values(name: str, K: np.ndarray) -> None:
    """Value checks on a batch of pinhole matrices ``(B, 3, 3)`` (NumPy; ``ops`` converts first in debug
    mode).

    A pinhole ``K`` is ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` with ``fx, fy > 0``; anything else (a
    singular matrix, a projective last row) is rejected because ``K^-1`` would not be a backprojection.
    """
    K = np.asarray(K, dtype=np.float64)
    check_finite(name, bool(np.isfinite(K).all()))
    if not np.allclose(K[:, 2, :], [0.0, 0.0, 1.0]) or not np.allclose(K[:, 1, 0], 0.0):
        raise ValueError(f"{name}: not a pinhole matrix; expected rows [fx, s, cx], [0, fy, cy], [0, 0, 1]")
    if not (K[:, 0, 0] > 0).all() or not (K[:, 1, 1] > 0).all():
        raise ValueError(f"{name}: singular or malformed intrinsics; focal lengths fx, fy must be > 0")


def check_pose_values(name: str, T: np.ndarray) -> None:
    """Value checks on a batch of rigid transforms ``(B, 4, 4)``: finite, last row ``[0, 0, 0, 1]``."""
    T = np.asarray(T, dtype=np.float64)
    check_finite(name, bool(np.isfinite(T).all()))
    if not np.allclose(T[:, 3, :], [0.0, 0.0, 0.0, 1.0]):
        raise ValueError(f"{name}: expected homogeneous rigid transforms with last row [0, 0, 0, 1]")


def check_positive_int(name: str, value: int, *, minimum: int = 1) -> None:
    """Raise unless ``value`` is an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")


def check_nonnegative_int(name: str, value: int) -> None:
    """Raise unless ``value`` is an integer >= 0 (a count such as ``n_seen`` or a step counter)."""
    check_positive_int(name, value, minimum=0)


def check_real(name: str, value: float) -> None:
    """Raise ``TypeError`` unless ``value`` is a real number (not a bool), ``ValueError`` if not finite."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name}: expected a finite real number, got {value!r}")
    if not np.isfinite(value):
        raise ValueError(f"{name}: expected a finite real number, got {value!r}")


def check_bool(name: str, value: bool) -> None:
    """Raise ``TypeError`` unless ``value`` is a bool (a switch such as ``automask``)."""
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name}: expected True or False, got {value!r}")


def check_generator(name: str, rng: Any) -> None:
    """Raise ``TypeError`` unless ``rng`` is a ``numpy.random.Generator`` (the only source of randomness).

    The Torch mirror draws from the same NumPy generator, so that equally seeded runs make identical draws.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"{name}: expected a numpy.random.Generator (e.g. numpy.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )


def check_depth_range(min_depth: float, max_depth: float) -> None:
    """Raise unless ``0 < min_depth < max_depth``, both finite."""
    check_real("min_depth", min_depth)
    check_real("max_depth", max_depth)
    if not 0 < min_depth < max_depth:
        raise ValueError(
            f"min_depth, max_depth: expected 0 < min_depth < max_depth, got {min_depth}, {max_depth}"
        )
