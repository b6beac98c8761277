"""Response surfaces fitted on a space-filling design (:mod:`calibrate.design`).

The surfaces (:mod:`pfsm.surfaces`) say how every calibrated quantity moves with the
behaviours' parameters.  Their fits:

- **rates**, one surface per behaviour (and the Braitenberg / light-following pair, in both
  behaviours' inputs) and move ``s -> s'`` between joint floor-and-collision states: a
  Poisson regression of the moves over their exposure at every design point and context,
  ``log mu = log tau + alpha_e + beta . phi(z)`` (one level ``alpha_e`` per context, slopes
  shared), with a ridge penalty ``lam |beta|^2 / 2`` on the slopes, so a move seen a few
  times keeps a flat surface while one seen thousands of times follows its data;
- **step costs** per ``(b, f, c, m)`` cell and **speeds** per behaviour: weighted least squares
  of the cell means (weights: steps) and of the log speeds, with the same ridge;
- **Table IV's quantities**: weighted least squares in link space, log for speeds and delays
  (weights: sojourns), logit for probabilities (weights ``n p (1 - p)``, the inverse variance
  of a logit), probabilities clipped to ``[1e-5, 1 - 1e-5]``.

``phi`` is a polynomial of degree 0, 1 or 2 in the behaviour's standardised inputs
(:func:`pfsm.surfaces.features`).  The degree and the ridge weight are chosen per surface by
the error on held-out design points (leave one point out: Poisson log-likelihood for rates,
weighted squared error for the others): the simplest candidate (lowest degree, strongest ridge)
within :data:`POISSON_TOLERANCE` (:data:`WLS_TOLERANCE`) of the best, so a move seen thousands of
times gets the slopes its data show and a rare one stays flat; ``selection`` records, per
family, every candidate's summed held-out score and how many surfaces chose each.  Each surface
keeps the covariance of its coefficients (the inverse curvature of the penalised fit; for least
squares scaled by the residual variance).

Braitenberg's rates are also **corrected locally** by the design points' own counts
(:mod:`pfsm.correction`): the surfaces keep several of its moves flat that change tenfold
across the box, and the kernel-smoothed ratio of the points' counts to the surfaces' expected
counts follows them near the points. The file stores the counts (``surfaces.correction``).
"""

from __future__ import annotations

__all__ = [
    "DEGREES",
    "RIDGE",
    "POISSON_TOLERANCE",
    "WLS_TOLERANCE",
    "CORRECTED_BEHAVIORS",
    "CORRECTION_BANDWIDTH",
    "CORRECTION_PSEUDO_EVENTS",
    "SurfaceFit",
    "fit_poisson",
    "fit_wls",
    "fit_surfaces",
    "calibrate_surfaces",
]

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.correction import LocalCorrection
from pfsm.errors import InvalidLog
from pfsm.percepts import COLLISIONS, FLOORS
from pfsm.scenario import Scenario
from pfsm.surfaces import (
    BEHAVIOR_INPUTS,
    INPUTS,
    PAIR_INPUTS,
    PAIR_NAME,
    UNSEEN_LEVEL,
    ResponseSurfaces,
    Surface,
    SurfaceInput,
    features,
    transform,
)

from .design import PointStats

DEGREES = (0, 1, 2)
RIDGE = (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0)
#: Held-out log-likelihood a wigglier rate surface must gain to be chosen.
POISSON_TOLERANCE = 1.0
#: Relative held-out error a wigglier least-squares surface must gain to be chosen.
WLS_TOLERANCE = 0.05
#: Behaviours whose rates the design points' own counts correct near them
#: (:mod:`pfsm.correction`). Light following's were measured worse with it: on two panels of
#: whole vectors the mean absolute error rose by 0.002-0.003 against Braitenberg's alone.
CORRECTED_BEHAVIORS = ("BB",)
#: The correction's bandwidth (standardised units: the box spans [-1, 1] per input) and
#: pseudo-events, chosen on two panels of whole vectors (0.1-0.3 and 1-10 were tried).
CORRECTION_BANDWIDTH, CORRECTION_PSEUDO_EVENTS = 0.2, 3.0
_NAMES15 = [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(15)]
_BEHAVIORS = ("BB", "LF", "SP")


def _z(inputs: Sequence[SurfaceInput], names: Sequence[str], x: Mapping[str, float]) -> np.ndarray:
    by = {i.name: i for i in inputs}
    out = []
    for n in names:
        i = by[n]
        lo, hi = transform(i.kind, i.low), transform(i.kind, i.high)
        c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
        out.append(0.0 if h == 0 else (transform(i.kind, x[n]) - c) / h)
    return np.array(out)


def _design_matrix(points: Sequence[PointStats], inputs, names, degree) -> np.ndarray:
    """``(n, m)`` features of every point (constant first)."""
    return np.stack([features(_z(inputs, names, p.x), degree)[0] for p in points])


# --------------------------------------------------------------------------- fits


def fit_poisson(counts: np.ndarray, exposure: np.ndarray, X: np.ndarray, lam: float,
                max_iter: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Penalised Poisson regression with one level per context and shared slopes.

    Parameters
    ----------
    counts, exposure : ndarray, shape (n, E)
        Moves and seconds at risk per design point and context (exposure 0: no row).
    X : ndarray, shape (n, m)
        Features per point, constant first (the constant is replaced by the context levels).
    lam : float
        Ridge weight on the slopes.

    Returns
    -------
    alpha : ndarray, shape (E,)
        Log-rate level of every context (``-inf``-like for a context without events).
    beta : ndarray, shape (m - 1,)
        Slopes.
    cov : ndarray, shape (m - 1, m - 1)
        Inverse curvature of the penalised log-likelihood in the slopes.
    """
    n, E = counts.shape
    S = X[:, 1:]
    k = S.shape[1]
    rows = [(j, e) for j in range(n) for e in range(E) if exposure[j, e] > 0]
    if not rows:
        return np.full(E, -30.0), np.zeros(k), np.zeros((k, k))
    J = np.array([r[0] for r in rows])
    Ei = np.array([r[1] for r in rows])
    y = counts[J, Ei]
    off = np.log(exposure[J, Ei])
    # design over (alpha_0 .. alpha_{E-1}, beta)
    A = np.zeros((len(rows), E + k))
    A[np.arange(len(rows)), Ei] = 1.0
    A[:, E:] = S[J]
    P = np.zeros(E + k)
    P[E:] = lam
    P[:E] = 1e-6  # keeps a context with no events finite
    theta = np.zeros(E + k)
    for e in range(E):  # start at each context's pooled rate
        m = Ei == e
        tot = y[m].sum()
        theta[e] = math.log(max(tot, 0.5) / exposure[J[m], e].sum()) if m.any() else -30.0
    def objective(th: np.ndarray) -> float:
        eta = np.clip(off + A @ th, -50, 50)
        return float(y @ eta - np.exp(eta).sum() - 0.5 * (P * th * th).sum())

    for _ in range(max_iter):
        eta = np.clip(off + A @ theta, -50, 50)
        mu = np.exp(eta)
        g = A.T @ (y - mu) - P * theta
        H = (A * mu[:, None]).T @ A + np.diag(P)
        try:
            step = np.linalg.solve(H, g)
        except np.linalg.LinAlgError:  # a huge rate swamps a context's tiny prior
            step = np.linalg.lstsq(H, g, rcond=None)[0]
        # Newton's step, halved while it lowers the penalised likelihood: on a few points
        # with one fast move a full step can overshoot into the clipped range and diverge
        base = float(y @ eta - mu.sum() - 0.5 * (P * theta * theta).sum())
        t = 1.0
        while t > 1e-4 and objective(theta + t * step) < base - 1e-12 * abs(base):
            t *= 0.5
        theta = theta + t * step
        if np.max(np.abs(t * step)) < 1e-9:
            break
    eta = np.clip(off + A @ theta, -50, 50)
    H = (A * np.exp(eta)[:, None]).T @ A + np.diag(P)
    try:
        cov = np.linalg.inv(H)
    except np.linalg.LinAlgError:
        cov = np.linalg.pinv(H)
    return theta[:E], theta[E:], cov[E:, E:]


def _poisson_loglik(y: np.ndarray, mu: np.ndarray) -> float:
    from scipy.special import gammaln

    mu = np.maximum(mu, 1e-300)
    return float(np.sum(y * np.log(mu) - mu - gammaln(y + 1.0)))


def fit_wls(y: np.ndarray, w: np.ndarray, X: np.ndarray, lam: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Weighted ridge least squares (the constant unpenalised); ``(coef, cov)``.

    ``cov`` is the inverse normal matrix scaled by the weighted residual variance.
    """
    keep = (w > 0) & np.isfinite(y)
    y, w, X = y[keep], w[keep], X[keep]
    m = X.shape[1]
    if y.size == 0:
        return np.zeros(m), np.zeros((m, m))
    # weights are normalised to a mean of one, so the ridge weight means the same for any count
    wn = w / w.mean()
    P = np.full(m, lam)
    P[0] = 0.0
    N = (X * wn[:, None]).T @ X + np.diag(P)
    coef = np.linalg.lstsq(N, (X * wn[:, None]).T @ y, rcond=None)[0]
    r = y - X @ coef
    dof = max(1, y.size - m)
    s2 = float(np.sum(wn * r * r) / dof)
    cov = np.linalg.pinv(N) * s2
    return coef, cov


# --------------------------------------------------------------------------- families


@dataclass
class _Family:
    """The moves (or cells) of one family and their data per point."""

    name: str
    names: tuple[str, ...]  # the inputs
    keys: list = field(default_factory=list)
    data: list = field(default_factory=list)  # per key: (y, w) or (counts, exposure)


def _rate_family(name: str, names: tuple[str, ...], moves: np.ndarray, expo: np.ndarray,
                 min_events: int) -> _Family:
    """The rate surfaces' family of ``name`` from the points' ``moves`` ``(n, E, 15, 15)`` and
    ``expo`` ``(n, E, 15)``: one key per move seen ``min_events`` times or more."""
    fam = _Family(f"rates {name}", names)
    tot = moves.sum(axis=(0, 1))
    for s in range(15):
        for s2 in range(15):
            if s != s2 and tot[s, s2] >= min_events:
                fam.keys.append((name, _NAMES15[s], _NAMES15[s2]))
                fam.data.append((moves[:, :, s, s2], expo[:, :, s]))
    return fam


def _rate_families(points: Sequence[PointStats], min_events: int) -> dict[str, _Family]:
    out = {}
    for bi, b in enumerate(_BEHAVIORS):
        if BEHAVIOR_INPUTS[b]:
            out[b] = _rate_family(b, BEHAVIOR_INPUTS[b], np.stack([p.moves[bi] for p in points]),
                                  np.stack([p.exposure[bi] for p in points]), min_events)
    # the Braitenberg / light-following pair, where every point ran it (one context)
    if points and all(p.pair_exposure is not None for p in points):
        out[PAIR_NAME] = _rate_family(PAIR_NAME, PAIR_INPUTS,
                                      np.stack([p.pair_moves for p in points])[:, None],
                                      np.stack([p.pair_exposure for p in points])[:, None],
                                      min_events)
    return out


def _candidates() -> list[tuple[int, float]]:
    return [(d, lam) for d in DEGREES for lam in (RIDGE if d > 0 else (0.0,))]


def _heldout(fam: _Family, points, inputs, score) -> np.ndarray:
    """``(keys, candidates)``: ``score(data, X, lam)`` of every key's data and candidate."""
    cands = _candidates()
    out = np.zeros((len(fam.keys), len(cands)))
    mats = {d: _design_matrix(points, inputs, fam.names, d) for d in DEGREES}
    for c, (deg, lam) in enumerate(cands):
        for k, data in enumerate(fam.data):
            out[k, c] = score(data, mats[deg], lam)
    return out


def _heldout_poisson(fam: _Family, points, inputs) -> np.ndarray:
    """``(keys, candidates)`` held-out Poisson log-likelihood, leaving one point out."""

    def score(data, X, lam):
        counts, expo = data
        total = 0.0
        for j in range(len(X)):
            tr = np.arange(len(X)) != j
            a, b_, _ = fit_poisson(counts[tr], expo[tr], X[tr], lam)
            mu = expo[j] * np.exp(np.clip(a + X[j, 1:] @ b_, -50, 50))
            total += _poisson_loglik(counts[j], mu)
        return total

    return _heldout(fam, points, inputs, score)


def _heldout_wls(fam: _Family, points, inputs) -> np.ndarray:
    """``(keys, candidates)`` held-out weighted squared error, leaving one point out."""

    def score(data, X, lam):
        y, w = data
        mean_w = np.mean(w[w > 0]) if np.any(w > 0) else 1.0
        total = 0.0
        for j in range(len(X)):
            if not (w[j] > 0 and np.isfinite(y[j])):
                continue
            tr = np.arange(len(X)) != j
            if np.count_nonzero(w[tr] > 0) == 0:
                continue
            coef, _ = fit_wls(y[tr], w[tr], X[tr], lam)
            total += (w[j] / mean_w) * float(y[j] - X[j] @ coef) ** 2
        return total

    return _heldout(fam, points, inputs, score)


def _choose(scores: np.ndarray, higher_better: bool, tolerance: float) -> list[int]:
    """Per key, the simplest candidate (lowest degree, then strongest ridge) whose held-out
    score is within ``tolerance`` of the key's best: a small gain on held-out points does not
    buy a wigglier surface."""
    cands = _candidates()
    order = sorted(range(len(cands)), key=lambda c: (cands[c][0], -cands[c][1]))
    out = []
    for row in scores:
        best = row.max() if higher_better else row.min()
        for c in order:
            ok = row[c] >= best - tolerance if higher_better else \
                row[c] <= best + tolerance * max(abs(best), 1e-12)
            if ok:
                out.append(c)
                break
    return out


def _selection_record(fam: _Family, scores: np.ndarray, chosen: list[int], what: str) -> dict:
    cands = _candidates()
    per = scores[np.arange(len(chosen)), chosen].sum()
    counts = {f"degree {d}, ridge {lam:g}": int(sum(1 for c in chosen if cands[c] == (d, lam)))
              for d, lam in cands}
    return {"family": fam.name, "keys": len(fam.keys), "criterion": what,
            "per_key": float(per),
            "global": {f"degree {d}, ridge {lam:g}": float(scores[:, c].sum())
                       for c, (d, lam) in enumerate(cands)},
            "chosen": {k: v for k, v in counts.items() if v}}


def _logit(p: np.ndarray) -> np.ndarray:
    p = np.clip(p, 1e-5, 1 - 1e-5)
    return np.log(p / (1 - p))


@dataclass(frozen=True)
class SurfaceFit:
    """Fitted surfaces, the design behind them and the held-out evidence."""

    surfaces: ResponseSurfaces
    points: tuple[PointStats, ...] = field(repr=False)
    wall_seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return self.surfaces.to_dict()


def fit_surfaces(points: Sequence[PointStats], *, scenario: Scenario,
                 inputs: Sequence[SurfaceInput] = INPUTS, design: Mapping[str, Any] | None = None,
                 min_events: int = 3, table_iv: bool = True,
                 parameter_layout: tuple[int, int] = (2, 1),
                 corrected: Sequence[str] = CORRECTED_BEHAVIORS) -> ResponseSurfaces:
    """Every surface from the design points' statistics (see the module docstring);
    ``corrected`` names the behaviours whose rates the points' counts correct locally
    (:mod:`pfsm.correction`; empty: none)."""
    if len(points) < 3:
        raise InvalidLog(f"{len(points)} design point(s); the surfaces need at least 3 "
                         "(held-out selection leaves one out)")
    inputs = tuple(inputs)
    selection: dict[str, Any] = {"families": []}
    rates: dict = {}
    cands = _candidates()
    for fam in _rate_families(points, min_events).values():
        if not fam.keys:
            continue
        scores = _heldout_poisson(fam, points, inputs)
        chosen = _choose(scores, True, POISSON_TOLERANCE)
        selection["families"].append(_selection_record(fam, scores, chosen,
                                                       "held-out Poisson log-likelihood"))
        for key, (counts, expo), c in zip(fam.keys, fam.data, chosen):
            deg, lam = cands[c]
            X = _design_matrix(points, inputs, fam.names, deg)
            a, beta, cov = fit_poisson(counts, expo, X, lam)
            # a context the design never saw the move in has no level (the fit leaves it
            # wherever its tiny penalty pulls it, log-rate 0: one move a second)
            a = np.where(counts.sum(axis=0) > 0, a, UNSEEN_LEVEL)
            coef = np.r_[a[0] if a.size else 0.0, beta]
            full = np.zeros((coef.size, coef.size))
            full[1:, 1:] = cov
            fitted = X @ coef  # the linear predictor at the design points
            rates[key] = Surface(fam.names, deg, coef, full, "log", levels=a,
                                 bounds=(float(fitted.min()), float(fitted.max())))

    def wls_family(name, names, keys, data, link):
        fam = _Family(name, names, list(keys), list(data))
        if not fam.keys:
            return {}
        scores = _heldout_wls(fam, points, inputs)
        chosen = _choose(scores, False, WLS_TOLERANCE)
        selection["families"].append(_selection_record(fam, scores, chosen,
                                                       "held-out weighted squared error"))
        out = {}
        for key, (y, w), c in zip(fam.keys, fam.data, chosen):
            deg, lam = cands[c]
            coef, cov = fit_wls(y, w, _design_matrix(points, inputs, names, deg), lam)
            out[key] = Surface(names, deg, coef, cov, link)
        return out

    step_cost: dict = {}
    speeds: dict = {}
    for bi, b in enumerate(_BEHAVIORS):
        names = BEHAVIOR_INPUTS[b]
        if not names:
            continue
        keys, data = [], []
        for f in range(3):
            for c in range(5):
                for m in range(2):
                    steps = np.array([p.cost_steps[bi, f, c, m] for p in points])
                    if steps.sum() < 200:
                        continue
                    sums = np.array([p.cost_sum[bi, f, c, m] for p in points])
                    y = np.where(steps > 0, sums / np.maximum(steps, 1), np.nan)
                    keys.append((b, f, c, m))
                    data.append((y, steps))
        step_cost.update(wls_family(f"step cost {b}", names, keys, data, "identity"))
        v = np.array([p.speeds.get(b, [np.nan, 0])[0] for p in points], dtype=float)
        w = np.array([p.speeds.get(b, [np.nan, 0])[1] for p in points], dtype=float)
        ok = np.isfinite(v) & (v > 0)
        if ok.sum() >= 3:
            speeds.update(wls_family(f"speed {b}", names, [b],
                                     [(np.where(ok, np.log(np.where(ok, v, 1)), np.nan),
                                       np.where(ok, w, 0))], "log"))
    tiv: dict = {}
    if table_iv:
        keys = sorted({k for p in points for k in p.table_iv})
        groups: dict[tuple, list] = {}
        for k in keys:
            parts = k.split(".")
            b = parts[1] if parts[0] == "probabilities" else (parts[1] if parts[0] == "speeds"
                                                               else _delay_behavior(parts[1]))
            if b not in BEHAVIOR_INPUTS or not BEHAVIOR_INPUTS[b]:
                continue
            v = np.array([p.table_iv.get(k, [np.nan, 0])[0] for p in points], dtype=float)
            n = np.array([p.table_iv.get(k, [np.nan, 0])[1] for p in points], dtype=float)
            if parts[0] == "probabilities":
                pv = np.clip(v, 1e-5, 1 - 1e-5)
                y, w, link = _logit(pv), n * pv * (1 - pv), "logit"
            else:
                ok = np.isfinite(v) & (v > 0)
                y = np.where(ok, np.log(np.where(ok, v, 1.0)), np.nan)
                w, link = np.where(ok, n, 0.0), "log"
            if np.count_nonzero(w > 0) < 3:
                continue
            groups.setdefault((parts[0], b, link), []).append((k, (y, w)))
        for (kind, b, link), items in groups.items():
            tiv.update(wls_family(f"table iv {kind} {b}", BEHAVIOR_INPUTS[b],
                                  [k for k, _ in items], [d for _, d in items], link))
    correction = None
    if corrected:
        idx = [_BEHAVIORS.index(b) for b in corrected]
        correction = LocalCorrection(
            np.array([[p.x.get(i.name, i.default) for i in inputs] for p in points]),
            {b: np.stack([p.moves[bi] for p in points]) for b, bi in zip(corrected, idx)},
            {b: np.stack([p.exposure[bi] for p in points]) for b, bi in zip(corrected, idx)},
            CORRECTION_BANDWIDTH, CORRECTION_PSEUDO_EVENTS)
    return ResponseSurfaces(inputs=inputs, rates=rates, step_cost=step_cost, speeds=speeds,
                            table_iv=tiv, scenario=scenario.base(),
                            parameter_layout=parameter_layout, design=dict(design or {}),
                            selection=selection, correction=correction)


def _delay_behavior(key: str) -> str:
    return "LF" if key in ("T_OC_NO_LF", "E_dist_LF") else "BB"


def calibrate_surfaces(*, scenario: Scenario, contexts: str = "origin", points: int = 12,
                       episodes: int = 8, method: str = "lhs", seed: int = 0,
                       corners: bool = True,
                       inputs: Sequence[SurfaceInput] = INPUTS, workers: int = 1,
                       executor: Any = None, folder: Any = None, table_iv: bool = True,
                       pair: bool = False,
                       progress: Callable[[int, int], None] | None = None) -> SurfaceFit:
    """Design, simulate, count and fit (``pfsm calibrate --from-sim``'s surfaces).

    Parameters
    ----------
    scenario : Scenario
    contexts : str
        The anchor rate model's context rule (``origin`` or ``none``).
    points, episodes, method, seed :
        Design points, episodes per controller and point, ``lhs`` or ``sobol``, seed.
    corners : bool
        Add :func:`calibrate.design.corner_points` after the ``points`` (recorded as the
        design's ``corners``, their count).
    workers, executor, folder, pair, progress :
        As :func:`calibrate.design.run_design`.
    """
    from .design import corner_points, design_points, run_design

    t0 = time.perf_counter()
    inputs = tuple(inputs)
    X = design_points(points, method=method, seed=seed, inputs=inputs)
    n_corners = 0
    if corners:
        C = corner_points(inputs)
        X, n_corners = np.vstack([X, C]), len(C)
    stats = run_design(X, episodes=episodes, seed=seed, scenario=scenario, contexts=contexts,
                       folder=folder, workers=workers, executor=executor, inputs=inputs,
                       table_iv=table_iv, pair=pair, progress=progress)
    design = {"method": method, "points": X.tolist(), "corners": n_corners,
              "inputs": [i.name for i in inputs],
              "episodes": episodes, "seed": seed, "contexts": contexts, "pair": pair,
              "sensing_m": [p.sensing_m for p in stats],
              "simulation_seconds": sum(p.wall_seconds for p in stats)}
    surf = fit_surfaces(stats, scenario=scenario, inputs=inputs, design=design,
                        table_iv=table_iv)
    wall = time.perf_counter() - t0
    surf = ResponseSurfaces(**{**surf.__dict__, "design": {**surf.design, "wall_seconds": wall}})
    return SurfaceFit(surf, tuple(stats), wall)
