"""Scoring whole vectors against pymunk means: the errors, the noise floor and the ceiling a
perfect model would reach, on means given through the cache (no simulation)."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import spearmanr

from calibrate.fullpanel import full_panel, validate_full
from pfsm.params import load_params
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import load_surfaces
from tests.pfsm import surface_files


def _score(tmp_path, se: float):
    path = surface_files.write(tmp_path / "P.json")
    params = load_params(path, scenario=DEFAULT_SCENARIO)
    surf = load_surfaces(path, scenario=DEFAULT_SCENARIO)
    vectors = full_panel(surf, params, 6, seed=3)
    means = np.linspace(0.2, 0.8, len(vectors))
    cache = {" ".join(f"{x:.10g}" for x in v) + "|10|3": (float(m), se)
             for v, m in zip(vectors, means)}
    res = validate_full(params, surf, vectors, episodes=10, seed=3,
                        scenario=DEFAULT_SCENARIO, sim_cache=cache)
    return res, means


def test_scores_and_noise_limits_of_a_cached_panel(tmp_path):
    res, means = _score(tmp_path, 0.01)
    micro = np.array([e.micro for e in res.entries])
    assert math.isclose(res.mae, float(np.mean(np.abs(micro - means))))
    assert math.isclose(res.spearman, float(spearmanr(micro, means)[0]))
    assert math.isclose(res.noise_floor, math.sqrt(2 / math.pi) * 0.01)
    # means 0.12 apart against a standard error of 0.01: a perfect model ranks them right
    assert res.spearman_noise_ceiling == 1.0
    loose, _ = _score(tmp_path, 0.2)
    assert loose.spearman_noise_ceiling < 0.95
    assert "spearman_noise_ceiling" in loose.to_dict()
