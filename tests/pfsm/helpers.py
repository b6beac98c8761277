"""Random FSMs for the microscopic-model tests."""

import numpy as np

from pfsm.grammar import BEHAVIORS, CONDITIONS, DEFAULT_SHAPE, FsmShape, decode


def random_vector(rng: np.random.Generator, shape: FsmShape) -> np.ndarray:
    s = shape.sizes
    B = rng.choice(BEHAVIORS.ids, size=s["B"])
    D = rng.integers(0, shape.n_states, size=s["D"])
    C = rng.choice(CONDITIONS.ids, size=s["C"])
    A = rng.random(s["A_B"] + s["A_C"])
    return np.concatenate([B, D, C, A]).astype(float)


def random_fsm(rng: np.random.Generator, shape: FsmShape = DEFAULT_SHAPE):
    return decode(random_vector(rng, shape), shape)
