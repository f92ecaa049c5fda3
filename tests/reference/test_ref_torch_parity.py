"""The reference's resampling matches PyTorch's (torch is allowed in tests, never in the reference)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import FEW, seeds

from minidepthcl.reference import photometric, smoothness
from minidepthcl.reference.warp import bilinear_sample, resize_bilinear

torch = pytest.importorskip("torch")
F = torch.nn.functional


@pytest.fixture(autouse=True, scope="module")
def _single_thread():
    # tiny tensors: thread start-up dominates on the shared 2-core machine; restore for other test modules
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@FEW
@given(
    seed=seeds,
    h=st.integers(1, 7),
    w=st.integers(1, 7),
    out_h=st.integers(1, 12),
    out_w=st.integers(1, 12),
)
def test_resize_bilinear_matches_interpolate(seed, h, w, out_h, out_w):
    x = np.random.default_rng(seed).random((2, 3, h, w))
    expected = F.interpolate(torch.from_numpy(x), size=(out_h, out_w), mode="bilinear", align_corners=False)
    np.testing.assert_allclose(resize_bilinear(x, out_h, out_w), expected.numpy(), atol=1e-12)


@pytest.mark.parametrize("size", [(6, 20), (12, 40), (3, 10)])  # the decoder scales of a 12x40 input
def test_resize_bilinear_matches_interpolate_on_decoder_scales(size):
    x = np.random.default_rng(1).random((1, 1, *size))
    expected = F.interpolate(torch.from_numpy(x), size=(12, 40), mode="bilinear", align_corners=False)
    np.testing.assert_allclose(resize_bilinear(x, 12, 40), expected.numpy(), atol=1e-12)


@FEW
@given(
    seed=seeds,
    height=st.integers(2, 6),
    width=st.integers(2, 6),
    padding=st.sampled_from(["zeros", "border"]),
)
def test_bilinear_sample_matches_grid_sample_align_corners(seed, height, width, padding):
    rng = np.random.default_rng(seed)
    image = rng.random((2, 3, height, width))
    pix = np.stack(
        [rng.uniform(-1.5, width + 0.5, (2, 4, 5)), rng.uniform(-1.5, height + 0.5, (2, 4, 5))], axis=1
    )
    pix[:, :, 0, :2] = np.round(pix[:, :, 0, :2])  # some samples exactly on pixel centres / edges
    grid = np.stack([2 * pix[:, 0] / (width - 1) - 1, 2 * pix[:, 1] / (height - 1) - 1], axis=-1)
    expected = F.grid_sample(
        torch.from_numpy(image),
        torch.from_numpy(grid),
        mode="bilinear",
        padding_mode=padding,
        align_corners=True,
    )
    np.testing.assert_allclose(bilinear_sample(image, pix, padding), expected.numpy(), atol=1e-12)


# --------------------------------------------------------------------------- monodepth2's loss code, in torch
# Transcribed from monodepth2 (layers.SSIM, layers.get_smooth_loss, trainer.compute_losses) to pin the
# reference to the code it claims to follow.


def monodepth2_dssim(x, y):
    refl, pool = torch.nn.ReflectionPad2d(1), torch.nn.AvgPool2d(3, 1)
    x, y = refl(x), refl(y)
    mu_x, mu_y = pool(x), pool(y)
    sigma_x = pool(x**2) - mu_x**2
    sigma_y = pool(y**2) - mu_y**2
    sigma_xy = pool(x * y) - mu_x * mu_y
    n = (2 * mu_x * mu_y + 0.01**2) * (2 * sigma_xy + 0.03**2)
    d = (mu_x**2 + mu_y**2 + 0.01**2) * (sigma_x + sigma_y + 0.03**2)
    return torch.clamp((1 - n / d) / 2, 0, 1)


def monodepth2_reprojection(pred, target):
    return 0.85 * monodepth2_dssim(pred, target).mean(1, True) + 0.15 * (target - pred).abs().mean(1, True)


def monodepth2_smooth_loss(disp, img):
    grad_disp_x = torch.abs(disp[:, :, :, :-1] - disp[:, :, :, 1:])
    grad_disp_y = torch.abs(disp[:, :, :-1, :] - disp[:, :, 1:, :])
    grad_img_x = torch.mean(torch.abs(img[:, :, :, :-1] - img[:, :, :, 1:]), 1, keepdim=True)
    grad_img_y = torch.mean(torch.abs(img[:, :, :-1, :] - img[:, :, 1:, :]), 1, keepdim=True)
    grad_disp_x *= torch.exp(-grad_img_x)
    grad_disp_y *= torch.exp(-grad_img_y)
    return grad_disp_x.mean() + grad_disp_y.mean()


@FEW
@given(seed=seeds, height=st.integers(2, 6), width=st.integers(2, 6))
def test_ssim_and_photometric_error_match_monodepth2(seed, height, width):
    rng = np.random.default_rng(seed)
    x, y = rng.random((2, 3, height, width)), rng.random((2, 3, height, width))
    dssim = np.clip((1 - photometric.ssim(x, y)) / 2, 0, 1)
    tx, ty = torch.from_numpy(x), torch.from_numpy(y)
    np.testing.assert_allclose(dssim, monodepth2_dssim(tx, ty).numpy(), atol=1e-12)
    np.testing.assert_allclose(
        photometric.photometric_error(y, x), monodepth2_reprojection(tx, ty).numpy(), atol=1e-12
    )


@FEW
@given(seed=seeds)
def test_automask_matches_monodepth2_selection_without_noise(seed):
    # monodepth2 concatenates (identity errors, reprojection errors) and takes torch.min over them; the pixel
    # trains when the argmin is a reprojection. Away from near-ties that is exactly our rule. At (near-)ties
    # monodepth2 without its noise masks the pixel (torch.min returns the first minimum, an identity), while
    # we keep it (AUTOMASK_TIE_TOLERANCE; docs/errata.md).
    rng = np.random.default_rng(seed)
    target, sources, warped = (
        rng.random((1, 3, 4, 5)),
        rng.random((1, 2, 3, 4, 5)),
        rng.random((1, 2, 3, 4, 5)),
    )
    warped[..., :2] = sources[..., :2]  # exact ties in the left columns
    loss, mask = photometric.min_reprojection(target, warped, sources)
    t = torch.from_numpy(target)
    identity = [monodepth2_reprojection(torch.from_numpy(sources[:, j]), t) for j in range(2)]
    reprojection = [monodepth2_reprojection(torch.from_numpy(warped[:, j]), t) for j in range(2)]
    to_optimise, idxs = torch.min(torch.cat(identity + reprojection, 1), dim=1, keepdim=True)
    best_ident = torch.cat(identity, 1).min(1, keepdim=True).values.numpy()
    best_reproj = torch.cat(reprojection, 1).min(1, keepdim=True).values.numpy()
    clear = np.abs(best_reproj - best_ident) > photometric.AUTOMASK_TIE_TOLERANCE
    np.testing.assert_allclose(loss[clear], to_optimise.numpy()[clear], atol=1e-12)
    np.testing.assert_array_equal(mask[clear], (idxs > 1).numpy()[clear])
    tied = np.abs(best_reproj - best_ident) < 1e-12
    assert tied.any() and mask[tied].all() and not (idxs > 1).numpy()[tied].any()


@FEW
@given(seed=seeds, height=st.integers(2, 6), width=st.integers(2, 6))
def test_smoothness_matches_monodepth2_get_smooth_loss(seed, height, width):
    rng = np.random.default_rng(seed)
    disp, image = rng.uniform(0.01, 10, (2, 1, height, width)), rng.random((2, 3, height, width))
    td, ti = torch.from_numpy(disp), torch.from_numpy(image)
    mean = td.mean(2, True).mean(3, True)
    ours = smoothness.smoothness_loss(disp, image)
    assert ours == pytest.approx(monodepth2_smooth_loss(td / mean, ti).item(), rel=1e-12)
    # monodepth2 divides by (mean + 1e-7): a relative difference of at most ~1e-7 / mean(disp)
    assert ours == pytest.approx(monodepth2_smooth_loss(td / (mean + 1e-7), ti).item(), rel=1e-5)
