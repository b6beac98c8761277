"""Monte-Carlo simulation of the microscopic model (the paper's way of evaluating it).

Written independently of the product chain: every run carries its own ``(q, f, c, m)``; each
step draws the floor-colour PFSM and the collision PFSM of the active behaviour separately
(two uniforms per run), updates ``m``, and then runs the FSM transition by transition in vector
order.  Nothing here reads the chain's matrix or its percept kernels, so agreement of the two
paths checks the chain's construction; what a step costs is the one table of eq. 1 both read
(:func:`pfsm.kernels.step_cost_table`).  Runs are vectorised with numpy; uniforms are drawn in
blocks of steps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.evaluate import CostResult, storm_cost_property
from pfsm.grammar import Fsm
from pfsm.horizon import resolve_horizon
from pfsm.kernels import paired, require_params, step_cost_table, switches
from pfsm.params import MicroParams
from pfsm.percepts import BF, CONDITION_TABLE, NO, OC, OS, WC, WF, WS
from pfsm.seeding import make_generator

__all__ = ["MAX_RUNS", "MonteCarloRuns", "simulate", "mc_expected_cost"]

#: The most Monte-Carlo runs one call simulates (their per-run arrays held at once).
MAX_RUNS = 10_000_000

_BLOCK_STEPS = 64  # uniforms drawn per block: 64 x 2 x runs float32


@dataclass(frozen=True)
class MonteCarloRuns:
    """Per-run mean costs of a Monte-Carlo simulation, and how they were drawn.

    ``costs`` is ``(runs,)``: each run's ``(1/T) sum_{k<T} r(X_k)``; ``done_at`` is ``(runs,)``,
    the first step in a done state (``-1`` if never within the horizon).
    """

    costs: np.ndarray = field(repr=False)
    done_at: np.ndarray = field(repr=False)
    horizon_steps: int
    dt_s: float
    seed: int | None
    wall_seconds: float

    @property
    def mean(self) -> float:
        return float(self.costs.mean())

    @property
    def std_error(self) -> float:
        n = self.costs.size
        return float(self.costs.std(ddof=1) / np.sqrt(n)) if n > 1 else float("inf")


def simulate(fsm: Fsm, params: MicroParams, *, runs: int = 10_000,
             horizon_steps: int | None = None,
             rng: np.random.Generator | int | None = None,
             track_done: bool = False) -> MonteCarloRuns:
    """Simulate ``runs`` independent runs of the microscopic model of ``fsm``.

    Parameters
    ----------
    fsm : the FSM (its behaviours and transitions; thresholds do not matter here).
    params : microscopic parameters.
    runs : number of independent runs, ``>= 1``.
    horizon_steps : steps per run (the parameters' horizon by default).
    rng : numpy Generator, integer seed or None (a fresh seed, recorded in the result).
    track_done : also record each run's first step in a done state (a little slower).
    """
    t0 = time.perf_counter()
    params = require_params(params, "simulate")
    T = resolve_horizon(params.horizon_steps, horizon_steps)
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or \
            not 1 <= runs <= MAX_RUNS:
        raise InvalidParams(f"runs = {runs!r}; allowed: an integer in 1..{MAX_RUNS} (the "
                            "runs' arrays must fit the machine)")
    gen, seed = make_generator(rng)
    if params.rates is not None:
        costs, done_at = _simulate_rates(fsm, params, int(runs), T, gen, track_done)
        return MonteCarloRuns(costs, done_at, T, params.dt_s, seed, time.perf_counter() - t0)
    tables = _run_tables(fsm, params)
    R = int(runs)
    # Initial percept: floor from P_i, no obstacle, m = [f == BF]; then the FSM reads it once.
    u0 = gen.random(R)
    f0 = np.searchsorted(np.cumsum(params.P_i)[:-1], u0, side="right")
    s = tables.decide[_state(0, f0, NO, (f0 == BF).astype(np.intp))]
    total = np.zeros(R)
    ever_done = np.zeros(R, dtype=bool)
    steps_not_done = np.zeros(R, dtype=np.int64)
    f0, f1 = (np.ascontiguousarray(tables.floor_cum[:, j]) for j in range(2))
    c0, c1 = (np.ascontiguousarray(tables.coll_cum[:, j]) for j in range(2))
    fd, cd, decide = tables.floor_delta, tables.coll_delta, tables.decide
    reward, done = tables.reward, tables.done
    step = 0
    while step < T:
        block = min(_BLOCK_STEPS, T - step)
        U = gen.random((block, 2, R), dtype=np.float32)
        for i in range(block):
            total += reward.take(s)
            if track_done:
                ever_done |= done.take(s)
                steps_not_done += ~ever_done
            # Floor draw and collision draw, independent, both from the state at step k.
            # (1-D `take`s: a row gather from a 2-D table costs ten times more.)
            u_f, u_c = U[i, 0], U[i, 1]
            kf = (u_f >= f0.take(s)).view(np.int8) + (u_f >= f1.take(s)).view(np.int8)
            kc = (u_c >= c0.take(s)).view(np.int8) + (u_c >= c1.take(s)).view(np.int8)
            s3 = s * 3
            moved = s + fd.take(s3 + kf) + cd.take(s3 + kc)
            # The FSM reads the new percept and tries its transitions in order.
            s = decide.take(moved)
        step += block
    if track_done:
        done_at = np.where(ever_done, steps_not_done, -1)
    else:
        done_at = np.full(R, -1, dtype=np.int64)
    return MonteCarloRuns(total / T, done_at, T, params.dt_s, seed, time.perf_counter() - t0)


def _simulate_rates(fsm: Fsm, params: MicroParams, R: int, T: int, gen: np.random.Generator,
                    track_done: bool) -> tuple[np.ndarray, np.ndarray]:
    """Runs of a calibrated rate model: each run carries ``(q, s, e, m)`` and draws its next
    perceptual state and context from the model's step over ``(e, s)`` (the one for its ``m``),
    updates ``m``, lets the
    FSM decide, and moves to the context "switched" when the FSM changed behaviour (unless the
    new slot hands straight back on the same percept, :func:`pfsm.kernels.switches`).  A run
    whose slot hands over to the other half of a Braitenberg / light-following pair that
    hands straight back (:func:`pfsm.kernels.paired`) draws from the pair's step when the
    model has one.  Only the one-step kernels over ``(e, s)`` are shared with the chain, not
    its product matrix."""
    rm = params.rates
    sp = rm.space
    S = sp.n_states
    Kz = np.stack([rm.step_kernels(params.dt_s, m) for m in (0, 1)])  # (2, 3, Z, Z) by m
    if rm.pair_rates is not None:  # index 3: the pair's step
        Kp = np.stack([rm.pair_step_kernel(params.dt_s, m) for m in (0, 1)])
        Kz = np.concatenate([Kz, Kp[:, None]], axis=1)
    cum = np.cumsum(Kz, axis=3)
    cum[..., -1] = 2.0  # the last outcome catches rounding
    cost = step_cost_table(params)
    B = np.array(fsm.behaviors)
    n_s = fsm.shape.n_states
    decide = np.zeros((n_s, 3, 5, 2), dtype=np.intp)
    for q in range(n_s):
        for f in range(3):
            for c in range(5):
                for m in range(2):
                    decide[q, f, c, m] = _fsm_step(fsm, q, f, c, m, params.guards)
    # whether reading (f, c, m) in slot q starts a new stay (a handover not undone at once)
    new_stay = switches(decide.reshape(n_s, -1), B).reshape(decide.shape)
    half = paired(decide.reshape(n_s, -1), B).reshape(decide.shape) if rm.pair_rates is not None \
        else np.zeros(decide.shape, dtype=bool)  # draw from the pair's step there
    # the start: floor from P_i, then what is already in range at the guards' sensing distance
    # (nothing, without the parameters' start range)
    f0 = np.searchsorted(np.cumsum(params.P_i)[:-1], gen.random(R), side="right")
    c0 = np.full(R, NO)
    if params.start_range is not None and params.guards is not None:
        in_range = params.start_range.collision_shares(params.guards.sensing_m)
        c0 = (np.cumsum(in_range, axis=1)[f0, :-1] < gen.random(R)[:, None]).sum(axis=1)
        c0 = np.minimum(c0, WS)  # a uniform past the rounded total is the last outcome
    start_of = np.array([[sp.plain_state(f, c) if c in (NO, OS, WS) else -1 for c in range(5)]
                         for f in range(3)], dtype=np.intp)  # a start is never in contact
    s_ = start_of[f0, c0]
    e_ = np.full(R, sp.start_context, dtype=np.intp)
    m_ = (f0 == BF).astype(np.intp)
    q_ = decide[fsm.initial_state, sp.obs_f[s_], sp.obs_c[s_], m_]  # the first evaluation
    total = np.zeros(R)
    ever_done = np.zeros(R, dtype=bool)
    steps_not_done = np.zeros(R, dtype=np.int64)
    for _ in range(T):
        f, c = sp.obs_f[s_], sp.obs_c[s_]
        b = B[q_] - 1
        m_cost = m_ & ~sp.lag[s_]  # a "centre behind" copy: the cost has not seen black
        total += cost[b, f, c, m_cost]
        if track_done:
            ever_done |= (f == WF) & (m_cost == 1)
            steps_not_done += ~ever_done
        k = np.where(half[q_, f, c, m_], 3, b)
        z2 = (cum[m_, k, e_ * S + s_] < gen.random(R)[:, None]).sum(axis=1)
        e_, s_ = z2 // S, z2 % S
        m_ = m_ | sp.sets_seen[s_]
        f2, c2 = sp.obs_f[s_], sp.obs_c[s_]
        q2 = decide[q_, f2, c2, m_]
        if sp.switched is not None:
            e_ = np.where(new_stay[q_, f2, c2, m_], sp.switched, e_)
        q_ = q2
    done_at = np.where(ever_done, steps_not_done, -1) if track_done else np.full(R, -1, np.int64)
    return total / T, done_at


def _state(q, f, c, m):
    """Run-state index ``q * 30 + (f * 5 + c) * 2 + m``."""
    return q * 30 + (f * 5 + c) * 2 + m


@dataclass(frozen=True)
class _RunTables:
    reward: np.ndarray  # (S,) step cost of each run state
    done: np.ndarray  # (S,) white floor with black seen
    floor_cum: np.ndarray  # (S, 2) thresholds for the floor draw's outcomes
    coll_cum: np.ndarray  # (S, 2) thresholds for the collision draw's outcomes
    floor_delta: np.ndarray  # (S * 3,) change of the run-state index per floor outcome
    coll_delta: np.ndarray  # (S * 3,) change of the run-state index per collision outcome
    decide: np.ndarray  # (S,) state after the FSM's evaluation of the percept


#: Fig. 3: each perceptual state has at most two exits (and the self-loop).
_FLOOR_EXITS = {0: (BF, WF), 1: (0,), 2: (0,)}  # GF -> BF, WF; BF -> GF; WF -> GF
_COLL_EXITS = {NO: (OS, WS), OS: (OC, NO), OC: (NO,), WS: (WC, NO), WC: (NO,)}


def _run_tables(fsm: Fsm, params: MicroParams) -> _RunTables:
    """Per run-state lookup tables of one FSM: the draws' outcomes and the FSM's decision.

    Outcome ``k`` of a draw is the number of thresholds at or below the uniform: ``k < exits``
    selects exit ``k``, the last outcome stays.  Thresholds are float32 (draws are float32).
    """
    n_s = fsm.shape.n_states
    S = n_s * 30
    cost = step_cost_table(params)  # [b, f, c, m]
    reward = np.zeros(S)
    done = np.zeros(S, dtype=bool)
    floor_cum = np.ones((S, 2), dtype=np.float32) * 2.0  # threshold 2: never reached
    coll_cum = np.ones((S, 2), dtype=np.float32) * 2.0
    floor_delta = np.zeros(S * 3, dtype=np.intp)
    coll_delta = np.zeros(S * 3, dtype=np.intp)
    decide = np.zeros(S, dtype=np.intp)
    for q in range(n_s):
        b = fsm.states[q].behavior - 1
        F = params.floor_matrices[b]
        for f in range(3):
            C = params.collision_matrices[b, f]
            for c in range(5):
                for m in range(2):
                    s = _state(q, f, c, m)
                    reward[s] = cost[b, f, c, m]
                    done[s] = f == WF and m == 1
                    acc = 0.0
                    for k, f2 in enumerate(_FLOOR_EXITS[f]):
                        acc += F[f, f2]
                        floor_cum[s, k] = acc
                        floor_delta[3 * s + k] = _state(q, f2, c, int(m or f2 == BF)) - s
                    acc = 0.0
                    for k, c2 in enumerate(_COLL_EXITS[c]):
                        acc += C[c, c2]
                        coll_cum[s, k] = acc
                        coll_delta[3 * s + k] = (c2 - c) * 2
                    # Outcomes past the exits (and the padding) stay: delta 0.
                    decide[s] = _state(_fsm_step(fsm, q, f, c, m, params.guards), f, c, m)
    return _RunTables(reward, done, floor_cum, coll_cum, floor_delta, coll_delta, decide)


def _fsm_step(fsm: Fsm, q: int, f: int, c: int, m: int, guards=None) -> int:
    """The controller's rule: the first transition of ``q`` (vector order) whose conditions
    all hold on ``(f, c, m)`` fires; otherwise it stays in ``q``.  ``guards``
    (:class:`pfsm.guards.GuardSemantics`) reads conditions at their own thresholds."""
    p = (f * 5 + c) * 2 + m
    for t in fsm.transitions_from(q):
        if guards is None:
            ok = all(CONDITION_TABLE[g.id, f, c, m] for g in t.conditions)
        else:
            ok = all(guards.mask(g.id, g.params[0] if g.params else 0.5)[p]
                     for g in t.conditions)
        if ok:
            return t.destination
    return q


def mc_expected_cost(fsm: Fsm, params: MicroParams, *, runs: int = 10_000,
                     horizon_steps: int | None = None,
                     rng: np.random.Generator | int | None = None) -> CostResult:
    """Monte-Carlo estimate of the expected cost, as a :class:`~pfsm.evaluate.CostResult`."""
    res = simulate(fsm, params, runs=runs, horizon_steps=horizon_steps, rng=rng)
    return CostResult(
        expected_cost=res.mean,
        method="mc",
        horizon_steps=res.horizon_steps,
        dt_s=res.dt_s,
        storm_property=storm_cost_property(res.horizon_steps),
        std_error=res.std_error,
        runs=int(runs),
        seed=res.seed,
        wall_seconds=res.wall_seconds,
    )
