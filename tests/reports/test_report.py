"""The HTML report of a synthetic campaign: self-contained, every figure, the right numbers."""

from __future__ import annotations

import json
import re
import statistics

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pfsm.cli.main import main
from pfsm.errors import PfsmError
from pfsm.scenario import DEFAULT_SCENARIO
from reports.figures import learning_curve
from reports.html import FIGURE_IDS, build_report, write_report
from reports.load import RunData, load_campaign
from reports.summary import median_interval, summarize
from tests.reports.conftest import write_campaign

APPROACHES = ("A1", "A2", "A3", "A3x")


def _row(text: str, approach: str) -> str:
    rows = re.findall(rf'<tr[^>]*data-approach="{approach}"[^>]*>(.*?)</tr>', text, flags=re.S)
    assert len(rows) == 1, f"{approach}: {len(rows)} summary rows"
    return rows[0]


def _cell_value(row: str, key: str) -> str:
    m = re.search(rf"data-key={key} data-value='([^']*)'>([^<]*)<", row)
    assert m, f"no {key} cell in {row[:200]}"
    return m.group(1), m.group(2)


def test_report_is_one_self_contained_file(written_report):
    _, _, out, text = written_report
    assert sorted(p.name for p in out.parent.iterdir()) == ["report.html"]
    lowered = text.lower()
    for bad in ('src="http', "src='http", 'href="http', "href='http", "@import", "url(http",
                "<link", "<img", "<iframe", "//cdn", "fonts.googleapis"):
        assert bad not in lowered, f"external resource reference {bad!r} in the report"
    assert "<?xml" not in text and "<!DOCTYPE svg" not in text
    assert text.count("<script>") == 1 and text.count("<style>") == 1


def test_every_figure_is_present_and_drawn(written_report):
    _, _, _, text = written_report
    ids = [*FIGURE_IDS, "fig-calibration", "fig-fidelity"]
    ids += [f"fsm-{a}" for a in [*APPROACHES, "manual"]]
    ids += [f"traj-{a}" for a in [*APPROACHES, "manual"]]
    for fid in ids:
        m = re.search(rf'<figure id="{fid}">(.*?)</figure>', text, flags=re.S)
        assert m, f"figure {fid} is missing"
        assert "<svg" in m.group(1), f"figure {fid} has no picture"
        assert "Not available" not in m.group(1)
    # every figure carries a legend (matplotlib writes the legend as a group with id legend_1)
    for fid in (*FIGURE_IDS, "traj-A1", "fig-calibration", "fig-fidelity"):
        body = re.search(rf'<figure id="{fid}">(.*?)</figure>', text, flags=re.S).group(1)
        assert 'id="legend_' in body, f"figure {fid} has no legend"


def test_summary_table_rows_and_savings_from_the_data(written_report):
    _, written, _, text = written_report
    assert len(re.findall(r'<tr[^>]*data-approach="', text)) == len(APPROACHES) + 1  # + manual
    wall = {a: statistics.median(written["wall_seconds"][(a, k)] for k in range(3))
            for a in APPROACHES}
    sub = {a: statistics.median(written["submicro"][(a, k)] for k in range(3)) for a in APPROACHES}
    assert _cell_value(_row(text, "A1"), "wall_saving_pct") == ("", "baseline")
    for a in ("A2", "A3", "A3x"):
        row = _row(text, a)
        expected = 100.0 * (1.0 - wall[a] / wall["A1"])
        raw, shown = _cell_value(row, "wall_saving_pct")
        assert float(raw) == pytest.approx(expected, rel=1e-5)
        assert shown == f"{expected:.1f} %"
        raw, _ = _cell_value(row, "submicro_saving_pct")
        assert float(raw) == pytest.approx(100.0 * (1.0 - sub[a] / sub["A1"]), rel=1e-5)
    # the fixture's A3 takes far less wall time than A1, as in the paper (test data, not a result)
    assert 60 < 100.0 * (1.0 - wall["A3"] / wall["A1"]) < 95
    assert "≈ 25 %" in _row(text, "A2") and "≈ 75 %" in _row(text, "A3")


def test_summary_medians_match_the_reeval_table(campaign_dir):
    root, written = campaign_dir
    s = summarize(load_campaign(root))
    for a in [*APPROACHES, "manual"]:
        full = [r[5] for r in written["reeval"] if r[0] == a and r[2] == "full"]
        row = s.row(a) if a != "manual" else s.manual
        assert row.full_median == pytest.approx(statistics.median(full))
        assert row.full_n == len(full)
    limit = s.manual.full_interval.high
    for r in s.rows:
        assert r.reached_manual == (r.full_median <= limit)
    reached = [r.approach for r in s.rows if r.reached_manual]
    wall = {a: statistics.median(written["wall_seconds"][(a, k)] for k in range(3)) for a in reached}
    cheapest = min(wall, key=wall.get)
    head = next(line for line in s.verdict if " approaches reached" in line)
    assert head.startswith(f"{len(reached)} of {len(APPROACHES)} approaches")
    assert f"the cheapest was {cheapest}, in {wall[cheapest] / 60:.1f} min" in head


def test_median_interval_known_answers():
    # n = 20: the textbook order statistics x_(6), x_(15), coverage 1 - 2 P(B <= 5) = 0.9586
    iv = median_interval(np.arange(1.0, 21.0))
    assert (iv.low, iv.high, iv.exact) == (6.0, 15.0, True)
    assert iv.confidence == pytest.approx(1 - 2 * 21700 / 2**20)
    iv = median_interval([5.0, 1.0, 3.0, 2.0, 4.0, 6.0])  # n = 6: x_(1), x_(6), 1 - 2/64
    assert (iv.low, iv.high, iv.confidence) == (1.0, 6.0, pytest.approx(62 / 64))
    assert not median_interval([1.0, 2.0, 3.0]).exact


def test_learning_curve_median_band_and_stage_change():
    import pandas as pd

    def run(xs, ys, stages):
        h = pd.DataFrame({"stage": stages, "level": "submicro", "iteration": range(len(xs)),
                          "evaluations": xs, "evaluations_submicro_equiv": xs, "best_cost": ys,
                          "best_vector": "[1]", "wall_seconds": xs})
        return RunData("A2", 0, None, None, h, None)

    runs = [run([10, 20, 30], [0.9, 0.8, 0.7], ["d", "d", "c"]),
            run([10, 20, 40], [0.6, 0.5, 0.4], ["d", "c", "c"]),
            run([10, 30, 50], [0.8, 0.6, 0.2], ["d", "d", "c"])]
    lc = learning_curve(runs, np.array([5.0, 10.0, 25.0, 45.0, 60.0]))
    assert np.isnan(lc["median"][0])  # before any run's first iteration
    # at x = 10: values 0.9, 0.6, 0.8; at 25: 0.8, 0.5, 0.8; at 45: 0.7, 0.4, 0.6; at 60: .7 .4 .2
    assert lc["median"][1:] == pytest.approx([0.8, 0.8, 0.6, 0.4])
    assert lc["q1"][4] == pytest.approx(0.3) and lc["q3"][4] == pytest.approx(0.55)
    assert lc["stage_change"] == pytest.approx(20.0)  # ends of first stage: 20, 10, 30


def test_missing_directory_is_a_clear_error(tmp_path):
    with pytest.raises(PfsmError, match="does not exist.*campaign.json"):
        load_campaign(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(PfsmError, match=r"is empty: campaign\.json is missing.*reeval\.csv"):
        write_report(tmp_path / "empty", tmp_path / "r.html")
    assert not (tmp_path / "r.html").exists()


def test_malformed_table_names_file_and_column(campaign_dir):
    root, _ = campaign_dir
    (root / "reeval.csv").write_text("approach,repetition,cost\nA1,0,0.5\n")
    with pytest.raises(PfsmError, match=r"reeval\.csv.*variant, episode"):
        load_campaign(root)


def test_interrupted_campaign_reports_what_is_there(tmp_path):
    root = tmp_path / "c"
    write_campaign(root, finished=False, unfinished=("A3", 1), skip=("fixed_layout.csv",),
                   calibration=False)
    out = tmp_path / "r.html"
    result = write_report(root, out)
    text = out.read_text()
    assert 'id="missing"' in text and "What is missing" in text
    assert "no `finished` time" in text and "interrupted" in text
    assert "A3: repetition(s) 1 have no result.json" in text
    fig5 = re.search(r'<figure id="fig5">(.*?)</figure>', text, flags=re.S).group(1)
    assert "Not available: fixed_layout.csv is missing" in fig5
    assert ">2 of 3<" in _row(text, "A3")
    assert "incomplete" in re.search(r'id="verdict"[^>]*>(.*?)</div>', text, flags=re.S).group(1)
    for fid in ("fig4", "fig6", "fig7"):
        assert "<svg" in re.search(rf'<figure id="{fid}">(.*?)</figure>', text, flags=re.S).group(1)
    assert any("fixed_layout.csv" in m for m in result.missing)


def test_cli_report_json_and_errors(campaign_dir, tmp_path, capsys):
    root, _ = campaign_dir
    out = tmp_path / "cli.html"
    assert main(["report", str(root), "-o", str(out), "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert payload["path"] == str(out) and out.is_file()
    assert set(FIGURE_IDS) <= set(payload["figures"])
    assert main(["report", str(tmp_path / "missing"), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "does not exist" in err
    assert main(["report", str(root), "-o", str(tmp_path)]) == 2  # a directory as output
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is a directory" in err


def test_pfsm_tables_show_the_calibrated_probabilities_and_their_sources(written_report):
    from pfsm.params import params_from_dict

    root, _, _, text = written_report
    section = text[text.index('id="pfsms"'):text.index('id="provenance"')]
    assert "from calibration.json" in section
    params = params_from_dict(json.loads((root / "calibration.json").read_text()), scenario=DEFAULT_SCENARIO)
    p = params.get("BB", "GF-BF")
    assert p.value == pytest.approx(0.0021) and p.source == "calibrated:fixture-log.csv"
    row = re.search(r"P<sub>GF-BF</sub></td><td>(.*?)</td>", section, flags=re.S).group(1)
    assert "0.0021" in row and "calibrated:fixture-log.csv" in row
    assert "geometry" in section  # numbers the calibration does not touch keep their prior source
    assert "Sources recorded by the synthesis runs" in section  # config.json's params_sources


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=60))
def test_median_interval_brackets_the_median_with_its_stated_coverage(xs):
    from math import comb

    iv = median_interval(xs)
    assert iv.low <= float(np.median(xs)) <= iv.high
    n, x = len(xs), sorted(xs)

    def tail(j):  # P(B <= j - 1), B ~ Binomial(n, 1/2), with exact integers
        return sum(comb(n, i) for i in range(j)) / 2**n

    # independent reference: the largest rank j whose interval keeps 95 % coverage
    j = max([k for k in range(1, n // 2 + 1) if tail(k) <= 0.025], default=0)
    if j == 0:
        assert not iv.exact and (iv.low, iv.high) == (x[0], x[-1])
    else:
        assert iv.exact and (iv.low, iv.high) == (x[j - 1], x[n - j])
        assert iv.confidence == pytest.approx(1 - 2 * tail(j)) and iv.confidence >= 0.95


def test_campaign_without_a1_says_savings_need_it(tmp_path):
    root = tmp_path / "c"
    write_campaign(root, approaches=("A3x", "A3"), repetitions=2, calibration=False)
    s = summarize(load_campaign(root))
    assert s.baseline is None and all(r.wall_saving_pct is None for r in s.rows)
    assert any("A1 is not in this campaign" in line for line in s.verdict)
    slow, fast = sorted((s.row("A3"), s.row("A3x")), key=lambda r: -r.wall_seconds)
    line = next(line for line in s.verdict if line.startswith("Against the slowest"))
    assert line.startswith(f"Against the slowest approach here, {slow.approach}")
    assert f"{fast.approach} {100 * (1 - fast.wall_seconds / slow.wall_seconds):.0f} % less" in line


def test_a_single_synthesis_run_is_not_a_campaign(campaign_dir):
    root, _ = campaign_dir
    with pytest.raises(PfsmError, match="looks like one synthesis run"):
        load_campaign(root / "runs" / "A3" / "rep0")


def test_trajectory_picture_colours_by_behaviour_and_stays_small(written_report):
    import pandas as pd

    from pfsm.render.fsm import BEHAVIOR_COLORS
    from reports.figures import trajectory_figure

    root, _, _, _ = written_report
    arena = json.loads((root / "fixed_layout_arena.json").read_text())
    n = 4000  # longer than a 120 s pymunk episode at 32 ms, switching behaviour every 7 samples
    t = np.arange(n) * 0.032
    traj = pd.DataFrame({"t": t, "x": 1.0 + 0.6 * np.cos(t / 20), "y": 1.0 + 0.6 * np.sin(t / 20),
                         "theta": 0.0, "behavior": np.where((np.arange(n) // 7) % 2, "LF", "1"),
                         "fsm_state": 0})
    svg = trajectory_figure(arena, traj, title="test", salt="t")
    assert BEHAVIOR_COLORS[1] in svg and BEHAVIOR_COLORS[2] in svg
    assert "path while BB runs" in svg and "path while LF runs" in svg
    assert len(svg) < 150_000


def test_campaign_interrupted_during_synthesis_still_reports_its_runs(tmp_path):
    from reports.html import build_report

    root = tmp_path / "c"
    write_campaign(root, approaches=("A3x", "A3"), repetitions=2, finished=False,
                   unfinished=("A3", 1), calibration=False,
                   skip=("reeval.csv", "fixed_layout.csv", "best.json", "fixed_layout_arena.json"))
    data = load_campaign(root)
    text = build_report(data)
    for name in ("reeval.csv", "fixed_layout.csv", "best.json", "fixed_layout_arena.json"):
        assert f"{name} is missing" in text
    assert "No re-evaluation of the manual FSM is available" in text
    for fid in ("fig6", "fig7"):  # the runs' own files still give Figs. 6 and 7
        assert "<svg" in re.search(rf'<figure id="{fid}">(.*?)</figure>', text, flags=re.S).group(1)
    assert "Not available: reeval.csv is missing" in text
    assert ">1 of 2<" in _row(text, "A3") and ">2 of 2<" in _row(text, "A3x")


def test_without_graphviz_the_fsms_are_given_in_words(campaign_dir, monkeypatch):
    import shutil

    from reports import html as report_html
    from reports import sections as report_sections

    root, _ = campaign_dir
    real_which = shutil.which
    monkeypatch.setattr(report_sections.shutil, "which",
                        lambda name, *a, **k: None if name == "dot" else real_which(name, *a, **k))
    text = report_html.build_report(load_campaign(root))
    fsm = re.search(r'<figure id="fsm-manual">(.*?)</figure>', text, flags=re.S).group(1)
    assert "<svg" not in fsm and "graphviz `dot` is not installed" in fsm
    assert "state 0 (initial): BB" in fsm  # the manual FSM in words instead


def test_a_winner_shows_its_requirements_and_most_likely_failure(tmp_path):
    root = tmp_path / "campaign"
    write_campaign(root)
    best = json.loads((root / "best.json").read_text())
    prop = 'P>=0.885 [ F<=1201 "done" ]'
    best["A3x"]["constraints"] = [{"property": prop, "micro": 0.8889, "satisfied": True,
                                   "storm": 0.8889, "storm_difference": 1e-15,
                                   "submicro": [0.61, 0.93], "submicro_estimate": 0.8,
                                   "submicro_verdict": "undecided", "episodes": 20}]
    (root / "best.json").write_text(json.dumps(best))
    text = write_report(root, tmp_path / "r.html").path.read_text()
    section = text[text.index('id="controller-A3x"'):]
    section = section[: section.index("</section>")]
    assert "P&gt;=0.885 [ F&lt;=1201 &quot;done&quot; ]" in section
    assert "[0.61, 0.93]" in section and "undecided" in section
    assert "Most likely failure" in text
    manual = text[text.index('id="controller-manual"'):]
    manual = manual[: manual.index("</section>")]
    # Fig. 2 leaves light following before any collision: no path to one before done
    assert "no path of the product chain reaches a collision before the task is done" in manual


def test_model_fidelity_section_shows_the_validation_the_curves_and_each_gap(written_report):
    root, written, _, text = written_report
    section = text[text.index('id="fidelity"'):text.index('id="pfsms"')]
    assert "paper's model" in section  # the fixture's file has no rate model
    assert "/data/fixture-calibration.json" in section  # where the file came from
    words = re.search(r"<p id='validation-words'>(.*?)</p>", section, flags=re.S).group(1)
    for figure in ("0.943", "0.886", "0.021", "0.034", "0.012", "6 FSMs"):
        assert figure in words
    for fid in ("fig-calibration", "fig-fidelity"):
        assert re.search(rf'<figure id="{fid}"><svg', section), fid
    # one row per FSM of fidelity.json, with its numbers
    for e in written["fidelity"]["fsms"]:
        row = re.search(rf"<tr data-fsm='{e['label']}'>(.*?)</tr>", section, flags=re.S).group(1)
        assert f"{e['micro_cost']:.3f}" in row and f"{e['sim_mean']:.3f}" in row
        assert f"{e['gap']:+.3f}" in row and e["top"][0] in row
    # the fidelity curves: one row of three panels per FSM, micro and pymunk in each
    fig = re.search(r'<figure id="fig-fidelity">(.*?)</figure>', section, flags=re.S).group(1)
    assert fig.count("P(black seen by t)") == 1 and "best of A3x" in fig


def test_a_campaign_without_fidelity_says_what_is_missing(tmp_path):
    root = tmp_path / "c"
    write_campaign(root, approaches=("A3x",), repetitions=1, calibration=False)
    text = build_report(load_campaign(root))
    section = text[text.index('id="fidelity"'):text.index('id="pfsms"')]
    assert "Not available: calibration_validation.csv is missing" in section
    assert "Not available: fidelity.json is missing" in section
    assert "analytic prior" in section and "fidelity-table" not in section


def test_malformed_fidelity_file_names_it(campaign_dir):
    root, _ = campaign_dir
    (root / "fidelity.json").write_text('{"fsms": [{"gap": 1}]}')
    with pytest.raises(PfsmError, match=r"fidelity\.json.*label"):
        load_campaign(root)
