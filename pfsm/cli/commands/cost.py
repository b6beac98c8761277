"""``pfsm cost``: expected cost of an FSM on the microscopic model (exact or Monte-Carlo)."""

from __future__ import annotations

import argparse

from pfsm.cli.common import add_json_option, add_vector_argument, emit, float_arg, fsm_from_args, int_arg

__all__ = ["register", "run", "add_model_options", "params_from_args", "horizon_steps_from_args"]


def add_model_options(p: argparse.ArgumentParser, *, horizon: bool = True) -> None:
    """``--params``, ``--scenario`` and (optionally) ``--horizon`` for microscopic commands."""
    p.add_argument("--params", metavar="P.json",
                   help="calibrated parameters (cli.md); default: the scenario's analytic prior")
    p.add_argument("--scenario", metavar="F", help="scenario file (TOML or JSON)")
    if horizon:
        p.add_argument("--horizon", type=float_arg, default=None, metavar="SECONDS",
                       help="horizon T_E in seconds (default: the scenario's, 120 s)")


def params_from_args(args: argparse.Namespace):
    from pfsm.params import load_params
    from pfsm.scenario import load_scenario

    return load_params(args.params, scenario=load_scenario(getattr(args, "scenario", None)))


def horizon_steps_from_args(args: argparse.Namespace, params) -> int:
    """``--horizon`` seconds as microscopic steps of the parameters' ``dt_s``."""
    from pfsm.errors import InvalidHorizon
    from pfsm.horizon import horizon_steps

    h = getattr(args, "horizon", None)
    if h is None:
        return params.horizon_steps
    try:
        return horizon_steps(h, params.dt_s)
    except InvalidHorizon as exc:
        raise InvalidHorizon(f"--horizon: {exc}") from None


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("cost", help="expected cost on the microscopic model (exact or Monte-Carlo)")
    add_vector_argument(p)
    p.add_argument("--method", choices=("exact", "mc"), default="exact",
                   help="exact linear algebra (default) or Monte-Carlo")
    p.add_argument("--runs", type=int_arg, default=10_000, metavar="N",
                   help="Monte-Carlo runs (default 10000)")
    p.add_argument("--seed", type=int_arg, default=None, metavar="S",
                   help="Monte-Carlo seed (default: fresh entropy, printed)")
    add_model_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    fsm = fsm_from_args(args)
    params = params_from_args(args)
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
    emit(args, payload, text)
    return 0
