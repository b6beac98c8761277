"""The toolkit's one seeding convention.

Every stochastic function takes ``rng``: an integer seed, a :class:`numpy.random.Generator` or
``None``, and records the integer seed it ran with (:func:`resolve_seed`).  Parallel and staged
work derives its seeds from that root by key, never by order of execution
(:func:`child_sequence`, :func:`child_seed`): the same root gives the same results whatever the
number of workers.  ``SeedSequence(root, spawn_key=(i,))`` is ``SeedSequence(root).spawn(n)[i]``.
"""

from __future__ import annotations

import numpy as np

from pfsm.errors import InvalidSeed

__all__ = ["SEED_BOUND", "resolve_seed", "make_generator", "child_sequence", "child_seed"]

#: Seeds drawn by the toolkit lie in ``[0, SEED_BOUND)`` (they fit a signed 64-bit integer).
SEED_BOUND = 2**63


def resolve_seed(rng: np.random.Generator | int | None) -> int:
    """The integer seed a run records.

    Parameters
    ----------
    rng : int, numpy.random.Generator or None
        An integer ``>= 0`` is used as it is; a Generator gives one draw in ``[0, 2**63)`` (so
        it advances, as with any stochastic call); ``None`` draws fresh entropy from the OS.
    """
    if rng is None:
        return child_seed(int(np.random.SeedSequence().entropy))
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, SEED_BOUND))
    if isinstance(rng, (bool, np.bool_)) or not isinstance(rng, (int, np.integer)) or rng < 0:
        raise InvalidSeed(f"seed = {rng!r}; allowed: an integer >= 0, a numpy Generator or None")
    return int(rng)


def make_generator(rng: np.random.Generator | int | None) -> tuple[np.random.Generator, int]:
    """A fresh generator seeded by :func:`resolve_seed`, and that seed."""
    seed = resolve_seed(rng)
    return np.random.default_rng(seed), seed


def child_sequence(root: int, *key: int) -> np.random.SeedSequence:
    """The seed sequence of the work named ``key`` under the root seed ``root``."""
    return np.random.SeedSequence(int(root), spawn_key=tuple(int(k) for k in key))


def child_seed(root: int, *key: int) -> int:
    """An integer seed in ``[0, 2**63)`` for the work named ``key`` under ``root``."""
    state = child_sequence(root, *key).generate_state(1, np.uint64)[0]
    return int(state >> np.uint64(1))
