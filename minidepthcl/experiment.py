"""A run from configuration to files: load the tasks, train (or resume), write results, table and figures.

``minidepthcl train`` is :func:`train_run`; ``minidepthcl reproduce`` is several of them and
:func:`write_comparison` (the Table-2-style comparison); ``minidepthcl report`` is :func:`write_outputs` /
:func:`write_comparison` on saved results. Rendering the synthetic data is the CLI's job (it is the only
module that imports ``data_synth``).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from minidepthcl import paper_tables
from minidepthcl.config import EXECUTION_KEYS, RunConfig, from_dict, to_dict, without_inert_keys
from minidepthcl.continual import distributed
from minidepthcl.continual.buffer import ReservoirBuffer
from minidepthcl.continual.trainer import CHECKPOINT, Trainer, config_change
from minidepthcl.data.synthetic import load_synthetic_task
from minidepthcl.data.tasks import TaskSource
from minidepthcl.errors import CheckpointError, ConfigError, DataError, MiniDepthCLError
from minidepthcl.io import (
    LOCK,
    atomic_write_bytes,
    atomic_write_json,
    load_checkpoint,
    make_dir,
    remove_stale_temporaries,
    run_lock,
)
from minidepthcl.jobs import FIRST_TASK
from minidepthcl.models import DepthPoseModel
from minidepthcl.report import figures, intrinsics, paired, tables
from minidepthcl.report.summary import RESULTS_FORMAT, build_results, split_view

RESULTS = "results.json"


def load_tasks(cfg: RunConfig, root: str | Path | None) -> tuple[list[TaskSource], list[TaskSource]]:
    """Train and test splits of every task: ``data.real`` entries, else the synthetic dataset at ``root``."""
    train, test = [], []
    size = (cfg.model.image_height, cfg.model.image_width)
    for i, name in enumerate(cfg.data.tasks):
        if cfg.data.real:
            from minidepthcl.data.real import load_real_task

            e = cfg.data.real[i]
            options = dict(e.get("options", {}))
            train.append(
                load_real_task(e["domain"], e["root"], e["train_split"], "train", i, size, **options)
            )
            test.append(load_real_task(e["domain"], e["root"], e["test_split"], "test", i, size, **options))
            continue
        if root is None:
            raise DataError("data: no dataset root (render the synthetic tasks or pass --data-root)")
        n_train = cfg.data.n_train_sequences
        # The training split's GT depth is read only by the diagnostics.oracle_depth objective.
        with_depth = True if cfg.diagnostics.oracle_depth else None
        train.append(
            load_synthetic_task(root, name, "train", i, max_sequences=n_train, with_depth=with_depth)
        )
        test.append(load_synthetic_task(root, name, "test", i, max_sequences=cfg.data.n_test_sequences))
    H, W = train[0].image_size
    if (H, W) != (cfg.model.image_height, cfg.model.image_width):
        raise DataError(
            f"data: images in {root} are {H}x{W} but the model expects "
            f"{cfg.model.image_height}x{cfg.model.image_width}"
        )
    return train, test


def load_val_tasks(cfg: RunConfig, root: str | Path | None) -> list[TaskSource]:
    """The validation split of every task (``data.n_val_sequences`` synthetic sequences each); empty without
    one. Real datasets have none: the authors' split lists are train and test only (docs/real_datasets.md)."""
    if cfg.data.real or cfg.data.n_val_sequences == 0:
        return []
    if root is None:
        raise DataError("data: no dataset root (render the synthetic tasks or pass --data-root)")
    n = cfg.data.n_val_sequences
    missing = [name for name in cfg.data.tasks if not (Path(root) / name / "val").is_dir()]
    if missing:
        raise DataError(
            f"data: {root} has no validation split for {', '.join(missing)} (rendered before it existed?): "
            f"render it with `minidepthcl render` and the same options, or pass --set data.n_val_sequences=0"
        )
    return [
        load_synthetic_task(root, name, "val", i, max_sequences=n) for i, name in enumerate(cfg.data.tasks)
    ]


def check_run_dir(out_dir: str | Path, resume: bool) -> None:
    """Refuse to overwrite a run (without ``resume``), to resume where there is no checkpoint, or a run
    directory that is a file."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise CheckpointError(f"--out: {out_dir} is a file; expected a run directory (new or to resume)")
    if not resume and ((out_dir / CHECKPOINT).exists() or (out_dir / RESULTS).exists()):
        raise CheckpointError(
            f"--out: {out_dir} already holds a run; pass --resume to continue it or choose another directory"
        )
    if resume and not (out_dir / CHECKPOINT).exists():
        raise CheckpointError(f"--resume: no checkpoint in {out_dir}")


def existing_run(out_dir: str | Path, cfg: RunConfig, overwrite: bool = False) -> str:
    """What ``out_dir`` holds for a run of ``cfg`` (``reproduce``, before it trains anything).

    ``"new"``: no run; ``"finished"``: a ``results.json`` of this configuration; ``"resume"``: a checkpoint of
    it; ``"changed"`` (only with ``overwrite``): another configuration's run, to be replaced
    (:func:`discard_run`). Device and thread count are not compared (``config_change``), and a finished run
    evaluated per epoch (``eval.per_epoch``) is this configuration's run without it too. Without
    ``overwrite`` another configuration's run raises :class:`ConfigError` naming the folder and the first key
    that differs: a reused run must never stand in a table for the command that asked for it.
    """
    out_dir = Path(out_dir)
    if (out_dir / RESULTS).exists():
        saved, state = read_results(out_dir)["config"], "finished"
    elif (out_dir / CHECKPOINT).exists():
        saved, state = load_checkpoint(out_dir / CHECKPOINT)["config"], "resume"
    else:
        return "new"
    current = to_dict(cfg)
    if state == "finished" and not cfg.eval.per_epoch and saved.get("eval", {}).get("per_epoch"):
        # a finished run scored after every epoch holds every number a run without would write (its curves
        # are extra), so it serves a request without --per-epoch; the other way round it lacks the curves
        current = {**current, "eval": {**current["eval"], "per_epoch": True}}
    change = config_change(saved, current)
    if change is None:
        return state
    if overwrite:
        return "changed"
    raise ConfigError(
        f"--out: {out_dir} holds a run of another configuration ({change}); pass --overwrite to retrain it "
        "(its files are replaced) or choose another --out"
    )


#: Every file :func:`train_run` writes into a run directory (what :func:`discard_run` removes).
RUN_FILES = (RESULTS, CHECKPOINT, FIRST_TASK, "table.md", "heatmap_abs_rel.png", "curves.png")


def discard_run(out_dir: str | Path) -> None:
    """Remove a run's files (:data:`RUN_FILES`, nothing else) from ``out_dir``, under its lock."""
    with run_lock(out_dir):
        for name in RUN_FILES:
            (Path(out_dir) / name).unlink(missing_ok=True)


def train_run(
    cfg: RunConfig,
    out_dir: str | Path,
    train_tasks: list[TaskSource],
    test_tasks: list[TaskSource],
    resume: bool = False,
    quiet: bool = False,
    stop_after_step: int | None = None,
    log: Callable[[str], None] | None = None,
    first_task_out: str | Path | None = None,
    start_from: str | Path | None = None,
    val_tasks: list[TaskSource] | None = None,
    on_epoch_end: Callable[[Trainer, int, int], None] | None = None,
) -> dict[str, Any]:
    """Train one configuration and write ``results.json``, ``table.md`` and the figures into ``out_dir``.

    ``val_tasks`` (:func:`load_val_tasks`) are scored wherever the test sets are; their matrices go to the
    results' ``validation`` section.

    With ``resume`` the run continues from ``out_dir/checkpoint.pt``; without it, an ``out_dir`` that already
    holds a run is refused (nothing is overwritten). The main process holds the directory's
    :func:`~minidepthcl.io.run_lock` throughout (a second writer fails at once) and first removes the
    temporary files a killed writer left. ``first_task_out`` keeps a copy of the end-of-first-task
    checkpoint there; ``start_from`` (not with ``resume``) starts at the second task from such a copy written
    by a run with the same first task (:meth:`Trainer.start_after_first_task`). ``on_epoch_end`` is the
    trainer's hook (a diagnostic that must leave the run as it is: ``benchmarks/stc_gradient.py --during``).
    """
    if resume and start_from is not None:
        raise ValueError("start_from: a resumed run continues from its own checkpoint")
    out_dir = Path(out_dir)
    check_run_dir(out_dir, resume)
    options = {"resume": resume, "quiet": quiet, "stop_after_step": stop_after_step, "log": log}
    options["val_tasks"] = val_tasks
    options["on_epoch_end"] = on_epoch_end
    with writing_run(out_dir, resume):
        return _train(cfg, out_dir, train_tasks, test_tasks, first_task_out, start_from, **options)


@contextmanager
def writing_run(out_dir: Path, resume: bool) -> Iterator[None]:
    """The main process holds ``out_dir``'s :func:`~minidepthcl.io.run_lock` (checked again under it) and
    removes the temporary files a killed writer left; the other ranks of a torchrun job never write."""
    if not distributed.from_env().is_main:
        yield
        return
    created = not out_dir.exists()
    with run_lock(out_dir):
        check_run_dir(out_dir, resume)
        remove_stale_temporaries(out_dir)
        try:
            yield
        except BaseException:
            if created:  # failed before writing anything (bad data, full disk): leave no empty run folder
                _remove_if_only_lock(out_dir)
            raise


def _remove_if_only_lock(out_dir: Path) -> None:
    try:
        if [p.name for p in out_dir.iterdir()] == [LOCK]:
            (out_dir / LOCK).unlink()
            out_dir.rmdir()
    except OSError:
        pass  # best effort: the error being raised is the one to report


def _train(
    cfg: RunConfig,
    out_dir: Path,
    train_tasks: list[TaskSource],
    test_tasks: list[TaskSource],
    first_task_out: str | Path | None,
    start_from: str | Path | None,
    resume: bool,
    quiet: bool,
    stop_after_step: int | None,
    log: Callable[[str], None] | None,
    val_tasks: list[TaskSource] | None,
    on_epoch_end: Callable[[Trainer, int, int], None] | None,
) -> dict[str, Any]:
    make_dir(out_dir)
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    trainer = Trainer(
        cfg,
        train_tasks,
        test_tasks,
        out_dir,
        quiet=quiet,
        stop_after_step=stop_after_step,
        log=log,
        first_task_out=first_task_out,
        val_tasks=val_tasks,
        on_epoch_end=on_epoch_end,
    )
    if resume:
        trainer.resume()
    elif start_from is not None:
        trainer.start_after_first_task(start_from)
        trainer.save_checkpoint()  # the run now resumes from its own directory
    t0 = time.perf_counter()
    raw = trainer.run()
    raw["timings"]["wall_s_last_session"] = time.perf_counter() - t0
    extra = {}
    if trainer.buffer is not None:
        extra["buffer"] = {
            "capacity": trainer.buffer.capacity,
            "n_seen": trainer.buffer.n_seen,
            "task_counts": trainer.buffer.task_counts(),
        }
    results = build_results(to_dict(cfg), [t.name for t in test_tasks], raw, extra)
    if trainer.dist.is_main:  # in a torchrun job every rank holds the same results; rank 0 writes them
        write_outputs(results, out_dir)
    return results


@dataclass
class Run:
    """A run directory loaded back: its configuration, models, replay buffers and results.

    Attributes:
        config: the run's :class:`RunConfig`.
        working: the working model (eval mode).
        context: the context model, or None.
        buffers: the replay buffer of every rank (one for a single process), empty without replay.
        results: ``results.json`` if the run finished, else None.
        progress: where the checkpoint stands (``task``, ``epoch``, ``step_in_epoch``, ``global_step``).
    """

    config: RunConfig
    working: DepthPoseModel
    context: DepthPoseModel | None
    buffers: list[ReservoirBuffer]
    results: dict[str, Any] | None
    progress: dict[str, int]


def load_run(out_dir: str | Path) -> Run:
    """Load ``out_dir/checkpoint.pt`` (and ``results.json`` when present) into models and buffers."""
    out_dir = Path(out_dir)
    state = load_checkpoint(out_dir / CHECKPOINT)
    cfg = from_dict(state["config"])
    models = []
    for key in ("working", "context"):
        if state.get(key) is None:
            models.append(None)
            continue
        model = DepthPoseModel.from_config(cfg.model.replace(pretrained=""))
        model.load_state_dict(state[key])
        models.append(model.eval())
    buffers = []
    for entry in state["buffer"] or []:
        if entry is not None:
            buf = ReservoirBuffer(int(entry["capacity"]), tuple(entry["frames"].shape[1:]))
            buf.load_state_dict(entry)
            buffers.append(buf)
    results = read_results(out_dir) if (out_dir / RESULTS).exists() else None
    return Run(cfg, models[0], models[1], buffers, results, dict(state["progress"]))


def select_model(run: Run, which: str) -> DepthPoseModel:
    """The run's ``"working"`` or ``"context"`` model; a :class:`ConfigError` naming ``--model`` otherwise."""
    if which not in ("working", "context"):
        raise ConfigError(f"--model: expected 'working' or 'context', got {which!r}")
    model = run.working if which == "working" else run.context
    if model is None:
        raise ConfigError(f"--model: this run has no {which} model")
    return model


def write_outputs(results: dict[str, Any], out_dir: str | Path) -> None:
    """``results.json``, ``table.md``, ``heatmap_abs_rel.png`` and (with per-epoch data) ``curves.png``; with
    a validation split also ``table_val.md``."""
    out_dir = Path(out_dir)
    atomic_write_json(out_dir / RESULTS, results)
    atomic_write_bytes(out_dir / "table.md", tables.run_table(results).encode())
    if "validation" in results:
        atomic_write_bytes(out_dir / "table_val.md", tables.run_table(split_view(results, "val")).encode())
    figures.heatmap(results, out_dir / "heatmap_abs_rel.png", "abs_rel")
    figures.curves(results, out_dir / "curves.png", "a1")


def read_results(path: str | Path) -> dict[str, Any]:
    """Load a ``results.json`` (a run directory or the file itself), with a clear error if it is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / RESULTS
    try:
        results = json.loads(path.read_text())
    except FileNotFoundError:
        raise DataError(f"results: no results file {path}") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"results: cannot read {path} ({exc}); rerun the run that wrote it") from None
    if not isinstance(results, dict) or results.get("format") != RESULTS_FORMAT:
        raise DataError(f"results: {path} is not a minidepthcl results file")
    return results


#: Keys that never make two runs of one method different variants: what a comparison groups by (seed, buffer
#: size), where the data lies, how a run executed, and whether it was also scored after every epoch (which
#: trains and draws nothing: its task-end matrices are the same numbers, tests/continual/test_validation.py).
_NOT_A_VARIANT = ("seed", "method.buffer_size", "data.root", "eval.per_epoch", *EXECUTION_KEYS)


def _flat_config(config: dict[str, Any]) -> dict[str, Any]:
    """Dotted keys of a saved config, completed with the defaults of its version (``from_dict``), so that a
    key an older run did not save is not a difference."""
    try:
        config = to_dict(from_dict(config))
    except MiniDepthCLError:  # e.g. a real dataset's root not on this machine: compare what was saved
        pass
    config = without_inert_keys(config)  # an ER run is the same under either stc_pass: not a variant
    out: dict[str, Any] = {}

    def walk(d: dict[str, Any], prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict):
                walk(v, f"{prefix}{k}.")
            else:
                out[prefix + k] = v

    walk(config, "")
    return out


def label_variants(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs (shallow copies), each run of a method whose configurations differ among them given a
    ``variant`` naming the keys that differ and its values, e.g. ``"method.context_bn=train"``.

    A comparison then keeps configurations of one method apart (its own row, paired with the others seed by
    seed) instead of averaging them or refusing them: ``report`` over the runs of several ``--set`` values
    is an ablation table. Seed, buffer size, data root and execution settings are never variants.
    """
    flat = [_flat_config(r["config"]) for r in runs]
    out = [dict(r) for r in runs]
    by_method: dict[str, list[int]] = {}
    for i, r in enumerate(runs):
        by_method.setdefault(r["method"], []).append(i)
    for idx in by_method.values():
        keys = sorted({k for i in idx for k in flat[i]} - set(_NOT_A_VARIANT))
        varying = [k for k in keys if len({json.dumps(flat[i].get(k)) for i in idx}) > 1]
        for i in idx:
            if varying:
                out[i]["variant"] = ", ".join(f"{k}={_value(flat[i].get(k))}" for k in varying)
    return out


def label_buffers(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs (shallow copies), each replay run given a ``buffer_label`` (``"8 (≈ paper 200)"``,
    :func:`paper_tables.run_buffer_label`) that the comparison tables print in their buffer column."""
    out = [dict(r) for r in runs]
    for r in out:
        if r["config"]["method"]["replay"]:
            try:
                r["buffer_label"] = paper_tables.run_buffer_label(from_dict(r["config"]))
            except MiniDepthCLError:  # a saved config that no longer validates here: the bare count
                pass
    return out


def _value(v: Any) -> str:
    return v if isinstance(v, str) else json.dumps(v)


def write_comparison(
    runs: list[dict[str, Any]], out_dir: str | Path, notes: str = "", split: str = "test"
) -> str:
    """``comparison.md`` and ``comparison.json`` (Table 2 style, mean ± std over seeds); returns the table.

    ``notes`` (Markdown) follows the table in ``comparison.md``: e.g. the buffers' paper equivalents and the
    paper's own numbers of a ``reproduce --experiment``. ``split="val"`` compares the runs' validation
    matrices instead (paired differences and teacher quality too), into ``comparison_val.md`` / ``.json``.
    Runs that carry ``learned_intrinsics`` (``diagnostics.attach_learned_intrinsics``) add its table to the
    test comparison (the report is of the test triplets).
    """
    runs = [split_view(r, split) for r in label_buffers(label_variants(runs))]
    rows = tables.comparison_rows(runs)
    md = tables.comparison_table(rows)
    pairs = paired.paired_differences(runs)
    tasks = runs[0]["tasks"] if runs else []
    which = ", validation sets" if split == "val" else ""
    header = f"# Comparison on {' -> '.join(tasks)} ({len(runs)} runs{which})\n\n"
    stem = "comparison_val" if split == "val" else "comparison"
    sections = [header + md] + ([notes] if notes else [])
    if pairs:
        sections.append(
            "## Paired differences (same seed; negative abs_rel = A better)\n\n" + paired.paired_table(pairs)
        )
    teacher = paired.teacher_json(runs)
    if teacher:
        sections.append(
            "## Teacher quality (context - working abs_rel; negative = teacher better)\n\n"
            + paired.teacher_table(teacher)
        )
    k_rows = intrinsics.intrinsics_rows(runs) if split == "test" else []
    if k_rows:
        sections.append(
            "## Learned intrinsics (working model, test triplets; each run's median error, mean ± std over "
            "seeds)\n\n" + intrinsics.intrinsics_table(k_rows)
        )
    atomic_write_bytes(Path(out_dir) / f"{stem}.md", "\n".join(sections).encode())
    summary = {
        "tasks": tasks,
        "split": split,
        "rows": tables.comparison_json(rows),
        "paired": paired.paired_json(pairs),
        "teacher_quality": teacher,
    }
    if k_rows:
        summary["learned_intrinsics"] = intrinsics.intrinsics_json(k_rows)
    atomic_write_json(Path(out_dir) / f"{stem}.json", summary)
    return md
