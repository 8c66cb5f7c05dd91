"""Normal contact force laws.

Indentation ``delta_m`` > 0 means overlap; ``delta_rate_m_s`` is its time derivative.
The force is never tensile: F = max(0, ...).  References: K. L. Johnson, *Contact
Mechanics* (1985), ch. 4 (Hertz); a linear penalty spring for flat/conformal joints.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass

import numba
import numpy as np
from llvmlite import ir as llvm_ir
from numba import types
from numba.extending import intrinsic, overload

from combviz.laws._jit import JIT

# The per-contact laws the kernel inlines are compiled by assignment after each definition,
# not by a decorator: the same compiled function, and mutmut (which skips decorated functions)
# can mutate them (docs/mutation.md; the mutation run disables numba).


def linear_scalar(delta, delta_rate, k, c):
    if delta <= 0.0:
        return 0.0
    f = k * delta + c * delta_rate
    return f if f > 0.0 else 0.0
linear_scalar = numba.njit(inline="always", **JIT)(linear_scalar)


def hertz_scalar(delta, delta_rate, kh, c):
    if delta <= 0.0:
        return 0.0
    f = kh * delta * math.sqrt(delta) + c * delta_rate
    return f if f > 0.0 else 0.0
hertz_scalar = numba.njit(inline="always", **JIT)(hertz_scalar)


def _f64_bits(x):
    """The IEEE 754 bits of the double x as an int64 (compiled: one bit cast, ``_bits_ir``)."""
    return struct.unpack("<q", struct.pack("<d", x))[0]


def _bits_f64(i):
    """The double whose IEEE 754 bits are the int64 i (compiled: one bit cast)."""
    return struct.unpack("<d", struct.pack("<q", i))[0]


@intrinsic
def _f64_bits_ir(typingctx, x):
    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))
    return types.int64(types.float64), codegen


@intrinsic
def _bits_f64_ir(typingctx, i):
    def codegen(context, builder, sig, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())
    return types.float64(types.int64), codegen


@overload(_f64_bits, inline="always")
def _f64_bits_compiled(x):
    if isinstance(x, types.Float):
        return lambda x: _f64_bits_ir(x)


@overload(_bits_f64, inline="always")
def _bits_f64_compiled(i):
    if isinstance(i, types.Integer):
        return lambda i: _bits_f64_ir(i)


# the bits of 2^(2/3 (1023)) less a bias that halves the worst error of the first estimate
_CBRT_MAGIC = 0x2A9F7893782DA1CE


def cbrt_pos(x):
    """x^(1/3) for a finite x > 0 without a libm call (the kernel takes about 85 a step: Mindlin
    N^(1/3), the Hertz-in-series start): the exponent divided by 3 in the bits (3 % off at
    worst), two Halley steps (cubic: 3e-2 -> 1e-5 -> 1e-15) and a Newton step at the rounding.
    Within 4 ulp (1e-15 relative) of numpy's (libm's) cbrt for 1e-200 <= x <= 1e200
    (tests/test_kernel_paths.py); on the MS9E's loads it and libm's ``pow(x, 1/3)`` differ by
    at most 1 ulp.  Outside that range (where y x^(4/3), which fast math's reassociation may
    form, would overflow or underflow) and for x <= 0 it takes x ** (1/3) (0 for x <= 0)."""
    if not (1e-200 <= x <= 1e200):
        return x ** (1.0 / 3.0) if x > 0.0 else 0.0
    y = _bits_f64(_f64_bits(x) // 3 + _CBRT_MAGIC)
    y3 = y * y * y
    y = y * ((y3 + 2.0 * x) / (2.0 * y3 + x))  # Halley
    y3 = y * y * y
    y = y * ((y3 + 2.0 * x) / (2.0 * y3 + x))
    return y - (y * y * y - x) / (3.0 * y * y)  # Newton
cbrt_pos = numba.njit(inline="always", **JIT)(cbrt_pos)


def hertz_series_k23(delta, delta_rate, k23, ks, c):
    """``hertz_series_scalar`` with kh^(-2/3) given (a constant of the contact, kept in the
    kernel's parameters: no fractional power per step)."""
    if delta <= 0.0:
        return 0.0
    u = min(math.sqrt(delta / k23), cbrt_pos(ks * delta))
    for _ in range(20):
        u2 = u * u
        g = u2 * u / ks + k23 * u2 - delta
        if g < 1e-12 * delta:  # g >= 0 from above: converged (or numerically at the root)
            break
        u -= g / (3.0 * u2 / ks + 2.0 * k23 * u)
    f = u * u * u + c * delta_rate
    return f if f > 0.0 else 0.0
hertz_series_k23 = numba.njit(inline="always", **JIT)(hertz_series_k23)


def hertz_series_scalar(delta, delta_rate, kh, ks, c):
    """Hertz contact in series with a linear spring ks (the structure behind it): the force F
    with delta = (F/kh)^(2/3) + F/ks.  Solved for u = F^(1/3), where it is the cubic
    g(u) = u^3/ks + kh^(-2/3) u^2 - delta = 0 (no fractional powers in the loop): g is convex
    and increasing for u > 0, so Newton from above (the smaller of the two one-spring roots)
    descends monotonically onto the root; 3-5 steps to 1e-12 of the approach."""
    return hertz_series_k23(delta, delta_rate, kh ** (-2.0 / 3.0), ks, c)
hertz_series_scalar = numba.njit(inline="always", **JIT)(hertz_series_scalar)



def linear(delta_m, delta_rate_m_s, params):
    """F = max(0, k*delta + c*d(delta)/dt) for delta > 0, else 0.

    params: ``stiffness_n_per_m`` (n,), ``damping_n_s_per_m`` (n,).  Returns N, shape (n,).
    """
    d = np.asarray(delta_m, float)
    f = params["stiffness_n_per_m"] * d + params["damping_n_s_per_m"] * np.asarray(delta_rate_m_s)
    return np.where(d > 0, np.maximum(f, 0.0), 0.0)


def hertz(delta_m, delta_rate_m_s, params):
    """Hertz: F = max(0, k_h*delta^1.5 + c*d(delta)/dt), k_h = 4/3 E* sqrt(R) (Johnson eq. 4.22).

    params: ``hertz_n_per_m1_5`` (n,), ``damping_n_s_per_m`` (n,).  Returns N, shape (n,).
    """
    d = np.asarray(delta_m, float)
    dp = np.maximum(d, 0.0)
    f = params["hertz_n_per_m1_5"] * dp**1.5 + params["damping_n_s_per_m"] * np.asarray(delta_rate_m_s)
    return np.where(d > 0, np.maximum(f, 0.0), 0.0)


def effective_modulus(e1_pa: float, nu1: float, e2_pa: float, nu2: float) -> float:
    """1/E* = (1-nu1^2)/E1 + (1-nu2^2)/E2 (Johnson eq. 4.22)."""
    return 1.0 / ((1 - nu1**2) / e1_pa + (1 - nu2**2) / e2_pa)


CIRCULAR_TYPES = ("sphere_sphere", "sphere_plane")
HERTZ_GEOMETRIES = ("elliptical", "greenwood")


def principal_curvatures(contact_type: str, r_a_m: float,
                         r_b_m: float | None) -> tuple[float, float]:
    """Relative principal curvatures (kappa_axial, kappa_around) (1/m) of the gap between the
    two surfaces, h = (kappa_axial x^2 + kappa_around y^2) / 2, x along the axis of the bore or
    cylinder (Johnson 1985 sec. 4.2(b): his A and B are half of these, A <= B).

    sphere_sphere: both 1/r1 + 1/r2 (outside contact); sphere_plane: both 1/r1; sphere_in_bore
    (sphere r1 inside a bore r2 > r1, concave): along the bore's axis 1/r1, around it 1/r1 - 1/r2;
    sphere_cylinder (sphere r1 outside a cylinder r2, both convex): along the axis 1/r1, around
    it 1/r1 + 1/r2 (r2 = 0, a line: the sphere alone, 1/r1).
    """
    k1 = 1.0 / r_a_m
    if contact_type == "sphere_plane":
        return k1, k1
    if contact_type == "sphere_sphere":
        return k1 + 1.0 / r_b_m, k1 + 1.0 / r_b_m
    if contact_type == "sphere_in_bore":
        return k1, k1 - 1.0 / r_b_m
    if contact_type == "sphere_cylinder":
        return k1, (k1 + 1.0 / r_b_m) if r_b_m else k1
    raise ValueError(contact_type)


def equivalent_radius(contact_type: str, r_a_m: float, r_b_m: float | None) -> float:
    """Equivalent radius R = (kappa_axial kappa_around)^(-1/2) of ``principal_curvatures``.

    Exact for the circular contacts: sphere_sphere R = r1 r2 / (r1 + r2), sphere_plane R = r1.
    For sphere_in_bore and sphere_cylinder it is Greenwood's (1985) approximation of the
    elliptical contact by a circular one (``HertzEllipse`` is the exact solution): at the
    verification model's r2/r1 = 1.2 it overstates the approach at a given load by 4.4 %.
    """
    if contact_type == "sphere_plane":
        return r_a_m
    if contact_type == "sphere_sphere":
        return r_a_m * r_b_m / (r_a_m + r_b_m)
    ka, kb = principal_curvatures(contact_type, r_a_m, r_b_m)
    return (ka * kb) ** -0.5


def hertz_constant(e_star_pa: float, radius_m: float) -> float:
    """k_h = 4/3 E* sqrt(R): F = k_h delta^1.5."""
    return 4.0 / 3.0 * e_star_pa * math.sqrt(radius_m)


def _k_and_d(m: float, q: float | None = None) -> tuple[float, float]:
    """(K(m), (K(m) - E(m)) / m), the complete elliptic integrals of the first and second kind of
    parameter m = e^2 = 1 - (b/a)^2 (scipy's ``ellipk(m)``/``ellipe(m)`` convention: m is the
    square of the tables' modulus k), by the arithmetic-geometric mean (DLMF 19.8.1, 19.8.6):
    a0 = 1, b0 = sqrt(1 - m), c0^2 = m; K = pi / (2 a_N), K - E = K sum_n 2^(n-1) c_n^2, with
    c_{n+1} = c_n^2 / (2 (a_n + b_n)) so that no difference of near-equal numbers is taken
    (K - E from K and E would lose its digits as m -> 0, a near-circle).  Pure Python, ~5
    iterations: no scipy import on the run path.  At m = 0: (pi/2, pi/4).  ``q`` = 1 - m when
    known more precisely than from m (m -> 1)."""
    q = 1.0 - m if q is None else q
    a, b = 1.0, math.sqrt(q)
    g = 1.0 / (2.0 * (a + b))  # c_1 = m g
    total = 0.5  # sum_n 2^(n-1) c_n^2 / m, the n = 0 term
    weight = 1.0
    for _ in range(60):
        c2_over_m = m * g * g  # c_n^2 / m
        total += weight * c2_over_m
        a, b = 0.5 * (a + b), math.sqrt(a * b)
        if c2_over_m * m <= 1e-34 * a * a:  # c_n below 1e-17 a: converged (quadratically)
            break
        g = m * g * g / (2.0 * (a + b))  # c_{n+1} = c_n^2 / (2 (a_n + b_n)), over m
        weight *= 2.0
    kk = math.pi / (2.0 * a)
    return kk, kk * total


@functools.lru_cache(maxsize=256)
def ellipse_parameter(curvature_ratio: float) -> float:
    """The parameter m = e^2 = 1 - (b/a)^2 of the Hertz contact ellipse whose principal relative
    curvatures have the ratio ``curvature_ratio`` = kappa_large / kappa_small >= 1.

    Solves B/A = ((a/b)^2 E - K) / (K - E) (Johnson 1985 sec. 4.2(b); with E = K - m D,
    D = (K - E)/m: B/A = (K - D) / ((1 - m) D), free of cancellation, increasing in m) for m by
    bisection in s = ln(m / (1 - m)) to the resolution of a double, so that both m -> 0 and
    b/a -> 0 keep their digits.  Ratio 1 (a circle): m = 0.
    """
    if not curvature_ratio >= 1.0:
        raise ValueError(f"curvature ratio {curvature_ratio!r}: expected >= 1")
    if curvature_ratio - 1.0 <= 1e-12:  # a circle to 1e-12: the solution differs by O(1e-24)
        return 0.0

    def ratio(s):
        m, q = 1.0 / (1.0 + math.exp(-s)), 1.0 / (1.0 + math.exp(s))
        kk, d = _k_and_d(m, q)
        return (kk - d) / (q * d)

    lo, hi = -40.0, 200.0  # m from 4e-18 (ratio 1 + 3e-18) to b/a = 4e-44
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if ratio(mid) < curvature_ratio:
            lo = mid
        else:
            hi = mid
    return 1.0 / (1.0 + math.exp(-lo))


@dataclass(frozen=True)
class HertzEllipse:
    """Exact Hertz (1882) point contact of two elastic bodies whose gap is
    h = (kappa_small x^2 + kappa_large y^2) / 2: an elliptical contact with semi-axes a >= b,
    a along x (the direction of the smaller relative curvature), pressure
    p = p0 sqrt(1 - x^2/a^2 - y^2/b^2).  Johnson, Contact Mechanics (1985) sec. 4.2(b) with
    A = kappa_small / 2, B = kappa_large / 2, e^2 = m = 1 - (b/a)^2, K = K(m), E = E(m):

        a^3 = 3 F (K - E) / (pi kappa_small E* m),  b = a sqrt(1 - m),  p0 = 3 F / (2 pi a b),
        delta = kappa_small m K a^2 / (2 (K - E)),
        F = k_h delta^1.5,  k_h = (2 pi / 3) E* sqrt(2 (K - E) / (kappa_small m)) / K^1.5.

    The power 1.5 is exact; only the coefficient differs from the circular 4/3 E* sqrt(R).
    For m -> 0 ((K - E)/m -> pi/4, K -> pi/2) it is the circular contact of radius 1/kappa.
    Build it with ``hertz_ellipse``.  Units: SI (m, N, Pa).
    """

    e_star_pa: float
    kappa_small_per_m: float
    kappa_large_per_m: float
    m: float

    @property
    def axis_ratio(self) -> float:
        """b / a (<= 1)."""
        return math.sqrt(1.0 - self.m)

    def _shape(self) -> tuple[float, float]:
        """(K, (K - E)/m): the circle's (pi/2, pi/4) at m = 0."""
        return _k_and_d(self.m)

    @property
    def hertz_n_per_m1_5(self) -> float:
        """k_h of F = k_h delta^1.5 (N/m^1.5)."""
        kk, d = self._shape()
        return (2.0 * math.pi / 3.0 * self.e_star_pa
                * math.sqrt(2.0 * d / self.kappa_small_per_m) / kk**1.5)

    def semi_axes_m(self, load_n: float) -> tuple[float, float]:
        """(a, b) (m) at the normal load F (N): a along the smaller curvature."""
        _, d = self._shape()
        a = (3.0 * load_n * d / (math.pi * self.kappa_small_per_m * self.e_star_pa)) ** (1.0 / 3.0)
        return a, a * self.axis_ratio

    def approach_m(self, load_n: float) -> float:
        """delta (m): the bodies' approach at the normal load F (N)."""
        kk, d = self._shape()
        a, _ = self.semi_axes_m(load_n)
        return self.kappa_small_per_m * kk * a * a / (2.0 * d)

    def peak_pressure_pa(self, load_n: float) -> float:
        """p0 = 3 F / (2 pi a b) (Pa)."""
        a, b = self.semi_axes_m(load_n)
        return 3.0 * load_n / (2.0 * math.pi * a * b)

    def tangential_compliance_m_per_n(self, load_n: float, g1_pa: float, nu1: float,
                                      g2_pa: float, nu2: float) -> tuple[float, float]:
        """Mindlin's (1949) initial tangential compliance (m/N) of the stuck ellipse, for a
        tangential force along a (the major axis) and along b: the traction
        q = Q / (2 pi a b) (1 - x^2/a^2 - y^2/b^2)^(-1/2) moves the whole ellipse rigidly by
        (Cerruti's surface displacements, Johnson 1985 ch. 3, integrated in polar coordinates
        about the ellipse's centre; the uniform motion is Mindlin's result)

            delta_a = Q / (2 pi a) sum_i [K - nu_i (E - (1 - m) K) / m] / G_i,
            delta_b = Q / (2 pi a) sum_i [K - nu_i (K - E) / m] / G_i.

        The circle (m = 0): Q (2 - nu) / (8 G a) per body, i.e. k_t = 8 G* a (Johnson eq. 7.40).
        """
        kk, d = self._shape()
        d_major = kk - d  # (E - (1 - m) K) / m = K - (K - E) / m
        a, _ = self.semi_axes_m(load_n)
        s_major = (kk - nu1 * d_major) / g1_pa + (kk - nu2 * d_major) / g2_pa
        s_minor = (kk - nu1 * d) / g1_pa + (kk - nu2 * d) / g2_pa
        return s_major / (2.0 * math.pi * a), s_minor / (2.0 * math.pi * a)


def effective_shear_modulus(e1_pa: float, nu1: float, e2_pa: float, nu2: float) -> float:
    """1/G* = (2-nu1)/G1 + (2-nu2)/G2 with G = E / (2 (1 + nu)) (Johnson eq. 7.40)."""
    g1, g2 = e1_pa / (2 * (1 + nu1)), e2_pa / (2 * (1 + nu2))
    return 1.0 / ((2 - nu1) / g1 + (2 - nu2) / g2)


def mindlin_coefficient(e_star_pa: float, g_star_pa: float, radius_m: float) -> float:
    """c such that Mindlin's initial tangential stiffness k_t = 8 G* a = c N^(1/3), with the
    Hertz contact radius a = (3 N R / (4 E*))^(1/3) (Johnson eqs. 4.22, 7.40): a circle."""
    return 8.0 * g_star_pa * (3.0 * radius_m / (4.0 * e_star_pa)) ** (1.0 / 3.0)


def mindlin_stiffness(normal_n, e_star_pa: float, g_star_pa: float, radius_m: float):
    """k_t = 8 G* a(N) (N/m) for a normal load N (N, >= 0)."""
    return mindlin_coefficient(e_star_pa, g_star_pa, radius_m) * np.cbrt(np.maximum(normal_n, 0.0))


def contact_mindlin_coefficient(contact_type: str, r_a_m: float, r_b_m: float | None,
                                e1_pa: float, nu1: float, e2_pa: float, nu2: float,
                                geometry: str = "elliptical") -> float:
    """c of Mindlin's initial tangential stiffness k_t = c N^(1/3) (N/m) of a contact's Hertz
    patch at the normal load N, for a tangential force **along the axis** of the bore or
    cylinder (the rubbing direction of a sphere sliding in a bore: on the MS9E baseline the
    transverse rubbing velocity is 2e-5 of the axial one at the collar, 6e-5 at the top and
    bottom fingers, 1.3e-2 at the oblique ones).

    Circular contacts, and ``geometry = "greenwood"``: 8 G* a with Greenwood's radius
    (``mindlin_coefficient``).  ``"elliptical"``: the exact compliance of the stuck ellipse
    (``HertzEllipse.tangential_compliance_m_per_n``) along the axis, which is the ellipse's
    minor axis in a bore (kappa_axial = 1/r1 > kappa_around) and its major axis on a cylinder.
    Across the axis the exact stiffness differs: in the verification bore (r2/r1 = 1.2, b/a =
    0.31) it is 9 % lower, on the 9E fuel-nozzle collar (r2/r1 = 1.01, b/a = 0.055) 17 % lower,
    on the hula fingers (r2/r1 = 38, b/a = 0.98) 0.16 % lower.
    """
    e_star = effective_modulus(e1_pa, nu1, e2_pa, nu2)
    if _circular(contact_type, r_a_m, r_b_m, geometry):
        return mindlin_coefficient(e_star, effective_shear_modulus(e1_pa, nu1, e2_pa, nu2),
                                   equivalent_radius(contact_type, r_a_m, r_b_m))
    ka, kb = principal_curvatures(contact_type, r_a_m, r_b_m)
    ell = hertz_ellipse(contact_type, r_a_m, r_b_m, e_star)
    g1, g2 = e1_pa / (2 * (1 + nu1)), e2_pa / (2 * (1 + nu2))
    along_a, along_b = ell.tangential_compliance_m_per_n(1.0, g1, nu1, g2, nu2)
    return 1.0 / (along_a if ka <= kb else along_b)


def _circular(contact_type: str, r_a_m: float, r_b_m: float | None, geometry: str) -> bool:
    """Whether the contact is solved as a circle of Greenwood's radius (exact when the two
    principal curvatures are equal)."""
    if geometry not in HERTZ_GEOMETRIES:
        raise ValueError(f"hertz geometry {geometry!r}: expected one of {HERTZ_GEOMETRIES}")
    if contact_type in CIRCULAR_TYPES or geometry == "greenwood":
        return True
    ka, kb = principal_curvatures(contact_type, r_a_m, r_b_m)
    return ka == kb


def hertz_ellipse(contact_type: str, r_a_m: float, r_b_m: float | None,
                  e_star_pa: float) -> HertzEllipse:
    """The exact ``HertzEllipse`` of a contact of the given type (``principal_curvatures``)."""
    ka, kb = principal_curvatures(contact_type, r_a_m, r_b_m)
    lo, hi = min(ka, kb), max(ka, kb)
    return HertzEllipse(e_star_pa, lo, hi, ellipse_parameter(hi / lo))


def hertz_coefficient(contact_type: str, r_a_m: float, r_b_m: float | None, e_star_pa: float,
                      geometry: str = "elliptical") -> float:
    """k_h (N/m^1.5) of F = k_h delta^1.5 for a contact of the given type.

    Circular contacts (sphere_sphere, sphere_plane): 4/3 E* sqrt(R) (Johnson eq. 4.22), whatever
    ``geometry``.  sphere_in_bore, sphere_cylinder: ``"elliptical"`` the exact solution
    (``HertzEllipse``), ``"greenwood"`` 4/3 E* sqrt(R), Greenwood's R = (kappa_1 kappa_2)^(-1/2).
    """
    if _circular(contact_type, r_a_m, r_b_m, geometry):
        return hertz_constant(e_star_pa, equivalent_radius(contact_type, r_a_m, r_b_m))
    return hertz_ellipse(contact_type, r_a_m, r_b_m, e_star_pa).hertz_n_per_m1_5


def preload_interference(law: str, preload_n: float, k: float) -> float:
    """Indentation at which the law gives ``preload_n`` (static): linear P/k, Hertz (P/k_h)^(2/3)."""
    if preload_n <= 0:
        return 0.0
    if law == "linear":
        return preload_n / k
    if law == "hertz":
        return (preload_n / k) ** (2.0 / 3.0)
    raise ValueError(law)
