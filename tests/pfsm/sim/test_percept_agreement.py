"""The controller's conditions on noise-free readings agree with the microscopic model's
CONDITION_TABLE on the percept that pfsm.arena assigns to the same pose (away from edges)."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.arena import Disc, default_arena
from pfsm.grammar import decode
from pfsm.percepts import CONDITION_TABLE
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.controller import Controller
from pfsm.sim.robot import KHEPERA4
from pfsm.sim.sensors import SensorModel

ARENA = default_arena(obstacles=[Disc(1.0, 1.0, 0.106), Disc(0.5, 0.6, 0.106),
                                 Disc(1.7, 1.2, 0.106)], scenario=DEFAULT_SCENARIO)
MODEL = SensorModel(ARENA)
R = KHEPERA4.body_radius_m


def _guard_fsm(cond: int, p: float):
    # state 0 (SP) goes to state 1 (SP) when `cond` holds (the second guard is "always")
    return decode([3, 3, 1, 0, cond, 0, 0, 0, 0.5, 0.5, 0.5, 0.5, p, 0.0, 0.0, 0.0])


@settings(max_examples=150, deadline=None)
@given(st.floats(0.075, 1.925), st.floats(0.075, 1.925), st.floats(-math.pi, math.pi))
def test_conditions_match_the_percept_table(x, y, theta):
    gap = min(float(ARENA.obstacle_distance(x, y)), float(ARENA.wall_distance(x, y))) - R
    if gap < 0.002:
        return  # overlapping
    c, s = math.cos(theta), math.sin(theta)
    ir = MODEL.ir(x, y, c, s, [0.0] * 8)
    if gap < 0.2:
        assert MODEL.gap == pytest.approx(gap, abs=1e-9)
    ground = MODEL.ground(x, y, c, s, [0.0] * 4)
    f = int(ARENA.floor_at(x, y))
    sensors_f = {int(ARENA.floor_at(x + c * fx - s * fy, y + s * fx + c * fy))
                 for fx, fy in KHEPERA4.ground_sensors_xy_m}
    coll = int(ARENA.collision_at(x, y, robot_radius_m=R,
                                  sensor_range_m=DEFAULT_SCENARIO.sensor_range_m))
    checks = []
    if sensors_f == {f}:
        checks += [1, 2, 5]
    if gap < 0.03 or gap > KHEPERA4.ir_max_range_m:  # clear of the range's edge
        checks += [3, 4]
    for cond in checks:
        ctrl = Controller(_guard_fsm(cond, 0.25))
        fired = ctrl.decide(ir, ground) == 1
        assert fired == bool(CONDITION_TABLE[cond, f, coll, 0]), (cond, f, coll, gap)
