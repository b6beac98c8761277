"""Writing result files: whole or not at all, and a clear error when the place is wrong.

Every file the toolkit writes for a user (parameter files, logs, exported chains, run and
campaign records) goes through :func:`atomic_write_text` or :func:`output_path`: missing folders
are made, and a path that is a directory or a folder that cannot be made or written is one
:class:`~pfsm.errors.InvalidOutput` naming the path, never a traceback; a write interrupted at
any moment leaves the old file or none.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from pfsm.errors import InvalidOutput

__all__ = ["output_path", "atomic_write_text"]


def output_path(path: str | os.PathLike, *, what: str = "output file") -> Path:
    """``path`` as a :class:`~pathlib.Path`, its folder made, once it is writable as a file."""
    p = Path(path)
    if p.is_dir():
        raise InvalidOutput(f"{what} {str(p)!r} is a directory; give a file name")
    parent = p.parent if str(p.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidOutput(f"{what} {str(p)!r}: folder {str(parent)!r} cannot be made: "
                            f"{exc.strerror}") from None
    if not os.access(parent, os.W_OK):
        raise InvalidOutput(f"{what} {str(p)!r}: folder {str(parent)!r} is not writable")
    return p


def atomic_write_text(path: str | os.PathLike, text: str, *, what: str = "output file") -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half a file)."""
    path = output_path(path, what=what)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; results are meant to be read by others
        os.replace(tmp, path)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise InvalidOutput(f"{what} {str(path)!r} cannot be written: {exc.strerror}") from None
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
