"""Where does a trained run's depth error come from? abs_rel of one run, broken down on each test set.

For every test set of a run directory (``minidepthcl train`` / ``reproduce`` output), with the final weights:

* **per test sequence**: abs_rel of the model next to the constant-depth baseline on the same images (a test
  set of a few sequences is dominated by its hardest one);
* **best per-image scale**: abs_rel when each image is scaled by the factor that minimises its abs_rel instead
  of by the ratio of medians (the CUDE protocol), i.e. how much of the error is scale and how much is shape.
  ``mean |s p - g| / g`` is minimised by the weighted median of ``g / p`` with weights ``p / g`` (exact, no
  search); the scaled prediction is then clamped to the GT range as the metric does;
* **by GT depth**: pixels pooled over the test set in quantile bins of GT depth, each bin's share of the
  pixels, mean relative error and mean ``log(pred / gt)`` (> 0: predicted too far), after median scaling;
* **by image row**: the same error in the top, middle and bottom third of the image.

Every number is computed on the pixels :func:`minidepthcl.reference.metrics.valid_mask` selects, with the
scaling and clamp of :func:`minidepthcl.reference.metrics.depth_errors` (the run's own metric: the per-image
abs_rel is the same number, which the tests check).

    python benchmarks/error_breakdown.py runs/nyuv2 --tasks nyuv2

Writes ``breakdown.json`` and ``breakdown.md`` into ``--out`` (default: the run directory).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch

from minidepthcl.cli import ensure_data
from minidepthcl.diagnostics import diagnostic_parser, run_diagnostic
from minidepthcl.errors import ConfigError
from minidepthcl.evaluation.evaluate import bin_means, predict_test_set, quantile_bins
from minidepthcl.experiment import Run, load_tasks
from minidepthcl.models import DepthPoseModel
from minidepthcl.reference.metrics import depth_errors, valid_mask

ROWS = ("top", "middle", "bottom")


def best_scale(gt: np.ndarray, pred: np.ndarray) -> float:
    """The ``s > 0`` minimising ``mean(|s pred - gt| / gt)`` over 1D arrays of valid pixels (both > 0).

    ``|s p - g| / g = (p / g) |s - g / p|``: a weighted sum of distances, minimised by the weighted median of
    ``r = g / p`` with weights ``w = p / g`` (the smallest ``r`` at which the cumulative weight reaches half).
    """
    r, w = gt / pred, pred / gt
    order = np.argsort(r, kind="stable")
    cum = np.cumsum(w[order])
    return float(r[order][np.searchsorted(cum, 0.5 * cum[-1])])


def breakdown(
    gt: np.ndarray,
    pred: np.ndarray,
    sequence: np.ndarray | None,
    min_depth: float,
    max_depth: float,
    crop: str | None = None,
    bins: int = 5,
) -> dict[str, Any]:
    """The breakdown of the module docstring for one test set.

    Args:
        gt: ``(N, 1, H, W)`` GT depth (invalid pixels 0 / NaN / out of range, as for ``depth_errors``).
        pred: ``(N, 1, H, W)`` predicted depth at the GT resolution, > 0.
        sequence: ``(N,)`` test sequence of every image, or None (no per-sequence rows).
        min_depth, max_depth, crop: the test set's evaluation settings.
        bins: number of GT-depth quantile bins.

    Returns:
        A JSON-ready dict: ``abs_rel``, ``constant_abs_rel``, ``best_scale_abs_rel``, ``scale_log_error``
        (median over images of ``|log(median scale / best scale)|``), ``per_sequence``, ``by_depth`` and
        ``by_row``.
    """
    gt, pred = np.asarray(gt, np.float64), np.asarray(pred, np.float64)
    valid = valid_mask(gt, min_depth, max_depth, crop)
    constant = depth_errors(gt, np.ones_like(gt), min_depth, max_depth, crop=crop)["abs_rel"]
    H = gt.shape[2]
    row_band = np.minimum(np.arange(H) * len(ROWS) // H, len(ROWS) - 1)
    g_all, e_all, log_all, band_all, per_image, best, scale_log = [], [], [], [], [], [], []
    for b in range(len(gt)):
        m = valid[b, 0]
        g, p = gt[b, 0][m], pred[b, 0][m]
        s_median = np.median(g) / np.median(p)
        s_best = best_scale(g, p)
        scaled = np.clip(p * s_median, min_depth, max_depth)
        best.append(np.mean(np.abs(np.clip(p * s_best, min_depth, max_depth) - g) / g))
        scale_log.append(abs(np.log(s_median / s_best)))
        g_all.append(g)
        e_all.append(np.abs(scaled - g) / g)
        per_image.append(e_all[-1].mean())  # depth_errors' abs_rel: the same scaling and clamp
        log_all.append(np.log(scaled / g))
        band_all.append(np.broadcast_to(row_band[:, None], m.shape)[m])
    g_all, e_all, log_all, band_all = (np.concatenate(x) for x in (g_all, e_all, log_all, band_all))
    per_image = np.array(per_image)

    by_depth = bin_means(*quantile_bins(g_all, bins), {"rel_error": e_all, "log_ratio": log_all})
    by_row = {
        name: {"pixels": float(np.mean(band_all == k)), "rel_error": float(e_all[band_all == k].mean())}
        for k, name in enumerate(ROWS)
        if (band_all == k).any()
    }
    out: dict[str, Any] = {
        "images": len(gt),
        "abs_rel": float(per_image.mean()),
        "constant_abs_rel": float(constant.mean()),
        "best_scale_abs_rel": float(np.mean(best)),
        "scale_log_error": float(np.median(scale_log)),
        "per_sequence": [],
        "by_depth": by_depth,
        "by_row": by_row,
    }
    if sequence is not None:
        sequence = np.asarray(sequence)
        for s in np.unique(sequence):
            sel = sequence == s
            out["per_sequence"].append(
                {
                    "sequence": int(s),
                    "images": int(sel.sum()),
                    "abs_rel": float(per_image[sel].mean()),
                    "constant_abs_rel": float(constant[sel].mean()),
                }
            )
    return out


def to_markdown(report: dict[str, Any]) -> str:
    """The report as markdown tables, one section per test set."""
    lines = [f"# Error breakdown: {report['run']} ({report['model']} model)", ""]
    for name, r in report["tasks"].items():
        lines += [
            f"## {name}: abs_rel {r['abs_rel']:.3f} (constant {r['constant_abs_rel']:.3f}; best per-image "
            f"scale {r['best_scale_abs_rel']:.3f}, median |log scale error| {r['scale_log_error']:.3f})",
            "",
        ]
        if r["per_sequence"]:
            lines += ["| test sequence | images | abs_rel | constant |", "|---|---|---|---|"]
            lines += [
                f"| {s['sequence']} | {s['images']} | {s['abs_rel']:.3f} | {s['constant_abs_rel']:.3f} |"
                for s in r["per_sequence"]
            ]
            lines.append("")
        lines += ["| GT depth (m) | pixels | rel. error | mean log(pred / gt) |", "|---|---|---|---|"]
        lines += [
            f"| {d['gt_from']:.2f}-{d['gt_to']:.2f} | {d['pixels']:.2f} | {d['rel_error']:.3f} | "
            f"{d['log_ratio']:+.3f} |"
            for d in r["by_depth"]
        ]
        lines += ["", "| image rows | pixels | rel. error |", "|---|---|---|"]
        lines += [f"| {k} | {v['pixels']:.2f} | {v['rel_error']:.3f} |" for k, v in r["by_row"].items()]
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = diagnostic_parser(__doc__)
    p.add_argument("--tasks", nargs="+", help="test sets to break down (default: all of the run's)")
    p.add_argument("--bins", type=int, default=5, help="GT-depth quantile bins (default 5)")
    args = p.parse_args(argv)

    def build(run: Run, model: DepthPoseModel) -> dict[str, Any]:
        root = Path(args.data_root) if args.data_root else ensure_data(run.config, quiet=True)
        _, tests = load_tasks(run.config, root)
        names = [t.name for t in tests]
        for name in args.tasks or []:
            if name not in names:
                raise ConfigError(f"--tasks: {name!r} is not a task of this run (its tasks: {names})")
        report: dict[str, Any] = {"tasks": {}}
        for task in tests:
            if args.tasks and task.name not in args.tasks:
                continue
            batches = predict_test_set(
                model, task, min_depth=run.config.model.min_depth, max_depth=run.config.model.max_depth
            )
            gt, pred = (torch.cat(x).double().numpy() for x in zip(*batches))
            index = getattr(task, "index", None)
            sequence = None if index is None else index[:, 0].numpy()
            ev = task.eval
            report["tasks"][task.name] = breakdown(
                gt, pred, sequence, ev.min_depth, ev.max_depth, ev.crop, args.bins
            )
        return report

    return run_diagnostic(args, "breakdown", build, to_markdown)


if __name__ == "__main__":
    sys.exit(main())
