"""A4 against A3x and A3 at an equal pymunk budget, over several seeds (A4's targets).

Each approach runs with the ``quick`` preset on the same parameter file (with response
surfaces), its pymunk stages cut to ``BUDGET`` evaluations in all (A4's quick preset screens with
all 100; A3x gets ``screen=40, continuous=60``; A3 ``continuous=100``), and each final FSM is
re-evaluated over ``REEVAL`` fresh pymunk episodes, the same episodes for every approach and
seed.  Prints, per approach, every seed's re-evaluated mean, the median, the pymunk evaluations
and the wall time of the run::

    python bench/bench_a4.py --params P.json --seeds 0 1 2 3 4

With ``--screened N`` every A4 run's screened designs are re-evaluated over ``N`` episodes too
(the same seed), and the model's error at them is printed per first handover (the conditions
on which a design leaves its initial behaviour), with the best screened design of each run
beside the screen's pick.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from pfsm.scenario import DEFAULT_SCENARIO

BUDGET, REEVAL, REEVAL_SEED = 100, 40, 777
#: A4's targets (quick preset).
TARGET_MEAN, TARGET_SUBMICRO, TARGET_WALL_S = 0.12, 100, 120.0
BUDGETS = {"A4": None, "A3x": {"screen": 40, "continuous": 60}, "A3": {"continuous": 100}}


def first_handover(vector) -> str:
    """The conditions on which a design leaves its initial slot for another, in words."""
    from pfsm.grammar import CONDITIONS, decode

    fsm = decode(vector)
    out = []
    for t in fsm.transitions_from(fsm.initial_state):
        if t.destination != t.source:
            ids = {g.id for g in t.conditions} - {0} or {0}  # "always true" adds nothing
            out.append(" and ".join(sorted(CONDITIONS[i].description for i in ids)))
    return "; ".join(out) or "(never)"


def _reevaluate(vector, workers: int, episodes: int) -> tuple[float, float, list[float]]:
    """Mean, standard error and costs of ``episodes`` fresh episodes (the same for any FSM)."""
    from pfsm.grammar import decode
    from pfsm.sim.simulate import simulate

    sim = simulate(decode(np.asarray(vector, dtype=float)), episodes, REEVAL_SEED,
                   scenario=DEFAULT_SCENARIO, workers=workers)
    costs = np.asarray(sim.costs, dtype=float)
    return float(sim.mean), float(np.std(costs, ddof=1) / np.sqrt(episodes)), costs.tolist()


def run(approach: str, params: Path, seed: int, workers: int, screened: int = 0) -> dict:
    from synth import run_approach

    with tempfile.TemporaryDirectory(prefix="bench-a4-") as tmp:
        out = Path(tmp) / "run" if screened and approach == "A4" else None
        t0 = time.perf_counter()
        res = run_approach(approach, preset="quick", seed=seed, params_file=str(params),
                           budget=BUDGETS[approach], workers=workers, progress=False, out=out)
        wall = time.perf_counter() - t0
        done = (json.loads((out / "checkpoint.json").read_text())["state"]["done"]
                if out is not None else [])
    mean, se, _ = _reevaluate(res.vector, workers, REEVAL)
    row = {"approach": approach, "seed": seed, "vector": res.vector.tolist(),
           "optimiser_cost": res.cost, "reeval_mean": mean, "reeval_se": se,
           "evaluations": res.evaluations, "wall_seconds": wall,
           "stages": [dict(s) for s in res.stages]}
    full = [d for d in done if d["name"] == "full"]
    screen = [d for d in done if d["name"] == "screen"]
    if screen:  # what the screen saw: its means and episode counts per candidate
        row["screen"] = {k: screen[0][k] for k in ("candidates", "means", "samples")}
    if full:
        row["screened"] = [
            {"vector": v, "micro": c, "handover": first_handover(v),
             **dict(zip(("pymunk", "pymunk_se", "pymunk_costs"),
                        _reevaluate(v, workers, screened)))}
            for v, c in zip(full[0]["top_full"], full[0]["top_costs"])]
    return row


def report_screened(rows: list[dict]) -> None:
    """The model's error at the screened designs, per first handover, and each run's best."""
    rows = [r for r in rows if r.get("screened")]
    if not rows:
        return
    fam = defaultdict(list)
    for r in rows:
        for d in r["screened"]:
            fam[d["handover"]].append(d["pymunk"] - d["micro"])
    print("\n[bench_a4] screened designs: pymunk minus chain, per first handover")
    for k, v in sorted(fam.items(), key=lambda kv: -len(kv[1])):
        sd = f", sd {np.std(v, ddof=1):.3f}" if len(v) > 1 else ""
        print(f"    {len(v):3d} designs  {np.mean(v):+.3f}{sd}  leave on: {k}")
    best = [min(d["pymunk"] for d in r["screened"]) for r in rows]
    print(f"    best screened design per run: median {statistics.median(best):.3f} "
          f"(the screen's picks: {statistics.median(r['reeval_mean'] for r in rows):.3f})")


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
    ap.add_argument("--screened", type=int, default=0, metavar="N",
                    help="also re-evaluate every A4 run's screened designs over N episodes")
    a = ap.parse_args(argv)
    rows = []
    for approach in a.approaches:
        for s in a.seeds:
            r = run(approach, a.params, s, a.workers, a.screened)
            rows.append(r)
            if a.out is not None:
                with a.out.open("a") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"{approach} seed {s}: {r['reeval_mean']:.3f} ({r['wall_seconds']:.0f} s)",
                  file=sys.stderr, flush=True)
    report(rows)
    report_screened(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
