"""MDPSO: search space, diversity formulas, the move, and optimisation of noisy test functions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import Bounds
from scipy.stats import chisquare

from pfsm.errors import SynthesisError
from synth.mdpso import (
    MdpsoSettings,
    default_n_particles,
    initial_swarm,
    mdpso_move,
    snap_discrete,
    swarm_diversity,
)
from synth.pso_ocba import PsoOcbaSettings, minimize_pso_ocba
from synth.space import SearchSpace
from tests.synth import problems

# ---------------------------------------------------------------------------- search space


def test_space_from_scipy_bounds_and_integrality():
    s = SearchSpace.from_bounds(Bounds([0, -1.5, 0], [1, 2.5, 3]), integrality=[0, 1, 0])
    assert s.n_dims == 3
    assert s.discrete.tolist() == [False, True, False]
    assert s.values[1].tolist() == [-1.0, 0.0, 1.0, 2.0]
    assert s.n_values.tolist() == [0, 4, 0]


def test_space_explicit_values_and_round_trip():
    s = SearchSpace.from_bounds(
        ([0, 0], [1, 1]), values={1: [0.75, 0.25, 0.5]}, categorical=[False, True]
    )
    assert s.values[1].tolist() == [0.25, 0.5, 0.75]
    t = SearchSpace.from_dict(s.to_dict())
    assert t.to_dict() == s.to_dict()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(bounds=([0, 1], [1, 1])), "variable 1"),
        (dict(bounds=([0, np.inf], [1, 2])), "variable 1"),
        (dict(bounds=([0, 0], [1, 1]), categorical=[True, False]), "categorical"),
        (dict(bounds=([0, 0], [1, 1]), values={1: [0.5, 2.0]}), "outside its bounds"),
        (dict(bounds=([0, 0], [1, 1]), values={1: [0.5]}), "at least two"),
        (dict(bounds=([0, 0], [1, 1]), values={5: [0.5, 1.0]}), "indices"),
        (dict(bounds=[0, 1, 2]), "bounds"),
    ],
)
def test_space_validation(kwargs, match):
    with pytest.raises(SynthesisError, match=match):
        SearchSpace.from_bounds(**kwargs)


def test_check_vectors_names_the_offender():
    s = SearchSpace.from_bounds(([0, 0], [3, 3]), integrality=[False, True])
    with pytest.raises(SynthesisError, match=r"vector 1 has x\[1\] = 1.5"):
        s.check_vectors([[0.5, 1.0], [0.5, 1.5]])
    with pytest.raises(SynthesisError, match=r"x\[0\] = 4.0"):
        s.check_vectors([4.0, 1.0])


def test_paper_particle_rule():
    # Table III: 16 mixed dimensions -> 32 particles, 8 discrete -> 16, 8 continuous -> 8.
    mixed = SearchSpace.from_bounds(([0] * 16, [6] * 16), integrality=[1] * 8 + [0] * 8)
    discrete = SearchSpace.from_bounds(([0] * 8, [6] * 8), integrality=[1] * 8)
    continuous = SearchSpace.from_bounds(([0] * 8, [1] * 8))
    assert [default_n_particles(s) for s in (mixed, discrete, continuous)] == [32, 16, 8]


def test_settings_validated():
    with pytest.raises(SynthesisError, match="gamma_min"):
        MdpsoSettings(gamma_min=0.0)
    with pytest.raises(SynthesisError, match="box_fraction"):
        MdpsoSettings(box_fraction=1.5)
    with pytest.raises(SynthesisError, match="inertia"):
        MdpsoSettings(inertia=-0.1)


def test_initial_swarm_is_feasible_and_seeded():
    s = SearchSpace.from_bounds(([0, -2, 0], [1, 2, 6]), integrality=[0, 1, 1])
    x, v = initial_swarm(s, 50, 4)
    s.check_vectors(x)
    x2, v2 = initial_swarm(s, 50, 4)
    np.testing.assert_array_equal(x, x2)
    np.testing.assert_array_equal(v, v2)
    assert np.all(np.abs(v) <= 0.25 * s.width)
    # Every allowed value of a 7-valued variable shows up among 50 particles.
    assert set(x[:, 2]) == set(range(7))


# ---------------------------------------------------------------------------- diversity


def test_diversity_by_hand():
    s = SearchSpace.from_bounds(([0, 0, 0], [10, 10, 4]), integrality=[0, 0, 1])
    x = np.array([[1.0, 2, 0], [3, 2, 1], [5, 6, 4], [2, 4, 2]])
    g = np.array([2.5, 2.0, 0.5])
    div = swarm_diversity(x, g, s)
    # Ranges 4, 4, 4; box half-widths 0.25 * 4 / 2 = 0.5: only particle 1 is inside.
    assert div.n_in_box == 1
    a = (0.25 * 5 / 2) ** (1 / 3)
    assert div.a == pytest.approx(a)
    D_c = a * math.sqrt(0.4 * 0.4)
    assert div.D_c == pytest.approx(D_c)
    # gc = gc0 exp(-D_c^2 / (2 s_c^2)) with s_c = 1/sqrt(2 ln(1/g_min)) is gc0 * g_min^(D_c^2).
    assert div.gamma_c == pytest.approx(0.5 * 1e-10 ** (D_c**2))
    D_j = a * 4 / 4
    assert div.D_d[2] == pytest.approx(D_j)
    # gd_j = gd0 exp(-D_j^2 / (2 s_j^2)) with s_j = 1/sqrt(2 ln M_j) is gd0 * M_j^(-D_j^2).
    assert div.gamma_d[2] == pytest.approx(0.5 * 5.0 ** (-(D_j**2)))
    assert div.gamma_d[:2].tolist() == [0.0, 0.0]


def test_collapsed_swarm_gets_full_diversity_push():
    s = SearchSpace.from_bounds(([0, 0], [1, 5]), integrality=[0, 1])
    x = np.tile([0.3, 2.0], (6, 1))
    div = swarm_diversity(x, x[0], s)
    assert div.n_in_box == 6
    assert div.D_c == 0.0 and div.gamma_c == pytest.approx(0.5)
    assert div.gamma_d[1] == pytest.approx(0.5)


def test_spread_swarm_gets_none():
    s = SearchSpace.from_bounds(([0, 0], [1, 1]))
    x = np.array([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0], [1.0, 0.0]])
    div = swarm_diversity(x, np.array([0.5, 0.5]), s)
    # Nobody in the box: a = (0.25 * 5)^(1/2) > 1, D_c = a, gc tiny.
    assert div.gamma_c < 0.5 * 1e-10


# ---------------------------------------------------------------------------- the move


def test_snap_nearest_and_around():
    vals = np.array([0.0, 1.0, 2.0, 5.0])
    x = np.array([0.4, 0.6, 1.5, 3.4, 3.6, 5.0])
    never = np.ones(6)
    assert snap_discrete(x, vals, 0.0, never, never).tolist() == [0, 1, 1, 2, 5, 5]
    always, low, high = np.zeros(6), np.zeros(6), np.ones(6) * 0.9
    assert snap_discrete(x, vals, 1.0, always, low).tolist() == [0, 0, 1, 2, 2, 2]
    assert snap_discrete(x, vals, 1.0, always, high).tolist() == [1, 1, 2, 5, 5, 5]


def test_plain_pso_formula_without_discrete_variables():
    s = SearchSpace.from_bounds(([-10] * 3, [10] * 3))
    st_ = MdpsoSettings(gamma_c0=0.0)
    x, v = initial_swarm(s, 5, 1)
    p = x + 0.5
    g = x[2]
    new_x, new_v, _ = mdpso_move(x, v, p, g, s, st_, rng=9)
    r = np.random.default_rng(9).random((3, 5, 1))
    expected = x + 0.5 * v + 1.4 * r[0] * (p - x) + 1.4 * r[1] * (g - x)
    np.testing.assert_allclose(new_x, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_v, expected - x, rtol=0, atol=1e-12)


def test_diversity_term_pushes_away_from_gbest():
    s = SearchSpace.from_bounds(([-10], [10]))
    only_repulsion = MdpsoSettings(inertia=0.0, local_coeff=0.0, global_coeff=0.0)
    x = np.array([[1.0], [1.0 + 1e-9], [1.0 - 1e-9]])  # collapsed: gc = gc0
    new_x, _, div = mdpso_move(x, np.zeros_like(x), x, np.array([0.0]), s, only_repulsion, 2)
    assert div.gamma_c == pytest.approx(0.5, rel=1e-6)
    assert np.all(new_x[:, 0] > x[:, 0])  # x - P_g > 0: pushed further right
    assert np.all(new_x[:, 0] <= x[:, 0] * 1.5 + 1e-12)


def test_step_is_cut_at_the_bound():
    s = SearchSpace.from_bounds(([0, 0], [10, 10]))
    inertia_only = MdpsoSettings(inertia=1.0, local_coeff=0, global_coeff=0, gamma_c0=0)
    x = np.array([[9.5, 5.0]])
    v = np.array([[3.0, -1.0]])
    new_x, new_v, _ = mdpso_move(x, v, x, x[0], s, inertia_only, 0)
    assert new_x.tolist() == [[10.0, 4.0]]
    assert new_v.tolist() == [[0.5, -1.0]]


spaces = st.lists(st.sampled_from(["c", "i", "k"]), min_size=1, max_size=6)


@settings(max_examples=60, deadline=None)
@given(spaces, st.integers(1, 12), st.integers(0, 2**32 - 1), st.floats(0.1, 30))
def test_move_stays_feasible(kinds, n, seed, speed):
    lower = np.zeros(len(kinds))
    upper = np.array([3.0 if k != "c" else 1.0 for k in kinds])
    s = SearchSpace.from_bounds(
        (lower, upper),
        integrality=[k != "c" for k in kinds],
        categorical=[k == "k" for k in kinds],
    )
    rng = np.random.default_rng(seed)
    x, _ = initial_swarm(s, n, rng)
    v = speed * rng.normal(size=x.shape)
    p, _ = initial_swarm(s, n, rng)
    new_x, new_v, div = mdpso_move(x, v, p, p[0], s, rng=rng)
    s.check_vectors(new_x)
    np.testing.assert_array_equal(new_v, new_x - x)
    assert 0 <= div.gamma_c <= 0.5
    assert np.all((div.gamma_d >= 0) & (div.gamma_d <= 0.5))


def test_categorical_follows_gbest_when_only_attracted_to_it():
    s = SearchSpace.from_bounds(([0], [9]), integrality=[True], categorical=[True])
    x, v = initial_swarm(s, 200, 3)
    only_g = MdpsoSettings(inertia=0, local_coeff=0, global_coeff=1, gamma_c0=0, gamma_d0=0)
    new_x, _, _ = mdpso_move(x, v, x, np.array([7.0]), s, only_g, 5)
    assert np.all(new_x == 7.0)


def test_categorical_exploration_is_uniform_for_a_collapsed_swarm():
    # gd0 = 1 and a collapsed swarm give gd_j = 1: the new id is uniform over all ids,
    # whatever the (meaningless) distance between ids.
    s = SearchSpace.from_bounds(([0], [9]), integrality=[True], categorical=[True])
    x = np.full((3000, 1), 4.0)
    new_x, _, div = mdpso_move(x, np.zeros_like(x), x, x[0], s, MdpsoSettings(gamma_d0=1.0), 6)
    assert div.gamma_d[0] == pytest.approx(1.0)
    counts = np.bincount(new_x[:, 0].astype(int), minlength=10)
    assert chisquare(counts).pvalue > 1e-3


def test_ordinal_random_snap_only_reaches_neighbours():
    s = SearchSpace.from_bounds(([0], [9]), integrality=[True])
    x = np.full((500, 1), 4.0)
    new_x, _, _ = mdpso_move(x, np.zeros_like(x), x, x[0], s, MdpsoSettings(gamma_d0=1.0), 6)
    assert set(new_x[:, 0]) == {4.0, 5.0}


# ---------------------------------------------------------------------------- optimisation


def test_noisy_mixed_integer_sphere_reaches_the_optimum_region():
    """Shifted sphere with two integer coordinates and unit noise, 1600 evaluations."""
    hits, true_values = 0, []
    for seed in range(6):
        res = minimize_pso_ocba(
            problems.sphere_sigma_1,
            problems.SPHERE_BOUNDS,
            integrality=problems.SPHERE_INTEGRALITY,
            settings=PsoOcbaSettings(max_evaluations=1600),
            rng=seed,
        )
        hits += res.x[2:].tolist() == [2.0, -1.0]
        true_values.append(float(problems.sphere_true(res.x)[0]))
    # A random point of the box has a true value of about 37.
    assert hits >= 5
    assert np.median(true_values) < 0.5


def test_noise_free_mixed_sphere_without_replications():
    res = minimize_pso_ocba(
        problems.sphere_noise_free,
        problems.SPHERE_BOUNDS,
        integrality=problems.SPHERE_INTEGRALITY,
        settings=PsoOcbaSettings(max_evaluations=1500, resampling="none"),
        rng=3,
    )
    assert res.method == "mdpso"
    assert res.x[2:].tolist() == [2.0, -1.0]
    assert res.fun < 0.1
    assert res.samples.size == 1


def test_categorical_ids_are_found():
    """Ids whose costs are a permutation: the categorical move finds the best pair.

    Nearest-value snapping (the paper's default) walks the ids as if they were ordered and
    finds the pair less often on this problem; that is what the categorical option is for.
    """
    found = {"categorical": 0, "nearest": 0}
    for seed in range(6):
        for name, mask in (("categorical", [False, False, True, True]), ("nearest", None)):
            res = minimize_pso_ocba(
                problems.ids_noisy,
                problems.ID_BOUNDS,
                integrality=problems.ID_INTEGRALITY,
                categorical=mask,
                settings=PsoOcbaSettings(max_evaluations=1200),
                rng=seed,
            )
            found[name] += res.x[2:].tolist() == [problems.ID_BEST] * 2
    assert found["categorical"] >= 5
    assert found["categorical"] > found["nearest"]
