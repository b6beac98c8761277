"""The simulated calibration log: the controllers of ``--from-sim`` run in pymunk and written in
the log schema of ``docs/cli.md`` (one Parquet file, one arena file per run).

Used by :mod:`calibrate.fromsim` (the calibration of the default parameters) and by
:mod:`calibrate.design` (the same controllers at the points of the response surfaces' design).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pfsm.errors import InvalidLog
from pfsm.grammar import BEHAVIORS, MANUAL_VECTOR, complete, decode
from pfsm.scenario import Scenario
from pfsm.seeding import child_seed, resolve_seed

__all__ = ["CONTROLLERS", "PAIR_CONTROLLER", "PAIR_RULES", "controller_vector",
           "episodes_per_controller", "simulated_log"]


#: Controllers of ``--from-sim``: name -> discrete part (default shape).  The continuous part is
#: the grammar's completion by behaviour, except for the manual FSM (Fig. 2 in full).
#: Conditions 3 and 4 ("in range" and "not in range") with the same threshold never hold
#: together, so ``C = 3 4 3 4`` is a transition that never fires: a single-behaviour FSM.
CONTROLLERS: Mapping[str, str] = {
    "BB": "[1 1 1 0 3 4 3 4]",
    "LF": "[2 2 1 0 3 4 3 4]",
    "SP": "[3 3 1 0 3 4 3 4]",
    "LF->BB": "[2 1 1 0 3 0 4 0]",
    "manual": " ".join(f"{v:g}" for v in MANUAL_VECTOR),
}
#: The controller of ``--pair bb-lf``: it hands over both ways on every percept, so Braitenberg
#: and light following alternate every control step (the pair rates of :mod:`pfsm.ratemodel`).
PAIR_CONTROLLER: Mapping[str, str] = {"pair": "[1 2 1 0 0 0 0 0]"}
#: ``--pair`` rules: ``none`` leaves the pair out, ``bb-lf`` simulates and fits it.
PAIR_RULES = ("none", "bb-lf")


def controller_vector(text: str) -> np.ndarray:
    """A controller's full vector: Fig. 2's for the manual FSM, completion by behaviour otherwise."""
    return complete(text)
#: Episodes of each controller relative to ``episodes`` (stop needs few: nothing changes).
_SHARE = {"BB": 1.0, "LF": 1.0, "SP": 0.2, "LF->BB": 1.0, "manual": 1.0}


def episodes_per_controller(episodes: int, controllers: Mapping[str, str] = CONTROLLERS
                            ) -> dict[str, int]:
    """How many episodes each controller gets for ``episodes`` (stop alone a fifth, at least 1)."""
    return {name: max(1, round(episodes * _SHARE.get(name, 1.0))) for name in controllers}


def _trajectory_frame(ep, run: str, arena_name: str) -> pd.DataFrame:
    t = ep.trajectory
    n = len(t.behavior)
    short = np.array([""] + [BEHAVIORS[i].short for i in BEHAVIORS.ids], dtype=object)
    return pd.DataFrame({
        "run": run, "t": t.t_s[:n], "x": t.x_m[:n], "y": t.y_m[:n], "theta": t.theta_rad[:n],
        "behavior": short[t.behavior.astype(int)], "fsm_state": t.fsm_state.astype(int),
        "arena": arena_name,
    })


def _episode(task: tuple):
    """One recorded episode, seeded exactly as :func:`pfsm.sim.simulate.simulate` seeds it."""
    from pfsm.sim.episode import run_episode
    from pfsm.sim.simulate import episode_seed

    fsm, seed, index, scenario = task
    return run_episode(fsm, episode_seed(seed, index), scenario=scenario, record=True)


def simulated_log(folder: str | Path, *, episodes: int = 20, seed: int = 0,
                  scenario: Scenario, workers: int = 1,
                  controllers: Mapping[str, str] = CONTROLLERS,
                  progress: Callable[[int, int], None] | None = None,
                  executor: Any = None) -> tuple[Path, dict]:
    """Simulate the controllers and write one Parquet log with its arena files into ``folder``.

    Returns the log path and the provenance (controller vectors, episodes, seeds, mean costs).
    Controller ``i`` gets the seed of child ``i`` of ``SeedSequence(seed)``, and its episode
    ``j`` the seed :func:`pfsm.sim.simulate.simulate` would give it, so the episodes do not
    depend on which other controllers run or on ``workers``.  ``executor`` (anything with a
    ``concurrent.futures``-style ``map``, such as a Dask client's) runs the episodes instead of
    ``workers`` local processes; the log is the same.
    """
    if episodes < 1:
        raise InvalidLog(f"--episodes {episodes}; allowed: an integer >= 1")
    seed = resolve_seed(seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    provenance: dict = {"simulator": "pfsm.sim (pymunk)", "seed": seed, "controllers": {}}
    tasks, owners = [], []
    for i, (name, vector) in enumerate(controllers.items()):
        n = episodes_per_controller(episodes, {name: vector})[name]
        seed_i = child_seed(seed, i)
        fsm = decode(controller_vector(vector))
        provenance["controllers"][name] = {"vector": vector, "episodes": n, "seed": seed_i}
        for j in range(n):
            tasks.append((fsm, seed_i, j, scenario))
            owners.append((name, j))
    frames = []
    costs: dict[str, list[float]] = {name: [] for name in controllers}
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 and executor is None else None
    try:
        if executor is not None:
            results = executor.map(_episode, tasks)
        else:
            results = pool.map(_episode, tasks, chunksize=2) if pool else map(_episode, tasks)
        for done, ((name, j), ep) in enumerate(zip(owners, results), start=1):
            run = f"{name}#{j}"
            arena_name = f"arena.{name.replace('->', '-')}.{j}.json"
            ep.world.arena.to_json(folder / arena_name)
            frames.append(_trajectory_frame(ep, run, arena_name))
            costs[name].append(float(ep.cost))
            if progress is not None:
                progress(done, len(tasks))
    finally:
        if pool is not None:
            pool.shutdown()
    for name, c in costs.items():
        provenance["controllers"][name]["mean_cost"] = float(np.mean(c))
    log = folder / "sim-log.parquet"
    pd.concat(frames, ignore_index=True).to_parquet(log, index=False)
    return log, provenance


