"""The calibrated rate model: its step, its chain, and every microscopic path on it agree."""

import numpy as np
import pytest

from pfsm.chain import build_chain, check_chain
from pfsm.errors import InvalidParams
from pfsm.evaluate import expected_cost
from pfsm.export import export_chain
from pfsm.grammar import MANUAL_FSM, complete, decode, encode
from pfsm.montecarlo import simulate
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, COLLISIONS, FLOORS, NO, OC, OS, PerceptSpace
from pfsm.rank import rank_all
from pfsm.ratemodel import RateModel, rate_model_from_dict
from pfsm.scenario import DEFAULT_SCENARIO

PRIOR = params_from_scenario(DEFAULT_SCENARIO)


def synthetic(seed=0, contexts=True, stuck=True, density=0.3, seen=False, lag=False,
              pair=False):
    """A random rate model over the 15 joint states (and a stuck copy of OC per floor; with
    ``seen``, rates of their own after black was seen; with ``lag``, a "centre behind" copy of
    every state, entered on a share of first arrivals on black; with ``pair``, rates of their
    own for a Braitenberg / light-following pair)."""
    rng = np.random.default_rng(seed)
    obs_f, obs_c = [s // 5 for s in range(15)], [s % 5 for s in range(15)]
    names = [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(15)]
    if stuck:
        obs_f += [0, 1, 2]
        obs_c += [OC] * 3
        names += [f"{FLOORS[f]} OC (stuck)" for f in range(3)]
    lag_of, share = None, None
    if lag:
        S0 = len(names)
        lag_of = [-1] * S0 + list(range(S0))
        names += [f"{n} (centre behind)" for n in names]
        obs_f, obs_c = obs_f * 2, obs_c * 2
        share = np.array([0.3, 0.6, 0.2])
    ctx = ("own", "switched", "start") if contexts else ("",)
    space = PerceptSpace(obs_f, obs_c, names, ctx, 1 if contexts else None, 2 if contexts else 0,
                         lag_of)
    S, E = len(names), len(ctx)
    R = rng.exponential(0.4, (3, E, S, S)) * (rng.random((3, E, S, S)) < density)
    R[2] = 0.0  # stop moves nothing
    if lag:  # the centre catches up (a copy leaves for its plain state) fast
        half = S // 2
        R[:2, :, half + np.arange(half), np.arange(half)] = rng.uniform(2.0, 10.0, (2, E, half))
    pair_rates = None
    if pair:  # the pair's own moves: slower off walls than either behaviour, say
        pair_rates = rng.exponential(0.4, (E, S, S)) * (rng.random((E, S, S)) < density)
    R1 = R * rng.uniform(0.2, 3.0, R.shape) if seen else None  # other rates after black
    return RateModel(space, R, 0, seen_rates=R1, lag_entry=share, pair_rates=pair_rates,
                     pair_lag_entry=0.45 if lag else 0.0)


FSMS = [MANUAL_FSM, decode(complete("[2 1 1 0 2 2 6 6]")), decode(complete("[1 2 1 0 0 6 4 5]")),
        decode(complete("[1 2 1 0 1 0 1 4]"))]  # the last flickers on grey with nothing in range
FLICKER = decode(complete("[1 2 1 0 1 0 1 4]"))
ALTERNATING = decode(complete("[1 2 1 0 0 0 0 0]"))  # hands over both ways on every percept


@pytest.mark.parametrize("contexts, stuck", [(False, False), (True, True)])
def test_the_step_is_a_kernel_and_a_collision_change_starts_an_own_stay(contexts, stuck):
    rm = synthetic(1, contexts, stuck)
    for b in (1, 2, 3):
        Q = rm.generator(b)
        assert np.allclose(Q.sum(axis=1), 0.0) and (Q - np.diag(np.diag(Q)) >= 0).all()
    K = rm.percept_kernels(0.1)
    assert np.allclose(K.sum(axis=2), 1.0) and (K >= 0).all()
    sp = rm.space
    if contexts:  # from a switched stay, a move that changes c lands in the own context
        Kz = rm.step_kernels(0.1)[0]
        s, s2 = sp.obs_c.tolist().index(NO), sp.obs_c.tolist().index(OS)
        src = sp.switched * sp.n_states + s
        assert Kz[src, sp.switched * sp.n_states + s2] < 1e-3 * Kz[src, 0 * sp.n_states + s2] + 1e-15
    # m: black seen never falls back, and landing on black sets it
    black = np.flatnonzero(sp.floor == BF)
    assert np.all(K[:, :, (sp.floor == BF) & (sp.seen == 0)] == 0)
    assert np.all(K[:, sp.seen == 1][:, :, sp.seen == 0] == 0) and black.size


@pytest.mark.parametrize("seen, lag, pair", [(False, False, False), (True, False, False),
                                             (False, True, False), (False, True, True)])
def test_chain_monte_carlo_and_storm_agree_on_a_rate_model(tmp_path, seen, lag, pair):
    from verify import storm

    params = PRIOR.with_(rates=synthetic(2, seen=seen, lag=lag, pair=pair))
    for fsm in FSMS + ([ALTERNATING] if pair else []):
        chain = build_chain(fsm, params)
        check_chain(chain)
        assert chain.percepts is not None and len(set(chain.state_names())) == chain.n_states
        exact = expected_cost(chain).expected_cost
        mc = simulate(fsm, params, runs=4000, rng=3)
        assert abs(mc.mean - exact) < 4.5 * mc.std_error
        for fmt, suffix in (("drn", "drn"), ("prism", "pm")):
            res = export_chain(chain, tmp_path / f"m.{suffix}", fmt)
            model = storm.build_from_drn(res.path) if fmt == "drn" else storm.build_from_prism(res.path)
            assert storm.check_initial(model, res.storm_property) / 1200 == pytest.approx(exact, abs=1e-9)


def test_a_behaviour_switch_lands_in_the_switched_context():
    params = PRIOR.with_(rates=synthetic(3))
    chain = build_chain(MANUAL_FSM, params)
    sp = chain.space
    P = chain.P
    B = np.array(MANUAL_FSM.behaviors)
    for i, j in zip(*np.nonzero(P)):
        qi, qj = chain.states[i, 0], chain.states[j, 0]
        if B[qi] != B[qj]:
            assert sp.context[chain.percepts[j]] == sp.switched


def test_a_handover_undone_on_the_same_percept_keeps_the_stays_context():
    # Braitenberg hands over to light following on grey, which hands back on grey with
    # nothing in range: on those percepts the two slots alternate every control step
    from pfsm.chain import next_state_table
    from pfsm.kernels import switches

    params = PRIOR.with_(rates=synthetic(3))
    chain = build_chain(FLICKER, params)
    sp = chain.space
    nq = next_state_table(FLICKER, sp)
    sw = switches(nq, np.array(FLICKER.behaviors))
    assert sw.any() and (~sw & (nq != np.arange(2)[:, None])).any()  # both kinds occur
    B = np.array(FLICKER.behaviors)
    kinds, kept = set(), 0
    for i, j in zip(*np.nonzero(chain.P)):
        qi, qj, pj = chain.states[i, 0], chain.states[j, 0], chain.percepts[j]
        if B[qi] != B[qj]:
            flicker = nq[qj, pj] == qi
            kinds.add(bool(flicker))
            if flicker:
                assert sp.context[pj] == sp.context[chain.percepts[i]] or \
                    sp.context[pj] == 0  # kept, or a move of c set "own" inside the step
                kept += sp.context[pj] != sp.switched
            else:
                assert sp.context[pj] == sp.switched
    assert kinds == {True, False} and kept > 0


@pytest.mark.parametrize("lag, pair", [(False, False), (True, False), (False, True)])
def test_the_ranking_equals_one_chain_per_vector(lag, pair):
    params = PRIOR.with_(rates=synthetic(4, density=0.15, lag=lag, pair=pair))
    res = rank_all(params)
    flick = np.flatnonzero((res.vectors == encode(FLICKER)[:8]).all(axis=1))
    assert flick.size == 1
    rng = np.random.default_rng(0)
    for i in np.r_[flick, rng.choice(res.n_vectors, 60, replace=False)]:
        chain = build_chain(decode(complete(res.vectors[i].astype(float))), params)
        assert expected_cost(chain).expected_cost == pytest.approx(res.costs[i], abs=1e-12)


@pytest.mark.parametrize("lag", [False, True])
def test_the_file_block_round_trips_and_bad_blocks_name_the_entry(lag):
    rm = synthetic(5, lag=lag, pair=lag)
    back = rate_model_from_dict(rm.to_dict(), where="P.json")
    assert np.array_equal(back.rates, rm.rates)
    assert (back.pair_rates is None) == (not lag)
    if lag:
        assert np.array_equal(back.pair_rates, rm.pair_rates)
        assert back.pair_lag_entry == rm.pair_lag_entry
        assert np.allclose(back.pair_percept_kernel(0.1), rm.pair_percept_kernel(0.1))
        bad = rm.to_dict()
        bad["pair"]["behaviors"] = ["BB", "SP"]
        with pytest.raises(InvalidParams, match="rate_model.pair"):
            rate_model_from_dict(bad, where="P.json")
        bad = rm.to_dict()
        bad["pair"]["lag_entry"] = 1.5
        with pytest.raises(InvalidParams, match=r"pair.lag_entry = 1.5"):
            rate_model_from_dict(bad, where="P.json")
    assert np.array_equal(back.space.lag_of, rm.space.lag_of)
    assert (back.lag_entry is None) == (not lag)
    assert np.allclose(back.percept_kernels(0.1), rm.percept_kernels(0.1))
    bad = rm.to_dict()
    bad["moves"]["LF"][0]["rate_per_s"] = -1.0
    with pytest.raises(InvalidParams, match=r"rate_model.moves.LF\[0\].rate_per_s"):
        rate_model_from_dict(bad, where="P.json")
    with pytest.raises(InvalidParams, match="kind"):
        rate_model_from_dict({"kind": "other"}, where="P.json")


def test_a_first_arrival_on_black_leaves_the_centre_behind_at_its_share_only_before_black():
    rm = synthetic(6, contexts=False, stuck=False, lag=True)
    sp = rm.space
    gf, bf = 0 * 5 + NO, 1 * 5 + NO
    lag_bf = int(sp.lag_copy[bf])
    for b in (1, 2):
        total = rm.rates[b - 1, 0, gf, bf] + rm.rates[b - 1, 0, gf, lag_bf]
        Q0, Q1 = rm.generator(b, 0), rm.generator(b, 1)
        share = rm.lag_entry[b - 1]
        # before black: the share goes to the copy; after: every arrival is plain
        assert Q0[gf, lag_bf] == pytest.approx(rm.rates[b - 1, 0, gf, lag_bf]
                                               + share * rm.rates[b - 1, 0, gf, bf])
        assert Q0[gf, bf] == pytest.approx((1 - share) * rm.rates[b - 1, 0, gf, bf])
        assert Q1[gf, bf] == pytest.approx(rm.rates[b - 1, 0, gf, bf])
        assert Q0[gf, bf] + Q0[gf, lag_bf] == pytest.approx(total)
    # a copy reads as black seen for the FSM, as not seen for the cost
    p = sp.index(lag_bf, 1)
    assert sp.seen[p] == 1 and sp.cost_seen[p] == 0 and sp.observable[p] == sp.index(bf, 1)
    K = rm.percept_kernels(0.1)
    landing_on_copy = sp.lag[sp.state]
    assert np.all(K[:, :, landing_on_copy & (sp.seen == 0)] == 0)  # a copy sets black seen


def test_a_stop_on_the_sensors_black_pays_as_not_seen_in_chain_and_monte_carlo():
    # Braitenberg until black floor, then stop: a stop with the centre behind never catches
    # up (stop moves nothing), so it pays 1 per step instead of 0.5
    rm = synthetic(7, contexts=True, stuck=True, lag=True)
    fsm = decode(complete("[1 3 1 1 5 0 0 0]"))
    chain = build_chain(fsm, PRIOR.with_(rates=rm))
    exact = expected_cost(chain).expected_cost
    none = RateModel(rm.space, rm.rates, 0, lag_entry=np.zeros(3))
    exact0 = expected_cost(build_chain(fsm, PRIOR.with_(rates=none))).expected_cost
    assert exact > exact0
    sp = chain.space
    stopped = (chain.states[:, 0] == 1) & sp.lag[sp.state[chain.percepts]]
    assert stopped.any()
    for i in np.flatnonzero(stopped):  # it stays, and pays as black not seen: 1 per step
        assert chain.P[i, i] == pytest.approx(1.0) and chain.reward[i] == pytest.approx(1.0)
        assert chain.states[i, 3] == 0 and not chain.labels["black_seen"][i]
    mc = simulate(fsm, PRIOR.with_(rates=rm), runs=4000, rng=1)
    assert abs(mc.mean - exact) < 4.5 * mc.std_error


def test_a_centre_behind_copy_must_copy_a_plain_state_once():
    names = ["GF NO", "BF NO", "WF NO", "BF NO (centre behind)"]
    with pytest.raises(ValueError, match="centre behind"):
        PerceptSpace([0, 1, 2, 0], [0, 0, 0, 0], names, lag_of=[-1, -1, -1, 1])
    with pytest.raises(InvalidParams, match="lag_entry"):
        RateModel(synthetic(1, lag=False).space, synthetic(1).rates, 0, lag_entry=np.ones(3))


def test_the_structural_checks_read_what_the_fsm_perceives_on_centre_behind_states():
    # a "centre behind" state on black shows m = 0 to the cost, m = 1 to the FSM; the
    # chain checks read the FSM's side
    from verify.structure import structural_findings

    params = PRIOR.with_(rates=synthetic(9, lag=True))
    for fsm in FSMS + [decode(complete("[1 3 1 1 5 0 0 0]"))]:
        chain = build_chain(fsm, params)
        behind = chain.space.lag[chain.space.state[chain.percepts]]
        assert behind.any()
        read = chain.fsm_states
        assert (read[behind, 3] == 1).all() and (chain.states[~behind] == read[~behind]).all()
        assert ((chain.states[:, 1] == BF) & (chain.states[:, 3] == 0)).any()
        structural_findings(fsm, chain)  # every check runs on the FSM's percepts


def test_a_pair_alternating_on_every_percept_steps_by_the_pairs_kernel_alone():
    # the FSM hands over both ways on every percept: every state is half of the pair, so the
    # chain's step, summed over the slot, is the pair's kernel row, whatever the slot
    from pfsm.chain import next_state_table
    from pfsm.kernels import paired

    rm = synthetic(11, pair=True)
    params = PRIOR.with_(rates=rm)
    sp = rm.space
    nq = next_state_table(ALTERNATING, sp)
    assert paired(nq, np.array(ALTERNATING.behaviors)).all()
    chain = build_chain(ALTERNATING, params)
    K = rm.pair_percept_kernel(params.dt_s)
    for i in range(chain.n_states):
        row = np.zeros(sp.n)
        np.add.at(row, chain.percepts, chain.P[i])
        assert np.allclose(row, K[chain.percepts[i]], atol=1e-12)
    # with the pair's rates set to the light follower's, a pair half in slot 1 (LF) steps
    # exactly as light following does
    lf = RateModel(sp, rm.rates, 0, pair_rates=rm.rates[1])
    chain = build_chain(ALTERNATING, PRIOR.with_(rates=lf))
    K_lf = lf.percept_kernels(params.dt_s)[1]
    for i in np.flatnonzero(chain.states[:, 0] == 1):
        row = np.zeros(sp.n)
        np.add.at(row, chain.percepts, chain.P[i])
        assert np.allclose(row, K_lf[chain.percepts[i]], atol=1e-12)


def test_pair_rates_change_only_the_fsms_that_alternate_on_a_percept():
    with_pair = PRIOR.with_(rates=synthetic(12, pair=True))
    without = PRIOR.with_(rates=synthetic(12, pair=False))
    # Fig. 2 hands over on different percepts each way; Braitenberg then stop is no pair
    for fsm in (MANUAL_FSM, decode(complete("[1 3 1 1 5 0 0 0]"))):
        a, b = build_chain(fsm, with_pair), build_chain(fsm, without)
        assert np.array_equal(a.P, b.P)
    # grey with nothing in range; white once black was seen; every percept
    for fsm in (FLICKER, decode(complete("[2 1 1 0 2 2 6 6]")), ALTERNATING):
        a = expected_cost(build_chain(fsm, with_pair)).expected_cost
        b = expected_cost(build_chain(fsm, without)).expected_cost
        assert abs(a - b) > 1e-3
