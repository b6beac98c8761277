"""``pfsm report DIR -o report.html``: the self-contained HTML comparison report of a campaign."""

from __future__ import annotations

import argparse

from pfsm.cli.common import add_json_option, emit


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="write the HTML comparison report of a campaign directory")
    p.add_argument("results_dir", metavar="DIR", help="campaign directory (pfsm campaign --out DIR)")
    p.add_argument("-o", "--output", default="report.html", metavar="F",
                   help="output HTML file (default report.html)")
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # The command line is the one place that wires pfsm to the reports package.
    from reports.html import write_report

    result = write_report(args.results_dir, args.output)
    text = [f"wrote {result.path} ({result.bytes / 1e6:.1f} MB, {len(result.figures)} figures)"]
    if result.missing:
        text.append("missing from the campaign (said in the report):")
        text += [f"  - {m}" for m in result.missing]
    emit(args, {"path": str(result.path), "bytes": result.bytes, "figures": list(result.figures),
                "missing": list(result.missing), "approaches": list(result.approaches)},
         "\n".join(text))
    return 0
