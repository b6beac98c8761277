"""Per-state results: a property's value from every product state, each state named in words.

``pfsm verify --states`` evaluates each property (its ``=?`` form) from every state of the
product chain taken as the first state of the path -- Storm's "all states" result -- with the
project's exact evaluator (:func:`pfsm.requirements.state_values`) and cross-checks it with
Storm on the same model.  A state is named as the chain names it (``q1 GF OS m1``, with its
hidden context when the chain has one) and in words: the slot and its behaviour, the floor, the
collision state and whether black was seen.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.chain import Chain
from pfsm.grammar import BEHAVIORS, Fsm
from pfsm.requirements import Requirement, parse_requirement, state_values

__all__ = ["FLOOR_WORDS", "COLLISION_WORDS", "describe_state", "StateTable", "state_table"]

#: The floor and collision abbreviations of the chain's state names (docs/cli.md) in words.
FLOOR_WORDS = {"GF": "grey floor", "BF": "black floor", "WF": "white floor"}
COLLISION_WORDS = {"NO": "nothing in range", "OS": "obstacle sensed", "OC": "obstacle collision",
                   "WS": "wall sensed", "WC": "wall collision"}


def describe_state(name: str, fsm: Fsm) -> dict[str, Any]:
    """``{state, slot, behavior, floor, collision, black_seen, context, words}`` of a chain
    state named ``q<slot> <floor> <collision> m<0|1> [context...]``."""
    parts = name.split()
    slot = int(parts[0][1:])
    b = BEHAVIORS[fsm.behaviors[slot]]
    floor, coll, seen = parts[1], parts[2], parts[3] == "m1"
    context = " ".join(parts[4:])
    words = (f"slot {slot} ({b.short}, {b.name}), {FLOOR_WORDS.get(floor, floor)}, "
             f"{COLLISION_WORDS.get(coll, coll)}, black {'seen' if seen else 'not seen'}")
    if context:
        words += f", {context}"
    return {"state": name, "slot": slot, "behavior": b.short, "floor": floor, "collision": coll,
            "black_seen": seen, "context": context, "words": words}


@dataclass(frozen=True)
class StateTable:
    """Properties' values from every chain state.

    Attributes
    ----------
    properties : tuple of str
        The properties (their ``=?`` values are tabulated).
    rows : tuple of dict
        Per chain state, in chain order: :func:`describe_state`'s keys, ``index`` and
        ``values`` (``{property: value}``).
    start_values : ``{property: value}`` at the auxiliary start state (the property's value).
    storm_difference : largest ``|Storm - exact|`` over every state and property (None when
        Storm was not asked).
    """

    properties: tuple[str, ...]
    rows: tuple[dict, ...] = field(repr=False)
    start_values: dict[str, float]
    storm_difference: float | None

    def to_dicts(self) -> list[dict]:
        return [dict(r) for r in self.rows]

    def csv_text(self) -> str:
        """One row per state: index, name, words, one column per property."""
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["index", "state", "slot", "behavior", "floor", "collision", "black_seen",
                    "context", *self.properties])
        for r in self.rows:
            w.writerow([r["index"], r["state"], r["slot"], r["behavior"], r["floor"],
                        r["collision"], int(r["black_seen"]), r["context"],
                        *[repr(float(r["values"][p])) for p in self.properties]])
        return buf.getvalue()

    def text(self, limit: int = 60) -> str:
        """A readable table (the first ``limit`` states)."""
        head = [f"values from every product state ({len(self.rows)} states; from the start: "
                + ", ".join(f"{self.start_values[p]:.6g}" for p in self.properties) + ")"]
        if self.storm_difference is not None:
            head[0] += f"; Storm agrees within {self.storm_difference:.1e}"
        for j, p in enumerate(self.properties):
            head.append(f"  [{j + 1}] {p}")
        width = max((len(r["state"]) for r in self.rows), default=5)
        for r in self.rows[:limit]:
            vals = "  ".join(f"{r['values'][p]:>10.6g}" for p in self.properties)
            head.append(f"  {r['state']:<{width}}  {vals}   {r['words']}")
        if len(self.rows) > limit:
            head.append(f"  ... {len(self.rows) - limit} more (--json or -o F.csv list all)")
        return "\n".join(head)


def state_table(chain: Chain, fsm: Fsm, properties: Sequence[str], *,
                storm_check: bool = True) -> StateTable:
    """The value of each property from every state of ``chain``.

    Parameters
    ----------
    chain : Chain
    fsm : Fsm
        The chain's FSM (for the behaviours of its slots).
    properties : sequence of str
        Requirements of :mod:`pfsm.requirements` (their ``=?`` values are tabulated).
    storm_check : bool
        Also ask Storm for every state's value and record the largest difference.
    """
    reqs: list[Requirement] = [parse_requirement(p) for p in properties]
    names = chain.state_names()
    values = [state_values(r, chain) for r in reqs]
    diff = None
    if storm_check and reqs:
        from verify import storm

        storm.set_quiet()
        model = storm.build_from_chain(chain)
        storm.ensure_labels(model, list(chain.labels))
        env = storm.precise_environment()
        diff = 0.0
        for r, v in zip(reqs, values):
            query, complemented = r.storm_query()
            got = storm.check_all_states(model, query, environment=env)
            got = 1.0 - got if complemented else got
            diff = max(diff, float(np.max(np.abs(got - v))))
    rows = []
    for i, name in enumerate(names):
        row = describe_state(name, fsm)
        row["index"] = i
        row["values"] = {r.text: float(v[i + 1]) for r, v in zip(reqs, values)}
        rows.append(row)
    start = {r.text: float(v[0]) for r, v in zip(reqs, values)}
    return StateTable(tuple(r.text for r in reqs), tuple(rows), start, diff)
