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
"""

from __future__ import annotations

__all__ = ["TAU_FLOOR", "S_FLOOR", "ModelPrior", "model_prior_means"]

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
    """

    means: np.ndarray
    offset: float
    tau: float
    episode_std: float
    model_weight: np.ndarray


def model_prior_means(samples, model_costs) -> ModelPrior:
    """Each design's cost estimated from its pymunk ``samples`` and its exact ``model_costs``.

    Parameters
    ----------
    samples : sequence of sequences of float
        Each design's pymunk episode costs, at least two each.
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
    mean = np.array([np.mean(s) for s in samples])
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
                      episode_std=float(np.sqrt(s2)), model_weight=w)
