"""Fretting: the energy dissipated by partial slip inside a stuck Hertz contact.

A Hertz circle of radius a under a constant normal load N and a tangential load oscillating
between -Q* and +Q* (Q* < mu N) does not slide as a whole: it sticks in a central disc and
micro-slips in an annulus c < r < a, with (c/a)^3 = 1 - Q/(mu N) on the first loading
(Cattaneo 1938, Mindlin 1949).  On the unloading and reloading branches the annulus slips
back (Mindlin & Deresiewicz 1953; Masing's rule: each branch is the first-loading curve
scaled by 2 from the reversal point).  The tangential compliance on the first loading is

    delta(Q) = 3 mu N / (16 a G*) [1 - (1 - Q/(mu N))^(2/3)]        (Johnson eq. 7.42)

with 1/G* = (2 - nu1)/G1 + (2 - nu2)/G2 (``laws.normal.effective_shear_modulus``), so that the
initial stiffness is k_t = 8 G* a (Johnson eq. 7.40; the engine's Mindlin stick stiffness
``CP_KTM N^(1/3)``).  The area of the hysteresis loop, the energy dissipated per cycle, is

    W = 9 mu^2 N^2 / (10 a G*) { 1 - (1 - x)^(5/3) - (5 x / 6) [1 + (1 - x)^(2/3)] },
    x = Q*/(mu N),

obtained by integrating the Masing loop of delta(Q): W = 4 Q* delta(Q*) - 8 int_0^Q* delta dQ.
(Johnson, *Contact Mechanics*, 1985, §7.4, eq. 7.59-7.60; note the "+" inside the last
bracket: with "-" W would not vanish like Q*^3 at small amplitude.)  Limits:
W -> Q*^3 / (36 mu N a G*) as x -> 0 (Johnson eq. 7.61), and W = (3/20) mu^2 N^2 / (a G*) at
Q* = mu N, where the contact begins to slide as a whole.  With a G* = k_t / 8:
W = (36/5) mu^2 N^2 / k_t {...}.

It is separate from Archard's L·V_slip: a contact that stays stuck has V_slip = 0 and no
Archard wear, but dissipates W per cycle in its slip annulus; a contact that slides grossly
dissipates mu N V_slip (the engine's friction power) instead.  Pure functions, SI units.
"""

from __future__ import annotations

import numpy as np


def _bracket(x):
    """{1 - (1-x)^(5/3) - (5x/6)[1 + (1-x)^(2/3)]} for x in [0, 1] (-)."""
    y = 1.0 - x
    return 1.0 - y ** (5.0 / 3.0) - (5.0 * x / 6.0) * (1.0 + y ** (2.0 / 3.0))


def mindlin_deresiewicz_energy_j(q_amplitude_n, normal_n, mu, stick_stiffness_n_m):
    """Energy dissipated per cycle (J) by a Hertz contact under a tangential load oscillating
    with amplitude Q* at constant normal load N (Mindlin-Deresiewicz; Johnson §7.4 eq. 7.60):

        W = 9 mu^2 N^2 / (10 a G*) {1 - (1-x)^(5/3) - (5x/6)[1 + (1-x)^(2/3)]},  x = Q*/(mu N),

    with a G* = k_t / 8 from Mindlin's initial tangential stiffness k_t = 8 G* a (N/m).

    q_amplitude_n Q* (N, >= 0), normal_n N (N), mu (-) the friction coefficient of the slip
    annulus, stick_stiffness_n_m k_t = 8 G* a(N) (N/m, the contact's own, not in series with
    any structure): arrays broadcast together.  Where Q* >= mu N the contact slides as a whole
    in that cycle: NaN (its dissipation is mu N V_slip, not this).  Where N <= 0, mu <= 0 or
    k_t <= 0 there is no Hertz contact: NaN.  Q* = 0 gives 0.
    """
    q = np.abs(np.asarray(q_amplitude_n, float))
    n = np.asarray(normal_n, float)
    mu = np.asarray(mu, float)
    kt = np.asarray(stick_stiffness_n_m, float)
    q, n, mu, kt = np.broadcast_arrays(q, n, mu, kt)
    lim = mu * n
    ok = (n > 0) & (mu > 0) & (kt > 0) & (q < lim)
    out = np.full(q.shape, np.nan)
    x = np.where(ok, q / np.where(ok, lim, 1.0), 0.0)
    ag = kt / 8.0  # a G*
    w = 9.0 * lim ** 2 / (10.0 * np.where(ok, ag, 1.0)) * _bracket(x)
    out[ok] = np.maximum(w[ok], 0.0)  # the bracket is >= 0; rounding at x ~ 1e-6 is not
    return out if out.ndim else float(out)


def mindlin_compliance_m(q_n, normal_n, mu, stick_stiffness_n_m):
    """Mindlin's first-loading tangential displacement (m) of a Hertz contact (Johnson
    eq. 7.42): delta = 3 mu N / (16 a G*) [1 - (1 - Q/(mu N))^(2/3)], a G* = k_t / 8, for
    0 <= Q <= mu N (N, N, -, N/m)."""
    q = np.asarray(q_n, float)
    lim = np.asarray(mu, float) * np.asarray(normal_n, float)
    ag = np.asarray(stick_stiffness_n_m, float) / 8.0
    return 3.0 * lim / (16.0 * ag) * (1.0 - (1.0 - q / lim) ** (2.0 / 3.0))


def cycle_amplitude_n(force_n) -> float:
    """Tangential-load amplitude Q* (N) of one cycle of a sampled force (n, 3) (or (n,)): half
    the range of its projection on the direction of largest variation (the principal axis of
    the samples about their mean).  A mean (static) tangential force does not add to Q*: under
    Masing's rule the steady loop depends on the range only, while |mean| + Q* < mu N."""
    f = np.asarray(force_n, float)
    if f.ndim == 1:
        f = f[:, None]
    if len(f) < 2:
        return 0.0
    d = f - f.mean(axis=0)
    _, _, vt = np.linalg.svd(d, full_matrices=False)
    p = d @ vt[0]
    return 0.5 * float(p.max() - p.min())
