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
    return out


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
                            ("other", "black_handover", False)):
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
    ap.add_argument("--seed", type=int, default=PANEL_SEED, help="panel seed")
    ap.add_argument("--calibration-seed", type=int, default=CALIBRATION_SEED)
    ap.add_argument("--panel", type=int, default=PANEL)
    ap.add_argument("--episodes", type=int, default=EPISODES)
    ap.add_argument("--points", type=int, default=12, help="design points")
    ap.add_argument("--design-episodes", type=int, default=8)
    ap.add_argument("--untied", action="store_true",
                    help="draw every continuous value on its own (what the model approximates)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", type=Path, help="keep the panel's pymunk means here")
    ap.add_argument("--fixed", action="store_true",
                    help="score every vector --cache holds for this seed instead of drawing the "
                         "panel (half of a panel is the model's own best structures, so two "
                         "models draw different panels; a fixed set compares them)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.fixed and (a.cache is None or not a.cache.exists()):
        ap.error("--fixed scores the vectors of an existing --cache file; give one")
    wall = None
    p = a.params
    if p is None:
        p = a.out
        wall = calibrate(p, seed=a.calibration_seed, workers=a.workers, points=a.points,
                         episodes=20, design_episodes=a.design_episodes)
    res = score(p, panel=a.panel, episodes=a.episodes, seed=a.seed, workers=a.workers,
                cache=a.cache, tied=not a.untied, fixed=a.fixed)
    if a.json:
        json.dump(res, sys.stdout, indent=1)
    else:
        _print(res, wall)
    return 0


if __name__ == "__main__":
    sys.exit(main())
