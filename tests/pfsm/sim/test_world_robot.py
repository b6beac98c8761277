import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.errors import SimulationError
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.robot import KHEPERA4, Khepera4
from pfsm.sim.world import START_CLEARANCE_M, fixed_world, random_world


def test_reference_figures():
    k = KHEPERA4
    assert k.body_radius_m == 0.070 and k.axle_m == 0.1054 and k.mass_kg == 0.566
    assert k.max_wheel_speed_m_s == pytest.approx(DEFAULT_SCENARIO.V_max_m_s)
    assert k.control_step_s == 0.032
    assert [round(math.degrees(a)) for a in k.ir_angles_rad] == [0, 45, 90, 135, 180, -135, -90, -45]


@pytest.mark.parametrize("change", [{"axle_m": 0}, {"ir_noise_rel": -0.1},
                                    {"contact_substeps": 0}, {"light_shadow_factor": 2.0}])
def test_invalid_robot(change):
    with pytest.raises(SimulationError):
        Khepera4(**change)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32))
def test_random_world_is_valid(seed):
    w = random_world(DEFAULT_SCENARIO, seed)
    a = w.arena
    assert 5 <= len(a.obstacles) <= 7
    for i, d in enumerate(a.obstacles):
        assert d.r == 0.106
        assert d.r <= d.x <= a.width - d.r and d.r <= d.y <= a.height - d.r
        for e in a.obstacles[:i]:
            assert math.hypot(d.x - e.x, d.y - e.y) >= 2 * d.r
    s = w.start
    need = KHEPERA4.body_radius_m + START_CLEARANCE_M
    assert float(a.wall_distance(s.x_m, s.y_m)) >= need
    if a.obstacles:
        assert float(a.obstacle_distance(s.x_m, s.y_m)) >= need


def test_random_world_is_seeded():
    assert random_world(DEFAULT_SCENARIO, 7) == random_world(DEFAULT_SCENARIO, 7)
    assert random_world(DEFAULT_SCENARIO, 7) != random_world(DEFAULT_SCENARIO, 8)
    counts = {len(random_world(DEFAULT_SCENARIO, s).arena.obstacles) for s in range(60)}
    assert counts == {5, 6, 7}


def test_fixed_world_and_black_patches():
    w = fixed_world(scenario=DEFAULT_SCENARIO)
    assert w == fixed_world(scenario=DEFAULT_SCENARIO)
    assert len(w.arena.obstacles) == 5
    xy = [(d.x, d.y) for d in w.arena.black_patches]
    assert xy == list(DEFAULT_SCENARIO.black_patches_xy_m)
    assert np.isfinite(w.start.theta_rad)


@given(st.integers(0, 2**32))
def test_random_starts_are_out_of_sensing_range_as_the_chain_assumes(seed):
    from pfsm.percepts import NO

    w = random_world(DEFAULT_SCENARIO, seed)
    c = w.arena.collision_at(w.start.x_m, w.start.y_m, robot_radius_m=DEFAULT_SCENARIO.robot_radius_m,
                             sensor_range_m=DEFAULT_SCENARIO.sensor_range_m)
    assert int(c) == NO
