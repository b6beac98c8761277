"""Where candidate evaluations run: here, on local processes, or on a Dask cluster.

:func:`open_executor` returns an :class:`ExecutorHandle` whose ``executor`` has a
``concurrent.futures``-style ``map`` (or is ``None`` for serial evaluation in this process):

- ``scheduler="tcp://HOST:PORT"``: a Dask distributed ``Client`` connected to that scheduler
  (its ``get_executor()``); an unreachable or malformed address fails within
  ``connect_timeout_s`` seconds with :class:`pfsm.errors.SynthesisError`, never a hang;
- ``workers=None``: local processes, one per core (serial when there is one core);
- ``workers=1``: serial; ``workers=N``: ``N`` local processes;
- ``workers`` an object with ``.map``: used as it is (not closed by the handle).

Results do not depend on the choice: each evaluation's cost depends on its vector and seed
only (:mod:`synth.evaluation`).
"""

from __future__ import annotations

__all__ = ["ExecutorHandle", "open_executor", "parse_scheduler_address"]

import os
import re
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

from pfsm.errors import DependencyMissing, SynthesisError

_ADDRESS = re.compile(r"^(tcp|tls|inproc|ucx)://([^:/\s]+|\[[0-9a-fA-F:]+\]):(\d{1,5})$")


def parse_scheduler_address(address: str) -> str:
    """Check a scheduler address ``tcp://HOST:PORT`` and return it.

    Raises
    ------
    SynthesisError
        If it is not of that form or the port is out of range.
    """
    if not isinstance(address, str):
        raise SynthesisError(f"scheduler = {address!r}; allowed: an address tcp://HOST:PORT")
    m = _ADDRESS.match(address.strip())
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise SynthesisError(
            f"scheduler address {address!r} is malformed; allowed: tcp://HOST:PORT "
            "(for example tcp://127.0.0.1:8786)"
        )
    return address.strip()


@dataclass
class ExecutorHandle:
    """An executor and what it is.

    Attributes
    ----------
    executor : object with ``.map`` or None (serial)
    kind : {"serial", "processes", "dask", "given"}
    n_workers : int or None
        Known worker count (None for Dask and given executors).
    description : str
    """

    executor: object | None
    kind: str
    n_workers: int | None
    description: str
    _owned: object | None = None

    def close(self) -> None:
        """Shut down what :func:`open_executor` created (pool or client)."""
        owned, self._owned = self._owned, None
        if owned is None:
            return
        if isinstance(owned, ProcessPoolExecutor):
            owned.shutdown(wait=True, cancel_futures=True)
        else:
            owned.close()

    def __enter__(self) -> ExecutorHandle:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_executor(workers: int | object | None = None, scheduler: str | None = None, *,
                  connect_timeout_s: float = 5.0) -> ExecutorHandle:
    """Open the executor of a synthesis run (see the module docstring).

    Parameters
    ----------
    workers : None, int >= 1, or an object with ``.map``
    scheduler : str, optional
        Dask scheduler address; takes precedence over ``workers``.
    connect_timeout_s : float
        How long to wait for the scheduler.

    Raises
    ------
    SynthesisError
        For an invalid ``workers``, a malformed or unreachable scheduler.
    DependencyMissing
        When a scheduler is given and ``distributed`` is not installed.
    """
    if scheduler is not None:
        address = parse_scheduler_address(scheduler)
        try:
            from distributed import Client
        except ImportError:  # pragma: no cover - distributed is a dependency
            raise DependencyMissing("--scheduler needs the 'distributed' package") from None
        try:
            client = Client(address, timeout=f"{connect_timeout_s}s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise SynthesisError(
                f"cannot reach the Dask scheduler at {address} within {connect_timeout_s:g} s "
                f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'no reply'}); "
                "start one with `dask scheduler` and workers with `dask worker ADDRESS`, or "
                "drop --scheduler to use local processes"
            ) from None
        n = len(client.scheduler_info().get("workers", {}))
        return ExecutorHandle(client.get_executor(), "dask", None,
                              f"Dask scheduler {address} ({n} workers)", client)
    if workers is not None and not isinstance(workers, int) and hasattr(workers, "map"):
        # A concurrent.futures pool knows its size: batches are then cut into that many chunks.
        n = getattr(workers, "_max_workers", None)
        return ExecutorHandle(workers, "given", n if isinstance(n, int) and n > 0 else None,
                              f"given executor {type(workers).__name__}")
    if workers is None:
        workers = os.cpu_count() or 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SynthesisError(
            f"workers = {workers!r}; allowed: an integer >= 1, an executor with .map, or None "
            "(one process per core)"
        )
    if workers == 1:
        return ExecutorHandle(None, "serial", 1, "serial (this process)")
    pool = ProcessPoolExecutor(workers)
    return ExecutorHandle(pool, "processes", workers, f"{workers} local processes", pool)
