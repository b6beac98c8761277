"""The embedded calibration: its recipe, and that the recipe makes what is kept."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from calibrate.embedded import EMBEDDED_RECIPE, RECIPE_KEY, SMALL_RECIPE, Recipe, make_embedded
from pfsm.defaults import EMBEDDED_PARAMS
from pfsm.errors import InvalidLog

KEPT_SMALL = Path(__file__).with_name("data") / "embedded-small.json"
# what changes from one making to the next: times, and where and with what code it ran
_VOLATILE = {"wall_seconds", "simulation_seconds", "code_version", "versions", "message",
             "command"}


def _stable(obj):
    """``obj`` without its volatile keys, at any depth."""
    if isinstance(obj, dict):
        return {k: _stable(v) for k, v in obj.items() if k not in _VOLATILE}
    if isinstance(obj, list):
        return [_stable(v) for v in obj]
    return obj


def _recipe_of(data: dict) -> Recipe:
    block = data[RECIPE_KEY]
    return Recipe(**{k: block[k] for k in ("seed", "episodes", "design_points",
                                           "design_episodes", "design_method",
                                           "design_corners", "bootstrap")})


def test_the_shipped_file_records_the_documented_recipe():
    data = json.loads(EMBEDDED_PARAMS.read_text())
    assert _recipe_of(data) == EMBEDDED_RECIPE
    block = data[RECIPE_KEY]
    assert block["scenario"] == "built-in"
    assert block["code_version"] and block["versions"]["pymunk"]
    # the recipe's command line names the same numbers
    for flag, value in (("--seed", EMBEDDED_RECIPE.seed), ("--episodes", EMBEDDED_RECIPE.episodes),
                        ("--design-points", EMBEDDED_RECIPE.design_points),
                        ("--design-episodes", EMBEDDED_RECIPE.design_episodes)):
        assert f"{flag} {value} " in block["command"]
    assert data["rate_model"] and data["surfaces"]


def test_the_kept_small_file_is_the_small_recipe():
    assert _recipe_of(json.loads(KEPT_SMALL.read_text())) == SMALL_RECIPE


def test_a_recipe_refuses_sizes_below_one():
    with pytest.raises(InvalidLog, match="episodes = 0"):
        Recipe(seed=1, episodes=0, design_points=3, design_episodes=1)


@pytest.mark.slow
def test_the_small_recipe_makes_the_kept_file_again(tmp_path):
    made = make_embedded(tmp_path / "small.json", SMALL_RECIPE, workers=2)
    kept = json.loads(KEPT_SMALL.read_text())
    assert _stable(made) == _stable(kept)
