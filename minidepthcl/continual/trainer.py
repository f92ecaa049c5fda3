"""The one training loop. NCT, Joint, ER / ContextDepth and MonoDepthCL are configurations of it.

Per step (docs/design.md, "The method, exactly"):

1. stream batch X_B (``batch_size``) and, once the memory is non-empty, memory batch X_M drawn uniformly
   without replacement (``memory_batch_size``);
2. ``L_total = L_depth(X_B u X_M) + beta L_STC(X_M)`` (STC only after the first task when warm-up is on);
3. Adam step on the working model WM;
4. with probability nu, EMA update of the context model CM with ``a_n = min(1 - 1/(n+1), alpha)``, n the
   global step (of its parameters and BatchNorm statistics, or with ``method.context_bn = "train"`` of its
   parameters only: its statistics are then its own, ``step.compute_losses``);
5. every sample of X_B is offered to the reservoir.

Randomness is counter-based: every random stream of a step is ``default_rng([seed, stream, step])``, and the
data order of an epoch is ``default_rng([seed, DATA_ORDER, task, epoch])``. A checkpoint therefore only needs
counters, models, optimiser and buffer, and a resumed run replays exactly the numbers of an uninterrupted one.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from minidepthcl.config import (
    EXECUTION_KEYS,
    MethodConfig,
    RunConfig,
    TrainConfig,
    config_differences,
    to_dict,
    upgrade_saved,
    without_inert_keys,
)
from minidepthcl.continual import distributed
from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.continual.oracle import objective_for
from minidepthcl.continual.step import LossSettings, StepInputs, memory_flips, prepare_inputs
from minidepthcl.data.tasks import ConcatTask, TaskSource
from minidepthcl.errors import CheckpointError, ConfigError, DivergedError
from minidepthcl.evaluation.evaluate import per_image_errors
from minidepthcl.io import atomic_torch_save, atomic_write_bytes, load_checkpoint
from minidepthcl.models import DepthPoseModel
from minidepthcl.models.compiled import compile_networks
from minidepthcl.ops.memory import ema_step_

# Random stream ids: the second word of every seed sequence (step_rng). APPEND-ONLY: every committed result,
# the executed tutorials and the golden matrices (tests/continual/test_golden.py) were drawn with these
# ids, so a new stream takes the next free id and no id is ever renumbered, reused or removed; within one
# stream, the order of the draws is as much part of the contract. MEMORY_FLIP is drawn only by the
# memory-only STC pass (method.stc_pass = "memory"), so the other streams are the same with or without it.
DATA_ORDER, AUGMENT, MEMORY_DRAW, RESERVOIR, EMA, CROP, MEMORY_FLIP = range(7)
CHECKPOINT = "checkpoint.pt"
AMP_DTYPES = {"off": None, "bf16": torch.bfloat16, "fp16": torch.float16}


class Interrupted(RuntimeError):
    """Raised by the ``stop_after_step`` test hook, as if the process had been killed after that step."""


@dataclass
class Progress:
    task: int = 0  # index in the training stream (Joint: a single task)
    epoch: int = 0
    step_in_epoch: int = 0
    global_step: int = 0


def step_rng(seed: int, stream: int, *counters: int) -> np.random.Generator:
    """The generator of one random stream at one point of the run (counter-based seeding)."""
    return np.random.default_rng([seed, stream, *counters])


def steps_per_epoch_for(train: TrainConfig, n_samples: int, world_size: int = 1) -> int:
    """Steps per epoch: ``train.steps_per_epoch``, or one pass over ``n_samples`` (split over the ranks)."""
    if train.steps_per_epoch > 0:
        return train.steps_per_epoch
    return max(1, n_samples // (train.batch_size * world_size))


def ema_alpha_for(method: MethodConfig, steps_per_task: int) -> float:
    """The EMA coefficient of a run: ``method.alpha``, or, with ``ema_horizon > 0``, the alpha whose time
    constant ``1 / ((1 - alpha) nu)`` is ``ema_horizon`` tasks of ``steps_per_task`` steps.

    The paper's alpha = 0.999, nu = 0.05 give a 20,000-step time constant on 30,000-step tasks (12,000
    samples / batch 8 x 20 epochs): 0.67 of a task. Smaller presets keep that ratio, not the raw alpha.
    """
    if method.ema_horizon <= 0:
        return method.alpha
    return float(min(max(1.0 - 1.0 / (method.nu * method.ema_horizon * steps_per_task), 0.0), 1.0))


class Trainer:
    """Trains a working model (and its context model) over a sequence of tasks and fills the matrices A.

    Args:
        cfg: the run configuration.
        train_tasks: training split of every task, in sequence order.
        test_tasks: test split of every task (evaluated after each task: rows of A).
        out_dir: where ``checkpoint.pt`` is written.
        quiet: no progress bars.
        stop_after_step: test hook, raise :class:`Interrupted` after this global step (no checkpoint).
        log: called with one line of text per task / evaluation.
        on_epoch_end: called as ``f(trainer, task_idx, epoch)`` after every epoch (benchmarks, diagnostics).
        dist: the ``torch.distributed`` job (default: from the environment; one process without torchrun).
        first_task_out: also write the checkpoint of the end of the first task here (kept: another run whose
            first task is this one's can start from it, :meth:`start_after_first_task`).
        val_tasks: validation split of every task, scored wherever the test sets are (task ends and, with
            ``eval.per_epoch``, epochs) into ``val_matrices`` / ``val_curves``; it never changes training.
    """

    def __init__(
        self,
        cfg: RunConfig,
        train_tasks: list[TaskSource],
        test_tasks: list[TaskSource],
        out_dir: str | Path,
        quiet: bool = False,
        stop_after_step: int | None = None,
        log: Callable[[str], None] | None = None,
        on_epoch_end: Callable[[Trainer, int, int], None] | None = None,
        dist: distributed.DistInfo | None = None,
        first_task_out: str | Path | None = None,
        val_tasks: list[TaskSource] | None = None,
    ) -> None:
        self.cfg = cfg
        self.first_task_out = None if first_task_out is None else Path(first_task_out)
        self.dist = dist or distributed.from_env()
        self.on_epoch_end = on_epoch_end
        self.out_dir = Path(out_dir)
        self.quiet = quiet or not self.dist.is_main
        self.stop_after_step = stop_after_step
        self.log = log if (log and self.dist.is_main) else (lambda line: None)
        self.device = distributed.device_for(cfg.device, self.dist)
        self.autocast = AMP_DTYPES[cfg.train.amp]
        # fp16 gradients need loss scaling; bf16 has float32's range and does not
        self.scaler = torch.amp.GradScaler(self.device.type, enabled=cfg.train.amp == "fp16")
        self.test_tasks = test_tasks
        self.val_tasks = list(val_tasks or [])
        self.stream = [ConcatTask(train_tasks)] if cfg.method.joint else list(train_tasks)
        m = cfg.method
        self.loss_settings = LossSettings.of(cfg)
        if self.dist.enabled and m.stc_pass == "memory" and m.beta > 0:
            raise ConfigError(
                "method.stc_pass: 'memory' runs the working model twice per step, which DDP does not allow "
                "(one forward per backward); use 'shared' with torchrun"
            )
        # eq. total_general_loss, or a ground-truth diagnostic in its place (continual/oracle.py)
        self.objective = objective_for(cfg.diagnostics)
        torch.manual_seed(cfg.seed)
        self.working = DepthPoseModel.from_config(cfg.model).to(self.device)
        self.net = distributed.wrap(self.working, self.dist, self.device)  # what the forward pass calls
        self.context: DepthPoseModel | None = None
        if m.context_model:
            self.context = copy.deepcopy(self.working).eval()
            self.context.requires_grad_(False)
        models = [self.working] + ([self.context] if self.context is not None else [])
        # after the deepcopy: each model gets its own compiled forward passes (state_dict keys unchanged)
        compiled = cfg.compile and compile_networks(models, self.device, self._warn)
        H, W = self.stream[0].image_size
        self.buffer = ReservoirBuffer(m.buffer_size, (3, 3, H, W)) if m.replay else None
        self.progress = Progress()
        self.optimizer = self._new_optimizer()
        n_rows = len(self.stream)
        self.results: dict[str, Any] = {
            "matrices": {
                name: [[None] * len(test_tasks) for _ in range(n_rows)] for name in cfg.method.evaluate
            },
            "curves": {name: [] for name in cfg.method.evaluate},
            "losses": [],
            "timings": {"train_s": [0.0] * n_rows, "eval_s": [0.0] * n_rows, "steps": [0] * n_rows},
        }
        if cfg.compile:
            self.results["compiled"] = compiled  # False: it fell back to eager
        if self.val_tasks:
            self.results["val_matrices"] = {
                name: [[None] * len(self.val_tasks) for _ in range(n_rows)] for name in cfg.method.evaluate
            }
            self.results["val_curves"] = {name: [] for name in cfg.method.evaluate}
            self.results["timings"]["val_eval_s"] = [0.0] * n_rows
        self._loss_sums: dict[str, float] = {}

    # ----------------------------------------------------------------------------------------------- budget
    def steps_per_epoch(self, task: TaskSource) -> int:
        """Steps per epoch: ``train.steps_per_epoch``, or one pass over the task (split over the ranks)."""
        return steps_per_epoch_for(self.cfg.train, len(task), self.dist.world_size)

    def epochs(self) -> int:
        return self.cfg.train.epochs_per_task

    def ema_alpha(self, task: TaskSource) -> float:
        """The EMA coefficient while training ``task`` (:func:`ema_alpha_for`)."""
        return ema_alpha_for(self.cfg.method, self.epochs() * self.steps_per_epoch(task))

    def _new_optimizer(self) -> torch.optim.Optimizer:
        t = self.cfg.train
        # Two groups: the depth network at train.lr, the pose network at pose_lr_scale x train.lr ("scale" is
        # read by the step's lr schedule).
        pose = list(self.working.pose.parameters())
        groups = [
            {"params": list(self.working.depth.parameters()), "scale": 1.0},
            {"params": pose, "scale": t.pose_lr_scale},
        ]
        return torch.optim.Adam(groups, lr=t.lr, weight_decay=t.weight_decay)

    def learning_rate(self, epoch: int, step_in_task: int) -> float:
        """lr at a point of a task: reset at the task start, linear warm-up, x lr_decay after lr_decay_at."""
        t = self.cfg.train
        lr = t.lr * (t.lr_decay if epoch >= math.floor(t.lr_decay_at * self.epochs()) else 1.0)
        if t.warmup_steps > 0 and step_in_task < t.warmup_steps:
            lr *= (step_in_task + 1) / t.warmup_steps
        return lr

    # ------------------------------------------------------------------------------------------------ loop
    def run(self) -> dict[str, Any]:
        """Train the remaining tasks (all of them, or the rest after :meth:`resume`); return the results."""
        while self.progress.task < len(self.stream):
            task_idx = self.progress.task
            with self._timed("train_s", task_idx):
                self._train_task(task_idx)
            with self._timed("eval_s", task_idx):
                row = self._evaluate_task_end(task_idx)
            if self.val_tasks:
                with self._timed("val_eval_s", task_idx):
                    self._evaluate_task_end(task_idx, self.val_tasks, "val_matrices", "val_curves")
            self._log_row(task_idx, row)
            self._start_next_task(task_idx)
        if self.dist.enabled:
            self.results["distributed"] = self._rank_agreement()
        return self.results

    def _train_task(self, task_idx: int) -> None:
        """The epochs of one task, from where the progress counters stand: per step the stream batch X_B
        (the epoch's order), the scheduled lr and :meth:`train_step`; then the bookkeeping."""
        task, p = self.stream[task_idx], self.progress
        steps = self.steps_per_epoch(task)
        alpha = self.ema_alpha(task)
        use_stc = self.cfg.method.beta > 0 and (task_idx > 0 or not self.cfg.method.stc_warmup)
        with self._progress_bar(task_idx, steps) as bar:
            while p.epoch < self.epochs():
                order = self._epoch_order(task, task_idx, p.epoch, steps)
                while p.step_in_epoch < steps:
                    b = self.cfg.train.batch_size
                    batch = task.batch(order[p.step_in_epoch * b : (p.step_in_epoch + 1) * b])  # X_B
                    lr = self.learning_rate(p.epoch, p.epoch * steps + p.step_in_epoch)
                    losses = self.train_step(batch, lr, use_stc, alpha)
                    self._count_step(task_idx, losses)
                    bar.update(1)
                    bar.set_postfix(epoch=p.epoch + 1, loss=f"{losses['total']:.4f}", refresh=False)
                    self._stop_hook()
                    if p.global_step % self.cfg.checkpoint_every == 0:
                        self.save_checkpoint()
                self._end_epoch(task_idx)

    def _start_next_task(self, task_idx: int) -> None:
        """After a task: fresh counters and a fresh optimiser (lr reset, new Adam moments), a checkpoint."""
        self.progress = Progress(task=task_idx + 1, global_step=self.progress.global_step)
        self.optimizer = self._new_optimizer()
        self.save_checkpoint()
        if task_idx == 0:
            self._share_first_task()

    # ------------------------------------------------------------------------- seams around the method
    def _warn(self, line: str) -> None:
        """A line the user must see even with ``quiet`` (on the main process only)."""
        if self.dist.is_main:
            print(line, file=sys.stderr)

    @contextmanager
    def _timed(self, key: str, task_idx: int) -> Iterator[None]:
        """Add the wall time of the block to ``results["timings"][key][task_idx]``."""
        t0 = time.perf_counter()
        yield
        self.results["timings"][key][task_idx] += time.perf_counter() - t0

    def _progress_bar(self, task_idx: int, steps: int) -> tqdm:
        """The task's progress bar (silent with ``quiet`` and on every rank but the first), from where the
        progress counters stand (a resumed run continues its bar)."""
        p, task = self.progress, self.stream[task_idx]
        return tqdm(
            total=self.epochs() * steps,
            initial=p.epoch * steps + p.step_in_epoch,
            disable=self.quiet,
            leave=False,
            desc=f"task {task_idx + 1}/{len(self.stream)} {task.name}",
            dynamic_ncols=True,
        )

    def _stop_hook(self) -> None:
        """The ``stop_after_step`` test hook: after that global step, stop as if the process were killed
        (nothing written beyond the checkpoints already on disk)."""
        if self.stop_after_step is not None and self.progress.global_step >= self.stop_after_step:
            raise Interrupted(f"stopped after step {self.progress.global_step} (test hook)")

    def _share_first_task(self) -> None:
        """``first_task_out`` (reproduce's first-task sharing): a copy of the end-of-first-task checkpoint
        just written, for the runs whose first task is this one's (:meth:`start_after_first_task`). Written
        atomically, since those runs wait for the file to appear."""
        if self.first_task_out is not None and self.dist.is_main:
            atomic_write_bytes(self.first_task_out, (self.out_dir / CHECKPOINT).read_bytes())

    def _rank_agreement(self) -> dict[str, Any]:
        """A multi-process job's check that every rank ended with the same models (gathered checksums)."""
        models = {"working": self.working, "context": self.context}
        sums = {k: distributed.all_gather(distributed.checksum(m), self.dist) for k, m in models.items() if m}
        return {
            "world_size": self.dist.world_size,
            "identical_across_ranks": {k: len(set(v)) == 1 for k, v in sums.items()},
        }

    def _epoch_order(self, task: TaskSource, task_idx: int, epoch: int, steps: int) -> np.ndarray:
        """This rank's sample indices of an epoch: concatenated permutations (the same on every rank),
        enough for ``steps`` full batches on every rank, then this rank's shard."""
        rng = step_rng(self.cfg.seed, DATA_ORDER, task_idx, epoch)
        need = steps * self.cfg.train.batch_size * self.dist.world_size
        chunks = [rng.permutation(len(task)) for _ in range(math.ceil(need / len(task)))]
        return distributed.shard(np.concatenate(chunks)[:need], self.dist)

    def _rng(self, stream: int, step: int) -> np.random.Generator:
        """A per-step stream (``stream``: one of the append-only ids at the top of this module); in a
        multi-process job every rank draws its own (the EMA draw excepted)."""
        rank = (self.dist.rank,) if self.dist.enabled and stream != EMA else ()
        return step_rng(self.cfg.seed, stream, step, *rank)

    def train_step(
        self, batch: dict[str, torch.Tensor], lr: float, use_stc: bool, alpha: float
    ) -> dict[str, float]:
        """One step of the method (module docstring, steps 1-5) on the stream batch X_B ``batch``."""
        cfg, n = self.cfg, self.progress.global_step
        memory = None  # 1. X_M, drawn uniformly without replacement once the memory holds samples
        if self.buffer is not None:
            memory = self.buffer.sample(cfg.train.memory_batch_size, self._rng(MEMORY_DRAW, n))
        inputs = prepare_inputs(
            batch,
            memory,
            self._rng(AUGMENT, n),
            cfg.data.jitter,
            cfg.data.flip,
            self.device,
            with_poses=self.objective.with_poses,
            with_depth=self.objective.with_depth,
        )
        self.working.train()
        losses = self.objective.losses(  # 2. L_total = L_depth(X_B u X_M) + beta L_STC(X_M)
            self.net,
            self.context,
            inputs,
            self.loss_settings,
            use_stc,
            self._rng(CROP, n),
            self.autocast,
            memory_flips=self._memory_flips(inputs, n),
        )
        self._adam_step(losses["total"], lr)  # 3.
        if self.context is not None:  # 4. EMA of the context model, with probability nu
            updated = ema_step_(*self.ema_states(), n, self._rng(EMA, n), alpha=alpha, nu=cfg.method.nu)
            if updated:  # parameters agree across ranks (DDP); make the BatchNorm statistics agree too
                distributed.broadcast_buffers_(self.context, self.dist)
        if self.buffer is not None:  # 5. every sample of X_B offered to the reservoir
            self.buffer.add(batch, self._rng(RESERVOIR, n))
        out = {k: float(v.detach()) for k, v in losses.items()}
        if not math.isfinite(out["total"]):
            raise DivergedError(
                f"training diverged: the loss is {out['total']} at step {n} (task {self.progress.task + 1}, "
                f"{self.stream[self.progress.task].name}); {self.out_dir / CHECKPOINT} keeps the last "
                f"checkpoint; try a smaller train.lr (now {cfg.train.lr:g}) or train.grad_clip > 0"
            )
        return out

    def _memory_flips(self, inputs: StepInputs, n: int) -> np.ndarray | None:
        """:func:`~minidepthcl.continual.step.memory_flips` of step ``n`` from its own stream."""
        return memory_flips(
            self.loss_settings, inputs.n_memory, self.cfg.data.flip, self._rng(MEMORY_FLIP, n)
        )

    def ema_states(self) -> tuple[Any, Any]:
        """What the EMA averages, (context, working): the whole models (parameters and BatchNorm statistics,
        errata 6), or with ``method.context_bn = "train"`` their parameters only, as the authors' EMA does
        (the context model's statistics are then those of its own passes, errata 27)."""
        if self.cfg.method.context_bn == "train":
            return dict(self.context.named_parameters()), dict(self.working.named_parameters())
        return self.context, self.working

    def _adam_step(self, total: torch.Tensor, lr: float) -> None:
        """Backpropagate ``total`` and step the optimiser at ``lr`` (x each group's scale); fp16 runs scale
        the loss, ``train.grad_clip`` clips the global gradient norm."""
        for group in self.optimizer.param_groups:
            group["lr"] = lr * group["scale"]
        self.optimizer.zero_grad(set_to_none=True)
        self.scaler.scale(total).backward()
        if self.cfg.train.grad_clip > 0:
            self.scaler.unscale_(self.optimizer)
            torch.nn.utils.clip_grad_norm_(self.working.parameters(), self.cfg.train.grad_clip)
        self.scaler.step(self.optimizer)
        self.scaler.update()

    def _count_step(self, task_idx: int, losses: dict[str, float]) -> None:
        """Advance the progress counters past the step just taken and add its losses to the epoch's sums."""
        self.progress.step_in_epoch += 1
        self.progress.global_step += 1
        self.results["timings"]["steps"][task_idx] += 1
        self._accumulate(losses)

    def _accumulate(self, losses: dict[str, float]) -> None:
        for k, v in losses.items():
            self._loss_sums[k] = self._loss_sums.get(k, 0.0) + v
        self._loss_sums["n"] = self._loss_sums.get("n", 0.0) + 1

    def _end_epoch(self, task_idx: int) -> None:
        p = self.progress
        n = self._loss_sums.pop("n", 0.0)
        means = {k: v / n for k, v in self._loss_sums.items()} if n else {}
        self._loss_sums = {}
        self.results["losses"].append({"task": task_idx, "epoch": p.epoch, "steps": int(n), **means})
        if self.cfg.eval.per_epoch and p.epoch + 1 < self.epochs():  # the last epoch is the task-end row
            self._record_curve(task_idx, p.epoch, self.evaluate())
            if self.val_tasks:
                self._record_curve(task_idx, p.epoch, self.evaluate(self.val_tasks), "val_curves")
        if self.on_epoch_end is not None:
            self.on_epoch_end(self, task_idx, p.epoch)
        p.epoch += 1
        p.step_in_epoch = 0

    # ------------------------------------------------------------------------------------------ evaluation
    def models(self) -> dict[str, DepthPoseModel]:
        out = {"working": self.working}
        if self.context is not None:
            out["context"] = self.context
        return {name: out[name] for name in self.cfg.method.evaluate}

    def evaluate(self, tasks: list[TaskSource] | None = None) -> dict[str, list[dict[str, float]]]:
        """One row of A per evaluated model: the mean metrics on every task's test set (or on ``tasks``).

        In a multi-process job every rank scores its shard of each test set and the per-image errors are
        gathered, so every rank holds the same row.
        """
        distributed.broadcast_buffers_(self.working, self.dist)  # rank 0's BatchNorm statistics everywhere
        if self.context is not None and self.cfg.method.context_bn == "train":  # its own, per rank
            distributed.broadcast_buffers_(self.context, self.dist)
        tasks = self.test_tasks if tasks is None else tasks
        return {
            name: [self._mean_errors(model, task) for task in tasks] for name, model in self.models().items()
        }

    def _mean_errors(self, model: DepthPoseModel, task: TaskSource) -> dict[str, float]:
        """The mean of every metric over ``task``'s test images (each rank scores its shard; gathered)."""
        t = self.cfg.train
        shard = distributed.shard(np.arange(len(task)), self.dist)
        batch = self.cfg.eval.batch_size
        errors = per_image_errors(model, task, self.device, batch, t.min_depth, t.max_depth, shard)
        parts = distributed.all_gather(errors, self.dist)
        return {k: float(np.concatenate([p[k] for p in parts]).mean()) for k in errors}

    def _evaluate_task_end(
        self,
        task_idx: int,
        tasks: list[TaskSource] | None = None,
        matrices: str = "matrices",
        curves: str = "curves",
    ) -> dict[str, list[dict[str, float]]]:
        """Row ``task_idx`` of every matrix A (and the last point of the learning curves): on the test sets,
        or on ``tasks`` into ``results[matrices]`` / ``results[curves]`` (the validation split)."""
        row = self.evaluate(tasks)
        for name, values in row.items():
            self.results[matrices][name][task_idx] = values
        if self.cfg.eval.per_epoch:
            self._record_curve(task_idx, self.epochs() - 1, row, curves)
        return row

    def _record_curve(
        self, task_idx: int, epoch: int, row: dict[str, list[dict[str, float]]], key: str = "curves"
    ) -> None:
        for name, values in row.items():
            self.results[key][name].append({"task": task_idx, "epoch": epoch, "metrics": values})

    def _log_row(self, task_idx: int, row: dict[str, list[dict[str, float]]]) -> None:
        for name, values in row.items():
            cells = " ".join(f"{t.name}={v['abs_rel']:.3f}" for t, v in zip(self.test_tasks, values))
            self.log(
                f"after task {task_idx + 1} ({self.stream[task_idx].name}), {name} model abs_rel: {cells}"
            )

    # ------------------------------------------------------------------------------------------ checkpoint
    def save_checkpoint(self) -> None:
        """Everything a resume needs, written atomically by rank 0 (every rank's buffer included)."""
        p = self.progress
        distributed.broadcast_buffers_(self.working, self.dist)
        buffers = distributed.all_gather(None if self.buffer is None else self.buffer.state_dict(), self.dist)
        if not self.dist.is_main:
            distributed.barrier(self.dist)
            return
        state = {
            "format": "minidepthcl-checkpoint",
            "config": to_dict(self.cfg),
            "progress": {
                "task": p.task,
                "epoch": p.epoch,
                "step_in_epoch": p.step_in_epoch,
                "global_step": p.global_step,
            },
            "working": self.working.state_dict(),
            "context": None if self.context is None else self.context.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": buffers,  # one per rank
            "world_size": self.dist.world_size,
            "scaler": self.scaler.state_dict(),
            "results": self.results,
            "loss_sums": self._loss_sums,
            "torch_rng": torch.get_rng_state(),
        }
        atomic_torch_save(state, self.out_dir / CHECKPOINT)
        distributed.barrier(self.dist)

    def resume(self, path: str | Path | None = None) -> None:
        """Restore everything from a checkpoint written by this configuration."""
        path = Path(path or self.out_dir / CHECKPOINT)
        state = load_checkpoint(path)  # integrity first: a damaged config text is corrupt, not different
        change = config_change(state["config"], to_dict(self.cfg))
        if change:
            raise CheckpointError(
                f"checkpoint: {path} was written by a different configuration: {change}; resume with the "
                "same command (preset, method, --set options) or start a new --out directory"
            )
        self._restore(state)

    def start_after_first_task(self, path: str | Path) -> None:
        """Start at the second task from another run's end-of-first-task checkpoint (``first_task_out``).

        Allowed only when that run trained its first task exactly as this one would
        (:func:`shares_first_task`: e.g. ER for MonoDepthCL, whose STC waits for the second task), so the
        numbers are those of training the first task again; its timings are the other run's, and the
        results name it (``first_task_from``).
        """
        state = load_checkpoint(path)
        if not shares_first_task(state["config"], to_dict(self.cfg)):
            raise CheckpointError(
                f"checkpoint: {path} was written by a configuration whose first task differs from this run's"
            )
        progress = state["progress"]
        if (progress["task"], progress["epoch"], progress["step_in_epoch"]) != (1, 0, 0):
            raise CheckpointError(f"checkpoint: {path} is not the end of a first task ({progress})")
        self._restore(state)
        self.results["first_task_from"] = state["config"]["method"]["name"]

    def _restore(self, state: dict[str, Any]) -> None:
        if state.get("world_size", 1) != self.dist.world_size:
            raise CheckpointError(
                f"checkpoint: written by {state.get('world_size', 1)} processes, resumed with "
                f"{self.dist.world_size}; resume with the same number of processes"
            )
        try:
            self.working.load_state_dict(state["working"])
            if self.context is not None:
                self.context.load_state_dict(state["context"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.scaler.load_state_dict(state["scaler"])
            if self.buffer is not None:
                self.buffer.load_state_dict(state["buffer"][self.dist.rank])
        except (RuntimeError, KeyError, ValueError, TypeError) as exc:
            raise CheckpointError(f"checkpoint: does not match this run's models or buffer ({exc})") from None
        self.progress = Progress(**state["progress"])
        self.results = state["results"]
        self._loss_sums = state["loss_sums"]
        torch.set_rng_state(state["torch_rng"])


def _comparable(config: dict[str, Any]) -> dict[str, Any]:
    """The parts of a config that must match for a resume: all but :data:`EXECUTION_KEYS`, which may change
    (they change the rounding, not the computation: docs/guarantees.md), and the method keys that cannot
    change the run (``config.without_inert_keys``); keys moved since the config was saved at their new place
    (``config.upgrade_saved``)."""
    return {k: v for k, v in without_inert_keys(upgrade_saved(config)).items() if k not in EXECUTION_KEYS}


def config_change(saved: dict[str, Any], current: dict[str, Any]) -> str | None:
    """None when two :func:`to_dict` configurations agree on every key a resume compares
    (:func:`_comparable`), else the first difference, e.g. ``"train.lr is 0.0003 there, 0.005 now"``."""
    diff = config_differences(_comparable(saved), _comparable(current))
    if not diff:
        return None
    key, there, now = diff[0]
    more = f" (and {len(diff) - 1} more)" if len(diff) > 1 else ""
    return f"{key} is {there!r} there, {now!r} now{more}"


#: Method fields that play no part in the first task when the STC waits for the second one (warm-up). The
#: memory-only STC pass is the exception: it runs in the warm-up too (BatchNorm statistics), so whether it
#: runs (stc_pass "memory" with beta > 0) is compared instead.
_IDLE_IN_FIRST_TASK = ("name", "beta", "stc_crop", "report", "stc_pass")


def shares_first_task(a: dict[str, Any], b: dict[str, Any]) -> bool:
    """Whether two configurations (``to_dict``) train their first task identically, number for number.

    True when they differ only in the method's name, its reported model and the STC settings, with the STC
    warm-up on in both: during the first task the STC is off, its crop generator is never drawn, and every
    other random stream, update and evaluation is the same (the reproduce runs of ER and MonoDepthCL agree
    bitwise on it). Device and thread count are not compared: they change how floating-point sums are
    ordered, not what is computed (CPU runs with ``--threads 1`` and ``2`` differ from the 7th significant
    digit on), so a first task shared between runs of one device and thread count (as ``reproduce`` does)
    gives the very numbers of training it again; across them, the numbers of the same computation rounded
    differently (docs/guarantees.md).
    """
    if not (a["method"]["stc_warmup"] and b["method"]["stc_warmup"]):
        return False

    def key(config: dict[str, Any]) -> dict[str, Any]:
        m = config["method"]
        method = {k: v for k, v in m.items() if k not in _IDLE_IN_FIRST_TASK}
        method["memory_pass"] = m.get("stc_pass", "shared") == "memory" and m["beta"] > 0
        return {**_comparable(config), "method": method}

    return key(a) == key(b)
