"""The pretraining domain ``playground``: generic, varied scenes that are disjoint from the five CUDE tasks.

No streets, lanes or facades, no furnished rooms: open terrain and rock fields, sculpture gardens and plazas,
walled courtyards, pillared halls and short-range nooks, each a textured ground (sand, gravel, meadow, cracked
clay, rock, crazy paving, mosaics, hexagonal tiles, terrazzo, painted patterns) with scattered primitives
(boulders, standing stones, pillars, colonnades, arches, walls, hedges, topiary, stacked blocks, spheres on
pedestals, planters, fountains) of random sizes, tints and procedural textures at several scales; sometimes
hills or a distant wall / hedge line behind, sometimes enclosed (walls; a ceiling in halls and chambers).

Camera: its own intrinsics per sequence (``fx / W`` uniform in ``DomainSpec.fx_rel_range``, square pixels,
principal point at the centre), 0.5-2.5 m high (by layout), walking forward or diagonally along a gently
turning arc (:class:`data_synth.trajectories.Wander`), sometimes with a stop. The speed is set *after* the
scene is built, so that the translation per frame is ``ratio`` x the median depth seen along the walk
(``ratio`` uniform in :data:`RATIO`, the speed clipped to the layout's range): parallax is a similar fraction
of the image in a 2 m nook and on a 30 m field. Objects keep clear of every path the speed could give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from data_synth.domains import DomainSpec
from data_synth.looks import LOOKS
from data_synth.raycast import BOX, CYLINDER, SPHERE, PrimBuilder, Rays, Room, cast
from data_synth.scene import MaterialTable, Motion, Scene
from data_synth.sensor import SENSORS, sensor_state
from data_synth.shading import Lighting, PointLight, shadow_polygons
from data_synth.trajectories import plan_wander

Range = tuple[float, float]

#: Translation per frame / median depth along the walk (per sequence, uniform).
RATIO = (0.03, 0.08)


@dataclass(frozen=True)
class Layout:
    prob: float
    height: Range  # camera height (m)
    speed: Range  # cruise bounds (m/frame); the cruise is RATIO x the median depth, clipped to these
    clearance: float  # minimum horizontal distance (m) from the camera's path to any standing object
    count: tuple[int, int]  # compound objects
    radius: Range  # distance of objects from the start (log-uniform), open layouts
    menu: tuple[tuple[str, float], ...]  # object kinds and weights
    scale: Range = (1.0, 1.0)  # object size factor
    pitch: Range = (-2.0, 8.0)  # degrees down


_SCULPTURE = (
    ("stack", 0.14),
    ("arch", 0.1),
    ("colonnade", 0.07),
    ("pedestal", 0.11),
    ("pillar", 0.1),
    ("cube", 0.13),
    ("wall", 0.08),
    ("planter", 0.07),
    ("topiary", 0.06),
    ("bench", 0.06),
    ("tower", 0.04),
    ("fountain", 0.04),
)

LAYOUTS: dict[str, Layout] = {
    "field": Layout(
        0.26,
        (1.0, 2.5),
        (0.25, 1.0),
        0.8,
        (24, 44),
        (3.0, 70.0),
        (
            ("boulder", 0.22),
            ("rocks", 0.12),
            ("stone", 0.12),
            ("hedge", 0.1),
            ("topiary", 0.1),
            ("pillar", 0.06),
            ("cube", 0.08),
            ("stack", 0.06),
            ("tower", 0.04),
            ("wall", 0.05),
            ("pedestal", 0.05),
        ),
    ),
    "garden": Layout(0.22, (0.8, 2.2), (0.15, 0.7), 0.7, (14, 30), (2.5, 45.0), _SCULPTURE),
    "courtyard": Layout(0.18, (0.8, 2.5), (0.12, 0.5), 0.7, (10, 22), (0.0, 0.0), _SCULPTURE),
    "hall": Layout(
        0.17,
        (0.8, 2.0),
        (0.08, 0.35),
        0.6,
        (5, 12),
        (0.0, 0.0),
        (
            ("stack", 0.2),
            ("cube", 0.2),
            ("pedestal", 0.15),
            ("arch", 0.1),
            ("pillar", 0.1),
            ("bench", 0.1),
            ("planter", 0.08),
            ("boulder", 0.07),
        ),
    ),
    "nook": Layout(
        0.17,
        (0.5, 0.9),
        (0.06, 0.16),
        0.4,
        (18, 34),
        (0.8, 8.0),
        (
            ("boulder", 0.2),
            ("cube", 0.15),
            ("stack", 0.15),
            ("pillar", 0.1),
            ("stone", 0.1),
            ("pedestal", 0.08),
            ("planter", 0.07),
            ("rocks", 0.1),
            ("wall", 0.05),
        ),
        scale=(0.35, 0.7),
        pitch=(-3.0, 6.0),
    ),
}

#: Walls around the camera's path family (courtyards, halls, enclosed nooks): the distances (m) from the
#: path's bounding box to the side walls, to the wall behind the start and to the wall ahead.
ENCLOSURE = {
    "courtyard": ((4.0, 12.0), (1.5, 5.0), (5.0, 18.0)),
    "hall": ((3.0, 9.0), (1.5, 4.0), (4.0, 14.0)),
    "nook": ((2.0, 4.5), (1.0, 2.5), (2.0, 6.0)),
}

#: Outdoor lighting per sequence (halls and chambers are lit by lamps).
LIGHTS = (("sun", 0.45), ("overcast", 0.3), ("haze", 0.25))


def _pick(rng: np.random.Generator, items):
    return items[int(rng.integers(len(items)))]


def _choice(rng: np.random.Generator, table):
    names, p = zip(*table)
    p = np.asarray(p, np.float64)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


# ------------------------------------------------------------------------------------------------ lighting


def _dir(azimuth: float, elevation: float) -> tuple[float, float, float]:
    ce = np.cos(elevation)
    return (float(ce * np.sin(azimuth)), float(-np.sin(elevation)), float(ce * np.cos(azimuth)))


def outdoor_light(kind: str, rng: np.random.Generator) -> Lighting:
    """Sun (20-65 deg, warm to neutral, shadows), overcast (soft, no shadows) or haze (low warm sun, haze
    at 200-350 m); sky colours vary per sequence."""
    az = rng.uniform(-np.pi, np.pi)
    j = rng.uniform(-1, 1, 3) * 0.06
    if kind == "sun":
        warm = rng.uniform(0, 1)
        g = rng.uniform(0.85, 1.1)
        return Lighting(
            kind,
            _dir(az, np.radians(rng.uniform(20, 65))),
            (2.0 * g, (1.9 - 0.15 * warm) * g, (1.75 - 0.35 * warm) * g),
            tuple(float(v) for v in np.array([0.42, 0.52, 0.72]) * (1 + j)),
            (0.28, 0.26, 0.22),
            tuple(float(v) for v in np.array([0.2, 0.4, 0.85]) * (1 + j)),
            (0.7, 0.78, 0.9),
            rng.uniform(350, 700),
            rng.uniform(0.0, 0.5),
        )
    if kind == "overcast":
        a = rng.uniform(1.05, 1.3)
        return Lighting(
            kind,
            _dir(az, 1.2),
            (0.25, 0.25, 0.25),
            tuple(float(v) for v in a * (1 + j)),
            (0.42, 0.42, 0.42),
            (0.58, 0.6, 0.63),
            (0.78, 0.79, 0.82),
            rng.uniform(250, 450),
            0.65,
            0.15,
            exposure=0.95,
            shadows=False,
        )
    return Lighting(  # haze
        kind,
        _dir(az, np.radians(rng.uniform(10, 22))),
        (2.1, 1.55, 1.0),
        (0.45, 0.45, 0.55),
        (0.3, 0.24, 0.2),
        (0.32, 0.42, 0.68),
        (0.92, 0.78, 0.62),
        rng.uniform(200, 350),
        0.25,
        exposure=0.85,
    )


def lamp_light(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> Lighting:
    """Indoor-ish: a tinted ambient (skylights) plus 2-5 lamps under the ceiling with falloff and shadows."""
    tint = np.array(_pick(rng, ((1.0, 0.85, 0.65), (0.85, 0.92, 1.0), (1.0, 0.95, 0.9))))
    n = int(rng.integers(2, 6))
    gain = rng.uniform(1.8, 2.6)
    span = np.asarray(hi) - np.asarray(lo)
    lights = tuple(
        PointLight(
            (
                float(rng.uniform(lo[0] + 0.15 * span[0], hi[0] - 0.15 * span[0])),
                float(lo[1]) + 0.2,
                float(rng.uniform(lo[2] + 0.1 * span[2], hi[2] - 0.1 * span[2])),
            ),
            tuple(float(v) for v in gain / np.sqrt(n) * tint),
            float(rng.uniform(3.0, 6.0)),
        )
        for _ in range(n)
    )
    amb = rng.uniform(0.35, 0.55)
    return Lighting(
        "lamps",
        sky_ambient=tuple(float(v) for v in amb * tint),
        ground_ambient=tuple(float(v) for v in 0.8 * amb * tint),
        lights=lights,
        exposure=1.0,
        shadows=True,
    )


# ------------------------------------------------------------------------------------------------- objects


@dataclass
class _Part:
    kind: int
    centre: tuple[float, float, float]
    half: tuple[float, float, float]
    yaw: float
    slot: str  # material slot of LOOKS["playground"]
    flat: bool = False  # a ground patch (walked over)


def _box(x, y_bottom, z, hx, hy, hz, yaw, slot, lift=0.0):
    """A box standing on ``y_bottom`` (<= 0, y down), ``lift`` metres above it."""
    return _Part(BOX, (x, y_bottom - lift - hy, z), (hx, hy, hz), yaw, slot)


def _cyl(x, z, r, height, slot, lift=0.0):
    return _Part(CYLINDER, (x, -lift - height / 2, z), (r, height / 2, r), 0.0, slot)


def _object(kind: str, rng: np.random.Generator, x: float, z: float, s: float, yaw: float) -> list[_Part]:
    """The parts of one compound object of ``kind`` at ``(x, z)`` (size factor ``s``, facing ``yaw``)."""
    u = rng.uniform
    c, sn = np.cos(yaw), np.sin(yaw)

    def along(d):  # a point d metres along the object's axis (its local z)
        return x + d * sn, z + d * c

    obj = "object"
    if kind == "boulder":
        r = u(0.25, 2.0) * s
        return [_Part(SPHERE, (x, r * u(0.1, 0.6), z), (r, r, r), u(0, 6.3), obj)]
    if kind == "rocks":
        parts = []
        for _ in range(int(rng.integers(3, 7))):
            r = u(0.2, 0.9) * s
            a, d = u(0, 2 * np.pi), u(0, 1.6) * s
            parts.append(
                _Part(SPHERE, (x + d * np.cos(a), r * u(0.2, 0.6), z + d * np.sin(a)), (r,) * 3, u(0, 6), obj)
            )
        return parts
    if kind == "stone":
        return [_box(x, 0.0, z, u(0.15, 0.6) * s, u(0.5, 2.0) * s, u(0.1, 0.3) * s, yaw, obj)]
    if kind == "pillar":
        h, r = u(1.0, 6.0) * s, u(0.15, 0.6) * s
        parts = [_cyl(x, z, r, h, obj)] if u() < 0.6 else [_box(x, 0.0, z, r, h / 2, r, yaw, obj)]
        if u() < 0.4:
            b = r * u(1.2, 1.6)
            parts.append(_box(x, -h, z, b, b * 0.25, b, yaw, obj))
        elif u() < 0.3:
            parts.append(_Part(SPHERE, (x, -h - r * 1.3, z), (r * 1.3,) * 3, u(0, 6), obj))
        return parts
    if kind == "colonnade":
        n, gap = int(rng.integers(3, 8)), u(1.5, 4.0) * s
        h, r = u(2.0, 5.0) * s, u(0.15, 0.4) * s
        parts = [_cyl(*along((k - (n - 1) / 2) * gap), r, h, obj) for k in range(n)]
        if u() < 0.6:
            parts.append(_box(x, -h, z, r * 1.3, r * 0.8, (n - 1) / 2 * gap + r * 1.5, yaw, obj))
        return parts
    if kind == "arch":  # the opening along the local z axis: two piers and a lintel
        w, h, t = u(1.5, 5.0) * s, u(2.0, 5.0) * s, u(0.25, 0.6) * s
        e = u(0.3, 0.8) * s  # depth of the piers
        (xa, za), (xb, zb) = _side(x, z, yaw, -w / 2 - t / 2), _side(x, z, yaw, w / 2 + t / 2)
        return [
            _box(xa, 0.0, za, t / 2, h / 2, e / 2, yaw, obj),
            _box(xb, 0.0, zb, t / 2, h / 2, e / 2, yaw, obj),
            _box(x, -h, z, w / 2 + t, u(0.2, 0.6) * s, e / 2, yaw, obj),
        ]
    if kind == "stack":
        parts, y = [], 0.0
        b = u(0.4, 1.5) * s
        for _ in range(int(rng.integers(2, 6))):
            hx, hy, hz = b * u(0.6, 1.0), b * u(0.3, 0.7), b * u(0.6, 1.0)
            parts.append(_box(x + u(-0.15, 0.15) * b, y, z + u(-0.15, 0.15) * b, hx, hy, hz, u(0, 6.3), obj))
            y -= 2 * hy
            b *= u(0.6, 0.9)
        return parts
    if kind == "pedestal":
        ph, pw, r = u(0.5, 1.5) * s, u(0.3, 0.7) * s, u(0.3, 1.0) * s
        return [
            _box(x, 0.0, z, pw, ph / 2, pw, yaw, obj),
            _Part(SPHERE, (x, -ph - r * 0.95, z), (r,) * 3, u(0, 6.3), obj),
        ]
    if kind == "cube":
        a = u(0.3, 2.5) * s
        return [_box(x, 0.0, z, a * u(0.6, 1.4), a * u(0.5, 1.2), a * u(0.6, 1.4), yaw, obj, lift=0.0)]
    if kind == "wall":
        return [_box(x, 0.0, z, u(0.1, 0.3) * s, u(0.25, 1.5) * s, u(1.0, 6.0) * s, yaw, "wall")]
    if kind == "hedge":
        return [_box(x, 0.0, z, u(0.3, 0.75) * s, u(0.4, 1.25) * s, u(1.5, 7.5) * s, yaw, "leaves")]
    if kind == "topiary":
        r = u(0.4, 1.4) * s
        if u() < 0.5:
            return [_Part(SPHERE, (x, -r * u(0.8, 1.0), z), (r,) * 3, u(0, 6.3), "leaves")]
        h = u(0.4, 1.2) * s
        return [
            _cyl(x, z, r * 0.2, h, obj),
            _Part(SPHERE, (x, -h - r * 0.9, z), (r,) * 3, u(0, 6.3), "leaves"),
        ]
    if kind == "planter":
        r, h = u(0.4, 1.2) * s, u(0.4, 0.9) * s
        return [
            _cyl(x, z, r, h, obj),
            _Part(SPHERE, (x, -h - r * 0.5, z), (r * 0.9,) * 3, u(0, 6.3), "leaves"),
        ]
    if kind == "bench":
        return [_box(x, 0.0, z, u(0.2, 0.35) * s, u(0.2, 0.25) * s, u(0.7, 1.5) * s, yaw, obj)]
    if kind == "tower":
        a = u(0.25, 1.0) * s
        return [_box(x, 0.0, z, a, u(1.5, 5.0) * s, a * u(0.7, 1.3), yaw, obj)]
    if kind == "fountain":
        R = u(1.2, 2.5) * s
        h0 = u(0.4, 0.7) * s
        h1 = u(0.8, 1.8) * s
        return [
            _cyl(x, z, R, h0, obj),
            _cyl(x, z, R * 0.15, h1, obj, lift=h0),
            _cyl(x, z, R * 0.45, 0.15 * s, obj, lift=h0 + h1),
        ]
    raise ValueError(f"unknown playground object {kind!r}")


def _side(x, z, yaw, d):
    """The point ``d`` metres to the side (local +x) of ``(x, z)`` for an object facing ``yaw``."""
    return x + d * np.cos(yaw), z - d * np.sin(yaw)


def _patch(rng, x, z, s, yaw, level) -> _Part:
    """A flat ground patch (path strip, platform or disc) of another ground material, ``level`` mm up."""
    h = 0.002 + 0.003 * level
    slot = "ground_open" if rng.uniform() < 0.5 else "ground_paved"
    if rng.uniform() < 0.35:
        r = rng.uniform(1.0, 4.0) * s
        return _Part(CYLINDER, (x, -h / 2, z), (r, h / 2, r), rng.uniform(0, 6.3), slot, flat=True)
    return _Part(
        BOX,
        (x, -h / 2, z),
        (rng.uniform(0.6, 2.5) * s, h / 2, rng.uniform(2.0, 12.0) * s),
        yaw,
        slot,
        flat=True,
    )


def _footprint(p: _Part) -> tuple[float, float, float, float]:
    """Axis-aligned (x0, x1, z0, z1) bounds of a part's footprint."""
    cx, _, cz = p.centre
    if p.kind == BOX:
        c, s = abs(np.cos(p.yaw)), abs(np.sin(p.yaw))
        a = c * p.half[0] + s * p.half[2]
        b = s * p.half[0] + c * p.half[2]
    else:
        a = b = p.half[0]
    return cx - a, cx + a, cz - b, cz + b


class _Site:
    """Placed footprints and the camera's path family: where may a part go?"""

    def __init__(self, path: np.ndarray, clearance: float, height: float):
        self.path, self.clearance, self.height = path, clearance, height
        self.boxes: list[tuple[float, float, float, float]] = []

    def clear_of_path(self, p: _Part, margin: float) -> bool:
        top, bottom = -(p.centre[1] - p.half[1]), -(p.centre[1] + p.half[1])  # heights above the ground
        if p.flat or bottom > self.height + 0.5 or top < 0.0:
            return True  # walked over, or passed under (a lintel), or buried
        x0, x1, z0, z1 = _footprint(p)
        dx = np.maximum(np.maximum(x0 - self.path[:, 0], self.path[:, 0] - x1), 0.0)
        dz = np.maximum(np.maximum(z0 - self.path[:, 1], self.path[:, 1] - z1), 0.0)
        return bool((np.hypot(dx, dz) > margin).all())

    def try_place(self, parts: list[_Part], pad: float = 0.15) -> bool:
        if not all(self.clear_of_path(p, self.clearance) for p in parts):
            return False
        solid = [_footprint(p) for p in parts if not p.flat]
        for a in solid:
            for b in self.boxes:
                if a[0] - pad < b[1] and a[1] + pad > b[0] and a[2] - pad < b[3] and a[3] + pad > b[2]:
                    return False
        self.boxes += solid
        return True


# --------------------------------------------------------------------------------------------------- scene


def build_playground(spec: DomainSpec, rng: np.random.Generator, frames: int) -> Scene:
    look = LOOKS["playground"]
    fx_rel = float(rng.uniform(*spec.fx_rel_range))
    layout_name = _choice(rng, [(k, v.prob) for k, v in LAYOUTS.items()])
    style = LAYOUTS[layout_name]
    height = float(rng.uniform(*style.height))
    heading = 0.0 if layout_name in ("field", "garden", "nook") else float(rng.uniform(-0.25, 0.25))
    plan = plan_wander(rng, frames, spec.stop_prob, heading=heading, pitch=style.pitch)
    v_lo, v_hi = style.speed
    path = plan.path_union(np.linspace(v_lo, v_hi, 8))  # every path the speed could give
    site = _Site(path, style.clearance + plan.sway[3], height)
    mt = MaterialTable()
    pb = PrimBuilder()

    def tint(slot):
        if slot in ("object", "wall"):
            return tuple(np.clip(rng.normal(1.0, 0.22, 3), 0.45, 1.6))
        return tuple(np.clip(rng.normal(1.0, 0.08, 3), 0.8, 1.2))

    def add(parts: list[_Part], moving: bool = False) -> list[int]:
        """Add the parts of one object: one material and tint for its solid parts (per slot)."""
        chosen: dict[str, tuple] = {}
        out = []
        for p in parts:
            if p.slot not in chosen:
                chosen[p.slot] = (_pick(rng, look[p.slot]), tint(p.slot))
            m, tn = chosen[p.slot]
            out.append(
                pb.add(
                    p.kind,
                    p.centre,
                    p.half,
                    p.yaw,
                    material=mt(m),
                    tint=tn,
                    uv_offset=tuple(rng.uniform(0, 4, 2)),
                    moving=moving,
                    casts_shadow=not p.flat,
                )
            )
        return out

    room = None
    room_faces: tuple[int, ...] = ()
    ground = None
    enclosure = None  # (x0, x1, z0, z1) inner bounds of walls
    if layout_name in ("courtyard", "hall") or (layout_name == "nook" and rng.uniform() < 0.6):
        side, back, front = ENCLOSURE[layout_name]
        view = np.sin(heading + plan.look)  # the side the camera looks to gets more room (x 1-2.5)
        enclosure = (
            float(path[:, 0].min() - rng.uniform(*side) * (1 + 1.5 * max(-view, 0) / 0.5)),
            float(path[:, 0].max() + rng.uniform(*side) * (1 + 1.5 * max(view, 0) / 0.5)),
            float(path[:, 1].min() - rng.uniform(*back)),
            float(path[:, 1].max() + rng.uniform(*front)),
        )
    indoor = layout_name == "hall" or (
        layout_name == "nook" and enclosure is not None and rng.uniform() < 0.5
    )
    if indoor:
        x0, x1, z0, z1 = enclosure
        H = rng.uniform(3.5, 8.0) if layout_name == "hall" else rng.uniform(max(2.2, height + 1.0), 3.6)
        H = max(H, height + 1.0)
        room = Room((x0, -H, z0), (x1, 0.0, z1))
        floor = _pick(rng, (*look["ground_paved"], *look["ground_open"][2:4], *look["ground_open"][7:]))
        walls = (*look["wall"], *look["object"][:2])  # dressed stone, limewash, concrete, rock
        wall = _pick(rng, walls)
        ceiling = mt(_pick(rng, (*look["ceiling"], *look["wall"][4:])))
        room_faces = (
            mt(floor),
            ceiling,
            *(mt(wall if rng.uniform() < 0.7 else _pick(rng, walls)) for _ in range(4)),
        )
        lighting = lamp_light(rng, np.array(room.lo), np.array(room.hi))
        light = "lamps"
    else:
        light = _choice(rng, LIGHTS)
        lighting = outdoor_light(light, rng)
        paved = layout_name in ("garden", "courtyard") and rng.uniform() < 0.8
        ground = _pick(rng, look["ground_paved"] if paved else look["ground_open"])
        if enclosure is not None:  # open-air walls around (courtyard, nook)
            x0, x1, z0, z1 = enclosure
            wh = rng.uniform(2.5, 9.0) if layout_name == "courtyard" else rng.uniform(1.2, 3.5)
            wm = _pick(rng, look["wall"] + look["leaves"][:1])
            for cx, cz, hx, hz in (
                ((x0 + x1) / 2, z0 - 0.3, (x1 - x0) / 2 + 0.6, 0.3),
                ((x0 + x1) / 2, z1 + 0.3, (x1 - x0) / 2 + 0.6, 0.3),
                (x0 - 0.3, (z0 + z1) / 2, 0.3, (z1 - z0) / 2),
                (x1 + 0.3, (z0 + z1) / 2, 0.3, (z1 - z0) / 2),
            ):
                pb.box(
                    (cx, -wh / 2, cz),
                    (hx, wh / 2 * rng.uniform(0.85, 1.0), hz),
                    0.0,
                    material=mt(wm),
                    tint=tint("wall"),
                    uv_offset=tuple(rng.uniform(0, 4, 2)),
                )

    # scattered objects
    n_obj = int(rng.integers(style.count[0], style.count[1] + 1))
    for _ in range(n_obj):
        kind = _choice(rng, style.menu)
        s = float(rng.uniform(*style.scale))
        for _try in range(10):
            if enclosure is None:
                a = heading + rng.uniform(-1.15, 1.15)  # the widest view is +-48 deg, turning adds ~+-15
                r = np.exp(rng.uniform(*np.log(style.radius)))
                x, z = r * np.sin(a), r * np.cos(a)
            else:
                x0, x1, z0, z1 = enclosure
                x, z = rng.uniform(x0 + 0.5, x1 - 0.5), rng.uniform(z0 + 0.5, z1 - 0.5)
            parts = _object(kind, rng, float(x), float(z), s, float(rng.uniform(-np.pi, np.pi)))
            if enclosure is not None and not _inside(parts, enclosure):
                continue
            if room is not None and any(p.half[1] - p.centre[1] > -room.lo[1] - 0.05 for p in parts):
                continue  # taller than the hall
            if site.try_place(parts):
                add(parts)
                break
    if layout_name == "hall":  # colonnades along the hall, floor to ceiling
        x0, x1, z0, z1 = enclosure
        gap, r = rng.uniform(2.5, 5.0), rng.uniform(0.2, 0.5)
        pm = _pick(rng, look["object"] + look["wall"])
        for xs in (x0 + rng.uniform(0.8, 2.0), x1 - rng.uniform(0.8, 2.0)):
            z = z0 + rng.uniform(0.5, gap)
            while z < z1 - 0.5:
                p = _Part(CYLINDER, (xs, room.lo[1] / 2, z), (r, -room.lo[1] / 2, r), 0.0, "object")
                if site.try_place([p]):
                    pb.add(
                        CYLINDER,
                        p.centre,
                        p.half,
                        0.0,
                        material=mt(pm),
                        uv_offset=tuple(rng.uniform(0, 4, 2)),
                    )
                z += gap
    n_patch = int(rng.integers(0, 4)) if room is None else 0
    for k in range(n_patch):
        a = heading + rng.uniform(-0.8, 0.8)
        r = rng.uniform(1.0, 20.0) if enclosure is None else rng.uniform(1.0, 10.0)
        p = _patch(
            rng, r * np.sin(a), r * np.cos(a), float(rng.uniform(*style.scale)), rng.uniform(-np.pi, np.pi), k
        )
        add([p])
    if room is None and enclosure is None:
        _backdrop(rng, pb, mt, look, heading, layout_name, float(np.hypot(*path.T).max()))

    static = pb.build()
    cruise = _choose_speed(spec, fx_rel, static, ground is not None, room, plan, height, style, rng)
    poses = plan.poses(cruise, height)

    motion: dict[int, Motion] = {}
    if spec.moving_cars and rng.uniform() < 0.3:
        motion = _moving_object(rng, pb, mt, look, site, poses, cruise, enclosure, style, add)
    prims = pb.build()
    scene = Scene(
        spec.name,
        f"{layout_name}/{light}",
        prims,
        mt.items,
        poses,
        lighting,
        SENSORS[spec.name],
        sensor_state(SENSORS[spec.name], frames, rng),
        ground=ground,
        room=room,
        room_materials=room_faces,
        motion=motion,
        fx_rel=fx_rel,
    )
    if room is not None:
        scene.shadows = [
            shadow_polygons(prims, light=np.asarray(li.position), penumbra=0.2, only=~prims.moving)
            for li in lighting.lights
        ]
    elif lighting.shadows:
        scene.shadows = [
            shadow_polygons(prims, sun=np.asarray(lighting.sun), penumbra=0.015, only=~prims.moving)
        ]
    return scene


def _inside(parts: list[_Part], box) -> bool:
    x0, x1, z0, z1 = box
    for p in parts:
        a0, a1, b0, b1 = _footprint(p)
        if a0 < x0 + 0.1 or a1 > x1 - 0.1 or b0 < z0 + 0.1 or b1 > z1 - 0.1:
            return False
    return True


def _backdrop(rng, pb, mt, look, heading, layout_name, reach: float) -> None:
    """Hills (big sunk spheres, their foot 80-250 m away) and / or a distant hedge or wall line (25-60 m, and
    at least 8 m beyond the farthest point the camera can reach, ``reach`` m from the start)."""
    if rng.uniform() < (0.6 if layout_name == "field" else 0.35):
        hill = _pick(rng, look["hill"])
        for _ in range(int(rng.integers(1, 5))):
            R = rng.uniform(40, 160)
            a = heading + rng.uniform(-1.3, 1.3)
            d = rng.uniform(80, 250) + R  # the visible cap (radius < R) starts >= 80 m away
            pb.sphere(
                (d * np.sin(a), R * rng.uniform(0.55, 0.85), d * np.cos(a)),
                R,
                material=mt(hill),
                tint=tuple(np.clip(rng.normal(1, 0.08, 3), 0.8, 1.2)),
                casts_shadow=False,
                yaw=float(rng.uniform(0, 6)),
            )
    if rng.uniform() < 0.35:
        m = _pick(rng, look["leaves"] + look["wall"])
        d, h = max(25.0, reach + 8.0) + rng.uniform(0, 35), rng.uniform(2.0, 6.0)
        seg = rng.uniform(6, 12)
        a = heading - 1.1
        while a < heading + 1.1:
            pb.box(
                (d * np.sin(a), -h / 2, d * np.cos(a)),
                (seg / 2 + 0.3, h / 2 * rng.uniform(0.8, 1.0), 0.6),
                float(a + np.pi / 2),
                material=mt(m),
                uv_offset=tuple(rng.uniform(0, 4, 2)),
            )
            a += seg / d


def _probe_median(spec, fx_rel, prims, ground, room, P) -> float:
    """Median z-depth (m) of the surfaces seen from pose ``P`` on a 12 x 40 ray grid (sky left out)."""
    rays = Rays(spec.K(12, 40, fx_rel), 12, 40)
    t, _, _ = cast(rays, P[:3, :3], P[:3, 3], prims, ground=ground, room=room)
    hit = t[np.isfinite(t) & (t < spec.eval_max_depth)]
    return float(np.median(hit)) if hit.size else spec.eval_max_depth


def _choose_speed(spec, fx_rel, prims, ground, room, plan, height, style, rng) -> float:
    """Cruise speed = ratio x the median depth seen along the walk (two passes: from the start pose, then
    from the start, middle and end of that walk), clipped to the layout's range."""
    ratio = float(rng.uniform(*RATIO))
    v_lo, v_hi = style.speed
    P0 = plan.poses(v_lo, height)[0]  # the start pose does not depend on the speed
    cruise = float(np.clip(ratio * _probe_median(spec, fx_rel, prims, ground, room, P0), v_lo, v_hi))
    poses = plan.poses(cruise, height)
    T = len(poses)
    med = np.mean([_probe_median(spec, fx_rel, prims, ground, room, poses[i]) for i in (0, T // 2, T - 1)])
    return float(np.clip(ratio * med, v_lo, v_hi))


def _moving_object(rng, pb, mt, look, site, poses, cruise, enclosure, style, add) -> dict[int, Motion]:
    """One object moving independently (a sliding block, a spinning ball or drum) across the view, never
    near the camera nor through a static object."""
    T = len(poses)
    cams = poses[:, [0, 2], 3]
    t = np.arange(T)
    s = float(rng.uniform(*style.scale))
    for _try in range(10):
        kind = _pick(rng, ("ball", "block", "drum"))
        if kind == "ball":
            r = rng.uniform(0.2, 0.8) * s
            half, shape = (r, r, r), SPHERE
        elif kind == "block":
            half, shape = (
                (rng.uniform(0.2, 0.6) * s, rng.uniform(0.2, 0.6) * s, rng.uniform(0.3, 1.0) * s),
                BOX,
            )
        else:
            r = rng.uniform(0.2, 0.5) * s
            half, shape = (r, rng.uniform(0.3, 0.8) * s, r), CYLINDER
        c = cams[min(int(rng.uniform(0.3, 1.0) * T), T - 1)]
        fwd = poses[min(int(rng.uniform(0.3, 1.0) * T), T - 1)][:3, 2]
        dist = rng.uniform(3.0, 12.0) * max(s, 0.4)
        p_mid = c + dist * np.array([fwd[0], fwd[2]]) / max(np.hypot(fwd[0], fwd[2]), 1e-6)
        a = rng.uniform(0, 2 * np.pi)
        v = rng.uniform(0.3, 1.5) * max(cruise, 0.1)
        xz = p_mid + np.outer(t - rng.uniform(0, T - 1), v * np.array([np.cos(a), np.sin(a)]))
        reach = max(half[0], half[2]) * 1.5
        if np.hypot(*(xz - cams).T).min() < reach + style.clearance + 0.5:
            continue
        if enclosure is not None:
            x0, x1, z0, z1 = enclosure
            if (xz[:, 0] - reach < x0).any() or (xz[:, 0] + reach > x1).any():
                continue
            if (xz[:, 1] - reach < z0).any() or (xz[:, 1] + reach > z1).any():
                continue
        hit = False
        for b in site.boxes:
            if (
                (xz[:, 0] + reach > b[0])
                & (xz[:, 0] - reach < b[1])
                & (xz[:, 1] + reach > b[2])
                & (xz[:, 1] - reach < b[3])
            ).any():
                hit = True
                break
        if hit:
            continue
        yaw0 = float(rng.uniform(-np.pi, np.pi))
        spin = 0.0 if kind == "block" else float(rng.uniform(-0.15, 0.15))  # rad / frame
        yaws = yaw0 + spin * t
        y = -half[1]
        i = add(
            [_Part(shape, (float(xz[0, 0]), y, float(xz[0, 1])), half, float(yaws[0]), "object")], moving=True
        )[0]
        return {i: Motion(np.stack([xz[:, 0], np.full(T, y), xz[:, 1]], -1), np.asarray(yaws, np.float64))}
    return {}
