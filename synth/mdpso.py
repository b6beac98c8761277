"""Mixed-Discrete Particle Swarm Optimisation (Chowdhury et al. 2013): the swarm dynamics.

This module holds what moves a swarm, for any objective: the diversity measures and
coefficients, and one velocity/position update over a :class:`synth.space.SearchSpace`. What is
evaluated and how often lives in :mod:`synth.pso_ocba`.

The formulas, after Chowdhury et al. (2013, Struct. Multidisc. Optim. 47):

- velocity ``v <- a v + bl rl (P_i - x) + bg rg (P_g - x) + gc rc (x - P_g)`` with ``rl, rg,
  rc`` uniform scalars per particle, position ``x <- x + v``;
- a step that would leave the box is cut so the particle lands on the bound;
- a discrete variable is snapped to its nearest feasible value, or, with probability ``gd_j``,
  to one of the two feasible values around ``x`` chosen at random; its velocity becomes the
  displacement actually taken;
- diversity: ``R_j`` the range of variable ``j`` over the swarm, ``N_l`` the number of
  particles in the box of width ``l R_j`` per variable centred on ``P_g``,
  ``a = (l (N + 1) / (N_l + 1))^(1/n)``; continuous ``D_c = a (prod_j R_j/(U_j-L_j))^(1/n_c)``,
  ``gc = gc0 exp(-D_c^2 / (2 s_c^2))``, ``s_c = 1/sqrt(2 ln(1/g_min))``; discrete variable
  ``j`` with ``M_j`` values ``D_j = a R_j/(U_j-L_j)``, ``gd_j = gd0 exp(-D_j^2/(2 s_j^2))``,
  ``s_j = 1/sqrt(2 ln M_j)``.

Readings where the method leaves a choice (each is the simplest one consistent with it):

- ``n`` in ``a`` is the number of all variables and ``N_l`` counts particles inside the box in
  every variable; the geometric mean in ``D_c`` runs over the ``n_c`` continuous variables only
  (it is a geometric mean, so its exponent matches its number of factors).
- Bounds are handled per coordinate: a coordinate whose step would leave ``[L_j, U_j]`` lands
  on that bound, the others take their full step, and the velocity of every variable becomes the
  displacement actually taken (so a particle does not keep pushing into a wall).
- The "two feasible values around x" are the consecutive allowed values ``v_k <= x < v_{k+1}``
  (the top two when ``x`` is at the top).
- Without discrete variables ``gd0`` has nothing to act on, so MDPSO is a PSO whose only
  addition is the continuous diversity term, as in the author's code.

Categorical variables (ids with no order, e.g. behaviour and condition ids). The paper snaps
ids to the nearest value like any integer, and that stays the default. A variable flagged
categorical in :class:`synth.space.SearchSpace` instead draws its new value from a categorical
distribution that mirrors the terms of the velocity update without using the order of the ids:

    weight(current value)  += a
    weight(P_i value)      += bl rl
    weight(P_g value)      += max(bg rg - gc rc, 0)     # attraction net of the repulsion term
    p = (1 - gd_j) weight / sum(weight) + gd_j / M_j    # diversity: uniform exploration

with the same ``rl, rg, rc`` as the particle's continuous update and ``gd_j`` the discrete
diversity coefficient of that variable. Its velocity is the displacement taken, as for other
discrete variables, and is not used by the categorical rule.
"""

from __future__ import annotations

__all__ = [
    "MdpsoSettings",
    "Diversity",
    "default_n_particles",
    "initial_swarm",
    "swarm_diversity",
    "snap_discrete",
    "mdpso_move",
]

from dataclasses import dataclass

import numpy as np

from pfsm.errors import SynthesisError
from synth.space import SearchSpace


@dataclass(frozen=True)
class MdpsoSettings:
    """Coefficients of MDPSO (Chowdhury et al. 2013), defaults from its authors' code.

    Parameters
    ----------
    inertia : float
        ``a``, weight of the previous velocity.
    local_coeff, global_coeff : float
        ``bl`` and ``bg``, attraction to the personal and to the global best.
    gamma_c0 : float
        ``gc0``, largest weight of the continuous diversity (repulsion) term.
    gamma_min : float
        ``g_min``, the value ``gc / gc0`` takes when ``D_c = 1``; in (0, 1).
    box_fraction : float
        ``l``, width of the box around ``P_g`` as a fraction of the swarm's range; in (0, 1].
    gamma_d0 : float
        ``gd0``, largest probability of the random diversity snap of discrete variables.
    initial_velocity_fraction : float
        Initial velocities are uniform in ``±fraction (U - L)``; the method is silent; a small
        random start keeps the first step from collapsing the swarm onto its first best.
    """

    inertia: float = 0.5
    local_coeff: float = 1.4
    global_coeff: float = 1.4
    gamma_c0: float = 0.5
    gamma_min: float = 1e-10
    box_fraction: float = 0.25
    gamma_d0: float = 0.5
    initial_velocity_fraction: float = 0.25

    def __post_init__(self) -> None:
        for name in ("inertia", "local_coeff", "global_coeff", "gamma_c0",
                     "initial_velocity_fraction"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v >= 0):
                raise SynthesisError(f"MDPSO {name} = {v!r}; allowed: a finite number >= 0")
        if not (isinstance(self.gamma_min, int | float) and 0 < self.gamma_min < 1):
            raise SynthesisError(f"MDPSO gamma_min = {self.gamma_min!r}; allowed: in (0, 1)")
        if not (isinstance(self.box_fraction, int | float) and 0 < self.box_fraction <= 1):
            raise SynthesisError(
                f"MDPSO box_fraction = {self.box_fraction!r}; allowed: in (0, 1]"
            )
        if not (isinstance(self.gamma_d0, int | float) and 0 <= self.gamma_d0 <= 1):
            raise SynthesisError(f"MDPSO gamma_d0 = {self.gamma_d0!r}; allowed: in [0, 1]")


@dataclass(frozen=True, eq=False)
class Diversity:
    """Diversity of a swarm and the coefficients derived from it.

    Attributes
    ----------
    a : float
        Box-count factor ``(l (N+1)/(N_l+1))^(1/n)``.
    n_in_box : int
        ``N_l``.
    D_c : float
        Continuous diversity (``nan`` without continuous variables).
    gamma_c : float
        Weight of the repulsion term (0 without continuous variables).
    D_d : numpy.ndarray, shape (n_dims,)
        Diversity of each discrete variable (``nan`` for continuous ones).
    gamma_d : numpy.ndarray, shape (n_dims,)
        Random-snap probability of each discrete variable (0 for continuous ones).
    """

    a: float
    n_in_box: int
    D_c: float
    gamma_c: float
    D_d: np.ndarray
    gamma_d: np.ndarray


def default_n_particles(space: SearchSpace) -> int:
    """Paper's rule: one particle per dimension, two with discrete variables present."""
    return space.n_dims * (2 if space.discrete.any() else 1)


def initial_swarm(
    space: SearchSpace,
    n_particles: int,
    rng: np.random.Generator | int | None = None,
    settings: MdpsoSettings | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Random initial positions and velocities.

    Continuous variables uniform in the box, discrete ones uniform over their allowed values.

    Returns
    -------
    positions, velocities : numpy.ndarray, shape (n_particles, n_dims)
    """
    settings = settings or MdpsoSettings()
    if not isinstance(n_particles, int | np.integer) or n_particles < 1:
        raise SynthesisError(f"n_particles = {n_particles!r}; allowed: an integer >= 1")
    rng = np.random.default_rng(rng)  # a Generator passes through as it is
    n, d = int(n_particles), space.n_dims
    u = rng.random((n, d))
    x = space.lower + u * space.width
    for j, v in enumerate(space.values):
        if v is not None:
            x[:, j] = v[np.minimum((u[:, j] * v.size).astype(np.int64), v.size - 1)]
    f = settings.initial_velocity_fraction
    vel = (2.0 * rng.random((n, d)) - 1.0) * f * space.width
    return x, vel


def swarm_diversity(
    positions: np.ndarray,
    gbest: np.ndarray,
    space: SearchSpace,
    settings: MdpsoSettings | None = None,
) -> Diversity:
    """Diversity measures ``D_c``, ``D_j`` and coefficients ``gc``, ``gd_j`` of a swarm.

    Parameters
    ----------
    positions : numpy.ndarray, shape (n_particles, n_dims)
    gbest : numpy.ndarray, shape (n_dims,)
        Global best ``P_g``.
    space : SearchSpace
    settings : MdpsoSettings, optional

    Returns
    -------
    Diversity
    """
    settings = settings or MdpsoSettings()
    x = np.asarray(positions, dtype=float)
    n_p, d = x.shape
    rel_range = np.ptp(x, axis=0) / space.width
    half = 0.5 * settings.box_fraction * np.ptp(x, axis=0)
    # Closed box so that a fully collapsed swarm (R_j = 0) counts as inside it.
    inside = np.all(np.abs(x - gbest) <= half * (1 + 1e-12), axis=1)
    n_l = int(inside.sum())
    a = (settings.box_fraction * (n_p + 1) / (n_l + 1)) ** (1.0 / d)
    disc = space.discrete
    cont = ~disc
    if cont.any():
        # The geometric mean is 0 as soon as one continuous variable has collapsed, which is
        # the loss of diversity the term is there to undo.
        D_c = a * float(np.prod(rel_range[cont])) ** (1.0 / int(cont.sum()))
        s_c2 = 1.0 / (2.0 * np.log(1.0 / settings.gamma_min))
        gamma_c = settings.gamma_c0 * float(np.exp(-(D_c**2) / (2.0 * s_c2)))
    else:
        D_c, gamma_c = float("nan"), 0.0
    D_d = np.full(d, np.nan)
    gamma_d = np.zeros(d)
    if disc.any():
        m = space.n_values[disc].astype(float)
        D_d[disc] = a * rel_range[disc]
        s_d2 = 1.0 / (2.0 * np.log(m))
        gamma_d[disc] = settings.gamma_d0 * np.exp(-(D_d[disc] ** 2) / (2.0 * s_d2))
    return Diversity(a=float(a), n_in_box=n_l, D_c=float(D_c), gamma_c=gamma_c,
                     D_d=D_d, gamma_d=gamma_d)


def snap_discrete(
    x: np.ndarray,
    values: np.ndarray,
    gamma: float,
    u_choose: np.ndarray,
    u_side: np.ndarray,
) -> np.ndarray:
    """Snap one discrete variable of a swarm to allowed values.

    Parameters
    ----------
    x : numpy.ndarray, shape (n_particles,)
        Continuous positions, within the bounds.
    values : numpy.ndarray, shape (M,)
        Sorted allowed values, M >= 2.
    gamma : float
        Probability of the random snap to one of the two values around ``x``.
    u_choose, u_side : numpy.ndarray, shape (n_particles,)
        Uniform draws in [0, 1): whether to snap at random, and to which side.

    Returns
    -------
    numpy.ndarray, shape (n_particles,)
    """
    hi = np.clip(np.searchsorted(values, x, side="left"), 1, values.size - 1)
    lo = hi - 1
    # Nearest value; an exact midpoint goes to the lower one.
    nearest = np.where(x - values[lo] <= values[hi] - x, values[lo], values[hi])
    k = np.clip(np.searchsorted(values, x, side="right") - 1, 0, values.size - 2)
    around = np.where(u_side < 0.5, values[k], values[k + 1])
    return np.where(u_choose < gamma, around, nearest)


def _categorical_draw(
    cur: np.ndarray, pl: np.ndarray, pg: np.ndarray, values: np.ndarray,
    w_keep: float, w_local: np.ndarray, w_global: np.ndarray, gamma: float, u: np.ndarray,
) -> np.ndarray:
    m = values.size
    n = cur.size
    rows = np.arange(n)
    w = np.zeros((n, m))
    np.add.at(w, (rows, np.searchsorted(values, cur)), w_keep)
    np.add.at(w, (rows, np.searchsorted(values, pl)), w_local)
    np.add.at(w, (rows, np.searchsorted(values, pg)), w_global)
    tot = w.sum(axis=1, keepdims=True)
    # With every weight zero (a = 0 and no attraction drawn) only exploration is left.
    p = np.where(tot > 0, (1.0 - gamma) * w / np.where(tot > 0, tot, 1.0), 0.0)
    p += np.where(tot > 0, gamma / m, 1.0 / m)
    cdf = np.cumsum(p, axis=1)
    idx = np.minimum((u[:, None] * cdf[:, -1:] >= cdf).sum(axis=1), m - 1)
    return values[idx]


def mdpso_move(
    positions: np.ndarray,
    velocities: np.ndarray,
    pbest: np.ndarray,
    gbest: np.ndarray,
    space: SearchSpace,
    settings: MdpsoSettings | None = None,
    rng: np.random.Generator | int | None = None,
) -> tuple[np.ndarray, np.ndarray, Diversity]:
    """One MDPSO velocity and position update of the whole swarm.

    Parameters
    ----------
    positions, velocities : numpy.ndarray, shape (n_particles, n_dims)
        Current positions (feasible) and velocities.
    pbest : numpy.ndarray, shape (n_particles, n_dims)
        Personal bests ``P_i``.
    gbest : numpy.ndarray, shape (n_dims,)
        Global best ``P_g``.
    space : SearchSpace
    settings : MdpsoSettings, optional
    rng : numpy.random.Generator or int or None
        The same number of draws is taken whatever the swarm looks like, so a run's stream
        of random numbers does not depend on where particles happen to be.

    Returns
    -------
    positions, velocities : numpy.ndarray, shape (n_particles, n_dims)
        New feasible positions and the displacements taken.
    diversity : Diversity
        The measures used for this step.
    """
    settings = settings or MdpsoSettings()
    rng = np.random.default_rng(rng)  # a Generator passes through as it is
    x = np.asarray(positions, dtype=float)
    v = np.asarray(velocities, dtype=float)
    p_i = np.asarray(pbest, dtype=float)
    p_g = np.asarray(gbest, dtype=float)
    n, d = x.shape
    div = swarm_diversity(x, p_g, space, settings)
    r = rng.random((3, n, 1))
    u_choose, u_side, u_cat = rng.random((3, n, d))
    rl, rg, rc = r
    v_new = (
        settings.inertia * v
        + settings.local_coeff * rl * (p_i - x)
        + settings.global_coeff * rg * (p_g - x)
        + div.gamma_c * rc * (x - p_g)
    )
    x_new = np.clip(x + v_new, space.lower, space.upper)
    for j, vals in enumerate(space.values):
        if vals is None:
            continue
        if space.categorical[j]:
            w_g = np.maximum(settings.global_coeff * rg[:, 0] - div.gamma_c * rc[:, 0], 0.0)
            x_new[:, j] = _categorical_draw(
                x[:, j], p_i[:, j], np.full(n, p_g[j]), vals, settings.inertia,
                settings.local_coeff * rl[:, 0], w_g, float(div.gamma_d[j]), u_cat[:, j],
            )
        else:
            x_new[:, j] = snap_discrete(
                x_new[:, j], vals, float(div.gamma_d[j]), u_choose[:, j], u_side[:, j]
            )
    # Normalise -0.0 so that equal positions have equal bytes (used to pool samples).
    x_new = x_new + 0.0
    return x_new, x_new - x, div
