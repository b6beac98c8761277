"""Seconds to steps: one rule (nearest whole step, at least one) on every level."""

import pytest

from pfsm.errors import InvalidHorizon, InvalidParams
from pfsm.horizon import check_horizon, control_steps, horizon_steps, resolve_horizon, steps_in
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.robot import KHEPERA4


def test_known_horizons():
    assert horizon_steps(120.0, 0.1) == 1200 == DEFAULT_SCENARIO.horizon_steps
    assert control_steps(120.0, KHEPERA4.control_step_s) == 3750
    assert horizon_steps(30, 0.1) == 300 and horizon_steps(0.05, 0.1) == 1  # half a step rounds up
    assert steps_in(2.5, 1.0) == 3 and steps_in(3.5, 1.0) == 4  # halves round up, never to even


@pytest.mark.parametrize("bad", [0.0, -5.0, float("nan"), float("inf"), "3", True, 0.04])
def test_bad_horizons(bad):
    with pytest.raises(InvalidHorizon, match="horizon"):
        horizon_steps(bad, 0.1)


def test_steps_checks():
    assert check_horizon(5) == 5 and resolve_horizon(1200) == 1200 and resolve_horizon(1200, 7) == 7
    for bad in (0, -1, 2.0, True):
        with pytest.raises(InvalidParams):  # InvalidHorizon is an InvalidParams
            check_horizon(bad)
