"""OCBA: the textbook allocation, the rule itself, guards, and sequential invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from pfsm.errors import SynthesisError
from synth.ocba import (
    OcbaSettings,
    ocba_allocation,
    ocba_increment,
    ocba_ratios,
    pooled_stds,
    sequential_ocba,
)


def test_pooled_stds_known_answers():
    samples = [[0.0, 2.0], [1.0, 1.0, 1.0], [5.0]]
    np.testing.assert_allclose(pooled_stds(samples), [math.sqrt(2), 0, 0])
    # pooled variance (1 * 2 + 2 * 0) / 3; each shrunk with 2 extra degrees of freedom
    np.testing.assert_allclose(pooled_stds(samples, 2.0),
                               np.sqrt([(2 + 4 / 3) / 3, (4 / 3) / 4, 2 / 3]))


def test_textbook_allocation():
    # The rule of Chen et al. (2000) on means 1..5, variances [1, 1, 9, 9, 4], T = 50.
    alloc = ocba_allocation([1, 2, 3, 4, 5], np.sqrt([1, 1, 9, 9, 4]), 50)
    assert alloc.tolist() == [11, 9, 19, 9, 2]
    assert alloc.dtype == np.int64


def test_ratios_follow_the_rule():
    means = np.array([0.3, 1.0, 1.7, 2.2, 5.0])
    stds = np.array([0.9, 0.5, 2.0, 1.1, 3.0])
    r = ocba_ratios(means, stds)
    b = 0
    d = means - means[b]
    for i in range(2, 5):
        assert r[i] / r[1] == pytest.approx((stds[i] / d[i]) ** 2 / (stds[1] / d[1]) ** 2)
    others = np.arange(1, 5)
    assert r[b] == pytest.approx(stds[b] * math.sqrt(np.sum(r[others] ** 2 / stds[others] ** 2)))
    assert r.sum() == pytest.approx(1.0)


def test_best_need_not_be_first():
    means = [4.0, 2.0, 3.0, 1.0, 5.0]
    stds = np.sqrt([9, 1, 9, 1, 4])
    # Same problem as the textbook one, permuted: the allocation is permuted too.
    assert ocba_allocation(means, stds, 50).tolist() == [9, 9, 19, 11, 2]


def test_all_zero_variance_splits_evenly():
    assert ocba_allocation([1.0, 2.0, 3.0], [0.0, 0.0, 0.0], 9).tolist() == [3, 3, 3]


def test_some_zero_variance_is_finite():
    alloc = ocba_allocation([1.0, 2.0, 3.0], [1.0, 0.0, 1.0], 20)
    assert alloc.sum() == 20 and np.all(alloc >= 0)
    # A design seen without noise and far from the best needs nothing.
    assert alloc[1] == 0


def test_ties_with_the_best_get_the_budget():
    alloc = ocba_allocation([1.0, 1.0, 3.0, 4.0], [1.0, 1.0, 1.0, 1.0], 100)
    assert alloc.sum() == 100
    assert alloc[0] + alloc[1] >= 98
    assert abs(int(alloc[0]) - int(alloc[1])) <= 1


def test_single_design_gets_everything():
    assert ocba_allocation([3.0], [2.0], 7).tolist() == [7]


@pytest.mark.parametrize(
    "means, stds, budget",
    [
        ([1.0, np.nan], [1.0, 1.0], 10),
        ([1.0, 2.0], [1.0, -1.0], 10),
        ([1.0, 2.0], [1.0], 10),
        ([], [], 10),
        ([1.0, 2.0], [1.0, 1.0], -1),
        ([1.0, 2.0], [1.0, 1.0], 2.5),
    ],
)
def test_bad_input_raises(means, stds, budget):
    with pytest.raises(SynthesisError):
        ocba_allocation(means, stds, budget)


def test_settings_validated():
    with pytest.raises(SynthesisError, match="n0"):
        OcbaSettings(n0=1)
    with pytest.raises(SynthesisError, match="delta"):
        OcbaSettings(delta=0)


stats = st.integers(min_value=1, max_value=12).flatmap(
    lambda n: st.tuples(
        st.lists(st.floats(-100, 100, allow_nan=False), min_size=n, max_size=n),
        st.lists(
            st.one_of(st.just(0.0), st.floats(1e-3, 50, allow_nan=False)),
            min_size=n,
            max_size=n,
        ),
    )
)


@settings(max_examples=200, deadline=None)
@given(stats, st.integers(min_value=0, max_value=10_000))
def test_allocation_sums_to_budget_and_is_non_negative(ms, budget):
    means, stds = ms
    alloc = ocba_allocation(means, stds, budget)
    assert alloc.shape == (len(means),)
    assert int(alloc.sum()) == budget
    assert np.all(alloc >= 0)


@settings(max_examples=200, deadline=None)
@given(stats, st.data())
def test_increment_never_removes_and_sums_to_delta(ms, data):
    means, stds = ms
    n = len(means)
    counts = np.array(data.draw(st.lists(st.integers(0, 200), min_size=n, max_size=n)))
    delta = data.draw(st.integers(0, 50))
    add = ocba_increment(means, stds, counts, delta)
    assert int(add.sum()) == delta
    assert np.all(add >= 0)
    # Nothing goes beyond the target of the enlarged budget.
    target = ocba_allocation(means, stds, int(counts.sum()) + delta)
    assert np.all(counts + add <= np.maximum(target, counts))


@settings(max_examples=50, deadline=None)
@given(
    st.integers(min_value=2, max_value=8),
    st.integers(min_value=0, max_value=300),
    st.integers(min_value=0, max_value=2**32 - 1),
)
def test_sequential_procedure_spends_budget_without_removing(n, extra, seed):
    rng = np.random.default_rng(seed)
    true_means = rng.normal(size=n)
    true_stds = rng.uniform(0.1, 3.0, size=n)
    history = []
    s = OcbaSettings(n0=2, delta=3)

    def sample(idx):
        history.append(np.bincount(idx, minlength=n))
        return true_means[idx] + true_stds[idx] * rng.standard_normal(idx.size)

    budget = s.n0 * n + extra
    res = sequential_ocba(sample, n, budget, settings=s)
    assert res.evaluations == budget
    assert int(res.counts.sum()) == budget
    assert np.all(res.counts >= s.n0)
    assert [len(p) for p in res.samples] == res.counts.tolist()
    # Each call adds replications (never negative) and at most delta after the first.
    assert all(np.all(h >= 0) for h in history)
    assert all(int(h.sum()) <= s.delta for h in history[1:])
    np.testing.assert_array_equal(np.sum(history, axis=0), res.counts)
    assert res.best == int(np.argmin(res.means))


def test_sequential_keeps_initial_samples():
    res = sequential_ocba(
        lambda idx: idx.astype(float),
        3,
        4,
        settings=OcbaSettings(n0=2, delta=2),
        initial_samples=[[0.5, 0.1, 0.2], [], [2.0]],
    )
    # Design 1 is topped up by two, design 2 by one, and one replication is left for OCBA.
    assert res.counts.sum() == 3 + 2 + 1 + 1 + 0 + 1
    assert res.samples[0][:3].tolist() == [0.5, 0.1, 0.2]
    assert res.evaluations == 4


def test_sequential_budget_too_small():
    with pytest.raises(SynthesisError, match="n0"):
        sequential_ocba(lambda idx: idx * 1.0, 5, 9)


def test_ocba_selects_better_than_equal_allocation():
    """Probability of correct selection on Chen's 10-design example (means 1..10, sd 6).

    Same budget (200, n0 = 10, delta = 10) for OCBA and for an equal split; OCBA must select
    the true best significantly more often (one-sided two-proportion z-test, p < 0.05).
    """
    means = np.arange(1.0, 11.0)
    sd = 6.0
    reps, budget = 500, 200
    ok_ocba = ok_equal = 0
    for rep in range(reps):
        rng = np.random.default_rng([7, rep])
        res = sequential_ocba(
            lambda idx, rng=rng: means[idx] + sd * rng.standard_normal(idx.size),
            10,
            budget,
            settings=OcbaSettings(n0=10, delta=10),
        )
        ok_ocba += res.best == 0
        equal = means[:, None] + sd * rng.standard_normal((10, budget // 10))
        ok_equal += int(np.argmin(equal.mean(axis=1))) == 0
    p1, p2 = ok_ocba / reps, ok_equal / reps
    pooled = (ok_ocba + ok_equal) / (2 * reps)
    z = (p1 - p2) / math.sqrt(pooled * (1 - pooled) * 2 / reps)
    assert norm.sf(z) < 0.05, (p1, p2)
