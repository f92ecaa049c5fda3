"""ResNet encoder with torchvision's layout and parameter names, returning monodepth2's feature pyramid.

Written here because torchvision does not import beside this torch. At ``width=1.0`` the state dict has
exactly torchvision's ``resnet18`` / ``resnet34`` / ``resnet50`` keys and shapes minus ``fc``, so ImageNet
weights load with :meth:`ResNetEncoder.load_torchvision_state_dict`. A width multiplier gives CPU-sized
variants (channel rule: :func:`minidepthcl.models._common.scale_channels`).
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import nn

from minidepthcl.models._common import check_images, check_width, scale_channels

#: monodepth2's input normalisation (one mean and std for all channels), applied inside ``forward``.
IMAGE_MEAN = 0.45
IMAGE_STD = 0.225


def _norm_layer(channels: int, norm: bool) -> nn.Module:
    return nn.BatchNorm2d(channels) if norm else nn.Identity()


def _conv(cin: int, cout: int, kernel: int, stride: int, norm: bool) -> nn.Conv2d:
    # Without BN the convolution needs the bias that BN's beta would have supplied.
    return nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=not norm)


class BasicBlock(nn.Module):
    """torchvision's ``BasicBlock``: two 3x3 convolutions and an identity (or 1x1 projection) shortcut."""

    expansion = 1

    def __init__(self, cin: int, planes: int, stride: int, norm: bool) -> None:
        super().__init__()
        self.conv1 = _conv(cin, planes, 3, stride, norm)
        self.bn1 = _norm_layer(planes, norm)
        self.relu = nn.ReLU(inplace=True)
        self.conv2 = _conv(planes, planes, 3, 1, norm)
        self.bn2 = _norm_layer(planes, norm)
        self.downsample = _downsample(cin, planes * self.expansion, stride, norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + identity)


class Bottleneck(nn.Module):
    """torchvision's ``Bottleneck`` (ResNet v1.5: the stride sits on the 3x3 convolution), expansion 4."""

    expansion = 4

    def __init__(self, cin: int, planes: int, stride: int, norm: bool) -> None:
        super().__init__()
        self.conv1 = _conv(cin, planes, 1, 1, norm)
        self.bn1 = _norm_layer(planes, norm)
        self.conv2 = _conv(planes, planes, 3, stride, norm)
        self.bn2 = _norm_layer(planes, norm)
        self.conv3 = _conv(planes, planes * self.expansion, 1, 1, norm)
        self.bn3 = _norm_layer(planes * self.expansion, norm)
        self.relu = nn.ReLU(inplace=True)
        self.downsample = _downsample(cin, planes * self.expansion, stride, norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        identity = x if self.downsample is None else self.downsample(x)
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.relu(self.bn2(self.conv2(out)))
        out = self.bn3(self.conv3(out))
        return self.relu(out + identity)


def _downsample(cin: int, cout: int, stride: int, norm: bool) -> nn.Module | None:
    if stride == 1 and cin == cout:
        return None
    return nn.Sequential(_conv(cin, cout, 1, stride, norm), _norm_layer(cout, norm))


#: Supported depths: block type and blocks per stage (torchvision's table).
ARCHITECTURES: dict[int, tuple[type[BasicBlock] | type[Bottleneck], tuple[int, int, int, int]]] = {
    18: (BasicBlock, (2, 2, 2, 2)),
    34: (BasicBlock, (3, 4, 6, 3)),
    50: (Bottleneck, (3, 4, 6, 3)),
}


class ResNetEncoder(nn.Module):
    """ResNet-18/34/50 without ``fc``, returning the 5-level feature pyramid of monodepth2's ResnetEncoder.

    Channels (``width=1``, BasicBlock): 64 (conv1), 64, 128, 256, 512 (layer1..4); Bottleneck multiplies
    layer1..4 by 4. Each is scaled with :func:`scale_channels` (``round(c * width)``, at least 8).

    Args:
        num_layers: 18, 34 (BasicBlock) or 50 (Bottleneck).
        width: channel multiplier (> 0); 1.0 is torchvision's network.
        num_input_images: frames concatenated along channels (2 for the pose network): conv1 takes
            ``3 * num_input_images`` channels.
        norm: BatchNorm after every convolution (torchvision). ``False`` (ablation) makes every ``bn*`` an
            ``nn.Identity`` and gives the convolutions a bias instead.

    Attributes:
        num_ch_enc: channel count of each of the 5 returned feature maps.

    Shapes:
        input ``(B, 3 * num_input_images, H, W)`` in [0, 1] (normalised inside with ``(x - 0.45) / 0.225``);
        output: 5 maps ``(B, num_ch_enc[k], ceil(H / 2^(k+1)), ceil(W / 2^(k+1)))``, k = 0..4 (exactly
        ``H / 2^(k+1)`` when H, W are divisible by 32).

    >>> enc = ResNetEncoder(18, width=0.25)
    >>> enc.num_ch_enc
    [16, 16, 32, 64, 128]
    >>> [tuple(f.shape[1:]) for f in enc(torch.rand(1, 3, 64, 96))]
    [(16, 32, 48), (16, 16, 24), (32, 8, 12), (64, 4, 6), (128, 2, 3)]
    """

    def __init__(
        self, num_layers: int = 18, width: float = 1.0, num_input_images: int = 1, norm: bool = True
    ) -> None:
        super().__init__()
        if num_layers not in ARCHITECTURES:
            raise ValueError(f"num_layers: expected one of {sorted(ARCHITECTURES)}, got {num_layers!r}")
        check_width("width", width)
        if (
            isinstance(num_input_images, bool)
            or not isinstance(num_input_images, int)
            or num_input_images < 1
        ):
            raise ValueError(f"num_input_images: expected an integer >= 1, got {num_input_images!r}")
        self.num_layers, self.width, self.num_input_images, self.norm = (
            num_layers,
            width,
            num_input_images,
            norm,
        )
        block, counts = ARCHITECTURES[num_layers]

        stem = scale_channels(64, width)
        self.conv1 = nn.Conv2d(3 * num_input_images, stem, 7, stride=2, padding=3, bias=not norm)
        self.bn1 = _norm_layer(stem, norm)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(kernel_size=3, stride=2, padding=1)
        cin = stem
        self.num_ch_enc = [stem]
        for stage, (planes_full, count) in enumerate(zip((64, 128, 256, 512), counts), start=1):
            planes = scale_channels(planes_full, width)
            blocks = []
            for b in range(count):
                stride = 2 if (stage > 1 and b == 0) else 1
                blocks.append(block(cin, planes, stride, norm))
                cin = planes * block.expansion
            self.add_module(f"layer{stage}", nn.Sequential(*blocks))
            self.num_ch_enc.append(cin)
        self._init_weights()

    def _init_weights(self) -> None:
        # torchvision's init: He-normal (fan_out, ReLU) convolutions, BN as the identity map.
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Feature pyramid of a batch of (stacked) images.

        Args:
            x: ``(B, 3 * num_input_images, H, W)`` in [0, 1].

        Returns:
            ``[relu(bn1(conv1)) at 1/2, layer1 at 1/4, layer2 at 1/8, layer3 at 1/16, layer4 at 1/32]``.
        """
        check_images("x", x, 3 * self.num_input_images)
        x = (x - IMAGE_MEAN) / IMAGE_STD
        features = [self.relu(self.bn1(self.conv1(x)))]
        features.append(self.layer1(self.maxpool(features[-1])))
        for layer in (self.layer2, self.layer3, self.layer4):
            features.append(layer(features[-1]))
        return features

    def load_torchvision_state_dict(self, state_dict: Mapping[str, torch.Tensor]) -> None:
        """Load a torchvision ``resnet{18,34,50}`` state dict (e.g. ImageNet weights); ``fc.*`` is dropped.

        For ``num_input_images = n > 1`` and a 3-channel ``conv1.weight``, conv1 is repeated over the n images
        and divided by n (monodepth2's trick: the response to n copies of one image equals the original's).
        ``num_batches_tracked`` may be missing (checkpoints older than PyTorch 0.4.1); those buffers are kept.

        Args:
            state_dict: mapping from torchvision parameter names to tensors.

        Raises:
            ValueError: on missing, unexpected or mis-shaped keys (all listed), or when ``norm=False``.
        """
        if not self.norm:
            raise ValueError(
                "load_torchvision_state_dict: this encoder was built with norm=False (no BatchNorm layers); "
                "torchvision weights need norm=True"
            )
        own = self.state_dict()
        incoming = {k: v for k, v in state_dict.items() if not k.startswith("fc.")}
        n = self.num_input_images
        w = incoming.get("conv1.weight")
        if n > 1 and w is not None and w.ndim == 4 and w.shape[1] == 3:
            incoming["conv1.weight"] = torch.cat([w] * n, dim=1) / n
        missing = [k for k in own if k not in incoming and not k.endswith("num_batches_tracked")]
        unexpected = [k for k in incoming if k not in own]
        mismatched = [
            f"{k}: got {tuple(incoming[k].shape)}, expected {tuple(own[k].shape)}"
            for k in incoming
            if k in own and tuple(incoming[k].shape) != tuple(own[k].shape)
        ]
        if missing or unexpected or mismatched:
            problems = [
                f"{label} ({len(keys)}): {', '.join(keys[:8])}{' ...' if len(keys) > 8 else ''}"
                for label, keys in (("missing", missing), ("unexpected", unexpected), ("shape", mismatched))
                if keys
            ]
            raise ValueError(
                f"load_torchvision_state_dict: state dict does not fit "
                f"ResNetEncoder(num_layers={self.num_layers}, width={self.width}, num_input_images={n}) "
                f"(torchvision weights need width=1.0 and the same num_layers); " + "; ".join(problems)
            )
        merged = dict(own)
        merged.update(incoming)
        self.load_state_dict(merged, strict=True)
