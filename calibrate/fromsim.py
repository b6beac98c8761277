"""Calibration from the pymunk simulator in one go: simulate, log, calibrate.

The controllers are the single-behaviour FSMs (Braitenberg, light following and stop alone) and
two that switch, because some quantities are only seen after a switch: ``LF->BB`` (light
following until something is in range, then Braitenberg until nothing is) shows collisions and
wall contacts entered under light following and left under Braitenberg, and light following
started next to an obstacle or a wall; the manual FSM of Fig. 2 (Braitenberg until black, then
light following) shows light following started from black floor anywhere in the arena.

The episodes are written as a Parquet log in the schema of ``docs/cli.md`` with one arena file per run
(into ``log_dir``, or a temporary folder), and that log goes through exactly the code path of
``pfsm calibrate --log``.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidLog
from pfsm.percepts import FLOORS
from pfsm.scenario import Scenario
from pfsm.seeding import child_seed, resolve_seed

from .design import DESIGN_EPISODES, DESIGN_POINTS, contexts_rule
from .logs import read_logs
from .pipeline import calibrate_logset
from .result import CalibrationResult
from .simlog import CONTROLLERS, PAIR_CONTROLLER, PAIR_RULES, controller_vector, simulated_log
from .stats import clopper_pearson

__all__ = ["CONTROLLERS", "DESIGN_POINTS", "DESIGN_EPISODES", "controller_vector",
           "simulated_log", "calibrate_from_sim", "contexts_rule", "surfaces_of"]


def start_distribution(scenario: Scenario, samples: int, seed: int) -> dict:
    """The start distribution of the simulator's own start rule, drawn ``samples`` times.

    The simulator places the robot clear of walls and obstacles, so it starts on black more
    often than the area ratio says (about 20 % against 14 %); a few hundred logged runs know
    that share only to within several points, while the rule itself can be sampled without
    simulating.  Returns the ``initial`` block of the parameter file.
    """
    from pfsm.sim.robot import KHEPERA4
    from pfsm.sim.world import random_world

    floors = np.zeros(3, dtype=np.int64)
    start_f, hit_m, hit_wall = [], [], []
    angles = np.asarray(KHEPERA4.ir_angles_rad)
    for i in range(samples):
        world = random_world(scenario, child_seed(seed, 9, i))
        p = world.start
        f = int(world.arena.floor_at(p.x_m, p.y_m))
        floors[f] += 1
        d, wall = world.arena.ray_hits(p.x_m, p.y_m, p.theta_rad, ray_angles_rad=angles,
                                       robot_radius_m=scenario.robot_radius_m,
                                       max_range_m=KHEPERA4.ir_max_range_m)
        start_f.append(f)
        hit_m.append(float(d[0]))
        hit_wall.append(bool(wall[0]))
    share = {FLOORS[f]: float(floors[f] / samples) for f in range(3)}
    return {
        "P_i": share,
        "collision": {"NO": 1.0},
        "in_range": _in_range(np.array(start_f), np.array(hit_m), np.array(hit_wall), samples),
        "intervals": {"P_i": {FLOORS[f]: list(clopper_pearson(int(floors[f]), samples))
                              for f in range(3)}},
        "runs": int(samples),
        "source": f"pymunk start rule, {samples} worlds",
    }


#: The sensing distances at which ``initial.in_range`` records what a start has in range (m).
IN_RANGE_GRID_M = np.round(np.arange(0.0, 0.2001, 0.002), 3)


def _in_range(f: np.ndarray, hit_m: np.ndarray, wall: np.ndarray, samples: int) -> dict:
    """``initial.in_range`` (:class:`pfsm.start.StartRange`): per start floor, the share of
    starts whose nearest hit along a ray lies within each grid distance, by obstacle or wall
    (as the calibration classifies "in range": a ray's hit within the sensing distance)."""
    from pfsm.start import StartRange

    shares = np.zeros((2, 3, IN_RANGE_GRID_M.size))
    for fl in range(3):
        on = f == fl
        if not on.any():
            continue
        within = hit_m[on][:, None] <= IN_RANGE_GRID_M[None, :]
        shares[0, fl] = (within & ~wall[on][:, None]).mean(axis=0)
        shares[1, fl] = (within & wall[on][:, None]).mean(axis=0)
    return StartRange(IN_RANGE_GRID_M, shares, f"pymunk start rule, {samples} worlds").to_dict()


def calibrate_from_sim(*, episodes: int = 20, seed: int = 0,
                       scenario: Scenario, workers: int = 1,
                       log_dir: str | Path | None = None,
                       progress: Callable[[int, int], None] | None = None,
                       replicates: int = 1000, first_black: bool = False, model: str = "rates",
                       allow_fallback: bool = False, start_samples: int = 20_000,
                       surfaces: bool = True, design_points: int = DESIGN_POINTS,
                       design_episodes: int = DESIGN_EPISODES, design_method: str = "lhs",
                       design_dir: str | Path | None = None, executor: Any = None,
                       design_progress: Callable[[int, int], None] | None = None,
                       design_corners: bool = True, lag: str = "centre",
                       pair: str = "none") -> CalibrationResult:
    """Simulate, log and calibrate (``pfsm calibrate --from-sim``).

    Parameters
    ----------
    episodes : int
        Episodes per controller (stop gets a fifth of them).
    seed : int
        Seeds the simulation and the bootstrap.
    log_dir : path, optional
        Keep the log and arena files there (default: a temporary folder, removed after).
    model, allow_fallback, lag : str, bool, str
        As :func:`calibrate.pipeline.calibrate_logs`.
    pair : str
        A rule of :data:`calibrate.simlog.PAIR_RULES`: ``bb-lf`` also simulates the controller
        that alternates Braitenberg and light following every control step
        (:data:`calibrate.simlog.PAIR_CONTROLLER`), at the defaults and at every design point,
        so the file has the pair's rates and their surfaces; ``none`` leaves it out.
    start_samples : int
        Worlds drawn from the simulator's start rule for the start distribution ``initial``
        (0: the logged runs' own first samples, a few hundred at most).
    surfaces : bool
        Also fit the response surfaces (:mod:`calibrate.surfaces`) on a space-filling design
        of ``design_points`` points (``design_method``: ``lhs`` or ``sobol``) with
        ``design_episodes`` episodes per controller and point, each point kept in
        ``design_dir`` (resumable; a temporary folder without it); with ``design_corners``,
        half of the box's corners too (:func:`calibrate.design.corner_points`).
    executor : optional
        Anything with a ``concurrent.futures``-style ``map`` (a Dask client's) for the episodes,
        instead of ``workers`` local processes.
    """
    if pair not in PAIR_RULES:
        raise InvalidLog(f"pair = {pair!r}; allowed: {', '.join(PAIR_RULES)}")
    start = time.perf_counter()
    seed = resolve_seed(seed)
    controllers = {**CONTROLLERS, **(PAIR_CONTROLLER if pair == "bb-lf" else {})}
    initial = start_distribution(scenario, start_samples, seed) if start_samples else None
    tmp = None
    if log_dir is None:
        tmp = tempfile.TemporaryDirectory(prefix="pfsm-calibrate-")
        folder = Path(tmp.name)
    else:
        folder = Path(log_dir)
    try:
        log, provenance = simulated_log(folder, episodes=episodes, seed=seed, scenario=scenario,
                                        workers=workers, progress=progress, executor=executor,
                                        controllers=controllers)
        logset = read_logs(log, None, min_duration_s=scenario.dt_micro_s)
        result = calibrate_logset(logset, scenario=scenario, rng=seed, replicates=replicates,
                                  first_black=first_black, model=model,
                                  allow_fallback=allow_fallback, initial=initial, lag=lag)
    finally:
        if tmp is not None:
            tmp.cleanup()
    surf = None
    if surfaces:
        surf = surfaces_of(result.rate_fit, scenario=scenario, points=design_points,
                           episodes=design_episodes, method=design_method, seed=seed,
                           workers=workers, executor=executor, folder=design_dir,
                           progress=design_progress, corners=design_corners,
                           pair=result.rate_fit is not None
                           and result.rate_fit.model.pair_rates is not None)
        provenance["design"] = {"points": design_points, "episodes": design_episodes,
                                "method": design_method,
                                "corners": surf.design.get("corners", 0),
                                "wall_seconds": surf.design.get("wall_seconds")}
    logs = (f"pymunk:seed={seed},episodes={episodes}" if log_dir is None else str(log),)
    return CalibrationResult(**{**result.__dict__, "logs": logs, "extra": provenance,
                                "surfaces": surf, "wall_seconds": time.perf_counter() - start})


def surfaces_of(rate_model: Any, *, scenario: Scenario, points: int = 12, episodes: int = 8,
                method: str = "lhs", seed: int = 0, workers: int = 1, executor: Any = None,
                folder: str | Path | None = None,
                progress: Callable[[int, int], None] | None = None,
                corners: bool = True, pair: bool = False) -> Any:
    """The response surfaces of a calibration whose rate model is ``rate_model`` (its context
    rule is the design's), from a space-filling design in pymunk (with ``pair``, the
    Braitenberg / light-following pair's too)."""
    from .surfaces import calibrate_surfaces

    return calibrate_surfaces(scenario=scenario, contexts=contexts_rule(rate_model),
                              points=points, episodes=episodes, method=method, seed=seed,
                              workers=workers, executor=executor, folder=folder,
                              progress=progress, corners=corners, pair=pair).surfaces
