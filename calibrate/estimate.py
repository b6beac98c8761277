"""Estimates of the microscopic model's quantities from classified, resampled logs.

Input: one row per grid point (step ``dt``) with ``run, k, behavior, f, c, sigma_oa, x, y,
valid`` (:func:`calibrate.resample.resample` then :func:`calibrate.classify.classify`).  A
*step* is a pair of consecutive valid grid points of one run; it is attributed to the behaviour
active at its start, because in the chain the behaviour of ``q_k`` drives the draw from ``X_k``
to ``X_{k+1}`` (``docs/microscopic-model.md``, "State and step").

Estimators (all at the 95 % level by default):

- **per-step probability** ``P^b_{X-Y}``: events ``X -> Y`` under ``b`` over steps at risk in
  ``X`` under ``b`` (binomial maximum likelihood over time at risk); exact Clopper–Pearson
  interval.  A jump the model has no arc for is counted as the model's first hop of that route
  (``NO -> OC`` as ``NO-OS``, ``OS -> WS`` as ``OS-NO``, ``OC -> OS`` as ``OC-NO``, ...) and every
  such jump is also counted in ``unmodelled``;
- **mean dwell time** (``T_OS_NO_BB``, ``T_OC_NO_LF``, ``T_WF_GF_BB``, ``T_BF_GF_BB`` and every
  other state): the exponential maximum likelihood under right censoring, ``time at risk /
  completed sojourns``; sojourns cut by the end of a run, a gap or a change of behaviour add their
  time at risk but no event.  Exact chi-square interval.  The Kaplan–Meier restricted mean of the
  same sojourns (entries observed under the behaviour) is reported beside it, with a bootstrap
  interval over runs, as a check that does not assume exponential dwell times;
- **E_dist_LF**: path length travelled on grey floor under light following per arrival on white
  (the same censored estimator with distance as the exposure);
- **encounter rates** ``r_i`` (eq. 4): events per second at risk, exact chi-square interval;
- **mean speed** per behaviour (outside collision states, where the chain's movement reward
  applies) and **mean proximity** ``sigma_oa`` while sensing: ratios of sums with a percentile
  bootstrap over runs (over blocks of ``block_s`` seconds when there are fewer than
  ``min_units`` runs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pfsm.errors import InvalidLog
from pfsm.grammar import BEHAVIORS
from pfsm.percepts import BF, COLLISIONS, FLOORS, GF, NO, OC, OS, WC, WF, WS
from pfsm.seeding import make_generator

from .stats import (
    bootstrap_ratio,
    clopper_pearson,
    kaplan_meier,
    mean_from_rate_interval,
    poisson_rate_interval,
)

__all__ = [
    "FLOOR_TRANSITIONS",
    "COLLISION_TRANSITIONS",
    "TRANSITIONS",
    "Estimate",
    "Estimates",
    "estimate",
]

FLOOR_TRANSITIONS = ("GF-BF", "BF-GF", "GF-WF", "WF-GF")
COLLISION_TRANSITIONS = ("NO-OS", "OS-OC", "OS-NO", "OC-NO", "NO-WS", "WS-WC", "WS-NO", "WC-NO")
TRANSITIONS = FLOOR_TRANSITIONS + COLLISION_TRANSITIONS

#: Observed jump -> the model's arc it is counted as (identity for the model's own arcs).
_FLOOR_ROUTE = {(GF, BF): "GF-BF", (GF, WF): "GF-WF", (BF, GF): "BF-GF", (BF, WF): "BF-GF",
                (WF, GF): "WF-GF", (WF, BF): "WF-GF"}
_COLLISION_ROUTE = {(NO, OS): "NO-OS", (NO, OC): "NO-OS", (NO, WS): "NO-WS", (NO, WC): "NO-WS",
                    (OS, OC): "OS-OC", (OS, NO): "OS-NO", (OS, WS): "OS-NO", (OS, WC): "OS-NO",
                    (OC, NO): "OC-NO", (OC, OS): "OC-NO", (OC, WS): "OC-NO", (OC, WC): "OC-NO",
                    (WS, WC): "WS-WC", (WS, NO): "WS-NO", (WS, OS): "WS-NO", (WS, OC): "WS-NO",
                    (WC, NO): "WC-NO", (WC, WS): "WC-NO", (WC, OS): "WC-NO", (WC, OC): "WC-NO"}
#: The delays of ``docs/cli.md``: name -> (behaviour, family, state).
_DELAYS = {"T_OS_NO_BB": ("BB", "c", OS), "T_OC_NO_LF": ("LF", "c", OC),
           "T_WF_GF_BB": ("BB", "f", WF), "T_BF_GF_BB": ("BB", "f", BF)}
_ENCOUNTERS = ("NO-OS", "NO-WS", "GF-BF", "GF-WF", "OS-OC", "WS-WC")
_SHORT = {i: BEHAVIORS[i].short for i in BEHAVIORS.ids}


@dataclass(frozen=True)
class Estimate:
    """One estimated quantity with its 95 % interval and what it rests on.

    ``samples`` counts the steps (or grid points) used, ``runs`` the runs they come from,
    ``events`` the transitions or completed sojourns (None where no event is counted).
    """

    value: float
    interval: tuple[float, float]
    samples: int
    runs: int
    events: int | None
    method: str

    def to_dict(self) -> dict:
        return {"value": self.value, "interval": list(self.interval), "samples": self.samples,
                "runs": self.runs, "events": self.events, "method": self.method}


@dataclass(frozen=True)
class Estimates:
    """Everything :func:`estimate` computes, keyed by behaviour short name (``BB``, ``LF``, ``SP``)."""

    speeds: dict[str, Estimate]
    delays: dict[str, Estimate]
    probabilities: dict[str, dict[str, Estimate]]
    probabilities_by_floor: dict[str, dict[str, dict[str, Estimate]]]
    rates: dict[str, dict[str, Estimate]]
    dwell: dict[str, dict[str, Estimate]]
    dwell_km: dict[str, dict[str, Estimate]]
    sigma_oa: dict[str, dict[str, Estimate]]
    unmodelled: dict[str, dict[str, int]]
    sigma_oa_pooled: Estimate | None
    initial_floor: dict[str, Estimate]
    initial_collision: dict[str, Estimate]
    steps: int
    runs: int
    dt_s: float
    seed: int | None


def _steps(grid: pd.DataFrame) -> dict[str, np.ndarray]:
    codes, _ = pd.factorize(grid["run"], sort=False)
    order = np.lexsort((grid["k"].to_numpy(), codes))  # runs in order of appearance, k ascending
    g = grid.iloc[order]
    run_codes = codes[order]
    valid = g["valid"].to_numpy(bool)
    same = np.zeros(len(g), dtype=bool)
    same[:-1] = run_codes[:-1] == run_codes[1:]
    nxt_valid = np.zeros(len(g), dtype=bool)
    nxt_valid[:-1] = valid[1:]
    step = same & valid & nxt_valid  # grid point i starts a counted step i -> i+1
    x = g["x"].to_numpy(float)
    y = g["y"].to_numpy(float)
    dist = np.zeros(len(g))
    dist[:-1] = np.hypot(np.diff(x), np.diff(y))
    f = g["f"].to_numpy(np.int64)
    c = g["c"].to_numpy(np.int64)
    f1 = np.full(len(g), -1)
    c1 = np.full(len(g), -1)
    b1 = np.full(len(g), -1)
    b = g["behavior"].to_numpy(np.int64)
    f1[:-1], c1[:-1], b1[:-1] = f[1:], c[1:], b[1:]
    return {"run": run_codes, "t": g["t"].to_numpy(float), "step": step, "valid": valid,
            "same": same, "b": b, "b1": b1, "f": f, "f1": f1, "c": c, "c1": c1, "dist": dist,
            "sigma_oa": g["sigma_oa"].to_numpy(float)}


def _units(s: dict[str, np.ndarray], block_s: float, min_units: int) -> np.ndarray:
    """Resampling unit of every grid point: its run, or a block of a run if runs are few."""
    n_runs = int(s["run"].max()) + 1 if s["run"].size else 0
    if n_runs >= min_units:
        return s["run"]
    # Few runs: blocks short enough to give about 20 units, but not shorter than 1 s, so that
    # the correlation between neighbouring steps stays mostly within a block.
    total = float(sum(np.ptp(s["t"][s["run"] == r]) for r in range(n_runs)))
    block_s = float(np.clip(total / 20.0, 1.0, block_s))
    block = np.floor((s["t"] - s["t"].min()) / block_s).astype(np.int64)
    codes, _ = pd.factorize(pd.Series(list(zip(s["run"], block))), sort=False)
    return codes


def _n_runs(s: dict[str, np.ndarray], mask: np.ndarray) -> int:
    return int(np.unique(s["run"][mask]).size)


def _probability(events_mask: np.ndarray, risk_mask: np.ndarray, s, label: str) -> Estimate:
    n = int(risk_mask.sum())
    d = int((events_mask & risk_mask).sum())
    p = d / n if n else math.nan
    return Estimate(p, clopper_pearson(d, n), n, _n_runs(s, risk_mask), d,
                    f"{label}: events / steps at risk (binomial MLE), Clopper-Pearson")


def _sojourns(s, family: str, state: int, beh: int, dt: float) -> tuple[np.ndarray, np.ndarray,
                                                                        np.ndarray]:
    """Sojourns in ``state`` under ``beh`` whose entry was seen: durations, completed, runs."""
    st = s[family]
    st1 = s[family + "1"]
    inside = (st == state) & (s["b"] == beh) & s["valid"]
    n = inside.size
    if not inside.any():
        return np.zeros(0), np.zeros(0, bool), np.zeros(0, np.int64)
    prev_inside = np.zeros(n, bool)
    prev_inside[1:] = inside[:-1] & s["same"][:-1]
    starts = np.flatnonzero(inside & ~prev_inside)
    nxt_inside = np.zeros(n, bool)
    nxt_inside[:-1] = inside[1:] & s["same"][:-1]
    ends = np.flatnonzero(inside & ~nxt_inside)
    durations, completed, runs = [], [], []
    for a, e in zip(starts, ends):
        # Entry observed: a valid previous point of the same run in another state.
        if a == 0 or not (s["same"][a - 1] and s["valid"][a - 1] and st[a - 1] != state):
            continue
        length = e - a + 1
        if s["step"][e] and st1[e] != state:
            durations.append(length * dt)
            completed.append(True)
        elif s["step"][e]:  # behaviour changed while still in the state: censored
            durations.append(length * dt)
            completed.append(False)
        else:  # end of run or a gap: the last point has no observed step
            durations.append((length - 1) * dt)
            completed.append(False)
        runs.append(s["run"][a])
    return np.asarray(durations), np.asarray(completed, bool), np.asarray(runs, np.int64)


def _km_estimate(durations, completed, runs, rng, replicates, label) -> Estimate:
    km = kaplan_meier(durations, completed)
    uniq = np.unique(runs)
    lo = hi = math.nan
    if uniq.size >= 2 and km.completed:
        means = []
        groups = [np.flatnonzero(runs == r) for r in uniq]
        for _ in range(replicates):
            pick = rng.integers(0, uniq.size, uniq.size)
            idx = np.concatenate([groups[i] for i in pick])
            means.append(kaplan_meier(durations[idx], completed[idx]).mean)
        means = np.asarray(means)
        means = means[np.isfinite(means)]
        lo, hi = float(np.quantile(means, 0.025)), float(np.quantile(means, 0.975))
    note = " (restricted: the longest sojourn is censored, a lower bound)" if km.restricted else ""
    return Estimate(km.mean if km.completed else math.nan, (lo, hi), int(durations.size),
                    int(uniq.size), km.completed,
                    f"{label}: Kaplan-Meier restricted mean of sojourns with observed entry, "
                    f"bootstrap over runs{note}")


def estimate(grid: pd.DataFrame, dt_s: float = 0.1, *, rng: np.random.Generator | int | None = None,
             replicates: int = 1000, block_s: float = 10.0, min_units: int = 5,
             level: float = 0.95, first_black: bool = False) -> Estimates:
    """Estimate every calibrated quantity from a classified grid (see the module docstring).

    Parameters
    ----------
    grid : pandas.DataFrame
        One row per grid point: ``run, k, t, x, y, behavior, f, c, sigma_oa, valid``.
    dt_s : float
        The grid step (the microscopic step).
    rng : numpy.random.Generator | int | None
        Seeds the bootstrap; the seed is recorded in the result when given as an int.
    replicates : int
        Bootstrap replicates.
    block_s, min_units : float, int
        With fewer than ``min_units`` runs the bootstrap resamples blocks of ``block_s`` seconds.
    first_black : bool
        Estimate ``GF-BF`` on the steps before black was first seen in the run only (``m = 0``
        in the chain's state).  The first arrival on black is the one transition that changes
        the chain's cost (it sets ``m`` and ``sigma_F``); the pooled estimate also counts the
        returns after it, whose rate can differ (a robot leaving a patch heads away from it).
    """
    if level != 0.95:
        raise InvalidLog("only 95 % intervals are implemented")
    rng, seed = make_generator(rng)
    s = _steps(grid)
    if not s["step"].any():
        raise InvalidLog("no step of the microscopic grid is usable (every run is shorter than "
                         f"{dt_s:g} s or broken by gaps)")
    units = _units(s, block_s, min_units)
    # m: black seen at or before this grid point, within its run (the chain's m).
    seen = pd.Series((s["f"] == BF).astype(np.int8)).groupby(s["run"]).cummax().to_numpy(bool)
    n_units = int(units.max()) + 1
    step = s["step"]
    behaviours = [b for b in BEHAVIORS.ids if (step & (s["b"] == b)).any()]

    speeds: dict[str, Estimate] = {}
    probabilities: dict[str, dict[str, Estimate]] = {}
    by_floor: dict[str, dict[str, dict[str, Estimate]]] = {}
    rates: dict[str, dict[str, Estimate]] = {}
    dwell: dict[str, dict[str, Estimate]] = {}
    dwell_km: dict[str, dict[str, Estimate]] = {}
    sigma_oa: dict[str, dict[str, Estimate]] = {}
    unmodelled: dict[str, dict[str, int]] = {}

    floor_label = np.full(len(step), "", dtype=object)
    coll_label = np.full(len(step), "", dtype=object)
    for (a, z), lab in _FLOOR_ROUTE.items():
        floor_label[(s["f"] == a) & (s["f1"] == z)] = lab
    for (a, z), lab in _COLLISION_ROUTE.items():
        coll_label[(s["c"] == a) & (s["c1"] == z)] = lab

    for b in behaviours:
        name = _SHORT[b]
        under = step & (s["b"] == b)
        # Mean speed outside collisions: the chain's movement reward v^b / V_max applies there.
        moving = under & ~np.isin(s["c"], (OC, WC))
        num = np.bincount(units[moving], weights=s["dist"][moving], minlength=n_units)
        den = np.bincount(units[moving], minlength=n_units) * dt_s
        v = float(num.sum() / den.sum()) if den.sum() else math.nan
        speeds[name] = Estimate(v, bootstrap_ratio(num, den, rng=rng, replicates=replicates),
                                int(moving.sum()), _n_runs(s, moving), None,
                                "distance / time outside collision states, bootstrap over "
                                + ("runs" if n_units == int(s["run"].max()) + 1 else
                                   "blocks of runs"))

        probs: dict[str, Estimate] = {}
        for lab in TRANSITIONS:
            src = lab.split("-")[0]
            fam = "f" if lab in FLOOR_TRANSITIONS else "c"
            code = (FLOORS if fam == "f" else COLLISIONS).index(src)
            risk = under & (s[fam] == code)
            note = lab
            if first_black and lab == "GF-BF":
                risk = risk & ~seen
                note = "GF-BF before black was first seen (m = 0)"
            if not risk.any():
                continue
            labels = floor_label if fam == "f" else coll_label
            probs[lab] = _probability(labels == lab, risk, s, note)
        probabilities[name] = probs

        per_floor: dict[str, dict[str, Estimate]] = {}
        for fcode, fname in enumerate(FLOORS):
            d: dict[str, Estimate] = {}
            for lab in COLLISION_TRANSITIONS:
                code = COLLISIONS.index(lab.split("-")[0])
                risk = under & (s["f"] == fcode) & (s["c"] == code)
                if risk.any():
                    d[lab] = _probability(coll_label == lab, risk, s, f"{lab} on {fname}")
            if d:
                per_floor[fname] = d
        by_floor[name] = per_floor

        r: dict[str, Estimate] = {}
        for lab in _ENCOUNTERS:
            fam = "f" if lab in FLOOR_TRANSITIONS else "c"
            code = (FLOORS if fam == "f" else COLLISIONS).index(lab.split("-")[0])
            risk = under & (s[fam] == code)
            if not risk.any():
                continue
            labels = floor_label if fam == "f" else coll_label
            events = int((risk & (labels == lab)).sum())
            exposure = float(risk.sum() * dt_s)
            r[lab] = Estimate(events / exposure, poisson_rate_interval(events, exposure),
                              int(risk.sum()), _n_runs(s, risk), events,
                              f"{lab}: events per second at risk, exact chi-square interval")
        rates[name] = r

        dw: dict[str, Estimate] = {}
        km: dict[str, Estimate] = {}
        for fam, names in (("f", FLOORS), ("c", COLLISIONS)):
            for code, sname in enumerate(names):
                risk = under & (s[fam] == code)
                if not risk.any():
                    continue
                events = int((risk & (s[fam + "1"] != code)).sum())
                exposure = float(risk.sum() * dt_s)
                value = exposure / events if events else math.inf
                dw[sname] = Estimate(
                    value, mean_from_rate_interval(poisson_rate_interval(events, exposure)),
                    int(risk.sum()), _n_runs(s, risk), events,
                    f"mean time in {sname}: time at risk / completed sojourns (exponential MLE, "
                    "right-censored), exact chi-square interval")
                durations, completed, runs = _sojourns(s, fam, code, b, dt_s)
                if durations.size:
                    km[sname] = _km_estimate(durations, completed, runs, rng,
                                             min(replicates, 300), f"mean time in {sname}")
        dwell[name] = dw
        dwell_km[name] = km

        so: dict[str, Estimate] = {}
        for key, states in (("OS", (OS,)), ("WS", (WS,)), ("sensing", (OS, WS))):
            pts = s["valid"] & (s["b"] == b) & np.isin(s["c"], states)
            if not pts.any():
                continue
            num = np.bincount(units[pts], weights=s["sigma_oa"][pts], minlength=n_units)
            den = np.bincount(units[pts], minlength=n_units).astype(float)
            so[key] = Estimate(float(num.sum() / den.sum()),
                               bootstrap_ratio(num, den, rng=rng, replicates=replicates),
                               int(pts.sum()), _n_runs(s, pts), None,
                               f"mean proximity sigma_oa in {key}, bootstrap")
        sigma_oa[name] = so

        um: dict[str, int] = {}
        for fam, names, route in (("f", FLOORS, _FLOOR_ROUTE), ("c", COLLISIONS, _COLLISION_ROUTE)):
            for (a, z), lab in route.items():
                if lab == f"{names[a]}-{names[z]}":
                    continue
                count = int((under & (s[fam] == a) & (s[fam + "1"] == z)).sum())
                if count:
                    um[f"{names[a]}-{names[z]}"] = count
        unmodelled[name] = um

    # Proximity while sensing over every behaviour: the chain has one sigma_oa for OS and WS.
    pts = s["valid"] & np.isin(s["c"], (OS, WS))
    pooled = None
    if pts.any():
        num = np.bincount(units[pts], weights=s["sigma_oa"][pts], minlength=n_units)
        den = np.bincount(units[pts], minlength=n_units).astype(float)
        pooled = Estimate(float(num.sum() / den.sum()),
                          bootstrap_ratio(num, den, rng=rng, replicates=replicates),
                          int(pts.sum()), _n_runs(s, pts), None,
                          "mean proximity sigma_oa in OS and WS, all behaviours, bootstrap")

    # Where runs start: the floor and collision state of each run's first valid grid point.
    # (Meaningful for randomly placed starts, as in the simulator; a real campaign with a fixed
    # start pose gives that pose's state.)
    first = np.flatnonzero(s["valid"] & np.concatenate(([True], s["run"][1:] != s["run"][:-1])))
    n_first = int(first.size)
    initial_floor = {}
    initial_collision = {}
    for fam, names, out in (("f", FLOORS, initial_floor), ("c", COLLISIONS, initial_collision)):
        counts = np.bincount(s[fam][first], minlength=len(names))
        for code, sname in enumerate(names):
            k = int(counts[code])
            out[sname] = Estimate(k / n_first if n_first else math.nan,
                                  clopper_pearson(k, n_first), n_first, n_first, k,
                                  f"share of runs starting in {sname}, Clopper-Pearson")

    delays: dict[str, Estimate] = {}
    for key, (bname, fam, code) in _DELAYS.items():
        names = FLOORS if fam == "f" else COLLISIONS
        est = dwell.get(bname, {}).get(names[code])
        if est is not None:
            delays[key] = est
    lf = BEHAVIORS.by_short("LF").id
    on_grey = step & (s["b"] == lf) & (s["f"] == GF)
    if on_grey.any():
        events = int((on_grey & (floor_label == "GF-WF")).sum())
        exposure = float(s["dist"][on_grey].sum())
        delays["E_dist_LF"] = Estimate(
            exposure / events if events else math.inf,
            mean_from_rate_interval(poisson_rate_interval(events, exposure)),
            int(on_grey.sum()), _n_runs(s, on_grey), events,
            "path length on grey floor under LF / arrivals on white (censored exponential MLE "
            "in distance), exact chi-square interval")

    return Estimates(speeds=speeds, delays=delays, probabilities=probabilities,
                     probabilities_by_floor=by_floor, rates=rates, dwell=dwell, dwell_km=dwell_km,
                     sigma_oa=sigma_oa, unmodelled=unmodelled, sigma_oa_pooled=pooled,
                     initial_floor=initial_floor, initial_collision=initial_collision, steps=int(step.sum()),
                     runs=int(s["run"].max()) + 1, dt_s=dt_s,
                     seed=int(seed) if seed is not None else None)
