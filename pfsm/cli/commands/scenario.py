"""``pfsm scenario show``: base and derived scenario quantities (Table V)."""

from __future__ import annotations

import argparse

from pfsm.cli.common import add_json_option, emit
from pfsm.scenario import DERIVED, load_scenario


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenario", help="scenario quantities (Table V)")
    ssub = p.add_subparsers(dest="scenario_command", metavar="ACTION")
    ssub.required = True
    show = ssub.add_parser("show", help="base and derived quantities")
    show.add_argument("--scenario", metavar="F", help="scenario file (TOML or JSON)")
    add_json_option(show)
    show.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    values = scenario.derived()
    lines = [f"scenario {scenario.name!r}", "base:"]
    for k, v in scenario.base().items():
        lines.append(f"  {k:22s} {v}")
    lines.append("derived (value | paper's Table V):")
    for q in DERIVED:
        paper = "" if q.paper_value is None else f"{q.paper_value:g}"
        lines.append(f"  {q.name:14s} = {q.formula:45s} {values[q.name]:9.4f} {q.unit:4s} | {paper}")
    payload = {
        "base": scenario.base(),
        "derived": values,
        "paper_values": {q.name: q.paper_value for q in DERIVED},
        "formulas": {q.name: q.formula for q in DERIVED},
        "units": {q.name: q.unit for q in DERIVED},
        "horizon_steps": scenario.horizon_steps,
    }
    emit(args, payload, "\n".join(lines))
    return 0
