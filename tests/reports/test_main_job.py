"""`pfsm run`: the calibration written, recorded and reused, designed and verified on, its fidelity
measured and reported; `--params` skips it, `--log` calibrates from logs; bad input is one line.

Tiny settings (5 s episodes, a handful of episodes) keep every run to seconds; the logic does
not depend on them.
"""

from __future__ import annotations

import contextlib
import importlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfsm.cli.main import main
from pfsm.scenario import DEFAULT_SCENARIO

TINY = ["--horizon", "5", "--repetitions", "1", "--approaches", "A3x", "--reeval-episodes", "3",
        "--fixed-episodes", "2", "--validation-panel", "2", "--validation-episodes", "2",
        "--workers", "1", "--quiet"]


def _run(capsys, *args: str) -> dict:
    code = main(["run", *args, *TINY, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    return json.loads(captured.out)


def _error(err: str) -> str:
    """The one error line of a failed command (after any status lines), asserted to be one."""
    lines = err.strip().splitlines()
    errors = [line for line in lines if line.startswith("pfsm run: error:")]
    assert len(errors) == 1 and lines[-1] == errors[0], err
    return errors[0]


def _mtimes(out: Path) -> dict[str, int]:
    names = ["calibration.json", "calibration_validation.json", "calibration_validation.csv",
             *(str(p.relative_to(out)) for p in sorted((out / "parts" / "fidelity").glob("*")))]
    return {n: (out / n).stat().st_mtime_ns for n in names}


@pytest.fixture(scope="module")
def main_job(tmp_path_factory):
    base = tmp_path_factory.mktemp("main-job")
    out, report = base / "campaign", base / "report.html"
    buf = io.StringIO()  # capsys is per test; this fixture is per module
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        code = main(["run", "--out", str(out), "-o", str(report), "--calibration-episodes", "2",
                     "--fallback", *TINY, "--json"])
    assert code == 0
    return out, report, json.loads(buf.getvalue())


def test_the_calibration_is_written_and_recorded(main_job):
    out, _, payload = main_job
    meta = json.loads((out / "campaign.json").read_text())
    own = str(out / "calibration.json")
    assert meta["params_file"] == own == payload["params_file"]
    # the settings name no path: a campaign moved elsewhere stays the same campaign
    assert meta["settings"]["params_file"] is None
    assert meta["settings"]["calibration"] == {"source": "pymunk", "episodes": 2,
                                               "model": "rates", "fallback": True}
    record = meta["calibration"]
    assert record["source"] == "pymunk" and record["file"] == "calibration.json"
    assert isinstance(record["seed"], int) and record["wall_seconds"] > 0
    assert payload["calibration"] == record
    params = json.loads((out / "calibration.json").read_text())
    assert params["generated"]["seed"] == record["seed"] and "rate_model" in params
    assert record["fallbacks"] == params["rate_model"]["fallbacks"]  # 5 s episodes are short


def test_synthesis_and_verification_use_the_calibrated_file(main_job):
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.grammar import decode
    from pfsm.params import load_params

    out, _, _ = main_job
    config = json.loads((out / "runs" / "A3x" / "rep0" / "config.json").read_text())
    assert Path(config["params_file"]) == (out / "calibration.json").resolve()
    scenario = DEFAULT_SCENARIO.with_(horizon_s=5.0)
    params = load_params(out / "calibration.json", scenario=scenario)
    assert params.model == "rates" and config["params_name"] == params.name
    best = json.loads((out / "best.json").read_text())
    for entry in best.values():
        cost = expected_cost(build_chain(decode(np.asarray(entry["vector"])), params),
                             scenario.horizon_steps).expected_cost
        assert entry["verification"]["expected_cost_micro"] == pytest.approx(cost, abs=1e-12)


def test_validation_and_explanations_are_stored(main_job):
    out, _, payload = main_job
    table = pd.read_csv(out / "calibration_validation.csv")
    assert list(table.fsm[:4]) == ["manual", "BB only", "LF only", "SP only"] and len(table) == 6
    summary = json.loads((out / "calibration_validation.json").read_text())
    assert summary["settings"]["panel"] == 2 and summary["settings"]["episodes"] == 2
    assert summary["fsms"] == 6 and np.allclose(summary["panel"][0]["micro_cost"],
                                                table.micro_cost[0])
    fidelity = json.loads((out / "fidelity.json").read_text())
    assert fidelity["model"] == "rates" and fidelity["calibration"]["source"] == "pymunk"
    assert [e["label"] for e in fidelity["fsms"]] == ["manual", "A3x"]
    reeval = pd.read_csv(out / "reeval.csv")
    best = json.loads((out / "best.json").read_text())
    for e in fidelity["fsms"]:
        # the pymunk side is the re-evaluation's episodes of the best FSM, bit for bit
        full = reeval[(reeval.approach == e["label"]) & (reeval.variant == "full")
                      & (reeval.repetition == best[e["label"]]["repetition"])]
        assert e["sim"]["costs"] == full.cost.tolist()
        assert e["sim_mean"] == pytest.approx(full.cost.mean())
        # the prediction is the verification's exact cost on the same file
        assert e["micro_cost"] == pytest.approx(
            best[e["label"]]["verification"]["expected_cost_micro"], abs=1e-9)
        assert e["gap"] == pytest.approx(e["micro_cost"] - e["sim_mean"])
        assert len(e["times_s"]) == len(e["micro"]["done"]) == len(e["sim"]["done"])
    assert set(payload["fidelity"]["gaps"]) == {"manual", "A3x"}
    assert payload["fidelity"]["validation"]["spearman"] == summary["spearman"]


def test_the_report_has_the_fidelity_section(main_job):
    _, report, _ = main_job
    text = report.read_text()
    section = text[text.index('id="fidelity"'):text.index('id="pfsms"')]
    assert "calibrated rate model" in section and "calibrated by this campaign from pymunk" in section
    for fid in ("fig-calibration", "fig-fidelity"):
        assert re.search(rf'<figure id="{fid}"><svg', section), fid
    assert "<tr data-fsm='manual'>" in section and "<tr data-fsm='A3x'>" in section
    pfsms = text[text.index('id="pfsms"'):text.index('id="provenance"')]
    assert "does not read the per-step probabilities below" in pfsms  # the rate model's chain


def test_a_rerun_reuses_the_calibration_and_the_fidelity(main_job, capsys, monkeypatch):
    out, report, _ = main_job
    before = _mtimes(out)

    def boom(*_a, **_k):
        raise AssertionError("recomputed on a rerun")

    for module, name in (("calibrate.fromsim", "calibrate_from_sim"),
                         ("calibrate.validate", "validate"), ("calibrate.explain", "explain")):
        monkeypatch.setattr(importlib.import_module(module), name, boom)
    code = main(["run", "--out", str(out), "-o", str(report), "--calibration-episodes", "2",
                 "--fallback", *TINY, "--json"])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    assert "finished before, reused" in captured.err
    assert _mtimes(out) == before


def test_other_validation_settings_redo_the_validation_only(main_job, tmp_path, capsys):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(main_job[0], out)
    before = _mtimes(out)
    args = list(TINY)
    args[args.index("--validation-episodes") + 1] = "3"
    assert main(["run", "--out", str(out), "-o", str(tmp_path / "r.html"),
                 "--calibration-episodes", "2", "--fallback", *args]) == 0
    capsys.readouterr()
    after = _mtimes(out)
    assert after["calibration.json"] == before["calibration.json"]
    assert after["calibration_validation.json"] != before["calibration_validation.json"]
    assert json.loads((out / "calibration_validation.json").read_text())["episodes"] == 3
    assert after["parts/fidelity/A3x.json"] == before["parts/fidelity/A3x.json"]


def test_another_calibration_is_another_campaign(main_job, capsys):
    out, _, _ = main_job
    code = main(["run", "--out", str(out), "--calibration-episodes", "3", "--fallback", *TINY])
    assert code == 2 and "another campaign (calibration" in _error(capsys.readouterr().err)


def test_params_skips_the_calibration(main_job, tmp_path, capsys, monkeypatch):
    import shutil

    given = tmp_path / "P.json"
    shutil.copyfile(main_job[0] / "calibration.json", given)

    def boom(*_a, **_k):
        raise AssertionError("calibrated although --params was given")

    for module, name in (("calibrate.fromsim", "calibrate_from_sim"),
                         ("calibrate.pipeline", "calibrate_logs")):
        monkeypatch.setattr(importlib.import_module(module), name, boom)
    out = tmp_path / "c"
    payload = _run(capsys, "--out", str(out), "-o", str(tmp_path / "r.html"), "--params",
                   str(given))
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["params_file"] == str(given) == payload["params_file"]
    assert "calibration" not in meta and "calibration" not in meta["settings"]
    assert (out / "calibration.json").read_bytes() == given.read_bytes()  # the copy
    fidelity = json.loads((out / "fidelity.json").read_text())
    assert fidelity["calibration"] is None and fidelity["params_file"] == str(given)
    text = (tmp_path / "r.html").read_text()
    assert "the parameter file given to the campaign" in text


@pytest.fixture(scope="module")
def short_log(tmp_path_factory):
    base = tmp_path_factory.mktemp("log")
    log = base / "run.csv"
    assert main(["simulate", "--manual", "--episodes", "2", "--horizon", "5", "--seed", "1",
                 "--log", str(log)]) == 0
    return log


def test_a_log_too_short_for_the_rate_model_is_one_line(short_log, tmp_path, capsys):
    out = tmp_path / "c"
    code = main(["run", "--out", str(out), "--log", str(short_log), *TINY])
    assert code == 2 and "--fallback" in _error(capsys.readouterr().err)
    assert not (out / "campaign.json").exists()  # nothing recorded: other options may follow


def test_log_with_fallback_calibrates_from_the_log(short_log, tmp_path, capsys):
    out = tmp_path / "c"
    payload = _run(capsys, "--out", str(out), "-o", str(tmp_path / "r.html"), "--log",
                   str(short_log), "--fallback")
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["settings"]["calibration"] == {"source": "logs", "logs": [str(short_log)],
                                               "arena": None, "model": "rates",
                                               "fallback": True}
    assert meta["calibration"]["logs_read"] == [str(short_log)]
    params = json.loads((out / "calibration.json").read_text())
    assert params["logs"] == [str(short_log)]
    assert payload["fidelity"]["model"] == "rates"
    assert "calibrated by this campaign from the log(s)" in (tmp_path / "r.html").read_text()


@pytest.mark.parametrize("args,words", [
    (["--params", "P.json", "--log", "L.csv"], "--params"),
    (["--params", "P.json", "--fallback"], "--fallback"),
    (["--arena", "A.json"], "--arena"),
    (["--log", "L.csv", "--calibration-episodes", "3"], "--calibration-episodes"),
    (["--calibration-episodes", "0"], "calibration episodes"),
    (["--model", "magic"], "model"),
    (["--validation-episodes", "1"], "validation episodes"),
    (["--validation-panel", "-1"], "validation panel"),
    (["--log", "missing.csv"], "missing.csv"),
])
def test_bad_input_exits_2_with_one_line(args, words, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = main(["run", "--out", str(tmp_path / "c"), *TINY, *args])
    err = capsys.readouterr().err
    # refused before any work: the error is the only line
    assert code == 2 and err.count("\n") == 1 and words in err, err
    assert not (tmp_path / "c").exists()


def test_a_params_file_that_does_not_load_records_no_campaign(tmp_path, capsys):
    bad = tmp_path / "P.json"
    bad.write_text("{}")
    out = tmp_path / "c"
    code = main(["run", "--out", str(out), "--params", str(bad), *TINY])
    assert code == 2 and "P.json" in _error(capsys.readouterr().err)
    assert not (out / "campaign.json").exists()  # the right file may follow in the same --out


def test_a_synthesis_run_knows_its_rate_model(main_job):
    from pfsm.jsonable import to_jsonable
    from pfsm.params import load_params
    from synth.approaches import _params_digest
    from synth.checkpoint import config_fingerprint

    params = load_params(main_job[0] / "calibration.json", scenario=DEFAULT_SCENARIO)
    paper = params.with_(rates=None)
    # another rate model is another run; the paper's model keeps its earlier digest
    assert _params_digest(params) != _params_digest(paper)
    assert _params_digest(paper) == config_fingerprint(to_jsonable(paper.to_dict()))[:16]
