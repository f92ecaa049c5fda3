"""Learnability of the data itself: the road / floor must carry a photometric signal at 48 x 160 (the identity
error clearly above the GT-warp floor), ground detail must be box-filtered exactly, and the handheld camera
must translate more than it rotates without ever entering furniture."""

from __future__ import annotations

import numpy as np
import pytest

from data_synth import get_domain
from data_synth.consistency import relative_pose, signal_bands
from data_synth.raycast import BOX
from data_synth.render import build_scene
from data_synth.road import Decals, box_coverage, tent_coverage
from data_synth.scene_room import CLEARANCE

SIZE = (48, 160)


@pytest.mark.parametrize("domain", ["vkitti2", "kitti", "cityscapes", "ddad", "nyuv2"])
def test_ground_bands_carry_signal(domain, tiny):
    """Per band of 8 rows with road / floor in it: the identity error well above the GT-warp error (README:
    >= 1.5 over 4 sequences; one short sequence is noisier, and the band at the horizon moves little)."""
    r = signal_bands(tiny(domain, size=SIZE, frames=5))
    ground = r["ground"] / np.maximum(r["n"], 1)
    bands = np.flatnonzero(ground > 0.2)
    assert len(bands) >= (1 if domain == "nyuv2" else 2), ground
    ratio = r["identity"][bands] / r["warp"][bands]
    assert (ratio > 1.2).all(), (bands, ratio)
    if domain != "nyuv2":  # the nearest road itself (indoors the floor is a minority of those rows)
        near = r["ground_identity"][-2:].sum() / r["ground_warp"][-2:].sum()
        assert near > 1.8, near


def test_decals_are_box_filtered_exactly():
    """The vectorised decal pass equals one decal at a time (product of factors, max of paint)."""
    rng = np.random.default_rng(0)
    rows = [
        (
            a,
            a + rng.uniform(0.2, 1),
            s,
            s + rng.uniform(0.3, 2),
            rng.uniform(0.3, 1.3),
            bool(rng.uniform() < 0.3),
        )
        for a, s in zip(rng.uniform(-5, 5, 30), rng.uniform(0, 50, 30))
    ]
    d = Decals.from_rows(rows)
    M = 2000
    lat, al = rng.uniform(-6, 6, M), rng.uniform(-5, 60, M)
    hu, hv = rng.uniform(0.02, 0.3, M), rng.uniform(0.05, 5, M)
    factor, paint = d.apply(lat, al, hu, hv)
    fade = np.clip(2 - hv / 2.0, 0, 1)
    f_ref, p_ref = np.ones(M), np.zeros(M)
    for j in range(len(d)):
        c = box_coverage(al, hv, d.al0[j], d.al1[j]) * tent_coverage(lat, hu, d.lat0[j], d.lat1[j]) * fade
        if d.paint[j]:
            p_ref = np.maximum(p_ref, c)
        else:
            f_ref *= 1 + c * (d.value[j] - 1)
    np.testing.assert_allclose(factor, f_ref, rtol=1e-12)
    np.testing.assert_array_equal(paint, p_ref)
    assert (factor < 1).any() and (paint > 0).any()


def test_tent_coverage():
    x = np.linspace(-3, 3, 60001)
    c = tent_coverage(x, np.full_like(x, 0.2), -0.05, 0.05)
    assert abs(c.sum() * (x[1] - x[0]) - 0.1) < 1e-6  # the filter has unit mass: integral = line width
    assert c.max() < 0.5  # a thin line is spread, not aliased
    wide = tent_coverage(np.array([0.0, 2.0, -5.0]), np.full(3, 0.1), -1.0, 1.0)
    np.testing.assert_allclose(wide, [1.0, 0.0, 0.0], atol=1e-12)


def test_handheld_camera_keeps_clear_of_furniture():
    """Every camera centre is at least CLEARANCE (less a hand shake) from every piece of furniture's (x, z)
    footprint (rugs excepted), inside the room, away from its walls."""
    spec = get_domain("nyuv2")
    for index in range(6):
        scene, _ = build_scene(spec, 0, "train", index, 30)
        c = scene.poses[:, :3, 3]
        lo, hi = np.array(scene.room.lo), np.array(scene.room.hi)
        assert (c[:, [0, 2]] > lo[[0, 2]] + 0.75).all() and (c[:, [0, 2]] < hi[[0, 2]] - 0.75).all()
        P = scene.prims
        for i in range(len(P)):
            if P.centre[i, 1] - P.half[i, 1] > -0.05:  # flat on the floor (a rug): walked over
                continue
            if P.kind[i] == BOX:
                a = np.abs(np.cos(P.yaw[i])) * P.half[i, 0] + np.abs(np.sin(P.yaw[i])) * P.half[i, 2]
                b = np.abs(np.sin(P.yaw[i])) * P.half[i, 0] + np.abs(np.cos(P.yaw[i])) * P.half[i, 2]
            else:
                a = b = P.half[i, 0]  # cylinder / sphere: the square around it
            dx = np.maximum(np.abs(c[:, 0] - P.centre[i, 0]) - a, 0)
            dz = np.maximum(np.abs(c[:, 2] - P.centre[i, 2]) - b, 0)
            assert np.hypot(dx, dz).min() > CLEARANCE - 0.05, (index, i)


def test_handheld_motion_is_mostly_forward_translation():
    spec = get_domain("nyuv2")
    steps, rots, fwd = [], [], []
    for index in range(4):
        scene, _ = build_scene(spec, 0, "train", index, 30)
        for t in range(29):
            T = relative_pose(scene.poses, t + 1, t)  # camera t+1 in camera t's frame
            tr = T[:3, 3]
            steps.append(np.linalg.norm(tr))
            fwd.append(tr[2] / np.linalg.norm(tr))
            rots.append(np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1))))
    assert 0.9 * spec.speed[0] < np.median(steps) < spec.speed[1]
    assert np.median(fwd) > 0.85  # forward (or diagonal), not strafing
    assert 0.1 < np.median(rots) < 0.7  # deg / frame: the parallax dominates the rotation
