"""Wear laws: volume rate (m^3/s) of the wearing surface from load and tangential velocities.

Signature of every wear law (built-in or registered)::

    fn(load_n, rubbing_velocity_uv, slip_velocity_uv, params) -> volume rate, m^3/s, shape (n,)

* ``load_n`` (n,) N: the normal contact load L at n instants (or n contacts);
* ``rubbing_velocity_uv`` (n, 2) m/s: the rubbing velocity (tangential part of v_a - v_b at
  the contact point) in the wearing surface's own tangent axes (u, v);
* ``slip_velocity_uv`` (n, 2) m/s: the slip (true sliding) velocity in the same axes;
* ``params``: the contact's wear parameters as scalars: ``k``, ``k_v`` (only when given),
  ``hardness_pa``, ``velocity`` ("slip", the default, or "rubbing" as an opt-in), ``mu`` (the contact's kinetic friction
  coefficient unless set) and every entry of the contact's ``wear.params`` table.

The (u, v) axes are those of the contact's wear map (its body's frame, following the body);
a contact without a map has no surface axes and its law gets (speed, 0).  Speeds are the
norms of the (u, v) vectors.  For backward compatibility a 1-D array (or a
scalar) is accepted as speeds (m/s) instead of (n, 2) vectors; the direction-dependent
(orthotropic) form then needs vectors.

Archard, in the form of the GE combustor study (reference data "Wear"):
dW/dt = K L V / (3 H), K the dimensionless wear coefficient of the material pair and wear
type, L the load (N), V the sliding (slip) speed (m/s), H the hardness at the body temperature (Pa).
Many modern texts omit the 3 (dW/dt = K L V / H): a K taken from them is 3x off for this form.
"""

from __future__ import annotations

import math

import numpy as np

ARCHARD_FORM = "dW/dt = K L V / (3 H)"
ARCHARD_NOTE = (
    "combviz follows the GE combustor study's form of Archard's law, dW/dt = K L V / (3 H); "
    "many modern sources write dW/dt = K L V / H (no factor 3), so a K taken from them is "
    "3x off for this form"
)


def _vectors(v) -> np.ndarray | None:
    """(n, 2) (or (n, 3)) velocity vectors, or None when speeds were given."""
    a = np.asarray(v, float)
    return a if a.ndim == 2 else None


def _speed(v) -> np.ndarray:
    a = np.asarray(v, float)
    if a.ndim == 2:
        return np.linalg.norm(a, axis=1)
    return np.abs(a)


def _chosen(params, rubbing, slip):
    """The velocity the law uses: ``params['velocity']`` = 'slip' (default: the sliding
    velocity; a stuck contact does not wear) or 'rubbing' (an explicit opt-in: the relative
    velocity of the contact points, which includes the elastic deflection of stick springs and
    is therefore not sliding; the wear analysis flags it)."""
    which = params.get("velocity", "slip")
    if which not in ("rubbing", "slip"):
        raise ValueError(f"wear velocity must be 'rubbing' or 'slip', got {which!r}")
    return slip if which == "slip" else rubbing


def orthotropic_k(k_u, k_v, velocity_uv) -> np.ndarray:
    """K(theta) = K_u cos^2(theta) + K_v sin^2(theta), theta the angle of the velocity in the
    surface's (u, v) axes: cos(theta) = v_u/|v|.  velocity_uv (n, 2) m/s -> (n,) (-).
    Where the speed is zero the direction is undefined and K_u is returned (the rate is zero
    there anyway)."""
    v = np.asarray(velocity_uv, float)
    s2 = v[:, 0] ** 2 + v[:, 1] ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        c2 = np.where(s2 > 0, v[:, 0] ** 2 / s2, 1.0)
    return k_u * c2 + k_v * (1.0 - c2)


def archard(load_n, rubbing_velocity_uv, slip_velocity_uv, params):
    """Archard's law in the study's form: dW/dt = K L V / (3 H)  (m^3/s, shape (n,)).

    load_n (n,) N; rubbing_velocity_uv, slip_velocity_uv (n, 2) m/s in the wearing surface's
    (u, v) axes (speeds = norms; 1-D speeds also accepted); V is the slip (sliding) speed, or
    the rubbing speed with the opt-in ``params['velocity'] = 'rubbing'``.  A contact stuck over
    the window has V_slip = 0 and no Archard wear: the elastic deflection of its stick spring
    is not sliding.
    params: ``k`` (-) the wear coefficient (along u when orthotropic), ``hardness_pa`` H (Pa),
    optional ``k_v`` (-): orthotropic coefficient K(theta) = k cos^2(theta) + k_v sin^2(theta),
    theta the angle of the chosen velocity from the u axis (composites; needs (n, 2) vectors).
    Reference: J. F. Archard, J. Appl. Phys. 24 (1953) 981; the factor 3 as in the GE MS9001E
    combustor wear study (see the reference data; many modern texts omit it).
    """
    v = _chosen(params, rubbing_velocity_uv, slip_velocity_uv)
    speed = _speed(v)
    k = params["k"]
    k_v = params.get("k_v")
    if k_v is not None and k_v != k:
        vec = _vectors(v)
        if vec is None:
            raise ValueError("the orthotropic Archard law (k_v) needs (n, 2) velocity vectors")
        k = orthotropic_k(k, k_v, vec[:, :2])
    return k * np.asarray(load_n, float) * speed / (3.0 * params["hardness_pa"])


def abrasive_coefficient(params) -> float:
    """K_abr of the abrasive law: tan(theta)/pi from ``roughness_angle_rad`` (or
    ``roughness_angle_deg``), else ``k_abr``, else ``k``."""
    if "roughness_angle_rad" in params:
        return math.tan(float(params["roughness_angle_rad"])) / math.pi
    if "roughness_angle_deg" in params:
        return math.tan(math.radians(float(params["roughness_angle_deg"]))) / math.pi
    if "k_abr" in params:
        return float(params["k_abr"])
    return float(params["k"])


def abrasive(load_n, rubbing_velocity_uv, slip_velocity_uv, params):
    """Two-body abrasion (Rabinowicz): dW/dt = K_abr L V / H  (m^3/s, shape (n,)).

    The hard surface's asperities are cones of roughness angle theta (slope against the mean
    plane); each ploughs a groove, giving K_abr = tan(theta) / pi when the load is carried by
    the full projected circle of each cone (E. Rabinowicz, *Friction and Wear of Materials*,
    1965; some texts take only the front half of the circle, 2 tan(theta)/pi).  Typical
    theta: a few degrees for ground surfaces.  No factor 3.
    load_n (n,) N; velocities (n, 2) m/s in (u, v) (V = slip speed, or rubbing speed with the
    opt-in ``velocity = 'rubbing'``); params: ``roughness_angle_rad`` (or ``roughness_angle_deg``) or
    ``k_abr`` (-) (else ``k``), ``hardness_pa`` H of the abraded surface (Pa).
    """
    v = _chosen(params, rubbing_velocity_uv, slip_velocity_uv)
    k_abr = abrasive_coefficient(params)
    return k_abr * np.asarray(load_n, float) * _speed(v) / params["hardness_pa"]


def friction_energy(load_n, rubbing_velocity_uv, slip_velocity_uv, params):
    """Dissipated-energy wear law: dW/dt = alpha * mu * L * V_slip  (m^3/s, shape (n,)).

    The worn volume is proportional to the friction energy mu L V_slip dissipated in sliding
    (S. Fouvry, Ph. Kapsa, L. Vincent, Wear 200 (1996) 186; fretting).  load_n (n,) N;
    slip_velocity_uv (n, 2) m/s (its norm is V_slip; the rubbing velocity is unused, since
    elastic stick dissipates nothing); params: ``alpha_m3_per_j`` (m^3/J, energy wear
    coefficient), ``mu`` (-, default the contact's kinetic friction coefficient).
    """
    load = np.asarray(load_n, float)
    return params["alpha_m3_per_j"] * params["mu"] * load * _speed(slip_velocity_uv)
