"""A4 against A3x and A3 at an equal pymunk budget, over several seeds (A4's targets).

Each approach runs with the ``quick`` preset on the same parameter file (with response
surfaces), its pymunk stages cut to ``BUDGET`` evaluations in all (A4's quick preset screens with
all 100; A3x gets ``screen=40, continuous=60``; A3 ``continuous=100``), and each final FSM is
re-evaluated over ``REEVAL`` fresh pymunk episodes, the same episodes for every approach and
seed.  Prints, per approach, every seed's re-evaluated mean, the median, the pymunk evaluations
and the wall time of the run::

    python bench/bench_a4.py --params P.json --seeds 0 1 2 3 4 --reeval 40
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pfsm.scenario import DEFAULT_SCENARIO

BUDGET, REEVAL, REEVAL_SEED = 100, 40, 777
#: A4's targets (quick preset).
TARGET_MEAN, TARGET_SUBMICRO, TARGET_WALL_S = 0.12, 100, 120.0
BUDGETS = {"A4": None, "A3x": {"screen": 40, "continuous": 60}, "A3": {"continuous": 100}}


def run(approach: str, params: Path, seed: int, workers: int) -> dict:
    from pfsm.grammar import decode
    from pfsm.sim.simulate import simulate
    from synth import run_approach

    t0 = time.perf_counter()
    res = run_approach(approach, preset="quick", seed=seed, params_file=str(params),
                       budget=BUDGETS[approach], workers=workers, progress=False)
    wall = time.perf_counter() - t0
    sim = simulate(decode(res.vector), REEVAL, REEVAL_SEED, scenario=DEFAULT_SCENARIO,
                   workers=workers)
    return {"approach": approach, "seed": seed, "vector": res.vector.tolist(),
            "optimiser_cost": res.cost, "reeval_mean": float(sim.mean),
            "reeval_se": float(np.std(sim.costs, ddof=1) / np.sqrt(REEVAL)),
            "evaluations": res.evaluations, "wall_seconds": wall,
            "stages": [dict(s) for s in res.stages]}


def report(rows: list[dict]) -> None:
    print(f"\n[bench_a4] quick preset, pymunk budget {BUDGET}, re-evaluated over {REEVAL} "
          f"episodes (seed {REEVAL_SEED})")
    for a in BUDGETS:
        mine = [r for r in rows if r["approach"] == a]
        if not mine:
            continue
        for r in mine:
            v = " ".join(f"{x:.3g}" for x in r["vector"])
            print(f"    {a:4s} seed {r['seed']}: {r['reeval_mean']:.3f} +- {r['reeval_se']:.3f}"
                  f"  ({r['evaluations']['submicro']} sM, {r['wall_seconds']:.0f} s)  [{v}]")
        means = [r["reeval_mean"] for r in mine]
        print(f"    {a:4s} median {statistics.median(means):.3f}, mean {np.mean(means):.3f}, "
              f"wall median {statistics.median(r['wall_seconds'] for r in mine):.0f} s")


@pytest.mark.bench
def test_bench_a4(tmp_path) -> None:
    from calibrate.fromsim import calibrate_from_sim

    p = tmp_path / "P.json"
    calibrate_from_sim(episodes=20, seed=0, scenario=DEFAULT_SCENARIO, workers=2).to_json(p)
    rows = [run(a, p, s, 2) for a in BUDGETS for s in (0, 1, 2)]
    report(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, required=True)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--approaches", nargs="+", default=list(BUDGETS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, help="append every row as a JSON line here")
    a = ap.parse_args(argv)
    rows = []
    for approach in a.approaches:
        for s in a.seeds:
            r = run(approach, a.params, s, a.workers)
            rows.append(r)
            if a.out is not None:
                with a.out.open("a") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"{approach} seed {s}: {r['reeval_mean']:.3f} ({r['wall_seconds']:.0f} s)",
                  file=sys.stderr, flush=True)
    report(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
