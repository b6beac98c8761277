"""The engine that runs a synthesis approach: its stages in order, checkpoints and resumption.

An approach is a sequence of stages (:mod:`synth.presets`); :func:`run_approach` resolves them,
builds each stage's objective on its level (:mod:`synth.objectives`) and runs its optimiser --
PSO-OCBA or MDPSO (:mod:`synth.pso_ocba`), the exhaustive exact ranking
(:func:`pfsm.rank.rank_all`) or the screen (:mod:`synth.screen`) -- handing each stage what the
previous one found. After every iteration the whole state of the run goes to the checkpoint and
the tables of the run directory are rewritten (:mod:`synth.rundir`, names in
:mod:`synth.layout`), so an interrupted run resumes exactly where it stopped.

Every continuous stage starts one particle at the frozen discrete part's defaults by behaviour
(``x0``), so the tuned parameters compete against the defaults. Each stage has its own seed, derived from the
run seed with :class:`numpy.random.SeedSequence`, and evaluation seeds follow
:mod:`synth.evaluation`: a run's result depends on its seed, preset and overrides only, not on
where the evaluations ran, nor on interruptions (:func:`run_approach` with ``resume=True``).
"""

from __future__ import annotations

__all__ = [
    "STD_PRIOR_WEIGHT",
    "FINAL_EPISODES",
    "run_approach",
]

import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pfsm.errors import InvalidCheckpoint, SynthesisError
from pfsm.grammar import DEFAULT_SHAPE, FsmShape, canonical_discrete, decode, default_continuous
from pfsm.horizon import horizon_steps
from pfsm.jsonable import to_jsonable
from pfsm.params import MicroParams, load_params, params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO, Scenario
from pfsm.seeding import child_seed, resolve_seed
from synth import layout
from synth.accounting import EVALUATION_COLUMNS, HISTORY_COLUMNS, AccountedObjective, Ledger
from synth.checkpoint import config_fingerprint, read_checkpoint, write_checkpoint
from synth.executors import open_executor
from synth.objectives import MicroExactObjective, MicroMcObjective, SubmicroObjective, VectorMap
from synth.presets import APPROACHES, StageSpec, resolve_stages, stage_space
from synth.progress import StageProgress
from synth.provenance import package_versions, utc_now
from synth.pso_ocba import PsoOcba, PsoOcbaSettings
from synth.result import ApproachResult
from synth.rundir import RunDir
from synth.screen import Screen

#: OCBA's pooled prior on variances in the PSO-OCBA stages (PsoOcbaSettings.std_prior_weight)
#: and the screens (without it a screen trusted a design after two lucky episodes: A4's quick
#: screens then picked designs 0.03 worse on average, docs/synthesis.md).
#: The paper's scheme is 0; with it, episode costs that are bimodal (a start next to a black
#: patch costs ~0.02, a stuck run ~1) let two lucky samples win, and A1, A2 and A3 ended at
#: 0.68-0.72 in pymunk against the manual FSM's 0.36 (quick preset, seed 0); with 2 they end
#: at 0.11-0.22 (docs/synthesis.md).
STD_PRIOR_WEIGHT = 2.0
_STAGE_STREAM = 7  # spawn_key of stage seeds (the optimisers use 0 and 1 below a stage seed)
_REQUIRE_STREAM = 8  # spawn_key of the episodes that estimate the requirements of the result
_FINAL_STREAM = 9  # spawn_key of the final re-evaluation's episodes: seeds no search draws
#: pymunk episodes of the final re-evaluation per preset: the cost a run reports, with an
#: interval narrow enough to tell designs apart (0.1 wide at 40 episodes of the usual spread).
FINAL_EPISODES = {"quick": 40, "paper": 100}


def _stage_seed(seed: int, approach: str, index: int) -> int:
    # The approach enters the key, so A1 and A2 with the same run seed do not share streams.
    return child_seed(seed, _STAGE_STREAM, APPROACHES.index(approach), index)


def _params_digest(params: MicroParams) -> str:
    numbers = params.to_dict()
    if params.rates is not None:
        # to_dict lists Table IV's numbers only: a calibrated rate model must count too, or a
        # run resumed on another calibration would pass for the same run. Only then, so the
        # digests (and checkpoints) of runs on the paper's model are unchanged.
        numbers["rates"] = params.rates.to_dict()
    return config_fingerprint(to_jsonable(numbers))[:16]


class _Run:
    """One synthesis run: stages in order, a checkpoint after every iteration."""

    def __init__(self, approach, preset, stages, seed, shape, scenario, params, params_file,
                 horizon_s, episodes, rundir, progress, workers, scheduler, reqs=None,
                 require_episodes=20, surfaces=None, final_episodes=0) -> None:
        self.approach, self.preset, self.stages, self.seed = approach, preset, stages, seed
        self.shape, self.scenario, self.params, self.params_file = shape, scenario, params, \
            params_file
        self.horizon_s, self.episodes, self.rundir = horizon_s, episodes, rundir
        self.progress, self.workers, self.scheduler = progress, workers, scheduler
        self.micro_T = (None if horizon_s is None
                        else horizon_steps(horizon_s, params.dt_s))
        self.config = {
            "kind": "pfsm.synth.run",
            "approach": approach,
            "preset": preset,
            "seed": seed,
            "shape": list(shape.as_tuple()),
            "stages": [s.to_dict() for s in stages],
            "scenario": to_jsonable(scenario.base()),
            "params_digest": _params_digest(params),
            "horizon_s": horizon_s,
            "episodes": episodes,
        }
        # Requirements enter the run's identity only when given, so runs without them keep
        # their checkpoints and results.
        self.reqs = reqs if reqs else None
        self.require_episodes = require_episodes
        self.final_episodes = int(final_episodes)
        if self.reqs is not None:
            self.config["requirements"] = self.reqs.texts
            self.config["require_episodes"] = require_episodes
        self.surfaces = surfaces  # A4: the parameter file's response surfaces, or calibrated
        if surfaces is not None:
            self.config["surfaces_digest"] = config_fingerprint(to_jsonable(surfaces.to_dict()))[:16]
        self.ledger = Ledger(approach)
        self.stage_index = 0
        self.done: list[dict] = []  # finished stages: summary plus what they found
        self.current = None  # optimiser state of the stage in progress
        self.stage_wall_before = 0.0  # wall seconds of the current stage in earlier sessions
        self.final: dict | None = None
        self._stage_t0: float | None = None  # start of the current stage in this session
        self._handle = None
        self._last_eval_write = -math.inf

    # ------------------------------------------------------------------ executor

    def executor(self):
        if self._handle is None:
            self._handle = open_executor(self.workers, self.scheduler)
        return self._handle

    def close(self) -> None:
        if self._handle is not None:
            self._handle.close()
            self._handle = None

    # ------------------------------------------------------------------ state

    def _state(self) -> dict:
        stage_wall = self.stage_wall_before
        if self._stage_t0 is not None:
            stage_wall += time.perf_counter() - self._stage_t0
        return {"stage_index": self.stage_index, "done": self.done, "current": self.current,
                "stage_wall_before": stage_wall, "ledger": self.ledger.state_dict(),
                "finished": self.final is not None, "result": self.final}

    def load(self, path: Path) -> None:
        _, state = read_checkpoint(path, self.config)
        try:
            self.stage_index = int(state["stage_index"])
            self.done = list(state["done"])
            self.current = state["current"]
            self.stage_wall_before = float(state["stage_wall_before"])
            self.ledger = Ledger.from_state(self.approach, state["ledger"])
            self.final = state["result"] if state["finished"] else None
        except (KeyError, TypeError, ValueError) as exc:
            raise InvalidCheckpoint(f"checkpoint {path} has a malformed run state: {exc!r}") \
                from None
        if not 0 <= self.stage_index <= len(self.stages) or len(self.done) != self.stage_index:
            raise InvalidCheckpoint(
                f"checkpoint {path} is at stage {self.stage_index} with {len(self.done)} "
                f"finished stages; this approach has {len(self.stages)}"
            )
        for d in self.done:
            if d.get("calibrated") is not None:
                self._use_calibration(d["calibrated"])

    def save(self, *, force_tables: bool = True) -> None:
        if self.rundir is None:
            return
        now = time.perf_counter()
        level = self.stages[min(self.stage_index, len(self.stages) - 1)].level
        # Microscopic Monte-Carlo stages make thousands of cheap evaluations: their table is
        # rewritten every few seconds (and at every stage end); the checkpoint, which holds
        # every row, still follows each iteration.
        if force_tables or level == "submicro" or now - self._last_eval_write > 5.0:
            self.rundir.write_csv(layout.EVALUATIONS, EVALUATION_COLUMNS, self.ledger.rows)
            self._last_eval_write = now
        self.rundir.write_csv(layout.HISTORY, HISTORY_COLUMNS, self.ledger.history_rows())
        write_checkpoint(self.rundir.checkpoint, self.config, self._state())

    # ------------------------------------------------------------------ stages

    def _objective(self, spec: StageSpec, vmap: VectorMap):
        if spec.level == "submicro":
            obj = SubmicroObjective(vmap, self.scenario, self.horizon_s, self.episodes)
            h = self.executor()
            return AccountedObjective(obj, self.ledger, spec.name, executor=h.executor,
                                      n_workers=h.n_workers)
        if spec.level == "micro-mc":
            obj = MicroMcObjective(vmap, self.params, self.micro_T)
            return AccountedObjective(obj, self.ledger, spec.name)
        obj = MicroExactObjective(vmap, self.params, self.micro_T)
        return AccountedObjective(obj, self.ledger, spec.name, noise_free=True)

    def _vmap(self, spec: StageSpec) -> VectorMap:
        if spec.part == "continuous":
            prev = self.done[-1]
            return VectorMap("continuous", self.shape, np.asarray(prev["discrete"], dtype=float))
        return VectorMap(spec.part, self.shape)

    def _iteration_done(self, spec, iteration, evaluations, best_cost, best_full, bar, t0):
        wall = self.stage_wall_before + time.perf_counter() - t0
        self.ledger.add_iteration(spec.name, spec.level, iteration, best_cost, best_full,
                                  self._wall_before_stage() + wall)
        bar.update(evaluations, iteration, best_cost)
        return wall

    def _wall_before_stage(self) -> float:
        return float(sum(d["wall_seconds"] for d in self.done))

    def _violation(self, vmap: VectorMap):
        if self.reqs is None:
            return None
        reqs = self.reqs
        return lambda x: reqs.violation(vmap.full(x))

    def _problem_id(self, spec: StageSpec) -> str:
        pid = f"{self.approach}:{spec.name}:{self.config['params_digest']}"
        if self.reqs is not None:
            pid += ":require:" + config_fingerprint(self.reqs.texts)[:16]
        return pid

    def _run_pso(self, spec: StageSpec, index: int, t0: float, bar) -> dict:
        if spec.kind == "mdpso-full":
            from synth.fullmodel import BoxedVectorMap, SurfaceExactObjective

            vmap = BoxedVectorMap(self.surfaces, self.shape)
            fun = AccountedObjective(SurfaceExactObjective(vmap, self.params, self.surfaces,
                                                           self.micro_T),
                                     self.ledger, spec.name, noise_free=True)
        else:
            vmap = self._vmap(spec)
            fun = self._objective(spec, vmap)
        violation = self._violation(vmap)
        reserve = self._polish_reserve(spec)  # (descent, polish, evaluations kept for them)
        if self.current is not None:
            opt = PsoOcba.from_state(self.current, fun, violation=violation)
        else:
            settings = PsoOcbaSettings(
                max_evaluations=spec.budget - reserve[2],
                n_particles=spec.particles,
                resampling="ocba" if spec.kind == "pso" else "none",
                std_prior_weight=STD_PRIOR_WEIGHT if spec.kind == "pso" else 0.0)
            x0 = (default_continuous(vmap.fixed, self.shape) if spec.part == "continuous"
                  else None)
            if spec.kind == "mdpso-full":
                x0 = self._full_x0(vmap, spec)
            elif spec.part == "continuous" and self.approach == "A4":
                # the winner's own continuous part, then the defaults
                won = np.asarray(self.done[-1]["vector"], dtype=float)[self.shape.n_discrete:]
                x0 = np.unique(np.vstack([won, x0]), axis=0)
            opt = PsoOcba(fun, stage_space(spec.part, self.shape), settings=settings,
                          rng=_stage_seed(self.seed, self.approach, index), x0=x0,
                          problem_id=self._problem_id(spec), violation=violation)
        bar.update(opt.nfev, opt.iteration, math.nan)
        while not opt.finished:
            fun.iteration = opt.iteration + 1
            if not opt.step():
                break
            r = opt.result()
            self._iteration_done(spec, opt.iteration, opt.nfev, r.fun, vmap.full(r.x), bar, t0)
            self.current = opt.state_dict()
            self.save(force_tables=False)
        r = opt.result()
        full = vmap.full(r.x)
        out = {"vector": full.tolist(), "discrete": full[: self.shape.n_discrete].tolist(),
               "cost": r.fun, "samples": len(r.samples), "iterations": r.nit,
               "message": r.message}
        if spec.kind == "mdpso-full":
            memo = self.current["state"]["memo"] if self.current else []
            rows = _best_distinct_rows([m[0] for m in memo], [m[1] for m in memo], spec.top_k,
                                       self.shape)
            tops = [np.asarray(memo[i][0], dtype=float) for i in rows]
            costs = [float(memo[i][1]) for i in rows]
            if any(reserve[:2]):
                starts = tops
                tops, costs, out["polish"] = self._polish(spec, reserve, fun, tops, costs,
                                                          bar, opt, violation)
                tops, costs, refills = self._polish_refills(spec, reserve, fun, starts, tops,
                                                            costs, memo, bar, opt, violation)
                if refills:
                    out["polish"]["refills"] = refills
                out["vector"], out["cost"] = vmap.full(tops[0]).tolist(), costs[0]
                out["discrete"] = out["vector"][: self.shape.n_discrete]
            out["top_full"] = [vmap.full(x).tolist() for x in tops]
            out["top_costs"] = costs
        if spec.kind == "mdpso-exact":
            memo = self.current["state"]["memo"] if self.current else []
            vectors = [m[0] for m in memo]
            viol = None if violation is None else [violation(np.asarray(x)) for x in vectors]
            out["top"] = _top_distinct(vectors, [m[1] for m in memo], spec.top_k, self.shape,
                                       viol)
        if violation is not None:
            out["violation"] = violation(np.asarray(r.x))
        return out

    def _run_rank(self, spec: StageSpec, t0: float, bar) -> dict:
        from pfsm.rank import rank_all

        res = rank_all(self.params, shape=self.shape, horizon_steps=self.micro_T)
        top = res.top(res.n_distinct)  # one representative per distinct chain, best first
        share = res.wall_seconds / max(1, len(top))
        self.ledger.record(spec.name, spec.level, 1, [t["vector"] for t in top], None,
                           [t["cost"] for t in top], [share] * len(top))
        extra = {}
        if self.reqs is not None:
            from pfsm.constrained import rank_feasible

            # Exhaustive: nothing feasible here means no FSM of the shape can meet them.
            feasible = rank_feasible(res, self.reqs.requirements, self.params)
            feasible.require_feasible()
            top = feasible.top(feasible.n_feasible)
            extra = {"feasible_distinct": feasible.n_feasible,
                     "require_seconds": feasible.wall_seconds}
        self._iteration_done(spec, 1, res.n_distinct, top[0]["cost"], top[0]["vector"], bar, t0)
        k = spec.top_k or 1
        return {**extra, "vector": np.asarray(top[0]["vector"]).tolist(),
                "discrete": np.asarray(top[0]["vector"][: self.shape.n_discrete]).tolist(),
                "cost": top[0]["cost"], "vectors_ranked": res.n_vectors,
                "distinct_chains": res.n_distinct, "rank_seconds": res.wall_seconds,
                "top": [[float(v) for v in t["vector"][: self.shape.n_discrete]]
                        for t in top[:k]],
                "top_costs": [t["cost"] for t in top[:k]]}

    def _polish_reserve(self, spec: StageSpec) -> tuple[int, int, int]:
        """``(descent, polish, reserve)``: evaluations per design of A4's descent and polish
        after the swarm, and what the swarm leaves for them: at most half the stage's budget,
        never its first iteration; a small budget cuts both in proportion."""
        if spec.kind != "mdpso-full" or not (spec.polish or spec.descent):
            return 0, 0, 0
        k = spec.top_k
        room = max(0, min(spec.budget // (2 * k), (spec.budget - spec.particles) // k))
        descent = min(spec.descent, room * spec.descent // (spec.descent + spec.polish))
        cap = min(spec.polish, room - descent)
        return descent, cap, (descent + cap) * k

    def _polish(self, spec: StageSpec, reserve: tuple[int, int, int], fun, tops: list,
                costs: list, bar, opt, violation):
        """Descend and polish the swarm's best distinct designs on the model
        (:mod:`synth.polish`), best first again; every evaluation is recorded, in the
        designs' order."""
        from synth.polish import descend, polish

        steps, cap, _ = reserve
        vmap = fun.objective.vmap
        results, descents, n = [], [], 0
        for x in tops:
            if steps:
                d = descend(fun.objective, x, max_evaluations=steps, violation=violation)
                self.ledger.record(spec.name, spec.level, opt.iteration + 1,
                                   [vmap.full(r) for r in d.rows], None, d.costs, d.seconds)
                descents.append(d)
                x = d.row
            res = polish(fun.objective, x, max_evaluations=cap) if cap else None
            if res is not None:
                self.ledger.record(spec.name, spec.level, opt.iteration + 1,
                                   [vmap.full(r) for r in res.rows], None, res.costs,
                                   res.seconds)
                n += res.evaluations
            results.append((x, descents[-1].cost) if res is None else (res.row, res.cost))
        order = sorted(range(len(results)), key=lambda i: (results[i][1], i))
        bar.update(self.ledger.counts(spec.name).get(spec.level, 0), opt.iteration,
                   results[order[0]][1])
        summary = {"designs": len(results), "cap": cap, "evaluations": n,
                   "start_costs": [float(c) for c in costs],
                   "costs": [float(results[i][1]) for i in range(len(results))]}
        if steps:
            summary.update({"descent_cap": steps,
                            "descent_evaluations": sum(d.evaluations for d in descents),
                            "descent_costs": [d.cost for d in descents],
                            "descent_moves": [[list(m) for m in d.moves] for d in descents]})
        return [results[i][0] for i in order], [results[i][1] for i in order], summary

    def _polish_refills(self, spec: StageSpec, reserve: tuple[int, int, int], fun, starts: list,
                        tops: list, costs: list, memo: list, bar, opt, violation):
        """:func:`_polished_per_structure`, each refill descended and polished as the swarm's
        designs were while the stage's budget lasts."""
        steps, cap, _ = reserve

        def polish_one(x, c):
            left = spec.budget - self.ledger.counts(spec.name).get(spec.level, 0)
            # the descent and the polish in the reserve's proportion, cut to what is left
            d = min(steps, left * steps // max(1, steps + cap))
            p = min(cap, left - d)
            if d + p < 1:
                return None
            got, got_costs, summary = self._polish(spec, (d, p, 0), fun, [x], [c], bar, opt,
                                                   violation)
            return got[0], got_costs[0], summary

        return _polished_per_structure(starts, tops, costs, memo, spec.top_k, self.shape,
                                       polish_one)

    def _full_x0(self, vmap, spec: StageSpec) -> np.ndarray:
        """A4's swarm starts on the ranking's best structures, each with its defaults."""
        from pfsm.grammar import join
        from synth.fullmodel import u_of_vector

        rows = []
        for d in self.done[-1]["top"][: spec.particles]:
            d = np.asarray(d, dtype=float)
            rows.append(u_of_vector(vmap, join(d, default_continuous(d, self.shape), self.shape)))
        return np.asarray(rows)

    def _use_calibration(self, data: dict) -> None:
        """Take the parameter file a ``calibrate`` stage wrote (also when resuming)."""
        from pfsm.params import params_from_dict
        from pfsm.surfaces import check_scenario, surfaces_from_dict

        where = "A4's calibration"
        self.params = params_from_dict(data, scenario=self.scenario, source=where)
        self.surfaces = surfaces_from_dict(data["surfaces"], where=where, base=data)
        check_scenario(self.surfaces, self.scenario, where)
        if self.micro_T is not None:
            self.micro_T = horizon_steps(self.horizon_s, self.params.dt_s)

    def _run_calibrate(self, spec: StageSpec, index: int, bar) -> dict:
        """Reuse the parameters' surfaces, or calibrate them (and, without a calibrated rate
        model, the model itself) from pymunk, seeded by the stage."""
        if self.surfaces is not None:
            return {"reused": True, "episodes": 0, "vector": None, "cost": None,
                    "params": self.params.name, "calibrated": None}
        from synth.calibration import calibrate_for_run

        seed = _stage_seed(self.seed, self.approach, index)
        folder = None if self.rundir is None else self.rundir.path / layout.A4_DESIGN
        points, episodes = spec.design
        data, n_episodes = calibrate_for_run(
            self.params, self.params_file, scenario=self.scenario, points=points,
            episodes=episodes, seed=seed, executor=self.executor().executor,
            workers=self.executor().n_workers or 1, folder=folder, bar=bar)
        if self.rundir is not None:
            self.rundir.write_json(layout.A4_CALIBRATION, data)
        self._use_calibration(data)
        return {"reused": False, "episodes": n_episodes, "vector": None, "cost": None,
                "params": self.params.name, "design": [points, episodes], "calibrated": data}

    def _run_screen(self, spec: StageSpec, index: int, t0: float, bar) -> dict:
        prev = self.done[-1]
        model_costs = None
        if "top_full" in prev:  # A4: whole designs, each with its own continuous part
            cands = np.asarray(prev["top_full"][: spec.top_k], dtype=float)
            vmap = VectorMap("full", self.shape)
            if spec.model_prior:
                model_costs = prev["top_costs"][: spec.top_k]
        else:
            cands = np.asarray(prev["top"][: spec.top_k], dtype=float)
            vmap = VectorMap("discrete", self.shape)
        fun = self._objective(spec, vmap)
        viol = (None if self.reqs is None
                else [self.reqs.violation(vmap.full(c)) for c in cands])
        scr = Screen(cands, fun, spec.budget, _stage_seed(self.seed, self.approach, index), viol,
                     std_prior_weight=STD_PRIOR_WEIGHT, model_costs=model_costs)
        if self.current is not None:
            scr.load_state(self.current)
        bar.update(scr.nfev, scr.iteration, math.nan)
        while not scr.finished:
            fun.iteration = scr.iteration + 1
            scr.step()
            est = scr.estimates()  # one fit of the model prior per iteration
            b = scr.best_of(est)
            self._iteration_done(spec, scr.iteration, scr.nfev, est[b], vmap.full(cands[b]),
                                 bar, t0)
            self.current = scr.state_dict()
            self.save(force_tables=False)
        est = scr.estimates()
        b = scr.best_of(est)
        full = vmap.full(cands[b])
        out = {"vector": full.tolist(), "discrete": full[: self.shape.n_discrete].tolist(),
               "cost": float(est[b]), "samples": [len(s) for s in scr.samples],
               "means": scr.means().tolist(), "candidates": cands.tolist()}
        prior = scr.model_prior()
        if prior is not None:  # the cost above is then the model-aided estimate
            out["model_prior"] = {"model_costs": [float(c) for c in model_costs],
                                  "estimates": prior.means.tolist(), "offset": prior.offset,
                                  "tau": prior.tau, "episode_std": prior.episode_std,
                                  "model_weight": prior.model_weight.tolist(),
                                  "common_means": prior.common_means.tolist()}
        return out

    # ------------------------------------------------------------------ driver

    def run(self) -> dict:
        while self.stage_index < len(self.stages):
            i = self.stage_index
            spec = self.stages[i]
            t0 = self._stage_t0 = time.perf_counter()
            bar = StageProgress(f"{self.approach} {spec.name} ({spec.level})", spec.budget,
                                enabled=self.progress)
            try:
                if spec.kind in ("pso", "mdpso-exact", "mdpso-full"):
                    found = self._run_pso(spec, i, t0, bar)
                elif spec.kind == "rank":
                    found = self._run_rank(spec, t0, bar)
                elif spec.kind == "calibrate":
                    found = self._run_calibrate(spec, i, bar)
                else:
                    found = self._run_screen(spec, i, t0, bar)
            finally:
                bar.close()
            wall = self.stage_wall_before + time.perf_counter() - t0
            counts = self.ledger.counts(spec.name)
            n_eval = counts.get(spec.level, found.get("episodes", 0))
            self.done.append({"name": spec.name, "level": spec.level,
                              "evaluations": n_eval, "wall_seconds": wall, **found})
            self.stage_index += 1
            self.current, self.stage_wall_before, self._stage_t0 = None, 0.0, None
            self.save()
        last = self.done[-1]
        self.final = {
            "approach": self.approach,
            "preset": self.preset,
            "vector": last["vector"],
            "cost": last["cost"],
            "evaluations": self.ledger.counts(),
            "wall_seconds": self._wall_before_stage(),
            "seed": self.seed,
            "stages": [{k: v for k, v in d.items()} for d in self.done],
            "time_ratio": to_jsonable(self.ledger.time_ratio()),  # NaN: null
            "shape": list(self.shape.as_tuple()),
        }
        if self.final_episodes:
            self.final.update(self._reevaluate(last["vector"], float(last["cost"])))
        if self.reqs is not None:
            self.final["constraints"] = to_jsonable(self._constraints(last["vector"]))
        return self.final

    def _reevaluate(self, vector, search_cost: float) -> dict:
        """The returned design over fresh pymunk episodes (a stream no search draws from): the
        cost the run reports, its 95 % interval, and the search's own estimate beside it."""
        from pfsm.sim.simulate import simulate
        from pfsm.statcheck import mean_interval

        seed = child_seed(self.seed, _FINAL_STREAM, APPROACHES.index(self.approach))
        sim = simulate(decode(np.asarray(vector, dtype=float), self.shape), self.final_episodes,
                       seed, scenario=self.scenario, horizon_s=self.horizon_s,
                       executor=self.executor().executor)
        costs = np.asarray(sim.costs, dtype=float)
        return {"cost": float(costs.mean()), "cost_interval": list(mean_interval(costs)),
                "search_cost": search_cost, "final_episodes": int(costs.size),
                "final_seed": int(seed)}

    def _constraints(self, vector) -> list[dict]:
        """The requirements on the final FSM: exact, Storm and over fresh pymunk episodes."""
        from pfsm.sim.simulate import simulate
        from synth.constraints import constraint_report

        episode_s = self.horizon_s if self.horizon_s is not None else self.scenario.horizon_s
        seed = child_seed(self.seed, _REQUIRE_STREAM, APPROACHES.index(self.approach))
        sim = simulate(decode(np.asarray(vector, dtype=float), self.shape),
                       self.require_episodes, seed, scenario=self.scenario,
                       horizon_s=self.horizon_s, labels=True, executor=self.executor().executor)
        return constraint_report(vector, self.reqs,
                                 episodes=[e.labels for e in sim.episode_results],
                                 dt_s=self.params.dt_s, episode_s=episode_s)


def _top_distinct(vectors, costs, k, shape: FsmShape, violations=None) -> list[list[float]]:
    """The ``k`` cheapest distinct (canonical) discrete parts among evaluated vectors (with
    ``violations``, ordered by Deb's feasibility rule: feasible first)."""
    costs = np.asarray(costs, dtype=float)
    if violations is None:
        order = np.argsort(costs, kind="stable")
    else:
        v = np.asarray(violations, dtype=float)
        order = np.lexsort((costs, np.where(v > 0, v, 0.0), v > 0))
    seen, out = set(), []
    for i in order:
        d = np.asarray(vectors[i], dtype=float)[: shape.n_discrete]
        key = tuple(canonical_discrete(d, shape).tolist())
        if key not in seen:
            seen.add(key)
            out.append(d.tolist())
        if len(out) >= (k or 1):
            break
    return out


#: A4's screen takes designs at least this far apart (largest difference of one searched
#: continuous value, in [0, 1]): the model's errors are smooth, so its best few designs, if
#: alike, would all share one error.
SCREEN_SPREAD = 0.2


def _structure(row, shape: FsmShape) -> tuple:
    """A row's canonical discrete part: one key for every labelling of one structure."""
    return tuple(canonical_discrete(np.asarray(row, dtype=float)[: shape.n_discrete],
                                    shape).tolist())


def _row_key(row) -> tuple:
    return tuple(np.asarray(row, dtype=float).tolist())


def _one_per_structure(starts, tops, costs, memo, k, shape: FsmShape) -> tuple[list, list]:
    """The ``k`` designs handed on after A4's descent and polish (``tops``, from ``starts``):
    two the descent took to one structure are screened once, and the swarm's next distinct
    designs (``memo``'s ``(row, cost)``) take their places, but none of a structure a descent
    started from: its polished design stands for it, or was another's twin, or the descent
    left it for a cheaper one."""
    started = {_structure(x, shape) for x in starts}
    rest = [m for m in memo if _structure(m[0], shape) not in started]
    pool = [*tops, *(m[0] for m in rest)]
    pool_costs = [*costs, *(m[1] for m in rest)]
    keep = _best_distinct_rows(pool, pool_costs, k, shape)
    return ([np.asarray(pool[i], dtype=float) for i in keep],
            [float(pool_costs[i]) for i in keep])


def _polished_per_structure(starts, tops, costs, memo, k, shape: FsmShape,
                            polish_one) -> tuple[list, list, list]:
    """:func:`_one_per_structure`, with every design the swarm refills (the place of a
    structure two polished designs shared) polished in turn by ``polish_one(row, cost)`` (the
    polished ``(row, cost, summary)``, or None when the budget is spent): the screen would
    otherwise weigh a design the model can still improve against polished ones, and pick it
    for the model's error. A refill whose polish lands on another's twin is refilled again.
    Returns the designs, their costs, and the refills' polish summaries."""
    done = {_row_key(x) for x in tops}
    summaries = []
    while True:
        picked, picked_costs = _one_per_structure(starts, tops, costs, memo, k, shape)
        fresh = [(x, c) for x, c in zip(picked, picked_costs) if _row_key(x) not in done]
        got = polish_one(*fresh[0]) if fresh else None
        if got is None:
            return picked, picked_costs, summaries
        (x, _), (row, cost, summary) = fresh[0], got
        summaries.append(summary)
        done |= {_row_key(x), _row_key(row)}
        starts, tops, costs = [*starts, x], [*tops, row], [*costs, cost]


def _best_distinct_rows(vectors, costs, k, shape: FsmShape,
                        spread: float = SCREEN_SPREAD) -> list[int]:
    """Indices of ``k`` cheap, different rows: by exact cost, each with a canonical discrete
    part, an exact cost (two structures of one cost are, but for a coincidence, one behaviour)
    and a continuous part (at least ``spread`` apart in one value) unlike those taken before."""
    costs = np.asarray(costs, dtype=float)
    order = np.argsort(costs, kind="stable")
    nd = shape.n_discrete
    seen, taken, out = set(), [], []
    for i in order:
        row = np.asarray(vectors[i], dtype=float)
        key = _structure(row, shape)
        if key in seen or any(abs(costs[i] - costs[j]) <= 1e-6 for j in out):
            continue
        if any(np.max(np.abs(row[nd:] - np.asarray(vectors[j], dtype=float)[nd:])) < spread
               for j in out):
            continue
        seen.add(key)
        taken.append(float(costs[i]))
        out.append(int(i))
        if len(out) >= (k or 1):
            break
    return out


def _result_from(final: dict, ledger: Ledger, run_dir: Path | None,
                 shape: FsmShape) -> ApproachResult:
    ratio = final["time_ratio"]
    return ApproachResult(
        approach=final["approach"],
        vector=np.asarray(final["vector"], dtype=float),
        cost=float(final["cost"]),
        evaluations=dict(final["evaluations"]),
        wall_seconds=float(final["wall_seconds"]),
        seed=int(final["seed"]),
        stages=tuple({k: s[k] for k in ("name", "level", "evaluations", "wall_seconds")}
                     for s in final["stages"]),
        time_ratio=math.nan if ratio is None else float(ratio),
        run_dir=run_dir,
        history=tuple(dict(zip(HISTORY_COLUMNS, h)) for h in ledger.history_rows()),
        preset=final["preset"],
        shape=shape,
        constraints=tuple(final.get("constraints", ())),
        search_cost=float(final.get("search_cost", final["cost"])),
        cost_interval=tuple(final["cost_interval"]) if final.get("cost_interval") else None,
        final_episodes=int(final.get("final_episodes", 0)),
    )


def _params_sources(params: MicroParams) -> dict[str, str]:
    out = {f"{p.behavior} {p.key}": p.source for p in params.probabilities}
    out.update({k: str(v) for k, v in params.sources.items()})
    return out


def run_approach(approach: str, *, preset: str = "quick", seed: int = 0,
                 out: str | Path | None = None, params: MicroParams | None = None,
                 params_file: str | None = None,
                 budget: int | Mapping[str, int] | None = None,
                 particles: int | Mapping[str, int] | None = None,
                 workers: int | object | None = None, scheduler: str | None = None,
                 resume: bool = False, progress: bool = True,
                 scenario: Scenario | None = None, shape: FsmShape = DEFAULT_SHAPE,
                 horizon_s: float | None = None, episodes: int = 1,
                 command: list[str] | None = None, requirements: Sequence[str] = (),
                 require_episodes: int = 20, surfaces=None,
                 final_episodes: int | None = None) -> ApproachResult:
    """Run one synthesis approach.

    Parameters
    ----------
    approach : {"A1", "A2", "A3", "A3x"}
    preset : {"quick", "paper"}
    seed : int
        Run seed; with the same preset and overrides the run is reproduced exactly.
    out : path-like, optional
        Run directory (``docs/results-format.md``); written when given.
    params : MicroParams, optional
        Microscopic parameters for A3/A3x. None: those of ``params_file`` laid over the
        scenario's prior, or, without a file, the embedded calibration on the built-in scenario
        and the scenario's analytic prior elsewhere (:mod:`pfsm.defaults`); resolved here, once.
    params_file : str, optional
        Calibration file (``pfsm calibrate -o P.json``), recorded in the run's configuration.
    budget, particles : int or mapping, optional
        Overrides, see :func:`resolve_stages`.
    workers : None, int or executor with ``.map``
        Where submicroscopic evaluations run (:func:`synth.executors.open_executor`; default
        one local process per core).
    scheduler : str, optional
        Dask scheduler ``tcp://HOST:PORT``.
    resume : bool
        Continue the run whose checkpoint is in ``out``.
    progress : bool
        Progress bars on stderr.
    scenario : Scenario, optional
        The world of the run (pymunk episodes and the microscopic prior). None: the built-in
        default scenario (``pfsm/data/default.toml``), resolved here, once; the scenario used is
        recorded in the run's configuration.
    shape : FsmShape
        The grammar's sizes (default (2, 2, 2, 1)).
    horizon_s : float, optional
        Episode length for pymunk and, in steps of ``params.dt_s``, the microscopic horizon
        (default: the scenario's and the parameters' own; tests use short ones).
    episodes : int
        pymunk episodes per submicroscopic evaluation (1, as in the paper).
    command : list of str, optional
        The command line to record (default ``sys.argv``).
    requirements : sequence of str
        PCTL requirements the design must meet on its microscopic model
        (:mod:`synth.constraints`); none: the run is exactly the unconstrained one.
    require_episodes : int
        pymunk episodes of the final FSM that estimate each requirement (with requirements).
    surfaces : pfsm.surfaces.ResponseSurfaces, optional
        A4: the response surfaces of ``params`` (None: those of ``params_file``, or, without
        any, A4's ``calibrate`` stage fits them from pymunk).
    final_episodes : int, optional
        pymunk episodes of the returned design on seeds the search never drew (None: the
        preset's :data:`FINAL_EPISODES`); their mean is the result's ``cost``, with
        ``cost_interval``, and the search's estimate is ``search_cost``.  0 skips it (a
        campaign re-evaluates its runs itself) and ``cost`` is the search's estimate.

    Returns
    -------
    ApproachResult

    Raises
    ------
    SynthesisError
        Unknown approach or preset, impossible budgets, unreachable scheduler, a run directory
        that already holds a run (without ``resume``).
    InvalidProperty
        A requirement that does not parse or names an unknown label.
    Unsatisfiable
        A3x on a shape it ranks exhaustively, when no FSM of the shape meets the requirements.
    InvalidCheckpoint
        Resuming from a corrupted checkpoint or one of another run.
    """
    stages = resolve_stages(approach, preset, budget=budget, particles=particles, shape=shape)
    seed = resolve_seed(seed)
    if isinstance(episodes, bool) or not isinstance(episodes, int | np.integer) or episodes < 1:
        raise SynthesisError(f"episodes = {episodes!r}; allowed: an integer >= 1")
    if horizon_s is not None and (not isinstance(horizon_s, int | float) or
                                  not math.isfinite(horizon_s) or horizon_s <= 0):
        raise SynthesisError(f"horizon_s = {horizon_s!r}; allowed: a number of seconds > 0")
    # The entry point's defaults, resolved once: everything below gets them explicitly.
    if scenario is None:
        scenario = DEFAULT_SCENARIO
    if params is None:
        if params_file is None:
            from pfsm.defaults import choose_model

            params_file = choose_model(None, scenario=scenario).file  # embedded or the prior
        params = load_params(params_file, scenario=scenario) if params_file else \
            params_from_scenario(scenario)
    if (approach == "A4" or requirements) and surfaces is None and params_file:
        from pfsm.surfaces import load_surfaces

        surfaces = load_surfaces(params_file, scenario=scenario)
    if final_episodes is None:
        final_episodes = FINAL_EPISODES.get(preset, FINAL_EPISODES["quick"])
    if isinstance(final_episodes, bool) or not isinstance(final_episodes, int | np.integer) \
            or final_episodes < 0 or final_episodes == 1:
        raise SynthesisError(f"final_episodes = {final_episodes!r}; allowed: 0 (none) or an "
                             "integer >= 2 (for an interval)")
    reqs = None
    if requirements:
        from synth.constraints import Requirements

        reqs = Requirements(list(requirements), params, shape, surfaces)
        if isinstance(require_episodes, bool) or not isinstance(require_episodes, int | np.integer) \
                or require_episodes < 1:
            raise SynthesisError(f"require_episodes = {require_episodes!r}; allowed: an integer >= 1")
    if scheduler is not None:
        from synth.executors import parse_scheduler_address

        parse_scheduler_address(scheduler)
    rundir = RunDir(out) if out is not None else None
    if resume and rundir is None:
        raise SynthesisError("resume needs the run directory (out / --out) of the run")
    run = _Run(approach, preset, stages, seed, shape, scenario, params, params_file, horizon_s,
               episodes, rundir, progress, workers, scheduler, reqs, int(require_episodes),
               surfaces if approach == "A4" else None, int(final_episodes))
    try:
        return _run_in(run, rundir, resume, command)
    finally:
        run.close()


def _run_in(run: _Run, rundir: RunDir | None, resume: bool, command) -> ApproachResult:
    approach, preset, seed, stages = run.approach, run.preset, run.seed, run.stages
    shape, scenario, params, params_file = run.shape, run.scenario, run.params, run.params_file
    horizon_s, episodes, workers, scheduler = run.horizon_s, run.episodes, run.workers, \
        run.scheduler
    if any(s.level == "submicro" for s in stages):
        # Connect before anything is written: an unreachable scheduler fails the run cleanly.
        run.executor()
    if rundir is not None:
        if resume and rundir.checkpoint.exists():
            run.load(rundir.checkpoint)
        elif resume and rundir.has_run() and (rundir / layout.RESULT).exists():
            raise InvalidCheckpoint(
                f"{rundir.path} holds a finished run but no {layout.CHECKPOINT} to check it against"
            )
        elif not resume and rundir.has_run():
            raise SynthesisError(
                f"run directory {str(rundir.path)!r} already holds a run; pass --resume to "
                "continue it, or choose another --out"
            )
        if run.final is None and not (resume and rundir.checkpoint.exists()):
            budgets: dict[str, int | None] = {}
            for s in stages:  # the rank stage has no budget: its level maps to None
                if s.budget is None:
                    budgets.setdefault(s.level, None)
                else:
                    budgets[s.level] = (budgets.get(s.level) or 0) + s.budget
            rundir.write_json(layout.CONFIG, {
                "approach": approach, "preset": preset, "seed": seed, "budgets": budgets,
                "particles": {s.name: s.particles for s in stages if s.particles},
                "stages": [s.to_dict() for s in stages],
                "shape": list(shape.as_tuple()),
                "scenario": scenario.base(),
                "params_file": None if params_file is None else str(Path(params_file).resolve()),
                "params_name": params.name,
                "params_sources": _params_sources(params),
                "horizon_s": horizon_s if horizon_s is not None else scenario.horizon_s,
                "episodes": episodes,
                "workers": workers if workers is None or isinstance(workers, int)
                else type(workers).__name__,
                "scheduler": scheduler,
                "command": list(sys.argv if command is None else command),
                "versions": package_versions(),
                "started": utc_now(),
                **({"requirements": run.reqs.texts, "require_episodes": run.require_episodes}
                   if run.reqs is not None else {}),
            })
    final = run.final if run.final is not None else run.run()
    if rundir is not None:
        run.save()
        rundir.write_json(layout.FINAL_FSM, decode(np.asarray(final["vector"]), shape).to_dict())
        res = _result_from(final, run.ledger, rundir.path, shape)
        rundir.write_json(layout.RESULT, res.to_dict())
        return res
    return _result_from(final, run.ledger, None, shape)
