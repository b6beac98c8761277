"""What a run or campaign records about where it ran: package versions and UTC times."""

from __future__ import annotations

__all__ = ["package_versions", "utc_now"]

import datetime as _dt

from pfsm import versions

_PACKAGES = ("pfsm", "numpy", "scipy", "pymunk", "networkx", "pandas", "tqdm", "dask",
             "distributed")


def package_versions() -> dict[str, str]:
    """Installed versions of the packages a run depends on (``"absent"`` when missing)."""
    return versions.package_versions(_PACKAGES)


def utc_now() -> str:
    """The current time, ISO 8601 UTC to the second (``2026-12-13T09:30:00Z``)."""
    return _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
