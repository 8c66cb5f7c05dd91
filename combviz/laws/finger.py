"""Compliance of a bowed leaf-spring finger (a hula-seal clip finger) at its crown.

The finger is a strip of width w and thickness t bent into a circular arc of radius R and
half-angle alpha (chord L = 2 R sin alpha, rise s = R (1 - cos alpha)), the crown (psi = 0)
touching the bore.  One end (psi = +alpha) is clamped (welded to the liner's slotted ring);
the other (psi = -alpha) is, by ``support``:

- ``"clamped_free"``: free (the finger a curved cantilever; the half beyond the crown unloaded);
- ``"clamped_sliding"``: resting on the liner: held radially, free to slide axially, to turn and
  to move circumferentially (one redundant reaction, the radial one);
- ``"clamped_clamped"``: clamped as well (six redundants).

Method: the force method (Castigliano / unit-load, Roark's Formulas for Stress and Strain,
7th ed., ch. 9 "Curved beams"; Timoshenko & Gere) on the arc with all six section resultants:
the crown's flexibility
    C_ij = int_{-alpha}^{alpha} [ N_i N_j / EA + V_i V_j / (kappa G A) + W_i W_j / (kappa G A)
           + T_i T_j / (G J) + M_i M_j / (E I_w) + Q_i Q_j / (E I_s) ] R dpsi
from the section resultants of unit loads on the cantilever clamped at psi = +alpha (N axial,
V in-plane shear, W out-of-plane shear, T torsion, M in-plane bending about the strip's weak axis
I_w = w t^3 / 12, Q out-of-plane bending about its strong axis I_s = t w^3 / 12), the redundant
end reactions eliminated by compatibility (C = F_cc - F_ce F_ee^-1 F_ec).  The integrands are
trigonometric polynomials, integrated by 48-point Gauss-Legendre (exact to round-off).
J = w t^3 / 3 (1 - 0.63 t / w) (Roark table 10.1, thin rectangle); kappa = 5/6.

Directions at the crown: x axial (along the chord, the finger's length), y circumferential
(across the strip: out of the arc's plane), z radial (normal to the liner).  The compliances
returned are the diagonal terms C_xx, C_yy, C_zz: each direction's compliance with the other
two forces zero.  The in-plane coupling C_xz (zero for the symmetric clamped-clamped arch, not
for the others) is left out: the contact's normal spring and tangential stick spring are
separate laws (``coupling`` reports C_xz / sqrt(C_xx C_zz)).  Small deflections (linear).
"""

from __future__ import annotations

import math

import numpy as np

SUPPORTS = ("clamped_free", "clamped_sliding", "clamped_clamped")
KAPPA = 5.0 / 6.0
_GX, _GW = np.polynomial.legendre.leggauss(48)


def strip_torsion_constant(width_m: float, thickness_m: float) -> float:
    """J (m^4) of a thin rectangle w x t (t <= w): w t^3 / 3 (1 - 0.63 t / w) (Roark 10.1)."""
    a, b = max(width_m, thickness_m), min(width_m, thickness_m)
    return a * b**3 / 3.0 * (1.0 - 0.63 * b / a)


def _resultants(psi, psi_load, r):
    """(n_loads=12, 6) section resultants (N, V, W, T, M, Q) at section psi of the cantilever
    clamped at +alpha under unit loads at psi_load[k] (k = 0: the crown, 1: the other end):
    force x, y, z then moment x, y, z at each, acting only if the load lies on the free side
    (psi_load < psi)."""
    out = np.zeros((6 * len(psi_load), 6))
    # section point and its local frame: tangent (towards the free end, decreasing psi),
    # in-plane normal (outward), out-of-plane y
    p = np.array([r * math.sin(psi), 0.0, r * math.cos(psi)])
    t = np.array([-math.cos(psi), 0.0, math.sin(psi)])
    n = np.array([math.sin(psi), 0.0, math.cos(psi)])
    y = np.array([0.0, 1.0, 0.0])
    for k, pl in enumerate(psi_load):
        if pl >= psi:
            continue
        q = np.array([r * math.sin(pl), 0.0, r * math.cos(pl)])
        d = q - p
        for j in range(3):
            f = np.zeros(3)
            f[j] = 1.0
            m = np.cross(d, f)
            out[6 * k + j] = (f @ t, f @ n, f @ y, m @ t, m @ y, m @ n)
            mm = np.zeros(3)
            mm[j] = 1.0
            out[6 * k + 3 + j] = (0.0, 0.0, 0.0, mm @ t, mm @ y, mm @ n)
    return out


def crown_flexibility(length_m: float, rise_m: float, width_m: float, thickness_m: float,
                      youngs_modulus_pa: float, poisson_ratio: float,
                      support: str = "clamped_sliding") -> np.ndarray:
    """The crown's 3x3 flexibility (m/N) in (axial x, circumferential y, radial z) of a finger
    arched over chord ``length_m`` with crown height ``rise_m`` (module docstring)."""
    if support not in SUPPORTS:
        raise ValueError(f"support {support!r}: expected one of {SUPPORTS}")
    L, s, w, t = length_m, rise_m, width_m, thickness_m
    if min(L, s, w, t, youngs_modulus_pa) <= 0 or s >= L / 2:
        raise ValueError(f"finger geometry L={L}, s={s}, w={w}, t={t}, E={youngs_modulus_pa}: "
                         "expected positive values with the rise below half the chord")
    r = L**2 / (8 * s) + s / 2
    alpha = math.asin(L / (2 * r))
    e = youngs_modulus_pa
    g = e / (2 * (1 + poisson_ratio))
    a = w * t
    rig = np.array([e * a, KAPPA * g * a, KAPPA * g * a, g * strip_torsion_constant(w, t),
                    e * w * t**3 / 12, e * t * w**3 / 12])
    loads = (0.0, -alpha)  # the crown, the far end
    flex = np.zeros((12, 12))
    for xg, wg in zip(_GX, _GW):
        psi = alpha * xg
        s6 = _resultants(psi, loads, r)
        flex += (alpha * wg * r) * (s6 / rig) @ s6.T
    c_idx = [0, 1, 2]
    if support == "clamped_free":
        return flex[np.ix_(c_idx, c_idx)]
    e_idx = [8] if support == "clamped_sliding" else list(range(6, 12))
    fcc = flex[np.ix_(c_idx, c_idx)]
    fce = flex[np.ix_(c_idx, e_idx)]
    fee = flex[np.ix_(e_idx, e_idx)]
    return fcc - fce @ np.linalg.solve(fee, fce.T)


def finger_stiffness(length_m: float, rise_m: float, width_m: float, thickness_m: float,
                     youngs_modulus_pa: float, poisson_ratio: float,
                     support: str = "clamped_sliding") -> dict:
    """The finger's three crown stiffnesses (N/m) from ``crown_flexibility`` C:

    - ``normal`` (z, radial: the finger's spring rate) = 1 / C_zz, under a radial load alone;
    - ``axial`` (x, along the finger) = 1 / (C_xx - C_xz^2 / C_zz): the rate of a tangential
      load along the finger with the crown's radial position held (by the bore it is pressed
      against, as in the contact); the normal load's change with it, -C_xz/C_zz per N of
      friction, is left out (the normal law and the stick spring are separate);
    - ``circ`` (y, across the strip, out of the arc's plane) = 1 / C_yy (uncoupled: C_xy =
      C_yz = 0 by the arc's symmetry about its plane);
    - ``axial_free`` = 1 / C_xx (radial load zero) and ``coupling`` = C_xz / sqrt(C_xx C_zz),
      for the record."""
    c = crown_flexibility(length_m, rise_m, width_m, thickness_m, youngs_modulus_pa,
                          poisson_ratio, support)
    return {"axial": 1.0 / (c[0, 0] - c[0, 2] ** 2 / c[2, 2]), "circ": 1.0 / c[1, 1],
            "normal": 1.0 / c[2, 2], "axial_free": 1.0 / c[0, 0],
            "coupling": c[0, 2] / math.sqrt(c[0, 0] * c[2, 2])}
