"""``pfsm simulate``: pymunk episodes of one FSM (the submicroscopic model)."""

from __future__ import annotations

import argparse

from pfsm.cli.common import add_json_option, add_vector_argument, emit, float_arg, fsm_from_args, int_arg
from pfsm.errors import SimulationError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help="pymunk episodes of an FSM (submicroscopic model)")
    add_vector_argument(p)
    p.add_argument("--episodes", type=int_arg, default=10, metavar="N", help="episodes (default 10)")
    p.add_argument("--seed", type=int_arg, default=None, metavar="S",
                   help="seed (default: fresh entropy, printed)")
    p.add_argument("--workers", type=int_arg, default=1, metavar="W",
                   help="local processes (default 1; 0: one per CPU)")
    p.add_argument("--log", metavar="L.csv", help="write the log schema of docs/cli.md (+ arena files)")
    p.add_argument("--picture", metavar="P.png",
                   help="draw the first episodes (up to 9): arena and trajectory by behaviour")
    p.add_argument("--horizon", type=float_arg, default=None, metavar="SECONDS",
                   help="episode length (default: the scenario's, 120 s)")
    p.add_argument("--scenario", metavar="F", help="scenario file (TOML or JSON)")
    p.add_argument("--fixed-layout", action="store_true",
                   help="the fixed obstacles and start pose instead of random ones")
    p.add_argument("--property", dest="properties", action="append", default=[], metavar="PCTL",
                   help="estimate a bounded property over the episodes, e.g. "
                        "'P>=0.85 [ F<=1201 \"done\" ]' (repeatable)")
    p.add_argument("--alpha", type=float_arg, default=None, metavar="A",
                   help="SPRT: chance of declaring a met bound broken (default 0.05)")
    p.add_argument("--beta", type=float_arg, default=None, metavar="B",
                   help="SPRT: chance of declaring a broken bound met (default 0.05)")
    p.add_argument("--delta", type=float_arg, default=None, metavar="D",
                   help="SPRT: half-width of the indifference region (default 0.01)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pfsm.scenario import load_scenario
    from pfsm.sim.simulate import simulate

    fsm = fsm_from_args(args)
    scenario = load_scenario(args.scenario)
    if args.horizon is not None and not args.horizon > 0:
        raise SimulationError(f"--horizon {args.horizon!r}; allowed: a number of seconds > 0")
    record = bool(args.log or args.picture)
    horizon_s = scenario.horizon_s if args.horizon is None else args.horizon
    reqs = _requirements(args, horizon_s, scenario.dt_micro_s)
    result = simulate(fsm, args.episodes, args.seed, workers=args.workers, scenario=scenario,
                      fixed_layout=args.fixed_layout, horizon_s=args.horizon, record=record,
                      labels=bool(reqs))
    payload = result.to_dict()
    estimates = []
    if reqs:
        from pfsm.statcheck import estimate_property

        labels = [e.labels for e in result.episode_results]
        estimates = [estimate_property(r, labels, dt_s=scenario.dt_micro_s, **_sprt_options(args))
                     for r in reqs]
        payload["properties"] = [e.to_dict() for e in estimates]
    if args.log:
        from pfsm.sim.log import write_log

        payload["log"] = str(write_log(result.episode_results, args.log))
    if args.picture:
        from pfsm.sim.picture import save_picture

        payload["picture"] = str(save_picture(result.episode_results, args.picture,
                                              title=f"seed {result.seed}"))
    lines = [
        f"{result.episodes} episode(s) of {result.horizon_s:g} s, seed {result.seed}, "
        f"{result.workers} worker(s)",
        f"cost: mean {result.mean:.4f}, std {result.std:.4f}",
        "costs: " + " ".join(f"{c:.4f}" for c in result.costs),
        f"task completed (black then white) in {result.completed_fraction:.0%} of the episodes",
        f"simulated {result.sim_seconds:g} s in {result.wall_seconds:.2f} s wall "
        f"({result.real_time_factor:.0f}x real time)",
    ]
    for e in estimates:
        lo, hi = e.interval
        tail = "" if e.verdict is None else f", {e.verdict}"
        if e.decided_after is not None and e.verdict != "undecided":
            tail += f" (SPRT after {e.decided_after} episodes)"
        lines.append(f"{e.property}: {e.estimate:.4g}, 95 % [{lo:.4g}, {hi:.4g}]{tail}")
    if args.log:
        lines.append(f"log: {payload['log']}")
    if args.picture:
        lines.append(f"picture: {payload['picture']}")
    emit(args, payload, "\n".join(lines))
    return 0


def _requirements(args: argparse.Namespace, horizon_s: float, dt_s: float):
    from pfsm.requirements import parse_requirement
    from pfsm.statcheck import check_bounded

    out = []
    for text in args.properties:
        req = parse_requirement(text)
        check_bounded(req, horizon_s, dt_s)
        out.append(req)
    return out


def _sprt_options(args: argparse.Namespace) -> dict:
    from pfsm import statcheck

    return {"alpha": statcheck.DEFAULT_ALPHA if args.alpha is None else args.alpha,
            "beta": statcheck.DEFAULT_BETA if args.beta is None else args.beta,
            "delta": statcheck.DEFAULT_DELTA if args.delta is None else args.delta}
