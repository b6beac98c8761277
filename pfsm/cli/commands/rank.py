"""``pfsm rank``: exact cost of every discrete FSM of the default shape, best first."""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_json_option,
    add_model_options,
    emit,
    horizon_steps_from_args,
    model_choice_from_args,
    model_payload,
    params_from_args,
)


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{value} is negative; allowed: an integer >= 0")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rank", help="exact cost of every discrete FSM of the default shape")
    p.add_argument("--top", type=_count, default=10, metavar="K",
                   help="how many of the best distinct FSMs to print (default 10)")
    p.add_argument("--require", dest="requirements", action="append", default=[], metavar="PCTL",
                   help="list only FSMs whose chain satisfies this requirement, e.g. "
                        "'P>=0.885 [ F<=1201 \"done\" ]' (repeatable)")
    p.add_argument("--robust", action="store_true",
                   help="rank by the worst-case cost over the calibration's uncertainty: on the "
                        "rate model the highest cost over --draws posterior draws of its rates "
                        "(sampled); on Table IV's model (--model paper) over the file's 95 %% "
                        "intervals (sound bounds; with --require, each must hold over them)")
    p.add_argument("--draws", type=_count, default=20, metavar="N",
                   help="with --robust on the rate model: rankings under drawn rates "
                        "(default 20, about 2 s each)")
    add_model_options(p, extrapolate=False)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pfsm.grammar import MANUAL_VECTOR
    from pfsm.rank import rank_all

    params = params_from_args(args)
    T = horizon_steps_from_args(args, params)
    reqs = _requirements(args)
    res = rank_all(params, horizon_steps=T)
    feasible = None
    if reqs:
        from pfsm.constrained import rank_feasible

        feasible = rank_feasible(res, reqs, params)
        feasible.require_feasible()
        top = feasible.top(args.top)
    else:
        top = res.top(args.top)
    robust = None
    if args.robust:
        robust = _robust(args, res, reqs, feasible)
        top = robust.top(args.top)
    manual_rank = res.manual_rank()
    manual_cost = res.cost_of(MANUAL_VECTOR)
    payload = {
        "top": [{"vector": t["vector"], "cost": t["cost"],
                 "equivalent_vectors": t["equivalent_vectors"],
                 **({"values": t["values"]} if feasible is not None and robust is None else {}),
                 **({"worst_cost": t["worst_cost"]} if robust is not None else {})}
                for t in top],
        "manual_rank": manual_rank,
        "manual_cost": manual_cost,
        "vectors": res.n_vectors,
        "distinct": res.n_distinct,
        "horizon_steps": res.horizon_steps,
        "dt_s": res.dt_s,
        "params": res.params_name,
        "wall_seconds": res.wall_seconds,
    }
    keys, model_line = model_payload(args, params)
    payload.update(keys)
    lines = [f"{res.n_vectors} discrete vectors, {res.n_distinct} distinct chains, "
             f"{res.horizon_steps} steps of {res.dt_s:g} s, {res.wall_seconds:.3f} s",
             model_line]
    if feasible is not None:
        payload.update(
            requirements=feasible.best_values(), feasible_distinct=feasible.n_feasible,
            feasible_vectors=feasible.n_feasible_vectors, require_seconds=feasible.wall_seconds,
            wall_seconds=res.wall_seconds + feasible.wall_seconds)
        lines.append(f"requirements ({feasible.wall_seconds:.3f} s on {res.n_distinct} chains): "
                     f"{feasible.n_feasible} distinct chains ({feasible.n_feasible_vectors} "
                     "vectors) satisfy all of")
        for b in feasible.best_values():
            lines.append(f"  {b['property']}   (best value reached {b['best']:.6g})")
    if robust is not None:
        payload.update(robust_examined=robust.examined, robust_seconds=robust.wall_seconds)
        payload["wall_seconds"] += robust.wall_seconds
        path = model_choice_from_args(args).file
        how = (f"the highest cost over {args.draws} posterior draws of the rates of {path} "
               "(sampled, not sound; " if params.model == "rates" else
               f"worst-case cost over the intervals of {path} (sound bounds; ")
        lines.append(f"by {how}{robust.examined} distinct chains examined, "
                     f"{robust.wall_seconds:.2f} s)")
        payload["robust_method"] = ("sampled: posterior draws of the rate model's rates"
                                    if params.model == "rates" else
                                    "sound: interval-DTMC bounds over the file's intervals")
    for i, t in enumerate(top, 1):
        disc = " ".join(str(int(x)) for x in t["vector"][: res.shape.n_discrete])
        extra = ""
        if robust is not None:
            extra = f"  worst {t['worst_cost']:.6f}"
        elif feasible is not None:
            extra = "  " + ", ".join(f"{v:.6g}" for v in t["values"].values())
        lines.append(f"{i:3d}. [{disc}]  cost {t['cost']:.6f}  ({t['equivalent_vectors']} "
                     f"vectors){extra}")
    lines.append(f"manual FSM (Fig. 2): cost {manual_cost:.6f}, rank {manual_rank} of "
                 f"{res.n_vectors} (unconstrained)")
    emit(args, payload, "\n".join(lines))
    return 0


def _requirements(args: argparse.Namespace):
    from pfsm.requirements import parse_requirement

    out = []
    for text in args.requirements:
        out.append(parse_requirement(text))
    return tuple(out)


def _robust(args: argparse.Namespace, res, reqs, feasible):
    from pfsm.errors import InvalidParams, Unsatisfiable
    from pfsm.paramfile import read_param_file
    from pfsm.scenario import load_scenario
    from pfsm.uncertainty import parameter_box, robust_rank

    path = model_choice_from_args(args).file
    if not path:
        raise InvalidParams("--robust needs a calibrated parameter file with an intervals "
                            "block (--params P.json)")
    if res.params_name.startswith("rates:"):
        from pfsm.ratedraws import robust_rank_draws

        if reqs:
            raise InvalidParams("--robust with --require on the rate model: the requirements "
                                "are not drawn; allowed: --robust alone, or add --model paper")
        return robust_rank_draws(res, read_param_file(path), scenario=load_scenario(args.scenario),
                                 k=max(1, args.top), samples=args.draws,
                                 source=f"parameter file {path!r}")
    box = parameter_box(read_param_file(path), scenario=load_scenario(args.scenario),
                        source=f"parameter file {path!r}")
    robust = robust_rank(res, box, reqs, feasible=None if feasible is None else feasible.feasible,
                         k=max(1, args.top))
    if reqs and not robust.robust_feasible.any():
        raise Unsatisfiable(
            f"no FSM of shape {res.shape.as_tuple()} can be shown to satisfy the requirements "
            f"over the whole box of {path} (all {res.n_vectors} discrete vectors checked; "
            f"none of the {feasible.n_feasible} distinct chains that meet them at the nominal "
            "values meets them at its sound worst bound, which may be pessimistic); allowed: "
            "requirements that hold over the calibration's intervals")
    return robust
