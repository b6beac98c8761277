"""The product DTMC: construction, reachability, labels, rewards and the checker."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.chain import build_chain, check_chain, next_state_table
from pfsm.errors import NotStochastic
from pfsm.grammar import MANUAL_FSM, FsmShape, decode
from pfsm.kernels import state_reward
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, GF, NO, OC, OS, WC, WF, WS, percept_index
from pfsm.scenario import DEFAULT_SCENARIO

from .helpers import random_fsm

PARAMS = params_from_scenario(DEFAULT_SCENARIO)


def test_fig2_chain():
    c = build_chain(MANUAL_FSM, PARAMS)
    check_chain(c)
    # The robot starting on black sees black and no obstacle: the first evaluation already
    # switches to light following (slot 1).
    i = c.index_of(1, BF, NO, 1)
    assert c.initial[i] == pytest.approx(PARAMS.P_i[BF])
    assert c.initial[c.index_of(0, GF, NO, 0)] == pytest.approx(PARAMS.P_i[GF])
    assert c.initial[c.index_of(0, WF, NO, 0)] == pytest.approx(PARAMS.P_i[WF])
    # Light following switches back on any obstacle or wall in range: slot 1 never senses.
    q1 = c.states[c.states[:, 0] == 1]
    assert set(q1[:, 2]) == {NO}
    # Braitenberg never collides, and light following never stays long enough to.
    assert not c.labels["collision"].any()
    assert c.labels["done"].sum() == 3  # q0 WF OS/WS m1 and q1 WF NO m1


def test_next_state_table_first_match_wins():
    # slot 0 (N_S = 3): t0 -> 1 when grey floor, t1 -> 2 when always: grey goes to 1, else 2
    shape = FsmShape(3, 2, 0, 0)
    v = [1, 1, 1] + [1, 2, 0, 2, 0, 1] + [1, 1, 0, 0] + [0] * 8
    fsm = decode(v, shape)
    nq = next_state_table(fsm)
    assert nq[0, percept_index(GF, NO, 0)] == 1
    assert nq[0, percept_index(WF, NO, 0)] == 2
    assert (nq[1] == 0).all()  # t2 -> 0 always


def test_rewards_by_hand():
    p = PARAMS
    v_bb = p.speeds_m_s["BB"] / p.V_max_m_s
    r = state_reward(np.array([1, 1, 1, 2, 3]), np.array([GF, GF, GF, WF, BF]),
                     np.array([NO, OS, OC, WC, NO]), np.array([0, 0, 0, 1, 1]), p)
    assert r[0] == pytest.approx(1 - v_bb)
    assert r[1] == pytest.approx(1 - v_bb * 0.5)
    assert r[2] == pytest.approx(1.0)  # collision step costs sigma_F
    assert r[3] == 0.0  # done
    assert r[4] == pytest.approx(0.5)  # stop on black


def test_all_stop_chain_is_the_initial_distribution():
    fsm = decode([3, 3, 1, 0, 1, 2, 3, 4], FsmShape(2, 2, 0, 0))
    c = build_chain(fsm, PARAMS)
    check_chain(c)
    assert np.allclose(c.P, np.eye(c.n_states))


@pytest.mark.parametrize("n_s", [2, 3, 4])
@pytest.mark.parametrize("n_c", [1, 2, 3])
def test_check_chain_on_random_fsms(n_s, n_c):
    rng = np.random.default_rng(100 * n_s + n_c)
    for _ in range(15):
        c = build_chain(random_fsm(rng, FsmShape(n_s, n_c, 2, 1)), PARAMS)
        check_chain(c)
        # every state on black floor has m = 1, every transition keeps m or raises it
        i, j = np.nonzero(c.P)
        assert (c.states[j, 3] >= c.states[i, 3]).all()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([(2, 1), (2, 2), (3, 2), (4, 1), (3, 3)]))
def test_chain_invariants(seed, shape):
    c = build_chain(random_fsm(np.random.default_rng(seed), FsmShape(*shape, 2, 1)), PARAMS)
    check_chain(c)
    # Fig. 3 structure survives the product: no BF <-> WF step, OC only from OS or OC.
    i, j = np.nonzero(c.P)
    f0, f1 = c.states[i, 1], c.states[j, 1]
    assert not ((f0 == BF) & (f1 == WF)).any() and not ((f0 == WF) & (f1 == BF)).any()
    c0, c1 = c.states[i, 2], c.states[j, 2]
    assert ((c1 != OC) | np.isin(c0, [OS, OC])).all()
    assert ((c1 != WC) | np.isin(c0, [WS, WC])).all()


def test_checker_catches_broken_chains():
    c = build_chain(MANUAL_FSM, PARAMS)
    P = c.P.copy()
    P[0, 0] += 1e-9
    with pytest.raises(NotStochastic, match="sums to"):
        check_chain(type(c)(c.fsm, c.params, c.states, P, c.initial, c.reward, c.labels))
    P = c.P.copy()
    P[0, 1] -= 2.0
    P[0, 0] += 2.0
    with pytest.raises(NotStochastic, match="negative"):
        check_chain(type(c)(c.fsm, c.params, c.states, P, c.initial, c.reward, c.labels))
    labels = dict(c.labels, done=~c.labels["done"])
    with pytest.raises(NotStochastic, match="label"):
        check_chain(type(c)(c.fsm, c.params, c.states, c.P, c.initial, c.reward, labels))
    with pytest.raises(NotStochastic, match="initial"):
        check_chain(type(c)(c.fsm, c.params, c.states, c.P, c.initial * 0.5, c.reward, c.labels))


def test_sparse_matrix_matches_dense():
    c = build_chain(MANUAL_FSM, PARAMS)
    assert np.array_equal(c.matrix.toarray(), c.P)
    assert c.matrix.nnz == c.n_transitions
