"""``calibrate.explain``: micro and pymunk side by side, and the error decomposed over cells."""

from __future__ import annotations

import json

import numpy as np
import pytest

from calibrate.explain import (
    CELLS,
    COARSE,
    N_CELLS,
    cell_index,
    cell_name,
    explain,
    micro_side,
    save_figure,
    summarize_episode,
    time_grid,
)
from pfsm.chain import build_chain
from pfsm.errors import InvalidParams, SimulationError
from pfsm.evaluate import completion, expected_cost
from pfsm.grammar import MANUAL_VECTOR, complete, decode
from pfsm.params import params_from_scenario
from pfsm.percepts import BF, GF, NO, WF
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.episode import run_episode
from pfsm.sim.simulate import episode_seed, simulate

PARAMS = params_from_scenario(DEFAULT_SCENARIO)
HORIZON = 20.0
EPISODES = 3
STOP = "[3 3 1 0 3 4 3 4]"
PANEL = [("manual", MANUAL_VECTOR), ("switch", "[1 2 1 0 6 6 3 3]"), ("stop", STOP)]
SEED = 5


@pytest.fixture(scope="module")
def serial():
    return explain(PARAMS, PANEL, episodes=EPISODES, seed=SEED, workers=1, horizon_s=HORIZON,
            scenario=DEFAULT_SCENARIO)


def _strip(d: dict) -> dict:
    return {k: v for k, v in d.items() if k != "wall_seconds"}


def test_cells_and_names():
    assert N_CELLS == 90 and CELLS.shape == (90, 4)
    assert all(cell_index(*row) == i for i, row in enumerate(CELLS.tolist()))
    assert cell_name((2, GF, NO, 0)) == ("light following on grey floor, nothing in range, "
                                         "before black was seen")
    assert cell_name((2, GF, None, 1), short=True) == "LF GF m1"
    t = time_grid(2.2, 0.5)
    assert t.tolist() == [0.0, 0.5, 1.0, 1.5, 2.0, 2.2]


@pytest.mark.parametrize("vector", [MANUAL_VECTOR, "[2 1 1 0 2 2 6 6]", "[1 2 1 0 6 6 3 3]",
                                    "[2 1 1 0 3 0 4 0]"])
def test_micro_end_values_are_expected_cost_and_completion(vector):
    v = complete(vector) if isinstance(vector, str) else vector
    chain = build_chain(decode(v), PARAMS)
    T = PARAMS.horizon_steps
    side = micro_side(chain, T, time_grid(T * PARAMS.dt_s, 0.5))
    cost = expected_cost(chain, T).expected_cost
    assert side.mean_cost == pytest.approx(cost, rel=1e-12, abs=1e-14)
    assert side.cumulative_cost[-1] == side.mean_cost
    assert side.done[-1] == completion(chain, T).p_done_by_step[-1]
    assert side.black_seen[0] == pytest.approx(PARAMS.P_i[BF], abs=1e-15)
    assert side.share.sum() == pytest.approx(1.0, abs=1e-12)
    # on the chain the mean cost is the share-weighted cell cost
    assert side.share @ side.step_cost == pytest.approx(cost, rel=1e-12)
    # curves are non-decreasing probabilities / accumulated costs
    for curve in (side.black_seen, side.done, side.cumulative_cost):
        assert np.all(np.diff(curve) >= -1e-12) and curve[0] >= 0 and curve[-1] <= 1 + 1e-12


def test_micro_and_pymunk_ends(serial):
    T = serial.micro_steps
    assert T == round(HORIZON / PARAMS.dt_s) and serial.times_s[-1] == HORIZON
    for (_, v), e in zip(PANEL, serial.entries):
        chain = build_chain(decode(v if not isinstance(v, str) else complete(v)), PARAMS)
        assert e.micro.mean_cost == pytest.approx(expected_cost(chain, T).expected_cost,
                                                  rel=1e-12, abs=1e-14)
        assert e.micro.done[-1] == completion(chain, T).p_done_by_step[-1]
        assert e.sim.cumulative_cost[-1] == pytest.approx(e.sim.mean_cost, rel=1e-12)
        assert e.sim.share.sum() == pytest.approx(1.0, abs=1e-12)
        assert e.micro.share.sum() == pytest.approx(1.0, abs=1e-12)
        visited = e.sim.share > 0
        assert np.isnan(e.sim.step_cost[~visited]).all()
        assert e.sim.share[visited] @ e.sim.step_cost[visited] == pytest.approx(e.sim.mean_cost,
                                                                               rel=1e-12)


def test_decomposition_sums_to_the_error(serial):
    for e in serial.entries:
        assert e.occupancy_total + e.step_total == pytest.approx(e.error, abs=1e-12)
        for by in (("behavior", "floor", "collision", "seen"), COARSE, ("behavior",), ()):
            assert sum(c.value for c in e.contributions(by=by)) == pytest.approx(e.error, abs=1e-12)
        terms = e.contributions(3)
        assert len(terms) <= 3 and all(abs(a.value) >= abs(b.value)
                                       for a, b in zip(terms, terms[1:]))
        assert all(c.text.endswith(f"{c.value:+.3f}") for c in terms)
    with pytest.raises(InvalidParams, match="allowed: behavior"):
        serial.entries[0].contributions(by=("colour",))


def test_pymunk_side_is_simulate(serial):
    for (_, v), e in zip(PANEL, serial.entries):
        fsm = decode(v if not isinstance(v, str) else complete(v))
        sim = simulate(fsm, EPISODES, e.seed, horizon_s=HORIZON, scenario=DEFAULT_SCENARIO)
        assert e.seed == SEED
        assert e.sim.mean_cost == sim.mean
        assert tuple(e.sim_costs) == sim.costs
        lo, hi = e.sim_interval
        assert lo <= e.sim.mean_cost <= hi


def test_workers_do_not_change_the_result(serial):
    parallel = explain(PARAMS, PANEL, episodes=EPISODES, seed=SEED, workers=2, horizon_s=HORIZON,
            scenario=DEFAULT_SCENARIO)
    assert json.dumps(_strip(parallel.to_dict())) == json.dumps(_strip(serial.to_dict()))


def test_seed_per_fsm():
    res = explain(PARAMS, [STOP, STOP], episodes=2, seed=[1, 2], horizon_s=2.0, scenario=DEFAULT_SCENARIO)
    assert [e.seed for e in res.entries] == [1, 2]
    for e in res.entries:
        assert e.sim.mean_cost == simulate(decode(complete(STOP)), 2, e.seed,
                                           horizon_s=2.0, scenario=DEFAULT_SCENARIO).mean
    with pytest.raises(SimulationError, match="one per FSM"):
        explain(PARAMS, [STOP, STOP], episodes=1, seed=[1], horizon_s=2.0, scenario=DEFAULT_SCENARIO)
    with pytest.raises(SimulationError, match="episodes"):
        explain(PARAMS, [STOP], episodes=0, horizon_s=2.0, scenario=DEFAULT_SCENARIO)
    with pytest.raises(InvalidParams, match="at least one FSM"):
        explain(PARAMS, [], episodes=1, horizon_s=2.0, scenario=DEFAULT_SCENARIO)


def test_stop_has_closed_form_curves(serial):
    e = serial.entries[2]
    p_gf, p_bf, p_wf = PARAMS.P_i
    t = serial.times_s
    # micro: nothing changes, the start floor decides everything
    assert np.allclose(e.micro.black_seen, p_bf, atol=1e-15)
    assert np.all(e.micro.done == 0.0)
    k = np.rint(t / PARAMS.dt_s)
    assert np.allclose(e.micro.cumulative_cost, k / serial.micro_steps * (1 - 0.5 * p_bf),
                       rtol=1e-12, atol=1e-15)
    want = np.zeros(N_CELLS)
    want[cell_index(3, GF, NO, 0)] = p_gf
    want[cell_index(3, BF, NO, 1)] = p_bf
    want[cell_index(3, WF, NO, 0)] = p_wf
    assert np.allclose(e.micro.share, want, atol=1e-15)
    # pymunk: the robot never moves, so each episode's cost is sigma_F of its start
    sF0 = []
    for i in range(EPISODES):
        ep = run_episode(decode(complete(STOP)), episode_seed(SEED, i), horizon_s=HORIZON,
                scenario=DEFAULT_SCENARIO)
        f0 = int(ep.world.arena.floor_at(ep.world.start.x_m, ep.world.start.y_m))
        sF0.append(0.5 if f0 == BF else 1.0)
        assert ep.cost == sF0[-1]
    on_black = np.mean([s == 0.5 for s in sF0])
    assert np.all(e.sim.black_seen == on_black) and np.all(e.sim.done == 0.0)
    K = np.floor(t / 0.032 + 1e-9)
    assert np.allclose(e.sim.cumulative_cost, K / serial.sim_steps * np.mean(sF0), rtol=1e-12)
    visited = e.sim.share > 0
    assert np.all(e.sim.step_cost[visited] == np.where(CELLS[visited, 3] == 1, 0.5, 1.0))
    assert e.sim.share[cell_index(3, BF, NO, 1)] == on_black


def test_summarize_episode_counts_every_step():
    fsm = decode(MANUAL_VECTOR)
    ep = run_episode(fsm, episode_seed(3, 0), horizon_s=4.0, record=True, scenario=DEFAULT_SCENARIO)
    grid = np.array([0, 10, 50, ep.steps])
    s = summarize_episode(ep, DEFAULT_SCENARIO, grid)
    assert s.cell_steps.sum() == ep.steps
    assert s.cell_cost.sum() == pytest.approx(ep.cost * ep.steps, rel=1e-12)
    assert s.cum_cost[0] == 0.0 and s.cum_cost[-1] == pytest.approx(ep.cost * ep.steps, rel=1e-12)
    # only the behaviours the FSM ran, and no black floor before black was seen
    used = CELLS[s.cell_steps > 0]
    assert set(used[:, 0]) <= {1, 2}
    assert not ((used[:, 1] == BF) & (used[:, 3] == 0)).any()
    with pytest.raises(SimulationError, match="record=True"):
        summarize_episode(run_episode(fsm, 1, horizon_s=0.5,
                scenario=DEFAULT_SCENARIO), DEFAULT_SCENARIO, grid[:1])


def test_to_dict_and_figure(serial, tmp_path):
    d = serial.to_dict()
    text = json.dumps(d, allow_nan=False)  # strict JSON: NaN became null
    assert len(d["fsms"]) == 3 and d["fsms"][0]["name"] == "manual"
    assert d["fsms"][2]["top"][0]["text"].startswith("stop on ")
    assert len(d["times_s"]) == len(d["fsms"][0]["micro"]["black_seen"])
    assert "Spearman" in serial.summary() and text
    png = save_figure(serial, tmp_path / "explain.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_validate_explained_runs_the_same_episodes(tmp_path):
    """validate(explain=True) goes through explain's recorder; its pymunk means must be the
    ones the plain validation draws from the same seeds."""
    from calibrate.validate import validate

    short = DEFAULT_SCENARIO.with_(horizon_s=6.0)
    plain = validate(PARAMS, panel=2, episodes=2, seed=4, scenario=short)
    told = validate(PARAMS, panel=2, episodes=2, seed=4, scenario=short, explain=True)
    assert [e.sim_mean for e in told.entries] == [e.sim_mean for e in plain.entries]
    assert [e.micro_cost for e in told.entries] == [e.micro_cost for e in plain.entries]
    assert plain.explanation is None
    assert [e.name for e in told.explanation.entries] == [e.name for e in plain.entries]


def test_cli_explain_writes_figure_and_data(tmp_path, capsys):
    from pfsm.cli.main import main

    scen = tmp_path / "short.toml"
    scen.write_text("horizon_s = 6.0\n")
    png = tmp_path / "ex.png"
    P = tmp_path / "P.json"
    from pfsm.params import _geometric_delays

    P.write_text(json.dumps({"probabilities": {}, "speeds": {"BB": 0.08, "LF": 0.2}, "dt_s": 0.1,
                             "delays": _geometric_delays(DEFAULT_SCENARIO, 0.08)}))
    assert main(["calibrate", "validate", "--params", str(P), "--panel", "1", "--episodes", "2",
                 "--scenario", str(scen), "--explain", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["explain"]["picture"] == str(png) and png.stat().st_size > 1000
    data = json.loads((tmp_path / "ex.json").read_text())
    assert [f["name"] for f in data["fsms"]] == [e["name"] for e in out["panel"]]
    assert set(out["explain"]["contributions"]) == {e["name"] for e in out["panel"]}
    assert main(["calibrate", "validate", "--params", str(P), "--explain",
                 str(tmp_path / "ex.txt")]) == 2
    assert "--explain" in capsys.readouterr().err
