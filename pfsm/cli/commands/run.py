"""``pfsm run``: the main job on the built-in default scenario.

Until the campaign and report land, it does the part of the pipeline that exists: decode the
manual FSM of Fig. 2, draw it, and show the scenario it runs in.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from pfsm.cli.common import add_json_option, emit
from pfsm.grammar import MANUAL_FSM
from pfsm.render import render_fsm
from pfsm.scenario import DEFAULT_SCENARIO


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the main job on the built-in default scenario")
    p.add_argument("--out", default="out", help="output folder (default ./out)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fsm_json = out / "manual_fsm.json"
    fsm_json.write_text(json.dumps(MANUAL_FSM.to_dict(), indent=2) + "\n")
    picture = render_fsm(MANUAL_FSM, out / "manual_fsm.svg", title="manual FSM (Fig. 2)")
    derived = DEFAULT_SCENARIO.derived()
    text = "\n".join([
        MANUAL_FSM.describe(),
        f"scenario: {DEFAULT_SCENARIO.arena_width_m} x {DEFAULT_SCENARIO.arena_height_m} m, "
        f"P_i_BF = {derived['P_i_BF']:.3f}, P_i_WF = {derived['P_i_WF']:.3f}, "
        f"horizon {DEFAULT_SCENARIO.horizon_steps} steps",
        f"wrote {fsm_json} and {picture}",
    ])
    emit(args, {"report": None, "outputs": [str(fsm_json), str(picture)]}, text)
    return 0
