"""Sojourns in a state and the two-phase (fast or stuck) law of their durations.

A light-following contact with an obstacle either slides off within a second or two or never
ends (the light is behind the obstacle).  One exponential law cannot hold both: fitted to
such stays it makes every contact last a while, and every light-following run a little slow.
The hyperexponential law ``H2`` — stuck with probability ``pi`` (exit rate ``rate_stuck``), fast
otherwise (``rate_fast``) — holds both; :func:`compare_phases` says, on held-out runs, whether
the logs call for it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

__all__ = ["Sojourns", "sojourns", "H2Fit", "fit_h2", "exp_loglik", "h2_loglik", "compare_phases"]


@dataclass(frozen=True)
class Sojourns:
    """Stays in a set of collision states under one behaviour.

    ``duration_s`` and ``ended`` are ``(n,)``: a stay entered under the behaviour, ended by a
    move out of the set under it (``ended``) or cut (censored) by a change of behaviour, a gap
    or the end of the run; ``run`` names the run of each stay.
    """

    duration_s: np.ndarray
    ended: np.ndarray
    run: np.ndarray

    @property
    def n(self) -> int:
        return int(self.duration_s.size)


def sojourns(t: np.ndarray, run: np.ndarray, behavior: np.ndarray, c: np.ndarray, *,
             behavior_id: int, states: Iterable[int], max_gap_s: float = 1.0) -> Sojourns:
    """The stays in collision ``states`` entered and held under ``behavior_id`` (arrays are
    one row per sample, runs contiguous and in time order)."""
    inside = np.isin(c, list(states)) & (behavior == behavior_id)
    n = t.size
    stays: list[tuple[float, bool, object]] = []
    start = -1
    for i in range(n):
        new_run = i == 0 or run[i] != run[i - 1] or t[i] - t[i - 1] > max_gap_s
        if new_run and start >= 0:  # cut by the end of the run or a gap
            stays.append((t[i - 1] - t[start], False, run[start]))
            start = -1
        if start >= 0 and not inside[i]:  # ended under the behaviour, or cut by a switch
            stays.append((t[i] - t[start], bool(behavior[i] == behavior_id), run[start]))
            start = -1
        if start < 0 and inside[i] and not new_run and not inside[i - 1] \
                and behavior[i - 1] == behavior_id:
            start = i  # the behaviour drove into the stay itself
    if start >= 0:
        stays.append((t[n - 1] - t[start], False, run[start]))
    d = np.array([x[0] for x in stays], dtype=float)
    e = [x[1] for x in stays]
    r = [x[2] for x in stays]
    d = np.asarray(d, dtype=float)
    keep = d > 0
    return Sojourns(d[keep], np.asarray(e, dtype=bool)[keep], np.asarray(r, dtype=object)[keep])


@dataclass(frozen=True)
class H2Fit:
    """A stay is stuck with probability ``pi_stuck`` (exit rate ``rate_stuck``, per second),
    fast otherwise (``rate_fast``)."""

    pi_stuck: float
    rate_fast: float
    rate_stuck: float

    def to_dict(self) -> dict[str, float]:
        return {"pi_stuck": self.pi_stuck, "rate_fast": self.rate_fast,
                "rate_stuck": self.rate_stuck}


def exp_loglik(rate: float, d: np.ndarray, ended: np.ndarray) -> float:
    """Log-likelihood of censored stays under one exponential law."""
    rate = max(rate, 1e-12)
    return float(np.sum(np.where(ended, np.log(rate), 0.0) - rate * d))


def h2_loglik(fit: H2Fit, d: np.ndarray, ended: np.ndarray) -> float:
    """Log-likelihood of censored stays under the two-phase law."""
    pi, mf, ms = fit.pi_stuck, fit.rate_fast, fit.rate_stuck
    surv = (1 - pi) * np.exp(-mf * d) + pi * np.exp(-ms * d)
    dens = (1 - pi) * mf * np.exp(-mf * d) + pi * ms * np.exp(-ms * d)
    return float(np.sum(np.log(np.where(ended, dens, surv) + 1e-300)))


def fit_h2(d: np.ndarray, ended: np.ndarray) -> H2Fit:
    """Maximum-likelihood two-phase law of censored stays (``rate_fast >= rate_stuck``)."""
    d = np.asarray(d, dtype=float)
    ended = np.asarray(ended, dtype=bool)
    mean = max(float(d.mean()), 1e-6)

    def nll(th: np.ndarray) -> float:
        fit = H2Fit(1 / (1 + np.exp(-th[0])), float(np.exp(th[1])), float(np.exp(th[2])))
        return -h2_loglik(fit, d, ended)

    best = None
    for p0 in (-2.0, -0.5):
        for slow in (0.01, 0.2):
            r = minimize(nll, [p0, np.log(2 / mean), np.log(slow / mean)], method="Nelder-Mead",
                         options={"maxiter": 4000, "xatol": 1e-7, "fatol": 1e-9})
            if best is None or r.fun < best.fun:
                best = r
    th = best.x
    pi, a, b = 1 / (1 + np.exp(-th[0])), float(np.exp(th[1])), float(np.exp(th[2]))
    if a < b:  # name the phases so that "fast" is the faster one
        pi, a, b = 1 - pi, b, a
    return H2Fit(float(pi), a, b)


def compare_phases(stays: Sojourns, *, folds: int = 2, rng: np.random.Generator | None = None
                   ) -> dict[str, float]:
    """Held-out log-likelihood of the stays under one exponential and under ``H2``.

    Runs are split into ``folds`` groups; each group is scored by the laws fitted on the
    others.  Returns ``{"exp": ..., "h2": ..., "stays": n, "ended": k}``.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    runs = np.array(sorted(set(stays.run.tolist()), key=str), dtype=object)
    group = dict(zip(runs.tolist(), rng.integers(0, folds, runs.size).tolist()))
    g = np.array([group[r] for r in stays.run.tolist()])
    out = {"exp": 0.0, "h2": 0.0, "stays": stays.n, "ended": int(stays.ended.sum())}
    d, e = stays.duration_s, stays.ended
    for k in range(folds):
        tr, te = g != k, g == k
        if not tr.any() or not te.any() or not e[tr].any():
            continue
        out["exp"] += exp_loglik(e[tr].sum() / d[tr].sum(), d[te], e[te])
        out["h2"] += h2_loglik(fit_h2(d[tr], e[tr]), d[te], e[te])
    return out
