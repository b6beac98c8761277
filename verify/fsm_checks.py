"""Structural checks on the FSM graph, against every consistent percept (scope ``"fsm"``).

Everything here is exact and discrete: it asks which transitions can fire on which percepts, never
how likely they are.  The FSM in slot ``q`` tries the transitions of ``q`` in vector order and the
**first** whose conditions all hold on the percept ``(f, c, m)`` fires (``docs/microscopic-model.md``,
"State and step").  What a condition means on a percept is read from
:data:`pfsm.percepts.CONDITION_TABLE` and the percepts from :func:`pfsm.percepts.percepts`, so the
checks and the product chain share one meaning.  Only the grammar is needed.

One function per kind of finding, each taking the :class:`FsmView` of the FSM:

=============================  ==============================
kind                           function
=============================  ==============================
``unsatisfiable_transition``   :func:`unsatisfiable_transitions`
``shadowed_transition``        :func:`shadowed_transitions`
``self_loop``                  :func:`self_loops`
``always_firing``              :func:`always_firing`
``unreachable_state``          :func:`unreachable_states`
``chattering``                 :func:`chattering`
``sink``                       :func:`sinks`
=============================  ==============================

:func:`fsm_findings` runs them all.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np

from pfsm.grammar import BEHAVIORS, Fsm
from pfsm.percepts import BF, CONDITION_TABLE, percepts
from verify.findings import (
    Finding,
    Percept,
    condition_ids,
    guards_text,
    is_done,
    percepts_text,
    state_text,
    transition_text,
)

__all__ = [
    "FiringTable",
    "firing_table",
    "FsmView",
    "fsm_view",
    "chattering_cycles",
    "sink_severity",
    "unsatisfiable_transitions",
    "shadowed_transitions",
    "self_loops",
    "always_firing",
    "unreachable_states",
    "chattering",
    "sinks",
    "fsm_findings",
]


# --------------------------------------------------------------------------- firing table


@dataclass(frozen=True)
class FiringTable:
    """Which transition fires on which percept.

    Attributes
    ----------
    percepts : tuple of (f, c, m)
        The consistent percepts, ``n_p`` of them, in :func:`pfsm.percepts.percepts` order.
    holds : ndarray, shape (n_t, n_p), bool
        Whether all conditions of transition ``t`` hold on percept ``p``.
    fires : ndarray, shape (n_t, n_p), bool
        Whether ``t`` is the first transition of its source that holds on ``p`` (so it fires).
    next_state : ndarray, shape (n_s, n_p), int
        The slot after the FSM in slot ``q`` reads percept ``p``.
    firing : ndarray, shape (n_s, n_p), int
        The transition that fires in slot ``q`` on ``p``, ``-1`` when none does.
    """

    percepts: tuple[Percept, ...]
    holds: np.ndarray
    fires: np.ndarray
    next_state: np.ndarray
    firing: np.ndarray

    def index(self, p: Percept) -> int:
        return self.percepts.index(tuple(int(x) for x in p))

    def fire_percepts(self, t: int) -> list[Percept]:
        return [p for p, ok in zip(self.percepts, self.fires[t]) if ok]


def _holds_on(conditions: Sequence[int], ps: Sequence[Percept]) -> np.ndarray:
    idx = np.asarray(ps, dtype=np.int64).reshape(-1, 3)
    out = np.ones(len(ps), dtype=bool)
    for cid in conditions:
        out &= CONDITION_TABLE[cid, idx[:, 0], idx[:, 1], idx[:, 2]]
    return out


def firing_table(fsm: Fsm) -> FiringTable:
    """Evaluate every transition of ``fsm`` on every consistent percept."""
    ps = tuple(percepts())
    n_t, n_s, n_p = len(fsm.transitions), fsm.shape.n_states, len(ps)
    holds = np.zeros((n_t, n_p), dtype=bool)
    for tr in fsm.transitions:
        holds[tr.index] = _holds_on([g.id for g in tr.conditions], ps)
    fires = np.zeros_like(holds)
    next_state = np.tile(np.arange(n_s)[:, None], (1, n_p))
    firing = np.full((n_s, n_p), -1, dtype=np.int64)
    for q in range(n_s):
        taken = np.zeros(n_p, dtype=bool)
        for tr in fsm.transitions_from(q):
            fires[tr.index] = holds[tr.index] & ~taken
            next_state[q, fires[tr.index]] = tr.destination
            firing[q, fires[tr.index]] = tr.index
            taken |= holds[tr.index]
    for a in (holds, fires, next_state, firing):
        a.setflags(write=False)
    return FiringTable(ps, holds, fires, next_state, firing)


# --------------------------------------------------------------------------- the FSM graph


@dataclass(frozen=True, eq=False)
class FsmView:
    """What the FSM checks read: the FSM, its firing table and its graph of moves.

    Attributes
    ----------
    fsm : Fsm
    table : FiringTable
    moves : networkx.MultiDiGraph
        Slots, and one edge per transition that can fire and changes the slot (key: its index).
    reachable : frozenset of int
        Slots reachable from the initial slot along ``moves``.
    """

    fsm: Fsm
    table: FiringTable
    moves: nx.MultiDiGraph
    reachable: frozenset[int]


def fsm_view(fsm: Fsm) -> FsmView:
    """The :class:`FsmView` of ``fsm``."""
    table = firing_table(fsm)
    g = nx.MultiDiGraph()
    g.add_nodes_from(range(fsm.shape.n_states))
    for tr in fsm.transitions:
        if tr.destination != tr.source and table.fires[tr.index].any():
            g.add_edge(tr.source, tr.destination, key=tr.index)
    reachable = frozenset(nx.descendants(g, fsm.initial_state) | {fsm.initial_state})
    return FsmView(fsm, table, g, reachable)


def chattering_cycles(view: FsmView, allowed: np.ndarray | None = None
                      ) -> dict[tuple[int, ...], list[int]]:
    """Cycles of slots on one percept: ``{transition cycle: [percept indices]}``.

    On a fixed percept every slot has one successor, so the slots form a functional graph whose
    cycles are found by walking from each slot.  ``allowed[q, p]`` (optional, ``(n_s, n_p)``
    bool) keeps only the cycles whose every ``(q, p)`` is allowed (for example reachable in the
    chain).  A cycle is keyed by its transitions, rotated to start at the smallest index.
    """
    table = view.table
    cycles: dict[tuple[int, ...], list[int]] = {}
    n_s = view.fsm.shape.n_states
    for p in range(len(table.percepts)):
        nxt = table.next_state[:, p]
        seen_cycles = set()
        for start in range(n_s):
            path, pos = [], {}
            q = start
            while q not in pos:
                pos[q] = len(path)
                path.append(q)
                q = int(nxt[q])
            cyc = path[pos[q]:]
            if len(cyc) < 2:  # a fixed point is no chattering
                continue
            if allowed is not None and not all(allowed[s, p] for s in cyc):
                continue
            ts = tuple(int(table.firing[s, p]) for s in cyc)
            k = ts.index(min(ts))
            key = ts[k:] + ts[:k]
            if key in seen_cycles:
                continue
            seen_cycles.add(key)
            cycles.setdefault(key, []).append(p)
    return cycles


def sink_severity(fsm: Fsm, q: int, entries: Sequence[Percept]) -> tuple[str, str]:
    """Severity of a sink at slot ``q`` entered on ``entries``, and why (a clause).

    A stop entered only once the task is done is intended (info); a stop entered earlier ends
    the run before the task is done (error); any other sink keeps a behaviour running (warning).
    """
    b = BEHAVIORS[fsm.states[q].behavior]
    on_done = bool(entries) and all(is_done(p) for p in entries)
    if b.short == "SP" and on_done:
        return "info", ("it is only entered on white floor after black: the robot stops once the "
                        "task is done, as intended")
    if b.short == "SP":
        bad = [p for p in entries if not is_done(p)]
        return "error", ("the robot stops for good, and it can get there before the task is done "
                         f"(for example on {percepts_text(bad, 2)})")
    if on_done:
        return "warning", (f"it is only entered once the task is done, but the robot keeps running "
                           f"{b.name} for the rest of the run")
    return "warning", f"once there, the robot runs {b.name} for the rest of the run"


def _unsat_core(conditions: Sequence[int]) -> tuple[int, ...]:
    """A smallest subset of ``conditions`` that no consistent percept satisfies."""
    ps = percepts()
    uniq = sorted(set(conditions))
    for k in range(1, len(uniq) + 1):
        for sub in itertools.combinations(uniq, k):
            if not _holds_on(sub, ps).any():
                return sub
    return tuple(uniq)


def _entry_percepts(view: FsmView, q: int) -> list[Percept]:
    """Percepts on which slot ``q`` can be entered (first percepts for the initial slot)."""
    fsm, table = view.fsm, view.table
    idx = np.zeros(len(table.percepts), dtype=bool)
    for tr in fsm.transitions:
        if tr.destination == q and tr.source != q:
            idx |= table.fires[tr.index]
    ps = [p for p, ok in zip(table.percepts, idx) if ok]
    if q == fsm.initial_state:
        # first percept: any floor, nothing in range, black seen only when starting on black
        ps += [p for p in table.percepts if p[1] == 0 and p[2] == int(p[0] == BF) and p not in ps]
    return ps


# --------------------------------------------------------------------------- one check per kind


def unsatisfiable_transitions(view: FsmView) -> list[Finding]:
    """``unsatisfiable_transition``: a transition whose conditions hold on no percept; the
    message names a smallest clashing subset."""
    fsm, table = view.fsm, view.table
    out = []
    for tr in fsm.transitions:
        t = tr.index
        if table.holds[t].any():
            continue
        core = _unsat_core([g.id for g in tr.conditions])
        out.append(Finding(
            "unsatisfiable_transition", "warning",
            f"{transition_text(fsm, t)} never fires: {guards_text(core)} cannot hold "
            "together on any percept",
            states=(tr.source, tr.destination), transitions=(t,), conditions=core,
        ))
    return out


def shadowed_transitions(view: FsmView) -> list[Finding]:
    """``shadowed_transition``: a satisfiable transition that never fires because on every
    percept it holds on an earlier transition of its source fires first."""
    fsm, table = view.fsm, view.table
    out = []
    for tr in fsm.transitions:
        t = tr.index
        if not table.holds[t].any() or table.fires[t].any():
            continue
        earlier = [
            e.index for e in fsm.transitions_from(tr.source)
            if e.index < t and (table.holds[e.index] & table.holds[t]).any()
        ]
        out.append(Finding(
            "shadowed_transition", "warning",
            f"{transition_text(fsm, t)} never fires: whenever its conditions hold, earlier "
            + ("transition " if len(earlier) == 1 else "transitions ")
            + ", ".join(map(str, earlier)) + f" of state {tr.source} fire"
            + ("s" if len(earlier) == 1 else "") + " first",
            states=(tr.source, tr.destination), transitions=(t, *earlier),
            conditions=condition_ids(tr),
        ))
    return out


def self_loops(view: FsmView) -> list[Finding]:
    """``self_loop``: a transition that fires and leads back to its source; it names the later
    transitions it keeps from firing."""
    fsm, table = view.fsm, view.table
    out = []
    for tr in fsm.transitions:
        t = tr.index
        if tr.destination != tr.source or not table.fires[t].any():
            continue
        later = [e.index for e in fsm.transitions_from(tr.source) if e.index > t
                 and (table.holds[e.index] & table.fires[t]).any()]
        blocks = (f"; it keeps transition{'s' if len(later) > 1 else ''} "
                  f"{', '.join(map(str, later))} from firing on those percepts") if later else ""
        out.append(Finding(
            "self_loop", "info",
            f"{transition_text(fsm, t)} leads back to state {tr.source} and changes "
            f"nothing{blocks}",
            states=(tr.source,), transitions=(t, *later), conditions=condition_ids(tr),
        ))
    return out


def always_firing(view: FsmView) -> list[Finding]:
    """``always_firing``: a slot left on every percept, by one transition or several together."""
    fsm, table = view.fsm, view.table
    out = []
    n_p = len(table.percepts)
    for q in range(fsm.shape.n_states):
        leaves = table.next_state[q] != q
        if n_p == 0 or not leaves.all():
            continue
        ts = sorted({int(t) for t in table.firing[q]})
        conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
        if len(ts) == 1:
            what = f"{transition_text(fsm, ts[0])} fires on every percept"
        else:
            what = ("transitions " + ", ".join(map(str, ts))
                    + f" together fire on every percept ({'; '.join(transition_text(fsm, t) for t in ts)})")
        b = BEHAVIORS[fsm.states[q].behavior].short
        out.append(Finding(
            "always_firing", "warning",
            f"{what}: {state_text(fsm, q)} is left at the first step after it is entered, so "
            f"{b} never runs for more than one step at a time",
            states=(q,), transitions=tuple(ts), conditions=conds,
        ))
    return out


def unreachable_states(view: FsmView) -> list[Finding]:
    """``unreachable_state`` in the FSM graph: no transition that can fire leads to the slot
    from the initial one."""
    fsm = view.fsm
    return [
        Finding(
            "unreachable_state", "warning",
            f"{state_text(fsm, q)} is unreachable in the FSM graph: no transition that can "
            f"fire leads to it from the initial state {fsm.initial_state}, so its behaviour "
            "never runs",
            states=(q,),
        )
        for q in range(fsm.shape.n_states) if q not in view.reachable
    ]


def chattering(view: FsmView) -> list[Finding]:
    """``chattering``: a cycle of transitions that all fire on one percept (warning; the chain
    checks tell whether the robot gets there)."""
    fsm, table = view.fsm, view.table
    out = []
    for ts, ps in sorted(chattering_cycles(view).items()):
        states = tuple(fsm.transitions[t].source for t in ts)
        loop = " -> ".join(map(str, (*states, states[0])))
        plist = [table.percepts[p] for p in ps]
        conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
        out.append(Finding(
            "chattering", "warning",
            f"states {loop} chatter: transitions {', '.join(map(str, ts))} "
            f"({'; '.join(transition_text(fsm, t) for t in ts)}) all fire on "
            f"{len(plist)} percept{'s' if len(plist) > 1 else ''} ({percepts_text(plist)}), so "
            "the FSM flips state every step while the percept stays the same",
            states=states, transitions=ts, conditions=conds, percepts=tuple(plist),
        ))
    return out


def sinks(view: FsmView) -> list[Finding]:
    """``sink`` in the FSM graph: a reachable slot none of whose transitions can fire and lead
    elsewhere; the severity is :func:`sink_severity`'s."""
    fsm, table = view.fsm, view.table
    out = []
    for q in sorted(view.reachable):
        if view.moves.out_degree(q) > 0:
            continue
        severity, why = sink_severity(fsm, q, _entry_percepts(view, q))
        ts = tuple(tr.index for tr in fsm.transitions if tr.destination == q and tr.source != q
                   and table.fires[tr.index].any())
        conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
        out.append(Finding(
            "sink", severity,
            f"{state_text(fsm, q)} cannot be left (none of its transitions can fire and lead "
            f"elsewhere): {why}",
            states=(q,), transitions=ts, conditions=conds,
        ))
    return out


def fsm_findings(fsm: Fsm) -> list[Finding]:
    """Findings on the FSM graph against every consistent percept.

    Parameters
    ----------
    fsm : Fsm
        The decoded FSM.

    Returns
    -------
    list of Finding
        Scope ``"fsm"``: the findings on single transitions in transition order (each
        transition is at most one of unsatisfiable, shadowed or a self-loop), then
        ``always_firing``, ``unreachable_state``, ``chattering`` and ``sink`` findings.
    """
    view = fsm_view(fsm)
    per_transition = sorted(
        unsatisfiable_transitions(view) + shadowed_transitions(view) + self_loops(view),
        key=lambda f: f.transitions[0],
    )
    return (per_transition + always_firing(view) + unreachable_states(view) + chattering(view)
            + sinks(view))
