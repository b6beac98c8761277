"""What a start already has in range: the file's table, the chain's start, and every path on it."""

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.evaluate import expected_cost
from pfsm.grammar import MANUAL_FSM, complete, decode
from pfsm.guards import GuardSemantics
from pfsm.kernels import start_states
from pfsm.montecarlo import simulate
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, GF, NO, OS, WF, WS
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.start import StartRange, start_range_from_dict
from tests.pfsm.test_ratemodel import synthetic

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
GRID = np.array([0.0, 0.09, 0.1, 0.2])


def table() -> StartRange:
    shares = np.zeros((2, 3, 4))
    shares[0, GF] = [0, 0, 0.1, 0.3]  # obstacles
    shares[1, GF] = [0, 0, 0.05, 0.2]  # walls
    shares[0, BF] = [0, 0, 0.2, 0.4]
    shares[1, WF] = [0, 0, 0.3, 0.7]
    return StartRange(GRID, shares, "synthetic")


def test_shares_interpolate_between_distances_and_round_trip():
    sr = table()
    c = sr.collision_shares(0.15)
    assert c[GF, OS] == pytest.approx(0.2) and c[GF, WS] == pytest.approx(0.125)
    assert c[GF, NO] == pytest.approx(0.675) and np.allclose(c.sum(axis=1), 1.0)
    assert (sr.collision_shares(0.05)[:, NO] == 1.0).all()  # closer than any start: nothing
    assert np.allclose(sr.collision_shares(0.5), sr.collision_shares(0.2))  # held beyond
    back = start_range_from_dict(sr.to_dict(), where="P.json")
    assert np.array_equal(back.shares, sr.shares) and np.array_equal(back.distance_m, GRID)
    bad = sr.to_dict()
    bad["OS"]["GF"] = [0, 0, 0.9, 0.9]
    with pytest.raises(InvalidParams, match="summing to at most 1"):
        start_range_from_dict(bad, where="P.json")
    with pytest.raises(InvalidParams, match="P.json: initial.in_range needs distance_m"):
        start_range_from_dict({"OS": {}}, where="P.json")


@pytest.mark.parametrize("sensing", [0.088, 0.15])
def test_the_chain_monte_carlo_and_the_rank_start_where_the_table_says(sensing):
    params = PRIOR.with_(rates=synthetic(3), start_range=table(),
                         guards=GuardSemantics(sensing))
    starts, probs = start_states(params)
    assert probs.sum() == pytest.approx(1.0)
    space = params.space
    in_range = np.isin(space.collision[starts], [OS, WS])
    assert in_range.any() == (sensing > 0.1)
    for fsm in (MANUAL_FSM, decode(complete("[1 2 1 0 3 0 4 0]"))):
        chain = build_chain(fsm, params)
        exact = expected_cost(chain).expected_cost
        mc = simulate(fsm, params, runs=4000, rng=5)
        assert abs(mc.mean - exact) < 4.5 * mc.std_error
        if sensing > 0.1:  # a start in range is what the FSM reads first
            assert chain.initial[np.isin(chain.states[:, 2], [OS, WS])].sum() == pytest.approx(
                float(probs[in_range].sum()))
    res = rank_all(params)
    i = int(np.flatnonzero((res.vectors == MANUAL_FSM.vector[:8]).all(axis=1))[0])
    assert res.costs[i] == pytest.approx(expected_cost(build_chain(MANUAL_FSM, params))
                                         .expected_cost, abs=1e-12)


def test_a_stop_that_leaves_on_in_range_leaves_at_once_from_a_start_in_range():
    # stop until something is in range, then light following: without a start range the
    # stop never ends; with it, the share of starts in range is the share that moves
    fsm = decode(complete("[3 2 1 0 3 3 0 0]"))
    base = PRIOR.with_(rates=synthetic(4))
    near = base.with_(start_range=table(), guards=GuardSemantics(0.15))
    never = expected_cost(build_chain(fsm, base)).expected_cost
    assert never == pytest.approx(1 - 0.5 * base.P_i[BF])  # the all-stop closed form
    moved = build_chain(fsm, near)
    share = sum(base.P_i[f] * table().collision_shares(0.15)[f, [OS, WS]].sum()
                for f in range(3))
    assert moved.initial[moved.states[:, 0] == 1].sum() == pytest.approx(share)
    # Table IV's model keeps every start in NO
    paper = PRIOR.with_(start_range=table(), guards=GuardSemantics(0.15))
    assert (paper.space.collision[start_states(paper)[0]] == NO).all()


def test_the_start_rule_of_the_simulator_is_clear_of_the_default_range():
    from calibrate.fromsim import start_distribution

    block = start_distribution(DEFAULT_SCENARIO, 400, 7)
    sr = start_range_from_dict(block["in_range"], where="sim")
    assert (sr.collision_shares(0.088)[:, NO] == 1.0).all()  # clearance 0.095 m
    far = sr.collision_shares(0.19)
    assert far[GF, OS] + far[GF, WS] > 0.1  # from 0.19 m many starts see something
    assert far[BF, WS] == 0.0  # the black patches lie away from the walls


def test_the_start_floors_derivative_reads_the_start_range():
    from verify.sensitivity import sensitivities

    params = PRIOR.with_(rates=synthetic(6, density=0.2), start_range=table(),
                         guards=GuardSemantics(0.15))
    got = {e.name: e for e in sensitivities(MANUAL_FSM, params, horizon_steps=300).entries}
    h = 1e-6
    P = np.array(params.P_i)

    def cost(d):
        p = P + d * np.array([-1.0, 1.0, 0.0])  # P_i BF, GF taking the rest
        return expected_cost(build_chain(MANUAL_FSM, params.with_(P_i=tuple(p))),
                             300).expected_cost

    fd = (cost(h) - cost(-h)) / (2 * h)
    assert got["P_i BF"].d_cost == pytest.approx(fd, rel=1e-5, abs=1e-9)
