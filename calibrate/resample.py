"""Logs of any sampling rate resampled onto the microscopic step ``dt`` (0.1 s).

The microscopic chain moves in steps of ``T_muM``; its per-step probabilities are only comparable
with a log observed on the same grid.  Each run is put on the grid ``t_k = t_0 + k dt`` (``t_0``
its first sample) by interpolating the pose between the two samples around ``t_k`` (linearly in
``x, y``; ``theta`` unwrapped first) and holding the behaviour of the last sample at or before
``t_k`` (a behaviour is active from the sample that reports it until the next one).  Classifying
the interpolated pose then gives the state the robot was in at ``t_k``, whatever the tracker's or
simulator's rate (faster logs are thinned, slower ones are filled in along straight segments).

Grid points that fall inside a gap of the raw log longer than ``max_gap_s`` (tracker lost the
robot) are marked invalid, and no step touching them is counted.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pfsm.errors import InvalidLog

__all__ = ["resample"]


def _grid(t: np.ndarray, dt: float) -> np.ndarray:
    steps = int(np.floor((t[-1] - t[0]) / dt + 1e-9))
    return t[0] + dt * np.arange(steps + 1)


def resample(samples: pd.DataFrame, dt_s: float = 0.1, *, max_gap_s: float = 1.0) -> pd.DataFrame:
    """Put every run of ``samples`` on the grid of step ``dt_s``.

    Parameters
    ----------
    samples : pandas.DataFrame
        Validated samples (:attr:`calibrate.logs.LogSet.samples`): ``run, t, x, y, theta,
        behavior, arena_key`` with runs contiguous and strictly increasing in ``t``.
    dt_s : float
        Grid step (the microscopic step ``T_muM``).
    max_gap_s : float
        Longest gap between raw samples that is interpolated across.

    Returns
    -------
    pandas.DataFrame
        One row per grid point: ``run, k`` (step index), ``t, x, y, theta, behavior, arena_key,
        source`` and ``valid`` (False inside a raw gap longer than ``max_gap_s``).
    """
    if not (np.isfinite(dt_s) and dt_s > 0):
        raise InvalidLog(f"dt_s = {dt_s!r}; allowed: a finite number > 0")
    if not (np.isfinite(max_gap_s) and max_gap_s > 0):
        raise InvalidLog(f"max_gap_s = {max_gap_s!r}; allowed: a finite number > 0")
    frames = []
    for run, g in samples.groupby("run", sort=False):
        t = g["t"].to_numpy(float)
        tk = _grid(t, dt_s)
        x = np.interp(tk, t, g["x"].to_numpy(float))
        y = np.interp(tk, t, g["y"].to_numpy(float))
        theta = np.interp(tk, t, np.unwrap(g["theta"].to_numpy(float)))
        theta = (theta + np.pi) % (2 * np.pi) - np.pi
        # Index of the last raw sample at or before each grid time (exactness guarded against
        # round-off in t0 + k dt).
        j = np.searchsorted(t, tk + 1e-9 * dt_s, side="right") - 1
        j = np.clip(j, 0, len(t) - 1)
        behavior = g["behavior"].to_numpy()[j]
        nxt = np.minimum(j + 1, len(t) - 1)
        gap = t[nxt] - t[j]
        on_sample = np.abs(tk - t[j]) <= 1e-9 * max(1.0, dt_s)
        valid = (gap <= max_gap_s) | on_sample
        frames.append(pd.DataFrame({
            "run": run,
            "k": np.arange(len(tk)),
            "t": tk,
            "x": x,
            "y": y,
            "theta": theta,
            "behavior": behavior,
            "arena_key": g["arena_key"].iloc[0],
            "source": g["source"].iloc[0],
            "valid": valid,
        }))
    return pd.concat(frames, ignore_index=True)
