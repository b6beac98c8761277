"""The FSM-encoding grammar of the paper (Sec. III-A, eq. 2, Tables I and II).

An FSM with ``N_S`` behaviour slots is the mixed-integer vector ``[B D C A_B A_C]``:

- ``B``  (``N_S`` values): behaviour id of each slot (Table I, 1..3);
- ``D``  (``N_D = N_S (N_S - 1)`` values): destination slot of each transition, **0-based** as in
  Fig. 2; transitions are ordered by source slot, ``N_S - 1`` per slot;
- ``C``  (``N_C N_D`` values): condition ids of each transition (Table II, 0..6), a conjunction;
- ``A_B`` (``N_BP N_S`` values in [0, 1]): behaviour parameters, ``N_BP`` per slot;
- ``A_C`` (``N_CP N_C N_D`` values in [0, 1]): condition parameters, ``N_CP`` per condition.

``decode`` turns a vector into an immutable :class:`Fsm`, ``encode`` turns it back, losslessly.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pfsm.errors import InvalidShape, InvalidVector

__all__ = [
    "Behavior",
    "Condition",
    "Registry",
    "BEHAVIORS",
    "CONDITIONS",
    "PARTS",
    "FsmShape",
    "DEFAULT_SHAPE",
    "State",
    "Guard",
    "Transition",
    "Fsm",
    "MANUAL_VECTOR",
    "MANUAL_FSM",
    "parse_vector",
    "validate",
    "decode",
    "encode",
    "split",
    "join",
    "default_continuous",
    "complete",
    "canonical",
    "canonical_discrete",
    "count_canonical_discrete",
    "enumerate_discrete",
    "enumerate_canonical_discrete",
    "discrete_bounds",
    "vector_bounds",
]


# --------------------------------------------------------------------------- registries


@dataclass(frozen=True)
class Behavior:
    """A basic behaviour of Table I; ``defaults`` are its parameters when a vector gives none."""

    id: int
    short: str
    name: str
    params: tuple[str, ...]
    defaults: tuple[float, ...] = ()


@dataclass(frozen=True)
class Condition:
    """A transition condition of Table II; ``short`` names it by meaning; ``defaults`` are its
    parameters when a vector gives none."""

    id: int
    short: str
    description: str
    params: tuple[str, ...]
    defaults: tuple[float, ...] = ()


class Registry(Mapping[int, Any]):
    """Id-keyed registry that later modules may extend with :meth:`register`."""

    def __init__(self, kind: str, items: Sequence[Any]):
        self.kind = kind
        self._items: dict[int, Any] = {}
        for item in items:
            self.register(item)

    def register(self, item: Any) -> None:
        if item.id in self._items:
            raise ValueError(f"{self.kind} id {item.id} is already registered")
        self._items[item.id] = item

    def __getitem__(self, key: int) -> Any:
        return self._items[key]

    def __iter__(self) -> Iterator[int]:
        return iter(sorted(self._items))

    def __len__(self) -> int:
        return len(self._items)

    def by_short(self, short: str) -> Any:
        for item in self._items.values():
            if item.short.upper() == short.upper():
                return item
        allowed = ", ".join(i.short for i in self._items.values())
        raise KeyError(f"unknown {self.kind} {short!r}; allowed: {allowed}")

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(sorted(self._items))

    def allowed_text(self) -> str:
        ids = self.ids
        if ids == tuple(range(ids[0], ids[-1] + 1)):
            return f"an integer in {ids[0]}..{ids[-1]}"
        return "one of " + ", ".join(map(str, ids))


BEHAVIORS = Registry(
    "behavior",
    [
        # Fig. 2's parameters of each behaviour: Braitenberg cruises at 0.10 m/s and reacts
        # from 0.088 m (Table V's sensor range); light following runs at 0.20 m/s (Table V's v^LF).
        Behavior(1, "BB", "Braitenberg obstacle avoidance", ("aggressivity", "distance threshold"),
                 (0.5, 0.25)),
        Behavior(2, "LF", "light following", ("aggressivity", "unused"), (0.5, 0.0)),
        Behavior(3, "SP", "stop", ("unused", "unused"), (0.5, 0.0)),
    ],
)

CONDITIONS = Registry(
    "condition",
    [
        # Threshold 0.25: infrared 256 of 1023 is the reading at Table V's 0.09 m sensor range,
        # so "in range" on the robot is "in range" on the chain; on the ground sensors it is a
        # band of +-0.125 around black (0), grey (0.5) and white (1), far outside their noise.
        Condition(0, "always", "always true", ("unused",), (0.25,)),
        Condition(1, "grey_floor", "above grey floor", ("sensor threshold",), (0.25,)),
        Condition(2, "white_floor", "above white floor", ("sensor threshold",), (0.25,)),
        Condition(3, "obstacle", "obstacles in range", ("sensor threshold",), (0.25,)),
        Condition(4, "no_obstacle", "no obstacles in range", ("sensor threshold",), (0.25,)),
        Condition(5, "black_floor", "above black floor", ("sensor threshold",), (0.25,)),
        Condition(6, "black_seen", "above black floor at any time so far", ("sensor threshold",),
                  (0.25,)),
    ],
)

PARTS = ("B", "D", "C", "A_B", "A_C")


# --------------------------------------------------------------------------- shape


@dataclass(frozen=True)
class FsmShape:
    """Sizes of the grammar: ``(N_S, N_C, N_BP, N_CP)``; the paper's default is (2, 2, 2, 1)."""

    n_states: int = 2
    n_conditions: int = 2
    n_behavior_params: int = 2
    n_condition_params: int = 1

    def __post_init__(self) -> None:
        for name, low in (
            ("n_states", 1),
            ("n_conditions", 1),
            ("n_behavior_params", 0),
            ("n_condition_params", 0),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise InvalidShape(f"{name} = {value!r}; allowed: an integer >= {low}")

    @property
    def n_transitions(self) -> int:
        """``N_D = N_S (N_S - 1)``."""
        return self.n_states * (self.n_states - 1)

    @property
    def n_vars(self) -> int:
        """``N_V = N_S (N_S + N_BP + N_C (N_S - 1)(1 + N_CP))`` (paper, Sec. III-A)."""
        n_s, n_c = self.n_states, self.n_conditions
        return n_s * (n_s + self.n_behavior_params + n_c * (n_s - 1) * (1 + self.n_condition_params))

    @property
    def sizes(self) -> dict[str, int]:
        n_d = self.n_transitions
        return {
            "B": self.n_states,
            "D": n_d,
            "C": self.n_conditions * n_d,
            "A_B": self.n_behavior_params * self.n_states,
            "A_C": self.n_condition_params * self.n_conditions * n_d,
        }

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for part, size in self.sizes.items():
            out[part] = slice(start, start + size)
            start += size
        return out

    @property
    def n_discrete(self) -> int:
        s = self.sizes
        return s["B"] + s["D"] + s["C"]

    @property
    def n_continuous(self) -> int:
        s = self.sizes
        return s["A_B"] + s["A_C"]

    def part_of(self, position: int) -> tuple[str, int]:
        """The part holding vector position ``position`` and the offset inside it."""
        for part, sl in self.slices.items():
            if sl.start <= position < sl.stop:
                return part, position - sl.start
        raise IndexError(position)

    def as_tuple(self) -> tuple[int, int, int, int]:
        return (self.n_states, self.n_conditions, self.n_behavior_params, self.n_condition_params)


DEFAULT_SHAPE = FsmShape()


# --------------------------------------------------------------------------- FSM objects


@dataclass(frozen=True)
class State:
    """A behaviour slot: its index, behaviour id (Table I) and parameters in [0, 1]."""

    index: int
    behavior: int
    params: tuple[float, ...]

    @property
    def behavior_short(self) -> str:
        return BEHAVIORS[self.behavior].short


@dataclass(frozen=True)
class Guard:
    """One condition of a transition: its id (Table II) and parameters in [0, 1]."""

    id: int
    params: tuple[float, ...]

    @property
    def name(self) -> str:
        return CONDITIONS[self.id].short


@dataclass(frozen=True)
class Transition:
    """Transition ``index`` from ``source`` to ``destination``, firing when all guards hold."""

    index: int
    source: int
    destination: int
    conditions: tuple[Guard, ...]


@dataclass(frozen=True)
class Fsm:
    """An immutable FSM decoded from a vector. State 0 is initial."""

    shape: FsmShape
    states: tuple[State, ...]
    transitions: tuple[Transition, ...]
    initial_state: int = 0

    @property
    def behaviors(self) -> tuple[int, ...]:
        return tuple(s.behavior for s in self.states)

    def transitions_from(self, source: int) -> tuple[Transition, ...]:
        """Transitions of ``source`` in vector order (the order the controller tries them)."""
        k = self.shape.n_states - 1
        return self.transitions[source * k : (source + 1) * k]

    @property
    def vector(self) -> np.ndarray:
        return encode(self)

    def to_dict(self) -> dict[str, Any]:
        """The ``pfsm decode --json`` object of ``docs/cli.md``."""
        return {
            "shape": dict(
                zip(("N_S", "N_C", "N_BP", "N_CP"), self.shape.as_tuple(), strict=True)
            ),
            "initial_state": self.initial_state,
            "states": [
                {
                    "index": s.index,
                    "behavior": s.behavior_short,
                    "behavior_id": s.behavior,
                    "params": list(s.params),
                }
                for s in self.states
            ],
            "transitions": [
                {
                    "index": t.index,
                    "source": t.source,
                    "destination": t.destination,
                    "conditions": [
                        {"id": g.id, "name": g.name, "param": g.params[0] if g.params else None,
                         "params": list(g.params)}
                        for g in t.conditions
                    ],
                }
                for t in self.transitions
            ],
            "vector": [_json_number(v) for v in encode(self)],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Fsm:
        """Inverse of :meth:`to_dict` (``pfsm encode FSM.json``)."""
        return fsm_from_dict(data)

    def describe(self) -> str:
        """The FSM in words, one line per state and transition."""
        lines = []
        for s in self.states:
            beh = BEHAVIORS[s.behavior]
            ps = ", ".join(
                f"{name}={v:g}" for name, v in zip(beh.params, s.params) if name != "unused"
            )
            init = " (initial)" if s.index == self.initial_state else ""
            lines.append(f"state {s.index}{init}: {beh.short} {beh.name}" + (f" [{ps}]" if ps else ""))
        for t in self.transitions:
            conds = " AND ".join(_guard_text(g) for g in t.conditions)
            lines.append(f"  transition {t.index}: {t.source} -> {t.destination} when {conds}")
        return "\n".join(lines)

    def _repr_svg_(self) -> str | None:
        """Jupyter shows an FSM as its diagram, drawn by the installed :data:`SVG_DRAWERS`."""
        return SVG_DRAWERS[-1](self) if SVG_DRAWERS else None


#: Functions ``Fsm -> SVG text`` for notebooks; :mod:`pfsm.render` adds its own on import, so
#: the grammar, which everything else builds on, never imports the renderer.
SVG_DRAWERS: list[Callable[[Fsm], str]] = []


def _guard_text(g: Guard) -> str:
    cond = CONDITIONS[g.id]
    if g.id == 0 or not g.params:
        return cond.description
    return f"{cond.description} (threshold {g.params[0]:g})"


def _json_number(v: float) -> float | int:
    return int(v) if float(v).is_integer() and abs(v) < 2**53 else float(v)


# --------------------------------------------------------------------------- parsing


_SEPARATORS = re.compile(r"[\s,;]+")


def parse_vector(text: str | Sequence[float] | np.ndarray) -> np.ndarray:
    """Parse a vector as the paper prints it: ``"[1 2 1 0 4 6 3 3 0.5 ...]"``.

    Brackets are optional; values are separated by spaces and/or commas.
    """
    if not isinstance(text, str):
        try:
            arr = np.asarray(text, dtype=float)
        except (TypeError, ValueError) as exc:
            raise InvalidVector(f"cannot read {text!r} as a vector of numbers") from exc
        if arr.ndim != 1:
            raise InvalidVector(f"a vector must be one-dimensional, got shape {arr.shape}")
        return arr.copy()
    body = text.strip()
    if body.startswith("[") and body.endswith("]"):
        body = body[1:-1]
    tokens = [t for t in _SEPARATORS.split(body) if t]
    if not tokens:
        raise InvalidVector(f"empty vector {text!r}; give numbers like \"[1 2 1 0 4 6 3 3 ...]\"")
    values = []
    for i, tok in enumerate(tokens):
        try:
            values.append(float(tok))
        except ValueError:
            raise InvalidVector(
                f"position {i}: {tok!r} is not a number (vector {text!r})"
            ) from None
    return np.array(values, dtype=float)


# --------------------------------------------------------------------------- validation


def _fail(shape: FsmShape, pos: int, value: float, allowed: str) -> InvalidVector:
    part, offset = shape.part_of(pos)
    return InvalidVector(
        f"position {pos} (part {part}[{offset}]): value {value!r} is not allowed; "
        f"allowed: {allowed}"
    )


def validate(vector: Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE,
             *, discrete_only: bool = False) -> np.ndarray:
    """Check a vector against its shape and the grammar; return it as a float array.

    Raises :class:`~pfsm.errors.InvalidVector` naming the position, the part, the value and
    what is allowed.
    """
    v = parse_vector(vector) if isinstance(vector, str) else np.asarray(vector, dtype=float)
    if v.ndim != 1:
        raise InvalidVector(f"a vector must be one-dimensional, got shape {v.shape}")
    expected = shape.n_discrete if discrete_only else shape.n_vars
    if v.size != expected:
        what = "discrete part (B D C)" if discrete_only else "vector"
        also = ""
        if not discrete_only and v.size == shape.n_discrete:
            also = " (this is a discrete-only vector; complete it with `complete`)"
        raise InvalidVector(
            f"the {what} has {v.size} values; shape (N_S, N_C, N_BP, N_CP) = "
            f"{shape.as_tuple()} needs {expected}{also}"
        )
    sl = shape.slices
    checks = (
        ("B", BEHAVIORS.ids, BEHAVIORS.allowed_text() + " (behaviour id, Table I)"),
        ("D", tuple(range(shape.n_states)), f"an integer in 0..{shape.n_states - 1} (0-based slot)"),
        ("C", CONDITIONS.ids, CONDITIONS.allowed_text() + " (condition id, Table II)"),
    )
    for part, ids, allowed in checks:
        for pos in range(sl[part].start, sl[part].stop):
            x = v[pos]
            if not np.isfinite(x) or not float(x).is_integer() or int(x) not in ids:
                raise _fail(shape, pos, float(x), allowed)
    if not discrete_only:
        for pos in range(sl["A_B"].start, sl["A_C"].stop):
            x = v[pos]
            if not np.isfinite(x) or not 0.0 <= x <= 1.0:
                raise _fail(shape, pos, float(x), "a number in [0, 1] (parameter)")
    return v


# --------------------------------------------------------------------------- decode / encode


def decode(vector: str | Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE) -> Fsm:
    """Decode a full vector (eq. 2) into an immutable :class:`Fsm`."""
    v = validate(vector, shape)
    sl = shape.slices
    n_s, n_c = shape.n_states, shape.n_conditions
    n_bp, n_cp = shape.n_behavior_params, shape.n_condition_params
    B, D, C = v[sl["B"]], v[sl["D"]], v[sl["C"]]
    A_B, A_C = v[sl["A_B"]], v[sl["A_C"]]
    states = tuple(
        State(q, int(B[q]), tuple(float(a) for a in A_B[q * n_bp : (q + 1) * n_bp]))
        for q in range(n_s)
    )
    transitions = []
    for t in range(shape.n_transitions):
        guards = tuple(
            Guard(
                int(C[t * n_c + j]),
                tuple(float(a) for a in A_C[(t * n_c + j) * n_cp : (t * n_c + j + 1) * n_cp]),
            )
            for j in range(n_c)
        )
        transitions.append(Transition(t, t // max(n_s - 1, 1), int(D[t]), guards))
    return Fsm(shape, states, tuple(transitions), 0)


def encode(fsm: Fsm) -> np.ndarray:
    """Encode an :class:`Fsm` back into its vector (the inverse of :func:`decode`)."""
    shape = fsm.shape
    B = [s.behavior for s in fsm.states]
    D = [t.destination for t in fsm.transitions]
    C = [g.id for t in fsm.transitions for g in t.conditions]
    A_B = [p for s in fsm.states for p in s.params]
    A_C = [p for t in fsm.transitions for g in t.conditions for p in g.params]
    v = np.array(B + D + C + A_B + A_C, dtype=float)
    if v.size != shape.n_vars:
        raise InvalidVector(
            f"FSM does not match its shape {shape.as_tuple()}: {v.size} values, "
            f"{shape.n_vars} expected"
        )
    return v


def fsm_from_dict(data: Mapping[str, Any]) -> Fsm:
    """Build an FSM from the ``decode --json`` object (shape, states, transitions)."""
    try:
        sh = data.get("shape", {})
        shape = FsmShape(
            int(sh.get("N_S", len(data["states"]))),
            int(sh.get("N_C", 2)),
            int(sh.get("N_BP", 2)),
            int(sh.get("N_CP", 1)),
        )
        B, A_B = [], []
        for s in sorted(data["states"], key=lambda s: s["index"]):
            beh = s.get("behavior_id", s.get("behavior"))
            B.append(BEHAVIORS.by_short(beh).id if isinstance(beh, str) else beh)
            A_B.extend(s.get("params", []))
        D, C, A_C = [], [], []
        for t in sorted(data["transitions"], key=lambda t: t.get("index", 0)):
            D.append(t["destination"])
            for g in t["conditions"]:
                C.append(g["id"])
                ps = g.get("params")
                if ps is None:
                    ps = [] if g.get("param") is None else [g["param"]]
                A_C.extend(ps)
    except (KeyError, TypeError, AttributeError) as exc:
        raise InvalidVector(
            f"FSM JSON is missing or misnames {exc}; expected the object `pfsm decode --json` "
            "prints (keys shape, states, transitions)"
        ) from None
    return decode(np.array(B + D + C + A_B + A_C, dtype=float), shape)


# --------------------------------------------------------------------------- parts


def split(vector: Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE
          ) -> tuple[np.ndarray, np.ndarray]:
    """Split a full vector into its discrete part ``B D C`` and continuous part ``A_B A_C``."""
    v = validate(vector, shape)
    return v[: shape.n_discrete].copy(), v[shape.n_discrete :].copy()


def join(discrete: Sequence[float] | np.ndarray, continuous: Sequence[float] | np.ndarray,
         shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """Join a discrete and a continuous part into a full (validated) vector."""
    d = np.asarray(discrete, dtype=float)
    c = np.asarray(continuous, dtype=float)
    if c.size != shape.n_continuous:
        raise InvalidVector(
            f"the continuous part (A_B A_C) has {c.size} values; shape {shape.as_tuple()} "
            f"needs {shape.n_continuous}"
        )
    return validate(np.concatenate([d, c]), shape)


def _padded(values: Sequence[float], n: int) -> list[float]:
    return (list(values) + [0.5] * n)[:n]


def default_continuous(discrete: Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE
                       ) -> np.ndarray:
    """The continuous part a discrete part gets: every slot its behaviour's defaults, every
    condition its kind's default threshold (0.5 where a registry gives no default).

    Defaults follow the behaviour, not the slot: a Braitenberg in slot 1 keeps Braitenberg's
    distance threshold instead of inheriting light following's, so a discrete part means the
    same robot behaviour wherever a behaviour sits (``docs/cli.md``, "FSM vectors").
    """
    d = validate(discrete, shape, discrete_only=True) if np.size(discrete) == shape.n_discrete \
        else validate(discrete, shape)[: shape.n_discrete]
    sl = shape.slices
    a_b = [x for b in d[sl["B"]] for x in _padded(BEHAVIORS[int(b)].defaults,
                                                  shape.n_behavior_params)]
    a_c = [x for c in d[sl["C"]] for x in _padded(CONDITIONS[int(c)].defaults,
                                                  shape.n_condition_params)]
    return np.array(a_b + a_c, dtype=float)


def complete(vector: str | Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE
             ) -> np.ndarray:
    """Return a full vector: a discrete-only one gets :func:`default_continuous`."""
    v = parse_vector(vector) if isinstance(vector, str) else np.asarray(vector, dtype=float)
    if v.ndim == 1 and v.size == shape.n_discrete and shape.n_continuous > 0:
        validate(v, shape, discrete_only=True)
        return join(v, default_continuous(v, shape), shape)
    return validate(v, shape)


# --------------------------------------------------------------------------- canonical form


def canonical(vector: Sequence[float] | np.ndarray, shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """The canonical vector: inside each transition, conditions (with their parameters) sorted.

    The conditions of a transition form a conjunction, so their order does not change how the
    FSM behaves; sorting by (id, parameters) picks one representative per class.
    """
    v = validate(vector, shape)
    out = v.copy()
    sl = shape.slices
    n_c, n_cp = shape.n_conditions, shape.n_condition_params
    C, A_C = v[sl["C"]], v[sl["A_C"]]
    newC, newA = C.copy(), A_C.copy()
    for t in range(shape.n_transitions):
        guards = [
            (C[t * n_c + j], tuple(A_C[(t * n_c + j) * n_cp : (t * n_c + j + 1) * n_cp]))
            for j in range(n_c)
        ]
        guards.sort()
        for j, (cid, ps) in enumerate(guards):
            newC[t * n_c + j] = cid
            newA[(t * n_c + j) * n_cp : (t * n_c + j + 1) * n_cp] = ps
    out[sl["C"]], out[sl["A_C"]] = newC, newA
    return out


def canonical_discrete(discrete: np.ndarray, shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """Canonical form of discrete parts, vectorised: ``(..., N_discrete)`` integer array."""
    d = np.array(discrete, dtype=np.int64, copy=True)
    sl = shape.slices
    n_c = shape.n_conditions
    C = d[..., sl["C"]].reshape(*d.shape[:-1], shape.n_transitions, n_c)
    d[..., sl["C"]] = np.sort(C, axis=-1).reshape(*d.shape[:-1], -1)
    return d


def count_canonical_discrete(shape: FsmShape = DEFAULT_SHAPE) -> int:
    """Closed form: ``|B|^N_S * N_S^N_D * multiset(|C|, N_C)^N_D`` distinct canonical FSMs."""
    n_b, n_cond = len(BEHAVIORS), len(CONDITIONS)
    multisets = math.comb(n_cond + shape.n_conditions - 1, shape.n_conditions)
    return n_b**shape.n_states * shape.n_states**shape.n_transitions * multisets**shape.n_transitions


def discrete_values(shape: FsmShape = DEFAULT_SHAPE) -> list[tuple[int, ...]]:
    """Allowed values of every discrete position, in vector order."""
    return (
        [BEHAVIORS.ids] * shape.n_states
        + [tuple(range(shape.n_states))] * shape.n_transitions
        + [CONDITIONS.ids] * (shape.n_conditions * shape.n_transitions)
    )


def enumerate_discrete(shape: FsmShape = DEFAULT_SHAPE) -> np.ndarray:
    """Every discrete part of the grammar, ``(n, N_discrete)`` int array (86,436 for default)."""
    values = discrete_values(shape)
    total = math.prod(len(v) for v in values)
    if total > 5_000_000:
        raise InvalidShape(
            f"shape {shape.as_tuple()} has {total} discrete vectors; enumeration is limited to 5e6"
        )
    grids = np.meshgrid(*[np.array(v, dtype=np.int64) for v in values], indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def enumerate_canonical_discrete(shape: FsmShape = DEFAULT_SHAPE) -> Iterator[tuple[int, ...]]:
    """Every canonical discrete part, generated directly (conditions as sorted multisets)."""
    n_s, n_d = shape.n_states, shape.n_transitions
    cond_sets = list(itertools.combinations_with_replacement(CONDITIONS.ids, shape.n_conditions))
    for B in itertools.product(BEHAVIORS.ids, repeat=n_s):
        for D in itertools.product(range(n_s), repeat=n_d):
            for Cs in itertools.product(cond_sets, repeat=n_d):
                yield B + D + tuple(c for cs in Cs for c in cs)


def discrete_bounds(shape: FsmShape = DEFAULT_SHAPE) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the discrete part."""
    values = discrete_values(shape)
    return (np.array([min(v) for v in values], float), np.array([max(v) for v in values], float))


def vector_bounds(shape: FsmShape = DEFAULT_SHAPE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bounds of the full vector and its integrality mask (True on ``B D C``)."""
    lo, hi = discrete_bounds(shape)
    lower = np.concatenate([lo, np.zeros(shape.n_continuous)])
    upper = np.concatenate([hi, np.ones(shape.n_continuous)])
    integrality = np.arange(shape.n_vars) < shape.n_discrete
    return lower, upper, integrality


# --------------------------------------------------------------------------- Fig. 2

#: The manual FSM of Fig. 2: Braitenberg until black was seen and no obstacle is in range,
#: then light following until an obstacle comes in range.
MANUAL_VECTOR = np.array(
    [1, 2, 1, 0, 4, 6, 3, 3, 0.5, 0.25, 0.5, 0.0, 0.25, 0.35, 0.25, 0.25], dtype=float
)
MANUAL_VECTOR.setflags(write=False)
MANUAL_FSM = decode(MANUAL_VECTOR)
