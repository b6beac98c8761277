"""Statistical checking of requirements on pymunk episodes: estimates, intervals, SPRT.

A pymunk episode carries the chain's labels on every pose (``done``, ``black_seen``,
``collision``: :func:`pfsm.sim.episode.episode_labels`), so a requirement of
:mod:`pfsm.requirements` reads on an episode as it reads on a path of the chain.  Time is the
common ground: the chain's path is ``start, X_0, X_1, ...`` with ``X_j`` at ``j dt`` seconds
(``dt``: the microscopic step, 0.1 s), so a step bound ``k`` covers the start state and every
pose at times ``t <= (k - 1) dt`` (``F<=1201``: 120 s); ``X phi`` reads the first pose.  The
start state carries no label (``init`` only), as in the chain.  ``R{"cost"} [ C<=k ]`` sums the
cost of the chain's first ``k - 1`` states, ``(k - 1) dt`` seconds; on an episode it is eq. 1's
summand over the control steps of those seconds times ``dT / dt`` (a step of ``dt`` is worth
``dt / dT`` control steps).

Per property and set of episodes (:func:`estimate_property`):

- ``P`` bounds: the fraction of episodes on which the path formula holds, its exact
  Clopper-Pearson interval (:func:`clopper_pearson`) and Wald's sequential probability ratio
  test (:func:`sprt`) of the bound with an indifference region ``delta`` and error bounds
  ``alpha`` (declaring the bound broken when the probability is at least ``delta`` on the
  right side of it) and ``beta`` (declaring it met when it is at least ``delta`` on the wrong
  side), reading the episodes in order;
- ``R`` bounds: the mean over episodes with a Student-t interval; the verdict compares the
  interval with the bound.

Unbounded path formulas are refused: an episode ends at its horizon.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import InvalidProperty
from pfsm.requirements import (
    START_LABEL,
    And,
    Const,
    Cumulative,
    Globally,
    Label,
    Next,
    Not,
    Or,
    Requirement,
    Until,
)

__all__ = [
    "DEFAULT_ALPHA",
    "DEFAULT_BETA",
    "DEFAULT_DELTA",
    "DEFAULT_LEVEL",
    "VERDICTS",
    "SprtResult",
    "PropertyEstimate",
    "clopper_pearson",
    "sprt",
    "horizon_seconds",
    "check_bounded",
    "path_holds",
    "reward_value",
    "estimate_property",
    "interval_verdict",
    "mean_interval",
]

DEFAULT_ALPHA = 0.05  #: SPRT: probability of declaring a bound broken that holds by delta
DEFAULT_BETA = 0.05  #: SPRT: probability of declaring a bound met that is broken by delta
DEFAULT_DELTA = 0.01  #: SPRT: half-width of the indifference region around the bound
DEFAULT_LEVEL = 0.95  #: confidence of the intervals
VERDICTS = ("holds", "fails", "undecided")
_EPS_S = 1e-9  # times within a nanosecond of the window's end belong to it


# --------------------------------------------------------------------------- statistics


def clopper_pearson(successes: int, trials: int, level: float = DEFAULT_LEVEL
                    ) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial proportion.

    ``[B(a/2; k, n - k + 1), B(1 - a/2; k + 1, n - k)]`` with ``B`` the beta quantile,
    ``a = 1 - level``; 0 and 1 at the ends.
    """
    from scipy.stats import beta

    k, n = int(successes), int(trials)
    if n < 1 or not 0 <= k <= n:
        raise InvalidProperty(f"{k} successes in {n} trials; allowed: 0 <= successes <= trials, trials >= 1")
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


@dataclass(frozen=True)
class SprtResult:
    """Wald's sequential test of one probability bound over ordered outcomes.

    Attributes
    ----------
    verdict : ``"holds"``, ``"fails"`` or ``"undecided"`` (no boundary crossed).
    decided_after : outcomes read when a boundary was crossed (all of them if undecided).
    llr : the log-likelihood ratio (for "fails" against "holds") at that point.
    alpha, beta, delta : the test's settings; ``p_holds``, ``p_fails`` the two hypotheses.
    """

    verdict: str
    decided_after: int
    llr: float
    alpha: float
    beta: float
    delta: float
    p_holds: float
    p_fails: float


def _check_rates(alpha: float, beta: float, delta: float) -> None:
    for name, v in (("alpha", alpha), ("beta", beta)):
        if not (isinstance(v, (int, float)) and 0 < v < 0.5):
            raise InvalidProperty(f"{name} = {v!r}; allowed: a probability in (0, 0.5)")
    if not (isinstance(delta, (int, float)) and 0 < delta < 0.5):
        raise InvalidProperty(f"delta = {delta!r}; allowed: a number in (0, 0.5)")


def sprt(outcomes: Sequence[bool], op: str, threshold: float, *, alpha: float = DEFAULT_ALPHA,
         beta: float = DEFAULT_BETA, delta: float = DEFAULT_DELTA) -> SprtResult:
    """Wald's SPRT of ``P op threshold`` from Bernoulli ``outcomes`` read in order.

    For ``>=`` (and ``>``) the hypothesis "holds" is ``p >= threshold + delta`` and "fails" is
    ``p <= threshold - delta``; for ``<=`` (and ``<``) the other way round.  Each outcome adds
    ``x log(p_f / p_h) + (1 - x) log((1 - p_f) / (1 - p_h))`` to the log-likelihood ratio; the
    test declares "fails" at ``log((1 - beta) / alpha)`` and "holds" at ``log(beta / (1 - alpha))``,
    so a probability ``delta`` inside "holds" is declared failing with probability at most about
    ``alpha``, one ``delta`` inside "fails" declared holding with at most about ``beta``.
    Hypotheses outside (0, 1) are clipped to ``[1e-9, 1 - 1e-9]``.
    """
    _check_rates(alpha, beta, delta)
    clip = (1e-9, 1.0 - 1e-9)
    if op in (">=", ">"):
        p_h, p_f = threshold + delta, threshold - delta
    elif op in ("<=", "<"):
        p_h, p_f = threshold - delta, threshold + delta
    else:
        raise InvalidProperty(f"an SPRT needs a bound (>=, >, <=, <), not {op!r}")
    p_h, p_f = float(np.clip(p_h, *clip)), float(np.clip(p_f, *clip))
    up, down = math.log((1 - beta) / alpha), math.log(beta / (1 - alpha))
    win, lose = math.log(p_f / p_h), math.log((1 - p_f) / (1 - p_h))
    llr = 0.0
    for i, x in enumerate(outcomes, 1):
        llr += win if x else lose
        if llr >= up:
            return SprtResult("fails", i, llr, alpha, beta, delta, p_h, p_f)
        if llr <= down:
            return SprtResult("holds", i, llr, alpha, beta, delta, p_h, p_f)
    return SprtResult("undecided", len(outcomes), llr, alpha, beta, delta, p_h, p_f)


# --------------------------------------------------------------------------- episodes


def horizon_seconds(req: Requirement, dt_s: float) -> float:
    """The last time (s) a requirement reads: ``(k - 1) dt`` for a step bound ``k``."""
    k = req.bound
    if k is None:
        raise InvalidProperty(
            f"property {req.text!r} is unbounded; an episode ends at its horizon, so pymunk "
            "checks bounded ones only (allowed: F<=k, G<=k, U<=k, X, C<=k)")
    return max(0, k - 1) * float(dt_s)


def check_bounded(req: Requirement, episode_s: float, dt_s: float) -> None:
    """Refuse an unbounded requirement, or one whose bound reaches past the episodes' end."""
    need = horizon_seconds(req, dt_s)
    if need > episode_s + 1e-6:
        raise InvalidProperty(
            f"property {req.text!r} reads {need:g} s ({req.bound} steps of {dt_s:g} s) but the "
            f"episodes last {episode_s:g} s; allowed: step bounds up to "
            f"{int(math.floor(episode_s / dt_s + 1e-9)) + 1}")


def _window(t_s: np.ndarray, bound: int, dt_s: float) -> int:
    """Poses a bound of ``bound`` steps covers (the start state aside)."""
    if bound < 1:
        return 0
    return int(np.searchsorted(t_s, (bound - 1) * dt_s + _EPS_S, side="right"))


def _sat(f, labels, m: int) -> np.ndarray:
    """``(m + 1,)``: ``f`` on the start state (entry 0) and the first ``m`` poses."""
    if isinstance(f, Label):
        if f.name == START_LABEL:
            out = np.zeros(m + 1, dtype=bool)
            out[0] = True
            return out
        return np.concatenate([[False], np.asarray(labels.label(f.name), bool)[:m]])
    if isinstance(f, Const):
        return np.full(m + 1, f.value)
    if isinstance(f, Not):
        return ~_sat(f.arg, labels, m)
    if isinstance(f, And):
        return _sat(f.left, labels, m) & _sat(f.right, labels, m)
    if isinstance(f, Or):
        return _sat(f.left, labels, m) | _sat(f.right, labels, m)
    raise InvalidProperty(f"{f!r} is not a state formula")


def path_holds(req: Requirement, labels, dt_s: float) -> bool:
    """Whether the bounded path formula of a ``P`` requirement holds on one episode.

    ``labels`` is an :class:`pfsm.sim.episode.EpisodeLabels` (``t_s`` and ``label(name)``).
    """
    path = req.path
    if isinstance(path, Next):
        return bool(_sat(path.arg, labels, 1)[1])
    horizon_seconds(req, dt_s)  # refuses unbounded formulas
    m = _window(np.asarray(labels.t_s), int(path.bound), dt_s)
    if isinstance(path, Globally):
        return bool(_sat(path.arg, labels, m).all())
    if isinstance(path, Until):
        right = _sat(path.right, labels, m)
        hits = np.flatnonzero(right)
        if not hits.size:
            return False
        return bool(_sat(path.left, labels, m)[: hits[0]].all())
    raise InvalidProperty(f"property {req.text!r} is not a probability requirement")


def reward_value(req: Requirement, labels, dt_s: float) -> float:
    """``R{"cost"} [ C<=k ]`` on one episode, in the chain's unit (steps of ``dt_s``)."""
    if not isinstance(req.path, Cumulative):
        raise InvalidProperty(f"property {req.text!r} is not a reward requirement")
    t = np.asarray(labels.t_s)
    dT = float(t[1] - t[0]) if t.size > 1 else dt_s
    n = int(round(max(0, req.path.bound - 1) * dt_s / dT))
    return float(np.sum(np.asarray(labels.step_cost)[:n]) * dT / dt_s)


@dataclass(frozen=True)
class PropertyEstimate:
    """One requirement estimated over pymunk episodes.

    Attributes
    ----------
    property : str
        The PCTL text.
    kind : ``"P"`` or ``"R"``.
    estimate : float
        Fraction of episodes on which the path formula holds (``P``), or the mean reward (``R``).
    interval : (float, float)
        95 % interval: Clopper-Pearson (``P``), Student t (``R``; ``(nan, nan)`` for one episode).
    verdict : str or None
        ``holds``, ``fails`` or ``undecided``: the 95 % interval against the bound, and for
        ``P`` the SPRT where the interval straddles it; None for a query (``=?``).
    episodes : int
        Episodes read.
    successes : int or None
        Episodes on which it holds (``P``).
    decided_after : int or None
        Episodes the SPRT read before deciding (``P`` bounds).
    sprt : SprtResult or None
    """

    property: str
    kind: str
    estimate: float
    interval: tuple[float, float]
    verdict: str | None
    episodes: int
    successes: int | None = None
    decided_after: int | None = None
    sprt: SprtResult | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """The ``properties`` entry of ``pfsm simulate --json``."""
        out = {"property": self.property, "estimate": self.estimate,
               "interval": list(self.interval), "verdict": self.verdict,
               "episodes": self.episodes, "successes": self.successes,
               "decided_after": self.decided_after}
        if self.sprt is not None:
            out["sprt"] = {"alpha": self.sprt.alpha, "beta": self.sprt.beta,
                           "delta": self.sprt.delta, "p_holds": self.sprt.p_holds,
                           "p_fails": self.sprt.p_fails, "llr": self.sprt.llr}
        return out


def estimate_property(req: Requirement, episodes: Sequence, *, dt_s: float,
                      alpha: float = DEFAULT_ALPHA, beta: float = DEFAULT_BETA,
                      delta: float = DEFAULT_DELTA, level: float = DEFAULT_LEVEL
                      ) -> PropertyEstimate:
    """Estimate ``req`` over episodes' labels (each an ``EpisodeLabels``), in episode order.

    ``dt_s`` is the microscopic step the requirement's step bounds count (0.1 s).
    """
    _check_rates(alpha, beta, delta)
    if not episodes:
        raise InvalidProperty(f"property {req.text!r}: no episodes to estimate it on")
    horizon_seconds(req, dt_s)
    n = len(episodes)
    if req.kind == "R":
        values = np.array([reward_value(req, e, dt_s) for e in episodes])
        mean = float(values.mean())
        if n > 1:
            from scipy.stats import t as student

            half = float(student.ppf(0.5 + level / 2, n - 1) * values.std(ddof=1) / math.sqrt(n))
            lo, hi = mean - half, mean + half
        else:
            lo = hi = math.nan
        verdict = None
        if not req.is_query:
            verdict = "undecided" if n < 2 else interval_verdict(req, (lo, hi))
        return PropertyEstimate(req.text, "R", mean, (lo, hi), verdict, n)
    outcomes = [path_holds(req, e, dt_s) for e in episodes]
    k = int(sum(outcomes))
    interval = clopper_pearson(k, n, level)
    test = None if req.is_query else sprt(outcomes, req.op, float(req.threshold), alpha=alpha,
                                         beta=beta, delta=delta)
    verdict = None
    if test is not None:
        verdict = interval_verdict(req, interval)
        if verdict == "undecided":
            verdict = test.verdict  # inside the interval's doubt, the SPRT may still decide
    return PropertyEstimate(req.text, "P", k / n, interval, verdict, n, k,
                            None if test is None else test.decided_after, test)


def interval_verdict(req: Requirement, interval: tuple[float, float]) -> str:
    """``holds`` when the whole 95 % interval meets the bound, ``fails`` when none of it does,
    ``undecided`` when it straddles the bound: the verdict never contradicts the interval."""
    lo, hi = interval
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "undecided"
    if req.satisfied_by(lo) and req.satisfied_by(hi):
        return "holds"
    if not req.satisfied_by(lo) and not req.satisfied_by(hi):
        return "fails"
    return "undecided"


def mean_interval(values, level: float = DEFAULT_LEVEL) -> tuple[float, float]:
    """Student-t interval of the mean of ``values`` (NaNs for fewer than two values): the
    interval every pymunk mean of the project is quoted with."""
    from scipy.stats import t as student

    v = np.asarray(values, dtype=float)
    n = v.size
    if n < 2:
        return (math.nan, math.nan)
    half = float(student.ppf(0.5 + level / 2, n - 1) * v.std(ddof=1) / math.sqrt(n))
    return (float(v.mean() - half), float(v.mean() + half))
