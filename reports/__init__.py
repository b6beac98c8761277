"""HTML comparison reports and figures from campaign results (``docs/results-format.md``).

``load_campaign(DIR)`` reads a campaign directory, ``summarize(data)`` computes the summary table
and verdict, ``write_report(DIR, OUT)`` writes the self-contained HTML page.
"""

from reports.html import FIGURE_IDS, ReportResult, build_report, write_report
from reports.load import CampaignData, RunData, load_campaign, load_run
from reports.summary import CampaignSummary, summarize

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
