"""Highway / suburban (ddad): a wide divided road with a median barrier, guard rails, sparse houses and trees,
sound walls, gantry signs and distant hills, so that depth reaches 200 m; traffic moves in both directions."""

from __future__ import annotations

import numpy as np

from data_synth.domains import DomainSpec
from data_synth.looks import LOOKS
from data_synth.raycast import PrimBuilder
from data_synth.road import Marking, Road, StreetGround, street_decals
from data_synth.scene import MaterialTable, Motion, Scene, add_car, driving_scene
from data_synth.shading import outdoor_lighting
from data_synth.trajectories import driving

AHEAD = 420.0
MEDIAN = 0.8


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


def _chain(pb, mt, road, m, s0, s1, lateral, half_w, height, seg=10.0, **kw):
    """A wall / barrier following the road: boxes of ``seg`` metres."""
    s = s0
    while s < s1:
        x, z, yaw = road.place(s + seg / 2, lateral)
        pb.box((x, -height / 2, z), (half_w, height / 2, seg / 2 + 0.05), yaw, material=mt(m), **kw)
        s += seg


def _highway_decals(rng, s0: float, s1: float, lanes: int, lw: float):
    """Arrows in the lanes of both carriageways (lanes start at the median) and dark tar repairs."""
    d = street_decals(rng, s0, s1, lanes, lw, (0.0, 0.0), manholes=0, drains=0, trenches=90.0, arrows=120.0)
    shift = np.where(d.paint, np.sign(d.lat0 + d.lat1) * MEDIAN, 0.0)  # arrows: onto the carriageways
    d.lat0, d.lat1 = d.lat0 + shift, d.lat1 + shift
    hw = MEDIAN + lanes * lw
    trench = ~d.paint  # trench repairs across one carriageway
    side = np.where(np.arange(len(d)) % 2 == 0, 1.0, -1.0)
    d.lat0 = np.where(trench, np.where(side > 0, MEDIAN, -hw), d.lat0)
    d.lat1 = np.where(trench, np.where(side > 0, hw, -MEDIAN), d.lat1)
    return d


def build_highway(spec: DomainSpec, rng: np.random.Generator, frames: int) -> Scene:
    look = LOOKS["ddad"]
    detail = rng.spawn(1)[0]  # ground detail: its own stream, so the layout does not depend on it
    mt = MaterialTable()
    pb = PrimBuilder()
    weather = spec.weathers[int(rng.choice(len(spec.weathers), p=[w for _, w in spec.weathers]))][0]
    lighting = outdoor_lighting(weather, rng)
    lanes, lw = int(rng.integers(2, 4)), rng.uniform(3.5, 3.8)
    length = frames * spec.speed[1] + AHEAD
    road = Road(
        rng, -60.0, length + 40.0, max_curvature=1 / 250, max_heading=np.radians(25), straight_prob=0.5
    )
    height = rng.uniform(*spec.camera_height)
    lane_idx = int(rng.integers(lanes))
    cam_lat = MEDIAN + lw * (lane_idx + 0.5)
    poses, s_cam = driving(road, frames, rng, spec.speed, spec.stop_prob, cam_lat, height)

    hw = MEDIAN + lanes * lw
    shoulder = rng.uniform(2.0, 3.5)
    marks = [
        Marking(MEDIAN + 0.2, 0.15),
        Marking(-MEDIAN - 0.2, 0.15),
        Marking(hw - 0.2, 0.15),
        Marking(-hw + 0.2, 0.15),
    ]
    for k in range(1, lanes):
        marks += [Marking(MEDIAN + k * lw, 0.13, 12.0, 3.0), Marking(-MEDIAN - k * lw, 0.13, 12.0, 3.0)]
    ground = StreetGround(
        road,
        (hw, hw),
        (0.0, 0.0),
        {
            "road": look["road"][0],
            "kerb": look["shoulder"][0],
            "sidewalk": look["shoulder"][0],
            "verge": _pick(rng, look["verge"]),
        },
        tuple(marks),
        kerb=shoulder,
        overlay=look["road_overlay"][0],
        overlay_lane=lw,
        overlay_origin=MEDIAN,
        overlay_shift=float(detail.uniform(0, look["road_overlay"][0].size)),
        overlay_mirror=True,
        decals=_highway_decals(detail, float(s_cam[0]) - 20, float(s_cam[-1]) + 150, lanes, lw),
    )

    s0, s1 = -30.0, float(s_cam[-1]) + AHEAD
    _chain(pb, mt, road, look["barrier"][0], s0, s1, 0.0, 0.3, 0.85, uv_offset=(0.0, 0.3))
    edge = hw + shoulder
    for side in (-1, 1):
        _chain(pb, mt, road, look["pole"][0], s0, s1, side * (edge + 0.3), 0.05, 0.75, seg=12.0)
        if rng.uniform() < 0.35:  # sound wall
            a, b = sorted(rng.uniform(s0, s1, 2))
            _chain(
                pb,
                mt,
                road,
                look["wall"][0],
                a,
                b,
                side * (edge + rng.uniform(3, 6)),
                0.2,
                rng.uniform(3.5, 5.0),
                uv_offset=tuple(rng.uniform(0, 3, 2)),
            )
        s = s0 + rng.uniform(0, 30)
        while s < s1:  # houses, trees, clusters
            lat = side * (edge + rng.uniform(8, 70))
            if rng.uniform() < 0.5:
                m = _pick(rng, look["facade"])
                w, d, h = rng.uniform(8, 20), rng.uniform(8, 14), rng.uniform(3.5, 9.0)
                x, z, yaw = road.place(s, lat)
                pb.box(
                    (x, -h / 2, z),
                    (d / 2, h / 2, w / 2),
                    yaw + rng.uniform(-0.2, 0.2),
                    material=mt(m),
                    tint=tuple(np.clip(rng.normal(1, 0.08, 3), 0.8, 1.2)),
                    uv_offset=(float(rng.uniform(0, 8)), float(-h / 2)),
                )
            for _ in range(int(rng.integers(0, 4))):
                x, z, _ = road.place(s + rng.uniform(-10, 10), lat + side * rng.uniform(-6, 10))
                th, r = rng.uniform(2, 4), rng.uniform(0.15, 0.3)
                pb.cylinder(x, z, r, -th, material=mt(look["bark"][0]))
                pb.sphere(
                    (x, -th - 1.5, z),
                    rng.uniform(2.0, 4.0),
                    material=mt(look["foliage"][0]),
                    tint=tuple(np.clip(rng.normal(1, 0.1, 3), 0.7, 1.3)),
                    yaw=float(rng.uniform(0, 6)),
                )
            s += rng.uniform(15, 45)
        if rng.uniform() < 0.6:  # distant hills: big spheres sunk into the ground
            for _ in range(int(rng.integers(1, 4))):
                R = rng.uniform(60, 160)
                x, z, _ = road.place(rng.uniform(80, s1), side * (edge + rng.uniform(120, 260) + R * 0.3))
                pb.sphere(
                    (x, R * rng.uniform(0.55, 0.8), z),
                    R,
                    material=mt(look["hill"][0]),
                    casts_shadow=False,
                    yaw=float(rng.uniform(0, 6)),
                )
    for _ in range(int(rng.integers(0, 3))):  # gantry signs across the carriageway
        s = rng.uniform(40, s1 - 20)
        for lat in (MEDIAN + 0.3, edge + 0.5):
            x, z, _ = road.place(s, lat)
            pb.cylinder(x, z, 0.2, -7.0, material=mt(look["pole"][0]))
        x, z, yaw = road.place(s, (edge + MEDIAN) / 2)
        pb.box(
            (x, -6.2, z),
            ((edge - MEDIAN) / 2 * 0.7, 1.0, 0.1),
            yaw,
            material=mt(look["sign"][0]),
            uv_offset=tuple(rng.uniform(0, 2, 2)),
        )

    motion: dict[int, Motion] = {}
    t = np.arange(frames)
    for _ in range(int(rng.integers(0, spec.moving_cars + 1))):
        v = rng.uniform(1.2, 2.6)
        lat = -(MEDIAN + lw * (int(rng.integers(lanes)) + 0.5))
        s_car = rng.uniform(50, 50 + s_cam[-1] + 200) - v * t
        xs, zs, th = road.at(s_car)
        yaws = th + np.pi
        x, z = xs + lat * np.cos(th), zs - lat * np.sin(th)
        body, cab, off = add_car(
            pb, mt, rng, float(x[0]), float(z[0]), float(yaws[0]), look["car"], look["glass"][0], moving=True
        )
        by, cy = pb.rows[body][1][1], pb.rows[cab][1][1]
        motion[body] = Motion(np.stack([x, np.full(frames, by), z], -1), yaws)
        motion[cab] = Motion(
            np.stack([x + off * np.sin(yaws), np.full(frames, cy), z + off * np.cos(yaws)], -1), yaws
        )
    return driving_scene(spec.name, weather, pb, mt, poses, lighting, frames, rng, ground, motion)
