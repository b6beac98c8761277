"""Collect the benchmark modules ``bench/bench_*.py`` (pytest's default only finds ``test_*.py``)."""

import pytest


def pytest_collect_file(file_path, parent):
    # Paths named on the command line are collected by pytest itself.
    if parent.session.isinitpath(file_path):
        return None
    if file_path.suffix == ".py" and file_path.name.startswith("bench_"):
        return pytest.Module.from_parent(parent, path=file_path)
    return None
