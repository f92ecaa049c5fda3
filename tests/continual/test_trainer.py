"""Method wiring, determinism and exact resume of the one trainer (fake random tasks, smoke networks)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from minidepthcl.config import build_config
from minidepthcl.continual import step as step_module
from minidepthcl.continual.trainer import Interrupted, Trainer
from minidepthcl.errors import CheckpointError
from minidepthcl.experiment import train_run

TASKS = ['data.tasks=["vkitti2","nyuv2"]']


def _cfg(method: str, *sets: str):
    return build_config("smoke", method, sets=[*TASKS, *sets])


def _record_stc_calls(monkeypatch) -> list[dict]:
    calls: list[dict] = []
    original = step_module.objective.stc_loss_in_windows

    def spy(synth_context, synth_working, rng=None, crop=True, rho=0.85):
        calls.append({"shape": tuple(synth_working.shape), "crop": crop})
        return original(synth_context, synth_working, rng, crop, rho)

    monkeypatch.setattr(step_module.objective, "stc_loss_in_windows", spy)
    return calls


def test_nct_never_replays_nor_keeps_a_context_model(fake_tasks, tmp_path, monkeypatch):
    calls = _record_stc_calls(monkeypatch)
    trainer = Trainer(_cfg("nct"), *fake_tasks, tmp_path, quiet=True)
    assert trainer.buffer is None and trainer.context is None
    trainer.run()
    assert calls == []
    assert set(trainer.results["matrices"]) == {"working"}


def test_er_replays_without_stc_and_reports_both_models(fake_tasks, tmp_path, monkeypatch):
    calls = _record_stc_calls(monkeypatch)
    trainer = Trainer(_cfg("er"), *fake_tasks, tmp_path, quiet=True)
    assert trainer.cfg.method.beta == 0 and trainer.buffer is not None and trainer.context is not None
    trainer.run()
    assert calls == []  # beta = 0: the STC is never computed
    assert len(trainer.buffer) == trainer.buffer.capacity  # replay was fed
    assert set(trainer.results["matrices"]) == {"working", "context"}
    assert all(loss["stc"] == 0 for loss in trainer.results["losses"])


@pytest.mark.parametrize(
    "method, crop, warmup",
    [
        ("monodepthcl", True, True),
        ("monodepthcl-nocrop", False, True),
        ("monodepthcl-nowarmup-nocrop", False, False),
    ],
)
def test_monodepthcl_stc_after_warmup_with_crops_as_configured(
    fake_tasks, tmp_path, monkeypatch, method, crop, warmup
):
    calls = _record_stc_calls(monkeypatch)
    trainer = Trainer(_cfg(method), *fake_tasks, tmp_path, quiet=True)
    trainer.run()
    losses = trainer.results["losses"]
    first = [loss for loss in losses if loss["task"] == 0]
    second = [loss for loss in losses if loss["task"] == 1]
    if warmup:
        assert all(loss["stc"] == 0 for loss in first)
    else:
        assert any(loss["stc"] > 0 for loss in first)
    assert all(loss["stc"] > 0 for loss in second)
    assert calls and all(c["crop"] is crop for c in calls)
    M = trainer.cfg.train.memory_batch_size
    assert all(c["shape"][:3] == (2, 4, M) for c in calls if c["shape"][2] == M)  # (n_s, n_scales, B_M, ...)


def test_context_model_gets_no_gradient_and_moves_only_by_ema(fake_tasks, tmp_path):
    cfg = _cfg("monodepthcl", "method.nu=1.0")
    trainer = Trainer(cfg, *fake_tasks, tmp_path, quiet=True)
    before = {k: v.clone() for k, v in trainer.context.state_dict().items()}
    trainer.run()
    assert all(p.grad is None and not p.requires_grad for p in trainer.context.parameters())
    assert not trainer.context.training
    after = trainer.context.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_buffer_never_exceeds_capacity_and_holds_all_tasks(fake_tasks, tmp_path):
    cfg = _cfg("er", "method.buffer_size=6")
    trainer = Trainer(cfg, *fake_tasks, tmp_path, quiet=True)
    trainer.run()
    assert len(trainer.buffer) == 6
    counts = trainer.buffer.task_counts()
    assert sum(counts.values()) == 6 and set(counts) <= {0, 1}
    assert trainer.buffer.n_seen == sum(trainer.results["timings"]["steps"]) * cfg.train.batch_size


def test_joint_trains_one_task_on_the_union(fake_tasks, tmp_path):
    trainer = Trainer(_cfg("joint"), *fake_tasks, tmp_path, quiet=True)
    assert len(trainer.stream) == 1 and len(trainer.stream[0]) == sum(len(t) for t in fake_tasks[0])
    results = trainer.run()
    assert len(results["matrices"]["working"]) == 1 and len(results["matrices"]["working"][0]) == 2


def test_ema_horizon_scales_alpha_to_the_task_length(fake_tasks, tmp_path):
    trainer = Trainer(_cfg("er"), *fake_tasks, tmp_path, quiet=True)
    m, steps = trainer.cfg.method, trainer.epochs() * trainer.steps_per_epoch(trainer.stream[0])
    alpha = trainer.ema_alpha(trainer.stream[0])
    assert 1 / ((1 - alpha) * m.nu) == pytest.approx(m.ema_horizon * steps)
    paper = Trainer(_cfg("er", "method.ema_horizon=0"), *fake_tasks, tmp_path / "p", quiet=True)
    assert paper.ema_alpha(paper.stream[0]) == 0.999


def test_learning_rate_schedule_resets_and_decays(fake_tasks, tmp_path):
    trainer = Trainer(
        _cfg("nct", "train.epochs_per_task=4", "train.warmup_steps=2"), *fake_tasks, tmp_path, quiet=True
    )
    lr = trainer.cfg.train.lr
    assert trainer.learning_rate(0, 0) == pytest.approx(lr / 2)
    assert trainer.learning_rate(0, 1) == pytest.approx(lr)
    assert trainer.learning_rate(2, 10) == pytest.approx(lr)
    assert trainer.learning_rate(3, 12) == pytest.approx(lr * 0.1)  # after 75 % of the epochs


def _numbers(results: dict) -> tuple:
    return results["models"], results["losses"], results.get("buffer")


def test_same_seed_same_numbers(fake_tasks, tmp_path):
    a = train_run(_cfg("monodepthcl"), tmp_path / "a", *fake_tasks, quiet=True)
    b = train_run(_cfg("monodepthcl"), tmp_path / "b", *fake_tasks, quiet=True)
    assert _numbers(a) == _numbers(b)
    c = train_run(_cfg("monodepthcl", "seed=1"), tmp_path / "c", *fake_tasks, quiet=True)
    assert _numbers(a) != _numbers(c)


@pytest.mark.parametrize("stop", [2, 5])  # mid-task (after a checkpoint at 3: from the checkpoint) and at 2
def test_resume_reproduces_an_uninterrupted_run(fake_tasks, tmp_path, stop):
    cfg = _cfg("monodepthcl")
    full = train_run(cfg, tmp_path / "full", *fake_tasks, quiet=True)
    with pytest.raises(Interrupted):
        train_run(cfg, tmp_path / "cut", *fake_tasks, quiet=True, stop_after_step=stop)
    if stop < cfg.checkpoint_every:
        assert not (tmp_path / "cut" / "checkpoint.pt").exists()
        return
    resumed = train_run(cfg, tmp_path / "cut", *fake_tasks, resume=True, quiet=True)
    assert _numbers(resumed) == _numbers(full)


def test_refuses_to_overwrite_and_to_resume_another_config(fake_tasks, tmp_path):
    train_run(_cfg("nct"), tmp_path, *fake_tasks, quiet=True)
    with pytest.raises(CheckpointError, match="already holds a run"):
        train_run(_cfg("nct"), tmp_path, *fake_tasks, quiet=True)
    with pytest.raises(CheckpointError, match="different configuration"):
        train_run(_cfg("nct", "train.lr=0.01"), tmp_path, *fake_tasks, resume=True, quiet=True)


def test_corrupt_checkpoint_is_a_clear_error(fake_tasks, tmp_path):
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="corrupt"):
        train_run(_cfg("nct"), tmp_path, *fake_tasks, resume=True, quiet=True)


def test_results_document_schema(fake_tasks, tmp_path):
    res = train_run(_cfg("er"), tmp_path, *fake_tasks, quiet=True)
    assert res["format"] == "minidepthcl-results" and res["tasks"] == ["vkitti2", "nyuv2"]
    for model in ("working", "context"):
        mats = res["models"][model]["matrices"]
        assert set(mats) == {"abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3"}
        assert np.array(mats["abs_rel"]).shape == (2, 2)
        assert set(res["models"][model]["summary"]["abs_rel"]) == {
            "final",
            "overall",
            "stability",
            "plasticity",
            "spto",
            "bwt",
            "forgetting",
        }
    for name in ("results.json", "table.md", "heatmap_abs_rel.png", "checkpoint.pt"):
        assert (tmp_path / name).is_file()


def test_bf16_autocast_trains_and_keeps_float32_losses(fake_tasks, tmp_path):
    res = train_run(_cfg("monodepthcl", 'train.amp="bf16"'), tmp_path, *fake_tasks, quiet=True)
    A = np.array(res["models"]["working"]["matrices"]["abs_rel"])
    assert np.isfinite(A).all()
    assert all(np.isfinite(loss["total"]) for loss in res["losses"])


def test_load_run_gives_back_models_buffer_and_results(fake_tasks, tmp_path):
    from minidepthcl.experiment import load_run
    from minidepthcl.report import figures

    res = train_run(_cfg("er"), tmp_path, *fake_tasks, quiet=True)
    run = load_run(tmp_path)
    assert run.config.method.name == "er" and run.results["models"] == res["models"]
    assert run.context is not None and not run.working.training
    assert len(run.buffers) == 1 and len(run.buffers[0]) == run.config.method.buffer_size
    assert run.progress["task"] == 2
    import matplotlib

    backend = matplotlib.get_backend()
    fig = figures.heatmap(res)  # no path: only the figure, and the backend is left alone
    assert fig.axes and matplotlib.get_backend() == backend


def test_shares_first_task_only_where_the_first_task_is_the_same_computation():
    from minidepthcl.config import to_dict
    from minidepthcl.continual.trainer import shares_first_task

    def d(method, *sets):
        return to_dict(_cfg(method, *sets))

    assert shares_first_task(d("er"), d("monodepthcl"))  # the STC waits for the second task
    assert shares_first_task(d("er"), d("monodepthcl-nocrop"))
    assert shares_first_task(d("er"), d("contextdepth"))  # one run, two reported models
    assert shares_first_task(d("er", "threads=2"), d("monodepthcl", "device=cuda"))
    assert not shares_first_task(d("er"), d("monodepthcl-nowarmup-nocrop"))  # STC from the first step
    assert not shares_first_task(d("nct"), d("er"))  # no replay
    assert not shares_first_task(d("er"), d("monodepthcl", "seed=1"))
    assert not shares_first_task(d("er", "method.buffer_size=3"), d("monodepthcl"))
    assert not shares_first_task(d("er", "method.nu=0.2"), d("monodepthcl"))


def test_start_after_first_task_gives_the_numbers_of_a_run_from_the_start(fake_tasks, tmp_path):
    first = tmp_path / "er" / "first-task.pt"
    train_run(_cfg("er"), tmp_path / "er", *fake_tasks, quiet=True, first_task_out=first)
    assert first.is_file()
    full = train_run(_cfg("monodepthcl"), tmp_path / "full", *fake_tasks, quiet=True)
    shared = train_run(_cfg("monodepthcl"), tmp_path / "shared", *fake_tasks, quiet=True, start_from=first)
    assert shared["first_task_from"] == "er" and "first_task_from" not in full
    assert _numbers(shared) == _numbers(full)
    with pytest.raises(CheckpointError, match="first task differs"):
        train_run(_cfg("nct"), tmp_path / "nct", *fake_tasks, quiet=True, start_from=first)
    with pytest.raises(CheckpointError, match="is not the end of a first task"):
        train_run(
            _cfg("er"),
            tmp_path / "er2",
            *fake_tasks,
            quiet=True,
            start_from=tmp_path / "er" / "checkpoint.pt",
        )
