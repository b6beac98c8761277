"""The report's figures (the paper's Figs. 4-7, trajectories, model fidelity) as inline SVG text.

Every function takes what it draws from a :class:`reports.load.CampaignData` and returns the SVG
markup (XML prolog, doctype and metadata stripped, ready to inline), or None when the data it
needs is absent.  matplotlib runs on the Agg backend: no display is ever needed.
"""

from __future__ import annotations

__all__ = [
    "APPROACH_COLORS",
    "VARIANT_COLORS",
    "LEVEL_COLORS",
    "svg_text",
    "fig4_reeval",
    "fig5_fixed_layout",
    "learning_curve",
    "fig6_learning_curves",
    "fig7_wall_time",
    "trajectory_figure",
    "calibration_scatter",
    "fidelity_curves",
    "fidelity_label",
]

import io
import re
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from reports.load import CampaignData, RunData
from synth import layout
from synth.layout import REFERENCE

APPROACH_COLORS = {"A1": "#d62728", "A2": "#9467bd", "A3": "#2ca02c", "A3x": "#17becf",
                   "A4": "#bcbd22", REFERENCE: "#444444"}
#: Fig. 4's colours: discrete part only (blue) and full vector (orange), as in the paper.
VARIANT_COLORS = {"discrete": "#1f77b4", "full": "#ff7f0e"}
LEVEL_COLORS = {"micro-exact": "#2ca02c", "micro-mc": "#98df8a", "submicro": "#ff7f0e"}
_VARIANT_LABELS = {"discrete": "discrete part only (continuous part at its default)",
                   "full": "full vector"}
_MAX_PATH_POINTS = 1500
_FALLBACK = ("#8c564b", "#e377c2", "#bcbd22", "#7f7f7f")


def _color(approach: str, i: int = 0) -> str:
    return APPROACH_COLORS.get(approach, _FALLBACK[i % len(_FALLBACK)])


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # no display: reports are written on headless machines
    import matplotlib.pyplot as plt

    return plt


def svg_text(fig: Any, salt: str) -> str:
    """``fig`` as SVG markup to inline in HTML; ``salt`` keeps its element ids unique and stable."""
    plt = _pyplot()
    import matplotlib

    buf = io.StringIO()
    with matplotlib.rc_context({"svg.hashsalt": salt, "svg.fonttype": "none"}):
        fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    return strip_svg_preamble(buf.getvalue())


def strip_svg_preamble(svg: str) -> str:
    """Drop the XML prolog, doctype, comments and metadata (none of it belongs inside HTML)."""
    svg = re.sub(r"<\?xml[^>]*\?>", "", svg)
    svg = re.sub(r"<!DOCTYPE[^>]*>", "", svg, flags=re.S)
    svg = re.sub(r"<!--.*?-->", "", svg, flags=re.S)
    svg = re.sub(r"<metadata>.*?</metadata>", "", svg, flags=re.S)
    return svg.strip()


def _style(ax: Any) -> None:
    ax.grid(True, axis="y", color="#dddddd", linewidth=0.8)
    ax.set_axisbelow(True)
    for s in ("top", "right"):
        ax.spines[s].set_visible(False)


# --------------------------------------------------------------------------- Fig. 4


def fig4_reeval(data: CampaignData, approaches: Sequence[str]) -> str | None:
    """Fig. 4: re-evaluated costs per approach, discrete part only (blue) beside full (orange).

    Every episode of every repetition is one sample of its box; the manual FSM is drawn the same
    way and its median as a dashed reference line across the plot.
    """
    t = data.reeval
    if t is None or t.empty:
        return None
    plt = _pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    names = [a for a in [*approaches, REFERENCE] if a in set(t["approach"].astype(str))]
    fig, ax = plt.subplots(figsize=(9, 4.6))
    width = 0.36
    for i, a in enumerate(names):
        for off, variant in ((-width / 2 - 0.02, "discrete"), (width / 2 + 0.02, "full")):
            sel = t[(t["approach"].astype(str) == a) & (t["variant"].astype(str) == variant)]
            c = sel["cost"].to_numpy(dtype=float)
            c = c[np.isfinite(c)]
            if not c.size:
                continue
            ax.boxplot([c], positions=[i + off], widths=width, patch_artist=True,
                       boxprops={"facecolor": VARIANT_COLORS[variant], "alpha": 0.85},
                       medianprops={"color": "black", "linewidth": 1.6},
                       flierprops={"marker": ".", "markersize": 4,
                                   "markerfacecolor": VARIANT_COLORS[variant]})
    handles = [Patch(facecolor=VARIANT_COLORS[v], label=_VARIANT_LABELS[v]) for v in VARIANT_COLORS]
    manual = t[(t["approach"].astype(str) == REFERENCE) & (t["variant"].astype(str) == "full")]
    if len(manual):
        m = float(np.nanmedian(manual["cost"].to_numpy(dtype=float)))
        ax.axhline(m, color=APPROACH_COLORS[REFERENCE], linestyle="--", linewidth=1.2)
        handles.append(Line2D([], [], color=APPROACH_COLORS[REFERENCE], linestyle="--",
                              label=f"manual FSM, median full cost ({m:.3f})"))
    counts = []
    for a in names:
        sel = t[(t["approach"].astype(str) == a) & (t["variant"].astype(str) == "full")]
        reps = sel["repetition"].nunique()
        counts.append(f"{a}\n{reps} run{'s' if reps != 1 else ''}, {len(sel)} ep.")
    ax.set_xticks(range(len(names)), counts)
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylabel("re-evaluated cost (eq. 1, lower is better)")
    ax.set_title("Fig. 4 — final candidates re-evaluated in the submicroscopic model (pymunk)")
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
              fontsize=9)
    _style(ax)
    return svg_text(fig, "fig4")


# --------------------------------------------------------------------------- Fig. 5


def fig5_fixed_layout(data: CampaignData, approaches: Sequence[str]) -> str | None:
    """Fig. 5: the best candidate of each approach (and the manual FSM) on one fixed layout."""
    t = data.fixed_layout
    if t is None or t.empty:
        return None
    plt = _pyplot()
    from matplotlib.patches import Patch

    names = [a for a in [*approaches, REFERENCE] if a in set(t["approach"].astype(str))]
    fig, ax = plt.subplots(figsize=(9, 4.2))
    rng = np.random.default_rng(0)  # jitter of the dots only; fixed so the picture is stable
    for i, a in enumerate(names):
        c = t[t["approach"].astype(str) == a]["cost"].to_numpy(dtype=float)
        c = c[np.isfinite(c)]
        color = APPROACH_COLORS[REFERENCE] if a == REFERENCE else VARIANT_COLORS["full"]
        ax.boxplot([c], positions=[i], widths=0.5, patch_artist=True,
                   boxprops={"facecolor": color, "alpha": 0.75},
                   medianprops={"color": "black", "linewidth": 1.6}, showfliers=False)
        ax.scatter(i + rng.uniform(-0.18, 0.18, c.size), c, s=7, color="black", alpha=0.45,
                   zorder=3)
    ax.set_xticks(range(len(names)),
                  [f"{a}\n{(t['approach'].astype(str) == a).sum()} ep." for a in names])
    ax.set_xlim(-0.6, len(names) - 0.4)
    ax.set_ylabel("cost (eq. 1, lower is better)")
    ax.set_title("Fig. 5 — best candidates on the fixed layout and start (pymunk)")
    ax.legend(handles=[Patch(facecolor=VARIANT_COLORS["full"], alpha=0.75,
                             label="best candidate of the approach"),
                       Patch(facecolor=APPROACH_COLORS[REFERENCE], alpha=0.75, label="manual FSM"),
                       plt.Line2D([], [], marker="o", color="black", alpha=0.45, linestyle="",
                                  markersize=3, label="one episode")],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False, fontsize=9)
    _style(ax)
    return svg_text(fig, "fig5")


# --------------------------------------------------------------------------- Fig. 6


def _run_curve(run: RunData) -> tuple[np.ndarray, np.ndarray, float | None] | None:
    """(x, best cost, end of the first stage) of one run's history, x in submicro-equivalents."""
    h = run.history
    if h is None or h.empty:
        return None
    h = h.dropna(subset=["evaluations_submicro_equiv", "best_cost"])
    if h.empty:
        return None
    x = h["evaluations_submicro_equiv"].to_numpy(dtype=float)
    y = h["best_cost"].to_numpy(dtype=float)
    stages = h["stage"].astype(str).to_numpy()
    change = None
    later = np.nonzero(stages != stages[0])[0]
    if later.size:
        # The first stage ends at its last iteration's count: that is where the dotted line goes.
        change = float(x[later[0] - 1]) if later[0] > 0 else float(x[later[0]])
    order = np.argsort(x, kind="stable")
    return x[order], y[order], change


def learning_curve(runs: Sequence[RunData], grid: np.ndarray) -> dict[str, Any] | None:
    """Median and interquartile band over runs of the best-so-far cost on ``grid``.

    Each run's curve is a step function (its best cost after each iteration), held after its last
    iteration; before a run's first iteration it has no value.

    Returns
    -------
    dict or None
        ``median, q1, q3`` (arrays of ``grid``'s shape, NaN where no run has a value),
        ``stage_change`` (median over runs of the end of the first stage, or None) and ``runs``.
    """
    curves = [c for c in (_run_curve(r) for r in runs) if c is not None]
    if not curves:
        return None
    values = np.full((len(curves), grid.size), np.nan)
    for k, (x, y, _) in enumerate(curves):
        idx = np.searchsorted(x, grid, side="right") - 1
        ok = idx >= 0
        values[k, ok] = y[idx[ok]]
    have = np.isfinite(values).any(axis=0)
    median = np.full(grid.size, np.nan)
    q1 = median.copy()
    q3 = median.copy()
    if have.any():
        median[have] = np.nanmedian(values[:, have], axis=0)
        q1[have] = np.nanquantile(values[:, have], 0.25, axis=0)
        q3[have] = np.nanquantile(values[:, have], 0.75, axis=0)
    changes = [c for _, _, c in curves if c is not None]
    return {"median": median, "q1": q1, "q3": q3,
            "stage_change": float(np.median(changes)) if changes else None, "runs": len(curves)}


def fig6_learning_curves(data: CampaignData, approaches: Sequence[str]) -> str | None:
    """Fig. 6: best-so-far cost against submicroscopic-equivalent evaluations, median over
    repetitions with an interquartile band; dotted lines mark the change of stage."""
    xmax = 0.0
    for r in data.runs:
        c = _run_curve(r)
        if c is not None:
            xmax = max(xmax, float(c[0][-1]))
    if xmax <= 0:
        return None
    plt = _pyplot()
    from matplotlib.lines import Line2D

    grid = np.linspace(0.0, xmax, 400)
    fig, ax = plt.subplots(figsize=(9, 4.6))
    handles = []
    for i, a in enumerate(approaches):
        lc = learning_curve(data.runs_of(a), grid)
        if lc is None:
            continue
        col = _color(a, i)
        ax.fill_between(grid, lc["q1"], lc["q3"], color=col, alpha=0.2, linewidth=0, step="post")
        ax.step(grid, lc["median"], where="post", color=col, linewidth=2)
        handles.append(Line2D([], [], color=col, linewidth=2,
                              label=f"{a}: median of {lc['runs']} run{'s' if lc['runs'] != 1 else ''}"))
        if lc["stage_change"] is not None:
            ax.axvline(lc["stage_change"], color=col, linestyle=":", linewidth=1.8)
            handles.append(Line2D([], [], color=col, linestyle=":", linewidth=1.8,
                                  label=f"{a}: change of stage"))
    if not handles:
        plt.close(fig)
        return None
    from matplotlib.patches import Patch

    handles.append(Patch(facecolor="#888888", alpha=0.25, label="interquartile range over runs"))
    ax.set_xlabel("submicroscopic-equivalent evaluations (microscopic ones converted by wall time)")
    ax.set_ylabel("best cost so far (as the optimiser saw it)")
    ax.set_title("Fig. 6 — learning curves")
    ax.set_xlim(0, xmax)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
              fontsize=9)
    _style(ax)
    return svg_text(fig, "fig6")


# --------------------------------------------------------------------------- Fig. 7


def stage_times(runs: Sequence[RunData]) -> list[dict[str, Any]]:
    """Median wall seconds per stage over the finished runs, in stage order (from their results)."""
    per: dict[tuple[int, str, str], list[float]] = {}
    for r in runs:
        if not r.finished:
            continue
        for k, s in enumerate(r.result.get("stages") or []):
            key = (k, str(s.get("name", f"stage {k + 1}")), str(s.get("level", "")))
            per.setdefault(key, []).append(float(s.get("wall_seconds", np.nan)))
    return [{"index": k, "name": name, "level": level, "wall_seconds": float(np.nanmedian(v)),
             "runs": len(v)} for (k, name, level), v in sorted(per.items())]


def fig7_wall_time(data: CampaignData, approaches: Sequence[str]) -> str | None:
    """Fig. 7: wall time per stage per approach (median over finished runs), stacked, minutes."""
    rows = [(a, stage_times(data.runs_of(a))) for a in approaches]
    rows = [(a, st) for a, st in rows if st]
    if not rows:
        return None
    plt = _pyplot()
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(9, 4.2))
    hatches = ("", "//", "..", "xx")
    seen: dict[tuple[str, int], Patch] = {}
    top = 0.0
    for i, (_, st) in enumerate(rows):
        bottom = 0.0
        for s in st:
            minutes = s["wall_seconds"] / 60.0
            col = LEVEL_COLORS.get(s["level"], "#7f7f7f")
            hatch = hatches[s["index"] % len(hatches)]
            ax.bar(i, minutes, bottom=bottom, color=col, hatch=hatch, edgecolor="white",
                   width=0.6)
            key = (s["level"], s["index"])
            if key not in seen:
                seen[key] = Patch(facecolor=col, hatch=hatch, edgecolor="white",
                                  label=f"stage {s['index'] + 1} on level {s['level'] or '?'}")
            bottom += minutes
        ax.text(i, bottom, f"{bottom:.1f} min", ha="center", va="bottom", fontsize=9)
        top = max(top, bottom)
    ax.set_xticks(range(len(rows)),
                  [f"{a}\n{max(s['runs'] for s in st)} run(s)" for a, st in rows])
    ax.set_xlim(-0.6, len(rows) - 0.4)
    ax.set_ylim(0, top * 1.15 if top > 0 else 1)
    ax.set_ylabel("wall time per run (minutes, median)")
    ax.set_title("Fig. 7 — wall-clock time per synthesis stage")
    ax.legend(handles=list(seen.values()), loc="upper left", bbox_to_anchor=(1.01, 1.0),
              frameon=False, fontsize=9)
    _style(ax)
    return svg_text(fig, "fig7")


# --------------------------------------------------------------------------- trajectories


def _behavior_id(value: Any) -> int | None:
    from pfsm.grammar import BEHAVIORS

    try:
        return int(value)
    except (TypeError, ValueError):
        try:
            return BEHAVIORS.by_short(str(value)).id
        except KeyError:
            return None


def trajectory_figure(arena_json: Mapping[str, Any], trajectory: Any, *, title: str,
                      salt: str) -> str:
    """One trajectory over the fixed layout: floor patches, obstacles, path coloured by behaviour.

    Parameters
    ----------
    arena_json : the fixed layout's arena (:data:`synth.layout.FIXED_LAYOUT_ARENA`: the arena
        JSON of :meth:`pfsm.arena.Arena.to_dict` with ``start``).
    trajectory : table with columns ``t, x, y, theta, behavior, fsm_state``.
    """
    from pfsm.arena import Arena
    from pfsm.grammar import BEHAVIORS
    from pfsm.render.fsm import BEHAVIOR_COLORS

    arena = Arena.from_dict(arena_json, source=layout.FIXED_LAYOUT_ARENA)
    plt = _pyplot()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle, Patch, Rectangle, Wedge

    fig, ax = plt.subplots(figsize=(6.4, 7.0))
    ax.add_patch(Rectangle((0, 0), arena.width, arena.height, facecolor="#c8c8c8",
                           edgecolor="none"))
    w = arena.white_zone
    # The white zone is the part of its disc inside the arena (a quarter disc at the corner).
    white = Wedge((w.x, w.y), w.r, 0, 360, facecolor="white", edgecolor="#999999")
    ax.add_patch(white)
    white.set_clip_path(Rectangle((0, 0), arena.width, arena.height, transform=ax.transData))
    for d in arena.black_patches:
        ax.add_patch(Circle((d.x, d.y), d.r, facecolor="#202020", edgecolor="none"))
    for d in arena.obstacles:
        ax.add_patch(Circle((d.x, d.y), d.r, facecolor="#8b5a2b", edgecolor="black"))
    ax.add_patch(Rectangle((0, 0), arena.width, arena.height, facecolor="none",
                           edgecolor="black", linewidth=2.5))  # the walls
    x = trajectory["x"].to_numpy(dtype=float)
    y = trajectory["y"].to_numpy(dtype=float)
    beh = [_behavior_id(b) for b in trajectory["behavior"]]
    if x.size > _MAX_PATH_POINTS:
        # Thin a long episode (a 120 s pymunk run has 3750 samples) to keep the page light, but
        # keep every sample where the behaviour changes and the last one.
        step = int(np.ceil(x.size / _MAX_PATH_POINTS))
        keep = np.zeros(x.size, dtype=bool)
        keep[::step] = True
        keep[-1] = True
        changes = np.nonzero([beh[i] != beh[i - 1] for i in range(1, len(beh))])[0]
        keep[changes] = keep[changes + 1] = True
        x, y = x[keep], y[keep]
        beh = [b for b, k in zip(beh, keep) if k]
    # One path per behaviour, its stretches separated by NaN breaks (not one element per
    # sample or per stretch): the SVG stays small even when the FSM switches often.  Each
    # stretch ends on the next one's first point, so the path has no gaps.
    pieces: dict[int | None, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    first = 0
    for i in range(1, x.size + 1):
        if i == x.size or beh[i] != beh[first]:
            stop = min(i + 1, x.size)
            xs, ys = pieces.setdefault(beh[first], ([], []))
            xs += [x[first:stop], np.array([np.nan])]
            ys += [y[first:stop], np.array([np.nan])]
            first = i
    for b, (xs, ys) in pieces.items():
        ax.plot(np.concatenate(xs), np.concatenate(ys), color=BEHAVIOR_COLORS.get(b, "#000000"),
                linewidth=2.2, solid_capstyle="round")
    start = arena_json.get("start") or ({"x": x[0], "y": y[0]} if x.size else None)
    handles = [Patch(facecolor="#c8c8c8", edgecolor="black", label="grey floor"),
               Patch(facecolor="#202020", label="black patch"),
               Patch(facecolor="white", edgecolor="#999999", label="white zone"),
               Patch(facecolor="#8b5a2b", edgecolor="black", label="obstacle")]
    if start:
        ax.plot(start["x"], start["y"], marker="o", color="black", markersize=8, markerfacecolor="none",
                markeredgewidth=2)
        handles.append(Line2D([], [], marker="o", color="black", markerfacecolor="none",
                              linestyle="", markeredgewidth=2, label="start"))
    if x.size:
        ax.plot(x[-1], y[-1], marker="X", color="black", markersize=8)
        handles.append(Line2D([], [], marker="X", color="black", linestyle="", label="end"))
    lx, ly = arena.light
    ax.plot(lx, ly, marker="*", color="#f0c000", markersize=16, markeredgecolor="black")
    handles.append(Line2D([], [], marker="*", color="#f0c000", markeredgecolor="black",
                          linestyle="", markersize=12, label="light"))
    for b in sorted({b for b in beh if b is not None}):  # only the behaviours that ran
        handles.append(Line2D([], [], color=BEHAVIOR_COLORS.get(b, "#000000"), linewidth=2.2,
                              label=f"path while {BEHAVIORS[b].short} runs"))
    pad = 0.05
    ax.set_xlim(-pad, max(arena.width, lx) + pad)
    ax.set_ylim(-pad, max(arena.height, ly) + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    duration = float(trajectory["t"].iloc[-1]) if len(trajectory) else 0.0
    ax.set_title(f"{title} ({duration:.0f} s)", fontsize=12)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.09), frameon=False,
              fontsize=10, ncol=3, columnspacing=1.2)
    return svg_text(fig, salt)


# --------------------------------------------------------------------------- calibration


def _agreement(micro: np.ndarray, sim: np.ndarray) -> tuple[float, float]:
    """(Spearman, MAE) of two cost columns over their finite rows (NaN when undefined)."""
    ok = np.isfinite(micro) & np.isfinite(sim)
    if ok.sum() < 2:
        return float("nan"), float("nan")
    mae = float(np.mean(np.abs(micro[ok] - sim[ok])))
    if np.ptp(micro[ok]) == 0 or np.ptp(sim[ok]) == 0:
        return float("nan"), mae
    from scipy import stats

    return float(stats.spearmanr(micro[ok], sim[ok]).statistic), mae


def calibration_scatter(data: CampaignData) -> str | None:
    """Predicted (microscopic) against measured (submicroscopic, 95 % interval) cost per FSM.

    With the main job's table (a ``micro_cost_table_v`` column) the paper's Table V prior is
    drawn beside the calibrated model, hollow, at the same pymunk means.
    """
    t = data.calibration_validation
    if t is None or t.empty:
        return None
    plt = _pyplot()
    from matplotlib.lines import Line2D

    mx = t["micro_cost"].to_numpy(dtype=float)
    sy = t["submicro_mean"].to_numpy(dtype=float)
    lo = t["submicro_low"].to_numpy(dtype=float)
    hi = t["submicro_high"].to_numpy(dtype=float)
    yerr = [np.clip(np.nan_to_num(sy - lo), 0, None), np.clip(np.nan_to_num(hi - sy), 0, None)]
    fig, ax = plt.subplots(figsize=(6.2, 5.0))
    rho, mae = _agreement(mx, sy)
    ax.errorbar(mx, sy, yerr=yerr, fmt="o", color="#1f77b4", ecolor="#1f77b4", alpha=0.8,
                capsize=3, label=f"calibrated model (Spearman {rho:.2f}, MAE {mae:.3f}); "
                                 "bars: 95 % interval")
    shown = [mx, lo, hi]
    if "micro_cost_table_v" in t.columns:
        px = _numeric(t["micro_cost_table_v"])
        rho_p, mae_p = _agreement(px, sy)
        ax.plot(px, sy, "o", mfc="none", color="#ff7f0e", alpha=0.8,
                label=f"Table V prior (Spearman {rho_p:.2f}, MAE {mae_p:.3f})")
        shown.append(px)
    both = np.concatenate(shown)
    both = both[np.isfinite(both)]
    a, b = (float(both.min()), float(both.max())) if both.size else (0.0, 1.0)
    span = (b - a) or 1.0
    a, b = a - 0.05 * span, b + 0.05 * span
    if np.all(np.concatenate([mx, sy])[np.isfinite(np.concatenate([mx, sy]))] >= 0):
        a = max(a, 0.0)  # eq. 1 is never negative: an interval reaching below 0 is cut there
    ax.plot([a, b], [a, b], color="black", linestyle="--", linewidth=1)
    ax.set_xlim(a, b)
    ax.set_ylim(a, b)
    ax.set_aspect("equal")
    ax.set_xlabel("microscopic model: exact expected cost")
    ax.set_ylabel("submicroscopic model (pymunk): mean cost")
    ax.set_title(f"Calibration validation: {len(t)} FSMs", fontsize=11)
    # Below the axes: inside, it would cover the points that lie along the diagonal.
    ax.legend(handles=[*ax.get_legend_handles_labels()[0],
                       Line2D([], [], color="black", linestyle="--", label="perfect prediction")],
              loc="upper center", bbox_to_anchor=(0.5, -0.13), fontsize=9, frameon=False)
    _style(ax)
    return svg_text(fig, "calibration")


def _numeric(column: Any) -> np.ndarray:
    """A table column as floats (unparsable cells as NaN)."""
    import pandas as pd

    return pd.to_numeric(column, errors="coerce").to_numpy(dtype=float)


def fidelity_label(label: str) -> str:
    """``manual FSM (Fig. 2)`` or ``best of A3x``: a row of the model-fidelity figure and table."""
    return "manual FSM (Fig. 2)" if label == REFERENCE else f"best of {label}"


_CURVES = (("black_seen", "P(black seen by t)", True), ("done", "P(done by t)", True),
           ("cumulative_cost", "cumulative cost by t", False))


def fidelity_curves(data: CampaignData) -> str | None:
    """The three time curves of each explained FSM, micro (solid) against pymunk (dashed).

    Small multiples from :data:`synth.layout.FIDELITY`: one row per FSM (the manual FSM, then
    each approach's best), columns ``P(black seen by t)``, ``P(done by t)`` and the cumulative
    cost by ``t`` (divided by the horizon's steps, so it ends at the mean cost).
    """
    fid = data.fidelity
    rows = [e for e in (fid or {}).get("fsms", []) if e.get("times_s")]
    if not rows:
        return None
    plt = _pyplot()
    from matplotlib.lines import Line2D

    micro_c, sim_c = LEVEL_COLORS["micro-exact"], LEVEL_COLORS["submicro"]
    fig, axes = plt.subplots(len(rows), 3, figsize=(10, 2.2 * len(rows) + 0.9), squeeze=False,
                             sharex=True)
    top = max([float(np.nanmax(np.asarray(e[side]["cumulative_cost"], dtype=float)))
               for e in rows for side in ("micro", "sim")] + [0.0])
    for r, e in enumerate(rows):
        t = np.asarray(e["times_s"], dtype=float)
        for c, (key, title, probability) in enumerate(_CURVES):
            ax = axes[r, c]
            for side, color, style in (("micro", micro_c, "-"), ("sim", sim_c, "--")):
                y = np.asarray(e[side][key], dtype=float)
                ax.plot(t, y, color=color, linestyle=style, linewidth=1.8)
            ax.set_xlim(0, t[-1] if t.size else 1)
            ax.set_ylim(0, 1.02 if probability else max(top * 1.08, 1e-3))
            if r == 0:
                ax.set_title(title, fontsize=10)
            if c == 0:
                ax.set_ylabel(fidelity_label(e["label"]), fontsize=9)
            if r == len(rows) - 1:
                ax.set_xlabel("time (s)", fontsize=9)
            ax.tick_params(labelsize=8)
            _style(ax)
        gap = e.get("gap")
        axes[r, 2].text(0.02, 0.95, f"micro {_fmt(e.get('micro_cost'))} vs pymunk "
                        f"{_fmt(e.get('sim_mean'))}" + ("" if gap is None else f", gap {gap:+.3f}"),
                        transform=axes[r, 2].transAxes, fontsize=8, va="top")
    episodes = (fid or {}).get("episodes", "?")
    fig.legend(handles=[Line2D([], [], color=micro_c, linewidth=1.8,
                               label="microscopic model (exact)"),
                        Line2D([], [], color=sim_c, linestyle="--", linewidth=1.8,
                               label=f"pymunk (mean of {episodes} re-evaluation episodes)")],
               loc="upper center", ncol=2, frameon=False, fontsize=9, bbox_to_anchor=(0.5, 1.0))
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / (2.2 * len(rows) + 0.9)))
    return svg_text(fig, "fidelity")


def _fmt(x: Any) -> str:
    return "—" if x is None else f"{float(x):.3f}"
