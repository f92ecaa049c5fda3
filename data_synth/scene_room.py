"""Indoor rooms (nyuv2): a textured box room with furniture along the walls and in the room (tables, chairs,
columns, shelves, plants, lamps, rugs, pictures, doors), lit by ceiling lights. A handheld camera walks from
near the back wall into the room, forward or diagonally with a lateral sway, so one image spans ~1-8 m of
depth and the motion is mostly translation along the view (a parallax signal a small network can learn).

The walk is planned first (:func:`data_synth.trajectories.plan_walk`); every piece of furniture that would
stand within ``CLEARANCE`` of the camera's path is left out (flat things, rugs, doors and pictures, excepted),
so the camera never enters an object.
"""

from __future__ import annotations

import numpy as np

from data_synth.domains import DomainSpec
from data_synth.looks import LOOKS
from data_synth.raycast import PrimBuilder, Room
from data_synth.scene import MaterialTable, Scene
from data_synth.sensor import SENSORS, sensor_state
from data_synth.shading import indoor_lighting, shadow_polygons
from data_synth.trajectories import handheld, plan_walk

#: Minimum horizontal distance (m) between the camera's path and any furniture footprint.
CLEARANCE = 0.6


def _pick(rng, items):
    return items[int(rng.integers(len(items)))]


def build_room(spec: DomainSpec, rng: np.random.Generator, frames: int) -> Scene:
    look = LOOKS["nyuv2"]
    mt = MaterialTable()
    pb = PrimBuilder()
    W, D, H = rng.uniform(4.0, 6.5), rng.uniform(7.0, 9.0), rng.uniform(2.5, 3.0)
    lo, hi = np.array([-W / 2, -H, -D / 2]), np.array([W / 2, 0.0, D / 2])
    room = Room(tuple(lo), tuple(hi))
    wall, accent = _pick(rng, look["wall"]), _pick(rng, look["wall"])
    faces = [mt(_pick(rng, look["floor"])), mt(look["ceiling"][0])] + [
        mt(accent if rng.uniform() < 0.3 else wall) for _ in range(4)
    ]
    mood = spec.weathers[int(rng.choice(len(spec.weathers), p=[w for _, w in spec.weathers]))][0]
    lighting = indoor_lighting(mood, rng, lo, hi)

    plan = plan_walk(rng, lo[[0, 2]], hi[[0, 2]], frames, spec.speed)
    clear = _Clearance(plan.path(frames), CLEARANCE)
    for wall_i in range(4):
        _furnish_wall(pb, mt, rng, look, wall_i, lo, hi, clear)
    _furnish_middle(pb, mt, rng, look, lo, hi, clear)

    height = rng.uniform(*spec.camera_height)
    poses = handheld(plan, frames, rng, height)
    prims = pb.build()
    scene = Scene(
        spec.name,
        mood,
        prims,
        mt.items,
        poses,
        lighting,
        SENSORS[spec.name],
        sensor_state(SENSORS[spec.name], frames, rng),
        ground=None,
        room=room,
        room_materials=tuple(faces),
    )
    scene.shadows = [
        shadow_polygons(prims, light=np.asarray(li.position), penumbra=0.25) for li in lighting.lights
    ]
    return scene


class _Clearance:
    """Is an axis-aligned (x, z) footprint at least ``margin`` from every point of the camera's path?"""

    def __init__(self, path: np.ndarray, margin: float):
        self.path, self.margin = path, margin

    def __call__(self, x0: float, x1: float, z0: float, z1: float) -> bool:
        dx = np.maximum(np.maximum(x0 - self.path[:, 0], self.path[:, 0] - x1), 0.0)
        dz = np.maximum(np.maximum(z0 - self.path[:, 1], self.path[:, 1] - z1), 0.0)
        return bool((np.hypot(dx, dz) > self.margin).all())


def _furnish_middle(pb, mt, rng, look, lo, hi, clear):
    """Rug, tables with chairs, columns, island shelves, plants and lamps in the room, away from the camera's
    path, placed without overlaps (rejection sampling on (x, z) footprints)."""
    x0, x1, z_start, z1 = lo[0] + 0.8, hi[0] - 0.8, lo[2] + 0.8, hi[2] - 0.9
    if rng.uniform() < 0.7:
        rw, rd = rng.uniform(1.2, min(2.6, x1 - x0 + 1)), rng.uniform(1.0, 2.0)
        pb.box(
            (rng.uniform(x0, x1), -0.005, rng.uniform(z_start + 1.5, z1)),
            (rw / 2, 0.005, rd / 2),
            rng.uniform(-0.3, 0.3),
            material=mt(_pick(rng, look["rug"])),
            casts_shadow=False,
        )
    placed: list[tuple[float, float, float, float]] = []
    for _ in range(int(rng.integers(3, 8))):
        kind = rng.choice(
            ["table", "column", "island", "plant", "lamp", "armchair", "boxes"],
            p=[0.3, 0.12, 0.14, 0.12, 0.1, 0.12, 0.1],
        )
        hw, hd = {
            "table": (rng.uniform(0.5, 0.9), rng.uniform(0.4, 0.5)),
            "column": (0.25, 0.25),
            "island": (rng.uniform(0.5, 1.0), 0.25),
            "plant": (0.4, 0.4),
            "lamp": (0.25, 0.25),
            "armchair": (0.45, 0.45),
            "boxes": (0.35, 0.3),
        }[kind]
        pad = 0.45 if kind == "table" else 0.1  # chairs around tables
        for _try in range(12):
            cx, cz = rng.uniform(x0 + hw, x1 - hw), rng.uniform(z_start + hd, z1 - hd)
            box = (cx - hw - pad, cx + hw + pad, cz - hd - pad, cz + hd + pad)
            free = all(box[1] < b[0] or box[0] > b[1] or box[3] < b[2] or box[2] > b[3] for b in placed)
            if free and clear(*box):
                break
        else:
            continue
        placed.append(box)
        if kind == "table":
            m = mt(_pick(rng, look["wood"]))
            th = rng.uniform(0.72, 0.78)
            pb.box(
                (cx, -th + 0.025, cz), (hw, 0.025, hd), 0.0, material=m, uv_offset=tuple(rng.uniform(0, 2, 2))
            )
            for ex in (-1, 1):
                for ez in (-1, 1):
                    pb.cylinder(cx + ex * (hw - 0.06), cz + ez * (hd - 0.06), 0.025, -th + 0.05, material=m)
            fab = mt(_pick(rng, look["fabric"] + look["wood"]))
            for ex in (-1, 1):
                if rng.uniform() < 0.8:
                    sx = cx + ex * (hw + 0.25)
                    pb.box((sx, -0.22, cz), (0.2, 0.22, 0.2), 0.0, material=fab)
                    pb.box((sx + ex * 0.18, -0.7, cz), (0.03, 0.26, 0.2), 0.0, material=fab)
            for _ in range(int(rng.integers(0, 4))):
                sz = rng.uniform(0.04, 0.12)
                pb.box(
                    (cx + rng.uniform(-hw, hw) * 0.8, -th - sz, cz + rng.uniform(-hd, hd) * 0.8),
                    (sz, sz, sz * 1.4),
                    rng.uniform(0, 3),
                    material=mt(_pick(rng, look["painted"] + look["books"] + look["picture"])),
                )
        elif kind == "column":
            pb.cylinder(
                cx,
                cz,
                rng.uniform(0.15, 0.25),
                lo[1],
                material=mt(_pick(rng, look["wall"])),
                uv_offset=tuple(rng.uniform(0, 2, 2)),
            )
        elif kind == "island":
            h = rng.uniform(0.9, 1.8)
            m = look["books"][0] if h > 1.2 else _pick(rng, look["wood"] + look["painted"])
            pb.box(
                (cx, -h / 2, cz), (hw, h / 2, hd), 0.0, material=mt(m), uv_offset=tuple(rng.uniform(0, 2, 2))
            )
        elif kind == "plant":
            ph = rng.uniform(0.3, 0.6)
            pb.cylinder(cx, cz, 0.2, -ph, material=mt(look["painted"][0]), tint=(0.8, 0.5, 0.35))
            pb.sphere(
                (cx, -ph - 0.4, cz),
                rng.uniform(0.3, 0.5),
                material=mt(look["foliage"][0]),
                yaw=float(rng.uniform(0, 6)),
            )
        elif kind == "lamp":
            lh = rng.uniform(1.3, 1.8)
            pb.cylinder(cx, cz, 0.03, -lh, material=mt(look["metal"][0]))
            pb.cylinder(cx, cz, 0.22, -lh - 0.35, -lh + 0.05, material=mt(_pick(rng, look["fabric"])))
        elif kind == "armchair":
            fab = mt(_pick(rng, look["fabric"]))
            pb.box((cx, -0.22, cz), (hw, 0.22, hd), 0.0, material=fab)
            pb.box((cx, -0.6, cz + hd - 0.1), (hw, 0.2, 0.1), 0.0, material=fab)
        else:
            for k in range(int(rng.integers(1, 4))):
                sz = rng.uniform(0.15, 0.3)
                pb.box(
                    (cx + rng.uniform(-0.1, 0.1), -sz - 0.6 * k * sz, cz),
                    (sz * 1.2, sz, sz),
                    rng.uniform(-0.3, 0.3),
                    material=mt(_pick(rng, look["painted"] + look["wood"])),
                    uv_offset=tuple(rng.uniform(0, 2, 2)),
                )


def _wall_frame(wall_i: int, lo: np.ndarray, hi: np.ndarray):
    """For wall i (x-, x+, z-, z+): its length, a function mapping (along, out) to (x, z), and the yaw that
    makes a box's local z axis run along the wall."""
    if wall_i < 2:
        x = lo[0] if wall_i == 0 else hi[0]
        sgn = 1 if wall_i == 0 else -1
        return hi[2] - lo[2], (lambda a, o: (x + sgn * o, lo[2] + a)), 0.0
    z = lo[2] if wall_i == 2 else hi[2]
    sgn = 1 if wall_i == 2 else -1
    return hi[0] - lo[0], (lambda a, o: (lo[0] + a, z + sgn * o)), np.pi / 2


def _furnish_wall(pb, mt, rng, look, wall_i, lo, hi, clear):
    """Furniture along wall ``wall_i``; a piece that would stand near the camera's path becomes a gap."""
    length, at, yaw = _wall_frame(wall_i, lo, hi)
    H = -lo[1]
    a = rng.uniform(0.1, 0.6)
    while a < length - 0.5:
        kind = rng.choice(
            ["shelf", "cabinet", "sofa", "desk", "door", "plant", "lamp", "gap"],
            p=[0.2, 0.17, 0.12, 0.12, 0.09, 0.1, 0.08, 0.12],
        )
        w = {
            "shelf": rng.uniform(0.8, 1.8),
            "cabinet": rng.uniform(0.6, 1.6),
            "sofa": rng.uniform(1.5, 2.2),
            "desk": rng.uniform(1.0, 1.6),
            "door": 0.9,
            "plant": 0.6,
            "lamp": 0.5,
            "gap": rng.uniform(0.3, 1.0),
        }[kind]
        if a + w > length - 0.1:
            break
        mid = a + w / 2
        depth = {"shelf": 0.45, "cabinet": 0.6, "sofa": 0.95, "desk": 0.75, "plant": 0.8, "lamp": 0.5}
        if kind in depth:
            (xa, za), (xb, zb) = at(a, 0.0), at(a + w, depth[kind])
            if not clear(min(xa, xb), max(xa, xb), min(za, zb), max(za, zb)):
                kind = "gap"
        if kind == "shelf":
            d, h = rng.uniform(0.3, 0.45), rng.uniform(1.6, min(2.2, H - 0.2))
            x, z = at(mid, d / 2)
            pb.box(
                (x, -h / 2, z),
                _half(w, h, d, yaw),
                0.0,
                material=mt(look["books"][0]),
                uv_offset=(float(rng.uniform(0, 1.4)), float(-h / 2 + 1.4 * np.ceil(h / 2 / 1.4))),
            )
        elif kind == "cabinet":
            d, h = rng.uniform(0.4, 0.6), rng.uniform(0.7, 1.2)
            x, z = at(mid, d / 2)
            pb.box(
                (x, -h / 2, z),
                _half(w, h, d, yaw),
                0.0,
                material=mt(_pick(rng, look["wood"] + look["painted"])),
                uv_offset=tuple(rng.uniform(0, 2, 2)),
            )
            if rng.uniform() < 0.5:  # a tv or a box on top
                tw, th = w * rng.uniform(0.4, 0.8), rng.uniform(0.3, 0.6)
                x, z = at(mid, d / 2)
                pb.box((x, -h - th / 2, z), _half(tw, th, 0.08, yaw), 0.0, material=mt(look["painted"][1]))
        elif kind == "sofa":
            d, h = rng.uniform(0.8, 0.95), rng.uniform(0.4, 0.5)
            m = mt(_pick(rng, look["fabric"]))
            x, z = at(mid, d / 2)
            pb.box((x, -h / 2, z), _half(w, h, d, yaw), 0.0, material=m)
            x, z = at(mid, 0.12)
            pb.box((x, -h - 0.2, z), _half(w, 0.4, 0.24, yaw), 0.0, material=m)
        elif kind == "desk":
            d, h = rng.uniform(0.6, 0.75), rng.uniform(0.72, 0.78)
            m = mt(_pick(rng, look["wood"]))
            x, z = at(mid, d / 2)
            pb.box((x, -h + 0.025, z), _half(w, 0.05, d, yaw), 0.0, material=m)
            for e in (-1, 1):
                x, z = at(mid + e * (w / 2 - 0.04), d / 2)
                pb.box((x, -(h - 0.05) / 2, z), _half(0.04, h - 0.05, d * 0.9, yaw), 0.0, material=m)
            if rng.uniform() < 0.6:
                x, z = at(mid + rng.uniform(-0.3, 0.3), 0.15)
                pb.box((x, -h - 0.2, z), _half(0.5, 0.35, 0.04, yaw), 0.0, material=mt(look["painted"][1]))
        elif kind == "door":
            x, z = at(mid, 0.02)
            pb.box(
                (x, -1.05, z),
                _half(0.9, 2.1, 0.04, yaw),
                0.0,
                material=mt(_pick(rng, look["wood"])),
                uv_offset=tuple(rng.uniform(0, 2, 2)),
                casts_shadow=False,
            )
        elif kind == "plant":
            x, z = at(mid, 0.35)
            ph = rng.uniform(0.3, 0.5)
            pb.cylinder(x, z, 0.18, -ph, material=mt(look["painted"][0]), tint=(0.8, 0.5, 0.35))
            pb.sphere(
                (x, -ph - 0.35, z),
                rng.uniform(0.3, 0.45),
                material=mt(look["foliage"][0]),
                yaw=float(rng.uniform(0, 6)),
            )
        elif kind == "lamp":
            x, z = at(mid, 0.3)
            lh = rng.uniform(1.3, 1.7)
            pb.cylinder(x, z, 0.03, -lh, material=mt(look["metal"][0]))
            pb.cylinder(x, z, 0.2, -lh - 0.3, -lh + 0.05, material=mt(_pick(rng, look["fabric"])))
        # pictures above low furniture / gaps
        if kind in ("sofa", "desk", "gap", "cabinet") and rng.uniform() < 0.6:
            pw, ph = min(w, 1.2) * rng.uniform(0.4, 0.9), rng.uniform(0.3, 0.8)
            x, z = at(mid, 0.015)
            pb.box(
                (x, -rng.uniform(1.5, min(1.9, H - ph / 2 - 0.2)), z),
                _half(pw, ph, 0.03, yaw),
                0.0,
                material=mt(_pick(rng, look["picture"])),
                uv_offset=tuple(rng.uniform(0, 1, 2)),
                casts_shadow=False,
            )
        a += w + rng.uniform(0.05, 0.5)


def _half(w: float, h: float, d: float, yaw: float) -> tuple[float, float, float]:
    """Axis-aligned half extents of a (width along the wall, height, depth out of the wall) box."""
    return (d / 2, h / 2, w / 2) if yaw == 0.0 else (w / 2, h / 2, d / 2)
