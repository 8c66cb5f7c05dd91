"""The MS9E / MS9E-U combustor models: geometry, installation, design differences, commands."""

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from combviz.cli import main
from combviz.combustor.build import gravity_vector, hula_group
from combviz.combustor.spec import Installation
from combviz.errors import InputError
from combviz.design.load import load_design, load_session, read_design_raw, resolve_design_path

REPO = Path(__file__).resolve().parents[1]
G = 9.80665
CANT = math.radians(13.0)


@pytest.mark.parametrize("can", range(1, 15))
def test_gravity_by_can_position(can):
    """Closed form: the machine's 'up' Z in the combustor frame of can k at clock angle
    theta = (k-1) 360/14 (clockwise looking downstream) is (-sin c cos t, sin t, cos c cos t),
    so gravity = -g Z; it keeps its magnitude and is down in the machine for every can."""
    theta = 2 * math.pi * (can - 1) / 14
    g = np.array(gravity_vector(Installation(can_position=can, cant_rad=CANT)))
    z_up = np.array([-math.sin(CANT) * math.cos(theta), math.sin(theta), math.cos(CANT) * math.cos(theta)])
    np.testing.assert_allclose(g, -G * z_up, atol=1e-12)
    assert np.linalg.norm(g) == pytest.approx(G)


def test_top_and_bottom_cans():
    top = gravity_vector(Installation(can_position=1, cant_rad=CANT))
    bottom = gravity_vector(Installation(can_position=8, cant_rad=CANT))
    assert top[2] == pytest.approx(-G * math.cos(CANT)) and top[0] > 0  # head end is higher
    assert bottom[2] == pytest.approx(G * math.cos(CANT))  # bottom can: gravity along its outward radial


def test_hula_groups_by_angle():
    groups = [hula_group(2 * math.pi * k / 44) for k in range(44)]
    assert groups.count("hula_top") == 5 and groups.count("hula_bottom") == 5
    assert groups.count("hula_side") == 10
    assert groups[0] == "hula_top" and groups[11] == "hula_side" and groups[22] == "hula_bottom"


def test_ms9e_model_holds_every_junction():
    d, _, _ = load_design("ms9e")
    # the TP as two rigid segments of its bent duct (inlet "tp", exit "tp_aft")
    assert set(d.bodies) == {"liner", "tp", "tp_aft", "inner_seal", "outer_seal"}
    assert d.joints["tp_aft_mount"].child == "tp_aft"
    assert d.springs["tp_beam_1"].body_a == "tp" and d.springs["tp_beam_1"].body_b == "tp_aft"
    fingers = [n for n in d.contacts if n.startswith("finger_")]
    assert len(fingers) == 44
    f1 = d.contacts["finger_01"]
    assert f1.type == "sphere_in_bore" and f1.body_a == "liner" and f1.body_b == "tp"
    np.testing.assert_allclose(d.contacts["finger_12"].a.center_m[1:],  # 90 deg clockwise: -y
                               [-(0.1778 + 0.0013 + 0.005), 0.0], atol=2e-4)  # on the outer wall
    assert sum(1 for c in d.contacts.values() if c.group == "nozzle_liner") == 2
    assert sum(1 for n in d.contacts if n.startswith("stop_")) == 12
    seal_junctions = {c.junction for c in d.contacts.values() if c.group == "floating_seal"}
    assert seal_junctions == {"outer_seal_nozzle", "outer_seal_tp", "inner_seal_nozzle", "inner_seal_tp"}
    j = d.joints["tp_aft_mount"]
    lbf_per_in = 4.4482216152605 / 0.0254  # N/m
    assert j.type == "chain"
    assert j.dof_values("stiffness")[:2] == pytest.approx([65700 * lbf_per_in, 11500 * lbf_per_in], rel=1e-9)
    assert j.dof_values("breakaway")[2] == pytest.approx(94.907, rel=1e-4)
    assert d.springs["tp_forward_support"].point_a_m[2] > 0  # outer radius on the MS9E
    assert d.bodies["liner"].mass_kg == pytest.approx(20.32, rel=1e-3)
    assert d.components["nozzle"].limit_m == pytest.approx(1.524e-3)


ALLOWED_MS9EU_CHANGES = {
    "name", "description",
    "liner.mass_kg", "liner.inertia_kg_m2", "liner.wall_thickness_m",
    "transition_piece.mass_kg", "transition_piece.inertia_kg_m2", "transition_piece.length_m",
    "transition_piece.forward_support.position",
    "operating_point.tp_gas_temperature_k",  # the firing temperature: 1085 / 1124 C (reference)
    # not a design change: the test's aft-frame accelerometers move with the longer TP
    "accelerometers.tp_aft_x.point_m", "accelerometers.tp_aft_y.point_m",
    "accelerometers.tp_aft_z.point_m",
}


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict) and not key.endswith("inertia_kg_m2"):
            out.update(_flat(v, key + "."))
        else:
            out[key] = v
    return out


def test_ms9eu_differs_only_where_the_reference_says():
    a = _flat(read_design_raw(resolve_design_path("ms9e")))
    b = _flat(read_design_raw(resolve_design_path("ms9e_u")))
    assert set(a) == set(b)
    changed = {k for k in a if a[k] != b[k]}
    assert changed == ALLOWED_MS9EU_CHANGES
    du, _, _ = load_design("ms9e_u")
    assert du.springs["tp_forward_support"].point_a_m[2] < 0  # inner radius
    assert du.bodies["tp"].mass_kg + du.bodies["tp_aft"].mass_kg == pytest.approx(53.48, rel=1e-3)


def test_ms9eu_baseline_reuses_the_calibrated_ms9e_values():
    e = tomllib.loads((REPO / "sessions" / "ms9e_baseline.toml").read_text())
    u = tomllib.loads((REPO / "sessions" / "ms9eu_baseline.toml").read_text())
    assert u["design"] == "ms9e_u" and e["design"] == "ms9e"
    assert u["overrides_from"] == ["ms9e_baseline.toml"]
    assert not u.get("overrides")  # never tuned on its own
    se, su = load_session(REPO / "sessions" / "ms9e_baseline.toml"), load_session(REPO / "sessions" / "ms9eu_baseline.toml")
    # run the same way, except longer (see the session file)
    assert se.run.model_copy(update={"duration_s": su.run.duration_s,
                                     "steady_window_s": su.run.steady_window_s}) == su.run
    assert su.run.duration_s >= se.run.duration_s
    fe, fu = _flat(se.raw_design), _flat(su.raw_design)
    for key in e["overrides"]:
        k = key if key in fe else key.rsplit(".", 1)[0]
        assert fe[k] == fu[k], key


def test_bad_can_position_is_reported(tmp_path):
    raw = read_design_raw(resolve_design_path("ms9e"))
    raw["installation"]["can_position"] = 15
    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps(raw))
    with pytest.raises(InputError) as ei:
        load_design(p)
    assert "installation" in str(ei.value) and "can_position 15 exceeds cans 14" in str(ei.value)


def _short_session(tmp_path, name, design, **extra):
    data = {"design": design, "run": {"duration_s": 0.2, "ramp_s": 0.06, "steady_window_s": 0.06}, **extra}
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(data))
    return p


def test_run_writes_wear_summary_and_report(tmp_path, capsys):
    s = _short_session(tmp_path, "e", "ms9e")
    out = tmp_path / "out"
    # 0.2 s does not settle the MS9E (not steady: exit 4); its outputs are the point here
    assert main(["run", str(s), "--out", str(out), "--quiet", "--allow-invalid"]) == 0
    summ = json.loads((out / "summary.json").read_text())
    for g in ("nozzle_liner", "hula_top", "hula_side", "hula_bottom", "floating_seal", "liner_stops"):
        row = summ["groups"][g]
        for k in ("mean_load_n", "mean_rubbing_velocity_m_s", "mean_lv_w", "wear_rate_mm3_per_h",
                  "wear_depth_mm", "service_hours", "limit_mm", "hours_to_limit", "driver"):
            assert k in row, (g, k)
        assert row["driver"] in ("load", "velocity")
    assert summ["inspection_interval_h"] > 0 and summ["interval_set_by"]["component"]
    rows = list(csv.DictReader((out / "contacts.csv").read_text().splitlines()))
    assert len(rows) == 70
    report = (out / "report.md").read_text()
    assert "Inspection interval" in report and "hula_finger_wear.png" in report
    for png in ("hula_finger_wear.png", "worst_finger_map.png", "worst_finger_surface.png",
                "finger1_timeseries.png"):
        assert (out / png).stat().st_size > 1000


def test_compare_two_designs(tmp_path, capsys):
    a = _short_session(tmp_path, "a", "ms9e")
    b = _short_session(tmp_path, "b", "ms9e_u")
    out = tmp_path / "cmp"
    assert main(["compare", str(a), str(b), "--out", str(out), "--quiet"]) == 0
    rows = list(csv.DictReader((out / "comparison.csv").read_text().splitlines()))
    mass = {r["group"]: r for r in rows if r["quantity"] == "mass"}
    assert float(mass["liner"]["MS9E"]) == pytest.approx(20.32, rel=1e-3)
    assert float(mass["liner"]["MS9E-U"]) == pytest.approx(31.30, rel=1e-3)
    lv = {r["group"]: r for r in rows if r["quantity"] == "lv"}
    # L·V_slip: a group stuck in the MS9E has none and no relative change; take one that slides
    r = next(x for x in lv.values() if x["MS9E"] and float(x["MS9E"]) > 0)
    change = 100 * (float(r["MS9E-U"]) - float(r["MS9E"])) / float(r["MS9E"])
    assert float(r["change_pct"]) == pytest.approx(change, abs=0.05)
    md = (out / "comparison.md").read_text()
    assert "Inspection interval" in md and "MS9E-U" in md


# the prior every calibration parameter needs (combviz/calibration/calibrate.py)
PRIOR = {"prior": 30.0, "prior_min": 0.0, "prior_max": 80.0, "reason": "test"}


def test_calibrate_recovers_a_known_parameter(tmp_path):
    """Fit lost hula preload to the side-finger load the model itself gives at 25 N lost:
    the fit must find 25 N again (within the steady-window noise)."""
    from combviz.engine.sim import simulate
    from combviz.calibration.calibrate import calibrate, group_values

    s_true = _short_session(tmp_path, "truth", "ms9e", overrides={"hula.lost_preload_n": 25.0})
    sess = load_session(s_true)
    target = group_values(simulate(sess.design))["hula_side"]["mean_load_n"]
    t = tmp_path / "targets.toml"
    t.write_text(tomli_w.dumps({
        "targets": {"hula_side": {"mean_load_n": target}},
        "parameters": {"hula.lost_preload_n": {"min": 0.0, "max": 80.0, "initial": 5.0, **PRIOR}},
        "settings": {"max_evaluations": 30, "regularization": 0.0, "run": {"duration_s": 0.2, "ramp_s": 0.06, "steady_window_s": 0.06}},
    }))
    start = _short_session(tmp_path, "start", "ms9e")
    out = tmp_path / "calibrated.toml"
    rep = calibrate(start, t, out, workers=1)
    assert rep["max_abs_residual"] < 0.005
    assert rep["parameters"]["hula.lost_preload_n"]["value"] == pytest.approx(25.0, abs=1.0)
    cal = load_session(out)  # the written session loads and carries the fit
    assert cal.session.overrides["hula.lost_preload_n"] == pytest.approx(25.0, abs=1.0)
    assert cal.session.calibration["max_abs_residual"] < 0.005


def test_calibrate_robust_points_count_in_the_fit(tmp_path):
    """Perturbed operating points (settings.robust) are run for every parameter set and their
    residuals reported; one identical to the nominal point changes nothing."""
    from combviz.calibration.calibrate import calibrate

    t = tmp_path / "targets.toml"
    freq = "operating_point.dynamic_pressure.harmonics.0.frequency_hz"
    t.write_text(tomli_w.dumps({
        "targets": {"hula_side": {"mean_load_n": 140.0}},
        "parameters": {"hula.lost_preload_n": {"min": 0.0, "max": 80.0, "initial": 5.0, **PRIOR}},
        "settings": {"max_evaluations": 12, "robust": [{freq: 175.0}],
                     "run": {"duration_s": 0.2, "ramp_s": 0.06, "steady_window_s": 0.06}},
    }))
    rep = calibrate(_short_session(tmp_path, "start", "ms9e"), t, tmp_path / "cal.toml", workers=1)
    assert rep["evaluations"] % 2 == 0  # every parameter set ran twice
    (rob,) = rep["robust"]
    assert rob["overrides"] == {freq: 175.0}
    assert rob["max_abs_residual"] == pytest.approx(rep["max_abs_residual"], abs=1e-12)
    assert load_session(tmp_path / "cal.toml").session.calibration["robust"][0]["overrides"] == {freq: 175.0}


@pytest.mark.parametrize("robust, key", [
    ({"x": 1}, "settings.robust"),
    ([{"hula.lost_preload_n": 3.0}], "settings.robust.0.hula.lost_preload_n"),
    ([{"hula.no_such_key": 3.0}], "hula.no_such_key"),
])
def test_calibrate_rejects_bad_robust_points(tmp_path, robust, key):
    from combviz.calibration.calibrate import calibrate

    t = tmp_path / "targets.toml"
    t.write_text(tomli_w.dumps({
        "targets": {"hula_side": {"mean_load_n": 140.0}},
        "parameters": {"hula.lost_preload_n": {"min": 0.0, "max": 80.0, **PRIOR}},
        "settings": {"robust": robust},
    }))
    with pytest.raises(InputError) as e:  # before any run
        calibrate(_short_session(tmp_path, "start", "ms9e"), t, tmp_path / "cal.toml", workers=1)
    assert key in str(e.value)
    assert not (tmp_path / "cal.toml").exists()


@pytest.fixture(scope="module")
def baseline_summary(tmp_path_factory):
    out = tmp_path_factory.mktemp("baseline") / "run"
    assert main(["run", str(REPO / "sessions" / "ms9e_baseline.toml"), "--out", str(out), "--quiet"]) == 0
    return json.loads((out / "summary.json").read_text())


def _targets_si():
    from combviz.units import to_si

    targets = tomllib.loads((REPO / "assets" / "targets" / "ms9e.toml").read_text())["targets"]
    # the study's "mean rubbing velocity" is its Archard V: compared with the model's slip
    # velocity (the targets file's mean_slip_velocity_m_s)
    return {g: (to_si(t["mean_load_n"], "N"), to_si(t["mean_slip_velocity_m_s"], "m/s"))
            for g, t in targets.items()}


# Targets the model (issue 21: wear and velocity from slip, structural fingers, the bent flexible TP,
# the standing-wave acoustics; eight physical parameters) does not reach after the converged fit
# (sessions/ms9e_baseline.toml): the side and bottom fingers never slip over the window (slip
# velocity 0: their circumferential rate, torsion of the bowed strip ~1e6 N/m, gives a stick range
# mu N / k of tens of microns against the micron-scale relative motion at the hula), and the
# study's 49 N top/bottom finger-load split is not reached (model: top 123 N, bottom 126 N; gravity
# through linear fingers gives at most ~18 N). Strict xfails: a change that reaches one of them must
# update this list.
_STRUCTURAL_MISSES = {
    ("hula_side", "velocity"): "side fingers stuck over the window (slip 0): compliant circumferentially",
    ("hula_bottom", "velocity"): "bottom fingers stuck over the window (slip 0)",
    ("hula_top", "load"): "no 49 N top/bottom split: top 122.7 N against 110.3 (+11 %)",
    ("hula_bottom", "load"): "no 49 N top/bottom split: bottom 126.1 N against 159.2 (-21 %)",
}


def _target_cases():
    out = []
    for group in ("nozzle_liner", "hula_side", "hula_top", "hula_bottom", "floating_seal"):
        for q in ("load", "velocity"):
            why = _STRUCTURAL_MISSES.get((group, q))
            marks = [pytest.mark.xfail(strict=True, reason=why)] if why else []
            out.append(pytest.param(group, q, marks=marks, id=f"{group}-{q}"))
    return out


@pytest.mark.parametrize("group, quantity", _target_cases())
def test_calibration_fit_residuals_on_its_own_targets(baseline_summary, group, quantity):
    """Fit quality, not validation (circular): each group's mean load and mean rubbing velocity
    are the calibration's own fit targets (assets/targets/ms9e.toml); this checks the shipped
    fit reaches them within 10 % (the issue's criterion).  The regression snapshot of these
    numbers and the checks against what was not fitted are in tests/test_validation.py."""
    g = baseline_summary["groups"][group]
    load, v = _targets_si()[group]
    if quantity == "load":
        assert g["mean_load_n"] == pytest.approx(load, rel=0.10)
    else:
        assert g["mean_slip_velocity_m_s"] == pytest.approx(v, rel=0.10)


@pytest.mark.xfail(strict=True, reason=_STRUCTURAL_MISSES[("hula_side", "velocity")])
def test_side_fingers_rub_faster_than_top_and_bottom(baseline_summary):
    """The study's pattern: side fingers rub 3.4-3.7x faster than top and bottom ones.  Circular
    like the fit check above (each group's velocity is a fit target, so is their ratio): it
    fails because those targets are missed, and is no independent check."""
    g = baseline_summary["groups"]
    side = g["hula_side"]["mean_slip_velocity_m_s"]
    assert side > 2.5 * g["hula_top"]["mean_slip_velocity_m_s"]
    assert side > 2.5 * g["hula_bottom"]["mean_slip_velocity_m_s"]


@pytest.mark.parametrize("freq_hz", [174.0, 176.0])
def test_calibration_is_not_on_a_stick_slip_cliff(freq_hz, baseline_summary):
    """At 1 Hz either side of the 175 Hz the fit was made at, every group's load and velocity
    stays within 15 % of its value at 175 Hz: the calibrated point is not a knife-edge of the
    stick-slip response (an earlier fit moved the nozzle velocity by 70 % at 176 Hz)."""
    from combviz.engine.sim import simulate
    from combviz.studies.evaluate import group_values, session_with

    key = "operating_point.dynamic_pressure.harmonics.0.frequency_hz"
    sess = session_with(REPO / "sessions" / "ms9e_baseline.toml", {key: freq_hz})
    g = group_values(simulate(sess.design))
    nominal = baseline_summary["groups"]
    for group in _targets_si():
        assert g[group]["mean_load_n"] == pytest.approx(nominal[group]["mean_load_n"], rel=0.15), group
        assert g[group]["mean_rubbing_velocity_m_s"] == pytest.approx(
            nominal[group]["mean_rubbing_velocity_m_s"], rel=0.15), group


def test_ms9eu_prediction_is_steady(tmp_path):
    """The shipped MS9E-U prediction settles within its run (its figures are not transients)."""
    out = tmp_path / "u"
    assert main(["run", str(REPO / "sessions" / "ms9eu_baseline.toml"), "--out", str(out), "--quiet",
                 "--no-record"]) == 0
    summ = json.loads((out / "summary.json").read_text())
    assert summ["steady"]["steady"], summ["steady"]
    assert summ["inspection_interval_h"] > 0


def test_wear_depths_with_the_back_computed_hardness_reproduce_the_study(baseline_summary):
    """Consistency, not validation (circular): with the default H = 0.78 GPa, which was
    back-computed from these same depths, the nozzle and floating-seal depths after 8000 h are
    within 15 % of the study's 1.78 mm and 0.86 mm (checks the Archard form, worn areas and hours
    are wired as the study's; the depth check with H from a hardness table is in
    tests/test_validation.py)."""
    g = baseline_summary["groups"]
    assert g["nozzle_liner"]["service_hours"] == 8000
    assert g["nozzle_liner"]["wear_depth_mm"] == pytest.approx(1.78, rel=0.15)
    assert g["floating_seal"]["wear_depth_mm"] == pytest.approx(0.86, rel=0.15)
    ih = baseline_summary["inspection_interval_h"]
    assert ih == min(v["hours_to_limit"] for v in g.values() if v.get("hours_to_limit"))
    assert baseline_summary["steady"]["steady"]
