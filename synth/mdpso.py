"""Mixed-Discrete Particle Swarm Optimisation (Chowdhury et al. 2013): the swarm dynamics.

This module holds what moves a swarm, for any objective: the search space of a mixed-integer
vector, the diversity measures and coefficients, and one velocity/position update. What is
evaluated and how often lives in :mod:`synth.pso_ocba`.

The formulas are those of ``shared/reference/optimizers.md``:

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

Readings where the page leaves a choice (each is the simplest one consistent with it):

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
categorical in :class:`SearchSpace` instead draws its new value from a categorical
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
    "SearchSpace",
    "MdpsoSettings",
    "Diversity",
    "default_n_particles",
    "initial_swarm",
    "swarm_diversity",
    "snap_discrete",
    "mdpso_move",
]

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import SynthesisError


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """Box of a mixed-integer vector, scipy.optimize style.

    Build it with :meth:`from_bounds`. Attributes are read-only arrays.

    Attributes
    ----------
    lower, upper : numpy.ndarray, shape (n_dims,)
        Bounds, ``lower < upper``.
    values : tuple of (numpy.ndarray or None), length n_dims
        Sorted allowed values of each discrete variable (at least two), ``None`` for a
        continuous one.
    categorical : numpy.ndarray of bool, shape (n_dims,)
        Discrete variables whose values are ids without order.
    """

    lower: np.ndarray
    upper: np.ndarray
    values: tuple[np.ndarray | None, ...]
    categorical: np.ndarray = field(default=None)

    def __post_init__(self) -> None:
        lower = np.asarray(self.lower, dtype=float)
        upper = np.asarray(self.upper, dtype=float)
        if lower.ndim != 1 or lower.size == 0 or upper.shape != lower.shape:
            raise SynthesisError(
                f"bounds have shapes {lower.shape} and {upper.shape}; "
                "allowed: two 1-D arrays of the same length >= 1"
            )
        for j in range(lower.size):
            if not (np.isfinite(lower[j]) and np.isfinite(upper[j]) and lower[j] < upper[j]):
                raise SynthesisError(
                    f"bounds of variable {j} are [{lower[j]}, {upper[j]}]; "
                    "allowed: finite with lower < upper (drop fixed variables from the vector)"
                )
        if len(self.values) != lower.size:
            raise SynthesisError(
                f"values has {len(self.values)} entries; allowed: one per variable ({lower.size})"
            )
        vals = []
        for j, v in enumerate(self.values):
            if v is None:
                vals.append(None)
                continue
            v = np.unique(np.asarray(v, dtype=float))
            if v.size < 2 or not np.all(np.isfinite(v)):
                raise SynthesisError(
                    f"allowed values of variable {j} are {v.tolist()}; "
                    "allowed: at least two finite values"
                )
            if v[0] < lower[j] or v[-1] > upper[j]:
                raise SynthesisError(
                    f"allowed values of variable {j} span [{v[0]}, {v[-1]}], outside its "
                    f"bounds [{lower[j]}, {upper[j]}]"
                )
            vals.append(_readonly(v))
        cat = (
            np.zeros(lower.size, dtype=bool)
            if self.categorical is None
            else np.asarray(self.categorical, dtype=bool)
        )
        if cat.shape != lower.shape:
            raise SynthesisError(
                f"categorical mask has shape {cat.shape}; allowed: {lower.shape}"
            )
        for j in np.flatnonzero(cat):
            if vals[j] is None:
                raise SynthesisError(
                    f"variable {j} is marked categorical but is continuous; "
                    "allowed: categorical only on integer/discrete variables"
                )
        object.__setattr__(self, "lower", _readonly(lower))
        object.__setattr__(self, "upper", _readonly(upper))
        object.__setattr__(self, "values", tuple(vals))
        object.__setattr__(self, "categorical", _readonly(cat))

    @classmethod
    def from_bounds(
        cls,
        bounds,
        integrality=None,
        values: Mapping[int, Sequence[float]] | Sequence[Sequence[float] | None] | None = None,
        categorical=None,
    ) -> SearchSpace:
        """Search space from scipy-style arguments.

        Parameters
        ----------
        bounds : scipy.optimize.Bounds or (lower, upper)
            Anything with ``lb`` and ``ub`` attributes, or a pair of arrays of shape (n_dims,).
        integrality : array_like of bool, shape (n_dims,), optional
            True for integer variables: allowed values are the integers within the bounds.
        values : mapping or sequence, optional
            Explicit allowed values of discrete variables, either ``{index: values}`` or one
            entry per variable (``None`` for the others). Overrides ``integrality`` there.
        categorical : array_like of bool, shape (n_dims,), optional
            Discrete variables to treat as unordered ids (see the module docstring).
        """
        if hasattr(bounds, "lb") and hasattr(bounds, "ub"):
            lower, upper = bounds.lb, bounds.ub
        else:
            try:
                lower, upper = bounds
            except (TypeError, ValueError):
                raise SynthesisError(
                    f"bounds = {bounds!r}; allowed: scipy.optimize.Bounds or (lower, upper)"
                ) from None
        lower = np.atleast_1d(np.asarray(lower, dtype=float))
        upper = np.atleast_1d(np.asarray(upper, dtype=float))
        n = lower.size
        per_var: list = [None] * n
        if integrality is not None:
            integ = np.broadcast_to(np.asarray(integrality, dtype=bool), lower.shape)
            for j in np.flatnonzero(integ):
                lo, hi = np.ceil(lower[j]), np.floor(upper[j])
                if not (np.isfinite(lo) and np.isfinite(hi)):
                    raise SynthesisError(
                        f"integer variable {j} has bounds [{lower[j]}, {upper[j]}]; "
                        "allowed: finite bounds"
                    )
                per_var[j] = np.arange(lo, hi + 1)
        if values is not None:
            items = values.items() if isinstance(values, Mapping) else enumerate(values)
            for j, v in items:
                if not 0 <= int(j) < n:
                    raise SynthesisError(
                        f"values given for variable {j}; allowed: indices 0..{n - 1}"
                    )
                if v is not None:
                    per_var[int(j)] = v
        return cls(lower, upper, tuple(per_var), categorical)

    @property
    def n_dims(self) -> int:
        """Number of variables."""
        return int(self.lower.size)

    @property
    def discrete(self) -> np.ndarray:
        """Mask of discrete variables, shape (n_dims,)."""
        return np.array([v is not None for v in self.values])

    @property
    def n_values(self) -> np.ndarray:
        """Number of allowed values ``M_j`` per variable (0 for continuous), shape (n_dims,)."""
        return np.array([0 if v is None else v.size for v in self.values])

    @property
    def width(self) -> np.ndarray:
        """``U - L``, shape (n_dims,)."""
        return self.upper - self.lower

    def to_dict(self) -> dict:
        """Plain JSON-able description (round trip with :meth:`from_dict`)."""
        return {
            "lower": self.lower.tolist(),
            "upper": self.upper.tolist(),
            "values": [None if v is None else v.tolist() for v in self.values],
            "categorical": self.categorical.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> SearchSpace:
        """Inverse of :meth:`to_dict`."""
        return cls(
            np.asarray(d["lower"], dtype=float),
            np.asarray(d["upper"], dtype=float),
            tuple(None if v is None else np.asarray(v, dtype=float) for v in d["values"]),
            np.asarray(d["categorical"], dtype=bool),
        )

    def check_vectors(self, x) -> np.ndarray:
        """Validate vectors against the space.

        Parameters
        ----------
        x : array_like, shape (n_dims,) or (k, n_dims)

        Returns
        -------
        numpy.ndarray, shape (k, n_dims)

        Raises
        ------
        SynthesisError
            Naming the first vector and variable outside the bounds or the allowed values.
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        if x.ndim != 2 or x.shape[1] != self.n_dims:
            raise SynthesisError(
                f"vectors have shape {x.shape}; allowed: (k, {self.n_dims})"
            )
        bad = np.argwhere(~np.isfinite(x) | (x < self.lower) | (x > self.upper))
        if bad.size:
            i, j = bad[0]
            raise SynthesisError(
                f"vector {i} has x[{j}] = {x[i, j]}; allowed: [{self.lower[j]}, {self.upper[j]}]"
            )
        for j, v in enumerate(self.values):
            if v is not None:
                ok = np.isin(x[:, j], v)
                if not ok.all():
                    i = int(np.flatnonzero(~ok)[0])
                    raise SynthesisError(
                        f"vector {i} has x[{j}] = {x[i, j]}; allowed: {v.tolist()}"
                    )
        return x


@dataclass(frozen=True)
class MdpsoSettings:
    """Coefficients of MDPSO, defaults from the author's code (``optimizers.md``).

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
        Initial velocities are uniform in ``±fraction (U - L)``; the page is silent, a small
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
