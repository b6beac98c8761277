"""Output files: whole or not at all, and one clear error when the place is wrong."""

import json
import os

import numpy as np
import pytest

from pfsm.errors import InvalidOutput, InvalidParams
from pfsm.files import atomic_write_text, output_path
from pfsm.paramfile import REQUIRED_KEYS, read_param_file, write_param_file


def test_atomic_write_replaces_whole_files(tmp_path):
    p = atomic_write_text(tmp_path / "a.txt", "one")
    atomic_write_text(p, "two")
    assert p.read_text() == "two" and sorted(os.listdir(tmp_path)) == ["a.txt"]


@pytest.mark.parametrize("where", ["dir", "under a file"])
def test_bad_places_name_the_path(tmp_path, where):
    (tmp_path / "f").write_text("a file")
    target = tmp_path if where == "dir" else tmp_path / "f" / "a.json"
    with pytest.raises(InvalidOutput, match="is a directory|cannot be made"):
        output_path(target, what="parameter file")
    with pytest.raises(InvalidOutput, match=str(target.name)):
        atomic_write_text(target, "x")


def test_missing_folders_are_made(tmp_path):
    p = atomic_write_text(tmp_path / "a" / "b" / "c.txt", "x")
    assert p.read_text() == "x"


def test_parameter_file_round_trip_and_refusals(tmp_path):
    data = {k: {} for k in REQUIRED_KEYS} | {"dt_s": 0.1}
    p = write_param_file(tmp_path / "P.json", data)
    assert read_param_file(p) == data
    with pytest.raises(InvalidParams, match="missing speeds"):
        write_param_file(tmp_path / "Q.json", {"dt_s": 0.1})
    (tmp_path / "list.json").write_text(json.dumps([1, 2]))
    with pytest.raises(InvalidParams, match="one JSON object"):
        read_param_file(tmp_path / "list.json")


@pytest.mark.parametrize("argv", [
    ["encode", "{f}.json"],
    ["cost", "--manual", "--scenario", "{f}.json"],
    ["cost", "--manual", "--scenario", "{f}.toml"],
    ["cost", "--manual", "--params", "{f}.json"],
])
def test_a_binary_file_is_one_line_and_exit_2(tmp_path, capsys, argv):
    from pfsm.cli.main import main

    base = tmp_path / "b"
    blob = bytes(np.random.default_rng(3).integers(0, 256, 2048, dtype=np.uint8))
    for suffix in (".json", ".toml"):
        base.with_suffix(suffix).write_bytes(b"\xff" + blob)
    code = main([a.format(f=base) for a in argv])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "not UTF-8 text" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("argv", [
    ["export", "--manual", "-o", "{bad}/x.drn"],
    ["render", "--manual", "-o", "{bad}/x.svg"],
    ["verify", "--manual", "--sweep", "a_LF=0.1:0.3:2", "-o", "{bad}/x.png"],
    ["decode", "--manual"],
])
def test_an_output_under_a_file_is_one_line_and_exit_2(tmp_path, capsys, argv):
    from pfsm.cli.main import main

    bad = tmp_path / "afile"
    bad.write_text("not a folder")
    code = main([a.format(bad=bad) for a in argv])
    err = capsys.readouterr().err
    if "-o" not in argv:
        assert code == 0  # nothing to write: the control case
        return
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert bad.read_text() == "not a folder"
