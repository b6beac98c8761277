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
beside the screen's pick.  ``--replay R`` then replays every run's screen ``R`` times on those
recorded episodes (a random half, common to the designs, for the screen; the other half scores
its pick), with the sample means and with the model-aided choice (:mod:`synth.model_prior`),
beside the best design and the model's own first; ``--rows F`` reads the rows of earlier
``--out`` files instead of running.  With ``--held-out H`` the screened designs are also run
over ``H`` episodes of another seed (``REEVAL_SEED + 1``): the replay then draws the screen's
episodes from all the recorded ones, each at most once, as a screen does, and scores the pick
on the held-out ones::

    python bench/bench_a4.py --params P.json --seeds 40 41 --approaches A4 --screened 100 \
        --held-out 100 --replay 40 --out rows.jsonl
    python bench/bench_a4.py --rows rows.jsonl --replay 40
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


def _reevaluate(vector, workers: int, episodes: int,
                seed: int = REEVAL_SEED) -> tuple[float, float, list[float]]:
    """Mean, standard error and costs of ``episodes`` fresh episodes (the same for any FSM)."""
    from pfsm.grammar import decode
    from pfsm.sim.simulate import simulate

    sim = simulate(decode(np.asarray(vector, dtype=float)), episodes, seed,
                   scenario=DEFAULT_SCENARIO, workers=workers)
    costs = np.asarray(sim.costs, dtype=float)
    return float(sim.mean), float(np.std(costs, ddof=1) / np.sqrt(episodes)), costs.tolist()


def run(approach: str, params: Path, seed: int, workers: int, screened: int = 0,
        held_out: int = 0) -> dict:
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
    if full:
        row["screened"] = [
            {"vector": v, "micro": c, "handover": first_handover(v),
             **dict(zip(("pymunk", "pymunk_se", "pymunk_costs"),
                        _reevaluate(v, workers, screened)))}
            for v, c in zip(full[0]["top_full"], full[0]["top_costs"])]
        for d in row["screened"] if held_out else ():
            d["held_out_costs"] = _reevaluate(d["vector"], workers, held_out,
                                              REEVAL_SEED + 1)[2]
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


def _replay_once(costs, model, pool, seed: int, with_model: bool, once: bool = False) -> int:
    """One screen of the recorded designs on episodes drawn from ``pool`` (each at most once
    with ``once``): its pick."""
    from synth.approaches import STD_PRIOR_WEIGHT
    from synth.evaluation import evaluation_seeds
    from synth.screen import Screen

    m = costs.shape[0]
    rng = np.random.default_rng(seed)
    draws = rng.permutation(pool) if once else rng.choice(pool, size=4 * BUDGET)
    index = {int(s): j for j, s in enumerate(evaluation_seeds(seed, 0, 4 * BUDGET))}

    def fun(X, seeds):  # row i of X is design X[i, 0]; sample j of every design is one episode
        return np.array([costs[int(x[0]), draws[index[int(s)]]] for x, s in zip(X, seeds)])

    scr = Screen(np.arange(m, dtype=float)[:, None], fun, BUDGET, seed,
                 std_prior_weight=STD_PRIOR_WEIGHT, model_costs=model if with_model else None)
    while not scr.finished:
        scr.step()
    return scr.best


def report_replay(rows: list[dict], replicates: int) -> None:
    """Every recorded screen replayed: the re-evaluated cost of its pick, per choice rule."""
    rows = [r for r in rows if r.get("screened")]
    if not rows or replicates <= 0:
        return
    picks = defaultdict(list)
    # a screen draws at most BUDGET episodes of one design: the recorded ones must cover them
    held = all("held_out_costs" in d and len(d["pymunk_costs"]) >= BUDGET
               for r in rows for d in r["screened"])
    how = ("all recorded episodes for the screen, each at most once, the held-out ones to score"
           if held else "half for the screen, half to score")
    print(f"\n[bench_a4] screens replayed {replicates} times per run on the recorded episodes "
          f"({how})")
    for r in rows:
        costs = np.array([d["pymunk_costs"] for d in r["screened"]])
        model = np.array([d["micro"] for d in r["screened"]])
        rng = np.random.default_rng(r["seed"])
        mine = defaultdict(list)
        if held:  # every replicate screens on all recorded episodes and scores on the held-out
            pool = np.arange(costs.shape[1])
            truth = np.array([np.mean(d["held_out_costs"]) for d in r["screened"]])
        for b in range(replicates):
            if not held:
                perm = rng.permutation(costs.shape[1])
                half = costs.shape[1] // 2
                pool, score = perm[:half], perm[half:]
                truth = costs[:, score].mean(axis=1)
            for name, with_model in (("sample means", False), ("model-aided", True)):
                mine[name].append(truth[_replay_once(costs, model, pool, 1000 * r["seed"] + b,
                                                     with_model, once=held)])
            mine["best design"].append(truth.min())
            mine["model's first"].append(truth[int(np.argmin(model))])
        print(f"    seed {r['seed']}: " + ", ".join(f"{k} {np.mean(v):.3f}" for k, v in mine.items()))
        for k, v in mine.items():
            picks[k].extend(v)
    for k, v in picks.items():
        v = np.asarray(v)
        print(f"    {k:13s} mean {v.mean():.4f}, above {TARGET_MEAN}: {np.mean(v > TARGET_MEAN):.0%}")


def report(rows: list[dict]) -> None:
    print(f"\n[bench_a4] quick preset, pymunk budget {BUDGET}, re-evaluated over {REEVAL} "
          f"episodes (seed {REEVAL_SEED})")
    for a in BUDGETS:
        mine = [r for r in rows if r.get("approach") == a]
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
    ap.add_argument("--params", type=Path, help="the parameter file (with surfaces) to run on")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--approaches", nargs="+", default=list(BUDGETS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, help="append every row as a JSON line here")
    ap.add_argument("--screened", type=int, default=0, metavar="N",
                    help="also re-evaluate every A4 run's screened designs over N episodes")
    ap.add_argument("--held-out", type=int, default=0, metavar="H",
                    help="with --screened, also run the screened designs over H episodes of "
                         "another seed, for the replay to score on")
    ap.add_argument("--replay", type=int, default=0, metavar="R",
                    help="replay every recorded screen R times (needs --screened or --rows)")
    ap.add_argument("--rows", type=Path, nargs="+", help="rows of earlier --out files to report")
    a = ap.parse_args(argv)
    if not a.rows and a.params is None:
        ap.error("--params is needed unless --rows gives the rows")
    rows = [json.loads(line) for f in a.rows or () for line in f.read_text().splitlines()
            if line]
    for approach in () if a.rows else a.approaches:
        for s in a.seeds:
            r = run(approach, a.params, s, a.workers, a.screened, a.held_out)
            rows.append(r)
            if a.out is not None:
                with a.out.open("a") as fh:
                    fh.write(json.dumps(r) + "\n")
            print(f"{approach} seed {s}: {r['reeval_mean']:.3f} ({r['wall_seconds']:.0f} s)",
                  file=sys.stderr, flush=True)
    report(rows)
    report_screened(rows)
    report_replay(rows, a.replay)
    return 0


if __name__ == "__main__":
    sys.exit(main())
