"""Lighting: sun and sky (outdoor weathers), point lights (indoor), ground shadows, sky colour and fog.

Everything here is Lambertian and a function of the surface point (and of the fixed lights), so the shaded
colour of a static point is the same in every frame; only fog depends on the camera distance (as in real
haze). Hard shadows are cast on the ground / floor only: each caster's shadow is the convex hull of its
bounding points projected along the light, precomputed once per sequence, and its edge is box-filtered with
the pixel footprint plus a penumbra that grows with the caster's height.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from data_synth.raycast import BOX, CYLINDER, SPHERE, Prims, yaw_matrix
from data_synth.textures import Material, lookup

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class PointLight:
    position: Vec
    colour: Vec
    radius: float = 2.5  # falloff 1 / (1 + (r / radius)^2)


@dataclass(frozen=True)
class Lighting:
    """Scene lighting; ``sun`` points *towards* the sun (y < 0 is up)."""

    weather: str
    sun: Vec = (0.0, -1.0, 0.0)
    sun_colour: Vec = (0.0, 0.0, 0.0)
    sky_ambient: Vec = (0.5, 0.5, 0.5)
    ground_ambient: Vec = (0.2, 0.2, 0.2)
    zenith: Vec = (0.3, 0.45, 0.8)
    horizon: Vec = (0.7, 0.78, 0.9)
    fog_distance: float = np.inf
    clouds: float = 0.0
    desaturate: float = 0.0
    wet: float = 0.0  # darkens the ground (rain)
    exposure: float = 1.0
    lights: tuple[PointLight, ...] = ()
    shadows: bool = True


def _dir(azimuth: float, elevation: float) -> Vec:
    ce = np.cos(elevation)
    return (float(ce * np.sin(azimuth)), float(-np.sin(elevation)), float(ce * np.cos(azimuth)))


def outdoor_lighting(weather: str, rng: np.random.Generator) -> Lighting:
    """Sun / sky / fog parameters of one sequence for ``weather`` (clear, overcast, fog, rain, sunset)."""
    az = rng.uniform(-np.pi, np.pi)
    if weather == "clear":
        return Lighting(
            weather,
            _dir(az, np.radians(rng.uniform(25, 55))),
            (2.0, 1.9, 1.7),
            (0.45, 0.55, 0.75),
            (0.3, 0.27, 0.22),
            (0.22, 0.42, 0.85),
            (0.68, 0.78, 0.92),
            rng.uniform(250, 400),
            0.35,
            exposure=1.0,
        )
    if weather == "overcast":
        return Lighting(
            weather,
            _dir(az, 1.2),
            (0.25, 0.25, 0.25),
            (1.2, 1.22, 1.25),
            (0.45, 0.45, 0.45),
            (0.55, 0.57, 0.6),
            (0.75, 0.77, 0.8),
            rng.uniform(150, 250),
            0.6,
            0.25,
            exposure=0.95,
            shadows=False,
        )
    if weather == "fog":
        return Lighting(
            weather,
            _dir(az, 0.9),
            (0.35, 0.35, 0.33),
            (1.05, 1.07, 1.1),
            (0.45, 0.45, 0.45),
            (0.72, 0.74, 0.76),
            (0.78, 0.79, 0.8),
            rng.uniform(35, 55),
            0.0,
            0.35,
            exposure=1.1,
            shadows=False,
        )
    if weather == "rain":
        return Lighting(
            weather,
            _dir(az, 1.0),
            (0.1, 0.1, 0.1),
            (0.8, 0.83, 0.88),
            (0.3, 0.3, 0.32),
            (0.4, 0.42, 0.46),
            (0.55, 0.57, 0.6),
            rng.uniform(90, 130),
            0.8,
            0.45,
            wet=0.35,
            exposure=0.7,
            shadows=False,
        )
    if weather == "sunset":
        return Lighting(
            weather,
            _dir(az, np.radians(rng.uniform(5, 12))),
            (2.4, 1.45, 0.7),
            (0.35, 0.33, 0.45),
            (0.3, 0.2, 0.15),
            (0.25, 0.28, 0.5),
            (0.95, 0.6, 0.38),
            rng.uniform(180, 260),
            0.4,
            exposure=0.65,
        )
    raise ValueError(f"unknown weather {weather!r}")


def indoor_lighting(
    mood: str, rng: np.random.Generator, room_lo: np.ndarray, room_hi: np.ndarray
) -> Lighting:
    """1-3 ceiling lights with falloff plus ambient; ``mood``: warm, cool or dim."""
    colour = {"warm": (1.0, 0.82, 0.6), "cool": (0.85, 0.92, 1.0), "dim": (1.0, 0.75, 0.5)}[mood]
    gain = {"warm": 2.2, "cool": 2.4, "dim": 1.4}[mood]
    n = int(rng.integers(1, 4))
    lights = []
    for _ in range(n):
        x = rng.uniform(room_lo[0] + 0.8, room_hi[0] - 0.8)
        z = rng.uniform(room_lo[2] + 0.8, room_hi[2] - 0.8)
        lights.append(
            PointLight(
                (x, float(room_lo[1]) + 0.15, z),
                tuple(gain / np.sqrt(n) * c for c in colour),
                rng.uniform(2.0, 3.5),
            )
        )
    amb = {"warm": 0.35, "cool": 0.4, "dim": 0.22}[mood]
    return Lighting(
        mood,
        sky_ambient=(amb,) * 3,
        ground_ambient=(amb * 0.8,) * 3,
        lights=tuple(lights),
        exposure={"warm": 1.0, "cool": 1.1, "dim": 0.6}[mood],
        shadows=True,
    )


def irradiance(n: np.ndarray, p: np.ndarray, L: Lighting, sun_vis: np.ndarray, light_vis: list) -> np.ndarray:
    """Incident light ``(M, 3)`` at points ``p`` with normals ``n`` (Lambertian)."""
    up = np.clip(0.5 - 0.5 * n[:, 1], 0, 1)[:, None]  # 1 facing up (-y), 0 facing down
    E = (
        np.asarray(L.ground_ambient, np.float32)
        + (np.asarray(L.sky_ambient, np.float32) - np.asarray(L.ground_ambient, np.float32)) * up
    )
    if any(L.sun_colour):
        cos = np.clip(n @ np.asarray(L.sun, np.float32), 0, None) * sun_vis
        E = E + cos[:, None] * np.asarray(L.sun_colour, np.float32)
    for light, vis in zip(L.lights, light_vis):
        v = np.asarray(light.position, np.float32) - p
        r = np.linalg.norm(v, axis=-1)
        cos = np.clip((n * v).sum(-1) / np.maximum(r, 1e-6), 0, None)
        fall = 1.0 / (1.0 + (r / light.radius) ** 2)
        E = E + (cos * fall * vis)[:, None] * np.asarray(light.colour, np.float32)
    return E


CLOUDS = Material("clouds", 2000.0, ((1.0, 1.0, 1.0), (0.0, 0.0, 0.0)), macro=0.0, seed=3)


def sky(d: np.ndarray, L: Lighting, pixel_angle: float) -> np.ndarray:
    """Sky radiance ``(M, 3)`` for unit world directions ``d`` (a function of direction only: at infinity)."""
    elev = np.clip(-d[:, 1], 0, 1)
    t = (elev**0.5)[:, None]
    c = np.asarray(L.horizon, np.float32) * (1 - t) + np.asarray(L.zenith, np.float32) * t
    if L.clouds > 0:
        k = 1.0 / (elev + 0.06)
        u, v = d[:, 0] * k * 600, d[:, 2] * k * 600
        h = 600 * pixel_angle * k * k + 20.0
        cl = lookup(CLOUDS, u, v, h, h)[:, :1]
        cl = np.clip((cl - 0.45) * 2.5, 0, 1) * L.clouds * np.clip(elev * 6, 0, 1)[:, None]
        cloud_col = np.asarray(L.horizon, np.float32) * 1.1 + 0.1
        c = c * (1 - cl) + cloud_col * cl
    if any(L.sun_colour):
        cosg = np.clip(d @ np.asarray(L.sun, np.float32), -1, 1)
        glow = 0.25 * np.exp((cosg - 1) * 12.0) + 2.0 * np.exp((cosg - 1) * 600.0)
        c = c + glow[:, None] * np.asarray(L.sun_colour, np.float32) / 2.5
    return c


def apply_fog(rgb: np.ndarray, dist: np.ndarray, fog_rgb: np.ndarray, fog_distance: float) -> np.ndarray:
    """Exponential haze towards the sky colour of each ray: ``c exp(-r/f) + sky (1 - exp(-r/f))``."""
    if not np.isfinite(fog_distance):
        return rgb
    a = np.exp(-dist / fog_distance)[:, None].astype(np.float32)
    return rgb * a + fog_rgb * (1 - a)


# --------------------------------------------------------------------------------------------------- shadows


@dataclass
class ShadowPolys:
    """Convex ground shadows: per polygon its vertices ``(V, 2)`` in (x, z) (counter-clockwise), edge vectors
    and lengths; ``bounds`` ``(n, 4)`` = (xmin, xmax, zmin, zmax); ``penumbra`` ``(n,)`` metres."""

    verts: list = field(default_factory=list)
    edges: list = field(default_factory=list)
    lengths: list = field(default_factory=list)
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    penumbra: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.verts)


def _hull(pts: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise in (x, z)) of ``(N, 2)`` points, monotone chain."""
    # plain Python floats: the same float64 arithmetic as numpy's, without its per-call overhead on 2-vectors
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))].tolist()

    def half(points):
        out = []
        for qx, qz in points:
            while len(out) >= 2:
                (ax, az), (bx, bz) = out[-2], out[-1]
                if (bx - ax) * (qz - az) - (bz - az) * (qx - ax) > 1e-12:
                    break
                out.pop()
            out.append((qx, qz))
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


_CORNERS = np.array([[(j >> 0) & 1, (j >> 1) & 1, (j >> 2) & 1] for j in range(8)]) * 2 - 1
_RING = np.linspace(0, 2 * np.pi, 12, endpoint=False)


def _caster_points(prims: Prims, i: int, toward: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Points on caster ``i`` whose projections bound its shadow: box corners, cylinder rings, sphere
    silhouette. ``rot``: its ``yaw_matrix``."""
    k, c, h = int(prims.kind[i]), prims.centre[i], prims.half[i]
    if k == BOX:
        return (_CORNERS * h) @ rot.T + c
    a = _RING
    if k == CYLINDER:
        ring = np.stack([np.cos(a) * h[0], np.zeros_like(a), np.sin(a) * h[0]], -1)
        return np.concatenate([ring + c + [0, -h[1], 0], ring + c + [0, h[1], 0]])
    assert k == SPHERE
    t = toward / np.linalg.norm(toward)
    e1 = np.cross(t, [1.0, 0, 0])
    if np.linalg.norm(e1) < 1e-3:
        e1 = np.cross(t, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(t, e1)
    return c + h[0] * (np.cos(a)[:, None] * e1 + np.sin(a)[:, None] * e2)


def shadow_polygons(
    prims: Prims,
    sun: np.ndarray | None = None,
    light: np.ndarray | None = None,
    penumbra: float = 0.02,
    only: np.ndarray | None = None,
) -> ShadowPolys:
    """Ground shadows of the casters (``prims.casts_shadow``, optionally ``& only``) for a directional ``sun``
    (towards the sun) or a point ``light`` position. Penumbra width = ``penumbra`` x caster height."""
    out = ShadowPolys()
    bounds, pens = [], []
    sel = prims.casts_shadow if only is None else prims.casts_shadow & only
    rot = yaw_matrix(prims.yaw)  # all at once: a scalar call costs as much as ~100 primitives
    for i in np.flatnonzero(sel):
        if light is None:
            q = _caster_points(prims, i, sun, rot[i])
            lam = q[:, 1] / sun[1]
            g = q - lam[:, None] * sun
        else:
            q = _caster_points(prims, i, prims.centre[i] - light, rot[i])
            if (q[:, 1] <= light[1] + 0.05).any():
                continue  # caster reaches above the light: no floor shadow
            lam = -light[1] / (q[:, 1] - light[1])
            g = light + lam[:, None] * (q - light)
        g2 = g[:, [0, 2]]
        if not np.isfinite(g2).all():
            continue
        hull = _hull(g2)
        if len(hull) < 3:
            continue
        out.verts.append(hull)
        e = np.roll(hull, -1, axis=0) - hull
        out.edges.append(e)
        out.lengths.append(np.maximum(np.linalg.norm(e, axis=1), 1e-9))
        bounds.append([hull[:, 0].min(), hull[:, 0].max(), hull[:, 1].min(), hull[:, 1].max()])
        pens.append(penumbra * max(-float(q[:, 1].min()), 0.1))
    out.bounds = np.array(bounds).reshape(-1, 4)
    out.penumbra = np.array(pens)
    return out


def ground_shadow(xz: np.ndarray, width: np.ndarray, polys: ShadowPolys) -> np.ndarray:
    """Shadow coverage in [0, 1] of ground points ``xz`` ``(M, 2)`` whose footprint is ``width`` metres."""
    cover = np.zeros(len(xz), np.float32)
    if not len(polys) or not len(xz):
        return cover
    pad_all = polys.penumbra + 2.0 * float(width.max())
    lo, hi = xz.min(0), xz.max(0)
    b = polys.bounds
    hit = (b[:, 0] - pad_all < hi[0]) & (b[:, 1] + pad_all > lo[0]) & (b[:, 2] - pad_all < hi[1])
    hit &= b[:, 3] + pad_all > lo[1]
    cand = np.flatnonzero(hit)
    if not len(cand):
        return cover
    order = np.argsort(xz[:, 1], kind="stable")
    zs = xz[order, 1]
    starts = np.searchsorted(zs, b[cand, 2] - pad_all[cand])
    ends = np.searchsorted(zs, b[cand, 3] + pad_all[cand])
    for k, a, e in zip(cand, starts, ends):
        if e <= a:
            continue
        x0, x1 = b[k, 0] - pad_all[k], b[k, 1] + pad_all[k]
        idx = order[a:e]
        q = xz[idx]
        m = (q[:, 0] > x0) & (q[:, 0] < x1)
        if not m.any():
            continue
        idx, q = idx[m], q[m]
        verts, ed = polys.verts[k], polys.edges[k]
        # signed distance to each edge line, positive inside (CCW polygon); the min is the inside distance
        wx, wz = q[:, 0:1] - verts[:, 0], q[:, 1:2] - verts[:, 1]  # (m, V)
        inside = ((ed[:, 0] * wz - ed[:, 1] * wx) / polys.lengths[k]).min(axis=1)
        w = polys.penumbra[k] + width[idx]
        cover[idx] = np.maximum(cover[idx], np.clip(0.5 + inside / np.maximum(w, 1e-4), 0, 1))
    return cover
