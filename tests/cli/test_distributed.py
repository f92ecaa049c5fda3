"""torch.distributed on CPU: 2 processes with the gloo backend, launched by torchrun, on the smoke preset.

Slow (CI's second step, ``pytest -m slow``): two training runs and a process group take ~20-30 s, which the
default run's 5-minute budget on 2 cores cannot spare."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest


@pytest.mark.slow
def test_two_process_run_has_the_single_process_structure_and_one_context_model(tmp_path):
    env = {**os.environ, "MINIDEPTHCL_DATA": str(tmp_path / "data"), "OMP_NUM_THREADS": "1"}
    args = [
        "train",
        "--preset",
        "smoke",
        "--method",
        "monodepthcl",
        "--tasks",
        "vkitti2",
        "nyuv2",
        "--quiet",
        "--threads",
        "1",
    ]
    single = subprocess.run(
        [sys.executable, "-m", "minidepthcl", *args, "--out", str(tmp_path / "one")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert single.returncode == 0, single.stderr
    launcher = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    multi = subprocess.run(
        [*launcher, "-m", "minidepthcl", *args, "--out", str(tmp_path / "two")],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert multi.returncode == 0, multi.stderr
    one = json.loads((tmp_path / "one" / "results.json").read_text())
    two = json.loads((tmp_path / "two" / "results.json").read_text())
    assert set(two) == set(one) | {"distributed"}
    assert two["distributed"] == {
        "world_size": 2,
        "identical_across_ranks": {"working": True, "context": True},
    }
    for model in ("working", "context"):
        for metric, A in one["models"][model]["matrices"].items():
            B = two["models"][model]["matrices"][metric]
            assert len(A) == len(B) and all(len(a) == len(b) for a, b in zip(A, B))
            assert all(v is not None and v > 0 for row in B for v in row) or metric.startswith("a")
        assert set(two["models"][model]["summary"]) == set(one["models"][model]["summary"])
    # each rank kept its own buffer and saw its own shard: the two ranks together saw twice the samples
    assert two["buffer"]["n_seen"] == one["buffer"]["n_seen"]  # rank 0's count (same per-rank batch size)
    assert (tmp_path / "two" / "checkpoint.pt").is_file()
