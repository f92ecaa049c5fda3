"""PoseNet: zero-init identity, pair order and inversion semantics, batching, learned intrinsics."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from minidepthcl.models.intrinsics import IntrinsicsHead
from minidepthcl.models.pose import PoseNet, PoseOutput
from minidepthcl.reference.camera import pose_to_matrix as ref_pose_to_matrix

H, W = 48, 160


def frames(batch: int = 2, sources: int = 2, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return torch.rand(batch, 3, H, W, generator=gen), torch.rand(batch, sources, 3, H, W, generator=gen)


def test_zero_init_gives_exact_identity():
    torch.manual_seed(0)
    net = PoseNet(18, width=0.125)
    target, sources = frames()
    T, K = net.predict_transforms(target, sources)
    assert T.shape == (2, 2, 4, 4) and K is None
    assert torch.equal(T, torch.eye(4).expand(2, 2, 4, 4))
    a, t, K = net(target, sources[:, 0])
    assert a.shape == t.shape == (2, 3) and torch.equal(a, torch.zeros(2, 3)) and K is None


def test_forward_feeds_first_then_second_along_channels(monkeypatch):
    net = PoseNet(18, width=0.125)
    seen = []
    real = net.encoder.forward
    monkeypatch.setattr(net.encoder, "forward", lambda x: seen.append(x) or real(x))
    first, second = torch.rand(1, 3, H, W), torch.rand(1, 3, H, W)
    net(first, second)
    assert torch.equal(seen[0], torch.cat([first, second], dim=1))


def _mock(net: PoseNet, monkeypatch) -> list[tuple[float, float]]:
    """Replace ``net.forward`` by a function of the frames' means, so every T can be predicted by hand.

    Frame k of the batch is constant ``value``; the mock's pose for (first, second) is axis-angle
    ``0.3 (f, s, f s)`` and translation ``(f, s, 1)`` with f, s the two frames' values; K's fx is ``f + s``.
    """
    calls = []

    def fake(first: torch.Tensor, second: torch.Tensor) -> PoseOutput:
        f, s = first.mean(dim=(1, 2, 3)), second.mean(dim=(1, 2, 3))
        calls.append((first.shape[0], second.shape[0]))
        K = torch.eye(3, dtype=f.dtype).repeat(len(f), 1, 1)
        K[:, 0, 0] = f + s
        return PoseOutput(
            0.3 * torch.stack([f, s, f * s], -1), torch.stack([f, s, torch.ones_like(f)], -1), K
        )

    monkeypatch.setattr(net, "forward", fake)
    return calls


def _expected(f: float, s: float, invert: bool) -> np.ndarray:
    return ref_pose_to_matrix(0.3 * np.array([[f, s, f * s]]), np.array([[f, s, 1.0]]), invert=invert)[0]


def _constant_frames() -> tuple[torch.Tensor, torch.Tensor, list[tuple[float, float, float]]]:
    values = [(0.5, 0.2, 0.8), (0.4, 0.1, 0.9)]  # per sample: (I_t, I_{t-1}, I_{t+1})

    def full(v: float) -> torch.Tensor:
        return torch.full((3, H, W), v, dtype=torch.float64)

    target = torch.stack([full(v[0]) for v in values])
    sources = torch.stack([torch.stack([full(v[1]), full(v[2])]) for v in values])
    return target, sources, values


@pytest.mark.parametrize(
    ("pair_order", "invert_past"), [("temporal", True), ("temporal", False), ("target_first", True)]
)
def test_pair_order_and_inversion_semantics(monkeypatch, pair_order, invert_past):
    net = PoseNet(18, width=0.125, pair_order=pair_order, invert_past=invert_past)
    calls = _mock(net, monkeypatch)
    target, sources, values = _constant_frames()
    T, K = net.predict_transforms(target, sources)
    assert calls == [(4, 4)]  # both sources of both samples in one batched call
    for b, (vt, vprev, vnext) in enumerate(values):
        if pair_order == "temporal":
            # t-1: the pair (I_{t-1}, I_t) predicts T_{t<-(t-1)}, inverted to T_{(t-1)<-t}
            want_prev = _expected(vprev, vt, invert=invert_past)
            want_next = _expected(vt, vnext, invert=False)  # t+1: (I_t, I_{t+1}) is T_{(t+1)<-t}
        else:
            want_prev, want_next = _expected(vt, vprev, False), _expected(vt, vnext, False)
        np.testing.assert_allclose(T[b, 0].numpy(), want_prev, rtol=0, atol=1e-12)
        np.testing.assert_allclose(T[b, 1].numpy(), want_next, rtol=0, atol=1e-12)
        assert abs(K[b, 0, 0].item() - (2 * vt + vprev + vnext) / 2) < 1e-12  # mean over the 2 pairs


def test_temporal_past_transform_is_inverse_of_raw_prediction(monkeypatch):
    net = PoseNet(18, width=0.125)
    _mock(net, monkeypatch)
    target, sources, _ = _constant_frames()
    T = net.predict_transforms(target, sources).T
    a, t, _ = net(sources[:, 0], target)
    raw = torch.from_numpy(ref_pose_to_matrix(a.numpy(), t.numpy()))
    torch.testing.assert_close(T[:, 0] @ raw, torch.eye(4, dtype=torch.float64).expand(2, 4, 4))


def test_four_sources_first_half_past(monkeypatch):
    net = PoseNet(18, width=0.125)
    _mock(net, monkeypatch)
    vals = (0.1, 0.3, 0.7, 0.9)  # t-2, t-1, t+1, t+2 around I_t = 0.5
    target = torch.full((1, 3, H, W), 0.5, dtype=torch.float64)
    sources = torch.stack([torch.full((3, H, W), v, dtype=torch.float64) for v in vals])[None]
    T = net.predict_transforms(target, sources).T
    for k, v in enumerate(vals):
        want = _expected(v, 0.5, True) if k < 2 else _expected(0.5, v, False)
        np.testing.assert_allclose(T[0, k].numpy(), want, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="even number of sources"):
        net.predict_transforms(target, sources[:, :3])


def test_batched_pairs_equal_separate_calls():
    torch.manual_seed(0)
    net = PoseNet(18, width=0.125, zero_init=False, rotation_scale=0.5, translation_scale=0.5).eval()
    target, sources = frames(batch=3)
    T, _ = net.predict_transforms(target, sources)
    with torch.no_grad():
        a0, t0, _ = net(sources[:, 0], target)
        a1, t1, _ = net(target, sources[:, 1])
    np.testing.assert_allclose(
        T[:, 0].detach().numpy(), ref_pose_to_matrix(a0.numpy(), t0.numpy(), True), atol=1e-5
    )
    np.testing.assert_allclose(
        T[:, 1].detach().numpy(), ref_pose_to_matrix(a1.numpy(), t1.numpy()), atol=1e-5
    )
    assert not torch.allclose(T[:, 0], torch.eye(4))


def test_output_scales():
    torch.manual_seed(0)
    big = PoseNet(18, width=0.125, zero_init=False, rotation_scale=1.0, translation_scale=1.0).eval()
    small = PoseNet(18, width=0.125, zero_init=False, rotation_scale=0.01, translation_scale=0.1).eval()
    small.load_state_dict(big.state_dict())
    x, y = torch.rand(2, 3, H, W), torch.rand(2, 3, H, W)
    with torch.no_grad():
        (a1, t1, _), (a2, t2, _) = big(x, y), small(x, y)
    torch.testing.assert_close(a2, 0.01 * a1)
    torch.testing.assert_close(t2, 0.1 * t1)


def test_learned_intrinsics_formula_and_shapes():
    torch.manual_seed(0)
    net = PoseNet(18, width=0.125, zero_init=False, learn_intrinsics=True)
    x, y = torch.rand(2, 3, H, W), torch.rand(2, 3, H, W)
    _, _, K = net(x, y)
    feats = net.encoder(torch.cat([x, y], dim=1))[-1]
    raw = net.intrinsics.conv(feats.mean(dim=(2, 3), keepdim=True)).flatten(1)
    want = torch.zeros(2, 3, 3)
    want[:, 0, 0] = F.softplus(raw[:, 0]) * W  # fx scales with the width ...
    want[:, 1, 1] = F.softplus(raw[:, 1]) * H  # ... fy with the height (the authors' code: both with W)
    want[:, 0, 2] = (raw[:, 2] + 0.5) * W
    want[:, 1, 2] = (raw[:, 3] + 0.5) * H
    want[:, 2, 2] = 1.0
    torch.testing.assert_close(K, want)
    target, sources = frames()
    T, K = net.predict_transforms(target, sources)
    assert T.shape == (2, 2, 4, 4) and K.shape == (2, 3, 3)


def test_intrinsics_init():
    head = IntrinsicsHead(16, init=(0.58, 0.58 * W / H))
    K = head(torch.rand(3, 16, 2, 5), H, W)
    want = torch.tensor([[0.58 * W, 0, 0.5 * W], [0, 0.58 * W, 0.5 * H], [0, 0, 1]])
    torch.testing.assert_close(K, want.expand(3, 3, 3))  # square pixels, centred, the same for every sample
    K = IntrinsicsHead(16)(torch.rand(1, 16, 2, 5), H, W)
    torch.testing.assert_close(K[0, :2, :2].diagonal(), torch.tensor([np.log(2) * W, np.log(2) * H]).float())
    with pytest.raises(ValueError, match="intrinsics_init"):
        IntrinsicsHead(16, init=(0.5, -1.0))


def test_bad_arguments_and_inputs():
    with pytest.raises(ValueError, match="pair_order"):
        PoseNet(18, 0.125, pair_order="source_first")
    with pytest.raises(ValueError, match="translation_scale"):
        PoseNet(18, 0.125, translation_scale=0.0)
    net = PoseNet(18, 0.125)
    target, sources = frames()
    with pytest.raises(ValueError, match=r"sources: expected 5 dimensions"):
        net.predict_transforms(target, sources[:, 0])
    with pytest.raises(ValueError, match=r"sources: dimension 0 \(B\) is 1, expected 2"):
        net.predict_transforms(target, sources[:1])
    with pytest.raises(ValueError, match=r"second: dimension 3 \(W\)"):
        net(target, target[..., :80])
