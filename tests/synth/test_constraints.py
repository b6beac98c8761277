"""Requirements in synthesis: Deb's feasibility rule, the constrained approaches, the reports."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidProperty, Unsatisfiable
from pfsm.grammar import DEFAULT_SHAPE, complete, decode
from pfsm.params import params_from_scenario
from pfsm.requirements import evaluate_requirement
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import specialise
from synth.approaches import run_approach
from synth.campaign import CampaignSettings, run_campaign
from synth.constraints import Requirements, deb_key
from synth.pso_ocba import PsoOcbaSettings, minimize_pso_ocba
from synth.screen import Screen
from tests.synth.tiny import tiny

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
DONE_885 = 'P>=0.885 [ F<=1201 "done" ]'
BLACK = 'P>=0.3 [ F<=201 "black_seen" ]'  # readable on 20 s episodes


def test_deb_key_orders_feasible_first_then_violation_then_cost():
    items = [(0.2, 0.1), (0.0, 0.9), (0.0, 0.3), (0.05, 5.0), (0.05, 0.2)]
    order = sorted(items, key=lambda vc: deb_key(*vc))
    assert order == [(0.0, 0.3), (0.0, 0.9), (0.05, 0.2), (0.05, 5.0), (0.2, 0.1)]


def _sphere(X, seeds):
    noise = np.array([np.random.default_rng(int(s)).normal(0, 0.01) for s in seeds])
    return (np.asarray(X) ** 2).sum(axis=1) + noise


def test_the_feasibility_rule_steers_a_swarm_to_the_constrained_optimum():
    settings = PsoOcbaSettings(max_evaluations=1600, n_particles=8)
    bounds = ([-3.0, -3.0], [3.0, 3.0])
    free = minimize_pso_ocba(_sphere, bounds, settings=settings, rng=2)
    assert np.abs(free.x).max() < 0.3
    # x0 >= 1 (violation 1 - x0 outside): optimum (1, 0) on the boundary
    held = minimize_pso_ocba(_sphere, bounds, settings=settings, rng=2,
                             violation=lambda x: max(0.0, 1.0 - float(x[0])))
    # feasible, on the boundary, near the constrained optimum's cost 1 (a feasible corner: 18)
    assert 1.0 <= held.x[0] < 1.05 and held.fun < 1.5


def test_the_screen_picks_the_best_feasible_candidate():
    def cost(X, seeds):
        return np.array([0.1, 0.5, 0.3, 0.2])[X[:, 0].astype(int)]

    scr = Screen(np.arange(4, dtype=float)[:, None], cost, 8, 0, violations=[0.1, 0, 0, 0.01])
    scr.step()
    assert scr.best == 2  # 0 and 3 are cheaper but infeasible
    scr = Screen(np.arange(4, dtype=float)[:, None], cost, 8, 0, violations=[0.1, 0.2, 0.3, 0.01])
    scr.step()
    assert scr.best == 3  # nothing feasible: least violation


def test_requirements_are_exact_on_the_whole_vector_and_cached_per_vector():
    reqs = Requirements([DONE_885], PRIOR, DEFAULT_SHAPE)
    v = complete([2, 1, 1, 0, 0, 2, 0, 1])
    want = evaluate_requirement(DONE_885, build_chain(decode(v), PRIOR)).value
    assert reqs.results(v)[0].value == want and reqs.violation(v) == 0.0
    assert reqs.results(v.copy()) is reqs.results(v)
    w = v.copy()
    w[8:] = 0.9  # another continuous part: its conditions read at other thresholds
    fsm = decode(w)
    own = evaluate_requirement(DONE_885, build_chain(fsm, specialise(PRIOR, None, fsm).params))
    assert reqs.results(w)[0].value == pytest.approx(own.value, abs=1e-15)
    assert abs(reqs.results(w)[0].value - want) > 1e-3
    assert reqs.violation(complete([2, 1, 1, 0, 2, 4, 0, 6])) > 0
    with pytest.raises(InvalidProperty):
        Requirements(['P>=0.9 [ F "dne" ]'], PRIOR, DEFAULT_SHAPE)


def test_a3x_with_requirements_ranks_only_feasible_structures(tmp_path):
    res = run_approach("A3x", seed=1, out=tmp_path / "run", requirements=[DONE_885, BLACK],
                       require_episodes=4, params=PRIOR, **tiny("A3x"))
    reqs = Requirements([DONE_885], PRIOR, DEFAULT_SHAPE)
    assert reqs.violation(res.vector) == 0.0
    out = res.to_dict()
    assert [c["property"] for c in out["constraints"]] == [DONE_885, BLACK]
    done, black = out["constraints"]
    assert done["satisfied"] and done["micro"] >= 0.885
    assert done["storm_difference"] < 1e-10 and done["submicro"] is None  # 20 s episodes
    assert black["episodes"] == 4 and len(black["submicro"]) == 2
    assert black["submicro"][0] <= black["submicro_estimate"] <= black["submicro"][1]
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert config["requirements"] == [DONE_885, BLACK]
    stage = json.loads((tmp_path / "run" / "result.json").read_text())["constraints"]
    assert stage == json.loads(json.dumps(out["constraints"]))
    # resuming the finished run gives the same result
    again = run_approach("A3x", seed=1, out=tmp_path / "run", requirements=[DONE_885, BLACK],
                         require_episodes=4, resume=True, params=PRIOR, **tiny("A3x"))
    assert again.to_dict()["constraints"] == out["constraints"]


def test_a3x_stops_when_no_fsm_of_the_shape_can_meet_a_requirement():
    with pytest.raises(Unsatisfiable, match=r"the best reaches 0\.88896"):
        run_approach("A3x", seed=1, requirements=['P>=0.9 [ F<=1201 "done" ]'], params=PRIOR,
                     **tiny("A3x"))


def test_runs_without_requirements_are_unchanged(tmp_path):
    res = run_approach("A3x", seed=1, out=tmp_path / "run", **tiny("A3x"))
    assert "constraints" not in res.to_dict()
    config = json.loads((tmp_path / "run" / "config.json").read_text())
    assert "requirements" not in config
    ckpt = json.loads((tmp_path / "run" / "checkpoint.json").read_text())
    assert "requirements" not in json.dumps(ckpt["config"])
    assert "requirements" not in CampaignSettings().to_dict()


def test_a_campaign_reports_the_constraints_of_its_best(tmp_path):
    settings = CampaignSettings(preset="quick", repetitions=1, approaches=("A3x",), seed=3,
                                reeval_episodes=3, fixed_layout_episodes=1, horizon_s=4.0,
                                requirements=(DONE_885, 'P>=0.1 [ F<=41 "black_seen" ]'))
    run_campaign(tmp_path, settings, workers=1, progress=False, log=lambda _msg: None)
    best = json.loads((tmp_path / "best.json").read_text())
    for label in ("manual", "A3x"):
        c = best[label]["constraints"]
        assert [x["property"] for x in c] == list(settings.requirements)
        assert c[1]["episodes"] == 3 and c[1]["submicro"] is not None
    assert best["A3x"]["constraints"][0]["satisfied"] is True
    assert best["manual"]["constraints"][0]["satisfied"] is False  # 0.856 < 0.885
    with pytest.raises(InvalidProperty):
        CampaignSettings(requirements=('P>=2 [ F "done" ]',))
