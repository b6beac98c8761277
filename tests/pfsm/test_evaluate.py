"""Exact evaluation: closed forms, the doubling against plain iteration, completion times."""

import math

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.evaluate import completion, expected_cost, horizon_sums, storm_cost_property
from pfsm.grammar import MANUAL_FSM, FsmShape, decode
from pfsm.params import params_from_scenario
from pfsm.percepts import BF
from pfsm.scenario import DEFAULT_SCENARIO

from .helpers import random_fsm

PARAMS = params_from_scenario(DEFAULT_SCENARIO)


def forward(chain, T):
    x, total = chain.initial.copy(), 0.0
    for _ in range(T):
        total += x @ chain.reward
        x = x @ chain.P
    return total / T


def test_all_stop_costs_the_initial_sigma_F():
    # Stop never moves and never changes a percept: sigma_mv = 0, so r = sigma_F of the start,
    # 0.5 when starting on black (black seen), 1 on grey or white (black not yet seen).
    fsm = decode([3, 3, 1, 0, 1, 2, 3, 4], FsmShape(2, 2, 0, 0))
    expected = 0.5 * PARAMS.P_i[BF] + 1.0 * (1 - PARAMS.P_i[BF])
    for T in (1, 7, 1200):
        assert expected_cost(build_chain(fsm, PARAMS), T).expected_cost == pytest.approx(
            expected, abs=1e-14)


def test_doubling_matches_forward_iteration():
    rng = np.random.default_rng(3)
    for _ in range(20):
        c = build_chain(random_fsm(rng), PARAMS)
        for T in (1, 2, 3, 5, 64, 100, 1200):
            assert expected_cost(c, T).expected_cost == pytest.approx(forward(c, T), abs=1e-12)


def test_batched_doubling_matches_single():
    rng = np.random.default_rng(4)
    chains = [build_chain(random_fsm(rng), PARAMS) for _ in range(6)]
    n = max(c.n_states for c in chains)
    P = np.zeros((6, n, n))
    x0 = np.zeros((6, n))
    r = np.zeros((6, n))
    for k, c in enumerate(chains):
        m = c.n_states
        P[k, :m, :m] = c.P
        P[k, m:, m:] = np.eye(n - m)
        x0[k, :m], r[k, :m] = c.initial, c.reward
    got = horizon_sums(P, x0, r, 1200) / 1200
    want = [expected_cost(c, 1200).expected_cost for c in chains]
    assert np.allclose(got, want, atol=1e-13)


def test_fig2_result_fields():
    res = expected_cost(build_chain(MANUAL_FSM, PARAMS))
    assert res.method == "exact" and res.horizon_steps == 1200 and res.dt_s == 0.1
    assert res.storm_property == storm_cost_property(1200) == 'R{"cost"}=? [ C<=1201 ]'
    assert 0.0 < res.expected_cost < 1.0


@pytest.mark.parametrize("bad", [0, -5, 1.5, True, "10"])
def test_bad_horizon(bad):
    with pytest.raises(InvalidParams, match="horizon"):
        expected_cost(build_chain(MANUAL_FSM, PARAMS), bad)


def test_completion_fig2():
    c = build_chain(MANUAL_FSM, PARAMS)
    res = completion(c, 1200)
    p = res.p_done_by_step
    assert p.shape == (1201,) and p[0] == 0.0
    assert (np.diff(p) >= -1e-15).all() and p[-1] < 1
    assert res.reach_probability == pytest.approx(1.0)
    assert math.isfinite(res.expected_steps)
    # the tail beyond the horizon: E[tau] >= sum_{k<T} P(tau > k)
    assert res.expected_steps >= (1 - p[:-1]).sum() - 1e-9
    # long horizon: the survival sum converges to the expected time
    long = completion(c, 40000)
    assert (1 - long.p_done_by_step[:-1]).sum() == pytest.approx(res.expected_steps, rel=1e-6)
    assert res.expected_seconds == pytest.approx(res.expected_steps * 0.1)


def test_completion_never_done():
    fsm = decode([3, 3, 1, 0, 1, 2, 3, 4], FsmShape(2, 2, 0, 0))
    res = completion(build_chain(fsm, PARAMS), 50)
    assert res.reach_probability == 0.0 and math.isinf(res.expected_steps)
    assert (res.p_done_by_step == 0).all()


def test_expected_costs_batch_equals_single():
    from pfsm.evaluate import expected_costs

    rng = np.random.default_rng(12)
    chains = [build_chain(random_fsm(rng), PARAMS) for _ in range(30)]
    got = expected_costs(chains, 500)
    want = [expected_cost(c, 500).expected_cost for c in chains]
    assert np.allclose(got, want, atol=1e-13)
    assert expected_costs([]).shape == (0,)
