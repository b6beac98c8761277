"""A small generator of logs with known answers (speeds, dwell times, transition rates).

- :func:`straight_passes`: a robot crossing a black patch and an obstacle's sensing ring on a
  straight line at constant speed: the dwell times are chord / speed;
- :func:`light_runs`: straight runs on grey floor into the white zone: the path length is known;
- :func:`markov_runs`: a robot that jumps between fixed poses in the NO, OS and OC states with
  known per-step probabilities, so the transition rates and (censored) dwell times are known.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from pfsm.arena import Arena, Disc

R_ROBOT = 0.07
R_SENSE = 0.09
R_OBS = 0.106
OBSTACLE = Disc(2.5, 1.0, R_OBS)
PATCH = Disc(1.0, 1.0, 0.3)
PASS_Y = 1.2  # offset 0.2 m from both centres: through the sensing ring, clear of collision
ARENA = Arena(width=4.0, height=2.0, obstacles=(OBSTACLE,), black_patches=(PATCH,),
              white_zone=Disc(4.0, 2.0, 0.4), light=(4.3, 2.3))


def chord(radius: float, offset: float) -> float:
    return 2.0 * math.sqrt(radius**2 - offset**2)


#: Exact dwell lengths (metres of path) of a pass at PASS_Y.
OS_CHORD = chord(R_OBS + R_ROBOT + R_SENSE, PASS_Y - OBSTACLE.y)
BF_CHORD = chord(PATCH.r, PASS_Y - PATCH.y)


def straight_passes(n_runs: int, speed: float, dt_log: float, rng: np.random.Generator, *,
                    behavior: str = "BB", x0: tuple[float, float] = (0.3, 0.4),
                    x1: float = 3.2, noise_t: bool = False) -> pd.DataFrame:
    """Runs along ``y = PASS_Y`` from a random ``x`` in ``x0`` to ``x1`` at ``speed``."""
    frames = []
    for r in range(n_runs):
        start = rng.uniform(*x0)
        phase = rng.uniform(0, dt_log)
        duration = (x1 - start) / speed
        t = np.arange(0.0, duration, dt_log) + (phase if noise_t else 0.0)
        t = t[t <= duration]
        t = t - t[0]
        x = start + speed * t
        frames.append(pd.DataFrame({"run": f"p{r}", "t": t, "x": x, "y": PASS_Y,
                                    "theta": 0.0, "behavior": behavior}))
    return pd.concat(frames, ignore_index=True)


WHITE_Y = 1.8
WHITE_ENTRY_X = 4.0 - math.sqrt(0.4**2 - (2.0 - WHITE_Y) ** 2)


def light_runs(n_runs: int, speed: float, dt_log: float, rng: np.random.Generator,
               x0: tuple[float, float] = (0.5, 2.5)) -> tuple[pd.DataFrame, float]:
    """LF runs along ``y = WHITE_Y`` into the white zone; returns the log and the true mean path."""
    frames, paths = [], []
    for r in range(n_runs):
        start = rng.uniform(*x0)
        end = WHITE_ENTRY_X + 0.1
        t = np.arange(0.0, (end - start) / speed, dt_log)
        frames.append(pd.DataFrame({"run": f"l{r}", "t": t, "x": start + speed * t,
                                    "y": WHITE_Y, "theta": 0.0, "behavior": "LF"}))
        paths.append(WHITE_ENTRY_X - start)
    return pd.concat(frames, ignore_index=True), float(np.mean(paths))


#: Poses (x, y) classified NO, OS and OC in :data:`ARENA`.
POSE = {"NO": (2.5, 0.4), "OS": (2.5, 1.0 + R_OBS + R_ROBOT + 0.05),
        "OC": (2.5, 1.0 + R_OBS + R_ROBOT + 0.001)}


def markov_runs(n_runs: int, steps: int, p: dict[str, float], rng: np.random.Generator, *,
                dt: float = 0.1, hold: int = 1, behavior: str = "LF",
                start: str = "NO") -> pd.DataFrame:
    """Runs of a chain over NO/OS/OC with per-step probabilities ``p`` (keys "NO-OS", ...).

    Each step of ``dt`` is logged as ``hold`` samples at the same pose (a log ``hold`` times
    faster than the grid).
    """
    out = {"NO": [("OS", p.get("NO-OS", 0.0))],
           "OS": [("OC", p.get("OS-OC", 0.0)), ("NO", p.get("OS-NO", 0.0))],
           "OC": [("NO", p.get("OC-NO", 0.0))]}
    frames = []
    for r in range(n_runs):
        state = start
        states = []
        for _ in range(steps):
            states.append(state)
            u = rng.random()
            acc = 0.0
            for dest, q in out[state]:
                acc += q
                if u < acc:
                    state = dest
                    break
        xs = np.repeat([POSE[s][0] for s in states], hold)
        ys = np.repeat([POSE[s][1] for s in states], hold)
        t = np.arange(steps * hold) * (dt / hold)
        frames.append(pd.DataFrame({"run": f"m{r}", "t": t, "x": xs, "y": ys, "theta": 0.0,
                                    "behavior": behavior}))
    return pd.concat(frames, ignore_index=True)


def write_log(frame: pd.DataFrame, folder: Path, name: str = "log.csv",
              arena: Arena = ARENA) -> tuple[Path, Path]:
    """Write ``frame`` as a CSV log and :data:`ARENA` as its arena file."""
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / name
    frame.to_csv(log, index=False)
    arena_path = folder / "arena.json"
    arena.to_json(arena_path)
    return log, arena_path
