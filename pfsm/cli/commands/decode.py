"""``pfsm decode VECTOR``: the FSM in words."""

from __future__ import annotations

import argparse

from pfsm.cli.common import add_json_option, add_vector_argument, emit, fsm_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("decode", help="the FSM of a vector, in words")
    add_vector_argument(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    fsm = fsm_from_args(args)
    emit(args, fsm.to_dict(), fsm.describe())
    return 0
