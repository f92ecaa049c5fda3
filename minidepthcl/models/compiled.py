"""``compile``: the networks' forward passes through ``torch.compile`` (inductor), or eager where it cannot.

Only the depth and pose networks are compiled (``nn.Module.compile``: the module's ``__call__``, so parameter
names, ``state_dict`` and checkpoints are unchanged, and the EMA's in-place updates reach the compiled code).
The losses are not: :mod:`minidepthcl.ops.photometric`'s hand-written kernels beat inductor's trace of their
autograd definition (docs/speed.md).

Shapes are static (``dynamic=False``): training, the context model's memory batch and evaluation each
compile their own graph once per shape, and inductor's on-disk cache makes every later process (the next run
of a ``reproduce``) skip the C++ compilation. Compiled code computes the same maths in another order, so its
numbers equal eager's to float32 rounding, not bit for bit; the same seed with ``compile`` on gives the same
numbers on the same machine (like ``device`` and ``threads``, it is not compared on resume).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
from torch import nn

#: What :func:`compile_networks` compiles in each model.
COMPILED_PARTS = ("depth", "pose")


def compiler_problem(device: torch.device) -> str | None:
    """None when ``torch.compile`` (inductor) compiles and runs a small kernel on ``device``, else why not.

    Inductor compiles lazily, on the first call, so a missing C++ compiler (CPU) or Triton (GPU) would
    otherwise surface as an exception in the middle of the first training step.
    """
    try:
        probe = torch.compile(lambda x: torch.relu(x) * 2.0 + 1.0, backend="inductor", dynamic=False)
        x = torch.linspace(-1.0, 1.0, 8, device=device)
        if not torch.equal(probe(x), torch.relu(x) * 2.0 + 1.0):
            return "the compiled probe kernel computed a wrong result"
    except Exception as exc:  # any failure to compile means: run eager (the library's fallback contract)
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        return f"{type(exc).__name__}: {first}"[:200]
    return None


def compile_networks(
    models: Iterable[nn.Module], device: torch.device, log: Callable[[str], None] = print
) -> bool:
    """Compile the depth and pose networks of every model in place; True if compiled.

    Where inductor cannot compile here (:func:`compiler_problem`), nothing changes and ``log`` gets one line
    saying so: the run goes on eager, with eager's numbers.
    """
    problem = compiler_problem(device)
    if problem is not None:
        log(f"compile: torch.compile is unavailable here ({problem}); running the networks eager")
        return False
    for model in models:
        for name in COMPILED_PARTS:
            getattr(model, name).compile(dynamic=False)
    return True
