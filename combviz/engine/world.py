"""Build a PyBullet world from a Design, and the arrays the kernel works on.

This module and ``engine.sim`` are the only code that imports pybullet.  One
``BulletClient`` per World (no global state).  Bodies have no PyBullet collision shape:
combviz computes every contact itself.  Each body's PyBullet frame is its COM-principal
frame (diagonalized full inertia tensor, a proper rotation).
"""

from __future__ import annotations

import contextlib
import math
import os
import signal
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@contextlib.contextmanager
def quiet_c_output():
    """Silence what PyBullet's C code prints (build banner, 'argv[0]=') on fds 1 and 2."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
    except (OSError, ValueError):  # no real file descriptors (embedded, captured)
        yield
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


@contextlib.contextmanager
def signals_end_at_once():
    """SIGINT and SIGTERM at their default action (the process ends at once) while PyBullet
    builds a world and measures it.  A Python signal handler (combviz.cli turns both into
    KeyboardInterrupt) runs only between two calls into C: a design whose build sat for
    minutes inside one PyBullet call ignored SIGTERM until SIGKILL.  The code inside writes
    nothing, so ending there loses nothing (a run's folder and recording are started after
    the world is built).  Only in the main thread (signal dispositions are set there; a
    viewer's or a worker's thread builds with the process's own handling); a signal the
    process ignores stays ignored; the handlers are put back on the way out."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            h = signal.getsignal(sig)
            if h is not signal.SIG_IGN and h is not None:
                old[sig] = signal.signal(sig, signal.SIG_DFL)
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


with quiet_c_output():
    import pybullet as pb
    from pybullet_utils import bullet_client

from combviz.engine import kernel as K
from combviz.errors import InputError
from combviz.fileio import MAX_CSV_BYTES, input_file_problem
from combviz.laws import registry
from combviz.laws.normal import (
    contact_mindlin_coefficient,
    effective_modulus,
    hertz_coefficient,
    preload_interference,
)
from combviz.design.model import GROUND, LOAD_UNITS, Design
from combviz.units import to_si

_JOINT_CHAINS = {
    "fixed": [pb.JOINT_FIXED],
    "pin": [pb.JOINT_REVOLUTE],
    "slider": [pb.JOINT_PRISMATIC],
    "cylindrical": [pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE],
    "universal": [pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE],
    "planar": [pb.JOINT_PRISMATIC, pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE],
    "spherical": [pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE],
}
_DUMMY_MASS = 1e-9
_DUMMY_INERTIA = 1e-12


def quat_to_matrix(q) -> np.ndarray:
    """Quaternion (x, y, z, w) -> rotation matrix (the inverse of ``matrix_to_quat``)."""
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def matrix_to_quat(r: np.ndarray) -> tuple[float, float, float, float]:
    """Rotation matrix -> quaternion (x, y, z, w)."""
    m = r
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)


def principal_frame(tensor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(principal moments, rotation R with det +1 whose columns are the principal axes)."""
    moments, vecs = np.linalg.eigh(tensor)
    if np.linalg.det(vecs) < 0:
        vecs[:, 2] *= -1
    return moments, vecs


@dataclass
class BodyInfo:
    name: str
    slot: int
    mass_kg: float
    com_m: np.ndarray
    rot0: np.ndarray  # principal axes in assembly frame
    moments: np.ndarray
    mb: int = -1  # pybullet multibody id
    link: int = -1  # -1 = base


@dataclass
class JointDof:
    joint: str
    dof: int
    mb: int
    pb_index: int
    stiffness: float
    damping: float
    breakaway: float
    rest: float


@dataclass
class World:
    design: Design
    dt_s: float
    client: bullet_client.BulletClient
    bodies: list[BodyInfo]
    contact_names: list[str]
    spring_names: list[str]
    load_names: list[str]
    accel_names: list[str]
    joint_dofs: list[JointDof]
    arrays: dict[str, np.ndarray]
    custom_contacts: np.ndarray  # indices of contacts using a Python law
    custom_params: dict = field(default_factory=dict)
    stability: list[tuple[str, float]] = field(default_factory=list)
    # body states (nb+1, 13) the run starts from when it was settled to its installed state
    # (None: the assembly); pictures magnify the motion from here, not the static sag
    start_state: np.ndarray | None = None

    @property
    def cid(self) -> int:
        return self.client._client

    def initial_frames(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, dict[str, int]]:
        """Bodies in slot order (slot 0 = ground): their names (slots 1..nb), t = 0 COM (nb+1, 3)
        and principal axes (nb+1, 3, 3), and the slot of every body name including "ground"."""
        infos = sorted(self.bodies, key=lambda i: i.slot)
        com0 = np.zeros((len(infos) + 1, 3))
        rot0 = np.tile(np.eye(3), (len(infos) + 1, 1, 1))
        for i in infos:
            com0[i.slot] = i.com_m
            rot0[i.slot] = i.rot0
        names = tuple(i.name for i in infos)
        return names, com0, rot0, {n: k + 1 for k, n in enumerate(names)} | {"ground": 0}

    def start_poses(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The run's start COM (nb+1, 3) and principal quaternions x, y, z, w (nb+1, 4) when it
        was settled to its installed state, else (None, None)."""
        if self.start_state is None:
            return None, None
        return self.start_state[:, 0:3].copy(), self.start_state[:, 3:7].copy()

    def close(self) -> None:
        if self.client._client < 0:
            return
        try:
            self.client.disconnect()
        except Exception:  # already gone
            pass
        self.client._client = -1  # so BulletClient.__del__ does not disconnect again


def _local_point(info: BodyInfo | None, p) -> np.ndarray:
    p = np.asarray(p, float)
    if info is None:
        return p
    return info.rot0.T @ (p - info.com_m)


def _local_dir(info: BodyInfo | None, d) -> np.ndarray:
    d = np.asarray(d, float)
    return d if info is None else info.rot0.T @ d


def build_world(design: Design, *, dt_s: float, design_file: str | Path = "<design>") -> World:
    """Create the PyBullet client, bodies and joints, and pack the kernel arrays."""
    with signals_end_at_once():
        with quiet_c_output():
            client = bullet_client.BulletClient(connection_mode=pb.DIRECT)
        try:
            return _build(design, dt_s, client, str(design_file))
        except BaseException:
            client.disconnect()
            client._client = -1
            raise


# PyBullet's world, read when a world is built (module constants, so a measurement can build
# PyBullet's defaults: RESET_FLAGS = 0, NO_COLLISION_PAIRS = False; tests/test_engine.py holds
# the two to the same states, bit for bit).  combviz computes every contact itself, yet each
# body carries an empty collision object that PyBullet moves in its broadphase every step:
# the simple broadphase (a list, no tree to re-insert into) and no collision pairs took
# PyBullet's step of the MS9E from 9.4 to 7.5 us of CPU (docs/speed.md).
RESET_FLAGS = pb.RESET_USE_SIMPLE_BROADPHASE
NO_COLLISION_PAIRS = True
ENGINE_PARAMETERS: dict = {}  # extra setPhysicsEngineParameter settings (measurements only)


def _build(design: Design, dt_s: float, c: bullet_client.BulletClient, dfile: str) -> World:
    if RESET_FLAGS:
        c.resetSimulation(flags=RESET_FLAGS)
    c.setGravity(*design.gravity.vector_m_s2)
    c.setPhysicsEngineParameter(fixedTimeStep=dt_s, numSubSteps=0, deterministicOverlappingPairs=1,
                                **ENGINE_PARAMETERS)

    names = list(design.bodies)
    infos: dict[str, BodyInfo] = {}
    for slot, name in enumerate(names, start=1):
        b = design.bodies[name]
        moments, rot = principal_frame(b.inertia_tensor_assembly())
        infos[name] = BodyInfo(name, slot, b.mass_kg, np.array(b.com_m), rot, moments)

    # ---- joint forest: children of each parent
    children: dict[str, list[str]] = {}
    joint_of: dict[str, str] = {}
    for jname, j in design.joints.items():
        children.setdefault(j.parent, []).append(j.child)
        joint_of[j.child] = jname
    roots = [GROUND] if GROUND in children else []
    roots += [n for n in names if n not in joint_of]

    joint_dofs: list[JointDof] = []
    for root in roots:
        kids = children.get(root, [])
        if root != GROUND and not kids:
            info = infos[root]
            info.mb = c.createMultiBody(
                baseMass=info.mass_kg, baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
                basePosition=info.com_m.tolist(), baseOrientation=matrix_to_quat(info.rot0),
            )
            c.changeDynamics(info.mb, -1, localInertiaDiagonal=info.moments.tolist())
            continue
        if root == GROUND and not kids:
            continue
        # a multibody: base = root (ground: fixed, massless), links along the joint tree
        masses, pos, orn, ipos, iorn, parents, types, axes = [], [], [], [], [], [], [], []
        link_of_body: dict[str, int] = {}
        link_origin: dict[int, np.ndarray] = {}  # link frame origin (world-aligned frames)
        pending_dofs = []
        if root == GROUND:
            base_kwargs = dict(baseMass=0, basePosition=[0, 0, 0], baseOrientation=[0, 0, 0, 1])
            base_frame = (np.zeros(3), np.eye(3))
        else:
            info = infos[root]
            base_kwargs = dict(baseMass=info.mass_kg, basePosition=info.com_m.tolist(),
                               baseOrientation=matrix_to_quat(info.rot0))
            base_frame = (info.com_m, info.rot0)
        order = []
        stack = [(root, k) for k in children.get(root, [])]
        while stack:
            par, kid = stack.pop(0)
            order.append((par, kid))
            stack += [(kid, k) for k in children.get(kid, [])]
        for par, kid in order:
            jname = joint_of[kid]
            j = design.joints[jname]
            origin = np.array(j.origin_m)
            if par == root:
                parent_idx = 0
                p_origin, p_rot = base_frame
                rel_pos = p_rot.T @ (origin - p_origin)
                rel_orn = matrix_to_quat(p_rot.T)
            else:
                parent_idx = link_of_body[par] + 1
                rel_pos = origin - link_origin[link_of_body[par]]
                rel_orn = (0.0, 0.0, 0.0, 1.0)
            if j.type == "chain":
                chain = [pb.JOINT_PRISMATIC if d.type == "slider" else pb.JOINT_REVOLUTE for d in j.chain]
            else:
                chain = _JOINT_CHAINS[j.type]
            dof_axes = j.dof_axes() if j.type != "fixed" else [np.array([0.0, 0.0, 1.0])]
            kinfo = infos[kid]
            for k, jt in enumerate(chain):
                last = k == len(chain) - 1
                idx = len(masses)
                masses.append(kinfo.mass_kg if last else _DUMMY_MASS)
                pos.append(rel_pos.tolist() if k == 0 else [0.0, 0.0, 0.0])
                orn.append(rel_orn if k == 0 else (0.0, 0.0, 0.0, 1.0))
                if last:
                    ipos.append((kinfo.com_m - origin).tolist())
                    iorn.append(matrix_to_quat(kinfo.rot0))
                else:
                    ipos.append([0.0, 0.0, 0.0])
                    iorn.append((0.0, 0.0, 0.0, 1.0))
                parents.append(parent_idx if k == 0 else idx)  # parent index is link+1
                types.append(jt)
                axes.append(dof_axes[k].tolist())
                link_origin[idx] = origin
                if j.type != "fixed":
                    pending_dofs.append((jname, k, idx))
            link_of_body[kid] = len(masses) - 1
        mb = c.createMultiBody(
            baseCollisionShapeIndex=-1, baseVisualShapeIndex=-1,
            linkMasses=masses, linkCollisionShapeIndices=[-1] * len(masses),
            linkVisualShapeIndices=[-1] * len(masses), linkPositions=pos, linkOrientations=orn,
            linkInertialFramePositions=ipos, linkInertialFrameOrientations=iorn,
            linkParentIndices=parents, linkJointTypes=types, linkJointAxis=axes, **base_kwargs,
        )
        if root != GROUND:
            infos[root].mb = mb
            c.changeDynamics(mb, -1, localInertiaDiagonal=infos[root].moments.tolist())
        for body, li in link_of_body.items():
            infos[body].mb, infos[body].link = mb, li
            c.changeDynamics(mb, li, localInertiaDiagonal=infos[body].moments.tolist())
        for li in range(len(masses)):
            if li not in link_of_body.values():
                c.changeDynamics(mb, li, localInertiaDiagonal=[_DUMMY_INERTIA] * 3)
        for jname, k, li in pending_dofs:
            j = design.joints[jname]
            jd = JointDof(jname, k, mb, li, j.dof_values("stiffness")[k], j.dof_values("damping")[k],
                          j.dof_values("breakaway")[k], j.dof_values("rest_position")[k])
            joint_dofs.append(jd)
            # PyBullet's default motor off: break-away friction is combviz's (engine.kernel
            # friction_solve, a stick solve with a position anchor), applied as a joint torque
            c.setJointMotorControl2(mb, li, pb.VELOCITY_CONTROL, targetVelocity=0, force=0.0)
    # the bodies' empty collision objects (no shape was given) pair with nothing
    if NO_COLLISION_PAIRS:
        for mb in dict.fromkeys(i.mb for i in infos.values()):
            for li in range(-1, c.getNumJoints(mb)):
                c.setCollisionFilterGroupMask(mb, li, 0, 0)
    # switch off PyBullet's own damping and limits on everything that moves
    for info in infos.values():
        c.changeDynamics(info.mb, info.link, linearDamping=0.0, angularDamping=0.0,
                         jointDamping=0.0, maxJointVelocity=1e4)
    # initial velocities
    for name, info in infos.items():
        b = design.bodies[name]
        if any(b.velocity_m_s) or any(b.angular_velocity_rad_s):
            if info.link >= 0 or any(j.parent == name for j in design.joints.values()):
                raise InputError(
                    "initial velocity is only supported for free bodies (no joints)",
                    file=dfile, key=f"bodies.{name}.velocity_m_s",
                )
            c.resetBaseVelocity(info.mb, list(b.velocity_m_s), list(b.angular_velocity_rad_s))

    # slots in reading order: free bodies, then each multibody's base and links (ascending)
    has_links = {i.mb for i in infos.values() if i.link >= 0}
    ordered = [i for i in infos.values() if i.mb not in has_links]
    for mb in dict.fromkeys(i.mb for i in infos.values() if i.mb in has_links):
        ordered += sorted((i for i in infos.values() if i.mb == mb), key=lambda i: i.link)
    for slot, info in enumerate(ordered, start=1):
        info.slot = slot
    names = [i.name for i in ordered]

    arrays, custom, custom_params, stability = _pack(design, infos, dt_s, dfile)
    world = World(
        design=design, dt_s=dt_s, client=c, bodies=[infos[n] for n in names],
        contact_names=list(design.contacts), spring_names=list(design.springs),
        load_names=list(design.loads), accel_names=list(design.accelerometers),
        joint_dofs=joint_dofs, arrays=arrays, custom_contacts=custom,
        custom_params=custom_params, stability=stability,
    )
    return world


# contact types whose two surfaces have the radii laws.normal's Hertz solutions need
_RADII = ("sphere_sphere", "sphere_plane", "sphere_in_bore", "sphere_cylinder")


def _slot(infos, name):
    return 0 if name == GROUND else infos[name].slot


def _info(infos, name):
    return None if name == GROUND else infos[name]


def _pack(design: Design, infos: dict[str, BodyInfo], dt_s: float, dfile: str):
    nb = len(infos) + 1
    b0 = np.zeros((nb, 12))
    b0[0, 3:] = np.eye(3).ravel()
    for info in infos.values():
        b0[info.slot, :3] = info.com_m
        b0[info.slot, 3:] = info.rot0.ravel()
    masses = {n: i.mass_kg for n, i in infos.items()}

    nc = len(design.contacts)
    cp = np.zeros((nc, K.NCP))
    ci = np.zeros((nc, K.NCI), dtype=np.int64)
    custom = []
    custom_params: dict[str, dict] = {}
    stability: list[tuple[str, float]] = []
    types = {"sphere_sphere": K.SPHERE_SPHERE, "sphere_plane": K.SPHERE_PLANE,
             "sphere_in_bore": K.SPHERE_IN_BORE, "sphere_cylinder": K.SPHERE_CYLINDER}
    for i, (name, ct) in enumerate(design.contacts.items()):
        key = f"contacts.{name}"
        ia, ib = _info(infos, ct.body_a), _info(infos, ct.body_b)
        ci[i, K.CI_TYPE] = types[ct.type]
        ci[i, K.CI_A] = _slot(infos, ct.body_a)
        ci[i, K.CI_B] = _slot(infos, ct.body_b)
        cp[i, K.CP_CA:K.CP_CA + 3] = _local_point(ia, ct.a.center_m)
        cp[i, K.CP_RA] = ct.a.radius_m
        bpt = ct.b.center_m if ct.type == "sphere_sphere" else ct.b.point_m
        cp[i, K.CP_B1:K.CP_B1 + 3] = _local_point(ib, bpt)
        bdir = ct.b.normal if ct.type == "sphere_plane" else ct.b.axis
        if bdir is not None:
            cp[i, K.CP_B2:K.CP_B2 + 3] = _local_dir(ib, bdir)
        cp[i, K.CP_RB] = ct.b.radius_m or 0.0
        cp[i, K.CP_HALF] = ct.b.half_length_m or 0.0
        nlaw = ct.normal.law
        if nlaw not in registry.NORMAL_LAWS:
            raise InputError("unknown normal law", file=dfile, key=f"{key}.normal.law", value=nlaw,
                             expected=f"one of {sorted(registry.NORMAL_LAWS)} or a registered law")
        flaw = ct.friction.law
        if flaw not in registry.FRICTION_LAWS:
            raise InputError("unknown friction law", file=dfile, key=f"{key}.friction.law",
                             value=flaw,
                             expected=f"one of {sorted(registry.FRICTION_LAWS)} or a registered law")
        # normal stiffness
        if nlaw == "hertz" or (ct.normal.hertz_n_per_m1_5 and nlaw not in ("linear",)):
            kh = ct.normal.hertz_n_per_m1_5
            if kh is None:
                ma, mb_ = (design.materials[m] for m in ct.materials)
                e_star = effective_modulus(ma.youngs_modulus_pa, ma.poisson_ratio,
                                           mb_.youngs_modulus_pa, mb_.poisson_ratio)
                kh = hertz_coefficient(ct.type, ct.a.radius_m, ct.b.radius_m, e_star,
                                       geometry=ct.normal.hertz_geometry)
            kn = kh
        else:
            kn = ct.normal.stiffness_n_per_m or 0.0
        cp[i, K.CP_KN] = kn
        cp[i, K.CP_CN] = ct.normal.damping_n_s_per_m
        if ct.normal.series_stiffness_n_per_m:
            if nlaw != "hertz":
                raise InputError("a series stiffness needs the hertz normal law", file=dfile,
                                 key=f"{key}.normal.series_stiffness_n_per_m",
                                 expected="normal.law = 'hertz' (a linear law's stiffness is already the series value)")
            cp[i, K.CP_KNS] = ct.normal.series_stiffness_n_per_m
            cp[i, K.CP_K23] = kn ** (-2.0 / 3.0) if kn > 0 else float("inf")  # as kh ** (-2/3)
        offset = 0.0
        if ct.preload_n:
            law_kind = "hertz" if nlaw == "hertz" else "linear"
            if kn <= 0:
                raise InputError("a preload needs a stiffness", file=dfile, key=f"{key}.preload_n")
            offset = preload_interference(law_kind, ct.preload_n, kn)
            if law_kind == "hertz" and ct.normal.series_stiffness_n_per_m:
                offset += ct.preload_n / ct.normal.series_stiffness_n_per_m
        if ct.clearance_m:
            offset -= ct.clearance_m
        cp[i, K.CP_OFFSET] = offset
        fr = ct.friction
        cp[i, K.CP_MUS] = fr.mu_static
        cp[i, K.CP_MUK] = fr.mu_k
        cp[i, K.CP_KT] = fr.stiffness_n_per_m
        if fr.tangential_stiffness == "mindlin":
            if (flaw not in ("bristle", "bristle_explicit") or not ct.materials
                    or ct.type not in _RADII
                    or registry.NORMAL_LAWS[nlaw].code < 0):
                raise InputError("Mindlin tangential stiffness needs a built-in bristle law, a "
                                 "built-in normal law, materials and a contact with radii",
                                 file=dfile,
                                 key=f"{key}.friction.tangential_stiffness", value="mindlin",
                                 expected="'fixed' for this contact")
            ma, mb_ = (design.materials[m] for m in ct.materials)
            cp[i, K.CP_KTM] = contact_mindlin_coefficient(
                ct.type, ct.a.radius_m, getattr(ct.b, "radius_m", None), ma.youngs_modulus_pa,
                ma.poisson_ratio, mb_.youngs_modulus_pa, mb_.poisson_ratio,
                geometry=ct.normal.hertz_geometry)
            if not isinstance(fr.series_stiffness_n_per_m, tuple):
                cp[i, K.CP_KTS] = fr.series_stiffness_n_per_m or 0.0
        if isinstance(fr.series_stiffness_n_per_m, tuple):
            # anisotropic: the stick spring (Mindlin, or the fixed stiffness_n_per_m) in series
            # with k_axis along series_axis (carried with body a) and k_perp across it
            if flaw not in ("bristle", "bristle_explicit"):
                raise InputError("an anisotropic series stiffness needs a built-in bristle law",
                                 file=dfile, key=f"{key}.friction.series_stiffness_n_per_m",
                                 value=list(fr.series_stiffness_n_per_m),
                                 expected="friction.law = 'bristle' or 'bristle_explicit'")
            ax = np.asarray(fr.series_axis, float)
            cp[i, K.CP_KTS], cp[i, K.CP_KTP] = fr.series_stiffness_n_per_m
            cp[i, K.CP_TAX:K.CP_TAX + 3] = _local_dir(ia, ax / np.linalg.norm(ax))
        cp[i, K.CP_CT] = fr.damping_n_s_per_m
        cp[i, K.CP_VEPS] = fr.v_eps_m_s
        ci[i, K.CI_NLAW] = registry.NORMAL_LAWS[nlaw].code
        ci[i, K.CI_FLAW] = registry.FRICTION_LAWS[flaw].code
        if ci[i, K.CI_NLAW] < 0 or ci[i, K.CI_FLAW] < 0:
            custom.append(i)
            custom_params[name] = {
                "normal": {"stiffness_n_per_m": ct.normal.stiffness_n_per_m or 0.0,
                           "hertz_n_per_m1_5": ct.normal.hertz_n_per_m1_5 or kn,
                           "damping_n_s_per_m": ct.normal.damping_n_s_per_m, **ct.normal.params},
                "friction": {"mu_static": fr.mu_static, "mu_kinetic": fr.mu_k,
                             "stiffness_n_per_m": fr.stiffness_n_per_m,
                             "damping_n_s_per_m": fr.damping_n_s_per_m,
                             "v_eps_m_s": fr.v_eps_m_s, **fr.params},
            }
        # explicit stability of the stiffest springs of this contact: dt * omega
        m = min(masses.get(ct.body_a, math.inf), masses.get(ct.body_b, math.inf))
        k_lin = kn if nlaw == "linear" else (1.5 * kn * math.sqrt(max(offset, 1e-6)) if nlaw == "hertz" else 0.0)
        # the stick spring limits the step only when explicit (the implicit solve has no limit)
        k_t = fr.stiffness_n_per_m if flaw == "bristle_explicit" else 0.0
        if cp[i, K.CP_KTP] > 0 and flaw == "bristle_explicit" and cp[i, K.CP_KTM] == 0:
            k_t = 1.0 / (1.0 / k_t + 1.0 / max(cp[i, K.CP_KTS], cp[i, K.CP_KTP]))
        if cp[i, K.CP_KTM] > 0 and flaw == "bristle_explicit":
            # Mindlin: at the preload, or at 1 kN for a contact without one
            k_t = cp[i, K.CP_KTM] * (ct.preload_n or 1000.0) ** (1.0 / 3.0)
            ks = max(cp[i, K.CP_KTS], cp[i, K.CP_KTP])  # the stiffer direction
            if ks > 0:
                k_t = k_t * ks / (k_t + ks)
        for label, k in ((f"{key} normal", k_lin), (f"{key} friction", k_t)):
            if k > 0 and math.isfinite(m):
                stability.append((label, dt_s * math.sqrt(k / m)))
                # a preloaded contact is always engaged: its mode is at least sqrt(k/m)
                if offset > 0:
                    _check_stable(label, k, m, dt_s, dfile)

    ns = len(design.springs)
    sp = np.zeros((ns, K.NSP))
    si = np.zeros((ns, 3), dtype=np.int64)
    for i, (name, s) in enumerate(design.springs.items()):
        ia, ib = _info(infos, s.body_a), _info(infos, s.body_b)
        si[i] = (0 if s.kind == "axial" else 1, _slot(infos, s.body_a), _slot(infos, s.body_b))
        sp[i, K.SP_PB:K.SP_PB + 3] = _local_point(ib, s.point_b_m)
        if s.kind == "axial":
            sp[i, K.SP_PA:K.SP_PA + 3] = _local_point(ia, s.point_a_m)
            sp[i, K.SP_K] = s.stiffness_n_per_m
            sp[i, K.SP_C] = s.damping_n_s_per_m
            length0 = float(np.linalg.norm(np.subtract(s.point_b_m, s.point_a_m)))
            sp[i, K.SP_L0] = length0 if s.free_length_m is None else s.free_length_m
            sp[i, K.SP_PRE] = s.preload_n
            kmax = s.stiffness_n_per_m
        else:
            # rest position of point b, fixed to body a
            sp[i, K.SP_PA:K.SP_PA + 3] = _local_point(ia, s.point_b_m)
            sp[i, K.SP_K:K.SP_K + 3] = s.vec("stiffness_n_per_m")
            sp[i, K.SP_C:K.SP_C + 3] = s.vec("damping_n_s_per_m")
            rot = np.eye(3) if ia is None else ia.rot0
            rot_b = np.eye(3) if ib is None else ib.rot0
            axes = np.eye(3) if s.axes is None else np.asarray(s.axes, float)
            # row k: bushing axis k expressed in body a's local (COM-principal) frame
            sp[i, K.SP_AX:K.SP_AX + 9] = np.array([rot.T @ e for e in axes]).ravel()
            sp[i, K.SP_KR:K.SP_KR + 3] = s.rotational_stiffness_n_m_per_rad
            sp[i, K.SP_CR:K.SP_CR + 3] = s.rotational_damping_n_m_s_per_rad
            sp[i, K.SP_C0:K.SP_C0 + 9] = (rot.T @ rot_b).ravel()
            kmax = max(s.vec("stiffness_n_per_m"))
            krmax = max(s.rotational_stiffness_n_m_per_rad)
            if krmax > 0:
                # the rotational mode on the lighter body's smallest principal moment
                i_min = min(min(x.moments) if x is not None else math.inf for x in (ia, ib))
                if math.isfinite(i_min):
                    stability.append((f"springs.{name}.rotational", dt_s * math.sqrt(krmax / i_min)))
                    _check_stable(f"springs.{name}.rotational", krmax, i_min, dt_s, dfile)
        m = min(masses.get(s.body_a, math.inf), masses.get(s.body_b, math.inf))
        if kmax > 0 and math.isfinite(m):
            stability.append((f"springs.{name}", dt_s * math.sqrt(kmax / m)))
            _check_stable(f"springs.{name}", kmax, m, dt_s, dfile)

    nl = len(design.loads)
    lp = np.zeros((nl, K.NLP))
    li = np.zeros((nl, K.NLI), dtype=np.int64)
    csv_t: list[np.ndarray] = []
    csv_v: list[np.ndarray] = []
    csv_off = []
    start = 0
    for i, (name, ld) in enumerate(design.loads.items()):
        key = f"loads.{name}"
        info = infos[ld.body]
        li[i, K.LI_BODY] = info.slot
        li[i, K.LI_KIND] = 1 if ld.kind == "torque" else 0
        li[i, K.LI_FRAME] = 0 if ld.frame == "body" else 1
        li[i, K.LI_RAMP] = 1 if ld.ramp else 0
        pt = ld.point_m if ld.point_m is not None else info.com_m
        lp[i, K.LP_PT:K.LP_PT + 3] = _local_point(info, pt)
        lp[i, K.LP_DIR:K.LP_DIR + 3] = _local_dir(info, ld.direction) if ld.frame == "body" else ld.direction
        lp[i, K.LP_STATIC] = ld.static_si()
        lp[i, K.LP_SCALE] = ld.area_m2 if ld.kind == "pressure" else 1.0
        harm = ld.harmonics_si()
        if len(harm) > K.MAXH:
            raise InputError(f"too many harmonics ({len(harm)})", file=dfile, key=f"{key}.harmonics",
                             expected=f"at most {K.MAXH}")
        li[i, K.LI_NH] = len(harm)
        for h, (amp, f, ph) in enumerate(harm):
            lp[i, K.LP_H + 3 * h: K.LP_H + 3 * h + 3] = (amp, 2 * math.pi * f, ph)
        li[i, K.LI_CSV] = -1
        if ld.csv is not None:
            t, v = _read_csv(ld.csv, key, LOAD_UNITS[ld.kind])
            li[i, K.LI_CSV] = len(csv_off)
            csv_off.append((start, len(t), 1 if ld.csv.periodic else 0))
            csv_t.append(t)
            csv_v.append(v)
            start += len(t)

    na = len(design.accelerometers)
    ap = np.zeros((na, 6))
    ai = np.zeros(na, dtype=np.int64)
    for i, a in enumerate(design.accelerometers.values()):
        info = infos[a.body]
        ai[i] = info.slot
        ap[i, :3] = _local_point(info, a.point_m)
        ap[i, 3:] = _local_dir(info, a.direction)

    arrays = dict(
        b0=b0, cp=cp, ci=ci, sp=sp, si=si, lp=lp, li=li,
        csv_t=np.concatenate(csv_t) if csv_t else np.zeros(1),
        csv_v=np.concatenate(csv_v) if csv_v else np.zeros(1),
        csv_off=np.array(csv_off, dtype=np.int64).reshape(-1, 3),
        ap=ap, ai=ai, g=np.array(design.gravity.vector_m_s2, float),
    )
    return arrays, np.array(custom, dtype=np.int64), custom_params, stability


def _check_stable(label: str, k: float, m: float, dt_s: float, dfile: str) -> None:
    """Explicit integration of a spring k on a mass <= m is unstable for dt*sqrt(k/m) >= 2
    (the effective mass at a point never exceeds the body mass, so the true mode is faster)."""
    omega = math.sqrt(k / m)
    if dt_s * omega >= 2.0:
        raise InputError(
            f"time step too large for {label}: dt*sqrt(k/m) = {dt_s * omega:.3g} >= 2, the "
            "explicit stability limit", file=dfile, key="run.dt_s", value=dt_s,
            expected=f"dt_s below {2.0 / omega:.3g} s (aim for {0.2 / omega:.3g} s)",
        )


def _read_csv(sig, key: str, unit: str) -> tuple[np.ndarray, np.ndarray]:
    path = Path(sig.file)
    # stat first: a folder, a device (/dev/zero is read forever), a FIFO (its reader blocks)
    # or a file over MAX_CSV_BYTES is refused before it is opened
    problem = input_file_problem(path, max_bytes=MAX_CSV_BYTES)
    if problem is not None:
        raise InputError(problem if problem != "file not found" else "CSV file not found",
                         file=str(path), key=f"{key}.csv.file",
                         expected="a CSV file of time (s) and value columns, of at most "
                                  f"{MAX_CSV_BYTES // 10**6} MB")
    rows = []
    try:
        with path.open(encoding="utf-8") as fh:
            for n, line in enumerate(fh, 1):
                cells = [x.strip() for x in line.replace(";", ",").split(",")]
                if not line.strip() or line.lstrip().startswith("#"):
                    continue
                try:
                    row = (float(cells[sig.time_column]), float(cells[sig.value_column]))
                except (ValueError, IndexError):
                    if rows:
                        raise InputError(
                            f"line {n} is not numeric in columns {sig.time_column}, {sig.value_column}",
                            file=str(path), line=n, key=f"{key}.csv",
                        ) from None
                    continue  # header
                if not (math.isfinite(row[0]) and math.isfinite(row[1])):  # nan, inf, 1e309
                    raise InputError(f"line {n} holds {line.strip()[:40]!r}, not finite numbers",
                                     file=str(path), line=n, key=f"{key}.csv",
                                     expected="finite numbers of time (s) and value")
                rows.append(row)
    except UnicodeDecodeError as exc:
        raise InputError(f"cannot read CSV ({exc})", file=str(path), key=f"{key}.csv.file",
                         expected="a UTF-8 text file") from None
    except OSError as exc:
        raise InputError(f"cannot read CSV ({exc})", file=str(path), key=f"{key}.csv.file") from None
    if len(rows) < 2:
        raise InputError("CSV holds fewer than 2 numeric rows", file=str(path), key=f"{key}.csv")
    arr = np.array(rows)
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise InputError("CSV time column is not strictly increasing", file=str(path), key=f"{key}.csv")
    factor = to_si(f"1 {sig.unit}", unit) if sig.unit else 1.0
    return arr[:, 0].copy(), arr[:, 1] * factor * sig.scale
