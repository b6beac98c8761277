"""``pfsm synth``: the JSON keys of docs/synthesis.md, readable output, and exit 2 on user errors."""

from __future__ import annotations

import json

import pytest

from pfsm.cli.main import main

TINY = ["--budget", "full=32", "--particles", "4", "--horizon", "20", "--workers", "1",
        "--no-progress"]


def test_json_keys(capsys, tmp_path):
    code = main(["synth", "--approach", "A1", "--seed", "3", "--out", str(tmp_path), "--json",
                 *TINY])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert {"vector", "cost", "evaluations", "wall_seconds", "seed"} <= set(out)
    assert out["seed"] == 3 and len(out["vector"]) == 16
    assert out["evaluations"] == {"micro-exact": 0, "micro-mc": 0, "submicro": 32}
    cfg = json.loads((tmp_path / "config.json").read_text())
    assert cfg["command"][:3] == ["pfsm", "synth", "--approach"] or cfg["command"][0] == "pfsm"


def test_text_output(capsys):
    assert main(["synth", "--approach", "A1", *TINY]) == 0
    text = capsys.readouterr().out
    assert "A1 (quick, seed 0)" in text and "32 submicro" in text


@pytest.mark.parametrize("argv, words", [
    (["--approach", "A9"], "approach 'A9' is unknown"),
    (["--approach", "A1", "--budget", "10"], "allows no iteration"),
    (["--approach", "A1", "--budget", "full=10", "--budget", "20"], "not both"),
    (["--approach", "A1", "--preset", "huge"], "preset 'huge' is unknown"),
    (["--approach", "A1", "--scheduler", "nowhere"], "malformed"),
    (["--approach", "A1", "--resume"], "resume needs the run directory"),
])
def test_user_errors_exit_2_with_one_line(capsys, argv, words):
    assert main(["synth", *argv, "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and err[0].startswith("pfsm synth: error:")


def test_bad_budget_text_is_an_argparse_error(capsys):
    with pytest.raises(SystemExit) as e:
        main(["synth", "--approach", "A1", "--budget", "lots"])
    assert e.value.code == 2
    assert "STAGE=N" in capsys.readouterr().err


def test_progress_bar_on_stderr_and_json_alone_on_stdout(capsys):
    argv = [a for a in TINY if a != "--no-progress"]
    assert main(["synth", "--approach", "A1", "--json", *argv]) == 0
    cap = capsys.readouterr()
    json.loads(cap.out)  # stdout holds exactly one JSON object
    assert "A1 full (submicro)" in cap.err and "it 2, best" in cap.err and "evals 32" in cap.err
