"""Fidelity of the microscopic model on FSMs it was not calibrated on (``make bench``).

The parameter file is calibrated from pymunk logs of the standard controllers (Braitenberg,
light following and stop alone, light following then Braitenberg, Fig. 2's FSM), then judged on

* a held-out panel: random discrete structures, completed by behaviour, whose chains differ from
  each other and from every calibration controller's (a structure that never leaves its first
  state is that behaviour alone, so it is not held out);
* the exact rank's ten best distinct chains under the file (minus any that behaves as a
  calibration controller).

Every FSM gets its own pymunk episodes (independent seeds, none shared with the calibration). The
figures are printed for the rate model, for Table IV's structure under the same file
(``--model paper``) and for Table V's prior, beside what a perfect model would still show at
that many episodes.  The targets are printed, not asserted: a benchmark measures.

Environment variables (defaults in brackets): ``PFSM_FIDELITY_PARAMS`` a calibrated file to use
instead of calibrating [calibrate now], ``PFSM_FIDELITY_CAL_EPISODES`` [150],
``PFSM_FIDELITY_PANEL`` [30], ``PFSM_FIDELITY_EPISODES`` [300], ``PFSM_FIDELITY_SEED`` [2026],
``PFSM_FIDELITY_WORKERS`` [2], ``PFSM_FIDELITY_OUT`` a folder to keep the file and the
results in [a temporary one].
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from calibrate.fromsim import CONTROLLERS, calibrate_from_sim
from calibrate.validate import rescore, save_scatter, validate
from pfsm.params import load_params
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO

TARGETS = {"mae": 0.03, "max_error": 0.08, "spearman": 0.97, "bias": 0.015, "rank1": 0.02}


def _env(name: str, default: int) -> int:
    return int(os.environ.get(name, default))


def _row(label: str, r) -> str:
    return (f"    {label:34s} MAE {r.mae:.4f}  largest {r.max_error:.4f}  "
            f"Spearman {r.spearman:.3f}  mean signed {r.bias:+.4f}")


@pytest.mark.bench
def test_fidelity_on_held_out_fsms():
    workers = _env("PFSM_FIDELITY_WORKERS", 2)
    seed = _env("PFSM_FIDELITY_SEED", 2026)
    episodes = _env("PFSM_FIDELITY_EPISODES", 300)
    panel = _env("PFSM_FIDELITY_PANEL", 30)
    out = Path(os.environ.get("PFSM_FIDELITY_OUT") or tempfile.mkdtemp(prefix="fidelity-"))
    out.mkdir(parents=True, exist_ok=True)
    scenario = DEFAULT_SCENARIO
    t0 = time.perf_counter()
    given = os.environ.get("PFSM_FIDELITY_PARAMS")
    if given:
        path = Path(given)
        cal_note = f"given file {path}"
    else:
        cal_episodes = _env("PFSM_FIDELITY_CAL_EPISODES", 150)
        path = out / "P.json"
        calibrate_from_sim(episodes=cal_episodes, seed=41, workers=workers,
                           scenario=scenario).to_json(path)
        cal_note = (f"pfsm calibrate --from-sim --episodes {cal_episodes} --seed 41 "
                    f"({time.perf_counter() - t0:.0f} s)")
    rates = load_params(path, scenario=scenario)
    paper = load_params(path, scenario=scenario, model="paper")
    ranked = rank_all(rates)
    # the ten best distinct chains, each by its first vector in enumeration order
    first = np.full(ranked.n_distinct, ranked.n_vectors)
    np.minimum.at(first, ranked.chain_of, np.arange(ranked.n_vectors))
    best = first[np.argsort(ranked.chain_costs, kind="stable")[:10]]
    top = [(f"rank {i + 1}", ranked.vectors[j].astype(float)) for i, j in enumerate(best)]

    t1 = time.perf_counter()
    result = validate(rates, panel=panel, episodes=episodes, seed=seed, workers=workers,
                      scenario=scenario, vectors=top, held_out=CONTROLLERS.values())
    sim_wall = time.perf_counter() - t1
    by_paper = rescore(result, paper, scenario=scenario)
    randoms = [e for e in result.entries if e.name.startswith("random")]
    ranks = [e for e in result.entries if e.name.startswith("rank")]
    save_scatter(result, out / "fidelity.png")
    (out / "fidelity.json").write_text(json.dumps(
        {"calibration": cal_note, "rates": result.to_dict(),
         "paper": by_paper.to_dict()}, indent=1, allow_nan=True))

    print(f"\n[bench_fidelity] {len(randoms)} held-out random FSMs + {len(ranks)} of the exact "
          f"rank's top ten, {episodes} pymunk episodes each (seed {seed}, {sim_wall:.0f} s)")
    print(f"    calibration: {cal_note}")
    print(_row("rate model (calibrated)", result))
    print(_row("Table IV structure, same file", by_paper))
    print(f"    {'Table V prior':34s} MAE {result.mae_prior:.4f}  largest "
          f"{result.max_error_prior:.4f}  Spearman {result.spearman_prior:.3f}  mean signed "
          f"{result.bias_prior:+.4f}")
    print(f"    {'a perfect model at this noise':34s} MAE {result.mae_noise_floor:.4f}  largest "
          f"{result.max_error_noise_floor:.4f}  Spearman {result.spearman_noise_ceiling:.3f}")
    print(f"    targets: MAE <= {TARGETS['mae']}, largest <= {TARGETS['max_error']}, Spearman >= "
          f"{TARGETS['spearman']}, |mean signed| <= {TARGETS['bias']}")
    worst = sorted(result.entries, key=lambda e: -abs(e.micro_cost - e.sim_mean))[:5]
    print("    largest errors: " + "; ".join(
        f"{e.name} {_discrete(e.vector)} {e.micro_cost - e.sim_mean:+.3f}" for e in worst))
    if ranks:
        sim = np.array([e.sim_mean for e in ranks])
        se = np.array([e.sim_std / np.sqrt(e.episodes) for e in ranks])
        first = ranks[0]
        gap = first.sim_mean - sim.min()
        print(f"    rank's top ten in pymunk: {sim.min():.4f} .. {sim.max():.4f} "
              f"(standard errors {se.min():.4f} .. {se.max():.4f})")
        print(f"    rank 1 {_discrete(first.vector)}: micro {first.micro_cost:.4f}, pymunk "
              f"{first.sim_mean:.4f}; best of the ten {ranks[int(sim.argmin())].name} "
              f"{sim.min():.4f}; gap {gap:.4f} (target <= {TARGETS['rank1']}; a perfect model "
              f"at this noise: median {_perfect_gap(sim, se, seed):.4f})")
    print(f"    results: {out / 'fidelity.json'}, {out / 'fidelity.png'}")
    # the panel's completion is the rank's: the same exact cost for the top ten
    for e in ranks:
        assert e.micro_cost == pytest.approx(ranked.costs[best[int(e.name.split()[1]) - 1]],
                                             abs=1e-9)


def _discrete(vector) -> str:
    return "[" + " ".join(str(int(x)) for x in vector[:8]) + "]"


def _perfect_gap(sim: np.ndarray, se: np.ndarray, seed: int, draws: int = 4000) -> float:
    """Median gap between the truly best of the ten and the best of their noisy means: what a
    model that ranks perfectly would still show.  The truth is the pymunk means shrunk towards
    their average so that their spread is the observed one less the noise's (the means
    themselves spread wider than the truth)."""
    rng = np.random.default_rng([seed, 0x6A9])
    var = sim.var(ddof=1)
    factor = np.sqrt(max(0.0, 1.0 - float(np.mean(se**2)) / var)) if var > 0 else 0.0
    truth = sim.mean() + (sim - sim.mean()) * factor
    noisy = truth + rng.standard_normal((draws, sim.size)) * se
    return float(np.median(noisy[:, int(np.argmin(truth))] - noisy.min(axis=1)))
