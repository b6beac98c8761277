"""The response surfaces against pymunk on whole vectors (the continuous part's targets).

Calibrates from pymunk on the calibration controllers (``pfsm calibrate --from-sim``: the
default-parameter model and its surfaces), then scores the model on a panel of FSMs with
random continuous parts (:func:`calibrate.fullpanel.full_panel`, other controllers than the
calibration's), ``EPISODES`` pymunk episodes each: mean absolute error and Spearman rank
correlation, next to the same model without surfaces (every vector read at the defaults).

``make bench`` runs it with the defaults below; as a script it takes options::

    python bench/bench_surfaces.py --params P.json --panel 24 --episodes 100 --seed 5 \\
        --cache panel.json

(``--params`` skips the calibration; ``--cache`` keeps the pymunk means of the panel;
``--fixed`` scores every vector the cache holds instead, to compare two models on one set.)
Several seeds with as many caches score each panel, then all their vectors together, with a
bootstrap interval over the vectors::

    python bench/bench_surfaces.py --params P.json --fixed --seed 5 6 --cache p5.json p6.json
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import pytest

from pfsm.scenario import DEFAULT_SCENARIO

PANEL, EPISODES, PANEL_SEED, CALIBRATION_SEED = 24, 100, 5, 0
#: The model's targets on whole vectors.
TARGET_MAE, TARGET_SPEARMAN = 0.04, 0.93


def calibrate(path: Path, *, seed: int, workers: int, points: int, episodes: int,
              design_episodes: int) -> float:
    """``pfsm calibrate --from-sim`` into ``path``; returns its wall seconds."""
    from calibrate.fromsim import calibrate_from_sim

    t0 = time.perf_counter()
    res = calibrate_from_sim(episodes=episodes, seed=seed, scenario=DEFAULT_SCENARIO,
                             workers=workers, design_points=points,
                             design_episodes=design_episodes)
    res.to_json(path)
    return time.perf_counter() - t0


def cached_vectors(sim_cache: dict, *, episodes: int, seed: int) -> list:
    """Every vector a panel cache holds for ``episodes`` and ``seed``, in the order it was
    simulated: a fixed set, whatever panel the model under test would draw."""
    import numpy as np

    tail = f"|{episodes}|{seed}"
    return [np.array([float(x) for x in k[:-len(tail)].split()])
            for k in sim_cache if k.endswith(tail)]


def score(params_file: Path, *, panel: int, episodes: int, seed: int, workers: int,
          cache: Path | None, tied: bool = True, fixed: bool = False) -> dict:
    from calibrate.fullpanel import full_panel, validate_full
    from pfsm.params import load_params
    from pfsm.surfaces import load_surfaces

    params = load_params(params_file, scenario=DEFAULT_SCENARIO)
    surf = load_surfaces(params_file, scenario=DEFAULT_SCENARIO)
    sim_cache = json.loads(cache.read_text()) if cache is not None and cache.exists() else {}
    vectors = cached_vectors(sim_cache, episodes=episodes, seed=seed) if fixed else \
        full_panel(surf, params, panel, seed=seed, tied=tied)
    res = validate_full(params, surf, vectors, episodes=episodes, seed=seed,
                        scenario=DEFAULT_SCENARIO, workers=workers, sim_cache=sim_cache)
    if cache is not None:
        cache.write_text(json.dumps(sim_cache))
    out = res.to_dict()
    for e in out["entries"]:
        e["flickers"] = flickers(e["vector"], params, surf)
        e["black_handover"] = black_handover(e["vector"])
        e["slow"] = slow(e["vector"])
    return out


#: Below this aggressivity a behaviour is "slow": the surfaces read such settings worst
#: (docs/calibration.md, "Braitenberg at low aggressivity").
SLOW_AGGRESSIVITY = 0.2


def slow(vector) -> bool:
    """Whether one of the FSM's Braitenberg or light-following slots runs at an aggressivity
    below :data:`SLOW_AGGRESSIVITY`."""
    import numpy as np

    from pfsm.grammar import decode

    fsm = decode(np.asarray(vector, dtype=float))
    return any(st.behavior in (1, 2) and float(st.params[0]) < SLOW_AGGRESSIVITY
               for st in fsm.states)


def black_handover(vector) -> bool:
    """Whether the FSM hands over to another behaviour on a black reading alone (black floor or
    black seen, no grey or white condition beside it): the robot's sensors make that reading
    before its centre, which the chain reads (docs/microscopic-model.md, "Where a floor is
    read")."""
    import numpy as np

    from pfsm.grammar import decode

    fsm = decode(np.asarray(vector, dtype=float))
    for t in fsm.transitions:
        ids = {g.id for g in t.conditions}
        if fsm.states[t.destination].behavior != fsm.states[t.source].behavior \
                and ids & {5, 6} and not ids & {1, 2}:
            return True
    return False


def flickers(vector, params, surf) -> bool:
    """Whether two of the FSM's slots hand over to each other on some percept (as the chain
    reads its thresholds): such FSMs alternate every control step there."""
    import numpy as np

    from pfsm.chain import next_state_table
    from pfsm.grammar import decode
    from pfsm.kernels import switches
    from pfsm.surfaces import specialise

    fsm = decode(np.asarray(vector, dtype=float))
    p = specialise(params, surf, fsm, extrapolate=True).params
    nq = next_state_table(fsm, p.space, p.guards)
    B = np.asarray(fsm.behaviors)
    undone = (B[nq] != B[:, None]) & ~switches(nq, B)  # another behaviour, handed straight back
    return bool(undone.any())


def _print(res: dict, wall_cal: float | None) -> None:
    print(f"\n[bench_surfaces] {len(res['entries'])} whole vectors, {res['episodes']} pymunk "
          f"episodes each (panel seed {res['seed']})")
    for e in res["entries"]:
        v = " ".join(f"{x:.3g}" for x in e["vector"])
        note = f"  ({len(e['approximations'])} approx.)" if e["approximations"] else ""
        note += "  flickers" if e.get("flickers") else ""
        note += "  black handover" if e.get("black_handover") else ""
        print(f"    [{v}]  micro {e['micro']:.3f}  defaults {e['micro_defaults']:.3f}  "
              f"pymunk {e['sim_mean']:.3f} +- {e['sim_se']:.3f}{note}")
    for kind, key, keep in (("flickering", "flickers", True), ("steady", "flickers", False),
                            ("black-handover", "black_handover", True),
                            ("other", "black_handover", False),
                            (f"slow (aggressivity < {SLOW_AGGRESSIVITY})", "slow", True),
                            ("not slow", "slow", False)):
        err = [e["micro"] - e["sim_mean"] for e in res["entries"] if e.get(key) == keep]
        if err:
            print(f"    {kind} FSMs: {len(err)}, MAE {sum(map(abs, err)) / len(err):.4f}, "
                  f"mean signed {sum(err) / len(err):+.4f}")
    print(f"    with surfaces:    MAE {res['mae']:.4f} (target <= {TARGET_MAE}), Spearman "
          f"{res['spearman']:.3f} (target >= {TARGET_SPEARMAN})")
    print(f"    at the defaults:  MAE {res['mae_defaults']:.4f}, Spearman "
          f"{res['spearman_defaults']:.3f}")
    print(f"    noise floor (MAE of an exact model against these means): {res['noise_floor']:.4f};"
          f" its Spearman: {res['spearman_noise_ceiling']:.3f}")
    if wall_cal is not None:
        print(f"    calibration (model and surfaces): {wall_cal:.0f} s")


def pooled(results: list[dict], *, replicates: int = 2000, seed: int = 0) -> dict:
    """MAE and Spearman over every vector of several scored panels, each with a 95 % bootstrap
    interval over the vectors, and the mean signed error."""
    import numpy as np
    from scipy.stats import spearmanr

    micro = np.array([e["micro"] for r in results for e in r["entries"]])
    sim = np.array([e["sim_mean"] for r in results for e in r["entries"]])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, micro.size, (replicates, micro.size))
    maes = np.abs(micro[idx] - sim[idx]).mean(axis=1)
    rhos = np.array([spearmanr(micro[i], sim[i])[0] for i in idx])
    return {"vectors": int(micro.size), "mae": float(np.abs(micro - sim).mean()),
            "mae_interval": [float(v) for v in np.percentile(maes, [2.5, 97.5])],
            "spearman": float(spearmanr(micro, sim)[0]),
            "spearman_interval": [float(v) for v in np.nanpercentile(rhos, [2.5, 97.5])],
            "mean_signed": float((micro - sim).mean())}


def _print_pooled(p: dict) -> None:
    lo, hi = p["mae_interval"]
    rlo, rhi = p["spearman_interval"]
    print(f"\n[bench_surfaces] all {p['vectors']} vectors together: MAE {p['mae']:.4f} "
          f"[{lo:.4f}, {hi:.4f}], Spearman {p['spearman']:.3f} [{rlo:.3f}, {rhi:.3f}] (95 % "
          f"bootstrap over the vectors), mean signed {p['mean_signed']:+.4f}")


@pytest.mark.bench
def test_bench_surfaces() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "P.json"
        wall = calibrate(p, seed=CALIBRATION_SEED, workers=2, points=12, episodes=20,
                         design_episodes=8)
        res = score(p, panel=PANEL, episodes=EPISODES, seed=PANEL_SEED, workers=2, cache=None)
    _print(res, wall)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", type=Path, help="a parameter file with surfaces (else calibrate)")
    ap.add_argument("--out", type=Path, default=Path("bench-surfaces.json"),
                    help="where the calibrated parameter file goes (without --params)")
    ap.add_argument("--seed", type=int, nargs="+", default=[PANEL_SEED],
                    help="panel seed(s); several need as many --cache files")
    ap.add_argument("--calibration-seed", type=int, default=CALIBRATION_SEED)
    ap.add_argument("--panel", type=int, default=PANEL)
    ap.add_argument("--episodes", type=int, default=EPISODES)
    ap.add_argument("--points", type=int, default=12, help="design points")
    ap.add_argument("--design-episodes", type=int, default=8)
    ap.add_argument("--untied", action="store_true",
                    help="draw every continuous value on its own (what the model approximates)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", type=Path, nargs="+",
                    help="keep the panel's pymunk means here (one file per seed)")
    ap.add_argument("--fixed", action="store_true",
                    help="score every vector --cache holds for this seed instead of drawing the "
                         "panel (half of a panel is the model's own best structures, so two "
                         "models draw different panels; a fixed set compares them)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    caches = a.cache or [None] * len(a.seed)
    if len(caches) != len(a.seed):
        ap.error(f"{len(a.seed)} seed(s) and {len(caches)} --cache file(s); give one per seed")
    if a.fixed and any(c is None or not c.exists() for c in caches):
        ap.error("--fixed scores the vectors of existing --cache files; give one per seed")
    wall = None
    p = a.params
    if p is None:
        p = a.out
        wall = calibrate(p, seed=a.calibration_seed, workers=a.workers, points=a.points,
                         episodes=20, design_episodes=a.design_episodes)
    results = [score(p, panel=a.panel, episodes=a.episodes, seed=s, workers=a.workers,
                     cache=c, tied=not a.untied, fixed=a.fixed) for s, c in zip(a.seed, caches)]
    together = pooled(results) if len(results) > 1 else None
    if a.json:
        json.dump(results[0] if together is None else {"panels": results, "pooled": together},
                  sys.stdout, indent=1)
        return 0
    for res in results:
        _print(res, wall)
    if together is not None:
        _print_pooled(together)
    return 0


if __name__ == "__main__":
    sys.exit(main())
