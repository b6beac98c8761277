"""Campaigns: the files of docs/results-format.md, seeds, resumption, bad settings."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pfsm.errors import SynthesisError
from pfsm.grammar import MANUAL_VECTOR, split
from pfsm.seeding import child_seed
from synth.campaign import CampaignSettings, run_campaign
from synth.layout import REFERENCE

# Short episodes keep a whole campaign to seconds; the logic does not depend on the horizon.
SETTINGS = CampaignSettings(preset="quick", repetitions=2, approaches=("A3x",), seed=3,
                            reeval_episodes=3, fixed_layout_episodes=2, horizon_s=4.0)


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    result = run_campaign(out, SETTINGS, workers=1, progress=False, command=["test"],
                          log=lambda _msg: None)
    return out, result


def test_files_follow_the_results_format(campaign):
    out, result = campaign
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["finished"] and meta["repetitions"] == 2 and meta["approaches"] == ["A3x"]
    assert meta["seeds"]["A3x"] == [child_seed(3, 0, 3, k) for k in range(2)]
    for k in range(2):
        run = out / "runs" / "A3x" / f"rep{k}"
        for name in ("config.json", "evaluations.csv", "history.csv", "result.json",
                     "final_fsm.json"):
            assert (run / name).is_file(), name
    reeval = pd.read_csv(out / "reeval.csv")
    assert set(reeval.columns) == {"approach", "repetition", "variant", "episode", "seed", "cost"}
    counts = reeval.groupby(["approach", "repetition", "variant"]).size()
    assert counts.loc[(REFERENCE, 0, "full")] == 3 and counts.loc[("A3x", 1, "discrete")] == 3
    assert len(counts) == 2 + 2 * 2
    fixed = pd.read_csv(out / "fixed_layout.csv")
    assert set(fixed.approach) == {REFERENCE, "A3x"} and len(fixed) == 4
    best = json.loads((out / "best.json").read_text())
    assert set(best) == {REFERENCE, "A3x"}
    assert best[REFERENCE]["vector"] == list(MANUAL_VECTOR)
    v = best[REFERENCE]["verification"]
    assert 0 <= v["completion_probability"] <= 1 and v["findings"] == []
    for label in best:
        traj = pd.read_csv(out / "trajectories" / f"{label}.csv")
        assert list(traj.columns) == ["t", "x", "y", "theta", "behavior", "fsm_state"]
        assert len(traj) == int(round(4.0 / 0.032))
    arena = json.loads((out / "fixed_layout_arena.json").read_text())
    assert {"width", "obstacles", "start"} <= set(arena)
    assert result.skipped_units == 0


def test_best_is_the_lowest_reevaluated_repetition(campaign):
    out, _ = campaign
    reeval = pd.read_csv(out / "reeval.csv")
    full = reeval[(reeval.approach == "A3x") & (reeval.variant == "full")]
    means = full.groupby("repetition").cost.mean()
    best = json.loads((out / "best.json").read_text())["A3x"]
    assert best["repetition"] == int(means.idxmin())
    assert best["reeval_mean"] == pytest.approx(means.min())
    # The discrete variant of a candidate is its own discrete part with the default continuous one.
    result = json.loads((out / "runs" / "A3x" / f"rep{best['repetition']}" / "result.json").read_text())
    assert np.array_equal(split(result["vector"])[0], split(best["vector"])[0])


def test_rerun_skips_finished_work_and_changes_nothing(campaign):
    out, _ = campaign
    before = (out / "reeval.csv").read_text(), (out / "best.json").read_text()
    again = run_campaign(out, SETTINGS, workers=1, progress=False, log=lambda _msg: None)
    assert again.skipped_units == 2 + 3 + 2  # runs, candidates re-evaluated, fixed-layout units
    assert ((out / "reeval.csv").read_text(), (out / "best.json").read_text()) == before


def test_interrupted_campaign_resumes_to_the_same_numbers(campaign, tmp_path):
    out, _ = campaign
    # Simulate an interruption: a copy that lost a re-evaluation part and a finished run's result.
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    (copy / "parts" / "reeval" / "A3x_rep1_full.csv").unlink()
    (copy / "runs" / "A3x" / "rep0" / "result.json").unlink()
    meta = json.loads((copy / "campaign.json").read_text())
    del meta["finished"]
    (copy / "campaign.json").write_text(json.dumps(meta))
    run_campaign(copy, SETTINGS, workers=1, progress=False, log=lambda _msg: None)
    a = pd.read_csv(out / "reeval.csv").sort_values(["approach", "repetition", "variant", "episode"])
    b = pd.read_csv(copy / "reeval.csv").sort_values(["approach", "repetition", "variant", "episode"])
    assert np.array_equal(a.cost.to_numpy(), b.cost.to_numpy())


def test_other_settings_in_the_same_directory_are_refused(campaign):
    out, _ = campaign
    other = CampaignSettings(preset="quick", repetitions=3, approaches=("A3x",), seed=3,
                             reeval_episodes=3, fixed_layout_episodes=2, horizon_s=4.0)
    with pytest.raises(SynthesisError, match="another campaign.*repetitions"):
        run_campaign(out, other, workers=1, progress=False, log=lambda _msg: None)


@pytest.mark.parametrize("changes,match", [
    ({"preset": "fast"}, "preset"), ({"approaches": ("A5",)}, "approaches"),
    ({"approaches": ()}, "approaches"), ({"repetitions": 0}, "repetitions"),
    ({"approaches": ("A3x", "A3x")}, "repeat"), ({"seed": -1}, "seed"),
])
def test_bad_settings(changes, match):
    with pytest.raises(SynthesisError, match=match):
        CampaignSettings(**changes)


def test_cli_bad_input_exits_2(capsys, tmp_path):
    from pfsm.cli.main import main

    code = main(["campaign", "--out", str(tmp_path / "c"), "--approaches", "A9"])
    err = capsys.readouterr().err
    assert code == 2 and "A9" in err and err.count("\n") == 1


def test_a_campaign_verifies_and_reevaluates_on_its_own_scenario(tmp_path):
    from pfsm.chain import build_chain
    from pfsm.evaluate import completion, expected_cost
    from pfsm.grammar import MANUAL_FSM, decode
    from pfsm.params import params_from_scenario
    from pfsm.scenario import DEFAULT_SCENARIO
    from pfsm.sim.simulate import simulate

    # Smaller black patches and fewer obstacles: other floor and collision probabilities.
    scenario = DEFAULT_SCENARIO.with_(black_patch_radius_m=0.25, obstacle_count=5, name="test")
    settings = CampaignSettings(preset="quick", repetitions=1, approaches=("A3x",), seed=5,
                                reeval_episodes=2, fixed_layout_episodes=2, horizon_s=4.0)
    run_campaign(tmp_path, settings, workers=1, scenario=scenario, progress=False,
                 log=lambda _msg: None)
    here = scenario.with_(horizon_s=4.0)  # the campaign's horizon applies to every level
    params, T = params_from_scenario(here), here.horizon_steps
    best = json.loads((tmp_path / "best.json").read_text())
    assert set(best) == {REFERENCE, "A3x"}
    for entry in best.values():
        chain = build_chain(decode(np.asarray(entry["vector"])), params)
        v = entry["verification"]
        assert v["expected_cost_micro"] == expected_cost(chain, T).expected_cost
        assert v["completion_probability"] == float(completion(chain, T).p_done_by_step[-1])
    default = params_from_scenario(DEFAULT_SCENARIO.with_(horizon_s=4.0))
    on_default = expected_cost(build_chain(MANUAL_FSM, default), T).expected_cost
    assert best[REFERENCE]["verification"]["expected_cost_micro"] != pytest.approx(on_default)
    # the re-evaluation episodes ran on that scenario too
    reeval = pd.read_csv(tmp_path / "reeval.csv")
    manual = reeval[(reeval.approach == REFERENCE) & (reeval.variant == "full")]
    seed = int(manual.seed.iloc[0])
    assert manual.cost.tolist() == list(simulate(MANUAL_FSM, 2, seed, scenario=here).costs)
    # the same directory with another scenario is another campaign, not a resumption
    with pytest.raises(SynthesisError, match="scenario"):
        run_campaign(tmp_path, settings, workers=1, scenario=DEFAULT_SCENARIO, progress=False,
                     log=lambda _msg: None)
    assert json.loads((tmp_path / "campaign.json").read_text())["scenario"] == here.base()


def test_a_refused_worker_count_leaves_no_campaign_behind(tmp_path):
    from synth import CampaignSettings, run_campaign

    with pytest.raises(SynthesisError, match="workers = 0"):
        run_campaign(tmp_path / "c0", CampaignSettings(approaches=("A3x",), repetitions=1),
                     workers=0, progress=False)
    assert not (tmp_path / "c0").exists()
