"""Scenario quantities: Table V, formulas written once, validation, files."""

from __future__ import annotations

import json
import math
from importlib import resources

import pytest

from pfsm.errors import InvalidScenario
from pfsm.scenario import DEFAULT_SCENARIO, DERIVED, Scenario, derived_formulas, load_scenario


def test_default_file_is_the_default_scenario():
    path = resources.files("pfsm") / "data" / "default.toml"
    assert load_scenario(str(path)) == DEFAULT_SCENARIO


def test_derived_values_against_table_v():
    d = DEFAULT_SCENARIO.derived()
    # Closed forms computed here by hand from the base figures.
    assert d["A_WF"] == pytest.approx(math.pi * 0.4**2 / 4)
    assert d["A_BF"] == pytest.approx(2 * math.pi * 0.3**2)
    assert d["A_OS"] == pytest.approx(7 * math.pi * 0.266**2)
    assert d["A_OC"] == pytest.approx(7 * math.pi * 0.176**2)
    assert d["P_i_GF"] == pytest.approx(1 - d["P_i_BF"] - d["P_i_WF"])
    assert d["g_WS"] == pytest.approx((4 - 1.68**2) / 4)
    # Where Table V follows from its own formulas, the printed figures agree to their rounding.
    consistent = ["A_A", "A_WF", "A_BF", "P_i_BF", "P_i_GF", "A_OC", "g_BF", "g_WS", "A_S_floor",
                  "A_S_obstacles"]
    for q in DERIVED:
        if q.name in consistent:
            assert d[q.name] == pytest.approx(q.paper_value, abs=0.006), q.name
    # ... and where it does not, the formula wins and the paper's figure is kept beside it.
    paper = {q.name: q.paper_value for q in DERIVED}
    assert paper["g_OS"] == 0.33 and d["g_OS"] == pytest.approx(0.389, abs=1e-3)
    assert paper["g_OC"] == 0.33 and d["g_OC"] == pytest.approx(0.4378, abs=1e-3)
    # Table V's g_OS is what 6 obstacles give.
    six = DEFAULT_SCENARIO.with_(obstacle_count=6).derived()
    assert six["g_OS"] == pytest.approx(0.33, abs=0.005)


def test_formulas_are_sympy_expressions_in_base_symbols():
    import sympy

    exprs = derived_formulas()
    assert set(exprs) == {q.name for q in DERIVED}
    R_k4, R_obs, N_obs, R_S = sympy.symbols("R_k4 R_obs N_obs R_S")
    assert sympy.simplify(exprs["A_OC"] - N_obs * sympy.pi * (R_k4 + R_obs) ** 2) == 0
    assert sympy.simplify(exprs["g_OC"] - (R_k4 + R_obs) ** 2 / (R_k4 + R_S + R_obs) ** 2) == 0


def test_derived_follow_the_base_quantities():
    big = DEFAULT_SCENARIO.with_(arena_width_m=3.0, arena_height_m=3.0,
                                 black_patches_xy_m=((0.6, 1.4), (1.4, 0.6)),
                                 light_xy_m=(3.25, 3.25))
    assert big.derived()["A_A"] == pytest.approx(9.0)
    assert big.derived()["P_i_BF"] == pytest.approx(2 * math.pi * 0.09 / 9)
    assert DEFAULT_SCENARIO.horizon_steps == 1200


@pytest.mark.parametrize("changes,match", [
    ({"robot_radius_m": -0.07}, "robot_radius_m"),
    ({"horizon_s": 0.0}, "horizon_s"),
    ({"v_LF_m_s": 2.0}, "exceeds V_max"),
    ({"obstacle_count_min": 8}, "obstacle_count_min"),
    ({"white_zone_radius_m": 2.5}, "white_zone_radius_m"),
    ({"black_patches_xy_m": ((0.1, 1.0),)}, "not inside"),
    ({"black_patches_xy_m": ((1.7, 1.7),)}, "overlaps the white zone"),
    ({"black_patches_xy_m": ((0.5, 0.5), (0.8, 0.6))}, "overlap"),
    ({"light_xy_m": (1.0, 1.0)}, "light"),
])
def test_validation(changes, match):
    with pytest.raises(InvalidScenario, match=match):
        DEFAULT_SCENARIO.with_(**changes)


def test_files(tmp_path):
    j = tmp_path / "s.json"
    j.write_text(json.dumps({"obstacle_count": 6, "horizon_s": 60.0}))
    s = load_scenario(j)
    assert s.obstacle_count == 6 and s.horizon_steps == 600
    t = tmp_path / "s.toml"
    t.write_text("[scenario]\nv_BB_m_s = 0.1\n")
    assert load_scenario(t).v_BB_m_s == 0.1
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"obstacle_cnt": 6}))
    with pytest.raises(InvalidScenario, match="obstacle_cnt.*allowed"):
        load_scenario(bad)
    (tmp_path / "broken.toml").write_text("x = = 1")
    with pytest.raises(InvalidScenario, match="does not parse"):
        load_scenario(tmp_path / "broken.toml")
    with pytest.raises(InvalidScenario, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    (tmp_path / "s.txt").write_text("")
    with pytest.raises(InvalidScenario, match="suffix"):
        load_scenario(tmp_path / "s.txt")


def test_scenario_is_frozen():
    with pytest.raises(AttributeError):
        DEFAULT_SCENARIO.horizon_s = 1.0  # type: ignore[misc]
    assert isinstance(Scenario(), Scenario)
