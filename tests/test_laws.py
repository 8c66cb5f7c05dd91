"""The pure laws, checked against their equations."""

import numpy as np
import pytest

from combviz.laws import friction, normal, wear


def test_linear_and_hertz_never_tensile():
    p = {"stiffness_n_per_m": np.full(3, 1e6), "damping_n_s_per_m": np.full(3, 100.0),
         "hertz_n_per_m1_5": np.full(3, 1e10)}
    d = np.array([-1e-6, 1e-6, 1e-6])
    rate = np.array([0.0, 0.0, -1.0])  # fast separation: damping would pull
    np.testing.assert_allclose(normal.linear(d, rate, p), [0.0, 1.0, 0.0])
    np.testing.assert_allclose(normal.hertz(d, np.zeros(3), p), [0.0, 1e10 * 1e-9, 1e10 * 1e-9])


def test_hertz_helpers_closed_form():
    e_star = normal.effective_modulus(200e9, 0.3, 200e9, 0.3)
    assert e_star == pytest.approx(200e9 / (2 * (1 - 0.09)))
    kh = normal.hertz_constant(e_star, 0.01)
    f = 100.0
    delta = normal.preload_interference("hertz", f, kh)
    # Johnson eq. 4.23: delta = (9 F^2 / (16 E*^2 R))^(1/3)
    assert delta == pytest.approx((9 * f**2 / (16 * e_star**2 * 0.01)) ** (1 / 3), rel=1e-12)
    # Greenwood: sphere r1 in a groove r2 -> (A B)^-1/2
    r = normal.equivalent_radius("sphere_in_bore", 0.005, 0.188)
    assert r == pytest.approx(((1 / 0.005 - 1 / 0.188) * (1 / 0.005)) ** -0.5)
    assert normal.equivalent_radius("sphere_sphere", 0.01, 0.01) == pytest.approx(0.005)


def _p(n, mu_s=0.3, mu_k=0.2, k=1e7):
    return {"mu_static": np.full(n, mu_s), "mu_kinetic": np.full(n, mu_k),
            "stiffness_n_per_m": np.full(n, k), "damping_n_s_per_m": np.zeros(n),
            "v_eps_m_s": np.full(n, 1e-3)}


def test_bristle_sticks_below_limit_and_slides_above():
    n = 1
    nrm = np.array([[0.0, 0.0, 1.0]])
    state = np.zeros((1, 4))
    state[0, 3] = 1.0
    fn = np.array([100.0])  # mu_s N = 30 N -> stick limit 3 um at k = 1e7
    v = np.array([[1e-3, 0.0, 0.0]])
    dt = 1e-4
    # 20 steps of 0.1 um: 2 um < 3 um, stuck, force = -k z, slip = 0
    for _ in range(20):
        f, s, state = friction.bristle(fn, v, nrm, state, dt, _p(n))
    assert state[0, 3] == 1.0
    np.testing.assert_allclose(f[0], [-1e7 * 2e-6, 0, 0], rtol=1e-9)
    np.testing.assert_allclose(s[0], 0.0)
    # keep going past 3 um: breaks away, then slides at mu_k N with slip = v
    for _ in range(20):
        f, s, state = friction.bristle(fn, v, nrm, state, dt, _p(n))
    assert state[0, 3] == 0.0
    assert np.linalg.norm(f[0]) == pytest.approx(0.2 * 100.0)
    np.testing.assert_allclose(s[0], v[0], rtol=1e-9)
    # reverse: sticks again (elastic unloading), slip zero
    f, s, state = friction.bristle(fn, -v, nrm, state, dt, _p(n))
    assert state[0, 3] == 1.0 and np.allclose(s[0], 0.0)


def test_bristle_unloaded_contact_has_no_force():
    f, s, st = friction.bristle(np.array([0.0]), np.array([[1e-3, 0, 0]]),
                                np.array([[0, 0, 1.0]]), np.ones((1, 4)), 1e-4, _p(1))
    assert np.all(f == 0) and np.all(st == 0) and s[0, 0] == 1e-3


def test_coulomb_saturates():
    v = np.array([[1.0, 0, 0], [1e-6, 0, 0], [0.0, 0, 0]])
    f, s, _ = friction.coulomb(np.full(3, 10.0), v, np.tile([0, 0, 1.0], (3, 1)),
                               np.zeros((3, 4)), 1e-4, _p(3))
    assert f[0, 0] == pytest.approx(-0.2 * 10.0)
    assert f[1, 0] == pytest.approx(-0.2 * 10.0 * np.tanh(1e-3))
    assert f[2, 0] == 0.0


def test_archard_study_form():
    # K L V / (3 H): 5e-4 * 162.6 N * 2.3e-3 m/s / (3 * 0.78e9 Pa)
    # V is the slip speed by default (third argument); the rubbing speed only as an opt-in
    rate = wear.archard(162.6, 0.0, 2.3e-3, {"k": 5e-4, "hardness_pa": 0.78e9})
    assert rate == pytest.approx(5e-4 * 162.6 * 2.3e-3 / (3 * 0.78e9))
    assert wear.archard(162.6, 1e-3, 2.3e-3, {"k": 5e-4, "hardness_pa": 0.78e9,
                                               "velocity": "rubbing"}) == pytest.approx(rate / 2.3)


def test_the_kernel_cache_is_keyed_by_every_compiled_source(tmp_path, monkeypatch):
    """numba's cache checks only the timestamp of a function's own file; the kernel inlines the
    laws of other files, so combviz keys its cache directory by all of them: a changed law is a
    new key (a planted bug in an inlined law once ran from a stale cache)."""
    from combviz.laws import _jit

    law = tmp_path / "law.py"
    kernel = tmp_path / "kernel.py"
    law.write_text("def f(x):\n    return 2 * x\n")
    kernel.write_text("from law import f\n")
    monkeypatch.setattr(_jit, "_SOURCES", (law, kernel))
    before = _jit.sources_key()
    law.write_text("def f(x):\n    return 3 * x\n")  # the inlined law changes, the kernel does not
    assert _jit.sources_key() != before
    monkeypatch.undo()
    names = {p.name for p in _jit._SOURCES}
    assert {"kernel.py", "normal.py", "friction.py", "_jit.py"} <= names  # the real sources
