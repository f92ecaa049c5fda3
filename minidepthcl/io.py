"""Atomic file writes: write to a temporary file in the same directory, fsync, then rename over the target.

An interrupted run never leaves a half-written results file or checkpoint: the old file stays until the new
one is complete.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from minidepthcl.errors import CheckpointError


def _umask() -> int:
    """The process umask (read by setting and restoring it: the only portable way)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; results should get the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _json_safe(obj: Any) -> Any:
    """NaN/inf become null (strict JSON); tuples become lists."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_json_safe(v) for v in obj]
    return obj


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Strict JSON (NaN -> null), indented, written atomically."""
    atomic_write_bytes(path, (json.dumps(_json_safe(obj), indent=2, allow_nan=False) + "\n").encode())


def write_json_and_markdown(out_dir: str | Path, stem: str, report: Any, markdown: str) -> None:
    """A tool's report as ``<stem>.json`` and ``<stem>.md`` in ``out_dir`` (made if missing), atomically."""
    out_dir = Path(out_dir)
    atomic_write_json(out_dir / f"{stem}.json", report)
    atomic_write_bytes(out_dir / f"{stem}.md", markdown.encode())


def atomic_torch_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` to memory, then :func:`atomic_write_bytes`."""
    buffer = io.BytesIO()
    torch.save(obj, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint written by :func:`atomic_torch_save` (tensors and plain Python only)."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint: no file {path}")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a truncated or foreign file
        raise CheckpointError(
            f"checkpoint: {path} is corrupt or not a minidepthcl checkpoint ({exc})"
        ) from None
    if not isinstance(state, dict) or state.get("format") != "minidepthcl-checkpoint":
        raise CheckpointError(f"checkpoint: {path} is not a minidepthcl checkpoint")
    return state
