"""The replay regime of a configuration, next to the paper's (issue 20; docs/regime.md).

How much of the training data the buffer holds, how often each slot is replayed, how many times and how
slowly the context model moves: the ratios that decide how much forgetting there is for the STC to prevent.
The paper's numbers are its Supplementary's (12,000 training samples per task, 20 epochs at batch 8 + 8,
buffers 50 / 200 / 500, nu = 0.05, alpha = 0.999), run through the same formulas as a configuration's.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from minidepthcl.config import MethodConfig, RunConfig
from minidepthcl.continual.trainer import ema_alpha_for, steps_per_epoch_for
from minidepthcl.errors import ConfigError
from minidepthcl.paper_tables import PAPER_TRAIN_SAMPLES_PER_TASK, training_samples


@dataclass(frozen=True)
class Regime:
    """The regime quantities of one setting (per task unless named otherwise)."""

    samples_per_task: int
    n_tasks: int
    steps_per_task: int
    batch_size: int
    memory_batch_size: int
    nu: float
    alpha: float
    buffers: tuple[int, ...] = field(default_factory=tuple)

    @property
    def samples_in_sequence(self) -> int:
        return self.samples_per_task * self.n_tasks

    @property
    def epochs(self) -> float:
        """Passes over a task's training samples (stream batches only)."""
        return self.steps_per_task * self.batch_size / self.samples_per_task

    def buffer_share(self, buffer: int) -> float:
        """The buffer as a fraction of all training samples of the sequence."""
        return buffer / self.samples_in_sequence

    def memory_slots(self, buffer: int) -> int:
        """Slots in one memory batch: ``min(memory_batch_size, buffer)``, drawn without replacement
        (``ReservoirBuffer.sample``)."""
        return min(self.memory_batch_size, buffer)

    def replays_per_slot(self, buffer: int) -> float:
        """Times each slot is drawn per task, once the buffer is full: steps x memory batch / buffer."""
        return self.steps_per_task * self.memory_slots(buffer) / buffer

    def memory_share(self, buffer: int) -> float:
        """The share of the buffer that one memory batch replays, ``memory_slots / buffer``. At 1
        every step replays the same few samples, which the working model then memorises (docs/regime.md,
        2026-12-24); the paper's is 0.016-0.16. With the buffer's share of the data kept, it grows as the
        data shrinks: a scaled benchmark keeps one or the other, not both."""
        return self.memory_slots(buffer) / buffer

    def slots_per_task(self, buffer: int) -> float:
        """Expected stored samples per task at the end of the sequence, ``buffer / tasks``: reservoir sampling
        keeps every sample seen with the same probability, and every task has as many."""
        return buffer / self.n_tasks

    @property
    def ema_updates(self) -> float:
        """Expected context-model updates per task: nu x steps."""
        return self.nu * self.steps_per_task

    @property
    def ema_time_constant(self) -> float:
        """The EMA's time constant in steps, ``1 / ((1 - alpha) nu)`` (inf for alpha = 1)."""
        return math.inf if self.alpha >= 1 else 1.0 / ((1.0 - self.alpha) * self.nu)

    @property
    def ema_horizon(self) -> float:
        """The time constant as a fraction of a task (the teacher's lag, in tasks)."""
        return self.ema_time_constant / self.steps_per_task

    def paper_equivalent(self, buffer: int) -> float:
        """The paper buffer with the same share of the training data (``paper_tables.equivalent_buffer`` the
        other way round, unrounded)."""
        return self.buffer_share(buffer) * PAPER.samples_in_sequence


#: Supplementary: 12,000 training samples per task, 20 epochs of batch 8 (+ 8 memory) = 30,000 steps.
PAPER = Regime(
    samples_per_task=PAPER_TRAIN_SAMPLES_PER_TASK,
    n_tasks=4,
    steps_per_task=20 * PAPER_TRAIN_SAMPLES_PER_TASK // 8,
    batch_size=8,
    memory_batch_size=8,
    nu=0.05,
    alpha=0.999,
    buffers=(50, 200, 500),
)


def regime_of(cfg: RunConfig, buffers: Sequence[int] | None = None) -> Regime:
    """The regime of a synthetic-task configuration (``buffers`` default: ``method.buffer_size``).

    Samples per task are ``n_train_sequences x (frames - 2)`` triplets; steps and alpha are the trainer's
    (``steps_per_epoch_for``, ``ema_alpha_for``), so ``method.ema_horizon`` is honoured. nu and alpha are
    those of a method with a context model (the config's own values whatever its method).
    """
    total = training_samples(cfg)
    if total is None:
        raise ConfigError("regime: needs the synthetic tasks (real datasets' sizes are their split lists')")
    samples = total // len(cfg.data.tasks)
    steps = cfg.train.epochs_per_task * steps_per_epoch_for(cfg.train, samples)
    buffers = tuple(buffers) if buffers else (cfg.method.buffer_size,)
    if any(b < 1 for b in buffers):
        raise ConfigError(f"--buffers: expected sizes >= 1, got {list(buffers)}")
    method: MethodConfig = cfg.method
    return Regime(
        samples_per_task=samples,
        n_tasks=len(cfg.data.tasks),
        steps_per_task=steps,
        batch_size=cfg.train.batch_size,
        memory_batch_size=cfg.train.memory_batch_size,
        nu=method.nu,
        alpha=ema_alpha_for(method, steps),
        buffers=buffers,
    )


def _num(v: float, digits: int = 0) -> str:
    if math.isinf(v):
        return "inf"
    return f"{v:,.{digits}f}"


def _pct(v: float) -> str:
    return f"{100 * v:.2f} %"


def regime_table(columns: dict[str, Regime]) -> str:
    """A markdown table: one row per quantity, one column per setting (e.g. paper | tiny | tiny-paper-regime),
    buffers matched by position (the i-th buffer of every column on one row) and written as "count (≈ paper
    N)", N the unrounded paper buffer of the same share."""
    names = list(columns)
    regs = [columns[n] for n in names]
    rows: list[tuple[str, list[str]]] = [
        ("training samples per task", [_num(r.samples_per_task) for r in regs]),
        ("training samples in the sequence", [_num(r.samples_in_sequence) for r in regs]),
        (
            "steps per task (batch + memory batch)",
            [f"{r.steps_per_task:,} ({r.batch_size} + {r.memory_batch_size})" for r in regs],
        ),
        ("epochs per task", [_num(r.epochs, 1) for r in regs]),
    ]
    for i in range(max(len(r.buffers) for r in regs)):
        picked = [r.buffers[i] if i < len(r.buffers) else None for r in regs]

        def cells(fn, regs=regs, picked=picked):
            return [fn(r, b) if b is not None else "" for r, b in zip(regs, picked)]

        label = f"buffer {i + 1}"
        rows.append((label, cells(lambda r, b: f"{b} (≈ paper {r.paper_equivalent(b):,.0f})")))
        rows.append((f"{label}: share of all training samples", cells(lambda r, b: _pct(r.buffer_share(b)))))
        rows.append((f"{label}: replays per slot per task", cells(lambda r, b: _num(r.replays_per_slot(b)))))
        rows.append(
            (f"{label}: share of it in each memory batch", cells(lambda r, b: _pct(r.memory_share(b))))
        )
        rows.append(
            (
                f"{label}: slots per task at the sequence's end",
                cells(lambda r, b: _num(r.slots_per_task(b), 1)),
            )
        )
    rows += [
        (
            "context-model (EMA) updates per task (nu x steps)",
            [f"{_num(r.ema_updates)} (nu {r.nu:g})" for r in regs],
        ),
        ("EMA alpha", [f"{r.alpha:.5f}" for r in regs]),
        (
            "EMA time constant, steps (tasks)",
            [f"{_num(r.ema_time_constant)} ({r.ema_horizon:.2f})" for r in regs],
        ),
    ]
    out = ["| quantity | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    out += [f"| {label} | " + " | ".join(vals) + " |" for label, vals in rows]
    return "\n".join(out) + "\n"


def ratios_to_paper(reg: Regime) -> dict[str, float]:
    """Each ratio of ``reg`` over the paper's, buffers matched by position (the paper's 50 / 200 / 500)."""
    out = {
        "ema_updates": reg.ema_updates / PAPER.ema_updates,
        "ema_horizon": reg.ema_horizon / PAPER.ema_horizon,
    }
    for b, p in zip(reg.buffers, PAPER.buffers):
        out[f"share@{p}"] = reg.buffer_share(b) / PAPER.buffer_share(p)
        out[f"replays@{p}"] = reg.replays_per_slot(b) / PAPER.replays_per_slot(p)
        out[f"memory_share@{p}"] = reg.memory_share(b) / PAPER.memory_share(p)
        out[f"slots_per_task@{p}"] = reg.slots_per_task(b) / PAPER.slots_per_task(p)
    return out
