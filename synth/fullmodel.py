"""A4's search space and objective: whole vectors on the exact calibrated model.

The microscopic model knows the vector's continuous part through the parameter file's response
surfaces (:mod:`pfsm.surfaces`), so one exact evaluation prices a whole vector.  It knows it
inside the surfaces' design ranges, with one parameter set per behaviour and one in-range
threshold per FSM.  :class:`BoxedVectorMap` makes the searched vectors exactly those the model
reads exactly: a row's continuous values ``u`` in ``[0, 1]`` become

- behaviour parameters with a surface input: ``low + u (high - low)`` over the input's design
  range, the same values in every slot of that behaviour (the first slot's);
- parameters no behaviour reads (light following's second, stop's): their defaults;
- in-range thresholds (conditions 3 and 4): the design range of ``p_range``, one value for the
  whole FSM (the first in-range condition's);
- floor thresholds (conditions 1, 2, 5, 6): ``FLOOR_BAND`` (0.15) for ``u < 1/2`` (the colour's
  band), ``FLOOR_WIDE`` (0.55) above (the band takes grey in too, :mod:`pfsm.guards`), never the
  band around one half where the robot's reading is a coin flip; "always" keeps its default.

:class:`SurfaceExactObjective` is the exact expected cost (:func:`pfsm.evaluate.expected_cost`)
of :func:`pfsm.surfaces.specialise`'s parameters: noise-free, seeds ignored.
"""

from __future__ import annotations

__all__ = ["FLOOR_BAND", "FLOOR_RANGE", "FLOOR_WIDE", "BoxedVectorMap", "SurfaceExactObjective",
           "u_of_vector"]

import time
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.grammar import BEHAVIORS, CONDITIONS, DEFAULT_SHAPE, FsmShape, decode, join
from pfsm.surfaces import ResponseSurfaces

#: The floor-condition thresholds of a band read as its colour, and of one that takes grey in
#: too (:mod:`pfsm.guards`); the coin-flip band around one half is left out.  The model reads
#: every threshold of one range alike, so A4 takes one of each, the narrowest.
FLOOR_RANGE = ((0.15, 0.45), (0.55, 0.85))

#: The width of a band read as its colour.  Pymunk favours the narrowest slightly where two
#: slots hand over to each other on grey: it fails under the sensors' noise in about 1 control
#: step of 20, so the two do not alternate strictly (wider bands practically never fail).
FLOOR_BAND = FLOOR_RANGE[0][0]

#: The threshold of a band that takes grey in too.  At 0.55 a white or black band fails on
#: grey in about 1 control step of 5 (from 0.6 on practically never; a grey band never), which
#: delays a hand-over on leaving a black patch; pymunk favours it (measured on a hand-over to
#: light following on "white or grey, black seen" and back on black).
FLOOR_WIDE = FLOOR_RANGE[1][0]


def _floor_threshold(u: float) -> float:
    return FLOOR_BAND if u < 0.5 else FLOOR_WIDE


def _floor_u(p: float) -> float:
    (a, b), (c, d) = FLOOR_RANGE
    if p <= 0.5:
        return 0.5 * (min(max(p, a), b) - a) / (b - a)
    return 0.5 + 0.5 * (min(max(p, c), d) - c) / (d - c)
_SHORT = {i: BEHAVIORS[i].short for i in BEHAVIORS.ids}


@dataclass(frozen=True, eq=False)
class BoxedVectorMap:
    """Rows ``[B D C u]`` (``u`` in ``[0, 1]``, one per continuous value) to full vectors.

    Parameters
    ----------
    surfaces : ResponseSurfaces
        Their inputs' design ranges.
    shape : FsmShape
    """

    surfaces: ResponseSurfaces
    shape: FsmShape = DEFAULT_SHAPE
    part: str = field(default="full", init=False)

    def continuous(self, discrete: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The continuous part of discrete part ``discrete`` at ``u``."""
        sh = self.shape
        d = np.asarray(discrete, dtype=float)
        u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        sl = sh.slices
        B = d[sl["B"]].astype(int)
        C = d[sl["C"]].astype(int)
        nbp, ncp = sh.n_behavior_params, sh.n_condition_params
        ins = {(i.behavior, i.index): i for i in self.surfaces.inputs if i.behavior}
        ab = np.empty(sh.n_states * nbp)
        first: dict[int, np.ndarray] = {}
        for q, b in enumerate(B):
            vals = np.empty(nbp)
            for k in range(nbp):
                inp = ins.get((_SHORT[int(b)], k))
                defaults = BEHAVIORS[int(b)].defaults
                if inp is None:
                    vals[k] = defaults[k] if k < len(defaults) else 0.5
                else:
                    vals[k] = inp.low + u[q * nbp + k] * (inp.high - inp.low)
            if int(b) in first:
                vals = first[int(b)]  # one parameter set per behaviour
            else:
                first[int(b)] = vals
            ab[q * nbp:(q + 1) * nbp] = vals
        off = sh.n_states * nbp
        pr = self.surfaces.input("p_range")
        ac = np.empty(C.size * ncp)
        p_range = None
        j0 = self._range_lead(d)
        if j0 is not None:
            p_range = pr.low + u[off + j0 * ncp] * (pr.high - pr.low)
        for j, c in enumerate(C):
            for k in range(ncp):
                x = u[off + j * ncp + k]
                if k > 0 or int(c) == 0:
                    defaults = CONDITIONS[int(c)].defaults
                    ac[j * ncp + k] = defaults[k] if k < len(defaults) else 0.5
                elif int(c) in (3, 4):
                    # one in-range threshold per FSM (a self-loop's, changing nothing, too)
                    ac[j * ncp + k] = p_range if p_range is not None else \
                        pr.low + x * (pr.high - pr.low)
                else:
                    ac[j * ncp + k] = _floor_threshold(x)
        return np.r_[ab, ac]

    def _range_lead(self, discrete: np.ndarray) -> int | None:
        """The condition whose threshold is the FSM's one in-range threshold: the first
        in-range condition outside a self-loop (None when there is none)."""
        sh = self.shape
        d = np.asarray(discrete, dtype=float)
        C = d[sh.slices["C"]].astype(int)
        D = d[sh.slices["D"]].astype(int)
        n_d = sh.n_states - 1
        for j, c in enumerate(C):
            t = j // sh.n_conditions  # the condition's transition, from state t // n_d
            if int(c) in (3, 4) and D[t] != t // max(n_d, 1):
                return j
        return None

    def smooth_positions(self, discrete: np.ndarray) -> tuple[int, ...]:
        """The positions of ``u`` (in ``[0, n_continuous)``) the model reads smoothly for
        discrete part ``discrete``: each behaviour's first slot's parameters that have a surface
        input, and the FSM's in-range threshold.  The floor thresholds it reads by bands, later
        slots of a behaviour and parameters without an input not at all."""
        sh = self.shape
        d = np.asarray(discrete, dtype=float)
        B = d[sh.slices["B"]].astype(int)
        nbp = sh.n_behavior_params
        ins = {(i.behavior, i.index) for i in self.surfaces.inputs if i.behavior}
        out, met = [], set()
        for q, b in enumerate(B):
            if int(b) in met:
                continue
            met.add(int(b))
            out += [q * nbp + k for k in range(nbp) if (_SHORT[int(b)], k) in ins]
        j0 = self._range_lead(d)
        if j0 is not None:
            out.append(sh.n_states * nbp + j0 * sh.n_condition_params)
        return tuple(out)

    def full(self, x: np.ndarray) -> np.ndarray:
        """The full validated vector of one row, shape (n_vars,)."""
        x = np.asarray(x, dtype=float)
        nd = self.shape.n_discrete
        return join(x[:nd], self.continuous(x[:nd], x[nd:]), self.shape)


def u_of_vector(vmap: BoxedVectorMap, vector: np.ndarray) -> np.ndarray:
    """A row ``[B D C u]`` whose :meth:`BoxedVectorMap.full` is as close as the box allows to
    ``vector`` (its continuous values clipped into their ranges)."""
    sh = vmap.shape
    v = np.asarray(vector, dtype=float)
    nd, nbp, ncp = sh.n_discrete, sh.n_behavior_params, sh.n_condition_params
    d, c = v[:nd], v[nd:]
    sl = sh.slices
    B = d[sl["B"]].astype(int)
    C = d[sl["C"]].astype(int)
    ins = {(i.behavior, i.index): i for i in vmap.surfaces.inputs if i.behavior}
    u = np.full(c.size, 0.5)
    for q, b in enumerate(B):
        for k in range(nbp):
            inp = ins.get((_SHORT[int(b)], k))
            if inp is not None:
                u[q * nbp + k] = (c[q * nbp + k] - inp.low) / (inp.high - inp.low)
    off = sh.n_states * nbp
    pr = vmap.surfaces.input("p_range")
    for j, cid in enumerate(C):
        i = off + j * ncp
        if int(cid) in (3, 4):
            u[i] = (c[i] - pr.low) / (pr.high - pr.low)
        elif int(cid) != 0:
            u[i] = _floor_u(c[i])
    return np.r_[d, np.clip(u, 0.0, 1.0)]


@dataclass(frozen=True, eq=False)
class SurfaceExactObjective:
    """Exact expected cost of whole vectors on the calibrated model with its surfaces.

    Parameters
    ----------
    vmap : BoxedVectorMap
    params : MicroParams
        The parameter file's model (at the default parameters).
    surfaces : ResponseSurfaces
    horizon_steps : int, optional
    """

    vmap: BoxedVectorMap
    params: object
    surfaces: ResponseSurfaces
    horizon_steps: int | None = None

    level = "micro-exact"

    def __post_init__(self) -> None:
        if self.surfaces is None:
            raise SynthesisError("the exact evaluation of whole vectors needs response surfaces")

    def cost(self, vector: np.ndarray) -> float:
        from pfsm.chain import build_chain
        from pfsm.evaluate import expected_cost
        from pfsm.surfaces import specialise

        fsm = decode(np.asarray(vector, dtype=float), self.vmap.shape)
        p = specialise(self.params, self.surfaces, fsm).params
        return float(expected_cost(build_chain(fsm, p), self.horizon_steps).expected_cost)

    def __call__(self, X, seeds=None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return np.array([self.cost(self.vmap.full(x)) for x in X])

    def timed(self, X, seeds=None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = np.empty((X.shape[0], 2))
        for i, x in enumerate(X):
            t0 = time.perf_counter()
            out[i, 0] = self.cost(self.vmap.full(x))
            out[i, 1] = time.perf_counter() - t0
        return out
