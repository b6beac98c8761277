"""Export the product chain for Storm / PRISM: explicit DRN and a PRISM-language ``dtmc``.

Both files hold the same chain with **one** initial state, an auxiliary start state (reward 0)
that branches to the chain's initial distribution.  Hence Storm's ``R{"cost"}=? [ C<=T+1 ]`` at
that state equals ``expected_cost * T`` (:func:`pfsm.evaluate.storm_cost_property`).
Probabilities and rewards are written with 17 significant digits, so a double survives the
round trip.  Labels: ``done`` (white floor with black seen), ``black_seen``, ``collision``
(and ``init`` in the DRN).  Reward model: ``cost`` (the state reward of eq. 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pfsm.chain import LABELS, Chain
from pfsm.errors import PfsmError
from pfsm.evaluate import storm_cost_property
from pfsm.files import atomic_write_text
from pfsm.grammar import encode
from pfsm.horizon import resolve_horizon
from pfsm.percepts import COLLISIONS, FLOORS

__all__ = ["FORMATS", "ExportResult", "drn_text", "prism_text", "export_chain"]

FORMATS = ("drn", "prism")


@dataclass(frozen=True)
class ExportResult:
    """What :func:`export_chain` wrote: the file, its size and the query to check on it."""

    path: Path
    format: str
    states: int
    transitions: int
    storm_property: str

    def to_dict(self) -> dict:
        return {
            "path": str(self.path),
            "format": self.format,
            "states": self.states,
            "transitions": self.transitions,
            "storm_property": self.storm_property,
        }


def _num(x: float) -> str:
    return format(float(x), ".17g")


def _vector_text(chain: Chain) -> str:
    return " ".join(format(v, "g") for v in encode(chain.fsm))


def drn_text(chain: Chain) -> str:
    """The chain in Storm's explicit DRN format, state 0 being the auxiliary start."""
    n = chain.n_states
    names = chain.state_names()
    lines = [
        "// Product DTMC of the FSM [" + _vector_text(chain) + "] exported by pfsm",
        "// state 0: auxiliary start, branching to the initial distribution",
    ]
    lines += [f"// state {i + 1}: {name}" for i, name in enumerate(names)]
    lines += ["@type: DTMC", "@parameters", "", "@reward_models", "cost",
              "@nr_states", str(n + 1), "@nr_choices", str(n + 1), "@model"]
    lines.append("state 0 [0] init")
    lines.append("\taction 0")
    for j in np.flatnonzero(chain.initial):
        lines.append(f"\t\t{j + 1} : {_num(chain.initial[j])}")
    labels = [[name for name in LABELS if chain.labels[name][i]] for i in range(n)]
    for i in range(n):
        head = f"state {i + 1} [{_num(chain.reward[i])}]"
        if labels[i]:
            head += " " + " ".join(labels[i])
        lines.append(head)
        lines.append("\taction 0")
        row = chain.P[i]
        for j in np.flatnonzero(row):
            lines.append(f"\t\t{j + 1} : {_num(row[j])}")
    return "\n".join(lines) + "\n"


def _guard(q: int, f: int, c: int, m: int, z: int | None = None) -> str:
    text = f"q={q} & f={f} & c={c} & m={m}"
    return text if z is None else text + f" & z={z}"


def _update(q: int, f: int, c: int, m: int, z: int | None = None) -> str:
    text = f"(q'={q})&(f'={f})&(c'={c})&(m'={m})"
    return text if z is None else text + f"&(z'={z})"


def prism_text(chain: Chain) -> str:
    """The chain as a PRISM-language ``dtmc`` module with the state variables ``q, f, c, m``.

    ``q = -1`` is the auxiliary start (before the first percept); one command per chain state
    lists its successors explicitly, so the model is exactly the exported chain.  A chain of a
    calibrated rate model also carries ``z``, its perceptual state with context (``e * S + s``
    of :class:`~pfsm.percepts.PerceptSpace`), which tells apart states showing the same
    ``(f, c, m)``.
    """
    n_s = chain.fsm.shape.n_states
    z = None if chain.percepts is None else chain.percepts // 2
    s = [tuple(int(v) for v in row) + (() if z is None else (int(z[i]),))
         for i, row in enumerate(chain.states)]
    out = [
        "// Product DTMC of the FSM [" + _vector_text(chain) + "] exported by pfsm",
        "// q: FSM slot (-1: auxiliary start); f: floor " +
        ", ".join(f"{i} {n}" for i, n in enumerate(FLOORS)) + "; c: " +
        ", ".join(f"{i} {n}" for i, n in enumerate(COLLISIONS)) + "; m: black seen" +
        ("" if z is None else "; z: perceptual state and context of the rate model"),
        "dtmc",
        "",
        "module product",
        f"  q : [-1..{n_s - 1}] init -1;",
        "  f : [0..2] init 0;",
        "  c : [0..4] init 0;",
        "  m : [0..1] init 0;",
    ]
    if z is not None:
        sp = chain.space
        out.append(f"  z : [0..{sp.n_states * sp.n_contexts - 1}] init 0;")
    out.append("")

    def command(guard: str, row: np.ndarray) -> str:
        succ = np.flatnonzero(row)
        rhs = " + ".join(f"{_num(row[j])}:{_update(*s[j])}" for j in succ)
        return f"  [] {guard} -> {rhs};"

    out.append(command("q=-1", chain.initial))
    for i in range(chain.n_states):
        out.append(command(_guard(*s[i]), chain.P[i]))
    out += [
        "endmodule",
        "",
        'label "done" = q>=0 & f=2 & m=1;',
        'label "black_seen" = q>=0 & m=1;',
        'label "collision" = q>=0 & (c=2 | c=4);',
        "",
        'rewards "cost"',
    ]
    for i in range(chain.n_states):
        if chain.reward[i] != 0:
            out.append(f"  {_guard(*s[i])} : {_num(chain.reward[i])};")
    out += ["endrewards", ""]
    return "\n".join(out)


def export_chain(chain: Chain, path: str | Path, fmt: str = "drn", *,
                 horizon_steps: int | None = None) -> ExportResult:
    """Write ``chain`` to ``path`` as ``drn`` or ``prism``; say what was written.

    ``storm_property`` is the query giving ``expected_cost * horizon_steps`` on the file.
    """
    if fmt not in FORMATS:
        raise PfsmError(f"export format {fmt!r}; allowed: {', '.join(FORMATS)}")
    T = resolve_horizon(chain.params.horizon_steps, horizon_steps)
    p = atomic_write_text(path, drn_text(chain) if fmt == "drn" else prism_text(chain),
                          what=f"{fmt} file")
    transitions = chain.n_transitions + int(np.count_nonzero(chain.initial))
    return ExportResult(p, fmt, chain.n_states + 1, transitions, storm_cost_property(T))
