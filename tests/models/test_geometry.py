"""The axis-angle -> transform the pose network uses (``ops.camera.pose_to_matrix``) against the reference.

Kept here, beside ``tests/ops``, because the pose network's zero-initialised head starts at exactly zero
rotation: the identity must be exact there and the gradient finite and correct.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minidepthcl.models.pose import pose_to_matrix
from minidepthcl.reference import camera as ref


def axisangles(rng: np.random.Generator) -> np.ndarray:
    """Rotation vectors at every magnitude that matters: zero, the Taylor branch, its edge, large."""
    directions = rng.normal(size=(12, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    angles = np.array([0.0, 1e-9, 1e-6, 5e-5, 1e-4, 2e-4, 1e-3, 0.01, 0.3, 1.0, 2.5, 3.1])
    return directions * angles[:, None]


@pytest.mark.parametrize("invert", [False, True])
def test_matches_reference_float64(invert):
    rng = np.random.default_rng(0)
    w = axisangles(rng)
    t = rng.normal(size=(len(w), 3))
    T = pose_to_matrix(torch.from_numpy(w), torch.from_numpy(t), invert=invert).numpy()
    np.testing.assert_allclose(T, ref.pose_to_matrix(w, t, invert=invert), rtol=0, atol=1e-12)
    R = T[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)


def test_zero_rotation_is_exact_identity_with_finite_gradient():
    w = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    t = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    T = pose_to_matrix(w, t, invert=True)
    assert torch.equal(T, torch.eye(4, dtype=torch.float64).expand(2, 4, 4))
    (T * torch.arange(16.0, dtype=torch.float64).view(4, 4)).sum().backward()
    assert torch.isfinite(w.grad).all() and torch.isfinite(t.grad).all()
    assert w.grad.abs().sum() > 0  # dR/dw at 0 is the skew generator, not zero


@pytest.mark.parametrize("invert", [False, True])
@pytest.mark.parametrize("scale", [0.0, 1e-7, 0.5])
def test_gradcheck_including_zero(invert, scale):
    gen = torch.Generator().manual_seed(1)
    w = (scale * torch.randn(3, 3, generator=gen, dtype=torch.float64)).requires_grad_()
    t = torch.randn(3, 3, generator=gen, dtype=torch.float64).requires_grad_()
    assert torch.autograd.gradcheck(lambda a, b: pose_to_matrix(a, b, invert=invert), (w, t))


def test_float32_is_close_to_reference():
    rng = np.random.default_rng(2)
    w, t = axisangles(rng), rng.normal(size=(12, 3))
    T = pose_to_matrix(torch.from_numpy(w).float(), torch.from_numpy(t).float())
    assert T.dtype == torch.float32
    np.testing.assert_allclose(T.numpy(), ref.pose_to_matrix(w, t), atol=1e-6)
