"""Markdown tables: one run's matrices and summary, and the Table-2-style comparison across runs."""

from __future__ import annotations

from typing import Any

import numpy as np

from minidepthcl.reference.metrics import LOWER_IS_BETTER
from minidepthcl.report.summary import SUMMARY_NAMES, matrix

#: The paper's Table 2 columns: (summary, metric) for mu_final, mu_overall, SPTO x (abs_rel, RMSE, a1).
TABLE2_COLUMNS = [(s, m) for s in ("final", "overall", "spto") for m in ("abs_rel", "rmse", "a1")]
_SUMMARY_LABEL = {
    "final": "mu_final",
    "overall": "mu_overall",
    "spto": "SPTO",
    "stability": "A_S",
    "plasticity": "A_P",
    "bwt": "BWT",
    "forgetting": "forgetting",
}


def _arrow(metric: str) -> str:
    return "↓" if LOWER_IS_BETTER[metric] else "↑"


def _fmt(v: float | None, digits: int = 3) -> str:
    return "--" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def matrix_table(results: dict[str, Any], metric: str, model: str | None = None) -> str:
    """The task-wise matrix A of one metric: rows = after training task i, columns = test set j."""
    A = matrix(results, metric, model)
    tasks = results["tasks"]
    rows_names = (
        ["joint (all tasks)"] if results["joint"] else [f"after {i + 1}: {t}" for i, t in enumerate(tasks)]
    )
    lines = [f"| {metric} {_arrow(metric)} | " + " | ".join(tasks) + " |", "|---" * (len(tasks) + 1) + "|"]
    for name, row in zip(rows_names, A):
        lines.append(f"| {name} | " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(lines)


def run_table(results: dict[str, Any]) -> str:
    """``table.md`` of one run: summary of every evaluated model, then the matrices of the reported model."""
    out = [f"# {results['method']} on {' -> '.join(results['tasks'])}", ""]
    metrics_shown = ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1")
    for model, data in results["models"].items():
        tag = " (reported)" if model == results["report_model"] else ""
        out += [
            f"## {model} model{tag}",
            "",
            "| metric | " + " | ".join(_SUMMARY_LABEL[s] for s in SUMMARY_NAMES) + " |",
            "|---" * (len(SUMMARY_NAMES) + 1) + "|",
        ]
        for metric in metrics_shown:
            s = data["summary"][metric]
            out.append(
                f"| {metric} {_arrow(metric)} | " + " | ".join(_fmt(s[k]) for k in SUMMARY_NAMES) + " |"
            )
        out.append("")
        for metric in ("abs_rel", "rmse", "a1"):
            out += [matrix_table(results, metric, model), ""]
    t = results.get("timings", {})
    if t:
        out.append(
            f"Training {sum(t.get('train_s', [])):.0f} s, evaluation {sum(t.get('eval_s', [])):.0f} s, "
            f"{sum(t.get('steps', []))} steps."
        )
    return "\n".join(out) + "\n"


def buffer_of(res: dict[str, Any]) -> str:
    """The buffer size of a run as the key of its comparison rows: the count, or ``"--"`` without replay."""
    method = res["config"]["method"]
    return str(method["buffer_size"]) if method["replay"] else "--"


def buffer_label_of(res: dict[str, Any]) -> str:
    """What the tables print for the buffer of a run: its ``buffer_label`` (``"8 (≈ paper 200)"``,
    ``experiment.label_buffers``) where it has one, else :func:`buffer_of`."""
    return res.get("buffer_label", buffer_of(res))


def buffer_labels(runs: list[dict[str, Any]]) -> dict[str, str]:
    """Buffer key (:func:`buffer_of`) -> what the tables print for it (:func:`buffer_label_of`); the first
    run of a buffer names it, so every table of one comparison prints a buffer the same way."""
    labels: dict[str, str] = {}
    for res in runs:
        labels.setdefault(buffer_of(res), buffer_label_of(res))
    return labels


def comparison_rows(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Group results by (buffer, method label) over seeds; ER runs also give the ContextDepth row.

    Returns rows ``{"buffer", "buffer_label", "method", "n_seeds", "cells": {(summary, metric): (mean,
    std)}}`` in the paper's order: Joint, NCT, then per buffer ER, ContextDepth, MonoDepthCL (and
    ablations). ``buffer`` is the count; ``buffer_label`` what the table prints, a run's own
    ``buffer_label`` where it has one (``"8 (≈ paper 200)"``, ``experiment.label_buffers``).
    """
    groups: dict[tuple[str, str], list[dict[str, float | None]]] = {}
    labels_of = buffer_labels(runs)
    for res in runs:
        buffer = buffer_of(res)
        labels = table_rows_of(res)
        for label, model in labels:
            cells = {}
            for s, m in TABLE2_COLUMNS:
                cells[(s, m)] = res["models"][model]["summary"][m][s]
            groups.setdefault((buffer, label), []).append(cells)
    order = {"Joint": 0, "NCT": 1, "ER": 2, "ContextDepth": 3, "MonoDepthCL": 4}
    keys = sorted(
        groups,
        key=lambda k: (
            k[0] != "--",
            int(k[0]) if k[0].isdigit() else 0,
            order.get(base_label(k[1]), 9),
            k[1],
        ),
    )
    rows = []
    for key in keys:
        seeds = groups[key]
        cells = {}
        for col in TABLE2_COLUMNS:
            vals = np.array([c[col] for c in seeds if c[col] is not None], dtype=float)
            cells[col] = (float(vals.mean()), float(vals.std())) if len(vals) else (None, None)
        rows.append(
            {
                "buffer": key[0],
                "buffer_label": labels_of[key[0]],
                "method": key[1],
                "n_seeds": len(seeds),
                "cells": cells,
            }
        )
    return rows


def table_rows_of(res: dict[str, Any]) -> list[tuple[str, str]]:
    """Which rows of Table 2 a run gives, as (label, model): ER runs give ER and ContextDepth. A run with a
    ``variant`` (``experiment.label_variants``: one of several configurations of its method) has it in its
    labels, e.g. ``"MonoDepthCL (method.context_bn=train)"``."""
    name = res["method"]
    rows = {
        "joint": [("Joint", "working")],
        "nct": [("NCT", "working")],
        "er": [("ER", "working"), ("ContextDepth", "context")],
        "contextdepth": [("ER", "working"), ("ContextDepth", "context")],
        "monodepthcl": [("MonoDepthCL", "working")],
    }.get(name, [(name, res["report_model"])])
    variant = res.get("variant")
    return [(f"{label} ({variant})", model) for label, model in rows] if variant else rows


def base_label(label: str) -> str:
    """``"MonoDepthCL (method.context_bn=train)"`` -> ``"MonoDepthCL"``: the method of a (variant) label."""
    return label.split(" (", 1)[0]


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """Table 2 of the paper for these runs (mean ± std over seeds)."""
    head = "| Buffer | Method | seeds | " + " | ".join(
        f"{_SUMMARY_LABEL[s]} {m} {_arrow(m)}" for s, m in TABLE2_COLUMNS
    )
    lines = [head + " |", "|---" * (len(TABLE2_COLUMNS) + 3) + "|"]
    for r in rows:
        cells = []
        for col in TABLE2_COLUMNS:
            mean, std = r["cells"][col]
            cells.append(
                "--" if mean is None else (f"{mean:.3f} ± {std:.3f}" if r["n_seeds"] > 1 else f"{mean:.3f}")
            )
        lines.append(f"| {r['buffer_label']} | {r['method']} | {r['n_seeds']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def comparison_json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """JSON-ready form of :func:`comparison_rows`."""
    return [
        {
            **{k: r[k] for k in ("buffer", "buffer_label", "method", "n_seeds")},
            "cells": {
                f"{s}/{m}": {"mean": r["cells"][(s, m)][0], "std": r["cells"][(s, m)][1]}
                for s, m in TABLE2_COLUMNS
            },
        }
        for r in rows
    ]
