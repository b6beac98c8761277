"""The FSM diagram, drawn like the paper's Fig. 2."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pfsm.grammar import BEHAVIORS, CONDITIONS, SVG_DRAWERS, Fsm
from pfsm.render.graphviz_io import new_digraph, save_graph

__all__ = ["fsm_graph", "fsm_svg", "render_fsm"]

# One colour per behaviour, reused by trajectory pictures and reports.
BEHAVIOR_COLORS = {1: "#1f77b4", 2: "#ff7f0e", 3: "#7f7f7f"}


_SHORT = {"aggressivity": "aggr.", "distance threshold": "dist. thr."}


def _state_label(fsm: Fsm, q: int) -> str:
    s = fsm.states[q]
    beh = BEHAVIORS[s.behavior]
    used = [f"{_SHORT.get(n, n)} {v:g}" for n, v in zip(beh.params, s.params) if n != "unused"]
    return "\n".join([f"{q}: {beh.short}", *used])


def _transition_label(fsm: Fsm, t: int) -> str:
    parts = []
    for g in fsm.transitions[t].conditions:
        cond = CONDITIONS[g.id]
        if g.id == 0 or not g.params:
            parts.append(cond.description)
        else:
            parts.append(f"{cond.description} ({g.params[0]:g})")
    return f"t{t}: " + "\n∧ ".join(parts)


def fsm_graph(fsm: Fsm, *, title: str | None = None) -> Any:
    """A ``graphviz.Digraph`` of ``fsm``: double circle for the initial state, one arrow per
    transition labelled with its conditions and thresholds."""
    g = new_digraph("fsm", rankdir="LR", fontname="Helvetica", nodesep="0.6")
    if title:
        g.attr(label=title, labelloc="t")
    g.attr("node", fontname="Helvetica", style="filled", fillcolor="white")
    g.attr("edge", fontname="Helvetica", fontsize="10")
    g.node("__start", "", shape="point", width="0.12")
    for s in fsm.states:
        shape = "doublecircle" if s.index == fsm.initial_state else "circle"
        g.node(f"s{s.index}", _state_label(fsm, s.index), shape=shape,
               color=BEHAVIOR_COLORS.get(s.behavior, "black"), penwidth="2")
    g.edge("__start", f"s{fsm.initial_state}")
    for t in fsm.transitions:
        g.edge(f"s{t.source}", f"s{t.destination}", label=_transition_label(fsm, t.index))
    return g


def render_fsm(fsm: Fsm, path: str | Path, *, title: str | None = None) -> Path:
    """Draw ``fsm`` to ``path`` (svg, png, pdf or dot by suffix)."""
    return save_graph(fsm_graph(fsm, title=title), path)


def fsm_svg(fsm: Fsm) -> str:
    """The FSM diagram as SVG text (what a notebook shows for an :class:`~pfsm.grammar.Fsm`)."""
    return fsm_graph(fsm).pipe(format="svg").decode()


SVG_DRAWERS.append(fsm_svg)
