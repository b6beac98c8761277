"""Interval estimators used by the calibration (exact where one exists, bootstrap otherwise).

- a per-step probability ``p = events / steps at risk`` (the binomial / geometric maximum
  likelihood): exact Clopper–Pearson interval;
- a rate ``events / exposure`` (time or distance at risk; the exponential maximum likelihood
  under right censoring): exact chi-square (Garwood) interval, whose inverse is the interval of
  the mean ``exposure / events``;
- a ratio of sums (mean speed, mean proximity): percentile bootstrap over resampling units
  (runs, or blocks of runs when there are too few runs);
- the Kaplan–Meier restricted mean of right-censored durations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = [
    "clopper_pearson",
    "poisson_rate_interval",
    "mean_from_rate_interval",
    "bootstrap_ratio",
    "KaplanMeier",
    "kaplan_meier",
]


def clopper_pearson(events: int, trials: int, level: float = 0.95) -> tuple[float, float]:
    """Exact binomial interval for ``events`` successes in ``trials`` (``(nan, nan)`` if none)."""
    if trials <= 0:
        return (math.nan, math.nan)
    a = 1.0 - level
    lo = 0.0 if events == 0 else float(stats.beta.ppf(a / 2, events, trials - events + 1))
    hi = 1.0 if events == trials else float(stats.beta.ppf(1 - a / 2, events + 1, trials - events))
    return (lo, hi)


def poisson_rate_interval(events: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact interval of a rate with ``events`` over ``exposure`` (time-censored exponential).

    ``[chi2(a/2; 2d) / 2E, chi2(1 - a/2; 2d + 2) / 2E]``: the interval for the rate of an
    exponential observed for total time ``E`` (Garwood's Poisson interval).
    """
    if exposure <= 0:
        return (math.nan, math.nan)
    a = 1.0 - level
    lo = 0.0 if events == 0 else float(stats.chi2.ppf(a / 2, 2 * events)) / (2 * exposure)
    hi = float(stats.chi2.ppf(1 - a / 2, 2 * events + 2)) / (2 * exposure)
    return (lo, hi)


def mean_from_rate_interval(rate_interval: tuple[float, float]) -> tuple[float, float]:
    """Interval of the mean ``1 / rate`` (infinite upper end when the rate may be 0)."""
    lo, hi = rate_interval
    if math.isnan(lo):
        return (math.nan, math.nan)
    return (1.0 / hi if hi > 0 else math.inf, 1.0 / lo if lo > 0 else math.inf)


def bootstrap_ratio(numerator: np.ndarray, denominator: np.ndarray, *, rng: np.random.Generator,
                    replicates: int = 1000, level: float = 0.95) -> tuple[float, float]:
    """Percentile bootstrap interval of ``sum(numerator) / sum(denominator)`` over units.

    Parameters
    ----------
    numerator, denominator : numpy.ndarray, shape (U,)
        Per-unit sums (a unit is a run or a block); units are resampled with replacement.
    """
    num = np.asarray(numerator, float)
    den = np.asarray(denominator, float)
    u = num.size
    if u == 0 or den.sum() <= 0:
        return (math.nan, math.nan)
    if u == 1:  # one unit: no spread to resample (the caller splits runs into blocks)
        return (math.nan, math.nan)
    weights = rng.multinomial(u, np.full(u, 1.0 / u), size=replicates).astype(float)
    dens = weights @ den
    with np.errstate(invalid="ignore", divide="ignore"):
        ratios = (weights @ num) / dens
    ratios = ratios[np.isfinite(ratios)]
    a = 1.0 - level
    return (float(np.quantile(ratios, a / 2)), float(np.quantile(ratios, 1 - a / 2)))


@dataclass(frozen=True)
class KaplanMeier:
    """Kaplan–Meier estimate of a duration distribution under right censoring.

    ``mean`` is the restricted mean (area under the survival curve up to the longest observed
    duration); it equals the true mean when the longest observation is a completed one
    (``restricted`` False), and is a lower bound otherwise.
    """

    mean: float
    restricted: bool
    completed: int
    censored: int


def kaplan_meier(durations: np.ndarray, completed: np.ndarray) -> KaplanMeier:
    """Kaplan–Meier restricted mean of ``durations`` (shape (n,)); ``completed`` marks events."""
    d = np.asarray(durations, float)
    e = np.asarray(completed, bool)
    if d.size == 0:
        return KaplanMeier(math.nan, False, 0, 0)
    times = np.unique(d)
    # At each distinct time: events there, and the number still at risk just before it.
    idx = np.searchsorted(times, d)
    deaths = np.bincount(idx, weights=e.astype(float), minlength=times.size)
    leaving = np.bincount(idx, minlength=times.size).astype(float)
    at_risk = d.size - np.concatenate(([0.0], np.cumsum(leaving)[:-1]))
    surv = np.cumprod(1.0 - deaths / at_risk)
    # Area under the step function S(t) from 0 to the last time.
    widths = np.diff(np.concatenate(([0.0], times)))
    prev = np.concatenate(([1.0], surv[:-1]))
    mean = float(np.sum(prev * widths))
    last_completed = bool(e[d == times[-1]].any())
    return KaplanMeier(mean=mean, restricted=not last_completed, completed=int(e.sum()),
                       censored=int((~e).sum()))
