"""Entry point of the ``pfsm`` command.

Every subcommand is an entry point of the group ``pfsm.commands`` (``pyproject.toml``): a
function ``register(subparsers)`` whose parser carries ``func=handler``.  Each package registers
its own commands (``pfsm`` the models', ``calibrate``, ``verify``, ``synth`` and ``reports``
theirs), so this module never imports a package above ``pfsm`` and a new package adds a command
without editing it.  The contract of every command is ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from importlib import metadata

from pfsm.errors import PfsmError

__all__ = ["COMMAND_GROUP", "main", "build_parser", "command_registrars"]

COMMAND_GROUP = "pfsm.commands"


def command_registrars() -> dict[str, Callable[[argparse._SubParsersAction], None]]:
    """``{command name: register function}`` of every installed command, sorted by name."""
    found: dict[str, Callable] = {}
    for ep in sorted(metadata.entry_points(group=COMMAND_GROUP), key=lambda e: e.name):
        if ep.name in found:  # two distributions claim one name: the first (by name) wins
            continue
        found[ep.name] = ep.load()
    if not found:
        raise RuntimeError(
            f"no '{COMMAND_GROUP}' entry points are installed: install the project "
            "(`make env` or `pip install -e .`) so that its commands are registered"
        )
    return found


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pfsm",
        description="Design, evaluate and verify FSM behavioural arbitrators (multi-level models).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for register in command_registrars().values():
        register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except PfsmError as exc:
        print(f"pfsm {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. `pfsm decode --json | head`
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"pfsm {args.command}: interrupted", file=sys.stderr)
        return 130
    except OSError as exc:  # a file the command read or wrote outside the project's own checks
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"pfsm {args.command}: error: cannot use{where}: {exc.strerror or exc}",
              file=sys.stderr)
        return 2
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
