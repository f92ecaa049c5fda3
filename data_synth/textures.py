"""Procedural, periodic texture tiles and their footprint-filtered lookup.

A material's albedo is a periodic RGB tile (``TILE x TILE`` texels covering ``size`` metres) addressed by
surface coordinates in metres, which are functions of the 3D hit point only: a surface looks the same from
every frame.

Anti-aliasing: every lookup returns the *mean of the tile over an axis-aligned box* in texture space whose
size is the pixel footprint at that hit (from ray differentials, see :mod:`data_synth.render`). Box means come
from a summed-area table (SAT) of the zero-mean tile tiled 2x2, so a lookup costs 16 gathers whatever the
footprint, and far or grazing surfaces fade to their local mean instead of aliasing (docs/design.md, the
prototype: plain textures aliased badly at distance). Boxes are at least one texel wide, which makes
magnification behave like bilinear interpolation.
"""

from __future__ import annotations

import functools
import itertools
import zlib
from dataclasses import dataclass

import numpy as np

#: Texels per tile side. 256 keeps a tile's SAT at 3 MB (float32) and texels at ~1-3 cm for typical materials.
TILE = 256

Colour = tuple[float, float, float]


@dataclass(frozen=True)
class Material:
    """A procedural material: generator ``kind``, tile side ``size`` in metres, up to four colours (linear
    RGB).

    ``macro`` is the amplitude of a large-scale (6-40 m) brightness modulation that hides the tile's period.
    """

    kind: str
    size: float
    colours: tuple[Colour, ...]
    contrast: float = 1.0
    macro: float = 0.15
    seed: int = 0


def _rng(kind: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([zlib.crc32(kind.encode()), seed])


def fft_noise(
    rng: np.random.Generator,
    n: int = TILE,
    beta: float = 2.0,
    fmin: float = 1.0,
    fmax: float | None = None,
    stretch: tuple[float, float] = (1.0, 1.0),
) -> np.ndarray:
    """Periodic ``(n, n)`` noise, zero mean, unit std, amplitude spectrum ``f^(-beta/2)`` for ``fmin <= f <=
    fmax``.

    Frequencies are in cycles per tile; ``stretch = (sx, sy)`` divides the frequency along x / y before the
    band test (``sy > 1`` gives streaks along y, e.g. bark, wood grain).
    """
    amp = _noise_amplitude(n, beta, fmin, n / 2 if fmax is None else fmax, tuple(stretch))
    spec = np.empty(amp.shape, np.complex128)  # = standard_normal + 1j standard_normal, without temporaries
    spec.real, spec.imag = rng.standard_normal(amp.shape), rng.standard_normal(amp.shape)
    spec *= amp
    img = np.fft.irfft2(spec, s=(n, n))
    img -= img.mean()
    return (img / max(float(img.std()), 1e-12)).astype(np.float32)


@functools.lru_cache(maxsize=64)
def _noise_amplitude(n: int, beta: float, fmin: float, fmax: float, stretch: tuple) -> np.ndarray:
    """The amplitude spectrum of :func:`fft_noise` (cached: the generators re-use a few bands)."""
    fy = np.fft.fftfreq(n)[:, None] * n * stretch[1]
    fx = np.fft.rfftfreq(n)[None, :] * n * stretch[0]
    f = np.sqrt(fx**2 + fy**2)
    amp = np.where((f >= fmin) & (f <= fmax), np.maximum(f, 1e-9) ** (-beta / 2), 0.0)
    amp.flags.writeable = False
    return amp


def _noise1d(rng: np.random.Generator, n: int, fmax: float) -> np.ndarray:
    """Periodic 1-D noise of ``n`` samples, flat spectrum up to ``fmax`` cycles, zero mean, unit std."""
    k = np.arange(n // 2 + 1)
    spec = (rng.standard_normal(len(k)) + 1j * rng.standard_normal(len(k))) * ((k >= 1) & (k <= fmax))
    x = np.fft.irfft(spec, n)
    return ((x - x.mean()) / max(float(x.std()), 1e-12)).astype(np.float32)


def _cells(n: int, nx: int, ny: int, stagger: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid of ``nx x ny`` cells per tile, row r shifted by ``stagger * r`` cells (running bond).

    Returns ``(cell_id, fx, fy)``, each ``(n, n)``: a cell index and the position inside the cell in [0, 1).
    """
    t = (np.arange(n) + 0.5) / n
    y = t[:, None] * ny * np.ones((1, n))
    row = np.floor(y)
    x = t[None, :] * nx + stagger * row
    col = np.floor(x)
    cid = (row * nx + np.mod(col, nx)).astype(np.int64)
    return cid, (x - col).astype(np.float32), (y - row).astype(np.float32)


def _edge(fx: np.ndarray, fy: np.ndarray, wx: float, wy: float) -> np.ndarray:
    """Soft mask (1 on cell borders of width ``wx``/``wy`` in cell units, 0 inside), smoothed over ~1
    texel."""
    dx = np.minimum(fx, 1 - fx) / max(wx, 1e-6)
    dy = np.minimum(fy, 1 - fy) / max(wy, 1e-6)
    return np.clip(1.5 - np.minimum(dx, dy), 0.0, 1.0)


def _lerp(a: np.ndarray, b: np.ndarray | tuple, w: np.ndarray) -> np.ndarray:
    return a + (np.asarray(b, np.float32) - a) * w[..., None]


def _rgb(c: Colour, shape: tuple[int, int]) -> np.ndarray:
    return np.broadcast_to(np.asarray(c, np.float32), (*shape, 3)).copy()


# ------------------------------------------------------------------------------------------------ generators
# Each takes (rng, n, material) and returns an (n, n, 3) float32 albedo tile in linear RGB.


def _gen_asphalt(rng, n, m):
    """Asphalt: grain, 0.1-3 m blotches, darker repaired patches, sealed cracks, bright aggregate."""
    c0, c1, c2 = m.colours[:3]
    k = m.contrast
    fine = fft_noise(rng, n, 0.8, 24)
    mid = fft_noise(rng, n, 1.6, 2, 64)
    low = fft_noise(rng, n, 3.0, 1, 6)
    ridge = 1 - np.abs(fft_noise(rng, n, 2.5, 2, 24))
    img = _rgb(c0, (n, n)) * np.clip(1 + k * (0.14 * fine + 0.3 * mid), 0.2, None)[..., None]
    img = _lerp(img, c1, np.clip((low - 0.5) * 2.0, 0, 1) * 0.8)  # repaired / darker patches
    img = _lerp(img, np.asarray(c1) * 0.5, np.clip((ridge - 0.93) * 25, 0, 1) * 0.9)  # sealed cracks
    img = _lerp(img, c2, np.clip((fine - 1.6) * 1.5, 0, 1))  # bright aggregate
    return img


def _gen_paving(rng, n, m, nx=8, ny=8, stagger=0.0, grout=0.05):
    c0, c1, c2 = m.colours[:3]
    cid, fx, fy = _cells(n, nx, ny, stagger)
    per = rng.uniform(-1, 1, nx * ny).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.6 * per * m.contrast, 0, 1))
    img *= (1 + 0.08 * m.contrast * fft_noise(rng, n, 1.0, 16) + 0.08 * fft_noise(rng, n, 2.5, 1, 16))[
        ..., None
    ]
    return _lerp(img, c2, _edge(fx, fy, grout, grout * nx / ny))


def _gen_cobble(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    nx, ny = 16, 20
    cid, fx, fy = _cells(n, nx, ny, 0.5)
    per = rng.uniform(0, 1, nx * ny).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, per * m.contrast)
    dome = 1 - 1.2 * ((fx - 0.5) ** 2 + (fy - 0.5) ** 2)
    img *= (dome * (1 + 0.12 * fft_noise(rng, n, 1.0, 20)))[..., None]
    return _lerp(img, c2, _edge(fx, fy, 0.1, 0.1))


def _gen_brick(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    nx, ny = 8, 32
    cid, fx, fy = _cells(n, nx, ny, 0.5)
    per = rng.uniform(0, 1, nx * ny).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, per**1.5 * m.contrast)
    dark = (rng.uniform(0, 1, nx * ny) < 0.08)[cid]
    img[dark] *= 0.6
    img *= (1 + 0.1 * fft_noise(rng, n, 1.0, 24) + 0.1 * fft_noise(rng, n, 2.5, 1, 8))[..., None]
    return _lerp(img, c2, _edge(fx, fy, 0.04, 0.16))


def _gen_facade(rng, n, m, nwin=3, nfloor=3):
    """Plaster with a grid of windows (``nwin x nfloor`` per tile), frames, sills and a cornice per floor."""
    c0, c1, c2 = m.colours[:3]
    glass = m.colours[3] if len(m.colours) > 3 else (0.05, 0.07, 0.09)
    k = m.contrast
    img = (
        _rgb(c0, (n, n))
        * (1 + k * (0.08 * fft_noise(rng, n, 2.0, 2, 64) + 0.05 * fft_noise(rng, n, 1, 32)))[..., None]
    )
    cid, fx, fy = _cells(n, nwin, nfloor)
    ww, wh, top = rng.uniform(0.4, 0.6), rng.uniform(0.45, 0.6), rng.uniform(0.15, 0.25)
    inx = np.abs(fx - 0.5) < ww / 2
    iny = (fy > top) & (fy < top + wh)
    frame = inx & iny & ((np.abs(fx - 0.5) > ww / 2 - 0.04) | (fy < top + 0.04) | (fy > top + wh - 0.04))
    pane = inx & iny & ~frame
    per = rng.uniform(0, 1, nwin * nfloor).astype(np.float32)[cid]
    g = np.asarray(glass, np.float32) * (0.6 + 0.8 * per[..., None])
    g = g * (1 + 0.5 * (fy - top)[..., None]) + 0.05 * fft_noise(rng, n, 3.0, 2, 32)[..., None]
    curtain = pane & (fy < top + wh * rng.uniform(0.2, 0.6)) & (per > 0.6)[...]
    img[pane] = np.clip(g[pane], 0.01, 1)
    img[curtain] = np.asarray(c2, np.float32) * 0.8
    img[frame] = np.asarray(c2, np.float32)
    sill = inx & (fy > top + wh) & (fy < top + wh + 0.04)
    img[sill] = np.asarray(c1, np.float32)
    img[fy > 0.96] = np.asarray(c1, np.float32)  # cornice line between floors
    return img


def _gen_panel(rng, n, m):
    """Modern facade: concrete panels with seams alternating with ribbon windows."""
    c0, c1, c2 = m.colours[:3]
    glass = m.colours[3] if len(m.colours) > 3 else (0.08, 0.1, 0.13)
    cid, fx, fy = _cells(n, 4, 4)
    img = _lerp(_rgb(c0, (n, n)), c1, rng.uniform(0, 0.6, 16).astype(np.float32)[cid])
    img *= (1 + 0.1 * m.contrast * fft_noise(rng, n, 1.5, 4))[..., None]
    rows = (cid // 4) % 2 == 1
    mull = np.abs(np.mod(fx * 3, 1) - 0.5) > 0.46
    g = np.asarray(glass, np.float32) * (1 + 0.6 * fft_noise(rng, n, 3.0, 1, 8))[..., None]
    img[rows] = g[rows]
    img[rows & mull] = np.asarray(c2, np.float32)
    return _lerp(img, c2, _edge(fx, fy, 0.015, 0.015))


def _gen_grass(rng, n, m):
    """Grass with clumps and, where ``len(m.colours) > 3``, bare dirt patches of the fourth colour."""
    c0, c1, c2 = m.colours[:3]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * fft_noise(rng, n, 3.0, 1, 12) * m.contrast, 0, 1))
    img *= (1 + m.contrast * (0.25 * fft_noise(rng, n, 0.5, 40) + 0.12 * fft_noise(rng, n, 2, 4, 40)))[
        ..., None
    ]
    img = _lerp(img, c2, np.clip(fft_noise(rng, n, 0.5, 40) - 1.5, 0, 1))
    if len(m.colours) > 3:  # worn, bare patches at 0.3-1.5 m
        dirt = np.clip((fft_noise(rng, n, 2.5, 2, 12) - 0.7) * 2.5, 0, 1)
        img = _lerp(img, m.colours[3], dirt * (1 + 0.2 * fft_noise(rng, n, 1.0, 16)))
    return img


def _gen_foliage(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    blobs = fft_noise(rng, n, 2.0, 6, 64)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 - 0.9 * blobs * m.contrast, 0, 1))
    img *= (1 + 0.25 * fft_noise(rng, n, 0.7, 48))[..., None]
    return _lerp(img, c2, np.clip(blobs - 1.3, 0, 1))


def _gen_bark(rng, n, m):
    c0, c1 = m.colours[:2]
    streak = fft_noise(rng, n, 2.0, 4, 96, stretch=(1.0, 8.0))
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.5 * streak * m.contrast, 0, 1))
    return img * (1 + 0.15 * fft_noise(rng, n, 1.0, 16))[..., None]


def _gen_metal(rng, n, m):
    c0, c1 = m.colours[:2]
    streak = fft_noise(rng, n, 2.0, 2, 64, stretch=(1.0, 6.0))
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * streak * m.contrast, 0, 1))
    bands = (np.mod(np.arange(n) / n * 8, 1) < 0.08)[:, None] * np.ones((1, n), bool)
    img[bands] *= 0.6
    return img * (1 + 0.06 * fft_noise(rng, n, 1.0, 16))[..., None]


def _gen_paint(rng, n, m):
    """Car paint / painted surface: base colour, seams, mild dirt."""
    c0, c1 = m.colours[:2]
    img = (
        _rgb(c0, (n, n))
        * (1 + m.contrast * (0.06 * fft_noise(rng, n, 1.0, 24) + 0.1 * fft_noise(rng, n, 2.5)))[..., None]
    )
    t = np.arange(n) / n
    seam = (np.abs(np.mod(t * 4, 1) - 0.5) > 0.48)[None, :] | (np.abs(np.mod(t * 2, 1) - 0.5) > 0.485)[
        :, None
    ]
    img[seam] = np.asarray(c1, np.float32)
    return _lerp(img, c1, np.clip(fft_noise(rng, n, 3, 1, 16) - 1.2, 0, 1) * 0.5)


def _gen_carpaint(rng, n, m):
    """Car body: paint with door seams; the bottom 0.1 of the tile (v in [0.9, 1) x size) is the dark band of
    wheels and underbody, mapped to the bottom of the body by the car's texture offset."""
    img = _gen_paint(rng, n, m)
    t = (np.arange(n) + 0.5) / n
    img[t > 0.9] = (
        np.asarray((0.025, 0.025, 0.03), np.float32)
        * (1 + 0.3 * fft_noise(rng, n, 1.0, 16)[t > 0.9])[..., None]
    )
    img[(t > 0.86) & (t <= 0.9)] *= 0.45  # sill / bumper line
    return img


def _gen_glass(rng, n, m):
    c0, c1 = m.colours[:2]
    return _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.5 * fft_noise(rng, n, 3.0, 1, 12) * m.contrast, 0, 1))


def _gen_concrete(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.35 * fft_noise(rng, n, 2.5, 1, 32) * m.contrast, 0, 1))
    img *= (1 + 0.1 * m.contrast * fft_noise(rng, n, 0.8, 24))[..., None]
    _, fx, fy = _cells(n, 2, 2)
    img = _lerp(img, c2, _edge(fx, fy, 0.01, 0.01))
    return _lerp(img, c2, np.clip(fft_noise(rng, n, 2.0, 2, 24, stretch=(1, 6)) - 1.5, 0, 1) * 0.6)


def _gen_wood(rng, n, m):
    """Floor planks along v, staggered ends, grain along the plank, per-plank tone."""
    c0, c1, c2 = m.colours[:3]
    cid, fy, fx = _cells(n, 2, 16, 0.37)  # cells swapped: long side along v
    cid, fx, fy = cid.T, fx.T, fy.T
    per = rng.uniform(0, 1, 32).astype(np.float32)[cid]
    grain = fft_noise(rng, n, 1.5, 2, 128, stretch=(1.0, 10.0))
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(per * 0.8 + 0.25 * grain * m.contrast, 0, 1))
    return _lerp(img, c2, _edge(fx, fy, 0.04, 0.005))


def _gen_tiles(rng, n, m, nx=8):
    c0, c1, c2 = m.colours[:3]
    cid, fx, fy = _cells(n, nx, nx)
    checker = ((cid // nx + cid % nx) % 2).astype(np.float32)
    per = rng.uniform(-0.1, 0.1, nx * nx).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(checker * m.contrast * 0.8 + per, 0, 1))
    img *= (1 + 0.05 * fft_noise(rng, n, 2.0, 2, 32))[..., None]
    return _lerp(img, c2, _edge(fx, fy, 0.03, 0.03))


def _gen_carpet(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    t = (np.arange(n) + 0.5) / n * 2 * np.pi
    motif = (
        np.cos(4 * t)[None, :] * np.cos(4 * t)[:, None]
        + 0.5 * np.cos(12 * t)[None, :] * np.cos(12 * t)[:, None]
    )
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.5 * motif * m.contrast, 0, 1).astype(np.float32))
    img = _lerp(img, c2, (np.abs(motif) < 0.08).astype(np.float32) * 0.8)
    return img * (1 + 0.15 * fft_noise(rng, n, 0.5, 48))[..., None]


def _gen_wallpaper(rng, n, m):
    c0, c1, c2 = m.colours[:3]
    t = (np.arange(n) + 0.5) / n * 2 * np.pi
    stripes = (np.cos(8 * t) > 0.3).astype(np.float32)[None, :] * np.ones((n, 1), np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, stripes * m.contrast)
    dots = np.cos(16 * t)[None, :] * np.cos(16 * t)[:, None] > 0.85
    img[dots & (stripes < 0.5)] = np.asarray(c2, np.float32)
    return img * (1 + 0.06 * fft_noise(rng, n, 2.0, 2, 64))[..., None]


def _gen_plaster(rng, n, m):
    c0, c1 = m.colours[:2]
    mott = fft_noise(rng, n, 2.5, 1, 64)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.35 * mott * m.contrast, 0, 1))
    return img * (1 + 0.05 * m.contrast * fft_noise(rng, n, 0.8, 32))[..., None]


def _gen_fabric(rng, n, m):
    """Plaid: stripes in u and v of three colours, with a fine weave."""
    c0, c1, c2 = m.colours[:3]
    t = (np.arange(n) + 0.5) / n * 2 * np.pi
    su = (np.cos(6 * t) > 0.4).astype(np.float32)
    sv = (np.cos(6 * t + 1.0) > 0.5).astype(np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, 0.5 * m.contrast * (su[None, :] + sv[:, None]))
    img = _lerp(
        img, c2, ((np.cos(24 * t)[None, :] > 0.9) | (np.cos(24 * t)[:, None] > 0.92)).astype(np.float32)
    )
    weave = ((np.arange(n)[:, None] + np.arange(n)[None, :]) % 2).astype(np.float32)
    return img * (0.95 + 0.1 * weave)[..., None]


def _gen_books(rng, n, m):
    """Shelves: 4 rows of book spines of random widths and colours, a board under each row."""
    board = np.asarray(m.colours[0], np.float32)
    palette = np.asarray(m.colours[1:] or [(0.5, 0.2, 0.2)], np.float32)
    img = np.empty((n, n, 3), np.float32)
    rows = 4
    rh = n // rows
    for r in range(rows):
        x = 0
        block = img[r * rh : (r + 1) * rh]
        block[:] = board * 0.3
        while x < n:
            w = int(rng.integers(3, 10))
            h = int(rh * rng.uniform(0.55, 0.92))
            col = palette[rng.integers(len(palette))] * rng.uniform(0.5, 1.3)
            block[rh - h : rh - 3, x : min(x + w - 1, n)] = col
            x += w
        block[rh - 3 :] = board
    return img * (1 + 0.05 * fft_noise(rng, n, 1.0, 16))[..., None]


def _gen_soil(rng, n, m):
    """Dry grass / soil: streaky yellow-brown noise with darker clumps."""
    c0, c1, c2 = m.colours[:3]
    img = _lerp(
        _rgb(c0, (n, n)), c1, np.clip(0.5 + 0.45 * fft_noise(rng, n, 2.0, 1, 64, (1, 3)) * m.contrast, 0, 1)
    )
    img *= (1 + 0.2 * fft_noise(rng, n, 0.6, 32))[..., None]
    return _lerp(img, c2, np.clip(fft_noise(rng, n, 2.0, 4, 48) - 1.0, 0, 1))


# --------------------------------------------------------------------------- road structure (0.3 - 5 m)
# At 48 x 160 a road pixel at 5-15 m covers 0.3-2 m along the road: grain is (correctly) filtered away, so
# the road needs structure at the metre scale to carry a photometric signal under forward motion. Overlay
# tiles are multiplicative *factors* (stored halved, so that a tile value v means x 2 v; neutral 0.5) in
# road coordinates: columns = lateral, 4 lane-wide cells per tile (the street maps its lane width onto a
# cell), rows = along the road. Features with transverse extent matter most: under straight forward motion
# a longitudinal line slides along itself (it points at the focus of expansion) and shows no change.

#: Lateral cells (lanes) per overlay tile.
OVERLAY_LANES = 4


def _stamp(f: np.ndarray, x0: float, x1: float, y0: float, y1: float, fn, value: float) -> None:
    """Multiply the periodic factor tile ``f`` by ``1 + c (value - 1)`` where ``c = fn(X, Y)`` in [0, 1] is a
    coverage evaluated on unwrapped texel-centre coordinates of the window ``[x0, x1] x [y0, y1]``."""
    n = f.shape[0]
    xs = np.arange(int(np.floor(x0)) - 2, int(np.ceil(x1)) + 3)
    ys = np.arange(int(np.floor(y0)) - 2, int(np.ceil(y1)) + 3)
    xs, ys = xs[:n], ys[:n]
    X, Y = np.meshgrid(xs + 0.5, ys + 0.5)
    c = np.clip(fn(X, Y), 0.0, 1.0).astype(np.float32)
    iy, ix = np.ix_(ys % n, xs % n)
    f[iy, ix] *= 1 + c * (value - 1)


def _rect_fn(x0, y0, x1, y1, soft=0.8):
    """Coverage of an axis-aligned rectangle with ~1 texel soft edges."""

    def fn(X, Y):
        d = np.maximum(np.maximum(x0 - X, X - x1), np.maximum(y0 - Y, Y - y1))
        return 0.5 - d / soft

    return fn


def _ring_fn(x0, y0, x1, y1, width):
    """Coverage of the border (``width`` texels) of an axis-aligned rectangle: seams around a patch."""

    def fn(X, Y):
        d = np.maximum(np.maximum(x0 - X, X - x1), np.maximum(y0 - Y, Y - y1))
        return np.clip(0.5 + (width / 2 - np.abs(d)) / 0.8, 0, 1)

    return fn


def _polyline_fn(pts: np.ndarray, width: float):
    """Coverage of a polyline of ``width`` texels (a crack, a seam)."""

    def fn(X, Y):
        dmin = np.full(X.shape, np.inf, np.float32)
        for a, b in itertools.pairwise(pts):
            ab = b - a
            t = np.clip(((X - a[0]) * ab[0] + (Y - a[1]) * ab[1]) / max(float(ab @ ab), 1e-9), 0, 1)
            dmin = np.minimum(dmin, np.hypot(X - a[0] - t * ab[0], Y - a[1] - t * ab[1]))
        return 0.5 + (width / 2 - dmin) / 0.8

    return fn


def _blob_fn(cx, cy, rx, ry, rng):
    """Coverage of an irregular stain: an ellipse with a wobbly edge."""
    k = rng.uniform(0, 2 * np.pi, 3)

    def fn(X, Y):
        a = np.arctan2((Y - cy) / ry, (X - cx) / rx)
        r = np.hypot((X - cx) / rx, (Y - cy) / ry)
        edge = 1 + 0.18 * np.sin(3 * a + k[0]) + 0.1 * np.sin(5 * a + k[1])
        return (edge - r) * min(rx, ry) / 0.8

    return fn


def _crack(rng, start: np.ndarray, direction: float, length: float, steps: int = 5) -> np.ndarray:
    """A wandering polyline of ``length`` texels from ``start`` along ``direction`` (radians)."""
    pts = [start]
    for _ in range(steps):
        direction += rng.normal(0, 0.35)
        pts.append(pts[-1] + length / steps * np.array([np.cos(direction), np.sin(direction)]))
    return np.array(pts)


def _overlay_out(f: np.ndarray, contrast: float) -> np.ndarray:
    f = 1 + contrast * (f / f.mean() - 1)
    return np.repeat((np.clip(f, 0.2, 1.9) / 2)[..., None], 3, axis=-1).astype(np.float32)


def _gen_roadwear(rng, n, m):
    """Asphalt structure overlay: repair patches (darker fresh or lighter worn asphalt, sealed seams around
    them), transverse and wandering sealed cracks, oil stains in the lane centres, resurfacing bands and
    polished wheel paths. ``m.size`` metres along the tile; ``m.contrast`` scales every factor."""
    lane = n / OVERLAY_LANES
    ay = n / m.size  # texels per metre along
    ax = lane / 3.4  # texels per metre across (a nominal 3.4 m lane)
    f = np.ones((n, n), np.float32)
    Y = (np.arange(n) + 0.5)[:, None]
    X = (np.arange(n) + 0.5)[None, :]
    # resurfacing passes / ageing: transverse bands 1-6 m long, and a lane-to-lane tone change
    f *= 1 + 0.07 * fft_noise(rng, n, 2.0, 2, 24, stretch=(8.0, 1.0))
    # mottling at 0.3-3 m (ravelled, tar-rich, stained, dried wet spots): blotchy, sharp-edged
    f *= 1 + 0.35 * np.tanh(1.5 * fft_noise(rng, n, 2.0, 8, 96))
    lane_tone = rng.normal(0, 0.05, OVERLAY_LANES).astype(np.float32)
    f *= 1 + lane_tone[np.minimum((X // lane).astype(int), OVERLAY_LANES - 1)] * np.ones_like(Y)
    # polished wheel paths (lighter) and the darker oil strip between them
    cell = np.mod(X / lane, 1.0)
    f *= 1 + 0.05 * np.exp(-(((np.abs(cell - 0.5) - 0.25) / 0.07) ** 2)) * np.ones_like(Y)
    f *= 1 - 0.05 * np.exp(-(((cell - 0.5) / 0.06) ** 2)) * np.ones_like(Y)
    # repair patches: rectangles, half of them a whole lane (or two) wide, with a dark sealed seam
    for _ in range(int(rng.integers(7, 12))):
        h = rng.uniform(1.0, 6.0) * ay
        y0 = rng.uniform(0, n)
        if rng.uniform() < 0.5:
            k0 = int(rng.integers(OVERLAY_LANES))
            x0, x1 = k0 * lane + 1, (k0 + int(rng.integers(1, 3))) * lane - 1
        else:
            w = rng.uniform(0.8, 2.5) * ax
            x0 = rng.uniform(0, n)
            x1 = x0 + w
        v = rng.uniform(0.62, 0.82) if rng.uniform() < 0.6 else rng.uniform(1.12, 1.3)
        _stamp(f, x0, x1, y0, y0 + h, _rect_fn(x0, y0, x1, y0 + h), v)
        _stamp(f, x0, x1, y0, y0 + h, _ring_fn(x0, y0, x1, y0 + h, 1.2), 0.55)
    # transverse sealed cracks (thermal cracking), every 2-6 m, part or all of a lane
    y = rng.uniform(0, 3) * ay
    while y < n:
        x0 = rng.uniform(0, n)
        length = rng.uniform(0.6, 1.0) * lane * rng.choice([1, 1, 2])
        pts = _crack(rng, np.array([x0, y]), rng.normal(0, 0.12), length, 4)
        _stamp(
            f, pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max(), _polyline_fn(pts, 1.3), 0.5
        )
        y += rng.uniform(2.0, 6.0) * ay
    # wandering longitudinal / oblique cracks
    for _ in range(int(rng.integers(4, 8))):
        start = rng.uniform(0, n, 2)
        pts = _crack(rng, start, np.pi / 2 + rng.normal(0, 0.6), rng.uniform(2, 6) * ay, 6)
        _stamp(
            f, pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max(), _polyline_fn(pts, 1.0), 0.6
        )
    # oil stains along the lane centres
    for k in range(OVERLAY_LANES):
        y = rng.uniform(0, 4) * ay
        while y < n:
            rx, ry = rng.uniform(0.2, 0.5) * ax, rng.uniform(0.3, 1.0) * ay
            cx = (k + 0.5 + rng.normal(0, 0.05)) * lane
            _stamp(
                f,
                cx - 1.4 * rx,
                cx + 1.4 * rx,
                y - 1.4 * ry,
                y + 1.4 * ry,
                _blob_fn(cx, y, rx, ry, rng),
                0.72,
            )
            y += rng.uniform(2.5, 8.0) * ay
    return _overlay_out(f, m.contrast)


def _gen_laneslabs(rng, n, m):
    """Concrete carriageway overlay: one slab per lane and ``m.size / 4`` metres, each of its own tone (some
    replaced, much lighter or darker), dark sealed joints between slabs and lanes, darker tyre tracks,
    mottling, cracked slabs and asphalt-patched corners."""
    lane = n / OVERLAY_LANES
    ny = OVERLAY_LANES  # slabs along the tile
    sl = n / ny
    f = np.ones((n, n), np.float32)
    Y = (np.arange(n) + 0.5)[:, None]
    X = (np.arange(n) + 0.5)[None, :]
    tone = rng.normal(0, 0.1, (ny, OVERLAY_LANES))
    tone += np.where(rng.uniform(size=tone.shape) < 0.2, rng.choice([-0.25, 0.2], tone.shape), 0.0)
    iy = np.minimum((Y // sl).astype(int), ny - 1)
    ix = np.minimum((X // lane).astype(int), OVERLAY_LANES - 1)
    f *= 1 + tone.astype(np.float32)[iy, ix]
    f *= 1 + 0.18 * np.tanh(1.5 * fft_noise(rng, n, 2.0, 6, 64))
    cell = np.mod(X / lane, 1.0)
    f *= 1 - 0.12 * np.exp(-(((np.abs(cell - 0.5) - 0.25) / 0.08) ** 2)) * np.ones_like(Y)
    dy = np.abs(np.mod(Y, sl) - sl / 2)  # distance to the slab centre line, joints at sl / 2
    dx = np.abs(np.mod(X, lane) - lane / 2)
    f *= 1 - 0.55 * np.clip(0.5 + (0.8 - (sl / 2 - dy)) / 0.8, 0, 1)
    f *= 1 - 0.45 * np.clip(0.5 + (0.7 - (lane / 2 - dx)) / 0.8, 0, 1)
    for _ in range(int(rng.integers(3, 6))):  # cracked slabs: a diagonal or mid-slab crack
        j, k = int(rng.integers(ny)), int(rng.integers(OVERLAY_LANES))
        a = np.array([k * lane + rng.uniform(0.1, 0.4) * lane, j * sl + rng.uniform(0.1, 0.9) * sl])
        pts = _crack(rng, a, rng.uniform(-0.6, 0.6), rng.uniform(0.5, 0.9) * lane, 4)
        _stamp(
            f, pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max(), _polyline_fn(pts, 1.2), 0.5
        )
    for _ in range(int(rng.integers(1, 4))):  # asphalt-patched slab corners
        j, k = int(rng.integers(ny)), int(rng.integers(OVERLAY_LANES))
        x0, y0 = k * lane + 1, j * sl + 1
        x1, y1 = x0 + rng.uniform(0.3, 0.9) * lane, y0 + rng.uniform(0.2, 0.6) * sl
        _stamp(f, x0, x1, y0, y1, _rect_fn(x0, y0, x1, y1), 0.4)
    return _overlay_out(f, m.contrast)


def _gen_flags(rng, n, m, nx=4, ny=4, grout=0.05):
    """Sidewalk flags of ``m.size / nx`` metres: strong per-slab tone, dark joints, a few stained, patched or
    cracked slabs."""
    c0, c1, c2 = m.colours[:3]
    cid, fx, fy = _cells(n, nx, ny, 0.0)
    per = rng.uniform(-1, 1, nx * ny).astype(np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.5 * per[cid] * m.contrast, 0, 1))
    img *= (1 + 0.06 * m.contrast * fft_noise(rng, n, 1.0, 16) + 0.1 * fft_noise(rng, n, 2.5, 1, 12))[
        ..., None
    ]
    f = np.ones((n, n), np.float32)
    cw, ch = n / nx, n / ny
    for _ in range(int(rng.integers(2, 5))):
        cx, cy = rng.uniform(0, n, 2)
        rx, ry = rng.uniform(0.15, 0.4) * cw, rng.uniform(0.15, 0.4) * ch
        _stamp(
            f, cx - 1.4 * rx, cx + 1.4 * rx, cy - 1.4 * ry, cy + 1.4 * ry, _blob_fn(cx, cy, rx, ry, rng), 0.7
        )
    for _ in range(int(rng.integers(1, 3))):
        k = int(rng.integers(nx * ny))
        a = np.array([(k % nx + rng.uniform(0.1, 0.3)) * cw, (k // nx + rng.uniform(0.2, 0.8)) * ch])
        pts = _crack(rng, a, rng.uniform(-0.5, 0.5), 0.8 * cw, 3)
        _stamp(
            f, pts[:, 0].min(), pts[:, 0].max(), pts[:, 1].min(), pts[:, 1].max(), _polyline_fn(pts, 1.0), 0.6
        )
    img *= f[..., None]
    return _lerp(img, c2, _edge(fx, fy, grout, grout * nx / ny))


def _gen_kerbstones(rng, n, m, ny=2):
    """Kerb stones of ``m.size / ny`` metres along the kerb (tile rows), each of its own tone, with dark
    joints across; no joint along, so that a narrow kerb strip shows no false seam."""
    c0, c1, c2 = m.colours[:3]
    t = (np.arange(n) + 0.5) / n * ny
    stone = np.minimum(t.astype(int), ny - 1)
    per = rng.uniform(-1, 1, ny).astype(np.float32)[stone][:, None] * np.ones((1, n), np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.5 * per * m.contrast, 0, 1))
    img *= (1 + 0.08 * m.contrast * fft_noise(rng, n, 1.0, 16) + 0.06 * fft_noise(rng, n, 2.5, 1, 16))[
        ..., None
    ]
    fy = np.mod(t, 1.0)[:, None] * np.ones((1, n), np.float32)
    joint = np.clip(1.5 - np.minimum(fy, 1 - fy) / 0.015, 0, 1)
    return _lerp(img, c2, joint)


def _gen_cement(rng, n, m):
    """Jointless concrete (the joints of a concrete carriageway come from its lane-aligned overlay)."""
    c0, c1, c2 = m.colours[:3]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.35 * fft_noise(rng, n, 2.5, 1, 32) * m.contrast, 0, 1))
    img *= (1 + 0.1 * m.contrast * fft_noise(rng, n, 0.8, 24))[..., None]
    return _lerp(img, c2, np.clip(fft_noise(rng, n, 2.0, 2, 24, stretch=(1, 6)) - 1.6, 0, 1) * 0.5)


def _gen_setts(rng, n, m, nx=16, ny=20):
    """Granite setts in courses across the road: per-stone tone, course-to-course banding (groups of
    courses laid from different batches, sunken or replaced areas) at the metre scale, dark joints."""
    c0, c1, c2 = m.colours[:3]
    cid, fx, fy = _cells(n, nx, ny, 0.5)
    per = rng.uniform(0, 1, nx * ny).astype(np.float32)[cid]
    course = _noise1d(rng, ny, ny / 3)  # smooth per-course tone
    row = np.minimum(((np.arange(n) + 0.5) / n * ny).astype(int), ny - 1)
    band = np.clip(0.5 + 0.35 * course[row], 0, 1)[:, None] * np.ones((1, n), np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.6 * per + 0.6 * band - 0.1, 0, 1) * m.contrast)
    dome = 1 - 0.8 * ((fx - 0.5) ** 2 + (fy - 0.5) ** 2)
    img *= (dome * (1 + 0.1 * fft_noise(rng, n, 1.0, 20)))[..., None]
    return _lerp(img, c2, _edge(fx, fy, 0.09, 0.09))


def _gen_clouds(rng, n, m):
    c0, c1 = m.colours[:2]
    c = fft_noise(rng, n, 3.5, 1, 32)
    return _lerp(_rgb(c0, (n, n)), c1, np.clip((c + 0.3) * 0.6 * m.contrast, 0, 1))


# ------------------------------------------------------------------------- playground (pretraining) kinds
# Materials of the ``playground`` domain (data_synth.scene_playground): open ground (sand, gravel, meadow,
# cracked clay), paving (crazy paving, mosaics, hexagonal tiles, terrazzo, painted court patterns) and objects
# (rock, marble, bronze, dressed stone, limewash, board-formed concrete, leaves, far terrain). Every kind has
# structure at three scales at least: grain (texels), elements (stones, tesserae, leaves: 2-30 cm) and
# metre-scale tone (patches, bands, motifs), because at 48 x 160 a ground pixel at 5-15 m covers 0.3-2 m.


def _worley(rng, n: int, gx: int, gy: int | None = None, jitter: float = 0.9):
    """Periodic cellular (Worley) noise: one jittered point per cell of a ``gx x gy`` grid per tile.

    Returns ``(cell_id, f1, f2)`` ``(n, n)``: the nearest point's cell index and the distances (in cell
    units) to the nearest and second-nearest point; ``f2 - f1`` is ~0 on the cell borders.
    """
    gy = gx if gy is None else gy
    off = rng.uniform(0.5 - jitter / 2, 0.5 + jitter / 2, (gy, gx, 2)).astype(np.float32)
    t = (np.arange(n, dtype=np.float32) + 0.5) / n
    X = np.broadcast_to(t[None, :] * gx, (n, n))
    Y = np.broadcast_to(t[:, None] * gy, (n, n))
    cx, cy = np.floor(X).astype(np.int64), np.floor(Y).astype(np.int64)
    f1 = np.full((n, n), np.inf, np.float32)
    f2 = np.full((n, n), np.inf, np.float32)
    cid = np.zeros((n, n), np.int64)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            jx, jy = cx + dx, cy + dy
            mx, my = jx % gx, jy % gy
            d = np.hypot(X - (jx + off[my, mx, 0]), Y - (jy + off[my, mx, 1]))
            closer = d < f1
            f2 = np.where(closer, f1, np.minimum(f2, d))
            cid = np.where(closer, my * gx + mx, cid)
            f1 = np.where(closer, d, f1)
    return cid, f1, f2


def _border(f1: np.ndarray, f2: np.ndarray, width: float) -> np.ndarray:
    """Soft mask of Worley cell borders ``width`` (cell units) wide."""
    return np.clip(1.5 - (f2 - f1) / max(width, 1e-6), 0.0, 1.0)


def _palette(m, k: int) -> np.ndarray:
    """``(k, 3)`` colours: the material's colours, cycled."""
    return np.asarray([m.colours[i % len(m.colours)] for i in range(k)], np.float32)


def _gen_sand(rng, n, m):
    """Sand: wind ripples (~0.3 m at a 7 m tile) that meander and fade in patches, 1-3 m dune tones, grain,
    scattered pebbles and darker damp patches."""
    c0, c1, c2 = m.colours[:3]
    k = m.contrast
    t = (np.arange(n) + 0.5) / n
    bend = 0.05 * fft_noise(rng, n, 3.0, 1, 5)
    ripple = np.sin(2 * np.pi * (22 * (t[:, None] + bend) + 0.15 * t[None, :]))
    ripple = np.sign(ripple) * np.abs(ripple) ** 0.5
    amp = np.clip(0.55 + 0.6 * fft_noise(rng, n, 2.5, 1, 8), 0, 1)
    dunes = fft_noise(rng, n, 3.0, 1, 12)
    img = _lerp(_rgb(c0, (n, n)), c2, np.clip(0.5 + 0.4 * k * dunes, 0, 1) * 0.7)
    img *= (1 + k * (0.09 * ripple * amp + 0.1 * fft_noise(rng, n, 0.6, 40)))[..., None]
    damp = np.clip((fft_noise(rng, n, 3.0, 2, 10) - 0.9) * 2.0, 0, 1)
    img = _lerp(img, c1, damp * 0.7)
    cid, f1, _ = _worley(rng, n, 40)
    pebble = (rng.uniform(0, 1, 40 * 40) < 0.12)[cid] & (f1 < 0.22)
    img[pebble] *= 0.55
    return img


def _gen_gravel(rng, n, m):
    """Gravel: stones (one Worley cell each, ~6 cm at a 3 m tile) of mixed tones with dark gaps, in
    metre-scale patches of finer / coarser, lighter / darker stones, a few larger cobbles."""
    pal = _palette(m, 4)
    k = m.contrast
    cid, f1, f2 = _worley(rng, n, 48)
    mix = rng.uniform(0, 1, 48 * 48)
    tone = (
        pal[np.minimum((mix * 3).astype(int), 2)][cid]
        * rng.uniform(0.7, 1.3, 48 * 48).astype(np.float32)[cid][..., None]
    )
    dome = np.clip(1.15 - 0.9 * f1**2, 0.4, 1.2)
    img = tone * dome[..., None]
    img = _lerp(img, pal[3], _border(f1, f2, 0.18) * 0.85)
    patches = fft_noise(rng, n, 3.0, 1, 10)
    img *= (1 + k * 0.28 * np.tanh(1.5 * patches))[..., None]
    cid2, g1, _ = _worley(rng, n, 10)
    big = (rng.uniform(0, 1, 100) < 0.25)[cid2] & (g1 < 0.28)
    img[big] = (pal[1] * 1.2 * np.clip(1.1 - 4 * g1[big] ** 2, 0.5, 1.1)[:, None]).astype(np.float32)
    return img


def _gen_meadow(rng, n, m):
    """Meadow / lawn: mowing stripes (1/6 tile), tussocks, clover patches, fine blades and clusters of
    flowers in two colours."""
    c0, c1, c2, c3 = (m.colours + m.colours[-1:] * 3)[:4]
    k = m.contrast
    t = (np.arange(n) + 0.5) / n
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.45 * k * fft_noise(rng, n, 3.0, 1, 16), 0, 1))
    stripes = np.where(np.mod(t * 6, 1) < 0.5, 1.0, -1.0)[:, None] * np.ones((1, n))
    img *= (1 + k * (0.1 * stripes + 0.2 * fft_noise(rng, n, 0.5, 48) + 0.15 * fft_noise(rng, n, 2, 6, 48)))[
        ..., None
    ]
    cid, f1, _ = _worley(rng, n, 64)
    cluster = fft_noise(rng, n, 3.0, 2, 12) > 0.6
    pick = rng.uniform(0, 1, 64 * 64)[cid]
    img[cluster & (f1 < 0.3) & (pick < 0.35)] = np.asarray(c2, np.float32)
    img[cluster & (f1 < 0.3) & (pick > 0.8)] = np.asarray(c3, np.float32)
    return img


def _gen_clay(rng, n, m):
    """Cracked dry clay: polygons (~0.5 m at a 5 m tile) of their own tone, dark cracks, lighter curled rims,
    dust and grain."""
    c0, c1, c2 = m.colours[:3]
    k = m.contrast
    cid, f1, f2 = _worley(rng, n, 10, jitter=1.0)
    tone = rng.uniform(-1, 1, 100).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.45 * k * tone, 0, 1))
    img *= (1 + k * (0.1 * fft_noise(rng, n, 0.8, 32) + 0.12 * fft_noise(rng, n, 2.5, 1, 8)))[..., None]
    d = f2 - f1
    img *= (1 + 0.18 * np.clip(1 - np.abs(d - 0.1) / 0.05, 0, 1))[..., None]
    img = _lerp(img, c2, np.clip(1.5 - d / 0.035, 0, 1))
    return img


def _gen_crazy(rng, n, m):
    """Crazy paving / flagstones: irregular stones (Worley, ~0.6 m at a 4 m tile), strong per-stone tone,
    wide mortar joints, grain, worn and stained stones."""
    pal = _palette(m, 3)
    k = m.contrast
    cid, f1, f2 = _worley(rng, n, 7, jitter=1.0)
    u = rng.uniform(0, 1, 49).astype(np.float32) ** 1.2
    img = _lerp(_rgb(tuple(pal[0]), (n, n)), tuple(pal[1]), np.clip(u[cid] * k, 0, 1))
    img *= rng.uniform(0.85, 1.15, (49, 3)).astype(np.float32)[cid]
    img *= (1 + k * (0.1 * fft_noise(rng, n, 1.0, 24) + 0.12 * fft_noise(rng, n, 2.5, 2, 16)))[..., None]
    return _lerp(img, tuple(pal[2]), _border(f1, f2, 0.09))


def _gen_mosaic(rng, n, m, motif="rings"):
    """Mosaic of square tesserae (40 per tile side) with thin grout; colours from a large motif (concentric
    rings around the tile centre, or wavy bands) in four colours, per-tessera jitter and a few misfits."""
    pal = _palette(m, 5)
    g = 40
    cid, fx, fy = _cells(n, g, g)
    cx = (np.arange(g * g) % g + 0.5) / g
    cy = (np.arange(g * g) // g + 0.5) / g
    if motif == "rings":
        r = np.hypot(cx - 0.5, cy - 0.5)
        a = np.arctan2(cy - 0.5, cx - 0.5)
        idx = np.floor(r * 14 + 0.6 * np.cos(6 * a)).astype(int) % 4
    else:  # waves
        idx = np.floor(
            8 * cy + 0.9 * np.sin(2 * np.pi * 2 * cx) + 0.4 * np.sin(2 * np.pi * 3 * cx + 1)
        ).astype(int)
        idx = idx % 4
    misfit = rng.uniform(0, 1, g * g) < 0.05
    idx = np.where(misfit, rng.integers(0, 4, g * g), idx)
    col = pal[idx] * rng.uniform(0.82, 1.18, (g * g, 1)).astype(np.float32)
    img = col[cid] * (1 + 0.06 * fft_noise(rng, n, 1.0, 32))[..., None]
    img *= (1 + 0.1 * m.contrast * fft_noise(rng, n, 3.0, 1, 6))[..., None]
    return _lerp(img, tuple(pal[4]), _edge(fx, fy, 0.09, 0.09))


def _gen_hextiles(rng, n, m):
    """Hexagonal tiles (8 x 10 per tile, slightly squashed so that the tile is periodic) in three random
    tones with dark grout and grain."""
    pal = _palette(m, 4)
    nx, rows = 8, 10
    pts = np.array(
        [((c + 0.5 * (r % 2) + 0.25) / nx, (r + 0.5) / rows) for r in range(rows) for c in range(nx)]
    )
    t = (np.arange(n, dtype=np.float32) + 0.5) / n
    X, Y = np.broadcast_to(t[None, :], (n, n)), np.broadcast_to(t[:, None], (n, n))
    f1 = np.full((n, n), np.inf, np.float32)
    f2 = np.full((n, n), np.inf, np.float32)
    cid = np.zeros((n, n), np.int64)
    sy = rows / nx / np.sqrt(3) * 2  # y distances in x units (rows are sqrt(3)/2 hex widths apart)
    for i, (px, py) in enumerate(pts):
        dx = np.abs(X - px)
        dx = np.minimum(dx, 1 - dx) * nx
        dy = np.abs(Y - py)
        dy = np.minimum(dy, 1 - dy) * rows / sy
        d = np.hypot(dx, dy)
        closer = d < f1
        f2 = np.where(closer, f1, np.minimum(f2, d))
        cid = np.where(closer, i, cid)
        f1 = np.where(closer, d, f1)
    which = rng.choice(3, len(pts), p=[0.5, 0.3, 0.2])
    col = pal[which] * rng.uniform(0.85, 1.15, (len(pts), 1)).astype(np.float32)
    img = col[cid] * (1 + 0.08 * m.contrast * fft_noise(rng, n, 1.5, 4, 64))[..., None]
    return _lerp(img, tuple(pal[3]), _border(f1, f2, 0.08))


def _gen_terrazzo(rng, n, m):
    """Terrazzo: panels (4 x 4 per tile) of their own base tone divided by light metal strips, chips of three
    colours at two sizes, polishing mottle."""
    pal = _palette(m, 5)
    k = m.contrast
    cid, fx, fy = _cells(n, 4, 4)
    img = _lerp(_rgb(tuple(pal[0]), (n, n)), tuple(pal[1]), rng.uniform(0, 1, 16).astype(np.float32)[cid] * k)
    img *= (1 + 0.08 * fft_noise(rng, n, 2.5, 1, 32))[..., None]
    for g, dens, size in ((36, 0.5, 0.32), (14, 0.3, 0.3)):
        c2, f1, _ = _worley(rng, n, g, jitter=1.0)
        chip = (rng.uniform(0, 1, g * g) < dens)[c2] & (f1 < size)
        which = rng.integers(1, 4, g * g)[c2]
        for j in (1, 2, 3):
            sel = chip & (which == j)
            img[sel] = pal[(j + 1) % 5] * (0.8 + 0.4 * rng.uniform())
    return _lerp(img, tuple(pal[4]), _edge(fx, fy, 0.012, 0.012))


def _gen_pattern(rng, n, m, motif="rings"):
    """Painted patterns (court paint, murals, painted sculptures): a motif in up to three paint colours over
    a worn base (fourth colour): target ``rings``, ``chevron``, ``stripes`` (diagonal, varying widths),
    ``dots`` (large polka dots), ``checker`` (random tones) or ``waves``; wear and grain at two scales."""
    pal = _palette(m, 4)
    t = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(t, t)
    if motif == "rings":
        d = np.full((n, n), np.inf)
        for cx, cy in rng.uniform(0, 1, (3, 2)):
            dx, dy = np.abs(X - cx), np.abs(Y - cy)
            d = np.minimum(d, np.hypot(np.minimum(dx, 1 - dx), np.minimum(dy, 1 - dy)))
        idx = np.floor(d * 16).astype(int) % 3
    elif motif == "chevron":
        idx = np.floor(12 * (Y + 0.16 * np.abs(np.mod(4 * X, 1) - 0.5))).astype(int) % 3
    elif motif == "stripes":
        edges = np.sort(rng.uniform(0, 1, 9))
        idx = np.searchsorted(edges, np.mod(X + Y, 1.0)) % 3
    elif motif == "dots":
        cid, f1, _ = _worley(rng, n, 6, jitter=0.25)
        idx = np.where(f1 < 0.3, 1 + rng.integers(0, 2, 36)[cid], 0)
    elif motif == "checker":
        g = 6
        cid, _, _ = _cells(n, g, g)
        idx = rng.integers(0, 3, g * g)[cid]
    else:  # waves
        idx = (
            np.floor(9 * Y + 0.8 * np.sin(2 * np.pi * 2 * X) + 0.3 * np.sin(2 * np.pi * 5 * X)).astype(int)
            % 3
        )
    img = pal[idx]
    img *= (1 + 0.06 * fft_noise(rng, n, 1.0, 32) + 0.06 * fft_noise(rng, n, 2.5, 2, 16))[..., None]
    wear = np.clip((fft_noise(rng, n, 2.0, 2, 48) - 1.1) * 1.5, 0, 1) * m.contrast
    return _lerp(img, tuple(pal[3]), np.clip(wear, 0, 0.9))


def _gen_rock(rng, n, m):
    """Rock: multi-octave tone, faint strata, dark fissures (Worley borders), lichen patches with
    speckles."""
    c0, c1, c2, c3 = (m.colours + m.colours[-1:] * 3)[:4]
    k = m.contrast
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * k * fft_noise(rng, n, 2.2, 1, 96), 0, 1))
    t = (np.arange(n) + 0.5) / n
    strata = np.sin(2 * np.pi * (10 * t[:, None] + 0.8 * fft_noise(rng, n, 3.0, 1, 6) * 0.2))
    img *= (1 + k * (0.08 * strata + 0.12 * fft_noise(rng, n, 0.7, 24)))[..., None]
    _, f1, f2 = _worley(rng, n, 5, jitter=1.0)
    img = _lerp(img, c2, _border(f1, f2, 0.04) * 0.9)
    lichen = np.clip((fft_noise(rng, n, 2.5, 3, 24) - 1.0) * 2.0, 0, 1)
    lichen *= 0.6 + 0.4 * (fft_noise(rng, n, 0.3, 48) > 0)
    return _lerp(img, c3, lichen * 0.8)


def _gen_marble(rng, n, m):
    """Marble: veins (a turbulent sine), cloudy secondary tone, cut lines between blocks (2 x 2 per
    tile)."""
    c0, c1, c2 = m.colours[:3]
    t = (np.arange(n) + 0.5) / n
    X, Y = np.meshgrid(t, t)
    turb = fft_noise(rng, n, 2.5, 1, 16)
    v = np.abs(np.sin(2 * np.pi * (2 * X + 3 * Y) + 2.2 * turb))
    img = _lerp(_rgb(c0, (n, n)), c2, np.clip(0.5 + 0.5 * fft_noise(rng, n, 3.0, 1, 8), 0, 1) * 0.6)
    img = _lerp(img, c1, np.clip(1 - v / 0.12, 0, 1) * m.contrast)
    img = _lerp(
        img, c1, np.clip(1 - np.abs(np.sin(2 * np.pi * (5 * X - 2 * Y) + 3 * turb)) / 0.05, 0, 1) * 0.5
    )
    _, fx, fy = _cells(n, 2, 2)
    return _lerp(img, np.asarray(c1) * 0.6, _edge(fx, fy, 0.006, 0.006))


def _gen_ashlar(rng, n, m):
    """Dressed-stone wall: courses of varying height (6 per tile), blocks of varying length, strong
    per-block tone, chisel grain, mortar joints."""
    pal = _palette(m, 3)
    k = m.contrast
    img = np.zeros((n, n, 3), np.float32)
    joint = np.zeros((n, n), np.float32)
    rows = np.round(np.cumsum(rng.uniform(0.7, 1.3, 6)) / 6 * n).astype(int)
    rows = np.concatenate([[0], rows * n // rows[-1]])
    j = max(1, n // 160)
    for r0, r1 in itertools.pairwise(rows):
        x0 = x = int(rng.integers(0, n))
        cuts = [x0]
        while True:  # blocks of 0.8-2.2 course heights, wrapping around the tile
            x += int(rng.uniform(0.8, 2.2) * (r1 - r0)) + 1
            if x >= x0 + n - (r1 - r0) // 2:
                cuts.append(x0 + n)
                break
            cuts.append(x)
        for a, b in itertools.pairwise(cuts):
            cols = np.arange(a, b) % n
            img[r0:r1, cols] = _lerp(
                np.broadcast_to(pal[0], (r1 - r0, len(cols), 3)).copy(),
                tuple(pal[1]),
                np.full((r1 - r0, len(cols)), rng.uniform(0, 1) * k),
            )
            joint[r0:r1, cols[: j + 1]] = 1
        joint[r0 : r0 + j + 1] = 1
    img *= (1 + k * (0.1 * fft_noise(rng, n, 0.8, 24) + 0.08 * fft_noise(rng, n, 2.5, 2, 16)))[..., None]
    return _lerp(img, tuple(pal[2]), joint)


def _gen_limewash(rng, n, m):
    """Limewashed wall: blotchy wash at 0.5-3 m, vertical drip streaks, flaking patches showing the
    undercoat (third colour), fine grain."""
    c0, c1, c2 = m.colours[:3]
    k = m.contrast
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.45 * k * fft_noise(rng, n, 3.0, 1, 12), 0, 1))
    img *= (
        1 + k * (0.12 * fft_noise(rng, n, 2.0, 2, 64, stretch=(1.0, 8.0)) + 0.06 * fft_noise(rng, n, 0.8, 32))
    )[..., None]
    flake = np.clip((fft_noise(rng, n, 2.0, 3, 48) - 1.4) * 3.0, 0, 1)
    return _lerp(img, c2, flake)


def _gen_boardform(rng, n, m):
    """Board-formed concrete: horizontal board imprints (16 per tile) of their own tone with grain along the
    boards, seams, tie holes, patches at the metre scale."""
    c0, c1, c2 = m.colours[:3]
    k = m.contrast
    t = (np.arange(n) + 0.5) / n
    board = np.minimum((t * 16).astype(int), 15)
    tone = rng.uniform(-1, 1, 16).astype(np.float32)[board][:, None] * np.ones((1, n), np.float32)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * k * tone, 0, 1))
    img *= (
        1
        + k * (0.08 * fft_noise(rng, n, 1.5, 2, 128, stretch=(8.0, 1.0)) + 0.1 * fft_noise(rng, n, 3.0, 1, 8))
    )[..., None]
    seam = np.clip(1.5 - np.minimum(np.mod(t * 16, 1), 1 - np.mod(t * 16, 1)) / 0.03, 0, 1)[
        :, None
    ] * np.ones((1, n))
    img = _lerp(img, c2, seam * 0.7)
    _, fx, fy = _cells(n, 4, 4)
    holes = np.hypot(fx - 0.5, fy - 0.5) < 0.05
    img[holes] = np.asarray(c2, np.float32) * 0.6
    return img


def _gen_leaves(rng, n, m):
    """Clipped foliage (hedges, topiary): leaves (Worley cells, ~4 cm at a 1.6 m tile) of varying tone, dark
    gaps, clumps of light and shade at 0.2-1 m."""
    c0, c1, c2 = m.colours[:3]
    cid, f1, _ = _worley(rng, n, 40, jitter=1.0)
    tone = rng.uniform(0, 1, 1600).astype(np.float32)[cid]
    img = _lerp(_rgb(c0, (n, n)), c1, tone * m.contrast)
    img *= np.clip(1.25 - 0.8 * f1, 0.4, 1.2)[..., None]
    img *= (1 + 0.35 * np.tanh(1.5 * fft_noise(rng, n, 2.5, 2, 16)))[..., None]
    return _lerp(img, c2, np.clip((f1 - 0.55) * 5, 0, 1))


def _gen_terrain(rng, n, m):
    """Far terrain (hills): a patchwork of fields / meadows / scrub (Voronoi, ~6 per tile side) in four
    tones, dark hedgerows between them, woods (dark noisy blobs)."""
    pal = _palette(m, 4)
    cid, f1, f2 = _worley(rng, n, 6, jitter=1.0)
    col = pal[rng.integers(0, 3, 36)][cid] * rng.uniform(0.8, 1.2, (36, 1)).astype(np.float32)[cid]
    img = col * (1 + 0.12 * fft_noise(rng, n, 1.5, 4, 64))[..., None]
    img = _lerp(img, tuple(pal[3]), _border(f1, f2, 0.05))
    wood = np.clip((fft_noise(rng, n, 2.5, 2, 24) - 0.9) * 2, 0, 1)
    return _lerp(img, tuple(pal[3] * 1.2), wood * (0.7 + 0.3 * (fft_noise(rng, n, 0.5, 64) > 0)))


def _gen_coffers(rng, n, m):
    """Coffered ceiling: a 4 x 4 grid of recessed panels (darker, bevelled rims), ribs of the first colour,
    stained plaster."""
    c0, c1, c2 = m.colours[:3]
    cid, fx, fy = _cells(n, 4, 4)
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * fft_noise(rng, n, 2.5, 1, 16), 0, 1) * 0.5)
    dx, dy = np.minimum(fx, 1 - fx), np.minimum(fy, 1 - fy)
    d = np.minimum(dx, dy)
    img = _lerp(img, c1, (d > 0.12).astype(np.float32) * 0.8)
    img = _lerp(img, c2, np.clip(1 - np.abs(d - 0.12) / 0.02, 0, 1))
    return (
        img
        * (1 + 0.08 * fft_noise(rng, n, 0.8, 32) + 0.1 * rng.uniform(-1, 1, 16).astype(np.float32)[cid])[
            ..., None
        ]
    )


def _gen_patina(rng, n, m):
    """Bronze with patina: metal tone, green-blue patina patches and vertical run-off streaks, dark
    pits."""
    c0, c1, c2 = m.colours[:3]
    img = _lerp(
        _rgb(c0, (n, n)), np.asarray(c0) * 0.6, np.clip(0.5 + 0.4 * fft_noise(rng, n, 2.0, 2, 48), 0, 1)
    )
    pat = np.clip(
        (fft_noise(rng, n, 2.5, 1, 24) + 0.4 * fft_noise(rng, n, 1.5, 2, 64, stretch=(1.0, 6.0))) * 0.9, 0, 1
    )
    img = _lerp(img, c1, pat * m.contrast)
    return _lerp(img, c2, np.clip((fft_noise(rng, n, 0.3, 64) - 2.0) * 2, 0, 1))


PLAYGROUND_GENERATORS = {
    "sand": _gen_sand,
    "gravel": _gen_gravel,
    "meadow": _gen_meadow,
    "clay": _gen_clay,
    "crazy": _gen_crazy,
    "mosaic_rings": functools.partial(_gen_mosaic, motif="rings"),
    "mosaic_waves": functools.partial(_gen_mosaic, motif="waves"),
    "hextiles": _gen_hextiles,
    "terrazzo": _gen_terrazzo,
    **{
        f"pattern_{k}": functools.partial(_gen_pattern, motif=k)
        for k in ("rings", "chevron", "stripes", "dots", "checker", "waves")
    },
    "rock": _gen_rock,
    "marble": _gen_marble,
    "ashlar": _gen_ashlar,
    "limewash": _gen_limewash,
    "boardform": _gen_boardform,
    "leaves": _gen_leaves,
    "terrain": _gen_terrain,
    "coffers": _gen_coffers,
    "patina": _gen_patina,
}


GENERATORS = {
    "asphalt": _gen_asphalt,
    "paving": _gen_paving,
    "slabs": functools.partial(_gen_paving, nx=4, ny=8, stagger=0.5, grout=0.04),
    "cobble": _gen_cobble,
    "brick": _gen_brick,
    "facade": _gen_facade,
    "facade_tall": functools.partial(_gen_facade, nwin=4, nfloor=4),
    "panel": _gen_panel,
    "grass": _gen_grass,
    "foliage": _gen_foliage,
    "bark": _gen_bark,
    "metal": _gen_metal,
    "paint": _gen_paint,
    "carpaint": _gen_carpaint,
    "glass": _gen_glass,
    "concrete": _gen_concrete,
    "wood": _gen_wood,
    "tiles": _gen_tiles,
    "carpet": _gen_carpet,
    "wallpaper": _gen_wallpaper,
    "plaster": _gen_plaster,
    "fabric": _gen_fabric,
    "books": _gen_books,
    "soil": _gen_soil,
    "clouds": _gen_clouds,
    "roadwear": _gen_roadwear,
    "laneslabs": _gen_laneslabs,
    "flags": _gen_flags,
    "cement": _gen_cement,
    "kerbstones": _gen_kerbstones,
    "setts": _gen_setts,
    **PLAYGROUND_GENERATORS,
}


# ------------------------------------------------------------------------------------------------- filtering


class FilteredTile:
    """Box-filtered lookup into a periodic tile via a summed-area table of the zero-mean tile tiled 2 x 2."""

    def __init__(self, tile: np.ndarray):
        n, _, c = tile.shape
        self.n, self.c = n, c
        mean = tile.reshape(-1, c).astype(np.float64).mean(0)  # float64: the zero-mean tile must sum to ~0
        self.mean = mean.astype(np.float32)
        base = np.zeros((n + 1, n + 1, c))
        base[1:, 1:] = (tile.astype(np.float64) - mean).cumsum(0).cumsum(1)
        # SAT of the 2 x 2 tiling from the tile's own (the total is 0 after removing the mean):
        # S(qy n + ry, qx n + rx) = S(ry, rx) + qy S(n, rx) + qx S(ry, n)
        ext = np.empty((2 * n + 1, 2 * n + 1, c))
        row = base[n : n + 1]  # S(n, x), (1, n + 1, c)
        col = base[:, n : n + 1]  # S(y, n), (n + 1, 1, c)
        for qy in (0, 1):
            for qx in (0, 1):
                ext[qy * n : qy * n + n + 1, qx * n : qx * n + n + 1] = base + qy * row + qx * col
        ext[2 * n, :] = 2 * ext[n, :]  # S(2n, x) = 2 S(n, x) (whole columns of two tiles)
        ext[:, 2 * n] = 2 * ext[:, n]
        ext[2 * n, 2 * n] = 0.0
        self.stride = 2 * n + 1
        self.sat = ext.astype(np.float32).reshape(-1, c)

    def box(self, u: np.ndarray, v: np.ndarray, hu: np.ndarray, hv: np.ndarray) -> np.ndarray:
        """Mean over ``[u - hu, u + hu] x [v - hv, v + hv]`` (texel units, any real u, v). Returns ``(M, C)``.

        Half-widths are clamped to [0.5, n/2] texels: at least bilinear-like, at most the tile mean.
        """
        return _box(self.sat, self.stride, self.n, np.zeros(len(u), np.int64), self.mean, u, v, hu, hv)


class Atlas:
    """The SATs of several materials in one array, so that one gather pass serves every hit of a frame."""

    def __init__(self, materials: list[Material] | tuple[Material, ...]):
        self.materials = tuple(materials)
        self.key = {m: i for i, m in enumerate(self.materials)}
        tiles = [FilteredTile(make_tile(m)) for m in materials]
        self.n, self.stride = TILE, 2 * TILE + 1
        size = self.stride**2
        self.sat = np.concatenate([t.sat for t in tiles]) if tiles else np.zeros((0, 3), np.float32)
        self.base = np.arange(len(tiles), dtype=np.int64) * size
        self.mean = np.stack([t.mean for t in tiles]) if tiles else np.zeros((0, 3), np.float32)
        self.tpm = np.array([TILE / m.size for m in materials], np.float64)

    def box(
        self, key: np.ndarray, u: np.ndarray, v: np.ndarray, hu: np.ndarray, hv: np.ndarray
    ) -> np.ndarray:
        """Albedo ``(M, 3)``: mean of material ``key`` over ``[u - hu, u + hu] x [v - hv, v + hv]``
        (metres)."""
        tpm = self.tpm[key]
        return _box(
            self.sat,
            self.stride,
            self.n,
            self.base[key],
            self.mean[key],
            u * tpm,
            v * tpm,
            hu * tpm,
            hv * tpm,
        )


def _box(sat, stride, n, base, mean, u, v, hu, hv):
    """Box means in texel units (see :meth:`FilteredTile.box`); ``base`` offsets each sample into an atlas."""
    hu = np.clip(hu, 0.5, n / 2).astype(np.float32)
    hv = np.clip(hv, 0.5, n / 2).astype(np.float32)
    x0 = np.asarray(u, np.float64) - hu
    y0 = np.asarray(v, np.float64) - hv
    # shift the box into the first tile (exact in float64, then float32 is plenty); x1 <= 2n since 2 hu <= n
    x0 = (x0 - np.floor(x0 * (1.0 / n)) * n).astype(np.float32)
    y0 = (y0 - np.floor(y0 * (1.0 / n)) * n).astype(np.float32)
    M = len(x0)
    xs = np.empty(4 * M, np.float32)
    ys = np.empty(4 * M, np.float32)
    xs[:M], xs[M : 2 * M] = x0, x0 + 2 * hu
    xs[2 * M : 3 * M], xs[3 * M :] = xs[:M], xs[M : 2 * M]
    ys[:M], ys[M : 2 * M] = y0, y0
    ys[2 * M :] = np.tile(y0 + 2 * hv, 2)
    j = np.minimum(xs.astype(np.int64), 2 * n - 1)
    i = np.minimum(ys.astype(np.int64), 2 * n - 1)
    a = (xs - j)[:, None]
    b = (ys - i)[:, None]
    idx = i * stride + j + np.tile(base, 4)
    s00, s01 = np.take(sat, idx, axis=0), np.take(sat, idx + 1, axis=0)
    s10, s11 = np.take(sat, idx + stride, axis=0), np.take(sat, idx + stride + 1, axis=0)
    top = s00 + (s01 - s00) * a
    F = (top + (s10 + (s11 - s10) * a - top) * b).reshape(4, M, -1)
    return mean + (F[3] - F[1] - F[2] + F[0]) / (4 * hu * hv)[:, None]


def make_tile(material: Material) -> np.ndarray:
    """The ``(TILE, TILE, 3)`` float32 albedo tile of a material; deterministic in the material's fields."""
    if material.kind not in GENERATORS:
        raise ValueError(f"unknown material kind {material.kind!r}; known: {sorted(GENERATORS)}")
    tile = GENERATORS[material.kind](_rng(material.kind, material.seed), TILE, material)
    return np.clip(tile, 0.0, 1.0).astype(np.float32)


@functools.lru_cache(maxsize=4)
def filtered_tile(material: Material) -> FilteredTile:
    """The (cached) filtered tile of one material (for lookups outside a scene atlas, e.g. clouds)."""
    return FilteredTile(make_tile(material))


def lookup(material: Material, u: np.ndarray, v: np.ndarray, hu: np.ndarray, hv: np.ndarray) -> np.ndarray:
    """Albedo ``(M, 3)`` of ``material`` at surface coordinates ``(u, v)`` metres, box half-widths ``hu, hv``
    metres.

    Without the macro modulation (see :func:`macro_factor`, applied once for all hits of a frame).
    """
    tpm = TILE / material.size
    return filtered_tile(material).box(u * tpm, v * tpm, hu * tpm, hv * tpm)


#: Macro field: a few plane waves (wavelengths 7-37 m, fixed directions and phases). Box filtering a plane
#: wave is exact and cheap: its amplitude is multiplied by sinc(k_u h_u) sinc(k_v h_v).
_MACRO_WAVES = ((7.3, 0.4, 0.0, 0.5), (17.0, 2.0, 2.1, 0.6), (37.0, 1.1, 4.0, 0.7))


def macro_factor(u: np.ndarray, v: np.ndarray, hu: np.ndarray, hv: np.ndarray, amp: np.ndarray) -> np.ndarray:
    """``(M, 1)`` brightness factor ``1 + amp m(u, v)`` of a low-frequency field that hides tile repetition.

    ``m`` has unit-ish std; each wave is box filtered over ``[u - hu, u + hu] x [v - hv, v + hv]``.
    """
    u = np.asarray(u, np.float64)
    v = np.asarray(v, np.float64)
    m = np.zeros(len(u), np.float32)
    for lam, ang, phase, a in _MACRO_WAVES:
        ku, kv = 2 * np.pi / lam * np.cos(ang), 2 * np.pi / lam * np.sin(ang)
        filt = np.sinc(ku * hu / np.pi) * np.sinc(kv * hv / np.pi)  # np.sinc(x) = sin(pi x) / (pi x)
        m += (a * filt * np.cos(ku * u + kv * v + phase)).astype(np.float32)
    return 1 + np.asarray(amp, np.float32)[:, None] * m[:, None]
