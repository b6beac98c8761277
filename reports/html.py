"""The self-contained HTML comparison report of a campaign (``docs/report.md``).

One file: every picture is inline SVG, the style sheet and the one small script are inline, and
nothing refers to the network (no CDN, no web fonts, no external links to resources), so the
report can be mailed and opened anywhere.  :func:`build_report` returns the HTML text,
:func:`write_report` writes it.
"""

from __future__ import annotations

__all__ = ["FIGURE_IDS", "ReportResult", "build_report", "write_report"]

import re
from dataclasses import dataclass
from pathlib import Path

from pfsm.errors import PfsmError
from reports import figures
from reports.load import CampaignData, load_campaign
from reports.sections import (
    controller_section,
    escape,
    fidelity_section,
    figure_block,
    missing_box,
    pfsm_section,
    provenance_section,
    summary_table,
    verdict_box,
)
from reports.summary import summarize
from synth import layout
from synth.files import atomic_write_text
from synth.layout import REFERENCE

#: Stable ids of the paper's figures in the page (tests and links rely on them).
FIGURE_IDS = ("fig4", "fig5", "fig6", "fig7")

_CSS = """
:root { --ink: #1d1d1f; --muted: #5f6368; --line: #d0d4d9; --bg-note: #fff4e5; --ok: #1b7f3b;
        --bad: #b3261e; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", "Liberation Sans", Arial, Helvetica, sans-serif; color: var(--ink);
       margin: 0 auto; max-width: 1240px; padding: 24px 32px 64px; line-height: 1.45;
       font-size: 15px; background: #ffffff; }
h1 { font-size: 28px; margin: 0 0 4px; }
h2 { font-size: 22px; margin: 40px 0 12px; padding-bottom: 4px; border-bottom: 2px solid var(--line); }
h3 { font-size: 18px; margin: 24px 0 8px; }
.subtitle { color: var(--muted); margin: 0 0 20px; }
.verdict { background: #eef6ee; border-left: 6px solid var(--ok); padding: 12px 18px; margin: 16px 0; }
.verdict p { margin: 6px 0; }
.missing { background: var(--bg-note); border-left: 6px solid #e8710a; padding: 12px 18px; margin: 16px 0; }
.missing li { margin: 4px 0; }
table { border-collapse: collapse; margin: 8px 0 16px; font-size: 14px; }
th, td { border: 1px solid var(--line); padding: 5px 9px; text-align: right; vertical-align: top; }
th { background: #f3f4f6; text-align: center; }
td.name, th.name { text-align: left; }
tr.manual td { background: #f7f7f7; font-style: italic; }
.yes { color: var(--ok); font-weight: bold; } .no { color: var(--bad); font-weight: bold; }
figure { margin: 16px 0 28px; padding: 8px; border: 1px solid var(--line); border-radius: 6px; }
figure svg { max-width: 100%; height: auto; display: block; margin: 0 auto; }
figcaption { color: var(--muted); font-size: 14px; margin-top: 6px; }
.unavailable { padding: 24px; text-align: center; color: var(--bad); background: #fbeaea; }
.controller { display: grid; grid-template-columns: minmax(0, 1fr) minmax(0, 1fr); gap: 16px; }
.controller figure { margin: 8px 0; }
code, pre { font-family: "DejaVu Sans Mono", "Liberation Mono", monospace; font-size: 13px; }
pre { background: #f6f8fa; padding: 8px 12px; overflow-x: auto; white-space: pre-wrap; }
.sev-error { color: var(--bad); font-weight: bold; } .sev-warning { color: #b06000; font-weight: bold; }
.sev-info { color: var(--muted); }
nav a { margin-right: 14px; }
.note { color: var(--muted); font-size: 13px; }
.scroll { overflow-x: auto; }
@media (max-width: 900px) { .controller { grid-template-columns: minmax(0, 1fr); } }
"""

# Counts the figures once the page has loaded; the browser test reads the attributes back.
_SCRIPT = """
document.addEventListener("DOMContentLoaded", function () {
  var figs = document.querySelectorAll("figure[id]");
  var drawn = document.querySelectorAll("figure[id] svg");
  document.body.setAttribute("data-figure-count", String(figs.length));
  document.body.setAttribute("data-svg-count", String(drawn.length));
  document.body.setAttribute("data-report-ready", "yes");
});
"""


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` did: the file, its size, its figures and what was missing."""

    path: Path
    bytes: int
    figures: tuple[str, ...]
    missing: tuple[str, ...]
    approaches: tuple[str, ...]


# --------------------------------------------------------------------------- page


_e = escape


def build_report(data: CampaignData) -> str:
    """The report of ``data`` as one self-contained HTML document (text)."""
    summary = summarize(data)
    approaches = data.approaches
    name = data.root.resolve().name
    status = "finished" if data.finished else "incomplete"
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        f"<title>pfsm campaign report — {_e(name)}</title>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>FSM synthesis campaign: {_e(name)}</h1>",
        f"<p class=subtitle>Approaches {_e(', '.join(approaches) or '—')} against the manual FSM "
        f"of Fig. 2; preset {_e(data.campaign.get('preset', '—'))}; campaign {status}. Costs are "
        "eq. 1 (lower is better); the submicroscopic model is the pymunk simulator (the paper's "
        "Webots).</p>",
        "<nav><a href='#summary'>Summary</a><a href='#fig4'>Fig. 4</a><a href='#fig5'>Fig. 5</a>"
        "<a href='#fig6'>Fig. 6</a><a href='#fig7'>Fig. 7</a><a href='#controllers'>Controllers</a>"
        "<a href='#fidelity'>Model fidelity</a><a href='#pfsms'>Microscopic model</a>"
        "<a href='#provenance'>Provenance</a></nav>",
        "<h2 id='verdict-heading'>Verdict</h2>",
        verdict_box(summary, data.finished),
        missing_box(data),
        "<h2 id='summary'>Summary per approach</h2>",
        summary_table(summary),
        "<p class=note>Re-evaluated cost: every episode of every repetition's final candidate in "
        "pymunk, pooled (median and interquartile range, IQR). “Reached the manual FSM”: the "
        "median full cost is at or below the upper end of the 95 % interval of the manual FSM's "
        "median (distribution-free, order statistics). Evaluations and wall time: medians over "
        "finished runs. Saving against A1: 100 × (1 − value / A1's value) of the medians; the "
        "paper reports about 25 % for A2 and 75 % for A3 (Sec. IV-B).</p>",
        "<h2 id='figures'>Figures</h2>",
        figure_block("fig4", figures.fig4_reeval(data, approaches),
                "<b>Fig. 4</b> — re-evaluated costs of the final candidates: the discrete part alone "
                "with the continuous part at its default (blue) and the full vector (orange); every "
                "episode of every repetition is one sample; the dashed line is the manual FSM's "
                "median. Boxes: quartiles and median; whiskers: 1.5 IQR. The paper's green boxes (real "
                "robot) have no counterpart here.",
                f"{layout.REEVAL} is missing"),
        figure_block("fig5", figures.fig5_fixed_layout(data, approaches),
                "<b>Fig. 5</b> — the best candidate of each approach, and the manual FSM, "
                "re-evaluated many times on one fixed layout and start position (the arena of the "
                "trajectory pictures below).", f"{layout.FIXED_LAYOUT} is missing"),
        figure_block("fig6", figures.fig6_learning_curves(data, approaches),
                "<b>Fig. 6</b> — learning curves: the optimiser's best cost against evaluations, "
                "microscopic evaluations converted to submicroscopic-equivalent ones by the "
                "measured wall-time ratio; line: median over repetitions, band: interquartile "
                "range; dotted lines: change from the first to the second stage. The first stage "
                "of A3/A3x reports microscopic costs, which need not match pymunk's scale.",
                f"no run has a {layout.HISTORY}"),
        figure_block("fig7", figures.fig7_wall_time(data, approaches),
                "<b>Fig. 7</b> — wall-clock time per synthesis stage (median over finished runs, "
                "minutes), without parallel speed-ups.", f"no run has finished (no {layout.RESULT})"),
        "<h2 id='controllers'>Controllers</h2>",
        f"<p>For each approach its best controller ({layout.BEST}): the FSM diagram, its vector, its "
        "verification summary and one trajectory on the fixed layout.</p>",
    ]
    for a in [*approaches, REFERENCE]:
        parts.append(controller_section(data, a))
    parts.append(fidelity_section(data))
    parts.append(pfsm_section(data))
    parts.append(provenance_section(data))
    parts.append(f"<script>{_SCRIPT}</script></body></html>")
    return "\n".join(parts)


def write_report(campaign_dir: str | Path, output: str | Path) -> ReportResult:
    """Read ``campaign_dir`` and write its report to ``output`` (atomically).

    Raises
    ------
    PfsmError
        When the directory is missing or holds no campaign (see :func:`reports.load.load_campaign`).
    """
    out = Path(output)
    if out.is_dir():
        raise PfsmError(f"output {str(out)!r} is a directory; give a file name such as "
                        f"{str(out / 'report.html')!r}")
    data = load_campaign(campaign_dir)
    text = build_report(data)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(out, text)  # a reader never sees half a report
    except OSError as exc:
        raise PfsmError(f"cannot write the report to {str(out)!r}: {exc.strerror or exc}") from None
    ids = tuple(re.findall(r'<figure id="([^"]+)"', text))
    return ReportResult(path=out, bytes=len(text.encode("utf-8")), figures=ids,
                        missing=data.missing, approaches=data.approaches)
