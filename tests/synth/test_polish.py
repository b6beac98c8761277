"""A4's polish: the positions the model reads smoothly, a bounded descent that never ends above
its start, respects its cap, and gives the same rows every time; and the descent of a design's
discrete positions, which does the same one position at a time."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.errors import SynthesisError
from pfsm.grammar import CONDITIONS, DEFAULT_SHAPE, default_continuous, discrete_bounds, join
from pfsm.params import load_params
from pfsm.scenario import DEFAULT_SCENARIO
from pfsm.surfaces import load_surfaces
from synth.fullmodel import (
    FLOOR_BAND,
    FLOOR_RANGE,
    FLOOR_WIDE,
    BoxedVectorMap,
    SurfaceExactObjective,
    u_of_vector,
)
from synth.polish import descend, polish
from tests.pfsm import surface_files

ND = DEFAULT_SHAPE.n_discrete
#: BB until grey with black seen, then LF, back to BB on grey with something in range.
WINNER = [1, 2, 1, 0, 1, 6, 1, 3]


@pytest.fixture(scope="module")
def objective(tmp_path_factory):
    path = surface_files.write(tmp_path_factory.mktemp("polish") / "P.json")
    params = load_params(path, scenario=DEFAULT_SCENARIO)
    surf = load_surfaces(path, scenario=DEFAULT_SCENARIO)
    return SurfaceExactObjective(BoxedVectorMap(surf), params, surf, 200)


def _row(objective, discrete):
    d = np.asarray(discrete, dtype=float)
    return u_of_vector(objective.vmap, join(d, default_continuous(d, DEFAULT_SHAPE),
                                            DEFAULT_SHAPE))


class _Bowl:
    """A known answer: a quadratic bowl in the smooth positions, centred at 0.3."""

    def __init__(self, vmap):
        self.vmap = vmap
        self.level = "micro-exact"

    def timed(self, X, seeds=None):
        X = np.atleast_2d(X)
        out = np.zeros((X.shape[0], 2))
        for i, x in enumerate(X):
            s = np.asarray(self.vmap.smooth_positions(x[:ND]), dtype=int)
            out[i, 0] = float(np.sum((x[ND + s] - 0.3) ** 2))
        return out


def test_smooth_positions_of_the_winner(objective):
    # BB's two parameters (slot 0), LF's aggressivity (slot 1), the in-range threshold of
    # condition 3 (transition 1's second condition)
    assert objective.vmap.smooth_positions(np.asarray(WINNER, float)) == (0, 1, 2, 7)
    # a second BB slot reads the first's; no in-range condition, no threshold
    assert objective.vmap.smooth_positions(np.asarray([1, 1, 1, 0, 1, 6, 1, 2], float)) == (0, 1)


def _floor_positions(discrete) -> list[int]:
    """The vector positions of ``discrete``'s floor-condition thresholds."""
    off = ND + DEFAULT_SHAPE.n_states * DEFAULT_SHAPE.n_behavior_params
    C = np.asarray(discrete)[DEFAULT_SHAPE.slices["C"]]
    return [off + j * DEFAULT_SHAPE.n_condition_params for j, c in enumerate(C)
            if c not in (0, 3, 4)]


def test_only_smooth_and_floor_positions_move_the_cost(objective):
    row = _row(objective, WINNER)
    smooth = set(objective.vmap.smooth_positions(row[:ND]))
    floor = {p - ND for p in _floor_positions(WINNER)}  # positions of u
    base = objective(row[None])[0]
    for i in range(DEFAULT_SHAPE.n_continuous):
        x = row.copy()
        x[ND + i] = 0.9 if x[ND + i] < 0.5 else 0.1
        moved = objective(x[None])[0] != base
        if i in smooth:
            assert moved, f"smooth position {i} changes nothing"
        elif i not in floor:
            assert not moved, f"position {i} is read by the model"


@given(u=st.floats(0.0, 1.0))
@settings(max_examples=40, deadline=None)
def test_a_floor_threshold_is_the_narrowest_of_its_range(objective, u):
    row = _row(objective, WINNER)
    floor = _floor_positions(WINNER)
    row[floor] = u  # a row's positions are its vector's
    v = objective.vmap.full(row)
    assert np.all(v[floor] == (FLOOR_BAND if u < 0.5 else FLOOR_WIDE))
    assert (FLOOR_BAND, FLOOR_WIDE) == (FLOOR_RANGE[0][0], FLOOR_RANGE[1][0])


@pytest.mark.parametrize("discrete", [WINNER, [1, 2, 1, 0, 1, 6, 1, 1], [1, 2, 1, 0, 6, 2, 1, 6],
                                      [2, 1, 1, 1, 5, 0, 2, 4]])
def test_the_model_reads_every_threshold_of_a_range_alike(objective, discrete):
    # why A4 gives every floor threshold one value per range: the model cannot tell them apart
    v = objective.vmap.full(_row(objective, discrete))
    floor = _floor_positions(discrete)
    for a, b in FLOOR_RANGE:
        costs = set()
        for w in (a, a + 0.05, b - 0.15, b):
            x = v.copy()
            x[floor] = w
            costs.add(objective.cost(x))
        assert len(costs) == 1


def test_the_polish_finds_a_bowls_centre(objective):
    bowl = _Bowl(objective.vmap)
    row = _row(objective, WINNER)
    res = polish(bowl, row, max_evaluations=200)
    idx = ND + np.asarray(res.smooth)
    assert np.allclose(res.row[idx], 0.3, atol=1e-4)
    # what is not descended stays as it was; the start is the first row evaluated
    rest = np.setdiff1d(np.arange(row.size), idx)
    assert np.array_equal(res.row[rest], row[rest])
    assert np.array_equal(res.rows[0], row) and res.start_cost == res.costs[0]
    assert res.cost == res.costs.min() and res.evaluations <= 200


def test_the_cap_is_kept(objective):
    row = _row(objective, WINNER)
    res = polish(_Bowl(objective.vmap), row, max_evaluations=3)
    assert res.evaluations == 3 and "cap" in res.message
    smooth = ND + np.asarray(objective.vmap.smooth_positions(row[:ND]))
    assert polish(_Bowl(objective.vmap), row, max_evaluations=1).cost \
        == pytest.approx(float(np.sum((row[smooth] - 0.3) ** 2)))


def test_on_the_model_the_polish_never_ends_above_its_start(objective):
    row = _row(objective, WINNER)
    res = polish(objective, row, max_evaluations=40)
    assert res.cost <= res.start_cost
    assert res.cost == pytest.approx(objective(res.row[None])[0], abs=1e-12)
    assert res.evaluations <= 40 and res.seconds.shape == res.costs.shape


@settings(max_examples=15, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=8, max_size=8),
       st.sampled_from([WINNER, [1, 2, 1, 0, 0, 6, 1, 6], [2, 1, 1, 1, 3, 6, 6, 6]]))
def test_any_start_is_kept_or_beaten(objective, u, discrete):
    row = np.r_[np.asarray(discrete, float), np.asarray(u)]
    res = polish(objective, row, max_evaluations=12)
    assert res.cost <= res.start_cost and res.cost == res.costs.min()
    assert np.all((res.row[ND:] >= 0) & (res.row[ND:] <= 1))
    assert np.array_equal(res.row[:ND], row[:ND])


def test_the_polish_evaluates_its_start_once(objective):
    res = polish(objective, _row(objective, WINNER), max_evaluations=30)
    assert len({r.tobytes() for r in res.rows}) == res.evaluations
    assert sum(np.array_equal(r, res.rows[0]) for r in res.rows) == 1


def test_the_same_start_gives_the_same_rows(objective):
    a = polish(objective, _row(objective, WINNER), max_evaluations=15)
    b = polish(objective, _row(objective, WINNER), max_evaluations=15)
    assert np.array_equal(a.rows, b.rows) and np.array_equal(a.costs, b.costs)


def test_bad_input_is_named(objective):
    row = _row(objective, WINNER)
    with pytest.raises(SynthesisError, match="max_evaluations = 0"):
        polish(objective, row, max_evaluations=0)
    with pytest.raises(SynthesisError, match=r"shape \(5,\)"):
        polish(objective, row[:5], max_evaluations=5)


class _Hamming:
    """A known answer: the number of discrete positions that differ from a target."""

    def __init__(self, vmap, target):
        self.vmap, self.target = vmap, np.asarray(target, dtype=float)
        self.level = "micro-exact"

    def timed(self, X, seeds=None):
        X = np.atleast_2d(X)
        return np.c_[np.sum(X[:, :ND] != self.target, axis=1).astype(float),
                     np.zeros(X.shape[0])]


def _neighbours() -> int:
    lower, upper = discrete_bounds(DEFAULT_SHAPE)
    return int(np.sum(upper - lower))


def test_the_descent_walks_to_a_known_structure_one_position_at_a_time(objective):
    target = [2, 1, 1, 1, 3, 6, 6, 6]
    start = _row(objective, WINNER)
    res = descend(_Hamming(objective.vmap, target), start, max_evaluations=1000,
                  openings=False)
    assert np.array_equal(res.row[:ND], target) and res.cost == 0.0
    # every changed position is one step, the first position first among equal gains
    differ = [i for i in range(ND) if WINNER[i] != target[i]]
    assert res.moves == tuple((i, target[i]) for i in differ)
    # each row once: after a move, the moved position's changes were all the step before's,
    # and from the third step on, undoing the move before the last is a row of that step too
    lower, upper = discrete_bounds(DEFAULT_SHAPE)
    again = int(sum(upper[i] - lower[i] for i in differ)) + len(differ) - 1
    assert res.evaluations == 1 + (len(differ) + 1) * _neighbours() - again
    assert len({r.tobytes() for r in res.rows}) == res.evaluations
    assert np.array_equal(res.row[ND:], start[ND:]) and res.start_cost == len(differ)


class _Exactly(_Hamming):
    """A known answer: 0 on one discrete part, 1 elsewhere (no single change helps)."""

    def timed(self, X, seeds=None):
        out = super().timed(X, seeds)
        out[:, 0] = np.minimum(out[:, 0], 1.0)
        return out


def test_the_descent_opens_a_closed_transition_whole(objective):
    # light following returns to itself, on conditions never read; handing back needs the
    # destination and both conditions at once
    start = _row(objective, [1, 2, 1, 1, 1, 6, 0, 3])
    target = [1, 2, 1, 0, 1, 6, 1, 1]
    res = descend(_Exactly(objective.vmap, target), start, max_evaluations=1000)
    assert np.array_equal(res.row[:ND], target) and res.cost == 0.0
    assert res.moves == ((3, 0, 6, 1, 7, 1),)
    assert np.array_equal(res.row[ND:], start[ND:])
    # the single changes, then every set of two conditions: one step, then one more finding
    # nothing cheaper
    sets = len(list(itertools.combinations_with_replacement(CONDITIONS.ids, 2)))
    assert sets == 28 and res.evaluations <= 1 + 2 * (_neighbours() + sets)
    closed = descend(_Exactly(objective.vmap, target), start, max_evaluations=1000,
                     openings=False)
    assert closed.cost == 1.0 and closed.moves == ()
    # a structure without a closed transition has no openings
    far = _Exactly(objective.vmap, [2, 1, 1, 1, 3, 6, 6, 6])
    assert descend(far, _row(objective, WINNER), max_evaluations=1000).evaluations \
        == 1 + _neighbours()


def test_the_descent_keeps_its_cap_and_the_best_row_it_saw(objective):
    target = [2, 1, 1, 1, 3, 6, 6, 6]
    ham = _Hamming(objective.vmap, target)
    res = descend(ham, _row(objective, WINNER), max_evaluations=_neighbours() + 5)
    assert res.evaluations == _neighbours() + 5 and "cap" in res.message
    assert res.cost == res.costs.min() == res.start_cost - 2  # one full step, one cut short
    assert len(res.moves) == 2


def test_the_descent_takes_no_change_its_requirements_forbid(objective):
    target = [2, 1, 1, 1, 3, 6, 6, 6]
    start = _row(objective, WINNER)

    def violation(x):  # the first state's behaviour must stay Braitenberg
        return float(x[0] != 1)

    res = descend(_Hamming(objective.vmap, target), start, max_evaluations=1000,
                  violation=violation)
    assert res.row[0] == 1 and res.cost == 1.0
    assert np.array_equal(res.row[1:ND], np.asarray(target[1:], float))


def test_on_the_model_the_descent_never_ends_above_its_start(objective):
    start = _row(objective, [1, 2, 1, 0, 6, 6, 1, 1])
    a = descend(objective, start, max_evaluations=80)
    assert a.cost <= a.start_cost and a.cost == a.costs.min()
    assert a.cost == pytest.approx(objective(a.row[None])[0], abs=1e-12)
    assert np.array_equal(a.row[ND:], start[ND:]) and a.evaluations <= 80
    b = descend(objective, start, max_evaluations=80)
    assert np.array_equal(a.rows, b.rows) and np.array_equal(a.costs, b.costs)


def test_bad_input_to_the_descent_is_named(objective):
    row = _row(objective, WINNER)
    with pytest.raises(SynthesisError, match="max_evaluations = -1"):
        descend(objective, row, max_evaluations=-1)
    with pytest.raises(SynthesisError, match=r"shape \(5,\)"):
        descend(objective, row[:5], max_evaluations=5)
