"""Structural checks on the reachable product chain of an FSM (scope ``"chain"``).

The product states ``(q, f, c, m)`` the robot can reach also know which percepts each behaviour
can actually produce (a stop behaviour never changes its percept, light following never leaves
white floor, ...), so the chain shows what the FSM graph cannot.  Findings already visible in
the FSM graph (:mod:`verify.fsm_checks`) are not repeated.

One function per kind of finding, each taking the :class:`ChainView`:

=====================  ==============================
kind                   function
=====================  ==============================
``unreachable_state``  :func:`unreachable_states`
``dead_transition``    :func:`dead_transitions`
``chattering``         :func:`unreached_chattering`
``sink``               :func:`sinks`
``task_impossible``    :func:`task_impossible`
``task_can_fail``      :func:`task_can_fail`
=====================  ==============================

:func:`chain_findings` runs them all.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import networkx as nx
import numpy as np

from pfsm.grammar import Fsm
from verify.findings import (
    Finding,
    condition_ids,
    percept_text,
    percepts_text,
    state_text,
    transition_text,
)
from verify.fsm_checks import FsmView, chattering_cycles, fsm_view, sink_severity

__all__ = [
    "ChainView",
    "chain_view",
    "unreachable_states",
    "dead_transitions",
    "unreached_chattering",
    "sinks",
    "task_impossible",
    "task_can_fail",
    "chain_findings",
]


@dataclass(frozen=True, eq=False)
class ChainView:
    """What the chain checks read: the product chain's graph, what it reaches, and the FSM's.

    Attributes
    ----------
    fsm : FsmView
        The FSM, its firing table and its graph of moves.
    states : ndarray, shape (n, 4), int
        ``(q, f, c, m)`` of each chain state.
    edges : ndarray, shape (e, 2), int
        ``(i, j)`` with ``P[i, j] > 0``.
    initial : ndarray, shape (k,), int
        States with positive initial probability.
    done : ndarray, shape (n,), bool
        The ``done`` label.
    graph : networkx.DiGraph
        The chain's support.
    reach : ndarray, shape (r,), int
        Reachable states, sorted.
    """

    fsm: FsmView
    states: np.ndarray
    edges: np.ndarray
    initial: np.ndarray
    done: np.ndarray
    graph: nx.DiGraph
    reach: np.ndarray

    @cached_property
    def percept_index(self) -> dict[tuple[int, int, int], int]:
        """Percept -> its column in the firing table."""
        return {p: i for i, p in enumerate(self.fsm.table.percepts)}

    @cached_property
    def slots_reached(self) -> set[int]:
        """FSM slots of the reachable states."""
        return set(self.states[self.reach, 0].tolist())

    @cached_property
    def present(self) -> np.ndarray:
        """``(n_s, n_p)`` bool: product state ``(q, p)`` is reachable."""
        out = np.zeros((self.fsm.fsm.shape.n_states, len(self.fsm.table.percepts)), dtype=bool)
        for q, f, c, m in self.states[self.reach]:
            out[q, self.percept_index[(int(f), int(c), int(m))]] = True
        return out

    @cached_property
    def fired(self) -> np.ndarray:
        """``(n_t,)`` bool: the transition fires on some step the chain reaches.

        A transition fires from ``(q, p')`` into ``(dest, p)`` when the FSM in ``q`` reads ``p``;
        the chain only records the state after the step, so the edges whose source is reachable
        name it by ``(q, p)``.  The first evaluation on the initial percept fires before any step.
        """
        fsm, table = self.fsm.fsm, self.fsm.table
        out = np.zeros(len(fsm.transitions), dtype=bool)
        src = self.states[self.edges[:, 0]]
        dst = self.states[self.edges[:, 1]]
        on_reach = np.isin(self.edges[:, 0], self.reach)
        for (q0, *_), (_q1, f1, c1, m1) in zip(src[on_reach], dst[on_reach]):
            t = table.firing[q0, self.percept_index[(int(f1), int(c1), int(m1))]]
            if t >= 0:
                out[t] = True
        for q, f, c, m in self.states[self.initial]:
            t = table.firing[fsm.initial_state, self.percept_index[(int(f), int(c), int(m))]]
            if t >= 0 and fsm.transitions[t].destination == q:
                out[t] = True
        return out

    @cached_property
    def done_reached(self) -> np.ndarray:
        """Reachable ``done`` states."""
        return self.reach[self.done[self.reach]]


def chain_view(fsm: Fsm, states: np.ndarray, matrix: Any, initial: np.ndarray,
               done: np.ndarray) -> ChainView:
    """The :class:`ChainView` of a product chain of ``fsm`` (arguments as :func:`chain_findings`)."""
    import scipy.sparse as sp

    states = np.asarray(states, dtype=np.int64)
    coo = sp.coo_matrix(matrix)
    keep = coo.data > 0
    edges = np.stack([coo.row[keep], coo.col[keep]], axis=1)
    init = np.flatnonzero(np.asarray(initial) > 0)
    g = nx.DiGraph()
    g.add_nodes_from(range(len(states)))
    g.add_edges_from(map(tuple, edges))
    reach: set[int] = set(init.tolist())
    for s in init:
        reach |= nx.descendants(g, int(s))
    return ChainView(fsm_view(fsm), states, edges, init, np.asarray(done, dtype=bool), g,
                     np.array(sorted(reach), dtype=np.int64))


# --------------------------------------------------------------------------- one check per kind


def unreachable_states(view: ChainView) -> list[Finding]:
    """``unreachable_state`` in the chain: a slot the FSM graph reaches but no reachable product
    state holds (for the initial slot: it is left at the first evaluation and never re-entered)."""
    fv = view.fsm
    fsm, table = fv.fsm, fv.table
    out = []
    for q in range(fsm.shape.n_states):
        if q not in fv.reachable or q in view.slots_reached:
            continue
        entering = [tr.index for tr in fsm.transitions
                    if tr.destination == q and tr.source != q and table.fires[tr.index].any()]
        if q == fsm.initial_state:
            first = sorted({int(table.firing[q, table.index(tuple(int(x) for x in s[1:]))])
                            for s in view.states[view.initial]} - {-1})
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
            f"{state_text(fsm, q)} is unreachable in the product chain: {why}",
            states=(q,), transitions=tuple(entering),
            conditions=tuple(sorted({g.id for t in entering
                                     for g in fsm.transitions[t].conditions})),
            scope="chain",
        ))
    return out


def dead_transitions(view: ChainView) -> list[Finding]:
    """``dead_transition``: a transition that can fire and change the slot, from a slot the
    chain reaches, but never on a percept the robot perceives there."""
    fsm, table = view.fsm.fsm, view.fsm.table
    out = []
    for tr in fsm.transitions:
        t = tr.index
        if not (table.fires[t].any() and tr.destination != tr.source and not view.fired[t]
                and tr.source in view.slots_reached):
            continue
        ps = table.fire_percepts(t)
        out.append(Finding(
            "dead_transition", "warning",
            f"{transition_text(fsm, t)} never fires in the product chain: it would fire on "
            f"{percepts_text(ps)}, but the robot never perceives "
            f"{'that' if len(ps) == 1 else 'any of these'} while in {state_text(fsm, tr.source)}",
            states=(tr.source, tr.destination), transitions=(t,),
            conditions=condition_ids(tr), percepts=tuple(ps), scope="chain",
        ))
    return out


def unreached_chattering(view: ChainView) -> list[Finding]:
    """``chattering`` (info): a chattering cycle of the FSM graph that the chain never reaches
    (the robot never perceives its percepts in all of its slots)."""
    fsm, table = view.fsm.fsm, view.fsm.table
    reached = chattering_cycles(view.fsm, allowed=view.present)
    return [
        Finding(
            "chattering", "info",
            f"the chattering of transitions {', '.join(map(str, ts))} does not occur in the "
            "product chain: the robot never perceives its percepts in all of its states",
            states=tuple(fsm.transitions[t].source for t in ts), transitions=ts,
            percepts=tuple(table.percepts[p] for p in ps), scope="chain",
        )
        for ts, ps in sorted(chattering_cycles(view.fsm).items()) if ts not in reached
    ]


def sinks(view: ChainView) -> list[Finding]:
    """``sink`` in the chain: a reachable slot that could be left in the FSM graph but is never
    left on what the robot perceives there."""
    fsm, states, edges, reach = view.fsm.fsm, view.states, view.edges, view.reach
    dst = states[edges[:, 1]]
    out = []
    for q in sorted(view.slots_reached):
        if view.fsm.moves.out_degree(q) == 0:
            continue  # already a sink in the FSM graph
        mine = reach[states[reach, 0] == q]
        leaves = np.isin(edges[:, 0], mine) & (dst[:, 0] != q)
        if leaves.any():
            continue
        entries = [tuple(int(x) for x in states[i, 1:]) for i in mine]
        severity, why = sink_severity(fsm, q, entries)
        out.append(Finding(
            "sink", severity,
            f"{state_text(fsm, q)} is never left in the product chain (its transitions could "
            f"fire, but not on anything the robot perceives while there): {why}",
            states=(q,), scope="chain",
        ))
    return out


def task_impossible(view: ChainView) -> list[Finding]:
    """``task_impossible``: no reachable state is ``done``."""
    if view.done_reached.size:
        return []
    q_reach = sorted(view.slots_reached)
    return [Finding(
        "task_impossible", "error",
        "no path of the product chain reaches done (white floor after black floor): the "
        f"task cannot be completed; the FSM reaches states {q_reach} only",
        states=tuple(q_reach), scope="chain",
    )]


def task_can_fail(view: ChainView) -> list[Finding]:
    """``task_can_fail``: ``done`` is reachable, but so are states from which it is not."""
    done_reach = view.done_reached
    if done_reach.size == 0:
        return []
    fsm, states = view.fsm.fsm, view.states
    can_finish = set(done_reach.tolist())
    for s in done_reach:
        can_finish |= nx.ancestors(view.graph, int(s))
    trapped = [int(i) for i in view.reach if int(i) not in can_finish]
    if not trapped:
        return []
    tq = sorted({int(states[i, 0]) for i in trapped})
    ex = [tuple(int(x) for x in states[i, 1:]) for i in trapped]
    return [Finding(
        "task_can_fail", "warning",
        f"{len(trapped)} reachable product state{'s' if len(trapped) != 1 else ''} "
        f"(in FSM state{'s' if len(tq) != 1 else ''} {', '.join(map(str, tq))}) cannot "
        f"reach done any more, for example {state_text(fsm, int(states[trapped[0], 0]))} "
        f"on ({percept_text(ex[0])}): the task fails with positive probability",
        states=tuple(tq), percepts=tuple(sorted(set(ex)))[:8], scope="chain",
    )]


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
        Scope ``"chain"``, in the order of the table above; findings already visible in the
        FSM graph are not repeated.
    """
    view = chain_view(fsm, states, matrix, initial, done)
    return (unreachable_states(view) + dead_transitions(view) + unreached_chattering(view)
            + sinks(view) + task_impossible(view) + task_can_fail(view))
