"""Storm's answers against the project's exact ones, and user properties."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidProperty
from pfsm.evaluate import completion, expected_cost
from pfsm.export import export_chain
from pfsm.grammar import MANUAL_FSM, FsmShape, complete, decode
from pfsm.params import params_from_scenario
from pfsm.scenario import DEFAULT_SCENARIO
from tests.pfsm.helpers import random_fsm
from verify import storm
from verify.properties import (
    BUILTIN,
    builtin_properties,
    check_properties,
    property_names,
    storm_model,
)

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def _by_name(results):
    return {r.name: r for r in results if r.name != "user"}


def _assert_builtins_agree(chain, T, tol=1e-9):
    res = _by_name(check_properties(chain, horizon_steps=T))
    assert list(res) == list(BUILTIN)
    for name, r in res.items():
        if name == "completion_time" and math.isinf(r.exact) != math.isinf(r.reported):
            # one side calls "done with probability 1 - 1e-10" certain: both must be ~1
            assert res["completion_ever"].exact == pytest.approx(1.0, abs=1e-9)
            continue
        if name == "completion_time" and math.isfinite(r.exact):
            assert r.reported == pytest.approx(r.exact, rel=tol, abs=tol), name
        else:
            assert r.difference <= tol, (name, r.reported, r.exact)
    return res


def test_fig2_storm_equals_exact():
    chain = build_chain(MANUAL_FSM, PRIOR)
    res = _assert_builtins_agree(chain, 1200)
    assert res["expected_cost"].reported == pytest.approx(expected_cost(chain).expected_cost,
                                                          abs=1e-9)
    assert res["completion"].value == pytest.approx(completion(chain).p_done_by_step[1200],
                                                    abs=1e-9)
    # Fig. 2 leaves light following as soon as anything is in range: it never collides
    assert res["collision_first"].value == 0.0 and res["completion_ever"].value == 1.0
    assert res["never_black"].value == pytest.approx(0.0, abs=1e-12)
    assert 0 < res["completion_time"].reported < math.inf


@pytest.mark.parametrize("seed", range(5))
def test_random_fsms_storm_equals_exact(seed):
    rng = np.random.default_rng(seed)
    shape = FsmShape(3, 2, 2, 1) if seed % 2 else FsmShape()
    for _ in range(4):
        chain = build_chain(random_fsm(rng, shape), PRIOR)
        _assert_builtins_agree(chain, 300)


def test_exported_drn_gives_the_same_numbers(tmp_path):
    rng = np.random.default_rng(7)
    for fsm in (MANUAL_FSM, random_fsm(rng), random_fsm(rng)):
        chain = build_chain(fsm, PRIOR)
        out = export_chain(chain, tmp_path / "m.drn", "drn", horizon_steps=1200)
        model = storm.build_from_drn(out.path)
        from_file = _by_name(check_properties(chain, model=model))
        in_memory = _by_name(check_properties(chain))
        for name in ("completion", "expected_cost"):
            assert from_file[name].difference <= 1e-9
            assert from_file[name].value == pytest.approx(in_memory[name].value, abs=1e-9)
        assert out.storm_property == from_file["expected_cost"].property


def test_builtins_follow_the_horizon():
    props = builtin_properties(50)
    assert props["completion"][0] == 'P=? [ F<=51 "done" ]'
    assert props["expected_cost"][0] == 'R{"cost"}=? [ C<=51 ]'


def test_user_properties_quantitative_and_qualitative():
    chain = build_chain(MANUAL_FSM, PRIOR)
    p = completion(chain).p_done_by_step[1200]
    low, high = f"{p - 0.01:.4f}", f"{p + 0.01:.4f}"
    res = check_properties(chain, [f'P>={low} [ F<=1201 "done" ]', f'P>={high} [ F<=1201 "done" ]',
                                   'P=? [ F<=1201 "done" ]'], builtin=False)
    assert [r.value for r in res[:2]] == [True, False]
    assert res[2].value == pytest.approx(p, abs=1e-9) and res[2].name == "user"


@pytest.mark.parametrize(("prop", "match"), [
    ('P=? [ F "dne" ]', "unknown label 'dne'.*\"done\""),
    ('R{"time"}=? [ C<=3 ]', "unknown reward model 'time'.*\"cost\""),
    ('P=? [ F<=3 "done"', "does not parse"),
    ("", "empty property"),
])
def test_bad_user_properties_have_clear_messages(prop, match):
    chain = build_chain(MANUAL_FSM, PRIOR)
    with pytest.raises(InvalidProperty, match=match) as info:
        check_properties(chain, [prop], builtin=False)
    assert "\n" not in str(info.value)


def test_property_names():
    assert property_names('R{"cost"}=? [ F "done" & !"collision" ]') == (
        ["done", "collision"], ["cost"])


def test_storm_log_does_not_reach_stdout(capfd):
    chain = build_chain(decode(complete("1 2 1 0 4 6 3 3")), PRIOR)
    model = storm_model(chain)
    with pytest.raises(InvalidProperty):
        check_properties(chain, ['P=? [ F<=3 "done"'], builtin=False, model=model)
    out, _err = capfd.readouterr()
    assert out == ""


@pytest.mark.parametrize("prop, says", [
    ('P>=1.5 [ F<=1201 "done" ]', "probability bound 1.5 is not in [0, 1]"),
    ('P<-0.1 [ F "done" ]', "probability bound -0.1 is not in [0, 1]"),
    ('R{"cost"}<=-3 [ C<=1201 ]', "reward bound -3 is not a finite number >= 0"),
])
def test_bounds_outside_their_range_are_refused_as_the_requirements_refuse_them(prop, says):
    from pfsm.errors import InvalidProperty
    from verify.properties import validate_property

    with pytest.raises(InvalidProperty, match=re.escape(says)):
        validate_property(prop, ["done"], ["cost"])
