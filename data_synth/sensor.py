"""Camera response: exposure, vignetting, blur, colour cast, tone curve, noise, quantisation.

Blur, vignetting, exposure and colour are applied at the output resolution (so a 'real' domain looks real at
48 x 160 too). Noise is specified at the 192 x 640 reference size and scaled like averaging pixels would scale
it (std x sqrt(H W / (192 640)): x 0.25 at 48 x 160), so a small image is as clean as a downsampled photo and
the photometric loss still works on it. Clean domains use :data:`CLEAN`: tone curve and quantisation only.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class SensorSpec:
    noise: float = 0.0  # read-noise std at 192 x 640, display units [0, 1]
    shot: float = 0.0  # signal-dependent std at 192 x 640: shot * sqrt(y)
    blur: float = 0.0  # gaussian sigma in output pixels
    vignetting: float = 0.0  # relative light loss at the image corners
    exposure_jitter: float = 0.0  # std of the per-frame gain (AR(1), rho = 0.7)
    cast: Vec = (1.0, 1.0, 1.0)  # white balance of the domain
    cast_jitter: float = 0.0  # per-sequence random white-balance change
    shoulder: float = 0.3  # tone-curve compression (0 = linear + clip)
    saturation: float = 1.0


CLEAN = SensorSpec(shoulder=0.15, saturation=1.15)

SENSORS: dict[str, SensorSpec] = {
    "vkitti2": CLEAN,
    "kitti": SensorSpec(0.01, 0.012, 0.5, 0.25, 0.02, (1.05, 1.0, 0.9), 0.03, 1.0, 0.85),
    "nyuv2": SensorSpec(0.014, 0.016, 0.6, 0.3, 0.025, (1.08, 1.0, 0.82), 0.04, 0.8, 0.9),
    "cityscapes": SensorSpec(0.007, 0.01, 0.4, 0.2, 0.015, (0.95, 1.0, 1.07), 0.02, 1.4, 0.8),
    "ddad": SensorSpec(0.007, 0.01, 0.45, 0.2, 0.015, (1.02, 1.0, 0.96), 0.02, 1.2, 1.0),
    # pretraining: mild noise and vignetting, a small white-balance change per sequence, no blur or jitter
    "playground": SensorSpec(0.004, 0.006, 0.0, 0.08, 0.0, (1.0, 1.0, 1.0), 0.03, 0.6, 1.05),
}


@dataclass
class SensorState:
    """Per-sequence draws: white balance and the exposure random walk."""

    cast: np.ndarray
    gains: np.ndarray  # (T,)


def sensor_state(spec: SensorSpec, frames: int, rng: np.random.Generator) -> SensorState:
    cast = np.asarray(spec.cast) * (1 + spec.cast_jitter * rng.standard_normal(3))
    g = np.zeros(frames)
    e = rng.standard_normal(frames) * spec.exposure_jitter
    for t in range(frames):
        g[t] = (0.7 * g[t - 1] if t else 0.0) + np.sqrt(1 - 0.49) * e[t]
    return SensorState(cast.astype(np.float32), (1 + g).astype(np.float32))


@functools.lru_cache(maxsize=8)
def vignette(height: int, width: int, strength: float) -> np.ndarray:
    """``(H, W)`` relative illumination, 1 at the centre, ``1 - strength`` at the corners (cos^4-like)."""
    v, u = np.meshgrid(np.linspace(-1, 1, height), np.linspace(-1, 1, width), indexing="ij")
    r2 = (u**2 + v**2) / 2
    return (1 - strength * r2 * (2 - r2)).astype(np.float32)


def expose(
    radiance: np.ndarray,
    spec: SensorSpec,
    state: SensorState,
    frame: int,
    exposure: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """Linear radiance ``(H, W, 3)`` -> uint8 sRGB-like image ``(H, W, 3)``."""
    H, W, _ = radiance.shape
    x = radiance * np.float32(exposure * state.gains[frame])
    if spec.vignetting:
        x = x * vignette(H, W, spec.vignetting)[..., None]
    if spec.blur:
        x = cv2.GaussianBlur(x, (0, 0), spec.blur, borderType=cv2.BORDER_REFLECT)
    x = x * state.cast
    if spec.saturation != 1.0:
        lum = x.mean(-1, keepdims=True)
        x = lum + (x - lum) * np.float32(spec.saturation)
    x = np.clip(x, 0, None)
    if spec.shoulder > 0:
        a = np.float32(spec.shoulder)
        x = (1 - np.exp(-a * x)) / (1 - np.exp(-a))
    y = np.clip(x, 0, 1) ** np.float32(1 / 2.2)
    if spec.noise or spec.shot:
        scale = np.float32(np.sqrt(H * W / (192 * 640)))
        sigma = (spec.noise + spec.shot * np.sqrt(y)) * scale
        y = y + sigma * rng.standard_normal(y.shape).astype(np.float32)
    return np.clip(np.round(y * 255), 0, 255).astype(np.uint8)
