"""HTML comparison reports and figures from campaign results (``docs/results-format.md``).

``load_campaign(DIR)`` reads a campaign directory, ``summarize(data)`` computes the summary table
and verdict, ``write_report(DIR, OUT)`` writes the self-contained HTML page.
"""

from pfsm.lazy import lazy_exports

_EXPORTS = {
    "FIGURE_IDS": ".html",
    "ReportResult": ".html",
    "build_report": ".html",
    "write_report": ".html",
    "CampaignData": ".load",
    "RunData": ".load",
    "load_campaign": ".load",
    "load_run": ".load",
    "CampaignSummary": ".summary",
    "summarize": ".summary",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
