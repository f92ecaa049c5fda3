"""Small helpers shared by the networks: the channel-width rule and input checks."""

from __future__ import annotations

import torch

from minidepthcl.reference._checks import check_shape

#: No layer is narrower than this, whatever the width multiplier (a 2-channel layer is not a network).
MIN_CHANNELS = 8


def scale_channels(channels: int, width: float) -> int:
    """Channels of a layer under a width multiplier: ``max(MIN_CHANNELS, round_half_up(channels * width))``.

    ``width=1.0`` returns ``channels`` unchanged (so the paper-size networks are exactly the torchvision /
    monodepth2 ones); ``width=0.25`` turns ResNet-18's 64-128-256-512 into 16-32-64-128.

    Args:
        channels: the layer's channel count at ``width=1``.
        width: the multiplier (> 0).

    Returns:
        The scaled channel count.

    >>> [scale_channels(c, 0.25) for c in (64, 128, 256, 512)]
    [16, 32, 64, 128]
    >>> [scale_channels(c, 0.25) for c in (16, 32, 64, 128, 256)]  # decoder: the 4 becomes 8
    [8, 8, 16, 32, 64]
    """
    check_width("width", width)
    return max(MIN_CHANNELS, int(channels * width + 0.5))


def check_width(name: str, width: float) -> None:
    """Raise ``ValueError`` unless ``width`` is a finite number > 0."""
    if (
        isinstance(width, bool)
        or not isinstance(width, int | float)
        or not width > 0
        or width == float("inf")
    ):
        raise ValueError(f"{name}: expected a width multiplier > 0, got {width!r}")


def check_images(name: str, x: torch.Tensor, channels: int = 3) -> dict[str, int]:
    """Check a batch of images ``(B, channels, H, W)`` with a floating-point dtype; returns ``{B, H, W}``."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(
            f"{name}: expected a torch.Tensor of shape (B, {channels}, H, W), got {type(x).__name__}"
        )
    dims = check_shape(name, x, ("B", channels, "H", "W"))
    if not x.is_floating_point():
        raise TypeError(f"{name}: expected a floating-point tensor (images in [0, 1]), got dtype {x.dtype}")
    return dims
