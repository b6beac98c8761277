"""Parameter files with a rate model and response surfaces, made without pymunk."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pfsm.kernels import step_cost_table
from pfsm.params import params_from_scenario
from pfsm.percepts import COLLISIONS, FLOORS, PerceptSpace
from pfsm.ratemodel import RateModel
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import (
    BEHAVIOR_INPUTS,
    INPUTS,
    UNSEEN_LEVEL,
    ResponseSurfaces,
    Surface,
    features,
)

NAMES = [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(15)]


def rate_model(seed: int = 0) -> RateModel:
    """A random rate model with contexts over the 15 joint states, a calibrated cost table."""
    rng = np.random.default_rng(seed)
    space = PerceptSpace([s // 5 for s in range(15)], [s % 5 for s in range(15)], NAMES,
                         ("own", "switched", "start"), 1, 2)
    R = rng.exponential(0.5, (3, 3, 15, 15)) * (rng.random((3, 3, 15, 15)) < 0.3)
    R[2] = 0.0
    cost = np.array(step_cost_table(params_from_scenario(DEFAULT_SCENARIO)))
    cost = np.clip(cost + rng.normal(0, 0.02, cost.shape), 0, 1)
    cost[rng.random(cost.shape) < 0.3] = np.nan  # some cells analytic
    return RateModel(space, R, 0, cost, "rates")


def surfaces(seed: int = 0, scale: float = 0.3, scenario=DEFAULT_SCENARIO,
             levels: bool = False) -> ResponseSurfaces:
    """Degree-2 surfaces with random coefficients for every move, cell and speed (with
    ``levels``, every rate surface also has a design rate per context, some of them a context
    the design never saw)."""
    rng = np.random.default_rng(seed + 100)
    lrng = np.random.default_rng(seed + 200)

    def surf(b: str, link: str, s: float = scale) -> Surface:
        names = BEHAVIOR_INPUTS[b]
        m = features(np.zeros(len(names)), 2)[0].size
        return Surface(names, 2, rng.normal(0, s, m), None, link)

    rates = {(b, s, t): surf(b, "log") for b in ("BB", "LF") for s in NAMES for t in NAMES
             if s != t}
    if levels:
        for k, sf in rates.items():
            lv = np.log(lrng.exponential(0.3, 3))
            lv[lrng.random(3) < 0.3] = UNSEEN_LEVEL  # no events in that context
            # tight bounds, so that some moves are read clamped
            rates[k] = Surface(sf.inputs, sf.degree, sf.coef, None, "log", levels=lv,
                               bounds=(sf.coef[0] - 0.3, sf.coef[0] + 0.3))
    cost = {(b, f, c, m): surf(b, "identity", 0.05) for b in ("BB", "LF") for f in range(3)
            for c in range(5) for m in range(2)}
    speeds = {b: surf(b, "log", 0.1) for b in ("BB", "LF")}
    return ResponseSurfaces(inputs=INPUTS, rates=rates, step_cost=cost, speeds=speeds,
                            scenario=scenario.base(), parameter_layout=(2, 1),
                            design={"method": "synthetic", "points": []})


def write(path: Path, seed: int = 0, *, with_surfaces: bool = True, scenario=DEFAULT_SCENARIO,
          levels: bool = False) -> Path:
    """A parameter file: the scenario's Table IV numbers, a rate model and its surfaces."""
    data = {
        "logs": [f"synthetic:{seed}"],
        "speeds": {"BB": scenario.v_BB_m_s, "LF": scenario.v_LF_m_s},
        "delays": {"T_OS_NO_BB": scenario.T_OS_NO_BB_s, "T_OC_NO_LF": scenario.T_OC_NO_LF_s,
                   "T_WF_GF_BB": 10.0, "T_BF_GF_BB": 7.5, "E_dist_LF": scenario.E_dist_LF_m},
        "probabilities": {},
        "dt_s": 0.1,
        "rate_model": rate_model(seed).to_dict(),
    }
    if with_surfaces:
        data["surfaces"] = surfaces(seed, scenario=scenario, levels=levels).to_dict()
    path.write_text(json.dumps(data))
    return path
