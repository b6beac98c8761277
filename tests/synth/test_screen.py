"""The screen: OCBA over fixed candidates on common random numbers."""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.errors import InvalidCheckpoint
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
