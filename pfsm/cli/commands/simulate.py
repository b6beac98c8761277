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
    result = simulate(fsm, args.episodes, args.seed, workers=args.workers, scenario=scenario,
                      fixed_layout=args.fixed_layout, horizon_s=args.horizon, record=record)
    payload = result.to_dict()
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
    if args.log:
        lines.append(f"log: {payload['log']}")
    if args.picture:
        lines.append(f"picture: {payload['picture']}")
    emit(args, payload, "\n".join(lines))
    return 0
