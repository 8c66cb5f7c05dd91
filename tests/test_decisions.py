"""The studies' decisions on inputs built by hand: uq's exceedance and its Wilson interval,
the optimizer's constraint violation and score, the can ring's severity, clock and gravity
per can, and its table rows.

Expected values are textbook values (Newcombe 1998 for Wilson intervals) or arithmetic
written out here; the study tests (tests/test_studies.py) run the same functions end to end."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from combviz.studies import cans, optimize, uq
from combviz.studies.study import ConstraintSpec, ObjectiveSpec


# --------------------------------------------------------------------------- uq
@pytest.mark.parametrize(("k", "n", "lo", "hi"), [
    # R. G. Newcombe, Statist. Med. 17 (1998) 857, Table I, method 3 (Wilson score)
    (81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605), (0, 20, 0.0, 0.1611),
    (1, 29, 0.0061, 0.1718),
    # symmetric cases: 0 of 10 and 10 of 10, 5 of 10
    (0, 10, 0.0, 0.2775), (10, 10, 0.7225, 1.0), (5, 10, 0.2366, 0.7634),
])
def test_wilson_interval_against_newcombe(k, n, lo, hi):
    a, b = uq.wilson(k, n)
    assert a == pytest.approx(lo, abs=1e-4) and b == pytest.approx(hi, abs=1e-4)


def test_wilson_of_no_samples_is_undefined():
    assert all(math.isnan(x) for x in uq.wilson(0, 0))


def test_distribution_counts_hours_short_of_the_interval():
    """Five samples (a missing one dropped), two short of 250 h, one never reaching a limit:
    p = 2/5; percentiles over the finite hours 100..400 (linear: p5 = 100 + 0.05 * 300)."""
    d = uq.distribution([100.0, 200.0, 300.0, 400.0, math.inf, None], 250.0)
    assert (d["samples"], d["exceed"], d["never"]) == (5, 2, 1)
    assert d["p_exceed"] == pytest.approx(0.4, rel=1e-12, abs=0)
    assert d["ci95"] == pytest.approx(list(uq.wilson(2, 5)), rel=1e-12, abs=0)
    assert d["p5_h"] == pytest.approx(115.0, rel=1e-12, abs=0)
    assert d["p50_h"] == pytest.approx(250.0, rel=1e-12, abs=0)
    assert d["p95_h"] == pytest.approx(385.0, rel=1e-12, abs=0)
    assert d["mean_h"] == pytest.approx(250.0, rel=1e-12, abs=0)
    assert d["min_h"] == 100.0


def test_a_sample_at_the_interval_does_not_exceed_it_and_none_is_none():
    assert uq.distribution([250.0, 250.0], 250.0)["exceed"] == 0
    assert uq.distribution([249.0, 250.0], 250.0)["exceed"] == 1
    d = uq.distribution([], 250.0)
    assert d["samples"] == 0 and d["p_exceed"] is None and d["ci95"] is None
    assert d["p50_h"] is None and d["mean_h"] is None and d["min_h"] is None
    d = uq.distribution([math.inf, math.inf], 250.0)
    assert d["never"] == 2 and d["exceed"] == 0 and d["p50_h"] is None and d["min_h"] == math.inf


# --------------------------------------------------------------------------- optimize
def _study(constraints=(), sense="maximize", q="inspection_interval_h"):
    return SimpleNamespace(objective=ObjectiveSpec(quantity=q, sense=sense),
                           constraints=[ConstraintSpec(**c) for c in constraints],
                           path=Path("study.toml"))


FIGS = {"inspection_interval_h": 6000.0, "groups": {
    "nozzle_liner": {"load_n": 8.0, "lv_w": 0.3}, "hula_side": {"load_n": 6.0, "lv_w": 0.1}}}


def test_violation_is_the_relative_shortfall_summed():
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 10.0},   # 8 < 10: 0.2
                {"quantity": "groups.hula_side.load_n", "max": 5.0},       # 6 > 5: 0.2
                {"quantity": "max_lv_w", "min": 0.1, "max": 1.0}])         # 0.3: none
    assert optimize.violation(s, FIGS) == pytest.approx(0.4, rel=1e-12, abs=0)
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 8.0, "max": 8.0}])
    assert optimize.violation(s, FIGS) == 0.0  # on the bounds is feasible
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "max": 0.0}])
    assert optimize.violation(s, FIGS) == pytest.approx(8.0 / 1e-12, rel=1e-12, abs=0)  # a 0 bound
    s = _study([{"quantity": "groups.absent.load_n", "min": 1.0}])
    assert optimize.violation(s, FIGS) is None
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 10.0},   # 0.2
                {"quantity": "groups.hula_side.load_n", "min": 7.5}])      # 0.2: both count
    assert optimize.violation(s, FIGS) == pytest.approx(0.4, rel=1e-12, abs=0)
    s = _study([{"quantity": "groups.hula_side.lv_w", "min": 0.5}])         # a bound below 1
    assert optimize.violation(s, FIGS) == pytest.approx(0.8, rel=1e-12, abs=0)
    s = _study([{"quantity": "max_lv_w", "max": 0.2, "groups": ["hula_side"]}])  # 0.1: feasible
    assert optimize.violation(s, FIGS) == 0.0


def test_score_feasible_infeasible_and_failed():
    assert optimize.score(_study(), FIGS) == (-6000.0, 6000.0, 0.0)  # maximize: minimize -h
    assert optimize.score(_study(sense="minimize"), FIGS) == (6000.0, 6000.0, 0.0)
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 10.0}])
    sc, v, viol = optimize.score(s, FIGS)
    assert (v, viol) == (6000.0, pytest.approx(0.2)) and sc == pytest.approx(1e15 + 0.2)
    assert optimize.score(_study(q="groups.absent.lv_w"), FIGS) == (1e30, None, None)
    assert optimize.score(_study(q="max_lv_w"), {"groups": {"a": {"lv_w": math.nan}}}) == \
        (1e30, None, None)
    s = _study([{"quantity": "groups.absent.load_n", "min": 1.0}])
    assert optimize.score(s, FIGS) == (1e30, 6000.0, None)
    s = _study(sense="minimize", q="max_lv_w")
    s.objective = ObjectiveSpec(quantity="max_lv_w", sense="minimize", groups=["hula_side"])
    assert optimize.score(s, FIGS) == (0.1, 0.1, 0.0)  # the objective over its groups only


def test_any_feasible_design_beats_any_infeasible_one_and_never_wears_out_is_best():
    """A design that never reaches a limit (inf hours) scores -1e14 (finite, so the optimizer
    can rank it), better than every finite interval; an infeasible design scores worse than
    any feasible one, however short its interval; a failed point is worst of all."""
    never = optimize.score(_study(), {**FIGS, "inspection_interval_h": math.inf})[0]
    assert never == -1e14
    short = optimize.score(_study(), {**FIGS, "inspection_interval_h": 1.0})[0]
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 8.0000001}])
    barely_infeasible = optimize.score(s, {**FIGS, "inspection_interval_h": 1e9})[0]
    s = _study([{"quantity": "groups.nozzle_liner.load_n", "min": 1e9}])
    very_infeasible = optimize.score(s, FIGS)[0]
    failed = optimize.score(_study(q="groups.absent.lv_w"), FIGS)[0]
    assert never < short < barely_infeasible < very_infeasible < failed
    worst_finite = optimize.score(_study(sense="minimize"),
                                  {**FIGS, "inspection_interval_h": math.inf})[0]
    assert worst_finite == 1e14 < barely_infeasible


# --------------------------------------------------------------------------- cans
@pytest.mark.parametrize(("hours", "sev"), [
    (None, "n/a"), (0.0, "severe"), (7999.0, "severe"), (8000.0, "mild"), (15999.0, "mild"),
    (16000.0, "light"), (math.inf, "light")])
def test_severity_against_the_service_hours(hours, sev):
    assert cans.severity(hours, 8000.0) == sev


@pytest.mark.parametrize(("pos", "n", "deg", "clock"), [
    (1, 14, 0.0, "12:00"), (8, 14, 180.0, "6:00"), (4, 12, 90.0, "3:00"), (2, 8, 45.0, "1:30"),
    (12, 12, 330.0, "11:00"), (14, 14, 360.0 * 13 / 14, "11:09")])
def test_clock_position_of_each_can(pos, n, deg, clock):
    assert cans.clock_angle_deg(pos, n) == pytest.approx(deg, rel=1e-12, abs=0)
    assert cans.clock_text(cans.clock_angle_deg(pos, n)) == clock


def test_clock_text_rounds_to_the_minute_and_wraps():
    assert cans.clock_text(359.99) == "12:00"
    assert cans.clock_text(0.3) == "12:01"  # 0.6 min
    assert cans.clock_text(0.2) == "12:00"  # 0.4 min
    assert cans.clock_text(-90.0) == "9:00"


@pytest.mark.parametrize(("g", "axial", "across", "clock", "faces"), [
    ((0.0, 0.0, -9.81), 0.0, 9.81, 180.0, "hula_bottom"),  # the top can: gravity down the can
    ((0.0, 0.0, 9.81), 0.0, 9.81, 0.0, "hula_top"),
    ((0.0, -9.81, 0.0), 0.0, 9.81, 90.0, "hula_side"),
    ((0.0, 9.81, 0.0), 0.0, 9.81, 270.0, "hula_side"),
    ((3.0, 0.0, -4.0), 3.0, 4.0, 180.0, "hula_bottom"),
    ((9.81, 0.0, 0.0), 9.81, 0.0, 0.0, None),  # straight down the axis: nothing across
    ((9.81, -1e-10, 0.0), 9.81, 1e-10, 0.0, None),  # below 1e-9: no direction across
    ((0.0, 0.0, -1.0), 0.0, 1.0, 180.0, "hula_bottom"),
])
def test_gravity_in_the_cans_frame(g, axial, across, clock, faces):
    out = cans.gravity_in_can(g)
    assert out["gravity_axial_m_s2"] == axial
    assert out["gravity_across_m_s2"] == pytest.approx(across, rel=1e-12, abs=0)
    assert out["gravity_across_clock_deg"] == pytest.approx(clock, abs=1e-9)
    assert out["gravity_faces"] == faces


def _rec(pos, hours, *, comps=None, error=None, g=(0.0, 0.0, -9.81)):
    comps = comps if comps is not None else {
        "nozzle": {"wear_depth_mm": 1.2, "hours_to_limit": hours, "limit_mm": 1.52},
        cans.HULA: {"wear_depth_mm": 0.3, "hours_to_limit": None, "limit_mm": 0.5,
                 "worst_junction": "finger_07"}}
    return {"position": pos, "clock_angle_deg": 0.0, "clock": "12:00", "result": {
        "components": comps, "groups": {"nozzle_liner": {"load_n": 150.0 + pos}},
        "set_by": {"component": "nozzle"}, "inspection_interval_h": hours, "depth_basis":
        "component", "gravity_m_s2": g, "error": error}}


def test_can_rows_in_position_order_with_their_severity():
    rows = cans.can_rows([_rec(3, 20000.0), _rec(1, 7000.0), _rec(2, 9000.0)], 8000.0)
    assert [r["position"] for r in rows] == [1, 2, 3]
    assert [r["severity"] for r in rows] == ["severe", "mild", "light"]
    assert [r["nozzle_severity"] for r in rows] == ["severe", "mild", "light"]
    r = rows[0]
    assert r["nozzle_liner_load_n"] == 151.0 and r["hula_side_load_n"] is None
    assert r["nozzle_wear_depth_mm"] == 1.2 and r["nozzle_limit_mm"] == 1.52
    assert r["hula_worst_finger"] == "finger_07" and "nozzle_worst_finger" not in r
    # a component that wears but reaches no limit is light, one absent stays n/a
    assert r["hula_severity"] == "light" and r["floating_seal_severity"] == "n/a"
    assert r["interval_set_by"] == "nozzle" and r["service_hours"] == 8000.0
    assert r["gravity_faces"] == "hula_bottom" and r["inspection_interval_h"] == 7000.0
    assert (r["clock_angle_deg"], r["clock"]) == (0.0, "12:00")
    assert r["nozzle_hours_to_limit"] == 7000.0 and r["hula_hours_to_limit"] is None
    assert r["depth_basis"] == "component" and r["gravity_across_m_s2"] == 9.81
    assert r["gravity_across_clock_deg"] == 180.0


def test_a_failed_can_keeps_n_a_and_its_error():
    rows = cans.can_rows([_rec(1, None, error="diverged", g=None)], 8000.0)
    r = rows[0]
    assert r["error"] == "diverged" and r["severity"] == "n/a" and r["hula_severity"] == "n/a"
    assert r["gravity_axial_m_s2"] is None and r["gravity_faces"] is None
    assert r["gravity_across_m_s2"] is None and r["gravity_across_clock_deg"] is None
