"""The microscopic parameter set: every per-step probability with its value and its source.

A :class:`MicroParams` holds, per behaviour, the probabilities of the two perceptual PFSMs
(:mod:`pfsm.perception`), the mean speeds, the initial floor probabilities, the proximity while
sensing (``sigma_oa`` in OS and WS) and the step ``dt_s``.  Each number records where it came
from: ``geometry`` (eq. 4 / Table V geometry), ``paper`` (a figure or rule the paper states) or
``calibrated:<log>`` (a parameter file, :mod:`pfsm.paramfile` and ``docs/cli.md``).

Build one with :func:`params_from_scenario` (the analytic prior) or :func:`load_params` (a
calibration file over that prior).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pfsm import paramfile as pf
from pfsm.errors import InvalidParams
from pfsm.grammar import BEHAVIORS
from pfsm.horizon import horizon_steps as micro_horizon_steps
from pfsm.paramfile import REQUIRED_DELAYS, REQUIRED_KEYS, read_param_file
from pfsm.perception import (
    COLLISION_TRANSITIONS,
    FLOOR_DEPENDENT,
    TRANSITIONS,
    collision_matrix,
    floor_matrix,
    outflows,
    table_iv,
)
from pfsm.percepts import FLOORS, PAPER_SPACE, PerceptSpace
from pfsm.ratemodel import RateModel
from pfsm.scenario import Scenario

__all__ = [
    "MODELS",
    "Probability",
    "MicroParams",
    "BEHAVIOR_SHORTS",
    "scenario_quantities",
    "params_from_scenario",
    "load_params",
    "params_from_dict",
    "DEFAULT_SIGMA_OA_SENSING",
]

#: Behaviours in id order (Table I): index ``b - 1`` of every per-behaviour array.
BEHAVIOR_SHORTS = tuple(BEHAVIORS[i].short for i in BEHAVIORS.ids)
#: The perceptual models by name: Table IV's PFSMs, or a calibrated rate model.
MODELS = ("paper", "rates")
#: Proximity ``sigma_oa`` while sensing (OS, WS): half the sensor range by default.
DEFAULT_SIGMA_OA_SENSING = 0.5
_SOURCES = ("geometry", "paper")


def _valid_source(source: str) -> bool:
    return source in _SOURCES or (source.startswith("calibrated:") and len(source) > 11)


@dataclass(frozen=True)
class Probability:
    """One per-step probability ``P^behavior_key`` with its value, source and rule.

    ``key`` is a transition of Table IV, ``"X-Y"``, or for a collision probability that differs
    per floor ``"X-Y@F"`` with ``F`` in GF, BF, WF.
    """

    behavior: str
    key: str
    value: float
    source: str
    rule: str = ""

    def __post_init__(self) -> None:
        if self.behavior not in BEHAVIOR_SHORTS:
            raise InvalidParams(
                f"behaviour {self.behavior!r}; allowed: {', '.join(BEHAVIOR_SHORTS)}"
            )
        _check_key(self.behavior, self.key)
        v = self.value
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                or not 0.0 <= v <= 1.0:
            raise InvalidParams(
                f"probability {self.behavior} {self.key} = {v!r}; allowed: a number in [0, 1]"
            )
        if not _valid_source(self.source):
            raise InvalidParams(
                f"probability {self.behavior} {self.key}: source {self.source!r}; allowed: "
                "geometry, paper, calibrated:<log>"
            )


def _check_key(behavior: str, key: str) -> None:
    name, _, floor = key.partition("@")
    if name not in TRANSITIONS:
        raise InvalidParams(
            f"probability {behavior} {key!r}: unknown transition; allowed: "
            f"{', '.join(TRANSITIONS)} (collision ones may end in @GF, @BF or @WF)"
        )
    if floor and (name not in FLOOR_DEPENDENT or floor not in FLOORS):
        raise InvalidParams(
            f"probability {behavior} {key!r}: a floor suffix is allowed only on collision "
            f"transitions ({', '.join(COLLISION_TRANSITIONS)}) and must be @GF, @BF or @WF"
        )


@dataclass(frozen=True, eq=False)  # hashable by identity: the dict fields are not hashable
class MicroParams:
    """Every number the microscopic model needs, each with its source.

    Attributes
    ----------
    probabilities : every per-step probability (:class:`Probability`); a missing one is 0.
    speeds_m_s : ``{"BB": v, "LF": v, "SP": 0}`` mean speeds ``v^B`` (sigma_mv = v / V_max).
    P_i : initial floor probabilities, ``(P_i_GF, P_i_BF, P_i_WF)`` in floor-code order.
    sigma_oa_sensing : proximity ``sigma_oa`` while sensing (OS, WS), in [0, 1].
    V_max_m_s, dt_s : top speed and microscopic step.
    horizon_steps : default horizon ``T`` (steps) of the expected cost.
    sources : source of every non-probability number (speeds, P_i, sigma_oa_sensing, dt_s).
    rates : a calibrated rate model (:mod:`pfsm.ratemodel`) that replaces the Table IV PFSMs
        (``model == "rates"``), or None for the paper's model (``model == "paper"``).
    guards : what the FSM's conditions read at their own thresholds
        (:class:`pfsm.guards.GuardSemantics`, set for one FSM's continuous part by
        :mod:`pfsm.surfaces`), or None for Table II at its default thresholds.
    start_range : what a start already has in range, per floor and sensing distance
        (:class:`pfsm.start.StartRange`, the file's ``initial.in_range``), read by the rate
        model at the guards' sensing distance; None: every start has nothing in range.
    slots : per FSM slot, the parameters that slot's behaviour steps by when two slots of one
        behaviour run with different parameters (:func:`pfsm.surfaces.specialise`; None in an
        entry: these parameters); None: every slot steps by these.
    """

    probabilities: tuple[Probability, ...]
    speeds_m_s: Mapping[str, float]
    P_i: tuple[float, float, float]
    sigma_oa_sensing: float = DEFAULT_SIGMA_OA_SENSING
    V_max_m_s: float = 0.81
    dt_s: float = 0.1
    horizon_steps: int = 1200
    sources: Mapping[str, str] = field(default_factory=dict)
    name: str = "geometry"
    rates: RateModel | None = None
    guards: Any = None
    start_range: Any = None
    slots: tuple | None = None

    def __post_init__(self) -> None:
        seen = set()
        for p in self.probabilities:
            if (p.behavior, p.key) in seen:
                raise InvalidParams(f"probability {p.behavior} {p.key} is given twice")
            seen.add((p.behavior, p.key))
        for name in ("V_max_m_s", "dt_s"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise InvalidParams(f"{name} = {v!r}; allowed: a finite number > 0")
        if isinstance(self.horizon_steps, bool) or not isinstance(self.horizon_steps, int) \
                or self.horizon_steps < 1:
            raise InvalidParams(f"horizon_steps = {self.horizon_steps!r}; allowed: an integer >= 1")
        for b in BEHAVIOR_SHORTS:
            v = self.speeds_m_s.get(b)
            if v is None or isinstance(v, bool) or not isinstance(v, (int, float)) \
                    or not math.isfinite(v) or not 0 <= v <= self.V_max_m_s:
                raise InvalidParams(
                    f"speed of {b} = {v!r}; allowed: a number in [0, V_max = {self.V_max_m_s}] m/s"
                )
        if len(self.P_i) != 3 or any(not (0 <= x <= 1) for x in self.P_i) \
                or abs(sum(self.P_i) - 1) > 1e-9:
            raise InvalidParams(
                f"initial floor probabilities (GF, BF, WF) = {self.P_i!r}; allowed: three "
                "numbers in [0, 1] summing to 1"
            )
        s = self.sigma_oa_sensing
        if not isinstance(s, (int, float)) or not math.isfinite(s) or not 0 <= s <= 1:
            raise InvalidParams(f"sigma_oa_sensing = {s!r}; allowed: a number in [0, 1]")
        for b in BEHAVIOR_SHORTS:
            for state, total in outflows(self.by_behavior(b)).items():
                if total > 1.0 + 1e-12:
                    raise InvalidParams(
                        f"behaviour {b}: the probabilities leaving {state} add up to "
                        f"{total:.6g} > 1 in one step; allowed: at most 1"
                    )

    # -- access ----------------------------------------------------------------------------

    @property
    def model(self) -> str:
        """``"paper"`` (Table IV's PFSMs) or ``"rates"`` (a calibrated :class:`RateModel`)."""
        return "paper" if self.rates is None else "rates"

    @property
    def space(self) -> PerceptSpace:
        """The percepts the model moves between (the paper's 30, or the rate model's)."""
        return PAPER_SPACE if self.rates is None else self.rates.space

    def by_behavior(self, behavior: str) -> dict[str, float]:
        """``{key: value}`` of one behaviour (``"BB"``, ``"LF"``, ``"SP"``)."""
        return {p.key: float(p.value) for p in self.probabilities if p.behavior == behavior}

    def get(self, behavior: str, key: str) -> Probability | None:
        for p in self.probabilities:
            if p.behavior == behavior and p.key == key:
                return p
        return None

    @cached_property
    def floor_matrices(self) -> np.ndarray:
        """``(3, 3, 3)``: ``[b - 1, f, f']`` floor PFSM of behaviour id ``b``."""
        out = np.stack([floor_matrix(self.by_behavior(b)) for b in BEHAVIOR_SHORTS])
        out.setflags(write=False)
        return out

    @cached_property
    def collision_matrices(self) -> np.ndarray:
        """``(3, 3, 5, 5)``: ``[b - 1, f, c, c']`` collision PFSM of behaviour id ``b`` on floor ``f``."""
        out = np.stack([collision_matrix(self.by_behavior(b)) for b in BEHAVIOR_SHORTS])
        out.setflags(write=False)
        return out

    @cached_property
    def speed_array(self) -> np.ndarray:
        """``(3,)`` mean speed ``v^b`` by behaviour index ``b - 1``."""
        return np.array([float(self.speeds_m_s[b]) for b in BEHAVIOR_SHORTS])

    def with_(self, **changes: Any) -> MicroParams:
        return replace(self, **changes)

    def with_probability(self, behavior: str, key: str, value: float,
                         source: str = "paper", rule: str = "") -> MicroParams:
        """A copy with one probability set (floor-dependent copies of the key are replaced)."""
        name = key.partition("@")[0]
        kept = tuple(
            p for p in self.probabilities
            if not (p.behavior == behavior and (p.key == key or ("@" not in key and
                                                                 p.key.startswith(name + "@"))))
        )
        return replace(self, probabilities=kept + (Probability(behavior, key, value, source, rule),))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able table of every number and its source (for reports and ``--json``)."""
        return {
            "name": self.name,
            "dt_s": self.dt_s,
            "V_max_m_s": self.V_max_m_s,
            "horizon_steps": self.horizon_steps,
            "speeds": dict(self.speeds_m_s),
            "P_i": dict(zip(FLOORS, self.P_i)),
            "sigma_oa_sensing": self.sigma_oa_sensing,
            "sources": dict(self.sources),
            "probabilities": [
                {"behavior": p.behavior, "key": p.key, "value": p.value, "source": p.source,
                 "rule": p.rule}
                for p in self.probabilities
            ],
        }


# --------------------------------------------------------------------------- prior


def scenario_quantities(scenario: Scenario) -> dict[str, float]:
    """The derived quantities of :data:`pfsm.scenario.DERIVED`, evaluated without sympy.

    The formulas are the scenario's own (written once there); they are plain arithmetic in
    ``pi`` and the base symbols, so Python evaluates them directly.  This keeps the start-up of
    ``pfsm cost`` and ``pfsm rank`` free of the sympy import (about 0.6 s); a test checks the
    values against :func:`pfsm.scenario.derived`.
    """
    return dict(_quantities_cached(scenario))


_QUANTITY_CACHE: dict[Scenario, tuple[tuple[str, float], ...]] = {}


def _quantities_cached(scenario: Scenario) -> tuple[tuple[str, float], ...]:
    hit = _QUANTITY_CACHE.get(scenario)
    if hit is not None:
        return hit
    from pfsm.scenario import _SYMBOLS, DERIVED  # the scenario's symbol table, read-only

    env: dict[str, float] = {"pi": math.pi}
    env.update({sym: float(getattr(scenario, attr)) for sym, attr in _SYMBOLS.items()})
    out = []
    for q in DERIVED:
        value = float(eval(q.formula, {"__builtins__": {}}, env))  # noqa: S307 - our own formulas
        env[q.name] = value
        out.append((q.name, value))
    _QUANTITY_CACHE[scenario] = tuple(out)
    return _QUANTITY_CACHE[scenario]


def _table_iv_inputs(scenario: Scenario, speeds: Mapping[str, float],
                     delays: Mapping[str, float]) -> dict[str, float]:
    d = scenario_quantities(scenario)
    q = {k: d[k] for k in ("W_S_floor", "A_S_floor", "W_S_obstacles", "A_S_obstacles",
                           "g_BF", "g_WF", "g_OS", "g_OC", "g_WS")}
    q.update(v_BB=speeds["BB"], v_LF=speeds["LF"], R_BF=scenario.black_patch_radius_m)
    q.update(delays)
    return q


def _geometric_delays(scenario: Scenario, v_BB: float) -> dict[str, float]:
    from pfsm.perception import T_cross

    return {
        "T_OS_NO_BB": scenario.T_OS_NO_BB_s,
        "T_OC_NO_LF": scenario.T_OC_NO_LF_s,
        "T_WF_GF_BB": T_cross(scenario.white_zone_radius_m, v_BB),
        "T_BF_GF_BB": T_cross(scenario.black_patch_radius_m, v_BB),
        "E_dist_LF": scenario.E_dist_LF_m,
    }


def params_from_scenario(scenario: Scenario, *,
                         sigma_oa_sensing: float = DEFAULT_SIGMA_OA_SENSING) -> MicroParams:
    """The analytic prior: Table IV's probabilities from the scenario's geometry and figures."""
    return _prior(scenario, sigma_oa_sensing)


def _prior(scenario: Scenario, sigma_oa_sensing: float) -> MicroParams:
    speeds = {"BB": scenario.v_BB_m_s, "LF": scenario.v_LF_m_s, "SP": 0.0}
    delays = _geometric_delays(scenario, scenario.v_BB_m_s)
    return _assemble(scenario, speeds, delays, {}, sigma_oa_sensing,
                     speed_source="paper", delay_source=None, prob_source=None,
                     dt_s=scenario.dt_micro_s, name=f"geometry:{scenario.name}")


def _assemble(scenario: Scenario, speeds: Mapping[str, float], delays: Mapping[str, float],
              overrides: Mapping[str, Mapping[str, float]], sigma_oa_sensing: float, *,
              speed_source: str, delay_source: str | None, prob_source: str | None,
              dt_s: float, name: str, sigma_source: str = "paper") -> MicroParams:
    table = table_iv(_table_iv_inputs(scenario, speeds, delays), dt_s)
    probs: list[Probability] = []
    delay_keys = {("BB", "WF-GF"), ("BB", "BF-GF"), ("BB", "OS-NO"), ("BB", "WS-NO"),
                  ("BB", "OC-NO"), ("BB", "WC-NO"), ("LF", "GF-WF"), ("LF", "OC-NO")}
    for b, entries in table.items():
        given = overrides.get(b, {})
        for key, (value, source, rule) in entries.items():
            base = key.partition("@")[0]
            if key in given or base in given:
                continue  # replaced below by the calibrated value (a plain key: every floor)
            if delay_source is not None and ((b, base) in delay_keys or
                                             (b == "LF" and base == "WC-NO" and value > 0)):
                source = delay_source
            probs.append(Probability(b, key, float(value), source, rule))
        for key, value in given.items():
            probs.append(Probability(b, key, value, prob_source or "paper", "calibrated"))
    d = scenario_quantities(scenario)
    sources = {
        "speeds": speed_source,
        "P_i": "geometry",
        "sigma_oa_sensing": sigma_source,
        "dt_s": "paper" if prob_source is None else prob_source,
    }
    return MicroParams(
        probabilities=tuple(probs),
        speeds_m_s=dict(speeds),
        P_i=(d["P_i_GF"], d["P_i_BF"], d["P_i_WF"]),
        sigma_oa_sensing=sigma_oa_sensing,
        V_max_m_s=scenario.V_max_m_s,
        dt_s=dt_s,
        horizon_steps=micro_horizon_steps(scenario.horizon_s, dt_s),
        sources=sources,
        name=name,
    )


# --------------------------------------------------------------------------- files


def _number(value: Any, where: str, *, low: float = 0.0, high: float = math.inf,
            low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InvalidParams(f"{where} = {value!r}; allowed: a finite number")
    if value < low or value > high or (low_open and value <= low):
        rng = f"({low:g}, {high:g}]" if low_open else f"[{low:g}, {high:g}]"
        raise InvalidParams(f"{where} = {value!r}; allowed: a number in {rng}")
    return float(value)


def _behavior_short(key: Any, where: str) -> str:
    text = str(key).strip()
    if text.isdigit() and int(text) in BEHAVIORS.ids:
        return BEHAVIORS[int(text)].short
    for b in BEHAVIOR_SHORTS:
        if text.upper() == b:
            return b
    raise InvalidParams(f"{where}: behaviour {key!r}; allowed: {', '.join(BEHAVIOR_SHORTS)}")


def params_from_dict(data: Any, *, scenario: Scenario, source: str = "calibration",
                     log_name: str | None = None, model: str | None = None) -> MicroParams:
    """Parameters from a parameter file's object (:mod:`pfsm.paramfile`) over the scenario's prior.

    Calibrated speeds and delays replace the scenario's figures in every formula of Table IV;
    calibrated probabilities then replace single entries (a key ``"X-Y"`` replaces the entry on
    every floor, ``"X-Y@WF"`` on one floor).  An optional ``sigma_oa_sensing`` (mean proximity
    while sensing) replaces the default 0.5, and ``initial.P_i`` (the share of runs starting on
    each floor) replaces the area ratios.  Every replaced number gets the source
    ``calibrated:<log>``, with ``<log>`` from the file's ``logs`` (or ``source``) entry.

    ``model`` chooses the perceptual model: ``"rates"`` the file's calibrated rate model
    (:mod:`pfsm.ratemodel`, its ``rate_model`` block), ``"paper"`` Table IV's PFSMs with the file's
    numbers, ``None`` the rate model when the file has one and Table IV's otherwise.
    """
    if model not in MODELS + (None,):
        raise InvalidParams(f"model {model!r}; allowed: {', '.join(MODELS)}")
    where = source
    if not isinstance(data, Mapping):
        raise InvalidParams(f"{where}: must hold one JSON object with keys {', '.join(REQUIRED_KEYS)}")
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise InvalidParams(
            f"{where}: missing key(s) {', '.join(missing)}; a calibration file needs "
            f"{', '.join(REQUIRED_KEYS)} (docs/cli.md, 'The calibrated parameter file')"
        )
    logs = data.get(pf.LOGS, data.get("source"))
    if isinstance(logs, (list, tuple)):
        logs = ",".join(str(x) for x in logs)  # as calibrate.result.CalibrationResult.source_tag
    tag = f"calibrated:{logs or log_name or source}"
    dt_s = _number(data[pf.DT_S], f"{where}: {pf.DT_S}", low=0.0, low_open=True, high=scenario.horizon_s)

    speeds_in = data[pf.SPEEDS]
    if not isinstance(speeds_in, Mapping):
        raise InvalidParams(f"{where}: speeds must be an object {{\"BB\": m/s, \"LF\": m/s}}")
    speeds = {"SP": 0.0}
    for k, v in speeds_in.items():
        b = _behavior_short(k, f"{where}: speeds")
        speeds[b] = _number(v, f"{where}: speeds.{b}", high=scenario.V_max_m_s)
    for b in ("BB", "LF"):
        if b not in speeds:
            raise InvalidParams(f"{where}: speeds is missing {b}; needs BB and LF (m/s)")

    delays_in = data[pf.DELAYS]
    if not isinstance(delays_in, Mapping):
        raise InvalidParams(f"{where}: delays must be an object of seconds (and E_dist_LF, metres)")
    missing = [k for k in REQUIRED_DELAYS if k not in delays_in]
    if missing:
        raise InvalidParams(
            f"{where}: delays is missing {', '.join(missing)}; needs {', '.join(REQUIRED_DELAYS)}"
        )
    delays = {}
    for k in REQUIRED_DELAYS:
        v = delays_in[k]
        if v is None or (isinstance(v, float) and math.isinf(v)):
            delays[k] = math.inf  # never observed to end: the transition never happens
        else:
            delays[k] = _number(v, f"{where}: delays.{k}", low=0.0, low_open=True)

    probs_in = data[pf.PROBABILITIES]
    if not isinstance(probs_in, Mapping):
        raise InvalidParams(f"{where}: probabilities must be an object {{behavior: {{\"GF-BF\": p}}}}")
    overrides: dict[str, dict[str, float]] = {}
    for bk, table in probs_in.items():
        b = _behavior_short(bk, f"{where}: probabilities")
        if not isinstance(table, Mapping):
            raise InvalidParams(f"{where}: probabilities.{b} must be an object {{\"GF-BF\": p, ...}}")
        for key, v in table.items():
            _check_key(b, str(key))
            overrides.setdefault(b, {})[str(key)] = _number(
                v, f"{where}: probabilities.{b}.{key}", high=1.0
            )
    sigma = data.get(pf.SIGMA_OA_SENSING)
    sigma_source = "paper"
    if sigma is None:
        sigma = DEFAULT_SIGMA_OA_SENSING
    else:
        sigma = _number(sigma, f"{where}: sigma_oa_sensing", high=1.0)
        sigma_source = tag
    params = _assemble(scenario, speeds, delays, overrides, sigma,
                       speed_source=tag, delay_source=tag, prob_source=tag, dt_s=dt_s,
                       name=tag, sigma_source=sigma_source)
    initial = data.get(pf.INITIAL)
    if isinstance(initial, Mapping) and isinstance(initial.get("P_i"), Mapping):
        p_i = tuple(_number(initial["P_i"].get(k, 0.0), f"{where}: initial.P_i.{k}", high=1.0)
                    for k in FLOORS)
        total = sum(p_i)
        if total <= 0:
            raise InvalidParams(f"{where}: initial.P_i sums to 0; allowed: shares of runs per floor")
        params = params.with_(P_i=tuple(x / total for x in p_i),
                              sources={**params.sources, "P_i": str(initial.get("source", tag))})
        if initial.get("in_range") is not None:
            from pfsm.start import start_range_from_dict

            params = params.with_(start_range=start_range_from_dict(initial["in_range"],
                                                                    where=where))
    rates = data.get(pf.RATE_MODEL)
    if model == "rates" and rates is None:
        raise InvalidParams(f"{where}: has no calibrated rate model (key {pf.RATE_MODEL!r}); "
                            "calibrate with --model rates, or use --model paper")
    if rates is not None and model != "paper":
        from pfsm.ratemodel import rate_model_from_dict

        rm = rate_model_from_dict(rates, where=where, name=f"rates:{tag}")
        params = params.with_(rates=rm, name=f"rates:{tag}")
    return params


def load_params(path: str | Path | None = None, *, scenario: Scenario,
                model: str | None = None) -> MicroParams:
    """Load a calibration file (``pfsm calibrate -o P.json``); ``None`` gives the default model.

    ``model``: ``"rates"``, ``"paper"`` or ``None`` (the file's rate model when it has one), as
    :func:`params_from_dict`.  Without a file the built-in scenario reads the embedded
    calibration (:mod:`pfsm.defaults`), ``model="paper"`` and every other scenario the paper's
    prior; asking the prior for ``"rates"`` is an :class:`InvalidParams`.
    """
    if model not in MODELS + (None,):
        raise InvalidParams(f"model {model!r}; allowed: {', '.join(MODELS)}")
    if path is None:
        from pfsm.defaults import choose_model

        choice = choose_model(None, scenario=scenario, model=model)
        if choice.file is None:
            return params_from_scenario(scenario)
        path = choice.file
    p = Path(path)
    data = read_param_file(p)
    try:
        return params_from_dict(data, scenario=scenario, source=f"parameter file {str(p)!r}",
                                log_name=p.name, model=model)
    except InvalidParams as exc:
        raise InvalidParams(str(exc)) from None
