"""The report in a real browser: headless Chromium driven over the DevTools protocol.

Not slow (a few seconds): it runs in ``make test``, which installs Debian's chromium when missing.
"""

from __future__ import annotations

import io
import os
import re
import shutil

import numpy as np
import pytest

from reports.html import FIGURE_IDS
from tests.reports.chromium import CHROMIUM, chromium_available, load_page

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not chromium_available(),
                       reason=f"{CHROMIUM} is absent (install Debian's chromium: make browser-deps)"),
]


def _pixels(png: bytes) -> np.ndarray:
    import matplotlib.image

    return matplotlib.image.imread(io.BytesIO(png), format="png")[..., :3]


def test_the_harness_sees_console_errors_exceptions_and_failed_loads(tmp_path):
    # A control: if the harness could not see errors, the test below could not fail.
    page = tmp_path / "bad.html"
    page.write_text("<!DOCTYPE html><html><head><title>bad</title>"
                    "<link rel='stylesheet' href='missing.css'></head><body><p>x</p>"
                    "<script>console.error('deliberate'); undefinedFunction();</script>"
                    "</body></html>")
    load = load_page(page)
    text = "\n".join(load.errors)
    assert "console.error: deliberate" in text
    assert "undefinedFunction" in text
    assert "missing.css" in text


def test_report_loads_cleanly_with_every_figure_and_a_real_screenshot(written_report, tmp_path):
    _, _, out, text = written_report
    load = load_page(out)
    assert load.errors == [], "the page logged errors:\n" + "\n".join(load.errors)
    assert load.console == []  # the report logs nothing at all
    dom = load.dom
    assert dom["ready"] == "yes"  # the inline script ran
    expected = re.findall(r'<figure id="([^"]+)"', text)
    assert dom["figureCount"] == len(expected) == dom["svgCount"]
    shown = {f["id"]: f for f in dom["figures"]}
    for fid in [*FIGURE_IDS, "fig-calibration", "fig-fidelity", "fsm-manual", "traj-manual"]:
        assert fid in shown, f"figure {fid} is not in the rendered page"
        f = shown[fid]
        assert f["svg"], f"figure {fid} has no picture"
        # readable size on a 1400 px window: the paper's figures span most of the page
        min_w = 800 if fid in FIGURE_IDS else 300
        assert f["width"] >= min_w and f["height"] >= 150, f"figure {fid} renders at {f}"
    assert dom["width"] <= 1400  # nothing overflows sideways
    png = tmp_path / "report.png"
    png.write_bytes(load.screenshot)
    keep = os.environ.get("PFSM_REPORT_SCREENSHOT")
    if keep:  # for a human to look at
        shutil.copy(png, keep)
    px = _pixels(load.screenshot)
    assert px.shape[1] == 1400 and px.shape[0] >= 3000
    assert px.std() > 0.1, "the screenshot is (nearly) uniform"
    non_white = (px < 0.95).any(axis=2).mean()
    assert 0.03 < non_white < 0.9
    # colour is there: Fig. 4's blue and orange boxes reached the screen
    r, b = px[..., 0], px[..., 2]
    assert ((b > 0.6) & (r < 0.3)).mean() > 1e-4 and ((r > 0.9) & (b < 0.2)).mean() > 1e-4
