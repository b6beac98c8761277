"""Test objectives for the optimisers of :mod:`synth` (module level, so process pools can
pickle them).

Every objective follows the contract of :mod:`synth.evaluation`: ``fun(X, seeds) -> costs``,
row ``i`` depending on ``X[i]`` and ``seeds[i]`` only.
"""

from __future__ import annotations

import numpy as np

# Shifted sphere: two continuous and two integer coordinates.
SPHERE_CENTRE = np.array([1.3, -0.7, 2.0, -1.0])
SPHERE_BOUNDS = ([-5.0] * 4, [5.0] * 4)
SPHERE_INTEGRALITY = [False, False, True, True]

# Ids with no order: the cost of an id is a permutation, so neighbouring ids are unrelated.
ID_COST = np.array([7.0, 3.0, 9.0, 0.0, 5.0, 8.0, 2.0, 6.0, 1.0, 4.0])
ID_BEST = int(np.argmin(ID_COST))
ID_BOUNDS = ([-1.0, -1.0, 0.0, 0.0], [1.0, 1.0, 9.0, 9.0])
ID_INTEGRALITY = [False, False, True, True]


def _normal(seeds: np.ndarray) -> np.ndarray:
    return np.array([np.random.default_rng(int(s)).standard_normal() for s in seeds])


def sphere_true(x: np.ndarray) -> np.ndarray:
    """Noise-free shifted sphere, shape (k,) for ``x`` of shape (k, 4) or (4,)."""
    return ((np.atleast_2d(x) - SPHERE_CENTRE) ** 2).sum(axis=1)


def sphere_noise_free(x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    return sphere_true(x)


def sphere_sigma_1(x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    return sphere_true(x) + 1.0 * _normal(seeds)


def sphere_sigma_5(x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    return sphere_true(x) + 5.0 * _normal(seeds)


def ids_true(x: np.ndarray) -> np.ndarray:
    x = np.atleast_2d(x)
    ids = x[:, 2:].astype(int)
    return ((x[:, :2] - 0.3) ** 2).sum(axis=1) + ID_COST[ids[:, 0]] + ID_COST[ids[:, 1]]


def ids_noisy(x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    return ids_true(x) + 0.5 * _normal(seeds)


def returns_nan_for_negative_first(x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    out = sphere_true(x)
    out[np.atleast_2d(x)[:, 0] < 0] = np.nan
    return out
