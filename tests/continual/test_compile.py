"""``compile``: the networks through ``torch.compile``; eager, with one line, where it cannot compile."""

from __future__ import annotations

import pytest
import torch
from fakes import fake_task

from minidepthcl.config import build_config, to_dict
from minidepthcl.continual.trainer import Trainer, config_change
from minidepthcl.models import DepthPoseModel
from minidepthcl.models.compiled import compile_networks, compiler_problem
from minidepthcl.report.summary import build_results

TASKS = ['data.tasks=["vkitti2","nyuv2"]', "train.epochs_per_task=1", "train.steps_per_epoch=2"]


def _run(tmp_path, *sets):
    names = ("vkitti2", "nyuv2")
    train = [fake_task(n, i, "train") for i, n in enumerate(names)]
    test = [fake_task(n, i, "test", n_seq=1) for i, n in enumerate(names)]
    cfg = build_config("smoke", "monodepthcl", sets=[*TASKS, *sets])
    return Trainer(cfg, train, test, tmp_path, quiet=True).run()


def _no_compiler(*args, **kwargs):
    raise RuntimeError("InvalidCxxCompiler: No working C++ compiler found\nmore detail")


def test_compiler_problem_names_the_failure(monkeypatch):
    monkeypatch.setattr(torch, "compile", _no_compiler)
    assert (
        compiler_problem(torch.device("cpu"))
        == "RuntimeError: InvalidCxxCompiler: No working C++ compiler found"
    )


def test_compile_networks_falls_back_to_eager_with_one_line(monkeypatch):
    monkeypatch.setattr(torch, "compile", _no_compiler)
    model, lines = DepthPoseModel.from_config("smoke"), []
    assert compile_networks([model], torch.device("cpu"), lines.append) is False
    assert len(lines) == 1
    assert lines[0].startswith("compile: torch.compile is unavailable here (RuntimeError: ")
    assert lines[0].endswith("running the networks eager")
    assert model.depth._compiled_call_impl is None and model.pose._compiled_call_impl is None


def test_eager_fallback_gives_eager_numbers(tmp_path, monkeypatch, capsys):
    eager = _run(tmp_path / "eager")
    monkeypatch.setattr(torch, "compile", _no_compiler)
    fallback = _run(tmp_path / "fallback", "compile=true")
    cfg = to_dict(build_config("smoke", "monodepthcl", sets=[*TASKS, "compile=true"]))
    assert build_results(cfg, ["vkitti2", "nyuv2"], fallback)["compiled"] is False  # results.json says so
    assert fallback.pop("compiled") is False and "compiled" not in eager
    assert "torch.compile is unavailable here" in capsys.readouterr().err  # printed although quiet
    assert fallback["losses"] == eager["losses"] and fallback["matrices"] == eager["matrices"]


def test_compile_is_an_execution_setting_not_compared():
    eager, compiled = build_config("smoke", "er"), build_config("smoke", "er", sets=["compile=true"])
    assert compiled.compile is True and eager.compile is False
    assert config_change(to_dict(eager), to_dict(compiled)) is None
    saved = to_dict(eager)
    del saved["compile"]  # a results.json written before the key existed
    assert config_change(saved, to_dict(compiled)) is None


@pytest.mark.slow
def test_compiled_run_matches_eager_to_rounding_and_repeats_exactly(tmp_path):
    """Cold inductor cache: minutes of C++ compilation (about 6.5 CPU minutes measured); warm: ~35 s."""
    if compiler_problem(torch.device("cpu")) is not None:
        pytest.skip("inductor cannot compile on this machine")
    eager = _run(tmp_path / "eager")
    first = _run(tmp_path / "compiled", "compile=true")
    again = _run(tmp_path / "again", "compile=true")
    assert first.pop("compiled") is True and again.pop("compiled") is True
    assert (
        first["losses"] == again["losses"] and first["matrices"] == again["matrices"]
    )  # same seed, same code
    for a, b in zip(first["losses"], eager["losses"], strict=True):
        assert a["depth"] == pytest.approx(b["depth"], rel=1e-3) and a["total"] == pytest.approx(
            b["total"], rel=1e-3
        )
        # L_STC compares two nearly equal models' warps (~2e-4 here): rounding moves it by a few % of itself
        assert a["stc"] == pytest.approx(b["stc"], abs=2e-5)
    abs_rel = [c["abs_rel"] for row in first["matrices"]["working"] for c in row if c]
    eager_abs_rel = [c["abs_rel"] for row in eager["matrices"]["working"] for c in row if c]
    assert len(abs_rel) == 4 and abs_rel == pytest.approx(eager_abs_rel, rel=1e-3)
