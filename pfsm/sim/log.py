"""Logs of pymunk episodes in the schema of ``docs/cli.md`` (the one the calibration reads).

One CSV, one row per control step and run: ``run, t, x, y, theta, behavior, fsm_state,
ir0..ir7, ground0..ground3, arena``.  ``ir*`` are raw infrared values (0..1023), ``ground*``
the ground sensors' grey level times 1023 (black 0, grey 511.5, white 1023).  Each run's arena
is written beside the log as ``<log stem>.run<run>.arena.json`` and the ``arena`` column names
that file relative to the log's folder.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

from pfsm.errors import SimulationError
from pfsm.grammar import BEHAVIORS
from pfsm.sim.episode import EpisodeResult

__all__ = ["LOG_COLUMNS", "arena_file_name", "write_log"]

LOG_COLUMNS = (
    "run", "t", "x", "y", "theta", "behavior", "fsm_state",
    *(f"ir{i}" for i in range(8)), *(f"ground{i}" for i in range(4)), "arena",
)


def arena_file_name(log_path: str | Path, run: int | str) -> str:
    """The arena file of ``run`` beside ``log_path`` (a bare file name)."""
    return f"{Path(log_path).stem}.run{run}.arena.json"


def write_log(episodes: Sequence[EpisodeResult], path: str | Path,
              runs: Sequence[int | str] | None = None) -> Path:
    """Write the episodes' trajectories (recorded with ``record=True``) as one CSV log.

    The last pose of an episode (after its last control step) has no decision of its own and
    is not a row; the rows are the ``T`` poses at which the controller read its sensors.
    """
    p = Path(path)
    if p.suffix.lower() != ".csv":
        raise SimulationError(f"log {str(p)!r}: suffix must be .csv")
    runs = list(range(len(episodes))) if runs is None else list(runs)
    if len(runs) != len(episodes):
        raise SimulationError(f"{len(runs)} run ids for {len(episodes)} episodes")
    short = {b: BEHAVIORS[b].short for b in BEHAVIORS.ids}
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        with p.open("w", newline="") as fh:
            out = csv.writer(fh)
            out.writerow(LOG_COLUMNS)
            for run, ep in zip(runs, episodes):
                t = ep.trajectory
                if t is None or t.ir is None:
                    raise SimulationError(f"run {run} was not recorded (record=True is needed)")
                name = arena_file_name(p, run)
                ep.world.arena.to_json(p.parent / name)
                for k in range(len(t.behavior)):
                    out.writerow([
                        run, f"{t.t_s[k]:.3f}", f"{t.x_m[k]:.5f}", f"{t.y_m[k]:.5f}",
                        f"{t.theta_rad[k]:.5f}", short[int(t.behavior[k])], int(t.fsm_state[k]),
                        *(f"{v:.1f}" for v in t.ir[k]), *(f"{v:.1f}" for v in t.ground[k]),
                        name,
                    ])
    except OSError as exc:
        raise SimulationError(f"cannot write log {str(p)!r}: {exc}") from None
    return p
