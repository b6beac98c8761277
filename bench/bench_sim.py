"""Speed of the submicroscopic model (``make bench``).

1. A 120 s episode (3,750 control steps) of the Fig. 2 FSM on one core, as simulated seconds per
   wall second, next to a bare pymunk space with the same bodies stepping once per control step
   and casting the same 8 rays with ``Space.segment_query_first``: the ratio shows what the
   sensors, controller and cost add to the engine's own work.
2. Throughput (episodes per wall second) with 1 and 2 worker processes.
"""

from __future__ import annotations

import math
import os
import statistics
import time

import pymunk
import pytest

from pfsm.grammar import MANUAL_FSM
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.episode import build_space, run_episode
from pfsm.sim.episode import control_steps as horizon_steps
from pfsm.sim.robot import KHEPERA4
from pfsm.sim.simulate import episode_seed, simulate
from pfsm.sim.world import random_world

HORIZON_S = 120.0
REPEATS = 7


def _bare_pymunk_episode(seed: int) -> float:
    """Wall seconds of a bare pymunk episode: same bodies, one step and 8 rays per control step."""
    world = random_world(DEFAULT_SCENARIO, episode_seed(seed, 0))
    space, body = build_space(world.arena, world.start, KHEPERA4)
    robot_filter = pymunk.ShapeFilter(group=1)
    for sh in body.shapes:
        sh.filter = robot_filter
    T = horizon_steps(HORIZON_S)
    dT = KHEPERA4.control_step_s
    r = KHEPERA4.body_radius_m
    reach = r + KHEPERA4.ir_max_range_m
    angles = KHEPERA4.ir_angles_rad
    t0 = time.perf_counter()
    for k in range(T):
        x, y = body.position
        a = body.angle
        for al in angles:
            c, s = math.cos(a + al), math.sin(a + al)
            space.segment_query_first((x + r * c, y + r * s), (x + reach * c, y + reach * s), 0.0,
                                      robot_filter)
        # a gentle curve, slow enough to stay clear of most obstacles
        v = 0.1
        body.velocity = (v * math.cos(a), v * math.sin(a))
        body.angular_velocity = 0.3 if (k // 200) % 2 else -0.3
        space.step(dT)
    return time.perf_counter() - t0


@pytest.mark.bench
def test_episode_speed_against_bare_pymunk():
    run_episode(MANUAL_FSM, episode_seed(0, 0), horizon_s=HORIZON_S,
            scenario=DEFAULT_SCENARIO)  # warm up imports
    walls, cpus, bare = [], [], []
    for i in range(REPEATS):
        t0, c0 = time.perf_counter(), time.process_time()
        run_episode(MANUAL_FSM, episode_seed(i, 0), horizon_s=HORIZON_S, scenario=DEFAULT_SCENARIO)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        bare.append(_bare_pymunk_episode(i))
    w = statistics.median(walls)
    cpu = statistics.median(cpus)
    b = statistics.median(bare)
    print(
        f"\n[bench_sim] Fig. 2 FSM, {HORIZON_S:g} s episode ({horizon_steps(HORIZON_S)} control "
        f"steps), median of {REPEATS}: {w * 1000:.1f} ms wall = {HORIZON_S / w:.0f}x real time "
        f"({w / horizon_steps(HORIZON_S) * 1e6:.1f} us per control step); best {min(walls) * 1000:.1f} ms"
    )
    print(
        f"[bench_sim] CPU time of this process per episode (insensitive to other load): "
        f"median {cpu * 1000:.1f} ms = {HORIZON_S / cpu:.0f}x real time; "
        f"1-min load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )
    print(
        f"[bench_sim] bare pymunk (same bodies, 1 step + 8 segment queries per control step): "
        f"{b * 1000:.1f} ms = {HORIZON_S / b:.0f}x real time; simulator / bare = {w / b:.2f}"
    )
    assert w < 0.24, f"a 120 s episode took {w:.3f} s wall; the target is < 0.24 s"


@pytest.mark.bench
def test_two_workers_scale():
    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU")
    n = 24
    simulate(MANUAL_FSM, 2, 1, workers=2, horizon_s=5.0, scenario=DEFAULT_SCENARIO)  # warm the pool's imports
    load_before = os.getloadavg()[0]
    one = simulate(MANUAL_FSM, n, 7, workers=1, scenario=DEFAULT_SCENARIO)
    two = simulate(MANUAL_FSM, n, 7, workers=2, scenario=DEFAULT_SCENARIO)
    assert one.costs == two.costs
    t1 = n / one.wall_seconds
    t2 = n / two.wall_seconds
    print(
        f"\n[bench_sim] throughput, {n} episodes of 120 s: 1 worker {t1:.2f} episodes/s, "
        f"2 workers {t2:.2f} episodes/s, speed-up {t2 / t1:.2f}x (pool start-up included; "
        f"1-min load average before: {load_before:.1f} on {os.cpu_count()} CPUs)"
    )
    if load_before > 1.0:
        # other processes hold the cores: a second worker has no free core to run on
        pytest.xfail(f"machine busy (load {load_before:.1f}); speed-up {t2 / t1:.2f}x not judged")
    assert t2 / t1 >= 1.7, f"2 workers gave only {t2 / t1:.2f}x one worker's throughput"
