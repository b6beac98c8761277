"""PCTL properties of the product chain, checked by Storm, with the project's exact counterparts.

The chain is handed to Storm as :mod:`pfsm.export` writes it (through :mod:`verify.storm`): one
auxiliary start state (reward 0, no label) that branches to the initial distribution.  A path of
that model is ``start, X_0, X_1, ...``, so a step bound ``<= T + 1`` covers ``X_0 .. X_T``, the
states of a ``T``-step horizon (the cost sums ``X_0 .. X_{T-1}``: ``C <= T + 1`` from the start).
User properties are written over the same model; ``pfsm verify --json`` prints the bound it uses.

Built-in properties (for any FSM and parameter set), each with the number the project computes
without Storm, so every run cross-checks the two.  The exact numbers come from the requirement
evaluator of :mod:`pfsm.requirements`, which reads the same PCTL text on the same model (bounded
until by matrix powers, unbounded by a linear solve); the expected time to done, outside that
language, from :func:`pfsm.evaluate.completion`:

======================  =======================================  ===================================
name                    PCTL (T = horizon steps)                 project's exact number
======================  =======================================  ===================================
completion              ``P=? [ F<=T+1 "done" ]``                :mod:`pfsm.requirements`
expected_cost           ``R{"cost"}=? [ C<=T+1 ]`` (/ T)          :mod:`pfsm.requirements` (/ T)
completion_ever         ``P=? [ F "done" ]``                     :mod:`pfsm.requirements`
completion_time         ``T=? [ F "done" ]`` (- 1 step, x dt)     ``completion().expected_seconds``
collision_first         ``P=? [ !"done" U<=T+1 "collision" ]``   :mod:`pfsm.requirements`
collision_first_ever    ``P=? [ !"done" U "collision" ]``        :mod:`pfsm.requirements`
black_within            ``P=? [ F<=T+1 "black_seen" ]``          :mod:`pfsm.requirements`
never_black             ``P=? [ G !"black_seen" ]``              :mod:`pfsm.requirements`
======================  =======================================  ===================================

User properties in the requirement language get their exact value the same way; Storm is asked
for their ``=?`` form and the bound compared here (a bounded ``G``, which Storm's parser lacks,
goes as the complement of an ``F``).

Unbounded properties are solved with :func:`verify.storm.precise_environment` (a direct sparse
LU solve instead of Storm's default value iteration to 1e-6), so they too compare with exact
linear algebra.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from pfsm.chain import Chain
from pfsm.errors import InvalidProperty
from pfsm.evaluate import completion
from pfsm.horizon import check_horizon, resolve_horizon
from pfsm.requirements import (
    START_LABEL,
    Requirement,
    check_depth,
    evaluate_requirement,
    parse_requirement,
)

__all__ = [
    "PropertyResult",
    "BUILTIN",
    "builtin_properties",
    "property_names",
    "validate_property",
    "storm_model",
    "check_properties",
    "exact_value",
]


@dataclass(frozen=True)
class PropertyResult:
    """One PCTL property checked by Storm at the model's initial state.

    Attributes
    ----------
    property : str
        The PCTL text given to Storm.
    value : float or bool
        Storm's value (``bool`` for a property with a bound such as ``P>=0.9 [ ... ]``).
    name : str
        ``"completion"``, ``"expected_cost"``, ... for built-ins, ``"user"`` otherwise.
    meaning : str
        What it measures, in words, with the horizon.
    reported : float or bool
        The value in the unit a reader wants (the cost divided by ``T``, the time in seconds).
    unit : str
        Unit of ``reported``.
    exact : float or None
        The project's own exact number for the same quantity: for a user property its value
        (the probability or reward, also when Storm answers true or false), ``None`` outside the
        requirement language of :mod:`pfsm.requirements`.
    storm_number : float or None
        For a user property with a bound, Storm's value of its ``=?`` form (to compare with
        ``exact``); ``None`` otherwise.
    """

    property: str
    value: float | bool
    name: str
    meaning: str
    reported: float | bool
    unit: str = ""
    exact: float | None = None
    storm_number: float | None = None

    @property
    def difference(self) -> float | None:
        """``|Storm - exact|`` (0 when both are infinite), ``None`` without an exact number."""
        storm_value = self.storm_number if isinstance(self.reported, bool) else self.reported
        if self.exact is None or storm_value is None:
            return None
        if math.isinf(self.exact) and math.isinf(storm_value):
            return 0.0
        return abs(float(storm_value) - self.exact)

    def to_dict(self) -> dict[str, Any]:
        """The ``properties`` entry of ``pfsm verify --json`` (infinite values become null)."""
        return {
            "property": self.property,
            "value": self.value,
            "name": self.name,
            "meaning": self.meaning,
            "reported": self.reported,
            "unit": self.unit,
            "exact": self.exact,
            "difference": self.difference,
        }


#: Built-in property names, in the order they are reported.
BUILTIN = (
    "completion",
    "expected_cost",
    "completion_ever",
    "completion_time",
    "collision_first",
    "collision_first_ever",
    "black_within",
    "never_black",
)


def builtin_properties(horizon_steps: int, dt_s: float = 0.1) -> dict[str, tuple[str, str]]:
    """``{name: (PCTL, meaning)}`` of the built-in properties for a horizon of ``T`` steps."""
    T = check_horizon(horizon_steps)
    b = T + 1  # the auxiliary start state takes one step
    secs = f"{T * dt_s:g} s"
    return {
        "completion": (f'P=? [ F<={b} "done" ]',
                       f"probability that the task is done (white floor after black) within {secs}"),
        "expected_cost": (f'R{{"cost"}}=? [ C<={b} ]',
                          f"expected cost of eq. 1 over {secs} (Storm's sum divided by {T} steps)"),
        "completion_ever": ('P=? [ F "done" ]',
                            "probability that the task is ever done (no time limit)"),
        "completion_time": ('T=? [ F "done" ]',
                            "expected time until the task is done (infinite unless it is done "
                            "with probability 1)"),
        "collision_first": (f'P=? [ !"done" U<={b} "collision" ]',
                            f"probability of a collision before the task is done, within {secs}"),
        "collision_first_ever": ('P=? [ !"done" U "collision" ]',
                                 "probability of a collision before the task is done (no time "
                                 "limit)"),
        "black_within": (f'P=? [ F<={b} "black_seen" ]',
                         f"probability of having seen black floor within {secs}"),
        "never_black": ('P=? [ G !"black_seen" ]',
                        "probability of never seeing black floor (no time limit)"),
    }


# --------------------------------------------------------------------------- validation

_REWARD_REF = re.compile(r'R\s*\{\s*"([^"]*)"\s*\}')
_LABEL_REF = re.compile(r'"([^"]*)"')


def property_names(prop: str) -> tuple[list[str], list[str]]:
    """The labels and reward model names a PCTL property refers to (quoted names)."""
    rewards = _REWARD_REF.findall(prop)
    labels = _LABEL_REF.findall(_REWARD_REF.sub("R", prop))
    return labels, rewards


def _one_line(text: str) -> str:
    text = re.sub(r"Note that the used API function.*", "", str(text), flags=re.S)
    text = re.sub(r"(WrongFormatException: )+", "", text)
    return " ".join(text.split())


def validate_property(prop: str, labels: Iterable[str], rewards: Iterable[str]) -> str:
    """Check ``prop`` before Storm sees it; return it stripped or raise :class:`InvalidProperty`.

    Names an unknown label or reward model and lists the allowed ones; a syntax error is
    reported by Storm's parser on one line.
    """
    from verify import storm

    text = str(prop).strip()
    if not text:
        raise InvalidProperty('empty property; give PCTL such as \'P>=0.9 [ F<=1201 "done" ]\'')
    check_depth(text)
    labels, rewards = sorted(set(labels)), sorted(set(rewards))
    used_labels, used_rewards = property_names(text)
    for name in used_labels:
        if name not in labels:
            raise InvalidProperty(
                f"property {text!r} names the unknown label {name!r}; labels: "
                + ", ".join(f'"{x}"' for x in labels)
            )
    for name in used_rewards:
        if name not in rewards:
            raise InvalidProperty(
                f"property {text!r} names the unknown reward model {name!r}; reward models: "
                + ", ".join(f'"{x}"' for x in rewards)
            )
    _check_bounds(text)
    storm.set_quiet()
    try:
        storm.parse_property(text)
    except InvalidProperty as exc:
        raise InvalidProperty(_one_line(str(exc))) from None
    return text


_BOUND = re.compile(r"\b([PR])(\{[^}]*\})?\s*(>=|<=|>|<)\s*([-+]?[0-9.eE+-]+)")


def _check_bounds(text: str) -> None:
    """Every probability bound in [0, 1] and every reward bound finite and >= 0, as the
    requirement language checks them (Storm accepts ``P>=1.5`` and answers ``false``)."""
    for m in _BOUND.finditer(text):
        kind, op, number = m.group(1), m.group(3), m.group(4)
        try:
            value = float(number)
        except ValueError:
            continue  # Storm's parser names it
        if kind == "P" and not 0.0 <= value <= 1.0:
            raise InvalidProperty(f"property {text!r}: probability bound {number} is not in "
                                  f"[0, 1]; allowed: P{op}p with p in [0, 1]")
        if kind == "R" and not (math.isfinite(value) and value >= 0.0):
            raise InvalidProperty(f"property {text!r}: reward bound {number} is not a finite "
                                  f"number >= 0; allowed: R{op}c with c >= 0")


# --------------------------------------------------------------------------- exact counterparts
# The project's exact evaluator of the requirement language (pfsm.requirements) reads the same
# PCTL text Storm reads; the expected time to done, outside that language, comes from
# pfsm.evaluate.completion.


def _exact_builtins(chain: Chain, T: int) -> dict[str, float]:
    texts = {name: pctl for name, (pctl, _) in builtin_properties(T, chain.dt_s).items()}
    exact = {name: evaluate_requirement(texts[name], chain).value
             for name in ("completion", "completion_ever", "collision_first",
                          "collision_first_ever", "black_within", "never_black")}
    exact["expected_cost"] = evaluate_requirement(texts["expected_cost"], chain).value / T
    exact["completion_time"] = completion(chain, T).expected_seconds
    return {name: exact[name] for name in BUILTIN}


def exact_value(prop: str, chain: Chain) -> float | None:
    """The project's exact value of a user property (its ``=?`` form), or None outside the
    requirement language of :mod:`pfsm.requirements` (e.g. ``T=? [ F "done" ]``)."""
    req = _requirement_or_none(prop, chain)
    return None if req is None else evaluate_requirement(req, chain).value


def _requirement_or_none(prop: str, chain: Chain) -> Requirement | None:
    try:
        return parse_requirement(prop, labels=list(chain.labels) + [START_LABEL])
    except InvalidProperty:
        return None


def _user_property(prop: str, chain: Chain, labels, rewards) -> tuple[str, Requirement | None]:
    """A user property checked and, when it is in the requirement language, parsed.

    Requirements go to Storm in their ``=?`` form (a bounded ``G`` as the complement of an
    ``F``, which Storm lacks) and the bound is compared here; anything else must parse in Storm.
    """
    text = str(prop).strip()
    req = _requirement_or_none(text, chain)
    if req is not None:
        return text, req
    return validate_property(text, labels, rewards), None


# --------------------------------------------------------------------------- checking


def storm_model(chain: Chain) -> Any:
    """The chain as a Storm DTMC (auxiliary start state 0), Storm's log silenced."""
    from verify import storm

    storm.set_quiet()
    return storm.build_from_chain(chain)


def _reported(name: str, value: float, T: int, dt_s: float) -> tuple[float, str]:
    if name == "expected_cost":
        return value / T, "cost in [0, 1]"
    if name == "completion_time":
        return ((value - 1.0) * dt_s if math.isfinite(value) else math.inf), "s"
    return value, "probability"


def check_properties(chain: Chain, properties: Sequence[str] = (), *,
                     horizon_steps: int | None = None, builtin: bool = True,
                     model: Any = None) -> list[PropertyResult]:
    """Check the built-in properties and ``properties`` on ``chain`` with Storm.

    Parameters
    ----------
    chain : Chain
        The product chain (:func:`pfsm.chain.build_chain`).
    properties : sequence of str
        User PCTL properties over the labels ``done``, ``black_seen``, ``collision``, ``init``
        and the reward model ``cost``; step bounds count from the auxiliary start state.
    horizon_steps : int, optional
        ``T`` of the built-ins (the parameters' horizon by default).
    builtin : bool
        Whether to check the built-in properties.
    model : Storm model, optional
        A model already built from ``chain`` (:func:`storm_model`).

    Returns
    -------
    list of PropertyResult
        Built-ins first (in :data:`BUILTIN` order), then the user properties as given.
    """
    from verify import storm

    T = resolve_horizon(chain.params.horizon_steps, horizon_steps)
    model = storm_model(chain) if model is None else model
    # A label the chain defines but no state carries is missing from a model read back from a
    # DRN file; declare it (empty) so that properties over it mean what they say.
    storm.ensure_labels(model, list(chain.labels))
    labels, rewards = storm.model_names(model)
    user = [_user_property(p, chain, labels, rewards) for p in properties]
    env = storm.precise_environment()

    def run(pctl: str) -> float | bool:
        return storm.check_initial(model, pctl, environment=env)

    out: list[PropertyResult] = []
    if builtin:
        exact = _exact_builtins(chain, T)
        for name, (pctl, meaning) in builtin_properties(T, chain.dt_s).items():
            value = float(run(pctl))
            reported, unit = _reported(name, value, T, chain.dt_s)
            out.append(PropertyResult(pctl, value, name, meaning, reported, unit, exact[name]))
    for pctl, req in user:
        if req is None:  # outside the requirement language: Storm alone
            value = run(pctl)
            unit = "" if isinstance(value, bool) else "as Storm computes it"
            out.append(PropertyResult(pctl, value, "user", "user property", value, unit))
            continue
        exact = evaluate_requirement(req, chain).value
        query, complemented = req.storm_query()
        number = float(run(query))
        number = 1.0 - number if complemented else number
        if req.is_query:
            out.append(PropertyResult(pctl, number, "user", "user property", number,
                                      "as Storm computes it", exact))
        else:
            verdict = bool(req.satisfied_by(number))
            out.append(PropertyResult(pctl, verdict, "user", "user property", verdict, "",
                                      exact, number))
    return out
