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
