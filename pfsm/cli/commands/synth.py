"""``pfsm synth``: one synthesis run (A1, A2, A3 or A3x), optionally into a run directory."""

from __future__ import annotations

import argparse
import sys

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


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "synth", help="one synthesis run: A1, A2, A3 (the paper's) or A3x (exact discrete part)",
        description="Synthesise an FSM with MDPSO + OCBA. Budgets: --budget N sets the last "
                    "(submicroscopic) stage; --budget STAGE=N (repeatable) sets stages by name "
                    "(full, discrete, screen, continuous). --particles N sets every swarm.")
    p.add_argument("--approach", required=True, metavar="A1|A2|A3|A3x",
                   help="which approach (see docs/synthesis.md)")
    p.add_argument("--preset", default="quick", metavar="quick|paper",
                   help="budgets and swarm sizes: quick (default) or paper (Table III)")
    p.add_argument("--budget", type=_stage_number, action="append", metavar="[STAGE=]N",
                   help="evaluation budget override")
    p.add_argument("--particles", type=_stage_number, action="append", metavar="[STAGE=]N",
                   help="swarm size override")
    p.add_argument("--seed", type=nonnegative_int_arg, default=0, help="run seed (default 0)")
    p.add_argument("--params", metavar="P.json",
                   help="microscopic parameter file (pfsm calibrate -o P.json) for A3/A3x")
    p.add_argument("--out", metavar="DIR", help="run directory (docs/results-format.md)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--workers", type=positive_int_arg, metavar="W",
                   help="local processes for pymunk evaluations (default: one per core)")
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run evaluations on a Dask distributed cluster")
    p.add_argument("--horizon", type=positive_float_arg, metavar="SECONDS",
                   help="episode length (default: the scenario's 120 s)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_shape_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from synth.approaches import run_approach

    res = run_approach(
        args.approach, preset=args.preset, seed=args.seed, out=args.out,
        params_file=args.params, budget=_collect(args.budget),
        particles=_collect(args.particles), workers=args.workers, scheduler=args.scheduler,
        resume=args.resume, progress=not args.no_progress, shape=shape_from_args(args),
        horizon_s=args.horizon, command=["pfsm", *sys.argv[1:]],
    )
    payload = res.to_dict()
    vec = " ".join(f"{v:g}" for v in res.vector)
    evals = ", ".join(f"{n} {lv}" for lv, n in res.evaluations.items() if n)
    lines = [f"{res.approach} ({res.preset}, seed {res.seed}): [{vec}]",
             f"cost {res.cost:.4f} (mean submicroscopic cost as the optimiser saw it)",
             f"evaluations: {evals}; {res.wall_seconds:.1f} s"]
    for s in res.stages:
        lines.append(f"  stage {s['name']} ({s['level']}): {s['evaluations']} evaluations, "
                     f"{s['wall_seconds']:.1f} s")
    if res.run_dir is not None:
        lines.append(f"run directory: {res.run_dir}")
    emit(args, payload, "\n".join(lines))
    return 0
