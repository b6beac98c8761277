"""synth.fidelity's settings: what a campaign's calibration and validation accept."""

from __future__ import annotations

import pytest

from pfsm.errors import SynthesisError
from synth import CalibrationSettings, CampaignSettings, FidelitySettings


def test_calibration_settings_record_only_their_source():
    assert CalibrationSettings().to_dict() == {"source": "pymunk", "episodes": 20,
                                               "model": "rates", "fallback": False}
    logs = CalibrationSettings(source="logs", logs=["a.csv"], arena="A.json", model="paper")
    assert logs.logs == ("a.csv",)
    assert logs.to_dict() == {"source": "logs", "logs": ["a.csv"], "arena": "A.json",
                              "model": "paper", "fallback": False}
    assert CampaignSettings(calibration=logs).to_dict()["calibration"] == logs.to_dict()
    assert "calibration" not in CampaignSettings().to_dict()  # earlier campaigns unchanged


@pytest.mark.parametrize("kw,match", [
    ({"source": "webots"}, "source"), ({"episodes": 0}, "episodes"),
    ({"episodes": True}, "episodes"), ({"model": "magic"}, "model"),
    ({"source": "logs"}, "at least one log"), ({"logs": ["a.csv"]}, "no logs"),
    ({"arena": "A.json"}, "no logs and no arena"),
])
def test_bad_calibration_settings(kw, match):
    with pytest.raises(SynthesisError, match=match):
        CalibrationSettings(**kw)


@pytest.mark.parametrize("kw,match", [
    ({"panel": -1}, "panel"), ({"episodes": 1}, "episodes"), ({"panel": 1.5}, "panel"),
])
def test_bad_fidelity_settings(kw, match):
    with pytest.raises(SynthesisError, match=match):
        FidelitySettings(**kw)


def test_a_campaign_takes_a_file_or_a_calibration_not_both():
    with pytest.raises(SynthesisError, match="not both"):
        CampaignSettings(params_file="P.json", calibration=CalibrationSettings())
    with pytest.raises(SynthesisError, match="CalibrationSettings"):
        CampaignSettings(calibration={"source": "pymunk"})
