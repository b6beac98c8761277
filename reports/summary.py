"""The numbers of the report: per-approach summary, the manual reference and the verdict.

Everything here is computed from a :class:`reports.load.CampaignData`; figures and HTML only
present it.  Costs are eq. 1 costs (lower is better).
"""

from __future__ import annotations

__all__ = [
    "PAPER_SAVINGS_PCT",
    "Interval",
    "ApproachSummary",
    "CampaignSummary",
    "median_interval",
    "summarize",
]

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from reports.load import CampaignData
from synth.layout import REFERENCE

#: The paper's headline savings in computational cost against A1 (Sec. IV-B): A2 ~25 %, A3 ~75 %.
PAPER_SAVINGS_PCT: Mapping[str, float] = {"A2": 25.0, "A3": 75.0}
_LEVEL_ORDER = ("micro-exact", "micro-mc", "submicro")


@dataclass(frozen=True)
class Interval:
    """A distribution-free 95 % interval for a median: order statistics ``x_(j) .. x_(n-j+1)``.

    ``exact`` is False when ``n`` is too small for a 95 % interval (n < 6); the interval is then
    the sample's range, which covers the median with less than 95 %.
    """

    low: float
    high: float
    n: int
    confidence: float
    exact: bool


def median_interval(samples: Sequence[float], confidence: float = 0.95) -> Interval:
    """95 % confidence interval of the median by the binomial order-statistic rule.

    For ``n`` sorted samples the interval ``[x_(j), x_(n-j+1)]`` covers the true median with
    probability ``1 - 2 P(B <= j - 1)``, ``B ~ Binomial(n, 1/2)``; ``j`` is the largest rank that
    keeps this at or above ``confidence``.  No resampling, so the report is deterministic.
    """
    from scipy.stats import binom

    x = np.sort(np.asarray([s for s in samples if np.isfinite(s)], dtype=float))
    n = len(x)
    if n == 0:
        return Interval(math.nan, math.nan, 0, confidence, False)
    alpha = (1.0 - confidence) / 2.0
    j = 0
    while j + 1 <= n // 2 and binom.cdf(j, n, 0.5) <= alpha:
        j += 1
    if j == 0:
        return Interval(float(x[0]), float(x[-1]), n, float(1 - 2 * 0.5**n), False)
    cover = 1.0 - 2.0 * binom.cdf(j - 1, n, 0.5)
    return Interval(float(x[j - 1]), float(x[n - j]), n, float(cover), True)


@dataclass(frozen=True)
class ApproachSummary:
    """One row of the summary table.

    Attributes
    ----------
    approach : ``A1``, ``A2``, ``A3``, ``A3x`` or ``manual``.
    repetitions_finished, repetitions_found, repetitions_planned : runs with a result file, run
        directories, and the campaign's ``repetitions``.
    full_median, full_q1, full_q3, full_n : median and quartiles of the re-evaluated costs of the
        full vectors (all episodes of all repetitions pooled, as Fig. 4 shows them).
    discrete_median : the same median for the discrete part only.
    full_interval : 95 % interval of ``full_median``.
    evaluations : median over finished runs of their results' evaluations per level.
    submicro_equiv : median over finished runs of the last ``evaluations_submicro_equiv``.
    wall_seconds : median over finished runs of their results' ``wall_seconds``.
    wall_saving_pct, submicro_saving_pct : ``100 (1 - x / x_A1)`` of ``wall_seconds`` and of the
        submicroscopic evaluations; None without A1.
    paper_saving_pct : the paper's figure for this approach (None when it gives none).
    reached_manual : median full cost at or below the upper end of the manual's 95 % interval.
    """

    approach: str
    repetitions_finished: int = 0
    repetitions_found: int = 0
    repetitions_planned: int = 0
    full_median: float = math.nan
    full_q1: float = math.nan
    full_q3: float = math.nan
    full_n: int = 0
    discrete_median: float = math.nan
    full_interval: Interval | None = None
    evaluations: Mapping[str, float] = field(default_factory=dict)
    submicro_equiv: float = math.nan
    wall_seconds: float = math.nan
    wall_saving_pct: float | None = None
    submicro_saving_pct: float | None = None
    paper_saving_pct: float | None = None
    reached_manual: bool | None = None

    @property
    def full_iqr(self) -> float:
        return self.full_q3 - self.full_q1


@dataclass(frozen=True)
class CampaignSummary:
    """The summary table rows (campaign approaches, then the manual FSM) and the verdict."""

    rows: tuple[ApproachSummary, ...]
    manual: ApproachSummary | None
    verdict: tuple[str, ...]
    baseline: str | None  # "A1" when present

    def row(self, approach: str) -> ApproachSummary | None:
        for r in self.rows:
            if r.approach == approach:
                return r
        return None


def _median(values: Sequence[float]) -> float:
    v = [float(x) for x in values if x is not None and np.isfinite(x)]
    return float(np.median(v)) if v else math.nan


def _saving(x: float, base: float) -> float | None:
    if not (np.isfinite(x) and np.isfinite(base)) or base <= 0:
        return None
    return 100.0 * (1.0 - x / base)


def _costs(data: CampaignData, approach: str, variant: str) -> np.ndarray:
    t = data.reeval
    if t is None:
        return np.empty(0)
    sel = t[(t["approach"].astype(str) == approach) & (t["variant"].astype(str) == variant)]
    c = sel["cost"].to_numpy(dtype=float)
    return c[np.isfinite(c)]


def _row(data: CampaignData, approach: str) -> ApproachSummary:
    runs = data.runs_of(approach)
    done = [r for r in runs if r.finished]
    full = _costs(data, approach, "full")
    disc = _costs(data, approach, "discrete")
    levels: dict[str, list[float]] = {}
    for r in done:
        for lvl, n in (r.result.get("evaluations") or {}).items():
            levels.setdefault(str(lvl), []).append(float(n))
    for lvl in levels:  # a run that used no evaluation of a level counts as 0
        levels[lvl] += [0.0] * (len(done) - len(levels[lvl]))
    order = sorted(levels, key=lambda lv: (_LEVEL_ORDER.index(lv) if lv in _LEVEL_ORDER else 9, lv))
    equiv = []
    for r in done:
        h = r.history
        if h is not None and len(h):
            equiv.append(float(h["evaluations_submicro_equiv"].iloc[-1]))
    return ApproachSummary(
        approach=approach,
        repetitions_finished=len(done),
        repetitions_found=len(runs),
        repetitions_planned=int(data.campaign.get("repetitions", 0) or 0),
        full_median=_median(full),
        full_q1=float(np.quantile(full, 0.25)) if full.size else math.nan,
        full_q3=float(np.quantile(full, 0.75)) if full.size else math.nan,
        full_n=int(full.size),
        discrete_median=_median(disc),
        full_interval=median_interval(full) if full.size else None,
        evaluations={lv: _median(levels[lv]) for lv in order},
        submicro_equiv=_median(equiv),
        wall_seconds=_median([float(r.result.get("wall_seconds", math.nan)) for r in done]),
        paper_saving_pct=PAPER_SAVINGS_PCT.get(approach),
    )


def _with(row: ApproachSummary, **changes) -> ApproachSummary:
    from dataclasses import replace

    return replace(row, **changes)


def summarize(data: CampaignData) -> CampaignSummary:
    """The summary table and the verdict of a campaign.

    Savings are against A1's medians (wall time and submicroscopic evaluations); an approach
    "reached the manual FSM's quality" when its median re-evaluated full cost is at or below the
    upper end of the 95 % interval of the manual FSM's median.
    """
    rows = [_row(data, a) for a in data.approaches]
    manual = None
    if data.reeval is not None and REFERENCE in set(data.reeval["approach"].astype(str)):
        manual = _row(data, REFERENCE)
    base = next((r for r in rows if r.approach == "A1" and r.repetitions_finished), None)
    limit = manual.full_interval.high if manual and manual.full_interval else math.nan
    out = []
    for r in rows:
        changes = {}
        if base is not None and r is not base:
            changes["wall_saving_pct"] = _saving(r.wall_seconds, base.wall_seconds)
            changes["submicro_saving_pct"] = _saving(r.evaluations.get("submicro", 0.0),
                                                     base.evaluations.get("submicro", math.nan))
        if np.isfinite(limit) and np.isfinite(r.full_median):
            changes["reached_manual"] = bool(r.full_median <= limit)
        out.append(_with(r, **changes))
    return CampaignSummary(rows=tuple(out), manual=manual,
                           verdict=tuple(_verdict(out, manual, base, data)),
                           baseline=base.approach if base else None)


def _minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if np.isfinite(seconds) else "unknown time"


def _verdict(rows: list[ApproachSummary], manual: ApproachSummary | None,
             base: ApproachSummary | None, data: CampaignData) -> list[str]:
    lines = []
    if not data.finished:
        lines.append("This campaign is incomplete; the verdict covers only the runs that finished "
                     "(see “What is missing” below).")
    if manual is None or manual.full_interval is None:
        lines.append("No re-evaluation of the manual FSM is available, so no approach can be "
                     "compared with it.")
    else:
        iv = manual.full_interval
        lines.append(
            f"The manual FSM (Fig. 2) has a median re-evaluated cost of {manual.full_median:.3f} "
            f"(95 % interval {iv.low:.3f}–{iv.high:.3f}, {iv.n} episodes; lower is better)."
        )
    reached = [r for r in rows if r.reached_manual]
    missed = [r for r in rows if r.reached_manual is False]
    for r in reached:
        cost = (f"in a median {_minutes(r.wall_seconds)} of wall time per run and "
                f"{r.evaluations.get('submicro', 0):.0f} submicroscopic evaluations")
        if r.wall_saving_pct is not None:
            cost += f", {r.wall_saving_pct:.0f} % less wall time than A1"
        lines.append(f"{r.approach} reached the manual FSM's quality (median cost "
                     f"{r.full_median:.3f}) {cost}.")
    timed = [r for r in reached if np.isfinite(r.wall_seconds)]
    if rows and manual is not None and manual.full_interval is not None:
        # The headline goes first: how many reached the reference, and the cheapest that did.
        head = f"{len(reached)} of {len(rows)} approaches reached the manual FSM's quality"
        if timed:
            cheapest = min(timed, key=lambda r: r.wall_seconds)
            head += (f"; the cheapest was {cheapest.approach}, in {_minutes(cheapest.wall_seconds)}"
                     " of wall time per run")
            if cheapest.wall_saving_pct is not None:
                head += f" ({cheapest.wall_saving_pct:.0f} % less than A1)"
        lines.insert(1 if not data.finished else 0, head + ".")
    for r in missed:
        lines.append(f"{r.approach} did not reach it: median cost {r.full_median:.3f} is above "
                     f"the manual's interval.")
    for r in rows:
        if r.reached_manual is None and manual is not None:
            lines.append(f"{r.approach}: no re-evaluated costs, no verdict.")
    if base is None and rows:
        lines.append("A1 is not in this campaign (or none of its runs finished), so savings "
                     "against A1 cannot be computed; the table gives absolute wall times.")
        timed_all = [r for r in rows if np.isfinite(r.wall_seconds) and r.wall_seconds > 0]
        if len(timed_all) > 1:
            slow = max(timed_all, key=lambda r: r.wall_seconds)
            others = [f"{r.approach} {_saving(r.wall_seconds, slow.wall_seconds):.0f} % less"
                      for r in timed_all if r is not slow]
            lines.append(f"Against the slowest approach here, {slow.approach} "
                         f"({_minutes(slow.wall_seconds)} per run): " + ", ".join(others) + ".")
    return lines
