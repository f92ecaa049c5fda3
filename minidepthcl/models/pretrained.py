"""Pretrained weights: the analogue of the paper's ImageNet-pretrained ResNet-18 encoders.

No ImageNet weights can be downloaded here, so the networks are pretrained self-supervised (the same losses,
no ground truth) on ``data_synth``'s ``playground`` domain, which is disjoint from every CUDE task, by
``minidepthcl pretrain`` (docs/pretraining.md). A weights file holds the ``DepthPoseModel`` state dict
(float16, to keep the shipped file small), the model configuration it was trained with, and how it was made.

``ModelConfig.pretrained`` names a file (a path, or the name of a file shipped in ``minidepthcl/assets``) and
``ModelConfig.pretrained_parts`` what is loaded: ``"encoders"`` (the depth and pose ResNet encoders, as
ImageNet pretraining gives the paper) or ``"all"`` (decoders and pose head too).
"""

from __future__ import annotations

import dataclasses
import io
from pathlib import Path
from typing import Any

import torch
from torch import nn

from minidepthcl.errors import CheckpointError, ConfigError
from minidepthcl.io import atomic_write_bytes, check_zip_integrity

ASSETS = Path(__file__).resolve().parent.parent / "assets"
FORMAT = "minidepthcl-pretrained"
PARTS = ("encoders", "all")
#: Architecture fields that must agree between the weights and the model they are loaded into.
ARCHITECTURE = (
    "num_layers",
    "width",
    "decoder_width",
    "pose_num_layers",
    "pose_width",
    "learn_intrinsics",
    "norm",
)


def resolve(name: str) -> Path:
    """A path, or the name of a shipped file in ``minidepthcl/assets`` (with or without ``.pt``)."""
    path = Path(name)
    if path.is_file():
        return path
    for candidate in (ASSETS / name, ASSETS / f"{name}.pt"):
        if candidate.is_file():
            return candidate
    shipped = sorted(p.stem for p in ASSETS.glob("*.pt"))
    raise ConfigError(
        f"model.pretrained: no weights file {name!r} (a path, or one of the shipped weights: "
        f"{', '.join(shipped) or 'none'})"
    )


def save_pretrained(model: nn.Module, config: Any, path: str | Path, info: dict[str, Any]) -> None:
    """Write ``model``'s state dict (float tensors as float16), its ``ModelConfig`` and ``info``."""
    state = {k: (v.half() if v.is_floating_point() else v).cpu() for k, v in model.state_dict().items()}
    blob = {"format": FORMAT, "config": dataclasses.asdict(config), "info": info, "state_dict": state}
    buffer = io.BytesIO()
    torch.save(blob, buffer)
    atomic_write_bytes(path, buffer.getvalue())


def read_pretrained(name: str) -> dict[str, Any]:
    """Load and check a weights file (see :func:`resolve`)."""
    path = resolve(name)
    check_zip_integrity(path, "model.pretrained")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # a foreign file
        raise CheckpointError(f"model.pretrained: {path} is not a readable weights file ({exc})") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"model.pretrained: {path} is not a minidepthcl pretrained-weights file")
    return blob


def load_pretrained(model: nn.Module, config: Any, name: str, parts: str = "encoders") -> dict[str, Any]:
    """Load pretrained weights into a ``DepthPoseModel`` in place; returns the file's ``info``.

    Args:
        model: the freshly built model.
        config: its ``ModelConfig`` (checked against the weights' architecture).
        name: path or shipped name.
        parts: ``"encoders"`` (keys ``depth.encoder.*`` and ``pose.encoder.*``) or ``"all"``.

    A model with an intrinsics head (``learn_intrinsics``) takes weights made without one: the head keeps its
    initialisation (``pose.intrinsics.*``), everything else is loaded as ``parts`` says.
    """
    if parts not in PARTS:
        raise ConfigError(f"model.pretrained_parts: expected one of {PARTS}, got {parts!r}")
    blob = read_pretrained(name)
    # A model that learns K (paper Tables 3 and 7) from weights made without the head: every shared part is
    # loaded and the intrinsics head starts from its initialisation, as the paper's starts on ImageNet
    # encoders. The reverse (weights with the head, a model without) would drop trained parts: an error.
    head_only = bool(config.learn_intrinsics) and not blob["config"].get("learn_intrinsics")
    mismatched = [
        k
        for k in ARCHITECTURE
        if blob["config"].get(k) != getattr(config, k) and not (k == "learn_intrinsics" and head_only)
    ]
    if mismatched:
        detail = ", ".join(
            f"{k}: weights {blob['config'].get(k)!r} vs model {getattr(config, k)!r}" for k in mismatched
        )
        raise ConfigError(f"model.pretrained: the weights were trained for another architecture ({detail})")
    state = blob["state_dict"]
    if parts == "encoders":
        state = {k: v for k, v in state.items() if k.startswith(("depth.encoder.", "pose.encoder."))}
    own = model.state_dict()
    missing = sorted(set(state) - set(own))
    if missing:
        raise ConfigError(f"model.pretrained: keys not in the model: {missing[:5]}")
    with torch.no_grad():
        for key, value in state.items():
            own[key].copy_(value.to(own[key].dtype))
    return blob["info"]
