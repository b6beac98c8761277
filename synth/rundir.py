"""The run directory of one synthesis run, exactly as ``docs/results-format.md`` describes it.

Files: ``config.json`` (written at the start), ``evaluations.csv`` and ``history.csv``
(rewritten after every iteration), ``checkpoint.json`` (after every iteration, by
:mod:`synth.checkpoint`), ``final_fsm.json`` and ``result.json`` (written last: its presence
means the run finished). Every write goes to a temporary file in the same folder and is
renamed into place, so a run killed at any moment leaves only whole files.
"""

from __future__ import annotations

__all__ = [
    "RunDir",
    "atomic_write_text",
    "package_versions",
    "csv_text",
]

import csv
import datetime as _dt
import io
import json
import math
import os
import tempfile
from collections.abc import Iterable, Sequence
from importlib import metadata
from pathlib import Path

from pfsm.errors import SynthesisError
from pfsm.jsonable import to_jsonable

_PACKAGES = ("pfsm", "numpy", "scipy", "pymunk", "networkx", "pandas", "tqdm", "dask",
             "distributed")


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half a file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be read by others
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def _cell(v) -> str | float | int:
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return ""
    if isinstance(v, float):
        return repr(v)
    return v


def csv_text(header: Sequence[str], rows: Iterable[Sequence]) -> str:
    """CSV text (RFC 4180 quoting; None and NaN as empty cells; floats at full precision)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow([_cell(v) for v in r])
    return buf.getvalue()


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on (``"absent"`` when missing)."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    import platform

    out["python"] = platform.python_version()
    return out


def utc_now() -> str:
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class RunDir:
    """A synthesis run directory.

    Parameters
    ----------
    path : path-like
        Created (with parents) if needed.
    """

    CONFIG = "config.json"
    EVALUATIONS = "evaluations.csv"
    HISTORY = "history.csv"
    CHECKPOINT = "checkpoint.json"
    RESULT = "result.json"
    FINAL_FSM = "final_fsm.json"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise SynthesisError(f"--out {str(self.path)!r} is a file; allowed: a directory")
        self.path.mkdir(parents=True, exist_ok=True)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    @property
    def checkpoint(self) -> Path:
        return self.path / self.CHECKPOINT

    def has_run(self) -> bool:
        """True when the directory holds a run's progress (a checkpoint or a result).

        A directory with only ``config.json`` (a run killed before its first iteration ended)
        holds nothing to lose, and a new run may start there.
        """
        return any((self.path / n).exists() for n in (self.CHECKPOINT, self.RESULT))

    def write_json(self, name: str, obj) -> Path:
        return atomic_write_text(self.path / name,
                                 json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")

    def read_json(self, name: str) -> dict | None:
        p = self.path / name
        if not p.is_file():
            return None
        try:
            return json.loads(p.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SynthesisError(f"{str(p)!r} is not valid JSON: {exc}") from None

    def write_csv(self, name: str, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
        return atomic_write_text(self.path / name, csv_text(header, rows))
