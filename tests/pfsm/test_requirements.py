"""The requirement language: parsing, known answers on hand-made chains, Storm on random FSMs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidProperty
from pfsm.grammar import MANUAL_FSM, FsmShape
from pfsm.params import params_from_scenario
from pfsm.requirements import (
    Const,
    Cumulative,
    Globally,
    Label,
    Next,
    Not,
    Until,
    evaluate_requirement,
    evaluate_requirements,
    parse_requirement,
    state_values,
    total_violation,
)
from pfsm.scenario import DEFAULT_SCENARIO
from tests.pfsm.helpers import random_fsm

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


@dataclass
class TinyChain:
    """What the evaluator reads of a chain, for chains made by hand."""

    P: np.ndarray
    initial: np.ndarray
    reward: np.ndarray
    labels: dict

    @property
    def n_states(self) -> int:
        return self.P.shape[0]


def two_state(p: float) -> TinyChain:
    """``a`` goes to ``done`` (absorbing) with probability ``p`` per step; the walk starts in a."""
    P = np.array([[1 - p, p], [0.0, 1.0]])
    return TinyChain(P, np.array([1.0, 0.0]), np.array([1.0, 0.0]),
                     {"done": np.array([False, True]), "black_seen": np.array([False, True]),
                      "collision": np.array([False, False])})


@pytest.mark.parametrize("k", [0, 1, 2, 3, 10, 1201])
def test_bounded_eventually_has_its_closed_form(k):
    p = 0.03
    chain = two_state(p)
    # path: start, a, ...: k steps from the start leave k - 1 chances to jump
    want = 0.0 if k == 0 else 1 - (1 - p) ** (k - 1)
    assert evaluate_requirement(f'P=? [ F<={k} "done" ]', chain).value == pytest.approx(want, abs=1e-13)
    assert evaluate_requirement(f'P=? [ G<={k} !"done" ]', chain).value == pytest.approx(1 - want, abs=1e-13)
    reward = sum((1 - p) ** (j - 1) for j in range(1, k))  # r(a) = 1 at steps 1 .. k-1
    assert evaluate_requirement(f'R{{"cost"}}=? [ C<={k} ]', chain).value == pytest.approx(reward)


def test_unbounded_next_and_until_known_answers():
    chain = two_state(0.2)
    assert evaluate_requirement('P=? [ F "done" ]', chain).value == 1.0
    assert evaluate_requirement('P=? [ G !"done" ]', chain).value == 0.0
    assert evaluate_requirement('P=? [ X "done" ]', chain).value == 0.0  # start -> a
    v = state_values('P=? [ X "done" ]', chain)
    assert v.tolist() == pytest.approx([0.0, 0.2, 1.0])
    # a collision trap: from a, 0.1 to a trap state that never reaches done
    P = np.array([[0.7, 0.2, 0.1], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    trap = TinyChain(P, np.array([1.0, 0, 0]), np.zeros(3),
                     {"done": np.array([0, 1, 0], bool), "black_seen": np.array([0, 1, 0], bool),
                      "collision": np.array([0, 0, 1], bool)})
    assert evaluate_requirement('P=? [ F "done" ]', trap).value == pytest.approx(2 / 3)
    assert evaluate_requirement('P=? [ !"collision" U "done" ]', trap).value == pytest.approx(2 / 3)
    assert evaluate_requirement('P=? [ !"done" U "collision" ]', trap).value == pytest.approx(1 / 3)
    assert evaluate_requirement('P=? [ "init" U "done" ]', trap).value == 0.0  # init: start only
    r = evaluate_requirement('P>=0.7 [ F "done" ]', trap)
    assert r.satisfied is False and r.violation == pytest.approx(0.7 - 2 / 3)
    ok = evaluate_requirement('P<=0.7 [ F "done" ]', trap)
    assert ok.satisfied and ok.violation == 0.0
    assert total_violation([r, ok]) == r.violation


def test_parsing_builds_the_formula():
    r = parse_requirement('P>=0.9 [ F<=1201 "done" ]')
    assert (r.kind, r.op, r.threshold, r.bound) == ("P", ">=", 0.9, 1201)
    assert r.path == Until(Const(True), Label("done"), 1201)
    r = parse_requirement('P<0.1 [ !"done" U<=50 "collision" | "black_seen" & !"done" ]')
    assert r.path.left == Not(Label("done")) and r.path.bound == 50
    assert r.labels() == ["done", "collision", "black_seen"]
    assert parse_requirement('P=? [ G !"black_seen" ]').path == Globally(Not(Label("black_seen")))
    assert parse_requirement('P=? [ X ("done") ]').path == Next(Label("done"))
    r = parse_requirement('R{"cost"}<=480 [ C<=1201 ]')
    assert r.path == Cumulative(1201) and r.reward == "cost" and r.is_query is False
    # the =? form re-parses to the same path formula
    for text in ['P>=0.9 [ F<=1201 "done" ]', 'P<0.1 [ !"done" U<=5 ("collision" | false) ]',
                 'P>0.2 [ G<=30 !("black_seen" & "done") ]', 'R{"cost"}<=4 [ C<=9 ]']:
        r = parse_requirement(text)
        assert parse_requirement(r.query_text()).path == r.path
    assert parse_requirement('P>=0.5 [ G<=30 !"done" ]').storm_query() == (
        'P=? [ F<=30 !(!"done") ]', True)


@pytest.mark.parametrize("text, says", [
    ('P>=0.9 [ F<=1201 "dne" ]', "unknown label 'dne'; labels:"),
    ('R{"time"}<=3 [ C<=5 ]', "unknown reward model 'time'"),
    ('P>=1.5 [ F "done" ]', "not in [0, 1]"),
    ('P>=0.9 [ F<1201 "done" ]', "only step bounds of the form <=k"),
    ('P>=0.9 [ F<=12.5 "done" ]', "not a whole number"),
    ('P>=0.9 [ F<=3 "done" ] extra', "unexpected 'extra'"),
    ('Q>=0.9 [ F "done" ]', "starts with P or R"),
    ('P>=0.9 [ "done" ]', "expected a path formula"),
    ('R{"cost"}<=3 [ F "done" ]', "cumulative path C<=k"),
    ('P>=0.9 [ F<=3 "done" ', "found the end"),
    ('', "empty property"),
])
def test_bad_requirements_are_one_line_errors(text, says):
    with pytest.raises(InvalidProperty) as err:
        parse_requirement(text)
    msg = str(err.value)
    assert says in msg and "\n" not in msg


def test_fig2_values():
    chain = build_chain(MANUAL_FSM, PRIOR)
    res = evaluate_requirements(['P>=0.9 [ F<=1201 "done" ]', 'P>=0.85 [ F<=1201 "done" ]',
                                 'R{"cost"}<=700 [ C<=1201 ]'], chain)
    assert res[0].value == pytest.approx(0.8563910476, abs=1e-9)  # docs/verification.md
    assert [r.satisfied for r in res] == [False, True, True]
    assert res[2].value / 1200 == pytest.approx(0.5086600506, abs=1e-9)


def _storm_agrees(fsms, props, tol):
    from verify import storm

    storm.set_quiet()
    env = storm.precise_environment()
    worst = 0.0
    for fsm in fsms:
        chain = build_chain(fsm, PRIOR)
        model = storm.build_from_chain(chain)
        for text in props:
            req = parse_requirement(text)
            query, complemented = req.storm_query()
            got = storm.check_initial(model, query, environment=env)
            got = 1.0 - got if complemented else got
            ours = evaluate_requirement(req, chain).value
            worst = max(worst, abs(got - ours) / max(1.0, abs(got)))
            if not isinstance(req.path, Cumulative) and req.bound is None:
                every = storm.check_all_states(model, query, environment=env)
                assert np.abs(every - state_values(req, chain)).max() < tol, text
    assert worst < tol


PROPS = ['P=? [ F<=1201 "done" ]', 'P=? [ !"done" U<=1201 "collision" ]',
         'P=? [ !"done" U "collision" ]', 'P=? [ G !"black_seen" ]', 'P=? [ G<=300 !"black_seen" ]',
         'R{"cost"}=? [ C<=1201 ]', 'P=? [ X "black_seen" ]', 'P=? [ F "done" ]',
         'P=? [ !"collision" U<=400 "done" | "black_seen" & !"collision" ]']


def test_exact_equals_storm_on_random_fsms():
    rng = np.random.default_rng(3)
    shapes = [FsmShape(int(rng.integers(1, 4)), int(rng.integers(1, 3)), 2, 1) for _ in range(15)]
    _storm_agrees([MANUAL_FSM] + [random_fsm(rng, s) for s in shapes], PROPS, 1e-11)


@pytest.mark.slow
def test_exact_equals_storm_on_many_random_fsms():
    rng = np.random.default_rng(4)
    shapes = [FsmShape(int(rng.integers(1, 5)), int(rng.integers(1, 4)), 2, 1) for _ in range(150)]
    _storm_agrees([random_fsm(rng, s) for s in shapes], PROPS, 1e-9)


def test_nesting_past_the_depth_limit_is_one_line_not_a_recursion_error(capsys):
    from pfsm.cli.main import main
    from pfsm.requirements import MAX_DEPTH, parse_requirement

    def nested(k: int) -> str:
        return 'P>=0.5 [ F<=10 ' + "(" * k + '"done"' + ")" * k + " ]"

    assert parse_requirement(nested(MAX_DEPTH - 1)).threshold == 0.5  # deep, but allowed
    deep = nested(600)
    for argv in (["verify", "--manual", "--property", deep], ["rank", "--require", deep],
                 ["verify", "--manual", "--property", "P>=0.5 [ F " + "!" * 600 + '"done" ]']):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"deeper than {MAX_DEPTH}" in err
