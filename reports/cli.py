"""The command line of the ``reports`` package: ``pfsm report`` and ``pfsm run`` (the main job).

Both are registered through the ``pfsm.commands`` entry-point group (``pyproject.toml``); the
contract is ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pfsm.cli.common import add_json_option, emit
from synth.cli import add_campaign_options, settings_from_args

__all__ = ["register_report", "register_run"]


def register_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write the HTML comparison report of a campaign directory")
    p.add_argument("results_dir", metavar="DIR", help="campaign directory (pfsm campaign --out DIR)")
    p.add_argument("-o", "--output", default="report.html", metavar="F",
                   help="output HTML file (default report.html)")
    add_json_option(p)
    p.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    from reports import write_report

    result = write_report(args.results_dir, args.output)
    text = [f"wrote {result.path} ({result.bytes / 1e6:.1f} MB, {len(result.figures)} figures)"]
    if result.missing:
        text.append("missing from the campaign (said in the report):")
        text += [f"  - {m}" for m in result.missing]
    emit(args, {"path": str(result.path), "bytes": result.bytes, "figures": list(result.figures),
                "missing": list(result.missing), "approaches": list(result.approaches)},
         "\n".join(text))
    return 0


def register_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the main job: a quick campaign and its HTML report")
    add_campaign_options(p, default_out="out/campaign", default_approaches=("A3x", "A3", "A1", "A4"))
    p.add_argument("-o", "--report", default=None, metavar="F.html",
                   help="report file (default: report.html beside the campaign directory)")
    add_json_option(p)
    p.set_defaults(func=run_main_job)


def run_main_job(args: argparse.Namespace) -> int:
    """The main job: a quick campaign (A3x, A3 and A1, the baseline of the savings, with the
    manual FSM as reference) on the built-in scenario, re-evaluated in pymunk, and its report."""
    from reports import write_report
    from synth import run_campaign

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
