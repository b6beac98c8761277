"""The calibrated rate model (:mod:`pfsm.ratemodel`) estimated from logs at their own resolution.

Every log sample is classified into a joint floor-and-collision state ``s = f * 5 + c`` (the
collision state as the infrared ring reports it, :mod:`calibrate.classify`).  Between two
samples the robot is exposed, for the time between them, to every move out of its state under
the behaviour active at the first sample; a change of state is a move of that behaviour.  So a
behaviour switch inside a step of the microscopic model cannot lend one behaviour's move to
another, as the 0.1 s grid does (light following "leaving" white floor it never leaves).

Estimators:

- **rates** ``lambda[b, e, s, s']``: moves over exposure (the maximum likelihood of a
  continuous-time Markov chain), shrunk towards the rate pooled over contexts by ``prior_s``
  seconds of pseudo-exposure, ``(n + prior_s * pooled) / (tau + prior_s)``, so a context seen
  briefly borrows from the others; exact chi-square (Garwood) interval of the raw ratio;
- **contexts** (``none`` or ``origin``: the behaviour entered the stay itself, was switched on
  during it, or it began at the start), **after black** (``none`` or ``split``: rates of their
  own once black was seen, shrunk towards the rates of all the logs; the robot leaving a black
  patch is not where a random start puts it) and **phases** (a light-following contact as fast
  or stuck, :mod:`calibrate.phases`): each chosen by held-out log-likelihood over runs (two
  folds);
- **centre behind** (``lag="centre"``, :func:`centre_lag`): a hidden copy of every state for
  the samples whose ground sensors have read black while the centre has not been on black
  yet, with its own rates and, per behaviour, the share of first arrivals on black that enter
  it (:func:`entry_shares`);
- **step cost**: eq. 1's mean step cost in each ``(b, f, c, m)`` cell (the move to the next
  sample under ``b``, proximity and ``sigma_F`` at that sample, ``sigma_F`` from the floor under
  the centre whatever the cell's floor reads), with ``MIN_CELL_STEPS`` steps or more; other
  cells keep the analytic cost (the loader fills them).

A behaviour with less than ``min_exposure_s`` of logs cannot support its rates: that is an
:class:`~pfsm.errors.InvalidLog` naming it and its exposure, or with ``allow_fallback`` the
rates of Table IV's PFSMs (as rates, ``-ln(1 - p) / dt``), recorded under ``fallbacks``.  Stop
moves nothing by itself (Table IV, footnote i): without logs its rates are 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from pfsm.errors import InvalidLog
from pfsm.grammar import BEHAVIORS
from pfsm.params import MicroParams
from pfsm.percepts import BF, COLLISIONS, FLOORS, OC, WF, PerceptSpace
from pfsm.ratemodel import PAIR_BEHAVIORS, RateModel

from .phases import H2Fit, compare_phases, fit_h2, sojourns
from .stats import poisson_rate_interval

__all__ = [
    "CONTEXT_RULES",
    "PHASE_RULES",
    "SEEN_RULES",
    "LAG_RULES",
    "MIN_CELL_STEPS",
    "RateFit",
    "contexts_of",
    "count_moves",
    "shrunk_rates",
    "shrunk_towards",
    "heldout_loglik",
    "loglik",
    "fit_rates",
    "PAIR_RUN_SHARE",
    "alternating",
    "pair_runs",
    "without_pair_runs",
    "pair_rates_of",
]

CONTEXT_RULES = ("none", "origin")
LAG_RULES = ("none", "centre")
#: Pseudo-arrivals that shrink a behaviour's share of arrivals with the centre behind towards
#: the share pooled over behaviours.
LAG_PRIOR_ENTRIES = 5.0
#: Share of a run's samples that alternate Braitenberg and light following for the run to be
#: one of the pair (:func:`pair_runs`): the pair's controller alternates on all of them; FSMs
#: that hand over at the edge of range alternate on a fifth to a quarter of theirs.
PAIR_RUN_SHARE = 0.9
PHASE_RULES = ("none", "lf-contact")
SEEN_RULES = ("none", "split")
#: Steps a cell of the step-cost table needs before its mean replaces the analytic cost.
MIN_CELL_STEPS = 50
_S = 15
_ORIGIN = ("own", "switched", "start")
_SHORT = tuple(BEHAVIORS[i].short for i in BEHAVIORS.ids)
_BB, _LF = 1, 2


def _names15() -> list[str]:
    return [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(_S)]


def contexts_of(run: np.ndarray, behavior: np.ndarray, c: np.ndarray, rule: str) -> np.ndarray:
    """The context of every sample: always 0 for ``none``; for ``origin``, 2 from a run's start
    until its collision state first changes, 1 from a change of behaviour until the next
    change of collision state, 0 (the behaviour's own stay) otherwise."""
    n = run.size
    if rule == "none" or n == 0:
        return np.zeros(n, dtype=np.int64)
    first = np.r_[True, run[1:] != run[:-1]]
    switched = np.r_[False, behavior[1:] != behavior[:-1]] & ~first
    moved = np.r_[False, c[1:] != c[:-1]] & ~first
    # the context is set where something happens and held until the next event (every run
    # starts with one, so holding never crosses runs)
    event = np.select([first, switched, moved], [2, 1, 0], -1)
    idx = np.where(event >= 0, np.arange(n), 0)
    np.maximum.accumulate(idx, out=idx)
    return event[idx].astype(np.int64)


@dataclass(frozen=True)
class MoveCounts:
    """``exposure[b - 1, e, s]`` seconds and ``moves[b - 1, e, s, s']`` counts."""

    exposure: np.ndarray
    moves: np.ndarray


def count_moves(t: np.ndarray, run: np.ndarray, behavior: np.ndarray, s: np.ndarray,
                e: np.ndarray, n_contexts: int, n_states: int, *, max_gap_s: float = 1.0,
                keep_runs: np.ndarray | None = None) -> MoveCounts:
    """Exposure and moves between consecutive samples of a run (gaps over ``max_gap_s`` and,
    where the boolean sample mask ``keep_runs`` is False, other runs are left out); each
    interval goes to the behaviour, context and state of its first sample."""
    same = np.r_[run[1:] == run[:-1], False]
    dt = np.r_[np.diff(t), 0.0]
    ok = same & (dt <= max_gap_s) & (dt > 0)
    if keep_runs is not None:
        ok &= keep_runs  # a boolean mask over the samples
    i = np.flatnonzero(ok)
    expo = np.zeros((3, n_contexts, n_states))
    moves = np.zeros((3, n_contexts, n_states, n_states))
    b = behavior - 1
    np.add.at(expo, (b[i], e[i], s[i]), dt[i])
    j = i[s[i + 1] != s[i]]
    np.add.at(moves, (b[j], e[j], s[j], s[j + 1]), 1.0)
    return MoveCounts(expo, moves)


def shrunk_rates(counts: MoveCounts, prior_s: float, *, self_moves: bool = False) -> np.ndarray:
    """``(3, E, S, S)`` rates per second shrunk towards the rate pooled over contexts (the
    diagonal is 0 unless ``self_moves``: counts between two state sets, where ``s -> s`` is a
    move)."""
    expo, moves = counts.exposure, counts.moves
    pe = expo.sum(axis=1)[..., None]
    pooled = np.where(pe > 0, moves.sum(axis=1) / np.maximum(pe, 1e-300), 0.0)
    denom = expo[..., None] + prior_s
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(denom > 0, (moves + prior_s * pooled[:, None]) / np.where(denom > 0, denom, 1),
                       np.broadcast_to(pooled[:, None], moves.shape))  # never seen: the pooled rate
    if not self_moves:
        n = lam.shape[-1]
        lam[..., np.arange(n), np.arange(n)] = 0.0
    return lam


def shrunk_towards(counts: MoveCounts, target: np.ndarray, prior_s: float) -> np.ndarray:
    """``(3, E, S, S)`` rates of ``counts`` shrunk towards the rates ``target`` by ``prior_s``
    seconds of pseudo-exposure (after black was seen towards the rates of all the logs)."""
    denom = counts.exposure[..., None] + prior_s
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(denom > 0, (counts.moves + prior_s * target) / np.where(denom > 0, denom, 1),
                       target)  # no exposure at all: the target's rate
    n = lam.shape[-1]
    lam[..., np.arange(n), np.arange(n)] = 0.0
    return lam


def heldout_loglik(train: MoveCounts, test: MoveCounts, prior_s: float,
                   floor_per_s: float = 1e-4) -> float:
    """Log-likelihood of ``test``'s moves and exposure under rates fitted on ``train`` (a move
    never seen in training gets ``floor_per_s``, so one surprise is finite)."""
    return loglik(shrunk_rates(train, prior_s), test, floor_per_s)


def loglik(lam: np.ndarray, test: MoveCounts, floor_per_s: float = 1e-4) -> float:
    """Log-likelihood of ``test``'s moves and exposure under the rates ``lam``."""
    L = np.maximum(lam, floor_per_s)
    n = L.shape[-1]
    L[..., np.arange(n), np.arange(n)] = 1.0
    return float((test.moves * np.log(L)).sum() - (test.exposure * lam.sum(axis=-1)).sum())


@dataclass(frozen=True)
class RateFit:
    """The estimated rate model and the evidence behind it.

    Attributes
    ----------
    model : RateModel
        Step cost cells without enough steps are NaN here (the loader fills them).
    intervals : ndarray, shape (3, E, S, S, 2)
        95 % interval of every raw rate (events over exposure).
    counts : MoveCounts
    selection : tuple of dict
        Held-out log-likelihood of every structure tried, and which was chosen.
    phase : H2Fit or None
        The light-following contact law, when chosen.
    phase_test : dict
        Its held-out comparison with one exponential.
    fallbacks : tuple of str
        What came from Table IV instead of the logs, and why.
    step_cost : ndarray, shape (3, 3, 5, 2)
        Eq. 1's mean step cost per cell, NaN where fewer than :data:`MIN_CELL_STEPS` steps
        fell (the loader fills those with the analytic cost).
    cell_steps : ndarray, shape (3, 3, 5, 2)
        Steps behind every step-cost cell.
    pair_counts : MoveCounts or None
        Exposure and moves of the Braitenberg / light-following pair's runs, over the 15 joint
        states in one context (``[0, 0]``); None: the logs hold no such run.
    """

    model: RateModel
    intervals: np.ndarray = field(repr=False)
    counts: MoveCounts = field(repr=False)
    selection: tuple[dict, ...] = ()
    phase: H2Fit | None = None
    phase_test: Mapping[str, Any] = field(default_factory=dict)
    fallbacks: tuple[str, ...] = ()
    step_cost: np.ndarray = field(default=None, repr=False)
    cell_steps: np.ndarray = field(default=None, repr=False)
    prior_s: float = 5.0
    seen_intervals: np.ndarray | None = field(default=None, repr=False)
    seen_counts: MoveCounts | None = field(default=None, repr=False)
    pair_counts: MoveCounts | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The parameter file's ``rate_model`` block: the model, each rate's interval and counts."""
        out = self.model.to_dict()
        sp = self.model.space
        n_raw = self.counts.exposure.shape[2]
        blocks = [("moves", self.intervals, self.counts)]
        if self.seen_counts is not None:
            blocks.append(("moves_after_black", self.seen_intervals, self.seen_counts))
        for key, intervals, counts in blocks:
            for bi, b in enumerate(_SHORT):
                for row in out[key][b]:
                    e = sp.contexts.index(row["context"])
                    s, s2 = sp.state_names.index(row["from"]), sp.state_names.index(row["to"])
                    if s < n_raw and s2 < n_raw:  # a stuck copy's rates come from the phase law
                        lo, hi = intervals[bi, e, s, s2]
                        row["interval"] = [_finite_or_none(lo), _finite_or_none(hi)]
                        row["events"] = int(counts.moves[bi, e, s, s2])
                        row["exposure_s"] = float(counts.exposure[bi, e, s])
        out["step_cost"] = [[[[_finite_or_none(v) for v in cell] for cell in cc] for cc in bb]
                            for bb in self.step_cost.tolist()]
        out["cell_steps"] = self.cell_steps.astype(int).tolist()
        out["min_cell_steps"] = MIN_CELL_STEPS
        out["selection"] = list(self.selection)
        out["phase"] = None if self.phase is None else {"state": "LF OC", **self.phase.to_dict()}
        out["phase_test"] = dict(self.phase_test)
        out["fallbacks"] = list(self.fallbacks)
        out["prior_s"] = self.prior_s
        return out


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _paper_rates(params: MicroParams, b: int, dt_s: float) -> np.ndarray:
    """``(15, 15)`` rates of behaviour id ``b`` from Table IV's per-step probabilities."""
    F, C = params.floor_matrices[b - 1], params.collision_matrices[b - 1]
    R = np.zeros((_S, _S))
    for f in range(3):
        for c in range(5):
            s = f * 5 + c
            for f2 in range(3):
                if f2 != f and F[f, f2] > 0:
                    R[s, f2 * 5 + c] = -math.log1p(-min(F[f, f2], 1 - 1e-12)) / dt_s
            for c2 in range(5):
                if c2 != c and C[f, c, c2] > 0:
                    R[s, f * 5 + c2] = -math.log1p(-min(C[f, c, c2], 1 - 1e-12)) / dt_s
    return R


def _with_stuck_phase(lam: np.ndarray, fit: H2Fit) -> np.ndarray:
    """``(3, E, 18, 18)``: states 15 + f are "f OC (stuck)"; light following's entries into
    ``(f, OC)`` split into fast and stuck, exits keep their destinations at the phase's rate;
    other behaviours treat the stuck copy as OC."""
    E = lam.shape[1]
    L = np.zeros((3, E, _S + 3, _S + 3))
    L[:, :, :_S, :_S] = lam
    oc = [f * 5 + OC for f in range(3)]
    for f, s in enumerate(oc):
        L[:, :, _S + f, :_S] = lam[:, :, s, :]
    b = _LF - 1
    for e in range(E):
        for f, s in enumerate(oc):
            row = lam[b, e, s].copy()
            tot = row.sum()
            if tot > 0:
                L[b, e, s, :_S] = row * (fit.rate_fast / tot)
                L[b, e, _S + f, :_S] = row * (fit.rate_stuck / tot)
        for s in range(_S):
            if s % 5 == OC:
                continue
            for f, s2 in enumerate(oc):
                into = lam[b, e, s, s2]
                L[b, e, s, s2] = into * (1 - fit.pi_stuck)
                L[b, e, s, _S + f] = into * fit.pi_stuck
    return L


def _seen_so_far(run: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Black seen at or before every sample of its run."""
    first = np.flatnonzero(np.r_[True, run[1:] != run[:-1]])
    black = np.cumsum(f == BF)
    before = np.repeat(np.r_[0, black[first[1:] - 1]], np.diff(np.r_[first, run.size]))
    return (black - before > 0).astype(np.int64)


def _step_costs(df: Any, scenario: Any, max_gap_s: float, lag: bool = False,
                keep: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 1's mean step cost and step count per ``(b - 1, f, c, m)`` cell (with ``lag``,
    ``m`` is black seen by the sensors and the centre both: a sample whose centre is still
    behind falls in the cell of black not seen, as its "centre behind" state reads); only
    steps from samples ``keep`` (all by default)."""
    t = df["t"].to_numpy(float)
    run = df["run"].to_numpy()
    x, y = df["x"].to_numpy(float), df["y"].to_numpy(float)
    f, c = df["f"].to_numpy(np.int64), df["c"].to_numpy(np.int64)
    truth = df["f_truth"].to_numpy(np.int64) if "f_truth" in df.columns else f
    b = df["behavior"].to_numpy(np.int64) - 1
    oa = df["sigma_oa"].to_numpy(float)
    seen = _seen_so_far(run, f)  # the cell's m: black seen as the model reads the floor
    seen_true = _seen_so_far(run, truth)  # sigma_F's m: black under the centre
    if lag:
        seen = seen & seen_true
    dt = np.r_[np.diff(t), 0.0]
    ok = np.r_[run[1:] == run[:-1], False] & (dt > 0) & (dt <= max_gap_s)
    i = np.flatnonzero(ok if keep is None else ok & keep)
    mv = np.clip(np.hypot(x[i + 1] - x[i], y[i + 1] - y[i]) / (scenario.V_max_m_s * dt[i]), 0, 1)
    sF = np.where(seen_true[i + 1] == 1, np.where(truth[i + 1] == WF, 0.0, 0.5), 1.0)
    cost = (1.0 - mv * (1.0 - oa[i + 1])) * sF
    total = np.zeros((3, 3, 5, 2))
    steps = np.zeros((3, 3, 5, 2))
    key = (b[i], f[i], c[i], seen[i])
    np.add.at(total, key, cost)
    np.add.at(steps, key, 1.0)
    mean = np.where(steps >= MIN_CELL_STEPS, total / np.maximum(steps, 1), np.nan)
    return mean, steps


def fit_rates(df: Any, *, scenario: Any, prior: MicroParams, contexts: str = "auto",
              phases: str = "auto", seen: str = "none", lag: str = "centre", prior_s: float = 5.0,
              min_exposure_s: float = 60.0,
              min_stays: int = 20, allow_fallback: bool = False, max_gap_s: float = 1.0,
              rng: np.random.Generator | int | None = 0, name: str = "rates") -> RateFit:
    """Estimate the rate model from classified samples at their own resolution.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per sample, runs contiguous and in time order: ``run, t, x, y, behavior``
        (Table I id) and ``f, c, sigma_oa`` (:func:`calibrate.classify.classify`).
    scenario : Scenario
        ``V_max_m_s`` for eq. 1's movement term.
    prior : MicroParams
        Table IV's model, for the rates of a behaviour the logs cannot support (with
        ``allow_fallback``).
    contexts, phases, seen : str
        A rule of :data:`CONTEXT_RULES` / :data:`PHASE_RULES` / :data:`SEEN_RULES`, or
        ``"auto"`` to choose by held-out log-likelihood (``seen = "split"``: rates of their own
        once black was seen, shrunk towards the rates of all the logs).  ``seen`` is ``"none"``
        by default: on pymunk's logs the held-out likelihood prefers the split, but on held-out
        FSMs it predicts no better (``docs/calibration.md``, "Measured").
    lag : str
        A rule of :data:`LAG_RULES`: ``"centre"`` (the default) adds a "centre behind" copy of
        every perceptual state (:func:`centre_lag`), ``"none"`` reads black seen by the
        sensors as seen by the centre.  Logs without ``f_truth`` give no copies.
    prior_s : float
        Pseudo-exposure (s) that shrinks a context's rate towards the pooled one.
    min_exposure_s, min_stays : float, int
        The logs a behaviour's rates need, and the contacts the phase law needs.
    allow_fallback : bool
        Use Table IV's rates for a behaviour the logs cannot support (recorded) instead of
        refusing.
    """
    for what, value, allowed in (("contexts", contexts, CONTEXT_RULES),
                                 ("phases", phases, PHASE_RULES), ("seen", seen, SEEN_RULES)):
        if value != "auto" and value not in allowed:
            raise InvalidLog(f"{what} = {value!r}; allowed: auto, {', '.join(allowed)}")
    if lag not in LAG_RULES:
        raise InvalidLog(f"lag = {lag!r}; allowed: {', '.join(LAG_RULES)}")
    gen = np.random.default_rng(rng)
    t = df["t"].to_numpy(float)
    run = df["run"].to_numpy()
    behavior = df["behavior"].to_numpy(np.int64)
    f = df["f"].to_numpy(np.int64)
    c = df["c"].to_numpy(np.int64)
    s = f * 5 + c
    run_code, run_names = pd.factorize(run)
    fold_of_run = gen.integers(0, 2, len(run_names))
    fold = fold_of_run[run_code]  # (n,) the fold of every sample's run
    in_pair_run = pair_runs(run_code, behavior)
    pair = in_pair_run & alternating(run_code, behavior)
    solo = ~in_pair_run  # a behaviour's own rates: not from the runs of the pair

    def moves_of(s_: np.ndarray, e_: np.ndarray, E_: int, S_: int,
                 keep: np.ndarray | None = None) -> MoveCounts:
        return count_moves(t, run_code, behavior, s_, e_, E_, S_, max_gap_s=max_gap_s,
                           keep_runs=solo if keep is None else keep & solo)

    # 1. contexts, by held-out log-likelihood over runs
    selection, chosen = [], contexts
    rules = CONTEXT_RULES if contexts == "auto" else (contexts,)
    scores = {}
    for rule in rules:
        e = contexts_of(run_code, behavior, c, rule)
        E = 1 if rule == "none" else len(_ORIGIN)
        ll = 0.0
        for k in range(2):
            tr = moves_of(s, e, E, _S, fold != k)
            te = moves_of(s, e, E, _S, fold == k)
            ll += heldout_loglik(tr, te, prior_s)
        scores[rule] = ll
    if contexts == "auto":
        chosen = max(scores, key=scores.get)
    for rule, ll in scores.items():
        selection.append({"what": "contexts", "rule": rule, "heldout_loglik": ll,
                          "chosen": rule == chosen})
    e = contexts_of(run_code, behavior, c, chosen)
    E = 1 if chosen == "none" else len(_ORIGIN)

    # 2. rates after black was seen: their own, or the same, by held-out log-likelihood
    m = _seen_so_far(run_code, f)  # black seen as the model reads the floor (the chain's m)
    seen_scores = {}
    for rule in (SEEN_RULES if seen == "auto" else (seen,)):
        ll = 0.0
        for k in range(2):
            tr = moves_of(s, e, E, _S, fold != k)
            lam_tr = shrunk_rates(tr, prior_s)
            for mm in (0, 1):
                te = moves_of(s, e, E, _S, (fold == k) & (m == mm))
                if rule == "split":
                    tr_m = moves_of(s, e, E, _S, (fold != k) & (m == mm))
                    ll += loglik(shrunk_towards(tr_m, lam_tr, prior_s), te)
                else:
                    ll += loglik(lam_tr, te)
        seen_scores[rule] = ll
    if seen == "auto":  # the split must earn its extra rates: 2 log-likelihood units or more
        seen_chosen = "split" if seen_scores["split"] > seen_scores["none"] + 2.0 else "none"
    else:
        seen_chosen = seen
    for rule, ll in seen_scores.items():
        selection.append({"what": "after black", "rule": rule, "heldout_loglik": ll,
                          "chosen": rule == seen_chosen})

    counts = moves_of(s, e, E, _S)
    lam = shrunk_rates(counts, prior_s)
    lam_seen, seen_counts = None, None
    if seen_chosen == "split":
        seen_counts = moves_of(s, e, E, _S, m == 1)
        pooled, counts = lam, moves_of(s, e, E, _S, m == 0)
        lam = shrunk_towards(counts, pooled, prior_s)
        lam_seen = shrunk_towards(seen_counts, pooled, prior_s)
    intervals = _intervals(counts)
    seen_intervals = None if seen_counts is None else _intervals(seen_counts)

    # 3. behaviours the logs cannot support
    fallbacks = []
    for b in BEHAVIORS.ids:
        have = float(counts.exposure[b - 1].sum())
        if seen_counts is not None:
            have += float(seen_counts.exposure[b - 1].sum())
        if b == 3 and have == 0:
            for table in (lam, lam_seen):
                if table is not None:
                    table[b - 1] = 0.0  # stop moves nothing (Table IV, footnote i)
            continue
        if have < min_exposure_s and b != 3:
            what = f"rates of {_SHORT[b - 1]}: {have:.1f} s of logs under it, {min_exposure_s:g} s needed"
            if not allow_fallback:
                raise InvalidLog(f"the logs cannot support the {what} (give longer logs, or "
                                 "--fallback to take Table IV's rates)")
            for table in (lam, lam_seen):
                if table is not None:
                    table[b - 1] = _paper_rates(prior, b, prior.dt_s)[None]
            fallbacks.append(what + "; Table IV's rates used")

    # 4. the light-following contact: one law or fast-or-stuck, by held-out likelihood
    fit, test = None, {}
    if phases != "none":
        stays = sojourns(t, run_code, behavior, c, behavior_id=_LF, states=(OC,),
                         max_gap_s=max_gap_s)
        test = {"stays": stays.n, "ended": int(stays.ended.sum())}
        if stays.n >= min_stays and stays.ended.sum() >= 2:
            test = compare_phases(stays, rng=gen)
            if phases == "lf-contact" or test["h2"] > test["exp"] + 2.0:
                fit = fit_h2(stays.duration_s, stays.ended)
        elif phases == "lf-contact":
            what = (f"the fast-or-stuck law of light following's contacts: {stays.n} contacts "
                    f"({int(stays.ended.sum())} ended), {min_stays} needed")
            if not allow_fallback:
                raise InvalidLog(f"the logs cannot support {what}")
            fallbacks.append(what + "; one exponential law used")
    selection.append({"what": "phases", "rule": "lf-contact" if fit else "none",
                      "heldout_loglik_exp": test.get("exp"), "heldout_loglik_h2": test.get("h2"),
                      "chosen": True})

    names = _names15()
    obs_f, obs_c = [k // 5 for k in range(_S)], [k % 5 for k in range(_S)]
    if fit is not None:
        lam = _with_stuck_phase(lam, fit)
        if lam_seen is not None:
            lam_seen = _with_stuck_phase(lam_seen, fit)
        names += [f"{FLOORS[k]} OC (stuck)" for k in range(3)]
        obs_f += [0, 1, 2]
        obs_c += [OC] * 3
    lag_of, share = None, None
    if lag == "centre" and "f_truth" in df.columns:
        u = _centre_behind(run_code, f, df["f_truth"].to_numpy(np.int64))
        share = entry_shares(t, run_code, behavior, m, u, max_gap_s=max_gap_s, keep=solo)
        ux = moves_of(s + _S * u, e, E, 2 * _S, u)
        lam = centre_lag(lam, ux, prior_s)
        if lam_seen is not None:
            lam_seen = centre_lag(lam_seen, ux, prior_s)
        S0 = len(names)
        lag_of = [-1] * S0 + list(range(S0))
        names += [f"{n} (centre behind)" for n in names]
        obs_f += obs_f
        obs_c += obs_c
        selection.append({"what": "centre lag", "rule": "centre", "entry_share":
                          {b: float(v) for b, v in zip(_SHORT, share)}, "chosen": True})
    ctx = _ORIGIN if E > 1 else ("",)
    space = PerceptSpace(obs_f, obs_c, names, ctx, 1 if E > 1 else None, 2 if E > 1 else 0,
                         lag_of)
    cost, steps = _step_costs(df, scenario, max_gap_s, lag=lag_of is not None, keep=solo)
    pair_rates, pair_share, counted = None, 0.0, None
    if pair.any():
        one = np.zeros_like(e)  # the pair's stays have one context: its own
        counted = count_moves(t, run_code, np.ones_like(behavior), s, one, 1, _S,
                              max_gap_s=max_gap_s, keep_runs=pair)
        pair_rates = pair_rates_of(lam, counted, prior_s)
        pair_share = float(share[[_BB - 1, _LF - 1]].mean()) if share is not None else 0.0
        selection.append({"what": "pair", "rule": "BB|LF",
                          "exposure_s": float(counted.exposure[0].sum()),
                          "moves": int(counted.moves[0].sum()), "chosen": True})
    model = RateModel(space, lam, 0, None, name, lam_seen, share, pair_rates, pair_share)
    return RateFit(model, intervals, counts, tuple(selection), fit, test, tuple(fallbacks), cost,
                   steps, prior_s, seen_intervals, seen_counts, counted)


def alternating(run: np.ndarray, behavior: np.ndarray) -> np.ndarray:
    """Per sample: Braitenberg and light following alternate every sample around it (the
    pair of :data:`pfsm.ratemodel.PAIR`): the behaviours before and after it are the same one
    of the two and it is the other, within one run; the stretch's first and last samples
    count too."""
    b = np.asarray(behavior)
    n = b.size
    mid = np.zeros(n, dtype=bool)
    if n >= 3:
        same_run = (run[:-2] == run[1:-1]) & (run[1:-1] == run[2:])
        both = np.isin(b, sorted(PAIR_BEHAVIORS))
        mid[1:-1] = same_run & both[:-2] & both[1:-1] & (b[:-2] == b[2:]) & (b[1:-1] != b[:-2])
    out = mid.copy()
    out[:-1] |= mid[1:] & (run[:-1] == run[1:])
    out[1:] |= mid[:-1] & (run[1:] == run[:-1])
    return out


def pair_runs(run: np.ndarray, behavior: np.ndarray, share: float = PAIR_RUN_SHARE
               ) -> np.ndarray:
    """Per sample: its run alternates Braitenberg and light following (:func:`alternating`)
    at ``share`` of its samples or more, a run of the pair.  An FSM that alternates on a
    stretch only stays in its behaviours' rates: there the percept it hands over on usually
    changes with the handover (an obstacle at the edge of range), which the chain follows
    through the percept."""
    a = alternating(run, behavior).astype(float)
    n = np.bincount(run)
    k = np.bincount(run, weights=a)
    return (k / np.maximum(n, 1) >= share)[run]


def without_pair_runs(samples: Any) -> Any:
    """A log's samples (``run``, ``behavior`` columns) without the runs of the pair
    (:func:`pair_runs`): Table IV's quantities and speeds describe each behaviour alone."""
    run = pd.factorize(samples["run"])[0]
    pair = pair_runs(run, samples["behavior"].to_numpy(np.int64))
    return samples if not pair.any() else samples[~pair].reset_index(drop=True)


def pair_rates_of(lam: np.ndarray, counted: MoveCounts, prior_s: float) -> np.ndarray:
    """``(E, S, S)`` rates of the Braitenberg / light-following pair: the pair's logged moves
    between the 15 joint states (``counted``, one context) shrunk by ``prior_s`` seconds of
    pseudo-exposure towards the mean of the two behaviours' rates ``lam`` ``(3, E, S, S)``
    (stepping by each in turn, the model without pair rates), in every context; hidden phases
    and "centre behind" copies keep that mean."""
    mean = 0.5 * (lam[_BB - 1] + lam[_LF - 1])
    out = mean.copy()
    own = MoveCounts(counted.exposure[:1], counted.moves[:1])
    for e in range(mean.shape[0]):
        out[e, :_S, :_S] = shrunk_towards(own, mean[None, e:e + 1, :_S, :_S], prior_s)[0, 0]
    return out


def _centre_behind(run: np.ndarray, f: np.ndarray, f_truth: np.ndarray) -> np.ndarray:
    """Per sample: the ground sensors have read black in its run, the centre has not been on it."""
    return (_seen_so_far(run, f) == 1) & (_seen_so_far(run, f_truth) == 0)


def entry_shares(t: np.ndarray, run: np.ndarray, behavior: np.ndarray, m: np.ndarray,
                 u: np.ndarray, *, max_gap_s: float = 1.0,
                 prior: float = LAG_PRIOR_ENTRIES, keep: np.ndarray | None = None) -> np.ndarray:
    """``(3,)``: per behaviour, the share of first arrivals on black (``m`` 0 to 1 between two
    samples of a run) after which the centre is behind (``u``), shrunk towards the share
    pooled over behaviours by ``prior`` pseudo-arrivals; only arrivals from samples ``keep``
    (all by default)."""
    same = np.r_[run[1:] == run[:-1], False]
    dt = np.r_[np.diff(t), 0.0]
    ok = same & (dt <= max_gap_s) & (m == 0)
    i = np.flatnonzero(ok if keep is None else ok & keep)
    i = i[m[i + 1] == 1]
    n = np.bincount(behavior[i] - 1, minlength=3).astype(float)
    k = np.bincount(behavior[i] - 1, weights=u[i + 1].astype(float), minlength=3)
    pooled = k.sum() / n.sum() if n.sum() > 0 else 0.0
    return (k + prior * pooled) / (n + prior)


def centre_lag(lam: np.ndarray, behind: MoveCounts, prior_s: float) -> np.ndarray:
    """``(3, E, 2S, 2S)``: ``lam`` ``(3, E, S, S)`` with a "centre behind" copy ``S + s`` of
    every state ``s``.

    ``behind`` counts the samples whose centre is behind over the log's states ``s + 15 u``
    (``u`` = centre behind after the move).  A copy moves between copies at its own logged
    rates, shrunk towards the plain state's by ``prior_s`` seconds of pseudo-exposure (a copy
    the logs never show moves as its plain state); it leaves for a plain state (the centre
    reaches black) at the logged rate shrunk towards the rate pooled over contexts.  A copy of
    a hidden phase (a stuck contact) moves as the phase and leaves as its observable state's
    copy does.  Arrivals on a copy are not here: :attr:`pfsm.ratemodel.RateModel.lag_entry`.
    """
    n3, E, S, _ = lam.shape
    out = np.zeros((n3, E, 2 * S, 2 * S))
    out[:, :, :S, :S] = lam
    out[:, :, S:, S:] = lam
    own = MoveCounts(behind.exposure[:, :, _S:], behind.moves[:, :, _S:, _S:])
    out[:, :, S:S + _S, S:S + _S] = shrunk_towards(own, lam[:, :, :_S, :_S], prior_s)
    # the centre reaching black while the sensors' state stays is a move from a copy to its
    # own plain state, the diagonal of this block
    leave = shrunk_rates(MoveCounts(behind.exposure[:, :, _S:], behind.moves[:, :, _S:, :_S]),
                         prior_s, self_moves=True)
    out[:, :, S:S + _S, :_S] = leave
    for k in range(_S, S):  # hidden phases: leave as the observable state's copy does
        plain = int(np.flatnonzero(np.arange(_S) % 5 == OC)[k - _S])
        out[:, :, S + k, :_S] = leave[:, :, plain, :]
    return out


def _intervals(counts: MoveCounts) -> np.ndarray:
    """``(3, E, S, S, 2)``: the 95 % interval of every raw rate with exposure (NaN elsewhere)."""
    out = np.full(counts.moves.shape + (2,), np.nan)
    S = counts.moves.shape[-1]
    for idx in zip(*np.nonzero(counts.exposure[..., None] * np.ones(S) > 0)):
        b_, e_, s_, s2 = idx
        if s_ != s2:
            out[idx] = poisson_rate_interval(int(counts.moves[idx]),
                                             float(counts.exposure[b_, e_, s_]))
    return out
