"""One verification of an FSM: structural findings, PCTL results, sensitivities, and a summary.

:func:`verify_fsm` runs everything ``pfsm verify`` prints and returns a frozen
:class:`VerificationResult`; :meth:`VerificationResult.summary` is the text a roboticist reads
(what is wrong, what to change, what the numbers say, which calibration figures matter), and
:meth:`VerificationResult.to_dict` the ``--json`` object of ``docs/cli.md`` (``findings``,
``properties``, and more).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pfsm.chain import build_chain
from pfsm.grammar import Fsm
from pfsm.horizon import resolve_horizon
from pfsm.kernels import require_params
from pfsm.params import MicroParams
from verify.findings import SEVERITIES, Finding, max_severity
from verify.properties import PropertyResult, check_properties
from verify.sensitivity import SensitivityResult, sensitivities
from verify.structure import structural_findings

__all__ = ["ADVICE", "VerificationResult", "verify_fsm"]

#: What to change, per kind of finding (the summary prints it once per kind).
ADVICE = {
    "unsatisfiable_transition": "replace one of the clashing conditions (a transition's "
    "conditions must all hold at once), or make it 'always true' (0) if one is enough",
    "shadowed_transition": "an earlier transition of the same state already fires on these "
    "percepts: reorder the transitions or narrow the earlier one",
    "self_loop": "point the transition at another state, or accept that it only blocks later "
    "transitions of its state",
    "always_firing": "add a condition so the state is kept while its behaviour does its job",
    "unreachable_state": "add or fix a transition into the state, or drop it (a smaller FSM "
    "does the same)",
    "dead_transition": "its percept never occurs while its source is active (a stopped robot "
    "perceives nothing new): use a condition that can become true there",
    "chattering": "make the conditions of the cycle exclusive, e.g. require on the way back a "
    "condition that the way out excludes",
    "sink": "add a transition out of the state, or enter it only once the task is done "
    "(white floor, 2, AND black seen, 6)",
    "task_impossible": "the robot must be able to reach white floor after black: check that "
    "a moving behaviour is active until then and that no stop state is entered earlier",
    "task_can_fail": "look at the states named: from there done is unreachable (a stop before "
    "white after black, or light following on white before black)",
}


@dataclass(frozen=True)
class VerificationResult:
    """Everything ``pfsm verify`` found for one FSM under one parameter set.

    Attributes
    ----------
    fsm : Fsm
        The FSM verified.
    params_name : str
        Name of the parameter set (its source: ``geometry:default`` or ``calibrated:<log>``).
    horizon_steps : int
        ``T``; ``dt_s`` the step.
    findings : tuple of Finding
        Structural findings, highest severity first.
    properties : tuple of PropertyResult
        Built-in then user properties, as Storm checked them.
    sensitivity : SensitivityResult or None
        With ``sensitivity=True``.
    n_states, n_transitions : int
        Size of the reachable product chain.
    wall_seconds : float
        Time for the whole verification.
    """

    fsm: Fsm
    params_name: str
    horizon_steps: int
    dt_s: float
    findings: tuple[Finding, ...]
    properties: tuple[PropertyResult, ...]
    sensitivity: SensitivityResult | None
    n_states: int
    n_transitions: int
    wall_seconds: float

    @property
    def max_severity(self) -> str | None:
        return max_severity(self.findings)

    def property(self, name: str) -> PropertyResult:
        """The built-in property ``name`` (:data:`verify.properties.BUILTIN`)."""
        for p in self.properties:
            if p.name == name:
                return p
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        """The ``pfsm verify --json`` object: ``findings`` and ``properties`` (``docs/cli.md``) and more."""
        out = {
            "vector": [float(x) for x in self.fsm.vector],
            "params": self.params_name,
            "horizon_steps": self.horizon_steps,
            "dt_s": self.dt_s,
            "states": self.n_states,
            "transitions": self.n_transitions,
            "max_severity": self.max_severity,
            "findings": [f.to_dict() for f in self.findings],
            "properties": [p.to_dict() for p in self.properties],
            "wall_seconds": self.wall_seconds,
        }
        if self.sensitivity is not None:
            out["sensitivity"] = self.sensitivity.to_dict()
        return out

    # ----------------------------------------------------------------------- the summary

    def summary(self, *, top: int = 10) -> str:
        """A readable report: the FSM, findings with advice, properties, sensitivities."""
        T, dt = self.horizon_steps, self.dt_s
        lines = [
            "FSM " + _vector_text(self.fsm),
            *("  " + x for x in self.fsm.describe().splitlines()),
            f"model: product chain of {self.n_states} states, {self.n_transitions} transitions; "
            f"parameters {self.params_name}; horizon {T * dt:g} s ({T} steps of {dt:g} s)",
            "",
        ]
        lines += self._findings_text()
        lines.append("")
        lines += self._properties_text()
        if self.sensitivity is not None:
            lines.append("")
            lines += _sensitivity_text(self.sensitivity, top)
        lines.append("")
        lines.append("verdict: " + self._verdict())
        return "\n".join(lines)

    def _findings_text(self) -> list[str]:
        if not self.findings:
            return ["structure: no findings (every transition can fire, every state is "
                    "reachable and can be left, no chattering, the task can be completed)"]
        counts = {s: sum(f.severity == s for f in self.findings) for s in SEVERITIES}
        head = ", ".join(f"{n} {s}{'s' if n != 1 and s != 'info' else ''}"
                         for s, n in reversed(counts.items()) if n)
        out = [f"structure: {len(self.findings)} finding{'s' if len(self.findings) != 1 else ''}"
               f" ({head})"]
        advised = set()
        for f in self.findings:
            where = "" if f.scope == "fsm" else " [product chain]"
            out.append(f"  {f.severity.upper():7s} {f.kind}{where}: {f.message}")
            if f.severity != "info" and f.kind not in advised:
                advised.add(f.kind)
                out.append(f"          -> {ADVICE[f.kind]}")
        return out

    def _properties_text(self) -> list[str]:
        built = [p for p in self.properties if p.name != "user"]
        user = [p for p in self.properties if p.name == "user"]
        out = []
        if built:
            worst = max((p.difference for p in built if p.difference is not None), default=0.0)
            out.append("probabilistic properties (Storm on the product chain; exact = the "
                       f"project's linear algebra, largest difference {worst:.1e}):")
            width = max(len(_label(p)) for p in built)
            for p in built:
                out.append(f"  {_label(p):<{width}}  {_value_text(p):>12}   {p.property}")
        if user:
            out.append("user properties:")
            for p in user:
                v = p.value
                shown = ("true" if v else "false") if isinstance(v, bool) else f"{v:.6g}"
                out.append(f"  {p.property}  =  {shown}")
        return out

    def _verdict(self) -> str:
        sev = self.max_severity
        parts = []
        if sev == "error":
            parts.append("fix the errors above first: as it stands the FSM cannot do the task "
                         "reliably")
        elif sev == "warning":
            parts.append("works, but parts of the FSM do nothing or misbehave (warnings above)")
        else:
            parts.append("structurally sound")
        try:
            done = self.property("completion")
            cost = self.property("expected_cost")
        except KeyError:
            return parts[0]
        T = self.horizon_steps * self.dt_s
        parts.append(f"task done within {T:g} s with probability {done.reported:.3f}")
        ever = self.property("completion_ever")
        if ever.reported < 1 - 1e-9:
            parts.append(f"and never done with probability {1 - ever.reported:.3g}")
        else:
            t = self.property("completion_time").reported
            parts.append(f"after {t:.1f} s on average")
        coll = self.property("collision_first")
        if coll.reported > 0:
            parts.append(f"collides before finishing with probability {coll.reported:.3f}")
        parts.append(f"expected cost {cost.reported:.4f}")
        return "; ".join(parts)


def _vector_text(fsm: Fsm) -> str:
    return "[" + " ".join(format(float(v), "g") for v in fsm.vector) + "]"


_LABELS = {
    "completion": "task done within the horizon",
    "expected_cost": "expected cost (eq. 1)",
    "completion_ever": "task ever done",
    "completion_time": "expected time to done",
    "collision_first": "collision before done, within horizon",
    "collision_first_ever": "collision before done, ever",
    "black_within": "black seen within horizon",
    "never_black": "black never seen",
}


def _label(p: PropertyResult) -> str:
    return _LABELS.get(p.name, p.name)


def _value_text(p: PropertyResult) -> str:
    v = p.reported
    if isinstance(v, bool):
        return "true" if v else "false"
    if p.unit == "s":
        return "infinite" if math.isinf(v) else f"{v:.1f} s"
    return f"{v:.6f}"


def _sensitivity_text(s: SensitivityResult, top: int) -> list[str]:
    rows = s.nonzero()
    out = [f"sensitivity (exact derivatives, largest |d cost| first; {len(rows)} of "
           f"{len(s.entries)} parameters matter for this FSM):"]
    if not rows:
        return out + ["  none: the cost does not depend on any parameter"]
    out.append(f"  {'parameter':<18} {'value':>10} {'d cost':>12} {'d P(done)':>12} "
               f"{'+10% ->cost':>11}  source")
    for e in rows[:top]:
        out.append(f"  {e.name:<18} {e.value:>10.4g} {e.d_cost:>12.4g} {e.d_completion:>12.4g} "
                   f"{e.effect(0.1):>+11.2e}  {e.source}")
    if len(rows) > top:
        out.append(f"  ... {len(rows) - top} more (--json lists all)")
    lead = max(rows, key=lambda e: abs(e.effect(0.1)))
    if lead.effect(0.1) != 0:
        out.append(f"  calibrate first: {lead.name} (a 10 % error in it moves the cost by "
                   f"{abs(lead.effect(0.1)):.2e})")
    return out


def verify_fsm(fsm: Fsm, params: MicroParams, *,
               properties: Sequence[str] = (), sensitivity: bool = False,
               horizon_steps: int | None = None) -> VerificationResult:
    """Verify ``fsm``: structural findings, built-in and user PCTL properties, sensitivities.

    Parameters
    ----------
    fsm : Fsm
        The FSM.
    params : MicroParams
        Microscopic parameters.
    properties : sequence of str
        User PCTL properties (see :func:`verify.properties.check_properties`).
    sensitivity : bool
        Whether to compute the exact sensitivities (:func:`verify.sensitivity.sensitivities`).
    horizon_steps : int, optional
        ``T`` (the parameters' horizon by default).
    """
    t0 = time.perf_counter()
    params = require_params(params, "verify_fsm")
    T = resolve_horizon(params.horizon_steps, horizon_steps)
    chain = build_chain(fsm, params)
    props = check_properties(chain, properties, horizon_steps=T)
    findings = structural_findings(fsm, chain)
    sens = sensitivities(chain, params, horizon_steps=T) if sensitivity else None
    return VerificationResult(
        fsm=fsm,
        params_name=params.name,
        horizon_steps=T,
        dt_s=params.dt_s,
        findings=tuple(findings),
        properties=tuple(props),
        sensitivity=sens,
        n_states=chain.n_states,
        n_transitions=chain.n_transitions,
        wall_seconds=time.perf_counter() - t0,
    )
