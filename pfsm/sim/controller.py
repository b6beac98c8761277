"""The FSM controller on the simulated robot: conditions of Table II on sensor readings.

Every control step the controller (1) updates the black-floor memories, (2) tries the active
state's transitions in vector order and takes the first whose conditions all hold, (3) runs
the (possibly new) active state's behaviour.  One transition at most per step, as in the
microscopic model.

Condition thresholds (the vector's ``A_C`` value ``p`` in ``[0, 1]``) act on the four ground
readings ``g_j`` (normalised grey level: black 0, grey 0.5, white 1) and on the largest
normalised infrared value ``x = max_i ir_i / 1023``:

======  ======================  ==========================================
id      condition               holds when
======  ======================  ==========================================
0       always                  always
1       grey floor              ``|g_j - 0.5| < p / 2`` for all four ``j``
2       white floor             ``g_j > 1 - p`` for all four ``j``
3       obstacles in range      ``x > p``  (walls count too)
4       no obstacles in range   ``x <= p``
5       black floor             ``g_j < p`` for all four ``j``
6       black floor seen        condition 5 held at some control step so far
======  ======================  ==========================================

Each floor condition is a band of width ``p`` around its nominal grey level, and holds when all
four ground sensors agree: the two front sensors lead the centre by 6 cm, so a mean over the
four would report black while the centre (which the cost reads) is still on grey.  Condition 6
keeps one memory per guard (its own threshold), updated every step whether or not its state is
active, from the first reading on.
"""

from __future__ import annotations

from dataclasses import dataclass

from pfsm.errors import SimulationError
from pfsm.grammar import Fsm
from pfsm.sim.behaviors import make_behavior
from pfsm.sim.robot import IR_MAX_VALUE, KHEPERA4, Khepera4

__all__ = ["CompiledGuard", "Controller"]

_KNOWN = frozenset(range(7))


@dataclass(frozen=True)
class CompiledGuard:
    """A condition with its threshold (``latch`` indexes the memory of condition 6)."""

    id: int
    threshold: float
    latch: int = -1


class Controller:
    """Runs a decoded :class:`~pfsm.grammar.Fsm` of any shape on sensor readings."""

    def __init__(self, fsm: Fsm, robot: Khepera4 = KHEPERA4):
        self.fsm = fsm
        self.behaviors = [make_behavior(s, robot) for s in fsm.states]
        self.behavior_ids = [s.behavior for s in fsm.states]
        self.latch_thresholds: list[float] = []
        table = []
        for q in range(fsm.shape.n_states):
            rows = []
            for t in fsm.transitions_from(q):
                guards = []
                for g in t.conditions:
                    if g.id not in _KNOWN:
                        raise SimulationError(
                            f"condition id {g.id} has no simulated implementation; "
                            f"implemented: {sorted(_KNOWN)}"
                        )
                    p = float(g.params[0]) if g.params else 0.5
                    if g.id == 6:
                        guards.append(CompiledGuard(6, p, len(self.latch_thresholds)))
                        self.latch_thresholds.append(p)
                    else:
                        guards.append(CompiledGuard(g.id, p))
                # infrared thresholds are compared with raw values (no division per step)
                rows.append((t.destination, tuple(
                    (c.id, c.threshold * (IR_MAX_VALUE if c.id in (3, 4) else 1.0), c.latch)
                    for c in guards
                )))
            table.append(tuple(rows))
        self.table = tuple(table)
        self.latches = [False] * len(self.latch_thresholds)
        self.state = fsm.initial_state

    @property
    def active(self):
        return self.behaviors[self.state]

    def needs_light(self) -> bool:
        return self.behaviors[self.state].needs_light

    def decide(self, ir: list[float], ground: list[float]) -> int:
        """Update memories, take at most one transition; return the active state."""
        g_hi = max(ground)  # every sensor darker than p  <=>  the brightest is
        g_lo = min(ground)
        latches = self.latches
        for i, p in enumerate(self.latch_thresholds):
            if not latches[i] and g_hi < p:
                latches[i] = True
        x = max(ir)  # raw; thresholds of conditions 3 and 4 are scaled to raw values above
        for dest, guards in self.table[self.state]:
            ok = True
            for cid, p, latch in guards:
                if cid == 0:
                    continue
                if cid == 4:
                    ok = x <= p
                elif cid == 3:
                    ok = x > p
                elif cid == 6:
                    ok = latches[latch]
                elif cid == 5:
                    ok = g_hi < p
                elif cid == 1:
                    ok = g_hi - 0.5 < 0.5 * p and 0.5 - g_lo < 0.5 * p
                elif cid == 2:
                    ok = g_lo > 1.0 - p
                else:
                    ok = False
                if not ok:
                    break
            if ok:
                if dest != self.state:
                    self.behaviors[dest].reset()
                self.state = dest
                break
        return self.state

    def wheels(self, ir: list[float], light: list[float] | None) -> tuple[float, float]:
        """Wheel speeds (m/s) of the active behaviour."""
        return self.behaviors[self.state].wheels(ir, light)
