"""THE key property: GT depth + GT relative pose + K reproduce frame t from t-1 / t+1 with the reference
warp."""

from __future__ import annotations

import numpy as np
import pytest

from data_synth import DOMAINS, get_domain
from data_synth.consistency import relative_pose, warp_check
from data_synth.raycast import PID_GROUND
from data_synth.render import DEFAULT_QUALITY, SceneTextures, build_scene, frame_rays, render_frame
from minidepthcl.reference.camera import backproject

SIZE, FRAMES = (24, 80), 5

# clean (no sensor noise) vs "real" domains; mean |error| of images in [0, 1] on checked pixels
MAX_WARP = {
    "vkitti2": 0.015,
    "kitti": 0.025,
    "nyuv2": 0.025,
    "cityscapes": 0.025,
    "ddad": 0.025,
    "playground": 0.02,
}


@pytest.mark.parametrize("domain", list(DOMAINS))
def test_gt_warp_reproduces_target(domain, tiny):
    seq = tiny(domain)
    for t, s in ((2, 1), (2, 3)):
        r = warp_check(seq, t, s)
        assert r["fraction"] > 0.15, r  # enough static, visible, non-occluded pixels to judge
        assert r["geometry"] < 1e-4, r  # the 3D points agree across frames (float32 depth)
        assert r["warp"] < MAX_WARP[domain], r
        assert r["warp"] < 0.75 * r["identity"], r  # warping explains the motion


def test_warp_detects_a_wrong_pose(tiny):
    """Sanity check of the check itself: a pose error of 30 cm must show up as a large error."""
    seq = dict(tiny("vkitti2"))
    good = warp_check(seq, 2, 3)
    poses = seq["poses"].copy()
    poses[3, 0, 3] += 0.3
    bad = warp_check({**seq, "poses": poses}, 2, 3)
    assert bad["geometry"] > 10 * max(good["geometry"], 1e-6) or bad["fraction"] < 0.5 * good["fraction"]


@pytest.mark.parametrize("domain", ["vkitti2", "ddad"])
def test_ground_pixels_lie_on_the_ground_plane(domain):
    """Backprojected GT depth of ground pixels, moved to the world with the camera-to-world pose, has y = 0:
    the camera's y axis points down and the ground is below it."""
    spec = get_domain(domain)
    scene, _ = build_scene(spec, 0, "test", 0, FRAMES)
    K = spec.K(*SIZE)
    fr = frame_rays(K, *SIZE, DEFAULT_QUALITY.supersample)
    tex = SceneTextures(scene)
    for t in (0, FRAMES - 1):
        _, depth, pid = render_frame(scene, tex, t, fr, DEFAULT_QUALITY)
        X = backproject(depth[None, None].astype(np.float64), np.linalg.inv(K)[None])[0].reshape(3, -1)
        P = scene.poses[t]
        world = P[:3, :3] @ X + P[:3, 3:]
        ground = (pid == PID_GROUND).ravel()
        assert ground.sum() > 0.2 * ground.size
        np.testing.assert_allclose(world[1, ground], 0.0, atol=2e-3 * depth.ravel()[ground].max())
        assert (X[1, ground] > 0).all()  # below the optical centre: +y in the camera frame
        assert P[1, 3] < -1.0  # the camera is above the ground (y down)


@pytest.mark.parametrize("domain", ["vkitti2", "kitti", "cityscapes", "ddad"])
def test_driving_moves_forward(domain, tiny):
    spec = get_domain(domain)
    seq = tiny(domain, frames=12)
    for t in range(11):
        tr = relative_pose(seq["poses"], t + 1, t)[
            :3, 3
        ]  # T_{t<-t+1}: camera t+1's centre in camera t's frame
        step = np.linalg.norm(tr)
        if np.array_equal(seq["poses"][t], seq["poses"][t + 1]):
            continue  # a stop: identical poses
        assert tr[2] > 0.97 * step  # forward along +z, little sideways or vertical motion
        assert step < spec.speed[1] * 1.15 + 1e-9


def test_stops_repeat_the_pose_exactly():
    """Some sequences stop (automasking's case): consecutive identical poses and identical renders."""
    spec = get_domain("vkitti2")
    stops = []
    for index in range(16):
        scene, _ = build_scene(spec, 0, "train", index, 30)
        same = [t for t in range(29) if np.array_equal(scene.poses[t], scene.poses[t + 1])]
        if same:
            assert len(same) >= 3  # several consecutive frames of exactly zero motion
            stops.append((scene, same[0]))
    assert 1 <= len(stops) <= 12  # some sequences stop, most do not (stop_prob = 0.25)
    scene, t = stops[0]
    K = spec.K(*SIZE)
    fr = frame_rays(K, *SIZE, DEFAULT_QUALITY.supersample)
    tex = SceneTextures(scene)
    a, b = (render_frame(scene, tex, u, fr, DEFAULT_QUALITY) for u in (t, t + 1))

    def static(pid):
        return (pid < 0) | ~scene.prims.moving[np.maximum(pid, 0)]

    keep = static(a[2]) & static(b[2])  # cars may drive on while the camera stands still
    assert keep.mean() > 0.5
    np.testing.assert_array_equal(a[1][keep], b[1][keep])
    np.testing.assert_array_equal(a[0][keep], b[0][keep])


def test_handheld_motion(tiny):
    spec = get_domain("nyuv2")
    seq = tiny("nyuv2", frames=12)
    steps = [np.linalg.norm(relative_pose(seq["poses"], t, t + 1)[:3, 3]) for t in range(11)]
    assert 0.5 * spec.speed[0] < np.median(steps) < 1.5 * spec.speed[1]
    angles = [
        np.degrees(
            np.arccos(np.clip((np.trace(relative_pose(seq["poses"], t, t + 1)[:3, :3]) - 1) / 2, -1, 1))
        )
        for t in range(11)
    ]
    assert 0.05 < np.median(angles) < 4.0  # moderate rotation per frame


def test_small_primitive_batch_equals_one_by_one(monkeypatch):
    """The vectorised pass for small windows gives the same z-buffer as intersecting primitives one by one."""
    import data_synth.raycast as rc

    spec = get_domain("cityscapes")
    scene, _ = build_scene(spec, 0, "test", 1, 3)
    rays = frame_rays(spec.K(48, 160), 48, 160, 1).samples
    P = scene.poses[2]
    args = (rays, P[:3, :3], P[:3, 3], scene.prims_at(2), True, None, scene.bonnet)
    t_batch, pid_batch, _ = rc.cast(*args)
    monkeypatch.setattr(rc, "SMALL_WINDOW", 0)
    t_one, pid_one, _ = rc.cast(*args)
    np.testing.assert_array_equal(pid_batch, pid_one)
    np.testing.assert_allclose(t_batch, t_one, rtol=1e-6)
