"""Many seeded episodes, serial or on local processes, with results in episode order.

Episode ``i`` of a run with seed ``s`` is seeded by ``SeedSequence(s).spawn(n)[i]`` (built
directly as ``SeedSequence(s, spawn_key=(i,))``), so its world, noise and cost do not depend on
how many workers run it, or on which: ``simulate(..., workers=1)`` and ``workers=4`` agree bit
for bit, and episode ``i`` of a 10-episode run equals episode ``i`` of a 100-episode run.

For the synthesis, :func:`evaluate_cost` is the expensive objective: one FSM vector, one seed,
``episodes`` episodes, the mean cost back.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from pfsm.errors import SimulationError
from pfsm.grammar import DEFAULT_SHAPE, Fsm, FsmShape, complete, decode
from pfsm.scenario import Scenario
from pfsm.seeding import child_sequence, resolve_seed
from pfsm.sim.episode import EpisodeResult, run_episode
from pfsm.sim.robot import KHEPERA4, Khepera4

__all__ = [
    "SimulationResult",
    "DeterminismCheck",
    "episode_seed",
    "simulate",
    "evaluate_cost",
    "check_simulator_determinism",
    "MAX_EPISODES",
]

MAX_EPISODES = 100_000
#: The longest episode simulated (s): an hour is 112,500 control steps, far past any task of
#: the scenario, and its per-step arrays still fit the machine.
MAX_HORIZON_S = 3600.0


@dataclass(frozen=True)
class SimulationResult:
    """Costs of ``episodes`` pymunk episodes of one FSM.

    ``costs`` has one eq.-1 cost per episode in episode order; ``std`` is the sample standard
    deviation (``ddof = 1``; 0 for a single episode); ``sim_seconds`` the simulated time of all
    episodes, ``wall_seconds`` the wall time of the whole call.  ``episode_results`` keeps every
    :class:`~pfsm.sim.episode.EpisodeResult` (with trajectories when recorded).
    """

    costs: tuple[float, ...]
    mean: float
    std: float
    sim_seconds: float
    wall_seconds: float
    seed: int
    workers: int
    fixed_layout: bool
    horizon_s: float
    episode_results: tuple[EpisodeResult, ...]

    @property
    def episodes(self) -> int:
        return len(self.costs)

    @property
    def completed_fraction(self) -> float:
        """Fraction of episodes that reached black and then white."""
        return sum(e.completed for e in self.episode_results) / max(1, len(self.episode_results))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall second."""
        return self.sim_seconds / self.wall_seconds if self.wall_seconds > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """The ``pfsm simulate --json`` object of ``docs/cli.md`` (plus a few extras)."""
        return {
            "costs": list(self.costs),
            "mean": self.mean,
            "std": self.std,
            "sim_seconds": self.sim_seconds,
            "wall_seconds": self.wall_seconds,
            "seed": self.seed,
            "episodes": self.episodes,
            "workers": self.workers,
            "horizon_s": self.horizon_s,
            "fixed_layout": self.fixed_layout,
            "completed": [e.completed for e in self.episode_results],
            "completed_fraction": self.completed_fraction,
            "real_time_factor": self.real_time_factor,
        }


def episode_seed(seed: int, index: int) -> np.random.SeedSequence:
    """The seed of episode ``index``: child ``index`` of ``SeedSequence(seed).spawn(...)``."""
    return child_sequence(seed, index)


def _check_episodes(episodes: int) -> int:
    if (isinstance(episodes, (bool, np.bool_)) or not isinstance(episodes, (int, np.integer))
            or not 1 <= episodes <= MAX_EPISODES):
        raise SimulationError(f"episodes = {episodes!r}; allowed: an integer in 1..{MAX_EPISODES}")
    return int(episodes)


def _check_workers(workers: int | None) -> int:
    if workers is None:
        return 1
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 0:
        raise SimulationError(f"workers = {workers!r}; allowed: an integer >= 1 (0: one per CPU)")
    return int(workers) or (os.cpu_count() or 1)


def _run_task(task: tuple) -> EpisodeResult:
    fsm, seed, index, scenario, robot, fixed_layout, horizon_s, record, labels = task
    return run_episode(fsm, episode_seed(seed, index), scenario=scenario, robot=robot,
                       fixed_layout=fixed_layout, horizon_s=horizon_s, record=record,
                       labels=labels)


def simulate(fsm: Fsm, episodes: int = 10, rng: np.random.Generator | int | None = None, *,
             workers: int | None = 1, scenario: Scenario,
             robot: Khepera4 = KHEPERA4, fixed_layout: bool = False,
             horizon_s: float | None = None, record: bool = False,
             labels: bool = False, executor: Executor | None = None) -> SimulationResult:
    """Run ``episodes`` seeded episodes of ``fsm``.

    Parameters
    ----------
    fsm : a decoded FSM (any shape).
    episodes : how many episodes (1..100000).
    rng : seed (int), Generator (one integer is drawn from it) or None (fresh entropy); the
        result records the integer seed.
    workers : local processes (1: in this process; 0: one per CPU).  Ignored when
        ``executor`` is given.
    executor : a ``concurrent.futures`` executor to reuse across calls (saves the pool's start
        up, about 0.1 s, per call).
    record : keep trajectories and raw sensor readings (for logs and pictures).
    labels : compute the chain's labels on every pose of every episode
        (:func:`pfsm.sim.episode.episode_labels`; the costs do not change).
    """
    if not isinstance(fsm, Fsm):
        raise SimulationError(f"simulate needs a decoded Fsm, got {type(fsm).__name__}")
    n = _check_episodes(episodes)
    w = _check_workers(workers)
    seed = resolve_seed(rng)
    h = scenario.horizon_s if horizon_s is None else horizon_s
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not 0 < h <= MAX_HORIZON_S:
        raise SimulationError(f"horizon = {h!r} s; allowed: a number of seconds in "
                              f"(0, {MAX_HORIZON_S:g}]")
    tasks = [(fsm, seed, i, scenario, robot, fixed_layout, h, record, labels) for i in range(n)]
    t0 = time.perf_counter()
    if executor is not None:
        results = list(executor.map(_run_task, tasks, chunksize=max(1, n // 16)))
        w = getattr(executor, "_max_workers", w)
    elif w == 1 or n == 1:
        w = 1
        results = [_run_task(t) for t in tasks]
    else:
        w = min(w, n)
        with ProcessPoolExecutor(max_workers=w) as pool:
            results = list(pool.map(_run_task, tasks, chunksize=max(1, n // (4 * w))))
    wall = time.perf_counter() - t0
    costs = tuple(float(r.cost) for r in results)
    arr = np.asarray(costs)
    std = float(arr.std(ddof=1)) if n > 1 else 0.0
    return SimulationResult(
        costs=costs,
        mean=float(arr.mean()),
        std=std,
        sim_seconds=float(sum(r.sim_seconds for r in results)),
        wall_seconds=wall,
        seed=seed,
        workers=w,
        fixed_layout=fixed_layout,
        horizon_s=float(h),
        episode_results=tuple(results),
    )


def evaluate_cost(vector: str | Sequence[float] | np.ndarray | Fsm, seed: int, *,
                  episodes: int = 1, shape: FsmShape = DEFAULT_SHAPE,
                  scenario: Scenario, fixed_layout: bool = False,
                  executor: Executor | None = None) -> float:
    """Mean eq.-1 cost of an FSM vector over ``episodes`` episodes seeded by ``seed``.

    The synthesis's submicroscopic objective: the same ``(vector, seed, episodes)`` always
    gives the same number.  A discrete-only vector is completed by behaviour (:func:`pfsm.grammar.complete`).
    """
    fsm = vector if isinstance(vector, Fsm) else decode(complete(vector, shape), shape)
    return simulate(fsm, episodes, seed, scenario=scenario, fixed_layout=fixed_layout,
                    executor=executor).mean


@dataclass(frozen=True)
class DeterminismCheck:
    """Serial twice and parallel once: do the costs agree bit for bit?"""

    ok: bool
    seed: int
    serial: tuple[float, ...]
    serial_again: tuple[float, ...]
    parallel: tuple[float, ...]
    workers: int
    message: str


def check_simulator_determinism(fsm: Fsm, episodes: int = 4, seed: int = 0, *,
                                workers: int = 2, scenario: Scenario,
                                horizon_s: float | None = None) -> DeterminismCheck:
    """Run the same episodes serially twice and on ``workers`` processes; compare bit for bit."""
    a = simulate(fsm, episodes, seed, workers=1, scenario=scenario, horizon_s=horizon_s).costs
    b = simulate(fsm, episodes, seed, workers=1, scenario=scenario, horizon_s=horizon_s).costs
    c = simulate(fsm, episodes, seed, workers=workers, scenario=scenario,
                 horizon_s=horizon_s).costs
    same = a == b and a == c
    if same:
        msg = f"{episodes} episodes, seed {seed}: serial, repeated and {workers}-worker costs agree"
    else:
        bad = [i for i in range(episodes) if not (a[i] == b[i] == c[i])]
        msg = f"episodes {bad} differ between serial, repeated and {workers}-worker runs"
    return DeterminismCheck(same, seed, a, b, c, workers, msg)
