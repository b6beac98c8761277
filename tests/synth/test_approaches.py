"""The approaches: presets against Table III, overrides, the stages and what flows between
them, the objectives, the batched microscopic Monte-Carlo, reproducibility and resumption."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.chain import build_chain
from pfsm.errors import InvalidCheckpoint, SynthesisError
from pfsm.evaluate import expected_cost
from pfsm.grammar import (
    DEFAULT_SHAPE,
    MANUAL_FSM,
    MANUAL_VECTOR,
    FsmShape,
    complete,
    decode,
    default_continuous,
)
from pfsm.montecarlo import simulate as mc_simulate
from pfsm.params import params_from_scenario
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.simulate import simulate
from synth.approaches import run_approach
from synth.micro_batch import mc_runs_batch
from synth.objectives import (
    MicroExactObjective,
    MicroMcObjective,
    SubmicroObjective,
    VectorMap,
)
from synth.presets import APPROACHES, PRESETS, resolve_stages
from tests.synth.tiny import HORIZON_S, Crash, crash_after_saves, tiny

GOOD = decode(complete([1, 2, 1, 0, 0, 5, 1, 2]))  # a structure the exact ranking likes
PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def _exact(fsm, horizon_steps=None) -> float:
    return expected_cost(build_chain(fsm, PRIOR), horizon_steps).expected_cost


# ------------------------------------------------------------------ presets and overrides


def test_paper_preset_is_table_iii():
    sp = {a: resolve_stages(a, "paper") for a in APPROACHES}
    assert [(s.level, s.particles, s.budget) for s in sp["A1"]] == [("submicro", 32, 4000)]
    assert [(s.level, s.particles, s.budget) for s in sp["A2"]] == [
        ("submicro", 16, 2000), ("submicro", 8, 1000)]
    assert [(s.level, s.particles, s.budget) for s in sp["A3"]] == [
        ("micro-mc", 16, 40000), ("submicro", 8, 1000)]
    assert [s.kind for s in sp["A3x"]] == ["rank", "screen", "pso"]
    assert sp["A3x"][0].budget is None and sp["A3x"][-1].budget == 1000


def test_quick_preset_a1_uses_ten_times_the_submicro_budget_of_a3x():
    def sub(a):
        return sum(s.budget for s in resolve_stages(a, "quick") if s.level == "submicro")

    assert sub("A1") >= 10 * sub("A3x")
    assert set(PRESETS) == {"quick", "paper"}


def test_overrides():
    (s,) = resolve_stages("A1", budget=200, particles=5)
    assert (s.budget, s.particles) == (200, 5)
    st2 = resolve_stages("A2", budget=100, particles={"discrete": 6})
    assert [(s.budget, s.particles) for s in st2] == [(640, 6), (100, 8)]
    st3 = resolve_stages("A3x", budget={"screen": 20}, particles=3)
    assert st3[1].budget == 20 and st3[2].particles == 3


@pytest.mark.parametrize("kw, words", [
    ({"approach": "A5"}, "unknown; allowed: A1, A2, A3, A3x, A4"),
    ({"approach": "A1", "preset": "fast"}, "preset 'fast' is unknown"),
    ({"approach": "A1", "budget": 10}, "allows no iteration; allowed: >= 64"),
    ({"approach": "A1", "budget": 0}, "allowed: an integer >= 1"),
    ({"approach": "A2", "budget": {"fulll": 100}}, "unknown stage(s) fulll"),
    ({"approach": "A3x", "budget": {"discrete": 100}}, "has no budget"),
    ({"approach": "A3x", "budget": {"screen": 5}}, "too small; allowed: >= 12"),
    ({"approach": "A3x", "particles": {"screen": 5}}, "particles do not apply"),
])
def test_impossible_settings_are_refused(kw, words):
    kw = dict(kw)
    a = kw.pop("approach")
    with pytest.raises(SynthesisError, match=words.replace("(", r"\(").replace(")", r"\)")):
        resolve_stages(a, **kw)


def test_a3x_runs_mdpso_on_the_exact_evaluator_for_large_shapes():
    big = FsmShape(3, 1, 2, 1)
    st3 = resolve_stages("A3x", shape=big)
    assert st3[0].kind == "mdpso-exact" and st3[0].budget == 2000
    assert st3[0].particles == 2 * big.n_discrete


# ------------------------------------------------------------------ objectives


def test_vector_map_parts():
    d, c = MANUAL_VECTOR[:8], MANUAL_VECTOR[8:]
    assert np.array_equal(VectorMap("full").full(MANUAL_VECTOR), MANUAL_VECTOR)
    assert np.array_equal(VectorMap("discrete", fixed=c).full(d), MANUAL_VECTOR)
    assert np.array_equal(VectorMap("continuous", fixed=d).full(c), MANUAL_VECTOR)
    # without a fixed continuous part every row gets its own defaults by behaviour
    bb_in_slot_1 = np.array([2, 1, 1, 0, 0, 0, 0, 0.0])
    assert np.array_equal(VectorMap("discrete").full(bb_in_slot_1)[8:],
                          default_continuous(bb_in_slot_1, DEFAULT_SHAPE))
    with pytest.raises(SynthesisError, match="frozen discrete part"):
        VectorMap("continuous")
    with pytest.raises(SynthesisError, match="needs 8"):
        VectorMap("discrete", fixed=[0.5])


def test_submicro_objective_is_one_seeded_pymunk_episode():
    obj = SubmicroObjective(VectorMap("discrete"), DEFAULT_SCENARIO, horizon_s=HORIZON_S)
    X = np.array([MANUAL_VECTOR[:8], MANUAL_VECTOR[:8]])
    got = obj(X, np.array([5, 6]))
    want = [simulate(MANUAL_FSM, 1, s, scenario=DEFAULT_SCENARIO, horizon_s=HORIZON_S).mean
            for s in (5, 6)]
    assert got.tolist() == want
    timed = obj.timed(X, np.array([5, 6]))
    assert timed[:, 0].tolist() == want and (timed[:, 1] > 0).all()


def test_micro_exact_objective_is_the_chain_cost():
    obj = MicroExactObjective(VectorMap("discrete"), PRIOR)
    got = obj(np.array([MANUAL_VECTOR[:8]]), None)
    assert got[0] == pytest.approx(_exact(MANUAL_FSM), abs=1e-12)
    rank = rank_all(PRIOR)
    assert got[0] == pytest.approx(rank.cost_of(MANUAL_VECTOR), abs=1e-12)


def test_batched_micro_runs_match_the_exact_cost_and_the_other_monte_carlo():
    n = 3000
    for fsm in (MANUAL_FSM, GOOD):
        exact = _exact(fsm, 300)
        batch = mc_runs_batch([fsm] * n, np.arange(n), PRIOR, horizon_steps=300).costs
        ref = mc_simulate(fsm, PRIOR, runs=n, horizon_steps=300, rng=1).costs
        se = np.hypot(batch.std(), ref.std()) / np.sqrt(n)
        assert abs(batch.mean() - exact) < 4 * batch.std() / np.sqrt(n)
        assert abs(batch.mean() - ref.mean()) < 4 * se


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(0, 1),
                          st.integers(0, 1), st.integers(0, 6), st.integers(0, 6),
                          st.integers(0, 6), st.integers(0, 6)), min_size=1, max_size=6),
       st.integers(0, 2**40))
def test_a_micro_row_depends_on_its_fsm_and_seed_only(rows, seed0):
    X = np.array(rows, dtype=float)
    seeds = seed0 + np.arange(len(rows))
    obj = MicroMcObjective(VectorMap("discrete"), PRIOR, horizon_steps=120)
    together = obj(X, seeds)
    alone = [obj(X[i:i + 1], seeds[i:i + 1])[0] for i in range(len(rows))]
    assert together.tolist() == alone
    assert ((together >= 0) & (together <= 1)).all()


# ------------------------------------------------------------------ whole runs


def test_a3x_stages_hand_on_their_results():
    r = run_approach("A3x", seed=4, params=PRIOR, **tiny("A3x"))
    assert [s["name"] for s in r.stages] == ["discrete", "screen", "continuous"]
    assert [s["level"] for s in r.stages] == ["micro-exact", "submicro", "submicro"]
    rank = rank_all(PRIOR, horizon_steps=200)
    assert r.evaluations == {"micro-exact": rank.n_distinct, "micro-mc": 0, "submicro": 28}
    # the final discrete part is one of the best six exactly ranked structures
    top = [t["vector"][:8].tolist() for t in rank.top(6)]
    assert r.vector[:8].tolist() in top
    assert r.history[0]["best_cost"] == pytest.approx(rank.top(1)[0]["cost"], abs=1e-12)
    assert 0 < r.time_ratio < 1
    assert r.wall_seconds == pytest.approx(sum(s["wall_seconds"] for s in r.stages))


def test_a3_discrete_stage_on_micro_monte_carlo():
    r = run_approach("A3", seed=2, **tiny("A3"))
    assert r.evaluations == {"micro-exact": 0, "micro-mc": 96, "submicro": 16}
    assert [h["level"] for h in r.history][0] == "micro-mc"
    assert r.history[-1]["evaluations"] == 112
    # the submicroscopic equivalents convert the 96 microscopic evaluations by the ratio
    assert r.history[-1]["evaluations_submicro_equiv"] == pytest.approx(16 + 96 * r.time_ratio)


def test_same_seed_same_run_and_other_seed_other_run():
    a = run_approach("A2", seed=11, **tiny("A2"))
    b = run_approach("A2", seed=11, **tiny("A2"))
    c = run_approach("A2", seed=12, **tiny("A2"))
    assert a.vector.tolist() == b.vector.tolist() and a.cost == b.cost
    assert [h["best_cost"] for h in a.history] == [h["best_cost"] for h in b.history]
    assert a.cost != c.cost


def test_a3x_on_a_shape_too_large_to_rank():
    big = FsmShape(3, 1, 1, 1)
    r = run_approach("A3x", seed=1, shape=big, budget={"discrete": 40, "screen": 12,
                                                           "continuous": 8},
                     particles={"discrete": 8, "continuous": 2}, horizon_s=HORIZON_S,
                     workers=1, progress=False, params=PRIOR)
    assert r.vector.size == big.n_vars
    assert r.evaluations["micro-exact"] <= 40 and r.evaluations["submicro"] == 20
    exact = MicroExactObjective(VectorMap("discrete", big), PRIOR, horizon_steps=200)
    hist = [h for h in r.history if h["stage"] == "discrete"]
    # the exact stage's best is the exact cost of its best vector
    best = np.array([float(v) for v in hist[-1]["best_vector"].strip("[]").split()])
    assert exact(best[None, :big.n_discrete])[0] == pytest.approx(hist[-1]["best_cost"])


@pytest.mark.parametrize("approach, crash_after", [("A2", 2), ("A3x", 3), ("A3x", 6)])
def test_interrupted_runs_resume_to_the_uninterrupted_result(tmp_path, monkeypatch,
                                                            approach, crash_after):
    ref = run_approach(approach, seed=5, **tiny(approach))
    crash_after_saves(monkeypatch, crash_after)
    with pytest.raises(Crash):
        run_approach(approach, seed=5, out=tmp_path, **tiny(approach))
    monkeypatch.undo()
    assert not (tmp_path / "result.json").exists()
    got = run_approach(approach, seed=5, out=tmp_path, resume=True, **tiny(approach))
    assert got.vector.tolist() == ref.vector.tolist()
    assert got.cost == ref.cost and got.evaluations == ref.evaluations
    assert [h["best_cost"] for h in got.history] == [h["best_cost"] for h in ref.history]
    # resuming a finished run returns its result again, without new evaluations
    again = run_approach(approach, seed=5, out=tmp_path, resume=True, **tiny(approach))
    assert again.vector.tolist() == ref.vector.tolist()
    assert again.evaluations == ref.evaluations


def test_mismatched_or_corrupted_checkpoint_is_an_error(tmp_path):
    run_approach("A1", seed=1, out=tmp_path, **tiny("A1"))
    with pytest.raises(InvalidCheckpoint, match="belongs to another run"):
        run_approach("A1", seed=2, out=tmp_path, resume=True, **tiny("A1"))
    with pytest.raises(InvalidCheckpoint, match="belongs to another run"):
        run_approach("A1", seed=1, out=tmp_path, resume=True, **tiny("A1", horizon_s=10.0))
    cp = tmp_path / "checkpoint.json"
    cp.write_text(cp.read_text()[:-40])
    with pytest.raises(InvalidCheckpoint, match="corrupted"):
        run_approach("A1", seed=1, out=tmp_path, resume=True, **tiny("A1"))
    with pytest.raises(SynthesisError, match="already holds a run"):
        run_approach("A1", seed=1, out=tmp_path, **tiny("A1"))


def test_params_enter_the_micro_stages():
    fast_bb = PRIOR.with_(speeds_m_s={"BB": 0.0, "LF": 0.2, "SP": 0.0})
    a = run_approach("A3x", seed=3, params=fast_bb, **tiny("A3x"))
    b = run_approach("A3x", seed=3, **tiny("A3x"))
    assert a.history[0]["best_cost"] != b.history[0]["best_cost"]


def test_a3x_screen_compares_structures_on_common_episodes(tmp_path):
    import pandas as pd

    run_approach("A3x", seed=8, out=tmp_path, **tiny("A3x", budget={"screen": 20,
                                                                     "continuous": 16}))
    ev = pd.read_csv(tmp_path / "evaluations.csv")
    screen = ev[ev["stage"] == "screen"]
    assert len(screen) == 20 and screen["candidate"].nunique() == 6
    # every structure's seeds, in order, are a prefix of one common sequence of episodes
    per = [list(g["seed"]) for _, g in screen.groupby("candidate", sort=False)]
    longest = max(per, key=len)
    assert all(p == longest[: len(p)] for p in per)
    assert min(len(p) for p in per) >= 2


def test_batched_micro_runs_step_a_braitenberg_light_following_pair_by_its_own_rates():
    # on a rate model with pair rates, the states where the two slots alternate step by the
    # pair's kernel in the batch as in the chain and the other Monte-Carlo path
    from tests.pfsm.test_ratemodel import FLICKER, synthetic

    params = PRIOR.with_(rates=synthetic(13, pair=True))
    n = 3000
    exact = expected_cost(build_chain(FLICKER, params), 300).expected_cost
    without = expected_cost(build_chain(FLICKER, PRIOR.with_(rates=synthetic(13))), 300)
    batch = mc_runs_batch([FLICKER] * n, np.arange(n), params, horizon_steps=300).costs
    ref = mc_simulate(FLICKER, params, runs=n, horizon_steps=300, rng=1).costs
    se = np.hypot(batch.std(), ref.std()) / np.sqrt(n)
    assert abs(batch.mean() - exact) < 4 * batch.std() / np.sqrt(n)
    assert abs(batch.mean() - ref.mean()) < 4 * se
    assert abs(without.expected_cost - exact) > 8 * batch.std() / np.sqrt(n)


def test_the_returned_design_is_re_evaluated_on_seeds_the_search_never_drew():
    from pfsm.seeding import child_seed
    from pfsm.statcheck import mean_interval
    from synth.approaches import _FINAL_STREAM

    res = run_approach("A1", seed=4, **tiny("A1", final_episodes=5))
    again = simulate(decode(res.vector), 5, child_seed(4, _FINAL_STREAM, APPROACHES.index("A1")),
                     scenario=DEFAULT_SCENARIO, horizon_s=HORIZON_S)
    assert res.cost == pytest.approx(float(np.mean(again.costs)), abs=1e-12)
    assert res.cost_interval == pytest.approx(mean_interval(again.costs))
    assert res.cost_interval[0] <= res.cost <= res.cost_interval[1]
    d = res.to_dict()
    assert d["final_episodes"] == 5 and d["search_cost"] == res.search_cost != res.cost
    # the search's estimate is the last stage's, as before
    none = run_approach("A1", seed=4, **tiny("A1", final_episodes=0))
    assert none.cost == none.search_cost == res.search_cost and none.cost_interval is None
    with pytest.raises(SynthesisError, match="final_episodes"):
        run_approach("A1", seed=4, **tiny("A1", final_episodes=1))
