"""What a condition with its threshold reads on the chain's percepts.

The chain's percept is ``(f, c, m)`` (:mod:`pfsm.percepts`); Table II's conditions read it at
their default thresholds (:data:`pfsm.percepts.CONDITION_TABLE`).  On the robot a threshold
changes what a condition means (:mod:`pfsm.sim.controller`):

- **in range** (3) and **not in range** (4) with threshold ``p`` compare the largest infrared
  value with ``p * 1023``: something is in range when a ray meets it within
  ``ir_distance(p * 1023)`` (:func:`pfsm.sim.sensors.ir_distance`).  The chain's OS, OC, WS and
  WC mean "within the model's sensing distance" (``sensing_m``), so a threshold whose distance
  is the model's reads them exactly.  Below the far reading ``120 / 1023`` every ray always
  reads more than the threshold (in range **always**); at ``p >= 1`` nothing ever does;
- **grey**, **white**, **black floor** (1, 2, 5) test every ground sensor against a band of
  width ``p`` (``|g - 0.5| < p / 2``, ``g > 1 - p``, ``g < p``) on readings with Gaussian noise,
  clipped to ``[0, 1]``.  On floor colour ``f`` under all four sensors the condition holds with
  a probability per control step that follows from the noise; it holds on ``f`` here when it
  fires within ten seconds on ``f`` with probability at least one half (a transition fires at
  the first control step its conditions hold).  So a black threshold above 0.4765 reads grey
  as black as well, a white threshold above 0.4765 reads grey as white, and a grey band wider
  than 0.017 reads grey;
- **black seen** (6) latches when all four sensors read below ``p``: on the chain it is ``m``
  (black seen) when it latches on black only, and **always** when it latches on grey too
  (with probability at least 1/2 within ten seconds on grey: thresholds above 0.4765; the
  robot usually spends longer than that on grey before it first sees black, and in pymunk a
  latch FSM's cost crosses half-way between its two readings at about that threshold).

A threshold whose meaning is none of these (two in-range thresholds at different distances in
one FSM) is read at the model's one sensing distance: :func:`fsm_sensing` says which thresholds
that approximates.  :class:`GuardSemantics` ``None`` in :class:`~pfsm.params.MicroParams`
means Table II at its default thresholds, as before thresholds were read.
"""

from __future__ import annotations

__all__ = [
    "FAR_READING",
    "DISTANCE_TOLERANCE_M",
    "GuardSemantics",
    "FsmSensing",
    "threshold_distance",
    "d_threshold_distance",
    "fsm_sensing",
    "live_transitions",
    "floor_hold_probability",
]

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from pfsm.percepts import BF, CONDITION_TABLE, FLOORS, GF, IN_RANGE, P_COLL, P_FLOOR, P_SEEN, WF

#: The infrared reading beyond the sensors' range, over 1023: a threshold below it always holds.
FAR_READING = 120.0 / 1023.0
#: Two in-range thresholds whose distances differ by less than this read as one.
DISTANCE_TOLERANCE_M = 0.0015
_IN, _OUT = 3, 4
_FLOOR_CONDITIONS = (1, 2, 5)
_LATCH = 6
_LEVEL = (0.5, 0.0, 1.0)  # grey level of GF, BF, WF under a ground sensor
#: Control steps in which a floor condition (or the latch) must fire with probability 1/2 to
#: hold on a floor: ten seconds there.  A transition fires at the first control step its
#: conditions hold, so what matters is whether it fires while the robot is on that floor,
#: not at one given step.
_WINDOW_STEPS = 10.0 / 0.032


def threshold_distance(p: float) -> float:
    """``ir_distance(p * 1023)``: where the noise-free infrared reading crosses ``p``; ``inf``
    below :data:`FAR_READING` (always in range) and 0 at ``p >= 1`` (never)."""
    from pfsm.sim.sensors import ir_distance

    if p < FAR_READING:
        return math.inf
    if p >= 1.0:
        return 0.0
    return float(ir_distance(p * 1023.0))


def d_threshold_distance(p: float) -> float:
    """``d threshold_distance / dp`` (m per unit threshold): the lookup table read backwards is
    piecewise linear, so this is one over its slope in the segment of ``p``."""
    from pfsm.sim.robot import IR_LOOKUP_DISTANCE_M as D
    from pfsm.sim.robot import IR_LOOKUP_VALUE as V

    v = p * 1023.0
    for i in range(len(D) - 1):
        if V[i] >= v >= V[i + 1] and V[i] != V[i + 1]:
            return float(1023.0 * (D[i + 1] - D[i]) / (V[i + 1] - V[i]))
    return 0.0


def _p_between(lo: float, hi: float, level: float, sigma: float) -> float:
    """``P(lo < g < hi)`` for ``g = clip(level + N(0, sigma), 0, 1)`` (mass at 0 and 1)."""
    from math import erf, sqrt

    def cdf(x: float) -> float:
        return 0.5 * (1.0 + erf((x - level) / (sigma * sqrt(2.0))))

    a, b = max(lo, 0.0), min(hi, 1.0)
    p = max(0.0, cdf(b) - cdf(a)) if b > a else 0.0
    if lo < 0.0 < hi:
        p += cdf(0.0)
    if lo < 1.0 < hi:
        p += 1.0 - cdf(1.0)
    return min(1.0, p)


@lru_cache(maxsize=4096)
def floor_hold_probability(cond: int, p: float, floor: int, sigma: float) -> float:
    """Probability per control step that floor condition ``cond`` with threshold ``p`` holds on
    every one of the four ground sensors lying on ``floor`` (noise ``sigma``, clipped)."""
    level = _LEVEL[floor]
    if cond == 1:
        band = (0.5 - p / 2.0, 0.5 + p / 2.0)
    elif cond == 2:
        band = (1.0 - p, math.inf)
    else:  # 5 and 6: below the threshold
        band = (-math.inf, p)
    return _p_between(band[0], band[1], level, sigma) ** 4


@dataclass(frozen=True)
class GuardSemantics:
    """What each guard (condition id and threshold) reads on the 30 percepts ``(f, c, m)``.

    Parameters
    ----------
    sensing_m : float
        The model's sensing distance: OS, OC, WS and WC mean "an obstacle or wall within it
        along an infrared ray".
    ground_noise : float
        Standard deviation of the ground sensors' additive noise (the simulated Khepera IV's).
    """

    sensing_m: float
    ground_noise: float = 0.03
    _cache: dict = field(default_factory=dict, repr=False, compare=False, hash=False)

    def mask(self, cond: int, p: float) -> np.ndarray:
        """``(30,)`` bool: where condition ``cond`` with threshold ``p`` holds."""
        key = (int(cond), float(p))
        hit = self._cache.get(key)
        if hit is None:
            hit = self._build(*key)
            hit.setflags(write=False)
            self._cache[key] = hit
        return hit

    def rows(self, guards) -> np.ndarray:
        """``(k, 30)`` bool: :meth:`mask` of every guard (``Guard`` objects of one transition)."""
        return np.stack([self.mask(g.id, g.params[0] if g.params else 0.5) for g in guards])

    def _build(self, cond: int, p: float) -> np.ndarray:
        base = CONDITION_TABLE.reshape(CONDITION_TABLE.shape[0], -1)
        if cond in (_IN, _OUT):
            d = threshold_distance(p)
            in_range = np.isin(P_COLL, sorted(IN_RANGE))
            if math.isinf(d):
                holds = np.ones(30, dtype=bool)
            elif d <= 0.0:
                holds = np.zeros(30, dtype=bool)
            else:  # within the model's sensing distance (see fsm_sensing for other distances)
                holds = in_range
            return holds if cond == _IN else ~holds
        if cond in _FLOOR_CONDITIONS:
            on = np.zeros(3, dtype=bool)
            for f in range(len(FLOORS)):
                q = floor_hold_probability(cond, p, f, self.ground_noise)
                on[f] = 1.0 - (1.0 - q) ** _WINDOW_STEPS >= 0.5
            return on[P_FLOOR]
        if cond == _LATCH:
            latch = [1.0 - (1.0 - floor_hold_probability(5, p, f, self.ground_noise))
                     ** _WINDOW_STEPS >= 0.5 for f in range(len(FLOORS))]
            if latch[GF] or latch[WF]:
                return np.ones(30, dtype=bool)  # latched from the first steps of a run
            if latch[BF]:
                return P_SEEN == 1
            return np.zeros(30, dtype=bool)
        return base[cond].copy()

    def standard(self, cond: int, p: float) -> bool:
        """Whether the guard reads exactly what Table II's condition reads at its default."""
        base = CONDITION_TABLE.reshape(CONDITION_TABLE.shape[0], -1)
        return bool(np.array_equal(self.mask(cond, p), base[cond]))


@dataclass(frozen=True)
class FsmSensing:
    """The in-range thresholds of an FSM and the one sensing distance the model reads them at.

    Attributes
    ----------
    distance_m : float or None
        The distance of the FSM's in-range thresholds (None: it has none at a finite distance,
        so any sensing distance reads it).
    distances_m : tuple of float
        Every distinct distance among them.
    approximated : tuple of str
        Thresholds read at another distance than their own, in words (empty when exact).
    threshold, guard : float or None, int or None
        The first of them the vector gives explicitly, and its position among the FSM's
        conditions (transition index times conditions per transition, plus its place): the
        threshold the surfaces read as ``p_range``.
    """

    distance_m: float | None
    distances_m: tuple[float, ...] = ()
    approximated: tuple[str, ...] = ()
    threshold: float | None = None
    guard: int | None = None


#: Reads the floor and latch conditions, which do not depend on the sensing distance.
_FLOOR_READER = GuardSemantics(sensing_m=math.nan)


def _can_fire(t) -> bool:
    """Whether some reading satisfies every condition of transition ``t`` together.

    In-range conditions compare one reading (the largest infrared value over 1023) with their
    thresholds: ``3`` needs it above ``p`` (possible below 1), ``4`` at or below ``p`` (possible
    from :data:`FAR_READING`, the reading with nothing in range), so together they need every
    ``3``'s threshold below every ``4``'s.  The other conditions read the floor and the latch,
    independent of the infrared, as the model reads them (:class:`GuardSemantics`).
    """
    above = [float(g.params[0]) if g.params else 0.5 for g in t.conditions if g.id == _IN]
    below = [float(g.params[0]) if g.params else 0.5 for g in t.conditions if g.id == _OUT]
    lo = max(above, default=-math.inf)
    hi = min(below, default=math.inf)
    if lo >= 1.0 or hi < FAR_READING or lo >= hi:
        return False
    floor = np.ones(30, dtype=bool)
    for g in t.conditions:
        if g.id not in (_IN, _OUT):
            floor &= _FLOOR_READER.mask(g.id, float(g.params[0]) if g.params else 0.5)
    return bool(floor.any())


def live_transitions(fsm) -> tuple:
    """The transitions that can change the FSM's slot, in vector order.

    A self-loop leaves the controller where it is whether it fires or not, a transition no
    reading satisfies (``3`` and ``4`` at one threshold) never fires, and the transitions of a
    slot the initial one cannot reach never run: none of them changes what the robot does, so
    their thresholds must not change the model either.
    """
    fires = {t.index: t.destination != t.source and _can_fire(t) for t in fsm.transitions}
    reached, todo = {fsm.initial_state}, [fsm.initial_state]
    while todo:
        q = todo.pop()
        for t in fsm.transitions_from(q):
            if fires[t.index] and t.destination not in reached:
                reached.add(t.destination)
                todo.append(t.destination)
    return tuple(t for t in fsm.transitions if fires[t.index] and t.source in reached)


def fsm_sensing(fsm, tolerance_m: float = DISTANCE_TOLERANCE_M) -> FsmSensing:
    """The sensing distance an FSM's in-range conditions (3 and 4) need.

    Thresholds below :data:`FAR_READING` (always in range) or at 1 (never) need no distance,
    nor do the conditions of a transition that cannot change the slot (:func:`live_transitions`:
    a self-loop, one that never fires, one from a slot never reached).  When the others do not
    share one distance (within ``tolerance_m``), the model reads them all at the distance of
    the first in vector order, and ``approximated`` names the others.
    """
    found: list[tuple[int, float, float]] = []
    explicit: tuple[float, int] | None = None
    n_c = fsm.shape.n_conditions
    for t in live_transitions(fsm):
        for k, g in enumerate(t.conditions):
            if g.id in (_IN, _OUT):
                p = float(g.params[0]) if g.params else 0.5
                d = threshold_distance(p)
                if 0.0 < d < math.inf:
                    found.append((t.index, p, d))
                    if explicit is None and g.params:
                        explicit = (p, t.index * n_c + k)
    if not found:
        return FsmSensing(None)
    distinct: list[float] = []
    for _, _, d in found:
        if all(abs(d - e) > tolerance_m for e in distinct):
            distinct.append(d)
    ref = found[0][2]
    approx = tuple(f"transition {t}: threshold {p:g} ({d:.3f} m) read at {ref:.3f} m"
                   for t, p, d in found if abs(d - ref) > tolerance_m)
    threshold, guard = explicit if explicit is not None else (None, None)
    return FsmSensing(ref, tuple(distinct), approx, threshold, guard)
