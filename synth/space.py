"""The search space of a mixed-integer vector: bounds, allowed discrete values, categorical ids.

:class:`SearchSpace` is what every optimiser of :mod:`synth` searches: a box ``[L, U]`` per
variable, the sorted allowed values of each discrete variable (integers by default, or any
explicit set), and a mask of discrete variables whose values are unordered ids (behaviour and
condition ids), which MDPSO moves by its categorical rule (:mod:`synth.mdpso`). It is built
scipy.optimize style (:meth:`SearchSpace.from_bounds`) and round-trips through JSON for
checkpoints (:meth:`SearchSpace.to_dict`, :meth:`SearchSpace.from_dict`).
"""

from __future__ import annotations

__all__ = ["SearchSpace"]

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
