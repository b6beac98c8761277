"""Ranges of the calibrated rate model's answers: draws from the posterior of its rates.

The rate model (:mod:`pfsm.ratemodel`) estimates every move between joint floor-and-collision
states from ``events`` counted over ``exposure_s`` seconds.  Under the Poisson likelihood with
Jeffreys' prior the rate's posterior is ``Gamma(events + 1/2, exposure)``; a draw multiplies the
file's rate (which may be shrunk towards a prior) by ``G / (events + 1/2)`` with
``G ~ Gamma(events + 1/2, 1)``, so each rate keeps its file value as its centre and the spread
its counts support.  Every draw is a whole parameter file; the FSM's cost and properties are
computed exactly on each (its continuous part read through the same response surfaces), and the
answer is their range and quantiles.  The range is **sampled**, not sound: it covers the rates'
uncertainty, not the surfaces' fit nor the model's form, and more draws widen it slowly.
:func:`robust_rank_draws` ranks every discrete FSM by the highest cost over such draws
(``rank --robust`` on the rate model).
"""

from __future__ import annotations

__all__ = ["RATE_DRAWS_METHOD", "RateDrawResult", "drawn_params", "rate_draw_analysis",
           "robust_rank_draws"]

import copy
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pfsm import paramfile as pf
from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.grammar import Fsm
from pfsm.params import params_from_dict
from pfsm.requirements import evaluate_requirements, parse_requirement
from pfsm.scenario import Scenario

RATE_DRAWS_METHOD = ("sampled: posterior draws of the rate model's rates, Gamma(events + 1/2, "
                     "exposure) relative to the file's rate; surfaces at their fit; no sound "
                     "bounds")


@dataclass(frozen=True)
class RateDrawResult:
    """The cost and the properties of one FSM over draws of the rate model's rates.

    Attributes
    ----------
    names : the cost, then each property's text.
    nominal : the values at the file's rates.
    draws : ndarray, shape (samples, len(names)).
    thresholds : per name, the requirement it is checked against (None for queries).
    seed, wall_seconds : the draws' seed, and the time they took.
    """

    names: tuple[str, ...]
    nominal: np.ndarray
    draws: np.ndarray
    requirements: tuple[Any, ...]
    seed: int
    wall_seconds: float

    def _summary(self, j: int) -> dict[str, Any]:
        v = self.draws[:, j]
        n = int(v.size)
        samples = {"n": n}
        if n:
            samples.update(mean=float(v.mean()), p2_5=float(np.percentile(v, 2.5)),
                           p50=float(np.percentile(v, 50)), p97_5=float(np.percentile(v, 97.5)))
        values = np.concatenate([[self.nominal[j]], v])
        req = self.requirements[j]
        verdict = None
        if req is not None and not req.is_query:
            ok = [req.satisfied_by(float(x)) for x in values]
            verdict = "holds" if all(ok) else "fails" if not any(ok) else "depends"
        return {"name": self.names[j], "nominal": float(self.nominal[j]), "sound": None,
                "attained": [float(values.min()), float(values.max())], "exact": False,
                "samples": samples, "verdict": verdict}

    def to_dict(self) -> dict[str, Any]:
        return {"cost": self._summary(0),
                "properties": [self._summary(j) for j in range(1, len(self.names))],
                "samples": int(self.draws.shape[0]), "seed": self.seed,
                "method": RATE_DRAWS_METHOD, "wall_seconds": self.wall_seconds}

    def text(self) -> str:
        out = [f"over the rate model's calibration uncertainty ({self.draws.shape[0]} posterior "
               f"draws of its rates; sampled, not sound; {self.wall_seconds:.2f} s):"]
        for j in range(len(self.names)):
            s = self._summary(j)
            q = s["samples"]
            spread = (f", draws {q['p2_5']:.6g} .. {q['p97_5']:.6g} (2.5-97.5 %)" if q["n"]
                      else "")
            verdict = f" -> {s['verdict']} in every draw" if s["verdict"] in ("holds", "fails") \
                else (" -> depends on the draw" if s["verdict"] == "depends" else "")
            out.append(f"  {s['name']}: nominal {s['nominal']:.6g}, range of the draws "
                       f"[{s['attained'][0]:.6g}, {s['attained'][1]:.6g}]{spread}{verdict}")
        return "\n".join(out)


def _drawn(data: Mapping[str, Any], rng: np.random.Generator) -> dict[str, Any]:
    """A copy of the parameter file's object with every rate of its rate model drawn."""
    out = dict(data)
    block = copy.deepcopy(data[pf.RATE_MODEL])
    for moves in (block.get("moves") or {}).values():
        for m in moves:
            rate = m.get("rate_per_s")
            if not rate:
                continue
            shape = float(m.get("events") or 0) + 0.5
            m["rate_per_s"] = float(rate) * float(rng.gamma(shape)) / shape
    out[pf.RATE_MODEL] = block
    return out


def drawn_params(data: Mapping[str, Any], samples: int, *, scenario: Scenario, seed: int = 0,
                 source: str = "parameter file") -> Iterator[Any]:
    """``samples`` parameter sets of the file, each with its rate model's rates drawn (module
    docstring), in the order the seeded generator gives them; a file without a rate model is
    refused at once, not at the first draw."""
    from pfsm.seeding import make_generator

    if not isinstance(data, Mapping) or data.get(pf.RATE_MODEL) is None:
        raise InvalidParams(f"{source}: has no calibrated rate model to draw from")
    rng, _ = make_generator(int(seed))
    return (params_from_dict(_drawn(data, rng), scenario=scenario, source=source, model="rates")
            for _ in range(int(samples)))


def rate_draw_analysis(data: Mapping[str, Any], fsm: Fsm, properties: Sequence[str] = (), *,
                       scenario: Scenario, surfaces: Any = None, horizon_steps: int | None = None,
                       samples: int = 200, seed: int = 0, source: str = "parameter file",
                       extrapolate: bool = False) -> RateDrawResult:
    """The cost of eq. 1 and each property of ``fsm`` at the file's rates and over ``samples``
    posterior draws of them (module docstring).

    Raises
    ------
    InvalidParams
        The file has no rate model.
    """
    from pfsm.surfaces import specialise

    draws_of = drawn_params(data, samples, scenario=scenario, seed=seed, source=source)
    t0 = time.perf_counter()
    base = params_from_dict(data, scenario=scenario, source=source, model="rates")
    T = base.horizon_steps if horizon_steps is None else int(horizon_steps)
    reqs = [parse_requirement(f'R{{"cost"}}=? [ C<={T + 1} ]')]
    reqs += [parse_requirement(p) for p in properties]
    scale = np.array([1.0 / T] + [1.0] * len(properties))

    def values(params) -> np.ndarray:
        p = specialise(params, surfaces, fsm, extrapolate=extrapolate).params
        res = evaluate_requirements(reqs, build_chain(fsm, p))
        return np.array([r.value for r in res]) * scale

    nominal = values(base)
    draws = [values(p) for p in draws_of]
    arr = np.array(draws) if draws else np.zeros((0, len(reqs)))
    names = ("cost", *[r.text for r in reqs[1:]])
    return RateDrawResult(names, nominal, arr, (None, *reqs[1:]), int(seed),
                          time.perf_counter() - t0)


def robust_rank_draws(rank: Any, data: Mapping[str, Any], *, scenario: Scenario, k: int = 10,
                      samples: int = 20, seed: int = 0, source: str = "parameter file") -> Any:
    """The ``k`` distinct chains of ``rank`` (:func:`pfsm.rank.rank_all` on the file's rate
    model) with the smallest **sampled** worst-case cost: the highest of the nominal cost and
    the costs under ``samples`` posterior draws of the rates, each draw a whole ranking.  A
    :class:`pfsm.uncertainty.RobustRanking` whose ``worst`` is that sampled maximum, not a
    sound bound.

    Raises
    ------
    InvalidParams
        The file has no rate model.
    """
    from pfsm.constrained import representatives
    from pfsm.rank import rank_all
    from pfsm.uncertainty import RobustRanking

    draws_of = drawn_params(data, samples, scenario=scenario, seed=seed, source=source)
    t0 = time.perf_counter()
    worst = np.array(rank.chain_costs, dtype=float)
    for params in draws_of:
        drawn = rank_all(params, shape=rank.shape, horizon_steps=rank.horizon_steps)
        # per vector (the enumeration order is the same): rounding in a drawn kernel may merge
        # or split a few chains, so a nominal chain takes the highest of its vectors' costs
        np.maximum.at(worst, rank.chain_of, drawn.costs)
    return RobustRanking(rank, worst, np.ones(rank.n_distinct, dtype=bool),
                         representatives(rank), rank.n_distinct, max(1, int(k)),
                         time.perf_counter() - t0)
