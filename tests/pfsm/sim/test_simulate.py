import numpy as np
import pytest

from pfsm.errors import SimulationError
from pfsm.grammar import MANUAL_FSM, MANUAL_VECTOR
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.sim.simulate import check_simulator_determinism, evaluate_cost, simulate
from tests.pfsm.sim.fsms import BB_ALONE, LF_ALONE, SP_ALONE


def test_serial_equals_parallel_bit_for_bit():
    chk = check_simulator_determinism(MANUAL_FSM, episodes=4, seed=3, workers=2, horizon_s=15.0,
            scenario=DEFAULT_SCENARIO)
    assert chk.ok, chk.message
    assert len(set(chk.serial)) == 4  # different episodes, different costs


def test_episode_i_does_not_depend_on_the_run_length():
    a = simulate(MANUAL_FSM, 2, 9, horizon_s=10.0, scenario=DEFAULT_SCENARIO).costs
    b = simulate(MANUAL_FSM, 5, 9, horizon_s=10.0, scenario=DEFAULT_SCENARIO).costs
    assert a == b[:2]


def test_result_keys_and_seed_from_generator():
    r = simulate(BB_ALONE, 3, np.random.default_rng(4), horizon_s=5.0, scenario=DEFAULT_SCENARIO)
    d = r.to_dict()
    for key in ("costs", "mean", "std", "sim_seconds", "wall_seconds", "seed"):
        assert key in d
    assert d["sim_seconds"] == pytest.approx(15.0, abs=0.05)
    assert simulate(BB_ALONE, 3, d["seed"], horizon_s=5.0, scenario=DEFAULT_SCENARIO).costs == r.costs
    assert r.mean == pytest.approx(np.mean(r.costs)) and r.std == pytest.approx(np.std(r.costs, ddof=1))


def test_evaluate_cost_is_the_mean():
    c = evaluate_cost(MANUAL_VECTOR, 5, episodes=2, scenario=DEFAULT_SCENARIO)
    assert c == simulate(MANUAL_FSM, 2, 5, scenario=DEFAULT_SCENARIO).mean
    assert evaluate_cost("[1 2 1 0 4 6 3 3]", 5, episodes=2,
            scenario=DEFAULT_SCENARIO) == c  # default continuous part


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_bad_episode_counts(bad):
    with pytest.raises(SimulationError):
        simulate(MANUAL_FSM, bad, 0, scenario=DEFAULT_SCENARIO)


def test_manual_fsm_does_the_task_and_beats_each_behaviour_alone():
    n = 16
    manual = simulate(MANUAL_FSM, n, 2026, scenario=DEFAULT_SCENARIO)
    assert manual.completed_fraction >= 0.7
    for alone in (BB_ALONE, LF_ALONE, SP_ALONE):
        assert manual.mean < simulate(alone, n, 2026, scenario=DEFAULT_SCENARIO).mean


def test_log_and_picture_need_recorded_episodes(tmp_path):
    from pfsm.sim.log import write_log
    from pfsm.sim.picture import save_picture

    r = simulate(MANUAL_FSM, 1, 0, horizon_s=1.0, scenario=DEFAULT_SCENARIO)
    with pytest.raises(SimulationError):
        write_log(r.episode_results, tmp_path / "l.csv")
    with pytest.raises(SimulationError):
        save_picture(r.episode_results, tmp_path / "p.png")
