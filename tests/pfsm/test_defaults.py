"""The default model: the embedded calibration on the built-in scenario, the prior elsewhere."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.defaults import EMBEDDED_NAME, EMBEDDED_PARAMS, choose_model
from pfsm.errors import InvalidParams
from pfsm.evaluate import expected_cost
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_FSM, MANUAL_VECTOR, decode
from pfsm.params import load_params, params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import INPUTS, load_surfaces, specialise

PRIOR_MANUAL = expected_cost(build_chain(MANUAL_FSM, params_from_scenario(DEFAULT_SCENARIO))).expected_cost
OTHER = replace(DEFAULT_SCENARIO, horizon_s=60.0)


def run_json(capsys, *argv):
    code = main([*argv, "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out), out.err


def test_the_built_in_scenario_reads_the_embedded_file_and_paper_the_prior():
    assert choose_model(None, scenario=DEFAULT_SCENARIO).file == str(EMBEDDED_PARAMS)
    assert choose_model(None, scenario=DEFAULT_SCENARIO, model="paper").file is None
    assert choose_model("p.json", scenario=OTHER).file == "p.json"
    other = choose_model(None, scenario=OTHER)
    assert other.file is None and "pfsm calibrate --from-sim --scenario" in other.note
    with pytest.raises(InvalidParams, match="built-in scenario"):
        choose_model(None, scenario=OTHER, model="rates")
    # the Python verb answers on the same model as the command line
    assert load_params(None, scenario=DEFAULT_SCENARIO).model == "rates"
    assert load_params(None, scenario=DEFAULT_SCENARIO, model="paper").name == \
        params_from_scenario(DEFAULT_SCENARIO).name


def test_cost_names_its_model_and_paper_reproduces_table_iv(capsys):
    out, _ = run_json(capsys, "cost", "--manual")
    assert out["model"] == "rates"
    assert out["model_source"] == {"name": EMBEDDED_NAME, "source": str(EMBEDDED_PARAMS),
                                   "perception": "rates"}
    # the embedded model is not the prior: the Fig. 2 FSM costs 0.34-0.36 in pymunk
    assert 0.30 < out["expected_cost"] < 0.42
    paper, _ = run_json(capsys, "cost", "--manual", "--model", "paper")
    assert paper["expected_cost"] == pytest.approx(PRIOR_MANUAL, abs=1e-15)
    assert paper["model"] == "paper" and paper["model_source"]["name"] == "Table IV prior"


def test_another_scenario_says_once_that_the_prior_answers(capsys, tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"horizon_s": 60.0}))
    out, err = run_json(capsys, "cost", "--manual", "--scenario", str(path))
    assert out["model"] == "paper" and out["model_source"]["source"].startswith("paper")
    assert err.count("Table IV prior") == 1 and "pfsm calibrate --from-sim" in err


@pytest.mark.parametrize("command", [["export", "--format", "drn"], ["verify"]])
def test_every_answer_names_its_model(capsys, tmp_path, command):
    extra = ["-o", str(tmp_path / "x.drn")] if command[0] == "export" else []
    out, _ = run_json(capsys, *command, "--manual", *extra)
    assert out["model_source"]["name"] == EMBEDDED_NAME


def test_interval_answers_on_the_rate_model_are_sampled_draws(capsys):
    a, _ = run_json(capsys, "cost", "--manual", "--interval", "--samples", "12", "--seed", "3")
    b, _ = run_json(capsys, "cost", "--manual", "--interval", "--samples", "12", "--seed", "3")
    c = a["interval"]["cost"]
    assert a["interval"] == {**b["interval"], "wall_seconds": a["interval"]["wall_seconds"]}
    assert c["nominal"] == pytest.approx(a["expected_cost"], abs=1e-12)
    assert c["attained"][0] <= c["nominal"] <= c["attained"][1]
    assert c["attained"][0] < c["attained"][1]  # the rates' uncertainty moves the cost
    assert c["sound"] is None and a["interval"]["method"].startswith("sampled")


def _embedded_surfaces():
    return load_surfaces(EMBEDDED_PARAMS, scenario=DEFAULT_SCENARIO)


def test_an_input_far_outside_the_design_is_held_at_its_edge_and_said():
    params = load_params(None, scenario=DEFAULT_SCENARIO)
    surf = _embedded_surfaces()
    v = MANUAL_VECTOR.copy()
    v[10] = 0.02  # a_LF far below the design's 0.1
    far = specialise(params, surf, decode(v))
    v[10] = 0.1
    edge = specialise(params, surf, decode(v))
    assert far.inputs["a_LF"] == 0.1 and any("edge 0.1" in e for e in far.extrapolated)
    assert not edge.extrapolated
    cost = expected_cost(build_chain(decode(v), far.params)).expected_cost
    assert cost == pytest.approx(expected_cost(build_chain(decode(v), edge.params)).expected_cost)


_DISCRETE = [1, 2, 1, 0, 4, 6, 3, 3]


@settings(max_examples=12, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8))
def test_every_continuous_part_of_the_grammar_gets_an_answer(u):
    """No vector the grammar accepts is refused, and each answer is a cost of eq. 1."""
    params = load_params(None, scenario=DEFAULT_SCENARIO)
    v = np.array(_DISCRETE + list(u), dtype=float)
    spec = specialise(params, _SURF, decode(v, DEFAULT_SHAPE))
    for name, x in spec.inputs.items():
        inp = next(i for i in INPUTS if i.name == name)
        assert inp.low - 0.05 - 1e-12 <= x <= inp.high + 0.05 + 1e-12
    cost = expected_cost(build_chain(decode(v, DEFAULT_SHAPE), spec.params)).expected_cost
    assert 0.0 <= cost <= 1.0


_SURF = _embedded_surfaces()


def _cost(v) -> float:
    params = load_params(None, scenario=DEFAULT_SCENARIO)
    fsm = decode(np.asarray(v, dtype=float))
    return expected_cost(build_chain(fsm, specialise(params, _SURF, fsm).params)).expected_cost


def test_two_slots_of_one_behaviour_are_each_read_at_their_own_parameters():
    # slot 0 hands over to slot 1 at once (always), and slot 1 never leaves (white and black
    # at once): the robot runs slot 1's Braitenberg the whole episode
    handed = [1, 1, 1, 0, 0, 0, 2, 5]
    own = _cost(handed + [0.5, 0.25, 0.9, 0.3, 0.25, 0.25, 0.25, 0.25])
    both = _cost(handed + [0.9, 0.3, 0.9, 0.3, 0.25, 0.25, 0.25, 0.25])
    first = _cost(handed + [0.5, 0.25, 0.5, 0.25, 0.25, 0.25, 0.25, 0.25])
    assert own == pytest.approx(both, abs=1e-12)
    assert abs(own - first) > 0.01  # slot 1's parameters matter, not slot 0's
    spec = specialise(load_params(None, scenario=DEFAULT_SCENARIO), _SURF,
                      decode(np.array(handed + [0.5, 0.25, 0.9, 0.3, 0.25, 0.25, 0.25, 0.25])))
    assert spec.params.slots is not None and spec.params.slots[0] is None
    assert not any("one parameter set" in a for a in spec.approximations)


def test_a_robust_ranking_on_the_rate_model_takes_the_highest_drawn_cost(capsys):
    from pfsm.paramfile import read_param_file
    from pfsm.rank import rank_all
    from pfsm.ratedraws import robust_rank_draws
    from pfsm.seeding import make_generator

    params = load_params(None, scenario=DEFAULT_SCENARIO)
    rank = rank_all(params, horizon_steps=200)
    data = read_param_file(EMBEDDED_PARAMS)
    robust = robust_rank_draws(rank, data, scenario=DEFAULT_SCENARIO, k=3, samples=2, seed=7)
    # by hand: the same two draws, each a whole ranking
    rng, _ = make_generator(7)
    worst = np.array(rank.chain_costs)
    for _ in range(2):
        drawn = rank_all(load_params_from(data, rng), horizon_steps=200)
        np.maximum.at(worst, rank.chain_of, drawn.costs)
    assert np.array_equal(robust.worst, worst) and (robust.worst >= rank.chain_costs).all()
    top = robust.top(3)
    assert [t["worst_cost"] for t in top] == sorted(t["worst_cost"] for t in top)
    assert main(["rank", "--robust", "--require", 'P>=0.8 [ F<=1201 "done" ]']) == 2
    assert "not drawn" in capsys.readouterr().err


def load_params_from(data, rng):
    from pfsm.params import params_from_dict
    from pfsm.ratedraws import _drawn

    return params_from_dict(_drawn(data, rng), scenario=DEFAULT_SCENARIO, model="rates")


def test_draws_refuse_a_file_without_a_rate_model_at_once():
    from pfsm.ratedraws import drawn_params

    with pytest.raises(InvalidParams, match="no calibrated rate model"):
        drawn_params({"speeds": {}}, 0, scenario=DEFAULT_SCENARIO)
