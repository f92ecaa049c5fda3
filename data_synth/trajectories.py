"""Camera trajectories as camera-to-world poses ``(T, 4, 4)`` (world: x right, y down, z forward).

Driving: the camera follows a lane of the road at a cruise speed with a smooth speed variation and,
sometimes, a stop (several consecutive frames with *exactly* zero motion: automasking's case). Every wobble
(heading, pitch, roll, lateral drift, suspension) is a function of the distance travelled, so a stopped car
keeps an identical pose.

Handheld: constant-speed motion along a smooth Lissajous path inside the room's free area, a slow yaw sweep,
looking slightly down, plus small frame-to-frame jitter.
"""

from __future__ import annotations

import numpy as np

from data_synth.raycast import yaw_matrix
from data_synth.road import Road


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def camera_rotation(yaw: float, pitch_down: float, roll: float) -> np.ndarray:
    """Camera-to-world rotation: yaw about y (towards +x), then look down by ``pitch_down``, then roll."""
    return yaw_matrix(yaw) @ rot_x(-pitch_down) @ rot_z(roll)


def pose(R: np.ndarray, c: np.ndarray) -> np.ndarray:
    P = np.eye(4)
    P[:3, :3], P[:3, 3] = R, c
    return P


def speed_profile(frames: int, cruise: float, rng: np.random.Generator, stop_prob: float) -> np.ndarray:
    """Metres travelled between frame t and t+1, ``(T - 1,)``; exact zeros during a stop."""
    t = np.arange(frames - 1)
    v = cruise * (1 + 0.12 * np.sin(2 * np.pi * t / rng.uniform(20, 60) + rng.uniform(0, 2 * np.pi)))
    if frames >= 12 and rng.uniform() < stop_prob:
        dur = int(rng.integers(3, 7))
        t0 = int(rng.integers(frames // 4, max(frames // 4 + 1, 3 * frames // 4 - dur)))
        ramp = 3
        f = np.ones(frames - 1)
        for k in range(1, ramp + 1):
            if t0 - k >= 0:
                f[t0 - k] = min(f[t0 - k], k / (ramp + 1))
            if t0 + dur + k - 1 < frames - 1:
                f[t0 + dur + k - 1] = min(f[t0 + dur + k - 1], k / (ramp + 1))
        f[t0 : t0 + dur] = 0.0
        v = v * f
    return v


def driving(
    road: Road,
    frames: int,
    rng: np.random.Generator,
    speed: tuple[float, float],
    stop_prob: float,
    lane: float,
    height: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses ``(T, 4, 4)`` and arc lengths ``(T,)`` of a car driving along ``road`` in the lane at ``lane``
    m."""
    ds = speed_profile(frames, rng.uniform(*speed), rng, stop_prob)
    s = np.concatenate([[0.0], np.cumsum(ds)])
    ph = rng.uniform(0, 2 * np.pi, 5)
    lam = rng.uniform(25, 70, 5)
    pitch0 = np.radians(rng.uniform(-1.0, 1.5))
    poses = np.zeros((frames, 4, 4))
    for i, si in enumerate(s):
        w = np.sin(2 * np.pi * si / lam + ph)
        lat = lane + 0.15 * w[0]
        x, z, th = road.place(si, lat)
        yaw = th + np.radians(0.6) * w[1]
        pitch = pitch0 + np.radians(0.25) * w[2]
        roll = np.radians(0.2) * w[3]
        y = -height + 0.01 * w[4]
        poses[i] = pose(camera_rotation(yaw, pitch, roll), np.array([x, y, z]))
    return poses, s


def handheld(
    free_lo: np.ndarray,
    free_hi: np.ndarray,
    frames: int,
    rng: np.random.Generator,
    speed: tuple[float, float],
    height: float,
    look_at: np.ndarray,
) -> np.ndarray:
    """Poses ``(T, 4, 4)`` of a handheld camera moving in the rectangle ``[free_lo, free_hi]`` of the (x, z)
    plane."""
    c = (free_lo + free_hi) / 2
    a = (free_hi - free_lo) / 2 * rng.uniform(0.4, 1.0, 2)
    w = np.array([1.0, rng.uniform(0.5, 1.7)])
    ph = rng.uniform(0, 2 * np.pi, 2)
    tau = np.linspace(0, 2 * np.pi * rng.uniform(0.6, 1.5), 4000)
    path = c + a * np.sin(w * tau[:, None] + ph)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    v = rng.uniform(*speed)
    target = np.minimum(np.arange(frames) * v, arc[-1] - 1e-9)
    xz = np.stack([np.interp(target, arc, path[:, 0]), np.interp(target, arc, path[:, 1])], -1)
    t = np.arange(frames)
    start_dir = look_at - xz[0]
    yaw0 = np.arctan2(start_dir[0], start_dir[1]) + rng.uniform(-0.6, 0.6)
    yaw = yaw0 + np.radians(rng.uniform(15, 40)) * np.sin(
        2 * np.pi * t / rng.uniform(50, 110) + rng.uniform(0, 6.3)
    )
    pitch = np.radians(rng.uniform(4, 16)) + np.radians(4) * np.sin(2 * np.pi * t / rng.uniform(40, 90) + 1.0)
    roll = np.radians(rng.uniform(1, 3)) * np.sin(2 * np.pi * t / rng.uniform(40, 90) + 2.0)
    y = -height + 0.03 * np.sin(2 * np.pi * t / rng.uniform(30, 80))

    def jitter(sigma: float, n: int) -> np.ndarray:
        e = rng.standard_normal((frames + 2, n)) * sigma
        return (e[:-2] + e[1:-1] + e[2:]) / np.sqrt(3)

    jt, jr = jitter(0.003, 3), jitter(np.radians(0.15), 3)
    poses = np.zeros((frames, 4, 4))
    for i in range(frames):
        R = camera_rotation(yaw[i] + jr[i, 0], pitch[i] + jr[i, 1], roll[i] + jr[i, 2])
        poses[i] = pose(R, np.array([xz[i, 0], y[i], xz[i, 1]]) + jt[i])
    return poses
