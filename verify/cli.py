"""The command line of the ``verify`` package: ``pfsm verify``.

Registered through the ``pfsm.commands`` entry-point group (``pyproject.toml``); the contract
is ``docs/cli.md``.
"""

from __future__ import annotations

import argparse

from pfsm.cli.common import (
    add_interval_options,
    add_json_option,
    add_model_options,
    add_vector_argument,
    continuous_text,
    emit,
    fsm_from_args,
    fsm_params_from_args,
    horizon_steps_from_args,
    interval_from_args,
    model_choice_from_args,
    model_payload,
    nonnegative_int_arg,
    params_from_args,
)

__all__ = ["register", "run"]


def _top(text: str) -> int:
    try:
        k = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if k < 1:
        raise argparse.ArgumentTypeError(f"{k}; allowed: an integer >= 1")
    return k


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "verify",
        help="structural checks and probabilistic model checking (Storm) of an FSM",
        description="Structural findings on the FSM and its product chain, built-in PCTL "
                    "properties checked by Storm next to the project's exact numbers, user "
                    "properties, and (--sensitivity) the exact derivatives of the cost and the "
                    "completion probability with respect to every microscopic parameter. "
                    "Labels: done, black_seen, collision, init; reward model: cost. Step bounds "
                    "count from the auxiliary start state: F<=1201 covers 120 s of 0.1 s steps.",
    )
    add_vector_argument(p)
    p.add_argument("--property", dest="properties", action="append", default=[], metavar="PCTL",
                   help="a PCTL property to check, e.g. 'P>=0.9 [ F<=1201 \"done\" ]' (repeatable)")
    p.add_argument("--sensitivity", action="store_true",
                   help="exact derivatives of the cost and completion probability, largest first")
    p.add_argument("--top", type=_top, default=10, metavar="K",
                   help="sensitivities shown in the text summary (default 10; --json has all)")
    # --states is the shape option (N_S) of every command taking a vector
    p.add_argument("--per-state", action="store_true",
                   help="the value of each property from every product state (table, --json, "
                        "or CSV with -o)")
    p.add_argument("--witness", metavar="LABEL",
                   help="the most probable paths from the start to the first state carrying "
                        "LABEL (done, black_seen, collision)")
    p.add_argument("--paths", type=_top, default=1, metavar="K",
                   help="with --witness: how many paths (default 1)")
    p.add_argument("--avoid", metavar="LABEL",
                   help="with --witness: paths that do not pass through a state carrying LABEL")
    p.add_argument("--sweep", metavar="NAME=START:STOP:N",
                   help="the cost and the properties at N values of one parameter of the "
                        "parameter file, e.g. speeds.LF=0.1:0.3:9")
    p.add_argument("-o", "--output", metavar="F",
                   help="write the --sweep table (.csv) or plot (.png, .svg, .pdf), or the "
                        "--per-state table (.csv)")
    add_interval_options(p)
    p.add_argument("--seed", type=nonnegative_int_arg, default=0, metavar="S",
                   help="with --interval: seed of the draws (default 0)")
    add_model_options(p)
    add_json_option(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pfsm.errors import InvalidOutput, InvalidProperty
    from verify import verify_fsm

    fsm = fsm_from_args(args)
    reading = fsm_params_from_args(args, fsm)
    params = reading.params
    T = horizon_steps_from_args(args, params)
    if (args.paths != 1 or args.avoid) and not args.witness:
        raise InvalidProperty("--paths and --avoid go with --witness LABEL")
    if args.output and not (args.sweep or args.per_state):
        raise InvalidOutput("-o needs --sweep (a .csv table or a .png, .svg, .pdf plot) or "
                            "--per-state (a .csv table)")
    spec = swept = None
    if args.sweep:  # first: a bad name or value stops before the verification
        from pfsm.paramfile import read_param_file
        from pfsm.scenario import load_scenario
        from verify.sweep import is_input, parse_sweep, sweep, sweep_input

        spec = parse_sweep(args.sweep)
        path = model_choice_from_args(args).file
        if is_input(spec.name):
            from pfsm.surfaces import load_surfaces

            swept = sweep_input(fsm, spec, params=params_from_args(args),
                                surfaces=load_surfaces(path, scenario=load_scenario(args.scenario)),
                                properties=args.properties, horizon_steps=T,
                                extrapolate=bool(args.extrapolate))
        else:
            if params.model != "paper":
                raise InvalidProperty(
                    f"--sweep {spec.name}: a file number of Table IV's model, and the model "
                    "here is the calibrated rate model; sweep an input of the vector (a_BB, "
                    "d_BB, a_LF, p_range), or add --model paper")
            data = read_param_file(path) if path else None
            swept = sweep(fsm, spec, scenario=load_scenario(args.scenario), data=data,
                          properties=args.properties, horizon_steps=T)
    result = verify_fsm(fsm, params, properties=args.properties, sensitivity=args.sensitivity,
                        horizon_steps=T)
    payload = result.to_dict()
    payload["continuous"] = reading.to_dict()
    keys, model_line = model_payload(args, params)
    payload.update(keys)
    text = [result.summary(top=args.top), model_line]
    if continuous_text(reading):
        text.append(continuous_text(reading))
    if args.sensitivity:
        grad = _continuous_gradient(args, fsm, T)
        if grad is not None:
            payload["sensitivity"]["continuous"] = grad.to_dict()
            text += ["derivatives of the cost with respect to the continuous part (exact):"]
            text += [f"  position {j} ({name} = {grad.inputs[name]:g}): {grad.d_vector[j]:+.6g}"
                     for j, name in sorted(grad.positions.items())]
    table_props = list(args.properties) or [f'P=? [ F<={T + 1} "done" ]']
    if args.per_state or args.witness:
        from pfsm.chain import build_chain

        chain = build_chain(fsm, params)
    if args.per_state:
        from verify.states import state_table

        table = state_table(chain, fsm, table_props)
        payload["per_state"] = table.to_dicts()
        payload["per_state_storm_difference"] = table.storm_difference
        text += ["", table.text()]
        if args.output and not args.sweep:
            payload["output"] = str(_write_table(args.output, table.csv_text()))
    if args.witness:
        from verify.witness import witness_paths

        found = witness_paths(chain, fsm, args.witness, paths=args.paths, avoid=args.avoid)
        payload["witness"] = found.to_dict()
        payload["witnesses"] = [p.to_dict() for p in found.paths]
        text += ["", found.text()]
    if swept is not None:
        res = swept
        payload["sweep"] = [dict(r) for r in res.rows]
        payload["sweep_parameter"] = {"name": spec.name, "nominal": res.nominal,
                                      "start": spec.start, "stop": spec.stop,
                                      "values": spec.count}
        text += ["", res.text()]
        if args.output:
            suffix = args.output.rsplit(".", 1)[-1].lower() if "." in args.output else ""
            if suffix == "csv":
                payload["output"] = str(_write_table(args.output, res.csv_text()))
            elif suffix in ("png", "svg", "pdf"):
                payload["output"] = str(res.save_plot(args.output))
            else:
                raise InvalidOutput(f"-o {args.output!r}: the sweep is written as .csv, .png, "
                                    ".svg or .pdf")
    if args.interval:
        found = interval_from_args(args, fsm, T, table_props, params=params)
        payload["interval"] = found.to_dict()
        text += ["", found.text()]
    if "output" in payload:
        text.append(f"wrote {payload['output']}")
    emit(args, payload, "\n".join(text))
    return 0


def _continuous_gradient(args: argparse.Namespace, fsm, T: int):
    """``dJ/dx`` of the continuous part when the parameter file has surfaces and a rate model."""
    from pfsm.scenario import load_scenario
    from pfsm.surfaces import load_surfaces
    from verify.continuous import continuous_gradient

    path = model_choice_from_args(args).file
    if not path:
        return None
    surf = load_surfaces(path, scenario=load_scenario(args.scenario))
    anchor = params_from_args(args)
    if surf is None or anchor.rates is None:
        return None
    return continuous_gradient(fsm, anchor, surf, horizon_steps=T,
                               extrapolate=bool(args.extrapolate))


def _write_table(path: str, text: str):
    from pfsm.errors import InvalidOutput
    from pfsm.files import atomic_write_text

    if not path.lower().endswith(".csv"):
        raise InvalidOutput(f"-o {path!r}: the per-state table is written as .csv")
    return atomic_write_text(path, text, what="table")
