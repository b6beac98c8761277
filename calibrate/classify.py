"""Perceptual state of every sample from its pose and the arena's geometry.

The floor state comes from :meth:`pfsm.arena.Arena.floor_at`, the collision state from
:meth:`~pfsm.arena.Arena.collision_at` and the proximity ``sigma_oa`` from
:meth:`~pfsm.arena.Arena.clearance`, with the scenario's robot radius and sensor range: exactly
the classification the microscopic model and the simulator's cost assume, so calibrated
probabilities describe the same states the chain moves between.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from pfsm.arena import Arena
from pfsm.scenario import Scenario

__all__ = ["classify"]


def classify(samples: pd.DataFrame, arenas: Mapping[str, Arena],
             scenario: Scenario) -> pd.DataFrame:
    """Add the columns ``f`` (floor code), ``c`` (collision code) and ``sigma_oa`` (proximity).

    Parameters
    ----------
    samples : pandas.DataFrame
        Rows with ``x``, ``y`` (metres) and ``arena_key`` naming an entry of ``arenas``.
    arenas : Mapping[str, Arena]
    scenario : Scenario
        Gives ``robot_radius_m`` and ``sensor_range_m``.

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
    keys = out["arena_key"].to_numpy()
    x = out["x"].to_numpy(float)
    y = out["y"].to_numpy(float)
    for key in pd.unique(keys):
        rows = keys == key
        arena = arenas[key]
        f[rows] = arena.floor_at(x[rows], y[rows])
        c[rows] = arena.collision_at(x[rows], y[rows], robot_radius_m=scenario.robot_radius_m,
                                     sensor_range_m=scenario.sensor_range_m)
        prox[rows] = arena.clearance(x[rows], y[rows], robot_radius_m=scenario.robot_radius_m,
                                     sensor_range_m=scenario.sensor_range_m)
    out["f"] = f
    out["c"] = c
    out["sigma_oa"] = prox
    return out
