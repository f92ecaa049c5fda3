"""From the trainer's raw rows to ``results.json``: matrices per metric and the CUDE summary metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from minidepthcl.reference import metrics

SUMMARY_NAMES = ("final", "overall", "stability", "plasticity", "spto", "bwt", "forgetting")
RESULTS_FORMAT = "minidepthcl-results"


def matrices_by_metric(rows: list[list[dict[str, float] | None]]) -> dict[str, np.ndarray]:
    """``rows[i][j]`` = metrics dict after task i on test set j -> ``{metric: A (n_rows, n_tests)}``."""
    out = {}
    for name in metrics.METRIC_NAMES:
        A = np.full((len(rows), len(rows[0]) if rows else 0), np.nan)
        for i, row in enumerate(rows):
            for j, cell in enumerate(row):
                if cell is not None and cell.get(name) is not None:
                    A[i, j] = cell[name]
        out[name] = A
    return out


def summarize(A: np.ndarray, metric: str) -> dict[str, float | None]:
    """The CL metrics of one matrix; for a single row (Joint) only ``final`` is defined."""
    lower = metrics.LOWER_IS_BETTER[metric]
    if A.shape[0] != A.shape[1]:  # Joint: one row after training on everything
        return {"final": float(np.mean(A[-1])), **{k: None for k in SUMMARY_NAMES if k != "final"}}
    out: dict[str, float | None] = {
        "final": metrics.final_average(A),
        "overall": metrics.overall_average(A),
        "plasticity": metrics.plasticity(A),
    }
    if A.shape[0] >= 2:
        out.update(
            stability=metrics.stability(A),
            spto=metrics.spto(A),
            bwt=metrics.backward_transfer(A, lower_is_better=lower),
            forgetting=metrics.forgetting(A, lower_is_better=lower),
        )
    else:
        out.update(stability=None, spto=None, bwt=None, forgetting=None)
    return {k: (None if v is None or not math.isfinite(v) else float(v)) for k, v in out.items()}


def build_results(
    config: dict[str, Any], task_names: list[str], raw: dict[str, Any], extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """The ``results.json`` document of a run (schema in ``docs/results.md``)."""
    models = {}
    for model, rows in raw["matrices"].items():
        mats = matrices_by_metric(rows)
        models[model] = {
            "matrices": {k: v.tolist() for k, v in mats.items()},
            "summary": {k: summarize(v, k) for k, v in mats.items()},
        }
    method = config["method"]
    return {
        "format": RESULTS_FORMAT,
        "version": 1,
        "method": method["name"],
        "report_model": method["report"],
        "joint": bool(method["joint"]),
        "tasks": list(task_names),
        "config": config,
        "models": models,
        "curves": raw.get("curves", {}),
        "losses": raw.get("losses", []),
        "timings": raw.get("timings", {}),
        **({"distributed": raw["distributed"]} if "distributed" in raw else {}),
        **({"first_task_from": raw["first_task_from"]} if "first_task_from" in raw else {}),
        **(extra or {}),
    }


def matrix(results: dict[str, Any], metric: str, model: str | None = None) -> np.ndarray:
    """The matrix A of ``metric`` for ``model`` (default: the reported model) from a results document."""
    rows = results["models"][model or results["report_model"]]["matrices"][metric]
    return np.array([[np.nan if v is None else v for v in row] for row in rows], dtype=float)
