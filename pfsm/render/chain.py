"""Pictures of the microscopic model: the perceptual PFSMs of a behaviour (Fig. 3, with Table IV's
probabilities) and the product chain of an FSM.  graphviz is reached through
:mod:`pfsm.render.graphviz_io` only.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams, PfsmError
from pfsm.grammar import BEHAVIORS, Fsm
from pfsm.percepts import COLLISIONS, FLOORS
from pfsm.render.fsm import BEHAVIOR_COLORS
from pfsm.render.graphviz_io import new_digraph, save_graph

__all__ = ["pfsm_graph", "product_graph", "render_pfsm", "render_product"]

_FLOOR_STYLE = {  # fill, font colour
    "GF": ("#bdbdbd", "black"),
    "BF": ("#252525", "white"),
    "WF": ("#ffffff", "black"),
}
_COLL_LONG = {"NO": "no obstacle", "OS": "obstacle sensed", "OC": "obstacle collision",
              "WS": "wall sensed", "WC": "wall collision"}


def _behavior(behavior: str | int) -> Any:
    text = str(behavior).strip()
    for b in BEHAVIORS.values():
        if text.upper() == b.short or (text.isdigit() and int(text) == b.id):
            return b
    allowed = ", ".join(b.short for b in BEHAVIORS.values())
    raise InvalidParams(f"behaviour {behavior!r}; allowed: {allowed} (or ids 1..{len(BEHAVIORS)})")


def _p(x: float) -> str:
    return "0" if x == 0 else (f"{x:.3g}" if x >= 1e-3 else f"{x:.2e}")


def pfsm_graph(kind: str, behavior: str | int, params: Any) -> Any:
    """The floor-colour or collision PFSM of one behaviour as a ``graphviz.Digraph``.

    Edges carry the per-step probability ``P^B_{X-Y}`` and its source; a collision probability
    that depends on the floor lists its value per floor.  Self-loops carry what stays.
    """
    beh = _behavior(behavior)
    b = beh.id - 1
    if kind not in ("floor", "collision"):
        raise PfsmError(f"perceptual PFSM {kind!r}; allowed: floor, collision")
    g = new_digraph(f"{kind}_{beh.short}", rankdir="LR", fontname="Helvetica", nodesep="0.5",
                    ranksep="1.1", pad="0.2")
    g.attr(label=f"{kind} PFSM under {beh.short} ({beh.name}), per step of {params.dt_s:g} s"
                 "\n(source in brackets; dashed: probability 0)",
           labelloc="t", fontsize="16")
    g.attr("node", fontname="Helvetica", style="filled", fontsize="13")
    g.attr("edge", fontname="Helvetica", fontsize="11")
    entries = {p.key: p for p in params.probabilities if p.behavior == beh.short}
    if kind == "floor":
        M = params.floor_matrices[b]
        for name in FLOORS:
            fill, font = _FLOOR_STYLE[name]
            g.node(name, name, shape="circle", width="0.9", fillcolor=fill, fontcolor=font)
        for i, x in enumerate(FLOORS):
            for j, y in enumerate(FLOORS):
                if i == j:
                    g.edge(x, y, label=f"stay {_p(M[i, i])}", color="#999999", fontcolor="#666666")
                elif M[i, j] > 0 or f"{x}-{y}" in entries:
                    src = entries.get(f"{x}-{y}")
                    label = f"P_{x}-{y} = {_p(M[i, j])}" + (f"\n({src.source})" if src else "")
                    style = "solid" if M[i, j] > 0 else "dashed"
                    g.edge(x, y, label=label, style=style)
        return g
    C = params.collision_matrices[b]  # (floor, c, c')
    for name in COLLISIONS:
        g.node(name, f"{name}\n{_COLL_LONG[name]}", shape="box", fillcolor="#fdf6e3",
               color="#b58900" if name in ("OC", "WC") else "#586e75",
               penwidth="2" if name in ("OC", "WC") else "1")
    for i, x in enumerate(COLLISIONS):
        for j, y in enumerate(COLLISIONS):
            vals = C[:, i, j]
            if i == j:
                text = (f"stay {_p(vals[0])}" if np.allclose(vals, vals[0]) else
                        "stay " + ", ".join(f"{FLOORS[f]} {_p(vals[f])}" for f in range(3)))
                g.edge(x, y, label=text, color="#999999", fontcolor="#666666")
                continue
            key = f"{x}-{y}"
            declared = key in entries or any(k.startswith(key + "@") for k in entries)
            if not declared and not (vals > 0).any():
                continue
            if np.allclose(vals, vals[0]):
                text = f"P_{key} = {_p(vals[0])}"
            else:
                text = f"P_{key}\n" + "\n".join(f"on {FLOORS[f]}: {_p(vals[f])}" for f in range(3))
            srcs = sorted({p.source for k, p in entries.items() if k.partition("@")[0] == key})
            if srcs:
                text += "\n(" + ", ".join(srcs) + ")"
            g.edge(x, y, label=text, style="solid" if (vals > 0).any() else "dashed")
    return g


def render_pfsm(kind: str, behavior: str | int, path: str | Path, params: Any) -> Path:
    """Draw the ``floor`` or ``collision`` PFSM of ``behavior`` (BB, LF, SP) under ``params``."""
    return save_graph(pfsm_graph(kind, behavior, params), path)


def product_graph(chain: Any, *, max_states: int = 400) -> Any:
    """The reachable product chain as a ``graphviz.Digraph``: one cluster per FSM slot, nodes
    filled by floor colour, a double border on ``done`` states, a bold border in collision; the
    start point branches with the initial distribution; self-loops are written in the node."""
    if chain.n_states > max_states:
        raise PfsmError(f"the chain has {chain.n_states} states; drawing is limited to {max_states}")
    fsm = chain.fsm
    g = new_digraph("product", rankdir="LR", fontname="Helvetica", nodesep="0.25",
                    ranksep="0.9", pad="0.2", newrank="true")
    vec = " ".join(format(v, "g") for v in fsm.vector[: fsm.shape.n_discrete])
    g.attr(label=f"product DTMC of [{vec}]: {chain.n_states} states, {chain.n_transitions} "
                 f"transitions, per step of {chain.dt_s:g} s\nfill: floor colour; double border: done; "
                 f"bold amber border: collision; red arrows: the FSM switches slot; r: step cost",
           labelloc="t", fontsize="16")
    g.attr("node", fontname="Helvetica", style="filled", fontsize="11", shape="box")
    g.attr("edge", fontname="Helvetica", fontsize="9", color="#555555", arrowsize="0.6")
    g.node("start", "", shape="point", width="0.15")
    for q in sorted(set(chain.states[:, 0].tolist())):
        beh = BEHAVIORS[fsm.states[q].behavior]
        with g.subgraph(name=f"cluster_{q}") as sg:
            sg.attr(label=f"slot {q}: {beh.short}", color=BEHAVIOR_COLORS.get(beh.id, "black"),
                    penwidth="2", fontsize="14", style="rounded")
            for i in np.flatnonzero(chain.states[:, 0] == q):
                _, f, c, m = chain.states[i]
                fill, font = _FLOOR_STYLE[FLOORS[f]]
                label = (f"{FLOORS[f]} {COLLISIONS[c]} {'m1' if m else 'm0'}\n"
                         f"r {chain.reward[i]:.3f} · stay {_p(chain.P[i, i])}")
                sg.node(f"s{i}", label, fillcolor=fill, fontcolor=font,
                        peripheries="2" if chain.labels["done"][i] else "1",
                        penwidth="3" if chain.labels["collision"][i] else "1",
                        color="#b58900" if chain.labels["collision"][i] else "black")
    for j in np.flatnonzero(chain.initial):
        g.edge("start", f"s{j}", label=_p(chain.initial[j]), color="black", fontsize="10")
    for i, j in zip(*np.nonzero(chain.P)):
        if i != j:
            switch = chain.states[i, 0] != chain.states[j, 0]
            g.edge(f"s{i}", f"s{j}", label=_p(chain.P[i, j]),
                   color="#d62728" if switch else "#555555",
                   fontcolor="#d62728" if switch else "#333333")
    return g


def render_product(fsm: Fsm, path: str | Path, params: Any) -> Path:
    """Draw the product chain of ``fsm`` under ``params`` (reachable states only) to ``path``."""
    from pfsm.chain import build_chain

    return save_graph(product_graph(build_chain(fsm, params)), path)
