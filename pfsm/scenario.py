"""The scenario: base quantities of Table V and the quantities derived from them.

Base quantities are fields of the frozen :class:`Scenario` (units in the names).  Derived
quantities (areas, initial floor probabilities, geometric ratios ``g_*``, detection areas and
widths) are never typed in: each has one sympy formula in :data:`DERIVED`, evaluated with numpy,
and carries the value printed in the paper's Table V as ``paper_value`` for comparison.
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidScenario
from pfsm.files import read_text

__all__ = [
    "Scenario",
    "DerivedQuantity",
    "DERIVED",
    "derived",
    "derived_formulas",
    "load_scenario",
    "DEFAULT_SCENARIO",
]


@dataclass(frozen=True)
class Scenario:
    """Base quantities of the paper's scenario (Sec. II, Table V) and of its arena.

    Positions are in the arena frame: origin at the bottom-left corner, y up, metres.  The white
    zone is a quarter disc centred on the top-right corner; the light stands beyond that corner.
    """

    arena_width_m: float = 2.0
    arena_height_m: float = 2.0
    robot_radius_m: float = 0.07  # R_k4
    sensor_range_m: float = 0.09  # R_S
    obstacle_radius_m: float = 0.106  # R_obs
    obstacle_count: int = 7  # N_obs of Table V (the microscopic model's figure)
    obstacle_count_min: int = 5  # the submicroscopic model draws 5..7 per episode
    obstacle_count_max: int = 7
    white_zone_radius_m: float = 0.4  # R_WF
    black_patch_radius_m: float = 0.3  # R_BF
    # Black patch centres: clear of each other, of the walls and of the white zone.
    black_patches_xy_m: tuple[tuple[float, float], ...] = ((0.55, 1.40), (1.35, 0.55))
    light_xy_m: tuple[float, float] = (2.25, 2.25)
    v_LF_m_s: float = 0.2  # mean speed under light following
    v_BB_m_s: float = 0.08  # mean speed under Braitenberg
    T_OS_NO_BB_s: float = 4.6  # mean time within sensing range of an obstacle (BB)
    T_OC_NO_LF_s: float = 1.0  # mean time in collision with an obstacle (LF)
    E_dist_LF_m: float = 1.4  # mean distance to the white zone (Table IV, footnote iii)
    dt_micro_s: float = 0.1  # T_muM
    V_max_m_s: float = 0.81  # Khepera IV top speed (paper, Sec. IV-A)
    horizon_s: float = 120.0  # T_E; the paper does not state one
    name: str = field(default="default", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "black_patches_xy_m", tuple(tuple(map(float, p)) for p in self.black_patches_xy_m)
        )
        object.__setattr__(self, "light_xy_m", tuple(map(float, self.light_xy_m)))
        positive = [
            "arena_width_m", "arena_height_m", "robot_radius_m", "sensor_range_m",
            "obstacle_radius_m", "white_zone_radius_m", "black_patch_radius_m", "v_LF_m_s",
            "v_BB_m_s", "T_OS_NO_BB_s", "T_OC_NO_LF_s", "E_dist_LF_m", "dt_micro_s",
            "V_max_m_s", "horizon_s",
        ]
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise InvalidScenario(f"{name} = {value!r}; allowed: a finite number > 0")
        for name in ("obstacle_count", "obstacle_count_min", "obstacle_count_max"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise InvalidScenario(f"{name} = {value!r}; allowed: an integer >= 0")
        if self.obstacle_count_min > self.obstacle_count_max:
            raise InvalidScenario(
                f"obstacle_count_min = {self.obstacle_count_min} exceeds obstacle_count_max = "
                f"{self.obstacle_count_max}"
            )
        for name in ("v_LF_m_s", "v_BB_m_s"):
            if getattr(self, name) > self.V_max_m_s:
                raise InvalidScenario(
                    f"{name} = {getattr(self, name)} exceeds V_max_m_s = {self.V_max_m_s}"
                )
        if self.dt_micro_s > self.horizon_s:
            raise InvalidScenario(
                f"dt_micro_s = {self.dt_micro_s} is longer than horizon_s = {self.horizon_s}"
            )
        W, H = self.arena_width_m, self.arena_height_m
        if self.white_zone_radius_m >= min(W, H):
            raise InvalidScenario(
                f"white_zone_radius_m = {self.white_zone_radius_m} does not fit the "
                f"{W} x {H} m arena"
            )
        r = self.black_patch_radius_m
        for i, (x, y) in enumerate(self.black_patches_xy_m):
            if not (r <= x <= W - r and r <= y <= H - r):
                raise InvalidScenario(
                    f"black patch {i} at ({x}, {y}) with radius {r} is not inside the "
                    f"{W} x {H} m arena"
                )
            if math.hypot(W - x, H - y) < r + self.white_zone_radius_m:
                raise InvalidScenario(f"black patch {i} at ({x}, {y}) overlaps the white zone")
            for j in range(i):
                xj, yj = self.black_patches_xy_m[j]
                if math.hypot(x - xj, y - yj) < 2 * r:
                    raise InvalidScenario(f"black patches {j} and {i} overlap")
        lx, ly = self.light_xy_m
        if 0 < lx < W and 0 < ly < H and math.hypot(W - lx, H - ly) > self.white_zone_radius_m:
            raise InvalidScenario(
                f"light at ({lx}, {ly}) must stand in or beyond the white corner, not mid-arena"
            )

    # -- derived ---------------------------------------------------------------------------

    @property
    def black_patch_count(self) -> int:
        return len(self.black_patches_xy_m)

    @property
    def horizon_steps(self) -> int:
        """``T_E / T_muM`` microscopic steps (1200 by default)."""
        from pfsm.horizon import horizon_steps

        return horizon_steps(self.horizon_s, self.dt_micro_s)

    def derived(self) -> dict[str, float]:
        """Every derived quantity of :data:`DERIVED`, evaluated for this scenario."""
        return derived(self)

    def base(self) -> dict[str, Any]:
        """The base quantities as a plain dict (JSON-able)."""
        out = asdict(self)
        out["black_patches_xy_m"] = [list(p) for p in self.black_patches_xy_m]
        out["light_xy_m"] = list(self.light_xy_m)
        return out

    def with_(self, **changes: Any) -> Scenario:
        return replace(self, **changes)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "scenario") -> Scenario:
        allowed = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise InvalidScenario(
                f"{source}: unknown key(s) {', '.join(unknown)}; allowed: {', '.join(sorted(allowed))}"
            )
        try:
            return cls(**dict(data))
        except TypeError as exc:
            raise InvalidScenario(f"{source}: {exc}") from None


# --------------------------------------------------------------------------- derived


@dataclass(frozen=True)
class DerivedQuantity:
    """A quantity computed from base ones: its formula, unit, meaning and Table V's figure."""

    name: str
    formula: str  # sympy-parsable, in terms of the symbols of _SYMBOLS and earlier quantities
    unit: str
    description: str
    paper_value: float | None
    note: str = ""


#: Symbols of the base quantities used in the formulas, and the scenario field each reads.
_SYMBOLS = {
    "W": "arena_width_m",
    "H": "arena_height_m",
    "R_k4": "robot_radius_m",
    "R_S": "sensor_range_m",
    "R_obs": "obstacle_radius_m",
    "N_obs": "obstacle_count",
    "R_WF": "white_zone_radius_m",
    "R_BF": "black_patch_radius_m",
    "N_BF": "black_patch_count",
}

DERIVED: tuple[DerivedQuantity, ...] = (
    DerivedQuantity("A_A", "W*H", "m^2", "arena area", 4.0),
    DerivedQuantity("A_WF", "pi*R_WF**2/4", "m^2", "white zone area (quarter disc)", 0.126),
    DerivedQuantity("A_BF", "N_BF*pi*R_BF**2", "m^2", "black floor area", 0.565),
    DerivedQuantity("P_i_WF", "A_WF/A_A", "1", "initial probability of white floor", 0.032,
                    "Table V prints 0.032; the formula gives 0.0314"),
    DerivedQuantity("P_i_BF", "A_BF/A_A", "1", "initial probability of black floor", 0.141),
    DerivedQuantity("P_i_GF", "1 - P_i_BF - P_i_WF", "1", "initial probability of grey floor",
                    0.827),
    DerivedQuantity("A_OS", "N_obs*pi*(R_k4 + R_S + R_obs)**2", "m^2",
                    "area where an obstacle is sensed", 1.54,
                    "the formula gives 1.556 with N_obs = 7"),
    DerivedQuantity("A_OC", "N_obs*pi*(R_k4 + R_obs)**2", "m^2",
                    "area where an obstacle is touched", 0.68),
    DerivedQuantity("g_BF", "A_BF/A_A", "1", "geometric probability of black floor", 0.14),
    DerivedQuantity("g_WF", "A_WF/A_A", "1", "geometric probability of white floor", 0.033),
    DerivedQuantity("g_OS", "A_OS/A_A", "1", "geometric probability of sensing an obstacle", 0.33,
                    "Table V's 0.33 matches 6 obstacles, not its own N_obs = 7 (0.389)"),
    DerivedQuantity("g_OC", "A_OC/A_OS", "1", "probability of touching once sensing", 0.33,
                    "Table V's 0.33 does not follow from its A_OC / A_OS (0.438)"),
    DerivedQuantity("A_WS", "W*H - (W - 2*(R_k4 + R_S))*(H - 2*(R_k4 + R_S))", "m^2",
                    "band along the walls where a wall is sensed", None),
    DerivedQuantity("g_WS", "A_WS/A_A", "1", "geometric probability of sensing a wall", 0.2944),
    DerivedQuantity("A_S_floor", "pi*(R_BF + R_k4)**2", "m^2",
                    "detection area of the smallest floor object (a black patch)", 0.43),
    DerivedQuantity("W_S_floor", "2*(R_BF + R_k4)", "m",
                    "detection width of the smallest floor object", 0.532,
                    "Table V's 0.532 equals the obstacle detection diameter 2(R_k4+R_S+R_obs); "
                    "the width consistent with A_S_floor is 2(R_BF+R_k4) = 0.74"),
    DerivedQuantity("A_S_obstacles", "pi*(R_k4 + R_S + R_obs)**2", "m^2",
                    "detection area of the smallest obstacle", 0.22),
    DerivedQuantity("W_S_obstacles", "2*(R_k4 + R_S + R_obs)", "m",
                    "detection width of the smallest obstacle", 0.14,
                    "Table V's 0.14 is the robot's diameter; the width consistent with "
                    "A_S_obstacles is 2(R_k4+R_S+R_obs) = 0.532"),
)


@cache
def _compiled() -> tuple[tuple[str, Any, tuple[str, ...]], ...]:
    """Parse each formula once with sympy, substitute earlier quantities, lambdify to numpy."""
    import sympy

    symbols = {name: sympy.Symbol(name) for name in _SYMBOLS}
    exprs: dict[str, Any] = {}
    out = []
    for q in DERIVED:
        expr = sympy.sympify(q.formula, locals={**symbols, **{k: v for k, v in exprs.items()}})
        expr = expr.subs({sympy.Symbol(k): v for k, v in exprs.items()})
        exprs[q.name] = expr
        args = tuple(sorted(str(s) for s in expr.free_symbols))
        fn = sympy.lambdify([symbols[a] for a in args], expr, modules="numpy")
        out.append((q.name, fn, args))
    return tuple(out)


def derived_formulas() -> dict[str, Any]:
    """The sympy expression of every derived quantity, in base symbols only."""
    import sympy

    symbols = {name: sympy.Symbol(name) for name in _SYMBOLS}
    exprs: dict[str, Any] = {}
    for q in DERIVED:
        expr = sympy.sympify(q.formula, locals=symbols)
        exprs[q.name] = expr.subs({sympy.Symbol(k): v for k, v in exprs.items()})
    return exprs


def derived(scenario: Scenario) -> dict[str, float]:
    """Evaluate every derived quantity for ``scenario``."""
    return dict(_derived_cached(scenario))


@cache
def _derived_cached(scenario: Scenario) -> tuple[tuple[str, float], ...]:
    values = {sym: float(getattr(scenario, attr)) for sym, attr in _SYMBOLS.items()}
    return tuple(
        (name, float(np.asarray(fn(*(values[a] for a in args))))) for name, fn, args in _compiled()
    )


# --------------------------------------------------------------------------- files


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load a scenario from a TOML or JSON file; ``None`` gives the built-in default."""
    if path is None:
        return DEFAULT_SCENARIO
    p = Path(path)
    if not p.is_file():
        raise InvalidScenario(f"scenario file {str(p)!r} does not exist")
    try:
        if p.suffix.lower() == ".toml":
            data = tomllib.loads(read_text(p, what="scenario file", error=InvalidScenario))
            data = data.get("scenario", data)
        elif p.suffix.lower() == ".json":
            data = json.loads(read_text(p, what="scenario file", error=InvalidScenario))
        else:
            raise InvalidScenario(f"scenario file {str(p)!r}: suffix must be .toml or .json")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise InvalidScenario(f"scenario file {str(p)!r} does not parse: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidScenario(f"scenario file {str(p)!r} must hold a table/object of quantities")
    return Scenario.from_dict(data, source=f"scenario file {str(p)!r}")


DEFAULT_SCENARIO = Scenario()
