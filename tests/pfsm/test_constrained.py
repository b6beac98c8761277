"""The ranking under requirements equals a brute-force filter, and the 0.885 example holds."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfsm.chain import build_chain
from pfsm.cli.main import main
from pfsm.constrained import rank_feasible
from pfsm.errors import Unsatisfiable
from pfsm.evaluate import completion
from pfsm.grammar import complete, decode
from pfsm.params import params_from_scenario
from pfsm.rank import rank_all
from pfsm.scenario import DEFAULT_SCENARIO

PRIOR = params_from_scenario(DEFAULT_SCENARIO)
DONE_885 = 'P>=0.885 [ F<=1201 "done" ]'


@pytest.fixture(scope="module")
def ranked():
    rank = rank_all(PRIOR)
    return rank, rank_feasible(rank, [DONE_885, 'P<=0.5 [ !"done" U<=1201 "collision" ]'], PRIOR)


def test_equals_a_brute_force_filter_of_every_distinct_chain(ranked):
    rank, feas = ranked
    done = np.empty(rank.n_distinct)
    for c in range(rank.n_distinct):
        chain = build_chain(decode(feas.vector_of(c)), PRIOR)
        d = chain.labels["done"]  # another code path: done absorbing, 1200 steps from X_0
        A = chain.P.copy()
        A[d] = 0.0
        A[d, d] = 1.0
        done[c] = (chain.initial @ np.linalg.matrix_power(A, 1200))[d].sum()
    assert np.abs(done - feas.values[:, 0]).max() < 1e-12
    want = (done >= 0.885) & (feas.values[:, 1] <= 0.5)
    assert np.array_equal(feas.feasible, want)
    order = feas.order()
    assert set(order) == set(np.flatnonzero(want))
    costs = rank.chain_costs[order]
    assert np.all(np.diff(costs) >= 0)


def test_a_vector_has_the_values_of_its_representative(ranked):
    rank, feas = ranked
    rng = np.random.default_rng(0)
    for i in rng.choice(rank.n_vectors, size=60, replace=False):
        chain = build_chain(decode(complete(rank.vectors[i].astype(float))), PRIOR)
        got = completion(chain, 1200).p_done_by_step[1200]
        assert got == pytest.approx(feas.values[rank.chain_of[i], 0], abs=1e-12)


def test_a_requirement_of_0885_changes_the_answer(ranked):
    rank = ranked[0]
    feas = rank_feasible(rank, [DONE_885], PRIOR)
    best_p = feas.values[:, 0].max()
    assert best_p == pytest.approx(0.8890, abs=5e-4)  # "the best reach about 0.889"
    first = rank.top(1)[0]
    assert feas.values[int(np.argmin(rank.chain_costs)), 0] == pytest.approx(0.8816, abs=5e-4)
    best = feas.top(1)[0]
    assert best["cost"] > first["cost"]
    assert best["vector"][:8].astype(int).tolist() == [2, 1, 1, 0, 0, 2, 0, 1]
    with pytest.raises(Unsatisfiable, match=r"the best reaches 0\.88896"):
        rank_feasible(rank, ['P>=0.9 [ F<=1201 "done" ]'], PRIOR).require_feasible()


def test_rank_require_cli(capsys):
    assert main(["rank", "--top", "3", "--require", DONE_885, "--json", "--model", "paper"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [t["vector"][:8] for t in out["top"]][0] == [2, 1, 1, 0, 0, 2, 0, 1]
    assert all(t["values"][DONE_885] >= 0.885 for t in out["top"])
    assert out["feasible_distinct"] == 8
    assert out["requirements"][0]["best"] == pytest.approx(0.88896, abs=1e-5)
    assert main(["rank", "--require", 'P>=0.9 [ F<=1201 "done" ]', "--model", "paper"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "best reaches 0.88896" in err
    assert main(["rank", "--require", 'P>=0.9 [ F<=1201 "finished" ]']) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown label 'finished'" in err
