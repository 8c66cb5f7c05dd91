"""No report figure has clipped or overlapping text, and none is shown below a readable size
(issue 22 item 3).

The text extents are matplotlib's own (``combviz.report.textcheck``: every Text artist the
renderer draws, its window extent against the figure's box and against every other text),
written beside each PNG by ``combviz run`` under ``COMBVIZ_FIGURE_TEXT=1``.  The report is
then opened in a real headless Chromium at a laptop's width: each figure's displayed size sets
the smallest text's size on screen, and a screenshot of each figure is taken at that size."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from test_viewer import CHROMIUM_ARGS, _browser_or_skip

from combviz.report.textcheck import text_layout, text_layout_path

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
MIN_TEXT_PX = 7.0  # the smallest text on screen: 7 px (about a 5 pt font at 96 dpi)
VIEWPORT = {"width": 1366, "height": 900}  # a laptop


def _figure(w=6.0, h=4.0) -> Figure:
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def test_textcheck_finds_a_clipped_label_and_overlapping_titles():
    """Planted: a y label moved beyond the figure's left edge, and two titles on one line that
    run into each other.  The clean figure has no problem."""
    fig = _figure()
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("load (N)")
    ax.set_title("a title")
    assert text_layout(fig)["problems"] == []

    fig = _figure()
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_ylabel("load (N)")
    ax.yaxis.set_label_coords(-0.5, 0.5)  # far left of the axes: beyond the figure
    lay = text_layout(fig)
    assert any(p.startswith("clipped: 'load (N)'") for p in lay["problems"]), lay["problems"]

    fig = _figure()
    ax = fig.add_subplot()
    ax.set_title("a long title on the left that runs on and on", loc="left")
    ax.set_title("another title on the right that runs on", loc="right")
    lay = text_layout(fig)
    assert any(p.startswith("overlap:") and "another title" in p for p in lay["problems"]), \
        lay["problems"]
    # the extents are in the saved image's pixels (120 dpi): a 6 x 4 in figure is 720 x 480
    assert lay["size_px"] == [720, 480]


def test_load_axis_of_a_small_oscillation_is_drawn_about_its_mean():
    """Finger 1's load is 122.7 N +- 4 mN: drawn as load - mean in mN, the mean (and in lbf)
    in the label, so the 8 mN axis is not read as the load; a large swing stays in N."""
    from combviz.report.plots import contact_series

    t = np.linspace(0.0, 0.05, 500)
    load = 122.7 + 0.004 * np.sin(2 * np.pi * 175 * t)
    fig = contact_series(t, load, 1e-3 * np.abs(np.sin(2 * np.pi * 175 * t)), name="finger_01")
    ax = fig.axes[0]
    y = ax.lines[0].get_ydata()
    assert np.ptp(y) == pytest.approx(8.0, rel=1e-3)  # mN
    assert abs(np.mean(y)) < 0.1
    assert "(mN)" in ax.get_ylabel() and "mean 122.7 N (27.58 lbf)" in ax.get_ylabel()
    swing = 100.0 + 30.0 * np.sin(2 * np.pi * 175 * t)
    fig = contact_series(t, swing, np.abs(swing) * 0, name="c")
    assert fig.axes[0].get_ylabel() == "contact load (N)"
    assert np.ptp(fig.axes[0].lines[0].get_ydata()) == pytest.approx(np.ptp(swing))


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    """`combviz run` of the MS9E baseline, as a user runs it, with the figures' text layout."""
    out = tmp_path_factory.mktemp("figtext") / "run"
    env = {**os.environ, "COMBVIZ_FIGURE_TEXT": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "combviz.cli", "run", str(BASELINE), "--out",
                        str(out)], capture_output=True, text=True, timeout=900, env=env,
                       cwd=out.parent)
    assert (out / "report.html").exists(), r.stdout + r.stderr
    return out


def test_report_figures_have_no_clipped_or_overlapping_text_in_a_browser(report_dir):
    exe = _browser_or_skip()
    from playwright.sync_api import sync_playwright

    md = (report_dir / "report.md").read_text(encoding="utf-8")
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", md)
    assert len(figures) >= 6, figures  # bars, ring, parts, worst map, its surface, finger 1
    layouts = {}
    problems = []
    for f in figures:
        lay = json.loads(text_layout_path(report_dir / f).read_text(encoding="utf-8"))
        layouts[f] = lay
        problems += [f"{f}: {p}" for p in lay["problems"]]
        assert lay["texts"], f  # the layout was measured on the drawn figure
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport=VIEWPORT)
            page.goto((report_dir / "report.html").as_uri())
            imgs = page.locator("img")
            assert imgs.count() == len(figures)
            for k, f in enumerate(figures):
                img = imgs.nth(k)
                img.scroll_into_view_if_needed()
                natural = img.evaluate("e => [e.naturalWidth, e.naturalHeight]")
                box = img.bounding_box()
                lay = layouts[f]
                assert natural == lay["size_px"], f  # the PNG the layout was measured on
                scale = box["width"] / natural[0]
                smallest = min(t["fontsize_pt"] for t in lay["texts"]) * lay["dpi"] / 72.0
                if smallest * scale < MIN_TEXT_PX:
                    problems.append(f"{f}: shown at {scale:.0%} of its size, its smallest text is "
                                    f"{smallest * scale:.1f} px on screen (< {MIN_TEXT_PX} px)")
                shot = img.screenshot()  # the figure as the reader sees it
                from io import BytesIO

                from matplotlib.image import imread

                px = imread(BytesIO(shot))
                assert abs(px.shape[1] - box["width"]) <= 1, f
                assert px[..., :3].std() > 0.01, f  # drawn, not blank
        finally:
            browser.close()
    assert not problems, "\n".join(problems)
