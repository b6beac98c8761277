"""FSM-scope structural findings: each made to appear by a small FSM and absent from another."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.grammar import DEFAULT_SHAPE, MANUAL_FSM, FsmShape, complete, decode
from pfsm.percepts import BF, CONDITION_TABLE, NO, WF, percepts
from verify.findings import KINDS, SEVERITIES, Finding, max_severity
from verify.fsm_checks import firing_table, fsm_findings

S3 = FsmShape(3, 2, 2, 1)


def fsm(discrete: str, shape: FsmShape = DEFAULT_SHAPE):
    return decode(complete(discrete, shape), shape)


def kinds(findings):
    return {f.kind for f in findings}


def of_kind(findings, kind):
    return [f for f in findings if f.kind == kind]


# --------------------------------------------------------------------------- Fig. 2


def test_manual_fsm_has_no_fsm_finding():
    assert fsm_findings(MANUAL_FSM) == []


def test_manual_fsm_firing_table_matches_fig2():
    table = firing_table(MANUAL_FSM)
    for i, (_f, c, m) in enumerate(table.percepts):
        in_range = c != NO
        # state 0 (BB) -> 1 (LF) when no obstacle and black seen; 1 -> 0 when obstacle in range
        assert table.next_state[0, i] == (1 if (not in_range and m == 1) else 0)
        assert table.next_state[1, i] == (0 if in_range else 1)


# --------------------------------------------------------------------------- each finding


def test_unsatisfiable_transition_names_the_conflicting_conditions():
    found = fsm_findings(fsm("1 2 1 0 1 2 3 3"))  # t0: grey AND white floor
    (u,) = of_kind(found, "unsatisfiable_transition")
    assert u.transitions == (0,) and u.conditions == (1, 2) and u.severity == "warning"
    assert "grey floor" in u.message and "white floor" in u.message and "transition 0" in u.message
    found = fsm_findings(fsm("1 2 1 0 3 4 3 3"))  # obstacle AND no obstacle
    assert of_kind(found, "unsatisfiable_transition")[0].conditions == (3, 4)


def test_satisfiable_transitions_are_not_unsatisfiable():
    assert not of_kind(fsm_findings(fsm("1 2 1 0 1 4 5 6")), "unsatisfiable_transition")


def test_black_floor_without_black_seen_is_no_percept():
    # condition 5 (black floor) implies 6 (black seen): black floor AND grey is unsatisfiable,
    # black floor AND black seen is not
    assert of_kind(fsm_findings(fsm("1 2 1 0 5 1 3 3")), "unsatisfiable_transition")
    assert not of_kind(fsm_findings(fsm("1 2 1 0 5 6 3 3")), "unsatisfiable_transition")


def test_shadowed_transition():
    # state 0 of a 3-slot FSM: t0 (-> 1) on obstacle, t1 (-> 2) on obstacle AND black floor
    shadowed = fsm("1 2 1  1 2 0 0 0 1  3 3 3 5 3 3 4 4 1 1 2 2", S3)
    (s,) = of_kind(fsm_findings(shadowed), "shadowed_transition")
    assert s.transitions == (1, 0) and "earlier transition 0" in s.message
    # swapping their order lets both fire
    fine = fsm("1 2 1  2 1 0 0 0 1  3 5 3 3 3 3 4 4 1 1 2 2", S3)
    assert not of_kind(fsm_findings(fine), "shadowed_transition")


def test_self_loop_is_information():
    found = fsm_findings(fsm("1 2 0 0 3 3 3 3"))
    loops = of_kind(found, "self_loop")
    assert loops and all(f.severity == "info" for f in loops) and loops[0].transitions == (0,)
    assert not of_kind(fsm_findings(MANUAL_FSM), "self_loop")


def test_always_firing_transition():
    found = fsm_findings(fsm("1 2 1 0 0 0 3 3"))  # t0 always true
    (a,) = of_kind(found, "always_firing")
    assert a.states == (0,) and a.transitions == (0,) and a.severity == "warning"
    # t0 on obstacle AND always: not always
    assert not of_kind(fsm_findings(fsm("1 2 1 0 0 3 4 4")), "always_firing")


def test_always_firing_by_two_transitions_together():
    # state 0 of a 3-slot FSM leaves on obstacle (t0) and on no obstacle (t1)
    both = fsm("1 2 2  1 2 0 0 0 1  3 3 4 4 3 3 3 3 3 3 3 3", S3)
    (a,) = of_kind(fsm_findings(both), "always_firing")
    assert a.states == (0,) and a.transitions == (0, 1)


def test_unreachable_state_in_fsm_graph():
    found = fsm_findings(fsm("1 2 1 0 1 2 3 3"))  # the only way into state 1 is unsatisfiable
    (u,) = of_kind(found, "unreachable_state")
    assert u.states == (1,) and u.scope == "fsm"
    assert of_kind(fsm_findings(fsm("1 2 0 0 3 3 3 3")), "unreachable_state")[0].states == (1,)
    assert not of_kind(fsm_findings(MANUAL_FSM), "unreachable_state")


def test_chattering_on_grey_floor_with_nothing_in_range():
    # 0 -> 1 on no obstacle, 1 -> 0 on grey floor: both hold on grey floor with nothing in range
    found = fsm_findings(fsm("1 2 1 0 4 4 1 1"))
    (c,) = of_kind(found, "chattering")
    assert set(c.states) == {0, 1} and set(c.transitions) == {0, 1}
    assert c.percepts and all(p[0] == 0 and p[1] == NO for p in c.percepts)
    assert "chatter" in c.message and "grey floor" in c.message


def test_no_chattering_when_the_guards_are_disjoint():
    assert not of_kind(fsm_findings(fsm("1 2 1 0 4 4 3 3")), "chattering")


def test_three_state_chattering_cycle():
    # 0 -> 1 -> 2 -> 0, all on "always": one cycle, not three
    ring = fsm("1 2 3  1 1 2 2 0 0  0 0 0 0 0 0 0 0 0 0 0 0", S3)
    (c,) = of_kind(fsm_findings(ring), "chattering")
    assert c.states == (0, 1, 2) and len(c.percepts) == len(percepts())


def test_sink_stop_on_white_after_black_is_fine():
    # BB until white floor after black, then stop; the stop state's way back is unsatisfiable
    found = fsm_findings(fsm("1 3 1 0 6 2 1 2"))
    (s,) = of_kind(found, "sink")
    assert s.states == (1,) and s.severity == "info" and "as intended" in s.message
    assert max_severity(f for f in found if f.kind != "unsatisfiable_transition") == "info"


def test_sink_stop_before_done_is_an_error():
    (s,) = of_kind(fsm_findings(fsm("1 3 1 0 4 4 1 2")), "sink")
    assert s.states == (1,) and s.severity == "error" and "stops for good" in s.message


def test_sink_behaviour_is_a_warning():
    # LF first, BB for good once an obstacle is in range
    (s,) = of_kind(fsm_findings(fsm("2 1 1 0 0 3 1 2")), "sink")
    assert s.states == (1,) and s.severity == "warning"


def test_single_slot_stop_is_an_error_sink():
    one = FsmShape(1, 2, 2, 1)
    (s,) = of_kind(fsm_findings(fsm("3", one)), "sink")
    assert s.severity == "error" and s.states == (0,)
    assert not of_kind(fsm_findings(MANUAL_FSM), "sink")


def test_finding_validates_kind_and_severity():
    with pytest.raises(ValueError, match="unknown finding kind"):
        Finding("nonsense", "info", "x")
    with pytest.raises(ValueError, match="severity"):
        Finding("sink", "fatal", "x")
    d = Finding("chattering", "warning", "m", (0, 1), (0, 1), (4,), ((0, 0, 1),)).to_dict()
    assert d["percepts"] == [{"floor": "GF", "collision": "NO", "black_seen": True}]


# --------------------------------------------------------------------------- invariants


@st.composite
def random_fsms(draw):
    n_s = draw(st.integers(1, 4))
    n_c = draw(st.integers(1, 3))
    shape = FsmShape(n_s, n_c, 2, 1)
    n_d = shape.n_transitions
    B = draw(st.lists(st.integers(1, 3), min_size=n_s, max_size=n_s))
    D = draw(st.lists(st.integers(0, n_s - 1), min_size=n_d, max_size=n_d))
    C = draw(st.lists(st.integers(0, 6), min_size=n_c * n_d, max_size=n_c * n_d))
    return decode(complete(np.array(B + D + C, float), shape), shape)


def _step(fsm_, q, p):
    """The FSM's step (the first transition whose conditions all hold fires), written out
    independently of the firing table."""
    f, c, m = p
    for tr in fsm_.transitions_from(q):
        if all(CONDITION_TABLE[g.id, f, c, m] for g in tr.conditions):
            return tr.destination, tr.index
    return q, -1


@settings(max_examples=120, deadline=None)
@given(random_fsms())
def test_firing_table_matches_first_match_semantics(f):
    table = firing_table(f)
    for i, p in enumerate(table.percepts):
        for q in range(f.shape.n_states):
            nxt, t = _step(f, q, p)
            assert table.next_state[q, i] == nxt and table.firing[q, i] == t


@settings(max_examples=120, deadline=None)
@given(random_fsms())
def test_findings_agree_with_brute_force(f):
    found = fsm_findings(f)
    for x in found:
        assert x.kind in KINDS and x.severity in SEVERITIES
        assert all(0 <= q < f.shape.n_states for q in x.states)
        assert all(0 <= t < len(f.transitions) for t in x.transitions)
    ps = percepts()
    never = {t.index for t in f.transitions
             if not any(_step(f, t.source, p)[1] == t.index for p in ps)}
    flagged = {x.transitions[0] for x in found
               if x.kind in ("unsatisfiable_transition", "shadowed_transition")}
    assert flagged == never
    # chattering: iterate the FSM on a frozen percept; a cycle of length >= 2 must be reported
    chatter = set()
    for p in ps:
        for q0 in range(f.shape.n_states):
            q, seen = q0, []
            for _ in range(2 * f.shape.n_states + 1):
                seen.append(q)
                q = _step(f, q, p)[0]
            tail = seen[f.shape.n_states:]
            if len(set(tail)) >= 2:
                chatter.add((frozenset(tail), p))
    reported = {(frozenset(x.states), p) for x in of_kind(found, "chattering") for p in x.percepts}
    assert chatter == reported
    # a state is left on every percept exactly when always_firing names it
    left = {q for q in range(f.shape.n_states) if all(_step(f, q, p)[0] != q for p in ps)}
    assert left == {x.states[0] for x in of_kind(found, "always_firing")}


@settings(max_examples=60, deadline=None)
@given(random_fsms())
def test_unreachable_and_sink_are_exclusive(f):
    found = fsm_findings(f)
    unreachable = {x.states[0] for x in of_kind(found, "unreachable_state")}
    sinks = {x.states[0] for x in of_kind(found, "sink")}
    assert not unreachable & sinks
    assert f.initial_state not in unreachable


def test_done_percepts_exist():
    assert (WF, NO, 1) in percepts() and (BF, NO, 0) not in percepts()
