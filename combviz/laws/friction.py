"""Tangential friction laws.

Conventions: ``v_rub`` is the relative tangential velocity of body a's contact point with
respect to body b's (m/s), the force returned acts on body a (its opposite on body b).
The contact state is (n, 4): the elastic stick displacement z (3, world frame) and a stick flag.

Bristle (elasto-plastic stick spring): a tangential spring of stiffness k_t carries the
friction force while |k_t z| stays below the limit (mu_s N while stuck, mu_k N once sliding);
beyond it the spring slides, keeping |k_t z| = mu_k N. The slip velocity is the true sliding
rate v_rub - dz/dt; with the contact stuck it is zero although v_rub is not.
(Dahl 1968; Haessig & Friedland 1991 "reset integrator" model; see physics-notes: stable to
dt = 2e-4 s at micron scale where regularized Coulomb needs dt < 1e-5 s.)

Anisotropic bristle (``bristle_aniso_scalar``, ``implicit_bristle_aniso``): the stick spring's
stiffness is K = k_a e_a e_a^T + k_p e_p e_p^T in the tangent plane (e_a a body-fixed axis
projected into it, e_p = n x e_a: e.g. a clip finger's axial and circumferential rates, each in
series with its Mindlin contact); the friction limit stays isotropic, |f| <= mu N, and a sliding
contact returns radially in force space.  k_a = k_p is the isotropic law.

Regularized Coulomb: F = -mu_k N tanh(|v|/v_eps) v/|v|; slip velocity = v_rub.

Explicit and implicit evaluation.  ``bristle_explicit`` and ``coulomb_explicit`` (the functions
``bristle_scalar``, ``coulomb_scalar``) take the force from the state at the start of the step:
each contact on its own, but the stick spring is then stable only while dt sqrt(k_t/m) < 2, and
its error against rigid Coulomb friction grows like sqrt(k_system/k_t).  The implicit laws
(``implicit_friction``) take the force from the velocity at the END of the step, v+ = v + dt W
(f - f_old), W the contact's tangential inverse mass from the bodies' mobility; the engine
(``engine.kernel.friction_solve``) solves all contacts (and joint break-away friction) together:

- ``bristle``: f = -k_t (z + theta dt v+) - c v+ while |f| <= mu_s N (mu_k N once sliding),
  else mu_k N along the trial force with the spring slid to |k_t z| = mu_k N; theta = 0 while
  the stick mode is resolved (dt sqrt(k_t W) <= 1: the explicit law's answer, no numerical
  damping), rising to 1 (implicit) above: no stability limit, so k_t is the contact's real
  (e.g. Mindlin) tangential stiffness.  The elastic-plastic (Jenkins) element.
- ``stiction``: the k_t -> infinity limit, rigid Coulomb friction: while stuck v+ = -z/dt (the
  contact returns to its stick anchor, z the displacement from it), else mu_k N; the anchor moves
  with a sliding contact.
- ``coulomb``: tanh-regularized Coulomb, implicit in v+ (per contact a scalar equation along the
  force that would stop the contact, solved by safeguarded Newton), so it is stable at any
  v_eps.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from combviz.laws._jit import JIT

# The per-contact laws the kernel inlines are compiled by assignment after each definition,
# not by a decorator: the same compiled function, and mutmut (which skips decorated functions)
# can mutate them (docs/mutation.md; the mutation run disables numba).


def in_tangent_plane(zx, zy, zz, nx, ny, nz):
    """The stick displacement z turned into the plane normal to n, its length kept (the normal
    turns a little as the bodies move)."""
    zn = zx * nx + zy * ny + zz * nz
    z2 = zx * zx + zy * zy + zz * zz
    px, py, pz = zx - zn * nx, zy - zn * ny, zz - zn * nz
    p2 = px * px + py * py + pz * pz
    if p2 > 0.0:
        s = math.sqrt(z2 / p2)
        px, py, pz = px * s, py * s, pz * s
    return px, py, pz
in_tangent_plane = numba.njit(inline="always", **JIT)(in_tangent_plane)


def bristle_scalar(zx, zy, zz, stick, vx, vy, vz, nx, ny, nz, fn, mu_s, mu_k, kt, ct, dt):
    """One step of the bristle law for one contact; returns
    (fx, fy, fz, zx, zy, zz, stick, sx, sy, sz) with s the slip velocity."""
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, vx, vy, vz
    px, py, pz = in_tangent_plane(zx, zy, zz, nx, ny, nz)
    tx, ty, tz = px + vx * dt, py + vy * dt, pz + vz * dt
    tmag = math.sqrt(tx * tx + ty * ty + tz * tz)
    limit = (mu_s if stick > 0.5 else mu_k) * fn
    if kt * tmag <= limit:
        fx, fy, fz = -kt * tx - ct * vx, -kt * ty - ct * vy, -kt * tz - ct * vz
        fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
        if fmag > limit and fmag > 0.0:
            r = limit / fmag
            fx, fy, fz = fx * r, fy * r, fz * r
        return fx, fy, fz, tx, ty, tz, 1.0, 0.0, 0.0, 0.0
    r = mu_k * fn / (kt * tmag)
    nzx, nzy, nzz = tx * r, ty * r, tz * r
    sx = vx - (nzx - px) / dt
    sy = vy - (nzy - py) / dt
    sz = vz - (nzz - pz) / dt
    return -kt * nzx, -kt * nzy, -kt * nzz, nzx, nzy, nzz, 0.0, sx, sy, sz
bristle_scalar = numba.njit(inline="always", **JIT)(bristle_scalar)


def aniso_axes(ax, ay, az, nx, ny, nz):
    """The anisotropic stick spring's principal directions in the plane normal to n: e_a, the
    body-fixed axis a projected into the plane (unit), and e_p = n x e_a.  An axis along n (no
    projection) gives e_a = 0: the caller takes the spring as isotropic."""
    an = ax * nx + ay * ny + az * nz
    px, py, pz = ax - an * nx, ay - an * ny, az - an * nz
    m = math.sqrt(px * px + py * py + pz * pz)
    if m <= 1e-12:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    px, py, pz = px / m, py / m, pz / m
    return px, py, pz, ny * pz - nz * py, nz * px - nx * pz, nx * py - ny * px
aniso_axes = numba.njit(inline="always", **JIT)(aniso_axes)


def aniso_apply(eax, eay, eaz, epx, epy, epz, ka, kp, tx, ty, tz):
    """K t for the tangent-plane stiffness K = k_a e_a e_a^T + k_p e_p e_p^T (N/m x m = N; with
    1/k_a, 1/k_p it is the compliance K^-1).  e_a = 0 (no axis): K = k_a I."""
    if eax == 0.0 and eay == 0.0 and eaz == 0.0:
        return ka * tx, ka * ty, ka * tz
    ca = ka * (eax * tx + eay * ty + eaz * tz)
    cp = kp * (epx * tx + epy * ty + epz * tz)
    return ca * eax + cp * epx, ca * eay + cp * epy, ca * eaz + cp * epz
aniso_apply = numba.njit(inline="always", **JIT)(aniso_apply)


def bristle_aniso_scalar(zx, zy, zz, stick, vx, vy, vz, nx, ny, nz, fn, mu_s, mu_k, ka, kp,
                         ax, ay, az, ct, dt):
    """One step of the bristle law with an anisotropic stick spring: stiffness k_a (N/m) along
    the axis a (world, projected into the tangent plane: e_a) and k_p along e_p = n x e_a,
    f = -K (z + v dt) - c v while |K (z + v dt)| <= mu N (|f| <= mu N: an isotropic friction
    limit).  Sliding: radial return in force space, f = mu_k N K t/|K t| (the trial force's
    direction kept) with the spring slid to z = K^-1 (-f) = t mu_k N/|K t|, i.e. the trial
    displacement scaled back (for k_a = k_p the isotropic law exactly; the closest-point return
    in the energy norm, the alternative, turns f towards the stiff axis).
    Returns (fx, fy, fz, zx, zy, zz, stick, sx, sy, sz) as ``bristle_scalar``."""
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, vx, vy, vz
    eax, eay, eaz, epx, epy, epz = aniso_axes(ax, ay, az, nx, ny, nz)
    return bristle_aniso_e(zx, zy, zz, stick, vx, vy, vz, nx, ny, nz, fn, mu_s, mu_k, ka, kp,
                           eax, eay, eaz, epx, epy, epz, ct, dt)
bristle_aniso_scalar = numba.njit(inline="always", **JIT)(bristle_aniso_scalar)


def bristle_aniso_e(zx, zy, zz, stick, vx, vy, vz, nx, ny, nz, fn, mu_s, mu_k, ka, kp,
                    eax, eay, eaz, epx, epy, epz, ct, dt):
    """``bristle_aniso_scalar`` with its principal directions e_a, e_p (``aniso_axes``) given."""
    if fn <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, vx, vy, vz
    px, py, pz = in_tangent_plane(zx, zy, zz, nx, ny, nz)
    tx, ty, tz = px + vx * dt, py + vy * dt, pz + vz * dt
    kx, ky, kz = aniso_apply(eax, eay, eaz, epx, epy, epz, ka, kp, tx, ty, tz)
    kmag = math.sqrt(kx * kx + ky * ky + kz * kz)
    limit = (mu_s if stick > 0.5 else mu_k) * fn
    if kmag <= limit:
        fx, fy, fz = -kx - ct * vx, -ky - ct * vy, -kz - ct * vz
        fmag = math.sqrt(fx * fx + fy * fy + fz * fz)
        if fmag > limit and fmag > 0.0:
            r = limit / fmag
            fx, fy, fz = fx * r, fy * r, fz * r
        return fx, fy, fz, tx, ty, tz, 1.0, 0.0, 0.0, 0.0
    r = mu_k * fn / kmag
    nzx, nzy, nzz = tx * r, ty * r, tz * r
    sx = vx - (nzx - px) / dt
    sy = vy - (nzy - py) / dt
    sz = vz - (nzz - pz) / dt
    return -kx * r, -ky * r, -kz * r, nzx, nzy, nzz, 0.0, sx, sy, sz
bristle_aniso_e = numba.njit(inline="always", **JIT)(bristle_aniso_e)


def coulomb_scalar(vx, vy, vz, fn, mu_k, v_eps):
    """Regularized Coulomb; returns (fx, fy, fz)."""
    v = math.sqrt(vx * vx + vy * vy + vz * vz)
    if fn <= 0.0 or v == 0.0:
        return 0.0, 0.0, 0.0
    f = mu_k * fn * math.tanh(v / v_eps) / v
    return -f * vx, -f * vy, -f * vz
coulomb_scalar = numba.njit(inline="always", **JIT)(coulomb_scalar)


def _solve2(a11, a12, a21, a22, b1, b2):
    det = a11 * a22 - a12 * a21
    if det == 0.0:
        return 0.0, 0.0
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det
_solve2 = numba.njit(inline="always", **JIT)(_solve2)


def stick_theta(kt, dt, w11, w22):
    """How implicitly the bristle's stick spring is taken, f = -k_t (z + theta dt v+): 0 while
    the stick mode is resolved (omega_t dt = dt sqrt(k_t W) <= 1), else 1 - 1/(omega_t dt)^2:
    stable for any k_t (theta >= (1 - 4/(omega_t dt)^2)/2) and the rigid law's backward Euler
    as k_t -> infinity."""
    om2 = kt * dt * dt * (w11 + w22)
    return 0.0 if om2 <= 1.0 else 1.0 - 1.0 / om2
stick_theta = numba.njit(inline="always", **JIT)(stick_theta)


def stick_theta2(k11, k12, k22, dt, w11, w12, w21, w22):
    """``stick_theta`` for an anisotropic spring K (2x2, symmetric) against the inverse mass W:
    omega_t^2 dt^2 = dt^2 trace(K W) (for K = k_t I: k_t dt^2 (w11 + w22), the isotropic case;
    an upper bound of the stiffest stick mode's)."""
    om2 = dt * dt * (k11 * w11 + k12 * (w21 + w12) + k22 * w22)
    return 0.0 if om2 <= 1.0 else 1.0 - 1.0 / om2
stick_theta2 = numba.njit(inline="always", **JIT)(stick_theta2)


def aniso_matrix(ka, kp, c1, c2):
    """(K11, K12, K22) of K = k_a e_a e_a^T + k_p e_p e_p^T in a tangent basis (t1, t2 = n x t1)
    in which e_a = (c1, c2) (unit) and so e_p = n x e_a = (-c2, c1)."""
    return ka * c1 * c1 + kp * c2 * c2, (ka - kp) * c1 * c2, ka * c2 * c2 + kp * c1 * c1
aniso_matrix = numba.njit(inline="always", **JIT)(aniso_matrix)


def implicit_bristle_aniso(z1, z2, v1, v2, f1o, f2o, w11, w12, w21, w22, fn, mu_s, mu_k,
                           k11, k12, k22, ct, stuck, dt):
    """``implicit_friction``'s bristle branch with an anisotropic stick spring K (2x2 in the
    contact's tangent basis, ``aniso_matrix``): f = -K (z + theta dt v+) - c v+, i.e.
    (I + A dt W) f = -K z - A (v - dt W f_old) with A = theta dt K + c I, theta =
    ``stick_theta2``.  Friction limit isotropic, |f| <= mu N; beyond it radial return in force
    space (kinetic friction along the trial force).  Returns (f1, f2, slid)."""
    th = stick_theta2(k11, k12, k22, dt, w11, w12, w21, w22)
    a11, a12, a22 = th * dt * k11 + ct, th * dt * k12, th * dt * k22 + ct
    wf1 = w11 * f1o + w12 * f2o
    wf2 = w21 * f1o + w22 * f2o
    u1, u2 = v1 - dt * wf1, v2 - dt * wf2
    # M = I + A dt W
    m11 = 1.0 + dt * (a11 * w11 + a12 * w21)
    m12 = dt * (a11 * w12 + a12 * w22)
    m21 = dt * (a12 * w11 + a22 * w21)
    m22 = 1.0 + dt * (a12 * w12 + a22 * w22)
    f1, f2 = _solve2(m11, m12, m21, m22, -(k11 * z1 + k12 * z2) - (a11 * u1 + a12 * u2),
                     -(k12 * z1 + k22 * z2) - (a12 * u1 + a22 * u2))
    limit = (mu_s if stuck else mu_k) * fn
    m = math.sqrt(f1 * f1 + f2 * f2)
    if m > limit:
        return f1 * mu_k * fn / m, f2 * mu_k * fn / m, 1.0
    return f1, f2, 0.0
implicit_bristle_aniso = numba.njit(inline="always", **JIT)(implicit_bristle_aniso)


def implicit_friction(coulomb, rigid, z1, z2, v1, v2, f1o, f2o, w11, w12, w21, w22, fn, mu_s, mu_k,
                      kt, ct, v_eps, stuck, dt):
    """One contact's implicit friction force in its tangent basis (t1, t2).

    v = (v1, v2): the contact's relative velocity at the end of the step with its present force
    f_old = (f1o, f2o); W (2x2): its tangential inverse mass, so v+ = v + dt W (f - f_old).
    z: the stick displacement at the start of the step; stuck: it was stuck (limit mu_s N, else
    mu_k N).  coulomb: the regularized law; rigid: stiction (k_t infinite), else the bristle
    spring k_t with damping ct.  Returns (f1, f2, slid)."""
    # the rigid branch is the bristle's k_t -> infinity limit written without k_t
    muk = mu_k * fn
    wf1 = w11 * f1o + w12 * f2o
    wf2 = w21 * f1o + w22 * f2o
    reg = 1e-9 * (w11 + w22) * dt  # a direction the bodies cannot move in carries no friction
    if coulomb:
        # implicit in v+: f = -mu_k N tanh(|v+|/v_eps) v+/|v+|.  With the force that would stop
        # the contact, f_s = f_old - (dt W)^-1 v, v+ = dt W (f - f_s): f lies along f_s,
        # f = lam f_s/|f_s| with lam = mu_k N tanh(dt w (|f_s| - lam)/v_eps) (w = W along f_s),
        # a scalar equation with one root in [0, min(|f_s|, mu_k N)]: safeguarded Newton
        fs1, fs2 = _solve2(reg + dt * w11, dt * w12, dt * w21, reg + dt * w22, -v1 + dt * wf1,
                           -v2 + dt * wf2)
        g = math.sqrt(fs1 * fs1 + fs2 * fs2)
        if g == 0.0 or muk <= 0.0:
            return 0.0, 0.0, 0.0
        d1, d2 = fs1 / g, fs2 / g
        c = dt * (d1 * (w11 * d1 + w12 * d2) + d2 * (w21 * d1 + w22 * d2)) / v_eps
        lo, hi = 0.0, min(g, muk)
        lam = hi
        for _ in range(60):
            th = math.tanh(c * (g - lam))
            res = lam - muk * th
            if res > 0.0:
                hi = lam
            else:
                lo = lam
            if hi - lo <= 1e-12 * muk:
                break
            step = res / (1.0 + muk * c * (1.0 - th * th))
            lam_n = lam - step
            lam = lam_n if lo < lam_n < hi else 0.5 * (lo + hi)
        return lam * d1, lam * d2, 0.0
    if rigid:
        # v+ = -z/dt (back to the anchor): dt W (f - f_old) = -z/dt - v
        f1, f2 = _solve2(reg + dt * w11, dt * w12, dt * w21, reg + dt * w22,
                         -z1 / dt - v1 + dt * wf1, -z2 / dt - v2 + dt * wf2)
    else:
        # f = -k_t (z + theta dt v+) - c v+: (I + a dt W) f = -k_t z - a (v - dt W f_old),
        # a = theta k_t dt + c.  theta = 0 (the spring at the start of the step, as PyBullet's
        # symplectic Euler takes every spring: no numerical damping) while the stick mode's
        # omega_t dt = dt sqrt(k_t W) <= 1; above, rising to 1 (stick_theta): stable at any
        # k_t (a fully implicit spring, theta = 1, damps a resolved stick mode by omega_t dt / 2
        # of critical: measured 3-8 % off the elastic-plastic amplitude at the combustor's k_t)
        a = stick_theta(kt, dt, w11, w22) * kt * dt + ct
        f1, f2 = _solve2(1.0 + a * dt * w11, a * dt * w12, a * dt * w21, 1.0 + a * dt * w22,
                         -kt * z1 - a * (v1 - dt * wf1), -kt * z2 - a * (v2 - dt * wf2))
    limit = (mu_s if stuck else mu_k) * fn
    m = math.sqrt(f1 * f1 + f2 * f2)
    if m > limit:  # slides: kinetic friction along the trial force (a projection on the cone)
        return f1 * muk / m, f2 * muk / m, 1.0
    return f1, f2, 0.0
implicit_friction = numba.njit(inline="always", **JIT)(implicit_friction)


def bristle(normal_n, v_rub, normal, state, dt_s, params):
    """Vectorized bristle law over n contacts.

    normal_n (n,) N; v_rub (n, 3) m/s; normal (n, 3) unit; state (n, 4); dt_s s; params with
    ``mu_static``, ``mu_kinetic``, ``stiffness_n_per_m``, ``damping_n_s_per_m`` (each (n,));
    optionally ``stiffness_perp_n_per_m`` (n,) and ``axis`` (n, 3, world): an anisotropic stick
    spring, ``stiffness_n_per_m`` along the axis projected into the tangent plane and
    ``stiffness_perp_n_per_m`` across it (``bristle_aniso_scalar``).
    Returns (force (n,3) N on body a, v_slip (n,3) m/s, new state (n,4)).
    """
    n = len(normal_n)
    f = np.zeros((n, 3))
    s = np.zeros((n, 3))
    st = np.zeros((n, 4))
    kperp = params.get("stiffness_perp_n_per_m")
    for i in range(n):
        if kperp is not None:
            out = bristle_aniso_scalar(
                *state[i, :3], state[i, 3], *v_rub[i], *normal[i], normal_n[i],
                params["mu_static"][i], params["mu_kinetic"][i], params["stiffness_n_per_m"][i],
                kperp[i], *params["axis"][i], params["damping_n_s_per_m"][i], dt_s,
            )
        else:
            out = bristle_scalar(
                *state[i, :3], state[i, 3], *v_rub[i], *normal[i], normal_n[i],
                params["mu_static"][i], params["mu_kinetic"][i], params["stiffness_n_per_m"][i],
                params["damping_n_s_per_m"][i], dt_s,
            )
        f[i] = out[0:3]
        st[i, :3] = out[3:6]
        st[i, 3] = out[6]
        s[i] = out[7:10]
    return f, s, st


def coulomb(normal_n, v_rub, normal, state, dt_s, params):
    """Vectorized regularized Coulomb: F = -mu_k N tanh(|v|/v_eps) v/|v|; v_slip = v_rub."""
    v = np.asarray(v_rub, float)
    speed = np.linalg.norm(v, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mag = params["mu_kinetic"] * np.maximum(normal_n, 0) * np.tanh(speed / params["v_eps_m_s"])
        f = -np.where(speed[:, None] > 0, v * (mag / speed)[:, None], 0.0)
    return f, v.copy(), np.asarray(state, float).copy()


def frictionless(normal_n, v_rub, normal, state, dt_s, params):
    """No tangential force; v_slip = v_rub."""
    v = np.asarray(v_rub, float)
    return np.zeros_like(v), v.copy(), np.asarray(state, float).copy()
