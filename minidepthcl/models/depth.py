"""Monodepth2's depth decoder and the depth network (encoder + decoder).

Size rule: the depth network takes images whose height and width are **multiples of 8 and at least 40**.

* Multiples of 32 (e.g. 192x640): every map of the 5-level pyramid is exactly ``H / 2^k`` and every decoder
  upsampling is an exact nearest x2, as in monodepth2.
* Multiples of 8 but not 32 (e.g. 48x160, the CPU presets): the strided convolutions round the 1/16 and 1/32
  maps up (48 -> 3 -> 2 rows), and the decoder upsamples each map (nearest) to the size of the skip connection
  it is concatenated with instead of a blind x2. The four disparities are still exactly ``H / 2^(s-1)``,
  s = 1..4.

* At least 40: the deepest (1/32) map must be at least 2 pixels wide for the decoder's reflection padding
  (32 would give 1; monodepth2 itself needs 64).

Anything else raises a ``ValueError`` naming the input and this rule.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from minidepthcl.models._common import check_images, check_width, scale_channels
from minidepthcl.models.resnet import ResNetEncoder

#: Height and width of the depth network's input must be multiples of this (see the module docstring) ...
DEPTH_INPUT_MULTIPLE = 8
#: ... and at least this.
DEPTH_INPUT_MIN = 40
#: monodepth2's decoder channels at width 1, from level 0 (full resolution) to level 4 (1/16).
DECODER_CHANNELS = (16, 32, 64, 128, 256)
#: When ``init_depth`` is set, the dispconv weights are multiplied by this, so that the initial median depth
#: is within a few % of ``init_depth`` (unscaled random weights shift it by up to ~25 %; 0.1 keeps it within
#: ~5 % while still passing a useful gradient back into the decoder).
INIT_DEPTH_WEIGHT_SCALE = 0.1


def check_depth_input_size(name: str, height: int, width: int) -> None:
    """Raise ``ValueError`` unless ``height`` and ``width`` obey the size rule of the module docstring."""
    if height % DEPTH_INPUT_MULTIPLE or width % DEPTH_INPUT_MULTIPLE or min(height, width) < DEPTH_INPUT_MIN:
        raise ValueError(
            f"{name}: height and width must be multiples of {DEPTH_INPUT_MULTIPLE} and at least "
            f"{DEPTH_INPUT_MIN} for the depth network (4 output scales down to 1/8, a 1/32 map of at least 2 "
            f"pixels; multiples of 32 reproduce monodepth2 exactly), got {height}x{width}"
        )


class Conv3x3(nn.Module):
    """3x3 convolution after reflection padding of 1 (monodepth2's ``Conv3x3``); keeps ``h, w``."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.pad = nn.ReflectionPad2d(1)
        self.conv = nn.Conv2d(cin, cout, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(self.pad(x))


class ConvBlock(nn.Module):
    """:class:`Conv3x3` followed by ELU (monodepth2's ``ConvBlock``)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__()
        self.conv = Conv3x3(cin, cout)
        self.nonlin = nn.ELU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.nonlin(self.conv(x))


def disp_for_depth(depth: float, min_depth: float = 0.1, max_depth: float = 100.0) -> float:
    """The sigmoid output that ``disp_to_depth(., min_depth, max_depth)`` maps to ``depth`` metres.

    >>> round(disp_for_depth(10.0), 6)
    0.009009
    """
    if not min_depth < depth < max_depth:
        raise ValueError(
            f"init_depth: expected min_depth < depth < max_depth ({min_depth}, {max_depth}), got {depth}"
        )
    return (1.0 / depth - 1.0 / max_depth) / (1.0 / min_depth - 1.0 / max_depth)


class DepthDecoder(nn.Module):
    """Monodepth2's ``DepthDecoder``: upsampling ConvBlocks with skip connections, sigmoid disparities.

    For level i = 4..0: ``upconv_i_0`` (ConvBlock), nearest upsampling (to the skip's size, x2 at level 0),
    concatenation with encoder map ``i - 1`` (levels 4..1), ``upconv_i_1`` (ConvBlock); at levels i < scales,
    ``dispconv_i`` (3x3 reflection-padded conv, 1 channel) + sigmoid. Parameter names use monodepth2's 0-based
    level index; the returned list is finest first.

    Args:
        num_ch_enc: channels of the 5 encoder maps (``ResNetEncoder.num_ch_enc``).
        width: multiplier of the decoder channels (16, 32, 64, 128, 256), same rounding as the encoder.
        scales: number of output scales (1..4).
        init_depth: if set (metres), every dispconv bias starts at ``logit(disp_for_depth(init_depth))`` and
            its weights are scaled by ``INIT_DEPTH_WEIGHT_SCALE``, so the untrained network predicts about
            ``init_depth`` everywhere instead of ``disp_to_depth(0.5) ~ 0.2 m``. ``None``: PyTorch's default
            init.
        min_depth, max_depth: the ``disp_to_depth`` range ``init_depth`` refers to.

    Shapes:
        features: the encoder's 5 maps for an input ``(B, 3, H, W)``; returns ``scales`` tensors
        ``(B, 1, H / 2^s, W / 2^s)``, s = 0..scales-1, values in (0, 1).
    """

    def __init__(
        self,
        num_ch_enc: Sequence[int],
        width: float = 1.0,
        scales: int = 4,
        init_depth: float | None = None,
        min_depth: float = 0.1,
        max_depth: float = 100.0,
    ) -> None:
        super().__init__()
        if len(num_ch_enc) != 5:
            raise ValueError(f"num_ch_enc: expected the channels of 5 encoder maps, got {list(num_ch_enc)}")
        check_width("width", width)
        if isinstance(scales, bool) or scales not in (1, 2, 3, 4):
            raise ValueError(f"scales: expected 1, 2, 3 or 4, got {scales!r}")
        self.num_ch_enc = [int(c) for c in num_ch_enc]
        self.num_ch_dec = [scale_channels(c, width) for c in DECODER_CHANNELS]
        self.scales = scales
        self.init_depth = init_depth
        convs: dict[str, nn.Module] = {}
        for i in range(4, -1, -1):
            cin = self.num_ch_enc[-1] if i == 4 else self.num_ch_dec[i + 1]
            convs[f"upconv_{i}_0"] = ConvBlock(cin, self.num_ch_dec[i])
            cin = self.num_ch_dec[i] + (self.num_ch_enc[i - 1] if i > 0 else 0)
            convs[f"upconv_{i}_1"] = ConvBlock(cin, self.num_ch_dec[i])
        for s in range(scales):
            convs[f"dispconv_{s}"] = Conv3x3(self.num_ch_dec[s], 1)
        self.convs = nn.ModuleDict(convs)
        if init_depth is not None:
            p = disp_for_depth(init_depth, min_depth, max_depth)
            with torch.no_grad():
                for s in range(scales):
                    conv = self.convs[f"dispconv_{s}"].conv
                    conv.weight.mul_(INIT_DEPTH_WEIGHT_SCALE)
                    conv.bias.fill_(math.log(p / (1.0 - p)))

    def forward(self, features: Sequence[torch.Tensor]) -> list[torch.Tensor]:
        """Disparities from the encoder's feature pyramid.

        Args:
            features: 5 maps, finest first (``ResNetEncoder.forward``).

        Returns:
            ``scales`` sigmoid disparities ``(B, 1, h, w)``, finest (input resolution) first.
        """
        if len(features) != 5:
            raise ValueError(f"features: expected the 5 maps of the encoder pyramid, got {len(features)}")
        outputs: list[torch.Tensor | None] = [None] * self.scales
        x = features[-1]
        for i in range(4, -1, -1):
            x = self.convs[f"upconv_{i}_0"](x)
            if i > 0:
                skip = features[i - 1]
                x = torch.cat([F.interpolate(x, size=skip.shape[-2:], mode="nearest"), skip], dim=1)
            else:
                x = F.interpolate(x, scale_factor=2.0, mode="nearest")
            x = self.convs[f"upconv_{i}_1"](x)
            if i < self.scales:
                outputs[i] = torch.sigmoid(self.convs[f"dispconv_{i}"](x))
        return outputs  # type: ignore[return-value]


class DepthNet(nn.Module):
    """Depth network: :class:`ResNetEncoder` + :class:`DepthDecoder`.

    Args:
        encoder: a single-image encoder (``num_input_images=1``).
        decoder: a decoder built for ``encoder.num_ch_enc``.

    >>> net = DepthNet(ResNetEncoder(18, 0.125), DepthDecoder(ResNetEncoder(18, 0.125).num_ch_enc, 0.125))
    >>> [tuple(d.shape) for d in net(torch.rand(2, 3, 48, 160))]
    [(2, 1, 48, 160), (2, 1, 24, 80), (2, 1, 12, 40), (2, 1, 6, 20)]
    """

    def __init__(self, encoder: ResNetEncoder, decoder: DepthDecoder) -> None:
        super().__init__()
        if encoder.num_input_images != 1:
            raise ValueError(
                f"encoder: the depth network takes one image, got num_input_images={encoder.num_input_images}"
            )
        if list(encoder.num_ch_enc) != list(decoder.num_ch_enc):
            raise ValueError(
                f"decoder: built for encoder channels {decoder.num_ch_enc}, encoder has {encoder.num_ch_enc}"
            )
        self.encoder = encoder
        self.decoder = decoder

    def forward(self, image: torch.Tensor) -> list[torch.Tensor]:
        """Sigmoid disparities of a batch of images.

        Args:
            image: ``(B, 3, H, W)`` in [0, 1], H and W multiples of 8 and >= 40 (module docstring).

        Returns:
            ``decoder.scales`` (4 by default) tensors ``(B, 1, H / 2^s, W / 2^s)``, s = 0, 1, ..., finest
            first, values in (0, 1); map them to metres with ``disp_to_depth``.
        """
        dims = check_images("image", image)
        check_depth_input_size("image", dims["H"], dims["W"])
        return self.decoder(self.encoder(image))
