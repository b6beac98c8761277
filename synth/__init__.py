"""Automatic design of FSM arbitrators: MDPSO, OCBA, the approaches A1-A3x and campaigns.

The package's verbs and result types, importable from here::

    from synth import run_approach, run_campaign, CampaignSettings

- :func:`run_approach` runs one approach (:data:`APPROACHES`) under a preset (:data:`PRESETS`)
  and returns an :class:`ApproachResult`; :func:`run_campaign` repeats approaches, re-evaluates
  and verifies their winners (:class:`CampaignSettings`, :class:`CampaignResult`); with
  :class:`CalibrationSettings` it first calibrates the parameter file it designs on, with
  :class:`FidelitySettings` it measures that model's fidelity (:mod:`synth.fidelity`);
- :class:`PsoOcba` and :func:`minimize_pso_ocba` minimise any noisy mixed-integer objective over
  a :class:`SearchSpace` (:class:`OptimizeResult`); :func:`ocba_allocation`,
  :func:`ocba_increment` and :func:`sequential_ocba` are the OCBA rule of Chen et al. (2000).

``docs/synthesis.md`` describes the approaches and ``docs/results-format.md`` the directories
they write (names in :mod:`synth.layout`). Names are imported on first use, so ``import synth``
stays cheap: nothing numerical, and neither pymunk nor Dask, is loaded until a verb is used.
"""

from __future__ import annotations

__all__ = [
    "run_approach",
    "ApproachResult",
    "run_campaign",
    "CampaignSettings",
    "CampaignResult",
    "CalibrationSettings",
    "FidelitySettings",
    "APPROACHES",
    "PRESETS",
    "StageSpec",
    "resolve_stages",
    "PsoOcba",
    "PsoOcbaSettings",
    "minimize_pso_ocba",
    "OptimizeResult",
    "IterationRecord",
    "SearchSpace",
    "MdpsoSettings",
    "OcbaSettings",
    "OcbaResult",
    "ocba_allocation",
    "ocba_increment",
    "sequential_ocba",
]

import importlib
from typing import TYPE_CHECKING

# Where each exported name lives; imported by __getattr__ on first access.
_HOMES = {
    "run_approach": "synth.approaches",
    "ApproachResult": "synth.result",
    "run_campaign": "synth.campaign",
    "CampaignSettings": "synth.campaign",
    "CampaignResult": "synth.campaign",
    "CalibrationSettings": "synth.fidelity",
    "FidelitySettings": "synth.fidelity",
    "APPROACHES": "synth.presets",
    "PRESETS": "synth.presets",
    "StageSpec": "synth.presets",
    "resolve_stages": "synth.presets",
    "PsoOcba": "synth.pso_ocba",
    "PsoOcbaSettings": "synth.pso_ocba",
    "minimize_pso_ocba": "synth.pso_ocba",
    "OptimizeResult": "synth.result",
    "IterationRecord": "synth.result",
    "SearchSpace": "synth.space",
    "MdpsoSettings": "synth.mdpso",
    "OcbaSettings": "synth.ocba",
    "OcbaResult": "synth.ocba",
    "ocba_allocation": "synth.ocba",
    "ocba_increment": "synth.ocba",
    "sequential_ocba": "synth.ocba",
}

if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ imports lazily
    from synth.approaches import run_approach
    from synth.campaign import CampaignResult, CampaignSettings, run_campaign
    from synth.fidelity import CalibrationSettings, FidelitySettings
    from synth.mdpso import MdpsoSettings
    from synth.ocba import (
        OcbaResult,
        OcbaSettings,
        ocba_allocation,
        ocba_increment,
        sequential_ocba,
    )
    from synth.presets import APPROACHES, PRESETS, StageSpec, resolve_stages
    from synth.pso_ocba import PsoOcba, PsoOcbaSettings, minimize_pso_ocba
    from synth.result import ApproachResult, IterationRecord, OptimizeResult
    from synth.space import SearchSpace


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'synth' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
