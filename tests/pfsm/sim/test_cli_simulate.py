import json

import pandas as pd

from pfsm.arena import load_arena
from pfsm.cli.main import main
from pfsm.sim.log import LOG_COLUMNS


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_log_and_picture(tmp_path, capsys):
    log = tmp_path / "runs.csv"
    pic = tmp_path / "p.png"
    code, out, err = run(capsys, "simulate", "--manual", "--episodes", "2", "--seed", "4",
                         "--horizon", "5", "--log", str(log), "--picture", str(pic), "--json")
    assert code == 0, err
    d = json.loads(out)
    assert len(d["costs"]) == 2 and d["seed"] == 4
    for key in ("mean", "std", "sim_seconds", "wall_seconds"):
        assert key in d
    table = pd.read_csv(log)
    assert tuple(table.columns) == LOG_COLUMNS
    assert sorted(table["run"].unique()) == [0, 1]
    for _run, g in table.groupby("run"):
        assert (g["t"].diff().dropna() > 0).all()
        arena = load_arena(tmp_path / g["arena"].iloc[0])
        assert 5 <= len(arena.obstacles) <= 7
    assert set(table["behavior"]) <= {"BB", "LF", "SP"}
    assert pic.stat().st_size > 1000


def test_fixed_layout_same_world(capsys):
    code, out, _ = run(capsys, "simulate", "--manual", "--episodes", "1", "--seed", "1",
                       "--horizon", "3", "--fixed-layout", "--json")
    assert code == 0 and json.loads(out)["fixed_layout"] is True


def test_bad_inputs_exit_2_with_one_line(tmp_path, capsys):
    bad_scenario = tmp_path / "s.json"
    bad_scenario.write_text('{"robot_radius_m": -1}')
    cases = [
        ("simulate", "[1 2 9]"),
        ("simulate", "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 7]"),
        ("simulate", "--manual", "--episodes", "0"),
        ("simulate", "--manual", "--workers", "-2"),
        ("simulate", "--manual", "--horizon", "-5"),
        ("simulate", "--manual", "--episodes", "1", "--horizon", "1e9"),
        ("simulate", "--manual", "--episodes", "1", "--horizon", "1e300"),
        ("simulate", "--manual", "--scenario", str(tmp_path / "missing.toml")),
        ("simulate", "--manual", "--scenario", str(bad_scenario)),
        ("simulate", "--manual", "--episodes", "1", "--horizon", "1", "--log", str(tmp_path / "x.txt")),
    ]
    for argv in cases:
        code, out, err = run(capsys, *argv)
        assert code == 2, argv
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
