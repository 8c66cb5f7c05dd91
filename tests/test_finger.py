"""A hula finger's three crown compliances (combviz.laws.finger: the force method on the arc)
against a numerical curved-beam model built here: 80 straight 3-D Timoshenko frame elements
(12 DOF, Przemieniecki's stiffness matrix) along the same bowed strip, assembled and solved
with numpy (a displacement method: nothing shared with the product but the geometry)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from combviz.laws.finger import SUPPORTS, finger_stiffness

KAPPA = 5.0 / 6.0  # rectangular section's shear factor

# the MS9E finger: 2 in chord, 10 mm crown height, width pitch - slot at the bore radius
# (2 pi 0.188 / 44 - 0.002 = 24.8 mm), E of a nickel alloy at 550 degC
L_M, S_M, W_M, E_PA, NU = 0.0508, 0.010, 0.0248, 180e9, 0.3


def _frame_element(le, e, g, a, j, iy, iz):
    """Local 12x12 Timoshenko beam stiffness (u, v, w, rx, ry, rz at each node): bending in
    x-y uses Iz, in x-z Iy, shear factor phi = 12 E I / (kappa G A L^2)."""
    k = np.zeros((12, 12))
    ea, gj = e * a / le, g * j / le
    for p, q, val in ((0, 0, ea), (0, 6, -ea), (6, 6, ea), (3, 3, gj), (3, 9, -gj), (9, 9, gj)):
        k[p, q] = k[q, p] = val
    for (dv, dr, ii, sgn) in ((1, 5, iz, 1.0), (2, 4, iy, -1.0)):
        ph = 12 * e * ii / (KAPPA * g * a * le**2)
        c = e * ii / ((1 + ph) * le**3)
        idx = [dv, dr, dv + 6, dr + 6]
        m = c * np.array([
            [12, 6 * le * sgn, -12, 6 * le * sgn],
            [6 * le * sgn, (4 + ph) * le**2, -6 * le * sgn, (2 - ph) * le**2],
            [-12, -6 * le * sgn, 12, -6 * le * sgn],
            [6 * le * sgn, (2 - ph) * le**2, -6 * le * sgn, (4 + ph) * le**2]])
        for p in range(4):
            for q in range(4):
                k[idx[p], idx[q]] = m[p, q]
    return k


def _fe_crown_flexibility(t_m, support, n_half=40):
    """The crown's 3x3 flexibility (x axial, y circumferential, z radial) of the FE arc."""
    r = L_M**2 / (8 * S_M) + S_M / 2
    alpha = math.asin(L_M / (2 * r))
    psi = np.linspace(alpha, -alpha, 2 * n_half + 1)  # node 0 clamped, node -1 the far end
    xyz = np.stack([r * np.sin(psi), np.zeros_like(psi), r * np.cos(psi)], axis=1)
    g = E_PA / (2 * (1 + NU))
    a = W_M * t_m
    j = W_M * t_m**3 / 3 * (1 - 0.63 * t_m / W_M)  # thin rectangle (Roark table 10.1)
    i_weak = W_M * t_m**3 / 12  # bending in the arc's plane (about y)
    i_strong = t_m * W_M**3 / 12  # bending out of it
    nn = len(psi)
    kg = np.zeros((6 * nn, 6 * nn))
    for e in range(nn - 1):
        d = xyz[e + 1] - xyz[e]
        le = np.linalg.norm(d)
        ex = d / le
        ey = np.array([0.0, 1.0, 0.0])  # out of the arc's plane (the strip's width)
        ez = np.cross(ex, ey)  # in the plane (the strip's thickness)
        rot = np.stack([ex, ey, ez])
        tt = np.kron(np.eye(4), rot)
        # local y (width) bends about z with I = t w^3/12; local z (thickness) about y, w t^3/12
        kl = _frame_element(le, E_PA, g, a, j, iy=i_weak, iz=i_strong)
        sl = slice(6 * e, 6 * e + 12)
        kg[sl, sl] += tt.T @ kl @ tt
    fixed = list(range(6))
    end = 6 * (nn - 1)
    if support == "clamped_sliding":
        fixed.append(end + 2)  # radial (z) held, the rest free
    elif support == "clamped_clamped":
        fixed += list(range(end, end + 6))
    free = np.setdiff1d(np.arange(6 * nn), fixed)
    crown = 6 * n_half
    kff = kg[np.ix_(free, free)]
    flex = np.zeros((3, 3))
    for k in range(3):
        f = np.zeros(6 * nn)
        f[crown + k] = 1.0
        u = np.zeros(6 * nn)
        u[free] = np.linalg.solve(kff, f[free])
        flex[:, k] = u[crown:crown + 3]
    return flex


@pytest.mark.parametrize("support", SUPPORTS)
@pytest.mark.parametrize("t_m", [0.5e-3, 1.0e-3, 1.5e-3])
def test_finger_compliances_match_a_curved_timoshenko_beam_model(support, t_m):
    """Normal 1/C_zz, circumferential 1/C_yy and axial (radial position held) 1/(C_xx -
    C_xz^2/C_zz) within 2 % of the FE arc's (the issue's tolerance).  Measured: within 0.2 %,
    except the clamped-clamped normal rate, 1.0-1.2 % stiffer in the product (converged in the
    FE: 1.0107, 1.0109, 1.0110 at 20, 40, 80 elements a side: a difference of the two models,
    not of the mesh, whose cause is not resolved here; inside the tolerance).
    Planted bugs: the strong and weak inertias swapped, the torsion constant w t^3/12 instead of
    w t^3/3, the sliding end's radial reaction dropped: each moves a stiffness by > 2x."""
    fe = _fe_crown_flexibility(t_m, support)
    k = finger_stiffness(L_M, S_M, W_M, t_m, E_PA, NU, support)
    assert k["normal"] == pytest.approx(1 / fe[2, 2], rel=0.02)
    assert k["circ"] == pytest.approx(1 / fe[1, 1], rel=0.02)
    assert k["axial"] == pytest.approx(1 / (fe[0, 0] - fe[0, 2] ** 2 / fe[2, 2]), rel=0.02)
    assert k["axial_free"] == pytest.approx(1 / fe[0, 0], rel=0.02)
    # in-plane and out-of-plane loads do not couple (the arc's plane of symmetry)
    assert abs(fe[0, 1]) < 1e-9 * fe[1, 1] and abs(fe[1, 2]) < 1e-9 * fe[1, 1]


def test_finger_clamped_free_normal_rate_is_the_curved_cantilevers_closed_form():
    """The clamped-free finger's radial rate against Castigliano's closed form for a circular
    cantilever of angle alpha under a radial tip load, bending only (Roark table 9.3 form):
    C_zz = R^3/(EI) (alpha/2 - sin 2 alpha/4) (the crown half; N, V energies add t^2/R^2-order
    terms, 0.1 % at t = 0.5 mm): 1 %."""
    t = 0.5e-3
    r = L_M**2 / (8 * S_M) + S_M / 2
    al = math.asin(L_M / (2 * r))
    c = r**3 / (E_PA * W_M * t**3 / 12) * (al / 2 - math.sin(2 * al) / 4)
    k = finger_stiffness(L_M, S_M, W_M, t, E_PA, NU, "clamped_free")
    assert k["normal"] == pytest.approx(1 / c, rel=0.01)


def test_finger_stiffness_orders_with_support_and_thickness():
    """The physical range's ends: stiffer with more fixity and with thickness (~t^3 in
    bending; the circumferential rate, torsion-dominated, also ~t^3)."""
    ks = [finger_stiffness(L_M, S_M, W_M, 1e-3, E_PA, NU, s) for s in SUPPORTS]
    for key in ("normal", "axial"):
        assert ks[0][key] < ks[1][key] < ks[2][key]
    k1 = finger_stiffness(L_M, S_M, W_M, 1e-3, E_PA, NU)
    k2 = finger_stiffness(L_M, S_M, W_M, 2e-3, E_PA, NU)
    assert 6.0 < k2["normal"] / k1["normal"] < 8.5
    with pytest.raises(ValueError, match="support"):
        finger_stiffness(L_M, S_M, W_M, 1e-3, E_PA, NU, "pinned")


def test_the_ms9e_fingers_carry_their_geometric_rates():
    """Wiring: every MS9E finger contact's normal rate and its [axial, circumferential] pair
    (axis: the liner axis) are the finger's rates for the design's geometry (width by hand:
    2 pi (r_liner + s)/44 - slot); the axial one along x, not swapped."""
    from combviz.design.load import load_design

    d, raw, _ = load_design("ms9e", install=False)
    h = raw["hula"]
    s = 0.010
    w = 2 * math.pi * (0.3556 / 2 + s) / 44 - 0.002
    k = finger_stiffness(0.0508, s, w, 1.0e-3, 180e9, 0.3, "clamped_sliding")
    assert h["support"] == "clamped_sliding"
    fingers = [c for n, c in d.contacts.items() if n.startswith("finger_")]
    assert len(fingers) == 44
    for c in fingers:
        assert c.normal.stiffness_n_per_m == pytest.approx(k["normal"], rel=1e-9)
        ka, kp = c.friction.series_stiffness_n_per_m
        assert ka == pytest.approx(k["axial"], rel=1e-9) and kp == pytest.approx(k["circ"], rel=1e-9)
        assert c.friction.series_axis == (1.0, 0.0, 0.0)
        assert c.friction.tangential_stiffness == "mindlin"
