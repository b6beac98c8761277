"""Structural findings on an FSM and on its product chain.

Everything here is exact and discrete: it asks which transitions can fire on which percepts, never
how likely they are.  The semantics are the design page's step: the FSM in slot ``q`` tries the
transitions of ``q`` in vector order and the **first** whose conditions all hold on the percept
``(f, c, m)`` fires.  What a condition means on a percept is read from
:data:`pfsm.percepts.CONDITION_TABLE` and the percepts from :func:`pfsm.percepts.percepts`, so the
checks and the product chain share one meaning.

Two scopes:

- ``"fsm"`` (:func:`fsm_findings`): the FSM graph against every consistent percept (black floor
  implies black seen).  Needs only the grammar.
- ``"chain"`` (:func:`chain_findings`): the reachable product states ``(q, f, c, m)`` of the
  microscopic chain, which also knows which percepts each behaviour can actually produce (a stop
  behaviour never changes its percept, light following never leaves white floor, ...).

Severities, lowest first: ``info`` (worth knowing, nothing to fix), ``warning`` (part of the design
does nothing, or does something odd), ``error`` (the task cannot be done, or the robot can stop for
good before it is done).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import networkx as nx
import numpy as np

from pfsm.grammar import BEHAVIORS, CONDITIONS, Fsm, Transition
from pfsm.percepts import BF, CONDITION_TABLE, FLOORS, WF, percepts

__all__ = [
    "SEVERITIES",
    "KINDS",
    "Finding",
    "FiringTable",
    "firing_table",
    "fsm_findings",
    "chain_findings",
    "structural_findings",
    "max_severity",
    "percept_text",
]

SEVERITIES = ("info", "warning", "error")

#: Every kind of finding, with what it means (the docs and the summary read this).
KINDS = {
    "unsatisfiable_transition": "its conditions can never hold together, so it never fires",
    "shadowed_transition": "every percept it holds on is taken by an earlier transition of its "
    "source, so it never fires",
    "self_loop": "it leads back to its own source: it changes nothing, but stops the later "
    "transitions of that source from being tried",
    "always_firing": "its source is left on every percept, so the source behaviour never runs "
    "for more than one step at a time",
    "unreachable_state": "no transition that can fire leads to it",
    "dead_transition": "it can fire on some percept, but on none the product chain reaches",
    "chattering": "a cycle of transitions that all fire on one percept: the FSM flips state "
    "every step without any change of what the robot perceives",
    "sink": "once active it is never left",
    "task_impossible": "no path of the product chain reaches done (white floor after black)",
    "task_can_fail": "the product chain can reach states from which done is unreachable",
}

_FLOOR_TEXT = {0: "grey floor", 1: "black floor", 2: "white floor"}
_COLLISION_TEXT = {
    0: "nothing in range",
    1: "obstacle sensed",
    2: "obstacle collision",
    3: "wall sensed",
    4: "wall collision",
}

Percept = tuple[int, int, int]


@dataclass(frozen=True)
class Finding:
    """One structural finding.

    Attributes
    ----------
    kind : str
        One of :data:`KINDS`.
    severity : str
        One of :data:`SEVERITIES`.
    message : str
        A sentence naming the states, transitions and conditions involved.
    states, transitions, conditions : tuple of int
        FSM slot indices, transition indices (vector order) and condition ids (Table II) involved.
    percepts : tuple of (f, c, m)
        Percepts the finding is about (for example the one a chattering cycle fires on).
    scope : str
        ``"fsm"`` (FSM graph over every consistent percept) or ``"chain"`` (reachable product
        chain).
    """

    kind: str
    severity: str
    message: str
    states: tuple[int, ...] = ()
    transitions: tuple[int, ...] = ()
    conditions: tuple[int, ...] = ()
    percepts: tuple[Percept, ...] = ()
    scope: str = "fsm"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown finding kind {self.kind!r}; allowed: {', '.join(KINDS)}")
        if self.severity not in SEVERITIES:
            raise ValueError(f"severity {self.severity!r}; allowed: {', '.join(SEVERITIES)}")
        if self.scope not in ("fsm", "chain"):
            raise ValueError(f"scope {self.scope!r}; allowed: fsm, chain")

    @property
    def level(self) -> int:
        """Index of the severity in :data:`SEVERITIES` (0 = info)."""
        return SEVERITIES.index(self.severity)

    def to_dict(self) -> dict[str, Any]:
        """The ``findings`` entry of ``pfsm verify --json``."""
        return {
            "kind": self.kind,
            "severity": self.severity,
            "message": self.message,
            "scope": self.scope,
            "states": list(self.states),
            "transitions": list(self.transitions),
            "conditions": list(self.conditions),
            "percepts": [
                {"floor": FLOORS[f], "collision": _COLLISION_NAMES[c], "black_seen": bool(m)}
                for f, c, m in self.percepts
            ],
        }


_COLLISION_NAMES = ("NO", "OS", "OC", "WS", "WC")


def max_severity(findings: Iterable[Finding]) -> str | None:
    """The highest severity among ``findings`` (``None`` when there are none)."""
    levels = [f.level for f in findings]
    return SEVERITIES[max(levels)] if levels else None


# --------------------------------------------------------------------------- naming


def percept_text(p: Percept) -> str:
    """``(f, c, m)`` in words, e.g. ``"grey floor, nothing in range, black not seen"``."""
    f, c, m = p
    return f"{_FLOOR_TEXT[f]}, {_COLLISION_TEXT[c]}, black {'seen' if m else 'not seen'}"


def _percepts_text(ps: Sequence[Percept], limit: int = 3) -> str:
    shown = "; ".join(f"({percept_text(p)})" for p in ps[:limit])
    more = len(ps) - limit
    return shown + (f"; and {more} more" if more > 0 else "")


def _state_text(fsm: Fsm, q: int) -> str:
    b = BEHAVIORS[fsm.states[q].behavior]
    return f"state {q} ({b.short}, {b.name})"


def _guards_text(guards: Iterable[int]) -> str:
    guards = list(dict.fromkeys(guards))  # a repeated condition reads once
    return " AND ".join(f"'{CONDITIONS[g].description}' [{g}]" for g in guards)


def _transition_text(fsm: Fsm, t: int) -> str:
    tr = fsm.transitions[t]
    return (f"transition {t} ({tr.source} -> {tr.destination}, when "
            f"{_guards_text(g.id for g in tr.conditions)})")


def _condition_ids(tr: Transition) -> tuple[int, ...]:
    return tuple(sorted({g.id for g in tr.conditions}))


def _is_done(p: Percept) -> bool:
    return p[0] == WF and p[2] == 1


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

    def hold_percepts(self, t: int) -> list[Percept]:
        return [p for p, ok in zip(self.percepts, self.holds[t]) if ok]


def _holds_on(conditions: Sequence[int], ps: Sequence[Percept]) -> np.ndarray:
    idx = np.asarray(ps, dtype=np.int64).reshape(-1, 3)
    out = np.ones(len(ps), dtype=bool)
    for cid in conditions:
        out &= CONDITION_TABLE[cid, idx[:, 0], idx[:, 1], idx[:, 2]]
    return out


def firing_table(fsm: Fsm) -> FiringTable:
    """Evaluate every transition of ``fsm`` on every consistent percept."""
    ps = tuple(percepts(consistent=True))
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


def _unsat_core(conditions: Sequence[int]) -> tuple[int, ...]:
    """A smallest subset of ``conditions`` that no consistent percept satisfies."""
    ps = percepts(consistent=True)
    uniq = sorted(set(conditions))
    for k in range(1, len(uniq) + 1):
        for sub in itertools.combinations(uniq, k):
            if not _holds_on(sub, ps).any():
                return sub
    return tuple(uniq)


def _move_graph(fsm: Fsm, table: FiringTable) -> nx.MultiDiGraph:
    """FSM graph over the transitions that can fire and change the slot."""
    g = nx.MultiDiGraph()
    g.add_nodes_from(range(fsm.shape.n_states))
    for tr in fsm.transitions:
        if tr.destination != tr.source and table.fires[tr.index].any():
            g.add_edge(tr.source, tr.destination, key=tr.index)
    return g


# --------------------------------------------------------------------------- FSM scope


def fsm_findings(fsm: Fsm) -> list[Finding]:
    """Findings on the FSM graph against every consistent percept.

    Parameters
    ----------
    fsm : Fsm
        The decoded FSM.

    Returns
    -------
    list of Finding
        Ordered by kind then by state / transition index; scope ``"fsm"``.
    """
    table = firing_table(fsm)
    out: list[Finding] = []
    out += _transition_findings(fsm, table)
    out += _always_firing(fsm, table)
    graph = _move_graph(fsm, table)
    reachable = nx.descendants(graph, fsm.initial_state) | {fsm.initial_state}
    for q in range(fsm.shape.n_states):
        if q not in reachable:
            out.append(Finding(
                "unreachable_state", "warning",
                f"{_state_text(fsm, q)} is unreachable in the FSM graph: no transition that can "
                f"fire leads to it from the initial state {fsm.initial_state}, so its behaviour "
                "never runs",
                states=(q,),
            ))
    out += _chattering(fsm, table)
    out += _sinks(fsm, table, graph, reachable)
    return out


def _transition_findings(fsm: Fsm, table: FiringTable) -> list[Finding]:
    out = []
    for tr in fsm.transitions:
        t = tr.index
        conds = _condition_ids(tr)
        if not table.holds[t].any():
            core = _unsat_core([g.id for g in tr.conditions])
            out.append(Finding(
                "unsatisfiable_transition", "warning",
                f"{_transition_text(fsm, t)} never fires: {_guards_text(core)} cannot hold "
                "together on any percept",
                states=(tr.source, tr.destination), transitions=(t,), conditions=core,
            ))
        elif not table.fires[t].any():
            earlier = [
                e.index for e in fsm.transitions_from(tr.source)
                if e.index < t and (table.holds[e.index] & table.holds[t]).any()
            ]
            out.append(Finding(
                "shadowed_transition", "warning",
                f"{_transition_text(fsm, t)} never fires: whenever its conditions hold, earlier "
                + ("transition " if len(earlier) == 1 else "transitions ")
                + ", ".join(map(str, earlier)) + f" of state {tr.source} fire"
                + ("s" if len(earlier) == 1 else "") + " first",
                states=(tr.source, tr.destination), transitions=(t, *earlier), conditions=conds,
            ))
        elif tr.destination == tr.source:
            later = [e.index for e in fsm.transitions_from(tr.source) if e.index > t
                     and (table.holds[e.index] & table.fires[t]).any()]
            blocks = (f"; it keeps transition{'s' if len(later) > 1 else ''} "
                      f"{', '.join(map(str, later))} from firing on those percepts") if later else ""
            out.append(Finding(
                "self_loop", "info",
                f"{_transition_text(fsm, t)} leads back to state {tr.source} and changes "
                f"nothing{blocks}",
                states=(tr.source,), transitions=(t, *later), conditions=conds,
            ))
    return out


def _always_firing(fsm: Fsm, table: FiringTable) -> list[Finding]:
    out = []
    n_p = len(table.percepts)
    for q in range(fsm.shape.n_states):
        leaves = table.next_state[q] != q
        if n_p == 0 or not leaves.all():
            continue
        ts = sorted({int(t) for t in table.firing[q]})
        conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
        if len(ts) == 1:
            what = f"{_transition_text(fsm, ts[0])} fires on every percept"
        else:
            what = ("transitions " + ", ".join(map(str, ts))
                    + f" together fire on every percept ({'; '.join(_transition_text(fsm, t) for t in ts)})")
        b = BEHAVIORS[fsm.states[q].behavior].short
        out.append(Finding(
            "always_firing", "warning",
            f"{what}: {_state_text(fsm, q)} is left at the first step after it is entered, so "
            f"{b} never runs for more than one step at a time",
            states=(q,), transitions=tuple(ts), conditions=conds,
        ))
    return out


def _chattering_cycles(fsm: Fsm, table: FiringTable,
                       allowed: np.ndarray | None = None) -> dict[tuple[int, ...], list[int]]:
    """Cycles of slots on one percept: ``{transition cycle: [percept indices]}``.

    On a fixed percept every slot has one successor, so the slots form a functional graph whose
    cycles are found by walking from each slot.  ``allowed[q, p]`` (optional) restricts the
    cycles to those whose every ``(q, p)`` is allowed (for example reachable in the chain).
    """
    cycles: dict[tuple[int, ...], list[int]] = {}
    n_s = fsm.shape.n_states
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
            k = ts.index(min(ts))  # one rotation per cycle
            key = ts[k:] + ts[:k]
            if key in seen_cycles:
                continue
            seen_cycles.add(key)
            cycles.setdefault(key, []).append(p)
    return cycles


def _chattering(fsm: Fsm, table: FiringTable) -> list[Finding]:
    out = []
    for ts, ps in sorted(_chattering_cycles(fsm, table).items()):
        out.append(_chattering_finding(fsm, table, ts, ps, "fsm"))
    return out


def _chattering_finding(fsm: Fsm, table: FiringTable, ts: tuple[int, ...], ps: list[int],
                        scope: str, severity: str = "warning") -> Finding:
    states = tuple(fsm.transitions[t].source for t in ts)
    loop = " -> ".join(map(str, (*states, states[0])))
    plist = [table.percepts[p] for p in ps]
    conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
    where = " in the product chain" if scope == "chain" else ""
    return Finding(
        "chattering", severity,
        f"states {loop} chatter{where}: transitions {', '.join(map(str, ts))} "
        f"({'; '.join(_transition_text(fsm, t) for t in ts)}) all fire on "
        f"{len(plist)} percept{'s' if len(plist) > 1 else ''} ({_percepts_text(plist)}), so the "
        "FSM flips state every step while the percept stays the same",
        states=states, transitions=ts, conditions=conds, percepts=tuple(plist), scope=scope,
    )


def _entry_percepts(fsm: Fsm, table: FiringTable, q: int) -> list[Percept]:
    """Percepts on which slot ``q`` can be entered (first percepts for the initial slot)."""
    idx = np.zeros(len(table.percepts), dtype=bool)
    for tr in fsm.transitions:
        if tr.destination == q and tr.source != q:
            idx |= table.fires[tr.index]
    ps = [p for p, ok in zip(table.percepts, idx) if ok]
    if q == fsm.initial_state:
        # first percept: any floor, nothing in range, black seen only when starting on black
        ps += [p for p in table.percepts if p[1] == 0 and p[2] == int(p[0] == BF) and p not in ps]
    return ps


def _sink_severity(fsm: Fsm, q: int, entries: Sequence[Percept]) -> tuple[str, str]:
    b = BEHAVIORS[fsm.states[q].behavior]
    on_done = bool(entries) and all(_is_done(p) for p in entries)
    if b.short == "SP" and on_done:
        return "info", ("it is only entered on white floor after black: the robot stops once the "
                        "task is done, as intended")
    if b.short == "SP":
        bad = [p for p in entries if not _is_done(p)]
        return "error", ("the robot stops for good, and it can get there before the task is done "
                         f"(for example on {_percepts_text(bad, 2)})")
    if on_done:
        return "warning", (f"it is only entered once the task is done, but the robot keeps running "
                           f"{b.name} for the rest of the run")
    return "warning", f"once there, the robot runs {b.name} for the rest of the run"


def _sinks(fsm: Fsm, table: FiringTable, graph: nx.MultiDiGraph, reachable: set[int]
           ) -> list[Finding]:
    out = []
    for q in sorted(reachable):
        if graph.out_degree(q) > 0:
            continue
        entries = _entry_percepts(fsm, table, q)
        severity, why = _sink_severity(fsm, q, entries)
        ts = tuple(tr.index for tr in fsm.transitions if tr.destination == q and tr.source != q
                   and table.fires[tr.index].any())
        conds = tuple(sorted({g.id for t in ts for g in fsm.transitions[t].conditions}))
        out.append(Finding(
            "sink", severity,
            f"{_state_text(fsm, q)} cannot be left (none of its transitions can fire and lead "
            f"elsewhere): {why}",
            states=(q,), transitions=ts, conditions=conds,
        ))
    return out


# --------------------------------------------------------------------------- chain scope


def chain_findings(fsm: Fsm, states: np.ndarray, matrix: Any, initial: np.ndarray,
                   done: np.ndarray) -> list[Finding]:
    """Findings on the reachable product chain of ``fsm``.

    Parameters
    ----------
    fsm : Fsm
        The FSM the chain was built from.
    states : ndarray, shape (n, 4), int
        ``(q, f, c, m)`` of each chain state.
    matrix : scipy.sparse matrix or ndarray, shape (n, n)
        Transition probabilities ``P[i, j]``.
    initial : ndarray, shape (n,)
        Initial distribution.
    done : ndarray, shape (n,), bool
        The ``done`` label.

    Returns
    -------
    list of Finding
        Scope ``"chain"``; findings already visible in the FSM graph are not repeated.
    """
    import scipy.sparse as sp

    states = np.asarray(states, dtype=np.int64)
    coo = sp.coo_matrix(matrix)
    keep = coo.data > 0
    edges = np.stack([coo.row[keep], coo.col[keep]], axis=1)
    init = np.flatnonzero(np.asarray(initial) > 0)
    done = np.asarray(done, dtype=bool)
    g = nx.DiGraph()
    g.add_nodes_from(range(len(states)))
    g.add_edges_from(map(tuple, edges))
    reach: set[int] = set(init.tolist())
    for s in init:
        reach |= nx.descendants(g, int(s))
    reach_idx = np.array(sorted(reach), dtype=np.int64)

    table = firing_table(fsm)
    fsm_graph = _move_graph(fsm, table)
    fsm_reach = nx.descendants(fsm_graph, fsm.initial_state) | {fsm.initial_state}
    n_s, n_p = fsm.shape.n_states, len(table.percepts)
    # present[q, p]: product state (q, p) is reachable
    present = np.zeros((n_s, n_p), dtype=bool)
    pindex = {p: i for i, p in enumerate(table.percepts)}
    for q, f, c, m in states[reach_idx]:
        present[q, pindex[(int(f), int(c), int(m))]] = True

    out: list[Finding] = []
    # A transition fires from (q, p') into (dest, p) when the FSM in q reads p; the chain only
    # records the state after the step, so look at edges whose slot changes.
    fired = np.zeros(len(fsm.transitions), dtype=bool)
    src = states[edges[:, 0]]
    dst = states[edges[:, 1]]
    on_reach = np.isin(edges[:, 0], reach_idx)
    for (q0, *_), (_q1, f1, c1, m1) in zip(src[on_reach], dst[on_reach]):
        t = table.firing[q0, pindex[(int(f1), int(c1), int(m1))]]
        if t >= 0:
            fired[t] = True
    # the first evaluation on the initial percept fires before any step
    for q, f, c, m in states[init]:
        t = table.firing[fsm.initial_state, pindex[(int(f), int(c), int(m))]]
        if t >= 0 and fsm.transitions[t].destination == q:
            fired[t] = True

    q_reach = set(states[reach_idx, 0].tolist())
    for q in range(n_s):
        if q in fsm_reach and q not in q_reach:
            entering = [tr.index for tr in fsm.transitions
                        if tr.destination == q and tr.source != q and table.fires[tr.index].any()]
            if q == fsm.initial_state:
                first = sorted({int(table.firing[q, table.index(tuple(int(x) for x in s[1:]))])
                                for s in states[init]} - {-1})
                why = (f"the FSM leaves it at its first evaluation on every starting percept "
                       f"(transition{'s' if len(first) != 1 else ''} "
                       f"{', '.join(map(str, first))}) and never comes back, so its behaviour "
                       "never runs")
                entering = sorted(set(entering) | set(first))
            else:
                why = (f"its entering transition{'s' if len(entering) != 1 else ''} "
                       f"{', '.join(map(str, entering))} can fire on no percept the robot "
                       "reaches in the states they leave")
            out.append(Finding(
                "unreachable_state", "warning",
                f"{_state_text(fsm, q)} is unreachable in the product chain: {why}",
                states=(q,), transitions=tuple(entering),
                conditions=tuple(sorted({g.id for t in entering
                                         for g in fsm.transitions[t].conditions})),
                scope="chain",
            ))
    for tr in fsm.transitions:
        t = tr.index
        if (table.fires[t].any() and tr.destination != tr.source and not fired[t]
                and tr.source in q_reach):
            ps = table.fire_percepts(t)
            out.append(Finding(
                "dead_transition", "warning",
                f"{_transition_text(fsm, t)} never fires in the product chain: it would fire on "
                f"{_percepts_text(ps)}, but the robot never perceives "
                f"{'that' if len(ps) == 1 else 'any of these'} while in {_state_text(fsm, tr.source)}",
                states=(tr.source, tr.destination), transitions=(t,),
                conditions=_condition_ids(tr), percepts=tuple(ps), scope="chain",
            ))
    # chattering that the chain actually reaches
    fsm_cycles = _chattering_cycles(fsm, table)
    chain_cycles = _chattering_cycles(fsm, table, allowed=present)
    for ts, ps in sorted(fsm_cycles.items()):
        if ts not in chain_cycles:
            out.append(Finding(
                "chattering", "info",
                f"the chattering of transitions {', '.join(map(str, ts))} does not occur in the "
                "product chain: the robot never perceives its percepts in all of its states",
                states=tuple(fsm.transitions[t].source for t in ts), transitions=ts,
                percepts=tuple(table.percepts[p] for p in ps), scope="chain",
            ))
    # sinks of the chain that the FSM graph does not show
    for q in sorted(q_reach):
        if fsm_graph.out_degree(q) == 0:
            continue  # already a sink in the FSM graph
        mine = reach_idx[states[reach_idx, 0] == q]
        leaves = np.isin(edges[:, 0], mine) & (dst[:, 0] != q)
        if leaves.any():
            continue
        entries = [tuple(int(x) for x in states[i, 1:]) for i in mine]
        severity, why = _sink_severity(fsm, q, entries)
        out.append(Finding(
            "sink", severity,
            f"{_state_text(fsm, q)} is never left in the product chain (its transitions could "
            f"fire, but not on anything the robot perceives while there): {why}",
            states=(q,), scope="chain",
        ))
    done_reach = reach_idx[done[reach_idx]]
    if done_reach.size == 0:
        out.append(Finding(
            "task_impossible", "error",
            "no path of the product chain reaches done (white floor after black floor): the "
            f"task cannot be completed; the FSM reaches states {sorted(q_reach)} only",
            states=tuple(sorted(q_reach)), scope="chain",
        ))
    else:
        can_finish = set(done_reach.tolist())
        for s in done_reach:
            can_finish |= nx.ancestors(g, int(s))
        trapped = [int(i) for i in reach_idx if int(i) not in can_finish]
        if trapped:
            tq = sorted({int(states[i, 0]) for i in trapped})
            ex = [tuple(int(x) for x in states[i, 1:]) for i in trapped]
            out.append(Finding(
                "task_can_fail", "warning",
                f"{len(trapped)} reachable product state{'s' if len(trapped) != 1 else ''} "
                f"(in FSM state{'s' if len(tq) != 1 else ''} {', '.join(map(str, tq))}) cannot "
                f"reach done any more, for example {_state_text(fsm, int(states[trapped[0], 0]))} "
                f"on ({percept_text(ex[0])}): the task fails with positive probability",
                states=tuple(tq), percepts=tuple(sorted(set(ex)))[:8], scope="chain",
            ))
    return out


def structural_findings(fsm: Fsm, chain: Any = None) -> list[Finding]:
    """Every structural finding of ``fsm``: FSM scope, and chain scope when a chain is given.

    ``chain`` is any object with ``states`` (n, 4), ``matrix`` (n, n), ``initial`` (n,) and
    ``labels["done"]`` (n,) bool -- see :func:`chain_findings`.  Chain findings may refine FSM
    findings (a chattering cycle the robot never reaches drops to information level).
    """
    found = fsm_findings(fsm)
    if chain is None:
        return _ordered(found)
    extra = chain_findings(fsm, chain.states, chain.matrix, chain.initial, chain.labels["done"])
    # a chattering cycle that the chain never reaches is only worth knowing
    unreached = {f.transitions for f in extra if f.kind == "chattering"}
    refined = []
    for f in found:
        if f.kind == "chattering" and f.transitions in unreached:
            refined.append(Finding(f.kind, "info", f.message + " (the robot never gets there: see "
                                   "the product chain)", f.states, f.transitions, f.conditions,
                                   f.percepts, f.scope))
        else:
            refined.append(f)
    extra = [f for f in extra if not (f.kind == "chattering" and f.transitions in unreached)]
    return _ordered(refined + extra)


_KIND_ORDER = {k: i for i, k in enumerate(KINDS)}


def _ordered(findings: list[Finding]) -> list[Finding]:
    return sorted(findings, key=lambda f: (-f.level, _KIND_ORDER[f.kind], f.scope != "fsm",
                                           f.states, f.transitions))
