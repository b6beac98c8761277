"""Logs in, calibrated parameters out: read, resample, classify, estimate."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.arena import Arena
from pfsm.errors import InvalidLog
from pfsm.params import MODELS, params_from_scenario
from pfsm.scenario import Scenario

from .classify import classify
from .estimate import estimate
from .logs import LogSet, read_logs
from .rates import fit_rates, without_pair_runs
from .resample import resample
from .result import CalibrationResult

__all__ = ["calibrate_logs", "calibrate_logset", "log_surfaces"]


def calibrate_logset(logset: LogSet, *, scenario: Scenario,
                     dt_s: float | None = None, rng: np.random.Generator | int | None = None,
                     replicates: int = 1000, max_gap_s: float = 1.0,
                     logs: tuple[str, ...] | None = None,
                     extra: Mapping[str, Any] | None = None,
                     first_black: bool = False, sensing: str = "rays", model: str = "rates",
                     allow_fallback: bool = False,
                     initial: Mapping[str, Any] | None = None,
                     lag: str = "centre") -> CalibrationResult:
    """Calibrate from already validated samples (see :func:`calibrate_logs`)."""
    start = time.perf_counter()
    if model not in MODELS:
        raise InvalidLog(f"model {model!r}; allowed: {', '.join(MODELS)}")
    dt = scenario.dt_micro_s if dt_s is None else float(dt_s)
    # Table IV's quantities describe each behaviour alone: the runs of a Braitenberg /
    # light-following pair give only the rate model's pair rates
    alone = without_pair_runs(logset.samples)
    grid = classify(resample(alone, dt, max_gap_s=max_gap_s), logset.arenas, scenario,
                    sensing=sensing)
    est = estimate(grid, dt, rng=rng, replicates=replicates, first_black=first_black)
    v_bb = est.speeds["BB"].value if "BB" in est.speeds else scenario.v_BB_m_s
    v_bb = v_bb if np.isfinite(v_bb) and v_bb > 0 else scenario.v_BB_m_s
    fallback = {"T_OS_NO_BB": scenario.T_OS_NO_BB_s, "T_OC_NO_LF": scenario.T_OC_NO_LF_s,
                "T_WF_GF_BB": 2 * scenario.white_zone_radius_m / v_bb,
                "T_BF_GF_BB": 2 * scenario.black_patch_radius_m / v_bb,
                "E_dist_LF": scenario.E_dist_LF_m}
    rate_fit = None
    if model == "rates":
        # the rate model moves between what the controller reads: floor by the ground sensors
        native = classify(logset.samples, logset.arenas, scenario, sensing=sensing,
                          floor="sensors")
        rate_fit = fit_rates(native, scenario=scenario, prior=params_from_scenario(scenario),
                             allow_fallback=allow_fallback, max_gap_s=max_gap_s, rng=rng,
                             name="rates", lag=lag)
    n_dropped = sum(logset.dropped.values())
    message = (f"dropped {n_dropped} bad row(s)" if n_dropped else "")
    return CalibrationResult(
        estimates=est, logs=logs if logs is not None else logset.sources,
        dropped=dict(logset.dropped), samples_read=len(logset.samples), dt_s=dt,
        seed=est.seed, wall_seconds=time.perf_counter() - start, message=message,
        extra=dict(extra or {}), fallback_delays=fallback,
        fallback_speeds={"BB": scenario.v_BB_m_s, "LF": scenario.v_LF_m_s},
        rate_fit=rate_fit, initial=initial)


def calibrate_logs(paths: str | Path | Iterable[str | Path], arena: Arena | str | Path | None = None,
                   *, policy: str = "stop", scenario: Scenario,
                   dt_s: float | None = None, rng: np.random.Generator | int | None = 0,
                   replicates: int = 1000, max_gap_s: float = 1.0,
                   first_black: bool = False, sensing: str = "rays", model: str = "rates",
                   allow_fallback: bool = False, lag: str = "centre") -> CalibrationResult:
    """Calibrate the microscopic model from logs in the schema of ``docs/cli.md``.

    Parameters
    ----------
    paths : path or iterable of paths
        CSV or Parquet logs, any number of runs each.
    arena : Arena, path or None
        One arena for all runs, or None to read each run's ``arena`` column.
    policy : {"stop", "drop"}
        Stop at the first bad row (default) or drop bad rows and count them.
    scenario : Scenario
        Robot radius and sensor range for the classification, and ``dt_micro_s``.
    dt_s : float, optional
        The microscopic step (default ``scenario.dt_micro_s``, 0.1 s).
    rng : numpy.random.Generator | int | None
        Seeds the bootstrap intervals (0 by default, so a calibration is reproducible).
    replicates : int
        Bootstrap replicates.
    max_gap_s : float
        Longest gap in a log that resampling interpolates across.
    first_black : bool
        Estimate ``GF-BF`` before the first black only (see :func:`calibrate.estimate.estimate`).
    sensing : {"rays", "distance"}
        How "in range" is read from a pose (:func:`calibrate.classify.classify`).
    model : {"rates", "paper"}
        Also calibrate the rate model (:mod:`calibrate.rates`, the default) or only Table IV's
        quantities.
    allow_fallback : bool
        Where the logs cannot support a rate-model estimate, take Table IV's (recorded under
        ``rate_model.fallbacks``) instead of refusing.
    lag : {"centre", "none"}
        Give the rate model "centre behind" copies of its states (the ground sensors have read
        black, the centre has not yet: :func:`calibrate.rates.centre_lag`), or not.

    Returns
    -------
    CalibrationResult
    """
    start = time.perf_counter()
    dt = scenario.dt_micro_s if dt_s is None else float(dt_s)
    logset = read_logs(paths, arena, policy=policy, min_duration_s=dt)
    result = calibrate_logset(logset, scenario=scenario, dt_s=dt, rng=rng,
                              replicates=replicates, max_gap_s=max_gap_s,
                              first_black=first_black, sensing=sensing, model=model,
                              allow_fallback=allow_fallback, lag=lag)
    changes: dict[str, Any] = {}
    if model == "rates":
        surf, note = log_surfaces(logset, result.rate_fit, scenario=scenario,
                                  seed=rng if isinstance(rng, int) else 0,
                                  allow_fallback=allow_fallback)
        if surf is not None or note:
            changes["surfaces"] = surf
            changes["message"] = "; ".join(m for m in (result.message, note) if m)
    changes["wall_seconds"] = time.perf_counter() - start
    return CalibrationResult(**{**result.__dict__, **changes})


def log_surfaces(logset: LogSet, rate_fit: Any, *, scenario: Scenario, seed: int = 0,
                 allow_fallback: bool = False) -> tuple[Any, str]:
    """Response surfaces from logs whose runs carry their parameters (``a_BB, d_BB, a_LF,
    p_range``): each distinct setting a design point, fitted as ``--from-sim``'s design.

    Returns ``(surfaces or None, note)``. Logs without the columns give ``(None, "")``; fewer
    than three settings are an :class:`InvalidLog` naming the count, or with
    ``allow_fallback`` no surfaces and a note saying so.
    """
    from .design import contexts_rule, log_points
    from .surfaces import fit_surfaces

    t0 = time.perf_counter()
    contexts = contexts_rule(rate_fit)
    points = log_points(logset, scenario=scenario, contexts=contexts, seed=seed)
    if not points:
        return None, ""
    if len(points) < 3:
        text = (f"the logs' parameter columns give {len(points)} distinct setting(s); the "
                "response surfaces need at least 3")
        if not allow_fallback:
            raise InvalidLog(text + " (or --fallback: calibrate without surfaces)")
        return None, text + ": calibrated without surfaces (fallback)"
    design = {"method": "logs", "points": [list(p.x.values()) for p in points],
              "inputs": list(points[0].x), "episodes": min(p.episodes for p in points),
              "runs": [p.episodes for p in points], "seed": int(seed), "contexts": contexts,
              "sensing_m": [p.sensing_m for p in points],
              "simulation_seconds": 0.0, "wall_seconds": time.perf_counter() - t0}
    return fit_surfaces(points, scenario=scenario, design=design), ""
