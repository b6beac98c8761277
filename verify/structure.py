"""Every structural finding of an FSM: the FSM-graph checks and the product-chain checks together.

The vocabulary (:class:`~verify.findings.Finding`, kinds, severities) is :mod:`verify.findings`;
the checks are :mod:`verify.fsm_checks` (scope ``"fsm"``: the FSM graph against every consistent
percept, needs only the grammar) and :mod:`verify.chain_checks` (scope ``"chain"``: the
reachable product chain).  :data:`PRODUCERS` names, per kind, the functions that produce it;
:func:`structural_findings` runs them and merges what the two scopes say about one thing.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from pfsm.grammar import Fsm
from verify import chain_checks, fsm_checks
from verify.findings import Finding, sort_findings

__all__ = ["PRODUCERS", "structural_findings"]

#: Kind -> the check functions that produce it (FSM scope first).
PRODUCERS: dict[str, tuple[Callable[..., list[Finding]], ...]] = {
    "unsatisfiable_transition": (fsm_checks.unsatisfiable_transitions,),
    "shadowed_transition": (fsm_checks.shadowed_transitions,),
    "self_loop": (fsm_checks.self_loops,),
    "always_firing": (fsm_checks.always_firing,),
    "unreachable_state": (fsm_checks.unreachable_states, chain_checks.unreachable_states),
    "dead_transition": (chain_checks.dead_transitions,),
    "chattering": (fsm_checks.chattering, chain_checks.unreached_chattering),
    "sink": (fsm_checks.sinks, chain_checks.sinks),
    "task_impossible": (chain_checks.task_impossible,),
    "task_can_fail": (chain_checks.task_can_fail,),
}


def structural_findings(fsm: Fsm, chain: Any = None) -> list[Finding]:
    """Every structural finding of ``fsm``: FSM scope, and chain scope when a chain is given.

    Parameters
    ----------
    fsm : Fsm
        The FSM.
    chain : object, optional
        Any object with ``states`` (n, 4), ``matrix`` (n, n), ``initial`` (n,) and
        ``labels["done"]`` (n,) bool, such as :class:`pfsm.chain.Chain` (whose
        ``fsm_states``, what the FSM reads, are used when it has them)
        (see :func:`verify.chain_checks.chain_findings`).

    Returns
    -------
    list of Finding
        Sorted by :func:`verify.findings.sort_findings`.  A chattering cycle of the FSM graph
        that the chain never reaches drops to information level, with one finding for it.
    """
    found = fsm_checks.fsm_findings(fsm)
    if chain is None:
        return sort_findings(found)
    # the checks ask what the FSM perceives: black seen by its sensors, not by the centre
    read = getattr(chain, "fsm_states", chain.states)
    extra = chain_checks.chain_findings(fsm, read, chain.matrix, chain.initial,
                                        chain.labels["done"])
    unreached = {f.transitions for f in extra if f.kind == "chattering"}
    refined = []
    for f in found:
        if f.kind == "chattering" and f.transitions in unreached:
            refined.append(Finding(f.kind, "info", f.message + " (the robot never gets there: see "
                                   "the product chain)", f.states, f.transitions, f.conditions,
                                   f.percepts, f.scope))
        else:
            refined.append(f)
    extra = [f for f in extra if not (f.kind == "chattering" and f.transitions in unreached)]
    return sort_findings(refined + extra)
