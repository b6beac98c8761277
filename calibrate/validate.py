"""How well a calibrated microscopic model predicts the submicroscopic (pymunk) one.

A panel of FSMs (the manual one of Fig. 2, each single-behaviour one, and ``N`` random ones of the
default shape, distinct after canonicalisation) is evaluated twice: the exact expected cost on the
microscopic chain (:func:`pfsm.evaluate.expected_cost` under the given parameters, and under the
paper's Table V prior for comparison) and the mean pymunk cost over ``episodes`` episodes with
its 95 % t-interval.  Agreement is summarised by the Spearman rank correlation and the mean
absolute error between the two levels.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from pfsm.grammar import (
    DEFAULT_SHAPE,
    MANUAL_VECTOR,
    canonical,
    decode,
    discrete_bounds,
)
from pfsm.params import MicroParams, load_params, params_from_scenario
from pfsm.scenario import Scenario
from pfsm.seeding import child_seed, resolve_seed

from .controllers import panel_vector

__all__ = ["PanelEntry", "ValidationResult", "load_calibrated", "panel_vectors", "validate",
           "rescore", "save_scatter"]


def load_calibrated(path: str | Path, scenario: Scenario, *,
                    initial: bool = True) -> MicroParams:
    """:func:`pfsm.params.load_params`, plus (``initial``) the calibrated start distribution.

    The calibration file's ``initial.P_i`` (share of runs starting on each floor) replaces the
    geometric ``P_i`` unless the model's loader already took it from the file.  Randomly placed
    starts avoid walls and obstacles, so they land on black more often than the area ratio.
    """
    import json

    params = load_params(path, scenario=scenario)
    if not initial:
        return params
    try:
        initial = json.loads(Path(path).read_text()).get("initial", {}).get("P_i")
    except (OSError, ValueError, AttributeError):
        initial = None
    if initial and params.sources.get("P_i", "geometry") == "geometry":
        p_i = tuple(float(initial.get(k, 0.0)) for k in ("GF", "BF", "WF"))
        total = sum(p_i)
        if total > 0:
            p_i = tuple(x / total for x in p_i)
            params = params.with_(P_i=p_i, sources={**params.sources,
                                                     "P_i": params.name + " (initial)"})
    return params


@dataclass(frozen=True)
class PanelEntry:
    """One FSM of the panel: its costs on both levels."""

    name: str
    vector: tuple[float, ...]
    micro_cost: float
    micro_cost_prior: float
    sim_mean: float
    sim_interval: tuple[float, float]
    sim_std: float
    episodes: int


@dataclass(frozen=True)
class ValidationResult:
    """Microscopic predictions against pymunk on a panel of FSMs.

    ``spearman`` / ``mae`` compare the calibrated chain with pymunk, ``spearman_prior`` /
    ``mae_prior`` the chain with the paper's Table V values.  ``mae_noise_floor`` is the mean
    absolute error a perfect model would still show against means of ``episodes`` episodes:
    ``mean(sqrt(2 / pi) * std / sqrt(episodes))`` over the panel (the mean of ``|N(0, SE^2)|``).
    """

    entries: tuple[PanelEntry, ...]
    spearman: float
    mae: float
    spearman_prior: float
    mae_prior: float
    mae_noise_floor: float
    params_name: str
    continuous: str
    episodes: int
    seed: int
    wall_seconds: float
    message: str = ""
    explanation: Any = None  # calibrate.explain.ExplainResult of the same episodes, when asked

    def to_dict(self) -> dict[str, Any]:
        return {
            "panel": [{"name": e.name, "vector": list(e.vector), "micro_cost": e.micro_cost,
                       "micro_cost_table_v": e.micro_cost_prior, "sim_mean": e.sim_mean,
                       "sim_interval": list(e.sim_interval), "sim_std": e.sim_std,
                       "episodes": e.episodes} for e in self.entries],
            "spearman": self.spearman,
            "mae": self.mae,
            "table_v": {"spearman": self.spearman_prior, "mae": self.mae_prior},
            "mae_noise_floor": self.mae_noise_floor,
            "params": self.params_name,
            "continuous": self.continuous,
            "fsms": len(self.entries),
            "episodes": self.episodes,
            "seed": self.seed,
            "wall_seconds": self.wall_seconds,
            "message": self.message,
        }


def panel_vectors(n_random: int, rng: np.random.Generator | int | None = 0, *,
                  continuous: str = "matched") -> list[tuple[str, np.ndarray]]:
    """The manual FSM, the three single-behaviour ones and ``n_random`` distinct random ones.

    Random FSMs draw every discrete entry uniformly within the grammar's bounds; FSMs equal
    after :func:`pfsm.grammar.canonical` are drawn again.  ``continuous`` is a rule of
    :func:`calibrate.controllers.panel_vector` (``"matched"``: each behaviour with its defaults,
    conditions at the model's sensor range).  The manual FSM always keeps Fig. 2's continuous
    part.
    """
    def fill(d):
        return panel_vector(d, continuous)

    fill("[1 1 1 0 3 4 3 4]")  # refuses an unknown rule before anything runs
    rng = np.random.default_rng(rng)
    out = [("manual", MANUAL_VECTOR.copy())]
    for b, name in ((1, "BB only"), (2, "LF only"), (3, "SP only")):
        out.append((name, fill(f"[{b} {b} 1 0 3 4 3 4]")))
    seen = {tuple(canonical(v)) for _, v in out}
    lo, hi = discrete_bounds(DEFAULT_SHAPE)
    tries = 0
    while len(out) < 4 + n_random and tries < 100 * (n_random + 1):
        tries += 1
        v = fill(rng.integers(lo.astype(int), hi.astype(int) + 1).astype(float))
        key = tuple(canonical(v))
        if key in seen:
            continue
        seen.add(key)
        out.append((f"random {len(out) - 3}", v))
    return out


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation; NaN when either side is constant (it is undefined then)."""
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    return float(stats.spearmanr(a, b).statistic)


def _t_interval(costs: np.ndarray) -> tuple[float, float]:
    n = costs.size
    if n < 2:
        return (math.nan, math.nan)
    half = stats.t.ppf(0.975, n - 1) * costs.std(ddof=1) / math.sqrt(n)
    return (float(costs.mean() - half), float(costs.mean() + half))


def validate(params: MicroParams | str | Path, *, panel: int = 30, episodes: int = 20,
             seed: int = 0, workers: int = 1, scenario: Scenario,
             continuous: str = "matched", initial: bool = False, explain: bool = False,
             progress: Callable[[int, int], None] | None = None) -> ValidationResult:
    """Compare the microscopic model under ``params`` with pymunk on a panel of FSMs.

    Parameters
    ----------
    params : MicroParams or path of a calibration file (``pfsm calibrate -o P.json``).
    panel : int
        Random FSMs beside the manual and the three single-behaviour ones.
    episodes : int
        pymunk episodes per FSM.
    seed : int
        Seeds the panel and the episodes (FSM ``i`` uses child ``i`` of ``SeedSequence(seed)``).
    workers : int
        Local processes for the episodes.
    continuous : {"matched", "default"}
        Continuous part of the panel's FSMs (see :func:`panel_vectors`).
    initial : bool
        Lay the file's calibrated start distribution over the geometric ``P_i``
        (:func:`load_calibrated`); a file's ``initial`` block is read by the model's own loader
        already, so this only matters for a file without one.
    explain : bool
        Also put both levels side by side per FSM (:func:`calibrate.explain.explain`: time
        curves, time shares, the error decomposed), on the very episodes of the validation,
        kept in ``explanation``.
    """
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.sim.simulate import simulate

    start = time.perf_counter()
    if not isinstance(params, MicroParams):
        params = load_calibrated(params, scenario=scenario, initial=initial)
    prior = params_from_scenario(scenario)
    seed = resolve_seed(seed)
    vectors = panel_vectors(panel, np.random.default_rng(seed), continuous=continuous)
    entries = []
    if explain:
        return _validate_explained(params, prior, vectors, episodes, seed, workers, scenario,
                                   continuous, start, progress)
    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None
    try:
        for i, (name, v) in enumerate(vectors):
            fsm = decode(v)
            micro = expected_cost(build_chain(fsm, params)).expected_cost
            micro_prior = expected_cost(build_chain(fsm, prior)).expected_cost
            sim = simulate(fsm, episodes, child_seed(seed, i), scenario=scenario, executor=pool)
            costs = np.asarray(sim.costs)
            entries.append(PanelEntry(name, tuple(float(x) for x in v), micro, micro_prior,
                                      float(costs.mean()), _t_interval(costs), sim.std,
                                      episodes))
            if progress is not None:
                progress(i + 1, len(vectors))
    finally:
        if pool is not None:
            pool.shutdown()
    return _summarised(entries, params, continuous, episodes, seed, start)


def _summarised(entries: list[PanelEntry], params: MicroParams, continuous: str, episodes: int,
                seed: int, start: float, explanation: Any = None) -> ValidationResult:
    micro = np.array([e.micro_cost for e in entries])
    micro_p = np.array([e.micro_cost_prior for e in entries])
    sim_mean = np.array([e.sim_mean for e in entries])
    rho = _spearman(micro, sim_mean)
    rho_p = _spearman(micro_p, sim_mean)
    mae = float(np.mean(np.abs(micro - sim_mean)))
    mae_p = float(np.mean(np.abs(micro_p - sim_mean)))
    floor = float(np.mean([math.sqrt(2 / math.pi) * e.sim_std / math.sqrt(e.episodes)
                           for e in entries]))
    return ValidationResult(tuple(entries), rho, mae, rho_p, mae_p, floor, params.name, continuous,
                            episodes, seed,
                            time.perf_counter() - start,
                            f"{len(entries)} FSMs, {episodes} pymunk episodes each", explanation)


def _validate_explained(params: MicroParams, prior: MicroParams, vectors: list, episodes: int,
                        seed: int, workers: int, scenario: Scenario, continuous: str,
                        start: float, progress: Callable[[int, int], None] | None
                        ) -> ValidationResult:
    """:func:`validate` through :func:`calibrate.explain.explain`: the same seeds, so the same
    episodes and pymunk means, recorded once with their trajectories."""
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost

    from .explain import explain

    named = [(name, decode(v)) for name, v in vectors]
    seeds = [child_seed(seed, i) for i in range(len(named))]
    res = explain(params, named, episodes=episodes, seed=seeds, workers=workers,
                  scenario=scenario, progress=progress)
    entries = []
    for (name, fsm), v, ent in zip(named, vectors, res.entries):
        costs = np.asarray(ent.sim_costs)
        entries.append(PanelEntry(
            name, tuple(float(x) for x in v[1]),
            expected_cost(build_chain(fsm, params)).expected_cost,
            expected_cost(build_chain(fsm, prior)).expected_cost,
            float(costs.mean()), _t_interval(costs), float(costs.std(ddof=1)), episodes))
    return _summarised(entries, params, continuous, episodes, seed, start, res)


def rescore(result: ValidationResult, params: MicroParams | str | Path, *,
            scenario: Scenario, initial: bool = False) -> ValidationResult:
    """The same panel and pymunk means, with the microscopic costs under other ``params``.

    Compares parameter sets against one (expensive) pymunk panel; the Table V column and the
    noise floor are unchanged.
    """
    from dataclasses import replace

    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost

    if not isinstance(params, MicroParams):
        params = load_calibrated(params, scenario=scenario, initial=initial)
    entries = tuple(
        replace(e, micro_cost=expected_cost(build_chain(decode(np.asarray(e.vector)),
                                                        params)).expected_cost)
        for e in result.entries
    )
    micro = np.array([e.micro_cost for e in entries])
    sim_mean = np.array([e.sim_mean for e in entries])
    return replace(result, entries=entries, params_name=params.name,
                   spearman=_spearman(micro, sim_mean),
                   mae=float(np.mean(np.abs(micro - sim_mean))))


def save_scatter(result: ValidationResult, path: str | Path) -> Path:
    """Scatter plot: microscopic cost (x) against the pymunk mean with its interval (y)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = result.entries
    sim = np.array([x.sim_mean for x in e])
    lo = np.array([x.sim_interval[0] for x in e])
    hi = np.array([x.sim_interval[1] for x in e])
    micro = np.array([x.micro_cost for x in e])
    prior = np.array([x.micro_cost_prior for x in e])
    fig, ax = plt.subplots(figsize=(5.5, 5.0), dpi=120)
    yerr = np.vstack([sim - lo, hi - sim])
    ax.errorbar(micro, sim, yerr=yerr, fmt="o", color="tab:blue", ms=4, capsize=2,
                label=f"calibrated: Spearman {result.spearman:.2f}, MAE {result.mae:.3f}")
    ax.errorbar(prior, sim, yerr=yerr, fmt="o", mfc="none", color="tab:orange", ms=4, capsize=2,
                alpha=0.7, label=f"Table V: Spearman {result.spearman_prior:.2f}, "
                                 f"MAE {result.mae_prior:.3f}")
    top = float(np.nanmax(np.concatenate([sim, micro, prior, hi]))) * 1.05 + 0.01
    ax.plot([0, top], [0, top], color="grey", lw=0.8, ls="--")
    ax.set_xlim(0, top)
    ax.set_ylim(0, top)
    ax.set_xlabel("microscopic expected cost (exact)")
    ax.set_ylabel(f"pymunk mean cost ({result.episodes} episodes, 95 % interval)")
    ax.set_title(f"{len(e)} FSMs: microscopic vs submicroscopic")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p)
    plt.close(fig)
    return p
