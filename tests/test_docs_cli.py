"""``docs/cli.md`` is the command-line contract; these tests keep it true.

Convention of the page: every command with a handler or options of its own has a section headed
``### pfsm <command> [<action>]``, running to the next heading of level 1 to 3.  In it:

- an options table (header ``| option | ...``) lists in its first column, in backticks, every
  option string and positional of that parser (``-h``/``--help`` excepted), and nothing else;
- a keys table (header ``| key | when | ...``) lists the ``--json`` keys as paths (``a.b`` for a
  nested key, ``a[]`` for every element of a list) and when they appear (``always``, or the
  option that brings them, e.g. ``--method mc``).
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Iterator
from pathlib import Path

import pytest

from pfsm.cli.main import build_parser, main

DOC = Path(__file__).resolve().parent.parent / "docs" / "cli.md"
_HEADING = re.compile(r"^(#{1,3}) (.*?)\s*$")
_TICKED = re.compile(r"`([^`]+)`")


# --------------------------------------------------------------------------- the page


def sections(text: str) -> dict[str, str]:
    """``{"cost": text, "calibrate convert": text, ...}`` of the ``### pfsm ...`` sections."""
    out: dict[str, str] = {}
    name, lines = None, []
    for line in text.splitlines():
        m = _HEADING.match(line)
        if m:
            if name is not None:
                out[name] = "\n".join(lines)
            title = m.group(2)
            name = title[len("pfsm "):] if m.group(1) == "###" and title.startswith("pfsm ") else None
            if name is not None:
                assert name not in out, f"docs/cli.md: two sections '### pfsm {name}'"
            lines = []
        elif name is not None:
            lines.append(line)
    if name is not None:
        out[name] = "\n".join(lines)
    return out


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip().strip("|"))]


def tables(section: str) -> Iterator[tuple[list[str], list[list[str]]]]:
    """Every Markdown table of a section: its header cells and its body rows' cells."""
    block: list[str] = []
    for line in [*section.splitlines(), ""]:
        if line.lstrip().startswith("|"):
            block.append(line)
            continue
        if len(block) >= 2:
            yield _cells(block[0]), [_cells(r) for r in block[2:]]
        block = []


def documented_options(section: str) -> set[str]:
    """Backticked words in the first column of the section's options tables."""
    return {word for header, rows in tables(section) if header[0] == "option"
            for row in rows for word in _TICKED.findall(row[0])}


def documented_keys(section: str) -> list[tuple[str, str]]:
    """``(path, when)`` of every row of the section's keys tables."""
    return [(path, row[1]) for header, rows in tables(section) if header[:2] == ["key", "when"]
            for row in rows for path in _TICKED.findall(row[0])]


# --------------------------------------------------------------------------- the parser


def commands(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()
             ) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """``("cost", parser)``, ``("calibrate convert", parser)``, ...: every subparser, recursively."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield " ".join((*path, name)), sub
                yield from commands(sub, (*path, name))


def _arguments(parser: argparse.ArgumentParser) -> Iterator[argparse.Action]:
    for action in parser._actions:
        if not isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            yield action


def option_strings(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in _arguments(parser) for s in a.option_strings}


def positionals(parser: argparse.ArgumentParser) -> set[str]:
    return {str(a.metavar or a.dest) for a in _arguments(parser) if not a.option_strings}


def needs_section(parser: argparse.ArgumentParser) -> bool:
    """A parser that runs something or has arguments of its own (``scenario`` has neither)."""
    return parser.get_default("func") is not None or any(True for _ in _arguments(parser))


def problems(parser: argparse.ArgumentParser, text: str) -> list[str]:
    """Everything ``docs/cli.md`` fails to say about ``parser`` (empty when it is complete)."""
    secs = sections(text)
    found: list[str] = []
    names = set()
    for name, sub in commands(parser):
        names.add(name)
        if not needs_section(sub):
            continue
        if name not in secs:
            found.append(f"no section '### pfsm {name}'")
            continue
        listed = documented_options(secs[name])
        real = option_strings(sub) | positionals(sub)
        found += [f"pfsm {name}: {s} is not in its options table" for s in sorted(real - listed)]
        found += [f"pfsm {name}: the options table lists {s}, which the parser does not have"
                  for s in sorted(listed - real)]
    found += [f"section '### pfsm {s}' names no command" for s in sorted(set(secs) - names)]
    return found


# --------------------------------------------------------------------------- flags and names


@pytest.fixture(scope="module")
def doc() -> str:
    return DOC.read_text(encoding="utf-8")


def test_every_command_and_flag_is_documented_in_its_section(doc):
    assert problems(build_parser(), doc) == []


def test_every_command_name_appears(doc):
    secs = sections(doc)
    for name, _ in commands(build_parser()):
        assert any(s == name or s.startswith(name + " ") for s in secs), name


def test_an_undocumented_flag_is_caught(doc):
    parser = build_parser()
    subs = dict(commands(parser))
    subs["cost"].add_argument("--not-in-the-docs", action="store_true")
    subs["calibrate convert"].add_argument("-Z", type=int)
    new = set(problems(parser, doc)) - set(problems(build_parser(), doc))
    assert new == {"pfsm cost: --not-in-the-docs is not in its options table",
                   "pfsm calibrate convert: -Z is not in its options table"}


# --------------------------------------------------------------------------- JSON keys


def _resolve(obj, path: str) -> list[str]:
    """The parts of ``path`` missing from ``obj`` (``a.b``: nested key, ``a[]``: every element)."""
    head, _, rest = path.partition(".")
    many = head.endswith("[]")
    name = head[:-2] if many else head
    if not isinstance(obj, dict) or name not in obj:
        return [path]
    items = obj[name] if many else [obj[name]]
    if many and not (isinstance(items, list) and items):
        return [f"{path} (not a non-empty list)"]
    return [m for item in items for m in (_resolve(item, rest) if rest else [])]


def _json_of(capsys, *argv: str) -> dict:
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


CASES = [
    ("decode", None, ["decode", "--manual"]),
    ("cost", "--method exact", ["cost", "--manual"]),
    ("cost", "--method mc", ["cost", "--manual", "--method", "mc", "--runs", "200", "--seed", "1"]),
    ("export", None, ["export", "--manual", "-o", "{tmp}/fig2.drn"]),
    ("rank", None, ["rank", "--top", "3"]),
    ("scenario show", None, ["scenario", "show"]),
]


@pytest.mark.parametrize("section, mode, argv", CASES, ids=[f"{s} {m or ''}".strip() for s, m, _ in CASES])
def test_documented_json_keys_are_the_output(doc, capsys, tmp_path, section, mode, argv):
    rows = documented_keys(sections(doc)[section])
    assert rows, f"no keys table in '### pfsm {section}'"
    paths = [p for p, when in rows if when == "always" or (mode is not None and mode in when)]
    out = _json_of(capsys, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    top = {p.split(".")[0].removesuffix("[]") for p in paths}
    assert set(out) == top, f"pfsm {section} {mode or ''}: output keys differ from docs/cli.md"
    assert [m for p in paths for m in _resolve(out, p)] == []


# --------------------------------------------------------------------------- exit statuses


@pytest.mark.parametrize("argv", [
    ["decode", "[1 2 1 0 4 6 3 9]"],
    ["cost", "--manual", "--method", "mc", "--runs", "1"],
])
def test_a_user_error_is_status_2_and_one_line(capsys, argv):
    assert main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith(f"pfsm {argv[0]}: error: ")
