"""The microscopic commands: cost, export, rank, render of PFSMs and products; bad input."""

import json

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.evaluate import expected_cost
from pfsm.grammar import MANUAL_FSM
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO

MANUAL_COST = expected_cost(build_chain(MANUAL_FSM, params_from_scenario(DEFAULT_SCENARIO))).expected_cost


def run_json(capsys, *argv):
    code = main([*argv, "--json"])
    out = capsys.readouterr()
    assert code == 0, out.err
    return json.loads(out.out)


def test_cost_exact(capsys):
    out = run_json(capsys, "cost", "--manual", "--model", "paper")
    assert out["expected_cost"] == pytest.approx(MANUAL_COST, abs=1e-15)
    assert out["method"] == "exact" and out["horizon_steps"] == 1200 and out["dt_s"] == 0.1
    assert out["storm_property"] == 'R{"cost"}=? [ C<=1201 ]'
    short = run_json(capsys, "cost", "[1 2 1 0 4 6 3 3]", "--horizon", "30", "--model", "paper")
    assert short["horizon_steps"] == 300 and short["storm_property"].endswith("C<=301 ]")


def test_cost_mc(capsys):
    a = run_json(capsys, "cost", "--manual", "--method", "mc", "--runs", "400", "--seed", "5",
                 "--model", "paper")
    b = run_json(capsys, "cost", "--manual", "--method", "mc", "--runs", "400", "--seed", "5",
                 "--model", "paper")
    assert a["expected_cost"] == b["expected_cost"] and a["runs"] == 400 and a["seed"] == 5
    assert a["std_error"] > 0 and abs(a["expected_cost"] - MANUAL_COST) < 5 * a["std_error"]


def test_cost_with_params_file(capsys, tmp_path):
    data = {"speeds": {"BB": 0.08, "LF": 0.2},
            "delays": {"T_OS_NO_BB": 4.6, "T_OC_NO_LF": 1.0, "T_WF_GF_BB": 10.0,
                       "T_BF_GF_BB": 7.5, "E_dist_LF": 1.4},
            "probabilities": {}, "intervals": {}, "samples": {}, "dt_s": 0.1}
    path = tmp_path / "P.json"
    path.write_text(json.dumps(data))
    out = run_json(capsys, "cost", "--manual", "--params", str(path))
    # the same numbers as the prior: the same cost
    assert out["expected_cost"] == pytest.approx(MANUAL_COST, abs=1e-12)


@pytest.mark.parametrize("fmt", ["drn", "prism"])
def test_export(capsys, tmp_path, fmt):
    target = tmp_path / f"m.{fmt}"
    out = run_json(capsys, "export", "--manual", "--format", fmt, "-o", str(target),
                   "--model", "paper")
    assert out["path"] == str(target) and target.is_file()
    assert out["states"] == 16 and out["transitions"] == 77
    pytest.importorskip("stormpy")
    from verify import storm

    model = storm.build_from_drn(target) if fmt == "drn" else storm.build_from_prism(target)
    assert storm.check(model, out["storm_property"]) / 1200 == pytest.approx(MANUAL_COST, abs=1e-9)


def test_rank(capsys):
    out = run_json(capsys, "rank", "--top", "3", "--model", "paper")
    assert out["vectors"] == 86_436 and 0 < out["distinct"] < out["vectors"]
    assert len(out["top"]) == 3 and out["top"][0]["cost"] <= out["top"][1]["cost"]
    assert len(out["top"][0]["vector"]) == 16
    assert out["manual_rank"] >= 1 and out["manual_cost"] == pytest.approx(MANUAL_COST)
    assert out["wall_seconds"] > 0


@pytest.mark.parametrize("argv", [
    ["render", "--pfsm", "floor", "--behavior", "BB"],
    ["render", "--pfsm", "collision", "--behavior", "LF"],
    ["render", "--pfsm", "collision", "--behavior", "3"],
    ["render", "--product", "--manual"],
])
def test_render(capsys, tmp_path, argv):
    target = tmp_path / "g.svg"
    out = run_json(capsys, *argv, "-o", str(target), "--model", "paper")
    svg = target.read_text()
    assert out["path"] == str(target) and "<svg" in svg
    if "--product" in argv:
        assert svg.count('class="node"') == 15 + 1  # 15 states and the start point
    elif "floor" in argv:
        assert "P_GF&#45;BF = 0.00195" in svg


def bad(tmp_path, data):
    p = tmp_path / "bad.json"
    p.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(p)


GOOD = {"speeds": {"BB": 0.08, "LF": 0.2},
        "delays": {"T_OS_NO_BB": 4.6, "T_OC_NO_LF": 1.0, "T_WF_GF_BB": 10.0, "T_BF_GF_BB": 7.5,
                   "E_dist_LF": 1.4},
        "probabilities": {}, "intervals": {}, "samples": {}, "dt_s": 0.1}


@pytest.mark.parametrize("case", [
    lambda t: ["cost", "--manual", "--params", bad(t, "{oops")],
    lambda t: ["cost", "--manual", "--params", bad(t, {"speeds": {}})],
    lambda t: ["cost", "--manual", "--params", bad(t, {**GOOD, "probabilities": {"BB": {"GF-BF": 2}}})],
    lambda t: ["cost", "--manual", "--params",
               bad(t, {**GOOD, "probabilities": {"LF": {"OS-OC": 0.6, "OS-NO": 0.6}}})],
    lambda t: ["cost", "--manual", "--params", str(t / "missing.json")],
    lambda t: ["cost", "--manual", "--horizon", "0"],
    lambda t: ["cost", "--manual", "--horizon", "-5"],
    lambda t: ["cost", "--manual", "--horizon", "0.01"],
    lambda t: ["cost", "--manual", "--horizon", "nan"],
    lambda t: ["cost", "[1 2 1 0 4 6 3 9]"],
    lambda t: ["cost", "[1 2 1 0 4 6 3]"],
    lambda t: ["cost", "[4 2 1 0 4 6 3 3]"],
    lambda t: ["cost", "--manual", "--method", "mc", "--runs", "1"],
    lambda t: ["cost", "--manual", "--method", "mc", "--runs", "10000000000000"],
    lambda t: ["export", "--manual", "-o", str(t / "x.drn"), "--horizon", "-1"],
    lambda t: ["rank", "--params", bad(t, [1, 2])],
    lambda t: ["render", "--pfsm", "floor", "--behavior", "XX", "-o", str(t / "x.svg")],
])
def test_bad_input_exits_2_with_one_line(capsys, tmp_path, case):
    code = main(case(tmp_path))
    err = capsys.readouterr().err
    assert code == 2
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in err


def test_mc_and_exact_outputs_are_json_numbers(capsys):
    out = run_json(capsys, "cost", "--manual", "--method", "mc", "--runs", "50", "--seed", "1")
    assert all(isinstance(x, (int, float)) for x in out["vector"])
    assert np.isfinite(out["expected_cost"])


def test_storm_adapter_without_stormpy(monkeypatch):
    import sys

    from pfsm.errors import DependencyMissing
    from verify import storm

    monkeypatch.setitem(sys.modules, "stormpy", None)  # makes `import stormpy` fail
    with pytest.raises(DependencyMissing, match="stormpy"):
        storm.build_dtmc(np.eye(2), {})


def test_rank_starts_without_the_heavy_libraries():
    """`pfsm rank` (and every command's parser) is built without scipy, pandas, sympy, stormpy
    or matplotlib: the parser of another command importing one cost the rank a second."""
    import subprocess
    import sys

    code = ("import sys, io, contextlib\n"
            "from pfsm.cli.main import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    assert main(['rank', '--json']) == 0\n"
            "heavy = [m for m in ('scipy', 'pandas', 'sympy', 'stormpy', 'matplotlib')\n"
            "         if m in sys.modules]\n"
            "print(','.join(heavy))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
