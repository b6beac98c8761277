import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.arena import Disc, default_arena
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.robot import IR_LOOKUP_DISTANCE_M, IR_LOOKUP_VALUE, KHEPERA4
from pfsm.sim.sensors import SensorModel, ir_distances_reference, ir_value

ARENA = default_arena(obstacles=[Disc(1.0, 1.0, 0.106), Disc(0.4, 1.7, 0.106)], scenario=DEFAULT_SCENARIO)
ZERO8 = [0.0] * 8


def test_ir_value_is_the_lookup_table():
    for d, v in zip(IR_LOOKUP_DISTANCE_M, IR_LOOKUP_VALUE):
        assert ir_value(d) == pytest.approx(v)
    assert ir_value(0.045) == pytest.approx(650.0)  # halfway between 800 and 500
    assert ir_value(5.0) == 120.0 and ir_value(-1.0) == 1023.0


def test_ir_head_on_obstacle_closed_form():
    m = SensorModel(ARENA)
    # robot facing +x, rim 0.05 m from the obstacle at (1, 1)
    x = 1.0 - 0.106 - 0.05 - 0.07
    d = m.ir_distances(x, 1.0, 1.0, 0.0)
    assert d[0] == pytest.approx(0.05)
    assert d[4] == KHEPERA4.ir_max_range_m  # rear sees nothing
    assert m.ir(x, 1.0, 1.0, 0.0, ZERO8)[0] == pytest.approx(500.0)


def test_ir_wall_closed_form():
    m = SensorModel(ARENA)
    d = m.ir_distances(0.1, 0.5, 1.0, 0.0)  # facing +x, the left wall behind at 0.1 - 0.07
    assert d[4] == pytest.approx(0.03)
    # rear-left sensor at 135 deg: it sits at x = 0.1 - 0.07 cos 45 and looks along cos 135
    assert d[3] == pytest.approx((0.1 - 0.07 * math.sqrt(0.5)) / math.sqrt(0.5))


@settings(max_examples=25, deadline=None)
@given(st.floats(0.08, 1.92), st.floats(0.08, 1.92), st.floats(-math.pi, math.pi))
def test_ir_distances_match_ray_marching(x, y, theta):
    gap = min(float(ARENA.obstacle_distance(x, y)), float(ARENA.wall_distance(x, y)))
    if gap < 0.071:
        return  # the robot would overlap something
    m = SensorModel(ARENA)
    fast = m.ir_distances(x, y, math.cos(theta), math.sin(theta))
    slow = ir_distances_reference(ARENA, KHEPERA4, x, y, theta, samples=2001)
    for a, b in zip(fast, slow):
        assert a == pytest.approx(b, abs=2e-4)


def test_ground_levels_and_noise_free_reading():
    m = SensorModel(ARENA)
    bx, by = ARENA.black_patches[0].x, ARENA.black_patches[0].y
    assert m.ground(bx, by, 1.0, 0.0, [0.0] * 4) == [0.0] * 4
    assert m.ground(1.95, 1.95, 1.0, 0.0, [0.0] * 4) == [1.0] * 4
    assert m.ground(1.0, 0.2, 1.0, 0.0, [0.0] * 4) == [0.5] * 4
    # the fast path far from patches and the exact path agree
    assert m.grey_level(1.0, 0.2) == 0.5


def test_light_points_at_the_source_and_is_shadowed():
    m = SensorModel(default_arena(scenario=DEFAULT_SCENARIO))
    lx, ly = m.light_xy
    x, y = 1.0, 1.0
    heading = math.atan2(ly - y, lx - x)
    free = m.light(x, y, math.cos(heading), math.sin(heading), ZERO8)
    assert free[0] == max(free) and free[4] == 0.0
    assert free[1] == pytest.approx(free[7])
    blocker = default_arena(obstacles=[Disc(1.5, 1.5, 0.106)], scenario=DEFAULT_SCENARIO)
    shadowed = SensorModel(blocker).light(x, y, math.cos(heading), math.sin(heading), ZERO8)
    assert shadowed[0] == pytest.approx(free[0] * KHEPERA4.light_shadow_factor)
