"""Result objects of the optimisers of :mod:`synth`."""

from __future__ import annotations

__all__ = ["IterationRecord", "OptimizeResult"]

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """State of a run at the end of one iteration (one point of a learning curve).

    Attributes
    ----------
    iteration : int
        Iterations completed (1 for the first).
    evaluations : int
        Objective evaluations used so far.
    best_fun : float
        Mean of all samples of the global best.
    best_x : numpy.ndarray, shape (n_dims,)
        Global best vector.
    wall_seconds : float
        Wall time spent in iterations so far (evaluations included, callbacks and checkpoint
        writes not), summed over resumed sessions.
    """

    iteration: int
    evaluations: int
    best_fun: float
    best_x: np.ndarray
    wall_seconds: float

    def to_dict(self) -> dict:
        """Plain JSON-able form."""
        return {
            "iteration": self.iteration,
            "evaluations": self.evaluations,
            "best_fun": float(self.best_fun),
            "best_x": np.asarray(self.best_x, dtype=float).tolist(),
            "wall_seconds": float(self.wall_seconds),
        }

    @classmethod
    def from_dict(cls, d) -> IterationRecord:
        """Inverse of :meth:`to_dict`."""
        x = np.asarray(d["best_x"], dtype=float)
        x.setflags(write=False)
        return cls(int(d["iteration"]), int(d["evaluations"]), float(d["best_fun"]), x,
                   float(d["wall_seconds"]))


@dataclass(frozen=True, eq=False)
class OptimizeResult:
    """Outcome of one run of :class:`synth.pso_ocba.PsoOcba` (typed, like scipy's).

    Attributes
    ----------
    x : numpy.ndarray, shape (n_dims,)
        Best vector found (the global best).
    fun : float
        Mean of all samples of ``x``.
    samples : numpy.ndarray, shape (n_samples,)
        Every cost drawn for ``x``, in order.
    nfev : int
        Objective evaluations used.
    nit : int
        Iterations completed.
    wall_seconds : float
        Wall time spent in iterations (see :class:`IterationRecord`), summed over resumed
        sessions.
    seed : int
        Run seed; with the same problem and settings it reproduces the run.
    method : str
        ``"pso-ocba"``, ``"mdpso-fixed"`` or ``"mdpso"`` (no replications).
    n_particles : int
    success : bool
        True when the run ended by one of its stopping rules (budget, iterations, patience),
        False when a callback stopped it or it is still in progress.
    message : str
        Why the run stopped.
    history : tuple of IterationRecord
        One record per iteration.
    """

    x: np.ndarray
    fun: float
    samples: np.ndarray
    nfev: int
    nit: int
    wall_seconds: float
    seed: int
    method: str
    n_particles: int
    success: bool
    message: str
    history: tuple[IterationRecord, ...]

    @property
    def std(self) -> float:
        """Sample standard deviation of ``samples`` (0 with fewer than two)."""
        return float(np.std(self.samples, ddof=1)) if self.samples.size > 1 else 0.0
