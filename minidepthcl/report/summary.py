"""From the trainer's raw rows to ``results.json``: matrices per metric and the CUDE summary metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from minidepthcl.errors import ConfigError, DataError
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
    """The ``results.json`` document of a run (schema in ``docs/results.md``).

    With validation rows (``raw["val_matrices"]``) the document has a ``validation`` section shaped like its
    top level (``models`` with matrices and summaries, ``curves``); the test keys are the same with or
    without it.
    """
    method = config["method"]
    validation = {}
    if raw.get("val_matrices"):
        validation = {
            "validation": {
                "tasks": list(task_names),
                "models": _models(raw["val_matrices"]),
                "curves": raw.get("val_curves", {}),
            }
        }
    return {
        "format": RESULTS_FORMAT,
        "version": 1,
        "method": method["name"],
        "report_model": method["report"],
        "joint": bool(method["joint"]),
        "tasks": list(task_names),
        "config": config,
        "models": _models(raw["matrices"]),
        "curves": raw.get("curves", {}),
        "losses": raw.get("losses", []),
        "timings": raw.get("timings", {}),
        **({"distributed": raw["distributed"]} if "distributed" in raw else {}),
        **({"first_task_from": raw["first_task_from"]} if "first_task_from" in raw else {}),
        **({"compiled": raw["compiled"]} if "compiled" in raw else {}),  # --compile: False = fell back
        **validation,
        **(extra or {}),
    }


def _models(matrices: dict[str, list[list[dict[str, float] | None]]]) -> dict[str, Any]:
    models = {}
    for model, rows in matrices.items():
        mats = matrices_by_metric(rows)
        models[model] = {
            "matrices": {k: v.tolist() for k, v in mats.items()},
            "summary": {k: summarize(v, k) for k, v in mats.items()},
        }
    return models


SPLITS = ("test", "val")


def split_view(results: dict[str, Any], split: str = "test") -> dict[str, Any]:
    """``results`` as tables and figures read it, on the test sets (as it is) or on the validation sets (its
    ``validation`` section in place of ``models`` and ``curves``); a :class:`DataError` if it has none."""
    if split not in SPLITS:
        raise ConfigError(f"--split: expected one of {', '.join(SPLITS)}, got {split!r}")
    if split == "test":
        return results
    if "validation" not in results:
        raise DataError(
            f"--split val: the run of {results.get('method')!r} (seed {results['config'].get('seed')}) has "
            "no validation matrices (trained with data.n_val_sequences = 0, or on real data)"
        )
    val = results["validation"]
    return {**results, "models": val["models"], "curves": val.get("curves", {})}


def matrix(results: dict[str, Any], metric: str, model: str | None = None) -> np.ndarray:
    """The matrix A of ``metric`` for ``model`` (default: the reported model) from a results document."""
    rows = results["models"][model or results["report_model"]]["matrices"][metric]
    return np.array([[np.nan if v is None else v for v in row] for row in rows], dtype=float)
