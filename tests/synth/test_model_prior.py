"""The screen's model-aided estimates: closed forms, invariants and the choice they make."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.errors import InvalidCheckpoint, SynthesisError
from synth.model_prior import S_FLOOR, TAU_FLOOR, common_episode_means, model_prior_means
from synth.screen import Screen


def test_closed_form_of_two_designs():
    # two designs, 2 samples each: means 0.2 and 0.4, both sample variances 0.005
    samples = [[0.15, 0.25], [0.35, 0.45]]
    model = [0.15, 0.15]
    r = model_prior_means(samples, model)
    prec = 2 / 0.005
    offset = 0.15  # equal precisions: the mean of (0.05, 0.25)
    resid = np.array([-0.1, 0.1])
    tau2 = np.mean(resid ** 2 - 1 / prec) * 2 / 1  # 0.015: one degree of freedom went to b
    w = (1 / tau2) / (1 / tau2 + prec)
    assert r.offset == pytest.approx(offset)
    assert r.episode_std == pytest.approx(np.sqrt(0.005))
    assert r.tau == pytest.approx(np.sqrt(0.015))
    assert r.model_weight == pytest.approx([w, w])
    assert r.means == pytest.approx(w * (np.array(model) + offset) + (1 - w) * np.array([0.2, 0.4]))


def test_the_floors():
    # equal episodes would claim certainty; residuals within the sampling noise claim a
    # perfect model: both are held at their floors
    r = model_prior_means([[0.2, 0.2], [0.4, 0.4]], [0.1, 0.29])
    assert r.episode_std == S_FLOOR and r.tau == TAU_FLOOR


def test_a_model_that_agrees_leaves_the_means_and_is_trusted_most():
    rng = np.random.default_rng(0)
    samples = [list(rng.normal(mu, 0.2, 10)) for mu in (0.1, 0.2, 0.3)]
    means = np.array([np.mean(s) for s in samples])
    r = model_prior_means(samples, means - 0.04)  # the model's order and gaps, 0.04 too low
    assert r.offset == pytest.approx(0.04)
    assert r.tau == TAU_FLOOR
    assert r.means == pytest.approx(means)


def test_a_model_that_disagrees_is_given_little_weight():
    rng = np.random.default_rng(1)
    samples = [list(rng.normal(mu, 0.05, 40)) for mu in (0.1, 0.4, 0.7)]
    r = model_prior_means(samples, [0.7, 0.4, 0.1])  # the order reversed
    assert r.tau > 0.3
    assert np.all(r.model_weight < 0.01)
    assert np.argmin(r.means) == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=12), min_size=2,
                max_size=6),
       st.floats(-0.5, 0.5), st.integers(0, 2 ** 31))
def test_invariants(samples, shift, seed):
    model = np.random.default_rng(seed).uniform(0, 1, len(samples))
    r = model_prior_means(samples, model)
    means = common_episode_means(samples)
    assert r.common_means == pytest.approx(means)
    # each estimate lies between the model's (offset included) and the design's pymunk mean
    lo = np.minimum(model + r.offset, means) - 1e-12
    hi = np.maximum(model + r.offset, means) + 1e-12
    assert np.all((lo <= r.means) & (r.means <= hi))
    assert np.all((0 < r.model_weight) & (r.model_weight < 1))
    assert r.tau >= TAU_FLOOR and r.episode_std >= S_FLOOR
    # a constant added to every model cost goes into the offset alone
    moved = model_prior_means(samples, model + shift)
    assert moved.means == pytest.approx(r.means, abs=1e-9)
    assert moved.offset == pytest.approx(r.offset - shift, abs=1e-9)


def test_equal_counts_give_the_sample_means():
    rng = np.random.default_rng(4)
    samples = [list(rng.uniform(0, 1, 7)) for _ in range(4)]
    assert common_episode_means(samples) == pytest.approx([np.mean(s) for s in samples])


def test_a_design_seen_on_easy_episodes_only_is_read_over_all():
    # B equals A on the two episodes both ran; A's last two were hard: B is A's equal
    r = common_episode_means([[0.1, 0.1, 0.5, 0.5], [0.1, 0.1]])
    assert r == pytest.approx([0.3, 0.3])
    # plain means would rank B first (0.1 against 0.3); a model that agrees A is better wins
    prior = model_prior_means([[0.1, 0.1, 0.5, 0.5], [0.12, 0.12]], [0.1, 0.2])
    assert np.argmin(prior.means) == 0


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-0.5, 0.5), min_size=2, max_size=6), st.integers(0, 2 ** 31))
def test_common_episodes_recover_an_additive_truth(levels, seed):
    rng = np.random.default_rng(seed)
    n = rng.integers(2, 15, len(levels))
    shocks = rng.uniform(-1, 1, int(n.max()))
    samples = [list(mu + shocks[:k]) for mu, k in zip(levels, n)]
    assert common_episode_means(samples) == pytest.approx(np.array(levels) + shocks.mean(),
                                                          abs=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=10), min_size=1,
                max_size=6),
       st.floats(-1.0, 1.0), st.integers(0, 9))
def test_a_shock_shared_by_one_episode_moves_every_design_alike(samples, shock, j):
    j = j % max(len(s) for s in samples)
    hit = [[x + shock if k == j else x for k, x in enumerate(s)] for s in samples]
    base = common_episode_means(samples)
    moved = common_episode_means(hit)
    assert moved - base == pytest.approx(np.full(len(samples), shock / max(map(len, samples))),
                                         abs=1e-9)


def test_bad_input_is_named():
    with pytest.raises(SynthesisError, match=r"two samples or more.*counts \[2, 1\]"):
        model_prior_means([[0.1, 0.2], [0.3]], [0.1, 0.2])
    with pytest.raises(SynthesisError, match="model costs"):
        model_prior_means([[0.1, 0.2], [0.3, 0.4]], [0.1, float("nan")])
    with pytest.raises(SynthesisError, match=r"a sample of every design; got counts \[2, 0\]"):
        common_episode_means([[0.1, 0.2], []])


# ---------------------------------------------------------------------------- the screen

TRUE = np.array([0.30, 0.26, 0.34, 0.40, 0.28, 0.36])


def _fun(X, seeds):
    """Design i costs TRUE[i] plus a shock shared by equal seeds and one of its own."""
    out = []
    for i, s in zip(X[:, 0].astype(int), seeds):
        rng = np.random.default_rng(int(s))
        shared, own = rng.normal(0, 0.15), rng.normal(0, 0.15, len(TRUE))[i]
        out.append(TRUE[i] + shared + own)
    return np.array(out)


def _run(seed, model_costs=None, budget=40):
    scr = Screen(np.arange(len(TRUE), dtype=float)[:, None], _fun, budget, seed,
                 std_prior_weight=2.0, model_costs=model_costs)
    while not scr.finished:
        scr.step()
    return scr


def test_a_faithful_model_picks_the_best_more_often_than_the_means():
    # the model reads every design 0.05 low, with errors of 0.01: it knows the order
    model = TRUE - 0.05 + np.random.default_rng(3).normal(0, 0.01, len(TRUE))
    plain = [TRUE[_run(s).best] for s in range(30)]
    aided = [TRUE[_run(s, model).best] for s in range(30)]
    assert np.mean(aided) < np.mean(plain)
    assert np.mean(np.array(aided) == TRUE.min()) > 0.8


def test_a_misleading_model_does_little_harm():
    model = TRUE[::-1] - 0.05  # the order scrambled: tau is estimated large
    plain = [TRUE[_run(s, budget=100).best] for s in range(20)]
    aided = [TRUE[_run(s, model, budget=100).best] for s in range(20)]
    assert np.mean(aided) <= np.mean(plain) + 0.02


def test_the_model_costs_belong_to_the_screens_state():
    model = TRUE - 0.05
    a = Screen(np.arange(len(TRUE), dtype=float)[:, None], _fun, 40, 0, model_costs=model)
    a.step(), a.step()
    b = Screen(np.arange(len(TRUE), dtype=float)[:, None], _fun, 40, 0, model_costs=model)
    b.load_state(a.state_dict())
    assert b.samples == a.samples and b.estimates() == pytest.approx(a.estimates())
    for other in (None, model + 0.01):
        c = Screen(np.arange(len(TRUE), dtype=float)[:, None], _fun, 40, 0, model_costs=other)
        with pytest.raises(InvalidCheckpoint, match="other model costs"):
            c.load_state(a.state_dict())
    with pytest.raises(SynthesisError, match="5 entries for 6 candidates"):
        Screen(np.arange(len(TRUE), dtype=float)[:, None], _fun, 40, 0, model_costs=model[:5])
