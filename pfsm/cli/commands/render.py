"""``pfsm render``: FSM diagrams, perceptual PFSMs and product chains."""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_json_option,
    add_vector_argument,
    emit,
    fsm_from_args,
    model_payload,
    params_from_args,
)
from pfsm.errors import InvalidVector


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help="draw an FSM, a perceptual PFSM or a product chain")
    add_vector_argument(p, required=False)
    p.add_argument("-o", "--output", required=True, metavar="F",
                   help="output file; .svg, .png, .pdf or .dot")
    p.add_argument("--pfsm", choices=("floor", "collision"),
                   help="draw a perceptual PFSM instead of the FSM")
    p.add_argument("--behavior", default="BB", help="behaviour of the PFSM (BB, LF, SP)")
    p.add_argument("--product", action="store_true", help="draw the product chain of the FSM")
    p.add_argument("--params", metavar="P.json",
                   help="microscopic parameter file (default: the embedded calibration)")
    p.add_argument("--model", choices=("rates", "paper"), default=None,
                   help="perceptual model of --product and the numbers of --pfsm: the file's "
                        "rate model or Table IV's (paper; without --params the paper's prior)")
    p.add_argument("--title", help="title above the picture")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    payload: dict = {}
    if args.pfsm:
        from pfsm.render.chain import render_pfsm

        params = params_from_args(args)
        payload = model_payload(args, params)[0]
        path = render_pfsm(args.pfsm, args.behavior, args.output, params)
    else:
        fsm = fsm_from_args(args)
        if fsm is None:
            raise InvalidVector("render needs a VECTOR, --manual, or --pfsm floor|collision")
        if args.product:
            from pfsm.render.chain import render_product

            params = params_from_args(args)
            payload = model_payload(args, params)[0]
            path = render_product(fsm, args.output, params)
        else:
            from pfsm.render import render_fsm

            path = render_fsm(fsm, args.output, title=args.title)
    emit(args, {"path": str(path), **payload}, f"wrote {path}")
    return 0
