"""``pfsm calibrate`` in all its forms, and the pymunk path on short episodes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from calibrate.fromsim import CONTROLLERS, calibrate_from_sim, controller_vector
from calibrate.validate import panel_vectors, save_scatter, validate
from pfsm.cli.main import main
from pfsm.grammar import MANUAL_FSM, canonical, decode
from pfsm.params import load_params
from pfsm.scenario import DEFAULT_SCENARIO

from . import synthetic as syn

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
SHORT = DEFAULT_SCENARIO.with_(horizon_s=8.0)


@pytest.fixture()
def passes_log(tmp_path):
    frame = syn.straight_passes(8, 0.08, 0.05, np.random.default_rng(0))
    return syn.write_log(frame, tmp_path)


def test_calibrate_log_json_and_output(passes_log, tmp_path, capsys):
    log, arena = passes_log
    out = tmp_path / "P.json"
    code = main(["calibrate", "--log", str(log), "--arena", str(arena), "-o", str(out), "--json",
                 "--bootstrap", "50", "--fallback"])
    assert code == 0
    payload = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text())["probabilities"] == payload["probabilities"]
    assert payload["dt_s"] == 0.1 and payload["speeds"]["BB"] == pytest.approx(0.08)
    load_params(out, scenario=DEFAULT_SCENARIO)  # the model's loader (pfsm cost --params) reads it


def test_calibrate_several_logs_and_text_output(passes_log, tmp_path, capsys):
    log, arena = passes_log
    log2 = tmp_path / "copy.csv"
    log2.write_text(log.read_text())
    assert main(["calibrate", "--log", str(log), "--log", str(log2), "--arena", str(arena),
                 "--bootstrap", "20", "--model", "paper"]) == 0
    text = capsys.readouterr().out
    assert "calibration from 2 log(s)" in text and "16 runs" in text


def test_bad_log_exits_2_with_one_line(tmp_path, capsys):
    syn.ARENA.to_json(tmp_path / "arena.json")
    (tmp_path / "log.csv").write_text("run,t,x,y,theta,behavior\na,0,0.5,0.5,0,BB\na,0.1,0.5,0.5,0,XX\n")
    code = main(["calibrate", "--log", str(tmp_path / "log.csv"), "--arena",
                 str(tmp_path / "arena.json")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "line 3, run a" in err
    code = main(["calibrate", "--log", str(tmp_path / "log.csv"), "--arena",
                 str(tmp_path / "arena.json"), "--drop-bad-rows", "--json", "--bootstrap", "10"])
    assert code == 2  # one valid row left: the run is too short, nothing to estimate
    assert main(["calibrate"]) == 2
    assert "give --log FILE" in capsys.readouterr().err


def test_drop_bad_rows_reports_counts(tmp_path, capsys):
    frame = syn.straight_passes(6, 0.08, 0.1, np.random.default_rng(1))
    frame.loc[3, "behavior"] = "XX"
    log, arena = syn.write_log(frame, tmp_path)
    assert main(["calibrate", "--log", str(log), "--arena", str(arena), "--drop-bad-rows",
                 "--json", "--bootstrap", "10", "--model", "paper"]) == 0
    assert json.loads(capsys.readouterr().out)["dropped"] == {"unknown behaviour": 1}


def test_convert_command(tmp_path, capsys):
    out = tmp_path / "log.csv"
    assert main(["calibrate", "convert", "--swistrack", str(EXAMPLES / "particles.csv"),
                 "--onboard", str(EXAMPLES / "onboard.csv"), "--units", "mm", "--run", "demo",
                 "-o", str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["dropped_particles"] == 3 and payload["samples"] == 180
    # one 18 s run cannot support the rate model: one line and exit 2, or Table IV's rates
    assert main(["calibrate", "--log", str(out), "--arena", str(EXAMPLES / "arena.json"),
                 "--bootstrap", "10"]) == 2
    assert "cannot support the rates of BB" in capsys.readouterr().err
    assert main(["calibrate", "--log", str(out), "--arena", str(EXAMPLES / "arena.json"),
                 "--bootstrap", "10", "--fallback", "--json"]) == 0
    fallbacks = json.loads(capsys.readouterr().out)["rate_model"]["fallbacks"]
    assert len(fallbacks) == 2 and all("Table IV" in f for f in fallbacks)
    # the documented example: Table IV's quantities only
    assert main(["calibrate", "--log", str(out), "--arena", str(EXAMPLES / "arena.json"),
                 "--bootstrap", "10", "--model", "paper", "--json"]) == 0
    assert "rate_model" not in json.loads(capsys.readouterr().out)


def test_controllers_are_what_they_claim():

    for name in ("BB", "LF", "SP"):
        fsm = decode(controller_vector(CONTROLLERS[name]))
        assert all(s.params == fsm.states[0].params for s in fsm.states)
        assert {s.behavior for s in fsm.states} == {{"BB": 1, "LF": 2, "SP": 3}[name]}


def test_panel_is_distinct_and_starts_with_the_named_fsms():
    panel = panel_vectors(12, 3)
    assert [n for n, _ in panel[:4]] == ["manual", "BB only", "LF only", "SP only"]
    assert len({tuple(canonical(v)) for _, v in panel}) == len(panel) == 16


def test_from_sim_and_validate_on_short_episodes(tmp_path):
    """The whole pymunk path on 8 s episodes (the real figures come from the slow test)."""
    result = calibrate_from_sim(episodes=1, seed=3, scenario=SHORT, log_dir=tmp_path / "sim",
                                replicates=20, allow_fallback=True, start_samples=500)
    out = result.to_dict()
    assert set(out["generated"]["controllers"]) == set(CONTROLLERS)
    assert (tmp_path / "sim" / "sim-log.parquet").is_file()
    assert out["speeds"]["SP"] == 0.0
    path = tmp_path / "P.json"
    result.to_json(path)
    params = load_params(path, scenario=SHORT)
    v = validate(params, panel=1, episodes=2, seed=1, scenario=SHORT)
    assert len(v.entries) == 5
    sp = v.entries[3]
    assert sp.name == "SP only" and sp.sim_std == 0.0  # the stop FSM never moves
    assert -1 <= v.spearman <= 1 and v.mae >= 0
    assert save_scatter(v, tmp_path / "scatter.png").stat().st_size > 1000


def test_from_sim_with_the_pair_fits_its_rates_and_the_chain_reads_them(tmp_path):
    from pfsm.chain import build_chain
    from pfsm.errors import InvalidLog
    from pfsm.evaluate import expected_cost
    from pfsm.grammar import complete

    with pytest.raises(InvalidLog, match="pair = 'BB'; allowed: none, bb-lf"):
        calibrate_from_sim(episodes=1, scenario=SHORT, pair="BB", surfaces=False)
    result = calibrate_from_sim(episodes=2, seed=3, scenario=SHORT, replicates=20,
                                allow_fallback=True, start_samples=200, surfaces=False,
                                pair="bb-lf")
    out = result.to_dict()
    assert set(out["generated"]["controllers"]) == set(CONTROLLERS) | {"pair"}
    # the pair's runs give Table IV's quantities nothing: the same as without them
    alone = calibrate_from_sim(episodes=2, seed=3, scenario=SHORT, replicates=20,
                               allow_fallback=True, start_samples=200, surfaces=False).to_dict()
    for key in ("speeds", "delays", "sigma_oa_sensing"):
        assert out[key] == alone[key]
    block = out["rate_model"]["pair"]
    assert block["behaviors"] == ["BB", "LF"] and block["moves"]
    path = tmp_path / "P.json"
    result.to_json(path)
    params = load_params(path, scenario=SHORT)
    assert params.rates.pair_rates is not None
    out["rate_model"].pop("pair")
    (tmp_path / "Q.json").write_text(json.dumps(out))
    without = load_params(tmp_path / "Q.json", scenario=SHORT)
    # alternating on grey changes the cost; Fig. 2 hands over on other percepts each way
    flicker = decode(complete("[1 2 1 0 1 0 1 4]"))
    assert expected_cost(build_chain(flicker, params)).expected_cost != pytest.approx(
        expected_cost(build_chain(flicker, without)).expected_cost, abs=1e-6)
    assert expected_cost(build_chain(MANUAL_FSM, params)).expected_cost == pytest.approx(
        expected_cost(build_chain(MANUAL_FSM, without)).expected_cost, abs=1e-12)


@pytest.fixture(scope="module")
def panel_validation(tmp_path_factory):
    """The target panel: >= 30 FSMs, calibrated from pymunk, 50 episodes per FSM."""
    result = calibrate_from_sim(episodes=30, seed=21, workers=2, scenario=DEFAULT_SCENARIO)
    path = tmp_path_factory.mktemp("panel") / "P.json"
    result.to_json(path)
    v = validate(path, panel=30, episodes=50, seed=22, workers=2, scenario=DEFAULT_SCENARIO)
    print(f"calibrated: Spearman {v.spearman:.3f} MAE {v.mae:.4f}; "
          f"Table V: Spearman {v.spearman_prior:.3f} MAE {v.mae_prior:.4f}")
    return v


@pytest.mark.slow
def test_calibrated_model_ranks_pymunk_costs(panel_validation):
    assert panel_validation.spearman >= 0.8


@pytest.mark.slow
def test_calibrated_model_predicts_pymunk_costs(panel_validation):
    assert panel_validation.mae <= 0.05


def test_from_sim_episodes_are_seeded_as_simulate_seeds_them():
    from calibrate.simlog import _episode
    from pfsm.grammar import complete
    from pfsm.sim.simulate import simulate

    fsm = decode(complete(CONTROLLERS["BB"]))
    assert _episode((fsm, 5, 1, SHORT)).cost == simulate(fsm, 2, 5, scenario=SHORT).costs[1]


def test_held_out_panel_has_distinct_chains_none_a_controllers():
    """--held-out: a structure that never leaves one behaviour is that behaviour alone."""
    from calibrate.validate import _chain_key
    from pfsm.params import params_from_scenario

    prior = params_from_scenario(SHORT)
    key = lambda v: _chain_key(decode(v), prior, prior)  # noqa: E731
    controllers = {key(controller_vector(v)) for v in CONTROLLERS.values()}
    # the plain panel is distinct by vector only: several of its random FSMs are controllers
    plain = panel_vectors(20, 7)
    assert sum(key(v) in controllers for n, v in plain if n.startswith("random")) >= 5
    held = panel_vectors(20, 7, key=key, exclude=controllers)
    keys = [key(v) for _, v in held]
    assert len(held) == 20 and all(n.startswith("random") for n, _ in held)
    assert len(set(keys)) == 20 and not set(keys) & controllers


def test_validate_held_out_and_extra_fsms(tmp_path):
    from pfsm.params import params_from_scenario

    prior = params_from_scenario(SHORT)
    extra = [("mine", "[1 2 1 0 6 6 3 3]"), ("BB again", "[1 1 0 1 6 0 3 5]")]
    v = validate(prior, panel=2, episodes=2, seed=1, scenario=SHORT, vectors=extra,
                 held_out=CONTROLLERS.values())
    assert [e.name for e in v.entries] == ["random 1", "random 2", "mine"]
    assert v.max_error >= v.mae >= abs(v.bias) >= 0
    assert v.max_error_noise_floor >= 0 and -1 <= v.spearman_noise_ceiling <= 1
    d = v.to_dict()
    assert set(d["table_v"]) == {"spearman", "mae", "max_error", "bias"}
    # one model under itself: micro and Table V columns agree
    assert d["table_v"]["max_error"] == v.max_error


def test_noise_ceiling_falls_with_the_standard_error():
    from calibrate.validate import noise_limits

    means = np.linspace(0.2, 0.8, 30)
    tight = noise_limits(means, np.full(30, 0.005), seed=1)
    loose = noise_limits(means, np.full(30, 0.05), seed=1)
    assert tight[1] > 0.99 > loose[1] and loose[0] > tight[0]
    # the median of the largest of 30 |N(0, s^2)| is about 2.4 s
    assert loose[0] == pytest.approx(2.4 * 0.05, rel=0.1)


def test_cli_held_out_needs_controllers(tmp_path, capsys):
    P = tmp_path / "P.json"
    P.write_text(json.dumps({"probabilities": {}}))
    assert main(["calibrate", "validate", "--params", str(P), "--held-out"]) == 2
    assert "generated.controllers" in capsys.readouterr().err
    assert main(["calibrate", "validate", "--params", str(P), "--fsm", "[1 2 9]"]) == 2
    assert "--fsm" in capsys.readouterr().err


def test_an_arena_with_from_sim_is_refused_before_anything_runs(capsys, tmp_path):
    from pfsm.cli.main import main

    assert main(["calibrate", "--from-sim", "--arena", str(tmp_path / "a.json"),
                 "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--arena" in err and not (tmp_path / "p.json").exists()
