"""The harness of the run-diagnostic tools in ``benchmarks/`` (``error_breakdown``, ``loss_alignment``,
``pose_breakdown``, ``intrinsics_error``): their common options, how they read a run and a synthetic task of
it, and the CLI convention they share (one ``error: ...`` line and exit 2 on bad input; ``<stem>.json`` and
``<stem>.md`` written atomically, the markdown printed). Also a run's learned-intrinsics report, which
``reproduce`` puts into the comparison of the learned-K tables."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from minidepthcl.continual.trainer import CHECKPOINT
from minidepthcl.data.synthetic import load_synthetic_task
from minidepthcl.data.tasks import TaskSource
from minidepthcl.errors import CheckpointError, ConfigError, DataError, MiniDepthCLError
from minidepthcl.evaluation.intrinsics import task_intrinsics
from minidepthcl.experiment import Run, load_run, read_results, select_model
from minidepthcl.io import write_json_and_markdown
from minidepthcl.models import DepthPoseModel
from minidepthcl.report.intrinsics import run_markdown

#: The stem of a run's learned-intrinsics report (``intrinsics.json`` / ``intrinsics.md``).
INTRINSICS = "intrinsics"


def diagnostic_parser(description: str | None, model: bool = True) -> argparse.ArgumentParser:
    """A parser with the options of every tool: ``run``, ``--model`` (unless ``model`` is False: a tool that
    reads both models), ``--data-root``, ``--out``."""
    p = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="run directory with checkpoint.pt")
    if model:
        p.add_argument("--model", choices=("working", "context"), default="working")
    p.add_argument("--data-root", help="dataset root (default: the run's, rendered into the cache if needed)")
    p.add_argument("--out", help="output directory (default: the run directory)")
    return p


def run_diagnostic(
    args: argparse.Namespace,
    stem: str,
    build: Callable[[Run, DepthPoseModel], dict[str, Any]],
    to_markdown: Callable[[dict[str, Any]], str],
) -> int:
    """Load ``args.run`` and its ``args.model``, ``build`` the report (after its ``run`` and ``model``
    entries), write and print it; the exit status (2, with one error line, on a :class:`MiniDepthCLError`)."""
    try:
        torch.set_num_threads(1)
        run = load_run(args.run)
        which = getattr(args, "model", "working")
        model = select_model(run, which)
        report = {"run": str(args.run), "model": which} | build(run, model)
        text = to_markdown(report)
        write_json_and_markdown(args.out or args.run, stem, report, text)  # a WriteError when it cannot
    except MiniDepthCLError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(text)
    return 0


def synthetic_task_of_run(
    run: Run, task: str | None, split: str, data_root: str | None = None, with_depth: bool = False
) -> TaskSource:
    """One split of one synthetic task of a loaded run (``--task``, ``--split``, ``--data-root``): the run's
    last task by default, its number of sequences, its data root (rendered into the cache if needed), with
    the GT depth if asked (the GT poses always come along).

    Raises:
        ConfigError: a run on real data (no synthetic ground truth), or ``task`` not one of the run's.
    """
    from minidepthcl.cli import ensure_data  # the CLI's data cache (cli imports the package lazily)

    cfg = run.config
    if cfg.data.real:
        raise ConfigError("run: a run on real data; this tool needs the synthetic ground truth")
    tasks = list(cfg.data.tasks)
    name = task or tasks[-1]
    if name not in tasks:
        raise ConfigError(f"--task: {name!r} is not a task of this run (its tasks: {tasks})")
    root = Path(data_root) if data_root else ensure_data(cfg, quiet=True)
    n = cfg.data.n_train_sequences if split == "train" else cfg.data.n_test_sequences
    return load_synthetic_task(root, name, split, tasks.index(name), max_sequences=n, with_depth=with_depth)


def intrinsics_report(run: Run, model: DepthPoseModel, data_root: str | None = None) -> dict[str, Any]:
    """``{"tasks": ...}``: :func:`~minidepthcl.evaluation.intrinsics.task_intrinsics` of ``model`` on the
    test split of every task of ``run`` (each domain once, in the run's order)."""
    names = dict.fromkeys(run.config.data.tasks)
    tasks = {n: synthetic_task_of_run(run, n, "test", data_root) for n in names}
    return {"tasks": task_intrinsics(model, tasks)}


def learned_intrinsics(
    run_dir: str | Path,
    data_root: str | None = None,
    compute: bool = True,
    results: dict[str, Any] | None = None,
) -> dict[str, Any] | None:
    """The working model's learned-intrinsics report of a finished run (per task), or None for a run with
    the data's K, or on real data (this report's true K is data_synth's).

    Read from the run's ``intrinsics.json`` where it holds the working model's report; otherwise computed from
    ``checkpoint.pt`` (the final weights of a finished run) and written there, with ``intrinsics.md``, so that
    a results folder without checkpoints still has it. With ``compute=False``, None where no such report was
    written. ``results``: the run's ``results.json`` where the caller has read it.

    Raises:
        CheckpointError: neither a working-model ``intrinsics.json`` nor a checkpoint to compute it from.
    """
    run_dir = Path(run_dir)
    config = (results or read_results(run_dir))["config"]
    if not config["model"].get("learn_intrinsics") or config["data"].get("real"):
        return None
    path = run_dir / f"{INTRINSICS}.json"
    if path.exists():
        try:
            report = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(f"intrinsics: cannot read {path} ({exc}); delete it to recompute it") from None
        working = isinstance(report, dict) and report.get("model") == "working"
        if working and isinstance(report.get("tasks"), dict):
            return report
    if not compute:
        return None
    if not (run_dir / CHECKPOINT).exists():
        raise CheckpointError(
            f"{run_dir}: a learned-intrinsics run with neither {INTRINSICS}.json of its working model nor "
            f"{CHECKPOINT} to compute it from"
        )
    run = load_run(run_dir)
    report = {"run": run_dir.name, "model": "working"} | intrinsics_report(run, run.working, data_root)
    write_json_and_markdown(run_dir, INTRINSICS, report, run_markdown(report))
    return report


def attach_learned_intrinsics(
    runs: list[dict[str, Any]], dirs: list[Path], data_root: str | None = None, compute: bool = True
) -> None:
    """Give every learned-K run of ``runs`` (``results.json`` dicts of the run folders ``dirs``) its
    working model's report as ``"learned_intrinsics"`` (per task), for the comparison's table. With
    ``compute=False`` only the reports already written are read (``report``: folders may lack checkpoints)."""
    for res, d in zip(runs, dirs):
        report = learned_intrinsics(d, data_root, compute, res)
        if report is not None:
            res["learned_intrinsics"] = report["tasks"]
