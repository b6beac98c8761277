"""Exact evaluation on the product chain: expected cost, completion probability, completion time.

The expected cost of eq. 1 over ``T`` steps is ``E[sigma] = (1/T) sum_{k<T} x_0 P^k r``.  Rather
than ``T`` matrix-vector products it is computed by binary doubling on the horizon: with
``A_j = P^(2^j)`` and ``w_j = sum_{i < 2^j} P^i r`` (``w_{j+1} = w_j + A_j w_j``), each set bit
``j`` of ``T`` adds ``u . w_j`` and moves the offset distribution ``u <- u A_j``.  That is
``log2 T`` squarings, exact up to rounding, and it batches over stacked chains with ``matmul``
(:func:`horizon_sums` takes ``(..., n, n)`` arrays).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pfsm.chain import Chain
from pfsm.horizon import check_horizon, resolve_horizon

__all__ = [
    "CostResult",
    "CompletionResult",
    "storm_cost_property",
    "horizon_sums",
    "expected_cost",
    "expected_costs",
    "completion",
]


@dataclass(frozen=True)
class CostResult:
    """Expected cost of one FSM on the microscopic model (exact or Monte-Carlo).

    ``expected_cost`` is ``(1/T) sum_{k<T} E[r(X_k)]`` with ``T = horizon_steps`` of ``dt_s``;
    ``std_error`` and ``runs`` are set for Monte-Carlo (``None`` for exact), ``seed`` for
    Monte-Carlo; ``storm_property`` checks the same number times ``T`` on the exported DRN.
    """

    expected_cost: float
    method: str
    horizon_steps: int
    dt_s: float
    storm_property: str
    std_error: float | None = None
    runs: int | None = None
    seed: int | None = None
    n_states: int | None = None
    n_transitions: int | None = None
    wall_seconds: float = 0.0

    def to_dict(self) -> dict:
        out = {
            "expected_cost": self.expected_cost,
            "method": self.method,
            "horizon_steps": self.horizon_steps,
            "dt_s": self.dt_s,
            "storm_property": self.storm_property,
            "wall_seconds": self.wall_seconds,
        }
        if self.method == "mc":
            out.update(std_error=self.std_error, runs=self.runs, seed=self.seed)
        else:
            out.update(states=self.n_states, transitions=self.n_transitions)
        return out


@dataclass(frozen=True)
class CompletionResult:
    """When the task is done (white floor after black) on the chain.

    Attributes
    ----------
    p_done_by_step : ``(T + 1,)`` probability that a ``done`` state was visited at a step
        ``<= k``, for ``k = 0..T``.
    reach_probability : probability of ever reaching ``done``.
    expected_steps, expected_seconds : expected first time in ``done`` (``inf`` unless done is
        reached with probability 1).
    """

    p_done_by_step: np.ndarray = field(repr=False)
    reach_probability: float
    expected_steps: float
    expected_seconds: float
    horizon_steps: int
    dt_s: float


def storm_cost_property(horizon_steps: int) -> str:
    """The PCTL query that gives ``expected_cost * horizon_steps`` on the exported DRN/PRISM.

    The exported model starts in one auxiliary state (reward 0) that branches to the initial
    distribution, so the ``T`` rewarded steps are steps ``1..T`` of a ``C <= T + 1`` sum.
    """
    return f'R{{"cost"}}=? [ C<={int(horizon_steps) + 1} ]'


def horizon_sums(P: np.ndarray, x0: np.ndarray, r: np.ndarray, T: int) -> np.ndarray:
    """``sum_{k<T} x0 P^k r`` for one chain or a stack of them, by binary doubling.

    Parameters
    ----------
    P : ``(..., n, n)`` row-stochastic matrices.
    x0 : ``(..., n)`` initial distributions.
    r : ``(..., n)`` state rewards.
    T : horizon, ``>= 1`` steps.

    Returns
    -------
    ``(...)`` array of accumulated rewards (divide by ``T`` for the mean cost).
    """
    T = check_horizon(T)
    total = np.zeros(P.shape[:-2])
    u = x0[..., None, :]
    w = r[..., :, None]
    A = P
    while True:
        bit = T & 1
        if bit:
            total = total + (u @ w)[..., 0, 0]
        T >>= 1
        if T == 0:
            return total
        if bit:
            u = u @ A
        w = w + A @ w
        A = A @ A


def expected_cost(chain: Chain, horizon_steps: int | None = None) -> CostResult:
    """Exact finite-horizon expected cost ``(1/T) sum_{k<T} E[r(X_k)]`` of eq. 1.

    ``chain`` is the product chain (:func:`pfsm.chain.build_chain`, which takes the parameters);
    ``horizon_steps`` defaults to the parameters' horizon (1200 steps of 0.1 s).
    """
    t0 = time.perf_counter()
    T = resolve_horizon(chain.params.horizon_steps, horizon_steps)
    value = float(horizon_sums(chain.P, chain.initial, chain.reward, T)) / T
    return CostResult(
        expected_cost=value,
        method="exact",
        horizon_steps=T,
        dt_s=chain.dt_s,
        storm_property=storm_cost_property(T),
        n_states=chain.n_states,
        n_transitions=chain.n_transitions,
        wall_seconds=time.perf_counter() - t0,
    )


def expected_costs(chains: list[Chain], horizon_steps: int | None = None) -> np.ndarray:
    """Exact expected costs of many chains at once: ``(len(chains),)``.

    Chains of equal size are stacked and evaluated together by :func:`horizon_sums`, so numpy's
    batched ``matmul`` does the work of one Python-level doubling per size.
    """
    if not chains:
        return np.zeros(0)
    T = resolve_horizon(chains[0].params.horizon_steps, horizon_steps)
    out = np.empty(len(chains))
    sizes = np.array([c.n_states for c in chains])
    for n in np.unique(sizes):
        members = np.flatnonzero(sizes == n)
        P = np.stack([chains[i].P for i in members])
        x0 = np.stack([chains[i].initial for i in members])
        r = np.stack([chains[i].reward for i in members])
        out[members] = horizon_sums(P, x0, r, T) / T
    return out


def completion(chain: Chain, horizon_steps: int | None = None) -> CompletionResult:
    """Probability of having completed the task by each step, and the expected completion time.

    ``p_done_by_step`` propagates the distribution with ``done`` made absorbing.  The expected
    first time in ``done`` solves ``(I - Q) t = 1`` on the states that are not done (``Q`` is
    ``P`` restricted to them); it is finite only when ``done`` is reached with probability 1,
    which a second solve, ``(I - Q) h = P[:, done] 1``, decides.
    """
    T = resolve_horizon(chain.params.horizon_steps, horizon_steps)
    done = chain.labels["done"]
    Pa = chain.P.copy()
    Pa[done] = 0.0
    Pa[done, done] = 1.0
    x = chain.initial.copy()
    out = np.empty(T + 1)
    out[0] = x[done].sum()
    for k in range(1, T + 1):
        x = x @ Pa
        out[k] = x[done].sum()
    rest = ~done
    if not done.any():
        return CompletionResult(out, 0.0, math.inf, math.inf, T, chain.dt_s)
    Q = chain.P[np.ix_(rest, rest)]
    b = chain.P[np.ix_(rest, done)].sum(axis=1)
    # States that cannot reach `done` at all make (I - Q) singular; drop them (h = 0 there).
    can = np.zeros(rest.sum(), dtype=bool)
    can |= b > 0
    while True:
        grow = ((Q[:, can] > 0).any(axis=1)) & ~can
        if not grow.any():
            break
        can |= grow
    h = np.zeros(rest.sum())
    if can.any():
        Qc = Q[np.ix_(can, can)]
        h[can] = np.linalg.solve(np.eye(int(can.sum())) - Qc, b[can])
    x0 = chain.initial
    reach = float(x0[done].sum() + x0[rest] @ h)
    steps = math.inf
    if reach > 1.0 - 1e-9:
        # From a state where done is certain (h = 1) every successor has h = 1 too, so the
        # hitting time solves on that closed set alone.
        sure = h > 1.0 - 1e-9
        Qs = Q[np.ix_(sure, sure)]
        t = np.linalg.solve(np.eye(int(sure.sum())) - Qs, np.ones(int(sure.sum())))
        steps = float(x0[rest][sure] @ t)
    return CompletionResult(out, min(reach, 1.0), steps, steps * chain.dt_s, T, chain.dt_s)
