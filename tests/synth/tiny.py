"""Tiny synthesis settings for fast tests: short episodes, small swarms, small budgets."""

from __future__ import annotations

HORIZON_S = 20.0  # pymunk episode and microscopic horizon (200 steps)

BUDGET = {
    "A1": {"full": 32},
    "A2": {"discrete": 16, "continuous": 16},
    "A3": {"discrete": 96, "continuous": 16},
    "A3x": {"screen": 12, "continuous": 16},
    "A4": {"full": 64, "screen": 12, "continuous": 16},
}
PARTICLES = {
    "A1": {"full": 4},
    "A2": {"discrete": 4, "continuous": 4},
    "A3": {"discrete": 8, "continuous": 4},
    "A3x": {"continuous": 4},
    "A4": {"full": 8, "continuous": 4},
}


def tiny(approach: str, **kw) -> dict:
    """Keyword arguments of ``run_approach`` for a run of a few seconds."""
    out = {"budget": BUDGET[approach], "particles": PARTICLES[approach],
           "horizon_s": HORIZON_S, "workers": 1, "progress": False}
    out.update(kw)
    return out
