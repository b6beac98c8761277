"""The default model against pymunk: what a user gets without any flag.

Three measurements, each on FSMs and seeds nothing was tuned on, with the noise a perfect model
would still show at that many episodes beside every figure:

* ``defaults``: held-out FSMs at their behaviours' defaults (random structures whose chains
  differ from the embedded file's calibration controllers), the embedded calibration's exact
  cost against the pymunk mean (:func:`calibrate.validate`);
* ``whole``: whole vectors, half the exact ranking's best structures and half random ones, every
  continuous value uniform over the grammar's ``[0, 1]``: error, rank correlation, refusals;
* ``synth``: runs of A3x and A4 ``quick`` on fresh seeds; each returned design re-evaluated over
  an independent pymunk panel: whether the printed 95 % interval holds that mean, the gap
  between the design's microscopic and pymunk costs, and the design against the manual FSM.

``make bench`` runs a small version; the figures of the issue come from the script::

    python bench/bench_defaults.py defaults --panel 30 --episodes 100 --seed 9101
    python bench/bench_defaults.py whole --panel 24 --episodes 100 --seed 9102
    python bench/bench_defaults.py synth --seeds 9201 9202 ... --episodes 100

Targets are printed, not asserted: a benchmark measures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from pfsm.chain import build_chain
from pfsm.defaults import EMBEDDED_PARAMS
from pfsm.evaluate import expected_cost
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_VECTOR, decode, join
from pfsm.params import load_params
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.seeding import child_seed
from pfsm.sim.simulate import simulate
from pfsm.statcheck import mean_interval
from pfsm.surfaces import load_surfaces, specialise

TARGETS = {"defaults": "MAE <= 0.03, largest <= 0.08, Spearman >= 0.97, |mean signed| <= 0.015",
           "whole": "MAE <= 0.04, Spearman >= 0.93, no refusal",
           "synth": "interval holds the re-evaluation in >= 9 of 10 runs; mean |micro - pymunk| "
                    "<= 0.03; no worse than the manual FSM"}


def _noise(se: np.ndarray) -> float:
    return float(np.mean(np.sqrt(2 / np.pi) * se))


def _model():
    params = load_params(None, scenario=DEFAULT_SCENARIO)
    return params, load_surfaces(EMBEDDED_PARAMS, scenario=DEFAULT_SCENARIO)


def micro_cost(vector, params, surfaces) -> float:
    fsm = decode(np.asarray(vector, dtype=float))
    return expected_cost(build_chain(fsm, specialise(params, surfaces, fsm).params)).expected_cost


def measure_defaults(panel: int, episodes: int, seed: int, workers: int) -> dict:
    from calibrate.cli import _held_out
    from calibrate.validate import validate

    held = _held_out(str(EMBEDDED_PARAMS), [])
    r = validate(str(EMBEDDED_PARAMS), panel=panel, episodes=episodes, seed=seed,
                 workers=workers, scenario=DEFAULT_SCENARIO, held_out=held)
    return {"fsms": len(r.entries), "episodes": episodes, "seed": seed, "mae": r.mae,
            "max_error": r.max_error, "spearman": r.spearman, "bias": r.bias,
            "mae_noise_floor": r.mae_noise_floor,
            "max_error_noise_floor": r.max_error_noise_floor,
            "spearman_noise_ceiling": r.spearman_noise_ceiling,
            "prior": {"mae": r.mae_prior, "spearman": r.spearman_prior},
            "rows": [{"name": e.name, "vector": [float(x) for x in e.vector],
                      "micro": e.micro_cost, "pymunk": e.sim_mean} for e in r.entries]}


def whole_panel(n: int, seed: int, params) -> list[np.ndarray]:
    """``n`` whole vectors: half the ranking's best structures, half uniform; every continuous
    value uniform over ``[0, 1]``."""
    from pfsm.rank import rank_all

    rng = np.random.default_rng(child_seed(seed, 61))
    discs = [np.asarray(t["vector"][:8], float) for t in rank_all(params).top(n // 2)]
    while len(discs) < n:
        discs.append(np.r_[rng.integers(1, 4, 2), rng.integers(0, 2, 2),
                           rng.integers(0, 7, 4)].astype(float))
    return [join(d, rng.uniform(0.0, 1.0, DEFAULT_SHAPE.n_continuous)) for d in discs]


def measure_whole(panel: int, episodes: int, seed: int, workers: int) -> dict:
    params, surfaces = _model()
    micro, sim, se, refused = [], [], [], []
    for i, v in enumerate(whole_panel(panel, seed, params)):
        try:
            micro.append(micro_cost(v, params, surfaces))
        except Exception as exc:  # a refusal is what this measures
            refused.append(f"{v.tolist()}: {exc}")
            continue
        c = np.asarray(simulate(decode(v), episodes, child_seed(seed, 62, i), workers=workers,
                                scenario=DEFAULT_SCENARIO).costs)
        sim.append(float(c.mean()))
        se.append(float(c.std(ddof=1) / math.sqrt(c.size)))
    m, s = np.array(micro), np.array(sim)
    return {"fsms": len(s), "episodes": episodes, "seed": seed, "refused": refused,
            "mae": float(np.abs(m - s).mean()), "max_error": float(np.abs(m - s).max()),
            "spearman": float(stats.spearmanr(m, s).statistic), "bias": float((m - s).mean()),
            "mae_noise_floor": _noise(np.array(se)),
            "rows": [[float(a), float(b)] for a, b in zip(m, s)]}


def measure_synth(seeds: list[int], approaches: list[str], episodes: int, workers: int) -> dict:
    from synth import run_approach

    params, surfaces = _model()
    manual = np.asarray(simulate(decode(MANUAL_VECTOR), episodes, child_seed(seeds[0], 71),
                                 workers=workers, scenario=DEFAULT_SCENARIO).costs)
    out = {"episodes": episodes, "manual": {"mean": float(manual.mean()),
                                            "interval": list(mean_interval(manual))}, "runs": []}
    for a in approaches:
        for s in seeds:
            t0 = time.perf_counter()
            res = run_approach(a, preset="quick", seed=s, workers=workers, progress=False)
            wall = time.perf_counter() - t0
            c = np.asarray(simulate(decode(res.vector), episodes, child_seed(s, 72),
                                    workers=workers, scenario=DEFAULT_SCENARIO).costs)
            lo, hi = res.cost_interval
            row = {"approach": a, "seed": s, "vector": [float(x) for x in res.vector],
                   "cost": res.cost, "cost_interval": [lo, hi], "search_cost": res.search_cost,
                   "micro": micro_cost(res.vector, params, surfaces),
                   "reeval": float(c.mean()), "reeval_interval": list(mean_interval(c)),
                   "covered": bool(lo <= c.mean() <= hi), "wall_seconds": wall}
            out["runs"].append(row)
            print(f"  {a} seed {s}: cost {res.cost:.3f} [{lo:.3f}, {hi:.3f}], search "
                  f"{res.search_cost:.3f}, micro {row['micro']:.3f}, re-evaluated "
                  f"{row['reeval']:.3f} ({'in' if row['covered'] else 'OUT'}), {wall:.0f} s",
                  file=sys.stderr)
    for a in approaches:
        rows = [r for r in out["runs"] if r["approach"] == a]
        out[a] = {"covered": sum(r["covered"] for r in rows), "runs": len(rows),
                  "gap_mae": float(np.mean([abs(r["micro"] - r["reeval"]) for r in rows])),
                  "mean_reeval": float(np.mean([r["reeval"] for r in rows])),
                  "worse_than_manual": sum(r["reeval_interval"][0] > out["manual"]["mean"]
                                           for r in rows)}
    return out


def _print(what: str, res: dict) -> None:
    print(f"{what} (targets: {TARGETS[what]}):")
    if what in ("defaults", "whole"):
        print(f"  {res['fsms']} FSMs x {res['episodes']} episodes, seed {res['seed']}: MAE "
              f"{res['mae']:.4f} (noise floor {res['mae_noise_floor']:.4f}), largest "
              f"{res['max_error']:.4f}, Spearman {res['spearman']:.3f}, mean signed "
              f"{res['bias']:+.4f}" + (f", refused {len(res['refused'])}" if what == "whole"
                                       else ""))
    else:
        m = res["manual"]
        print(f"  manual FSM: {m['mean']:.3f} [{m['interval'][0]:.3f}, {m['interval'][1]:.3f}]")
        for a in [k for k in res if k not in ("episodes", "manual", "runs")]:
            r = res[a]
            print(f"  {a}: interval held the re-evaluation in {r['covered']} of {r['runs']}; "
                  f"mean |micro - pymunk| {r['gap_mae']:.4f}; mean re-evaluated cost "
                  f"{r['mean_reeval']:.3f}; worse than manual in {r['worse_than_manual']}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("defaults", "whole", "synth"))
    ap.add_argument("--panel", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=9101)
    ap.add_argument("--seeds", type=int, nargs="*", default=[9201])
    ap.add_argument("--approaches", nargs="*", default=["A3x", "A4"])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--output", help="also write the figures as JSON")
    a = ap.parse_args(argv)
    if a.what == "defaults":
        res = measure_defaults(a.panel, a.episodes, a.seed, a.workers)
    elif a.what == "whole":
        res = measure_whole(a.panel, a.episodes, a.seed, a.workers)
    else:
        res = measure_synth(a.seeds, a.approaches, a.episodes, a.workers)
    _print(a.what, res)
    if a.output:
        Path(a.output).write_text(json.dumps(res, indent=2) + "\n")
    return 0


@pytest.mark.bench
def test_the_default_model_against_pymunk():
    _print("defaults", measure_defaults(8, 30, 9101, 2))
    _print("whole", measure_whole(8, 30, 9102, 2))


if __name__ == "__main__":
    raise SystemExit(main())
