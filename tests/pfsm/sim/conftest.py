"""Shared FSMs of the simulator tests: each basic behaviour alone, and the manual FSM."""

from __future__ import annotations

import pytest

from pfsm.grammar import MANUAL_FSM, decode

#: Both slots run the same behaviour, so the FSM is that behaviour alone.
BB_ALONE = decode([1, 1, 1, 0, 0, 0, 0, 0, 0.5, 0.25, 0.5, 0.25, 0, 0, 0, 0])
LF_ALONE = decode([2, 2, 1, 0, 0, 0, 0, 0, 0.5, 0.0, 0.5, 0.0, 0, 0, 0, 0])
SP_ALONE = decode([3, 3, 1, 0, 0, 0, 0, 0, 0.5, 0.0, 0.5, 0.0, 0, 0, 0, 0])


@pytest.fixture
def fsms():
    return {"manual": MANUAL_FSM, "BB": BB_ALONE, "LF": LF_ALONE, "SP": SP_ALONE}
