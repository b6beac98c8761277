"""Which microscopic model answers when no parameter file is given.

On the built-in scenario the answer is the calibrated file shipped with the package
(:data:`EMBEDDED_PARAMS`: the rate model and its response surfaces, fitted from pymunk by
``pfsm calibrate default``): it predicts the simulated robot far better than the paper's Table IV
prior.  ``model="paper"`` asks for the prior instead, as the paper's own figures used it.  On any
other scenario the embedded file does not apply (it was fitted on the built-in world), so the
prior answers and :attr:`ModelChoice.note` says how to calibrate one.
"""

from __future__ import annotations

__all__ = ["EMBEDDED_PARAMS", "EMBEDDED_NAME", "ModelChoice", "choose_model", "is_builtin_scenario"]

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pfsm.errors import InvalidParams
from pfsm.scenario import DEFAULT_SCENARIO, Scenario

#: The calibrated parameter file of the built-in scenario, shipped in the package.
EMBEDDED_PARAMS = Path(__file__).resolve().parent / "data" / "calibrated.json"
#: How answers name the embedded file's model.
EMBEDDED_NAME = "embedded calibration"
_PRIOR_NAME = "Table IV prior"


def is_builtin_scenario(scenario: Scenario) -> bool:
    """The scenario is the built-in one (a file with the same numbers counts as it)."""
    return scenario == DEFAULT_SCENARIO


@dataclass(frozen=True)
class ModelChoice:
    """The parameter file an answer reads, and how to name it.

    Attributes
    ----------
    file : str or None
        The parameter file to load; None for the paper's prior.
    name : str
        ``embedded calibration``, ``parameter file`` or ``Table IV prior``.
    note : str or None
        One line for stderr when the prior answers only because nothing else applies.
    """

    file: str | None
    name: str
    note: str | None = None

    @property
    def embedded(self) -> bool:
        return self.name == EMBEDDED_NAME

    def to_dict(self, perception: str | None = None) -> dict[str, Any]:
        """``{"name", "source", "perception"}``: the JSON ``model_source`` of every answer."""
        return {"name": self.name, "source": self.file if self.file else "paper (Tables IV and V)",
                "perception": perception}

    def text(self, perception: str | None = None) -> str:
        """One line for a readable answer."""
        what = {"rates": "calibrated rate model", "paper": "Table IV's PFSMs"}.get(perception or "",
                                                                                    "model")
        if self.file is None:
            return "model: the paper's Table IV prior (uncalibrated)"
        where = "embedded file" if self.embedded else "parameter file"
        return f"model: {what} of the {where} {self.file}"


def choose_model(path: str | Path | None, *, scenario: Scenario,
                 model: str | None = None) -> ModelChoice:
    """The file an answer reads: ``path`` when given, else the embedded calibration on the
    built-in scenario (unless ``model == "paper"``), else the paper's prior with a note."""
    if path is not None:
        return ModelChoice(str(path), "parameter file")
    if model == "paper":
        return ModelChoice(None, _PRIOR_NAME)
    if is_builtin_scenario(scenario) and EMBEDDED_PARAMS.is_file():
        return ModelChoice(str(EMBEDDED_PARAMS), EMBEDDED_NAME)
    if model == "rates":
        raise InvalidParams("the rate model needs a parameter file calibrated with it "
                            "(--params P.json); the embedded one fits only the built-in scenario")
    return ModelChoice(None, _PRIOR_NAME,
                       note="pfsm: no --params for this scenario: answering on the paper's Table IV "
                            "prior; calibrate one with `pfsm calibrate --from-sim --scenario F "
                            "-o P.json`")
