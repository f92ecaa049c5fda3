"""Tables of learned intrinsics (paper Tables 3 and 7): one run's, and the comparison's over seeds.

A run's report is what ``evaluation.intrinsics.task_intrinsics`` gives for its working model, per task:
``triplets``, ``fx_rel_err``, ``fy_rel_err``, ``cx_err_px``, ``cy_err_px`` and the mean learned and true
``fx, fy, cx, cy``. In a comparison, a run carries it as ``res["learned_intrinsics"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from minidepthcl.report.tables import buffer_labels, buffer_of, table_rows_of

#: ``evaluation.intrinsics.PARAMS`` (this layer does not import evaluation).
_PARAMS = ("fx", "fy", "cx", "cy")
#: The error columns of the comparison: (key, header, digits).
ERROR_COLUMNS = (
    ("fx_rel_err", "fx rel. err", 3),
    ("fy_rel_err", "fy rel. err", 3),
    ("cx_err_px", "cx err (px)", 2),
    ("cy_err_px", "cy err (px)", 2),
)


def run_markdown(report: dict[str, Any]) -> str:
    """``intrinsics.md`` of one run: a line per task, errors then learned and true ``fx, fy, cx, cy``."""
    errors = " | ".join(h for _, h, _ in ERROR_COLUMNS)
    lines = [
        f"# Learned intrinsics of {report['run']} ({report['model']} model), test triplets",
        "",
        f"| task | {errors} | learned fx, fy, cx, cy | true |",
        "|---" * (len(ERROR_COLUMNS) + 3) + "|",
    ]
    for name, r in report["tasks"].items():
        cells = " | ".join(f"{r[key]:.{digits}f}" for key, _, digits in ERROR_COLUMNS)
        learned = ", ".join(f"{r[f'{p}_learned']:.1f}" for p in _PARAMS)
        true = ", ".join(f"{r[f'{p}_true']:.1f}" for p in _PARAMS)
        lines.append(f"| {name} | {cells} | {learned} | {true} |")
    return "\n".join(lines) + "\n"


def intrinsics_rows(runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs that carry ``learned_intrinsics``, grouped by (buffer, method label) over seeds, per task.

    Returns rows ``{"buffer", "buffer_label", "method", "task", "n_seeds", "true": (fx, fy, cx, cy),
    "cells": {key: (mean, std)}}`` (std with ddof 0, as the comparison table's) in the order the runs come
    and, within a run, the task order; the method label is that of the run's working-model row (ER, not
    ContextDepth: the intrinsics head is the working model's).
    """
    groups: dict[tuple[str, str, str], list[dict[str, float]]] = {}
    labels_of = buffer_labels(runs)
    for res in runs:
        per_task = res.get("learned_intrinsics")
        if not per_task:
            continue
        buffer = buffer_of(res)
        label = next(lab for lab, model in table_rows_of(res) if model == "working")
        for task, r in per_task.items():
            groups.setdefault((buffer, label, task), []).append(r)
    rows = []
    for (buffer, label, task), seeds in groups.items():
        cells = {}
        for key, _, _ in ERROR_COLUMNS:
            vals = np.array([r[key] for r in seeds], dtype=float)
            cells[key] = (float(vals.mean()), float(vals.std()))
        rows.append(
            {
                "buffer": buffer,
                "buffer_label": labels_of[buffer],
                "method": label,
                "task": task,
                "n_seeds": len(seeds),
                "true": tuple(float(seeds[0][f"{p}_true"]) for p in _PARAMS),
                "cells": cells,
            }
        )
    return rows


def intrinsics_table(rows: list[dict[str, Any]]) -> str:
    """Markdown of :func:`intrinsics_rows` (mean ± std over seeds); "" without rows."""
    if not rows:
        return ""
    errors = " | ".join(h for _, h, _ in ERROR_COLUMNS)
    head = f"| Buffer | Method | task | seeds | {errors} | true fx, fy, cx, cy |"
    lines = [head, "|---" * (len(ERROR_COLUMNS) + 5) + "|"]
    for r in rows:
        cells = []
        for key, _, digits in ERROR_COLUMNS:
            mean, std = r["cells"][key]
            one = f"{mean:.{digits}f}"
            cells.append(f"{one} ± {std:.{digits}f}" if r["n_seeds"] > 1 else one)
        true = ", ".join(f"{v:.1f}" for v in r["true"])
        lines.append(
            f"| {r['buffer_label']} | {r['method']} | {r['task']} | {r['n_seeds']} | "
            + " | ".join(cells)
            + f" | {true} |"
        )
    return "\n".join(lines) + "\n"


def intrinsics_json(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """JSON-ready form of :func:`intrinsics_rows`."""
    return [
        {
            **{k: r[k] for k in ("buffer", "buffer_label", "method", "task", "n_seeds")},
            "true": dict(zip(_PARAMS, r["true"])),
            "cells": {k: {"mean": m, "std": s} for k, (m, s) in r["cells"].items()},
        }
        for r in rows
    ]
