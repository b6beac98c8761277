"""Sensor models of the simulated Khepera IV, in plain Python for speed.

The inner loop runs every 32 ms of simulated time, so the readings avoid numpy (its per-call
overhead exceeds the arithmetic on eight values) and pymunk queries (an analytic ray against a
handful of circles and four walls is cheaper).  :func:`ir_distances_reference` is the slow,
obvious version the tests compare against.

- **Infrared proximity** (8): a ray from each sensor on the rim along its axis, up to
  ``ir_max_range_m``; the distance to the first obstacle or wall goes through the Webots lookup
  table; multiplicative Gaussian noise; clipped to ``0..1023``.
- **Ambient light** (the same 8 receivers): ``I(d) = 1 / (1 + d^2)`` (``d`` in metres from
  the robot's centre to the light) times ``max(0, cos)`` of the angle between the sensor's axis
  and the light, times ``light_shadow_factor`` when the segment centre -> light crosses an
  obstacle; additive noise; clipped to ``[0, 1]``.
- **Ground** (4): the floor's normalised grey level under each sensor (black 0, grey 0.5,
  white 1) with additive noise, clipped to ``[0, 1]``.
"""

from __future__ import annotations

import bisect
import math

from pfsm.arena import Arena
from pfsm.sim.robot import IR_LOOKUP_DISTANCE_M, IR_LOOKUP_VALUE, IR_MAX_VALUE, KHEPERA4, Khepera4

__all__ = [
    "GREY_LEVEL_BLACK",
    "GREY_LEVEL_GREY",
    "GREY_LEVEL_WHITE",
    "ir_value",
    "ir_distance",
    "SensorModel",
    "ir_distances_reference",
]

GREY_LEVEL_BLACK = 0.0
GREY_LEVEL_GREY = 0.5
GREY_LEVEL_WHITE = 1.0

_D = IR_LOOKUP_DISTANCE_M
_V = IR_LOOKUP_VALUE
_SLOPE = tuple((_V[i + 1] - _V[i]) / (_D[i + 1] - _D[i]) for i in range(len(_D) - 1))


def ir_value(distance_m: float) -> float:
    """Noise-free infrared value at ``distance_m`` from the sensor (linear in the lookup table;
    beyond the last entry the last value, as Webots does)."""
    if distance_m <= 0.0:
        return _V[0]
    if distance_m >= _D[-1]:
        return _V[-1]
    i = bisect.bisect_right(_D, distance_m) - 1
    return _V[i] + _SLOPE[i] * (distance_m - _D[i])


def ir_distance(value: float) -> float:
    """The distance at which the noise-free infrared reading is ``value`` (the lookup table
    read backwards; the reading falls with distance): where a threshold on ``ir / 1023`` of
    ``value / 1023`` starts to hold."""
    if value >= _V[0]:
        return 0.0
    if value <= _V[-1]:
        return _D[-1]
    for i in range(len(_D) - 1):
        if _V[i] >= value >= _V[i + 1]:
            return _D[i] + (value - _V[i]) / _SLOPE[i] if _SLOPE[i] else _D[i]
    return _D[-1]


class SensorModel:
    """Readings of one robot in one arena (the arena is fixed for an episode).

    Poses are given as ``x, y`` (m) and the heading's ``cos, sin`` (computed once per step by
    the caller).  Noise arguments are sequences of standard normal draws, one per sensor.
    """

    def __init__(self, arena: Arena, robot: Khepera4 = KHEPERA4):
        self.arena = arena
        self.robot = robot
        self.width = float(arena.width)
        self.height = float(arena.height)
        self.obstacles = tuple((float(d.x), float(d.y), float(d.r)) for d in arena.obstacles)
        self.black = tuple((float(d.x), float(d.y), float(d.r) ** 2) for d in arena.black_patches)
        w = arena.white_zone
        self.white = (float(w.x), float(w.y), float(w.r) ** 2)
        self.light_xy = (float(arena.light[0]), float(arena.light[1]))
        self.r = robot.body_radius_m
        self.range = robot.ir_max_range_m
        self.ir_cs = tuple((math.cos(a), math.sin(a)) for a in robot.ir_angles_rad)
        self.ground_xy = robot.ground_sensors_xy_m
        # An obstacle can only be hit by a ray if its centre is this close to the robot's centre.
        self._near = tuple((ox, oy, orad, (self.r + self.range + orad) ** 2)
                           for ox, oy, orad in self.obstacles)
        self._wall_near = self.r + self.range
        self.gap = math.inf
        # a ground sensor lies within ``reach`` of the centre
        reach = max(math.hypot(fx, fy) for fx, fy in self.ground_xy) + 1e-9
        self._patch_reach = tuple(
            (px, py, (math.sqrt(r2) + reach) ** 2) for px, py, r2 in (*self.black, self.white)
        )

    # -- infrared --------------------------------------------------------------------------

    def ir_distances(self, x: float, y: float, c: float, s: float) -> list[float]:
        """Distance (m) along each sensor's axis from the rim to the first obstacle or wall,
        capped at ``ir_max_range_m``; 0 when the sensor is inside an obstacle.

        Sets :attr:`gap`: the rim's distance to the nearest wall or obstacle (exact whenever
        it is below ``ir_max_range_m``; otherwise some value at least that large).
        """
        rng_ = self.range
        r = self.r
        out = [rng_] * 8
        near = []
        W = self.width
        H = self.height
        # rim gap to the nearest wall or obstacle, exact when below the ray range
        gap = min(x, W - x, y, H - y)
        for ox, oy, orad, lim2 in self._near:
            dx = x - ox
            dy = y - oy
            d2 = dx * dx + dy * dy
            if d2 < lim2:
                near.append((dx, dy, d2, orad * orad))
                d = math.sqrt(d2) - orad
                if d < gap:
                    gap = d
        self.gap = gap - r
        wn = self._wall_near
        walls = x < wn or y < wn or W - x < wn or H - y < wn
        if not near and not walls:
            return out
        for i, (ca, sa) in enumerate(self.ir_cs):
            ux = c * ca - s * sa
            uy = s * ca + c * sa
            best = rng_
            for dx, dy, d2, r2 in near:
                du = dx * ux + dy * uy  # (centre - obstacle) . u; < 0 when the obstacle is ahead
                disc = r2 - (d2 - du * du)
                if disc >= 0.0:
                    t = -du - r - math.sqrt(disc)
                    if t < best:
                        # t < 0 with the far root ahead: the sensor sits inside the obstacle
                        if t < 0.0:
                            if -du - r + math.sqrt(disc) > 0.0:
                                best = 0.0
                        else:
                            best = t
            if walls:
                px = x + r * ux
                py = y + r * uy
                if ux < -1e-12:
                    t = -px / ux
                    if t < best:
                        best = t if t > 0.0 else 0.0
                elif ux > 1e-12:
                    t = (W - px) / ux
                    if t < best:
                        best = t if t > 0.0 else 0.0
                if uy < -1e-12:
                    t = -py / uy
                    if t < best:
                        best = t if t > 0.0 else 0.0
                elif uy > 1e-12:
                    t = (H - py) / uy
                    if t < best:
                        best = t if t > 0.0 else 0.0
            out[i] = best
        return out

    def ir(self, x: float, y: float, c: float, s: float, noise: list[float]) -> list[float]:
        """Raw infrared values (0..1023), one per sensor, with multiplicative noise."""
        k = self.robot.ir_noise_rel
        far = _V[-1]
        rng_ = self.range
        out = []
        for d, n in zip(self.ir_distances(x, y, c, s), noise):
            # most sensors see nothing: skip the table look-up then
            v = (far if d >= rng_ else ir_value(d)) * (1.0 + k * n)
            out.append(0.0 if v < 0.0 else (IR_MAX_VALUE if v > IR_MAX_VALUE else v))
        return out

    # -- floor -----------------------------------------------------------------------------

    def grey_level(self, x: float, y: float) -> float:
        """Noise-free grey level of the floor at ``(x, y)`` (the order of ``Arena.floor_at``:
        the white zone wins over black)."""
        wx, wy, wr2 = self.white
        if (x - wx) ** 2 + (y - wy) ** 2 <= wr2:
            return GREY_LEVEL_WHITE
        for bx, by, br2 in self.black:
            if (x - bx) ** 2 + (y - by) ** 2 <= br2:
                return GREY_LEVEL_BLACK
        return GREY_LEVEL_GREY

    def ground(self, x: float, y: float, c: float, s: float, noise: list[float]) -> list[float]:
        """Normalised grey levels under the four ground sensors, with additive noise."""
        k = self.robot.ground_noise
        out = []
        if self._far_from_patches(x, y):
            for n in noise:
                g = GREY_LEVEL_GREY + k * n
                out.append(0.0 if g < 0.0 else (1.0 if g > 1.0 else g))
            return out
        for (fx, fy), n in zip(self.ground_xy, noise):
            g = self.grey_level(x + c * fx - s * fy, y + s * fx + c * fy) + k * n
            out.append(0.0 if g < 0.0 else (1.0 if g > 1.0 else g))
        return out

    def _far_from_patches(self, x: float, y: float) -> bool:
        """True when no ground sensor can be over a black patch or the white zone."""
        for px, py, lim2 in self._patch_reach:
            if (x - px) ** 2 + (y - py) ** 2 <= lim2:
                return False
        return True

    # -- light -----------------------------------------------------------------------------

    def shadowed(self, x: float, y: float) -> bool:
        """Whether the segment from ``(x, y)`` to the light crosses an obstacle."""
        lx, ly = self.light_xy
        ex = lx - x
        ey = ly - y
        L2 = ex * ex + ey * ey
        for ox, oy, orad in self.obstacles:
            px = ox - x
            py = oy - y
            t = (px * ex + py * ey) / L2
            if t <= 0.0:
                continue
            if t > 1.0:
                t = 1.0
            qx = px - t * ex
            qy = py - t * ey
            if qx * qx + qy * qy < orad * orad:
                return True
        return False

    def light(self, x: float, y: float, c: float, s: float, noise: list[float]) -> list[float]:
        """Ambient light readings in ``[0, 1]``, one per infrared receiver."""
        lx, ly = self.light_xy
        ex = lx - x
        ey = ly - y
        d = math.hypot(ex, ey)
        intensity = 1.0 / (1.0 + d * d)
        if self.shadowed(x, y):
            intensity *= self.robot.light_shadow_factor
        # the light's direction in the robot's frame
        bx = (c * ex + s * ey) / d
        by = (-s * ex + c * ey) / d
        k = self.robot.light_noise
        out = []
        for (ca, sa), n in zip(self.ir_cs, noise):
            cos_ = ca * bx + sa * by
            v = (intensity * cos_ if cos_ > 0.0 else 0.0) + k * n
            out.append(0.0 if v < 0.0 else (1.0 if v > 1.0 else v))
        return out


def ir_distances_reference(arena: Arena, robot: Khepera4, x: float, y: float,
                           theta: float, *, samples: int = 4001) -> list[float]:
    """Slow reference: march each ray in ``samples`` steps and return the first blocked
    distance (resolution ``ir_max_range_m / (samples - 1)``)."""
    out = []
    for a in robot.ir_angles_rad:
        ux, uy = math.cos(theta + a), math.sin(theta + a)
        px, py = x + robot.body_radius_m * ux, y + robot.body_radius_m * uy
        hit = robot.ir_max_range_m
        for j in range(samples):
            t = robot.ir_max_range_m * j / (samples - 1)
            qx, qy = px + t * ux, py + t * uy
            blocked = not (0.0 <= qx <= arena.width and 0.0 <= qy <= arena.height) or any(
                math.hypot(qx - d.x, qy - d.y) <= d.r for d in arena.obstacles
            )
            if blocked:
                hit = t
                break
        out.append(hit)
    return out
