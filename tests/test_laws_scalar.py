"""The per-contact laws the kernel inlines, called one contact at a time, against the
equations that define them: the Hertz-in-series approach (F/kh)^(2/3) + F/ks = delta, the
stick spring's force and state, the slide onto the friction cone, and the implicit friction
solve's force satisfying its own end-of-step equation (v+ = v + dt W (f - f_old)).

Expected values are closed forms, hand arithmetic or residuals of the defining equations, not
a second copy of the code.  The kernel's behaviour in a run is verified elsewhere
(tests/test_verification_friction.py, tests/test_regime.py); these are its building blocks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from combviz.laws import friction as fr
from combviz.laws import normal as nl


# --------------------------------------------------------------------------- normal
def test_linear_and_hertz_scalar():
    assert nl.linear_scalar(1e-6, 0.01, 1e6, 100.0) == pytest.approx(2.0, rel=1e-12, abs=0)
    assert nl.linear_scalar(1e-6, -0.02, 1e6, 100.0) == 0.0  # separating faster: no pull
    assert nl.linear_scalar(0.0, 1.0, 1e6, 100.0) == 0.0 and nl.linear_scalar(-1.0, 1, 1, 1) == 0
    assert nl.hertz_scalar(4e-6, 0.0, 1e10, 0.0) == pytest.approx(1e10 * 8e-9, rel=1e-12, abs=0)
    assert nl.hertz_scalar(4e-6, 0.01, 1e10, 100.0) == pytest.approx(81.0, rel=1e-12, abs=0)
    assert nl.hertz_scalar(4e-6, -1.0, 1e10, 100.0) == 0.0
    assert nl.hertz_scalar(0.0, 1.0, 1e10, 100.0) == 0.0


@pytest.mark.parametrize(("kh", "ks"), [(2e10, 1e6), (2e10, 1e8), (1e9, 5e7), (5e11, 3e6)])
@pytest.mark.parametrize("delta", [1e-7, 2e-6, 5e-5])
def test_hertz_in_series_meets_its_defining_equation(kh, ks, delta):
    """delta = (F/kh)^(2/3) + F/ks: the two springs' approaches add up to delta (to 1e-10)."""
    f = nl.hertz_series_scalar(delta, 0.0, kh, ks, 0.0)
    assert f > 0.0
    assert (f / kh) ** (2.0 / 3.0) + f / ks == pytest.approx(delta, rel=1e-10, abs=0)
    # softer than either spring alone
    assert f < kh * delta**1.5 and f < ks * delta


def test_hertz_in_series_limits_and_damping():
    d = 3e-6
    assert nl.hertz_series_scalar(d, 0.0, 2e10, 1e30, 0.0) == pytest.approx(
        2e10 * d**1.5, rel=1e-9, abs=0)  # a rigid structure: Hertz alone
    assert nl.hertz_series_scalar(d, 0.0, 1e30, 1e6, 0.0) == pytest.approx(
        1e6 * d, rel=1e-9, abs=0)  # a rigid contact: the spring alone
    f0 = nl.hertz_series_scalar(d, 0.0, 2e10, 1e7, 0.0)
    assert nl.hertz_series_scalar(d, 0.01, 2e10, 1e7, 50.0) == pytest.approx(
        f0 + 0.5, rel=1e-12, abs=0)
    assert nl.hertz_series_scalar(d, -10.0, 2e10, 1e7, 50.0) == 0.0
    assert nl.hertz_series_scalar(0.0, 1.0, 2e10, 1e7, 50.0) == 0.0


# --------------------------------------------------------------------------- tangent plane
def test_stick_displacement_turned_into_the_tangent_plane_keeps_its_length():
    n = (0.0, 0.0, 1.0)
    assert fr.in_tangent_plane(3e-6, 4e-6, 0.0, *n) == pytest.approx((3e-6, 4e-6, 0.0), rel=1e-12)
    p = fr.in_tangent_plane(3e-6, 0.0, 4e-6, *n)  # |z| = 5e-6, its normal part removed
    assert p == pytest.approx((5e-6, 0.0, 0.0), rel=1e-12, abs=1e-22)
    s = 1 / math.sqrt(2)
    p = np.array(fr.in_tangent_plane(1e-6, 0.0, 0.0, s, 0.0, s))
    assert abs(p @ np.array([s, 0, s])) < 1e-20 and np.linalg.norm(p) == pytest.approx(1e-6)
    assert fr.in_tangent_plane(0.0, 0.0, 2e-6, *n) == (0.0, 0.0, 0.0)  # all normal: nothing


# --------------------------------------------------------------------------- bristle
N = (0.0, 0.0, 1.0)
DT = 1e-4


def _bristle(z=(0.0, 0.0, 0.0), stick=1.0, v=(0.0, 0.0, 0.0), fn=10.0, mu_s=0.5, mu_k=0.4,
             kt=1e6, ct=0.0):
    return fr.bristle_scalar(*z, stick, *v, *N, fn, mu_s, mu_k, kt, ct, DT)


def test_bristle_sticks_as_a_spring_with_its_damper():
    """Below the limit: f = -k_t (z + v dt) - c v, the spring stretched by the step, stuck,
    no slip."""
    out = _bristle(z=(2e-6, 0.0, 0.0), v=(1e-2, -1e-2, 0.0), ct=10.0)
    fx, fy, fz, zx, zy, zz, stick, sx, sy, sz = out
    assert (zx, zy, zz) == pytest.approx((3e-6, -1e-6, 0.0), rel=1e-12, abs=1e-22)
    assert (fx, fy, fz) == pytest.approx((-3.0 - 0.1, 1.0 + 0.1, 0.0), rel=1e-12, abs=1e-15)
    assert stick == 1.0 and (sx, sy, sz) == (0.0, 0.0, 0.0)


def test_bristle_damper_cannot_push_past_the_limit():
    """Spring 4 N (under mu_s N = 5) plus a damper of 3 N: the force is cut to 5 N along it."""
    fx, fy, fz, *_ = _bristle(z=(3e-6, 0.0, 0.0), v=(1e-2, 0.0, 0.0), ct=300.0)
    assert (fx, fy, fz) == pytest.approx((-5.0, 0.0, 0.0), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize(("stick", "slides"), [(1.0, False), (0.0, True)])
def test_break_away_at_mu_s_while_stuck_mu_k_once_sliding(stick, slides):
    """Trial spring force 4.5 N: under mu_s N = 5 (a stuck contact holds), over mu_k N = 4 (a
    sliding one keeps sliding)."""
    out = _bristle(z=(4.5e-6 - 1e-2 * DT, 0.0, 0.0), stick=stick, v=(1e-2, 0.0, 0.0))
    fx = out[0]
    if slides:
        assert fx == pytest.approx(-4.0, rel=1e-12, abs=0) and out[6] == 0.0
    else:
        assert fx == pytest.approx(-4.5, rel=1e-12, abs=0) and out[6] == 1.0


def test_bristle_slides_onto_the_cone_and_its_slip_is_the_true_sliding_rate():
    """Trial 8 N against mu_k N = 4: the spring slides back to |k_t z| = 4 N along the trial
    direction; the slip velocity is v - (z_new - z_old)/dt."""
    z0 = (2e-6, 1e-6, 0.0)
    v = (0.04, 0.01, 0.0)
    fx, fy, fz, zx, zy, zz, stick, sx, sy, sz = _bristle(z=z0, stick=0.0, v=v)
    t = np.array(z0) + DT * np.array(v)  # trial stretch (6e-6, 2e-6, 0)
    znew = t * 4.0 / (1e6 * np.linalg.norm(t))
    assert (zx, zy, zz) == pytest.approx(tuple(znew), rel=1e-12, abs=1e-22)
    assert (fx, fy, fz) == pytest.approx(tuple(-1e6 * znew), rel=1e-12, abs=1e-15)
    assert math.hypot(fx, fy) == pytest.approx(4.0, rel=1e-12, abs=0)
    slip = np.array(v) - (znew - np.array(z0)) / DT
    assert (sx, sy, sz) == pytest.approx(tuple(slip), rel=1e-12, abs=1e-18)
    assert stick == 0.0


def test_bristle_without_load():
    out = _bristle(z=(1e-6, 0.0, 0.0), v=(0.1, 0.2, 0.3), fn=0.0)
    assert out[:7] == (0.0,) * 7 and out[7:] == (0.1, 0.2, 0.3)


# --------------------------------------------------------------------------- coulomb
def test_regularized_coulomb_scalar():
    f = fr.coulomb_scalar(3e-3, 4e-3, 0.0, 10.0, 0.5, 5e-3)  # |v| = 5e-3 = v_eps
    mag = 5.0 * math.tanh(1.0)
    assert f == pytest.approx((-mag * 0.6, -mag * 0.8, 0.0), rel=1e-12, abs=0)
    assert fr.coulomb_scalar(0.0, 0.0, 0.0, 10.0, 0.5, 5e-3) == (0.0, 0.0, 0.0)
    assert fr.coulomb_scalar(1.0, 0.0, 0.0, -1.0, 0.5, 5e-3) == (0.0, 0.0, 0.0)
    assert fr.coulomb_scalar(1.0, 0.0, 0.0, 0.0, 0.5, 5e-3) == (0.0, 0.0, 0.0)


# --------------------------------------------------------------------------- helpers
def test_solve2_and_stick_theta():
    assert fr._solve2(2.0, 1.0, 1.0, 3.0, 3.0, 5.0) == pytest.approx((0.8, 1.4), rel=1e-12)
    assert fr._solve2(1.0, 2.0, 3.0, 4.0, 5.0, 6.0) == pytest.approx((-4.0, 4.5), rel=1e-12)
    assert fr._solve2(1.0, 2.0, 2.0, 4.0, 1.0, 1.0) == (0.0, 0.0)  # singular
    # om2 = k_t dt^2 (w11 + w22)
    assert fr.stick_theta(1e6, 1e-3, 0.5, 0.5) == 0.0  # om2 = 1: resolved
    assert fr.stick_theta(4e6, 1e-3, 0.5, 0.5) == pytest.approx(0.75, rel=1e-12)  # om2 = 4
    assert fr.stick_theta(1e6, 1e-3, 0.2, 0.3) == 0.0  # om2 = 0.5


# --------------------------------------------------------------------------- implicit solve
W = 0.5  # 1/kg: a 2 kg part
DTI = 1e-4


def _implicit(coulomb=False, rigid=False, z=(0.0, 0.0), v=(1e-3, 0.0), f_old=(0.0, 0.0),
              w=(W, 0.0, 0.0, W), fn=100.0, mu_s=0.5, mu_k=0.4, kt=1e7, ct=0.0, v_eps=1e-4,
              stuck=True):
    return fr.implicit_friction(coulomb, rigid, *z, *v, *f_old, *w, fn, mu_s, mu_k, kt, ct,
                                v_eps, stuck, DTI)


def _v_plus(v, f, f_old, w=(W, 0.0, 0.0, W)):
    w11, w12, w21, w22 = w
    d1, d2 = f[0] - f_old[0], f[1] - f_old[1]
    return (v[0] + DTI * (w11 * d1 + w12 * d2), v[1] + DTI * (w21 * d1 + w22 * d2))


def test_rigid_stick_stops_the_contact_at_its_anchor():
    """Stiction: a 2 kg part moving 1 mm/s is stopped in one step by m v / dt = 20 N (under
    mu_s N = 50); with a displacement z from its anchor it is also brought back: v+ = -z/dt."""
    f1, f2, slid = _implicit(rigid=True)
    assert (f1, f2) == pytest.approx((-20.0, 0.0), rel=1e-6, abs=1e-12) and slid == 0.0
    z = (1e-8, -2e-8)
    f1, f2, slid = _implicit(rigid=True, z=z, v=(0.0, 0.0), f_old=(3.0, 1.0))
    vp = _v_plus((0.0, 0.0), (f1, f2), (3.0, 1.0))
    assert vp == pytest.approx((-z[0] / DTI, -z[1] / DTI), rel=1e-6)


@pytest.mark.parametrize(("stuck", "fn", "expect"), [
    (True, 50.0, (-20.0, 0.0, 0.0)),    # mu_s N = 25 holds the 20 N
    (False, 50.0, (-20.0, 0.0, 0.0)),   # mu_k N = 20: exactly at the limit, holds
    (False, 40.0, (-16.0, 0.0, 1.0)),   # mu_k N = 16 < 20: slides at mu_k N along the trial
    (True, 30.0, (-12.0, 0.0, 1.0)),    # mu_s N = 15 < 20: breaks away, slides at mu_k N = 12
])
def test_rigid_stick_limit_and_slide(stuck, fn, expect):
    out = _implicit(rigid=True, fn=fn, stuck=stuck)
    assert out == pytest.approx(expect, rel=1e-6, abs=1e-9)


def test_resolved_bristle_is_the_spring_at_the_start_of_the_step():
    """k_t dt^2 (2 W) <= 1 (k_t 5e6: 0.05): theta = 0, f = -k_t z - c v+, v+ from the solve."""
    z = (1e-6, -2e-6)
    f1, f2, slid = _implicit(z=z, kt=5e6)
    assert (f1, f2) == pytest.approx((-5.0, 10.0), rel=1e-12, abs=1e-12) and slid == 0.0
    f1, f2, _ = _implicit(z=z, kt=5e6, ct=1000.0, f_old=(1.0, 0.0))
    vp = _v_plus((1e-3, 0.0), (f1, f2), (1.0, 0.0))
    assert (f1, f2) == pytest.approx((-5.0 - 1000.0 * vp[0], 10.0 - 1000.0 * vp[1]), rel=1e-9)


def test_unresolved_bristle_meets_its_semi_implicit_equation():
    """k_t = 4e8 (om2 = k_t dt^2 2W = 4: theta = 3/4): f = -k_t (z + theta dt v+) - c v+, with
    v+ = v + dt W (f - f_old); the cross-coupled mobility too."""
    w = (W, 0.1, 0.1, 0.3)
    z, v, fo = (2e-8, 1e-8), (1e-3, -5e-4), (2.0, -1.0)
    kt, ct = 4e8, 50.0
    f1, f2, slid = _implicit(z=z, v=v, f_old=fo, w=w, kt=kt, ct=ct)
    th = fr.stick_theta(kt, DTI, w[0], w[3])
    assert th == pytest.approx(1.0 - 1.0 / (kt * DTI**2 * 0.8), rel=1e-12)
    vp = _v_plus(v, (f1, f2), fo, w)
    assert f1 == pytest.approx(-kt * (z[0] + th * DTI * vp[0]) - ct * vp[0], rel=1e-9)
    assert f2 == pytest.approx(-kt * (z[1] + th * DTI * vp[1]) - ct * vp[1], rel=1e-9)
    assert slid == 0.0


def test_implicit_coulomb_meets_its_end_of_step_law():
    """f = -mu_k N tanh(|v+|/v_eps) v+/|v+| at the end of the step, for a contact that slides
    on (v+ large) and one the step nearly stops (v+ ~ v_eps).  To 1e-6 of mu_k N: the solve
    regularizes dt W by 1e-9 of its trace, and the force that would stop the contact (up to
    4000 N here) carries that relative error."""
    for v, fo in (((0.2, 0.1), (0.0, 0.0)), ((1e-3, 0.0), (-5.0, 2.0)), ((2e-4, -1e-4), (0, 0))):
        f1, f2, slid = _implicit(coulomb=True, v=v, f_old=fo, fn=100.0, mu_k=0.4)
        vp = np.array(_v_plus(v, (f1, f2), fo))
        s = np.linalg.norm(vp)
        want = -40.0 * math.tanh(s / 1e-4) * vp / s
        assert np.abs(np.array([f1, f2]) - want).max() < 1e-6 * 40.0
        assert slid == 0.0
    assert _implicit(coulomb=True, v=(0.0, 0.0)) == (0.0, 0.0, 0.0)
    assert _implicit(coulomb=True, fn=0.0) == (0.0, 0.0, 0.0)


def test_a_direction_without_mobility_carries_no_friction():
    """W = diag(0.5, 0): the second tangent cannot be moved by a force; at rest along it, it
    carries none (the 1e-9 dt W regularization keeps the solve finite) while the first is
    stopped as before.  Sliding along it, the step cannot stop it: kinetic friction opposes
    that sliding."""
    w = (W, 0.0, 0.0, 0.0)
    f1, f2, slid = _implicit(rigid=True, v=(1e-3, 0.0), w=w)
    assert f1 == pytest.approx(-20.0, rel=1e-6) and f2 == 0.0 and slid == 0.0
    f1, f2, slid = _implicit(rigid=True, v=(0.0, 1e-3), w=w)
    assert slid == 1.0 and f2 == pytest.approx(-40.0, rel=1e-9) and f1 == 0.0


# --------------------------------------------------------------------------- any orientation
# The cases above lie in the plane normal to z; a contact's normal points anywhere, so each
# component of each vector must be right: the same laws on a tilted normal, every component
# non-zero, against the same closed forms.
NT = np.array([1.0, 2.0, 2.0]) / 3.0  # a unit normal


def _tangent(a):
    a = np.asarray(a, float)
    return a - (a @ NT) * NT


def test_tangent_plane_on_a_tilted_normal():
    z = np.array([1e-6, -2e-6, 3e-6])
    p = np.array(fr.in_tangent_plane(*z, *NT))
    assert abs(p @ NT) < 1e-20
    assert np.linalg.norm(p) == pytest.approx(np.linalg.norm(z), rel=1e-12, abs=0)
    t = _tangent(z)
    assert p == pytest.approx(t * np.linalg.norm(z) / np.linalg.norm(t), rel=1e-12, abs=0)


def test_bristle_on_a_tilted_normal_stuck_clamped_and_sliding():
    z0 = _tangent([1e-6, -2e-6, 3e-6]) * 0.5
    v = _tangent([0.01, 0.02, -0.03])
    args = dict(fn=10.0, mu_s=0.5, mu_k=0.4, kt=1e6)

    def run(z, v, stick, ct=0.0, **kw):
        return fr.bristle_scalar(*z, stick, *v, *NT, kw.get("fn", 10.0), kw.get("mu_s", 0.5),
                                 kw.get("mu_k", 0.4), kw.get("kt", 1e6), ct, DT)

    out = run(z0, v, 1.0, ct=10.0)  # stuck: |k_t t| ~ 1.9 N < 5 N
    t = z0 + DT * v
    assert np.array(out[:3]) == pytest.approx(-1e6 * t - 10.0 * v, rel=1e-9, abs=0)
    assert np.array(out[3:6]) == pytest.approx(t, rel=1e-12, abs=0) and out[6] == 1.0
    out = run(z0, v, 1.0, ct=1e4)  # the damper pushes past mu_s N: cut to 5 N along it
    f = -1e6 * t - 1e4 * v
    assert np.array(out[:3]) == pytest.approx(f * 5.0 / np.linalg.norm(f), rel=1e-9, abs=0)
    zbig = z0 * 5.0  # trial ~ 9.5 N > mu_k N: slides
    out = run(zbig, v, 0.0)
    t = zbig + DT * v
    znew = t * 4.0 / (1e6 * np.linalg.norm(t))
    assert np.array(out[3:6]) == pytest.approx(znew, rel=1e-12, abs=0)
    assert np.array(out[:3]) == pytest.approx(-1e6 * znew, rel=1e-12, abs=0)
    assert np.array(out[7:]) == pytest.approx(v - (znew - zbig) / DT, rel=1e-9, abs=0)
    del args


def test_small_loads_still_rub():
    """Under 1 N the laws still act: a 0.5 N contact sticks and slides like any other (a
    finger that has lost most of its preload carries 0.5-5 N)."""
    out = fr.bristle_scalar(1e-7, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.4,
                            1e6, 0.0, DT)
    assert out[0] == pytest.approx(-0.1, rel=1e-12, abs=0) and out[6] == 1.0
    out = fr.bristle_scalar(3e-7, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.4,
                            1e6, 0.0, DT)  # spring 0.3 N over mu_s N = 0.25: slides
    assert out[0] == pytest.approx(-0.2, rel=1e-12, abs=0) and out[6] == 0.0  # at mu_k N
    out = fr.bristle_scalar(2e-7, 0.0, 0.0, 1.0, 2e-4, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5, 0.5, 0.4,
                            1e6, 200.0, DT)  # spring 0.22 N + damper 0.04 N > 0.25: cut
    assert out[0] == pytest.approx(-0.25, rel=1e-12, abs=0) and out[6] == 1.0
    f = fr.coulomb_scalar(0.0, 0.0, 1e-3, 0.5, 0.4, 1e-4)
    assert f[2] == pytest.approx(-0.2 * math.tanh(10.0), rel=1e-12, abs=0)
    assert nl.linear_scalar(5e-7, 0.0, 1e6, 0.0) == pytest.approx(0.5, rel=1e-12, abs=0)
    assert nl.hertz_scalar(1e-6, 0.0, 5e8, 0.0) == pytest.approx(0.5, rel=1e-12, abs=0)
    f1, f2, slid = _implicit(coulomb=True, v=(2e-4, 0.0), fn=1.0, mu_k=0.4)
    vp = _v_plus((2e-4, 0.0), (f1, f2), (0.0, 0.0))
    assert f1 == pytest.approx(-0.4 * math.tanh(vp[0] / 1e-4), rel=1e-6) and f1 < 0.0


def test_stick_theta_between_resolved_and_stiff():
    assert fr.stick_theta(1.5e6, 1e-3, 0.5, 0.5) == pytest.approx(1.0 / 3.0, rel=1e-12)


def _coulomb_cross(v, fo, w=(0.5, 0.1, 0.1, 0.3)):
    f = fr.implicit_friction(True, False, 0.0, 0.0, *v, *fo, *w, 100.0, 0.5, 0.4, 1e7, 0.0,
                             1e-4, True, DTI)
    return np.array(f[:2]), np.array(w).reshape(2, 2)


@pytest.mark.parametrize(("v", "fo"), [((2e-4, -1e-4), (1.0, -2.0)), ((3e-4, 2e-4), (0.0, 0.0))])
def test_implicit_coulomb_with_cross_coupled_mobility_solves_along_the_stopping_force(v, fo):
    """What the solve does with a coupled W: the force lies along f_s, the force that would
    stop the contact in the step (dt W (f_s - f_old) = -v), with |f| = lam the root of
    lam = mu_k N tanh(dt (d.W.d) (|f_s| - lam) / v_eps), d = f_s/|f_s|: the regularized law
    projected on that direction (to 1e-7 of mu_k N: the solve's 1e-9 regularization of dt W
    moves f_s by that much)."""
    f, wm = _coulomb_cross(v, fo)
    fs = np.asarray(fo) - np.linalg.solve(DTI * wm, np.asarray(v))
    g = np.linalg.norm(fs)
    d = fs / g
    lam = np.linalg.norm(f)
    assert f == pytest.approx(lam * d, rel=1e-6, abs=1e-9)
    c = DTI * (d @ wm @ d) / 1e-4
    assert lam == pytest.approx(40.0 * math.tanh(c * (g - lam)), rel=0, abs=1e-7 * 40.0)


@pytest.mark.xfail(strict=True, reason=(
    "finding: with a coupled or anisotropic mobility W the implicit regularized Coulomb takes "
    "the force along the stopping force f_s, which is not opposite to the end-of-step velocity "
    "v+ = dt W (f - f_s) unless f_s is an eigenvector of W: here 1.0-1.4 N of 40 N (2.6-3.5 %)"
    " off the law f = -mu_k N tanh(|v+|/v_eps) v+/|v+| (no product design uses 'coulomb': the "
    "MS9E and MS9E-U use 'bristle')"))
def test_implicit_coulomb_with_cross_coupled_mobility_meets_the_law_at_the_end_of_the_step():
    v, fo = (2e-4, -1e-4), (1.0, -2.0)
    f, wm = _coulomb_cross(v, fo)
    vp = np.asarray(v) + DTI * wm @ (f - np.asarray(fo))
    s = np.linalg.norm(vp)
    assert np.abs(f + 40.0 * math.tanh(s / 1e-4) * vp / s).max() < 1e-6 * 40.0


def test_rigid_stick_holds_between_mu_k_and_mu_s():
    """Stuck, trial 20 N between mu_k N = 18 and mu_s N = 22.5: holds (the static limit);
    the same contact already sliding slides on at 18 N."""
    assert _implicit(rigid=True, fn=45.0, stuck=True) == pytest.approx((-20.0, 0.0, 0.0),
                                                                       rel=1e-6, abs=1e-9)
    assert _implicit(rigid=True, fn=45.0, stuck=False) == pytest.approx((-18.0, 0.0, 1.0),
                                                                        rel=1e-6, abs=1e-9)


def test_the_immobile_direction_either_way():
    """Mobility only along t2: sliding along the immobile t1 is opposed, never pushed."""
    f1, f2, slid = _implicit(rigid=True, v=(1e-3, 0.0), w=(0.0, 0.0, 0.0, W))
    assert slid == 1.0 and f1 == pytest.approx(-40.0, rel=1e-9) and f2 == 0.0
