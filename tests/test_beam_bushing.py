"""The bushing's rotational stiffness (engine.kernel ``_bushing_torque``) against closed forms,
run through combviz's own simulation; and the split of the TP into beam-joined segments
(combustor.build) against the reference's total mass, COM and inertia."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from combviz.engine.sim import simulate
from combviz.design.load import load_design_dict


def _design(raw: dict):
    return load_design_dict(raw, file=Path("<test>"))


# --------------------------------------------------------------------------- torsion pendulum


def test_rotational_bushing_torsion_frequencies_about_tilted_axes():
    """A rigid body on a bushing to ground with rotational stiffnesses kr = (40, 90, 250) N m/rad
    about three axes turned by (0.3, -0.5, 0.7) rad (the body's principal axes along them,
    I = (0.020, 0.025, 0.040) kg m^2), launched with angular velocity w0 (body-axis components
    (2, -3, 5) mrad/s): each axis is an undamped torsion pendulum,
    theta_k(t) = w0_k / w_k sin(w_k t), w_k = sqrt(kr_k / I_k) = 44.7, 60.0, 79.1 rad/s.
    Unequal kr and I per axis: a swap of axes, of kr against I, or the sign of the restoring
    torque shows.  Amplitudes ~ 6e-5 rad: the gyroscopic coupling (I_j - I_k) w_j w_k is
    O(theta^2) and the vee() approximation O(theta^3) -- both below 1e-8 of the amplitude.
    Tolerance 2e-3 of the amplitude: symplectic Euler's phase error w t (w dt)^2 / 24 at
    w = 79 rad/s, t = 0.5 s, dt = 1e-4 is 1.0e-4; with 20x margin."""
    rpy = (0.3, -0.5, 0.7)
    r0 = Rotation.from_euler("xyz", rpy).as_matrix()  # columns: the body's principal axes
    kr, inertia = np.array([40.0, 90.0, 250.0]), np.array([0.020, 0.025, 0.040])
    w0_body = np.array([2e-3, -3e-3, 5e-3])
    raw = {
        "name": "torsion", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"b": {"mass_kg": 2.0, "com_m": [0.1, 0.2, 0.3],
                         "inertia_kg_m2": {"xx": inertia[0], "yy": inertia[1], "zz": inertia[2]},
                         "inertia_axes_rpy_rad": list(rpy),
                         "angular_velocity_rad_s": (r0 @ w0_body).tolist()}},
        "springs": {"pivot": {"kind": "bushing", "body_a": "ground", "body_b": "b",
                              "point_a_m": [0.1, 0.2, 0.3], "point_b_m": [0.1, 0.2, 0.3],
                              "stiffness_n_per_m": 1e4, "axes": r0.T.tolist(),
                              "rotational_stiffness_n_m_per_rad": kr.tolist()}},
        "run": {"duration_s": 0.5, "dt_s": 1e-4, "sample_rate_hz": 2000},
    }
    res = simulate(_design(raw))
    rp = Rotation.from_quat(res.body("b")[:, 3:7]).as_matrix()
    rel = np.einsum("ij,njk,kl->nil", r0.T, rp @ rp[0].T, r0)  # rotation in the bushing axes
    theta = np.stack([rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0],
                      rel[:, 1, 0] - rel[:, 0, 1]], axis=1) / 2
    w = np.sqrt(kr / inertia)
    for k in range(3):
        amp = abs(w0_body[k]) / w[k]
        cf = w0_body[k] / w[k] * np.sin(w[k] * res.t_s)
        assert np.abs(theta[:, k] - cf).max() < 2e-3 * amp, k
    # the translational bushing at the COM is not excited
    assert np.abs(res.body("b")[:, :3] - [0.1, 0.2, 0.3]).max() < 1e-12


# --------------------------------------------------------------------------- two-link cantilever


def test_two_segment_cantilever_static_tip_deflection():
    """Two rigid links (L1 = 0.30 m, L2 = 0.50 m along x) on rotational springs about y: kr1 =
    2000 N m/rad at the root (to ground), kr2 = 700 N m/rad at the joint, translations held by
    bushings (kz1 = 4e6, kz2 = 1e6 N/m).  A tip force P = 3 N along z.  Small-rotation statics
    (moment at the root P (L1 + L2), at the joint P L2):
    delta_tip = P (L1 + L2)^2 / kr1 + P L2^2 / kr2 + P / kz1 + P / kz2 = 1.2964e-3 m.
    Swapping kr1 and kr2 gives 3.02e-3 m, L1 and L2 1.21e-3 m.  Rotations ~ 1e-3 rad: the
    geometric nonlinearity is ~ theta^2 ~ 1e-6.  Damped (rotational c at ~ 0.5 critical) and
    settled over 1.5 s (~ 20 time constants): tolerance 1e-3 relative."""
    l1, l2, kr1, kr2, kz1, kz2, p = 0.30, 0.50, 2000.0, 700.0, 4e6, 1e6, 3.0
    i1, i2 = 2e-3, 3e-3  # about y of each link's COM
    m1, m2 = 0.4, 0.6
    body = lambda m, i, x: {"mass_kg": m, "com_m": [x, 0.0, 0.0],  # noqa: E731
                            "inertia_kg_m2": {"xx": i / 4, "yy": i, "zz": i}}
    raw = {
        "name": "cantilever", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"s1": body(m1, i1, l1 / 2), "s2": body(m2, i2, l1 + l2 / 2)},
        "springs": {
            "root": {"kind": "bushing", "body_a": "ground", "body_b": "s1",
                     "point_a_m": [0.0, 0.0, 0.0], "point_b_m": [0.0, 0.0, 0.0],
                     "stiffness_n_per_m": [kz1, kz1, kz1], "damping_n_s_per_m": 200.0,
                     "rotational_stiffness_n_m_per_rad": [kr1, kr1, kr1],
                     "rotational_damping_n_m_s_per_rad": [2.0, 2.0, 2.0]},
            "joint": {"kind": "bushing", "body_a": "s1", "body_b": "s2",
                      "point_a_m": [l1, 0.0, 0.0], "point_b_m": [l1, 0.0, 0.0],
                      "stiffness_n_per_m": [kz2, kz2, kz2], "damping_n_s_per_m": 100.0,
                      "rotational_stiffness_n_m_per_rad": [kr2, kr2, kr2],
                      "rotational_damping_n_m_s_per_rad": [1.0, 1.0, 1.0]}},
        "loads": {"tip": {"body": "s2", "kind": "force", "direction": [0.0, 0.0, 1.0],
                          "frame": "world", "point_m": [l1 + l2, 0.0, 0.0], "static": p}},
        "run": {"duration_s": 1.5, "dt_s": 5e-5, "ramp_s": 0.1, "sample_rate_hz": 1000},
    }
    res = simulate(_design(raw))
    s2 = res.body("s2")
    rp = Rotation.from_quat(s2[-1, 3:7]).as_matrix() @ Rotation.from_quat(s2[0, 3:7]).as_matrix().T
    tip = s2[-1, :3] + rp @ (np.array([l1 + l2, 0.0, 0.0]) - s2[0, :3])
    expected = p * (l1 + l2) ** 2 / kr1 + p * l2**2 / kr2 + p / kz1 + p / kz2
    assert tip[2] == pytest.approx(expected, rel=1e-3)
    # and the root's rotation is the root moment over kr1
    s1 = res.body("s1")
    r1 = Rotation.from_quat(s1[-1, 3:7]).as_matrix() @ Rotation.from_quat(s1[0, 3:7]).as_matrix().T
    assert -r1[0, 2] == pytest.approx(p * (l1 + l2) / kr1, rel=1e-3)  # about -y lifts the tip


# --------------------------------------------------------------------------- sections


def test_tube_section_against_the_exact_annulus():
    """Thin tube (r = 0.19 m, t = 1.6 mm) against the exact annulus r +- t/2 (relative to the thin-wall I):
    I_exact = pi/4 ((r + t/2)^4 - (r - t/2)^4) = pi r^3 t + pi r t^3 / 4, so the thin-wall I
    is low by exactly t^2 / (4 r^2) relative; A is exact (pi ((r+t/2)^2 - (r-t/2)^2) = 2 pi r t);
    J = 2 I for a circle."""
    from combviz.laws.beam import tube_section

    r, t = 0.19, 1.6e-3
    a, i, j = tube_section(r, t)
    i_exact = math.pi / 4 * ((r + t / 2) ** 4 - (r - t / 2) ** 4)
    assert a == pytest.approx(math.pi * ((r + t / 2) ** 2 - (r - t / 2) ** 2), rel=1e-12)
    assert (i_exact - i) / i == pytest.approx(t**2 / (4 * r**2), rel=1e-6)
    assert j == pytest.approx(2 * i, rel=1e-12)


def test_box_section_against_the_exact_hollow_rectangle():
    """Thin box, mean-line h = 0.20 m (bending strain along h), w = 0.40 m, t = 1.6 mm, against
    the exact hollow rectangle (outer h + t by w + t, inner h - t by w - t):
    I_h = ((w+t)(h+t)^3 - (w-t)(h-t)^3) / 12 -- the thin-wall form drops terms of order
    (t/h)^2 relative: tolerance 3 (t/h)^2 = 1.9e-4.  Unequal h and w: a swap of I_h and I_w
    (2.9x apart here) shows."""
    from combviz.laws.beam import box_section

    h, w, t = 0.20, 0.40, 1.6e-3
    a, i_h, i_w, _ = box_section(h, w, t)
    ex = lambda b, d: ((b + t) * (d + t) ** 3 - (b - t) * (d - t) ** 3) / 12  # noqa: E731
    assert a == pytest.approx((w + t) * (h + t) - (w - t) * (h - t), rel=1e-12)
    assert i_h == pytest.approx(ex(w, h), rel=3 * (t / h) ** 2)
    assert i_w == pytest.approx(ex(h, w), rel=3 * (t / h) ** 2)
    assert i_w / i_h > 2.5


# --------------------------------------------------------------------------- the bent TP


def _spec(design: str, **tp):
    import copy

    from combviz.combustor.spec import CombustorSpec
    from combviz.design.load import load_design

    _, raw, _ = load_design(design, install=False)
    raw = copy.deepcopy(raw)
    raw.pop("extends", None)
    raw["transition_piece"] = {**raw["transition_piece"], **tp}
    return CombustorSpec.model_validate(raw)


LB, LBIN2 = 0.45359237, 0.45359237 * 0.0254**2


def _reference_tp(design: str):
    """The reference's TP mass and inertia (combustor-data.md, mapped to combustor axes as in
    the design files: xx = Ixx, yy = Izz, zz = Iyy, xz = Ixy), written out here by hand."""
    if design == "ms9e":
        m, (ixx, iyy, izz, ixy) = 82.0 * LB, (7663, 15492, 18675, -2375)
    else:
        m, (ixx, iyy, izz, ixy) = 117.9 * LB, (14791, 21052, 29042, 2067)
    tensor = LBIN2 * np.array([[ixx, 0, ixy], [0, izz, 0], [ixy, 0, iyy]], float)
    return m, tensor


@pytest.mark.parametrize("design,segments", [("ms9e", 1), ("ms9e", 2), ("ms9e", 3), ("ms9e_u", 1), ("ms9e_u", 2)])
def test_tp_segments_reproduce_the_reference_mass_com_and_inertia(design, segments):
    """The segments' masses, COMs and inertias (each about its own COM, as the generated design
    gives them) recombined here by the parallel-axis theorem give the reference's total mass,
    the COM on the centreline arc at com_fraction x L (the arc written out here:
    x0 + R sin(s/R), R (1 - cos(s/R)), R = L / 13 deg) and the reference inertia about it, to
    1e-9 (round-off)."""
    from combviz.combustor.build import build_design, tp_segment_names
    from combviz.design.model import Body

    spec = _spec(design, segments=segments)
    bodies = build_design(spec)["bodies"]
    names = tp_segment_names(segments)
    assert [n for n in bodies if n.startswith("tp")] == names
    segs = [Body.model_validate(bodies[n]) for n in names]
    m_ref, i_ref = _reference_tp(design)
    m = sum(b.mass_kg for b in segs)
    com = sum(b.mass_kg * np.asarray(b.com_m) for b in segs) / m
    big_l = spec.transition_piece.length_m
    r, s = big_l / math.radians(13), spec.transition_piece.com_fraction * big_l
    x0 = spec.liner.length_m - spec.transition_piece.overlap_m
    tensor = sum(b.inertia_tensor_assembly() + b.mass_kg * (
        np.dot(d, d) * np.eye(3) - np.outer(d, d)) for b in segs
        for d in [np.asarray(b.com_m) - com])
    assert m == pytest.approx(m_ref, rel=1e-9)
    np.testing.assert_allclose(com, [x0 + r * math.sin(s / r), 0.0, r * (1 - math.cos(s / r))],
                               atol=1e-9)
    np.testing.assert_allclose(tensor, i_ref, atol=1e-9 * np.abs(i_ref).max())


@pytest.mark.parametrize("design,length_m,offset_mm", [("ms9e", 0.80, 91), ("ms9e_u", 1.181, 134)])
def test_f3_acts_on_the_exit_face_after_the_bend(design, length_m, offset_mm):
    """The exit face's centroid sits L (1 - cos c) / c off the inlet's axis (issue 21: about 91
    mm on the MS9E, 134 mm on the MS9E-U) and L sin(c) / c downstream of the inlet; F3 acts
    there on the aft segment, along the machine axis; the aft mount and the floating seals
    hold the aft segment."""
    from combviz.combustor.build import build_design

    spec = _spec(design)
    d = build_design(spec)
    c = math.radians(13)
    x0 = spec.liner.length_m - spec.transition_piece.overlap_m
    f3 = d["loads"]["F3"]
    assert f3["body"] == "tp_aft"
    np.testing.assert_allclose(f3["point_m"], [x0 + length_m * math.sin(c) / c, 0.0,
                                               length_m * (1 - math.cos(c)) / c], atol=1e-9)
    assert 1e3 * f3["point_m"][2] == pytest.approx(offset_mm, abs=1.0)
    np.testing.assert_allclose(f3["direction"], [math.cos(c), 0.0, math.sin(c)], atol=1e-12)
    assert d["joints"]["tp_aft_mount"]["child"] == "tp_aft"
    assert {c_["body_b"] for n, c_ in d["contacts"].items() if "_seal_tp_" in n} == {"tp_aft"}
    assert {c_["body_b"] for c_ in d["contacts"].values() if c_["group"].startswith("hula")} == {"tp"}


def test_tp_wall_resultant_is_the_closed_duct_balance(monkeypatch):
    """Under one uniform, in-phase dynamic pressure p (every station's (ratio, delay) set to
    (1, 0) here: the premise of the balance), the dynamic amplitudes of every load on the TP's
    segments sum to the duct's wall resultant p (A2 x - A3 X) (closed-surface balance: A2 =
    pi r_bore^2 the sealed inlet section, A3 = h x 2 pi r / 14 the aft frame, X the machine
    axis; its cross-axis part -p A3 sin(13 deg) is the bend's), and their moment about the
    origin to p (A2 (p_in x x) - A3 (p_exit x X)): the cut faces' forces cancel in sum but
    load each segment (each carries p (A_a t_a - A_b t_b) of its own ends).  The dead annulus
    on the liner is pi (r_bore^2 - r_liner^2) (radii by hand: r_bore = 7 in + 1.3 + 5 + 5 mm),
    about 80 N (issue 21).  A sign slip on a cut, or F3 on the can axis, fails the sums."""
    from combviz.combustor import build

    monkeypatch.setattr(build, "_station_pressure", lambda spec, s_m, frequency_hz=None: (1.0, 0.0))
    spec = _spec("ms9e")
    d = build.build_design(spec)
    amp = 0.5 * 1.8 * 6894.757293168  # 0-to-peak Pa of 1.8 psi p-p
    c = math.radians(13)
    r_l, r_b = 0.0254 * 7, 0.0254 * 7 + 0.0013 + 0.010
    a2, a3 = math.pi * r_b**2, 0.20 * 2 * math.pi * 0.89 / 14
    force, moment, per_body = np.zeros(3), np.zeros(3), {}
    for ld in d["loads"].values():
        if not ld["body"].startswith("tp"):
            continue
        (h,) = ld["harmonics"]
        sign = round(math.cos(h["phase_rad"]))
        assert abs(sign) == 1
        f = sign * ld["area_m2"] * amp * np.asarray(ld["direction"])
        force += f
        moment += np.cross(ld["point_m"], f)
        per_body[ld["body"]] = per_body.get(ld["body"], 0) + f
    exit_p = d["loads"]["F3"]["point_m"]
    x, big_x = np.array([1.0, 0, 0]), np.array([math.cos(c), 0, math.sin(c)])
    np.testing.assert_allclose(force, amp * (a2 * x - a3 * big_x), atol=1e-9 * amp * a2)
    np.testing.assert_allclose(moment, amp * (a2 * np.cross([0.9, 0, 0], x)
                                              - a3 * np.cross(exit_p, big_x)), atol=1e-9 * amp * a2)
    # each segment: p (A_a t_a - A_b t_b), the cut at the mid-arc (tangent at 6.5 deg, section
    # the mean of A2 and A3)
    t_j, a_j = np.array([math.cos(c / 2), 0, math.sin(c / 2)]), (a2 + a3) / 2
    np.testing.assert_allclose(per_body["tp"], amp * (a2 * x - a_j * t_j), atol=1e-9 * amp * a2)
    np.testing.assert_allclose(per_body["tp_aft"], amp * (a_j * t_j - a3 * big_x), atol=1e-9 * amp * a2)
    ann = d["loads"]["annulus"]
    assert ann["body"] == "liner"
    assert ann["area_m2"] == pytest.approx(math.pi * (r_b**2 - r_l**2), rel=1e-12)
    assert ann["area_m2"] * amp == pytest.approx(81, abs=2)
    assert round(math.cos(ann["harmonics"][0]["phase_rad"])) == -1  # pushes the liner upstream


def test_forward_support_inner_radius_has_the_longer_lever_about_the_aft_mount():
    """The forward support holds the machine's radial direction e_r (free along the machine
    axis X).  Its reaction's lever arm about the aft mount's pin O is the component along X of
    (p_support - O).  The outer and the inner lug lie +-r along the TP section's normal n(s),
    which is c - s/R off e_r, so the inner lug's arm is longer by 2 r sin(c - s/R) (r = 0.20 m,
    s = 0.10 m: 85.6 mm on the MS9E-U) and the support's pitch stiffness about O, k d^2, larger
    by the squared ratio: the inner support stiffens the TP's pitch on its mounts."""
    from combviz.combustor.build import build_design

    c = math.radians(13)
    arms = {}
    for pos in ("outer", "inner"):
        spec = _spec("ms9e_u", forward_support={**_spec("ms9e_u").transition_piece.forward_support.model_dump(),
                                                "position": pos})
        d = build_design(spec)
        fs = d["springs"]["tp_forward_support"]
        assert fs["body_b"] == "tp"
        np.testing.assert_allclose(fs["axes"][2], [-math.sin(c), 0, math.cos(c)], atol=1e-12)
        assert fs["stiffness_n_per_m"][0] == 0.0  # free along the machine axis
        o = np.asarray(d["joints"]["tp_aft_mount"]["origin_m"])
        arms[pos] = abs(float((np.asarray(fs["point_a_m"]) - o) @ [math.cos(c), 0, math.sin(c)]))
    r_arc = 1.181 / c
    assert arms["inner"] - arms["outer"] == pytest.approx(2 * 0.20 * math.sin(c - 0.10 / r_arc), rel=1e-9)
    assert arms["inner"] > arms["outer"]


def test_too_many_segments_for_the_reference_inertia_is_refused():
    """Four (or three: 0.11 + 0.99 < 1.55 kg m^2) equal segments of the MS9E-U's TP spread 0.89 m apart need more inertia about the
    lateral axis than the reference gives (a segment's smallest moment would be 0.011 kg m^2
    against the other two's 0.67 and 1.16: not a body whose moments satisfy I1 + I2 >= I3)."""
    from combviz.combustor.build import build_design

    with pytest.raises(ValueError, match="transition_piece.segments = 4"):
        build_design(_spec("ms9e_u", segments=4))


@pytest.mark.parametrize("position", ["outer", "inner"])
def test_forward_support_position_moves_the_tp_pitch_mode_as_its_lever_predicts(position):
    """The MS9E-U's TP alone (one rigid segment, no gravity, no liner or seals) on its aft
    mount (slider along the machine axis X with Kz; the lateral slider and the radial hinge
    stuck on their break-away friction; free pitch about the lateral pin at O) and its forward
    support (k_r along the machine radial e_r at P, free along X).  In (u along X, pitch theta):
    M = [[m, m X.(y x d_C)], [., m |y x d_C|^2 + I_yy]], K = diag(Kz, k_r (X.(P - O))^2), d_C the
    COM from O (written out here from the reference mass and inertia, the arc and the support's
    geometry).  The inner lug's longer arm raises the pitch mode: +7.9 % (132.5 -> 143.0 Hz).
    combviz's modes (central differences of its own kernel) within 1e-3 of the closed form;
    swapping outer and inner, or a support along the section normal (the lines of action
    through the two lugs would coincide), fails."""
    from combviz.combustor.build import build_design
    from combviz.modes.compute import compute_modes

    base = _spec("ms9e_u", segments=1)
    spec = _spec("ms9e_u", segments=1, forward_support={
        **base.transition_piece.forward_support.model_dump(), "position": position})
    d = build_design(spec)
    raw = {"name": "tp_on_its_mounts", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
           "bodies": {"tp": d["bodies"]["tp"]}, "springs": d["springs"], "joints": d["joints"],
           "run": {"dt_s": 5e-5, "duration_s": 0.1}}
    res = compute_modes(load_design_dict(raw, file=Path("<test>"), install=False), max_hz=5000)
    # the closed form, by hand
    c, big_l = math.radians(13), 1.181
    big_x, e_r = np.array([math.cos(c), 0, math.sin(c)]), np.array([-math.sin(c), 0, math.cos(c)])
    r_arc, x0 = big_l / c, 0.9
    arc = lambda s: np.array([x0 + r_arc * math.sin(s / r_arc), 0, r_arc * (1 - math.cos(s / r_arc))])  # noqa: E731
    normal = lambda s: np.array([-math.sin(s / r_arc), 0, math.cos(s / r_arc)])  # noqa: E731
    o = arc(big_l) - 0.05 * e_r  # aft mount radial_offset_m = -0.05
    p = arc(0.10) + (1 if position == "outer" else -1) * 0.20 * normal(0.10)
    m, i_yy = 117.9 * LB, 29042 * LBIN2
    d_c = arc(0.45 * big_l) - o
    yxd = np.array([d_c[2], 0.0, -d_c[0]])
    mass = np.array([[m, m * big_x @ yxd], [m * big_x @ yxd, m * yxd @ yxd + i_yy]])
    kz = 65700 * 4.4482216152605 / 0.0254
    stiff = np.diag([kz, 2.0e7 * float(big_x @ (p - o)) ** 2])
    import scipy.linalg

    f_cf = np.sqrt(scipy.linalg.eigh(stiff, mass, eigvals_only=True)) / (2 * math.pi)
    np.testing.assert_allclose(np.sort(res.frequencies_hz), f_cf, rtol=1e-3)
    assert f_cf[1] == pytest.approx(132.5 if position == "outer" else 143.0, abs=0.2)
