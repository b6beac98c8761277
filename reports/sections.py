"""The sections of the HTML report: summary table, verdict, controllers, model fidelity, PFSMs,
provenance.

Each function returns an HTML fragment (text) built from a :class:`reports.load.CampaignData`
and its :class:`reports.summary.CampaignSummary`; :mod:`reports.html` assembles the page.
"""

from __future__ import annotations

__all__ = [
    "figure_block",
    "summary_table",
    "verdict_box",
    "missing_box",
    "controller_section",
    "pfsm_section",
    "fidelity_section",
    "provenance_section",
    "requirements_table",
    "failure_table",
    "escape",
]

import html
import math
import platform
import re
import shlex
import shutil
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pfsm.errors import PfsmError
from reports import figures
from reports.load import CampaignData
from reports.summary import ApproachSummary, CampaignSummary
from synth import layout
from synth.layout import REFERENCE
from synth.provenance import utc_now


def escape(x: Any) -> str:
    """``x`` as HTML text (quotes escaped too, so it is safe in attributes)."""
    return html.escape(str(x), quote=True)


_e = escape


def _num(x: Any, fmt: str = ".3f", unit: str = "") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:{fmt}}{unit}"


def _vector_text(v: Sequence[float]) -> str:
    return "[" + " ".join(f"{float(x):g}" for x in v) + "]"


def figure_block(fid: str, svg: str | None, caption: str, why_missing: str) -> str:
    """``<figure id=fid>`` with the picture, or a plain "Not available: why" in its place."""
    body = svg if svg else f'<div class="unavailable">Not available: {_e(why_missing)}</div>'
    return (f'<figure id="{_e(fid)}">{body}<figcaption>{caption}</figcaption></figure>')


# --------------------------------------------------------------------------- FSM diagrams


def _shape_of(data: CampaignData, approach: str, best: Mapping[str, Any]) -> Any:
    """The FSM shape of a best controller: from its run's final FSM file, else the default."""
    from pfsm.grammar import DEFAULT_SHAPE, FsmShape

    for r in data.runs_of(approach):
        if r.repetition == best.get("repetition") and r.final_fsm and "shape" in r.final_fsm:
            s = r.final_fsm["shape"]
            try:
                return FsmShape(int(s["N_S"]), int(s["N_C"]), int(s["N_BP"]), int(s["N_CP"]))
            except (KeyError, TypeError, ValueError, PfsmError):
                break
    return DEFAULT_SHAPE


def _fsm_svg(vector: Sequence[float], prefix: str, shape: Any) -> tuple[str | None, str]:
    """(inline SVG of the FSM diagram or None, its description in words or an error message)."""
    from pfsm.grammar import decode

    try:
        fsm = decode(np.asarray(vector, dtype=float), shape)
    except PfsmError as exc:
        return None, f"the vector does not decode with shape {shape.as_tuple()}: {exc}"
    words = fsm.describe()
    if shutil.which("dot") is None:
        return None, words + "\n(graphviz `dot` is not installed, so no diagram is drawn)"
    from pfsm.render.fsm import fsm_graph

    svg = fsm_graph(fsm).pipe(format="svg").decode("utf-8")
    svg = figures.strip_svg_preamble(svg)
    # Graphviz numbers its elements graph0, node1, ... in every picture: prefix them so the ids
    # stay unique when several diagrams share one page.
    svg = re.sub(r'\bid="', f'id="{prefix}-', svg)
    return svg, words


# --------------------------------------------------------------------------- sections


def summary_table(summary: CampaignSummary) -> str:
    """The summary table: one row per approach, then the manual FSM."""
    levels: list[str] = []
    for r in summary.rows:
        for lv in r.evaluations:
            if lv not in levels:
                levels.append(lv)
    head = ("<tr><th class=name rowspan=2>approach</th><th rowspan=2>runs finished</th>"
            "<th colspan=3>re-evaluated cost (pymunk)</th><th rowspan=2>reached the manual "
            "FSM?</th>"
            f"<th colspan={max(len(levels), 1) + 1}>evaluations per run (median)</th>"
            "<th rowspan=2>wall time per run (median)</th>"
            "<th colspan=2>saving against A1</th><th rowspan=2>paper's saving (Fig. 7)</th></tr>"
            "<tr><th>median (full)</th><th>IQR (full)</th><th>median (discrete only)</th>"
            + "".join(f"<th>{_e(lv)}</th>" for lv in levels or ["—"])
            + "<th>submicro-equivalent</th><th>wall time</th><th>submicro evaluations</th></tr>")
    body = []
    for r in summary.rows:
        body.append(_summary_row(r, levels, summary.baseline))
    if summary.manual is not None:
        m = summary.manual
        cells = (f"<td class=name>manual (Fig. 2)</td><td>reference</td>"
                 f"<td data-key=full_median data-value='{m.full_median:.6g}'>{_num(m.full_median)}</td>"
                 f"<td>{_num(m.full_iqr)}</td><td>{_num(m.discrete_median)}</td>"
                 f"<td>95 % interval {_num(m.full_interval.low)}–{_num(m.full_interval.high)}</td>"
                 + "<td>—</td>" * (max(len(levels), 1) + 1) + "<td>—</td><td>—</td><td>—</td><td>—</td>")
        body.append(f'<tr class="manual" data-approach="{REFERENCE}">{cells}</tr>')
    return (f'<div class="scroll"><table id="summary-table"><thead>{head}</thead>'
            f'<tbody>{"".join(body)}</tbody></table></div>')


def _pct(x: float | None) -> str:
    return "—" if x is None else f"{x:.1f} %"


def _summary_row(r: ApproachSummary, levels: list[str], baseline: str | None) -> str:
    reached = {True: '<span class="yes">yes</span>', False: '<span class="no">no</span>',
               None: "—"}[r.reached_manual]
    planned = f" of {r.repetitions_planned}" if r.repetitions_planned else ""
    ev = "".join(f"<td>{_num(r.evaluations.get(lv), '.0f')}</td>" for lv in levels) or "<td>—</td>"
    if r.approach == baseline:
        save_w = save_s = "baseline"
    elif baseline is None:
        save_w = save_s = "no A1"
    else:
        save_w, save_s = _pct(r.wall_saving_pct), _pct(r.submicro_saving_pct)
    paper = "—" if r.paper_saving_pct is None else f"≈ {r.paper_saving_pct:.0f} %"
    if r.approach in ("A3x", "A4"):
        paper = "not in the paper"  # this toolkit's exact variants of A3
    if r.approach == "A1":
        paper = "baseline"
    wall = r.wall_seconds
    cells = [
        f"<td class=name><a href='#controller-{_e(r.approach)}'>{_e(r.approach)}</a></td>",
        f"<td>{r.repetitions_finished}{planned}</td>",
        f"<td data-key=full_median data-value='{r.full_median:.6g}'>{_num(r.full_median)}</td>",
        f"<td>{_num(r.full_iqr)}</td>",
        f"<td>{_num(r.discrete_median)}</td>",
        f"<td>{reached}</td>",
        ev,
        f"<td>{_num(r.submicro_equiv, '.0f')}</td>",
        f"<td data-key=wall_seconds data-value='{wall:.6g}'>{_num(wall / 60, '.1f', ' min')}</td>",
        f"<td data-key=wall_saving_pct data-value='{_raw(r.wall_saving_pct)}'>{save_w}</td>",
        f"<td data-key=submicro_saving_pct data-value='{_raw(r.submicro_saving_pct)}'>{save_s}</td>",
        f"<td>{paper}</td>",
    ]
    return f'<tr data-approach="{_e(r.approach)}">{"".join(cells)}</tr>'


def _raw(x: float | None) -> str:
    return "" if x is None else f"{x:.6g}"


def verdict_box(summary: CampaignSummary, finished: bool) -> str:
    """The verdict in plain words, its headline first."""
    style = "" if finished else " style='border-left-color:#e8710a;background:#fff8ee'"
    def para(line: str) -> str:
        if re.match(r"^\d+ of \d+ approaches", line):  # the headline
            return f"<p style='font-size:17px'><strong>{_e(line)}</strong></p>"
        return f"<p>{_e(line)}</p>"

    return f'<div class="verdict" id="verdict"{style}>' + "".join(
        para(line) for line in summary.verdict) + "</div>"


def missing_box(data: CampaignData) -> str:
    """What is missing from the campaign (empty when nothing is)."""
    if not data.missing:
        return ""
    items = "".join(f"<li>{_e(m)}</li>" for m in data.missing)
    return (f'<div class="missing" id="missing"><h2 style="margin-top:0;border:0">What is '
            f'missing</h2><ul>{items}</ul></div>')


def controller_section(data: CampaignData, approach: str) -> str:
    """One approach's best controller: diagram, vector, verification, a trajectory."""
    best = data.best.get(approach)
    label = "manual FSM (Fig. 2)" if approach == REFERENCE else f"best controller of {approach}"
    out = [f'<section id="controller-{_e(approach)}"><h3>{_e(label)}</h3>']
    if best is None:
        if approach == REFERENCE:
            from pfsm.grammar import MANUAL_VECTOR

            best = {"vector": MANUAL_VECTOR.tolist()}
        else:
            out.append(f"<p class=unavailable>{layout.BEST} has no entry for this approach: no "
                       "controller to show.</p></section>")
            return "".join(out)
    vector = best.get("vector") or []
    svg, words = _fsm_svg(vector, f"fsm-{approach}", _shape_of(data, approach, best))
    if svg is None:  # no picture: the FSM in words stands in its place
        svg = f"<pre>{_e(words)}</pre>"
    facts = [f"<p>Vector: <code>{_e(_vector_text(vector))}</code></p>"]
    if "repetition" in best and approach != REFERENCE:
        facts.append(f"<p>From repetition {_e(best['repetition'])}"
                     + (f"; mean re-evaluated cost {_num(best.get('reeval_mean'))}"
                        if best.get("reeval_mean") is not None else "") + ".</p>")
    ver = best.get("verification")
    if ver:
        facts.append(
            "<p>Verification on the microscopic model: completion probability "
            f"<b>{_num(ver.get('completion_probability'), '.3f')}</b> (black floor seen, then "
            f"white zone reached within the horizon); expected cost "
            f"{_num(ver.get('expected_cost_micro'))}.</p>")
        findings = ver.get("findings") or []
        if findings:
            rows = "".join(
                f"<tr><td class='name sev-{_e(f.get('severity', 'info'))}'>{_e(f.get('severity', ''))}"
                f"</td><td class=name>{_e(f.get('kind', ''))}</td>"
                f"<td class=name>{_e(f.get('message', ''))}</td></tr>" for f in findings)
            facts.append(f"<table><tr><th>severity</th><th>finding</th><th class=name>message</th>"
                         f"</tr>{rows}</table>")
        else:
            facts.append("<p>No structural findings.</p>")
    else:
        facts.append(f"<p>No verification summary in {layout.BEST}.</p>")
    facts.append(requirements_table(best.get("constraints")))
    facts.append(failure_table(data, vector, _shape_of(data, approach, best)))
    facts.append(f"<details><summary>The FSM in words</summary><pre>{_e(words)}</pre></details>")
    traj = data.trajectories.get(approach)
    traj_svg = None
    why = f"{layout.trajectory_file(approach)} is missing"
    if traj is not None and data.fixed_arena is not None:
        traj_svg = figures.trajectory_figure(data.fixed_arena, traj, title=f"{approach}: one "
                                             "episode on the fixed layout", salt=f"traj-{approach}")
    elif data.fixed_arena is None:
        why = f"{layout.FIXED_LAYOUT_ARENA} is missing"
    out.append("".join(facts))
    out.append('<div class="controller"><div>'
               + figure_block(f"fsm-{approach}", svg,
                         f"FSM diagram of the {_e(label)}: double circle = initial state; arrows "
                         "are transitions with their conditions (thresholds in brackets); state "
                         "colour = behaviour.", words)
               + "</div><div>"
               + figure_block(f"traj-{approach}", traj_svg,
                         f"One trajectory of the {_e(label)} on the fixed layout of Fig. 5, "
                         "coloured by the active behaviour.", why)
               + "</div></div></section>")
    return "".join(out)


def requirements_table(constraints: Sequence[Mapping[str, Any]] | None) -> str:
    """The requirements of a winner: exact value, Storm's, the pymunk interval, met or not."""
    if not constraints:
        return ""
    rows = []
    for c in constraints:
        sub = c.get("submicro")
        pym = (f"{_num(c.get('submicro_estimate'), '.3g')} [{_num(sub[0], '.3g')}, "
               f"{_num(sub[1], '.3g')}] ({_e(c.get('submicro_verdict'))}, {_e(c.get('episodes'))} "
               "episodes)" if sub else f"— ({_e(c.get('submicro_note', 'not estimated'))})")
        met = "met" if c.get("satisfied") else "<b>not met</b>"
        rows.append(f"<tr><td class=name><code>{_e(c.get('property'))}</code></td>"
                    f"<td>{_num(c.get('micro'), '.6g')}</td><td>{_num(c.get('storm'), '.6g')}</td>"
                    f"<td class=name>{pym}</td><td class=name>{met}</td></tr>")
    return ("<p>Requirements (<code>--require</code>): the exact value on the microscopic model, "
            "Storm's value of the same property, and the pymunk estimate with its 95 % interval "
            "over the re-evaluation episodes.</p><table class=requirements><tr>"
            "<th class=name>requirement</th><th>micro</th><th>Storm</th><th class=name>pymunk "
            "[95 %]</th><th class=name>micro</th></tr>" + "".join(rows) + "</table>")


def failure_table(data: CampaignData, vector: Sequence[float], shape: Any) -> str:
    """The most likely failure of a controller: the most probable path of its product chain to
    a collision before the task is done, step by step (repeats folded)."""
    from pfsm.chain import build_chain
    from pfsm.grammar import decode
    from verify.witness import witness_paths

    try:
        params, _ = _micro_params(data)
        fsm = decode(np.asarray(vector, dtype=float), shape)
        found = witness_paths(build_chain(fsm, params), fsm, "collision", avoid="done")
    except (PfsmError, ValueError) as exc:
        return f"<p class=unavailable>No failure path: {_e(exc)}</p>"
    if not found.paths:
        return ("<p>Most likely failure: none of this kind; no path of the product chain reaches "
                "a collision before the task is done.</p>")
    path = found.paths[0]
    rows, k, steps = [], 0, path.steps
    while k < len(steps):
        j = k
        while j + 1 < len(steps) and steps[j + 1]["state"] == steps[k]["state"]:
            j += 1
        stay = "" if j == k else f" (then {j - k} more step(s) there)"
        rows.append(f"<tr><td>{k + 1}</td><td class=name><code>{_e(steps[k]['state'])}</code></td>"
                    f"<td class=name>{_e(steps[k]['words'])}{_e(stay)}</td>"
                    f"<td>{_num(steps[k]['probability'], '.4g')}</td></tr>")
        k = j + 1
    return (f"<p>Most likely failure, a collision before the task is done (probability "
            f"{_num(found.reach_probability, '.3g')} in all): its most probable path, "
            f"probability {_num(path.probability, '.3g')}, {path.length} steps of the product "
            "chain from the start (<code>pfsm verify --witness collision --avoid done</code>)."
            "</p><table class=failure><tr><th>step</th><th class=name>state</th>"
            "<th class=name>in words</th><th>p(step)</th></tr>" + "".join(rows) + "</table>")


def _scenario_of(data: CampaignData):
    from dataclasses import fields

    from pfsm.scenario import DEFAULT_SCENARIO, Scenario

    base = data.campaign.get("scenario")
    if not isinstance(base, Mapping):
        return DEFAULT_SCENARIO, f"the built-in default scenario ({layout.CAMPAIGN} records none)"
    names = {f.name for f in fields(Scenario)}
    try:
        return Scenario(**{k: v for k, v in base.items() if k in names}), f"{layout.CAMPAIGN}'s scenario"
    except (PfsmError, TypeError, ValueError) as exc:
        return DEFAULT_SCENARIO, (f"the default scenario ({layout.CAMPAIGN}'s scenario is unusable: "
                                  f"{exc})")


def _micro_params(data: CampaignData) -> tuple[Any, str]:
    """The microscopic parameter set the campaign used, and a sentence on where it came from."""
    from pfsm.params import params_from_dict, params_from_scenario

    scenario, where = _scenario_of(data)
    if data.calibration is not None:
        try:
            return (params_from_dict(data.calibration, scenario=scenario,
                                     source=layout.CALIBRATION, log_name=layout.CALIBRATION),
                    f"{layout.CALIBRATION} (the parameter file the campaign used) over {where}")
        except (PfsmError, TypeError, ValueError, KeyError) as exc:
            prior = params_from_scenario(scenario)
            return prior, (f"{layout.CALIBRATION} could not be read ({exc}); shown instead: the "
                           f"analytic prior from {where}")
    return params_from_scenario(scenario), f"the analytic prior (eq. 4, Table IV) from {where}"


def pfsm_section(data: CampaignData) -> str:
    """The perceptual PFSMs: every probability used with its source, diagrams, calibration."""
    out = ['<h2 id="pfsms">Microscopic model: perceptual PFSMs and their probabilities</h2>']
    params, where = _micro_params(data)
    out.append(f"<p>Probabilities per microscopic step, from {_e(where)}. The source of each "
               "number: <code>geometry</code> (eq. 4 from the arena's geometry), <code>paper</code> "
               "(a figure or rule the paper states), <code>calibrated:&lt;log&gt;</code> "
               "(estimated from logs).</p>")
    if params.model == "rates":
        out.append("<p class=note>The campaign's chain is the file's calibrated rate model (see "
                   "Model fidelity above): it moves between joint floor-and-collision states by "
                   "rates and does not read the per-step probabilities below, which are the ones "
                   "the same file gives the paper's model (<code>--model paper</code>), shown "
                   "for comparison with Table IV.</p>")
    d = params.to_dict()
    shorts = sorted({p["behavior"] for p in d["probabilities"]},
                    key=lambda b: ["BB", "LF", "SP"].index(b) if b in ("BB", "LF", "SP") else 9)
    # One row per transition of Table IV; a collision probability that differs per floor
    # ("X-Y@F") is shown inside its transition's cell, one line per floor.
    base_keys = list(dict.fromkeys(p["key"].split("@")[0] for p in d["probabilities"]))
    cell: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for p in d["probabilities"]:
        cell.setdefault((p["behavior"], p["key"].split("@")[0]), []).append(p)
    floor_keys = [k for k in base_keys if k in ("WF-GF", "GF-WF", "GF-BF", "BF-GF")]
    coll_keys = [k for k in base_keys if k not in floor_keys]
    for title, ks in (("Floor-colour PFSM", floor_keys), ("Collision PFSM", coll_keys)):
        rows = []
        for k in ks:
            tds = []
            for b in shorts:
                entries = cell.get((b, k), [])
                if not entries:
                    tds.append("<td>0</td>")
                    continue
                lines = []
                for p in sorted(entries, key=lambda p: p["key"]):
                    floor = p["key"].partition("@")[2]
                    tip = _e(p.get("rule") or "")
                    lines.append(f"<span title='{tip}'>{'on ' + _e(floor) + ': ' if floor else ''}"
                                 f"{p['value']:.4g} <span class=note>{_e(p['source'])}"
                                 "</span></span>")
                tds.append(f"<td>{'<br>'.join(lines)}</td>")
            rows.append(f"<tr><td class=name>P<sub>{_e(k)}</sub></td>{''.join(tds)}</tr>")
        head = "".join(f"<th>{_e(b)}</th>" for b in shorts)
        out.append(f"<h3>{title}</h3><table class=params><tr><th class=name>probability</th>"
                   f"{head}</tr>{''.join(rows)}</table>")
    speeds = ", ".join(f"{_e(k)} {v:g} m/s" for k, v in d["speeds"].items())
    p_i = ", ".join(f"{_e(k)} {v:.4g}" for k, v in d["P_i"].items())
    out.append(f"<p>Mean speeds: {speeds}. Initial floor probabilities: {p_i}. Step "
               f"{d['dt_s']:g} s; horizon {d['horizon_steps']} steps. Sources of these: "
               + _e(", ".join(f"{k}: {v}" for k, v in d["sources"].items()) or "—") + ".</p>")
    out.append(_pfsm_diagrams(params))
    cfg = data.first_config
    sources = (cfg or {}).get("params_sources")
    if sources:
        rows = "".join(f"<tr><td class=name>{_e(k)}</td><td class=name>{_e(v)}</td></tr>"
                       for k, v in sources.items())
        out.append(f"<h3>Sources recorded by the synthesis runs ({layout.CONFIG})</h3>"
                   f"<table><tr><th class=name>probability</th><th class=name>source</th></tr>"
                   f"{rows}</table>")
    return "".join(out)


# --------------------------------------------------------------------------- model fidelity


def _model_words(data: CampaignData) -> str:
    """Which perceptual model the campaign designed on, and where its parameter file came from."""
    fid = data.fidelity or {}
    model = fid.get("model")
    if model is None:  # a campaign without the main job's fidelity: read the file itself
        model = ("rates" if isinstance(data.calibration, Mapping) and "rate_model" in
                 data.calibration else "paper")
    params_file = fid.get("params_file", data.campaign.get("params_file"))
    cal = fid.get("calibration") or data.campaign.get("calibration")
    if model == "rates":
        what = ("the <b>calibrated rate model</b>: per behaviour and context, rates of moves "
                "between joint floor-and-collision states, one exact step by the matrix "
                "exponential (docs/calibration.md)")
    elif data.calibration is not None:
        what = ("the <b>paper's model</b>: the perceptual PFSMs of Fig. 3 with Table IV's "
                "probabilities, their numbers from the parameter file")
    else:
        what = ("the <b>paper's model</b> with the analytic prior (Table IV from the scenario's "
                "geometry, eq. 4)")
    if isinstance(cal, Mapping) and cal.get("source") == "pymunk":
        where = (f"calibrated by this campaign from pymunk: {_e(cal.get('episodes'))} episodes "
                 "per calibration controller (Braitenberg, light following and stop alone, "
                 "light following then Braitenberg, the manual FSM; stop a fifth of them), seed "
                 f"{_e(cal.get('seed'))}"
                 + (f", in {cal['wall_seconds']:.0f} s" if isinstance(cal.get("wall_seconds"),
                                                                      (int, float)) else ""))
    elif isinstance(cal, Mapping) and cal.get("source") == "logs":
        logs = ", ".join(str(x) for x in cal.get("logs") or [])
        where = (f"calibrated by this campaign from the log(s) {_e(logs)}"
                 + (f" on the arena {_e(cal.get('arena'))}" if cal.get("arena") else ""))
    elif params_file:
        where = f"the parameter file given to the campaign, <code>{_e(params_file)}</code>"
    else:
        where = "no parameter file: the analytic prior"
    text = f"<p>The campaign designed (A3, A3x) and verified on {what}; {where}"
    if isinstance(cal, Mapping):
        text += f" (model asked: {_e(cal.get('model'))}; written as {layout.CALIBRATION})"
    text += ".</p>"
    fallbacks = (cal or {}).get("fallbacks") if isinstance(cal, Mapping) else None
    if fallbacks:
        text += ("<p class=note>Where the logs could not support a rate-model estimate, Table "
                 "IV's was taken (<code>--fallback</code>): " + _e("; ".join(fallbacks)) + ".</p>")
    return text


def _validation_words(data: CampaignData) -> str:
    v = data.validation
    if not v:
        return ""
    n, episodes = v.get("fsms"), v.get("episodes")
    prior = v.get("table_v") or {}
    n_random = n - 4 if isinstance(n, int) else "?"
    return (f"<p id='validation-words'>Validation on a panel of {_e(n)} FSMs (the manual FSM, "
            f"the three single-behaviour ones and {_e(n_random)} random ones), each over "
            f"{_e(episodes)} pymunk episodes: the calibrated model's exact cost ranks them as "
            f"pymunk does with Spearman &rho; = <b>{_num(v.get('spearman'))}</b> (the paper's "
            f"Table V prior: {_num(prior.get('spearman'))}); the mean absolute error is "
            f"<b>{_num(v.get('mae'))}</b> (prior: {_num(prior.get('mae'))}), against a noise "
            f"floor of {_num(v.get('mae_noise_floor'))}, the error an exact model would still "
            f"show against means of {_e(episodes)} episodes.</p>")


def _gap_table(data: CampaignData) -> str:
    fsms = (data.fidelity or {}).get("fsms") or []
    if not fsms:
        return ""
    rows = []
    for e in fsms:
        lo, hi = (list(e.get("sim_interval") or []) + [None, None])[:2]
        inside = e.get("within_interval")
        mark = ("—" if inside is None else "<span class=yes>yes</span>" if inside
                else "<span class=no>no</span>")
        top = e.get("top") or []
        rows.append(
            f"<tr data-fsm='{_e(e['label'])}'><td class=name>{_e(figures.fidelity_label(e['label']))}"
            f"</td><td data-key=micro_cost>{_num(e.get('micro_cost'))}</td>"
            f"<td>{_num(e.get('micro_cost_table_v'))}</td>"
            f"<td data-key=sim_mean>{_num(e.get('sim_mean'))} [{_num(lo)}, {_num(hi)}] "
            f"({_e(e.get('episodes'))} ep.)</td>"
            f"<td data-key=gap>{_num(e.get('gap'), '+.3f')}</td><td>{mark}</td>"
            f"<td class=name>{'<br>'.join(_e(x) for x in top[:2]) or '—'}</td></tr>")
    gap = (data.fidelity or {}).get("mean_absolute_gap")
    return ("<table id='fidelity-table'><tr><th class=name>FSM</th><th>predicted cost "
            "(microscopic, this file)</th><th>predicted by Table V's prior</th><th>pymunk mean "
            "[95 %]</th><th>gap (micro − pymunk)</th><th>prediction inside pymunk's interval?"
            "</th><th class=name>largest terms of the gap</th></tr>" + "".join(rows)
            + "</table><p class=note>The pymunk side is the re-evaluation of Fig. 4 (the full "
            "vector, the same episodes). The gap is split exactly over cells (behaviour, floor, "
            "black seen): an <i>occupancy</i> term where the chain spends another share of the "
            "time there than pymunk does, a <i>step cost</i> term where one step there costs "
            "differently (<code>calibrate.explain</code>)."
            + (f" Mean absolute gap over these FSMs: {_num(gap)}." if gap is not None else "")
            + "</p>")


def fidelity_section(data: CampaignData) -> str:
    """Model fidelity: the model used and its origin, the validation scatter, the time curves of
    the manual FSM and each winner on both levels, and each winner's predicted cost against its
    pymunk cost (the reality gap between the levels, Sec. V of the paper)."""
    out = ['<h2 id="fidelity">Model fidelity: the microscopic model against pymunk</h2>',
           _model_words(data)]
    scatter = figures.calibration_scatter(data)
    out.append(_validation_words(data))
    out.append(figure_block(
        "fig-calibration", scatter,
        "Calibration validation: for each FSM of the validation panel, the microscopic model's "
        "exact expected cost (filled: the campaign's parameter file; hollow: the paper's "
        "Table V prior) against the pymunk mean cost with its 95 % interval; points on the "
        "dashed diagonal are predicted exactly.",
        f"{layout.CALIBRATION_VALIDATION} is missing (no validation was run; `pfsm run` runs "
        "one)"))
    out.append(figure_block(
        "fig-fidelity", figures.fidelity_curves(data),
        "Time curves of the manual FSM and each approach's best FSM on both levels: the "
        "probability that black floor was seen by time t, that the task was done (white zone "
        "after black) by t, and the cost accumulated by t (divided by the horizon's steps, so "
        "it ends at the mean cost of eq. 1); solid: the microscopic model, exact; dashed: the "
        "mean over pymunk's re-evaluation episodes.",
        f"{layout.FIDELITY} is missing (no explanation was run; `pfsm run` runs them)"))
    out.append(_gap_table(data))
    return "".join(out)


def _pfsm_diagrams(params: Any) -> str:
    """Perceptual PFSM pictures when pfsm.render.chain can draw them (a table is shown anyway)."""
    if shutil.which("dot") is None:
        return ""
    from pfsm.render.chain import pfsm_graph

    parts = []
    for kind in ("floor", "collision"):
        pair = []
        for b in ("BB", "LF"):
            try:
                g = pfsm_graph(kind, b, params=params)
                svg = figures.strip_svg_preamble(g.pipe(format="svg").decode("utf-8"))
            except Exception as exc:  # drawing is a nicety; the table above holds the numbers
                return f"<p class=note>PFSM diagrams could not be drawn: {_e(exc)}</p>"
            svg = re.sub(r'\bid="', f'id="pfsm-{kind}-{b}-', svg)
            pair.append(figure_block(f"pfsm-{kind}-{b}", svg,
                                f"The {kind} PFSM under {b}: per-step probabilities and their "
                                "sources; dashed edges have probability 0.", ""))
        # The floor PFSMs are small enough to stand side by side; the collision ones are not.
        if kind == "floor":
            parts.append('<div class="controller"><div>' + "</div><div>".join(pair) + "</div></div>")
        else:
            parts.extend(pair)
    return ("<h3>The perceptual PFSMs (Fig. 3) with these probabilities</h3>"
            "<p class=note>Stop (SP) does not move, so no perceptual state changes under it "
            "(Table IV, note i); its PFSMs are not drawn.</p>" + "".join(parts))


def provenance_section(data: CampaignData) -> str:
    """Command, seeds, scenario, parameter file, versions and dates."""
    c = data.campaign
    rows = []

    def row(k: str, v: Any) -> None:
        rows.append(f"<tr><td class=name>{_e(k)}</td><td class=name>{v}</td></tr>")

    cmd = c.get("command")
    if isinstance(cmd, list):
        cmd = shlex.join(str(x) for x in cmd)
    row("command", f"<code>{_e(cmd or '—')}</code>")
    row("campaign directory", f"<code>{_e(data.root.resolve())}</code>")
    row("preset", _e(c.get("preset", "—")))
    row("repetitions", _e(c.get("repetitions", "—")))
    row("re-evaluation episodes (Fig. 4)", _e(c.get("reeval_episodes", "—")))
    row("fixed-layout episodes (Fig. 5)", _e(c.get("fixed_layout_episodes", "—")))
    row("root seed", _e(c.get("seed", "—")))
    seeds = c.get("seeds") or {}
    if seeds:
        row("seeds per repetition", "<br>".join(
            f"{_e(a)}: {_e(', '.join(str(s) for s in v))}" for a, v in seeds.items()))
    pfile = c.get("params_file")
    if pfile:
        pfile = f"{pfile}" + (f" (copy in {layout.CALIBRATION})" if data.calibration is not None else "")
    elif data.calibration is not None:
        pfile = f"{layout.CALIBRATION} ({layout.CAMPAIGN} names no path)"
    row("parameter file", _e(pfile or "none (analytic prior)"))
    scen = c.get("scenario")
    if isinstance(scen, Mapping) and scen:
        row("scenario", "<br>".join(f"{_e(k)} = {_e(v)}" for k, v in scen.items()))
    else:
        row("scenario", "not recorded")
    versions = dict(c.get("versions") or {})
    row("package versions (campaign)", _e(", ".join(f"{k} {v}" for k, v in versions.items()) or "—"))
    row("started", _e(c.get("started", "—")))
    row("finished", _e(c.get("finished") or "not finished"))
    import matplotlib

    import pfsm

    now = utc_now()
    row("report written", _e(f"{now} by pfsm {pfsm.__version__} (Python {platform.python_version()}, "
                            f"numpy {np.__version__}, matplotlib {matplotlib.__version__})"))
    return f'<h2 id="provenance">Provenance</h2><table id="provenance-table">{"".join(rows)}</table>'
