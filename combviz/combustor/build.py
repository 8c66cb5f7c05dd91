"""Turn a CombustorSpec into a generic design (raw dict, validated by combviz.design.Design).

Every junction of the reference model (combustor-data.md, "How the original model
represented each junction"):

* fuel nozzle / liner: the liner's collar (hollow cylinder) against the tops of two closely
  placed spheres on the (ground) fuel nozzle; radii give the radial clearance;
* liner fore-aft stops: small spheres on the liner against a very large ground sphere (a
  flat), one loaded face and one rebound face with the fore-aft clearance per stop;
* liner lateral stops: large spheres on the liner bracket either side of a central sphere (the
  block), with the lateral clearance per stop;
* hula seal: each finger a sphere on the liner inside the TP's hollow cylinder, preloaded;
* floating seals: inner and outer seal, each against the TP aft frame and against the
  first-stage nozzle, each junction as ``sub_contacts`` edge-on-face sub-contacts;
* TP forward support: a bushing, radial and lateral only (outer or inner radius);
* TP aft mount: a chain joint to ground - slider along the machine axis (Kz), slider
  laterally (Ky), hinge about the lateral axis with break-away friction.
"""

from __future__ import annotations

import math

import numpy as np

from combviz.combustor import acoustics
from combviz.combustor.spec import CombustorSpec
from combviz.laws.finger import finger_stiffness
from combviz.units import to_si

HULA_SECTOR_RAD = math.radians(22.5)
# default liner-stop wear limit as a fraction of the block thickness (stops.wear_limit_m unset):
# a wear allowance of a tenth of a load-bearing block's section, typical practice for wear blocks
# and pads; the reference gives no stop limit.
STOP_WEAR_ALLOWANCE = 0.10


def _station_pressure(spec: CombustorSpec, s_m: float, frequency_hz: float | None = None
                      ) -> tuple[float, float]:
    """(amplitude ratio, phase delay in rad) of the dynamic pressure at ``s_m`` along the duct
    centreline from the head end, relative to the head's: the acoustic model of
    ``operating_point.acoustics`` (combviz.combustor.acoustics.station_pressure)."""
    return acoustics.station_pressure(spec, s_m, frequency_hz)


def _scaled(value, ratio: float):
    """A harmonic's amplitude (a number in Pa, or a quantity string "1.8 psi") times ratio."""
    if isinstance(value, int | float):
        return float(value) * ratio
    from combviz.units import to_si

    return to_si(value, "Pa") * ratio


def hula_finger_limit(hula, r_liner_m: float) -> tuple[float, float, str]:
    """(crown radius R (m), depth limit h (m), note) of a hula finger, from its geometry.

    The finger is a leaf spring bowed into a circular arch of chord ``finger_length_m`` (L)
    whose crown stands s = finger_height_m + sphere_radius_m above the liner (it spans the
    radial gap to the TP bore): R = L^2 / (8 s) + s / 2 (``crown_radius_m`` overrides).  The
    crown is idealized as a sphere of that radius, as the contact model's finger sphere.
    "Wear diamond patterns must not touch": the flat worn on a sphere to depth h is a circle of
    radius sqrt(2 R h - h^2); it spans the finger width w = pitch - slot (pitch at the bore
    radius), so its edge meets the neighbour's scar across the slot, at
    h = R - sqrt(R^2 - w^2 / 4) (~ w^2 / (8 R)).  No hours enter."""
    s = hula.finger_height_m + hula.sphere_radius_m
    r_bore = r_liner_m + s
    pitch = 2 * math.pi * r_bore / hula.fingers
    width = pitch - hula.slot_width_m
    if hula.crown_radius_m is not None:
        crown, how = hula.crown_radius_m, "hula.crown_radius_m (design value)"
    else:
        crown = hula.finger_length_m**2 / (8 * s) + s / 2
        how = (f"arch of the bowed finger: L = {1e3 * hula.finger_length_m:g} mm, crown height s = "
               f"finger_height_m + sphere_radius_m = {1e3 * s:g} mm, R = L^2/(8 s) + s/2")
    if width <= 0 or width / 2 > crown:
        raise ValueError(
            f"hula: the finger width {1e3 * width:.3g} mm (pitch - hula.slot_width_m) does not "
            f"fit its crown of radius {1e3 * crown:.3g} mm (hula.finger_length_m, "
            "hula.crown_radius_m); expected 0 < width < 2 x crown radius")
    h_lim = crown - math.sqrt(crown**2 - width**2 / 4)
    note = (f"'wear diamond patterns must not touch' (reference), per finger: crown R = "
            f"{1e3 * crown:.2f} mm ({how}); the flat worn to depth h has radius "
            f"sqrt(2 R h - h^2) and spans the finger width w = pitch - slot = {1e3 * pitch:.2f} - "
            f"{1e3 * hula.slot_width_m:g} = {1e3 * width:.2f} mm (meeting the neighbour's scar "
            f"across the slot) at h = R - sqrt(R^2 - w^2/4) = {1e3 * h_lim:.3f} mm")
    part = finger_part_m(hula)
    if hula.finger_thickness_m is None:
        note += (f"; the finger's wearable thickness is not given (hula.finger_thickness_m): the "
                 f"strip itself, {1e3 * part:g} mm (hula.strip_thickness_m), is the part a scar "
                 "wears through")
    if part < h_lim:
        note += (f"; the part ({1e3 * part:g} mm) is thinner than that limit: the finger wears "
                 "through before its diamonds touch")
    return crown, h_lim, note


def finger_part_m(hula) -> float:
    """The depth a finger's scar can reach before it is through the finger (m): the wearable
    thickness at the crown (``finger_thickness_m``) when given, else the strip's own thickness
    (``strip_thickness_m``, the leaf the finger is made of)."""
    return hula.finger_thickness_m if hula.finger_thickness_m else hula.strip_thickness_m


def hula_finger_rates(hula, r_liner_m: float) -> tuple[dict, str]:
    """(the finger's crown rates (N/m): ``normal``, ``axial``, ``circ`` (combviz.laws.finger),
    note) from its geometry: chord L = finger_length_m, crown height s = finger_height_m +
    sphere_radius_m, width w = pitch - slot at the bore radius (as hula_finger_limit), thickness
    strip_thickness_m, E and nu of the strip at temperature, ``support``."""
    s = hula.finger_height_m + hula.sphere_radius_m
    width = 2 * math.pi * (r_liner_m + s) / hula.fingers - hula.slot_width_m
    try:
        k = finger_stiffness(hula.finger_length_m, s, width, hula.strip_thickness_m,
                             hula.strip_youngs_modulus_pa, hula.strip_poisson_ratio,
                             hula.support)
    except ValueError as exc:
        raise ValueError(f"hula: {exc} (hula.finger_length_m, finger_height_m + sphere_radius_m, "
                         "the width pitch - slot_width_m, strip_thickness_m)") from None
    note = (f"hula finger as structure: a bowed leaf, chord {1e3 * hula.finger_length_m:.1f} mm, "
            f"crown height {1e3 * s:g} mm, width {1e3 * width:.2f} mm, thickness "
            f"{1e3 * hula.strip_thickness_m:g} mm (assumed: not given; 0.5-1.5 mm), E "
            f"{hula.strip_youngs_modulus_pa / 1e9:.0f} GPa at temperature, {hula.support} "
            f"(force method on the arc, combviz.laws.finger): normal {k['normal']:.3g} N/m "
            f"(the spring rate behind the preload), axial {k['axial']:.3g} N/m (radial position "
            f"held), circumferential {k['circ']:.3g} N/m (out-of-plane: torsion of the strip), "
            f"the axial and circumferential ones in series with the tip's stick stiffness; the "
            f"normal-axial coupling C_xz/sqrt(C_xx C_zz) = {k['coupling']:.2f} left out")
    return k, note


def machine_axes(cant_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Machine axis X and the exit-plane radial direction, in the combustor frame.

    The combustor axis x_c = cos(c) X - sin(c) e_r (downstream and inwards) and the can's
    outward radial z_c = sin(c) X + cos(c) e_r, so X = cos(c) x_c + sin(c) z_c and the
    outward radial direction of the exit plane is e_r = -sin(c) x_c + cos(c) z_c."""
    c, s = math.cos(cant_rad), math.sin(cant_rad)
    return np.array([c, 0.0, s]), np.array([-s, 0.0, c])


def gravity_vector(inst) -> list[float]:
    """Gravity in the combustor frame of can ``can_position`` (1 = 12 o'clock, clockwise
    looking downstream).  With the machine frame X (downstream), Z (up), Y = Z x X, the can's
    outward radial at clock angle theta is e_r = cos(theta) Z - sin(theta) Y and
    g = g (sin(c) cos(theta), -sin(theta), -cos(c) cos(theta)) in (x_c, y_c, z_c)."""
    theta = 2.0 * math.pi * (inst.can_position - 1) / inst.cans
    c, s = math.cos(inst.cant_rad), math.sin(inst.cant_rad)
    g = inst.gravity_m_s2
    return [g * s * math.cos(theta), -g * math.sin(theta), -g * c * math.cos(theta)]


def can_axes_in_machine(inst) -> np.ndarray:
    """(3, 3) rows x_c, y_c, z_c of can ``can_position``'s frame in the machine frame (X
    downstream, Y, Z up), consistent with :func:`gravity_vector`: e_r = cos(theta) Z -
    sin(theta) Y, x_c = cos(c) X - sin(c) e_r, z_c = sin(c) X + cos(c) e_r, y_c = z_c x x_c."""
    theta = 2.0 * math.pi * (inst.can_position - 1) / inst.cans
    c, s = math.cos(inst.cant_rad), math.sin(inst.cant_rad)
    big_x, big_y, big_z = np.eye(3)
    e_r = math.cos(theta) * big_z - math.sin(theta) * big_y
    x_c = c * big_x - s * e_r
    z_c = s * big_x + c * e_r
    return np.array([x_c, np.cross(z_c, x_c), z_c])


def machine_to_can(v_yz, inst) -> tuple[float, float]:
    """A cross-axis vector given in the machine frame ((Y, Z): horizontal and vertical up, as
    seen at the top can) -> its (y, z) in can ``can_position``'s frame: the projection of
    v = v_Y Y + v_Z Z on the can's y_c and z_c (its small axial part, sin(c) v_Z, is not a
    cross-axis offset and is dropped)."""
    ax = can_axes_in_machine(inst)
    v = np.array([0.0, float(v_yz[0]), float(v_yz[1])])
    return float(v @ ax[1]), float(v @ ax[2])


def misalignment_in_can(mis, inst):
    """The misalignment with every machine-frame offset (``mis.frames``) expressed in the can's
    frame at ``inst.can_position``; can-frame offsets unchanged (they turn with the can)."""
    upd = {k: machine_to_can(getattr(mis, k), inst)
           for k, f in mis.frames.model_dump().items() if f == "machine"}
    return mis.model_copy(update=upd) if upd else mis


def clock_angle_deg(inst) -> float:
    return 360.0 * (inst.can_position - 1) / inst.cans


def radial(phi: float) -> np.ndarray:
    """Outward radial direction at angle phi from +z, clockwise looking downstream."""
    return np.array([0.0, -math.sin(phi), math.cos(phi)])


def tangential(phi: float) -> np.ndarray:
    """d(radial)/d(phi): clockwise tangent."""
    return np.array([0.0, -math.cos(phi), -math.sin(phi)])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _rpy_of(r: np.ndarray) -> list[float]:
    """Extrinsic x-y-z angles of a rotation matrix (R = Rz(y) Ry(p) Rx(r))."""
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return [roll, pitch, yaw]


def _l(v) -> list[float]:
    return [float(x) for x in v]


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def hula_group(phi: float) -> str:
    if abs(_wrap(phi)) <= HULA_SECTOR_RAD + 1e-9:
        return "hula_top"
    if abs(_wrap(phi - math.pi)) <= HULA_SECTOR_RAD + 1e-9:
        return "hula_bottom"
    if min(abs(_wrap(phi - math.pi / 2)), abs(_wrap(phi + math.pi / 2))) <= HULA_SECTOR_RAD + 1e-9:
        return "hula_side"
    return "hula_oblique"


def _inertia(i) -> dict:
    return {"xx": i.xx, "yy": i.yy, "zz": i.zz, "xy": i.xy, "xz": i.xz, "yz": i.yz}


def tp_segment_names(n: int) -> list[str]:
    """Body names of the TP's rigid segments, inlet first: the inlet segment keeps the name
    "tp" (the hula bore, the forward support, F2), the exit segment is "tp_aft" (the aft mount,
    the floating seals, F3)."""
    if n == 1:
        return ["tp"]
    mids = ["tp_mid"] if n == 3 else [f"tp_{k + 2}" for k in range(n - 2)]
    return ["tp", *mids, "tp_aft"]


def tp_centreline(spec: CombustorSpec, s_m):
    """(point, unit tangent, unit normal) of the TP's centreline at arc length s_m from its
    inlet, in the combustor frame.

    Bend model: a circular arc of the TP's length L (transition_piece.length_m) starting on
    the can axis at the inlet (x_tp0, 0, 0) along x and turning by the cant angle c in the
    x-z plane onto the machine axis (``machine_axes``): radius R = L / c,
    p(s) = p0 + R sin(s/R) x + R (1 - cos(s/R)) z, t(s) = (cos(s/R), 0, sin(s/R)),
    n(s) = (-sin(s/R), 0, cos(s/R)).  The exit sits L (1 - cos c) / c off the inlet's axis
    (91 mm for the MS9E's 0.80 m, 134 mm for the MS9E-U's 1.181 m) and L sin(c) / c along it.
    Alternatives (not built): straight-bend-straight (a shorter arc between two straight
    legs, which puts the exit further off the axis for the same L), or a centreline fitted to
    a drawing; the reference gives no TP geometry beyond the turn and the 381 mm."""
    L, T = spec.liner, spec.transition_piece
    c = spec.installation.cant_rad
    x0 = L.length_m - T.overlap_m
    s = float(s_m)
    if c < 1e-9:
        return np.array([x0 + s, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    r = T.length_m / c
    a = s / r
    p = np.array([x0 + r * math.sin(a), 0.0, r * (1.0 - math.cos(a))])
    return p, np.array([math.cos(a), 0.0, math.sin(a)]), np.array([-math.sin(a), 0.0, math.cos(a)])


def tp_inertia_tensor(T) -> np.ndarray:
    """The reference TP inertia about its COM in the combustor frame (products per
    ``T.products``, as a design body's)."""
    i = T.inertia_kg_m2
    sg = -1.0 if T.products == "integral" else 1.0
    return np.array([[i.xx, sg * i.xy, sg * i.xz], [sg * i.xy, i.yy, sg * i.yz],
                     [sg * i.xz, sg * i.yz, i.zz]])


def _tp_section(spec: CombustorSpec, s_m: float) -> dict:
    """Section properties of the TP duct at arc length s_m: the inlet a thin tube of the hula
    bore's radius (mean line r_bore + t/2), the exit a thin box of the aft frame's height x
    width (the first-stage nozzle's annular sector as a rectangle); between them each property
    varies linearly with s (model choice: the real transition is a lofted shell; a linear
    blend of A, I, J is its simplest first-order stand-in)."""
    L, T, hula = spec.liner, spec.transition_piece, spec.hula
    from combviz.laws.beam import box_section, tube_section

    t = T.wall_thickness_m
    r_bore = L.diameter_m / 2 + L.wall_thickness_m + hula.finger_height_m + hula.sphere_radius_m
    a_c, i_c, j_c = tube_section(r_bore + t / 2, t)
    h = T.aft_frame_height_m
    w = 2 * math.pi * T.exit_mean_radius_m / spec.installation.cans
    a_b, i_h, i_w, j_b = box_section(h, w, t)
    f = min(max(s_m / T.length_m, 0.0), 1.0)
    mix = lambda u, v: float((1 - f) * u + f * v)  # noqa: E731
    return {"area_m2": mix(a_c, a_b), "i_radial_m4": mix(i_c, i_h), "i_lateral_m4": mix(i_c, i_w),
            "j_m4": mix(j_c, j_b), "flow_area_m2": mix(math.pi * r_bore**2, h * w)}


def tp_segments(spec: CombustorSpec) -> dict:
    """The TP cut into ``transition_piece.segments`` rigid bodies along its centreline arc, and
    the beam bushings joining them.

    Mass split (model choice): equal masses M/n (a duct of uniform mass per length cut into
    equal lengths).  COMs: the reference COM C sits on the centreline at s = com_fraction x L;
    segment i's COM is C + (m_i - mean(m)), m_i its mid-arc point, so the total COM is C exactly
    (and each segment's COM is at its mid-arc shifted by the same offset).  Inertia about each
    segment's COM: I_i = (I_ref - sum_k m_k (|d_k|^2 1 - d_k d_k^T)) / n with d_k = c_k - C, so
    that the parallel-axis sum returns the reference tensor I_ref about C exactly.  Refused if a
    segment's tensor is not a physical inertia (the reference's moments too small for the
    segments' spread).

    Beam bushings: joint k at s = k L / n, axes (tangent, lateral y, normal = t x y); length
    l = L / n between the segment centres; stiffnesses ``laws.beam.beam_joint_stiffness`` of
    the section there (``_tp_section``); damping c = 2 zeta sqrt(k m') per rate, m' the
    reduced mass M/(2n) (translations) or the reduced smallest principal moment (rotations)."""
    from combviz.laws.beam import beam_joint_stiffness

    T = spec.transition_piece
    n = T.segments
    names = tp_segment_names(n)
    big_l, m_tot = T.length_m, T.mass_kg
    c_tot = tp_centreline(spec, T.com_fraction * big_l)[0]
    mids = np.array([tp_centreline(spec, (k + 0.5) * big_l / n)[0] for k in range(n)])
    coms = c_tot + mids - mids.mean(axis=0)
    m = m_tot / n
    i_ref = tp_inertia_tensor(T)
    spread = sum(m * (float(d @ d) * np.eye(3) - np.outer(d, d)) for d in coms - c_tot)
    i_seg = (i_ref - spread) / n
    w = np.linalg.eigvalsh(i_seg)
    if w[0] <= 0 or w[0] + w[1] < w[2] * (1 - 1e-9):
        raise ValueError(
            f"transition_piece.segments = {n}: the reference inertia leaves each of the {n} "
            f"segments (mass {m:.3g} kg, COMs {np.linalg.norm(coms[0] - coms[-1]):.3g} m apart) "
            f"principal moments {w.round(4).tolist()} kg m^2, not a physical body; use fewer "
            "segments")
    segs = [{"name": nm, "mass_kg": m, "com_m": coms[k], "inertia": i_seg,
             "s_range_m": (k * big_l / n, (k + 1) * big_l / n)} for k, nm in enumerate(names)]
    e, nu, zeta = T.youngs_modulus_pa, T.poisson_ratio, T.structural_damping_ratio
    g_mod = e / (2 * (1 + nu))
    joints = []
    ln = big_l / n
    for k in range(n - 1):
        s_j = (k + 1) * ln
        p, t, nrm = tp_centreline(spec, s_j)
        y = np.array([0.0, 1.0, 0.0])
        sec = _tp_section(spec, s_j)
        # shear coefficient 0.5: the classical thin-walled tube value (Timoshenko), the box's
        # web share ~ h / (h + w) = 0.33 at the aft frame: 0.5 is kept all along (the shear
        # springs carry ~ 1 % of the bending deflection over l = L/2)
        trans, rot = beam_joint_stiffness(e, g_mod, 0.5, sec["area_m2"], sec["i_lateral_m4"],
                                          sec["i_radial_m4"], sec["j_m4"], ln)
        # rotation about y (axis 2 of the rows t, y, n) bends in the radial plane: I_radial;
        # about n bends laterally: I_lateral.  beam_joint_stiffness(.., i_1, i_2, ..) returns
        # (torsion, E i_1 / l, E i_2 / l) about (t, axis 1, axis 2): axis 1 = y needs i_radial
        trans, rot = beam_joint_stiffness(e, g_mod, 0.5, sec["area_m2"], sec["i_radial_m4"],
                                          sec["i_lateral_m4"], sec["j_m4"], ln)
        m_red = m / 2
        i_red = float(np.linalg.eigvalsh(i_seg)[0]) / 2
        joints.append({
            "name": f"tp_beam_{k + 1}", "body_a": names[k], "body_b": names[k + 1],
            "point_m": p, "axes": np.array([t, y, np.cross(t, y)]), "s_m": s_j,
            "stiffness_n_per_m": trans, "rotational_stiffness_n_m_per_rad": rot,
            "damping_n_s_per_m": 2 * zeta * np.sqrt(trans * m_red),
            "rotational_damping_n_m_s_per_rad": 2 * zeta * np.sqrt(rot * i_red),
            "section": sec, "length_m": ln,
        })
    return {"segments": segs, "joints": joints, "com_m": c_tot}


def tp_segment_at(spec: CombustorSpec, s_m: float) -> str:
    """Name of the TP segment holding arc length s_m (the exit face belongs to the last)."""
    n = spec.transition_piece.segments
    k = min(int(max(s_m, 0.0) / spec.transition_piece.length_m * n), n - 1)
    return tp_segment_names(n)[k]


def tp_segment_of_point(spec: CombustorSpec, point_m) -> str:
    """The TP segment a point (combustor frame) belongs to: by the arc length of its
    projection on the centreline arc (the angle about the arc's centre (x_tp0, 0, R))."""
    T, c = spec.transition_piece, spec.installation.cant_rad
    x0 = spec.liner.length_m - T.overlap_m
    p = np.asarray(point_m, float)
    if c < 1e-9:
        return tp_segment_at(spec, float(p[0] - x0))
    r = T.length_m / c
    return tp_segment_at(spec, math.atan2(p[0] - x0, r - p[2]) * r)


def build_design(spec: CombustorSpec) -> dict:
    """The generic design (raw dict) of a combustor spec."""
    L, T, st, col, hula, fs = spec.liner, spec.transition_piece, spec.stops, spec.collar, spec.hula, spec.floating_seals
    mis, op = spec.misalignment, spec.operating_point
    # machine-frame offsets (a sag, a casing bow) stay fixed in the machine as the can turns
    mis = misalignment_in_can(mis, spec.installation)
    r_liner = L.diameter_m / 2
    # the reference's 356 mm is the flow diameter (its 0.0995 m^2 section): the fingers and stop
    # brackets sit on the outer surface, one wall thickness out
    r_out = r_liner + L.wall_thickness_m
    x_hat = np.array([1.0, 0.0, 0.0])
    machine_x, exit_radial = machine_axes(spec.installation.cant_rad)
    g = gravity_vector(spec.installation)
    assumptions: list[str] = []

    materials = {
        "stop_steel": {"youngs_modulus_pa": 2.0e11, "poisson_ratio": 0.3,
                       "note": "generic high-temperature alloy elastic constants for the Hertz stops (assumed)"},
        "nozzle_alloy": {"youngs_modulus_pa": 1.8e11, "poisson_ratio": 0.3,
                         "note": "nozzle tip / liner collar: nickel alloy at ~400 degC (assumed)"},
        "seal_alloy": {"youngs_modulus_pa": 1.6e11, "poisson_ratio": 0.3,
                       "note": "floating seal / TP frame / nozzle face: nickel-cobalt alloy at ~700 degC (assumed)"},
    }
    for k, v in spec.materials.items():
        materials[k] = v
    bodies = {
        "liner": {"mass_kg": L.mass_kg, "com_m": [L.com_x_m, 0.0, 0.0],
                  "inertia_kg_m2": _inertia(L.inertia_kg_m2), "products": L.products,
                  "note": "inertia axes = combustor axes (x along the liner axis)"},
    }
    x_tp0 = L.length_m - T.overlap_m  # TP inlet
    # the bent TP (tp_centreline): its exit centroid on the machine axis after the turn
    exit_c, _, _ = tp_centreline(spec, T.length_m)
    x_tp1 = float(exit_c[0])
    tp_split = tp_segments(spec)
    tp_names = [sg["name"] for sg in tp_split["segments"]]
    tp_aft = tp_names[-1]
    for sg in tp_split["segments"]:
        it = sg["inertia"]
        bodies[sg["name"]] = {
            "mass_kg": sg["mass_kg"], "com_m": _l(sg["com_m"]),
            "inertia_kg_m2": {"xx": it[0, 0], "yy": it[1, 1], "zz": it[2, 2], "xy": it[0, 1],
                              "xz": it[0, 2], "yz": it[1, 2]},
            "products": "tensor",
            "note": (f"TP segment s = {sg['s_range_m'][0]:.3f}-{sg['s_range_m'][1]:.3f} m of the "
                     f"{T.segments}-segment bent TP (combustor/build.py tp_segments: equal masses, "
                     "the reference's total mass, COM and inertia about the COM exactly); inertia "
                     "axes = combustor axes")}

    contacts: dict[str, dict] = {}
    # ------------------------------------------------------------------ components (wear limits)
    # footprint_area_m2 is per junction (combviz.design.Component): a component's footprint is its
    # junctions x that area, and its depth under wear.depth_basis = "component" (the study's
    # reading) is its junctions' total worn volume over that footprint.
    if st.wear_limit_m is not None:
        stop_limit, stop_src = st.wear_limit_m, "stops.wear_limit_m (design value)"
    else:
        stop_limit = STOP_WEAR_ALLOWANCE * st.block_thickness_m
        stop_src = (f"assumed: {STOP_WEAR_ALLOWANCE:.0%} of the {1e3 * st.block_thickness_m:g} mm "
                    "block thickness (stops.block_thickness_m), a wear allowance that leaves the "
                    "block its bearing section; the reference gives no stop limit (set "
                    "stops.wear_limit_m)")
    components = {
        "nozzle": {
            "limit_m": col.limit_m, "footprint_area_m2": col.worn_width_m * col.worn_length_m,
            # worn through: the nozzle tube's wall, (OD - ID) / 2 (wear_parts.nozzle)
            "part_size_m": 0.5 * (col.nozzle_outer_diameter_m - col.nozzle_inner_diameter_m),
            "note": ("reference: limit 0.06 in over a 90 deg arc; footprint the worn width "
                     "0.50 in x about 4 in, one junction (the collar on its two nozzle spheres)")},
        "floating_seal": {
            "limit_m": fs.limit_m, "footprint_area_m2": fs.contact_length_m * fs.contact_width_m,
            "note": ("reference: allowable 0.031 in; footprint 0.2 x 7.5 in per seal contact, "
                     "i.e. per junction (outer/inner seal against the TP and the nozzle: 4 "
                     "junctions, component footprint 4 x 0.2 x 7.5 in)")},
        "liner_stop": {
            "limit_m": stop_limit, "footprint_area_m2": st.footprint_area_m2,
            "part_size_m": st.block_thickness_m,
            "note": (f"limit {stop_src}; footprint per stop assumed (stops.footprint_area_m2); "
                     f"part: the {1e3 * st.block_thickness_m:g} mm block; {st.count} junctions "
                     "(one per stop)")},
    }
    def fric(f, series_n_per_m: float | None = None) -> dict:
        out = {"law": "bristle", "mu_static": f.mu, "stiffness_n_per_m": f.stiffness_n_per_m}
        if f.mindlin:
            k_s = f.series_stiffness_n_per_m or series_n_per_m
            out["tangential_stiffness"] = "mindlin"
            if k_s:
                out["series_stiffness_n_per_m"] = k_s
        return out
    k_def = spec.wear.k_default
    h_def = {"hardness_pa": spec.wear.hardness_default_pa} if spec.wear.hardness_default_pa else {}

    # ------------------------------------------------------------------ liner stops
    fa_c = st.per_stop("fore_aft_clearance_m")
    lat_c = st.per_stop("lateral_clearance_m")
    r_b = r_out + st.bracket_height_m
    for i in range(st.count):
        phi = st.start_angle_rad + 2 * math.pi * i / st.count
        er, et = radial(phi), tangential(phi)
        base = r_b * er
        junction = f"stop_{i + 1}"
        common = {"group": "liner_stops", "junction": junction, "materials": ["stop_steel", "stop_steel"],
                  "normal": {"law": "hertz", "damping_n_s_per_m": st.damping_n_s_per_m,
                             **({"series_stiffness_n_per_m": st.bracket_stiffness_n_per_m}
                                if st.bracket_stiffness_n_per_m else {})},
                  "friction": fric(st.friction),
                  "wear": {"law": "archard", "k": k_def, "side": "a", "component": "liner_stop",
                           "temperature_k": st.temperature_k, **h_def}}
        rfa, rflat = st.fore_aft_sphere_radius_m, st.flat_sphere_radius_m
        contacts[f"stop_{i + 1}_aft_face"] = {
            "type": "sphere_sphere", "body_a": "liner", "body_b": "ground", **common,
            "a": {"center_m": _l((st.x_m - rfa) * x_hat + base), "radius_m": rfa},
            "b": {"center_m": _l((st.x_m + rflat) * x_hat + base), "radius_m": rflat},
            "note": "loaded fore-aft face: small liner sphere on a very large ground sphere (a flat)",
        }
        # the stop's wear map: the block's loaded face (on the ground block, where the limit and
        # the block thickness apply), u around the liner, v radial
        contacts[f"stop_{i + 1}_aft_face"]["wear"] = {
            **common["wear"],
            "map": {"body": "b", "origin_m": _l(st.x_m * x_hat + base), "u_axis": _l(et),
                    "v_axis": _l(er), "surface": f"stop_{i + 1}_block",
                    "size_m": [2.0 * st.block_half_width_m, 2.0 * st.block_half_width_m],
                    "cells": [49, 49]}}
        contacts[f"stop_{i + 1}_fwd_face"] = {
            "type": "sphere_sphere", "body_a": "liner", "body_b": "ground", **common,
            "a": {"center_m": _l((st.x_m + st.block_thickness_m + rfa) * x_hat + base), "radius_m": rfa},
            "b": {"center_m": _l((st.x_m + st.block_thickness_m - rflat) * x_hat + base), "radius_m": rflat},
            "clearance_m": fa_c[i],
            "note": "rebound fore-aft face, behind the fore-aft clearance",
        }
        centre = (st.x_m + st.block_thickness_m / 2) * x_hat + base
        rc, rl = st.block_half_width_m, st.lateral_sphere_radius_m
        for side, sign in (("cw", 1.0), ("ccw", -1.0)):
            contacts[f"stop_{i + 1}_lateral_{side}"] = {
                "type": "sphere_sphere", "body_a": "liner", "body_b": "ground", **common,
                "a": {"center_m": _l(centre + sign * (rc + rl) * et), "radius_m": rl},
                "b": {"center_m": _l(centre), "radius_m": rc},
                "clearance_m": lat_c[i],
                "note": "lateral stop: large liner-bracket sphere beside the central block sphere",
            }

    # ------------------------------------------------------------------ fuel nozzle collar
    g_perp = np.array([0.0, g[1], g[2]])
    down = g_perp / np.linalg.norm(g_perp) if np.linalg.norm(g_perp) > 1e-9 else np.array([0.0, 0.0, -1.0])
    noz_off = np.array([0.0, *mis.fuel_nozzle_offset_m])
    k_collar, k_nozzle_axial = col.stiffness_n_per_m, None
    if col.nozzle_length_m:
        e, do, di, ln = (col.nozzle_youngs_modulus_pa, col.nozzle_outer_diameter_m,
                         col.nozzle_inner_diameter_m, col.nozzle_length_m)
        i_b = math.pi / 64 * (do**4 - di**4)
        k_bend = 3 * e * i_b / ln**3  # cantilever tip, radial: 2 spheres share the nozzle
        k_collar = 1.0 / (1.0 / col.stiffness_n_per_m + 2.0 / k_bend)
        k_nozzle_axial = e * math.pi / 4 * (do**2 - di**2) / ln / 2
        assumptions.append(
            f"fuel nozzle: a {1e3 * ln:.0f} mm cantilever tube ({1e3 * do:.0f}/{1e3 * di:.0f} mm, "
            f"E {e / 1e9:.0f} GPa): bending {k_bend:.3g} N/m radially in series with the local "
            f"contact {col.stiffness_n_per_m:.3g} N/m: {k_collar:.3g} N/m per sphere; axially EA/L")
    col_mat = {"materials": [col.material, col.material]} if col.material else {}
    noz_touch = np.array([col.x_m, 0.0, 0.0]) + noz_off - col.sphere_radius_m * down
    for name, dx in (("collar_fwd", -col.sphere_spacing_m / 2), ("collar_aft", col.sphere_spacing_m / 2)):
        c = np.array([col.x_m + dx, 0.0, 0.0]) + noz_off
        touch = c - col.sphere_radius_m * down  # the liner hangs on the spheres' tops
        contacts[name] = {
            "type": "sphere_in_bore", "body_a": "ground", "body_b": "liner",
            "group": "nozzle_liner", "junction": "nozzle_liner",
            "a": {"center_m": _l(c), "radius_m": col.sphere_radius_m},
            "b": {"point_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0],
                  "radius_m": col.sphere_radius_m + col.radial_clearance_m},
            "normal": {"law": "linear", "stiffness_n_per_m": k_collar,
                       "damping_n_s_per_m": col.damping_n_s_per_m},
            "friction": fric(col.friction, k_nozzle_axial), **col_mat,
            "wear": {"law": "archard", "k": k_def, "side": "a", "component": "nozzle",
                     "temperature_k": col.temperature_k, **h_def,
                     # one surface for the junction (both spheres are the one nozzle tip), sized
                     # to the worn footprint (length around the tip x width along the axis)
                     "map": {"body": "a", "origin_m": _l(noz_touch), "u_axis": _l(np.cross(x_hat, down)),
                             "v_axis": [1.0, 0.0, 0.0], "surface": "nozzle_tip",
                             "size_m": [1.2 * col.worn_length_m, 2.0 * col.worn_width_m],
                             "cells": [97, 41]}},
            "note": "collar (hollow cylinder on the liner) against the top of a fuel-nozzle sphere",
        }

    # ------------------------------------------------------------------ hula seal
    x_h = L.length_m - hula.x_from_liner_aft_m
    r_f = r_out + hula.finger_height_m
    r_bore = r_f + hula.sphere_radius_m
    # geometric offsets (assembly frame): the installed hula offset is an outcome (combustor.install)
    shift = np.array([0.0, *mis.tp_bore_offset_m]) - np.array([0.0, *mis.liner_tp_offset_m])
    tilt = _rot_z(-mis.liner_tp_tilt_rad[1]) @ _rot_y(-mis.liner_tp_tilt_rad[0])
    bore_axis = tilt @ x_hat
    bore_point = np.array([x_h, 0.0, 0.0]) + shift
    crown, h_lim, finger_note = hula_finger_limit(hula, r_liner)
    components["hula_finger"] = {
        "limit_m": h_lim, "crown_radius_m": crown, "note": finger_note,
        "part_size_m": finger_part_m(hula),
    }
    preload = hula.preload_n - hula.lost_preload_n
    # the finger as its limit reads it (hula_finger_limit: the pitch on r_liner + s)
    limit_bore_r = r_liner + hula.finger_height_m + hula.sphere_radius_m
    finger_pitch = 2 * math.pi * limit_bore_r / hula.fingers
    hula_mat = hula.material if hula.material in materials else None
    k_finger, finger_rates_note = hula_finger_rates(hula, r_liner)
    assumptions.append(finger_rates_note)
    hula_fric = {"law": "bristle", "mu_static": hula.friction.mu,
                 "stiffness_n_per_m": hula.friction.stiffness_n_per_m,
                 "series_stiffness_n_per_m": [k_finger["axial"], k_finger["circ"]],
                 "series_axis": [1.0, 0.0, 0.0]}  # the finger's length: the liner axis
    if hula.friction.mindlin:
        hula_fric["tangential_stiffness"] = "mindlin"
    # the normal: the finger's rate.  The tip's Hertz compliance in series with it is left out:
    # about 1 % of the finger's at 135 N (Hertz ~3e7 N/m against 2.85e5), and the series law's
    # Newton solve costs ~20 us a step over the 44 fingers (measured with combviz bench)
    hula_normal = {"law": "linear", "stiffness_n_per_m": k_finger["normal"]}
    for k in range(hula.fingers):
        phi = 2 * math.pi * k / hula.fingers
        er, et = radial(phi), tangential(phi)
        name = f"finger_{k + 1:02d}"
        tip = np.array([x_h, 0.0, 0.0]) + r_bore * er
        wear = {"law": "archard", "k": hula.k_wear, "side": "a", "component": "hula_finger",
                "temperature_k": hula.temperature_k,
                "map": {"body": "a", "origin_m": _l(tip), "u_axis": _l(et), "v_axis": [1.0, 0.0, 0.0],
                        "size_m": [finger_pitch, hula.finger_length_m], "cells": [49, 97]}}
        if hula_mat is None:
            wear.update(h_def)
        contacts[name] = {
            "type": "sphere_in_bore", "body_a": "liner", "body_b": "tp",
            "group": hula_group(phi), "junction": name,
            "a": {"center_m": _l(np.array([x_h, 0.0, 0.0]) + r_f * er), "radius_m": hula.sphere_radius_m},
            "b": {"point_m": _l(bore_point), "axis": _l(bore_axis), "radius_m": r_bore},
            "preload_n": preload,
            "normal": {**hula_normal, "damping_n_s_per_m": hula.damping_n_s_per_m},
            "friction": dict(hula_fric),
            "wear": wear,
            **({"materials": [hula_mat, hula_mat]} if hula_mat else {}),
            "note": f"hula finger at {math.degrees(phi):.1f} deg clockwise from the top",
        }

    # ------------------------------------------------------------------ TP supports
    fsup = T.forward_support
    sgn = 1.0 if fsup.position == "outer" else -1.0
    # on the bent centreline at s = x_from_tp_inlet_m, radial_offset_m out along the section's
    # normal to the TP's outer (machine-outer) or inner side; its axes are the machine's: free
    # along the machine axis (thermal growth, reference "free axially"), stiff along the
    # machine's radial (exit_radial) and lateral.  The radial line of action through the outer
    # and the inner point differ (they lie on the section normal, 13 deg off the machine
    # radial): the lever arm about the bend and the aft mount moves by 2 r sin(c - s/R).
    p_c, _, n_fs = tp_centreline(spec, fsup.x_from_tp_inlet_m)
    p_fs = _l(p_c + sgn * fsup.radial_offset_m * n_fs)
    springs = {
        "tp_forward_support": {
            "kind": "bushing", "body_a": "ground", "body_b": tp_segment_at(spec, fsup.x_from_tp_inlet_m),
            "point_a_m": p_fs, "point_b_m": p_fs,
            "axes": [_l(machine_x), [0.0, 1.0, 0.0], _l(exit_radial)],
            "stiffness_n_per_m": [0.0, fsup.lateral_stiffness_n_per_m, fsup.radial_stiffness_n_per_m],
            "damping_n_s_per_m": [0.0, fsup.damping_n_s_per_m, fsup.damping_n_s_per_m],
            "note": (f"forward support at the {fsup.position} radius: machine-radial and lateral "
                     "only, free along the machine axis"),
        }
    }
    for bj in tp_split["joints"]:
        springs[bj["name"]] = {
            "kind": "bushing", "body_a": bj["body_a"], "body_b": bj["body_b"],
            "point_a_m": _l(bj["point_m"]), "point_b_m": _l(bj["point_m"]),
            "axes": [_l(r) for r in bj["axes"]],
            "stiffness_n_per_m": _l(bj["stiffness_n_per_m"]),
            "damping_n_s_per_m": _l(bj["damping_n_s_per_m"]),
            "rotational_stiffness_n_m_per_rad": _l(bj["rotational_stiffness_n_m_per_rad"]),
            "rotational_damping_n_m_s_per_rad": _l(bj["rotational_damping_n_m_s_per_rad"]),
            "note": (f"beam bushing of the TP duct at s = {bj['s_m']:.3f} m (laws/beam.py): "
                     f"l = {bj['length_m']:.3f} m, wall {1e3 * T.wall_thickness_m:g} mm, "
                     f"E {T.youngs_modulus_pa / 1e9:g} GPa; axes tangent, lateral, normal; "
                     "axial EA/l, shear 0.5 GA/l; torsion GJ/l, bending EI/l"),
        }
    am = T.aft_mount
    hinge = _l(exit_radial) if am.hinge_axis == "radial" else [0.0, 1.0, 0.0]
    other = [0.0, 1.0, 0.0] if am.hinge_axis == "radial" else _l(exit_radial)
    joints = {
        "tp_aft_mount": {
            "type": "chain", "parent": "ground", "child": tp_aft,
            "origin_m": _l(exit_c + am.radial_offset_m * exit_radial),
            "chain": [{"type": "slider", "axis": _l(machine_x)},
                      {"type": "slider", "axis": [0.0, 1.0, 0.0]},
                      {"type": "pin", "axis": hinge},
                      {"type": "pin", "axis": other}],
            "stiffness": [am.kz_n_per_m, am.ky_n_per_m, 0.0, 0.0],
            "damping": [am.cz_n_s_per_m, am.cy_n_s_per_m, 0.0, 0.0],
            "breakaway": [0.0, am.lateral_breakaway_n, am.breakaway_torque_n_m, 0.0],
            "rest_position": [mis.tp_nozzle_offset_m[0], mis.tp_nozzle_offset_m[1], 0.0, 0.0],
            "note": (f"aft mount: longitudinal (Kz) and lateral (Ky) sliding springs, hinge about the "
                     f"{am.hinge_axis} axis with break-away torque, free rotation about the other "
                     "(held by the forward support)"),
        }
    }

    # ------------------------------------------------------------------ floating seals
    e1, e2, e3 = machine_x, np.array([0.0, 1.0, 0.0]), exit_radial
    tilt_n = _rot_z(mis.tp_nozzle_tilt_rad[1]) @ _rot_y(mis.tp_nozzle_tilt_rad[0])
    n_face = tilt_n @ (-e1)
    half_h = T.aft_frame_height_m / 2
    ys = (np.linspace(-0.4, 0.4, fs.sub_contacts) * fs.contact_length_m if fs.sub_contacts > 1
          else np.zeros(1))
    loads: dict[str, dict] = {}
    seal_mat = {"materials": [fs.material, fs.material]} if fs.material else {}
    for which, s in (("outer", 1.0), ("inner", -1.0)):
        seal = getattr(fs, which)
        body = f"{which}_seal"
        com = exit_c + 0.008 * e1 + s * (half_h + 0.004) * e3
        # inertia axes of the reference's (x, y, z): axial, radial, along the seal (right-handed:
        # axial x radial = -lateral), as for the liner and TP (see ms9e.toml)
        axes = np.column_stack([e1, e3, -e2])
        bodies[body] = {"mass_kg": seal.mass_kg, "com_m": _l(com), "inertia_kg_m2": _inertia(seal.inertia_kg_m2),
                        "products": seal.products, "inertia_axes_rpy_rad": _rpy_of(axes),
                        "note": seal.note or "inertia axes: axial, radial, along the seal (assumed)"}
        wear_common = {"law": "archard", "k": k_def, "side": "a", "component": "floating_seal",
                       "temperature_k": fs.temperature_k, **h_def}
        for j, y in enumerate(ys):
            # seal / nozzle: edge on the seal against the nozzle face (normal -e1, towards the seal)
            edge_n = exit_c + 0.012 * e1 + s * (half_h + 0.004) * e3 + y * e2
            mid_n = exit_c + 0.012 * e1 + s * (half_h + 0.004) * e3 + fs.edge_radius_m * e1
            contacts[f"{body}_nozzle_{j + 1}"] = {
                "type": "sphere_plane", "body_a": body, "body_b": "ground",
                "group": "floating_seal", "junction": f"{which}_seal_nozzle",
                "a": {"center_m": _l(edge_n), "radius_m": fs.edge_radius_m},
                "b": {"point_m": _l(edge_n + fs.edge_radius_m * e1), "normal": _l(n_face)},
                "normal": {"law": "linear", "stiffness_n_per_m": fs.normal_stiffness_n_per_m,
                           "damping_n_s_per_m": fs.damping_n_s_per_m},
                "friction": fric(fs.friction), **seal_mat,
                "wear": {**wear_common, "map": {"body": "a", "origin_m": _l(mid_n), "u_axis": _l(e2),
                                                "v_axis": _l(s * e3), "size_m": [fs.contact_length_m * 1.3, 4 * fs.contact_width_m],
                                                "cells": [121, 41], "surface": f"{body}_nozzle_face"}},
                "note": "floating-seal edge against the first-stage nozzle face",
            }
            # seal / TP: edge on the seal against the TP aft-frame rail (normal s*e3)
            edge_t = exit_c + 0.004 * e1 + s * (half_h + fs.edge_radius_m) * e3 + y * e2
            mid_t = exit_c + 0.004 * e1 + s * half_h * e3
            contacts[f"{body}_tp_{j + 1}"] = {
                "type": "sphere_plane", "body_a": body, "body_b": tp_aft,
                "group": "floating_seal", "junction": f"{which}_seal_tp",
                "a": {"center_m": _l(edge_t), "radius_m": fs.edge_radius_m},
                "b": {"point_m": _l(edge_t - s * fs.edge_radius_m * e3), "normal": _l(s * e3)},
                "normal": {"law": "linear", "stiffness_n_per_m": fs.normal_stiffness_n_per_m,
                           "damping_n_s_per_m": fs.damping_n_s_per_m},
                "friction": fric(fs.friction), **seal_mat,
                "wear": {**wear_common, "map": {"body": "a", "origin_m": _l(mid_t), "u_axis": _l(e2),
                                                "v_axis": _l(e1), "size_m": [fs.contact_length_m * 1.3, 4 * fs.contact_width_m],
                                                "cells": [121, 41], "surface": f"{body}_tp_face"}},
                "note": "floating-seal edge against the TP aft frame",
            }
        # pressure holds each seal against both faces; applied in line with the contacts
        loads[f"{body}_axial"] = {
            "body": body, "kind": "force", "direction": _l(-n_face), "frame": "world",
            "point_m": _l(exit_c + 0.012 * e1 + s * (half_h + 0.004) * e3), "static": seal.axial_load_n,
            "note": "static pressure load holding the seal on the nozzle face (assumed; calibrated)",
        }
        loads[f"{body}_radial"] = {
            "body": body, "kind": "force", "direction": _l(-s * e3), "frame": "world",
            "point_m": _l(exit_c + 0.004 * e1 + s * (half_h + fs.edge_radius_m) * e3),
            "static": seal.radial_load_n,
            "note": "static pressure load holding the seal on the TP aft frame (assumed; calibrated)",
        }

    # ------------------------------------------------------------------ pressure loads F1, F2, F3
    dyn = op.dynamic_pressure
    harm = [h.model_dump(exclude_none=True) for h in dyn.harmonics]

    pos = acoustics.duct_positions(spec)
    ac = op.acoustics
    f0 = harm[0]["frequency_hz"] if harm else 0.0

    def station(s_m: float, phase_override=None, ratio_override=None) -> list[tuple[float, float]]:
        """(amplitude ratio, phase delay) of each harmonic at s_m along the duct centreline from
        the head: the acoustic model at the harmonic's frequency (_station_pressure); an explicit
        phase (psi_rad, xi_rad) is the fundamental's, delayed in proportion for the harmonics;
        an explicit ratio is each's."""
        out = []
        for h in harm:
            ratio, phase = _station_pressure(spec, s_m, h["frequency_hz"])
            if phase_override is not None:
                phase = phase_override * h["frequency_hz"] / f0 if f0 else phase_override
            out.append((ratio if ratio_override is None else ratio_override, phase))
        return out

    def shifted(stn: list[tuple[float, float]], sign: float) -> list[dict]:
        """The pressure harmonics scaled by the station's amplitude ratio and delayed by its
        phase and, for a surface the pressure pushes against the load's direction, turned by
        pi."""
        out = []
        for h, (ratio, delay_rad) in zip(harm, stn, strict=True):
            h2 = dict(h)
            for k in ("amplitude", "peak_to_peak"):
                if k in h2:
                    h2[k] = _scaled(h2[k], ratio)
            h2["phase_rad"] = (float(h.get("phase_rad", 0.0)) + delay_rad + (math.pi if sign < 0 else 0.0))
            out.append(h2)
        return out

    # areas from the surfaces the pressure acts on: F2 on the TP's inlet end (its bore section),
    # F3 on its aft frame (height x width, the width 2 pi r / cans of the first-stage nozzle)
    a2_area = op.a1_m2 * op.a2_ratio if op.a2_ratio is not None else math.pi * r_bore**2
    exit_w = 2 * math.pi * T.exit_mean_radius_m / spec.installation.cans
    a3_area = op.a1_m2 * op.a3_ratio if op.a3_ratio is not None else T.aft_frame_height_m * exit_w
    # amplitude ratios and phases: the acoustic model (operating_point.acoustics), explicit
    # psi_rad, xi_rad, acoustics.f2/f3_amplitude_ratio override
    c_liner, c_tp = (math.sqrt(op.gamma * op.gas_constant_j_per_kg_k * t)
                     for t in acoustics.gas_temperatures_k(spec))  # with acoustics.*_offset_k
    st2 = station(pos["F2"], op.psi_rad, ac.f2_amplitude_ratio)
    st3 = station(pos["F3"], op.xi_rad, ac.f3_amplitude_ratio)
    st1 = [(1.0, 0.0)] * len(harm)
    psi = st2[0][1] if harm else (op.psi_rad or 0.0)
    xi = st3[0][1] if harm else (op.xi_rad or 0.0)
    a3 = spec.installation.cant_rad if op.f3_angle_rad is None else op.f3_angle_rad
    f3_dir = np.array([math.cos(a3) * math.cos(op.f3_yaw_rad), math.cos(a3) * math.sin(op.f3_yaw_rad),
                       math.sin(a3)])
    f2_dir = np.array([math.cos(op.f2_angle_rad) * math.cos(op.f2_yaw_rad),
                       math.cos(op.f2_angle_rad) * math.sin(op.f2_yaw_rad), math.sin(op.f2_angle_rad)])
    # the dynamic (internal) pressure pushes the liner's dome upstream (against F1's +x), the TP's
    # inlet end downstream (+x) and the TP's aft end upstream (against F3's exit direction): the
    # walls of a duct carry p (A_in t_in - A_out t_out) -- a closed surface under a uniform
    # pressure has zero resultant force and moment, so the walls' wrench is exactly the end
    # faces' forces at their centroids, reversed.  Cut into segments, each segment's walls carry
    # p (A_a t_a - A_b t_b) of its own end sections: at each beam joint the segment before gets
    # -p A_j t_j and the one after +p A_j t_j ("TPcut_k"), A_j the flow section there (linear
    # from A2 to A3 along the arc).  Summed over the segments this is the bend's wall resultant,
    # p (A2 x - A3 t_exit), whose cross-axis part p A3 sin(c) ~ p A c is carried by the bent
    # walls of the segment(s) where the turn is.  The dead annulus: the hot gas behind the hula
    # seal pushes the liner's aft end upstream over the sealed section the dome (a1) leaves:
    # pi (r_bore^2 - r_in^2) (the annulus between the liner and the TP bore plus the wall's end
    # face) at the hula plane.  Static loads keep today's values and directions (F1s, F2s, F3s at
    # the faces; none on the cuts and the annulus: the reference gives no static loads, the
    # assumed F1s / F3s are nets).  Each station's dynamic pressure is the acoustic model's at
    # its distance along the duct centreline (the cuts' and F3's on the TP's arc).
    r_in = L.diameter_m / 2
    a_ann = math.pi * (r_bore**2 - r_in**2)
    st_ann = station(x_h, ac.annulus_phase_rad, ac.annulus_amplitude_ratio)
    n_cuts = len(tp_split["joints"])
    for key in ("cut_amplitude_ratios", "cut_phases_rad"):
        given = getattr(ac, key)
        if given is not None and len(given) != n_cuts:
            raise ValueError(f"operating_point.acoustics.{key} has {len(given)} values; expected "
                             f"{n_cuts}, one per cut between the TP's {n_cuts + 1} segments")
    st_cuts = []
    stations = [
        ("F1", "liner", op.a1_m2, op.f1_static_n, st1, -1.0, [0.0, *op.f1_offset_m], [1.0, 0.0, 0.0]),
        ("annulus", "liner", a_ann, 0.0, st_ann, -1.0, [x_h, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ("F2", "tp", a2_area, op.f2_static_n, st2, 1.0, [x_tp0, *op.f2_offset_m], _l(f2_dir)),
        ("F3", tp_aft, a3_area, op.f3_static_n, st3, -1.0,
         _l(exit_c + np.array([0.0, *op.f3_offset_m])), _l(f3_dir)),
    ]
    for k, bj in enumerate(tp_split["joints"]):
        f = bj["s_m"] / T.length_m
        a_j = (1 - f) * a2_area + f * a3_area
        st_j = station(x_tp0 + bj["s_m"],
                       ac.cut_phases_rad[k] if ac.cut_phases_rad is not None else None,
                       ac.cut_amplitude_ratios[k] if ac.cut_amplitude_ratios is not None else None)
        st_cuts.append(st_j)
        t_j = bj["axes"][0]
        stations.append((f"TPcut_{k + 1}_fwd", bj["body_a"], a_j, 0.0, st_j, -1.0, _l(bj["point_m"]), _l(t_j)))
        stations.append((f"TPcut_{k + 1}_aft", bj["body_b"], a_j, 0.0, st_j, 1.0, _l(bj["point_m"]), _l(t_j)))
    for name, body, area, static_n, stn, sign, point, direction in stations:
        if area <= 0:
            continue
        ratio, phase = stn[0] if stn else (1.0, 0.0)
        ld = {"body": body, "kind": "pressure", "area_m2": area, "direction": direction, "frame": "world",
              "point_m": point, "static": static_n / area, "harmonics": shifted(stn, sign),
              "note": (f"{name} = {name}s {'-' if sign < 0 else '+'} {ratio:.3f} p_dyn(t - {phase:.3f} "
                       f"rad at the fundamental) x {area:.4g} m^2 ({ac.model} acoustic model)")}
        if dyn.csv is not None:
            ld["csv"] = {**dyn.csv, "scale": sign * ratio * float(dyn.csv.get("scale", 1.0))}
        loads[name] = ld
    if dyn.csv is not None and (psi or xi):
        assumptions.append("a measured pressure CSV is applied without delay at F2 and F3, scaled by "
                           "the fundamental's amplitude ratio (psi, xi apply to harmonics only)")
    pressure_meta = {"a2_m2": a2_area, "a3_m2": a3_area, "annulus_m2": a_ann, "a2_ratio": a2_area / op.a1_m2,
                     "a3_ratio": a3_area / op.a1_m2, "psi_rad": psi, "xi_rad": xi,
                     "f2_amplitude_ratio": st2[0][0] if harm else 1.0,
                     "f3_amplitude_ratio": st3[0][0] if harm else 1.0,
                     "annulus_amplitude_ratio": st_ann[0][0] if harm else 1.0,
                     "annulus_phase_rad": st_ann[0][1] if harm else 0.0,
                     "cut_amplitude_ratios": [s[0][0] if harm else 1.0 for s in st_cuts],
                     "cut_phases_rad": [s[0][1] if harm else 0.0 for s in st_cuts],
                     "sound_speed_liner_m_s": c_liner, "sound_speed_tp_m_s": c_tp,
                     "acoustics": acoustics.summary(spec) if harm else {"model": ac.model}}

    accelerometers = {
        # an accelerometer on the TP ("tp", "tp_mid", "tp_aft") sits on the segment under its point
        k: ({**a, "body": tp_segment_of_point(spec, [to_si(v, "m") for v in a["point_m"]])}
            if str(a.get("body", "")).startswith("tp") and "point_m" in a else a)
        for k, a in spec.accelerometers.items()} or _default_accelerometers(L, T, st, hula, x_tp0, exit_c,
                                                                    r_out, tp_aft, machine_x,
                                                                    exit_radial)

    # the wearing parts' shapes, for wear maps shaped like the parts (combviz.wear.partmaps)
    wear_parts = {
        "hula_finger": {
            "kind": "crown", "count": hula.fingers, "pitch_m": finger_pitch,
            "width_m": finger_pitch - hula.slot_width_m, "slot_m": hula.slot_width_m,
            "length_m": hula.finger_length_m, "crown_radius_m": crown,
            "crown_height_m": hula.finger_height_m + hula.sphere_radius_m,
            "thickness_m": finger_part_m(hula), "bore_radius_m": limit_bore_r, "axial_x_m": x_h,
            "limit_m": h_lim,
            "angles_deg": {f"finger_{k + 1:02d}": 360.0 * k / hula.fingers for k in range(hula.fingers)}},
        "nozzle": {"kind": "footprint", "footprint_u_m": col.worn_length_m,
                   "footprint_v_m": col.worn_width_m,
                   "part_size_m": 0.5 * (col.nozzle_outer_diameter_m - col.nozzle_inner_diameter_m),
                   "part_what": "the nozzle tube's wall (collar.nozzle_outer/inner_diameter_m)",
                   # the map's patch (partmaps.contact_patches): the two spheres share the
                   # reference's worn width along the axis; around the tip, their Hertz patch
                   "tile_axis": "v", "worn_width_axis": "v", "worn_width_m": col.worn_width_m,
                   "what": "fuel-nozzle tip: the worn footprint, about 4 in around the tip (a 90 deg "
                           "arc, u) x 0.5 in along the axis (v), reference"},
        "floating_seal": {"kind": "footprint", "footprint_u_m": fs.contact_length_m,
                          "footprint_v_m": fs.contact_width_m,
                          # the map's patch: the sub-contacts share the 7.5 in edge (a line
                          # contact), each 0.2 in wide across it (reference)
                          "tile_axis": "u", "worn_width_axis": "v",
                          "worn_width_m": fs.contact_width_m,
                          "what": "floating-seal contact: 7.5 in along the seal edge (u) x 0.2 in "
                                  "across it (v), reference"},
        "liner_stop": {"kind": "footprint", "footprint_u_m": math.sqrt(st.footprint_area_m2),
                       "footprint_v_m": math.sqrt(st.footprint_area_m2),
                       "face_u_m": 2.0 * st.block_half_width_m,
                       "part_size_m": st.block_thickness_m,
                       "part_what": "the stop block's thickness (stops.block_thickness_m)",
                       "what": "liner-stop block, loaded fore-aft face: the assumed footprint "
                               "(stops.footprint_area_m2) as a square, on the block's face "
                               "(2 x stops.block_half_width_m wide)"},
    }
    design = {
        "name": spec.name, "description": spec.description,
        "gravity": {"vector_m_s2": g},
        "materials": materials, "bodies": bodies, "joints": joints, "springs": springs,
        "contacts": contacts, "loads": loads, "accelerometers": accelerometers,
        "components": components, "wear": {"depth_basis": spec.wear.depth_basis},
        "run": spec.run.model_dump(),
        "meta": {**spec.meta, "template": "combustor", "can_position": spec.installation.can_position,
                 "start": spec.installation.start,
                 "clock_angle_deg": clock_angle_deg(spec.installation), "assumptions": assumptions,
                 "masses_kg": {"liner": L.mass_kg, "tp": T.mass_kg, "inner_seal": fs.inner.mass_kg,
                               "outer_seal": fs.outer.mass_kg},
                 "hula_finger_limit_m": h_lim, "hula_plane_x_m": x_h, "pressure_loads": pressure_meta,
                 "wear_parts": wear_parts},
    }
    return design


def _default_accelerometers(L, T, st, hula, x_tp0, exit_c, r_out, tp_aft="tp", machine_x=None,
                            exit_radial=None) -> dict:
    """The test's twelve accelerometers where a combustor design names none: the three axes
    (x axial, y lateral, z radial) at four stations on the outer surface at 12 o'clock, where
    a test engineer mounts them (the built-in designs list the same entries explicitly,
    assets/designs/ms9e.toml):

    * liner head: 40 mm ahead of the stop ring, clear of its brackets (the liner's fore-aft
      and lateral motion on its stops and collar);
    * liner aft: 50 mm ahead of the TP inlet, the last station outside the TP (the antinode
      of the liner rocking on its stops);
    * TP inlet: 50 mm aft of the liner overlap, on the TP skin (the antinode of the TP
      rocking on its aft mount, farthest from the hinge);
    * TP aft frame: the frame's top edge, 30 mm ahead of the exit plane (the aft mount's
      motion, the floating seals' drive)."""
    r_tp = r_out + hula.finger_height_m + hula.sphere_radius_m + 0.003  # TP bore + an assumed 3 mm wall
    stations = (
        ("liner_head", "liner", [st.x_m - 0.04, 0.0, r_out], "the liner's fore-aft and lateral "
         "motion on its stops and the fuel-nozzle collar"),
        ("liner_aft", "liner", [x_tp0 - 0.05, 0.0, r_out], "the antinode of the liner rocking on "
         "its stops (the last station outside the TP)"),
        ("tp_inlet", "tp", [x_tp0 + T.overlap_m + 0.05, 0.0, r_tp], "the antinode of the TP "
         "rocking on its aft mount (farthest from the hinge)"),
        ("tp_aft", tp_aft, _l(exit_c - 0.03 * machine_x + 0.5 * T.aft_frame_height_m * exit_radial),
         "the aft mount's "
         "motion and the floating seals' drive"),
    )
    out = {}
    for where, body, point, why in stations:
        for axis, d in (("x", [1.0, 0.0, 0.0]), ("y", [0.0, 1.0, 0.0]), ("z", [0.0, 0.0, 1.0])):
            out[f"{where}_{axis}"] = {"body": body, "point_m": [float(v) for v in point],
                                      "direction": d,
                                      "note": f"assumed location (the reference gives none): {why}"}
    return out
