"""HTML comparison reports and figures from campaign results (``docs/results-format.md``).

:func:`load_campaign` reads a campaign directory into a :class:`CampaignData`, :func:`summarize`
computes the summary table and verdict (:class:`CampaignSummary`), :func:`write_report` writes
the self-contained HTML page (:class:`ReportResult`)::

    from reports import write_report
    write_report("camp", "report.html")

Names are imported on first use, so ``import reports`` loads neither pandas nor matplotlib.
"""

from __future__ import annotations

__all__ = [
    "FIGURE_IDS",
    "ReportResult",
    "build_report",
    "write_report",
    "CampaignData",
    "RunData",
    "load_campaign",
    "load_run",
    "CampaignSummary",
    "summarize",
]

import importlib
from typing import TYPE_CHECKING

# Where each exported name lives; imported by __getattr__ on first access.
_HOMES = {
    "FIGURE_IDS": "reports.html",
    "ReportResult": "reports.html",
    "build_report": "reports.html",
    "write_report": "reports.html",
    "CampaignData": "reports.load",
    "RunData": "reports.load",
    "load_campaign": "reports.load",
    "load_run": "reports.load",
    "CampaignSummary": "reports.summary",
    "summarize": "reports.summary",
}

if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ imports lazily
    from reports.html import FIGURE_IDS, ReportResult, build_report, write_report
    from reports.load import CampaignData, RunData, load_campaign, load_run
    from reports.summary import CampaignSummary, summarize


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'reports' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # later accesses skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
