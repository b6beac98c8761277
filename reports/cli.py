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


#: The main job's defaults of its model-fidelity options (measured to keep ``pfsm run`` under
#: nine minutes on a 2-core machine; docs/cli.md).
CALIBRATION_EPISODES = 20
VALIDATION_PANEL = 12
VALIDATION_EPISODES = 30


def register_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="the main job: calibration, a quick campaign on it, its "
                                   "model fidelity and its HTML report")
    add_campaign_options(p, default_out="out/campaign", default_approaches=("A3x", "A3", "A1", "A4"))
    p.add_argument("-o", "--report", default=None, metavar="F.html",
                   help="report file (default: report.html beside the campaign directory)")
    g = p.add_argument_group("calibration (skipped with --params P.json)")
    g.add_argument("--calibration-episodes", type=int, default=None, metavar="N",
                   help="calibrate from pymunk with N episodes per calibration controller "
                        f"(default {CALIBRATION_EPISODES})")
    g.add_argument("--log", dest="logs", action="append", default=[], metavar="L",
                   help="calibrate from this log instead of pymunk (CSV or Parquet; repeatable)")
    g.add_argument("--arena", metavar="A.json", help="with --log: one arena file for every run")
    g.add_argument("--model", default=None, metavar="rates|paper",
                   help="perceptual model to calibrate: the rate model (default) or Table IV's "
                        "quantities only")
    g.add_argument("--fallback", action="store_true",
                   help="where the logs cannot support a rate-model estimate, take Table IV's "
                        "instead of stopping")
    f = p.add_argument_group("model fidelity")
    f.add_argument("--validation-panel", type=int, default=VALIDATION_PANEL, metavar="N",
                   help=f"random FSMs of the validation panel (default {VALIDATION_PANEL})")
    f.add_argument("--validation-episodes", type=int, default=VALIDATION_EPISODES, metavar="E",
                   help=f"pymunk episodes per validation FSM (default {VALIDATION_EPISODES})")
    add_json_option(p)
    p.set_defaults(func=run_main_job)


def calibration_from_args(args: argparse.Namespace):
    """The main job's :class:`synth.fidelity.CalibrationSettings`, or None with ``--params``.

    Raises
    ------
    SynthesisError
        For options that contradict each other (one line, exit status 2).
    """
    from pfsm.errors import InvalidLog, SynthesisError
    from synth.fidelity import CalibrationSettings

    if args.params:
        given = [name for name, v in (("--log", args.logs), ("--arena", args.arena),
                                      ("--calibration-episodes", args.calibration_episodes),
                                      ("--model", args.model), ("--fallback", args.fallback))
                 if v not in (None, [], False)]
        if given:
            raise SynthesisError(f"--params P.json skips the calibration, so {given[0]} has no "
                                 "effect; give either --params or calibration options")
        return None
    model = args.model or "rates"
    if args.logs:
        if args.calibration_episodes is not None:
            raise SynthesisError("--calibration-episodes is for a calibration from pymunk; "
                                 "with --log the logs are calibrated")
        for log in args.logs:  # before any work, as every other option is checked
            if not Path(log).is_file():
                raise InvalidLog(f"log file {log!r} does not exist")
        return CalibrationSettings(source="logs", logs=tuple(args.logs), arena=args.arena,
                                   model=model, fallback=args.fallback)
    if args.arena is not None:
        raise SynthesisError("--arena A.json goes with --log L (the logs' arena)")
    episodes = CALIBRATION_EPISODES if args.calibration_episodes is None \
        else args.calibration_episodes
    return CalibrationSettings(source="pymunk", episodes=episodes, model=model,
                               fallback=args.fallback)


def run_main_job(args: argparse.Namespace) -> int:
    """The main job: the calibration (from pymunk, from logs, or the file given), a quick
    campaign designed on it (A3x, A3 and A1, the baseline of the savings, with the manual FSM
    as reference) on the built-in scenario, re-evaluated in pymunk, the model's fidelity, and
    the report."""
    from dataclasses import replace

    from reports import write_report
    from synth import run_campaign
    from synth.fidelity import FidelitySettings

    t0 = time.perf_counter()
    out = Path(args.out)
    report = Path(args.report) if args.report else out.parent / "report.html"
    calibration = calibration_from_args(args)
    fidelity = FidelitySettings(panel=args.validation_panel, episodes=args.validation_episodes)
    settings = replace(settings_from_args(args), calibration=calibration)
    what = ("the file given" if calibration is None else
            f"{calibration.episodes} pymunk episodes per controller" if calibration.source
            == "pymunk" else f"{len(calibration.logs)} log(s)")
    print(f"pfsm run: calibration ({what}), quick campaign, model fidelity into {out} "
          "(resumes finished work) ...", file=sys.stderr)
    result = run_campaign(out, settings, workers=args.workers,
                          scheduler=args.scheduler, progress=not args.quiet,
                          command=["pfsm", "run", *sys.argv[2:]], fidelity=fidelity)
    path = write_report(out, report).path
    wall = time.perf_counter() - t0
    lines = [result.message]
    fid = result.fidelity or {}
    val = fid.get("validation")
    if val:
        lines.append(f"model fidelity ({fid.get('model')} model): Spearman "
                     f"{_num(val.get('spearman'))}, MAE {_num(val.get('mae'))} (noise floor "
                     f"{_num(val.get('mae_noise_floor'))}) over {val.get('fsms')} FSMs")
    for label, g in (fid.get("gaps") or {}).items():
        lines.append(f"  {label}: micro {_num(g.get('micro_cost'))}, pymunk "
                     f"{_num(g.get('sim_mean'))}, gap {_num(g.get('gap'), '+.3f')}")
    lines.append(f"report written to {path} ({wall:.0f} s in all)")
    emit(args, {"report": str(path), "results_dir": str(out), "wall_seconds": wall,
                "params_file": result.params_file,
                "calibration": result.calibration, "fidelity": result.fidelity},
         "\n".join(lines))
    return 0


def _num(x, fmt: str = ".3f") -> str:
    return "-" if x is None else f"{x:{fmt}}"
