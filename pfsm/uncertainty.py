"""Answers that carry the calibration's uncertainty: sound ranges over the 95 % intervals.

A calibrated parameter file gives a 95 % interval for every speed, delay and probability it
estimates (its ``intervals`` block, ``docs/cli.md``).  The **box** is every parameter set whose
numbers lie in those intervals (:func:`parameter_box`):

- a probability the file gives ranges over its interval;
- a probability the file does not give keeps Table IV's formula of the speeds and delays; each
  such formula is monotone in each speed and delay (eq. 4 is linear in the speed, a delay
  probability ``dt / T`` decreasing in ``T``, the reaching time ``E / v`` monotone in both),
  so its exact range over the speed and delay intervals is the range over their corners;
- the speeds also set the reward, which is affine (decreasing) in each speed, so its range per
  state is reached at the ends of the speed interval.

**Sound bounds** (:func:`interval_bounds`).  Every transition of the product chain from a state
on floor ``f`` in collision state ``c`` under behaviour ``b`` is ``F_b[f, f'] C_b[f, c, c']``,
each factor affine in the probabilities leaving ``f`` (at most two) and leaving ``c`` on ``f``
(at most two), so a row is **multilinear in at most four probabilities** and ``row . v`` is
extreme at one of the 16 corners of their box.  The chain is built at 16 points where every
uncertain probability takes one of two interior values, each row's 16 corner rows follow exactly
by affine extrapolation along each probability, and the interval-DTMC recursion (an adversary
choosing, at every state and step, any corner row and the worst reward)

``U_0 = 0,  U_{j+1} = r_max + max_corners (row . U_j)``  (``min`` and ``r_min`` for the lower)

bounds the expected cost of **every** parameter set of the box from above and below (induction
on ``j``: ``W_{j+1}(theta) = r(theta) + P(theta) W_j(theta) <= U_{j+1}``).  Bounded
probabilities use the same recursion with the target and stopping states fixed, unbounded ones
its iterates from 0 (a lower bound at any iteration) and from 1 (an upper bound at any
iteration).  The bounds are sound, not tight: the adversary may pick different parameters at
different states and steps, and the speeds of the reward apart from those of the formulas.

**Attained values** show how tight they are: the value at the nominal parameters, at the two
corners the signs of the exact finite differences point to, and at parameter sets drawn
uniformly within the box (the file carries no bootstrap replicates).  Each is a real parameter
set of the box, so the true range contains ``[min, max]`` of them; where attained and sound
meet (within 1e-9), the range is exact.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from pfsm import paramfile as pf
from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.grammar import Fsm
from pfsm.params import MicroParams, params_from_dict
from pfsm.perception import TRANSITIONS
from pfsm.requirements import (
    Cumulative,
    Globally,
    Next,
    Requirement,
    augmented,
    evaluate_requirements,
    parse_requirement,
    satisfying,
)
from pfsm.scenario import Scenario

__all__ = [
    "EXACT_TOL",
    "Uncertain",
    "ParameterBox",
    "QuantityRange",
    "IntervalResult",
    "parameter_box",
    "interval_bounds",
    "interval_analysis",
    "corner_models",
    "RobustRanking",
    "robust_rank",
]

#: Attained and sound bounds closer than this make a range exact.
EXACT_TOL = 1e-9
_UNBOUNDED_ITERATIONS = 20_000
# Where in its source state's transitions each transition sits (0 or 1): every row sees its
# floor transitions on bits 0-1 and its collision transitions on bits 2-3 of a corner index.
_POSITION = {}
for _name in TRANSITIONS:
    _src = _name.split("-")[0]
    _POSITION[_name] = sorted(t for t in TRANSITIONS if t.split("-")[0] == _src).index(_name)
_FLOORS = ("GF", "BF", "WF")


@dataclass(frozen=True)
class Uncertain:
    """One number of the box: ``name`` (dotted, as ``--sweep`` names it), its nominal value,
    its range and where the range comes from (``interval``, ``formula``)."""

    name: str
    nominal: float
    low: float
    high: float
    source: str

    def to_dict(self) -> dict:
        return {"name": self.name, "nominal": self.nominal, "low": self.low, "high": self.high,
                "source": self.source}


@dataclass(frozen=True, eq=False)
class ParameterBox:
    """The parameter sets within the calibration's intervals.

    Attributes
    ----------
    params : MicroParams
        The nominal parameters (the file as ``--params`` reads it).
    probabilities : ``{(behaviour, key): (low, high)}`` of every probability that varies.
    speeds : ``{behaviour: (low, high)}`` of the speeds that vary (the reward's).
    quantities : every varying number as an :class:`Uncertain`.
    fixed : names of the file's numbers without an interval (they keep their value).
    """

    params: MicroParams
    probabilities: Mapping[tuple[str, str], tuple[float, float]]
    speeds: Mapping[str, tuple[float, float]]
    quantities: tuple[Uncertain, ...]
    fixed: tuple[str, ...]

    @property
    def n_free(self) -> int:
        return len(self.probabilities) + len(self.speeds)

    @cached_property
    def corner_params(self) -> tuple[tuple[MicroParams, ...], tuple[MicroParams, MicroParams]]:
        """The 16 parameter sets of :func:`corner_models` (every varying probability at 1/2 or
        3/4 of its interval, by its corner bit) and the two with the speeds at their ends."""
        pts = {k: (lo + 0.5 * (hi - lo), lo + 0.75 * (hi - lo))
               for k, (lo, hi) in self.probabilities.items()}
        corners = tuple(self.point({k: v[(c >> _bits(*k)) & 1] for k, v in pts.items()},
                                   name="corner") for c in range(16))
        mid = {k: v[0] for k, v in pts.items()}
        ends = tuple(self.point(mid, {b: r[e] for b, r in self.speeds.items()}, name="speed end")
                     for e in (0, 1))
        return corners, ends

    def point(self, probabilities: Mapping[tuple[str, str], float] | None = None,
              speeds: Mapping[str, float] | None = None, *, name: str = "box") -> MicroParams:
        """The parameter set with the given probabilities and speeds (others nominal)."""
        p = self.params
        if probabilities:
            # a file may give "X-Y" and "X-Y@F" together, so values are replaced in place
            # (with_probability("X-Y") would drop the floor's own "X-Y@F")
            new = tuple(dataclasses.replace(q, value=float(probabilities[(q.behavior, q.key)]))
                        if (q.behavior, q.key) in probabilities else q for q in p.probabilities)
            p = p.with_(probabilities=new)
        if speeds:
            p = p.with_(speeds_m_s={**p.speeds_m_s, **{b: float(v) for b, v in speeds.items()}})
        return p.with_(name=name)


def _interval(node: Any) -> tuple[float, float] | None:
    if isinstance(node, (list, tuple)) and len(node) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in node):
        lo, hi = float(node[0]), float(node[1])
        return (lo, hi) if lo <= hi else (hi, lo)
    return None


def parameter_box(data: Mapping[str, Any], *, scenario: Scenario,
                  source: str = "parameter file") -> ParameterBox:
    """The box of a parameter file's object (:func:`pfsm.paramfile.read_param_file`).

    Raises :class:`InvalidParams` when the file has no ``intervals`` block or no interval in it.
    """
    iv = data.get(pf.INTERVALS)
    if not isinstance(iv, Mapping) or not iv:
        raise InvalidParams(f"{source}: --interval needs a parameter file with an 'intervals' "
                            "block (pfsm calibrate writes one); this one has none")
    params = params_from_dict(data, scenario=scenario, source=source, model="paper")
    fixed: list[str] = []
    # speeds and delays with an interval: their corners give the formulas' ranges
    knobs: list[tuple[str, str, tuple[float, float]]] = []
    for group in (pf.SPEEDS, pf.DELAYS):
        for key, value in dict(data.get(group, {})).items():
            rng = _interval(dict(iv.get(group, {})).get(key))
            if value is None or rng is None:
                fixed.append(f"{group}.{key}")
                continue
            lo, hi = min(rng[0], float(value)), max(rng[1], float(value))
            if group == pf.DELAYS:
                lo = max(lo, 1e-9)
            if hi > lo:
                knobs.append((group, str(key), (lo, hi)))
    given = {b: dict(t) for b, t in dict(data.get(pf.PROBABILITIES, {})).items()}
    given_iv = {b: dict(t) for b, t in dict(iv.get(pf.PROBABILITIES, {})).items()}
    corner_values: dict[tuple[str, str], list[float]] = {}
    if knobs:
        for ends in itertools.product(*[(k[2][0], k[2][1]) for k in knobs]):
            d = {g: dict(data.get(g, {})) for g in (pf.SPEEDS, pf.DELAYS)}
            for (g, key, _), v in zip(knobs, ends):
                d[g][key] = v
            try:
                corner = params_from_dict({**data, **d}, scenario=scenario, source=source,
                                          model="paper")
            except InvalidParams as exc:
                raise InvalidParams(f"{source}: a corner of the speed and delay intervals is "
                                    f"not a valid parameter set: {exc}") from None
            for p in corner.probabilities:
                corner_values.setdefault((p.behavior, p.key), []).append(p.value)
    probs: dict[tuple[str, str], tuple[float, float]] = {}
    quantities: list[Uncertain] = []
    for p in params.probabilities:
        base = p.key.partition("@")[0]
        table = given.get(p.behavior, {})
        name = f"{pf.PROBABILITIES}.{p.behavior}.{p.key}"
        if p.key in table or base in table:
            rng = _interval(given_iv.get(p.behavior, {}).get(p.key if p.key in table else base))
            how = "interval"
            if rng is None:
                fixed.append(name)
                continue
        elif (p.behavior, p.key) in corner_values:
            vals = corner_values[(p.behavior, p.key)]
            rng, how = (min(vals), max(vals)), "formula"
        else:
            continue
        lo = max(0.0, min(rng[0], p.value))
        hi = min(1.0, max(rng[1], p.value))
        if hi > lo:
            probs[(p.behavior, p.key)] = (lo, hi)
            quantities.append(Uncertain(name, p.value, lo, hi, how))
    speeds: dict[str, tuple[float, float]] = {}
    for g, key, (lo, hi) in knobs:
        if g == pf.SPEEDS:
            b = key if key in params.speeds_m_s else key.upper()
            speeds[b] = (lo, min(hi, params.V_max_m_s))
            quantities.append(Uncertain(f"speeds.{b}", float(params.speeds_m_s[b]), lo,
                                        speeds[b][1], "interval"))
        else:
            quantities.append(Uncertain(f"delays.{key}", float(data[pf.DELAYS][key]), lo, hi,
                                        "interval"))
    if not probs and not speeds:
        raise InvalidParams(f"{source}: its intervals leave every number of the model fixed; "
                            "allowed: a file with intervals of width > 0")
    return ParameterBox(params, probs, speeds, tuple(quantities), tuple(sorted(set(fixed))))


# --------------------------------------------------------------------------- corner models


@dataclass(frozen=True, eq=False)
class _Corners:
    """The augmented model at the box's corners, row by row (``P`` ``(16, N, N)``)."""

    P: np.ndarray
    nominal: Any  # augmented nominal model (labels, start row)
    reward_low: np.ndarray
    reward_high: np.ndarray
    names: list[str]


def _bits(b: str, key: str) -> int:
    """Which bit of a corner index the probability follows."""
    name = key.partition("@")[0]
    src = name.split("-")[0]
    return _POSITION[name] + (0 if src in _FLOORS else 2)


def corner_models(box: ParameterBox, fsm: Fsm) -> _Corners:
    """The augmented chain of ``fsm`` at the 16 corners of every row's box (see the module)."""
    corner_params, speed_params = box.corner_params
    models, names0 = [], None
    for corner in range(16):
        chain = build_chain(fsm, corner_params[corner])
        names = chain.state_names()
        if names0 is None:
            names0 = names
        elif names != names0:
            raise InvalidParams("the chain's reachable states change inside the intervals "
                                "(unexpected: interior points share one support)")
        models.append(augmented(chain).P)
        if corner == 0:
            nominal = augmented(chain)
    grid = np.stack(models).reshape((2, 2, 2, 2) + models[0].shape)  # axes: bits 3, 2, 1, 0
    # Each row is affine in each probability: from the values at 1/2 and 3/4 of the interval,
    # the value at its low end is 3 f(1/2) - 2 f(3/4) and at its high end 2 f(3/4) - f(1/2).
    for axis in range(4):
        a = np.take(grid, 0, axis=axis)
        c = np.take(grid, 1, axis=axis)
        grid = np.stack([3 * a - 2 * c, 2 * c - a], axis=axis)
    P = grid.reshape((16,) + models[0].shape)
    rewards = []
    for params in speed_params:
        chain = build_chain(fsm, params)
        if chain.state_names() != names0:
            raise InvalidParams("the chain's reachable states change with the speeds")
        rewards.append(augmented(chain).reward)
    return _Corners(P, nominal, np.minimum(*rewards), np.maximum(*rewards), names0)


def _robust(c: _Corners, req: Requirement, upper: bool) -> float:
    """The interval-DTMC bound of ``req``'s value at the start state (upper or lower)."""
    pick = np.max if upper else np.min
    P = c.P
    path = req.path
    if isinstance(path, Cumulative):
        r = c.reward_high if upper else c.reward_low
        U = np.zeros(P.shape[1])
        for _ in range(path.bound):
            U = r + pick(P @ U, axis=0)
        return float(U[0])
    if isinstance(path, Next):
        return float(pick(P @ satisfying(path.arg, c.nominal).astype(float), axis=0)[0])
    complement = isinstance(path, Globally)
    if complement:
        left = np.ones(P.shape[1], dtype=bool)
        right = ~satisfying(path.arg, c.nominal)
        upper = not upper
        pick = np.max if upper else np.min
    else:
        left, right = satisfying(path.left, c.nominal), satisfying(path.right, c.nominal)
    fixed = right | ~left
    if path.bound is not None:
        U = right.astype(float)
        for _ in range(path.bound):
            U = np.where(fixed, U, pick(P @ U, axis=0))
    else:
        # from above (upper) or below (lower): every iterate is a bound
        can = right.copy()
        support = (c.P > 1e-12).any(axis=0)  # extrapolation leaves rounding where P is 0
        while True:
            grow = left & ~can & support[:, can].any(axis=1)
            if not grow.any():
                break
            can |= grow
        U = (can if upper else right).astype(float)
        for _ in range(_UNBOUNDED_ITERATIONS):
            new = np.where(fixed | ~can, U, pick(P @ U, axis=0))
            if np.max(np.abs(new - U)) < 1e-15:
                U = new
                break
            U = new
    value = float(np.clip(U[0], 0.0, 1.0))
    return 1.0 - value if complement else value


def interval_bounds(box: ParameterBox, fsm: Fsm, requirements: Sequence[Requirement | str],
                    corners: _Corners | None = None) -> list[tuple[float, float]]:
    """Sound ``(low, high)`` of each requirement's value over the box (module docstring)."""
    c = corner_models(box, fsm) if corners is None else corners
    out = []
    for r in requirements:
        r = r if isinstance(r, Requirement) else parse_requirement(r)
        lo, hi = _robust(c, r, False), _robust(c, r, True)
        if r.kind == "P":
            lo, hi = max(0.0, lo), min(1.0, hi)
        out.append((lo, hi))
    return out


# --------------------------------------------------------------------------- the analysis


@dataclass(frozen=True)
class QuantityRange:
    """The cost or one property over the box.

    Attributes
    ----------
    name : ``cost`` or the property's PCTL text.
    nominal : its value at the nominal parameters.
    sound : ``(low, high)``: every parameter set of the box gives a value in it.
    attained : ``(low, high)``: the smallest and largest value of real parameter sets of the box
        (nominal, two corners, the samples): the true range contains it.
    exact : whether attained and sound meet (within :data:`EXACT_TOL`), so the range is exact.
    samples : summary of the sampled values (``n``, ``mean``, ``p2_5``, ``p50``, ``p97_5``).
    verdict : for a requirement with a bound: ``holds`` over the whole box, ``fails`` over the
        whole box, or ``depends``; None otherwise.
    """

    name: str
    nominal: float
    sound: tuple[float, float]
    attained: tuple[float, float]
    exact: bool
    samples: dict
    verdict: str | None = None

    def to_dict(self) -> dict:
        return {"name": self.name, "nominal": self.nominal, "sound": list(self.sound),
                "attained": list(self.attained), "exact": self.exact, "samples": self.samples,
                "verdict": self.verdict}


@dataclass(frozen=True)
class IntervalResult:
    """The cost and the properties of one FSM over the box."""

    quantities: tuple[QuantityRange, ...]
    box: ParameterBox = field(repr=False)
    samples: int
    rejected: int
    seed: int
    horizon_steps: int
    wall_seconds: float

    def quantity(self, name: str) -> QuantityRange:
        for q in self.quantities:
            if q.name == name:
                return q
        raise KeyError(name)

    def to_dict(self) -> dict:
        return {
            "cost": self.quantity("cost").to_dict(),
            "properties": [q.to_dict() for q in self.quantities if q.name != "cost"],
            "parameters": [u.to_dict() for u in self.box.quantities],
            "fixed": list(self.box.fixed),
            "samples": self.samples,
            "rejected_samples": self.rejected,
            "seed": self.seed,
            "method": "interval-DTMC bounds over 16 corner rows per state (sound); attained "
                      "values at the nominal point, two sign corners and uniform draws",
            "wall_seconds": self.wall_seconds,
        }

    def text(self) -> str:
        out = [f"over the calibration's 95 % intervals ({self.box.n_free} varying numbers, "
               f"{self.samples} draws; {self.wall_seconds:.2f} s):"]
        for q in self.quantities:
            tag = "exact" if q.exact else "sound"
            s = q.samples
            spread = (f"; draws {s['p2_5']:.6g} .. {s['p97_5']:.6g} (2.5-97.5 %)" if s["n"]
                      else "")
            verdict = f" -> {q.verdict}" if q.verdict else ""
            out.append(f"  {q.name}: nominal {q.nominal:.6g}, {tag} [{q.sound[0]:.6g}, "
                       f"{q.sound[1]:.6g}], attained [{q.attained[0]:.6g}, {q.attained[1]:.6g}]"
                       f"{spread}{verdict}")
        return "\n".join(out)


def _values(fsm: Fsm, params: MicroParams, reqs: Sequence[Requirement], T: int) -> np.ndarray:
    chain = build_chain(fsm, params)
    res = evaluate_requirements(reqs, chain)
    return np.array([r.value for r in res])


def interval_analysis(box: ParameterBox, fsm: Fsm, properties: Sequence[str] = (), *,
                      horizon_steps: int | None = None, samples: int = 200,
                      seed: int = 0) -> IntervalResult:
    """The cost of eq. 1 and each property of ``fsm`` over ``box``: sound and attained ranges
    and ``samples`` uniform draws (module docstring).

    Parameters
    ----------
    box : ParameterBox
    fsm : Fsm
    properties : sequence of str
        Requirements (:mod:`pfsm.requirements`).
    horizon_steps : int, optional
        ``T`` of the cost (the parameters' own by default).
    samples : int
        Parameter sets drawn uniformly within the box (>= 0).
    seed : int
        Seed of the draws.
    """
    from pfsm.seeding import make_generator

    t0 = time.perf_counter()
    T = box.params.horizon_steps if horizon_steps is None else int(horizon_steps)
    cost = parse_requirement(f'R{{"cost"}}=? [ C<={T + 1} ]')
    reqs = [cost] + [parse_requirement(p) for p in properties]
    scale = np.array([1.0 / T] + [1.0] * len(properties))
    corners = corner_models(box, fsm)
    sound = np.array(interval_bounds(box, fsm, reqs, corners)) * scale[:, None]
    nominal = _values(fsm, box.params, reqs, T) * scale
    seen = [nominal]
    # the corners the finite differences point to
    keys = list(box.probabilities)
    mids = {k: 0.5 * (a + b) for k, (a, b) in box.probabilities.items()}
    base = _values(fsm, box.point(mids, {b: 0.5 * sum(r) for b, r in box.speeds.items()}), reqs, T)
    slopes = np.zeros((len(keys) + len(box.speeds), len(reqs)))
    for i, k in enumerate(keys):
        lo, hi = box.probabilities[k]
        moved = _values(fsm, box.point({**mids, k: mids[k] + 0.25 * (hi - lo)},
                                       {b: 0.5 * sum(r) for b, r in box.speeds.items()}), reqs, T)
        slopes[i] = moved - base
    for j, (b, (_, hi)) in enumerate(box.speeds.items()):
        sp = {x: 0.5 * sum(r) for x, r in box.speeds.items()}
        moved = _values(fsm, box.point(mids, {**sp, b: hi}), reqs, T)
        slopes[len(keys) + j] = moved - base
    for q in range(len(reqs)):
        for sign in (1.0, -1.0):
            probs = {k: (box.probabilities[k][1] if sign * slopes[i, q] > 0 else
                         box.probabilities[k][0]) for i, k in enumerate(keys)}
            sp = {b: (r[1] if sign * slopes[len(keys) + j, q] > 0 else r[0])
                  for j, (b, r) in enumerate(box.speeds.items())}
            try:
                seen.append(_values(fsm, box.point(probs, sp), reqs, T) * scale)
            except InvalidParams:
                pass  # a corner outside the valid parameter sets (outflow > 1)
    rng, seed = make_generator(seed)
    drawn, rejected = [], 0
    for _ in range(max(0, int(samples))):
        probs = {k: rng.uniform(*box.probabilities[k]) for k in keys}
        sp = {b: rng.uniform(*r) for b, r in box.speeds.items()}
        try:
            drawn.append(_values(fsm, box.point(probs, sp), reqs, T) * scale)
        except InvalidParams:
            rejected += 1
    seen += drawn
    seen_a = np.array(seen)
    drawn_a = np.array(drawn) if drawn else np.zeros((0, len(reqs)))
    out = []
    for q, r in enumerate(reqs):
        lo, hi = float(sound[q, 0]), float(sound[q, 1])
        att = (float(seen_a[:, q].min()), float(seen_a[:, q].max()))
        col = drawn_a[:, q]
        summary = {"n": int(col.size)}
        if col.size:
            summary.update(mean=float(col.mean()), p2_5=float(np.percentile(col, 2.5)),
                           p50=float(np.percentile(col, 50)),
                           p97_5=float(np.percentile(col, 97.5)))
        verdict = None
        if not r.is_query:
            t_lo, t_hi = r.satisfied_by(lo * (T if q == 0 else 1)), \
                r.satisfied_by(hi * (T if q == 0 else 1))
            verdict = "holds" if (t_lo and t_hi) else ("fails" if not (t_lo or t_hi) else "depends")
        exact = abs(att[0] - lo) <= EXACT_TOL and abs(att[1] - hi) <= EXACT_TOL
        out.append(QuantityRange("cost" if q == 0 else r.text, float(nominal[q]), (lo, hi), att,
                                 exact, summary, verdict))
    return IntervalResult(tuple(out), box, len(drawn), rejected, int(seed), T,
                          time.perf_counter() - t0)


# --------------------------------------------------------------------------- robust ranking


@dataclass(frozen=True)
class RobustRanking:
    """The distinct chains of a ranking with the smallest worst-case cost over a box.

    A chain's worst case is at least its nominal cost (the nominal parameters are in the box),
    so chains are examined in order of nominal cost and the search stops once the next nominal
    cost reaches the ``k``-th smallest worst case found: the top ``k`` by worst case is exact
    (for the sound bounds), and most chains are never examined.

    Attributes
    ----------
    rank : the unconstrained :class:`pfsm.rank.RankResult` (nominal costs).
    worst : ``(n_distinct,)`` sound upper bound of each examined chain's cost over the box
        (``nan`` where not examined).
    robust_feasible : ``(n_distinct,)`` bool: examined, and every requirement holds at its
        sound worst bound over the box.
    representatives : ``(n_distinct,)`` index of each chain's representative vector.
    examined : chains whose bounds were computed.
    k : the size of the exact top list.
    wall_seconds : time of the robust bounds.
    """

    rank: Any
    worst: np.ndarray = field(repr=False)
    robust_feasible: np.ndarray = field(repr=False)
    representatives: np.ndarray = field(repr=False)
    examined: int
    k: int
    wall_seconds: float

    def top(self, k: int | None = None) -> list[dict]:
        """The robustly feasible chains of smallest worst-case cost (at most ``self.k``):
        ``vector``, ``cost`` (nominal), ``worst_cost``, ``equivalent_vectors``, ``chain``."""
        from pfsm.grammar import complete

        k = self.k if k is None else min(int(k), self.k)
        idx = np.flatnonzero(self.robust_feasible)
        order = idx[np.lexsort((self.representatives[idx], self.worst[idx]))]
        counts = np.bincount(self.rank.chain_of, minlength=self.rank.n_distinct)
        out = []
        for c in order[: max(0, k)]:
            v = complete(self.rank.vectors[self.representatives[c]].astype(float), self.rank.shape)
            out.append({"vector": v, "cost": float(self.rank.chain_costs[c]),
                        "worst_cost": float(self.worst[c]),
                        "equivalent_vectors": int(counts[c]), "chain": int(c)})
        return out


def _worst_costs(models: list[_Corners], T: int) -> np.ndarray:
    """Sound upper bounds of the cost of many chains at once (stacked by size)."""
    out = np.empty(len(models))
    sizes = np.array([m.P.shape[1] for m in models])
    for n in np.unique(sizes):
        members = np.flatnonzero(sizes == n)
        G = members.size
        P = np.stack([models[i].P.reshape(16 * n, n) for i in members])  # (G, 16 n, n)
        r = np.stack([models[i].reward_high for i in members])[:, :, None]  # (G, n, 1)
        U = np.zeros((G, n, 1))
        for _ in range(T + 1):  # C<=T+1 on the model with the auxiliary start state
            U = r + (P @ U).reshape(G, 16, n).max(axis=1)[:, :, None]
        out[members] = U[:, 0, 0] / T
    return out


def robust_rank(rank: Any, box: ParameterBox, requirements: Sequence[Requirement | str] = (),
                *, feasible: np.ndarray | None = None, k: int = 10,
                batch: int = 64) -> RobustRanking:
    """The ``k`` distinct chains of ``rank`` with the smallest worst-case cost over ``box``.

    Parameters
    ----------
    rank : RankResult
        :func:`pfsm.rank.rank_all` under ``box.params``.
    box : ParameterBox
    requirements : sequence
        A chain counts only when each requirement holds at its sound worst bound over the box.
    feasible : ``(n_distinct,)`` bool, optional
        The chains that meet the requirements at the nominal parameters
        (:class:`pfsm.constrained.FeasibleRanking`); the others are never examined.
    k : int
        Size of the (exact) top list, >= 1.
    batch : int
        Chains examined at a time.
    """
    from pfsm.constrained import representatives
    from pfsm.grammar import complete, decode

    t0 = time.perf_counter()
    k = max(1, int(k))
    reqs = [r if isinstance(r, Requirement) else parse_requirement(r) for r in requirements]
    reqs = [r for r in reqs if not r.is_query]
    reps = representatives(rank)
    pool = np.arange(rank.n_distinct) if feasible is None else np.flatnonzero(feasible)
    pool = pool[np.lexsort((reps[pool], rank.chain_costs[pool]))]
    worst = np.full(rank.n_distinct, np.nan)
    ok = np.zeros(rank.n_distinct, dtype=bool)
    examined = 0
    while examined < pool.size:
        kept = np.sort(worst[ok])
        if kept.size >= k and rank.chain_costs[pool[examined]] >= kept[k - 1]:
            break  # every chain left costs at least this much even at the nominal point
        todo = pool[examined: examined + batch]
        models = [corner_models(box, decode(complete(rank.vectors[reps[c]].astype(float),
                                                     rank.shape), rank.shape)) for c in todo]
        worst[todo] = _worst_costs(models, rank.horizon_steps)
        for m, c in zip(models, todo):
            ok[c] = all(_robustly_met(m, r) for r in reqs)
        examined += todo.size
    return RobustRanking(rank, worst, ok, reps, examined, k, time.perf_counter() - t0)


def _robustly_met(model: _Corners, req: Requirement) -> bool:
    """Whether ``req`` holds at its sound worst bound over the box."""
    worst = _robust(model, req, upper=req.op in ("<=", "<"))
    if req.kind == "P":
        worst = min(1.0, max(0.0, worst))
    return bool(req.satisfied_by(worst))
