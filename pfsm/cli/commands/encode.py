"""``pfsm encode FSM.json``: the inverse of ``decode --json``."""

from __future__ import annotations

import argparse
import json
import sys

from pfsm.cli.common import add_json_option, emit
from pfsm.errors import InvalidVector
from pfsm.files import read_text
from pfsm.grammar import fsm_from_dict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("encode", help="the vector of an FSM given as `decode --json` prints it")
    p.add_argument("fsm_json", metavar="FSM.json", help="file, or - for standard input")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.fsm_json == "-":
        try:
            text = sys.stdin.read()
        except UnicodeDecodeError:
            raise InvalidVector("standard input is not UTF-8 text; allowed: the JSON of "
                                "`pfsm decode --json`") from None
    else:
        text = read_text(args.fsm_json, what="FSM file", error=InvalidVector)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InvalidVector(f"{args.fsm_json!r} is not JSON: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidVector(f"{args.fsm_json!r} must hold one JSON object")
    fsm = fsm_from_dict(data)
    vec = fsm.to_dict()["vector"]
    emit(args, {"vector": vec}, "[" + " ".join(f"{v:g}" for v in vec) + "]")
    return 0
