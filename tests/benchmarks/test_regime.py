"""The regime table (issue 20): hand-derived numbers for the paper, tiny and tiny-paper-regime."""

from __future__ import annotations

import pytest
import torch
from bench_loader import load_benchmark

from minidepthcl.config import build_config
from minidepthcl.continual.trainer import Trainer
from minidepthcl.data.tasks import TaskData
from minidepthcl.errors import ConfigError
from minidepthcl.regime import PAPER, ratios_to_paper, regime_of, regime_table


def test_paper_numbers():
    # Supplementary: 12,000 samples / batch 8 x 20 epochs; buffers 50 / 200 / 500 of 48,000; nu 0.05, 0.999
    assert PAPER.steps_per_task == 30_000 and PAPER.samples_in_sequence == 48_000 and PAPER.epochs == 20
    assert [round(100 * PAPER.buffer_share(b), 2) for b in PAPER.buffers] == [0.10, 0.42, 1.04]
    assert [PAPER.replays_per_slot(b) for b in PAPER.buffers] == [4800, 1200, 480]
    assert [PAPER.memory_share(b) for b in PAPER.buffers] == [8 / 50, 8 / 200, 8 / 500]  # 16 / 4 / 1.6 %
    assert [PAPER.slots_per_task(b) for b in PAPER.buffers] == [12.5, 50, 125]
    assert PAPER.ema_updates == 1500
    assert PAPER.ema_time_constant == pytest.approx(20_000) and PAPER.ema_horizon == pytest.approx(2 / 3)
    assert PAPER.paper_equivalent(200) == pytest.approx(200)


def test_tiny_today():
    r = regime_of(build_config("tiny", "monodepthcl"), (50, 200))
    # 12 sequences x 28 triplets; 336 // 8 = 42 steps x 12 epochs
    assert (r.samples_per_task, r.samples_in_sequence, r.steps_per_task) == (336, 1344, 504)
    assert r.buffer_share(200) == 200 / 1344 and r.buffer_share(50) == 50 / 1344  # 14.9 %, 3.7 %
    assert r.replays_per_slot(200) == 504 * 8 / 200 == 20.16 and r.replays_per_slot(50) == 80.64
    assert r.ema_updates == pytest.approx(25.2)
    assert r.alpha == pytest.approx(1 - 1 / (0.05 * 0.67 * 504))  # ~0.941 (errata 26)
    assert r.ema_time_constant == pytest.approx(0.67 * 504) and r.ema_horizon == pytest.approx(0.67)
    assert r.paper_equivalent(200) == pytest.approx(200 / 1344 * 48_000)


def test_the_regime_is_within_3x_of_the_paper_but_at_buffer_50_and_the_horizon():
    cfg = build_config("tiny-paper-regime", "er")
    assert cfg.method.buffer_size == 8 and cfg.model == build_config("tiny").model  # tiny's networks
    r = regime_of(cfg, (2, 8, 21))
    # 18 sequences x 28 = 504 samples = 63 steps per epoch x 8 epochs = tiny's 504 steps
    assert (r.samples_per_task, r.steps_per_task, r.epochs) == (504, 504, 8)
    assert r.buffer_share(8) == 8 / 2016 and r.replays_per_slot(8) == 504
    assert r.replays_per_slot(2) == 504  # a memory batch is the whole buffer: one replay per step at most
    assert r.replays_per_slot(21) == 504 * 8 / 21
    # what the share of the data costs at 1/24 of the paper's samples: a memory batch is the whole buffer at 2
    # and 8 slots (the paper's 16 % and 4 %) and 8 of 21 (paper 1.6 %), and a task keeps 0.5 / 2 / 5.25 slots
    assert [r.memory_share(b) for b in (2, 8, 21)] == [1.0, 1.0, 8 / 21]
    assert [r.slots_per_task(b) for b in (2, 8, 21)] == [0.5, 2.0, 5.25]
    assert r.ema_updates == 504 and r.alpha == pytest.approx(1 - 1 / (0.1 * 504))
    ratios = ratios_to_paper(r)
    assert ratios["memory_share@200"] == pytest.approx(1 / (8 / 200)) == 25
    assert ratios["slots_per_task@200"] == pytest.approx(2 / 50)
    exceptions = (
        "replays@50",
        "ema_horizon",
        *(f"{q}@{p}" for q in ("memory_share", "slots_per_task") for p in PAPER.buffers),
    )
    assert all(1 / 3 <= v <= 3 for k, v in ratios.items() if k not in exceptions), ratios
    assert ratios["replays@50"] == pytest.approx(504 / 4800)  # needs >= 1,600 steps per task
    # chosen on validation by the teacher's lag behind a student that is still learning (docs/regime.md)
    assert ratios["ema_horizon"] == pytest.approx(0.1 / (20_000 / 30_000))


def test_steps_match_a_trainer(tmp_path):
    cfg = build_config(
        "smoke", "er", sets=['data.tasks=["kitti"]', "data.frames=6", "train.steps_per_epoch=0"]
    )
    r = regime_of(cfg)
    n_seq, T, H, W = (
        cfg.data.n_train_sequences,
        cfg.data.frames,
        cfg.model.image_height,
        cfg.model.image_width,
    )
    idx = torch.tensor([[s, t] for s in range(n_seq) for t in range(1, T - 1)])
    task = TaskData(
        "kitti", 0, torch.zeros(n_seq, T, 3, H, W, dtype=torch.uint8), torch.eye(3).repeat(n_seq, 1, 1), idx
    )
    trainer = Trainer(cfg, [task], [task], tmp_path, quiet=True)
    assert len(task) == r.samples_per_task
    assert trainer.epochs() * trainer.steps_per_epoch(task) == r.steps_per_task
    assert trainer.ema_alpha(task) == r.alpha


def test_table_and_cli(capsys):
    md = regime_table({"paper": PAPER, "x": regime_of(build_config("tiny"), (10,))})
    assert "| buffer 1 | 50 (≈ paper 50) | 10 (≈ paper 357) |" in md
    assert "| buffer 3: replays per slot per task | 480 |  |" in md  # unmatched buffers stay empty
    assert "| buffer 1: share of it in each memory batch | 16.00 % | 80.00 % |" in md  # 8 of 10 slots
    assert "| buffer 1: slots per task at the sequence's end | 12.5 | 2.5 |" in md
    regime = load_benchmark("regime")
    assert regime.main(["--presets"]) == 0
    out = capsys.readouterr().out
    assert "| buffer 2 | 200 (≈ paper 200) | 200 (≈ paper 7,143) | 8 (≈ paper 190) |" in out
    assert regime.main(["--preset", "tiny", "--set", "method.nu=1.0"]) == 0
    assert "504 (nu 1)" in capsys.readouterr().out
    assert regime.main(["--preset", "tiny", "--buffers", "0"]) == 2
    assert "--buffers" in capsys.readouterr().err


def test_real_data_is_refused():
    cfg = build_config("smoke")
    cfg.data.real = ({"domain": "kitti", "root": "/x", "train_split": "a", "test_split": "b"},)
    with pytest.raises(ConfigError, match="synthetic"):
        regime_of(cfg)
