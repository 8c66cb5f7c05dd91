"""Design data: what an engineer declares about an assembly.

Conventions (see README "Conventions"):

* SI inside. Every numeric value may be given as a string with units ("37.5 lbf"); a bare
  number is taken as SI in the unit its key names (``mass_kg``, ``gap_m``...).
* Every point and direction of a design is given in the **assembly frame**: the world frame
  at t = 0, before anything moves. A body's own frame is body-fixed and coincides with the
  assembly frame at t = 0, so a body-frame coordinate reads like an assembly coordinate plus
  the body's micro-motion.
* Inertia is about the centre of mass, in axes rotated from the assembly frame by
  ``inertia_axes_rpy_rad`` (roll-pitch-yaw, extrinsic x-y-z). ``products = "tensor"`` (default)
  means ``xy, xz, yz`` are the off-diagonal entries of the inertia tensor
  (I_xy = -integral(x*y dm)); ``products = "integral"`` means they are the product integrals
  integral(x*y dm) and are negated to build the tensor.
* Angles in radians (strings such as "13 deg" accepted). Harmonic phase is a lag:
  value = static + sum(A_k * sin(2 pi f_k t - phase_k)).
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from combviz.units import to_si

GROUND = "ground"


def _quantity(unit: str):
    def conv(v):
        return to_si(v, unit)

    return BeforeValidator(conv)


def Q(unit: str, **constraints):  # noqa: N802 - reads like a type
    """A float in ``unit`` (SI), accepting strings with units, with pydantic constraints."""
    return Annotated[float, _quantity(unit), Field(**constraints)]


def _vec3(unit: str):
    def conv(v):
        if not isinstance(v, list | tuple) or len(v) != 3:
            raise ValueError(f"expected a list of 3 values in {unit or 'no unit'}")
        return tuple(to_si(x, unit) for x in v)

    return Annotated[tuple[float, float, float], BeforeValidator(conv)]


PointM = _vec3("m")
VelM = _vec3("m/s")
AngVel = _vec3("rad/s")
AnglesRad = _vec3("rad")
Accel = _vec3("m/s**2")


def _direction(v):
    if not isinstance(v, list | tuple) or len(v) != 3:
        raise ValueError("expected a direction as a list of 3 numbers")
    vec = [to_si(x, "") for x in v]
    n = math.sqrt(sum(x * x for x in vec))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError("expected a non-zero direction vector")
    return tuple(x / n for x in vec)


Direction = Annotated[tuple[float, float, float], BeforeValidator(_direction)]
def _not_bool(v):
    # TOML's true/false is not a number (pydantic would read true as 1)
    if isinstance(v, bool):
        raise ValueError(f"{str(v).lower()} is a boolean; expected a number or a quantity string")
    if isinstance(v, int) and abs(v) > 2**1023:  # a TOML integer of hundreds of digits
        raise ValueError(f"an integer of {len(str(abs(v)))} digits is beyond the largest number "
                         "(about 1.8e308); expected a number or a quantity string")
    return v


Scalarish = Annotated[float | int | str, BeforeValidator(_not_bool)]
# a count (of cans, stops, cycles ...): true is no count either (pydantic would read it as 1)
Int = Annotated[int, BeforeValidator(_not_bool)]


class Strict(BaseModel):
    """Every declared model: unknown keys refused, and no float anywhere may be NaN or
    infinite (TOML writes them ``nan``, ``inf``; ``1e309`` reads as inf): a non-finite number
    is never a physical value, and inside the engine it only surfaces later as a divergence
    blamed on the time step.  Quantity strings are checked in ``units.to_si``."""

    model_config = ConfigDict(extra="forbid", frozen=True, str_strip_whitespace=True,
                              allow_inf_nan=False)


# --------------------------------------------------------------------------- materials


class Material(Strict):
    """Elastic constants and hardness.  ``hardness_table`` names a hardness-temperature table
    in assets/materials/ (file stem) or a path; ``hardness_pa`` is a fixed value; with neither,
    wear uses the reference's back-computed default (0.78 GPa, see combviz.wear)."""

    youngs_modulus_pa: Q("Pa", gt=0) = 200e9
    poisson_ratio: Q("", ge=0, lt=0.5) = 0.3
    hardness_pa: Q("Pa", gt=0) | None = None
    hardness_table: str | None = None
    note: str = ""

    @model_validator(mode="after")
    def _check_table(self):
        if self.hardness_table is not None:
            from combviz.design.assets import find_table

            find_table(self.hardness_table)  # ValueError naming the available tables
        return self


# --------------------------------------------------------------------------- bodies


class Inertia(Strict):
    xx: Q("kg*m**2", gt=0)
    yy: Q("kg*m**2", gt=0)
    zz: Q("kg*m**2", gt=0)
    xy: Q("kg*m**2") = 0.0
    xz: Q("kg*m**2") = 0.0
    yz: Q("kg*m**2") = 0.0


def rpy_matrix(rpy: tuple[float, float, float]) -> np.ndarray:
    """Rotation matrix of extrinsic x-y-z (roll, pitch, yaw) angles: R = Rz(y) Ry(p) Rx(r)."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# the heaviest body a design may declare: heavier than any part that rubs in a machine combviz
# models (a combustor liner is 20 kg, a transition piece 40-100 kg), and its weight (1e7 N) is
# the largest preload a contact accepts (Contact.preload_n); 1e300 kg only overflows the engine
MAX_BODY_MASS_KG = 1e6
# the lightest: a milligram, lighter than any part (a hula finger is tens of grams); below it
# the time-step check's sqrt(k/m) overflows (a seal of 1e-320 kg ran, "dt*omega = inf")
MIN_BODY_MASS_KG = 1e-6


def _not_below_a_mg(m: float) -> float:
    if m < MIN_BODY_MASS_KG:
        raise ValueError(f"mass_kg {m:.3g} is below {MIN_BODY_MASS_KG:g} kg (a milligram), "
                         "lighter than any part: expected a body's mass in kg")
    return m


class Body(Strict):
    mass_kg: Annotated[Q("kg", gt=0, le=MAX_BODY_MASS_KG), AfterValidator(_not_below_a_mg)]
    com_m: PointM = (0.0, 0.0, 0.0)
    inertia_kg_m2: Inertia
    inertia_axes_rpy_rad: AnglesRad = (0.0, 0.0, 0.0)
    products: Literal["tensor", "integral"] = "tensor"
    velocity_m_s: VelM = (0.0, 0.0, 0.0)
    angular_velocity_rad_s: AngVel = (0.0, 0.0, 0.0)
    note: str = ""

    @model_validator(mode="after")
    def _check_inertia(self):
        t = self.inertia_tensor_axes()
        w = np.linalg.eigvalsh(t)
        if w[0] <= 0:
            raise ValueError(
                f"inertia tensor is not positive definite (principal moments {w.tolist()} kg*m^2); "
                "check the products of inertia and their sign convention ('products')"
            )
        if w[0] + w[1] < w[2] * (1 - 1e-9):
            raise ValueError(
                f"principal moments {w.tolist()} kg*m^2 violate the triangle inequality "
                "I1 + I2 >= I3 that every real body satisfies"
            )
        return self

    def inertia_tensor_axes(self) -> np.ndarray:
        """Inertia tensor about the COM in the inertia axes (kg m^2)."""
        i = self.inertia_kg_m2
        s = -1.0 if self.products == "integral" else 1.0
        return np.array(
            [
                [i.xx, s * i.xy, s * i.xz],
                [s * i.xy, i.yy, s * i.yz],
                [s * i.xz, s * i.yz, i.zz],
            ]
        )

    def inertia_tensor_assembly(self) -> np.ndarray:
        """Inertia tensor about the COM in assembly axes (kg m^2)."""
        r = rpy_matrix(self.inertia_axes_rpy_rad)
        return r @ self.inertia_tensor_axes() @ r.T


# --------------------------------------------------------------------------- joints

JOINT_DOFS = {
    "fixed": (),
    "pin": ("r",),
    "slider": ("t",),
    "cylindrical": ("t", "r"),
    "spherical": ("r", "r", "r"),
    "universal": ("r", "r"),
    "planar": ("t", "t", "r"),
}
_DOF_UNITS = {
    "stiffness": {"t": "N/m", "r": "N*m/rad"},
    "damping": {"t": "N*s/m", "r": "N*m*s/rad"},
    "breakaway": {"t": "N", "r": "N*m"},
    "rest_position": {"t": "m", "r": "rad"},
}


class ChainDof(Strict):
    """One DOF of a ``chain`` joint: a slider (translation) or a pin (rotation) on ``axis``."""

    type: Literal["slider", "pin"]
    axis: Direction


class Joint(Strict):
    """A joint from ``parent`` to ``child``; its per-DOF values are lists (or one value for all).

    DOF order: pin [rotation about axis]; slider [translation along axis]; cylindrical
    [translation, rotation] about axis; universal [rotation about axis, rotation about axis2];
    planar [translation along axis2, translation along axis x axis2, rotation about axis]
    (axis is the plane normal); chain: the listed sliders and pins in order (e.g. the
    combustor's aft mount: slider, slider, pin); spherical [rotation about axis2 x axis, axis2, axis... ] built
    as three orthogonal revolute axes (axis, axis2, axis x axis2) - a gimbal, fine for the
    small rotations combviz deals with.
    Springs act about the rest position: force = -stiffness*(q - rest_position) - damping*dq/dt.
    Break-away friction holds the DOF until the applied force/torque exceeds ``breakaway``,
    then resists sliding with the same value (static = kinetic).
    """

    type: Literal["fixed", "pin", "slider", "cylindrical", "spherical", "universal", "planar", "chain"]
    parent: str
    child: str
    origin_m: PointM
    axis: Direction = (0.0, 0.0, 1.0)
    axis2: Direction | None = None
    chain: list[ChainDof] = Field(default_factory=list)
    stiffness: Scalarish | list[Scalarish] = 0.0
    damping: Scalarish | list[Scalarish] = 0.0
    breakaway: Scalarish | list[Scalarish] = 0.0
    rest_position: Scalarish | list[Scalarish] = 0.0
    note: str = ""

    @property
    def dofs(self) -> tuple[str, ...]:
        if self.type == "chain":
            return tuple("t" if d.type == "slider" else "r" for d in self.chain)
        return JOINT_DOFS[self.type]

    @model_validator(mode="after")
    def _check(self):
        if self.parent == self.child:
            raise ValueError(f"parent and child are the same body '{self.child}'")
        if self.child == GROUND:
            raise ValueError("the ground cannot be a joint's child; make it the parent")
        if (self.type == "chain") != bool(self.chain):
            raise ValueError("a 'chain' joint needs a non-empty 'chain' list (and only it has one)")
        if self.type in ("universal", "planar", "spherical"):
            a2 = self.axis2 if self.axis2 is not None else _perpendicular(self.axis)
            if abs(float(np.dot(a2, self.axis))) > 1e-6:
                raise ValueError(f"axis2 {a2} must be perpendicular to axis {self.axis}")
        for name in _DOF_UNITS:
            self.dof_values(name)
        for b in self.dof_values("breakaway"):
            if b < 0:
                raise ValueError(f"breakaway must be >= 0, got {b}")
        for n in ("stiffness", "damping"):
            for v in self.dof_values(n):
                if v < 0:
                    raise ValueError(f"{n} must be >= 0, got {v}")
        return self

    def dof_values(self, name: str) -> list[float]:
        raw = getattr(self, name)
        n = len(self.dofs)
        vals = raw if isinstance(raw, list) else [raw] * n
        if len(vals) != n:
            raise ValueError(f"{name} has {len(vals)} values; a {self.type} joint has {n} DOF(s)")
        out = []
        for i, (v, kind) in enumerate(zip(vals, self.dofs, strict=True)):
            try:
                out.append(to_si(v, _DOF_UNITS[name][kind]))
            except ValueError as exc:
                raise ValueError(f"{name}[{i}]: {exc}") from None
        return out

    def dof_axes(self) -> list[np.ndarray]:
        """Axes of the DOFs in the assembly frame, in DOF order."""
        a = np.array(self.axis)
        a2 = np.array(self.axis2) if self.axis2 is not None else _perpendicular(self.axis)
        a3 = np.cross(a, a2)
        if self.type == "chain":
            return [np.array(d.axis) for d in self.chain]
        return {
            "fixed": [],
            "pin": [a],
            "slider": [a],
            "cylindrical": [a, a],
            "universal": [a, a2],
            "planar": [a2, a3, a],
            "spherical": [a, a2, a3],
        }[self.type]


def _perpendicular(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    trial = np.array([1.0, 0.0, 0.0]) if abs(v[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    p = trial - v * np.dot(trial, v)
    return p / np.linalg.norm(p)


# --------------------------------------------------------------------------- spring elements


class Spring(Strict):
    """Spring-damper between a point on body_a and a point on body_b (either may be ground).

    kind "axial": force along the line between the points, f = k (L - L0) + c dL/dt
    (tension positive), L0 = free_length_m or the assembled length, plus preload_n.
    kind "bushing": linear in the displacement of point_b relative to point_a along the three
    axes of body_a's frame (the assembly axes at t = 0): f_b = -K d - C dd/dt.
    """

    kind: Literal["axial", "bushing"] = "axial"
    body_a: str
    body_b: str
    point_a_m: PointM
    point_b_m: PointM
    stiffness_n_per_m: Q("N/m", ge=0) | _vec3("N/m") = 0.0
    damping_n_s_per_m: Q("N*s/m", ge=0) | _vec3("N*s/m") = 0.0
    free_length_m: Q("m", ge=0) | None = None
    preload_n: Q("N") = 0.0
    # a bushing's three axes (rows, unit, orthogonal, in the assembly frame); None: x, y, z
    axes: tuple[_vec3(""), _vec3(""), _vec3("")] | None = Field(
        None, description="bushing only: its three axes (orthonormal rows, assembly frame), fixed "
        "to body_a; the stiffness, damping and rotational values act along/about them "
        "(default: the assembly x, y, z)")
    rotational_stiffness_n_m_per_rad: _vec3("N*m/rad") = Field(
        (0.0, 0.0, 0.0), description="bushing only: torque per radian of small relative rotation "
        "of body_b against body_a about each axis (e.g. a beam's bending EI/l and torsion GJ/l)")
    rotational_damping_n_m_s_per_rad: _vec3("N*m*s/rad") = Field(
        (0.0, 0.0, 0.0), description="bushing only: torque per rad/s of relative angular "
        "velocity about each axis")
    note: str = ""

    @model_validator(mode="after")
    def _check(self):
        if self.kind == "axial" and (self.axes is not None
                                     or any(self.rotational_stiffness_n_m_per_rad)
                                     or any(self.rotational_damping_n_m_s_per_rad)):
            raise ValueError("axes and rotational stiffness/damping belong to a bushing "
                             "(kind = 'bushing'), not an axial spring")
        if min(self.rotational_stiffness_n_m_per_rad) < 0 or min(self.rotational_damping_n_m_s_per_rad) < 0:
            raise ValueError("rotational stiffness and damping must be >= 0")
        if self.axes is not None:
            ax = np.asarray(self.axes, float)
            if np.abs(ax @ ax.T - np.eye(3)).max() > 1e-6:
                raise ValueError(f"bushing axes {ax.tolist()} are not orthonormal rows")
        if self.body_a == self.body_b:
            raise ValueError(f"body_a and body_b are the same body '{self.body_a}'")
        for name in ("stiffness_n_per_m", "damping_n_s_per_m"):
            v = getattr(self, name)
            if isinstance(v, tuple):
                if self.kind == "axial":
                    raise ValueError(f"{name} of an axial spring is one value, not a list")
                if min(v) < 0:
                    raise ValueError(f"{name} must be >= 0, got {v}")
        if self.kind == "axial":
            length = float(np.linalg.norm(np.subtract(self.point_b_m, self.point_a_m)))
            if length < 1e-9 and (self.free_length_m or 0) == 0:
                raise ValueError("an axial spring needs distinct points (use kind = 'bushing')")
        return self

    def vec(self, name: str) -> tuple[float, float, float]:
        v = getattr(self, name)
        return v if isinstance(v, tuple) else (v, v, v)


# --------------------------------------------------------------------------- contacts

CONTACT_TYPES = ("sphere_sphere", "sphere_plane", "sphere_in_bore", "sphere_cylinder")


class SphereFeature(Strict):
    """The sphere (or point, radius 0) on body_a."""

    center_m: PointM
    radius_m: Q("m", ge=0)


class Feature(Strict):
    """The feature on body_b: a sphere, a plane, a hollow cylinder (bore) or a cylinder/line."""

    center_m: PointM | None = None  # sphere
    point_m: PointM | None = None  # plane point, or a point on the axis of a bore/cylinder
    radius_m: Q("m", ge=0) | None = None  # sphere, bore (inner), cylinder (0 = line)
    normal: Direction | None = None  # plane: points out of body_b's material
    axis: Direction | None = None  # bore / cylinder axis
    half_length_m: Q("m", gt=0) | None = None  # bore / cylinder extent about point_m


class NormalLaw(Strict):
    """Normal force law. linear: F = k d + c dd/dt; hertz: F = k_h d^1.5 + c dd/dt.

    For hertz, ``hertz_n_per_m1_5`` may be given, else it is computed from the materials'
    E and nu and the contact curvature: k_h = 4/3 E* sqrt(R_eq).  F is never negative.
    ``hertz_geometry`` (sphere_in_bore, sphere_cylinder: an elliptical contact): ``"elliptical"``
    the exact Hertz ellipse (elliptic integrals; laws.normal.HertzEllipse), ``"greenwood"`` a
    circle of Greenwood's radius (kappa_1 kappa_2)^(-1/2) (4.4 % more approach at r2/r1 = 1.2);
    it also sizes the patch behind Mindlin's tangential stiffness, whatever the law.
    ``series_stiffness_n_per_m`` (hertz): the structure behind the contact (e.g. a bracket in
    bending), a linear spring in series: delta = (F/k_h)^(2/3) + F/k_s.
    """

    law: str = "linear"
    stiffness_n_per_m: Q("N/m", gt=0) | None = None
    hertz_n_per_m1_5: Q("N/m**1.5", gt=0) | None = None
    hertz_geometry: Literal["elliptical", "greenwood"] = "elliptical"
    series_stiffness_n_per_m: Q("N/m", gt=0) | None = None
    damping_n_s_per_m: Q("N*s/m", ge=0) = 0.0
    params: dict[str, float] = Field(default_factory=dict)


class FrictionLaw(Strict):
    """Friction law. bristle: elasto-plastic stick spring (stiffness, mu_static, mu_kinetic);
    stiction: rigid Coulomb friction (stick exactly, slide at mu_kinetic N); coulomb:
    regularized Coulomb mu_kinetic*N*tanh(|v|/v_eps); none: frictionless.  bristle, stiction
    and coulomb are solved implicitly over all contacts each step (no stability limit);
    bristle_explicit and coulomb_explicit evaluate each contact from the state at the start of
    the step (see combviz.laws.friction).

    ``tangential_stiffness`` of the bristle law's stick spring: ``"fixed"`` =
    ``stiffness_n_per_m``; ``"mindlin"`` = the contact's own initial tangential stiffness
    k_M = 8 G* a at the current normal load N (Mindlin 1949; Johnson, Contact Mechanics, eq. 7.40),
    with a = (3 N R / 4 E*)^(1/3) the Hertz contact radius (R the contact's equivalent radius,
    E* and G* from the contact's ``materials``: 1/G* = (2-nu1)/G1 + (2-nu2)/G2), in series with
    the structure behind the contact, ``series_stiffness_n_per_m`` (none: rigid).  An elliptical
    patch (sphere_in_bore, sphere_cylinder, ``normal.hertz_geometry = "elliptical"``): the exact
    stuck-ellipse stiffness, also ~ N^(1/3), for a force along the bore's/cylinder's axis
    (laws.normal.contact_mindlin_coefficient).

    Anisotropic structure (a clip finger, a leaf): ``series_stiffness_n_per_m = [k_axis,
    k_perp]`` with ``series_axis`` (a direction in the design frame at assembly, carried with
    body a): the stick spring (Mindlin, or the fixed ``stiffness_n_per_m``: unlike the scalar
    series stiffness, the pair applies to both) is in series with k_axis along the axis
    projected into the tangent plane, and with k_perp across it (the 2x2 stick stiffness is diagonal
    in that basis; the friction limit stays isotropic, |f| <= mu N, sliding by radial return in
    force space: combviz.laws.friction.bristle_aniso_scalar)."""

    law: str = "bristle"
    mu_static: Q("", ge=0, le=5) = 0.3
    mu_kinetic: Q("", ge=0, le=5) | None = None
    stiffness_n_per_m: Q("N/m", gt=0) = 1.0e7
    tangential_stiffness: Literal["fixed", "mindlin"] = "fixed"
    series_stiffness_n_per_m: (Q("N/m", gt=0) | tuple[Q("N/m", gt=0), Q("N/m", gt=0)]
                               | None) = None
    series_axis: tuple[float, float, float] | None = None
    damping_n_s_per_m: Q("N*s/m", ge=0) = 0.0
    v_eps_m_s: Q("m/s", gt=0) = 1.0e-3
    params: dict[str, float] = Field(default_factory=dict)

    @property
    def mu_k(self) -> float:
        return self.mu_static if self.mu_kinetic is None else self.mu_kinetic

    @model_validator(mode="after")
    def _check(self):
        if self.mu_kinetic is not None and self.mu_kinetic > self.mu_static:
            raise ValueError(
                f"mu_kinetic {self.mu_kinetic} is above mu_static {self.mu_static}; "
                "expected mu_kinetic <= mu_static"
            )
        pair = isinstance(self.series_stiffness_n_per_m, tuple)
        if pair and self.series_axis is None:
            raise ValueError("series_stiffness_n_per_m = [k_axis, k_perp] needs series_axis (the "
                             "axis k_axis acts along, design frame, carried with body a)")
        if self.series_axis is not None:
            if not pair:
                raise ValueError("series_axis is given but series_stiffness_n_per_m is not a pair "
                                 "[k_axis, k_perp]; expected both or neither")
            if math.sqrt(sum(c * c for c in self.series_axis)) <= 0.0:
                raise ValueError(f"series_axis {list(self.series_axis)} is zero; expected a "
                                 "direction")
        return self


class WearMap(Strict):
    """A grid on one body's contact surface, in that surface's own coordinates: centred at
    ``origin_m`` with in-surface axes ``u_axis``, ``v_axis`` (assembly frame at t = 0, carried
    by the body), ``size_m`` = (extent along u, along v), ``cells`` = (nu, nv).  Wear is spread
    over a contact patch of ``patch_radius_m`` around each instantaneous contact point.

    ``projection = "plane"``: u, v are the projections of the contact point on the axes.
    ``projection = "cylinder"``: the surface is a cylinder about the line through
    ``axis_point_m`` along ``v_axis``, unrolled: u = arc length R*phi from ``origin_m`` (a point
    on the surface, at radius R) in the ``u_axis`` (tangent) sense, v = axial distance; a grid
    whose u extent is the whole circumference (2 pi R) wraps around.
    ``surface`` names a surface shared by several contacts (e.g. the TP's hula land under all
    44 fingers): their wear adds on one grid, defined by the first contact naming it (the
    others must give the same body, size, cells and projection; their origin/axes, e.g. turned
    by a pattern, only orient their own wear law's u, v axes)."""

    body: Literal["a", "b"] = "a"
    origin_m: PointM
    u_axis: Direction
    v_axis: Direction
    size_m: tuple[Q("m", gt=0), Q("m", gt=0)]
    cells: tuple[Annotated[int, Field(ge=2, le=512)], Annotated[int, Field(ge=2, le=512)]] = (41, 41)
    patch_radius_m: Q("m", gt=0) | None = None
    surface: str = ""
    projection: Literal["plane", "cylinder"] = "plane"
    axis_point_m: PointM | None = None

    @model_validator(mode="after")
    def _check(self):
        if abs(float(np.dot(self.u_axis, self.v_axis))) > 1e-6:
            raise ValueError(f"u_axis {self.u_axis} and v_axis {self.v_axis} must be perpendicular")
        if self.projection == "cylinder":
            if self.axis_point_m is None:
                raise ValueError("a cylinder map needs axis_point_m (a point on the cylinder axis)")
            r = np.subtract(self.origin_m, self.axis_point_m)
            r = r - np.dot(r, self.v_axis) * np.asarray(self.v_axis)
            if np.linalg.norm(r) < 1e-9:
                raise ValueError("a cylinder map's origin_m must lie off the axis (on the surface)")
            if abs(float(np.dot(r / np.linalg.norm(r), self.u_axis))) > 1e-3:
                raise ValueError(
                    f"u_axis {self.u_axis} must be tangent to the cylinder at origin_m "
                    "(perpendicular to the radius there)"
                )
        return self


def _temperature_k(v):
    """A temperature in kelvin from a number (K) or a string such as "800 degC", "1450 degF"."""
    if isinstance(v, str):
        import re

        from combviz.units import convert

        m = re.fullmatch(r"\s*([-+]?[0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(\S.*)?", v)
        if m is None:
            raise ValueError(f"cannot read '{v}' as a temperature")
        unit = (m.group(2) or "K").strip()
        try:
            return convert(float(m.group(1)), unit, "K")
        except Exception:  # pint raises many kinds
            raise ValueError(f"'{v}' is not a temperature (expected e.g. '800 degC' or 1073 K)") from None
    return to_si(v, "K")


TemperatureK = Annotated[float, BeforeValidator(_temperature_k), Field(gt=0)]


class WearSpec(Strict):
    """How a contact wears.  ``law`` names a wear law (archard, abrasive, friction_energy or a
    registered one); ``k`` is the wear coefficient (along the map's u axis when ``k_v`` gives a
    different one along v: orthotropic, which needs the ``map`` for its axes); ``side`` the
    body whose surface wears (its material gives the hardness at ``temperature_k``, which
    accepts "800 degC"); ``hardness_pa`` overrides the material; ``velocity`` which speed the
    law uses: "slip" (default, the sliding velocity) or "rubbing" (opt-in, flagged in the
    outputs: the contact points' relative velocity, elastic deflection included); ``component`` the part whose wear limit applies; ``params`` extra law
    parameters (abrasive: ``roughness_angle_rad`` or ``k_abr``; friction_energy:
    ``alpha_m3_per_j``, optional ``mu``)."""

    law: str = "archard"
    k: Q("", ge=0, le=1) = 5e-4
    k_v: Q("", ge=0, le=1) | None = None
    velocity: Literal["rubbing", "slip"] = "slip"
    side: Literal["a", "b"] = "a"
    component: str = ""
    temperature_k: TemperatureK | None = None
    hardness_pa: Q("Pa", gt=0) | None = None
    params: dict[str, float] = Field(default_factory=dict)
    map: WearMap | None = None

    @model_validator(mode="after")
    def _check(self):
        from combviz.laws.registry import WEAR_LAWS

        if self.law not in WEAR_LAWS:
            raise ValueError(
                f"unknown wear law '{self.law}'; expected one of {sorted(WEAR_LAWS)} or a law "
                "registered with combviz.laws.register_wear_law"
            )
        if self.law == "friction_energy" and "alpha_m3_per_j" not in self.params:
            raise ValueError("wear law 'friction_energy' needs params.alpha_m3_per_j (m^3/J)")
        if self.k_v is not None and self.k_v != self.k and self.map is None:
            raise ValueError("an orthotropic wear coefficient (k_v) needs wear.map for its u, v axes")
        return self


class Component(Strict):
    """A wearing part and its limit.  Depth from worn volume: over a fixed worn footprint
    (``footprint_area_m2``: depth = V / A) or, for a crowned (spherical) surface worn flat,
    the removed spherical cap V = pi h^2 (R - h/3) (``crown_radius_m``: h solved exactly;
    h = sqrt(V / (pi R)) for h << R).  ``limit_m`` is the allowed depth.

    ``footprint_area_m2`` is **per junction**: each junction of the component wears its own
    footprint of that area (the reference's 0.2 x 7.5 in is one floating-seal contact), so the
    component's footprint is (number of its junctions) x ``footprint_area_m2``.  A crown is
    per junction too (each finger its own crown and its own criterion).
    ``part_size_m``: the part's thickness along the worn direction (a depth beyond it is not
    physical: the part is worn through), checked and reported when given."""

    limit_m: Q("m", gt=0) | None = None
    footprint_area_m2: Q("m**2", gt=0) | None = None
    crown_radius_m: Q("m", gt=0) | None = None
    part_size_m: Q("m", gt=0) | None = None
    note: str = ""

    @model_validator(mode="after")
    def _check(self):
        if self.footprint_area_m2 is not None and self.crown_radius_m is not None:
            raise ValueError("give footprint_area_m2 or crown_radius_m, not both")
        return self


class Contact(Strict):
    type: Literal["sphere_sphere", "sphere_plane", "sphere_in_bore", "sphere_cylinder"]
    body_a: str
    body_b: str
    a: SphereFeature
    b: Feature
    clearance_m: Q("m", ge=0, le=0.05) | None = None
    preload_n: Q("N", ge=0, le=1e7) | None = None
    normal: NormalLaw = NormalLaw()
    friction: FrictionLaw = FrictionLaw()
    materials: tuple[str, str] | None = None
    group: str = ""
    junction: str = ""  # sub-contacts of one junction share it (default: the contact itself)
    wear: WearSpec | None = None
    note: str = ""

    @model_validator(mode="after")
    def _check(self):
        if self.body_a == self.body_b:
            raise ValueError(f"body_a and body_b are the same body '{self.body_a}'")
        if self.clearance_m is not None and self.preload_n is not None:
            raise ValueError("give clearance_m or preload_n, not both")
        need = {
            "sphere_sphere": ("center_m", "radius_m"),
            "sphere_plane": ("point_m", "normal"),
            "sphere_in_bore": ("point_m", "axis", "radius_m"),
            "sphere_cylinder": ("point_m", "axis", "radius_m"),
        }[self.type]
        missing = [k for k in need if getattr(self.b, k) is None]
        if missing:
            raise ValueError(f"a {self.type} contact needs b.{', b.'.join(missing)}")
        if self.type == "sphere_in_bore" and self.b.radius_m <= self.a.radius_m:
            raise ValueError(
                f"bore radius {self.b.radius_m} m must exceed the sphere radius {self.a.radius_m} m"
            )
        if self.normal.law == "linear" and self.normal.stiffness_n_per_m is None:
            raise ValueError("normal.law = 'linear' needs normal.stiffness_n_per_m")
        if (
            self.normal.law == "hertz"
            and self.normal.hertz_n_per_m1_5 is None
            and self.materials is None
        ):
            raise ValueError("normal.law = 'hertz' needs normal.hertz_n_per_m1_5 or materials")
        if self.normal.law == "hertz" and self.a.radius_m == 0 and self.normal.hertz_n_per_m1_5 is None:
            raise ValueError("a Hertz contact of a point (radius 0) needs hertz_n_per_m1_5")
        return self


# --------------------------------------------------------------------------- loads


def _sign_of(v) -> float:
    """The sign of a number or of a quantity string's number (its unit is the load's)."""
    if isinstance(v, str):
        from combviz.units import parse_quantity

        return math.copysign(1.0, parse_quantity(v)[0]) if parse_quantity(v)[0] else 0.0
    return math.copysign(1.0, float(v)) if v else 0.0


class Harmonic(Strict):
    amplitude: Scalarish | None = None  # 0-to-peak, in the load's unit
    peak_to_peak: Scalarish | None = None
    frequency_hz: Q("Hz", ge=0, le=1e5)
    phase_rad: Q("rad") = 0.0

    @model_validator(mode="after")
    def _check(self):
        if (self.amplitude is None) == (self.peak_to_peak is None):
            raise ValueError("give exactly one of amplitude or peak_to_peak")
        for name in ("amplitude", "peak_to_peak"):
            v = getattr(self, name)
            if v is not None and _sign_of(v) < 0:
                raise ValueError(f"{name} {v!r} is negative; expected a size >= 0 (a phase_rad "
                                 "of pi gives the opposite sign)")
        return self


class CsvSignal(Strict):
    """A measured time series: column ``time_column`` in seconds, ``value_column`` in ``unit``."""

    file: str
    time_column: Int = Field(0, ge=0)
    value_column: Int = Field(1, ge=0)
    unit: str = ""
    periodic: bool = True
    scale: float = 1.0


LOAD_UNITS = {"force": "N", "torque": "N*m", "pressure": "Pa"}


class Load(Strict):
    """A force, torque or pressure (times area) on a body.

    value(t) = ramp(t) * (static + sum_k A_k sin(2 pi f_k t - phase_k) + csv(t)); a force acts
    at point_m (default: the body's COM) along ``direction``; ``frame = "body"`` turns the
    direction with the body, ``"world"`` keeps it fixed. A pressure is multiplied by area_m2.
    """

    body: str
    kind: Literal["force", "torque", "pressure"] = "force"
    direction: Direction
    frame: Literal["body", "world"] = "body"
    point_m: PointM | None = None
    static: Scalarish = 0.0
    harmonics: list[Harmonic] = Field(default_factory=list)
    csv: CsvSignal | None = None
    area_m2: Q("m**2", gt=0) | None = None
    ramp: bool = True
    note: str = ""

    @model_validator(mode="after")
    def _check(self):
        if self.kind == "pressure" and self.area_m2 is None:
            raise ValueError("a pressure load needs area_m2")
        if self.kind != "pressure" and self.area_m2 is not None:
            raise ValueError("area_m2 is only for kind = 'pressure'")
        if self.kind == "torque" and self.point_m is not None:
            raise ValueError("a torque has no point of application; remove point_m")
        self.static_si()
        self.harmonics_si()
        if self.csv is not None and self.csv.unit:
            try:
                to_si(f"1 {self.csv.unit}", LOAD_UNITS[self.kind])
            except ValueError as exc:
                raise ValueError(f"csv.unit: {exc}") from None
        return self

    @property
    def unit(self) -> str:
        return LOAD_UNITS[self.kind]

    def static_si(self) -> float:
        try:
            return to_si(self.static, self.unit)
        except ValueError as exc:
            raise ValueError(f"static: {exc}") from None

    def harmonics_si(self) -> list[tuple[float, float, float]]:
        """(amplitude 0-peak in SI, frequency Hz, phase lag rad) per harmonic."""
        out = []
        for i, h in enumerate(self.harmonics):
            try:
                if h.amplitude is not None:
                    amp = to_si(h.amplitude, self.unit)
                else:
                    amp = 0.5 * to_si(h.peak_to_peak, self.unit)
            except ValueError as exc:
                raise ValueError(f"harmonics[{i}]: {exc}") from None
            out.append((amp, h.frequency_hz, h.phase_rad))
        return out


class Accelerometer(Strict):
    """Specific force (a - g) at a body point along a body-fixed direction, m/s^2; a is the
    backward difference of the point's velocity over the last step (it lags by dt/2)."""

    body: str
    point_m: PointM
    direction: Direction
    note: str = ""


# --------------------------------------------------------------------------- run settings


class Run(Strict):
    duration_s: Q("s", gt=0, le=3600) = 0.2
    dt_s: Q("s", ge=1e-7, le=1e-2) = 5e-5
    steady_window_s: Q("s", gt=0) | None = None
    ramp_s: Q("s", ge=0) = 0.0
    cycle_s: Q("s", gt=0) | None = None
    steady_tolerance: float = Field(0.02, gt=0, lt=1)
    # stop the run once steady: duration_s is then the longest it may run; after every block
    # of steady_block_cycles cycles past the ramp, two successive block-to-block changes of
    # every contact's mean L*V and L within stop_tolerance end it (window: the last 2 blocks)
    stop_when_steady: bool = False
    steady_block_cycles: Int = Field(8, ge=1, le=1000)
    stop_tolerance: float = Field(0.005, gt=0, lt=1)
    sample_rate_hz: Q("Hz", gt=0) | None = None
    service_hours: Q("hour", gt=0) = 8000.0  # hours (a number is hours; "1 year" converts)
    # the overlap a contact may reach (checked as assembled, while settling and every step): the
    # contact laws are laws of small elastic indentations (microns for the Hertz stops, about a
    # millimetre for a deflected hula finger); 10 mm is no contact but parts inside each other
    max_penetration_m: Q("m", gt=0, le=0.01) = 1e-3
    max_speed_m_s: Q("m/s", gt=0) = 10.0
    outputs: list[Literal["summary", "contacts", "timeseries", "report"]] = Field(
        default_factory=lambda: ["summary", "contacts", "timeseries", "report"]
    )

    @model_validator(mode="after")
    def _check(self):
        if self.dt_s >= self.duration_s:
            raise ValueError(f"dt_s {self.dt_s} must be smaller than duration_s {self.duration_s}")
        if self.duration_s / self.dt_s > 5e7:
            raise ValueError(
                f"duration_s / dt_s = {self.duration_s / self.dt_s:.3g} steps; expected at most 5e7"
            )
        if self.steady_window_s is not None and self.steady_window_s > self.duration_s:
            raise ValueError(
                f"steady_window_s {self.steady_window_s} exceeds duration_s {self.duration_s}"
            )
        # the loads ramp on over ramp_s and the figures are means over the steady window after
        # it: a ramp as long as the run leaves no steady state to read (ramp_s 1000 s in a
        # 0.6 s run gave an interval 1,850x the demo's, with exit 0)
        if self.ramp_s >= self.duration_s:
            raise ValueError(f"run.ramp_s = {self.ramp_s} does not fit in duration_s "
                             f"{self.duration_s}; expected ramp_s below duration_s (the loads "
                             "ramp on over ramp_s, the figures are read after it)")
        if self.steady_window_s is not None and (self.ramp_s + self.steady_window_s
                                                 > self.duration_s * (1 + 1e-12)):
            raise ValueError(f"run.ramp_s = {self.ramp_s}: with steady_window_s "
                             f"{self.steady_window_s} it "
                             f"exceeds duration_s {self.duration_s}; expected the steady "
                             "window to fit after the ramp")
        return self

    @property
    def service_h(self) -> float:
        return self.service_hours


class InitialBody(Strict):
    """A body's pose at the start of the run: COM position (world) and the rotation of its body
    frame from the assembly frame (quaternion x, y, z, w)."""
    com_m: PointM
    quaternion_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


class Settle(Strict):
    """Start the run from the installed state: the static equilibrium under gravity and the
    static loads, found before the dynamics by damped relaxation with the design's own laws
    (dynamic loads off, every velocity decaying at ``damping_rate_per_s``) until the largest
    residual force on a body is below ``tolerance`` x its weight (or x the largest static load,
    if larger; checked every 100 steps).
    Contacts of ``frictionless_groups`` carry no friction while settling: in service the
    rubbing at those junctions relieves friction of the static loads; the others (e.g. seals
    pressed on by static pressure) keep theirs.  The run then starts at rest from the settled
    state with the static loads already on (only the dynamic part ramps on).
    ``initial`` (per body) and ``initial_joints`` (per joint, one value per degree of freedom)
    start the relaxation from a known state (e.g. a previous settle)."""
    enabled: bool = False
    frictionless_groups: list[str] = Field(default_factory=list)
    damping_rate_per_s: Q("1/s", gt=0) = 400.0
    tolerance: float = Field(1e-5, gt=0, lt=1)
    max_duration_s: Q("s", gt=0, le=100) = 1.0
    initial: dict[str, InitialBody] = Field(default_factory=dict)
    initial_joints: dict[str, list[float]] = Field(default_factory=dict)
    # bodies whose roll about their own axis (the assembly x axis carried by the body) is held
    # while settling: set by the install's shim solve where nothing else restrains that roll
    # (combviz.combustor.install); the held moment is reported as the installed state's
    hold_roll: list[str] = Field(default_factory=list)

class WearSettings(Strict):
    """How depth is read for life.  ``depth_basis``: "component" (default, the study's
    reading: a component's depth is its junctions' total worn volume over the component's
    footprint, i.e. its mean L*V through Archard) or "worst_junction" (the deepest junction
    over its own footprint).  The inspection interval and what sets it follow this basis;
    crowned components (the hula fingers) keep their per-junction criterion under both."""

    depth_basis: Literal["component", "worst_junction"] = "component"


class Gravity(Strict):
    vector_m_s2: Accel = (0.0, 0.0, -9.80665)


class Pattern(Strict):
    """Repeat a contact ``count`` times about an axis (e.g. the 44 hula-seal fingers).

    Copy i (1-based, named ``<name>_<ii>``) is the contact rotated by
    start_rad + 2 pi (i - 1) / count about ``axis`` through ``origin_m``: every point and
    direction of the contact turns with it."""

    count: Int = Field(ge=1, le=1000)
    axis: Direction
    origin_m: PointM = (0.0, 0.0, 0.0)
    start_rad: Q("rad") = 0.0


def _axis_rotation(axis, angle: float) -> np.ndarray:
    k = np.asarray(axis, float)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def _rotate_feature(f: dict, r: np.ndarray, origin: np.ndarray) -> None:
    """Rotate the points and directions of a raw feature/map table in place."""
    for key in ("center_m", "point_m", "origin_m"):
        if key in f:
            p = np.array(_vec3("m").__metadata__[0].func(f[key]))
            f[key] = (origin + r @ (p - origin)).tolist()
    for key in ("normal", "axis", "u_axis", "v_axis"):
        if key in f:
            f[key] = (r @ np.array(_direction(f[key]))).tolist()


def expand_patterns(contacts: dict) -> dict:
    """Expand contacts that carry a ``pattern`` table into their numbered copies (raw dicts)."""
    out = {}
    for name, c in contacts.items():
        if not isinstance(c, dict) or "pattern" not in c:
            out[name] = c
            continue
        body = {k: v for k, v in c.items() if k != "pattern"}
        try:
            pat = Pattern.model_validate(c["pattern"])
        except ValidationError as exc:
            e = exc.errors(include_url=False)[0]
            loc = ".".join(str(x) for x in e["loc"] if not str(x).startswith("function"))
            raise ValueError(f"contacts.{name}.pattern.{loc}: {e['msg']}") from None
        origin = np.array(pat.origin_m)
        width = max(2, len(str(pat.count)))
        for i in range(pat.count):
            r = _axis_rotation(pat.axis, pat.start_rad + 2 * math.pi * i / pat.count)
            copy = {k: (dict(v) if isinstance(v, dict) else v) for k, v in body.items()}
            copy.setdefault("group", name)
            for feat in ("a", "b"):
                f = copy.get(feat)
                if not isinstance(f, dict):
                    continue
                _rotate_feature(f, r, origin)
            wear = copy.get("wear")
            if isinstance(wear, dict) and isinstance(wear.get("map"), dict):
                wear = dict(wear)
                wear["map"] = dict(wear["map"])
                _rotate_feature(wear["map"], r, origin)
                copy["wear"] = wear
            out[f"{name}_{i + 1:0{width}d}"] = copy
    return out


class Design(Strict):
    name: str = ""
    description: str = ""
    gravity: Gravity = Gravity()
    materials: dict[str, Material] = Field(default_factory=dict)
    bodies: dict[str, Body]
    joints: dict[str, Joint] = Field(default_factory=dict)
    springs: dict[str, Spring] = Field(default_factory=dict)
    contacts: dict[str, Contact] = Field(default_factory=dict)
    loads: dict[str, Load] = Field(default_factory=dict)
    accelerometers: dict[str, Accelerometer] = Field(default_factory=dict)
    components: dict[str, Component] = Field(default_factory=dict)
    wear: WearSettings = WearSettings()
    run: Run = Run()
    settle: Settle = Settle()
    meta: dict[str, object] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _expand(cls, data):
        if isinstance(data, dict) and isinstance(data.get("contacts"), dict):
            data = dict(data)
            data["contacts"] = expand_patterns(data["contacts"])
        return data

    @model_validator(mode="after")
    def _check_refs(self):
        if GROUND in self.bodies:
            raise ValueError(f"'{GROUND}' is reserved for the fixed ground; rename that body")
        names = set(self.bodies) | {GROUND}

        def ref(kind, key, field, value):
            if value not in names:
                raise ValueError(
                    f"{kind}.{key}.{field} = '{value}' is not a body; expected one of "
                    f"{sorted(names)}"
                )

        for k, j in self.joints.items():
            ref("joints", k, "parent", j.parent)
            ref("joints", k, "child", j.child)
        for k, s in self.springs.items():
            ref("springs", k, "body_a", s.body_a)
            ref("springs", k, "body_b", s.body_b)
        for k, c in self.contacts.items():
            ref("contacts", k, "body_a", c.body_a)
            ref("contacts", k, "body_b", c.body_b)
            if c.materials is not None:
                for m in c.materials:
                    if m not in self.materials:
                        raise ValueError(
                            f"contacts.{k}.materials names '{m}', not among materials "
                            f"{sorted(self.materials)}"
                        )
            if c.wear is not None and c.wear.component and c.wear.component not in self.components:
                raise ValueError(
                    f"contacts.{k}.wear.component names '{c.wear.component}', not among "
                    f"components {sorted(self.components)}"
                )
        for k, ld in self.loads.items():
            if ld.body == GROUND:
                raise ValueError(f"loads.{k}.body: a load on the ground does nothing")
            ref("loads", k, "body", ld.body)
        for k, a in self.accelerometers.items():
            if a.body == GROUND:
                raise ValueError(f"accelerometers.{k}.body: the ground does not move")
            ref("accelerometers", k, "body", a.body)
        # joints form a forest rooted at ground or at free bodies: one parent per child, no loops
        parent: dict[str, str] = {}
        for k, j in self.joints.items():
            if j.child in parent:
                raise ValueError(
                    f"joints.{k}: body '{j.child}' already has a parent joint; closed kinematic "
                    "loops are not supported - model one of the joints as a spring or contact"
                )
            parent[j.child] = j.parent
        for start in parent:
            seen, b = {start}, start
            while b in parent:
                b = parent[b]
                if b in seen:
                    raise ValueError(f"joints form a closed loop through body '{b}'")
                seen.add(b)
        groups = {c.group for c in self.contacts.values() if c.group}
        for g in self.settle.frictionless_groups:
            if g not in groups:
                raise ValueError(f"settle.frictionless_groups names '{g}', not a contact group "
                                 f"(groups: {sorted(groups)})")
        for b in self.settle.initial:
            ref("settle", "initial", b, b)
        return self
