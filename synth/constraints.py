"""Requirements in synthesis: the feasibility rule and the final report of a run's constraints.

A run with requirements (``pfsm synth --require PCTL``) designs among the FSMs whose
**microscopic** model meets every requirement (:mod:`pfsm.requirements`, exact linear algebra on
the product chain of the whole candidate: its continuous part enters through the parameter
file's response surfaces and its conditions' thresholds). How each stage uses them
(``docs/synthesis.md``):

- A3x's exhaustive ranking keeps the feasible distinct chains only (:mod:`pfsm.constrained`);
  when none is feasible the run stops with :class:`~pfsm.errors.Unsatisfiable`;
- every swarm and the screen compare candidates by **Deb's feasibility rule**
  (:func:`deb_key`): a feasible candidate beats an infeasible one, of two infeasible ones the
  smaller total violation wins, of two feasible ones the lower cost;
- after the last stage the final FSM is checked once more: the exact value of each
  requirement, Storm's value of the same property (a cross-check), and its estimate over
  pymunk episodes with a 95 % interval (:func:`pfsm.statcheck.estimate_property`), all in
  :func:`constraint_report`.
"""

from __future__ import annotations

__all__ = ["Requirements", "deb_key", "constraint_report"]

from collections.abc import Sequence

import numpy as np

from pfsm.chain import build_chain
from pfsm.errors import InvalidProperty
from pfsm.grammar import FsmShape, decode
from pfsm.params import MicroParams
from pfsm.requirements import Requirement, evaluate_requirements, parse_requirement


def deb_key(violation: float, cost: float) -> tuple[int, float, float]:
    """Deb's feasibility rule as a sort key: smaller is better.

    Feasible candidates (violation 0) come first, by cost; infeasible ones after them, by
    violation and then by cost.
    """
    if violation > 0:
        return (1, float(violation), float(cost))
    return (0, 0.0, float(cost))


class Requirements:
    """Parsed requirements and their exact evaluation on whole candidates, cached per vector.

    Parameters
    ----------
    texts : sequence of str
        PCTL requirements (:mod:`pfsm.requirements`).
    params : MicroParams
        The run's microscopic parameters.
    shape : FsmShape
    surfaces : pfsm.surfaces.ResponseSurfaces, optional
        The parameter file's surfaces (None: the behaviours read at their defaults).
    """

    def __init__(self, texts: Sequence[str], params: MicroParams, shape: FsmShape,
                 surfaces=None) -> None:
        self.requirements: tuple[Requirement, ...] = tuple(parse_requirement(t) for t in texts)
        self.params = params
        self.shape = shape
        self.surfaces = surfaces
        self._cache: dict[tuple, tuple] = {}

    def chain(self, vector):
        """The product chain of the whole ``vector``: its continuous part read through the
        surfaces and its conditions at their thresholds (:func:`pfsm.surfaces.specialise`),
        so a requirement holds for the vector a run returns, not for its discrete part."""
        from pfsm.surfaces import specialise

        fsm = decode(np.asarray(vector, dtype=float), self.shape)
        return build_chain(fsm, specialise(self.params, self.surfaces, fsm).params)

    @property
    def texts(self) -> list[str]:
        return [r.text for r in self.requirements]

    def __bool__(self) -> bool:
        return bool(self.requirements)

    def results(self, vector) -> tuple:
        """The :class:`~pfsm.requirements.RequirementResult` of each requirement on the chain of
        the full ``vector``."""
        v = np.asarray(vector, dtype=float)
        key = tuple(v.tolist())
        hit = self._cache.get(key)
        if hit is None:
            hit = self._cache[key] = evaluate_requirements(self.requirements, self.chain(v))
        return hit

    def violation(self, vector) -> float:
        """Total violation of the full ``vector`` (0: feasible)."""
        return float(sum(r.violation for r in self.results(vector)))


def constraint_report(vector, reqs: Requirements, *, episodes: Sequence = (), dt_s: float,
                      episode_s: float) -> list[dict]:
    """The ``constraints`` of a result: per requirement its exact, Storm and pymunk values.

    Parameters
    ----------
    vector : the final full FSM vector.
    reqs : Requirements
    episodes : sequence of ``EpisodeLabels``
        The final re-evaluation episodes (simulated with ``labels=True``).
    dt_s : the microscopic step the step bounds count.
    episode_s : the episodes' length (a bound beyond it gives ``submicro: null``).

    Returns
    -------
    list of dict
        ``{property, micro, satisfied, storm, storm_difference, submicro, submicro_estimate,
        submicro_verdict, episodes}`` per requirement (``submicro`` is ``[lo, hi]``, or None
        with ``submicro_note`` saying why).
    """
    from pfsm.statcheck import check_bounded, estimate_property
    from verify.properties import check_properties

    chain = reqs.chain(vector)
    exact = evaluate_requirements(reqs.requirements, chain)
    storm = check_properties(chain, reqs.texts, builtin=False)
    out = []
    for r, e, s in zip(reqs.requirements, exact, storm):
        number = s.storm_number if isinstance(s.value, bool) else float(s.value)
        row = {"property": r.text, "micro": e.value, "satisfied": e.satisfied,
               "storm": number, "storm_difference": s.difference,
               "submicro": None, "submicro_estimate": None, "submicro_verdict": None,
               "episodes": len(episodes)}
        try:
            check_bounded(r, episode_s, dt_s)
            if episodes:
                est = estimate_property(r, list(episodes), dt_s=dt_s)
                row.update(submicro=list(est.interval), submicro_estimate=est.estimate,
                           submicro_verdict=est.verdict)
        except InvalidProperty as exc:
            row["submicro_note"] = str(exc)
        out.append(row)
    return out
