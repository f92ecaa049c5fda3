"""A trained smoke run shared by the end-to-end tests of the benchmark tools (trained once per session)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """``(run_dir, env)``: an NCT smoke run on vkitti2 then nyuv2, and the environment that finds its data.

    Tools writing into ``run_dir`` use files of their own (``breakdown.*``, ``alignment.*``)."""
    root = tmp_path_factory.mktemp("smoke-run")
    env = {**os.environ, "MINIDEPTHCL_DATA": str(root / "data"), "OMP_NUM_THREADS": "1"}
    run_dir = root / "run"
    train = [sys.executable, "-m", "minidepthcl", "train", "--preset", "smoke", "--method", "nct"]
    train += ["--tasks", "vkitti2", "nyuv2", "--threads", "1", "--quiet", "--out", str(run_dir)]
    subprocess.run(train, env=env, check=True, capture_output=True, text=True, timeout=600)
    return run_dir, env
