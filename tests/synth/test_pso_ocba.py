"""PSO-OCBA: the value of OCBA, budget accounting, stopping, seeding and executors."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from scipy.stats import wilcoxon

from pfsm.errors import InvalidSeed, SynthesisError
from synth.evaluation import evaluation_seeds
from synth.ocba import OcbaSettings
from synth.pso_ocba import IDLE_LIMIT, PsoOcba, PsoOcbaSettings, minimize_pso_ocba
from tests.synth import problems

SPHERE = dict(bounds=problems.SPHERE_BOUNDS, integrality=problems.SPHERE_INTEGRALITY)


def _true_final_values(fun, settings: PsoOcbaSettings, seeds) -> np.ndarray:
    return np.array(
        [
            problems.sphere_true(
                minimize_pso_ocba(fun, **SPHERE, settings=settings, rng=int(s)).x
            )[0]
            for s in seeds
        ]
    )


def compare_ocba_with_plain_mdpso(fun, budget: int, seeds) -> dict:
    """True (noise-free) value of the final pick of PSO-OCBA and of plain MDPSO.

    Same evaluation budget for both and no early stop, so both spend all of it. Plain MDPSO
    evaluates each new position once and never re-evaluates a personal best; an equal-split
    variant (2 evaluations of each of the 2 N_P candidates per iteration) is measured too.
    """
    ocba = PsoOcbaSettings(max_evaluations=budget, patience=None)
    plain = PsoOcbaSettings(max_evaluations=budget, patience=None, resampling="fixed")
    equal = PsoOcbaSettings(
        max_evaluations=budget, patience=None, resampling="fixed", replications=2,
        pbest_reevaluations=2,
    )
    out = {name: _true_final_values(fun, s, seeds)
           for name, s in (("ocba", ocba), ("plain", plain), ("equal", equal))}
    out["p_vs_plain"] = wilcoxon(out["ocba"], out["plain"], alternative="less").pvalue
    out["p_vs_equal"] = wilcoxon(out["ocba"], out["equal"], alternative="two-sided").pvalue
    return out


def test_ocba_picks_truly_better_than_plain_mdpso():
    """Noise sd 5 on a sphere whose good candidates differ by less than 1, 800 evaluations."""
    seeds = range(20)
    ocba = _true_final_values(
        problems.sphere_sigma_5, PsoOcbaSettings(max_evaluations=800, patience=None), seeds
    )
    plain = _true_final_values(
        problems.sphere_sigma_5,
        PsoOcbaSettings(max_evaluations=800, patience=None, resampling="fixed"),
        seeds,
    )
    assert wilcoxon(ocba, plain, alternative="less").pvalue < 0.05
    assert ocba.mean() < plain.mean()


@pytest.mark.slow
@pytest.mark.parametrize("fun", [problems.sphere_sigma_1, problems.sphere_sigma_5])
def test_ocba_comparison_many_seeds(fun):
    res = compare_ocba_with_plain_mdpso(fun, 800, range(100))
    print(
        f"\n{fun.__name__}: 100 seeds, 800 evaluations; mean true value of the final pick "
        f"ocba {res['ocba'].mean():.3f}, plain {res['plain'].mean():.3f}, "
        f"equal split {res['equal'].mean():.3f}; Wilcoxon ocba < plain p = "
        f"{res['p_vs_plain']:.2e}, ocba vs equal (two-sided) p = {res['p_vs_equal']:.2e}"
    )
    assert res["p_vs_plain"] < 0.05


# ---------------------------------------------------------------------------- accounting


class Recorder:
    """Objective that records every row and seed it is given (serial use only)."""

    def __init__(self, fun):
        self.fun, self.x, self.seeds = fun, [], []

    def __call__(self, x, seeds):
        self.x.extend(np.asarray(x).tolist())
        self.seeds.extend(np.asarray(seeds).tolist())
        return self.fun(x, seeds)


def test_ocba_budget_per_iteration_and_seeds():
    rec = Recorder(problems.sphere_sigma_1)
    res = minimize_pso_ocba(
        rec, **SPHERE, settings=PsoOcbaSettings(max_evaluations=8 * 32 + 10, patience=None),
        rng=11,
    )
    n_p = res.n_particles
    assert n_p == 8
    # Every iteration spends 4 N_P; the last 10 evaluations cannot pay for n0 N_P = 16.
    assert [h.evaluations for h in res.history] == [32 * (k + 1) for k in range(8)]
    assert res.nfev == 256 == len(rec.x)
    assert "budget" in res.message and res.success
    # Each evaluation had its own seed, the one derived from (run seed, evaluation index).
    assert rec.seeds == evaluation_seeds(11, 0, res.nfev).tolist()
    assert len(set(rec.seeds)) == res.nfev
    assert res.fun == pytest.approx(np.mean(res.samples))
    # The global best keeps its samples across iterations: far more than n0 of them.
    assert res.samples.size > 2


def test_personal_bests_keep_their_samples():
    opt = PsoOcba(problems.sphere_sigma_5, **SPHERE,
                  settings=PsoOcbaSettings(max_evaluations=10_000), rng=8)
    opt.step()
    for _ in range(15):
        before_x, before_s = opt.pbest.copy(), [list(p) for p in opt.pbest_samples]
        moved = opt.positions.copy()
        opt.step()
        for i in range(opt.n_particles):
            if np.array_equal(opt.pbest[i], before_x[i]):
                # Kept: its old samples are still there, first, maybe with more after them.
                assert opt.pbest_samples[i][: len(before_s[i])] == before_s[i]
            else:
                # Replaced by the particle's new position, with its n0 or more samples.
                np.testing.assert_array_equal(opt.pbest[i], moved[i])
                assert len(opt.pbest_samples[i]) >= 2
        g = opt.gbest_index
        assert np.mean(opt.pbest_samples[g]) == min(np.mean(p) for p in opt.pbest_samples)
    opt.close()


def test_fixed_mode_spends_what_it_is_told():
    s = PsoOcbaSettings(
        max_iterations=5, resampling="fixed", replications=3, pbest_reevaluations=1
    )
    res = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=0)
    assert res.method == "mdpso-fixed"
    evals = np.diff([0] + [h.evaluations for h in res.history])
    # First iteration: 3 per particle; then 3 per new design and 1 per personal best, fewer
    # only when designs coincide.
    assert evals[0] == 24
    assert np.all(evals[1:] <= 32) and np.all(evals[1:] >= 3 + 1)
    assert res.nit == 5 and "iteration limit" in res.message


def test_patience_stops_a_run_without_progress():
    res = minimize_pso_ocba(
        lambda x, seeds: np.zeros(len(x)), **SPHERE,
        settings=PsoOcbaSettings(max_evaluations=100_000), rng=1,
    )
    # Iteration 1 sets the global best, 20 more without a change.
    assert res.nit == 21
    assert "20 iterations" in res.message


def test_idle_swarm_stops_without_patience():
    res = minimize_pso_ocba(
        lambda x, seeds: x[:, 0].copy(), ([0, 0], [1, 1]), integrality=[True, True],
        settings=PsoOcbaSettings(max_evaluations=10_000, patience=None, resampling="none"),
        rng=2,
    )
    assert res.nfev <= 4  # only four designs exist
    assert "no new design" in res.message
    assert res.history[-1].iteration - res.history[-IDLE_LIMIT].iteration == IDLE_LIMIT - 1
    assert res.x[0] == 0.0


def test_x0_seeds_the_swarm():
    centre = problems.SPHERE_CENTRE.copy()
    centre[:2] = np.round(centre[:2], 1)
    res = minimize_pso_ocba(
        problems.sphere_noise_free, **SPHERE, x0=centre,
        settings=PsoOcbaSettings(max_iterations=1, resampling="none"), rng=0,
    )
    np.testing.assert_array_equal(res.x, centre)


def test_seed_recorded_for_every_kind_of_rng():
    s = PsoOcbaSettings(max_iterations=1)
    assert minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=5).seed == 5
    gen_seed = minimize_pso_ocba(
        problems.sphere_sigma_1, **SPHERE, settings=s, rng=np.random.default_rng(1)
    ).seed
    assert gen_seed == int(np.random.default_rng(1).integers(0, 2**63))
    a = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=None)
    b = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=a.seed)
    np.testing.assert_array_equal(a.samples, b.samples)


# ---------------------------------------------------------------------------- callbacks


def test_callback_sees_each_iteration_and_can_stop():
    seen = []

    def cb(r):
        seen.append((r.nit, r.nfev, r.fun))
        return r.nit == 3

    res = minimize_pso_ocba(
        problems.sphere_sigma_1, **SPHERE, settings=PsoOcbaSettings(max_evaluations=10_000),
        callback=cb, rng=0,
    )
    assert [s[0] for s in seen] == [1, 2, 3]
    assert res.nit == 3 and not res.success and "callback" in res.message
    assert len(res.history) == 3


def test_callback_may_raise_stop_iteration():
    def cb(r):
        raise StopIteration

    res = minimize_pso_ocba(
        problems.sphere_sigma_1, **SPHERE, settings=PsoOcbaSettings(max_evaluations=10_000),
        callback=cb, rng=0,
    )
    assert res.nit == 1 and "callback" in res.message


# ---------------------------------------------------------------------------- reproducibility


def _same(a, b):
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert (a.fun, a.nfev, a.nit, a.message, a.seed) == (b.fun, b.nfev, b.nit, b.message, b.seed)
    assert [(h.iteration, h.evaluations, h.best_fun) for h in a.history] == [
        (h.iteration, h.evaluations, h.best_fun) for h in b.history
    ]
    for ha, hb in zip(a.history, b.history):
        np.testing.assert_array_equal(ha.best_x, hb.best_x)


def test_same_seed_same_result_other_seed_other_result():
    s = PsoOcbaSettings(max_evaluations=640)
    a = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=42)
    b = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=42)
    c = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=43)
    _same(a, b)
    assert not np.array_equal(a.samples, c.samples)


def test_serial_and_process_pool_are_bit_identical():
    s = PsoOcbaSettings(max_evaluations=480)
    serial = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=7)
    with ProcessPoolExecutor(2) as pool:
        pooled = minimize_pso_ocba(
            problems.sphere_sigma_1, **SPHERE, settings=s, rng=7, workers=pool
        )
    _same(serial, pooled)
    owned = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=s, rng=7, workers=2)
    _same(serial, owned)


def test_thread_pool_with_odd_chunks_is_identical():
    s = PsoOcbaSettings(max_evaluations=480)
    serial = minimize_pso_ocba(problems.ids_noisy, problems.ID_BOUNDS,
                               integrality=problems.ID_INTEGRALITY, settings=s, rng=3)
    with ThreadPoolExecutor(3) as pool:
        threaded = minimize_pso_ocba(
            problems.ids_noisy, problems.ID_BOUNDS, integrality=problems.ID_INTEGRALITY,
            settings=s, rng=3, workers=pool, chunk_size=3,
        )
    _same(serial, threaded)


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(), "max_evaluations nor max_iterations"),
        (dict(max_evaluations=100, resampling="bogus"), "resampling"),
        (dict(max_evaluations=100, resampling="fixed", evaluations_per_iteration=40),
         "evaluations_per_iteration"),
        (dict(max_evaluations=0), "max_evaluations"),
        (dict(max_evaluations=100, patience=0), "patience"),
    ],
)
def test_settings_validated(kwargs, match):
    with pytest.raises(SynthesisError, match=match):
        PsoOcbaSettings(**kwargs)


def test_impossible_budgets_raise():
    with pytest.raises(SynthesisError, match="evaluations_per_iteration"):
        PsoOcba(problems.sphere_sigma_1, **SPHERE,
                settings=PsoOcbaSettings(max_evaluations=100, evaluations_per_iteration=10))
    with pytest.raises(SynthesisError, match="allows no iteration"):
        PsoOcba(problems.sphere_sigma_1, **SPHERE,
                settings=PsoOcbaSettings(max_evaluations=10,
                                         ocba=OcbaSettings(n0=2, delta=4)))
    with pytest.raises(SynthesisError, match="settings missing"):
        PsoOcba(problems.sphere_sigma_1, **SPHERE)
    with pytest.raises(SynthesisError, match="workers"):
        PsoOcba(problems.sphere_sigma_1, **SPHERE, workers="four",
                settings=PsoOcbaSettings(max_iterations=1))
    with pytest.raises(InvalidSeed, match="seed"):
        PsoOcba(problems.sphere_sigma_1, **SPHERE, rng=-3,
                settings=PsoOcbaSettings(max_iterations=1))


def test_non_finite_cost_names_the_vector():
    with pytest.raises(SynthesisError, match=r"cost nan for vector \d+ .*seed"):
        minimize_pso_ocba(problems.returns_nan_for_negative_first, **SPHERE,
                          settings=PsoOcbaSettings(max_iterations=3), rng=0)


def test_result_before_first_iteration_raises():
    opt = PsoOcba(problems.sphere_sigma_1, **SPHERE, settings=PsoOcbaSettings(max_iterations=2))
    with pytest.raises(SynthesisError, match="first iteration"):
        opt.result()
