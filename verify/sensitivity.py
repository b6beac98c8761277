"""Exact sensitivities of the expected cost and of the completion probability.

Which calibration figures matter for this FSM?  This module answers with the exact derivative of

- the expected cost ``J = (1/T) sum_{k<T} x_0 M^k r`` (eq. 1 on the product chain), and
- the completion probability ``p = x_0 M_d^T 1_done`` (``M_d``: ``done`` made absorbing, so
  ``p`` is the probability of having been in ``done`` by step ``T``),

with respect to every microscopic parameter: each per-step probability ``P^b_{X-Y}`` of the
parameter set, the mean speeds ``v^BB``, ``v^LF`` (through ``sigma_mv``), the proximity while
sensing ``sigma_oa`` and the initial floor probabilities ``P^i_BF``, ``P^i_WF`` (``P^i_GF`` takes
the rest).

How: reverse-mode (adjoint) differentiation of the exact finite-horizon evaluation.  With
``pi_k = x_0 M^k`` and ``v_s = sum_{i<s} M^i r``,

    T dJ = dx_0 . v_T  +  sum_{j=0}^{T-2} pi_j dM v_{T-1-j}  +  (sum_{k<T} pi_k) . dr
         = dx_0 . v_T  +  < dM, G >  +  (sum_k pi_k) . dr,   G = sum_j pi_j^T v_{T-1-j}

and likewise for ``p`` with ``u_s = M_d^s 1_done``.  ``G`` is computed once; every parameter
then costs one inner product with its ``dM``.  The transition matrix is bilinear in the floor and
collision PFSMs (``M = F (x) C`` on each slot's rows, :func:`pfsm.kernels.percept_kernel`) and
each PFSM is affine in each of its probabilities, so ``dM`` is exact: it is the same kernel with
the one differentiated factor replaced by its (0, +1, -1) derivative.

The derivatives are taken on the **full** product space ``(q, f, c, m)``, not only the states
reachable at the current parameters: a probability that is 0 now (e.g. Braitenberg's OS-OC) opens
states whose first-order effect counts.  At a probability of 0 or 1 the derivative is the
one-sided one the parameter can actually move in (the chain is polynomial in its parameters, so
both sides agree).

No finite difference is used here; the tests check these numbers against central differences and
against an independent forward-mode propagation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from pfsm.chain import Chain, next_state_table
from pfsm.errors import InvalidParams
from pfsm.grammar import Fsm
from pfsm.horizon import resolve_horizon
from pfsm.kernels import (
    initial_distribution,
    pair_percept_kernel,
    paired,
    percept_kernel,
    percept_kernels,
    product_matrix,
    require_params,
    start_states,
    state_reward,
    step_cost_terms,
    switches,
)
from pfsm.params import BEHAVIOR_SHORTS, MicroParams
from pfsm.perception import FLOOR_TRANSITIONS, collision_matrix, floor_matrix
from pfsm.percepts import BF, COLLIDING, GF, N_PERCEPTS, P_COLL, P_FLOOR, P_SEEN, SENSING, WF
from pfsm.ratemodel import PAIR

__all__ = [
    "ParameterSensitivity",
    "SensitivityResult",
    "sensitivities",
    "full_chain",
    "FullChain",
    "Adjoint",
    "adjoint",
    "expand_seen",
]


@dataclass(frozen=True)
class ParameterSensitivity:
    """Derivatives with respect to one microscopic parameter.

    Attributes
    ----------
    name : str
        ``"BB GF-BF"`` (behaviour and Table IV transition, ``@F`` for one floor), ``"v BB"``,
        ``"sigma_oa sensing"``, ``"P_i BF"``.
    kind : str
        ``"probability"``, ``"speed"``, ``"proximity"`` or ``"initial"``.
    value : float
        The parameter's current value.
    unit : str
        ``"per step"``, ``"m/s"`` or ``""``.
    source : str
        Where the value came from (``geometry``, ``paper``, ``calibrated:<log>``).
    d_cost, d_completion : float
        ``dJ/dtheta`` and ``dp/dtheta`` (per unit of the parameter).
    """

    name: str
    kind: str
    value: float
    unit: str
    source: str
    d_cost: float
    d_completion: float

    def effect(self, relative: float = 0.1) -> float:
        """First-order change of the cost when the parameter grows by ``relative`` of itself."""
        return relative * self.value * self.d_cost

    def to_dict(self) -> dict[str, Any]:
        return {
            "parameter": self.name,
            "kind": self.kind,
            "value": self.value,
            "unit": self.unit,
            "source": self.source,
            "d_cost": self.d_cost,
            "d_completion": self.d_completion,
            "cost_change_for_10_percent": self.effect(0.1),
        }


@dataclass(frozen=True)
class SensitivityResult:
    """Exact sensitivities of one FSM under one parameter set, largest ``|d_cost|`` first."""

    expected_cost: float
    completion_probability: float
    horizon_steps: int
    dt_s: float
    entries: tuple[ParameterSensitivity, ...]
    params_name: str
    n_full_states: int
    method: str = "reverse-mode (adjoint) differentiation of the exact finite-horizon evaluation"
    wall_seconds: float = 0.0

    def nonzero(self) -> list[ParameterSensitivity]:
        """Entries whose derivatives are not both zero beyond 1e-15 (parameters this FSM depends on)."""
        return [e for e in self.entries
                if abs(e.d_cost) > 1e-15 or abs(e.d_completion) > 1e-15]

    def by_name(self, name: str) -> ParameterSensitivity:
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        return {
            "expected_cost": self.expected_cost,
            "completion_probability": self.completion_probability,
            "horizon_steps": self.horizon_steps,
            "dt_s": self.dt_s,
            "method": self.method,
            "params": self.params_name,
            "wall_seconds": self.wall_seconds,
            "entries": [e.to_dict() for e in self.entries],
        }


# --------------------------------------------------------------------------- the full chain


@dataclass(frozen=True, eq=False)
class FullChain:
    """The product chain over every ``(q, f, c, m)``, reachable or not.

    ``index = q * 30 + p`` with the percept index ``p`` of :func:`pfsm.percepts.percept_index`.
    Restricted to the reachable states it is :func:`pfsm.chain.build_chain`'s chain: both are
    built by :func:`pfsm.kernels.product_matrix` and :func:`pfsm.kernels.initial_distribution`.

    Attributes
    ----------
    M : ndarray, shape (n, n)
        Transition matrix, ``n = N_S * 30``.
    x0, reward : ndarray, shape (n,)
        Initial distribution and eq. 1's state reward.
    done : ndarray, shape (n,), bool
        White floor with black seen.
    next_state : ndarray, shape (N_S, 30), int
        The FSM's next-slot table.
    """

    fsm: Fsm
    params: MicroParams
    M: np.ndarray
    x0: np.ndarray
    reward: np.ndarray
    done: np.ndarray
    next_state: np.ndarray

    @property
    def n(self) -> int:
        return int(self.M.shape[0])


def full_chain(fsm: Fsm, params: MicroParams) -> FullChain:
    """Build the full product chain of ``fsm`` under ``params`` (see :class:`FullChain`)."""
    params = require_params(params, "full_chain")
    space = params.space
    nq = next_state_table(fsm, space, params.guards)
    B = np.array(fsm.behaviors)
    M = product_matrix(nq, B, percept_kernels(params), space.on_switch,
                       pair=pair_percept_kernel(params))
    starts, probs = start_states(params)
    x0 = initial_distribution(nq, probs, fsm.initial_state, starts)
    q, f, c, m = _full_states(fsm.shape.n_states, space)
    reward = state_reward(B[q], f, c, m, params)
    done = (f == WF) & (m == 1)
    return FullChain(fsm, params, M, x0, reward, done, nq)


def _full_states(n_s: int, space: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(q, f, c, m)`` of every full index, each ``(n_s * n,)``."""
    if space is None or space.n == N_PERCEPTS:
        p = np.tile(np.arange(N_PERCEPTS), n_s)
        return np.repeat(np.arange(n_s), N_PERCEPTS), P_FLOOR[p], P_COLL[p], P_SEEN[p]
    p = np.tile(np.arange(space.n), n_s)
    return (np.repeat(np.arange(n_s), space.n), space.floor[p], space.collision[p],
            space.cost_seen[p])


# --------------------------------------------------------------------------- derivatives


def _d_floor(key: str) -> np.ndarray:
    """``dF/dP_{X-Y}``: +1 at ``[X, Y]``, -1 on the diagonal at ``[X, X]`` (the self-loop)."""
    return floor_matrix({key: 1.0}) - floor_matrix({})


def _d_collision(key: str, given: dict[str, float]) -> np.ndarray:
    """``dC/dP_{X-Y}`` per floor; a plain key moves only the floors without an ``@F`` override."""
    name, _, floor = key.partition("@")
    d = {key: 1.0}
    if not floor:
        d.update({k: 0.0 for k in given if k.startswith(name + "@")})
    return collision_matrix(d) - collision_matrix({})


def _forward(M: np.ndarray, x0: np.ndarray, steps: int) -> np.ndarray:
    """``(steps, n)``: ``x0 M^k`` for ``k = 0..steps-1``."""
    out = np.empty((steps, x0.size))
    x = x0
    for k in range(steps):
        out[k] = x
        x = x @ M
    return out


def _backward(M: np.ndarray, first: np.ndarray, add: np.ndarray | None, steps: int) -> np.ndarray:
    """``(steps + 1, n)``: ``y_0 = 0``-or-``first`` recursion.

    With ``add`` (rewards): ``y_0 = 0``, ``y_{s+1} = add + M y_s`` (so ``y_s = sum_{i<s} M^i r``).
    Without: ``y_0 = first``, ``y_{s+1} = M y_s`` (so ``y_s = M^s first``).
    """
    out = np.empty((steps + 1, M.shape[0]))
    y = np.zeros(M.shape[0]) if add is not None else first.astype(float)
    for s in range(steps + 1):
        out[s] = y
        y = (add + M @ y) if add is not None else M @ y
    return out


def _rate_entries(params: MicroParams, H: np.ndarray, Hd: np.ndarray, T: int
                  ) -> list[ParameterSensitivity]:
    """Derivatives with respect to every rate of a calibrated rate model.

    A step is ``K = expm(Q dt)``; the rate ``lambda`` of one move enters ``Q`` at its row (``+1``
    at the move's target, ``-1`` on the diagonal), so ``dK = L(Q dt, dQ dt)``, the Fréchet
    derivative of the exponential, expanded over ``m`` as the kernel is.  Every rate's
    derivative is ``<expand(L(A, dA)), H> = <dA, L(A^T, W)>`` with ``W`` the adjoint ``H``
    folded back over ``m`` (the Fréchet derivative of ``expm`` at ``A`` has the one at ``A^T``
    as adjoint): one Fréchet derivative per kernel and functional, not one per rate (1168
    rates of the embedded file took 38 s, now well under a second).
    """
    from scipy.linalg import expm_frechet

    rm = params.rates
    sp = rm.space
    out: list[ParameterSensitivity] = []
    # (name, behaviour id, index of its adjoint H, m, rates): per behaviour one table for both
    # m or one each; the Braitenberg / light-following pair's one table, split by m with copies
    groups = [(b, bi + 1, bi, m, rates[bi]) for bi, b in enumerate(BEHAVIOR_SHORTS)
              for m, rates in rm.seen_tables()]
    if rm.pair_rates is not None:
        groups += [("BB|LF", PAIR, 3, m, rm.pair_rates)
                   for m in ((None,) if rm.lag_entry is None else (0, 1))]
    for label, b, h, m, R in groups:
        Q = rm.generator(b, m or 0) * params.dt_s
        _, Lc = expm_frechet(Q.T, fold_seen(H[h], sp, only_m=m))
        _, Ld = expm_frechet(Q.T, fold_seen(Hd[h], sp, only_m=m))
        for e, s, s2 in zip(*np.nonzero(R)):
            # the model's own construction (contexts, the split of a move onto black)
            unit = np.zeros(R.shape)
            unit[e, s, s2] = 1.0
            dQ = rm.generator_of(unit, b, m or 0) * params.dt_s
            name = f"{label} {sp.state_names[s]} -> {sp.state_names[s2]}"
            if sp.contexts[e]:
                name += f" [{sp.contexts[e]}]"
            if m is not None:
                name += " (after black)" if m else " (before black)"
            out.append(ParameterSensitivity(
                name, "rate", float(R[e, s, s2]), "per s", rm.name,
                float(np.sum(dQ * Lc)) / T, float(np.sum(dQ * Ld)),
            ))
    return out


def _seen_blocks(space: Any, only_m: int | None = None):
    """``(rows, cols, allowed)`` per ``(m, m')``: where a ``(Z, Z)`` step lands among the
    ``(n, n)`` percepts with ``m``'s update, and which of its columns that update allows."""
    Z = space.n_states * space.n_contexts
    black = space.sets_seen[np.arange(Z) % space.n_states]
    for m in (0, 1):
        if only_m is not None and m != only_m:
            continue
        for m2 in (0, 1):
            allowed = np.full(Z, m2 == 1) if m == 1 else np.where(black, m2 == 1, m2 == 0)
            yield (np.arange(Z) * 2 + m)[:, None], (np.arange(Z) * 2 + m2)[None, :], allowed


def fold_seen(H: np.ndarray, space: Any, only_m: int | None = None) -> np.ndarray:
    """``(Z, Z)``: the adjoint of :func:`expand_seen`, so ``<expand_seen(X), H> = <X, W>``."""
    Z = space.n_states * space.n_contexts
    W = np.zeros((Z, Z))
    for rows, cols, allowed in _seen_blocks(space, only_m):
        W += H[rows, cols] * allowed[None, :]
    return W


def expand_seen(Kz: np.ndarray, space: Any, only_m: int | None = None) -> np.ndarray:
    """``(n, n)``: a ``(Z, Z)`` step over perceptual states and contexts with ``m``'s update
    (on the rows of one ``m`` only, when the step is that ``m``'s)."""
    K = np.zeros((space.n, space.n))
    for rows, cols, allowed in _seen_blocks(space, only_m):
        K[rows, cols] = Kz * allowed[None, :]
    return K


@dataclass(frozen=True, eq=False)
class Adjoint:
    """The adjoint quantities of the exact finite-horizon evaluation of one FSM.

    Attributes
    ----------
    cost, completion : float
        ``J`` and ``p`` (module docstring).
    T : int
    full : FullChain
    H, Hd : ndarray, shape (3, n, n)
        ``<dK_b, H[b]> = T dJ`` and ``<dK_b, Hd[b]> = dp`` for a change ``dK_b`` of behaviour
        ``b``'s percept kernel (``n``: the percepts of the parameters' space).
    visits : ndarray, shape (N_S n,)
        Expected visits of every full state over the horizon (``T dJ = visits . dr``).
    V, U : ndarray
        The backward recursions (``V[T]``: summed rewards, ``U[T]``: completion).
    """

    cost: float
    completion: float
    T: int
    full: FullChain
    H: np.ndarray
    Hd: np.ndarray
    visits: np.ndarray
    V: np.ndarray
    U: np.ndarray


def adjoint(fsm: Fsm, params: MicroParams, horizon_steps: int | None = None) -> Adjoint:
    """The adjoint of ``J`` and ``p`` on the full product chain (what every derivative reads)."""
    params = require_params(params, "adjoint")
    T = resolve_horizon(params.horizon_steps, horizon_steps)
    fc = full_chain(fsm, params)
    M, x0, r, done = fc.M, fc.x0, fc.reward, fc.done
    Md = M.copy()
    Md[done] = 0.0
    Md[done, done] = 1.0

    # cost: pi_k (k < T), v_s = sum_{i<s} M^i r (s <= T)
    Pi = _forward(M, x0, T)
    V = _backward(M, None, r, T)
    G = Pi[: T - 1].T @ V[T - 1:0:-1] if T > 1 else np.zeros_like(M)
    J = float(x0 @ V[T]) / T
    visits = Pi.sum(axis=0)
    # completion: pi'_k (k < T), u_s = M_d^s 1_done (s <= T)
    Pd = _forward(Md, x0, T)
    U = _backward(Md, done.astype(float), None, T)
    Gd = Pd.T @ U[T - 1::-1]
    p_done = float(x0 @ U[T])
    keep = (~done).astype(float)[:, None]  # done rows of M_d do not move with the parameters

    # per behaviour: H[b][p, p'] = sum over slots q of behaviour b of G[q p, nq(q, p') p''],
    # p'' the landing percept (p' itself, or its switched context after a behaviour switch);
    # H[3]: the rows that step by a Braitenberg / light-following pair's kernel
    n_s = fsm.shape.n_states
    space = params.space
    n = space.n
    Bq = np.array(fsm.behaviors)

    switch = switches(fc.next_state, Bq)
    has_pair = params.rates is not None and params.rates.pair_rates is not None
    half = paired(fc.next_state, Bq) if has_pair else np.zeros(fc.next_state.shape, dtype=bool)

    def fold(Gm: np.ndarray) -> np.ndarray:
        H = np.zeros((4, n, n))
        for q in range(n_s):
            nxt = fc.next_state[q]
            land = np.where(switch[q], space.on_switch, np.arange(n))
            cols = nxt * n + land
            block = Gm[q * n:(q + 1) * n][:, cols]
            H[Bq[q] - 1] += np.where(half[q][:, None], 0.0, block)
            H[3] += np.where(half[q][:, None], block, 0.0)
        return H

    return Adjoint(J, p_done, T, fc, fold(G), fold(Gd * keep), visits, V, U)


def sensitivities(fsm_or_chain: Fsm | Chain, params: MicroParams,
                  horizon_steps: int | None = None) -> SensitivityResult:
    """Exact derivatives of the expected cost and completion probability of an FSM.

    Parameters
    ----------
    fsm_or_chain : Fsm or Chain
        The FSM, or a chain built from it with ``params`` (only its FSM is read: the
        derivatives need the full product space).
    params : MicroParams
        The parameter set differentiated; a chain must have been built with this one.
    horizon_steps : int, optional
        ``T``; the parameters' horizon (1200 steps) by default.

    Returns
    -------
    SensitivityResult
        One entry per parameter, sorted by ``|d_cost|`` (then ``|d_completion|``), largest first.
    """
    t0 = time.perf_counter()
    params = require_params(params, "sensitivities")
    fsm = fsm_or_chain
    if isinstance(fsm_or_chain, Chain):
        if fsm_or_chain.params is not params:
            raise InvalidParams(f"the chain was built with the parameters {fsm_or_chain.params.name!r}, "
                                f"not with the {params.name!r} given; pass the FSM, or the same set")
        fsm = fsm_or_chain.fsm
    adj = adjoint(fsm, params, horizon_steps)
    T, fc, H, Hd, visits, V, U = adj.T, adj.full, adj.H, adj.Hd, adj.visits, adj.V, adj.U
    J, p_done, n_s, space = adj.cost, adj.completion, fsm.shape.n_states, params.space
    entries: list[ParameterSensitivity] = []
    if params.rates is not None:
        entries += _rate_entries(params, H, Hd, T)
    for prob in (params.probabilities if params.rates is None else ()):
        b = BEHAVIOR_SHORTS.index(prob.behavior)
        if prob.key in FLOOR_TRANSITIONS:
            dK = percept_kernel(_d_floor(prob.key), params.collision_matrices[b])
        else:
            dK = percept_kernel(params.floor_matrices[b],
                                _d_collision(prob.key, params.by_behavior(prob.behavior)))
        entries.append(ParameterSensitivity(
            f"{prob.behavior} {prob.key}", "probability", float(prob.value), "per step",
            prob.source, float(np.sum(dK * H[b])) / T, float(np.sum(dK * Hd[b])),
        ))

    # rewards: speeds (sigma_mv) and proximity while sensing (sigma_oa), from eq. 1's factors
    q, f, c, m = _full_states(n_s, space)
    B = np.array(fsm.behaviors)[q]
    mv, oa, sf = step_cost_terms(params)
    sigma_mv, sigma_oa, sigma_F = mv[B - 1, c], oa[c], sf[f, m]
    colliding = np.isin(c, sorted(COLLIDING))
    sensing = np.isin(c, sorted(SENSING))
    for short in ("BB", "LF"):
        bi = BEHAVIOR_SHORTS.index(short) + 1
        # r = (1 - v/V_max (1 - sigma_oa)) sigma_F off collisions
        dr = np.where((B == bi) & ~colliding, -(1.0 - sigma_oa) * sigma_F / params.V_max_m_s, 0.0)
        entries.append(ParameterSensitivity(
            f"v {short}", "speed", float(params.speeds_m_s[short]), "m/s",
            params.sources.get("speeds", ""), float(visits @ dr) / T, 0.0,
        ))
    dr = np.where(sensing, sigma_mv * sigma_F, 0.0)
    entries.append(ParameterSensitivity(
        "sigma_oa sensing", "proximity", float(params.sigma_oa_sensing), "",
        params.sources.get("sigma_oa_sensing", ""), float(visits @ dr) / T, 0.0,
    ))
    # initial floor probabilities, P^i_GF taking the rest
    for floor, short in ((BF, "BF"), (WF, "WF")):
        # x_0 is linear in P_i: its derivative is the initial distribution of the direction
        dP_i = np.zeros(3)
        dP_i[floor], dP_i[GF] = 1.0, -1.0
        starts, d_probs = start_states(params, dP_i)
        dx0 = initial_distribution(fc.next_state, d_probs, fsm.initial_state, starts)
        entries.append(ParameterSensitivity(
            f"P_i {short}", "initial", float(params.P_i[floor]), "",
            params.sources.get("P_i", ""), float(dx0 @ V[T]) / T, float(dx0 @ U[T]),
        ))
    entries.sort(key=lambda e: (-abs(e.d_cost), -abs(e.d_completion), e.name))
    return SensitivityResult(
        expected_cost=J,
        completion_probability=p_done,
        horizon_steps=T,
        dt_s=params.dt_s,
        entries=tuple(entries),
        params_name=params.name,
        n_full_states=fc.n,
        wall_seconds=time.perf_counter() - t0,
    )
