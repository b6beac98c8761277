"""``pfsm export``: the product DTMC of an FSM for Storm (DRN) or PRISM."""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_json_option,
    add_model_options,
    add_vector_argument,
    continuous_text,
    emit,
    fsm_from_args,
    fsm_params_from_args,
    horizon_steps_from_args,
    model_payload,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="the product DTMC as Storm DRN or a PRISM model")
    add_vector_argument(p)
    p.add_argument("--format", choices=("drn", "prism"), default="drn",
                   help="drn (Storm's explicit format, default) or prism (PRISM language)")
    p.add_argument("-o", "--output", required=True, metavar="F", help="file to write")
    add_model_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pfsm.chain import build_chain
    from pfsm.export import export_chain

    fsm = fsm_from_args(args)
    spec = fsm_params_from_args(args, fsm)
    params = spec.params
    T = horizon_steps_from_args(args, params)
    res = export_chain(build_chain(fsm, params), args.output, args.format, horizon_steps=T)
    text = (f"wrote {res.path} ({res.format}, {res.states} states, {res.transitions} transitions)"
            f"\ncheck with Storm: {res.storm_property}  (= expected cost x {T})")
    keys, line = model_payload(args, params)
    text += "\n" + line
    if continuous_text(spec):
        text += "\n" + continuous_text(spec)
    emit(args, {**res.to_dict(), **keys, "continuous": spec.to_dict()}, text)
    return 0
