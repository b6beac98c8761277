"""Atomic writes of the results' files: JSON and CSV over :func:`pfsm.files.atomic_write_text`.

Every file of a run or campaign directory is written to a temporary file in its own folder and
renamed into place, so a process killed at any moment leaves the previous file or the new one,
never half of one (``docs/results-format.md``).
"""

from __future__ import annotations

__all__ = [
    "atomic_write_text",
    "csv_text",
    "write_json",
    "write_csv",
]

import csv
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from pfsm.files import atomic_write_text
from pfsm.jsonable import to_jsonable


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


def write_json(path: str | os.PathLike, obj) -> Path:
    """``obj`` as indented JSON (:func:`pfsm.jsonable.to_jsonable`), atomically; folders made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, json.dumps(to_jsonable(obj), indent=2, allow_nan=False) + "\n")


def write_csv(path: str | os.PathLike, header: Sequence[str], rows: Iterable[Sequence]) -> Path:
    """A CSV table (:func:`csv_text`), atomically; folders made."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, csv_text(header, rows))
