"""State -> recording data, as pure numpy functions (no rerun import; tested on their own).

Frames: a body's *assembly frame* is the assembly frame at t = 0 carried by the body (see the
README's conventions); PyBullet reports each body's COM-principal frame (``BodyInfo.com_m``,
``BodyInfo.rot0``).  A body's pose ``world_from_body`` maps assembly coordinates at t = 0 to
world coordinates now: x_world = R_b x_asm + T_b with R_b = R(q) rot0^T, T_b = p - R_b com0.
Quaternions are x, y, z, w (PyBullet's and rerun's order).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from combviz.engine import kernel as K

# the per-contact series, one scalar each, in this order (one entity per contact)
QUANTITIES = ("load_n", "rubbing_velocity_mm_s", "slip_velocity_mm_s", "lv_w")
QUANTITY_LABELS = ("load N", "rubbing velocity mm/s", "slip velocity mm/s", "L·V W")

# a contact's family (the entity folder under contacts/): the combustor's groups read better
# under these short names; other groups collapse on a shared first word (hula_top, hula_side
# ... -> hula) or stay as they are
FAMILY_ALIASES = {
    "liner_stops": "stops", "nozzle_liner": "nozzle", "floating_seals": "floating_seal",
}


@dataclass(frozen=True)
class Layout:
    """What a recording needs to know about a world: bodies in slot order (slot 0 = ground)
    with their t = 0 COM and principal axes, contact and accelerometer names, each contact's
    group and bodies (slots)."""

    body_names: tuple[str, ...]  # slots 1..nb (ground excluded)
    com0_m: np.ndarray  # (nb + 1, 3), slot 0 = ground (zeros)
    rot0: np.ndarray  # (nb + 1, 3, 3), slot 0 = identity
    contact_names: tuple[str, ...]
    contact_groups: tuple[str, ...]
    contact_body_a: np.ndarray  # (nc,) slots
    contact_body_b: np.ndarray  # (nc,) slots
    accel_names: tuple[str, ...]
    accel_bodies: tuple[str, ...]
    # the run's start (installed) COM and principal quaternions x y z w: poses magnify the
    # motion from here, the static sag at true size (None: from the assembly, com0 / rot0)
    start_com_m: np.ndarray | None = None
    start_quat: np.ndarray | None = None

    @property
    def nb(self) -> int:
        return len(self.body_names) + 1

    def slot(self, body: str) -> int:
        return 0 if body == "ground" else self.body_names.index(body) + 1

    def slot_name(self, slot: int) -> str:
        return "ground" if slot == 0 else self.body_names[slot - 1]

    @classmethod
    def from_world(cls, world, design) -> Layout:
        """From an engine World (its BodyInfo list is in slot order) and its Design."""
        names, com0, rot0, slot = world.initial_frames()
        start_com, start_quat = world.start_poses()
        cts = [design.contacts[n] for n in world.contact_names]
        return cls(
            body_names=names, com0_m=com0, rot0=rot0, start_com_m=start_com, start_quat=start_quat,
            contact_names=tuple(world.contact_names),
            contact_groups=tuple(c.group for c in cts),
            contact_body_a=np.array([slot[c.body_a] for c in cts], dtype=np.int64),
            contact_body_b=np.array([slot[c.body_b] for c in cts], dtype=np.int64),
            accel_names=tuple(world.accel_names),
            accel_bodies=tuple(design.accelerometers[n].body for n in world.accel_names),
        )


# --------------------------------------------------------------------------- names and paths


def path_part(name: str) -> str:
    """An entity-path part from a name: letters, digits, '_', '-', '.' kept, others -> '_'."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name) or "_"


def family(group: str, *, groups: list[str] | tuple[str, ...] = (), name: str = "") -> str:
    """The contact family a group belongs to: ``FAMILY_ALIASES``, else the group's first word
    when another group shares it (hula_top, hula_side -> hula), else the group (or, without a
    group, the contact's name)."""
    if not group:
        return path_part(name) if name else "contacts"
    if group in FAMILY_ALIASES:
        return FAMILY_ALIASES[group]
    head = group.split("_")[0]
    if head != group and sum(1 for g in set(groups) if g.split("_")[0] == head) >= 2:
        return path_part(head)
    return path_part(group)


def contact_families(layout: Layout) -> list[str]:
    gs = list(layout.contact_groups)
    return [family(g, groups=gs, name=n) for g, n in zip(gs, layout.contact_names, strict=True)]


def contact_paths(layout: Layout) -> list[str]:
    """``contacts/<family>/<contact>`` for every contact (its scalar series)."""
    fams = contact_families(layout)
    return [f"contacts/{f}/{path_part(n)}" for f, n in zip(fams, layout.contact_names, strict=True)]


# --------------------------------------------------------------------------- sample rate


def highest_harmonic_hz(design) -> float | None:
    f = [h[1] for ld in design.loads.values() for h in ld.harmonics_si() if h[1] > 0 and h[0] != 0]
    return max(f) if f else None


def default_rate_hz(design, *, per_cycle: int = 10) -> float:
    """``per_cycle`` samples per cycle of the highest load harmonic (1 kHz without one)."""
    f = highest_harmonic_hz(design)
    return per_cycle * f if f else 1000.0


def run_sample_stride(run, design, dt_s: float) -> int:
    """Steps between a run's own samples (timeseries.npz), as Simulation.run samples: at
    ``run.sample_rate_hz``, else 20 per cycle of the highest load harmonic (2 kHz without one),
    at most every step.  A per-cycle recording taps the same steps, so its cycle means are the
    means of the run's own samples."""
    f = highest_harmonic_hz(design)
    rate = run.sample_rate_hz or min(20.0 * f if f else 2000.0, 1.0 / dt_s)
    return max(1, int(round(1.0 / (rate * dt_s))))


def stride_steps(rate_hz: float, dt_s: float) -> int:
    """Steps between recorded samples: the largest stride that samples at ``rate_hz`` or
    faster (at least 1)."""
    return max(1, int(math.floor(1.0 / (rate_hz * dt_s) + 1e-9)))


def window_start_s(run) -> float:
    """Start of the steady window of a Run, as Simulation.configure sets it (from t = 0)."""
    window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
    return run.duration_s - window


def cycle_grid(run, design) -> tuple[float, float]:
    """(origin s, cycle s) of the cycles a run accumulates, as Simulation.configure sets them
    (from t = 0): cycle k spans origin + [k, k + 1) cycle.  A run that stops when steady counts
    its cycles from the end of its ramp, any other from the start of its steady window; the
    cycle is ``run.cycle_s``, else the period of the lowest load harmonic, else a quarter of the
    window.  The steady window of either starts on this grid."""
    window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
    if run.stop_when_steady:
        window = run.duration_s - run.ramp_s
    f = [h[1] for ld in design.loads.values() for h in ld.harmonics_si() if h[1] > 0 and h[0] != 0]
    cycle = run.cycle_s or (1.0 / min(f) if f else window / 4)
    return run.duration_s - window, float(cycle)


def cycle_index(t_s: np.ndarray, origin_s: float, cycle_s: float) -> np.ndarray:
    """The cycle of the grid (origin, cycle) each time falls in (negative before the origin)."""
    return np.floor((np.asarray(t_s, float) - origin_s) / cycle_s + 1e-9).astype(np.int64)


def steady_blocks(n_cycles: int, block_cycles: int | None = None) -> list[tuple[int, int]]:
    """The steady check's blocks of a window of ``n_cycles`` complete cycles (cycle indices
    from the window's start, [first, last) each): ``block_cycles`` cycles each (default the
    check's own, combviz.engine.steady: one cycle below 8, else n // 4), the last block taking
    the cycles left over.  No blocks without a cycle."""
    if n_cycles <= 0:
        return []
    k = block_cycles or max(1, n_cycles // 4)
    nb = max(1, n_cycles // k)
    return [(b * k, (b + 1) * k if b < nb - 1 else n_cycles) for b in range(nb)]


# --------------------------------------------------------------------------- contacts


def contact_scalars(contacts: np.ndarray) -> np.ndarray:
    """Kernel contact outputs (..., nc, NCO) -> (..., nc, 4): normal load N, rubbing and slip
    speed mm/s (norms of the tangential velocity vectors), L·V W (load x rubbing speed).  A
    contact that does not touch at an instant (no load) does not rub: its speeds are 0 there,
    not the relative velocity of two points apart (the stops that never close showed 1-2.5 mm/s
    in the replay while the table said "open")."""
    load = contacts[..., K.CO_FN]
    touching = load > 0.0
    v = np.where(touching, np.linalg.norm(contacts[..., K.CO_V:K.CO_V + 3], axis=-1), 0.0)
    s = np.where(touching, np.linalg.norm(contacts[..., K.CO_S:K.CO_S + 3], axis=-1), 0.0)
    return np.stack([load, 1e3 * v, 1e3 * s, load * v], axis=-1)


def contact_force_on_a(contacts: np.ndarray) -> np.ndarray:
    """Total contact force on body a, world frame (..., nc, 3): F_n n + F_t (the normal points
    from b towards a, the friction force is the one on a)."""
    n = contacts[..., K.CO_N:K.CO_N + 3]
    return contacts[..., K.CO_FN, None] * n + contacts[..., K.CO_FT:K.CO_FT + 3]


# --------------------------------------------------------------------------- rotations


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) x, y, z, w -> rotation matrices (..., 3, 3) (normalized first)."""
    q = np.asarray(q, float)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = q / np.where(n > 0, n, 1.0)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def matrix_to_quat(r: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> quaternions (..., 4) x, y, z, w with w >= 0."""
    r = np.asarray(r, float)
    flat = r.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for k, m in enumerate(flat):
        tr = m[0, 0] + m[1, 1] + m[2, 2]
        if tr > 0:
            s = math.sqrt(tr + 1.0) * 2
            q = (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s
        elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
            s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
            q = 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s
        elif m[1, 1] > m[2, 2]:
            s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
            q = (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s
        else:
            s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
            q = (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s
        out[k] = q
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[out[:, 3] < 0] *= -1.0
    return out.reshape(r.shape[:-2] + (4,))


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of quaternions (..., 4) x, y, z, w."""
    ax, ay, az, aw = (a[..., i] for i in range(4))
    bx, by, bz, bw = (b[..., i] for i in range(4))
    return np.stack([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ], axis=-1)


def scale_rotation(q: np.ndarray, factor: float) -> np.ndarray:
    """The rotation of quaternions q (..., 4) with its angle multiplied by ``factor`` (same
    axis; the angle is taken in (-pi, pi], the result's angle is not wrapped)."""
    q = np.asarray(q, float)
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 3])
    with np.errstate(invalid="ignore", divide="ignore"):
        axis = np.where(s[..., None] > 1e-300, v / s[..., None], 0.0)
    half = 0.5 * factor * angle
    return np.concatenate([axis * np.sin(half)[..., None], np.cos(half)[..., None]], axis=-1)


# --------------------------------------------------------------------------- body poses


def body_poses(bodies: np.ndarray, layout: Layout) -> tuple[np.ndarray, np.ndarray]:
    """``world_from_body`` of every body slot: (R (..., nb, 3, 3), T (..., nb, 3)) from body
    states (..., nb, 13) (COM position, principal-frame quaternion, ...).  Slot 0 (ground)
    is the identity."""
    r = quat_to_matrix(bodies[..., 3:7]) @ np.swapaxes(layout.rot0, -1, -2)
    r[..., 0, :, :] = np.eye(3)
    t = bodies[..., 0:3] - np.einsum("...ij,...j->...i", r, layout.com0_m)
    t[..., 0, :] = 0.0
    return r, t


def to_body_points(points_world: np.ndarray, slots: np.ndarray, bodies: np.ndarray,
                   layout: Layout) -> np.ndarray:
    """World points (..., n, 3), each on body ``slots[n]``, -> that body's assembly frame:
    x_asm = com0 + rot0 R(q)^T (p - p_com)."""
    st = bodies[..., slots, :]  # (..., n, 13)
    rq = quat_to_matrix(st[..., 3:7])
    local = np.einsum("...ji,...j->...i", rq, points_world - st[..., 0:3])
    asm = layout.com0_m[slots] + np.einsum("nij,...nj->...ni", layout.rot0[slots], local)
    ground = slots == 0
    if ground.any():
        asm[..., ground, :] = points_world[..., ground, :]
    return asm


def to_body_vectors(vec_world: np.ndarray, slots: np.ndarray, bodies: np.ndarray,
                    layout: Layout) -> np.ndarray:
    """World vectors (..., n, 3) -> body-frame (assembly axes carried by the body) vectors."""
    st = bodies[..., slots, :]
    rq = quat_to_matrix(st[..., 3:7])
    local = np.einsum("...ji,...j->...i", rq, vec_world)
    out = np.einsum("nij,...nj->...ni", layout.rot0[slots], local)
    ground = slots == 0
    if ground.any():
        out[..., ground, :] = vec_world[..., ground, :]
    return out


def magnified_poses(bodies: np.ndarray, layout: Layout, magnification: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Body poses with the motion since the run's start (the installed state, when the layout
    has one, else the assembly) magnified: the COM displacement times ``magnification`` and the
    rotation angle times ``magnification`` (same axis).  Returns
    (quaternions (..., nb, 4), translations (..., nb, 3)) of ``world_from_body`` for the
    assembly-frame geometry: x' = c0 + m (p - c0) + D_m (x - c0)."""
    inv = np.array([-1.0, -1.0, -1.0, 1.0])
    q0 = matrix_to_quat(layout.rot0)  # principal frame at assembly
    c0 = layout.com0_m
    if layout.start_com_m is None:
        qs, cs = q0, c0
    else:  # magnify the motion from the installed state; the static sag at true size
        qs, cs = np.asarray(layout.start_quat, float), np.asarray(layout.start_com_m, float)
    # world_from_body = (magnified motion since the start) x (start from assembly)
    qd = quat_mul(bodies[..., 3:7], np.broadcast_to(qs * inv, bodies[..., 3:7].shape))
    qm = quat_mul(scale_rotation(qd, magnification),
                  np.broadcast_to(quat_mul(qs, q0 * inv), bodies[..., 3:7].shape))
    qm[..., 0, :] = (0.0, 0.0, 0.0, 1.0)
    c = cs + magnification * (bodies[..., 0:3] - cs)
    dm = quat_to_matrix(qm)
    t = c - np.einsum("...ij,...j->...i", dm, np.broadcast_to(c0, c.shape))
    t[..., 0, :] = 0.0
    return qm, t


def rotate_into(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """v (..., 3) expressed in the frame rotated by q (..., 4): R(q)^T v."""
    return (np.swapaxes(quat_to_matrix(q), -1, -2) @ v[..., None])[..., 0]


# --------------------------------------------------------------------------- colours

# the wear scale of every combviz figure (combviz.colormap): perceptually uniform, unworn
# neutral light grey; past the scale (the wear limit) blue, off the ramp
UNWORN_RGBA = (243, 243, 243, 255)
OVER_LIMIT_RGBA = (40, 90, 210, 255)


def pack_rgba(rgba: np.ndarray) -> np.ndarray:
    """(..., 4) uint8-range colours -> (...,) uint32 0xRRGGBBAA (rerun's Rgba32)."""
    c = np.clip(np.rint(rgba), 0, 255).astype(np.uint32)
    return (c[..., 0] << 24) | (c[..., 1] << 16) | (c[..., 2] << 8) | c[..., 3]


def unpack_rgba(packed: np.ndarray) -> np.ndarray:
    p = np.asarray(packed, dtype=np.uint32)
    return np.stack([(p >> 24) & 255, (p >> 16) & 255, (p >> 8) & 255, p & 255], axis=-1)


def wear_colors(depth_m: np.ndarray, scale_m: float) -> np.ndarray:
    """Per-vertex colours (packed Rgba32) of wear depths: 0 -> neutral light grey, (0, scale]
    along the wear scale (combviz.colormap), above ``scale_m`` (e.g. the component's wear limit)
    blue."""
    from combviz import colormap

    d = np.asarray(depth_m, float)
    f = d / scale_m if scale_m > 0 else np.zeros_like(d)
    rgb = colormap.rgb_float(f) * 255.0
    rgba = np.concatenate([rgb, np.full(d.shape + (1,), 255.0)], axis=-1)
    rgba[d <= 0] = UNWORN_RGBA
    rgba[f > 1.0] = OVER_LIMIT_RGBA
    return pack_rgba(rgba)
