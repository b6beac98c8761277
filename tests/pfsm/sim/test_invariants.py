"""Invariants over arbitrary FSMs (hypothesis) and, in the slow suite, over many episodes."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pfsm.grammar import DEFAULT_SHAPE, MANUAL_FSM, decode
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.episode import run_episode
from pfsm.sim.simulate import simulate
from tests.pfsm.sim.fsms import BB_ALONE, LF_ALONE

V_MAX = DEFAULT_SCENARIO.V_max_m_s
sl = DEFAULT_SHAPE.slices


@st.composite
def fsm_vectors(draw):
    v = []
    v += draw(st.lists(st.integers(1, 3), min_size=2, max_size=2))
    v += draw(st.lists(st.integers(0, 1), min_size=2, max_size=2))
    v += draw(st.lists(st.integers(0, 6), min_size=4, max_size=4))
    v += draw(st.lists(st.floats(0, 1), min_size=8, max_size=8))
    return np.array(v, dtype=float)


def _check_physics(r):
    t, a = r.trajectory, r.world.arena
    assert r.max_overlap_m <= 0.003
    assert r.max_speed_m_s <= V_MAX * 1.01
    assert np.all((t.x_m > 0) & (t.x_m < a.width) & (t.y_m > 0) & (t.y_m < a.height))
    assert 0.0 <= r.cost <= 1.0


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(fsm_vectors(), st.integers(0, 2**31))
def test_any_fsm_stays_physical(vector, seed):
    r = run_episode(decode(vector), seed, horizon_s=8.0, record=True, scenario=DEFAULT_SCENARIO)
    _check_physics(r)
    # the behaviour log only names behaviours of the FSM's states
    assert set(np.unique(r.trajectory.behavior)) <= set(int(b) for b in vector[sl["B"]])


@pytest.mark.slow
@pytest.mark.parametrize("fsm", [BB_ALONE, LF_ALONE, MANUAL_FSM], ids=["BB", "LF", "manual"])
def test_physics_sanity_many_episodes(fsm):
    res = simulate(fsm, 60, 77, workers=2, record=True, scenario=DEFAULT_SCENARIO)
    for r in res.episode_results:
        _check_physics(r)


@pytest.mark.slow
def test_manual_fsm_many_episodes():
    from tests.pfsm.sim.fsms import SP_ALONE

    manual = simulate(MANUAL_FSM, 100, 99, workers=2, scenario=DEFAULT_SCENARIO)
    assert manual.completed_fraction >= 0.75
    for alone in (BB_ALONE, LF_ALONE, SP_ALONE):
        other = simulate(alone, 100, 99, workers=2, scenario=DEFAULT_SCENARIO)
        # a clear margin: more than three standard errors of the difference
        se = np.hypot(manual.std, other.std) / np.sqrt(100)
        assert manual.mean + 3 * se < other.mean
