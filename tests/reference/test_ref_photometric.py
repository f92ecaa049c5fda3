"""photometric.py and smoothness.py: SSIM, photometric error, min-reprojection/automasking, smoothness."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import PROPERTY, seeds, sizes

from minidepthcl.reference.photometric import (
    AUTOMASK_TIE_TOLERANCE,
    SSIM_C1,
    SSIM_C2,
    min_reprojection,
    photometric_error,
    ssim,
)
from minidepthcl.reference.smoothness import smoothness_loss

unit = st.floats(0.0, 1.0)
rhos = st.floats(0.0, 1.0)

# ----------------------------------------------------------------------------------------- SSIM


@pytest.mark.parametrize(("a", "b"), [(0.0, 0.01), (0.5, 0.5), (0.2, 0.8), (1.0, 0.0)])
def test_ssim_of_a_constant_pair(a, b):
    # sigma = 0 everywhere: SSIM = (2ab + C1) / (a^2 + b^2 + C1) * C2 / C2
    out = ssim(np.full((1, 3, 3, 4), a), np.full((1, 3, 3, 4), b))
    np.testing.assert_allclose(out, (2 * a * b + SSIM_C1) / (a * a + b * b + SSIM_C1), rtol=1e-12)


def test_ssim_of_stripes_against_their_negative_by_hand():
    # x = [[0, 1], [0, 1]]: reflection padding gives rows [1, 0, 1, 0], so the 3x3 windows hold 6 ones of 9
    # (column 0) and 3 of 9 (column 1): mu_x = (2/3, 1/3), sigma_x = 2/9. y = 1 - x: mu_y = (1/3, 2/3),
    # sigma_y = 2/9, sigma_xy = E[x (1 - x)] - mu_x mu_y = -2/9.
    x = np.array([[0.0, 1.0], [0.0, 1.0]]).reshape(1, 1, 2, 2)
    expected = (2 * 2 / 9 + SSIM_C1) * (-2 * 2 / 9 + SSIM_C2) / ((5 / 9 + SSIM_C1) * (4 / 9 + SSIM_C2))
    np.testing.assert_allclose(ssim(x, 1 - x), expected, rtol=1e-12)


def test_ssim_reflection_padding_is_numpy_reflect_not_edge():
    # A bright corner pixel: with reflection padding the 3x3 window at (0, 0) covers rows/columns (1, 0, 1),
    # so it holds the pixel once (mu_x = 1/9); edge replication would count it 4 times (mu_x = 4/9).
    x = np.zeros((1, 1, 3, 3))
    x[0, 0, 0, 0] = 1.0
    mu_x, sigma_x = 1 / 9, 1 / 9 - 1 / 81  # y = 0: mu_y = sigma_y = sigma_xy = 0
    expected = SSIM_C1 / (mu_x**2 + SSIM_C1) * SSIM_C2 / (sigma_x + SSIM_C2)
    np.testing.assert_allclose(ssim(x, np.zeros_like(x))[0, 0, 0, 0], expected, rtol=1e-12)


@PROPERTY
@given(seed=seeds, height=sizes, width=sizes)
def test_ssim_identity_symmetry_and_range(seed, height, width):
    rng = np.random.default_rng(seed)
    x, y = rng.random((2, 3, height, width)), rng.random((2, 3, height, width))
    np.testing.assert_array_equal(ssim(x, x), 1.0)  # exactly, also in floating point
    np.testing.assert_array_equal(ssim(x, y), ssim(y, x))  # exactly symmetric
    s = ssim(x, y)
    assert s.shape == x.shape
    assert (s >= -1 - 1e-12).all() and (s <= 1 + 1e-12).all()


def test_ssim_can_exceed_one_by_rounding_and_the_clamp_removes_it():
    # The docstring's claim, measured: E[x^2] - mu^2 cancels, so nearly equal images give SSIM slightly > 1.
    rng = np.random.default_rng(0)
    x = rng.random((1, 3, 8, 8))
    y = x + rng.normal(0, 1e-9, x.shape)
    s = ssim(x, y)
    assert (s > 1).any() and s.max() - 1 < 1e-12
    assert photometric_error(x, y, rho=1.0).min() >= 0.0  # without the clamp it would be ~ -1e-15


# ----------------------------------------------------------------------------------------- photometric error


def test_photometric_error_of_a_known_pair():
    target = np.zeros((1, 3, 2, 3))
    pred = target + np.array([0.1, 0.2, 0.3]).reshape(1, 3, 1, 1)  # constant per channel
    # L1 only: the mean over channels of |diff| (not the sum)
    np.testing.assert_allclose(photometric_error(target, pred, rho=0.0), 0.2, rtol=1e-12)
    # SSIM only: per channel (1 - C1 / (b^2 + C1)) / 2, averaged over channels
    dssim = np.mean([(1 - SSIM_C1 / (b * b + SSIM_C1)) / 2 for b in (0.1, 0.2, 0.3)])
    np.testing.assert_allclose(photometric_error(target, pred, rho=1.0), dssim, rtol=1e-12)
    np.testing.assert_allclose(photometric_error(target, pred), 0.85 * dssim + 0.15 * 0.2, rtol=1e-12)


@PROPERTY
@given(seed=seeds, height=sizes, width=sizes, rho=rhos)
def test_photometric_error_nonnegative_zero_for_equal_symmetric(seed, height, width, rho):
    rng = np.random.default_rng(seed)
    x, y = rng.random((2, 3, height, width)), rng.random((2, 3, height, width))
    err = photometric_error(x, y, rho)
    assert err.shape == (2, 1, height, width)
    assert (err >= 0).all()
    np.testing.assert_array_equal(photometric_error(x, x, rho), 0.0)
    np.testing.assert_allclose(err, photometric_error(y, x, rho), rtol=1e-14)


@PROPERTY
@given(seed=seeds, rho=st.floats(0.0, 0.99))
def test_photometric_error_positive_where_images_differ(seed, rho):
    rng = np.random.default_rng(seed)
    x = rng.random((1, 3, 4, 5))
    changed = rng.random((1, 1, 4, 5)) < 0.3
    y = np.where(changed, x + 0.2, x)
    err = photometric_error(x, y, rho)
    assert (err[changed] > 0).all()


# ----------------------------------------------------------------------------------------- min-reprojection


@PROPERTY
@given(seed=seeds, n_sources=st.integers(1, 3), rho=rhos)
def test_loss_map_is_the_min_over_all_candidates_up_to_near_ties(seed, n_sources, rho):
    rng = np.random.default_rng(seed)
    target = rng.random((2, 3, 4, 5))
    warped, sources = rng.random((2, n_sources, 3, 4, 5)), rng.random((2, n_sources, 3, 4, 5))
    loss, mask = min_reprojection(target, warped, sources, rho)
    reproj = [photometric_error(target, warped[:, j], rho) for j in range(n_sources)]
    ident = [photometric_error(target, sources[:, j], rho) for j in range(n_sources)]
    best_reproj, best_ident = np.min(reproj, axis=0), np.min(ident, axis=0)
    np.testing.assert_array_equal(mask, best_reproj < best_ident + AUTOMASK_TIE_TOLERANCE)
    np.testing.assert_array_equal(loss, np.where(mask, best_reproj, best_ident))
    clear = np.abs(best_reproj - best_ident) > AUTOMASK_TIE_TOLERANCE  # away from near-ties: the plain min
    np.testing.assert_array_equal(loss[clear], np.min(reproj + ident, axis=0)[clear])
    assert loss.shape == mask.shape == (2, 1, 4, 5) and mask.dtype == bool


@PROPERTY
@given(seed=seeds, which=st.integers(0, 1))
def test_automask_selects_identity_where_a_source_equals_the_target(seed, which):
    rng = np.random.default_rng(seed)
    target = rng.random((1, 3, 4, 5))
    sources = rng.random((1, 2, 3, 4, 5))
    sources[:, which] = target  # a static camera: the unwarped source already explains the target
    loss, mask = min_reprojection(target, rng.random((1, 2, 3, 4, 5)), sources)
    assert not mask.any()
    np.testing.assert_array_equal(loss, 0.0)


def test_automask_ties_keep_the_pixel():
    """At the identity pose warped == sources: every pixel ties and trains (strict '<' masks them all)."""
    rng = np.random.default_rng(3)
    target, sources = rng.random((1, 3, 4, 5)), rng.random((1, 2, 3, 4, 5))
    loss, mask = min_reprojection(target, sources.copy(), sources)  # warped == sources: reproj == ident
    assert mask.all()
    np.testing.assert_array_equal(loss, min_reprojection(target, sources, None)[0])


def test_automask_tie_tolerance_boundary():
    """A pixel is masked only when the identity error is lower by more than AUTOMASK_TIE_TOLERANCE."""
    target = np.zeros((1, 1, 2, 2))
    sources = np.zeros((1, 1, 1, 2, 2))  # identity error 0
    # L1 only (rho = 0): the warped error is the constant offset itself
    for offset, kept in ((0.5 * AUTOMASK_TIE_TOLERANCE, True), (2 * AUTOMASK_TIE_TOLERANCE, False)):
        loss, mask = min_reprojection(target, np.full((1, 1, 1, 2, 2), offset), sources, rho=0.0)
        assert mask.all() == kept and (~mask).all() == (not kept)
        np.testing.assert_allclose(loss, offset if kept else 0.0)


def test_automask_keeps_pixels_the_warp_explains():
    rng = np.random.default_rng(4)
    target, sources = rng.random((1, 3, 4, 5)), rng.random((1, 2, 3, 4, 5))
    warped = sources.copy()
    warped[:, 1] = target  # a perfect synthesis from source 2
    loss, mask = min_reprojection(target, warped, sources)
    assert mask.all()
    np.testing.assert_array_equal(loss, 0.0)


def test_min_reprojection_without_automasking():
    rng = np.random.default_rng(5)
    target, warped = rng.random((2, 3, 4, 5)), rng.random((2, 2, 3, 4, 5))
    loss, mask = min_reprojection(target, warped, None)
    assert mask.all() and mask.dtype == bool
    expected = np.minimum(photometric_error(target, warped[:, 0]), photometric_error(target, warped[:, 1]))
    np.testing.assert_array_equal(loss, expected)


# ----------------------------------------------------------------------------------------- smoothness


def test_smoothness_of_a_ramp_across_an_image_edge():
    disp = np.array([1.0, 2.0, 3.0, 4.0]).reshape(1, 1, 1, 4).repeat(3, axis=2)  # mean 2.5, step 1
    image = np.zeros((1, 3, 3, 4))
    image[:, 1] = 0.3 * np.arange(4)  # channel diffs (0, 0.3, 0): mean 0.1 along x, 0 along y
    assert math.isclose(smoothness_loss(disp, image), 0.4 * math.exp(-0.1), rel_tol=1e-12)


def test_smoothness_along_rows_by_hand():
    disp = np.array([1.0, 3.0]).reshape(1, 1, 2, 1).repeat(3, axis=3)  # mean 2, step 2 along y
    image = np.zeros((1, 3, 2, 3))
    image[:, :, 1] = 0.5  # an edge between the rows in all channels
    assert math.isclose(smoothness_loss(disp, image), 1.0 * math.exp(-0.5), rel_tol=1e-12)


def test_smoothness_uses_the_mean_of_each_difference_map():
    # g_x has H (W - 1) = 2 * 3 entries, g_y has (H - 1) W = 1 * 4: one large jump in each is averaged over
    # its own map, not over H W
    disp = np.ones((1, 1, 2, 4))
    disp[0, 0, 1, 3] = 9.0  # mean 2: normalised disp 0.5, one pixel 4.5
    s = smoothness_loss(disp, np.zeros((1, 3, 2, 4)))
    assert math.isclose(s, 4.0 / 6 + 4.0 / 4, rel_tol=1e-12)


@PROPERTY
@given(seed=seeds, height=sizes, width=sizes, scale=st.floats(1e-3, 1e3))
def test_smoothness_is_scale_invariant_and_zero_for_constant_disp(seed, height, width, scale):
    rng = np.random.default_rng(seed)
    disp, image = rng.uniform(0.01, 10, (2, 1, height, width)), rng.random((2, 3, height, width))
    s = smoothness_loss(disp, image)
    assert s >= 0
    assert math.isclose(smoothness_loss(disp * scale, image), s, rel_tol=1e-10)
    per_image = disp * np.array([1.0, scale]).reshape(2, 1, 1, 1)  # normalised per image
    assert math.isclose(smoothness_loss(per_image, image), s, rel_tol=1e-10)
    assert smoothness_loss(np.full_like(disp, scale), image) == 0.0
