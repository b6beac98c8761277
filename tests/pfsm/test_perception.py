"""Perceptual PFSMs: Table IV formulas and the structure of Fig. 3."""

import math

import numpy as np
import pytest

from pfsm.params import params_from_scenario
from pfsm.perception import (
    CHOICES,
    P_delay,
    P_geo,
    P_manual_wall,
    T_cross,
    T_reach,
    collision_matrix,
    floor_matrix,
    outflows,
    table_iv,
)
from pfsm.percepts import BF, GF, NO, OC, OS, WC, WF, WS
from pfsm.scenario import DEFAULT_SCENARIO


def test_p_geo_is_eq_4():
    # v W / A g T with round numbers: 0.2 * 0.5 / 0.25 * 0.5 * 0.1 = 0.02
    assert P_geo(0.2, 0.5, 0.25, 0.5, 0.1) == pytest.approx(0.02)
    assert P_geo(0.0, 0.5, 0.25, 0.5, 0.1) == 0.0


def test_p_delay_is_one_over_steps():
    assert P_delay(4.6, 0.1) == pytest.approx(1 / 46)
    assert P_delay(math.inf, 0.1) == 0.0
    assert P_delay(0.05, 0.1) == 1.0  # shorter than a step: certain
    assert T_cross(0.4, 0.08) == pytest.approx(10.0)
    assert T_reach(1.4, 0.2) == pytest.approx(7.0)
    assert T_cross(0.4, 0.0) == math.inf


def test_manual_wall_rule():
    assert P_manual_wall(True) == 1.0 and P_manual_wall(False) == 0.0


def test_table_iv_default_values():
    p = params_from_scenario(DEFAULT_SCENARIO)
    bb, lf = p.by_behavior("BB"), p.by_behavior("LF")
    # Table IV, Braitenberg: P_delay with 2 R_WF / (v T) = 0.8 / 0.008 = 100 steps
    assert bb["WF-GF"] == pytest.approx(0.01)
    assert bb["BF-GF"] == pytest.approx(0.1 * 0.08 / 0.6)
    assert bb["OS-NO"] == bb["WS-NO"] == pytest.approx(0.1 / 4.6)
    assert bb["OS-OC"] == bb["WS-WC"] == 0.0  # footnote v
    # Light following: footnote ii and iii
    assert lf["WF-GF"] == 0.0
    assert lf["GF-WF"] == pytest.approx(0.2 * 0.1 / 1.4)
    assert lf["OC-NO"] == pytest.approx(0.1)
    # footnote vi: never before white, certain on white
    for f in ("GF", "BF"):
        assert lf[f"NO-WS@{f}"] == lf[f"WS-WC@{f}"] == 0.0
    assert lf["NO-WS@WF"] == lf["WS-WC@WF"] == 1.0
    assert lf["WC-NO@WF"] == 0.0
    # stop: nothing changes
    assert all(v == 0.0 for v in p.by_behavior("SP").values())


def test_every_choice_is_used_in_table_iv():
    d = DEFAULT_SCENARIO.derived()
    q = {k: d[k] for k in ("W_S_floor", "A_S_floor", "W_S_obstacles", "A_S_obstacles",
                           "g_BF", "g_WF", "g_OS", "g_OC", "g_WS")}
    q.update(v_BB=0.08, v_LF=0.2, R_BF=0.3, T_OS_NO_BB=4.6, T_OC_NO_LF=1.0, T_WF_GF_BB=10.0,
             T_BF_GF_BB=7.5, E_dist_LF=1.4)
    table = table_iv(q, 0.1)
    rules = {rule for entries in table.values() for _, _, rule in entries.values()}
    for text in CHOICES.values():
        assert text in rules


@pytest.mark.parametrize("b", [1, 2, 3])
def test_matrices_are_stochastic_and_follow_fig_3(b):
    p = params_from_scenario(DEFAULT_SCENARIO)
    F, C = p.floor_matrices[b - 1], p.collision_matrices[b - 1]
    assert np.allclose(F.sum(axis=1), 1) and (F >= 0).all()
    assert np.allclose(C.sum(axis=2), 1) and (C >= 0).all()
    assert F[BF, WF] == F[WF, BF] == 0.0  # no direct black <-> white
    for f in range(3):
        allowed = {(NO, OS), (OS, OC), (NO, WS), (WS, WC), (OC, NO), (OS, NO), (WC, NO), (WS, NO)}
        for c in range(5):
            for c2 in range(5):
                if c != c2 and (c, c2) not in allowed:
                    assert C[f, c, c2] == 0.0, (b, f, c, c2)


def test_stop_is_identity():
    p = params_from_scenario(DEFAULT_SCENARIO)
    assert np.array_equal(p.floor_matrices[2], np.eye(3))
    assert np.array_equal(p.collision_matrices[2], np.broadcast_to(np.eye(5), (3, 5, 5)))


def test_floor_suffix_overrides_and_outflows():
    C = collision_matrix({"NO-OS": 0.1, "NO-OS@WF": 0.3})
    assert C[GF, NO, OS] == 0.1 and C[WF, NO, OS] == 0.3
    F = floor_matrix({"GF-BF": 0.2, "GF-WF": 0.3})
    assert F[GF, GF] == pytest.approx(0.5)
    out = outflows({"NO-OS": 0.7, "NO-WS@WF": 0.6})
    assert out["NO@WF"] == pytest.approx(1.3) and out["NO@GF"] == pytest.approx(0.7)
