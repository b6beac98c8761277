"""The recipe of the calibrated parameter file shipped with the package.

:data:`EMBEDDED_RECIPE` is how ``pfsm/data/calibrated.json`` (:data:`pfsm.defaults.EMBEDDED_PARAMS`)
is made: ``pfsm calibrate --from-sim`` at a fixed seed with more episodes and design points
than a user's quick calibration, since every command without ``--params`` answers on it.
:func:`make_embedded` runs a recipe and writes the file with a ``recipe`` block (seed, episodes,
design, bootstrap, the code version and the package versions), so the file says how to make it
again; ``pfsm calibrate embedded`` is its command line.  :data:`SMALL_RECIPE` is the same recipe
at a size a test can afford.
"""

from __future__ import annotations

__all__ = ["Recipe", "EMBEDDED_RECIPE", "SMALL_RECIPE", "RECIPE_KEY", "code_version",
           "make_embedded"]

import subprocess
from collections.abc import Callable
from dataclasses import asdict, dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from pfsm.errors import InvalidLog
from pfsm.versions import package_versions

#: The key of the parameter file's block that records its recipe.
RECIPE_KEY = "recipe"


@dataclass(frozen=True, kw_only=True)
class Recipe:
    """How a calibrated parameter file is made from pymunk (``calibrate_from_sim``'s options)."""

    seed: int
    episodes: int
    design_points: int
    design_episodes: int
    design_method: str = "lhs"
    design_corners: bool = True
    bootstrap: int = 1000

    def __post_init__(self) -> None:
        for name in ("episodes", "design_points", "design_episodes", "bootstrap"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InvalidLog(f"recipe {name} = {v!r}; allowed: an integer >= 1")

    def command(self, output: str) -> str:
        """The ``pfsm calibrate --from-sim`` line that makes the same numbers."""
        return (f"pfsm calibrate --from-sim --seed {self.seed} --episodes {self.episodes} "
                f"--design-points {self.design_points} --design-episodes {self.design_episodes} "
                f"--design {self.design_method} --bootstrap {self.bootstrap}"
                f"{'' if self.design_corners else ' --no-design-corners'} -o {output}")


#: The shipped file's recipe.
EMBEDDED_RECIPE = Recipe(seed=2026, episodes=60, design_points=24, design_episodes=12)
#: The same recipe, small: a slow test makes it and compares it with a kept copy.
SMALL_RECIPE = Recipe(seed=2026, episodes=4, design_points=3, design_episodes=1,
                      design_corners=False, bootstrap=20)


def code_version() -> str:
    """The git commit of the checkout the package runs from, or the package version."""
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "rev-parse", "--short=12", "HEAD"],
                             capture_output=True, text=True, timeout=5, check=False)
        if out.returncode == 0 and out.stdout.strip():
            dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                    "--untracked-files=no"], capture_output=True, text=True,
                                   timeout=5, check=False).stdout.strip()
            return out.stdout.strip() + ("+changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    try:
        return "pfsm " + metadata.version("pfsm")
    except metadata.PackageNotFoundError:
        return "unknown"


def make_embedded(output: str | Path, recipe: Recipe = EMBEDDED_RECIPE, *, workers: int = 1,
                  progress: Callable[[int, int], None] | None = None,
                  design_progress: Callable[[int, int], None] | None = None,
                  design_dir: str | Path | None = None) -> dict[str, Any]:
    """Calibrate the built-in scenario by ``recipe`` and write the file at ``output``, with its
    ``recipe`` block; returns the file's object.  The numbers depend on the recipe only, not on
    ``workers``."""
    from calibrate.fromsim import calibrate_from_sim
    from pfsm.paramfile import read_param_file, write_param_file
    from pfsm.scenario import DEFAULT_SCENARIO

    result = calibrate_from_sim(episodes=recipe.episodes, seed=recipe.seed,
                                scenario=DEFAULT_SCENARIO, workers=max(1, int(workers)),
                                progress=progress, replicates=recipe.bootstrap,
                                design_points=recipe.design_points,
                                design_episodes=recipe.design_episodes,
                                design_method=recipe.design_method,
                                design_corners=recipe.design_corners, design_dir=design_dir,
                                design_progress=design_progress)
    out = Path(output)
    result.to_json(out)
    data = read_param_file(out)
    data[RECIPE_KEY] = {**asdict(recipe), "scenario": "built-in",
                        "command": recipe.command(str(out.name)),
                        "code_version": code_version(),
                        "versions": package_versions(("numpy", "scipy", "pymunk"))}
    write_param_file(out, data)
    return data
