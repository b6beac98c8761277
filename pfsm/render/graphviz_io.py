"""Writing graphviz graphs by the output's suffix, with a clear error when ``dot`` is missing."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from pfsm.errors import DependencyMissing, PfsmError

__all__ = ["FORMATS", "new_digraph", "save_graph"]

FORMATS = ("svg", "png", "pdf", "dot")


def new_digraph(name: str, **graph_attr: str) -> Any:
    try:
        import graphviz
    except ImportError as exc:  # pragma: no cover - graphviz is a hard dependency
        raise DependencyMissing("the graphviz Python package is not installed") from exc
    g = graphviz.Digraph(name)
    g.attr(**graph_attr)
    return g


def save_graph(graph: Any, path: str | Path) -> Path:
    """Write ``graph`` to ``path``; the suffix (svg, png, pdf, dot) chooses the format."""
    p = Path(path)
    fmt = p.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise PfsmError(
            f"output {str(p)!r}: suffix {p.suffix or '(none)'!r} is not supported; "
            f"allowed: {', '.join('.' + f for f in FORMATS)}"
        )
    p.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "dot":
        p.write_text(graph.source)
        return p
    if shutil.which("dot") is None:
        raise DependencyMissing(
            "graphviz's `dot` program is not on PATH (install the Debian package graphviz, "
            "or write a .dot file instead)"
        )
    p.write_bytes(graph.pipe(format=fmt))
    return p
