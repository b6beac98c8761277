"""A local correction of the response surfaces' rates, from the design points' own counts.

A rate surface (:mod:`pfsm.surfaces`) is a low-order polynomial over the whole design box.
Several moves that matter to the cost vary faster than that across the box: Braitenberg's
stays near walls at high aggressivity and a short reaction distance change by a factor of ten
between neighbouring design points, with hundreds of events each, and the held-out selection
then keeps them flat.  At the design points themselves the model read through the surfaces
missed Braitenberg's pymunk cost by 0.037 on average; the points' raw rates gave 0.022.

The correction keeps the surfaces and multiplies each rate of a corrected behaviour by a
kernel-smoothed ratio of what the design points showed to what the surfaces predict there::

    c(x) = (sum_j w_j(x) n_j + k) / (sum_j w_j(x) E_j + k),    w_j(x) = exp(-|z - z_j|^2 / 2 h^2)

per behaviour, context and move between joint states: ``n_j`` the moves counted at point ``j``,
``E_j`` the moves the surfaces' model expects there (its rate times the point's exposure),
``z`` the standardised inputs (the surfaces' own, :meth:`ResponseSurfaces._z`), ``h`` the
bandwidth and ``k`` pseudo-events that pull a ratio seen on few moves to 1.  The rate at ``x``
is the surfaces' times ``c(x) / c(x_0)``, so the defaults keep exactly the file's model.  Far
from every point the ratio is ``1 / c(x_0)``; close to one it follows that point's counts.

This module holds the data and the arithmetic; :mod:`pfsm.surfaces` supplies the expected
counts and applies the factor.
"""

from __future__ import annotations

__all__ = ["CORRECTION_KIND", "N_JOINT_STATES", "LocalCorrection", "kernel_ratio"]

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pfsm.errors import InvalidParams

#: The ``kind`` of the ``surfaces.correction`` block.
CORRECTION_KIND = "kernel-ratio"
#: Joint floor-and-collision states (``f * 5 + c``) the design counts moves between.
N_JOINT_STATES = 15


def kernel_ratio(z: np.ndarray, Z: np.ndarray, moves: np.ndarray, expected: np.ndarray,
                 bandwidth: float, pseudo: float) -> tuple[np.ndarray, np.ndarray]:
    """``c(z)`` and ``dc/dz`` of the module docstring.

    Parameters
    ----------
    z : ndarray, shape (k,)
        Standardised inputs where the ratio is read.
    Z : ndarray, shape (n, k)
        The design points' standardised inputs.
    moves, expected : ndarray, shape (n, ...)
        Counted and expected moves per point.
    bandwidth, pseudo : float
        ``h`` and ``k``.

    Returns
    -------
    (ndarray (...), ndarray (k, ...))
    """
    d = z[None, :] - Z  # (n, k)
    w = np.exp(-0.5 * np.sum(d * d, axis=1) / bandwidth ** 2)
    dw = -w[:, None] * d / bandwidth ** 2  # (n, k)
    num = np.tensordot(w, moves, axes=1) + pseudo
    den = np.tensordot(w, expected, axes=1) + pseudo
    dnum = np.tensordot(dw.T, moves, axes=1)
    dden = np.tensordot(dw.T, expected, axes=1)
    c = num / den
    return c, (dnum * den - num * dden) / (den * den)


@dataclass(frozen=True, eq=False)
class LocalCorrection:
    """The counts behind the correction, per corrected behaviour.

    Attributes
    ----------
    points : ndarray, shape (n, len(INPUTS))
        The design points' inputs, in the surfaces' input order.
    moves : dict
        ``{behavior: ndarray (n, E, 15, 15)}`` moves counted at each point, per context and
        move between joint states (``f * 5 + c``).
    exposure : dict
        ``{behavior: ndarray (n, E, 15)}`` seconds at risk.
    bandwidth : float
        ``h``, in standardised units (the design box spans [-1, 1] in each input).
    pseudo_events : float
        ``k``.
    """

    points: np.ndarray = field(repr=False)
    moves: Mapping[str, np.ndarray] = field(repr=False)
    exposure: Mapping[str, np.ndarray] = field(repr=False)
    bandwidth: float
    pseudo_events: float

    def __post_init__(self) -> None:
        n = self.points.shape[0]
        if not (self.bandwidth > 0 and self.pseudo_events > 0):
            raise InvalidParams(f"correction bandwidth {self.bandwidth!r} and pseudo_events "
                                f"{self.pseudo_events!r}; allowed: numbers > 0")
        for b, m in self.moves.items():
            e = self.exposure.get(b)
            if e is None or m.ndim != 4 or m.shape[0] != n or m.shape[2:] != (N_JOINT_STATES,) * 2 \
                    or e.shape != m.shape[:3]:
                raise InvalidParams(f"correction of {b}: moves {m.shape} and exposure "
                                    f"{None if e is None else e.shape} do not match {n} points "
                                    f"x contexts x {N_JOINT_STATES} joint states")
            if (m < 0).any() or (e < 0).any():
                raise InvalidParams(f"correction of {b}: negative moves or exposure")

    @property
    def behaviors(self) -> tuple[str, ...]:
        return tuple(self.moves)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": CORRECTION_KIND, "bandwidth": self.bandwidth,
                "pseudo_events": self.pseudo_events, "points": self.points.tolist(),
                "behaviors": {b: {"moves": self.moves[b].astype(int).tolist(),
                                  "exposure_s": self.exposure[b].tolist()}
                              for b in self.behaviors}}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], n_inputs: int) -> LocalCorrection:
        if d.get("kind") != CORRECTION_KIND:
            raise InvalidParams(f"correction.kind must be {CORRECTION_KIND!r}")
        points = np.asarray(d["points"], dtype=float)
        if points.ndim != 2 or points.shape[1] != n_inputs:
            raise InvalidParams(f"correction.points has shape {points.shape}; allowed: one row "
                                f"of {n_inputs} inputs per design point")
        beh = d["behaviors"]
        return cls(points, {b: np.asarray(v["moves"], dtype=float) for b, v in beh.items()},
                   {b: np.asarray(v["exposure_s"], dtype=float) for b, v in beh.items()},
                   float(d["bandwidth"]), float(d["pseudo_events"]))

