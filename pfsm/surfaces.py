"""The microscopic model as a function of the vector's continuous part: response surfaces.

A calibrated parameter file describes the robot at one setting of the behaviours' parameters
(their defaults, :func:`pfsm.grammar.default_continuous`).  Its ``surfaces`` block, written by
``pfsm calibrate`` from pymunk runs on a space-filling design (:mod:`calibrate.design`), says how
every calibrated quantity moves with them:

- the rate model's rates (:mod:`pfsm.ratemodel`), one surface per behaviour and move between
  joint floor-and-collision states (shared by the contexts, whose levels stay the file's),
  and the Braitenberg / light-following pair's, in both behaviours' inputs (:data:`PAIR_INPUTS`);
- eq. 1's calibrated step cost per ``(behaviour, f, c, m)`` cell, and the mean speeds;
- Table IV's speeds, delays and probabilities (for ``model="paper"``).

Each surface is a low-order polynomial (degree 0, 1 or 2, chosen by held-out error) in the
behaviour's **inputs**: Braitenberg's aggressivity ``a_BB`` (through ``log a``, as rates scale
with speed), its distance threshold ``d_BB`` (through the distance it reacts at,
:func:`pfsm.guards.threshold_distance`), light following's ``a_LF``, and the sensing distance of
the FSM's in-range conditions ``p_range`` (through its distance): the chain's OS, OC, WS, WC mean
"within the FSM's threshold distance" (:mod:`pfsm.guards`), and the rates are calibrated at it.
Every surface is used **anchored**: in its link space (log for rates, speeds and delays, logit
for probabilities, identity for costs) the file's value plus ``s(x) - s(x_0)``, ``x_0`` the
defaults, so a discrete-only vector (completed by behaviour) gets exactly the file's model.
Braitenberg's rates are further multiplied by a local correction from the design points' own
counts (:mod:`pfsm.correction`), also anchored at the defaults.

:func:`specialise` turns the file's :class:`~pfsm.params.MicroParams` into those of one FSM: its
behaviours' parameters, its sensing distance and what its conditions read at their thresholds
(:class:`pfsm.guards.GuardSemantics`).  Limits, said in the result's ``approximations``: one
sensing distance per FSM (:func:`pfsm.guards.fsm_sensing`).  A second slot of one behaviour
with other parameters steps by the surfaces read at its own parameters
(:attr:`pfsm.params.MicroParams.slots`); without surfaces it is read with the first slot's.  An
input within :data:`EXTRAPOLATION_TOLERANCE` of its design range is extrapolated; one farther
out is read at the range's nearest edge (held there), or extrapolated with ``extrapolate=True``;
either is recorded under ``extrapolated``, so every vector the grammar accepts gets an answer
and says where it was read.  A block fitted on another scenario or another parameter layout is
refused.
"""

from __future__ import annotations

__all__ = [
    "SURFACES_KIND",
    "EXTRAPOLATION_TOLERANCE",
    "SurfaceInput",
    "INPUTS",
    "INPUT_NAMES",
    "BEHAVIOR_INPUTS",
    "PAIR_NAME",
    "PAIR_INPUTS",
    "DEFAULT_INPUTS",
    "Surface",
    "ResponseSurfaces",
    "Specialised",
    "transform",
    "d_transform",
    "features",
    "surfaces_from_dict",
    "load_surfaces",
    "fsm_inputs",
    "specialise",
    "UNSEEN_LEVEL",
    "rate_ratios",
    "move_rates",
    "expm_small",
    "MovedRateModel",
]

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.correction import N_JOINT_STATES, LocalCorrection, kernel_ratio
from pfsm.errors import InvalidParams
from pfsm.guards import (
    GuardSemantics,
    d_threshold_distance,
    fsm_sensing,
    threshold_distance,
)
from pfsm.percepts import COLLISIONS, FLOORS
from pfsm.ratemodel import PAIR, RateModel, expm_small

#: The ``kind`` of the parameter file's ``surfaces`` block.
SURFACES_KIND = "pfsm-response-surfaces"
#: How far (in the vector's units) an input may lie outside its design range before the model
#: refuses it: a little extrapolation of a low-order surface is harmless, much is not.
EXTRAPOLATION_TOLERANCE = 0.05
_LINKS = ("log", "logit", "identity")


@dataclass(frozen=True)
class SurfaceInput:
    """One input of the surfaces: where it sits in a vector, its default and design range.

    Attributes
    ----------
    name : str
        ``a_BB``, ``d_BB``, ``a_LF`` or ``p_range``.
    behavior : str or None
        The behaviour whose parameter it is (None: ``p_range``, the in-range threshold).
    index : int
        Which of the behaviour's parameters.
    default : float
        Its value in a discrete-only vector (the grammar's default).
    low, high : float
        The design range the surfaces were fitted on.
    kind : str
        ``"log"`` (``log x``) or ``"distance"`` (the infrared distance of the threshold).
    """

    name: str
    behavior: str | None
    index: int
    default: float
    low: float
    high: float
    kind: str

    def with_range(self, low: float, high: float) -> SurfaceInput:
        return SurfaceInput(self.name, self.behavior, self.index, self.default, float(low),
                            float(high), self.kind)


#: The inputs and their default design ranges (``calibrate --design-box`` may narrow them).
INPUTS = (
    SurfaceInput("a_BB", "BB", 0, 0.5, 0.1, 1.0, "log"),
    SurfaceInput("d_BB", "BB", 1, 0.25, 0.13, 0.95, "distance"),
    SurfaceInput("a_LF", "LF", 0, 0.5, 0.1, 1.0, "log"),
    SurfaceInput("p_range", None, 0, 0.25, 0.13, 0.9, "distance"),
)
INPUT_NAMES = tuple(i.name for i in INPUTS)
#: The inputs each behaviour's quantities depend on (stop moves nothing by itself).
BEHAVIOR_INPUTS = {"BB": ("a_BB", "d_BB", "p_range"), "LF": ("a_LF", "p_range"), "SP": ()}
#: The rate surfaces' name of the Braitenberg / light-following pair
#: (:data:`pfsm.ratemodel.PAIR`), and the inputs they read: both behaviours'.
PAIR_NAME = "BB|LF"
PAIR_INPUTS = ("a_BB", "d_BB", "a_LF", "p_range")
DEFAULT_INPUTS = {i.name: i.default for i in INPUTS}
_BEHAVIORS = ("BB", "LF", "SP")
_N15 = N_JOINT_STATES  # the design counts moves between the joint states only


def transform(kind: str, x: float) -> float:
    """The input as a surface reads it: ``log x``, or the threshold's infrared distance (m)."""
    if kind == "log":
        return math.log(max(float(x), 1e-6))
    d = threshold_distance(float(x))
    return 0.2 if math.isinf(d) else d


def d_transform(kind: str, x: float) -> float:
    """Derivative of :func:`transform` with respect to ``x``."""
    if kind == "log":
        return 1.0 / max(float(x), 1e-6)
    return d_threshold_distance(float(x))


def features(z: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Polynomial features of standardised inputs and their Jacobian.

    Parameters
    ----------
    z : ndarray, shape (k,)
        Inputs standardised to ``[-1, 1]`` over the design range.
    degree : {0, 1, 2}

    Returns
    -------
    phi : ndarray, shape (m,)
        ``1``, then ``z_i``, then ``z_i z_j`` (``i <= j``) up to ``degree``.
    jac : ndarray, shape (m, k)
        ``d phi / d z``.
    """
    z = np.asarray(z, dtype=float)
    k = z.size
    phi, jac = [1.0], [np.zeros(k)]
    if degree >= 1:
        for i in range(k):
            phi.append(z[i])
            e = np.zeros(k)
            e[i] = 1.0
            jac.append(e)
    if degree >= 2:
        for i in range(k):
            for j in range(i, k):
                phi.append(z[i] * z[j])
                e = np.zeros(k)
                e[i] += z[j]
                e[j] += z[i]
                jac.append(e)
    return np.array(phi), np.array(jac)


@dataclass(frozen=True, eq=False)
class Surface:
    """``s(x) = beta . phi(z(x))`` over some of the inputs, in a link space.

    Attributes
    ----------
    inputs : tuple of str
        The inputs it reads, in order.
    degree : int
        Polynomial degree (0: constant; then the anchored value never moves).
    coef : ndarray, shape (m,)
    cov : ndarray, shape (m, m), or None
        Covariance of ``coef`` (from the fit's curvature), for standard errors.
    link : str
        ``log``, ``logit`` or ``identity``: the space the anchored sum is taken in.
    levels : ndarray, shape (E,), or None
        A rate surface's log-rate level in every context (``coef[0]`` is context 0's): the
        design's own rate at the defaults, which :func:`move_rates` needs to open a move the
        file never shows and to raise a rare one by what the design saw, not by a ratio.
    bounds : (float, float) or None
        The smallest and largest ``coef . phi`` over the design points: a rate surface is read
        clamped to them, so a polynomial fitted on few events never extrapolates between design
        points beyond what it fitted at them.
    """

    inputs: tuple[str, ...]
    degree: int
    coef: np.ndarray
    cov: np.ndarray | None = None
    link: str = "log"
    levels: np.ndarray | None = None
    bounds: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if self.link not in _LINKS:
            raise InvalidParams(f"surface link {self.link!r}; allowed: {', '.join(_LINKS)}")
        coef = np.asarray(self.coef, dtype=float).reshape(-1)
        m = features(np.zeros(len(self.inputs)), self.degree)[0].size
        if coef.size != m or not np.isfinite(coef).all():
            raise InvalidParams(f"a surface of degree {self.degree} over {len(self.inputs)} "
                                f"input(s) needs {m} finite coefficients, not {coef.size}")
        object.__setattr__(self, "coef", coef)
        if self.cov is not None:
            cov = np.asarray(self.cov, dtype=float)
            if cov.shape != (m, m) or not np.isfinite(cov).all():
                raise InvalidParams(f"a surface's covariance must be a finite {m} x {m} matrix")
            object.__setattr__(self, "cov", cov)
        if self.levels is not None:
            levels = np.asarray(self.levels, dtype=float).reshape(-1)
            if self.link != "log" or not np.isfinite(levels).all():
                raise InvalidParams("a surface's levels must be finite log-rate levels of a "
                                    "log-link surface")
            object.__setattr__(self, "levels", levels)
        if self.bounds is not None:
            lo, hi = (float(v) for v in self.bounds)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise InvalidParams(f"a surface's bounds must be finite and ordered, not "
                                    f"{list(self.bounds)}")
            object.__setattr__(self, "bounds", (lo, hi))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"inputs": list(self.inputs), "degree": self.degree,
                               "coef": self.coef.tolist(), "link": self.link}
        if self.cov is not None:
            out["cov"] = self.cov.tolist()
        if self.levels is not None:
            out["levels"] = self.levels.tolist()
        if self.bounds is not None:
            out["bounds"] = list(self.bounds)
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Surface:
        return cls(tuple(str(x) for x in d["inputs"]), int(d["degree"]),
                   np.asarray(d["coef"], dtype=float),
                   None if d.get("cov") is None else np.asarray(d["cov"], dtype=float),
                   str(d.get("link", "log")),
                   None if d.get("levels") is None else np.asarray(d["levels"], dtype=float),
                   None if d.get("bounds") is None else tuple(d["bounds"]))


def _link(link: str, v: float) -> float:
    if link == "log":
        return math.log(v)
    if link == "logit":
        return math.log(v / (1.0 - v))
    return v


def _unlink(link: str, y: float) -> float:
    if link == "log":
        return math.exp(min(y, 700.0))
    if link == "logit":
        return 1.0 / (1.0 + math.exp(-y))
    return y


@dataclass(frozen=True, eq=False)
class ResponseSurfaces:
    """Every surface of a parameter file, its inputs, design and provenance.

    Attributes
    ----------
    inputs : tuple of SurfaceInput
        The inputs with the design ranges the surfaces were fitted on.
    rates : dict
        ``{(behavior, from, to): Surface}``, states named ``"GF NO"`` (the joint floor and
        collision state, ``f * 5 + c``); a hidden copy of a state moves as its observable state.
        ``behavior`` :data:`PAIR_NAME` holds the pair's.
    step_cost : dict
        ``{(behavior, f, c, m): Surface}`` (identity link) for eq. 1's calibrated step cost.
    speeds : dict
        ``{behavior: Surface}`` (log link) for the mean speeds.
    table_iv : dict
        ``{"speeds.BB" | "delays.T_OS_NO_BB" | "probabilities.BB.GF-BF": Surface}`` for Table
        IV's quantities (log link for speeds and delays, logit for probabilities).
    scenario : dict
        The base quantities of the scenario the design ran in.
    parameter_layout : tuple of int
        ``(N_BP, N_CP)`` of the vectors the inputs are read from.
    design : dict
        How the surfaces were obtained: method, points, episodes, seed, wall time.
    selection : dict
        The held-out error of every candidate family, and which was chosen.
    base : dict
        The parameter file's own numbers (for ``model="paper"``, laid over again per FSM).
    correction : LocalCorrection or None
        The design points' counts that correct the rates near them (:mod:`pfsm.correction`);
        None reads the surfaces alone.
    """

    inputs: tuple[SurfaceInput, ...]
    rates: dict = field(default_factory=dict)
    step_cost: dict = field(default_factory=dict)
    speeds: dict = field(default_factory=dict)
    table_iv: dict = field(default_factory=dict)
    scenario: dict = field(default_factory=dict)
    parameter_layout: tuple[int, int] = (2, 1)
    design: dict = field(default_factory=dict)
    selection: dict = field(default_factory=dict)
    base: dict = field(default_factory=dict, repr=False)
    correction: LocalCorrection | None = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def input(self, name: str) -> SurfaceInput:
        for i in self.inputs:
            if i.name == name:
                return i
        raise KeyError(name)

    # -- evaluation ----------------------------------------------------------------------

    def _z(self, names: Sequence[str], x: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
        """Standardised inputs and ``dz/dx`` (per input) at ``x``."""
        z, dz = np.empty(len(names)), np.empty(len(names))
        for k, n in enumerate(names):
            inp = self.input(n)
            lo, hi = transform(inp.kind, inp.low), transform(inp.kind, inp.high)
            c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
            if h == 0:
                z[k], dz[k] = 0.0, 0.0
                continue
            z[k] = (transform(inp.kind, x[n]) - c) / h
            dz[k] = d_transform(inp.kind, x[n]) / h
        return z, dz

    def delta(self, s: Surface, x: Mapping[str, float],
              grad: bool = False) -> float | tuple[float, dict[str, float]]:
        """``s(x) - s(x_0)`` in the link space, and with ``grad`` its derivative per input."""
        if s.degree == 0:
            return (0.0, {n: 0.0 for n in s.inputs}) if grad else 0.0
        z, dz = self._z(s.inputs, x)
        z0, _ = self._z(s.inputs, DEFAULT_INPUTS)
        phi, jac = features(z, s.degree)
        phi0, _ = features(z0, s.degree)
        d = float(s.coef @ (phi - phi0))
        if not grad:
            return d
        g = s.coef @ jac  # d s / d z
        return d, {n: float(g[k] * dz[k]) for k, n in enumerate(s.inputs)}

    def feature_deltas(self, keys, x: Mapping[str, float]) -> dict:
        """``{(inputs, degree): (dphi, jac)}``: ``phi(z(x)) - phi(z(x_0))`` ``(m,)`` and its
        derivative with respect to the raw inputs ``(m, k)``, once per surface family."""
        out = {}
        for key in keys:
            names, degree = key
            z, dz = self._z(names, x)
            phi, jac = features(z, degree)
            phi0 = self._cache.get(("phi0", key))
            if phi0 is None:
                phi0 = self._cache[("phi0", key)] = features(self._z(names, DEFAULT_INPUTS)[0],
                                                             degree)[0]
            out[key] = (phi - phi0, jac * dz[None, :])
        return out

    def compiled_rates(self, rm: Any) -> list:
        """Per family: ``(key, index arrays (b, e, s, s'), coefficients (k, m))`` of every
        move of rate model ``rm`` that has a surface: its open moves, and the moves it never
        shows that the design saw in that context (computed once per model)."""
        return [g[:3] for g in self._compiled_rates(rm)]

    def compiled_rate_terms(self, rm: Any) -> list:
        """Aligned with :meth:`compiled_rates`: per family ``(base, lo, hi, s0)``, each move's
        design rate at the defaults (``exp`` of its level there; NaN, the moved rate's own, when
        the surface has no level for that context), its clamp and ``coef . phi(x_0)``."""
        return [g[3] for g in self._compiled_rates(rm)]

    def compiled_pair_rates(self, rm: Any) -> list:
        """As :meth:`compiled_rates`, for the pair's rates ``rm.pair_rates[None]`` (index
        ``b`` always 0); empty when the model has none."""
        return [g[:3] for g in self._compiled_rates(rm, pair=True)]

    def compiled_pair_rate_terms(self, rm: Any) -> list:
        """Aligned with :meth:`compiled_pair_rates`, as :meth:`compiled_rate_terms`."""
        return [g[3] for g in self._compiled_rates(rm, pair=True)]

    def _compiled_rates(self, rm: Any, pair: bool = False) -> list:
        ck = ("pair rates" if pair else "rates", id(rm))
        hit = self._cache.get(ck)
        if hit is not None and hit[0] is rm:
            return hit[1]
        if pair and rm.pair_rates is None:
            self._cache[ck] = (rm, [])
            return []
        obs = [f"{FLOORS[f]} {COLLISIONS[c]}" for f, c in zip(rm.space.obs_f, rm.space.obs_c)]
        S, E = len(obs), rm.rates.shape[1]
        # a phase of a stay (``WF OC (stuck)``) is the file's structure: never opened into
        plain = [n == o for n, o in zip(rm.space.state_names, obs)]
        s0_of: dict[int, float] = {}  # coef . phi(x_0), once per surface
        groups: dict = {}
        tables = [(PAIR_NAME, rm.pair_rates)] if pair else \
            [(b, rm.rates[bi]) for bi, b in enumerate(_BEHAVIORS)]
        for bi, (b, R0) in enumerate(tables):
            for e, s, s2 in itertools.product(range(E), range(S), range(S)):
                sf = self.rates.get((b, obs[s], obs[s2])) if s != s2 else None
                if sf is None or sf.degree == 0:
                    continue
                if id(sf) not in s0_of:
                    z0, _ = self._z(sf.inputs, DEFAULT_INPUTS)
                    s0_of[id(sf)] = float(sf.coef @ features(z0, sf.degree)[0])
                s0 = s0_of[id(sf)]
                base = _design_base(sf, e, E, float(R0[e, s, s2]), plain[s] and plain[s2], s0)
                if base is None:
                    continue
                lo, hi = sf.bounds if sf.bounds is not None else (-math.inf, math.inf)
                g = groups.setdefault((sf.inputs, sf.degree), ([], [], []))
                g[0].append((bi, e, s, s2))
                g[1].append(sf.coef)
                g[2].append((base, min(lo, s0), max(hi, s0), s0))
        out = [(k, tuple(np.array(i).T), np.array(c), tuple(np.array(t).T))
               for k, (i, c, t) in groups.items()]
        self._cache[ck] = (rm, out)
        return out

    def compiled_costs(self) -> list:
        """Per family: ``(key, index arrays (b, f, c, m), coefficients (k, m))``."""
        hit = self._cache.get("costs")
        if hit is not None:
            return hit
        groups: dict = {}
        for (b, f, c, m), sf in self.step_cost.items():
            if sf.degree > 0:
                g = groups.setdefault((sf.inputs, sf.degree), ([], []))
                g[0].append((_BEHAVIORS.index(b), f, c, m))
                g[1].append(sf.coef)
        out = [(k, tuple(np.array(i).T), np.array(c)) for k, (i, c) in groups.items()]
        self._cache["costs"] = out
        return out

    def std_error(self, s: Surface, x: Mapping[str, float]) -> float:
        """Standard error of ``s(x) - s(x_0)`` from the coefficients' covariance (0 without)."""
        if s.cov is None or s.degree == 0:
            return 0.0
        z, _ = self._z(s.inputs, x)
        z0, _ = self._z(s.inputs, DEFAULT_INPUTS)
        dphi = features(z, s.degree)[0] - features(z0, s.degree)[0]
        return float(math.sqrt(max(0.0, dphi @ s.cov @ dphi)))

    def anchored(self, s: Surface, value: float, x: Mapping[str, float]) -> float:
        """The file's ``value`` moved by the surface to ``x`` (in the surface's link space)."""
        if value is None or not math.isfinite(value):
            return value
        if s.link == "log" and value <= 0:
            return value  # a move the file never shows stays closed
        if s.link == "logit" and not 0.0 < value < 1.0:
            return value
        return _unlink(s.link, _link(s.link, value) + self.delta(s, x))

    def correction_factors(self, rm: Any, x: Mapping[str, float]) -> dict:
        """``{behaviour index: (g, dg)}``: the local correction's factor ``c(x) / c(x_0)``
        ``(E, 15, 15)`` of every rate between joint states, and ``{input: dg/d input}``; empty
        without a correction (:mod:`pfsm.correction`)."""
        corr = self.correction
        if corr is None:
            return {}
        out = {}
        for b, Z, moves, expected, c0 in self._correction_data(rm):
            names = BEHAVIOR_INPUTS[b]
            z, dz = self._z(names, x)
            c, dc = kernel_ratio(z, Z, moves, expected, corr.bandwidth, corr.pseudo_events)
            out[_BEHAVIORS.index(b)] = (c / c0, {n: dc[k] * dz[k] / c0
                                                 for k, n in enumerate(names)})
        return out

    def _correction_data(self, rm: Any) -> list:
        """Per corrected behaviour: its points' standardised inputs, counted and expected moves
        (the surfaces' rates at each point times its exposure) and ``c(x_0)`` (cached per
        rate model)."""
        ck = ("correction", id(rm))
        hit = self._cache.get(ck)
        if hit is not None and hit[0] is rm:
            return hit[1]
        corr = self.correction
        names_all = [i.name for i in self.inputs]
        xs = [{**DEFAULT_INPUTS, **dict(zip(names_all, row))} for row in corr.points]
        moved = [_moved_rates(rm, self, xj)[0] for xj in xs]
        out = []
        for b in corr.behaviors:
            bi = _BEHAVIORS.index(b)
            moves, expo = corr.moves[b], corr.exposure[b]
            if moves.shape[1] != rm.rates.shape[1]:
                raise InvalidParams(
                    f"the surfaces' correction of {b} counts {moves.shape[1]} context(s); the "
                    f"file's rate model has {rm.rates.shape[1]}")
            names = BEHAVIOR_INPUTS[b]
            Z = np.array([self._z(names, xj)[0] for xj in xs])
            expected = expo[..., None] * np.array([R[bi, :, :_N15, :_N15] for R in moved])
            z0 = self._z(names, DEFAULT_INPUTS)[0]
            c0 = kernel_ratio(z0, Z, moves, expected, corr.bandwidth, corr.pseudo_events)[0]
            out.append((b, Z, moves, expected, c0))
        self._cache[ck] = (rm, out)
        return out

    # -- file ----------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The parameter file's ``surfaces`` block."""
        return {
            "kind": SURFACES_KIND,
            "inputs": [{"name": i.name, "behavior": i.behavior, "index": i.index,
                        "default": i.default, "low": i.low, "high": i.high, "transform": i.kind}
                       for i in self.inputs],
            "parameter_layout": {"N_BP": self.parameter_layout[0],
                                 "N_CP": self.parameter_layout[1]},
            "scenario": dict(self.scenario),
            "design": dict(self.design),
            "selection": dict(self.selection),
            "rates": [{"behavior": b, "from": s, "to": t, **v.to_dict()}
                      for (b, s, t), v in self.rates.items()],
            "step_cost": [{"behavior": b, "floor": FLOORS[f], "collision": COLLISIONS[c],
                           "black_seen": m, **v.to_dict()}
                          for (b, f, c, m), v in self.step_cost.items()],
            "speeds": {b: v.to_dict() for b, v in self.speeds.items()},
            "table_iv": {k: v.to_dict() for k, v in self.table_iv.items()},
            **({} if self.correction is None else {"correction": self.correction.to_dict()}),
        }


def surfaces_from_dict(block: Any, *, where: str, base: Mapping[str, Any] | None = None
                       ) -> ResponseSurfaces:
    """A :class:`ResponseSurfaces` from a parameter file's ``surfaces`` block (one
    :class:`InvalidParams` naming what is wrong otherwise)."""
    if not isinstance(block, Mapping) or block.get("kind") != SURFACES_KIND:
        raise InvalidParams(f"{where}: surfaces.kind must be {SURFACES_KIND!r}")
    try:
        known = {i.name: i for i in INPUTS}
        inputs = []
        for d in block["inputs"]:
            ref = known[str(d["name"])]
            lo, hi = float(d["low"]), float(d["high"])
            if not lo <= ref.default <= hi:
                raise ValueError(f"input {ref.name}: its default {ref.default:g} lies outside "
                                 f"[{lo:g}, {hi:g}]")
            inputs.append(ref.with_range(lo, hi))
        layout = block["parameter_layout"]
        out = ResponseSurfaces(
            inputs=tuple(inputs),
            rates={(r["behavior"], r["from"], r["to"]): Surface.from_dict(r)
                   for r in block.get("rates", [])},
            step_cost={(r["behavior"], FLOORS.index(r["floor"]), COLLISIONS.index(r["collision"]),
                        int(r["black_seen"])): Surface.from_dict(r)
                       for r in block.get("step_cost", [])},
            speeds={b: Surface.from_dict(v) for b, v in block.get("speeds", {}).items()},
            table_iv={k: Surface.from_dict(v) for k, v in block.get("table_iv", {}).items()},
            scenario=dict(block.get("scenario", {})),
            parameter_layout=(int(layout["N_BP"]), int(layout["N_CP"])),
            design=dict(block.get("design", {})),
            selection=dict(block.get("selection", {})),
            base=dict(base or {}),
            correction=None if block.get("correction") is None else
            LocalCorrection.from_dict(block["correction"], len(inputs)),
        )
    except InvalidParams as exc:
        raise InvalidParams(f"{where}: surfaces: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidParams(f"{where}: surfaces block is malformed ({exc})") from None
    for s in list(out.rates.values()) + list(out.step_cost.values()) + \
            list(out.speeds.values()) + list(out.table_iv.values()):
        unknown = [n for n in s.inputs if n not in INPUT_NAMES]
        if unknown:
            raise InvalidParams(f"{where}: surfaces read unknown input(s) {', '.join(unknown)}; "
                                f"allowed: {', '.join(INPUT_NAMES)}")
    return out


def load_surfaces(path: str | Path | None, *, scenario: Any) -> ResponseSurfaces | None:
    """The ``surfaces`` block of the parameter file at ``path`` (None: no file, or no block).

    A block fitted in another scenario than ``scenario`` is an :class:`InvalidParams`.
    """
    if path is None:
        return None
    from pfsm.paramfile import SURFACES, read_param_file

    data = read_param_file(path)
    block = data.get(SURFACES)
    if block is None:
        return None
    where = f"parameter file {str(path)!r}"
    surf = surfaces_from_dict(block, where=where, base=data)
    check_scenario(surf, scenario, where)
    return surf


def check_scenario(surf: ResponseSurfaces, scenario: Any, where: str) -> None:
    """Refuse surfaces fitted in another scenario (one line naming the first difference)."""
    if not surf.scenario:
        return
    mine = scenario.base()
    for k, v in surf.scenario.items():
        if k == "name":
            continue
        if k not in mine or _differs(mine[k], v):
            raise InvalidParams(
                f"{where}: its surfaces were fitted in another scenario ({k} = {v!r} there, "
                f"{mine.get(k)!r} here); calibrate them in this scenario")


def _differs(a: Any, b: Any) -> bool:
    try:
        return not np.allclose(np.asarray(a, dtype=float), np.asarray(b, dtype=float),
                               rtol=1e-9, atol=1e-12)
    except (TypeError, ValueError):
        return a != b


# --------------------------------------------------------------------------- one FSM


@dataclass(frozen=True, eq=False)
class Specialised:
    """The microscopic parameters of one FSM's continuous part.

    Attributes
    ----------
    params : MicroParams
        Rates, step costs and speeds at the FSM's inputs, its conditions read at their
        thresholds (``params.guards``); the file's own parameters when nothing moves.
    inputs : dict
        ``{input: value}`` the surfaces were read at (absent behaviours keep their defaults).
    sensing_m : float
        The sensing distance the chain's OS, OC, WS, WC mean.
    approximations : tuple of str
        What the model reads differently from the robot, in words.
    extrapolated : tuple of str
        Inputs outside their design range, each with how it was read (extrapolated, or held
        at the range's edge).
    """

    params: Any
    inputs: dict
    sensing_m: float
    approximations: tuple[str, ...] = ()
    extrapolated: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"inputs": dict(self.inputs), "sensing_m": self.sensing_m,
                "approximations": list(self.approximations),
                "extrapolated": list(self.extrapolated)}


def fsm_inputs(fsm: Any) -> tuple[dict[str, float], tuple[str, ...]]:
    """The surfaces' inputs of an FSM, and what had to be approximated to get one value each.

    A behaviour's parameters come from its first slot; a later slot of the same behaviour with
    other values is read with the first slot's (an approximation, named).  ``p_range`` is the
    threshold of the first in-range condition at a finite distance on a transition that can
    change the slot (:func:`pfsm.guards.live_transitions`), the default without one.
    """
    x = dict(DEFAULT_INPUTS)
    approx: list[str] = []
    first: dict[str, tuple[int, tuple[float, ...]]] = {}
    for st in fsm.states:
        b = _BEHAVIORS[st.behavior - 1]
        names = [i for i in INPUTS if i.behavior == b]
        vals = tuple(float(st.params[i.index]) if i.index < len(st.params) else i.default
                     for i in names)
        if b not in first:
            first[b] = (st.index, vals)
            for i, v in zip(names, vals):
                x[i.name] = v
        elif names and any(abs(v - w) > 1e-12 for v, w in zip(vals, first[b][1])):
            approx.append(f"slot {st.index} ({b}) is read with slot {first[b][0]}'s parameters "
                          f"{', '.join(f'{v:g}' for v in first[b][1])}: the model has one "
                          "parameter set per behaviour")
    sens = fsm_sensing(fsm)
    if sens.threshold is not None:
        x["p_range"] = sens.threshold
    approx.extend(sens.approximated)
    return x, tuple(approx)


def _read_at(surf: ResponseSurfaces, name: str, value: float, extrapolate: bool,
             out: list[str]) -> float:
    """Where the surfaces read input ``name``: the value itself inside its design range or
    within :data:`EXTRAPOLATION_TOLERANCE` of it (extrapolated), else the nearest edge of the
    range (held there), or the value with ``extrapolate``; every read outside is said in
    ``out``."""
    inp = surf.input(name)
    if inp.low <= value <= inp.high:
        return value
    text = (f"{name} = {value:g} lies outside the surfaces' design range "
            f"[{inp.low:g}, {inp.high:g}]")
    far = value < inp.low - EXTRAPOLATION_TOLERANCE or value > inp.high + EXTRAPOLATION_TOLERANCE
    if far and not extrapolate:
        edge = inp.low if value < inp.low else inp.high
        out.append(text + f" by more than {EXTRAPOLATION_TOLERANCE:g}: read at the range's "
                          f"edge {edge:g}")
        return edge
    out.append(text + ": extrapolated")
    return value


def specialise(params: Any, surfaces: ResponseSurfaces | None, fsm: Any, *,
               extrapolate: bool = False) -> Specialised:
    """The microscopic parameters of ``fsm``'s continuous part (see the module docstring).

    Parameters
    ----------
    params : MicroParams
        The parameter file's model (``load_params``), at the default parameters.
    surfaces : ResponseSurfaces or None
        The file's surfaces; None reads only the conditions' thresholds (the model's sensing
        distance then stays the default one).
    fsm : Fsm
    extrapolate : bool
        Extrapolate inputs far outside the design range instead of holding them at its edge.

    Raises
    ------
    InvalidParams
        Surfaces fitted on another parameter layout.
    """
    s0 = threshold_distance(DEFAULT_INPUTS["p_range"])
    x, approx = fsm_inputs(fsm)
    approx = list(approx)
    used = {_BEHAVIORS[s.behavior - 1] for s in fsm.states}
    sens = fsm_sensing(fsm)
    names = sorted({n for b in used for n in BEHAVIOR_INPUTS[b]} |
                   ({"p_range"} if sens.distance_m is not None else set()),
                   key=INPUT_NAMES.index)
    extrapolated: list[str] = []
    if surfaces is not None:
        layout = (fsm.shape.n_behavior_params, fsm.shape.n_condition_params)
        if layout != surfaces.parameter_layout:
            raise InvalidParams(
                f"the parameter file's surfaces read vectors with {surfaces.parameter_layout[0]} "
                f"behaviour and {surfaces.parameter_layout[1]} condition parameter(s) per slot "
                f"and condition; this FSM's shape has {layout[0]} and {layout[1]}")
        raw = dict(x)
        for n in names:
            x[n] = _read_at(surfaces, n, x[n], extrapolate, extrapolated)
        sensing = threshold_distance(x["p_range"]) if "p_range" in names else s0
        moved = any(x[n] != DEFAULT_INPUTS[n] for n in names)
    else:
        sensing, moved = s0, False
        off = [n for n in names if n != "p_range" and x[n] != DEFAULT_INPUTS[n]]
        if off:
            approx.append(f"{', '.join(off)} read at the default(s): the parameters have no "
                          "response surfaces (pfsm calibrate writes them)")
        if sens.distance_m is not None and abs(sens.distance_m - s0) > 1e-9:
            approx.append(f"in-range conditions ({sens.distance_m:.3f} m) read at the model's "
                          f"sensing distance {s0:.3f} m: the parameters have no response surfaces")
    guards = GuardSemantics(sensing)
    standard = all(guards.standard(g.id, float(g.params[0]) if g.params else 0.5)
                   for t in fsm.transitions for g in t.conditions)
    p = _moved_params(params, surfaces, x) if moved else params
    slots = None
    if surfaces is not None:
        slots = _own_slots(params, surfaces, fsm, raw, x, extrapolate, extrapolated)
        approx = [a for a in approx if "one parameter set per behaviour" not in a]
    if not standard or (sensing != s0 and params.start_range is not None):
        p = p.with_(guards=guards)  # the sensing distance is also what a start sees in range
        if slots is not None:
            slots = tuple(None if q is None else q.with_(guards=guards) for q in slots)
    if slots is not None:
        p = p.with_(slots=slots)
    return Specialised(p, {n: x[n] for n in names}, sensing, tuple(approx),
                       tuple(extrapolated))


def _own_slots(params: Any, surfaces: ResponseSurfaces, fsm: Any, raw: Mapping[str, float],
               x: Mapping[str, float], extrapolate: bool, extrapolated: list[str]) -> tuple | None:
    """Per slot, the parameters of a slot whose behaviour's parameters differ from the first
    slot of that behaviour (``raw``, as the vector gives them), read at its own values over
    the FSM's inputs ``x``; None when no slot differs."""
    out: list[Any] = []
    for st in fsm.states:
        b = _BEHAVIORS[st.behavior - 1]
        mine = dict(x)
        own = False
        for i in INPUTS:
            if i.behavior == b:
                v = float(st.params[i.index]) if i.index < len(st.params) else i.default
                own = own or abs(v - raw[i.name]) > 1e-12
                mine[i.name] = v
        if not own:
            out.append(None)
            continue
        notes: list[str] = []
        for n in BEHAVIOR_INPUTS[b]:
            if n != "p_range":
                mine[n] = _read_at(surfaces, n, mine[n], extrapolate, notes)
        extrapolated.extend(f"slot {st.index}: {t}" for t in notes)
        out.append(_moved_params(params, surfaces, mine))
    return None if all(q is None for q in out) else tuple(out)


class _FastRateModel:
    """Mixin: one step by :func:`expm_small` (numpy's BLAS: scipy's threads cost a 45 x 45
    exponential 12 ms on a loaded machine, numpy's 0.2 ms); behaviours that move nothing step
    by the identity."""

    def step_kernels(self, dt_s: float, m: int = 0) -> np.ndarray:
        Z = self.space.n_states * self.space.n_contexts
        rates = self.rates_at(m)
        out = []
        for b in (1, 2, 3):
            if not rates[b - 1].any():
                out.append(np.eye(Z))
                continue
            out.append(expm_small(self.generator(b, m) * dt_s))
        K = np.clip(np.stack(out), 0.0, None)  # rounding
        return K / K.sum(axis=2, keepdims=True)

    def pair_step_kernel(self, dt_s: float, m: int = 0) -> np.ndarray:
        K = np.clip(expm_small(self.generator(PAIR, m) * dt_s), 0.0, None)
        return K / K.sum(axis=1, keepdims=True)


#: The level a rate surface records for a context the design never saw its move in.
UNSEEN_LEVEL = -30.0


def _design_base(sf: Surface, e: int, n_contexts: int, r0: float, plain: bool,
                 s0: float) -> float | None:
    """The design's own rate at the defaults of move ``sf`` in context ``e``, NaN to scale the
    file's rate ``r0`` by the ratio alone, or None when the move stays out of the model."""
    seen = None if sf.levels is None else sf.levels[:n_contexts]
    if seen is None or (seen == UNSEEN_LEVEL).all():
        return math.nan if r0 > 0.0 else None  # nothing to scale, and the design never saw it
    if e < seen.size and seen[e] != UNSEEN_LEVEL:
        if r0 <= 0.0 and not plain:
            return None
        level = float(seen[e])
    else:
        # the file has the move in a context the design never saw it in:
        # it rises as the context with the highest design rate does
        if r0 <= 0.0:
            return None
        level = float(seen[seen != UNSEEN_LEVEL].max())
    return math.exp(level - sf.coef[0] + s0)


def rate_ratios(C: np.ndarray, dphi: np.ndarray, terms: tuple
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(base, ratio, inside)`` of a family's moves at ``phi(x) - phi(x_0) = dphi``: the ratio
    ``exp(s(x) - s(x_0))`` with ``s`` clamped to the surface's bounds, and whether ``s(x)`` lies
    inside them (outside, the ratio does not move with ``x``)."""
    base, lo, hi, s0 = terms
    sx = s0 + C @ dphi
    ratio = np.exp(np.minimum(np.clip(sx, lo, hi) - s0, 700.0))
    return base, ratio, (sx > lo) & (sx < hi)


def move_rates(r0: np.ndarray, base: np.ndarray, ratio: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Rates moved by their surfaces' ratios ``s(x) / s(x_0)``, and ``d rate / d log ratio``.

    A rate that falls is scaled (``r0 * ratio``: it never closes); one that rises gains what
    the design's own rate gains (``r0 + base * (ratio - 1)``), so a move the file sees rarely
    or never at the defaults is not multiplied into thousands of events per second by the
    ratio of two tiny numbers. A ``base`` of NaN (a surface without levels) scales the rate
    itself both ways. Identity at ``ratio = 1``, continuous, increasing.
    """
    base = np.where(np.isnan(base), r0, base)  # no design rate: scale the rate itself
    up = ratio > 1.0
    rate = np.where(up, r0 + base * (ratio - 1.0), r0 * ratio)
    weight = np.where(up, base * ratio, r0 * ratio)
    return rate, weight


def _moved_rates(rm: Any, surf: ResponseSurfaces, x: Mapping[str, float]
                 ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The rate model's rates (and rates after black, and the pair's) moved by the surfaces
    to ``x``: one ratio per move, applied to the rates after black too when the file has
    them."""
    rates_c, terms = surf.compiled_rates(rm), surf.compiled_rate_terms(rm)
    pair_c, pair_terms = surf.compiled_pair_rates(rm), surf.compiled_pair_rate_terms(rm)
    dphi = surf.feature_deltas({k for k, _, _ in rates_c + pair_c}, x)
    R = np.array(rm.rates, dtype=float)
    seen = None if rm.seen_rates is None else np.array(rm.seen_rates, dtype=float)
    for (key, idx, C), t in zip(rates_c, terms):
        base, ratio, _ = rate_ratios(C, dphi[key][0], t)
        R[idx] = move_rates(rm.rates[idx], base, ratio)[0]
        if seen is not None:
            seen[idx] = move_rates(rm.seen_rates[idx], base, ratio)[0]
    pair = None if rm.pair_rates is None else np.array(rm.pair_rates, dtype=float)[None]
    for (key, idx, C), t in zip(pair_c, pair_terms):
        base, ratio, _ = rate_ratios(C, dphi[key][0], t)
        pair[idx] = move_rates(rm.pair_rates[None][idx], base, ratio)[0]
    return R, seen, None if pair is None else pair[0]


def _moved_params(params: Any, surf: ResponseSurfaces, x: Mapping[str, float]) -> Any:
    """``params`` with every surface read at ``x`` (rate model or Table IV's quantities)."""
    speeds = dict(params.speeds_m_s)
    for b, s in surf.speeds.items():
        if b in speeds and speeds[b] > 0:
            speeds[b] = min(params.V_max_m_s, surf.anchored(s, speeds[b], x))
    if params.rates is None:
        return _moved_paper(params, surf, x)
    rm = params.rates
    R, seen, pair = _moved_rates(rm, surf, x)
    for bi, (g, _) in surf.correction_factors(rm, x).items():
        for table in (R, seen):
            if table is not None:
                table[bi, :, :_N15, :_N15] *= g
    costs_c = surf.compiled_costs()
    dphi = surf.feature_deltas({k for k, _, _ in costs_c}, x)
    cost = None if rm.step_cost is None else np.array(rm.step_cost)
    if cost is not None:
        for key, idx, C in costs_c:
            cost[idx] = np.clip(cost[idx] + C @ dphi[key][0], 0.0, 1.0)  # NaN stays NaN
    moved = MovedRateModel(rm.space, R, rm.own_context, cost, rm.name, seen, rm.lag_entry,
                           pair, rm.pair_lag_entry)
    return params.with_(rates=moved, speeds_m_s=speeds)


class MovedRateModel(_FastRateModel, RateModel):
    """A rate model read at a vector's continuous part (the file's, moved by the surfaces)."""


def _moved_paper(params: Any, surf: ResponseSurfaces, x: Mapping[str, float]) -> Any:
    """Table IV's quantities of the file moved to ``x``, loaded as the file is."""
    import copy

    from pfsm.params import params_from_dict

    data = copy.deepcopy(surf.base)
    for key, s in surf.table_iv.items():
        parts = key.split(".", 2)
        node = data
        try:
            for k in parts[:-1]:
                node = node[k]
            v = node[parts[-1]]
        except (KeyError, TypeError):
            continue
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            new = surf.anchored(s, float(v), x)
            if parts[0] == "speeds":
                new = min(new, params.V_max_m_s)
            node[parts[-1]] = new
    data.pop("rate_model", None)
    from pfsm.scenario import Scenario

    scenario = Scenario.from_dict(surf.scenario, source="surfaces") if surf.scenario else None
    if scenario is None:
        raise InvalidParams("the surfaces record no scenario; Table IV's model cannot be laid out")
    out = params_from_dict(data, scenario=scenario, source="surfaces", model="paper")
    return out.with_(name=params.name, P_i=params.P_i, sources=params.sources)
