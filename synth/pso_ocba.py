"""Centralised PSO-OCBA (Di Mario et al. 2015) over MDPSO, for any noisy objective.

One iteration, as in Di Mario et al. (2015), with OCBA after Chen et al. (2000):

1. evaluate each particle's new position ``n0`` times;
2. spend the rest of the iteration's budget (``4 N_P`` by default) ``Delta`` at a time by OCBA
   over all candidates: the new positions and the personal bests;
3. a candidate's score is the mean of all its samples; a personal best keeps its samples across
   iterations; a new position whose mean beats its personal best's takes its place, with its
   samples;
4. update personal bests, the global best (the personal best of lowest mean), then velocities
   and positions (:func:`synth.mdpso.mdpso_move`).

Candidates are pooled by exact vector equality within an iteration: a new position equal to a
personal best (common once discrete variables settle) adds its samples to that design rather
than starting a second, separate estimate of the same thing, and a design that already has
``n0`` samples is not re-evaluated in step 1 (OCBA decides whether it needs more).

Two comparison modes share everything except the evaluations (``resampling``):

- ``"fixed"``: plain noisy MDPSO; each new position gets ``replications`` fresh evaluations
  per iteration (default 1) and each personal best ``pbest_reevaluations`` more (default 0);
- ``"none"``: for a noise-free objective; each design is evaluated once, never again (costs
  are remembered for the whole run, and kept in the checkpoint).

Constraints (optional ``violation(x) -> float >= 0``, 0 for a feasible design, known before
any evaluation): candidates are compared by Deb's feasibility rule -- feasible beats
infeasible, of two infeasible designs the smaller violation wins, of two feasible ones the
lower mean -- in the personal-best update and the choice of the global best, and OCBA sees an
infeasible design as worse than every feasible one (its mean is replaced by the largest mean of
the iteration plus one plus its violation), so it spends little on it. Without ``violation``
nothing changes.

Stopping: evaluation budget spent (an iteration that cannot get its first-phase evaluations
is not started), iteration limit, ``patience`` iterations without a change of the global
best vector (paper: 20), ``IDLE_LIMIT`` iterations in a row that evaluated nothing (the swarm
sits on designs it already has samples of), or a callback returning True.

Reproducibility: the run seed feeds two independent streams (``SeedSequence`` spawn keys):
``(0,)`` for the swarm, ``(1, k)`` for the seed of evaluation ``k`` (see
:mod:`synth.evaluation`). Results do not depend on the executor, and a run resumed from
:meth:`PsoOcba.state_dict` after any iteration ends exactly as an uninterrupted one.
"""

from __future__ import annotations

__all__ = [
    "IDLE_LIMIT",
    "RESAMPLING_MODES",
    "PsoOcbaSettings",
    "PsoOcba",
    "minimize_pso_ocba",
]

import dataclasses
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pfsm.errors import InvalidCheckpoint, SynthesisError
from pfsm.seeding import child_sequence, resolve_seed
from synth.checkpoint import read_checkpoint, write_checkpoint
from synth.evaluation import BatchEvaluator, evaluation_seeds
from synth.mdpso import MdpsoSettings, default_n_particles, initial_swarm, mdpso_move
from synth.ocba import OcbaSettings, ocba_increment, pooled_stds
from synth.result import IterationRecord, OptimizeResult
from synth.space import SearchSpace

RESAMPLING_MODES = ("ocba", "fixed", "none")
_METHOD = {"ocba": "pso-ocba", "fixed": "mdpso-fixed", "none": "mdpso"}
# spawn_key of the swarm's random stream (evaluation seeds use synth.evaluation's stream).
_SWARM_STREAM = 0
_STATE_KIND = "pso_ocba"
# Iterations in a row without a single evaluation after which a run stops even without
# patience: in "none" (or "ocba" with a collapsed swarm) mode the swarm can settle on designs
# that already have their samples, and only the random diversity moves could still change it.
IDLE_LIMIT = 20


def _opt_int(name: str, v, minimum: int) -> None:
    if v is None:
        return
    if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < minimum:
        raise SynthesisError(f"{name} = {v!r}; allowed: None or an integer >= {minimum}")


@dataclass(frozen=True)
class PsoOcbaSettings:
    """Settings of a PSO-OCBA run (paper defaults).

    Parameters
    ----------
    max_evaluations : int, optional
        Evaluation budget ``N_E`` (Table III). At least one of ``max_evaluations`` and
        ``max_iterations`` must be given.
    max_iterations : int, optional
    patience : int or None
        Stop after this many iterations without a change of the global best (paper: 20);
        None disables it.
    n_particles : int, optional
        ``N_P``; default: one per dimension, doubled when discrete variables exist.
    evaluations_per_iteration : int, optional
        Budget of one iteration in ``"ocba"`` mode; default ``4 N_P``; at least ``n0 N_P``.
    resampling : {"ocba", "fixed", "none"}
        See the module docstring.
    ocba : OcbaSettings
        ``n0`` (paper: 2) and ``delta`` (paper: 4).
    replications, pbest_reevaluations : int
        Per-iteration evaluations of each new position and each personal best in ``"fixed"``
        mode.
    mdpso : MdpsoSettings
        Swarm coefficients.
    std_prior_weight : float
        Pseudo-degrees of freedom of a pooled prior on every design's variance, for OCBA's
        standard deviations (0, the paper's scheme: each design's own sample std). With ``w >
        0`` a design with ``n`` samples and sample variance ``s^2`` is given
        ``((n - 1) s^2 + w s_pool^2) / (n - 1 + w)``, ``s_pool^2`` the pooled within-design
        variance of the iteration (the posterior mean under a scaled inverse-chi-square prior).
        Why: with ``n0 = 2`` on costs that are bimodal per episode, two lucky samples give a
        design a near-zero spread, OCBA then trusts it and never samples it again, and it wins
        on luck (a winner's curse); the prior keeps such a design uncertain until it is sampled.
    """

    max_evaluations: int | None = None
    max_iterations: int | None = None
    patience: int | None = 20
    n_particles: int | None = None
    evaluations_per_iteration: int | None = None
    resampling: str = "ocba"
    ocba: OcbaSettings = field(default_factory=OcbaSettings)
    replications: int = 1
    pbest_reevaluations: int = 0
    mdpso: MdpsoSettings = field(default_factory=MdpsoSettings)
    std_prior_weight: float = 0.0

    def __post_init__(self) -> None:
        _opt_int("max_evaluations", self.max_evaluations, 1)
        _opt_int("max_iterations", self.max_iterations, 1)
        _opt_int("patience", self.patience, 1)
        _opt_int("n_particles", self.n_particles, 1)
        _opt_int("evaluations_per_iteration", self.evaluations_per_iteration, 1)
        _opt_int("replications", self.replications, 1)
        _opt_int("pbest_reevaluations", self.pbest_reevaluations, 0)
        if self.max_evaluations is None and self.max_iterations is None:
            raise SynthesisError(
                "neither max_evaluations nor max_iterations is set; allowed: at least one"
            )
        w = self.std_prior_weight
        if isinstance(w, bool) or not isinstance(w, int | float) or not np.isfinite(w) or w < 0:
            raise SynthesisError(f"std_prior_weight = {w!r}; allowed: a finite number >= 0")
        if self.resampling not in RESAMPLING_MODES:
            raise SynthesisError(
                f"resampling = {self.resampling!r}; allowed: {', '.join(RESAMPLING_MODES)}"
            )
        if self.evaluations_per_iteration is not None and self.resampling != "ocba":
            raise SynthesisError(
                f"evaluations_per_iteration = {self.evaluations_per_iteration} with resampling "
                f"{self.resampling!r}; allowed only with 'ocba' (use replications and "
                "pbest_reevaluations)"
            )
        if not isinstance(self.ocba, OcbaSettings):
            raise SynthesisError(f"ocba = {self.ocba!r}; allowed: an OcbaSettings")
        if not isinstance(self.mdpso, MdpsoSettings):
            raise SynthesisError(f"mdpso = {self.mdpso!r}; allowed: an MdpsoSettings")

    def to_dict(self) -> dict:
        """Plain JSON-able form (round trip with :meth:`from_dict`)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping) -> PsoOcbaSettings:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["ocba"] = OcbaSettings(**d["ocba"])
        d["mdpso"] = MdpsoSettings(**d["mdpso"])
        return cls(**d)


def _key(x: np.ndarray) -> bytes:
    """Identity of a design: the bytes of its float64 vector."""
    return np.ascontiguousarray(x, dtype=float).tobytes()


class _Pools:
    """Designs of one iteration, pooled by exact vector equality, with their samples."""

    def __init__(self) -> None:
        self.index: dict[bytes, int] = {}
        self.vectors: list[np.ndarray] = []
        self.samples: list[list[float]] = []

    def add(self, x: np.ndarray, samples=()) -> int:
        key = _key(x)
        k = self.index.get(key)
        if k is None:
            k = len(self.vectors)
            self.index[key] = k
            self.vectors.append(np.array(x, dtype=float))
            self.samples.append([float(s) for s in samples])
        return k

    def counts(self) -> np.ndarray:
        return np.array([len(s) for s in self.samples], dtype=np.int64)

    def means(self) -> np.ndarray:
        return np.array([np.mean(s) if s else np.inf for s in self.samples])

    def stds(self, prior_weight: float = 0.0) -> np.ndarray:
        """Sample standard deviations, shrunk towards the pooled one with ``prior_weight``."""
        return pooled_stds(self.samples, prior_weight)


class PsoOcba:
    """A PSO-OCBA (or plain MDPSO) run that can be stepped, checkpointed and resumed.

    Parameters
    ----------
    fun : callable
        ``fun(X, seeds) -> costs``, ``X`` of shape (k, n_dims), ``seeds`` int64 of shape (k,),
        costs of shape (k,), lower is better (contract in :mod:`synth.evaluation`).
    bounds : scipy.optimize.Bounds, (lower, upper) or synth.space.SearchSpace
        A ready SearchSpace makes ``integrality``, ``values`` and ``categorical`` unused.
    integrality : array_like of bool, shape (n_dims,), optional
        Integer variables.
    values : mapping or sequence, optional
        Explicit allowed values of discrete variables (see
        :meth:`synth.space.SearchSpace.from_bounds`).
    categorical : array_like of bool, shape (n_dims,), optional
        Discrete variables treated as unordered ids (rule in :mod:`synth.mdpso`).
    settings : PsoOcbaSettings
    rng : numpy.random.Generator or int or None
        Seeding convention of the toolkit; the resulting int seed is recorded.
    workers : None, int or executor with ``.map``
        Where batches are evaluated (:class:`synth.evaluation.BatchEvaluator`).
    chunk_size : int, optional
        Rows per executor task.
    x0 : array_like, shape (k, n_dims) or (n_dims,), optional
        Feasible vectors that replace the first ``k <= N_P`` random initial positions.
    problem_id : str
        Free text identifying the objective (approach, scenario, parameter file hash...). It
        enters the checkpoint fingerprint, so a checkpoint of another problem is refused.
    violation : callable, optional
        ``violation(x) -> float >= 0`` of one vector (0: feasible), for Deb's feasibility rule
        (module docstring). Deterministic; not part of the state (pass it again on resume).

    Notes
    -----
    :func:`minimize_pso_ocba` shuts down a process pool the evaluator created (``workers`` an
    int); with this class, use it as a context manager or call :meth:`close`.
    """

    def __init__(
        self,
        fun: Callable,
        bounds,
        *,
        integrality=None,
        values=None,
        categorical=None,
        settings: PsoOcbaSettings | None = None,
        rng: np.random.Generator | int | None = None,
        workers=None,
        chunk_size: int | None = None,
        x0=None,
        problem_id: str = "",
        violation: Callable | None = None,
    ) -> None:
        space = (
            bounds
            if isinstance(bounds, SearchSpace)
            else SearchSpace.from_bounds(bounds, integrality, values, categorical)
        )
        if settings is None:
            raise SynthesisError(
                "settings missing; allowed: a PsoOcbaSettings with max_evaluations or "
                "max_iterations"
            )
        self._setup(fun, space, settings, resolve_seed(rng), workers, chunk_size, x0, problem_id,
                    violation)

    def _setup(self, fun, space, settings, seed, workers, chunk_size, x0, problem_id,
               violation=None) -> None:
        if not isinstance(settings, PsoOcbaSettings):
            raise SynthesisError(f"settings = {settings!r}; allowed: a PsoOcbaSettings")
        if not isinstance(problem_id, str):
            raise SynthesisError(f"problem_id = {problem_id!r}; allowed: a string")
        self.space = space
        self.settings = settings
        self.seed = seed
        self.problem_id = problem_id
        self._violation = violation
        self._violations: dict[bytes, float] = {}
        n_p = settings.n_particles or default_n_particles(space)
        self.n_particles = int(n_p)
        s = settings
        if s.resampling == "ocba":
            self.evaluations_per_iteration = s.evaluations_per_iteration or 4 * n_p
            first = s.ocba.n0 * n_p
            if self.evaluations_per_iteration < first:
                raise SynthesisError(
                    f"evaluations_per_iteration = {self.evaluations_per_iteration}; allowed: "
                    f">= n0 * n_particles = {s.ocba.n0} * {n_p} = {first}"
                )
        elif s.resampling == "fixed":
            self.evaluations_per_iteration = (s.replications + s.pbest_reevaluations) * n_p
            first = s.replications * n_p
        else:
            self.evaluations_per_iteration = n_p
            first = n_p
        if s.max_evaluations is not None and s.max_evaluations < first:
            raise SynthesisError(
                f"max_evaluations = {s.max_evaluations} allows no iteration; allowed: >= "
                f"{first} (the first evaluations of {n_p} particles)"
            )
        self._x0 = None
        if x0 is not None:
            x0 = space.check_vectors(x0)
            if x0.shape[0] > n_p:
                raise SynthesisError(
                    f"x0 has {x0.shape[0]} vectors; allowed: at most n_particles = {n_p}"
                )
            self._x0 = x0
        self.evaluator = BatchEvaluator(fun, workers, chunk_size)
        self._rng = np.random.Generator(
            np.random.PCG64(child_sequence(seed, _SWARM_STREAM))
        )
        self.positions, self.velocities = initial_swarm(space, n_p, self._rng, s.mdpso)
        if self._x0 is not None:
            self.positions[: self._x0.shape[0]] = self._x0
        self.pbest: np.ndarray | None = None
        self.pbest_samples: list[list[float]] = []
        self.gbest: np.ndarray | None = None
        self.gbest_index = -1
        self.iteration = 0
        self.nfev = 0
        self.stall = 0
        self.idle = 0
        self.wall_seconds = 0.0
        self.finished = False
        self.success = False
        self.message = "not started"
        self.history: list[IterationRecord] = []
        # "none" mode only: cost of every design evaluated so far, so a noise-free objective
        # is never asked twice about the same vector (swarms revisit discrete designs a lot).
        self._memo: dict[bytes, float] = {}

    # ------------------------------------------------------------------ lifecycle

    def __enter__(self) -> PsoOcba:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut down a process pool the evaluator created."""
        self.evaluator.close()

    @property
    def method(self) -> str:
        """``"pso-ocba"``, ``"mdpso-fixed"`` or ``"mdpso"``."""
        return _METHOD[self.settings.resampling]

    # ------------------------------------------------------------------ one iteration

    def _draw(self, pools: _Pools, add: np.ndarray) -> None:
        idx = np.repeat(np.arange(add.size), add)
        if idx.size == 0:
            return
        x = np.stack([pools.vectors[k] for k in idx])
        seeds = evaluation_seeds(self.seed, self.nfev, idx.size)
        costs = self.evaluator(x, seeds)
        self.nfev += int(idx.size)
        for k, c in zip(idx.tolist(), costs.tolist()):
            pools.samples[k].append(c)
        if self.settings.resampling == "none":
            for k, c in zip(idx.tolist(), costs.tolist()):
                self._memo[_key(pools.vectors[k])] = c

    def violation_of(self, x: np.ndarray) -> float:
        """The constraint violation of ``x`` (0 without constraints), remembered per design."""
        if self._violation is None:
            return 0.0
        key = _key(x)
        hit = self._violations.get(key)
        if hit is None:
            hit = self._violations[key] = float(self._violation(np.asarray(x, dtype=float)))
            if not hit >= 0:
                raise SynthesisError(f"violation of a design is {hit!r}; allowed: a number >= 0")
        return hit

    def _rank_key(self, pools: _Pools, k: int, means: np.ndarray) -> tuple:
        v = self.violation_of(pools.vectors[k])
        return (1, v, means[k]) if v > 0 else (0, 0.0, means[k])

    def _ocba_means(self, pools: _Pools) -> np.ndarray:
        means = pools.means()
        if self._violation is None:
            return means
        v = np.array([self.violation_of(x) for x in pools.vectors])
        if not (v > 0).any():
            return means
        finite = means[np.isfinite(means)]
        top = float(finite.max()) if finite.size else 0.0
        return np.where(v > 0, top + 1.0 + v, means)

    def _finish(self, message: str, success: bool = True) -> None:
        self.finished = True
        self.success = success
        self.message = message

    def step(self) -> bool:
        """Run one iteration.

        Returns
        -------
        bool
            False when the run had already finished or the budget cannot pay for another
            iteration (the run is then finished), True otherwise.
        """
        if self.finished:
            return False
        t0 = time.perf_counter()
        s = self.settings
        n_p = self.n_particles
        pools = _Pools()
        pb_idx = (
            [pools.add(self.pbest[i], self.pbest_samples[i]) for i in range(n_p)]
            if self.pbest is not None
            else None
        )
        new_idx = [pools.add(self.positions[i]) for i in range(n_p)]
        new_designs = sorted(set(new_idx))
        m = len(pools.vectors)
        counts = pools.counts()
        first = np.zeros(m, dtype=np.int64)
        if s.resampling == "ocba":
            first[new_designs] = np.maximum(s.ocba.n0 - counts[new_designs], 0)
        elif s.resampling == "fixed":
            first[new_designs] = s.replications
            if pb_idx is not None:
                first[sorted(set(pb_idx))] += s.pbest_reevaluations
        else:
            for k in new_designs:
                if counts[k] == 0:
                    known = self._memo.get(_key(pools.vectors[k]))
                    if known is None:
                        first[k] = 1
                    else:
                        pools.samples[k].append(known)
        budget = self.evaluations_per_iteration if s.resampling == "ocba" else int(first.sum())
        if s.max_evaluations is not None:
            left = s.max_evaluations - self.nfev
            if int(first.sum()) > left:
                self._finish(
                    f"evaluation budget spent ({self.nfev} of {s.max_evaluations}; the "
                    f"{int(first.sum())} evaluations of another iteration do not fit)"
                )
                return False
            budget = min(budget, left)
        nfev_before = self.nfev
        self._draw(pools, first)
        rest = budget - int(first.sum())
        while rest > 0:
            # OCBA over every candidate of the iteration, new positions and personal bests.
            add = min(s.ocba.delta, rest)
            stds = pools.stds(s.std_prior_weight)
            self._draw(pools, ocba_increment(self._ocba_means(pools), stds, pools.counts(), add))
            rest -= add

        means = pools.means()
        if self.pbest is None:
            self.pbest = self.positions.copy()
            pb_idx = list(new_idx)
        elif self._violation is None:
            for i in range(n_p):
                if means[new_idx[i]] < means[pb_idx[i]]:
                    pb_idx[i] = new_idx[i]
                    self.pbest[i] = self.positions[i]
        else:
            for i in range(n_p):
                if self._rank_key(pools, new_idx[i], means) < self._rank_key(pools, pb_idx[i], means):
                    pb_idx[i] = new_idx[i]
                    self.pbest[i] = self.positions[i]
        self.pbest_samples = [list(pools.samples[k]) for k in pb_idx]
        if self._violation is None:
            g = int(np.argmin(means[pb_idx]))
        else:
            g = min(range(n_p), key=lambda i: self._rank_key(pools, pb_idx[i], means))
        gbest = self.pbest[g].copy()
        if self.gbest is None or not np.array_equal(gbest, self.gbest):
            self.stall = 0
        else:
            self.stall += 1
        self.gbest, self.gbest_index = gbest, g
        self.iteration += 1
        self.idle = self.idle + 1 if self.nfev == nfev_before else 0

        if s.max_evaluations is not None and self.nfev >= s.max_evaluations:
            self._finish(f"evaluation budget spent ({self.nfev} of {s.max_evaluations})")
        elif s.max_iterations is not None and self.iteration >= s.max_iterations:
            self._finish(f"iteration limit reached ({self.iteration})")
        elif s.patience is not None and self.stall >= s.patience:
            self._finish(f"no new global best in {s.patience} iterations")
        elif self.idle >= IDLE_LIMIT:
            self._finish(f"no new design to evaluate in {IDLE_LIMIT} iterations (the swarm "
                         "has settled on designs it has already sampled)")
        else:
            self.positions, self.velocities, _ = mdpso_move(
                self.positions, self.velocities, self.pbest, self.gbest, self.space,
                s.mdpso, self._rng,
            )
            self.message = f"in progress after iteration {self.iteration}"
        self.wall_seconds += time.perf_counter() - t0
        rec = IterationRecord(
            self.iteration, self.nfev, float(np.mean(self.pbest_samples[g])),
            self.gbest.copy(), self.wall_seconds,
        )
        rec.best_x.setflags(write=False)
        self.history.append(rec)
        return True

    # ------------------------------------------------------------------ results

    def result(self) -> OptimizeResult:
        """The run's result so far (``success`` is False while it is in progress).

        Raises
        ------
        SynthesisError
            Before the first iteration (there is no best yet).
        """
        if self.gbest is None:
            raise SynthesisError("no result before the first iteration has run")
        x = self.gbest.copy()
        x.setflags(write=False)
        samples = np.array(self.pbest_samples[self.gbest_index], dtype=float)
        samples.setflags(write=False)
        return OptimizeResult(
            x=x,
            fun=float(np.mean(samples)),
            samples=samples,
            nfev=self.nfev,
            nit=self.iteration,
            wall_seconds=self.wall_seconds,
            seed=self.seed,
            method=self.method,
            n_particles=self.n_particles,
            success=self.finished and self.success,
            message=self.message,
            history=tuple(self.history),
        )

    def run(
        self,
        callback: Callable[[OptimizeResult], bool | None] | None = None,
        checkpoint: str | os.PathLike | None = None,
        checkpoint_every: int = 1,
    ) -> OptimizeResult:
        """Iterate until a stopping rule holds.

        Parameters
        ----------
        callback : callable, optional
            ``callback(intermediate_result)`` after each iteration; returning True (or raising
            StopIteration) stops the run (scipy convention).
        checkpoint : path-like, optional
            Where to write the state (atomically) every ``checkpoint_every`` iterations and
            when the run ends.
        checkpoint_every : int

        Returns
        -------
        OptimizeResult
        """
        _opt_int("checkpoint_every", checkpoint_every, 1)
        while not self.finished:
            if not self.step():
                break
            if callback is not None:
                try:
                    stop = bool(callback(self.result()))
                except StopIteration:
                    stop = True
                if stop:
                    self._finish(f"stopped by the callback after iteration {self.iteration}",
                                 success=False)
            if (checkpoint is not None and not self.finished
                    and self.iteration % checkpoint_every == 0):
                self.save(checkpoint)
        if checkpoint is not None:
            self.save(checkpoint)
        return self.result()

    # ------------------------------------------------------------------ state

    def config(self) -> dict:
        """What defines the run (its checkpoint fingerprint is computed from this)."""
        return {
            "kind": _STATE_KIND,
            "space": self.space.to_dict(),
            "settings": self.settings.to_dict(),
            "seed": self.seed,
            "problem_id": self.problem_id,
            "x0": None if self._x0 is None else self._x0.tolist(),
        }

    def _state(self) -> dict:
        return {
            "iteration": self.iteration,
            "nfev": self.nfev,
            "stall": self.stall,
            "idle": self.idle,
            "wall_seconds": self.wall_seconds,
            "finished": self.finished,
            "success": self.success,
            "message": self.message,
            "positions": self.positions.tolist(),
            "velocities": self.velocities.tolist(),
            "pbest": None if self.pbest is None else self.pbest.tolist(),
            "pbest_samples": [list(p) for p in self.pbest_samples],
            "gbest": None if self.gbest is None else self.gbest.tolist(),
            "gbest_index": self.gbest_index,
            "rng": self._rng.bit_generator.state,
            "history": [r.to_dict() for r in self.history],
            "memo": [[np.frombuffer(k).tolist(), c] for k, c in self._memo.items()],
        }

    def state_dict(self) -> dict:
        """JSON-able ``{"config": ..., "state": ...}`` of the run after its last iteration."""
        return {"config": self.config(), "state": self._state()}

    def load_state(self, state: Mapping) -> None:
        """Restore the state part of :meth:`state_dict` (the config must already match).

        Raises
        ------
        InvalidCheckpoint
            If the state is incomplete or does not fit the problem's dimensions.
        """
        n_p, d = self.n_particles, self.space.n_dims
        try:
            pos = np.asarray(state["positions"], dtype=float)
            vel = np.asarray(state["velocities"], dtype=float)
            pbest = None if state["pbest"] is None else np.asarray(state["pbest"], dtype=float)
            gbest = None if state["gbest"] is None else np.asarray(state["gbest"], dtype=float)
            samples = [[float(v) for v in p] for p in state["pbest_samples"]]
            rng_state = dict(state["rng"])
            history = [IterationRecord.from_dict(r) for r in state["history"]]
            memo = {_key(np.asarray(v, dtype=float)): float(c) for v, c in state["memo"]}
            scalars = (
                int(state["iteration"]), int(state["nfev"]), int(state["stall"]),
                int(state["idle"]),
                float(state["wall_seconds"]), bool(state["finished"]), bool(state["success"]),
                str(state["message"]), int(state["gbest_index"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidCheckpoint(f"optimiser state is incomplete or malformed: {exc!r}") from None
        shapes_ok = (
            pos.shape == (n_p, d)
            and vel.shape == (n_p, d)
            and (pbest is None or pbest.shape == (n_p, d))
            and (gbest is None or gbest.shape == (d,))
            and (pbest is None or (len(samples) == n_p and all(samples)))
            and len(history) == scalars[0]
        )
        if not shapes_ok:
            raise InvalidCheckpoint(
                f"optimiser state does not fit {n_p} particles of {d} variables "
                f"(positions {pos.shape}, iteration {scalars[0]}, {len(history)} records)"
            )
        if rng_state.get("bit_generator") != "PCG64":
            raise InvalidCheckpoint(
                f"optimiser state has a {rng_state.get('bit_generator')!r} generator; "
                "expected PCG64"
            )
        try:
            self._rng.bit_generator.state = rng_state
        except (TypeError, ValueError, KeyError) as exc:
            raise InvalidCheckpoint(f"optimiser state has a malformed rng state: {exc!r}") from None
        self.positions, self.velocities = pos, vel
        self.pbest, self.gbest, self.pbest_samples = pbest, gbest, samples
        (self.iteration, self.nfev, self.stall, self.idle, self.wall_seconds, self.finished,
         self.success, self.message, self.gbest_index) = scalars
        self.history = history
        self._memo = memo

    @classmethod
    def from_state(
        cls, state: Mapping, fun: Callable, *, workers=None, chunk_size: int | None = None,
        violation: Callable | None = None,
    ) -> PsoOcba:
        """Rebuild a run from :meth:`state_dict` (the objective is not part of the state).

        Raises
        ------
        InvalidCheckpoint
            If the dict is not a PSO-OCBA state.
        """
        try:
            config = state["config"]
            if config["kind"] != _STATE_KIND:
                raise InvalidCheckpoint(
                    f"state is of kind {config['kind']!r}; expected {_STATE_KIND!r}"
                )
            space = SearchSpace.from_dict(config["space"])
            settings = PsoOcbaSettings.from_dict(config["settings"])
            seed, problem_id, x0 = int(config["seed"]), config["problem_id"], config["x0"]
        except (KeyError, TypeError, SynthesisError) as exc:
            raise InvalidCheckpoint(f"optimiser config is incomplete or malformed: {exc}") from None
        self = cls.__new__(cls)
        self._setup(fun, space, settings, seed, workers, chunk_size, x0, problem_id, violation)
        self.load_state(state["state"])
        return self

    def save(self, path: str | os.PathLike) -> Path:
        """Write :meth:`state_dict` as an atomic JSON checkpoint (:mod:`synth.checkpoint`)."""
        return write_checkpoint(path, self.config(), self._state())


def minimize_pso_ocba(
    fun: Callable,
    bounds,
    *,
    integrality=None,
    values=None,
    categorical=None,
    settings: PsoOcbaSettings | None = None,
    rng: np.random.Generator | int | None = None,
    workers=None,
    chunk_size: int | None = None,
    x0=None,
    problem_id: str = "",
    callback: Callable[[OptimizeResult], bool | None] | None = None,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: int = 1,
    resume: bool = False,
    violation: Callable | None = None,
) -> OptimizeResult:
    """Minimise a noisy mixed-integer objective with PSO-OCBA (or plain MDPSO).

    Parameters are those of :class:`PsoOcba` and :meth:`PsoOcba.run`, plus:

    resume : bool
        If True and ``checkpoint`` exists, continue the run it holds. Its configuration must
        equal this call's (problem, settings, seed, ``problem_id``, ``x0``); with ``rng=None``
        the checkpoint's seed is used.

    Returns
    -------
    OptimizeResult

    Raises
    ------
    InvalidCheckpoint
        When resuming from a corrupted checkpoint or one of another run.
    SynthesisError
        For invalid problem or settings.

    Examples
    --------
    >>> def noisy_sphere(X, seeds):
    ...     noise = [np.random.default_rng(s).normal() for s in seeds]
    ...     return (X ** 2).sum(axis=1) + 0.1 * np.array(noise)
    >>> res = minimize_pso_ocba(noisy_sphere, ([-5, -5], [5, 5]), integrality=[False, True],
    ...                         settings=PsoOcbaSettings(max_evaluations=800), rng=1)
    >>> bool(abs(res.x[0]) < 0.5 and res.x[1] == 0)
    True
    """
    if resume and checkpoint is not None and Path(checkpoint).exists():
        found, _ = read_checkpoint(checkpoint)
        if rng is None:
            rng = found.get("seed")
            if not isinstance(rng, int):
                raise InvalidCheckpoint(f"checkpoint {checkpoint} has no usable seed")
        opt = PsoOcba(
            fun, bounds, integrality=integrality, values=values, categorical=categorical,
            settings=settings, rng=rng, workers=workers, chunk_size=chunk_size, x0=x0,
            problem_id=problem_id, violation=violation,
        )
        _, state = read_checkpoint(checkpoint, expected_config=opt.config())
        opt.load_state(state)
    else:
        opt = PsoOcba(
            fun, bounds, integrality=integrality, values=values, categorical=categorical,
            settings=settings, rng=rng, workers=workers, chunk_size=chunk_size, x0=x0,
            problem_id=problem_id, violation=violation,
        )
    with opt:
        return opt.run(callback=callback, checkpoint=checkpoint,
                       checkpoint_every=checkpoint_every)
