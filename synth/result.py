"""Result objects of :mod:`synth`: an optimiser's run and a whole synthesis run."""

from __future__ import annotations

__all__ = ["IterationRecord", "OptimizeResult", "ApproachResult"]

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pfsm.grammar import FsmShape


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


@dataclass(frozen=True, eq=False)
class ApproachResult:
    """Outcome of one synthesis run.

    Attributes
    ----------
    approach : str
    vector : numpy.ndarray, shape (n_vars,)
        The final FSM vector.
    cost : float
        Mean pymunk cost of the final candidate over its re-evaluation on fresh episodes
        (``final_episodes``); without one, the search's estimate.
    evaluations : dict
        ``{level: N}`` for ``micro-exact``, ``micro-mc``, ``submicro``.
    wall_seconds : float
        Sum of the stages' wall times (over resumed sessions).
    seed : int
    stages : tuple of dict
        ``{name, level, evaluations, wall_seconds}`` per stage.
    time_ratio : float
        Wall seconds of one microscopic evaluation over one submicroscopic one, measured in the
        run (NaN when the run has only one kind).
    run_dir : pathlib.Path or None
    history : tuple of dict
        The best-so-far table (the rows of the run directory's history table).
    preset : str
    shape : FsmShape
    constraints : tuple of dict
        With requirements: per requirement ``property``, ``micro`` (exact), ``satisfied``,
        ``storm`` (Storm's value), ``storm_difference``, ``submicro`` (95 % interval over the
        final episodes), ``submicro_estimate``, ``submicro_verdict``, ``episodes``
        (:func:`synth.constraints.constraint_report`); empty without.
    search_cost : float
        The cost of the final candidate as the search saw it (the winner's curse biases it low).
    cost_interval : (float, float) or None
        95 % Student-t interval of ``cost`` (None without a re-evaluation).
    final_episodes : int
        Episodes of the re-evaluation (0: none).
    """

    approach: str
    vector: np.ndarray
    cost: float
    evaluations: dict
    wall_seconds: float
    seed: int
    stages: tuple
    time_ratio: float
    run_dir: Path | None
    history: tuple = field(repr=False)
    preset: str
    shape: FsmShape
    constraints: tuple = ()
    search_cost: float = math.nan
    cost_interval: tuple | None = None
    final_episodes: int = 0

    def to_dict(self) -> dict:
        """The result file of ``docs/results-format.md`` (:data:`synth.layout.RESULT`), also the
        ``pfsm synth --json`` keys."""
        return {
            "approach": self.approach,
            "preset": self.preset,
            "vector": [float(v) for v in self.vector],
            "cost": float(self.cost),
            "cost_interval": None if self.cost_interval is None else
            [float(x) for x in self.cost_interval],
            "search_cost": float(self.cost if math.isnan(self.search_cost) else self.search_cost),
            "final_episodes": int(self.final_episodes),
            "evaluations": dict(self.evaluations),
            "wall_seconds": float(self.wall_seconds),
            "seed": int(self.seed),
            "stages": [dict(s) for s in self.stages],
            "time_ratio": None if not math.isfinite(self.time_ratio) else float(self.time_ratio),
            "shape": list(self.shape.as_tuple()),
            "run_dir": None if self.run_dir is None else str(self.run_dir),
            **({"constraints": [dict(c) for c in self.constraints]} if self.constraints else {}),
        }
