"""In a real headless Chromium (`combviz serve` of the MS9E baseline, as test_viewer's browser
tests start it): the chart's data and the table agree for every group, and a stop-clearance
control whose gap never closes says so next to it -- until its gap is closed."""

from __future__ import annotations

import re

import pytest
from test_viewer import CHROMIUM_ARGS, _field, served  # noqa: F401  (the served fixture)

# the chart's caption is computed from the very arrays the charts are given (app.chart_data)
CAPTION = "#combviz-chart-mean"
CHART_IS = ("([k]) => { const e = document.querySelector('#combviz-chart-mean'); "
            "return !!e && e.dataset.key === k; }")
NOTE = ".combviz-no-effect[data-control='{}']"
STEADY_AGAIN = ("() => { const k = document.querySelector('#combviz-kind'); "
                "return k && k.dataset.kind === 'steady'; }")


def _cell(page, group: str, col: str) -> float | None:
    v = page.get_attribute(f"#combviz-groups tr[data-group='{group}'] td[data-col='{col}']",
                           "data-value")
    return float(v) if v else None


def test_browser_chart_and_table_agree_for_every_group_and_dead_controls_say_so(served):
    from playwright.sync_api import sync_playwright

    exe, url = served
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            page.goto(url)
            page.wait_for_selector("#combviz-kind[data-kind='steady']", timeout=180_000)
            groups = page.eval_on_selector_all("#combviz-groups tr[data-group]",
                                               "rs => rs.map(r => r.dataset.group)")
            assert "liner_stops" in groups and "floating_seal" in groups and len(groups) >= 6
            # paused, the page keeps still (a busy software-WebGL page makes clicks wait) and
            # the chart's history is fixed while the groups are compared
            page.get_by_role("button", name="pause").click(timeout=120_000)
            pick = page.locator("xpath=//label[normalize-space(.)='chart of']"
                                "/ancestor::div[.//input][1]//input").first
            for g in groups:
                pick.click(timeout=120_000)
                opt = page.locator("[role='option']", has_text=re.compile(rf"^group: .*\({g}\)$"))
                opt.first.click(timeout=60_000)
                page.wait_for_function(CHART_IS, arg=[g], timeout=30_000)
                load = float(page.get_attribute(CAPTION, "data-load-n"))
                v = page.get_attribute(CAPTION, "data-v-mm-s")
                # the chart shows the live run's last 8 cycles after the steady window, the
                # table the steady window's exact means: equal to the run's steadiness
                assert load == pytest.approx(_cell(page, g, "load_n"), rel=0.03), g
                assert float(v) == pytest.approx(_cell(page, g, "v_mm_s"), rel=0.03), g
            # the stop-1 fore-aft gap never closes: its control says so, next to it
            fa1, fa2 = "stops.fore_aft_clearance_m[0]", "stops.fore_aft_clearance_m[1]"
            note = page.locator(NOTE.format(fa1))
            assert note.is_visible() and "gap never closes at this design: no effect" in \
                note.inner_text()
            # closed to 0 its rebound face touches (the liner's axial vibration reaches it):
            # after that run its note is gone, stop 2's stays
            page.get_by_role("button", name="play").click(timeout=120_000)
            box = _field(page, "fore-aft clearance, stop 1 (µm)")
            box.fill("0")
            box.press("Tab")
            page.wait_for_selector(NOTE.format(fa1), state="hidden", timeout=60_000)
            page.wait_for_selector(NOTE.format(fa2), state="visible", timeout=180_000)
            page.wait_for_function(STEADY_AGAIN, timeout=10_000)
            assert not page.locator(NOTE.format(fa1)).is_visible()
            row = page.inner_text("#combviz-groups tr[data-group='liner_stops']")
            assert "open" not in row  # the stops' group is closed (its loaded faces)
        finally:
            browser.close()
