"""Small helpers shared by the :mod:`minidepthcl.ops` modules (dtype promotion, integer-size checks)."""

from __future__ import annotations

import numpy as np
import torch


def float_dtype(*xs: torch.Tensor) -> torch.dtype:
    """The floating dtype the inputs promote to (NumPy-like); integer inputs count as the default dtype.

    The reference computes in float64 throughout; ``ops`` keeps the input's precision instead, so float32
    stays float32 and float64 stays float64 (and mixing them gives float64, as NumPy would).
    """
    out: torch.dtype | None = None
    for x in xs:
        dt = x.dtype if x.is_floating_point() else torch.get_default_dtype()
        out = dt if out is None else torch.promote_types(out, dt)
    return torch.get_default_dtype() if out is None else out


def check_size(name: str, value: int) -> None:
    """The reference's check on an image size argument (same message)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
