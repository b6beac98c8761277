"""Checkpoints: exact resume, atomic writes, corrupted and mismatched files."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from pfsm.errors import InvalidCheckpoint
from synth.checkpoint import config_fingerprint, read_checkpoint, write_checkpoint
from synth.pso_ocba import PsoOcba, PsoOcbaSettings, minimize_pso_ocba
from tests.synth import problems

SPHERE = dict(bounds=problems.SPHERE_BOUNDS, integrality=problems.SPHERE_INTEGRALITY)
SETTINGS = PsoOcbaSettings(max_evaluations=640)


def _same(a, b):
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.samples, b.samples)
    assert (a.fun, a.nfev, a.nit, a.message, a.seed, a.success) == (
        b.fun, b.nfev, b.nit, b.message, b.seed, b.success
    )
    assert [(h.iteration, h.evaluations, h.best_fun, h.best_x.tolist()) for h in a.history] == [
        (h.iteration, h.evaluations, h.best_fun, h.best_x.tolist()) for h in b.history
    ]


@pytest.fixture(scope="module")
def uninterrupted():
    return minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21)


@pytest.mark.parametrize("k", [1, 4, 9])
def test_resume_from_state_dict_equals_uninterrupted(uninterrupted, k):
    opt = PsoOcba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21)
    for _ in range(k):
        assert opt.step()
    # Through JSON text, as a checkpoint would store it.
    state = json.loads(json.dumps(opt.state_dict()))
    del opt
    resumed = PsoOcba.from_state(state, problems.sphere_sigma_1).run()
    _same(resumed, uninterrupted)


@pytest.mark.parametrize("mode", ["fixed", "none"])
def test_resume_other_modes(mode):
    s = PsoOcbaSettings(max_evaluations=300, resampling=mode)
    full = minimize_pso_ocba(problems.ids_noisy, problems.ID_BOUNDS,
                             integrality=problems.ID_INTEGRALITY, categorical=[0, 0, 1, 1],
                             settings=s, rng=4)
    opt = PsoOcba(problems.ids_noisy, problems.ID_BOUNDS, integrality=problems.ID_INTEGRALITY,
                  categorical=[0, 0, 1, 1], settings=s, rng=4)
    for _ in range(6):
        opt.step()
    resumed = PsoOcba.from_state(json.loads(json.dumps(opt.state_dict())),
                                 problems.ids_noisy).run()
    _same(resumed, full)


def test_resume_from_file_after_a_stop(tmp_path, uninterrupted):
    path = tmp_path / "run.json"
    # A first session stopped by its callback after iteration 5 (as a killed job would be,
    # with the checkpoint of its last completed iteration on disk).
    first = minimize_pso_ocba(
        problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21, checkpoint=path,
        callback=lambda r: r.nit == 5,
    )
    assert first.nit == 5
    _, state = read_checkpoint(path)
    assert state["iteration"] == 5
    # The stop by callback is recorded; clear it to continue, as a resumed job would.
    state.update(finished=False, success=False)
    config = json.loads(path.read_text())["config"]
    write_checkpoint(path, config, state)
    resumed = minimize_pso_ocba(
        problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, checkpoint=path, resume=True
    )
    _same(resumed, uninterrupted)
    assert read_checkpoint(path)[1]["finished"] is True


def test_periodic_checkpoints_are_written(tmp_path):
    path = tmp_path / "run.json"
    seen = []

    def cb(r):
        if path.exists():
            seen.append(read_checkpoint(path)[1]["iteration"])

    minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=1,
                      checkpoint=path, checkpoint_every=3, callback=cb)
    # The callback runs before the iteration's checkpoint: it sees 3, 6, ... one step late.
    assert seen[:6] == [3, 3, 3, 6, 6, 6]
    assert [p.name for p in tmp_path.iterdir()] == ["run.json"]  # no temporary left over


def test_resume_without_checkpoint_starts_fresh(tmp_path, uninterrupted):
    res = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21,
                            checkpoint=tmp_path / "new.json", resume=True)
    _same(res, uninterrupted)


# ---------------------------------------------------------------------------- bad files


@pytest.fixture
def saved(tmp_path):
    path = tmp_path / "run.json"
    opt = PsoOcba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21,
                  problem_id="sphere-1")
    opt.step()
    opt.save(path)
    return path


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(rng=22), "seed"),
        (dict(settings=PsoOcbaSettings(max_evaluations=800)), "max_evaluations"),
        (dict(problem_id="sphere-2"), "problem_id"),
        (dict(integrality=[True, True, True, True]), "space.values"),
    ],
)
def test_mismatched_checkpoint_raises(saved, change, match):
    kwargs = dict(SPHERE, settings=SETTINGS, rng=21, problem_id="sphere-1",
                  checkpoint=saved, resume=True)
    kwargs.update(change)
    with pytest.raises(InvalidCheckpoint, match=f"belongs to another run.*{match}"):
        minimize_pso_ocba(problems.sphere_sigma_1, **kwargs)


def test_matching_checkpoint_resumes(saved):
    res = minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21,
                            problem_id="sphere-1", checkpoint=saved, resume=True)
    assert res.history[0].iteration == 1 and res.nit > 1


def _tamper_number(text: str) -> str:
    doc = json.loads(text)
    doc["state"]["nfev"] += 1
    return json.dumps(doc)


@pytest.mark.parametrize(
    "damage, match",
    [
        (lambda t: t[: len(t) // 2], "not valid JSON"),
        (lambda t: "", "not valid JSON"),
        (_tamper_number, "checksum"),
        (lambda t: json.dumps({"format": "something else"}), "not a synthesis checkpoint"),
        (lambda t: t.replace('"version":1', '"version":99'), "version 99"),
        (lambda t: json.dumps({k: v for k, v in json.loads(t).items() if k != "state"}),
         "missing state"),
        (lambda t: "[1, 2]", "not a synthesis checkpoint"),
    ],
)
def test_corrupted_checkpoint_raises(saved, damage, match):
    saved.write_text(damage(saved.read_text()))
    with pytest.raises(InvalidCheckpoint, match=match):
        read_checkpoint(saved)
    with pytest.raises(InvalidCheckpoint):
        minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21,
                          problem_id="sphere-1", checkpoint=saved, resume=True)


def test_consistent_but_malformed_state_raises(saved):
    config, state = read_checkpoint(saved)
    state["positions"] = state["positions"][:-1]
    write_checkpoint(saved, config, state)
    with pytest.raises(InvalidCheckpoint, match="does not fit"):
        minimize_pso_ocba(problems.sphere_sigma_1, **SPHERE, settings=SETTINGS, rng=21,
                          problem_id="sphere-1", checkpoint=saved, resume=True)
    del state["rng"]
    with pytest.raises(InvalidCheckpoint, match="incomplete"):
        PsoOcba.from_state({"config": config, "state": state}, problems.sphere_sigma_1)


def test_missing_checkpoint_raises(tmp_path):
    with pytest.raises(InvalidCheckpoint, match="does not exist"):
        read_checkpoint(tmp_path / "nope.json")


# ---------------------------------------------------------------------------- the writer


def test_write_is_atomic_and_round_trips(tmp_path):
    path = tmp_path / "c.json"
    config = {"a": 1, "x": [0.1, 1 / 3]}
    state = {"v": [1e-300, -0.0, 2.5e17, 1 / 7], "big": 2**100}
    write_checkpoint(path, config, state)
    got_config, got_state = read_checkpoint(path, expected_config=config)
    assert got_config == config and got_state == state
    assert json.loads(path.read_text())["fingerprint"] == config_fingerprint(config)
    # A failed write (NaN is not JSON) leaves the previous checkpoint untouched.
    with pytest.raises(ValueError):
        write_checkpoint(path, config, {"v": [float("nan")]})
    assert read_checkpoint(path)[1] == state
    assert sorted(os.listdir(tmp_path)) == ["c.json"]


def test_fingerprint_ignores_key_order():
    assert config_fingerprint({"a": 1, "b": [2]}) == config_fingerprint({"b": [2], "a": 1})
    assert config_fingerprint({"a": 1}) != config_fingerprint({"a": 2})
