"""A concrete arena: walls, obstacles, floor patches and the light (the arena JSON of ``docs/cli.md``).

The scenario gives sizes and the fixed floor; an arena adds the obstacles of one episode.  The
pymunk simulator writes arenas, the calibration reads them, and both classify floor colour
through :meth:`Arena.floor_at`, so the two levels agree on what "on black" means.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidArena
from pfsm.files import read_text
from pfsm.percepts import BF, GF, NO, OC, OS, WC, WF, WS
from pfsm.scenario import Scenario

__all__ = ["Disc", "Arena", "load_arena", "default_arena"]


@dataclass(frozen=True)
class Disc:
    """A disc at ``(x, y)`` with radius ``r`` (metres)."""

    x: float
    y: float
    r: float

    def to_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "r": self.r}


@dataclass(frozen=True)
class Arena:
    """One arena: ``width x height`` metres, origin at the bottom-left corner, y up."""

    width: float
    height: float
    obstacles: tuple[Disc, ...]
    black_patches: tuple[Disc, ...]
    white_zone: Disc  # quarter disc: the part of the disc inside the arena
    light: tuple[float, float]

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidArena(f"{name} = {v!r}; allowed: a finite number > 0")
        for kind, discs in (("obstacle", self.obstacles), ("black patch", self.black_patches)):
            for i, d in enumerate(discs):
                if not all(math.isfinite(v) for v in (d.x, d.y, d.r)) or d.r <= 0:
                    raise InvalidArena(f"{kind} {i}: ({d.x}, {d.y}, r={d.r}) is not a valid disc")
                if not (d.r <= d.x <= self.width - d.r and d.r <= d.y <= self.height - d.r):
                    raise InvalidArena(
                        f"{kind} {i} at ({d.x:g}, {d.y:g}) with r = {d.r:g} is not inside the "
                        f"{self.width:g} x {self.height:g} m arena"
                    )
        for i in range(len(self.obstacles)):
            for j in range(i):
                a, b = self.obstacles[i], self.obstacles[j]
                gap = math.hypot(a.x - b.x, a.y - b.y) - a.r - b.r
                if gap < -1e-9:
                    raise InvalidArena(
                        f"obstacles {j} at ({b.x:g}, {b.y:g}) and {i} at ({a.x:g}, {a.y:g}) "
                        f"overlap by {-gap:.3f} m"
                    )

    # -- geometry --------------------------------------------------------------------------

    def floor_at(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Floor colour code (GF, BF, WF) under the point(s) ``(x, y)``."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        out = np.full(np.broadcast(x, y).shape, GF, dtype=np.int8)
        for d in self.black_patches:
            out[(x - d.x) ** 2 + (y - d.y) ** 2 <= d.r**2] = BF
        w = self.white_zone
        out[(x - w.x) ** 2 + (y - w.y) ** 2 <= w.r**2] = WF
        return out

    def wall_distance(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Distance from ``(x, y)`` to the nearest wall."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return np.minimum.reduce([x, self.width - x, y, self.height - y])

    def obstacle_distance(self, x: float | np.ndarray, y: float | np.ndarray) -> np.ndarray:
        """Distance from ``(x, y)`` to the surface of the nearest obstacle (inf if none)."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        best = np.full(np.broadcast(x, y).shape, np.inf)
        for d in self.obstacles:
            best = np.minimum(best, np.hypot(x - d.x, y - d.y) - d.r)
        return best

    def collision_at(self, x: float | np.ndarray, y: float | np.ndarray, *,
                     robot_radius_m: float, sensor_range_m: float,
                     contact_m: float = 0.003) -> np.ndarray:
        """Collision state code (NO, OS, OC, WS, WC) of a robot centred at ``(x, y)``.

        The gap between the robot's rim and the nearest obstacle or wall decides: at most
        ``contact_m`` is a collision, at most ``sensor_range_m`` is sensing.  Obstacle and wall
        events are mutually exclusive (paper, Sec. III-D.2): the nearer one counts.
        """
        gap_obs = self.obstacle_distance(x, y) - robot_radius_m
        gap_wall = self.wall_distance(x, y) - robot_radius_m
        wall_nearer = gap_wall < gap_obs
        gap = np.minimum(gap_obs, gap_wall)
        out = np.full(gap.shape, NO, dtype=np.int8)
        sensing = gap <= sensor_range_m
        touching = gap <= contact_m
        out[sensing & ~wall_nearer] = OS
        out[sensing & wall_nearer] = WS
        out[touching & ~wall_nearer] = OC
        out[touching & wall_nearer] = WC
        return out

    def ray_hits(self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, *,
                 ray_angles_rad: np.ndarray, robot_radius_m: float, max_range_m: float
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Along the robot's infrared rays: the nearest hit and whether it is a wall.

        Each ray starts on the rim at ``theta + angle`` and runs outward; a ray starting inside
        an obstacle hits it at 0.  Vectorised over poses.

        Returns
        -------
        distance : ndarray, shape (N,)
            Distance from the rim to the nearest obstacle or wall along any ray, capped at
            ``max_range_m``.
        wall : ndarray of bool, shape (N,)
            Whether that nearest hit is a wall.
        """
        x, y, theta = (np.asarray(v, dtype=float).reshape(-1) for v in (x, y, theta))
        a = theta[:, None] + np.asarray(ray_angles_rad, dtype=float)[None, :]
        ux, uy = np.cos(a), np.sin(a)
        px, py = x[:, None] + robot_radius_m * ux, y[:, None] + robot_radius_m * uy
        best = np.full(ux.shape, float(max_range_m))
        wall = np.zeros(ux.shape, dtype=bool)
        for d in self.obstacles:
            dx, dy = px - d.x, py - d.y
            b = dx * ux + dy * uy
            cc = dx * dx + dy * dy - d.r * d.r
            disc = b * b - cc
            t = np.where(cc < 0, 0.0, -b - np.sqrt(np.maximum(disc, 0.0)))
            hit = (disc >= 0) & (t >= 0) & (t < best)
            best = np.where(hit, t, best)
            wall &= ~hit
        with np.errstate(divide="ignore", invalid="ignore"):
            for u, pos, edge in ((ux, px, 0.0), (ux, px, self.width), (uy, py, 0.0),
                                 (uy, py, self.height)):
                t = (edge - pos) / u
                t = np.where(((edge == 0.0) & (u < -1e-12)) | ((edge > 0.0) & (u > 1e-12)),
                             np.maximum(t, 0.0), np.inf)
                hit = t < best
                best = np.where(hit, t, best)
                wall |= hit
        i = best.argmin(axis=1)
        rows = np.arange(best.shape[0])
        return best[rows, i], wall[rows, i]

    def collision_seen_at(self, x: np.ndarray, y: np.ndarray, theta: np.ndarray, *,
                          ray_angles_rad: np.ndarray, robot_radius_m: float, sensing_m: float,
                          contact_m: float = 0.003) -> np.ndarray:
        """Collision state code as the robot's infrared ring reports it, vectorised over poses.

        Sensing (OS, WS) is what the controller's "obstacle in range" reads: some ray hits an
        obstacle or a wall within ``sensing_m`` of the rim (the nearest hit says which); a robot
        touching an obstacle or wall (the rim within ``contact_m``) is in collision (OC, WC)
        whatever the rays see.  :meth:`collision_at` is the same by distance in every direction,
        which counts a wall beside or behind the robot that no sensor faces.
        """
        x, y, theta = (np.asarray(v, dtype=float).reshape(-1) for v in (x, y, theta))
        dist, wall = self.ray_hits(x, y, theta, ray_angles_rad=ray_angles_rad,
                                   robot_radius_m=robot_radius_m, max_range_m=2 * sensing_m)
        gap_obs = self.obstacle_distance(x, y) - robot_radius_m
        gap_wall = self.wall_distance(x, y) - robot_radius_m
        out = np.full(x.shape, NO, dtype=np.int8)
        seen = dist <= sensing_m
        out[seen & ~wall] = OS
        out[seen & wall] = WS
        touch_wall = gap_wall <= contact_m
        out[(gap_obs <= contact_m) & ~touch_wall] = OC
        out[touch_wall & ~((gap_obs <= contact_m) & (gap_obs < gap_wall))] = WC
        return out

    def clearance(self, x: float | np.ndarray, y: float | np.ndarray, *,
                  robot_radius_m: float, sensor_range_m: float) -> np.ndarray:
        """Proximity ``sigma_oa = 1 - gap / range`` to the nearest obstacle or wall, 0 out of range.

        This is the project's reading of eq. 1's ``sigma_oa``: proximity, not distance
        (``docs/microscopic-model.md``).
        """
        gap = np.minimum(self.obstacle_distance(x, y), self.wall_distance(x, y)) - robot_radius_m
        prox = 1.0 - np.clip(gap, 0.0, None) / sensor_range_m
        return np.where(gap <= sensor_range_m, np.clip(prox, 0.0, 1.0), 0.0)

    # -- JSON ------------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        return {
            "width": self.width,
            "height": self.height,
            "obstacles": [d.to_dict() for d in self.obstacles],
            "black_patches": [d.to_dict() for d in self.black_patches],
            "white_zone": self.white_zone.to_dict(),
            "light": {"x": self.light[0], "y": self.light[1]},
        }

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "arena") -> Arena:
        try:
            def discs(items: Sequence[Mapping[str, Any]], kind: str) -> tuple[Disc, ...]:
                out = []
                for i, item in enumerate(items):
                    try:
                        out.append(Disc(float(item["x"]), float(item["y"]), float(item["r"])))
                    except (KeyError, TypeError, ValueError):
                        raise InvalidArena(
                            f"{source}: {kind} {i} must be {{\"x\": m, \"y\": m, \"r\": m}}, "
                            f"got {item!r}"
                        ) from None
                return tuple(out)

            wz = data["white_zone"]
            light = data["light"]
            return cls(
                width=float(data["width"]),
                height=float(data["height"]),
                obstacles=discs(data.get("obstacles", []), "obstacle"),
                black_patches=discs(data.get("black_patches", []), "black patch"),
                white_zone=Disc(float(wz["x"]), float(wz["y"]), float(wz["r"])),
                light=(float(light["x"]), float(light["y"])),
            )
        except InvalidArena as exc:
            if str(exc).startswith(source):
                raise
            raise InvalidArena(f"{source}: {exc}") from None
        except KeyError as exc:
            raise InvalidArena(
                f"{source}: missing key {exc}; an arena needs width, height, obstacles, "
                "black_patches, white_zone and light"
            ) from None
        except (TypeError, ValueError) as exc:
            raise InvalidArena(f"{source}: {exc}") from None

    def with_obstacles(self, obstacles: Sequence[Disc]) -> Arena:
        return Arena(self.width, self.height, tuple(obstacles), self.black_patches,
                     self.white_zone, self.light)


def load_arena(path: str | Path) -> Arena:
    """Read an arena JSON file, with errors that name the file."""
    p = Path(path)
    if not p.is_file():
        raise InvalidArena(f"arena file {str(p)!r} does not exist")
    try:
        data = json.loads(read_text(p, what="arena file", error=InvalidArena))
    except json.JSONDecodeError as exc:
        raise InvalidArena(f"arena file {str(p)!r} does not parse: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidArena(f"arena file {str(p)!r} must hold one JSON object")
    return Arena.from_dict(data, source=f"arena file {str(p)!r}")


def default_arena(scenario: Scenario,
                  obstacles: Sequence[Disc] = ()) -> Arena:
    """The scenario's fixed floor and light, with the given obstacles."""
    r = scenario.black_patch_radius_m
    return Arena(
        width=scenario.arena_width_m,
        height=scenario.arena_height_m,
        obstacles=tuple(obstacles),
        black_patches=tuple(Disc(x, y, r) for x, y in scenario.black_patches_xy_m),
        white_zone=Disc(scenario.arena_width_m, scenario.arena_height_m,
                        scenario.white_zone_radius_m),
        light=scenario.light_xy_m,
    )
