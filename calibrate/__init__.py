"""Logs in, calibrated microscopic parameters out (see ``docs/calibration.md``).

- :func:`calibrate_logs` — CSV/Parquet logs of any number of runs -> :class:`CalibrationResult`
  (its ``to_json`` writes the parameter file of ``cli.md`` that ``pfsm cost --params`` loads);
- :func:`read_logs` — validation with file, line and run in every message;
- :func:`convert` — SwisTrack ``particles.csv`` + on-board log -> a log;
- :func:`calibrate_from_sim` — simulate controllers in pymunk, log and calibrate;
- :func:`validate` — calibrated chain against pymunk on a panel of FSMs;
- :func:`explain` — per FSM, where the two levels part ways: time curves, time shares per
  cell and the error decomposed over the cells.

The simulator is imported only by :func:`calibrate_from_sim`, :func:`validate` and
:func:`explain`.
"""

from calibrate.explain import ExplainResult, explain
from calibrate.fromsim import calibrate_from_sim
from calibrate.logs import LogSet, read_logs
from calibrate.pipeline import calibrate_logs, calibrate_logset
from calibrate.result import CalibrationResult
from calibrate.swistrack import convert
from calibrate.validate import ValidationResult, validate

__all__ = [
    "calibrate_logs",
    "calibrate_logset",
    "calibrate_from_sim",
    "read_logs",
    "LogSet",
    "convert",
    "validate",
    "ValidationResult",
    "explain",
    "ExplainResult",
    "CalibrationResult",
]
