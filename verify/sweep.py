"""Parameter sweeps (PRISM's experiments): the cost and every property along one parameter.

``pfsm verify ... --sweep NAME=START:STOP:N`` sets one number of the **parameter file** to ``N``
evenly spaced values from ``START`` to ``STOP`` and, at each, rebuilds the microscopic
parameters exactly as ``pfsm cost --params`` would read a file holding that value
(:func:`pfsm.params.params_from_dict`), then evaluates the exact cost of eq. 1, the completion
probability and every user property (:mod:`pfsm.requirements`).  So a sweep's row equals
``pfsm cost`` on the file with that value.

Names are dotted paths into the parameter file: ``speeds.BB``, ``speeds.LF``,
``delays.T_OS_NO_BB`` (and the four other delays), ``probabilities.<B>.<X-Y>`` (a transition of
behaviour ``B``, optionally ``@GF``/``@BF``/``@WF``), ``sigma_oa_sensing``.  Without
``--params`` the sweep starts from the scenario's prior written as a parameter file: its speeds
and delays (Table V; the crossing times ``2 R / v^BB``) and no probabilities, so a swept speed
changes every Table IV formula it enters and keeps the delays as they are (a calibration file
behaves the same way).

A name that is one of the vector's continuous inputs (``a_BB``, ``d_BB``, ``a_LF``, ``p_range``)
sweeps the FSM itself instead (:func:`sweep_input`): that value in every slot of the behaviour,
or every in-range condition's threshold, the model read through the file's response surfaces.
It is the sweep the calibrated rate model answers, whose rates are no file numbers to set.
"""

from __future__ import annotations

import copy
import csv
import io
import math
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm import paramfile as pf
from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.evaluate import expected_cost
from pfsm.grammar import Fsm
from pfsm.params import BEHAVIOR_SHORTS, params_from_dict
from pfsm.perception import TRANSITIONS, T_cross
from pfsm.requirements import evaluate_requirements, parse_requirement
from pfsm.scenario import Scenario

__all__ = ["SweepSpec", "SweepResult", "parse_sweep", "prior_file", "parameter_names",
           "set_parameter", "get_parameter", "sweep", "INPUT_NAMES", "is_input", "with_input",
           "sweep_input"]


def prior_file(scenario: Scenario) -> dict[str, Any]:
    """The scenario's analytic prior as a parameter file's object (speeds, delays, no
    probabilities): read back with :func:`pfsm.params.params_from_dict` it gives the prior."""
    v_bb = scenario.v_BB_m_s
    return {
        pf.SPEEDS: {"BB": scenario.v_BB_m_s, "LF": scenario.v_LF_m_s},
        pf.DELAYS: {"T_OS_NO_BB": scenario.T_OS_NO_BB_s, "T_OC_NO_LF": scenario.T_OC_NO_LF_s,
                    "T_WF_GF_BB": T_cross(scenario.white_zone_radius_m, v_bb),
                    "T_BF_GF_BB": T_cross(scenario.black_patch_radius_m, v_bb),
                    "E_dist_LF": scenario.E_dist_LF_m},
        pf.PROBABILITIES: {},
        pf.DT_S: scenario.dt_micro_s,
        pf.LOGS: [f"prior:{scenario.name}"],
    }


def parameter_names() -> list[str]:
    """The forms a sweep's ``NAME`` may take."""
    return (["speeds.BB", "speeds.LF"] + [f"delays.{k}" for k in pf.REQUIRED_DELAYS]
            + ["probabilities.<B>.<X-Y>[@GF|@BF|@WF] (B: " + ", ".join(BEHAVIOR_SHORTS)
               + "; X-Y: " + ", ".join(TRANSITIONS) + ")", "sigma_oa_sensing",
               "or an input of the vector (a_BB, d_BB, a_LF, p_range)"])


def _path_of(name: str) -> tuple[str, ...]:
    parts = tuple(name.split(".", 2)) if name.startswith(pf.PROBABILITIES + ".") \
        else tuple(name.split("."))
    ok = (parts in {(pf.SPEEDS, "BB"), (pf.SPEEDS, "LF"), (pf.SIGMA_OA_SENSING,)}
          or (len(parts) == 2 and parts[0] == pf.DELAYS and parts[1] in pf.REQUIRED_DELAYS)
          or (len(parts) == 3 and parts[0] == pf.PROBABILITIES and parts[1] in BEHAVIOR_SHORTS
              and parts[2].partition("@")[0] in TRANSITIONS
              and parts[2].partition("@")[2] in ("", "GF", "BF", "WF")))
    if not ok:
        raise InvalidParams(f"--sweep: unknown parameter {name!r}; allowed: "
                            + ", ".join(parameter_names()))
    return parts


def get_parameter(data: Mapping[str, Any], name: str, params=None) -> float | None:
    """The value of ``name`` in a parameter file's object (for a probability the file does not
    give, the value in ``params``, the parameters read from it; None if neither has it)."""
    parts = _path_of(name)
    node: Any = data
    for p in parts:
        if not isinstance(node, Mapping) or p not in node:
            node = None
            break
        node = node[p]
    if node is None and params is not None:
        if parts[0] == pf.PROBABILITIES:
            hit = params.get(parts[1], parts[2])
            if hit is None and "@" not in parts[2]:
                hit = params.get(parts[1], parts[2] + "@GF")
            return None if hit is None else float(hit.value)
        if parts[0] == pf.SIGMA_OA_SENSING:
            return float(params.sigma_oa_sensing)
    return None if node is None else float(node)


def set_parameter(data: Mapping[str, Any], name: str, value: float) -> dict[str, Any]:
    """A deep copy of the parameter file's object with ``name`` set to ``value``."""
    parts = _path_of(name)
    out = copy.deepcopy(dict(data))
    node = out
    for p in parts[:-1]:
        node = node.setdefault(p, {})
    node[parts[-1]] = float(value)
    return out


@dataclass(frozen=True)
class SweepSpec:
    """``NAME=START:STOP:N``: ``values`` are ``N`` evenly spaced numbers from START to STOP."""

    name: str
    start: float
    stop: float
    count: int

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.start, self.stop, self.count)


_SPEC = re.compile(r"^\s*([^=\s]+)\s*=\s*([^:]+):([^:]+):([^:]+)\s*$")


def parse_sweep(text: str) -> SweepSpec:
    """Parse ``NAME=START:STOP:N``; :class:`InvalidParams` on one line otherwise."""
    m = _SPEC.match(str(text))
    if not m:
        raise InvalidParams(f"--sweep {text!r}; allowed: NAME=START:STOP:N, e.g. speeds.LF=0.1:0.3:9")
    name, a, b, n = m.groups()
    if name not in ("a_BB", "d_BB", "a_LF", "p_range"):
        _path_of(name)
    try:
        start, stop = float(a), float(b)
    except ValueError:
        raise InvalidParams(f"--sweep {text!r}: START and STOP must be numbers") from None
    if not (math.isfinite(start) and math.isfinite(stop)):
        raise InvalidParams(f"--sweep {text!r}: START and STOP must be finite numbers")
    try:
        count = int(n)
    except ValueError:
        raise InvalidParams(f"--sweep {text!r}: N = {n!r}; allowed: an integer >= 1") from None
    if count < 1:
        raise InvalidParams(f"--sweep {text!r}: the range is empty (N = {count}); allowed: "
                            "N >= 1 values")
    if count > 10_000:
        raise InvalidParams(f"--sweep {text!r}: N = {count}; allowed: at most 10000 values")
    return SweepSpec(name, start, stop, count)


@dataclass(frozen=True)
class SweepResult:
    """The cost and the properties at every value of one parameter.

    Attributes
    ----------
    spec : SweepSpec
    nominal : float or None
        The parameter's value in the file (or the prior) the sweep starts from.
    properties : tuple of str
        The columns after ``cost``: the completion probability within the horizon, then the
        user properties (their ``=?`` values).
    rows : tuple of dict
        ``{value, cost, <property>: value, ...}`` per value.
    wall_seconds : float
    """

    spec: SweepSpec
    nominal: float | None
    properties: tuple[str, ...]
    rows: tuple[dict, ...] = field(repr=False)
    wall_seconds: float

    def csv_text(self) -> str:
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([self.spec.name, "cost", *self.properties])
        for r in self.rows:
            w.writerow([repr(r["value"]), repr(r["cost"]), *[repr(r[p]) for p in self.properties]])
        return buf.getvalue()

    def text(self) -> str:
        out = [f"sweep of {self.spec.name} ({self.spec.count} values, nominal "
               f"{'-' if self.nominal is None else format(self.nominal, 'g')}; "
               f"{self.wall_seconds:.2f} s):"]
        for j, p in enumerate(self.properties):
            out.append(f"  [{j + 1}] {p}")
        out.append(f"  {self.spec.name:>22} {'cost':>10} " + " ".join(
            f"{'[' + str(j + 1) + ']':>10}" for j in range(len(self.properties))))
        for r in self.rows:
            out.append(f"  {r['value']:>22.6g} {r['cost']:>10.6f} " + " ".join(
                f"{r[p]:>10.6g}" for p in self.properties))
        return "\n".join(out)

    def save_plot(self, path) -> Any:
        """A picture of the cost and each property against the value (png, svg or pdf)."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from pfsm.files import output_path

        p = output_path(path, what="sweep picture")
        cols = ["cost", *self.properties]
        fig, axes = plt.subplots(len(cols), 1, figsize=(6.4, 1.9 * len(cols) + 0.6), sharex=True,
                                 squeeze=False)
        x = [r["value"] for r in self.rows]
        for ax, c in zip(axes[:, 0], cols):
            ax.plot(x, [r[c] for r in self.rows], marker="o", ms=3)
            ax.set_ylabel("expected cost" if c == "cost" else "value", fontsize=8)
            ax.set_title(c, fontsize=8)
            ax.grid(alpha=0.3)
            if self.nominal is not None:
                ax.axvline(self.nominal, color="grey", ls=":", lw=1)
        axes[-1, 0].set_xlabel(self.spec.name)
        fig.tight_layout()
        fig.savefig(p)
        plt.close(fig)
        return p


def sweep(fsm: Fsm, spec: SweepSpec, *, scenario: Scenario, data: Mapping[str, Any] | None = None,
          properties: Sequence[str] = (), horizon_steps: int | None = None,
          source: str = "--sweep") -> SweepResult:
    """Evaluate ``fsm`` at every value of ``spec``.

    Parameters
    ----------
    fsm : Fsm
    spec : SweepSpec
    scenario : Scenario
        The prior the file is laid over.
    data : mapping, optional
        The parameter file's object (:func:`pfsm.paramfile.read_param_file`); None: the prior
        (:func:`prior_file`).
    properties : sequence of str
        User requirements (:mod:`pfsm.requirements`).
    horizon_steps : int, optional
        ``T`` of the cost and of the completion probability (the parameters' own by default).
    """
    t0 = time.perf_counter()
    base = prior_file(scenario) if data is None else dict(data)
    nominal_params = params_from_dict(base, scenario=scenario, source=source, model="paper")
    nominal = get_parameter(base, spec.name, nominal_params)
    T = nominal_params.horizon_steps if horizon_steps is None else int(horizon_steps)
    reqs = [parse_requirement(f'P=? [ F<={T + 1} "done" ]')]
    reqs += [parse_requirement(p) for p in properties]
    names = tuple(dict.fromkeys(r.text for r in reqs))
    rows = []
    for value in spec.values:
        params = params_from_dict(set_parameter(base, spec.name, float(value)), model="paper",
                                  scenario=scenario,
                                  source=f"{source} {spec.name}={float(value):g}")
        chain = build_chain(fsm, params)
        row = {"value": float(value), "cost": expected_cost(chain, T).expected_cost}
        for r in evaluate_requirements(reqs, chain):
            row[r.property] = r.value
        rows.append(row)
    return SweepResult(spec, nominal, names, tuple(rows), time.perf_counter() - t0)


#: The vector's continuous inputs a sweep may move on a model with response surfaces.
INPUT_NAMES = ("a_BB", "d_BB", "a_LF", "p_range")
_IN_RANGE = (3, 4)  # conditions whose threshold is the FSM's sensing distance


def is_input(name: str) -> bool:
    """``name`` is one of the vector's continuous inputs (:data:`INPUT_NAMES`)."""
    return name in INPUT_NAMES


def with_input(vector: np.ndarray, shape: Any, name: str, value: float) -> np.ndarray:
    """``vector`` with input ``name`` set to ``value`` wherever the vector holds it: the
    parameter of every slot of that behaviour, or the threshold of every in-range condition."""
    from pfsm.surfaces import INPUTS

    v = np.asarray(vector, dtype=float).copy()
    sl = shape.slices
    B = v[sl["B"]].astype(int)
    if name == "p_range":
        C = v[sl["C"]].astype(int)
        A = sl["A_C"].start
        for j, c in enumerate(C):
            if c in _IN_RANGE:
                v[A + j * shape.n_condition_params] = value
        return v
    inp = next(i for i in INPUTS if i.name == name)
    bid = 1 + ("BB", "LF", "SP").index(inp.behavior)
    for q, b in enumerate(B):
        if b == bid and inp.index < shape.n_behavior_params:
            v[sl["A_B"].start + q * shape.n_behavior_params + inp.index] = value
    return v


def sweep_input(fsm: Fsm, spec: SweepSpec, *, params: Any, surfaces: Any,
                properties: Sequence[str] = (), horizon_steps: int | None = None,
                extrapolate: bool = False) -> SweepResult:
    """Evaluate ``fsm`` with one of its continuous inputs at every value of ``spec``: the
    model (the rate model or Table IV's) read through the file's response surfaces at each, as
    ``pfsm cost`` reads the vector holding that value."""
    from pfsm.grammar import decode
    from pfsm.surfaces import fsm_inputs, specialise

    if not is_input(spec.name):
        raise InvalidParams(f"--sweep: {spec.name!r} is not an input of the vector; allowed: "
                            + ", ".join(INPUT_NAMES))
    if surfaces is None:
        raise InvalidParams(f"--sweep {spec.name}: the parameter file has no response surfaces "
                            "to read the vector's inputs through")
    bad = [x for x in spec.values if not 0.0 <= float(x) <= 1.0]
    if bad:
        raise InvalidParams(f"--sweep {spec.name}: {float(bad[0]):g}; allowed: values in [0, 1] "
                            "(the grammar's range)")
    t0 = time.perf_counter()
    T = params.horizon_steps if horizon_steps is None else int(horizon_steps)
    reqs = [parse_requirement(f'P=? [ F<={T + 1} "done" ]')]
    reqs += [parse_requirement(p) for p in properties]
    names = tuple(dict.fromkeys(r.text for r in reqs))
    nominal = float(fsm_inputs(fsm)[0][spec.name])
    rows = []
    for value in spec.values:
        f = decode(with_input(fsm.vector, fsm.shape, spec.name, float(value)), fsm.shape)
        chain = build_chain(f, specialise(params, surfaces, f, extrapolate=extrapolate).params)
        row = {"value": float(value), "cost": expected_cost(chain, T).expected_cost}
        for r in evaluate_requirements(reqs, chain):
            row[r.property] = r.value
        rows.append(row)
    return SweepResult(spec, nominal, names, tuple(rows), time.perf_counter() - t0)
