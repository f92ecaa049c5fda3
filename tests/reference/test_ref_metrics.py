"""metrics.py: depth metrics by hand and by property; CL metrics on hand-written task-wise matrices."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import PROPERTY, seeds

from minidepthcl.reference.metrics import (
    GARG_CROP,
    LOWER_IS_BETTER,
    METRIC_NAMES,
    backward_transfer,
    depth_errors,
    final_average,
    forgetting,
    overall_average,
    plasticity,
    spto,
    stability,
    valid_mask,
)

GT_2x2 = np.array([[1.0, 2.0], [4.0, 8.0]]).reshape(1, 1, 2, 2)
PRED_2x2 = np.array([[1.0, 1.0], [4.0, 4.0]]).reshape(1, 1, 2, 2)
nan = np.nan

# ----------------------------------------------------------------------------------------- depth metrics


def test_metric_tables():
    assert METRIC_NAMES == ("abs_rel", "sq_rel", "rmse", "rmse_log", "a1", "a2", "a3")
    assert [name for name in METRIC_NAMES if LOWER_IS_BETTER[name]] == [
        "abs_rel",
        "sq_rel",
        "rmse",
        "rmse_log",
    ]
    assert [name for name in METRIC_NAMES if not LOWER_IS_BETTER[name]] == ["a1", "a2", "a3"]
    assert set(LOWER_IS_BETTER) == set(METRIC_NAMES)
    assert GARG_CROP == (0.40810811, 0.99189189, 0.03594771, 0.96405229)


def test_depth_errors_2x2_by_hand_without_scaling():
    e = depth_errors(GT_2x2, PRED_2x2, 0.1, 100.0, median_scaling=False)
    # errors (0, 1, 0, 4), ratios (1, 2, 1, 2)
    expected = {
        "abs_rel": (0 + 1 / 2 + 0 + 4 / 8) / 4,
        "sq_rel": (0 + 1 / 2 + 0 + 16 / 8) / 4,
        "rmse": math.sqrt((0 + 1 + 0 + 16) / 4),
        "rmse_log": math.sqrt(2 * math.log(2) ** 2 / 4),
        "a1": 0.5,
        "a2": 0.5,  # 2 > 1.5625
        "a3": 0.5,  # 2 > 1.953125
    }
    assert set(e) == set(METRIC_NAMES)
    for name, value in expected.items():
        assert e[name].shape == (1,) and e[name].dtype == np.float64
        assert math.isclose(e[name][0], value, rel_tol=1e-12), name


def test_depth_errors_2x2_by_hand_with_median_scaling():
    # median(gt) = (2 + 4) / 2 = 3, median(pred) = (1 + 4) / 2 = 2.5: pred * 1.2 = (1.2, 1.2, 4.8, 4.8)
    e = depth_errors(GT_2x2, PRED_2x2, 0.1, 100.0)
    ratios = [1.2, 2 / 1.2, 4.8 / 4, 8 / 4.8]  # max(gt/pred, pred/gt): 1.2, 1.667, 1.2, 1.667
    expected = {
        "abs_rel": (0.2 / 1 + 0.8 / 2 + 0.8 / 4 + 3.2 / 8) / 4,  # 0.3
        "sq_rel": (0.04 / 1 + 0.64 / 2 + 0.64 / 4 + 10.24 / 8) / 4,  # 0.45
        "rmse": math.sqrt((0.04 + 0.64 + 0.64 + 10.24) / 4),  # 1.7
        "rmse_log": math.sqrt(sum(math.log(r) ** 2 for r in ratios) / 4),
        "a1": 0.5,
        "a2": 0.5,  # 1.667 > 1.5625
        "a3": 1.0,  # 1.667 < 1.953
    }
    for name, value in expected.items():
        assert math.isclose(e[name][0], value, rel_tol=1e-12), name
    assert math.isclose(e["abs_rel"][0], 0.3, rel_tol=1e-12) and math.isclose(
        e["rmse"][0], 1.7, rel_tol=1e-12
    )


def test_depth_errors_valid_range_and_prediction_clamp():
    gt = np.array([[2.0, nan, np.inf, 0.0], [90.0, 0.05, 2.0, 2.0]]).reshape(1, 1, 2, 4)
    pred = np.array([[2.0, 5.0, 5.0, 5.0], [5.0, 5.0, 1000.0, 0.01]]).reshape(1, 1, 2, 4)
    e = depth_errors(gt, pred, 0.1, 80.0, median_scaling=False)
    # valid: gt 2 (pred 2), gt 2 (pred clamped to 80), gt 2 (pred clamped to 0.1); NaN, inf, 0, 90, 0.05 out
    expected_abs_rel = (0 + 78 / 2 + 1.9 / 2) / 3
    assert math.isclose(e["abs_rel"][0], expected_abs_rel, rel_tol=1e-12)
    assert math.isclose(e["a1"][0], 1 / 3)


def test_depth_errors_median_is_taken_before_the_clamp():
    gt = np.full((1, 1, 2, 2), 10.0)
    pred = np.array([[1.0, 1.0], [1.0, 100.0]]).reshape(1, 1, 2, 2)  # median 1: x10 -> (10, 10, 10, 1000)
    e = depth_errors(gt, pred, 1e-3, 80.0)
    assert math.isclose(e["abs_rel"][0], (70 / 10) / 4, rel_tol=1e-12)  # 1000 clamped to 80


def test_depth_errors_garg_crop_boundaries():
    # 100 x 100: rows int(40.81) = 40 .. int(99.19) - 1 = 98, columns int(3.59) = 3 .. int(96.41) - 1 = 95
    gt = np.full((1, 1, 100, 100), 5.0)
    pred = gt.copy()
    for r, c in ((39, 50), (99, 50), (50, 2), (50, 96)):  # just outside the crop: ignored
        pred[0, 0, r, c] = 500.0
    for r, c in ((40, 50), (98, 50), (50, 3), (50, 95)):  # just inside: counted
        pred[0, 0, r, c] = 10.0
    e = depth_errors(gt, pred, 0.1, 80.0, median_scaling=False, crop="garg")
    n_valid = (99 - 40) * (96 - 3)
    assert math.isclose(e["abs_rel"][0], 4 * 1.0 / n_valid, rel_tol=1e-12)
    e_tuple = depth_errors(gt, pred, 0.1, 80.0, median_scaling=False, crop=GARG_CROP)
    assert e_tuple["abs_rel"][0] == e["abs_rel"][0]


def test_depth_errors_tuple_crop_uses_int_truncation():
    gt = np.full((1, 1, 10, 10), 2.0)
    pred = np.full((1, 1, 10, 10), 4.0)
    pred[0, 0, 2:7, 5:10] = 2.0  # rows int(2.5) = 2 .. int(7.5) = 7, columns 5 .. 10
    e = depth_errors(gt, pred, 0.1, 80.0, median_scaling=False, crop=(0.25, 0.75, 0.5, 1.0))
    assert e["abs_rel"][0] == 0.0 and e["a1"][0] == 1.0


def test_depth_errors_are_per_image():
    rng = np.random.default_rng(0)
    gt, pred = rng.uniform(1, 50, (3, 1, 4, 6)), rng.uniform(1, 50, (3, 1, 4, 6))
    batch = depth_errors(gt, pred, 0.5, 80.0)
    for b in range(3):
        single = depth_errors(gt[b : b + 1], pred[b : b + 1], 0.5, 80.0)
        for name in METRIC_NAMES:
            assert batch[name][b] == single[name][0]


@PROPERTY
@given(seed=seeds, scale=st.floats(1e-2, 1e2), crop=st.sampled_from([None, "garg"]))
def test_depth_errors_invariant_to_global_scale_under_median_scaling(seed, scale, crop):
    rng = np.random.default_rng(seed)
    gt = rng.uniform(0.5, 90, (2, 1, 12, 16))
    gt[rng.random(gt.shape) < 0.2] = 0.0  # sparse GT, as LiDAR
    pred = rng.uniform(1, 60, (2, 1, 12, 16))
    e, e_scaled = (
        depth_errors(gt, pred, 1e-3, 80.0, crop=crop),
        depth_errors(gt, pred * scale, 1e-3, 80.0, crop=crop),
    )
    for name in METRIC_NAMES:
        np.testing.assert_allclose(e_scaled[name], e[name], rtol=1e-9, err_msg=name)


@PROPERTY
@given(seed=seeds, median_scaling=st.booleans())
def test_depth_errors_perfect_prediction(seed, median_scaling):
    gt = np.random.default_rng(seed).uniform(0.5, 80, (2, 1, 5, 7))
    e = depth_errors(gt, gt.copy(), 0.1, 100.0, median_scaling=median_scaling)
    for name in ("abs_rel", "sq_rel", "rmse", "rmse_log"):
        np.testing.assert_array_equal(e[name], 0.0)
    for name in ("a1", "a2", "a3"):
        np.testing.assert_array_equal(e[name], 1.0)


def test_depth_errors_image_without_valid_pixel():
    gt = np.full((2, 1, 3, 3), 5.0)
    gt[1] = 0.0
    with pytest.raises(ValueError, match="gt: image 1 has no valid pixel"):
        depth_errors(gt, np.ones_like(gt), 0.1, 80.0)


def test_valid_mask_is_the_set_of_pixels_depth_errors_scores():
    # 2 x 4 GT, range (0.1, 10): 0, negative, NaN, inf, 10 (the bound itself) and 0.1 are invalid; the tuple
    # crop keeps columns int(0.25 * 4) = 1 .. int(1.0 * 4) = 4 of both rows
    gt = np.array([[0.0, 5.0, -1.0, np.nan], [np.inf, 10.0, 0.1, 2.0]]).reshape(1, 1, 2, 4)
    expected = np.array([[False, True, False, False], [False, False, False, True]])
    assert valid_mask(gt, 0.1, 10.0)[0, 0].tolist() == expected.tolist()
    cropped = valid_mask(gt, 0.1, 10.0, crop=(0.0, 1.0, 0.25, 1.0))
    assert cropped[0, 0].tolist() == expected.tolist()  # the valid pixels are in columns 1 and 3
    assert not valid_mask(gt, 0.1, 10.0, crop=(0.0, 1.0, 0.5, 1.0))[0, 0, 0, 1]
    # abs_rel over exactly these pixels (pred 1 everywhere, no scaling): (|5 - 1| / 5 + |2 - 1| / 2) / 2
    e = depth_errors(gt, np.ones_like(gt), 0.1, 10.0, median_scaling=False)
    assert e["abs_rel"].tolist() == [(0.8 + 0.5) / 2]
    with pytest.raises(ValueError, match="gt: image 0 has no valid pixel"):
        valid_mask(np.zeros((1, 1, 2, 2)), 0.1, 10.0)


# ----------------------------------------------------------------------------------------- CL metrics

# a1 (higher is better), 3 tasks; NaN above the diagonal (never evaluated)
A1_3x3 = np.array([[0.80, nan, nan], [0.70, 0.85, nan], [0.75, 0.60, 0.90]])

# abs_rel (lower is better), 4 tasks; task 2 improved after task 3 (0.10) before being forgotten (0.20)
ABS_REL_4x4 = np.array(
    [
        [0.20, nan, nan, nan],
        [0.25, 0.15, nan, nan],
        [0.30, 0.10, 0.18, nan],
        [0.35, 0.20, 0.30, 0.12],
    ]
)


def test_cl_metrics_3x3_higher_is_better_by_hand():
    A = A1_3x3
    assert math.isclose(final_average(A), (0.75 + 0.60 + 0.90) / 3)
    assert math.isclose(overall_average(A), (0.80 + 0.70 + 0.85 + 0.75 + 0.60 + 0.90) / 6)
    assert math.isclose(plasticity(A), (0.80 + 0.85 + 0.90) / 3)
    assert math.isclose(stability(A), (0.75 + 0.60) / 2)
    assert math.isclose(spto(A), 2 * 0.675 * 0.85 / (0.675 + 0.85))
    assert math.isclose(backward_transfer(A, lower_is_better=False), ((0.75 - 0.80) + (0.60 - 0.85)) / 2)
    assert math.isclose(forgetting(A, lower_is_better=False), ((0.80 - 0.75) + (0.85 - 0.60)) / 2)


def test_cl_metrics_4x4_lower_is_better_by_hand():
    A = ABS_REL_4x4
    assert math.isclose(final_average(A), (0.35 + 0.20 + 0.30 + 0.12) / 4)
    assert math.isclose(overall_average(A), 2.15 / 10)
    assert math.isclose(plasticity(A), (0.20 + 0.15 + 0.18 + 0.12) / 4)
    s, p = (0.35 + 0.20 + 0.30) / 3, 0.65 / 4
    assert math.isclose(stability(A), s)
    assert math.isclose(spto(A), 2 * s * p / (s + p))  # on the errors as they are, not inverted
    # backward transfer: errors grew by 0.15, 0.05, 0.12 -> negative ("got worse")
    assert math.isclose(backward_transfer(A, lower_is_better=True), -(0.15 + 0.05 + 0.12) / 3)
    assert math.isclose(backward_transfer(A, lower_is_better=False), (0.15 + 0.05 + 0.12) / 3)
    # forgetting: best values min(0.20, 0.25, 0.30) = 0.20, min(0.15, 0.10) = 0.10, 0.18
    # -> drops 0.15, 0.10, 0.12
    assert math.isclose(forgetting(A, lower_is_better=True), (0.15 + 0.10 + 0.12) / 3)


def test_forgetting_ignores_the_final_row_when_looking_for_the_best():
    # the final row is never "the best seen before": a task that is best at the end has negative forgetting
    A = np.array([[0.5, nan], [0.9, 0.7]])
    assert math.isclose(forgetting(A, lower_is_better=False), 0.5 - 0.9)
    assert math.isclose(forgetting(A, lower_is_better=True), 0.9 - 0.5)


def test_stability_divisor_is_n_minus_1_not_the_papers_n():
    A = np.tril(np.full((4, 4), 0.6)) + np.triu(np.full((4, 4), nan), 1)
    paper = A[-1, :-1].sum() / 4  # the paper's 1 / n_t: 0.45, below every entry of the row it averages
    assert math.isclose(paper, 0.45)
    assert math.isclose(stability(A), 0.6)
    assert math.isclose(spto(A), 0.6)  # a constant matrix has SPTO equal to that constant


def test_spto_is_zero_when_both_terms_are():
    A = np.zeros((3, 3))
    assert spto(A) == 0.0


def test_cl_metrics_never_read_above_the_diagonal():
    A = A1_3x3.copy()
    A[np.triu_indices(3, 1)] = [np.inf, -5.0, nan]
    for metric in (final_average, overall_average, plasticity, stability, spto):
        assert metric(A) == metric(np.tril(A1_3x3))
    for metric in (backward_transfer, forgetting):
        assert metric(A, False) == metric(np.tril(A1_3x3), False)


def test_single_task_metrics():
    A = np.array([[0.3]])
    assert final_average(A) == overall_average(A) == plasticity(A) == 0.3
    with pytest.raises(ValueError, match="A: expected at least 2 tasks"):
        stability(A)
