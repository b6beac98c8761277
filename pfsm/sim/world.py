"""Episode worlds: random obstacle layouts and start poses, and the fixed layout of the real runs.

Per evaluation the paper (Sec. III-D.1) places five to seven non-overlapping obstacles at
random and the robot at a random pose.  Here obstacles stay clear of the walls and of each
other, and the robot starts clear of both by :data:`START_CLEARANCE_M`: out of sensing range,
so that every episode starts in the collision state NO, as the microscopic model assumes
(paper, Sec. III-D.2: "The robot is initialized in No Obstacle (NO) state").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pfsm.arena import Arena, Disc, default_arena
from pfsm.errors import SimulationError
from pfsm.scenario import Scenario
from pfsm.sim.robot import KHEPERA4, Khepera4

__all__ = [
    "Pose",
    "World",
    "START_CLEARANCE_M",
    "random_obstacles",
    "random_pose",
    "random_world",
    "fixed_world",
    "FIXED_OBSTACLES_XY_M",
    "FIXED_START_POSE",
]

#: The robot's rim starts at least this far from every obstacle and wall: Table V's sensor range
#: (0.09 m) plus 5 mm, so the start is classified NO by :meth:`pfsm.arena.Arena.collision_at`.
#: With a smaller clearance 31 % of the starts were within sensing range, a start the chain
#: never has; aligning the two levels took the calibrated model's error on the validation
#: panel from 0.051 to 0.045 (docs/calibration.md).
START_CLEARANCE_M = 0.095

#: The fixed layout (the paper's real arena of Fig. 1 has five obstacles; these positions are
#: this project's choice, clear of the floor patches' centres and of the white corner).
FIXED_OBSTACLES_XY_M = ((0.45, 0.55), (1.00, 1.00), (1.55, 1.30), (0.90, 1.65), (1.65, 0.85))


@dataclass(frozen=True)
class Pose:
    """Robot pose: centre ``(x_m, y_m)`` in the arena frame, heading ``theta_rad`` from +x."""

    x_m: float
    y_m: float
    theta_rad: float


#: The fixed start pose (bottom-left, heading towards the arena's centre).
FIXED_START_POSE = Pose(0.25, 0.25, math.pi / 4)


@dataclass(frozen=True)
class World:
    """One episode's arena and the robot's start pose."""

    arena: Arena
    start: Pose


def _clear_gap(arena: Arena, x: float, y: float) -> float:
    """Distance from ``(x, y)`` to the nearest wall or obstacle surface."""
    gap = min(x, arena.width - x, y, arena.height - y)
    for d in arena.obstacles:
        gap = min(gap, math.hypot(x - d.x, y - d.y) - d.r)
    return gap


def random_obstacles(scenario: Scenario, rng: np.random.Generator, count: int | None = None,
                     *, max_tries: int = 10_000) -> tuple[Disc, ...]:
    """Place ``count`` (default: uniform in ``obstacle_count_min..max``) obstacles at random.

    Each obstacle lies fully inside the walls and does not overlap the others (rejection
    sampling, uniform over the admissible configurations).
    """
    if count is None:
        count = int(rng.integers(scenario.obstacle_count_min, scenario.obstacle_count_max + 1))
    r = scenario.obstacle_radius_m
    W, H = scenario.arena_width_m, scenario.arena_height_m
    placed: list[Disc] = []
    tries = 0
    while len(placed) < count:
        tries += 1
        if tries > max_tries:
            raise SimulationError(
                f"could not place {count} obstacles of radius {r} m in the {W} x {H} m arena"
            )
        x = float(rng.uniform(r, W - r))
        y = float(rng.uniform(r, H - r))
        if all(math.hypot(x - d.x, y - d.y) >= 2 * r for d in placed):
            placed.append(Disc(x, y, r))
    return tuple(placed)


def random_pose(arena: Arena, rng: np.random.Generator, robot: Khepera4 = KHEPERA4,
                *, max_tries: int = 10_000) -> Pose:
    """A uniform random pose whose rim is at least :data:`START_CLEARANCE_M` from everything."""
    need = robot.body_radius_m + START_CLEARANCE_M
    for _ in range(max_tries):
        x = float(rng.uniform(need, arena.width - need))
        y = float(rng.uniform(need, arena.height - need))
        theta = float(rng.uniform(-math.pi, math.pi))
        if _clear_gap(arena, x, y) >= need:
            return Pose(x, y, theta)
    raise SimulationError("no free start pose found in the arena")


def random_world(scenario: Scenario,
                 rng: np.random.Generator | int | None = None,
                 robot: Khepera4 = KHEPERA4) -> World:
    """Random obstacles (5..7 by default) and a random free start pose."""
    rng = np.random.default_rng(rng)
    arena = default_arena(scenario, random_obstacles(scenario, rng))
    return World(arena, random_pose(arena, rng, robot))


def fixed_world(scenario: Scenario, robot: Khepera4 = KHEPERA4) -> World:
    """The fixed layout: :data:`FIXED_OBSTACLES_XY_M` and :data:`FIXED_START_POSE`."""
    r = scenario.obstacle_radius_m
    arena = default_arena(scenario, [Disc(x, y, r) for x, y in FIXED_OBSTACLES_XY_M])
    start = FIXED_START_POSE
    if _clear_gap(arena, start.x_m, start.y_m) < robot.body_radius_m + START_CLEARANCE_M:
        raise SimulationError("the fixed start pose touches an obstacle or a wall of this scenario")
    return World(arena, start)
