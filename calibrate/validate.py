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
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from pfsm.errors import InvalidParams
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
from pfsm.statcheck import mean_interval

from .controllers import panel_vector

__all__ = ["PanelEntry", "ValidationResult", "load_calibrated", "noise_limits", "panel_vectors",
           "validate", "rescore", "save_scatter"]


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

    ``spearman`` / ``mae`` / ``max_error`` / ``bias`` (mean of micro minus pymunk) compare the
    calibrated chain with pymunk, the ``*_prior`` ones the chain with the paper's Table V values.
    The noise columns are what a perfect model would still show against means of ``episodes``
    episodes: ``mae_noise_floor`` is ``mean(sqrt(2 / pi) * SE)`` over the panel (the mean of
    ``|N(0, SE^2)|``); ``max_error_noise_floor`` and ``spearman_noise_ceiling`` are medians over
    resampled panels that add ``N(0, SE^2)`` to the pymunk means (taking them for the truth, so
    the ceiling is a little optimistic).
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
    max_error: float = math.nan
    bias: float = math.nan
    max_error_prior: float = math.nan
    bias_prior: float = math.nan
    max_error_noise_floor: float = math.nan
    spearman_noise_ceiling: float = math.nan

    def to_dict(self) -> dict[str, Any]:
        return {
            "panel": [{"name": e.name, "vector": list(e.vector), "micro_cost": e.micro_cost,
                       "micro_cost_table_v": e.micro_cost_prior, "sim_mean": e.sim_mean,
                       "sim_interval": list(e.sim_interval), "sim_std": e.sim_std,
                       "episodes": e.episodes} for e in self.entries],
            "spearman": self.spearman,
            "mae": self.mae,
            "max_error": self.max_error,
            "bias": self.bias,
            "table_v": {"spearman": self.spearman_prior, "mae": self.mae_prior,
                        "max_error": self.max_error_prior, "bias": self.bias_prior},
            "mae_noise_floor": self.mae_noise_floor,
            "max_error_noise_floor": self.max_error_noise_floor,
            "spearman_noise_ceiling": self.spearman_noise_ceiling,
            "params": self.params_name,
            "continuous": self.continuous,
            "fsms": len(self.entries),
            "episodes": self.episodes,
            "seed": self.seed,
            "wall_seconds": self.wall_seconds,
            "message": self.message,
        }


def panel_vectors(n_random: int, rng: np.random.Generator | int | None = 0, *,
                  continuous: str = "matched",
                  key: Callable[[np.ndarray], Any] | None = None,
                  exclude: Iterable[Any] = ()) -> list[tuple[str, np.ndarray]]:
    """The manual FSM, the three single-behaviour ones and ``n_random`` distinct random ones.

    Random FSMs draw every discrete entry uniformly within the grammar's bounds; FSMs equal
    after :func:`pfsm.grammar.canonical` are drawn again.  ``continuous`` is a rule of
    :func:`calibrate.controllers.panel_vector` (``"matched"``: each behaviour with its defaults,
    conditions at the model's sensor range).  The manual FSM always keeps Fig. 2's continuous
    part.  With ``key`` FSMs are distinct by ``key(vector)`` instead, and an FSM whose key is in
    ``exclude`` (the named ones included) is left out.
    """
    def fill(d):
        return panel_vector(d, continuous)

    fill("[1 1 1 0 3 4 3 4]")  # refuses an unknown rule before anything runs
    key = key or (lambda v: tuple(canonical(v)))
    seen = set(exclude)
    rng = np.random.default_rng(rng)
    out = []
    named = [("manual", MANUAL_VECTOR.copy())] + [
        (name, fill(f"[{b} {b} 1 0 3 4 3 4]"))
        for b, name in ((1, "BB only"), (2, "LF only"), (3, "SP only"))]
    for name, v in named:
        k = key(v)
        if k not in seen:
            seen.add(k)
            out.append((name, v))
    lo, hi = discrete_bounds(DEFAULT_SHAPE)
    tries, drawn = 0, 0
    while drawn < n_random and tries < 100 * (n_random + 1):
        tries += 1
        v = fill(rng.integers(lo.astype(int), hi.astype(int) + 1).astype(float))
        k = key(v)
        if k in seen:
            continue
        seen.add(k)
        drawn += 1
        out.append((f"random {drawn}", v))
    return out


def _spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation; NaN when either side is constant (it is undefined then)."""
    if np.ptp(a) == 0 or np.ptp(b) == 0:
        return math.nan
    return float(stats.spearmanr(a, b).statistic)




def validate(params: MicroParams | str | Path, *, panel: int = 30, episodes: int = 20,
             seed: int = 0, workers: int = 1, scenario: Scenario,
             continuous: str = "matched", initial: bool = False, explain: bool = False,
             vectors: Sequence[tuple[str, Any]] | None = None,
             held_out: Iterable[Any] = (),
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
    vectors : sequence of (name, vector), optional
        Also score these FSMs (full or discrete vectors, completed by ``continuous``), after the
        drawn ones; one already on the panel is not scored twice.
    held_out : iterable of vectors
        FSMs to leave out, the calibration's own controllers for instance, so the figures are
        on FSMs the calibration has not seen.  FSMs are then told apart by their chains (the
        same exact cost under ``params`` and under Table V, to 12 digits: a random structure
        that never leaves its Braitenberg state *is* Braitenberg alone): the drawn panel holds
        ``panel`` random FSMs whose chains differ from each other and from every held-out one,
        the manual and single-behaviour FSMs stay only when they are not held out, and
        ``vectors`` lose those that behave as a held-out or panel FSM.
    """
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.sim.simulate import simulate

    start = time.perf_counter()
    if not isinstance(params, MicroParams):
        params = load_calibrated(params, scenario=scenario, initial=initial)
    prior = params_from_scenario(scenario)
    seed = resolve_seed(seed)
    held_out = list(held_out)
    if held_out:
        seen = {_chain_key(decode(panel_vector(v)), params, prior) for v in held_out}

        def key(v):
            return _chain_key(decode(v), params, prior)
    else:
        seen, key = set(), (lambda v: tuple(canonical(v)))
    drawn = panel_vectors(panel, np.random.default_rng(seed), continuous=continuous,
                          key=key, exclude=seen)
    seen |= {key(v) for _, v in drawn}
    given = []
    for name, v in vectors or ():
        v = panel_vector(v, continuous)
        k = key(v)
        if k not in seen:
            seen.add(k)
            given.append((name, v))
    vectors = drawn + given
    if not vectors:
        raise InvalidParams("no FSM left to validate: every one behaves as a held-out FSM")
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
                                      float(costs.mean()), mean_interval(costs), sim.std,
                                      episodes))
            if progress is not None:
                progress(i + 1, len(vectors))
    finally:
        if pool is not None:
            pool.shutdown()
    return _summarised(entries, params, continuous, episodes, seed, start)


def _chain_key(fsm: Any, params: MicroParams, prior: MicroParams) -> tuple[float, float]:
    """Exact costs under two parameter sets: equal keys mean the same chain (two different chains
    agreeing to 12 digits under both is not a coincidence a panel meets)."""
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost

    return tuple(round(expected_cost(build_chain(fsm, p)).expected_cost, 12)
                 for p in (params, prior))


def _errors(micro: np.ndarray, sim_mean: np.ndarray) -> tuple[float, float, float, float]:
    """Spearman, mean absolute, largest absolute and mean signed error (micro minus pymunk)."""
    d = micro - sim_mean
    return (_spearman(micro, sim_mean), float(np.mean(np.abs(d))), float(np.max(np.abs(d))),
            float(np.mean(d)))


def noise_limits(sim_mean: np.ndarray, se: np.ndarray, seed: int, draws: int = 2000
           ) -> tuple[float, float]:
    """Median largest error and median Spearman of a perfect model over resampled panels."""
    rng = np.random.default_rng([seed, 0x5EED])
    noisy = sim_mean + rng.standard_normal((draws, sim_mean.size)) * se
    largest = np.median(np.max(np.abs(noisy - sim_mean), axis=1))
    if np.ptp(sim_mean) == 0 or sim_mean.size < 3:
        return float(largest), math.nan
    ranks = stats.rankdata(noisy, axis=1)
    truth = stats.rankdata(sim_mean)
    rho = [np.corrcoef(r, truth)[0, 1] for r in ranks]
    return float(largest), float(np.median(rho))


def _summarised(entries: list[PanelEntry], params: MicroParams, continuous: str, episodes: int,
                seed: int, start: float, explanation: Any = None) -> ValidationResult:
    micro = np.array([e.micro_cost for e in entries])
    micro_p = np.array([e.micro_cost_prior for e in entries])
    sim_mean = np.array([e.sim_mean for e in entries])
    rho, mae, largest, bias = _errors(micro, sim_mean)
    rho_p, mae_p, largest_p, bias_p = _errors(micro_p, sim_mean)
    se = np.array([e.sim_std / math.sqrt(e.episodes) for e in entries])
    floor = float(np.mean(math.sqrt(2 / math.pi) * se))
    max_floor, ceiling = noise_limits(sim_mean, se, seed)
    return ValidationResult(tuple(entries), rho, mae, rho_p, mae_p, floor, params.name, continuous,
                            episodes, seed,
                            time.perf_counter() - start,
                            f"{len(entries)} FSMs, {episodes} pymunk episodes each", explanation,
                            largest, bias, largest_p, bias_p, max_floor, ceiling)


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
            float(costs.mean()), mean_interval(costs), float(costs.std(ddof=1)), episodes))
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
    rho, mae, largest, bias = _errors(micro, sim_mean)
    return replace(result, entries=entries, params_name=params.name, spearman=rho, mae=mae,
                   max_error=largest, bias=bias)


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
