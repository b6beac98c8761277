"""A4's ``calibrate`` stage: the response surfaces a run needs, when its parameters lack them.

With a calibrated rate model (``--params P.json`` from ``pfsm calibrate``) the surfaces are
fitted around it (:func:`calibrate.fromsim.surfaces_of`); without one the whole calibration runs
first (:func:`calibrate.fromsim.calibrate_from_sim`, :data:`ANCHOR_EPISODES` episodes per
controller).  Every episode runs on the run's executor (local processes or Dask) and is seeded
by the stage, so the result is the same wherever it ran; each design point is kept in the run
directory, so a killed run resumes without simulating it again.
"""

from __future__ import annotations

__all__ = ["ANCHOR_EPISODES", "calibrate_for_run"]

from typing import Any

from pfsm.paramfile import SURFACES, read_param_file

#: Episodes per controller of the anchor calibration when a run has no calibrated rate model.
ANCHOR_EPISODES = 60


def _episodes_of(design: dict | None) -> int:
    from calibrate.simlog import episodes_per_controller

    if not design:
        return 0
    per = sum(episodes_per_controller(int(design["episodes"])).values())
    return per * int(design["points"])


def calibrate_for_run(params: Any, params_file: str | None, *, scenario: Any, points: int,
                      episodes: int, seed: int, executor: Any = None, workers: int = 1,
                      folder: Any = None, bar: Any = None) -> tuple[dict, int]:
    """The parameter file (as a dict, with ``surfaces``) of an A4 run, and the pymunk episodes
    it took.

    Parameters
    ----------
    params : MicroParams
        The run's parameters; with a rate model (``params.rates``) it is the anchor, and
        ``params_file`` holds it.
    points, episodes : int
        The design: points, episodes per controller and point.
    seed : int
        The stage's seed.
    executor, workers :
        Where episodes run.
    folder : path, optional
        Keeps the design points (resumable).
    bar : StageProgress, optional
    """
    from calibrate.fromsim import calibrate_from_sim, surfaces_of
    from calibrate.simlog import episodes_per_controller

    done = [0]

    def tick(k: int, n: int) -> None:
        if bar is not None:
            bar.update(done[0] + k, 0, float("nan"))

    if params.rates is not None and params_file is not None:
        data = read_param_file(params_file)
        surf = surfaces_of(data.get("rate_model"), scenario=scenario, points=points,
                           episodes=episodes, seed=seed, workers=workers, executor=executor,
                           folder=folder, progress=tick)
        data[SURFACES] = surf.to_dict()
        # the design's points include the box's corners (calibrate.design.corner_points)
        return data, _episodes_of({"points": len(surf.design["points"]), "episodes": episodes})
    anchor = max(ANCHOR_EPISODES, episodes)
    res = calibrate_from_sim(episodes=anchor, seed=seed, scenario=scenario, workers=workers,
                             executor=executor, replicates=100, design_points=points,
                             allow_fallback=True,
                             design_episodes=episodes, design_dir=folder,
                             progress=lambda k, n: done.__setitem__(0, k) or tick(0, n),
                             design_progress=tick)
    n_anchor = sum(episodes_per_controller(anchor).values())
    n_points = len(res.surfaces.design["points"]) if res.surfaces is not None else 0
    return res.to_dict(), n_anchor + _episodes_of({"points": n_points, "episodes": episodes})
