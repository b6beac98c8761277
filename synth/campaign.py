"""Campaigns: every approach repeated, each final candidate re-evaluated in pymunk (Sec. IV).

A campaign directory follows ``docs/results-format.md`` (names in :mod:`synth.layout`). Work is
done in units that each end with an atomic write (a synthesis run's result, one re-evaluation
part file, one fixed-layout part file), so a campaign run again with the same ``out`` skips what
finished and an interrupted one loses at most the units in flight.

Seeds: the campaign's root seed gives, through :class:`numpy.random.SeedSequence` spawn keys,
one seed per (approach, repetition) synthesis run, one per re-evaluation and one for the fixed
layout episodes (and one for the calibration and one for its validation), so every number is
reproducible and independent of the number of workers.

A campaign with a :class:`~synth.fidelity.CalibrationSettings` first calibrates the parameter
file it designs on into its own directory (a unit like the others); with a
:class:`~synth.fidelity.FidelitySettings` it validates that file against pymunk and explains the
gap between the levels for the manual FSM and each best FSM (:mod:`synth.fidelity`).
"""

from __future__ import annotations

__all__ = [
    "CampaignSettings",
    "CampaignResult",
    "run_campaign",
]

import csv
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_VECTOR, complete, decode, split
from pfsm.jsonable import to_jsonable
from pfsm.params import MicroParams
from pfsm.scenario import DEFAULT_SCENARIO, Scenario
from pfsm.seeding import child_seed
from pfsm.statcheck import mean_interval
from synth import layout
from synth.fidelity import CalibrationSettings, FidelitySettings
from synth.files import write_csv, write_json
from synth.layout import REFERENCE
from synth.provenance import package_versions, utc_now

# First spawn keys of the campaign's seed streams.
_SYNTH, _REEVAL, _FIXED, _CALIBRATE, _VALIDATE = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class CampaignSettings:
    """What a campaign runs (paper, Sec. IV-A: 20 repetitions, 20 re-evaluations)."""

    preset: str = "quick"
    repetitions: int = 2
    approaches: tuple[str, ...] = ("A1", "A2", "A3", "A3x", "A4")
    seed: int = 0
    reeval_episodes: int = 20
    fixed_layout_episodes: int = 20
    params_file: str | None = None
    horizon_s: float | None = None  # None: the scenario's horizon
    requirements: tuple[str, ...] = ()  # PCTL requirements of every run (synth.constraints)
    # How the campaign calibrates the parameter file it designs on (None: params_file or the
    # prior). The file is then the campaign's own calibration.json, found where the directory
    # is: params_file stays None, so a campaign moved elsewhere is still the same campaign.
    calibration: CalibrationSettings | None = None
    # "paper": design on the paper's Table IV prior; None: the parameter file, the calibration,
    # or else the embedded calibration on the built-in scenario (pfsm.defaults).
    model: str | None = None

    def __post_init__(self) -> None:
        from synth.presets import APPROACHES, PRESETS

        if self.model not in (None, "paper"):
            raise SynthesisError(f"model {self.model!r}; allowed: paper, or None (the default)")
        if self.model == "paper" and (self.params_file is not None or self.calibration is not None):
            raise SynthesisError("the paper's prior takes no parameter file and no calibration")

        object.__setattr__(self, "approaches", tuple(self.approaches))
        object.__setattr__(self, "requirements", tuple(str(r) for r in self.requirements))
        from pfsm.requirements import parse_requirements

        parse_requirements(self.requirements)  # a bad one stops the campaign before it starts
        if self.preset not in PRESETS:
            raise SynthesisError(f"preset {self.preset!r}; allowed: {', '.join(PRESETS)}")
        unknown = [a for a in self.approaches if a not in APPROACHES]
        if unknown or not self.approaches:
            raise SynthesisError(
                f"approaches {list(self.approaches)!r}; allowed: one or more of {', '.join(APPROACHES)}"
            )
        if len(set(self.approaches)) != len(self.approaches):
            raise SynthesisError(f"approaches {list(self.approaches)!r} repeat a name")
        for name in ("repetitions", "reeval_episodes", "fixed_layout_episodes"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SynthesisError(f"{name} = {v!r}; allowed: an integer >= 1")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise SynthesisError(f"seed = {self.seed!r}; allowed: an integer >= 0")
        if self.calibration is not None and not isinstance(self.calibration, CalibrationSettings):
            raise SynthesisError("calibration must be a synth.fidelity.CalibrationSettings")
        if self.calibration is not None and self.params_file is not None:
            raise SynthesisError("give either a parameter file or a calibration, not both")

    def to_dict(self) -> dict[str, Any]:
        return {
            "preset": self.preset,
            "repetitions": self.repetitions,
            "approaches": list(self.approaches),
            "seed": self.seed,
            "reeval_episodes": self.reeval_episodes,
            "fixed_layout_episodes": self.fixed_layout_episodes,
            "params_file": self.params_file,
            "horizon_s": self.horizon_s,
            # only when given: campaigns without requirements keep their recorded settings
            **({"requirements": list(self.requirements)} if self.requirements else {}),
            **({"calibration": self.calibration.to_dict()} if self.calibration else {}),
            **({"model": self.model} if self.model else {}),
        }


@dataclass(frozen=True)
class CampaignResult:
    """A finished (or resumed-to-finish) campaign."""

    results_dir: Path
    settings: CampaignSettings
    best: dict[str, dict[str, Any]] = field(repr=False)
    wall_seconds: float = 0.0
    skipped_units: int = 0
    message: str = ""
    #: The parameter file designed on (the campaign's calibration.json when it calibrated it).
    params_file: str | None = None
    #: How the parameter file was calibrated (``campaign.json``'s ``calibration``), if it was.
    calibration: dict[str, Any] | None = field(default=None, repr=False)
    #: The model's fidelity in numbers (validation and gaps), when it was measured.
    fidelity: dict[str, Any] | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        return {
            "results_dir": str(self.results_dir),
            "settings": self.settings.to_dict(),
            "best": self.best,
            "wall_seconds": self.wall_seconds,
            "skipped_units": self.skipped_units,
            "message": self.message,
            "params_file": self.params_file,
            **({"calibration": self.calibration} if self.calibration is not None else {}),
            **({"fidelity": self.fidelity} if self.fidelity is not None else {}),
        }


# --------------------------------------------------------------------------- files


def _read_csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


#: The manual FSM's key in the re-evaluation seeds: the index after A1..A3x, kept when
#: approaches are added so the reference is re-evaluated on the same episodes as before.
_REFERENCE_KEY = 4


def _reeval_key(approach: str) -> int:
    """An approach's key in the re-evaluation seeds (approaches after A3x skip the reference's)."""
    from synth.presets import APPROACHES

    i = APPROACHES.index(approach)
    return i if i < _REFERENCE_KEY else i + 1


# --------------------------------------------------------------------------- campaign


def _open_campaign(out: Path, settings: CampaignSettings, scenario: Scenario,
                   command: Sequence[str]) -> dict[str, Any]:
    """The campaign file's object: a new one, or the existing one checked to be the same
    campaign. The caller writes it, after the calibration: a calibration that fails on a new
    directory leaves no campaign behind, so the same directory takes other options next time."""
    from synth.presets import APPROACHES

    path = out / layout.CAMPAIGN
    seeds = {
        a: [child_seed(settings.seed, _SYNTH, APPROACHES.index(a), k)
            for k in range(settings.repetitions)]
        for a in settings.approaches
    }
    if path.exists():
        try:
            meta = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise SynthesisError(f"{path} is corrupted ({exc}); remove it or choose another --out") from None
        recorded = meta.get("settings", {})
        wanted = settings.to_dict()
        diff = [k for k in wanted if recorded.get(k) != wanted[k]]
        # A campaign is also its world: another scenario must not reuse finished runs.
        if "scenario" in meta and to_jsonable(meta["scenario"]) != to_jsonable(scenario.base()):
            recorded, wanted = ({**recorded, "scenario": "recorded"},
                                {**wanted, "scenario": "another scenario"})
            diff.append("scenario")
        if diff:
            details = "; ".join(f"{k}: {recorded.get(k)!r} there, {wanted[k]!r} asked" for k in diff)
            raise SynthesisError(
                f"{out} holds another campaign ({details}); use the same options to resume it, "
                "or choose another --out"
            )
        meta.pop("finished", None)
        meta["resumed"] = meta.get("resumed", []) + [utc_now()]
    else:
        meta = {
            **settings.to_dict(),
            "settings": settings.to_dict(),
            "seeds": seeds,
            "command": list(command),
            "versions": package_versions(),
            "started": utc_now(),
            "scenario": scenario.base(),
        }
    return meta


def _reevaluate(out: Path, approach: str, rep: int, vector: np.ndarray, settings: CampaignSettings,
                scenario: Scenario, executor: Any, key: tuple[int, ...]) -> tuple[bool, list[float]]:
    """Fig. 4: the candidate with its discrete part only, and in full. Returns (skipped, full)."""
    from pfsm.sim.simulate import simulate

    discrete, _ = split(vector)
    variants = {"discrete": complete(discrete), "full": np.asarray(vector, float)}
    skipped = True
    full_costs: list[float] = []
    for variant, v in variants.items():
        part = out / layout.reeval_part(approach, rep, variant)
        if part.exists():
            costs = [float(r["cost"]) for r in _read_csv_rows(part)]
        else:
            skipped = False
            # Both variants see the same episodes (common random numbers): the blue/orange
            # difference of Fig. 4 is then the continuous part's doing, not the layouts'.
            seed = child_seed(settings.seed, _REEVAL, *key)
            res = simulate(decode(v), settings.reeval_episodes, seed, scenario=scenario,
                           executor=executor)
            costs = list(res.costs)
            write_csv(part, layout.REEVAL_COLUMNS,
                      [[approach, rep, variant, i, seed, c] for i, c in enumerate(costs)])
        if variant == "full":
            full_costs = costs
    return skipped, full_costs


def _verification(vector: np.ndarray, params: MicroParams, horizon_steps: int) -> dict[str, Any]:
    """Completion probability, exact microscopic cost and structural findings of a candidate,
    on the campaign's own microscopic parameters (its scenario's prior or its parameter file)."""
    from pfsm.chain import build_chain
    from pfsm.evaluate import completion, expected_cost
    from verify.structure import structural_findings

    fsm = decode(vector)
    chain = build_chain(fsm, params)
    comp = completion(chain, horizon_steps)
    cost = expected_cost(chain, horizon_steps)
    findings = structural_findings(fsm, chain)
    return {
        "completion_probability": float(comp.p_done_by_step[-1]),
        "expected_completion_s": float(comp.expected_seconds),
        "expected_cost_micro": float(cost.expected_cost),
        "findings": [{"kind": f.kind, "severity": f.severity, "message": f.message}
                     for f in findings],
    }


def _constraints(vector: np.ndarray, settings: CampaignSettings, scenario: Scenario,
                 params: MicroParams, executor: Any, key: tuple[int, ...],
                 params_file: str | None = None) -> list[dict]:
    """The requirements on a best candidate: exact, Storm, and over its re-evaluation episodes
    (the same seed as :func:`_reevaluate`'s, so the same episodes, now with their labels)."""
    from pfsm.sim.simulate import simulate
    from synth.constraints import Requirements, constraint_report

    seed = child_seed(settings.seed, _REEVAL, *key)
    res = simulate(decode(vector), settings.reeval_episodes, seed, scenario=scenario,
                   executor=executor, labels=True)
    from pfsm.surfaces import load_surfaces

    reqs = Requirements(settings.requirements, params, DEFAULT_SHAPE,
                        load_surfaces(params_file, scenario=scenario))
    return to_jsonable(constraint_report(vector, reqs,
                                         episodes=[e.labels for e in res.episode_results],
                                         dt_s=params.dt_s, episode_s=scenario.horizon_s))


def _fixed_layout(out: Path, label: str, vector: np.ndarray, settings: CampaignSettings,
                  scenario: Scenario, executor: Any, index: int) -> bool:
    """Fig. 5 episodes on the fixed layout, and one recorded trajectory. Returns skipped."""
    from pfsm.sim.simulate import simulate

    part = out / layout.fixed_layout_part(label)
    traj = out / layout.trajectory_file(label)
    if part.exists() and traj.exists():
        return True
    seed = child_seed(settings.seed, _FIXED, index)
    fsm = decode(vector)
    res = simulate(fsm, settings.fixed_layout_episodes, seed, scenario=scenario,
                   fixed_layout=True, executor=executor)
    write_csv(part, layout.FIXED_LAYOUT_COLUMNS,
              [[label, i, seed, c] for i, c in enumerate(res.costs)])
    one = simulate(fsm, 1, seed, scenario=scenario, fixed_layout=True, record=True)
    tr = one.episode_results[0].trajectory
    n = len(tr.behavior)
    from pfsm.grammar import BEHAVIORS

    write_csv(traj, layout.TRAJECTORY_COLUMNS,
              [[f"{tr.t_s[k]:.3f}", f"{tr.x_m[k]:.5f}", f"{tr.y_m[k]:.5f}",
                f"{tr.theta_rad[k]:.5f}", BEHAVIORS[int(tr.behavior[k])].short,
                int(tr.fsm_state[k])] for k in range(n)])
    if not (out / layout.FIXED_LAYOUT_ARENA).exists():
        world = one.episode_results[0].world
        arena = world.arena.to_dict()
        arena["start"] = {"x": world.start.x_m, "y": world.start.y_m,
                          "theta": world.start.theta_rad}
        write_json(out / layout.FIXED_LAYOUT_ARENA, arena)
    return False


def _gather(out: Path, sub: str, name: str) -> None:
    """Concatenate the part files of the part folder ``sub`` into ``name`` (atomically)."""
    parts = sorted((out / layout.PARTS / sub).glob("*.csv"))
    header: list[str] | None = None
    rows: list[list[str]] = []
    for p in parts:
        with open(p, newline="") as fh:
            r = csv.reader(fh)
            h = next(r, None)
            if h is None:
                continue
            header = header or h
            rows.extend(r)
    if header is not None:
        write_csv(out / name, header, rows)


def run_campaign(out: str | Path, settings: CampaignSettings = CampaignSettings(), *,
                 workers: int | None = None, scheduler: str | None = None,
                 scenario: Scenario | None = None, progress: bool = True,
                 command: Sequence[str] = (),
                 log: Callable[[str], None] | None = None,
                 fidelity: FidelitySettings | None = None) -> CampaignResult:
    """Run (or resume) a campaign into ``out``; see the module docstring.

    Parameters
    ----------
    out : the campaign directory (created; an existing one is resumed if its settings match).
    settings : approaches, repetitions, preset, seeds and episode counts; with
        ``settings.calibration`` the parameter file is calibrated first, into
        ``out / layout.CALIBRATION``, and designed on.
    workers : local processes for pymunk episodes (default: one per core); the calibration,
        the validation and the explanations always run on local processes.
    scheduler : address of a Dask scheduler (``tcp://HOST:PORT``) to run episodes on instead.
    scenario : the world of every run, re-evaluation and verification. None: the built-in
        default scenario (``pfsm/data/default.toml``), resolved here, once, and recorded in the
        campaign file with the horizon of ``settings``.
    fidelity : validate the parameter file against pymunk and explain the gap between the
        levels for the manual FSM and each best FSM (None: neither).
    """
    from pfsm.params import load_params, params_from_scenario
    from synth.approaches import run_approach
    from synth.executors import open_executor

    say = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        # before anything is written: a refused campaign leaves no directory behind
        raise SynthesisError(f"workers = {workers!r}; allowed: an integer >= 1 (local "
                             "processes), or None for one per core")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    # The entry point's defaults, resolved once: everything below gets them explicitly.
    if scenario is None:
        scenario = DEFAULT_SCENARIO
    if settings.horizon_s is not None:
        # One horizon for every level: synthesis, re-evaluation and the microscopic model.
        scenario = scenario.with_(horizon_s=float(settings.horizon_s))
    skipped = 0
    local = workers or os.cpu_count() or 1  # the analyses' own pools (never a Dask cluster)
    params_file = (str(out / layout.CALIBRATION) if settings.calibration is not None
                   else settings.params_file)
    if params_file is None and settings.model != "paper":
        from pfsm.defaults import choose_model

        params_file = choose_model(None, scenario=scenario).file  # embedded or the prior
    meta = _open_campaign(out, settings, scenario, command)
    meta["params_file"] = params_file  # where the file designed on is, this session
    if settings.calibration is not None:
        from synth.fidelity import ensure_calibration

        # 0. the parameter file the campaign designs on, calibrated before anything uses it
        record, was = ensure_calibration(out, settings.calibration,
                                         seed=child_seed(settings.seed, _CALIBRATE),
                                         scenario=scenario, workers=local, progress=progress,
                                         say=say, recorded=meta.get("calibration"))
        skipped += was
        meta["calibration"] = record
    if fidelity is not None:
        meta["fidelity"] = fidelity.to_dict()
    # Read before the campaign is recorded: a file that does not load leaves nothing behind.
    params = (load_params(params_file, scenario=scenario) if params_file
              else params_from_scenario(scenario))
    write_json(out / layout.CAMPAIGN, meta)
    if params_file and not (out / layout.CALIBRATION).exists():
        shutil.copyfile(params_file, out / layout.CALIBRATION)
    digest = None
    if fidelity is not None:
        from synth.fidelity import ensure_validation, file_digest

        digest = file_digest(params_file, params)
        skipped += ensure_validation(out, params, fidelity,
                                     seed=child_seed(settings.seed, _VALIDATE), digest=digest,
                                     scenario=scenario, workers=local, progress=progress,
                                     say=say)
    horizon_steps = scenario.horizon_steps
    finals: dict[str, list[tuple[int, np.ndarray]]] = {}
    with open_executor(workers=workers, scheduler=scheduler) as handle:
        executor = handle.executor  # None: serial, in this process
        say(f"episodes run on {handle.description}")
        # 1. synthesis runs
        total = len(settings.approaches) * settings.repetitions
        done_count = 0
        for a in settings.approaches:
            for k in range(settings.repetitions):
                run_dir = out / layout.run_subdir(a, k)
                seed = meta["seeds"][a][k]
                done_count += 1
                result_file = run_dir / layout.RESULT
                if result_file.exists():
                    res = json.loads(result_file.read_text())
                    vector = np.asarray(res["vector"], float)
                    skipped += 1
                    say(f"[{done_count}/{total}] {a} repetition {k}: finished before, skipped")
                else:
                    say(f"[{done_count}/{total}] {a} repetition {k} (seed {seed}) ...")
                    r = run_approach(a, preset=settings.preset, seed=seed, out=run_dir,
                                     params=params, params_file=params_file,
                                     workers=executor if executor is not None else 1,
                                     resume=(run_dir / layout.CHECKPOINT).exists(),
                                     progress=progress, scenario=scenario,
                                     horizon_s=settings.horizon_s,
                                     requirements=settings.requirements,
                                     require_episodes=settings.reeval_episodes,
                                     final_episodes=0)  # re-evaluated below, on fresh seeds
                    vector = np.asarray(r.vector, float)
                    say(f"    {a} repetition {k}: cost {r.cost:.4f}, evaluations {r.evaluations}, "
                        f"{r.wall_seconds:.1f} s")
                finals.setdefault(a, []).append((k, vector))
        # 2. re-evaluations (Fig. 4), the manual FSM as reference
        say("re-evaluating the final candidates in pymunk (Fig. 4) ...")
        jobs = [(REFERENCE, 0, MANUAL_VECTOR.copy(), (_REFERENCE_KEY, 0))]
        for a in settings.approaches:
            for k, v in finals[a]:
                jobs.append((a, k, v, (_reeval_key(a), k)))
        means: dict[tuple[str, int], float] = {}
        intervals: dict[tuple[str, int], list[float]] = {}
        for label, k, v, key in jobs:
            was, costs = _reevaluate(out, label, k, v, settings, scenario, executor, key)
            skipped += was
            means[(label, k)] = float(np.mean(costs))
            intervals[(label, k)] = list(mean_interval(costs))
        _gather(out, layout.REEVAL_PARTS, layout.REEVAL)
        # 3. the best candidate of each approach on the fixed layout (Fig. 5), verified
        say("best candidates on the fixed layout (Fig. 5) and their verification ...")
        best: dict[str, dict[str, Any]] = {}
        labels = [REFERENCE, *settings.approaches]
        for i, label in enumerate(labels):
            if label == REFERENCE:
                k, v = 0, MANUAL_VECTOR.copy()
            else:
                k, v = min(finals[label], key=lambda kv: means[(label, kv[0])])
            skipped += _fixed_layout(out, label, v, settings, scenario, executor, i)
            best[label] = {
                "vector": [float(x) for x in v],
                "repetition": k,
                "reeval_mean": means[(label, k)],
                "cost": means[(label, k)],
                "cost_interval": intervals[(label, k)],
                "verification": _verification(v, params, horizon_steps),
            }
            if settings.requirements:
                key = (_REFERENCE_KEY, 0) if label == REFERENCE else (_reeval_key(label), k)
                best[label]["constraints"] = _constraints(v, settings, scenario, params,
                                                          executor, key, params_file)
        _gather(out, layout.FIXED_LAYOUT_PARTS, layout.FIXED_LAYOUT)
        write_json(out / layout.BEST, best)
    summary = None
    if fidelity is not None:
        from synth.fidelity import ensure_explanations, fidelity_summary

        # 4. the gap between the levels for each best FSM, on its re-evaluation's episodes
        fsms = []
        for label in [REFERENCE, *settings.approaches]:
            key = ((_REFERENCE_KEY, 0) if label == REFERENCE
                   else (_reeval_key(label), best[label]["repetition"]))
            fsms.append((label, best[label]["vector"], child_seed(settings.seed, _REEVAL, *key)))
        skipped += ensure_explanations(
            out, params, fsms, episodes=settings.reeval_episodes, digest=digest,
            scenario=scenario, workers=local, progress=progress, say=say,
            record={"params": params.name, "model": params.model,
                    "params_file": params_file,
                    "calibration": meta.get("calibration")})
        summary = fidelity_summary(out)
    meta["finished"] = utc_now()
    meta["wall_seconds"] = meta.get("wall_seconds", 0.0) + (time.perf_counter() - t0)
    write_json(out / layout.CAMPAIGN, meta)
    wall = time.perf_counter() - t0
    return CampaignResult(out, settings, best, wall, skipped,
                          f"campaign of {len(settings.approaches)} approaches x "
                          f"{settings.repetitions} repetitions in {wall:.0f} s "
                          f"({skipped} finished units reused)",
                          params_file=params_file, calibration=meta.get("calibration"),
                          fidelity=summary)


assert DEFAULT_SHAPE.n_vars == MANUAL_VECTOR.size  # the campaign works on the paper's shape
