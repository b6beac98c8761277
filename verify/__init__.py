"""Verification of FSM arbitrators: structural findings, PCTL through Storm, sensitivities
(``docs/verification.md``).

The verbs are here::

    import verify
    from pfsm.grammar import MANUAL_FSM
    from pfsm.params import params_from_scenario
    from pfsm.scenario import DEFAULT_SCENARIO

    res = verify.verify(MANUAL_FSM, params_from_scenario(DEFAULT_SCENARIO), sensitivity=True)
    print(res.summary())

``verify`` is :func:`verify.report.verify_fsm`, what ``pfsm verify`` runs.  Names are imported on
first use, so ``import verify`` loads neither networkx nor stormpy (the Storm adapter,
:mod:`verify.storm`, imports stormpy only when it talks to Storm).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

__all__ = [
    "verify",
    "verify_fsm",
    "VerificationResult",
    "structural_findings",
    "Finding",
    "check_properties",
    "sensitivities",
    "build_from_drn",
    "build_from_prism",
    "build_dtmc",
    "build_from_chain",
    "check",
    "check_initial",
    "state_table",
    "witness_paths",
]

#: Public name -> (module, attribute).
_EXPORTS = {
    "verify": ("verify.report", "verify_fsm"),
    "verify_fsm": ("verify.report", "verify_fsm"),
    "VerificationResult": ("verify.report", "VerificationResult"),
    "structural_findings": ("verify.structure", "structural_findings"),
    "Finding": ("verify.findings", "Finding"),
    "check_properties": ("verify.properties", "check_properties"),
    "sensitivities": ("verify.sensitivity", "sensitivities"),
    "build_from_drn": ("verify.storm", "build_from_drn"),
    "build_from_prism": ("verify.storm", "build_from_prism"),
    "build_dtmc": ("verify.storm", "build_dtmc"),
    "build_from_chain": ("verify.storm", "build_from_chain"),
    "check": ("verify.storm", "check"),
    "check_initial": ("verify.storm", "check_initial"),
    "state_table": ("verify.states", "state_table"),
    "witness_paths": ("verify.witness", "witness_paths"),
}


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _EXPORTS[name]
    except KeyError:
        # also how `from verify import storm` learns to import the submodule
        raise AttributeError(f"module 'verify' has no attribute {name!r}") from None
    value = getattr(import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
