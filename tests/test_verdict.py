"""One verdict and the validity flags that travel with the figures (issue 22, items 1 and 2).

Unit tests of ``combviz.verdict`` on summaries built by hand (the truths are the numbers
written here), then one odd MS9E session that plants every flag at once -- not steady (a
steady tolerance of 1e-6), time step too coarse (dt 1e-4 s: dt*omega 0.47 > 0.35), worn
through (a 0.4 mm finger thickness), past the limit (the nozzle passes its 1.52 mm at 8000 h
in the calibrated MS9E already) -- and checks that every output shows each: the CLI's text and
exit status, summary.json, report.md, the comparison, the can ring's and the studies' table
rows, and the browser's table data and status.

Planted bugs these catch (each tried): the early stop's "steady" silencing the window check;
a life taking the later of the limit and the wear-through hour; the Components table's
``status or "ok"``; ``run`` exiting 0 on invalid figures; the browser's rows without their
flags; the steady indicator green above the tolerance; the driver's medians taken over stuck
junctions; an assumption called calibrated that the calibration does not set.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest
import tomli_w

from combviz import verdict as vd

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- hand-built


def _comp(**kw) -> dict:
    c = {"limit_mm": 1.5, "part_size_mm": None, "wear_depth_mm": 1.0, "hours_to_limit": 12000.0,
         "hours_to_wear_through": None, "worn_through": None, "worst_junction": "j1",
         "exceeds_limit_within_service": False, "status": None}
    c.update(kw)
    return c


def _summary(**kw) -> dict:
    """A valid run: steady, accurate step, settled, nozzle sets 6,000 h; worst junction 4,000 h."""
    s = {
        "settings": {"service_hours": 8000.0, "stop": None},
        "steady": {"steady": True, "max_change": 0.001, "tolerance": 0.03,
                   "worst_contact": "c1 (L*V)"},
        "stability": {"accurate": True, "note": "fine", "worst_element": "k"},
        "installed_state": {"converged": True, "settle_converged": True, "residual_ratio": 1e-9},
        "interrupted": False,
        "depth_basis": "component",
        "inspection_interval_h": 6000.0,
        "interval_set_by": {"component": "nozzle", "junction": "nozzle_liner",
                            "group": "nozzle_liner", "set_by": "limit"},
        "inspection_intervals": {
            "component": {"hours": 6000.0, "set_by": {"component": "nozzle",
                                                      "junction": "nozzle_liner"}},
            "worst_junction": {"hours": 4000.0, "set_by": {"component": "floating_seal",
                                                           "junction": "inner_seal_tp"}}},
        "components": {"nozzle": _comp(hours_to_limit=6000.0),
                       "floating_seal": _comp(hours_to_limit=9000.0)},
    }
    s.update(kw)
    return s


def _codes(s: dict) -> list[str]:
    return [f["code"] for f in vd.flags(s)]


def test_a_valid_run_has_one_line_and_the_other_basis_only_as_a_sensitivity():
    v = vd.verdict(_summary())
    assert v["valid"] and v["flags"] == [] and v["invalid"] == []
    assert v["hours"] == 6000.0 and v["margin_h"] == -2000.0 and v["margin_pct"] == -25.0
    assert v["line"] == ("inspect at 6,000 h — set by nozzle/nozzle_liner — margin -2,000 h "
                         "(-25 %) against the 8,000 h service")
    assert "4,000" not in v["line"]  # the worst junction is no second headline
    (sens,) = v["sensitivity"]
    assert sens["basis"] == "worst_junction" and sens["hours"] == 4000.0
    assert sens["set_by"] == "floating_seal/inner_seal_tp" and "not the interval" in sens["reason"]
    assert vd.sensitivity_lines(v)[0].startswith(
        "sensitivity (worst_junction depth): 4,000 h, set by floating_seal/inner_seal_tp")


def test_the_band_joins_the_line_when_an_ensemble_ran():
    s = _summary(ensemble={"inspection_interval_h": {"best": 6000.0, "n": 5, "median": 6100.0,
                                                     "min": 5500.0, "max": 7000.0}})
    assert vd.verdict(s)["line"].endswith(
        "— band 5,500–7,000 h (median 6,100 h, 5 members)")


def test_not_steady_and_why_the_early_stop_disagrees():
    """The window check compares every contact, the early stop the groups: the stop said steady
    (two blocks within 0.5 %), the window check found 4.3 % against 3 %: not steady, saying why."""
    stop = {"stop_when_steady": True, "stopped": True, "t_s": 0.3, "changes": [0.004, 0.002],
            "tolerance": 0.005}
    s = _summary(steady={"steady": False, "max_change": 0.043, "tolerance": 0.03,
                         "worst_contact": "stop_2_aft_face (L)"},
                 settings={"service_hours": 8000.0, "stop": stop})
    (f,) = vd.flags(s)
    assert f["code"] == "not_steady" and f["valid"] is False
    assert "4.30 %" in f["message"] and "(tolerance 3 %)" in f["message"]
    assert "early stop judged the run steady" in f["message"] and "0.20 %" in f["message"]
    v = vd.verdict(s)
    assert not v["valid"] and v["line"].endswith("— NOT VALID: not_steady")
    # the early stop that never found two steady blocks is not steady either
    stop2 = {**stop, "stopped": False, "changes": [0.04, 0.02]}
    s2 = _summary(settings={"service_hours": 8000.0, "stop": stop2})
    (f2,) = vd.flags(s2)
    assert f2["code"] == "not_steady" and "no two steady blocks" in f2["message"]


def test_each_flag_from_its_own_figure():
    assert _codes(_summary(stability={"accurate": False, "note": "too coarse",
                                      "worst_element": "k"})) == ["coarse_dt"]
    # shims that did not converge have their own code (the bodies are at rest); a settle that
    # did not converge is not_settled, whatever the shims did
    assert _codes(_summary(installed_state={"converged": False, "settle_converged": True,
                                            "residual_ratio": 1e-6})) == ["shims_not_converged"]
    assert _codes(_summary(installed_state={"converged": False, "settle_converged": False,
                                            "residual_ratio": 1e-4})) == ["not_settled"]
    assert _codes(_summary(installed_state={"converged": True, "settle_converged": False,
                                            "residual_ratio": 1e-4})) == ["not_settled"]
    assert _codes(_summary(interrupted=True)) == ["interrupted"]
    past = _summary(components={"nozzle": _comp(hours_to_limit=6000.0, wear_depth_mm=1.8,
                                                exceeds_limit_within_service=True)})
    (f,) = vd.flags(past)
    assert f["code"] == "past_limit" and f["valid"] and f["where"] == "nozzle"
    assert "1.8 mm against 1.5 mm" in f["message"]
    thr = _summary(components={"hula": _comp(part_size_mm=0.4, limit_mm=0.3, worn_through=True,
                                             hours_to_limit=30000.0,
                                             hours_to_wear_through=3000.0)})
    assert _codes(thr) == ["worn_through"]
    assert vd.flags(thr)[0]["valid"] and "3,000 h" in vd.flags(thr)[0]["message"]
    for code in ("interrupted", "not_steady", "coarse_dt", "not_settled", "shims_not_converged"):
        assert code in vd.INVALID
    for code in ("worn_through", "past_limit", "outside_calibration", "calibration_off"):
        assert code not in vd.INVALID  # a result, not a model that does not hold


def test_a_limit_deeper_than_the_part_reads_the_wear_through_hour():
    """The MS9E hula: limit 2.13 mm on a 1.11 mm strip; the limit at 30,392 h, the strip worn
    through at 8,414 h: the life is 8,414 h, and it is said."""
    c = _comp(limit_mm=2.13, part_size_mm=1.11, hours_to_limit=30392.0,
              hours_to_wear_through=8414.0)
    lf = vd.life(c)
    assert lf["hours"] == 8414.0 and lf["by"] == "worn_through"
    assert "deeper than the 1.11 mm part" in lf["note"] and "8,414 h" in lf["note"]
    assert vd.life(_comp(hours_to_limit=500.0, hours_to_wear_through=900.0))["by"] == "limit"
    assert vd.life(_comp(hours_to_limit=None, hours_to_wear_through=None))["hours"] is None
    (f,) = vd.flags(_summary(components={"hula_finger": c}))
    assert f["code"] == "limit_deeper_than_part" and f["valid"]


def test_the_calibration_quality_and_outside_it():
    cal = {"source": "sessions/x.toml", "tolerance": 0.1, "within_tolerance": False,
           "rms_residual": 0.45, "converged": True,
           "outside": ["design ms9e_u, calibrated on ms9e"],
           "residuals": [{"group": "hula_side", "quantity": "v", "residual": -1.0},
                         {"group": "nozzle", "quantity": "L", "residual": 0.04}]}
    q = vd.calibration_quality(cal)
    assert q == ("calibration (sessions/x.toml): worst residual 100 % (hula_side v), rms 45 %, "
                 "outside its 10 % tolerance, optimizer converged")
    fl = vd.flags(_summary(calibration=cal))
    assert [f["code"] for f in fl] == ["calibration_off", "outside_calibration"]
    assert all(f["valid"] for f in fl)
    ok = {**cal, "within_tolerance": True, "outside": []}
    assert vd.flags(_summary(calibration=ok)) == []


def test_an_assumption_is_calibrated_only_when_the_calibration_sets_it():
    from combviz.run_report import mark_calibrated

    a = [{"key": "misalignment.tp_bore_offset_m", "calibrated": True},
         {"key": "transition_piece.aft_mount.lateral_breakaway_n", "calibrated": True},
         {"key": "stops.bracket_stiffness_n_per_m", "calibrated": False}]
    mark_calibrated(a, {"keys": ["misalignment.tp_bore_offset_m.1",
                                 "stops.bracket_stiffness_n_per_m"]})
    assert [x["calibrated"] for x in a] == [True, False, True]
    assert a[1].get("calibrated_claim") is True and "calibrated_claim" not in a[0]


def test_driver_medians_over_the_sliding_junctions_and_words_from_the_numbers():
    """Seven stuck junctions and two sliding ones: over all nine the median speed is 0 and no
    junction can be velocity-driven; over the sliding ones it is their own median."""
    from combviz.wear.driver import reference_junctions

    js = {f"f{i}": {"mean_load_n": 120.0, "mean_wear_velocity_m_s": 0.0} for i in range(7)}
    js["nozzle"] = {"mean_load_n": 150.0, "mean_wear_velocity_m_s": 2.4e-3}
    js["seal"] = {"mean_load_n": 75.0, "mean_wear_velocity_m_s": 1.8e-3}
    assert sorted(reference_junctions(js)) == ["nozzle", "seal"]
    stuck = {k: v for k, v in js.items() if k.startswith("f")}
    assert sorted(reference_junctions(stuck)) == sorted(stuck)  # none slides: all of them
    fast_heavy = {"driver": "load", "driver_basis": {"load_ratio": 7.5, "velocity_ratio": 3.0,
                                                     "harmonic_fraction": 0.99}}
    t = vd.driver_text(fast_heavy)
    assert t.startswith("load-driven") and "faster" in t and "slow" not in t
    slow = {"driver": "load", "driver_basis": {"load_ratio": 2.0, "velocity_ratio": 0.2}}
    assert "slower" in vd.driver_text(slow)


# --------------------------------------------------------------------------- one odd run


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    """The calibrated MS9E with every flag planted, run by `combviz run` (exit 4 expected):
    (summary, stdout, report.md, session path)."""
    from combviz.cli import main

    d = tmp_path_factory.mktemp("planted")
    sess = d / "planted.toml"
    sess.write_text(tomli_w.dumps({
        "name": "planted", "design": "ms9e",
        "overrides_from": [str(REPO / "sessions" / "ms9e_baseline.toml")],
        "overrides": {"hula.finger_thickness_m": 0.0004},  # the top fingers wear through
        "run": {"duration_s": 0.1, "ramp_s": 0.02, "steady_window_s": 0.05, "dt_s": 1e-4,
                "stop_when_steady": False, "steady_tolerance": 1e-6}}))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["run", str(sess), "--out", str(d / "out"), "--quiet", "--no-record"])
    summ = json.loads((d / "out" / "summary.json").read_text())
    return {"rc": rc, "summary": summ, "stdout": buf.getvalue(),
            "report": (d / "out" / "report.md").read_text(), "session": sess}


PLANTED = ("not_steady", "coarse_dt", "worn_through", "past_limit")


def test_the_planted_run_exits_4_and_every_text_shows_each_flag(planted):
    assert planted["rc"] == vd.EXIT_INVALID
    v = planted["summary"]["verdict"]
    codes = [f["code"] for f in v["flags"]]
    for code in PLANTED:
        assert code in codes, code
    assert set(v["invalid"]) == {"not_steady", "coarse_dt"}
    out, rep = planted["stdout"], planted["report"]
    assert out.splitlines()[0] == f"verdict: {v['line']}"  # the verdict first
    assert rep.split("\n\n")[1] == f"**Verdict: {v['line']}**"
    for code in PLANTED:
        assert code in out and f"`{code}`" in rep, code
    # the Components table: never "ok" for a part past its limit or worn through
    rows = {ln.split("|")[1].strip(): ln for ln in rep.splitlines() if ln.startswith("| `")}
    assert "**past its limit**" in rows["`nozzle`"] and "ok |" not in rows["`nozzle`"]
    assert "**worn through**" in rows["`hula_finger`"]


def test_compare_carries_each_sides_own_flags(planted):
    from combviz.report.compare import comparison_markdown, comparison_rows

    a = planted["summary"]
    b = copy.deepcopy(a)  # the same figures, but a valid run of B
    b.update(steady={**a["steady"], "steady": True, "max_change": 0.0},
             stability={**a["stability"], "accurate": True},
             components={k: {**c, "worn_through": False, "exceeds_limit_within_service": False,
                             "hours_to_wear_through": None, "hours_to_limit": 1e5}
                         for k, c in a["components"].items()})
    b.pop("verdict")
    b["verdict"] = vd.verdict(b)
    md = comparison_markdown(comparison_rows(a, b), a, b, "A-run", "B-run")
    head = md.split("## ")[0]
    a_part, b_part = head.split("**B = B-run:")
    for code in PLANTED:
        assert f"`{code}`" in a_part and f"`{code}`" not in b_part, code
    assert a["verdict"]["line"] in a_part and b["verdict"]["line"] in b_part


def test_study_and_can_rows_carry_the_flags(planted):
    """The same session as one study point (what cans, sweeps and uq run): its table row and
    its can row and cans.md carry the flags."""
    from combviz.design.load import read_toml
    from combviz.studies.cans import can_rows, explain
    from combviz.studies.evaluate import absolute_session, evaluate_point
    from combviz.studies.tables import flat_row

    sess = planted["session"]
    raw = absolute_session(read_toml(sess), sess.parent)
    res = evaluate_point({"session": raw, "name": "planted", "label": str(sess)})
    assert res.get("error") is None, res.get("error")
    row = flat_row({"id": "p1", "index": 0, "params": {}, "result": res}, [])
    can = can_rows([{"position": 1, "clock_angle_deg": 0.0, "clock": "12:00", "result": res}],
                   8000.0)[0]
    md = "\n".join(explain([can], 8000.0))
    for code in PLANTED:
        assert code in row["flags"] and code in can["flags"] and code in md, code
    assert row["valid"] is False and can["valid"] is False
    assert row["verdict"].endswith("NOT VALID: not_steady, coarse_dt")
    # the can's hula life is the wear-through hour (0.4 mm fingers), not the limit's
    hula = res["components"]["hula_finger"]
    assert hula["hours_to_wear_through"] < hula["hours_to_limit"]
    assert can["hula_life_h"] == pytest.approx(hula["hours_to_wear_through"], rel=1e-12)
    assert row["components.hula_finger.life_h"] == can["hula_life_h"]


def test_the_browser_table_and_status_show_the_flags(planted):
    from combviz.viewer import results as rs

    s = planted["summary"]
    rows = {r["group"]: r for r in rs.group_rows(s)}
    assert "past_limit" in rows["nozzle_liner"]["flags"]
    assert any("worn_through" in r["flags"] for g, r in rows.items() if g.startswith("hula"))
    assert all(r["limit_mm"] is not None for g, r in rows.items() if g != "liner_stops"
               or r["limit_mm"])  # the limit column is filled
    table = rs.table_html(rs.group_rows(s))
    assert "data-col='limit_mm'" in table and "data-col='worst_mm'" in table
    assert "past limit" in table
    html = rs.interval_html(s)
    assert "data-valid='false'" in html
    for code in PLANTED:
        assert f"data-code='{code}'" in html, code
    st = rs.steady_html(s)
    assert "data-steady='false'" in st and "NOT steady" in st and "#1e8449" not in st
    csv = rs.table_csv(rs.group_rows(s))
    assert "past_limit" in csv and "limit_mm" in csv.splitlines()[0]


def test_allow_invalid_exits_0_and_a_valid_short_rig_exits_0(tmp_path, capsys):
    """The tiny liner/TP demo (0.04 s, not steady): 4 without --allow-invalid, 0 with it."""
    from combviz.cli import main

    s = tmp_path / "short.toml"
    s.write_text(tomli_w.dumps({"design": "liner_tp_demo", "run": {
        "duration_s": 0.04, "ramp_s": 0.01, "steady_window_s": 0.02}}))
    assert main(["run", str(s), "--out", str(tmp_path / "a"), "--quiet", "--no-record"]) == 4
    err = capsys.readouterr().err
    assert "not valid (not_steady)" in err and "exit status 4" in err
    assert main(["run", str(s), "--out", str(tmp_path / "b"), "--quiet", "--no-record",
                 "--allow-invalid"]) == 0
    summ = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert summ["verdict"]["valid"] is False and "not_steady" in summ["verdict"]["invalid"]
    assert not math.isnan(summ["verdict"]["hours"] or 0.0)
