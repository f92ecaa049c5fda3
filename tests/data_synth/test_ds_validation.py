"""The validation split: its own scenes, and train / test files byte for byte as they were without it."""

from __future__ import annotations

import pytest

from data_synth import load_sequence, render_dataset, verify_dataset
from data_synth.io import sha256_file
from tests.data_synth.test_ds_playground import _platform, digest

SMALL = {"size": (16, 48), "n_train": 2, "n_test": 1, "frames": 3, "workers": 1}
DOMAINS = ["kitti", "nyuv2"]

#: Array digests (test_ds_playground.digest) of this render made by the code before the validation split
#: existed (commit 036fa06), on the platform below.
BEFORE_VAL = {
    "kitti/test/seq_0000.npz": "982a76059e9482353dcb60d332e57ae912a1e6ec28bab925ee058b1e3352d5ab",
    "kitti/train/seq_0000.npz": "b2f4fd9949fbb722087298c4815b9655f551f82309f5c4880c7ecb5939a215d6",
    "kitti/train/seq_0001.npz": "1e1243030741fbd89f7883e5a24b5b268e6dab3aada255cd6bb5650716720892",
    "nyuv2/test/seq_0000.npz": "d8b0dd9d577ee395ee0e2abe2bbc23e3c62d635c6996523bebe35a64e698f8e5",
    "nyuv2/train/seq_0000.npz": "1be2c66ea6195cdfd10940c6124a59a57a87f3c9211c3ded4b9b6c0c7fc7edd4",
    "nyuv2/train/seq_0001.npz": "f75874357893f83999794370c943c32ba461af0b6df2d004bb8ab2235bcedd7e",
}
#: Where the digests were recorded (AVX2), and where they have been seen to hold as well (an AVX-512 EPYC,
#: 2026-12-24); on any other platform the test skips (float32 transcendentals and OpenCV may round otherwise).
BEFORE_VAL_PLATFORMS = (
    "numpy 2.4.6, opencv 5.1.0, x86_64, AVX2",
    "numpy 2.4.6, opencv 5.1.0, x86_64, AVX512_SKX",
)


@pytest.fixture(scope="module")
def roots(tmp_path_factory):
    without = tmp_path_factory.mktemp("without")
    with_val = tmp_path_factory.mktemp("with")
    return (
        render_dataset(without, DOMAINS, **SMALL),
        without,
        render_dataset(with_val, DOMAINS, n_val=2, **SMALL),
        with_val,
    )


def test_train_and_test_files_identical_with_and_without_val(roots):
    m0, r0, m1, r1 = roots
    for d in DOMAINS:
        files0, files1 = m0["domains"][d]["files"], m1["domains"][d]["files"]
        assert sorted(files1) == sorted([*files0, "val/seq_0000.npz", "val/seq_0001.npz"])
        for rel in files0:  # same bytes on disk, and the manifest says so
            assert sha256_file(r1 / d / rel) == sha256_file(r0 / d / rel) == files1[rel]["sha256"]
        assert m1["domains"][d]["n_val"] == 2 and m0["domains"][d]["n_val"] == 0
    assert verify_dataset(r1) == []


def test_val_scenes_are_their_own(roots):
    _, _, m1, r1 = roots
    for d in DOMAINS:
        seqs = {rel: load_sequence(r1 / d / rel) for rel in m1["domains"][d]["files"]}
        digests = {rel: digest(s) for rel, s in seqs.items()}
        assert len(set(digests.values())) == len(digests)  # no val sequence repeats a train / test one
        for rel, s in seqs.items():
            if rel.startswith("val/"):
                assert '"split": "val"' in str(s["meta"])
                # a different scene, not a re-noised copy: the camera path differs
                assert all(
                    abs(s["poses"] - o["poses"]).max() > 1e-3
                    for r, o in seqs.items()
                    if not r.startswith("val/")
                )


def test_train_and_test_unchanged_since_before_val(roots):
    if _platform() not in BEFORE_VAL_PLATFORMS:
        pytest.skip(f"digests checked on {' and '.join(BEFORE_VAL_PLATFORMS)}, this is {_platform()}")
    _, _, m1, r1 = roots
    got = {
        f"{d}/{rel}": digest(load_sequence(r1 / d / rel))
        for d in DOMAINS
        for rel in m1["domains"][d]["files"]
    }
    assert {k: v for k, v in got.items() if "/val/" not in k} == BEFORE_VAL


def test_n_val_validated(tmp_path):
    with pytest.raises(ValueError, match="n_val"):
        render_dataset(tmp_path, ["kitti"], n_val=-1, **SMALL)
