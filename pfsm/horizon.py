"""Horizons: from seconds to steps, one rule for every level.

The experiment run-time ``T_E`` of eq. 1 is given in seconds; each level counts it in its own
steps.  **Microscopic steps** (``horizon_steps``) are the chain's ``T_muM`` steps (1200 for
120 s of 0.1 s); **control steps** (``control_steps``) are the simulated robot's controller
steps (3750 for 120 s of 32 ms).  Both use :func:`steps_in`: the nearest whole number of
steps, at least one.
"""

from __future__ import annotations

import math

import numpy as np

from pfsm.errors import InvalidHorizon

__all__ = ["steps_in", "horizon_steps", "control_steps", "check_horizon", "resolve_horizon"]


def steps_in(horizon_s: float, step_s: float, *, what: str = "steps") -> int:
    """The number of steps of ``step_s`` seconds in ``horizon_s`` seconds, rounded to nearest.

    Raises :class:`~pfsm.errors.InvalidHorizon` when the horizon is not a finite number of
    seconds > 0 or is shorter than half a step (so it would hold no step at all).
    """
    if isinstance(horizon_s, (bool, np.bool_)) or not isinstance(horizon_s, (int, float, np.number)) \
            or not math.isfinite(horizon_s) or horizon_s <= 0:
        raise InvalidHorizon(f"horizon = {horizon_s!r} s; allowed: a finite number of seconds > 0")
    n = math.floor(float(horizon_s) / float(step_s) + 0.5)
    if n < 1:
        raise InvalidHorizon(
            f"horizon = {horizon_s:g} s holds no {what}; allowed: at least one step of {step_s:g} s"
        )
    return int(n)


def horizon_steps(horizon_s: float, dt_s: float) -> int:
    """Microscopic steps of ``dt_s`` (the chain's ``T_muM``) in ``horizon_s`` seconds."""
    return steps_in(horizon_s, dt_s, what="microscopic step")


def control_steps(horizon_s: float, control_step_s: float) -> int:
    """Controller steps of the simulated robot in ``horizon_s`` seconds."""
    return steps_in(horizon_s, control_step_s, what="control step")


def check_horizon(steps: object) -> int:
    """A horizon already in steps: a positive integer, else :class:`InvalidHorizon`."""
    if isinstance(steps, (bool, np.bool_)) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise InvalidHorizon(f"horizon = {steps!r} steps; allowed: an integer >= 1")
    return int(steps)


def resolve_horizon(default_steps: int, steps: int | None = None) -> int:
    """``steps`` when given, else ``default_steps`` (a parameter set's horizon), checked."""
    return check_horizon(default_steps if steps is None else steps)
