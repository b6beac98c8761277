"""Every evaluation of a synthesis run, and what follows from them (Fig. 6, Fig. 7).

A :class:`Ledger` records one row per evaluation (approach, stage, level, iteration,
candidate, seed, cost, wall seconds of that evaluation, time since the run started) and one
row per optimiser iteration (best so far). From these:

- evaluations per level (``micro-exact``, ``micro-mc``, ``submicro``);
- the **time ratio**: mean wall seconds of one microscopic evaluation over one submicroscopic
  one, measured on this run's own rows (NaN when the run has only one kind);
- best-so-far cost against evaluations and against **submicroscopic-equivalent** evaluations
  (``submicro + micro * time_ratio``, the paper's Fig. 6 axis);
- wall time per stage (Fig. 7), kept by the driver in :mod:`synth.approaches`.

:class:`AccountedObjective` is the wrapper the optimisers call: it sends the rows of a batch
to an executor (or evaluates them here), records each row with its own wall time, and returns
the costs. The optimiser itself evaluates serially through it, so the ledger lives in one
process whatever runs the evaluations.
"""

from __future__ import annotations

__all__ = [
    "LEVELS",
    "MICRO_LEVELS",
    "EVALUATION_COLUMNS",
    "HISTORY_COLUMNS",
    "vector_text",
    "Ledger",
    "AccountedObjective",
]

import math
import time
from collections.abc import Sequence

import numpy as np

from pfsm.errors import SynthesisError

LEVELS = ("micro-exact", "micro-mc", "submicro")
MICRO_LEVELS = ("micro-exact", "micro-mc")
EVALUATION_COLUMNS = ("approach", "stage", "level", "iteration", "candidate", "seed", "cost",
                      "wall_seconds", "t_seconds")
#: docs/results-format.md's columns, then two additions (per-level counts, so the equivalent
#: evaluations can be recomputed with another ratio).
HISTORY_COLUMNS = ("stage", "level", "iteration", "evaluations", "evaluations_submicro_equiv",
                   "best_cost", "best_vector", "wall_seconds", "evaluations_micro",
                   "evaluations_submicro")


def _number_text(x: float) -> str:
    s = repr(float(x))  # shortest text that reads back to the same float
    return s[:-2] if s.endswith(".0") else s


def vector_text(v) -> str:
    """A vector as the paper prints it: ``[1 2 1 0 4 6 3 3 0.5 0.25 ...]`` (exact round trip)."""
    return "[" + " ".join(_number_text(x) for x in np.asarray(v, dtype=float).ravel()) + "]"


class Ledger:
    """Evaluation and iteration records of one run (JSON-able state for checkpoints).

    Parameters
    ----------
    approach : str
    elapsed_seconds : float
        Run time already spent in earlier sessions (a resumed run continues its clock).
    """

    def __init__(self, approach: str, elapsed_seconds: float = 0.0) -> None:
        self.approach = approach
        self.rows: list[list] = []
        self.history: list[list] = []
        self._offset = float(elapsed_seconds)
        self._t0 = time.perf_counter()

    # ---------------------------------------------------------------- clock

    def elapsed(self) -> float:
        """Seconds since the run started (over all sessions)."""
        return self._offset + time.perf_counter() - self._t0

    # ---------------------------------------------------------------- records

    def record(self, stage: str, level: str, iteration: int, vectors: Sequence, seeds,
               costs, walls) -> None:
        """Add one row per evaluation.

        Parameters
        ----------
        vectors : sequence of full FSM vectors, length k
        seeds : array_like of int, shape (k,), or None (noise-free evaluations)
        costs, walls : array_like, shape (k,)
        """
        if level not in LEVELS:
            raise SynthesisError(f"level = {level!r}; allowed: {', '.join(LEVELS)}")
        t = self.elapsed()
        costs = np.asarray(costs, dtype=float).ravel()
        walls = np.asarray(walls, dtype=float).ravel()
        for i in range(costs.size):
            seed = None if seeds is None else int(seeds[i])
            self.rows.append([self.approach, stage, level, int(iteration),
                              vector_text(vectors[i]), seed, float(costs[i]), float(walls[i]),
                              round(t, 6)])

    def add_iteration(self, stage: str, level: str, iteration: int, best_cost: float,
                      best_vector, wall_seconds: float) -> None:
        """One best-so-far row (counts are taken from the evaluation rows so far)."""
        counts = self.counts()
        micro = sum(counts[lv] for lv in MICRO_LEVELS)
        self.history.append([stage, level, int(iteration), sum(counts.values()), None,
                             float(best_cost), vector_text(best_vector), float(wall_seconds),
                             micro, counts["submicro"]])

    # ---------------------------------------------------------------- summaries

    def counts(self, stage: str | None = None) -> dict[str, int]:
        """Evaluations per level (all levels present, zeros included)."""
        out = dict.fromkeys(LEVELS, 0)
        for r in self.rows:
            if stage is None or r[1] == stage:
                out[r[2]] += 1
        return out

    def mean_wall(self, levels: Sequence[str]) -> float:
        """Mean wall seconds of one evaluation of the given levels (NaN if none)."""
        w = [r[7] for r in self.rows if r[2] in levels]
        return float(np.mean(w)) if w else math.nan

    def time_ratio(self) -> float:
        """Wall seconds of one microscopic evaluation over one submicroscopic one (NaN if
        either kind is absent)."""
        micro, sub = self.mean_wall(MICRO_LEVELS), self.mean_wall(("submicro",))
        if math.isnan(micro) or math.isnan(sub) or sub <= 0:
            return math.nan
        return micro / sub

    def history_rows(self) -> list[list]:
        """History with ``evaluations_submicro_equiv`` filled in with the current ratio
        (NaN for microscopic evaluations while the ratio is unknown)."""
        ratio = self.time_ratio()
        out = []
        for h in self.history:
            micro, sub = h[8], h[9]
            equiv = float(sub) if micro == 0 else sub + micro * ratio
            out.append(h[:4] + [equiv] + h[5:])
        return out

    # ---------------------------------------------------------------- state

    def state_dict(self) -> dict:
        return {"rows": self.rows, "history": self.history, "elapsed_seconds": self.elapsed()}

    @classmethod
    def from_state(cls, approach: str, state) -> Ledger:
        self = cls(approach, float(state["elapsed_seconds"]))
        self.rows = [list(r) for r in state["rows"]]
        self.history = [list(h) for h in state["history"]]
        return self


class AccountedObjective:
    """The objective an optimiser sees: evaluate, time and record every row.

    Parameters
    ----------
    objective : SubmicroObjective, MicroMcObjective or MicroExactObjective
        Anything with ``vmap``, ``level`` and ``timed(X, seeds) -> (k, 2)``.
    ledger : Ledger
    stage : str
    executor : object with ``.map``, optional
        Where the rows go (:mod:`synth.executors`); ``None`` evaluates here. Microscopic
        Monte-Carlo batches always run here (they are vectorised over the rows).
    n_workers : int, optional
        With a known worker count the batch is cut into that many contiguous chunks; otherwise
        (Dask) one row per task.
    noise_free : bool
        Record no seed (the evaluation does not use it).
    """

    def __init__(self, objective, ledger: Ledger, stage: str, *, executor=None,
                 n_workers: int | None = None, noise_free: bool = False) -> None:
        self.objective = objective
        self.ledger = ledger
        self.stage = stage
        self.level = objective.level
        self.executor = None if objective.level == "micro-mc" else executor
        self.n_workers = n_workers
        self.noise_free = noise_free
        self.iteration = 0

    def __call__(self, X, seeds) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
        k = X.shape[0]
        if k == 0:
            return np.empty(0)
        if self.executor is None or k == 1:
            res = np.asarray(self.objective.timed(X, seeds), dtype=float)
        else:
            size = math.ceil(k / self.n_workers) if self.n_workers else 1
            starts = list(range(0, k, size))
            parts = self.executor.map(_timed_chunk, [self.objective] * len(starts),
                                      [X[s:s + size] for s in starts],
                                      [seeds[s:s + size] for s in starts])
            res = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 2) for p in parts])
        if res.shape != (k, 2):
            raise SynthesisError(f"objective returned {res.shape} for {k} rows; expected ({k}, 2)")
        vectors = [self.objective.vmap.full(x) for x in X]
        self.ledger.record(self.stage, self.level, self.iteration, vectors,
                           None if self.noise_free else seeds, res[:, 0], res[:, 1])
        return res[:, 0]


def _timed_chunk(objective, X, seeds) -> np.ndarray:
    # Module level so that process pools and Dask can pickle it.
    return np.asarray(objective.timed(X, seeds), dtype=float)
