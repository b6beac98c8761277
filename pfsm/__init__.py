"""pfsm: automatic design and verification of FSM behavioural arbitrators.

The ``pfsm`` package holds the models (FSM grammar, scenario, perceptual PFSMs, product
chain, exact and Monte-Carlo evaluation, the pymunk simulator) and the command line.
It never imports ``calibrate``, ``synth``, ``verify`` or ``reports``; the command line is
the one place that wires them together.
"""

__version__ = "0.1.0"
