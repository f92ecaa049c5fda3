"""camera.py and warp.py: hand-derived answers on 3x4 images and geometric properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import FEW, PROPERTY, random_K, random_pose, random_rotvec, seeds, sizes
from scipy.spatial.transform import Rotation

from minidepthcl.reference.camera import (
    backproject,
    pixel_grid,
    pose_to_matrix,
    project,
    rotation_from_axisangle,
    scale_intrinsics,
)
from minidepthcl.reference.warp import bilinear_sample, resize_bilinear, view_synthesis

K_3x4 = np.array([[[2.0, 0.0, 1.5], [0.0, 2.0, 1.0], [0.0, 0.0, 1.0]]])  # centred on a 3x4 image
IMAGE_3x4 = np.arange(12.0).reshape(1, 1, 3, 4)


def translation(tx: float, ty: float = 0.0, tz: float = 0.0) -> np.ndarray:
    T = np.eye(4)[None].copy()
    T[0, :3, 3] = tx, ty, tz
    return T


# ----------------------------------------------------------------------------------------- hand-derived


def test_backproject_3x4_by_hand():
    X = backproject(np.full((1, 1, 3, 4), 2.0), np.linalg.inv(K_3x4))
    # X = d (u - cx) / fx, Y = d (v - cy) / fy, Z = d with d = 2, f = 2
    np.testing.assert_allclose(X[0, 0, 0], [-1.5, -0.5, 0.5, 1.5])
    np.testing.assert_allclose(X[0, 1, :, 0], [-1.0, 0.0, 1.0])
    np.testing.assert_allclose(X[0, 2], 2.0)


@pytest.mark.parametrize(
    ("padding", "expected"),
    [
        ("zeros", [[1, 2, 3, 0], [5, 6, 7, 0], [9, 10, 11, 0]]),
        ("border", [[1, 2, 3, 3], [5, 6, 7, 7], [9, 10, 11, 11]]),
    ],
)
def test_one_pixel_shift_3x4(padding, expected):
    # source camera 1 m to the left of the target (t_x = +1 in T_{s<-t}): u_s = u_t + fx t / d = u_t + 1
    out = view_synthesis(IMAGE_3x4, np.full((1, 1, 3, 4), 2.0), K_3x4, translation(1.0), padding)
    np.testing.assert_allclose(out[0, 0], expected, atol=1e-12)


def test_half_pixel_shift_3x4():
    out = view_synthesis(IMAGE_3x4, np.full((1, 1, 3, 4), 4.0), K_3x4, translation(1.0))  # 0.5 px
    np.testing.assert_allclose(out[0, 0, 0], [0.5, 1.5, 2.5, 1.5], atol=1e-12)  # last: half of 3, half of 0


def test_known_rotation_90_deg_about_optical_axis():
    # R_z(90 deg) maps (x, y) to (-y, x): pixel offsets (du, dv) from the principal point become (-dv, du)
    K = np.array([[[10.0, 0, 1.5], [0, 10.0, 1.0], [0, 0, 1]]])
    T = pose_to_matrix(np.array([[0.0, 0.0, np.pi / 2]]), np.zeros((1, 3)))
    pix = project(backproject(np.full((1, 1, 3, 4), 3.0), np.linalg.inv(K)), K, T)
    u, v = pixel_grid(3, 4)[:2]
    np.testing.assert_allclose(pix[0, 0], 1.5 - (v - 1.0), atol=1e-12)
    np.testing.assert_allclose(pix[0, 1], 1.0 + (u - 1.5), atol=1e-12)


def test_forward_motion_moves_pixels_towards_the_principal_point():
    # source camera 1 m ahead of the target (t_z = -1): a point at depth 2 is at depth 1 in the source,
    # so its offset from the principal point doubles
    pix = project(
        backproject(np.full((1, 1, 3, 4), 2.0), np.linalg.inv(K_3x4)), K_3x4, translation(0, 0, -1.0)
    )
    np.testing.assert_allclose(pix[0, 0, 0], [-1.5, 0.5, 2.5, 4.5], atol=1e-12)


def test_points_behind_the_source_camera_sample_padding():
    # t_z = -3 puts every point of depth 2 behind the source camera: the whole synthesis is padding
    out = view_synthesis(IMAGE_3x4 + 1, np.full((1, 1, 3, 4), 2.0), K_3x4, translation(0, 0, -3.0))
    np.testing.assert_array_equal(out, 0.0)


def test_bilinear_sample_far_outside_is_zero_without_warnings():
    pix = np.array([1e19, -1e19, 1.0, 1.0, 1.0, 1e300]).reshape(1, 2, 1, 3)  # (u, v) per column
    with np.errstate(all="raise"):
        out = bilinear_sample(IMAGE_3x4, pix)
    np.testing.assert_array_equal(out, 0.0)


def test_rodrigues_taylor_branch_is_continuous():
    axis = np.array([0.6, 0.0, 0.8])
    for angle in (1e-4 * (1 - 1e-9), 1e-4 * (1 + 1e-9)):  # the two sides of the small-angle switch
        R = rotation_from_axisangle((axis * angle)[None])
        np.testing.assert_allclose(R[0], Rotation.from_rotvec(axis * angle).as_matrix(), atol=1e-14)


# ----------------------------------------------------------------------------------------- properties


@PROPERTY
@given(seed=seeds, batch=st.integers(1, 2), height=sizes, width=sizes, skew=st.booleans())
def test_project_backproject_roundtrip(seed, batch, height, width, skew):
    rng = np.random.default_rng(seed)
    K = random_K(rng, batch, height, width, skew)
    depth = rng.uniform(0.1, 100.0, (batch, 1, height, width))
    pix = project(backproject(depth, np.linalg.inv(K)), K, np.tile(np.eye(4), (batch, 1, 1)))
    np.testing.assert_allclose(pix, np.broadcast_to(pixel_grid(height, width)[:2], pix.shape), atol=1e-9)


@PROPERTY
@given(seed=seeds, height=sizes, width=sizes, padding=st.sampled_from(["zeros", "border"]))
def test_identity_pose_returns_the_source(seed, height, width, padding):
    rng = np.random.default_rng(seed)
    source = rng.random((2, 3, height, width))
    depth = rng.uniform(0.1, 100.0, (2, 1, height, width))
    out = view_synthesis(
        source, depth, random_K(rng, 2, height, width), np.tile(np.eye(4), (2, 1, 1)), padding
    )
    np.testing.assert_allclose(out, source, atol=1e-9)


@PROPERTY
@given(
    seed=seeds,
    shift=st.integers(-3, 3),
    fx=st.floats(1.0, 50.0),
    depth=st.floats(0.5, 50.0),
    padding=st.sampled_from(["zeros", "border"]),
)
def test_x_translation_shifts_by_fx_t_over_d(seed, shift, fx, depth, padding):
    rng = np.random.default_rng(seed)
    H, W = 3, 6
    source = rng.random((1, 2, H, W))
    K = np.array([[[fx, 0.0, 2.5], [0.0, fx, 1.0], [0.0, 0.0, 1.0]]])
    out = view_synthesis(source, np.full((1, 1, H, W), depth), K, translation(shift * depth / fx), padding)
    u = np.arange(W) + shift
    if padding == "zeros":
        expected = np.where((u >= 0) & (u < W), source[..., np.clip(u, 0, W - 1)], 0.0)
    else:
        expected = source[..., np.clip(u, 0, W - 1)]
    np.testing.assert_allclose(out, expected, atol=1e-9)


@PROPERTY
@given(seed=seeds, t=st.floats(-3.0, 3.0), depth=st.floats(0.5, 20.0))
def test_x_translation_real_valued_shift(seed, t, depth):
    rng = np.random.default_rng(seed)
    source = rng.random((1, 3, 4, 5))
    K = random_K(rng, 1, 4, 5)
    out = view_synthesis(source, np.full((1, 1, 4, 5), depth), K, translation(t))
    pix = pixel_grid(4, 5)[None, :2].copy()
    pix[:, 0] += K[0, 0, 0] * t / depth
    np.testing.assert_allclose(out, bilinear_sample(source, pix), atol=1e-9)


@PROPERTY
@given(seed=seeds)
def test_pose_to_matrix_invert_is_the_inverse(seed):
    rng = np.random.default_rng(seed)
    w, t = random_rotvec(rng, 3), rng.uniform(-5, 5, (3, 3))
    T, T_inv = pose_to_matrix(w, t), pose_to_matrix(w, t, invert=True)
    np.testing.assert_allclose(T_inv, np.linalg.inv(T), atol=1e-12)
    np.testing.assert_allclose(T @ T_inv, np.tile(np.eye(4), (3, 1, 1)), atol=1e-12)


angles = st.one_of(
    st.just(0.0),
    st.floats(1e-12, 1e-6),  # tiny: the Taylor branch (~1e-9 included)
    st.floats(1e-6, 3.1),
    st.floats(np.pi - 1e-6, np.pi),  # near pi, where the rotation vector's sign flips
    st.floats(np.pi, 2 * np.pi),
)


@PROPERTY
@given(seed=seeds, angle=angles)
def test_rodrigues_matches_scipy(seed, angle):
    axis = np.random.default_rng(seed).normal(size=3)
    w = axis / np.linalg.norm(axis) * angle
    R = rotation_from_axisangle(w[None])[0]
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-13)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-13)


@pytest.mark.parametrize("angle", [1e-9, np.pi - 1e-9, np.pi])
def test_rodrigues_matches_scipy_at_the_edges(angle):
    w = np.array([[0.48, -0.6, 0.64]]) * angle
    np.testing.assert_allclose(
        rotation_from_axisangle(w)[0], Rotation.from_rotvec(w[0]).as_matrix(), atol=1e-15
    )


@PROPERTY
@given(seed=seeds, sx=st.floats(0.2, 5.0), sy=st.floats(0.2, 5.0))
def test_scale_intrinsics_follows_the_pixel_area_convention(seed, sx, sy):
    # a point projected with K, mapped through u' + 1/2 = s (u + 1/2), equals the point projected with K'
    rng = np.random.default_rng(seed)
    K = random_K(rng, 2, 6, 8, skew=True)
    X = rng.uniform(-3, 3, (2, 3, 2, 2))
    X[:, 2] = rng.uniform(0.5, 10, (2, 2, 2))
    eye = np.tile(np.eye(4), (2, 1, 1))
    pix, pix_scaled = project(X, K, eye), project(X, scale_intrinsics(K, sx, sy), eye)
    np.testing.assert_allclose(pix_scaled[:, 0], sx * (pix[:, 0] + 0.5) - 0.5, atol=1e-9)
    np.testing.assert_allclose(pix_scaled[:, 1], sy * (pix[:, 1] + 0.5) - 0.5, atol=1e-9)


@PROPERTY
@given(seed=seeds, out_h=st.integers(2, 16), out_w=st.integers(2, 20))
def test_scale_intrinsics_is_consistent_with_resize_bilinear(seed, out_h, out_w):
    # Resize a "coordinate image" (pixel value = its own u or v): resized pixel u' then holds the source
    # coordinate it was read from. The 3D point seen at u' through the scaled K must project to that
    # coordinate through the original K. Checked where resize_bilinear does not clamp (the interior).
    rng = np.random.default_rng(seed)
    H, W = 4, 5
    K = random_K(rng, 1, H, W)
    grid = pixel_grid(H, W)[None, :2]  # (1, 2, H, W): channel 0 = u, channel 1 = v
    resized = resize_bilinear(grid, out_h, out_w)
    K_scaled = scale_intrinsics(K, out_w / W, out_h / H)
    X = backproject(np.full((1, 1, out_h, out_w), 3.0), np.linalg.inv(K_scaled))
    seen = project(X, K, np.eye(4)[None])
    u_src = (np.arange(out_w) + 0.5) * W / out_w - 0.5
    v_src = (np.arange(out_h) + 0.5) * H / out_h - 0.5
    inside = ((v_src >= 0) & (v_src <= H - 1))[:, None] & ((u_src >= 0) & (u_src <= W - 1))[None, :]
    np.testing.assert_allclose(seen[0][:, inside], resized[0][:, inside], atol=1e-9)


@FEW
@given(seed=seeds)
def test_random_pose_roundtrip_through_the_inverse(seed):
    # moving the target's points into the source camera and projecting them back with T^-1 gives the grid
    rng = np.random.default_rng(seed)
    K, T = random_K(rng, 2, 4, 5), random_pose(rng, 2)
    X_t = backproject(rng.uniform(1.0, 10.0, (2, 1, 4, 5)), np.linalg.inv(K))
    X_s = np.einsum("bij,bjhw->bihw", T[:, :3, :3], X_t) + T[:, :3, 3, None, None]
    pix = project(X_s, K, np.linalg.inv(T))
    np.testing.assert_allclose(pix, np.broadcast_to(pixel_grid(4, 5)[:2], pix.shape), atol=1e-8)
