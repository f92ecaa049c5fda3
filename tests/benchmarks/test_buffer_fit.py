"""benchmarks/buffer_fit.py: which triplets a run's buffer holds, and how well the run fits them."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from bench_loader import load_benchmark

from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.data.tasks import TaskData

bf = load_benchmark("buffer_fit")


def _task(n_seq: int = 3, T: int = 5, seed: int = 0) -> TaskData:
    g = torch.Generator().manual_seed(seed)
    frames = (torch.rand(n_seq, T, 3, 4, 6, generator=g) * 255).to(torch.uint8)
    index = torch.tensor([[s, t] for s in range(n_seq) for t in range(1, T - 1)])
    return TaskData("kitti", 1, frames, torch.eye(3).expand(n_seq, 3, 3).clone(), index)


def test_each_buffered_sample_is_found_as_its_triplet():
    task = _task()
    buffer = ReservoirBuffer(4, (3, 3, 4, 6))
    held = [7, 2, 7, 0]  # a triplet may sit in two slots (offered once per epoch)
    for i in held:
        buffer.add(task.batch([i]), np.random.default_rng(0))  # a reservoir below capacity keeps everything
    assert bf.buffered_triplets(buffer.frames[: len(buffer)], task) == held
    # neighbouring triplets share two frames: only all three frames together identify one
    assert bf.buffered_triplets(task.batch([1, 2])["frames"], task) == [1, 2]


def test_a_sample_from_other_data_is_a_named_error():
    task, other = _task(seed=0), _task(seed=1)
    with pytest.raises(bf.DataError, match="slot 1 matches no training triplet of kitti"):
        bf.buffered_triplets(torch.cat([task.batch([3])["frames"], other.batch([3])["frames"]]), task)


def test_a_run_without_replay_is_a_named_error(smoke_run, monkeypatch, expect_clean_errors):
    run_dir, env = smoke_run  # NCT
    monkeypatch.setenv("MINIDEPTHCL_DATA", env["MINIDEPTHCL_DATA"])
    expect_clean_errors(bf.main, [([str(run_dir)], "no replay buffer")])


def test_the_table_line_by_hand(tmp_path, capsys):
    row = {"task": "kitti", "task_id": 0, "slots": 3, "triplets": [4, 4, 9]}
    row["working"] = {k: {"abs_rel": v, "a1": 0.5} for k, v in zip(bf.SETS, (0.125, 0.25, 0.5))}
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        report = {"method": "er", "seed": 0, "buffer_size": 3, "sequence": ["kitti"], "tasks": [row]}
        (tmp_path / name / "buffer_fit.json").write_text(json.dumps(report))
    assert (
        bf.main(["--table", str(tmp_path / "a" / "buffer_fit.json"), str(tmp_path / "b" / "buffer_fit.json")])
        == 0
    )
    out = capsys.readouterr().out.splitlines()
    assert out[2] == "| a | kitti | 3 (2) | 0.125 | 0.250 | 0.500 | +0.125 |"
    assert out[-1] == "seed 0, buffer 3: the same triplets (2 runs)"
    assert bf.main(["--table", str(tmp_path / "a" / "buffer_fit.json")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "seed 0, buffer 3: one run"
    (tmp_path / "d").mkdir()
    other = report | {"tasks": [row | {"triplets": [4, 5, 9]}]}
    (tmp_path / "d" / "buffer_fit.json").write_text(json.dumps(other))
    assert bf.main(["--table", *(str(tmp_path / n / "buffer_fit.json") for n in "abd")]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "seed 0, buffer 3: DIFFERENT triplets (3 runs)"
    (tmp_path / "c.json").write_text("{}")
    assert bf.main(["--table", str(tmp_path / "c.json")]) == 2
    assert "not a readable buffer_fit report" in capsys.readouterr().err


def _report(method: str, seed: int, old: tuple[float, float], last: float) -> dict:
    """A report of a two-task sequence whose buffer holds both tasks; ``old``: (buffer, rest) abs_rel on the
    first task, ``last``: every abs_rel on the second."""

    def row(task_id: int, scores: tuple[float, float, float]) -> dict:
        sets = {k: {"abs_rel": v, "a1": 0.5} for k, v in zip(bf.SETS, scores)}
        return {"task": "ab"[task_id], "task_id": task_id, "slots": 1, "triplets": [seed], "working": sets}

    tasks = [row(0, (*old, 0.3)), row(1, (last, last, last))]
    return {"method": method, "seed": seed, "buffer_size": 2, "sequence": ["a", "b"], "tasks": tasks}


def test_paired_differences_by_hand_leave_the_last_task_out():
    reports = [
        _report("er", 0, (0.10, 0.20), 0.9),
        _report("monodepthcl", 0, (0.08, 0.22), 0.1),  # buffer -0.02, rest +0.02; gaps 0.10 and 0.14
        _report("er", 1, (0.10, 0.20), 0.9),
        _report("monodepthcl", 1, (0.06, 0.24), 0.5),  # buffer -0.04, rest +0.04; gaps 0.10 and 0.18
        _report("er", 2, (0.1, 0.2), 0.9),  # no partner: left out
    ]
    line = bf.paired(reports, "er", "monodepthcl")[-1]
    assert line == (
        "| 2 | 0, 1 | -0.0300 ± 0.0100 | +0.0300 ± 0.0100 | +0.0000 ± 0.0000 | +0.1000 ± 0.0000 | "
        "+0.1600 ± 0.0200 |"
    )
    reports[1]["tasks"][0]["triplets"] = [7]
    with pytest.raises(bf.ConfigError, match="seed 0, buffer 2 hold different triplets"):
        bf.paired(reports, "er", "monodepthcl")


@pytest.mark.slow  # trains smoke ER and MonoDepthCL runs (~30 s): CI's second step
def test_er_and_monodepthcl_of_one_seed_hold_the_same_triplets(tmp_path, monkeypatch, capsys):
    env = {**os.environ, "MINIDEPTHCL_DATA": str(tmp_path / "data"), "OMP_NUM_THREADS": "1"}
    monkeypatch.setenv("MINIDEPTHCL_DATA", env["MINIDEPTHCL_DATA"])
    reports = []
    for method in ("er", "monodepthcl"):
        out = tmp_path / method
        train = [sys.executable, "-m", "minidepthcl", "train", "--preset", "smoke", "--method", method]
        train += ["--tasks", "vkitti2", "nyuv2", "--threads", "1", "--quiet", "--out", str(out)]
        subprocess.run(train, env=env, check=True, capture_output=True, text=True, timeout=600)
        assert bf.main([str(out)]) == 0
        reports.append(json.loads((out / "buffer_fit.json").read_text()))
    er, mdcl = reports
    assert [t["triplets"] for t in er["tasks"]] == [t["triplets"] for t in mdcl["tasks"]]
    assert sum(t["slots"] for t in er["tasks"]) == er["buffer_size"]  # the buffer is full
    assert [t["task"] for t in er["tasks"]] == ["vkitti2", "nyuv2"]
    results = json.loads((tmp_path / "er" / "results.json").read_text())
    test_row = results["models"]["working"]["matrices"]["abs_rel"][-1]
    for t, cell in zip(er["tasks"], test_row):  # the test split's score is the matrix's last row
        assert t["working"]["test"]["abs_rel"] == pytest.approx(cell, rel=1e-9)
        assert 0 < t["working"]["buffer"]["abs_rel"] < 1 and 0 < t["working"]["rest"]["abs_rel"] < 1
    capsys.readouterr()
    assert bf.main(["--table", *(str(tmp_path / m / "buffer_fit.json") for m in ("er", "monodepthcl"))]) == 0
    assert capsys.readouterr().out.splitlines()[-1].endswith("the same triplets (2 runs)")
    files = [str(tmp_path / m / "buffer_fit.json") for m in ("er", "monodepthcl")]
    assert bf.main(["--table", *files, "--pair", "er", "monodepthcl"]) == 0
    assert capsys.readouterr().out.splitlines()[-1].startswith(f"| {er['buffer_size']} | 0 | ")


def _with_context(report: dict, shift: tuple[float, float, float]) -> dict:
    """``report`` with a context model whose abs_rel is the working model's plus ``shift`` (buffer, rest,
    test) on every task."""
    for t in report["tasks"]:
        t["context"] = {
            k: {"abs_rel": t["working"][k]["abs_rel"] + d, "a1": 0.5} for k, d in zip(bf.SETS, shift)
        }
    return report


def test_teacher_gap_by_hand_leaves_the_last_task_and_runs_without_context_out():
    reports = [
        _with_context(_report("er", 0, (0.10, 0.20), 0.9), (-0.02, 0.01, 0.03)),
        _with_context(_report("er", 1, (0.10, 0.20), 0.9), (-0.04, 0.03, 0.01)),
        _report("nct", 0, (0.1, 0.2), 0.9),  # no context model: left out
    ]
    reports[0]["tasks"][1]["context"]["test"]["abs_rel"] = 5.0  # the last task: not an old one
    lines = bf.teacher(reports)
    assert lines[2:] == ["| er | 2 | 0, 1 | -0.0300 ± 0.0100 | +0.0200 ± 0.0100 | +0.0200 ± 0.0100 |"]


def test_the_context_model_lines_and_pairs(tmp_path, capsys):
    er = _with_context(_report("er", 0, (0.10, 0.20), 0.9), (0.0, 0.0, 0.0))
    mdcl = _with_context(_report("monodepthcl", 0, (0.08, 0.22), 0.1), (0.01, 0.02, 0.0))
    files = []
    for r in (er, mdcl):
        (tmp_path / r["method"]).mkdir()
        files.append(str(tmp_path / r["method"] / "buffer_fit.json"))
        (tmp_path / r["method"] / "buffer_fit.json").write_text(json.dumps(r))
    assert bf.main(["--table", *files, "--model", "context", "--pair", "er", "monodepthcl", "--teacher"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert (
        out[4] == "| monodepthcl | a | 1 (1) | 0.090 | 0.240 | 0.300 | +0.150 |"
    )  # context = working + shift
    pair = next(i for i, line in enumerate(out) if "(context models)" in line)
    # context: monodepthcl (0.09, 0.24, 0.30) - er (0.10, 0.20, 0.30) on the old task; gaps 0.10 and 0.15
    assert out[pair + 2] == (
        "| 2 | 0 | -0.0100 ± 0.0000 | +0.0400 ± 0.0000 | +0.0000 ± 0.0000 | +0.1000 ± 0.0000 | "
        "+0.1500 ± 0.0000 |"
    )
    assert out[-1] == "| monodepthcl | 2 | 0 | +0.0100 ± 0.0000 | +0.0200 ± 0.0000 | +0.0000 ± 0.0000 |"
    del mdcl["tasks"][0]["context"]
    (tmp_path / "monodepthcl" / "buffer_fit.json").write_text(json.dumps(mdcl))
    assert bf.main(["--table", *files, "--model", "context"]) == 2
    assert "has no context model" in capsys.readouterr().err
