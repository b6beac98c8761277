"""The calibration result and its parameter file (:mod:`pfsm.paramfile`, ``docs/cli.md``).

The file holds ``speeds``, ``delays``, ``probabilities`` (``{behavior: {"GF-BF": p, ...}}`` per
step of ``dt_s``), ``intervals`` and ``samples`` (one entry for every speed, delay and
probability), ``dt_s`` and ``sources`` (for every number: ``calibrated:<logs>``).  Extra keys
(``rates``, ``sigma_oa``, ``clearance``, ``dwell``, ``dwell_km``, ``probabilities_by_floor``,
``unmodelled``, ``dropped``, ``estimators``) extend the contract without renaming it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pfsm import paramfile as pf

from .estimate import Estimate, Estimates

__all__ = ["CalibrationResult", "write_params", "format_result", "surfaces_lines"]


def _finite(x: float) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x)


def _num(x: float) -> float | None:
    return float(x) if _finite(x) else None


def _interval(est: Estimate) -> list[float | None]:
    return [_num(est.interval[0]), _num(est.interval[1])]


def _samples(est: Estimate) -> dict[str, Any]:
    return {"samples": est.samples, "runs": est.runs, "events": est.events}


@dataclass(frozen=True)
class CalibrationResult:
    """Calibrated microscopic parameters, how they were obtained and from which logs.

    Attributes
    ----------
    estimates : Estimates
        Every estimate with its interval and counts.
    logs : tuple[str, ...]
        The log files the estimates come from (or a description of generated ones).
    dropped : Mapping[str, int]
        Rows dropped per reason while reading (empty when none or under ``policy="stop"``).
    samples_read : int
        Log rows kept after validation.
    dt_s : float
        The microscopic step the probabilities are for.
    seed : int | None
        Seed of the bootstrap (and of the simulation for ``--from-sim``).
    wall_seconds : float
    message : str
    extra : Mapping[str, Any]
        Provenance of generated logs (``--from-sim``: controllers, episodes, seed).
    rate_fit : calibrate.rates.RateFit or None
        The calibrated rate model (:mod:`calibrate.rates`), written as ``rate_model``.
    initial : Mapping or None
        A start distribution to write instead of the runs' own first samples (``--from-sim``:
        the simulator's start rule sampled many times).
    surfaces : pfsm.surfaces.ResponseSurfaces or None
        The model as a function of the behaviours' parameters (:mod:`calibrate.surfaces`),
        written as ``surfaces``.
    """

    estimates: Estimates
    logs: tuple[str, ...]
    dropped: Mapping[str, int]
    samples_read: int
    dt_s: float
    seed: int | None
    wall_seconds: float
    message: str = ""
    extra: Mapping[str, Any] = field(default_factory=dict)
    fallback_delays: Mapping[str, float] = field(default_factory=dict)
    fallback_speeds: Mapping[str, float] = field(default_factory=dict)
    min_floor_steps: int = 200
    rate_fit: Any = None  # calibrate.rates.RateFit, when the rate model was calibrated
    initial: Mapping[str, Any] | None = None  # a start distribution better than the runs' own
    surfaces: Any = None  # pfsm.surfaces.ResponseSurfaces, from a space-filling design

    @property
    def source_tag(self) -> str:
        """``calibrated:<log>[,<log>...]``: the source recorded for every calibrated number."""
        return "calibrated:" + ",".join(self.logs)

    def to_dict(self) -> dict[str, Any]:
        """The parameter file's object (JSON-able), in the vocabulary of :mod:`pfsm.paramfile`."""
        e = self.estimates
        tag = self.source_tag
        missing: list[str] = []
        speeds, delays, probabilities = {}, {}, {}
        iv: dict[str, Any] = {"speeds": {}, "delays": {}, "probabilities": {}}
        sm: dict[str, Any] = {"speeds": {}, "delays": {}, "probabilities": {}}
        src: dict[str, Any] = {"logs": list(self.logs), "speeds": {}, "delays": {},
                               "probabilities": {}}
        for b, est in e.speeds.items():
            if not _finite(est.value):
                missing.append(f"speeds.{b}")
                continue
            speeds[b] = est.value
            iv["speeds"][b] = _interval(est)
            sm["speeds"][b] = _samples(est)
            src["speeds"][b] = tag
        for k, est in e.delays.items():
            # No completed sojourn: the maximum likelihood is "never ends" (null, which the
            # model's loader reads as an infinite delay); the interval says how sure that is.
            delays[k] = est.value if _finite(est.value) else None
            iv["delays"][k] = _interval(est)
            sm["delays"][k] = _samples(est)
            src["delays"][k] = tag
            if not _finite(est.value):
                missing.append(f"delays.{k} (no completed sojourn in {est.samples} steps)")
        for k, value in self.fallback_delays.items():
            if k not in delays:  # not observable in these logs: the scenario's figure
                delays[k] = value
                iv["delays"][k] = [None, None]
                sm["delays"][k] = {"samples": 0, "runs": 0, "events": 0}
                src["delays"][k] = "paper"
                missing.append(f"delays.{k} (not in the logs; the scenario's value is written)")
        for b, probs in e.probabilities.items():
            probabilities[b], iv["probabilities"][b] = {}, {}
            sm["probabilities"][b], src["probabilities"][b] = {}, {}

            def put(key: str, est: Estimate, b: str = b) -> None:
                probabilities[b][key] = est.value
                iv["probabilities"][b][key] = _interval(est)
                sm["probabilities"][b][key] = _samples(est)
                src["probabilities"][b][key] = tag

            for lab, est in probs.items():
                put(lab, est)
            # Collision probabilities per floor (key "X-Y@F", read by the model on that floor)
            # wherever the state was at risk long enough on that floor.
            for floor, table in e.probabilities_by_floor.get(b, {}).items():
                for lab, est in table.items():
                    if est.samples >= self.min_floor_steps:
                        put(f"{lab}@{floor}", est)
        for name, value in self.fallback_speeds.items():
            if name not in speeds:  # the model needs both speeds: the scenario's figure
                speeds[name] = value
                iv["speeds"][name] = [None, None]
                sm["speeds"][name] = {"samples": 0, "runs": 0, "events": None}
                src["speeds"][name] = "paper"
                missing.append(f"speeds.{name} (behaviour not in the logs; the scenario's value "
                               "is written)")

        def nested(d: Mapping[str, Any]) -> Any:
            if isinstance(d, Estimate):
                return {"value": _num(d.value), "interval": _interval(d), **_samples(d)}
            return {k: nested(v) for k, v in d.items()}

        clearance = {b: {k: {"value": _num(1.0 - v.value),
                             "interval": [_num(1.0 - v.interval[1]), _num(1.0 - v.interval[0])],
                             **_samples(v)} for k, v in d.items()}
                     for b, d in e.sigma_oa.items()}
        estimators = {
            "speeds": "distance / time outside collision states; percentile bootstrap over runs "
                      "(blocks of runs when fewer than 5 runs)",
            "delays": "exponential MLE under right censoring: time (distance for E_dist_LF) at "
                      "risk / completed sojourns; exact chi-square interval",
            "probabilities": "binomial MLE over steps at risk at dt_s; exact Clopper-Pearson",
            "dwell_km": "Kaplan-Meier restricted mean of sojourns with observed entry; bootstrap",
        }
        pooled = e.sigma_oa_pooled
        return {
            pf.LOGS: list(self.logs),
            pf.SPEEDS: speeds,
            pf.DELAYS: delays,
            pf.PROBABILITIES: probabilities,
            pf.INTERVALS: iv,
            pf.SAMPLES: {**sm, "total": {"samples": self.samples_read, "steps": e.steps,
                                        "runs": e.runs}},
            pf.DT_S: self.dt_s,
            pf.SOURCES: src,
            pf.INITIAL: dict(self.initial) if self.initial is not None else {
                "P_i": {k: v.value for k, v in e.initial_floor.items()},
                "collision": {k: v.value for k, v in e.initial_collision.items()},
                "intervals": {"P_i": {k: _interval(v) for k, v in e.initial_floor.items()},
                              "collision": {k: _interval(v)
                                            for k, v in e.initial_collision.items()}},
                "runs": e.runs,
                "source": tag,
            },
            "rates": nested(e.rates),
            "sigma_oa": nested(e.sigma_oa),
            **({pf.SIGMA_OA_SENSING: pooled.value} if pooled is not None else {}),
            "clearance": clearance,
            "dwell": nested(e.dwell),
            "dwell_km": nested(e.dwell_km),
            "probabilities_by_floor": nested(e.probabilities_by_floor),
            "unmodelled": e.unmodelled,
            "dropped": dict(self.dropped),
            "missing": missing,
            "estimators": estimators,
            "seed": self.seed,
            "wall_seconds": self.wall_seconds,
            "message": self.message,
            **({"generated": dict(self.extra)} if self.extra else {}),
            **({pf.RATE_MODEL: self.rate_fit.to_dict()} if self.rate_fit is not None else {}),
            **({pf.SURFACES: self.surfaces.to_dict()} if self.surfaces is not None else {}),
        }

    def to_json(self, path: str | Path | None = None) -> str:
        """The parameter file's text; written to ``path`` (whole or not at all) when given."""
        data = self.to_dict()
        if path is not None:
            pf.write_param_file(path, data)
        return json.dumps(data, indent=2, allow_nan=False)


def write_params(result: CalibrationResult, path: str | Path) -> Path:
    """Write the parameter file of ``result`` to ``path``."""
    p = Path(path)
    result.to_json(p)
    return p


def _fmt_iv(est: Estimate, digits: int = 4) -> str:
    lo, hi = est.interval
    def f(x: float) -> str:
        return f"{x:.{digits}g}" if _finite(x) else ("inf" if x == math.inf else "?")
    return f"[{f(lo)}, {f(hi)}]"


def format_result(result: CalibrationResult, *, behaviours: Sequence[str] | None = None) -> str:
    """A readable summary of ``result`` (what ``pfsm calibrate`` prints without ``--json``)."""
    e = result.estimates
    lines = [f"calibration from {len(result.logs)} log(s): {', '.join(result.logs)}",
             f"  {result.samples_read} samples, {e.runs} runs, {e.steps} steps of {e.dt_s:g} s"]
    if result.dropped:
        lines.append("  dropped rows: " + ", ".join(f"{k}: {v}" for k, v in result.dropped.items()))
    lines.append("speeds (m/s):")
    for b, est in e.speeds.items():
        lines.append(f"  {b:3s} {est.value:.4f} {_fmt_iv(est)}  ({est.samples} steps, {est.runs} runs)")
    lines.append("delays:")
    for k, est in e.delays.items():
        unit = "m" if k.startswith("E_dist") else "s"
        lines.append(f"  {k:11s} {est.value:.4g} {unit} {_fmt_iv(est)}  ({est.events} events, "
                     f"{est.samples} steps, {est.runs} runs)")
    lines.append(f"probabilities per step of {e.dt_s:g} s:")
    for b, probs in e.probabilities.items():
        if behaviours and b not in behaviours:
            continue
        for lab, est in probs.items():
            lines.append(f"  {b:3s} {lab:6s} {est.value:.5f} {_fmt_iv(est)}  ({est.events}/"
                         f"{est.samples}, {est.runs} runs)")
    unm = {b: d for b, d in e.unmodelled.items() if d}
    if unm:
        lines.append("jumps the model has no arc for (counted as its first hop): "
                     + "; ".join(f"{b}: " + ", ".join(f"{k} x{v}" for k, v in d.items())
                                 for b, d in unm.items()))
    if result.surfaces is not None:
        lines += surfaces_lines(result.surfaces)
    if result.message:
        lines.append(result.message)
    return "\n".join(lines)


def surfaces_lines(surf) -> list[str]:
    """The response surfaces in a few lines: design, inputs and the families chosen."""
    d = surf.design
    out = [f"response surfaces: {len(d.get('points', []))} design points ({d.get('method')}), "
           f"{d.get('episodes')} episodes per controller and point, "
           f"{d.get('wall_seconds', 0.0):.0f} s"]
    out.append("  inputs: " + ", ".join(f"{i.name} in [{i.low:g}, {i.high:g}]"
                                        for i in surf.inputs))
    for f in surf.selection.get("families", []):
        chosen = ", ".join(f"{k}: {v}" for k, v in f.get("chosen", {}).items())
        out.append(f"  {f['family']} ({f['keys']} surfaces, {f['criterion']} "
                   f"{f['per_key']:.4g}): {chosen}")
    c = surf.correction
    if c is not None:
        out.append(f"  local correction of {', '.join(c.behaviors)}'s rates by the counts of "
                   f"{c.points.shape[0]} design points (bandwidth {c.bandwidth:g}, "
                   f"{c.pseudo_events:g} pseudo-events)")
    return out
