"""Exact elliptical Hertz contact (laws.normal.HertzEllipse) and its Mindlin tangential
stiffness, checked against answers the code did not produce: numerical integration of the
half-space surface displacements (Boussinesq, Cerruti) under the implementation's own pressure
and traction, the classical Hertz table, the circular limit, and the kernel's stick spring.

The regimes are the combustor's: the 44 hula fingers are 5 mm spheres in the TP's 189.1 mm bore
(r2/r1 = 37.8, a near-circle: b/a = 0.982), the fuel-nozzle collar a 25 mm sphere in a 25.25 mm
bore (r2/r1 = 1.01, b/a = 0.055: the most elongated contact of the MS9E), and the Hertz
verification bore r2/r1 = 1.2 (b/a = 0.31), where Greenwood's circle is 4.4 % off in approach.
Radii and loads from assets/designs/ms9e.toml and sessions/ms9e_baseline.toml (finger preload
167 N less 31.2 N lost: 135.6 N; collar mean load 154 N).
"""

from __future__ import annotations

import math

import pytest
from scipy.integrate import quad

from combviz.engine import kernel as K
from combviz.engine.sim import Simulation
from combviz.laws import normal
from combviz.design.model import Design

E, NU = 200e9, 0.3  # the fingers' hula_coating and the verification steel
E_STAR = 1.0 / (2 * (1 - NU**2) / E)
G = E / (2 * (1 + NU))

# (name, contact type, r1, r2, load N)
CASES = [
    ("verification_bore_1.2", "sphere_in_bore", 0.010, 0.012, 98.07),
    ("hula_finger", "sphere_in_bore", 0.005, 0.1891, 135.6),
    ("nozzle_collar", "sphere_in_bore", 0.025, 0.02525, 154.4),
    ("sphere_on_rod", "sphere_cylinder", 0.010, 0.015, 98.07),
]
CASE_IDS = [c[0] for c in CASES]


def _chord(x0, y0, c, s, a, b):
    """(r0 < 0 < r1, qa): the ray (x0 + r c, y0 + r s) leaves the ellipse at r1 (and r0
    backwards); 1 - x^2/a^2 - y^2/b^2 = qa (r1 - r)(r - r0) along it."""
    qa = c * c / a**2 + s * s / b**2
    qb = 2 * (x0 * c / a**2 + y0 * s / b**2)
    qc = x0**2 / a**2 + y0**2 / b**2 - 1
    root = math.sqrt(qb * qb - 4 * qa * qc)
    return (-qb - root) / (2 * qa), (-qb + root) / (2 * qa), qa


def _ray_integral(x0, y0, a, b, theta, power):
    """integral over r from 0 to the ellipse's edge of (1 - x^2/a^2 - y^2/b^2)^power along the
    ray at angle theta from (x0, y0); quad's algebraic weight takes the edge's (r1 - r)^power."""
    r0, r1, qa = _chord(x0, y0, math.cos(theta), math.sin(theta), a, b)
    val, _ = quad(lambda r: (qa * (r - r0)) ** power, 0.0, r1, weight="alg", wvar=(0.0, power))
    return val


def _outer(f, a, b):
    # the elongated collar ellipse peaks sharply near theta = 0, pi: split there
    pts = [0.0, math.pi / 2, math.pi, 1.5 * math.pi, 2 * math.pi]
    return sum(quad(f, lo, hi, limit=400, epsabs=0.0, epsrel=1e-11)[0]
               for lo, hi in zip(pts[:-1], pts[1:], strict=True))


def boussinesq_uz(x0, y0, a, b, p0, e_star):
    """Normal surface approach of the two half-spaces at (x0, y0) under the pressure
    p0 sqrt(1 - x^2/a^2 - y^2/b^2): u = 1/(pi E*) integral p / rho dA (Boussinesq; Johnson 1985
    ch. 3), in polar coordinates about the field point (dA / rho = dr dtheta: no singularity)."""
    return p0 / (math.pi * e_star) * _outer(lambda t: _ray_integral(x0, y0, a, b, t, 0.5), a, b)


def cerruti_u(x0, y0, a, b, q0, direction_rad, g_pa, nu):
    """(u along, u across) the traction q0 (1 - x^2/a^2 - y^2/b^2)^(-1/2) acting at angle
    direction_rad from the x axis, on one half-space, at (x0, y0): Cerruti's surface solution
    u_i = 1/(2 pi G) integral q [(1 - nu) delta_ij / rho + nu d_i d_j / rho^3] dA."""
    def along(t):
        c = math.cos(t - direction_rad)
        return ((1 - nu) + nu * c * c) * _ray_integral(x0, y0, a, b, t, -0.5)

    def across(t):
        return nu * math.cos(t - direction_rad) * math.sin(t - direction_rad) * _ray_integral(
            x0, y0, a, b, t, -0.5)

    k = q0 / (2 * math.pi * g_pa)
    return k * _outer(along, a, b), k * _outer(across, a, b)


def pressure_total(a, b, p0):
    """integral of p0 sqrt(1 - x^2/a^2 - y^2/b^2) dA, in polar coordinates about the centre."""
    def ray(t):
        r0, r1, qa = _chord(0.0, 0.0, math.cos(t), math.sin(t), a, b)
        return quad(lambda r: r * math.sqrt(qa * (r - r0)), 0.0, r1, weight="alg",
                    wvar=(0.0, 0.5))[0]

    return p0 * _outer(ray, a, b)


# points inside the ellipse, as fractions of (a, b)
POINTS = [(0.0, 0.0), (0.5, 0.0), (0.0, 0.6), (0.6, 0.5), (0.9, 0.0), (-0.3, -0.8)]


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_pressure_gives_the_hertz_displacement(case):
    """Inside the ellipse the surfaces must meet: u_z = delta - (kappa_small x^2 +
    kappa_large y^2) / 2, with delta, a, b, p0 of the implementation at the load F; the pressure
    must total F; and the kernel's coefficient must give F at delta.  All to 0.1 % (measured:
    <= 1e-9)."""
    _, ctype, r1, r2, f = case
    ell = normal.hertz_ellipse(ctype, r1, r2, E_STAR)
    a, b = ell.semi_axes_m(f)
    p0, delta = ell.peak_pressure_pa(f), ell.approach_m(f)
    for fx, fy in POINTS:
        x, y = fx * a, fy * b
        gap = 0.5 * (ell.kappa_small_per_m * x * x + ell.kappa_large_per_m * y * y)
        uz = boussinesq_uz(x, y, a, b, p0, E_STAR)
        assert uz / (delta - gap) - 1 == pytest.approx(0.0, abs=1e-3), (fx, fy)
    assert pressure_total(a, b, p0) / f - 1 == pytest.approx(0.0, abs=1e-3)
    kh = normal.hertz_coefficient(ctype, r1, r2, E_STAR)
    assert kh * delta**1.5 / f - 1 == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_stuck_traction_gives_the_mindlin_compliance(case):
    """Mindlin's stuck traction Q / (2 pi a b) (1 - x^2/a^2 - y^2/b^2)^(-1/2) on the Hertz
    ellipse must move it rigidly (the same displacement at every point, none across) by the
    implementation's compliance, along each axis.  Two equal bodies: twice one half-space.
    To 0.1 % (measured: <= 1e-9); the across part below 1e-4 of the along part."""
    _, ctype, r1, r2, f = case
    ell = normal.hertz_ellipse(ctype, r1, r2, E_STAR)
    a, b = ell.semi_axes_m(f)
    q = 1.0  # N
    along_a, along_b = ell.tangential_compliance_m_per_n(f, G, NU, G, NU)
    for direction, expected in ((0.0, along_a), (math.pi / 2, along_b)):
        for fx, fy in POINTS[:4]:
            q0 = q / (2 * math.pi * a * b)
            u, u_across = cerruti_u(fx * a, fy * b, a, b, q0, direction, G, NU)
            assert 2 * u / (q * expected) - 1 == pytest.approx(0.0, abs=1e-3), (direction, fx, fy)
            assert abs(u_across) < 1e-4 * abs(u)


def test_circle_limit():
    """B/A = 1 + eps -> 1: the ellipse becomes the circle of Greenwood's radius, exact there.
    The Hertz coefficients differ at second order (measured 0.0208 eps^2, i.e. eps^2 / 48;
    bound eps^2 / 40), Mindlin's axial stiffness from 8 G* a at first order (the patch's
    anisotropy; measured 0.0294 eps, bound eps / 20).  Circular contacts give the circular
    formulas to the last bit, whatever ``hertz_geometry``."""
    r1 = 0.005
    for eps in (3e-2, 1e-3, 1e-5):
        r2 = r1 * (1 + eps) / eps  # 1/r1 / (1/r1 - 1/r2) = 1 + eps
        kg = 4 / 3 * E_STAR * ((1 / r1 - 1 / r2) / r1) ** -0.25
        ke = normal.hertz_coefficient("sphere_in_bore", r1, r2, E_STAR)
        assert abs(ke / kg - 1) < eps**2 / 40
        # Mindlin: 8 G* a, a = (3 N R / 4 E*)^(1/3), G* = G / (2 (2 - nu))
        a1 = (3 * ((1 / r1 - 1 / r2) / r1) ** -0.5 / (4 * E_STAR)) ** (1 / 3)
        cm = normal.contact_mindlin_coefficient("sphere_in_bore", r1, r2, E, NU, E, NU)
        assert abs(cm / (8 * G / (2 * (2 - NU)) * a1) - 1) < eps / 20
    k_flat = 4 / 3 * E_STAR * math.sqrt(r1)
    assert normal.hertz_coefficient("sphere_plane", r1, None, E_STAR) == k_flat
    r_ss = r1 * 0.02 / (r1 + 0.02)
    for geometry in ("elliptical", "greenwood"):
        assert normal.hertz_coefficient("sphere_sphere", r1, 0.02, E_STAR, geometry) == (
            4 / 3 * E_STAR * math.sqrt(r_ss))
    assert normal.hertz_coefficient("sphere_cylinder", r1, 0.0, E_STAR) == k_flat  # on a line


# The classical table of Hertz's coefficients (Timoshenko & Goodier, Theory of Elasticity,
# 3rd ed. 1970, sec. 140; Hertz 1882): a = m (3 pi P (k1 + k2) / (4 (A + B)))^(1/3), b = n (...)
# with cos(theta) = (B - A) / (A + B) and k_i = (1 - nu_i^2) / (pi E_i), i.e. a = m (3 P /
# (4 E* (A + B)))^(1/3) in Johnson's A, B (half the relative curvatures).
HERTZ_TABLE = [  # theta deg, m, n
    (30, 2.731, 0.493), (35, 2.397, 0.530), (40, 2.136, 0.567), (45, 1.926, 0.604),
    (50, 1.754, 0.641), (55, 1.611, 0.678), (60, 1.486, 0.717), (65, 1.378, 0.759),
    (70, 1.284, 0.802), (75, 1.202, 0.846), (80, 1.128, 0.893), (85, 1.061, 0.944),
    (90, 1.000, 1.000),
]


@pytest.mark.parametrize(("theta_deg", "m_tab", "n_tab"), HERTZ_TABLE)
def test_hertz_table(theta_deg, m_tab, n_tab):
    """The semi-axes against the printed table, to the table's own accuracy: its rows scatter
    about the exact solution by up to 2.1e-3 (0.26 %, n at 70 deg; half a unit of the last
    digit, 5e-4, would be the rounding alone; the table predates computers and Hertz's own had
    such errors, Cooper 1969, J. Appl. Mech. 36:296).  Tolerance 2.5e-3; the 0.1 % check is
    the Boussinesq integration above.  B/A = (1 + cos theta) / (1 - cos theta) spans 1 (the hula
    fingers' 1.03 sits at theta = 89.2 deg) to 13.9 (30 deg).  The table's 10 and 20 deg rows
    are left out: n = 0.319 at 10 deg and m = 3.778 at 20 deg are 2.5 % and 1 % off the values
    computed here (0.311, 3.816); the Boussinesq check holds to 1e-11 at the collar's B/A = 101
    (theta = 11.4 deg), between those rows."""
    c = math.cos(math.radians(theta_deg))
    kappa_small, kappa_large = 1.0, (1 + c) / (1 - c)
    ell = normal.HertzEllipse(E_STAR, kappa_small, kappa_large,
                              normal.ellipse_parameter(kappa_large / kappa_small))
    p = 100.0
    scale = (3 * p / (4 * E_STAR * (kappa_small + kappa_large) / 2)) ** (1 / 3)
    a, b = ell.semi_axes_m(p)
    assert a / scale == pytest.approx(m_tab, abs=2.5e-3)
    assert b / scale == pytest.approx(n_tab, abs=2.5e-3)


def _ball_in_bore(r1, r2, *, normal_n, tangential_n, geometry="elliptical") -> dict:
    """A ball held in the bottom of a bore (axis x) by a static normal load, pushed along the
    bore's axis by a static force below mu N, at the contact's height: it sticks, and the stick
    spring carries the push (no gravity; the settle finds the static state)."""
    depth = -(r2 - r1)  # the ball's centre, touching the bore's bottom
    return {
        "name": "ball_in_bore", "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "materials": {"steel": {"youngs_modulus_pa": E, "poisson_ratio": NU}},
        "bodies": {"ball": {"mass_kg": 1.0, "com_m": [0.0, 0.0, depth],
                            "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}}},
        "contacts": {"seat": {
            "type": "sphere_in_bore", "body_a": "ball", "body_b": "ground", "group": "seat",
            "a": {"center_m": [0.0, 0.0, depth], "radius_m": r1},
            "b": {"point_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0], "radius_m": r2},
            "materials": ["steel", "steel"],
            "normal": {"law": "hertz", "damping_n_s_per_m": 50.0, "hertz_geometry": geometry},
            "friction": {"law": "bristle", "mu_static": 0.5, "tangential_stiffness": "mindlin"}}},
        "loads": {"press": {"body": "ball", "kind": "force", "direction": [0.0, 0.0, -1.0],
                            "frame": "world", "static": normal_n},
                  "push": {"body": "ball", "kind": "force", "direction": [1.0, 0.0, 0.0],
                           "frame": "world", "point_m": [0.0, 0.0, -r2], "static": tangential_n}},
        "run": {"duration_s": 0.01, "dt_s": 2e-5},
        "settle": {"enabled": True, "max_duration_s": 2.0, "damping_rate_per_s": 2000.0},
    }


@pytest.mark.parametrize(("r1", "r2", "normal_n"), [(0.010, 0.012, 98.07), (0.025, 0.02525, 154.4)],
                         ids=["verification_bore_1.2", "nozzle_collar"])
def test_kernel_force_and_stick_stiffness_in_a_bore(r1, r2, normal_n):
    """What the simulation applies, at the installed state of a ball pushed along a bore: the
    approach must be the exact elliptical one (the Boussinesq-checked ellipse's), and the stick
    spring's stretch T / k_t with k_t from the Cerruti integration above (not from the
    implementation's compliance formula).  Measured: within 3.4e-5.  With Greenwood's circle
    (``hertz_geometry = "greenwood"``) the approach is 4.4 % and the stretch 9.7 % longer at the
    verification bore (r2/r1 = 1.2), 27 % and 41 % at the MS9E collar's radii.  Tolerance 1e-3
    (the settle leaves ~1e-5)."""
    t = 20.0
    raw = _ball_in_bore(r1, r2, normal_n=normal_n, tangential_n=t)
    sim = Simulation(Design.model_validate(raw))
    try:
        assert sim.installed["converged"]
        assert sim.cs[0, 3] == 1.0  # stuck
        stretch = float(sim.cs[0, 0])  # along x, the bore's axis
        delta = float(sim.co[0, K.CO_DELTA])
        load = float(sim.co[0, K.CO_FN])
    finally:
        sim.close()
    ell = normal.hertz_ellipse("sphere_in_bore", r1, r2, E_STAR)
    assert load / normal_n - 1 == pytest.approx(0.0, abs=1e-4)
    assert delta / ell.approach_m(normal_n) - 1 == pytest.approx(0.0, abs=1e-3)
    a, b = ell.semi_axes_m(normal_n)  # the bore's axis is the minor axis b
    u, _ = cerruti_u(0.0, 0.0, a, b, 1.0 / (2 * math.pi * a * b), math.pi / 2, G, NU)
    assert stretch / (t * 2 * u) - 1 == pytest.approx(0.0, abs=1e-3)


def test_wear_patch_of_an_elliptical_hertz_contact():
    """The wear map's Hertz patch of an elliptical contact is the circle of the ellipse's area,
    sqrt(a b) with a, b of the Boussinesq-checked ellipse (verification bore, r2/r1 = 1.2, at
    the ball's weight); Greenwood's circle would be 4.2 % larger here."""
    from combviz.design.load import load_design
    from combviz.wear.geometry import hertz_radius

    design, _, _ = load_design("hertz_sphere_in_bore")
    f = 10.0 * 9.80665
    a, b = normal.hertz_ellipse("sphere_in_bore", 0.010, 0.012, E_STAR).semi_axes_m(f)
    assert hertz_radius(design, design.contacts["seat"], f) == pytest.approx(math.sqrt(a * b),
                                                                             rel=1e-12)
