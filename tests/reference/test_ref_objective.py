"""objective.py: L_depth, the STC map, Algorithm 1's crop windows, L_STC and L_total."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import FEW, PROPERTY, random_K, random_pose, seeds
from scipy import stats

from minidepthcl.reference.camera import disp_to_depth
from minidepthcl.reference.objective import (
    crop_window,
    depth_loss,
    normalise_depth_scale,
    stc_loss,
    stc_map,
    synthesize_targets,
    total_loss,
    upsampled_depths,
    warp_depths,
)
from minidepthcl.reference.photometric import min_reprojection, photometric_error
from minidepthcl.reference.smoothness import smoothness_loss
from minidepthcl.reference.warp import resize_bilinear, view_synthesis


class _FixedNormalGenerator(np.random.Generator):
    """A real Generator whose normal() returns a chosen value (integers() stays random)."""

    value = 0.5

    def normal(self, loc=0.0, scale=1.0, size=None):
        return self.value


def FixedNormal(value: float, seed: int = 0) -> np.random.Generator:
    rng = _FixedNormalGenerator(np.random.PCG64(seed))
    rng.value = value
    return rng


def decoder_disps(rng: np.random.Generator, batch: int, height: int, width: int, n_scales: int = 4):
    return [rng.uniform(0.05, 0.95, (batch, 1, height >> i, width >> i)) for i in range(n_scales)]


# ----------------------------------------------------------------------------------------- L_depth


def test_upsampled_depths_upsamples_the_disparity_before_converting():
    disp = np.array([[[[0.0, 1.0]]]])  # sigmoid 0 and 1: 100 m and 0.1 m
    inv, depth = upsampled_depths([disp], 1, 4)
    scaled = 0.01 + (10 - 0.01) * np.array([0.0, 0.25, 0.75, 1.0])  # bilinear on the sigmoid output
    np.testing.assert_allclose(inv[0, 0, 0, 0], scaled, rtol=1e-12)
    np.testing.assert_allclose(depth[0, 0, 0, 0], 1 / scaled, rtol=1e-12)
    # upsampling depth instead would put 75 m at u = 1, not ~0.4 m
    assert resize_bilinear(disp_to_depth(disp)[1], 1, 4)[0, 0, 0, 1] > 70 > depth[0, 0, 0, 0, 1]


@PROPERTY
@given(seed=seeds)
def test_upsampled_depths_per_scale(seed):
    rng = np.random.default_rng(seed)
    disps = decoder_disps(rng, 2, 8, 16)
    inv, depth = upsampled_depths(disps, 8, 16, 0.5, 50.0)
    assert inv.shape == depth.shape == (4, 2, 1, 8, 16)
    for i, disp in enumerate(disps):
        expected_inv, expected_depth = disp_to_depth(resize_bilinear(disp, 8, 16), 0.5, 50.0)
        np.testing.assert_array_equal(inv[i], expected_inv)
        np.testing.assert_array_equal(depth[i], expected_depth)
    np.testing.assert_allclose(inv * depth, 1.0, rtol=1e-12)


@FEW
@given(seed=seeds, padding=st.sampled_from(["zeros", "border"]))
def test_synthesize_targets_is_view_synthesis_per_scale_and_source(seed, padding):
    rng = np.random.default_rng(seed)
    sources = rng.random((2, 2, 3, 4, 6))
    depths = rng.uniform(1, 10, (3, 2, 1, 4, 6))
    K = random_K(rng, 2, 4, 6)
    T = np.stack([random_pose(rng, 2) for _ in range(2)], axis=1)
    out = synthesize_targets(sources, depths, K, T, padding)
    assert out.shape == (3, 2, 2, 3, 4, 6)
    for i in range(3):
        for j in range(2):
            expected = view_synthesis(sources[:, j], depths[i], K, T[:, j], padding)
            np.testing.assert_array_equal(out[i, :, j], expected)


@FEW
@given(seed=seeds, automask=st.booleans(), weight=st.floats(0.0, 1.0))
def test_depth_loss_is_the_supplementary_formula(seed, automask, weight):
    rng = np.random.default_rng(seed)
    B, H, W = 2, 8, 12
    target, sources = rng.random((B, 3, H, W)), rng.random((B, 2, 3, H, W))
    disps = decoder_disps(rng, B, H, W, n_scales=3)
    K = random_K(rng, B, H, W)
    T = np.tile(np.eye(4), (B, 2, 1, 1))
    T[:, :, :3, 3] = rng.uniform(-0.3, 0.3, (B, 2, 3))  # small motions: most pixels stay inside the source
    out = depth_loss(target, sources, disps, K, T, smoothness_weight=weight, automask=automask)

    inv, depth = upsampled_depths(disps, H, W)
    photometric, smoothness = [], []
    for i in range(3):
        warped = synthesize_targets(sources, depth, K, T)[i]
        loss_map, mask = min_reprojection(target, warped, sources if automask else None)
        np.testing.assert_array_equal(out["loss_maps"][i], loss_map)
        np.testing.assert_array_equal(out["automasks"][i], mask)
        photometric.append(loss_map.mean())
        smoothness.append(weight / 2**i * smoothness_loss(inv[i], target))  # lambda / 2^(i - 1), 1-based i
    assert math.isclose(out["photometric"], np.mean(photometric), rel_tol=1e-12)
    assert math.isclose(out["smoothness"], np.mean(smoothness), rel_tol=1e-12, abs_tol=1e-300)
    assert math.isclose(out["loss"], np.mean(np.add(photometric, smoothness)), rel_tol=1e-12)
    assert out["warped"].shape == (3, B, 2, 3, H, W)
    assert out["depths"].shape == out["loss_maps"].shape == out["automasks"].shape == (3, B, 1, H, W)
    assert out["automasks"].dtype == bool
    if not automask:
        assert out["automasks"].all()
    assert all(isinstance(out[k], float) for k in ("loss", "photometric", "smoothness"))


def test_depth_loss_is_lower_for_the_true_depth():
    # A fronto-parallel textured plane at 5 m, the source camera 1 m to the right (t_x = -1 in T_{s<-t}),
    # fx = 10: at the true depth the synthesis is a 2-pixel shift that reproduces the target except at the
    # left border.
    rng = np.random.default_rng(0)
    H, W = 6, 16
    scene = rng.random((1, 3, H, W + 2))
    target, source = scene[..., :W], scene[..., 2:]
    K = np.array([[[10.0, 0, 7.5], [0, 10.0, 2.5], [0, 0, 1]]])
    T = np.eye(4)[None, None].copy()
    T[0, 0, 0, 3] = -1.0  # u_s = u_t + fx t / d = u_t - 2, and source[u_t - 2] = scene[u_t] = target[u_t]
    sources = source[:, None]

    def loss_at(depth_m: float) -> float:
        sigmoid = (1 / depth_m - 0.01) / (10 - 0.01)
        return depth_loss(target, sources, [np.full((1, 1, H, W), sigmoid)], K, T, automask=False)["loss"]

    assert loss_at(5.0) < 0.5 * min(loss_at(2.5), loss_at(10.0))


def test_depth_loss_weights_scale_i_by_lambda_over_2_pow_i_minus_1():
    image = np.full((1, 3, 2, 4), 0.5)
    ramp = np.array([0.0, 1 / 3, 2 / 3, 1.0]).reshape(1, 1, 1, 4).repeat(2, axis=2)
    K = np.array([[[2.0, 0, 1.5], [0, 2.0, 0.5], [0, 0, 1]]])
    T = np.tile(np.eye(4), (1, 2, 1, 1))
    for n_scales in (1, 2, 4):
        out = depth_loss(
            image,
            np.stack([image, image], 1),
            [ramp] * n_scales,
            K,
            T,
            smoothness_weight=1.0,
            min_depth=0.5,
            max_depth=1.0,
        )
        weights = [1 / 2**i for i in range(n_scales)]  # each S_i = 2/9 (see the doctest)
        assert math.isclose(out["smoothness"], 2 / 9 * np.mean(weights), rel_tol=1e-12)
        assert out["photometric"] == 0.0


# ----------------------------------------------------------------------------------------- STC map


@PROPERTY
@given(seed=seeds, rho=st.floats(0.0, 1.0))
def test_stc_map_is_the_photometric_error_without_min_or_mask(seed, rho):
    rng = np.random.default_rng(seed)
    context, working = rng.random((3, 3, 4, 5)), rng.random((3, 3, 4, 5))
    out = stc_map(context, working, rho)
    np.testing.assert_array_equal(out, photometric_error(context, working, rho))
    np.testing.assert_allclose(out, stc_map(working, context, rho), rtol=1e-14)
    assert out.shape == (3, 1, 4, 5) and (out >= 0).all()
    np.testing.assert_array_equal(stc_map(context, context, rho), 0.0)


# ----------------------------------------------------------------------------------------- Algorithm 1 crops


def test_crop_window_makes_exactly_three_draws_in_order():
    for seed in range(20):
        rng, replay = np.random.default_rng(seed), np.random.default_rng(seed)
        top, left, h, w = crop_window(37, 91, rng)
        r = float(np.clip(replay.normal(0.5, 0.1), 0.1, 1.0))
        assert (h, w) == (max(1, math.floor(r * 37 + 0.5)), max(1, math.floor(r * 91 + 0.5)))
        assert top == replay.integers(0, 37 - h + 1)
        assert left == replay.integers(0, 91 - w + 1)
        assert rng.random() == replay.random()  # same state afterwards: nothing else was drawn
        assert all(type(v) is int for v in (top, left, h, w))


@pytest.mark.parametrize(
    ("normal", "height", "width", "expected_hw"),
    [
        (0.5, 5, 7, (3, 4)),  # 2.5 and 3.5 round half up (Python's round() would give 2 and 4)
        (0.5, 48, 160, (24, 80)),
        (-3.0, 48, 160, (5, 16)),  # clipped to 0.1: 4.8 -> 5
        (-3.0, 4, 4, (1, 1)),  # 0.4 + 0.5 floors to 0: at least one pixel
        (7.0, 6, 9, (6, 9)),  # clipped to 1: the whole map
        (0.149, 10, 10, (1, 1)),  # 1.49 + 0.5 -> 1
        (0.15, 10, 10, (2, 2)),  # 1.5 + 0.5 -> 2
    ],
)
def test_crop_window_clip_and_round_half_up(normal, height, width, expected_hw):
    top, left, h, w = crop_window(height, width, FixedNormal(normal))
    assert (h, w) == expected_hw
    assert 0 <= top <= height - h and 0 <= left <= width - w


def test_crop_window_full_map_has_a_single_position():
    assert crop_window(6, 9, FixedNormal(5.0))[:2] == (0, 0)
    assert crop_window(1, 1, np.random.default_rng(0)) == (0, 0, 1, 1)


def test_crop_ratio_statistics():
    rng = np.random.default_rng(12345)
    H, W = 1000, 2000
    windows = np.array([crop_window(H, W, rng) for _ in range(4000)])
    top, left, h, w = windows.T
    ratio = h / H
    assert abs(ratio.mean() - 0.5) < 0.006  # 4 standard errors of the mean (0.1 / sqrt(4000) = 0.0016)
    assert abs(ratio.std() - 0.1) < 0.006
    assert ratio.min() >= 0.1 and ratio.max() <= 1.0
    np.testing.assert_allclose(w / W, ratio, atol=1 / H)  # one ratio for both sides
    assert (top >= 0).all() and (top + h <= H).all() and (left >= 0).all() and (left + w <= W).all()


def test_crop_positions_are_uniform():
    # Condition on the most frequent window size so that the position range is fixed: on a 10 x 12 map,
    # crop_h = 5 (r in [0.45, 0.55)) leaves top in 0..5, crop_w = 6 (r in [0.458, 0.542)) leaves left in 0..6.
    rng = np.random.default_rng(777)
    top, left, h, w = np.array([crop_window(10, 12, rng) for _ in range(6000)]).T
    for position, n_positions in ((top[h == 5], 6), (left[w == 6], 7)):
        assert len(position) > 1000
        counts = np.bincount(position, minlength=n_positions)
        assert len(counts) == n_positions
        assert stats.chisquare(counts).pvalue > 1e-3


def test_crop_windows_cover_every_position_of_a_small_map():
    rng = np.random.default_rng(5)
    hits = np.zeros((4, 6), dtype=int)
    for _ in range(500):
        top, left, h, w = crop_window(4, 6, rng)
        hits[top : top + h, left : left + w] += 1
    assert (hits > 0).all()


# ----------------------------------------------------------------------------------------- L_STC, L_total


def test_stc_loss_replays_algorithm_1():
    rng = np.random.default_rng(9)
    maps = rng.random((2, 4, 3, 1, 12, 20))
    loss = stc_loss(maps, np.random.default_rng(99))
    replay = np.random.default_rng(99)
    total = 0.0
    for j in range(2):  # Algorithm 1, literally
        stc_j = 0.0
        for i in range(4):
            top, left, h, w = crop_window(12, 20, replay)
            cropped = maps[j, i, :, 0, top : top + h, left : left + w]  # the batch shares the window
            stc_j += cropped.sum() / cropped.size
        total += stc_j / 4
    assert math.isclose(loss, total / 2, rel_tol=1e-12)
    # windows of different sizes: the mean of the per-window means, not the mean of all cropped pixels
    assert not math.isclose(loss, maps.mean(), rel_tol=1e-6)


def test_stc_loss_without_crop_is_the_plain_mean_and_draws_nothing():
    maps = np.random.default_rng(1).random((2, 4, 2, 1, 6, 8))
    rng, untouched = np.random.default_rng(3), np.random.default_rng(3)
    assert math.isclose(stc_loss(maps, rng, crop=False), maps.mean(), rel_tol=1e-12)
    assert stc_loss(maps, crop=False) == stc_loss(maps, None, False)
    assert rng.random() == untouched.random()


def test_stc_loss_of_constant_maps_ignores_the_crop():
    maps = np.arange(8.0).reshape(2, 4, 1, 1, 1, 1) * np.ones((1, 1, 2, 1, 6, 8))
    assert stc_loss(maps, np.random.default_rng(0)) == 3.5


def test_total_loss():
    assert math.isclose(total_loss(0.5, 2.0), 0.5 + 0.1 * 2.0)
    assert total_loss(0.5, 123.0, beta=0.0) == 0.5
    assert isinstance(total_loss(np.float32(1.0), 1), float)


def test_normalise_depth_scale_by_hand():
    # one map, inverse depths 1 and 3 (mean 2), d = 2 m: inverse depths 1/4 and 3/4 (mean 1/2), depths 4, 4/3
    out = normalise_depth_scale(np.array([1.0, 3.0]).reshape(1, 1, 1, 1, 2), 2.0)
    np.testing.assert_allclose(out.ravel(), [4.0, 4.0 / 3.0], rtol=0, atol=1e-15)


@PROPERTY
@given(seed=seeds, d=st.floats(0.1, 50.0), scale=st.floats(1e-3, 1e3))
def test_normalise_depth_scale_fixes_every_maps_mean_and_forgets_its_scale(seed, d, scale):
    rng = np.random.default_rng(seed)
    inv = np.exp(rng.uniform(-3, 2, (3, 2, 1, 4, 5)))
    out = normalise_depth_scale(inv, d)
    np.testing.assert_allclose((1 / out).mean(axis=(2, 3, 4)), np.full((3, 2), 1 / d), rtol=1e-12)
    # a per-map scale of the prediction (what monocular training cannot see) does not change the result
    per_map = scale * np.exp(rng.uniform(-2, 2, (3, 2, 1, 1, 1)))
    np.testing.assert_allclose(normalise_depth_scale(per_map * inv, d), out, rtol=1e-12)
    # and the depth ratios within a map are those of the prediction
    corner = out[..., :1, :1] * inv[..., :1, :1]
    np.testing.assert_allclose(out * inv, np.broadcast_to(corner, out.shape), rtol=1e-12)


@pytest.mark.parametrize("seed", range(3))
def test_depth_loss_with_depth_scale_warps_with_the_normalised_depth(seed):
    rng = np.random.default_rng(seed)
    B, H, W = 2, 6, 8
    target, sources = rng.random((B, 3, H, W)), rng.random((B, 2, 3, H, W))
    disps = [rng.uniform(0.2, 0.8, (B, 1, H, W)), rng.uniform(0.2, 0.8, (B, 1, 3, 4))]
    K, T = random_K(rng, B, H, W), np.stack([random_pose(rng, B), random_pose(rng, B)], axis=1)
    out = depth_loss(target, sources, disps, K, T, depth_scale=3.0)
    inv, _ = upsampled_depths(disps, H, W)
    expected = normalise_depth_scale(inv, 3.0)
    np.testing.assert_allclose(out["depths"], expected, rtol=1e-12)
    np.testing.assert_allclose(out["warped"], synthesize_targets(sources, expected, K, T), rtol=0, atol=1e-12)
    # the smoothness term is scale-invariant already: normalising leaves it as it was
    plain = depth_loss(target, sources, disps, K, T)
    assert out["smoothness"] == pytest.approx(plain["smoothness"], rel=1e-12)


def test_depth_loss_depth_scale_is_the_identity_on_a_map_already_at_that_scale():
    # a constant sigmoid 0.5 with the range (1, 3) m: inverse depth 1/3 + 0.5 (1 - 1/3) = 2/3, depth 1.5 m
    rng = np.random.default_rng(5)
    B, H, W = 1, 5, 7
    target, sources = rng.random((B, 3, H, W)), rng.random((B, 2, 3, H, W))
    K, T = random_K(rng, B, H, W), np.stack([random_pose(rng, B), random_pose(rng, B)], axis=1)
    args = (target, sources, [np.full((B, 1, H, W), 0.5)], K, T)
    plain = depth_loss(*args, min_depth=1.0, max_depth=3.0)
    normalised = depth_loss(*args, min_depth=1.0, max_depth=3.0, depth_scale=1.5)
    np.testing.assert_allclose(plain["depths"], 1.5, rtol=1e-14)
    np.testing.assert_allclose(normalised["warped"], plain["warped"], rtol=0, atol=1e-12)
    assert normalised["loss"] == pytest.approx(plain["loss"], rel=1e-12)


@PROPERTY
@given(seed=seeds, d=st.sampled_from([0.0, 0.5, 3.0, 20.0]))
def test_warp_depths_is_upsampled_depths_then_normalise_when_depth_scale_is_on(seed, d):
    rng = np.random.default_rng(seed)
    disps = [rng.uniform(0.05, 0.95, (2, 1, 6, 8)), rng.uniform(0.05, 0.95, (2, 1, 3, 4))]
    inv, depths = warp_depths(disps, 6, 8, 0.5, 50.0, depth_scale=d)
    plain_inv, plain = upsampled_depths(disps, 6, 8, 0.5, 50.0)
    np.testing.assert_array_equal(inv, plain_inv)  # the smoothness input is never normalised
    np.testing.assert_array_equal(depths, normalise_depth_scale(plain_inv, d) if d > 0 else plain)


def test_warp_depths_is_what_depth_loss_warps_with():
    rng = np.random.default_rng(11)
    B, H, W = 1, 5, 6
    target, sources = rng.random((B, 3, H, W)), rng.random((B, 2, 3, H, W))
    disps = [rng.uniform(0.2, 0.8, (B, 1, H, W))]
    K, T = random_K(rng, B, H, W), np.stack([random_pose(rng, B), random_pose(rng, B)], axis=1)
    for d in (0.0, 3.0):
        np.testing.assert_array_equal(
            depth_loss(target, sources, disps, K, T, depth_scale=d)["depths"],
            warp_depths(disps, H, W, depth_scale=d)[1],
        )
