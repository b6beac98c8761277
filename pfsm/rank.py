"""Exact cost of every discrete FSM of a shape, each distinct product chain evaluated once.

Enumerating the 86,436 discrete vectors of the default shape and building one chain each would
repeat a lot of work: many vectors induce the same chain.  The ranking goes in three steps.

1. **Slot patterns.**  What slot ``q`` does on a percept depends only on its own transitions
   (destinations and conditions): the ``(30,)`` next-slot row.  For the default shape each slot
   has ``2 * 7^2 = 98`` transition settings but only a few distinct rows.
2. **Chains.**  A candidate chain is a behaviour tuple with one pattern per slot.  Its reachable
   states are found by a batched breadth-first search; two candidates give the *same* chain
   when they agree on the reachable states, on the behaviours of the slots that are ever active
   and on the next-slot rows at the percepts those states can step to (canonical forms, never
   firing transitions and unreachable slots all collapse here).
3. **Evaluation.**  Distinct chains are reduced to their reachable states, grouped by size and
   evaluated together by :func:`pfsm.evaluate.horizon_sums` (binary doubling, stacked matmul).

Every vector then reads its cost from its chain.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import InvalidShape
from pfsm.evaluate import horizon_sums
from pfsm.grammar import (
    BEHAVIORS,
    CONDITIONS,
    DEFAULT_SHAPE,
    MANUAL_VECTOR,
    FsmShape,
    complete,
    enumerate_discrete,
)
from pfsm.horizon import resolve_horizon
from pfsm.kernels import (
    pair_percept_kernel,
    paired,
    percept_kernels,
    require_params,
    start_states,
    state_reward,
    switch_kernels,
    switches,
)
from pfsm.params import MicroParams
from pfsm.percepts import BF, CONDITIONS_BY_PERCEPT, N_PERCEPTS, P_FLOOR, P_SEEN

__all__ = ["RankResult", "rank_all", "discrete_key_count"]

#: Percepts that can occur: black floor implies black seen.
_CONSISTENT = ~((P_FLOOR == BF) & (P_SEEN == 0))
#: Shapes with more discrete vectors are refused: ranking enumerates every one.
_MAX_VECTORS = 5_000_000


@dataclass(frozen=True)
class RankResult:
    """The exact cost of every discrete vector of a shape.

    Attributes
    ----------
    shape : the FSM shape ranked (continuous part at its default).
    vectors : ``(V, N_discrete)`` int discrete parts in :func:`enumerate_discrete` order.
    costs : ``(V,)`` exact expected cost of each vector.
    chain_of : ``(V,)`` index of each vector's distinct chain.
    chain_costs : ``(n_distinct,)`` cost of each distinct chain.
    chain_states : ``(n_distinct,)`` reachable states of each distinct chain.
    candidates : behaviour-and-pattern combinations examined before the reachability merge.
    """

    shape: FsmShape
    vectors: np.ndarray = field(repr=False)
    costs: np.ndarray = field(repr=False)
    chain_of: np.ndarray = field(repr=False)
    chain_costs: np.ndarray = field(repr=False)
    chain_states: np.ndarray = field(repr=False)
    candidates: int
    horizon_steps: int
    dt_s: float
    params_name: str
    wall_seconds: float

    @property
    def n_vectors(self) -> int:
        return int(self.costs.size)

    @property
    def n_distinct(self) -> int:
        return int(self.chain_costs.size)

    def rank_of(self, vector: np.ndarray, *, tol: float = 1e-12) -> int:
        """1 + the number of vectors strictly cheaper than ``vector`` (beyond ``tol``)."""
        return 1 + int((self.costs < self.cost_of(vector) - tol).sum())

    def cost_of(self, vector: np.ndarray) -> float:
        d = np.asarray(vector, dtype=float)[: self.shape.n_discrete].astype(np.int64)
        hit = np.flatnonzero((self.vectors == d).all(axis=1))
        return float(self.costs[hit[0]])

    def top(self, k: int = 10) -> list[dict]:
        """The best ``k`` distinct chains, best first: a representative vector (the first of the
        enumeration, i.e. the lexicographically smallest, so conditions come sorted), its cost,
        and how many vectors induce that chain."""
        first = np.full(self.n_distinct, self.n_vectors, dtype=np.int64)
        np.minimum.at(first, self.chain_of, np.arange(self.n_vectors))
        counts = np.bincount(self.chain_of, minlength=self.n_distinct)
        order = np.lexsort((first, self.chain_costs))[: max(0, int(k))]
        out = []
        for c in order:
            v = complete(self.vectors[first[c]].astype(float), self.shape)
            out.append({"vector": v, "cost": float(self.chain_costs[c]),
                        "equivalent_vectors": int(counts[c]), "states": int(self.chain_states[c])})
        return out

    def manual_rank(self) -> int | None:
        """Rank of the Fig. 2 FSM among all vectors (default shape only)."""
        if self.shape != DEFAULT_SHAPE:
            return None
        return self.rank_of(MANUAL_VECTOR)


def discrete_key_count(shape: FsmShape) -> int:
    """Number of discrete vectors of ``shape``."""
    n_s, n_d = shape.n_states, shape.n_transitions
    return len(BEHAVIORS) ** n_s * n_s**n_d * len(CONDITIONS) ** (shape.n_conditions * n_d)


def _slot_settings(shape: FsmShape) -> np.ndarray:
    """``(M, k + k N_C)`` every setting of one slot's ``k = N_S - 1`` transitions, in the
    mixed-radix order of their vector positions (destinations first, then conditions)."""
    k, n_c = shape.n_states - 1, shape.n_conditions
    radices = [shape.n_states] * k + [len(CONDITIONS)] * (k * n_c)
    if not radices:
        return np.zeros((1, 0), dtype=np.int64)
    grids = np.meshgrid(*[np.arange(r) for r in radices], indexing="ij")
    return np.stack([g.ravel() for g in grids], axis=1)


def _slot_rows(shape: FsmShape, q: int, settings: np.ndarray) -> np.ndarray:
    """``(M, 30)`` next slot from ``q`` per setting and percept: first firing transition wins."""
    k, n_c = shape.n_states - 1, shape.n_conditions
    M = settings.shape[0]
    rows = np.full((M, N_PERCEPTS), q, dtype=np.int64)
    for j in reversed(range(k)):  # reversed, so that earlier transitions overwrite later ones
        conds = settings[:, k + j * n_c : k + (j + 1) * n_c]
        fires = CONDITIONS_BY_PERCEPT[conds].all(axis=1)  # (M, 30)
        rows = np.where(fires, settings[:, j : j + 1], rows)
    return rows


def _reachable(B: np.ndarray, nq: np.ndarray, K_support: np.ndarray, Ksw_support: np.ndarray,
               n_s: int, start: np.ndarray, pairs: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Reachable product states of candidate chains, batched.

    Parameters
    ----------
    B : ``(N, n_s)`` behaviour ids; nq : ``(N, n_s, n)`` next-slot rows over percepts;
    K_support, Ksw_support : ``(3, n, n)`` supports of the step and of the step followed by a
    behaviour switch; start : ``(3,)`` start percept of each floor; pairs : ``(N, n_s, n)``
    the states that step by a Braitenberg / light-following pair's kernel, index 3 of the
    supports (:func:`pfsm.kernels.paired`), or None.

    Returns ``(R, init_cols)``: ``(N, n_s * n)`` reachability and ``(N, 3)`` the state index
    each initial floor lands on after the first evaluation.

    A breadth-first sweep over all candidates at once: from slot ``q`` the percept moves by its
    behaviour's support (one matrix product per behaviour, so the work grows with the number of
    percepts squared, not cubed), and the FSM then reads the new percept.
    """
    N, n = B.shape[0], nq.shape[2]
    init_cols = nq[:, 0, :][:, start] * n + start[None, :]  # (N, 3)
    R = np.zeros((N, n_s, n), dtype=bool)
    rows = np.arange(N)[:, None]
    R.reshape(N, -1)[rows, init_cols] = True
    # whether reading each percept in slot q puts another behaviour into the stay
    switch = switches(nq, B)
    groups = [[np.flatnonzero(B[:, q] == b + 1) for b in range(K_support.shape[0])]
              for q in range(n_s)]
    frontier = R.copy()
    while frontier.any():
        nxt = np.zeros_like(R)
        for q in range(n_s):
            moved = np.zeros((N, n), dtype=bool)
            for b, members in enumerate(groups[q]):
                if members.size == 0:
                    continue
                f = frontier[members, q, :]
                if pairs is None:
                    rows_by = [(f, b)]
                else:  # half of a pair steps by the pair's kernel
                    half = pairs[members, q, :]
                    rows_by = [(f & ~half, b), (f & half, 3)]
                stay = np.zeros(f.shape, dtype=bool)
                moved_sw = np.zeros(f.shape, dtype=bool)
                for g, k in rows_by:
                    g = g.astype(np.float32)
                    stay |= (g @ K_support[k]) > 0
                    moved_sw |= (g @ Ksw_support[k]) > 0
                moved[members] = np.where(switch[members, q], moved_sw, stay)
            for dest in range(n_s):
                nxt[:, dest, :] |= moved & (nq[:, q, :] == dest)
        frontier = nxt & ~R
        R |= frontier
    return R.reshape(N, -1), init_cols


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-occurrence indices and inverse of the distinct rows of a 2-D int8 array (fast)."""
    a = np.ascontiguousarray(a)
    view = a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).ravel()
    _, first, inverse = np.unique(view, return_index=True, return_inverse=True)
    return first, inverse.ravel()


def rank_all(params: MicroParams, *, shape: FsmShape = DEFAULT_SHAPE,
             horizon_steps: int | None = None) -> RankResult:
    """Exact expected cost of every discrete vector of ``shape``.

    Parameters
    ----------
    params : microscopic parameters.
    shape : FSM shape; its discrete vectors are enumerated (86,436 for the default).
    horizon_steps : horizon ``T`` (the parameters' by default).
    """
    t0 = time.perf_counter()
    params = require_params(params, "rank_all")
    T = resolve_horizon(params.horizon_steps, horizon_steps)
    if CONDITIONS.ids != tuple(range(len(CONDITIONS))) or BEHAVIORS.ids != tuple(
            range(1, len(BEHAVIORS) + 1)):
        raise InvalidShape("ranking needs condition ids 0..n-1 and behaviour ids 1..n")
    total = discrete_key_count(shape)
    if total > _MAX_VECTORS:
        raise InvalidShape(
            f"shape {shape.as_tuple()} has {total} discrete vectors; ranking is limited to "
            f"{_MAX_VECTORS} (use synthesis for larger shapes)"
        )
    n_s, n_b = shape.n_states, len(BEHAVIORS)
    space = params.space
    n = space.n
    K = percept_kernels(params)
    pair = pair_percept_kernel(params)
    if pair is not None:  # index 3: the step of a Braitenberg / light-following pair
        K = np.concatenate([K, pair[None]])
    Ksw = switch_kernels(K, space.on_switch)
    start, start_probs = start_states(params)

    # 1. slot patterns: the distinct next-slot rows (on possible percepts) of each slot
    settings = _slot_settings(shape)
    pattern_of, patterns = [], []
    for q in range(n_s):
        rows = _slot_rows(shape, q, settings)
        first, inverse = _unique_rows(rows[:, _CONSISTENT].astype(np.int8))
        pattern_of.append(inverse)
        patterns.append(rows[first])
    # 2. candidates: behaviour tuple x one pattern per slot
    n_pat = [p.shape[0] for p in patterns]
    combos = np.array(list(itertools.product(*[range(n_b)] * n_s, *[range(k) for k in n_pat])),
                      dtype=np.int64).reshape(-1, 2 * n_s)
    Bc = combos[:, :n_s] + 1
    nqc = np.stack([patterns[q][combos[:, n_s + q]] for q in range(n_s)], axis=1)  # (N, n_s, 30)
    if n != N_PERCEPTS:
        nqc = nqc[:, :, space.observable]  # the FSM reads what a percept shows
    pairs = paired(nqc, Bc) if pair is not None else None
    R, init_cols = _reachable(Bc, nqc, (K > 0).astype(np.float32), (Ksw > 0).astype(np.float32),
                              n_s, start, pairs)
    N = combos.shape[0]
    Rq = R.reshape(N, n_s, n)
    # the kernel each state steps by: its behaviour's, or the pair's (index 3)
    kind = np.broadcast_to((Bc - 1)[:, :, None], nqc.shape)
    if pairs is not None:
        kind = np.where(pairs, 3, kind)
    succ = np.zeros((N, n_s, n), dtype=bool)
    for q in range(n_s):
        for k in range(K.shape[0]):  # one product per kernel, not one per candidate
            members = np.flatnonzero((kind[:, q, :] == k).any(axis=1))
            if members.size == 0:
                continue
            rows_k = Rq[members, q, :] & (kind[members, q, :] == k)
            succ[members, q, :] |= (rows_k.astype(np.float32)
                                    @ (K[k] > 0).astype(np.float32)) > 0
    succ[:, 0, start] = True  # the first evaluation reads slot 0's row on the initial percepts
    active = Rq.any(axis=2)
    # with contexts, which landings start a new stay is part of the chain (a handover undone
    # on the same percept does not), so chains merge only when they agree on it too
    switch = switches(nqc, Bc)  # (N, n_s, n): reading p' in slot q starts a new stay
    parts = [R.astype(np.int8), np.where(active, Bc, 0).astype(np.int8),
             np.where(succ, nqc, -1).reshape(N, -1).astype(np.int8)]
    if space.has_contexts:
        parts.append((succ & switch).reshape(N, -1).astype(np.int8))
    if pairs is not None:
        parts.append((Rq & pairs).reshape(N, -1).astype(np.int8))
    key = np.concatenate(parts, axis=1)
    rep, chain_of_combo = _unique_rows(key)

    # 3. evaluate each distinct chain on its reachable states, grouped by size
    n_chain = rep.size
    sizes = R[rep].sum(axis=1)
    chain_costs = np.empty(n_chain)
    for size in np.unique(sizes):
        members = np.flatnonzero(sizes == size)
        cand = rep[members]
        idx = np.stack([np.flatnonzero(R[c]) for c in cand])  # (G, size) full state indices
        q_i, p_i = idx // n, idx % n
        b_i = np.take_along_axis(Bc[cand], q_i, axis=1)  # (G, size) behaviour of each state
        k_i = kind[cand[:, None], q_i, p_i]  # (G, size) the kernel it steps by
        # i -> j lands in j's slot from i's (``lands`` below), so it starts a new stay when
        # reading j's percept in i's slot does
        new_stay = switch[cand[:, None, None], q_i[:, :, None], p_i[:, None, :]]
        P = np.where(new_stay, Ksw[k_i[:, :, None], p_i[:, :, None], p_i[:, None, :]],
                     K[k_i[:, :, None], p_i[:, :, None], p_i[:, None, :]])
        lands = nqc[cand[:, None, None], q_i[:, :, None], p_i[:, None, :]] == q_i[:, None, :]
        P = np.where(lands, P, 0.0)
        x0 = np.zeros(idx.shape)
        for f, prob in enumerate(start_probs):
            hit = idx == init_cols[cand, f][:, None]
            x0 += np.where(hit, prob, 0.0)
        r = state_reward(b_i, space.floor[p_i], space.collision[p_i], space.cost_seen[p_i],
                         params)
        chain_costs[members] = horizon_sums(P, x0, r, T) / T

    # every vector reads its chain through its slot settings
    vectors = enumerate_discrete(shape)
    sl = shape.slices
    k, n_c = n_s - 1, shape.n_conditions
    radices = np.array([n_s] * k + [len(CONDITIONS)] * (k * n_c), dtype=np.int64)
    weights = np.ones(radices.size, dtype=np.int64)
    for i in range(radices.size - 2, -1, -1):
        weights[i] = weights[i + 1] * radices[i + 1]
    combo_id = np.zeros(vectors.shape[0], dtype=np.int64)
    for q in range(n_s):
        cols = [sl["D"].start + q * k + j for j in range(k)]
        cols += [sl["C"].start + (q * k + j) * n_c + i for j in range(k) for i in range(n_c)]
        setting = vectors[:, cols] @ weights if cols else np.zeros(vectors.shape[0], np.int64)
        combo_id = combo_id * n_pat[q] + pattern_of[q][setting]
    beh_id = np.zeros(vectors.shape[0], dtype=np.int64)
    for q in range(n_s):
        beh_id = beh_id * n_b + (vectors[:, sl["B"].start + q] - 1)
    combo_index = beh_id * math.prod(n_pat) + combo_id  # row of `combos` (product order)
    chain_of = chain_of_combo[combo_index]
    return RankResult(
        shape=shape,
        vectors=vectors,
        costs=chain_costs[chain_of],
        chain_of=chain_of,
        chain_costs=chain_costs,
        chain_states=sizes,
        candidates=int(N),
        horizon_steps=T,
        dt_s=params.dt_s,
        params_name=params.name,
        wall_seconds=time.perf_counter() - t0,
    )
