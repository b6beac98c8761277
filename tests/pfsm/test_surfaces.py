"""Response surfaces: the file's model at the defaults, the model of a whole vector, refusals,
the file block, the fast exponential, and the exact derivatives against central differences."""

import json
import math
import pickle
import re

import numpy as np
import pytest
from scipy.linalg import expm

from pfsm.chain import build_chain, check_chain
from pfsm.cli.main import main
from pfsm.correction import LocalCorrection, kernel_ratio
from pfsm.errors import InvalidParams
from pfsm.evaluate import expected_cost
from pfsm.grammar import MANUAL_FSM, FsmShape, complete, decode
from pfsm.montecarlo import simulate
from pfsm.params import load_params
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import (
    DEFAULT_INPUTS,
    UNSEEN_LEVEL,
    expm_small,
    fsm_inputs,
    load_surfaces,
    specialise,
    surfaces_from_dict,
)
from tests.pfsm import surface_files

VECTORS = ["[1 2 1 0 4 6 3 3 0.8 0.3 0.7 0 0.3 0.35 0.3 0.3]",
           "[2 1 1 0 3 0 4 0 0.6 0 0.4 0.5 0.45 0.25 0.45 0.25]",
           "[1 2 1 0 0 5 1 2 0.54 0.47 0.3 0 0.25 0.3 0.9 0.74]"]


@pytest.fixture(scope="module")
def pfile(tmp_path_factory):
    return surface_files.write(tmp_path_factory.mktemp("surf") / "P.json")


@pytest.fixture(scope="module")
def model(pfile):
    return load_params(pfile, scenario=DEFAULT_SCENARIO), \
        load_surfaces(pfile, scenario=DEFAULT_SCENARIO)


def _cost(fsm, params, surf):
    return expected_cost(build_chain(fsm, specialise(params, surf, fsm).params)).expected_cost


def test_a_discrete_only_vector_is_the_files_model(model):
    params, surf = model
    for v in ("[1 2 1 0 4 6 3 3]", "[2 1 1 0 2 4 0 6]", "[1 1 0 1 0 4 6 4]", "[3 2 1 0 5 0 6 0]"):
        fsm = decode(complete(v))
        sp = specialise(params, surf, fsm)
        assert sp.params is params and not sp.approximations
        assert _cost(fsm, params, surf) == expected_cost(build_chain(fsm, params)).expected_cost
    assert specialise(params, surf, MANUAL_FSM).params is params


def test_the_moved_model_is_the_anchor_times_the_surface(model):
    params, surf = model
    fsm = decode(VECTORS[0])
    sp = specialise(params, surf, fsm)
    x = sp.inputs
    R0, R = params.rates.rates, sp.params.rates.rates
    assert (R[R0 > 0] > 0).all()  # a move the file shows never closes
    b = 0
    e, s, s2 = (int(i[0]) for i in np.nonzero(R0[0]))
    sf = surf.rates[("BB", surface_files.NAMES[s], surface_files.NAMES[s2])]
    assert R[b, e, s, s2] == pytest.approx(R0[b, e, s, s2] * np.exp(surf.delta(sf, x)))
    assert sp.sensing_m == pytest.approx(0.0762, abs=1e-4)
    chain = build_chain(fsm, sp.params)
    check_chain(chain)
    mc = simulate(fsm, sp.params, runs=3000, rng=2)
    assert abs(mc.mean - expected_cost(chain).expected_cost) < 4.5 * mc.std_error
    pickle.loads(pickle.dumps(sp.params))  # moved models travel to worker processes


def test_the_numpy_exponential_is_scipys():
    rng = np.random.default_rng(0)
    for scale in (0.01, 1.0, 30.0):
        A = rng.normal(0, scale, (20, 20))
        assert np.allclose(expm_small(A), expm(A), rtol=1e-10, atol=1e-12 * np.abs(expm(A)).max())


def test_refusals_name_the_input_and_its_range(model, tmp_path):
    params, surf = model
    held = specialise(params, surf, decode("[1 2 1 0 4 6 3 3 0.01 0.3 0.7 0 0.3 0.35 0.3 0.3]"))
    assert held.inputs["a_BB"] == 0.1  # far outside: read at the range's edge, and said
    assert re.search(r"a_BB = 0.01 lies outside .* \[0.1, 1\] .*edge 0.1", held.extrapolated[0])
    sp = specialise(params, surf, decode("[1 2 1 0 4 6 3 3 0.01 0.3 0.7 0 0.3 0.35 0.3 0.3]"),
                    extrapolate=True)
    assert "a_BB = 0.01" in sp.extrapolated[0] and sp.inputs["a_BB"] == 0.01
    near = specialise(params, surf, decode("[1 2 1 0 4 6 3 3 0.08 0.3 0.7 0 0.3 0.35 0.3 0.3]"))
    assert near.extrapolated  # within the tolerance: allowed, recorded
    other = DEFAULT_SCENARIO.with_(obstacle_count=5)
    with pytest.raises(InvalidParams, match="another scenario .*obstacle_count"):
        load_surfaces(surface_files.write(tmp_path / "P.json"), scenario=other)
    big = FsmShape(2, 2, 1, 1)
    with pytest.raises(InvalidParams, match="1 and 1"):
        specialise(params, surf, decode(complete("[1 2 1 0 4 6 3 3]", big), big))


def test_the_command_line_answers_far_outside_and_says_where_it_read(pfile, capsys):
    v = "[1 2 1 0 4 6 3 3 0.01 0.3 0.7 0 0.3 0.35 0.3 0.3]"
    assert main(["cost", v, "--params", str(pfile), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["continuous"]["inputs"]["a_BB"] == 0.1 and "edge" in out["continuous"]["extrapolated"][0]
    assert main(["cost", v, "--params", str(pfile), "--extrapolate", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["continuous"]["extrapolated"] and out["continuous"]["inputs"]["a_BB"] == 0.01


def test_the_block_round_trips(model):
    params, surf = model
    back = surfaces_from_dict(json.loads(json.dumps(surf.to_dict())), where="P.json")
    fsm = decode(VECTORS[1])
    assert _cost(fsm, params, back) == _cost(fsm, params, surf)
    with pytest.raises(InvalidParams, match="surfaces.kind"):
        surfaces_from_dict({"kind": "x"}, where="P.json")


def test_two_slots_of_one_behaviour_are_read_apart_and_two_distances_named(model):
    params, surf = model
    sp = specialise(params, surf, decode("[1 1 1 0 3 0 4 0 0.5 0.3 0.7 0.4 0.3 0.3 0.5 0.5]"))
    assert not any("slot 1 (BB)" in a for a in sp.approximations)
    assert sp.params.slots is not None and sp.params.slots[0] is None
    assert any("read at" in a for a in sp.approximations)
    # without surfaces the second slot is still read with the first slot's parameters
    bare = specialise(params, None, decode("[1 1 1 0 3 0 4 0 0.5 0.3 0.7 0.4 0.3 0.3 0.5 0.5]"))
    assert any("slot 1 (BB)" in a for a in bare.approximations) and bare.params.slots is None


def test_a_threshold_that_changes_no_slot_moves_nothing(model):
    # Braitenberg alone: its "in range and not in range" transitions never fire, so their
    # threshold changes nothing on the robot and must change nothing in the model
    params, surf = model
    costs = []
    for p in (0.25, 0.6, 0.9):
        fsm = decode(f"[1 1 1 0 3 4 3 4 0.8 0.3 0.8 0.3 {p} {p} {p} {p}]")
        sp = specialise(params, surf, fsm)
        assert sp.inputs["p_range"] == 0.25  # the default: no live transition reads it
        costs.append(_cost(fsm, params, surf))
    assert costs[0] == costs[1] == costs[2]
    live = decode("[1 1 1 0 3 4 3 4 0.8 0.3 0.8 0.3 0.6 0.9 0.6 0.9]")
    assert specialise(params, surf, live).inputs["p_range"] == 0.6


def _with_correction(surf, seed=0, bandwidth=0.6, pseudo=3.0, behaviors=("BB", "LF")):
    """``surf`` with a local correction of random counts at six points of the box."""
    import dataclasses

    rng = np.random.default_rng(seed)
    lo = np.array([i.low for i in surf.inputs])
    hi = np.array([i.high for i in surf.inputs])
    pts = lo + (hi - lo) * rng.random((6, len(lo)))
    moves = {b: rng.poisson(4.0, (6, 3, 15, 15)).astype(float) for b in behaviors}
    expo = {b: rng.exponential(20.0, (6, 3, 15)) for b in behaviors}
    return dataclasses.replace(surf, correction=LocalCorrection(pts, moves, expo, bandwidth,
                                                                pseudo), _cache={})


@pytest.fixture(scope="module")
def corrected(leveled):
    params, surf = leveled
    return params, _with_correction(surf)


def test_the_kernel_ratio_is_its_formula_and_its_derivative():
    Z = np.array([[0.0, 0.0], [1.0, -0.5]])
    n = np.array([[4.0, 0.0], [10.0, 2.0]])
    E = np.array([[2.0, 1.0], [5.0, 8.0]])
    z = np.array([0.3, 0.1])
    c, dc = kernel_ratio(z, Z, n, E, 0.5, 3.0)
    w = np.exp(-0.5 * ((z - Z) ** 2).sum(1) / 0.25)
    assert c == pytest.approx((w @ n + 3.0) / (w @ E + 3.0), rel=1e-14)
    for k in range(2):
        e = np.eye(2)[k] * 1e-6
        fd = (kernel_ratio(z + e, Z, n, E, 0.5, 3.0)[0]
              - kernel_ratio(z - e, Z, n, E, 0.5, 3.0)[0]) / 2e-6
        assert dc[k] == pytest.approx(fd, abs=1e-8)
    # far from every point the ratio is the pseudo-events' 1
    assert kernel_ratio(np.array([40.0, 40.0]), Z, n, E, 0.5, 3.0)[0] == pytest.approx(1.0)


def test_the_correction_keeps_the_defaults_and_follows_the_points(leveled, corrected):
    params, plain = leveled
    _, surf = corrected
    for v in ("[1 2 1 0 4 6 3 3]", "[1 1 0 1 0 4 6 4]"):
        fsm = decode(complete(v))
        assert specialise(params, surf, fsm).params is params
    # at a design point, with a narrow kernel and many counts, Braitenberg's rates follow the
    # point's counts over its expected counts (divided by the ratio at the defaults)
    sharp = _with_correction(plain, bandwidth=0.05, pseudo=1e-9, behaviors=("BB",))
    row = sharp.correction.points[2]
    x = dict(zip([i.name for i in sharp.inputs], row))
    fsm = decode(f"[1 2 1 0 4 6 3 3 {x['a_BB']} {x['d_BB']} {x['a_LF']} 0 "
                 f"{x['p_range']} 0.35 {x['p_range']} {x['p_range']}]")
    moved = specialise(params, sharp, fsm).params.rates.rates
    alone = specialise(params, plain, fsm).params.rates.rates
    g = sharp.correction_factors(params.rates, x)[0][0]
    data = sharp._correction_data(params.rates)[0]
    c0 = data[4]
    expected = data[3][2]
    ok = (expected > 1.0) & (alone[0, :, :15, :15] > 0)
    ratio = sharp.correction.moves["BB"][2][ok] / expected[ok]
    assert ok.sum() > 50 and np.allclose(g[ok], ratio / c0[ok], rtol=1e-6, atol=1e-8)
    assert np.allclose(moved[0, :, :15, :15], alone[0, :, :15, :15] * g)
    assert np.array_equal(moved[1], alone[1])  # light following is not corrected here


def test_the_correction_round_trips_and_refuses_bad_counts(corrected, tmp_path):
    params, surf = corrected
    back = surfaces_from_dict(json.loads(json.dumps(surf.to_dict())), where="here")
    for v in VECTORS:
        fsm = decode(v)
        assert _cost(fsm, params, back) == pytest.approx(_cost(fsm, params, surf), abs=1e-10)
    block = json.loads(json.dumps(surf.to_dict()))
    block["correction"]["behaviors"]["BB"]["exposure_s"] = [[[1.0]]]
    with pytest.raises(InvalidParams, match="correction of BB"):
        surfaces_from_dict(block, where="here")


def _with_centre_lag(rm):
    """``rm`` with a "centre behind" copy of every state: copies move as their states, the
    centre catches up at 4 per s, a share of first arrivals on black leaves it behind."""
    from pfsm.percepts import PerceptSpace
    from pfsm.ratemodel import RateModel

    sp = rm.space
    S, E = sp.n_states, sp.n_contexts
    space = PerceptSpace(list(sp.obs_f) * 2, list(sp.obs_c) * 2,
                         list(sp.state_names) + [f"{n} (centre behind)" for n in sp.state_names],
                         sp.contexts, sp.switched, sp.start_context, [-1] * S + list(range(S)))
    R = np.zeros((3, E, 2 * S, 2 * S))
    R[:, :, :S, :S] = R[:, :, S:, S:] = rm.rates
    R[:2, :, S + np.arange(S), np.arange(S)] = 4.0
    return RateModel(space, R, rm.own_context, rm.step_cost, rm.name, None,
                     np.array([0.3, 0.5, 0.2]))


def _with_pair(params, surf):
    """``params`` with rates of their own for a Braitenberg / light-following pair, and
    ``surf`` with leveled surfaces for them in both behaviours' inputs."""
    import dataclasses

    from pfsm.surfaces import PAIR_INPUTS, PAIR_NAME, Surface, features

    rm = params.rates
    rng = np.random.default_rng(21)
    pair = 0.5 * (rm.rates[0] + rm.rates[1]) * rng.uniform(0.2, 2.0, rm.rates.shape[1:])
    m = features(np.zeros(len(PAIR_INPUTS)), 2)[0].size
    rates = dict(surf.rates)
    for (b, a, t) in list(surf.rates):
        if b == "BB":
            coef = rng.normal(0, 0.3, m)
            lv = np.log(rng.exponential(0.3, 1))
            rates[(PAIR_NAME, a, t)] = Surface(PAIR_INPUTS, 2, coef, None, "log", levels=lv,
                                               bounds=(coef[0] - 0.3, coef[0] + 0.3))
    return (params.with_(rates=dataclasses.replace(rm, pair_rates=pair)),
            dataclasses.replace(surf, rates=rates, _cache={}))


#: Braitenberg hands over on grey, light following hands back on grey with nothing in range
PAIRED = "[1 2 1 0 1 0 1 4 0.6 0.3 0.7 0 0.3 0.25 0.3 0.3]"


@pytest.mark.parametrize("which", ["model", "leveled", "split", "corrected", "corrected split",
                                   "lag", "pair", "pair lag"])
def test_derivatives_match_central_differences(which, request):
    import dataclasses

    from verify.continuous import continuous_gradient

    params, surf = request.getfixturevalue(
        {"model": "model", "corrected": "corrected", "corrected split": "corrected"}
        .get(which, "leveled"))
    vectors = VECTORS
    if which.startswith("pair"):
        params, surf = _with_pair(params, surf)
        vectors = [PAIRED]
        moved = specialise(params, surf, decode(PAIRED)).params.rates.pair_rates
        assert not np.allclose(moved, params.rates.pair_rates)
    if which.endswith("split"):  # rates of their own after black
        rm = params.rates
        params = params.with_(rates=dataclasses.replace(rm, seen_rates=rm.rates * 1.7))
    if which.endswith("lag"):  # the centre behind the sensors: one table, split before black
        pair = params.rates.pair_rates
        lagged = _with_centre_lag(params.rates)
        if pair is not None:
            S = pair.shape[1]
            big = np.zeros((pair.shape[0], 2 * S, 2 * S))
            big[:, :S, :S] = big[:, S:, S:] = pair
            lagged = dataclasses.replace(lagged, pair_rates=big, pair_lag_entry=0.4)
        params = params.with_(rates=lagged)
        assert params.space.has_lag
    for v in vectors:
        fsm = decode(v)
        g = continuous_gradient(fsm, params, surf)
        assert g.cost == pytest.approx(_cost(fsm, params, surf), abs=1e-12)
        assert g.positions
        vec = fsm.vector.astype(float)
        for j in range(8, 16):
            h = 1e-5
            if not h <= vec[j] <= 1 - h:
                continue
            a, b = vec.copy(), vec.copy()
            a[j] += h
            b[j] -= h
            fd = (_cost(decode(a), params, surf) - _cost(decode(b), params, surf)) / (2 * h)
            assert g.d_vector[j] == pytest.approx(fd, abs=1e-7), (v, j)


def test_defaults_have_every_input():
    assert set(DEFAULT_INPUTS) == {"a_BB", "d_BB", "a_LF", "p_range"}


@pytest.fixture(scope="module")
def leveled(tmp_path_factory):
    p = surface_files.write(tmp_path_factory.mktemp("lev") / "P.json", levels=True)
    return load_params(p, scenario=DEFAULT_SCENARIO), load_surfaces(p, scenario=DEFAULT_SCENARIO)


def test_rates_after_black_move_as_the_rates_before_it(leveled):
    """A file with rates of their own after black keeps them under the surfaces: a falling
    move keeps its ratio to the rate before black, a rising one gains what it gains, and a
    discrete-only vector still costs the file's cost."""
    import dataclasses

    params, surf = leveled
    rm = params.rates
    split = params.with_(rates=dataclasses.replace(rm, seen_rates=rm.rates * 1.5))
    sp = specialise(split, surf, decode(VECTORS[0]))
    moved = sp.params.rates
    assert moved.seen_rates is not None
    fell = (moved.rates <= rm.rates) & (rm.rates > 0)
    rose = moved.rates > rm.rates
    assert fell.any() and rose.any()
    np.testing.assert_allclose(moved.seen_rates[fell], moved.rates[fell] * 1.5, rtol=1e-12)
    # a rising move with a design rate gains the same amount; one without, the same ratio
    gains = np.isclose(moved.seen_rates - moved.rates, 0.5 * rm.rates, rtol=1e-9, atol=1e-12)
    scales = np.isclose(moved.seen_rates, 1.5 * moved.rates, rtol=1e-9, atol=1e-12)
    assert (gains | scales)[rose].all() and (gains & ~scales)[rose].any()
    assert not np.allclose(moved.step_kernels(0.1, 1), moved.step_kernels(0.1, 0))
    fsm = decode(complete("[1 2 1 0 4 6 3 3]"))
    file_cost = expected_cost(build_chain(fsm, split)).expected_cost
    assert _cost(fsm, split, surf) == pytest.approx(file_cost, abs=1e-12)


def test_moving_a_rate_is_the_identity_at_ratio_one_and_never_explodes():
    from pfsm.surfaces import move_rates

    r0, base = np.array([0.0006, 2.0, 0.0]), np.array([1e-5, 1.8, 0.01])
    rate, weight = move_rates(r0, base, np.ones(3))
    np.testing.assert_array_equal(rate, r0)
    # a rare move whose design rate at the defaults is tiny gains little from a huge ratio
    up, _ = move_rates(r0, base, np.full(3, 5e4))
    assert up[0] == pytest.approx(0.0006 + 1e-5 * (5e4 - 1))
    assert up[0] < 1.0 and up[2] == pytest.approx(0.01 * (5e4 - 1))  # a closed move opens
    down, _ = move_rates(r0, base, np.full(3, 0.25))
    np.testing.assert_allclose(down, r0 * 0.25)  # falling rates scale, so they never close
    # the weight is the derivative with respect to the log-ratio, on both sides of 1
    for q in (0.5, 3.0):
        h = 1e-6
        hi, _ = move_rates(r0, base, np.full(3, q * math.exp(h)))
        lo, _ = move_rates(r0, base, np.full(3, q * math.exp(-h)))
        np.testing.assert_allclose((hi - lo) / (2 * h), move_rates(r0, base, np.full(3, q))[1],
                                   rtol=1e-6, atol=1e-12)


def test_a_move_the_file_never_shows_opens_where_the_design_saw_it(model, leveled):
    fsm = decode(VECTORS[0])
    params, surf = model  # no levels: closed moves stay closed, open ones scale
    R0, R = params.rates.rates, specialise(params, surf, fsm).params.rates.rates
    assert ((R0 == 0) == (R == 0)).all()
    params, surf = leveled
    R0, R = params.rates.rates, specialise(params, surf, fsm).params.rates.rates
    opened = (R0 == 0) & (R > 0)
    assert opened.any()
    for b, e, s, s2 in zip(*np.nonzero(opened)):
        sf = surf.rates[(("BB", "LF", "SP")[b], surface_files.NAMES[s], surface_files.NAMES[s2])]
        assert sf.levels[e] != UNSEEN_LEVEL  # only in a context the design saw it in
    chain = build_chain(fsm, specialise(params, surf, fsm).params)
    check_chain(chain)


def test_a_rate_surface_is_read_clamped_to_its_bounds(leveled):
    from pfsm.surfaces import rate_ratios

    params, surf = leveled
    x = fsm_inputs(decode(VECTORS[0]))[0]
    clamped = 0
    for (key, _idx, C), t in zip(surf.compiled_rates(params.rates),
                                surf.compiled_rate_terms(params.rates)):
        _, ratio, inside = rate_ratios(C, surf.feature_deltas({key}, x)[key][0], t)
        _, lo, hi, s0 = t
        assert (np.log(ratio) >= lo - s0 - 1e-12).all() and (np.log(ratio) <= hi - s0 + 1e-12).all()
        clamped += int((~inside).sum())
    assert clamped > 0
