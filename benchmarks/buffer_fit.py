"""How well a run fits the samples in its replay buffer, against the rest of the same tasks: memorisation.

Replay trains on the few stored triplets of every old task over and over; the STC adds a pull on those same
triplets towards the context model. Whether that protects an old *task* or only the stored *samples* is a
question of generalisation within the task: a model that fits its buffered triplets ever more closely while
its error on the task's other triplets rises has memorised the buffer.

At a run's checkpoint this tool finds, for every slot of the replay buffer, the training triplet it holds
(the buffer stores the un-augmented uint8 frames: they match one triplet of the task's training split byte for
byte) and scores the working and the context model (the CUDE metrics: median scaling, the task's depth range)
on three sets of every task the buffer holds:

* ``buffer``: the distinct buffered triplets (what replay and the STC train on);
* ``rest``: the other triplets of the task's training split (the same scenes' distribution, never replayed
  after their task);
* ``test``: the task's test split (the matrices' cell).

``rest - buffer`` is the memorisation gap. Two runs of one seed that differ only in the method (ER and
MonoDepthCL of ``reproduce``) draw the same reservoir decisions on the same stream, so they hold the same
triplets: the report lists them, and ``--table`` says whether runs compared on one seed share their buffer.

    python benchmarks/buffer_fit.py runs/table2/monodepthcl-buffer8-seed0
    python benchmarks/buffer_fit.py --table DIR1/buffer_fit.json DIR2/buffer_fit.json   # one line per task
    python benchmarks/buffer_fit.py --table DIR*/buffer_fit.json --model context --pair er monodepthcl \
        --teacher

``--model context`` reads the context model instead of the working one (ER's is ContextDepth); ``--teacher``
adds, per method and buffer, the context minus the working model on the old tasks' three sets: whether the
teacher the STC pulls towards is better than its student on the stored triplets, on the rest of their tasks,
or on neither.

Writes ``buffer_fit.json`` and ``buffer_fit.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minidepthcl.data.tasks import TaskData
from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic, synthetic_task_of_run
from minidepthcl.errors import ConfigError, DataError
from minidepthcl.evaluation.evaluate import per_image_errors
from minidepthcl.experiment import Run
from minidepthcl.models import DepthPoseModel

SETS = ("buffer", "rest", "test")
METRICS = ("abs_rel", "a1")


def _key(frames: torch.Tensor) -> bytes:
    return hashlib.blake2b(frames.contiguous().numpy().tobytes(), digest_size=16).digest()


def buffered_triplets(frames: torch.Tensor, task: TaskData) -> list[int]:
    """The index in ``task`` of the training triplet that each buffered sample of ``frames``
    ``(n, 3, 3, H, W)`` holds.

    Raises:
        DataError: a sample that matches no triplet of ``task`` (the data are not the run's).
    """
    where = {_key(f): i for i, f in enumerate(task.batch(np.arange(len(task)))["frames"])}
    out = []
    for slot, sample in enumerate(frames):
        i = where.get(_key(sample))
        if i is None:
            raise DataError(
                f"buffer: slot {slot} matches no training triplet of {task.name}; the data under the run's "
                "data root are not the ones it was trained on (render seed, sequences, image size)"
            )
        out.append(i)
    return out


def _scores(model: DepthPoseModel, task: TaskData, indices: np.ndarray | None, cfg) -> dict[str, float]:
    if indices is not None and len(indices) == 0:
        return {m: float("nan") for m in METRICS}
    t = cfg.train
    errors = per_image_errors(model, task, "cpu", cfg.eval.batch_size, t.min_depth, t.max_depth, indices)
    return {m: float(errors[m].mean()) for m in METRICS}


def measure(run: Run, data_root: str | None = None) -> dict[str, Any]:
    """The report (module docstring) of ``run``'s checkpoint."""
    if not run.buffers or len(run.buffers[0]) == 0:
        raise ConfigError("run: no replay buffer (or an empty one); this tool needs a run with replay")
    buffer = run.buffers[0]
    names = list(run.config.data.tasks)
    models = {"working": run.working} | ({} if run.context is None else {"context": run.context})
    stored = buffer.task[: len(buffer)]
    tasks = []
    for task_id in sorted(set(stored.tolist())):
        name = names[task_id]
        train = synthetic_task_of_run(run, name, "train", data_root, with_depth=True)
        test = synthetic_task_of_run(run, name, "test", data_root, with_depth=True)
        slots = torch.nonzero(stored == task_id).flatten()
        held = buffered_triplets(buffer.frames[slots], train)
        distinct = np.unique(held)
        rest = np.setdiff1d(np.arange(len(train)), distinct)
        row: dict[str, Any] = {"task": name, "task_id": task_id, "slots": len(held), "triplets": sorted(held)}
        for which, model in models.items():
            row[which] = {
                "buffer": _scores(model, train, distinct, run.config),
                "rest": _scores(model, train, rest, run.config),
                "test": _scores(model, test, None, run.config),
            }
        tasks.append(row)
    return {
        "method": run.config.method.name,
        "buffer_size": buffer.capacity,
        "seed": run.config.seed,
        "checkpoint": dict(run.progress),
        "sequence": names,
        "tasks": tasks,
    }


def _line(name: str, t: dict[str, Any], model: str = "working") -> str:
    b, r, e = (_abs_rel(t, model, k) for k in SETS)
    return (
        f"| {name} | {t['task']} | {t['slots']} ({len(set(t['triplets']))}) | {b:.3f} | {r:.3f} | {e:.3f} | "
        f"{r - b:+.3f} |"
    )


HEAD = [
    "| run | task | slots (distinct) | abs_rel buffer | abs_rel rest of train | abs_rel test "
    "| rest - buffer |",
    "|---|---|---|---|---|---|---|",
]


def to_markdown(r: dict[str, Any]) -> str:
    lines = [
        f"# How {r['run']} fits its replay buffer",
        "",
        f"{r['method']}, buffer {r['buffer_size']}, seed {r['seed']}; checkpoint at task "
        f"{r['checkpoint'].get('task')}, global step {r['checkpoint'].get('global_step')}. abs_rel (median "
        "scaled) on the distinct buffered triplets, on the rest of the task's training split and on its test "
        "split.",
        "",
    ]
    for model in ("working", "context"):
        if r["tasks"] and model in r["tasks"][0]:
            lines += [f"**{model} model**", "", *HEAD]
            lines += [_line(Path(r["run"]).name, t, model) for t in r["tasks"]]
            lines.append("")
    return "\n".join(lines)


def _old(r: dict[str, Any]) -> list[dict[str, Any]]:
    """The rows of a report's old tasks: every task its buffer holds but the sequence's last."""
    return [t for t in r["tasks"] if t["task_id"] != len(r["sequence"]) - 1]


def _abs_rel(t: dict[str, Any], model: str, key: str) -> float:
    if model not in t:
        raise ConfigError(f"--model {model}: the report of task {t['task']} has no {model} model")
    return t[model][key]["abs_rel"]


def _cells(values: dict[str, list[float]]) -> str:
    return " | ".join(f"{np.mean(v):+.4f} ± {np.std(v):.4f}" for v in values.values())


def paired(reports: list[dict[str, Any]], a: str, b: str, model: str = "working") -> list[str]:
    """Per buffer size, method ``b`` minus method ``a`` on the old tasks (every task the buffer holds but the
    sequence's last) of the runs of one seed: per seed the mean over those tasks, then mean ± std over the
    seeds; and each method's memorisation gap (rest - buffer) alike; all of ``model`` (working or context)."""
    by = {(r["method"], r["buffer_size"], r["seed"]): r for r in reports}
    label = "" if model == "working" else f" ({model} models)"
    lines = [
        f"| buffer | seeds | {b} - {a}{label}: abs_rel buffer | rest of train | test | rest - buffer, {a} | "
        f"rest - buffer, {b} |",
        "|---|---|---|---|---|---|---|",
    ]
    for size in sorted({k[1] for k in by}):
        seeds = sorted(s for (m, z, s) in by if m == a and z == size and (b, size, s) in by)
        if not seeds:
            continue
        diff: dict[str, list[float]] = {k: [] for k in (*SETS, "gap_a", "gap_b")}
        for seed in seeds:
            ra, rb = by[(a, size, seed)], by[(b, size, seed)]
            if [t["triplets"] for t in ra["tasks"]] != [t["triplets"] for t in rb["tasks"]]:
                raise ConfigError(
                    f"--pair: the {a} and {b} runs of seed {seed}, buffer {size} hold different triplets"
                )
            old = list(zip(_old(ra), _old(rb)))
            for k in SETS:
                diff[k].append(np.mean([_abs_rel(tb, model, k) - _abs_rel(ta, model, k) for ta, tb in old]))
            for k, side in (("gap_a", 0), ("gap_b", 1)):
                gaps = [_abs_rel(t[side], model, "rest") - _abs_rel(t[side], model, "buffer") for t in old]
                diff[k].append(np.mean(gaps))
        lines.append(f"| {size} | {', '.join(map(str, seeds))} | {_cells(diff)} |")
    return lines


def teacher(reports: list[dict[str, Any]]) -> list[str]:
    """Per method and buffer size, the context minus the working model's abs_rel on the old tasks' buffered
    triplets, the rest of their training split and their test split (negative: the teacher is better): per
    run the mean over its old tasks, then mean ± std over the runs (seeds). Runs without a context model are
    left out."""
    groups: dict[tuple[str, int], dict[int, list[dict[str, Any]]]] = {}
    for r in reports:
        old = _old(r)
        if old and "context" in old[0]:
            groups.setdefault((r["method"], r["buffer_size"]), {})[r["seed"]] = old
    lines = [
        "| method | buffer | seeds | context - working: abs_rel buffer | rest of train | test |",
        "|---|---|---|---|---|---|",
    ]
    for (method, size), by_seed in sorted(groups.items()):
        diff = {
            k: [
                np.mean([t["context"][k]["abs_rel"] - t["working"][k]["abs_rel"] for t in old])
                for old in by_seed.values()
            ]
            for k in SETS
        }
        lines.append(f"| {method} | {size} | {', '.join(map(str, sorted(by_seed)))} | {_cells(diff)} |")
    return lines


def table_main(argv: list[str]) -> int:
    """``--table REPORT.json ...``: one line per run and task (of ``--model``), for every seed whether the
    runs of that seed hold the same triplets, with ``--pair A B`` the paired differences (:func:`paired`) and
    with ``--teacher`` the context minus the working model (:func:`teacher`)."""
    p = argparse.ArgumentParser(prog="buffer_fit.py --table")
    p.add_argument("reports", nargs="+", help="buffer_fit.json files")
    p.add_argument("--pair", nargs=2, metavar=("A", "B"), help="methods to compare, e.g. er monodepthcl")
    p.add_argument(
        "--model", choices=("working", "context"), default="working", help="the model of the lines"
    )
    p.add_argument("--teacher", action="store_true", help="add the context - working model table")
    args = p.parse_args(argv)
    lines, held, reports = list(HEAD), {}, []
    for path in map(Path, args.reports):
        try:
            r = json.loads(path.read_text())
            rows = [_line(path.parent.name, t, args.model) for t in r["tasks"]]
            key = (r["seed"], r["buffer_size"])
            r["sequence"], r["method"]  # a report, or a KeyError
        except ConfigError as err:
            print(f"error: {path}: {err}", file=sys.stderr)
            return 2
        except (OSError, ValueError, KeyError, TypeError) as exc:
            print(f"error: {path}: not a readable buffer_fit report ({exc})", file=sys.stderr)
            return 2
        lines += rows
        held.setdefault(key, []).append(json.dumps([t["triplets"] for t in r["tasks"]]))
        reports.append(r)
    for (seed, size), kinds in sorted(held.items()):
        n = len(kinds)
        verdict = (
            "one run" if n == 1 else "DIFFERENT triplets" if len(set(kinds)) > 1 else "the same triplets"
        )
        lines.append(f"seed {seed}, buffer {size}: {verdict}" + (f" ({n} runs)" if n > 1 else ""))
    if args.pair:
        try:
            lines += ["", *paired(reports, *args.pair, model=args.model)]
        except ConfigError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    if args.teacher:
        lines += ["", *teacher(reports)]
    print("\n".join(lines))
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["--table"]:
        return table_main(argv[1:])
    args = diagnostic_parser(__doc__, model=False).parse_args(argv)
    return run_diagnostic(args, "buffer_fit", lambda run, model: measure(run, args.data_root), to_markdown)


if __name__ == "__main__":
    sys.exit(main())
