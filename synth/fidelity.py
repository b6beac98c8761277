"""The model a campaign designs on, and how faithful it is (the paper's Sec. V, the reality gap).

Three units of work of the main job (``pfsm run``), each ending with an atomic write so that a
campaign run again skips what finished (names in :mod:`synth.layout`):

- the **calibration** (:func:`ensure_calibration`): the parameter file the synthesis (A3, A3x)
  and the verification read, calibrated from pymunk episodes (:func:`calibrate.calibrate_from_sim`)
  or from the user's logs (:func:`calibrate.calibrate_logs`), written as
  :data:`synth.layout.CALIBRATION`; how it was obtained is part of the campaign's settings
  (:class:`CalibrationSettings`), so another calibration is another campaign;
- the **validation** of that file (:func:`ensure_validation`, :func:`calibrate.validate`): the
  exact microscopic cost against the pymunk mean on a panel of FSMs, written as
  :data:`synth.layout.CALIBRATION_VALIDATION` (the table) and
  :data:`synth.layout.CALIBRATION_VALIDATION_SUMMARY` (every number, written last);
- the **explanations** (:func:`ensure_explanations`, :func:`calibrate.explain.explain`) of the
  manual FSM and each approach's best FSM: the time curves of both levels and the gap between
  the predicted microscopic cost and the pymunk cost, one part file per FSM, gathered into
  :data:`synth.layout.FIDELITY`.

The validation and the explanations do not change what is designed, so their settings
(:class:`FidelitySettings`) are not part of the campaign's identity: each file records the
settings it was made with, and a file whose settings differ from the ones asked is made again.
"""

from __future__ import annotations

__all__ = [
    "CALIBRATION_SOURCES",
    "CalibrationSettings",
    "FidelitySettings",
    "file_digest",
    "ensure_calibration",
    "ensure_validation",
    "ensure_explanations",
    "fidelity_summary",
]

import hashlib
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.jsonable import to_jsonable
from pfsm.params import MODELS, MicroParams
from pfsm.scenario import Scenario
from synth import layout
from synth.files import write_csv, write_json
from synth.progress import CountProgress
from synth.provenance import utc_now

#: Where a campaign's parameter file can be calibrated from.
CALIBRATION_SOURCES = ("pymunk", "logs")


def _count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise SynthesisError(f"{name} = {value!r}; allowed: an integer >= {low}")
    return value


@dataclass(frozen=True)
class CalibrationSettings:
    """How a campaign calibrates the parameter file it designs on.

    Attributes
    ----------
    source : ``"pymunk"`` (simulate the calibration controllers, log and calibrate them) or
        ``"logs"`` (the user's logs).
    episodes : pymunk episodes per calibration controller (``source="pymunk"``).
    logs : the log files (``source="logs"``), as given.
    arena : one arena file for every run of the logs (None: each run's ``arena`` column).
    model : ``"rates"`` (the calibrated rate model) or ``"paper"`` (Table IV's quantities only).
    fallback : where the logs cannot support a rate-model estimate, take Table IV's instead of
        stopping (:func:`calibrate.calibrate_logs`'s ``allow_fallback``).
    """

    source: str = "pymunk"
    episodes: int = 20
    logs: tuple[str, ...] = ()
    arena: str | None = None
    model: str = "rates"
    fallback: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "logs", tuple(str(p) for p in self.logs))
        if self.source not in CALIBRATION_SOURCES:
            raise SynthesisError(f"calibration source {self.source!r}; allowed: "
                                 f"{', '.join(CALIBRATION_SOURCES)}")
        if self.model not in MODELS:
            raise SynthesisError(f"calibration model {self.model!r}; allowed: {', '.join(MODELS)}")
        if self.source == "pymunk":
            _count("calibration episodes", self.episodes, 1)
            if self.logs or self.arena is not None:
                raise SynthesisError("a calibration from pymunk takes no logs and no arena")
        elif not self.logs:
            raise SynthesisError("a calibration from logs needs at least one log file")

    def to_dict(self) -> dict[str, Any]:
        """The settings as ``campaign.json`` records them (only the keys of the source)."""
        head: dict[str, Any] = {"source": self.source}
        if self.source == "pymunk":
            head["episodes"] = self.episodes
        else:
            head.update(logs=list(self.logs), arena=self.arena)
        return {**head, "model": self.model, "fallback": self.fallback}


@dataclass(frozen=True)
class FidelitySettings:
    """The validation panel of the main job (:func:`calibrate.validate`).

    Attributes
    ----------
    panel : random FSMs beside the manual and the three single-behaviour ones.
    episodes : pymunk episodes per panel FSM (>= 2, for an interval).

    The explanations of the best FSMs take the campaign's re-evaluation episodes (the same
    seeds), so their pymunk side is exactly the re-evaluation of Fig. 4.
    """

    panel: int = 12
    episodes: int = 30

    def __post_init__(self) -> None:
        _count("validation panel", self.panel, 0)
        _count("validation episodes", self.episodes, 2)

    def to_dict(self) -> dict[str, Any]:
        return {"panel": self.panel, "episodes": self.episodes}


def file_digest(path: str | Path | None, params: MicroParams) -> str:
    """What the microscopic numbers were read from: the sha256 of the parameter file, or of the
    prior's numbers when there is no file (a record made on other numbers is made again)."""
    if path is not None:
        return "sha256:" + hashlib.sha256(Path(path).read_bytes()).hexdigest()
    from synth.checkpoint import config_fingerprint

    return "prior:" + config_fingerprint(to_jsonable(params.to_dict()))


def _read_record(path: Path) -> dict[str, Any] | None:
    """A JSON record written by this module, None when absent or unreadable (made again)."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


# --------------------------------------------------------------------------- calibration


def ensure_calibration(out: Path, calibration: CalibrationSettings, *, seed: int,
                       scenario: Scenario, workers: int, progress: bool = True,
                       say: Callable[[str], None] = lambda _m: None,
                       recorded: Mapping[str, Any] | None = None) -> tuple[dict[str, Any], bool]:
    """Calibrate the campaign's parameter file into ``out`` unless it is there already.

    Parameters
    ----------
    out : the campaign directory; the file is ``out / layout.CALIBRATION``.
    calibration : how to calibrate.
    seed : seeds the simulation (pymunk) and the bootstrap intervals.
    scenario : the world of the episodes and the classification of every sample.
    workers : local processes for the pymunk episodes.
    recorded : the record of an earlier session (``campaign.json``'s ``calibration``), kept
        when the file is reused.

    Returns
    -------
    (record, skipped)
        What ``campaign.json`` records under ``calibration`` (the settings, the seed, the logs
        read, the wall time) and whether the file was reused.
    """
    # From their modules, not the package face: once a submodule named like its function
    # (calibrate.validate, calibrate.explain) is imported, the face's name is the module.
    from calibrate.fromsim import calibrate_from_sim
    from calibrate.pipeline import calibrate_logs

    path = out / layout.CALIBRATION
    base = {**calibration.to_dict(), "seed": int(seed), "file": layout.CALIBRATION}
    if path.is_file():
        say(f"calibration: {path} finished before, reused")
        return dict(recorded) if recorded else base, True
    if calibration.source == "pymunk":
        say(f"calibrating the microscopic model from pymunk ({calibration.episodes} episodes per "
            f"controller, seed {seed}) ...")
        bar = CountProgress("calibration episodes", progress)
        try:
            result = calibrate_from_sim(episodes=calibration.episodes, seed=seed,
                                        scenario=scenario, workers=workers, progress=bar,
                                        model=calibration.model,
                                        allow_fallback=calibration.fallback)
        finally:
            bar.close()
    else:
        say(f"calibrating the microscopic model from {len(calibration.logs)} log(s) ...")
        result = calibrate_logs(list(calibration.logs), calibration.arena, scenario=scenario,
                                rng=seed, model=calibration.model,
                                allow_fallback=calibration.fallback)
    result.to_json(path)  # whole or not at all: its presence means the calibration finished
    data = result.to_dict()
    record = {**base, "logs_read": list(result.logs),
              "fallbacks": list((data.get("rate_model") or {}).get("fallbacks") or []),
              "wall_seconds": float(result.wall_seconds), "written": utc_now()}
    say(f"    wrote {path} ({result.wall_seconds:.1f} s)")
    return record, False


# --------------------------------------------------------------------------- validation


def ensure_validation(out: Path, params: MicroParams, fidelity: FidelitySettings, *, seed: int,
                      digest: str, scenario: Scenario, workers: int, progress: bool = True,
                      say: Callable[[str], None] = lambda _m: None) -> bool:
    """Validate the campaign's microscopic model against pymunk unless done with these settings.

    Writes the table :data:`synth.layout.CALIBRATION_VALIDATION` and then the summary
    :data:`synth.layout.CALIBRATION_VALIDATION_SUMMARY` (``settings`` and the object of
    ``pfsm calibrate validate --json``). Returns whether the recorded validation was reused.
    """
    from calibrate.validate import validate

    summary = out / layout.CALIBRATION_VALIDATION_SUMMARY
    table = out / layout.CALIBRATION_VALIDATION
    wanted = {**fidelity.to_dict(), "seed": int(seed), "params_digest": digest,
              "horizon_s": float(scenario.horizon_s)}
    old = _read_record(summary)
    if old is not None and old.get("settings") == wanted and table.is_file():
        say("validation of the microscopic model: finished before, reused")
        return True
    n = 4 + fidelity.panel
    say(f"validating the microscopic model against pymunk ({n} FSMs x {fidelity.episodes} "
        "episodes) ...")
    bar = CountProgress("validation FSMs", progress)
    try:
        res = validate(params, panel=fidelity.panel, episodes=fidelity.episodes, seed=seed,
                       workers=workers, scenario=scenario, progress=bar)
    finally:
        bar.close()
    write_csv(table, layout.CALIBRATION_VALIDATION_WRITTEN_COLUMNS,
              [[e.name, " ".join(f"{x:g}" for x in e.vector), e.micro_cost, e.micro_cost_prior,
                e.sim_mean, e.sim_interval[0], e.sim_interval[1], e.sim_std, e.episodes]
               for e in res.entries])
    write_json(summary, {"settings": wanted, **res.to_dict()})
    say(f"    Spearman {res.spearman:.3f}, MAE {res.mae:.3f} (noise floor "
        f"{res.mae_noise_floor:.3f}), {res.wall_seconds:.1f} s")
    return False


# --------------------------------------------------------------------------- explanations


def _explain_one(out: Path, params: MicroParams, prior: MicroParams, label: str,
                 vector: np.ndarray, seed: int, episodes: int, digest: str, scenario: Scenario,
                 workers: int) -> tuple[dict[str, Any], bool]:
    """One FSM's explanation (a part file); returns (its entry, skipped)."""
    from calibrate.explain import explain
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.grammar import decode

    part = out / layout.fidelity_part(label)
    wanted = {"vector": [float(x) for x in vector], "seed": int(seed), "episodes": int(episodes),
              "params_digest": digest, "horizon_s": float(scenario.horizon_s)}
    old = _read_record(part)
    if old is not None and old.get("settings") == wanted and "entry" in old:
        return old["entry"], True
    res = explain(params, [(label, np.asarray(vector, float))], episodes=episodes, seed=seed,
                  workers=workers, scenario=scenario)
    e = res.entries[0]
    prior_cost = expected_cost(build_chain(decode(np.asarray(vector, float)), prior)).expected_cost
    lo, hi = e.sim_interval
    entry = {
        "label": label,
        "vector": wanted["vector"],
        "seed": int(seed),
        "episodes": int(episodes),
        "micro_cost": e.micro.mean_cost,
        "micro_cost_table_v": prior_cost,
        "sim_mean": e.sim.mean_cost,
        "sim_interval": [lo, hi],
        "sim_std": e.sim_std,
        "gap": e.error,
        "within_interval": bool(math.isfinite(lo) and lo <= e.micro.mean_cost <= hi),
        "decomposition": {"occupancy": e.occupancy_total, "step_cost": e.step_total},
        "top": [c.text for c in e.contributions(3, by=("behavior", "floor", "seen"))],
        "times_s": res.times_s,
        "micro": {"black_seen": e.micro.black_seen, "done": e.micro.done,
                  "cumulative_cost": e.micro.cumulative_cost},
        "sim": {"black_seen": e.sim.black_seen, "done": e.sim.done,
                "cumulative_cost": e.sim.cumulative_cost, "costs": e.sim_costs},
        "wall_seconds": res.wall_seconds,
    }
    entry = to_jsonable(entry)  # as the part file holds it, NaN as null
    write_json(part, {"settings": wanted, "explanation": e.to_dict(), "entry": entry})
    return entry, False


def ensure_explanations(out: Path, params: MicroParams, fsms: Sequence[tuple[str, Any, int]], *,
                        episodes: int, digest: str, scenario: Scenario, workers: int,
                        record: Mapping[str, Any], progress: bool = True,
                        say: Callable[[str], None] = lambda _m: None) -> int:
    """Explain every FSM of ``fsms`` (``(label, vector, seed)``) and gather
    :data:`synth.layout.FIDELITY`.

    Parameters
    ----------
    fsms : the manual FSM and each approach's best, with the seed of their re-evaluation, so the
        pymunk side is the re-evaluation's episodes.
    episodes : pymunk episodes per FSM (the campaign's re-evaluation episodes).
    record : what ``fidelity.json`` says about the model: ``params`` (name), ``model``,
        ``params_file``, ``calibration`` (how the file was obtained, or None).

    Returns
    -------
    int
        The FSMs whose explanation was reused.
    """
    from pfsm.params import params_from_scenario

    prior = params_from_scenario(scenario)
    say(f"explaining the gap between the levels for {len(fsms)} FSMs ({episodes} "
        "re-evaluation episodes each; finished ones reused) ...")
    bar = CountProgress("explained FSMs", progress)
    entries, skipped = [], 0
    try:
        for i, (label, vector, seed) in enumerate(fsms):
            entry, was = _explain_one(out, params, prior, label, np.asarray(vector, float), seed,
                                      episodes, digest, scenario, workers)
            entries.append(entry)
            skipped += was
            bar(i + 1, len(fsms))
    finally:
        bar.close()
    gaps = np.array([e["gap"] for e in entries if e["gap"] is not None], float)
    write_json(out / layout.FIDELITY, {
        **dict(record),
        "horizon_s": float(scenario.horizon_s),
        "episodes": int(episodes),
        "mean_absolute_gap": float(np.mean(np.abs(gaps))) if gaps.size else None,
        "fsms": entries,
    })
    for e in entries:
        lo, hi = e["sim_interval"]
        say(f"    {e['label']}: micro {e['micro_cost']:.3f}, pymunk {e['sim_mean']:.3f} "
            f"[{_fmt(lo)}, {_fmt(hi)}], gap {e['gap']:+.3f}")
    return skipped


def _fmt(x: float | None) -> str:
    return "-" if x is None else f"{x:.3f}"


def fidelity_summary(out: Path) -> dict[str, Any] | None:
    """The model's fidelity in a few numbers, from the files of ``out`` (None when absent):
    ``model``, ``params``, ``validation`` (``spearman``, ``mae``, ``mae_noise_floor``,
    ``table_v``, ``fsms``, ``episodes``) and ``gaps`` (per FSM: ``micro_cost``, ``sim_mean``,
    ``sim_interval``, ``gap``)."""
    fid = _read_record(out / layout.FIDELITY)
    val = _read_record(out / layout.CALIBRATION_VALIDATION_SUMMARY)
    if fid is None and val is None:
        return None
    summary: dict[str, Any] = {}
    if fid is not None:
        summary.update(model=fid.get("model"), params=fid.get("params"),
                       gaps={e["label"]: {k: e.get(k) for k in
                                          ("micro_cost", "sim_mean", "sim_interval", "gap")}
                             for e in fid.get("fsms", [])})
    if val is not None:
        summary["validation"] = {k: val.get(k) for k in ("spearman", "mae", "mae_noise_floor",
                                                         "table_v", "fsms", "episodes")}
    return summary
