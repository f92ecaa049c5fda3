"""Shared pieces of the reference tests: hypothesis settings and random inputs built from a seed.

Inputs are drawn from a NumPy generator seeded by hypothesis, so that examples stay small to describe (a seed
and a few sizes) and every run is reproducible (``derandomize=True``, no example database).
"""

from __future__ import annotations

import numpy as np
from hypothesis import settings
from hypothesis import strategies as st

#: Property tests: moderate example counts (the machine is shared), no deadline, reproducible.
PROPERTY = settings(max_examples=30, deadline=None, derandomize=True, database=None)
#: For the slower properties (view synthesis on several scales, torch comparisons).
FEW = settings(max_examples=15, deadline=None, derandomize=True, database=None)

seeds = st.integers(min_value=0, max_value=2**32 - 1)
sizes = st.integers(min_value=2, max_value=6)


def random_K(rng: np.random.Generator, batch: int, height: int, width: int, skew: bool = False) -> np.ndarray:
    """Plausible pinhole intrinsics for an ``height x width`` image: focal 0.5-2 W, principal point inside."""
    K = np.zeros((batch, 3, 3))
    K[:, 0, 0] = rng.uniform(0.5, 2.0, batch) * width
    K[:, 1, 1] = rng.uniform(0.5, 2.0, batch) * width
    K[:, 0, 2] = rng.uniform(0, width - 1, batch)
    K[:, 1, 2] = rng.uniform(0, height - 1, batch)
    if skew:
        K[:, 0, 1] = rng.uniform(-0.1, 0.1, batch) * width
    K[:, 2, 2] = 1.0
    return K


def random_rotvec(rng: np.random.Generator, batch: int, max_angle: float = np.pi) -> np.ndarray:
    """Rotation vectors with uniformly random axes and angles in [0, max_angle]."""
    axis = rng.normal(size=(batch, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return axis * rng.uniform(0, max_angle, (batch, 1))


def random_pose(rng: np.random.Generator, batch: int) -> np.ndarray:
    """``(batch, 4, 4)`` rigid transforms with rotations up to pi and translations up to 2 m."""
    from minidepthcl.reference.camera import pose_to_matrix

    return pose_to_matrix(random_rotvec(rng, batch), rng.uniform(-2, 2, (batch, 3)))
