"""The validation split in runs: scored where the test sets are, recorded beside them, never changing them."""

from __future__ import annotations

import json

import pytest
import torch
from fakes import fake_task

from minidepthcl import cli
from minidepthcl.config import build_config
from minidepthcl.errors import ConfigError, DataError
from minidepthcl.experiment import load_val_tasks, train_run, write_comparison
from minidepthcl.report.summary import split_view

TASKS = ['data.tasks=["vkitti2","nyuv2"]']


def _val_tasks():
    return [fake_task(n, i, "val", n_seq=1) for i, n in enumerate(("vkitti2", "nyuv2"))]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The same ER run (per-epoch curves on) without and with validation tasks."""
    names = ("vkitti2", "nyuv2")
    train = [fake_task(n, i, "train") for i, n in enumerate(names)]
    test = [fake_task(n, i, "test", n_seq=1) for i, n in enumerate(names)]
    cfg = build_config("smoke", "er", sets=[*TASKS, "eval.per_epoch=true"])
    out = {}
    for key, val in (("without", None), ("with", _val_tasks())):
        d = tmp_path_factory.mktemp(key)
        out[key] = (train_run(cfg, d, train, test, quiet=True, val_tasks=val), d)
    return out


def test_validation_never_changes_the_test_numbers(runs):
    (a, _), (b, _) = runs["without"], runs["with"]
    assert "validation" not in a
    for key in ("models", "curves", "losses", "tasks", "config"):
        assert a[key] == b[key], key  # bit for bit: evaluation draws no random number and trains nothing


def test_validation_matrices_beside_the_test_ones(runs):
    res, d = runs["with"]
    val = res["validation"]
    assert val["tasks"] == res["tasks"] and set(val["models"]) == set(res["models"]) == {"working", "context"}
    for model in val["models"]:
        A_val, A_test = (
            val["models"][model]["matrices"]["abs_rel"],
            res["models"][model]["matrices"]["abs_rel"],
        )
        assert len(A_val) == len(A_test) == 2 and all(v is not None for row in A_val for v in row)
        assert A_val != A_test  # other sequences
    assert len(val["curves"]["working"]) == len(res["curves"]["working"])  # at the same points
    assert all(t >= 0 for t in res["timings"]["val_eval_s"])
    assert (d / "table_val.md").read_text() != (d / "table.md").read_text()
    view = split_view(res, "val")
    assert view["models"] is val["models"] and split_view(res, "test") is res


def test_comparison_and_report_on_validation(runs, tmp_path, capsys):
    res, d = runs["with"]
    md = write_comparison([res], tmp_path, split="val")
    saved = json.loads((tmp_path / "comparison_val.json").read_text())
    assert saved["split"] == "val" and "ER" in md and (tmp_path / "comparison_val.md").exists()
    assert write_comparison([res], tmp_path) != md  # the test-set table differs
    assert cli.main(["report", str(d), "--split", "val"]) == 0
    assert capsys.readouterr().out.strip() == (d / "table_val.md").read_text().strip()


def test_split_view_errors(runs):
    res, _ = runs["without"]
    with pytest.raises(DataError, match="no validation matrices"):
        split_view(res, "val")
    with pytest.raises(ConfigError, match="--split"):
        split_view(res, "train")


def test_config_and_cache_folder_name():
    assert build_config("tiny").data.n_val_sequences == 4 and build_config("smoke").data.n_val_sequences == 1
    cfg = build_config("tiny")
    assert cli.data_root(cfg).name == "synth-48x160-seed0-train12-test4-val4-frames30"
    cfg.data.n_val_sequences = 0  # no validation split: the folder of before, same files
    assert cli.data_root(cfg).name == "synth-48x160-seed0-train12-test4-frames30"
    with pytest.raises(ConfigError, match=r"data\.n_val_sequences"):
        build_config("smoke", sets=["data.n_val_sequences=-1"])


def test_a_root_without_validation_files_is_a_named_error(tmp_path):
    cfg = build_config("smoke", sets=TASKS)
    (tmp_path / "vkitti2" / "val").mkdir(parents=True)
    with pytest.raises(DataError, match=r"no validation split for nyuv2.*data\.n_val_sequences=0"):
        load_val_tasks(cfg, tmp_path)
    cfg.data.n_val_sequences = 0
    assert load_val_tasks(cfg, tmp_path) == []


def test_resume_keeps_the_validation_rows(runs, tmp_path):
    """A run interrupted after task 2's first checkpoint (step 6) and resumed has the uninterrupted run's
    validation matrices and curves."""
    from minidepthcl.continual.trainer import Interrupted

    full, _ = runs["with"]
    names = ("vkitti2", "nyuv2")
    train = [fake_task(n, i, "train") for i, n in enumerate(names)]
    test = [fake_task(n, i, "test", n_seq=1) for i, n in enumerate(names)]
    cfg = build_config("smoke", "er", sets=[*TASKS, "eval.per_epoch=true"])
    with pytest.raises(Interrupted):
        train_run(cfg, tmp_path, train, test, quiet=True, stop_after_step=7, val_tasks=_val_tasks())
    resumed = train_run(cfg, tmp_path, train, test, resume=True, quiet=True, val_tasks=_val_tasks())
    assert resumed["validation"] == full["validation"] and resumed["models"] == full["models"]


def test_per_epoch_scoring_changes_no_task_end_number_nor_weight(runs, tmp_path):
    """The run of ``runs`` without per-epoch scoring: the same matrices, losses and weights, only no curves.
    So ``eval.per_epoch`` is never a variant in a comparison (``experiment._NOT_A_VARIANT``), and a finished
    per-epoch run serves a ``reproduce`` without ``--per-epoch`` (``existing_run``)."""
    from minidepthcl.io import load_checkpoint

    names = ("vkitti2", "nyuv2")
    train = [fake_task(n, i, "train") for i, n in enumerate(names)]
    test = [fake_task(n, i, "test", n_seq=1) for i, n in enumerate(names)]
    cfg = build_config("smoke", "er", sets=TASKS)
    plain = train_run(cfg, tmp_path, train, test, quiet=True)
    per_epoch, d = runs["without"]
    assert plain["models"] == per_epoch["models"] and plain["losses"] == per_epoch["losses"]
    assert len(per_epoch["curves"]["working"]) > len(plain["curves"]["working"])  # its extra rows
    a, b = load_checkpoint(tmp_path / "checkpoint.pt"), load_checkpoint(d / "checkpoint.pt")
    for model in ("working", "context"):
        for k, v in a[model].items():
            assert torch.equal(v, b[model][k]), (model, k)


def test_per_epoch_is_not_a_variant_and_a_per_epoch_run_is_reused(tmp_path):
    from minidepthcl.config import to_dict
    from minidepthcl.experiment import existing_run, label_variants
    from minidepthcl.report.summary import RESULTS_FORMAT

    def cfg(*sets):
        return build_config("smoke", "er", sets=[*TASKS, *sets])

    runs = [{"method": "er", "config": to_dict(cfg(f"eval.per_epoch={v}"))} for v in ("true", "false")]
    assert [r.get("variant") for r in label_variants(runs)] == [None, None]
    runs.append({"method": "er", "config": to_dict(cfg("eval.per_epoch=true", "train.lr=5e-3"))})
    assert [r.get("variant") for r in label_variants(runs)][2] == "train.lr=0.005"

    def finished(per_epoch: str):
        d = tmp_path / per_epoch
        d.mkdir()
        saved = {"format": RESULTS_FORMAT, "config": to_dict(cfg(f"eval.per_epoch={per_epoch}"))}
        (d / "results.json").write_text(json.dumps(saved))
        return d

    curves, plain = finished("true"), finished("false")
    assert existing_run(curves, cfg()) == "finished"  # it holds every number the request writes
    assert existing_run(curves, cfg("eval.per_epoch=true")) == "finished"
    assert existing_run(plain, cfg()) == "finished"
    with pytest.raises(ConfigError, match=r"eval\.per_epoch is False there, True now"):
        existing_run(plain, cfg("eval.per_epoch=true"))  # it lacks the curves asked for
    assert existing_run(plain, cfg("eval.per_epoch=true"), overwrite=True) == "changed"
