"""The model with its response surfaces against pymunk, on whole vectors.

:func:`full_panel` draws FSMs whose continuous parts are random: half of the structures are
the exact ranking's best (where a design ends up), half uniform at random (every discrete
entry), and every continuous value uniform over what the surfaces read (their design ranges
for behaviour parameters and in-range thresholds, ``[0.05, 0.95]`` for floor thresholds).
With ``tied=True`` a behaviour has one parameter set and an FSM one in-range threshold (the
vectors :class:`synth.fullmodel.BoxedVectorMap` searches, which the model reads exactly);
with ``tied=False`` every value is drawn on its own (what the model approximates, named in
each entry).  :func:`validate_full` evaluates each one exactly on the model and over pymunk
episodes (FSM ``i`` seeded by child ``i`` of the seed) and scores them.
"""

from __future__ import annotations

__all__ = ["FullEntry", "FullValidation", "full_panel", "validate_full"]

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.grammar import BEHAVIORS, DEFAULT_SHAPE, join
from pfsm.scenario import Scenario
from pfsm.seeding import child_seed

_FLOOR = (0.05, 0.95)


def full_panel(surfaces: Any, params: Any, n: int, *, seed: int = 0, tied: bool = True,
               top_share: float = 0.5) -> list[np.ndarray]:
    """``n`` full vectors of the default shape with random continuous parts (module docstring)."""
    from pfsm.rank import rank_all

    rng = np.random.default_rng(child_seed(seed, 51))
    n_top = int(round(n * top_share))
    discs = [np.asarray(t["vector"][:8], dtype=float) for t in rank_all(params).top(n_top)]
    while len(discs) < n:
        discs.append(np.r_[rng.integers(1, 4, 2), rng.integers(0, 2, 2),
                           rng.integers(0, 7, 4)].astype(float))
    box = {i.name: (i.low, i.high) for i in surfaces.inputs}
    out = []
    for d in discs:
        by_behavior: dict[int, list[float]] = {}
        ab: list[float] = []
        for b in d[:2].astype(int):
            if tied and b in by_behavior:
                ab += by_behavior[b]
                continue
            short = BEHAVIORS[b].short
            if short == "BB":
                vals = [rng.uniform(*box["a_BB"]), rng.uniform(*box["d_BB"])]
            elif short == "LF":
                vals = [rng.uniform(*box["a_LF"]), 0.0]
            else:
                vals = [0.5, 0.0]
            by_behavior[b] = vals
            ab += vals
        p_range = None
        ac: list[float] = []
        for c in d[4:8].astype(int):
            if c in (3, 4):
                if p_range is None or not tied:
                    p_range = rng.uniform(*box["p_range"])
                ac.append(p_range)
            elif c == 0:
                ac.append(0.25)
            else:
                ac.append(rng.uniform(*_FLOOR))
        out.append(join(d, np.array(ab + ac), DEFAULT_SHAPE))
    return out


@dataclass(frozen=True)
class FullEntry:
    """One FSM: exact cost with the surfaces, without them (the defaults' model), pymunk."""

    vector: np.ndarray
    micro: float
    micro_defaults: float
    sim_mean: float
    sim_se: float
    approximations: tuple[str, ...] = ()


@dataclass(frozen=True)
class FullValidation:
    """Scores of :func:`validate_full`."""

    entries: tuple[FullEntry, ...]
    mae: float
    spearman: float
    mae_defaults: float
    spearman_defaults: float
    noise_floor: float
    episodes: int
    seed: int
    wall_seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    #: Median Spearman correlation of a perfect model against these means
    #: (:func:`calibrate.validate.noise_limits`).
    spearman_noise_ceiling: float = float("nan")

    def to_dict(self) -> dict[str, Any]:
        return {"mae": self.mae, "spearman": self.spearman, "mae_defaults": self.mae_defaults,
                "spearman_defaults": self.spearman_defaults, "noise_floor": self.noise_floor,
                "spearman_noise_ceiling": self.spearman_noise_ceiling,
                "episodes": self.episodes, "seed": self.seed, "wall_seconds": self.wall_seconds,
                "entries": [{"vector": e.vector.tolist(), "micro": e.micro,
                             "micro_defaults": e.micro_defaults, "sim_mean": e.sim_mean,
                             "sim_se": e.sim_se, "approximations": list(e.approximations)}
                            for e in self.entries], **self.extra}


def validate_full(params: Any, surfaces: Any, vectors, *, episodes: int = 100, seed: int = 0,
                  scenario: Scenario, workers: int = 1,
                  sim_cache: dict | None = None,
                  progress: Callable[[int, int], None] | None = None) -> FullValidation:
    """Exact cost of each vector with and without the surfaces against pymunk.

    ``sim_cache`` (``{vector text: (mean, se)}``) is read and filled, so the same panel can be
    scored against other parameter files without simulating it again.
    """
    from scipy.stats import spearmanr

    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.grammar import decode
    from pfsm.sim.simulate import simulate
    from pfsm.surfaces import specialise

    from .validate import noise_limits

    t0 = time.perf_counter()
    entries = []
    for i, v in enumerate(vectors):
        fsm = decode(np.asarray(v, dtype=float))
        sp = specialise(params, surfaces, fsm, extrapolate=True)
        micro = expected_cost(build_chain(fsm, sp.params)).expected_cost
        micro0 = expected_cost(build_chain(fsm, params)).expected_cost
        key = " ".join(f"{x:.10g}" for x in v) + f"|{episodes}|{seed}"
        if sim_cache is not None and key in sim_cache:
            mean, se = sim_cache[key]
        else:
            sim = simulate(fsm, episodes, child_seed(seed, i), scenario=scenario,
                           workers=workers)
            mean = float(sim.mean)
            se = float(np.std(sim.costs, ddof=1) / np.sqrt(episodes))
            if sim_cache is not None:
                sim_cache[key] = (mean, se)
        entries.append(FullEntry(np.asarray(v, dtype=float), float(micro), float(micro0),
                                 mean, se, tuple(sp.approximations)))
        if progress is not None:
            progress(i + 1, len(vectors))
    m = np.array([e.micro for e in entries])
    m0 = np.array([e.micro_defaults for e in entries])
    s = np.array([e.sim_mean for e in entries])
    se = np.array([e.sim_se for e in entries])
    return FullValidation(tuple(entries), float(np.mean(np.abs(m - s))),
                          float(spearmanr(m, s)[0]), float(np.mean(np.abs(m0 - s))),
                          float(spearmanr(m0, s)[0]),
                          float(np.mean(np.sqrt(2 / np.pi) * se)), episodes, seed,
                          time.perf_counter() - t0,
                          spearman_noise_ceiling=noise_limits(s, se, seed)[1])
