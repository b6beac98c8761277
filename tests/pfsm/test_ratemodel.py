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


def synthetic(seed=0, contexts=True, stuck=True, density=0.3, seen=False):
    """A random rate model over the 15 joint states (and a stuck copy of OC per floor; with
    ``seen``, rates of their own after black was seen)."""
    rng = np.random.default_rng(seed)
    obs_f, obs_c = [s // 5 for s in range(15)], [s % 5 for s in range(15)]
    names = [f"{FLOORS[s // 5]} {COLLISIONS[s % 5]}" for s in range(15)]
    if stuck:
        obs_f += [0, 1, 2]
        obs_c += [OC] * 3
        names += [f"{FLOORS[f]} OC (stuck)" for f in range(3)]
    ctx = ("own", "switched", "start") if contexts else ("",)
    space = PerceptSpace(obs_f, obs_c, names, ctx, 1 if contexts else None, 2 if contexts else 0)
    S, E = len(names), len(ctx)
    R = rng.exponential(0.4, (3, E, S, S)) * (rng.random((3, E, S, S)) < density)
    R[2] = 0.0  # stop moves nothing
    if not seen:
        return RateModel(space, R, 0)
    R1 = R * rng.uniform(0.2, 3.0, R.shape)  # the same moves, at other rates after black
    return RateModel(space, R, 0, seen_rates=R1)


FSMS = [MANUAL_FSM, decode(complete("[2 1 1 0 2 2 6 6]")), decode(complete("[1 2 1 0 0 6 4 5]")),
        decode(complete("[1 2 1 0 1 0 1 4]"))]  # the last flickers on grey with nothing in range
FLICKER = decode(complete("[1 2 1 0 1 0 1 4]"))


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


@pytest.mark.parametrize("seen", [False, True])
def test_chain_monte_carlo_and_storm_agree_on_a_rate_model(tmp_path, seen):
    from verify import storm

    params = PRIOR.with_(rates=synthetic(2, seen=seen))
    for fsm in FSMS:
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


def test_the_ranking_equals_one_chain_per_vector():
    params = PRIOR.with_(rates=synthetic(4, density=0.15))
    res = rank_all(params)
    flick = np.flatnonzero((res.vectors == encode(FLICKER)[:8]).all(axis=1))
    assert flick.size == 1
    rng = np.random.default_rng(0)
    for i in np.r_[flick, rng.choice(res.n_vectors, 60, replace=False)]:
        chain = build_chain(decode(complete(res.vectors[i].astype(float))), params)
        assert expected_cost(chain).expected_cost == pytest.approx(res.costs[i], abs=1e-12)


def test_the_file_block_round_trips_and_bad_blocks_name_the_entry():
    rm = synthetic(5)
    back = rate_model_from_dict(rm.to_dict(), where="P.json")
    assert np.array_equal(back.rates, rm.rates)
    assert np.allclose(back.percept_kernels(0.1), rm.percept_kernels(0.1))
    bad = rm.to_dict()
    bad["moves"]["LF"][0]["rate_per_s"] = -1.0
    with pytest.raises(InvalidParams, match=r"rate_model.moves.LF\[0\].rate_per_s"):
        rate_model_from_dict(bad, where="P.json")
    with pytest.raises(InvalidParams, match="kind"):
        rate_model_from_dict({"kind": "other"}, where="P.json")
