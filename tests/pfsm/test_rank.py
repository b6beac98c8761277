"""Ranking every discrete FSM: each vector's cost equals its own chain's exact cost."""

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidShape
from pfsm.evaluate import expected_cost
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_FSM, MANUAL_VECTOR, FsmShape, complete, decode
from pfsm.params import params_from_scenario
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO

PARAMS = params_from_scenario(DEFAULT_SCENARIO)


@pytest.fixture(scope="module")
def ranked():
    return rank_all(PARAMS)


def own_cost(vector_discrete, shape=DEFAULT_SHAPE, T=1200):
    fsm = decode(complete(np.asarray(vector_discrete, dtype=float), shape), shape)
    return expected_cost(build_chain(fsm, PARAMS), T).expected_cost


def test_covers_the_whole_default_space(ranked):
    assert ranked.n_vectors == 86_436 == len({tuple(v) for v in ranked.vectors.tolist()})
    assert ranked.n_distinct < ranked.candidates < ranked.n_vectors
    # Table IV's model has no contexts, so which handovers start a stay splits no chain
    assert ranked.n_distinct == 1325
    assert np.isfinite(ranked.costs).all() and (ranked.costs >= 0).all() and (ranked.costs <= 1).all()


def test_sampled_vectors_match_their_own_chain(ranked):
    rng = np.random.default_rng(8)
    for i in rng.choice(ranked.n_vectors, 150, replace=False):
        assert ranked.costs[i] == pytest.approx(own_cost(ranked.vectors[i]), abs=1e-12)


def test_vectors_sharing_a_chain_build_the_same_chain(ranked):
    rng = np.random.default_rng(9)
    counts = np.bincount(ranked.chain_of)
    for c in rng.choice(np.flatnonzero(counts > 1), 25, replace=False):
        members = np.flatnonzero(ranked.chain_of == c)
        a, b = rng.choice(members, 2, replace=False)
        ca = build_chain(decode(complete(ranked.vectors[a].astype(float))), PARAMS)
        cb = build_chain(decode(complete(ranked.vectors[b].astype(float))), PARAMS)
        assert np.array_equal(ca.states, cb.states) and np.array_equal(ca.P, cb.P)
        assert np.array_equal(ca.initial, cb.initial)


def test_manual_rank_and_top(ranked):
    manual = expected_cost(build_chain(MANUAL_FSM, PARAMS)).expected_cost
    assert ranked.cost_of(MANUAL_VECTOR) == pytest.approx(manual, abs=1e-12)
    assert ranked.manual_rank() == 1 + int((ranked.costs < manual - 1e-12).sum())
    top = ranked.top(20)
    costs = [t["cost"] for t in top]
    assert costs == sorted(costs) and costs[0] == pytest.approx(ranked.costs.min())
    for t in top[:5]:
        assert t["cost"] == pytest.approx(own_cost(t["vector"][:8]), abs=1e-12)
    assert sum(t["equivalent_vectors"] for t in ranked.top(ranked.n_distinct)) == ranked.n_vectors


def test_small_shape_exhaustively():
    shape = FsmShape(2, 1, 2, 1)  # 3^2 * 2^2 * 7^2 = 1764 vectors
    res = rank_all(PARAMS, shape=shape, horizon_steps=300)
    assert res.n_vectors == 1764 and res.manual_rank() is None
    rng = np.random.default_rng(10)
    for i in rng.choice(res.n_vectors, 200, replace=False):
        assert res.costs[i] == pytest.approx(own_cost(res.vectors[i], shape, 300), abs=1e-12)


def test_single_slot_shape():
    shape = FsmShape(1, 1, 2, 1)
    res = rank_all(PARAMS, shape=shape)
    assert res.n_vectors == 3
    for i in range(3):
        assert res.costs[i] == pytest.approx(own_cost(res.vectors[i], shape), abs=1e-12)


def test_too_large_shape():
    with pytest.raises(InvalidShape, match="limited"):
        rank_all(PARAMS, shape=FsmShape(3, 2, 2, 1))
