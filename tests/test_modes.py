"""combviz modes against closed forms and against the product's own time integration.

Closed forms: a two-mass, three-spring chain; a rigid body with a full (rotated) inertia
tensor on four bushings (its 6x6 stiffness assembled by hand); a pendulum on a pin joint
(gravity's geometric stiffness, PyBullet's mass matrix); a ball on a Hertz flat with bristle
friction (Johnson's normal stiffness 2 E* a; the stuck tangential mode k_t (1/m + R^2/I)), and
the same contact released (sliding).  Free vibration: released from a small modal displacement
(or with a modal velocity, for the contact, whose stick spring must start at its equilibrium)
the engine's own PyBullet stepping oscillates at the modal frequency within 1 %.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from combviz.modes import compute_modes
from combviz.design.model import Design

G = 9.80665


def _chain(m1=1.0, m2=2.0, k=(1000.0, 2000.0, 3000.0)):
    """ground -k1- m1 -k2- m2 -k3- ground along x (axial springs at their free length)."""
    return Design.model_validate({
        "name": "chain3", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {
            "m1": {"mass_kg": m1, "com_m": [0.1, 0.0, 0.0],
                   "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}},
            "m2": {"mass_kg": m2, "com_m": [0.2, 0.0, 0.0],
                   "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}},
        },
        "springs": {
            "k1": {"kind": "axial", "body_a": "ground", "body_b": "m1", "point_a_m": [0.0, 0, 0],
                   "point_b_m": [0.1, 0, 0], "stiffness_n_per_m": k[0]},
            "k2": {"kind": "axial", "body_a": "m1", "body_b": "m2", "point_a_m": [0.1, 0, 0],
                   "point_b_m": [0.2, 0, 0], "stiffness_n_per_m": k[1]},
            "k3": {"kind": "axial", "body_a": "m2", "body_b": "ground", "point_a_m": [0.2, 0, 0],
                   "point_b_m": [0.3, 0, 0], "stiffness_n_per_m": k[2]},
        },
        "run": {"duration_s": 0.1, "dt_s": 1e-4},
    })


def _chain_closed_form(m1=1.0, m2=2.0, k=(1000.0, 2000.0, 3000.0)):
    k1, k2, k3 = k
    # det([[k1+k2 - w2 m1, -k2], [-k2, k2+k3 - w2 m2]]) = 0
    a = m1 * m2
    b = -((k1 + k2) * m2 + (k2 + k3) * m1)
    c = (k1 + k2) * (k2 + k3) - k2 * k2
    d = math.sqrt(b * b - 4 * a * c)
    return sorted(math.sqrt(w2) / (2 * math.pi) for w2 in ((-b - d) / (2 * a), (-b + d) / (2 * a)))


RB_POINTS = [(0.1, 0.08, -0.05), (-0.1, 0.08, 0.05), (0.1, -0.08, 0.05), (-0.12, -0.06, -0.04)]
RB_K = [(2e4, 3e4, 4e4), (3e4, 2e4, 5e4), (4e4, 5e4, 2e4), (2.5e4, 3.5e4, 3e4)]
RB_INERTIA = {"xx": 0.02, "yy": 0.03, "zz": 0.04, "xy": 0.004, "xz": -0.003, "yz": 0.002}
RB_RPY = (0.3, -0.2, 0.5)
RB_COM = (0.01, -0.02, 0.03)
RB_MASS = 2.0


def _rigid_body():
    springs = {f"b{i}": {"kind": "bushing", "body_a": "ground", "body_b": "block",
                         "point_a_m": list(p), "point_b_m": list(p), "stiffness_n_per_m": list(k)}
               for i, (p, k) in enumerate(zip(RB_POINTS, RB_K, strict=True))}
    return Design.model_validate({
        "name": "block_on_bushings", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"block": {"mass_kg": RB_MASS, "com_m": list(RB_COM),
                             "inertia_kg_m2": RB_INERTIA, "inertia_axes_rpy_rad": list(RB_RPY)}},
        "springs": springs, "run": {"duration_s": 0.1, "dt_s": 5e-5},
    })


def _rigid_body_closed_form():
    """6x6 by hand: a bushing k (assembly axes) at r from the COM; the point moves u - [r]x th."""
    from combviz.design.model import rpy_matrix

    kk = np.zeros((6, 6))
    for p, k in zip(RB_POINTS, RB_K, strict=True):
        r = np.subtract(p, RB_COM)
        rx = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        a = np.hstack([np.eye(3), -rx])  # point displacement = a @ (u, theta)
        kk += a.T @ np.diag(k) @ a
    i = RB_INERTIA
    t = np.array([[i["xx"], i["xy"], i["xz"]], [i["xy"], i["yy"], i["yz"]],
                  [i["xz"], i["yz"], i["zz"]]])
    r = rpy_matrix(RB_RPY)
    mm = np.zeros((6, 6))
    mm[:3, :3] = RB_MASS * np.eye(3)
    mm[3:, 3:] = r @ t @ r.T
    lam = scipy.linalg.eigh(kk, mm, eigvals_only=True)
    return np.sqrt(lam) / (2 * math.pi)


def _pendulum(length=0.3, m=1.5, inertia=0.01):
    return Design.model_validate({
        "name": "pendulum", "gravity": {"vector_m_s2": [0.0, 0.0, -G]},
        "bodies": {"bob": {"mass_kg": m, "com_m": [0.0, 0.0, -length],
                           "inertia_kg_m2": {"xx": inertia, "yy": inertia, "zz": inertia}}},
        "joints": {"pivot": {"type": "pin", "parent": "ground", "child": "bob",
                             "origin_m": [0.0, 0.0, 0.0], "axis": [0.0, 1.0, 0.0]}},
        "run": {"duration_s": 0.1, "dt_s": 1e-4},
    })


BALL_M, BALL_I, BALL_R, KT = 10.0, 4e-4, 0.01, 1e6


def _ball(mu=0.5):
    return Design.model_validate({
        "name": "ball_on_flat", "gravity": {"vector_m_s2": [0.0, 0.0, -G]},
        "materials": {"steel": {"youngs_modulus_pa": 200e9, "poisson_ratio": 0.3}},
        "bodies": {"ball": {"mass_kg": BALL_M, "com_m": [0.0, 0.0, 0.0],
                            "inertia_kg_m2": {"xx": BALL_I, "yy": BALL_I, "zz": BALL_I}}},
        "contacts": {"seat": {
            "type": "sphere_plane", "body_a": "ball", "body_b": "ground",
            "a": {"center_m": [0.0, 0.0, 0.0], "radius_m": BALL_R},
            "b": {"point_m": [0.0, 0.0, -BALL_R], "normal": [0.0, 0.0, 1.0]},
            "materials": ["steel", "steel"], "normal": {"law": "hertz"},
            "friction": {"law": "bristle", "mu_static": mu, "mu_kinetic": mu,
                         "stiffness_n_per_m": KT}}},
        "settle": {"enabled": True},
        "run": {"duration_s": 0.1, "dt_s": 5e-5},
    })


def _ball_closed_form():
    es = 1.0 / (2 * (1 - 0.3 ** 2) / 200e9)
    f = BALL_M * G
    a = (3 * f * BALL_R / (4 * es)) ** (1 / 3)
    f_n = math.sqrt(2 * es * a / BALL_M) / (2 * math.pi)  # Johnson: dF/d(delta) = 2 E* a
    f_t = math.sqrt(KT * (1 / BALL_M + BALL_R ** 2 / BALL_I)) / (2 * math.pi)
    return f_n, f_t


def _elastic(res):
    return res.frequencies_hz[~res.rigid]


# ------------------------------------------------------------------------------ closed forms
def test_two_mass_three_spring_chain():
    res = compute_modes(_chain())
    f = _elastic(res)
    np.testing.assert_allclose(f, _chain_closed_form(), rtol=5e-3)
    # the first mode moves both masses in phase: both participate, m2 (heavier) more
    assert res.participation.shape == (len(res.frequencies_hz), 2)
    np.testing.assert_allclose(res.participation.sum(axis=1), 1.0, atol=1e-9)
    assert res.perturbation_m == pytest.approx(1e-8)
    assert res.perturbation_check < 1e-4


def test_free_two_mass_slider():
    from combviz.design.load import load_design

    res = compute_modes(load_design("free_two_mass")[0])
    w = math.sqrt(3000.0 * 4.0 / 3.0)
    np.testing.assert_allclose(_elastic(res), [w / (2 * math.pi)], rtol=5e-3)


def test_rigid_body_on_springs_full_inertia():
    res = compute_modes(_rigid_body(), max_hz=1e4)
    np.testing.assert_allclose(res.frequencies_hz, _rigid_body_closed_form(), rtol=5e-3)
    assert all("block" in d for d in res.dominant)


def test_pendulum_gravity_and_pybullet_mass_matrix():
    length, m, i = 0.3, 1.5, 0.01
    res = compute_modes(_pendulum(length, m, i))
    f = math.sqrt(m * G * length / (i + m * length ** 2)) / (2 * math.pi)
    np.testing.assert_allclose(res.frequencies_hz, [f], rtol=5e-3)
    assert res.mass_check is not None and res.mass_check < 1e-6


def test_ball_on_hertz_flat_stuck_and_sliding():
    f_n, f_t = _ball_closed_form()
    res = compute_modes(_ball())
    assert [c.state for c in res.contacts] == ["stuck"]
    f = np.sort(_elastic(res))
    # tangential stick (x-ry and y-rx, a double mode) and the normal mode
    np.testing.assert_allclose(f, [f_t, f_t, f_n], rtol=5e-3)
    assert res.contacts[0].normal_stiffness_n_per_m == pytest.approx(
        (2 * math.pi * f_n) ** 2 * BALL_M, rel=5e-3)
    # sliding: the tangential DOFs are released, the normal mode stays
    slid = compute_modes(_ball(), released=("seat",))
    assert [c.state for c in slid.contacts] == ["sliding"]
    np.testing.assert_allclose(_elastic(slid), [f_n], rtol=5e-3)


def test_bristle_state_must_move_with_the_contact():
    """The pitfall: z held where it was misses the stick stiffness entirely."""
    f_n, f_t = _ball_closed_form()
    wrong = compute_modes(_ball(), move_z=False)
    assert not np.any(np.isclose(_elastic(wrong), f_t, rtol=0.05))


# ------------------------------------------------------------------------------ free vibration
def _period_hz(t, x):
    x = x - x.mean()
    s = np.signbit(x)
    idx = np.where(s[:-1] != s[1:])[0]
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    assert len(tc) >= 5, "too few zero crossings"
    return 0.5 * (len(tc) - 1) / (tc[-1] - tc[0])


def _release(design, *, displacement: bool, cycles=6, amp=1e-6, pick=None):
    """Modes, then the engine's own stepping from mode k: displaced by amp (at rest), or at the
    equilibrium with the modal velocity.  Returns [(modal f, measured f)]."""
    from combviz.engine.sim import Simulation

    sim = Simulation(design)
    try:
        res = compute_modes(design, sim=sim, max_hz=1e4)
        out = []
        ks = [k for k in range(len(res.frequencies_hz)) if not res.rigid[k]]
        for k in (ks if pick is None else [ks[j] for j in pick]):
            f = res.frequencies_hz[k]
            if displacement:
                bs = res.mode_state(k, amp)
            else:
                bs = res.equilibrium_bs.copy()
                bs[1:, 7:13] = 2 * math.pi * f * amp * res.body_shapes[k]
            cs = sim.cs.copy()
            sim._set_state(bs, sim._joint_q(), 1.0)
            sim.read_states()
            b = int(np.argmax(res.participation[k]))
            j = int(np.argmax(np.abs(res.body_shapes[k, b])))
            n = int(cycles / (f * sim.dt_s))
            t = np.arange(n) * sim.dt_s
            x = np.zeros(n)
            from combviz.engine.world import quat_to_matrix
            from scipy.spatial.transform import Rotation

            r0 = quat_to_matrix(res.equilibrium_bs[b + 1, 3:7])
            for i in range(n):
                sim.step()
                if j < 3:
                    x[i] = sim.bs[b + 1, j]
                else:
                    x[i] = Rotation.from_matrix(quat_to_matrix(sim.bs[b + 1, 3:7]) @ r0.T
                                                ).as_rotvec()[j - 3]
            out.append((f, _period_hz(t, x)))
            sim._set_state(res.equilibrium_bs, sim._joint_q(), 0.0)
            sim.cs[:] = cs
        return out
    finally:
        sim.close()


def test_free_vibration_rigid_body_matches_modes():
    for f, meas in _release(_rigid_body(), displacement=True):
        assert meas == pytest.approx(f, rel=1e-2), (f, meas)


def test_free_vibration_chain_matches_modes():
    for f, meas in _release(_chain(), displacement=True):
        assert meas == pytest.approx(f, rel=1e-2), (f, meas)


def test_free_vibration_stuck_contact_matches_modes():
    """The ball on its stuck bristle contact, struck with the tangential and normal modal
    velocities: the engine's implicit friction solve rings at the linearized frequencies."""
    rings = _release(_ball(), displacement=False, amp=2e-8)
    assert len(rings) == 3  # two tangential (stick) modes and the normal one
    for f, meas in rings:
        assert meas == pytest.approx(f, rel=1e-2), (f, meas)


# ------------------------------------------------------------------------------ command
def test_modes_outputs_and_recording(tmp_path):
    from combviz.engine.sim import Simulation
    from combviz.modes.outputs import write_modes

    design = _chain()
    sim = Simulation(design)
    try:
        res = compute_modes(design, sim=sim)
        files = write_modes(res, tmp_path / "m", session="chain3", design_file="<test>", sim=sim)
    finally:
        sim.close()
    assert files == ["modes.csv", "modes.md", "modes.png", "recording.rrd"]
    assert (tmp_path / "m" / "recording.rrd").stat().st_size > 1000
    rows = (tmp_path / "m" / "modes.csv").read_text().splitlines()
    assert rows[0].startswith("mode,frequency_hz,dominant_body,dominant_dof,dominant,"
                              "participation_m1,participation_m2")
    assert len(rows) == 1 + len(res.frequencies_hz)
    md = (tmp_path / "m" / "modes.md").read_text()
    assert "no harmonic load" in md and "| m1 | springs" not in md


def test_modes_command_and_bad_input(tmp_path):
    out = tmp_path / "m"
    p = subprocess.run([sys.executable, "-m", "combviz.cli", "modes",
                        "assets/designs/free_two_mass.toml", "--out", str(out), "--no-record"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "10.1 Hz" in p.stdout and (out / "modes.md").is_file()
    assert not (out / "recording.rrd").exists()
    for bad in (["--max-hz", "-3"], ["--release", "no_such_contact"]):
        r = subprocess.run([sys.executable, "-m", "combviz.cli", "modes",
                            "assets/designs/spring_elements.toml", *bad, "--out",
                            str(tmp_path / "n")], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1 and not (tmp_path / "n").exists()


# ------------------------------------------------------------------------------ viewer
def test_viewer_modes_folder_animates_a_mode_without_touching_the_simulation():
    import time

    from combviz.viewer.app import serve

    app, sim = serve("assets/designs/spring_elements.toml", port=0, block=False)
    try:
        t0 = time.monotonic()
        while (sim.design is None or sim.shared.frame is None) and time.monotonic() - t0 < 60:
            time.sleep(0.1)
        panel = app.modes
        with sim.shared.lock:
            live = sim.shared.frame
        assert panel.frame(live) is live  # nothing computed: the live frame
        panel._compute(sim.design, 500.0)  # what the button runs on its thread
        opts = panel.h_mode.options
        assert len(opts) == 12 and opts[panel.h_mode.options.index(panel.h_mode.value)][0] == "9"
        panel.h_anim.value = True
        panel._t0 = time.monotonic() - 0.25 * 1.5  # a quarter swing: the full amplitude
        shown = panel.frame(live)
        k = panel.mode_index()
        b = int(np.argmax(panel.result.participation[k]))
        disp = shown[1][b + 1, :3] - panel.result.equilibrium_bs[b + 1, :3]
        assert np.linalg.norm(disp) == pytest.approx(1e-6 * panel.h_amp.value, rel=0.02)
        assert not np.shares_memory(shown[1], live[1])
        panel.h_anim.value = False
        assert panel.frame(live) is live
    finally:
        app.stop()
        sim.stop()
