"""Optimal Computing Budget Allocation (OCBA) for minimisation.

The allocation rule of Chen, Lin, Yücesan and Chick (2000, Discrete Event Dyn. Syst. 10): for
designs with sample means ``m_i`` and standard deviations ``s_i``, best design ``b`` (lowest
mean) and gaps ``d_i = m_i - m_b``,

    N_i / N_j = (s_i / d_i)^2 / (s_j / d_j)^2        for i, j != b
    N_b       = s_b * sqrt(sum_{i != b} N_i^2 / s_i^2)

Three entry points:

- :func:`ocba_allocation` -- the integer allocation of a whole budget;
- :func:`ocba_increment` -- how to add ``delta`` replications to designs that already have
  some, so that the totals follow the rule as closely as possible without ever taking a
  replication away (the sequential procedure);
- :func:`sequential_ocba` -- the full sequential procedure over a sampling function:
  ``n0`` replications of each design, then ``delta`` at a time until the budget is spent.

Guards: a zero standard deviation is floored at a small fraction of the largest one (so a
design that happened to give identical samples still gets a finite share), a tie with the best
is treated as a gap of a small fraction of the scale of the problem (so tied designs get most
of the budget, which is what separating them needs), and if every standard deviation is zero
the budget is split evenly.
"""

from __future__ import annotations

__all__ = [
    "OcbaSettings",
    "OcbaResult",
    "ocba_ratios",
    "ocba_allocation",
    "ocba_increment",
    "pooled_stds",
    "sequential_ocba",
]

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pfsm.errors import SynthesisError

# Relative floors of the guards described in the module docstring.  Small enough not to change
# any allocation where the rule is well defined, large enough that squares of their inverses
# stay far from overflow after the normalisation done in `ocba_ratios`.
_STD_FLOOR_REL = 1e-6
_GAP_FLOOR_REL = 1e-9


@dataclass(frozen=True)
class OcbaSettings:
    """Parameters of the sequential OCBA procedure.

    Parameters
    ----------
    n0 : int
        Replications of each design before OCBA starts allocating (paper: 2). At least 2, so
        that every design has a sample standard deviation.
    delta : int
        Replications added per OCBA step (paper: 4).
    """

    n0: int = 2
    delta: int = 4

    def __post_init__(self) -> None:
        if not isinstance(self.n0, int | np.integer) or self.n0 < 2:
            raise SynthesisError(f"OCBA n0 = {self.n0!r}; allowed: an integer >= 2")
        if not isinstance(self.delta, int | np.integer) or self.delta < 1:
            raise SynthesisError(f"OCBA delta = {self.delta!r}; allowed: an integer >= 1")


@dataclass(frozen=True, eq=False)
class OcbaResult:
    """Outcome of :func:`sequential_ocba`.

    Attributes
    ----------
    best : int
        Index of the design with the lowest sample mean (first one on ties).
    means, stds : numpy.ndarray, shape (n_designs,)
        Sample means and sample standard deviations (``ddof=1``).
    counts : numpy.ndarray of int, shape (n_designs,)
        Replications per design.
    samples : tuple of numpy.ndarray
        All samples of each design, in the order they were drawn.
    evaluations : int
        Replications drawn by this call (excludes any ``initial_samples``).
    message : str
    """

    best: int
    means: np.ndarray
    stds: np.ndarray
    counts: np.ndarray
    samples: tuple[np.ndarray, ...]
    evaluations: int
    message: str


def _as_stats(means, stds) -> tuple[np.ndarray, np.ndarray]:
    means = np.asarray(means, dtype=float)
    stds = np.asarray(stds, dtype=float)
    if means.ndim != 1 or means.size == 0:
        raise SynthesisError(f"OCBA means have shape {means.shape}; allowed: (n_designs,), n >= 1")
    if stds.shape != means.shape:
        raise SynthesisError(
            f"OCBA stds have shape {stds.shape}; allowed: the shape of the means {means.shape}"
        )
    for name, arr in (("means", means), ("stds", stds)):
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise SynthesisError(
                f"OCBA {name}[{bad[0]}] = {arr[bad[0]]}; allowed: finite numbers"
            )
    bad = np.flatnonzero(stds < 0)
    if bad.size:
        raise SynthesisError(f"OCBA stds[{bad[0]}] = {stds[bad[0]]}; allowed: >= 0")
    return means, stds


def ocba_ratios(means, stds) -> np.ndarray:
    """Fractions of the budget the OCBA rule gives each design.

    Parameters
    ----------
    means : array_like, shape (n_designs,)
        Sample means; lower is better.
    stds : array_like, shape (n_designs,)
        Sample standard deviations, >= 0.

    Returns
    -------
    numpy.ndarray, shape (n_designs,)
        Non-negative fractions summing to one.
    """
    means, stds = _as_stats(means, stds)
    n = means.size
    if n == 1:
        return np.ones(1)
    s_max = float(stds.max())
    if s_max == 0.0:
        # No observed noise anywhere: the rule is 0/0; nothing favours any design.
        return np.full(n, 1.0 / n)
    s = np.maximum(stds, _STD_FLOOR_REL * s_max)
    b = int(np.argmin(means))
    gaps = means - means[b]
    scale = max(float(np.ptp(means)), s_max, float(np.abs(means).max()), 1e-300)
    gaps = np.maximum(gaps, _GAP_FLOOR_REL * scale)
    others = np.arange(n) != b
    r = np.zeros(n)
    r[others] = (s[others] / gaps[others]) ** 2
    # The rule is homogeneous of degree one in the N_i, so normalising before squaring again
    # for N_b keeps every intermediate within range whatever the guards produced.
    r /= r[others].max()
    r[b] = s[b] * np.sqrt(np.sum(r[others] ** 2 / s[others] ** 2))
    return r / r.sum()


def _apportion(weights: np.ndarray, total: int) -> np.ndarray:
    """Integers summing to ``total`` proportional to ``weights`` (largest remainders).

    Ties between remainders go to the lower index, so the result is deterministic.
    """
    quota = weights / weights.sum() * total
    base = np.floor(quota).astype(np.int64)
    left = total - int(base.sum())
    if left > 0:
        order = np.lexsort((np.arange(weights.size), -(quota - base)))
        base[order[:left]] += 1
    return base


def ocba_allocation(means, stds, budget: int) -> np.ndarray:
    """Integer OCBA allocation of a whole budget.

    Parameters
    ----------
    means : array_like, shape (n_designs,)
        Sample means; lower is better.
    stds : array_like, shape (n_designs,)
        Sample standard deviations, >= 0.
    budget : int
        Total replications to share, >= 0.

    Returns
    -------
    numpy.ndarray of int64, shape (n_designs,)
        Non-negative replications summing to ``budget``, rounded from the rule's real-valued
        shares by largest remainders.

    Examples
    --------
    >>> ocba_allocation([1, 2, 3, 4, 5], np.sqrt([1, 1, 9, 9, 4]), 50).tolist()
    [11, 9, 19, 9, 2]
    """
    if not isinstance(budget, int | np.integer) or budget < 0:
        raise SynthesisError(f"OCBA budget = {budget!r}; allowed: an integer >= 0")
    return _apportion(ocba_ratios(means, stds), int(budget))


def ocba_increment(means, stds, counts, delta: int) -> np.ndarray:
    """Replications to add to each design in one sequential OCBA step.

    The target is the OCBA allocation of ``sum(counts) + delta``; designs already above their
    target keep what they have, and ``delta`` is shared among the others in proportion to how
    far each is below its target (never beyond it).

    Parameters
    ----------
    means, stds : array_like, shape (n_designs,)
        Current sample means and standard deviations.
    counts : array_like of int, shape (n_designs,)
        Replications each design already has, >= 0.
    delta : int
        Replications to add, >= 0.

    Returns
    -------
    numpy.ndarray of int64, shape (n_designs,)
        Non-negative additions summing to ``delta``.
    """
    means, stds = _as_stats(means, stds)
    counts = np.asarray(counts)
    if counts.shape != means.shape or not np.issubdtype(counts.dtype, np.integer):
        raise SynthesisError(
            f"OCBA counts have shape {counts.shape} and dtype {counts.dtype}; "
            f"allowed: integers of shape {means.shape}"
        )
    if np.any(counts < 0):
        raise SynthesisError(f"OCBA counts {counts.tolist()} have a negative entry")
    if not isinstance(delta, int | np.integer) or delta < 0:
        raise SynthesisError(f"OCBA delta = {delta!r}; allowed: an integer >= 0")
    delta = int(delta)
    add = np.zeros(means.size, dtype=np.int64)
    if delta == 0:
        return add
    target = ocba_allocation(means, stds, int(counts.sum()) + delta)
    deficit = np.maximum(target - counts, 0).astype(np.int64)
    # sum(target - counts) == delta, so the positive parts sum to at least delta.
    # Largest remainders never exceed a deficit: a design only gets the extra one when its
    # quota has a fractional part, and then floor(quota) + 1 <= deficit.
    share = _apportion(deficit.astype(float), delta)
    add += share
    return add


def pooled_stds(samples, prior_weight: float = 0.0) -> np.ndarray:
    """Sample standard deviations of each design's ``samples``, shrunk towards the pooled one.

    ``prior_weight`` counts the pooled variance as that many extra degrees of freedom; 0 gives
    the plain sample standard deviations (0 for fewer than two samples).  Episode costs are
    bimodal (a start next to a black patch costs ~0.02, a stuck run ~1), so two samples often
    agree by luck; without the pool OCBA then trusts a design it has barely seen.
    """
    n = np.array([len(s) for s in samples], dtype=np.int64)
    var = np.array([np.var(s, ddof=1) if len(s) > 1 else 0.0 for s in samples])
    if prior_weight <= 0:
        return np.sqrt(var)
    dof = np.maximum(n - 1, 0)
    pooled = float(np.sum(dof * var) / dof.sum()) if dof.sum() > 0 else 0.0
    return np.sqrt((dof * var + prior_weight * pooled) / (dof + prior_weight))


def sequential_ocba(
    sample: Callable[[np.ndarray], np.ndarray],
    n_designs: int,
    budget: int,
    *,
    settings: OcbaSettings | None = None,
    initial_samples: list[np.ndarray] | None = None,
) -> OcbaResult:
    """Sequential OCBA: ``n0`` replications of each design, then ``delta`` at a time.

    Parameters
    ----------
    sample : callable
        ``sample(indices) -> costs``: one noisy cost per entry of ``indices`` (an int array of
        shape (k,)); returns an array of shape (k,). Seeding is the caller's business.
    n_designs : int
        Number of designs, >= 1.
    budget : int
        Replications this call may draw (including the ``n0`` ones).
    settings : OcbaSettings, optional
    initial_samples : list of array_like, optional
        Samples the designs already have (length ``n_designs``). Designs below ``n0`` are
        topped up to ``n0`` first.

    Returns
    -------
    OcbaResult
    """
    settings = settings or OcbaSettings()
    if not isinstance(n_designs, int | np.integer) or n_designs < 1:
        raise SynthesisError(f"n_designs = {n_designs!r}; allowed: an integer >= 1")
    if initial_samples is None:
        pools = [np.empty(0) for _ in range(n_designs)]
    else:
        if len(initial_samples) != n_designs:
            raise SynthesisError(
                f"initial_samples has {len(initial_samples)} entries; allowed: {n_designs}"
            )
        pools = [np.asarray(s, dtype=float).ravel() for s in initial_samples]
    counts = np.array([p.size for p in pools], dtype=np.int64)
    top_up = np.maximum(settings.n0 - counts, 0)
    if not isinstance(budget, int | np.integer) or budget < int(top_up.sum()):
        raise SynthesisError(
            f"OCBA budget = {budget!r}; allowed: an integer >= {int(top_up.sum())} "
            f"(n0 = {settings.n0} replications of each of {n_designs} designs)"
        )

    def draw(add: np.ndarray) -> None:
        idx = np.repeat(np.arange(n_designs), add)
        if idx.size == 0:
            return
        costs = np.asarray(sample(idx), dtype=float)
        if costs.shape != idx.shape:
            raise SynthesisError(
                f"sample() returned shape {costs.shape}; allowed: {idx.shape}"
            )
        for i in np.unique(idx):
            pools[i] = np.concatenate([pools[i], costs[idx == i]])
        counts[:] += add

    draw(top_up)
    spent = int(top_up.sum())
    while spent < budget:
        step = min(settings.delta, budget - spent)
        means = np.array([p.mean() for p in pools])
        stds = np.array([p.std(ddof=1) for p in pools])
        draw(ocba_increment(means, stds, counts, step))
        spent += step
    means = np.array([p.mean() for p in pools])
    stds = np.array([p.std(ddof=1) if p.size > 1 else 0.0 for p in pools])
    return OcbaResult(
        best=int(np.argmin(means)),
        means=means,
        stds=stds,
        counts=counts.copy(),
        samples=tuple(pools),
        evaluations=spent,
        message=f"spent {spent} replications over {n_designs} designs",
    )
