"""Perceptual PFSMs of the microscopic model (paper, Sec. III-D.2, Fig. 3, Table IV).

Two probabilistic finite-state machines describe what the robot perceives, one draw each per
microscopic step ``T_muM``:

- the **floor-colour** PFSM over GF, BF, WF (no direct BF <-> WF),
- the **collision** PFSM over NO, OS, OC, WS, WC (OC only from OS, WC only from WS).

Each per-step probability ``P^B_{X-Y}`` depends on the active behaviour ``B``.  This module holds
the formulas of Table IV, each written once and named after the paper's symbol, and turns a set
of probabilities into the per-behaviour transition matrices the product chain and the
Monte-Carlo simulator read.

Where Table IV makes a collision probability depend on the floor (light following heads for the
wall once on white, footnote vi), the collision matrix is given **per floor**: the collision draw
of a step reads the floor the robot is on at the start of that step, ``f_k``.

Choices where Table IV is "/" or ambiguous are documented in :data:`CHOICES` (and in
``docs/microscopic-model.md``); each is an ordinary probability of the parameter set, so a
calibration file can replace it.
"""

from __future__ import annotations

import math

import numpy as np

from pfsm.percepts import BF, COLLISIONS, FLOORS, GF, NO, OC, OS, WC, WF, WS

__all__ = [
    "FLOOR_TRANSITIONS",
    "COLLISION_TRANSITIONS",
    "TRANSITIONS",
    "FLOOR_DEPENDENT",
    "CHOICES",
    "P_geo",
    "P_delay",
    "T_cross",
    "T_reach",
    "P_manual_wall",
    "floor_matrix",
    "collision_matrix",
    "outflows",
    "table_iv",
]

#: Floor-colour transitions of Fig. 3 (Table IV rows 1-4).
FLOOR_TRANSITIONS = ("WF-GF", "GF-WF", "GF-BF", "BF-GF")
#: Collision transitions of Fig. 3 (Table IV rows 5-12).
COLLISION_TRANSITIONS = (
    "NO-OS", "OS-OC", "NO-WS", "WS-WC", "OC-NO", "OS-NO", "WC-NO", "WS-NO",
)
TRANSITIONS = FLOOR_TRANSITIONS + COLLISION_TRANSITIONS

#: Collision transitions whose probability may differ per floor (a parameter ``"X-Y@WF"``).
FLOOR_DEPENDENT = COLLISION_TRANSITIONS

_FLOOR_CODE = {name: i for i, name in enumerate(FLOORS)}
_COLL_CODE = {name: i for i, name in enumerate(COLLISIONS)}

#: The project's rules where Table IV is "/" or ambiguous: (behaviour, transition) -> text.
CHOICES: dict[tuple[str, str], str] = {
    ("BB", "NO-WS"): "eq. 4 with g_WS and the obstacles' detection width and area (walls are "
                     "obstacles to the infrared ring; Table IV gives no floor/obstacle class)",
    ("BB", "OC-NO"): "Table IV '/': Braitenberg never collides, but a collision entered under "
                     "light following is left under Braitenberg as it leaves sensing range: "
                     "P_delay(T_OS-NO^BB)",
    ("BB", "WC-NO"): "Table IV '/': as OC-NO, P_delay(T_OS-NO^BB)",
    ("LF", "GF-BF"): "footnote iv: eq. 4 at v^LF (a straight run to the light crosses black "
                     "patches at the geometric rate); scaling by P_GF-WF / P_geo,WF would make "
                     "82 % of runs cross black before white, which the arena does not show",
    ("LF", "BF-GF"): "footnote iv: leaving a black patch crossed at v^LF takes 2 R_BF / v^LF, "
                     "the crossing rule Table IV uses for Braitenberg",
    ("LF", "OS-OC"): "eq. 4 with g_OC: of the obstacles sensed on a straight run, the share "
                     "g_OC is touched",
    ("LF", "OS-NO"): "eq. 4 with 1 - g_OC: the sensed obstacles that are passed by",
    ("LF", "NO-OS"): "eq. 4 with g_OS off white; 0 on white, where the robot is certain to head "
                     "into the wall (obstacle and wall events are mutually exclusive)",
    ("LF", "WS-NO"): "eq. 4 with g = 1 off white (a wall entered under Braitenberg is left on "
                     "the way to the light); 0 on white (footnote vi: certain to collide)",
    ("LF", "WC-NO"): "footnote vi on white: 0, the robot pushes against the wall under the light; "
                     "off white (a wall collision entered under another behaviour) "
                     "P_delay(T_OC-NO^LF), as for obstacle collisions",
}


def P_geo(v_m_s: float, W_S_m: float, A_S_m2: float, g: float, dt_s: float) -> float:
    """Geometric encounter probability per step, eq. 4: ``P_geo = v^B W_S,j / A_S,j * g_i * T_muM``.

    Parameters
    ----------
    v_m_s : the robot's mean speed under the active behaviour ``v^B``.
    W_S_m : detection width of the smallest object of the class (floor or obstacles).
    A_S_m2 : detection area of the smallest object of the class.
    g : geometric probability ``g_i = A_i / A_A`` of object ``i``.
    dt_s : the microscopic step ``T_muM``.
    """
    return v_m_s * W_S_m / A_S_m2 * g * dt_s


def P_delay(T_s: float, dt_s: float) -> float:
    """Delay probability per step, Sec. III-D.2: ``P_delay = 1 / T_i`` with ``T_i`` in steps.

    ``T_i = T_s / T_muM`` steps; an infinite delay gives 0 (the transition never happens).
    """
    if math.isinf(T_s):
        return 0.0
    return min(1.0, dt_s / T_s)


def T_cross(radius_m: float, v_m_s: float) -> float:
    """Time to cross a disc of ``radius_m`` at ``v_m_s``: ``2 R / v^B`` (Table IV, WF-GF, BF-GF)."""
    return math.inf if v_m_s == 0 else 2.0 * radius_m / v_m_s


def T_reach(E_dist_m: float, v_m_s: float) -> float:
    """Time to reach the white zone under light following: ``E[dist] / v^LF`` (footnote iii)."""
    return math.inf if v_m_s == 0 else E_dist_m / v_m_s


def P_manual_wall(on_white: bool) -> float:
    """Footnote vi: heading to the light, sensing or hitting a wall is impossible before the
    white zone and certain once on it (the light stands beyond the arena's corner)."""
    return 1.0 if on_white else 0.0


def _floor_key(name: str, floor: int) -> str:
    return f"{name}@{FLOORS[floor]}"


def floor_matrix(probabilities: dict[str, float]) -> np.ndarray:
    """The floor-colour PFSM of one behaviour as a row-stochastic ``(3, 3)`` matrix.

    ``probabilities`` maps ``"X-Y"`` of :data:`FLOOR_TRANSITIONS` to per-step probabilities;
    the self-loop takes the rest.  Index order GF, BF, WF (:mod:`pfsm.percepts`).
    """
    M = np.zeros((3, 3))
    for name in FLOOR_TRANSITIONS:
        x, y = name.split("-")
        M[_FLOOR_CODE[x], _FLOOR_CODE[y]] = probabilities.get(name, 0.0)
    M[np.diag_indices(3)] = 1.0 - M.sum(axis=1)
    return M


def collision_matrix(probabilities: dict[str, float]) -> np.ndarray:
    """The collision PFSM of one behaviour, per floor: row-stochastic ``(3, 5, 5)`` array.

    ``out[f, c, c']`` is the probability to go from collision state ``c`` to ``c'`` in one step
    when the robot is on floor ``f`` at the start of the step.  A key ``"X-Y@WF"`` sets the
    probability on one floor and overrides the floor-independent ``"X-Y"``.
    """
    M = np.zeros((3, 5, 5))
    for name in COLLISION_TRANSITIONS:
        x, y = name.split("-")
        for f in range(3):
            p = probabilities.get(_floor_key(name, f), probabilities.get(name, 0.0))
            M[f, _COLL_CODE[x], _COLL_CODE[y]] = p
    idx = np.arange(5)
    M[:, idx, idx] = 1.0 - M.sum(axis=2)
    return M


def outflows(probabilities: dict[str, float]) -> dict[str, float]:
    """Total per-step outflow of every perceptual state (per floor for collision states).

    Keys ``"GF"``, ``"BF"``, ``"WF"`` and ``"OS@WF"`` style; a valid PFSM has all values <= 1.
    """
    F = floor_matrix(probabilities)
    C = collision_matrix(probabilities)
    out = {FLOORS[f]: 1.0 - F[f, f] for f in (GF, BF, WF)}
    for f in range(3):
        for c in (NO, OS, OC, WS, WC):
            out[f"{COLLISIONS[c]}@{FLOORS[f]}"] = 1.0 - C[f, c, c]
    return out


def table_iv(q: dict[str, float], dt_s: float) -> dict[str, dict[str, tuple[float, str, str]]]:
    """Every per-step probability of Table IV, per behaviour, from scenario quantities.

    Parameters
    ----------
    q : mapping with the speeds ``v_BB``, ``v_LF`` (m/s), the delays ``T_OS_NO_BB``,
        ``T_OC_NO_LF``, ``T_WF_GF_BB``, ``T_BF_GF_BB`` (s), ``E_dist_LF`` (m), the black patch
        radius ``R_BF`` (m), and the derived ``W_S_floor``, ``A_S_floor``, ``W_S_obstacles``,
        ``A_S_obstacles``, ``g_BF``, ``g_WF``, ``g_OS``, ``g_OC``, ``g_WS``.
    dt_s : the microscopic step ``T_muM``.

    Returns
    -------
    ``{behaviour: {key: (value, source, rule)}}`` where ``key`` is ``"X-Y"`` or, for a collision
    probability that depends on the floor, ``"X-Y@GF"``/``"@BF"``/``"@WF"``; ``source`` is
    ``"geometry"`` or ``"paper"``; ``rule`` names the Table IV entry (or the project's choice of
    :data:`CHOICES`) that gives the value.
    """

    def geo_floor(v: float, g: float) -> float:
        return P_geo(v, q["W_S_floor"], q["A_S_floor"], g, dt_s)

    def geo_obstacles(v: float, g: float) -> float:
        return P_geo(v, q["W_S_obstacles"], q["A_S_obstacles"], g, dt_s)

    v_bb, v_lf = q["v_BB"], q["v_LF"]
    bb_leave = P_delay(q["T_OS_NO_BB"], dt_s)
    lf_unstick = P_delay(q["T_OC_NO_LF"], dt_s)
    BB = {
        "WF-GF": (P_delay(q["T_WF_GF_BB"], dt_s), "geometry", "P_delay, T = 2 R_WF / v^BB"),
        "GF-WF": (geo_floor(v_bb, q["g_WF"]), "geometry", "P_geo, eq. 4, g_WF"),
        "GF-BF": (geo_floor(v_bb, q["g_BF"]), "geometry", "P_geo, eq. 4, g_BF"),
        "BF-GF": (P_delay(q["T_BF_GF_BB"], dt_s), "geometry", "P_delay, T = 2 R_BF / v^BB"),
        "NO-OS": (geo_obstacles(v_bb, q["g_OS"]), "geometry", "P_geo, eq. 4, g_OS"),
        "OS-OC": (0.0, "paper", "footnote v: Braitenberg avoidance is perfect"),
        "NO-WS": (geo_obstacles(v_bb, q["g_WS"]), "geometry", CHOICES[("BB", "NO-WS")]),
        "WS-WC": (0.0, "paper", "footnote v: Braitenberg avoidance is perfect"),
        "OC-NO": (bb_leave, "paper", CHOICES[("BB", "OC-NO")]),
        "OS-NO": (bb_leave, "paper", "P_delay, T_OS-NO^BB"),
        "WC-NO": (bb_leave, "paper", CHOICES[("BB", "WC-NO")]),
        "WS-NO": (bb_leave, "paper", "P_delay, T_OS-NO^BB"),
    }
    LF: dict[str, tuple[float, str, str]] = {
        "WF-GF": (0.0, "paper", "footnote ii: light following does not leave white floor"),
        "GF-WF": (P_delay(T_reach(q["E_dist_LF"], v_lf), dt_s), "paper",
                  "P_delay, T = E[dist] / v^LF (footnote iii)"),
        "GF-BF": (geo_floor(v_lf, q["g_BF"]), "geometry", CHOICES[("LF", "GF-BF")]),
        "BF-GF": (P_delay(T_cross(q["R_BF"], v_lf), dt_s), "geometry", CHOICES[("LF", "BF-GF")]),
        "OS-OC": (geo_obstacles(v_lf, q["g_OC"]), "geometry", CHOICES[("LF", "OS-OC")]),
        "OS-NO": (geo_obstacles(v_lf, 1.0 - q["g_OC"]), "geometry", CHOICES[("LF", "OS-NO")]),
        "OC-NO": (lf_unstick, "paper", "P_delay, T_OC-NO^LF"),
    }
    for f, name in enumerate(FLOORS):
        white = f == WF
        LF[f"NO-OS@{name}"] = (0.0 if white else geo_obstacles(v_lf, q["g_OS"]),
                               "geometry", CHOICES[("LF", "NO-OS")])
        LF[f"NO-WS@{name}"] = (P_manual_wall(white), "paper", "P_manual, footnote vi")
        LF[f"WS-WC@{name}"] = (P_manual_wall(white), "paper", "P_manual, footnote vi")
        LF[f"WS-NO@{name}"] = (0.0 if white else geo_obstacles(v_lf, 1.0), "geometry",
                               CHOICES[("LF", "WS-NO")])
        LF[f"WC-NO@{name}"] = (0.0 if white else lf_unstick, "paper", CHOICES[("LF", "WC-NO")])
    SP = {name: (0.0, "paper", "footnote i: v = 0, no perceptual change") for name in TRANSITIONS}
    return {"BB": BB, "LF": LF, "SP": SP}
