"""Real-robot logs: a SwisTrack ``particles.csv`` joined by time with the robot's on-board log.

``particles.csv`` (SwisTrack's own writer, ``docs/cli.md``): tab-separated; the header line is
``% Frame number<TAB>Time<TAB>X (image)<TAB>Y (image)<TAB>X (world)<TAB>Y (world)<TAB>Area<TAB>
Orientation<TAB>Compactness<TAB>`` (a trailing tab the data rows lack); ``Time`` is ISO 8601 with
milliseconds; ``Orientation`` in radians; world coordinates in the tracker calibration's unit.
A frame can hold several particles (reflections, noise): the robot's is the one continuing the
track (nearest to the last kept position), or the largest in the first frame; the others are
dropped and counted.

The on-board log is a CSV with at least ``time`` (ISO 8601, the tracker's clock) and
``behavior``; each tracker sample takes the behaviour of the last on-board row at or before its
time (``fsm_state`` and raw sensor columns come along when present).  Tracker samples before
the first on-board row have no behaviour: they are dropped and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pfsm.errors import InvalidLog
from pfsm.files import atomic_write_text
from pfsm.grammar import BEHAVIORS

from .logs import OPTIONAL_COLUMNS, parse_behavior

__all__ = ["SWISTRACK_COLUMNS", "ConvertResult", "read_particles", "read_onboard", "convert"]

SWISTRACK_COLUMNS = ("Frame number", "Time", "X (image)", "Y (image)", "X (world)", "Y (world)",
                     "Area", "Orientation", "Compactness")
_UNITS = {"m": 1.0, "mm": 1e-3}


@dataclass(frozen=True)
class ConvertResult:
    """A converted log and what the conversion did.

    ``log`` is in the schema of ``docs/cli.md`` (``run, t, x, y, theta, behavior`` and any optional
    columns of the on-board log).  ``dropped_particles`` counts extra particles of frames that
    held more than one; ``dropped_before_onboard`` counts tracker samples earlier than the
    first on-board row.
    """

    log: pd.DataFrame
    frames: int
    particles: int
    dropped_particles: int
    dropped_before_onboard: int
    run: str
    path: str | None = None

    @property
    def message(self) -> str:
        parts = [f"{len(self.log)} samples of run {self.run} from {self.frames} frames "
                 f"({self.particles} particles)"]
        parts.append(f"dropped {self.dropped_particles} extra particle(s) in frames holding "
                     "more than one")
        if self.dropped_before_onboard:
            parts.append(f"dropped {self.dropped_before_onboard} tracker sample(s) before the "
                         "on-board log starts")
        return "; ".join(parts)


def _parse_time(text: str, path: Path, line: int) -> pd.Timestamp:
    try:
        ts = pd.Timestamp(text.strip())
    except (ValueError, TypeError):
        ts = None
    if ts is None or ts is pd.NaT or pd.isna(ts):
        raise InvalidLog(f"{path}: line {line}: time {text!r} is not an ISO 8601 timestamp "
                         "(e.g. 2026-03-02T14:05:31.250)")
    return ts


def read_particles(path: str | Path, *, units: str = "m") -> pd.DataFrame:
    """Read a SwisTrack ``particles.csv``: one row per particle, with its file line.

    Returns
    -------
    pandas.DataFrame
        Columns ``frame`` (int), ``time`` (Timestamp), ``x``, ``y`` (metres), ``theta``
        (radians), ``area``, ``line``.
    """
    p = Path(path)
    if units not in _UNITS:
        raise InvalidLog(f"--units {units!r}; allowed: m or mm")
    if not p.is_file():
        raise InvalidLog(f"SwisTrack file {str(p)!r} does not exist")
    lines = p.read_text().splitlines()
    header_at = next((i for i, t in enumerate(lines) if t.strip()), None)
    if header_at is None or not lines[header_at].startswith("%"):
        raise InvalidLog(f"{p}: line 1 must be SwisTrack's header '% Frame number<TAB>Time<TAB>"
                         "...' ; is this a particles.csv?")
    names = [c.strip() for c in lines[header_at].lstrip("%").split("\t")]
    while names and names[-1] == "":  # SwisTrack ends the header with a tab
        names.pop()
    missing = [c for c in ("Frame number", "Time", "X (world)", "Y (world)", "Area",
                           "Orientation") if c not in names]
    if missing:
        raise InvalidLog(f"{p}: line {header_at + 1}: header lacks {', '.join(map(repr, missing))}; "
                         f"SwisTrack writes {', '.join(SWISTRACK_COLUMNS)}; found {names}")
    col = {n: i for i, n in enumerate(names)}
    scale = _UNITS[units]
    rows = []
    for i in range(header_at + 1, len(lines)):
        text = lines[i]
        if not text.strip() or text.startswith("%"):
            continue
        cells = text.split("\t")
        while len(cells) > len(names) and cells[-1].strip() == "":
            cells.pop()
        if len(cells) != len(names):
            raise InvalidLog(f"{p}: line {i + 1}: {len(cells)} tab-separated fields, the header "
                             f"has {len(names)}")
        try:
            frame = int(float(cells[col["Frame number"]]))
            values = [float(cells[col[c]]) for c in ("X (world)", "Y (world)", "Orientation",
                                                      "Area")]
        except ValueError:
            raise InvalidLog(f"{p}: line {i + 1}: non-numeric field in {text!r}") from None
        if not np.all(np.isfinite(values)):
            raise InvalidLog(f"{p}: line {i + 1}: NaN or infinite field in {text!r}")
        rows.append((frame, _parse_time(cells[col["Time"]], p, i + 1), values[0] * scale,
                     values[1] * scale, values[2], values[3], i + 1))
    if not rows:
        raise InvalidLog(f"{p}: no particle rows after the header")
    return pd.DataFrame(rows, columns=["frame", "time", "x", "y", "theta", "area", "line"])


def read_onboard(path: str | Path) -> pd.DataFrame:
    """Read the robot's on-board log: ``time`` (Timestamp), ``behavior`` (id) and extras."""
    p = Path(path)
    if not p.is_file():
        raise InvalidLog(f"on-board log {str(p)!r} does not exist")
    try:
        table = pd.read_csv(p, dtype=str, keep_default_na=False)
    except (ValueError, pd.errors.ParserError) as exc:
        raise InvalidLog(f"on-board log {str(p)!r} does not parse: {exc}") from None
    table.columns = [c.strip() for c in table.columns]
    for need in ("time", "behavior"):
        if need not in table.columns:
            raise InvalidLog(f"on-board log {str(p)!r}: missing column {need!r}; required: time "
                             f"(ISO 8601) and behavior; found: {', '.join(table.columns)}")
    times, behaviours = [], []
    for i, (t, b) in enumerate(zip(table["time"], table["behavior"])):
        times.append(_parse_time(t, p, i + 2))
        code = parse_behavior(b)
        if code is None:
            raise InvalidLog(f"{p}: line {i + 2}: behaviour {b!r} is unknown; allowed: BB, LF, "
                             "SP or 1, 2, 3")
        behaviours.append(code)
    out = pd.DataFrame({"time": times, "behavior": behaviours})
    for c in OPTIONAL_COLUMNS:
        if c in table.columns and c != "arena":
            out[c] = pd.to_numeric(table[c], errors="coerce").to_numpy()
    diffs = out["time"].diff().dt.total_seconds().to_numpy()[1:]
    if (diffs < 0).any():
        i = int(np.flatnonzero(diffs < 0)[0]) + 1
        raise InvalidLog(f"{p}: line {i + 2}: time {table['time'].iloc[i]} is earlier than the "
                         "previous row; the on-board log must be in time order")
    return out


def _pick_particles(particles: pd.DataFrame) -> tuple[pd.DataFrame, int]:
    """One particle per frame: the largest in the first frame, then the nearest to the track."""
    keep = []
    last = None
    for _, g in particles.groupby("frame", sort=False):
        if len(g) == 1:
            row = g.iloc[0]
        elif last is None:
            row = g.loc[g["area"].idxmax()]
        else:
            d = np.hypot(g["x"] - last[0], g["y"] - last[1])
            row = g.loc[d.idxmin()]
        keep.append(row)
        last = (row["x"], row["y"])
    kept = pd.DataFrame(keep).reset_index(drop=True)
    return kept, len(particles) - len(kept)


def convert(swistrack: str | Path, onboard: str | Path, *, units: str = "m",
            run: str | None = None, output: str | Path | None = None) -> ConvertResult:
    """Join a SwisTrack ``particles.csv`` with an on-board log into the log schema of ``docs/cli.md``.

    Parameters
    ----------
    swistrack, onboard : path
        The tracker file and the robot's CSV log (same clock).
    units : {"m", "mm"}
        Unit of the tracker's world coordinates.
    run : str, optional
        Run id written in the ``run`` column (default: the tracker file's stem).
    output : path, optional
        Where to write the converted CSV.
    """
    p = Path(swistrack)
    particles = read_particles(p, units=units)
    frames = particles["frame"].nunique()
    track, dropped = _pick_particles(particles)
    # Frame order must be time order: a tracker clock that runs backwards cannot be joined.
    dt = track["time"].diff().dt.total_seconds().to_numpy()[1:]
    if (dt <= 0).any():
        i = int(np.flatnonzero(dt <= 0)[0]) + 1
        raise InvalidLog(f"{p}: line {int(track['line'].iloc[i])}: time "
                         f"{track['time'].iloc[i]} does not increase from the previous frame")
    board = read_onboard(onboard)
    joined = pd.merge_asof(track.sort_values("time"), board.sort_values("time"), on="time",
                           direction="backward")
    before = joined["behavior"].isna().to_numpy()
    joined = joined[~before].reset_index(drop=True)
    if joined.empty:
        raise InvalidLog(f"{onboard}: the on-board log starts after the last tracker frame; the "
                         "two files must share a clock")
    run_id = run if run is not None else p.stem
    t0 = joined["time"].iloc[0]
    log = pd.DataFrame({
        "run": run_id,
        "t": (joined["time"] - t0).dt.total_seconds().round(6),
        "x": joined["x"].round(6),  # micrometres: far below any tracker's resolution
        "y": joined["y"].round(6),
        "theta": joined["theta"].round(6),
        "behavior": [BEHAVIORS[int(b)].short for b in joined["behavior"]],
    })
    for c in OPTIONAL_COLUMNS:
        if c in joined.columns:
            log[c] = joined[c].to_numpy()
    if output is not None:
        atomic_write_text(output, log.to_csv(index=False), what="log")
    return ConvertResult(log=log, frames=int(frames), particles=len(particles),
                         dropped_particles=int(dropped), dropped_before_onboard=int(before.sum()),
                         run=str(run_id), path=str(output) if output is not None else None)
