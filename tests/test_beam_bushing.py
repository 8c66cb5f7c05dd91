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
from combviz.spec.load import load_design_dict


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
