"""The combustor template: what a combustion engineer declares about a can-annular combustor
(liner, transition piece, floating seals, their junctions, installation, operating point,
misalignment and wear limits).  ``combviz.combustor.build`` turns it into a generic Design.

Frame (the *combustor frame*, used for every point and direction here): origin on the liner
axis at the head (fuel-nozzle) end; x along the combustor axis, downstream; z the can's
outward radial direction ("top" of the can); y = z x x (circumferential).  Angles around
the liner axis are measured from +z, clockwise looking downstream (towards -y), like the can
numbering around the machine.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from combviz.design.model import Harmonic, Inertia, Int, Q, Run, Strict, _vec3

Vec2M = tuple[Q("m"), Q("m")]
Vec2Rad = tuple[Q("rad"), Q("rad")]


class Installation(Strict):
    can_position: Int = Field(1, ge=1, description="1 = 12 o'clock, clockwise looking downstream")
    # "installed": the run starts from the static equilibrium under gravity and the static loads,
    # with the misalignment offsets and stop clearances as installed (combustor.install);
    # "assembly": from the weightless assembly position (gravity and loads ramp on)
    start: Literal["installed", "assembly"] = "installed"
    cans: Int = Field(14, ge=1, le=64)
    cant_rad: Q("rad", ge=0, le=1.2) = 0.2269
    gravity_m_s2: Q("m/s**2", ge=0) = 9.80665
    note: str = ""

    @model_validator(mode="after")
    def _check(self):
        if self.can_position > self.cans:
            raise ValueError(f"can_position {self.can_position} exceeds cans {self.cans}")
        return self


# a combustor part weighs 0.5-100 kg (MS9E: seals 0.5 kg, liner 20 kg, TP 37 kg; the heaviest
# heavy-duty transition pieces about 100 kg): ten times the heaviest is not a combustor part
MAX_PART_MASS_KG = 1000.0


class MovingPart(Strict):
    """What every moving body of the combustor has (mass and inertia as the reference gives
    them)."""
    mass_kg: Q("kg", gt=0, le=MAX_PART_MASS_KG)
    inertia_kg_m2: Inertia
    products: Literal["tensor", "integral"] = "tensor"
    note: str = ""


class Liner(MovingPart):
    diameter_m: Q("m", gt=0)
    length_m: Q("m", gt=0)
    com_x_m: Q("m")
    wall_thickness_m: Q("m", gt=0)


class ForwardSupport(Strict):
    position: Literal["outer", "inner"] = "outer"
    x_from_tp_inlet_m: Q("m", ge=0) = 0.10
    radial_offset_m: Q("m", ge=0) = 0.20
    radial_stiffness_n_per_m: Q("N/m", gt=0) = 5.0e6
    lateral_stiffness_n_per_m: Q("N/m", gt=0) = 5.0e6
    damping_n_s_per_m: Q("N*s/m", ge=0) = 500.0


class AftMount(Strict):
    kz_n_per_m: Q("N/m", gt=0)
    ky_n_per_m: Q("N/m", gt=0)
    cz_n_s_per_m: Q("N*s/m", ge=0) = 2000.0
    cy_n_s_per_m: Q("N*s/m", ge=0) = 500.0
    # friction of the lateral sliding joint (a clevis sliding on its pin): break-away force
    lateral_breakaway_n: Q("N", ge=0) = 0.0
    breakaway_torque_n_m: Q("N*m", ge=0)
    radial_offset_m: Q("m") = -0.05
    # the hinge (with the break-away torque) turns about this axis; the other rotation out of
    # the aft-frame plane is free (the forward support holds it), roll about the axis is locked
    hinge_axis: Literal["radial", "lateral"] = "radial"


class TransitionPiece(MovingPart):
    length_m: Q("m", gt=0)
    overlap_m: Q("m", gt=0) = 0.10
    com_fraction: float = Field(0.45, gt=0, lt=1)
    aft_frame_height_m: Q("m", gt=0) = 0.20
    # radius of the first-stage nozzle's mean line: the aft frame's width is 2 pi r / cans
    exit_mean_radius_m: Q("m", gt=0) = 0.89
    forward_support: ForwardSupport = ForwardSupport()
    aft_mount: AftMount
    # the TP as a bent, flexible duct (combustor/build.py, _tp_geometry): its centreline a circular
    # arc of length length_m turning by the cant angle, cut into ``segments`` rigid bodies of equal
    # length and mass joined by beam bushings (laws/beam.py) of the duct's section
    segments: Int = Field(2, ge=1, le=4)
    wall_thickness_m: Q("m", gt=0, le=0.01) = 1.6e-3
    youngs_modulus_pa: Q("Pa", gt=0) = 1.6e11
    poisson_ratio: float = Field(0.3, gt=0, lt=0.5)
    structural_damping_ratio: float = Field(0.01, ge=0, le=0.2)


class Friction(Strict):
    """Bristle friction of a junction.  ``mindlin = true``: the stick spring is the contact's own
    Mindlin stiffness 8 G* a(N) at the current load, in series with ``series_stiffness_n_per_m``
    (the structure behind the contact, if given); else the fixed ``stiffness_n_per_m``."""
    mu: Q("", ge=0, le=5) = 0.3
    stiffness_n_per_m: Q("N/m", gt=0) = 1.0e7
    mindlin: bool = False
    series_stiffness_n_per_m: Q("N/m", gt=0) | None = None


class Stops(Strict):
    count: Int = Field(3, ge=1, le=12)
    x_m: Q("m") = 0.10
    start_angle_rad: Q("rad") = 0.0
    bracket_height_m: Q("m", ge=0) = 0.02
    block_thickness_m: Q("m", gt=0) = 0.025
    block_half_width_m: Q("m", gt=0) = 0.012
    fore_aft_sphere_radius_m: Q("m", gt=0) = 0.006
    flat_sphere_radius_m: Q("m", gt=0) = 2.0
    lateral_sphere_radius_m: Q("m", gt=0) = 0.05
    fore_aft_clearance_m: Q("m", ge=0, le=0.01) | list[Q("m", ge=0, le=0.01)] = 2.5e-4
    lateral_clearance_m: Q("m", ge=0, le=0.01) | list[Q("m", ge=0, le=0.01)] = 2.5e-4
    damping_n_s_per_m: Q("N*s/m", ge=0) = 200.0
    # the slotted bracket welded to the liner, in series with each face's Hertz contact (None: rigid)
    bracket_stiffness_n_per_m: Q("N/m", gt=0) | None = None
    friction: Friction = Friction()
    temperature_k: Q("K", gt=0) = 623.15
    footprint_area_m2: Q("m**2", gt=0) = 2.5e-4
    # allowed wear depth of a stop; None: STOP_WEAR_ALLOWANCE x block_thickness_m (build.py)
    wear_limit_m: Q("m", gt=0) | None = None

    def per_stop(self, name: str) -> list[float]:
        v = getattr(self, name)
        vals = v if isinstance(v, list) else [v] * self.count
        if len(vals) != self.count:
            raise ValueError(f"{name} has {len(vals)} values for {self.count} stops")
        return vals

    @model_validator(mode="after")
    def _check(self):
        self.per_stop("fore_aft_clearance_m")
        self.per_stop("lateral_clearance_m")
        return self


class Collar(Strict):
    x_m: Q("m") = 0.03
    sphere_radius_m: Q("m", gt=0) = 0.025
    sphere_spacing_m: Q("m", gt=0) = 0.012
    radial_clearance_m: Q("m", ge=0, le=0.01) = 2.5e-4
    stiffness_n_per_m: Q("N/m", gt=0) = 5.0e7
    # the fuel nozzle as a cantilever from the end cover, in series with the local contact
    # stiffness (radially: bending 3EI/L^3; along the axis, the rubbing direction: EA/L)
    nozzle_length_m: Q("m", gt=0) | None = None
    nozzle_outer_diameter_m: Q("m", gt=0) = 0.05
    nozzle_inner_diameter_m: Q("m", ge=0) = 0.04
    nozzle_youngs_modulus_pa: Q("Pa", gt=0) = 1.8e11
    material: str | None = None
    damping_n_s_per_m: Q("N*s/m", ge=0) = 500.0
    friction: Friction = Friction()
    temperature_k: Q("K", gt=0) = 673.15
    limit_m: Q("m", gt=0) = 1.524e-3
    worn_width_m: Q("m", gt=0) = 0.0127
    worn_length_m: Q("m", gt=0) = 0.1016


class HulaFriction(Strict):
    """Bristle friction of a hula finger.  ``mindlin = true``: the stick spring is the tip's
    Mindlin stiffness 8 G* a(N), else the fixed ``stiffness_n_per_m``; either in series with
    the finger's own tangential rates, axial and circumferential, from its geometry
    (combustor.build.hula_finger_rates: no fitted tangential stiffness)."""
    mu: Q("", ge=0, le=5) = 0.3
    stiffness_n_per_m: Q("N/m", gt=0) = 1.0e7
    mindlin: bool = True


class Hula(Strict):
    """The hula seal: ``fingers`` bowed leaf springs (combviz.laws.finger), each a clip spring
    whose normal, axial and circumferential rates follow from its geometry: chord
    ``finger_length_m``, crown height finger_height_m + sphere_radius_m, width pitch - slot at the
    bore radius, ``strip_thickness_m``, ``strip_youngs_modulus_pa`` at temperature, and
    ``support`` (how its far end is held)."""
    fingers: Int = Field(44, ge=3, le=200)
    x_from_liner_aft_m: Q("m", ge=0) = 0.04
    finger_height_m: Q("m", ge=0) = 0.005
    sphere_radius_m: Q("m", gt=0) = 0.005
    preload_n: Q("N", ge=0) = 166.8
    lost_preload_n: Q("N", ge=0) = 0.0
    # the finger strip (leaf spring): thickness, elastic constants at hula.temperature_k, fixity
    strip_thickness_m: Q("m", ge=2e-4, le=3e-3) = 1.0e-3
    strip_youngs_modulus_pa: Q("Pa", gt=0) = 1.8e11
    strip_poisson_ratio: float = Field(0.3, ge=0.0, lt=0.5)
    support: Literal["clamped_sliding", "clamped_free", "clamped_clamped"] = "clamped_sliding"
    damping_n_s_per_m: Q("N*s/m", ge=0) = 20.0
    friction: HulaFriction = HulaFriction()
    k_wear: Q("", ge=0) = 4.8e-4
    material: str = "hula_coating"
    temperature_k: Q("K", gt=0) = 823.15
    finger_length_m: Q("m", gt=0) = 0.05  # axial length of the bowed spring finger
    # crown radius of the finger tip; None: the arch radius of the bowed finger (build.py)
    crown_radius_m: Q("m", gt=0) | None = None
    slot_width_m: Q("m", ge=0) = 0.002
    finger_thickness_m: Q("m", gt=0) | None = None  # wearable thickness at the crown (part size)
    map_size_m: Q("m", gt=0) = 0.04

    @model_validator(mode="after")
    def _check(self):
        if self.lost_preload_n > self.preload_n:
            raise ValueError(f"lost_preload_n {self.lost_preload_n} exceeds preload_n {self.preload_n}")
        return self


class FloatingSeal(MovingPart):
    axial_load_n: Q("N", ge=0) = 75.0
    radial_load_n: Q("N", ge=0) = 75.0


class FloatingSeals(Strict):
    inner: FloatingSeal
    outer: FloatingSeal
    sub_contacts: Int = Field(3, ge=1, le=12)
    contact_length_m: Q("m", gt=0) = 0.1905
    contact_width_m: Q("m", gt=0) = 0.00508
    edge_radius_m: Q("m", gt=0) = 0.0015
    normal_stiffness_n_per_m: Q("N/m", gt=0) = 1.0e7
    damping_n_s_per_m: Q("N*s/m", ge=0) = 30.0
    friction: Friction = Friction()
    temperature_k: Q("K", gt=0) = 973.15
    limit_m: Q("m", gt=0) = 7.874e-4
    material: str | None = None  # elastic constants of edge and faces (for Mindlin friction)


Frame = Literal["can", "machine"]


class MisalignmentFrames(Strict):
    """The frame each cross-axis offset lives in (issue 21 item 5).

    "can": the offset is a manufacturing or assembly tolerance of a part mounted on the can (the
    fuel nozzle on the end cover against the stops on the casing, the TP bore against the TP's
    own supports, the liner in the TP): it turns with the can, so its (y, z) are the can's (z
    the can's outward radial) at every can position.  "machine": the offset comes from gravity
    or the machine's casing (a sag, a thermal bow of the casing): it is fixed in the machine,
    its (y, z) are the machine's horizontal and vertical (up) as seen at the top can, projected
    on each can's section (``combustor.build.misalignment_in_can``).  The TP-against-nozzle
    offsets (axial, lateral at the aft frame) are per-can by definition and have no choice."""

    liner_tp_offset_m: Frame = "can"
    liner_tp_tilt_rad: Frame = "can"
    tp_bore_offset_m: Frame = "can"
    fuel_nozzle_offset_m: Frame = "can"


class Misalignment(Strict):
    """Offsets (y, z) and tilts (about y, about z); each in the frame ``frames`` gives it (the
    can's by default: see MisalignmentFrames)."""

    liner_tp_offset_m: Vec2M = (0.0, 0.0)
    liner_tp_tilt_rad: Vec2Rad = (0.0, 0.0)
    tp_bore_offset_m: Vec2M = (0.0, 0.0)
    tp_nozzle_offset_m: Vec2M = (0.0, 0.0)
    tp_nozzle_tilt_rad: Vec2Rad = (0.0, 0.0)
    fuel_nozzle_offset_m: Vec2M = (0.0, 0.0)
    frames: MisalignmentFrames = MisalignmentFrames()


class DynamicPressure(Strict):
    harmonics: list[Harmonic] = Field(default_factory=list)
    csv: dict | None = None

    @model_validator(mode="after")
    def _pulsating(self):
        # the combustion dynamics: every harmonic pulsates (the acoustic model, the cycle and
        # the steady window are per period; a 0 Hz "harmonic" divided by zero in the run)
        for i, h in enumerate(self.harmonics):
            if not h.frequency_hz > 0:
                raise ValueError(f"harmonics[{i}].frequency_hz = {h.frequency_hz}: a pulsation "
                                 "has a frequency above 0 Hz (a static pressure is not a "
                                 "harmonic of the combustion dynamics)")
        return self


class Acoustics(Strict):
    """The acoustic model of the dynamic pressure along the liner + TP duct
    (``combviz.combustor.acoustics``): the amplitude ratio and phase at F2 and F3."""
    model: Literal["standing", "travelling"] = "standing"
    shape: Literal["forced", "mode"] = "forced"
    exit_condition: Literal["choked", "closed", "open"] = "choked"
    # Mach number entering the first-stage nozzle (choked exit, Marble-Candel reflection)
    exit_mach: Q("", ge=0, le=1) = 0.17
    # the exit's reflection coefficient p-/p+ directly (overrides exit_condition)
    exit_reflection: float | None = Field(None, ge=-1, le=1)
    # the flame's compact volume source (shape "forced"), from the head along the axis
    source_x_m: Q("m", ge=0) = 0.20
    # uncertainty of the mean gas temperatures (added to liner_/tp_gas_temperature_k)
    liner_temperature_offset_k: Q("K", ge=-1500, le=1500) = 0.0
    tp_temperature_offset_k: Q("K", ge=-1500, le=1500) = 0.0
    # explicit station amplitude ratios |p(s)/p_head| (None: from the model)
    f2_amplitude_ratio: float | None = Field(None, ge=0, le=20)
    f3_amplitude_ratio: float | None = Field(None, ge=0, le=20)
    # the same for the dead annulus on the liner and the TP's cut faces between its segments
    # (one per beam joint, in order), ratio and phase delay at the fundamental (None: the model)
    annulus_amplitude_ratio: float | None = Field(None, ge=0, le=20)
    annulus_phase_rad: Q("rad") | None = None
    cut_amplitude_ratios: list[float] | None = None
    cut_phases_rad: list[float] | None = None


class OperatingPoint(Strict):
    dynamic_pressure: DynamicPressure = DynamicPressure()
    a1_m2: Q("m**2", gt=0) = 0.0995
    # None: from the geometry (a2: the TP inlet bore; a3: the aft frame, height x 2 pi r / cans)
    a2_ratio: float | None = Field(None, ge=0)
    a3_ratio: float | None = Field(None, ge=0)
    # None: from the acoustic model (acoustics.model: the standing-wave field of the duct, or the
    # delay omega x / c of a travelling wave from the head), c = sqrt(gamma R T)
    psi_rad: Q("rad") | None = None
    xi_rad: Q("rad") | None = None
    liner_gas_temperature_k: Q("K", gt=0) = 1923.15
    tp_gas_temperature_k: Q("K", gt=0) = 1358.15
    gamma: float = Field(1.3, gt=1, lt=1.7)
    gas_constant_j_per_kg_k: Q("J/(kg*K)", gt=0) = 287.0
    acoustics: Acoustics = Acoustics()
    f1_static_n: Q("N") = 0.0
    f2_static_n: Q("N") = 0.0
    f3_static_n: Q("N") = 0.0
    f2_angle_rad: Q("rad", ge=-3.2, le=3.2) = 0.0  # direction of F2 from x towards +z
    f2_yaw_rad: Q("rad", ge=-3.2, le=3.2) = 0.0  # and from x towards +y
    f3_angle_rad: Q("rad", ge=-3.2, le=3.2) | None = None  # from x towards +z; default: machine axis
    f3_yaw_rad: Q("rad", ge=-3.2, le=3.2) = 0.0  # and from x towards +y
    # (y, z) offsets of each station's resultant from the axis: an eccentric pressure resultant
    f1_offset_m: Vec2M = (0.0, 0.0)
    f2_offset_m: Vec2M = (0.0, 0.0)
    f3_offset_m: Vec2M = (0.0, 0.0)
    note: str = ""


class WearData(Strict):
    k_default: Q("", ge=0) = 5e-4
    hardness_default_pa: Q("Pa", gt=0) | None = None
    depth_basis: Literal["component", "worst_junction"] = "component"  # see spec.WearSettings


class CombustorSpec(Strict):
    template: Literal["combustor"]
    name: str = ""
    description: str = ""
    installation: Installation = Installation()
    liner: Liner
    transition_piece: TransitionPiece
    stops: Stops = Stops()
    collar: Collar = Collar()
    hula: Hula = Hula()
    floating_seals: FloatingSeals
    misalignment: Misalignment = Misalignment()
    operating_point: OperatingPoint = OperatingPoint()
    wear: WearData = WearData()
    materials: dict[str, dict] = Field(default_factory=dict)
    accelerometers: dict[str, dict] = Field(default_factory=dict)
    run: Run = Run()
    meta: dict[str, object] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _check_misalignment(self):
        """A misalignment is a tolerance (tenths of a millimetre to a few millimetres: the viewer
        offers +-2 mm).  Every offset moves the liner or the TP across the hula gap, the radial
        room between the liner's outer surface and the TP bore (finger height + finger sphere
        radius, 10 mm in the MS9E): an offset beyond it puts the liner wall inside the TP wall.
        A tilt beyond that room over the liner-TP overlap does the same at the TP inlet."""
        room_m = self.hula.finger_height_m + self.hula.sphere_radius_m
        gap = (f"the hula gap hula.finger_height_m + hula.sphere_radius_m = {1e3 * room_m:.4g} "
               "mm")
        overlap_m = self.transition_piece.overlap_m
        limits = {n: (room_m, "m", f"{gap} (beyond it the liner wall is inside the TP wall)")
                  for n in ("liner_tp_offset_m", "tp_bore_offset_m", "tp_nozzle_offset_m",
                            "fuel_nozzle_offset_m")}
        limits |= {n: (room_m / overlap_m, "rad", f"{gap} over the liner-TP overlap "
                                                  f"transition_piece.overlap_m = "
                                                  f"{1e3 * overlap_m:.4g} mm")
                   for n in ("liner_tp_tilt_rad", "tp_nozzle_tilt_rad")}
        for name, (most, unit, why) in limits.items():
            v = getattr(self.misalignment, name)
            if math.hypot(*v) > most:
                raise ValueError(f"misalignment.{name} = {list(v)} {unit} is "
                                 f"{math.hypot(*v):.4g} {unit} off; expected at most "
                                 f"{most:.4g} {unit}, {why}")
        return self


__all__ = ["CombustorSpec", "_vec3"]
