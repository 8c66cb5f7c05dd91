"""One source of truth for every figure (issue 13): the group table of the run (summary.json,
the CLI table, the report, the viewer's table and its CSV), the browser chart's data, the
studies' (can ring) figures and the per-junction definition agree for every group of a real
MS9E run; open contacts show no velocity; a gap control that never closes says so; names
("service hours" against the computed "inspection interval"); the self-contained HTML report;
the bodies' masses and inertias; the report's details."""

from __future__ import annotations

import csv
import json
import math
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from combviz import figures as fg
from combviz.report import _util as ut

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """The calibrated MS9E run once (in process, as `combviz run` does, without a recording):
    its Results, its output folder and its summary."""
    from combviz.engine.sim import simulate
    from combviz.outputs import write_outputs
    from combviz.design.load import load_session

    sess = load_session(BASELINE)
    res = simulate(sess.design, design_file=str(sess.design_path))
    out = tmp_path_factory.mktemp("figures") / "run"
    summ = write_outputs(res, out, session_name=sess.name, design_file=str(sess.design_path))
    return SimpleNamespace(res=res, out=out, summary=summ, session=sess)


def _layout(res):
    """The viewer's layout of the run's design, through the viewer's own layout_of."""
    from combviz.viewer.simthread import layout_of

    world = SimpleNamespace(
        initial_frames=lambda: ((), np.zeros((1, 3)), np.zeros((1, 3, 3)), {"ground": 0}),
        start_poses=lambda: (None, None), contact_names=list(res.contact_names))
    design = SimpleNamespace(contacts={n: SimpleNamespace(**{
        k: getattr(res.design.contacts[n], k) for k in ("group", "junction")},
        body_a="ground") for n in res.contact_names})
    return layout_of(world, design)


def _steady_history(res):
    m = res.window_mask()
    return (res.t_s[m], res.load_n[m], np.linalg.norm(res.rubbing_velocity_m_s[m], axis=2))


# --------------------------------------------------------------------------- one source


def test_per_junction_definition_from_the_contacts_csv(run):
    """The summary's group L, V, L·V are the per-junction reduction of contacts.csv, done here
    independently: junction = sums over its contacts, V = L·V / L; group = means over its
    junctions, V over the closed ones."""
    rows = list(csv.DictReader((run.out / "contacts.csv").read_text().splitlines()))
    junctions: dict[str, dict] = {}
    for r in rows:
        j = junctions.setdefault(r["junction"] or r["contact"], {"group": r["group"], "l": 0.0,
                                                                 "lv": 0.0, "lrub": 0.0})
        j["l"] += float(r["mean_load_n"])
        j["lv"] += float(r["mean_lv_w"])
        j["lrub"] += float(r["mean_l_rubbing_v_w"])
        # L·V in the tables is L·V_slip: the contact's mean load times slip speed
        assert float(r["mean_lv_w"]) == pytest.approx(float(r["mean_l_slip_w"]), rel=1e-12)
    groups: dict[str, list] = {}
    for j in junctions.values():
        groups.setdefault(j["group"], []).append(j)
    assert set(groups) == set(run.summary["groups"])
    for g, js in groups.items():
        s = run.summary["groups"][g]
        assert s["mean_load_n"] == pytest.approx(np.mean([j["l"] for j in js]), rel=1e-5), g
        assert s["mean_lv_w"] == pytest.approx(np.mean([j["lv"] for j in js]), rel=1e-5), g
        closed = [j["lv"] / j["l"] for j in js if j["l"] > 0]
        assert s["mean_slip_velocity_m_s"] == pytest.approx(np.mean(closed), rel=1e-5), g
        rub = [j["lrub"] / j["l"] for j in js if j["l"] > 0]
        assert s["mean_rubbing_velocity_m_s"] == pytest.approx(np.mean(rub), rel=1e-5), g
    # the liner stops: 3 junctions of 4 contacts, 9 of them never touch
    st = run.summary["groups"]["liner_stops"]
    assert (st["junctions"], st["contacts"], st["open_contacts"]) == (3, 12, 9)


def test_table_summary_report_viewer_studies_and_chart_agree_for_every_group(run):
    from combviz.studies.evaluate import point_figures
    from combviz.viewer import app
    from combviz.viewer import results as rs

    summ = run.summary
    groups = summ["groups"]
    wear_groups = (run.res and __import__("combviz.outputs", fromlist=["wear_result"])
                   .wear_result(run.res)).groups
    report = (run.out / "report.md").read_text()
    figs = point_figures(run.res, None)["groups"]  # what cans, sweeps and optimize keep
    viewer = {r["group"]: r for r in rs.group_rows(summ)}
    table = rs.table_html(list(viewer.values()))
    layout = _layout(run.res)
    picks = {v: k for k, v in app.chart_picks(layout).items()}
    history = _steady_history(run.res)
    for g, s in groups.items():
        L, V, LV = s["mean_load_n"], s["mean_rubbing_velocity_m_s"], s["mean_lv_w"]
        # the wear analysis' own group entry: the same numbers (computed once)
        assert wear_groups[g]["mean_load_n"] == pytest.approx(L, rel=1e-12), g
        assert wear_groups[g]["mean_rubbing_velocity_m_s"] == pytest.approx(V, rel=1e-12), g
        # the studies (can ring)
        assert figs[g]["load_n"] == pytest.approx(L, rel=1e-12), g
        assert figs[g]["rubbing_velocity_m_s"] == pytest.approx(V, rel=1e-12), g
        assert figs[g]["lv_w"] == pytest.approx(LV, rel=1e-12), g
        # the viewer's table (and its cells' exact values)
        assert viewer[g]["load_n"] == pytest.approx(L) and viewer[g]["v_mm_s"] == pytest.approx(
            1e3 * V), g
        row = re.search(rf"<tr data-group='{g}'>(.*?)</tr>", table).group(1)
        cell = float(re.search(r"data-col='v_mm_s' data-value='([^']+)'", row).group(1))
        assert cell == pytest.approx(1e3 * V, rel=1e-8), g
        # the report's group table
        line = next(ln for ln in report.splitlines() if f"(`{g}`)" in ln and "| " in ln)
        assert ut.load_dual(L) in line and ut.velocity_dual(V) in line and ut.lv_dual(LV) in line
        # the browser chart, from the steady window's samples through the app's data path:
        # its mean is the table's value (to the sampling of the exact every-step means)
        x, lv, sv = app.chart_data(layout, history, picks[("group", g)])
        assert np.mean(lv) == pytest.approx(L, rel=0.01), g
        assert np.mean(sv) == pytest.approx(1e3 * V, rel=0.01), g
        cap = app.chart_caption(("group", g), x, lv, sv)
        assert float(re.search(r"data-load-n='([^']+)'", cap).group(1)) == pytest.approx(
            L, rel=0.01)


def test_group_series_mean_is_the_table_value_on_its_own_samples():
    """On any samples, the chart's series means are exactly the per-junction reduction of
    those samples' means (a junction of two contacts, one open; a closed single one)."""
    rng = np.random.default_rng(1)
    n = 400
    load = np.zeros((n, 3))
    load[:, 0] = 100 + 20 * np.sin(np.linspace(0, 40, n))  # junction a, loaded face
    load[:, 2] = 50 + rng.random(n)  # junction b
    speed = rng.random((n, 3)) * 1e-3  # the open contact 1 "rubs" too: must not count
    groups, junctions = ["g", "g", "g"], ["a", "a", "b"]
    lser, vser = fg.group_series(load, speed, groups, junctions, "g")
    ref = fg.group_values_of(["c0", "c1", "c2"], groups, junctions, load.mean(0),
                             (load * speed).mean(0))["g"]
    assert lser.mean() == pytest.approx(ref["mean_load_n"], rel=1e-12)
    assert vser.mean() == pytest.approx(ref["mean_rubbing_velocity_m_s"], rel=1e-12)
    assert ref["open_contacts"] == 1 and ref["state"] == "closed"
    # a group of open contacts only: no velocity at all
    lo, vo = fg.group_series(np.zeros((n, 2)), speed[:, :2], ["h", "h"], ["x", "y"], "h")
    assert np.all(lo == 0) and np.all(np.isnan(vo))


# --------------------------------------------------------------------------- open contacts


def test_an_open_contact_shows_no_velocity(run):
    from combviz.viewer import app
    from combviz.viewer import results as rs

    c = run.summary["contacts"]["stop_1_fwd_face"]  # the rebound face: never touches
    assert c["state"] == "open" and c["mean_load_n"] == 0
    assert c["mean_rubbing_velocity_m_s"] is None and c["mean_slip_velocity_m_s"] is None
    assert run.summary["contacts"]["stop_1_aft_face"]["state"] == "closed"
    row = next(r for r in csv.DictReader((run.out / "contacts.csv").read_text().splitlines())
               if r["contact"] == "stop_1_fwd_face")
    assert row["state"] == "open" and row["mean_rubbing_velocity_m_s"] == "open"
    # the chart of that contact: a load line, no velocity line
    layout = _layout(run.res)
    pick = next(k for k, v in app.chart_picks(layout).items()
                if v == ("contact", "stop_1_fwd_face"))
    _, lv, sv = app.chart_data(layout, _steady_history(run.res), pick)
    assert np.all(lv == 0) and np.all(np.isnan(sv))
    assert "open" in app.chart_caption(("contact", "stop_1_fwd_face"), np.arange(3.0),
                                       np.zeros(3), np.full(3, np.nan))
    # a group that never closes: "open" in the viewer's table and CSV and in the report
    summ = {"groups": {"rebound": {"mean_load_n": 0.0, "mean_rubbing_velocity_m_s": None,
                                   "mean_lv_w": 0.0, "state": "open"}}}
    rows = rs.group_rows(summ)
    assert ">open<" in rs.table_html(rows).replace("</td>", "<").replace("open<br>", "open<")
    assert rs.table_csv(rows).splitlines()[1].split(",")[2] == "open"
    from combviz.report.report import _velocity_cell

    assert _velocity_cell(summ["groups"]["rebound"]).startswith("open")


# --------------------------------------------------------------------------- no-effect controls


def test_a_gap_that_never_closes_says_its_control_has_no_effect(run):
    from combviz.combustor.spec import CombustorSpec
    from combviz.viewer import controls as ctl

    spec = CombustorSpec.model_validate(run.session.raw_design)
    controls = ctl.controls_for(spec)
    gov = ctl.gap_contacts(controls, spec)
    fa1, lat1 = "stops.fore_aft_clearance_m[0]", "stops.lateral_clearance_m[0]"
    assert gov[fa1] == ["stop_1_fwd_face"]
    assert sorted(gov[lat1]) == ["stop_1_lateral_ccw", "stop_1_lateral_cw"]
    assert "stops.x_m" not in gov  # not a gap
    notes = ctl.no_effect_controls(gov, run.summary)
    assert notes[fa1] == "gap never closes at this design: no effect"
    # a gap that closes (its face carries load in the window): no note
    closed = json.loads(json.dumps(run.summary))
    closed["contacts"]["stop_1_lateral_cw"].update(state="closed", mean_load_n=12.0)
    notes = ctl.no_effect_controls(gov, closed)
    assert lat1 not in notes and fa1 in notes


# --------------------------------------------------------------------------- names


def test_service_hours_and_the_computed_inspection_interval_are_named_apart(run):
    from combviz.studies.cans import explain
    from combviz.studies.plots import can_ring
    from combviz.viewer import results as rs

    report = (run.out / "report.md").read_text()
    assert "Inspection interval (computed): 6," in report
    # said once as a headline: the verdict line, not a second bold interval paragraph
    assert report.count("**Verdict: inspect at 6,") == 1
    assert "**Inspection interval" not in report
    said = re.findall(r"\*\*Verdict: inspect at ([\d,]+) h", report)
    plain = re.findall(r"Inspection interval \(computed\): ([\d,]+) h", report)
    assert said == plain and len(said) == 1
    assert "service hours" in report and "service period" not in report
    sh = run.summary["settings"]["service_hours"]
    assert f"**service hours** ({ut.fmt_hours(sh)}" in report
    iv = rs.interval_html(run.summary)
    assert "Inspection interval (computed)" in iv and f"service hours (assumed period, depths " \
        f"at): {sh:,.0f} h" in iv
    rows = [{"position": k, "clock_angle_deg": 360 * (k - 1) / 14, "clock": "12:00",
             "error": None, "hula_hours_to_limit": 2e4, "hula_severity": "light",
             "floating_seal_hours_to_limit": 7e3, "floating_seal_severity": "severe",
             "nozzle_hours_to_limit": 8e3, "nozzle_severity": "mild",
             "liner_stop_hours_to_limit": 2.5e4, "liner_stop_severity": "light",
             "inspection_interval_h": 7e3, "interval_set_by": "floating_seal"}
            for k in range(1, 15)]
    fig = can_ring(rows, service_h=8000.0, thresholds="S = 8,000 h")
    texts = [t.get_text() for ax in fig.get_axes() for t in ax.texts]
    texts += [t.get_text() for ax in fig.get_axes() if ax.get_legend()
              for t in [ax.get_legend().get_title(), *ax.get_legend().get_texts()]]
    joined = "\n".join(texts)
    assert "service hours S = 8,000 h" in joined and "inspection interval I" not in joined
    assert "computed inspection interval (per can)" in joined
    md = "\n".join(explain(rows, 8000.0))
    assert "Service hours S = 8,000 h" in md and "computed inspection interval" in md


def test_every_group_and_contact_key_has_a_descriptive_name(run):
    for g in run.summary["groups"]:
        assert ut.key_name(g), g
    for c in run.summary["contacts"]:
        assert ut.key_name(c), c
    assert ut.group_label("hula_oblique").startswith("Hula seal, oblique fingers")
    assert ut.key_name("stop_1_fwd_face") == "Liner stop 1, rebound fore-aft face"


# --------------------------------------------------------------------------- reports


def test_html_report_is_self_contained_and_has_the_markdown_s_content(run):
    html = (run.out / "report.html").read_text()
    md = (run.out / "report.md").read_text()
    srcs = re.findall(r"""\b(?:src|href)\s*=\s*["']([^"']*)["']""", html)
    n_img = md.count("![")
    assert n_img >= 3 and len(srcs) == n_img
    assert all(s.startswith("data:image/png;base64,") and len(s) > 1000 for s in srcs)
    assert "<link" not in html and "<script" not in html and "url(" not in html
    for h in re.findall(r"^## (.+)$", md, re.M):
        h = re.sub(r"`([^`]*)`", r"<code>\1</code>", h.replace("&", "&amp;"))
        assert f"<h2>{h}</h2>" in html, h
    # the comparison's HTML is written the same way
    from combviz.report.html import markdown_to_html

    out = markdown_to_html("![x](missing.png)\n", folder=run.out, title="t")
    assert 'src="data:,"' in out


def test_masses_and_inertias_table_is_the_design_s(run):
    from combviz.run_report import report_summary

    rs_ = report_summary(run.summary, run.res.design)
    table = {b["body"]: b for b in rs_["bodies_table"]}
    assert set(table) == set(run.res.design.bodies)
    report = (run.out / "report.md").read_text()
    for name, body in run.res.design.bodies.items():
        assert table[name]["mass_kg"] == body.mass_kg
        t = body.inertia_tensor_assembly()
        assert table[name]["inertia_kg_m2"]["xx"] == pytest.approx(t[0, 0], rel=1e-12)
        assert table[name]["inertia_kg_m2"]["xz"] == pytest.approx(t[0, 2], rel=1e-12, abs=1e-15)
        line = next(ln for ln in report.splitlines() if ln.startswith(f"| `{name}` | "))
        assert line.split(" | ")[1] == ut.fmt(body.mass_kg, 4)
        assert line.split(" | ")[2] == ut.fmt(body.mass_kg / ut.KG_PER_LB, 4)


def test_assumptions_listed_with_their_reasons_from_the_design_file(run):
    report = (run.out / "report.md").read_text()
    sec = report.split("## Assumptions", 1)[1]
    items = [ln for ln in sec.splitlines() if ln.startswith("- ")]
    assert len(items) > 30
    # each as the design file states it (ms9e.toml: `length_m = 1.0  # assumed: typical ...`)
    assert "- `liner.length_m` = `1.0`: typical 9E liner length, not given." in items
    assert any(i.startswith("- `stops.bracket_stiffness_n_per_m`") and "3EI/h^3" in i
               and "*Calibrated*" in i for i in items)  # its derivation above the key
    assert any("fuel nozzle: a 300 mm cantilever" in i for i in items)  # the template's own


def test_report_details(run):
    from matplotlib.figure import Figure

    from combviz.report import plots
    from combviz.report.report import _no_offsets
    from combviz.viewer import controls as ctl
    from combviz.viewer import results as rs

    report = (run.out / "report.md").read_text()
    res = run.res
    st = run.summary["settings"]
    i = res.contact_index("finger_01")
    v = np.linalg.norm(res.rubbing_velocity_m_s[:, i], axis=1)
    win = (st["window_start_s"], st["window_end_s"])
    vmax = fg.steady_max(res.t_s, v, win)
    assert vmax < v.max()  # the start-up transient is higher: it is not reported
    assert ut.velocity_dual(vmax) != ut.velocity_dual(v.max())
    assert f"rubbing velocity up to {ut.velocity_dual(vmax)}" in report
    # no axis offset: a load of 120.3 N +- 1 mN reads 120.2990, not "+1.203e2" and -0.0010
    t = np.linspace(0, 0.1, 200)
    fig = plots.contact_series(t, 120.3 + 1e-3 * np.sin(300 * t), 1e-3 * np.abs(np.sin(300 * t)),
                               name="f")
    _no_offsets(fig)
    fig.canvas.draw()
    assert all(ax.yaxis.get_offset_text().get_text() == "" for ax in fig.get_axes())
    assert isinstance(fig, Figure)
    # depths to 3 significant figures; calibrated inputs rounded; no double negatives
    assert rs.fmt(1.669123, "depth_mm") == "1.67" and rs.fmt(0.79851, "depth_mm") == "0.799"
    c = ctl.Control("k", "l (µm)", "f", "p", "µm")
    assert ctl.display_text(c, 121.7292922) == "121.7"
    from combviz.report.compare import conclusion

    assert conclusion(-36.2, "more wear", "less wear") == "36 % less wear"
    assert conclusion(12.0, "more wear", "less wear") == "12 % more wear"
    assert not re.search(r"-\d+ % less", report)


def test_can_ring_shows_every_component_that_can_set_the_interval():
    from combviz.studies.plots import RING_COMPONENTS, can_ring, ring_components

    rows = [{"position": k, "clock_angle_deg": 360 * (k - 1) / 14, "clock": "", "error": None,
             **{f"{p}_hours_to_limit": 1e4 for p, *_ in RING_COMPONENTS},
             **{f"{p}_severity": "mild" for p, *_ in RING_COMPONENTS},
             "inspection_interval_h": 1e4, "interval_set_by": "floating_seal"}
            for k in range(1, 15)]
    shown = [c[0] for c in ring_components(rows)]
    assert shown == ["hula", "floating_seal", "nozzle", "liner_stop"]
    fig = can_ring(rows, service_h=8000.0, thresholds="")
    ax = fig.get_axes()[0]
    labels = [t.get_text() for t in ax.texts]
    assert sum("F 10.0k h ◀" in t for t in labels) == 14  # the seal sets it at every can
    title = ax.get_legend().get_title().get_text()
    for label in ("hula seal", "floating seal", "fuel nozzle", "liner stops"):
        assert label in title
    # one band per component per can (+ the outline): 14 x (4 + 1) patches besides the ring
    assert len(ax.patches) - 3 == 14 * 5
    assert math.isclose(len(fig.get_axes()[1].patches), 14 * 4)


def test_comparison_has_its_self_contained_html_and_no_double_negatives(tmp_path):
    from combviz.report import write_comparison

    def summ(lv, h):
        return {"groups": {"nozzle_liner": {"mean_load_n": 150.0, "mean_rubbing_velocity_m_s":
                                            lv / 150.0, "mean_lv_w": lv, "hours_to_limit": h}},
                "inspection_interval_h": h, "interval_set_by": "nozzle_liner",
                "masses_kg": {"liner": 20.3}}

    md, _ = write_comparison(tmp_path, a=summ(0.40, 6000.0), b=summ(0.256, 9000.0),
                             name_a="A", name_b="B")
    text = md.read_text()
    assert "36 % less wear" in text and "-36 % less" not in text
    assert "Inspection interval (computed)" in text
    html = (tmp_path / "comparison.html").read_text()
    assert "36 % less wear" in html and "src=" not in html and "<link" not in html
