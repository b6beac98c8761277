"""The results layout: every name in a run directory and in a campaign directory.

The one home of the file and folder names that the writers (:mod:`synth.rundir`,
:mod:`synth.approaches`, :mod:`synth.campaign`) and the readers (:mod:`reports.load` and the
report's messages) share. What each file holds is ``docs/results-format.md``; the names below are
the ones it lists.

A run directory (``pfsm synth --out RUN``) holds :data:`CONFIG`, :data:`EVALUATIONS`,
:data:`HISTORY`, :data:`CHECKPOINT`, :data:`FINAL_FSM` and :data:`RESULT` (written last). A
campaign directory (``pfsm campaign --out DIR``) holds :data:`CAMPAIGN`, one run directory per
approach and repetition (:func:`run_subdir`), the tables :data:`REEVAL` and :data:`FIXED_LAYOUT`
gathered from the part files under :data:`PARTS`, :data:`BEST`, :data:`FIXED_LAYOUT_ARENA`, one
trajectory per best candidate (:func:`trajectory_file`), and :data:`CALIBRATION` when a parameter
file was used. The main job (``pfsm run``, :mod:`synth.fidelity`) adds the validation of that
file (:data:`CALIBRATION_VALIDATION`, :data:`CALIBRATION_VALIDATION_SUMMARY`) and the
explanations of the best FSMs (:func:`fidelity_part`, gathered into :data:`FIDELITY`).
"""

from __future__ import annotations

__all__ = [
    "CONFIG",
    "EVALUATIONS",
    "HISTORY",
    "CHECKPOINT",
    "RESULT",
    "FINAL_FSM",
    "A4_CALIBRATION",
    "A4_DESIGN",
    "CAMPAIGN",
    "RUNS",
    "REPETITION_PREFIX",
    "REEVAL",
    "FIXED_LAYOUT",
    "BEST",
    "FIXED_LAYOUT_ARENA",
    "TRAJECTORIES",
    "CALIBRATION",
    "CALIBRATION_VALIDATION",
    "CALIBRATION_VALIDATION_SUMMARY",
    "FIDELITY",
    "PARTS",
    "REEVAL_PARTS",
    "FIXED_LAYOUT_PARTS",
    "FIDELITY_PARTS",
    "REFERENCE",
    "REEVAL_COLUMNS",
    "FIXED_LAYOUT_COLUMNS",
    "TRAJECTORY_COLUMNS",
    "CALIBRATION_VALIDATION_COLUMNS",
    "CALIBRATION_VALIDATION_WRITTEN_COLUMNS",
    "run_subdir",
    "repetition_of",
    "trajectory_file",
    "reeval_part",
    "fixed_layout_part",
    "fidelity_part",
]

import re
from pathlib import PurePath

# --------------------------------------------------------------------------- run directory

#: The run's settings and provenance, written when the run starts.
CONFIG = "config.json"
#: One row per evaluation, rewritten after every iteration.
EVALUATIONS = "evaluations.csv"
#: One row per optimiser iteration (best so far), rewritten after every iteration.
HISTORY = "history.csv"
#: The whole state of the run after its last iteration (:mod:`synth.checkpoint`).
CHECKPOINT = "checkpoint.json"
#: The outcome of the run; written last, so its presence means the run finished.
RESULT = "result.json"
#: The final FSM as ``pfsm decode --json`` prints it.
FINAL_FSM = "final_fsm.json"
#: A4 without response surfaces: the parameter file its ``calibrate`` stage wrote.
A4_CALIBRATION = "a4_calibration.json"
#: A4's design points (one JSON file each), so a killed calibration resumes.
A4_DESIGN = "a4_design"

# --------------------------------------------------------------------------- campaign directory

#: The campaign's settings, seeds and provenance; ``finished`` once it is done.
CAMPAIGN = "campaign.json"
#: Folder of the synthesis runs: ``runs/<approach>/rep<k>/``.
RUNS = "runs"
#: Prefix of a repetition's folder under ``runs/<approach>/``.
REPETITION_PREFIX = "rep"
#: Fig. 4: every re-evaluation episode of every final candidate.
REEVAL = "reeval.csv"
#: Fig. 5: the best candidates' episodes on the fixed layout.
FIXED_LAYOUT = "fixed_layout.csv"
#: The best candidate of each approach, with its verification.
BEST = "best.json"
#: The arena (and start) of the fixed layout of Fig. 5.
FIXED_LAYOUT_ARENA = "fixed_layout_arena.json"
#: Folder of one trajectory per best candidate on the fixed layout.
TRAJECTORIES = "trajectories"
#: The parameter file the campaign designs on: calibrated by the campaign (``pfsm run``), or a
#: copy of the one given (``--params``).
CALIBRATION = "calibration.json"
#: The validation of that file against pymunk, one row per panel FSM (``pfsm run``).
CALIBRATION_VALIDATION = "calibration_validation.csv"
#: The validation's settings and every number of it (Spearman, MAE, noise floor); written last.
CALIBRATION_VALIDATION_SUMMARY = "calibration_validation.json"
#: The explanations of the manual FSM and each best FSM gathered: time curves of both levels,
#: predicted microscopic cost against the pymunk cost.
FIDELITY = "fidelity.json"
#: Folder of the units of work that end with an atomic write; a campaign run again skips them.
PARTS = "parts"
#: Sub-folders of :data:`PARTS`: one re-evaluation per file, one fixed-layout unit per file.
REEVAL_PARTS = "reeval"
FIXED_LAYOUT_PARTS = "fixed"
#: Sub-folder of :data:`PARTS`: one explanation per FSM.
FIDELITY_PARTS = "fidelity"

#: Name of the manual FSM of Fig. 2 (the reference) in every campaign table.
REFERENCE = "manual"

# --------------------------------------------------------------------------- campaign tables

REEVAL_COLUMNS = ("approach", "repetition", "variant", "episode", "seed", "cost")
FIXED_LAYOUT_COLUMNS = ("approach", "episode", "seed", "cost")
TRAJECTORY_COLUMNS = ("t", "x", "y", "theta", "behavior", "fsm_state")
#: The columns a calibration validation table needs (what the report's scatter draws) ...
CALIBRATION_VALIDATION_COLUMNS = ("fsm", "micro_cost", "submicro_mean", "submicro_low",
                                  "submicro_high")
#: ... and those the main job writes: the panel FSM's name and vector, its cost under the
#: paper's Table V prior, the episodes' standard deviation and number.
CALIBRATION_VALIDATION_WRITTEN_COLUMNS = ("fsm", "vector", "micro_cost", "micro_cost_table_v",
                                          "submicro_mean", "submicro_low", "submicro_high",
                                          "submicro_std", "episodes")

_TABLE_SUFFIX = ".csv"
_RECORD_SUFFIX = ".json"
_REPETITION = re.compile(rf"^{REPETITION_PREFIX}(\d+)$")


def run_subdir(approach: str, repetition: int) -> PurePath:
    """``runs/<approach>/rep<k>``, relative to the campaign directory."""
    return PurePath(RUNS, approach, f"{REPETITION_PREFIX}{int(repetition)}")


def repetition_of(folder_name: str) -> int | None:
    """The repetition ``k`` of a folder named ``rep<k>``, None for any other name."""
    m = _REPETITION.match(folder_name)
    return int(m.group(1)) if m else None


def trajectory_file(label: str) -> PurePath:
    """``trajectories/<label>.csv``, relative to the campaign directory."""
    return PurePath(TRAJECTORIES, f"{label}{_TABLE_SUFFIX}")


def reeval_part(approach: str, repetition: int, variant: str) -> PurePath:
    """The part file of one re-evaluation (``parts/reeval/<approach>_rep<k>_<variant>.csv``)."""
    return PurePath(PARTS, REEVAL_PARTS,
                    f"{approach}_{REPETITION_PREFIX}{int(repetition)}_{variant}{_TABLE_SUFFIX}")


def fixed_layout_part(label: str) -> PurePath:
    """The part file of one fixed-layout unit (``parts/fixed/<label>.csv``)."""
    return PurePath(PARTS, FIXED_LAYOUT_PARTS, f"{label}{_TABLE_SUFFIX}")


def fidelity_part(label: str) -> PurePath:
    """The part file of one FSM's explanation (``parts/fidelity/<label>.json``)."""
    return PurePath(PARTS, FIDELITY_PARTS, f"{label}{_RECORD_SUFFIX}")
