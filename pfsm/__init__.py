"""pfsm: automatic design and verification of FSM behavioural arbitrators.

The ``pfsm`` package is the bottom layer: the FSM grammar, the scenario, the perceptual PFSMs,
the product chain with its exact and Monte-Carlo evaluation, the pymunk simulator and the
pictures.  It imports none of the packages built on it (``calibrate``, ``verify``, ``synth``,
``reports``; ``docs/architecture.md``).  Its main verbs are here, in the way ``networkx`` gives
its algorithms::

    import pfsm

    fsm = pfsm.decode("[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 0.25]")
    params = pfsm.params_from_scenario(pfsm.DEFAULT_SCENARIO)
    chain = pfsm.build_chain(fsm, params)
    pfsm.expected_cost(chain).expected_cost      # exact cost of eq. 1 on the chain

Names are imported on first use, so ``import pfsm`` stays cheap.
"""

from pfsm import render as _render  # noqa: F401  (installs the notebook drawing of an Fsm)
from pfsm.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    # the grammar (eq. 2, Tables I and II)
    "decode": "pfsm.grammar",
    "encode": "pfsm.grammar",
    "complete": "pfsm.grammar",
    "parse_vector": "pfsm.grammar",
    "canonical": "pfsm.grammar",
    "Fsm": "pfsm.grammar",
    "FsmShape": "pfsm.grammar",
    "DEFAULT_SHAPE": "pfsm.grammar",
    "BEHAVIORS": "pfsm.grammar",
    "CONDITIONS": "pfsm.grammar",
    "MANUAL_FSM": "pfsm.grammar",
    "MANUAL_VECTOR": "pfsm.grammar",
    # the scenario and the microscopic parameters
    "Scenario": "pfsm.scenario",
    "DEFAULT_SCENARIO": "pfsm.scenario",
    "load_scenario": "pfsm.scenario",
    "MicroParams": "pfsm.params",
    "params_from_scenario": "pfsm.params",
    "load_params": "pfsm.params",
    # the microscopic model
    "Chain": "pfsm.chain",
    "build_chain": "pfsm.chain",
    "check_chain": "pfsm.chain",
    "expected_cost": "pfsm.evaluate",
    "expected_costs": "pfsm.evaluate",
    "completion": "pfsm.evaluate",
    "CostResult": "pfsm.evaluate",
    "mc_expected_cost": "pfsm.montecarlo",
    "rank_all": "pfsm.rank",
    "RankResult": "pfsm.rank",
    "export_chain": "pfsm.export",
    # requirements (PCTL), exactly on the chain and statistically on episodes
    "parse_requirement": "pfsm.requirements",
    "evaluate_requirement": "pfsm.requirements",
    "rank_feasible": "pfsm.constrained",
    "estimate_property": "pfsm.statcheck",
    "parameter_box": "pfsm.uncertainty",
    "interval_analysis": "pfsm.uncertainty",
    # pictures
    "render_fsm": "pfsm.render",
    "fsm_graph": "pfsm.render",
    # the submicroscopic model (pymunk)
    "simulate": "pfsm.sim.simulate",
    "SimulationResult": "pfsm.sim.simulate",
    "run_episode": "pfsm.sim.episode",
    # errors
    "PfsmError": "pfsm.errors",
}
__all__ = ["__version__", *_EXPORTS]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
