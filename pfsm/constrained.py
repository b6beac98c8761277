"""The exact ranking under requirements: every distinct chain checked, the feasible ones kept.

:func:`pfsm.rank.rank_all` gives the exact cost of every discrete vector of a shape and the
distinct product chain each one induces.  Vectors that induce the same chain have the same
probabilities and rewards, so a requirement (:mod:`pfsm.requirements`) is evaluated **once per
distinct chain**, on the chain of its representative (the first vector of the enumeration, as
:meth:`pfsm.rank.RankResult.top` prints it), built with :func:`pfsm.chain.build_chain`.

:func:`rank_feasible` returns a :class:`FeasibleRanking`: the values of every requirement on
every distinct chain, the total violation and the feasible set; :meth:`FeasibleRanking.top`
lists the cheapest feasible chains.  The search is exhaustive, so when nothing is feasible
:meth:`FeasibleRanking.require_feasible` raises :class:`~pfsm.errors.Unsatisfiable` with the
best value any FSM of the shape reaches.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from pfsm.chain import build_chain
from pfsm.errors import Unsatisfiable
from pfsm.grammar import complete, decode
from pfsm.params import MicroParams
from pfsm.rank import RankResult
from pfsm.requirements import Requirement, evaluate_requirements, parse_requirement

__all__ = ["FeasibleRanking", "rank_feasible", "representatives", "best_index"]


def representatives(rank: RankResult) -> np.ndarray:
    """``(n_distinct,)``: index (into ``rank.vectors``) of the first vector of each chain."""
    first = np.full(rank.n_distinct, rank.n_vectors, dtype=np.int64)
    np.minimum.at(first, rank.chain_of, np.arange(rank.n_vectors))
    return first


def best_index(req: Requirement, values: np.ndarray) -> int:
    """Index of the value closest to meeting ``req`` (largest for ``>=``/``>``, else smallest)."""
    return int(np.argmax(values) if req.op in (">=", ">") else np.argmin(values))


@dataclass(frozen=True)
class FeasibleRanking:
    """Requirements checked on every distinct chain of a ranking.

    Attributes
    ----------
    rank : RankResult
        The unconstrained ranking.
    requirements : tuple of Requirement
    values : ``(n_distinct, n_requirements)`` value of each requirement on each chain.
    violations : ``(n_distinct,)`` total violation (0: every requirement met).
    representatives : ``(n_distinct,)`` index of each chain's representative vector.
    wall_seconds : time to build the chains and evaluate the requirements.
    """

    rank: RankResult
    requirements: tuple[Requirement, ...]
    values: np.ndarray = field(repr=False)
    violations: np.ndarray = field(repr=False)
    representatives: np.ndarray = field(repr=False)
    wall_seconds: float

    @property
    def feasible(self) -> np.ndarray:
        """``(n_distinct,)`` bool: the chains that meet every requirement."""
        return self.violations == 0.0

    @property
    def n_feasible(self) -> int:
        return int(self.feasible.sum())

    @property
    def n_feasible_vectors(self) -> int:
        """Discrete vectors whose chain meets every requirement."""
        return int(self.feasible[self.rank.chain_of].sum())

    def vector_of(self, chain: int) -> np.ndarray:
        """The representative of distinct chain ``chain``, completed by behaviour (floats)."""
        rank = self.rank
        return complete(rank.vectors[self.representatives[chain]].astype(float), rank.shape)

    def order(self) -> np.ndarray:
        """Feasible distinct chains, cheapest first (ties: enumeration order)."""
        idx = np.flatnonzero(self.feasible)
        keys = np.lexsort((self.representatives[idx], self.rank.chain_costs[idx]))
        return idx[keys]

    def top(self, k: int = 10) -> list[dict]:
        """The ``k`` cheapest feasible distinct chains: ``vector``, ``cost``,
        ``equivalent_vectors``, ``states``, ``chain`` (its index) and ``values`` (per property)."""
        counts = np.bincount(self.rank.chain_of, minlength=self.rank.n_distinct)
        out = []
        for c in self.order()[: max(0, int(k))]:
            out.append({"vector": self.vector_of(c), "cost": float(self.rank.chain_costs[c]),
                        "equivalent_vectors": int(counts[c]),
                        "states": int(self.rank.chain_states[c]), "chain": int(c),
                        "values": {r.text: float(self.values[c, j])
                                   for j, r in enumerate(self.requirements)}})
        return out

    def best_values(self) -> list[dict]:
        """Per requirement: the value closest to meeting it over every chain, and its vector."""
        out = []
        for j, r in enumerate(self.requirements):
            c = best_index(r, self.values[:, j])
            out.append({"property": r.text, "best": float(self.values[c, j]),
                        "best_vector": self.vector_of(c),
                        "satisfiable": bool(r.satisfied_by(float(self.values[c, j])))})
        return out

    def least_violating(self) -> int:
        """The distinct chain of smallest total violation (cheapest among equals)."""
        return int(np.lexsort((self.rank.chain_costs, self.violations))[0])

    def require_feasible(self) -> None:
        """Raise :class:`Unsatisfiable` (one line, the best value reached) if nothing is feasible."""
        if self.n_feasible:
            return
        shape = self.rank.shape.as_tuple()
        n = self.rank.n_vectors
        for b in self.best_values():
            if not b["satisfiable"]:
                vec = _discrete_text(b["best_vector"], self.rank)
                raise Unsatisfiable(
                    f"no FSM of shape {shape} satisfies {b['property']} (all {n} discrete "
                    f"vectors checked): the best reaches {b['best']:.6g} ({vec}); allowed: a "
                    "bound that value meets")
        c = self.least_violating()
        raise Unsatisfiable(
            f"no FSM of shape {shape} satisfies the {len(self.requirements)} requirements "
            f"together (all {n} discrete vectors checked; each alone can be met): the least "
            f"total violation is {self.violations[c]:.6g} ({_discrete_text(self.vector_of(c), self.rank)})"
            "; allowed: requirements one FSM can meet at once")


def _discrete_text(vector: np.ndarray, rank: RankResult) -> str:
    return "[" + " ".join(str(int(x)) for x in vector[: rank.shape.n_discrete]) + "]"


def rank_feasible(rank: RankResult, requirements: Sequence[Requirement | str],
                  params: MicroParams) -> FeasibleRanking:
    """Evaluate ``requirements`` on every distinct chain of ``rank``, exactly.

    Parameters
    ----------
    rank : RankResult
        :func:`pfsm.rank.rank_all` under ``params``.
    requirements : sequence of Requirement or str
        Parsed or PCTL text (:func:`pfsm.requirements.parse_requirement`).
    params : MicroParams
        The parameters of the ranking (each representative's chain is built under them).
    """
    t0 = time.perf_counter()
    reqs = tuple(r if isinstance(r, Requirement) else parse_requirement(r) for r in requirements)
    reps = representatives(rank)
    values = np.zeros((rank.n_distinct, len(reqs)))
    violations = np.zeros(rank.n_distinct)
    if reqs:
        for c in range(rank.n_distinct):
            v = complete(rank.vectors[reps[c]].astype(float), rank.shape)
            res = evaluate_requirements(reqs, build_chain(decode(v, rank.shape), params))
            values[c] = [r.value for r in res]
            violations[c] = sum(r.violation for r in res)
    for a in (values, violations, reps):
        a.setflags(write=False)
    return FeasibleRanking(rank, reqs, values, violations, reps, time.perf_counter() - t0)
