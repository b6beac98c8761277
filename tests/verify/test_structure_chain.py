"""Chain-scope structural findings, on FSMs made to show them and on the Fig. 2 FSM."""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.evaluate import completion
from pfsm.grammar import MANUAL_FSM, FsmShape, complete, decode
from pfsm.params import params_from_scenario
from pfsm.percepts import CONDITION_TABLE
from pfsm.scenario import DEFAULT_SCENARIO
from tests.pfsm.helpers import random_fsm
from verify.findings import max_severity
from verify.structure import structural_findings

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def fsm(discrete: str):
    return decode(complete(discrete))


def findings(f):
    return structural_findings(f, build_chain(f, PRIOR))


def of_kind(found, kind, scope=None):
    return [x for x in found if x.kind == kind and (scope is None or x.scope == scope)]


def test_fig2_has_no_finding_above_information():
    found = findings(MANUAL_FSM)
    assert max_severity(found) in (None, "info")
    assert not of_kind(found, "task_impossible") and not of_kind(found, "task_can_fail")


def test_task_impossible_when_the_robot_stops_on_grey():
    # BB, then stop as soon as it is on grey floor; stop never moves, so white is never reached
    found = findings(fsm("1 3 1 0 1 1 2 2"))
    (t,) = of_kind(found, "task_impossible")
    assert t.severity == "error" and t.scope == "chain"
    # the stop state can be left in the FSM graph (on white floor) but not in the chain
    (s,) = of_kind(found, "sink", "chain")
    assert s.states == (1,) and s.severity == "error"
    (d,) = of_kind(found, "dead_transition")
    assert d.transitions == (1,) and "white floor" in d.message


def test_task_possible_fsms_have_no_task_impossible():
    for v in ("1 1 1 0 0 0 0 0", "1 2 1 0 4 6 3 3", "2 1 1 0 6 6 2 2"):
        assert not of_kind(findings(fsm(v)), "task_impossible"), v


def test_unreachable_in_the_chain_but_not_in_the_graph():
    # stop first; it would hand over to BB on white floor after black, which it never perceives
    f = fsm("3 1 1 0 2 6 2 2")
    graph_only = of_kind(structural_findings(f), "unreachable_state")
    assert graph_only == []
    found = findings(f)
    (u,) = of_kind(found, "unreachable_state", "chain")
    assert u.states == (1,) and u.transitions == (0,)
    # its chattering (0 <-> 1 on white after black) never happens, so it drops to information
    (c,) = of_kind(found, "chattering")
    assert c.severity == "info"


def test_chattering_the_chain_reaches_stays_a_warning():
    # BB <-> LF on "always": the robot flips every step on every percept it perceives
    (c,) = of_kind(findings(fsm("1 2 1 0 0 0 0 0")), "chattering")
    assert c.severity == "warning"


def test_dead_transition_only_where_the_percept_is_never_seen():
    # stop entered on grey floor never perceives black floor: its way out is dead
    found = findings(fsm("1 3 1 0 1 4 5 5"))
    (d,) = of_kind(found, "dead_transition")
    assert d.transitions == (1,) and d.severity == "warning"
    assert not of_kind(findings(MANUAL_FSM), "dead_transition")


def test_task_can_fail():
    # light following from white floor before black never leaves white (footnote ii)
    found = findings(fsm("2 2 1 0 0 0 0 0"))
    (t,) = of_kind(found, "task_can_fail")
    assert t.severity == "warning" and set(t.states) == {0, 1}
    assert not of_kind(findings(fsm("1 1 1 0 0 0 0 0")), "task_can_fail")


def test_stop_after_done_is_fine_in_the_chain_too():
    found = findings(fsm("1 3 1 0 6 2 1 2"))
    assert max_severity(x for x in found if x.kind != "unsatisfiable_transition") == "info"
    assert not of_kind(found, "task_impossible") and not of_kind(found, "task_can_fail")


# --------------------------------------------------------------------------- cross-checks


def _fired_transitions(f, chain):
    """Transitions that fire on some edge of the reachable chain, by brute force."""
    fired = set()
    P = chain.P
    for i, (q, *_p) in enumerate(chain.states):
        for j in np.flatnonzero(P[i] > 0):
            _q2, f2, c2, m2 = chain.states[j]
            for tr in f.transitions_from(int(q)):
                if all(CONDITION_TABLE[g.id, f2, c2, m2] for g in tr.conditions):
                    fired.add(tr.index)
                    break
    for q, f0, c0, m0 in chain.states[chain.initial > 0]:
        for tr in f.transitions_from(f.initial_state):
            if all(CONDITION_TABLE[g.id, f0, c0, m0] for g in tr.conditions):
                if tr.destination == q:
                    fired.add(tr.index)
                break
    return fired


@pytest.mark.parametrize("seed", range(4))
def test_chain_findings_agree_with_linear_algebra_and_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    shape = FsmShape(3, 2, 2, 1) if seed % 2 else FsmShape()
    for _ in range(40):
        f = random_fsm(rng, shape)
        chain = build_chain(f, PRIOR)
        found = structural_findings(f, chain)
        reach = completion(chain, 10).reach_probability
        impossible = bool(of_kind(found, "task_impossible"))
        can_fail = bool(of_kind(found, "task_can_fail"))
        assert impossible == (not chain.labels["done"].any())
        if impossible:
            assert reach == 0.0
        elif can_fail:
            assert reach < 1.0 - 1e-12
        else:
            assert reach > 1.0 - 1e-9
        present = set(chain.states[:, 0].tolist())
        unreachable = {x.states[0] for x in of_kind(found, "unreachable_state")}
        assert unreachable == set(range(shape.n_states)) - present
        fired = _fired_transitions(f, chain)
        dead = {x.transitions[0] for x in of_kind(found, "dead_transition")}
        for tr in f.transitions:
            if tr.destination != tr.source and tr.source in present:
                never = tr.index not in fired
                flagged_elsewhere = any(
                    x.transitions[:1] == (tr.index,)
                    for x in of_kind(found, "unsatisfiable_transition")
                    + of_kind(found, "shadowed_transition"))
                assert never == (tr.index in dead or flagged_elsewhere), tr.index


def test_initial_state_left_at_the_first_evaluation():
    # BB hands over to stop whenever nothing is in range, which every start is
    found = findings(fsm("1 3 1 0 4 4 1 2"))
    (u,) = of_kind(found, "unreachable_state", "chain")
    assert u.states == (0,) and "first evaluation" in u.message and u.transitions == (0,)
    assert of_kind(found, "task_impossible")


def test_every_kind_has_named_producers_that_make_only_that_kind():
    from verify.chain_checks import chain_view
    from verify.findings import KINDS
    from verify.fsm_checks import fsm_view
    from verify.structure import PRODUCERS

    assert list(PRODUCERS) == list(KINDS)
    rng = np.random.default_rng(8)
    seen = set()
    for shape in (FsmShape(), FsmShape(3, 2, 2, 1)):
        for _ in range(80):
            f = random_fsm(rng, shape)
            c = build_chain(f, PRIOR)
            views = {"verify.fsm_checks": fsm_view(f),
                     "verify.chain_checks": chain_view(f, c.states, c.matrix, c.initial,
                                                       c.labels["done"])}
            for kind, producers in PRODUCERS.items():
                for produce in producers:
                    made = produce(views[produce.__module__])
                    assert {x.kind for x in made} <= {kind}, produce.__name__
                    seen |= {x.kind for x in made}
    assert seen == set(KINDS)
