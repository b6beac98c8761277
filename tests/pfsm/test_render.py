"""FSM diagrams: structure of the graph and files by suffix."""

from __future__ import annotations

import shutil

import pytest

from pfsm.errors import PfsmError
from pfsm.grammar import MANUAL_FSM, FsmShape, decode
from pfsm.render import fsm_graph, render_fsm

needs_dot = pytest.mark.skipif(shutil.which("dot") is None, reason="graphviz dot not installed")


def test_fig2_graph_structure():
    src = fsm_graph(MANUAL_FSM).source
    assert "s0 [label=\"0: BB" in src and "doublecircle" in src
    assert src.count("doublecircle") == 1
    assert "s0 -> s1" in src and "s1 -> s0" in src
    assert "no obstacles in range (0.25)" in src
    assert "above black floor at any time so far (0.35)" in src
    assert "aggr. 0.5" in src and "dist. thr. 0.25" in src


def test_other_shapes_draw_every_transition():
    shape = FsmShape(3, 1, 2, 1)
    v = [1, 2, 3, 1, 2, 0, 2, 0, 1, 1, 2, 3, 4, 5, 6] + [0.5] * 6 + [0.1] * 6
    src = fsm_graph(decode(v, shape)).source
    assert src.count("->") == 6 + 1  # six transitions and the start arrow


@needs_dot
@pytest.mark.parametrize("suffix,magic", [(".svg", b"<?xml"), (".png", b"\x89PNG"),
                                          (".pdf", b"%PDF"), (".dot", b"digraph")])
def test_files_by_suffix(tmp_path, suffix, magic):
    p = render_fsm(MANUAL_FSM, tmp_path / f"fig2{suffix}")
    assert p.read_bytes().startswith(magic)


def test_unknown_suffix(tmp_path):
    with pytest.raises(PfsmError, match="suffix"):
        render_fsm(MANUAL_FSM, tmp_path / "fig2.gif")


@needs_dot
def test_jupyter_svg():
    assert "<svg" in MANUAL_FSM._repr_svg_()
