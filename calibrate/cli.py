"""The command line of the ``calibrate`` package: ``pfsm calibrate`` and its actions.

Registered through the ``pfsm.commands`` entry-point group (``pyproject.toml``); the contract
is ``docs/cli.md``.  Forms:

- ``pfsm calibrate --log L [--log L2 ...] [--arena A.json] [-o P.json] [--json] [--drop-bad-rows]``
- ``pfsm calibrate --from-sim [--episodes N] [--seed S] [--workers W] [--log-dir D] [-o P.json]``
- ``pfsm calibrate convert --swistrack particles.csv --onboard onboard.csv [--units m|mm]
  [--run ID] -o log.csv``
- ``pfsm calibrate validate [--params P.json] [--panel N] [--episodes E] [--picture F.png]``
- ``pfsm calibrate embedded [-o P.json] [--small]`` (the package's default model)

This module only parses and prints; the calibration is the package's library code.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pfsm.cli.common import CallbackBar, add_json_option, emit
from pfsm.errors import InvalidLog

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="microscopic parameters from logs or from pymunk",
        description="Calibrate the microscopic model's probabilities, speeds and delays from logs "
                    "(the log schema of docs/cli.md, CSV or Parquet), or from the pymunk "
                    "simulator (--from-sim). "
                    "Sub-actions: convert (SwisTrack + on-board log -> log), validate.")
    p.add_argument("--log", action="append", default=[], metavar="L",
                   help="log file (CSV or Parquet); repeat for several")
    p.add_argument("--arena", metavar="A.json",
                   help="one arena for every run (default: each run's 'arena' column)")
    p.add_argument("-o", "--output", metavar="P.json", help="write the parameter file here")
    p.add_argument("--drop-bad-rows", action="store_true",
                   help="drop bad rows (counted per reason) instead of stopping at the first")
    p.add_argument("--from-sim", action="store_true",
                   help="simulate single-behaviour (and switching) controllers in pymunk, then "
                        "calibrate")
    p.add_argument("--episodes", type=int, default=20, metavar="N",
                   help="--from-sim: episodes per controller (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="S",
                   help="seed of the simulation and of the bootstrap (default 0)")
    p.add_argument("--workers", type=int, default=1, metavar="W",
                   help="--from-sim: local processes (default 1)")
    p.add_argument("--log-dir", metavar="DIR", help="--from-sim: keep the simulated log here")
    p.add_argument("--first-black", action="store_true",
                   help="estimate GF-BF on the steps before black was first seen only (the "
                        "arrival that sets the chain's m and sigma_F)")
    p.add_argument("--scenario", metavar="F",
                   help="scenario file (TOML or JSON): robot radius and sensor range for the "
                        "classification, the world of --from-sim (default: the built-in one)")
    p.add_argument("--model", choices=("rates", "paper"), default="rates",
                   help="also calibrate the rate model (rates, the default: joint floor-and-"
                        "collision rates per behaviour and context, chosen by held-out "
                        "likelihood) or only Table IV's quantities (paper)")
    p.add_argument("--fallback", action="store_true",
                   help="where the logs cannot support a rate-model estimate (too little time "
                        "under a behaviour, too few contacts), take Table IV's and record it, "
                        "instead of stopping with an error")
    p.add_argument("--lag", choices=("centre", "none"), default="centre",
                   help="rate model: give every perceptual state a hidden copy 'centre behind' "
                        "(the ground sensors have read black, the centre has not: the FSM "
                        "reads black seen, the cost does not; centre, the default) or not (none)")
    p.add_argument("--pair", choices=("none", "bb-lf"), default="none",
                   help="--from-sim: also simulate Braitenberg and light following alternating "
                        "every control step, and fit that pair's rates, which the chain reads "
                        "where an FSM's two slots hand over to each other on one percept "
                        "(bb-lf), or not (none, the default)")
    p.add_argument("--bootstrap", type=int, default=1000, metavar="B",
                   help="bootstrap replicates for the intervals (default 1000)")
    _add_design_options(p)
    add_json_option(p)
    p.set_defaults(func=run)
    actions = p.add_subparsers(dest="calibrate_action", metavar="ACTION")
    actions.required = False

    c = actions.add_parser("convert", help="SwisTrack particles.csv + on-board log -> log.csv")
    c.add_argument("--swistrack", required=True, metavar="particles.csv")
    c.add_argument("--onboard", required=True, metavar="onboard.csv")
    c.add_argument("--units", choices=("m", "mm"), default="m",
                   help="unit of the tracker's world coordinates (default m)")
    c.add_argument("--run", metavar="ID", help="run id (default: the tracker file's stem)")
    c.add_argument("-o", "--output", required=True, metavar="log.csv")
    add_json_option(c)
    c.set_defaults(func=run_convert)

    e = actions.add_parser("embedded", help="make the calibrated parameter file shipped with "
                                            "the package (every command's default model)")
    e.add_argument("-o", "--output", default=None, metavar="P.json",
                   help="where to write it (default: the package's own file, "
                        "pfsm/data/calibrated.json)")
    e.add_argument("--small", action="store_true",
                   help="the same recipe at a size a test affords (a few episodes and points)")
    e.add_argument("--workers", type=int, default=1, metavar="W",
                   help="local processes (the numbers do not depend on it)")
    e.add_argument("--design-dir", metavar="DIR",
                   help="keep each design point here, so a killed run resumes")
    add_json_option(e)
    e.set_defaults(func=run_embedded)

    v = actions.add_parser("validate", help="calibrated microscopic model against pymunk")
    v.add_argument("--params", default=None, metavar="P.json",
                   help="the parameter file to validate (default: the embedded calibration)")
    v.add_argument("--panel", type=int, default=30, metavar="N",
                   help="random FSMs beside the manual and single-behaviour ones (default 30)")
    v.add_argument("--episodes", type=int, default=20, metavar="E",
                   help="pymunk episodes per FSM (default 20)")
    v.add_argument("--seed", type=int, default=0, metavar="S")
    v.add_argument("--scenario", metavar="F", help="scenario file (default: the built-in one)")
    v.add_argument("--workers", type=int, default=1, metavar="W")
    v.add_argument("--picture", metavar="F.png", help="scatter plot (png, svg or pdf)")
    v.add_argument("--explain", metavar="F.png",
                   help="also put micro and pymunk side by side per FSM on the same episodes: "
                        "P(black seen by t), P(done by t), cumulative cost by t, the share of "
                        "time per (behaviour, floor, collision, black seen) and the largest "
                        "contributions to the cost error in words; a figure (png, svg, pdf) and "
                        "its JSON beside it (F.json)")
    v.add_argument("--initial", action="store_true",
                   help="lay the file's calibrated start distribution (initial.P_i) over the "
                        "geometric one (pfsm cost --params does not read it)")
    v.add_argument("--fsm", action="append", default=[], metavar="VECTOR",
                   help="also score this FSM (full or discrete vector); repeatable")
    v.add_argument("--held-out", nargs="*", metavar="VECTOR", default=None,
                   help="leave out FSMs that behave as these (alone: the controllers the file "
                        "was simulated with, generated.controllers); the drawn panel then holds "
                        "--panel FSMs whose chains differ from each other and from them")
    v.add_argument("--compare", action="append", default=[], metavar="P2.json",
                   help="also score these parameter files on the same pymunk panel")
    v.add_argument("--continuous", choices=("matched", "default", "fig2-slots"), default="matched",
                   help="continuous part of the panel's FSMs: each behaviour with its defaults and "
                        "every condition at the sensor range (matched, or default: the grammar's "
                        "completion, the same), or Fig. 2's values slot by slot (fig2-slots, the "
                        "rule before completion by behaviour)")
    add_json_option(v)
    v.set_defaults(func=run_validate)


def _add_design_options(p: argparse.ArgumentParser) -> None:
    """The response surfaces' design (``--from-sim``; :mod:`calibrate.surfaces`)."""
    from calibrate.design import DESIGN_EPISODES, DESIGN_POINTS

    p.add_argument("--no-surfaces", action="store_true",
                   help="--from-sim: do not fit the response surfaces (the model then knows "
                        "only the default parameters)")
    p.add_argument("--design-points", type=int, default=DESIGN_POINTS, metavar="N",
                   help=f"--from-sim: points of the surfaces' space-filling design (default "
                        f"{DESIGN_POINTS})")
    p.add_argument("--design-episodes", type=int, default=DESIGN_EPISODES, metavar="E",
                   help=f"--from-sim: episodes per controller and design point (default "
                        f"{DESIGN_EPISODES})")
    p.add_argument("--design", choices=("lhs", "sobol"), default="lhs",
                   help="--from-sim: Latin hypercube (default) or scrambled Sobol' points")
    p.add_argument("--no-design-corners", action="store_true",
                   help="--from-sim: only the space-filling points (default: also half of the "
                        "parameter box's corners, 8 for four inputs, where designs tend to end)")
    p.add_argument("--design-dir", metavar="DIR",
                   help="--from-sim: keep each design point here, so a killed calibration "
                        "resumes (default: a temporary folder)")


def run(args: argparse.Namespace) -> int:
    from calibrate.fromsim import calibrate_from_sim
    from calibrate.pipeline import calibrate_logs
    from calibrate.result import format_result
    from pfsm.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.from_sim and args.log:
        raise InvalidLog("give either --log FILE ... or --from-sim, not both")
    if args.bootstrap < 10:
        raise InvalidLog(f"--bootstrap {args.bootstrap}; allowed: an integer >= 10")
    if args.from_sim:
        if args.arena:
            raise InvalidLog(f"--arena {args.arena!r} goes with --log (one arena for every "
                             "logged run); --from-sim simulates the scenario's own arenas")
        if args.episodes < 1:
            raise InvalidLog(f"--episodes {args.episodes}; allowed: an integer >= 1")
        if args.design_points < 3 or args.design_episodes < 1:
            raise InvalidLog(f"--design-points {args.design_points} --design-episodes "
                             f"{args.design_episodes}; allowed: at least 3 points and 1 episode")
        surfaces = not args.no_surfaces and args.model == "rates"
        bar = CallbackBar("pymunk episodes")
        design_bar = CallbackBar("design episodes (surfaces)")
        try:
            result = calibrate_from_sim(episodes=args.episodes, seed=args.seed, scenario=scenario,
                                        model=args.model, allow_fallback=args.fallback,
                                        workers=max(1, args.workers), log_dir=args.log_dir,
                                        progress=bar, replicates=args.bootstrap,
                                        first_black=args.first_black, surfaces=surfaces,
                                        design_points=args.design_points,
                                        design_episodes=args.design_episodes,
                                        design_method=args.design, design_dir=args.design_dir,
                                        design_progress=design_bar,
                                        design_corners=not args.no_design_corners,
                                        lag=args.lag, pair=args.pair)
        finally:
            bar.close()
            design_bar.close()
    elif args.log:
        result = calibrate_logs(args.log, args.arena, scenario=scenario, model=args.model,
                                allow_fallback=args.fallback,
                                policy="drop" if args.drop_bad_rows else "stop",
                                rng=args.seed, replicates=args.bootstrap,
                                first_black=args.first_black, lag=args.lag)
    else:
        raise InvalidLog("nothing to calibrate from: give --log FILE (repeatable) or --from-sim")
    if args.output:
        result.to_json(Path(args.output))
    text = format_result(result)
    if args.output:
        text += f"\nwrote {args.output}"
    emit(args, result.to_dict(), text)
    return 0


def run_embedded(args: argparse.Namespace) -> int:
    from calibrate.embedded import EMBEDDED_RECIPE, SMALL_RECIPE, make_embedded
    from pfsm.defaults import EMBEDDED_PARAMS

    recipe = SMALL_RECIPE if args.small else EMBEDDED_RECIPE
    output = args.output or str(EMBEDDED_PARAMS)
    bar = CallbackBar("pymunk episodes")
    design_bar = CallbackBar("design episodes (surfaces)")
    try:
        data = make_embedded(output, recipe, workers=args.workers, progress=bar,
                             design_progress=design_bar, design_dir=args.design_dir)
    finally:
        bar.close()
        design_bar.close()
    emit(args, {"path": output, "recipe": data["recipe"]},
         f"wrote {output}\nrecipe: {data['recipe']['command']} "
         f"(code {data['recipe']['code_version']})")
    return 0


def run_convert(args: argparse.Namespace) -> int:
    from calibrate.swistrack import convert

    result = convert(args.swistrack, args.onboard, units=args.units, run=args.run,
                     output=args.output)
    payload = {"path": result.path, "samples": len(result.log), "frames": result.frames,
               "particles": result.particles, "dropped_particles": result.dropped_particles,
               "dropped_before_onboard": result.dropped_before_onboard, "run": result.run,
               "message": result.message}
    emit(args, payload, f"{result.message}\nwrote {result.path}")
    return 0


def _vector_arg(text: str, flag: str):
    from calibrate.controllers import panel_vector
    from pfsm.errors import InvalidVector
    from pfsm.grammar import parse_vector

    try:
        panel_vector(text)  # refused now, not after a panel has run
        return parse_vector(text)  # completed later by --continuous
    except InvalidVector as exc:
        raise InvalidVector(f"{flag} {text!r}: {exc}") from None


def _held_out(params_path: str, given: list[str] | None) -> list:
    """``--held-out``: the vectors given, or alone the file's simulated controllers."""
    if given is None:
        return []
    if given:
        return [_vector_arg(v, "--held-out") for v in given]
    from pfsm.paramfile import read_param_file

    controllers = (read_param_file(params_path).get("generated") or {}).get("controllers") or {}
    if not controllers:
        raise InvalidLog(f"--held-out without vectors needs a file calibrated by --from-sim "
                         f"(generated.controllers); {params_path} has none: name the "
                         "controllers, --held-out VECTOR ...")
    return [_vector_arg(c["vector"], "--held-out") for c in controllers.values()]


def run_validate(args: argparse.Namespace) -> int:
    from calibrate.validate import rescore, save_scatter, validate
    from pfsm.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.panel < 0:
        raise InvalidLog(f"--panel {args.panel}; allowed: an integer >= 0")
    if args.episodes < 2:
        raise InvalidLog(f"--episodes {args.episodes}; allowed: an integer >= 2 (for an interval)")
    if args.explain:  # refuse a bad path before the panel runs
        from pfsm.files import output_path

        output_path(args.explain, what="--explain figure")
        if Path(args.explain).suffix.lower() not in (".png", ".svg", ".pdf"):
            raise InvalidLog(f"--explain {args.explain!r}; allowed: a .png, .svg or .pdf file")
    if args.params is None:
        from pfsm.defaults import choose_model

        args.params = choose_model(None, scenario=scenario).file
        if args.params is None:
            raise InvalidLog("calibrate validate on this scenario needs --params P.json (the "
                             "embedded calibration fits the built-in scenario only): calibrate "
                             "one with `pfsm calibrate --from-sim --scenario F -o P.json`")
    held_out = _held_out(args.params, args.held_out)
    fsms = [(f"fsm {i + 1}", _vector_arg(v, "--fsm")) for i, v in enumerate(args.fsm)]
    bar = CallbackBar("panel FSMs")
    try:
        result = validate(args.params, panel=args.panel, episodes=args.episodes, seed=args.seed,
                          scenario=scenario,
                          workers=max(1, args.workers), continuous=args.continuous,
                          initial=args.initial, explain=bool(args.explain), vectors=fsms,
                          held_out=held_out, progress=bar)
    finally:
        bar.close()
    payload = result.to_dict()
    if args.explain:
        import json

        from calibrate.explain import save_figure
        from pfsm.files import atomic_write_text
        from pfsm.jsonable import to_jsonable

        ex = result.explanation
        figure = save_figure(ex, args.explain)
        data_path = Path(args.explain).with_suffix(".json")
        atomic_write_text(data_path, json.dumps(to_jsonable(ex.to_dict()), indent=2) + "\n",
                          what="--explain data")
        payload["explain"] = {"picture": str(figure), "data": str(data_path),
                              "contributions": {e.name: [c.text for c in e.contributions(3)]
                                                for e in ex.entries}}
    compared = []
    for other in args.compare:
        r = rescore(result, other, initial=args.initial, scenario=scenario)
        compared.append({"params": other, "spearman": r.spearman, "mae": r.mae,
                         "micro_costs": [e.micro_cost for e in r.entries]})
    payload["compared"] = compared
    if args.picture:
        payload["picture"] = str(save_scatter(result, args.picture))
    lines = [f"{'FSM':10s} {'micro':>7s} {'TableV':>7s} {'pymunk':>7s}  95 % interval"]
    for e in result.entries:
        lines.append(f"{e.name:10s} {e.micro_cost:7.4f} {e.micro_cost_prior:7.4f} "
                     f"{e.sim_mean:7.4f}  [{e.sim_interval[0]:.4f}, {e.sim_interval[1]:.4f}]")
    lines.append(f"calibrated: Spearman {result.spearman:.3f}, MAE {result.mae:.4f}, "
                 f"largest {result.max_error:.4f}, mean signed {result.bias:+.4f}")
    lines.append(f"Table V:    Spearman {result.spearman_prior:.3f}, MAE {result.mae_prior:.4f}, "
                 f"largest {result.max_error_prior:.4f}, mean signed {result.bias_prior:+.4f}")
    lines.append(f"a perfect model against {result.episodes}-episode means: MAE "
                 f"{result.mae_noise_floor:.4f}, largest {result.max_error_noise_floor:.4f}, "
                 f"Spearman {result.spearman_noise_ceiling:.3f}")
    if held_out:
        lines.append(f"held out: FSMs behaving as any of {len(held_out)} calibration "
                     "controllers")
    for c in compared:
        lines.append(f"{c['params']}: Spearman {c['spearman']:.3f}, MAE {c['mae']:.4f} "
                     "(same pymunk panel)")
    if args.picture:
        lines.append(f"wrote {args.picture}")
    if args.explain:
        lines.append("")
        lines.append(result.explanation.summary(top=3))
        lines.append(f"wrote {payload['explain']['picture']} and {payload['explain']['data']}")
    emit(args, payload, "\n".join(lines))
    return 0
