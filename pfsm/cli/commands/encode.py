"""``pfsm encode FSM.json``: the inverse of ``decode --json``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pfsm.cli.common import add_json_option, emit
from pfsm.errors import InvalidVector
from pfsm.grammar import fsm_from_dict


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("encode", help="the vector of an FSM given as `decode --json` prints it")
    p.add_argument("fsm_json", metavar="FSM.json", help="file, or - for standard input")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    try:
        text = sys.stdin.read() if args.fsm_json == "-" else Path(args.fsm_json).read_text()
    except OSError as exc:
        raise InvalidVector(f"cannot read {args.fsm_json!r}: {exc.strerror}") from None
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
