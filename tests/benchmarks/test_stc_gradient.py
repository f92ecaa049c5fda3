"""benchmarks/stc_gradient.py: the STC's gradient against L_depth's, by construction and end to end."""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from bench_loader import load_benchmark

from minidepthcl.config import build_config, to_dict
from minidepthcl.continual.step import LossSettings, prepare_inputs
from minidepthcl.models import DepthPoseModel

REPO = Path(__file__).resolve().parents[2]
sg = load_benchmark("stc_gradient")
H, W, B, M = 48, 160, 2, 2


def _batch(n: int, seed: int) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    frames = (torch.rand(n, 3, 3, H, W, generator=g) * 255).to(torch.uint8)
    K = torch.tensor([[0.58 * W, 0, (W - 1) / 2], [0, 1.9 * H, (H - 1) / 2], [0, 0, 1]]).expand(n, 3, 3)
    return {"frames": frames, "K": K.clone()}


@pytest.fixture(scope="module")
def models():
    cfg = build_config("smoke", "monodepthcl")
    torch.manual_seed(0)
    working = DepthPoseModel.from_config(cfg.model.replace(pretrained=""))
    return cfg, working


def _inputs(seed: int = 0):
    return prepare_inputs(_batch(B, seed), _batch(M, seed + 1), np.random.default_rng(seed), True, True)


def test_a_teacher_equal_to_its_student_exerts_no_pull(models):
    # Same weights, both in train mode on the same memory rows mirrored as in the combined pass: the two
    # models synthesise the same images, L_STC is 0 and so is its gradient (|a - b| and 1 - SSIM are
    # stationary where a = b); L_depth's gradient is not.
    cfg, working = models
    context = copy.deepcopy(working).requires_grad_(False)
    settings = dataclasses.replace(LossSettings.of(cfg), context_bn="train", stc_pass="memory")
    inputs = _inputs()
    g = sg.step_gradients(working, context, inputs, settings, crop_seed=3, memory_flips=inputs.flips[-M:])
    assert g["beta_l_stc"] < 1e-6 * g["l_depth"]  # 0 up to float32 rounding
    assert float(g["depth"].norm()) > 1e-3
    assert float(g["stc"].norm()) < 1e-6 * float(g["depth"].norm())


def test_the_stc_gradient_is_beta_times_one_gradient_and_l_depth_does_not_see_it(models):
    cfg, working = models
    context = copy.deepcopy(working).requires_grad_(False)
    with torch.no_grad():  # a teacher a little away from its student
        for p in context.parameters():
            p.add_(0.02 * torch.randn(p.shape, generator=torch.Generator().manual_seed(p.numel())))
    out = {}
    for beta in (0.1, 0.2):
        settings = dataclasses.replace(LossSettings.of(cfg), beta=beta)
        out[beta] = sg.step_gradients(working, context, _inputs(), settings, crop_seed=5)
    a, b = out[0.1], out[0.2]
    assert float(a["stc"].norm()) > 1e-4 * float(a["depth"].norm())
    torch.testing.assert_close(a["depth"], b["depth"], rtol=1e-6, atol=1e-9)  # L_depth: the same passes
    torch.testing.assert_close(2 * a["stc"], b["stc"], rtol=1e-3, atol=1e-7)  # a difference: float32 noise
    assert b["beta_l_stc"] == pytest.approx(2 * a["beta_l_stc"], rel=1e-6)
    # stream and memory rows: each its own batch, neither equal to the combined one
    assert not torch.allclose(a["stream"], a["depth"]) and not torch.allclose(a["memory"], a["depth"])
    row = sg.step_row(a, sg.part_slices(working))
    assert row["ratio"] == pytest.approx(float(a["stc"].norm()) / float(a["depth"].norm()))
    assert all(-1.0 <= c <= 1.0 for c in row["cos"].values())
    with pytest.raises(sg.ConfigError, match="beta > 0"):
        sg.step_gradients(working, context, _inputs(), LossSettings.of(build_config("smoke", "er")), 0)


def test_parts_cover_the_parameters_in_order(models):
    _, working = models
    parts = sg.part_slices(working)
    assert list(parts) == ["depth.encoder", "depth.decoder", "pose.encoder", "pose.decoder"]
    n = sum(p.numel() for p in working.parameters())
    spans = sorted((s.start, s.stop) for s in parts.values())
    assert spans[0][0] == 0 and spans[-1][1] == n
    assert all(hi == lo for (_, hi), (lo, _) in itertools.pairwise(spans))  # contiguous, no gap


def test_summary_quartiles_and_mean_gradient_by_hand(models):
    rows = [{"a": float(v), "b": {"c": 10.0 * v}} for v in (1, 2, 3, 4, 5)]
    assert sg.summarise(rows) == {"a": [2.0, 3.0, 4.0], "b": {"c": [20.0, 30.0, 40.0]}}
    # two steps whose stream gradients cancel: consistency 0; identical stc gradients: consistency 1
    parts = {"depth.encoder": slice(0, 2)}
    e1, e2 = torch.tensor([1.0, 0.0], dtype=torch.float64), torch.tensor([0.0, 1.0], dtype=torch.float64)
    grads = [
        {"depth": e1, "stc": e2, "stream": e1, "memory": e2},
        {"depth": e1, "stc": e2, "stream": -e1, "memory": e1},
    ]
    m = sg.mean_row(grads, parts)
    assert m["consistency"]["stream"] == 0.0 and m["consistency"]["stc"] == 1.0
    assert m["consistency"]["memory"] == pytest.approx(np.sqrt(0.5))
    assert m["cos"]["depth"] == 0.0 and m["cos"]["memory"] == pytest.approx(np.sqrt(0.5))
    assert np.isnan(m["cos"]["stream"])  # the mean stream gradient is 0: no direction


def test_a_run_without_a_context_model_is_a_named_error(smoke_run, monkeypatch, expect_clean_errors):
    run_dir, env = smoke_run  # NCT
    monkeypatch.setenv("MINIDEPTHCL_DATA", env["MINIDEPTHCL_DATA"])
    expect_clean_errors(sg.main, [([str(run_dir), "--steps", "1"], "no context model")])


@pytest.mark.slow  # trains a smoke MonoDepthCL and an ER run (~30-60 s): CI's second step
def test_on_trained_runs_end_to_end(tmp_path, expect_clean_errors, monkeypatch):
    env = {**os.environ, "MINIDEPTHCL_DATA": str(tmp_path / "data"), "OMP_NUM_THREADS": "1"}
    monkeypatch.setenv("MINIDEPTHCL_DATA", env["MINIDEPTHCL_DATA"])
    runs = {}
    for method in ("monodepthcl", "er"):
        runs[method] = tmp_path / method
        train = [sys.executable, "-m", "minidepthcl", "train", "--preset", "smoke", "--method", method]
        train += ["--tasks", "vkitti2", "nyuv2", "--threads", "1", "--quiet", "--out", str(runs[method])]
        subprocess.run(train, env=env, check=True, capture_output=True, text=True, timeout=600)
    tool = [sys.executable, str(REPO / "benchmarks" / "stc_gradient.py"), str(runs["monodepthcl"])]
    proc = subprocess.run([*tool, "--steps", "3"], env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((runs["monodepthcl"] / "stc_gradient.json").read_text())
    assert report["task"] == "nyuv2" and report["steps"] == 3 and report["beta"] == report["run_beta"] == 0.1
    assert report["checkpoint"]["task"] == 2  # the end of the run
    med = report["per_step"]["ratio"]
    assert med[0] <= med[1] <= med[2] and med[1] > 0
    assert "# The STC's pull at" in proc.stdout and "cos(stc, stream)" in proc.stdout
    # a second run of the same command: the same numbers (seeded batches, augmentation and crops)
    again = subprocess.run([*tool, "--steps", "3", "--out", str(tmp_path / "again")], env=env, timeout=600)
    assert again.returncode == 0
    assert (
        json.loads((tmp_path / "again" / "stc_gradient.json").read_text())["per_step"] == report["per_step"]
    )
    # ER has a context model but no STC: measured with --beta, refused without it
    expect_clean_errors(sg.main, [([str(runs["er"])], "this run has no STC")])
    assert sg.main([str(runs["er"]), "--beta", "0.1", "--steps", "2", "--task", "vkitti2"]) == 0
    er = json.loads((runs["er"] / "stc_gradient.json").read_text())
    assert er["beta"] == 0.1 and er["run_beta"] == 0.0 and er["task"] == "vkitti2"
    expect_clean_errors(sg.main, [([str(runs["er"]), "--beta", "0.1", "--steps", "0"], "--steps")])


def test_the_table_of_written_reports(tmp_path, capsys):
    parts = {"depth.encoder": slice(0, 2)}
    e1, e2 = torch.tensor([1.0, 0.0], dtype=torch.float64), torch.tensor([0.0, 1.0], dtype=torch.float64)
    g = {"depth": 2 * e1, "stc": e1 + e2, "stream": e1, "memory": -e1, "l_depth": 0.5, "beta_l_stc": 0.01}
    report = {
        "per_step": sg.summarise([sg.step_row(g, parts)] * 3),
        "mean_gradient": sg.mean_row([g] * 3, parts),
    }
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "stc_gradient.json").write_text(json.dumps(report))
    assert sg.main(["--table", str(tmp_path / "a" / "stc_gradient.json")]) == 0
    line = capsys.readouterr().out.splitlines()[2]
    # |stc| / |depth| = sqrt(2) / 2; cos(stc, depth) = cos(stc, stream) = 1 / sqrt(2) = -cos(stc, memory)
    assert line == "| a | 2.00e-02 | 0.707 [0.707, 0.707] | 0.707 | +0.71 | +0.71 | -0.71 | -1.00 |"
    (tmp_path / "b.json").write_text("{}")
    assert sg.main(["--table", str(tmp_path / "b.json")]) == 2
    assert "not a readable stc_gradient report" in capsys.readouterr().err


# ------------------------------------------------------------------------------------- --during (training)
def test_untouched_restores_batchnorm_statistics_modes_and_the_torch_random_state(models):
    _, working = models
    model = copy.deepcopy(working).eval()
    before = copy.deepcopy(model.state_dict())
    rng_before = torch.get_rng_state()
    with sg.untouched(model):
        model.train()
        model.depth(torch.rand(2, 3, H, W))  # train mode: running statistics move
        torch.rand(3)  # the global stream moves
        moved = any(not torch.equal(v, model.state_dict()[k]) for k, v in before.items())
    assert moved  # else the restore below proves nothing
    assert not model.training and not any(m.training for m in model.modules())
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in before.items())
    assert torch.equal(torch.get_rng_state(), rng_before)


def test_first_difference_names_the_path():
    a = {"models": {"working": {"matrix": [[0.5, float("nan")], [0.25, 0.125]]}}, "losses": [1.0]}
    assert sg.first_difference(a, copy.deepcopy(a)) is None  # NaN counts as equal to NaN
    b = copy.deepcopy(a)
    b["models"]["working"]["matrix"][1][0] = 0.2500001
    assert sg.first_difference(a, b) == "/models/working/matrix/1/0"
    assert sg.first_difference(a, {"models": a["models"]}) == "/losses"
    assert sg.first_difference([1, 2], [1]) == " (length 2 vs 1)"


def test_during_refuses_bad_arguments_by_name(tmp_path, expect_clean_errors):
    nct = {"format": "minidepthcl-results", "config": to_dict(build_config("smoke", "nct"))}
    mdcl = nct | {"config": to_dict(build_config("smoke", "monodepthcl"))}
    for name, doc in (("nct", nct), ("mdcl", mdcl)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "results.json").write_text(json.dumps(doc))
    n_epochs = build_config("smoke", "monodepthcl").train.epochs_per_task
    out = str(tmp_path / "out")
    expect_clean_errors(
        sg.main,
        [
            (["--during", str(tmp_path / "nct"), "--out", out], "no context model"),
            (["--during", str(tmp_path / "mdcl"), "--out", out, "--epochs", "0"], f"in 1..{n_epochs}"),
            (["--during", str(tmp_path / "mdcl"), "--out", out, "--steps", "0"], "--steps"),
            (["--during", str(tmp_path / "missing"), "--out", out], "missing"),
        ],
    )
    assert not (tmp_path / "out").exists()  # refused before anything is trained or written


@pytest.mark.slow  # trains a smoke MonoDepthCL run three times (~40 s): CI's second step
def test_during_retrains_the_same_run_and_measures_inside_it(tmp_path, monkeypatch, capsys):
    data = tmp_path / "data"
    env = {**os.environ, "MINIDEPTHCL_DATA": str(data), "OMP_NUM_THREADS": "1"}
    monkeypatch.setenv("MINIDEPTHCL_DATA", str(data))
    like = tmp_path / "like"
    train = [sys.executable, "-m", "minidepthcl", "train", "--preset", "smoke", "--method", "monodepthcl"]
    train += ["--tasks", "vkitti2", "nyuv2", "--threads", "1", "--quiet", "--out", str(like)]
    subprocess.run(train, env=env, check=True, capture_output=True, text=True, timeout=600)
    epochs = build_config("smoke", "monodepthcl").train.epochs_per_task
    argv = ["--during", str(like), "--steps", "2", "--epochs", "1", str(epochs)]
    assert sg.main([*argv, "--out", str(tmp_path / "during")]) == 0
    r = json.loads((tmp_path / "during" / "stc_gradient_during.json").read_text())
    assert r["same_run"] == {"equal": True, "differs_at": None}
    assert [(m["task"], m["task_name"], m["epoch"]) for m in r["measurements"]] == sorted(
        {(2, "nyuv2", 1), (2, "nyuv2", epochs)}
    )  # the first task has no memory to measure on
    assert all(m["mean_gradient"]["ratio"] > 0 for m in r["measurements"])
    assert "the retrained run equals it" in capsys.readouterr().out
    # the check can fail: without the restore, the measurement's train-mode passes move the working model's
    # BatchNorm statistics, and the run that goes on from them is another run
    monkeypatch.setattr(sg, "untouched", lambda *models: contextlib.nullcontext())
    assert sg.main([*argv, "--out", str(tmp_path / "unrestored")]) == 0
    bad = json.loads((tmp_path / "unrestored" / "stc_gradient_during.json").read_text())
    assert not bad["same_run"]["equal"] and bad["same_run"]["differs_at"].startswith("models")
    assert "warning: the retrained run differs" in capsys.readouterr().err
