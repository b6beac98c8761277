"""The FSM grammar: Fig. 2, round trips, validation, parts and canonical forms."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.errors import InvalidShape, InvalidVector, PfsmError
from pfsm.grammar import (
    BEHAVIORS,
    CONDITIONS,
    DEFAULT_SHAPE,
    MANUAL_FSM,
    MANUAL_VECTOR,
    FsmShape,
    canonical,
    canonical_discrete,
    complete,
    count_canonical_discrete,
    decode,
    default_continuous,
    encode,
    enumerate_canonical_discrete,
    enumerate_discrete,
    fsm_from_dict,
    join,
    parse_vector,
    split,
    validate,
)

FIG2_TEXT = "[1 2 1 0 4 6 3 3 0.5 0.25 0.5 0.0 0.25 0.35 0.25 0.25]"


def test_fig2_vector_decodes_to_the_manual_fsm():
    fsm = decode(parse_vector(FIG2_TEXT))
    assert fsm == MANUAL_FSM
    # Slot 0: Braitenberg, aggressivity 0.5, distance threshold 0.25; slot 1: light following.
    assert [s.behavior_short for s in fsm.states] == ["BB", "LF"]
    assert fsm.states[0].params == (0.5, 0.25)
    assert fsm.states[1].params == (0.5, 0.0)
    assert fsm.initial_state == 0
    t0, t1 = fsm.transitions
    assert (t0.source, t0.destination) == (0, 1)
    assert (t1.source, t1.destination) == (1, 0)
    # 0 -> 1 when no obstacle in range and black seen; 1 -> 0 when an obstacle is in range.
    assert [(g.id, g.params) for g in t0.conditions] == [(4, (0.25,)), (6, (0.35,))]
    assert [(g.id, g.params) for g in t1.conditions] == [(3, (0.25,)), (3, (0.25,))]
    assert [g.name for g in t0.conditions] == ["no_obstacle", "black_seen"]


def test_paper_sizes():
    assert DEFAULT_SHAPE.n_vars == 16
    assert DEFAULT_SHAPE.n_discrete == 8 and DEFAULT_SHAPE.n_continuous == 8
    assert DEFAULT_SHAPE.sizes == {"B": 2, "D": 2, "C": 4, "A_B": 4, "A_C": 4}


@pytest.mark.parametrize("n_s,n_c,n_bp,n_cp", [(2, 2, 2, 1), (3, 2, 2, 1), (4, 3, 1, 2), (3, 1, 0, 0),
                                               (1, 2, 2, 1), (5, 3, 2, 1)])
def test_n_vars_is_the_sum_of_the_parts(n_s, n_c, n_bp, n_cp):
    shape = FsmShape(n_s, n_c, n_bp, n_cp)
    n_d = n_s * (n_s - 1)
    assert shape.n_vars == n_s + n_d + n_c * n_d + n_bp * n_s + n_cp * n_c * n_d
    assert sum(shape.sizes.values()) == shape.n_vars


def test_registries():
    assert [BEHAVIORS[i].short for i in BEHAVIORS] == ["BB", "LF", "SP"]
    assert BEHAVIORS[1].params == ("aggressivity", "distance threshold")
    assert CONDITIONS.ids == tuple(range(7))
    assert BEHAVIORS.by_short("lf").id == 2
    with pytest.raises(KeyError):
        BEHAVIORS.by_short("XX")


# ------------------------------------------------------------------ random vectors


@st.composite
def shapes(draw):
    return FsmShape(draw(st.integers(1, 4)), draw(st.integers(1, 3)), draw(st.integers(0, 2)),
                    draw(st.integers(0, 2)))


@st.composite
def vectors(draw, shape=None):
    shape = shape or draw(shapes())
    s = shape.sizes
    B = draw(st.lists(st.sampled_from(BEHAVIORS.ids), min_size=s["B"], max_size=s["B"]))
    D = draw(st.lists(st.integers(0, shape.n_states - 1), min_size=s["D"], max_size=s["D"]))
    C = draw(st.lists(st.sampled_from(CONDITIONS.ids), min_size=s["C"], max_size=s["C"]))
    n = s["A_B"] + s["A_C"]
    A = draw(st.lists(st.floats(0, 1), min_size=n, max_size=n))
    return shape, np.array(B + D + C + A, dtype=float)


@given(vectors())
@settings(max_examples=300, deadline=None)
def test_encode_decode_round_trip(sv):
    shape, v = sv
    fsm = decode(v, shape)
    assert np.array_equal(encode(fsm), v)
    assert fsm_from_dict(fsm.to_dict()) == fsm
    d, c = split(v, shape)
    assert np.array_equal(join(d, c, shape), v)


@given(vectors(), st.data())
@settings(max_examples=300, deadline=None)
def test_invalid_vectors_raise_the_library_error(sv, data):
    shape, v = sv
    bad = v.copy()
    kind = data.draw(st.sampled_from(["length", "value"]))
    if kind == "length":
        bad = np.append(bad, 1.0) if data.draw(st.booleans()) or bad.size == 0 else bad[:-1]
    else:
        pos = data.draw(st.integers(0, v.size - 1))
        bad[pos] = data.draw(st.sampled_from([np.nan, np.inf, -1.0, 7.5, 99.0, 1.5, -0.2]))
        if pos >= shape.n_discrete and 0 <= bad[pos] <= 1:
            bad[pos] = 1.5
    with pytest.raises(InvalidVector):
        decode(bad, shape)


@pytest.mark.parametrize("pos,value,part,offset", [
    (0, 4.0, "B", 0), (1, 0.0, "B", 1), (2, 2.0, "D", 0), (3, 1.5, "D", 1), (4, 7.0, "C", 0),
    (7, -1.0, "C", 3), (8, 1.2, "A_B", 0), (12, np.nan, "A_C", 0), (15, np.inf, "A_C", 3),
])
def test_errors_name_position_part_value_and_allowed(pos, value, part, offset):
    v = MANUAL_VECTOR.copy()
    v[pos] = value
    with pytest.raises(InvalidVector) as err:
        decode(v)
    msg = str(err.value)
    assert f"position {pos}" in msg and f"{part}[{offset}]" in msg and "allowed" in msg


def test_wrong_length_names_the_shape():
    with pytest.raises(InvalidVector, match="needs 16"):
        decode(MANUAL_VECTOR[:-1])
    with pytest.raises(InvalidVector, match="discrete-only"):
        decode(MANUAL_VECTOR[:8])


def test_bad_shapes():
    for args in [(0, 2, 2, 1), (2, 0, 2, 1), (2, 2, -1, 1), (2.5, 2, 2, 1)]:
        with pytest.raises(InvalidShape):
            FsmShape(*args)


def test_parse_vector_forms():
    for text in (FIG2_TEXT, FIG2_TEXT[1:-1], "1,2,1,0,4,6,3,3,0.5,0.25,0.5,0.0,0.25,0.35,0.25,0.25",
                 "[1, 2 1 0 4 6 3 3 0.5 0.25 0.5 0 0.25 0.35 0.25 0.25]"):
        assert np.array_equal(parse_vector(text), MANUAL_VECTOR)
    with pytest.raises(InvalidVector, match="position 2"):
        parse_vector("1 2 x")
    with pytest.raises(InvalidVector):
        parse_vector("[]")


def test_complete_gives_defaults_by_behaviour_and_condition():
    # Fig. 2's discrete part: its behaviours' parameters are Fig. 2's; its conditions all get
    # the default threshold 0.25 (Fig. 2 itself uses 0.35 on "black seen", kept in full)
    full = complete(MANUAL_VECTOR[:8])
    assert np.array_equal(full[8:12], MANUAL_VECTOR[8:12]) and np.all(full[12:] == 0.25)
    assert np.array_equal(complete(MANUAL_VECTOR), MANUAL_VECTOR)  # a full vector keeps its own
    # a Braitenberg in slot 1 keeps Braitenberg's distance threshold, not light following's 0
    v = complete("[2 1 1 0 0 0 0 0]")
    assert list(v[8:12]) == [0.5, 0.0, 0.5, 0.25]
    assert np.array_equal(default_continuous(v[:8]), v[8:])
    # wider shapes: registry defaults where they exist, 0.5 beyond them
    shape = FsmShape(3, 2, 3, 2)
    disc = np.array([1, 2, 3] + [0, 1, 2, 0, 1, 2] + [3] * 12, dtype=float)
    v = complete(disc, shape)
    a_b = v[shape.slices["A_B"]].reshape(3, 3)
    assert a_b.tolist() == [[0.5, 0.25, 0.5], [0.5, 0.0, 0.5], [0.5, 0.0, 0.5]]
    assert np.all(v[shape.slices["A_C"]].reshape(12, 2) == [0.25, 0.5])
    with pytest.raises(InvalidVector):
        complete(np.array([1, 2, 9, 0, 0, 0, 0, 0.0]))


# ------------------------------------------------------------------ canonical forms


def test_canonical_ignores_condition_order_within_a_transition():
    v = MANUAL_VECTOR.copy()
    swapped = v.copy()
    swapped[[4, 5]] = v[[5, 4]]
    swapped[[12, 13]] = v[[13, 12]]  # parameters move with their conditions
    assert not np.array_equal(v, swapped)
    assert np.array_equal(canonical(v), canonical(swapped))
    # A different FSM (parameters not moved along) stays different.
    other = v.copy()
    other[[4, 5]] = v[[5, 4]]
    assert not np.array_equal(canonical(v), canonical(other))


def test_canonical_count_matches_direct_enumeration():
    every = enumerate_discrete()
    assert every.shape == (3**2 * 2**2 * 7**4, 8) == (86_436, 8)
    distinct = np.unique(canonical_discrete(every), axis=0)
    assert len(distinct) == count_canonical_discrete() == 28_224
    generated = np.array(list(enumerate_canonical_discrete()))
    assert len(generated) == 28_224
    assert np.array_equal(np.unique(generated, axis=0), distinct)


@pytest.mark.parametrize("shape", [FsmShape(2, 1, 2, 1), FsmShape(1, 3, 2, 1), FsmShape(2, 2, 0, 0)])
def test_canonical_count_other_shapes(shape):
    every = enumerate_discrete(shape)
    assert len(np.unique(canonical_discrete(every, shape), axis=0)) == count_canonical_discrete(shape)


def test_canonical_is_idempotent_and_preserves_the_multiset():
    rng = np.random.default_rng(3)
    shape = FsmShape(3, 3, 2, 1)
    for _ in range(50):
        sl = shape.slices
        v = np.concatenate([
            rng.integers(1, 4, shape.sizes["B"]), rng.integers(0, 3, shape.sizes["D"]),
            rng.integers(0, 7, shape.sizes["C"]), rng.random(shape.n_continuous)]).astype(float)
        c = canonical(v, shape)
        assert np.array_equal(canonical(c, shape), c)
        for t in range(shape.n_transitions):
            seg = slice(sl["C"].start + 3 * t, sl["C"].start + 3 * t + 3)
            assert sorted(v[seg]) == list(c[seg])


def test_fsm_is_immutable_and_hashable():
    with pytest.raises(AttributeError):
        MANUAL_FSM.states = ()  # type: ignore[misc]
    assert hash(MANUAL_FSM) == hash(decode(MANUAL_VECTOR))


def test_transitions_from_follow_vector_order():
    shape = FsmShape(3, 1, 0, 0)
    v = np.array([1, 2, 3, 1, 2, 0, 2, 0, 1, 1, 2, 3, 4, 5, 6], dtype=float)
    fsm = decode(v, shape)
    assert [t.index for t in fsm.transitions_from(1)] == [2, 3]
    assert [(t.source, t.destination) for t in fsm.transitions] == [
        (0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)]
    assert all(isinstance(e, PfsmError) for e in [InvalidVector("x")])


def test_every_small_shape_round_trips_exhaustively():
    shape = FsmShape(2, 1, 0, 0)
    for disc in itertools.islice(enumerate_discrete(shape), 500):
        v = disc.astype(float)
        assert np.array_equal(encode(decode(v, shape)), v)
    assert validate(MANUAL_VECTOR).dtype == float
