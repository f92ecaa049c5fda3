"""render_dataset: layout, manifest, caching, corruption detection, worker-count independence, bad
arguments."""

from __future__ import annotations

import json
import os
import sys

import pytest

import data_synth
import data_synth.dataset as ds
from data_synth import DataSynthError, load_manifest, load_sequence, render_dataset, verify_dataset

SMALL = {"size": (16, 48), "n_train": 2, "n_test": 1, "frames": 3}


def test_layout_manifest_and_cache(tmp_path, monkeypatch):
    m = render_dataset(tmp_path, ["kitti", "nyuv2"], workers=1, **SMALL)
    assert m == load_manifest(tmp_path)
    for d in ("kitti", "nyuv2"):
        e = m["domains"][d]
        assert e["params"]["seed"] == 0 and e["params"]["size"] == [16, 48] and e["n_train"] == 2
        assert e["params"]["generator_version"] == data_synth.GENERATOR_VERSION
        assert sorted(e["files"]) == ["test/seq_0000.npz", "train/seq_0000.npz", "train/seq_0001.npz"]
        for rel, info in e["files"].items():
            seq = load_sequence(tmp_path / d / rel, sha256=info["sha256"])
            assert seq["rgb"].shape == (3, 16, 48, 3)
    assert verify_dataset(tmp_path) == []

    def boom(*a, **k):
        raise AssertionError("rendered although cached")

    monkeypatch.setattr(ds, "render_sequence", boom)
    assert render_dataset(tmp_path, ["kitti", "nyuv2"], workers=1, **SMALL) == m  # all cached


def test_corruption_is_detected_and_repaired(tmp_path):
    m = render_dataset(tmp_path, ["vkitti2"], workers=1, **SMALL)
    p = tmp_path / "vkitti2" / "train" / "seq_0001.npz"
    good = p.read_bytes()
    p.write_bytes(good[:-10] + b"0123456789")
    problems = verify_dataset(tmp_path)
    assert len(problems) == 1 and "seq_0001.npz" in problems[0] and "sha256" in problems[0]
    m2 = render_dataset(tmp_path, ["vkitti2"], workers=1, **SMALL)  # re-rendered, identical bytes
    assert p.read_bytes() == good and m2 == m and verify_dataset(tmp_path) == []


def test_params_change_rerenders_and_prunes(tmp_path):
    render_dataset(tmp_path, ["vkitti2"], workers=1, **SMALL)
    m = render_dataset(tmp_path, ["vkitti2"], workers=1, **{**SMALL, "n_train": 1, "seed": 5})
    assert sorted(m["domains"]["vkitti2"]["files"]) == ["test/seq_0000.npz", "train/seq_0000.npz"]
    assert not (tmp_path / "vkitti2" / "train" / "seq_0001.npz").exists()
    assert m["domains"]["vkitti2"]["params"]["seed"] == 5


@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="needs 2 cores for a process pool")
def test_worker_count_does_not_matter(tmp_path):
    a = render_dataset(tmp_path / "a", ["kitti", "cityscapes"], workers=1, **SMALL)
    b = render_dataset(tmp_path / "b", ["kitti", "cityscapes"], workers=2, **SMALL)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"domains": ["vkitti2", "carla"]}, "unknown domain 'carla'; valid domains: vkitti2, kitti"),
        ({"size": (50, 160)}, "multiples of 16"),
        ({"n_train": 0}, "n_train"),
        ({"n_test": -1}, "n_test"),
        ({"frames": 2}, "frames"),
        ({"workers": 0}, "workers"),
        ({"seed": -1}, "seed"),
        ({"domains": []}, "at least one"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, match):
    args = {"domains": ["vkitti2"], **SMALL, **kwargs}
    with pytest.raises(ValueError, match=match):
        render_dataset(tmp_path, **args)
    assert not (tmp_path / "manifest.json").exists()


@pytest.mark.skipif(sys.platform == "win32" or os.geteuid() == 0, reason="root can write anywhere")
def test_unwritable_root(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OSError, match="not writable"):
            render_dataset(ro / "data", ["vkitti2"], workers=1, **SMALL)
    finally:
        ro.chmod(0o700)


def test_unwritable_root_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(OSError, match="not writable"):
        render_dataset(f, ["vkitti2"], workers=1, **SMALL)


def test_bad_manifest_is_replaced(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DataSynthError, match="unreadable manifest"):
        load_manifest(tmp_path)
    m = render_dataset(tmp_path, ["vkitti2"], workers=1, **SMALL)
    assert load_manifest(tmp_path) == m
