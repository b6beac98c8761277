"""Export to DRN / PRISM and the Storm cross-check: the same numbers three ways."""

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidProperty, PfsmError
from pfsm.evaluate import completion, expected_cost
from pfsm.export import drn_text, export_chain
from pfsm.grammar import MANUAL_FSM, FsmShape
from pfsm.params import params_from_scenario

from .helpers import random_fsm

pytest.importorskip("stormpy")
from pfsm.scenario import DEFAULT_SCENARIO
from verify import storm  # noqa: E402

PARAMS = params_from_scenario(DEFAULT_SCENARIO)


def test_drn_has_17_digits_and_one_initial_state(tmp_path):
    c = build_chain(MANUAL_FSM, PARAMS)
    text = drn_text(c)
    assert text.count("] init") == 1 and "@reward_models\ncost" in text
    assert "0.82721240405256136" in text  # P_i_GF to 17 significant digits
    res = export_chain(c, tmp_path / "m.drn")
    assert res.states == c.n_states + 1
    assert res.transitions == c.n_transitions + 3
    assert res.storm_property == 'R{"cost"}=? [ C<=1201 ]'


def test_fig2_exact_equals_storm_drn_and_prism(tmp_path):
    c = build_chain(MANUAL_FSM, PARAMS)
    exact = expected_cost(c, 1200)
    drn = export_chain(c, tmp_path / "m.drn", "drn")
    pm = export_chain(c, tmp_path / "m.pm", "prism")
    m_drn = storm.build_from_drn(drn.path)
    m_pm = storm.build_from_prism(pm.path)
    assert m_drn.nr_states == m_pm.nr_states == c.n_states + 1
    v_drn = storm.check(m_drn, drn.storm_property) / 1200
    v_pm = storm.check(m_pm, pm.storm_property) / 1200
    assert v_drn == pytest.approx(exact.expected_cost, abs=1e-9)
    assert v_pm == pytest.approx(v_drn, abs=1e-9)
    # completion by the horizon: Storm's bounded reachability against the absorbing propagation
    p = completion(c, 1200).p_done_by_step[-1]
    for m in (m_drn, m_pm):
        assert storm.check(m, 'P=? [ F<=1201 "done" ]') == pytest.approx(p, abs=1e-9)
    # PRISM declares every label; DRN (Storm's format) only carries labels some state has.
    assert storm.check(m_pm, 'P=? [ F "collision" ]') == pytest.approx(0.0, abs=1e-12)
    assert "collision" not in m_drn.labeling.get_labels()


@pytest.mark.parametrize("shape", [FsmShape(2, 2, 2, 1), FsmShape(3, 2, 2, 1), FsmShape(4, 1, 2, 1)])
def test_random_fsms_exact_equals_storm(tmp_path, shape):
    rng = np.random.default_rng(sum(shape.as_tuple()))
    for i in range(8):
        c = build_chain(random_fsm(rng, shape), PARAMS)
        T = [1, 77, 1200][i % 3]
        exact = expected_cost(c, T).expected_cost
        res = export_chain(c, tmp_path / f"m{i}.drn", "drn", horizon_steps=T)
        got = storm.check(storm.build_from_drn(res.path), res.storm_property) / T
        assert got == pytest.approx(exact, abs=1e-9)
        pm = export_chain(c, tmp_path / f"m{i}.pm", "prism", horizon_steps=T)
        assert storm.check(storm.build_from_prism(pm.path), pm.storm_property) / T == \
            pytest.approx(got, abs=1e-9)
        mem = storm.check(storm.build_from_chain(c), res.storm_property) / T
        assert mem == pytest.approx(exact, abs=1e-9)


def test_labels_agree_with_storm(tmp_path):
    c = build_chain(MANUAL_FSM, PARAMS)
    m = storm.build_from_drn(export_chain(c, tmp_path / "m.drn").path)
    for name in ("done", "black_seen", "collision"):
        got = np.array([name in m.labeling.get_labels_of_state(i) for i in range(m.nr_states)])
        assert np.array_equal(got[1:], c.labels[name])
        assert not got[0]


def test_in_memory_dtmc_small_closed_form():
    # two states: stay with 1/2 or absorb; reward 1 in the first: C<=3 gives 1 + 1/2 + 1/4
    P = np.array([[0.5, 0.5], [0.0, 1.0]])
    m = storm.build_dtmc(P, {"absorbed": [False, True]}, state_rewards={"r": [1.0, 0.0]})
    assert storm.check(m, 'R{"r"}=? [ C<=3 ]') == pytest.approx(1.75)
    from scipy import sparse

    ms = storm.build_dtmc(sparse.csr_matrix(P), {"absorbed": [False, True]},
                          state_rewards={"r": [1.0, 0.0]})
    assert storm.check(ms, 'P=? [ F<=2 "absorbed" ]') == pytest.approx(0.75)
    assert np.allclose(storm.check_all_states(ms, 'P=? [ F<=2 "absorbed" ]'), [0.75, 1.0])


def test_storm_errors(tmp_path):
    with pytest.raises(InvalidProperty):
        storm.parse_property("R{ nonsense")
    with pytest.raises(PfsmError, match="does not exist"):
        storm.build_from_drn(tmp_path / "none.drn")
    bad = tmp_path / "bad.drn"
    bad.write_text("this is not DRN\n")
    with pytest.raises(PfsmError):
        storm.build_from_drn(bad)


def test_unknown_export_format(tmp_path):
    with pytest.raises(PfsmError, match="format"):
        export_chain(build_chain(MANUAL_FSM, PARAMS), tmp_path / "x", "json")


def test_check_reads_qualitative_properties():
    from pfsm.chain import build_chain
    from pfsm.grammar import MANUAL_FSM
    from verify.storm import build_from_chain, check

    model = build_from_chain(build_chain(MANUAL_FSM, PARAMS))
    p = check(model, 'P=? [ F<=1201 "done" ]')
    assert 0.8 < p < 0.9  # 0.856 (docs/verification.md)
    assert check(model, 'P>=0.8 [ F<=1201 "done" ]') == 1.0
    assert check(model, 'P>=0.9 [ F<=1201 "done" ]') == 0.0
