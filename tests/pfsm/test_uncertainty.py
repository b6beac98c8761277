"""Ranges over the calibration's intervals: the box, sound bounds, attained values, robust rank."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.errors import InvalidParams
from pfsm.grammar import MANUAL_FSM, FsmShape, complete, decode
from pfsm.params import params_from_dict, params_from_scenario
from pfsm.rank import rank_all
from pfsm.requirements import evaluate_requirements
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.uncertainty import (
    corner_models,
    interval_analysis,
    interval_bounds,
    parameter_box,
    robust_rank,
)
from tests.pfsm.helpers import random_fsm

SC = DEFAULT_SCENARIO
PROPS = ['R{"cost"}=? [ C<=1201 ]', 'P=? [ F<=1201 "done" ]', 'P=? [ !"done" U<=1201 "collision" ]',
         'P=? [ F "done" ]', 'P=? [ G<=300 !"black_seen" ]', 'P=? [ !"collision" U "done" ]']


def calibrated_file(width=0.2, speed_width=0.1) -> dict:
    """The prior as a calibrated file: every probability given, with intervals around it."""
    prior = params_from_scenario(SC)
    probs: dict = {}
    iv: dict = {}
    for p in prior.probabilities:
        if p.behavior == "SP":
            continue
        probs.setdefault(p.behavior, {})[p.key] = p.value
        lo = max(0.0, p.value * (1 - width))
        # a probability the prior sets to 0 may be a little above it
        hi = p.value * (1 + width) if p.value > 0 else 2e-3
        iv.setdefault(p.behavior, {})[p.key] = [lo, min(hi, 1.0)]
    v = {"BB": SC.v_BB_m_s, "LF": SC.v_LF_m_s}
    return {"speeds": v, "delays": {"T_OS_NO_BB": 4.6, "T_OC_NO_LF": 1.0, "T_WF_GF_BB": 10.0,
                                    "T_BF_GF_BB": 7.5, "E_dist_LF": 1.4},
            "probabilities": probs, "dt_s": 0.1, "logs": ["synthetic"],
            "intervals": {"speeds": {b: [x * (1 - speed_width), x * (1 + speed_width)]
                                     for b, x in v.items()},
                          "delays": {}, "probabilities": iv}}


@pytest.fixture(scope="module")
def box():
    return parameter_box(calibrated_file(), scenario=SC)


def _draw(box, rng):
    probs = {k: rng.uniform(*r) for k, r in box.probabilities.items()}
    sp = {b: rng.uniform(*r) for b, r in box.speeds.items()}
    return box.point(probs, sp)


def test_the_box_holds_the_nominal_parameters(box):
    assert set(box.speeds) == {"BB", "LF"}
    for (b, key), (lo, hi) in box.probabilities.items():
        assert lo <= box.params.get(b, key).value <= hi
    # the file's numbers as --params reads them
    prior = params_from_dict(calibrated_file(), scenario=SC)
    assert build_chain(MANUAL_FSM, box.params).P.tolist() == build_chain(MANUAL_FSM, prior).P.tolist()


def test_formula_probabilities_range_over_the_corners_of_speeds_and_delays():
    data = {"speeds": {"BB": 0.08, "LF": 0.2}, "delays": {"T_OS_NO_BB": 4.6, "T_OC_NO_LF": 1.0,
            "T_WF_GF_BB": 10.0, "T_BF_GF_BB": 7.5, "E_dist_LF": 1.4}, "probabilities": {},
            "dt_s": 0.1, "intervals": {"speeds": {"LF": [0.15, 0.25]},
                                       "delays": {"T_OS_NO_BB": [3.0, 6.0]}}}
    box = parameter_box(data, scenario=SC)
    src = {u.name: u for u in box.quantities}
    assert src["probabilities.LF.GF-BF"].source == "formula"
    lo, hi = box.probabilities[("LF", "GF-BF")]  # eq. 4: linear in v^LF
    nom = box.params.get("LF", "GF-BF").value
    assert lo == pytest.approx(nom * 0.75) and hi == pytest.approx(nom * 1.25)
    lo, hi = box.probabilities[("BB", "OS-NO")]  # P_delay = dt / T
    assert (lo, hi) == pytest.approx((0.1 / 6.0, 0.1 / 3.0))
    assert ("BB", "GF-BF") not in box.probabilities  # v^BB has no interval
    assert "speeds.BB" in box.fixed


def test_no_intervals_is_an_error():
    data = calibrated_file()
    del data["intervals"]
    with pytest.raises(InvalidParams, match="needs a parameter file with an 'intervals' block"):
        parameter_box(data, scenario=SC)


@pytest.mark.parametrize("seed", range(4))
def test_sound_bounds_contain_every_parameter_set_of_the_box(box, seed):
    rng = np.random.default_rng(seed)
    shape = FsmShape(int(rng.integers(1, 4)), int(rng.integers(1, 3)), 2, 1)
    fsm = MANUAL_FSM if seed == 0 else random_fsm(rng, shape)
    bounds = np.array(interval_bounds(box, fsm, PROPS))
    assert np.all(bounds[:, 0] <= bounds[:, 1])
    points = [box.params] + [_draw(box, rng) for _ in range(40)]
    # and corners: every probability and speed at an end
    for _ in range(20):
        probs = {k: r[int(rng.integers(2))] for k, r in box.probabilities.items()}
        sp = {b: r[int(rng.integers(2))] for b, r in box.speeds.items()}
        try:
            points.append(box.point(probs, sp))
        except InvalidParams:
            pass
    for p in points:
        vals = np.array([r.value for r in evaluate_requirements(PROPS, build_chain(fsm, p))])
        assert np.all(vals >= bounds[:, 0] - 1e-9) and np.all(vals <= bounds[:, 1] + 1e-9), \
            (vals, bounds)


def test_corner_rows_are_the_rows_at_the_corners(box):
    """Each row's 16 extrapolated corner rows are its rows at the corners of its probabilities."""
    from pfsm.grammar import BEHAVIORS
    from pfsm.requirements import augmented
    from pfsm.uncertainty import _bits

    fsm = MANUAL_FSM
    c = corner_models(box, fsm)
    assert c.P.shape[0] == 16 and np.allclose(c.P.sum(axis=2), 1.0)
    assert np.all(c.reward_low <= c.reward_high)
    rng = np.random.default_rng(5)
    keys = list(box.probabilities)
    for _ in range(6):
        ends = {k: int(rng.integers(2)) for k in keys}
        try:
            params = box.point({k: box.probabilities[k][e] for k, e in ends.items()})
        except InvalidParams:
            continue  # outflow above 1: not a parameter set (the corner rows still bound it)
        chain = build_chain(fsm, params)
        where = {n: j for j, n in enumerate(c.names)}  # the corner's states are among them
        cols = np.array([0] + [where[n] + 1 for n in chain.state_names()])
        P = np.zeros((len(c.names) + 1,) * 2)
        P[np.ix_(cols, cols)] = augmented(chain).P
        for name in chain.state_names():
            i = where[name]
            q, f, coll = name.split()[:3]
            b = BEHAVIORS[fsm.behaviors[int(q[1:])]].short
            row_keys = [k for k in keys if k[0] == b and (
                k[1].split("-")[0] == f or (k[1].split("-")[0] == coll and (
                    k[1].endswith("@" + f) or ("@" not in k[1] and (b, k[1] + "@" + f) not in
                                               box.probabilities))))]
            corner = sum(ends[k] << _bits(*k) for k in row_keys)
            assert np.allclose(c.P[corner, i + 1], P[i + 1], atol=1e-12), name


def test_interval_analysis_attained_within_sound(box):
    res = interval_analysis(box, MANUAL_FSM, ['P>=0.8 [ F<=1201 "done" ]'], samples=60, seed=1)
    cost = res.quantity("cost")
    assert cost.sound[0] <= cost.attained[0] <= cost.nominal <= cost.attained[1] <= cost.sound[1]
    done = res.quantity('P>=0.8 [ F<=1201 "done" ]')
    assert done.samples["n"] == 60 and done.verdict in ("holds", "depends", "fails")
    assert done.sound[0] <= done.samples["p2_5"] <= done.samples["p97_5"] <= done.sound[1]
    out = res.to_dict()
    assert set(out) >= {"cost", "properties", "parameters", "samples", "method"}


def test_robust_rank_top_is_the_best_worst_case(box):
    rank = rank_all(box.params)
    rr = robust_rank(rank, box, k=3)
    top = rr.top()
    assert len(top) == 3 and rr.examined < rank.n_distinct
    assert [t["worst_cost"] for t in top] == sorted(t["worst_cost"] for t in top)
    for t in top:
        assert t["worst_cost"] >= t["cost"]
    # a chain not examined costs, even at the nominal point, more than the third worst case
    unexamined = np.isnan(rr.worst)
    assert np.all(rank.chain_costs[unexamined] >= top[-1]["worst_cost"])
    # the first one's worst case bounds its cost anywhere in the box
    fsm = decode(top[0]["vector"])
    rng = np.random.default_rng(0)
    for _ in range(10):
        chain = build_chain(fsm, _draw(box, rng))
        assert evaluate_requirements(['R{"cost"}=? [ C<=1201 ]'], chain)[0].value / 1200 \
            <= top[0]["worst_cost"] + 1e-12


def test_cost_verify_and_rank_with_intervals_cli(tmp_path, capsys):
    f = tmp_path / "P.json"
    f.write_text(json.dumps(calibrated_file()))
    assert main(["cost", "--manual", "--params", str(f), "--interval", "--samples", "20",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["interval"]["cost"]["sound"][0] <= out["expected_cost"] <= out["interval"]["cost"]["sound"][1]
    assert main(["verify", "--manual", "--params", str(f), "--interval", "--samples", "10",
                 "--property", 'P>=0.8 [ F<=1201 "done" ]', "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["interval"]["properties"][0]["name"] == 'P>=0.8 [ F<=1201 "done" ]'
    assert main(["rank", "--params", str(f), "--robust", "--top", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["top"]) == 2 and out["top"][0]["worst_cost"] >= out["top"][0]["cost"]
    assert out["robust_examined"] >= 2
    assert main(["cost", "--manual", "--interval", "--model", "paper"]) == 2
    assert "--interval needs a calibrated parameter file" in capsys.readouterr().err
    assert main(["rank", "--robust", "--model", "paper"]) == 2
    assert "--robust needs a calibrated parameter file" in capsys.readouterr().err
    # the embedded rate model: the highest cost over drawn rankings, sampled
    assert main(["rank", "--robust", "--draws", "1", "--top", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["robust_method"].startswith("sampled") and out["top"][0]["worst_cost"] >= \
        out["top"][0]["cost"]


@pytest.mark.slow
def test_robust_rank_equals_the_worst_case_of_every_chain(box):
    from pfsm.constrained import representatives
    from pfsm.uncertainty import _worst_costs

    rank = rank_all(box.params)
    reps = representatives(rank)
    models = [corner_models(box, decode(complete(rank.vectors[reps[c]].astype(float))))
              for c in range(rank.n_distinct)]
    worst = _worst_costs(models, rank.horizon_steps)
    rr = robust_rank(rank, box, k=10)
    want = np.lexsort((reps, worst))[:10]
    assert [t["chain"] for t in rr.top()] == want.tolist()
