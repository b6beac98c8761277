"""Entry point of the ``pfsm`` command.

Subcommands live one per module in :mod:`pfsm.cli.commands`; each module defines
``register(subparsers)`` and the parser it adds carries ``func=handler``.  They are found by
listing that package, so adding a command never edits this file.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from collections.abc import Sequence

from pfsm.errors import PfsmError

__all__ = ["main", "build_parser"]


def build_parser() -> argparse.ArgumentParser:
    from pfsm.cli import commands

    parser = argparse.ArgumentParser(
        prog="pfsm",
        description="Design, evaluate and verify FSM behavioural arbitrators (multi-level models).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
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
    return int(code or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
