"""benchmarks/intrinsics_error.py on a learned-K smoke run, and the comparison's cached report of the same run
(the errors by hand: tests/report/test_intrinsics.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from bench_loader import load_benchmark

REPO = Path(__file__).resolve().parents[2]

ie = load_benchmark("intrinsics_error")


@pytest.mark.slow  # trains a smoke run (~20-50 s): CI's second step
def test_on_a_learned_intrinsics_run_end_to_end(tmp_path, smoke_run, monkeypatch, expect_clean_errors):
    env = {**os.environ, "MINIDEPTHCL_DATA": str(tmp_path / "data"), "OMP_NUM_THREADS": "1"}
    run_dir = tmp_path / "run"
    train = [sys.executable, "-m", "minidepthcl", "train", "--preset", "smoke", "--method", "nct"]
    train += ["--tasks", "vkitti2", "nyuv2", "--threads", "1", "--quiet", "--out", str(run_dir)]
    train += ["--set", "model.learn_intrinsics=true"]
    subprocess.run(train, env=env, check=True, capture_output=True, text=True, timeout=600)
    tool = [sys.executable, str(REPO / "benchmarks" / "intrinsics_error.py"), str(run_dir)]
    proc = subprocess.run(tool, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((run_dir / "intrinsics.json").read_text())
    assert list(report["tasks"]) == ["vkitti2", "nyuv2"]
    for r in report["tasks"].values():
        assert r["triplets"] == 4  # smoke: 1 test sequence of 6 frames
        assert r["fx_true"] > 0 and r["fx_learned"] > 0 and np.isfinite(r["cy_err_px"])
    assert "# Learned intrinsics of" in proc.stdout
    # reproduce's report of the working model: the tool's, read back; recomputed from the checkpoint (the
    # same numbers: evaluation is deterministic) and written when the file is gone.
    from minidepthcl.diagnostics import learned_intrinsics

    monkeypatch.setenv("MINIDEPTHCL_DATA", env["MINIDEPTHCL_DATA"])
    assert learned_intrinsics(run_dir)["tasks"] == report["tasks"]
    (run_dir / "intrinsics.json").unlink()
    recomputed = learned_intrinsics(run_dir)
    assert recomputed["run"] == "run" and recomputed["model"] == "working"
    for name, r in report["tasks"].items():
        assert recomputed["tasks"][name] == pytest.approx(r, rel=1e-6)
    assert json.loads((run_dir / "intrinsics.json").read_text())["tasks"] == recomputed["tasks"]
    # A run with the data's K has no intrinsics head: a named error, no traceback.
    known_k, known_env = smoke_run
    monkeypatch.setenv("MINIDEPTHCL_DATA", known_env["MINIDEPTHCL_DATA"])
    expect_clean_errors(ie.main, [([str(known_k)], "this run does not learn intrinsics")])
