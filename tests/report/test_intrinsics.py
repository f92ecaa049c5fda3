"""Learned intrinsics (paper Tables 3 and 7): the per-triplet errors by hand, the comparison's table over
seeds, and how ``reproduce`` / ``report`` find each run's report (cached ``intrinsics.json``, else the
checkpoint)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from minidepthcl import experiment
from minidepthcl.config import build_config, to_dict
from minidepthcl.diagnostics import attach_learned_intrinsics, learned_intrinsics
from minidepthcl.errors import CheckpointError, DataError
from minidepthcl.evaluation.intrinsics import intrinsics_errors, k_params
from minidepthcl.reference.metrics import METRIC_NAMES
from minidepthcl.report.intrinsics import intrinsics_rows, intrinsics_table, run_markdown
from minidepthcl.report.summary import build_results


def _K(fx, fy, cx, cy) -> torch.Tensor:
    return torch.tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def test_k_params_and_errors_by_hand():
    true = k_params(torch.stack([_K(100.0, 50.0, 80.0, 24.0)] * 3))
    learned = k_params(
        torch.stack([_K(110.0, 50.0, 80.0, 25.0), _K(90.0, 45.0, 82.0, 24.0), _K(100.0, 60.0, 77.0, 23.0)])
    )
    np.testing.assert_allclose(true[0], [100.0, 50.0, 80.0, 24.0])
    e = intrinsics_errors(learned, true)
    # fx: |1.1 - 1|, |0.9 - 1|, 0 -> median 0.1; fy: 0, 0.1, 0.2 -> 0.1; cx: 0, 2, 3 px -> 2;
    # cy: 1, 0, 1 -> 1.
    assert e["fx_rel_err"] == pytest.approx(0.1) and e["fy_rel_err"] == pytest.approx(0.1)
    assert e["cx_err_px"] == pytest.approx(2.0) and e["cy_err_px"] == pytest.approx(1.0)
    assert e["fx_learned"] == pytest.approx(100.0) and e["fy_learned"] == pytest.approx(155.0 / 3)
    assert e["cy_true"] == pytest.approx(24.0)
    md = run_markdown({"run": "r", "model": "working", "tasks": {"kitti": {"triplets": 3, **e}}})
    assert "| kitti | 0.100 | 0.100 | 2.00 | 1.00 | 100.0, 51.7, 79.7, 24.0 | 100.0, 50.0, 80.0, 24.0 |" in md


def _task_report(fx_err: float, cx_err: float) -> dict[str, float]:
    r = {"triplets": 4, "fx_rel_err": fx_err, "fy_rel_err": fx_err / 2, "cx_err_px": cx_err, "cy_err_px": 1.0}
    return (
        r
        | {f"{p}_learned": 1.0 for p in "fx fy cx cy".split()}
        | {"fx_true": 96.0, "fy_true": 96.0, "cx_true": 64.0, "cy_true": 32.0}
    )


def _runs(method: str, seeds: int, sets: tuple[str, ...] = ("model.learn_intrinsics=true",)) -> list[dict]:
    cells = [[{m: 0.3 for m in METRIC_NAMES}] * 4] * 4
    out = []
    for seed in range(seeds):
        cfg = to_dict(build_config("tiny-paper-regime", method, sets=[*sets, f"seed={seed}"]))
        out.append(
            build_results(cfg, list(cfg["data"]["tasks"]), {"matrices": {"working": cells, "context": cells}})
        )
    return out


def test_rows_group_seeds_per_method_and_task_mean_and_population_std():
    runs = _runs("monodepthcl", 2) + _runs("er", 1) + _runs("nct", 1, sets=())
    runs[0]["learned_intrinsics"] = {"vkitti2": _task_report(0.10, 2.0), "nyuv2": _task_report(0.30, 4.0)}
    runs[1]["learned_intrinsics"] = {"vkitti2": _task_report(0.20, 4.0), "nyuv2": _task_report(0.30, 6.0)}
    runs[2]["learned_intrinsics"] = {"vkitti2": _task_report(0.05, 1.0)}
    rows = intrinsics_rows(experiment.label_buffers(runs))  # the NCT run has no report: no row
    assert [(r["method"], r["task"], r["n_seeds"]) for r in rows] == [
        ("MonoDepthCL", "vkitti2", 2),
        ("MonoDepthCL", "nyuv2", 2),
        ("ER", "vkitti2", 1),  # ER's working model, not ContextDepth
    ]
    # vkitti2 fx: mean(0.1, 0.2) = 0.15, std ddof 0 = 0.05; cx: 3 ± 1; nyuv2 cx: 5 ± 1, fx 0.3 ± 0.
    assert rows[0]["cells"]["fx_rel_err"] == pytest.approx((0.15, 0.05))
    assert rows[0]["cells"]["cx_err_px"] == pytest.approx((3.0, 1.0))
    assert rows[1]["cells"]["cx_err_px"] == pytest.approx((5.0, 1.0))
    assert rows[1]["cells"]["fx_rel_err"] == pytest.approx((0.3, 0.0))
    md = intrinsics_table(rows)
    mdcl = "| 8 (≈ paper 200) | MonoDepthCL | vkitti2 | 2 | 0.150 ± 0.050 | 0.075 ± 0.025 | 3.00 ± 1.00 |"
    assert mdcl in md
    assert md.rstrip().endswith(
        "| 8 (≈ paper 200) | ER | vkitti2 | 1 | 0.050 | 0.025 | 1.00 | 1.00 | 96.0, 96.0, 64.0, 32.0 |"
    )
    assert intrinsics_table([]) == ""


def test_comparison_has_the_section_only_with_learned_k_runs(tmp_path):
    runs = _runs("monodepthcl", 2)
    experiment.write_comparison(runs, tmp_path / "plain")
    assert "Learned intrinsics" not in (tmp_path / "plain" / "comparison.md").read_text()
    assert "learned_intrinsics" not in json.loads((tmp_path / "plain" / "comparison.json").read_text())
    for r in runs:
        r["learned_intrinsics"] = {"vkitti2": _task_report(0.1, 2.0)}
    experiment.write_comparison(runs, tmp_path / "k")
    assert (
        "## Learned intrinsics (working model, test triplets"
        in (tmp_path / "k" / "comparison.md").read_text()
    )
    doc = json.loads((tmp_path / "k" / "comparison.json").read_text())
    assert doc["learned_intrinsics"][0]["cells"]["cx_err_px"] == {"mean": 2.0, "std": 0.0}
    assert doc["learned_intrinsics"][0]["true"] == {"fx": 96.0, "fy": 96.0, "cx": 64.0, "cy": 32.0}


def _run_dir(tmp_path, name: str, learn: bool) -> tuple:
    res = _runs("nct", 1, sets=("model.learn_intrinsics=true",) if learn else ())[0]
    d = tmp_path / name
    d.mkdir()
    (d / "results.json").write_text(json.dumps(res))
    return d, res


def test_learned_intrinsics_reads_the_cached_report_and_names_what_is_missing(tmp_path):
    known, res_known = _run_dir(tmp_path, "known-k", learn=False)
    assert learned_intrinsics(known) is None  # the data's K: nothing to report, no checkpoint needed
    d, res = _run_dir(tmp_path, "learned-k", learn=True)
    assert learned_intrinsics(d, compute=False) is None
    with pytest.raises(
        CheckpointError, match=r"neither intrinsics\.json of its working model nor checkpoint\.pt"
    ):
        learned_intrinsics(d)
    (d / "intrinsics.json").write_text(json.dumps({"model": "context", "tasks": {}}))
    assert learned_intrinsics(d, compute=False) is None  # another model's report is not the table's
    report = {"run": "learned-k", "model": "working", "tasks": {"vkitti2": _task_report(0.1, 2.0)}}
    (d / "intrinsics.json").write_text(json.dumps(report))
    attach_learned_intrinsics([res_known, res], [known, d], compute=False)
    assert "learned_intrinsics" not in res_known and res["learned_intrinsics"] == report["tasks"]
    (d / "intrinsics.json").write_text("{not json")
    with pytest.raises(DataError, match=r"intrinsics: cannot read .*delete it to recompute it"):
        learned_intrinsics(d)
