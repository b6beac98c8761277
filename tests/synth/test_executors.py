"""Executors: serial, local processes and a Dask cluster on loopback give the same run; an
unreachable or malformed scheduler fails fast with a clear error."""

from __future__ import annotations

import time

import pytest

from pfsm.errors import SynthesisError
from synth.approaches import run_approach
from synth.executors import open_executor, parse_scheduler_address
from tests.synth.tiny import tiny


def _same(a, b):
    assert a.vector.tolist() == b.vector.tolist()
    assert a.cost == b.cost and a.evaluations == b.evaluations
    assert [h["best_cost"] for h in a.history] == [h["best_cost"] for h in b.history]


def test_serial_processes_and_dask_agree():
    distributed = pytest.importorskip("distributed")
    serial = run_approach("A1", seed=21, **tiny("A1"))
    procs = run_approach("A1", seed=21, **tiny("A1", workers=2))
    _same(serial, procs)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        dask = run_approach("A1", seed=21, **tiny("A1", workers=None,
                                                  scheduler=cluster.scheduler_address))
    _same(serial, dask)


def test_open_executor_kinds():
    with open_executor(1) as h:
        assert h.kind == "serial" and h.executor is None
    with open_executor(2) as h:
        assert h.kind == "processes" and h.n_workers == 2
        assert list(h.executor.map(abs, [-1, 2])) == [1, 2]
    with open_executor(None) as h:
        assert h.kind in ("serial", "processes")
    with pytest.raises(SynthesisError, match="workers = 0"):
        open_executor(0)


def test_unreachable_scheduler_fails_within_seconds():
    t0 = time.perf_counter()
    with pytest.raises(SynthesisError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        open_executor(scheduler="tcp://127.0.0.1:9", connect_timeout_s=2.0)
    assert time.perf_counter() - t0 < 10


@pytest.mark.parametrize("bad", ["foo", "127.0.0.1:8786", "tcp://host", "tcp://h:0",
                                 "tcp://h:70000"])
def test_malformed_scheduler_addresses(bad):
    with pytest.raises(SynthesisError, match="malformed"):
        parse_scheduler_address(bad)
    with pytest.raises(SynthesisError, match="malformed"):
        run_approach("A1", scheduler=bad, **tiny("A1"))


def test_a_given_pool_is_used_and_left_open():
    from concurrent.futures import ProcessPoolExecutor

    serial = run_approach("A1", seed=22, **tiny("A1"))
    with ProcessPoolExecutor(2) as pool:
        h = open_executor(pool)
        assert h.kind == "given" and h.n_workers == 2
        h.close()
        assert list(pool.map(abs, [-3])) == [3]  # still open: the caller owns it
        given = run_approach("A1", seed=22, **tiny("A1", workers=pool))
    _same(serial, given)
