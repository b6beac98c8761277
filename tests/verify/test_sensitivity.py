"""Exact sensitivities against finite differences and against the project's exact evaluation."""

from __future__ import annotations

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.errors import InvalidParams
from pfsm.evaluate import completion, expected_cost
from pfsm.grammar import MANUAL_FSM, FsmShape
from pfsm.params import params_from_scenario
from pfsm.percepts import N_PERCEPTS
from pfsm.scenario import DEFAULT_SCENARIO
from tests.pfsm.helpers import random_fsm
from verify.sensitivity import full_chain, sensitivities

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def _both(fsm, params, T):
    chain = build_chain(fsm, params)
    return (expected_cost(chain, T).expected_cost, completion(chain, T).p_done_by_step[T])


def _perturbed(params, entry, delta):
    """``params`` with the parameter of ``entry`` moved by ``delta`` (None if not allowed)."""
    try:
        if entry.kind == "probability":
            b, key = entry.name.split()
            return params.with_probability(b, key, entry.value + delta)
        if entry.kind == "speed":
            b = entry.name.split()[1]
            return params.with_(speeds_m_s={**params.speeds_m_s, b: entry.value + delta})
        if entry.kind == "proximity":
            return params.with_(sigma_oa_sensing=entry.value + delta)
        gf, bf, wf = params.P_i
        if entry.name == "P_i BF":
            return params.with_(P_i=(gf - delta, bf + delta, wf))
        return params.with_(P_i=(gf - delta, bf, wf + delta))
    except InvalidParams:
        return None


def _finite_difference(fsm, params, entry, T):
    """Central difference where the parameter can move both ways, one-sided otherwise.

    The step is relative to the parameter: the cost bends on the scale of a probability itself.
    """
    h = 1e-4 * max(abs(entry.value), 1e-3)
    up, down = _perturbed(params, entry, h), _perturbed(params, entry, -h)
    if up is not None and down is not None:
        a, b = _both(fsm, up, T), _both(fsm, down, T)
        return [(x - y) / (2 * h) for x, y in zip(a, b)], "central"
    h1 = 1e-7
    base = _both(fsm, params, T)
    one = _perturbed(params, entry, h1 if up is not None else -h1)
    if one is None:
        return None, "none"
    sign = 1.0 if up is not None else -1.0
    return [sign * (x - y) / h1 for x, y in zip(_both(fsm, one, T), base)], "one-sided"


def _check_against_fd(fsm, params, T):
    res = sensitivities(fsm, params, T)
    checked = 0
    for e in res.entries:
        fd, how = _finite_difference(fsm, params, e, T)
        if fd is None:
            continue
        rtol, atol = (2e-6, 1e-7) if how == "central" else (1e-3, 1e-5)
        assert e.d_cost == pytest.approx(fd[0], rel=rtol, abs=atol), (e.name, how)
        assert e.d_completion == pytest.approx(fd[1], rel=rtol, abs=atol), (e.name, how)
        checked += 1
    return res, checked


def test_fig2_value_matches_exact_evaluation():
    res = sensitivities(MANUAL_FSM, PRIOR)
    chain = build_chain(MANUAL_FSM, PRIOR)
    assert res.expected_cost == pytest.approx(expected_cost(chain).expected_cost, abs=1e-12)
    assert res.completion_probability == pytest.approx(completion(chain).p_done_by_step[-1],
                                                       abs=1e-12)
    assert res.horizon_steps == 1200 and res.n_full_states == 2 * N_PERCEPTS


def test_fig2_every_derivative_matches_finite_differences():
    res, checked = _check_against_fd(MANUAL_FSM, PRIOR, 1200)
    assert checked >= len(res.entries) - 3  # a few sit on a bound they cannot leave
    # Fig. 2 uses BB and LF only: every stop probability has derivative 0
    for e in res.entries:
        if e.name.startswith("SP "):
            assert e.d_cost == 0.0 and e.d_completion == 0.0


def test_fig2_ranking_is_largest_first_and_meaningful():
    res = sensitivities(MANUAL_FSM, PRIOR)
    d = [abs(e.d_cost) for e in res.entries]
    assert d == sorted(d, reverse=True)
    # finding black first is what Fig. 2 waits for: more black patches, lower cost, sooner done
    top = res.entries[0]
    assert top.name == "BB GF-BF" and top.d_cost < 0 and top.d_completion > 0
    assert res.by_name("v BB").d_cost < 0  # moving faster lowers eq. 1's cost


@pytest.mark.parametrize("seed", range(6))
def test_random_fsms_match_finite_differences(seed):
    rng = np.random.default_rng(seed)
    shape = FsmShape(3, 2, 2, 1) if seed % 3 == 2 else FsmShape()
    fsm = random_fsm(rng, shape)
    res, checked = _check_against_fd(fsm, PRIOR, 200)
    assert checked > 0
    chain = build_chain(fsm, PRIOR)
    assert res.expected_cost == pytest.approx(expected_cost(chain, 200).expected_cost, abs=1e-12)


def test_full_chain_restricts_to_the_built_chain():
    rng = np.random.default_rng(11)
    for fsm in [MANUAL_FSM] + [random_fsm(rng) for _ in range(20)]:
        fc = full_chain(fsm, PRIOR)
        chain = build_chain(fsm, PRIOR)
        q, f, c, m = chain.states.T
        idx = q * N_PERCEPTS + (f * 5 + c) * 2 + m
        np.testing.assert_array_equal(fc.M[np.ix_(idx, idx)], chain.P)
        np.testing.assert_array_equal(fc.x0[idx], chain.initial)
        np.testing.assert_array_equal(fc.reward[idx], chain.reward)
        assert fc.x0.sum() == pytest.approx(1.0) and np.allclose(fc.M.sum(axis=1), 1.0)


def test_all_stop_fsm_depends_only_on_the_initial_floor():
    from pfsm.grammar import complete, decode

    stop = decode(complete("3 3 1 0 0 0 0 0"))
    res = sensitivities(stop, PRIOR)
    moving = [e for e in res.nonzero() if e.kind != "initial" and not e.name.startswith("SP ")]
    assert moving == []
    # cost = P_GF * 1 + P_BF * 0.5 + P_WF * 1: d/dP_BF (GF taking the rest) = -0.5, d/dP_WF = 0
    assert res.by_name("P_i BF").d_cost == pytest.approx(-0.5, abs=1e-12)
    assert res.by_name("P_i WF").d_cost == pytest.approx(0.0, abs=1e-12)


def test_parameters_are_given_and_match_the_chain():
    with pytest.raises(InvalidParams, match="microscopic parameters are None"):
        sensitivities(MANUAL_FSM, None)
    with pytest.raises(InvalidParams, match="microscopic parameters are None"):
        full_chain(MANUAL_FSM, None)
    other = PRIOR.with_(sigma_oa_sensing=0.3)
    with pytest.raises(InvalidParams, match="chain was built with"):
        sensitivities(build_chain(MANUAL_FSM, PRIOR), other)
    from_chain = sensitivities(build_chain(MANUAL_FSM, other), other, 50)
    from_fsm = sensitivities(MANUAL_FSM, other, 50)
    assert [e.to_dict() for e in from_chain.entries] == [e.to_dict() for e in from_fsm.entries]


def test_rate_model_derivatives_match_central_differences():
    from pfsm.ratemodel import RateModel
    from tests.pfsm.test_ratemodel import synthetic

    rm = synthetic(6, density=0.2)
    params = PRIOR.with_(rates=rm)
    res = sensitivities(MANUAL_FSM, params, horizon_steps=300)
    rates = [e for e in res.entries if e.kind == "rate"]
    assert len(rates) == int(np.count_nonzero(rm.rates))
    names = {e.name: e for e in rates}
    sp = rm.space
    checked = 0
    for b, e, s, s2 in list(zip(*np.nonzero(rm.rates)))[::37][:6]:
        name = f"{('BB', 'LF', 'SP')[b]} {sp.state_names[s]} -> {sp.state_names[s2]} [{sp.contexts[e]}]"
        h = 1e-5 * max(rm.rates[b, e, s, s2], 1e-2)

        def cost(delta, b=b, e=e, s=s, s2=s2):
            R = np.array(rm.rates)
            R[b, e, s, s2] += delta
            p2 = PRIOR.with_(rates=RateModel(sp, R, rm.own_context))
            return expected_cost(build_chain(MANUAL_FSM, p2), 300).expected_cost

        fd = (cost(h) - cost(-h)) / (2 * h)
        assert names[name].d_cost == pytest.approx(fd, rel=1e-5, abs=1e-9)
        checked += 1
    assert checked >= 3


def test_rates_after_black_have_their_own_derivatives():
    from pfsm.ratemodel import RateModel
    from tests.pfsm.test_ratemodel import synthetic

    rm = synthetic(7, density=0.2, seen=True)
    params = PRIOR.with_(rates=rm)
    res = sensitivities(MANUAL_FSM, params, horizon_steps=300)
    rates = {e.name: e for e in res.entries if e.kind == "rate"}
    assert len(rates) == 2 * int(np.count_nonzero(rm.rates))
    sp = rm.space
    checked = 0
    for b, e, s, s2 in list(zip(*np.nonzero(rm.seen_rates)))[::41][:5]:
        name = (f"{('BB', 'LF', 'SP')[b]} {sp.state_names[s]} -> {sp.state_names[s2]} "
                f"[{sp.contexts[e]}] (after black)")
        h = 1e-5 * max(rm.seen_rates[b, e, s, s2], 1e-2)

        def cost(delta, b=b, e=e, s=s, s2=s2):
            R1 = np.array(rm.seen_rates)
            R1[b, e, s, s2] += delta
            p2 = PRIOR.with_(rates=RateModel(sp, rm.rates, rm.own_context, seen_rates=R1))
            return expected_cost(build_chain(MANUAL_FSM, p2), 300).expected_cost

        fd = (cost(h) - cost(-h)) / (2 * h)
        assert rates[name].d_cost == pytest.approx(fd, rel=1e-5, abs=1e-9)
        checked += 1
    assert checked >= 3


def test_a_centre_lag_models_rate_derivatives_match_central_differences():
    # one rate table serves both m; before black a move onto black is split into its
    # "centre behind" copy, so the derivative is the sum of the two entries
    from pfsm.ratemodel import RateModel
    from tests.pfsm.test_ratemodel import synthetic

    rm = synthetic(8, contexts=False, stuck=False, density=0.2, lag=True)
    params = PRIOR.with_(rates=rm)
    res = sensitivities(MANUAL_FSM, params, horizon_steps=300)
    rates = {e.name: e for e in res.entries if e.kind == "rate"}
    sp = rm.space
    onto_black = [(b, e, s, s2) for b, e, s, s2 in zip(*np.nonzero(rm.rates))
                  if sp.obs_f[s] != 1 and sp.obs_f[s2] == 1 and not sp.lag[s] and not sp.lag[s2]]
    picked = onto_black[:3] + list(zip(*np.nonzero(rm.rates)))[::53][:3]
    for b, e, s, s2 in picked:
        name = f"{('BB', 'LF', 'SP')[b]} {sp.state_names[s]} -> {sp.state_names[s2]}"
        h = 1e-5 * max(rm.rates[b, e, s, s2], 1e-2)

        def cost(delta, b=b, e=e, s=s, s2=s2):
            R = np.array(rm.rates)
            R[b, e, s, s2] += delta
            p2 = PRIOR.with_(rates=RateModel(sp, R, rm.own_context, lag_entry=rm.lag_entry))
            return expected_cost(build_chain(MANUAL_FSM, p2), 300).expected_cost

        fd = (cost(h) - cost(-h)) / (2 * h)
        got = rates[name + " (before black)"].d_cost + rates[name + " (after black)"].d_cost
        assert got == pytest.approx(fd, rel=1e-5, abs=1e-9)
    assert len(onto_black) >= 3


def test_a_pairs_rates_and_its_halves_behaviours_rates_match_central_differences():
    # Braitenberg hands over to light following on grey, which hands back on grey with
    # nothing in range: those states step by the pair's rates, the others by the behaviours'
    from pfsm.ratemodel import RateModel
    from tests.pfsm.test_ratemodel import FLICKER, synthetic

    rm = synthetic(9, contexts=False, stuck=False, density=0.2, pair=True)
    params = PRIOR.with_(rates=rm)
    res = sensitivities(FLICKER, params, horizon_steps=300)
    rates = {e.name: e for e in res.entries if e.kind == "rate"}
    sp = rm.space
    assert sum(n.startswith("BB|LF ") for n in rates) == int(np.count_nonzero(rm.pair_rates))

    def cost(R, P):
        p2 = PRIOR.with_(rates=RateModel(sp, R, rm.own_context, pair_rates=P))
        return expected_cost(build_chain(FLICKER, p2), 300).expected_cost

    moved = 0
    for e, s, s2 in list(zip(*np.nonzero(rm.pair_rates)))[::29][:4]:
        h = 1e-5 * max(rm.pair_rates[e, s, s2], 1e-2)
        up, down = np.array(rm.pair_rates), np.array(rm.pair_rates)
        up[e, s, s2] += h
        down[e, s, s2] -= h
        fd = (cost(rm.rates, up) - cost(rm.rates, down)) / (2 * h)
        got = rates[f"BB|LF {sp.state_names[s]} -> {sp.state_names[s2]}"].d_cost
        assert got == pytest.approx(fd, rel=1e-5, abs=1e-9)
        moved += abs(fd) > 1e-6
    for b, e, s, s2 in list(zip(*np.nonzero(rm.rates[:2])))[::31][:4]:
        h = 1e-5 * max(rm.rates[b, e, s, s2], 1e-2)
        up, down = np.array(rm.rates), np.array(rm.rates)
        up[b, e, s, s2] += h
        down[b, e, s, s2] -= h
        fd = (cost(up, rm.pair_rates) - cost(down, rm.pair_rates)) / (2 * h)
        got = rates[f"{('BB', 'LF')[b]} {sp.state_names[s]} -> {sp.state_names[s2]}"].d_cost
        assert got == pytest.approx(fd, rel=1e-5, abs=1e-9)
    assert moved >= 1


@pytest.mark.parametrize("only_m", [None, 0, 1])
def test_fold_seen_is_the_adjoint_of_expand_seen(only_m):
    """<expand_seen(X), H> = <X, fold_seen(H)>: what lets one Frechet derivative give every
    rate's derivative."""
    from pfsm.defaults import EMBEDDED_PARAMS
    from pfsm.params import load_params
    from pfsm.scenario import DEFAULT_SCENARIO
    from verify.sensitivity import expand_seen, fold_seen

    space = load_params(EMBEDDED_PARAMS, scenario=DEFAULT_SCENARIO).rates.space
    rng = np.random.default_rng(5)
    Z = space.n_states * space.n_contexts
    X, H = rng.normal(size=(Z, Z)), rng.normal(size=(space.n, space.n))
    lhs = float(np.sum(expand_seen(X, space, only_m) * H))
    assert lhs == pytest.approx(float(np.sum(X * fold_seen(H, space, only_m))), rel=1e-12)
