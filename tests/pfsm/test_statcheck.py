"""Statistical checking on episodes: labels, windows, Clopper-Pearson, SPRT, the CLI."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import binomtest

from pfsm.arena import default_arena
from pfsm.cli.main import main
from pfsm.errors import InvalidProperty
from pfsm.requirements import parse_requirement
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.episode import episode_labels
from pfsm.statcheck import (
    check_bounded,
    clopper_pearson,
    estimate_property,
    interval_verdict,
    path_holds,
    reward_value,
    sprt,
)


@dataclass
class Trace:
    t_s: np.ndarray
    done: np.ndarray
    black_seen: np.ndarray
    collision: np.ndarray
    step_cost: np.ndarray

    def label(self, name):
        return getattr(self, name)


def trace(done_at=None, black_at=None, collide_at=(), n=101, dT=0.1):
    t = np.arange(n) * dT
    done = np.zeros(n, bool)
    black = np.zeros(n, bool)
    coll = np.zeros(n, bool)
    if done_at is not None:
        done[done_at:] = True
    if black_at is not None:
        black[black_at:] = True
    coll[list(collide_at)] = True
    return Trace(t, done, black, coll, np.ones(n - 1))


@pytest.mark.parametrize("k, n", [(0, 10), (3, 10), (10, 10), (17, 40), (1, 1), (0, 1), (55, 200)])
def test_clopper_pearson_is_scipys_exact_interval(k, n):
    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    assert clopper_pearson(k, n) == pytest.approx((ci.low, ci.high), abs=1e-12)


def _error_rate(p_true, op, threshold, delta, want, runs=1500, seed=0):
    rng = np.random.default_rng(seed)
    wrong = 0
    for _ in range(runs):
        res = sprt(rng.random(4000) < p_true, op, threshold, alpha=0.05, beta=0.05, delta=delta)
        assert res.verdict != "undecided"
        wrong += res.verdict != want
    return wrong / runs


@pytest.mark.parametrize("op", [">=", "<="])
def test_sprt_error_rates_are_within_walds_bounds(op):
    # at the edges of the indifference region the errors are at most about alpha/(1-beta)
    t, d = 0.6, 0.1
    holds_p, fails_p = (t + d, t - d) if op == ">=" else (t - d, t + d)
    bound = 0.05 / 0.95
    assert _error_rate(holds_p, op, t, d, "holds") <= bound + 0.02
    assert _error_rate(fails_p, op, t, d, "fails", seed=1) <= bound + 0.02
    # far from the bound it decides quickly and right
    assert sprt([True] * 200, ">=", 0.6, delta=0.1).verdict == "holds"
    assert sprt([False] * 200, ">=", 0.6, delta=0.1).decided_after < 10
    assert sprt([True, False] * 3, ">=", 0.5, delta=0.01).verdict == "undecided"
    with pytest.raises(InvalidProperty):
        sprt([True], ">=", 0.5, alpha=0.7)


def test_windows_count_steps_as_the_chain_does():
    dt = 0.1  # a bound k covers the start state and poses at t <= (k - 1) dt
    tr = trace(done_at=10)  # done from t = 1.0 s
    assert path_holds(parse_requirement('P>=0.5 [ F<=11 "done" ]'), tr, dt)
    assert not path_holds(parse_requirement('P>=0.5 [ F<=10 "done" ]'), tr, dt)
    # the start state carries no label: !"done" holds there at once
    assert path_holds(parse_requirement('P>=0.5 [ F<=1 !"done" ]'), tr, dt)
    assert not path_holds(parse_requirement('P>=0.5 [ G<=20 !"done" ]'), tr, dt)
    assert path_holds(parse_requirement('P>=0.5 [ G<=10 !"done" ]'), tr, dt)
    assert path_holds(parse_requirement('P>=0.5 [ X !"done" ]'), tr, dt)
    hit = trace(done_at=50, collide_at=[30])
    assert not path_holds(parse_requirement('P>=0.5 [ !"collision" U<=100 "done" ]'), hit, dt)
    assert path_holds(parse_requirement('P>=0.5 [ !"done" U<=100 "collision" ]'), hit, dt)
    assert path_holds(parse_requirement('P>=0.5 [ "init" U<=100 true ]'), hit, dt)
    # on a finer time grid (32 ms control steps) the same seconds are read
    fine = trace(done_at=32, n=400, dT=0.032)  # done at 1.024 s
    assert not path_holds(parse_requirement('P>=0.5 [ F<=11 "done" ]'), fine, dt)
    assert path_holds(parse_requirement('P>=0.5 [ F<=12 "done" ]'), fine, dt)
    # C<=k sums (k - 1) steps of dt: 50 steps of 0.1 s = 156.25 control steps of 32 ms
    assert reward_value(parse_requirement('R{"cost"}<=1 [ C<=51 ]'), fine, dt) == pytest.approx(
        round(5.0 / 0.032) * 0.032 / 0.1)


def test_unbounded_or_too_long_properties_are_refused():
    with pytest.raises(InvalidProperty, match="unbounded"):
        check_bounded(parse_requirement('P>=0.5 [ F "done" ]'), 120.0, 0.1)
    with pytest.raises(InvalidProperty, match="up to 1201"):
        check_bounded(parse_requirement('P>=0.5 [ F<=1202 "done" ]'), 120.0, 0.1)
    check_bounded(parse_requirement('P>=0.5 [ F<=1201 "done" ]'), 120.0, 0.1)


def test_estimates_of_probabilities_and_rewards():
    eps = [trace(done_at=i) for i in (5, 15, 25, 200)] * 5  # 20 episodes, 200: never
    p = estimate_property(parse_requirement('P>=0.3 [ F<=21 "done" ]'), eps, dt_s=0.1)
    assert (p.estimate, p.successes, p.episodes) == (0.5, 10, 20)
    assert p.interval == pytest.approx(clopper_pearson(10, 20))
    r = estimate_property(parse_requirement('R{"cost"}<=100 [ C<=51 ]'), eps, dt_s=0.1)
    assert r.estimate == pytest.approx(50.0) and r.verdict == "holds"  # every episode: 50
    assert estimate_property(parse_requirement('R{"cost"}<=40 [ C<=51 ]'), eps,
                             dt_s=0.1).verdict == "fails"
    assert estimate_property(parse_requirement('P=? [ F<=21 "done" ]'), eps, dt_s=0.1).verdict is None


def test_episode_labels_follow_the_arena():
    sc = DEFAULT_SCENARIO
    arena = default_arena(sc)
    bx, by = sc.black_patches_xy_m[0]
    # from grey into the black patch, then to the white corner, then against the top wall
    xs = np.array([bx, bx, 1.8, 1.75, 1.0])
    ys = np.array([by - 0.4, by, 1.8, 1.75, 2.0 - sc.robot_radius_m])
    lab = episode_labels(arena, xs, ys, dt_s=0.032, scenario=sc)
    assert lab.black_seen.tolist() == [False, True, True, True, True]
    assert lab.done.tolist() == [False, False, True, True, False]
    assert lab.collision.tolist() == [False, False, False, False, True]
    assert lab.t_s.tolist() == pytest.approx([0, 0.032, 0.064, 0.096, 0.128])


def test_simulate_property_cli(capsys):
    argv = ["simulate", "--manual", "--episodes", "3", "--seed", "2", "--horizon", "10",
            "--property", 'P>=0.5 [ F<=101 "black_seen" ]', "--property", 'R{"cost"}=? [ C<=51 ]']
    assert main([*argv, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    props = out["properties"]
    assert [p["property"] for p in props] == [argv[-3], argv[-1]]
    assert set(props[0]) >= {"property", "estimate", "interval", "verdict", "episodes"}
    assert props[0]["episodes"] == 3 and props[1]["verdict"] is None
    assert main(["simulate", "--manual", "--episodes", "1", "--horizon", "10",
                 "--property", 'P>=0.5 [ F<=1201 "done" ]']) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "episodes last 10 s" in err


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 60), st.integers(1, 60), st.sampled_from([">=", ">", "<=", "<"]),
       st.floats(0.05, 0.95))
def test_a_verdict_never_contradicts_its_interval(k, extra, op, bound):
    """``holds`` when the whole interval meets the bound, ``fails`` when none of it does, and
    ``undecided`` only where the interval straddles it (the SPRT may decide only there)."""
    n = k + extra
    eps = [trace(done_at=5)] * k + [trace()] * extra
    req = parse_requirement(f'P{op}{bound:.3f} [ F<=21 "done" ]')
    est = estimate_property(req, eps, dt_s=0.1)
    lo, hi = est.interval
    meets = [req.satisfied_by(lo), req.satisfied_by(hi)]
    if all(meets):
        assert est.verdict == "holds"
    elif not any(meets):
        assert est.verdict == "fails"
    else:
        assert est.verdict in ("holds", "fails", "undecided")
    assert est.episodes == n


def test_an_interval_wholly_below_the_bound_fails_whatever_the_sprt_says():
    # 13 of 40: the interval [0.19, 0.49] lies below 0.885, so the requirement fails
    eps = [trace(done_at=5)] * 13 + [trace()] * 27
    est = estimate_property(parse_requirement('P>=0.885 [ F<=21 "done" ]'), eps, dt_s=0.1)
    assert est.interval[1] < 0.885 and est.verdict == "fails"
    assert interval_verdict(parse_requirement('P>=0.5 [ F<=21 "done" ]'), (0.4, 0.6)) == "undecided"
