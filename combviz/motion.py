"""Which rigid-body motion makes each contact group's rubbing.

A contact's rubbing velocity is the tangential part of the relative velocity of its two bodies
at the contact point p:  v_rub = P_t [ v_rel(c) + w_rel x (p - c) ],  with c a reference point
of the body pair (the centroid of all the pair's contact points), v_rel(c) the relative
velocity of body a against body b at c and w_rel their relative angular velocity.  Splitting
v_rel(c) and w_rel into their components along the assembly axes (x axial, y lateral, z radial)
splits v_rub exactly into six parts that add up to it: three translations and three rotations
(roll about x, pitch about y, yaw about z).  For the hula ring, with c at the ring centre:
axial translation rubs every finger, yaw the side fingers (axially), pitch the top and bottom
fingers, lateral translation the top and bottom fingers, radial translation the side fingers,
roll every finger.

Per group the report gives the load-weighted mean of |part| over time and the group's contacts
(sum of L*|part| over sum of L, as the group's rubbing velocity is L*V / L), from the sampled
states (the same samples as the time series).  The parts are signed vectors, so
their magnitudes need not add up to the rubbing speed; the largest one names the motion to
change (a stiffness, a mass, a clearance) to change that group's rubbing.

``motion_amplitudes`` and ``run_settings`` are what a study point records of the motion (the
bodies' and accelerometers' amplitudes of a frequency sweep's point, what the point ran).
"""

from __future__ import annotations

import numpy as np

from combviz.engine.kernel import CO_N

COMPONENTS = ("axial x", "lateral y", "radial z",
              "roll (about x)", "pitch (about y)", "yaw (about z)")


def point_velocity(states: np.ndarray, point_m: np.ndarray) -> np.ndarray:
    """Velocity (ns, 3) of the material point of a body at world point ``point_m``.

    states (ns, 13): COM position, quaternion, COM velocity, angular velocity (world)."""
    r = np.asarray(point_m, float) - states[:, 0:3]
    return states[:, 7:10] + np.cross(states[:, 10:13], r)


def rubbing_parts(states_a, states_b, centre_m, points_m, normals) -> np.ndarray:
    """The definition: the six parts (6, ns, nc, 3) of the rubbing velocity of contacts at
    ``points_m`` (ns, nc, 3) with unit normals ``normals`` (ns, nc, 3): translations x, y, z of
    the relative
    velocity at ``centre_m``, then rotations about x, y, z through it.  The summaries use only
    their sizes, from ``rubbing_part_speeds``; the tests check one against the other."""
    v = point_velocity(states_a, centre_m) - point_velocity(states_b, centre_m)  # (ns, 3)
    w = states_a[:, 10:13] - states_b[:, 10:13]
    r = np.asarray(points_m, float) - np.asarray(centre_m, float)  # (ns, nc, 3)
    n = np.asarray(normals, float)
    ns, nc = r.shape[:2]
    parts = np.zeros((6, ns, nc, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        parts[k] = (v[:, k:k + 1, None] * e)  # broadcast over contacts
        parts[3 + k] = np.cross(w[:, None, k:k + 1] * e, r)
    parts -= np.sum(parts * n, axis=-1, keepdims=True) * n  # tangential parts only
    return parts


def rubbing_part_speeds(states_a, states_b, centre_m, points_m, normals) -> np.ndarray:
    """|part| (6, ns, nc) of ``rubbing_parts`` without forming the vectors (the same numbers,
    several times faster): a part u has tangential size sqrt(|u|^2 - (u.n)^2)."""
    v = point_velocity(states_a, centre_m) - point_velocity(states_b, centre_m)  # (ns, 3)
    w = states_a[:, 10:13] - states_b[:, 10:13]
    r = np.asarray(points_m, float) - np.asarray(centre_m, float)  # (ns, nc, 3)
    n = np.asarray(normals, float)
    rx, ry, rz = r[..., 0], r[..., 1], r[..., 2]
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    out = np.empty((6,) + r.shape[:2])
    for k, nk in enumerate((nx, ny, nz)):  # translation e_k: |v_k| sqrt(1 - n_k^2)
        out[k] = np.abs(v[:, k:k + 1]) * np.sqrt(np.maximum(1.0 - nk * nk, 0.0))
    # rotation e_k x r: x -> (0, -rz, ry), y -> (rz, 0, -rx), z -> (-ry, rx, 0)
    for k, (u2, un) in enumerate((
            (rz * rz + ry * ry, -rz * ny + ry * nz),
            (rz * rz + rx * rx, rz * nx - rx * nz),
            (ry * ry + rx * rx, -ry * nx + rx * ny))):
        out[3 + k] = np.abs(w[:, k:k + 1]) * np.sqrt(np.maximum(u2 - un * un, 0.0))
    return out


def group_rubbing_motion(res, *, own_parts: bool = False) -> dict[str, dict]:
    """Per contact group: its bodies, the reference point, the mean |part| of each of the six
    motion components (m/s) and the largest one.  With ``own_parts``, also each moving body's
    own share (``own_parts_m_s``: body -> component -> m/s): the same parts with the other body
    held still, so a relative part says which of the two bodies makes it."""
    m = res.window_mask()
    if not m.any() or not res.contact_names:
        return {}
    pts = res.point_world_m[m]
    nrm = res.contacts[m][:, :, CO_N:CO_N + 3]
    by_pair: dict[tuple[str, str], list[int]] = {}
    by_group: dict[str, list[int]] = {}
    pair_of = []
    for i, name in enumerate(res.contact_names):
        c = res.design.contacts[name]
        pair_of.append((c.body_a, c.body_b))
        by_pair.setdefault(pair_of[-1], []).append(i)
        by_group.setdefault(c.group or name, []).append(i)
    centre = {pair: pts[:, idx].reshape(-1, 3).mean(axis=0) for pair, idx in by_pair.items()}
    load = np.maximum(res.load_n[m], 0.0)
    out: dict[str, dict] = {}
    for g, idx in by_group.items():
        num = np.zeros(6)
        den = 0.0
        pairs = []
        own: dict[str, np.ndarray] = {}
        own_den: dict[str, float] = {}
        for pair in dict.fromkeys(pair_of[i] for i in idx):
            sel = [i for i in idx if pair_of[i] == pair]
            sa, sb = res.bodies[m, res.slot(pair[0])], res.bodies[m, res.slot(pair[1])]
            mag = rubbing_part_speeds(sa, sb, centre[pair], pts[:, sel], nrm[:, sel])
            wgt = load[:, sel]
            if wgt.sum() <= 0.0:  # never touching: unweighted
                wgt = np.ones_like(wgt)
            num += (mag * wgt).sum(axis=(1, 2))
            den += float(wgt.sum())
            pairs.append({"bodies": list(pair),
                          "reference_point_m": [float(x) for x in centre[pair]]})
            if own_parts:
                still = np.zeros_like(sa)
                for body, (s1, s2) in ((pair[0], (sa, still)), (pair[1], (still, sb))):
                    if body == "ground":
                        continue
                    m1 = rubbing_part_speeds(s1, s2, centre[pair], pts[:, sel], nrm[:, sel])
                    own[body] = own.get(body, 0.0) + (m1 * wgt).sum(axis=(1, 2))
                    own_den[body] = own_den.get(body, 0.0) + float(wgt.sum())
        mean = num / den
        out[g] = {"pairs": pairs,
                  "parts_m_s": {c: float(x) for c, x in zip(COMPONENTS, mean, strict=True)},
                  "largest": COMPONENTS[int(np.argmax(mean))]}
        if own_parts:
            out[g]["own_parts_m_s"] = {
                body: {c: float(x) for c, x in zip(COMPONENTS, v / own_den[body], strict=True)}
                for body, v in own.items()}
    return out


def motion_amplitudes(res) -> dict:
    """Per body over the steady window: half the peak-to-peak of its COM displacement along its
    main direction of motion (m, and that direction) and of its rotation about its mean
    attitude (rad); per accelerometer half its peak-to-peak (m/s^2)."""
    from scipy.spatial.transform import Rotation

    win = res.window_mask()
    bodies = {}
    for name in res.body_names:
        b = res.body(name)[win]
        if b.shape[0] < 2:
            bodies[name] = {"amplitude_m": None, "direction": None, "rotation_amplitude_rad": None}
            continue
        d = b[:, 0:3] - b[:, 0:3].mean(axis=0)
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        u = vt[0]
        rot = Rotation.from_quat(b[:, 3:7])
        rv = (rot.mean().inv() * rot).as_rotvec()
        rv = rv - rv.mean(axis=0)
        _, _, wt = np.linalg.svd(rv, full_matrices=False)
        bodies[name] = {"amplitude_m": float(0.5 * np.ptp(d @ u)),
                        "direction": [round(float(x), 4) for x in u * np.sign(u[np.argmax(
                            np.abs(u))])],
                        "rotation_amplitude_rad": float(0.5 * np.ptp(rv @ wt[0]))}
    acc = {}
    a = res.accel_m_s2[win] if res.accel_m_s2.size else np.zeros((0, 0))
    for i, name in enumerate(res.accel_names):
        acc[name] = float(0.5 * np.ptp(a[:, i])) if a.shape[0] >= 2 else None
    return {"bodies": bodies, "accelerometers": acc}


def run_settings(res) -> dict:
    """What a point actually ran: its duration, step, steady window and cycle."""
    return {"duration_s": float(res.t_end_s), "dt_s": float(res.dt_s),
            "window_s": float(res.t_end_s - res.window_start_s), "cycle_s": float(res.cycle_s)}
