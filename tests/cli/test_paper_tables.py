"""The paper's experiments as data (``reproduce --experiment``): registry, buffer translation, CLI wiring."""

from __future__ import annotations

import json

import pytest

from minidepthcl import cli, diagnostics, experiment, paper_tables
from minidepthcl.config import METHODS, SEQUENCES, build_config
from minidepthcl.errors import ConfigError
from minidepthcl.report.tables import table_rows_of


def test_equivalent_buffer_keeps_the_paper_share_hand_derived():
    tiny = build_config("tiny", "er")  # 4 tasks x 12 sequences x (30 - 2) triplets = 1344 samples
    assert paper_tables.training_samples(tiny) == 1344
    # share = size / 48,000: 50 -> 1.4 -> 1, 200 -> 5.6 -> 6, 500 -> 14.0 -> 14.
    assert [paper_tables.equivalent_buffer(p, tiny) for p in (50, 200, 500)] == [1, 6, 14]
    more = build_config("tiny", "er", sets=["data.n_train_sequences=100"])  # 11,200 samples
    assert [paper_tables.equivalent_buffer(p, more) for p in (50, 200, 500)] == [12, 47, 117]
    cude5 = build_config("tiny", "er", sets=['data.tasks="cude5"'])  # 5 tasks: the paper's 60,000 samples
    assert paper_tables.training_samples(cude5) == 1680
    assert paper_tables.equivalent_buffer(200, cude5) == 6  # 200 / 60,000 x 1680 = 5.6
    assert paper_tables.buffer_label(6, 200) == "6 (≈ paper 200)"


def test_run_buffer_label_names_the_paper_size_or_its_unrounded_equivalent():
    regime = build_config("tiny-paper-regime", "er")  # 4 x 18 x 28 = 2016 samples: 50, 200, 500 -> 2, 8, 21
    labels = [
        paper_tables.run_buffer_label(
            build_config("tiny-paper-regime", "er", sets=[f"method.buffer_size={b}"])
        )
        for b in (2, 8, 21)
    ]
    assert labels == ["2 (≈ paper 50)", "8 (≈ paper 200)", "21 (≈ paper 500)"]
    assert paper_tables.run_buffer_label(regime) == "8 (≈ paper 200)"  # the preset's own buffer
    # tiny's buffer 200 is no paper size: 200 / 1344 x 48,000 = 7142.9.
    assert paper_tables.run_buffer_label(build_config("tiny", "er")) == "200 (≈ paper 7,143)"
    # smoke: 4 x 2 x 4 = 32 samples, every paper size rounds to 1 slot.
    assert (
        paper_tables.run_buffer_label(build_config("smoke", "er", sets=["method.buffer_size=1"]))
        == "1 (≈ paper 50, 200, 500)"
    )


def test_report_tables_print_the_buffer_as_count_and_paper_equivalent(tmp_path):
    """``write_comparison`` labels the buffer column (and the paired and teacher lines) from the run configs;
    the JSON keeps the count as the key and adds the label."""
    from minidepthcl.config import to_dict
    from minidepthcl.reference.metrics import METRIC_NAMES
    from minidepthcl.report.summary import build_results

    cells = [[{m: 0.3 for m in METRIC_NAMES}] * 4] * 4
    runs = []
    for method in ("er", "monodepthcl"):
        cfg = to_dict(build_config("tiny-paper-regime", method, sets=["method.buffer_size=21"]))
        runs.append(
            build_results(cfg, list(cfg["data"]["tasks"]), {"matrices": {"working": cells, "context": cells}})
        )
    md = experiment.write_comparison(runs, tmp_path)
    assert "| 21 (≈ paper 500) | ER | 1 |" in md and "| 21 (≈ paper 500) | MonoDepthCL | 1 |" in md
    full = (tmp_path / "comparison.md").read_text()
    assert "| 21 (≈ paper 500) | ER - MonoDepthCL | 0 |" in full
    assert "| er buffer 21 (≈ paper 500) seed 0 |" in full
    doc = json.loads((tmp_path / "comparison.json").read_text())
    assert {(r["buffer"], r["buffer_label"]) for r in doc["rows"]} == {("21", "21 (≈ paper 500)")}
    assert doc["paired"][0]["buffer"] == "21"


def test_real_data_uses_the_paper_sizes():
    real = [{"domain": "kitti", "root": "/nowhere", "train_split": "a.txt", "test_split": "b.txt"}]
    cfg = build_config("tiny", "er")
    cfg.data.real = real
    assert paper_tables.training_samples(cfg) is None
    assert paper_tables.equivalent_buffer(200, cfg) == 200
    assert paper_tables.run_buffer_label(cfg) == "200"
    from minidepthcl.config import to_dict

    saved = {"method": "er", "config": to_dict(cfg)}
    assert experiment.label_buffers([saved])[0]["buffer_label"] == "200"
    # A saved config that no longer validates here keeps the bare count rather than failing the report.
    saved["config"]["data"]["real"][0]["domain"] = "mars"
    assert "buffer_label" not in experiment.label_buffers([saved])[0]


def test_registry_is_consistent_with_the_methods_and_the_comparison_rows():
    for name, exp in paper_tables.EXPERIMENTS.items():
        assert set(exp.methods) <= set(METHODS), name
        assert exp.tasks in SEQUENCES, name
        build_config("smoke", exp.methods[0], sets=list(exp.sets))  # every override is a valid key
        # Every row the paper reports is a row the comparison makes from the experiment's runs.
        labels = set()
        for method in exp.methods:
            fake = {"method": method, "report_model": METHODS[method].report}
            labels |= {label for label, _ in table_rows_of(fake)}
        rows = paper_tables.PAPER[name]
        assert {label for _, label in rows} <= labels, name
        assert {b for b, _ in rows} <= {"--", *map(str, exp.paper_buffers)}, name
        assert all(len(cells) == 9 for cells in rows.values())
    table = paper_tables.paper_table("table2")
    assert "| 200 | MonoDepthCL | 0.228 | 6.583 | 0.673 | 0.237 |" in table
    assert "| -- | Joint | 0.177 | 5.408 | 0.759 | -- |" in table


def test_unknown_experiment_is_a_config_error():
    with pytest.raises(ConfigError, match="--experiment: unknown experiment 'table9'; valid: table2, table3"):
        paper_tables.experiment("table9")
    assert cli.main(["reproduce", "--preset", "smoke", "--experiment", "table9"]) != 0


def test_reproduce_experiment_resolves_methods_tasks_buffers(monkeypatch, tmp_path):
    """Without training: the jobs ``reproduce --experiment table8`` would run, and the notes it writes."""
    seen = {}

    def fake_run_jobs(jobs, n, fn, log, worker_env=None):
        seen["jobs"] = [
            (j.cfg.method.name, j.cfg.method.buffer_size, j.cfg.data.tasks, j.out.name) for j in jobs
        ]
        seen["learn_k"] = {j.cfg.model.learn_intrinsics for j in jobs}

    def fake_write(runs, out, notes=""):
        seen["notes"], seen["out"] = notes, out
        return ""

    monkeypatch.setattr(cli, "ensure_data", lambda cfg, quiet=False: tmp_path)  # nothing is read
    monkeypatch.setattr(cli, "run_jobs", fake_run_jobs)
    monkeypatch.setattr(experiment, "read_results", lambda d: {})
    monkeypatch.setattr(experiment, "write_comparison", fake_write)
    monkeypatch.setattr(  # the learned-K report of every run is asked for before the comparison
        diagnostics,
        "attach_learned_intrinsics",
        lambda runs, dirs, root: seen.update(k_dirs=[d.name for d in dirs]),
    )
    monkeypatch.chdir(tmp_path)
    assert cli.main(["reproduce", "--preset", "smoke", "--experiment", "table8", "--quiet"]) == 0
    swapped = SEQUENCES["cude4-swapped"]
    # smoke: 4 tasks x 2 sequences x (6 - 2) = 32 samples, so every paper buffer maps to 1 slot (at least 1).
    assert seen["learn_k"] == {False}
    assert seen["jobs"] == [
        ("nct", 4, swapped, "nct-seed0"),
        ("monodepthcl", 1, swapped, "monodepthcl-buffer1-seed0"),
    ]
    assert str(seen["out"]) == "runs/table8"
    assert seen["k_dirs"] == ["nct-seed0", "monodepthcl-buffer1-seed0"]
    assert "Buffers 1 (≈ paper 50, 200, 500)" in seen["notes"]  # one slot stands for all three here
    assert "Paper, Table 8 (nyuv2 last):" in seen["notes"]
    # The user's --buffers and --methods win over the experiment's.
    argv = ["reproduce", "--preset", "smoke", "--experiment", "table3", "--methods", "er", "--buffers", "3"]
    assert cli.main([*argv, "--quiet"]) == 0
    assert seen["jobs"] == [("er", 3, SEQUENCES["cude4"], "er-buffer3-seed0")]
    assert seen["learn_k"] == {True}  # the experiment's --set model.learn_intrinsics=true
    assert "learn_intrinsics" not in seen["notes"] and "Paper, Table 3" in seen["notes"]
