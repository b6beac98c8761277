"""``pfsm cost``: expected cost of an FSM on the microscopic model (exact or Monte-Carlo)."""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_interval_options,
    add_json_option,
    add_model_options,
    add_vector_argument,
    continuous_text,
    emit,
    fsm_from_args,
    fsm_params_from_args,
    horizon_steps_from_args,
    int_arg,
    interval_from_args,
    model_payload,
)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cost", help="expected cost on the microscopic model (exact or Monte-Carlo)")
    add_vector_argument(p)
    p.add_argument("--method", choices=("exact", "mc"), default="exact",
                   help="exact linear algebra (default) or Monte-Carlo")
    p.add_argument("--runs", type=int_arg, default=10_000, metavar="N",
                   help="Monte-Carlo runs (default 10000)")
    p.add_argument("--seed", type=int_arg, default=None, metavar="S",
                   help="Monte-Carlo seed (default: fresh entropy, printed); with --interval "
                        "the seed of the draws (default 0)")
    add_interval_options(p)
    add_model_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    fsm = fsm_from_args(args)
    spec = fsm_params_from_args(args, fsm)
    params = spec.params
    T = horizon_steps_from_args(args, params)
    if args.method == "exact":
        from pfsm.chain import build_chain
        from pfsm.evaluate import expected_cost

        res = expected_cost(build_chain(fsm, params), T)
        text = (f"expected cost {res.expected_cost:.12g} (exact, {T} steps of {res.dt_s:g} s, "
                f"{res.n_states} states)\nStorm: {res.storm_property} on `pfsm export` / {T}")
    else:
        from pfsm.errors import InvalidParams
        from pfsm.montecarlo import mc_expected_cost

        if args.runs < 2:
            raise InvalidParams(f"--runs {args.runs}; allowed: an integer >= 2 (for a std. error)")
        res = mc_expected_cost(fsm, params, runs=args.runs, horizon_steps=T, rng=args.seed)
        text = (f"expected cost {res.expected_cost:.6f} +- {res.std_error:.6f} (Monte-Carlo, "
                f"{res.runs} runs, seed {res.seed}, {T} steps of {res.dt_s:g} s)")
    payload = res.to_dict()
    payload["vector"] = fsm.vector
    payload["params"] = params.name
    keys, line = model_payload(args, params)
    payload.update(keys)
    text += "\n" + line
    payload["continuous"] = spec.to_dict()
    if continuous_text(spec):
        text += "\n" + continuous_text(spec)
    if args.interval:
        found = interval_from_args(args, fsm, T, params=params)
        payload["interval"] = found.to_dict()
        text += "\n" + found.text()
    emit(args, payload, text)
    return 0
