"""The Python-level contact and wear laws and the wear-depth geometry against closed forms.

Each expected value is a textbook relation or arithmetic written out here: Johnson's
tangential-to-normal stiffness ratio 2(1 - nu)/(2 - nu) of a Hertz contact (Mindlin against
Hertz, two formulas from different theories meeting at one number), the curvature sums of
Johnson sec. 4.2, a spherical cap's volume at known heights, the orthotropic coefficient at
0, 45 and 90 degrees.  Run by the mutation score (docs/mutation.md) with the other unit tests."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from combviz.laws import friction, normal, registry, wear
from combviz.wear import geometry as geo


# --------------------------------------------------------------------------- Mindlin vs Hertz
@pytest.mark.parametrize("nu", [0.25, 0.3, 0.35])
@pytest.mark.parametrize(("kind", "r_b"), [("sphere_plane", None), ("sphere_sphere", 0.02)])
def test_mindlin_over_hertz_stiffness_is_johnsons_ratio(nu, kind, r_b):
    """Two bodies of one material: Mindlin's k_t = 8 G* a over Hertz's k_n = dF/d(delta) =
    2 E* a is 2 (1 - nu) / (2 - nu) (Johnson 1985, eq. 7.42), at any load; and k_t grows as
    N^(1/3) (a does)."""
    e = 200e9
    c_t = normal.contact_mindlin_coefficient(kind, 0.005, r_b, e, nu, e, nu)
    kh = normal.hertz_coefficient(kind, 0.005, r_b, normal.effective_modulus(e, nu, e, nu))
    for n_load in (10.0, 167.0, 2000.0):
        delta = (n_load / kh) ** (2.0 / 3.0)
        k_n = 1.5 * kh * math.sqrt(delta)
        k_t = c_t * n_load ** (1.0 / 3.0)
        assert k_t / k_n == pytest.approx(2 * (1 - nu) / (2 - nu), rel=1e-12, abs=0)
    g_star = normal.effective_shear_modulus(e, nu, e, nu)
    e_star = normal.effective_modulus(e, nu, e, nu)
    r = normal.equivalent_radius(kind, 0.005, r_b)
    k = normal.mindlin_stiffness(np.array([1.0, 8.0, -5.0]), e_star, g_star, r)
    assert k[1] == pytest.approx(2 * k[0], rel=1e-12, abs=0) and k[2] == 0.0
    assert k[0] == pytest.approx(c_t, rel=1e-12, abs=0)


def test_effective_shear_modulus_of_two_materials():
    """1/G* = (2 - nu1)/G1 + (2 - nu2)/G2, G = E / (2 (1 + nu)): steel on aluminium, by hand."""
    g1, g2 = 200e9 / 2.6, 70e9 / 2.66
    assert normal.effective_shear_modulus(200e9, 0.3, 70e9, 0.33) == pytest.approx(
        1 / (1.7 / g1 + 1.67 / g2), rel=1e-12, abs=0)
    # one rigid body: G* = G / (2 - nu) of the other
    assert normal.effective_shear_modulus(70e9, 0.33, 1e30, 0.3) == pytest.approx(
        g2 / 1.67, rel=1e-9, abs=0)


# --------------------------------------------------------------------------- curvatures
@pytest.mark.parametrize(("kind", "ra", "rb", "ka", "kb"), [
    ("sphere_plane", 0.5, None, 2.0, 2.0),
    ("sphere_sphere", 2.0, 3.0, 0.5 + 1 / 3, 0.5 + 1 / 3),
    ("sphere_in_bore", 1.0, 4.0, 1.0, 0.75),
    ("sphere_cylinder", 1.0, 2.0, 1.0, 1.5),
    ("sphere_cylinder", 1.0, 0.0, 1.0, 1.0),
])
def test_principal_curvatures_johnson_4_2(kind, ra, rb, ka, kb):
    assert normal.principal_curvatures(kind, ra, rb) == pytest.approx((ka, kb), rel=1e-15, abs=0)
    assert normal.equivalent_radius(kind, ra, rb) == pytest.approx(
        (ka * kb) ** -0.5, rel=1e-12, abs=0)


def test_equivalent_radius_of_the_circular_contacts_and_unknown_types():
    assert normal.equivalent_radius("sphere_sphere", 2.0, 3.0) == pytest.approx(
        1.2, rel=1e-15, abs=0)
    assert normal.equivalent_radius("sphere_plane", 0.7, None) == 0.7
    with pytest.raises(ValueError, match="cone"):
        normal.principal_curvatures("cone", 1.0, 1.0)


def test_which_contacts_are_solved_as_circles():
    assert normal._circular("sphere_plane", 1.0, None, "elliptical")
    assert normal._circular("sphere_in_bore", 1.0, 4.0, "greenwood")
    assert not normal._circular("sphere_in_bore", 1.0, 4.0, "elliptical")
    assert not normal._circular("sphere_cylinder", 1.0, 2.0, "elliptical")
    assert normal._circular("sphere_cylinder", 1.0, 0.0, "elliptical")  # equal curvatures
    with pytest.raises(ValueError, match="hertz geometry 'exact'"):
        normal._circular("sphere_plane", 1.0, None, "exact")


def test_greenwood_and_exact_mindlin_differ_in_a_bore():
    """In a bore the patch is an ellipse: the exact coefficient is not Greenwood's circle's,
    and along the axis (the minor axis) it is the smaller compliance's inverse."""
    args = ("sphere_in_bore", 0.005, 0.006, 200e9, 0.3, 200e9, 0.3)
    exact = normal.contact_mindlin_coefficient(*args)
    green = normal.contact_mindlin_coefficient(*args, geometry="greenwood")
    assert exact != pytest.approx(green, rel=1e-3, abs=0)
    ell = normal.hertz_ellipse("sphere_in_bore", 0.005, 0.006, normal.effective_modulus(
        200e9, 0.3, 200e9, 0.3))
    g = 200e9 / 2.6
    along_a, along_b = ell.tangential_compliance_m_per_n(1.0, g, 0.3, g, 0.3)
    # along the axis the curvature is the larger (1/r1 against 1/r1 - 1/r2): the ellipse's
    # minor axis b, so the axial compliance is the one along b
    ka, kb = normal.principal_curvatures("sphere_in_bore", 0.005, 0.006)
    assert ka > kb
    assert exact == pytest.approx(1.0 / along_b, rel=1e-12, abs=0)
    assert along_a != pytest.approx(along_b, rel=1e-3, abs=0)


# --------------------------------------------------------------------------- normal laws
def test_hertz_and_linear_laws_with_damping_never_pull():
    p = {"hertz_n_per_m1_5": np.full(4, 1e10), "damping_n_s_per_m": np.full(4, 100.0)}
    d = np.array([1e-6, 4e-6, 0.0, -1e-6])
    rate = np.array([0.01, -0.01, 1.0, 1.0])
    f = normal.hertz(d, rate, p)
    assert f[0] == pytest.approx(1e10 * 1e-9 + 1.0, rel=1e-12, abs=0)
    assert f[1] == pytest.approx(1e10 * 8e-9 - 1.0, rel=1e-12, abs=0)
    assert f[2] == 0.0 and f[3] == 0.0  # not touching: nothing, whatever the rate
    assert normal.hertz(np.array([1e-6]), np.array([-1.0]), {k: v[:1] for k, v in p.items()})[0] \
        == 0.0  # a separating contact is not pulled
    q = {"stiffness_n_per_m": np.full(3, 1e6), "damping_n_s_per_m": np.full(3, 10.0)}
    f = normal.linear(np.array([1e-6, 0.0, 2e-6]), np.array([0.1, 0.1, -1.0]), q)
    assert f[0] == pytest.approx(2.0, rel=1e-12, abs=0) and f[1] == 0.0 and f[2] == 0.0


def test_preload_interference_inverts_each_law():
    assert normal.preload_interference("linear", 100.0, 1e6) == pytest.approx(
        1e-4, rel=1e-15, abs=0)
    d = normal.preload_interference("hertz", 167.0, 2e10)
    assert 2e10 * d**1.5 == pytest.approx(167.0, rel=1e-12, abs=0)
    assert normal.preload_interference("hertz", 0.0, 2e10) == 0.0
    assert normal.preload_interference("linear", -1.0, 1e6) == 0.0
    assert normal.preload_interference("linear", 0.5, 1.0) == 0.5  # a preload below 1 N counts
    with pytest.raises(ValueError, match="mystery"):
        normal.preload_interference("mystery", 1.0, 1.0)


# --------------------------------------------------------------------------- friction laws
def test_vectorized_coulomb_regularized():
    v = np.array([[0.02, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    p = {"mu_kinetic": np.full(4, 0.5), "v_eps_m_s": np.full(4, 0.01)}
    state = np.ones((4, 4))
    f, s, st = friction.coulomb(np.array([10.0, 10.0, 10.0, -3.0]), v, None, state, 1e-4, p)
    assert f[0] == pytest.approx([-5.0 * math.tanh(2.0), 0.0, 0.0], rel=1e-12, abs=0)
    assert f[1] == pytest.approx([0.0, 5.0 * math.tanh(100.0), 0.0], rel=1e-12, abs=0)
    assert np.all(f[2] == 0.0) and np.all(f[3] == 0.0)  # at rest / a pulling normal: none
    assert np.array_equal(s, v) and s is not v
    assert np.array_equal(st, state) and st is not state


def test_frictionless_and_vectorized_bristle_shapes():
    v = np.array([[0.1, 0.2, 0.0]])
    f, s, st = friction.frictionless(np.array([5.0]), v, None, np.zeros((1, 4)), 1e-4, {})
    assert f.shape == (1, 3) and np.all(f == 0.0) and np.array_equal(s, v) and s is not v
    assert st.shape == (1, 4)
    p = {"mu_static": np.array([0.5]), "mu_kinetic": np.array([0.4]),
         "stiffness_n_per_m": np.array([1e6]), "damping_n_s_per_m": np.array([0.0])}
    st0 = np.array([[0.0, 0.0, 0.0, 1.0]])
    f, s, st = friction.bristle(np.array([10.0]), np.array([[1e-3, 0.0, 0.0]]),
                                np.array([[0.0, 0.0, 1.0]]), st0, 1e-4, p)
    assert f.shape == (1, 3) and s.shape == (1, 3) and st.shape == (1, 4)
    # stuck: the spring stretched by v dt = 1e-7 m pulls back k z = 0.1 N, nothing slips
    assert f[0] == pytest.approx([-0.1, 0.0, 0.0], rel=1e-9, abs=0)
    assert st[0, 0] == pytest.approx(1e-7, rel=1e-9, abs=0) and st[0, 3] == 1.0
    assert np.all(s == 0.0)


# --------------------------------------------------------------------------- wear laws
def test_orthotropic_coefficient_by_direction():
    v = np.array([[2.0, 0.0], [0.0, -3.0], [1.0, 1.0], [0.0, 0.0], [1.0, math.sqrt(3.0)],
                  [1e-4, 1e-4]])
    k = wear.orthotropic_k(1e-4, 5e-4, v)
    assert k == pytest.approx([1e-4, 5e-4, 3e-4, 1e-4, 1e-4 * 0.25 + 5e-4 * 0.75, 3e-4],
                              rel=1e-12, abs=0)


def test_archard_speeds_vectors_and_the_chosen_velocity():
    """K L V / (3 H) on the slip speed by default (norm of the (u, v) vector, or a 1-D speed),
    on the rubbing speed only with the opt-in velocity = "rubbing"; orthotropic needs vectors;
    an unknown velocity is refused."""
    p = {"k": 3e-4, "hardness_pa": 1e9, "velocity": "rubbing"}
    load = np.array([10.0, 20.0])
    rub = np.array([[3.0, 4.0], [0.0, 1.0]])
    slip = np.array([[1.0, 0.0], [0.0, 0.0]])
    expect = 3e-4 * load * np.array([5.0, 1.0]) / 3e9
    assert wear.archard(load, rub, slip, p) == pytest.approx(expect, rel=1e-12, abs=0)
    assert wear.archard(load, np.array([-5.0, 1.0]), slip, p) == pytest.approx(
        expect, rel=1e-12, abs=0)
    assert wear.archard(load, rub, slip, {**p, "velocity": "slip"}) == pytest.approx(
        3e-4 * load * np.array([1.0, 0.0]) / 3e9, rel=1e-12, abs=0)
    default = {k: v for k, v in p.items() if k != "velocity"}  # the default: the slip speed
    assert wear.archard(load, rub, slip, default) == pytest.approx(
        3e-4 * load * np.array([1.0, 0.0]) / 3e9, rel=1e-12, abs=0)
    with pytest.raises(ValueError, match="'rubbing' or 'slip', got 'sideways'"):
        wear.archard(load, rub, slip, {**p, "velocity": "sideways"})
    po = {**p, "k_v": 9e-4}
    assert wear.archard(load, rub, slip, po) == pytest.approx(
        wear.orthotropic_k(3e-4, 9e-4, rub) * load * np.array([5.0, 1.0]) / 3e9, rel=1e-12, abs=0)
    with pytest.raises(ValueError, match="^the orthotropic Archard law \\(k_v\\) needs \\(n, 2\\) "
                                         "velocity vectors$"):
        wear.archard(load, np.array([5.0, 1.0]), slip, po)
    assert wear.archard(load, rub, slip, {**p, "k_v": 3e-4}) == pytest.approx(
        expect, rel=1e-12, abs=0)


def test_abrasive_coefficient_precedence_and_rate():
    """K_abr = tan(theta)/pi (Rabinowicz) from the angle in radians, else degrees, else k_abr,
    else k; the rate K_abr L V / H has no factor 3."""
    t = math.radians(5.0)
    assert wear.abrasive_coefficient({"roughness_angle_rad": t, "roughness_angle_deg": 30.0,
                                      "k_abr": 9.0, "k": 8.0}) == pytest.approx(
        math.tan(t) / math.pi, rel=1e-15, abs=0)
    assert wear.abrasive_coefficient({"roughness_angle_deg": 5.0, "k_abr": 9.0}) == pytest.approx(
        math.tan(t) / math.pi, rel=1e-12, abs=0)
    assert wear.abrasive_coefficient({"k_abr": 9.0, "k": 8.0}) == 9.0
    assert wear.abrasive_coefficient({"k": 8.0}) == 8.0
    r = wear.abrasive(np.array([10.0]), np.array([[0.0, 2.0]]), np.array([[1.0, 0.0]]),
                      {"k_abr": 1e-3, "hardness_pa": 1e9, "velocity": "rubbing"})
    assert r[0] == pytest.approx(1e-3 * 10.0 * 2.0 / 1e9, rel=1e-12, abs=0)
    r = wear.abrasive(np.array([10.0]), np.array([[0.0, 2.0]]), np.array([[1.0, 0.0]]),
                      {"k_abr": 1e-3, "hardness_pa": 1e9})  # default: the slip speed
    assert r[0] == pytest.approx(1e-3 * 10.0 * 1.0 / 1e9, rel=1e-12, abs=0)
    r = wear.abrasive(np.array([10.0]), np.array([[0.0, 2.0]]), np.array([[1.0, 0.0]]),
                      {"k_abr": 1e-3, "hardness_pa": 1e9, "velocity": "slip"})
    assert r[0] == pytest.approx(1e-3 * 10.0 * 1.0 / 1e9, rel=1e-12, abs=0)


def test_friction_energy_wears_on_the_slip_only():
    p = {"alpha_m3_per_j": 2e-14, "mu": 0.4}
    r = wear.friction_energy(np.array([10.0, 10.0]), np.array([[9.0, 9.0], [9.0, 9.0]]),
                             np.array([[0.3, 0.4], [0.0, 0.0]]), p)
    assert r == pytest.approx([2e-14 * 0.4 * 10.0 * 0.5, 0.0], rel=1e-12, abs=0)


# --------------------------------------------------------------------------- registry
def test_registering_laws():
    def my_wear(load, rub, slip, params):
        """my wear law."""
        return load * 0.0

    try:
        registry.register_wear_law("test_only_wear", my_wear)
        law = registry.WEAR_LAWS["test_only_wear"]
        assert (law.name, law.fn, law.code, law.doc) == ("test_only_wear", my_wear, -1,
                                                         "my wear law.")
        registry.register_wear_law("test_only_wear", my_wear, doc="again")  # a user law: replaced
        assert registry.WEAR_LAWS["test_only_wear"].doc == "again"
        registry.register_normal_law("test_only_normal", my_wear, doc="n")
        registry.register_friction_law("test_only_friction", my_wear, doc="f")
        for table, doc in ((registry.NORMAL_LAWS["test_only_normal"], "n"),
                           (registry.FRICTION_LAWS["test_only_friction"], "f")):
            assert (table.fn, table.code, table.doc) == (my_wear, -1, doc)
        registry.register_friction_law("test_only_friction", my_wear)  # doc from the docstring
        assert registry.FRICTION_LAWS["test_only_friction"].doc == "my wear law."
        registry.register_normal_law("test_only_normal", lambda d, r, p: d)  # no docstring
        assert registry.NORMAL_LAWS["test_only_normal"].doc == ""
        for table, name in ((registry.register_wear_law, "archard"),
                            (registry.register_normal_law, "hertz"),
                            (registry.register_friction_law, "bristle")):
            with pytest.raises(ValueError, match=f"^'{name}' is a built-in law and cannot be "
                                                 "replaced$"):
                table(name, my_wear)
        with pytest.raises(ValueError, match="^a law needs a non-empty name$"):
            registry.register_wear_law("", my_wear)
    finally:
        registry.WEAR_LAWS.pop("test_only_wear", None)
        registry.NORMAL_LAWS.pop("test_only_normal", None)
        registry.FRICTION_LAWS.pop("test_only_friction", None)
    assert registry.WEAR_LAWS["archard"].fn is wear.archard


# --------------------------------------------------------------------------- depth geometry
@pytest.mark.parametrize("h_over_r", [1e-4, 0.01, 0.3, 1.0, 1.7, 2.0])
def test_cap_height_inverts_the_cap_volume(h_over_r):
    """pi h^2 (R - h/3) at known h: the hemisphere 2/3 pi R^3 at h = R, the sphere at 2R."""
    r = 0.004
    h = h_over_r * r
    v = math.pi * h * h * (r - h / 3)
    assert geo.cap_volume(h, r) == pytest.approx(v, rel=1e-15, abs=0)
    assert geo.cap_height(v, r) == pytest.approx(h, rel=1e-12, abs=0)


def test_cap_height_limits():
    r = 0.004
    assert geo.cap_height(2.0 / 3.0 * math.pi * r**3, r) == pytest.approx(r, rel=1e-12, abs=0)
    assert geo.cap_height(0.0, r) == 0.0 and geo.cap_height(-1.0, r) == 0.0
    assert geo.cap_height(4.0 / 3.0 * math.pi * r**3, r) == 2 * r
    assert geo.cap_height(1.0, r) == 2 * r  # more than the sphere: all of it
    assert geo.cap_height(1.01 * 4.0 / 3.0 * math.pi * r**3, r) == 2 * r  # just past it
    assert geo.cap_height(0.999 * 4.0 / 3.0 * math.pi * r**3, r) < 2 * r


def test_depth_volume_and_hours_over_a_footprint_and_a_crown():
    foot = SimpleNamespace(footprint_area_m2=2e-4, crown_radius_m=None, limit_m=1.5e-3)
    crown = SimpleNamespace(footprint_area_m2=None, crown_radius_m=3e-3, limit_m=0.5e-3)
    bare = SimpleNamespace(footprint_area_m2=None, crown_radius_m=None, limit_m=1e-3)
    assert geo.depth_from_volume(3e-7, foot) == pytest.approx(1.5e-3, rel=1e-15, abs=0)
    assert geo.volume_for_depth(1.5e-3, foot) == pytest.approx(3e-7, rel=1e-15, abs=0)
    v_cap = math.pi * 0.5e-3**2 * (3e-3 - 0.5e-3 / 3)
    assert geo.volume_for_depth(0.5e-3, crown) == pytest.approx(v_cap, rel=1e-15, abs=0)
    assert geo.depth_from_volume(v_cap, crown) == pytest.approx(0.5e-3, rel=1e-12, abs=0)
    assert geo.volume_for_depth(7e-3, crown) == pytest.approx(
        4 / 3 * math.pi * 3e-3**3, rel=1e-12, abs=0)
    assert geo.hours_to_limit(1e-10, foot) == pytest.approx(3000.0, rel=1e-12, abs=0)
    assert geo.hours_to_limit(1e-10, crown) == pytest.approx(v_cap / 1e-10, rel=1e-12, abs=0)
    assert geo.hours_to_limit(0.0, foot) == math.inf
    assert geo.hours_to_limit(1e-10, bare) is None
    assert geo.hours_to_limit(1e-10, SimpleNamespace(limit_m=None)) is None
    assert geo.hours_to_limit(1e-10, None) is None
    for f in (geo.depth_from_volume, geo.volume_for_depth):
        assert f(1e-7, bare) is None and f(1e-7, None) is None
    assert geo.depth_model(foot) == "footprint: depth = V / A (grows linearly with hours)"
    assert geo.depth_model(crown) == ("crown: spherical cap V = pi h^2 (R - h/3), h ~ sqrt(V / "
                                      "(pi R)) (grows as sqrt(hours))")
    assert geo.depth_model(bare) is None and geo.depth_model(None) is None


def test_mindlin_on_a_cylinder_is_along_its_axis_the_major_axis():
    """On a cylinder the axial curvature (1/r1) is the smaller: the ellipse's major axis a
    lies along the axis, so the axial compliance is the one along a."""
    args = ("sphere_cylinder", 0.005, 0.02, 200e9, 0.3, 200e9, 0.3)
    ka, kb = normal.principal_curvatures("sphere_cylinder", 0.005, 0.02)
    assert ka < kb
    ell = normal.hertz_ellipse("sphere_cylinder", 0.005, 0.02, normal.effective_modulus(
        200e9, 0.3, 200e9, 0.3))
    g = 200e9 / 2.6
    along_a, _ = ell.tangential_compliance_m_per_n(1.0, g, 0.3, g, 0.3)
    assert normal.contact_mindlin_coefficient(*args) == pytest.approx(1.0 / along_a, rel=1e-12,
                                                                      abs=0)


@pytest.mark.parametrize("q", [0.5, 0.1, 1e-3, 1e-8, 1e-12])
def test_elliptic_integrals_against_scipy(q):
    """K(m) and (K - E)/m by the AGM against scipy's ellipk/ellipe (a different algorithm:
    Cephes' polynomial approximations), down to b/a = 1e-6 (q = 1 - m = 1e-12, where 1 - m
    itself would lose 4 digits: scipy's ellipkm1(q) is the reference there)."""
    from scipy import special

    m = 1.0 - q
    k, d = normal._k_and_d(m, q)
    k_ref = special.ellipkm1(q)
    e_ref = special.ellipe(m)
    assert k == pytest.approx(k_ref, rel=1e-12, abs=0)
    assert d == pytest.approx((k_ref - e_ref) / m, rel=1e-11, abs=0)
