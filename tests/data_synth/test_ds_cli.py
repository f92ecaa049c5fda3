"""``python -m data_synth``: exit codes and one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "data_synth", *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_render_preview_verify(tmp_path):
    out = tmp_path / "data"
    r = run(
        "render",
        "--domains",
        "vkitti2",
        "nyuv2",
        "--size",
        "16x48",
        "--n-train",
        "1",
        "--n-test",
        "1",
        "--frames",
        "3",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "vkitti2: 2 rendered, 0 cached" in r.stderr
    assert (out / "manifest.json").is_file() and (out / "nyuv2" / "test" / "seq_0000.npz").is_file()
    png = tmp_path / "p.png"
    r = run("preview", "--root", str(out), "--out", str(png))
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run("verify", "--root", str(out)).returncode == 0
    f = out / "vkitti2" / "train" / "seq_0000.npz"
    f.write_bytes(f.read_bytes()[:-5] + b"xxxxx")
    r = run("verify", "--root", str(out))
    assert r.returncode == 1 and "sha256 mismatch" in r.stderr


@pytest.mark.parametrize(
    "args, message",
    [
        (
            ["render", "--domains", "carla", "--out", "X"],
            "unknown domain 'carla'; valid domains: vkitti2, kitti",
        ),
        (["render", "--size", "50x160", "--out", "X"], "multiples of 16"),
        (["render", "--size", "big", "--out", "X"], "expected HxW"),
        (["render", "--n-train", "0", "--out", "X"], "n_train"),
        (["render", "--frames", "-3", "--out", "X"], "frames"),
        (["render", "--domains", "kitti"], "--out"),
        (["render", "--out", "/proc/data_synth_cannot_write_here"], "not writable"),
        (["preview", "--root", "NOPE", "--out", "x.png"], "no manifest"),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_bad_arguments(args, message, tmp_path):
    args = [a.replace("X", str(tmp_path / "d")) for a in args]
    r = run(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("data_synth: error:") and message in lines[0], r.stderr
    assert "Traceback" not in r.stderr
