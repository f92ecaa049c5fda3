"""Sequence files: deterministic bytes, no pickle, clear errors for missing / corrupt / malformed files."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from data_synth import DataSynthError, load_sequence, render_sequence
from data_synth.io import KEYS, save_sequence, sha256_file


def test_roundtrip(tmp_path, tiny):
    seq = tiny("kitti")
    sha = save_sequence(tmp_path / "a.npz", seq)
    assert sha == sha256_file(tmp_path / "a.npz")
    back = load_sequence(tmp_path / "a.npz", sha256=sha)
    assert set(back) == set(KEYS)
    for k in KEYS:
        np.testing.assert_array_equal(back[k], seq[k])
        assert back[k].dtype == seq[k].dtype
    with np.load(tmp_path / "a.npz", allow_pickle=False) as z:  # plain npz, no pickle needed
        assert set(z.files) == set(KEYS)


def test_byte_identical_renders(tmp_path):
    """Same (domain, seed, split, index, size, frames) => the same bytes, twice, at different times."""
    a = render_sequence("vkitti2", seed=3, split="train", index=1, size=(16, 48), frames=3)
    b = render_sequence("vkitti2", seed=3, split="train", index=1, size=(16, 48), frames=3)
    sa, sb = save_sequence(tmp_path / "a.npz", a), save_sequence(tmp_path / "b.npz", b)
    assert sa == sb
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    c = render_sequence("vkitti2", seed=4, split="train", index=1, size=(16, 48), frames=3)
    assert save_sequence(tmp_path / "c.npz", c) != sa  # and the seed matters


def test_streams_are_independent():
    a = render_sequence("nyuv2", seed=0, split="train", index=0, size=(16, 48), frames=2)
    b = render_sequence("nyuv2", seed=0, split="test", index=0, size=(16, 48), frames=2)
    c = render_sequence("nyuv2", seed=0, split="train", index=1, size=(16, 48), frames=2)
    assert not np.array_equal(a["poses"], b["poses"]) and not np.array_equal(a["poses"], c["poses"])


def test_missing_file(tmp_path):
    with pytest.raises(DataSynthError, match="no such sequence file"):
        load_sequence(tmp_path / "nope.npz")


def test_corrupt_file(tmp_path, tiny):
    p = tmp_path / "a.npz"
    save_sequence(p, tiny("kitti"))
    data = bytearray(p.read_bytes())
    p.write_bytes(bytes(data[: len(data) // 2]))  # truncated
    with pytest.raises(DataSynthError, match="corrupt or unreadable"):
        load_sequence(p)
    p.write_bytes(b"not a zip at all")
    with pytest.raises(DataSynthError, match="corrupt or unreadable"):
        load_sequence(p)


def test_hash_mismatch(tmp_path, tiny):
    p = tmp_path / "a.npz"
    sha = save_sequence(p, tiny("kitti"))
    data = bytearray(p.read_bytes())
    data[-100] ^= 0xFF
    p.write_bytes(bytes(data))
    with pytest.raises(DataSynthError, match="sha256 mismatch"):
        load_sequence(p, sha256=sha)


def _write_npz(path, arrays, allow_pickle=False):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for k, v in arrays.items():
            b = io.BytesIO()
            np.lib.format.write_array(b, v, allow_pickle=allow_pickle)
            zf.writestr(f"{k}.npy", b.getvalue())
    path.write_bytes(buf.getvalue())


def test_malformed_files(tmp_path, tiny):
    seq = dict(tiny("kitti"))
    p = tmp_path / "m.npz"
    _write_npz(p, {k: v for k, v in seq.items() if k != "poses"})
    with pytest.raises(DataSynthError, match=r"missing arrays \['poses'\]"):
        load_sequence(p)
    _write_npz(p, {**seq, "depth": seq["depth"][:, :-1]})
    with pytest.raises(DataSynthError, match="depth must be"):
        load_sequence(p)
    bad = seq["poses"].copy()
    bad[0, :3, :3] *= 2
    _write_npz(p, {**seq, "poses": bad})
    with pytest.raises(DataSynthError, match="rigid"):
        load_sequence(p)
    _write_npz(p, {**seq, "rgb": seq["rgb"].astype(np.float32)})
    with pytest.raises(DataSynthError, match="rgb must be uint8"):
        load_sequence(p)
    _write_npz(p, {**seq, "meta": np.array([{"a": 1}], dtype=object)}, allow_pickle=True)
    with pytest.raises(DataSynthError, match="corrupt or unreadable"):  # object arrays need pickle: refused
        load_sequence(p)
