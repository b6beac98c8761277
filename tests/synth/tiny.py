"""Tiny synthesis settings for fast tests: short episodes, small swarms, small budgets."""

from __future__ import annotations

HORIZON_S = 20.0  # pymunk episode and microscopic horizon (200 steps)
FINAL = 3  # episodes of the final re-evaluation

BUDGET = {
    "A1": {"full": 32},
    "A2": {"discrete": 16, "continuous": 16},
    "A3": {"discrete": 96, "continuous": 16},
    "A3x": {"screen": 12, "continuous": 16},
    "A4": {"full": 64, "screen": 12},
}
PARTICLES = {
    "A1": {"full": 4},
    "A2": {"discrete": 4, "continuous": 4},
    "A3": {"discrete": 8, "continuous": 4},
    "A3x": {"continuous": 4},
    "A4": {"full": 8},
}


def tiny(approach: str, **kw) -> dict:
    """Keyword arguments of ``run_approach`` for a run of a few seconds."""
    out = {"budget": BUDGET[approach], "particles": PARTICLES[approach],
           "horizon_s": HORIZON_S, "workers": 1, "progress": False, "final_episodes": FINAL}
    out.update(kw)
    return out


class Crash(Exception):
    """Raised by :func:`crash_after_saves` to stop a run as a kill would."""


def crash_after_saves(monkeypatch, n: int) -> None:
    """Make the ``n``-th checkpoint save of a run raise :class:`Crash` (after saving)."""
    from synth import approaches

    real_save = approaches._Run.save
    calls = {"n": 0}

    def crashing_save(self, **kw):
        real_save(self, **kw)
        calls["n"] += 1
        if calls["n"] == n:
            raise Crash

    monkeypatch.setattr(approaches._Run, "save", crashing_save)
