"""The microscopic parameter set: sources, the calibration file, and bad input."""

import json

import pytest

from pfsm.errors import InvalidParams
from pfsm.paramfile import REQUIRED_DELAYS
from pfsm.params import (
    MicroParams,
    load_params,
    params_from_dict,
    params_from_scenario,
    scenario_quantities,
)
from pfsm.scenario import DEFAULT_SCENARIO


def calibration(**changes):
    data = {
        "speeds": {"BB": 0.07, "LF": 0.18},
        "delays": {"T_OS_NO_BB": 5.0, "T_OC_NO_LF": 1.5, "T_WF_GF_BB": 9.0,
                   "T_BF_GF_BB": 6.0, "E_dist_LF": 1.2},
        "probabilities": {"BB": {"GF-BF": 0.003}, "LF": {"NO-WS@WF": 0.9}},
        "intervals": {},
        "samples": {},
        "dt_s": 0.1,
        "logs": ["sim.csv"],
    }
    data.update(changes)
    return data


def test_fast_quantities_match_sympy_derived():
    d = DEFAULT_SCENARIO.derived()
    q = scenario_quantities(DEFAULT_SCENARIO)
    assert set(d) == set(q)
    for k in d:
        assert q[k] == pytest.approx(d[k], rel=1e-12, abs=1e-15)
    other = DEFAULT_SCENARIO.with_(obstacle_count=5, sensor_range_m=0.1)
    d2, q2 = other.derived(), scenario_quantities(other)
    assert all(q2[k] == pytest.approx(d2[k], rel=1e-12) for k in d2)


def test_prior_sources():
    p = params_from_scenario(DEFAULT_SCENARIO)
    sources = {pr.source for pr in p.probabilities}
    assert sources <= {"geometry", "paper"}
    assert p.get("BB", "GF-BF").source == "geometry"
    assert p.get("LF", "NO-WS@WF").source == "paper"
    assert p.sigma_oa_sensing == 0.5
    assert sum(p.P_i) == pytest.approx(1.0)
    assert p.P_i[1] == pytest.approx(DEFAULT_SCENARIO.derived()["P_i_BF"])
    assert p.horizon_steps == 1200 and p.dt_s == 0.1


def test_calibration_file_overrides(tmp_path):
    path = tmp_path / "P.json"
    path.write_text(json.dumps(calibration()))
    p = load_params(path, scenario=DEFAULT_SCENARIO)
    assert p.speeds_m_s["BB"] == 0.07
    bb = p.get("BB", "GF-BF")
    assert bb.value == 0.003 and bb.source == "calibrated:sim.csv"
    assert p.get("BB", "OS-NO").value == pytest.approx(0.1 / 5.0)
    assert p.get("BB", "OS-NO").source == "calibrated:sim.csv"
    assert p.get("LF", "NO-WS@WF").value == 0.9
    # the other floors keep the manual rule
    assert p.get("LF", "NO-WS@GF").value == 0.0
    # a plain key replaces every floor's entry
    p2 = params_from_dict(calibration(probabilities={"LF": {"NO-WS": 0.01}}), scenario=DEFAULT_SCENARIO)
    assert p2.get("LF", "NO-WS").value == 0.01 and p2.get("LF", "NO-WS@WF") is None
    assert p2.collision_matrices[1, 2, 0, 3] == 0.01


def test_calibrated_sigma_oa():
    p = params_from_dict(calibration(sigma_oa_sensing=0.3), scenario=DEFAULT_SCENARIO)
    assert p.sigma_oa_sensing == 0.3 and p.sources["sigma_oa_sensing"].startswith("calibrated:")


@pytest.mark.parametrize(
    "data, words",
    [
        ({k: v for k, v in calibration().items() if k != "probabilities"}, "missing key"),
        (calibration(delays={"T_OS_NO_BB": 5.0}), "delays is missing"),
        (calibration(speeds={"BB": 0.1}), "speeds is missing LF"),
        (calibration(probabilities={"BB": {"GF-BF": 1.5}}), "[0, 1]"),
        (calibration(probabilities={"BB": {"GF-BF": -0.1}}), "[0, 1]"),
        (calibration(probabilities={"BB": {"GF-XX": 0.1}}), "unknown transition"),
        (calibration(probabilities={"XX": {"GF-BF": 0.1}}), "behaviour"),
        (calibration(probabilities={"BB": {"GF-BF@WF": 0.1}}), "floor suffix"),
        (calibration(probabilities={"BB": {"NO-OS": 0.7, "NO-WS": 0.6}}), "add up to"),
        (calibration(speeds={"BB": 2.0, "LF": 0.2}), "speeds.BB"),
        (calibration(dt_s=0), "dt_s"),
        (calibration(delays={k: -1 for k in REQUIRED_DELAYS}), "delays."),
        ([1, 2], "one JSON object"),
    ],
)
def test_bad_calibration_data(data, words):
    with pytest.raises(InvalidParams) as err:
        params_from_dict(data, scenario=DEFAULT_SCENARIO)
    assert words in str(err.value)


def test_bad_files(tmp_path):
    with pytest.raises(InvalidParams, match="does not exist"):
        load_params(tmp_path / "nope.json", scenario=DEFAULT_SCENARIO)
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InvalidParams, match="not valid JSON"):
        load_params(bad, scenario=DEFAULT_SCENARIO)


def test_params_validation():
    p = params_from_scenario(DEFAULT_SCENARIO)
    with pytest.raises(InvalidParams, match="sigma_oa_sensing"):
        p.with_(sigma_oa_sensing=1.5)
    with pytest.raises(InvalidParams, match="initial floor"):
        p.with_(P_i=(0.5, 0.5, 0.5))
    with pytest.raises(InvalidParams, match="horizon_steps"):
        p.with_(horizon_steps=0)
    with pytest.raises(InvalidParams, match="add up to"):
        p.with_probability("LF", "NO-OS@WF", 0.5)  # NO-WS@WF is already 1
    q = p.with_probability("BB", "GF-BF", 0.01, "calibrated:x")
    assert q.get("BB", "GF-BF").value == 0.01
    assert isinstance(q, MicroParams)
