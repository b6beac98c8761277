"""The run directory of one synthesis run, exactly as ``docs/results-format.md`` describes it.

Files (names in :mod:`synth.layout`): the configuration, written at the start; the evaluation
and history tables, rewritten after every iteration; the checkpoint, after every iteration
(:mod:`synth.checkpoint`); the final FSM and the result, written last (the result's presence
means the run finished). Every write is atomic (:mod:`synth.files`), so a run killed at any
moment leaves only whole files.
"""

from __future__ import annotations

__all__ = ["RunDir"]

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from pfsm.errors import SynthesisError
from synth import layout
from synth.files import write_csv, write_json


class RunDir:
    """A synthesis run directory.

    Parameters
    ----------
    path : path-like
        Created (with parents) if needed.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise SynthesisError(f"--out {str(self.path)!r} is a file; allowed: a directory")
        self.path.mkdir(parents=True, exist_ok=True)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    @property
    def checkpoint(self) -> Path:
        return self.path / layout.CHECKPOINT

    def has_run(self) -> bool:
        """True when the directory holds a run's progress (a checkpoint or a result).

        A directory with only the configuration (a run killed before its first iteration
        ended) holds nothing to lose, and a new run may start there.
        """
        return any((self.path / n).exists() for n in (layout.CHECKPOINT, layout.RESULT))

    def write_json(self, name: str, obj) -> Path:
        return write_json(self.path / name, obj)

    def write_csv(self, name: str, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
        return write_csv(self.path / name, header, rows)
