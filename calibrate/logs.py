"""Reading and validating logs in the schema of ``docs/cli.md`` (CSV or Parquet, any number of runs).

A log is one table, one row per sample, with the columns ``run, t, x, y, theta, behavior`` (and
optionally ``arena``, ``fsm_state`` and raw sensor columns).  Every problem is reported with the
file, the line (CSV; header = line 1) or row (Parquet) and the run it concerns.  Two policies:

- ``"stop"`` (default): the first problem, in file order, raises :class:`pfsm.errors.InvalidLog`;
- ``"drop"``: rows with a problem are dropped and counted per reason in
  :attr:`LogSet.dropped`; nothing is dropped silently.  Structural problems (missing columns,
  unreadable files, arena files that do not parse or whose obstacles overlap) always stop: no row
  can be interpreted without them.
"""

from __future__ import annotations

import difflib
import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfsm.arena import Arena, load_arena
from pfsm.errors import InvalidArena, InvalidLog
from pfsm.grammar import BEHAVIORS

__all__ = [
    "REQUIRED_COLUMNS",
    "OPTIONAL_COLUMNS",
    "PARAMETER_COLUMNS",
    "DROP_REASONS",
    "LogSet",
    "read_logs",
    "parse_behavior",
]

REQUIRED_COLUMNS = ("run", "t", "x", "y", "theta", "behavior")
#: The behaviour and condition parameters a run was made with (the response surfaces' inputs):
#: all four or none, each constant within a run.
PARAMETER_COLUMNS = ("a_BB", "d_BB", "a_LF", "p_range")
OPTIONAL_COLUMNS = ("arena", "fsm_state", *(f"ir{i}" for i in range(8)),
                    *(f"ground{i}" for i in range(4)), *PARAMETER_COLUMNS)
NUMERIC_COLUMNS = ("t", "x", "y", "theta")
#: Reasons a row can be dropped under ``policy="drop"``, in the order they are checked.
DROP_REASONS = ("missing value", "non-numeric value", "unknown behaviour", "outside the arena",
                "time not increasing", "run too short")

_MISSING_TEXT = {"", "nan", "na", "n/a", "null", "none"}
_BEHAVIOR_IDS = {BEHAVIORS[i].short.upper(): i for i in BEHAVIORS.ids}


@dataclass(frozen=True)
class LogSet:
    """Validated samples of one or more logs.

    Attributes
    ----------
    samples : pandas.DataFrame
        One row per kept sample, runs contiguous and in time order, columns ``run`` (str, made
        unique across files as ``file:run`` when several logs are read), ``t, x, y, theta``
        (float), ``behavior`` (int, Table I id), ``source`` (file), ``line`` (CSV line or Parquet
        row) and ``arena_key`` (key of :attr:`arenas`).
    arenas : Mapping[str, Arena]
        The arena of every ``arena_key``.
    sources : tuple[str, ...]
        The log files read, in order.
    dropped : Mapping[str, int]
        Rows dropped per reason (empty under ``policy="stop"``).
    """

    samples: pd.DataFrame
    arenas: Mapping[str, Arena]
    sources: tuple[str, ...]
    dropped: Mapping[str, int] = field(default_factory=dict)

    @property
    def runs(self) -> tuple[str, ...]:
        return tuple(pd.unique(self.samples["run"]))

    def arena_of(self, run: str) -> Arena:
        key = self.samples.loc[self.samples["run"] == run, "arena_key"].iloc[0]
        return self.arenas[key]


def parse_behavior(value: object) -> int | None:
    """Table I id of a behaviour given as ``BB``/``LF``/``SP`` or ``1``/``2``/``3``; None if unknown."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    text = str(value).strip().upper()
    if text in _BEHAVIOR_IDS:
        return _BEHAVIOR_IDS[text]
    try:
        number = float(text)
    except ValueError:
        return None
    if number.is_integer() and int(number) in BEHAVIORS.ids:
        return int(number)
    return None


# --------------------------------------------------------------------------- reading


def _read_parquet(path: Path) -> pd.DataFrame:
    """A Parquet log: numbers stay numbers (validated as such below), text becomes plain
    objects through each column's dictionary (a log repeats its few runs, behaviours and
    arenas on every row, so this is fast)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    raw = pq.read_table(path)
    columns = {}
    for name in raw.column_names:
        col = raw.column(name)
        if pa.types.is_string(col.type) or pa.types.is_large_string(col.type) \
                or pa.types.is_dictionary(col.type):
            enc = col.combine_chunks()
            if not pa.types.is_dictionary(enc.type):
                enc = enc.dictionary_encode()
            words = np.array(enc.dictionary.to_pylist() + [None], dtype=object)
            idx = enc.indices.to_numpy(zero_copy_only=False)
            if enc.indices.null_count:
                idx = np.where(np.asarray(enc.indices.is_null()), len(words) - 1, idx)
            columns[name] = words[idx.astype(np.int64)]
        else:
            columns[name] = col.to_pandas()
    return pd.DataFrame(columns)


def _read_table(path: Path) -> tuple[pd.DataFrame, str]:
    """The raw table as text cells, and the word that locates a row (``line`` or ``row``)."""
    if not path.is_file():
        raise InvalidLog(f"log file {str(path)!r} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix in (".parquet", ".pq"):
            return _read_parquet(path), "row"
        if suffix not in (".csv", ".txt", ".tsv"):
            raise InvalidLog(f"log file {str(path)!r}: suffix must be .csv or .parquet")
        # Text cells: validation below decides what is numeric; blank lines stay as rows so
        # that line numbers match the file.
        table = pd.read_csv(path, dtype=str, keep_default_na=False, skip_blank_lines=False,
                            sep="\t" if suffix == ".tsv" else ",")
        return table.astype(object), "line"
    except InvalidLog:
        raise
    except (OSError, ValueError, pd.errors.ParserError) as exc:
        raise InvalidLog(f"log file {str(path)!r} does not parse: {exc}") from None
    except Exception as exc:  # pyarrow raises its own types for corrupt Parquet
        raise InvalidLog(f"log file {str(path)!r} does not parse: {exc}") from None


def _check_columns(table: pd.DataFrame, path: Path, need_arena: bool) -> None:
    present = [str(c) for c in table.columns]
    required = list(REQUIRED_COLUMNS) + (["arena"] if need_arena else [])
    known = set(REQUIRED_COLUMNS) | set(OPTIONAL_COLUMNS)
    for name in required:
        if name in present:
            continue
        candidates = [c for c in present if c not in known] or present
        close = difflib.get_close_matches(name, candidates, n=1, cutoff=0.5)
        if not close:  # case or spacing differences (e.g. "Theta", " x")
            close = [c for c in candidates if c.strip().lower() == name]
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        extra = ("; without --arena each run needs an 'arena' column naming its arena file"
                 if name == "arena" else "")
        raise InvalidLog(
            f"log file {str(path)!r}: missing column {name!r}{hint}; required: "
            f"{', '.join(REQUIRED_COLUMNS)}{extra}; found: {', '.join(present) or 'none'}"
        )


def _stripped(cells: pd.Series) -> np.ndarray:
    """Every cell as stripped text (computed once per distinct value: logs repeat theirs)."""
    codes, uniques = pd.factorize(cells, use_na_sentinel=False)
    text = np.array([str(u).strip() for u in uniques], dtype=object)
    return text[codes]


def _is_missing(cells: pd.Series) -> np.ndarray:
    if pd.api.types.is_numeric_dtype(cells):
        return cells.isna().to_numpy(bool)
    codes, uniques = pd.factorize(cells, use_na_sentinel=False)
    gone = np.array([u is None or (isinstance(u, float) and u != u)
                     or str(u).strip().lower() in _MISSING_TEXT for u in uniques], dtype=bool)
    return gone[codes]


def _numeric(cells: pd.Series) -> np.ndarray:
    if pd.api.types.is_numeric_dtype(cells):
        return cells.to_numpy(float)
    return pd.to_numeric(pd.Series(_stripped(cells)), errors="coerce").to_numpy(float)


@dataclass
class _Problems:
    """Row masks per reason plus the text that describes each offending row."""

    n: int
    masks: dict[str, np.ndarray] = field(default_factory=dict)
    details: dict[str, dict[int, str]] = field(default_factory=dict)

    def add(self, reason: str, mask: np.ndarray, describe) -> None:
        mask = np.asarray(mask, dtype=bool)
        if reason in self.masks:
            mask = mask & ~self.masks[reason]
            self.masks[reason] = self.masks[reason] | mask
        else:
            self.masks[reason] = mask.copy()
        det = self.details.setdefault(reason, {})
        for i in np.flatnonzero(mask)[:1000]:
            det.setdefault(int(i), describe(int(i)))

    def any(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=bool)
        for m in self.masks.values():
            out |= m
        return out

    def first(self) -> tuple[int, str, str] | None:
        best = None
        for reason, m in self.masks.items():
            idx = np.flatnonzero(m)
            if idx.size and (best is None or idx[0] < best[0]):
                best = (int(idx[0]), reason, self.details[reason].get(int(idx[0]), ""))
        return best


def _resolve_arenas(table: pd.DataFrame, path: Path, arena: Arena | str | Path | None,
                    cache: dict[str, Arena]) -> list[str]:
    """The arena key of every row, loading each arena file once (errors name log and run)."""
    if arena is not None:
        if isinstance(arena, Arena):
            key = "<given arena>"
            cache.setdefault(key, arena)
        else:
            key = str(Path(arena))
            if key not in cache:
                cache[key] = load_arena(key)
        return [key] * len(table)
    # one look per distinct arena name (a log repeats its few names on every row)
    codes, names = pd.factorize(table["arena"].to_numpy(object), use_na_sentinel=True)
    first_row = np.full(len(names), -1)
    rows_seen = np.flatnonzero(codes >= 0)
    first_row[codes[rows_seen[::-1]]] = rows_seen[::-1]
    if (codes < 0).any():
        i = int(np.flatnonzero(codes < 0)[0])
        raise InvalidLog(f"log file {str(path)!r}, {_where(path, i)}, run {table['run'].iloc[i]}: "
                         "empty 'arena' cell; allowed: the path of an arena JSON file, relative "
                         "to the log")
    key_of = np.empty(len(names), dtype=object)
    for k, name in enumerate(names):
        i = int(first_row[k])
        text = str(name).strip()
        if not text:
            raise InvalidLog(
                f"log file {str(path)!r}, {_where(path, i)}, run {table['run'].iloc[i]}: empty "
                "'arena' cell; allowed: the path of an arena JSON file, relative to the log"
            )
        p = Path(text)
        if not p.is_absolute():
            p = path.parent / p
        key = str(p)
        if key not in cache:
            try:
                cache[key] = load_arena(p)
            except InvalidArena as exc:
                raise InvalidArena(
                    f"log file {str(path)!r}, {_where(path, i)}, run {table['run'].iloc[i]}: {exc}"
                ) from None
        key_of[k] = key
    return list(key_of[codes])


def _where(path: Path, i: int) -> str:
    """Location of table row ``i``: CSV line (header is line 1) or Parquet row (1-based)."""
    if path.suffix.lower() in (".parquet", ".pq"):
        return f"row {i + 1}"
    return f"line {i + 2}"


def _validate_one(path: Path, arena: Arena | str | Path | None, policy: str,
                  min_duration_s: float, cache: dict[str, Arena],
                  dropped: Counter) -> pd.DataFrame:
    table, _ = _read_table(path)
    table.columns = [str(c) for c in table.columns]
    _check_columns(table, path, need_arena=arena is None)
    n = len(table)
    if n == 0:
        raise InvalidLog(f"log file {str(path)!r} holds no samples (only a header)")
    runs = _stripped(table["run"])
    runs[table["run"].isna().to_numpy()] = ""
    arena_keys = np.asarray(_resolve_arenas(table.assign(run=runs), path, arena, cache), object)
    problems = _Problems(n)

    def at(i: int) -> str:
        return f"{_where(path, i)}, run {runs[i] or '?'}"

    problems.add("missing value", runs == "", lambda i: f"{at(i)}: empty 'run' cell")
    values: dict[str, np.ndarray] = {}
    for col in NUMERIC_COLUMNS:
        cells = table[col]
        miss = _is_missing(cells)
        num = _numeric(cells)
        problems.add("missing value", miss,
                     lambda i, col=col: f"{at(i)}: column {col!r} is empty or NaN")
        nonnum = ~miss & ~np.isfinite(num)
        problems.add("non-numeric value", nonnum,
                     lambda i, col=col, cells=cells: f"{at(i)}: column {col!r} holds "
                     f"{cells.iloc[i]!r}, not a finite number")
        values[col] = num
    beh_cells = table["behavior"]
    beh_missing = _is_missing(beh_cells)
    problems.add("missing value", beh_missing, lambda i: f"{at(i)}: column 'behavior' is empty")
    lookup = {v: parse_behavior(v) or 0 for v in pd.unique(beh_cells)}
    behavior = beh_cells.map(lookup).fillna(0).to_numpy(np.int64)
    problems.add("unknown behaviour", ~beh_missing & (behavior == 0),
                 lambda i: f"{at(i)}: behaviour {beh_cells.iloc[i]!r} is unknown; allowed: "
                 "BB, LF, SP or 1, 2, 3")

    x, y = values["x"], values["y"]
    key_code, key_names = pd.factorize(arena_keys)
    width = np.array([cache[k].width for k in key_names])[key_code]
    height = np.array([cache[k].height for k in key_names])[key_code]
    with np.errstate(invalid="ignore"):
        outside = ~((x >= 0) & (x <= width) & (y >= 0) & (y <= height)) \
            & np.isfinite(x) & np.isfinite(y)

    def outside_text(i: int) -> str:
        a = cache[arena_keys[i]]
        return (f"{at(i)}: position ({x[i]:g}, {y[i]:g}) m is outside the "
                f"{a.width:g} x {a.height:g} m arena")

    problems.add("outside the arena", outside, outside_text)

    # Time order is checked on the rows that survived the cell checks, in file order per run:
    # a row is flagged when its time does not exceed every earlier time of its run (a flagged row
    # never raises that maximum, so flagging and dropping agree).
    t = values["t"]
    ok = ~problems.any()
    okr = np.flatnonzero(ok)
    sub = pd.DataFrame({"run": runs[okr], "t": t[okr], "i": okr})
    grouped = sub.groupby("run", sort=False)
    prev_max = grouped["t"].cummax().groupby(sub["run"], sort=False).shift()
    prev_t = grouped["t"].shift()
    prev_i = grouped["i"].shift()
    bad = (sub["t"] <= prev_max).to_numpy()
    not_increasing = np.zeros(n, dtype=bool)
    not_increasing[okr[bad]] = True
    prev_text = {int(i): f"{pt:g} s at {_where(path, int(pi))}"
                 for i, pt, pi in zip(okr[bad], prev_t.to_numpy()[bad], prev_i.to_numpy()[bad])}
    problems.add("time not increasing", not_increasing,
                 lambda i: f"{at(i)}: time {t[i]:g} s does not increase (previous sample "
                 f"{prev_text.get(i, '?')}); time must be strictly increasing within a run")

    if policy == "stop":
        # A run is only "too short" after its bad rows are gone: report those first.
        first = problems.first()
        if first is not None:
            raise InvalidLog(f"log file {str(path)!r}, {first[2]}")
    ok = ~problems.any()
    short = np.zeros(n, dtype=bool)
    short_text: dict[str, str] = {}
    valid = pd.DataFrame({"run": runs[ok], "t": t[ok]}).groupby("run", sort=False)["t"]
    span = pd.DataFrame({"size": valid.size(), "duration": valid.max() - valid.min()})
    too_short = span[(span["size"] < 2) | (span["duration"] < min_duration_s)]
    if len(too_short):
        short = ok & np.isin(runs, too_short.index.to_numpy(object))
        for run, row in too_short.iterrows():
            short_text[run] = (f"run {run} has {int(row['size'])} valid sample(s) spanning "
                               f"{float(row['duration']):g} s; at least 2 samples over "
                               f"{min_duration_s:g} s (one microscopic step) are needed to "
                               "estimate anything")
    problems.add("run too short", short, lambda i: f"{_where(path, i)}: {short_text[runs[i]]}")

    if policy == "stop":
        first = problems.first()
        if first is not None:
            raise InvalidLog(f"log file {str(path)!r}, {first[2]}")
    for reason, mask in problems.masks.items():
        if mask.any():
            dropped[reason] += int(mask.sum())
    keep = ~problems.any()
    out = pd.DataFrame({
        "run": runs[keep].astype(str),
        "t": t[keep],
        "x": x[keep],
        "y": y[keep],
        "theta": values["theta"][keep],
        "behavior": behavior[keep],
        "source": str(path),
        "line": (np.arange(n) + (1 if path.suffix.lower() in (".parquet", ".pq") else 2))[keep],
        "arena_key": arena_keys[keep].astype(str),
    })
    if "fsm_state" in table.columns:
        out["fsm_state"] = _numeric(table["fsm_state"])[keep]
    _parameter_columns(table, out, keep, path)
    # A run naming two arena files is ambiguous: its samples could not be classified consistently.
    per_run = out.groupby("run")["arena_key"].nunique()
    if (per_run > 1).any():
        run = per_run.index[per_run > 1][0]
        raise InvalidLog(f"log file {str(path)!r}: run {run} names more than one arena file")
    return out


def _parameter_columns(table: pd.DataFrame, out: pd.DataFrame, keep: np.ndarray,
                       path: Path) -> None:
    """Copy the run parameters into ``out`` (all four or none, numbers, constant per run)."""
    present = [c for c in PARAMETER_COLUMNS if c in table.columns]
    if not present:
        return
    missing = [c for c in PARAMETER_COLUMNS if c not in table.columns]
    if missing:
        raise InvalidLog(f"log file {str(path)!r}: parameter column(s) {', '.join(present)} "
                         f"without {', '.join(missing)}; the parameter columns "
                         f"({', '.join(PARAMETER_COLUMNS)}) come all together or not at all")
    for col in PARAMETER_COLUMNS:
        v = _numeric(table[col])
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise InvalidLog(f"log file {str(path)!r}, {_where(path, int(bad[0]))}: column {col!r} = "
                             f"{table[col].iloc[int(bad[0])]!r}; allowed: a number on every row")
        out[col] = v[keep]
        spread = out.groupby("run")[col].agg(lambda c: c.max() - c.min())
        if (spread > 0).any():
            run = spread.index[spread > 0][0]
            raise InvalidLog(f"log file {str(path)!r}: run {run} has more than one value of "
                             f"{col!r}; a run is made with one setting of its parameters")


def read_logs(paths: str | Path | Iterable[str | Path], arena: Arena | str | Path | None = None,
              *, policy: str = "stop", min_duration_s: float = 0.1) -> LogSet:
    """Read and validate logs of any number of runs.

    Parameters
    ----------
    paths : path or iterable of paths
        CSV (``.csv``) or Parquet (``.parquet``) logs in the schema of ``docs/cli.md``.
    arena : Arena, path or None
        One arena for every run; ``None`` reads the ``arena`` column (a file per run, relative
        to the log's folder).
    policy : {"stop", "drop"}
        Stop at the first problem (default) or drop bad rows and count them per reason.
    min_duration_s : float
        Shortest usable run (one microscopic step by default); shorter runs are a problem.

    Returns
    -------
    LogSet
    """
    if policy not in ("stop", "drop"):
        raise InvalidLog(f"policy = {policy!r}; allowed: 'stop' or 'drop'")
    if isinstance(paths, (str, Path)):
        paths = [paths]
    paths = [Path(p) for p in paths]
    if not paths:
        raise InvalidLog("no log given; pass at least one --log FILE")
    cache: dict[str, Arena] = {}
    dropped: Counter = Counter()
    frames = []
    for p in paths:
        frame = _validate_one(p, arena, policy, min_duration_s, cache, dropped)
        if len(paths) > 1:
            frame["run"] = f"{p}:" + frame["run"]
        frames.append(frame)
    samples = pd.concat(frames, ignore_index=True)
    if samples.empty:
        reasons = ", ".join(f"{k}: {v}" for k, v in dropped.items())
        raise InvalidLog(f"no usable sample left in {', '.join(map(str, paths))} (dropped {reasons})")
    # Runs contiguous and in time order (files may interleave runs).
    samples["_order"] = np.arange(len(samples))
    first_seen = samples.groupby("run", sort=False)["_order"].transform("min")
    samples = samples.assign(_first=first_seen).sort_values(["_first", "t"], kind="stable")
    samples = samples.drop(columns=["_order", "_first"]).reset_index(drop=True)
    used = set(samples["arena_key"])
    return LogSet(samples=samples, arenas={k: v for k, v in cache.items() if k in used},
                  sources=tuple(map(str, paths)),
                  dropped={r: dropped[r] for r in DROP_REASONS if dropped.get(r)})
