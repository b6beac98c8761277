"""Graph pictures with graphviz: FSMs (Fig. 2), perceptual PFSMs and product chains.

This package alone talks to graphviz; the import is lazy so that the models never need it.
"""

from pfsm.render.fsm import fsm_graph, render_fsm
from pfsm.render.graphviz_io import save_graph

__all__ = ["fsm_graph", "render_fsm", "save_graph"]
