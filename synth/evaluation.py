"""Seeded, executor-independent evaluation of batches of candidate vectors.

An optimiser of :mod:`synth` never calls an objective directly: it calls a
:class:`BatchEvaluator`, which hands the objective a batch of vectors and one seed per
evaluation. The seed of evaluation number ``k`` of a run (counting from 0 over the whole run)
is derived with :class:`numpy.random.SeedSequence` from the run seed and ``k`` alone, so a
noisy objective gives the same costs whether the batch runs in this process, in a pool of
processes or on a cluster, and whatever the split into chunks.

The objective's contract
------------------------
``fun(X, seeds) -> costs`` with ``X`` of shape (k, n_dims), ``seeds`` an int64 array of shape
(k,) (non-negative, < 2**63, fit for ``numpy.random.default_rng``), ``costs`` of shape (k,).
Row ``i`` of the result must depend on ``X[i]`` and ``seeds[i]`` only (not on the other rows
or on ``k``); a noise-free objective simply ignores ``seeds``. For a process pool the objective
must be picklable (a module-level function or a picklable callable object).

Executors
---------
``workers`` is ``None`` or ``1`` (serial, one call with the whole batch), an int ``> 1`` (a
:class:`concurrent.futures.ProcessPoolExecutor` with that many processes, owned and shut down by
the evaluator), or any object with a ``concurrent.futures``-style ``map(fn, *iterables)``
returning results in order (a ``ThreadPoolExecutor``, a ``ProcessPoolExecutor``, or a Dask
``Client.get_executor()``). The batch is then split into contiguous chunks.
"""

from __future__ import annotations

__all__ = [
    "EVALUATION_STREAM",
    "evaluation_seeds",
    "BatchEvaluator",
]

import math
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.seeding import child_seed

# spawn_key of the stream of evaluation seeds; other streams of a run use other first keys.
EVALUATION_STREAM = 1


def evaluation_seeds(seed: int, start: int, count: int) -> np.ndarray:
    """Seeds of evaluations ``start .. start+count-1`` of the run with seed ``seed``.

    Parameters
    ----------
    seed : int
        Run seed.
    start, count : int
        Index of the first evaluation and number of evaluations.

    Returns
    -------
    numpy.ndarray of int64, shape (count,)
        Values in ``[0, 2**63)``.
    """
    return np.array([child_seed(seed, EVALUATION_STREAM, start + i) for i in range(count)],
                    dtype=np.int64)


def _call_chunk(fun: Callable, x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
    # Module level so that process pools can pickle it.
    return np.asarray(fun(x, seeds), dtype=float)


class BatchEvaluator:
    """Evaluate batches of vectors through an optional executor.

    Parameters
    ----------
    fun : callable
        ``fun(X, seeds) -> costs``, see the module docstring.
    workers : None, int or executor
        See the module docstring.
    chunk_size : int, optional
        Rows per executor task. Default: the batch split evenly over the workers when
        ``workers`` is an int, one row per task for a foreign executor (its size is unknown,
        and the objectives this toolkit parallelises are expensive per row).

    Notes
    -----
    Use as a context manager, or call :meth:`close`, to shut down a pool it created.
    """

    def __init__(self, fun: Callable, workers=None, chunk_size: int | None = None):
        if not callable(fun):
            raise SynthesisError(f"objective {fun!r} is not callable")
        if chunk_size is not None and (not isinstance(chunk_size, int) or chunk_size < 1):
            raise SynthesisError(f"chunk_size = {chunk_size!r}; allowed: an integer >= 1")
        self.fun = fun
        self.chunk_size = chunk_size
        self._own = False
        if workers is None or (isinstance(workers, int) and workers == 1):
            self._executor = None
            self._n_workers = 1
        elif isinstance(workers, int) and not isinstance(workers, bool):
            if workers < 1:
                raise SynthesisError(
                    f"workers = {workers}; allowed: None, an int >= 1 or an executor"
                )
            self._executor = None  # created on first use, so an unused evaluator costs nothing
            self._n_workers = workers
            self._own = True
        elif hasattr(workers, "map"):
            self._executor = workers
            self._n_workers = None
        else:
            raise SynthesisError(
                f"workers = {workers!r}; allowed: None, an int >= 1 or an object with .map"
            )

    def __enter__(self) -> BatchEvaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Shut down the process pool this evaluator created (if any)."""
        if self._own and self._executor is not None:
            self._executor.shutdown()
            self._executor = None

    def __call__(self, x: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """Costs of a batch.

        Parameters
        ----------
        x : numpy.ndarray, shape (k, n_dims)
        seeds : numpy.ndarray of int64, shape (k,)

        Returns
        -------
        numpy.ndarray, shape (k,)

        Raises
        ------
        SynthesisError
            If the objective returns the wrong shape or a non-finite cost (naming the row).
        """
        x = np.asarray(x, dtype=float)
        seeds = np.asarray(seeds, dtype=np.int64)
        k = x.shape[0]
        if k == 0:
            return np.empty(0)
        if self._n_workers == 1:
            costs = _call_chunk(self.fun, x, seeds)
        else:
            if self._own and self._executor is None:
                self._executor = ProcessPoolExecutor(self._n_workers)
            size = self.chunk_size or (
                math.ceil(k / self._n_workers) if self._n_workers else 1
            )
            starts = range(0, k, size)
            parts = self._executor.map(
                _call_chunk,
                [self.fun] * len(starts),
                [x[s:s + size] for s in starts],
                [seeds[s:s + size] for s in starts],
            )
            costs = np.concatenate([np.asarray(p, dtype=float).ravel() for p in parts])
        if costs.shape != (k,):
            raise SynthesisError(
                f"objective returned costs of shape {costs.shape} for {k} vectors; "
                f"allowed: ({k},)"
            )
        bad = np.flatnonzero(~np.isfinite(costs))
        if bad.size:
            i = int(bad[0])
            raise SynthesisError(
                f"objective returned cost {costs[i]} for vector {i} of the batch "
                f"(x = {x[i].tolist()}, seed = {int(seeds[i])}); allowed: finite numbers"
            )
        return costs
