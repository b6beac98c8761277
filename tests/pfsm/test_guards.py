"""What a condition reads at its own threshold: against Table II at the defaults, against the
simulated controller on noisy readings, and through the chain and both Monte-Carlo paths."""

import math

import numpy as np
import pytest

from pfsm.chain import build_chain, check_chain
from pfsm.evaluate import expected_cost
from pfsm.grammar import CONDITIONS, MANUAL_FSM, decode
from pfsm.guards import (
    FAR_READING,
    GuardSemantics,
    d_threshold_distance,
    floor_hold_probability,
    fsm_sensing,
    live_transitions,
    threshold_distance,
)
from pfsm.montecarlo import simulate
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, CONDITION_TABLE, GF, WF, percept_index
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.sensors import ir_distance

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
G = GuardSemantics(0.088)


def test_the_default_thresholds_read_table_ii():
    for c in CONDITIONS.ids:
        assert G.standard(c, CONDITIONS[c].defaults[0])
    for t in MANUAL_FSM.transitions:  # Fig. 2's black-seen threshold 0.35 means black seen too
        for g in t.conditions:
            assert G.standard(g.id, g.params[0])


def test_threshold_regimes():
    assert G.mask(3, FAR_READING / 2).all() and not G.mask(4, FAR_READING / 2).any()
    assert not G.mask(3, 1.0).any() and G.mask(4, 1.0).all()
    grey, black, white = (percept_index(f, 0, 1) for f in (GF, BF, WF))
    assert G.mask(5, 0.7)[grey] and G.mask(5, 0.7)[black] and not G.mask(5, 0.7)[white]
    assert G.mask(2, 0.7)[grey] and G.mask(2, 0.7)[white] and not G.mask(2, 0.7)[black]
    assert not G.mask(1, 0.01)[grey]  # a band far narrower than the noise never holds
    # a condition holds on a floor when it fires there within ten seconds with probability
    # 1/2: black at 0.49 fires on grey at 0.019 per control step, at 0.47 at 0.0006
    assert G.mask(5, 0.49)[grey] and not G.mask(5, 0.47)[grey]
    assert G.mask(2, 0.49)[grey] and not G.mask(2, 0.47)[grey]
    assert G.mask(1, 0.05)[grey] and not G.mask(1, 0.05)[black]
    assert G.mask(6, 0.7).all()  # latched on grey: from the start
    # near one half the latch fires on grey at a random time: "always" once it does so within
    # ten seconds with probability 1/2 (0.4765), black only below
    assert G.mask(6, 0.48).all()
    assert np.array_equal(G.mask(6, 0.47), CONDITION_TABLE[6].reshape(-1))
    assert np.array_equal(G.mask(6, 0.3), CONDITION_TABLE[6].reshape(-1))
    assert not G.mask(6, 0.0).any()


def test_distances_are_the_lookup_table_read_backwards():
    for p in (0.15, 0.25, 0.4, 0.6, 0.9):
        assert threshold_distance(p) == pytest.approx(ir_distance(p * 1023))
        h = 1e-6
        fd = (threshold_distance(p + h) - threshold_distance(p - h)) / (2 * h)
        assert d_threshold_distance(p) == pytest.approx(fd, rel=1e-5)
    assert math.isinf(threshold_distance(0.05)) and threshold_distance(1.0) == 0.0


@pytest.mark.parametrize("cond, p", [(1, 0.12), (2, 0.52), (5, 0.5), (5, 0.05), (2, 0.95)])
def test_hold_probability_is_the_noise_models(cond, p):
    rng = np.random.default_rng(cond)
    for floor, level in ((GF, 0.5), (BF, 0.0), (WF, 1.0)):
        g = np.clip(level + rng.normal(0, 0.03, (40000, 4)), 0, 1)
        hi, lo = g.max(axis=1), g.min(axis=1)
        holds = {1: (hi - 0.5 < p / 2) & (0.5 - lo < p / 2), 2: lo > 1 - p, 5: hi < p}[cond]
        assert floor_hold_probability(cond, p, floor, 0.03) == pytest.approx(holds.mean(),
                                                                            abs=0.01)


def test_the_controller_reads_what_the_mask_says():
    from pfsm.sim.controller import Controller

    rng = np.random.default_rng(0)
    for v, cond, p in (("[3 3 1 0 5 0 0 0 0.5 0 0.5 0 0.7 0.25 0.25 0.25]", 5, 0.7),
                       ("[3 3 1 0 2 0 0 0 0.5 0 0.5 0 0.3 0.25 0.25 0.25]", 2, 0.3)):
        for floor, level in ((GF, 0.5), (BF, 0.0), (WF, 1.0)):
            fired = 0
            for _ in range(50):
                ctl = Controller(decode(v))
                ground = list(np.clip(level + rng.normal(0, 0.03, 4), 0, 1))
                fired += ctl.decide([100.0] * 8, ground) == 1
            assert (fired > 25) == bool(G.mask(cond, p)[percept_index(floor, 0, 1)])


def test_one_sensing_distance_per_fsm():
    one = fsm_sensing(decode("[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0 0.3 0.35 0.3 0.3]"))
    assert one.distance_m == pytest.approx(threshold_distance(0.3)) and not one.approximated
    two = fsm_sensing(decode("[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0 0.3 0.35 0.5 0.3]"))
    assert len(two.distances_m) == 2 and "threshold 0.5" in two.approximated[0]
    assert fsm_sensing(decode("[1 2 1 0 0 6 1 2 0.5 0.25 0.5 0 0.25 0.35 0.25 0.25]")) \
        .distance_m is None


def test_chain_and_monte_carlo_read_the_thresholds_alike():
    # black with 0.7 reads grey as black: Braitenberg hands over to stop at once
    fsm = decode("[1 3 1 0 5 0 0 0 0.5 0.25 0.5 0 0.7 0.25 0.25 0.25]")
    params = PRIOR.with_(guards=G)
    chain = build_chain(fsm, params)
    check_chain(chain)
    exact = expected_cost(chain).expected_cost
    mc = simulate(fsm, params, runs=3000, rng=1)
    assert abs(mc.mean - exact) < 4.5 * mc.std_error
    assert exact > expected_cost(build_chain(fsm, PRIOR)).expected_cost + 0.1


def test_a_self_loops_conditions_need_no_distance():
    # slot 1 loops on itself: its threshold changes nothing, so it must not set the model's
    fsm = decode("[1 2 1 1 0 5 1 4 0.5 0.25 0.5 0 0.25 0.25 0.6 0.13]")
    assert fsm_sensing(fsm).distance_m is None


@pytest.mark.parametrize("vector, live", [
    # "in range and not in range" at one threshold: no reading satisfies both
    ("[1 1 1 0 3 4 3 4 0.5 0.25 0.5 0.25 0.9 0.9 0.9 0.9]", []),
    # above 0.3 and at most 0.9: a reading between the two does
    ("[1 1 1 0 3 4 3 4 0.5 0.25 0.5 0.25 0.3 0.9 0.3 0.9]", [0, 1]),
    # slot 0 loops on itself, so slot 1 and its transition never run
    ("[1 2 0 0 0 0 4 0 0.5 0.25 0.5 0 0.25 0.25 0.7 0.25]", []),
    # "not in range" below the reading with nothing in range never holds
    ("[1 2 1 0 4 0 0 0 0.5 0.25 0.5 0 0.05 0.25 0.25 0.25]", []),
    # grey and white at once: no floor holds both bands
    ("[1 2 1 0 1 2 0 0 0.5 0.25 0.5 0 0.25 0.25 0.25 0.25]", []),
    ("[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0 0.25 0.35 0.25 0.25]", [0, 1]),
])
def test_only_transitions_that_can_change_the_slot_are_live(vector, live):
    fsm = decode(vector)
    assert [t.index for t in live_transitions(fsm)] == live
    if not live:
        assert fsm_sensing(fsm).distance_m is None


@pytest.mark.parametrize("vector, threshold, guard", [
    ("[1 1 1 0 3 4 3 4 0.5 0.25 0.5 0.25 0.3 0.9 0.3 0.9]", 0.3, 0),
    # slot 0 leaves on "always": the first in-range threshold is transition 1's first condition
    ("[1 2 1 0 0 0 3 0 0.5 0.25 0.5 0 0.25 0.25 0.7 0.25]", 0.7, 2),
    ("[1 1 1 0 3 4 3 4 0.5 0.25 0.5 0.25 0.9 0.9 0.9 0.9]", None, None),  # nothing live
])
def test_sensing_names_the_threshold_read_as_p_range(vector, threshold, guard):
    s = fsm_sensing(decode(vector))
    assert (s.threshold, s.guard) == (threshold, guard)
