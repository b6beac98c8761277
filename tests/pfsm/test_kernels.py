"""One microscopic step: percept kernels, the full product matrix, the start, eq. 1's step cost."""

import inspect

import numpy as np
import pytest

from pfsm.chain import build_chain, next_state_table
from pfsm.errors import InvalidParams
from pfsm.grammar import MANUAL_FSM, FsmShape
from pfsm.kernels import (
    START_PERCEPTS,
    initial_distribution,
    percept_kernel,
    percept_kernels,
    product_matrix,
    state_reward,
    step_cost_table,
)
from pfsm.montecarlo import mc_expected_cost, simulate
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, N_PERCEPTS, NO, OC, OS, P_COLL, P_FLOOR, P_SEEN, WC, WF, WS
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO

from .helpers import random_fsm

PARAMS = params_from_scenario(DEFAULT_SCENARIO)
OTHER = PARAMS.with_(speeds_m_s={"BB": 0.2, "LF": 0.3, "SP": 0.0}, sigma_oa_sensing=0.25)


@pytest.mark.parametrize("params", [PARAMS, OTHER])
def test_step_cost_table_is_eq1_written_out(params):
    table = step_cost_table(params)
    assert table.shape == (3, 3, 5, 2) and not table.flags.writeable
    for b in range(3):
        v = params.speed_array[b] / params.V_max_m_s
        for f in range(3):
            for c in range(5):
                mv, prox = {OC: (0.0, 1.0), WC: (0.0, 1.0), OS: (v, params.sigma_oa_sensing),
                            WS: (v, params.sigma_oa_sensing), NO: (v, 0.0)}[c]
                for m in range(2):
                    sigma_F = 1.0 if m == 0 else (0.0 if f == WF else 0.5)
                    assert table[b, f, c, m] == (1.0 - mv * (1.0 - prox)) * sigma_F


def test_the_chain_reads_the_step_cost_table():
    rng = np.random.default_rng(3)
    for fsm in [MANUAL_FSM] + [random_fsm(rng, FsmShape(3, 2, 2, 1)) for _ in range(10)]:
        c = build_chain(fsm, OTHER)
        q, f, cc, m = c.states.T
        b = np.array(fsm.behaviors)[q] - 1
        np.testing.assert_array_equal(c.reward, step_cost_table(OTHER)[b, f, cc, m])
        np.testing.assert_array_equal(c.reward, state_reward(b + 1, f, cc, m, OTHER))


def test_percept_kernels_are_the_kernel_of_each_behaviour():
    K = percept_kernels(PARAMS)
    assert K is percept_kernels(PARAMS) and not K.flags.writeable  # computed once
    assert K.shape == (3, N_PERCEPTS, N_PERCEPTS)
    for b in range(3):
        one = percept_kernel(PARAMS.floor_matrices[b], PARAMS.collision_matrices[b])
        np.testing.assert_array_equal(K[b], one)
    np.testing.assert_allclose(K.sum(axis=2), 1.0, atol=1e-15)
    # m never goes back to 0, and black floor is always seen
    to = np.nonzero(K.sum(axis=0))
    assert not ((P_SEEN[to[0]] == 1) & (P_SEEN[to[1]] == 0)).any()
    assert not ((P_FLOOR[to[1]] == BF) & (P_SEEN[to[1]] == 0)).any()


def test_percept_kernel_is_bilinear():
    rng = np.random.default_rng(0)
    F1, F2 = rng.random((2, 3, 3))
    C1, C2 = rng.random((2, 3, 5, 5))
    np.testing.assert_allclose(percept_kernel(F1 + F2, C1),
                               percept_kernel(F1, C1) + percept_kernel(F2, C1), rtol=1e-14)
    np.testing.assert_allclose(percept_kernel(F1, 2.0 * C1 - C2),
                               2.0 * percept_kernel(F1, C1) - percept_kernel(F1, C2), atol=1e-14)


def test_product_matrix_and_start_on_the_full_space():
    rng = np.random.default_rng(7)
    for fsm in [MANUAL_FSM] + [random_fsm(rng, FsmShape(3, 2, 2, 1)) for _ in range(10)]:
        nq = next_state_table(fsm)
        M = product_matrix(nq, fsm.behaviors, percept_kernels(PARAMS))
        x0 = initial_distribution(nq, PARAMS.P_i, fsm.initial_state)
        n = fsm.shape.n_states * N_PERCEPTS
        assert M.shape == (n, n) and x0.shape == (n,)
        np.testing.assert_allclose(M.sum(axis=1), 1.0, atol=1e-15)
        assert x0.sum() == pytest.approx(1.0)
        # the start: nothing in range, black seen only on black
        p = np.flatnonzero(x0) % N_PERCEPTS
        assert set(p) <= set(START_PERCEPTS.tolist())
        assert (P_COLL[START_PERCEPTS] == NO).all()
        assert (P_SEEN[START_PERCEPTS] == (P_FLOOR[START_PERCEPTS] == BF)).all()
        c = build_chain(fsm, PARAMS)
        q, f, cc, m = c.states.T
        idx = q * N_PERCEPTS + (f * 5 + cc) * 2 + m
        np.testing.assert_array_equal(M[np.ix_(idx, idx)], c.P)
        np.testing.assert_array_equal(x0[idx], c.initial)


@pytest.mark.parametrize("call", [
    lambda: build_chain(MANUAL_FSM, None),
    lambda: rank_all(None),
    lambda: simulate(MANUAL_FSM, None, runs=2, horizon_steps=3),
    lambda: mc_expected_cost(MANUAL_FSM, None, runs=2, horizon_steps=3),
])
def test_no_default_parameters(call):
    with pytest.raises(InvalidParams, match="microscopic parameters are None"):
        call()
    for f in (build_chain, rank_all, simulate, mc_expected_cost):
        assert inspect.signature(f).parameters["params"].default is inspect.Parameter.empty
