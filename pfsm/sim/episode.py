"""One submicroscopic episode: the robot in a pymunk space under an FSM controller, and eq. 1.

The robot is a dynamic circle body; static circles are the obstacles and four thick segments
the walls.  The wheels are velocity commands: far from everything (no contact can start within
the control step) the body's velocity is set and pymunk takes one step; otherwise pymunk takes
``max(contact_substeps, speed * step / contact_step_m)`` steps and a velocity function re-applies
the command before each solve, so contacts are resolved by the engine (no passing through;
penetration at impact at most ``contact_step_m``, 2 mm, plus pymunk's 0.5 mm slop).

The cost (eq. 1) is computed from ground truth after the run, vectorised over the recorded
poses with the shared geometry of :class:`pfsm.arena.Arena`:
``sigma_mv = |pos_k - pos_{k-1}| / (V_max dT)`` (clipped to [0, 1]), ``sigma_oa =
Arena.clearance`` (proximity), ``sigma_F`` from ``Arena.floor_at`` under the centre and the
black-seen history, for ``k = 1..T``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from pfsm import horizon
from pfsm.arena import Arena
from pfsm.grammar import Fsm
from pfsm.percepts import BF, OC, WC, WF
from pfsm.scenario import Scenario
from pfsm.sim.controller import Controller
from pfsm.sim.robot import KHEPERA4, Khepera4
from pfsm.sim.sensors import SensorModel
from pfsm.sim.world import Pose, World, fixed_world, random_world

__all__ = [
    "Trajectory",
    "EpisodeLabels",
    "EpisodeResult",
    "episode_labels",
    "step_costs",
    "episode_cost",
    "sigma_F_series",
    "control_steps",
    "run_episode",
    "build_space",
    "robot_for",
]

_WALL_THICKNESS_M = 0.05
_NOISE_COLUMNS = 22  # 8 infrared, 8 light, 4 ground, 2 wheels


@dataclass(frozen=True)
class Trajectory:
    """What happened in an episode, per control step.

    ``t_s``, ``x_m``, ``y_m``, ``theta_rad``: shape ``(T + 1,)``, poses at ``k dT`` (heading
    wrapped to ``(-pi, pi]``).
    ``behavior``, ``fsm_state``: shape ``(T,)``, the behaviour id and slot active during step
    ``k`` (decided on the readings at pose ``k``).  ``ir`` ``(T, 8)``, ``ground`` ``(T, 4)``: the
    raw readings at pose ``k`` (infrared 0..1023; ground as grey level times 1023), or ``None``
    when sensors were not recorded.
    """

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    theta_rad: np.ndarray
    behavior: np.ndarray
    fsm_state: np.ndarray
    ir: np.ndarray | None = None
    ground: np.ndarray | None = None


@dataclass(frozen=True)
class EpisodeLabels:
    """The chain's labels on an episode, per pose, from ground truth.

    ``t_s``: shape ``(T + 1,)``, the time of pose ``k``; ``done`` (white floor with black seen
    at or before), ``black_seen`` (black floor under the centre at or before), ``collision``
    (collision state OC or WC of :meth:`pfsm.arena.Arena.collision_at`): ``(T + 1,)`` bool, the
    classification the calibration and the cost use.  ``step_cost``: ``(T,)`` eq. 1's summand of
    steps ``1..T`` (:func:`step_costs`).
    """

    t_s: np.ndarray
    done: np.ndarray
    black_seen: np.ndarray
    collision: np.ndarray
    step_cost: np.ndarray

    def label(self, name: str) -> np.ndarray:
        """The ``(T + 1,)`` bool array of label ``name``."""
        return {"done": self.done, "black_seen": self.black_seen,
                "collision": self.collision}[name]


@dataclass(frozen=True)
class EpisodeResult:
    """One episode: its cost (eq. 1), task progress, world and (on request) trajectory.

    ``black_step`` is the first step ``k`` with the centre on black (``None`` if never);
    ``white_step`` the first later step on white.  ``completed`` means both happened.
    ``max_overlap_m`` is the deepest the body went into an obstacle or a wall,
    ``max_speed_m_s`` the largest displacement per control step divided by ``dT``.
    """

    cost: float
    world: World
    steps: int
    dt_s: float
    black_step: int | None
    white_step: int | None
    max_overlap_m: float
    max_speed_m_s: float
    trajectory: Trajectory | None = None
    labels: EpisodeLabels | None = None

    @property
    def completed(self) -> bool:
        return self.white_step is not None

    @property
    def sim_seconds(self) -> float:
        return self.steps * self.dt_s


def control_steps(horizon_s: float, robot: Khepera4 = KHEPERA4) -> int:
    """Control steps of ``robot`` in a horizon of ``horizon_s`` seconds (3750 for 120 s)."""
    return horizon.control_steps(horizon_s, robot.control_step_s)


def sigma_F_series(floor: np.ndarray) -> np.ndarray:
    """``sigma_F(k)`` for floor codes ``floor`` of shape ``(T + 1,)`` (k = 0..T).

    0 on white once black was seen before, 0.5 once black was seen (now or before), 1 before.
    """
    seen = np.maximum.accumulate(floor == BF)
    seen_before = np.concatenate([[False], seen[:-1]])
    out = np.where(seen, 0.5, 1.0)
    out[(floor == WF) & seen_before] = 0.0
    return out


def step_costs(arena: Arena, x: np.ndarray, y: np.ndarray, *, dt_s: float,
               scenario: Scenario,
               robot: Khepera4 = KHEPERA4) -> np.ndarray:
    """Eq. 1's summand per step over poses ``x, y`` of shape ``(T + 1,)``.

    Returns
    -------
    ``(T,)`` array: entry ``k - 1`` is ``(1 - sigma_mv (1 - sigma_oa)) sigma_F`` of step
    ``k = 1..T``, with ``sigma_mv`` from the move ``k - 1 -> k`` and ``sigma_oa``, ``sigma_F``
    at pose ``k``.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    mv = np.hypot(np.diff(x), np.diff(y)) / (scenario.V_max_m_s * dt_s)
    mv = np.clip(mv, 0.0, 1.0)
    oa = arena.clearance(x[1:], y[1:], robot_radius_m=robot.body_radius_m,
                         sensor_range_m=scenario.sensor_range_m)
    sF = sigma_F_series(arena.floor_at(x, y))[1:]
    return (1.0 - mv * (1.0 - oa)) * sF


def episode_cost(arena: Arena, x: np.ndarray, y: np.ndarray, *, dt_s: float,
                 scenario: Scenario,
                 robot: Khepera4 = KHEPERA4) -> float:
    """Eq. 1 over poses ``x, y`` of shape ``(T + 1,)``: the mean of :func:`step_costs`."""
    return float(np.mean(step_costs(arena, x, y, dt_s=dt_s, scenario=scenario, robot=robot)))


def episode_labels(arena: Arena, x: np.ndarray, y: np.ndarray, *, dt_s: float,
                   scenario: Scenario, robot: Khepera4 = KHEPERA4) -> EpisodeLabels:
    """The labels ``done``, ``black_seen`` and ``collision`` at poses ``x, y`` of shape ``(T + 1,)``.

    Floor and collision state come from :meth:`pfsm.arena.Arena.floor_at` and
    :meth:`~pfsm.arena.Arena.collision_at` with the scenario's robot radius and sensor range,
    exactly as :mod:`calibrate.classify` classifies a log.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    floor = arena.floor_at(x, y)
    seen = np.maximum.accumulate(floor == BF)
    coll = arena.collision_at(x, y, robot_radius_m=robot.body_radius_m,
                              sensor_range_m=scenario.sensor_range_m)
    return EpisodeLabels(
        t_s=np.arange(x.size) * dt_s,
        done=(floor == WF) & seen,
        black_seen=seen,
        collision=(coll == OC) | (coll == WC),
        step_cost=step_costs(arena, x, y, dt_s=dt_s, scenario=scenario, robot=robot),
    )


def robot_for(scenario: Scenario, robot: Khepera4 = KHEPERA4) -> Khepera4:
    """The robot with the scenario's radius and top speed (the scenario file wins, so the
    physics, the cost and the calibration's classification use the same figures)."""
    changes = {}
    if robot.body_radius_m != scenario.robot_radius_m:
        changes["body_radius_m"] = scenario.robot_radius_m
    if robot.max_wheel_speed_m_s != scenario.V_max_m_s:
        changes["max_wheel_speed_m_s"] = scenario.V_max_m_s
    return robot.with_(**changes) if changes else robot


def build_space(arena: Arena, start: Pose, robot: Khepera4 = KHEPERA4
                ) -> tuple[pymunk.Space, pymunk.Body]:
    """The pymunk space of an arena and the robot's body at ``start``."""
    space = pymunk.Space()
    space.collision_slop = 0.0005  # metres: the default 0.1 would let bodies sink 10 cm
    space.iterations = 10
    sb = space.static_body
    W, H, t = arena.width, arena.height, _WALL_THICKNESS_M
    # thick walls just outside the arena, so their surface is the arena's edge
    walls = [
        pymunk.Segment(sb, (-t, -t), (W + t, -t), t),
        pymunk.Segment(sb, (W + t, -t), (W + t, H + t), t),
        pymunk.Segment(sb, (W + t, H + t), (-t, H + t), t),
        pymunk.Segment(sb, (-t, H + t), (-t, -t), t),
    ]
    shapes: list[pymunk.Shape] = list(walls)
    for d in arena.obstacles:
        shapes.append(pymunk.Circle(sb, d.r, (d.x, d.y)))
    for sh in shapes:
        sh.friction = robot.friction
        sh.elasticity = 0.0
    body = pymunk.Body(robot.mass_kg, pymunk.moment_for_circle(robot.mass_kg, 0, robot.body_radius_m))
    body.position = (start.x_m, start.y_m)
    body.angle = start.theta_rad
    circle = pymunk.Circle(body, robot.body_radius_m)
    circle.friction = robot.friction
    circle.elasticity = 0.0
    space.add(*shapes, body, circle)
    return space, body


def run_episode(fsm: Fsm, seed: int | np.random.SeedSequence | None = None, *,
                scenario: Scenario, robot: Khepera4 = KHEPERA4,
                world: World | None = None, fixed_layout: bool = False,
                horizon_s: float | None = None, record: bool = False,
                labels: bool = False) -> EpisodeResult:
    """Simulate one episode of ``fsm``.

    Parameters
    ----------
    fsm : decoded FSM (any shape).
    seed : seeds the world (unless given) and all sensor and actuator noise.
    world : arena and start pose; default a random one (or the fixed layout).
    horizon_s : episode length, default ``scenario.horizon_s`` (120 s).
    record : keep the trajectory and the raw sensor readings (for logs and pictures).
    labels : compute the chain's labels on every pose (:func:`episode_labels`), for properties.
    """
    robot = robot_for(scenario, robot)
    rng = np.random.default_rng(seed)
    if world is None:
        world = fixed_world(scenario, robot) if fixed_layout else random_world(scenario, rng, robot)
    arena = world.arena
    T = control_steps(scenario.horizon_s if horizon_s is None else horizon_s, robot)
    dT = robot.control_step_s
    noise = rng.standard_normal((T, _NOISE_COLUMNS)).tolist()

    sensors = SensorModel(arena, robot)
    ctrl = Controller(fsm, robot)
    space, body = build_space(arena, world.start, robot)
    target = [0.0, 0.0]  # forward speed (m/s), turn rate (rad/s)

    def velocity_func(b: pymunk.Body, gravity: object, damping: float, dt: float) -> None:
        a = b.angle
        b.velocity = (target[0] * math.cos(a), target[0] * math.sin(a))
        b.angular_velocity = target[1]

    default_velocity = pymunk.Body.update_velocity
    contact_mode = False  # whether pymunk calls velocity_func (a Python callback, ~5 us)

    vmax = robot.max_wheel_speed_m_s
    axle = robot.axle_m
    wn = robot.wheel_noise_rel
    r = robot.body_radius_m
    n_contact = robot.contact_substeps
    n_free = robot.physics_substeps
    dt_contact = dT / n_contact
    substeps_per_m_s = dT / robot.contact_step_m
    dt_free = dT / n_free
    margin = 0.005  # metres of extra clearance before we trust a single free step

    x, y = world.start.x_m, world.start.y_m
    theta = world.start.theta_rad
    xs = [x]
    ys = [y]
    ths = [theta]
    beh_ids = ctrl.behavior_ids
    behaviors = []
    states = []
    irs: list[list[float]] = []
    grounds: list[list[float]] = []
    min_gap = math.inf
    cos = math.cos
    sin = math.sin
    for k in range(T):
        c = cos(theta)
        s = sin(theta)
        row = noise[k]
        ir = sensors.ir(x, y, c, s, row[0:8])
        ground = sensors.ground(x, y, c, s, row[16:20])
        q = ctrl.decide(ir, ground)
        light = sensors.light(x, y, c, s, row[8:16]) if ctrl.behaviors[q].needs_light else None
        vl, vr = ctrl.behaviors[q].wheels(ir, light)
        if vl != 0.0:
            vl *= 1.0 + wn * row[20]
            vl = vmax if vl > vmax else (-vmax if vl < -vmax else vl)
        if vr != 0.0:
            vr *= 1.0 + wn * row[21]
            vr = vmax if vr > vmax else (-vmax if vr < -vmax else vr)
        v = 0.5 * (vl + vr)
        target[0] = v
        target[1] = (vr - vl) / axle
        if record:
            behaviors.append(beh_ids[q])
            states.append(q)
            irs.append(ir)
            grounds.append(ground)
        # the rim's gap to the nearest wall or obstacle (found by the infrared rays) decides
        # the sub-stepping
        gap = sensors.gap
        if gap < min_gap:
            min_gap = gap
        if gap > abs(v) * dT + margin:
            if contact_mode:
                body.velocity_func = default_velocity
                contact_mode = False
            body.velocity = (v * c, v * s)
            body.angular_velocity = target[1]
            for _ in range(n_free):
                space.step(dt_free)
        else:
            if not contact_mode:
                body.velocity_func = velocity_func
                contact_mode = True
            # enough sub-steps that the body travels at most contact_step_m per sub-step
            n = int(abs(v) * substeps_per_m_s) + 1
            if n <= n_contact:
                for _ in range(n_contact):
                    space.step(dt_contact)
            else:
                dt_n = dT / n
                for _ in range(n):
                    space.step(dt_n)
        x, y = body.position
        theta = body.angle
        xs.append(x)
        ys.append(y)
        ths.append(theta)

    xa = np.asarray(xs)
    ya = np.asarray(ys)
    cost = episode_cost(arena, xa, ya, dt_s=dT, scenario=scenario, robot=robot)
    floor = arena.floor_at(xa, ya)
    black = np.flatnonzero(floor == BF)
    black_step = int(black[0]) if black.size else None
    white_step = None
    if black_step is not None:
        white = np.flatnonzero(floor[black_step:] == WF)
        white_step = int(white[0]) + black_step if white.size else None
    # the deepest penetration, over the final pose too
    gaps = np.minimum(arena.obstacle_distance(xa, ya), arena.wall_distance(xa, ya)) - r
    max_overlap = float(max(0.0, -min(float(gaps.min()), min_gap)))
    max_speed = float(np.hypot(np.diff(xa), np.diff(ya)).max() / dT) if T else 0.0
    traj = None
    if record:
        traj = Trajectory(
            t_s=np.arange(T + 1) * dT,
            x_m=xa,
            y_m=ya,
            theta_rad=np.arctan2(np.sin(ths), np.cos(ths)),  # wrapped to (-pi, pi]
            behavior=np.asarray(behaviors, dtype=np.int8),
            fsm_state=np.asarray(states, dtype=np.int16),
            ir=np.asarray(irs),
            ground=np.asarray(grounds) * 1023.0,
        )
    marks = (episode_labels(arena, xa, ya, dt_s=dT, scenario=scenario, robot=robot)
             if labels else None)
    return EpisodeResult(cost, world, T, dT, black_step, white_step, max_overlap, max_speed, traj,
                         marks)
