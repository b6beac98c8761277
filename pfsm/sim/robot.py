"""The simulated Khepera IV: body, wheels, sensors and noise levels in one frozen object.

Every figure comes from public models of the robot (the Webots and ARGoS Khepera IV models, the
K-Team library; ``docs/submicroscopic-model.md``) unless its comment says it is this project's
choice.  Units are in the names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from pfsm.errors import SimulationError

__all__ = ["Khepera4", "KHEPERA4", "IR_LOOKUP_DISTANCE_M", "IR_LOOKUP_VALUE", "IR_MAX_VALUE"]

#: Webots Khepera4 infrared lookup table: distance from the sensor (m) -> raw value (0..1023).
IR_LOOKUP_DISTANCE_M = (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.07, 0.08, 0.09, 0.10, 0.15, 0.20)
IR_LOOKUP_VALUE = (1023.0, 1010.0, 1000.0, 990.0, 800.0, 500.0, 400.0, 350.0, 280.0, 250.0, 220.0,
                   180.0, 120.0)
IR_MAX_VALUE = 1023.0


@dataclass(frozen=True)
class Khepera4:
    """Parameters of the simulated Khepera IV.

    Angles are counter-clockwise from the robot's heading.  Sensor ``ir<k>`` looks at
    ``ir_angles_rad[k]``: 0 front, 1 front-left (+45 deg), 2 left, 3 rear-left, 4 rear,
    5 rear-right, 6 right, 7 front-right (-45 deg).  Ground sensors are given as
    ``(forward, left)`` offsets from the centre.

    Noise levels (all Gaussian, drawn once per control step and sensor):

    - ``ir_noise_rel``: standard deviation relative to the infrared value (the reference says
      "up to about 10 %": two standard deviations of 5 %);
    - ``ground_noise``: additive, on the normalised grey level (black 0, grey 0.5, white 1);
    - ``light_noise``: additive, on the normalised ambient light reading (0..1);
    - ``wheel_noise_rel``: multiplicative on each commanded wheel speed (a stopped wheel
      stays stopped, so a stopped robot never drifts).
    """

    body_radius_m: float = 0.070
    mass_kg: float = 0.566
    wheel_radius_m: float = 0.021
    axle_m: float = 0.1054
    max_wheel_speed_m_s: float = 0.81  # the paper's top speed; the motors would allow 1.0
    ir_angles_rad: tuple[float, ...] = tuple(k * math.pi / 4 for k in (0, 1, 2, 3, 4, -3, -2, -1))
    ir_max_range_m: float = 0.20  # last entry of the lookup table; farther reads that value
    ground_sensors_xy_m: tuple[tuple[float, float], ...] = (
        (0.062, 0.010), (0.062, -0.010), (0.020, 0.0585), (0.020, -0.0585),
    )
    control_step_s: float = 0.032  # Webots basicTimeStep default
    # pymunk steps per control step: one in free space, more when a contact may begin within
    # the step (penetration at impact is at most speed * step / substeps; see the docs)
    physics_substeps: int = 1
    contact_substeps: int = 4  # at least this many near a contact ...
    contact_step_m: float = 0.002  # ... and enough that one sub-step travels at most this
    ir_noise_rel: float = 0.05
    ground_noise: float = 0.03
    light_noise: float = 0.01
    wheel_noise_rel: float = 0.05
    light_shadow_factor: float = 0.3  # project's choice: diffuse light left behind an obstacle
    friction: float = 0.0  # project's choice: contacts slide, the wheels push the robot along

    def __post_init__(self) -> None:
        positive = ("body_radius_m", "mass_kg", "wheel_radius_m", "axle_m",
                    "max_wheel_speed_m_s", "ir_max_range_m", "control_step_s", "contact_step_m")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise SimulationError(f"Khepera4.{name} = {v!r}; allowed: a finite number > 0")
        for name in ("ir_noise_rel", "ground_noise", "light_noise", "wheel_noise_rel",
                     "friction"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise SimulationError(f"Khepera4.{name} = {v!r}; allowed: a finite number >= 0")
        if not 0.0 <= self.light_shadow_factor <= 1.0:
            raise SimulationError(
                f"Khepera4.light_shadow_factor = {self.light_shadow_factor!r}; allowed: [0, 1]"
            )
        for name in ("physics_substeps", "contact_substeps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise SimulationError(f"Khepera4.{name} = {v!r}; allowed: an integer >= 1")
        if len(self.ir_angles_rad) != 8:
            raise SimulationError(f"Khepera4 needs 8 infrared sensors, got {len(self.ir_angles_rad)}")
        if len(self.ground_sensors_xy_m) != 4:
            raise SimulationError(
                f"Khepera4 needs 4 ground sensors, got {len(self.ground_sensors_xy_m)}"
            )
        object.__setattr__(self, "ir_angles_rad", tuple(float(a) for a in self.ir_angles_rad))
        object.__setattr__(self, "ground_sensors_xy_m",
                           tuple((float(a), float(b)) for a, b in self.ground_sensors_xy_m))

    @property
    def max_speed_m_s(self) -> float:
        """Top speed of the centre (both wheels at their maximum)."""
        return self.max_wheel_speed_m_s

    def with_(self, **changes: Any) -> Khepera4:
        return replace(self, **changes)


KHEPERA4 = Khepera4()
