"""The command line of the ``synth`` package: ``pfsm synth`` (one synthesis run) and ``pfsm campaign``.

Both are registered through the ``pfsm.commands`` entry-point group (``pyproject.toml``); the
contract is ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["register_synth", "register_campaign", "add_campaign_options", "add_require_option",
           "settings_from_args", "constraint_lines"]

from pfsm.cli.common import (
    add_json_option,
    add_shape_options,
    emit,
    nonnegative_int_arg,
    positive_float_arg,
    positive_int_arg,
    shape_from_args,
)


def _stage_number(text: str) -> tuple[str | None, int]:
    """``N`` or ``STAGE=N``."""
    name, sep, value = text.rpartition("=")
    try:
        n = int(value)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an integer N or STAGE=N (e.g. 500 or continuous=500)") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: {n} < 1; allowed: an integer >= 1")
    return (name if sep else None), n


def _collect(values):
    """A list of ``(stage, N)`` into the int-or-mapping override of ``run_approach``."""
    if not values:
        return None
    plain = [n for s, n in values if s is None]
    named = {s: n for s, n in values if s is not None}
    if plain and named:
        from pfsm.errors import SynthesisError

        raise SynthesisError("give either one number N or STAGE=N entries, not both")
    if plain:
        return plain[-1]
    return named


def register_synth(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth", help="one synthesis run: A1, A2, A3 (the paper's), A3x (exact discrete part) or "
                      "A4 (the whole vector on the exact calibrated model)",
        description="Synthesise an FSM with MDPSO + OCBA. Budgets: --budget N sets the last "
                    "(submicroscopic) stage; --budget STAGE=N (repeatable) sets stages by name "
                    "(full, discrete, screen, continuous). --particles N sets every swarm.")
    p.add_argument("--approach", required=True, metavar="A1|A2|A3|A3x|A4",
                   help="which approach (see docs/synthesis.md)")
    p.add_argument("--preset", default="quick", metavar="quick|paper",
                   help="budgets and swarm sizes: quick (default) or paper (Table III)")
    p.add_argument("--budget", type=_stage_number, action="append", metavar="[STAGE=]N",
                   help="evaluation budget override")
    p.add_argument("--particles", type=_stage_number, action="append", metavar="[STAGE=]N",
                   help="swarm size override")
    p.add_argument("--seed", type=nonnegative_int_arg, default=0, help="run seed (default 0)")
    p.add_argument("--params", metavar="P.json",
                   help="microscopic parameter file (pfsm calibrate -o P.json) for A3, A3x and "
                        "A4 (default: the embedded calibration on the built-in scenario)")
    add_paper_model_option(p)
    p.add_argument("--out", metavar="DIR", help="run directory (docs/results-format.md)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--workers", type=positive_int_arg, metavar="W",
                   help="local processes for pymunk evaluations (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run evaluations on a Dask distributed cluster")
    p.add_argument("--horizon", type=positive_float_arg, metavar="SECONDS",
                   help="episode length (default: the scenario's 120 s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_require_option(p)
    p.add_argument("--final-episodes", type=nonnegative_int_arg, default=None, metavar="N",
                   help="pymunk episodes of the returned design on seeds the search never used: "
                        "the reported cost and its 95 %% interval (default: 40 for quick, 100 "
                        "for paper; 0: report the search's own estimate)")
    p.add_argument("--require-episodes", type=positive_int_arg, default=20, metavar="N",
                   help="with --require: pymunk episodes of the final FSM that estimate each "
                        "requirement (default 20)")
    add_shape_options(p)
    add_json_option(p)
    p.set_defaults(func=run_synth)


def add_require_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--require", dest="requirements", action="append", default=[], metavar="PCTL",
                   help="design among the FSMs whose microscopic model satisfies this "
                        "requirement, e.g. 'P>=0.885 [ F<=1201 \"done\" ]' (repeatable)")


def add_paper_model_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", dest="design_model", choices=("paper",), default=None,
                   help="paper: design on the paper's uncalibrated Table IV prior instead of the "
                        "embedded calibration (takes no --params)")


def _paper_params(args: argparse.Namespace):
    """``--model paper``: the prior of the built-in scenario, refused beside ``--params``."""
    if getattr(args, "design_model", None) != "paper":
        return None
    from pfsm.errors import SynthesisError
    from pfsm.params import params_from_scenario
    from pfsm.scenario import DEFAULT_SCENARIO

    if args.params:
        raise SynthesisError("--model paper is the paper's prior; it takes no --params")
    return params_from_scenario(DEFAULT_SCENARIO)


def _model_choice(args: argparse.Namespace):
    """The microscopic model a run designed on, as :mod:`pfsm.defaults` chose it."""
    from pfsm.defaults import choose_model
    from pfsm.scenario import DEFAULT_SCENARIO

    return choose_model(args.params, scenario=DEFAULT_SCENARIO,
                        model=getattr(args, "design_model", None))


def run_synth(args: argparse.Namespace) -> int:
    from synth import run_approach

    res = run_approach(
        args.approach, preset=args.preset, seed=args.seed, out=args.out,
        params=_paper_params(args),
        params_file=args.params, budget=_collect(args.budget),
        particles=_collect(args.particles), workers=args.workers, scheduler=args.scheduler,
        resume=args.resume, progress=not args.no_progress, shape=shape_from_args(args),
        horizon_s=args.horizon, command=["pfsm", *sys.argv[1:]],
        requirements=args.requirements, require_episodes=args.require_episodes,
        final_episodes=args.final_episodes,
    )
    payload = res.to_dict()
    choice = _model_choice(args)
    perception = "paper" if choice.file is None else "rates"
    payload["model_source"] = choice.to_dict(perception)
    vec = " ".join(f"{v:g}" for v in res.vector)
    evals = ", ".join(f"{n} {lv}" for lv, n in res.evaluations.items() if n)
    if res.cost_interval is not None:
        lo, hi = res.cost_interval
        cost_line = (f"cost {res.cost:.4f} [{lo:.4f}, {hi:.4f}] (pymunk, {res.final_episodes} "
                     f"fresh episodes, 95 % interval); the search's own estimate "
                     f"{res.search_cost:.4f}")
    else:
        cost_line = f"cost {res.cost:.4f} (mean submicroscopic cost as the optimiser saw it)"
    lines = [f"{res.approach} ({res.preset}, seed {res.seed}): [{vec}]", cost_line,
             f"evaluations: {evals}; {res.wall_seconds:.1f} s"]
    for s in res.stages:
        lines.append(f"  stage {s['name']} ({s['level']}): {s['evaluations']} evaluations, "
                     f"{s['wall_seconds']:.1f} s")
    if res.approach != "A1" and res.approach != "A2":
        lines.append(choice.text(perception))
    lines += constraint_lines(res.constraints)
    if res.run_dir is not None:
        lines.append(f"run directory: {res.run_dir}")
    emit(args, payload, "\n".join(lines))
    return 0


def constraint_lines(constraints) -> list[str]:
    """The requirements of a result in words: exact, Storm and pymunk."""
    out = []
    for c in constraints:
        sub = c.get("submicro")
        where = (f"pymunk {c['submicro_estimate']:.4g} [{sub[0]:.4g}, {sub[1]:.4g}] over "
                 f"{c['episodes']} episodes, {c.get('submicro_verdict') or 'no verdict'}"
                 if sub else "pymunk: " + c.get("submicro_note", "-"))
        mark = "met" if c["satisfied"] else "NOT met"
        out.append(f"  {c['property']}: {mark} on the microscopic model ({c['micro']:.6g}; "
                   f"Storm {c['storm']:.6g}); {where}")
    if out:
        out.insert(0, "requirements of the final FSM:")
    return out


def add_campaign_options(p: argparse.ArgumentParser, *, default_out: str | None = None,
                         default_approaches: tuple[str, ...] = ("A1", "A2", "A3", "A3x", "A4")
                         ) -> None:
    p.add_argument("--out", required=default_out is None, default=default_out, metavar="DIR",
                   help="campaign directory (an existing one with the same options is resumed)")
    p.add_argument("--preset", default="quick", help="quick or paper (Table III budgets)")
    p.add_argument("--repetitions", type=int, default=2, metavar="N",
                   help="runs per approach (paper: 20; default 2)")
    p.add_argument("--approaches", nargs="+", default=list(default_approaches), metavar="A",
                   help=f"approaches to run, of A1 A2 A3 A3x A4 (default "
                        f"{' '.join(default_approaches)})")
    p.add_argument("--seed", type=int, default=0, help="root seed of the campaign")
    p.add_argument("--reeval-episodes", type=int, default=20, metavar="N",
                   help="pymunk episodes per final candidate and variant (paper: 20)")
    p.add_argument("--fixed-episodes", type=int, default=20, metavar="N",
                   help="episodes of each best candidate on the fixed layout (Fig. 5)")
    p.add_argument("--params", metavar="P.json",
                   help="microscopic parameter file (default: the embedded calibration)")
    p.add_argument("--horizon", type=float, metavar="SECONDS",
                   help="episode length (default: the scenario's 120 s)")
    p.add_argument("--workers", type=positive_int_arg, metavar="W",
                   help="local processes (default: one per core)")
    p.add_argument("--scheduler", metavar="ADDR", help="Dask scheduler, tcp://HOST:PORT")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_require_option(p)


def register_campaign(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="all approaches, repeated and re-evaluated (Figs. 4-7)")
    add_campaign_options(p)
    add_paper_model_option(p)
    add_json_option(p)
    p.set_defaults(func=run_campaign_command)


def settings_from_args(args: argparse.Namespace):
    from synth import CampaignSettings

    return CampaignSettings(
        preset=args.preset, repetitions=args.repetitions, approaches=tuple(args.approaches),
        seed=args.seed, reeval_episodes=args.reeval_episodes,
        fixed_layout_episodes=args.fixed_episodes, params_file=args.params,
        horizon_s=args.horizon, requirements=tuple(args.requirements),
        model=getattr(args, "design_model", None),
    )


def run_campaign_command(args: argparse.Namespace) -> int:
    from synth import run_campaign

    result = run_campaign(args.out, settings_from_args(args), workers=args.workers,
                          scheduler=args.scheduler, progress=not args.quiet,
                          command=["pfsm", *sys.argv[1:]])
    emit(args, {"results_dir": str(result.results_dir), **result.to_dict()},
         f"{result.message}\nresults in {result.results_dir}")
    return 0
