"""Where a run starts: its floor, and what is already in range of the FSM's sensing distance.

The simulator places the robot clear of every obstacle and wall by 0.095 m
(:data:`pfsm.sim.world.START_CLEARANCE_M`), farther than the default threshold's sensing
distance (0.088 m), so at the defaults every start is "nothing in range".  An in-range
threshold below about 0.22 reads farther than that clearance (0.126 m at 0.195, 0.189 m at
0.13), and then a start can already see an obstacle or a wall.  :class:`StartRange` holds, per
start floor, the share of the simulator's starts whose nearest hit along an infrared ray lies
within a distance (and whether it is an obstacle or a wall), over a grid of distances; the
calibration samples it with the start floors (``initial.in_range`` of the parameter file).
"""

from __future__ import annotations

__all__ = ["StartRange", "start_range_from_dict"]

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.percepts import FLOORS, NO, OS, WS


@dataclass(frozen=True, eq=False)
class StartRange:
    """Shares of starts with something in range, per floor, over a grid of distances.

    Attributes
    ----------
    distance_m : ndarray, shape (K,)
        Increasing sensing distances.
    shares : ndarray, shape (2, 3, K)
        ``[k, f, j]``: among starts on floor ``f``, the share whose nearest hit along a ray
        lies within ``distance_m[j]`` and is an obstacle (``k = 0``) or a wall (``k = 1``).
    source : str
    """

    distance_m: np.ndarray = field(repr=False)
    shares: np.ndarray = field(repr=False)
    source: str = ""

    def __post_init__(self) -> None:
        d = np.array(self.distance_m, dtype=float)
        s = np.array(self.shares, dtype=float)
        if d.ndim != 1 or d.size < 2 or not np.isfinite(d).all() or (np.diff(d) <= 0).any() \
                or d[0] < 0:
            raise InvalidParams("initial.in_range.distance_m must be two or more increasing "
                                "distances >= 0 (m)")
        if s.shape != (2, len(FLOORS), d.size) or not np.isfinite(s).all() or (s < 0).any() \
                or (s.sum(axis=0) > 1 + 1e-9).any():
            raise InvalidParams(f"initial.in_range needs OS and WS shares for {', '.join(FLOORS)} "
                                f"at each of the {d.size} distances, in [0, 1], summing to at "
                                "most 1")
        for a in (d, s):
            a.setflags(write=False)
        object.__setattr__(self, "distance_m", d)
        object.__setattr__(self, "shares", s)

    def collision_shares(self, sensing_m: float) -> np.ndarray:
        """``(3, 5)``: ``P(c | f)`` of a start at sensing distance ``sensing_m`` (linear between
        grid distances, held beyond the grid): NO, OS or WS, never a contact."""
        out = np.zeros((len(FLOORS), 5))
        for f in range(len(FLOORS)):
            for k, c in ((0, OS), (1, WS)):
                out[f, c] = float(np.interp(sensing_m, self.distance_m, self.shares[k, f]))
            out[f, NO] = max(0.0, 1.0 - out[f, OS] - out[f, WS])
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"distance_m": self.distance_m.tolist(),
                "OS": {FLOORS[f]: self.shares[0, f].tolist() for f in range(len(FLOORS))},
                "WS": {FLOORS[f]: self.shares[1, f].tolist() for f in range(len(FLOORS))},
                "source": self.source}


def start_range_from_dict(block: Any, *, where: str) -> StartRange:
    """A :class:`StartRange` from the parameter file's ``initial.in_range``."""
    try:
        d = [float(x) for x in block["distance_m"]]
        shares = [[[float(x) for x in block[k][f]] for f in FLOORS] for k in ("OS", "WS")]
    except (KeyError, TypeError, ValueError):
        raise InvalidParams(f"{where}: initial.in_range needs distance_m and OS and WS shares "
                            f"per floor ({', '.join(FLOORS)})") from None
    try:
        return StartRange(np.array(d), np.array(shares), str(block.get("source", ""))
                          if isinstance(block, Mapping) else "")
    except (InvalidParams, ValueError) as exc:
        raise InvalidParams(f"{where}: {exc}") from None
