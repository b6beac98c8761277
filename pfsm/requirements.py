"""Requirements in PCTL, parsed and evaluated exactly on the product chain.

A requirement is one PCTL property over the labels the chain carries (``done``,
``black_seen``, ``collision``, and ``init`` on the start state) and the reward model ``cost``:

======================================  ==================================================
form                                    means
======================================  ==================================================
``P>=p [ F<=k "done" ]``                the probability of the path formula is at least p
``P<=p [ ... ]``, ``P>p``, ``P<p``      likewise; ``P=? [ ... ]`` asks for the value
``R{"cost"}<=c [ C<=k ]``               the cost summed over the first ``k`` steps, at most c
======================================  ==================================================

Path formulas: ``F phi``, ``G phi``, ``X phi``, ``phi U psi``, each of ``F``, ``G``, ``U``
bounded (``F<=k``) or not; state formulas: quoted labels, ``true``, ``false``, ``!``, ``&``,
``|`` and parentheses (``!`` binds tightest, then ``&``, then ``|``).

The model is the one ``pfsm export`` writes and Storm checks: one auxiliary start state (reward
0, labelled ``init`` only) that branches to the chain's initial distribution, so a path is
``start, X_0, X_1, ...`` and **a step bound ``<= T + 1`` covers ``X_0 .. X_T``** (``F<=1201``:
120 s of 0.1 s steps; ``C<=1201`` sums the rewards of ``X_0 .. X_1199``, eq. 1's ``T`` steps).
Formulas are evaluated on the start state too, where every label but ``init`` is false (so
``F<=k !"done"`` holds at once, as in Storm).

Everything is exact linear algebra: bounded until by ``A^k`` with the stopping states made
absorbing (binary powering), unbounded until by a linear solve on the states that can still
reach the target, cumulative reward by binary doubling; :func:`state_values` gives the value at
every state (Storm's "all states" result).  Errors are :class:`~pfsm.errors.InvalidProperty`,
one line naming what was given and what is allowed.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from pfsm.chain import LABELS, Chain
from pfsm.errors import InvalidProperty

__all__ = [
    "REWARDS",
    "START_LABEL",
    "Label",
    "Const",
    "Not",
    "And",
    "Or",
    "Until",
    "Globally",
    "Next",
    "Cumulative",
    "Requirement",
    "RequirementResult",
    "parse_requirement",
    "parse_requirements",
    "MAX_DEPTH",
    "check_depth",
    "evaluate_requirement",
    "evaluate_requirements",
    "state_values",
    "total_violation",
    "augmented",
    "satisfying",
]

#: The reward models a requirement may name.
REWARDS = ("cost",)
#: The label of the auxiliary start state.
START_LABEL = "init"
# A violation that is zero but not satisfied (a strict bound met with equality) still counts.
_MIN_VIOLATION = 1e-12


# --------------------------------------------------------------------------- formulas


@dataclass(frozen=True)
class Label:
    """A quoted label, ``"done"``."""

    name: str

    def text(self) -> str:
        return f'"{self.name}"'


@dataclass(frozen=True)
class Const:
    """``true`` or ``false``."""

    value: bool

    def text(self) -> str:
        return "true" if self.value else "false"


@dataclass(frozen=True)
class Not:
    """``!phi``."""

    arg: object

    def text(self) -> str:
        inner = self.arg.text()
        return "!" + (inner if isinstance(self.arg, (Label, Const)) else f"({inner})")


@dataclass(frozen=True)
class And:
    """``phi & psi``."""

    left: object
    right: object

    def text(self) -> str:
        return f"{_wrapped(self.left)} & {_wrapped(self.right)}"


@dataclass(frozen=True)
class Or:
    """``phi | psi``."""

    left: object
    right: object

    def text(self) -> str:
        return f"{_wrapped(self.left)} | {_wrapped(self.right)}"


def _wrapped(f) -> str:
    return f.text() if isinstance(f, (Label, Const, Not)) else f"({f.text()})"


@dataclass(frozen=True)
class Until:
    """``left U<=bound right`` (``bound`` None: unbounded); ``F phi`` is ``true U phi``."""

    left: object
    right: object
    bound: int | None = None

    def text(self) -> str:
        b = "" if self.bound is None else f"<={self.bound}"
        if self.left == Const(True):
            return f"F{b} {_wrapped(self.right)}"
        return f"{_wrapped(self.left)} U{b} {_wrapped(self.right)}"


@dataclass(frozen=True)
class Globally:
    """``G<=bound phi``: ``phi`` on every state of the first ``bound + 1`` (None: all)."""

    arg: object
    bound: int | None = None

    def text(self) -> str:
        b = "" if self.bound is None else f"<={self.bound}"
        return f"G{b} {_wrapped(self.arg)}"


@dataclass(frozen=True)
class Next:
    """``X phi``: ``phi`` on the second state of the path."""

    arg: object

    def text(self) -> str:
        return f"X {_wrapped(self.arg)}"


@dataclass(frozen=True)
class Cumulative:
    """``C<=bound``: the reward summed over the first ``bound`` states of the path."""

    bound: int

    def text(self) -> str:
        return f"C<={self.bound}"


# --------------------------------------------------------------------------- requirements


@dataclass(frozen=True)
class Requirement:
    """One parsed requirement.

    Attributes
    ----------
    text : str
        The property as given (stripped).
    kind : str
        ``"P"`` (a probability) or ``"R"`` (an expected reward).
    op : str
        ``">="``, ``">"``, ``"<="``, ``"<"`` or ``"=?"`` (a query, no bound to meet).
    threshold : float or None
        The bound ``p`` or ``c`` (None for a query).
    path : Until, Globally, Next or Cumulative
        The path formula.
    reward : str or None
        The reward model of an ``R`` requirement (``"cost"``).
    """

    text: str
    kind: str
    op: str
    threshold: float | None
    path: object
    reward: str | None = None

    @property
    def is_query(self) -> bool:
        return self.op == "=?"

    @property
    def bound(self) -> int | None:
        """The step bound of the path formula (None: unbounded; ``X`` counts as 1)."""
        if isinstance(self.path, Next):
            return 1
        return self.path.bound

    def labels(self) -> list[str]:
        """The labels the requirement names, in order of appearance, without repeats."""
        out: list[str] = []

        def walk(f) -> None:
            if isinstance(f, Label):
                if f.name not in out:
                    out.append(f.name)
            for name in ("arg", "left", "right"):
                if hasattr(f, name):
                    walk(getattr(f, name))

        walk(self.path)
        return out

    def query_text(self) -> str:
        """The ``=?`` form of the property, in the syntax Storm reads (same path formula)."""
        head = "P=?" if self.kind == "P" else f'R{{"{self.reward}"}}=?'
        return f"{head} [ {self.path.text()} ]"

    def storm_query(self) -> tuple[str, bool]:
        """``(PCTL, complemented)``: a query Storm can check for this property's value.

        Storm has no bounded ``G``; ``G<=k phi`` is asked as ``F<=k !phi`` and its value is 1
        minus Storm's (``complemented`` True).
        """
        if isinstance(self.path, Globally) and self.path.bound is not None:
            return f"P=? [ {Until(Const(True), Not(self.path.arg), self.path.bound).text()} ]", True
        return self.query_text(), False

    def satisfied_by(self, value: float) -> bool | None:
        """Whether ``value`` meets the bound (None for a query)."""
        t = self.threshold
        return {">=": value >= t, ">": value > t, "<=": value <= t, "<": value < t}.get(self.op) \
            if not self.is_query else None

    def violation(self, value: float) -> float:
        """How far ``value`` is from meeting the bound: 0 when met, else > 0.

        Probabilities count as they are; a cumulative reward is divided by its number of
        rewarded states (so a cost violation is in eq. 1's unit, comparable with a probability).
        """
        if self.is_query or self.satisfied_by(value):
            return 0.0
        gap = (self.threshold - value) if self.op in (">=", ">") else (value - self.threshold)
        if self.kind == "R":
            gap /= max(1, self.path.bound - 1)
        return max(float(gap), _MIN_VIOLATION)

    def __str__(self) -> str:
        return self.text


@dataclass(frozen=True)
class RequirementResult:
    """A requirement evaluated exactly on one chain.

    Attributes
    ----------
    requirement : Requirement
    value : float
        The probability or expected reward at the start state.
    satisfied : bool or None
        Whether the bound is met (None for a query).
    violation : float
        0 when met; else how far from it (:meth:`Requirement.violation`).
    """

    requirement: Requirement
    value: float
    satisfied: bool | None
    violation: float

    @property
    def property(self) -> str:
        return self.requirement.text

    def to_dict(self) -> dict:
        return {"property": self.property, "value": self.value, "satisfied": self.satisfied,
                "violation": self.violation}


# --------------------------------------------------------------------------- parsing

_TOKEN = re.compile(r"""
    \s*(?:
      (?P<string>"[^"]*")
    | (?P<number>\d+(?:\.\d*)?(?:[eE][-+]?\d+)?|\.\d+(?:[eE][-+]?\d+)?)
    | (?P<op><=|>=|=\?|<|>|!|&|\||\(|\)|\[|\]|\{|\})
    | (?P<word>[A-Za-z_][A-Za-z_0-9]*)
    | (?P<bad>\S)
    )""", re.X)


class _Parser:
    def __init__(self, text: str, labels: Sequence[str], rewards: Sequence[str]) -> None:
        self.text = text
        self.labels = tuple(labels)
        self.rewards = tuple(rewards)
        self.tokens: list[tuple[str, str, int]] = []
        for m in _TOKEN.finditer(text):
            kind = m.lastgroup
            if kind is None:
                continue
            value = m.group(kind)
            if kind == "bad":
                self.fail(f"unexpected character {value!r}", m.start(kind))
            self.tokens.append((kind, value, m.start(kind)))
        self.i = 0

    # -- helpers
    def fail(self, what: str, pos: int | None = None) -> None:
        if pos is None:
            pos = self.tokens[self.i][2] if self.i < len(self.tokens) else len(self.text)
        raise InvalidProperty(
            f"property {self.text!r}: {what} at character {pos + 1}; allowed: "
            'P>=p [ path ], P<=p [ path ], P=? [ path ], R{"cost"}<=c [ C<=k ] with paths '
            'F phi, G phi, X phi, phi U psi (F, G, U optionally bounded <=k) over '
            + ", ".join(f'"{x}"' for x in self.labels) + ", true, false, !, &, |, ( )")

    def peek(self) -> tuple[str, str, int] | None:
        return self.tokens[self.i] if self.i < len(self.tokens) else None

    def take(self, value: str | None = None, kind: str | None = None) -> str:
        tok = self.peek()
        if tok is None or (value is not None and tok[1] != value) or (kind and tok[0] != kind):
            want = repr(value) if value is not None else kind
            found = "the end" if tok is None else repr(tok[1])
            self.fail(f"expected {want}, found {found}")
        self.i += 1
        return tok[1]

    def at(self, value: str) -> bool:
        tok = self.peek()
        return tok is not None and tok[1] == value

    # -- grammar
    def requirement(self) -> Requirement:
        head = self.take(kind="word")
        reward = None
        if head == "R":
            self.take("{")
            name = self.take(kind="string")[1:-1]
            if name not in self.rewards:
                raise InvalidProperty(
                    f"property {self.text!r} names the unknown reward model {name!r}; reward "
                    "models: " + ", ".join(f'"{x}"' for x in self.rewards))
            self.take("}")
            reward = name
        elif head != "P":
            self.i -= 1
            self.fail(f"a requirement starts with P or R, not {head!r}")
        op = self.take(kind="op")
        if op not in (">=", ">", "<=", "<", "=?"):
            self.i -= 1
            self.fail(f"expected a comparison (>=, >, <=, <) or =?, found {op!r}")
        threshold = None
        if op != "=?":
            threshold = float(self.take(kind="number"))
            if head == "P" and not 0.0 <= threshold <= 1.0:
                self.i -= 1
                self.fail(f"probability bound {threshold:g} is not in [0, 1]")
        self.take("[")
        path = self.cumulative() if head == "R" else self.path()
        self.take("]")
        if self.peek() is not None:
            self.fail(f"unexpected {self.peek()[1]!r} after the property")
        return Requirement(self.text, head, op, threshold, path, reward)

    def cumulative(self) -> Cumulative:
        if not self.at("C"):
            self.fail("a reward requirement needs the cumulative path C<=k")
        self.take("C")
        bound = self.step_bound(required=True)
        return Cumulative(bound)

    def step_bound(self, required: bool = False) -> int | None:
        if self.at("<="):
            self.take("<=")
            tok = self.peek()
            text = self.take(kind="number")
            if not re.fullmatch(r"\d+", text):
                self.i -= 1
                self.fail(f"step bound {text} is not a whole number of steps", tok[2])
            return int(text)
        if self.at("<") or self.at(">=") or self.at(">"):
            self.fail("only step bounds of the form <=k are allowed")
        if required:
            self.fail("expected a step bound <=k")
        return None

    def path(self):
        if self.at("F") or self.at("G"):
            which = self.take()
            bound = self.step_bound()
            arg = self.state()
            return Until(Const(True), arg, bound) if which == "F" else Globally(arg, bound)
        if self.at("X"):
            self.take("X")
            return Next(self.state())
        left = self.state()
        if not self.at("U"):
            self.fail("expected a path formula (F, G, X or U)")
        self.take("U")
        bound = self.step_bound()
        return Until(left, self.state(), bound)

    def state(self):
        left = self.conjunction()
        while self.at("|"):
            self.take("|")
            left = Or(left, self.conjunction())
        return left

    def conjunction(self):
        left = self.unary()
        while self.at("&"):
            self.take("&")
            left = And(left, self.unary())
        return left

    def unary(self):
        tok = self.peek()
        if tok is None:
            self.fail("expected a state formula, found the end")
        kind, value, pos = tok
        if value == "!":
            self.take("!")
            return Not(self.unary())
        if value == "(":
            self.take("(")
            inner = self.state()
            self.take(")")
            return inner
        if kind == "string":
            name = value[1:-1]
            if name not in self.labels:
                raise InvalidProperty(
                    f"property {self.text!r} names the unknown label {name!r}; labels: "
                    + ", ".join(f'"{x}"' for x in self.labels))
            self.take()
            return Label(name)
        if value in ("true", "false"):
            self.take()
            return Const(value == "true")
        self.fail(f"expected a quoted label, true, false, ! or (, found {value!r}")


def parse_requirement(text: str, *, labels: Iterable[str] | None = None,
                      rewards: Iterable[str] = REWARDS) -> Requirement:
    """Parse one requirement; :class:`InvalidProperty` names what is wrong and what is allowed.

    Parameters
    ----------
    text : str
        The property, e.g. ``'P>=0.9 [ F<=1201 "done" ]'``.
    labels : iterable of str, optional
        The labels allowed (default: the chain's, :data:`pfsm.chain.LABELS`, and ``init``).
    rewards : iterable of str
        The reward models allowed (``cost``).
    """
    if not isinstance(text, str) or not text.strip():
        raise InvalidProperty('empty property; give PCTL such as \'P>=0.9 [ F<=1201 "done" ]\'')
    check_depth(text)
    allowed = (*LABELS, START_LABEL) if labels is None else tuple(labels)
    return _Parser(text.strip(), allowed, tuple(rewards)).requirement()


#: How deep a property may nest (brackets, parentheses and negations): far beyond any property
#: a person writes, well within what a recursive parser (ours, Storm's) can read.
MAX_DEPTH = 64


def check_depth(text: str) -> None:
    """:class:`InvalidProperty` when ``text`` nests deeper than :data:`MAX_DEPTH`."""
    depth = deepest = run = 0
    for ch in text:
        if ch in "([":
            depth += 1
        elif ch in ")]":
            depth = max(0, depth - 1)
        if ch == "!":
            run += 1
        elif not ch.isspace():
            run = 0
        deepest = max(deepest, depth + run)
        if deepest > MAX_DEPTH:
            raise InvalidProperty(f"property {text[:40]!r}... nests deeper than {MAX_DEPTH} "
                                  "levels of brackets, parentheses and negations; allowed: at "
                                  f"most {MAX_DEPTH}")


def parse_requirements(texts: Iterable[str], **kwargs) -> tuple[Requirement, ...]:
    """:func:`parse_requirement` of each text, in order."""
    return tuple(parse_requirement(t, **kwargs) for t in texts)


# --------------------------------------------------------------------------- evaluation


@dataclass(frozen=True, eq=False)
class _Model:
    """The chain with the auxiliary start state 0 (``P`` ``(n+1, n+1)``)."""

    P: np.ndarray
    labels: dict[str, np.ndarray]
    reward: np.ndarray


def augmented(chain: Chain) -> _Model:
    """The model Storm checks: the chain with the auxiliary start state as state 0.

    Returns an object with ``P`` ``(n + 1, n + 1)``, ``labels`` (each ``(n + 1,)`` bool, with
    ``init`` true on state 0 only) and ``reward`` ``(n + 1,)`` (0 on state 0).
    """
    n = chain.n_states
    P = np.zeros((n + 1, n + 1))
    P[0, 1:] = chain.initial
    P[1:, 1:] = chain.P
    labels = {name: np.concatenate([[False], np.asarray(mask, bool)])
              for name, mask in chain.labels.items()}
    labels[START_LABEL] = np.zeros(n + 1, dtype=bool)
    labels[START_LABEL][0] = True
    return _Model(P, labels, np.concatenate([[0.0], np.asarray(chain.reward, float)]))


def satisfying(f, model: _Model) -> np.ndarray:
    """``(N,)`` bool: the states of ``model`` (:func:`augmented`) where state formula ``f`` holds."""
    n = model.P.shape[0]
    if isinstance(f, Label):
        if f.name not in model.labels:
            raise InvalidProperty(f"label {f.name!r} is not on this chain; labels: "
                                  + ", ".join(f'"{x}"' for x in model.labels))
        return model.labels[f.name]
    if isinstance(f, Const):
        return np.full(n, f.value)
    if isinstance(f, Not):
        return ~satisfying(f.arg, model)
    if isinstance(f, And):
        return satisfying(f.left, model) & satisfying(f.right, model)
    if isinstance(f, Or):
        return satisfying(f.left, model) | satisfying(f.right, model)
    raise InvalidProperty(f"{f!r} is not a state formula")


def _power_apply(A: np.ndarray, v: np.ndarray, k: int) -> np.ndarray:
    """``A^k v`` by binary powering."""
    out = v.astype(float).copy()
    B = A
    while k:
        if k & 1:
            out = B @ out
        k >>= 1
        if k:
            B = B @ B
    return out


def _until(model: _Model, left: np.ndarray, right: np.ndarray, bound: int | None) -> np.ndarray:
    """``P(left U<=bound right)`` from every state, ``(N,)``."""
    P = model.P
    stop = right | ~left
    if bound is not None:
        A = P.copy()
        A[stop] = 0.0
        A[stop, stop] = 1.0
        return np.clip(_power_apply(A, right, int(bound)), 0.0, 1.0)
    # States from which `right` is reachable through `left` states: the rest have value 0.
    can = right.copy()
    support = P > 0
    while True:
        grow = left & ~can & (support[:, can].any(axis=1))
        if not grow.any():
            break
        can |= grow
    # States that cannot fall into a value-0 state before `right` have value exactly 1 (as
    # Storm's graph analysis gives), so certain events stay certain despite rounding.
    unsure = ~can
    while True:
        grow = left & ~right & ~unsure & (support[:, unsure].any(axis=1))
        if not grow.any():
            break
        unsure |= grow
    out = (~unsure).astype(float)
    todo = can & ~right & unsure
    if todo.any():
        Q = P[np.ix_(todo, todo)]
        b = P[np.ix_(todo, ~unsure)].sum(axis=1)
        out[todo] = np.linalg.solve(np.eye(int(todo.sum())) - Q, b)
    return np.clip(out, 0.0, 1.0)


def _cumulative(model: _Model, bound: int) -> np.ndarray:
    """``sum_{j < bound} P^j r`` from every state, by binary doubling, ``(N,)``."""
    P, r = model.P, model.reward
    total = np.zeros_like(r)
    offset = np.eye(P.shape[0])
    w, A, k = r.copy(), P, int(bound)
    while k:
        if k & 1:
            total = total + offset @ w
            offset = offset @ A
        k >>= 1
        if k:
            w = w + A @ w
            A = A @ A
    return total


def _path_values(req: Requirement, model: _Model) -> np.ndarray:
    path = req.path
    if isinstance(path, Cumulative):
        return _cumulative(model, path.bound)
    if isinstance(path, Until):
        return _until(model, satisfying(path.left, model), satisfying(path.right, model), path.bound)
    if isinstance(path, Globally):
        everything = np.ones(model.P.shape[0], dtype=bool)
        return 1.0 - _until(model, everything, ~satisfying(path.arg, model), path.bound)
    if isinstance(path, Next):
        return np.clip(model.P @ satisfying(path.arg, model).astype(float), 0.0, 1.0)
    raise InvalidProperty(f"{path!r} is not a path formula")


def _as_requirement(req: Requirement | str) -> Requirement:
    return req if isinstance(req, Requirement) else parse_requirement(req)


def state_values(req: Requirement | str, chain: Chain) -> np.ndarray:
    """The value of ``req``'s probability or reward from every state, ``(n + 1,)``.

    Entry 0 is the auxiliary start state (the requirement's value), entry ``i + 1`` chain state
    ``i`` taken as the first state of the path.
    """
    req = _as_requirement(req)
    return _path_values(req, augmented(chain))


def evaluate_requirement(req: Requirement | str, chain: Chain) -> RequirementResult:
    """``req`` evaluated exactly on ``chain`` (at the auxiliary start state)."""
    req = _as_requirement(req)
    value = float(_path_values(req, augmented(chain))[0])
    return RequirementResult(req, value, req.satisfied_by(value), req.violation(value))


def evaluate_requirements(reqs: Sequence[Requirement | str], chain: Chain
                          ) -> tuple[RequirementResult, ...]:
    """Every requirement on one chain (the augmented model is built once)."""
    reqs = [_as_requirement(r) for r in reqs]
    if not reqs:
        return ()
    model = augmented(chain)
    out = []
    for r in reqs:
        value = float(_path_values(r, model)[0])
        out.append(RequirementResult(r, value, r.satisfied_by(value), r.violation(value)))
    return tuple(out)


def total_violation(results: Iterable[RequirementResult]) -> float:
    """The sum of the violations: 0 exactly when every requirement is met."""
    return float(math.fsum(r.violation for r in results))
