import pytest

from pfsm.errors import SimulationError
from pfsm.grammar import MANUAL_FSM, decode
from pfsm.sim.behaviors import braitenberg_gains, light_following_gains
from pfsm.sim.controller import Controller
from pfsm.sim.robot import KHEPERA4

FAR = [120.0] * 8
GREY = [0.5] * 4
BLACK = [0.02] * 4
WHITE = [0.98] * 4


def test_manual_fsm_switches_like_fig2():
    c = Controller(MANUAL_FSM)
    assert c.decide(FAR, GREY) == 0  # BB until black was seen
    assert c.decide(FAR, BLACK) == 1  # black seen, nothing in range -> LF
    near = FAR[:]
    near[2] = 600.0  # a wall on the left, above 0.25 * 1023
    assert c.decide(near, GREY) == 0  # obstacle in range -> BB
    assert c.decide(FAR, GREY) == 1  # black is remembered -> LF again


def test_black_needs_all_four_sensors():
    c = Controller(MANUAL_FSM)
    assert c.decide(FAR, [0.0, 0.0, 0.5, 0.5]) == 0  # front pair only: not black yet
    assert c.latches == [False]
    assert c.decide(FAR, [0.3, 0.3, 0.3, 0.34]) == 1  # all below the 0.35 threshold


def test_thresholds_and_vector_order():
    # state 0 (SP) -> 1 when white (thr 0.25); state 1 (SP) never leaves (condition 5 thr 0)
    f = decode([3, 3, 1, 0, 2, 0, 5, 5, 0.5, 0.5, 0.5, 0.5, 0.25, 0.0, 0.0, 0.0])
    c = Controller(f)
    assert c.decide(FAR, [0.7] * 4) == 0  # 0.7 is not above 1 - 0.25
    assert c.decide(FAR, WHITE) == 1
    assert c.decide(FAR, BLACK) == 1  # black with threshold 0 never holds


def test_conditions_three_states_first_transition_wins():
    # 3 states, N_C = 1: from 0 the transitions go to 1 (always) and 2 (always): 1 wins
    f = decode([1, 2, 3, 1, 2, 0, 2, 0, 1, 0, 0, 0, 0, 0, 0, 0.5, 0.25, 0.5, 0.0, 0.0, 0.0,
                0, 0, 0, 0, 0, 0], shape=__import__("pfsm.grammar").grammar.FsmShape(3, 1, 2, 1))
    c = Controller(f)
    assert c.decide(FAR, GREY) == 1


def test_parameter_mappings():
    g = braitenberg_gains(0.5, 0.25)
    assert g.cruise_speed_m_s == pytest.approx(0.25 * 0.5 * 0.81)
    assert g.ir_threshold == 0.25
    assert light_following_gains(0.5).cruise_speed_m_s == pytest.approx(0.2025)
    with pytest.raises(SimulationError):
        braitenberg_gains(1.5, 0.2)


def test_behaviour_wheels():
    c = Controller(decode([1, 1, 1, 0, 0, 0, 0, 0, 0.5, 0.25, 0.5, 0.25, 0, 0, 0, 0]))
    vl, vr = c.wheels(FAR, None)
    assert vl == vr == pytest.approx(0.25 * 0.5 * KHEPERA4.max_speed_m_s)
    right_obstacle = FAR[:]
    right_obstacle[7] = 900.0
    vl, vr = c.wheels(right_obstacle, None)
    assert vr > vl  # turns left, away from it
    lf = Controller(decode([2, 2, 1, 0, 0, 0, 0, 0, 1.0, 0, 1.0, 0, 0, 0, 0, 0]))
    light_left = [0.0] * 8
    light_left[2] = 0.5
    vl, vr = lf.wheels(FAR, light_left)
    assert vr > vl
