"""Domain specs: intrinsics, depth ranges, masks and per-domain statistics as documented."""

from __future__ import annotations

import json

import numpy as np
import pytest

from data_synth import CUDE4, CUDE5, DOMAINS, PRETRAIN, SKY_DEPTH, get_domain
from data_synth.domains import check_size
from minidepthcl.reference.camera import scale_intrinsics


def test_cude_orders():
    assert CUDE4 == ("vkitti2", "kitti", "nyuv2", "cityscapes")
    assert CUDE5 == (*CUDE4, "ddad")
    assert set(DOMAINS) == set(CUDE5) | set(PRETRAIN) and not set(CUDE5) & set(PRETRAIN)


@pytest.mark.parametrize("name", list(CUDE5))  # playground: a K per sequence (test_ds_playground)
def test_intrinsics_scale_with_size(name):
    spec = get_domain(name)
    K = spec.K(192, 640)
    assert K[0, 0] == pytest.approx(spec.fx_rel * 640) and K[1, 1] == pytest.approx(spec.fy_rel * 192)
    assert K[0, 2] == pytest.approx(319.5) and K[1, 2] == pytest.approx(
        95.5
    )  # centred, pixel centres at integers
    for H, W in ((48, 160), (96, 320)):
        np.testing.assert_allclose(spec.K(H, W), scale_intrinsics(K[None], W / 640, H / 192)[0])
    assert spec.K(48, 160)[0, 2] == pytest.approx(79.5)


def test_cameras_differ():
    fx = {n: d.fx_rel for n, d in DOMAINS.items()}
    assert fx["vkitti2"] == fx["kitti"]  # same camera, sim vs real
    assert len({fx["kitti"], fx["nyuv2"], fx["cityscapes"], fx["ddad"]}) == 4
    assert get_domain("cityscapes").fx_rel == pytest.approx(1.1 * get_domain("kitti").fx_rel, rel=0.01)


def test_evaluation_ranges():
    assert {n: d.eval_max_depth for n, d in DOMAINS.items()} == {
        "vkitti2": 80.0,
        "kitti": 80.0,
        "nyuv2": 10.0,
        "cityscapes": 80.0,
        "ddad": 200.0,
        "playground": 80.0,
    }
    assert all(d.eval_min_depth == 1e-3 for d in DOMAINS.values())
    assert SKY_DEPTH > max(d.eval_max_depth for d in DOMAINS.values())


def test_unknown_domain_lists_valid_ones():
    with pytest.raises(ValueError, match="valid domains: vkitti2, kitti, nyuv2, cityscapes, ddad"):
        get_domain("carla")


@pytest.mark.parametrize("size", [(48, 160), (96, 320), (192, 640), (16, 16)])
def test_sizes_accepted(size):
    assert check_size(size) == size


@pytest.mark.parametrize("size", [(50, 160), (48, 150), (0, 160), (-16, 160), (48.5, 160), "48x160"])
def test_sizes_rejected(size):
    with pytest.raises(ValueError, match="size"):
        check_size(size)


@pytest.mark.parametrize("name", list(DOMAINS))
def test_arrays_and_masks(name, tiny):
    spec = get_domain(name)
    seq = tiny(name)
    T, H, W = seq["depth"].shape
    assert seq["rgb"].shape == (T, H, W, 3) and seq["rgb"].dtype == np.uint8
    assert seq["depth"].dtype == np.float32 and (seq["depth"] > 0).all() and (seq["depth"] <= SKY_DEPTH).all()
    np.testing.assert_allclose(seq["K"], spec.K(H, W, seq["K"][0, 0] / W if spec.fx_rel_range else None))
    sky = seq["depth"] == SKY_DEPTH
    valid = seq["valid"]
    assert not (valid & sky).any() and not (valid & seq["ego"]).any()
    d = seq["depth"][valid]
    assert (d > spec.eval_min_depth).all() and (d < spec.eval_max_depth).all()
    in_range = (
        (seq["depth"] > spec.eval_min_depth) & (seq["depth"] < spec.eval_max_depth) & ~sky & ~seq["ego"]
    )
    np.testing.assert_array_equal(valid, in_range)
    assert not (seq["moving"] & sky).any()
    meta = json.loads(str(seq["meta"]))
    assert meta["domain"] == name and meta["eval_max_depth"] == spec.eval_max_depth
    assert 40 < seq["rgb"].mean() < 215  # exposed: neither black nor blown out
    assert seq["rgb"].std() > 12  # textured, not flat


def test_ego_bonnet_only_in_cityscapes(tiny):
    for name in DOMAINS:
        ego = tiny(name)["ego"]
        if name == "cityscapes":
            frac = ego.mean(axis=(0, 2))  # per row
            assert ego.any() and frac[: len(frac) // 2].max() == 0  # the bottom of the frame only
            assert (ego == ego[0]).all()  # attached to the camera: the same pixels in every frame
            assert 1.0 < tiny(name)["depth"][ego].max() < 3.0
        else:
            assert not ego.any()


def _stats(name, tiny, n=3):
    depth = np.concatenate([tiny(name, index=i)["depth"] for i in range(n)])
    valid = np.concatenate([tiny(name, index=i)["valid"] for i in range(n)])
    return depth, valid


def test_depth_statistics(tiny):
    for name in ("vkitti2", "kitti", "cityscapes"):
        depth, valid = _stats(name, tiny)
        assert 6 < np.median(depth[valid]) < 30, name
        assert (depth < SKY_DEPTH).mean() > 0.6  # mostly surfaces, some sky
    depth, valid = _stats("nyuv2", tiny)
    assert depth.max() < 10.0 and valid.all()  # rooms: every pixel is a surface inside the 10 m range
    assert 1.0 < np.median(depth) < 5.0
    depth, valid = _stats("ddad", tiny)
    far = depth[(depth < SKY_DEPTH)]
    assert (far > 80).mean() > 0.01  # content beyond the urban range, inside ddad's 200 m
    assert np.median(depth[valid]) > 8


def test_depth_is_not_a_function_of_the_row(tiny):
    """Layouts vary (setback, gaps, objects): per-row depth spread across sequences must be large."""
    depth, valid = _stats("kitti", tiny, n=4)
    H = depth.shape[1]
    spread = []
    for r in range(H):
        d = depth[:, r][valid[:, r]]
        if d.size > 50:
            spread.append(np.std(np.log(d)))
    assert np.median(spread) > 0.2


def test_domains_look_different(tiny):
    """Colour statistics differ between domains (the shift must not be a re-colouring only, but it starts
    here)."""
    means = {n: tiny(n)["rgb"].reshape(-1, 3).mean(0) for n in DOMAINS}
    names = list(means)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(means[a] - means[b]).max() > 3, (a, b)
