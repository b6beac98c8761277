"""A screen's estimate of each design's pymunk cost, helped by the design's exact model cost.

A4's screen knows more about a design than its pymunk episodes: the exact calibrated model's cost
``m_i``.  The model misses pymunk by an offset ``b`` shared by the designs it ranked best (they
are alike) plus a design's own error of spread ``tau``; the design's pymunk mean over ``n_i``
episodes misses its true cost with variance ``s^2 / n_i``::

    true_i ~ N(m_i + b, tau^2),        mean_i | true_i ~ N(true_i, s^2 / n_i)

so its estimate is the precision-weighted mean of ``m_i + b`` and ``mean_i``.  ``b`` is the
precision-weighted mean of ``mean_i - m_i`` (the model's common error, so it leaves the order
alone), ``s`` the pooled episode deviation, and ``tau`` is estimated from the spread of the
designs' residuals ``mean_i - m_i - b`` beyond what their sampling variance explains
(empirical Bayes), never below :data:`TAU_FLOOR`.  When the model orders the designs as pymunk
does, the residuals are small and the model's order breaks what 100 episodes cannot; when it
does not, ``tau`` grows and the estimate falls back to the pymunk means.

The pymunk means are read over common episodes (:func:`common_episode_means`): sample ``j`` of
every design is the same episode, and a design that OCBA sampled little has been seen only on
the screen's first episodes. Its plain mean compares it with designs seen on many more, and
what an episode costs depends on the episode as much as on the design: over 100 common
episodes, the six designs of a run correlate 0.34-0.83 (mean over pairs; 0.57 over 24 runs).
On one run the model's worst design (0.188 in pymunk over 100 episodes) read 0.100 over the
first 12, on which the three designs seen on 21-32 read 0.04-0.05 less than over their own;
its plain mean made it the pick, and over common episodes it reads 0.154.
"""

from __future__ import annotations

__all__ = ["TAU_FLOOR", "S_FLOOR", "ModelPrior", "common_episode_means", "model_prior_means"]

from dataclasses import dataclass

import numpy as np

from pfsm.errors import SynthesisError

#: The model is never trusted to better than this (cost units): with few episodes per design the
#: estimated spread is often nil, and a nil spread would make the model's order final.
TAU_FLOOR = 0.01
#: Floor of the pooled episode deviation: a few equal episode costs must not stand for certainty.
S_FLOOR = 0.05


@dataclass(frozen=True)
class ModelPrior:
    """The screen's estimate of each design (one result of :func:`model_prior_means`).

    Attributes
    ----------
    means : numpy.ndarray, shape (m,)
        Each design's estimate of its pymunk cost.
    offset : float
        ``b``: pymunk minus model, common to the designs.
    tau : float
        The designs' own model error (standard deviation) after the offset.
    episode_std : float
        ``s``: the pooled deviation of one episode's cost.
    model_weight : numpy.ndarray, shape (m,)
        The weight of ``m_i + b`` in each estimate (0: the pymunk mean alone).
    common_means : numpy.ndarray, shape (m,)
        The pymunk means the estimates lean on, read over common episodes
        (:func:`common_episode_means`).
    """

    means: np.ndarray
    offset: float
    tau: float
    episode_std: float
    model_weight: np.ndarray
    common_means: np.ndarray


def common_episode_means(samples) -> np.ndarray:
    """Each design's mean cost over all the episodes any design ran, its missing ones filled in.

    Sample ``j`` of every design is episode ``j`` (the screen's common random numbers), so design
    ``i`` has run episodes ``0 .. n_i - 1``. The costs are fitted by least squares as a design's
    level plus an episode's (``x_ij = mu_i + e_j``, the episodes' levels summing to zero); ``mu_i``
    is then the design's mean over every episode, and the difference of two designs' is their
    mean difference on the episodes both ran. With equal counts these are the sample means.

    Raises
    ------
    SynthesisError
        A design without samples.
    """
    n = np.array([len(s) for s in samples], dtype=np.int64)
    if n.size == 0 or np.any(n < 1):
        raise SynthesisError(f"common_episode_means needs a sample of every design; got counts "
                             f"{n.tolist()}")
    m, k = n.size, int(n.sum())
    design = np.repeat(np.arange(m), n)
    episode = np.concatenate([np.arange(c) for c in n])
    A = np.zeros((k + 1, m + int(n.max())))
    A[np.arange(k), design] = A[np.arange(k), m + episode] = 1.0
    A[-1, m:] = 1.0  # the episodes' levels sum to zero: mu is a mean over all of them
    y = np.append(np.concatenate([np.asarray(s, dtype=float) for s in samples]), 0.0)
    # every design ran episode 0, so the designs are linked and the fit is unique
    return np.linalg.lstsq(A, y, rcond=None)[0][:m]


def model_prior_means(samples, model_costs) -> ModelPrior:
    """Each design's cost estimated from its pymunk ``samples`` and its exact ``model_costs``.

    Parameters
    ----------
    samples : sequence of sequences of float
        Each design's pymunk episode costs, at least two each; sample ``j`` of every design is
        the same episode.
    model_costs : array_like, shape (m,)
        Each design's exact microscopic cost.

    Raises
    ------
    SynthesisError
        A design with fewer than two samples, a model cost that is not finite, or counts and
        costs of different lengths.
    """
    model = np.asarray(model_costs, dtype=float)
    n = np.array([len(s) for s in samples], dtype=float)
    if model.shape != n.shape or np.any(n < 2) or not np.all(np.isfinite(model)):
        raise SynthesisError(f"model_prior_means needs finite model costs and two samples or more "
                         f"for each of the {len(n)} designs; got counts {n.astype(int).tolist()}, "
                         f"model costs {model.tolist()}")
    mean = common_episode_means(samples)
    dof = n - 1
    var = np.array([np.var(s, ddof=1) for s in samples])
    s2 = max(float(np.sum(dof * var) / np.sum(dof)), S_FLOOR ** 2)
    prec = n / s2
    offset = float(np.sum(prec * (mean - model)) / np.sum(prec))
    resid = mean - model - offset
    m = len(n)
    # E[resid_i^2] = tau^2 + s^2/n_i, less the share of the offset fitted from the same means
    excess = float(np.mean(resid ** 2 - 1.0 / prec)) * m / max(m - 1, 1)
    tau = max(np.sqrt(max(excess, 0.0)), TAU_FLOOR)
    w = (1.0 / tau ** 2) / (1.0 / tau ** 2 + prec)
    return ModelPrior(means=w * (model + offset) + (1.0 - w) * mean, offset=offset, tau=tau,
                      episode_std=float(np.sqrt(s2)), model_weight=w, common_means=mean)
