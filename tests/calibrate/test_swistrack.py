"""SwisTrack particles.csv + on-board log -> the log schema of docs/cli.md."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from calibrate.logs import read_logs
from calibrate.swistrack import convert, read_particles
from pfsm.errors import InvalidLog

HEADER = ("% Frame number\tTime\tX (image)\tY (image)\tX (world)\tY (world)\tArea\tOrientation\t"
          "Compactness\t")
EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"


def particles(tmp_path, rows: list[str], header: str = HEADER) -> Path:
    p = tmp_path / "particles.csv"
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


def onboard(tmp_path, rows: list[tuple[str, str]]) -> Path:
    p = tmp_path / "onboard.csv"
    pd.DataFrame(rows, columns=["time", "behavior"]).to_csv(p, index=False)
    return p


def row(frame, ms, x_mm, y_mm, area=400, theta=0.5):
    ts = f"2026-03-02T14:05:{31 + ms // 1000:02d}.{ms % 1000:03d}"
    return f"{frame}\t{ts}\t1.0\t2.0\t{x_mm}\t{y_mm}\t{area}\t{theta}\t0.8"


def test_header_with_trailing_tab_and_units(tmp_path):
    p = particles(tmp_path, [row(0, 0, 500.0, 600.0), row(1, 100, 510.0, 600.0)])
    t = read_particles(p, units="mm")
    assert t["x"].tolist() == pytest.approx([0.5, 0.51])
    assert t["theta"].tolist() == [0.5, 0.5]
    assert (t["time"].iloc[1] - t["time"].iloc[0]).total_seconds() == pytest.approx(0.1)
    t = read_particles(p, units="m")
    assert t["x"].iloc[0] == 500.0


def test_several_particles_per_frame_keep_the_track(tmp_path):
    rows = [row(0, 0, 500, 600, area=50), row(0, 0, 520, 610, area=400),   # largest first
            row(1, 100, 530, 610, area=400), row(1, 100, 1500, 1500, area=900),  # nearest
            row(2, 200, 540, 610)]
    p = particles(tmp_path, rows)
    ob = onboard(tmp_path, [("2026-03-02T14:05:30.900", "BB"), ("2026-03-02T14:05:31.150", "LF")])
    r = convert(p, ob, units="mm", run="r1", output=tmp_path / "log.csv")
    assert r.dropped_particles == 2 and r.frames == 3 and r.particles == 5
    assert r.log["x"].tolist() == pytest.approx([0.52, 0.53, 0.54])
    # each tracker sample takes the behaviour active at its time
    assert r.log["behavior"].tolist() == ["BB", "BB", "LF"]
    assert r.log["t"].tolist() == pytest.approx([0.0, 0.1, 0.2])
    assert "dropped 2 extra particle(s)" in r.message
    written = pd.read_csv(tmp_path / "log.csv")
    assert list(written.columns[:6]) == ["run", "t", "x", "y", "theta", "behavior"]


def test_samples_before_the_onboard_log_are_dropped_and_counted(tmp_path):
    p = particles(tmp_path, [row(i, 100 * i, 500 + i, 600) for i in range(5)])
    ob = onboard(tmp_path, [("2026-03-02T14:05:31.250", "2")])
    r = convert(p, ob, units="mm")
    assert r.dropped_before_onboard == 3 and len(r.log) == 2
    assert r.log["behavior"].tolist() == ["LF", "LF"]
    assert r.log["t"].iloc[0] == 0.0


def test_bad_tracker_files(tmp_path):
    p = particles(tmp_path, [row(0, 0, 500, 600)], header="Frame,Time")
    with pytest.raises(InvalidLog, match="line 1 must be SwisTrack's header"):
        read_particles(p)
    p = particles(tmp_path, [row(0, 0, 500, 600), "1\t2026-03-02T14:05:31.100\t1\t2\tx\t3\t4\t5\t6"])
    with pytest.raises(InvalidLog, match="line 3: non-numeric field"):
        read_particles(p)
    p = particles(tmp_path, [row(0, 0, 500, 600), "1\t2026-03-02T14:05:31.100\t1\t2"])
    with pytest.raises(InvalidLog, match="line 3: 4 tab-separated fields, the header has 9"):
        read_particles(p)
    p = particles(tmp_path, [row(0, 0, 500, 600).replace("2026-03-02T14:05:31.000", "yesterday")])
    with pytest.raises(InvalidLog, match="line 2: time 'yesterday' is not an ISO 8601 timestamp"):
        read_particles(p)
    with pytest.raises(InvalidLog, match="--units 'cm'; allowed: m or mm"):
        read_particles(p, units="cm")
    p = particles(tmp_path, [row(0, 100, 500, 600), row(1, 0, 500, 600)])
    ob = onboard(tmp_path, [("2026-03-02T14:05:30.000", "BB")])
    with pytest.raises(InvalidLog, match="line 3: time .* does not increase"):
        convert(p, ob, units="mm")


def test_bad_onboard_logs(tmp_path):
    p = particles(tmp_path, [row(0, 0, 500, 600)])
    ob = tmp_path / "ob.csv"
    ob.write_text("t,behavior\n2026-03-02T14:05:31.000,BB\n")
    with pytest.raises(InvalidLog, match="missing column 'time'"):
        convert(p, ob)
    ob.write_text("time,behavior\n2026-03-02T14:05:31.000,ZZ\n")
    with pytest.raises(InvalidLog, match="line 2: behaviour 'ZZ' is unknown"):
        convert(p, ob)


def test_documented_example_converts_and_calibrates(tmp_path):
    out = tmp_path / "log.csv"
    r = convert(EXAMPLES / "particles.csv", EXAMPLES / "onboard.csv", units="mm", run="demo",
                output=out)
    assert r.dropped_particles == 3 and len(r.log) == 180
    ls = read_logs(out, EXAMPLES / "arena.json")
    assert set(ls.samples["behavior"]) == {1, 2}
