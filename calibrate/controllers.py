"""The continuous part a panel or calibration controller gets from its discrete part.

The microscopic model knows behaviours and percepts, not their parameters: it is calibrated for
one parameter setting per behaviour and reads conditions as percepts.  The grammar's completion
(:func:`pfsm.grammar.complete`) gives every slot its behaviour's defaults and every condition
its kind's default threshold, so a discrete FSM means on the robot what it means on the chain;
``matched`` and ``default`` both name it.  ``fig2-slots`` is the rule before completion went by
behaviour, Fig. 2's continuous part slot by slot (a Braitenberg in slot 1 then gets light
following's distance threshold 0 and barely moves), kept to measure what that rule cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_VECTOR, FsmShape, complete, join, parse_vector

__all__ = ["CONTINUOUS_RULES", "panel_vector"]

CONTINUOUS_RULES = ("matched", "default", "fig2-slots")


def panel_vector(discrete: str | Sequence[float] | np.ndarray, continuous: str = "matched",
                 shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """The full vector of a discrete part under the rule ``continuous`` (module docstring).

    A full vector is returned as it is (validated), whatever the rule.
    """
    if continuous not in CONTINUOUS_RULES:
        raise InvalidParams(f"continuous = {continuous!r}; allowed: {', '.join(CONTINUOUS_RULES)}")
    v = parse_vector(discrete) if isinstance(discrete, str) else np.asarray(discrete, float)
    if continuous == "fig2-slots" and v.size == shape.n_discrete and shape == DEFAULT_SHAPE:
        return join(v, MANUAL_VECTOR[shape.n_discrete:], shape)
    return complete(v, shape)
