"""Speed of the microscopic model (``make bench``); every ratio is measured in the same run.

1. One exact evaluation of the Fig. 2 FSM (build the chain, solve 1200 steps) against Storm
   building the same chain in memory and checking ``R{"cost"}=? [ C<=1201 ]``.
2. Batch exact evaluation of the distinct chains of the default space, per chain: this project
   (stacked doubling), Storm (in memory, from the built matrix), and a plain dense forward
   iteration in numpy (1200 vector-matrix products).
3. ``pfsm rank`` of the whole default space as a fresh process (start-up included), and its peak
   resident memory, next to the start-up of a trivial command.
4. Monte-Carlo: 10,000 runs x 1,200 steps of the Fig. 2 FSM, next to the exact evaluation.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.evaluate import expected_cost, expected_costs, storm_cost_property
from pfsm.grammar import MANUAL_FSM, complete, decode
from pfsm.montecarlo import simulate
from pfsm.params import params_from_scenario
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO

PARAMS = params_from_scenario(DEFAULT_SCENARIO)
T = 1200
PROP = storm_cost_property(T)


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _forward(chain) -> float:
    x, total = chain.initial.copy(), 0.0
    for _ in range(T):
        total += x @ chain.reward
        x = x @ chain.P
    return total / T


def _report(title: str, rows: list[tuple[str, str]]) -> None:
    print(f"\n[bench_micro] {title}")
    for k, v in rows:
        print(f"    {k:48s} {v}")


@pytest.mark.bench
def test_fig2_single_exact_vs_storm():
    storm = pytest.importorskip("verify.storm")
    storm.stormpy_module()

    def ours():
        return expected_cost(build_chain(MANUAL_FSM, PARAMS), T).expected_cost

    chain = build_chain(MANUAL_FSM, PARAMS)

    def storms():
        return storm.check(storm.build_from_chain(chain), PROP) / T

    assert abs(ours() - storms()) < 1e-9
    t_ours = _median_time(ours, 500)
    t_build = _median_time(lambda: build_chain(MANUAL_FSM, PARAMS), 500)
    t_storm = _median_time(storms, 200)
    _report("one exact evaluation of the Fig. 2 FSM (median)", [
        ("this project, build + solve 1200 steps", f"{t_ours * 1e3:.3f} ms (target < 0.5 ms)"),
        ("  of which building the chain", f"{t_build * 1e3:.3f} ms"),
        ("Storm in memory, build from matrix + check", f"{t_storm * 1e3:.3f} ms"),
        ("Storm / this project", f"{t_storm / t_ours:.1f}x"),
    ])


@pytest.mark.bench
def test_batch_per_chain_vs_storm_and_dense_iteration():
    storm = pytest.importorskip("verify.storm")
    storm.stormpy_module()
    ranked = rank_all(PARAMS)
    first = np.full(ranked.n_distinct, ranked.n_vectors)
    np.minimum.at(first, ranked.chain_of, np.arange(ranked.n_vectors))
    chains = [build_chain(decode(complete(ranked.vectors[i].astype(float))), PARAMS) for i in first]
    n = len(chains)
    t_batch = _median_time(lambda: expected_costs(chains, T), 5)
    t_rank = _median_time(lambda: rank_all(PARAMS), 3)
    costs = expected_costs(chains, T)
    rng = np.random.default_rng(0)
    sample = rng.choice(n, size=min(100, n), replace=False)
    t0 = time.perf_counter()
    storm_costs = [storm.check(storm.build_from_chain(chains[i]), PROP) / T for i in sample]
    t_storm = (time.perf_counter() - t0) / sample.size
    t0 = time.perf_counter()
    dense = [_forward(chains[i]) for i in sample]
    t_dense = (time.perf_counter() - t0) / sample.size
    assert np.allclose(storm_costs, costs[sample], atol=1e-9)
    assert np.allclose(dense, costs[sample], atol=1e-12)
    per = t_batch / n
    _report(f"batch exact evaluation, {n} distinct chains of the default space (per chain)", [
        ("(a) this project, stacked doubling", f"{per * 1e6:.1f} us"),
        ("    whole `rank_all` (dedup + evaluate) / chain", f"{t_rank / n * 1e6:.1f} us"),
        ("(b) Storm in memory, build + check", f"{t_storm * 1e6:.1f} us"),
        ("(c) dense numpy forward iteration", f"{t_dense * 1e6:.1f} us"),
        ("(b) / (a)", f"{t_storm / per:.1f}x (target >= 5x)"),
        ("(c) / (a)", f"{t_dense / per:.1f}x"),
    ])


_PEAK = ("import resource, subprocess, sys; "
         "r = subprocess.run(sys.argv[1:], capture_output=True); "
         "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, r.returncode)")


@pytest.mark.bench
def test_rank_command_wall_and_memory():
    cmd = [sys.executable, "-m", "pfsm.cli.main"]

    def wall(args):
        t0 = time.perf_counter()
        out = subprocess.run(cmd + args, capture_output=True, text=True, check=True)
        return time.perf_counter() - t0, out.stdout

    walls, payload = [], None
    for _ in range(3):
        w, out = wall(["rank", "--json"])
        walls.append(w)
        payload = json.loads(out)
    startup = statistics.median(wall(["decode", "--manual", "--json"])[0] for _ in range(3))
    peak = subprocess.run([sys.executable, "-c", _PEAK, *cmd, "rank", "--json"],
                          capture_output=True, text=True, check=True).stdout.split()
    rss_mib = int(peak[0]) / 1024
    assert payload["vectors"] == 86_436 and peak[1] == "0"
    _report("`pfsm rank` of the whole default space, fresh process", [
        ("wall time incl. start-up (median of 3)", f"{statistics.median(walls):.3f} s (target < 3 s)"),
        ("  library time reported (wall_seconds)", f"{payload['wall_seconds']:.3f} s"),
        ("start-up of `pfsm decode --manual` (baseline)", f"{startup:.3f} s"),
        ("vectors / distinct chains", f"{payload['vectors']} / {payload['distinct']}"),
        ("peak resident memory", f"{rss_mib:.0f} MiB (target < 1024 MiB)"),
    ])


@pytest.mark.bench
def test_monte_carlo_speed():
    t_mc = _median_time(lambda: simulate(MANUAL_FSM, PARAMS, runs=10_000, horizon_steps=T, rng=1), 3)
    res = simulate(MANUAL_FSM, PARAMS, runs=10_000, horizon_steps=T, rng=1)
    exact_t = _median_time(lambda: expected_cost(build_chain(MANUAL_FSM, PARAMS), T), 200)
    exact = expected_cost(build_chain(MANUAL_FSM, PARAMS), T).expected_cost
    assert abs(res.mean - exact) < 4 * res.std_error
    _report("Monte-Carlo, Fig. 2 FSM, 10,000 runs x 1,200 steps (median of 3)", [
        ("Monte-Carlo", f"{t_mc:.3f} s (target < 0.5 s)"),
        ("  estimate +- std. error", f"{res.mean:.5f} +- {res.std_error:.5f}"),
        ("exact evaluation of the same FSM", f"{exact_t * 1e3:.3f} ms, cost {exact:.5f}"),
        ("Monte-Carlo / exact", f"{t_mc / exact_t:.0f}x"),
    ])


RATES_FILE = Path(__file__).parent / "data" / "calibrated-sim150-seed41.json"


@pytest.mark.bench
def test_rate_model_speed_and_storm_agreement(tmp_path):
    """The calibrated rate model (a file from ``pfsm calibrate --from-sim --episodes 150
    --seed 41``) against Table IV's chain in the same run: one exact cost, ``pfsm rank`` as a
    fresh process, and Storm on DRN and PRISM exports of the best and the manual FSM."""
    from pfsm.export import export_chain
    from pfsm.params import load_params

    storm = pytest.importorskip("verify.storm")
    storm.stormpy_module()
    rates = load_params(RATES_FILE, scenario=DEFAULT_SCENARIO)
    assert rates.model == "rates"
    chain_r, chain_p = build_chain(MANUAL_FSM, rates), build_chain(MANUAL_FSM, PARAMS)
    t_rates = _median_time(lambda: expected_cost(build_chain(MANUAL_FSM, rates), T), 300)
    t_paper = _median_time(lambda: expected_cost(build_chain(MANUAL_FSM, PARAMS), T), 300)

    cmd = [sys.executable, "-m", "pfsm.cli.main", "rank", "--json"]

    def wall(args):
        t0 = time.perf_counter()
        out = subprocess.run(cmd + args, capture_output=True, text=True, check=True)
        return time.perf_counter() - t0, json.loads(out.stdout)

    runs_r = [wall(["--params", str(RATES_FILE)]) for _ in range(3)]
    runs_p = [wall([]) for _ in range(3)]
    w_r = statistics.median(w for w, _ in runs_r)
    w_p = statistics.median(w for w, _ in runs_p)
    ranked = rank_all(rates)
    best = decode(complete(ranked.vectors[int(np.argmin(ranked.costs))].astype(float)))
    worst_gap = 0.0
    for fsm in (MANUAL_FSM, best):
        chain = build_chain(fsm, rates)
        exact = expected_cost(chain, T).expected_cost
        for fmt, suffix in (("drn", "drn"), ("prism", "pm")):
            res = export_chain(chain, tmp_path / f"m.{suffix}", fmt)
            model = (storm.build_from_drn(res.path) if fmt == "drn"
                     else storm.build_from_prism(res.path))
            worst_gap = max(worst_gap, abs(storm.check_initial(model, res.storm_property) / T
                                           - exact))
    assert worst_gap < 1e-9
    _report("the calibrated rate model against Table IV's chain, same run", [
        ("Fig. 2 chain states, rates / Table IV", f"{chain_r.n_states} / {chain_p.n_states}"),
        ("one exact cost, rates (median)", f"{t_rates * 1e3:.3f} ms (target < 1 ms)"),
        ("one exact cost, Table IV (median)", f"{t_paper * 1e3:.3f} ms"),
        ("  rates / Table IV", f"{t_rates / t_paper:.2f}x"),
        ("`pfsm rank --params` fresh process (median of 3)", f"{w_r:.3f} s (target <= 3 s)"),
        ("  library time reported", f"{statistics.median(p['wall_seconds'] for _, p in runs_r):.3f} s"),
        ("`pfsm rank` Table IV, fresh process (median of 3)", f"{w_p:.3f} s"),
        ("  rates / Table IV", f"{w_r / w_p:.2f}x"),
        ("Storm vs exact on DRN + PRISM exports, largest gap", f"{worst_gap:.1e} (target 1e-9)"),
    ])
