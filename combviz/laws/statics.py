"""Closed-form statics of the liner's vertical load path (issue 21 item 5).

The liner is a rigid beam along its axis x.  Across the axis (along the
weight's part across the axis, W = m |g_perp|) it is held by

* vertical (cross-axis) springs k_i at x_i: the fuel-nozzle collar (two spheres on the nozzle
  cantilever, unilateral behind its radial clearance) and the hula ring (44 fingers:
  sum k_n cos^2 phi = n k_n / 2 for equally spaced linear fingers), each with an initial
  interference e_i (m, + pushing the liner up: a nozzle offset past the clearance);
* a rotational spring k_theta at the stops x_s: the three loaded fore-aft faces, seated by the
  axial load, resist the liner's pitch with k_theta = sum k_face,j z_j^2 (z_j their heights
  about the axis) and carry no cross-axis force (their normals are axial).

With u(x) = w + theta (x - x_s) the liner's displacement along the support direction (up,
against the weight), the reactions are R_i = k_i (e_i - u(x_i)) and the stops' moment
M = -k_theta theta, and equilibrium is

    sum_i R_i = W,        sum_i R_i (x_i - x_s) + M = W (x_cg - x_s)

two linear equations in (w, theta).  A unilateral support (the collar) that would pull is
dropped and the system solved again.  Special cases (checks of the form): with k_theta = 0 and
two springs the split is the lever rule, W (x_2 - x_cg) / (x_2 - x_1) at support 1, whatever the
stiffnesses; with one spring (the collar open: the hula alone) the hula carries all of W and
the stops the moment M = -W (x_h - x_cg), whatever the stiffnesses.

Reference: any text on statically indeterminate beams on elastic supports, e.g. Timoshenko &
Young, *Elements of Strength of Materials*, ch. 11 (the rigid bar on springs).  Units SI
(N, m, N/m, N m/rad)."""

from __future__ import annotations

import numpy as np


def beam_on_springs(x_m, k_n_per_m, weight_n: float, x_cg_m: float, *,
                    interference_m=None, unilateral=None, k_rot_n_m_per_rad: float = 0.0,
                    x_rot_m: float = 0.0) -> dict:
    """Static split of a rigid beam's weight between springs and a rotational spring.

    ``x_m``, ``k_n_per_m``: positions (m) and stiffnesses (N/m) of the cross-axis supports;
    ``interference_m``: each support's initial interference (m, default 0); ``unilateral``: bools,
    a support that cannot pull (a contact) is released when its reaction would be negative;
    ``k_rot_n_m_per_rad`` at ``x_rot_m``: the rotational spring (the seated stops).  Returns
    {"reactions_n": array, "moment_n_m": the rotational spring's moment on the beam,
    "w_m": u at x_rot, "theta_rad": the rotation, "engaged": bools}.  Raises ValueError when
    the supports cannot hold the beam (no spring and no rotational spring, or no spring)."""
    x = np.asarray(x_m, float)
    k = np.asarray(k_n_per_m, float)
    e = np.zeros_like(x) if interference_m is None else np.asarray(interference_m, float)
    uni = np.zeros(len(x), bool) if unilateral is None else np.asarray(unilateral, bool)
    d = x - x_rot_m
    d_cg = x_cg_m - x_rot_m
    on = np.ones(len(x), bool)
    for _ in range(len(x) + 1):
        kk = np.where(on, k, 0.0)
        if kk.sum() <= 0:
            raise ValueError("no engaged cross-axis support: the beam cannot be held")
        # sum k (e - w - th d) = W ; sum k d (e - w - th d) - k_rot th = W d_cg
        a = np.array([[kk.sum(), (kk * d).sum()],
                      [(kk * d).sum(), (kk * d * d).sum() + k_rot_n_m_per_rad]])
        b = np.array([(kk * e).sum() - weight_n, (kk * d * e).sum() - weight_n * d_cg])
        w, th = np.linalg.solve(a, b)
        r = kk * (e - w - th * d)
        pulling = on & uni & (r < 0)
        if not pulling.any():
            break
        on &= ~pulling
    return {"reactions_n": r, "moment_n_m": -k_rot_n_m_per_rad * th, "w_m": float(w),
            "theta_rad": float(th), "engaged": on.copy()}
