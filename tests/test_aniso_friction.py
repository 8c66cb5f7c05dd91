"""The anisotropic stick spring (issue 21 item 2): k_axis along a body-fixed axis projected into
the tangent plane, k_perp across it, each in series with the contact's own stick stiffness,
on the explicit law, the implicit solve and its fast path.

Truths: the elastic-perfectly-plastic (Jenkins) element's closed-form loop for each direction's
stiffness (hand-computed series value), the isotropic law where k_axis = k_perp, and a K built
here with numpy as R diag(k_a, k_p) R^T."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from combviz.engine.sim import simulate
from combviz.errors import InputError
from combviz.laws import friction as fr
from combviz.design.load import load_design, load_design_dict

F_HZ, DT = 175.0, 5e-5
K_AXIS, K_PERP = 1.5e7, 0.5e7  # unequal, so a swap shows (3x)
K_FIXED = 1e9  # the contact's own (fixed) stick stiffness, in series: k = 1/(1/K_FIXED + 1/k_s)
N_LOAD, MU_K = 50.0, 0.3
M_DRIVER = 1e6


def _series(k):
    return 1.0 / (1.0 / K_FIXED + 1.0 / k)


def _loop(axis, ratio, k_ref, damping):
    """den_hartog's pad driven along x with a prescribed displacement X (1 - cos w t) (the driver
    of tests/test_regime.py::_jenkins_loop), X = ratio F / k_ref; the stick spring anisotropic
    with series_axis = axis."""
    _, raw, path = load_design("den_hartog")
    raw = copy.deepcopy(raw)
    w = 2 * math.pi * F_HZ
    x_amp = ratio * MU_K * N_LOAD / k_ref
    raw["bodies"]["block"]["mass_kg"] = M_DRIVER
    raw["bodies"]["block"]["inertia_kg_m2"] = {k: M_DRIVER * 1e-3 for k in ("xx", "yy", "zz")}
    raw["joints"]["rail"]["stiffness"] = "0 N/m"
    raw["contacts"]["pad"]["preload_n"] = N_LOAD
    raw["contacts"]["pad"]["friction"] = {
        "law": "bristle", "mu_static": MU_K, "mu_kinetic": MU_K, "stiffness_n_per_m": K_FIXED,
        "series_stiffness_n_per_m": [K_AXIS, K_PERP], "series_axis": list(axis),
        "damping_n_s_per_m": damping}
    raw["loads"]["drive"]["harmonics"] = [{
        "amplitude": M_DRIVER * w * w * x_amp, "frequency_hz": F_HZ,
        "phase_rad": -math.pi / 2 - math.atan(w * DT / 2)}]
    raw["run"] = {"duration_s": 10 / F_HZ, "dt_s": DT, "steady_window_s": 8 / F_HZ,
                  "sample_rate_hz": 1 / DT}
    res = simulate(load_design_dict(raw, file=path))
    win = res.window_mask()
    x = res.body("block")[win, 0]
    f = res.friction_force_n[win, 0, 0]
    return x, f, res.slip_speed_m_s[win, 0] > 0


PATHS = {"fast path": 0.0, "implicit solve": 1e-9}
# the drive is along x, the normal z: axis x puts k_axis on the drive, axis y (e_p = n x y = -x)
# k_perp; an axis tilted out of the tangent plane is projected into it first
DIRS = {"along k_axis": ((1.0, 0.0, 0.0), K_AXIS), "along k_perp": ((0.0, 1.0, 0.0), K_PERP),
        "axis tilted out of the plane": ((1.0, 0.0, 0.7), K_AXIS)}


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("direction", DIRS)
def test_anisotropic_jenkins_loop_has_each_directions_closed_form(direction, path):
    """Driven along one principal direction, the element is a Jenkins element of that
    direction's stiffness k = 1/(1/k_contact + 1/k_s): stuck fraction arccos(1 - 2F/(k X))/pi
    (to one step per switch, 2 f dt), loop area 4 F (X - F/k) (0.5 %: the trapezoid over the
    stick-slip corners, tests/test_regime.py), sliding at exactly F, and below break-away the
    spring -k x (1e-9).  Swapping k_axis and k_perp (3x apart) moves the stuck fraction from
    0.27 to 0.55 and the area by 30 %: both fail."""
    axis, ks = DIRS[direction]
    k = _series(ks)
    fk = MU_K * N_LOAD
    x, f, slipping = _loop(axis, 4.0, k, PATHS[path])
    x_amp = 0.5 * (x.max() - x.min())
    assert slipping.any() and np.abs(np.abs(f[slipping]) - fk).max() < 1e-9 * fk
    area = -np.trapezoid(f, x) / 8
    assert area == pytest.approx(4 * fk * (x_amp - fk / k), rel=5e-3)
    stuck_cf = math.acos(1 - 2 * fk / (k * x_amp)) / math.pi
    assert (~slipping).mean() == pytest.approx(stuck_cf, abs=2 * F_HZ * DT)
    # below break-away: a spring of exactly that stiffness
    x, f, slipping = _loop(axis, 0.4, k, PATHS[path])
    assert not slipping.any()
    assert np.abs(f + k * x).max() < 1e-9 * fk


# --------------------------------------------------------------------------- the laws alone

N = (0.0, 0.0, 1.0)


def _k_numpy(ka, kp, axis, n):
    """K = R diag(k_a, k_p) R^T in the world, built here: e_a the axis projected into the plane
    normal to n, e_p = n x e_a."""
    n = np.asarray(n, float)
    a = np.asarray(axis, float)
    ea = a - (a @ n) * n
    ea /= np.linalg.norm(ea)
    ep = np.cross(n, ea)
    return ka * np.outer(ea, ea) + kp * np.outer(ep, ep)


def test_explicit_aniso_stuck_force_is_minus_k_t_for_an_oblique_axis():
    """Stuck: f = -K (z + v dt) with K built with numpy (axis 30 deg in the plane, tilted out of
    it): to 1e-12.  A swap of k_a and k_p gives a force 0.5 (k_a - k_p) |t| off: fails."""
    ka, kp = 3e7, 1e7
    axis = (math.cos(0.5236), math.sin(0.5236), 0.4)
    z, v = np.array([2e-7, -1e-7, 0.0]), np.array([1e-3, 3e-3, 0.0])
    out = fr.bristle_aniso_scalar(*z, 1.0, *v, *N, 100.0, 0.5, 0.4, ka, kp, *axis, 0.0, DT)
    t = z + v * DT
    f = -_k_numpy(ka, kp, axis, N) @ t
    assert np.abs(np.array(out[:3]) - f).max() < 1e-12 * np.abs(f).max()
    assert out[6] == 1.0 and out[7:10] == (0.0, 0.0, 0.0)


def test_explicit_aniso_slides_by_radial_return_in_force_space():
    """Beyond mu N: |f| = mu_k N along the trial force -K t, the spring scaled back along t
    (z = t mu_k N / |K t|), slip = v - dz/dt."""
    ka, kp = 3e7, 1e7
    axis = (1.0, 1.0, 0.0)
    z, v = np.array([3e-6, 0.0, 0.0]), np.array([0.0, 2e-2, 0.0])
    fn, muk = 20.0, 0.4
    out = fr.bristle_aniso_scalar(*z, 1.0, *v, *N, fn, 0.5, muk, ka, kp, *axis, 0.0, DT)
    t = z + v * DT
    trial = -_k_numpy(ka, kp, axis, N) @ t
    f = trial * muk * fn / np.linalg.norm(trial)
    zn = t * muk * fn / np.linalg.norm(trial)
    assert np.abs(np.array(out[:3]) - f).max() < 1e-12 * muk * fn
    assert np.abs(np.array(out[3:6]) - zn).max() < 1e-12 * np.abs(zn).max()
    assert out[6] == 0.0
    assert np.abs(np.array(out[7:10]) - (v - (zn - z) / DT)).max() < 1e-9


@pytest.mark.parametrize("stick", [1.0, 0.0])
def test_explicit_aniso_with_equal_stiffnesses_is_the_isotropic_law(stick):
    rng = np.random.default_rng(3)
    for _ in range(50):
        z = rng.normal(0, 1e-6, 3)
        z[2] = 0.0
        v = rng.normal(0, 1e-2, 3)
        v[2] = 0.0
        kt = 10 ** rng.uniform(5, 8)
        a = fr.bristle_scalar(*z, stick, *v, *N, 30.0, 0.5, 0.4, kt, 2.0, DT)
        b = fr.bristle_aniso_scalar(*z, stick, *v, *N, 30.0, 0.5, 0.4, kt, kt,
                                    *rng.normal(0, 1, 3), 2.0, DT)
        assert np.allclose(a, b, rtol=1e-9, atol=1e-15)


def test_implicit_aniso_with_equal_stiffnesses_is_the_isotropic_solve():
    """implicit_bristle_aniso with K = k_t I reproduces implicit_friction's bristle branch
    (resolved and unresolved stick modes, stuck and sliding) to 1e-9."""
    rng = np.random.default_rng(5)
    for _ in range(200):
        z = rng.normal(0, 1e-6, 2)
        v = rng.normal(0, 1e-2, 2)
        fo = rng.normal(0, 5, 2)
        m = rng.normal(0, 1, (2, 2))
        w = (m @ m.T + 0.1 * np.eye(2)) * 10 ** rng.uniform(-3, 1)
        kt = 10 ** rng.uniform(5, 9)
        ct = rng.choice([0.0, 3.0])
        stuck = bool(rng.integers(2))
        a = fr.implicit_friction(False, False, *z, *v, *fo, *w.ravel(), 30.0, 0.5, 0.4, kt, ct,
                                 1e-3, stuck, DT)
        b = fr.implicit_bristle_aniso(*z, *v, *fo, *w.ravel(), 30.0, 0.5, 0.4, kt, 0.0, kt, ct,
                                      stuck, DT)
        assert np.allclose(a, b, rtol=1e-9, atol=1e-12)


def test_implicit_aniso_stuck_force_solves_its_equation():
    """The solve's stuck force satisfies f = -K (z + theta dt v+) - c v+ with v+ = v + dt W
    (f - f_old), K and theta built here (theta = 1 - 1/(dt^2 tr(K W)) above 1): residual
    1e-9 of |f|, for an oblique K in the basis."""
    ka, kp, ang = 4e8, 5e7, 0.4
    c, s = math.cos(ang), math.sin(ang)
    r = np.array([[c, -s], [s, c]])
    kk = r @ np.diag([ka, kp]) @ r.T
    k11, k12, k22 = fr.aniso_matrix(ka, kp, c, s)
    assert np.allclose([k11, k12, k22], [kk[0, 0], kk[0, 1], kk[1, 1]], rtol=1e-12)
    w = np.array([[2.0, 0.3], [0.3, 1.0]])
    z, v, fo, ct = np.array([1e-8, -2e-8]), np.array([1e-4, 2e-4]), np.array([0.5, -0.2]), 1.0
    f1, f2, slid = fr.implicit_bristle_aniso(*z, *v, *fo, *w.ravel(), 1e3, 0.5, 0.4, k11, k12,
                                             k22, ct, True, DT)
    assert slid == 0.0
    f = np.array([f1, f2])
    om2 = DT * DT * np.trace(kk @ w)
    th = 0.0 if om2 <= 1 else 1 - 1 / om2
    vp = v + DT * w @ (f - fo)
    res = f + kk @ (z + th * DT * vp) + ct * vp
    assert np.abs(res).max() < 1e-9 * np.abs(f).max()
    # a swap of k_a and k_p: the same equation fails
    k_sw = r @ np.diag([kp, ka]) @ r.T
    assert np.abs(f + k_sw @ (z + th * DT * vp) + ct * vp).max() > 1e-3 * np.abs(f).max()


def test_series_pair_needs_its_axis_and_a_bristle_law():
    _, raw, path = load_design("den_hartog")
    raw = copy.deepcopy(raw)
    raw["contacts"]["pad"]["friction"]["series_stiffness_n_per_m"] = [1e7, 2e7]
    with pytest.raises(InputError, match="series_axis"):
        load_design_dict(raw, file=path)
    raw["contacts"]["pad"]["friction"]["series_axis"] = [0.0, 0.0, 0.0]
    with pytest.raises(InputError, match="zero"):
        load_design_dict(raw, file=path)
    raw["contacts"]["pad"]["friction"]["series_axis"] = [1.0, 0.0, 0.0]
    raw["contacts"]["pad"]["friction"]["law"] = "coulomb"
    raw["run"].update(duration_s=1e-3, steady_window_s=5e-4)
    with pytest.raises(InputError, match="bristle"):
        simulate(load_design_dict(raw, file=path))
