"""The parameter file: the one schema its writer (``calibrate``) and its reader (``pfsm.params``)
share.

A parameter file is one JSON object (``docs/cli.md``, "The calibrated parameter file").  The
reader needs :data:`REQUIRED_KEYS`; of the delays it needs :data:`REQUIRED_DELAYS`; every other
key is provenance or evidence (intervals, sample counts, estimators) that reports show and the
model does not read.  The names below are the file's vocabulary: writer and reader use them and
nothing else spells them.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pfsm.errors import InvalidParams
from pfsm.files import atomic_write_text, read_text

__all__ = [
    "SPEEDS",
    "DELAYS",
    "PROBABILITIES",
    "DT_S",
    "INTERVALS",
    "SAMPLES",
    "SOURCES",
    "LOGS",
    "INITIAL",
    "SIGMA_OA_SENSING",
    "RATE_MODEL",
    "SURFACES",
    "REQUIRED_KEYS",
    "REQUIRED_DELAYS",
    "DELAY_MEANINGS",
    "read_param_file",
    "write_param_file",
]

SPEEDS = "speeds"  #: ``{"BB": m/s, "LF": m/s}``, mean speed outside collisions
DELAYS = "delays"  #: seconds (``E_dist_LF`` in metres); ``null`` = never observed to end
PROBABILITIES = "probabilities"  #: ``{behaviour: {"X-Y" or "X-Y@F": p per step of dt_s}}``
DT_S = "dt_s"  #: the microscopic step the probabilities are for
INTERVALS = "intervals"  #: 95 % interval of every speed, delay and probability
SAMPLES = "samples"  #: samples, runs and events behind every estimate
SOURCES = "sources"  #: where every number came from
LOGS = "logs"  #: the logs the file was calibrated from (its provenance tag)
INITIAL = "initial"  #: the runs' start states: ``{"P_i": {floor: p}, "collision": {...}}``
SIGMA_OA_SENSING = "sigma_oa_sensing"  #: mean proximity while an obstacle or wall is sensed
RATE_MODEL = "rate_model"  #: the calibrated rate model (:mod:`pfsm.ratemodel`), when the file has one
SURFACES = "surfaces"  #: the model as a function of the behaviours' parameters (:mod:`pfsm.surfaces`)

REQUIRED_KEYS = (SPEEDS, DELAYS, PROBABILITIES, DT_S)

#: The delays of Table IV the model reads, and what each measures.
DELAY_MEANINGS = {
    "T_OS_NO_BB": "mean time within sensing range of an obstacle under Braitenberg (s)",
    "T_OC_NO_LF": "mean time in collision under light following (s)",
    "T_WF_GF_BB": "mean time to cross the white zone under Braitenberg (s)",
    "T_BF_GF_BB": "mean time to cross a black patch under Braitenberg (s)",
    "E_dist_LF": "mean path length from grey floor to the white zone under light following (m)",
}
REQUIRED_DELAYS = tuple(DELAY_MEANINGS)


def read_param_file(path: str | Path) -> dict[str, Any]:
    """The JSON object of the parameter file at ``path``; :class:`InvalidParams` names the file."""
    p = Path(path)
    if not p.is_file():
        raise InvalidParams(f"parameter file {str(p)!r} does not exist")
    try:
        data = json.loads(read_text(p, what="parameter file", error=InvalidParams))
    except json.JSONDecodeError as exc:
        raise InvalidParams(f"parameter file {str(p)!r} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidParams(f"parameter file {str(p)!r} must hold one JSON object with keys "
                            f"{', '.join(REQUIRED_KEYS)}")
    return data


def write_param_file(path: str | Path, data: dict[str, Any]) -> Path:
    """Write the parameter object ``data`` to ``path`` (whole or not at all)."""
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise InvalidParams(f"a parameter file needs {', '.join(REQUIRED_KEYS)}; "
                            f"missing {', '.join(missing)}")
    return atomic_write_text(path, json.dumps(data, indent=2, allow_nan=False) + "\n",
                             what="parameter file")
