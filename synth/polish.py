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

:func:`descend` is the polish of a design's structure: best-improvement steps over every change
of one discrete position (a behaviour, a destination or a condition), the continuous row kept.
The swarm's sixteen continuous values leave its discrete moves few evaluations, and it can hand
on designs one condition away from a cheaper structure. On one run all six designs had
Braitenberg hand over to light following on black, so light following started there and,
pressed against an obstacle, could stay where no reading was grey under all four sensors
(4 of the 6 runs in 100 that never finished; 0.101 on the model, 0.157 in pymunk over 100
episodes). One change (the second condition to "white", which takes grey in) made three of
them 0.093-0.105 on the model and 0.096-0.113 in pymunk.

A transition back to its own state never fires, so the swarm leaves its conditions wherever
they fell; opening it takes its destination and its conditions at once, which no change of one
position does (from "light following for good" at 0.103 on the model, handing back to
Braitenberg on the stale conditions cost 0.40, on "grey and grey" 0.102, and 0.094 once the
polish took light following's aggressivity to 1). :func:`descend` therefore also
tries every opening of each closed transition, every set of conditions on every other
destination.
"""

from __future__ import annotations

__all__ = ["DescentResult", "PolishResult", "descend", "polish"]

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from pfsm.errors import SynthesisError
from pfsm.grammar import CONDITIONS, discrete_bounds


@dataclass(frozen=True)
class _Search:
    """What one design's polish or descent evaluated.

    Attributes
    ----------
    row : ndarray, shape (n_vars,)
        The best row evaluated (``[B D C u]``, the start if nothing beat it).
    cost, start_cost : float
        Its exact cost and the start's.
    rows : ndarray, shape (evaluations, n_vars)
        Every row evaluated, in order (the start first).
    costs, seconds : ndarray, shape (evaluations,)
    message : str
    """

    row: np.ndarray
    cost: float
    start_cost: float
    rows: np.ndarray
    costs: np.ndarray
    seconds: np.ndarray
    message: str

    @property
    def evaluations(self) -> int:
        return int(self.costs.size)


@dataclass(frozen=True)
class PolishResult(_Search):
    """One design's polish; ``smooth``: the positions of ``u`` descended."""

    smooth: tuple[int, ...] = ()


@dataclass(frozen=True)
class DescentResult(_Search):
    """One design's descent over its discrete positions; ``moves``: the steps taken, in order,
    as ``(position, new value)``, an opening as ``(position, new value, ...)`` over its
    destination and conditions."""

    moves: tuple[tuple[int, ...], ...] = ()


class _Spent(Exception):
    """The evaluation cap is reached."""


class _Evaluations:
    """The rows one design's polish or descent evaluates, up to a cap, each once.

    A row asked for again costs nothing and is not recorded: L-BFGS-B's first point is the
    polish's start, and after a descent's move every change of the moved position is a row the
    step before evaluated (the position's other values, and the row it left).
    """

    def __init__(self, objective, cap: int) -> None:
        self.objective, self.cap = objective, cap
        self.rows: list[np.ndarray] = []
        self.out: list[tuple[float, float]] = []
        self.seen: dict[bytes, float] = {}

    def __call__(self, x: np.ndarray) -> float:
        key = np.asarray(x, dtype=float).tobytes()
        if key in self.seen:
            return self.seen[key]
        if len(self.rows) >= self.cap:
            raise _Spent
        t = np.asarray(self.objective.timed(x[None, :]), dtype=float)[0]
        self.rows.append(x)
        self.out.append((float(t[0]), float(t[1])))
        self.seen[key] = float(t[0])
        return float(t[0])

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.asarray(self.rows), np.array([c for c, _ in self.out]),
                np.array([s for _, s in self.out]))


def _checked(objective, row, max_evaluations) -> np.ndarray:
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int | np.integer) \
            or max_evaluations < 1:
        raise SynthesisError(f"max_evaluations = {max_evaluations!r}; allowed: an integer >= 1")
    shape = objective.vmap.shape
    row = np.asarray(row, dtype=float)
    if row.shape != (shape.n_discrete + shape.n_continuous,):
        raise SynthesisError(f"row has shape {row.shape}; allowed: "
                             f"({shape.n_discrete + shape.n_continuous},) for this shape")
    return row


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
    row = _checked(objective, row, max_evaluations)
    vmap = objective.vmap
    nd = vmap.shape.n_discrete
    smooth = vmap.smooth_positions(row[:nd])
    evaluate = _Evaluations(objective, max_evaluations)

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
    rows, costs, seconds = evaluate.arrays()
    best = int(np.argmin(costs))  # the first of equal costs: the start wins ties
    return PolishResult(rows[best], float(costs[best]), float(costs[0]), rows, costs, seconds,
                        message, smooth=tuple(smooth))


def _openings(row: np.ndarray, shape) -> list[tuple[np.ndarray, tuple[int, ...]]]:
    """Rows that open each closed transition of ``row`` (one back to its own state, which
    never fires, so its conditions are whatever the swarm left): every other destination with
    every set of conditions, each with its move ``(position, value, ...)``."""
    sl, n_c = shape.slices, shape.n_conditions
    d0, c0 = sl["D"].start, sl["C"].start
    out = []
    for t in range(shape.n_transitions):
        source = t // max(shape.n_states - 1, 1)
        if int(row[d0 + t]) != source:
            continue
        for dest in range(shape.n_states):
            if dest == source:
                continue
            for conds in itertools.combinations_with_replacement(CONDITIONS.ids, n_c):
                x = row.copy()
                x[d0 + t] = dest
                x[c0 + t * n_c: c0 + (t + 1) * n_c] = conds
                move = (d0 + t, dest, *(v for j, c in enumerate(conds)
                                        for v in (c0 + t * n_c + j, int(c))))
                out.append((x, move))
    return out


def descend(objective, row: np.ndarray, *, max_evaluations: int,
            violation=None, openings: bool = True) -> DescentResult:
    """Best-improvement steps of ``row``'s discrete positions on ``objective``.

    Each step evaluates every change of one discrete position to another value in its bounds
    (positions in order, values ascending), then, with ``openings``, every opening of a closed
    transition (:func:`_openings`: one change of a single position cannot open one, since
    the conditions it would fire on were never read, so the swarm's are as good as random),
    and takes the cheapest, if it is cheaper than the row; it stops when none is, or at
    ``max_evaluations`` (then the best row seen is kept).
    The continuous row ``u`` is kept, so a changed condition reads its ``u`` in its own range.

    Parameters
    ----------
    objective : SurfaceExactObjective
    row : ndarray, shape (n_vars,)
        ``[B D C u]``, ``u`` in ``[0, 1]``.
    max_evaluations : int
        At least 1 (the start).
    violation : callable, optional
        ``row -> float``, the run's requirements (positive: violated): a change that violates
        more than the start is not taken.
    openings : bool
        Also open closed transitions (a move of ``1 + N_C`` positions, recorded as
        ``(position, value, ...)``).

    Raises
    ------
    SynthesisError
        For a cap below 1 or a row of the wrong length.
    """
    row = _checked(objective, row, max_evaluations)
    shape = objective.vmap.shape
    lower, upper = discrete_bounds(shape)
    allowed = -np.inf if violation is None else max(0.0, float(violation(row)))
    evaluate = _Evaluations(objective, max_evaluations)
    cost = evaluate(row.copy())
    moves: list[tuple[int, ...]] = []
    message = "no cheaper change of one position" + (" or opening" if openings else "")
    try:
        while True:
            step = None
            changes = []
            for i in range(shape.n_discrete):
                for v in range(int(lower[i]), int(upper[i]) + 1):
                    if v != int(row[i]):
                        x = row.copy()
                        x[i] = v
                        changes.append((x, (i, v)))
            if openings:
                changes += _openings(row, shape)
            for x, move in changes:
                if violation is not None and float(violation(x)) > allowed:
                    continue
                c = evaluate(x)
                if c < cost and (step is None or c < step[0]):
                    step = (c, x, move)
            if step is None:
                break
            cost, row = step[0], step[1]
            moves.append(step[2])
    except _Spent:
        message = f"evaluation cap ({max_evaluations}) reached"
        if step is not None:  # the cheapest change of the cut step is the row kept
            moves.append(step[2])
    rows, costs, seconds = evaluate.arrays()
    best = int(np.argmin(costs))  # the first of equal costs: the start wins ties
    return DescentResult(rows[best], float(costs[best]), float(costs[0]), rows, costs, seconds,
                         message, moves=tuple(moves))
