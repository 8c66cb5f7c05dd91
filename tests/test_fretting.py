"""Fretting energy of a stuck Hertz contact (combviz.laws.fretting) against a numerical model
the product does not use: a parallel-series Iwan (Masing) model of the Cattaneo-Mindlin
contact, driven through full cycles, its loop area integrated numerically.

The Iwan model: the contact circle is cut into rings r in (0, a).  While the stick disc has
radius c, the tangential stiffness is 8 G* c (Mindlin); so each ring dr of the disc carries a
Jenkins element (spring 8 G* dr in series with a slider) that releases when the stick radius
passes it, i.e. at the displacement Cattaneo's solution gives for c = r,
delta_r = 3 mu N/(16 a G*) (1 - r^2/a^2).  G* (two unequal materials) and a (Hertz) are built
here from their textbook formulas, not from the product.  The elements are hysteretic by
themselves (each slider keeps its state), so unloading and reloading follow from the model,
not from Masing's rule or from the energy formula under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from combviz.laws import fretting as fr

# two unequal materials (a nickel alloy against a cobalt-alloy coating), sphere on a flat
E1, NU1 = 2.0e11, 0.29
E2, NU2 = 1.6e11, 0.32
R_M = 0.01
N_N = 160.0
MU = 0.55


def _g_star():
    g1, g2 = E1 / (2 * (1 + NU1)), E2 / (2 * (1 + NU2))
    return 1.0 / ((2 - NU1) / g1 + (2 - NU2) / g2)


def _a():
    e_star = 1.0 / ((1 - NU1 ** 2) / E1 + (1 - NU2 ** 2) / E2)
    return (3 * N_N * R_M / (4 * e_star)) ** (1 / 3)


def _iwan_loop(delta_amp_m, rings=2000, steps=2000):
    """(energy per cycle J, peak tangential force N) of the ring model driven by a
    displacement 0 -> +d -> -d -> +d; the loop is the last two strokes, integrated by the
    trapezoidal rule in Q d(delta)."""
    a, g = _a(), _g_star()
    dr = a / rings
    r = (np.arange(rings) + 0.5) * dr
    k = 8 * g * dr
    lim = k * 3 * MU * N_N / (16 * a * g) * (1 - (r / a) ** 2)  # slider force limits
    slide = np.zeros(rings)  # slider positions
    up = np.linspace(0, delta_amp_m, steps + 1)
    down = np.linspace(delta_amp_m, -delta_amp_m, 2 * steps + 1)[1:]
    back = np.linspace(-delta_amp_m, delta_amp_m, 2 * steps + 1)[1:]
    path = np.concatenate([up, down, back])
    q = np.empty(len(path))
    for n, d in enumerate(path):
        f = k * (d - slide)
        over = np.abs(f) > lim
        slide[over] = d - np.sign(f[over]) * lim[over] / k
        f = k * (d - slide)
        q[n] = f.sum()
    loop = slice(steps, None)
    x, y = path[loop], q[loop]
    w = abs(float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x))))
    return w, float(q[steps])


@pytest.mark.parametrize("ratio", [0.1, 0.4, 0.8, 0.97])
def test_energy_matches_iwan_ring_model(ratio):
    """W of the closed form at the ring model's peak force is within 2 % of the ring model's
    loop area (the issue's tolerance).  The ring model's own error (2000 rings, 2000 steps per
    stroke) is far below it: halving both moves W by < 0.05 % (test below); measured, the
    closed form and the ring model agree to 3e-5."""
    a, g = _a(), _g_star()
    kt = 8 * g * a
    # amplitude by the first-loading compliance (any amplitude would do; this one aims at Q*)
    d = float(fr.mindlin_compliance_m(ratio * MU * N_N, N_N, MU, kt))
    w_num, q_peak = _iwan_loop(d)
    assert q_peak == pytest.approx(ratio * MU * N_N, rel=2e-3)
    w = fr.mindlin_deresiewicz_energy_j(q_peak, N_N, MU, kt)
    assert w == pytest.approx(w_num, rel=0.02)


def test_ring_model_converged():
    kt = 8 * _g_star() * _a()
    d = float(fr.mindlin_compliance_m(0.6 * MU * N_N, N_N, MU, kt))
    w1, _ = _iwan_loop(d, rings=1000, steps=1000)
    w2, _ = _iwan_loop(d, rings=2000, steps=2000)
    assert abs(w1 - w2) / w2 < 5e-4


def test_small_amplitude_cubic_limit():
    """W -> Q*^3 / (36 mu N a G*) as Q*/(mu N) -> 0 (Johnson eq. 7.61): at x = 1e-3 the next
    term of the series is O(x) relative, so 1 % holds; the ratio W(2Q)/W(Q) -> 8."""
    ag = _a() * _g_star()
    kt = 8 * ag
    q = 1e-3 * MU * N_N
    w = fr.mindlin_deresiewicz_energy_j(q, N_N, MU, kt)
    assert w == pytest.approx(q ** 3 / (36 * MU * N_N * ag), rel=1e-2)
    w2 = fr.mindlin_deresiewicz_energy_j(2 * q, N_N, MU, kt)
    assert w2 / w == pytest.approx(8.0, rel=1e-2)


def test_energy_at_gross_slip_onset_and_beyond():
    """W = (3/20) mu^2 N^2 / (a G*) as Q* -> mu N (the bracket is 1/6 there); Q* >= mu N is
    gross slip: NaN (its dissipation is mu N V_slip, reported as friction power)."""
    ag = _a() * _g_star()
    kt = 8 * ag
    w = fr.mindlin_deresiewicz_energy_j((1 - 1e-12) * MU * N_N, N_N, MU, kt)
    assert w == pytest.approx(3 / 20 * MU ** 2 * N_N ** 2 / ag, rel=1e-6)
    assert math.isnan(fr.mindlin_deresiewicz_energy_j(MU * N_N, N_N, MU, kt))
    assert fr.mindlin_deresiewicz_energy_j(0.0, N_N, MU, kt) == 0.0
    out = fr.mindlin_deresiewicz_energy_j(np.array([0.0, 10.0, 200.0]), N_N, MU, kt)
    assert out.shape == (3,) and out[1] > 0 and math.isnan(out[2])


def test_cycle_amplitude_ignores_mean_and_direction():
    """Q* of a sampled cycle: half the range along the direction of variation, whatever the
    static offset and the direction in space."""
    t = np.linspace(0, 1, 200, endpoint=False)
    u = np.array([0.6, -0.8, 0.0])
    f = np.array([5.0, 3.0, -2.0]) + 7.5 * np.sin(2 * np.pi * t)[:, None] * u
    assert fr.cycle_amplitude_n(f) == pytest.approx(7.5, rel=1e-3)
