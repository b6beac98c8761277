"""The space-filling design of the response surfaces: simulate the calibration controllers at
many settings of the behaviours' parameters and count what the calibration needs at each.

A design point ``x = (a_BB, d_BB, a_LF, p_range)`` (:data:`pfsm.surfaces.INPUTS`) gives the
controllers of ``--from-sim`` (:data:`calibrate.fromsim.CONTROLLERS`) those parameters:
Braitenberg ``(a_BB, d_BB)``, light following ``a_LF``, and every in-range condition the
threshold ``p_range``; the manual FSM keeps its black-seen threshold.  The points come from a
scrambled Sobol' sequence or an optimised Latin hypercube (:mod:`scipy.stats.qmc`), seeded.

At each point the episodes are logged and classified as ``pfsm calibrate`` classifies them,
with "in range" read at ``p_range``'s infrared distance, and :func:`point_statistics` keeps
what the surfaces are fitted on (:class:`PointStats`): the rate model's moves and exposures per
behaviour, context and joint state (the file's structure: contexts, no phase law), eq. 1's step
cost per cell, the mean speeds, and Table IV's estimates with their counts.  Each point is
written to ``point-<j>.json`` in the design folder, so a killed calibration resumes where it
stopped; the numbers of a point depend on its seed only (``child_seed(seed, 41, j)``), not on
the workers or the executor.
"""

from __future__ import annotations

__all__ = [
    "DESIGN_METHODS",
    "DESIGN_POINTS",
    "DESIGN_EPISODES",
    "contexts_rule",
    "corner_points",
    "log_points",
    "PointStats",
    "design_points",
    "point_controllers",
    "point_statistics",
    "run_design",
]

import json
import math
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidLog
from pfsm.files import atomic_write_text
from pfsm.grammar import MANUAL_VECTOR
from pfsm.guards import threshold_distance
from pfsm.scenario import Scenario
from pfsm.seeding import child_seed
from pfsm.surfaces import DEFAULT_INPUTS, INPUTS, SurfaceInput

#: The default design of ``--from-sim``'s response surfaces: points, episodes per controller.
DESIGN_POINTS = 12
DESIGN_EPISODES = 8

DESIGN_METHODS = ("lhs", "sobol")
_POINT_STREAM = 41  # child_seed(seed, 41, j): the episodes of design point j


def corner_points(inputs: Sequence[SurfaceInput] = INPUTS) -> np.ndarray:
    """Corners of the inputs' box: all ``2^k`` for ``k <= 2`` inputs, else the half fraction
    ``2^(k-1)`` whose last coordinate is the product of the others (in -1/+1 coding).

    The half fraction is balanced (each input at each bound in half the corners) and, for
    ``k >= 3``, no two inputs' levels are confounded with each other; rows in the order of
    ``inputs``, shape ``(n, k)``.
    """
    import itertools

    k = len(inputs)
    if k <= 2:
        signs = np.array(list(itertools.product((-1, 1), repeat=k)), dtype=float)
    else:
        head = np.array(list(itertools.product((-1, 1), repeat=k - 1)), dtype=float)
        signs = np.column_stack([head, head.prod(axis=1)])
    return _in_box((signs + 1) / 2, inputs)


def _in_box(u: np.ndarray, inputs: Sequence[SurfaceInput]) -> np.ndarray:
    """Unit-cube rows ``u`` mapped onto the inputs' design ranges."""
    lo = np.array([i.low for i in inputs])
    hi = np.array([i.high for i in inputs])
    return lo + u * (hi - lo)


def design_points(n: int, *, method: str = "lhs", seed: int = 0,
                  inputs: Sequence[SurfaceInput] = INPUTS) -> np.ndarray:
    """``(n, k)`` design points in the inputs' ranges (rows in the order of ``inputs``).

    ``lhs``: a Latin hypercube optimised for centred discrepancy; ``sobol``: a scrambled Sobol'
    sequence (best for ``n`` a power of two).  Both are seeded by ``seed``.
    """
    from scipy.stats import qmc

    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise InvalidLog(f"design points = {n!r}; allowed: an integer >= 2")
    if method not in DESIGN_METHODS:
        raise InvalidLog(f"design method {method!r}; allowed: {', '.join(DESIGN_METHODS)}")
    k = len(inputs)
    rng = np.random.default_rng(child_seed(seed, _POINT_STREAM, 10**6))
    if method == "sobol":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # balance is only exact for 2^m
            u = qmc.Sobol(k, scramble=True, seed=rng).random(n)
    else:
        u = qmc.LatinHypercube(k, optimization="random-cd", seed=rng).random(n)
    return _in_box(u, inputs)


def point_controllers(x: Mapping[str, float], pair: bool = False) -> dict[str, str]:
    """The calibration controllers at design point ``x``, as full vectors (text); with
    ``pair``, the Braitenberg / light-following pair's too."""
    a_bb, d_bb, a_lf, p = x["a_BB"], x["d_BB"], x["a_LF"], x["p_range"]
    manual = list(MANUAL_VECTOR)
    manual[8:12] = [a_bb, d_bb, a_lf, 0.0]
    manual[12], manual[14], manual[15] = p, p, p  # in range; black seen keeps its 0.35

    def v(d: str, ab: Sequence[float], ac: Sequence[float]) -> str:
        return f"[{d} {' '.join(f'{t:.6g}' for t in (*ab, *ac))}]"

    out = {
        "BB": v("1 1 1 0 3 4 3 4", (a_bb, d_bb, a_bb, d_bb), (p, p, p, p)),
        "LF": v("2 2 1 0 3 4 3 4", (a_lf, 0, a_lf, 0), (p, p, p, p)),
        "SP": v("3 3 1 0 3 4 3 4", (0.5, 0, 0.5, 0), (p, p, p, p)),
        "LF->BB": v("2 1 1 0 3 0 4 0", (a_lf, 0, a_bb, d_bb), (p, 0.25, p, 0.25)),
        "manual": "[" + " ".join(f"{t:.6g}" for t in manual) + "]",
    }
    if pair:
        out["pair"] = v("1 2 1 0 0 0 0 0", (a_bb, d_bb, a_lf, 0), (p, p, p, p))
    return out


@dataclass(frozen=True)
class PointStats:
    """What the surfaces are fitted on, at one design point.

    Attributes
    ----------
    index : int
    x : dict
        The point's inputs.
    sensing_m : float
        The distance "in range" was read at (``p_range``'s).
    exposure : ndarray, shape (3, E, 15)
        Seconds under behaviour ``b`` in context ``e`` and joint state ``s``.
    moves : ndarray, shape (3, E, 15, 15)
    pair_exposure, pair_moves : ndarray, shape (15,) and (15, 15), or None
        The same for the runs of the Braitenberg / light-following pair (one context); None
        for a point simulated without it.
    cost_sum, cost_steps : ndarray, shape (3, 3, 5, 2)
        Eq. 1's step cost summed, and the steps counted, per ``(b, f, c, m)`` cell.
    table_iv : dict
        ``{"speeds.BB": [value, samples], "delays.X": [...], "probabilities.B.X-Y": [...]}``.
    speeds : dict
        ``{behavior: [m/s, steps]}``.
    episodes : int
    seed : int
    wall_seconds : float
    """

    index: int
    x: dict
    sensing_m: float
    exposure: np.ndarray = field(repr=False)
    moves: np.ndarray = field(repr=False)
    cost_sum: np.ndarray = field(repr=False)
    cost_steps: np.ndarray = field(repr=False)
    table_iv: dict = field(default_factory=dict, repr=False)
    speeds: dict = field(default_factory=dict)
    episodes: int = 0
    seed: int = 0
    wall_seconds: float = 0.0
    pair_exposure: np.ndarray | None = field(default=None, repr=False)
    pair_moves: np.ndarray | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        out = {"index": self.index, "x": self.x, "sensing_m": self.sensing_m,
               "exposure": self.exposure.tolist(), "moves": self.moves.tolist(),
               "cost_sum": self.cost_sum.tolist(), "cost_steps": self.cost_steps.tolist(),
               "table_iv": self.table_iv, "speeds": self.speeds, "episodes": self.episodes,
               "seed": self.seed, "wall_seconds": self.wall_seconds}
        if self.pair_exposure is not None:
            out["pair_exposure"] = self.pair_exposure.tolist()
            out["pair_moves"] = self.pair_moves.tolist()
        return out

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> PointStats:
        pair = d.get("pair_exposure")
        return cls(int(d["index"]), dict(d["x"]), float(d["sensing_m"]),
                   np.asarray(d["exposure"], dtype=float), np.asarray(d["moves"], dtype=float),
                   np.asarray(d["cost_sum"], dtype=float),
                   np.asarray(d["cost_steps"], dtype=float), dict(d["table_iv"]),
                   dict(d["speeds"]), int(d["episodes"]), int(d["seed"]),
                   float(d["wall_seconds"]),
                   None if pair is None else np.asarray(pair, dtype=float),
                   None if pair is None else np.asarray(d["pair_moves"], dtype=float))


def point_statistics(logset: Any, x: Mapping[str, float], *, scenario: Scenario,
                     contexts: str, index: int = 0, seed: int = 0, episodes: int = 0,
                     table_iv: bool = True, max_gap_s: float = 1.0) -> PointStats:
    """Classify one point's logs at its sensing distance and count what the surfaces need."""
    from pfsm.params import params_from_scenario

    from .classify import classify
    from .estimate import estimate
    from .rates import fit_rates, without_pair_runs
    from .resample import resample
    from .result import CalibrationResult

    t0 = time.perf_counter()
    sensing = threshold_distance(float(x["p_range"]))
    native = classify(logset.samples, logset.arenas, scenario, sensing="rays", floor="sensors",
                      sensing_m=sensing)
    fit = fit_rates(native, scenario=scenario, prior=params_from_scenario(scenario),
                    contexts=contexts, phases="none", lag="none", allow_fallback=True,
                    max_gap_s=max_gap_s, rng=seed)
    steps = fit.cell_steps
    mean = np.where(np.isfinite(fit.step_cost), fit.step_cost, 0.0)
    cost_sum = mean * np.where(np.isfinite(fit.step_cost), steps, 0.0)
    cost_steps = np.where(np.isfinite(fit.step_cost), steps, 0.0)
    tiv: dict[str, list[float]] = {}
    speeds: dict[str, list[float]] = {}
    if table_iv:
        dt = scenario.dt_micro_s
        grid = classify(resample(without_pair_runs(logset.samples), dt, max_gap_s=max_gap_s),
                        logset.arenas, scenario, sensing="rays", sensing_m=sensing)
        est = estimate(grid, dt, rng=seed, replicates=10)
        res = CalibrationResult(estimates=est, logs=("design",), dropped={},
                                samples_read=len(logset.samples), dt_s=dt, seed=seed,
                                wall_seconds=0.0).to_dict()
        for b, v in res["speeds"].items():
            n = res["samples"]["speeds"][b]["samples"]
            speeds[b] = [float(v), float(n)]
            tiv[f"speeds.{b}"] = [float(v), float(n)]
        for k, v in res["delays"].items():
            if v is not None and res["sources"]["delays"].get(k, "").startswith("calibrated"):
                s = res["samples"]["delays"][k]
                tiv[f"delays.{k}"] = [float(v), float(s["events"])]
        for b, table in res["probabilities"].items():
            for k, v in table.items():
                s = res["samples"]["probabilities"][b][k]
                tiv[f"probabilities.{b}.{k}"] = [float(v), float(s["samples"])]
    pc = fit.pair_counts
    return PointStats(index, {k: float(v) for k, v in x.items()}, sensing,
                      fit.counts.exposure, fit.counts.moves, cost_sum, cost_steps, tiv, speeds,
                      episodes, seed, time.perf_counter() - t0,
                      None if pc is None else pc.exposure[0, 0],
                      None if pc is None else pc.moves[0, 0])


def _fingerprint(x: Mapping[str, float], episodes: int, seed: int, contexts: str,
                 scenario: Scenario, pair: bool = False) -> str:
    from pfsm.jsonable import to_jsonable

    settings = {"x": dict(x), "episodes": episodes, "seed": seed, "contexts": contexts,
                "scenario": scenario.base()}
    if pair:  # a point simulated without the pair has none of its counts
        settings["pair"] = True
    text = json.dumps(to_jsonable(settings), sort_keys=True)
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()[:20]


def run_design(points: np.ndarray, *, episodes: int, seed: int, scenario: Scenario,
               contexts: str, folder: str | Path | None = None, workers: int = 1,
               executor: Any = None, inputs: Sequence[SurfaceInput] = INPUTS,
               table_iv: bool = True, pair: bool = False,
               progress: Callable[[int, int], None] | None = None) -> list[PointStats]:
    """Simulate and count every design point (resuming from ``folder``'s finished points).

    Parameters
    ----------
    points : ndarray, shape (n, k)
        From :func:`design_points`.
    episodes : int
        Episodes per controller and point (stop alone a fifth).
    seed : int
        Point ``j``'s episodes are seeded by ``child_seed(seed, 41, j)``.
    contexts : str
        The rate model's context rule (the anchor file's), so counts match its structure.
    folder : path, optional
        Where ``point-<j>.json`` (and nothing else) is kept; a point already there with the same
        settings is read instead of simulated.  None: nothing is kept.
    workers, executor :
        Local processes, or an executor with ``map`` (a Dask client's), for the episodes.
    pair : bool
        Simulate the Braitenberg / light-following pair at every point too.
    progress : callable, optional
        ``progress(done_episodes, total_episodes)``.
    """
    from .logs import read_logs
    from .simlog import episodes_per_controller, simulated_log

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise InvalidLog(f"design episodes = {episodes!r}; allowed: an integer >= 1")
    names = [i.name for i in inputs]
    per_point = sum(episodes_per_controller(
        episodes, point_controllers(DEFAULT_INPUTS, pair)).values())
    total = per_point * len(points)
    keep = Path(folder) if folder is not None else None
    if keep is not None:
        keep.mkdir(parents=True, exist_ok=True)
    out: list[PointStats] = []
    done = 0
    for j, row in enumerate(np.asarray(points, dtype=float)):
        x = dict(zip(names, (float(v) for v in row)))
        seed_j = child_seed(seed, _POINT_STREAM, j)
        fp = _fingerprint(x, episodes, seed_j, contexts, scenario, pair)
        cached = None if keep is None else keep / f"point-{j}.json"
        if cached is not None and cached.exists():
            try:
                d = json.loads(cached.read_text())
                if d.get("fingerprint") == fp:
                    out.append(PointStats.from_dict(d["stats"]))
                    done += per_point
                    if progress is not None:
                        progress(done, total)
                    continue
            except (ValueError, KeyError, TypeError):
                pass  # a damaged point is simulated again
        t0 = time.perf_counter()
        base = done

        def tick(k: int, n: int, base: int = base) -> None:
            if progress is not None:
                progress(base + k, total)

        with tempfile.TemporaryDirectory(prefix="pfsm-design-") as tmp:
            log, _ = simulated_log(tmp, episodes=episodes, seed=seed_j, scenario=scenario,
                                   workers=workers, executor=executor,
                                   controllers=point_controllers(x, pair), progress=tick)
            logset = read_logs(log, None, min_duration_s=scenario.dt_micro_s)
            stats = point_statistics(logset, x, scenario=scenario, contexts=contexts, index=j,
                                     seed=seed_j, episodes=episodes, table_iv=table_iv)
        stats = PointStats(**{**stats.__dict__, "wall_seconds": time.perf_counter() - t0})
        done += per_point
        if cached is not None:
            atomic_write_text(cached, json.dumps({"fingerprint": fp, "stats": stats.to_dict()})
                              + "\n", what="design point")
        out.append(stats)
    if not math.isfinite(sum(p.wall_seconds for p in out)):
        raise InvalidLog("a design point's statistics are not finite")
    return out


def contexts_rule(rate_model: Any) -> str:
    """The context rule (``origin`` or ``none``) of a rate model (a :class:`RateFit`, a
    :class:`pfsm.ratemodel.RateModel` or its file block), ``origin`` without one."""
    if rate_model is None:
        return "origin"
    model = getattr(rate_model, "model", rate_model)
    contexts = getattr(getattr(model, "space", None), "contexts", None)
    if contexts is None and isinstance(rate_model, Mapping):
        contexts = rate_model.get("contexts")
    return "origin" if contexts is not None and len(contexts) > 1 else "none"


def log_points(logset: Any, *, scenario: Scenario, contexts: str, seed: int = 0,
               inputs: Sequence[SurfaceInput] = INPUTS, table_iv: bool = True
               ) -> list[PointStats]:
    """Design points from logs that carry the parameter columns: one point per distinct
    setting, its runs counted as :func:`run_design` counts a simulated point's.

    Returns ``[]`` for logs without the columns. A setting outside an input's design range is
    an :class:`InvalidLog` naming the parameter and the range.
    """
    from .logs import PARAMETER_COLUMNS, LogSet

    samples = logset.samples
    if not set(PARAMETER_COLUMNS) <= set(samples.columns):
        return []
    names = [i.name for i in inputs]
    out = []
    for j, (values, part) in enumerate(samples.groupby(names, sort=True)):
        x = dict(zip(names, (float(v) for v in values)))
        for inp in inputs:
            if not inp.low <= x[inp.name] <= inp.high:
                raise InvalidLog(f"a logged run has {inp.name} = {x[inp.name]:g}, outside the "
                                 f"surfaces' design range [{inp.low:g}, {inp.high:g}]")
        part = part.reset_index(drop=True)
        keys = set(part["arena_key"])
        sub = LogSet(samples=part, arenas={k: a for k, a in logset.arenas.items() if k in keys},
                     sources=logset.sources)
        runs = int(part["run"].nunique())
        out.append(point_statistics(sub, x, scenario=scenario, contexts=contexts, index=j,
                                    seed=child_seed(seed, _POINT_STREAM, j), episodes=runs,
                                    table_iv=table_iv))
    return out
