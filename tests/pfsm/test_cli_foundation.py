"""The command line of the foundation: decode, encode, render, scenario show."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from pfsm.cli.main import main
from pfsm.grammar import MANUAL_VECTOR

FIG2 = "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 0.25]"


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_decode_manual_json_reproduces_fig2(capsys):
    code, out, _ = run(capsys, "decode", "--manual", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["initial_state"] == 0
    assert [s["behavior"] for s in data["states"]] == ["BB", "LF"]
    assert data["states"][0]["params"] == [0.5, 0.25]
    t = data["transitions"]
    assert [(x["source"], x["destination"]) for x in t] == [(0, 1), (1, 0)]
    assert [c["id"] for c in t[0]["conditions"]] == [4, 6]
    assert [c["param"] for c in t[0]["conditions"]] == [0.25, 0.35]
    assert [c["name"] for c in t[1]["conditions"]] == ["obstacle", "obstacle"]
    assert data["vector"] == list(MANUAL_VECTOR)


def test_decode_vector_text_and_pieces(capsys):
    code, out, _ = run(capsys, "decode", FIG2)
    assert code == 0 and "state 0 (initial): BB" in out
    code, out2, _ = run(capsys, "decode", *FIG2.strip("[]").split())
    assert out2 == out
    code, out3, _ = run(capsys, "decode", "[1 2 1 0 4 6 3 3]")  # discrete part only
    assert out3 == out.replace("(threshold 0.35)", "(threshold 0.25)")  # defaults by condition


def test_encode_inverts_decode(capsys, tmp_path):
    _, out, _ = run(capsys, "decode", "--manual", "--json")
    f = tmp_path / "fsm.json"
    f.write_text(out)
    code, out, _ = run(capsys, "encode", str(f), "--json")
    assert code == 0 and json.loads(out)["vector"] == list(MANUAL_VECTOR)


@pytest.mark.parametrize("argv,needle", [
    (["decode", "[1 2 1 0 4 9 3 3]"], "position 5 (part C[1])"),
    (["decode", "[1 2 1 0 4 6 3]"], "has 7 values"),
    (["decode", "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 1.25]"], "part A_C[3]"),
    (["decode", "1 2 x"], "not a number"),
    (["decode"], "no FSM given"),
    (["decode", "--manual", "--states", "3"], "--manual"),
    (["decode", "--states", "0", "1"], "n_states"),
    (["encode", "/nonexistent.json"], "does not exist"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err


def test_other_shape_on_the_command_line(capsys):
    v = " ".join(["1", "2", "3"] + ["1", "2", "0", "2", "0", "1"] + ["3"] * 6)
    code, out, _ = run(capsys, "decode", v, "--states", "3", "--conditions", "1", "--json")
    data = json.loads(out)
    assert code == 0 and len(data["states"]) == 3 and len(data["transitions"]) == 6
    assert [s["params"] for s in data["states"]] == [[0.5, 0.25], [0.5, 0.0], [0.5, 0.0]]
    assert all(g["param"] == 0.25 for t in data["transitions"] for g in t["conditions"])


def test_scenario_show_keys(capsys):
    code, out, _ = run(capsys, "scenario", "show", "--json")
    data = json.loads(out)
    for key in ["A_WF", "A_BF", "P_i_WF", "P_i_BF", "P_i_GF", "A_OS", "A_OC", "g_BF", "g_WF",
                "g_OS", "g_OC", "g_WS", "A_S_floor", "A_S_obstacles"]:
        assert key in data["derived"]
    assert data["base"]["arena_width_m"] == 2.0


@pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz dot not installed")
def test_render_manual(capsys, tmp_path):
    code, out, _ = run(capsys, "render", "--manual", "-o", str(tmp_path / "fig2.svg"), "--json")
    assert code == 0 and (tmp_path / "fig2.svg").read_text().lstrip().startswith("<?xml")
    assert json.loads(out)["path"].endswith("fig2.svg")


def test_console_script_runs():
    exe = shutil.which("pfsm", path=str(__import__("pathlib").Path(sys.executable).parent))
    assert exe is not None
    r = subprocess.run([exe, "decode", "--manual"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "LF light following" in r.stdout
