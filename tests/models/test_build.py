"""Presets, build_models, DepthPoseModel: gradients reach every parameter, determinism, float64."""

from __future__ import annotations

import pytest
import torch

from minidepthcl.models import (
    PRESETS,
    DepthNet,
    DepthPoseModel,
    ModelConfig,
    PoseNet,
    build_models,
    get_preset,
)


def frames(cfg: ModelConfig, batch: int = 2, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    shape = (cfg.image_height, cfg.image_width)
    return torch.rand(batch, 3, *shape, generator=gen), torch.rand(batch, 2, 3, *shape, generator=gen)


def test_presets_and_unknown_name():
    assert set(PRESETS) >= {"smoke", "tiny", "paper"}
    paper = get_preset("paper")
    assert (paper.num_layers, paper.width, paper.decoder_width, paper.image_height, paper.image_width) == (
        18,
        1.0,
        1.0,
        192,
        640,
    )
    assert (paper.rotation_scale, paper.translation_scale) == (0.01, 0.01)
    tiny = get_preset("tiny")
    assert (tiny.image_height, tiny.image_width, tiny.width, tiny.decoder_width) == (48, 160, 0.25, 0.5)
    with pytest.raises(ValueError, match="unknown name 'huge'; valid presets: smoke, tiny, paper"):
        get_preset("huge")
    with pytest.raises(ValueError, match="unknown name"):
        DepthPoseModel.from_config("huge")


def test_config_validation():
    with pytest.raises(
        ValueError, match="image_height, image_width: height and width must be multiples of 8"
    ):
        ModelConfig(image_height=50)
    with pytest.raises(ValueError, match="pair_order"):
        ModelConfig(pair_order="reverse")
    with pytest.raises(ValueError, match="init_depth"):
        ModelConfig(init_depth=150.0)
    with pytest.raises(ValueError, match="pose_num_layers"):
        ModelConfig(pose_num_layers=19)
    with pytest.raises(TypeError):
        get_preset("tiny", not_a_field=1)
    cfg = get_preset("tiny", learn_intrinsics=True)
    fx_over_w, fy_over_h = cfg.intrinsics_init
    assert fx_over_w * cfg.image_width == pytest.approx(fy_over_h * cfg.image_height)  # square pixels


def test_build_models_follows_config():
    cfg = get_preset("smoke", init_depth=10.0, learn_intrinsics=True, pair_order="target_first")
    depth, pose = build_models(cfg)
    assert isinstance(depth, DepthNet) and isinstance(pose, PoseNet)
    assert depth.encoder.num_ch_enc == [8, 8, 16, 32, 64] and depth.decoder.init_depth == 10.0
    assert pose.pair_order == "target_first" and pose.learn_intrinsics
    assert (pose.rotation_scale, pose.translation_scale) == (cfg.rotation_scale, cfg.translation_scale)


@pytest.mark.parametrize("name", ["smoke", "tiny"])
def test_forward_shapes_of_cpu_presets(name):
    model = DepthPoseModel.from_config(name)
    target, sources = frames(model.config)
    disps = model.forward_depth(target)
    h, w = model.config.image_height, model.config.image_width
    assert [tuple(d.shape) for d in disps] == [(2, 1, h >> s, w >> s) for s in range(4)]
    T, K = model.forward_pose(target, sources)
    assert T.shape == (2, 2, 4, 4) and K is None
    disps2, (T2, _) = model(target, sources)
    assert len(disps2) == 4 and T2.shape == T.shape


@pytest.mark.parametrize("norm", [True, False])
def test_gradients_reach_every_parameter(norm):
    torch.manual_seed(0)
    # zero_init=False: with the zero-initialised pose head, everything before it gets exactly zero gradient at
    # the first step (documented in PoseNet); that case is checked below.
    cfg = get_preset("smoke", zero_init=False, learn_intrinsics=True, norm=norm)
    model = DepthPoseModel.from_config(cfg)
    target, sources = frames(model.config)
    disps, (T, K) = model(target, sources)
    (sum(d.mean() for d in disps) + T.sum() + K.sum() / 100).backward()
    dead = [n for n, p in model.named_parameters() if p.grad is None or not bool(p.grad.abs().sum() > 0)]
    assert dead == []


def test_zero_init_pose_trains_last_layer_first():
    model = DepthPoseModel.from_config("smoke")
    target, sources = frames(model.config)
    T = model.forward_pose(target, sources).T
    # not T.sum(): at the identity, its gradients from the inverted t-1 and the direct t+1 transform cancel
    (T * torch.rand(T.shape, generator=torch.Generator().manual_seed(0))).sum().backward()
    grads = {n: p.grad for n, p in model.pose.named_parameters()}
    assert grads["decoder.pose_2.weight"].abs().sum() > 0 and grads["decoder.pose_2.bias"].abs().sum() > 0
    assert all(g is not None and not g.any() for n, g in grads.items() if not n.startswith("decoder.pose_2"))


def test_determinism_under_manual_seed():
    outs = []
    for _ in range(2):
        torch.manual_seed(7)
        model = DepthPoseModel.from_config(get_preset("smoke", zero_init=False))
        target, sources = frames(model.config)
        outs.append((model.state_dict(), model.forward_depth(target), model.forward_pose(target, sources).T))
    (sd_a, d_a, T_a), (sd_b, d_b, T_b) = outs
    assert all(torch.equal(sd_a[k], sd_b[k]) for k in sd_a)
    assert all(torch.equal(x, y) for x, y in zip(d_a, d_b)) and torch.equal(T_a, T_b)


def test_float64():
    model = DepthPoseModel.from_config(get_preset("smoke", learn_intrinsics=True)).double()
    target, sources = frames(model.config)
    disps, (T, K) = model(target.double(), sources.double())
    assert all(d.dtype == torch.float64 for d in disps) and T.dtype == K.dtype == torch.float64
    assert all(torch.isfinite(d).all() for d in disps) and torch.isfinite(T).all()


def test_state_dict_is_the_ema_unit():
    torch.manual_seed(0)
    wm = DepthPoseModel.from_config("smoke")
    cm = DepthPoseModel.from_config("smoke")
    cm.load_state_dict(wm.state_dict())
    keys = list(wm.state_dict())
    assert any(k.startswith("depth.encoder.layer1") for k in keys) and any(
        k.startswith("pose.decoder") for k in keys
    )
    assert any(k.endswith("running_mean") for k in keys)
    target, _ = frames(wm.config)
    wm.eval(), cm.eval()
    assert all(torch.equal(a, b) for a, b in zip(wm.forward_depth(target), cm.forward_depth(target)))
