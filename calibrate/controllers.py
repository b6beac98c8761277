"""Continuous parts under which an FSM means on the robot what it means on the chain.

The microscopic model knows behaviours and percepts, not their parameters (paper, Sec. III-B):
it is calibrated for one parameter setting per behaviour, and it reads conditions as percepts
(in range = within the sensor range, black/grey/white = the floor under the robot).  On the
simulated robot the same discrete FSM behaves differently with other parameters: with the
grammar's default continuous part (Fig. 2's, slot by slot) a Braitenberg behaviour moved to slot 1
gets Fig. 2's light-following parameters (distance threshold 0: it reacts to the background
infrared and barely moves), and "in range" with threshold 0.35 fires only within 6.5 cm.

:func:`matched_vector` gives every slot its behaviour's calibrated parameters
(:data:`BEHAVIOR_PARAMS`, Fig. 2's values for that behaviour) and every condition the threshold
0.25 (:data:`CONDITION_THRESHOLD`): infrared 0.25 * 1023 = 256, the reading at the 0.09 m sensor
range of the Webots lookup table (250 at 0.09 m); ground bands of +-0.125 around black, grey and
white.  The calibration controllers and the validation panel use it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pfsm.grammar import DEFAULT_SHAPE, MANUAL_VECTOR, FsmShape, join, parse_vector

__all__ = ["BEHAVIOR_PARAMS", "CONDITION_THRESHOLD", "matched_vector"]

#: Behaviour id -> its parameters (Fig. 2: Braitenberg (0.5, 0.25), light following (0.5, 0)).
BEHAVIOR_PARAMS: dict[int, tuple[float, float]] = {
    1: (float(MANUAL_VECTOR[8]), float(MANUAL_VECTOR[9])),
    2: (float(MANUAL_VECTOR[10]), float(MANUAL_VECTOR[11])),
    3: (0.5, 0.0),
}
CONDITION_THRESHOLD = 0.25


def matched_vector(discrete: str | Sequence[float] | np.ndarray,
                   shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """The full vector of a discrete part with the matched continuous part (module docstring)."""
    d = parse_vector(discrete) if isinstance(discrete, str) else np.asarray(discrete, float)
    d = d[: shape.n_discrete]
    behaviours = d[: shape.n_states].astype(int)
    n_bp = shape.n_behavior_params
    a_b = []
    for b in behaviours:
        params = BEHAVIOR_PARAMS.get(int(b), (0.5, 0.5))
        a_b.extend((list(params) + [0.5] * n_bp)[:n_bp])
    n_ac = shape.n_continuous - len(a_b)
    return join(d, np.concatenate([a_b, np.full(n_ac, CONDITION_THRESHOLD)]), shape)
