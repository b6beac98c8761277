"""Reading a campaign directory (``docs/results-format.md``) into one frozen :class:`CampaignData`.

The names of the files read are those of :mod:`synth.layout`, which the writers use too.

The reader is tolerant of what is missing: a campaign that was interrupted still gives a
:class:`CampaignData` with everything that finished, and :attr:`CampaignData.missing` lists, in
plain words, what is absent and what that costs the report.  Only a directory that holds nothing
of a campaign at all is an error.  Files that are present but malformed (bad JSON, a CSV without
its documented columns) are errors that name the file and what it should hold.
"""

from __future__ import annotations

__all__ = [
    "CAMPAIGN_LAYOUT",
    "RunData",
    "CampaignData",
    "load_campaign",
    "load_run",
]

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from pfsm.errors import PfsmError
from synth import layout
from synth.layout import REFERENCE

#: What a campaign directory holds, for error messages (see docs/results-format.md).
CAMPAIGN_LAYOUT = (
    f"a campaign directory (written by `pfsm campaign --out DIR`) holds {layout.CAMPAIGN}, "
    f"{layout.RUNS}/<approach>/{layout.REPETITION_PREFIX}<k>/ (one synthesis run "
    f"each: {layout.CONFIG}, {layout.HISTORY}, {layout.RESULT}, ...), {layout.REEVAL}, "
    f"{layout.FIXED_LAYOUT}, {layout.BEST}, {layout.FIXED_LAYOUT_ARENA} and "
    f"{layout.trajectory_file('<approach>')} (see docs/results-format.md)"
)

# Documented columns of each table; a file that lacks one of them is malformed.
_HISTORY_COLUMNS = ("stage", "level", "iteration", "evaluations", "evaluations_submicro_equiv",
                    "best_cost", "best_vector", "wall_seconds")


@dataclass(frozen=True, eq=False)
class RunData:
    """One synthesis run directory of a campaign (:func:`synth.layout.run_subdir`).

    Attributes
    ----------
    approach, repetition : which run this is.
    path : the run directory.
    config : the run's configuration (:data:`synth.layout.CONFIG`; None when absent).
    history : the history table (:data:`synth.layout.HISTORY`), one row per optimiser
        iteration (None when absent).
    result : the result (:data:`synth.layout.RESULT`; None while the run has not finished).
    final_fsm : the final FSM (:data:`synth.layout.FINAL_FSM`; None when absent).
    """

    approach: str
    repetition: int
    path: Path
    config: Mapping[str, Any] | None
    history: pd.DataFrame | None
    result: Mapping[str, Any] | None
    final_fsm: Mapping[str, Any] | None = None

    @property
    def finished(self) -> bool:
        """A run finished when its result file exists (it is written last)."""
        return self.result is not None


@dataclass(frozen=True, eq=False)
class CampaignData:
    """Everything a campaign directory holds, as read; absent parts are None or empty.

    Attributes
    ----------
    root : the directory.
    campaign : the campaign file (:data:`synth.layout.CAMPAIGN`; empty when absent).
    approaches : the approaches of the campaign, in campaign order (the manual FSM excluded).
    runs : every run directory found, by approach then repetition.
    reeval : the re-evaluations of Fig. 4 (:data:`synth.layout.REEVAL`), columns
        :data:`synth.layout.REEVAL_COLUMNS`.
    fixed_layout : the fixed-layout episodes of Fig. 5 (:data:`synth.layout.FIXED_LAYOUT`).
    best : the best candidates (:data:`synth.layout.BEST`):
        ``{approach: {vector, repetition, reeval_mean, verification}}``.
    fixed_arena : the arena of Fig. 5 as read (:data:`synth.layout.FIXED_LAYOUT_ARENA`: arena
        JSON plus ``start``).
    trajectories : ``{approach: table}`` from :func:`synth.layout.trajectory_file`.
    calibration : the parameter file the campaign designed on (:data:`synth.layout.CALIBRATION`),
        if any.
    calibration_validation : :data:`synth.layout.CALIBRATION_VALIDATION`, if any.
    missing : plain-language notes on what is absent and what that means for the report.
    validation : the validation's settings and numbers
        (:data:`synth.layout.CALIBRATION_VALIDATION_SUMMARY`), if any.
    fidelity : the explanations of the best FSMs (:data:`synth.layout.FIDELITY`), if any.
    """

    root: Path
    campaign: Mapping[str, Any]
    approaches: tuple[str, ...]
    runs: tuple[RunData, ...]
    reeval: pd.DataFrame | None
    fixed_layout: pd.DataFrame | None
    best: Mapping[str, Any]
    fixed_arena: Mapping[str, Any] | None
    trajectories: Mapping[str, pd.DataFrame]
    calibration: Mapping[str, Any] | None
    calibration_validation: pd.DataFrame | None
    missing: tuple[str, ...] = field(default=())
    validation: Mapping[str, Any] | None = None
    fidelity: Mapping[str, Any] | None = None

    @property
    def finished(self) -> bool:
        """True when the campaign file records a ``finished`` time."""
        return bool(self.campaign.get("finished"))

    def runs_of(self, approach: str) -> tuple[RunData, ...]:
        """The runs of one approach, by repetition."""
        return tuple(r for r in self.runs if r.approach == approach)

    @property
    def first_config(self) -> Mapping[str, Any] | None:
        """The configuration of the first run that has one (for parameter sources)."""
        for r in self.runs:
            if r.config is not None:
                return r.config
        return None


# --------------------------------------------------------------------------- readers


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise PfsmError(f"{str(path)!r} is not valid JSON: {exc}") from None


def _read_json_object(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    data = _read_json(path)
    if not isinstance(data, dict):
        raise PfsmError(f"{str(path)!r} must hold one JSON object, got {type(data).__name__}")
    return data


def _read_table(path: Path, columns: tuple[str, ...]) -> pd.DataFrame | None:
    """The table at ``path`` (None when absent); it must have the documented ``columns``."""
    if not path.is_file():
        return None
    try:
        table = pd.read_csv(path)
    except pd.errors.EmptyDataError:
        table = pd.DataFrame(columns=list(columns))
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise PfsmError(f"{str(path)!r} does not parse as CSV: {exc}") from None
    absent = [c for c in columns if c not in table.columns]
    if absent:
        raise PfsmError(
            f"{str(path)!r} lacks the column(s) {', '.join(absent)}; documented columns: "
            f"{', '.join(columns)} (docs/results-format.md)"
        )
    if "cost" in table.columns:
        table["cost"] = pd.to_numeric(table["cost"], errors="coerce")
    return table


def load_run(path: str | Path, approach: str | None = None, repetition: int | None = None) -> RunData:
    """Read one synthesis run directory (``pfsm synth --out RUN``).

    ``approach`` and ``repetition`` default to what the directory's place and configuration say.
    """
    p = Path(path)
    config = _read_json_object(p / layout.CONFIG)
    if approach is None:
        approach = str((config or {}).get("approach", p.parent.name))
    if repetition is None:
        repetition = layout.repetition_of(p.name) or 0
    history = _read_table(p / layout.HISTORY, _HISTORY_COLUMNS)
    if history is not None:
        for c in ("evaluations", "evaluations_submicro_equiv", "best_cost", "wall_seconds"):
            history[c] = pd.to_numeric(history[c], errors="coerce")
    return RunData(
        approach=approach,
        repetition=repetition,
        path=p,
        config=config,
        history=history,
        result=_read_json_object(p / layout.RESULT),
        final_fsm=_read_json_object(p / layout.FINAL_FSM),
    )


def _load_runs(root: Path) -> list[RunData]:
    runs_dir = root / layout.RUNS
    out: list[RunData] = []
    if not runs_dir.is_dir():
        return out
    for adir in sorted(p for p in runs_dir.iterdir() if p.is_dir()):
        reps = []
        for rdir in adir.iterdir():
            k = layout.repetition_of(rdir.name)
            if rdir.is_dir() and k is not None:
                reps.append((k, rdir))
        for k, rdir in sorted(reps):
            out.append(load_run(rdir, adir.name, k))
    return out


def _missing_notes(root: Path, campaign: Mapping[str, Any], approaches: tuple[str, ...],
                   runs: list[RunData], tables: Mapping[str, Any]) -> list[str]:
    notes: list[str] = []
    if not campaign:
        notes.append(f"{layout.CAMPAIGN} is missing: the campaign's settings, seeds and provenance "
                     "are unknown; the report shows the runs and tables that are present.")
    elif not campaign.get("finished"):
        notes.append(f"{layout.CAMPAIGN} records no `finished` time: the campaign was interrupted or "
                     "is still running, so this report shows only the work that had finished.")
    planned = int(campaign.get("repetitions", 0) or 0)
    for a in approaches:
        found = {r.repetition: r for r in runs if r.approach == a}
        reps = sorted(set(range(planned)) | set(found)) if planned else sorted(found)
        not_started = [k for k in reps if k not in found]
        unfinished = [k for k, r in sorted(found.items()) if not r.finished]
        if not found:
            notes.append(f"{a}: no run directory under {layout.RUNS}/{a}/ — this approach has no "
                         "results.")
            continue
        if not_started:
            notes.append(f"{a}: repetition(s) {_ranges(not_started)} of {planned} never started.")
        if unfinished:
            notes.append(
                f"{a}: repetition(s) {_ranges(unfinished)} have no {layout.RESULT} (they did not finish);"
                " their learning curves are drawn up to their last finished iteration, and they are "
                "left out of wall-time and evaluation counts."
            )
    what = {
        "reeval": (layout.REEVAL, "the re-evaluated costs (Fig. 4, summary table)"),
        "fixed_layout": (layout.FIXED_LAYOUT, "the fixed-layout comparison (Fig. 5)"),
        "best": (layout.BEST, "the best controllers, their diagrams and verification"),
        "fixed_arena": (layout.FIXED_LAYOUT_ARENA, "the trajectory pictures' arena"),
    }
    for key, (name, use) in what.items():
        if not tables.get(key):
            notes.append(f"{name} is missing: {use} cannot be shown.")
    if tables.get("best") and tables.get("fixed_arena"):
        for a in [*approaches, REFERENCE]:
            traj = layout.trajectory_file(a)
            if a in tables["best_keys"] and not (root / traj).is_file():
                notes.append(f"{traj} is missing: no trajectory picture for {a}.")
    return notes


def _ranges(ks: list[int]) -> str:
    return ", ".join(str(k) for k in ks)


def load_campaign(path: str | Path) -> CampaignData:
    """Read a campaign directory (``pfsm campaign --out DIR``) as ``docs/results-format.md`` writes it.

    Parameters
    ----------
    path : the campaign directory.

    Returns
    -------
    CampaignData
        What is there; :attr:`CampaignData.missing` says what is not.

    Raises
    ------
    PfsmError
        When ``path`` does not exist, is not a directory, or holds nothing of a campaign; or when
        a file that is present is malformed (the message names it).
    """
    root = Path(path)
    if not root.exists():
        raise PfsmError(f"campaign directory {str(root)!r} does not exist; {CAMPAIGN_LAYOUT}")
    if not root.is_dir():
        raise PfsmError(f"{str(root)!r} is a file, not a campaign directory; {CAMPAIGN_LAYOUT}")
    campaign = _read_json_object(root / layout.CAMPAIGN) or {}
    runs = _load_runs(root)
    reeval = _read_table(root / layout.REEVAL, layout.REEVAL_COLUMNS)
    fixed_layout = _read_table(root / layout.FIXED_LAYOUT, layout.FIXED_LAYOUT_COLUMNS)
    best = _read_json_object(root / layout.BEST) or {}
    fixed_arena = _read_json_object(root / layout.FIXED_LAYOUT_ARENA)
    if not campaign and not runs and reeval is None and fixed_layout is None and not best:
        what = "is empty" if not any(root.iterdir()) else "holds no campaign files"
        if (root / layout.CONFIG).is_file() or (root / layout.HISTORY).is_file():
            what += " (it looks like one synthesis run, `pfsm synth --out`, not a campaign)"
        raise PfsmError(
            f"campaign directory {str(root)!r} {what}: {layout.CAMPAIGN} is missing and there is "
            f"no {layout.RUNS}/ folder; {CAMPAIGN_LAYOUT}"
        )
    approaches = tuple(str(a) for a in campaign.get("approaches", ()) if str(a) != REFERENCE)
    if not approaches:
        seen = [r.approach for r in runs] + [str(a) for a in best if a != REFERENCE]
        approaches = tuple(dict.fromkeys(a for a in seen if a != REFERENCE))
    trajectories: dict[str, pd.DataFrame] = {}
    tdir = root / layout.TRAJECTORIES
    if tdir.is_dir():
        for f in sorted(tdir.glob("*.csv")):
            t = _read_table(f, layout.TRAJECTORY_COLUMNS)
            if t is not None:
                trajectories[f.stem] = t
    notes = _missing_notes(root, campaign, approaches, runs, {
        "reeval": reeval is not None, "fixed_layout": fixed_layout is not None,
        "best": bool(best), "fixed_arena": fixed_arena is not None, "best_keys": set(best),
    })
    return CampaignData(
        root=root,
        campaign=campaign,
        approaches=approaches,
        runs=tuple(runs),
        reeval=reeval,
        fixed_layout=fixed_layout,
        best=best,
        fixed_arena=fixed_arena,
        trajectories=trajectories,
        calibration=_read_json_object(root / layout.CALIBRATION),
        calibration_validation=_read_table(root / layout.CALIBRATION_VALIDATION,
                                           layout.CALIBRATION_VALIDATION_COLUMNS),
        missing=tuple(notes),
        validation=_read_json_object(root / layout.CALIBRATION_VALIDATION_SUMMARY),
        fidelity=_read_fidelity(root / layout.FIDELITY),
    )


def _read_fidelity(path: Path) -> dict[str, Any] | None:
    """:data:`synth.layout.FIDELITY`; its ``fsms`` must be a list of objects with a ``label``."""
    data = _read_json_object(path)
    if data is None:
        return None
    fsms = data.get("fsms")
    if not isinstance(fsms, list) or not all(isinstance(e, dict) and "label" in e for e in fsms):
        raise PfsmError(f"{str(path)!r} must hold `fsms`, a list of objects with a `label` each "
                        "(docs/results-format.md)")
    return data
