"""The compiled per-step kernel: contact geometry from body poses, normal and friction forces,
spring elements, loads and accelerometers, summed into one force and torque per body.

Array layouts are fixed by the column constants below (shared with ``engine.world``).
Body slot 0 is the ground (identity pose, at rest). Body states are (nb, 13): COM position,
quaternion xyzw of the COM-principal frame, linear and angular velocity (world).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from combviz.laws._jit import KERNEL_JIT as JIT
from combviz.laws.friction import (
    aniso_axes,
    aniso_matrix,
    bristle_aniso_e,
    bristle_aniso_scalar,
    bristle_scalar,
    coulomb_scalar,
    implicit_bristle_aniso,
    implicit_friction,
    in_tangent_plane,
    stick_theta,
    stick_theta2,
)
from combviz.laws.normal import cbrt_pos, hertz_scalar, hertz_series_k23, linear_scalar

# contact types
SPHERE_SPHERE, SPHERE_PLANE, SPHERE_IN_BORE, SPHERE_CYLINDER = 0, 1, 2, 3
# contact float params (cp)
CP_CA, CP_RA, CP_B1, CP_B2, CP_RB, CP_HALF, CP_OFFSET = 0, 3, 4, 7, 10, 11, 12
CP_KN, CP_CN, CP_MUS, CP_MUK, CP_KT, CP_CT, CP_VEPS = 13, 14, 15, 16, 17, 18, 19
# Mindlin stick stiffness k_t = CP_KTM N^(1/3) (0: fixed CP_KT), in series with CP_KTS (0: rigid)
CP_KTM, CP_KTS = 20, 21
# Hertz in series with a linear spring (the structure behind the contact; 0: rigid)
CP_KNS = 22
# anisotropic stick spring (CP_KTP > 0): CP_KTS the series stiffness along the axis CP_TAX (3,
# body a's frame) projected into the tangent plane, CP_KTP across it, each in series with
# Mindlin (CP_KTM); CP_KTP = 0: isotropic (CP_KTS in every tangential direction)
CP_KTP, CP_TAX = 23, 24
# kh^(-2/3) of a Hertz-in-series contact (CP_KNS > 0), kept so that the step takes no power
CP_K23 = 27
NCP = 28
# contact int params (ci)
CI_TYPE, CI_A, CI_B, CI_NLAW, CI_FLAW = 0, 1, 2, 3, 4
NCI = 5
# per-step contact outputs (co)
CO_DELTA, CO_DRATE, CO_N, CO_P, CO_V, CO_FN, CO_FT, CO_S, CO_POW = 0, 1, 2, 5, 8, 11, 12, 15, 18
CO_PA, CO_PB = 19, 22
# the anisotropic stick spring's axis (world), written by contact_geometry (unfused path only)
CO_AX = 25
NCO = 28
# window accumulators (acc)
AC_FN, AC_V, AC_S, AC_FNV, AC_FNS, AC_POW, AC_DELTA, AC_N = 0, 1, 2, 3, 4, 5, 6, 7
# AC_SLIP: the loaded steps with gross slip (slip speed > 0: the friction force at its limit, the
# stick spring sliding); AC_SLIP / AC_N is the share of the window spent slipping
AC_SLIP = 8
NAC = 9
# springs
SP_PA, SP_PB, SP_K, SP_C, SP_L0, SP_PRE, SP_AX = 0, 3, 6, 9, 12, 13, 14  # SP_AX: 9 values
# bushing rotational stiffness and damping about its three axes (N m/rad, N m s/rad), and the
# assembly relative orientation C0 = R_a0^T R_b0 of the two bodies' local frames (9 values, rows)
SP_KR, SP_CR, SP_C0 = 23, 26, 29
NSP = 38
SI_KIND, SI_A, SI_B = 0, 1, 2
# loads
MAXH = 8
LP_PT, LP_DIR, LP_STATIC, LP_SCALE, LP_H = 0, 3, 6, 7, 8
NLP = 8 + 3 * MAXH
LI_BODY, LI_KIND, LI_FRAME, LI_NH, LI_CSV, LI_RAMP = 0, 1, 2, 3, 4, 5
NLI = 6
# status codes
ST_OK, ST_NAN, ST_PENETRATION, ST_SPEED = 0, 1, 2, 3
# friction law codes (registry): explicit laws evaluated per contact from the state at the start
# of the step; the others are solved together in ``friction_solve`` (implicit, effective masses)
FL_NONE, FL_BRISTLE_EXPLICIT, FL_COULOMB_EXPLICIT, FL_BRISTLE, FL_COULOMB, FL_STICTION = range(6)
# friction solve, per-contact work (cw): tangent basis t1, t2, contact point, unit-force wrenches
# g (force, moment about the COM) on a and b along t1 and t2, the 2x2 tangential inverse mass W,
# the friction force (world, warm start), normal load, stick stiffness, stick displacement z
# (t1, t2) at the start of the step, rubbing velocity as read, active flag, force in (t1, t2),
# indentation, normal, velocity after the step, slip velocity, friction power, indentation rate,
# whether it slid, the normal and point the geometry below was computed at, whether it is
# valid (0: recompute), the warm-start force (t1, t2), whether the contact loop settled it this
# step (the resolved-spring fast path, ``_resolved_bristle``, or an open contact), then the
# velocity responses of a's and b's groups to the unit forces (4 x maxr).
# The columns the contact loop reads for the fast path come first (NC, PC, CACHED, FAST; T1, T2,
# ACT; W, F: the first 3 cache lines of a row), so that a step touches 3 lines of a contact's
# row instead of 6 (the row is 112 doubles wide on the MS9E; the layout changes no result).
CW_NC, CW_PC, CW_CACHED, CW_FAST = 0, 3, 6, 7
CW_T1, CW_T2, CW_ACT, CW_FN = 8, 11, 14, 15
CW_W, CW_F, CW_KT = 16, 20, 23
CW_P, CW_Z, CW_V = 24, 27, 29
CW_FB, CW_D, CW_N, CW_DR, CW_SLID = 32, 34, 35, 38, 39
CW_VP, CW_S, CW_PW, CW_FW = 40, 43, 46, 47
# an anisotropic stick spring (CW_ANI = 1): K = [[CW_KT, CW_K12], [CW_K12, CW_K22]] in (t1, t2)
CW_K12, CW_K22, CW_ANI = 49, 50, 51
CW_GA, CW_GB, CW_YW = 52, 64, 76
# the solve's geometry (unit wrenches g, their responses, W) is kept while the contact's normal
# turns less than CACHE_TURN_RAD and its point moves less than CACHE_MOVE_M from where it was
# computed: the bodies move microns, so it is recomputed rarely.  It only predicts velocities
# (to 1e-4 of the friction impulse's effect); the force's own basis follows the normal exactly
CACHE_TURN_RAD, CACHE_MOVE_M = 1e-4, 1e-5


def ncw(maxr: int) -> int:
    """Width of the per-contact solve work array for groups of at most maxr velocity rows."""
    return CW_YW + 4 * maxr


# joint DOFs (jd): spring stiffness, damping, rest position, break-away; q and dq/dt as read;
# the stick anchor; the joint torque to apply (springs + friction), the friction torque (warm
# start), whether the DOF slid in the last step and the warm-start torque
JD_K, JD_C, JD_REST, JD_BREAK, JD_Q, JD_QD, JD_ANCHOR, JD_TAU, JD_TF, JD_SLID, JD_TW = range(11)
NJD = 11
# solver scalars in sc: maximum sweeps, tolerance (force change over the friction limit), and the
# sweeps the last solve used (an output)
SC_SWEEPS, SC_TOL, SC_USED = 12, 13, 14
NSC = 15


@numba.njit(**JIT)
def rotations(bs, rot):
    """Fill rot (nb, 3, 3) from the quaternions (x, y, z, w) of bs."""
    for b in range(bs.shape[0]):
        x, y, z, w = bs[b, 3], bs[b, 4], bs[b, 5], bs[b, 6]
        rot[b, 0, 0] = 1 - 2 * (y * y + z * z)
        rot[b, 0, 1] = 2 * (x * y - z * w)
        rot[b, 0, 2] = 2 * (x * z + y * w)
        rot[b, 1, 0] = 2 * (x * y + z * w)
        rot[b, 1, 1] = 1 - 2 * (x * x + z * z)
        rot[b, 1, 2] = 2 * (y * z - x * w)
        rot[b, 2, 0] = 2 * (x * z - y * w)
        rot[b, 2, 1] = 2 * (y * z + x * w)
        rot[b, 2, 2] = 1 - 2 * (x * x + y * y)


@numba.njit(inline="always", **JIT)
def _to_world(rot, bs, b, arr, i, j):
    """World position of the body-b local point arr[i, j:j+3]."""
    lx, ly, lz = arr[i, j], arr[i, j + 1], arr[i, j + 2]
    return (
        bs[b, 0] + rot[b, 0, 0] * lx + rot[b, 0, 1] * ly + rot[b, 0, 2] * lz,
        bs[b, 1] + rot[b, 1, 0] * lx + rot[b, 1, 1] * ly + rot[b, 1, 2] * lz,
        bs[b, 2] + rot[b, 2, 0] * lx + rot[b, 2, 1] * ly + rot[b, 2, 2] * lz,
    )


@numba.njit(inline="always", **JIT)
def _dir_world(rot, b, arr, i, j):
    lx, ly, lz = arr[i, j], arr[i, j + 1], arr[i, j + 2]
    return (
        rot[b, 0, 0] * lx + rot[b, 0, 1] * ly + rot[b, 0, 2] * lz,
        rot[b, 1, 0] * lx + rot[b, 1, 1] * ly + rot[b, 1, 2] * lz,
        rot[b, 2, 0] * lx + rot[b, 2, 1] * ly + rot[b, 2, 2] * lz,
    )


@numba.njit(inline="always", **JIT)
def _point_vel(bs, b, px, py, pz):
    """Velocity of the body-b-fixed point at p: v + w x (p - x)."""
    rx, ry, rz = px - bs[b, 0], py - bs[b, 1], pz - bs[b, 2]
    wx, wy, wz = bs[b, 10], bs[b, 11], bs[b, 12]
    return bs[b, 7] + wy * rz - wz * ry, bs[b, 8] + wz * rx - wx * rz, bs[b, 9] + wx * ry - wy * rx


@numba.njit(inline="always", **JIT)
def _add_wrench(w, bs, b, px, py, pz, fx, fy, fz):
    if b == 0:
        return
    rx, ry, rz = px - bs[b, 0], py - bs[b, 1], pz - bs[b, 2]
    w[b, 0] += fx
    w[b, 1] += fy
    w[b, 2] += fz
    w[b, 3] += ry * fz - rz * fy
    w[b, 4] += rz * fx - rx * fz
    w[b, 5] += rx * fy - ry * fx


@numba.njit(**JIT)
def contact_geometry(bs, rot, cp, ci, co):
    """Gap, normal (from b towards a), contact point and rubbing velocity of every contact.

    Writes co[:, CO_DELTA] (indentation incl. the clearance/preload offset), CO_DRATE,
    CO_N (unit normal, force direction on a), CO_P (contact point, world), CO_V (rubbing
    velocity: tangential part of v_a(p) - v_b(p))."""
    for i in range(cp.shape[0]):
        _geometry_one(bs, rot, cp, ci, co, i)


@numba.njit(inline="always", **JIT)
def _geometry_vals(bs, rot, cp, ci, i):
    """(delta, delta_rate, n(3), p(3), v_rub(3)) of contact i."""
    a = ci[i, CI_A]
    b = ci[i, CI_B]
    cax, cay, caz = _to_world(rot, bs, a, cp, i, CP_CA)
    b1x, b1y, b1z = _to_world(rot, bs, b, cp, i, CP_B1)
    ra = cp[i, CP_RA]
    rb = cp[i, CP_RB]
    t = ci[i, CI_TYPE]
    nx = ny = nz = 0.0
    gap = 1e30
    if t == SPHERE_SPHERE:
        dx, dy, dz = cax - b1x, cay - b1y, caz - b1z
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d > 0:
            nx, ny, nz = dx / d, dy / d, dz / d
        else:
            nz = 1.0
        gap = d - ra - rb
        s = rb + 0.5 * gap  # midpoint between the two surface points
        px, py, pz = b1x + s * nx, b1y + s * ny, b1z + s * nz
    elif t == SPHERE_PLANE:
        nx, ny, nz = _dir_world(rot, b, cp, i, CP_B2)
        gap = nx * (cax - b1x) + ny * (cay - b1y) + nz * (caz - b1z) - ra
        s = ra + 0.5 * gap
        px, py, pz = cax - s * nx, cay - s * ny, caz - s * nz
    else:
        ux, uy, uz = _dir_world(rot, b, cp, i, CP_B2)
        wx, wy, wz = cax - b1x, cay - b1y, caz - b1z
        ax = wx * ux + wy * uy + wz * uz
        ex, ey, ez = wx - ax * ux, wy - ax * uy, wz - ax * uz
        rho = math.sqrt(ex * ex + ey * ey + ez * ez)
        if rho > 0:
            ex, ey, ez = ex / rho, ey / rho, ez / rho
        else:
            # centred: any radial direction; pick one perpendicular to the axis
            if abs(ux) < 0.9:
                ex, ey, ez = 1.0 - ux * ux, -ux * uy, -ux * uz
            else:
                ex, ey, ez = -uy * ux, 1.0 - uy * uy, -uy * uz
            m = math.sqrt(ex * ex + ey * ey + ez * ez)
            ex, ey, ez = ex / m, ey / m, ez / m
        half = cp[i, CP_HALF]
        inside = half <= 0.0 or abs(ax) <= half
        if t == SPHERE_IN_BORE:
            nx, ny, nz = -ex, -ey, -ez
            if inside:
                gap = rb - rho - ra
            s = rho + ra + 0.5 * (rb - rho - ra)
        else:
            nx, ny, nz = ex, ey, ez
            if inside:
                gap = rho - rb - ra
            s = rb + 0.5 * (rho - rb - ra)
        px = b1x + ax * ux + s * ex
        py = b1y + ax * uy + s * ey
        pz = b1z + ax * uz + s * ez
    vax, vay, vaz = _point_vel(bs, a, px, py, pz)
    vbx, vby, vbz = _point_vel(bs, b, px, py, pz)
    rvx, rvy, rvz = vax - vbx, vay - vby, vaz - vbz
    vn = rvx * nx + rvy * ny + rvz * nz
    return (cp[i, CP_OFFSET] - gap, -vn, nx, ny, nz, px, py, pz,
            rvx - vn * nx, rvy - vn * ny, rvz - vn * nz)


@numba.njit(inline="always", **JIT)
def _geometry_one(bs, rot, cp, ci, co, i):
    g = _geometry_vals(bs, rot, cp, ci, i)
    co[i, CO_DELTA] = g[0]
    co[i, CO_DRATE] = g[1]
    for k in range(3):
        co[i, CO_N + k] = g[2 + k]
        co[i, CO_P + k] = g[5 + k]
        co[i, CO_V + k] = g[8 + k]
    if cp[i, CP_KTP] > 0.0:
        co[i, CO_AX], co[i, CO_AX + 1], co[i, CO_AX + 2] = _dir_world(rot, ci[i, CI_A], cp, i,
                                                                      CP_TAX)


@numba.njit(**JIT)
def contact_forces(cp, ci, cs, co, dt):
    """Built-in normal and friction laws (law codes >= 0); custom laws (code < 0) are left
    for the Python layer.  Updates the friction state cs (n, 4)."""
    for i in range(cp.shape[0]):
        if ci[i, CI_NLAW] >= 0 and ci[i, CI_FLAW] >= 0:
            _forces_one(cp, ci, cs, co, i, dt)


@numba.njit(inline="always", **JIT)
def _stick_stiffness(cp, i, fn):
    """Tangential stick stiffness of contact i at normal load fn: fixed, or Mindlin 8 G* a(N)
    in series with the structure behind the contact."""
    kt = cp[i, CP_KT]
    if cp[i, CP_KTM] > 0.0 and fn > 0.0:
        kt = cp[i, CP_KTM] * cbrt_pos(fn)  # Mindlin: 8 G* a(N), a ~ N^(1/3)
        if cp[i, CP_KTS] > 0.0:
            kt = kt * cp[i, CP_KTS] / (kt + cp[i, CP_KTS])
    return kt


@numba.njit(inline="always", **JIT)
def _stick_stiffness2(cp, i, fn):
    """(k_axis, k_perp) of an anisotropic contact i (CP_KTP > 0) at normal load fn: Mindlin
    8 G* a(N) in series with CP_KTS along the axis and with CP_KTP across it."""
    km = cp[i, CP_KT]
    if cp[i, CP_KTM] > 0.0:
        km = cp[i, CP_KTM] * cbrt_pos(fn) if fn > 0.0 else 0.0
    ks, kp = cp[i, CP_KTS], cp[i, CP_KTP]
    return km * ks / (km + ks) if km > 0.0 else 0.0, km * kp / (km + kp) if km > 0.0 else 0.0


@numba.njit(inline="always", **JIT)
def _axis_world(rot, ci, cp, i):
    """The anisotropic stick spring's axis of contact i in the world (0 if isotropic)."""
    if cp[i, CP_KTP] > 0.0:
        return _dir_world(rot, ci[i, CI_A], cp, i, CP_TAX)
    return 0.0, 0.0, 0.0


@numba.njit(inline="always", **JIT)
def _forces_vals(cp, ci, cs, i, dt, d, dr, nx, ny, nz, vx, vy, vz, ax, ay, az):
    """(fn, f_t(3), v_slip(3), friction power) of contact i; updates its friction state."""
    if ci[i, CI_NLAW] == 0:
        fn = linear_scalar(d, dr, cp[i, CP_KN], cp[i, CP_CN])
    elif cp[i, CP_KNS] > 0.0:
        fn = hertz_series_k23(d, dr, cp[i, CP_K23], cp[i, CP_KNS], cp[i, CP_CN])
    else:
        fn = hertz_scalar(d, dr, cp[i, CP_KN], cp[i, CP_CN])
    fl = ci[i, CI_FLAW]
    fx = fy = fz = 0.0
    sx, sy, sz = vx, vy, vz
    if fl == FL_BRISTLE_EXPLICIT:
        if cp[i, CP_KTP] > 0.0:
            ka, kp = _stick_stiffness2(cp, i, fn)
            fx, fy, fz, z0, z1, z2, stick, sx, sy, sz = bristle_aniso_scalar(
                cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3], vx, vy, vz, nx, ny, nz, fn,
                cp[i, CP_MUS], cp[i, CP_MUK], ka, kp, ax, ay, az, cp[i, CP_CT], dt,
            )
        else:
            kt = _stick_stiffness(cp, i, fn)
            fx, fy, fz, z0, z1, z2, stick, sx, sy, sz = bristle_scalar(
                cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3], vx, vy, vz, nx, ny, nz, fn,
                cp[i, CP_MUS], cp[i, CP_MUK], kt, cp[i, CP_CT], dt,
            )
        cs[i, 0] = z0
        cs[i, 1] = z1
        cs[i, 2] = z2
        cs[i, 3] = stick
    elif fl == FL_COULOMB_EXPLICIT:
        fx, fy, fz = coulomb_scalar(vx, vy, vz, fn, cp[i, CP_MUK], cp[i, CP_VEPS])
    # the power the friction dissipates: on the slip, not on the rubbing (a stick spring's
    # elastic power is stored and given back, and counted on the rubbing it reads one step off)
    return fn, fx, fy, fz, sx, sy, sz, -(fx * sx + fy * sy + fz * sz)


@numba.njit(inline="always", **JIT)
def _forces_one(cp, ci, cs, co, i, dt):
    f = _forces_vals(cp, ci, cs, i, dt, co[i, CO_DELTA], co[i, CO_DRATE], co[i, CO_N],
                     co[i, CO_N + 1], co[i, CO_N + 2], co[i, CO_V], co[i, CO_V + 1], co[i, CO_V + 2],
                     co[i, CO_AX], co[i, CO_AX + 1], co[i, CO_AX + 2])
    co[i, CO_FN] = f[0]
    for k in range(3):
        co[i, CO_FT + k] = f[1 + k]
        co[i, CO_S + k] = f[4 + k]
    co[i, CO_POW] = f[7]


@numba.njit(**JIT)
def assemble_contacts(bs, ci, co, w):
    """Add every contact's normal + friction force at its contact point to both bodies."""
    for i in range(ci.shape[0]):
        _assemble_one(bs, ci, co, w, i)


@numba.njit(inline="always", **JIT)
def _assemble_one(bs, ci, co, w, i):
    fn = co[i, CO_FN]
    fx = fn * co[i, CO_N] + co[i, CO_FT]
    fy = fn * co[i, CO_N + 1] + co[i, CO_FT + 1]
    fz = fn * co[i, CO_N + 2] + co[i, CO_FT + 2]
    px, py, pz = co[i, CO_P], co[i, CO_P + 1], co[i, CO_P + 2]
    _add_wrench(w, bs, ci[i, CI_A], px, py, pz, fx, fy, fz)
    _add_wrench(w, bs, ci[i, CI_B], px, py, pz, -fx, -fy, -fz)


@numba.njit(inline="always", **JIT)
def _bushing_torque(bs, rot, sp, i, a, b, w):
    """Rotational part of a bushing: tau_b = -sum_k (kr_k theta_k + cr_k omega_k) e_k, tau_a =
    -tau_b.  theta is the small relative rotation of b against a since the assembly: with the
    local-frame relative orientation C = R_a^T R_b and its assembly value C0, E = C C0^T is the
    rotation of b relative to a expressed in a's frame, and theta_local = vee((E - E^T) / 2)
    (= sin|theta| times the axis: exact to O(theta^3)).  theta_k, omega_k are its and the
    relative angular velocity's components on the bushing axes e_k (fixed to a)."""
    # C = R_a^T R_b
    c00 = c01 = c02 = c10 = c11 = c12 = c20 = c21 = c22 = 0.0
    for m in range(3):
        c00 += rot[a, m, 0] * rot[b, m, 0]
        c01 += rot[a, m, 0] * rot[b, m, 1]
        c02 += rot[a, m, 0] * rot[b, m, 2]
        c10 += rot[a, m, 1] * rot[b, m, 0]
        c11 += rot[a, m, 1] * rot[b, m, 1]
        c12 += rot[a, m, 1] * rot[b, m, 2]
        c20 += rot[a, m, 2] * rot[b, m, 0]
        c21 += rot[a, m, 2] * rot[b, m, 1]
        c22 += rot[a, m, 2] * rot[b, m, 2]
    o = SP_C0
    # E[r, s] = sum_m C[r, m] C0[s, m]
    e21 = c20 * sp[i, o + 3] + c21 * sp[i, o + 4] + c22 * sp[i, o + 5]
    e12 = c10 * sp[i, o + 6] + c11 * sp[i, o + 7] + c12 * sp[i, o + 8]
    e02 = c00 * sp[i, o + 6] + c01 * sp[i, o + 7] + c02 * sp[i, o + 8]
    e20 = c20 * sp[i, o + 0] + c21 * sp[i, o + 1] + c22 * sp[i, o + 2]
    e10 = c10 * sp[i, o + 0] + c11 * sp[i, o + 1] + c12 * sp[i, o + 2]
    e01 = c00 * sp[i, o + 3] + c01 * sp[i, o + 4] + c02 * sp[i, o + 5]
    tlx, tly, tlz = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
    # to world
    twx = rot[a, 0, 0] * tlx + rot[a, 0, 1] * tly + rot[a, 0, 2] * tlz
    twy = rot[a, 1, 0] * tlx + rot[a, 1, 1] * tly + rot[a, 1, 2] * tlz
    twz = rot[a, 2, 0] * tlx + rot[a, 2, 1] * tly + rot[a, 2, 2] * tlz
    wrx, wry, wrz = bs[b, 10] - bs[a, 10], bs[b, 11] - bs[a, 11], bs[b, 12] - bs[a, 12]
    tx = ty = tz = 0.0
    for k in range(3):
        ex, ey, ez = _dir_world(rot, a, sp, i, SP_AX + 3 * k)
        tk = -sp[i, SP_KR + k] * (twx * ex + twy * ey + twz * ez) \
            - sp[i, SP_CR + k] * (wrx * ex + wry * ey + wrz * ez)
        tx += tk * ex
        ty += tk * ey
        tz += tk * ez
    if b != 0:
        w[b, 3] += tx
        w[b, 4] += ty
        w[b, 5] += tz
    if a != 0:
        w[a, 3] -= tx
        w[a, 4] -= ty
        w[a, 5] -= tz


@numba.njit(**JIT)
def spring_forces(bs, rot, sp, si, w):
    for i in range(sp.shape[0]):
        a = si[i, SI_A]
        b = si[i, SI_B]
        pax, pay, paz = _to_world(rot, bs, a, sp, i, SP_PA)
        pbx, pby, pbz = _to_world(rot, bs, b, sp, i, SP_PB)
        if si[i, SI_KIND] == 0:  # axial
            dx, dy, dz = pbx - pax, pby - pay, pbz - paz
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
            if length <= 0:
                continue
            ex, ey, ez = dx / length, dy / length, dz / length
            vax, vay, vaz = _point_vel(bs, a, pax, pay, paz)
            vbx, vby, vbz = _point_vel(bs, b, pbx, pby, pbz)
            ldot = ex * (vbx - vax) + ey * (vby - vay) + ez * (vbz - vaz)
            tension = sp[i, SP_K] * (length - sp[i, SP_L0]) + sp[i, SP_C] * ldot + sp[i, SP_PRE]
            _add_wrench(w, bs, a, pax, pay, paz, tension * ex, tension * ey, tension * ez)
            _add_wrench(w, bs, b, pbx, pby, pbz, -tension * ex, -tension * ey, -tension * ez)
        else:  # bushing: point b against its rest position fixed to body a (stored in SP_PA)
            vax, vay, vaz = _point_vel(bs, a, pbx, pby, pbz)
            vbx, vby, vbz = _point_vel(bs, b, pbx, pby, pbz)
            dx, dy, dz = pbx - pax, pby - pay, pbz - paz
            rvx, rvy, rvz = vbx - vax, vby - vay, vbz - vaz
            fx = fy = fz = 0.0
            for k in range(3):
                # axis k of body a's assembly axes, stored in a's local frame
                ex, ey, ez = _dir_world(rot, a, sp, i, SP_AX + 3 * k)
                dk = dx * ex + dy * ey + dz * ez
                vk = rvx * ex + rvy * ey + rvz * ez
                fk = -sp[i, SP_K + k] * dk - sp[i, SP_C + k] * vk
                fx += fk * ex
                fy += fk * ey
                fz += fk * ez
            _add_wrench(w, bs, b, pbx, pby, pbz, fx, fy, fz)
            _add_wrench(w, bs, a, pbx, pby, pbz, -fx, -fy, -fz)
            if (sp[i, SP_KR] + sp[i, SP_KR + 1] + sp[i, SP_KR + 2] + sp[i, SP_CR] + sp[i, SP_CR + 1]
                    + sp[i, SP_CR + 2]) > 0.0:
                _bushing_torque(bs, rot, sp, i, a, b, w)


@numba.njit(inline="always", **JIT)
def _interp(x, xs, ys, s0, n):
    """np.interp(x, xs[s0:s0+n], ys[s0:s0+n]) without an allocation (the kernel runs without
    numba's reference counting): linear between the bracketing samples, the end values beyond
    the ends; xs increasing."""
    if x <= xs[s0]:
        return ys[s0]
    hi = s0 + n - 1
    if x >= xs[hi]:
        return ys[hi]
    lo = s0
    while hi - lo > 1:  # xs[lo] < x < xs[hi]
        mid = (lo + hi) // 2
        if xs[mid] <= x:
            lo = mid
        else:
            hi = mid
    x0, x1 = xs[lo], xs[hi]
    if x1 <= x0:
        return ys[hi]
    return ys[lo] + (ys[hi] - ys[lo]) * (x - x0) / (x1 - x0)


@numba.njit(**JIT)
def load_values(t, ramp_s, dyn_scale, static_on, lp, li, csv_t, csv_v, csv_off, out):
    """Scalar value of every load at time t (N, N*m or Pa*area = N): static part plus
    dyn_scale x (harmonics + CSV signal), times the load's scale.  A ramped load ramps on over
    ramp_s: all of it, or (static_on, a run starting from its installed state where the static
    loads already act) only its dynamic part."""
    for i in range(lp.shape[0]):
        vs = lp[i, LP_STATIC]
        vd = 0.0
        for h in range(li[i, LI_NH]):
            j = LP_H + 3 * h
            vd += lp[i, j] * math.sin(lp[i, j + 1] * t - lp[i, j + 2])
        c = li[i, LI_CSV]
        if c >= 0:
            s0 = csv_off[c, 0]
            n = csv_off[c, 1]
            tt = t
            t0 = csv_t[s0]
            t1 = csv_t[s0 + n - 1]
            if csv_off[c, 2] == 1 and t1 > t0:
                tt = t0 + (t - t0) % (t1 - t0)
            vd += _interp(tt, csv_t, csv_v, s0, n)
        vd *= dyn_scale
        if li[i, LI_RAMP] == 1 and ramp_s > 0.0 and t < ramp_s:
            r = 0.5 * (1.0 - math.cos(math.pi * t / ramp_s))
            vd *= r
            if not static_on:
                vs *= r
        out[i] = (vs + vd) * lp[i, LP_SCALE]


@numba.njit(**JIT)
def load_forces(bs, rot, t, ramp_s, dyn_scale, static_on, lp, li, csv_t, csv_v, csv_off, lv, w):
    load_values(t, ramp_s, dyn_scale, static_on, lp, li, csv_t, csv_v, csv_off, lv)
    for i in range(lp.shape[0]):
        b = li[i, LI_BODY]
        if li[i, LI_FRAME] == 0:
            dx, dy, dz = _dir_world(rot, b, lp, i, LP_DIR)
        else:
            dx, dy, dz = lp[i, LP_DIR], lp[i, LP_DIR + 1], lp[i, LP_DIR + 2]
        v = lv[i]
        if li[i, LI_KIND] == 1:  # torque
            w[b, 3] += v * dx
            w[b, 4] += v * dy
            w[b, 5] += v * dz
        else:
            px, py, pz = _to_world(rot, bs, b, lp, i, LP_PT)
            _add_wrench(w, bs, b, px, py, pz, v * dx, v * dy, v * dz)


@numba.njit(**JIT)
def accelerometers(bs, rot, ap, ai, aprev, g, dt, first, out):
    """Specific force (a - g) along each accelerometer's body-fixed direction."""
    for i in range(ap.shape[0]):
        b = ai[i]
        px, py, pz = _to_world(rot, bs, b, ap, i, 0)
        dx, dy, dz = _dir_world(rot, b, ap, i, 3)
        vx, vy, vz = _point_vel(bs, b, px, py, pz)
        if first:
            out[i] = -(g[0] * dx + g[1] * dy + g[2] * dz)
        else:
            out[i] = (
                ((vx - aprev[i, 0]) / dt - g[0]) * dx
                + ((vy - aprev[i, 1]) / dt - g[1]) * dy
                + ((vz - aprev[i, 2]) / dt - g[2]) * dz
            )
        aprev[i, 0] = vx
        aprev[i, 1] = vy
        aprev[i, 2] = vz


@numba.njit(**JIT)
def check_state(bs, co, max_pen, max_speed, max_omega, status):
    for b in range(1, bs.shape[0]):
        for k in range(13):
            if not math.isfinite(bs[b, k]):
                status[0] = ST_NAN
                status[1] = b
                return
        v2 = bs[b, 7] ** 2 + bs[b, 8] ** 2 + bs[b, 9] ** 2
        w2 = bs[b, 10] ** 2 + bs[b, 11] ** 2 + bs[b, 12] ** 2
        if v2 > max_speed * max_speed or w2 > max_omega * max_omega:
            status[0] = ST_SPEED
            status[1] = b
            return
    for i in range(co.shape[0]):
        d = co[i, CO_DELTA]
        if not math.isfinite(d) or d > max_pen:
            status[0] = ST_PENETRATION
            status[1] = i
            return


@numba.njit(**JIT)
def accumulate(co, acc, cyc, icyc):
    for i in range(co.shape[0]):
        _accumulate_one(co, acc, cyc, icyc, i)


@numba.njit(inline="always", **JIT)
def _accumulate_vals(acc, cyc, icyc, i, fn, v, s, pw, d):
    """The window's sums of contact i: into its cycle's row of ``cyc`` (a run that stops when
    steady keeps its last cycles), or into ``acc`` past the last cycle.  The window's sums are
    ``acc + cyc.sum(0)`` (``Simulation.window_sums``): each step adds once, not twice."""
    slid = 1.0 if (s > 0.0 and fn > 0.0) else 0.0  # an open contact neither sticks nor slips
    if icyc >= 0:
        cyc[icyc, i, AC_FN] += fn
        cyc[icyc, i, AC_V] += v
        cyc[icyc, i, AC_S] += s
        cyc[icyc, i, AC_FNV] += fn * v
        cyc[icyc, i, AC_FNS] += fn * s
        cyc[icyc, i, AC_POW] += pw
        cyc[icyc, i, AC_DELTA] += d
        cyc[icyc, i, AC_N] += 1.0
        cyc[icyc, i, AC_SLIP] += slid
    else:
        acc[i, AC_FN] += fn
        acc[i, AC_V] += v
        acc[i, AC_S] += s
        acc[i, AC_FNV] += fn * v
        acc[i, AC_FNS] += fn * s
        acc[i, AC_POW] += pw
        acc[i, AC_DELTA] += d
        acc[i, AC_N] += 1.0
        acc[i, AC_SLIP] += slid


@numba.njit(inline="always", **JIT)
def _accumulate_one(co, acc, cyc, icyc, i):
    v = math.sqrt(co[i, CO_V] ** 2 + co[i, CO_V + 1] ** 2 + co[i, CO_V + 2] ** 2)
    s = math.sqrt(co[i, CO_S] ** 2 + co[i, CO_S + 1] ** 2 + co[i, CO_S + 2] ** 2)
    _accumulate_vals(acc, cyc, icyc, i, co[i, CO_FN], v, s, co[i, CO_POW], co[i, CO_DELTA])


@numba.njit(**JIT)
def body_frame_points(bs, rot, b0, ci, co):
    """Contact point in each body's frame (assembly coordinates, body-fixed)."""
    for i in range(ci.shape[0]):
        for side in range(2):
            b = ci[i, CI_A + side]
            col = CO_PA + 3 * side
            rx = co[i, CO_P] - bs[b, 0]
            ry = co[i, CO_P + 1] - bs[b, 1]
            rz = co[i, CO_P + 2] - bs[b, 2]
            # local (COM-principal) coordinates
            lx = rot[b, 0, 0] * rx + rot[b, 1, 0] * ry + rot[b, 2, 0] * rz
            ly = rot[b, 0, 1] * rx + rot[b, 1, 1] * ry + rot[b, 2, 1] * rz
            lz = rot[b, 0, 2] * rx + rot[b, 1, 2] * ry + rot[b, 2, 2] * rz
            # back to assembly coordinates with the t = 0 pose b0 (pos 0:3, rot 3:12 row-major)
            for k in range(3):
                co[i, col + k] = (
                    b0[b, k] + b0[b, 3 + 3 * k] * lx + b0[b, 4 + 3 * k] * ly + b0[b, 5 + 3 * k] * lz
                )


# --------------------------------------------------------------------------- friction solve
# Implicit (velocity-level) friction: every contact with an implicit law and N > 0 and every joint
# DOF with break-away friction is one row of a projected Gauss-Seidel solve on the bodies'
# velocities at the end of the step.  The velocity model is PyBullet's semi-implicit Euler step,
# v+ = v + dt Y (F + F_friction) with Y the constant mobility (inverse mass) of each group of
# velocity rows (a free body: its 6 rows; a multibody: its bodies' 6 rows and its joint DOFs'
# rows), measured from PyBullet at the state the run starts from (engine.sim).
# xw[0]: the current velocity of every row (free velocity, then with the friction impulses),
# xw[1]: gravity's contribution per second.  ymob[e, r, :]: response of row yrow[e, 1 + r] to a
# unit wrench (bodies, e = slot) or unit joint torque (e = nb + k, column 0); yrow[e, 0] counts
# the rows; the entity's own rows come first.


@numba.njit(inline="always", **JIT)
def _tangent_basis(nx, ny, nz):
    """Two unit vectors spanning the plane normal to n (a fixed function of n)."""
    if abs(nx) < 0.57735:
        ex, ey, ez = 1.0, 0.0, 0.0
    elif abs(ny) < 0.57735:
        ex, ey, ez = 0.0, 1.0, 0.0
    else:
        ex, ey, ez = 0.0, 0.0, 1.0
    d = ex * nx + ey * ny + ez * nz
    ax, ay, az = ex - d * nx, ey - d * ny, ez - d * nz
    m = math.sqrt(ax * ax + ay * ay + az * az)
    ax, ay, az = ax / m, ay / m, az / m
    return ax, ay, az, ny * az - nz * ay, nz * ax - nx * az, nx * ay - ny * ax


@numba.njit(inline="always", **JIT)
def _unit_wrench(cw, i, col, bs, b, px, py, pz, tx, ty, tz):
    """Wrench (force, moment about body b's COM) of a unit force t at p, into cw[i, col:col+6]."""
    if b == 0:
        for k in range(6):
            cw[i, col + k] = 0.0
        return
    rx, ry, rz = px - bs[b, 0], py - bs[b, 1], pz - bs[b, 2]
    cw[i, col] = tx
    cw[i, col + 1] = ty
    cw[i, col + 2] = tz
    cw[i, col + 3] = ry * tz - rz * ty
    cw[i, col + 4] = rz * tx - rx * tz
    cw[i, col + 5] = rx * ty - ry * tx


@numba.njit(inline="always", **JIT)
def _response(cw, i, gcol, ycol, ymob, yrow, e, maxr):
    """cw[i, ycol:ycol+maxr] = Y_e @ g (velocity response of e's group); returns g . (own rows)."""
    n = yrow[e, 0]
    for r in range(n):
        acc = 0.0
        for k in range(6):
            acc += ymob[e, r, k] * cw[i, gcol + k]
        cw[i, ycol + r] = acc
    return n


@numba.njit(inline="always", **JIT)
def _dot_own(cw, i, gcol, ycol, n):
    """g . (the first 6 responses): the point velocity along t from the unit force."""
    if n == 0:
        return 0.0
    acc = 0.0
    for k in range(6):
        acc += cw[i, gcol + k] * cw[i, ycol + k]
    return acc


@numba.njit(inline="always", **JIT)
def _solve_geometry(bs, ci, cw, ymob, yrow, i, nx, ny, nz, px, py, pz):
    """Contact i's tangent basis, unit-force wrenches, their velocity responses and W."""
    cw[i, CW_NC], cw[i, CW_NC + 1], cw[i, CW_NC + 2] = nx, ny, nz
    cw[i, CW_PC], cw[i, CW_PC + 1], cw[i, CW_PC + 2] = px, py, pz
    cw[i, CW_CACHED] = 1.0
    t1x, t1y, t1z, t2x, t2y, t2z = _tangent_basis(nx, ny, nz)
    cw[i, CW_T1], cw[i, CW_T1 + 1], cw[i, CW_T1 + 2] = t1x, t1y, t1z
    cw[i, CW_T2], cw[i, CW_T2 + 1], cw[i, CW_T2 + 2] = t2x, t2y, t2z
    a = ci[i, CI_A]
    b = ci[i, CI_B]
    maxr = ymob.shape[1]
    ya = CW_YW
    yb = CW_YW + 2 * maxr
    _unit_wrench(cw, i, CW_GA, bs, a, px, py, pz, t1x, t1y, t1z)
    _unit_wrench(cw, i, CW_GA + 6, bs, a, px, py, pz, t2x, t2y, t2z)
    _unit_wrench(cw, i, CW_GB, bs, b, px, py, pz, t1x, t1y, t1z)
    _unit_wrench(cw, i, CW_GB + 6, bs, b, px, py, pz, t2x, t2y, t2z)
    na = _response(cw, i, CW_GA, ya, ymob, yrow, a, maxr)
    _response(cw, i, CW_GA + 6, ya + maxr, ymob, yrow, a, maxr)
    nb_ = _response(cw, i, CW_GB, yb, ymob, yrow, b, maxr)
    _response(cw, i, CW_GB + 6, yb + maxr, ymob, yrow, b, maxr)
    # tangential inverse mass W (relative velocity per unit force pair +f on a, -f on b); the
    # coupling of a and b in one group is left out here (it only slows convergence: the
    # velocities themselves are computed with every coupling)
    for j in range(2):
        for k in range(2):
            cw[i, CW_W + 2 * j + k] = (
                _dot_own(cw, i, CW_GA + 6 * j, ya + k * maxr, na)
                + _dot_own(cw, i, CW_GB + 6 * j, yb + k * maxr, nb_))


@numba.njit(inline="always", **JIT)
def _aniso_row(cp, cw, i, fn, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az):
    """Contact i's anisotropic stick spring K (k_axis along the axis projected into the tangent
    plane, k_perp across it) in its solve basis (t1, t2): cw[CW_KT, CW_K12, CW_K22]."""
    ka, kp = _stick_stiffness2(cp, i, fn)
    eax, eay, eaz, _, _, _ = aniso_axes(ax, ay, az, nx, ny, nz)
    c1 = eax * t1x + eay * t1y + eaz * t1z
    c2 = eax * t2x + eay * t2y + eaz * t2z
    if c1 == 0.0 and c2 == 0.0:  # the axis along the normal: isotropic k_axis
        c1 = 1.0
        kp = ka
    cw[i, CW_KT], cw[i, CW_K12], cw[i, CW_K22] = aniso_matrix(ka, kp, c1, c2)
    cw[i, CW_ANI] = 1.0


@numba.njit(inline="always", **JIT)
def _theta(cw, i, dt):
    """stick_theta of contact i's stick spring (isotropic or anisotropic) against its W."""
    if cw[i, CW_ANI] > 0.5:
        return stick_theta2(cw[i, CW_KT], cw[i, CW_K12], cw[i, CW_K22], dt, cw[i, CW_W],
                            cw[i, CW_W + 1], cw[i, CW_W + 2], cw[i, CW_W + 3])
    return stick_theta(cw[i, CW_KT], dt, cw[i, CW_W], cw[i, CW_W + 3])


@numba.njit(inline="always", **JIT)
def _solve_prep(bs, cp, ci, cs, cw, ymob, yrow, i, dt, d, dr, nx, ny, nz, px, py, pz, vx, vy, vz,
                fn, ax, ay, az):
    """Store contact i's geometry for the friction solve and set up its row (active if N > 0)."""
    cw[i, CW_FAST] = 0.0
    cw[i, CW_D] = d
    cw[i, CW_DR] = dr
    cw[i, CW_FN] = fn
    cw[i, CW_N], cw[i, CW_N + 1], cw[i, CW_N + 2] = nx, ny, nz
    cw[i, CW_P], cw[i, CW_P + 1], cw[i, CW_P + 2] = px, py, pz
    cw[i, CW_V], cw[i, CW_V + 1], cw[i, CW_V + 2] = vx, vy, vz
    if fn <= 0.0 or ci[i, CI_FLAW] == FL_NONE:
        cw[i, CW_ACT] = 0.0
        for k in range(3):
            cw[i, CW_F + k] = 0.0
            cw[i, CW_S + k] = vx if k == 0 else (vy if k == 1 else vz)
            cw[i, CW_VP + k] = cw[i, CW_S + k]
            cs[i, k] = 0.0
        cs[i, 3] = 0.0
        cw[i, CW_PW] = 0.0
        return
    cw[i, CW_ACT] = 1.0
    dnx, dny, dnz = nx - cw[i, CW_NC], ny - cw[i, CW_NC + 1], nz - cw[i, CW_NC + 2]
    dpx, dpy, dpz = px - cw[i, CW_PC], py - cw[i, CW_PC + 1], pz - cw[i, CW_PC + 2]
    if (cw[i, CW_CACHED] < 0.5 or dnx * dnx + dny * dny + dnz * dnz > CACHE_TURN_RAD**2
            or dpx * dpx + dpy * dpy + dpz * dpz > CACHE_MOVE_M**2):
        _solve_geometry(bs, ci, cw, ymob, yrow, i, nx, ny, nz, px, py, pz)
    # the force's basis follows the normal exactly (it stays in the tangent plane); the cached
    # unit wrenches and responses, a little off it, only predict the velocities
    t1x, t1y, t1z, t2x, t2y, t2z = _tangent_basis(nx, ny, nz)
    cw[i, CW_T1], cw[i, CW_T1 + 1], cw[i, CW_T1 + 2] = t1x, t1y, t1z
    cw[i, CW_T2], cw[i, CW_T2 + 1], cw[i, CW_T2 + 2] = t2x, t2y, t2z
    # stick displacement: kept in the tangent plane with its length; it advances by the
    # displacement the last step really made (dt x the velocity read now, semi-implicit Euler),
    # so it measures the true distance from the stick anchor whatever the solve predicted
    zx, zy, zz = in_tangent_plane(cs[i, 0], cs[i, 1], cs[i, 2], nx, ny, nz)
    zx, zy, zz = zx + dt * vx, zy + dt * vy, zz + dt * vz
    cw[i, CW_Z] = zx * t1x + zy * t1y + zz * t1z
    cw[i, CW_Z + 1] = zx * t2x + zy * t2y + zz * t2z
    if cp[i, CP_KTP] > 0.0:
        _aniso_row(cp, cw, i, fn, nx, ny, nz, t1x, t1y, t1z, t2x, t2y, t2z, ax, ay, az)
    else:
        cw[i, CW_KT] = _stick_stiffness(cp, i, fn)
        cw[i, CW_ANI] = 0.0
    # warm start: last step's friction force, in this step's tangent plane
    fx, fy, fz = cw[i, CW_F], cw[i, CW_F + 1], cw[i, CW_F + 2]
    cw[i, CW_FB] = fx * t1x + fy * t1y + fz * t1z
    cw[i, CW_FB + 1] = fx * t2x + fy * t2y + fz * t2z


@numba.njit(inline="always", **JIT)
def _row_velocity(cw, i, gcol, x, yrow, e):
    """Velocity of entity e's point along the unit wrench g: g . X[e's own rows]."""
    if yrow[e, 0] == 0:
        return 0.0
    acc = 0.0
    for k in range(6):
        acc += cw[i, gcol + k] * x[yrow[e, 1 + k]]
    return acc


@numba.njit(inline="always", **JIT)
def _contact_velocity(cw, ci, i, x, yrow):
    a = ci[i, CI_A]
    b = ci[i, CI_B]
    v1 = _row_velocity(cw, i, CW_GA, x, yrow, a) - _row_velocity(cw, i, CW_GB, x, yrow, b)
    v2 = _row_velocity(cw, i, CW_GA + 6, x, yrow, a) - _row_velocity(cw, i, CW_GB + 6, x, yrow, b)
    return v1, v2


@numba.njit(inline="always", **JIT)
def _contact_row(cp, ci, cs, cw, i, dt, v1, v2):
    """New friction force (t1, t2) of contact i given its current end-of-step velocity."""
    fl = ci[i, CI_FLAW]
    if fl == FL_BRISTLE and cw[i, CW_ANI] > 0.5:
        return implicit_bristle_aniso(
            cw[i, CW_Z], cw[i, CW_Z + 1], v1, v2, cw[i, CW_FB], cw[i, CW_FB + 1], cw[i, CW_W],
            cw[i, CW_W + 1], cw[i, CW_W + 2], cw[i, CW_W + 3], cw[i, CW_FN], cp[i, CP_MUS],
            cp[i, CP_MUK], cw[i, CW_KT], cw[i, CW_K12], cw[i, CW_K22], cp[i, CP_CT],
            cs[i, 3] > 0.5, dt)
    return implicit_friction(
        fl == FL_COULOMB, fl == FL_STICTION, cw[i, CW_Z], cw[i, CW_Z + 1], v1, v2, cw[i, CW_FB],
        cw[i, CW_FB + 1], cw[i, CW_W], cw[i, CW_W + 1], cw[i, CW_W + 2], cw[i, CW_W + 3],
        cw[i, CW_FN], cp[i, CP_MUS], cp[i, CP_MUK], cw[i, CW_KT], cp[i, CP_CT], cp[i, CP_VEPS],
        cs[i, 3] > 0.5, dt)


@numba.njit(inline="always", **JIT)
def _apply_impulse(cw, ci, i, x, yrow, dt, df1, df2, maxr):
    a = ci[i, CI_A]
    b = ci[i, CI_B]
    ya = CW_YW
    yb = CW_YW + 2 * maxr
    for r in range(yrow[a, 0]):
        x[yrow[a, 1 + r]] += dt * (cw[i, ya + r] * df1 + cw[i, ya + maxr + r] * df2)
    for r in range(yrow[b, 0]):
        x[yrow[b, 1 + r]] -= dt * (cw[i, yb + r] * df1 + cw[i, yb + maxr + r] * df2)


JOINT_INNER_SWEEPS = 30


@numba.njit(inline="always", **JIT)
def _joint_rows(jd, x, ymob, yrow, nb, dt):
    """One Gauss-Seidel pass over the joint DOFs with break-away friction: rigid stick at the
    position anchor (dq/dt after the step brings q back to it), clipped to the break-away
    value.  Returns the largest torque change over its break-away value."""
    err = 0.0
    for k in range(jd.shape[0]):
        brk = jd[k, JD_BREAK]
        if brk <= 0.0:
            continue
        e = nb + k
        row = yrow[e, 1]
        y = ymob[e, 0, 0]
        if y <= 0.0:
            continue
        z = jd[k, JD_Q] - jd[k, JD_ANCHOR]
        tau = jd[k, JD_TF] + (-z / dt - x[row]) / (dt * y)
        jd[k, JD_SLID] = 0.0
        if tau > brk:
            tau = brk
            jd[k, JD_SLID] = 1.0
        elif tau < -brk:
            tau = -brk
            jd[k, JD_SLID] = 1.0
        dtau = tau - jd[k, JD_TF]
        if dtau != 0.0:
            for r in range(yrow[e, 0]):
                x[yrow[e, 1 + r]] += dt * ymob[e, r, 0] * dtau
            jd[k, JD_TF] = tau
            err = max(err, abs(dtau) / brk)
    return err


@numba.njit(**JIT)
def friction_solve(bs, cp, ci, cs, cw, ymob, yrow, jd, xw, w, sc):
    """Implicit friction of the contacts prepared by ``_solve_prep`` (cw) and of the joint DOFs
    with break-away friction, given every other force of the step (w: wrench per body; jd: joint
    spring torques in JD_TAU).  Adds the friction wrenches to w, the joint friction torques to
    jd[:, JD_TAU]; writes each contact's force, velocity after the step, slip velocity and
    friction power (cw) and updates the friction states (cs, jd)."""
    dt = sc[1]
    nb = bs.shape[0]
    nj = jd.shape[0]
    nc = cw.shape[0]
    maxr = ymob.shape[1]
    rows = False  # any contact row (else only the joint rows: the contact loops are skipped)
    for i in range(nc):
        if cw[i, CW_ACT] > 0.5:
            rows = True
            break
    active = rows
    for k in range(nj):
        if jd[k, JD_BREAK] > 0.0:
            active = True
    if not active:
        sc[SC_USED] = 0.0
        return
    x = xw[0]
    # warm start: the last step's friction forces, added to the wrenches now (only the change
    # the solve makes is added at the end)
    for i in range(nc if rows else 0):
        if cw[i, CW_ACT] > 0.5:
            f1, f2 = cw[i, CW_FB], cw[i, CW_FB + 1]
            cw[i, CW_FW], cw[i, CW_FW + 1] = f1, f2
            fx = f1 * cw[i, CW_T1] + f2 * cw[i, CW_T2]
            fy = f1 * cw[i, CW_T1 + 1] + f2 * cw[i, CW_T2 + 1]
            fz = f1 * cw[i, CW_T1 + 2] + f2 * cw[i, CW_T2 + 2]
            px, py, pz = cw[i, CW_P], cw[i, CW_P + 1], cw[i, CW_P + 2]
            _add_wrench(w, bs, ci[i, CI_A], px, py, pz, fx, fy, fz)
            _add_wrench(w, bs, ci[i, CI_B], px, py, pz, -fx, -fy, -fz)
    for k in range(nj):
        if jd[k, JD_BREAK] <= 0.0:
            jd[k, JD_TF] = 0.0
        jd[k, JD_TAU] += jd[k, JD_TF]
        jd[k, JD_TW] = jd[k, JD_TF]
    # free velocity of every row: as read, plus one step of every force (friction: warm start)
    for b in range(1, nb):
        for k in range(6):
            x[yrow[b, 1 + k]] = bs[b, 7 + k]
    for k in range(nj):
        x[yrow[nb + k, 1]] = jd[k, JD_QD]
    for r in range(x.shape[0]):
        x[r] += dt * xw[1, r]
    for b in range(1, nb):
        for r in range(yrow[b, 0]):
            acc = 0.0
            for k in range(6):
                acc += ymob[b, r, k] * w[b, k]
            x[yrow[b, 1 + r]] += dt * acc
    for k in range(nj):
        tau = jd[k, JD_TAU]
        if tau != 0.0:
            e = nb + k
            for r in range(yrow[e, 0]):
                x[yrow[e, 1 + r]] += dt * ymob[e, r, 0] * tau
    nsw = int(sc[SC_SWEEPS])
    tol = sc[SC_TOL]
    used = 0
    for sweep in range(nsw):
        used += 1
        err = 0.0
        for i in range(nc if rows else 0):
            if cw[i, CW_ACT] < 0.5:
                continue
            # a stick spring taken at the start of the step without damping (a resolved stick
            # mode: theta = 0) does not depend on the velocities: solved once, in sweep 1
            fl = ci[i, CI_FLAW]
            fixed = (fl == FL_BRISTLE and cp[i, CP_CT] == 0.0 and _theta(cw, i, dt) == 0.0)
            if fixed and sweep > 0:
                continue
            if fixed:
                v1 = v2 = 0.0
            else:
                v1, v2 = _contact_velocity(cw, ci, i, x, yrow)
            f1, f2, slid = _contact_row(cp, ci, cs, cw, i, dt, v1, v2)
            cw[i, CW_SLID] = slid
            df1, df2 = f1 - cw[i, CW_FB], f2 - cw[i, CW_FB + 1]
            if df1 != 0.0 or df2 != 0.0:
                _apply_impulse(cw, ci, i, x, yrow, dt, df1, df2, maxr)
                cw[i, CW_FB], cw[i, CW_FB + 1] = f1, f2
                lim = cp[i, CP_MUS] * cw[i, CW_FN]
                if lim > 0.0 and not fixed:
                    err = max(err, math.sqrt(df1 * df1 + df2 * df2) / lim)
        # joint rows: strongly coupled through their multibody's mass matrix, so iterated among
        # themselves (cheap: one row each) until they settle, inside every sweep
        for _inner in range(JOINT_INNER_SWEEPS):
            jerr = _joint_rows(jd, x, ymob, yrow, nb, dt)
            err = max(err, jerr)
            if jerr <= tol:
                break
        if err <= tol:
            break
    sc[SC_USED] = used
    # results and states
    for i in range(nc if rows else 0):
        if cw[i, CW_ACT] < 0.5:
            continue
        v1, v2 = _contact_velocity(cw, ci, i, x, yrow)
        f1, f2 = cw[i, CW_FB], cw[i, CW_FB + 1]
        fl = ci[i, CI_FLAW]
        t1x, t1y, t1z = cw[i, CW_T1], cw[i, CW_T1 + 1], cw[i, CW_T1 + 2]
        t2x, t2y, t2z = cw[i, CW_T2], cw[i, CW_T2 + 1], cw[i, CW_T2 + 2]
        fx = f1 * t1x + f2 * t2x
        fy = f1 * t1y + f2 * t2y
        fz = f1 * t1z + f2 * t2z
        vpx = v1 * t1x + v2 * t2x
        vpy = v1 * t1y + v2 * t2y
        vpz = v1 * t1z + v2 * t2z
        cw[i, CW_F], cw[i, CW_F + 1], cw[i, CW_F + 2] = fx, fy, fz
        cw[i, CW_VP], cw[i, CW_VP + 1], cw[i, CW_VP + 2] = vpx, vpy, vpz
        z1, z2 = cw[i, CW_Z], cw[i, CW_Z + 1]
        sx, sy, sz = vpx, vpy, vpz
        if fl != FL_COULOMB:
            if cw[i, CW_SLID] > 0.5:
                # the anchor moves with the sliding contact: the spring slid to |k_t z| = mu_k N
                # (stiction: z = 0) at the end of the step; stored at the start of the next one
                # less this step's motion (the next step adds it, as read)
                if fl == FL_STICTION:
                    ze1, ze2 = -dt * v1, -dt * v2
                elif cw[i, CW_ANI] > 0.5:  # z = -K^-1 f (the slid spring), K 2x2
                    k11, k12, k22 = cw[i, CW_KT], cw[i, CW_K12], cw[i, CW_K22]
                    th = _theta(cw, i, dt)
                    det = k11 * k22 - k12 * k12
                    ze1 = -(k22 * f1 - k12 * f2) / det - (th - 1.0) * dt * v1 - dt * v1
                    ze2 = -(k11 * f2 - k12 * f1) / det - (th - 1.0) * dt * v2 - dt * v2
                else:
                    kt = cw[i, CW_KT]
                    th = stick_theta(kt, dt, cw[i, CW_W], cw[i, CW_W + 3])
                    ze1 = -f1 / kt - (th - 1.0) * dt * v1 - dt * v1
                    ze2 = -f2 / kt - (th - 1.0) * dt * v2 - dt * v2
                # slip = relative velocity less the spring's elastic rate
                sx = -((ze1 - z1) * t1x + (ze2 - z2) * t2x) / dt
                sy = -((ze1 - z1) * t1y + (ze2 - z2) * t2y) / dt
                sz = -((ze1 - z1) * t1z + (ze2 - z2) * t2z) / dt
                cs[i, 0] = ze1 * t1x + ze2 * t2x
                cs[i, 1] = ze1 * t1y + ze2 * t2y
                cs[i, 2] = ze1 * t1z + ze2 * t2z
                cs[i, 3] = 0.0
            else:  # stuck: z at the start of this step; the next step adds what this one moved
                sx = sy = sz = 0.0
                cs[i, 0] = z1 * t1x + z2 * t2x
                cs[i, 1] = z1 * t1y + z2 * t2y
                cs[i, 2] = z1 * t1z + z2 * t2z
                cs[i, 3] = 1.0
        cw[i, CW_S], cw[i, CW_S + 1], cw[i, CW_S + 2] = sx, sy, sz
        cw[i, CW_PW] = -(fx * sx + fy * sy + fz * sz)  # dissipated: on the slip
        px, py, pz = cw[i, CW_P], cw[i, CW_P + 1], cw[i, CW_P + 2]
        d1, d2 = f1 - cw[i, CW_FW], f2 - cw[i, CW_FW + 1]  # the warm start is already in w
        dx = d1 * t1x + d2 * t2x
        dy = d1 * t1y + d2 * t2y
        dz = d1 * t1z + d2 * t2z
        _add_wrench(w, bs, ci[i, CI_A], px, py, pz, dx, dy, dz)
        _add_wrench(w, bs, ci[i, CI_B], px, py, pz, -dx, -dy, -dz)
    for k in range(nj):
        brk = jd[k, JD_BREAK]
        if brk <= 0.0:
            continue
        jd[k, JD_TAU] += jd[k, JD_TF] - jd[k, JD_TW]
        if jd[k, JD_SLID] > 0.5:  # the anchor follows the sliding joint: where this step leaves it
            jd[k, JD_ANCHOR] = jd[k, JD_Q] + dt * x[yrow[nb + k, 1]]


@numba.njit(**JIT)
def joint_springs(jd):
    """Joint spring torques about the rest positions, into jd[:, JD_TAU]."""
    for k in range(jd.shape[0]):
        jd[k, JD_TAU] = -jd[k, JD_K] * (jd[k, JD_Q] - jd[k, JD_REST]) - jd[k, JD_C] * jd[k, JD_QD]


@numba.njit(**JIT)
def step_kernel(
    bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
    ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw,
):
    """Everything combviz computes in one step (all laws built in).

    sc: [t, dt, ramp_s, max_pen, max_speed, max_omega, first, t_window_start, cycle_s, store,
    dyn_scale, static_on, max sweeps, tolerance, sweeps used]: the contact outputs co are stored
    only when ``store`` (a sample step) is set; loads as in ``load_values``.  The implicit
    friction (``friction_solve``: cw, ymob, yrow, xw) comes last, with every other force known;
    jd holds the joint DOFs (read q, dq/dt in; spring + friction torques out)."""
    t = sc[0]
    dt = sc[1]
    rotations(bs, rot)
    w[:] = 0.0
    icyc = _cycle_index(t, sc[7], sc[8], cyc.shape[0])
    store = sc[9] > 0.5
    max_pen = sc[3]
    n_implicit = 0
    for i in range(cp.shape[0]):  # one pass per contact, in registers; stored when sampled
        ok = False
        d, dr, nx, ny, nz, px, py, pz, vx, vy, vz = _geometry_vals(bs, rot, cp, ci, i)
        ax, ay, az = _axis_world(rot, ci, cp, i)
        fn, fx, fy, fz, sx, sy, sz, pw = _forces_vals(cp, ci, cs, i, dt, d, dr, nx, ny, nz, vx, vy,
                                                      vz, ax, ay, az)
        if ci[i, CI_FLAW] >= FL_BRISTLE:
            if fn > 0.0:
                ok, fx, fy, fz, sx, sy, sz, pw = _resolved_bristle(cp, ci, cs, cw, i, dt, fn, nx,
                                                                   ny, nz, px, py, pz, vx, vy, vz,
                                                                   ax, ay, az)
            else:  # open: no friction, its state reset, as ``_solve_prep`` leaves an open row
                ok = _open_implicit(cs, cw, i)
                pw = 0.0
        if ci[i, CI_FLAW] >= FL_BRISTLE and not ok:  # solved below, with the effective masses
            _solve_prep(bs, cp, ci, cs, cw, ymob, yrow, i, dt, d, dr, nx, ny, nz, px, py, pz,
                        vx, vy, vz, fn, ax, ay, az)
            _add_wrench(w, bs, ci[i, CI_A], px, py, pz, fn * nx, fn * ny, fn * nz)
            _add_wrench(w, bs, ci[i, CI_B], px, py, pz, -fn * nx, -fn * ny, -fn * nz)
            n_implicit += 1
            if not (d <= max_pen):
                co[i, CO_DELTA] = d
            continue
        gx, gy, gz = fn * nx + fx, fn * ny + fy, fn * nz + fz
        _add_wrench(w, bs, ci[i, CI_A], px, py, pz, gx, gy, gz)
        _add_wrench(w, bs, ci[i, CI_B], px, py, pz, -gx, -gy, -gz)
        if icyc > -2:
            v = math.sqrt(vx * vx + vy * vy + vz * vz)
            s = math.sqrt(sx * sx + sy * sy + sz * sz)
            _accumulate_vals(acc, cyc, icyc, i, fn, v, s, pw, d)
        if store or not (d <= max_pen):  # sampled, or a penetration for check_state to name
            _store_one(co, i, d, dr, fn, pw, nx, ny, nz, px, py, pz, vx, vy, vz, fx, fy, fz,
                       sx, sy, sz)
    spring_forces(bs, rot, sp, si, w)
    load_forces(bs, rot, t, sc[2], sc[10], sc[11] > 0.5, lp, li, csv_t, csv_v, csv_off, lv, w)
    joint_springs(jd)
    friction_solve(bs, cp, ci, cs, cw, ymob, yrow, jd, xw, w, sc)
    if n_implicit > 0:
        for i in range(cp.shape[0]):
            if ci[i, CI_FLAW] >= FL_BRISTLE and cw[i, CW_FAST] < 0.5:
                _finish_implicit(cw, co, acc, cyc, icyc, i, store)
    accelerometers(bs, rot, ap, ai, aprev, g, dt, sc[6] > 0.5, aout)
    sc[6] = 0.0  # no longer the first step
    check_state(bs, co, sc[3], sc[4], sc[5], status)


@numba.njit(inline="always", **JIT)
def _open_implicit(cs, cw, i):
    """An open contact (N <= 0) with an implicit law, settled in the contact loop: no friction
    (its slip is its rubbing velocity, as the explicit path computes it), no stick state, no
    warm start for the next step, no row of the solve: what ``_solve_prep`` did for it.  Its
    window sums and sampled outputs are then taken in the contact loop (the explicit path's
    code, with f = 0 and slip = rubbing), not by ``_finish_implicit`` after the solve."""
    for k in range(4):
        cs[i, k] = 0.0
    cw[i, CW_F], cw[i, CW_F + 1], cw[i, CW_F + 2] = 0.0, 0.0, 0.0
    cw[i, CW_ACT] = 0.0
    cw[i, CW_FAST] = 1.0  # settled here: no _finish_implicit
    return True


@numba.njit(inline="always", **JIT)
def _resolved_bristle(cp, ci, cs, cw, i, dt, fn, nx, ny, nz, px, py, pz, vx, vy, vz, ax,
                      ay, az):
    """The fast path of a bristle contact whose stick mode is resolved (dt sqrt(k_t W) <= 1,
    with W from its solve geometry, still valid) and undamped: its implicit force is then the
    spring at the start of the step (theta = 0), which depends on no velocity, i.e. the
    explicit law's answer, evaluated here without the solve.  Returns (taken, f, slip, power)."""
    cw[i, CW_FAST] = 0.0
    if (ci[i, CI_FLAW] != FL_BRISTLE or fn <= 0.0 or cp[i, CP_CT] != 0.0
            or cw[i, CW_CACHED] < 0.5):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    dnx, dny, dnz = nx - cw[i, CW_NC], ny - cw[i, CW_NC + 1], nz - cw[i, CW_NC + 2]
    dpx, dpy, dpz = px - cw[i, CW_PC], py - cw[i, CW_PC + 1], pz - cw[i, CW_PC + 2]
    if (dnx * dnx + dny * dny + dnz * dnz > CACHE_TURN_RAD**2
            or dpx * dpx + dpy * dpy + dpz * dpz > CACHE_MOVE_M**2):
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if cp[i, CP_KTP] > 0.0:
        ka, kp = _stick_stiffness2(cp, i, fn)
        eax, eay, eaz, epx, epy, epz = aniso_axes(ax, ay, az, nx, ny, nz)
        if eax == 0.0 and eay == 0.0 and eaz == 0.0:
            kp = ka  # the axis along the normal: isotropic k_axis
        # resolved: dt^2 tr(K W) <= 1, W in the solve's (cached) basis t1, t2, where e_a = (c1,
        # c2) and e_p = (-c2, c1): tr(K W) = k_a e_a.W e_a + k_p e_p.W e_p
        c1 = eax * cw[i, CW_T1] + eay * cw[i, CW_T1 + 1] + eaz * cw[i, CW_T1 + 2]
        c2 = eax * cw[i, CW_T2] + eay * cw[i, CW_T2 + 1] + eaz * cw[i, CW_T2 + 2]
        w11, w12, w21, w22 = cw[i, CW_W], cw[i, CW_W + 1], cw[i, CW_W + 2], cw[i, CW_W + 3]
        if c1 == 0.0 and c2 == 0.0:
            tr = ka * (w11 + w22)
        else:
            x = c1 * c2 * (w12 + w21)
            tr = ka * (c1 * c1 * w11 + x + c2 * c2 * w22) + kp * (c2 * c2 * w11 - x + c1 * c1 * w22)
        if dt * dt * tr > 1.0:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        fx, fy, fz, z0, z1, z2, stick, sx, sy, sz = bristle_aniso_e(
            cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3], vx, vy, vz, nx, ny, nz, fn,
            cp[i, CP_MUS], cp[i, CP_MUK], ka, kp, eax, eay, eaz, epx, epy, epz, 0.0, dt,
        )
    else:
        kt = _stick_stiffness(cp, i, fn)
        if stick_theta(kt, dt, cw[i, CW_W], cw[i, CW_W + 3]) != 0.0:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        fx, fy, fz, z0, z1, z2, stick, sx, sy, sz = bristle_scalar(
            cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3], vx, vy, vz, nx, ny, nz, fn,
            cp[i, CP_MUS], cp[i, CP_MUK], kt, 0.0, dt,
        )
    # its state is the solve's: z at this step (the next adds its motion), or the slid spring
    cs[i, 0], cs[i, 1], cs[i, 2], cs[i, 3] = z0, z1, z2, stick
    cw[i, CW_F], cw[i, CW_F + 1], cw[i, CW_F + 2] = fx, fy, fz  # the solve's warm start
    cw[i, CW_FAST] = 1.0
    cw[i, CW_ACT] = 0.0  # not a row of this step's solve
    return True, fx, fy, fz, sx, sy, sz, -(fx * sx + fy * sy + fz * sz)  # dissipated


@numba.njit(inline="always", **JIT)
def _store_one(co, i, d, dr, fn, pw, nx, ny, nz, px, py, pz, vx, vy, vz, fx, fy, fz, sx, sy, sz):
    co[i, CO_DELTA] = d
    co[i, CO_DRATE] = dr
    co[i, CO_FN] = fn
    co[i, CO_POW] = pw
    co[i, CO_N], co[i, CO_N + 1], co[i, CO_N + 2] = nx, ny, nz
    co[i, CO_P], co[i, CO_P + 1], co[i, CO_P + 2] = px, py, pz
    co[i, CO_V], co[i, CO_V + 1], co[i, CO_V + 2] = vx, vy, vz
    co[i, CO_FT], co[i, CO_FT + 1], co[i, CO_FT + 2] = fx, fy, fz
    co[i, CO_S], co[i, CO_S + 1], co[i, CO_S + 2] = sx, sy, sz


@numba.njit(inline="always", **JIT)
def _finish_implicit(cw, co, acc, cyc, icyc, i, store):
    """Window sums and sampled outputs of an implicit-friction contact, after the solve."""
    d = cw[i, CW_D]
    fn = cw[i, CW_FN]
    vx, vy, vz = cw[i, CW_V], cw[i, CW_V + 1], cw[i, CW_V + 2]
    sx, sy, sz = cw[i, CW_S], cw[i, CW_S + 1], cw[i, CW_S + 2]
    pw = cw[i, CW_PW]
    if icyc > -2:
        v = math.sqrt(vx * vx + vy * vy + vz * vz)
        s = math.sqrt(sx * sx + sy * sy + sz * sz)
        _accumulate_vals(acc, cyc, icyc, i, fn, v, s, pw, d)
    if store:
        _store_one(co, i, d, cw[i, CW_DR], fn, pw, cw[i, CW_N], cw[i, CW_N + 1], cw[i, CW_N + 2],
                   cw[i, CW_P], cw[i, CW_P + 1], cw[i, CW_P + 2], vx, vy, vz, cw[i, CW_F],
                   cw[i, CW_F + 1], cw[i, CW_F + 2], sx, sy, sz)


@numba.njit(**JIT)
def implicit_from_outputs(bs, cp, ci, cs, co, cw, ymob, yrow, dt):
    """The unfused path: set up the friction solve from the contact outputs co (geometry and the
    normal load already in it)."""
    for i in range(ci.shape[0]):
        if ci[i, CI_FLAW] >= FL_BRISTLE:
            _solve_prep(bs, cp, ci, cs, cw, ymob, yrow, i, dt, co[i, CO_DELTA], co[i, CO_DRATE],
                        co[i, CO_N], co[i, CO_N + 1], co[i, CO_N + 2], co[i, CO_P],
                        co[i, CO_P + 1], co[i, CO_P + 2], co[i, CO_V], co[i, CO_V + 1],
                        co[i, CO_V + 2], co[i, CO_FN], co[i, CO_AX], co[i, CO_AX + 1],
                        co[i, CO_AX + 2])


@numba.njit(**JIT)
def implicit_to_outputs(ci, cw, co):
    """The unfused path: the solved friction force, slip velocity and power into co."""
    for i in range(ci.shape[0]):
        if ci[i, CI_FLAW] >= FL_BRISTLE:
            for k in range(3):
                co[i, CO_FT + k] = cw[i, CW_F + k] if cw[i, CW_ACT] > 0.5 else 0.0
                co[i, CO_S + k] = cw[i, CW_S + k]
            co[i, CO_POW] = cw[i, CW_PW]


@numba.njit(inline="always", **JIT)
def _cycle_index(t, t_start, cycle_s, ncyc):
    """-2 before the steady window, else the cycle index in it (-1 past the last)."""
    if t < t_start:
        return -2
    icyc = int((t - t_start) / cycle_s)
    return icyc if icyc < ncyc else -1


@numba.njit(**JIT)
def accumulate_window(co, acc, cyc, t, t_start, cycle_s):
    icyc = _cycle_index(t, t_start, cycle_s, cyc.shape[0])
    if icyc > -2:
        accumulate(co, acc, cyc, icyc)
