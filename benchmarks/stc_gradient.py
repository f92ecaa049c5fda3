"""How hard the STC pulls on the working model, and which way: ``beta grad L_STC`` against ``grad L_depth``.

A training step of MonoDepthCL descends ``L_depth(X_B u X_M) + beta L_STC(X_M)`` (eq. total_general_loss).
At a run's checkpoint (a finished run: the end of its last task) this tool rebuilds such steps, each on a
stream batch ``X_B`` of one task's training split (the run's last task by default) and a memory batch ``X_M``
drawn from the run's own replay buffer, augmented as in training, with the run's loss settings
(``continual.step.compute_losses``, the trainer's code), and takes the gradient of every working-model
parameter of

* ``depth``: ``L_depth`` on the combined batch, the term replay trains with;
* ``stc``: ``beta L_STC``, the step's total gradient minus the ``depth`` one (the same forward passes: in
  train mode the BatchNorm layers use the batch's statistics, so both passes compute the same ``L_depth``);
* ``stream`` / ``memory``: ``L_depth`` on ``X_B`` alone and on ``X_M`` alone (each a batch of its own, so
  with its own BatchNorm statistics): the pull of the new task and that of replay.

Per step it reports the norms, ``|stc| / |depth|`` (in all and per part of the networks) and the cosines of
``stc`` with the other three; over the steps, the medians and quartiles, and the same quantities for the
gradients averaged over all steps (the direction a whole epoch of such steps would take: per-step noise
averages out of it, so ``|mean g| / mean |g|`` says how consistent each term is). A negative cosine of
``stc`` with ``stream`` is the STC holding the working model back on the new task (plasticity); a positive one
with ``memory`` is the STC pulling where replay pulls (stability).

A run without the STC (ER, whose context model is ContextDepth's) is measured with ``--beta``: the pull its
context model would exert.

    python benchmarks/stc_gradient.py runs/table2/monodepthcl-buffer8-seed0
    python benchmarks/stc_gradient.py --table DIR1/stc_gradient.json DIR2/stc_gradient.json   # one line each

Inside training (``--during``): a checkpoint holds one state, the end of the sequence, while a new task's
plasticity is decided in its first epochs. ``--during RUN --out DIR`` retrains a finished run's configuration
into ``DIR`` and takes the same measurement at the end of chosen epochs of every task after the first, on
that task and the buffer as they stand, through the trainer's ``on_epoch_end`` hook. The measurement restores
every BatchNorm statistic and mode it touches and draws from random streams of its own, so the retrained run
is the run it retrains, bit for bit; the report checks that against ``RUN``'s results and says so.

    python benchmarks/stc_gradient.py --during runs/table2/monodepthcl-buffer8-seed0 --out DIR --epochs 1 2 8

Writes ``stc_gradient.json`` and ``stc_gradient.md`` into ``--out`` (default: the run directory);
``--during`` writes ``stc_gradient_during.json`` / ``.md`` next to the retrained run.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minidepthcl.cli import ensure_data
from minidepthcl.config import RunConfig, from_dict
from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.continual.step import (
    LossSettings,
    StepInputs,
    compute_losses,
    memory_flips,
    prepare_inputs,
)
from minidepthcl.continual.trainer import Trainer
from minidepthcl.data.tasks import TaskSource
from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic, synthetic_task_of_run
from minidepthcl.errors import ConfigError, MiniDepthCLError
from minidepthcl.experiment import Run, load_tasks, load_val_tasks, read_results, train_run
from minidepthcl.io import atomic_write_json, write_json_and_markdown
from minidepthcl.models import DepthPoseModel

#: Parts of the networks, by parameter-name prefix (``DepthPoseModel``), for the per-part ratios.
PARTS = ("depth.encoder", "depth.decoder", "pose.encoder", "pose.decoder", "pose.intrinsics")
TERMS = ("depth", "stc", "stream", "memory")


def _grad(loss: torch.Tensor, params: list[torch.nn.Parameter]) -> torch.Tensor:
    """``d loss / d params``, flattened into one float64 vector (zeros where a parameter is not reached)."""
    grads = torch.autograd.grad(loss, params, allow_unused=True)
    return torch.cat(
        [(torch.zeros_like(p) if g is None else g).reshape(-1) for p, g in zip(params, grads)]
    ).double()


def _rows(inputs: StepInputs, rows: slice) -> StepInputs:
    """``inputs`` restricted to ``rows``, as a stream batch of its own (no memory rows)."""
    return dataclasses.replace(
        inputs,
        net_frames=inputs.net_frames[rows],
        loss_frames=inputs.loss_frames[rows],
        K=inputs.K[rows],
        n_memory=0,
        flips=None if inputs.flips is None else inputs.flips[rows],
        raw_K=None if inputs.raw_K is None else inputs.raw_K[rows],
    )


def step_gradients(
    working: DepthPoseModel,
    context: DepthPoseModel,
    inputs: StepInputs,
    settings: LossSettings,
    crop_seed: int,
    memory_flips: np.ndarray | None = None,
) -> dict[str, Any]:
    """The four gradients (module docstring) of one step's batch, flattened in ``working.named_parameters()``
    order, and the step's ``L_depth`` and ``beta L_STC``.

    Args:
        working: the student, put in train mode here (as a training step has it).
        context: the teacher (its mode is set by ``settings.context_bn``, as in training).
        inputs: the prepared batch; its last ``inputs.n_memory`` rows are ``X_M`` (> 0).
        settings: the run's loss settings with ``beta > 0``.
        crop_seed: seed of Algorithm 1's crop windows.
        memory_flips: the mirroring of the memory-only STC pass (``stc_pass = "memory"``), or None.
    """
    if settings.beta <= 0 or inputs.n_memory == 0:
        raise ConfigError("stc_gradient: needs beta > 0 and a memory batch")
    params = [p for p in working.parameters() if p.requires_grad]
    working.train()

    def total(batch: StepInputs, use_stc: bool) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng(crop_seed)
        flips = memory_flips if batch.n_memory else None
        return compute_losses(working, context, batch, settings, use_stc, rng, memory_flips=flips)

    with_stc = total(inputs, True)
    g_total = _grad(with_stc["total"], params)
    g_depth = _grad(total(inputs, False)["total"], params)
    b = inputs.net_frames.shape[0] - inputs.n_memory
    return {
        "depth": g_depth,
        "stc": g_total - g_depth,
        "stream": _grad(total(_rows(inputs, slice(0, b)), False)["total"], params),
        "memory": _grad(total(_rows(inputs, slice(b, None)), False)["total"], params),
        "l_depth": float(with_stc["depth"]),
        "beta_l_stc": settings.beta * float(with_stc["stc"]),
    }


def _cos(a: torch.Tensor, b: torch.Tensor) -> float:
    na, nb = float(a.norm()), float(b.norm())
    return float(a @ b) / (na * nb) if na > 0 and nb > 0 else float("nan")


def part_slices(working: DepthPoseModel) -> dict[str, slice]:
    """The slice of the flattened gradient that holds each part of :data:`PARTS` present in ``working``."""
    out: dict[str, list[int]] = {}
    at = 0
    for name, p in working.named_parameters():
        if not p.requires_grad:
            continue
        part = next((q for q in PARTS if name.startswith(q + ".")), "other")
        lo_hi = out.setdefault(part, [at, at])
        if lo_hi[1] != at:  # parameters of a part are contiguous in named_parameters(); say so if not
            raise ConfigError(f"stc_gradient: the parameters of {part} are not contiguous")
        lo_hi[1] = at + p.numel()
        at += p.numel()
    return {k: slice(lo, hi) for k, (lo, hi) in out.items()}


def _geometry(g: dict[str, torch.Tensor], parts: dict[str, slice]) -> dict[str, Any]:
    """Norms, ``|stc| / |depth|`` (all and per part), cosines of ``stc`` with the rest, of four gradients."""
    norm = {t: float(g[t].norm()) for t in TERMS}
    return {
        "norm": norm,
        "ratio": norm["stc"] / norm["depth"],
        "part_ratio": {
            k: float(g["stc"][s].norm()) / max(float(g["depth"][s].norm()), 1e-30) for k, s in parts.items()
        },
        "cos": {t: _cos(g["stc"], g[t]) for t in ("depth", "stream", "memory")},
        "cos_stream_memory": _cos(g["stream"], g["memory"]),
    }


def step_row(g: dict[str, Any], parts: dict[str, slice]) -> dict[str, Any]:
    """One step's numbers: its ``L_depth`` and ``beta L_STC`` and the geometry of its gradients."""
    return {"l_depth": g["l_depth"], "beta_l_stc": g["beta_l_stc"]} | _geometry(g, parts)


def mean_row(grads: list[dict[str, Any]], parts: dict[str, slice]) -> dict[str, Any]:
    """The geometry of the gradients averaged over the steps, and each term's consistency
    ``|mean g| / mean |g|`` (1: every step pulls the same way; ~ 1/sqrt(steps): noise)."""
    mean = {t: torch.stack([g[t] for g in grads]).mean(0) for t in TERMS}
    consistency = {
        t: float(mean[t].norm()) / float(np.mean([float(g[t].norm()) for g in grads])) for t in TERMS
    }
    return _geometry(mean, parts) | {"consistency": consistency}


def _quartiles(values: Sequence[float]) -> list[float]:
    return [float(v) for v in np.quantile(np.asarray(values, float), [0.25, 0.5, 0.75])]


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Quartiles ``[q25, median, q75]`` over the steps of every number of :func:`step_row` (nested alike)."""
    return {
        k: summarise([r[k] for r in rows]) if isinstance(v, dict) else _quartiles([r[k] for r in rows])
        for k, v in rows[0].items()
    }


def measure_state(
    working: DepthPoseModel,
    context: DepthPoseModel,
    buffer: ReservoirBuffer,
    task: TaskSource,
    cfg: RunConfig,
    settings: LossSettings,
    steps: int,
    key: Sequence[int],
) -> dict[str, Any]:
    """``steps`` rebuilt steps on ``task`` and ``buffer`` at the models' present state: per-step quartiles
    and the averaged gradient (module docstring). Step ``i`` draws its batches, augmentation, mirroring and
    crops from ``np.random.default_rng([*key, i])`` alone, never from a training stream."""
    parts = part_slices(working)
    b, m = cfg.train.batch_size, min(cfg.train.memory_batch_size, len(buffer))
    device = next(working.parameters()).device
    rows, grads = [], []
    for i in range(steps):
        rng = np.random.default_rng([*key, i])
        stream = task.batch(rng.choice(len(task), size=min(b, len(task)), replace=False))
        memory = buffer.sample(m, rng)
        inputs = prepare_inputs(stream, memory, rng, cfg.data.jitter, cfg.data.flip, device)
        flips = memory_flips(settings, inputs.n_memory, cfg.data.flip, rng)
        g = step_gradients(working, context, inputs, settings, int(rng.integers(2**32)), flips)
        rows.append(step_row(g, parts))
        grads.append({t: g[t] for t in TERMS})
    return {
        "batch": {"stream": b, "memory": m, "buffer": len(buffer)},
        "per_step": summarise(rows),
        "mean_gradient": mean_row(grads, parts),
    }


def _settings(cfg: RunConfig, beta: float | None, steps: int) -> LossSettings:
    """The run's loss settings with the STC weighted by ``beta`` (default the run's); named errors for a run
    without replay or a context model, no STC to measure, or ``steps`` < 1."""
    m = cfg.method
    if not m.context_model or not m.replay or m.buffer_size == 0:
        raise ConfigError(
            "run: no context model or no replay buffer; this tool needs a run with replay and a "
            "context model (ER / ContextDepth, MonoDepthCL)"
        )
    beta = m.beta if beta is None else beta
    if beta <= 0:
        raise ConfigError(
            f"--beta: this run has no STC (method.beta = {m.beta}); pass --beta > 0 to measure the "
            "pull its context model would exert"
        )
    if steps < 1:
        raise ConfigError(f"--steps: expected an integer >= 1, got {steps}")
    return dataclasses.replace(LossSettings.of(cfg), beta=beta)


def measure(
    run: Run,
    task_name: str | None,
    steps: int,
    seed: int,
    beta: float | None = None,
    data_root: str | None = None,
) -> dict[str, Any]:
    """The report of ``steps`` rebuilt steps at ``run``'s checkpoint (module docstring)."""
    cfg = run.config
    settings = _settings(cfg, beta, steps)
    if not run.buffers or len(run.buffers[0]) == 0:
        raise ConfigError("run: its replay buffer is empty at this checkpoint; nothing to replay")
    task = synthetic_task_of_run(run, task_name, "train", data_root)
    run.context.requires_grad_(False)
    state = measure_state(run.working, run.context, run.buffers[0], task, cfg, settings, steps, [seed])
    return {
        "task": task.name,
        "steps": steps,
        "seed": seed,
        "beta": settings.beta,
        "run_beta": cfg.method.beta,
        "batch": state["batch"],
        "checkpoint": dict(run.progress),
        "per_step": state["per_step"],
        "mean_gradient": state["mean_gradient"],
    }


def _q(v: list[float], fmt: str = ".3f") -> str:
    return f"{v[1]:{fmt}} [{v[0]:{fmt}}, {v[2]:{fmt}}]"


def to_markdown(r: dict[str, Any]) -> str:
    s, mg = r["per_step"], r["mean_gradient"]
    beta = f"beta = {r['beta']:g}" + (
        "" if r["beta"] == r["run_beta"] else f" (the run's: {r['run_beta']:g})"
    )
    lines = [
        f"# The STC's pull at {r['run']} ({r['model']} model)",
        "",
        f"{r['steps']} rebuilt steps on {r['task']} (train split) + the run's buffer ({r['batch']['buffer']} "
        f"samples; batches {r['batch']['stream']} + {r['batch']['memory']}), {beta}, seed {r['seed']}; "
        f"checkpoint at task {r['checkpoint'].get('task')}, "
        f"global step {r['checkpoint'].get('global_step')}. "
        "Per step: median [q25, q75].",
        "",
        "| quantity | per step | gradient averaged over the steps |",
        "|---|---|---|",
        f"| L_depth / beta L_STC | {_q(s['l_depth'], '.4f')} / {_q(s['beta_l_stc'], '.2e')} | |",
        f"| \\|stc\\| / \\|depth\\| | {_q(s['ratio'])} | {mg['ratio']:.3f} |",
        f"| cos(stc, depth) | {_q(s['cos']['depth'])} | {mg['cos']['depth']:+.3f} |",
        f"| cos(stc, stream) | {_q(s['cos']['stream'])} | {mg['cos']['stream']:+.3f} |",
        f"| cos(stc, memory) | {_q(s['cos']['memory'])} | {mg['cos']['memory']:+.3f} |",
        f"| cos(stream, memory) | {_q(s['cos_stream_memory'])} | {mg['cos_stream_memory']:+.3f} |",
    ]
    for t in TERMS:
        lines.append(
            f"| \\|{t}\\| (consistency \\|mean\\| / mean \\|g\\|) | {_q(s['norm'][t], '.3e')} | "
            f"{mg['consistency'][t]:.3f} |"
        )
    lines += ["", "| part | \\|stc\\| / \\|depth\\| per step | averaged gradient |", "|---|---|---|"]
    for part, v in s["part_ratio"].items():
        lines.append(f"| {part} | {_q(v)} | {mg['part_ratio'][part]:.3f} |")
    return "\n".join(lines) + "\n"


_TABLE_HEAD = (
    "| run | beta L_STC / L_depth | \\|stc\\| / \\|depth\\| per step | averaged: \\|stc\\| / \\|depth\\| | "
    "cos(stc, depth) | cos(stc, stream) | cos(stc, memory) | cos(stream, memory) |"
)
_TABLE_RULE = "|---|---|---|---|---|---|---|---|"


def _table_line(name: str, r: dict[str, Any]) -> str:
    s, mg = r["per_step"], r["mean_gradient"]
    c = mg["cos"]
    return (
        f"| {name} | {s['beta_l_stc'][1] / s['l_depth'][1]:.2e} | {_q(s['ratio'])} | {mg['ratio']:.3f} | "
        f"{c['depth']:+.2f} | {c['stream']:+.2f} | {c['memory']:+.2f} | {mg['cos_stream_memory']:+.2f} |"
    )


def reports_table(reports: dict[str, dict[str, Any]]) -> str:
    """One line per report (``name -> stc_gradient.json``): the averaged-gradient ratio and cosines, the
    per-step median ratio and cosine with the stream, and the beta L_STC against L_depth."""
    lines = [_TABLE_HEAD, _TABLE_RULE] + [_table_line(name, r) for name, r in reports.items()]
    return "\n".join(lines) + "\n"


def table_main(argv: list[str]) -> int:
    """``--table REPORT.json ...``: :func:`reports_table` of written reports, each named by its folder."""
    p = argparse.ArgumentParser(prog="stc_gradient.py --table")
    p.add_argument("reports", nargs="+", help="stc_gradient.json files")
    args = p.parse_args(argv)
    reports = {}
    for path in map(Path, args.reports):
        try:
            reports[path.parent.name] = json.loads(path.read_text())
            reports[path.parent.name]["mean_gradient"]["cos"]["stream"]  # a report, or a KeyError
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"error: {path}: not a readable stc_gradient report ({exc})", file=sys.stderr)
            return 2
    print(reports_table(reports), end="")
    return 0


# ----------------------------------------------------------------------------------- inside a training run
@contextmanager
def untouched(*models: torch.nn.Module) -> Iterator[None]:
    """Leave ``models``' buffers (BatchNorm running statistics and counters), train/eval modes and torch's
    global random state as they were: the measurement's train-mode passes would otherwise move the
    statistics the run goes on with."""
    buffers = [[b.detach().clone() for b in m.buffers()] for m in models]
    modes = [[sub.training for sub in m.modules()] for m in models]
    torch_rng = torch.get_rng_state()
    try:
        yield
    finally:
        with torch.no_grad():
            for m, saved in zip(models, buffers):
                for b, v in zip(m.buffers(), saved):
                    b.copy_(v)
        for m, saved_modes in zip(models, modes):
            for sub, mode in zip(m.modules(), saved_modes):
                sub.training = mode
        torch.set_rng_state(torch_rng)


def first_difference(a: Any, b: Any, path: str = "") -> str | None:
    """The first key path where two JSON documents differ (None: equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                return f"{path}/{k}"
            d = first_difference(a[k], b[k], f"{path}/{k}")
            if d is not None:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return f"{path} (length {len(a)} vs {len(b)})"
        return next(
            (d for i, (x, y) in enumerate(zip(a, b)) if (d := first_difference(x, y, f"{path}/{i}"))), None
        )
    same = a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)  # NaN == NaN here
    return None if same else path or "/"


#: What a run measured with ``--during`` must share with the run it retrains to be the same run.
SAME_RUN_KEYS = ("models", "losses", "validation", "buffer")


def during(
    like: Path,
    out: Path,
    epochs: Sequence[int],
    steps: int,
    seed: int,
    beta: float | None = None,
    data_root: str | None = None,
    resume: bool = False,
    quiet: bool = True,
) -> dict[str, Any]:
    """Retrain the configuration of the finished run ``like`` into ``out`` and, at the end of each epoch in
    ``epochs`` (1-based) of every task after the first, measure ``steps`` rebuilt steps on that task's
    training split and the buffer as it stands (:func:`measure_state`; key ``[seed, task, epoch]``).
    The measurement leaves the run as it is (:func:`untouched`, its own random streams), so the retrained
    run must equal ``like`` (:data:`SAME_RUN_KEYS`); the report says whether it does."""
    old = read_results(like)
    cfg = from_dict(old["config"])
    settings = _settings(cfg, beta, steps)
    n_epochs = cfg.train.epochs_per_task
    if not epochs or any(not 1 <= e <= n_epochs for e in epochs):
        raise ConfigError(
            f"--epochs: expected epochs in 1..{n_epochs} (this run's epochs per task), got {list(epochs)}"
        )
    report_path = out / "stc_gradient_during.json"
    records: dict[str, Any] = {}
    if resume and report_path.exists():
        records = {
            f"{r['task']}/{r['epoch']}": r for r in json.loads(report_path.read_text())["measurements"]
        }
    head = {"like": str(like), "epochs": sorted(set(epochs)), "steps": steps, "seed": seed}
    head |= {"beta": settings.beta, "run_beta": cfg.method.beta}

    def on_epoch_end(trainer: Trainer, task_idx: int, epoch: int) -> None:
        if task_idx == 0 or epoch + 1 not in epochs:  # after the first task the buffer holds samples
            return
        task = trainer.stream[task_idx]
        with untouched(trainer.working, trainer.context):
            state = measure_state(
                trainer.working, trainer.context, trainer.buffer, task, cfg, settings, steps,
                [seed, task_idx, epoch],
            )  # fmt: skip
        records[f"{task_idx + 1}/{epoch + 1}"] = {
            "task": task_idx + 1,
            "task_name": task.name,
            "epoch": epoch + 1,
            "global_step": trainer.progress.global_step,
        } | state
        atomic_write_json(report_path, head | {"measurements": list(records.values())})

    root = Path(data_root) if data_root else ensure_data(cfg, quiet=True)
    train, test = load_tasks(cfg, root)
    train_run(cfg, out, train, test, resume=resume, quiet=quiet, val_tasks=load_val_tasks(cfg, root),
              on_epoch_end=on_epoch_end)  # fmt: skip
    new = read_results(out)
    differs = next(
        (f"{k}{d}" for k in SAME_RUN_KEYS if (d := first_difference(old.get(k), new.get(k)))), None
    )
    measurements = sorted(records.values(), key=lambda r: (r["task"], r["epoch"]))
    return head | {
        "same_run": {"equal": differs is None, "differs_at": differs},
        "measurements": measurements,
    }


def during_markdown(r: dict[str, Any]) -> str:
    same = r["same_run"]
    verdict = (
        "the retrained run equals it (matrices, losses, validation, buffer)"
        if same["equal"]
        else f"**the retrained run differs from it at {same['differs_at']}**"
    )
    lines = [
        f"# The STC's pull inside training: {r['like']}",
        "",
        f"{r['steps']} rebuilt steps at the end of epochs {r['epochs']} of every task after the first, on "
        f"the task's train split + the buffer as it stands, beta = {r['beta']:g}, seed {r['seed']}; "
        f"{verdict}.",
        "",
        _TABLE_HEAD.replace("| run |", "| task, epoch (global step) |"),
        _TABLE_RULE,
    ]
    for m in r["measurements"]:
        lines.append(_table_line(f"{m['task']} {m['task_name']}, {m['epoch']} ({m['global_step']})", m))
    return "\n".join(lines) + "\n"


def during_main(argv: list[str]) -> int:
    """``--during RUN --out DIR``: :func:`during`, written as ``stc_gradient_during.json`` / ``.md``."""
    p = argparse.ArgumentParser(prog="stc_gradient.py --during", description=during.__doc__)
    p.add_argument("like", help="a finished run (its results.json): the configuration retrained")
    p.add_argument("--out", required=True, help="where the retrained run and the report are written")
    p.add_argument("--epochs", type=int, nargs="+", default=[1, 2, 8], help="1-based (default 1 2 8)")
    p.add_argument("--steps", type=int, default=16, help="rebuilt steps per measurement (default 16)")
    p.add_argument("--seed", type=int, default=0, help="seed of the measurement's draws (default 0)")
    p.add_argument("--beta", type=float, help="the STC's weight (default: the run's method.beta)")
    p.add_argument("--data-root", help="dataset root (default: the run's, rendered into the cache if needed)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted --during run in --out")
    p.add_argument("--progress", action="store_true", help="progress bars")
    args = p.parse_args(argv)
    try:
        r = during(Path(args.like), Path(args.out), args.epochs, args.steps, args.seed, args.beta,
                   args.data_root, args.resume, quiet=not args.progress)  # fmt: skip
        text = during_markdown(r)
        write_json_and_markdown(args.out, "stc_gradient_during", r, text)
    except MiniDepthCLError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(text, end="")
    if not r["same_run"]["equal"]:
        print(f"warning: the retrained run differs from {args.like} at {r['same_run']['differs_at']}",
              file=sys.stderr)  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--table"]:
        return table_main(argv[1:])
    if argv[:1] == ["--during"]:
        return during_main(argv[1:])
    p = diagnostic_parser(__doc__, model=False)
    p.add_argument("--task", help="the synthetic task of the stream batches (default: the run's last)")
    p.add_argument("--steps", type=int, default=16, help="rebuilt steps (default 16)")
    p.add_argument(
        "--seed", type=int, default=0, help="seed of the batches, augmentation and crops (default 0)"
    )
    p.add_argument("--beta", type=float, help="the STC's weight (default: the run's method.beta)")
    args = p.parse_args(argv)

    def build(run: Run, model: DepthPoseModel) -> dict[str, Any]:
        return measure(run, args.task, args.steps, args.seed, args.beta, args.data_root)

    return run_diagnostic(args, "stc_gradient", build, to_markdown)


if __name__ == "__main__":
    sys.exit(main())
