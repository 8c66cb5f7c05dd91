"""Verification of the core engine against answers combviz did not produce.

Each model is a design file in assets/designs/ whose ``description`` states the closed form;
the tests vary it through the raw TOML dict.  Every expected value is computed here from the
design's input numbers (E, nu, R, m, k, ...) - never from combviz's own helpers - or from an
independent high-accuracy integration (scipy DOP853) of the same equations.

About the tolerances: PyBullet integrates with semi-implicit (symplectic) Euler, which is first
order in dt.  Each tolerance below says which error it allows for and how big that error is
(measured value quoted, dt = 1e-4 s unless stated).
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from combviz.engine.sim import simulate
from combviz.design.load import load_design, load_design_dict

G0 = 9.80665


# --------------------------------------------------------------------------- helpers


def _raw(name: str) -> tuple[dict, object]:
    """A deep copy of a built-in design's TOML dict, and its path."""
    _, raw, path = load_design(name)
    return copy.deepcopy(raw), path


def _run(raw: dict, path, **run_updates):
    """Validate the (edited) raw design, override run settings, simulate."""
    raw = copy.deepcopy(raw)
    raw["run"] = {**raw.get("run", {}), **run_updates}
    return simulate(load_design_dict(raw, file=path))


def _body_rotation(res, name: str) -> np.ndarray:
    """Rotation of the body from its t = 0 pose, (ns, 3, 3).  The sampled quaternion is that of
    the COM-principal frame; R(t) = R_p(t) R_p(0)^T is the body's own rotation."""
    rp = Rotation.from_quat(res.body(name)[:, 3:7]).as_matrix()
    return rp @ rp[0].T


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) index ranges of the True runs of a boolean array."""
    m = np.r_[False, mask, False].astype(int)
    d = np.diff(m)
    return list(zip(np.where(d == 1)[0], np.where(d == -1)[0], strict=True))


# --------------------------------------------------------------------------- 1. oscillator


def test_forced_damped_oscillator_amplitude_and_phase():
    """Least-squares sine fit of the steady response vs X = (F/k)/sqrt((1-b^2)^2 + (2 z b)^2),
    phase lag atan2(2 z b, 1 - b^2)."""
    raw, path = _raw("oscillator")
    m = raw["bodies"]["block"]["mass_kg"]
    assert (raw["joints"]["rail"]["stiffness"], raw["joints"]["rail"]["damping"]) == (
        "10000 N/m", "10 N*s/m")
    k, c = 10000.0, 10.0
    f0, freq = 10.0, raw["loads"]["drive"]["harmonics"][0]["frequency_hz"]
    res = _run(raw, path)
    win = res.window_mask()
    t, x = res.t_s[win], res.body("block")[win, 0]
    w = 2 * math.pi * freq
    basis = np.c_[np.sin(w * t), np.cos(w * t), np.ones_like(t)]
    a, b, _ = np.linalg.lstsq(basis, x, rcond=None)[0]
    amp, lag = math.hypot(a, b), math.atan2(-b, a)  # x = X sin(w t - lag)

    wn, zeta = math.sqrt(k / m), c / (2 * math.sqrt(k * m))
    beta = w / wn
    amp_cf = (f0 / k) / math.sqrt((1 - beta**2) ** 2 + (2 * zeta * beta) ** 2)
    lag_cf = math.atan2(2 * zeta * beta, 1 - beta**2)
    # The start-up transient has decayed by exp(-zeta wn t) = exp(-12.5) at the window start.
    # Amplitude: measured -0.064 %; the first-order Euler error (backward-difference damping,
    # c w dt/2 relative to the net restoring force) is of that size.  5x margin -> 0.3 %.
    assert amp / amp_cf - 1 == pytest.approx(0.0, abs=3e-3)
    # Phase: measured 1.1e-4 rad.  1e-3 rad is 4x below w dt/2 = 3.8e-3 rad, so a half-step
    # misalignment between the load and the sampled state would fail this test.
    assert lag - lag_cf == pytest.approx(0.0, abs=1e-3)


# --------------------------------------------------------------------------- 2. Den Hartog


def _dh_u(beta: float) -> float:
    return math.sin(math.pi / beta) / (beta * (1 + math.cos(math.pi / beta)))


def _dh_amplitude(beta: float, r: float) -> float:
    """Den Hartog (1931): X / x_st of the non-stop steady motion."""
    return math.sqrt(1 / (1 - beta**2) ** 2 - r**2 * _dh_u(beta) ** 2)


def _dh_bound(beta: float) -> float:
    """Largest r = F0/P0 for which the motion does not stop during a cycle."""
    return ((1 - beta**2) ** 2 * _dh_u(beta) ** 2 + ((1 - beta**2) / beta**2) ** 2) ** -0.5


# the design's numbers (den_hartog.toml): m, k, P0, mu
DH_M, DH_K, DH_P0, DH_MU = 1.0, 100.0, 1.0, 0.5


def _dh_run(beta: float, r: float, *, friction: str = "contact", periods: int = 14):
    """The den_hartog design at frequency ratio beta and friction ratio r = F0/P0.  friction =
    "contact": bristle sphere-plane contact with normal load N = r P0 / mu (the preload);
    "joint": the slider's break-away friction F0 = r P0 (a PyBullet velocity motor)."""
    raw, path = _raw("den_hartog")
    w = beta * math.sqrt(DH_K / DH_M)
    period = 2 * math.pi / w
    raw["loads"]["drive"]["harmonics"][0]["frequency_hz"] = w / (2 * math.pi)
    if friction == "contact":
        raw["contacts"]["pad"]["preload_n"] = r * DH_P0 / DH_MU
    else:
        del raw["contacts"]
        raw["joints"]["rail"]["breakaway"] = r * DH_P0
    res = _run(raw, path, duration_s=periods * period, steady_window_s=2 * period)
    return res, w, period


def _coulomb_reference(m, k, p0, f0, w, t_eval):
    """Independent solution of m x'' + k x + f0 sgn(x') = p0 cos(w t) from rest, with sticking
    (static = kinetic friction): event-driven DOP853 integration of each sliding phase, exact
    stick/break-away logic.  Returns x and v at t_eval and the list of stuck intervals."""
    t_end = float(t_eval[-1])
    x_out, v_out = np.zeros_like(t_eval), np.zeros_like(t_eval)
    stuck: list[tuple[float, float]] = []
    h = 2 * math.pi / w / 400
    t, x, v = 0.0, 0.0, 0.0
    while t < t_end:
        if v == 0.0 and abs(p0 * math.cos(w * t) - k * x) <= f0:
            # stuck: find when the load minus the spring force reaches the friction limit
            def excess(tt, x=x):
                return abs(p0 * math.cos(w * tt) - k * x) - f0

            tt = t
            while tt < t_end and excess(tt + h) <= 0:
                tt += h
            t_go = t_end if tt >= t_end else brentq(excess, tt, tt + h, xtol=1e-14)
            sel = (t_eval >= t) & (t_eval <= t_go)
            x_out[sel], v_out[sel] = x, 0.0
            stuck.append((t, t_go))
            t = t_go
            if t >= t_end:
                break
        s = math.copysign(1.0, p0 * math.cos(w * t) - k * x) if v == 0.0 else math.copysign(1.0, v)

        def rhs(tt, y, s=s):
            return [y[1], (p0 * math.cos(w * tt) - k * y[0] - f0 * s) / m]

        def stops(tt, y):
            return y[1]

        stops.terminal, stops.direction = True, -s
        sol = solve_ivp(rhs, (t, t_end), [x, v], method="DOP853", events=stops, dense_output=True,
                        rtol=1e-11, atol=1e-14, max_step=h * 8)
        t_next = float(sol.t[-1])
        sel = (t_eval > t) & (t_eval <= t_next)
        x_out[sel], v_out[sel] = sol.sol(t_eval[sel])
        t, x, v = t_next, float(sol.y[0, -1]), 0.0 if sol.status == 1 else float(sol.y[1, -1])
    return x_out, v_out, stuck


@pytest.mark.parametrize(
    ("beta", "r", "friction", "tol"),
    [
        # bristle contact: the stick spring makes reversals elastic over 2 F0/k_t = 10 nm; its
        # effect on X scales like sqrt(k/k_t) = 1e-3 (measured +0.17 %, -0.03 %, +0.22 %, and
        # shrinking with k_t: 0.37 % at k_t = 1e7).  Tolerance 0.5 %.
        (1.5, 0.5, "contact", 5e-3),
        (0.8, 0.5, "contact", 5e-3),
        (2.0, 0.4, "contact", 5e-3),
        # joint break-away (implicit velocity motor, exact stick): measured -0.03 %, +0.02 %
        # (first-order Euler, w dt ~ 1e-3).  Tolerance 0.2 %.
        (1.5, 0.5, "joint", 2e-3),
        (0.8, 0.5, "joint", 2e-3),
    ],
)
def test_den_hartog_amplitude(beta, r, friction, tol):
    assert r < 0.95 * _dh_bound(beta)  # the closed form holds only for non-stop motion
    res, _, _ = _dh_run(beta, r, friction=friction)
    x = res.body("block")[res.window_mask(), 0]
    ratio = 0.5 * (x.max() - x.min()) / (DH_P0 / DH_K)
    # 14 periods: the exact solution is within 1e-4 of X over the window (start-up transient
    # left: 0.5e-5, 8e-5, 2e-5 for the three (b, r))
    assert ratio / _dh_amplitude(beta, r) - 1 == pytest.approx(0.0, abs=tol)


@pytest.mark.parametrize(
    ("beta", "bound_fraction"),
    [(1.5, 0.95), (1.5, 1.05), (1.5, 1.3), (0.8, 0.95), (0.8, 1.1)],
)
def test_den_hartog_stop_bound(beta, bound_fraction):
    """Below Den Hartog's bound the block never stops; above it, it sticks (velocity zero for a
    finite time) twice per cycle, as long as the exact solution says."""
    r = bound_fraction * _dh_bound(beta)
    res, w, period = _dh_run(beta, r)
    win = res.window_mask()
    t, v = res.t_s[win], res.body("block")[win, 7]
    _, v_ref, stuck = _coulomb_reference(DH_M, DH_K, DH_P0, r * DH_P0, w, res.t_s)
    v_ref = v_ref[win]
    t0, t1 = t[0], t[-1]
    stuck_ref = sum(max(0.0, min(b, t1) - max(a, t0)) for a, b in stuck) / (t1 - t0)

    # "slow": |v| below 1 % of its peak.  While stuck the block only rings on the stick
    # spring (< 0.1 % of the peak velocity).  A reversal near the bound is slow too: measured
    # longest slow run 0.6 % and 0.9 % of a period at 0.95x the bound (the exact solution's
    # are alike), against 6 % for each stop at 1.05x the bound.  A stop: a slow run > 3 %.
    slow = np.abs(v) < 1e-2 * np.abs(v).max()
    long_stops = [(a, b) for a, b in _runs(slow) if (b - a) * (t[1] - t[0]) > 0.03 * period]
    if bound_fraction < 1:
        assert stuck_ref == 0.0  # the bound itself, checked on the exact solution
        assert long_stops == []
    else:
        assert stuck_ref > 0.05
        inner = [s for s in long_stops if s[0] > 0 and s[1] < len(t)]  # not cut by the window
        assert len(inner) >= 3  # two stops per period, 2 periods in the window
    # the same measure on the exact solution, sample for sample: measured differences
    # 0.0000-0.0024 (fractions of the window).  Tolerance 0.01.
    slow_ref = np.abs(v_ref) < 1e-2 * np.abs(v_ref).max()
    assert slow.mean() == pytest.approx(slow_ref.mean(), abs=0.01)
    # the bristle law's stick state (slip speed exactly 0) against the exact stuck time:
    # measured 0.0006/0, 0.0782/0.0799, 0.4203/0.4213, 0.0003/0, 0.5032/0.5032 (the stick
    # state starts and ends within a few steps of the exact instants; one sample is 0.03 -
    # 0.06 % of the window).  Tolerance 0.005.
    stuck_sim = float(np.mean(res.slip_speed_m_s[win, 0] == 0.0))
    assert stuck_sim == pytest.approx(stuck_ref, abs=5e-3)


# --------------------------------------------------------------------------- 3. Hertz


def _e_star(e1, nu1, e2, nu2):
    return 1.0 / ((1 - nu1**2) / e1 + (1 - nu2**2) / e2)


R_BALL = 0.010  # the ball's radius in both Hertz designs


def _elliptical_radius(kappa_1: float, kappa_2: float, load_n: float) -> float:
    """The radius R for which the circular formulas, delta = (9 F^2 / (16 E*^2 R))^(1/3) and
    dF/d(delta) = 2 E* (3 F R / (4 E*))^(1/3), give the exact elliptical Hertz contact of
    relative principal curvatures kappa_1, kappa_2 (F = k delta^1.5 holds exactly for an
    ellipse).  Johnson 1985 sec. 4.2(b) in his own variables: A <= B half the curvatures,
    k = b/a, e^2 = 1 - k^2, B/A = ((1/k^2) E(e) - K(e)) / (K(e) - E(e)),
    a^3 = 3 F (K - E) / (2 pi e^2 A E*), delta = A e^2 a^2 K / (K - E); K and E by quadrature."""
    e_star = _e_star(200e9, 0.3, 200e9, 0.3)
    lo, hi = sorted((kappa_1 / 2, kappa_2 / 2))

    def ke(k):
        e2 = 1 - k * k
        kk = quad(lambda t: (1 - e2 * math.sin(t) ** 2) ** -0.5, 0, math.pi / 2, epsrel=1e-13)[0]
        ee = quad(lambda t: (1 - e2 * math.sin(t) ** 2) ** 0.5, 0, math.pi / 2, epsrel=1e-13)[0]
        return e2, kk, ee

    def ratio_error(k):
        _, kk, ee = ke(k)
        return (ee / k**2 - kk) / (kk - ee) - hi / lo

    k = brentq(ratio_error, 1e-3, 1 - 1e-7, xtol=1e-15)
    e2, kk, ee = ke(k)
    a = (3 * load_n * (kk - ee) / (2 * math.pi * e2 * lo * e_star)) ** (1 / 3)
    delta = lo * e2 * a * a * kk / (kk - ee)
    return 9 * load_n**2 / (16 * e_star**2 * delta**3)


def _hertz_case(geometry: str):
    """(raw, path, radius computed here from the curvatures: exact for the circular contacts,
    the exact elliptical solution's for the bore and the cylinder)."""
    if geometry in ("sphere_in_bore", "sphere_in_collar"):
        # the bore r2/r1 = 1.2: Greenwood's circle (A B)^(-1/2) gives 4.4 % more approach; the
        # collar's r2/r1 = 1.01 (the MS9E nozzle collar's: B/A = 101, b/a = 0.055): 27 % more
        raw, path = _raw("hertz_sphere_in_bore")
        r2 = 0.012 if geometry == "sphere_in_bore" else 0.0101
        if geometry == "sphere_in_collar":
            raw["contacts"]["seat"]["b"]["radius_m"] = r2
            for where in (raw["bodies"]["ball"]["com_m"], raw["contacts"]["seat"]["a"]["center_m"]):
                where[2] = -(r2 - R_BALL)
        f = raw["bodies"]["ball"]["mass_kg"] * G0
        return raw, path, _elliptical_radius(1 / R_BALL - 1 / r2, 1 / R_BALL, f)
    raw, path = _raw("hertz_sphere_flat")
    c = raw["contacts"]["seat"]
    if geometry == "sphere_plane":
        return raw, path, R_BALL
    if geometry == "sphere_sphere":  # a 20 mm ball on the ground, just touching
        r2 = 0.020
        c["type"] = "sphere_sphere"
        c["b"] = {"center_m": [0.0, 0.0, -(R_BALL + r2)], "radius_m": r2}
        return raw, path, R_BALL * r2 / (R_BALL + r2)
    if geometry == "sphere_cylinder":  # on top of a 15 mm rod along x
        r2 = 0.015
        c["type"] = "sphere_cylinder"
        c["b"] = {"point_m": [0.0, 0.0, -(R_BALL + r2)], "axis": [1.0, 0.0, 0.0], "radius_m": r2}
        f = raw["bodies"]["ball"]["mass_kg"] * G0
        return raw, path, _elliptical_radius(1 / R_BALL + 1 / r2, 1 / R_BALL, f)
    raise ValueError(geometry)


def _settled(res):
    """(indentation from the ball's displacement, reported indentation, reported load)."""
    z = res.body("ball")[:, 2]
    return z[0] - z[-1], res.indentation_m[-1, 0], res.load_n[-1, 0]


@pytest.mark.parametrize("geometry", ["sphere_plane", "sphere_in_bore", "sphere_in_collar",
                                      "sphere_sphere", "sphere_cylinder"])
def test_hertz_static_indentation(geometry):
    raw, path, r_eq = _hertz_case(geometry)
    e, nu = 200e9, 0.3  # the designs' steel
    e_star = _e_star(e, nu, e, nu)
    f = raw["bodies"]["ball"]["mass_kg"] * G0
    delta_cf = (9 * f**2 / (16 * e_star**2 * r_eq)) ** (1 / 3)
    res = _run(raw, path)
    d_pos, d_rep, load = _settled(res)
    # Left over from the drop onto the contact: exp(-zeta wn t) ~ 1e-8 after 50 ms (zeta ~ 0.2,
    # wn ~ 2000 rad/s); measured |error| <= 2e-9 on all four.  Tolerance 1e-4 (room for a
    # longer ring-down if the damping or mass is varied).
    assert d_pos / delta_cf - 1 == pytest.approx(0.0, abs=1e-4)
    assert d_rep / delta_cf - 1 == pytest.approx(0.0, abs=1e-4)
    assert load / f - 1 == pytest.approx(0.0, abs=1e-4)
    # the contact point sits midway in the overlap, R1 - delta/2 below the ball centre
    p = res.point_world_m[-1, 0]
    ball = res.body("ball")[-1, :3]
    assert p - ball == pytest.approx([0.0, 0.0, -(R_BALL - 0.5 * delta_cf)], abs=1e-9)


@pytest.mark.parametrize("geometry", ["sphere_plane", "sphere_in_bore", "sphere_in_collar"])
def test_hertz_contact_stiffness(geometry):
    """dF/d(delta) = 2 E* a, a = (3 F R / (4 E*))^(1/3), by a central difference of two static
    solutions at F (1 -/+ 2 %)."""
    raw, path, r_eq = _hertz_case(geometry)
    e_star = _e_star(200e9, 0.3, 200e9, 0.3)
    m = raw["bodies"]["ball"]["mass_kg"]
    f = m * G0
    deltas = []
    for s in (0.98, 1.02):
        raw["gravity"] = {"vector_m_s2": [0.0, 0.0, -G0 * s]}
        deltas.append(_settled(_run(raw, path, duration_s=0.06))[0])
    k_fd = (0.04 * f) / (deltas[1] - deltas[0])
    a = (3 * f * r_eq / (4 * e_star)) ** (1 / 3)
    # central-difference error (2/27) eps^2 = 3.0e-5 at eps = 2 % (measured -2.96e-5 on both:
    # the simulated statics are exact); settling residue ~1e-10.  Tolerance 1e-3.
    assert k_fd / (2 * e_star * a) - 1 == pytest.approx(0.0, abs=1e-3)


# --------------------------------------------------------------------------- 4. rigid body


def _tensor(raw_body: dict) -> np.ndarray:
    """Inertia tensor in assembly axes, built here from the design's raw numbers."""
    i = raw_body["inertia_kg_m2"]
    s = -1.0 if raw_body.get("products", "tensor") == "integral" else 1.0
    t = np.array([
        [i["xx"], s * i.get("xy", 0.0), s * i.get("xz", 0.0)],
        [s * i.get("xy", 0.0), i["yy"], s * i.get("yz", 0.0)],
        [s * i.get("xz", 0.0), s * i.get("yz", 0.0), i["zz"]],
    ])
    rot = Rotation.from_euler("xyz", raw_body.get("inertia_axes_rpy_rad", [0, 0, 0])).as_matrix()
    return rot @ t @ rot.T  # scipy "xyz" (lower case) = extrinsic roll-pitch-yaw


def _euler_reference(tensor, w0, t_eval):
    """World angular velocity of a torque-free body (DOP853, rtol 1e-10): dR/dt = [w]x R,
    L constant, w = (R I R^T)^-1 L."""
    def rhs(_, y):
        rot = y.reshape(3, 3)
        w = np.linalg.solve(rot @ tensor @ rot.T, l0)
        return (np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) @ rot).ravel()

    l0 = tensor @ w0
    sol = solve_ivp(rhs, (0, t_eval[-1]), np.eye(3).ravel(), method="DOP853", rtol=1e-10,
                    atol=1e-12, t_eval=t_eval)
    rots = sol.y.T.reshape(-1, 3, 3)
    return np.array([np.linalg.solve(r @ tensor @ r.T, l0) for r in rots])


def _tp_variant(variant: str) -> tuple[dict, object]:
    raw, path = _raw("torque_free_body")
    b = raw["bodies"]["tp"]
    if variant == "integral":  # the same tensor given as product integrals
        b["products"] = "integral"
        b["inertia_kg_m2"]["xy"] = 0.695
    elif variant == "rotated":  # all three products, in axes turned from the assembly axes
        b["inertia_kg_m2"].update(xz=0.31, yz=-0.42)
        b["inertia_axes_rpy_rad"] = [0.3, -0.5, 0.9]
    return raw, path


@pytest.mark.parametrize("variant", ["tp", "integral", "rotated"])
def test_torque_free_body_conserves_momentum_and_energy(variant):
    raw, path = _tp_variant(variant)
    b = raw["bodies"]["tp"]
    tensor = _tensor(b)
    w0 = np.array(b["angular_velocity_rad_s"], float)
    res = _run(raw, path)
    st = res.body("tp")
    w = st[:, 10:13]
    rot = _body_rotation(res, "tp")
    l_sim = np.einsum("nij,jk,nlk,nl->ni", rot, tensor, rot, w)  # R I R^T w
    l0 = tensor @ w0
    e_sim = 0.5 * np.einsum("ni,ni->n", w, l_sim)
    e0 = 0.5 * w0 @ l0
    assert w[0] == pytest.approx(w0, abs=1e-12)
    # Symplectic Euler is not symplectic for the rigid-rotation (gyroscopic) term: L and T drift
    # linearly with t*dt.  Measured over 4 s at dt = 1e-4: |dL|/|L| <= 4.2e-4, dT/T = +7.3e-4,
    # |w - w_ref|/|w0| = 7.9e-4 (all 10x larger at dt = 1e-3).  Tolerance 2e-3 each.  A wrong
    # sign of Ixy gives |dL|/|L| = 0.66, so the direction of L is checked far more tightly
    # than any convention error could hide in.
    assert np.abs(l_sim - l0).max() / np.linalg.norm(l0) < 2e-3
    assert np.abs(e_sim / e0 - 1).max() < 2e-3
    w_ref = _euler_reference(tensor, w0, res.t_s)
    assert np.abs(w - w_ref).max() / np.linalg.norm(w0) < 2e-3
    assert np.abs(w - w0).max() > 0.3 * np.linalg.norm(w0)  # it does wobble: a real test
    # the COM drifts uniformly: x0 + v0 t (no force acts)
    x_cf = np.array(b["com_m"]) + np.outer(res.t_s, b["velocity_m_s"])
    assert st[:, :3] == pytest.approx(x_cf, abs=1e-9)


@pytest.mark.parametrize("variant", ["tp", "integral", "rotated"])
def test_torque_free_body_initial_angular_acceleration(variant):
    """t = 0+: Euler's equations with the design's tensor, dw/dt = -I^-1 (w0 x I w0)."""
    raw, path = _tp_variant(variant)
    b = raw["bodies"]["tp"]
    tensor = _tensor(b)
    w0 = np.array(b["angular_velocity_rad_s"], float)
    dt = 1e-5
    res = _run(raw, path, dt_s=dt, duration_s=3 * dt, sample_rate_hz=1 / dt)
    w = res.body("tp")[:, 10:13]
    alpha_cf = -np.linalg.solve(tensor, np.cross(w0, tensor @ w0))
    alpha_sim = (w[1] - w[0]) / dt
    # PyBullet's explicit gyroscopic term makes w1 = w0 + dt alpha(0) exactly (measured
    # 2e-12); an implicit one would differ by ~ |w| dt = 4e-5.  Tolerance 1e-3, while a flipped
    # sign of Ixy changes alpha by 52 % (TP) to 96 % (rotated variant).
    assert np.linalg.norm(alpha_sim - alpha_cf) / np.linalg.norm(alpha_cf) < 1e-3


def test_torque_free_body_drift_is_first_order_in_dt():
    """The energy drift is the integrator's (first order in dt), not a modelling error."""
    raw, path = _raw("torque_free_body")
    tensor = _tensor(raw["bodies"]["tp"])
    drift = []
    for dt in (1e-3, 1e-4):
        res = _run(raw, path, dt_s=dt, duration_s=2.0)
        w = res.body("tp")[:, 10:13]
        rot = _body_rotation(res, "tp")
        e = 0.5 * np.einsum("ni,nij,jk,nlk,nl->n", w, rot, tensor, rot, w)
        drift.append(abs(e[-1] / e[0] - 1))
    # measured ratio 10.03 (drift 3.7e-3 and 3.7e-4 over 2 s)
    assert 7 < drift[0] / drift[1] < 13


# --------------------------------------------------------------------------- 5. hinge


HINGE_MB = 2.0  # hinge_breakaway.toml: breakaway 2 N*m
HINGE_J = 0.01 + 2.0 * 0.1**2  # Izz + m d^2 about the hinge axis


def _hinge_angle(res) -> np.ndarray:
    rot = _body_rotation(res, "arm")
    return np.unwrap(np.arctan2(rot[:, 1, 0], rot[:, 0, 0]))


@pytest.mark.parametrize("torque", [1.0, 1.99])
def test_hinge_holds_below_breakaway(torque):
    raw, path = _raw("hinge_breakaway")
    raw["loads"]["drive"]["static"] = torque
    res = _run(raw, path)
    # PyBullet's velocity motor holds zero speed exactly while it can (measured 0.0)
    assert np.abs(_hinge_angle(res)).max() < 1e-9
    assert np.abs(res.body("arm")[:, 10:13]).max() < 1e-9


@pytest.mark.parametrize("torque", [3.0, 6.0])
def test_hinge_slides_above_breakaway_energy_balance(torque):
    raw, path = _raw("hinge_breakaway")
    raw["loads"]["drive"]["static"] = torque
    res = _run(raw, path)
    t, theta, w = res.t_s, _hinge_angle(res), res.body("arm")[:, 12]
    alpha = (torque - HINGE_MB) / HINGE_J
    # constant acceleration is integrated exactly in w (measured 2e-14 relative)
    assert w[1:] == pytest.approx(alpha * t[1:], rel=1e-9)
    # the arm turns about the hinge: the COM stays 0.1 m from the axis, in the plane
    com = res.body("arm")[:, :3]
    assert np.hypot(com[:, 0], com[:, 1]) == pytest.approx(0.1, abs=1e-9)
    assert np.abs(com[:, 2]).max() < 1e-9
    # energy: work in M*theta = kinetic energy + friction work; friction work = Mb*theta.
    w_in = torque * theta[-1]
    ke = 0.5 * HINGE_J * w[-1] ** 2
    friction_work = w_in - ke
    # semi-implicit Euler: theta_n = alpha dt^2 n(n+1)/2 vs w_n = alpha dt n, so
    # KE/((M-Mb) theta) = n/(n+1) -> relative error (M-Mb)/(Mb (n+1)) in the friction work
    # (measured 1.0e-4 and 4.0e-4 for M = 3 and 6 N*m).  Tolerance: twice that.
    n = round(t[-1] / res.dt_s)  # steps taken to the last sample
    tol = 2 * (torque - HINGE_MB) / (HINGE_MB * (n + 1))
    assert friction_work / (HINGE_MB * theta[-1]) - 1 == pytest.approx(0.0, abs=tol)


def test_hinge_driven_by_a_point_force_on_the_link():
    """The same hinge driven by a force, not a torque: 15 N at 0.2 m from the axis (the COM is
    at 0.1 m), along the body's y axis so it stays tangential: moment 3 N*m about the hinge.
    Checks that a force applied at a point of a jointed body (a multibody link) acts about
    the right centre - the path every contact force on a jointed body takes."""
    raw, path = _raw("hinge_breakaway")
    raw["loads"]["drive"] = {"body": "arm", "kind": "force", "direction": [0.0, 1.0, 0.0],
                             "frame": "body", "point_m": [0.2, 0.0, 0.0], "static": 15.0,
                             "ramp": False}
    res = _run(raw, path)
    t, w = res.t_s, res.body("arm")[:, 12]
    alpha = (15.0 * 0.2 - HINGE_MB) / HINGE_J
    # exact in w, as with the pure torque (the force applied at the COM instead of at its
    # point would give 1.5 N*m - below break-away - and no motion at all)
    assert w[1:] == pytest.approx(alpha * t[1:], rel=1e-6)


def test_hinge_breaks_away_when_a_rising_torque_reaches_breakaway():
    """M(t) = M0 sin(2 pi f t), M0 = 2 Mb: stuck until t_b = asin(Mb/M0)/(2 pi f), then
    J w' = M0 sin(W t) - Mb: w(t) = [M0 (cos W t_b - cos W t)/W - Mb (t - t_b)] / J."""
    raw, path = _raw("hinge_breakaway")
    m0, f = 2 * HINGE_MB, 1.0
    raw["loads"]["drive"].update(static=0.0, harmonics=[{"amplitude": m0, "frequency_hz": f}])
    res = _run(raw, path, duration_s=0.4)
    t, w = res.t_s, res.body("arm")[:, 12]
    om = 2 * math.pi * f
    t_b = math.asin(HINGE_MB / m0) / om
    before = t < t_b - 1e-3
    assert np.abs(_hinge_angle(res)[before]).max() < 1e-12
    w_cf = np.where(t > t_b, (m0 * (math.cos(om * t_b) - np.cos(om * t)) / om
                              - HINGE_MB * (t - t_b)) / HINGE_J, 0.0)
    # break-away is resolved to one step; the acceleration is zero at t_b, so the error is
    # O(alpha' dt^2) plus the first-order Euler error (measured 2.3e-4 of the peak).
    # Tolerance 1e-3.
    assert np.abs(w - w_cf).max() < 1e-3 * np.abs(w_cf).max()


# --------------------------------------------------------------------------- 6. dt convergence


def test_time_step_convergence_of_mean_lv():
    raw, path = _raw("tripod_rubbing")
    res = {dt: _run(raw, path, dt_s=dt) for dt in (1e-4, 5e-5)}
    lv = {dt: r.means()["mean_lv_w"] for dt, r in res.items()}
    change = np.abs(lv[5e-5] / lv[1e-4] - 1)
    # requirement: < 1 % per contact (measured 0.15 %, 0.28 %, 0.28 %)
    assert change.max() < 0.01
    # premise of the test: the contacts really slide, at micron amplitude
    r = res[5e-5]
    win = r.window_mask()
    x = r.body("plate")[win, 0]
    assert 2e-6 < x.max() - x.min() < 50e-6  # measured ~16 um p-p (incl. a slow walk)
    assert (r.slip_speed_m_s[win] > 0).mean() > 0.5
    # and the static load split of a symmetric tripod: (F + m g) / 3 per ball
    m = raw["bodies"]["plate"]["mass_kg"]
    assert r.means()["mean_load_n"] == pytest.approx((30.0 + m * G0) / 3, rel=1e-3)


# --------------------------------------------------------------------------- springs


def test_axial_spring_free_body():
    raw, path = _raw("spring_elements")
    k, c, m, d = 2000.0, 2.0, 0.5, 1e-3  # stretched by 0.100 - 0.099 m
    res = _run(raw, path)
    t, x = res.t_s, res.body("bob")[:, 0]
    wn, z = math.sqrt(k / m), c / (2 * math.sqrt(k * m))
    wd = wn * math.sqrt(1 - z * z)
    decay = np.exp(-z * wn * t)
    x_cf = -d + d * decay * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t))
    # Released from a displacement, symplectic Euler's positions lead by half a step:
    # error ~ d wn dt / 2 = 0.32 % of d (measured 0.32 %, halves with dt).  Tolerance d wn dt.
    assert np.abs(x - x_cf).max() < d * wn * res.dt_s
    assert np.abs(res.body("bob")[:, 1:3]).max() < 1e-12


def test_bushing_free_body():
    raw, path = _raw("spring_elements")
    res = _run(raw, path)
    t = res.t_s
    u = res.body("puck")[:, :3] - np.array([0.0, 0.5, 0.0])
    for i, (k, v0) in enumerate(zip((1000.0, 4000.0, 9000.0), (1e-3, 2e-3, 3e-3), strict=True)):
        w = math.sqrt(k / 1.0)
        x_cf = v0 / w * np.sin(w * t)
        # symplectic Euler's frequency error (w dt)^2/24 accumulates to w t (w dt)^2/24
        # = 1.8e-4 of the amplitude on the stiffest axis (measured 1.8e-4).  Tolerance 1e-3.
        assert np.abs(u[:, i] - x_cf).max() < 1e-3 * v0 / w


def test_joint_spring_between_two_free_bodies():
    """A slider spring on a free-floating multibody (base = a free body, not the ground)."""
    raw, path = _raw("free_two_mass")
    m_a, m_b, k, q0 = 3.0, 1.0, 3000.0, 1e-3
    res = _run(raw, path)
    t, xa, xb = res.t_s, res.body("a")[:, 0], res.body("b")[:, 0]
    w = math.sqrt(k * (m_a + m_b) / (m_a * m_b))
    q = xb - xa - 0.2
    # released from a displacement: half-step phase lead, error ~ q0 w dt / 2 (measured
    # 0.32 % of q0).  Tolerance q0 w dt.
    assert np.abs(q - q0 * (1 - np.cos(w * t))).max() < q0 * w * res.dt_s
    # momentum: the centre of mass does not move (measured 7e-18 m)
    assert np.abs((m_a * xa + m_b * xb) / (m_a + m_b) - m_b * 0.2 / (m_a + m_b)).max() < 1e-12
    assert np.abs(res.body("a")[:, 10:13]).max() < 1e-12  # no rotation appears
