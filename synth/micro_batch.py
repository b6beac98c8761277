"""One Monte-Carlo run of the microscopic model for each of many different FSMs, vectorised.

The paper's A3 evaluates a candidate by **one** noisy run of the microscopic model, and its
swarm asks for dozens of different candidates per iteration. :func:`pfsm.montecarlo.simulate`
is vectorised over the runs of *one* FSM; this module is vectorised over the rows of a batch of
*different* FSMs, one run each, so a whole iteration costs about what one run costs.

How a run goes (the product chain of ``docs/microscopic-model.md``, on the percept kernels of
:func:`pfsm.kernels.percept_kernels`): the state is ``(q, p)`` with ``p`` the percept index of
``(f, c, m)``; the start percept is drawn from :func:`pfsm.kernels.start_states` (the floor from
``P_i``, ``c = NO`` unless the parameters' start range says otherwise, ``m = [f == BF]``), and the
FSM reads that first percept (``q_0 = nq[0, p_0]``); each step adds the state reward
(:func:`pfsm.kernels.state_reward`), draws the next percept from ``K[b(q), p, :]`` by inverse CDF,
and lets the FSM decide ``q' = nq[q, p']`` (:func:`pfsm.chain.next_state_table`). The run's cost is
``(1/T) sum_{k<T} r(X_k)``, whose expectation is :func:`pfsm.evaluate.expected_cost`.

Seeding: row ``i`` draws its ``T + 1`` uniforms from ``numpy.random.default_rng(seeds[i])``
alone, so its cost depends on its FSM and its seed only, not on the other rows of the batch
(the contract of :mod:`synth.evaluation`), and batches can be split anyhow.

This path shares the percept kernels with the product chain but not the chain's matrix or the
Monte-Carlo code of :mod:`pfsm.montecarlo` (one uniform per step here, two there), so the
tests compare all three.
"""

from __future__ import annotations

__all__ = ["BatchRuns", "mc_runs_batch"]

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pfsm.chain import next_state_table
from pfsm.errors import InvalidParams
from pfsm.grammar import Fsm
from pfsm.horizon import resolve_horizon
from pfsm.kernels import (
    pair_percept_kernel,
    paired,
    percept_kernels,
    start_states,
    state_reward,
    switches,
)
from pfsm.params import MicroParams


@dataclass(frozen=True)
class BatchRuns:
    """Costs of one microscopic run per FSM of a batch.

    Attributes
    ----------
    costs : numpy.ndarray, shape (k,)
        Run ``i``'s mean step cost ``(1/T) sum_{k<T} r(X_k)``.
    seeds : numpy.ndarray of int64, shape (k,)
    horizon_steps : int
    wall_seconds : float
    """

    costs: np.ndarray = field(repr=False)
    seeds: np.ndarray = field(repr=False)
    horizon_steps: int
    wall_seconds: float


def mc_runs_batch(fsms: Sequence[Fsm], seeds: Sequence[int] | np.ndarray,
                  params: MicroParams, *,
                  horizon_steps: int | None = None) -> BatchRuns:
    """One seeded Monte-Carlo run of the microscopic model for each FSM.

    Parameters
    ----------
    fsms : sequence of Fsm, length k
        All of the same number of states.
    seeds : array_like of int, shape (k,)
        Seed of each row's run (``numpy.random.default_rng(seeds[i])``).
    params : MicroParams
        The microscopic model's parameters.
    horizon_steps : int, optional
        ``T``; the parameters' horizon by default.

    Returns
    -------
    BatchRuns
    """
    t0 = time.perf_counter()
    T = resolve_horizon(params.horizon_steps, horizon_steps)
    seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
    k = len(fsms)
    if seeds.shape != (k,):
        raise InvalidParams(f"{seeds.size} seeds for {k} FSMs; allowed: one seed per FSM")
    if k == 0:
        return BatchRuns(np.empty(0), seeds, T, time.perf_counter() - t0)
    n_s = {f.shape.n_states for f in fsms}
    if len(n_s) != 1:
        raise InvalidParams(f"FSMs of {sorted(n_s)} states in one batch; allowed: one size")
    n_s = n_s.pop()
    space = params.space
    n = space.n
    K = percept_kernels(params)  # (3, n, n)
    pair = pair_percept_kernel(params)
    if pair is not None:  # index 3: the step of a Braitenberg / light-following pair
        K = np.concatenate([K, pair[None]])
    # Inverse-CDF thresholds; the last one is forced above every uniform (rows sum to 1 up
    # to rounding, and a draw must never fall off the end).
    Kcum = np.cumsum(K, axis=2)
    Kcum[:, :, -1] = 2.0
    B = np.array([f.behaviors for f in fsms], dtype=np.intp) - 1  # (k, n_s) behaviour index
    NQ = np.stack([next_state_table(f, space, params.guards) for f in fsms])  # (k, n_s, n)
    # Reward of every (row, slot, percept): (k, n_s, n).
    R = state_reward(B[:, :, None] + 1, space.floor, space.collision, space.cost_seen,
                    params)
    on_switch = space.on_switch
    U = np.empty((k, T + 1))
    for i, s in enumerate(seeds.tolist()):
        U[i] = np.random.default_rng(s).random(T + 1)
    rows = np.arange(k)
    # Initial percept: floor from P_i, no obstacle, m = [f == BF]; the FSM reads it once.
    starts, probs = start_states(params)
    p = starts[np.searchsorted(np.cumsum(probs)[:-1], U[:, 0], side="right")]
    q = NQ[rows, 0, p]
    total = np.zeros(k)
    flatR = R.reshape(-1)
    flatNQ = NQ.reshape(-1)
    flatSW = switches(NQ, B + 1).reshape(-1)  # (row, slot, landing percept): a new stay
    # (row, slot, percept): the kernel a state steps by, its behaviour's or the pair's
    kind = np.where(paired(NQ, B + 1), 3, B[:, :, None]) if pair is not None else \
        np.broadcast_to(B[:, :, None], NQ.shape)
    flatKind = np.ascontiguousarray(kind).reshape(-1)
    base = rows * n_s
    for t in range(T):
        qi = base + q
        total += flatR[qi * n + p]
        cum = Kcum[flatKind[qi * n + p], p]  # (k, n)
        p = (U[:, t + 1, None] >= cum).sum(axis=1)
        q2 = flatNQ[qi * n + p]
        if space.has_contexts:  # a behaviour switch moves the percept to its switched context
            p = np.where(flatSW[qi * n + p], on_switch[p], p)
        q = q2
    return BatchRuns(total / T, seeds, T, time.perf_counter() - t0)
