"""Draw the import graph of the project's packages from the code (``docs/architecture.md``).

    python tools/import_graph.py            # writes docs/architecture/*.dot and *.svg
    python tools/import_graph.py --check    # exit 1 when a committed drawing is out of date

Two kinds of drawing: ``layers`` (the five packages stacked by layer, ``reports`` on top and
``pfsm`` at the bottom, one arrow per pair of packages labelled with how many module imports
run that way) and one per package (its modules and the imports between them).  The graph comes
from grimp, the library import-linter checks the layer contract with, so the pictures and the
contract read the same imports.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections import Counter
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "architecture"
#: The layers, top first; siblings of one layer share a row.
LAYERS = (("reports",), ("synth",), ("calibrate", "verify"), ("pfsm",))
PACKAGES = tuple(p for layer in LAYERS for p in layer)
COLOURS = {"reports": "#f3e6d4", "synth": "#f4d9df", "calibrate": "#d9eedb",
           "verify": "#e2dcf0", "pfsm": "#d8e4f0"}
_HEAD = ['  graph [fontname="Helvetica", fontsize=11, labelloc=b];',
         '  node [shape=box, style="rounded,filled", fontname="Helvetica"];',
         "  edge [fontname=\"Helvetica\", fontsize=9, arrowsize=0.6];"]


def _imports() -> list[tuple[str, str]]:
    graph = grimp.build_graph(*PACKAGES)
    return sorted((a, b) for a in graph.modules for b in graph.find_modules_directly_imported_by(a))


def _modules() -> list[str]:
    return sorted(grimp.build_graph(*PACKAGES).modules)


def layers_dot(edges: list[tuple[str, str]]) -> str:
    """Packages stacked by layer; arrows labelled with the number of module imports."""
    counts = Counter((a.split(".")[0], b.split(".")[0]) for a, b in edges
                     if a.split(".")[0] != b.split(".")[0])
    lines = ["digraph layers {", *_HEAD,
             '  graph [rankdir=TB, ranksep=0.5, label="package imports (module imports per arrow)'
             ', drawn from the code by tools/import_graph.py"];']
    for layer in LAYERS:
        names = " ".join(f'"{p}"' for p in layer)
        lines.append(f"  {{ rank=same; {names} }}")
    for p in PACKAGES:
        lines.append(f'  "{p}" [fillcolor="{COLOURS[p]}", fontsize=14, width=1.6];')
    for (a, b), n in sorted(counts.items()):
        lines.append(f'  "{a}" -> "{b}" [label=" {n}"];')
    lines.append("}")
    return "\n".join(lines) + "\n"


def package_dot(package: str, modules: list[str], edges: list[tuple[str, str]]) -> str:
    """The modules of ``package`` and the imports between them."""
    mine = [m for m in modules if m.split(".")[0] == package]
    lines = [f'digraph "{package}" {{', *_HEAD,
             f'  graph [rankdir=BT, ranksep=0.35, nodesep=0.2, label="{package}: modules and the '
             'imports between them (an arrow points at what is imported)"];',
             f'  node [fillcolor="{COLOURS[package]}", fontsize=10, height=0.3];']
    for m in mine:
        lines.append(f'  "{m}" [label="{m}"];')
    for a, b in edges:
        if a in mine and b in mine:
            lines.append(f'  "{a}" -> "{b}";')
    lines.append("}")
    return "\n".join(lines) + "\n"


def drawings() -> dict[str, str]:
    """``{file stem: DOT text}`` of every drawing (deterministic: sorted modules and edges)."""
    edges, modules = _imports(), _modules()
    out = {"layers": layers_dot(edges)}
    for p in PACKAGES:
        out[f"modules-{p}"] = package_dot(p, modules, edges)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check the committed drawings")
    args = ap.parse_args(argv)
    stale = []
    for stem, text in drawings().items():
        dot_file = OUT / f"{stem}.dot"
        if args.check:
            if not dot_file.is_file() or dot_file.read_text() != text:
                stale.append(str(dot_file.relative_to(ROOT)))
            continue
        OUT.mkdir(parents=True, exist_ok=True)
        dot_file.write_text(text)
        subprocess.run(["dot", "-Tsvg", str(dot_file), "-o", str(OUT / f"{stem}.svg")], check=True)
    if stale:
        print("out of date: " + ", ".join(stale) + "; run python tools/import_graph.py",
              file=sys.stderr)
        return 1
    if not args.check:
        print(f"wrote {OUT.relative_to(ROOT)}/*.dot and *.svg")
    return 0


if __name__ == "__main__":
    sys.exit(main())
