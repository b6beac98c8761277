"""The vocabulary of structural findings: kinds, severities, :class:`Finding`, and the words for
percepts, states and transitions that every message uses (``docs/verification.md``).

The checks that produce findings are :mod:`verify.fsm_checks` (the FSM graph) and
:mod:`verify.chain_checks` (the reachable product chain); :func:`verify.structure.structural_findings`
assembles them.

Severities, lowest first: ``info`` (worth knowing, nothing to fix), ``warning`` (part of the design
does nothing, or does something odd), ``error`` (the task cannot be done, or the robot can stop for
good before it is done).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from pfsm.grammar import BEHAVIORS, CONDITIONS, Fsm, Transition
from pfsm.percepts import COLLISIONS, FLOORS, WF

__all__ = [
    "SEVERITIES",
    "SCOPES",
    "KINDS",
    "Percept",
    "Finding",
    "max_severity",
    "sort_findings",
    "percept_text",
    "percepts_text",
    "state_text",
    "guards_text",
    "transition_text",
    "condition_ids",
    "is_done",
]

SEVERITIES = ("info", "warning", "error")
#: ``fsm``: the FSM graph against every consistent percept; ``chain``: the reachable product chain.
SCOPES = ("fsm", "chain")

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

#: A percept ``(f, c, m)``: floor, collision state, black seen so far.
Percept = tuple[int, int, int]

_FLOOR_TEXT = {0: "grey floor", 1: "black floor", 2: "white floor"}
_COLLISION_TEXT = {
    0: "nothing in range",
    1: "obstacle sensed",
    2: "obstacle collision",
    3: "wall sensed",
    4: "wall collision",
}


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
        if self.scope not in SCOPES:
            raise ValueError(f"scope {self.scope!r}; allowed: {', '.join(SCOPES)}")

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
                {"floor": FLOORS[f], "collision": COLLISIONS[c], "black_seen": bool(m)}
                for f, c, m in self.percepts
            ],
        }


def max_severity(findings: Iterable[Finding]) -> str | None:
    """The highest severity among ``findings`` (``None`` when there are none)."""
    levels = [f.level for f in findings]
    return SEVERITIES[max(levels)] if levels else None


_KIND_ORDER = {k: i for i, k in enumerate(KINDS)}


def sort_findings(findings: Iterable[Finding]) -> list[Finding]:
    """Highest severity first, then in :data:`KINDS` order, FSM scope before chain scope, then
    by the states and transitions involved."""
    return sorted(findings, key=lambda f: (-f.level, _KIND_ORDER[f.kind], f.scope != "fsm",
                                           f.states, f.transitions))


# --------------------------------------------------------------------------- words


def percept_text(p: Percept) -> str:
    """``(f, c, m)`` in words, e.g. ``"grey floor, nothing in range, black not seen"``."""
    f, c, m = p
    return f"{_FLOOR_TEXT[f]}, {_COLLISION_TEXT[c]}, black {'seen' if m else 'not seen'}"


def percepts_text(ps: Sequence[Percept], limit: int = 3) -> str:
    """The first ``limit`` percepts in words, and how many more there are."""
    shown = "; ".join(f"({percept_text(p)})" for p in ps[:limit])
    more = len(ps) - limit
    return shown + (f"; and {more} more" if more > 0 else "")


def state_text(fsm: Fsm, q: int) -> str:
    """``"state 1 (LF, light following)"``."""
    b = BEHAVIORS[fsm.states[q].behavior]
    return f"state {q} ({b.short}, {b.name})"


def guards_text(guards: Iterable[int]) -> str:
    """Condition ids in words, joined by AND; a repeated condition reads once."""
    guards = list(dict.fromkeys(guards))
    return " AND ".join(f"'{CONDITIONS[g].description}' [{g}]" for g in guards)


def transition_text(fsm: Fsm, t: int) -> str:
    """``"transition 0 (0 -> 1, when 'no obstacles in range' [4])"``."""
    tr = fsm.transitions[t]
    return (f"transition {t} ({tr.source} -> {tr.destination}, when "
            f"{guards_text(g.id for g in tr.conditions)})")


def condition_ids(tr: Transition) -> tuple[int, ...]:
    """The distinct condition ids of a transition, sorted."""
    return tuple(sorted({g.id for g in tr.conditions}))


def is_done(p: Percept) -> bool:
    """Whether ``p`` is a done percept: white floor with black seen."""
    return p[0] == WF and p[2] == 1
