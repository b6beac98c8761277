"""The calibrated perceptual model: per behaviour, a continuous-time Markov chain over joint
floor-and-collision states, turned into one exact step kernel.

The paper's perceptual PFSMs (:mod:`pfsm.perception`) draw the floor and the collision state
independently, with one per-step probability per arc.  Calibrated from logs, the robot shows
what that cannot hold (``docs/calibration.md``): a floor changes at rates that depend on what is
in range (Braitenberg reaches black from open floor, almost never while following a wall), a
stay depends on how it began (a behaviour switched on at a wall leaves it more slowly than one
that drove there itself), and a light-following contact either slides off within a second or
never ends.  A :class:`RateModel` holds, per behaviour ``b`` and context ``e``, the rate
``rates[b, e, s, s']`` (per second) of every move between perceptual states of its
:class:`~pfsm.percepts.PerceptSpace` — a hidden "stuck" copy of a contact is its own state —
and, optionally, eq. 1's mean step cost per observable cell.  A "centre behind" copy of a state
(the ground sensors have read black, the centre has not been on black yet) is its own state
too, entered on a share of first arrivals on black (:attr:`RateModel.lag_entry`).

A Braitenberg slot and a light-following slot that hand over to each other on the same percept
alternate every control step on the robot: the wheels then follow neither behaviour but a
mixture of the two, which the logs show dwelling at walls the light lies behind far longer than
either behaviour alone does.  :attr:`RateModel.pair_rates` are that mixture's own rates (the
pseudo-behaviour :data:`PAIR`), and the product chain steps such a state by them.

One step of ``dt`` is ``expm(Q_b dt)`` of the generator over ``(state, context)``, where a move
that changes the observable collision state sets the context to ``own`` (the behaviour now
moving entered the new stay itself); the product chain adds ``m`` and sets ``switched`` when the
FSM changes behaviour.  So the model stays an explicit DTMC, exact for ``pfsm cost``, ``rank``,
``export`` and ``verify`` alike.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams
from pfsm.percepts import BF, COLLISIONS, FLOORS, PerceptSpace

__all__ = ["RATES_KIND", "PAIR", "PAIR_BEHAVIORS", "RateModel", "rate_model_from_dict",
           "expm_small"]

#: The ``kind`` of the parameter file's ``rate_model`` block that :func:`rate_model_from_dict` reads.
RATES_KIND = "joint-ctmc"
_BEHAVIORS = ("BB", "LF", "SP")
#: Pseudo-behaviour id of a Braitenberg and a light-following slot alternating every control
#: step (:attr:`RateModel.pair_rates`); behaviour ids proper are 1..3.
PAIR = 4
#: The behaviour ids whose alternation :data:`PAIR` describes.
PAIR_BEHAVIORS = frozenset({1, 2})


@dataclass(frozen=True, eq=False)
class RateModel:
    """Rates of moves between perceptual states, per behaviour and context.

    Attributes
    ----------
    space : PerceptSpace
        The perceptual states, their observables and the contexts.
    rates : ndarray, shape (3, E, S, S)
        ``[b - 1, e, s, s']``: rate per second of the move ``s -> s'`` under behaviour ``b`` in
        context ``e`` (the diagonal is ignored).
    own_context : int
        The context a change of the observable collision state sets.
    step_cost : ndarray, shape (3, 3, 5, 2), or None
        Eq. 1's mean step cost per ``(b - 1, f, c, m)`` cell; NaN cells, or None for all of
        them, take the analytic cost.
    name : str
        Where the model came from (the parameter file's provenance tag).
    seen_rates : ndarray, shape (3, E, S, S), or None
        The rates once black was seen (``m = 1``), when they differ: where the robot is after a
        black patch is not where it was before (a patch lies away from the white zone), so
        Braitenberg reaches white more slowly after one.  None: ``rates`` for both.
    lag_entry : ndarray, shape (3,), or None
        With "centre behind" copies in the space: per behaviour, the share of first arrivals
        on black (``m = 0`` to ``1``) at which the four ground sensors read black while the
        centre is still off it.  Before black was seen, every move onto a black state goes to
        that state's copy with this share (the copy's own rates, read from ``rates``, carry
        the centre on).  None: no copies.
    pair_rates : ndarray, shape (E, S, S), or None
        Rates of the pseudo-behaviour :data:`PAIR`: Braitenberg and light following handing
        over to each other every control step.  None: such a pair steps by its two
        behaviours' own rates in turn.
    pair_lag_entry : float
        :attr:`lag_entry` of the pair (read with "centre behind" copies only).
    """

    space: PerceptSpace
    rates: np.ndarray = field(repr=False)
    own_context: int = 0
    step_cost: np.ndarray | None = field(default=None, repr=False)
    name: str = "rates"
    seen_rates: np.ndarray | None = field(default=None, repr=False)
    lag_entry: np.ndarray | None = field(default=None, repr=False)
    pair_rates: np.ndarray | None = field(default=None, repr=False)
    pair_lag_entry: float = 0.0

    def __post_init__(self) -> None:
        S, E = self.space.n_states, self.space.n_contexts
        if not 0.0 <= float(self.pair_lag_entry) <= 1.0:
            raise InvalidParams(f"pair lag_entry {self.pair_lag_entry!r}; allowed: a share in "
                                "[0, 1]")
        object.__setattr__(self, "pair_lag_entry", float(self.pair_lag_entry))
        if self.lag_entry is not None:
            share = np.array(self.lag_entry, dtype=float)
            if share.shape != (3,) or not np.isfinite(share).all() or (share < 0).any() \
                    or (share > 1).any():
                raise InvalidParams(f"lag_entry {share.tolist()}; allowed: three shares in [0, 1]")
            if not self.space.has_lag:
                raise InvalidParams("lag_entry needs 'centre behind' states in the space")
            share.setflags(write=False)
            object.__setattr__(self, "lag_entry", share)
        for key, shape in (("rates", (3, E, S, S)), ("seen_rates", (3, E, S, S)),
                           ("pair_rates", (E, S, S))):
            if getattr(self, key) is None:
                continue
            r = np.array(getattr(self, key), dtype=float)
            if r.shape != shape:
                raise InvalidParams(f"{key} have shape {r.shape}; the space needs {shape}")
            if not np.isfinite(r).all() or (r < 0).any():
                raise InvalidParams(f"{key} must be finite numbers >= 0 per second")
            r[..., np.arange(S), np.arange(S)] = 0.0
            r.setflags(write=False)
            object.__setattr__(self, key, r)
        if not 0 <= self.own_context < E:
            raise InvalidParams(f"own context {self.own_context}; the space has {E} contexts")
        if self.step_cost is not None:
            c = np.array(self.step_cost, dtype=float)
            known = c[~np.isnan(c)] if c.shape == (3, 3, 5, 2) else c
            if c.shape != (3, 3, 5, 2) or not np.isfinite(known).all() or (known < 0).any() \
                    or (known > 1).any():
                raise InvalidParams("step_cost must be a (3, 3, 5, 2) table of numbers in [0, 1] "
                                    "(NaN: the analytic cost)")
            c.setflags(write=False)
            object.__setattr__(self, "step_cost", c)

    def seen_tables(self) -> list[tuple[int | None, np.ndarray]]:
        """``[(m, rates)]``: one rate table for both ``m`` (``m`` None), or one before and one
        after black was seen (rates of their own after black, or a first arrival on black that
        can leave the centre behind, which only a step before black was seen does)."""
        if self.seen_rates is None and self.lag_entry is None:
            return [(None, self.rates)]
        return [(0, self.rates), (1, self.rates_at(1))]

    def rates_at(self, m: int) -> np.ndarray:
        """``(3, E, S, S)``: the rates before (``m = 0``) or after (``m = 1``) black was seen."""
        return self.seen_rates if m and self.seen_rates is not None else self.rates

    def rates_of(self, b: int, m: int = 0) -> np.ndarray:
        """``(E, S, S)``: the rates of behaviour id ``b`` (or :data:`PAIR`) with black seen
        ``m``; the pair has one table for both ``m``."""
        if b == PAIR:
            if self.pair_rates is None:
                raise InvalidParams("this rate model has no rates of its own for a "
                                    "Braitenberg / light-following pair")
            return self.pair_rates
        return self.rates_at(m)[b - 1]

    def generator(self, b: int, m: int = 0) -> np.ndarray:
        """``(E S, E S)`` generator over ``z = e S + s`` of behaviour id ``b`` (or
        :data:`PAIR`) with black seen ``m``."""
        return self.generator_of(self.rates_of(b, m), b, m)

    def entry_split(self, R: np.ndarray, b: int, m: int) -> np.ndarray:
        """``(E, S, S)`` rates ``R`` of behaviour id ``b`` with, before black was seen, the share
        :attr:`lag_entry` of every move from a plain state off black onto a black state moved
        to that state's "centre behind" copy; ``R`` itself otherwise.  Linear in ``R``."""
        if self.lag_entry is None or m:
            return R
        sp = self.space
        share = self.pair_lag_entry if b == PAIR else float(self.lag_entry[b - 1])
        src = np.flatnonzero(~sp.lag & (sp.obs_f != BF))
        dst = np.flatnonzero(~sp.lag & (sp.obs_f == BF) & (sp.lag_copy >= 0))
        out = np.array(R, dtype=float)
        moved = out[:, src[:, None], dst[None, :]] * share
        out[:, src[:, None], dst[None, :]] -= moved
        out[:, src[:, None], sp.lag_copy[dst][None, :]] += moved
        return out

    def generator_of(self, rates_b: np.ndarray, b: int, m: int = 0) -> np.ndarray:
        """``(E S, E S)`` generator of behaviour id ``b`` with black seen ``m`` from its rates
        ``rates_b`` ``(E, S, S)`` (linear in them: a derivative of the rates in their place
        gives the generator's)."""
        sp = self.space
        S, E = sp.n_states, sp.n_contexts
        Q = np.zeros((E * S, E * S))
        changes_c = sp.obs_c[:, None] != sp.obs_c[None, :]
        rates_b = self.entry_split(rates_b, b, m)
        for e in range(E):
            R = rates_b[e]
            rows = e * S + np.arange(S)
            # a move that changes what is in range starts a stay of the behaviour's own
            Q[rows[:, None], self.own_context * S + np.arange(S)[None, :]] += np.where(changes_c, R, 0)
            Q[rows[:, None], rows[None, :]] += np.where(changes_c, 0, R)
        Q[np.diag_indices_from(Q)] = 0.0
        Q[np.diag_indices_from(Q)] = -Q.sum(axis=1)
        return Q

    def step_kernels(self, dt_s: float, m: int = 0) -> np.ndarray:
        """``(3, E S, E S)``: one step of ``dt_s`` over ``(context, state)``, ``expm(Q dt)``,
        from a percept with black seen ``m``."""
        out = np.stack([expm_small(self.generator(b, m) * dt_s) for b in (1, 2, 3)])
        out = np.clip(out, 0.0, None)  # rounding of expm
        return out / out.sum(axis=2, keepdims=True)

    def pair_step_kernel(self, dt_s: float, m: int = 0) -> np.ndarray:
        """``(E S, E S)``: one step of :data:`PAIR`, ``expm(Q dt)``, with black seen ``m``."""
        K = np.clip(expm_small(self.generator(PAIR, m) * dt_s), 0.0, None)
        return K / K.sum(axis=1, keepdims=True)

    def percept_kernels(self, dt_s: float) -> np.ndarray:
        """``(3, n, n)`` over the space's percepts: :meth:`step_kernels` and ``m``'s update."""
        Kzm = [self.step_kernels(dt_s, 0)]
        Kzm.append(Kzm[0] if len(self.seen_tables()) == 1 else self.step_kernels(dt_s, 1))
        return self._with_seen(Kzm)

    def pair_percept_kernel(self, dt_s: float) -> np.ndarray | None:
        """``(n, n)``: :meth:`pair_step_kernel` and ``m``'s update; None without pair rates."""
        if self.pair_rates is None:
            return None
        K0 = self.pair_step_kernel(dt_s, 0)
        K1 = K0 if self.lag_entry is None else self.pair_step_kernel(dt_s, 1)
        return self._with_seen([K0[None], K1[None]])[0]

    def _with_seen(self, Kzm: list[np.ndarray]) -> np.ndarray:
        """``(k, n, n)`` over percepts from ``(k, Z, Z)`` steps before and after black was seen."""
        sp = self.space
        Z = sp.n_states * sp.n_contexts
        black = sp.sets_seen[np.arange(Z) % sp.n_states]  # (Z,) lands on black
        K = np.zeros((Kzm[0].shape[0], sp.n, sp.n))
        for m in (0, 1):
            rows = np.arange(Z) * 2 + m
            for m2 in (0, 1):
                # m' = m or (lands on black)
                allowed = np.full(Z, m2 == 1) if m == 1 else np.where(black, m2 == 1, m2 == 0)
                cols = np.arange(Z) * 2 + m2
                K[:, rows[:, None], cols[None, :]] = Kzm[m] * allowed.astype(float)[None, None, :]
        return K

    def to_dict(self) -> dict[str, Any]:
        """The parameter file's ``rate_model`` block (every nonzero rate by name)."""
        sp = self.space

        def rows_of(rates_b: np.ndarray) -> list[dict[str, Any]]:
            return [{"context": sp.contexts[e], "from": sp.state_names[s],
                     "to": sp.state_names[s2], "rate_per_s": float(rates_b[e, s, s2])}
                    for e in range(sp.n_contexts) for s, s2 in zip(*np.nonzero(rates_b[e]))]

        def listed(rates: np.ndarray) -> dict[str, list[dict[str, Any]]]:
            return {b: rows_of(rates[bi]) for bi, b in enumerate(_BEHAVIORS)}

        moves = listed(self.rates)
        out: dict[str, Any] = {
            "kind": RATES_KIND,
            "states": [_state_dict(sp, s) for s in range(sp.n_states)],
            "contexts": list(sp.contexts),
            "own_context": sp.contexts[self.own_context],
            "switched_context": None if sp.switched is None else sp.contexts[sp.switched],
            "start_context": sp.contexts[sp.start_context],
            "moves": moves,
        }
        if self.seen_rates is not None:
            out["moves_after_black"] = listed(self.seen_rates)
        if self.lag_entry is not None:
            out["lag_entry"] = {b: float(v) for b, v in zip(_BEHAVIORS, self.lag_entry)}
        if self.pair_rates is not None:
            out["pair"] = {"behaviors": [_BEHAVIORS[b - 1] for b in sorted(PAIR_BEHAVIORS)],
                           "moves": rows_of(self.pair_rates),
                           "lag_entry": self.pair_lag_entry}
        if self.step_cost is not None:
            out["step_cost"] = [[[[None if np.isnan(v) else float(v) for v in cell] for cell in cc]
                                 for cc in bb] for bb in self.step_cost.tolist()]
        return out


def _state_dict(sp: PerceptSpace, s: int) -> dict[str, Any]:
    out: dict[str, Any] = {"name": sp.state_names[s], "floor": FLOORS[sp.obs_f[s]],
                           "collision": COLLISIONS[sp.obs_c[s]]}
    if sp.lag[s]:
        out["centre_behind_of"] = sp.state_names[sp.lag_of[s]]
    return out


def rate_model_from_dict(data: Any, *, where: str, name: str = "rates") -> RateModel:
    """A :class:`RateModel` from the parameter file's ``rate_model`` block
    (:meth:`RateModel.to_dict`).

    ``step_cost`` cells the file leaves ``null`` (too few steps in the logs) stay NaN: the
    analytic cost of the same parameters stands there (:func:`pfsm.kernels.step_cost_table`).
    Every problem is one :class:`InvalidParams` naming the entry and what is allowed.
    """
    if not isinstance(data, Mapping) or data.get("kind") != RATES_KIND:
        raise InvalidParams(f"{where}: rate_model.kind must be {RATES_KIND!r}")
    try:
        states = list(data["states"])
        names = [str(s["name"]) for s in states]
        obs_f = [FLOORS.index(s["floor"]) for s in states]
        obs_c = [COLLISIONS.index(s["collision"]) for s in states]
        contexts = [str(c) for c in data["contexts"]]
        own = contexts.index(data["own_context"])
        switched = None if data.get("switched_context") is None \
            else contexts.index(data["switched_context"])
        start = contexts.index(data["start_context"])
        lag_of = [-1 if s.get("centre_behind_of") is None else names.index(s["centre_behind_of"])
                  for s in states]
    except (KeyError, TypeError, ValueError) as exc:
        raise InvalidParams(
            f"{where}: rate_model needs states [{{name, floor (GF/BF/WF), collision (NO/OS/OC/WS/WC)}}], "
            f"contexts, own_context, switched_context and start_context naming contexts, and "
            f"centre_behind_of naming a state where given ({exc})"
        ) from None
    if len(set(names)) != len(names) or not contexts:
        raise InvalidParams(f"{where}: rate_model needs distinct state names and at least one context")
    for f in range(len(FLOORS)):
        if not any(fo == f and co == 0 for fo, co in zip(obs_f, obs_c)):
            raise InvalidParams(f"{where}: rate_model.states lacks a state on {FLOORS[f]} with "
                                "nothing in range")
    try:
        space = PerceptSpace(obs_f, obs_c, names, contexts, switched, start, lag_of)
    except ValueError as exc:
        raise InvalidParams(f"{where}: rate_model.states: {exc}") from None
    S, E = len(names), len(contexts)

    def read_rows(R: np.ndarray, rows: Any, key: str) -> None:
        for i, row in enumerate(rows):
            try:
                e = contexts.index(row["context"])
                s, s2 = names.index(row["from"]), names.index(row["to"])
                v = float(row["rate_per_s"])
            except (KeyError, TypeError, ValueError):
                raise InvalidParams(
                    f"{where}: rate_model.{key}[{i}] = {row!r}; needs context, from, to "
                    "(names of contexts and states) and rate_per_s") from None
            if not np.isfinite(v) or v < 0:
                raise InvalidParams(f"{where}: rate_model.{key}[{i}].rate_per_s = {v!r}; "
                                    "allowed: a finite number >= 0")
            R[e, s, s2] = v

    def read_moves(key: str) -> np.ndarray:
        R = np.zeros((3, E, S, S))
        moves = data.get(key, {})
        if not isinstance(moves, Mapping):
            raise InvalidParams(f"{where}: rate_model.{key} must map behaviours to lists of moves")
        for b, rows in moves.items():
            if b not in _BEHAVIORS:
                raise InvalidParams(f"{where}: rate_model.{key} behaviour {b!r}; allowed: "
                                    f"{', '.join(_BEHAVIORS)}")
            read_rows(R[_BEHAVIORS.index(b)], rows, f"{key}.{b}")
        return R

    def read_pair(block: Any) -> tuple[np.ndarray | None, float]:
        if block is None:
            return None, 0.0
        pair = [_BEHAVIORS[b - 1] for b in sorted(PAIR_BEHAVIORS)]
        if not isinstance(block, Mapping) or list(block.get("behaviors", [])) != pair:
            raise InvalidParams(f"{where}: rate_model.pair must name behaviors {pair} and give "
                                "moves and lag_entry")
        R = np.zeros((E, S, S))
        read_rows(R, block.get("moves", []), "pair.moves")
        try:
            share = float(block.get("lag_entry", 0.0))
        except (TypeError, ValueError):
            share = math.nan
        if not 0.0 <= share <= 1.0:
            raise InvalidParams(f"{where}: rate_model.pair.lag_entry = {block.get('lag_entry')!r}; "
                                "allowed: a share in [0, 1]")
        return R, share

    R = read_moves("moves")
    seen = read_moves("moves_after_black") if data.get("moves_after_black") is not None else None
    cost = data.get("step_cost")
    if cost is not None:
        try:
            table = np.array([[[[np.nan if v is None else float(v) for v in cell] for cell in cc]
                               for cc in bb] for bb in cost], dtype=float)
        except (TypeError, ValueError):
            raise InvalidParams(f"{where}: rate_model.step_cost must be a (3, 3, 5, 2) table of "
                                "numbers or null") from None
        cost = table
    lag = data.get("lag_entry")
    if lag is not None:
        try:
            lag = np.array([float(lag[b]) for b in _BEHAVIORS])
        except (KeyError, TypeError, ValueError):
            raise InvalidParams(f"{where}: rate_model.lag_entry must give a share in [0, 1] for "
                                f"each of {', '.join(_BEHAVIORS)}") from None
    pair, pair_share = read_pair(data.get("pair"))
    try:
        return RateModel(space, R, own, cost, name, seen, lag, pair, pair_share)
    except (InvalidParams, ValueError) as exc:
        raise InvalidParams(f"{where}: {exc}") from None


def expm_small(A: np.ndarray) -> np.ndarray:
    """``exp(A)`` by scaling and squaring with the degree-13 Pade approximant (Higham 2005), in
    numpy; agrees with :func:`scipy.linalg.expm` to rounding."""
    b = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
         129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
         40840800.0, 960960.0, 16380.0, 182.0, 1.0)
    norm = float(np.abs(A).sum(axis=0).max())
    s = max(0, int(math.ceil(math.log2(norm / 5.371920351148152)))) if norm > 5.371920351148152 \
        else 0
    A = A / (2.0 ** s)
    ident = np.eye(A.shape[0])
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A4 @ A2
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2) + b[7] * A6 + b[5] * A4 + b[3] * A2
             + b[1] * ident)
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 \
        + b[0] * ident
    R = np.linalg.solve(V - U, V + U)
    for _ in range(s):
        R = R @ R
    return R
