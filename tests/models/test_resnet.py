"""ResNetEncoder: torchvision key/shape compatibility, the pyramid, loading torchvision weights."""

from __future__ import annotations

import pytest
import torch

from minidepthcl.models._common import scale_channels
from minidepthcl.models.resnet import ResNetEncoder


def torchvision_resnet_table(blocks: tuple[int, int, int, int], bottleneck: bool, in_ch: int = 3) -> dict:
    """Key -> shape of ``torchvision.models.resnet{18,34,50}().state_dict()`` without ``fc``.

    Written out from torchvision's ``ResNet._make_layer``: stage 1 keeps stride 1, the first block of stages
    2-4 has stride 2, a block gets ``downsample.0`` (1x1 conv) + ``downsample.1`` (BN) when its stride
    is not 1 or its input channels differ from ``planes * expansion``; no conv has a bias.
    """
    table: dict[str, tuple[int, ...]] = {}

    def conv(name: str, cout: int, cin: int, k: int) -> None:
        table[f"{name}.weight"] = (cout, cin, k, k)

    def bn(name: str, c: int) -> None:
        for p in ("weight", "bias", "running_mean", "running_var"):
            table[f"{name}.{p}"] = (c,)
        table[f"{name}.num_batches_tracked"] = ()

    conv("conv1", 64, in_ch, 7)
    bn("bn1", 64)
    expansion = 4 if bottleneck else 1
    inplanes = 64
    for stage, (planes, n) in enumerate(zip((64, 128, 256, 512), blocks), start=1):
        for b in range(n):
            p = f"layer{stage}.{b}"
            stride = 2 if stage > 1 and b == 0 else 1
            if bottleneck:
                conv(f"{p}.conv1", planes, inplanes, 1)
                bn(f"{p}.bn1", planes)
                conv(f"{p}.conv2", planes, planes, 3)
                bn(f"{p}.bn2", planes)
                conv(f"{p}.conv3", planes * 4, planes, 1)
                bn(f"{p}.bn3", planes * 4)
            else:
                conv(f"{p}.conv1", planes, inplanes, 3)
                bn(f"{p}.bn1", planes)
                conv(f"{p}.conv2", planes, planes, 3)
                bn(f"{p}.bn2", planes)
            if stride != 1 or inplanes != planes * expansion:
                conv(f"{p}.downsample.0", planes * expansion, inplanes, 1)
                bn(f"{p}.downsample.1", planes * expansion)
            inplanes = planes * expansion
    return table


def shapes(module: torch.nn.Module) -> dict[str, tuple[int, ...]]:
    return {k: tuple(v.shape) for k, v in module.state_dict().items()}


@pytest.mark.parametrize(
    ("num_layers", "blocks", "bottleneck", "params"),
    [  # torchvision's published counts (11,689,512 / 21,797,672 / 25,557,032) minus fc
        (18, (2, 2, 2, 2), False, 11_689_512 - 513_000),
        (34, (3, 4, 6, 3), False, 21_797_672 - 513_000),
        (50, (3, 4, 6, 3), True, 25_557_032 - 2_049_000),
    ],
)
def test_state_dict_matches_torchvision(num_layers, blocks, bottleneck, params):
    with torch.device("meta"):  # shapes only: no memory, no init cost
        enc = ResNetEncoder(num_layers)
    assert shapes(enc) == torchvision_resnet_table(blocks, bottleneck)
    assert list(enc.state_dict()) == list(torchvision_resnet_table(blocks, bottleneck))  # same order too
    assert sum(p.numel() for p in enc.parameters()) == params


def test_resnet18_literal_spot_checks():
    with torch.device("meta"):
        sd = shapes(ResNetEncoder(18))
        sd2 = shapes(ResNetEncoder(18, num_input_images=2))
    assert len(sd) == 120  # torchvision resnet18: 122 keys, 2 of them fc
    assert sd["conv1.weight"] == (64, 3, 7, 7)
    assert sd["layer1.0.conv1.weight"] == (64, 64, 3, 3)
    assert sd["layer2.0.downsample.0.weight"] == (128, 64, 1, 1)
    assert sd["layer4.1.bn2.running_var"] == (512,)
    assert "layer1.0.downsample.0.weight" not in sd and not any(k.startswith("fc.") for k in sd)
    assert sd2["conv1.weight"] == (64, 6, 7, 7)


def test_width_rule_and_pyramid_shapes():
    enc = ResNetEncoder(18, width=0.25)
    assert enc.num_ch_enc == [16, 16, 32, 64, 128]
    assert ResNetEncoder(18, width=0.1).num_ch_enc == [8, 8, 13, 26, 51]  # round half up, >= 8
    assert ResNetEncoder(50, width=0.125).num_ch_enc == [8, 32, 64, 128, 256]
    assert scale_channels(64, 1.0) == 64 and scale_channels(20, 0.125) == 8
    feats = enc(torch.rand(2, 3, 64, 160))
    assert [tuple(f.shape) for f in feats] == [
        (2, 16, 32, 80),
        (2, 16, 16, 40),
        (2, 32, 8, 20),
        (2, 64, 4, 10),
        (2, 128, 2, 5),
    ]


def test_init_is_torchvision():
    torch.manual_seed(0)
    enc = ResNetEncoder(18, width=0.5)
    w = enc.layer3[0].conv1.weight  # kaiming normal, fan_out = cout * 9
    assert abs(w.std().item() - (2.0 / (w.shape[0] * 9)) ** 0.5) < 0.05 * w.std().item()
    assert torch.equal(enc.bn1.weight, torch.ones_like(enc.bn1.weight))
    assert torch.equal(enc.layer4[1].bn2.bias, torch.zeros_like(enc.layer4[1].bn2.bias))
    assert enc.conv1.bias is None


def test_norm_false_has_no_batchnorm_and_conv_biases():
    enc = ResNetEncoder(18, width=0.125, norm=False)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in enc.modules())
    assert enc.conv1.bias is not None and torch.equal(enc.conv1.bias, torch.zeros_like(enc.conv1.bias))
    assert len(enc(torch.rand(1, 3, 64, 64))) == 5
    with pytest.raises(ValueError, match="norm=False"):
        enc.load_torchvision_state_dict(ResNetEncoder(18, width=0.125).state_dict())


def _randomised(enc: ResNetEncoder) -> ResNetEncoder:
    """Non-trivial BN statistics and affine parameters, so a round trip that forgot any buffer would show."""
    with torch.no_grad():
        for m in enc.modules():
            if isinstance(m, torch.nn.BatchNorm2d):
                m.running_mean.uniform_(-0.2, 0.2)
                m.running_var.uniform_(0.5, 2.0)
                m.weight.uniform_(0.5, 1.5)
                m.bias.uniform_(-0.1, 0.1)
    return enc.eval()


def test_load_round_trip_drops_fc_and_tolerates_missing_num_batches_tracked():
    torch.manual_seed(0)
    a = _randomised(ResNetEncoder(18, width=0.25))
    sd = dict(a.state_dict())
    sd["fc.weight"], sd["fc.bias"] = torch.zeros(1000, 128), torch.zeros(1000)
    torch.manual_seed(1)
    b = ResNetEncoder(18, width=0.25)
    b.load_torchvision_state_dict(sd)
    b.eval()
    x = torch.rand(2, 3, 64, 96)
    for fa, fb in zip(a(x), b(x)):
        assert torch.equal(fa, fb)
    old = {k: v for k, v in sd.items() if not k.endswith("num_batches_tracked")}  # pre-0.4.1 checkpoints
    ResNetEncoder(18, width=0.25).load_torchvision_state_dict(old)


def test_load_into_two_image_encoder_repeats_conv1_over_images():
    torch.manual_seed(0)
    a = _randomised(ResNetEncoder(18, width=0.25))
    b = ResNetEncoder(18, width=0.25, num_input_images=2)
    b.load_torchvision_state_dict(a.state_dict())
    b.eval()
    w = a.conv1.weight
    assert torch.equal(b.conv1.weight, torch.cat([w, w], dim=1) / 2)
    # n copies of one image through the repeated-and-divided conv1 give the 1-image response (float64: exact
    # up to summation order)
    x = torch.rand(2, 3, 64, 64, dtype=torch.float64)
    for fa, fb in zip(a.double()(x), b.double()(torch.cat([x, x], dim=1))):
        torch.testing.assert_close(fb, fa, rtol=1e-12, atol=1e-12)
    # a 6-channel conv1 (a 2-image encoder's own state dict) loads as it is
    c = ResNetEncoder(18, width=0.25, num_input_images=2).double()
    c.load_torchvision_state_dict(b.state_dict())
    assert torch.equal(c.conv1.weight, b.conv1.weight)


def test_load_errors_list_the_problems():
    sd = ResNetEncoder(18, width=0.25).state_dict()
    with pytest.raises(
        ValueError, match=r"shape \(\d+\): conv1.weight: got \(16, 3, 7, 7\), expected \(8, 3"
    ):
        ResNetEncoder(18, width=0.125).load_torchvision_state_dict(sd)
    broken = dict(sd)
    del broken["layer2.0.conv1.weight"]
    broken["layer9.weight"] = torch.zeros(1)
    with pytest.raises(
        ValueError, match=r"missing \(1\): layer2.0.conv1.weight; unexpected \(1\): layer9.weight"
    ):
        ResNetEncoder(18, width=0.25).load_torchvision_state_dict(broken)
    with pytest.raises(ValueError, match="missing"):
        ResNetEncoder(34, width=0.25).load_torchvision_state_dict(sd)


def test_bad_arguments_and_inputs():
    with pytest.raises(ValueError, match=r"num_layers: expected one of \[18, 34, 50\]"):
        ResNetEncoder(101)
    with pytest.raises(ValueError, match="width"):
        ResNetEncoder(18, width=0.0)
    with pytest.raises(ValueError, match="num_input_images"):
        ResNetEncoder(18, num_input_images=0)
    enc = ResNetEncoder(18, width=0.125, num_input_images=2)
    with pytest.raises(ValueError, match=r"x: expected shape \(B, 6, H, W\)"):
        enc(torch.rand(1, 3, 64, 64))
    with pytest.raises(TypeError, match="floating-point"):
        enc(torch.zeros(1, 6, 64, 64, dtype=torch.uint8))
