"""Figures: the task-wise heatmap (paper Fig. 5) and learning curves over epochs (paper Fig. 4).

Built on ``matplotlib.figure.Figure`` directly (no pyplot, no global backend switch), so importing this module
leaves a notebook's inline backend alone. Each function returns the figure (displayed inline by Jupyter) and
writes a PNG when given a ``path``.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from minidepthcl.io import atomic_write_bytes
from minidepthcl.reference.metrics import LOWER_IS_BETTER
from minidepthcl.report.summary import matrix


def _save(fig: Figure, path: str | Path | None) -> None:
    if path is None:
        return
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120, bbox_inches="tight")
    atomic_write_bytes(path, buffer.getvalue())


def heatmap(
    results: dict[str, Any], path: str | Path | None = None, metric: str = "abs_rel", model: str | None = None
) -> Figure:
    """Matrix A of ``metric`` as a heatmap; cells above the diagonal (not yet trained) are drawn hatched."""
    A = matrix(results, metric, model)
    tasks = results["tasks"]
    fig = Figure(figsize=(1.2 * len(tasks) + 2, 0.9 * len(A) + 1.5))
    ax = fig.subplots()
    cmap = "viridis_r" if LOWER_IS_BETTER[metric] else "viridis"
    im = ax.imshow(A, cmap=cmap, aspect="auto")
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            future = not results["joint"] and j > i
            ax.text(
                j,
                i,
                "--" if np.isnan(A[i, j]) else f"{A[i, j]:.3f}",
                ha="center",
                va="center",
                color="white" if future else "black",
                fontsize=9,
                bbox={"facecolor": "white", "alpha": 0.6, "lw": 0} if not future else None,
            )
            if future:
                ax.add_patch(Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="//", lw=0, alpha=0.4))
    ax.set_xticks(range(len(tasks)), tasks)
    rows = ["joint"] if results["joint"] else [f"after {t}" for t in tasks[: A.shape[0]]]
    ax.set_yticks(range(A.shape[0]), rows)
    ax.set_xlabel("test set")
    name = model or results["report_model"]
    ax.set_title(f"{results['method']} ({name} model): {metric}")
    fig.colorbar(im, ax=ax, fraction=0.046)
    _save(fig, path)
    return fig


def curves(
    results: dict[str, Any], path: str | Path | None = None, metric: str = "a1", model: str | None = None
) -> Figure | None:
    """Per-task test performance over training epochs, task boundaries marked; None without per-epoch data."""
    points = results.get("curves", {}).get(model or results["report_model"], [])
    if not points:
        return None
    tasks = results["tasks"]
    epochs_per_task = results["config"]["train"]["epochs_per_task"]
    x = np.array([p["task"] * epochs_per_task + p["epoch"] + 1 for p in points])
    fig = Figure(figsize=(8, 3.5))
    ax = fig.subplots()
    for j, name in enumerate(tasks):
        ax.plot(x, [p["metrics"][j][metric] for p in points], marker=".", label=name)
    if not results["joint"]:
        for i in range(1, len(tasks)):
            ax.axvline(i * epochs_per_task + 0.5, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("epoch")
    ax.set_ylabel(f"{metric} {'(lower is better)' if LOWER_IS_BETTER[metric] else '(higher is better)'}")
    ax.set_title(f"{results['method']}: test {metric} per task during training")
    ax.legend(fontsize=8, ncol=len(tasks))
    _save(fig, path)
    return fig
