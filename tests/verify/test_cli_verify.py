"""``pfsm verify`` and the verification report."""

from __future__ import annotations

import json

import pytest

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.evaluate import completion, expected_cost
from pfsm.grammar import MANUAL_FSM, complete, decode
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO
from verify.findings import KINDS
from verify.report import ADVICE, verify_fsm

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def run_json(capfd, *argv):
    paper = [] if "--params" in argv or "--model" in argv else ["--model", "paper"]
    code = main(["verify", *argv, *paper, "--json"])
    out, err = capfd.readouterr()
    assert code == 0, err
    return json.loads(out)  # exactly one JSON object, nothing else on stdout


def test_manual_json_has_the_contract_keys(capfd):
    d = run_json(capfd, "--manual")
    assert d["findings"] == [] and d["max_severity"] is None
    chain = build_chain(MANUAL_FSM, PRIOR)
    props = {p["name"]: p for p in d["properties"]}
    assert all({"property", "value"} <= set(p) for p in d["properties"])
    assert props["expected_cost"]["value"] == pytest.approx(
        expected_cost(chain).expected_cost * 1200, abs=1e-9)
    assert props["completion"]["value"] == pytest.approx(
        completion(chain).p_done_by_step[1200], abs=1e-9)
    assert d["horizon_steps"] == 1200 and d["vector"][:8] == [1, 2, 1, 0, 4, 6, 3, 3]


def test_manual_text_summary_is_actionable(capfd):
    assert main(["verify", "--manual", "--sensitivity", "--model", "paper"]) == 0
    out, _ = capfd.readouterr()
    assert "structure: no findings" in out
    assert "task done within the horizon" in out and 'P=? [ F<=1201 "done" ]' in out
    assert "verdict: structurally sound" in out
    assert "calibrate first: BB GF-BF" in out


def test_bad_fsm_summary_names_errors_and_advice(capfd):
    assert main(["verify", "1 3 1 0 1 1 2 2", "--model", "paper"]) == 0
    out, _ = capfd.readouterr()
    assert "ERROR   task_impossible" in out and ADVICE["task_impossible"] in out
    assert "verdict: fix the errors above first" in out


def test_user_properties_and_horizon(capfd):
    d = run_json(capfd, "--manual", "--horizon", "10", "--property", 'P>=0.5 [ F<=101 "done" ]',
                 "--property", 'R{"cost"}=? [ C<=101 ]')
    user = [p for p in d["properties"] if p["name"] == "user"]
    assert [p["property"] for p in user] == ['P>=0.5 [ F<=101 "done" ]', 'R{"cost"}=? [ C<=101 ]']
    assert user[0]["value"] is False
    assert user[1]["value"] == pytest.approx(
        expected_cost(build_chain(MANUAL_FSM, PRIOR), 100).expected_cost * 100, abs=1e-9)
    assert d["horizon_steps"] == 100


@pytest.mark.parametrize(("argv", "needle"), [
    (["--property", 'P=? [ F "dne" ]'], "unknown label 'dne'"),
    (["--property", 'R{"x"}=? [ C<=3 ]'], "unknown reward model 'x'"),
    (["--property", 'P=? [ F "done"'], "does not parse"),
    (["--horizon", "0"], "--horizon"),
])
def test_bad_input_exits_2_with_one_line(capfd, argv, needle):
    assert main(["verify", "--manual", *argv, "--json"]) == 2
    out, err = capfd.readouterr()
    assert out == "" and needle in err and err.count("\n") == 1


def test_sensitivity_json_lists_every_parameter_largest_first(capfd):
    d = run_json(capfd, "--manual", "--sensitivity")
    entries = d["sensitivity"]["entries"]
    assert len(entries) == 51
    mags = [abs(e["d_cost"]) for e in entries]
    assert mags == sorted(mags, reverse=True)


def test_three_state_fsm_through_the_cli(capfd):
    d = run_json(capfd, "--states", "3", "1 2 3  1 2 0 0 0 1  4 6 3 3 2 6 3 3 0 0 0 0")
    kinds = {f["kind"] for f in d["findings"]}
    assert kinds <= set(KINDS)
    assert d["states"] > 0


def test_verify_fsm_result_object():
    res = verify_fsm(decode(complete("1 3 1 0 6 2 1 2")), PRIOR)
    assert res.max_severity == "warning"  # the unsatisfiable way back from stop
    assert res.property("completion").reported > 0
    assert {f.kind for f in res.findings} == {"unsatisfiable_transition", "sink"}
    assert "stops once the task is done" in res.summary()


def test_verify_fsm_needs_the_parameters():
    from pfsm.errors import InvalidParams

    with pytest.raises(InvalidParams, match="verify_fsm: the microscopic parameters are None"):
        verify_fsm(MANUAL_FSM, None)
