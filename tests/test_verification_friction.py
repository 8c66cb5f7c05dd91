"""Friction verification in the combustor's own regime (issue 11).

The combustor's parts move microns at 175 Hz with dt = 5e-5 s (omega dt = 0.055) on supports
of 4e5 to 1e7 N/m per kg-scale part: there the explicit stick spring misses Den Hartog's
amplitude by 4-60 % (its error grows like sqrt(k/k_t)) and PyBullet's velocity motor let the
hinge creep.  Every model here sits in that regime; each says where and why.  Expected values
come from closed forms or from the piecewise-analytic rigid-Coulomb oscillator written below,
never from combviz.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from combviz.engine import kernel as K
from combviz.engine.sim import Simulation
from combviz.design.load import load_design_dict

DT = 5e-5  # the combustor's time step
F_DRIVE = 175.0  # Hz, the combustor's dynamic pressure
W_DRIVE = 2 * math.pi * F_DRIVE
M_BLOCK = 2.5  # kg, a combustor part (a floating seal is 0.5 kg, the liner 20 kg)


# --------------------------------------------------------------------------- references


def _dh_u(beta: float) -> float:
    return math.sin(math.pi / beta) / (beta * (1 + math.cos(math.pi / beta)))


def _dh_amplitude(beta: float, r: float) -> float:
    """Den Hartog (1931): X / x_st of the non-stop steady motion of
    m x'' + k x + F0 sgn(x') = P0 cos(w t), r = F0/P0, beta = w/wn."""
    return math.sqrt(1 / (1 - beta**2) ** 2 - r**2 * _dh_u(beta) ** 2)


def _dh_bound(beta: float) -> float:
    """Largest r for which the motion does not stop within a cycle."""
    return ((1 - beta**2) ** 2 * _dh_u(beta) ** 2 + ((1 - beta**2) / beta**2) ** 2) ** -0.5


def coulomb_oscillator(m, k, p0, f0, w, t_eval):
    """Rigid Coulomb oscillator m x'' + k x + f0 sgn(x') = p0 cos(w t) from rest, static =
    kinetic friction, solved piecewise in closed form: each sliding phase is the linear
    oscillator with a constant force -s f0, x = A cos(w t) + c + C1 cos(wn T) + C2 sin(wn T)
    (A = p0 / (k - m w^2), c = -s f0 / k, T = t - t0); a phase ends where x' = 0 (found by
    bracketing on a fine grid and brentq to 1e-15 s); the block then sticks while
    |p0 cos(w t) - k x| <= f0 and breaks away where that reaches f0.  Returns x(t_eval) and the
    stuck intervals."""
    wn = math.sqrt(k / m)
    a = p0 / (k - m * w * w)
    t_end = float(t_eval[-1])
    x_out = np.zeros_like(t_eval)
    stuck: list[tuple[float, float]] = []
    h = min(2 * math.pi / w, 2 * math.pi / wn) / 400
    t, x, v = 0.0, 0.0, 0.0
    while t < t_end:
        drive = p0 * math.cos(w * t) - k * x
        if v == 0.0 and abs(drive) <= f0:
            def excess(tt, x=x):
                return abs(p0 * math.cos(w * tt) - k * x) - f0

            tt = t
            while tt < t_end and excess(tt + h) <= 0:
                tt += h
            t_go = t_end if tt >= t_end else brentq(excess, tt, tt + h, xtol=1e-15)
            sel = (t_eval >= t) & (t_eval <= t_go)
            x_out[sel] = x
            stuck.append((t, t_go))
            t = t_go
            if t >= t_end:
                break
            drive = p0 * math.cos(w * t) - k * x
        s = math.copysign(1.0, drive) if v == 0.0 else math.copysign(1.0, v)
        c = -s * f0 / k
        c1 = x - a * math.cos(w * t) - c
        c2 = (v + a * w * math.sin(w * t)) / wn
        t0 = t

        def pos(tt, t0=t0, c=c, c1=c1, c2=c2):
            tau = tt - t0
            return a * np.cos(w * tt) + c + c1 * np.cos(wn * tau) + c2 * np.sin(wn * tau)

        def vel(tt, t0=t0, c1=c1, c2=c2):
            tau = tt - t0
            return (-a * w * math.sin(w * tt) - c1 * wn * math.sin(wn * tau)
                    + c2 * wn * math.cos(wn * tau))

        # the phase ends where s * v first falls to 0 (it starts at or above 0)
        tt = t + h
        while tt < t_end and s * vel(tt) > 0:
            tt += h
        t_stop = t_end if tt >= t_end else brentq(vel, tt - h, tt, xtol=1e-15)
        sel = (t_eval > t) & (t_eval <= t_stop)
        x_out[sel] = pos(t_eval[sel])
        t, x, v = t_stop, float(pos(t_stop)), 0.0
        if t_stop >= t_end:
            break
    return x_out, stuck


def jenkins_oscillator(m, k, kt, p0, f0, w, t_eval):
    """The same block with an elastic-plastic (Jenkins) friction element: a spring k_t in
    series with a rigid-Coulomb slider of force f0, m x'' + k x + F = p0 cos(w t), F = k_t (x -
    s) while |F| < f0 (stuck: stiffness k + k_t), else F = sgn f0 with the slider s following
    (sliding: stiffness k) until x' = 0.  Piecewise in closed form like coulomb_oscillator.
    Returns x(t_eval)."""
    t_end = float(t_eval[-1])
    x_out = np.zeros_like(t_eval)
    wn, ws = math.sqrt(k / m), math.sqrt((k + kt) / m)
    h = min(2 * math.pi / w, 2 * math.pi / ws) / 400
    t, x, v, s_anchor = 0.0, 0.0, 0.0, 0.0
    stuck, sgn = True, 0.0
    while t < t_end:
        kk, om = (k + kt, ws) if stuck else (k, wn)
        a = p0 / (kk - m * w * w)
        c = kt * s_anchor / kk if stuck else -sgn * f0 / k
        c1 = x - a * math.cos(w * t) - c
        c2 = (v + a * w * math.sin(w * t)) / om
        t0 = t

        def pos(tt, t0=t0, a=a, c=c, c1=c1, c2=c2, om=om):
            tau = tt - t0
            return a * np.cos(w * tt) + c + c1 * np.cos(om * tau) + c2 * np.sin(om * tau)

        def vel(tt, t0=t0, a=a, c1=c1, c2=c2, om=om):
            tau = tt - t0
            return (-a * w * math.sin(w * tt) - c1 * om * math.sin(om * tau)
                    + c2 * om * math.cos(om * tau))

        if stuck:  # until the element's force reaches f0
            def end(tt, s_anchor=s_anchor, pos=pos):
                return abs(kt * (float(pos(tt)) - s_anchor)) - f0
        else:  # until the slider stops
            def end(tt, vel=vel, sgn=sgn):
                return -sgn * vel(tt)
        tt = t + h
        while tt < t_end and end(tt) < 0:
            tt += h
        t_next = t_end if tt >= t_end else brentq(end, tt - h, tt, xtol=1e-15)
        sel = (t_eval > t) & (t_eval <= t_next)
        x_out[sel] = pos(t_eval[sel])
        t, x, v = t_next, float(pos(t_next)), float(vel(t_next))
        if stuck:
            sgn = math.copysign(1.0, x - s_anchor)
            stuck = False
        else:
            s_anchor = x - sgn * f0 / kt
            stuck = True
    return x_out


def test_reference_matches_den_hartog_closed_form():
    """The reference itself: in the non-stop regime its steady amplitude is Den Hartog's."""
    k = 4e5
    beta = W_DRIVE / math.sqrt(k / M_BLOCK)
    r = 0.85 * _dh_bound(beta)
    t = np.arange(0, 30 / F_DRIVE, 1e-6)
    x, stuck = coulomb_oscillator(M_BLOCK, k, 4.0, r * 4.0, W_DRIVE, t)
    last = t > 28 / F_DRIVE
    amp = 0.5 * (x[last].max() - x[last].min()) / (4.0 / k)
    assert amp == pytest.approx(_dh_amplitude(beta, r), rel=1e-4)
    assert all(b < 2 / F_DRIVE for _, b in stuck)  # a stop in the start-up transient only


# --------------------------------------------------------------------------- models


def _oscillator(k: float, p0: float, f0: float, friction: dict | None, *, joint: bool) -> dict:
    """A block of M_BLOCK on a slider along x from the ground, joint spring k, driven by
    p0 cos(w t) at 175 Hz; friction F0 = f0 either by a sphere-plane pad pressed on the ground
    with N = f0 / mu (the slider keeps the load constant) or by the slider's break-away."""
    raw = {
        "name": "den_hartog_combustor",
        "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"block": {"mass_kg": M_BLOCK, "com_m": [0.0, 0.0, 0.0],
                             "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}}},
        "joints": {"rail": {"type": "slider", "parent": "ground", "child": "block",
                            "origin_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0],
                            "stiffness": k}},
        "loads": {"drive": {"body": "block", "direction": [1.0, 0.0, 0.0], "frame": "world",
                            "ramp": False,
                            "harmonics": [{"amplitude": p0, "frequency_hz": F_DRIVE,
                                           "phase_rad": -math.pi / 2}]}},
        "run": {"duration_s": 0.1, "dt_s": DT, "sample_rate_hz": 1.0 / DT},
    }
    if joint:
        raw["joints"]["rail"]["breakaway"] = f0
    else:
        mu = 0.5
        raw["contacts"] = {"pad": {
            "type": "sphere_plane", "body_a": "block", "body_b": "ground",
            "a": {"center_m": [0.0, 0.0, 0.0], "radius_m": 0.01},
            "b": {"point_m": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]},
            "preload_n": f0 / mu, "normal": {"law": "linear", "stiffness_n_per_m": 1e8},
            "friction": {"mu_static": mu, "mu_kinetic": mu, **(friction or {})}}}
    return raw


def _simulate(raw: dict, periods: float):
    raw["run"]["duration_s"] = periods / F_DRIVE
    raw["run"]["steady_window_s"] = 2 / F_DRIVE
    sim = Simulation(load_design_dict(raw, file="<test>"))
    try:
        return sim.run()
    finally:
        sim.close()


# the combustor's k/m: a 2.5 kg part on 4e5 N/m (wn = 400 rad/s, beta = 2.75: above its mode,
# as a floating seal on its 0.5 kg x 2e5 N/m is), and a stiffer one near the liner on its stops
# (20 kg on ~1e8 N/m in series: k/m ~ 5e6 s^-2; here 8.4e6 N/m on 2.5 kg, beta = 0.6, below)
K_SOFT, K_STIFF = 4e5, M_BLOCK * (W_DRIVE / 0.6) ** 2
P0 = 4.0  # N: x_st = 10 um on the soft support, 0.5 um on the stiff one: micron motion


@pytest.mark.parametrize(
    ("k", "r_of_bound", "friction", "joint"),
    [
        (K_SOFT, 0.5, {"law": "stiction"}, False),
        (K_SOFT, 0.85, {"law": "stiction"}, False),
        (K_STIFF, 0.85, {"law": "stiction"}, False),
        (K_SOFT, 0.85, None, True),  # the joint's break-away friction, same stick solve
        (K_STIFF, 0.85, None, True),
        # semi-implicit regularized Coulomb with v_eps 1e-4 of the peak speed (~10 mm/s): the
        # explicit law would need dt < 2 m v_eps/(mu N) = 2e-5 s here
        (K_SOFT, 0.85, {"law": "coulomb", "v_eps_m_s": 1e-6}, False),
    ],
)
def test_den_hartog_continuous_motion_combustor_regime(k, r_of_bound, friction, joint):
    """Non-stop regime (r below Den Hartog's bound) at omega dt = 0.055: the steady amplitude
    within 1 % of the closed form (measured -0.24 to +0.26 %: first-order Euler at omega dt =
    0.055).  24 periods (0.14 s): the start-up transient has died out (the reference from rest
    is within 1e-3 of X over the last 2, checked here too)."""
    wn = math.sqrt(k / M_BLOCK)
    beta = W_DRIVE / wn
    r = r_of_bound * _dh_bound(beta)
    res = _simulate(_oscillator(k, P0, r * P0, friction, joint=joint), periods=24)
    win = res.window_mask()
    x = res.body("block")[win, 0]
    amp = 0.5 * (x.max() - x.min()) / (P0 / k)
    x_ref, _ = coulomb_oscillator(M_BLOCK, k, P0, r * P0, W_DRIVE, res.t_s)
    amp_ref = 0.5 * (x_ref[win].max() - x_ref[win].min()) / (P0 / k)
    assert amp_ref == pytest.approx(_dh_amplitude(beta, r), rel=1e-3)  # steady by then
    assert amp == pytest.approx(_dh_amplitude(beta, r), rel=1e-2)


@pytest.mark.parametrize(
    ("k", "r_of_bound", "friction", "joint"),
    [
        (K_SOFT, 1.2, {"law": "stiction"}, False),
        (K_SOFT, 1.6, {"law": "stiction"}, False),
        (K_STIFF, 1.3, {"law": "stiction"}, False),
        (K_SOFT, 1.2, None, True),
        (K_STIFF, 1.3, None, True),
    ],
)
def test_den_hartog_stop_regime_against_piecewise_analytic(k, r_of_bound, friction, joint):
    """Stick-slip regime (r above the bound: the block stops twice a cycle) at omega dt =
    0.055, against the piecewise-analytic rigid-Coulomb solution from rest: over the last two
    of 24 periods the amplitude within 1 %, the motion within 2 % of the amplitude sample for
    sample, and the time spent stuck within 2 % of the window (each stop's ends resolved to a
    step: 4 stops in 229 steps, up to 3.5 %).  Measured: amplitude +0.03 to +0.20 %, motion
    0.09-0.46 % of the amplitude, stuck time 0.2-0.8 % of the window."""
    beta = W_DRIVE / math.sqrt(k / M_BLOCK)
    r = r_of_bound * _dh_bound(beta)
    assert r < 1  # it still moves
    res = _simulate(_oscillator(k, P0, r * P0, friction, joint=joint), periods=24)
    win = res.window_mask()
    t = res.t_s[win]
    x = res.body("block")[win, 0]
    x_ref_all, stuck = coulomb_oscillator(M_BLOCK, k, P0, r * P0, W_DRIVE, res.t_s)
    x_ref = x_ref_all[win]
    amp, amp_ref = 0.5 * np.ptp(x), 0.5 * np.ptp(x_ref)
    assert amp == pytest.approx(amp_ref, rel=1e-2)
    assert np.abs(x - x_ref).max() < 2e-2 * amp_ref
    t0, t1 = t[0], t[-1]
    stuck_ref = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in stuck) / (t1 - t0)
    assert stuck_ref > 0.05  # it does stop
    if joint:
        stuck_sim = float(np.mean(np.abs(res.body("block")[win, 7]) < 1e-12))
    else:
        stuck_sim = float(np.mean(res.slip_speed_m_s[win, 0] == 0.0))
    assert stuck_sim == pytest.approx(stuck_ref, abs=2e-2)


def test_bristle_has_no_stability_limit_and_stiction_is_its_rigid_limit():
    """The implicit stick spring at dt sqrt(k_t/m) = 10 (explicit stepping diverges above 2):
    stable, and with k_t = 1e11 N/m (sqrt(k/k_t) = 2e-3) Den Hartog's amplitude within 0.5 %
    of the closed form, as the rigid law (continuous motion, r = 0.85 of the bound)."""
    beta = W_DRIVE / math.sqrt(K_SOFT / M_BLOCK)
    r = 0.85 * _dh_bound(beta)
    kt = 1e11
    assert DT * math.sqrt(kt / M_BLOCK) > 9
    fr = {"law": "bristle", "stiffness_n_per_m": kt}
    res = _simulate(_oscillator(K_SOFT, P0, r * P0, fr, joint=False), periods=24)
    x = res.body("block")[res.window_mask(), 0]
    assert 0.5 * np.ptp(x) / (P0 / K_SOFT) == pytest.approx(_dh_amplitude(beta, r), rel=5e-3)


@pytest.mark.parametrize(("k", "kt", "r_of_bound"), [(K_SOFT, 1e7, 0.85), (K_SOFT, 2.5e7, 1.2),
                                                     (K_STIFF, 2.5e7, 0.85)])
def test_bristle_with_its_real_stiffness_against_elastic_plastic_reference(k, kt, r_of_bound):
    """The bristle law with a finite stick spring of the combustor's size (the hula fingers'
    Mindlin stiffness in series with their structure: 1-3e7 N/m) is not an approximation of
    rigid Coulomb friction but the elastic-plastic (Jenkins) element: against its
    piecewise-analytic solution, amplitude within 1 % and motion within 2 % of the amplitude
    over the last 2 of 24 periods (Den Hartog's rigid answer is 10-60 % away here)."""
    beta = W_DRIVE / math.sqrt(k / M_BLOCK)
    r = r_of_bound * _dh_bound(beta)
    fr = {"law": "bristle", "stiffness_n_per_m": kt}
    res = _simulate(_oscillator(k, P0, r * P0, fr, joint=False), periods=24)
    win = res.window_mask()
    x = res.body("block")[win, 0]
    x_ref = jenkins_oscillator(M_BLOCK, k, kt, P0, r * P0, W_DRIVE, res.t_s)[win]
    assert 0.5 * np.ptp(x) == pytest.approx(0.5 * np.ptp(x_ref), rel=1e-2)
    assert np.abs(x - x_ref).max() < 2e-2 * 0.5 * np.ptp(x_ref)


def test_coupled_contacts_stick_exactly():
    """A free 2.5 kg block with rotational inertia on three sphere-plane pads (a tripod, 40 N
    each) pushed sideways by 20 N at 30 mm above the pads: the push and its moment are held by
    three coupled contacts (their forces move the block through its mass and its inertia), well
    below mu N = 60 N in total.  Rigid stiction: the block does not move at all; solving the
    contacts without their coupling (each contact's effective mass alone) lets it creep."""
    pads = {}
    for j in range(3):
        phi = 2 * math.pi * j / 3
        c = [0.05 * math.cos(phi), 0.05 * math.sin(phi), 0.0]
        pads[f"pad_{j}"] = {
            "type": "sphere_plane", "body_a": "block", "body_b": "ground",
            "a": {"center_m": c, "radius_m": 0.01},
            "b": {"point_m": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]},
            "preload_n": 40.0, "normal": {"law": "linear", "stiffness_n_per_m": 1e8,
                                          "damping_n_s_per_m": 2000.0},
            "friction": {"law": "stiction", "mu_static": 0.5}}
    raw = {
        "name": "tripod",
        "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"block": {"mass_kg": M_BLOCK, "com_m": [0.0, 0.0, 0.02],
                             "inertia_kg_m2": {"xx": 2e-3, "yy": 2e-3, "zz": 3e-3}}},
        "contacts": pads,
        # the preload pushes the pads apart: 120 N down holds them (N = 40 N each)
        "loads": {"hold": {"body": "block", "direction": [0.0, 0.0, -1.0], "frame": "world",
                           "static": 120.0, "point_m": [0.0, 0.0, 0.02], "ramp": False},
                  "push": {"body": "block", "direction": [1.0, 0.3, 0.0], "frame": "world",
                           "point_m": [0.0, 0.0, 0.03], "ramp": False, "static": 10.0,
                           "harmonics": [{"amplitude": 10.0, "frequency_hz": F_DRIVE}]}},
        "run": {"duration_s": 0.05, "dt_s": DT, "sample_rate_hz": 1.0 / DT},
    }
    res = Simulation(load_design_dict(raw, file="<test>")).run()
    # the block rocks on the pads' normal springs (its COM is above them), so it is the contact
    # points that must not move: their rubbing velocity (as read each step, i.e. what the step
    # before gave) and its time integral, the displacement from the stick anchor
    v = res.rubbing_velocity_m_s
    # unheld, one step of the push would give the block 20 N dt / m = 4e-4 m/s; held, measured
    # 6e-10 m/s at most (the normal springs' rocking within a step, which the solve does not
    # see) and 1.6e-13 m of displacement
    assert np.abs(v[1:]).max() < 1e-8
    assert np.abs(np.cumsum(v, axis=0) * DT).max() < 1e-12
    assert np.all(res.slip_speed_m_s == 0.0)


# --------------------------------------------------------------------------- the hinge

# The combustor's TP aft-mount hinge: 95 N*m break-away (ms9e), the TP (37 kg, COM 0.4 m from the
# hinge: J = Izz + m d^2 = 11 kg m^2 about it) driven by a static torque and a 175 Hz torque, on a
# rotational spring that puts its mode at half the drive (beta = 2, above the mode as the TP's
# rocking is), so the hinge turns micro-radians.
H_B = 95.0
H_M, H_D, H_IZZ = 37.2, 0.4, 5.05
H_J = H_IZZ + H_M * H_D**2
H_BETA = 2.0
H_K = H_J * (W_DRIVE / H_BETA) ** 2  # 3.3e6 N*m/rad


def _hinge(static: float, amplitude: float, k: float = H_K) -> dict:
    return {
        "name": "tp_hinge",
        "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"tp": {"mass_kg": H_M, "com_m": [H_D, 0.0, 0.0],
                          "inertia_kg_m2": {"xx": 2.0, "yy": H_IZZ, "zz": H_IZZ}}},
        "joints": {"hinge": {"type": "pin", "parent": "ground", "child": "tp",
                             "origin_m": [0.0, 0.0, 0.0], "axis": [0.0, 0.0, 1.0],
                             "stiffness": k, "breakaway": H_B}},
        "loads": {"drive": {"body": "tp", "kind": "torque", "direction": [0.0, 0.0, 1.0],
                            "frame": "world", "ramp": False, "static": static,
                            "harmonics": [{"amplitude": amplitude, "frequency_hz": F_DRIVE,
                                           "phase_rad": -math.pi / 2}]}},
        "run": {"duration_s": 0.1, "dt_s": DT},
    }


def _hinge_steps(raw: dict, periods: int):
    """Step the hinge by hand; returns t, the applied torque, q, the friction torque and the
    slid flag at every step (the state before the step, the torques computed for it)."""
    sim = Simulation(load_design_dict(raw, file="<test>"))
    n = int(round(periods / F_DRIVE / DT))
    out = np.zeros((n, 5))
    try:
        for i in range(n):
            sim.step()
            out[i] = (sim.t - DT, sim.lv[0], sim.jd[0, K.JD_Q], sim.jd[0, K.JD_TF],
                      sim.jd[0, K.JD_SLID])
    finally:
        sim.close()
    return out.T


def _cycle_means(t, q, first: int):
    per = np.floor(t * F_DRIVE + 1e-9).astype(int)
    cycles = np.arange(first, per.max())
    return cycles, np.array([q[per == c].mean() for c in cycles])


@pytest.mark.parametrize("static", [0.0, 60.0])
def test_hinge_continuous_motion_does_not_creep(static):
    """Non-stop regime (M_d = 200 N*m: r = 95/200 = 0.8 of Den Hartog's bound at beta = 2):
    the exact steady motion is periodic about M_s/k (4e-3 of the static torque's angle at most
    18 urad).  The hinge's mean angle per cycle must not walk: over cycles 10-40 the fitted
    drift below 1e-4 of the amplitude per cycle (measured 2.5e-5: the start-up transient still
    decaying).  Why that bound: issue 11 measured a walk of 1.6e-2 per cycle with PyBullet's
    velocity motor; a run of the MS9E lasts ~90 cycles, and 1e-4 per cycle shifts the hinge by
    < 1 % of its amplitude over it.  Also the amplitude within 1 % of the closed form (measured
    -0.03 %) and the centre at M_s/k (measured 8e-4 of the amplitude off)."""
    t, _, q, _, _ = _hinge_steps(_hinge(static, 200.0), periods=40)
    theta = q - static / H_K
    x_st = 200.0 / H_K
    last = t > 38 / F_DRIVE
    amp = 0.5 * np.ptp(theta[last])
    r = H_B / 200.0
    assert r < 0.85 * _dh_bound(H_BETA)
    assert amp / x_st == pytest.approx(_dh_amplitude(H_BETA, r), rel=1e-2)
    cycles, means = _cycle_means(t, theta, 10)
    drift = np.polyfit(cycles, means, 1)[0]
    assert abs(drift) < 1e-4 * amp
    assert abs(means[-5:].mean()) < 1e-3 * amp  # centred on M_s/k


def test_hinge_stick_slip_switches_at_breakaway():
    """Stick-slip regime (M_d = 120 N*m, r = 0.79 > the bound 0.60, plus 40 N*m static): while
    stuck the hinge does not move and its friction torque balances the rest exactly (the TP at
    rest: tau_f = -(M - k q), within the break-away); it slides only with |tau_f| = 95 N*m,
    opposing the motion; the time stuck and the amplitude match the piecewise-analytic
    solution (rigid Coulomb, static = kinetic) to 2 % of the window / 1 % of the amplitude; and
    the mean angle does not walk (below 1e-4 of the amplitude per cycle; measured 4.6e-5).
    Amplitude measured +0.16 % off the analytic solution."""
    static, amp_d = 40.0, 120.0
    t, m, q, tf, slid = _hinge_steps(_hinge(static, amp_d), periods=30)
    assert H_B / amp_d > _dh_bound(H_BETA)
    # stuck steps: at rest (q equal to the last step's) and not moved by this step; the step
    # that stops the hinge also takes its momentum out (tau_f then holds J dq/dt / dt more)
    dq = np.diff(q)
    still = np.abs(dq) < 1e-15
    stuck = np.r_[False, still[:-1] & still[1:], False] & (slid < 0.5)
    moving = slid > 0.5
    assert stuck.mean() > 0.1 and moving.mean() > 0.1
    hold = m - H_K * q  # the torque the friction must hold at rest
    assert np.abs(hold[stuck]).max() <= H_B * (1 + 1e-9)
    assert np.abs(tf[stuck] + hold[stuck]).max() < 1e-6 * H_B
    assert np.abs(np.abs(tf[moving]) - H_B).max() < 1e-9 * H_B
    v_next = np.r_[dq, 0.0]  # the velocity the step gave (semi-implicit Euler)
    sel = moving & (np.abs(v_next) > 1e-3 * np.abs(v_next).max())
    assert np.all(np.sign(tf[sel]) == -np.sign(v_next[sel]))
    # against the analytic solution, in theta - M_s/k (the static torque only shifts it)
    theta = q - static / H_K
    ref, intervals = coulomb_oscillator(H_J, H_K, amp_d, H_B, W_DRIVE, t)
    win = t > 28 / F_DRIVE
    t0, t1 = t[win][0], t[win][-1]
    stuck_ref = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in intervals) / (t1 - t0)
    # a step that does not move the hinge is a stuck step; each stop's ends are resolved to a
    # step: 4 stops in the window of 229 steps, up to 3.5 % (measured 0.75 %).  Tolerance 2 %.
    assert np.r_[still, False][win].mean() == pytest.approx(stuck_ref, abs=2e-2)
    assert 0.5 * np.ptp(theta[win]) == pytest.approx(0.5 * np.ptp(ref[win]), rel=1e-2)
    cycles, means = _cycle_means(t, theta, 8)
    assert abs(np.polyfit(cycles, means, 1)[0]) < 1e-4 * 0.5 * np.ptp(ref[win])


def test_hinge_holds_exactly_below_breakaway():
    """No spring, |M_s| + M_d = 90 N*m < 95 N*m: the exact solution never moves; the hinge must
    not creep at all over 30 cycles (the anchor holds the position, not only the speed)."""
    t, _, q, tf, slid = _hinge_steps(_hinge(50.0, 40.0, k=0.0), periods=30)
    assert np.abs(q - q[0]).max() < 1e-13
    assert slid.max() == 0.0


def test_measured_mobility_is_j_minv_jt():
    """The solve's effective masses, measured from PyBullet's own step, against the mobility
    built by hand: a TP-like body (37 kg, full inertia with a product) on the aft mount's chain
    (slider, slider, pin, pin) from the ground.  With J the chain's Jacobian at the COM (a
    slider: its axis; a pin: axis x (COM - pin), and the axis) and M = J^T diag(m, I) J the
    joints' mass matrix, the body's 6x6 world-frame inverse mass is J M^-1 J^T and the joint
    rows' M^-1 (the chain's massless links weigh 1e-9 kg: 1e-10 of the TP).  Within 1e-6; the
    joint rows also against PyBullet's calculateMassMatrix."""
    from combviz.engine.world import pb

    com, origin = np.array([0.3, 0.05, -0.1]), np.array([0.8, 0.0, -0.05])
    axes = [np.array([1.0, 0.0, 0.2]) / math.hypot(1.0, 0.2), np.array([0.0, 1.0, 0.0]),
            np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])]
    raw = {
        "name": "tp_chain",
        "gravity": {"vector_m_s2": [0.0, 0.0, -9.80665]},
        "bodies": {"tp": {"mass_kg": 37.2, "com_m": com.tolist(),
                          "inertia_kg_m2": {"xx": 2.2, "yy": 5.5, "zz": 4.5, "xz": -0.7}}},
        "joints": {"mount": {
            "type": "chain", "parent": "ground", "child": "tp", "origin_m": origin.tolist(),
            "chain": [{"type": t, "axis": [1.0, 0.0, 0.2] if j == 0 else a.tolist()}
                      for j, (t, a) in enumerate(zip(["slider", "slider", "pin", "pin"], axes,
                                                     strict=True))],
            "stiffness": [1e7, 1e7, 0.0, 0.0], "breakaway": [0.0, 600.0, 95.0, 0.0]}},
        "run": {"duration_s": 0.01, "dt_s": DT},
    }
    design = load_design_dict(raw, file="<test>")
    sim = Simulation(design)
    try:
        y = sim.measure_mobility()
        info = sim.world.bodies[0]
        q = [pb.getJointState(info.mb, d.pb_index, physicsClientId=sim.world.cid)[0]
             for d in sim.world.joint_dofs]
        m_pb = np.array(pb.calculateMassMatrix(info.mb, q, physicsClientId=sim.world.cid))
    finally:
        sim.close()
    jac = np.zeros((6, 4))
    for j, a in enumerate(axes):
        if j < 2:
            jac[:3, j] = a
        else:
            jac[:3, j] = np.cross(a, com - origin)
            jac[3:, j] = a
    inertia = np.array(design.bodies["tp"].inertia_tensor_assembly())
    m_body = np.block([[37.2 * np.eye(3), np.zeros((3, 3))], [np.zeros((3, 3)), inertia]])
    m_q = jac.T @ m_body @ jac
    minv = np.linalg.inv(m_q)
    body = jac @ minv @ jac.T
    scale = np.abs(body).max()
    np.testing.assert_allclose(y[:6, :6], body, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(y[6:, 6:], minv, rtol=1e-6, atol=1e-6 * np.abs(minv).max())
    np.testing.assert_allclose(y[6:, :6], minv @ jac.T, rtol=1e-6, atol=1e-6 * scale)
    np.testing.assert_allclose(m_pb, m_q, rtol=1e-6, atol=1e-6 * np.abs(m_q).max())
