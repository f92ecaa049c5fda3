"""memory.py: reservoir sampling (Algorithm R) and the EMA context model (eq. ema)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from ref_helpers import PROPERTY, seeds
from scipy import stats

from minidepthcl.reference.memory import ema_alpha, ema_step, ema_update, reservoir_slot


def run_reservoir(n_arrivals: int, capacity: int, rng: np.random.Generator) -> list[int]:
    """Feed arrivals 0..n-1 through reservoir_slot; return the buffer content."""
    buffer: list[int] = []
    for n_seen in range(n_arrivals):
        slot = reservoir_slot(n_seen, capacity, rng)
        if slot is None:
            continue
        if slot == len(buffer):
            buffer.append(n_seen)
        else:
            buffer[slot] = n_seen
    return buffer


# ----------------------------------------------------------------------------------------- reservoir


def test_reservoir_fills_in_order_without_drawing():
    rng, untouched = np.random.default_rng(0), np.random.default_rng(0)
    assert [reservoir_slot(n, 5, rng) for n in range(5)] == [0, 1, 2, 3, 4]
    assert rng.random() == untouched.random()


def test_reservoir_after_filling_is_one_integers_draw():
    for seed in range(10):
        rng, replay = np.random.default_rng(seed), np.random.default_rng(seed)
        slot = reservoir_slot(9, 4, rng)
        j = int(replay.integers(0, 10))
        assert slot == (j if j < 4 else None)
        assert rng.random() == replay.random()


def test_reservoir_of_capacity_zero_keeps_nothing():
    rng = np.random.default_rng(1)
    assert all(reservoir_slot(n, 0, rng) is None for n in range(20))


def test_reservoir_keeps_every_arrival_with_probability_capacity_over_n():
    capacity, n_arrivals, runs = 5, 50, 4000
    rng = np.random.default_rng(2024)
    counts = np.zeros(n_arrivals, dtype=int)
    for _ in range(runs):
        buffer = run_reservoir(n_arrivals, capacity, rng)
        assert len(buffer) == capacity and len(set(buffer)) == capacity
        counts[buffer] += 1
    # expected runs * capacity / n = 400 for every arrival, first or last
    assert stats.chisquare(counts).pvalue > 1e-3
    assert abs(counts[:capacity].mean() - 400) < 40 and abs(counts[-capacity:].mean() - 400) < 40


@PROPERTY
@given(seed=seeds, capacity=st.integers(0, 6), n_arrivals=st.integers(0, 30))
def test_reservoir_buffer_size(seed, capacity, n_arrivals):
    buffer = run_reservoir(n_arrivals, capacity, np.random.default_rng(seed))
    assert len(buffer) == min(capacity, n_arrivals)
    assert len(set(buffer)) == len(buffer) and all(0 <= item < n_arrivals for item in buffer)


# ----------------------------------------------------------------------------------------- EMA


def test_ema_alpha_ramp_and_cap():
    assert [ema_alpha(n) for n in range(4)] == pytest.approx([0.0, 0.5, 2 / 3, 0.75], abs=1e-15)
    assert ema_alpha(998) < 0.999 and ema_alpha(999) == pytest.approx(
        0.999, abs=1e-15
    )  # the cap from n = 999
    assert ema_alpha(10**9) == 0.999
    assert ema_alpha(10, alpha=0.5) == 0.5
    assert ema_alpha(5, alpha=1.0) == 1 - 1 / 6


def test_ema_update_by_hand_with_buffers():
    context = {
        "conv.weight": np.array([[1.0, 2.0]], dtype=np.float32),
        "bn.running_var": np.array([4.0]),
        "bn.num_batches_tracked": np.array(7, dtype=np.int64),
    }
    working = {
        "conv.weight": np.array([[3.0, 6.0]], dtype=np.float32),
        "bn.running_var": np.array([0.0]),
        "bn.num_batches_tracked": np.array(9, dtype=np.int64),
    }
    before = {k: v.copy() for k, v in context.items()}
    out = ema_update(context, working, 0.75)
    np.testing.assert_array_equal(out["conv.weight"], [[1.5, 3.0]])
    assert out["conv.weight"].dtype == np.float32
    np.testing.assert_array_equal(out["bn.running_var"], [3.0])  # float buffers are EMA'd too
    assert out["bn.num_batches_tracked"] == 9 and out["bn.num_batches_tracked"].dtype == np.int64
    assert list(out) == list(context)
    for key in context:  # inputs untouched, outputs are new arrays
        np.testing.assert_array_equal(context[key], before[key])
        assert out[key] is not context[key] and out[key] is not working[key]


def test_ema_update_extremes():
    c, w = {"w": np.array([1.0, -2.0])}, {"w": np.array([5.0, 4.0])}
    np.testing.assert_array_equal(ema_update(c, w, 0.0)["w"], w["w"])
    np.testing.assert_array_equal(ema_update(c, w, 1.0)["w"], c["w"])


def test_ema_with_the_ramp_is_the_running_average():
    # alpha_n = 1 - 1/(n + 1) below the cap: after updates at n = 0, 1, 2, 3 the context is the mean of the
    # four working models
    rng = np.random.default_rng(0)
    workings = [{"w": rng.normal(size=3)} for _ in range(4)]
    context = {"w": np.zeros(3)}
    for n, working in enumerate(workings):
        context, updated = ema_step(context, working, n, rng, nu=1.0)
        assert updated
    np.testing.assert_allclose(context["w"], np.mean([w["w"] for w in workings], axis=0), rtol=1e-12)


def test_ema_step_draws_once_and_uses_alpha_of_the_step():
    c, w = {"w": np.array([0.0])}, {"w": np.array([1.0])}
    for seed in range(30):
        rng, replay = np.random.default_rng(seed), np.random.default_rng(seed)
        out, updated = ema_step(c, w, 3, rng, nu=0.5)
        assert updated == (replay.random() < 0.5)
        np.testing.assert_array_equal(out["w"], [0.25] if updated else [0.0])  # alpha_3 = 0.75
        assert rng.random() == replay.random()
        assert out is not c and out["w"] is not c["w"]


def test_ema_update_frequency_is_nu():
    rng = np.random.default_rng(42)
    c, w = {"w": np.zeros(2)}, {"w": np.ones(2)}
    n_steps, nu = 10000, 0.05
    updates = sum(ema_step(c, w, step, rng, nu=nu)[1] for step in range(n_steps))
    assert stats.binomtest(updates, n_steps, nu).pvalue > 1e-3
    assert not any(ema_step(c, w, 1, rng, nu=0.0)[1] for _ in range(200))
    assert all(ema_step(c, w, 1, rng, nu=1.0)[1] for _ in range(200))
