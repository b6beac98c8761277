"""Screening a few candidates by sequential OCBA on common random numbers (A3x's screen).

The first round gives every candidate ``n0`` evaluations; each later round adds ``delta`` by
:func:`synth.ocba.ocba_increment` until the budget is spent. Sample ``j`` of *every* candidate
has the same seed, so candidates are compared on the same episodes (arena, start pose, noise).
Without that, a candidate whose first two episodes happen to start on a black patch (a
near-zero cost; about 2 % of pairs in the paper's arena) looks unbeatable, and OCBA, seeing its
small spread, never samples it again.

Given each candidate's exact model cost (A4), the screen chooses by estimates that lean on the
model as far as its agreement with the episodes allows (:mod:`synth.model_prior`). It still
allocates by the sample means: allocating by the estimates starves the designs the model
ranks low, so where the model is wrong (its best two designs 0.17 and 0.11 too cheap, the one it
ranked fifth the best in pymunk) the episodes never show it.
"""

from __future__ import annotations

__all__ = ["Screen"]

import numpy as np

from pfsm.errors import InvalidCheckpoint, SynthesisError
from synth.evaluation import evaluation_seeds
from synth.model_prior import ModelPrior, model_prior_means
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
    model_costs : array_like, shape (m,), optional
        Each candidate's exact model cost: the choice then takes
        :func:`synth.model_prior.model_prior_means` instead of the sample means (OCBA's
        allocation keeps the sample means).
    """

    def __init__(self, candidates: np.ndarray, fun, budget: int, seed: int,
                 violations=None, std_prior_weight: float = 0.0, model_costs=None) -> None:
        self.candidates = np.asarray(candidates, dtype=float)
        self.model_costs = (None if model_costs is None
                            else np.asarray(model_costs, dtype=float).reshape(-1))
        if self.model_costs is not None and self.model_costs.shape != (len(self.candidates),):
            raise SynthesisError(f"model_costs has {self.model_costs.size} entries for "
                             f"{len(self.candidates)} candidates")
        self.violations = None if violations is None else np.asarray(violations, dtype=float)
        self.fun, self.budget, self.seed = fun, int(budget), int(seed)
        self.std_prior_weight = float(std_prior_weight)
        self.ocba = OcbaSettings()  # the paper's n0 = 2 and delta = 4, as in the PSO-OCBA stages
        self.samples: list[list[float]] = [[] for _ in range(len(self.candidates))]
        self.nfev = 0
        self.iteration = 0
        self.finished = False

    def means(self) -> np.ndarray:
        """The candidates' sample means (inf before their first sample)."""
        return np.array([np.mean(s) if s else np.inf for s in self.samples])

    def model_prior(self) -> ModelPrior | None:
        """The model-aided estimates, once every candidate has two samples (else None)."""
        if self.model_costs is None or any(len(s) < 2 for s in self.samples):
            return None
        return model_prior_means(self.samples, self.model_costs)

    def estimates(self) -> np.ndarray:
        """What the choice takes: the model-aided estimates when the screen has model costs,
        else the sample means."""
        prior = self.model_prior()
        return self.means() if prior is None else prior.means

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
        return self.best_of(self.estimates())

    def best_of(self, estimates: np.ndarray) -> int:
        """The choice given the screen's ``estimates``: the cheapest, feasible ones first."""
        if self.violations is None:
            return int(np.argmin(estimates))
        v = self.violations
        return int(np.lexsort((estimates, np.where(v > 0, v, 0.0), v > 0))[0])

    def state_dict(self) -> dict:
        out = {"kind": "screen", "candidates": self.candidates.tolist(), "budget": self.budget,
               "seed": self.seed, "samples": self.samples, "nfev": self.nfev,
               "iteration": self.iteration, "finished": self.finished}
        if self.model_costs is not None:
            out["model_costs"] = self.model_costs.tolist()
        return out

    def load_state(self, state) -> None:
        try:
            if np.asarray(state["candidates"], dtype=float).shape != self.candidates.shape or \
                    int(state["budget"]) != self.budget or int(state["seed"]) != self.seed:
                raise InvalidCheckpoint("screen state belongs to other candidates or settings")
            mine = None if self.model_costs is None else self.model_costs.tolist()
            if state.get("model_costs") != mine:
                raise InvalidCheckpoint("screen state was taken with other model costs")
            self.samples = [[float(v) for v in s] for s in state["samples"]]
            self.nfev, self.iteration = int(state["nfev"]), int(state["iteration"])
            self.finished = bool(state["finished"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidCheckpoint(f"screen state is incomplete or malformed: {exc!r}") from None
        if len(self.samples) != len(self.candidates):
            raise InvalidCheckpoint("screen state has the wrong number of candidates")
