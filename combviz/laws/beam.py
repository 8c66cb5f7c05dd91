"""Thin-walled duct sections and the beam springs that join rigid segments of a duct.

A duct of length l between two rigid segments' centres, discretized as rigid bodies joined by
one bushing (the "rigid finite element" method: the segment ends are rigid, the elastic energy
of the length between them sits in the joint), has the joint stiffnesses of that length of
beam (Euler-Bernoulli for bending, Timoshenko's shear term; Roark's Formulas for Stress and
Strain, 7th ed., tables 10.1 (sections) and 8.1 (beams); Przemieniecki, Theory of Matrix
Structural Analysis, ch. 5):

* axial          k_a = E A / l            (N/m)
* shear          k_s = kappa G A / l      (N/m), kappa the shear coefficient
* torsion        k_t = G J / l            (N m/rad)
* bending        k_b = E I / l            (N m/rad), about each principal axis

Arrays in, arrays out (broadcast), SI: m, Pa; no state.
"""

from __future__ import annotations

import numpy as np

# Timoshenko's shear coefficient of a thin-walled circular tube: kappa = 2 (1 + nu) / (4 + 3 nu)
# ~ 0.53 at nu = 0.3 (Cowper 1966); 0.5 is the classical thin-tube value.  Of a thin-walled box,
# the web area over the total (~ 2h / (2h + 2w)).  Used only for the joint's shear springs.


def tube_section(r_m, t_m):
    """(A, I, J) of a thin-walled circular tube of mean radius r and wall t (t << r):
    A = 2 pi r t (m^2), I = pi r^3 t about any diameter (m^4), J = 2 pi r^3 t (torsion
    constant, Bredt: 4 A_m^2 t / s with A_m = pi r^2, s = 2 pi r) (m^4).  Against the exact
    annulus (r +- t/2) the error of I is (t / 2r)^2 relative (Roark table 10.1, case 10)."""
    r, t = np.asarray(r_m, float), np.asarray(t_m, float)
    return 2 * np.pi * r * t, np.pi * r**3 * t, 2 * np.pi * r**3 * t


def box_section(h_m, w_m, t_m):
    """(A, I_h, I_w, J) of a thin-walled rectangular box, mean-line height h and width w, wall t:
    A = 2 (h + w) t; I_h = t h^3 / 6 + t w h^2 / 2, bending that strains along h (about the
    axis parallel to w); I_w = t w^3 / 6 + t h w^2 / 2 (about the axis parallel to h);
    J = 4 (h w)^2 t / (2 (h + w)) (Bredt-Batho, a closed cell of uniform wall).  Thin wall
    (t << h, w): the walls' own t^3 terms are dropped (Roark table 10.1, case 3; table 10.7)."""
    h, w, t = np.asarray(h_m, float), np.asarray(w_m, float), np.asarray(t_m, float)
    a = 2 * (h + w) * t
    i_h = t * h**3 / 6 + t * w * h**2 / 2
    i_w = t * w**3 / 6 + t * h * w**2 / 2
    j = 4 * (h * w) ** 2 * t / (2 * (h + w))
    return a, i_h, i_w, j


def beam_joint_stiffness(e_pa, g_pa, kappa, area_m2, i_1_m4, i_2_m4, j_m4, length_m):
    """Stiffnesses of the bushing that stands for a beam of length l between two rigid
    segments: translations (axial E A / l, shear kappa G A / l, shear kappa G A / l) in N/m
    along (tangent, axis 1, axis 2) and rotations (torsion G J / l, bending E I_1 / l about
    axis 1, bending E I_2 / l about axis 2) in N m/rad.  Returns two (..., 3) arrays."""
    e, g, k, a = (np.asarray(x, float) for x in (e_pa, g_pa, kappa, area_m2))
    i1, i2, j, ln = (np.asarray(x, float) for x in (i_1_m4, i_2_m4, j_m4, length_m))
    trans = np.stack(np.broadcast_arrays(e * a / ln, k * g * a / ln, k * g * a / ln), axis=-1)
    rot = np.stack(np.broadcast_arrays(g * j / ln, e * i1 / ln, e * i2 / ln), axis=-1)
    return trans, rot
