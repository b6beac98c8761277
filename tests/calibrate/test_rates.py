"""The rate model's estimators on logs with known answers."""

import numpy as np
import pandas as pd
import pytest

from calibrate.phases import compare_phases, fit_h2, sojourns
from calibrate.rates import contexts_of, count_moves, fit_rates, shrunk_rates
from pfsm.errors import InvalidLog
from pfsm.params import params_from_scenario
from pfsm.percepts import GF, NO, OC, OS
from pfsm.scenario import DEFAULT_SCENARIO

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
DT = 0.032


def ctmc_log(rates: dict, behavior: int, runs: int, seconds: float, seed: int,
             after_black: dict | None = None) -> pd.DataFrame:
    """Runs of a continuous-time chain over joint states with the given rates (``after_black``
    once a black state was visited), sampled every 32 ms (the simulator's control step): one
    behaviour, positions at rest."""
    rng = np.random.default_rng(seed)
    rows = []
    for r in range(runs):
        s, t, clock, seen = 0, 0.0, 0.0, False
        while clock < seconds:
            seen |= s // 5 == 1
            table = after_black if seen and after_black is not None else rates
            out = {b: lam for (a, b), lam in table.items() if a == s}
            total = sum(out.values())
            stay = rng.exponential(1 / total) if total > 0 else np.inf
            end = min(clock + stay, seconds)
            while t < end:
                rows.append((f"r{r}", t, s))
                t += DT
            clock += stay
            if total > 0 and clock < seconds:
                targets = list(out)
                s = targets[rng.choice(len(targets), p=np.array(list(out.values())) / total)]
    df = pd.DataFrame(rows, columns=["run", "t", "s"])
    df["behavior"], df["f"], df["c"] = behavior, df["s"] // 5, df["s"] % 5
    df["x"] = df["y"] = 1.0
    df["sigma_oa"] = 0.0
    return df


GF_NO, GF_OS, BF_NO = GF * 5 + NO, GF * 5 + OS, 5 + NO
RATES = {(GF_NO, GF_OS): 0.5, (GF_OS, GF_NO): 2.0, (GF_NO, BF_NO): 0.05, (BF_NO, GF_NO): 0.25}


def test_rates_are_moves_over_exposure_and_hold_their_intervals():
    df = ctmc_log(RATES, 1, runs=40, seconds=120, seed=1)
    fit = fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none", phases="none",
                    prior_s=0.0, allow_fallback=True)
    lam = fit.model.rates[0, 0]
    for (a, b), true in RATES.items():
        lo, hi = fit.intervals[0, 0, a, b]
        assert lo <= true <= hi and lam[a, b] == pytest.approx(true, rel=0.15)
    assert lam.sum() == pytest.approx(sum(RATES.values()), rel=0.1)  # nothing else moves
    assert "LF" in fit.fallbacks[0]  # light following had no logs: Table IV's rates, recorded


def test_a_behaviour_without_logs_is_refused_unless_fallback():
    df = ctmc_log(RATES, 1, runs=2, seconds=20, seed=2)
    with pytest.raises(InvalidLog, match=r"rates of BB: 3\d\.\d s of logs"):
        fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR)


def test_contexts_follow_the_stay_and_the_switch():
    run = np.array([0, 0, 0, 0, 0, 0, 1, 1])
    beh = np.array([1, 1, 2, 2, 2, 1, 2, 2])
    c = np.array([0, 0, 0, 1, 1, 1, 0, 1])
    # start (2) until c changes; a switch sets 1 until c changes; a change of c sets 0
    assert contexts_of(run, beh, c, "origin").tolist() == [2, 2, 1, 0, 0, 1, 2, 0]
    assert contexts_of(run, beh, c, "none").tolist() == [0] * 8


def test_shrinkage_borrows_from_the_pooled_rate():
    t = np.arange(6) * 1.0
    run = np.zeros(6, dtype=int)
    beh = np.ones(6, dtype=int)
    s = np.array([0, 1, 0, 0, 0, 0])
    e = np.array([0, 0, 1, 1, 1, 1])
    counts = count_moves(t, run, beh, s, e, 2, 15)
    assert counts.exposure[0, 0, 0] == 1 and counts.exposure[0, 1, 0] == 3
    lam = shrunk_rates(counts, prior_s=2.0)
    pooled = 1 / 4  # one move 0 -> 1 over four seconds in state 0
    assert lam[0, 1, 0, 1] == pytest.approx((0 + 2 * pooled) / (3 + 2))
    assert lam[0, 0, 0, 1] == pytest.approx((1 + 2 * pooled) / (1 + 2))


def test_fast_or_stuck_contacts_are_told_apart_from_one_law():
    rng = np.random.default_rng(3)
    n = 400
    stuck = rng.random(n) < 0.15
    d = np.where(stuck, rng.exponential(500.0, n), rng.exponential(1.5, n))
    cut = np.minimum(d, 60.0)  # a run lasts 60 s at most
    fit = fit_h2(cut, d <= 60.0)
    assert fit.pi_stuck == pytest.approx(0.15, abs=0.05)
    assert 1 / fit.rate_fast == pytest.approx(1.5, rel=0.2) and fit.rate_stuck < 0.01
    # as samples of a log: held-out likelihood prefers two phases here, one for exponential stays
    for law, wins in ((cut, True), (np.minimum(rng.exponential(2.0, n), 60.0), False)):
        t, run, beh, c = [], [], [], []
        clock = 0.0
        for i, dur in enumerate(law):
            k = max(2, int(dur / DT))
            t += list(clock + DT * np.arange(k + 3))
            run += [i] * (k + 3)
            beh += [2] * (k + 3)
            c += [NO] + [OC] * k + [NO, NO]
            clock += DT * (k + 3) + 1.0
        stays = sojourns(np.array(t), np.array(run), np.array(beh), np.array(c), behavior_id=2,
                         states=(OC,))
        test = compare_phases(stays, rng=np.random.default_rng(0))
        assert (test["h2"] > test["exp"] + 2.0) == wins


def test_rates_after_black_are_their_own_when_the_logs_say_so():
    WF_NO = 10 + NO
    before = {(GF_NO, BF_NO): 0.1, (BF_NO, GF_NO): 0.5, (GF_NO, WF_NO): 0.1, (WF_NO, GF_NO): 0.5}
    after = {**before, (GF_NO, WF_NO): 0.02}  # after a patch, white is farther away
    df = ctmc_log(before, 1, runs=60, seconds=120, seed=4, after_black=after)
    fit = fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none", phases="none",
                    seen="auto", allow_fallback=True)
    chosen = {d["what"]: d for d in fit.selection if d.get("chosen")}
    assert chosen["after black"]["rule"] == "split"
    rm = fit.model
    assert rm.rates[0, 0, GF_NO, WF_NO] == pytest.approx(0.1, rel=0.2)
    assert rm.seen_rates[0, 0, GF_NO, WF_NO] == pytest.approx(0.02, rel=0.35)
    lo, hi = fit.seen_intervals[0, 0, GF_NO, WF_NO]
    assert lo <= 0.02 <= hi
    block = fit.to_dict()
    row = next(r for r in block["moves_after_black"]["BB"]
               if r["from"] == "GF NO" and r["to"] == "WF NO")
    assert row["events"] == int(fit.seen_counts.moves[0, 0, GF_NO, WF_NO]) > 0
    # the chain steps from m = 1 with the rates after black
    from pfsm.ratemodel import rate_model_from_dict

    back = rate_model_from_dict(block, where="test")
    assert np.array_equal(back.seen_rates, rm.seen_rates)
    K = back.percept_kernels(0.1)
    sp = back.space
    p0, p1 = sp.index(GF_NO, 0), sp.index(GF_NO, 1)
    to_white = sp.floor == 2
    assert K[0, p0, to_white].sum() > 3 * K[0, p1, to_white].sum()
    # the same chain without the split: one law before and after
    same = fit_rates(ctmc_log(before, 1, runs=60, seconds=120, seed=5), scenario=DEFAULT_SCENARIO,
                     prior=PRIOR, contexts="none", phases="none", seen="auto",
                     allow_fallback=True)
    assert {d["what"]: d for d in same.selection if d.get("chosen")}["after black"]["rule"] \
        == "none" and same.model.seen_rates is None


def lag_log(runs: int, seconds: float, seed: int, rate_in: float, share: float, catch_up: float,
            leave: float, turn_away: float) -> pd.DataFrame:
    """Braitenberg on grey reaching black at ``rate_in``: with ``share`` its sensors read black
    while its centre is still on grey (``f`` black, ``f_truth`` grey), and the centre catches up
    at ``catch_up`` or the sensors leave the patch again at ``turn_away``; the plain black state
    leaves for grey at ``leave``.  Sampled every 32 ms."""
    rng = np.random.default_rng(seed)
    rows = []
    for r in range(runs):
        state, t, clock, seen = "GF", 0.0, 0.0, False  # GF, BF, lagBF, lagGF
        while clock < seconds:
            out = {"GF": ({"lagBF": rate_in * share, "BF": rate_in * (1 - share)} if not seen
                          else {"BF": rate_in}),
                   "BF": {"GF": leave}, "lagBF": {"BF": catch_up, "lagGF": turn_away},
                   "lagGF": {"lagBF": rate_in}}[state]
            total = sum(out.values())
            end = min(clock + rng.exponential(1 / total), seconds)
            f, truth = {"GF": (0, 0), "BF": (1, 1), "lagBF": (1, 0), "lagGF": (0, 0)}[state]
            while t < end:
                rows.append((f"r{r}", t, f, truth))
                t += DT
            clock = end
            if clock < seconds:
                targets = list(out)
                state = targets[rng.choice(len(targets), p=np.array(list(out.values())) / total)]
                seen |= state != "GF"
    df = pd.DataFrame(rows, columns=["run", "t", "f", "f_truth"])
    df["behavior"], df["c"] = 1, NO
    df["x"] = df["y"] = 1.0
    df["sigma_oa"] = 0.0
    return df


def test_the_centre_lag_recovers_its_share_and_rates_and_the_cost_reads_the_centre():
    from calibrate.rates import entry_shares

    df = lag_log(runs=400, seconds=30, seed=3, rate_in=0.5, share=0.3, catch_up=3.0,
                 leave=0.4, turn_away=2.0)
    fit = fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none", phases="none",
                    prior_s=0.0, allow_fallback=True)
    rm = fit.model
    sp = rm.space
    assert sp.has_lag and sp.n_states == 30 and rm.lag_entry[0] == pytest.approx(0.3, abs=0.05)
    lag_bf, lag_gf = int(sp.lag_copy[BF_NO]), int(sp.lag_copy[GF_NO])
    R = rm.rates[0, 0]
    assert R[lag_bf, BF_NO] == pytest.approx(3.0, rel=0.2)  # the centre catches up
    assert R[lag_bf, lag_gf] == pytest.approx(2.0, rel=0.25)  # the sensors leave first
    assert R[lag_gf, lag_bf] == pytest.approx(0.5, rel=0.2)
    # arrivals: the plain rate holds them all, the share sends some to the copy before black
    Q0 = rm.generator(1, 0)
    assert Q0[GF_NO, BF_NO] + Q0[GF_NO, lag_bf] == pytest.approx(0.5, rel=0.15)
    # a sample with the centre behind is costed as black not seen
    m = fit.cell_steps[0, 1, NO]  # Braitenberg on the sensors' black, NO, by m
    assert m[0] > 0 and m[1] > 0
    t = df["t"].to_numpy()
    run = pd.factorize(df["run"])[0]
    u = np.zeros(len(df), dtype=bool)
    share = entry_shares(t, run, df["behavior"].to_numpy(), np.ones(len(df), int), u)
    assert np.isnan(share).all() or np.allclose(share, 0.0)  # no arrivals: nothing to share
    none = fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none", phases="none",
                     prior_s=0.0, allow_fallback=True, lag="none")
    assert not none.model.space.has_lag and none.model.lag_entry is None
    assert none.cell_steps[0, 1, NO, 0] == 0  # without copies the sensors' black is seen


def test_an_unknown_lag_rule_is_refused_by_name():
    df = ctmc_log(RATES, 1, runs=2, seconds=5, seed=1)
    with pytest.raises(InvalidLog, match="lag = 'sensors'; allowed: none, centre"):
        fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, lag="sensors", allow_fallback=True)


def test_runs_that_alternate_bb_and_lf_give_the_pairs_rates_and_leave_the_behaviours_alone():
    from calibrate.rates import pair_runs

    solo = ctmc_log(RATES, 1, runs=30, seconds=120, seed=4)
    pair_truth = {(GF_NO, GF_OS): 0.2, (GF_OS, GF_NO): 0.3, (GF_NO, BF_NO): 0.1,
                  (BF_NO, GF_NO): 0.6}
    pair = ctmc_log(pair_truth, 1, runs=30, seconds=120, seed=5)
    pair["run"] = "p" + pair["run"]
    pair["behavior"] = 1 + pair.groupby("run").cumcount() % 2  # BB, LF, BB, ... every sample
    df = pd.concat([solo, pair], ignore_index=True)
    run = pd.factorize(df["run"])[0]
    flagged = pair_runs(run, df["behavior"].to_numpy())
    assert flagged[len(solo):].all() and not flagged[:len(solo)].any()
    fit = fit_rates(df, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none", phases="none",
                    lag="none", prior_s=0.0, allow_fallback=True)
    lam, lam_pair = fit.model.rates[0, 0], fit.model.pair_rates[0]
    for (a, b), true in RATES.items():  # Braitenberg's own runs only
        assert lam[a, b] == pytest.approx(true, rel=0.15)
    for (a, b), true in pair_truth.items():
        assert lam_pair[a, b] == pytest.approx(true, rel=0.2)
    # an FSM that alternates on a stretch of a run stays in its behaviours' rates
    part = pair.copy()
    part["behavior"] = np.where(part.groupby("run").cumcount() < 2000, 1, part["behavior"])
    assert not pair_runs(pd.factorize(part["run"])[0], part["behavior"].to_numpy()).any()
    alone = fit_rates(solo, scenario=DEFAULT_SCENARIO, prior=PRIOR, contexts="none",
                      phases="none", lag="none", prior_s=0.0, allow_fallback=True)
    assert alone.model.pair_rates is None
