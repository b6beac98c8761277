"""A ``pfsm synth`` process killed with SIGKILL mid-run resumes to exactly the result of an
uninterrupted run with the same seed; a damaged checkpoint is refused with a clear message."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

ARGS = ["synth", "--approach", "A2", "--seed", "17", "--budget", "discrete=64",
        "--budget", "continuous=48", "--particles", "4", "--horizon", "20", "--workers", "1",
        "--no-progress", "--json"]


def _pfsm(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pfsm.cli.main", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=Path(__file__).resolve().parents[2])


def _spawn(out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pfsm.cli.main", *ARGS, "--out", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            cwd=Path(__file__).resolve().parents[2])


def _checkpoint_iterations(out: Path) -> int:
    try:
        state = json.loads((out / "checkpoint.json").read_text())["state"]
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return 0
    return len(state["ledger"]["history"])


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    ref_dir, run_dir = tmp_path / "ref", tmp_path / "run"
    ref = _pfsm(*ARGS, "--out", str(ref_dir))
    assert ref.returncode == 0, ref.stderr
    want = json.loads(ref.stdout)

    proc = _spawn(run_dir)
    try:
        deadline = time.monotonic() + 60
        # Kill after the second checkpoint (mid stage 1 of 2), while the run goes on.
        while _checkpoint_iterations(run_dir) < 2 and time.monotonic() < deadline:
            assert proc.poll() is None, "the run ended before it could be killed"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == -signal.SIGKILL
    assert not (run_dir / "result.json").exists()
    assert 2 <= _checkpoint_iterations(run_dir) < len(pd.read_csv(ref_dir / "history.csv"))

    resumed = _pfsm(*ARGS, "--out", str(run_dir), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    got = json.loads(resumed.stdout)
    for key in ("vector", "cost", "evaluations", "seed"):
        assert got[key] == want[key], key
    cols = ["stage", "level", "iteration", "candidate", "seed", "cost"]
    a = pd.read_csv(ref_dir / "evaluations.csv")[cols]
    b = pd.read_csv(run_dir / "evaluations.csv")[cols]
    pd.testing.assert_frame_equal(a, b)
    ha = pd.read_csv(ref_dir / "history.csv")[["stage", "iteration", "evaluations", "best_cost"]]
    hb = pd.read_csv(run_dir / "history.csv")[["stage", "iteration", "evaluations", "best_cost"]]
    pd.testing.assert_frame_equal(ha, hb)


def test_damaged_or_foreign_checkpoints_are_refused(tmp_path):
    out = tmp_path / "run"
    assert _pfsm(*ARGS, "--out", str(out)).returncode == 0
    other = [a if a != "17" else "18" for a in ARGS]
    r = _pfsm(*other, "--out", str(out), "--resume")
    assert r.returncode == 2 and "belongs to another run" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    cp = out / "checkpoint.json"
    cp.write_text(cp.read_text().replace('"stage_index":2', '"stage_index":1'))
    r = _pfsm(*ARGS, "--out", str(out), "--resume")
    assert r.returncode == 2 and "corrupted" in r.stderr
    cp.write_text("{not json")
    r = _pfsm(*ARGS, "--out", str(out), "--resume")
    assert r.returncode == 2 and "corrupted" in r.stderr and "Traceback" not in r.stderr
