"""The installed state (static equilibrium before the dynamics), Mindlin tangential stiffness,
Hertz contacts with a structure in series, and the combustor's pressure resultants, each
against a hand calculation that combviz did not produce.

Tolerances: the settle stops when the largest residual force is below 1e-5 of a body's weight
(``Settle.tolerance``), so a static force or deflection it gives is good to ~1e-5 relative;
1e-4 leaves room for the relaxation's last decaying velocity.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from combviz.engine import kernel as K
from combviz.engine.sim import Simulation
from combviz.design.load import load_session
from combviz.design.model import Design

G = 9.80665
E, NU = 200e9, 0.3


def _tripod(*, com_xy=(0.03, 0.01), mass=12.0, k=2e6, friction=None, settle=True) -> dict:
    """A rigid plate on three linear sphere-on-flat contacts (a statically determinate tripod)."""
    feet = [(0.2, 0.0), (-0.1, 0.15), (-0.1, -0.15)]
    contacts = {}
    for i, (x, y) in enumerate(feet):
        contacts[f"foot_{i}"] = {
            "type": "sphere_plane", "body_a": "plate", "body_b": "ground", "group": "feet",
            "a": {"center_m": [x, y, 0.0], "radius_m": 0.01},
            "b": {"point_m": [x, y, -0.01], "normal": [0.0, 0.0, 1.0]},
            "normal": {"law": "linear", "stiffness_n_per_m": k, "damping_n_s_per_m": 0.0},
            "friction": friction or {"law": "none"},
        }
    return {
        "name": "tripod", "gravity": {"vector_m_s2": [0.0, 0.0, -G]},
        "bodies": {"plate": {"mass_kg": mass, "com_m": [*com_xy, 0.02],
                             "inertia_kg_m2": {"xx": 0.05, "yy": 0.05, "zz": 0.09}}},
        "contacts": contacts,
        # a static press (and a dynamic part, ramped on) at the COM, besides the weight
        "loads": {"press": {"body": "plate", "kind": "force", "direction": [0.0, 0.0, -1.0], "frame": "world",
                            "static": 50.0, "ramp": True,
                            "harmonics": [{"amplitude": 5.0, "frequency_hz": 100.0}]}},
        "run": {"duration_s": 0.02, "dt_s": 5e-5, "ramp_s": 0.01},
        "settle": {"enabled": settle, "frictionless_groups": ["feet"]},
    }


def _loads(sim) -> np.ndarray:
    sim.read_states()
    sim.compute()
    return sim.co[:, K.CO_FN].copy()


def test_settle_gives_the_tripods_statics_by_hand():
    """Three supports carry a weight in the proportions of the COM's barycentric coordinates in
    the triangle of the feet, whatever their stiffness; each sinks by its load / k."""
    raw = _tripod()
    sim = Simulation(Design.model_validate(raw))
    try:
        info = sim.installed
        fn = _loads(sim)
        feet = np.array([(0.2, 0.0), (-0.1, 0.15), (-0.1, -0.15)])
        c = np.array(raw["bodies"]["plate"]["com_m"][:2])
        # barycentric coordinates by hand: solve [x; y; 1] = sum w_i [x_i; y_i; 1]
        a = np.vstack([feet.T, np.ones(3)])
        w = np.linalg.solve(a, np.array([*c, 1.0]))
        expected = w * (12.0 * G + 50.0)
        assert info["converged"]
        assert info["residual_ratio"] < 1e-5
        np.testing.assert_allclose(fn, expected, rtol=1e-4)
        # the plate sinks by the weighted mean indentation at its COM: sum w_i F_i / k
        dz = info["com_displacement_m"]["plate"][2]
        assert dz == pytest.approx(-float(w @ (expected / 2e6)), rel=1e-4)
        # the run starts from it, at rest, with the static loads on while the dynamic part ramps:
        # the first sample's loads are the installed ones (a ramp of the static load would
        # start them at the weight alone)
        res = sim.run()
        np.testing.assert_allclose(res.load_n[0], expected, rtol=1e-4)
    finally:
        sim.close()


def test_without_settle_the_run_starts_weightless():
    sim = Simulation(Design.model_validate(_tripod(settle=False)))
    try:
        assert sim.installed is None
        assert np.allclose(_loads(sim), 0.0)  # at assembly the feet just touch
    finally:
        sim.close()


def test_settled_slider_under_gravity_sits_at_m_g_over_k():
    """A body on a vertical slider joint with a spring: the multibody path of the settle."""
    raw = {
        "name": "slider", "gravity": {"vector_m_s2": [0.0, 0.0, -G]},
        "bodies": {"box": {"mass_kg": 3.0, "inertia_kg_m2": {"xx": 0.01, "yy": 0.01, "zz": 0.01}}},
        "joints": {"rail": {"type": "slider", "parent": "ground", "child": "box", "origin_m": [0.0, 0.0, 0.0],
                            "axis": [0.0, 0.0, 1.0], "stiffness": 4e4}},
        "run": {"duration_s": 0.02, "dt_s": 5e-5},
        "settle": {"enabled": True, "max_duration_s": 2.0},
    }
    sim = Simulation(Design.model_validate(raw))
    try:
        _, joints = sim.state_of_bodies()
        assert sim.installed["converged"]
        assert joints["rail"][0] == pytest.approx(-3.0 * G / 4e4, rel=1e-4)
    finally:
        sim.close()


def _mindlin_block(series=None, tangential_n=20.0, normal_n=300.0) -> dict:
    """A block held on a flat by a static normal load through one Hertz sphere, pushed
    sideways by a static force below mu N (it sticks: the stick spring carries the force)."""
    fr = {"law": "bristle", "mu_static": 0.5, "tangential_stiffness": "mindlin"}
    if series:
        fr["series_stiffness_n_per_m"] = series
    return {
        "name": "mindlin", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "materials": {"steel": {"youngs_modulus_pa": E, "poisson_ratio": NU}},
        "bodies": {"block": {"mass_kg": 1.0, "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}}},
        "contacts": {"seat": {
            "type": "sphere_plane", "body_a": "block", "body_b": "ground", "group": "seat",
            "a": {"center_m": [0.0, 0.0, 0.0], "radius_m": 0.005},
            "b": {"point_m": [0.0, 0.0, -0.005], "normal": [0.0, 0.0, 1.0]},
            "materials": ["steel", "steel"], "normal": {"law": "hertz", "damping_n_s_per_m": 50.0},
            "friction": fr}},
        "loads": {"press": {"body": "block", "kind": "force", "direction": [0.0, 0.0, -1.0], "frame": "world",
                            "static": normal_n},
                  # at the contact's height: push and friction in line, no torque to roll it
                  "push": {"body": "block", "kind": "force", "direction": [1.0, 0.0, 0.0], "frame": "world",
                           "point_m": [0.0, 0.0, -0.005], "static": tangential_n}},
        "run": {"duration_s": 0.01, "dt_s": 2e-5},
        "settle": {"enabled": True, "max_duration_s": 2.0, "damping_rate_per_s": 2000.0},
    }


@pytest.mark.parametrize("series", [None, 5e6])
def test_mindlin_stick_stiffness_by_hand(series):
    """The stuck contact's elastic tangential displacement is u = T / k_t with k_t = 8 G* a,
    a = (3 N R / 4 E*)^(1/3) (Johnson eqs. 4.22, 7.40), in series with the structure:
    1/k = 1/k_t + 1/k_s.  (u is the stick spring's stretch: while the normal load built up the
    block first slid, so its displacement from the assembly includes slip.)"""
    sim = Simulation(Design.model_validate(_mindlin_block(series)))
    try:
        assert sim.installed["converged"]
        ux = float(sim.cs[0, 0])  # the stick spring's stretch (block a's point relative to the flat)
        assert sim.cs[0, 3] == 1.0  # stuck
    finally:
        sim.close()
    e_star = 1.0 / (2 * (1 - NU**2) / E)
    g = E / (2 * (1 + NU))
    g_star = 1.0 / (2 * (2 - NU) / g)
    a = (3 * 300.0 * 0.005 / (4 * e_star)) ** (1 / 3)
    k_t = 8 * g_star * a
    k = k_t if series is None else 1 / (1 / k_t + 1 / series)
    assert ux == pytest.approx(20.0 / k, rel=2e-3)  # the normal load settles to 1e-5; a^(1/3)


def test_hertz_in_series_with_a_bracket_by_hand():
    """delta = (F/k_h)^(2/3) + F/k_s, k_h = 4/3 E* sqrt(R)."""
    raw = copy.deepcopy(_mindlin_block(tangential_n=0.0))
    raw["contacts"]["seat"]["friction"] = {"law": "none"}
    raw["contacts"]["seat"]["normal"]["series_stiffness_n_per_m"] = 2e7
    sim = Simulation(Design.model_validate(raw))
    try:
        dz = sim.installed["com_displacement_m"]["block"][2]
    finally:
        sim.close()
    e_star = 1.0 / (2 * (1 - NU**2) / E)
    kh = 4 / 3 * e_star * math.sqrt(0.005)
    assert -dz == pytest.approx((300.0 / kh) ** (2 / 3) + 300.0 / 2e7, rel=1e-4)


# ---------------------------------------------------------------------- the combustor
@pytest.fixture(scope="module")
def ms9e():
    return load_session("sessions/ms9e_baseline.toml").design


def test_pressure_resultants_from_the_geometry_by_hand():
    """F2 acts on the TP's inlet end (its bore section), F3 on its aft frame (height x 2 pi r /
    14); under the travelling-wave alternative (operating_point.acoustics.model) the phases
    are delays omega x / c with c = sqrt(gamma R T) (the standing model: tests/test_acoustics.py);
    the dynamic pressure pushes the dome and the aft frame upstream (phase + pi) and the TP's
    inlet end downstream; F2 along the combustor axis (no lateral part)."""
    import tomllib

    from combviz.studies.evaluate import session_with

    with open("assets/designs/ms9e.toml", "rb") as fh:
        spec = tomllib.load(fh)
    d_liner = 14 * 0.0254
    r_bore = d_liner / 2 + 1.3e-3 + 0.005 + 0.005  # flow radius + wall + finger height + sphere
    x_tp0 = 1.0 - 0.10  # liner length - overlap
    f = 175.0
    c_liner = math.sqrt(1.3 * 287.0 * (1650 + 273.15))
    c_tp = math.sqrt(1.3 * 287.0 * (1085 + 273.15))
    loads = session_with("sessions/ms9e_uncalibrated.toml",  # the design's own gas temperatures
                         {"operating_point.acoustics.model": "travelling"}, install=False).design.loads
    assert spec["transition_piece"]["length_m"] == 0.80
    assert loads["F2"].area_m2 == pytest.approx(math.pi * r_bore**2, rel=1e-9)
    assert loads["F3"].area_m2 == pytest.approx(0.20 * 2 * math.pi * 0.89 / 14, rel=1e-9)
    assert list(loads["F2"].direction) == pytest.approx([1.0, 0.0, 0.0])
    c13 = math.radians(13.0)
    assert list(loads["F3"].direction) == pytest.approx([math.cos(c13), 0.0, math.sin(c13)])
    psi = 2 * math.pi * f * x_tp0 / c_liner
    xi = 2 * math.pi * f * (x_tp0 / c_liner + 0.80 / c_tp)
    phase = {n: loads[n].harmonics_si()[0][2] for n in ("F1", "F2", "F3")}
    assert phase["F1"] == pytest.approx(math.pi)
    assert phase["F2"] == pytest.approx(psi, rel=1e-9)
    assert phase["F3"] == pytest.approx(xi + math.pi, rel=1e-9)


def test_ms9eu_phases_follow_its_longer_tp():
    """Travelling-wave alternative: same calibrated liner gas (the MS9E-U takes the MS9E
    calibration), a TP 381 mm longer with its own firing temperature: xi grows by
    omega (L_u / c_u - L / c)."""
    from combviz.studies.evaluate import session_with

    trav = {"operating_point.acoustics.model": "travelling"}
    ms9e = session_with("sessions/ms9e_baseline.toml", trav, install=False).design
    u = session_with("sessions/ms9eu_baseline.toml", trav, install=False).design
    c_tp_u = math.sqrt(1.3 * 287.0 * (1124 + 273.15))
    c_tp = math.sqrt(1.3 * 287.0 * (1085 + 273.15))
    d_xi = (u.loads["F3"].harmonics_si()[0][2] - ms9e.loads["F3"].harmonics_si()[0][2])
    assert d_xi == pytest.approx(2 * math.pi * 175.0 * (1.181 / c_tp_u - 0.80 / c_tp), rel=1e-9)
    assert u.loads["F2"].harmonics_si()[0][2] == pytest.approx(ms9e.loads["F2"].harmonics_si()[0][2])


def test_ms9e_installed_state_balances_the_liner_by_hand(ms9e):
    """At the installed state the contact forces on the liner, its static load F1 and its weight
    add up to zero (equilibrium), the stop gaps are the declared clearances, and every body's
    residual force is below 1e-5 of its weight."""
    inst = ms9e.meta["installed"]
    assert inst["converged"] and inst["residual_ratio"] < 1e-5
    sim = Simulation(ms9e)
    try:
        fn_all = _loads(sim)
        co = sim.co
        names = list(ms9e.contacts)
        total = np.zeros(3)
        for i, n in enumerate(names):
            c = ms9e.contacts[n]
            f = fn_all[i] * co[i, K.CO_N:K.CO_N + 3] + co[i, K.CO_FT:K.CO_FT + 3]  # on body a
            if c.body_a == "liner":
                total += f
            elif c.body_b == "liner":
                total -= f
            if c.group == "liner_stops" and c.clearance_m:
                assert -co[i, K.CO_DELTA] == pytest.approx(c.clearance_m, abs=1e-7)
        g = np.array(ms9e.gravity.vector_m_s2)
        f1 = ms9e.loads["F1"].static_si() * ms9e.loads["F1"].area_m2
        total += ms9e.bodies["liner"].mass_kg * g + f1 * np.array([1.0, 0.0, 0.0])
        assert np.linalg.norm(total) < 1e-3 * ms9e.bodies["liner"].mass_kg * G
    finally:
        sim.close()


def test_an_interference_at_assembly_is_an_input_error_not_a_time_step(tmp_path, capsys):
    """A TP bore 5 mm off its liner (within the 10 mm hula gap, so the bound on offsets lets it
    through) overlaps the fingers by more than max_penetration_m before anything moves: one
    message naming the contact, the overlap and the session's key that placed it, at its line,
    exit 2 (it used to blame the time step, exit 3)."""
    from combviz.cli import main

    s = tmp_path / "off.toml"
    s.write_text('design = "ms9e"\n[overrides]\n"misalignment.tp_bore_offset_m.1" = 0.005\n')
    assert main(["check", str(s)]) == 2
    err = capsys.readouterr().err
    assert "interferes by" in err and "finger_" in err and "time step" not in err
    assert f"{s}:3: key 'overrides.\"misalignment.tp_bore_offset_m.1\"'" in err
    assert "(got 0.005)" in err


def test_settle_names_only_existing_groups_and_bodies():
    from pydantic import ValidationError

    raw = _tripod()
    raw["settle"]["frictionless_groups"] = ["feet", "fingers"]
    with pytest.raises(ValidationError, match="'fingers', not a contact group"):
        Design.model_validate(raw)
    raw = _tripod()
    raw["settle"]["initial"] = {"lid": {"com_m": [0.0, 0.0, 0.0]}}
    with pytest.raises(ValidationError, match="'lid' is not a body"):
        Design.model_validate(raw)


def test_report_says_when_the_installed_state_is_not_settled():
    from combviz.report.report import _installed_section

    base = {"settle_steps": 20000, "residual_ratio": 3e-3, "converged": True,
            "com_displacement_m": {"liner": [1e-5, 0.0, -2e-5]},
            "transverse_displacement_m": {"liner": 2e-5}}
    ok = "\n".join(_installed_section({"installed_state": {**base, "settle_converged": True}}))
    bad = "\n".join(_installed_section({"installed_state": {**base, "settle_converged": False}}))
    assert "did not reach its tolerance" in bad and "did not reach" not in ok
    assert "| liner | 20.0 µm | +10.0, +0.0, -20.0 µm |" in ok
    assert _installed_section({}) == []


def test_settle_damps_a_multibody_whose_base_moves():
    """The tripod plate carrying a box on a vertical slider spring: the plate is the base of a
    multibody (it moves), the box a link. Both settle: the slider sits at m_box g / k and the feet
    carry plate + box in the barycentric shares of their common COM."""
    raw = _tripod()
    raw["loads"] = {}
    raw["bodies"]["box"] = {"mass_kg": 3.0, "com_m": [0.0, 0.0, 0.1],
                            "inertia_kg_m2": {"xx": 0.01, "yy": 0.01, "zz": 0.01}}
    raw["joints"] = {"post": {"type": "slider", "parent": "plate", "child": "box",
                              "origin_m": [0.0, 0.0, 0.1], "axis": [0.0, 0.0, 1.0],
                              "stiffness": 4e4}}
    raw["settle"]["max_duration_s"] = 2.0
    sim = Simulation(Design.model_validate(raw))
    try:
        assert sim.installed["converged"], sim.installed
        _, joints = sim.state_of_bodies()
        fn = _loads(sim)
    finally:
        sim.close()
    assert joints["post"][0] == pytest.approx(-3.0 * G / 4e4, rel=1e-3)
    feet = np.array([(0.2, 0.0), (-0.1, 0.15), (-0.1, -0.15)])
    com = (12.0 * np.array([0.03, 0.01]) + 3.0 * np.zeros(2)) / 15.0
    w = np.linalg.solve(np.vstack([feet.T, np.ones(3)]), np.array([*com, 1.0]))
    np.testing.assert_allclose(fn, w * 15.0 * G, rtol=1e-3)
