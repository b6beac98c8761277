"""Reading logs: one test for every kind of bad log, both policies, Parquet and per-run arenas."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from calibrate.logs import parse_behavior, read_logs
from pfsm.arena import Disc
from pfsm.errors import InvalidArena, InvalidLog

from . import synthetic as syn


def good_frame(runs: int = 2, n: int = 20) -> pd.DataFrame:
    rows = []
    for r in range(runs):
        for i in range(n):
            rows.append({"run": r, "t": round(i * 0.1, 3), "x": 0.5 + 0.01 * i, "y": 0.5,
                         "theta": 0.0, "behavior": "BB"})
    return pd.DataFrame(rows)


def write(tmp_path, frame, name="log.csv"):
    log, arena = syn.write_log(frame, tmp_path, name)
    return log, arena


def csv_with(tmp_path, lines: list[str]):
    """A CSV written line by line (header first) so line numbers are exact."""
    syn.ARENA.to_json(tmp_path / "arena.json")
    p = tmp_path / "log.csv"
    p.write_text("\n".join(lines) + "\n")
    return p, tmp_path / "arena.json"


HEADER = "run,t,x,y,theta,behavior"


def test_good_log_round_trip(tmp_path):
    log, arena = write(tmp_path, good_frame())
    ls = read_logs(log, arena)
    assert len(ls.samples) == 40 and ls.runs == ("0", "1") and ls.dropped == {}
    assert ls.samples["behavior"].unique().tolist() == [1]


def test_missing_column_suggests_the_closest_name(tmp_path):
    log, arena = write(tmp_path, good_frame().rename(columns={"theta": "thetta"}))
    with pytest.raises(InvalidLog, match=r"log\.csv.*missing column 'theta' \(did you mean 'thetta'\?\)"):
        read_logs(log, arena)
    log, arena = write(tmp_path, good_frame().rename(columns={"behavior": "behaviour"}))
    with pytest.raises(InvalidLog, match=r"missing column 'behavior' \(did you mean 'behaviour'\?\)"):
        read_logs(log, arena)


def test_missing_arena_column_without_arena_option(tmp_path):
    log, _ = write(tmp_path, good_frame())
    with pytest.raises(InvalidLog, match="missing column 'arena'.*without --arena"):
        read_logs(log, None)


def test_non_numeric_value_names_line_and_run(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.1,abc,0.5,0,BB",
                                     "a,0.2,0.6,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 3, run a: column 'x' holds 'abc', not a finite number"):
        read_logs(log, arena)


def test_nan_value(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.1,0.5,NaN,0,BB",
                                     "a,0.2,0.6,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 3, run a: column 'y' is empty or NaN"):
        read_logs(log, arena)
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,,0.5,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 3, run a: column 't' is empty or NaN"):
        read_logs(log, arena)


def test_time_not_increasing(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.2,0.5,0.5,0,BB",
                                     "b,0.0,0.5,0.5,0,BB", "a,0.2,0.6,0.5,0,BB",
                                     "a,0.3,0.6,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 5, run a: time 0.2 s does not increase "
                                         r"\(previous sample 0.2 s at line 3\)"):
        read_logs(log, arena)


def test_position_outside_the_arena(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.1,4.5,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 3, run a: position \(4.5, 0.5\) m is outside the "
                                         r"4 x 2 m arena"):
        read_logs(log, arena)


def test_unknown_behaviour(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.1,0.5,0.5,0,XX"])
    with pytest.raises(InvalidLog, match=r"line 3, run a: behaviour 'XX' is unknown; allowed: "
                                         r"BB, LF, SP or 1, 2, 3"):
        read_logs(log, arena)
    assert [parse_behavior(v) for v in ("bb", "LF", "3", 2, "2.0", "4", "")] == [1, 2, 3, 2, 2,
                                                                                None, None]


def test_run_too_short(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.5,0.5,0.5,0,BB",
                                     "b,0.0,0.5,0.5,0,BB", "b,0.05,0.5,0.5,0,BB"])
    with pytest.raises(InvalidLog, match=r"line 4: run b has 2 valid sample\(s\) spanning 0.05 s"):
        read_logs(log, arena)


def test_arena_file_that_does_not_parse(tmp_path):
    frame = good_frame().assign(arena="bad.json")
    log, _ = write(tmp_path, frame)
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(InvalidArena, match=r"log\.csv.*line 2, run 0: arena file .*bad\.json.* "
                                           r"does not parse"):
        read_logs(log, None)


def test_arena_whose_obstacles_overlap(tmp_path):
    frame = good_frame().assign(arena="overlap.json")
    log, _ = write(tmp_path, frame)
    bad = syn.ARENA.to_dict()
    bad["obstacles"] = [Disc(1.0, 1.0, 0.106).to_dict(), Disc(1.1, 1.0, 0.106).to_dict()]
    (tmp_path / "overlap.json").write_text(json.dumps(bad))
    with pytest.raises(InvalidArena, match="overlap"):
        read_logs(log, None)


def test_per_run_arena_column_relative_to_the_log(tmp_path):
    frame = good_frame()
    frame["arena"] = np.where(frame["run"] == 0, "a0.json", "sub/a1.json")
    (tmp_path / "sub").mkdir(parents=True)
    syn.ARENA.to_json(tmp_path / "a0.json")
    syn.ARENA.with_obstacles([]).to_json(tmp_path / "sub" / "a1.json")
    log = tmp_path / "log.csv"
    frame.to_csv(log, index=False)
    ls = read_logs(log)
    assert len(ls.arenas) == 2
    assert len(ls.arena_of("1").obstacles) == 0 and len(ls.arena_of("0").obstacles) == 1


def test_drop_policy_counts_every_reason(tmp_path):
    log, arena = csv_with(tmp_path, [
        HEADER,
        "a,0.0,0.5,0.5,0,BB",
        "a,0.1,abc,0.5,0,BB",      # non-numeric
        "a,0.2,0.5,,0,BB",         # missing
        "a,0.3,9.0,0.5,0,BB",      # outside
        "a,0.4,0.5,0.5,0,QQ",      # unknown behaviour
        "a,0.4,0.5,0.5,0,BB",      # kept
        "a,0.35,0.5,0.5,0,BB",     # time not increasing
        "a,0.6,0.5,0.5,0,LF",      # kept
        "b,0.0,0.5,0.5,0,BB",      # run b too short (one sample)
    ])
    ls = read_logs(log, arena, policy="drop")
    assert ls.dropped == {"missing value": 1, "non-numeric value": 1, "unknown behaviour": 1,
                          "outside the arena": 1, "time not increasing": 1, "run too short": 1}
    assert ls.samples["line"].tolist() == [2, 7, 9]
    assert ls.runs == ("a",)


def test_stop_policy_reports_the_first_problem_in_file_order(tmp_path):
    log, arena = csv_with(tmp_path, [HEADER, "a,0.0,0.5,0.5,0,BB", "a,0.1,0.5,0.5,0,QQ",
                                     "a,0.2,abc,0.5,0,BB"])
    with pytest.raises(InvalidLog, match="line 3"):
        read_logs(log, arena)


def test_parquet_logs_name_rows(tmp_path):
    frame = good_frame()
    frame.loc[5, "x"] = np.nan
    syn.ARENA.to_json(tmp_path / "arena.json")
    p = tmp_path / "log.parquet"
    frame.to_parquet(p, index=False)
    with pytest.raises(InvalidLog, match=r"log\.parquet.*row 6, run 0: column 'x' is empty or NaN"):
        read_logs(p, tmp_path / "arena.json")
    ls = read_logs(p, tmp_path / "arena.json", policy="drop")
    assert ls.dropped == {"missing value": 1} and len(ls.samples) == 39


def test_several_logs_keep_runs_apart(tmp_path):
    log1, arena = write(tmp_path, good_frame(), "one.csv")
    log2, _ = write(tmp_path, good_frame(), "two.csv")
    ls = read_logs([log1, log2], arena)
    assert len(ls.runs) == 4
    assert ls.sources == (str(log1), str(log2))


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(InvalidLog, match="does not exist"):
        read_logs(tmp_path / "nope.csv", syn.ARENA)
    (tmp_path / "log.json").write_text("{}")
    with pytest.raises(InvalidLog, match="suffix must be .csv or .parquet"):
        read_logs(tmp_path / "log.json", syn.ARENA)
    (tmp_path / "bad.parquet").write_bytes(b"not parquet")
    with pytest.raises(InvalidLog, match="does not parse"):
        read_logs(tmp_path / "bad.parquet", syn.ARENA)
    with pytest.raises(InvalidLog, match="policy"):
        read_logs(tmp_path / "nope.csv", syn.ARENA, policy="ignore")
