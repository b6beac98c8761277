"""Monte-Carlo against the exact evaluation: the two independent paths agree."""

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidHorizon, InvalidParams, InvalidSeed
from pfsm.evaluate import completion, expected_cost
from pfsm.grammar import MANUAL_FSM, FsmShape, decode
from pfsm.montecarlo import mc_expected_cost, simulate
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO

from .helpers import random_fsm

PARAMS = params_from_scenario(DEFAULT_SCENARIO)
Z_999 = 3.2905  # two-sided 99.9 % normal quantile


def within(fsm, runs, seed, T=1200):
    exact = expected_cost(build_chain(fsm, PARAMS), T).expected_cost
    mc = mc_expected_cost(fsm, PARAMS, runs=runs, horizon_steps=T, rng=seed)
    return exact, mc


def test_fig2_exact_within_mc_interval():
    exact, mc = within(MANUAL_FSM, 20_000, 11)
    assert abs(mc.expected_cost - exact) <= Z_999 * mc.std_error
    assert mc.std_error < 0.003  # the interval is tight enough to mean something
    assert mc.method == "mc" and mc.runs == 20_000 and mc.seed == 11


def test_fig2_completion_agrees():
    res = simulate(MANUAL_FSM, PARAMS, runs=20_000, rng=5, track_done=True)
    p = completion(build_chain(MANUAL_FSM, PARAMS), 1200).p_done_by_step
    for k in (50, 300, 1199):
        frac = ((res.done_at >= 0) & (res.done_at <= k)).mean()
        se = np.sqrt(p[k] * (1 - p[k]) / 20_000)
        assert abs(frac - p[k]) <= Z_999 * se + 1e-12, k


def test_fifty_random_fsms_exact_within_mc_interval():
    rng = np.random.default_rng(2026)
    shapes = [FsmShape(2, 2, 2, 1)] * 30 + [FsmShape(3, 2, 2, 1)] * 10 + [FsmShape(2, 1, 2, 1)] * 5 \
        + [FsmShape(4, 1, 2, 1)] * 5
    misses = []
    for i, shape in enumerate(shapes):
        fsm = random_fsm(rng, shape)
        exact, mc = within(fsm, 2_000, 1000 + i, T=600)
        if mc.std_error == 0:  # deterministic cost (e.g. only stop): must be equal
            assert mc.expected_cost == pytest.approx(exact, abs=1e-9)
        elif abs(mc.expected_cost - exact) > Z_999 * mc.std_error:
            misses.append((i, exact, mc.expected_cost, mc.std_error))
    assert not misses


@pytest.mark.slow
def test_many_random_fsms_long_runs():
    rng = np.random.default_rng(7)
    misses = 0
    for i in range(200):
        fsm = random_fsm(rng, FsmShape(2, 2, 2, 1) if i % 2 else FsmShape(3, 2, 2, 1))
        exact, mc = within(fsm, 10_000, i)
        if mc.std_error > 0 and abs(mc.expected_cost - exact) > Z_999 * mc.std_error:
            misses += 1
    assert misses <= 2  # 200 tests at 99.9 %: more than 2 misses has probability < 0.2 %


def test_all_stop_mc_is_exact_in_distribution():
    fsm = decode([3, 3, 1, 0, 1, 2, 3, 4], FsmShape(2, 2, 0, 0))
    runs = simulate(fsm, PARAMS, runs=5000, horizon_steps=10, rng=3)
    assert set(np.unique(runs.costs)) <= {0.5, 1.0}


def test_seeded_and_reproducible():
    a = simulate(MANUAL_FSM, PARAMS, runs=300, horizon_steps=100, rng=42)
    b = simulate(MANUAL_FSM, PARAMS, runs=300, horizon_steps=100, rng=42)
    assert np.array_equal(a.costs, b.costs) and a.seed == 42
    c = simulate(MANUAL_FSM, PARAMS, runs=300, horizon_steps=100, rng=None)
    assert c.seed is not None
    d = simulate(MANUAL_FSM, PARAMS, runs=300, horizon_steps=100, rng=c.seed)
    assert np.array_equal(c.costs, d.costs)


@pytest.mark.parametrize("kw, error", [({"runs": 0}, InvalidParams), ({"runs": 2.5}, InvalidParams),
                                       ({"horizon_steps": 0}, InvalidHorizon),
                                       ({"rng": "x"}, InvalidSeed)])
def test_bad_arguments(kw, error):
    with pytest.raises(error):
        simulate(MANUAL_FSM, PARAMS, **{"runs": 10, "horizon_steps": 5, **kw})
