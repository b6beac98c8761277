"""Per-state results, witness paths and sweeps: against brute force, pfsm cost and Storm."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.grammar import MANUAL_FSM, complete, decode
from pfsm.params import params_from_scenario
from pfsm.requirements import augmented, evaluate_requirement, state_values
from pfsm.scenario import DEFAULT_SCENARIO
from verify.states import describe_state, state_table
from verify.sweep import parse_sweep, prior_file, set_parameter, sweep
from verify.witness import witness_paths

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
NAMES = ["q0 GF NO m0", "q0 GF OS m0", "q0 BF NO m1", "q0 GF OC m0", "q0 WF NO m1"]


@dataclass
class TinyChain:
    """A hand-made chain with names in the chain's style (what the modules read)."""

    P: np.ndarray
    initial: np.ndarray
    labels: dict

    @property
    def n_states(self):
        return self.P.shape[0]

    @property
    def reward(self):
        return np.zeros(self.n_states)

    def state_names(self):
        return NAMES[: self.n_states]


@dataclass
class OneSlot:
    behaviors: tuple = (1,)


def random_tiny(rng) -> TinyChain:
    P = rng.random((5, 5)) * (rng.random((5, 5)) < 0.7)
    P[np.arange(5), np.arange(5)] += 0.2  # self-loops: paths with cycles
    P /= P.sum(axis=1, keepdims=True)
    x0 = rng.random(5)
    x0 /= x0.sum()
    m = np.array([0, 0, 1, 0, 1], bool)
    return TinyChain(P, x0, {"done": np.array([0, 0, 0, 0, 1], bool), "black_seen": m,
                             "collision": np.array([0, 0, 0, 1, 0], bool)})


def brute_force(chain, target, avoid, floor):
    """Every path from the start to the first target state of probability >= floor, by DFS."""
    model = augmented(chain)
    goal = model.labels[target]
    blocked = np.zeros_like(goal) if avoid is None else model.labels[avoid] & ~goal
    found = []

    def walk(s, p):
        if goal[s]:
            found.append(p)
            return
        for t in np.flatnonzero(model.P[s] > 0):
            q = p * model.P[s, t]
            if q >= floor and not blocked[t]:
                walk(int(t), q)

    walk(0, 1.0)
    return sorted(found, reverse=True)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("target, avoid", [("done", None), ("done", "collision"),
                                           ("collision", "done")])
def test_witness_paths_are_the_most_probable_ones(seed, target, avoid):
    chain = random_tiny(np.random.default_rng(seed))
    res = witness_paths(chain, OneSlot(), target, paths=8, avoid=avoid)
    if not res.paths:
        assert res.reach_probability == 0.0
        return
    got = [p.probability for p in res.paths]
    want = brute_force(chain, target, avoid, got[-1] * (1 - 1e-9))[: len(got)]
    assert got == pytest.approx(want, rel=1e-12)
    for p in res.paths:  # a path's probability is the product of its steps
        assert np.prod([s["probability"] for s in p.steps]) == pytest.approx(p.probability)
        assert chain.labels[target][p.states[-1] - 1]
        assert not any(chain.labels[target][s - 1] for s in p.states[1:-1])
    assert res.covered <= res.reach_probability + 1e-12


def test_on_an_acyclic_chain_the_paths_add_up_to_the_reach_probability():
    P = np.array([[0, .5, .3, 0, .2], [0, 0, .6, .4, 0], [0, 0, 0, 0, 1.], [0, 0, 0, 1., 0],
                  [0, 0, 0, 0, 1.]])
    chain = TinyChain(P, np.array([0.7, 0.3, 0, 0, 0]),
                      {"done": np.array([0, 0, 0, 0, 1], bool),
                       "black_seen": np.array([0, 0, 1, 0, 1], bool),
                       "collision": np.array([0, 0, 0, 1, 0], bool)})
    res = witness_paths(chain, OneSlot(), "done", paths=50)
    assert len(res.paths) == 4  # every path to done (state 3 is a trap)
    assert res.covered == pytest.approx(res.reach_probability)
    assert res.reach_probability == pytest.approx(0.7 * (0.5 * 0.6 + 0.3 + 0.2) + 0.3 * 0.6)
    assert [p.probability for p in res.paths] == pytest.approx([0.21, 0.21, 0.18, 0.14])


def test_fig2_witness_and_per_state_values():
    chain = build_chain(MANUAL_FSM, PRIOR)
    w = witness_paths(chain, MANUAL_FSM, "done", paths=3)
    assert w.paths[0].probability >= w.paths[1].probability >= w.paths[2].probability
    assert w.paths[0].steps[-1]["floor"] == "WF" and w.paths[0].steps[-1]["black_seen"]
    assert w.reach_probability == pytest.approx(1.0)
    table = state_table(chain, MANUAL_FSM, ['P=? [ F "done" ]', 'P>=0.9 [ F<=1201 "done" ]'])
    assert len(table.rows) == chain.n_states and table.storm_difference < 1e-10
    ever = np.array([r["values"]['P=? [ F "done" ]'] for r in table.rows])
    assert chain.initial @ ever == pytest.approx(table.start_values['P=? [ F "done" ]'])
    bounded = state_values('P=? [ F<=1201 "done" ]', chain)[1:]
    assert [r["values"]['P>=0.9 [ F<=1201 "done" ]'] for r in table.rows] == pytest.approx(bounded)
    d = describe_state("q1 WF OC m1", MANUAL_FSM)
    assert d["behavior"] == "LF" and "obstacle collision" in d["words"] and d["black_seen"]


@pytest.mark.parametrize("spec", ["speeds.LF=0.1:0.3:3", "delays.T_OS_NO_BB=2:8:3",
                                  "probabilities.BB.GF-BF=0.001:0.004:2"])
def test_a_sweep_reproduces_pfsm_cost_at_each_value(tmp_path, capsys, spec):
    res = sweep(MANUAL_FSM, parse_sweep(spec), scenario=DEFAULT_SCENARIO,
                properties=['P>=0.9 [ F<=601 "done" ]'])
    base = prior_file(DEFAULT_SCENARIO)
    for row in res.rows:
        f = tmp_path / f"p{row['value']}.json"
        f.write_text(json.dumps(set_parameter(base, res.spec.name, row["value"])))
        assert main(["cost", "--manual", "--params", str(f), "--json"]) == 0
        assert json.loads(capsys.readouterr().out)["expected_cost"] == row["cost"]
        chain = build_chain(MANUAL_FSM, params_from_scenario(DEFAULT_SCENARIO))
        if row["value"] == res.nominal:
            assert row["cost"] == pytest.approx(
                evaluate_requirement('R{"cost"}=? [ C<=1201 ]', chain).value / 1200)


def test_verify_cli_per_state_witness_sweep(tmp_path, capsys):
    argv = ["verify", "[2 1 1 0 0 2 0 1]", "--per-state", "--witness", "collision", "--avoid",
            "done", "--paths", "2", "--property", 'P>=0.885 [ F<=1201 "done" ]', "--sweep",
            "speeds.BB=0.05:0.1:3", "--json", "--model", "paper"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    fsm = decode(complete([2, 1, 1, 0, 0, 2, 0, 1]))
    assert len(out["per_state"]) == build_chain(fsm, PRIOR).n_states
    assert out["per_state_storm_difference"] < 1e-10
    assert len(out["witnesses"]) == 2 and out["witness"]["avoid"] == "done"
    assert out["witnesses"][0]["probability"] >= out["witnesses"][1]["probability"]
    assert [r["value"] for r in out["sweep"]] == pytest.approx([0.05, 0.075, 0.1])
    assert set(out["sweep"][0]) == {"value", "cost", 'P=? [ F<=1201 "done" ]',
                                    'P>=0.885 [ F<=1201 "done" ]'}
    csv = tmp_path / "s.csv"
    assert main(["verify", "--manual", "--sweep", "speeds.LF=0.1:0.2:2", "-o", str(csv),
                 "--model", "paper"]) == 0
    assert csv.read_text().splitlines()[0].startswith("speeds.LF,cost,")
    png = tmp_path / "s.png"
    assert main(["verify", "--manual", "--sweep", "speeds.LF=0.1:0.2:2", "-o", str(png),
                 "--model", "paper"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()


@pytest.mark.parametrize("argv, says", [
    (["--sweep", "speed.LF=0.1:0.2:3"], "unknown parameter 'speed.LF'; allowed: speeds.BB"),
    (["--sweep", "speeds.LF=0.1:0.2:0"], "the range is empty"),
    (["--sweep", "speeds.LF=0.1:2:3"], "; allowed: a number in [0, 0.81]"),
    (["--witness", "finished"], "witness label 'finished' is not a label"),
    (["--paths", "3"], "--paths and --avoid go with --witness"),
    (["-o", "x.csv"], "-o needs --sweep"),
    (["--property", 'P>=0.9 [ F<=1201 "dne" ]'], "unknown label 'dne'"),
])
def test_bad_analysis_input_is_one_line_and_status_2(capsys, argv, says):
    assert main(["verify", "--manual", *argv, "--model", "paper"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and says in err


def test_a_sweep_of_a_vector_input_on_the_rate_model_is_cost_at_each_value(capsys):
    assert main(["verify", "--manual", "--sweep", "a_LF=0.3:0.9:3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [r["value"] for r in out["sweep"]] == pytest.approx([0.3, 0.6, 0.9])
    assert out["sweep_parameter"]["nominal"] == 0.5 and out["model"] == "rates"
    for row in out["sweep"]:
        v = "[1 2 1 0 4 6 3 3 0.5 0.25 {:g} 0 0.25 0.35 0.25 0.25]".format(row["value"])
        assert main(["cost", v, "--json"]) == 0
        assert row["cost"] == pytest.approx(json.loads(capsys.readouterr().out)["expected_cost"],
                                            abs=1e-12)
    assert main(["verify", "--manual", "--sweep", "speeds.LF=0.1:0.3:3"]) == 2
    assert "sweep an input of the vector" in capsys.readouterr().err
    assert main(["verify", "--manual", "--sweep", "a_BB=0.5:1.5:3"]) == 2
    assert "allowed: values in [0, 1]" in capsys.readouterr().err
