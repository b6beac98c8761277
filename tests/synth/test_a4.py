"""A4: its stages and what flows between them, reproducible, resumable after a crash, the same
on local processes and on Dask, and calibrating its surfaces when the parameters lack them."""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.errors import SynthesisError
from pfsm.grammar import DEFAULT_SHAPE, canonical_discrete, decode
from pfsm.scenario import DEFAULT_SCENARIO
from synth.approaches import run_approach
from synth.presets import resolve_stages
from tests.pfsm import surface_files
from tests.synth.tiny import Crash, crash_after_saves, tiny


@pytest.fixture(scope="module")
def pfile(tmp_path_factory):
    return str(surface_files.write(tmp_path_factory.mktemp("a4") / "P.json"))


def _same(a, b):
    assert a.vector.tolist() == b.vector.tolist()
    assert a.cost == b.cost and a.evaluations == b.evaluations
    assert [h["best_cost"] for h in a.history] == [h["best_cost"] for h in b.history]


def test_presets():
    st = resolve_stages("A4", "paper")
    assert [s.name for s in st] == ["calibrate", "discrete", "full", "screen", "continuous"]
    assert [s.kind for s in st] == ["calibrate", "rank", "mdpso-full", "screen", "pso"]
    # quick's 100 pymunk evaluations all go to the screen
    quick = resolve_stages("A4", "quick")
    assert [s.kind for s in quick] == ["calibrate", "rank", "mdpso-full", "screen"]
    assert [s.model_prior for s in quick] == [False, False, False, True]
    assert [s.polish for s in quick] == [0, 0, 40, 0]
    assert [s.descent for s in quick] == [0, 0, 100, 0]
    assert "polish" not in resolve_stages("A3x", "quick")[1].to_dict()
    assert "descent" not in resolve_stages("A3x", "quick")[1].to_dict()
    assert "model_prior" not in resolve_stages("A3x", "quick")[1].to_dict()
    assert sum(s.budget for s in quick if s.level == "submicro") == 100
    with pytest.raises(SynthesisError, match="calibrate"):
        resolve_stages("A4", budget={"calibrate": 3})


def test_stages_hand_on_whole_designs(pfile, tmp_path):
    res = run_approach("A4", seed=3, params_file=pfile, out=tmp_path, **tiny("A4"))
    names = [s["name"] for s in res.stages]
    assert names == ["calibrate", "discrete", "full", "screen"]
    assert res.evaluations["submicro"] == 12
    decode(res.vector)
    import json

    done = json.loads((tmp_path / "checkpoint.json").read_text())["state"]["done"]
    assert done[0]["reused"] and done[0]["episodes"] == 0
    full, screen = done[2], done[3]
    assert screen["candidates"] == full["top_full"][: len(screen["candidates"])]
    # the screen chooses by the model-aided estimates, each candidate's exact cost included
    k = len(screen["candidates"])
    prior = screen["model_prior"]
    assert prior["model_costs"] == full["top_costs"][:k]
    assert len(prior["common_means"]) == k  # the pymunk means read over common episodes
    assert screen["cost"] == min(prior["estimates"]) == res.search_cost
    assert screen["vector"] == screen["candidates"][int(np.argmin(prior["estimates"]))]
    # the swarm's designs read one parameter set per behaviour, within the design box
    v = np.asarray(full["vector"])
    assert 0.1 <= v[8] <= 1.0
    # its best distinct designs are descended and polished on the model, never above where
    # they started, best first, one design per structure, paid from the stage's budget
    pol = full["polish"]
    assert 1 <= pol["cap"] <= 40 and 1 <= pol["descent_cap"] <= 100
    assert pol["designs"] == len(pol["costs"]) == len(pol["descent_costs"])
    assert all(c <= d <= s0 for c, d, s0 in zip(pol["costs"], pol["descent_costs"],
                                                pol["start_costs"]))
    nd = DEFAULT_SHAPE.n_discrete
    structures = {tuple(canonical_discrete(np.asarray(v[:nd]), DEFAULT_SHAPE).tolist())
                  for v in full["top_full"]}
    assert len(structures) == len(full["top_full"])  # one design per structure
    assert full["top_costs"] == sorted(full["top_costs"]) and full["cost"] == full["top_costs"][0]
    assert full["cost"] == min(pol["costs"])
    assert done[2]["evaluations"] <= 64


def test_paper_refines_the_screens_winner(pfile):
    kw = tiny("A4", budget={"full": 64, "screen": 16, "continuous": 16},
              particles={"full": 8, "continuous": 4})
    res = run_approach("A4", preset="paper", seed=3, params_file=pfile, **kw)
    assert [s["name"] for s in res.stages][-2:] == ["screen", "continuous"]
    assert res.evaluations["submicro"] == 16 + 16
    decode(res.vector)


def test_same_seed_same_run(pfile):
    _same(run_approach("A4", seed=8, params_file=pfile, **tiny("A4")),
          run_approach("A4", seed=8, params_file=pfile, **tiny("A4")))


@pytest.mark.parametrize("crash_after", [3, 7])
def test_a_crashed_run_resumes_to_the_uninterrupted_result(pfile, tmp_path, monkeypatch,
                                                           crash_after):
    ref = run_approach("A4", seed=5, params_file=pfile, **tiny("A4"))
    crash_after_saves(monkeypatch, crash_after)
    with pytest.raises(Crash):
        run_approach("A4", seed=5, params_file=pfile, out=tmp_path, **tiny("A4"))
    monkeypatch.undo()
    got = run_approach("A4", seed=5, params_file=pfile, out=tmp_path, resume=True,
                       **tiny("A4"))
    _same(got, ref)


def test_processes_and_dask_agree(pfile):
    distributed = pytest.importorskip("distributed")
    serial = run_approach("A4", seed=21, params_file=pfile, **tiny("A4"))
    procs = run_approach("A4", seed=21, params_file=pfile, **tiny("A4", workers=2))
    _same(serial, procs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask = run_approach("A4", seed=21, params_file=pfile,
                            **tiny("A4", workers=None, scheduler=cluster.scheduler_address))
    _same(serial, dask)


def test_without_surfaces_a4_calibrates_them(tmp_path, monkeypatch):
    import dataclasses

    from synth import calibration, presets

    quick = list(presets.PRESETS["quick"]["A4"])
    quick[0] = dataclasses.replace(quick[0], design=(3, 1))
    monkeypatch.setitem(presets.PRESETS["quick"], "A4", tuple(quick))
    monkeypatch.setattr(calibration, "ANCHOR_EPISODES", 3)
    scenario = DEFAULT_SCENARIO.with_(horizon_s=20.0)
    kw = tiny("A4", horizon_s=None)
    res = run_approach("A4", seed=1, out=tmp_path / "run", scenario=scenario, **kw)
    cal = res.stages[0]
    assert cal["name"] == "calibrate" and cal["evaluations"] > 0
    assert (tmp_path / "run" / "a4_calibration.json").exists()
    # three space-filling points and half of the box's corners, each counted
    assert len(list((tmp_path / "run" / "a4_design").glob("point-*.json"))) == 3 + 8
    from calibrate.simlog import episodes_per_controller

    per_point = sum(episodes_per_controller(1).values())
    anchor = sum(episodes_per_controller(3).values())
    assert cal["evaluations"] == anchor + (3 + 8) * per_point
    again = run_approach("A4", seed=1, out=tmp_path / "run", resume=True, scenario=scenario,
                         **kw)
    assert again.vector.tolist() == res.vector.tolist()


def _row(discrete, u):
    """A design row: ``discrete``, every continuous value ``u``."""
    return np.r_[np.asarray(discrete, float), np.full(DEFAULT_SHAPE.n_continuous, u)]


def test_after_the_descent_one_design_per_structure_is_handed_on():
    from synth.approaches import _one_per_structure, _structure

    nd = DEFAULT_SHAPE.n_discrete
    a, b, c, d = ([1, 2, 1, 0, 6, 6, 1, 1], [1, 2, 1, 0, 6, 2, 1, 1], [1, 2, 1, 0, 1, 6, 1, 1],
                  [1, 2, 1, 0, 4, 6, 3, 1])
    starts = [_row(a, 0.1), _row(c, 0.5)]
    # the descent took the first design from a to b; the second stayed on c, and reached b too
    tops, costs = [_row(b, 0.1), _row(b, 0.9)], [0.093, 0.094]
    memo = [(_row(a, 0.5), 0.095), (_row(d, 0.6), 0.096), (_row(c, 0.7), 0.12)]
    got, got_costs = _one_per_structure(starts, tops, costs, memo, 2, DEFAULT_SHAPE)
    # b once, then the swarm's next distinct design d; a, which the descent left, never again
    # (though it is cheaper)
    assert [_structure(x, DEFAULT_SHAPE) for x in got] == \
        [_structure(_row(b, 0), DEFAULT_SHAPE), _structure(_row(d, 0), DEFAULT_SHAPE)]
    assert got_costs == [0.093, 0.096] and np.array_equal(got[0][nd:], tops[0][nd:])


def test_the_designs_refilled_after_the_polish_are_polished_too():
    from synth.approaches import _polished_per_structure, _structure

    nd = DEFAULT_SHAPE.n_discrete
    a, c, d, e = ([1, 2, 1, 0, 6, 6, 1, 1], [1, 2, 1, 0, 1, 6, 1, 1], [1, 2, 1, 0, 4, 6, 3, 1],
                  [1, 2, 1, 0, 6, 2, 1, 1])
    assert len({_structure(_row(s, 0), DEFAULT_SHAPE) for s in (a, c, d, e)}) == 4
    # the polish took a and c to one cost (one chain): c is dropped as a's twin
    starts, tops, costs = [_row(a, 0.1), _row(c, 0.5)], [_row(a, 0.2), _row(c, 0.6)], [0.093, 0.093]
    memo = [(_row(c, 0.9), 0.095), (_row(d, 0.6), 0.096), (_row(e, 0.5), 0.097)]

    def polisher(outcomes, budget):
        calls = []

        def polish_one(x, cost):
            calls.append(_structure(x, DEFAULT_SHAPE))
            if len(calls) > budget:
                return None
            u, c = outcomes[calls[-1]]
            return np.r_[x[:nd], x[nd:] + u], c, {}
        return polish_one, calls

    key = {n: _structure(_row(s, 0), DEFAULT_SHAPE) for n, s in zip("acde", (a, c, d, e))}
    # d, refilled, is polished; c, unpolished, never comes back though cheaper than d
    polish_one, calls = polisher({key["d"]: (0.01, 0.0931)}, 5)
    got, got_costs, summaries = _polished_per_structure(starts, tops, costs, memo, 2,
                                                        DEFAULT_SHAPE, polish_one)
    assert calls == [key["d"]] and len(summaries) == 1
    assert got_costs == [0.093, 0.0931] and np.allclose(got[1][nd:], 0.61)
    # d's polish lands on a's twin too: e is refilled and polished in turn
    polish_one, calls = polisher({key["d"]: (0.01, 0.093), key["e"]: (0.02, 0.0935)}, 5)
    got, got_costs, _ = _polished_per_structure(starts, tops, costs, memo, 2, DEFAULT_SHAPE,
                                                polish_one)
    assert calls == [key["d"], key["e"]] and got_costs == [0.093, 0.0935]
    # with the budget spent, the refill is handed on as the swarm left it
    polish_one, calls = polisher({}, 0)
    got, got_costs, summaries = _polished_per_structure(starts, tops, costs, memo, 2,
                                                        DEFAULT_SHAPE, polish_one)
    assert got_costs == [0.093, 0.096] and summaries == [] and np.allclose(got[1][nd:], 0.6)
