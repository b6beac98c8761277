"""Logs in, calibrated microscopic parameters out (``docs/calibration.md``).

- :func:`calibrate_logs` — CSV/Parquet logs of any number of runs -> :class:`CalibrationResult`
  (its ``to_json`` writes the parameter file that ``pfsm cost --params`` loads, ``docs/cli.md``);
- :func:`read_logs` — validation with file, line and run in every message;
- :func:`convert` — SwisTrack ``particles.csv`` + on-board log -> a log;
- :func:`calibrate_from_sim` — simulate controllers in pymunk, log and calibrate;
- :func:`validate` — calibrated chain against pymunk on a panel of FSMs;
- :func:`explain` — per FSM, where the two levels part ways: time curves, time shares per
  cell and the error decomposed over the cells.

The names are imported on first use, so ``import calibrate`` is cheap.
"""

from pfsm.lazy import lazy_exports

_EXPORTS = {
    "calibrate_logs": ".pipeline",
    "calibrate_logset": ".pipeline",
    "calibrate_from_sim": ".fromsim",
    "read_logs": ".logs",
    "LogSet": ".logs",
    "convert": ".swistrack",
    "validate": ".validate",
    "ValidationResult": ".validate",
    "CalibrationResult": ".result",
    "explain": ".explain",
    "ExplainResult": ".explain",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
