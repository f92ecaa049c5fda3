"""Vectorised ray casting of analytic primitives for a pinhole camera.

World frame: x right, y *down*, z forward (the camera convention of ``docs/conventions.md``), ground plane
``y = 0``, so a camera 1.6 m above the ground sits at ``y = -1.6``. Rays of pixel ``p`` are
``d = R K^-1 p`` with ``K^-1 p`` having camera z = 1, hence the ray parameter ``t`` of a hit *is* its z-depth
(not the ray length).

Primitives: boxes (yawed about the vertical axis), vertical cylinders, spheres, plus three special surfaces:
the ground plane, a room (the inside of an axis-aligned box) and a camera-attached bonnet. Each primitive is
culled by the projection of its bounding box (clipped at the near plane) and tested only on the rays of that
window, nearest first, skipping windows that are already covered by nearer hits.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from minidepthcl.reference.camera import pixel_grid

#: Depth (m) stored for rays that hit nothing within it ("sky"): beyond every evaluation range (<= 200 m).
SKY_DEPTH = 1000.0

# pid codes of special surfaces; primitives have pid >= 0 (their index)
PID_SKY, PID_GROUND, PID_ROOM, PID_BONNET = -1, -2, -3, -4
BOX, CYLINDER, SPHERE = 0, 1, 2

_SIGNS = np.array([[(i >> 0) & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], np.float64) * 2 - 1
_EDGES = np.array([(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1])


def yaw_matrix(yaw: np.ndarray | float) -> np.ndarray:
    """Rotation(s) about the (down-pointing) y axis; positive yaw turns +z towards +x. ``(..., 3, 3)``."""
    yaw = np.asarray(yaw, np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


@dataclass
class Prims:
    """A set of primitives (arrays over P).

    ``half``: box half extents in its local axes; cylinder ``(r, half height, r)``; sphere ``(r, r, r)``.
    ``centre``: box / cylinder / sphere centre in world coordinates. ``yaw``: rotation about y (the texture
    frame of cylinders and spheres too). ``material``: index into the scene's material table.
    """

    kind: np.ndarray
    centre: np.ndarray
    half: np.ndarray
    yaw: np.ndarray
    material: np.ndarray
    tint: np.ndarray
    uv_offset: np.ndarray
    moving: np.ndarray
    casts_shadow: np.ndarray

    def __len__(self) -> int:
        return len(self.kind)

    def moved(self, centre: np.ndarray, yaw: np.ndarray) -> Prims:
        return replace(self, centre=centre, yaw=yaw)


class PrimBuilder:
    """Accumulates primitives; ``build()`` returns :class:`Prims`."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def add(
        self,
        kind: int,
        centre,
        half,
        yaw: float,
        material: int,
        tint=(1.0, 1.0, 1.0),
        uv_offset=(0.0, 0.0),
        moving: bool = False,
        casts_shadow: bool = True,
    ) -> int:
        self.rows.append((kind, centre, half, yaw, material, tint, uv_offset, moving, casts_shadow))
        return len(self.rows) - 1

    def box(self, centre, half, yaw=0.0, **kw) -> int:
        return self.add(BOX, centre, half, yaw, **kw)

    def cylinder(self, x: float, z: float, radius: float, y_top: float, y_bottom: float = 0.0, **kw) -> int:
        hh = (y_bottom - y_top) / 2
        return self.add(CYLINDER, (x, y_top + hh, z), (radius, hh, radius), kw.pop("yaw", 0.0), **kw)

    def sphere(self, centre, radius: float, **kw) -> int:
        return self.add(SPHERE, centre, (radius,) * 3, kw.pop("yaw", 0.0), **kw)

    def build(self) -> Prims:
        if not self.rows:
            e = np.zeros((0, 3))
            return Prims(
                np.zeros(0, np.int8),
                e,
                e,
                np.zeros(0),
                np.zeros(0, np.int32),
                e.astype(np.float32),
                np.zeros((0, 2), np.float32),
                np.zeros(0, bool),
                np.zeros(0, bool),
            )
        cols = list(zip(*self.rows))
        return Prims(
            kind=np.array(cols[0], np.int8),
            centre=np.array(cols[1], np.float64).reshape(-1, 3),
            half=np.array(cols[2], np.float64).reshape(-1, 3),
            yaw=np.array(cols[3], np.float64),
            material=np.array(cols[4], np.int32),
            tint=np.array(cols[5], np.float32).reshape(-1, 3),
            uv_offset=np.array(cols[6], np.float32).reshape(-1, 2),
            moving=np.array(cols[7], bool),
            casts_shadow=np.array(cols[8], bool),
        )


@dataclass(frozen=True)
class Room:
    """Inside of the axis-aligned box ``[lo, hi]`` (floor at ``hi[1] = 0``, ceiling at ``lo[1] < 0``)."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]


@dataclass(frozen=True)
class Bonnet:
    """Ego-vehicle bonnet, fixed in *camera* coordinates: the plane ``y = y0 + slope (z - z0)`` for
    ``z <= z_front - curve x^2`` and ``|x| <= half_width`` (a rounded front edge)."""

    y0: float = 0.75
    z0: float = 1.5
    slope: float = 0.12
    z_front: float = 2.6
    curve: float = 0.45
    half_width: float = 1.0


@dataclass
class Rays:
    """Camera rays of an image grid: ``d_cam`` ``(H, W, 3)`` float32 with z = 1 (so t = z-depth)."""

    K: np.ndarray
    height: int
    width: int
    d_cam: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        g = pixel_grid(self.height, self.width).reshape(3, -1)
        d = (np.linalg.inv(self.K) @ g).T.reshape(self.height, self.width, 3)
        d[..., 2] = 1.0
        self.d_cam = d.astype(np.float32)


def screen_bboxes(
    prims: Prims,
    R: np.ndarray,
    origin: np.ndarray,
    K: np.ndarray,
    height: int,
    width: int,
    near: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """Pixel windows covering each primitive's bounding box, clipped at the near plane.

    Returns ``(win, zmin)``: ``win`` ``(P, 4)`` int rows/cols ``[r0, r1, c0, c1]`` (inclusive; ``r0 > r1``
    when culled) and ``zmin`` ``(P,)`` the smallest camera z of the visible part (inf when culled).
    """
    P = len(prims)
    local = _SIGNS[None] * prims.half[:, None, :]  # (P, 8, 3)
    world = np.einsum("pij,pkj->pki", yaw_matrix(prims.yaw), local) + prims.centre[:, None, :]
    cam = (world - origin) @ R  # R^T (w - o), row form
    a, b = cam[:, _EDGES[:, 0]], cam[:, _EDGES[:, 1]]  # (P, 12, 3)
    za, zb = a[..., 2:], b[..., 2:]
    cross = (za - near) * (zb - near) < 0
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(cross, (near - za) / np.where(cross, zb - za, 1.0), 0.0)
    clip = a + s * (b - a)
    pts = np.concatenate([cam, clip], axis=1)
    ok = np.concatenate([cam[..., 2] >= near, cross[..., 0]], axis=1)
    z = np.where(ok, pts[..., 2], 1.0)
    u = (K[0, 0] * pts[..., 0] + K[0, 1] * pts[..., 1]) / z + K[0, 2]
    v = K[1, 1] * pts[..., 1] / z + K[1, 2]
    inf = np.inf
    umin, umax = np.where(ok, u, inf).min(1), np.where(ok, u, -inf).max(1)
    vmin, vmax = np.where(ok, v, inf).min(1), np.where(ok, v, -inf).max(1)
    zmin = np.where(ok, pts[..., 2], inf).min(1)
    any_ok = ok.any(1)
    win = np.zeros((P, 4), np.int64)
    with np.errstate(invalid="ignore"):
        win[:, 0] = np.clip(np.floor(np.nan_to_num(vmin, posinf=height, neginf=-1)) - 1, 0, height)
        win[:, 1] = np.clip(np.ceil(np.nan_to_num(vmax, posinf=height, neginf=-1)) + 1, -1, height - 1)
        win[:, 2] = np.clip(np.floor(np.nan_to_num(umin, posinf=width, neginf=-1)) - 1, 0, width)
        win[:, 3] = np.clip(np.ceil(np.nan_to_num(umax, posinf=width, neginf=-1)) + 1, -1, width - 1)
    culled = ~any_ok | (win[:, 0] > win[:, 1]) | (win[:, 2] > win[:, 3])
    win[culled] = (1, 0, 1, 0)
    zmin[culled] = inf
    return win, zmin


# Hit tests in a primitive's local frame: o = (ox, oy, oz) is the local ray origin and half the half extents,
# each a scalar or one value per ray; dx, dy, dz are the local direction components (1D float32). They return
# the entry z-depth (inf = miss). Per-axis 1D arithmetic: numpy reductions over a length-3 axis are slow.


def _hit_box(o, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, half) -> np.ndarray:
    tn = tf = None
    # a local direction component can round to exactly 0 (world components are kept off 0, rotated ones not):
    # 1 / 0 = inf is the right slab bound for a ray parallel to the slab, so only the warning is silenced
    with np.errstate(divide="ignore", invalid="ignore"):
        for oa, da, h in zip(o, (dx, dy, dz), half):
            inv = 1.0 / da
            t1 = np.asarray(-h - oa, np.float32) * inv
            t2 = np.asarray(h - oa, np.float32) * inv
            lo, hi = np.minimum(t1, t2), np.maximum(t1, t2)
            tn, tf = (lo, hi) if tn is None else (np.maximum(tn, lo), np.minimum(tf, hi))
    return np.where((tn <= tf) & (tn > 0), tn, np.float32(np.inf))


def _hit_cylinder(o, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, half) -> np.ndarray:
    r, hh = np.asarray(half[0], np.float32), np.asarray(half[1], np.float32)
    ox, oy, oz = (np.asarray(x, np.float32) for x in o)
    a = dx * dx + dz * dz
    b = dx * ox + dz * oz
    c = ox * ox + oz * oz - r * r
    disc = b * b - a * c
    with np.errstate(invalid="ignore"):
        ts = (-b - np.sqrt(disc)) / a
    y = oy + ts * dy
    t = np.where((disc >= 0) & (ts > 0) & (np.abs(y) <= hh), ts, np.float32(np.inf))
    cap = np.abs(oy) > hh  # the top (or bottom) cap faces the camera
    if cap.any():
        tc = (np.where(oy < 0, -hh, hh) - oy) / dy
        xc, zc = ox + tc * dx, oz + tc * dz
        t = np.where(cap & (tc > 0) & (xc * xc + zc * zc <= r * r) & (tc < t), tc, t)
    return t


def _hit_sphere(o, dx: np.ndarray, dy: np.ndarray, dz: np.ndarray, half) -> np.ndarray:
    ox, oy, oz = (np.asarray(x, np.float32) for x in o)
    a = dx * dx + dy * dy + dz * dz
    b = dx * ox + dy * oy + dz * oz
    c = ox * ox + oy * oy + oz * oz - np.asarray(half[0], np.float32) ** 2
    disc = b * b - a * c
    with np.errstate(invalid="ignore"):
        t = (-b - np.sqrt(disc)) / a
    return np.where((disc >= 0) & (t > 0), t, np.float32(np.inf))


_HIT = {BOX: _hit_box, CYLINDER: _hit_cylinder, SPHERE: _hit_sphere}

#: Primitives whose screen window has at most this many rays are intersected together in one vectorised pass
#: (per-primitive numpy call overhead dominates for small, far objects).
SMALL_WINDOW = 192


def _cast_small(idx, win, t, pid, dplanes, origin, prims, cos, sin) -> None:
    """Intersect primitives ``idx`` with the rays of their windows, all (primitive, ray) pairs at once, and
    merge into the z-buffer ``t`` / ``pid`` in place. Ties go to the surface already there, then to the lowest
    primitive index, so the result does not depend on processing order."""
    W = t.shape[1]
    w = win[idx]
    wh, ww = w[:, 1] - w[:, 0] + 1, w[:, 3] - w[:, 2] + 1
    cnt = wh * ww
    pr = np.repeat(idx, cnt)
    k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    wr = np.repeat(ww, cnt)
    pix = (np.repeat(w[:, 0], cnt) + k // wr) * W + np.repeat(w[:, 2], cnt) + k % wr
    cyl = prims.kind[pr] == CYLINDER
    c64, s64 = np.where(cyl, 1.0, cos[pr]), np.where(cyl, 0.0, sin[pr])
    o = origin - prims.centre[pr]  # (n, 3), float64 like the single-primitive path
    ox, oy, oz = c64 * o[:, 0] - s64 * o[:, 2], o[:, 1], s64 * o[:, 0] + c64 * o[:, 2]
    c, s = c64.astype(np.float32), s64.astype(np.float32)
    dx, dy, dz = (dplanes[a].ravel()[pix] for a in range(3))
    dx, dz = c * dx - s * dz, s * dx + c * dz
    th = np.full(len(pix), np.inf, np.float32)
    half = prims.half[pr].astype(np.float32)
    kinds = prims.kind[pr]
    for kind, hit in _HIT.items():
        m = np.flatnonzero(kinds == kind)
        if len(m):
            th[m] = hit((ox[m], oy[m], oz[m]), dx[m], dy[m], dz[m], half[m].T)
    tf, pf = t.ravel(), pid.ravel()
    keep = np.flatnonzero(th < tf[pix])
    if not len(keep):
        return
    pix, th, pr = pix[keep], th[keep], pr[keep]
    order = np.lexsort((pr, th, pix))
    pix, th, pr = pix[order], th[order], pr[order]
    first = np.concatenate([[True], pix[1:] != pix[:-1]])
    tf[pix[first]], pf[pix[first]] = th[first], pr[first]


def cast(
    rays: Rays,
    R: np.ndarray,
    origin: np.ndarray,
    prims: Prims,
    ground: bool = True,
    room: Room | None = None,
    bonnet: Bonnet | None = None,
    t_max: float = SKY_DEPTH,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nearest hit per ray.

    Args:
        rays: the image grid's camera rays.
        R: ``(3, 3)`` camera-to-world rotation; origin: ``(3,)`` camera centre in the world.
        prims: primitives (already moved to this frame).
        ground, room, bonnet: special surfaces.
        t_max: hits beyond this z-depth count as misses.

    Returns:
        ``(t, pid, d)``: ``(H, W)`` float32 z-depth (inf = miss), ``(H, W)`` int32 pid (see ``PID_*``; >= 0
        is a primitive index) and ``(H, W, 3)`` float32 world ray directions.
    """
    H, W = rays.height, rays.width
    d = rays.d_cam @ R.T.astype(np.float32)
    d = np.where(np.abs(d) < 1e-12, np.float32(1e-12), d)  # no exact zeros: slab tests divide by them
    t = np.full((H, W), np.inf, np.float32)
    pid = np.full((H, W), PID_SKY, np.int32)
    if ground:
        dy = d[..., 1]
        with np.errstate(divide="ignore"):
            tg = np.float32(-origin[1]) / dy
        hit = (dy > 0) & (tg < t_max)
        t[hit], pid[hit] = tg[hit], PID_GROUND
    if room is not None:
        lo = np.asarray(room.lo) - origin
        hi = np.asarray(room.hi) - origin
        tf = None
        for a in range(3):
            ta = np.maximum(np.float32(lo[a]) / d[..., a], np.float32(hi[a]) / d[..., a])
            tf = ta if tf is None else np.minimum(tf, ta)
        hit = tf < t
        t[hit], pid[hit] = tf[hit], PID_ROOM
    if bonnet is not None:
        b = bonnet
        dc = rays.d_cam
        denom = dc[..., 1] - np.float32(b.slope)
        with np.errstate(divide="ignore", invalid="ignore"):
            tb = np.float32(b.y0 - b.slope * b.z0) / denom
        x = tb * dc[..., 0]
        hit = (denom > 0) & (tb > 0.1) & (tb <= b.z_front - b.curve * x * x) & (np.abs(x) <= b.half_width)
        hit &= tb < t
        t[hit], pid[hit] = tb[hit], PID_BONNET
    if len(prims):
        win, zmin = screen_bboxes(prims, R, origin, rays.K, H, W)
        cos, sin = np.cos(prims.yaw), np.sin(prims.yaw)
        dplanes = np.ascontiguousarray(np.moveaxis(d, -1, 0))  # (3, H, W): contiguous components
        small = []
        for i in np.argsort(zmin, kind="stable"):
            if not zmin[i] < t_max:
                break
            r0, r1, c0, c1 = win[i]
            if (r1 - r0 + 1) * (c1 - c0 + 1) <= SMALL_WINDOW:
                small.append(i)  # many small (far) primitives: one vectorised pass, below
                continue
            tw = t[r0 : r1 + 1, c0 : c1 + 1]
            if tw.max() <= zmin[i]:
                continue  # window already covered by nearer surfaces
            # local frame: q = Ry^T (x - centre), i.e. q_x = c x - s z, q_z = s x + c z
            ci, si = cos[i], sin[i]
            o = origin - prims.centre[i]
            dx = dplanes[0, r0 : r1 + 1, c0 : c1 + 1].ravel()
            dy = dplanes[1, r0 : r1 + 1, c0 : c1 + 1].ravel()
            dz = dplanes[2, r0 : r1 + 1, c0 : c1 + 1].ravel()
            if prims.kind[i] != CYLINDER:  # cylinders are symmetric about their (vertical) axis
                c32, s32 = np.float32(ci), np.float32(si)
                o = np.array([ci * o[0] - si * o[2], o[1], si * o[0] + ci * o[2]])
                dx, dz = c32 * dx - s32 * dz, s32 * dx + c32 * dz
            th = _HIT[int(prims.kind[i])](o, dx, dy, dz, prims.half[i]).reshape(tw.shape)
            better = th < tw
            tw[better] = th[better]
            pid[r0 : r1 + 1, c0 : c1 + 1][better] = i
        if small:
            _cast_small(np.array(small), win, t, pid, dplanes, origin, prims, cos, sin)
    miss = ~(t < t_max)
    t[miss], pid[miss] = np.inf, PID_SKY
    return t, pid, d


@dataclass
class Surface:
    """Per-hit surface frame: normal ``n``, texture coordinates ``(u, v)`` in metres and their world axes."""

    n: np.ndarray  # (M, 3) unit normal, facing the camera side
    u: np.ndarray  # (M,)
    v: np.ndarray  # (M,)
    eu: np.ndarray  # (M, 3) world direction of increasing u
    ev: np.ndarray  # (M, 3)


def prim_surface(prims: Prims, pid: np.ndarray, p: np.ndarray) -> Surface:
    """Normals and texture frames of hits ``p`` ``(M, 3)`` on primitives ``pid`` ``(M,)``.

    Boxes and spheres use cube mapping in the local frame (u, v = the two coordinates other than the dominant
    normal axis; v is the vertical for side faces); cylinders use (arc length, height) on their side.
    """
    M = len(pid)
    cos = np.cos(prims.yaw).astype(np.float32)[pid]
    sin = np.sin(prims.yaw).astype(np.float32)[pid]
    r = (p - prims.centre[pid]).astype(np.float32)
    q = np.stack([cos * r[:, 0] - sin * r[:, 2], r[:, 1], sin * r[:, 0] + cos * r[:, 2]], -1)  # Ry^T (p - c)
    half = prims.half[pid].astype(np.float32)
    kind = prims.kind[pid]
    n_l = np.zeros((M, 3), np.float32)
    eu_l = np.zeros((M, 3), np.float32)
    ev_l = np.zeros((M, 3), np.float32)
    u = np.zeros(M, np.float32)
    v = np.zeros(M, np.float32)

    cube = kind != CYLINDER
    if cube.any():
        qc, hc = q[cube], half[cube]
        axis = np.abs(qc / hc).argmax(-1)
        nl = np.zeros_like(qc)
        nl[np.arange(len(qc)), axis] = np.sign(qc[np.arange(len(qc)), axis])
        sph = kind[cube] == SPHERE
        nl[sph] = qc[sph] / hc[sph, :1]
        ax0, ax1, ax2 = axis == 0, axis == 1, axis == 2
        uc = np.where(ax0, qc[:, 2], qc[:, 0])
        vc = np.where(ax1, qc[:, 2], qc[:, 1])
        euc = np.zeros_like(qc)
        evc = np.zeros_like(qc)
        euc[ax0, 2] = 1
        euc[~ax0, 0] = 1
        evc[ax1, 2] = 1
        evc[~ax1, 1] = 1
        del ax2
        n_l[cube], u[cube], v[cube], eu_l[cube], ev_l[cube] = nl, uc, vc, euc, evc
    cyl = ~cube
    if cyl.any():
        qc, hc = q[cyl], half[cyl]
        rad = np.sqrt(qc[:, 0] ** 2 + qc[:, 2] ** 2)
        side = np.abs(rad - hc[:, 0]) < np.abs(np.abs(qc[:, 1]) - hc[:, 1])
        phi = np.arctan2(qc[:, 0], qc[:, 2])
        nl = np.zeros_like(qc)
        safe = np.maximum(rad, 1e-6)
        nl[:, 0] = np.where(side, qc[:, 0] / safe, 0)
        nl[:, 2] = np.where(side, qc[:, 2] / safe, 0)
        nl[:, 1] = np.where(side, 0, np.sign(qc[:, 1]))
        euc = np.zeros_like(qc)
        euc[:, 0] = np.where(side, np.cos(phi), 1)
        euc[:, 2] = np.where(side, -np.sin(phi), 0)
        evc = np.zeros_like(qc)
        evc[:, 1] = np.where(side, 1, 0)
        evc[:, 2] = np.where(side, 0, 1)
        n_l[cyl] = nl
        u[cyl] = np.where(side, phi * hc[:, 0], qc[:, 0])
        v[cyl] = np.where(side, qc[:, 1], qc[:, 2])
        eu_l[cyl], ev_l[cyl] = euc, evc
    off = prims.uv_offset[pid]

    def rot(x):  # Ry x: local -> world
        return np.stack([cos * x[:, 0] + sin * x[:, 2], x[:, 1], -sin * x[:, 0] + cos * x[:, 2]], -1)

    n = rot(n_l)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    return Surface(n, u + off[:, 0], v + off[:, 1], rot(eu_l), rot(ev_l))


def room_surface(room: Room, p: np.ndarray) -> tuple[Surface, np.ndarray]:
    """Inward normals and texture frames of hits on the room's faces; also the face index ``(M,)``:
    0 floor, 1 ceiling, 2 wall x-, 3 wall x+, 4 wall z-, 5 wall z+."""
    lo = np.asarray(room.lo, np.float32)
    hi = np.asarray(room.hi, np.float32)
    dist = np.stack(
        [
            hi[1] - p[:, 1],
            p[:, 1] - lo[1],
            p[:, 0] - lo[0],
            hi[0] - p[:, 0],
            p[:, 2] - lo[2],
            hi[2] - p[:, 2],
        ],
        -1,
    )
    face = np.abs(dist).argmin(-1)
    normals = np.array([[0, -1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1], [0, 0, -1]], np.float32)
    n = normals[face]
    xwall = (face == 2) | (face == 3)
    flat = face < 2
    u = np.where(xwall, p[:, 2], p[:, 0])
    v = np.where(flat, p[:, 2], p[:, 1])
    eu = np.zeros_like(p)
    ev = np.zeros_like(p)
    eu[xwall, 2] = 1
    eu[~xwall, 0] = 1
    ev[flat, 2] = 1
    ev[~flat, 1] = 1
    return Surface(n, u, v, eu, ev), face


def bonnet_surface(bonnet: Bonnet, p_cam: np.ndarray) -> Surface:
    """Bonnet hits in camera coordinates: normal faces up-back, texture coordinates (x, z)."""
    M = len(p_cam)
    n = np.tile(np.array([0.0, -1.0, bonnet.slope], np.float32) / np.hypot(1.0, bonnet.slope), (M, 1))
    eu = np.tile(np.array([1.0, 0.0, 0.0], np.float32), (M, 1))
    ev = np.tile(np.array([0.0, bonnet.slope, 1.0], np.float32) / np.hypot(1.0, bonnet.slope), (M, 1))
    return Surface(n, p_cam[:, 0], p_cam[:, 2], eu, ev)
