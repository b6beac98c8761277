"""Perceptual state of every sample from its pose and the arena's geometry.

The floor state comes from :meth:`pfsm.arena.Arena.floor_at` under the robot's centre (what
eq. 1's ``sigma_F`` reads) and the proximity ``sigma_oa`` from
:meth:`~pfsm.arena.Arena.clearance` (eq. 1's ``sigma_oa``).  The collision state is, by
default, what the controller's "obstacle in range" reads (``sensing="rays"``,
:meth:`~pfsm.arena.Arena.collision_seen_at`): an obstacle or wall within the sensing distance
along one of the robot's infrared rays — the distance at which the noise-free reading crosses
the conditions' default threshold (0.088 m for 0.25) — and a collision when the rim touches.
Measured on pymunk logs, a wall beside the robot that no ray faces is in range by distance in
two thirds of light following's time, while the controller never sees it, so the chain's FSM
would switch where the robot's does not (``docs/calibration.md``).  ``sensing="distance"`` is
the classification by distance in every direction (:meth:`~pfsm.arena.Arena.collision_at`).

The floor is, by default, the colour under the centre (``floor="centre"``, eq. 1's truth).
``floor="sensors"`` is what the controller's floor conditions read: a colour once all four
ground sensors lie on it, the previous one while they straddle an edge (the sensors sit 2 to
6 cm ahead of the centre, so a robot stopped as soon as they read black may never have its
centre on black).  ``f_truth`` always holds the colour under the centre.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pfsm.arena import Arena
from pfsm.errors import InvalidLog
from pfsm.scenario import Scenario

__all__ = ["SENSING_RULES", "FLOOR_RULES", "sensing_distance_m", "classify"]

SENSING_RULES = ("rays", "distance")
FLOOR_RULES = ("centre", "sensors")


def sensing_distance_m(threshold: float | None = None) -> float:
    """Where the noise-free infrared reading crosses ``threshold`` (of 1023), by default the
    default threshold of "obstacles in range" (Table II condition 3)."""
    from pfsm.grammar import CONDITIONS
    from pfsm.sim.robot import IR_MAX_VALUE
    from pfsm.sim.sensors import ir_distance

    p = CONDITIONS[3].defaults[0] if threshold is None else threshold
    return ir_distance(p * IR_MAX_VALUE)


def _sensor_floor(arena: Arena, x: np.ndarray, y: np.ndarray, theta: np.ndarray,
                  run: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The floor the four ground sensors agree on, held while they disagree (per run)."""
    from pfsm.sim.robot import KHEPERA4

    c, s = np.cos(theta), np.sin(theta)
    under = np.stack([arena.floor_at(x + c * fx - s * fy, y + s * fx + c * fy)
                      for fx, fy in KHEPERA4.ground_sensors_xy_m], axis=1)
    agree = (under == under[:, :1]).all(axis=1)
    first = np.r_[True, run[1:] != run[:-1]]
    value = np.where(agree, under[:, 0], -1)
    value = np.where(first & ~agree, centre, value)  # a run starts from what lies under it
    idx = np.where(value >= 0, np.arange(value.size), 0)
    np.maximum.accumulate(idx, out=idx)  # forward fill within the (contiguous) runs
    return value[idx].astype(np.int8)


def classify(samples: pd.DataFrame, arenas: Mapping[str, Arena],
             scenario: Scenario, *, sensing: str = "rays", floor: str = "centre",
             sensing_m: float | None = None) -> pd.DataFrame:
    """Add the columns ``f`` (floor code), ``c`` (collision code) and ``sigma_oa`` (proximity).

    Parameters
    ----------
    samples : pandas.DataFrame
        Rows with ``x``, ``y`` (metres), ``theta`` (radians; needed by ``sensing="rays"``) and
        ``arena_key`` naming an entry of ``arenas``.
    arenas : Mapping[str, Arena]
    scenario : Scenario
        Gives ``robot_radius_m`` and ``sensor_range_m``.
    sensing : {"rays", "distance"}
        How the collision state's "in range" is read (module docstring).
    floor : {"centre", "sensors"}
        Which floor ``f`` holds (module docstring; ``f_truth`` is always the centre's).
    sensing_m : float, optional
        With ``sensing="rays"``: the sensing distance (default :func:`sensing_distance_m`, the
        default threshold's); an FSM whose in-range threshold is ``p`` reads
        ``sensing_distance_m(p)``.

    Returns
    -------
    pandas.DataFrame
        A copy of ``samples`` with ``f`` (int8, GF/BF/WF), ``c`` (int8, NO/OS/OC/WS/WC) and
        ``sigma_oa`` (float in [0, 1], 0 out of sensor range).
    """
    out = samples.copy()
    n = len(out)
    f = np.zeros(n, dtype=np.int8)
    c = np.zeros(n, dtype=np.int8)
    prox = np.zeros(n, dtype=float)
    if sensing not in SENSING_RULES:
        raise InvalidLog(f"sensing = {sensing!r}; allowed: {', '.join(SENSING_RULES)}")
    if floor not in FLOOR_RULES:
        raise InvalidLog(f"floor = {floor!r}; allowed: {', '.join(FLOOR_RULES)}")
    f_truth = np.zeros(n, dtype=np.int8)
    runs = out["run"].to_numpy() if "run" in out.columns else np.zeros(n)
    keys = out["arena_key"].to_numpy()
    x = out["x"].to_numpy(float)
    y = out["y"].to_numpy(float)
    theta = out["theta"].to_numpy(float) if sensing == "rays" or floor == "sensors" else None
    if sensing == "rays":
        from pfsm.sim.robot import KHEPERA4

        angles = np.asarray(KHEPERA4.ir_angles_rad)
        reach = sensing_distance_m() if sensing_m is None else float(sensing_m)
    codes, uniques = pd.factorize(keys)
    order = np.argsort(codes, kind="stable")
    bounds = np.searchsorted(codes[order], np.arange(len(uniques) + 1))
    for k, key in enumerate(uniques):  # one arena at a time, its rows found once
        rows = order[bounds[k]:bounds[k + 1]]
        arena = arenas[key]
        f_truth[rows] = arena.floor_at(x[rows], y[rows])
        if floor == "sensors":
            f[rows] = _sensor_floor(arena, x[rows], y[rows], theta[rows], runs[rows], f_truth[rows])
        else:
            f[rows] = f_truth[rows]
        if sensing == "rays":
            c[rows] = arena.collision_seen_at(x[rows], y[rows], theta[rows],
                                              ray_angles_rad=angles,
                                              robot_radius_m=scenario.robot_radius_m,
                                              sensing_m=reach)
        else:
            c[rows] = arena.collision_at(x[rows], y[rows], robot_radius_m=scenario.robot_radius_m,
                                         sensor_range_m=scenario.sensor_range_m)
        prox[rows] = arena.clearance(x[rows], y[rows], robot_radius_m=scenario.robot_radius_m,
                                     sensor_range_m=scenario.sensor_range_m)
    out["f"] = f
    out["f_truth"] = f_truth
    out["c"] = c
    out["sigma_oa"] = prox
    return out
