"""The liner's vertical load path (issue 21 item 5): the closed-form split of its cross-axis
weight between the head (collar, stops) and the hula (``combviz.laws.statics``), checked by
hand, and the installed state of the MS9E with its misalignment offsets at zero checked
against it; the frame of each misalignment offset (the can's or the machine's).

Truths: the lever rule and moment equilibrium written out here (not combviz's numbers).
Planted bugs these catch: the hula and COG positions swapped in the moment (unequal lever arms
make the swap show), a unilateral collar that pulls, a machine-frame offset that turns with the
can (or a can-frame one that does not)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from combviz.laws.statics import beam_on_springs

REPO = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- the closed form
def test_two_springs_give_the_lever_rule_whatever_their_stiffness():
    """Supports at 0.03 m and 0.96 m, COG at 0.40 m, W = 194 N: the head carries
    W (0.96 - 0.40) / 0.93, the hula W (0.40 - 0.03) / 0.93, for any stiffnesses (a two-support
    rigid beam is statically determinate)."""
    w = 194.0
    for k in ((3.5e6, 5.1e6), (1e5, 1e8), (1e8, 1e5)):
        r = beam_on_springs([0.03, 0.96], k, w, 0.40)["reactions_n"]
        assert r[0] == pytest.approx(w * 0.56 / 0.93, rel=1e-9)
        assert r[1] == pytest.approx(w * 0.37 / 0.93, rel=1e-9)


def test_the_hula_alone_carries_the_weight_and_the_stops_the_moment():
    """Collar open (one spring, the hula at 0.96 m) and the seated stops at 0.10 m as a rotational
    spring: the hula carries W, the stops the moment -W (0.96 - 0.50) = -0.46 W about the
    stops, whatever k_theta (equilibrium alone fixes it); the rotation is that moment / k_theta."""
    w = 194.0
    for kr in (1e5, 2.7e6, 1e9):
        s = beam_on_springs([0.96], [5e6], w, 0.50, k_rot_n_m_per_rad=kr, x_rot_m=0.10)
        assert s["reactions_n"][0] == pytest.approx(w, rel=1e-9)
        assert s["moment_n_m"] == pytest.approx(-w * 0.46, rel=1e-9)
        assert s["theta_rad"] == pytest.approx(w * 0.46 / kr, rel=1e-9)


def test_three_supports_by_hand_and_a_collar_that_would_pull_is_released():
    """A rigid beam on three equal springs at 0, 1, 2 m, load W at a: the reactions are linear,
    R_i = A + B x_i, with 3A + 3B = W and 3A + 5B = W a: B = W (a - 1) / 2, A = W / 3 - B.
    a = 0.5: W (7/12, 1/3, 1/12).  a = 2.5 (past the last spring): W (-5/12, 1/3, 13/12), so
    the first would pull; as a contact (unilateral) it is released and the other two split W by
    the lever rule about 1 and 2 m: W (0, -1/2, 3/2)."""
    w, k = 90.0, 1e6
    r = beam_on_springs([0.0, 1.0, 2.0], [k, k, k], w, 0.5)["reactions_n"]
    assert r == pytest.approx([w * 7 / 12, w / 3, w / 12], rel=1e-9)
    r = beam_on_springs([0.0, 1.0, 2.0], [k, k, k], w, 2.5)["reactions_n"]
    assert r == pytest.approx([-w * 5 / 12, w / 3, w * 13 / 12], rel=1e-9)
    s = beam_on_springs([0.0, 1.0, 2.0], [k, k, k], w, 2.5, unilateral=[True, False, False])
    assert list(s["engaged"]) == [False, True, True]
    assert s["reactions_n"] == pytest.approx([0.0, -0.5 * w, 1.5 * w], rel=1e-9)


def test_an_interference_loads_the_collar_against_the_hula():
    """Collar spring k_c at x_c with interference e, hula k_h at x_h, no weight, no stop
    stiffness: the pair is a bar on two springs pushed apart at one end. Forces balance
    (R_c + R_h = 0) and moments about the collar vanish (R_h (x_h - x_c) = 0), so both are 0:
    a free bar just moves. With the stops' rotational spring it cannot: by hand,
    R_c = -R_h and R_c (x_c - x_s) + R_h (x_h - x_s) = k_theta theta."""
    kc, kh, kr, e = 3.5e6, 5.1e6, 2.7e6, 1.1e-4
    xc, xh, xs = 0.03, 0.96, 0.10
    s = beam_on_springs([xc, xh], [kc, kh], 0.0, 0.5, interference_m=[e, 0.0],
                        k_rot_n_m_per_rad=kr, x_rot_m=xs)
    rc, rh = s["reactions_n"]
    assert rc + rh == pytest.approx(0.0, abs=1e-9 * kc * e)
    assert rc * (xc - xs) + rh * (xh - xs) + s["moment_n_m"] == pytest.approx(0.0, abs=1e-9)
    # solve by hand: u = w + th d; rc = kc (e - w - th dc), rh = -kh (w + th dh)
    dc, dh = xc - xs, xh - xs
    a = np.array([[kc + kh, kc * dc + kh * dh], [kc * dc + kh * dh, kc * dc**2 + kh * dh**2 + kr]])
    w_, th = np.linalg.solve(a, [kc * e, kc * dc * e])
    assert rc == pytest.approx(kc * (e - w_ - th * dc), rel=1e-9)
    assert rc > 0 and rh < 0


# --------------------------------------------------------------------------- the MS9E installed
def _liner_supports(design):
    """The installed cross-axis forces (N, along the weight's part across the axis, + holding
    the liner up) of the collar, the hula and the stops on the liner, and the stops' moment (N m)
    about the stops' station (x_s, 0, 0) of the installed liner (it sags 61 um and pitches
    3.4e-5 rad: about a fixed point the 3 kN seated faces would add 3 kN x 74 um = 0.2 N m), and
    the ring's own couple about the hula's station; read from the contacts' forces at the
    installed state."""
    from combviz.engine import kernel as K
    from combviz.engine.sim import Simulation

    g = np.array(design.gravity.vector_m_s2)
    gp = g.copy()
    gp[0] = 0.0
    down = gp / np.linalg.norm(gp)
    sim = Simulation(design)
    try:
        sim.read_states()
        sim.compute()
        co = sim.co.copy()
        r_l, p_l = sim.body_frame("liner")  # the liner as installed (sagged, pitched)
    finally:
        sim.close()
    x_s = float(np.mean([c.a.center_m[0] for n, c in design.contacts.items()
                         if n.endswith("_aft_face")]))
    out = {"nozzle_liner": 0.0, "hula": 0.0, "liner_stops": 0.0}
    moment = np.zeros(3)
    ring = np.zeros(3)  # the hula's own couple about its station (x_h, 0, 0)
    x_h = design.meta["hula_plane_x_m"]
    for i, (n, c) in enumerate(design.contacts.items()):
        f = co[i, K.CO_FN] * co[i, K.CO_N:K.CO_N + 3] + co[i, K.CO_FT:K.CO_FT + 3]
        if c.body_a == "liner":
            fl = f
        elif c.body_b == "liner":
            fl = -f
        else:
            continue
        grp = "hula" if (c.group or "").startswith("hula") else c.group
        out[grp] = out.get(grp, 0.0) - float(fl @ down)
        if grp == "liner_stops":
            moment += np.cross(co[i, K.CO_P:K.CO_P + 3] - (p_l + r_l @ [x_s, 0.0, 0.0]), fl)
        if grp == "hula":
            ring += np.cross(co[i, K.CO_P:K.CO_P + 3] - (p_l + r_l @ [x_h, 0.0, 0.0]), fl)
    # the axis about which a positive moment lifts the aft end (x towards "up" = -down)
    axis = np.cross(down, np.array([1.0, 0.0, 0.0]))
    return out, float(moment @ axis), x_s, float(ring @ axis)


@pytest.fixture(scope="module")
def zero_offsets():
    from combviz.design.load import load_session

    ls = load_session(REPO / "sessions" / "ms9e_baseline.toml")
    raw = ls.raw_design if hasattr(ls, "raw_design") else None
    assert raw is not None
    import tomllib

    sess = tomllib.loads((REPO / "sessions" / "ms9e_baseline.toml").read_text())
    sess["overrides"]["misalignment.tp_bore_offset_m.1"] = 0.0
    sess["overrides"]["misalignment.fuel_nozzle_offset_m.1"] = 0.0
    return sess


def test_ms9e_installed_with_zero_offsets_matches_the_closed_form(tmp_path, zero_offsets):
    """The MS9E (calibrated stiffnesses, can 1) with its misalignment offsets at zero: the collar
    stays open behind its 0.25 mm clearance (the liner pivots on its seated stops, the collar at
    0.07 m from them moves 0.07 theta ~ 2 um), so the closed form is the hula alone: it carries
    the whole cross-axis weight W = m g cos(13 deg) and the stops the moment -W (x_h - x_cg).
    Tolerance 0.2 % on the forces: the 3 kN seated stop faces tilt with the liner's pitch (theta = M / k_theta
    ~ 3e-5 rad), which turns 3 kN x 3e-5 = 0.1 N (0.05 % of W) across the axis."""
    import tomli_w

    from combviz.design.load import load_session

    p = tmp_path / "zero.toml"
    sess = dict(zero_offsets)
    sess["design"] = "ms9e"
    sess.pop("calibration", None)
    p.write_text(tomli_w.dumps(sess))
    d = load_session(p).design
    f, m_stops, x_s, m_ring = _liner_supports(d)
    liner = d.bodies["liner"]
    g = np.array(d.gravity.vector_m_s2)
    w = liner.mass_kg * math.hypot(g[1], g[2])
    assert w == pytest.approx(liner.mass_kg * 9.80665 * math.cos(math.radians(13.0)), rel=1e-9)
    x_h = d.meta["hula_plane_x_m"]
    x_cg = liner.com_m[0]
    closed = beam_on_springs([x_h], [1.0], w, x_cg, k_rot_n_m_per_rad=1.0, x_rot_m=x_s)
    assert f["nozzle_liner"] == pytest.approx(0.0, abs=1e-9)
    assert f["hula"] == pytest.approx(closed["reactions_n"][0], rel=2e-3)
    # moment equilibrium about the stops: the stops' couple and the ring's own couple (the axial
    # parts of the finger forces, from the TP bore's tilt under the TP's own sag: not in the
    # rigid-beam form, measured 0.3 N m, 0.35 % of the stops') together are -W (x_h - x_cg)
    assert m_stops + m_ring == pytest.approx(closed["moment_n_m"], rel=2e-3)
    assert m_stops == pytest.approx(closed["moment_n_m"], rel=1e-2)
    assert abs(m_ring) < 1e-2 * abs(closed["moment_n_m"])
    assert abs(f["liner_stops"]) < 2e-3 * w
    # the installed state reports the same
    assert d.meta["installed"]["group_loads_n"]["nozzle_liner"] == pytest.approx(0.0, abs=1e-9)


# --------------------------------------------------------------------------- offset frames
def _inst(position, cans=14, cant_deg=13.0):
    from combviz.combustor.spec import Installation

    return Installation(can_position=position, cans=cans, cant_rad=math.radians(cant_deg))


@pytest.mark.parametrize("position", [1, 4, 8, 11])
def test_a_machine_frame_offset_stays_put_in_the_machine(position):
    """A machine-frame offset v = v_Y Y + v_Z Z (horizontal, vertical up) seen from can k at
    clock theta: the can's tangent is y_c = cos(theta) Y + sin(theta) Z and its outward radial,
    canted by c, has Z-part cos(c) cos(theta) and Y-part -cos(c) sin(theta); by hand
    y = v_Y cos(theta) + v_Z sin(theta), z = cos(c) (v_Z cos(theta) - v_Y sin(theta)).
    Unequal v_Y, v_Z so a swapped component or sign shows.  Gravity, a machine-frame vector,
    projects the same way: the frames agree with combustor.build.gravity_vector."""
    from combviz.combustor.build import can_axes_in_machine, gravity_vector, machine_to_can

    inst = _inst(position)
    th = 2 * math.pi * (position - 1) / 14
    c = math.cos(math.radians(13.0))
    vy, vz = 1.0e-4, 3.0e-4
    y, z = machine_to_can((vy, vz), inst)
    assert y == pytest.approx(vy * math.cos(th) + vz * math.sin(th), rel=1e-9, abs=1e-15)
    assert z == pytest.approx(c * (vz * math.cos(th) - vy * math.sin(th)), rel=1e-9, abs=1e-15)
    ax = can_axes_in_machine(inst)
    g_machine = np.array([0.0, 0.0, -9.80665])
    assert ax @ g_machine == pytest.approx(gravity_vector(inst), abs=1e-12)


def test_the_bottom_can_sees_a_machine_offset_reversed_and_a_can_offset_unchanged():
    """Can 8 of 14 is at 6 o'clock (theta = 180 deg): a machine-frame nozzle offset 0.3 mm up
    is 0.3 cos(c) mm towards the can's axis (-z); a can-frame one stays +0.3 mm (outward radial).
    Read from the built design (the collar spheres' centres)."""
    from combviz.combustor.build import build_design
    from combviz.combustor.spec import CombustorSpec

    raw = __import__("tomllib").loads((REPO / "assets" / "designs" / "ms9e.toml").read_text())
    raw["misalignment"]["fuel_nozzle_offset_m"] = [0.0, 3e-4]
    raw["installation"]["can_position"] = 8

    def collar_z(frame):
        r = {**raw, "misalignment": {**raw["misalignment"],
                                     "frames": {"fuel_nozzle_offset_m": frame}}}
        d = build_design(CombustorSpec.model_validate(r))
        return d["contacts"]["collar_fwd"]["a"]["center_m"][2]

    assert collar_z("can") == pytest.approx(3e-4, rel=1e-9)
    assert collar_z("machine") == pytest.approx(-3e-4 * math.cos(math.radians(13.0)), rel=1e-9)
