"""Shared FSMs of the simulator tests: each basic behaviour alone."""

from __future__ import annotations

from pfsm.grammar import decode

#: Both slots run the same behaviour, so the FSM is that behaviour alone.
BB_ALONE = decode([1, 1, 1, 0, 0, 0, 0, 0, 0.5, 0.25, 0.5, 0.25, 0, 0, 0, 0])
LF_ALONE = decode([2, 2, 1, 0, 0, 0, 0, 0, 0.5, 0.0, 0.5, 0.0, 0, 0, 0, 0])
SP_ALONE = decode([3, 3, 1, 0, 0, 0, 0, 0, 0.5, 0.0, 0.5, 0.0, 0, 0, 0, 0])

