"""Options and output shared by the subcommands (the contract is ``docs/cli.md``)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from pfsm.errors import InvalidVector
from pfsm.grammar import DEFAULT_SHAPE, MANUAL_VECTOR, FsmShape, complete, decode
from pfsm.jsonable import to_jsonable

__all__ = [
    "int_arg",
    "float_arg",
    "nonnegative_int_arg",
    "positive_int_arg",
    "positive_float_arg",
    "add_shape_options",
    "add_vector_argument",
    "add_json_option",
    "add_model_options",
    "add_interval_options",
    "interval_from_args",
    "model_choice_from_args",
    "model_payload",
    "params_from_args",
    "fsm_params_from_args",
    "continuous_text",
    "horizon_steps_from_args",
    "CallbackBar",
    "require_paper_model",
    "shape_from_args",
    "vector_from_args",
    "fsm_from_args",
    "emit",
    "progress",
]


def int_arg(text: str) -> int:
    """argparse type: an integer, with a message that quotes what was given."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def float_arg(text: str) -> float:
    """argparse type: a number, with a message that quotes what was given."""
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None


def nonnegative_int_arg(text: str) -> int:
    """argparse type: an integer >= 0."""
    v = int_arg(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"{v} is negative; allowed: an integer >= 0")
    return v


def positive_int_arg(text: str) -> int:
    """argparse type: an integer >= 1."""
    v = int_arg(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} < 1; allowed: an integer >= 1")
    return v


def positive_float_arg(text: str) -> float:
    """argparse type: a finite number > 0."""
    v = float_arg(text)
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{v} is not > 0; allowed: a finite number > 0")
    return v


def add_shape_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("FSM shape")
    g.add_argument("--states", dest="n_states", type=int, default=DEFAULT_SHAPE.n_states,
                   metavar="N_S", help="behaviour slots (default 2)")
    g.add_argument("--conditions", dest="n_conditions", type=int,
                   default=DEFAULT_SHAPE.n_conditions, metavar="N_C",
                   help="conditions per transition (default 2)")
    g.add_argument("--behavior-params", dest="n_behavior_params", type=int,
                   default=DEFAULT_SHAPE.n_behavior_params, metavar="N_BP",
                   help="parameters per behaviour (default 2)")
    g.add_argument("--condition-params", dest="n_condition_params", type=int,
                   default=DEFAULT_SHAPE.n_condition_params, metavar="N_CP",
                   help="parameters per condition (default 1)")


def add_vector_argument(p: argparse.ArgumentParser, *, required: bool = True) -> None:
    p.add_argument("vector", nargs="*", metavar="VECTOR",
                   help='FSM vector, e.g. "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 0.25]"'
                        " (discrete part alone accepted)")
    p.add_argument("--manual", action="store_true", help="use the manual FSM of Fig. 2")
    p.set_defaults(_vector_required=required)
    add_shape_options(p)


def add_model_options(p: argparse.ArgumentParser, *, horizon: bool = True,
                      extrapolate: bool = True) -> None:
    """``--params``, ``--scenario``, (optionally) ``--horizon`` and, for commands that read one
    vector's continuous part, ``--extrapolate``."""
    p.add_argument("--params", metavar="P.json",
                   help="calibrated parameter file (docs/cli.md); default: the embedded "
                        "calibration on the built-in scenario, the paper's prior elsewhere")
    p.add_argument("--model", choices=("rates", "paper"), default=None,
                   help="perceptual model: the parameter file's calibrated rate model (rates; "
                        "the default when the file has one) or Table IV's PFSMs (paper); "
                        "without --params, paper answers on the paper's uncalibrated prior")
    p.add_argument("--scenario", metavar="F", help="scenario file (TOML or JSON)")
    if extrapolate:
        p.add_argument("--extrapolate", action="store_true",
                       help="extrapolate the parameter file's response surfaces also far "
                            "outside their design range, instead of holding such an input at "
                            "the range's edge (either is recorded in the output)")
    if horizon:
        p.add_argument("--horizon", type=float_arg, default=None, metavar="SECONDS",
                       help="horizon T_E in seconds (default: the scenario's, 120 s)")


def add_interval_options(p: argparse.ArgumentParser) -> None:
    """``--interval`` and ``--samples`` (the range over a parameter file's intervals)."""
    p.add_argument("--interval", action="store_true",
                   help="the range over the calibration's uncertainty: on Table IV's model the "
                        "95 %% intervals of the file (sound bounds, attained values and draws), "
                        "on the rate model posterior draws of its rates (sampled)")
    p.add_argument("--samples", type=nonnegative_int_arg, default=200, metavar="N",
                   help="with --interval: parameter sets drawn (default 200)")


def require_paper_model(args: argparse.Namespace, params, what: str) -> None:
    """``what`` (intervals, sweeps) ranges over Table IV's quantities: refuse it on a rate model
    with one line, rather than answer for a model the command does not use."""
    from pfsm.errors import InvalidParams

    if params.model != "paper":
        raise InvalidParams(
            f"{what} range over Table IV's quantities (speeds, delays, probabilities) and the "
            f"parameter file's model here is its calibrated rate model; add --model paper to "
            f"ask them of Table IV's model with the file's numbers"
        )


def interval_from_args(args: argparse.Namespace, fsm, horizon_steps: int, properties=(),
                       params=None):
    """The range of ``fsm``'s answers over the calibration's uncertainty: on Table IV's model
    :func:`pfsm.uncertainty.interval_analysis` (sound bounds over the file's intervals), on the
    rate model :func:`pfsm.ratedraws.rate_draw_analysis` (posterior draws of its rates)."""
    from pfsm.errors import InvalidParams
    from pfsm.paramfile import read_param_file
    from pfsm.scenario import load_scenario

    path = model_choice_from_args(args).file
    if not path:
        raise InvalidParams("--interval needs a calibrated parameter file with an intervals "
                            "block (--params P.json)")
    scenario = load_scenario(getattr(args, "scenario", None))
    seed = 0 if getattr(args, "seed", None) is None else args.seed
    data = read_param_file(path)
    if params is not None and params.model == "rates":
        from pfsm.ratedraws import rate_draw_analysis
        from pfsm.surfaces import load_surfaces

        return rate_draw_analysis(data, fsm, properties, scenario=scenario,
                                  surfaces=load_surfaces(path, scenario=scenario),
                                  horizon_steps=horizon_steps, samples=args.samples, seed=seed,
                                  source=f"parameter file {path!r}",
                                  extrapolate=bool(getattr(args, "extrapolate", False)))
    from pfsm.uncertainty import interval_analysis, parameter_box

    box = parameter_box(data, scenario=scenario, source=f"parameter file {path!r}")
    return interval_analysis(box, fsm, properties, horizon_steps=horizon_steps,
                             samples=args.samples, seed=seed)


def model_choice_from_args(args: argparse.Namespace):
    """The :class:`pfsm.defaults.ModelChoice` of ``--params``, ``--model`` and ``--scenario``:
    the file given, else the embedded calibration on the built-in scenario; chosen once per
    command, and a fall-back to the paper's prior said once on stderr."""
    choice = getattr(args, "_model_choice", None)
    if choice is None:
        from pfsm.defaults import choose_model
        from pfsm.scenario import load_scenario

        choice = choose_model(getattr(args, "params", None),
                              scenario=load_scenario(getattr(args, "scenario", None)),
                              model=getattr(args, "model", None))
        if choice.note:
            print(choice.note, file=sys.stderr)
        args._model_choice = choice
    return choice


def model_payload(args: argparse.Namespace, params) -> tuple[dict[str, Any], str]:
    """The JSON keys ``model`` (the perceptual model: ``rates`` or ``paper``) and
    ``model_source`` (name, file, perception) of an answer, and its readable line."""
    choice = model_choice_from_args(args)
    return ({"model": params.model, "model_source": choice.to_dict(params.model)},
            choice.text(params.model))


def params_from_args(args: argparse.Namespace):
    from pfsm.params import load_params, params_from_scenario
    from pfsm.scenario import load_scenario

    scenario = load_scenario(getattr(args, "scenario", None))
    path = model_choice_from_args(args).file
    if path is None:
        return params_from_scenario(scenario)
    return load_params(path, scenario=scenario, model=getattr(args, "model", None))


def fsm_params_from_args(args: argparse.Namespace, fsm):
    """The microscopic parameters of ``fsm``'s continuous part (:func:`pfsm.surfaces.specialise`):
    ``--params`` with its response surfaces read at the FSM's behaviour parameters and sensing
    distance, its conditions read at their thresholds; a :class:`pfsm.surfaces.Specialised`."""
    from pfsm.scenario import load_scenario
    from pfsm.surfaces import load_surfaces, specialise

    params = params_from_args(args)
    scenario = load_scenario(getattr(args, "scenario", None))
    surf = load_surfaces(model_choice_from_args(args).file, scenario=scenario)
    return specialise(params, surf, fsm, extrapolate=bool(getattr(args, "extrapolate", False)))


def continuous_text(spec) -> str:
    """What a :class:`pfsm.surfaces.Specialised` approximated or extrapolated, in lines."""
    lines = [f"approximation: {a}" for a in spec.approximations]
    lines += [f"extrapolated: {e}" for e in spec.extrapolated]
    return "\n".join(lines)


def horizon_steps_from_args(args: argparse.Namespace, params) -> int:
    """``--horizon`` seconds as microscopic steps of the parameters' ``dt_s``."""
    from pfsm.errors import InvalidHorizon
    from pfsm.horizon import horizon_steps

    h = getattr(args, "horizon", None)
    if h is None:
        return params.horizon_steps
    try:
        return horizon_steps(h, params.dt_s)
    except InvalidHorizon as exc:
        raise InvalidHorizon(f"--horizon: {exc}") from None


def add_json_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def shape_from_args(args: argparse.Namespace) -> FsmShape:
    return FsmShape(args.n_states, args.n_conditions, args.n_behavior_params,
                    args.n_condition_params)


def vector_from_args(args: argparse.Namespace) -> np.ndarray | None:
    shape = shape_from_args(args)
    text = " ".join(args.vector).strip()
    if args.manual and text:
        raise InvalidVector("give either a VECTOR or --manual, not both")
    if args.manual:
        if shape != DEFAULT_SHAPE:
            raise InvalidVector(
                f"--manual is the Fig. 2 FSM of shape {DEFAULT_SHAPE.as_tuple()}, "
                f"not {shape.as_tuple()}"
            )
        return MANUAL_VECTOR.copy()
    if not text:
        if getattr(args, "_vector_required", True):
            raise InvalidVector('no FSM given: pass a VECTOR such as "[1 2 1 0 4 6 3 3]" or --manual')
        return None
    return complete(text, shape)


def fsm_from_args(args: argparse.Namespace):
    v = vector_from_args(args)
    return None if v is None else decode(v, shape_from_args(args))


def emit(args: argparse.Namespace, payload: dict[str, Any], text: str) -> None:
    """Print ``payload`` as one JSON object with ``--json``, else the readable ``text``."""
    if getattr(args, "json", False):
        json.dump(to_jsonable(payload), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(text)


def progress(iterable: Any = None, *, total: int | None = None, desc: str = "",
             disable: bool = False, **kwargs: Any) -> Any:
    """A progress bar on stderr (tqdm); into a log file rather than a terminal, it writes a line
    every 15 s instead of every tick."""
    from tqdm.auto import tqdm

    kwargs.setdefault("mininterval", 0.1 if sys.stderr.isatty() else 15.0)
    return tqdm(iterable, total=total, desc=desc, disable=disable, file=sys.stderr,
                dynamic_ncols=True, **kwargs)


class CallbackBar:
    """A progress callback ``(done, total)`` that draws a bar on stderr (see :func:`progress`)."""

    def __init__(self, desc: str):
        self.desc = desc
        self.bar = None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = progress(total=total, desc=self.desc)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
