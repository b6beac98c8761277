"""The versions of the packages a result depends on, for the files that record how they were
made (run configurations, campaigns, the embedded calibration's recipe)."""

from __future__ import annotations

__all__ = ["package_versions"]

import platform
from collections.abc import Sequence
from importlib import metadata


def package_versions(names: Sequence[str]) -> dict[str, str]:
    """``{name: version}`` of the installed packages ``names`` (``"absent"`` when missing),
    and ``python``."""
    out = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    out["python"] = platform.python_version()
    return out
