"""The command line of the ``verify`` package: ``pfsm verify``.

Registered through the ``pfsm.commands`` entry-point group (``pyproject.toml``); the contract
is ``docs/cli.md``.
"""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_json_option,
    add_model_options,
    add_vector_argument,
    emit,
    fsm_from_args,
    horizon_steps_from_args,
    params_from_args,
)

__all__ = ["register", "run"]


def _top(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"{k}; allowed: an integer >= 1")
    return k


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="structural checks and probabilistic model checking (Storm) of an FSM",
        description="Structural findings on the FSM and its product chain, built-in PCTL "
                    "properties checked by Storm next to the project's exact numbers, user "
                    "properties, and (--sensitivity) the exact derivatives of the cost and the "
                    "completion probability with respect to every microscopic parameter. "
                    "Labels: done, black_seen, collision, init; reward model: cost. Step bounds "
                    "count from the auxiliary start state: F<=1201 covers 120 s of 0.1 s steps.",
    )
    add_vector_argument(p)
    p.add_argument("--property", dest="properties", action="append", default=[], metavar="PCTL",
                   help="a PCTL property to check, e.g. 'P>=0.9 [ F<=1201 \"done\" ]' (repeatable)")
    p.add_argument("--sensitivity", action="store_true",
                   help="exact derivatives of the cost and completion probability, largest first")
    p.add_argument("--top", type=_top, default=10, metavar="K",
                   help="sensitivities shown in the text summary (default 10; --json has all)")
    add_model_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from verify import verify_fsm

    fsm = fsm_from_args(args)
    params = params_from_args(args)
    T = horizon_steps_from_args(args, params)
    result = verify_fsm(fsm, params, properties=args.properties, sensitivity=args.sensitivity,
                        horizon_steps=T)
    emit(args, result.to_dict(), result.summary(top=args.top))
    return 0
