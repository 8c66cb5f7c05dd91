"""State -> scene data for the viewer, as pure numpy functions (no viser; tested alone).

Frames (README "Conventions"): every point is in the *assembly frame* (the world at t = 0).
A body's mesh is given relative to its t = 0 centre of mass ``com0`` in assembly axes.  The
engine reports each body's COM ``p`` and the quaternion ``q`` (x, y, z, w) of its principal
frame, whose t = 0 orientation is ``rot0``; the body's rotation since t = 0 is
R_b = R(q) rot0^T.  Shown at magnification M, the body sits at com0 + M (p - com0), turned by
the rotation vector of R_b times M: the micron motion is magnified, the geometry is not.
viser wants quaternions as w, x, y, z: converted here, nowhere else.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field

import numpy as np

from combviz.engine.kernel import CO_FN, CO_FT, CO_N, CO_PA

MAX_MAGNIFIED_ANGLE_RAD = 0.5  # a magnified rotation is clamped here (it is a picture)


@dataclass(frozen=True)
class Part:
    """One mesh: vertices (n, 3) relative to its body's t = 0 COM, in assembly axes."""

    name: str
    body: str  # a body name or "ground"
    vertices: np.ndarray
    faces: np.ndarray
    color: tuple[int, int, int]
    opacity: float = 1.0


@dataclass(frozen=True)
class Layout:
    """Bodies in the engine's slot order (slot 0 = ground) with their t = 0 COM and principal
    axes; contacts with their group and the slot of body a."""

    body_names: tuple[str, ...]
    com0_m: np.ndarray  # (nb + 1, 3)
    rot0: np.ndarray  # (nb + 1, 3, 3)
    contact_names: tuple[str, ...]
    contact_groups: tuple[str, ...]
    contact_slot_a: np.ndarray  # (nc,)
    junctions: tuple[str, ...] = field(default=())
    # the run's start (installed) COM and principal quaternions x y z w: motion is magnified
    # from here, the static sag shown at true size (None: from the assembly, com0 / rot0)
    start_com_m: np.ndarray | None = None
    start_quat: np.ndarray | None = None

    def slot(self, body: str) -> int:
        return 0 if body == "ground" else self.body_names.index(body) + 1


# --------------------------------------------------------------------------- rotations


def quat_xyzw_to_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rotvec_from_matrix(r: np.ndarray) -> np.ndarray:
    """Rotation vector (axis * angle, rad) of a rotation matrix."""
    c = max(-1.0, min(1.0, 0.5 * (np.trace(r) - 1.0)))
    angle = math.acos(c)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if angle < 1e-6:
        return 0.5 * w  # small angle: sin(angle) ~ angle
    if math.pi - angle < 1e-6:
        # 180 deg: axis from the symmetric part
        axis = np.sqrt(np.maximum(np.diag(r) + 1.0, 0.0) / 2.0)
        j = int(np.argmax(axis))
        axis = (r[:, j] + np.eye(3)[j]) / (2.0 * axis[j])
        return angle * axis / np.linalg.norm(axis)
    return angle * w / (2.0 * math.sin(angle))


def wxyz_from_rotvec(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]]) / math.sqrt(
            1.0 + 0.25 * angle * angle)
    axis = np.asarray(v, float) / angle
    s = math.sin(0.5 * angle)
    return np.array([math.cos(0.5 * angle), *(s * axis)])


def matrix_from_rotvec(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-15:
        return np.eye(3)
    k = np.asarray(v, float) / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * kx @ kx


def magnified_poses(layout: Layout, bodies: np.ndarray, magnification: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per slot: the shown position (nb+1, 3), quaternion w, x, y, z (nb+1, 4) and rotation
    matrix (nb+1, 3, 3) of each body at ``magnification``, from engine body states
    ``bodies`` (nb+1, 13: COM position, quaternion x y z w, velocities)."""
    nb = len(layout.com0_m)
    pos = np.array(layout.com0_m, float)
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (nb, 1))
    rots = np.tile(np.eye(3), (nb, 1, 1))
    m = float(magnification)
    for s in range(1, nb):
        p = bodies[s, :3]
        r_b = quat_xyzw_to_matrix(bodies[s, 3:7]) @ layout.rot0[s].T
        p0, r_s = layout.com0_m[s], np.eye(3)
        if layout.start_com_m is not None:  # magnify the motion from the installed state
            p0 = layout.start_com_m[s]
            r_s = quat_xyzw_to_matrix(layout.start_quat[s]) @ layout.rot0[s].T
        pos[s] = p0 + m * (p - p0)
        v = m * rotvec_from_matrix(r_b @ r_s.T)
        ang = float(np.linalg.norm(v))
        if ang > MAX_MAGNIFIED_ANGLE_RAD:
            v = v * (MAX_MAGNIFIED_ANGLE_RAD / ang)
        rots[s] = matrix_from_rotvec(v) @ r_s
        wxyz[s] = wxyz_from_rotvec(rotvec_from_matrix(rots[s]))
    return pos, wxyz, rots


def contact_arrows(layout: Layout, contacts: np.ndarray, pos: np.ndarray, rots: np.ndarray, *,
                   scale_m_per_n: float, min_force_n: float = 1e-3
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Force on body a at each loaded contact as arrows (k, 2, 3) start/end in the shown scene,
    and the indices (k,) of the contacts drawn.  The start is the contact point carried by body
    a's shown pose; the length is ``scale_m_per_n`` times the force (normal + friction)."""
    a = layout.contact_slot_a
    fn = contacts[:, CO_FN]
    force = contacts[:, CO_N:CO_N + 3] * fn[:, None] + contacts[:, CO_FT:CO_FT + 3]
    mag = np.linalg.norm(force, axis=1)
    idx = np.nonzero(mag > min_force_n)[0]
    pa = contacts[idx, CO_PA:CO_PA + 3]
    rel = pa - layout.com0_m[a[idx]]
    start = pos[a[idx]] + np.einsum("nij,nj->ni", rots[a[idx]], rel)
    end = start + scale_m_per_n * force[idx]
    return np.stack([start, end], axis=1), idx


# --------------------------------------------------------------------------- colours

# the wear scale of every combviz figure (combviz.colormap): perceptually uniform, unworn neutral


def colormap(x: np.ndarray) -> np.ndarray:
    """Values in [0, 1] (clipped; NaN -> 0) -> (n, 3) uint8 colours of the wear scale
    (combviz.colormap: 0 = unworn, neutral light grey; darker red-brown deeper)."""
    from combviz import colormap as wear_cmap

    return wear_cmap.rgb_uint8(x)


def legend_html(vmax_mm: float, *, title: str, unit: str = "mm") -> str:
    from combviz import colormap as wear_cmap

    mid = 0.5 * vmax_mm
    return (f"<div id='combviz-legend' style='font-size:11px'>{html.escape(title)}"
            "<div style='height:10px;border-radius:2px;border:1px solid #bbb;"
            f"background:linear-gradient(to right, {wear_cmap.css_stops()})'>"
            "</div><div style='display:flex;justify-content:space-between'>"
            f"<span>0 (unworn)</span><span>{mid:.3g}</span><span>{vmax_mm:.3g} {unit}</span>"
            "</div></div>")


# --------------------------------------------------------------------------- wear maps


def map_points(m: dict) -> np.ndarray:
    """Cell centres of a wear map (nu, nv, 3) in its body's frame (assembly coordinates)."""
    u = np.asarray(m["u_m"], float)
    v = np.asarray(m["v_m"], float)
    o = np.asarray(m["origin_m"], float)
    eu = np.asarray(m["u_axis"], float)
    ev = np.asarray(m["v_axis"], float)
    if m.get("projection", "plane") != "cylinder":
        return o + u[:, None, None] * eu + v[None, :, None] * ev
    ap = np.asarray(m["axis_point_m"], float)
    r = o - ap
    r = r - np.dot(r, ev) * ev
    radius = float(np.linalg.norm(r))
    e1 = r / radius
    e2 = np.cross(ev, e1)
    sense = 1.0 if float(np.dot(eu, e2)) >= 0 else -1.0
    phi = u / (sense * radius)
    c0 = o - radius * e1
    ring = c0 + radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    return ring[:, None, :] + v[None, :, None] * ev


def heatmap(maps: dict, *, vmax_m: float | None = None, floor: float = 0.01
            ) -> tuple[dict[str, tuple[np.ndarray, np.ndarray]], float]:
    """Wear maps -> per body: the worn cells' centres (n, 3, assembly coordinates) and colours
    (n, 3 uint8) on one depth scale (0 .. ``vmax_m``, default the deepest cell); cells below
    ``floor`` x vmax are left out.  Returns (per body, vmax_m)."""
    if vmax_m is None:
        vmax_m = max((float(np.max(m["depth_m"])) for m in maps.values()), default=0.0)
    out: dict[str, list] = {}
    if vmax_m <= 0:
        return {}, 0.0
    for m in maps.values():
        d = np.asarray(m["depth_m"], float)
        keep = d > floor * vmax_m
        if not keep.any():
            continue
        pts = map_points(m)[keep]
        cols = colormap(d[keep] / vmax_m)
        out.setdefault(m["body"], []).append((pts, cols))
    merged = {b: (np.concatenate([p for p, _ in v]), np.concatenate([c for _, c in v]))
              for b, v in out.items()}
    return merged, vmax_m


def junction_marker(summary: dict) -> tuple[str, np.ndarray] | None:
    """(wearing body, position in its frame) of the junction that sets the inspection interval:
    the mean of its contacts' positions (load-weighted means over the window)."""
    by = summary.get("interval_set_by") or {}
    pts, body = [], None
    for c in by.get("contacts") or []:
        row = (summary.get("contacts") or {}).get(c) or {}
        if row.get("position_x_m") is None:
            continue
        pts.append([row["position_x_m"], row["position_y_m"], row["position_z_m"]])
        body = row.get("wearing_body") or body
    if not pts or body is None:
        return None
    return body, np.mean(np.array(pts, float), axis=0)


# --------------------------------------------------------------------------- meshes


def tube(x0: float, x1: float, r0: float, r1: float | None = None, *, n: int = 48,
         centre=(0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """An open cylinder (or cone) along x from x0 (radius r0) to x1 (radius r1)."""
    r1 = r0 if r1 is None else r1
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    ring = np.stack([np.zeros(n), -np.sin(a), np.cos(a)], axis=1)
    c = np.array([0.0, *centre])
    v = np.concatenate([c + ring * r0 + [x0, 0, 0], c + ring * r1 + [x1, 0, 0]])
    return v, _band_faces(n, 2)


def _band_faces(n: int, rings: int) -> np.ndarray:
    f = []
    for k in range(rings - 1):
        for i in range(n):
            j = (i + 1) % n
            a, b, c, d = k * n + i, k * n + j, (k + 1) * n + i, (k + 1) * n + j
            f += [[a, b, d], [a, d, c]]
    return np.array(f, dtype=np.uint32)


def loft(rings: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A surface through closed rings of equal point counts (each (n, 3))."""
    n = len(rings[0])
    return np.concatenate(rings), _band_faces(n, len(rings))


def box(centre, half, axes=None) -> tuple[np.ndarray, np.ndarray]:
    """A box of half-extents ``half`` along ``axes`` (rows; default the assembly axes)."""
    axes = np.eye(3) if axes is None else np.asarray(axes, float)
    c = np.asarray(centre, float)
    h = np.asarray(half, float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    v = c + (corners * h) @ axes
    f = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]],
                 dtype=np.uint32)
    return v, f


def _rounded_rect_ring(x: float, half_w: float, half_h: float, n: int, power: float = 6.0,
                       centre_z: float = 0.0) -> np.ndarray:
    """A superellipse in the y-z plane at x (the TP's aft frame), starting at +z like tube()."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    s, c = -np.sin(a), np.cos(a)
    e = 2.0 / power
    y = half_w * np.sign(s) * np.abs(s) ** e
    z = half_h * np.sign(c) * np.abs(c) ** e + centre_z
    return np.stack([np.full(n, x), y, z], axis=1)


def _part(name, body, vf, color, com0, opacity=1.0) -> Part:
    v, f = vf
    return Part(name, body, np.asarray(v, float) - np.asarray(com0, float), f, color, opacity)


LINER = (176, 186, 200)
TP = (214, 170, 120)
FINGER = (196, 128, 60)
SEAL = (120, 150, 200)
GROUND = (150, 150, 150)
GROUND_OPACITY = 0.25


def combustor_parts(spec, design) -> list[Part]:
    """Meshes of a combustor template (a CombustorSpec) for its generated ``design``: the
    liner with its stop brackets and each hula finger, the TP (round inlet lofted to the aft
    frame), the floating seals, and the ground parts (stop blocks, fuel nozzle, first-stage
    nozzle face, TP mounts) translucent.  Dimensions the template does not give (TP exit width,
    finger length, part thicknesses) are picked for the picture only."""
    from combviz.combustor.build import machine_axes, radial, tangential

    L, T, st = spec.liner, spec.transition_piece, spec.stops
    hula, fs = spec.hula, spec.floating_seals
    com = {n: np.array(b.com_m, float) for n, b in design.bodies.items()}
    zero = np.zeros(3)
    r_l = L.diameter_m / 2
    parts = [_part("liner", "liner", tube(0.0, L.length_m, r_l, n=64), LINER, com["liner"])]
    # stops: liner bracket and ground block
    r_b = r_l + st.bracket_height_m
    for i in range(st.count):
        phi = st.start_angle_rad + 2 * math.pi * i / st.count
        er, et = radial(phi), tangential(phi)
        axes = np.array([[1.0, 0.0, 0.0], et, er])
        xc = st.x_m + st.block_thickness_m / 2
        parts.append(_part(f"stop_{i + 1}_bracket", "liner",
                           box(np.array([xc, 0, 0]) + (r_l + 0.5 * st.bracket_height_m) * er,
                               [st.block_thickness_m, 2.2 * st.block_half_width_m,
                                0.5 * st.bracket_height_m], axes), LINER, com["liner"]))
        parts.append(_part(f"stop_{i + 1}_block", "ground",
                           box(np.array([xc, 0, 0]) + r_b * er,
                               [0.5 * st.block_thickness_m, st.block_half_width_m, 0.012], axes),
                           GROUND, zero, GROUND_OPACITY + 0.2))
    # hula fingers: a leaf on the liner's aft end touching the TP bore
    x_h = L.length_m - hula.x_from_liner_aft_m
    r_f = r_l + hula.finger_height_m
    r_bore = r_f + hula.sphere_radius_m
    pitch = 2 * math.pi * r_bore / hula.fingers
    width = max(pitch - hula.slot_width_m, 0.2 * pitch)
    for k in range(hula.fingers):
        phi = 2 * math.pi * k / hula.fingers
        er, et = radial(phi), tangential(phi)
        axes = np.array([[1.0, 0.0, 0.0], et, er])
        centre = np.array([x_h, 0.0, 0.0]) + (r_bore - 0.0015) * er
        parts.append(_part(f"finger_{k + 1:02d}", "liner",
                           box(centre, [0.03, 0.5 * width, 0.0012], axes), FINGER, com["liner"]))
    # transition piece: round inlet lofted to a rounded-rectangle aft frame along its bent
    # centreline (combustor.build.tp_centreline), one part per rigid segment on its own body
    from combviz.combustor.build import tp_centreline, tp_segment_names

    x0 = L.length_m - T.overlap_m
    n = 64
    half_h = T.aft_frame_height_m / 2 + 0.01
    names = [b for b in tp_segment_names(T.segments) if b in com] or ["tp"]
    y_hat = np.array([0.0, 1.0, 0.0])

    def ring(f):
        p, _, nrm = tp_centreline(spec, f * T.length_m)
        circle = tube(0.0, 0.0, r_bore + 0.003, n=n)[0][:n]
        rect = _rounded_rect_ring(0.0, 0.24, half_h, n)
        w = 0.5 - 0.5 * math.cos(math.pi * f)
        loc = (1 - w) * circle + w * rect
        return p + np.outer(loc[:, 1], y_hat) + np.outer(loc[:, 2], nrm)

    k = len(names)
    for i, body in enumerate(names):
        fs_ = np.linspace(i / k, (i + 1) / k, max(2, 9 // k + 1))
        parts.append(_part(body, body, loft([ring(f) for f in fs_]), TP, com[body], 0.45))
    # floating seals
    mx, er_exit = machine_axes(spec.installation.cant_rad)
    axes = np.array([mx, [0.0, 1.0, 0.0], er_exit])
    for which in ("outer", "inner"):
        body = f"{which}_seal"
        if body in com:
            half = [0.008, 0.65 * fs.contact_length_m, 0.004]
            parts.append(_part(body, body, box(com[body], half, axes), SEAL, com[body]))
    # ground: fuel nozzle, first-stage nozzle face, TP aft mount and forward support
    col = spec.collar
    parts.append(_part("fuel_nozzle", "ground",
                       tube(-0.25, col.x_m + col.sphere_spacing_m, col.sphere_radius_m, n=32),
                       GROUND, zero, GROUND_OPACITY + 0.2))
    exit_c = tp_centreline(spec, T.length_m)[0]
    parts.append(_part("first_stage_nozzle", "ground",
                       box(exit_c + 0.03 * mx, [0.01, 0.3, half_h + 0.05], axes), GROUND, zero,
                       GROUND_OPACITY))
    am = T.aft_mount
    parts.append(_part("aft_mount", "ground",
                       box(exit_c + am.radial_offset_m * er_exit + 0.02 * mx, [0.015, 0.04, 0.02],
                           axes), GROUND, zero, GROUND_OPACITY + 0.2))
    fsup = T.forward_support
    sgn = 1.0 if fsup.position == "outer" else -1.0
    p_c, _, n_fs = tp_centreline(spec, fsup.x_from_tp_inlet_m)
    p_fs = p_c + sgn * (fsup.radial_offset_m + 0.03) * n_fs
    parts.append(_part("forward_support", "ground", box(p_fs, [0.02, 0.03, 0.03]), GROUND, zero,
                       GROUND_OPACITY + 0.2))
    return parts


def generic_parts(design) -> list[Part]:
    """Each body as the box of its mass and inertia (principal axes), for designs without a
    template."""
    parts = []
    for name, b in design.bodies.items():
        tensor = b.inertia_tensor_assembly()
        moments, axes = np.linalg.eigh(tensor)
        i1, i2, i3 = moments
        m = b.mass_kg
        # box: I1 = m/12 (b^2 + c^2) ... -> a^2 = 6 (I2 + I3 - I1) / m
        sq = np.maximum(6.0 / m * np.array([i2 + i3 - i1, i1 + i3 - i2, i1 + i2 - i3]), 1e-8)
        half = 0.5 * np.sqrt(sq)
        v, f = box(np.zeros(3), half, axes.T)
        parts.append(Part(name, name, v, f, LINER))
    return parts


def scene_points(parts: list[Part], layout: Layout) -> np.ndarray:
    """Every mesh vertex of the assembly at t = 0 in assembly coordinates (n, 3)."""
    pts = []
    for p in parts:
        c = layout.com0_m[layout.slot(p.body)] if p.body != "ground" else np.zeros(3)
        pts.append(p.vertices + c)
    return np.concatenate(pts) if pts else np.zeros((1, 3))


def scene_extent(parts: list[Part], layout: Layout) -> tuple[np.ndarray, float]:
    """Centre and size (bounding-box diagonal, m) of the assembly at t = 0."""
    allp = scene_points(parts, layout)
    lo, hi = allp.min(0), allp.max(0)
    return 0.5 * (lo + hi), float(np.linalg.norm(hi - lo))


# --------------------------------------------------------------------------- camera


def camera_basis(position, look_at, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Rows: the camera's right, up and forward unit vectors (forward: towards look_at)."""
    f = np.asarray(look_at, float) - np.asarray(position, float)
    f = f / np.linalg.norm(f)
    r = np.cross(f, np.asarray(up, float))
    if np.linalg.norm(r) < 1e-9:  # looking along up: any right will do
        r = np.cross(f, [1.0, 0.0, 0.0])
    r = r / np.linalg.norm(r)
    return np.array([r, np.cross(r, f), f])


def project(points: np.ndarray, *, position, look_at, fov_y_rad: float, aspect: float,
            up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Points (n, 3) -> normalized screen coordinates (n, 2) of a pinhole camera: x right,
    y up, -1 .. 1 across the view (vertical field of view ``fov_y_rad``, width / height
    ``aspect``); points behind the camera come out NaN."""
    basis = camera_basis(position, look_at, up)
    rel = (np.asarray(points, float) - np.asarray(position, float)) @ basis.T
    depth = rel[:, 2]
    ty = math.tan(0.5 * fov_y_rad)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.stack([rel[:, 0] / (depth * ty * aspect), rel[:, 1] / (depth * ty)], axis=1)
    out[depth <= 0] = np.nan
    return out


def fit_camera(points: np.ndarray, *, direction, fov_y_rad: float, aspect: float,
               margin: float = 1.08, up=(0.0, 0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) of a camera looking along ``-direction`` at the middle of the
    points' bounding box, as close as it can be with every point in view: the farthest point
    from the view's centre lands at 1 / ``margin`` of the half-width or half-height."""
    pts = np.asarray(points, float)
    lo, hi = pts.min(0), pts.max(0)
    centre = 0.5 * (lo + hi)
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    basis = camera_basis(centre + d, centre, up)
    rel = (pts - centre) @ basis.T  # right, up, forward from the centre
    ty = math.tan(0.5 * fov_y_rad) / margin
    tx = ty * aspect
    # a point at (x, y, z) is in view from distance D while |x| <= tx (D + z), |y| <= ty (D + z)
    dist = float(np.max(np.maximum(np.abs(rel[:, 0]) / tx, np.abs(rel[:, 1]) / ty) - rel[:, 2]))
    size = float(np.linalg.norm(hi - lo)) or 1.0
    dist = max(dist, 0.05 * size)
    return centre + dist * d, centre


def label_anchor(point, *, position, look_at, fov_y_rad: float, aspect: float,
                 up=(0.0, 0.0, 1.0)) -> str:
    """The anchor that keeps a label at ``point`` inside the view: its text runs towards the
    view's middle (a label on the right half is anchored by its right end)."""
    xy = project(np.asarray(point, float)[None, :], position=position, look_at=look_at,
                 fov_y_rad=fov_y_rad, aspect=aspect, up=up)[0]
    if not np.isfinite(xy).all():
        return "bottom-center"
    vert = "top" if xy[1] > 0.4 else "bottom"
    horiz = "right" if xy[0] > 0.15 else ("left" if xy[0] < -0.15 else "center")
    return f"{vert}-{horiz}"


# --------------------------------------------------------------------------- force arrows

ARROW_FRACTION = 0.15  # the largest steady load's arrow, as a fraction of the assembly's size


def arrow_scale_m_per_n(max_load_n: float, size_m: float, *,
                        fraction: float = ARROW_FRACTION) -> float:
    """Arrow length per newton that draws ``max_load_n`` as ``fraction`` of ``size_m``."""
    if not (max_load_n > 0 and math.isfinite(max_load_n)):
        return fraction * size_m / 1000.0  # nothing loaded yet: 1 kN at the fraction
    return fraction * size_m / max_load_n


def largest_steady_load(summary: dict) -> tuple[str | None, float]:
    """(contact, mean load N) of the contact with the largest mean load over the window."""
    best, name = 0.0, None
    for c, row in (summary.get("contacts") or {}).items():
        v = row.get("mean_load_n")
        if v is not None and math.isfinite(v) and v > best:
            best, name = float(v), c
    return name, best


def axes_triad(lo, hi, *, fraction: float = 0.12) -> tuple[np.ndarray, float]:
    """Where the axes triad stands (the bounding box's low corner) and its arm length."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return lo.copy(), fraction * float(np.max(hi - lo))


def scale_bar(lo, hi, length_m: float) -> np.ndarray:
    """A scale bar of ``length_m`` along x under the assembly's bounding box, at its front
    (low y) and bottom: (2, 3) end points, with end ticks of 10 % of its length as (3, 2, 3)
    segments (bar, tick, tick)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    z = lo[2] - 0.04 * (hi[2] - lo[2])
    a = np.array([0.5 * (lo[0] + hi[0]) - 0.5 * length_m, lo[1], z])
    b = a + [length_m, 0.0, 0.0]
    t = np.array([0.0, 0.0, 0.1 * length_m])
    return np.array([[a, b], [a - t / 2, a + t / 2], [b - t / 2, b + t / 2]])
