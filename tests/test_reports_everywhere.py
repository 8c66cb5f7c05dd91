"""Reports everywhere (issue 22 item 4): a design of one's own (the tutorial's), ``compare``,
the can ring and the studies write ``report.md`` and a self-contained ``report.html`` into
their folder, each opening with the verdict line, its numbers those of the command's own
JSON/CSV (read here from those files and formatted here, never by the report's code).

The can ring, sweep and Monte Carlo reports are checked where those commands already run
(tests/test_studies.py, with the helpers of this file); here: a design of one's own through
``compare`` of the tutorial's two files (two runs of 0.3 s), and the can report's flags and
table on hand-made records (no simulation)."""

import json
import re
from pathlib import Path

import pytest

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]
TUTORIAL = REPO / "docs" / "tutorial"


# ------------------------------------------------------------------ helpers (also for studies)


def self_contained(html: str) -> list[str]:
    """Every src/href of an HTML file; asserts each is a data URI or an anchor and that the
    file pulls in no script, style sheet or font."""
    refs = re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']*)["']""", html)
    bad = [r for r in refs if not r.startswith(("data:", "#"))]
    assert not bad, bad
    assert "<script" not in html and "<link" not in html and "url(" not in html
    return refs


def md_table(md: str, first: str) -> list[dict]:
    """The rows of the Markdown table whose first header cell is ``first`` ({header: cell})."""
    lines = md.splitlines()
    for i, line in enumerate(lines):
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if line.startswith("|") and cells[0] == first:
            head = cells
            rows = []
            for row in lines[i + 2:]:
                if not row.startswith("|"):
                    break
                rows.append(dict(zip(head, [c.strip() for c in
                                            row.strip().strip("|").split(" | ")], strict=True)))
            return rows
    raise AssertionError(f"no table starting with {first!r}")


def first_number(cell: str) -> float:
    m = re.search(r"[-+]?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?", cell)
    assert m, cell
    return float(m.group(0).replace(",", ""))


def hours(x: float) -> str:
    """Hours as the reports write them, formatted here ("never": a limit never reached)."""
    return "never" if x == float("inf") else f"{round(x):,d} h"


def opening(md: str) -> str:
    """The first line under the report's title: the verdict line."""
    lines = [ln for ln in md.splitlines() if ln.strip()]
    assert lines[0].startswith("# "), lines[0]
    return lines[1]


def check_report(folder: Path) -> tuple[str, str]:
    """report.md and report.html exist, the HTML is self-contained and embeds every figure
    the Markdown links (each a PNG beside it); returns both texts."""
    md = (folder / "report.md").read_text(encoding="utf-8")
    html = (folder / "report.html").read_text(encoding="utf-8")
    refs = self_contained(html)
    figs = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert len([r for r in refs if r.startswith("data:image/png;base64,")]) == len(figs)
    for f in figs:
        assert (folder / f).is_file(), f
    assert "inspect at " in opening(md) or "no inspection interval" in opening(md)  # the verdict line opens every report
    return md, html


# ------------------------------------------------------------------ a design of one's own


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    """`combviz compare` of the tutorial's design and its session: two runs of a design of
    one's own (each with its report), and the comparison's report."""
    out = tmp_path_factory.mktemp("cmp") / "cmp"
    assert main(["compare", str(TUTORIAL / "wear_rig.toml"),
                 str(TUTORIAL / "heavier_press.toml"), "--out", str(out), "--quiet"]) == 0
    return out


def _summary(folder: Path) -> dict:
    return json.loads((folder / "summary.json").read_text())


def test_a_design_of_one_s_own_writes_the_generic_report(compared):
    """The tutorial's run (no hula fingers) writes report.md/report.html: verdict, group table
    (load, V, L·V; depth, limit, hours), components, the pad's wear map; no combustor
    sections.  Before issue 22 it wrote none (run_report returned without a finger)."""
    run = compared / "wear_rig"
    md, html = check_report(run)
    summ = _summary(run)
    assert hours(summ["inspection_interval_h"]) in opening(md)
    assert summ["interval_set_by"]["group"] in opening(md)
    loads = {r["group"].strip("`*◀ "): r for r in md_table(md, "group")}
    for g in ("foot", "pad"):
        d = summ["groups"][g]
        assert first_number(loads[g]["mean load"]) == pytest.approx(d["mean_load_n"], rel=1e-3)
        assert first_number(loads[g]["mean slip velocity V"]) == pytest.approx(
            1e3 * d["mean_slip_velocity_m_s"], rel=5e-3)
        assert first_number(loads[g]["L·V"]) == pytest.approx(d["mean_lv_w"], rel=5e-3)
    wear = {r["group"].strip("`*◀ "): r for r in _wear_rows(md)}
    for g in ("foot", "pad"):
        d = summ["groups"][g]
        assert first_number(wear[g]["depth limit"]) == pytest.approx(d["limit_mm"], rel=1e-3)
        assert wear[g]["hours to limit"] == hours(d["hours_to_limit"])
        assert first_number(wear[g]["depth after 8,000 h"]) == pytest.approx(
            d["wear_depth_mm"], rel=5e-3)
    assert "## Components: limits and life" in md and "## Bodies: masses and inertias" in md
    assert "## Wear map of the worst contact (`pad`)" in md  # the design's one map
    assert (run / "worst_contact_map.png").is_file()
    assert "Hula seal fingers" not in md and "For the hula ring" not in md
    assert not (run / "hula_finger_wear.png").exists()
    assert "<h2>Contact groups</h2>" in html


def _wear_rows(md: str) -> list[dict]:
    """The second table starting with "group" (the wear table)."""
    i = md.index("Wear extrapolated to")
    return md_table(md[i:], "group")


def test_compare_report_opens_with_both_verdicts_and_has_both_sides(compared):
    """report.md/html of `compare`: A's then B's interval on the opening line, both sides'
    wear per group and the L·V change, each checked against the two runs' summary.json."""
    md, _ = check_report(compared)
    a, b = _summary(compared / "wear_rig"), _summary(compared / "wear_rig_heavier_press")
    line = opening(md)
    ia, ib = hours(a["inspection_interval_h"]), hours(b["inspection_interval_h"])
    assert ia != ib and ia in line and ib in line
    assert line.index(ia) < line.index(ib)  # A first
    assert line.index("A = wear_rig") < line.index(ia) < line.index(
        "B = wear_rig_heavier_press") < line.index(ib)
    assert "## Validity" in md
    rows = {r["group"].strip("`"): r for r in md_table(md[md.index("## Wear per group"):],
                                                         "group")}
    for g in ("foot", "pad"):
        assert rows[g]["hours to limit wear_rig"] == hours(a["groups"][g]["hours_to_limit"])
        assert rows[g]["hours to limit wear_rig_heavier_press"] == hours(
            b["groups"][g]["hours_to_limit"])
    # the L·V change of the pad, (B - A) / A from the two summaries
    la, lb = a["groups"]["pad"]["mean_lv_w"], b["groups"]["pad"]["mean_lv_w"]
    change = [r for r in md_table(md, "group") if "L·V_slip" in r.get("quantity", "")]
    assert any(r["change"] == f"{100 * (lb - la) / la:+.1f} %" for r in change), change
    # the old comparison files are still written beside it
    assert (compared / "comparison.md").is_file() and (compared / "comparison.html").is_file()


# ------------------------------------------------------------------ the can report's table


def _can_record(pos: int, interval: float, *, steady: bool = True, error: str | None = None):
    if error:
        return {"position": pos, "clock_angle_deg": 0.0, "clock": "12:00",
                "result": {"error": error}}
    comps = {"nozzle": {"hours_to_limit": interval, "wear_depth_mm": 1.0, "limit_mm": 1.5},
             "floating_seal": {"hours_to_limit": interval + 1000.0, "wear_depth_mm": 0.5,
                               "limit_mm": 0.787}}
    return {"position": pos, "clock_angle_deg": 360.0 * (pos - 1) / 4, "clock": f"{pos}:00",
            "result": {"components": comps, "groups": {}, "inspection_interval_h": interval,
                       "set_by": {"group": "nozzle_liner", "component": "nozzle"},
                       "steady": {"steady": steady, "max_change": 0.05 if not steady else 0.01},
                       "depth_basis": "component", "error": None}}


def test_cans_report_rows_follow_their_can_and_flags_name_the_can(tmp_path):
    """Each can's row of the report carries that can's own interval, the verdict line the
    worst can, and a can that is not steady or failed is named in the flags (four cans, by
    hand: can 3 the shortest, can 2 not steady, can 4 failed)."""
    from combviz.report.study_reports import write_cans_report
    from combviz.studies.cans import can_rows

    intervals = {1: 9000.0, 2: 7000.0, 3: 4000.0}
    records = [_can_record(k, h, steady=k != 2) for k, h in intervals.items()]
    records.append(_can_record(4, 0.0, error="diverged at 0.1 s"))
    rows = can_rows(records, 8000.0)
    report = {"session": "x.toml", "cans": 4, "service_hours": 8000.0, "cans_table": rows,
              "severity_rule": "rule:\nsevere < S", "points": 4, "computed": 4, "failed": 1,
              "by_interval": [3, 2, 1]}
    write_cans_report(tmp_path, report, records)
    md, _ = check_report(tmp_path)
    table = {int(r["can"]): r for r in md_table(md, "can")}
    for k, h in intervals.items():
        assert table[k]["computed inspection interval"] == hours(h)
        assert table[k]["fuel nozzle: life"] == hours(h)
        assert table[k]["floating seal: life"] == hours(h + 1000.0)
    assert table[3]["rank"] == "1" and table[1]["rank"] == "3"
    assert "failed: diverged at 0.1 s" in table[4]["hula seal (worst finger): life"]
    assert hours(4000.0) in opening(md) and "can 3" in opening(md)
    flags = md[md.index("## Validity"):md.index("## Every can")]
    assert "**can 2**: not steady" in flags and "**can 4 failed**: diverged" in flags
    assert "can 1" not in flags and "can 3" not in flags
