"""A synthetic campaign directory in exactly the format of docs/results-format.md.

TEST DATA ONLY: every number below comes from a seeded random generator; nothing here is a result
of the toolkit.  The helper returns what it wrote, so tests can compute the answers they expect
(medians, savings) independently of the report code.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from pfsm.arena import Disc, default_arena
from pfsm.grammar import MANUAL_VECTOR, decode
from pfsm.scenario import DEFAULT_SCENARIO

STAGES = {
    "A1": [("full", "submicro")],
    "A2": [("discrete", "submicro"), ("continuous", "submicro")],
    "A3": [("discrete", "micro-mc"), ("continuous", "submicro")],
    "A3x": [("discrete", "micro-exact"), ("continuous", "submicro")],
}
# Ranges of wall seconds per stage, so that the fixture's approaches differ as the paper's do.
WALL_RANGE = {"A1": [(900, 1300)], "A2": [(350, 450), (350, 450)], "A3": [(40, 60), (200, 300)],
              "A3x": [(5, 10), (200, 300)]}
MEAN_COST = {"A1": 0.62, "A2": 0.58, "A3": 0.57, "A3x": 0.56, "manual": 0.57}
TIME_RATIO = 0.01  # one microscopic evaluation over one submicroscopic one (test value)


def _write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2) + "\n")


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [",".join(header)] + [",".join(_cell(v) for v in r) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def _cell(v) -> str:
    s = str(v)
    return f'"{s}"' if ("," in s or " " in s) else s


def _vector_text(v) -> str:
    return "[" + " ".join(f"{x:g}" for x in v) + "]"


def _random_vector(rng: np.random.Generator) -> np.ndarray:
    b = rng.integers(1, 4, 2)
    d = rng.integers(0, 2, 2)
    c = rng.integers(0, 7, 4)
    cont = np.round(rng.uniform(0, 1, 8), 2)
    return np.concatenate([b, d, c, cont]).astype(float)


def write_campaign(root: Path, *, seed: int = 20261213, approaches=("A1", "A2", "A3", "A3x"),
                   repetitions: int = 3, episodes: int = 6, fixed_episodes: int = 10,
                   finished: bool = True, unfinished: tuple[str, int] | None = None,
                   skip: tuple[str, ...] = (), calibration: bool = True) -> dict:
    """Write a synthetic campaign under ``root``; return the numbers that were written.

    ``unfinished=(approach, k)`` leaves that run without result.json (an interrupted run);
    ``skip`` names top-level files not to write (e.g. ``("fixed_layout.csv",)``).
    """
    rng = np.random.default_rng(seed)
    root.mkdir(parents=True, exist_ok=True)
    seeds = {a: [int(s) for s in rng.integers(0, 2**31, repetitions)] for a in approaches}
    written: dict = {"wall_seconds": {}, "submicro": {}, "vectors": {}}
    versions = {"pfsm": "0.1.0", "numpy": np.__version__}
    scenario = {"arena_width_m": 2.0, "arena_height_m": 2.0}
    for a in approaches:
        for k in range(repetitions):
            run = root / "runs" / a / f"rep{k}"
            stages, rows, ev_rows = [], [], []
            evals = {}
            cum_eval = cum_micro = cum_sub = 0
            cum_wall = 0.0
            best = MEAN_COST[a] + 0.25
            vec = _random_vector(rng)
            it = 0
            for (name, level), (lo, hi) in zip(STAGES[a], WALL_RANGE[a]):
                wall = float(np.round(rng.uniform(lo, hi), 1))
                n_it = int(rng.integers(4, 8))
                per_it = int(rng.integers(20, 40)) * (20 if level.startswith("micro") else 1)
                for i in range(n_it):
                    it += 1
                    cum_eval += per_it
                    if level == "submicro":
                        cum_sub += per_it
                    else:
                        cum_micro += per_it
                    cum_wall += wall / n_it
                    best = best - abs(rng.normal(0.03, 0.01))
                    rows.append([name, level, i + 1, cum_eval, cum_sub + cum_micro * TIME_RATIO,
                                 round(best, 5), _vector_text(vec), round(cum_wall, 3)])
                    ev_rows.append([a, name, level, i + 1, 0, _vector_text(vec),
                                    int(rng.integers(0, 2**31)), round(best + 0.05, 5),
                                    round(wall / n_it / per_it, 5), round(cum_wall, 3)])
                evals[level] = evals.get(level, 0) + n_it * per_it
                stages.append({"name": name, "level": level, "evaluations": n_it * per_it,
                               "wall_seconds": wall})
            config = {"approach": a, "preset": "test-fixture", "seed": seeds[a][k],
                      "budgets": {lv: n for lv, n in evals.items()}, "particles": {"stage1": 8},
                      "scenario": scenario, "params_file": None,
                      "params_sources": {"BB GF-BF": "geometry", "BB OS-NO": "paper",
                                         "LF GF-WF": "calibrated:fixture.csv"},
                      "command": ["pfsm", "synth", "--approach", a], "versions": versions,
                      "started": "2026-12-13T10:00:00Z"}
            _write_json(run / "config.json", config)
            _write_csv(run / "history.csv", ["stage", "level", "iteration", "evaluations",
                                             "evaluations_submicro_equiv", "best_cost",
                                             "best_vector", "wall_seconds"], rows)
            _write_csv(run / "evaluations.csv", ["approach", "stage", "level", "iteration",
                                                 "candidate", "seed", "cost", "wall_seconds",
                                                 "t_seconds"], ev_rows)
            total_wall = float(sum(s["wall_seconds"] for s in stages))
            if (a, k) != unfinished:
                _write_json(run / "result.json", {
                    "vector": vec.tolist(), "cost": round(best, 5), "evaluations": evals,
                    "wall_seconds": total_wall, "seed": seeds[a][k], "stages": stages,
                    "time_ratio": TIME_RATIO})
                _write_json(run / "final_fsm.json", decode(vec).to_dict())
                written["wall_seconds"][(a, k)] = total_wall
                written["submicro"][(a, k)] = evals.get("submicro", 0)
            written["vectors"][(a, k)] = vec
    reeval = []
    for a in [*approaches, "manual"]:
        for k in range(1 if a == "manual" else repetitions):
            if a != "manual" and (a, k) == unfinished:
                continue
            for variant in ("discrete", "full"):
                shift = 0.04 if variant == "discrete" and a != "manual" else 0.0
                for e in range(episodes):
                    cost = float(np.clip(rng.normal(MEAN_COST[a] + shift, 0.05), 0, 1))
                    reeval.append([a, k, variant, e, int(rng.integers(0, 2**31)), round(cost, 5)])
    written["reeval"] = reeval
    if "reeval.csv" not in skip:
        _write_csv(root / "reeval.csv", ["approach", "repetition", "variant", "episode", "seed",
                                         "cost"], reeval)
    fixed = []
    for a in [*approaches, "manual"]:
        for e in range(fixed_episodes):
            fixed.append([a, e, 1000 + e, round(float(np.clip(rng.normal(MEAN_COST[a], 0.03), 0, 1)),
                                                5)])
    if "fixed_layout.csv" not in skip:
        _write_csv(root / "fixed_layout.csv", ["approach", "episode", "seed", "cost"], fixed)
    best = {}
    for a in approaches:
        k = 0 if (a, 0) != unfinished else 1
        best[a] = {"vector": written["vectors"][(a, k)].tolist(), "repetition": k,
                   "reeval_mean": MEAN_COST[a],
                   "verification": {"completion_probability": round(float(rng.uniform(0.8, 1)), 4),
                                    "expected_cost_micro": round(float(rng.uniform(0.5, 0.7)), 4),
                                    "findings": [{"kind": "self-loop", "severity": "warning",
                                                  "message": "test finding: transition 1 loops"}]}}
    best["manual"] = {"vector": MANUAL_VECTOR.tolist(), "repetition": 0, "reeval_mean": 0.57,
                      "verification": {"completion_probability": 0.97, "expected_cost_micro": 0.55,
                                       "findings": []}}
    if "best.json" not in skip:
        _write_json(root / "best.json", best)
    arena = default_arena(obstacles=[Disc(0.5, 0.5, 0.106), Disc(1.0, 1.2, 0.106),
                                     Disc(1.6, 0.9, 0.106), Disc(0.3, 1.8, 0.106),
                                     Disc(1.2, 1.7, 0.106)], scenario=DEFAULT_SCENARIO).to_dict()
    arena["start"] = {"x": 0.3, "y": 0.3, "theta": 0.5}
    if "fixed_layout_arena.json" not in skip:
        _write_json(root / "fixed_layout_arena.json", arena)
        for a in [*approaches, "manual"]:
            n = 300
            t = np.arange(n) * 0.1
            xy = np.array([0.3, 0.3]) + np.cumsum(rng.normal(0.005, 0.01, (n, 2)), axis=0)
            xy = np.clip(xy, 0.08, 1.92)
            beh = np.where(np.arange(n) < n // 2, "BB", "LF")
            _write_csv(root / "trajectories" / f"{a}.csv",
                       ["t", "x", "y", "theta", "behavior", "fsm_state"],
                       [[round(t[i], 2), round(xy[i, 0], 4), round(xy[i, 1], 4), 0.0, beh[i],
                         int(i >= n // 2)] for i in range(n)])
    if calibration:
        # A parameter file as docs/calibration.md ("The parameter file") describes; test values.
        _write_json(root / "calibration.json", {
            "speeds": {"BB": 0.085, "LF": 0.19},
            "delays": {"T_OS_NO_BB": 4.1, "T_OC_NO_LF": 1.2, "T_WF_GF_BB": 5.0,
                       "T_BF_GF_BB": 7.2, "E_dist_LF": 1.3},
            "probabilities": {"BB": {"GF-BF": 0.0021}}, "dt_s": 0.1,
            "logs": ["fixture-log.csv"]})
        _write_csv(root / "calibration_validation.csv",
                   ["fsm", "micro_cost", "submicro_mean", "submicro_low", "submicro_high",
                    "micro_cost_table_v"],
                   [[f"[1 2 1 0 4 6 3 {i % 7}]", round(0.4 + 0.05 * i, 3),
                     round(0.42 + 0.05 * i, 3), round(0.38 + 0.05 * i, 3), round(0.46 + 0.05 * i, 3),
                     round(0.45 + 0.04 * i, 3)]
                    for i in range(6)])
        _write_json(root / "calibration_validation.json", {
            "settings": {"panel": 2, "episodes": 6, "seed": 1, "params_digest": "sha256:test",
                         "horizon_s": 120.0},
            "spearman": 0.943, "mae": 0.021, "table_v": {"spearman": 0.886, "mae": 0.034},
            "mae_noise_floor": 0.012, "fsms": 6, "episodes": 6, "params": "fixture"})
        written["fidelity"] = _write_fidelity(root, [*approaches, "manual"], rng, episodes)
    campaign = {"preset": "test-fixture", "repetitions": repetitions, "approaches": list(approaches),
                "seed": seed, "seeds": seeds, "reeval_episodes": episodes,
                "fixed_layout_episodes": fixed_episodes,
                "command": ["tests/reports/conftest.py", "synthetic test campaign"],
                "versions": versions, "started": "2026-12-13T10:00:00Z", "scenario": scenario,
                "params_file": "/data/fixture-calibration.json" if calibration else None}
    if finished:
        campaign["finished"] = "2026-12-13T11:00:00Z"
    _write_json(root / "campaign.json", campaign)
    return written


def _write_fidelity(root: Path, labels, rng: np.random.Generator, episodes: int) -> dict:
    """fidelity.json as the main job writes it (test values): curves rising over 120 s."""
    t = np.linspace(0.0, 120.0, 25)
    fsms = []
    for label in labels:
        micro = float(np.round(rng.uniform(0.45, 0.65), 4))
        sim = float(np.round(micro + rng.normal(0.0, 0.04), 4))

        def side(rate: float, cost: float) -> dict:
            return {"black_seen": (1 - np.exp(-t / rate)).round(4).tolist(),
                    "done": (0.9 * (1 - np.exp(-t / (2 * rate)))).round(4).tolist(),
                    "cumulative_cost": (cost * t / t[-1]).round(4).tolist()}

        fsms.append({"label": label, "vector": MANUAL_VECTOR.tolist(), "seed": 1,
                     "episodes": episodes, "micro_cost": micro, "micro_cost_table_v": micro + 0.03,
                     "sim_mean": sim, "sim_interval": [sim - 0.05, sim + 0.05], "sim_std": 0.06,
                     "gap": micro - sim, "within_interval": abs(micro - sim) <= 0.05,
                     "decomposition": {"occupancy": micro - sim, "step_cost": 0.0},
                     "top": [f"test term of {label}: +0.010"], "times_s": t.tolist(),
                     "micro": side(20.0, micro), "sim": {**side(25.0, sim), "costs": [sim]}})
    data = {"params": "fixture", "model": "paper", "params_file": "/data/fixture-calibration.json",
            "calibration": None, "horizon_s": 120.0, "episodes": episodes,
            "mean_absolute_gap": float(np.mean([abs(e["gap"]) for e in fsms])), "fsms": fsms}
    _write_json(root / "fidelity.json", data)
    return data


@pytest.fixture
def campaign_dir(tmp_path: Path) -> tuple[Path, dict]:
    """A finished synthetic campaign: A1, A2, A3, A3x with three repetitions each."""
    root = tmp_path / "campaign"
    return root, write_campaign(root)


@pytest.fixture(scope="session")
def written_report(tmp_path_factory) -> tuple[Path, dict, Path, str]:
    """(campaign dir, what was written, report path, report text) of the finished fixture."""
    from reports.html import write_report

    base = tmp_path_factory.mktemp("report")
    root = base / "campaign"
    written = write_campaign(root)
    out = base / "out" / "report.html"
    write_report(root, out)
    return root, written, out, out.read_text(encoding="utf-8")
