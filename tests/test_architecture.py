"""The layers hold and no module imports itself round a circle (``docs/architecture.md``)."""

import subprocess
import sys
from pathlib import Path

import grimp
import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("pfsm", "calibrate", "verify", "synth", "reports")


def import_graph() -> nx.DiGraph:
    """Module -> module imports of the project's packages (every import, lazy ones included)."""
    graph = grimp.build_graph(*PACKAGES)
    G = nx.DiGraph()
    for m in graph.modules:
        G.add_node(m)
        for target in graph.find_modules_directly_imported_by(m):
            G.add_edge(m, target)
    return G


def circles(G: nx.DiGraph) -> list[set[str]]:
    return [c for c in nx.strongly_connected_components(G) if len(c) > 1]


def test_import_linter_contracts_are_kept():
    lint = Path(sys.executable).with_name("lint-imports")
    out = subprocess.run([str(lint), "--no-cache"], cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert "broken" in out.stdout and "0 broken" in out.stdout


def test_no_module_imports_itself_round_a_circle():
    G = import_graph()
    assert G.number_of_nodes() > 50
    assert circles(G) == []


def test_the_circle_finder_finds_circles():
    G = nx.DiGraph([("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])
    assert circles(G) == [{"a", "b", "c"}]


def test_the_bottom_layer_imports_no_upper_package():
    G = import_graph()
    upward = [(a, b) for a, b in G.edges if a.split(".")[0] == "pfsm"
              and b.split(".")[0] in PACKAGES[1:]]
    assert upward == []


def test_the_committed_drawings_are_drawn_from_todays_code():
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "import_graph.py"), "--check"],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_every_module_is_described_in_the_architecture_page():
    page = (ROOT / "docs" / "architecture.md").read_text()
    missing = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            if path.name == "__init__.py" or rel.startswith("pfsm/cli/commands/"):
                continue  # package faces, and the models' subcommands listed as one row
            if rel not in page:
                missing.append(rel)
    assert missing == []
