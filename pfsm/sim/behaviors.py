"""The basic behaviours of Table I on the simulated Khepera IV, and how their parameters map.

Each behaviour turns sensor readings into the two wheel speeds (m/s, before actuator noise and
the ``max_wheel_speed_m_s`` limit).  Parameters are the vector's values in ``[0, 1]``:

**Braitenberg obstacle avoidance** (BB; aggressivity ``a``, distance threshold ``d``)

- cruise speed ``v_c = BB_SPEED_SLOPE * a * V_max`` (0.25: ``a = 0.5`` gives 0.10 m/s, whose
  mean with the slow-downs near obstacles is close to Table V's ``v_BB = 0.08 m/s``);
- ``d`` is a threshold on the normalised infrared value ``x_i = ir_i / 1023``: a sensor reacts
  only above it, with activation ``s_i = sqrt((x_i - d) / (1 - d))`` (the square root makes
  the robot turn away decisively just inside its range instead of cruising along a wall at the
  range's edge).  On the lookup table
  ``d = 0.25`` starts reacting 0.088 m from the rim (Table V's sensor range is 0.09 m); larger
  ``d`` react later (0.5 -> 0.05 m), smaller ones earlier (0.15 -> 0.19 m); below the far value
  ``120 / 1023 = 0.117`` every sensor always reacts;
- left ``L = s_1 + s_2``, right ``R = s_7 + s_6``, front ``F = s_0 + (s_1 + s_7) / 2``;
  turn rate ``omega = BB_TURN_RATE_MAX * clip(BB_TURN_GAIN * (R - L + dir * F), -1, 1)`` where
  ``dir`` is chosen when the front first reacts (away from the more active side, or from the
  brighter diagonal when only the front reacts) and kept until
  the front is free again, so the robot does not dither in front of an obstacle; forward speed
  ``v = v_c * max(0, 1 - BB_SLOW_GAIN * F)``.

**Light following** (LF; aggressivity ``a``, second parameter unused)

- cruise speed ``v_c = LF_SPEED_SLOPE * a * V_max`` (0.5: ``a = 0.5`` gives 0.20 m/s, Table V's
  ``v_LF``);
- the light's bearing ``phi`` in the robot's frame is the direction of ``sum_i L_i u_i`` over
  the 8 ambient readings ``L_i`` and sensor axes ``u_i``; ``omega = LF_TURN_RATE_MAX *
  clip(LF_TURN_GAIN * phi, -1, 1)``, ``v = v_c * max(0, cos phi)`` (turn on the spot when the
  light is behind).  Light following has no obstacle reflex: it bumps into obstacles and walls
  and slides along them (Table IV's collisions under LF).

**Stop** (SP): both wheels at 0.

Wheel speeds are ``v -/+ omega * axle / 2`` (left, right).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pfsm.errors import SimulationError
from pfsm.grammar import State
from pfsm.sim.robot import IR_MAX_VALUE, KHEPERA4, Khepera4

__all__ = [
    "BB_SPEED_SLOPE",
    "BB_TURN_RATE_MAX",
    "BB_TURN_GAIN",
    "BB_SLOW_GAIN",
    "LF_SPEED_SLOPE",
    "LF_TURN_RATE_MAX",
    "LF_TURN_GAIN",
    "BraitenbergGains",
    "LightFollowingGains",
    "braitenberg_gains",
    "light_following_gains",
    "Braitenberg",
    "LightFollowing",
    "Stop",
    "make_behavior",
]

BB_SPEED_SLOPE = 0.25
BB_TURN_RATE_MAX = 4.0  # rad/s
BB_TURN_GAIN = 3.0
BB_SLOW_GAIN = 1.5
LF_SPEED_SLOPE = 0.5
LF_TURN_RATE_MAX = 4.0  # rad/s
LF_TURN_GAIN = 2.0  # per rad of bearing


@dataclass(frozen=True)
class BraitenbergGains:
    """What a Braitenberg parameter pair means on the robot."""

    cruise_speed_m_s: float
    ir_threshold: float  # on ir / 1023
    turn_rate_max_rad_s: float = BB_TURN_RATE_MAX
    turn_gain: float = BB_TURN_GAIN
    slow_gain: float = BB_SLOW_GAIN


@dataclass(frozen=True)
class LightFollowingGains:
    """What a light-following aggressivity means on the robot."""

    cruise_speed_m_s: float
    turn_rate_max_rad_s: float = LF_TURN_RATE_MAX
    turn_gain: float = LF_TURN_GAIN


def _unit(name: str, v: float) -> float:
    v = float(v)
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise SimulationError(f"{name} = {v!r}; allowed: a number in [0, 1]")
    return v


def braitenberg_gains(aggressivity: float, distance_threshold: float,
                      robot: Khepera4 = KHEPERA4) -> BraitenbergGains:
    """Map ``(aggressivity, distance threshold)`` in ``[0, 1]^2`` to Braitenberg gains."""
    a = _unit("aggressivity", aggressivity)
    d = _unit("distance threshold", distance_threshold)
    return BraitenbergGains(BB_SPEED_SLOPE * a * robot.max_speed_m_s, d)


def light_following_gains(aggressivity: float, robot: Khepera4 = KHEPERA4) -> LightFollowingGains:
    """Map an aggressivity in ``[0, 1]`` to light-following gains."""
    a = _unit("aggressivity", aggressivity)
    return LightFollowingGains(LF_SPEED_SLOPE * a * robot.max_speed_m_s)


class Braitenberg:
    """Braitenberg obstacle avoidance; keeps the turn direction chosen in front of an obstacle."""

    short = "BB"
    needs_light = False

    def __init__(self, gains: BraitenbergGains, robot: Khepera4 = KHEPERA4):
        self.gains = gains
        self.half_axle = robot.axle_m / 2
        self._thr = gains.ir_threshold * IR_MAX_VALUE
        self._scale = 1.0 / ((1.0 - gains.ir_threshold) * IR_MAX_VALUE) if gains.ir_threshold < 1 else 0.0
        self.turn_dir = 0.0

    def reset(self) -> None:
        self.turn_dir = 0.0

    def wheels(self, ir: list[float], light: list[float] | None) -> tuple[float, float]:
        sqrt = math.sqrt
        thr = self._thr
        k = self._scale
        # square root: decisive already just above the threshold, so the robot turns away
        # instead of cruising along a wall at the edge of its range
        s0 = sqrt((ir[0] - thr) * k) if ir[0] > thr else 0.0
        s1 = sqrt((ir[1] - thr) * k) if ir[1] > thr else 0.0
        s2 = sqrt((ir[2] - thr) * k) if ir[2] > thr else 0.0
        s6 = sqrt((ir[6] - thr) * k) if ir[6] > thr else 0.0
        s7 = sqrt((ir[7] - thr) * k) if ir[7] > thr else 0.0
        left = s1 + s2
        right = s7 + s6
        front = s0 + 0.5 * (s1 + s7)
        g = self.gains
        if front > 0.0:
            if self.turn_dir == 0.0:
                if right != left:
                    self.turn_dir = 1.0 if right > left else -1.0
                else:  # only the front sensor reacts: away from the brighter diagonal
                    self.turn_dir = 1.0 if ir[7] > ir[1] else -1.0
        else:
            self.turn_dir = 0.0
        u = g.turn_gain * (right - left + self.turn_dir * front)
        u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
        omega = g.turn_rate_max_rad_s * u
        slow = 1.0 - g.slow_gain * front
        v = g.cruise_speed_m_s * (slow if slow > 0.0 else 0.0)
        dv = omega * self.half_axle
        return v - dv, v + dv


class LightFollowing:
    """Steer towards the brightest direction of the ambient light."""

    short = "LF"
    needs_light = True

    def __init__(self, gains: LightFollowingGains, robot: Khepera4 = KHEPERA4):
        self.gains = gains
        self.half_axle = robot.axle_m / 2
        self.ir_cs = tuple((math.cos(a), math.sin(a)) for a in robot.ir_angles_rad)

    def reset(self) -> None:
        pass

    def wheels(self, ir: list[float], light: list[float] | None) -> tuple[float, float]:
        bx = 0.0
        by = 0.0
        for (ca, sa), val in zip(self.ir_cs, light):
            bx += val * ca
            by += val * sa
        phi = math.atan2(by, bx) if (bx != 0.0 or by != 0.0) else 0.0
        g = self.gains
        u = g.turn_gain * phi
        u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
        omega = g.turn_rate_max_rad_s * u
        c = math.cos(phi)
        v = g.cruise_speed_m_s * (c if c > 0.0 else 0.0)
        dv = omega * self.half_axle
        return v - dv, v + dv


class Stop:
    """Both wheels at rest."""

    short = "SP"
    needs_light = False

    def reset(self) -> None:
        pass

    def wheels(self, ir: list[float], light: list[float] | None) -> tuple[float, float]:
        return 0.0, 0.0


def make_behavior(state: State, robot: Khepera4 = KHEPERA4) -> Braitenberg | LightFollowing | Stop:
    """The behaviour object of an FSM state (its behaviour id and parameters)."""
    p = tuple(state.params) + (0.5, 0.5)  # shapes with fewer parameters: 0.5 for the missing
    if state.behavior == 1:
        return Braitenberg(braitenberg_gains(p[0], p[1], robot), robot)
    if state.behavior == 2:
        return LightFollowing(light_following_gains(p[0], robot), robot)
    if state.behavior == 3:
        return Stop()
    raise SimulationError(f"behaviour id {state.behavior} has no simulated implementation")
