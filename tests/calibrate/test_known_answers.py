"""Known-answer tests: generated logs with known speeds, dwell times, rates and censoring."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from calibrate.classify import classify
from calibrate.estimate import estimate
from calibrate.pipeline import calibrate_logs
from calibrate.resample import resample
from calibrate.stats import clopper_pearson, kaplan_meier, poisson_rate_interval
from pfsm.scenario import DEFAULT_SCENARIO

from . import synthetic as syn


def inside(value, interval):
    return interval[0] <= value <= interval[1]


@pytest.fixture(scope="module")
def passes(tmp_path_factory):
    rng = np.random.default_rng(11)
    frame = syn.straight_passes(60, 0.08, 0.032, rng)
    log, arena = syn.write_log(frame, tmp_path_factory.mktemp("passes"))
    # synthetic passes through discs at the sensor range in every direction: read by distance
    return calibrate_logs(log, arena, rng=1, replicates=300, scenario=DEFAULT_SCENARIO,
                          sensing="distance", model="paper")


def test_speed_of_straight_passes(passes):
    est = passes.estimates.speeds["BB"]
    assert est.value == pytest.approx(0.08, rel=1e-9)
    assert inside(0.08, est.interval)
    assert est.runs == 60


def test_dwell_times_of_straight_passes(passes):
    d = passes.estimates.delays
    t_os = syn.OS_CHORD / 0.08
    t_bf = syn.BF_CHORD / 0.08
    # A pass spends chord / v in the zone; on the 0.1 s grid each pass is off by < one step,
    # with random phase, so the mean is within a fraction of a step.
    assert d["T_OS_NO_BB"].value == pytest.approx(t_os, abs=0.03)
    assert d["T_BF_GF_BB"].value == pytest.approx(t_bf, abs=0.03)
    assert inside(t_os, d["T_OS_NO_BB"].interval)
    assert inside(t_bf, d["T_BF_GF_BB"].interval)
    assert d["T_OS_NO_BB"].events == 60 and d["T_OS_NO_BB"].runs == 60
    km = passes.estimates.dwell_km["BB"]["OS"]
    assert km.value == pytest.approx(t_os, abs=0.03)
    assert inside(t_os, (km.interval[0] - 0.01, km.interval[1] + 0.01))
    # Per-step exit probability is dt over the mean dwell (P_delay = 1 / T in steps).
    p = passes.estimates.probabilities["BB"]["OS-NO"]
    assert p.value == pytest.approx(0.1 / d["T_OS_NO_BB"].value, rel=1e-9)
    assert p.events == 60
    assert passes.estimates.probabilities["BB"]["OS-OC"].value == 0.0


def test_json_has_the_keys_of_cli_md(passes):
    out = passes.to_dict()
    for key in ("speeds", "delays", "probabilities", "intervals", "samples", "dt_s", "sources"):
        assert key in out
    assert out["dt_s"] == 0.1
    assert set(out["delays"]) >= {"T_OS_NO_BB", "T_BF_GF_BB"}
    for b, probs in out["probabilities"].items():
        for lab, p in probs.items():
            lo, hi = out["intervals"]["probabilities"][b][lab]
            assert lo <= p <= hi
            assert out["sources"]["probabilities"][b][lab].startswith("calibrated:")
            assert out["samples"]["probabilities"][b][lab]["samples"] > 0
    for k in out["delays"]:
        assert k in out["intervals"]["delays"] and k in out["samples"]["delays"]
    # Delays these logs cannot show (no light following) carry the scenario's figure, and say so.
    assert out["sources"]["delays"]["T_OC_NO_LF"] == "paper"
    assert out["sources"]["delays"]["T_OS_NO_BB"].startswith("calibrated:")
    assert out["intervals"]["speeds"]["BB"][0] <= out["speeds"]["BB"]
    assert any(m.startswith("speeds.LF (behaviour not in the logs") for m in out["missing"])
    assert out["sources"]["speeds"]["LF"] == "paper"


def test_the_microscopic_model_loads_the_file(passes, tmp_path):
    from pfsm.chain import build_chain, check_chain
    from pfsm.grammar import MANUAL_FSM
    from pfsm.params import load_params

    path = tmp_path / "P.json"
    passes.to_json(path)
    params = load_params(path, scenario=DEFAULT_SCENARIO)
    assert params.speeds_m_s["BB"] == pytest.approx(passes.estimates.speeds["BB"].value)
    p = params.get("BB", "OS-NO")
    assert p.value == pytest.approx(passes.estimates.probabilities["BB"]["OS-NO"].value)
    assert p.source.startswith("calibrated:")
    check_chain(build_chain(MANUAL_FSM, params))


def test_same_answers_whatever_the_log_rate(tmp_path):
    """Straight lines are reconstructed exactly, so logs at 32 ms, 100 ms and 0.5 s agree."""
    values = {}
    for dt_log in (0.032, 0.1, 0.5):
        frame = syn.straight_passes(40, 0.08, dt_log, np.random.default_rng(5))
        log, arena = syn.write_log(frame, tmp_path / str(dt_log))
        e = calibrate_logs(log, arena, replicates=50, scenario=DEFAULT_SCENARIO,
                          sensing="distance", model="paper").estimates
        values[dt_log] = (e.speeds["BB"].value, e.delays["T_OS_NO_BB"].value,
                          e.delays["T_BF_GF_BB"].value)
    for dt_log in (0.1, 0.5):
        assert values[dt_log][0] == pytest.approx(values[0.032][0], rel=1e-9)
        assert values[dt_log][1] == pytest.approx(syn.OS_CHORD / 0.08, abs=0.06)
        assert values[dt_log][2] == pytest.approx(syn.BF_CHORD / 0.08, abs=0.06)


def test_light_following_path_length(tmp_path):
    frame, true_mean = syn.light_runs(50, 0.2, 0.032, np.random.default_rng(3))
    log, arena = syn.write_log(frame, tmp_path)
    e = calibrate_logs(log, arena, replicates=50, scenario=DEFAULT_SCENARIO,
                          sensing="distance", model="paper").estimates
    est = e.delays["E_dist_LF"]
    assert est.events == 50
    assert est.value == pytest.approx(true_mean, abs=0.02)  # within one grid step of path
    assert inside(true_mean, est.interval)
    assert e.speeds["LF"].value == pytest.approx(0.2, rel=1e-9)
    assert e.probabilities["LF"]["GF-WF"].value == pytest.approx(
        0.2 * 0.1 / est.value, rel=0.02)


P_TRUE = {"NO-OS": 0.05, "OS-OC": 0.1, "OS-NO": 0.2, "OC-NO": 0.3}


@pytest.mark.parametrize("hold", [1, 4])
def test_known_transition_probabilities(tmp_path, hold):
    """A chain with known per-step probabilities, logged on the grid or 4x faster."""
    frame = syn.markov_runs(40, 500, P_TRUE, np.random.default_rng(7), hold=hold)
    log, arena = syn.write_log(frame, tmp_path)
    e = calibrate_logs(log, arena, replicates=50, scenario=DEFAULT_SCENARIO,
                          sensing="distance", model="paper").estimates
    probs = e.probabilities["LF"]
    for lab, p in P_TRUE.items():
        est = probs[lab]
        assert est.events > 100
        assert inside(est.value, est.interval)
        # Eight random quantities are checked here: at the 95 % level one would miss now and then
        # by chance, so the truth is checked against the exact 99.9 % interval of the same counts.
        assert inside(p, clopper_pearson(est.events, est.samples, level=0.999)), (lab, est)
    # Exits from OS are split between OC and NO in the ratio of their probabilities.
    assert e.dwell["LF"]["OS"].value == pytest.approx(0.1 / (0.1 + 0.2), rel=0.15)
    oc = e.delays["T_OC_NO_LF"]
    rate_iv = poisson_rate_interval(oc.events, oc.samples * 0.1, level=0.999)
    assert rate_iv[0] <= 0.3 / 0.1 <= rate_iv[1]
    assert oc.value == pytest.approx(0.1 / 0.3, rel=0.15)


def _grid(frame):
    from calibrate.logs import LogSet  # noqa: F401 - the grid is built the same way

    samples = frame.assign(arena_key="a", source="gen", line=0,
                           behavior=frame["behavior"].map({"BB": 1, "LF": 2, "SP": 3}))
    return classify(resample(samples, 0.1), {"a": syn.ARENA}, DEFAULT_SCENARIO)


def test_right_censoring_is_handled(tmp_path):
    """Exponential dwell times cut by short runs: the censored MLE recovers the true mean while
    the naive mean of completed sojourns is biased low."""
    p_exit = 0.05  # per step: mean dwell 2 s
    frame = syn.markov_runs(400, 30, {"OS-NO": p_exit, "NO-OS": 0.3}, np.random.default_rng(2),
                            start="OS")
    grid = _grid(frame)
    e = estimate(grid, 0.1, rng=0, replicates=100)
    est = e.dwell["LF"]["OS"]
    truth = 0.1 / p_exit
    assert inside(truth, est.interval)
    assert est.value == pytest.approx(truth, rel=0.12)
    # Naive: completed sojourns only.
    c = grid["c"].to_numpy()
    runs = grid["run"].to_numpy()
    naive = []
    for r in np.unique(runs):
        cs = c[runs == r]
        length = 0
        for a, b in zip(cs[:-1], cs[1:]):
            if a == 1:
                length += 1
                if b != 1:
                    naive.append(length * 0.1)
                    length = 0
    assert np.mean(naive) < 0.75 * truth  # the bias censoring causes when ignored
    assert len(naive) < est.samples  # censored sojourns exist


def test_kaplan_meier_on_known_censoring():
    # Durations all 5.0; half of them censored at random times before 5.0 -> mean 5.0 exactly.
    rng = np.random.default_rng(0)
    n = 200
    censored = rng.random(n) < 0.5
    d = np.where(censored, rng.uniform(0, 5.0, n), 5.0)
    km = kaplan_meier(d, ~censored)
    assert km.mean == pytest.approx(5.0)
    assert not km.restricted
    # The exponential MLE is biased up here (durations are not exponential): documented.
    assert d.sum() / (~censored).sum() > 5.0
    # Textbook example: 3, 4+, 6 -> S = 2/3 after 3, 0 after 6; mean = 3 + 3*(2/3) = 5.
    km = kaplan_meier(np.array([3.0, 4.0, 6.0]), np.array([True, False, True]))
    assert km.mean == pytest.approx(5.0)


def test_exact_intervals_match_closed_forms():
    lo, hi = clopper_pearson(0, 10)
    assert lo == 0 and hi == pytest.approx(1 - 0.025 ** (1 / 10))
    lo, hi = clopper_pearson(10, 10)
    assert hi == 1 and lo == pytest.approx(0.025 ** (1 / 10))
    lo, hi = poisson_rate_interval(0, 2.0)
    assert lo == 0 and hi == pytest.approx(-math.log(0.025) / 2.0)


def test_interval_coverage_of_clopper_pearson():
    """Over many synthetic data sets the 95 % interval covers the truth at least 95 % of the time."""
    rng = np.random.default_rng(4)
    p, n = 0.03, 400
    hits = sum(inside(p, clopper_pearson(int(rng.binomial(n, p)), n)) for _ in range(400))
    assert hits / 400 >= 0.95


def test_gaps_are_not_interpolated():
    frame = syn.straight_passes(1, 0.08, 0.1, np.random.default_rng(0))
    frame = frame[(frame["t"] < 5) | (frame["t"] > 8)]  # a 3 s hole in the log
    samples = frame.assign(arena_key="a", source="gen", line=0, behavior=1)
    grid = resample(samples, 0.1, max_gap_s=1.0)
    hole = grid[(grid["t"] > 5.05) & (grid["t"] < 7.95)]
    assert len(hole) > 20 and not hole["valid"].any()
    assert grid[grid["t"] < 4.9]["valid"].all()


def test_behaviour_held_until_next_sample():
    samples = pd.DataFrame({"run": "r", "t": [0.0, 0.25, 0.5], "x": [1.0, 1.1, 1.2], "y": 1.0,
                            "theta": 0.0, "behavior": [1, 2, 3], "arena_key": "a",
                            "source": "s"})
    grid = resample(samples, 0.1)
    assert grid["behavior"].tolist() == [1, 1, 1, 2, 2, 3]
    assert grid["x"].to_numpy() == pytest.approx([1.0, 1.04, 1.08, 1.12, 1.16, 1.2])


def test_initial_state_shares(passes, tmp_path):
    e = passes.estimates
    assert e.initial_floor["GF"].value == 1.0 and e.initial_floor["GF"].events == 60
    assert e.initial_collision["NO"].value == 1.0
    assert e.initial_floor["BF"].interval == (0.0, pytest.approx(1 - 0.025 ** (1 / 60)))
    frame = syn.markov_runs(10, 20, {"OS-NO": 0.1}, np.random.default_rng(0), start="OS")
    e2 = estimate(_grid(frame), 0.1, rng=0, replicates=10)
    assert e2.initial_collision["OS"].value == 1.0
    # validate's loader lays the calibrated start distribution over the geometric one
    from calibrate.validate import load_calibrated

    path = tmp_path / "P.json"
    passes.to_json(path)
    assert load_calibrated(path, scenario=DEFAULT_SCENARIO).P_i == (1.0, 0.0, 0.0)


@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 0.3), st.floats(0.0, 0.4), st.floats(0.0, 0.4), st.floats(0.0, 1.0),
       st.integers(0, 2**31 - 1))
def test_estimates_are_consistent_whatever_the_chain(p_in, p_oc, p_out, p_unstick, seed):
    """Invariants: outflows <= 1, every value inside its interval, dwell = dt / exit probability."""
    p_oc, p_out = min(p_oc, 1 - p_out), p_out
    frame = syn.markov_runs(4, 60, {"NO-OS": p_in, "OS-OC": p_oc, "OS-NO": p_out,
                                    "OC-NO": p_unstick}, np.random.default_rng(seed))
    e = estimate(_grid(frame), 0.1, rng=seed, replicates=10)
    probs = e.probabilities["LF"]
    for state in ("NO", "OS", "OC"):
        out = [est for lab, est in probs.items() if lab.startswith(state + "-")]
        if out:
            assert sum(est.value for est in out) <= 1.0 + 1e-12
            exits = sum(est.events for est in out)
            dwell = e.dwell["LF"][state]
            if exits:
                assert dwell.value == pytest.approx(0.1 * out[0].samples / exits)
    for est in probs.values():
        assert est.interval[0] <= est.value <= est.interval[1]


def test_first_black_counts_only_the_approach():
    frame = syn.straight_passes(30, 0.08, 0.1, np.random.default_rng(8))
    grid = _grid(frame)
    pooled = estimate(grid, 0.1, rng=0, replicates=10).probabilities["BB"]["GF-BF"]
    first = estimate(grid, 0.1, rng=0, replicates=10, first_black=True).probabilities["BB"]["GF-BF"]
    assert pooled.events == first.events == 30
    entry = syn.PATCH.x - math.sqrt(syn.PATCH.r**2 - (syn.PASS_Y - syn.PATCH.y) ** 2)
    approach_steps = (entry - 0.35) / 0.08 / 0.1  # mean start x is 0.35
    assert first.value == pytest.approx(1 / approach_steps, rel=0.05)
    assert pooled.value < 0.5 * first.value  # the steps after the patch dilute the pooled rate


def test_rescore_with_the_same_parameters_changes_nothing(tmp_path):
    from calibrate.validate import PanelEntry, ValidationResult, rescore
    from pfsm.chain import build_chain
    from pfsm.evaluate import expected_cost
    from pfsm.grammar import MANUAL_FSM, MANUAL_VECTOR
    from pfsm.params import params_from_scenario

    prior = params_from_scenario(DEFAULT_SCENARIO)
    c = expected_cost(build_chain(MANUAL_FSM, prior)).expected_cost
    entry = PanelEntry("manual", tuple(MANUAL_VECTOR), c, c, 0.4, (0.3, 0.5), 0.1, 10)
    other = PanelEntry("manual", tuple(MANUAL_VECTOR), c, c, 0.6, (0.5, 0.7), 0.1, 10)
    v = ValidationResult((entry, other), 1.0, 0.1, 1.0, 0.1, 0.0, "prior", "matched", 10, 0, 0.0)
    r = rescore(v, prior, scenario=DEFAULT_SCENARIO)
    assert [e.micro_cost for e in r.entries] == [c, c]
    assert r.mae == pytest.approx(abs(c - 0.4) / 2 + abs(c - 0.6) / 2)
