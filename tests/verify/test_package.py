"""The package face: ``import verify`` gives the verbs, lazily."""

from __future__ import annotations

import subprocess
import sys

import pytest

import verify
from pfsm.grammar import MANUAL_FSM
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO


def _loaded(code: str) -> str:
    """Which of stormpy, networkx, numpy a fresh interpreter has loaded after ``code``."""
    probe = "; print(sorted(m for m in ('stormpy', 'networkx', 'numpy') if m in sys.modules))"
    return subprocess.run([sys.executable, "-c", "import sys; " + code + probe],
                          capture_output=True, text=True, check=True).stdout.strip()


def test_import_verify_is_cheap():
    assert _loaded("import verify") == "[]"
    # the Storm adapter imports stormpy only to talk to Storm
    assert "stormpy" not in _loaded("import verify; verify.verify_fsm; verify.build_from_chain")


def test_the_verbs_are_the_modules_functions():
    from verify import chain_checks, findings, properties, report, sensitivity, storm, structure

    assert verify.verify is verify.verify_fsm is report.verify_fsm
    assert verify.VerificationResult is report.VerificationResult
    assert verify.structural_findings is structure.structural_findings
    assert verify.Finding is findings.Finding
    assert verify.check_properties is properties.check_properties
    assert verify.sensitivities is sensitivity.sensitivities
    for name in ("build_from_drn", "build_from_prism", "build_dtmc", "build_from_chain", "check",
                 "check_initial"):
        assert getattr(verify, name) is getattr(storm, name)
    assert set(verify.__all__) <= set(dir(verify))
    assert chain_checks.chain_findings  # submodules stay importable next to the lazy names
    with pytest.raises(AttributeError):
        verify.no_such_name  # noqa: B018


def test_verify_runs_what_pfsm_verify_runs():
    res = verify.verify(MANUAL_FSM, params_from_scenario(DEFAULT_SCENARIO))
    assert res.findings == () and res.property("completion").reported > 0.8
