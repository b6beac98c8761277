"""Fitting the response surfaces: the penalised Poisson regression recovers known slopes, a rare
move keeps a flat surface, the held-out selection prefers the true degree, the design is seeded
and resumable, and ``--from-sim`` writes surfaces the model reads."""

import json

import numpy as np
import pytest

from calibrate.design import (
    PointStats,
    corner_points,
    design_points,
    point_controllers,
    run_design,
)
from calibrate.surfaces import fit_poisson, fit_surfaces, fit_wls
from pfsm.cli.main import main
from pfsm.grammar import decode
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import INPUTS, features


def test_poisson_regression_recovers_slopes_and_shrinks_rare_moves():
    rng = np.random.default_rng(0)
    n, E = 40, 2
    z = rng.uniform(-1, 1, (n, 2))
    X = np.stack([features(r, 1)[0] for r in z])
    beta = np.array([0.8, -0.5])
    alpha = np.log([2.0, 0.5])
    expo = rng.uniform(50, 100, (n, E))
    counts = rng.poisson(expo * np.exp(alpha[None, :] + (z @ beta)[:, None]))
    a, b, cov = fit_poisson(counts, expo, X, lam=0.01)
    assert np.allclose(b, beta, atol=4 * np.sqrt(np.diag(cov)).max())
    assert np.allclose(a, alpha, atol=0.1)
    rare = rng.poisson(0.002 * expo * np.exp((z @ beta)[:, None]))  # a handful of events
    _, b_rare, _ = fit_poisson(rare, expo, X, lam=10.0)
    assert np.abs(b_rare).max() < 0.5 * np.abs(beta).max()


def test_poisson_regression_survives_one_fast_move_on_few_points():
    # a leave-one-out fit of a real 11-point design with one episode per point: one move in
    # 0.03 s at one corner, 43 in 2.3 s at another; a full Newton step diverged (singular)
    counts = np.zeros((10, 3))
    counts[7, 0], counts[7, 1] = 1, 43
    expo = np.zeros((10, 3))
    expo[0, 0], expo[7, 0], expo[8, 0], expo[7, 1] = 1.95, 0.03, 5.09, 2.3
    X = np.array([[1, .71, .88, -.55], [1, .43, -.72, .89], [1, -.5, .77, .78],
                  [1, -1, -1, -1], [1, -1, -1, 1], [1, -1, 1, 1], [1, -1, 1, -1],
                  [1, 1, -1, 1], [1, 1, 1, -1], [1, 1, 1, 1]])
    a, b, cov = fit_poisson(counts, expo, X, lam=0.1)
    assert np.isfinite(a).all() and np.isfinite(b).all() and np.isfinite(cov).all()
    # the fitted rate where the 43 moves were seen is close to theirs
    assert np.exp(a[1] + X[7, 1:] @ b) == pytest.approx(43 / 2.3, rel=0.3)


def test_weighted_least_squares_is_exact_on_exact_data():
    z = np.linspace(-1, 1, 7)[:, None]
    X = np.stack([features(r, 2)[0] for r in z])
    y = 0.3 + 0.2 * z[:, 0] - 0.1 * z[:, 0] ** 2
    coef, cov = fit_wls(y, np.ones(7), X, 0.0)
    assert np.allclose(coef, [0.3, 0.2, -0.1]) and cov.shape == (3, 3)


def _points(slope: float, n: int = 8, seed: int = 0):
    """Design points whose BB NO->OS rate moves with log a_BB by ``slope``."""
    rng = np.random.default_rng(seed)
    X = design_points(n, seed=seed)
    out = []
    for j, row in enumerate(X):
        x = dict(zip([i.name for i in INPUTS], row))
        expo = np.zeros((3, 3, 15))
        moves = np.zeros((3, 3, 15, 15))
        expo[0, 0, 0] = 200.0
        moves[0, 0, 0, 1] = rng.poisson(200 * 1.5 * x["a_BB"] ** slope)
        cs = np.zeros((3, 3, 5, 2))
        cs[0, 0, 0, 0], steps = (1 - 0.2 * x["a_BB"]) * 1000, np.zeros((3, 3, 5, 2))
        steps[0, 0, 0, 0] = 1000
        out.append(PointStats(j, x, 0.088, expo, moves, cs, steps, {},
                              {"BB": [0.1 * x["a_BB"], 1000.0]}))
    return out


def test_the_selection_follows_the_data():
    flat = fit_surfaces(_points(0.0, 10), scenario=DEFAULT_SCENARIO, table_iv=False)
    steep = fit_surfaces(_points(1.0, 10), scenario=DEFAULT_SCENARIO, table_iv=False)
    assert steep.rates[("BB", "GF NO", "GF OS")].degree >= 1
    assert flat.rates[("BB", "GF NO", "GF OS")].degree == 0  # no gain, no slope
    fam = {f["family"]: f for f in steep.selection["families"]}["rates BB"]
    assert fam["keys"] == 1 and fam["per_key"] >= max(fam["global"].values()) - 1.0
    # exp(s(x) - s(x0)) follows a_BB^1 between the defaults and a faster robot
    sf = steep.rates[("BB", "GF NO", "GF OS")]
    ratio = np.exp(steep.delta(sf, {"a_BB": 0.9, "d_BB": 0.25, "p_range": 0.25}))
    assert ratio == pytest.approx(0.9 / 0.5, rel=0.25)


def test_braitenbergs_counts_are_kept_for_the_local_correction():
    pts = _points(1.0, 6)
    surf = fit_surfaces(pts, scenario=DEFAULT_SCENARIO, table_iv=False)
    corr = surf.correction
    assert corr.behaviors == ("BB",)
    assert np.array_equal(corr.moves["BB"], np.stack([p.moves[0] for p in pts]))
    assert np.array_equal(corr.exposure["BB"], np.stack([p.exposure[0] for p in pts]))
    assert corr.points.tolist() == [[p.x[i.name] for i in INPUTS] for p in pts]
    assert fit_surfaces(pts, scenario=DEFAULT_SCENARIO, table_iv=False,
                        corrected=()).correction is None


def test_rate_surfaces_keep_levels_and_bounds():
    """Each context's level (the unseen marker where the move never happened), and the range of
    the linear predictor over the design points, which the model clamps to."""
    from calibrate.design import design_points as dp
    from pfsm.surfaces import UNSEEN_LEVEL

    steep = fit_surfaces(_points(1.0, 10), scenario=DEFAULT_SCENARIO, table_iv=False)
    sf = steep.rates[("BB", "GF NO", "GF OS")]
    assert sf.levels[0] != UNSEEN_LEVEL and (sf.levels[1:] == UNSEEN_LEVEL).all()
    assert sf.levels[0] == sf.coef[0]
    # the fitted log-rates at the design points are log(1.5 a) within noise, and lie in bounds
    X = dp(10, seed=0)
    fitted = [sf.coef @ features(steep._z(sf.inputs, dict(zip([i.name for i in INPUTS], r)))[0],
                                 sf.degree)[0] for r in X]
    lo, hi = sf.bounds
    assert lo == pytest.approx(min(fitted)) and hi == pytest.approx(max(fitted))
    assert np.exp(hi) == pytest.approx(1.5 * X[:, 0].max(), rel=0.2)


def test_design_points_are_seeded_and_in_range():
    for method in ("lhs", "sobol"):
        a, b = design_points(9, method=method, seed=3), design_points(9, method=method, seed=3)
        assert np.array_equal(a, b)
        lo, hi = np.array([i.low for i in INPUTS]), np.array([i.high for i in INPUTS])
        assert ((a >= lo) & (a <= hi)).all()
    x = dict(zip([i.name for i in INPUTS], design_points(2, seed=0)[0]))
    for v in point_controllers(x, pair=True).values():
        decode(v)  # every controller is a valid vector
    assert set(point_controllers(x, pair=True)) - set(point_controllers(x)) == {"pair"}


def test_corner_points_are_a_balanced_half_fraction_of_the_box():
    C = corner_points()
    lo, hi = np.array([i.low for i in INPUTS]), np.array([i.high for i in INPUTS])
    assert C.shape == (8, 4)
    signs = np.where(np.isclose(C, hi), 1.0, np.where(np.isclose(C, lo), -1.0, np.nan))
    assert not np.isnan(signs).any()  # every coordinate at a bound
    assert len({tuple(r) for r in signs}) == 8  # distinct corners
    assert np.all(signs.sum(axis=0) == 0)  # each input at each bound in half of them
    assert np.allclose(signs.T @ signs, 8 * np.eye(4))  # no input confounded with another
    assert np.all(signs.prod(axis=1) == 1)  # the generator: x4 = x1 x2 x3
    # Braitenberg at full aggressivity and the shortest distance is among them
    assert any(np.isclose(r[0], hi[0]) and np.isclose(r[1], lo[1]) for r in C)
    two = corner_points(INPUTS[:2])
    assert two.shape == (4, 2) and len({tuple(r) for r in two}) == 4  # all corners of a square


def test_a_design_resumes_from_its_points(tmp_path):
    X = design_points(3, seed=1)[:1]
    kw = {"episodes": 1, "seed": 4, "scenario": DEFAULT_SCENARIO.with_(horizon_s=6.0),
          "contexts": "origin", "folder": tmp_path, "table_iv": False}
    first = run_design(X, **kw)[0]
    cached = json.loads((tmp_path / "point-0.json").read_text())
    again = run_design(X, **kw)[0]  # read back, not simulated
    assert np.array_equal(first.moves, again.moves) and cached["stats"]["index"] == 0
    assert again.wall_seconds == first.wall_seconds


def test_from_sim_writes_surfaces_the_model_reads(tmp_path, capsys):
    out = tmp_path / "P.json"
    code = main(["calibrate", "--from-sim", "--episodes", "3", "--design-points", "3",
                 "--design-episodes", "1", "--bootstrap", "10", "--seed", "2", "-o", str(out)])
    assert code == 0
    data = json.loads(out.read_text())
    assert data["surfaces"]["kind"] == "pfsm-response-surfaces"
    # the three space-filling points, then half of the box's corners
    assert len(data["surfaces"]["design"]["points"]) == 3 + 8
    assert data["surfaces"]["design"]["corners"] == 8
    corr = data["surfaces"]["correction"]
    assert list(corr["behaviors"]) == ["BB"] and len(corr["points"]) == 11
    assert "local correction of BB's rates by the counts of 11 design points" in \
        capsys.readouterr().out
    assert main(["cost", "[1 2 1 0 4 6 3 3 0.7 0.3 0.6 0 0.3 0.35 0.3 0.3]", "--params",
                 str(out), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["continuous"]["inputs"] == {"a_BB": 0.7, "d_BB": 0.3, "a_LF": 0.6, "p_range": 0.3}
    assert main(["cost", "[1 2 1 0 4 6 3 3]", "--params", str(out), "--json"]) == 0
    default = json.loads(capsys.readouterr().out)["expected_cost"]
    assert default != got["expected_cost"]


def test_the_pairs_rates_get_surfaces_in_both_behaviours_inputs():
    # the pair's GF WS -> GF NO rate falls as Braitenberg reacts later (d_BB) and rises with
    # light following's speed; the family reads all of both behaviours' inputs
    import dataclasses

    from pfsm.surfaces import PAIR_INPUTS, PAIR_NAME

    rng = np.random.default_rng(4)
    pts = []
    for p in _points(1.0, 10):
        expo, moves = np.zeros(15), np.zeros((15, 15))
        expo[3] = 300.0
        rate = 2.0 * (p.x["a_LF"] / 0.5) * np.exp(-2.0 * (p.x["d_BB"] - 0.25))
        moves[3, 0] = rng.poisson(300.0 * rate)
        pts.append(dataclasses.replace(p, pair_exposure=expo, pair_moves=moves))
    surf = fit_surfaces(pts, scenario=DEFAULT_SCENARIO, table_iv=False)
    sf = surf.rates[(PAIR_NAME, "GF WS", "GF NO")]
    assert sf.inputs == PAIR_INPUTS and sf.degree >= 1
    up = {"a_BB": 0.5, "d_BB": 0.25, "a_LF": 0.9, "p_range": 0.25}
    late = {"a_BB": 0.5, "d_BB": 0.6, "a_LF": 0.5, "p_range": 0.25}
    assert np.exp(surf.delta(sf, up)) > 1.4 and np.exp(surf.delta(sf, late)) < 0.8
    # a point without the pair's runs (simulated before it was a controller) leaves it out
    old = [dataclasses.replace(pts[0], pair_exposure=None, pair_moves=None)] + pts[1:]
    assert not any(k[0] == PAIR_NAME for k in fit_surfaces(
        old, scenario=DEFAULT_SCENARIO, table_iv=False).rates)
    back = type(pts[0]).from_dict(pts[0].to_dict())
    assert np.array_equal(back.pair_moves, pts[0].pair_moves)
