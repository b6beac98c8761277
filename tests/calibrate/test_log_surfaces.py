"""Response surfaces from logs whose runs carry their parameters: the same counts as the
simulated design, the columns' rules, and the refusals."""

import numpy as np
import pandas as pd
import pytest

from calibrate.design import design_points, log_points, point_controllers, run_design
from calibrate.logs import read_logs
from calibrate.pipeline import calibrate_logs, log_surfaces
from calibrate.simlog import simulated_log
from pfsm.errors import InvalidLog
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.seeding import child_seed

SHORT = DEFAULT_SCENARIO.with_(horizon_s=6.0)
SEED = 4


def _logged_design(tmp_path, n):
    """``n`` design points simulated as ``run_design`` simulates them, each written as a log
    whose rows carry the point's parameters."""
    X = design_points(n, seed=1)
    paths = []
    for j, row in enumerate(X):
        x = dict(zip(("a_BB", "d_BB", "a_LF", "p_range"), (float(v) for v in row)))
        log, _ = simulated_log(tmp_path / f"p{j}", episodes=1, seed=child_seed(SEED, 41, j),
                               scenario=SHORT, controllers=point_controllers(x))
        table = pd.read_parquet(log)
        for k, v in x.items():
            table[k] = v
        table.to_parquet(log)
        paths.append(log)
    return X, paths


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    return _logged_design(tmp_path_factory.mktemp("logged"), 3)


def test_logged_points_count_what_the_simulated_design_counts(logged):
    X, paths = logged
    ref = run_design(X, episodes=1, seed=SEED, scenario=SHORT, contexts="origin",
                     table_iv=False)
    got = log_points(read_logs(paths), scenario=SHORT, contexts="origin", seed=SEED,
                     table_iv=False)
    assert len(got) == 3
    by_x = {tuple(p.x.values()): p for p in got}
    for p in ref:
        q = by_x[tuple(p.x.values())]
        assert np.array_equal(p.moves, q.moves) and np.allclose(p.exposure, q.exposure)
        assert p.sensing_m == q.sensing_m


def test_calibrating_from_such_logs_writes_surfaces(logged):
    _, paths = logged
    res = calibrate_logs(paths, scenario=SHORT, replicates=20, allow_fallback=True)
    assert res.surfaces is not None
    assert res.surfaces.design["method"] == "logs" and len(res.surfaces.design["points"]) == 3
    assert res.to_dict()["surfaces"]["design"]["runs"] == res.surfaces.design["runs"]


def test_fewer_than_three_settings_are_refused_or_fall_back(logged):
    _, paths = logged
    two = read_logs(paths[:2])
    with pytest.raises(InvalidLog, match=r"2 distinct setting\(s\); the response surfaces need "
                                         r"at least 3"):
        log_surfaces(two, None, scenario=SHORT)
    surf, note = log_surfaces(two, None, scenario=SHORT, allow_fallback=True)
    assert surf is None and "fallback" in note
    one = read_logs(paths[:1])
    plain = one.__class__(samples=one.samples.drop(columns=["a_BB", "d_BB", "a_LF", "p_range"]),
                          arenas=one.arenas, sources=one.sources)
    assert log_surfaces(plain, None, scenario=SHORT) == (None, "")  # logs without the columns


def test_the_parameter_columns_come_together_and_hold_per_run(logged, tmp_path):
    _, paths = logged
    table = pd.read_parquet(paths[0])
    arena_dir = paths[0].parent
    partial = arena_dir / "partial.parquet"
    table.drop(columns=["d_BB"]).to_parquet(partial)
    with pytest.raises(InvalidLog, match=r"without d_BB; the parameter columns"):
        read_logs(partial)
    changing = arena_dir / "changing.parquet"
    t2 = table.copy()
    first_run = t2["run"].iloc[0]
    rows = np.flatnonzero(t2["run"].to_numpy() == first_run)
    t2.loc[rows[-1], "a_BB"] = 0.9
    t2.to_parquet(changing)
    with pytest.raises(InvalidLog, match=r"more than one value of 'a_BB'"):
        read_logs(changing)
    outside = arena_dir / "outside.parquet"
    t3 = table.copy()
    t3["a_BB"] = 0.01
    t3.to_parquet(outside)
    with pytest.raises(InvalidLog, match=r"a_BB = 0.01, outside the surfaces' design range"):
        log_points(read_logs(outside), scenario=SHORT, contexts="origin")
