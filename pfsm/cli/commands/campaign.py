"""``pfsm campaign``: every approach repeated, re-evaluated in pymunk, resumable."""

from __future__ import annotations

import argparse
import sys

from pfsm.cli.common import add_json_option, emit


def add_campaign_options(p: argparse.ArgumentParser, *, default_out: str | None = None,
                         default_approaches: tuple[str, ...] = ("A1", "A2", "A3", "A3x")) -> None:
    p.add_argument("--out", required=default_out is None, default=default_out, metavar="DIR",
                   help="campaign directory (an existing one with the same options is resumed)")
    p.add_argument("--preset", default="quick", help="quick or paper (Table III budgets)")
    p.add_argument("--repetitions", type=int, default=2, metavar="N",
                   help="runs per approach (paper: 20; default 2)")
    p.add_argument("--approaches", nargs="+", default=list(default_approaches), metavar="A",
                   help=f"approaches to run, of A1 A2 A3 A3x (default {' '.join(default_approaches)})")
    p.add_argument("--seed", type=int, default=0, help="root seed of the campaign")
    p.add_argument("--reeval-episodes", type=int, default=20, metavar="N",
                   help="pymunk episodes per final candidate and variant (paper: 20)")
    p.add_argument("--fixed-episodes", type=int, default=20, metavar="N",
                   help="episodes of each best candidate on the fixed layout (Fig. 5)")
    p.add_argument("--params", metavar="P.json", help="microscopic parameter file (calibration)")
    p.add_argument("--horizon", type=float, metavar="SECONDS",
                   help="episode length (default: the scenario's 120 s)")
    p.add_argument("--workers", type=int, metavar="W", help="local processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="all approaches, repeated and re-evaluated (Figs. 4-7)")
    add_campaign_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def settings_from_args(args: argparse.Namespace):
    from synth.campaign import CampaignSettings

    return CampaignSettings(
        preset=args.preset, repetitions=args.repetitions, approaches=tuple(args.approaches),
        seed=args.seed, reeval_episodes=args.reeval_episodes,
        fixed_layout_episodes=args.fixed_episodes, params_file=args.params,
        horizon_s=args.horizon,
    )


def run(args: argparse.Namespace) -> int:
    from synth.campaign import run_campaign

    result = run_campaign(args.out, settings_from_args(args), workers=args.workers,
                          scheduler=args.scheduler, progress=not args.quiet,
                          command=["pfsm", *sys.argv[1:]])
    emit(args, {"results_dir": str(result.results_dir), **result.to_dict()},
         f"{result.message}\nresults in {result.results_dir}")
    return 0
