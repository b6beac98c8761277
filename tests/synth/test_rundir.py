"""The run directory is exactly docs/results-format.md's, and the report's reader accepts it."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pfsm.grammar import decode, default_continuous, parse_vector
from synth.accounting import EVALUATION_COLUMNS
from synth.approaches import run_approach
from synth.files import atomic_write_text, csv_text
from synth.rundir import RunDir
from tests.synth.tiny import tiny

CONFIG_KEYS = {"approach", "preset", "seed", "budgets", "particles", "scenario", "params_file",
               "params_sources", "command", "versions", "started"}
RESULT_KEYS = {"vector", "cost", "evaluations", "wall_seconds", "seed", "stages", "time_ratio"}
HISTORY = ["stage", "level", "iteration", "evaluations", "evaluations_submicro_equiv",
           "best_cost", "best_vector", "wall_seconds"]


@pytest.fixture(scope="module")
def a2_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("a2")
    res = run_approach("A2", seed=9, out=out, command=["pfsm", "synth", "--approach", "A2"],
                       **tiny("A2"))
    return out, res


def test_files_and_keys(a2_run):
    out, res = a2_run
    names = {p.name for p in out.iterdir()}
    assert {"config.json", "evaluations.csv", "history.csv", "checkpoint.json", "result.json",
            "final_fsm.json"} <= names
    assert not [n for n in names if n.endswith(".tmp")]
    config = json.loads((out / "config.json").read_text())
    assert CONFIG_KEYS <= set(config)
    assert config["budgets"] == {"submicro": 32}
    assert config["particles"] == {"discrete": 4, "continuous": 4}
    assert config["command"] == ["pfsm", "synth", "--approach", "A2"]
    assert config["versions"]["numpy"] == np.__version__
    assert config["scenario"]["arena_width_m"] == 2.0
    result = json.loads((out / "result.json").read_text())
    assert RESULT_KEYS <= set(result)
    assert result == json.loads(json.dumps(res.to_dict()))
    assert [s["name"] for s in result["stages"]] == ["discrete", "continuous"]
    assert result["time_ratio"] is None  # no microscopic evaluation in A2
    assert json.loads((out / "final_fsm.json").read_text()) == decode(res.vector).to_dict()


def test_tables(a2_run):
    out, res = a2_run
    ev = pd.read_csv(out / "evaluations.csv")
    assert list(ev.columns) == list(EVALUATION_COLUMNS)
    assert len(ev) == res.evaluations["submicro"] == 32
    assert set(ev["level"]) == {"submicro"} and set(ev["approach"]) == {"A2"}
    assert ev["t_seconds"].is_monotonic_increasing
    assert (ev["wall_seconds"] > 0).all() and ev["seed"].notna().all()
    for text in ev["candidate"]:
        assert parse_vector(text).size == 16
    # the continuous stage's first candidate is the frozen discrete part's defaults
    first = parse_vector(ev[ev["stage"] == "continuous"]["candidate"].iloc[0])
    assert np.array_equal(first[8:], default_continuous(first[:8]))
    hist = pd.read_csv(out / "history.csv")
    assert list(hist.columns[:8]) == HISTORY
    assert hist["evaluations"].is_monotonic_increasing
    assert hist["evaluations"].iloc[-1] == 32
    assert (hist["evaluations_submicro_equiv"] == hist["evaluations"]).all()
    # the final best of the run is the result
    assert hist["best_cost"].iloc[-1] == pytest.approx(res.search_cost)
    # the final cost is the mean of the final candidate's own samples in the table
    final = ev[ev["candidate"].map(lambda t: np.array_equal(parse_vector(t), res.vector))]
    final = final[final["stage"] == "continuous"]
    assert final["cost"].mean() == pytest.approx(res.search_cost)


def test_the_report_reads_it(a2_run):
    from reports.load import load_run

    out, res = a2_run
    run = load_run(out)
    assert run.finished and run.approach == "A2"
    assert run.history is not None and len(run.history) == len(res.history)


def test_atomic_write_and_csv(tmp_path):
    p = atomic_write_text(tmp_path / "a.txt", "hello")
    assert p.read_text() == "hello"
    assert list(tmp_path.iterdir()) == [p]
    assert csv_text(["a", "b"], [[1, None], ["x y, z", float("nan")]]) == \
        'a,b\n1,\n"x y, z",\n'
    f = tmp_path / "file"
    f.write_text("x")
    from pfsm.errors import SynthesisError

    with pytest.raises(SynthesisError, match="is a file"):
        RunDir(f)


def test_a_directory_with_only_a_config_may_start_again(tmp_path):
    # a run killed before its first checkpoint leaves config.json alone: nothing to resume
    (tmp_path / "config.json").write_text("{}")
    res = run_approach("A1", seed=2, out=tmp_path, **tiny("A1"))
    assert json.loads((tmp_path / "config.json").read_text())["seed"] == 2
    assert (tmp_path / "result.json").exists() and res.evaluations["submicro"] == 32
