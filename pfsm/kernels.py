"""One microscopic step, written once: what it does to the percept and to the product state,
and what it costs (``docs/microscopic-model.md``, "State and step" and "The reward").

- :func:`percept_kernel` / :func:`percept_kernels`: one step of the floor-colour PFSM, the
  collision PFSM and of ``m`` (black seen so far), per behaviour;
- :func:`product_matrix`: the ``(N_S * 30, N_S * 30)`` product matrix of an FSM over every
  ``(q, f, c, m)``, reachable or not, from its next-slot table and the kernels;
- :func:`initial_distribution`: the ``(N_S * 30,)`` distribution after the FSM's first
  evaluation of the starting percept;
- :func:`step_cost_table`: eq. 1's step cost ``r(behaviour, floor, collision, black seen)``.

The product chain (:mod:`pfsm.chain`), the exhaustive ranking (:mod:`pfsm.rank`) and the
sensitivities (:mod:`verify.sensitivity`) build on these; the Monte-Carlo simulation
(:mod:`pfsm.montecarlo`) reads only the step cost and draws the two PFSMs itself.  Product
states are indexed ``q * 30 + p`` with the percept index ``p`` of :func:`pfsm.percepts.percept_index`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.params import MicroParams
from pfsm.percepts import (
    BF,
    COLLIDING,
    COLLISIONS,
    FLOORS,
    N_PERCEPTS,
    NO,
    SENSING,
    WF,
    percept_index,
)

__all__ = [
    "require_params",
    "START_PERCEPTS",
    "percept_kernel",
    "percept_kernels",
    "switch_kernels",
    "switched_percept_kernels",
    "switches",
    "paired",
    "pair_percept_kernel",
    "product_matrix",
    "initial_distribution",
    "start_states",
    "step_cost_terms",
    "step_cost_table",
    "state_reward",
]

#: ``(3,)``: the percept the robot starts on, per initial floor: nothing in range, black seen
#: only when it starts on black.
START_PERCEPTS = np.array([percept_index(f, NO, int(f == BF)) for f in range(len(FLOORS))])
START_PERCEPTS.setflags(write=False)


def require_params(params: object, where: str) -> MicroParams:
    """``params`` if it is a :class:`~pfsm.params.MicroParams`, else :class:`InvalidParams`.

    The library has no default parameter set: every microscopic path is given one explicitly.
    """
    if not isinstance(params, MicroParams):
        raise InvalidParams(
            f"{where}: the microscopic parameters are {params!r}; pass a MicroParams "
            "(pfsm.params.params_from_scenario(scenario) for the prior, "
            "load_params(path, scenario=scenario) for a file)"
        )
    return params


def _seen_next() -> np.ndarray:
    """``(2, 3, 2)``: ``[m, f', m']`` is 1 where ``m' == (m or f' == BF)``."""
    out = np.zeros((2, len(FLOORS), 2))
    for m in range(2):
        for f2 in range(len(FLOORS)):
            out[m, f2, int(m == 1 or f2 == BF)] = 1.0
    out.setflags(write=False)
    return out


_SEEN_NEXT = _seen_next()


def _cached(params: MicroParams, key: str, build: Callable[[MicroParams], np.ndarray]) -> np.ndarray:
    """``build(params)``, computed once per parameter set (read-only)."""
    hit = params.__dict__.get(key)
    if hit is None:
        hit = build(params)
        hit.setflags(write=False)
        params.__dict__[key] = hit  # MicroParams is frozen; this is a cache only
    return hit


def percept_kernel(F: np.ndarray, C: np.ndarray) -> np.ndarray:
    """One step of both perceptual PFSMs and of ``m``, from a floor and a collision factor.

    ``K[p, p'] = F[f, f'] * C[f, c, c'] * [m' == (m or f' == BF)]``: the floor and collision
    draws are independent given the state, and the collision draw reads the floor ``f`` at the
    start of the step.  The kernel is bilinear in ``(F, C)``, so a derivative of either factor
    in its place gives the derivative of the kernel.

    Parameters
    ----------
    F : ndarray, shape (..., 3, 3)
        Floor-colour PFSM ``[f, f']`` (leading axes: behaviours, for example).
    C : ndarray, shape (..., 3, 5, 5)
        Collision PFSM ``[f, c, c']`` per floor at the start of the step.

    Returns
    -------
    ndarray, shape (..., 30, 30)
        Row-stochastic when ``F`` and ``C`` are.
    """
    # K[..., f, c, m, f', c', m']
    K = (F[..., :, None, None, :, None, None]
         * C[..., :, :, None, None, :, None]
         * _SEEN_NEXT[None, None, :, :, None, :])
    return K.reshape(K.shape[:-6] + (N_PERCEPTS, N_PERCEPTS))


def percept_kernels(params: MicroParams) -> np.ndarray:
    """``(3, n, n)`` read-only: one step of the percept under every behaviour index ``b - 1``.

    The paper's model (``n = 30``): :func:`percept_kernel` of the Table IV PFSMs.  A calibrated
    rate model (``params.rates``, :mod:`pfsm.ratemodel`): its exact step over its own percept
    space, ``params.space``.
    """
    def build(p: MicroParams) -> np.ndarray:
        if p.rates is not None:
            return np.ascontiguousarray(p.rates.percept_kernels(p.dt_s))
        return np.ascontiguousarray(percept_kernel(p.floor_matrices, p.collision_matrices))

    return _cached(params, "_percept_kernels", build)


def switch_kernels(kernels: np.ndarray, on_switch: np.ndarray) -> np.ndarray:
    """``(3, n, n)``: a step followed by a behaviour switch, ``K_b`` with every landing percept
    moved to its switched context (``on_switch``); ``kernels`` itself when nothing moves."""
    on_switch = np.asarray(on_switch)
    if np.array_equal(on_switch, np.arange(on_switch.size)):
        return kernels
    out = np.zeros_like(kernels)
    np.add.at(out, (slice(None), slice(None), on_switch), kernels)
    return out


def switched_percept_kernels(params: MicroParams) -> np.ndarray:
    """:func:`switch_kernels` of the parameters' own kernels, computed once per parameter set."""
    return _cached(params, "_switched_percept_kernels",
                   lambda p: np.ascontiguousarray(switch_kernels(percept_kernels(p),
                                                                 p.space.on_switch)))


def switches(next_state: np.ndarray, behaviors: np.ndarray) -> np.ndarray:
    """Whether reading percept ``p'`` in slot ``q`` puts another behaviour into the stay.

    It does when the next slot ``q' = next_state[q, p']`` runs another behaviour, unless ``q'``
    hands straight back to ``q`` on the same percept: such a pair alternates every control
    step on the robot (it flickers), so neither behaviour starts a stay of its own, and the
    rates the calibration measured after one handover (context "switched") do not describe
    it; the stay keeps its context.  Works on one FSM, ``next_state`` ``(N_S, n)`` and
    ``behaviors`` ``(N_S,)``, or on a batch, ``(N, N_S, n)`` and ``(N, N_S)``.

    Returns
    -------
    ndarray of bool, the shape of ``next_state``
    """
    B = np.asarray(behaviors)
    back, other = _handover(next_state, B)
    return (other != B[..., :, None]) & ~back


def _handover(next_state: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(back, other)``, shaped as ``next_state``: whether the slot ``q' = nq[q, p']`` hands
    straight back to ``q`` on ``p'``, and the behaviour of ``q'``."""
    nq = np.asarray(next_state)
    *lead, n_s, n = nq.shape
    idx = np.indices(nq.shape, sparse=True)
    back = nq[(*idx[:-2], nq, idx[-1])] == idx[-2]
    other = np.take_along_axis(B, nq.reshape(*lead, n_s * n), axis=-1).reshape(nq.shape)
    return back, other


def paired(next_state: np.ndarray, behaviors: np.ndarray) -> np.ndarray:
    """Whether product state ``(q, p)`` is half of a Braitenberg / light-following pair.

    It is when slot ``q`` hands over on its own percept ``p`` to a slot ``q'`` of the other
    behaviour of :data:`pfsm.ratemodel.PAIR_BEHAVIORS`, which hands straight back on ``p``:
    the robot then alternates the two every control step, and a rate model with pair rates
    steps the state by them (:func:`product_matrix`).  Shapes as :func:`switches`.
    """
    from pfsm.ratemodel import PAIR_BEHAVIORS

    nq = np.asarray(next_state)
    B = np.asarray(behaviors)
    back, other = _handover(nq, B)
    mine = np.broadcast_to(B[..., :, None], nq.shape)
    lo, hi = min(PAIR_BEHAVIORS), max(PAIR_BEHAVIORS)
    both = ((mine == lo) & (other == hi)) | ((mine == hi) & (other == lo))
    moves = nq != np.indices(nq.shape, sparse=True)[-2]  # q hands over at all
    return both & back & moves


def pair_percept_kernel(params: MicroParams) -> np.ndarray | None:
    """``(n, n)`` read-only: one step of a Braitenberg / light-following pair over the model's
    percepts (:meth:`pfsm.ratemodel.RateModel.pair_percept_kernel`), computed once per
    parameter set; None when the parameters have no pair rates."""
    rm = params.rates
    if rm is None or rm.pair_rates is None:
        return None
    return _cached(params, "_pair_percept_kernel",
                   lambda p: np.ascontiguousarray(p.rates.pair_percept_kernel(p.dt_s)))


def product_matrix(next_state: np.ndarray, behaviors: Sequence[int], kernels: np.ndarray,
                   on_switch: np.ndarray | None = None, *,
                   switched: np.ndarray | None = None,
                   pair: np.ndarray | None = None, by_slot: bool = False) -> np.ndarray:
    """The product matrix of an FSM over every state ``(q, p)``, reachable or not.

    From ``q * n + p`` the behaviour of ``q`` moves the percept to ``p'`` and the FSM then
    switches to ``q' = next_state[q, p']``: ``M[q n + p, q' n + p''] = K_b[p, p']`` with
    ``p'' = on_switch[p']`` (same percept, context "switched") when that puts another behaviour
    into the stay (:func:`switches`) and ``p'' = p'`` otherwise.

    Parameters
    ----------
    next_state : ndarray, shape (N_S, n), int
        The slot after ``q`` reads percept ``p`` (:func:`pfsm.chain.next_state_table`).
    behaviors : sequence of int, length N_S
        Behaviour id (1..3) of each slot.
    kernels : ndarray, shape (3, n, n)
        Per-behaviour percept kernels (:func:`percept_kernels`, or derivatives of them).
    on_switch : ndarray, shape (n,), optional
        The space's :attr:`~pfsm.percepts.PerceptSpace.on_switch` (identity by default).
    switched : ndarray, shape (3, n, n), optional
        ``switch_kernels(kernels, on_switch)`` when the caller has it already
        (:func:`switched_percept_kernels`); ``on_switch`` then serves ``pair`` only.
    pair : ndarray, shape (n, n), optional
        The step of a Braitenberg / light-following pair (:func:`pair_percept_kernel`, or a
        derivative of it): the rows of :func:`paired` states step by it instead of by their
        slot's behaviour.  None: every state steps by its slot's behaviour.
    by_slot : bool
        ``kernels`` and ``switched`` are ``(N_S, n, n)``, one per slot (and ``pair``
        ``(N_S, n, n)`` too), for slots of one behaviour that run with different parameters.

    Returns
    -------
    ndarray, shape (N_S * n, N_S * n)
    """
    n_s, n = next_state.shape
    B = np.asarray(behaviors)
    if switched is not None:
        sw = switched
    else:
        sw = kernels if on_switch is None else switch_kernels(kernels, on_switch)
    M = np.zeros((n_s * n, n_s * n))
    rows = np.arange(n)[:, None]
    cols_p = np.arange(n)
    switch = switches(next_state, B)
    pairs = None
    if pair is not None:
        pairs = paired(next_state, B)
        stack = pair if by_slot else pair[None]
        pair_sw = stack if on_switch is None else switch_kernels(stack, on_switch)
    for q in range(n_s):
        # the FSM's choice depends on what a percept shows, which a switch does not change, so
        # each column is reached from one slot only: plain assignment is exact
        cols = next_state[q] * n + cols_p
        i = q if by_slot else B[q] - 1
        K, Ksw = kernels[i], sw[i]
        if pairs is not None and pairs[q].any():
            j = q if by_slot else 0
            K = np.where(pairs[q][:, None], pair[j] if by_slot else pair, K)
            Ksw = np.where(pairs[q][:, None], pair_sw[j], Ksw)
        M[q * n + rows, cols[None, :]] = np.where(switch[q][None, :], Ksw, K)
    return M


def initial_distribution(next_state: np.ndarray, P_i: Sequence[float], start: int,
                         start_percepts: np.ndarray = START_PERCEPTS) -> np.ndarray:
    """The distribution over every ``(q, p)`` before the first step.

    The start percept is ``start_percepts[i]`` with probability ``P_i[i]`` (by default one per
    floor, nothing in range, the start context), and the FSM in slot ``start`` evaluates its
    transitions once on it; a start keeps its context whatever behaviour that first
    evaluation picks.

    Parameters
    ----------
    next_state : ndarray, shape (N_S, n), int
        The FSM's next-slot table.
    P_i : sequence of float
        Initial floor probabilities (GF, BF, WF), or the probabilities of
        :func:`start_states`.
    start : int
        The FSM's initial slot.
    start_percepts : ndarray, int
        The start percept of each floor (:meth:`~pfsm.percepts.PerceptSpace.start_percepts`),
        or the percepts of :func:`start_states`.

    Returns
    -------
    ndarray, shape (N_S * n,)
    """
    n = next_state.shape[1]
    x0 = np.zeros(next_state.shape[0] * n)
    for f, prob in enumerate(P_i):
        p = int(start_percepts[f])
        x0[next_state[start, p] * n + p] += prob
    return x0


def start_states(params: MicroParams, P_i: Sequence[float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(percepts (k,), probabilities (k,))`` of a run's start: the floor from ``P_i`` (the
    parameters' by default; any vector, as a derivative direction), nothing in range, except
    under a rate model whose parameters say what a start already has in range
    (:attr:`~pfsm.params.MicroParams.start_range`) at the guards' sensing distance.  Pass them
    to :func:`initial_distribution` as ``P_i`` and ``start_percepts``."""
    P_i = np.asarray(params.P_i if P_i is None else P_i, dtype=float)
    space = params.space
    sr = params.start_range
    if params.rates is None or sr is None or params.guards is None:
        return space.start_percepts(), P_i
    share = sr.collision_shares(params.guards.sensing_m)  # (3, 5) P(c | f)
    percepts, probs = [], []
    for f in range(len(FLOORS)):
        for c in np.flatnonzero(share[f] > 0):
            percepts.append(space.start_percept(f, int(c)))
            probs.append(P_i[f] * share[f, c])
    return np.array(percepts), np.array(probs)


def step_cost_terms(params: MicroParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three factors of eq. 1's step cost ``r = (1 - sigma_mv (1 - sigma_oa)) sigma_F``.

    Returns
    -------
    sigma_mv : ndarray, shape (3, 5)
        ``[b - 1, c]``: ``v^b / V_max``, 0 in a collision state (OC, WC); 0 for stop.
    sigma_oa : ndarray, shape (5,)
        ``[c]``: proximity, 0 in NO, ``params.sigma_oa_sensing`` in OS/WS, 1 (touching) in OC/WC.
    sigma_F : ndarray, shape (3, 2)
        ``[f, m]``: 1 before black was seen, then 0.5, and 0 on white (done).
    """
    c = np.arange(len(COLLISIONS))
    colliding = np.isin(c, sorted(COLLIDING))
    sensing = np.isin(c, sorted(SENSING))
    sigma_mv = np.where(colliding[None, :], 0.0, params.speed_array[:, None] / params.V_max_m_s)
    sigma_oa = np.select([c == NO, sensing], [0.0, params.sigma_oa_sensing], 1.0)
    f = np.arange(len(FLOORS))[:, None]
    m = np.arange(2)[None, :]
    sigma_F = np.where(m == 1, np.where(f == WF, 0.0, 0.5), 1.0)
    return sigma_mv, sigma_oa, sigma_F


def step_cost_table(params: MicroParams) -> np.ndarray:
    """``(3, 3, 5, 2)`` read-only: eq. 1's step cost ``r[b - 1, f, c, m]``.

    ``r = (1 - sigma_mv (1 - sigma_oa)) sigma_F`` (:func:`step_cost_terms`), so a collision step
    costs ``sigma_F``; a calibrated rate model may carry its own table instead, the mean step
    cost the logs show in each cell.  Both microscopic paths read this one table: the chain as
    a state reward, the Monte-Carlo simulation per run state.
    """

    def build(p: MicroParams) -> np.ndarray:
        sigma_mv, sigma_oa, sigma_F = step_cost_terms(p)
        table = ((1.0 - sigma_mv[:, None, :, None] * (1.0 - sigma_oa[None, None, :, None]))
                 * sigma_F[None, :, None, :])
        if p.rates is not None and p.rates.step_cost is not None:
            # calibrated: the mean step cost the logs show in a cell, where they show enough
            table = np.where(np.isnan(p.rates.step_cost), table, p.rates.step_cost)
        return table

    return _cached(params, "_step_cost_table", build)


def state_reward(behavior: np.ndarray, f: np.ndarray, c: np.ndarray, m: np.ndarray,
                 params: MicroParams) -> np.ndarray:
    """:func:`step_cost_table` read at states: all arrays broadcast, ``behavior`` holds ids 1..3."""
    return step_cost_table(params)[np.asarray(behavior) - 1, f, c, m]
