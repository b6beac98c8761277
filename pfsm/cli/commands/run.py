"""``pfsm run``: the main job — a quick campaign on the built-in default scenario, and its report.

A3x, A3 and A1 (the baseline the savings are measured against) with the manual FSM as the
reference, two repetitions each, re-evaluated in pymunk; the report is written beside the
campaign directory. About six minutes on two cores; running it again reuses finished work.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pfsm.cli.commands.campaign import add_campaign_options, settings_from_args
from pfsm.cli.common import add_json_option, emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the main job: a quick campaign and its HTML report")
    add_campaign_options(p, default_out="out/campaign", default_approaches=("A3x", "A3", "A1"))
    p.add_argument("-o", "--report", default=None, metavar="F.html",
                   help="report file (default: report.html beside the campaign directory)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from reports.html import write_report
    from synth.campaign import run_campaign

    t0 = time.perf_counter()
    out = Path(args.out)
    report = Path(args.report) if args.report else out.parent / "report.html"
    print(f"pfsm run: quick campaign into {out} (resumes finished work) ...", file=sys.stderr)
    result = run_campaign(out, settings_from_args(args), workers=args.workers,
                          scheduler=args.scheduler, progress=not args.quiet,
                          command=["pfsm", "run", *sys.argv[2:]])
    path = write_report(out, report).path
    wall = time.perf_counter() - t0
    emit(args, {"report": str(path), "results_dir": str(out), "wall_seconds": wall},
         f"{result.message}\nreport written to {path} ({wall:.0f} s in all)")
    return 0
