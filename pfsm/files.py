"""Reading input files and writing result files, with one clear error when either fails.

:func:`read_text` reads a user's text file (a scenario, an arena, an FSM, a parameter file):
a file that cannot be read, or is not UTF-8 text (a binary file), is the caller's error class
with one line naming the file, never a traceback.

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

__all__ = ["read_text", "output_path", "atomic_write_text"]


def read_text(path: str | os.PathLike, *, what: str, error: type[Exception]) -> str:
    """The UTF-8 text of ``path``; ``error`` with one line naming ``what`` and the file when it
    is missing, unreadable or not text."""
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"{what} {str(p)!r} is not UTF-8 text (byte {exc.start}: "
                    f"{exc.reason}); allowed: a text file") from None
    except FileNotFoundError:
        raise error(f"{what} {str(p)!r} does not exist") from None
    except OSError as exc:
        raise error(f"{what} {str(p)!r} cannot be read: {exc.strerror or exc}") from None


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
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as exc:
        raise InvalidOutput(f"{what} {str(path)!r} cannot be written: {exc.strerror}") from None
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
