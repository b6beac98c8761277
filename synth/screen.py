"""Screening a few candidates by sequential OCBA on common random numbers (A3x's screen).

The first round gives every candidate ``n0`` evaluations; each later round adds ``delta`` by
:func:`synth.ocba.ocba_increment` until the budget is spent. Sample ``j`` of *every* candidate
has the same seed, so candidates are compared on the same episodes (arena, start pose, noise).
Without that, a candidate whose first two episodes happen to start on a black patch (a
near-zero cost; about 2 % of pairs in the paper's arena) looks unbeatable, and OCBA, seeing its
small spread, never samples it again.
"""

from __future__ import annotations

__all__ = ["Screen"]

import numpy as np

from pfsm.errors import InvalidCheckpoint
from synth.evaluation import evaluation_seeds
from synth.ocba import OcbaSettings, ocba_increment, pooled_stds


class Screen:
    """Sequential OCBA over a fixed set of candidates, with common random numbers.

    Parameters
    ----------
    candidates : array_like, shape (m, n_dims)
        The rows handed to ``fun``.
    fun : callable
        ``fun(X, seeds) -> costs`` (:mod:`synth.evaluation`'s contract).
    budget : int
        Evaluations in all, at least ``n0 m``.
    seed : int
        Sample ``j`` of every candidate is seeded ``evaluation_seeds(seed, j, 1)[0]``.
    violations : array_like, shape (m,), optional
        Constraint violation of each candidate (0: feasible); the best is then chosen by Deb's
        feasibility rule (feasible first, then smaller violation, then lower mean).
    std_prior_weight : float
        OCBA's standard deviations are shrunk towards the pooled one with this weight
        (:func:`synth.ocba.pooled_stds`; 0: the sample ones, the paper's scheme).
    """

    def __init__(self, candidates: np.ndarray, fun, budget: int, seed: int,
                 violations=None, std_prior_weight: float = 0.0) -> None:
        self.candidates = np.asarray(candidates, dtype=float)
        self.violations = None if violations is None else np.asarray(violations, dtype=float)
        self.fun, self.budget, self.seed = fun, int(budget), int(seed)
        self.std_prior_weight = float(std_prior_weight)
        self.ocba = OcbaSettings()  # the paper's n0 = 2 and delta = 4, as in the PSO-OCBA stages
        self.samples: list[list[float]] = [[] for _ in range(len(self.candidates))]
        self.nfev = 0
        self.iteration = 0
        self.finished = False

    def means(self) -> np.ndarray:
        return np.array([np.mean(s) if s else np.inf for s in self.samples])

    def step(self) -> None:
        m = len(self.candidates)
        counts = np.array([len(s) for s in self.samples], dtype=np.int64)
        if self.iteration == 0:
            add = np.full(m, self.ocba.n0, dtype=np.int64)
        else:
            stds = pooled_stds(self.samples, self.std_prior_weight)
            add = ocba_increment(self.means(), stds, counts,
                                 min(self.ocba.delta, self.budget - self.nfev))
        idx = np.repeat(np.arange(m), add)
        # Common random numbers: sample j of every structure is the same episode (arena,
        # start, noise), so structures are compared on the same draws. Without it, a structure
        # whose two first episodes happen to start on a black patch (about 2 % of pairs) looks
        # unbeatable, and OCBA, seeing its small spread, never samples it again.
        j = np.concatenate([np.arange(counts[k], counts[k] + add[k]) for k in range(m)])
        seeds = np.array([evaluation_seeds(self.seed, int(i), 1)[0] for i in j],
                         dtype=np.int64)
        costs = self.fun(self.candidates[idx], seeds)
        for k, c in zip(idx.tolist(), np.asarray(costs).tolist()):
            self.samples[k].append(float(c))
        self.nfev += int(idx.size)
        self.iteration += 1
        self.finished = self.nfev >= self.budget or m == 1

    @property
    def best(self) -> int:
        means = self.means()
        if self.violations is None:
            return int(np.argmin(means))
        v = self.violations
        return int(np.lexsort((means, np.where(v > 0, v, 0.0), v > 0))[0])

    def state_dict(self) -> dict:
        return {"kind": "screen", "candidates": self.candidates.tolist(), "budget": self.budget,
                "seed": self.seed, "samples": self.samples, "nfev": self.nfev,
                "iteration": self.iteration, "finished": self.finished}

    def load_state(self, state) -> None:
        try:
            if np.asarray(state["candidates"], dtype=float).shape != self.candidates.shape or \
                    int(state["budget"]) != self.budget or int(state["seed"]) != self.seed:
                raise InvalidCheckpoint("screen state belongs to other candidates or settings")
            self.samples = [[float(v) for v in s] for s in state["samples"]]
            self.nfev, self.iteration = int(state["nfev"]), int(state["iteration"])
            self.finished = bool(state["finished"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidCheckpoint(f"screen state is incomplete or malformed: {exc!r}") from None
        if len(self.samples) != len(self.candidates):
            raise InvalidCheckpoint("screen state has the wrong number of candidates")
