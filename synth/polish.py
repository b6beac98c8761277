"""A4's polish: a short descent of one design's smooth inputs on the exact model.

The exact model reads a whole vector's continuous part smoothly in a few positions only (each
behaviour's parameters with a surface input and the FSM's in-range threshold,
:meth:`synth.fullmodel.BoxedVectorMap.smooth_positions`).  A4's swarm, with a few thousand
evaluations over sixteen values, often hands on designs whose smooth inputs are not at the
model's optimum for their structure (light following's aggressivity at 0.37-0.82 on 9 of 20
runs, where the model, and pymunk, want 1).  A descent of those few positions takes each design
there in a few dozen evaluations, and leaves its structure and floor thresholds alone.

:func:`polish` runs bounded L-BFGS-B on forward differences and stops at an evaluation cap.  It
draws nothing at random, so it gives the same rows on every run; every row it evaluates is
returned for the ledger.  It runs in the run's own process, as the swarm's evaluations do: six
designs take about 2.6 s there, and on two worker processes they took 12 s (each worker's
linear-algebra threads competing with the other's; limited to one thread each, 1.4 s, but the
costs then differ from the parent's in their last digits, and a run would depend on its workers).
"""

from __future__ import annotations

__all__ = ["PolishResult", "polish"]

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from pfsm.errors import SynthesisError


@dataclass(frozen=True)
class PolishResult:
    """One design's polish.

    Attributes
    ----------
    row : ndarray, shape (n_vars,)
        The best row evaluated (``[B D C u]``, the start if nothing beat it).
    cost, start_cost : float
        Its exact cost and the start's.
    smooth : tuple of int
        The positions of ``u`` descended.
    rows : ndarray, shape (evaluations, n_vars)
        Every row evaluated, in order (the start first).
    costs, seconds : ndarray, shape (evaluations,)
    message : str
    """

    row: np.ndarray
    cost: float
    start_cost: float
    smooth: tuple[int, ...]
    rows: np.ndarray
    costs: np.ndarray
    seconds: np.ndarray
    message: str

    @property
    def evaluations(self) -> int:
        return int(self.costs.size)


class _Spent(Exception):
    """The evaluation cap is reached."""


def polish(objective, row: np.ndarray, *, max_evaluations: int) -> PolishResult:
    """Descend ``row``'s smooth inputs on ``objective`` with at most ``max_evaluations``.

    Parameters
    ----------
    objective : SurfaceExactObjective
        Its ``vmap`` (a :class:`~synth.fullmodel.BoxedVectorMap`) says which positions are
        smooth; its ``timed`` evaluates rows.
    row : ndarray, shape (n_vars,)
        ``[B D C u]``, ``u`` in ``[0, 1]``.
    max_evaluations : int
        At least 1 (the start).

    Raises
    ------
    SynthesisError
        For a cap below 1 or a row of the wrong length.
    """
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int | np.integer) \
            or max_evaluations < 1:
        raise SynthesisError(f"max_evaluations = {max_evaluations!r}; allowed: an integer >= 1")
    vmap = objective.vmap
    nd = vmap.shape.n_discrete
    row = np.asarray(row, dtype=float)
    if row.shape != (nd + vmap.shape.n_continuous,):
        raise SynthesisError(f"row has shape {row.shape}; allowed: "
                             f"({nd + vmap.shape.n_continuous},) for this shape")
    smooth = vmap.smooth_positions(row[:nd])
    rows: list[np.ndarray] = []
    out: list[tuple[float, float]] = []

    def evaluate(x: np.ndarray) -> float:
        if len(rows) >= max_evaluations:
            raise _Spent
        t = np.asarray(objective.timed(x[None, :]), dtype=float)[0]
        rows.append(x)
        out.append((float(t[0]), float(t[1])))
        return float(t[0])

    def f(z: np.ndarray) -> float:
        x = row.copy()
        x[nd + np.asarray(smooth, dtype=int)] = np.clip(z, 0.0, 1.0)
        return evaluate(x)

    evaluate(row.copy())
    message = "no smooth position"
    if smooth:
        try:
            r = minimize(f, row[nd + np.asarray(smooth, dtype=int)], method="L-BFGS-B",
                         bounds=[(0.0, 1.0)] * len(smooth))
            message = str(r.message)
        except _Spent:
            message = f"evaluation cap ({max_evaluations}) reached"
    costs = np.array([c for c, _ in out])
    best = int(np.argmin(costs))  # the first of equal costs: the start wins ties
    return PolishResult(rows[best], float(costs[best]), float(costs[0]), tuple(smooth),
                        np.asarray(rows), costs, np.array([s for _, s in out]), message)
