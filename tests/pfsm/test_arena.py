"""The arena: JSON round trip, validation, and the floor / collision classification."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pfsm.arena import Arena, Disc, default_arena, load_arena
from pfsm.errors import InvalidArena
from pfsm.percepts import BF, GF, NO, OC, OS, WC, WF, WS
from pfsm.scenario import DEFAULT_SCENARIO


def test_json_round_trip(tmp_path):
    a = default_arena(obstacles=[Disc(1.0, 1.0, 0.106), Disc(0.3, 0.3, 0.106)], scenario=DEFAULT_SCENARIO)
    p = tmp_path / "arena.json"
    a.to_json(p)
    assert load_arena(p) == a
    data = json.loads(p.read_text())
    assert set(data) == {"width", "height", "obstacles", "black_patches", "white_zone", "light"}
    assert data["white_zone"] == {"x": 2.0, "y": 2.0, "r": 0.4}


def test_floor_classification():
    a = default_arena(scenario=DEFAULT_SCENARIO)
    assert a.floor_at(0.55, 1.40) == BF
    assert a.floor_at(1.95, 1.95) == WF
    assert a.floor_at(1.0, 1.0) == GF
    xs = np.array([0.55, 0.55 + 0.299, 0.55 + 0.301, 2.0 - 0.39])
    assert list(a.floor_at(xs, np.array([1.40, 1.40, 1.40, 2.0]))) == [BF, BF, GF, WF]


def test_collision_classification():
    a = default_arena(obstacles=[Disc(1.0, 1.0, 0.106)], scenario=DEFAULT_SCENARIO)
    r, rs = 0.07, 0.09
    # Gaps rim-to-surface: 0 (touch), 0.05 (sensing), 0.2 (free); and the same against a wall.
    x = np.array([1.0 + 0.106 + r, 1.0 + 0.106 + r + 0.05, 1.0 + 0.106 + r + 0.2, r, r + 0.05])
    y = np.array([1.0, 1.0, 1.0, 0.5, 0.5])
    assert list(a.collision_at(x, y, robot_radius_m=r, sensor_range_m=rs)) == [OC, OS, NO, WC, WS]
    prox = a.clearance(x, y, robot_radius_m=r, sensor_range_m=rs)
    assert prox == pytest.approx([1.0, 1 - 0.05 / 0.09, 0.0, 1.0, 1 - 0.05 / 0.09])


@pytest.mark.parametrize("data,match", [
    ({"width": 2, "height": 2, "obstacles": [{"x": 1, "y": 1, "r": 0.106},
                                             {"x": 1.1, "y": 1, "r": 0.106}],
      "black_patches": [], "white_zone": {"x": 2, "y": 2, "r": 0.4}, "light": {"x": 2.2, "y": 2.2}},
     "overlap"),
    ({"width": 2, "height": 2, "obstacles": [{"x": 0.05, "y": 1, "r": 0.106}], "black_patches": [],
      "white_zone": {"x": 2, "y": 2, "r": 0.4}, "light": {"x": 2.2, "y": 2.2}}, "not inside"),
    ({"width": 2, "height": 2, "obstacles": [{"x": 1, "y": 1}], "black_patches": [],
      "white_zone": {"x": 2, "y": 2, "r": 0.4}, "light": {"x": 2.2, "y": 2.2}}, "obstacle 0"),
    ({"width": 2, "obstacles": []}, "missing key"),
])
def test_bad_arenas(tmp_path, data, match):
    p = tmp_path / "a.json"
    p.write_text(json.dumps(data))
    with pytest.raises(InvalidArena, match=match) as err:
        load_arena(p)
    assert "a.json" in str(err.value)


def test_unparsable_arena(tmp_path):
    p = tmp_path / "a.json"
    p.write_text("{not json")
    with pytest.raises(InvalidArena, match="does not parse"):
        load_arena(p)
    with pytest.raises(InvalidArena, match="does not exist"):
        load_arena(tmp_path / "none.json")
    assert isinstance(Arena.from_dict(default_arena(scenario=DEFAULT_SCENARIO).to_dict()), Arena)
