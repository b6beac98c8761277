"""The screen: OCBA over fixed candidates on common random numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.errors import InvalidCheckpoint
from synth.evaluation import evaluation_seeds
from synth.screen import Screen

MEANS = np.array([0.5, 0.3, 0.32, 0.8])


def noisy(X, seeds):
    """Candidate i (its id in column 0) costs MEANS[i] plus a shock shared by equal seeds."""
    shock = np.array([np.random.default_rng(int(s)).normal(0, 0.3) for s in seeds])
    return MEANS[X[:, 0].astype(int)] + shock


def _screen(budget=60, seed=1):
    return Screen(np.arange(4, dtype=float)[:, None], noisy, budget, seed)


def test_common_random_numbers_make_a_close_call_right():
    scr = _screen()
    while not scr.finished:
        scr.step()
    assert scr.nfev == 60 and sum(len(s) for s in scr.samples) == 60
    # the shared shocks cancel in comparisons: 0.30 beats 0.32 although sigma is 0.3
    assert scr.best == 1
    assert min(len(s) for s in scr.samples) >= 2
    # the designs that matter get the samples
    assert len(scr.samples[1]) + len(scr.samples[2]) > len(scr.samples[3])


def test_state_round_trip_continues_identically():
    a, b = _screen(), _screen()
    a.step(), a.step()
    b.step(), b.step()
    c = _screen()
    c.load_state(a.state_dict())
    while not b.finished:
        b.step()
        c.step()
    assert b.samples == c.samples and b.best == c.best
    with pytest.raises(InvalidCheckpoint, match="other candidates or settings"):
        _screen(seed=2).load_state(a.state_dict())
    with pytest.raises(InvalidCheckpoint, match="malformed"):
        _screen().load_state({"candidates": [[0.0]] * 4})


def _lucky_start(seed):
    """Candidate 0 costs 0.02 on the first two episodes of the screen and 0.6 after them (a
    start next to a black patch, twice); candidates 1-3 cost 0.25, 0.3, 0.35 plus shared noise."""
    first_two = set(evaluation_seeds(seed, 0, 2).tolist())

    def fun(X, seeds):
        out = []
        for x, s in zip(X[:, 0].astype(int), seeds):
            shock = np.random.default_rng(int(s)).normal(0, 0.15)
            if x == 0:
                out.append(0.02 if int(s) in first_two else 0.6 + shock)
            else:
                out.append(0.2 + 0.05 * x + shock)
        return np.array(out)

    return fun


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_pooled_prior_does_not_trust_two_lucky_episodes(seed):
    def run(w):
        scr = Screen(np.arange(4, dtype=float)[:, None], _lucky_start(seed), 60, seed,
                     std_prior_weight=w)
        while not scr.finished:
            scr.step()
        return scr

    plain, pooled = run(0.0), run(2.0)
    # the sample scheme: two identical samples, a zero spread, never sampled again, chosen
    assert len(plain.samples[0]) == 2 and plain.best == 0
    # the pooled spread makes OCBA look again; the later episodes show what it costs
    assert len(pooled.samples[0]) > 2 and pooled.best == 1
