"""Pretrained weights: save, load encoders only or everything, and clear errors."""

from __future__ import annotations

import pytest
import torch

from minidepthcl.models import DepthPoseModel, get_preset
from minidepthcl.models.pretrained import load_pretrained, read_pretrained, save_pretrained


@pytest.fixture
def weights(tmp_path):
    torch.manual_seed(1)
    source = DepthPoseModel.from_config("smoke")
    with torch.no_grad():
        for p in source.parameters():
            p.add_(torch.randn_like(p))
    path = tmp_path / "w.pt"
    save_pretrained(source, get_preset("smoke"), path, {"made_by": "test"})
    return source, path


def _same(a: torch.Tensor, b: torch.Tensor) -> bool:
    return torch.equal(a.half().float(), b.float()) if a.is_floating_point() else torch.equal(a, b)


def test_encoders_only_leaves_decoders_and_pose_head_at_their_init(weights):
    source, path = weights
    torch.manual_seed(2)
    fresh = DepthPoseModel.from_config("smoke")
    init = {k: v.clone() for k, v in fresh.state_dict().items()}
    info = load_pretrained(fresh, get_preset("smoke"), str(path), "encoders")
    assert info == {"made_by": "test"}
    for key, value in fresh.state_dict().items():
        if key.startswith(("depth.encoder.", "pose.encoder.")):
            assert _same(source.state_dict()[key], value), key
        else:
            assert torch.equal(init[key], value), key


def test_all_parts_and_loading_through_the_config(weights):
    source, path = weights
    cfg = get_preset("smoke", pretrained=str(path), pretrained_parts="all")
    model = DepthPoseModel.from_config(cfg)
    for key, value in model.state_dict().items():
        assert _same(source.state_dict()[key], value), key
    assert read_pretrained(str(path))["state_dict"]["depth.encoder.conv1.weight"].dtype == torch.float16


def test_a_learned_k_model_takes_weights_without_the_head_and_keeps_its_initialisation(weights, tmp_path):
    """Tables 3 and 7 start from the same weights as Table 2: every shared tensor is the file's, the
    intrinsics head is the freshly built model's; the reverse (a head in the file, none in the model) is
    refused."""
    source, path = weights
    torch.manual_seed(3)
    fresh = DepthPoseModel.from_config(get_preset("smoke", learn_intrinsics=True))
    head = {k: v.clone() for k, v in fresh.state_dict().items() if k.startswith("pose.intrinsics.")}
    assert head  # the head exists, and only it is not in the file
    load_pretrained(fresh, get_preset("smoke", learn_intrinsics=True), str(path), "all")
    for key, value in fresh.state_dict().items():
        if key in head:
            assert torch.equal(head[key], value), key
        else:
            assert _same(source.state_dict()[key], value), key
    with_head = tmp_path / "with-head.pt"
    save_pretrained(fresh, get_preset("smoke", learn_intrinsics=True), with_head, {"made_by": "test"})
    with pytest.raises(
        ValueError, match=r"another architecture \(learn_intrinsics: weights True vs model False"
    ):
        DepthPoseModel.from_config(get_preset("smoke", pretrained=str(with_head)))


def test_architecture_mismatch_and_bad_files_are_clear_errors(weights, tmp_path):
    _, path = weights
    with pytest.raises(ValueError, match=r"another architecture.*width"):
        DepthPoseModel.from_config(get_preset("tiny", pretrained=str(path)))
    with pytest.raises(ValueError, match=r"no weights file 'nope'.*shipped weights"):
        DepthPoseModel.from_config(get_preset("smoke", pretrained="nope"))
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"garbage")
    with pytest.raises(ValueError, match="is corrupt or truncated"):
        DepthPoseModel.from_config(get_preset("smoke", pretrained=str(bad)))
    with pytest.raises(ValueError, match="pretrained_parts"):
        get_preset("smoke", pretrained_parts="decoder")


def test_the_tiny_preset_starts_from_the_shipped_playground_weights():
    """``tiny`` loads minidepthcl/assets/playground-tiny.pt (all parts); the file says how it was made, from a
    run on the playground domain only, and its tensors are what the built model holds (float16 -> float32)."""
    cfg = get_preset("tiny")
    assert (cfg.pretrained, cfg.pretrained_parts) == ("playground-tiny", "all")
    blob = read_pretrained("playground-tiny")
    info = blob["info"]
    assert info["command"].startswith("minidepthcl pretrain --preset tiny")
    assert list(info["data"]["tasks"]) == ["playground"] and info["steps"] > 0
    model = DepthPoseModel.from_config(cfg)
    state = model.state_dict()
    assert set(state) == set(blob["state_dict"])
    for key, value in blob["state_dict"].items():
        assert torch.equal(state[key].to(value.dtype), value), key
    assert not torch.equal(
        state["depth.encoder.conv1.weight"],
        DepthPoseModel.from_config(cfg.replace(pretrained="")).state_dict()["depth.encoder.conv1.weight"],
    )


def test_every_learned_k_experiment_builds_its_models_on_the_pretrained_presets():
    """The models of ``reproduce --experiment table3/table7`` on each preset with shipped weights build (the
    head-less weights load into the learned-K model)."""
    from minidepthcl import paper_tables
    from minidepthcl.config import build_config

    for name in ("table3", "table7"):
        exp = paper_tables.experiment(name)
        for preset in ("tiny", "tiny-paper-regime"):
            cfg = build_config(preset, exp.methods[-1], sets=list(exp.sets))
            assert cfg.model.learn_intrinsics and cfg.model.pretrained
            model = DepthPoseModel.from_config(cfg.model)
            assert any(k.startswith("pose.intrinsics.") for k in model.state_dict())
