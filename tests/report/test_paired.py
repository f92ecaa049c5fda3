"""Paired per-seed differences and teacher quality, on hand-built results with hand-derived answers."""

from __future__ import annotations

import json

import numpy as np
import pytest

from minidepthcl.errors import DataError
from minidepthcl.experiment import write_comparison
from minidepthcl.reference.metrics import METRIC_NAMES
from minidepthcl.report import paired
from minidepthcl.report.summary import build_results

TASKS = ["a", "b", "c"]


def _rows(A: np.ndarray) -> list[list[dict[str, float]]]:
    """Trainer rows whose every metric matrix is ``A`` (enough for these readings)."""
    return [[{m: float(A[i, j]) for m in METRIC_NAMES} for j in range(A.shape[1])] for i in range(A.shape[0])]


def _results(
    method: str, seed: int, working: np.ndarray, context: np.ndarray | None = None, buffer=10, **method_keys
):
    replay = method != "nct"
    method_cfg = {"name": method, "joint": False, "replay": replay, "buffer_size": buffer, **method_keys}
    method_cfg["report"] = "working"
    config = {"seed": seed, "method": method_cfg}
    matrices = {"working": _rows(working)}
    if context is not None:
        matrices["context"] = _rows(context)
    return build_results(config, TASKS, {"matrices": matrices})


def _lower_triangular(diag: float, off: float) -> np.ndarray:
    """After task i: ``diag`` on task i, ``off`` on earlier tasks, 1.0 on tasks not seen yet."""
    A = np.ones((3, 3))
    for i in range(3):
        A[i, :i] = off
        A[i, i] = diag
    return A


def test_paired_differences_hand_derived():
    # mu_final (mean of the last row) of ER: seed 0: (0.2 + 0.2 + 0.3) / 3, seed 1: (0.25 + 0.25 + 0.3) / 3;
    # MonoDepthCL 0.1 lower on the earlier tasks of seed 0, 0.1 higher on seed 1.
    er = [_lower_triangular(0.3, 0.2), _lower_triangular(0.3, 0.25)]
    mdcl = [_lower_triangular(0.3, 0.1), _lower_triangular(0.3, 0.35)]
    runs = [_results("er", s, er[s], er[s] + 0.05) for s in (0, 1)]
    runs += [_results("monodepthcl", s, mdcl[s], mdcl[s]) for s in (0, 1)]
    runs.append(_results("nct", 0, _lower_triangular(0.3, 0.9)))  # a bound: never paired
    rows = paired.paired_differences(runs)
    names = [(r["a"], r["b"]) for r in rows]
    assert names == [("ER", "ContextDepth"), ("ER", "MonoDepthCL"), ("ContextDepth", "MonoDepthCL")]
    er_mdcl = rows[1]["cells"][("final", "abs_rel")]
    # seed 0: ER - MDCL = 2 * (0.2 - 0.1) / 3; seed 1: 2 * (0.25 - 0.35) / 3.
    np.testing.assert_allclose(er_mdcl["diffs"], [0.2 / 3, -0.2 / 3], atol=1e-12)
    assert er_mdcl["mean"] == pytest.approx(0.0, abs=1e-12)
    assert er_mdcl["std"] == pytest.approx(0.2 / 3)
    assert er_mdcl["a_better"] == 1
    # ER - ContextDepth: the context model is 0.05 worse everywhere -> -0.05 on every seed, ER better on both.
    er_cd = rows[0]["cells"][("final", "abs_rel")]
    np.testing.assert_allclose(er_cd["diffs"], [-0.05, -0.05], atol=1e-12)
    assert er_cd["a_better"] == 2 and er_cd["std"] == pytest.approx(0.0, abs=1e-12)
    # a1 is higher-is-better: the same -0.05 difference means ER is *worse* on a1.
    assert rows[0]["cells"][("final", "a1")]["a_better"] == 0


def test_pairs_only_shared_seeds_and_buffers():
    A = _lower_triangular(0.3, 0.2)
    runs = [_results("er", 0, A, A), _results("er", 1, A, A), _results("monodepthcl", 1, A, A)]
    runs.append(_results("monodepthcl", 0, A, A, buffer=50))  # another buffer: not paired with buffer 10
    rows = {(r["buffer"], r["a"], r["b"]): r for r in paired.paired_differences(runs)}
    assert rows[("10", "ER", "MonoDepthCL")]["seeds"] == [1]
    assert not any(k[0] == "50" for k in rows)  # buffer 50 has one CL row: nothing to pair


def test_two_different_runs_of_one_seed_are_refused():
    A = _lower_triangular(0.3, 0.2)
    # An er and a contextdepth run of one seed are one training reported twice: kept once.
    same = [_results("er", 0, A, A), _results("contextdepth", 0, A, A)]
    assert paired.paired_differences(same)[0]["seeds"] == [0]
    with pytest.raises(DataError, match="two different ER runs with buffer 10 and seed 0"):
        paired.paired_differences([_results("er", 0, A, A), _results("er", 0, A + 0.1, A)])


def test_teacher_quality_hand_derived():
    working = _lower_triangular(0.3, 0.2)
    context = working.copy()
    context[1, 0] = 0.15  # teacher better on task a after task b
    context[2, 1] = 0.26  # teacher worse by 0.06 on task b after task c
    context[2, 2] = 0.5  # worse on the current task: not an *earlier* task
    res = _results("monodepthcl", 0, working, context)
    rows = paired.teacher_quality(res)
    np.testing.assert_allclose(rows[0], [0.0])
    np.testing.assert_allclose(rows[1], [-0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(rows[2], [0.0, 0.06, 0.2], atol=1e-12)
    assert paired.teacher_worse_on_earlier(res) == pytest.approx(0.06)
    # a1 is higher-is-better: the teacher's lower a1 on task a after task b is the worse side there.
    assert paired.teacher_worse_on_earlier(res, "a1") == pytest.approx(0.05)
    assert paired.teacher_quality(_results("nct", 0, working)) is None


def test_write_comparison_has_both_sections(tmp_path):
    A = _lower_triangular(0.3, 0.2)
    runs = [_results("er", s, A, A + 0.01) for s in (0, 1)]
    runs += [_results("monodepthcl", s, A, A) for s in (0, 1)]
    write_comparison(runs, tmp_path)
    md = (tmp_path / "comparison.md").read_text()
    assert "## Paired differences" in md and "| 10 (≈ paper 357) | ER - MonoDepthCL | 0, 1 |" in md
    assert "## Teacher quality" in md and "| er buffer 10 (≈ paper 357) seed 1 |" in md
    doc = json.loads((tmp_path / "comparison.json").read_text())
    assert doc["paired"][0]["cells"]["final/abs_rel"]["diffs"] == pytest.approx([-0.01, -0.01])
    assert doc["teacher_quality"][0]["worst_on_earlier"] == pytest.approx(0.01)


def test_configurations_of_one_method_are_variants_with_their_own_rows_and_pairs(tmp_path):
    A = _lower_triangular(0.3, 0.2)
    runs = [_results("er", s, A, A + 0.01) for s in (0, 1)]
    runs += [
        _results("monodepthcl", s, A + 0.02, A, context_bn="eval", beta=0.1, context_model=True)
        for s in (0, 1)
    ]
    runs += [
        _results(
            "monodepthcl", s, A - 0.01, A, context_bn="train", stc_pass="memory", beta=0.1, context_model=True
        )
        for s in (0, 1)
    ]
    for r, s in zip(runs[:2], (0, 1)):  # execution settings never make a variant
        r["config"]["threads"] = 1 + s
    write_comparison(runs, tmp_path)
    md = (tmp_path / "comparison.md").read_text()
    eval_bn = "MonoDepthCL (method.context_bn=eval, method.stc_pass=shared)"
    train_bn = "MonoDepthCL (method.context_bn=train, method.stc_pass=memory)"
    assert (
        f"| 10 (≈ paper 357) | {eval_bn} | 2 |" in md
        and f"| 10 (≈ paper 357) | {train_bn} | 2 |" in md
        and "| 10 (≈ paper 357) | ER | 2 |" in md
    )
    doc = json.loads((tmp_path / "comparison.json").read_text())
    pairs = {(p["a"], p["b"]): p for p in doc["paired"]}
    assert pairs[(eval_bn, train_bn)]["cells"]["final/abs_rel"]["diffs"] == pytest.approx([0.03, 0.03])
    assert pairs[("ER", train_bn)]["seeds"] == [0, 1]
    assert (
        f"| monodepthcl buffer 10 (≈ paper 357) seed 1 ({train_bn[13:-1]}) |" in md
    )  # teacher lines name the variant
    assert "ER (" not in md  # one configuration of ER: no variant label
