"""The package faces: ``synth`` and ``reports`` export their verbs, and importing them is cheap."""

from __future__ import annotations

import subprocess
import sys

import pytest

import reports
import synth


@pytest.mark.parametrize("package", [synth, reports])
def test_every_exported_name_resolves(package):
    for name in package.__all__:
        assert getattr(package, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute"):
        package.not_a_name  # noqa: B018


def test_the_verbs_the_command_line_imports():
    from reports import write_report
    from synth import CampaignSettings, run_approach, run_campaign

    assert run_approach.__module__ == "synth.approaches"
    assert run_campaign.__module__ == CampaignSettings.__module__ == "synth.campaign"
    assert write_report.__module__ == "reports.html"


def test_importing_the_packages_loads_nothing_heavy():
    code = ("import sys, synth, reports; "
            "print(' '.join(m for m in ('numpy', 'pandas', 'matplotlib', 'pymunk', 'dask', "
            "'distributed') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
    code = ("import sys; from synth import run_approach, run_campaign; "
            "print('dask' in sys.modules or 'distributed' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"  # Dask loads only for a scheduler
