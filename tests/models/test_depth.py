"""DepthDecoder / DepthNet: output scales, the size rule, init_depth, monodepth2 parameter count."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minidepthcl.models.depth import DepthDecoder, DepthNet, disp_for_depth
from minidepthcl.models.resnet import ResNetEncoder
from minidepthcl.reference.camera import disp_to_depth


def depth_net(width: float = 0.125, decoder_width: float = 0.125, **kwargs) -> DepthNet:
    encoder = ResNetEncoder(18, width)
    return DepthNet(encoder, DepthDecoder(encoder.num_ch_enc, decoder_width, **kwargs))


@pytest.fixture(scope="module")
def net() -> DepthNet:
    torch.manual_seed(0)
    return depth_net()


@pytest.mark.parametrize(
    ("batch", "height", "width"),
    [(1, 64, 64), (3, 96, 320), (2, 192, 224), (1, 48, 160), (2, 40, 56), (1, 72, 200)],
)
def test_four_scales_finest_first(net, batch, height, width):
    disps = net(torch.rand(batch, 3, height, width))
    assert [tuple(d.shape) for d in disps] == [(batch, 1, height >> s, width >> s) for s in range(4)]
    for d in disps:
        assert d.dtype == torch.float32 and bool(((d > 0) & (d < 1)).all())


@pytest.mark.parametrize("size", [(50, 160), (48, 100), (32, 96), (48, 32), (36, 160)])
def test_size_rule_error_names_input_and_rule(net, size):
    rule = "image: height and width must be multiples of 8 and at least 40"
    with pytest.raises(ValueError, match=rf"{rule}.*got {size[0]}x{size[1]}"):
        net(torch.rand(1, 3, *size))


def test_bad_inputs(net):
    with pytest.raises(ValueError, match=r"image: expected 4 dimensions"):
        net(torch.rand(3, 64, 64))
    with pytest.raises(ValueError, match=r"image: expected shape \(B, 3, H, W\)"):
        net(torch.rand(1, 1, 64, 64))
    with pytest.raises(ValueError, match="num_input_images=2"):
        DepthNet(ResNetEncoder(18, 0.125, num_input_images=2), DepthDecoder([8, 8, 16, 32, 64], 0.125))
    with pytest.raises(ValueError, match="decoder: built for encoder channels"):
        DepthNet(ResNetEncoder(18, 0.125), DepthDecoder([16, 16, 32, 64, 128], 0.125))
    with pytest.raises(ValueError, match="scales"):
        DepthDecoder([8, 8, 16, 32, 64], scales=5)


def test_fewer_scales():
    encoder = ResNetEncoder(18, 0.125)
    net = DepthNet(encoder, DepthDecoder(encoder.num_ch_enc, 0.125, scales=2))
    assert [tuple(d.shape) for d in net(torch.rand(1, 3, 64, 64))] == [(1, 1, 64, 64), (1, 1, 32, 32)]
    assert "dispconv_2" not in net.decoder.convs


def test_monodepth2_decoder_at_width_one():
    with torch.device("meta"):
        dec = DepthDecoder([64, 64, 128, 256, 512])
    assert dec.num_ch_dec == [16, 32, 64, 128, 256]
    assert sum(p.numel() for p in dec.parameters()) == 3_152_724  # monodepth2's DepthDecoder (ResNet-18)
    assert tuple(dec.convs["upconv_4_1"].conv.conv.weight.shape) == (256, 256 + 256, 3, 3)
    assert tuple(dec.convs["upconv_0_1"].conv.conv.weight.shape) == (16, 16, 3, 3)  # no skip at level 0
    assert isinstance(dec.convs["upconv_3_0"].conv.pad, torch.nn.ReflectionPad2d)


@pytest.mark.parametrize(
    ("init_depth", "widths"), [(10.0, (0.125, 0.125)), (10.0, (0.25, 0.5)), (3.0, (0.25, 0.5))]
)
def test_init_depth_sets_initial_median_depth(init_depth, widths):
    torch.manual_seed(0)
    net = depth_net(*widths, init_depth=init_depth)
    with torch.no_grad():
        disps = net(torch.rand(4, 3, 48, 160))
    for d in disps:
        _, depth = disp_to_depth(d.double().numpy())
        assert abs(np.median(depth) / init_depth - 1) < 0.1
    bias = net.decoder.convs["dispconv_0"].conv.bias
    p = disp_for_depth(init_depth)
    torch.testing.assert_close(bias, torch.full_like(bias, float(np.log(p / (1 - p)))))


def test_default_init_is_sigmoid_half():
    torch.manual_seed(0)
    with torch.no_grad():
        d = depth_net()(torch.rand(2, 3, 64, 64))[0]
    _, depth = disp_to_depth(d.double().numpy())
    assert 0.1 < np.median(depth) < 0.5  # disp_to_depth(0.5) ~ 0.2 m: the floor the prototype was stuck at


def test_disp_for_depth_inverts_disp_to_depth():
    for depth in (0.2, 1.0, 10.0, 80.0):
        _, back = disp_to_depth(np.full((1, 1, 1, 1), disp_for_depth(depth)))
        assert abs(back.item() - depth) < 1e-9 * depth
    with pytest.raises(ValueError, match="init_depth"):
        disp_for_depth(200.0)


def test_float64_and_determinism():
    torch.manual_seed(3)
    a = depth_net()
    torch.manual_seed(3)
    b = depth_net()
    x = torch.rand(2, 3, 48, 160)
    for da, db in zip(a(x), b(x)):
        assert torch.equal(da, db)
    out = a.double()(x.double())
    assert all(d.dtype == torch.float64 for d in out)
