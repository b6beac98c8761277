"""The objectives of the synthesis approaches, as picklable module-level callables.

Every objective follows the contract of :mod:`synth.evaluation`: ``fun(X, seeds) -> costs``,
row ``i`` depending on ``X[i]`` and ``seeds[i]`` only. What a row of ``X`` holds depends on
the stage (``part``):

- ``"full"``: the whole vector ``B D C A_B A_C`` (A1);
- ``"discrete"``: ``B D C``, completed with a fixed continuous part (A2's first stage, A3's
  and A3x's discrete stages);
- ``"continuous"``: ``A_B A_C``, joined to a frozen discrete part (the second stages).

Levels:

- :class:`SubmicroObjective` — one pymunk episode per evaluation (:mod:`pfsm.sim`) on the
  objective's scenario, the episode seeded by the evaluation's seed
  (``pfsm.sim.simulate.simulate(fsm, episodes, seed, scenario=scenario)``);
- :class:`MicroMcObjective` — **one** Monte-Carlo run of the microscopic model per evaluation
  (the paper's noisy microscopic evaluation), the whole batch vectorised together
  (:func:`synth.micro_batch.mc_runs_batch`);
- :class:`MicroExactObjective` — the exact expected cost on the product chain
  (:func:`pfsm.evaluate.expected_cost`), noise-free (seeds ignored).

The scenario and the microscopic parameters are the objective's own fields, given by the
caller (:mod:`synth.approaches` resolves them once per run); nothing here falls back to the
built-in scenario.

Each objective also offers :meth:`timed` (costs and per-row wall seconds) so that the
accounting of :mod:`synth.accounting` can record every evaluation's own time, wherever it ran.
"""

from __future__ import annotations

__all__ = [
    "PARTS",
    "VectorMap",
    "SubmicroObjective",
    "MicroMcObjective",
    "MicroExactObjective",
    "timed_rows",
]

import time
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.grammar import DEFAULT_SHAPE, FsmShape, decode, default_continuous, join
from pfsm.params import MicroParams
from pfsm.scenario import Scenario

PARTS = ("full", "discrete", "continuous")


@dataclass(frozen=True, eq=False)
class VectorMap:
    """How a row of the optimiser's ``X`` becomes a full FSM vector.

    Parameters
    ----------
    part : {"full", "discrete", "continuous"}
    shape : FsmShape
    fixed : numpy.ndarray, optional
        The other part: the continuous part for ``"discrete"`` (default: each row's own
        defaults by behaviour and condition, :func:`pfsm.grammar.default_continuous`), the
        frozen discrete part for ``"continuous"`` (required); unused for ``"full"``.
    """

    part: str = "full"
    shape: FsmShape = DEFAULT_SHAPE
    fixed: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        if self.part not in PARTS:
            raise SynthesisError(f"part = {self.part!r}; allowed: {', '.join(PARTS)}")
        fixed = self.fixed
        if self.part == "discrete":
            n = self.shape.n_continuous
        elif self.part == "continuous":
            if fixed is None:
                raise SynthesisError("a continuous-part objective needs the frozen discrete part")
            n = self.shape.n_discrete
        else:
            fixed, n = None, 0
        if fixed is not None:
            fixed = np.array(fixed, dtype=float).reshape(-1)
            if fixed.size != n:
                raise SynthesisError(
                    f"fixed part has {fixed.size} values; the {self.part} stage of shape "
                    f"{self.shape.as_tuple()} needs {n}"
                )
            fixed.setflags(write=False)
        object.__setattr__(self, "fixed", fixed)

    def full(self, x: np.ndarray) -> np.ndarray:
        """The full validated vector of one row, shape (n_vars,)."""
        x = np.asarray(x, dtype=float)
        if self.part == "full":
            return join(x[: self.shape.n_discrete], x[self.shape.n_discrete:], self.shape)
        if self.part == "discrete":
            rest = default_continuous(x, self.shape) if self.fixed is None else self.fixed
            return join(x, rest, self.shape)
        return join(self.fixed, x, self.shape)


def timed_rows(fun, x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    """``(k, 2)`` array of ``[cost, wall_seconds]``, one row per evaluation, evaluated one by one.

    Module level so process pools and Dask can pickle it.
    """
    out = np.empty((len(x), 2))
    for i in range(len(x)):
        t0 = time.perf_counter()
        out[i, 0] = float(fun(x[i:i + 1], seeds[i:i + 1])[0])
        out[i, 1] = time.perf_counter() - t0
    return out


@dataclass(frozen=True, eq=False)
class SubmicroObjective:
    """Mean eq.-1 cost of ``episodes`` pymunk episodes per evaluation.

    Parameters
    ----------
    vmap : VectorMap
    scenario : Scenario
        The world of the episodes.
    horizon_s : float, optional
        Episode length (None: the scenario's own; tests use shorter ones).
    episodes : int
        Episodes per evaluation (1: the paper's single noisy evaluation).
    """

    vmap: VectorMap
    scenario: Scenario
    horizon_s: float | None = None
    episodes: int = 1

    level = "submicro"

    def __call__(self, X, seeds) -> np.ndarray:
        from pfsm.sim.simulate import simulate

        X = np.atleast_2d(np.asarray(X, dtype=float))
        seeds = np.asarray(seeds, dtype=np.int64).reshape(-1)
        out = np.empty(X.shape[0])
        for i in range(X.shape[0]):
            fsm = decode(self.vmap.full(X[i]), self.vmap.shape)
            out[i] = simulate(fsm, self.episodes, int(seeds[i]), scenario=self.scenario,
                              horizon_s=self.horizon_s).mean
        return out

    def timed(self, X, seeds) -> np.ndarray:
        """``(k, 2)`` ``[cost, wall_seconds]`` (episodes are independent: time each row)."""
        return timed_rows(self, np.atleast_2d(np.asarray(X, dtype=float)),
                          np.asarray(seeds, dtype=np.int64).reshape(-1))


@dataclass(frozen=True, eq=False)
class MicroMcObjective:
    """One Monte-Carlo run of the microscopic model per evaluation (A3's first stage).

    Parameters
    ----------
    vmap : VectorMap
        Usually the ``"discrete"`` part (the continuous part does not enter the model).
    params : MicroParams
        The microscopic model's parameters.
    horizon_steps : int, optional
        ``T`` (None: the parameters' own horizon).
    """

    vmap: VectorMap
    params: MicroParams
    horizon_steps: int | None = None

    level = "micro-mc"

    def __call__(self, X, seeds) -> np.ndarray:
        from synth.micro_batch import mc_runs_batch

        X = np.atleast_2d(np.asarray(X, dtype=float))
        fsms = [decode(self.vmap.full(x), self.vmap.shape) for x in X]
        return mc_runs_batch(fsms, seeds, self.params, horizon_steps=self.horizon_steps).costs

    def timed(self, X, seeds) -> np.ndarray:
        """``(k, 2)``: the batch runs vectorised, each row is charged an equal share of it."""
        t0 = time.perf_counter()
        c = self(X, seeds)
        share = (time.perf_counter() - t0) / max(1, c.size)
        return np.column_stack([c, np.full(c.size, share)])


@dataclass(frozen=True, eq=False)
class MicroExactObjective:
    """Exact expected cost on the product chain (noise-free; seeds are ignored).

    For shapes too large to rank exhaustively (A3x runs MDPSO without replications on it).

    Parameters
    ----------
    vmap : VectorMap
    params : MicroParams
        The microscopic model's parameters.
    horizon_steps : int, optional
        ``T`` (None: the parameters' own horizon).
    """

    vmap: VectorMap
    params: MicroParams
    horizon_steps: int | None = None

    level = "micro-exact"

    def __call__(self, X, seeds=None) -> np.ndarray:
        from pfsm.chain import build_chain
        from pfsm.evaluate import expected_cost

        X = np.atleast_2d(np.asarray(X, dtype=float))
        out = np.empty(X.shape[0])
        for i in range(X.shape[0]):
            chain = build_chain(decode(self.vmap.full(X[i]), self.vmap.shape), self.params)
            out[i] = expected_cost(chain, self.horizon_steps).expected_cost
        return out

    def timed(self, X, seeds=None) -> np.ndarray:
        X = np.atleast_2d(np.asarray(X, dtype=float))
        return timed_rows(self, X, np.zeros(X.shape[0], dtype=np.int64))
