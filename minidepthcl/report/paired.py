"""Is a ranking larger than seed noise, and is the teacher worth having? Paired differences, teacher quality.

Two readings that the Table-2 comparison (mean ± std per method) cannot give:

* **Paired differences.** Two CL methods trained with the same seed see the same data order, augmentation and
  reservoir draws up to where they differ, so their per-seed difference removes the variance they share. For
  each pair of CL methods at one buffer size, :func:`paired_differences` gives ``A - B`` per seed, its mean
  and standard deviation, and how many seeds favour ``A``. The ranking is "larger than seed noise" when the
  mean's magnitude exceeds the spread.
* **Teacher quality.** The STC term pulls the working model towards the context model (the teacher) on the
  memory samples, so it can only help where the teacher is at least as good as the student on earlier tasks.
  :func:`teacher_quality` gives, after each task ``i``, ``context - working`` on every test set ``j <= i``
  (abs_rel: negative = the teacher is better), from the two matrices a run with a context model records.
"""

from __future__ import annotations

from itertools import combinations
from typing import Any

import numpy as np

from minidepthcl.errors import DataError
from minidepthcl.reference.metrics import LOWER_IS_BETTER
from minidepthcl.report.summary import matrix
from minidepthcl.report.tables import (
    TABLE2_COLUMNS,
    base_label,
    buffer_label_of,
    buffer_labels,
    buffer_of,
    table_rows_of,
)

#: The rows of Table 2 that are continual-learning methods (the bounds Joint and NCT are not compared).
_BOUNDS = ("Joint", "NCT")


def _cl_cells(runs: list[dict[str, Any]]) -> dict[tuple[str, str], dict[int, dict[tuple[str, str], float]]]:
    """``{(buffer, label): {seed: {(summary, metric): value}}}`` for the CL rows of every run."""
    out: dict[tuple[str, str], dict[int, dict[tuple[str, str], float]]] = {}
    for res in runs:
        cfg = res["config"]
        if not cfg["method"]["replay"]:
            continue
        buffer = buffer_of(res)
        for label, model in table_rows_of(res):
            if base_label(label) in _BOUNDS:
                continue
            per_seed = out.setdefault((buffer, label), {})
            seed = int(cfg["seed"])
            summary = res["models"][model]["summary"]
            cells = {(s, m): summary[m][s] for s, m in TABLE2_COLUMNS}
            # An ``er`` and a ``contextdepth`` run of one seed are the same training: same cells, kept once.
            if per_seed.setdefault(seed, cells) != cells:
                raise DataError(f"report: two different {label} runs with buffer {buffer} and seed {seed}")
    return out


def paired_differences(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per-seed differences ``A - B`` of every pair of CL methods at the same buffer, on the Table-2 columns.

    Only seeds both methods ran are paired. Returns rows ``{"buffer", "a", "b", "seeds", "cells"}`` where
    ``cells[(summary, metric)] = {"diffs": [...], "mean", "std", "a_better"}`` (``std`` is the population std
    over seeds, as in the comparison table; ``a_better`` counts the seeds on which ``A`` is better, by the
    metric's direction). Rows follow the order of :func:`minidepthcl.report.tables.comparison_rows`.
    """
    cells_by_row = _cl_cells(runs)
    label_of = buffer_labels(runs)
    order = {"ER": 0, "ContextDepth": 1, "MonoDepthCL": 2}
    by_buffer: dict[str, list[str]] = {}
    for buffer, label in cells_by_row:
        by_buffer.setdefault(buffer, []).append(label)
    rows = []
    for buffer in sorted(by_buffer, key=int):
        labels = sorted(by_buffer[buffer], key=lambda name: (order.get(base_label(name), 9), name))
        for a, b in combinations(labels, 2):
            A, B = cells_by_row[(buffer, a)], cells_by_row[(buffer, b)]
            seeds = sorted(set(A) & set(B))
            if not seeds:
                continue
            cells = {}
            for col in TABLE2_COLUMNS:
                pairs = [(A[s][col], B[s][col]) for s in seeds]
                if any(x is None or y is None for x, y in pairs):
                    cells[col] = None
                    continue
                d = np.array([x - y for x, y in pairs], dtype=float)
                better = d < 0 if LOWER_IS_BETTER[col[1]] else d > 0
                cells[col] = {
                    "diffs": d.tolist(),
                    "mean": float(d.mean()),
                    "std": float(d.std()),
                    "a_better": int(better.sum()),
                }
            rows.append(
                {
                    "buffer": buffer,
                    "buffer_label": label_of[buffer],
                    "a": a,
                    "b": b,
                    "seeds": seeds,
                    "cells": cells,
                }
            )
    return rows


def paired_table(rows: list[dict[str, Any]], metric: str = "abs_rel") -> str:
    """Markdown: one line per pair, mu_final / mu_overall / SPTO of ``metric`` as mean ± std [per seed]."""
    cols = [(s, m) for s, m in TABLE2_COLUMNS if m == metric]
    head = (
        "| Buffer | A - B | seeds | " + " | ".join(f"{s} {m}" for s, m in cols) + " | A better (mu_final) |"
    )
    lines = [head, "|---" * (len(cols) + 4) + "|"]
    for r in rows:
        out = []
        for col in cols:
            c = r["cells"][col]
            out.append(
                "--"
                if c is None
                else f"{c['mean']:+.3f} ± {c['std']:.3f} [" + ", ".join(f"{v:+.3f}" for v in c["diffs"]) + "]"
            )
        final = r["cells"][("final", metric)]
        wins = "--" if final is None else f"{final['a_better']}/{len(r['seeds'])}"
        lines.append(
            f"| {r['buffer_label']} | {r['a']} - {r['b']} | {', '.join(map(str, r['seeds']))} | "
            + " | ".join(out)
            + f" | {wins} |"
        )
    return "\n".join(lines) + "\n"


def teacher_quality(results: dict[str, Any], metric: str = "abs_rel") -> list[list[float]] | None:
    """``context - working`` of ``metric`` after each task ``i`` on test sets ``j <= i``; None without both.

    Row ``i`` has ``i + 1`` entries (tasks seen so far, the current one last). For a lower-is-better metric a
    negative entry means the context model (the STC's teacher) is better than the working model there.
    """
    models = results["models"]
    if results["joint"] or "context" not in models or "working" not in models:
        return None
    diff = matrix(results, metric, "context") - matrix(results, metric, "working")
    return [diff[i, : i + 1].tolist() for i in range(diff.shape[0])]


def teacher_worse_on_earlier(results: dict[str, Any], metric: str = "abs_rel") -> float | None:
    """The largest amount by which the teacher is worse than the student on an *earlier* task (0 if never).

    The issue's target "the context model is no worse than the working model on every earlier task at the end
    of each task" holds exactly when this is <= 0. None for runs without a context model or with one task.
    """
    rows = teacher_quality(results, metric)
    if rows is None or len(rows) < 2:
        return None
    sign = 1.0 if LOWER_IS_BETTER[metric] else -1.0
    earlier = [sign * v for row in rows[1:] for v in row[:-1]]
    return float(max(0.0, max(earlier)))


def teacher_json(runs: list[dict[str, Any]], metric: str = "abs_rel") -> list[dict[str, Any]]:
    """One entry per run with a context model: its name, :func:`teacher_quality` and the worst earlier gap."""
    out = []
    for res in runs:
        rows = teacher_quality(res, metric)
        if rows is not None:
            out.append(
                {
                    "run": f"{res['method']} buffer {buffer_label_of(res)} seed {res['config']['seed']}"
                    + (f" ({res['variant']})" if res.get("variant") else ""),
                    "metric": metric,
                    "context_minus_working": rows,
                    "worst_on_earlier": teacher_worse_on_earlier(res, metric),
                }
            )
    return out


def teacher_table(entries: list[dict[str, Any]]) -> str:
    """Markdown of :func:`teacher_json`'s entries: a line per run, ``context - working`` after each task; ""
    if there are none."""
    if not entries:
        return ""
    lines = [
        f"| run | after each task: context - working {entries[0]['metric']} on the tasks seen (earlier ..., "
        "current) "
        "| worst on an earlier task |",
        "|---|---|---|",
    ]
    for e in entries:
        cells = " / ".join(
            "[" + ", ".join(f"{v:+.3f}" for v in row) + "]" for row in e["context_minus_working"]
        )
        worst = e["worst_on_earlier"]
        lines.append(f"| {e['run']} | {cells} | {'--' if worst is None else f'{worst:.3f}'} |")
    return "\n".join(lines) + "\n"


def paired_json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """JSON-ready form of :func:`paired_differences` (cell keys ``"summary/metric"``)."""
    return [
        {
            **{k: r[k] for k in ("buffer", "buffer_label", "a", "b", "seeds")},
            "cells": {f"{s}/{m}": c for (s, m), c in r["cells"].items()},
        }
        for r in rows
    ]
