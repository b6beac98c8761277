"""The product DTMC of an FSM with the two perceptual PFSMs (``docs/microscopic-model.md``).

State ``X = (q, f, c, m)``: active FSM slot, floor colour, collision state, black seen so far.
One step of ``T_muM`` from ``X_k``:

1. the behaviour ``b = B[q_k]`` drives both perceptual PFSMs, one independent draw each
   (the collision draw reads the floor ``f_k`` where Table IV makes it floor-dependent);
2. ``m_{k+1} = m_k or f_{k+1} == BF``;
3. the FSM tries the transitions of ``q_k`` in vector order on ``(f_{k+1}, c_{k+1}, m_{k+1})``;
   the first whose conditions all hold (:data:`pfsm.percepts.CONDITION_TABLE`) fires.

Initial distribution: floor from ``P_i``, ``c = NO`` (or, under a rate model with a start range,
what a start sees in range at the FSM's sensing distance: :func:`pfsm.kernels.start_states`),
``m = [f == BF]``, then the FSM evaluates its transitions once from slot 0 on that percept.  The
chain holds only the reachable states.

A calibrated rate model (:mod:`pfsm.ratemodel`) replaces step 1 by its own exact step over a
richer percept space (hidden states such as a contact that will not end, and a context: how the
current collision stay began); when the FSM changes behaviour the percept moves to the context
"switched".  The FSM still reads ``(f, c, m)`` only; a "centre behind" state (the ground
sensors have read black, the centre has not) shows it black seen, while the state's ``m``, its
reward and its labels read black as not seen yet.

The full product matrix, the initial distribution and the step cost come from
:mod:`pfsm.kernels`; this module adds the FSM's next-slot table, the reduction to the reachable
states, the labels and the well-formedness check.  Product states are indexed ``q * n + p``
(percept index ``p`` of the parameters' :class:`~pfsm.percepts.PerceptSpace`, ``n = 30`` for the
paper's model) before the reduction.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from pfsm.errors import NotStochastic
from pfsm.grammar import Fsm
from pfsm.kernels import (
    initial_distribution,
    pair_percept_kernel,
    paired,
    percept_kernels,
    product_matrix,
    require_params,
    start_states,
    state_reward,
    switched_percept_kernels,
)
from pfsm.params import MicroParams
from pfsm.percepts import (
    BF,
    COLLISIONS,
    CONDITIONS_BY_PERCEPT,
    FLOORS,
    N_PERCEPTS,
    OC,
    PAPER_SPACE,
    WC,
    WF,
    PerceptSpace,
)

# percept_kernels, state_reward, N_PERCEPTS and P_FLOOR/P_COLL/P_SEEN live in pfsm.kernels and
# pfsm.percepts; synth.micro_batch still imports them through this module.
__all__ = [
    "LABELS",
    "Chain",
    "next_state_table",
    "build_chain",
    "check_chain",
]

LABELS = ("done", "black_seen", "collision")
_ATOL = 1e-12  # rounding a row sum or the initial distribution may show


def next_state_table(fsm: Fsm, space: PerceptSpace = PAPER_SPACE,
                     guards: Any = None) -> np.ndarray:
    """``(N_S, n)`` int: the slot the FSM switches to from ``q`` on percept ``p`` of ``space``.

    Transitions of ``q`` are tried in vector order; the first whose conditions all hold (on
    what the percept shows, ``(f, c, m)``) fires, otherwise the FSM stays in ``q``.  ``guards``
    (:class:`pfsm.guards.GuardSemantics`) reads each condition at its own threshold; None reads
    Table II at its default thresholds.
    """
    n_s = fsm.shape.n_states
    nq = np.repeat(np.arange(n_s)[:, None], N_PERCEPTS, axis=1)
    for q in range(n_s):
        undecided = np.ones(N_PERCEPTS, dtype=bool)
        for t in fsm.transitions_from(q):
            rows = (CONDITIONS_BY_PERCEPT[[g.id for g in t.conditions]] if guards is None
                    else guards.rows(t.conditions))
            fires = rows.all(axis=0) & undecided
            nq[q, fires] = t.destination
            undecided &= ~fires
    return nq if space is PAPER_SPACE else nq[:, space.observable]


@dataclass(frozen=True, eq=False)
class Chain:
    """The reachable product DTMC of an FSM.

    Attributes
    ----------
    fsm, params : what it was built from.
    states : ``(n, 4)`` int array of ``(q, f, c, m)`` per chain state, sorted by full index
        (``m``: black seen under the centre, which a "centre behind" state has not yet).
    P : ``(n, n)`` dense row-stochastic transition matrix (see :attr:`matrix` for sparse).
    initial : ``(n,)`` initial distribution (after the FSM's first evaluation).
    reward : ``(n,)`` state reward ``r(X)`` of eq. 1.
    labels : ``{"done", "black_seen", "collision"}`` -> ``(n,)`` bool arrays.
    percepts : ``(n,)`` percept index of every state in ``params.space`` (None: the paper's,
        read off ``states``); with a rate model, states that show the same ``(q, f, c, m)``
        differ here (hidden state, context).
    """

    fsm: Fsm
    params: MicroParams
    states: np.ndarray
    P: np.ndarray
    initial: np.ndarray
    reward: np.ndarray
    labels: dict[str, np.ndarray]
    percepts: np.ndarray | None = None

    @property
    def space(self) -> PerceptSpace:
        return self.params.space

    @property
    def percept_of(self) -> np.ndarray:
        """``(n,)`` percept index of every state (in :attr:`space`)."""
        if self.percepts is not None:
            return self.percepts
        _, f, c, m = self.states.T
        return (f * 5 + c) * 2 + m

    @property
    def fsm_states(self) -> np.ndarray:
        """``(n, 4)`` ``(q, f, c, m)`` as the FSM reads them: ``m`` is black seen by its ground
        sensors, so a "centre behind" state shows ``m = 1`` here (:attr:`states` reads the
        centre)."""
        if self.percepts is None or not self.space.has_lag:
            return self.states
        out = self.states.copy()
        out[:, 3] = self.space.seen[self.percepts]
        return out

    @property
    def n_states(self) -> int:
        return int(self.states.shape[0])

    @cached_property
    def matrix(self) -> Any:
        """The transition matrix as ``scipy.sparse.csr_matrix`` ``(n, n)``."""
        from scipy import sparse

        return sparse.csr_matrix(self.P)

    @property
    def n_transitions(self) -> int:
        return int(np.count_nonzero(self.P))

    @property
    def dt_s(self) -> float:
        return self.params.dt_s

    def state_names(self) -> list[str]:
        """``"q0 GF NO m0"`` style name of every state (a rate model adds its hidden state and
        context: ``"q0 GF OC (stuck) m1 [switched]"``)."""
        if self.percepts is None:
            return [f"q{q} {FLOORS[f]} {COLLISIONS[c]} m{m}" for q, f, c, m in self.states]
        sp = self.space
        return [f"q{q} {sp.name(p)}" for q, p in zip(self.states[:, 0], self.percepts)]

    def index_of(self, q: int, f: int, c: int, m: int) -> int | None:
        """Chain index of the first state that shows ``(q, f, c, m)``, or ``None`` if none does."""
        hit = np.flatnonzero((self.states == (q, f, c, m)).all(axis=1))
        return int(hit[0]) if hit.size else None


def build_chain(fsm: Fsm, params: MicroParams) -> Chain:
    """Build the reachable product DTMC of ``fsm`` under the microscopic parameters ``params``.

    Parameters
    ----------
    fsm : Fsm
        The FSM (its behaviours and transitions; thresholds do not matter here).
    params : MicroParams
        Microscopic parameters (:func:`pfsm.params.params_from_scenario` for the prior,
        :func:`pfsm.params.load_params` for a calibration file).

    Returns
    -------
    Chain
        The product DTMC over the reachable states ``(q, f, c, m)``.
    """
    params = require_params(params, "build_chain")
    space = params.space
    n = space.n
    nq = next_state_table(fsm, space, params.guards)
    B = np.array(fsm.behaviors)
    slots = _slot_params(params, len(B))
    if slots is None:
        M = product_matrix(nq, B, percept_kernels(params), space.on_switch,
                           switched=switched_percept_kernels(params),
                           pair=pair_percept_kernel(params) if paired(nq, B).any() else None)
    else:  # slots of one behaviour with their own parameters: one kernel per slot
        pair = None
        if paired(nq, B).any() and all(pair_percept_kernel(p) is not None for p in slots):
            pair = np.stack([pair_percept_kernel(p) for p in slots])
        M = product_matrix(nq, B, np.stack([percept_kernels(p)[b - 1] for p, b in zip(slots, B)]),
                           space.on_switch,
                           switched=np.stack([switched_percept_kernels(p)[b - 1]
                                              for p, b in zip(slots, B)]),
                           pair=pair, by_slot=True)
    starts, probs = start_states(params)
    init = initial_distribution(nq, probs, fsm.initial_state, starts)
    # Reachable states: breadth-first over the support of M, from the initial support.
    reach = init > 0
    A = M > 0
    frontier = reach
    while True:
        succ = A[frontier].any(axis=0)
        new = succ & ~reach
        if not new.any():
            break
        reach |= new
        frontier = new
    idx = np.flatnonzero(reach)
    P = M[np.ix_(idx, idx)]
    q, p = idx // n, idx % n
    # m is black seen as the cost reads it: a "centre behind" copy shows it not seen yet
    f, c, m = space.floor[p], space.collision[p], space.cost_seen[p]
    states = np.stack([q, f, c, m], axis=1)
    if slots is None:
        reward = state_reward(B[q], f, c, m, params)
    else:
        reward = np.zeros(q.size)
        for k, p in enumerate(slots):
            at = q == k
            reward[at] = state_reward(B[q[at]], f[at], c[at], m[at], p)
    labels = {
        "done": (f == WF) & (m == 1),
        "black_seen": m == 1,
        "collision": (c == OC) | (c == WC),
    }
    return Chain(fsm, params, states, P, init[idx], reward, labels,
                 None if space is PAPER_SPACE else p)


def _slot_params(params: MicroParams, n_slots: int) -> list[MicroParams] | None:
    """The parameters each slot steps by, or None when every slot steps by ``params``."""
    if params.slots is None:
        return None
    if len(params.slots) != n_slots:
        raise NotStochastic(f"parameters for {len(params.slots)} slots given to an FSM with "
                            f"{n_slots}")
    return [params if p is None else p for p in params.slots]


def check_chain(chain: Chain) -> None:
    """Check that ``chain`` is a well-formed DTMC; raise :class:`NotStochastic` if not.

    Rows sum to 1 within 1e-12, no entry is negative or non-finite, the initial distribution
    is non-negative and sums to 1, every label is a boolean array over the states and means what
    its name says (``done`` = white floor with black seen, ``black_seen`` = ``m``, ``collision``
    = OC or WC), ``done`` implies ``black_seen``, rewards lie in [0, 1], and every state is
    reachable in the sense that its ``(q, f, c, m)`` is valid and unique.
    """
    P, n = chain.P, chain.n_states
    if P.shape != (n, n):
        raise NotStochastic(f"transition matrix has shape {P.shape}; expected ({n}, {n})")
    if not np.isfinite(P).all():
        raise NotStochastic("transition matrix has non-finite entries")
    if (P < 0).any():
        i, j = np.argwhere(P < 0)[0]
        raise NotStochastic(f"negative probability {P[i, j]!r} from state {i} to {j}")
    sums = P.sum(axis=1)
    bad = np.flatnonzero(np.abs(sums - 1.0) > _ATOL)
    if bad.size:
        i = int(bad[0])
        raise NotStochastic(
            f"row {i} ({chain.state_names()[i]}) sums to {sums[i]!r}; allowed: 1 within {_ATOL:g}"
        )
    x0 = chain.initial
    if x0.shape != (n,) or (x0 < 0).any() or abs(x0.sum() - 1.0) > _ATOL:
        raise NotStochastic(f"initial distribution (sum {x0.sum()!r}) is not a distribution")
    s = chain.states
    keys = np.column_stack([s[:, 0], chain.percept_of]) if s.shape == (n, 4) else s
    if s.shape != (n, 4) or len({tuple(r) for r in keys.tolist()}) != n:
        raise NotStochastic("states must be n distinct (q, percept) rows")
    q, f, c, m = s.T
    if (q < 0).any() or (q >= chain.fsm.shape.n_states).any() or (f < 0).any() or (f > 2).any() \
            or (c < 0).any() or (c > 4).any() or ((m != 0) & (m != 1)).any():
        raise NotStochastic("a state has a coordinate out of range")
    behind = chain.space.lag[chain.space.state[chain.percept_of]]
    if ((f == BF) & (m == 0) & ~behind).any():
        raise NotStochastic("a state is on black floor with black not seen (m = 0)")
    if set(chain.labels) != set(LABELS):
        raise NotStochastic(f"labels {sorted(chain.labels)}; expected {list(LABELS)}")
    expected = {
        "done": (f == WF) & (m == 1),
        "black_seen": m == 1,
        "collision": (c == OC) | (c == WC),
    }
    for name, want in expected.items():
        got = np.asarray(chain.labels[name])
        if got.dtype != bool or got.shape != (n,) or not np.array_equal(got, want):
            raise NotStochastic(f"label {name!r} does not match its meaning on the states")
    if (chain.labels["done"] & ~chain.labels["black_seen"]).any():
        raise NotStochastic("a done state has black not seen")
    reach = x0 > 0
    frontier = reach
    while frontier.any():
        new = (P[frontier] > 0).any(axis=0) & ~reach
        reach = reach | new
        frontier = new
    if not reach.all():
        i = int(np.flatnonzero(~reach)[0])
        raise NotStochastic(f"state {i} ({chain.state_names()[i]}) is not reachable")
    r = chain.reward
    if r.shape != (n,) or not np.isfinite(r).all() or (r < 0).any() or (r > 1).any():
        raise NotStochastic("state rewards must lie in [0, 1]")
