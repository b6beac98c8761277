"""The one seeding convention: integer seeds, derived child seeds, and the errors."""

import numpy as np
import pytest

from pfsm.errors import InvalidSeed
from pfsm.seeding import SEED_BOUND, child_seed, child_sequence, make_generator, resolve_seed


def test_child_sequence_is_the_spawned_child():
    spawned = np.random.SeedSequence(7).spawn(5)
    for i, s in enumerate(spawned):
        assert np.array_equal(child_sequence(7, i).generate_state(4), s.generate_state(4))


def test_child_seed_is_the_top_63_bits_of_the_first_word():
    state = np.random.SeedSequence(3, spawn_key=(0, 3, 1)).generate_state(1, np.uint64)[0]
    assert child_seed(3, 0, 3, 1) == int(state) >> 1
    assert 0 <= child_seed(3, 0, 3, 1) < SEED_BOUND
    assert child_seed(3, 0, 3, 1) != child_seed(3, 0, 3, 2) != child_seed(4, 0, 3, 2)


def test_resolve_seed_forms():
    assert resolve_seed(12) == 12 and resolve_seed(np.int64(5)) == 5
    g1, g2 = np.random.default_rng(1), np.random.default_rng(1)
    assert resolve_seed(g1) == resolve_seed(g2)  # one draw from equal generators
    assert resolve_seed(g1) != resolve_seed(np.random.default_rng(1))  # the generator advanced
    fresh = {resolve_seed(None) for _ in range(4)}
    assert len(fresh) == 4 and all(0 <= s < SEED_BOUND for s in fresh)
    gen, seed = make_generator(9)
    assert seed == 9 and gen.random() == np.random.default_rng(9).random()


@pytest.mark.parametrize("bad", [-1, 2.5, "3", True, object()])
def test_bad_seeds_name_the_value(bad):
    with pytest.raises(InvalidSeed, match="allowed"):
        resolve_seed(bad)
