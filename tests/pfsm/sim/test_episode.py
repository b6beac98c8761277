import math

import numpy as np
import pytest

from pfsm.errors import InvalidHorizon
from pfsm.grammar import MANUAL_FSM
from pfsm.percepts import BF, GF, WF
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.episode import control_steps, episode_cost, run_episode, sigma_F_series
from pfsm.sim.world import Pose, World, random_world
from tests.pfsm.sim.fsms import BB_ALONE, LF_ALONE, SP_ALONE

V_MAX = DEFAULT_SCENARIO.V_max_m_s


def test_sigma_F_series_closed_form():
    f = np.array([GF, GF, BF, GF, WF, WF, GF, BF])
    assert sigma_F_series(f).tolist() == [1, 1, 0.5, 0.5, 0, 0, 0.5, 0.5]
    assert sigma_F_series(np.array([WF, WF, GF])).tolist() == [1, 1, 1]  # white first is no help


def test_episode_cost_closed_form():
    arena = random_world(DEFAULT_SCENARIO, 3).arena.with_obstacles([])
    # straight at top speed along y = 1 on grey, far from walls: each step costs 1 - 1 = 0
    x = 0.8 + np.arange(4) * V_MAX * 0.032
    y = np.full(4, 0.2 + 0.07 + 0.09 + 0.01)
    assert arena.floor_at(x, y).tolist() == [GF] * 4
    assert episode_cost(arena, x, y, dt_s=0.032, scenario=DEFAULT_SCENARIO) == pytest.approx(0.0, abs=1e-12)
    # half speed: each step costs 1 - 0.5
    x2 = 0.8 + np.arange(4) * V_MAX * 0.016
    assert episode_cost(arena, x2, y, dt_s=0.032, scenario=DEFAULT_SCENARIO) == pytest.approx(0.5)


def test_control_steps():
    assert control_steps(120.0) == 3750
    with pytest.raises(InvalidHorizon):
        control_steps(0.0)


@pytest.mark.parametrize("seed", range(6))
def test_all_stop_costs_its_initial_sigma_F_exactly(seed):
    r = run_episode(SP_ALONE, seed, horizon_s=20.0, scenario=DEFAULT_SCENARIO)
    s = r.world.start
    f0 = int(r.world.arena.floor_at(s.x_m, s.y_m))
    assert r.cost == (0.5 if f0 == BF else 1.0)
    assert r.max_speed_m_s == 0.0


def test_all_stop_on_black_costs_one_half():
    w = random_world(DEFAULT_SCENARIO, 0)
    bx, by = DEFAULT_SCENARIO.black_patches_xy_m[0]
    arena = w.arena.with_obstacles([])
    r = run_episode(SP_ALONE, 1, world=World(arena, Pose(bx, by, 0.3)), horizon_s=10.0,
            scenario=DEFAULT_SCENARIO)
    assert r.cost == 0.5 and r.black_step == 0 and not r.completed


def test_same_seed_same_episode_bit_for_bit():
    a = run_episode(MANUAL_FSM, 11, horizon_s=30.0, record=True, scenario=DEFAULT_SCENARIO)
    b = run_episode(MANUAL_FSM, 11, horizon_s=30.0, record=True, scenario=DEFAULT_SCENARIO)
    assert a.cost == b.cost
    assert np.array_equal(a.trajectory.x_m, b.trajectory.x_m)
    assert np.array_equal(a.trajectory.ir, b.trajectory.ir)
    assert run_episode(MANUAL_FSM, 12, horizon_s=30.0, scenario=DEFAULT_SCENARIO).cost != a.cost


def test_recorded_cost_matches_recomputation():
    r = run_episode(MANUAL_FSM, 5, horizon_s=30.0, record=True, scenario=DEFAULT_SCENARIO)
    t = r.trajectory
    assert t.x_m.shape == (r.steps + 1,) and t.behavior.shape == (r.steps,)
    assert t.ir.shape == (r.steps, 8) and t.ground.shape == (r.steps, 4)
    assert r.cost == episode_cost(r.world.arena, t.x_m, t.y_m, dt_s=r.dt_s, scenario=DEFAULT_SCENARIO)
    assert np.all(np.abs(t.theta_rad) <= math.pi)


@pytest.mark.parametrize("fsm", [BB_ALONE, LF_ALONE, MANUAL_FSM], ids=["BB", "LF", "manual"])
def test_physics_sanity(fsm):
    """Inside the arena, no overlap beyond 3 mm, never faster than the top speed."""
    for seed in range(8):
        r = run_episode(fsm, 1000 + seed, horizon_s=40.0, record=True, scenario=DEFAULT_SCENARIO)
        t = r.trajectory
        a = r.world.arena
        assert r.max_overlap_m <= 0.003, (seed, r.max_overlap_m)
        assert np.all(t.x_m >= 0.07 - 0.003) and np.all(t.x_m <= a.width - 0.07 + 0.003)
        assert np.all(t.y_m >= 0.07 - 0.003) and np.all(t.y_m <= a.height - 0.07 + 0.003)
        assert r.max_speed_m_s <= V_MAX * 1.01, (seed, r.max_speed_m_s)


def test_braitenberg_rarely_collides_and_keeps_moving():
    touching, speeds = [], []
    for seed in range(8):
        r = run_episode(BB_ALONE, 200 + seed, horizon_s=60.0, record=True, scenario=DEFAULT_SCENARIO)
        t, a = r.trajectory, r.world.arena
        gap = np.minimum(a.obstacle_distance(t.x_m, t.y_m), a.wall_distance(t.x_m, t.y_m)) - 0.07
        touching.append(np.mean(gap <= 0.003))
        speeds.append(np.hypot(np.diff(t.x_m), np.diff(t.y_m)).sum() / 60.0)
    assert np.mean(touching) < 0.01
    assert min(speeds) > 0.05  # m/s: it never gets stuck


def test_light_following_reaches_the_white_zone_from_most_starts():
    reached = 0
    for seed in range(10):
        r = run_episode(LF_ALONE, 100 + seed, horizon_s=60.0, record=True, scenario=DEFAULT_SCENARIO)
        t = r.trajectory
        reached += bool(np.any(r.world.arena.floor_at(t.x_m, t.y_m) == WF))
    assert reached >= 8
