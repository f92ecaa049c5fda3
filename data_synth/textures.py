"""Procedural, periodic texture tiles and their footprint-filtered lookup.

A material's albedo is a periodic RGB tile (``TILE x TILE`` texels covering ``size`` metres) addressed by
surface coordinates in metres, which are functions of the 3D hit point only: a surface looks the same from
every frame.

Anti-aliasing: every lookup returns the *mean of the tile over an axis-aligned box* in texture space whose
size is the pixel footprint at that hit (from ray differentials, see :mod:`data_synth.render`). Box means come
from a summed-area table (SAT) of the zero-mean tile tiled 2x2, so a lookup costs 16 gathers whatever the
footprint, and far or grazing surfaces fade to their local mean instead of aliasing (PROTOTYPE.md: plain
textures aliased badly at distance). Boxes are at least one texel wide, which makes magnification behave like
bilinear interpolation.
"""

from __future__ import annotations

import functools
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
    fmax = n / 2 if fmax is None else fmax
    fy = np.fft.fftfreq(n)[:, None] * n * stretch[1]
    fx = np.fft.rfftfreq(n)[None, :] * n * stretch[0]
    f = np.sqrt(fx**2 + fy**2)
    amp = np.where((f >= fmin) & (f <= fmax), np.maximum(f, 1e-9) ** (-beta / 2), 0.0)
    spec = (rng.standard_normal(amp.shape) + 1j * rng.standard_normal(amp.shape)) * amp
    img = np.fft.irfft2(spec, s=(n, n))
    img -= img.mean()
    return (img / max(float(img.std()), 1e-12)).astype(np.float32)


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
    c0, c1, c2 = m.colours[:3]
    img = _lerp(_rgb(c0, (n, n)), c1, np.clip(0.5 + 0.4 * fft_noise(rng, n, 3.0, 1, 12) * m.contrast, 0, 1))
    img *= (1 + m.contrast * (0.25 * fft_noise(rng, n, 0.5, 40) + 0.12 * fft_noise(rng, n, 2, 4, 40)))[
        ..., None
    ]
    return _lerp(img, c2, np.clip(fft_noise(rng, n, 0.5, 40) - 1.5, 0, 1))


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


def _gen_clouds(rng, n, m):
    c0, c1 = m.colours[:2]
    c = fft_noise(rng, n, 3.5, 1, 32)
    return _lerp(_rgb(c0, (n, n)), c1, np.clip((c + 0.3) * 0.6 * m.contrast, 0, 1))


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
