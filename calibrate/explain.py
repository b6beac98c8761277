"""Where the microscopic chain and pymunk part ways, FSM by FSM.

:func:`calibrate.validate.validate` says *how far* the exact microscopic cost is from the pymunk
mean; :func:`explain` says *where*.  For every FSM it puts both levels side by side:

- the mean cost (eq. 1), with the pymunk 95 % t-interval;
- three time curves on a common grid of seconds: ``P(black seen by t)``, ``P(done by t)`` (white
  floor after black was seen) and the cumulative expected cost by ``t`` (the per-step cost summed
  up to ``t``, divided by the number of steps of the horizon, so its end value is the mean cost);
- the share of time spent in every *cell* ``(behaviour, floor, collision state, black seen)`` and
  the mean per-step cost in that cell;
- a decomposition of the error ``micro - pymunk`` over the cells::

      error = sum_cells (share_micro - share_sim) cost_micro      (occupancy)
            + sum_cells share_sim (cost_micro - cost_sim)         (step cost)

  which holds exactly, because on each level the mean cost is ``sum_cells share * cost``.

The microscopic side is exact: the distribution of the chain (:func:`pfsm.chain.build_chain`) is
propagated forward step by step; its labels (``black_seen``) and state reward give the curves and
the shares, and ``P(done by t)`` is :func:`pfsm.evaluate.completion`'s.  In the chain the reward
of ``X_k`` is paid for the step ``k -> k + 1``, driven by the behaviour of ``q_k``, on the floor
and collision state of ``X_k``.

The pymunk side comes from recorded episodes (:func:`pfsm.sim.episode.run_episode` with
``record=True``), seeded as :func:`pfsm.sim.simulate.simulate` seeds them
(:func:`pfsm.sim.simulate.episode_seed`), so the mean is ``simulate``'s mean bit for bit.  Step
``k = 1..T`` of an episode costs :func:`pfsm.sim.episode.step_costs`'s summand (the move
``k - 1 -> k`` and the pose ``k``); it falls into the cell of the behaviour that made the move
(active during step ``k - 1``), the floor (:meth:`pfsm.arena.Arena.floor_at`) and collision
state (:meth:`~pfsm.arena.Arena.collision_at`, with the scenario's robot radius and sensor range,
as :func:`calibrate.classify.classify` does) at pose ``k``, and whether black was under the centre
at some pose ``<= k`` (what the cost's ``sigma_F`` reads).  Black seen and done are the
episode's ``black_step`` and ``white_step``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams, SimulationError
from pfsm.grammar import BEHAVIORS, DEFAULT_SHAPE, Fsm, decode, parse_vector
from pfsm.params import MicroParams
from pfsm.percepts import BF, COLLISIONS, FLOORS, WF
from pfsm.scenario import Scenario
from pfsm.statcheck import mean_interval

from .controllers import CONTINUOUS_RULES, panel_vector

__all__ = [
    "CELLS",
    "N_CELLS",
    "CELL_DIMS",
    "FULL",
    "COARSE",
    "cell_index",
    "cell_name",
    "Side",
    "Contribution",
    "FsmExplanation",
    "ExplainResult",
    "EpisodeSummary",
    "time_grid",
    "micro_side",
    "summarize_episode",
    "sim_side",
    "explain",
    "save_figure",
]

#: Every cell ``(b, f, c, m)``: behaviour id 1..3, floor code, collision code, black seen;
#: ``(90, 4)`` int, row ``(b - 1) * 30 + (f * 5 + c) * 2 + m`` (the chain's percept index).
CELLS = np.array([(b, f, c, m) for b in BEHAVIORS.ids for f in range(len(FLOORS))
                  for c in range(len(COLLISIONS)) for m in range(2)], dtype=np.int64)
CELLS.setflags(write=False)
N_CELLS = int(CELLS.shape[0])
#: Names of the four coordinates of a cell, for :meth:`FsmExplanation.contributions`'s ``by``.
CELL_DIMS = ("behavior", "floor", "collision", "seen")
FULL = CELL_DIMS
#: The coarse view: collision states pooled.
COARSE = ("behavior", "floor", "seen")

_FLOOR_WORDS = ("grey floor", "black floor", "white floor")
_COLLISION_WORDS = ("nothing in range", "obstacle in range", "touching an obstacle",
                    "wall in range", "touching a wall")
_SEEN_WORDS = ("before black was seen", "after black was seen")


def cell_index(b: np.ndarray | int, f: np.ndarray | int, c: np.ndarray | int,
               m: np.ndarray | int) -> np.ndarray | int:
    """Row of :data:`CELLS` of ``(b, f, c, m)`` (broadcasts over arrays)."""
    return (np.asarray(b) - 1) * 30 + (np.asarray(f) * 5 + np.asarray(c)) * 2 + np.asarray(m)


def cell_name(key: Sequence[int | None], *, short: bool = False) -> str:
    """A cell (or a group of cells, ``None`` for a pooled coordinate) in words.

    ``(2, 0, 0, 0)`` is "light following on grey floor, nothing in range, before black was
    seen"; ``short`` gives "LF GF NO m0".
    """
    b, f, c, m = key
    if short:
        parts = [BEHAVIORS[b].short if b is not None else None,
                 FLOORS[f] if f is not None else None,
                 COLLISIONS[c] if c is not None else None,
                 f"m{m}" if m is not None else None]
        return " ".join(p for p in parts if p is not None) or "all"
    head = BEHAVIORS[b].name if b is not None else "any behaviour"
    if f is not None:
        head += f" on {_FLOOR_WORDS[f]}"
    rest = [w for w in ((_COLLISION_WORDS[c] if c is not None else None),
                        (_SEEN_WORDS[m] if m is not None else None)) if w is not None]
    return ", ".join([head, *rest])


def _json(x: Any) -> Any:
    """Floats, lists and dicts with NaN/inf replaced by ``None`` (strict JSON)."""
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json(x.tolist())
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


@dataclass(frozen=True, eq=False)
class Side:
    """One level's view of one FSM.

    Attributes
    ----------
    mean_cost : float
        Eq. 1: the chain's exact expected cost, or the mean over the pymunk episodes.
    black_seen, done, cumulative_cost : ``(G,)`` arrays on :attr:`ExplainResult.times_s`
        ``P(black seen by t)``, ``P(done by t)`` and the cost accumulated by ``t`` (divided by
        the horizon's number of steps; the last entry is ``mean_cost`` up to rounding).
    share : ``(90,)`` array
        Share of the horizon's steps in each cell of :data:`CELLS` (sums to 1).
    step_cost : ``(90,)`` array
        Mean per-step cost in each cell.  On the chain it is the state reward of the cell (defined
        for every cell, visited or not); on pymunk ``NaN`` where no step fell into the cell.
    """

    mean_cost: float
    black_seen: np.ndarray = field(repr=False)
    done: np.ndarray = field(repr=False)
    cumulative_cost: np.ndarray = field(repr=False)
    share: np.ndarray = field(repr=False)
    step_cost: np.ndarray = field(repr=False)


@dataclass(frozen=True)
class Contribution:
    """One term of the error decomposition, for one cell or a group of cells.

    ``key`` is ``(b, f, c, m)`` with ``None`` for a pooled coordinate; ``kind`` is
    ``"occupancy"`` (``sum (share_micro - share_sim) cost_micro``) or ``"step cost"``
    (``sum share_sim (cost_micro - cost_sim)``).  ``cost_micro`` and ``cost_sim`` are means over
    the group weighted by pymunk's shares (the weights of the step-cost term; by the chain's
    shares where pymunk never visited the group).
    """

    key: tuple[int | None, int | None, int | None, int | None]
    kind: str
    value: float
    share_micro: float
    share_sim: float
    cost_micro: float
    cost_sim: float

    @property
    def name(self) -> str:
        return cell_name(self.key)

    @property
    def short_name(self) -> str:
        return cell_name(self.key, short=True)

    @property
    def text(self) -> str:
        """The term in words, e.g. "light following on grey floor, before black was seen: 31 %
        of the time in the chain vs 18 % in pymunk, +0.041"."""
        if self.kind == "occupancy":
            return (f"{self.name}: {100 * self.share_micro:.0f} % of the time in the chain vs "
                    f"{100 * self.share_sim:.0f} % in pymunk, {self.value:+.3f}")
        return (f"{self.name}: step cost {self.cost_micro:.3f} in the chain vs "
                f"{self.cost_sim:.3f} in pymunk over {100 * self.share_sim:.0f} % of pymunk's "
                f"time, {self.value:+.3f}")

    def to_dict(self) -> dict[str, Any]:
        return _json({"cell": cell_name(self.key, short=True), "kind": self.kind,
                      "value": self.value, "share_micro": self.share_micro,
                      "share_sim": self.share_sim, "cost_micro": self.cost_micro,
                      "cost_sim": self.cost_sim, "text": self.text})


@dataclass(frozen=True, eq=False)
class FsmExplanation:
    """Micro and pymunk side by side for one FSM, and the error decomposed over the cells.

    Attributes
    ----------
    name, vector : the FSM (full vector, continuous part included).
    seed : int
        The pymunk seed: ``simulate(decode(vector), episodes, seed)`` gives :attr:`sim`'s mean.
    micro, sim : :class:`Side`
    sim_interval : 95 % t-interval of the pymunk mean (``NaN`` for one episode).
    sim_std : sample standard deviation of the episode costs.
    episodes : pymunk episodes.
    sim_costs : ``(episodes,)`` the episode costs, in episode order.
    occupancy, step : ``(90,)`` the two terms of the decomposition per cell; their total is
        :attr:`error` (up to rounding).
    """

    name: str
    vector: tuple[float, ...]
    seed: int
    micro: Side
    sim: Side
    sim_interval: tuple[float, float]
    sim_std: float
    episodes: int
    sim_costs: np.ndarray = field(repr=False)
    occupancy: np.ndarray = field(repr=False)
    step: np.ndarray = field(repr=False)

    @property
    def error(self) -> float:
        """Micro minus pymunk mean cost."""
        return self.micro.mean_cost - self.sim.mean_cost

    @property
    def occupancy_total(self) -> float:
        return float(self.occupancy.sum())

    @property
    def step_total(self) -> float:
        return float(self.step.sum())

    def contributions(self, top: int | None = None, *,
                      by: Sequence[str] = FULL) -> list[Contribution]:
        """The terms of the decomposition, largest ``|value|`` first.

        Parameters
        ----------
        top : int, optional
            Keep the ``top`` largest (default all non-zero ones).
        by : sequence of :data:`CELL_DIMS`
            Coordinates that name a group; the others are pooled (``("behavior", "floor",
            "seen")`` pools the collision states).  Group terms are sums of cell terms, so they
            still add up to :attr:`error`.
        """
        keep = [CELL_DIMS.index(d) if d in CELL_DIMS else _bad_dim(d) for d in by]
        mask = np.zeros(4, dtype=bool)
        mask[keep] = True
        keys = np.where(mask, CELLS, -1)
        groups: dict[tuple, list[int]] = {}
        for i, k in enumerate(map(tuple, keys.tolist())):
            groups.setdefault(k, []).append(i)
        sm, ss = self.micro.share, self.sim.share
        cm, cs = self.micro.step_cost, np.nan_to_num(self.sim.step_cost)
        out = []
        for k, rows in groups.items():
            rows = np.asarray(rows)
            key = tuple(None if v < 0 else int(v) for v in k)
            Sm, Ss = float(sm[rows].sum()), float(ss[rows].sum())
            if Ss > 0:
                w = ss[rows] / Ss
                cmw, csw = float(w @ cm[rows]), float(w @ cs[rows])
            elif Sm > 0:
                cmw, csw = float(sm[rows] @ cm[rows] / Sm), math.nan
            else:
                cmw, csw = math.nan, math.nan
            occ = float(self.occupancy[rows].sum())
            st = float(self.step[rows].sum())
            if occ != 0.0:
                out.append(Contribution(key, "occupancy", occ, Sm, Ss, cmw, csw))
            if st != 0.0:
                out.append(Contribution(key, "step cost", st, Sm, Ss, cmw, csw))
        out.sort(key=lambda c: -abs(c.value))
        return out[:top] if top is not None else out

    def summary(self, top: int = 5, *, by: Sequence[str] = COARSE) -> str:
        """A few lines: both costs, the error split in two, the largest terms in words."""
        lo, hi = self.sim_interval
        lines = [f"{self.name}: micro {self.micro.mean_cost:.3f}, pymunk {self.sim.mean_cost:.3f} "
                 f"[{lo:.3f}, {hi:.3f}] ({self.episodes} episodes), error {self.error:+.3f} = "
                 f"occupancy {self.occupancy_total:+.3f} + step cost {self.step_total:+.3f}"]
        lines += [f"  {c.text}" for c in self.contributions(top, by=by)]
        return "\n".join(lines)

    def to_dict(self, *, top: int = 8) -> dict[str, Any]:
        """JSON-able: costs, curves, visited cells and the largest terms (fine and coarse)."""
        visited = np.flatnonzero((self.micro.share > 0) | (self.sim.share > 0))
        cells = [{"cell": cell_name(tuple(int(v) for v in CELLS[i]), short=True),
                  "behavior": BEHAVIORS[int(CELLS[i, 0])].short, "floor": FLOORS[CELLS[i, 1]],
                  "collision": COLLISIONS[CELLS[i, 2]], "seen": int(CELLS[i, 3]),
                  "share_micro": self.micro.share[i], "share_sim": self.sim.share[i],
                  "cost_micro": self.micro.step_cost[i], "cost_sim": self.sim.step_cost[i],
                  "occupancy": self.occupancy[i], "step_cost": self.step[i]} for i in visited]

        def side(s: Side) -> dict[str, Any]:
            return {"mean_cost": s.mean_cost, "black_seen": s.black_seen, "done": s.done,
                    "cumulative_cost": s.cumulative_cost}

        return _json({
            "name": self.name,
            "vector": list(self.vector),
            "seed": self.seed,
            "episodes": self.episodes,
            "micro": side(self.micro),
            "sim": {**side(self.sim), "interval": list(self.sim_interval), "std": self.sim_std,
                    "costs": self.sim_costs},
            "error": self.error,
            "decomposition": {"occupancy": self.occupancy_total, "step_cost": self.step_total},
            "cells": cells,
            "top": [c.to_dict() for c in self.contributions(top)],
            "top_coarse": [c.to_dict() for c in self.contributions(top, by=COARSE)],
        })


def _bad_dim(d: str) -> int:
    raise InvalidParams(f"cell coordinate {d!r}; allowed: {', '.join(CELL_DIMS)}")


@dataclass(frozen=True, eq=False)
class ExplainResult:
    """:func:`explain`'s answer: one :class:`FsmExplanation` per FSM, in input order.

    ``times_s`` ``(G,)`` is the common grid of the curves (0 to ``horizon_s``);
    ``micro_steps`` / ``sim_steps`` the horizon in steps of each level.
    """

    entries: tuple[FsmExplanation, ...]
    times_s: np.ndarray = field(repr=False)
    horizon_s: float = 120.0
    grid_s: float = 0.5
    micro_steps: int = 1200
    sim_steps: int = 3750
    episodes: int = 0
    params_name: str = ""
    wall_seconds: float = 0.0

    @property
    def errors(self) -> np.ndarray:
        """``(n,)`` micro minus pymunk mean cost per FSM."""
        return np.array([e.error for e in self.entries])

    @property
    def mae(self) -> float:
        return float(np.mean(np.abs(self.errors)))

    @property
    def max_error(self) -> float:
        return float(np.max(np.abs(self.errors)))

    @property
    def spearman(self) -> float:
        """Rank correlation of micro and pymunk means (NaN when either side is constant)."""
        from scipy import stats

        a = np.array([e.micro.mean_cost for e in self.entries])
        b = np.array([e.sim.mean_cost for e in self.entries])
        if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
            return math.nan
        return float(stats.spearmanr(a, b).statistic)

    @property
    def noise_floor(self) -> float:
        """The MAE an exact model would still show: ``mean(sqrt(2 / pi) std / sqrt(episodes))``."""
        return float(np.mean([math.sqrt(2 / math.pi) * e.sim_std / math.sqrt(e.episodes)
                              for e in self.entries]))

    def summary(self, top: int = 5) -> str:
        head = (f"{len(self.entries)} FSMs, {self.episodes} pymunk episodes each, "
                f"{self.horizon_s:g} s; params {self.params_name}: Spearman {self.spearman:.3f}, "
                f"MAE {self.mae:.3f}, max error {self.max_error:.3f}, noise floor "
                f"{self.noise_floor:.3f}")
        return "\n".join([head, *(e.summary(top) for e in self.entries)])

    def to_dict(self, *, top: int = 8) -> dict[str, Any]:
        return _json({
            "times_s": self.times_s,
            "horizon_s": self.horizon_s,
            "grid_s": self.grid_s,
            "micro_steps": self.micro_steps,
            "sim_steps": self.sim_steps,
            "episodes": self.episodes,
            "params": self.params_name,
            "spearman": self.spearman,
            "mae": self.mae,
            "max_error": self.max_error,
            "noise_floor": self.noise_floor,
            "wall_seconds": self.wall_seconds,
            "fsms": [e.to_dict(top=top) for e in self.entries],
        })


# --------------------------------------------------------------------------- the two sides


def time_grid(horizon_s: float, grid_s: float) -> np.ndarray:
    """``(G,)`` seconds ``0, grid_s, 2 grid_s, ...`` up to ``horizon_s``, which is always last."""
    if not (isinstance(grid_s, (int, float)) and math.isfinite(grid_s) and grid_s > 0):
        raise InvalidParams(f"grid_s = {grid_s!r}; allowed: a finite number > 0")
    n = int(math.floor(horizon_s / grid_s + 1e-9))
    t = np.arange(n + 1) * float(grid_s)
    if t[-1] < horizon_s - 1e-9:
        t = np.append(t, float(horizon_s))
    t[-1] = float(horizon_s)
    return t


def _grid_steps(times_s: np.ndarray, dt_s: float, steps: int, how: str) -> np.ndarray:
    """Step index of every grid time on a level of step ``dt_s`` (the last is ``steps``)."""
    x = times_s / dt_s
    k = np.rint(x) if how == "round" else np.floor(x + 1e-9)
    k = np.clip(k.astype(np.int64), 0, steps)
    k[-1] = steps
    return k


def micro_side(chain: Any, horizon_steps: int, times_s: np.ndarray) -> Side:
    """The chain's exact curves, shares and cell costs over ``horizon_steps`` steps.

    Parameters
    ----------
    chain : pfsm.chain.Chain
    horizon_steps : int
        ``T``: the mean cost is ``(1/T) sum_{k<T} E[r(X_k)]``.
    times_s : ``(G,)`` grid in seconds; time ``t`` is step ``round(t / dt)`` (the last is ``T``).

    Returns
    -------
    Side
        ``black_seen[j] = P(m_k = 1)``, ``done[j]`` from :func:`pfsm.evaluate.completion`,
        ``cumulative_cost[j] = (1/T) sum_{i<k} E[r(X_i)]`` at ``k = k_j``; ``share`` the
        expected share of steps ``0..T-1`` per cell; ``step_cost`` the reward of every cell.
    """
    from pfsm.chain import state_reward
    from pfsm.evaluate import completion
    from pfsm.horizon import check_horizon

    T = check_horizon(horizon_steps)
    P, r = chain.P, chain.reward
    X = np.empty((T + 1, chain.n_states))
    X[0] = chain.initial
    for k in range(T):
        X[k + 1] = X[k] @ P
    per_step = X[:T] @ r
    cum = np.concatenate([[0.0], np.cumsum(per_step)]) / T
    seen = X @ chain.labels["black_seen"].astype(float)
    done = completion(chain, T).p_done_by_step
    ks = _grid_steps(np.asarray(times_s, float), chain.dt_s, T, "round")
    q, f, c, m = chain.states.T
    behaviors = np.asarray(chain.fsm.behaviors)[q]
    occupancy = X[:T].sum(axis=0) / T
    share = np.bincount(cell_index(behaviors, f, c, m), weights=occupancy, minlength=N_CELLS)
    cost = state_reward(CELLS[:, 0], CELLS[:, 1], CELLS[:, 2], CELLS[:, 3], chain.params)
    return Side(float(cum[-1]), seen[ks], done[ks], cum[ks], share, cost)


@dataclass(frozen=True, eq=False)
class EpisodeSummary:
    """What :func:`explain` keeps of one recorded pymunk episode.

    ``cost`` is the episode's eq.-1 cost (:attr:`pfsm.sim.episode.EpisodeResult.cost`);
    ``black_step`` / ``white_step`` its first pose on black / on white after black (``None`` if
    never); ``cell_steps`` ``(90,)`` the number of steps ``k = 1..T`` per cell, ``cell_cost``
    ``(90,)`` their summed cost; ``cum_cost`` ``(G,)`` the summed cost of steps ``1..K_j`` (not
    divided by ``T``); ``steps`` is ``T``.
    """

    cost: float
    black_step: int | None
    white_step: int | None
    cell_steps: np.ndarray
    cell_cost: np.ndarray
    cum_cost: np.ndarray
    steps: int


PERCEPT_RULES = ("truth", "sensors")


def summarize_episode(ep: Any, scenario: Scenario, grid_steps: np.ndarray,
                      percepts: str = "truth") -> EpisodeSummary:
    """Reduce a recorded :class:`~pfsm.sim.episode.EpisodeResult` to an :class:`EpisodeSummary`.

    Parameters
    ----------
    ep : EpisodeResult with a trajectory (``record=True``).
    scenario : gives the robot radius, the sensor range and ``V_max`` of the classification and
        the cost.
    grid_steps : ``(G,)`` int, the step ``K_j`` of every grid time (``0..T``).
    percepts : {"truth", "sensors"}
        How a pose becomes a cell and black seen and done are read: by the centre and by
        distance in every direction (the paper's model), or as the calibrated rate model reads
        them, by the ground sensors and the infrared rays (:mod:`calibrate.classify`); eq. 1's
        cost is the truth's either way.
    """
    from pfsm.sim.episode import robot_for, step_costs

    tr = ep.trajectory
    if tr is None:
        raise SimulationError("summarize_episode needs an episode run with record=True")
    arena = ep.world.arena
    robot = robot_for(scenario)
    x, y = tr.x_m, tr.y_m
    costs = step_costs(arena, x, y, dt_s=ep.dt_s, scenario=scenario, robot=robot)
    black_step, white_step = ep.black_step, ep.white_step
    if percepts == "sensors":
        from .classify import _sensor_floor, sensing_distance_m

        theta = tr.theta_rad
        centre = arena.floor_at(x, y)
        floor = _sensor_floor(arena, x, y, theta, np.zeros(x.size, dtype=np.int64), centre)
        coll = arena.collision_seen_at(x, y, theta, ray_angles_rad=np.asarray(robot.ir_angles_rad),
                                       robot_radius_m=scenario.robot_radius_m,
                                       sensing_m=sensing_distance_m())
        seen = np.maximum.accumulate(floor == BF).astype(np.int64)
        hit = np.flatnonzero(seen)
        black_step = int(hit[0]) if hit.size else None
        white = np.flatnonzero((floor == WF) & (seen == 1))
        white_step = int(white[0]) if white.size else None
    else:
        floor = arena.floor_at(x, y)
        coll = arena.collision_at(x, y, robot_radius_m=scenario.robot_radius_m,
                                  sensor_range_m=scenario.sensor_range_m)
        seen = np.maximum.accumulate(floor == BF).astype(np.int64)
    cells = cell_index(tr.behavior.astype(np.int64), floor[1:], coll[1:], seen[1:])
    cum = np.concatenate([[0.0], np.cumsum(costs)])
    return EpisodeSummary(
        cost=float(ep.cost),
        black_step=black_step,
        white_step=white_step,
        cell_steps=np.bincount(cells, minlength=N_CELLS),
        cell_cost=np.bincount(cells, weights=costs, minlength=N_CELLS),
        cum_cost=cum[np.asarray(grid_steps)],
        steps=int(ep.steps),
    )


def _first_by(step: int | None, grid_steps: np.ndarray) -> np.ndarray:
    if step is None:
        return np.zeros(grid_steps.shape)
    return (step <= grid_steps).astype(float)


def sim_side(summaries: Sequence[EpisodeSummary], grid_steps: np.ndarray) -> Side:
    """Aggregate episode summaries (in episode order) into the pymunk :class:`Side`.

    Shares are steps per cell over all episodes' steps; cell costs summed cost over steps in the
    cell (``NaN`` where none); curves are means over episodes; the mean cost is the mean of the
    episode costs, computed as :func:`pfsm.sim.simulate.simulate` computes it.
    """
    n = len(summaries)
    if n == 0:
        raise SimulationError("sim_side needs at least one episode")
    T = summaries[0].steps
    steps = np.sum([s.cell_steps for s in summaries], axis=0)
    cost_sum = np.sum([s.cell_cost for s in summaries], axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        cell_cost = np.where(steps > 0, cost_sum / np.maximum(steps, 1), np.nan)
    share = steps / (n * T)
    black = np.mean([_first_by(s.black_step, grid_steps) for s in summaries], axis=0)
    done = np.mean([_first_by(s.white_step, grid_steps) for s in summaries], axis=0)
    cum = np.mean([s.cum_cost for s in summaries], axis=0) / T
    mean = float(np.asarray([s.cost for s in summaries]).mean())
    return Side(mean, black, done, cum, share, cell_cost)


def _episode_task(task: tuple) -> EpisodeSummary:
    """One recorded episode, seeded as :func:`pfsm.sim.simulate.simulate` seeds it, reduced."""
    from pfsm.sim.episode import run_episode
    from pfsm.sim.simulate import episode_seed

    fsm, seed, index, scenario, horizon_s, grid_steps, percepts = task
    ep = run_episode(fsm, episode_seed(seed, index), scenario=scenario, horizon_s=horizon_s,
                     record=True)
    return summarize_episode(ep, scenario, grid_steps, percepts)


# --------------------------------------------------------------------------- explain




def _as_named_fsm(item: Any, continuous: str) -> tuple[str, Fsm]:
    name = None
    if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
        name, item = item
    if isinstance(item, Fsm):
        fsm = item
    else:
        v = parse_vector(item) if isinstance(item, str) else np.asarray(item, dtype=float)
        if v.ndim == 1 and v.size == DEFAULT_SHAPE.n_discrete:
            v = panel_vector(v, continuous)
        fsm = decode(v)
    if name is None:
        d = fsm.vector[: fsm.shape.n_discrete]
        name = "[" + " ".join(str(int(x)) for x in d) + "]"
    return name, fsm


def _check_count(name: str, value: object, low: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
            or value < low:
        raise SimulationError(f"{name} = {value!r}; allowed: an integer >= {low}")
    return int(value)


def explain(params: MicroParams | str | Path, vectors: Sequence[Any], *, episodes: int = 100,
            seed: int | Sequence[int] = 0, workers: int = 1,
            scenario: Scenario, horizon_s: float | None = None,
            grid_s: float = 0.5, continuous: str = "matched",
            progress: Callable[[int, int], None] | None = None) -> ExplainResult:
    """Put the microscopic chain and pymunk side by side for each FSM (module docstring).

    Parameters
    ----------
    params : MicroParams or path of a calibration file (read by :func:`pfsm.params.load_params`,
        the chain ``pfsm cost --params`` evaluates).
    vectors : sequence
        FSMs: decoded :class:`~pfsm.grammar.Fsm`, full vectors, or discrete parts (text or
        numbers), each optionally as a ``(name, fsm)`` pair.  A discrete part gets the matched
        continuous part (:func:`calibrate.controllers.panel_vector`) or, with
        ``continuous="default"``, the grammar's default.
    episodes : int
        pymunk episodes per FSM.
    seed : int or sequence of int
        pymunk seed: one for every FSM (the same worlds, starts and noise for each, which sharpens
        comparisons between FSMs), or one per FSM.  Episode ``i`` of an FSM with seed ``s`` is
        :func:`pfsm.sim.simulate.episode_seed` ``(s, i)``, so ``simulate(fsm, episodes, s)`` has
        the same mean.
    workers : int
        Local processes for the episodes (a ``ProcessPoolExecutor`` when > 1); the result does not
        depend on it.
    scenario : Scenario
        The pymunk world and the classification's robot radius and sensor range.
    horizon_s : float, optional
        Horizon of both levels (default ``scenario.horizon_s``); the chain runs
        ``round(horizon_s / params.dt_s)`` steps.
    grid_s : float
        Spacing of the curves' grid (seconds).
    progress : callable, optional
        ``progress(done, total)`` after each FSM.

    Returns
    -------
    ExplainResult
    """
    from pfsm.chain import build_chain
    from pfsm.horizon import horizon_steps
    from pfsm.seeding import resolve_seed
    from pfsm.sim.episode import control_steps, robot_for

    start = time.perf_counter()
    if not isinstance(params, MicroParams):
        from pfsm.params import load_params

        params = load_params(params, scenario=scenario)
    if continuous not in CONTINUOUS_RULES:
        raise InvalidParams(f"continuous = {continuous!r}; allowed: {', '.join(CONTINUOUS_RULES)}")
    named = [_as_named_fsm(item, continuous) for item in vectors]
    if not named:
        raise InvalidParams("explain needs at least one FSM")
    n_ep = _check_count("episodes", episodes, 1)
    n_workers = _check_count("workers", workers, 1)
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_)):
        seeds = [resolve_seed(int(seed))] * len(named)
    else:
        seeds = [resolve_seed(s) for s in seed]
        if len(seeds) != len(named):
            raise SimulationError(f"{len(seeds)} seeds for {len(named)} FSMs; give one per FSM "
                                  "or a single integer")
    h = float(scenario.horizon_s if horizon_s is None else horizon_s)
    T_sim = control_steps(h, robot_for(scenario))
    T_micro = horizon_steps(h, params.dt_s)
    times = time_grid(h, grid_s)
    k_sim = _grid_steps(times, robot_for(scenario).control_step_s, T_sim, "floor")

    percepts = "sensors" if params.model == "rates" else "truth"
    tasks = [(fsm, s, i, scenario, h, k_sim, percepts) for (_, fsm), s in zip(named, seeds)
             for i in range(n_ep)]
    pool = ProcessPoolExecutor(max_workers=min(n_workers, len(tasks))) if n_workers > 1 else None
    entries = []
    try:
        results = (pool.map(_episode_task, tasks, chunksize=max(1, min(8, n_ep // (2 * n_workers))))
                   if pool is not None else map(_episode_task, tasks))
        results = iter(results)
        for j, ((name, fsm), s) in enumerate(zip(named, seeds)):
            summaries = [next(results) for _ in range(n_ep)]
            chain = build_chain(fsm, params)
            micro = micro_side(chain, T_micro, times)
            sim = sim_side(summaries, k_sim)
            costs = np.asarray([x.cost for x in summaries])
            occupancy = (micro.share - sim.share) * micro.step_cost
            step = sim.share * (micro.step_cost - np.nan_to_num(sim.step_cost))
            entries.append(FsmExplanation(
                name=name, vector=tuple(float(v) for v in fsm.vector), seed=s, micro=micro,
                sim=sim, sim_interval=mean_interval(costs),
                sim_std=float(costs.std(ddof=1)) if n_ep > 1 else 0.0, episodes=n_ep,
                sim_costs=costs, occupancy=occupancy, step=step))
            if progress is not None:
                progress(j + 1, len(named))
    finally:
        if pool is not None:
            pool.shutdown()
    return ExplainResult(tuple(entries), times, h, float(grid_s), T_micro, T_sim, n_ep,
                         params.name, time.perf_counter() - start)


# --------------------------------------------------------------------------- figure


def save_figure(result: ExplainResult, path: str | Path, *, top: int = 6,
                by: Sequence[str] = COARSE) -> Path:
    """Draw ``result`` as a PNG: one row per FSM.

    Columns: ``P(black seen by t)``, ``P(done by t)`` and the cumulative cost, micro (solid) vs
    pymunk (dashed), and a bar chart of the ``top`` largest terms of the decomposition
    (grouped by ``by``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result.entries)
    fig, axes = plt.subplots(n, 4, figsize=(17, 2.7 * n), dpi=100, squeeze=False,
                             gridspec_kw={"width_ratios": [1, 1, 1, 1.5]})
    t = result.times_s
    for row, e in zip(axes, result.entries):
        for ax, attr, label in zip(row[:3], ("black_seen", "done", "cumulative_cost"),
                                   ("P(black seen by t)", "P(done by t)", "cumulative cost")):
            ax.plot(t, getattr(e.micro, attr), color="tab:blue", lw=1.4, label="micro")
            ax.plot(t, getattr(e.sim, attr), color="tab:orange", lw=1.4, ls="--",
                    label=f"pymunk ({e.episodes})")
            ax.set_xlim(0, result.horizon_s)
            ax.set_ylim(0, 1.02)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
        row[0].set_title(f"{e.name}", fontsize=9, loc="left")
        row[2].set_title(f"micro {e.micro.mean_cost:.3f} vs pymunk {e.sim.mean_cost:.3f}",
                         fontsize=8)
        row[0].legend(fontsize=7, loc="lower right")
        terms = e.contributions(top, by=by)
        ax = row[3]
        if terms:
            labels = [f"{c.short_name} {'occ' if c.kind == 'occupancy' else 'step'}" for c in terms]
            values = [c.value for c in terms]
            colors = ["tab:red" if v > 0 else "tab:green" for v in values]
            y = np.arange(len(terms))[::-1]
            ax.barh(y, values, color=colors)
            ax.set_yticks(y)
            ax.set_yticklabels(labels, fontsize=7)
            ax.axvline(0, color="grey", lw=0.8)
        ax.set_title(f"error {e.error:+.3f} = occupancy {e.occupancy_total:+.3f} + step "
                     f"{e.step_total:+.3f}", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    for ax in axes[-1, :3]:
        ax.set_xlabel("time (s)", fontsize=8)
    axes[-1, 3].set_xlabel("contribution to micro - pymunk", fontsize=8)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p)
    plt.close(fig)
    return p
