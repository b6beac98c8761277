"""Exact derivatives of the cost with respect to a vector's continuous part.

With response surfaces (:mod:`pfsm.surfaces`) the model of an FSM is a smooth function of its
inputs ``x`` (Braitenberg's ``a_BB``, ``d_BB``, light following's ``a_LF``, the in-range
threshold ``p_range``): every open rate is ``lambda_0 exp(s(x) - s(x_0))`` and every calibrated
step cost ``c_0 + s(x) - s(x_0)``.  So

    T dJ/dx_i = sum_b < dK_b/dx_i, H_b >  +  visits . dr/dx_i

with ``H`` and ``visits`` the adjoint of the exact evaluation (:func:`verify.sensitivity.adjoint`),
``dK_b/dx_i`` the Fréchet derivative of ``expm(Q_b dt)`` in the direction ``dQ_b/dx_i dt``
(the generator is linear in the rates, and ``d lambda / dx_i = lambda ds/dx_i``), and ``dr/dx_i``
the surfaces' derivative of the calibrated cells (the analytic cells through the speeds).

A vector position maps to an input when the model reads it: a slot's parameter that is its
behaviour's first slot's (later slots of the same behaviour are read with the first's, so their
derivative is 0), the first in-range threshold at a finite distance on a transition that can
change the slot (:func:`pfsm.guards.live_transitions`; the others, and every
floor threshold, change what a condition reads only by steps: derivative 0 almost everywhere).
Only the calibrated rate model is differentiated here (Table IV's model goes through its
formulas, ``model="paper"`` is refused).  The tests check every number against central
differences of the exact cost.
"""

from __future__ import annotations

__all__ = ["ContinuousGradient", "continuous_gradient"]

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.grammar import BEHAVIORS, Fsm
from pfsm.kernels import step_cost_terms
from pfsm.percepts import COLLIDING
from pfsm.ratemodel import PAIR
from pfsm.surfaces import (
    INPUTS,
    ResponseSurfaces,
    fsm_inputs,
    move_rates,
    rate_ratios,
    specialise,
)

from .sensitivity import _full_states, adjoint, expand_seen


@dataclass(frozen=True)
class ContinuousGradient:
    """``dJ/dx`` of one FSM: per surface input and per vector position.

    Attributes
    ----------
    cost : float
        The exact cost ``J`` at the vector.
    inputs : dict
        ``{input: value}`` read.
    d_inputs : dict
        ``{input: dJ/d input}``.
    d_vector : ndarray, shape (n_vars,)
        ``dJ/dv_j`` for every position of the vector (0 on the discrete part).
    positions : dict
        ``{position: input}`` of the positions with a derivative.
    """

    cost: float
    inputs: dict
    d_inputs: dict
    d_vector: np.ndarray = field(repr=False)
    positions: dict = field(default_factory=dict)
    approximations: tuple[str, ...] = ()
    wall_seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"cost": self.cost, "inputs": dict(self.inputs), "d_inputs": dict(self.d_inputs),
                "d_vector": self.d_vector.tolist(),
                "positions": {str(k): v for k, v in self.positions.items()},
                "approximations": list(self.approximations),
                "wall_seconds": self.wall_seconds}


def _generator(rm: Any, b: int, R_b: np.ndarray, m: int = 0) -> np.ndarray:
    """The generator of behaviour ``b`` with black seen ``m`` for rates ``R_b`` of either sign
    (it is linear in them): the model's own construction on the positive and the negative
    parts."""
    return (rm.generator_of(np.maximum(R_b, 0.0), b, m)
            - rm.generator_of(np.maximum(-R_b, 0.0), b, m))


def _positions(fsm: Fsm, surfaces: ResponseSurfaces) -> dict[int, str]:
    """``{vector position: input}`` of the positions the model reads through an input."""
    from pfsm.guards import fsm_sensing

    sh = fsm.shape
    nd, nbp, ncp = sh.n_discrete, sh.n_behavior_params, sh.n_condition_params
    ins = {(i.behavior, i.index): i.name for i in INPUTS if i.behavior}
    out: dict[int, str] = {}
    seen: set[int] = set()
    for st in fsm.states:
        if st.behavior in seen:
            continue
        seen.add(st.behavior)
        for k in range(nbp):
            name = ins.get((BEHAVIORS[st.behavior].short, k))
            if name is not None:
                out[nd + st.index * nbp + k] = name
    guard = fsm_sensing(fsm).guard  # the condition whose threshold is read as p_range
    if guard is not None and ncp:
        out[nd + sh.n_states * nbp + guard * ncp] = "p_range"
    return out


def continuous_gradient(fsm: Fsm, params: Any, surfaces: ResponseSurfaces, *,
                        horizon_steps: int | None = None,
                        extrapolate: bool = False) -> ContinuousGradient:
    """``dJ/dx`` of ``fsm``'s exact cost with respect to its continuous part.

    Parameters
    ----------
    fsm : Fsm
    params : MicroParams
        The parameter file's model (at the default parameters), with a rate model.
    surfaces : ResponseSurfaces
    horizon_steps : int, optional
    extrapolate : bool
        As :func:`pfsm.surfaces.specialise`.
    """
    from scipy.linalg import expm_frechet

    t0 = time.perf_counter()
    if params.rates is None:
        raise InvalidParams("derivatives with respect to the continuous part are taken on the "
                            "calibrated rate model; this parameter set is Table IV's "
                            "(use a file with rate_model, without --model paper)")
    sp = specialise(params, surfaces, fsm, extrapolate=extrapolate)
    p = sp.params
    adj = adjoint(fsm, p, horizon_steps)
    T = adj.T
    x, _ = fsm_inputs(fsm)
    names = list(sp.inputs)
    rm0, rm = params.rates, p.rates
    rates_c, costs_c = surfaces.compiled_rates(rm0), surfaces.compiled_costs()
    terms = surfaces.compiled_rate_terms(rm0)
    # the Braitenberg / light-following pair's rates, where the FSM has states of the pair
    pair_c = surfaces.compiled_pair_rates(rm0) if adj.H[3].any() else []
    pair_terms = surfaces.compiled_pair_rate_terms(rm0) if pair_c else []
    keys = {k for k, _, _ in rates_c + pair_c} | {k for k, _, _ in costs_c} | \
        {(s.inputs, s.degree) for s in surfaces.speeds.values()}
    dphi = surfaces.feature_deltas(keys, x)
    space = p.space
    n_s = fsm.shape.n_states
    q, f, c, m = _full_states(n_s, space)
    B = np.array(fsm.behaviors)[q]
    cost0 = None if rm0.step_cost is None else np.asarray(rm0.step_cost)
    table_now = None if rm.step_cost is None else np.asarray(rm.step_cost)
    mv, oa, sf = step_cost_terms(p)
    used = {int(b) for b in fsm.behaviors}
    d_inputs: dict[str, float] = {}
    # one rate table for both m, or one before and one after black was seen
    tables = rm0.seen_tables()
    # d rate / d s per move, the same for every input
    weights = {}
    for m_seen, R0 in tables:
        for (key, idx, C), t in zip(rates_c, terms):
            base, ratio, inside = rate_ratios(C, dphi[key][0], t)
            weights[m_seen, key] = move_rates(R0[idx], base, ratio)[1] * inside
    pair_weights = {}
    for (key, idx, C), t in zip(pair_c, pair_terms):
        base, ratio, inside = rate_ratios(C, dphi[key][0], t)
        pair_weights[key] = move_rates(rm0.pair_rates[None][idx], base, ratio)[1] * inside
    # the local correction multiplies a behaviour's rates by g(x): d(g R)/dx = g dR/dx + R dg/dx
    factors = surfaces.correction_factors(rm0, x)
    for name in names:
        total = 0.0
        if pair_c:
            dP = np.zeros((1,) + rm.pair_rates.shape)
            for key, idx, C in pair_c:
                if name in key[0]:
                    dP[idx] += pair_weights[key] * (C @ dphi[key][1][:, key[0].index(name)])
            for m_pair in ((None,) if rm.lag_entry is None else (0, 1)):
                if not dP.any():
                    break
                Q = rm.generator(PAIR, m_pair or 0) * p.dt_s
                dQ = _generator(rm, PAIR, dP[0], m_pair or 0) * p.dt_s
                _, dKz = expm_frechet(Q, dQ)
                total += float(np.sum(expand_seen(dKz, space, only_m=m_pair) * adj.H[3]))
        for m_seen, _ in tables:
            dR = np.zeros_like(rm.rates)
            for key, idx, C in rates_c:
                if name in key[0]:
                    col = key[0].index(name)
                    dR[idx] += weights[m_seen, key] * (C @ dphi[key][1][:, col])
            now = rm.rates_at(m_seen or 0)
            for bi, (g, dg) in factors.items():
                block = (bi, slice(None), slice(None, g.shape[1]), slice(None, g.shape[2]))
                dR[block] *= g
                if name in dg:
                    dR[block] += now[block] / g * dg[name]
            for b in used:
                if not dR[b - 1].any():
                    continue
                Q = rm.generator(b, m_seen or 0) * p.dt_s
                dQ = _generator(rm, b, dR[b - 1], m_seen or 0) * p.dt_s
                _, dKz = expm_frechet(Q, dQ)
                total += float(np.sum(expand_seen(dKz, space, only_m=m_seen) * adj.H[b - 1]))
        # rewards: calibrated cells by their surfaces, analytic ones through the speeds
        dtable = np.zeros((3, 3, 5, 2))
        for key, idx, C in costs_c:
            if name in key[0]:
                col = key[0].index(name)
                d = C @ dphi[key][1][:, col]
                inside = (table_now[idx] > 0.0) & (table_now[idx] < 1.0)
                dtable[idx] += np.where(inside, d, 0.0)
        for b_short, s in surfaces.speeds.items():
            if name not in s.inputs or s.degree == 0 or b_short not in ("BB", "LF"):
                continue
            bi = ("BB", "LF").index(b_short)
            col = s.inputs.index(name)
            v = p.speeds_m_s[b_short]
            if v >= p.V_max_m_s:
                continue
            dv = v * float(s.coef @ dphi[(s.inputs, s.degree)][1][:, col])
            colliding = np.isin(np.arange(5), sorted(COLLIDING))
            dr = np.where(colliding[None, :, None], 0.0,
                          -(1.0 - oa[None, :, None]) * sf[:, None, :] / p.V_max_m_s) * dv
            analytic = np.ones((3, 5, 2), dtype=bool) if cost0 is None else np.isnan(cost0[bi])
            dtable[bi] += np.where(analytic, dr, 0.0)
        total += float(adj.visits @ dtable[B - 1, f, c, m])
        d_inputs[name] = total / T
    pos = _positions(fsm, surfaces)
    dv = np.zeros(fsm.shape.n_vars)
    for j, name in pos.items():
        if name in d_inputs:
            dv[j] = d_inputs[name]
    return ContinuousGradient(adj.cost, {n: x[n] for n in names}, d_inputs, dv,
                              {j: n for j, n in pos.items() if n in d_inputs},
                              tuple(sp.approximations), time.perf_counter() - t0)
