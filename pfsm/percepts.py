"""Perceptual states of the microscopic model and what each condition of Table II means on them.

A percept is ``(f, c, m)``: floor colour ``f`` (GF, BF, WF), collision state ``c`` (NO, OS, OC,
WS, WC) and ``m``, whether black floor was seen so far.  Both the product chain and the
structural checks read conditions through :data:`CONDITION_TABLE`, so their meaning is written
once.  The thresholds of the conditions only matter in the submicroscopic model.

The microscopic model indexes percepts ``p = (f * 5 + c) * 2 + m`` (:func:`percept_index`, 30 of
them); :data:`P_FLOOR`, :data:`P_COLL` and :data:`P_SEEN` give the coordinates of every index.
"""

from __future__ import annotations

import numpy as np

from pfsm.grammar import CONDITIONS

__all__ = [
    "FLOORS",
    "COLLISIONS",
    "GF",
    "BF",
    "WF",
    "NO",
    "OS",
    "OC",
    "WS",
    "WC",
    "SENSING",
    "COLLIDING",
    "IN_RANGE",
    "CONDITION_TABLE",
    "N_PERCEPTS",
    "P_FLOOR",
    "P_COLL",
    "P_SEEN",
    "CONDITIONS_BY_PERCEPT",
    "percept_index",
    "percepts",
    "PerceptSpace",
    "PAPER_SPACE",
]

FLOORS = ("GF", "BF", "WF")
COLLISIONS = ("NO", "OS", "OC", "WS", "WC")
GF, BF, WF = range(3)
NO, OS, OC, WS, WC = range(5)

SENSING = frozenset({OS, WS})
COLLIDING = frozenset({OC, WC})
#: Walls and obstacles both show on the infrared ring, so both count as "in range".
IN_RANGE = frozenset({OS, OC, WS, WC})


def _build_table() -> np.ndarray:
    """``table[cond, f, c, m]``: does condition ``cond`` hold on percept ``(f, c, m)``?"""
    n = max(CONDITIONS.ids) + 1
    table = np.zeros((n, len(FLOORS), len(COLLISIONS), 2), dtype=bool)
    f = np.arange(3)[:, None, None]
    c = np.arange(5)[None, :, None]
    m = np.arange(2)[None, None, :]
    shape = table.shape[1:]
    in_range = np.isin(c, list(IN_RANGE))
    table[0] = True
    table[1] = np.broadcast_to(f == GF, shape)
    table[2] = np.broadcast_to(f == WF, shape)
    table[3] = np.broadcast_to(in_range, shape)
    table[4] = np.broadcast_to(~in_range, shape)
    table[5] = np.broadcast_to(f == BF, shape)
    table[6] = np.broadcast_to(m == 1, shape)
    table.setflags(write=False)
    return table


CONDITION_TABLE = _build_table()

N_PERCEPTS = len(FLOORS) * len(COLLISIONS) * 2
_P = np.arange(N_PERCEPTS)
#: ``(30,)`` floor, collision state and black-seen flag of every percept index.
P_FLOOR, P_COLL, P_SEEN = _P // 10, (_P // 2) % 5, _P % 2
#: ``(n_conditions, 30)``: :data:`CONDITION_TABLE` over percept indices.
CONDITIONS_BY_PERCEPT = CONDITION_TABLE.reshape(CONDITION_TABLE.shape[0], N_PERCEPTS)
for _a in (P_FLOOR, P_COLL, P_SEEN):  # shared by every module that indexes percepts
    _a.setflags(write=False)
del _a


def percept_index(f: int, c: int, m: int) -> int:
    """Index of percept ``(f, c, m)`` in ``0..29``."""
    return (f * 5 + c) * 2 + m


def percepts() -> list[tuple[int, int, int]]:
    """The percepts ``(f, c, m)`` that can occur (black floor implies black seen), 25 of them."""
    return [(f, c, m) for f in range(3) for c in range(5) for m in range(2) if not (f == BF and m == 0)]


# --------------------------------------------------------------------------- percept spaces


class PerceptSpace:
    """The percepts a microscopic model moves between: observable ``(f, c, m)`` plus hidden ones.

    A model's perceptual state ``s`` (``0..S-1``) has an observable floor and collision state
    (``obs_f[s]``, ``obs_c[s]``); several ``s`` may share them (a hidden phase, such as a
    contact that will not end, is its own ``s``).  A context ``e`` (``0..E-1``) records how the
    current collision stay began (e.g. the active behaviour entered it, was switched on during
    it, or it began at the start), and ``m`` is black seen so far.  Percepts are indexed
    ``p = (e * S + s) * 2 + m``; the FSM reads only ``(f, c, m)``.

    The paper's model is the space with ``S = 15`` (``s = f * 5 + c``) and one context, whose
    index is exactly :func:`percept_index`.

    Parameters
    ----------
    obs_f, obs_c : sequence of int, length S
        Observable floor and collision state of every perceptual state.
    state_names : sequence of str, length S
        Words for every perceptual state (``"GF OC"``, ``"GF OC (stuck)"``).
    contexts : sequence of str, length E
        Names of the contexts; one empty name for a model without contexts.
    switched : int or None
        The context a behaviour switch sets (None without contexts).
    start_context : int
        The context of the start.
    lag_of : sequence of int, length S, optional
        For a hidden state "centre behind" (the four ground sensors have read black, the
        robot's centre, which the cost reads, has not been on black yet), the index of the
        state it copies; -1 for every other state (the default).  The FSM reads such a state
        as the state it copies, with black seen; the cost reads black as not seen.
    """

    def __init__(self, obs_f, obs_c, state_names, contexts=("",), switched=None,
                 start_context=0, lag_of=None):
        self.obs_f = np.asarray(obs_f, dtype=np.int64)
        self.obs_c = np.asarray(obs_c, dtype=np.int64)
        self.state_names = tuple(state_names)
        self.contexts = tuple(contexts)
        self.switched = switched
        self.start_context = int(start_context)
        S, E = self.obs_f.size, len(self.contexts)
        if self.obs_c.size != S or len(self.state_names) != S:
            raise ValueError("obs_f, obs_c and state_names need one entry per perceptual state")
        self.lag_of = np.full(S, -1, dtype=np.int64) if lag_of is None \
            else np.asarray(lag_of, dtype=np.int64)
        if self.lag_of.size != S or (self.lag_of >= S).any() or (self.lag_of < -1).any():
            raise ValueError("lag_of needs one entry per perceptual state: -1 or a state index")
        copied = self.lag_of[self.lag_of >= 0]
        if (self.lag_of[copied] >= 0).any() or len(set(copied.tolist())) != copied.size or \
                (self.obs_f[copied] != self.obs_f[self.lag_of >= 0]).any() or \
                (self.obs_c[copied] != self.obs_c[self.lag_of >= 0]).any():
            raise ValueError("a 'centre behind' state copies one other state, at most once, "
                             "and shows what it shows")
        #: ``(S,)`` whether a state is a "centre behind" copy
        self.lag = self.lag_of >= 0
        #: ``(S,)`` the "centre behind" copy of every state (-1: none)
        self.lag_copy = np.full(S, -1, dtype=np.int64)
        self.lag_copy[copied] = np.flatnonzero(self.lag)
        #: ``(S,)`` landing on the state sets black seen (black floor, or sensors on black)
        self.sets_seen = (self.obs_f == BF) | self.lag
        self.n_states, self.n_contexts = S, E
        self.n = S * E * 2
        p = np.arange(self.n)
        z = p // 2
        #: ``(n,)`` coordinates of every percept index
        self.floor = self.obs_f[z % S]
        self.collision = self.obs_c[z % S]
        self.seen = p % 2
        self.state = z % S
        #: ``(n,)`` black seen as the cost reads it (under the centre): not in a lag copy
        self.cost_seen = self.seen & ~self.lag[self.state]
        self.context = z // S
        #: ``(n,)`` the paper-space index (:func:`percept_index`) of every percept
        self.observable = (self.floor * 5 + self.collision) * 2 + self.seen
        #: ``(n_conditions, n)`` what each condition reads on every percept
        self.conditions = CONDITIONS_BY_PERCEPT[:, self.observable]
        #: ``(n,)`` black floor implies black seen
        self.consistent = ~((self.floor == BF) & (self.seen == 0))
        #: ``(n,)`` the percept after a behaviour switch: same state, context ``switched``
        if switched is None:
            self.on_switch = p.copy()
        else:
            self.on_switch = (switched * S + self.state) * 2 + self.seen
        for a in (self.floor, self.collision, self.seen, self.state, self.context,
                  self.observable, self.conditions, self.consistent, self.on_switch,
                  self.lag_of, self.lag, self.lag_copy, self.sets_seen, self.cost_seen):
            a.setflags(write=False)

    @property
    def has_contexts(self) -> bool:
        return self.switched is not None

    @property
    def has_lag(self) -> bool:
        """Whether the space holds "centre behind" copies."""
        return bool(self.lag.any())

    def index(self, s: int, m: int, e: int = 0) -> int:
        """Percept index of perceptual state ``s``, black seen ``m``, context ``e``."""
        return (e * self.n_states + s) * 2 + m

    def start_percepts(self) -> np.ndarray:
        """``(3,)`` read-only: the percept of a start on each floor (nothing in range, start
        context); computed once, every chain build asks for it."""
        hit = self.__dict__.get("_start_percepts")
        if hit is None:
            hit = np.array([self.start_percept(f, NO) for f in range(len(FLOORS))])
            hit.setflags(write=False)
            self.__dict__["_start_percepts"] = hit
        return hit

    def start_percept(self, f: int, c: int) -> int:
        """The percept of a start on floor ``f`` in collision state ``c`` (the plain state,
        start context, black seen when it starts on black)."""
        return self.index(self.plain_state(f, c), int(f == BF), self.start_context)

    def plain_state(self, f: int, c: int) -> int:
        """The perceptual state showing floor ``f`` and collision ``c`` (the first such: not
        a hidden phase or a "centre behind" copy)."""
        return int(np.flatnonzero((self.obs_f == f) & (self.obs_c == c))[0])

    def name(self, p: int) -> str:
        """``"GF NO m0"``, with the hidden state and context when the space has them."""
        s, e = int(self.state[p]), int(self.context[p])
        text = f"{self.state_names[s]} m{int(self.seen[p])}"
        if self.contexts[e]:
            text += f" [{self.contexts[e]}]"
        return text


#: The paper's percepts: ``s = f * 5 + c``, no hidden state, one context.
PAPER_SPACE = PerceptSpace([s // 5 for s in range(15)], [s % 5 for s in range(15)],
                           [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(15)])
