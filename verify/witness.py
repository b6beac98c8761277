"""Witness paths: the most probable ways from the start to the first state carrying a label.

``pfsm verify --witness LABEL [--paths K] [--avoid OTHER]`` lists the ``K`` most probable finite
paths of the model Storm checks (the auxiliary start state, then the chain) that end at the
**first** state carrying ``LABEL`` and, with ``--avoid``, pass through no state carrying
``OTHER`` before it.  Paths may revisit states (a robot that waits in a state for 30 steps
follows a path with 30 self-loops), so this is the ``K`` shortest paths problem with cycles
allowed, on arc lengths ``-log P(s, s')``.

Method: best-first search over path prefixes with an exact lower bound on the rest, the most
probable completion of each state (Dijkstra on the reversed graph from the target states).  A
prefix's key is the probability of its best completion, so complete paths leave the queue in
order of decreasing probability and a prefix is expanded only when one of the ``K`` best paths
runs through it: at most ``K`` times the longest of them prefixes are expanded.  Together the
paths can cover at most ``P(!OTHER U LABEL)`` (``P(F LABEL)`` without ``--avoid``), the
probability of all such paths; :class:`WitnessResult` reports both.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field

import numpy as np

from pfsm.chain import Chain
from pfsm.errors import InvalidProperty
from pfsm.grammar import Fsm
from pfsm.requirements import START_LABEL, augmented, evaluate_requirement, parse_requirement
from verify.states import describe_state

__all__ = ["MAX_PATHS", "WitnessPath", "WitnessResult", "witness_paths"]

#: At most this many paths are listed (``--paths``).
MAX_PATHS = 1000
_MAX_EXPANSIONS = 2_000_000  # a guard: the search never needs many more than K * length


@dataclass(frozen=True)
class WitnessPath:
    """One path: its probability and its steps.

    ``states`` are indices of the model (0 = the auxiliary start state, ``i + 1`` = chain state
    ``i``); ``steps`` has one dict per state after the start: ``{state, words, probability}``
    (the probability of the step into it) and :func:`verify.states.describe_state`'s keys.
    """

    probability: float
    states: tuple[int, ...]
    steps: tuple[dict, ...] = field(repr=False)

    @property
    def length(self) -> int:
        return len(self.steps)

    def to_dict(self) -> dict:
        return {"probability": self.probability, "steps": [dict(s) for s in self.steps]}


@dataclass(frozen=True)
class WitnessResult:
    """The ``K`` most probable paths to the first state carrying ``target``.

    Attributes
    ----------
    target, avoid : the labels (``avoid`` None without ``--avoid``).
    paths : tuple of WitnessPath, most probable first (fewer than ``K`` when there are fewer).
    reach_probability : ``P(!avoid U target)`` (``P(F target)``): what all such paths add up to.
    """

    target: str
    avoid: str | None
    paths: tuple[WitnessPath, ...]
    reach_probability: float

    @property
    def covered(self) -> float:
        """The probability of the listed paths together."""
        return float(math.fsum(p.probability for p in self.paths))

    def to_dict(self) -> dict:
        return {"target": self.target, "avoid": self.avoid,
                "reach_probability": self.reach_probability, "covered": self.covered,
                "paths": len(self.paths)}

    def text(self, limit_steps: int = 40) -> str:
        what = f'"{self.target}"' + (f' without passing "{self.avoid}"' if self.avoid else "")
        if not self.paths:
            return f"no path reaches {what}: its probability is 0"
        out = [f"the {len(self.paths)} most probable path(s) to the first state of {what}: "
               f"together {self.covered:.6g} of P = {self.reach_probability:.6g}"]
        for i, p in enumerate(self.paths, 1):
            out.append(f"  path {i}: probability {p.probability:.6g}, {p.length} step(s)")
            out += _step_lines(p, limit_steps)
        return "\n".join(out)


def _step_lines(path: WitnessPath, limit: int) -> list[str]:
    """The steps, with runs of one repeated state folded into one line."""
    lines, k, steps = [], 0, path.steps
    while k < len(steps):
        j = k
        while j + 1 < len(steps) and steps[j + 1]["state"] == steps[k]["state"]:
            j += 1
        s = steps[k]
        stay = "" if j == k else f", then stays {j - k} step(s) (each {steps[k + 1]['probability']:.4g})"
        lines.append(f"    {k + 1:>4}. {s['state']:<16} p {s['probability']:.4g}{stay}   {s['words']}")
        k = j + 1
        if len(lines) >= limit:
            lines.append(f"    ... {len(steps) - k} more step(s) (--json lists all)")
            break
    return lines


def _label_mask(model, name: str, role: str) -> np.ndarray:
    if name not in model.labels:
        raise InvalidProperty(f"{role} label {name!r} is not a label of the chain; labels: "
                              + ", ".join(f'"{x}"' for x in model.labels))
    return model.labels[name]


def witness_paths(chain: Chain, fsm: Fsm, target: str, *, paths: int = 1,
                  avoid: str | None = None) -> WitnessResult:
    """The ``paths`` most probable paths from the start to the first state carrying ``target``.

    Parameters
    ----------
    chain : Chain
    fsm : Fsm
        The chain's FSM (the steps name its slots' behaviours).
    target : str
        A label of the chain (``done``, ``black_seen``, ``collision``).
    paths : int
        How many, ``1 .. MAX_PATHS``.
    avoid : str, optional
        Paths must not pass through a state carrying this label before the target.
    """
    if isinstance(paths, bool) or not isinstance(paths, int) or not 1 <= paths <= MAX_PATHS:
        raise InvalidProperty(f"--paths {paths!r}; allowed: an integer in 1..{MAX_PATHS}")
    model = augmented(chain)
    goal = _label_mask(model, target, "witness")
    blocked = np.zeros_like(goal) if avoid is None else _label_mask(model, avoid, "avoid") & ~goal
    P = model.P
    with np.errstate(divide="ignore"):
        length = -np.log(P)  # inf where there is no transition
    length[goal] = np.inf  # a path ends at its first target state
    length[:, blocked] = np.inf
    h = _distance_to(goal, length)
    names = chain.state_names()
    found: list[WitnessPath] = []
    if goal[0]:
        found.append(WitnessPath(1.0, (0,), ()))
    elif math.isfinite(h[0]):
        # entries: (cost + bound on the rest, cost, tie-break, state, parent prefix)
        heap = [(h[0], 0.0, 0, 0, None)]
        counter, expansions = 1, 0
        while heap and len(found) < paths and expansions < _MAX_EXPANSIONS:
            _, cost, _, s, parent = heapq.heappop(heap)
            prefix = (s, parent)
            if goal[s]:
                found.append(_path(prefix, cost, P, names, fsm))
                continue
            expansions += 1
            for t in np.flatnonzero(np.isfinite(length[s]) & np.isfinite(h)):
                c = cost + float(length[s, t])
                heapq.heappush(heap, (c + float(h[t]), c, counter, int(t), prefix))
                counter += 1
    prop = (f'P=? [ !"{avoid}" U "{target}" ]' if avoid is not None
            else f'P=? [ F "{target}" ]')
    labels = [*chain.labels, START_LABEL]
    reach = evaluate_requirement(parse_requirement(prop, labels=labels), chain).value
    return WitnessResult(target, avoid, tuple(found), reach)


def _distance_to(goal: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``(n,)`` shortest distance from every state to a goal state (Dijkstra, reversed arcs)."""
    n = goal.size
    dist = np.full(n, np.inf)
    heap = []
    for g in np.flatnonzero(goal):
        dist[g] = 0.0
        heap.append((0.0, int(g)))
    heapq.heapify(heap)
    done = np.zeros(n, dtype=bool)
    while heap:
        d, v = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        for u in np.flatnonzero(np.isfinite(length[:, v])):
            nd = d + float(length[u, v])
            if nd < dist[u]:
                dist[u] = nd
                heapq.heappush(heap, (nd, int(u)))
    return dist


def _path(prefix, cost: float, P: np.ndarray, names: list[str], fsm: Fsm) -> WitnessPath:
    states = []
    while prefix is not None:
        states.append(prefix[0])
        prefix = prefix[1]
    states.reverse()
    steps, prob = [], 1.0
    for a, b in zip(states, states[1:]):
        p = float(P[a, b])
        prob *= p
        step = describe_state(names[b - 1], fsm)
        step["probability"] = p
        steps.append(step)
    return WitnessPath(prob, tuple(states), tuple(steps))
