"""Linearized modes of an assembly about its static equilibrium (the installed state).

Generalized coordinates q: for every free body and every multibody base, the displacement of
its COM and a small rotation vector (world axes, R = exp([dtheta]x) R0); for every joint DOF its
joint coordinate (PyBullet's).  ``pose(q)`` places the bodies through PyBullet (its own
kinematics for links) and reads back every body slot's COM pose; the Jacobian J_b (6 x n) of a
body's COM velocity and angular velocity (world) is the central difference of the poses.

* Mass matrix M = sum_b J_b^T diag(m_b, I_b,world) J_b: exact for rigid bodies, in the same
  coordinates (checked against PyBullet's calculateMassMatrix for multibodies fixed to the
  ground, whose coordinates are the joint coordinates alone).
* Stiffness matrix K = -dQ/dq by central differences of the generalized forces
  Q(q) = sum_b J_b(q)^T w_b(q) + tau(q), w_b the wrench (force at the COM, torque) that
  combviz's own kernel computes at the pose: contact geometry and normal laws
  (``engine.kernel``), spring elements, static loads, joint springs, and gravity
  (PyBullet's, added here) -- so the geometric stiffness of preloads and of gravity on links is
  in.  Friction: each contact loaded and stuck at the equilibrium is its bristle spring with
  the stick displacement z moving with the contact point (z = z0 + the relative displacement
  of the two bodies' material points at the equilibrium contact point; the kernel's
  ``bristle_scalar`` and ``_stick_stiffness``, so Mindlin k_t(N) is in); a contact that slides
  at the equilibrium (its friction at the kinetic limit, or frictionless) keeps its friction
  force constant: released tangentially; an open contact contributes nothing.
* Perturbation h = 1e-8 m / 1e-8 rad (far below the micron contact scale, above round-off:
  the forces change by k h ~ 1 N against static forces of ~1e3 N known to ~1e-13); checked by
  repeating with 4 h: ``perturbation_check`` is the largest change of K over its largest entry.
* Generalized eigenproblem K phi = omega^2 M phi (scipy.linalg.eigh on K's symmetric part; its
  antisymmetric part, from follower friction and the residual of the equilibrium, is reported).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy.spatial.transform import Rotation

from combviz.errors import InputError
from combviz.laws.friction import aniso_apply

H_M = 1e-8  # stiffness perturbation (m, rad)
H_CHECK = 4.0  # the check repeats with H_CHECK * H_M
H_JAC = 1e-6  # kinematic Jacobian step (poses are linear in it to ~1e-12)
SLIDE_MARGIN = 1e-6
RIGID_HZ = 0.01  # below: a zero-frequency mode (motion nothing holds: released, free)  # |F_t| >= (1 - margin) mu_k N at the equilibrium: sliding (released)
_AXES = "xyz"


@dataclass
class ContactState:
    name: str
    group: str
    state: str  # "stuck", "sliding", "frictionless", "open"
    load_n: float
    friction_n: float
    normal_stiffness_n_per_m: float
    stick_stiffness_n_per_m: float


@dataclass
class ModesResult:
    """What ``compute_modes`` gives.  Modes are sorted by frequency, all of them below max_hz
    (zero-frequency ones: released rigid-body motion; ``unstable`` marks negative stiffness)."""

    design_name: str
    max_hz: float
    frequencies_hz: np.ndarray  # (m,)
    shapes: np.ndarray  # (n, m) generalized, M-normalized
    body_names: list[str]
    body_shapes: np.ndarray  # (m, nb, 6): COM displacement (m) and rotation (rad) per body,
    # scaled so the largest displacement of any body's contact points or COM is 1
    participation: np.ndarray  # (m, nb): modal kinetic-energy share of each body (sums to 1)
    participation_dof: np.ndarray  # (m, nb, 6): share per body translation x,y,z, rotation x,y,z
    dominant: list[str]
    operating_hz: float | None
    dof_labels: list[str]
    unstable: np.ndarray  # (m,) bool: omega^2 < 0 (reported as -|f|)
    contacts: list[ContactState]
    mass_matrix: np.ndarray
    stiffness_matrix: np.ndarray
    perturbation_m: float = H_M
    perturbation_check: float = 0.0
    asymmetry: float = 0.0
    mass_check: float | None = None
    equilibrium_residual_n: float = 0.0
    installed: bool = False
    locked_dofs: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    all_frequencies_hz: np.ndarray | None = None
    equilibrium_bs: np.ndarray | None = None  # (nb + 1, 13) body states at the equilibrium
    contact_points_m: np.ndarray | None = None  # (nc, 3) contact points at the equilibrium
    rigid: np.ndarray | None = None  # (m,) bool: a zero-frequency (released) mode

    def mode_state(self, k: int, amplitude_m: float) -> np.ndarray:
        """Body states (nb + 1, 13) at mode k (0-based) displaced by ``amplitude_m`` (the largest
        displacement of a body point, see ``body_shapes``), velocities zero."""
        from combviz.engine.world import matrix_to_quat, quat_to_matrix

        bs = self.equilibrium_bs.copy()
        bs[:, 7:] = 0.0
        for s in range(1, bs.shape[0]):
            d = amplitude_m * self.body_shapes[k, s - 1]
            bs[s, :3] += d[:3]
            r = Rotation.from_rotvec(d[3:]).as_matrix() @ quat_to_matrix(bs[s, 3:7])
            bs[s, 3:7] = matrix_to_quat(r)
        return bs

    def nearest(self, f_hz: float | None = None) -> list[dict]:
        """The modes nearest below and above f_hz (default the operating frequency):
        [{'mode', 'frequency_hz', 'separation_pct', 'dominant'}] (separation of the mode from
        f_hz, in % of f_hz)."""
        f = self.operating_hz if f_hz is None else f_hz
        if f is None or len(self.frequencies_hz) == 0:
            return []
        fr = self.frequencies_hz
        out = []
        below = [i for i in range(len(fr)) if 0 < fr[i] <= f]
        above = [i for i in range(len(fr)) if fr[i] > f]
        for sel in (below[-1:] if below else []), (above[:1] if above else []):
            for i in sel:
                out.append({"mode": i + 1, "frequency_hz": float(fr[i]),
                            "separation_pct": 100.0 * (fr[i] - f) / f, "dominant": self.dominant[i]})
        return out


class _Model:
    """The settled simulation, its generalized coordinates and the kernel's force at a pose."""

    def __init__(self, sim, *, move_z: bool = True, released: tuple[str, ...] = ()):
        from combviz.engine import kernel as K
        from combviz.engine.world import quat_to_matrix

        self.K = K
        self.sim = sim
        self.move_z = move_z
        w = sim.world
        self.w = w
        self.a = w.arrays
        sim.read_states()
        self.bs0 = sim.bs.copy()
        self.bs0[:, 7:] = 0.0
        self.jq0 = np.array(sim._joint_q(), float)
        self.nb = sim.nb
        self.infos = sorted(w.bodies, key=lambda i: i.slot)
        self.r0 = {i.slot: quat_to_matrix(self.bs0[i.slot, 3:7]) for i in self.infos}
        # coordinates: bases (free bodies, multibody bases) 6 each, then joint DOFs
        self.labels: list[str] = []
        self.base_of: list[tuple[int, int]] = []  # (slot, first coordinate)
        for info in self.infos:
            if info.link == -1:
                self.base_of.append((info.slot, len(self.labels)))
                self.labels += [f"{info.name}.{c}" for c in ("x", "y", "z", "rx", "ry", "rz")]
        self.joint_of: list[tuple[int, int]] = []  # (jd index, coordinate)
        self.locked: list[str] = []
        for k, d in enumerate(w.joint_dofs):
            lab = f"{d.joint}[{d.dof}]"
            if d.breakaway > 0:  # stuck at its anchor at rest: a locked DOF
                self.locked.append(lab)
                continue
            self.joint_of.append((k, len(self.labels)))
            self.labels.append(lab)
        self.n = len(self.labels)
        cp, ci = self.a["cp"], self.a["ci"]
        if np.any(ci[:, K.CI_NLAW] < 0) or np.any(ci[:, K.CI_FLAW] < 0):
            bad = [w.contact_names[i] for i in range(len(ci))
                   if ci[i, K.CI_NLAW] < 0 or ci[i, K.CI_FLAW] < 0]
            raise InputError(f"modes: contact '{bad[0]}' uses a law registered from Python; the "
                             "linearization needs a built-in law", key=f"contacts.{bad[0]}",
                             expected="built-in normal and friction laws")
        self.released_names = set(released)
        self._equilibrium_contacts()

    # ------------------------------------------------------------------ pose
    def pose(self, q: np.ndarray) -> np.ndarray:
        from combviz.engine.world import matrix_to_quat

        bodies = self.bs0.copy()
        for slot, o in self.base_of:
            bodies[slot, :3] = self.bs0[slot, :3] + q[o:o + 3]
            r = Rotation.from_rotvec(q[o + 3:o + 6]).as_matrix() @ self.r0[slot]
            bodies[slot, 3:7] = matrix_to_quat(r)
        jq = self.jq0.copy()
        for k, o in self.joint_of:
            jq[k] = self.jq0[k] + q[o]
        self.sim._set_state(bodies, jq.tolist(), 0.0)
        self.sim.read_states()
        bs = self.sim.bs.copy()
        bs[:, 7:] = 0.0
        return bs

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(nb, 6, n): d(COM position, rotation)/dq of every slot at q (slot 0: zero)."""
        from combviz.engine.world import quat_to_matrix

        jac = np.zeros((self.nb, 6, self.n))
        for j in range(self.n):
            e = np.zeros(self.n)
            e[j] = H_JAC
            bp, bm = self.pose(q + e), self.pose(q - e)
            for s in range(1, self.nb):
                jac[s, :3, j] = (bp[s, :3] - bm[s, :3]) / (2 * H_JAC)
                dr = quat_to_matrix(bp[s, 3:7]) @ quat_to_matrix(bm[s, 3:7]).T
                jac[s, 3:, j] = Rotation.from_matrix(dr).as_rotvec() / (2 * H_JAC)
        return jac

    # ------------------------------------------------------------------ equilibrium contacts
    def _equilibrium_contacts(self) -> None:
        """Each contact's state at the equilibrium from the kernel's own step (forces, stick
        flags), the state put back after."""
        K, sim = self.K, self.sim
        keep = [x.copy() for x in (sim.cs, sim.co, sim.jd, sim.cw, sim.aprev, sim.acc, sim.cyc,
                                   sim.sc, sim.lv, sim.xw)]
        sc7 = sim.sc[7]
        sim.sc[7] = math.inf  # no window sums
        sim.sc[9] = 1.0  # store the outputs
        sim.sc[10] = 0.0  # dynamic loads off: the static equilibrium
        sim.sc[11] = 1.0
        sim._set_state(self.bs0, self.jq0.tolist(), 0.0)
        sim.read_states()
        sim.compute()
        co = sim.co.copy()
        stuck_flag = sim.cs[:, 3].copy()
        (sim.cs[:], sim.co[:], sim.jd[:], sim.cw[:], sim.aprev[:], sim.acc[:], sim.cyc[:],
         sim.sc[:], sim.lv[:], sim.xw[:]) = keep
        sim.sc[7] = sc7
        cp, ci = self.a["cp"], self.a["ci"]
        nc = cp.shape[0]
        self.fn0 = co[:, K.CO_FN].copy()
        self.ft0 = co[:, K.CO_FT:K.CO_FT + 3].copy()
        self.p0 = co[:, K.CO_P:K.CO_P + 3].copy()
        self.state: list[str] = []
        self.z0 = np.zeros((nc, 3))
        self.pl = np.zeros((nc, 2, 3))  # equilibrium contact point in a's and b's local frames
        self.kt0 = np.zeros(nc)
        self.kn0 = np.zeros(nc)
        names = self.w.contact_names
        design = self.w.design
        rot0 = np.zeros((self.nb, 3, 3))
        K.rotations(self.bs0, rot0)
        for i in range(nc):
            fn = self.fn0[i]
            fl = ci[i, K.CI_FLAW]
            mus, muk = cp[i, K.CP_MUS], cp[i, K.CP_MUK]
            ftm = float(np.linalg.norm(self.ft0[i]))
            grp = design.contacts[names[i]].group or ""
            if fn <= 0.0:
                st = "open"
            elif fl in (K.FL_NONE, K.FL_COULOMB, K.FL_COULOMB_EXPLICIT) or mus <= 0.0 or muk <= 0.0:
                st = "frictionless"  # no stick spring (regularized Coulomb: none at rest)
            elif (names[i] in self.released_names or grp in self.released_names
                  or ftm >= (1.0 - SLIDE_MARGIN) * muk * fn or stuck_flag[i] < 0.5):
                st = "sliding"
            elif fl == K.FL_STICTION:
                raise InputError(f"modes: contact '{names[i]}' uses the rigid 'stiction' law, "
                                 "which has no finite stick stiffness to linearize",
                                 key=f"contacts.{names[i]}.friction.law",
                                 expected="a bristle law (its k_t the contact's stick stiffness)")
            else:
                st = "stuck"
            self.state.append(st)
            if fn > 0:
                self.kt0[i] = K._stick_stiffness(cp, i, fn) if st == "stuck" else 0.0
                self.kn0[i] = self._normal_stiffness(i, co)
            if st == "stuck" and cp[i, K.CP_KTP] > 0.0:  # anisotropic: z0 = -K^-1 f0
                ka, kp = K._stick_stiffness2(cp, i, fn)
                ax = K._axis_world(rot0, ci, cp, i)
                e = K.aniso_axes(*ax, *co[i, K.CO_N:K.CO_N + 3])
                self.z0[i] = -np.array(aniso_apply(*e, 1.0 / ka, 1.0 / kp, *self.ft0[i]))
            elif st == "stuck":
                self.z0[i] = -self.ft0[i] / self.kt0[i]
            for side in range(2):
                b = ci[i, K.CI_A + side]
                r = self.r0[b] if b > 0 else np.eye(3)
                self.pl[i, side] = r.T @ (self.p0[i] - self.bs0[b, :3])
        self.r0[0] = np.eye(3)

    def _normal_stiffness(self, i: int, co: np.ndarray) -> float:
        K = self.K
        cp, ci = self.a["cp"], self.a["ci"]
        h = 1e-9
        out = []
        for d in (co[i, K.CO_DELTA] + h, co[i, K.CO_DELTA] - h):
            c = co[i:i + 1].copy()
            c[0, K.CO_DELTA] = d
            c[0, K.CO_DRATE] = 0.0
            c[0, K.CO_V:K.CO_V + 3] = 0.0
            ci1 = ci[i:i + 1].copy()
            ci1[0, K.CI_FLAW] = K.FL_NONE
            K.contact_forces(cp[i:i + 1], ci1, np.zeros((1, 4)), c, 1.0)
            out.append(c[0, K.CO_FN])
        return (out[0] - out[1]) / (2 * h)

    # ------------------------------------------------------------------ forces
    def wrench(self, bs: np.ndarray, jq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(wrench per slot (nb, 6), joint torque per jd row) of everything at the pose, at rest,
        static loads only."""
        K, a = self.K, self.a
        cp, ci = a["cp"], a["ci"]
        rot = np.zeros((self.nb, 3, 3))
        K.rotations(bs, rot)
        nc = cp.shape[0]
        co = np.zeros((nc, K.NCO))
        K.contact_geometry(bs, rot, cp, ci, co)
        ci_n = ci.copy()
        ci_n[:, K.CI_FLAW] = K.FL_NONE  # normal laws only: friction below
        K.contact_forces(cp, ci_n, np.zeros((nc, 4)), co, 1.0)
        for i in range(nc):
            st = self.state[i]
            fn = co[i, K.CO_FN]
            f = np.zeros(3)
            if st == "stuck" and fn > 0:
                n = co[i, K.CO_N:K.CO_N + 3]
                ia, ib = ci[i, K.CI_A], ci[i, K.CI_B]
                if self.move_z:  # the bristle deflects with the contact: z = z0 + du
                    xa = bs[ia, :3] + rot[ia] @ self.pl[i, 0]
                    xb = bs[ib, :3] + rot[ib] @ self.pl[i, 1]
                    du = xa - xb
                    du = du - (du @ n) * n  # tangential, as the kernel's rubbing velocity
                else:
                    du = np.zeros(3)
                if cp[i, K.CP_KTP] > 0.0:
                    ka, kp = K._stick_stiffness2(cp, i, fn)
                    out = K.bristle_aniso_scalar(*self.z0[i], 1.0, *du, *n, fn, cp[i, K.CP_MUS],
                                                 cp[i, K.CP_MUK], ka, kp,
                                                 *K._axis_world(rot, ci, cp, i), 0.0, 1.0)
                else:
                    kt = K._stick_stiffness(cp, i, fn)
                    out = K.bristle_scalar(*self.z0[i], 1.0, *du, *n, fn, cp[i, K.CP_MUS],
                                           cp[i, K.CP_MUK], kt, 0.0, 1.0)
                f = np.array(out[0:3])
            elif st == "sliding" and fn > 0:
                f = self.ft0[i]  # released: the kinetic friction force, held
            co[i, K.CO_FT:K.CO_FT + 3] = f
            if fn <= 0:
                co[i, K.CO_FN] = 0.0
        w = np.zeros((self.nb, 6))
        K.assemble_contacts(bs, ci, co, w)
        K.spring_forces(bs, rot, a["sp"], a["si"], w)
        lv = np.zeros(a["lp"].shape[0])
        K.load_forces(bs, rot, 0.0, 0.0, 0.0, True, a["lp"], a["li"], a["csv_t"], a["csv_v"],
                      a["csv_off"], lv, w)
        g = a["g"]
        for info in self.infos:
            w[info.slot, :3] += info.mass_kg * g
        jd = self.sim.jd.copy()
        jd[:, K.JD_Q] = jq
        jd[:, K.JD_QD] = 0.0
        K.joint_springs(jd)
        return w, jd[:, K.JD_TAU].copy()

    def gen_force(self, q: np.ndarray) -> np.ndarray:
        bs = self.pose(q)
        jq = self.jq0.copy()
        for k, o in self.joint_of:
            jq[k] += q[o]
        w, tau = self.wrench(bs, jq)
        jac = self.jacobian(q)
        out = np.einsum("sij,si->j", jac, w)
        for k, o in self.joint_of:
            out[o] += tau[k]
        return out

    def stiffness(self, h: float) -> np.ndarray:
        kmat = np.zeros((self.n, self.n))
        q0 = np.zeros(self.n)
        for j in range(self.n):
            e = np.zeros(self.n)
            e[j] = h
            kmat[:, j] = -(self.gen_force(q0 + e) - self.gen_force(q0 - e)) / (2 * h)
        return kmat

    def mass(self, jac: np.ndarray) -> np.ndarray:
        m = np.zeros((self.n, self.n))
        for info in self.infos:
            s = info.slot
            r = self.r0[s]
            mb = np.zeros((6, 6))
            mb[:3, :3] = info.mass_kg * np.eye(3)
            mb[3:, 3:] = r @ np.diag(info.moments) @ r.T
            m += jac[s].T @ mb @ jac[s]
        return m

    def body_mass(self, info) -> np.ndarray:
        r = self.r0[info.slot]
        mb = np.zeros((6, 6))
        mb[:3, :3] = info.mass_kg * np.eye(3)
        mb[3:, 3:] = r @ np.diag(info.moments) @ r.T
        return mb

    def mass_check(self, m: np.ndarray) -> float | None:
        """Largest relative difference from PyBullet's calculateMassMatrix over the multibodies
        fixed to the ground (their coordinates are the joint coordinates alone)."""
        from combviz.engine.world import pb

        sim = self.sim
        worst = None
        bases = {self.infos[s - 1].mb for s, _ in self.base_of}
        for mb in {d.mb for d in self.w.joint_dofs}:
            if mb in bases:
                continue
            rows = [(k, o) for k, o in self.joint_of if self.w.joint_dofs[k].mb == mb]
            if len(rows) != len([d for d in self.w.joint_dofs if d.mb == mb]):
                continue  # a locked DOF in it
            nj = pb.getNumJoints(mb, physicsClientId=sim._cid)
            qall = [pb.getJointState(mb, j, physicsClientId=sim._cid)[0] for j in range(nj)
                    if pb.getJointInfo(mb, j, physicsClientId=sim._cid)[2] != pb.JOINT_FIXED]
            mpb = np.array(pb.calculateMassMatrix(mb, qall, physicsClientId=sim._cid))
            idx = [o for _, o in rows]
            mine = m[np.ix_(idx, idx)]
            if mpb.shape != mine.shape:
                continue
            d = float(np.max(np.abs(mpb - mine)) / max(np.max(np.abs(mpb)), 1e-300))
            worst = d if worst is None else max(worst, d)
        return worst


def _dominant(name: str, share_b: float, dof_share: np.ndarray) -> str:
    k = int(np.argmax(dof_share))
    what = f"translation along {_AXES[k]}" if k < 3 else f"rotation about {_AXES[k - 3]}"
    return f"{name} {what}, {100 * share_b:.0f} % {name}"


def body_scale(model: _Model) -> dict[int, float]:
    """A length per body slot for scaling rotations: the largest distance of its contact points
    (or spring/joint points) from its COM, at least 1 cm."""
    K = model.K
    ci = model.a["ci"]
    out = {i.slot: 0.01 for i in model.infos}
    for i in range(ci.shape[0]):
        for side in range(2):
            b = ci[i, K.CI_A + side]
            if b > 0:
                out[b] = max(out[b], float(np.linalg.norm(model.pl[i, side])))
    return out


def compute_modes(design, *, max_hz: float = 500.0, design_file: str = "<design>",
                  sim=None, move_z: bool = True, released: tuple[str, ...] = (),
                  h_m: float = H_M) -> ModesResult:
    """Modes of ``design`` about its static equilibrium: the installed state when the design
    settles (``settle.enabled``; the state ``combviz run`` starts from), else the assembly as
    declared, relaxed by Newton steps on the kernel's generalized forces.  ``released``: contact
    or group names linearized as sliding whatever their equilibrium.  ``move_z=False`` holds the
    bristle state where it was (wrong: misses the stick stiffness; for tests)."""
    from combviz.engine.sim import Simulation, load_frequencies

    if not (max_hz > 0 and math.isfinite(max_hz)):
        raise InputError("--max-hz must be a positive frequency", key="--max-hz", value=max_hz)
    t0 = time.perf_counter()
    own = sim is None
    if own:
        sim = Simulation(design, design_file=design_file)
    try:
        model = _Model(sim, move_z=move_z, released=released)
        installed = sim.installed is not None
        if not installed:
            _relax(model, h_m)
        q0 = np.zeros(model.n)
        jac = model.jacobian(q0)
        mmat = model.mass(jac)
        kmat = model.stiffness(h_m)
        k2 = model.stiffness(H_CHECK * h_m)
        scale = max(float(np.max(np.abs(kmat))), 1e-300)
        check = float(np.max(np.abs(k2 - kmat)) / scale)
        resid = float(np.max(np.abs(model.gen_force(q0)))) if model.n else 0.0
        mcheck = model.mass_check(mmat)
        sym = 0.5 * (kmat + kmat.T)
        asym = float(np.max(np.abs(kmat - kmat.T)) / scale) if model.n else 0.0
        lam, phi = scipy.linalg.eigh(sym, mmat)
        f_all = np.sign(lam) * np.sqrt(np.abs(lam)) / (2 * math.pi)
        keep = np.abs(f_all) < max_hz
        idx = np.where(keep)[0]
        idx = idx[np.argsort(np.abs(f_all[idx]))]
        phi = phi[:, idx]
        f = np.abs(f_all[idx])
        unstable = f_all[idx] < 0
        nb = model.nb - 1
        names = [i.name for i in model.infos]
        part = np.zeros((len(idx), nb))
        pdof = np.zeros((len(idx), nb, 6))
        bshape = np.zeros((len(idx), nb, 6))
        lscale = body_scale(model)
        dominant = []
        for m in range(len(idx)):
            for info in model.infos:
                s = info.slot
                v = jac[s] @ phi[:, m]
                bshape[m, s - 1] = v
                mb = model.body_mass(info)
                pdof[m, s - 1, :3] = info.mass_kg * v[:3] ** 2
                pdof[m, s - 1, 3:] = v[3:] * (mb[3:, 3:] @ v[3:])
            tot = pdof[m].sum()
            pdof[m] /= tot if tot > 0 else 1.0
            part[m] = pdof[m].sum(axis=1)
            amp = max(float(np.linalg.norm(bshape[m, s - 1, :3]) + lscale[s] *
                            np.linalg.norm(bshape[m, s - 1, 3:])) for s in range(1, nb + 1))
            bshape[m] /= amp if amp > 0 else 1.0
            b = int(np.argmax(part[m]))
            lab = _dominant(names[b], part[m, b], pdof[m, b])
            dominant.append(("zero-frequency (released) " + lab) if f[m] < RIGID_HZ else lab)
        model.pose(np.zeros(model.n))  # the simulation back at the equilibrium, at rest
        freqs = load_frequencies(design)
        op = min(freqs) if freqs else None
        cnames = model.w.contact_names
        contacts = [ContactState(cnames[i], design.contacts[cnames[i]].group or "", model.state[i],
                                 float(max(model.fn0[i], 0.0)), float(np.linalg.norm(model.ft0[i])),
                                 float(model.kn0[i]), float(model.kt0[i]))
                    for i in range(len(cnames))]
        return ModesResult(
            design_name=design.name or "<design>", max_hz=max_hz, frequencies_hz=f, shapes=phi,
            body_names=names, body_shapes=bshape, participation=part, participation_dof=pdof,
            dominant=dominant, operating_hz=op, dof_labels=model.labels, unstable=unstable,
            contacts=contacts, mass_matrix=mmat, stiffness_matrix=kmat, perturbation_m=h_m,
            perturbation_check=check, asymmetry=asym, mass_check=mcheck,
            equilibrium_residual_n=resid, installed=installed, locked_dofs=model.locked,
            wall_s=time.perf_counter() - t0, all_frequencies_hz=np.abs(f_all),
            equilibrium_bs=model.bs0.copy(), contact_points_m=model.p0.copy(),
            rigid=f < RIGID_HZ)
    finally:
        if own:
            sim.close()


def _relax(model: _Model, h: float, iters: int = 20) -> None:
    """Newton steps to the static equilibrium from the declared assembly (a design without
    settling): q += pinv(K) Q, the poses moved there; contact states re-read."""
    for _ in range(iters):
        q0 = np.zeros(model.n)
        qf = model.gen_force(q0)
        if np.max(np.abs(qf), initial=0.0) < 1e-9:
            break
        kmat = model.stiffness(h)
        dq = np.linalg.lstsq(0.5 * (kmat + kmat.T), qf, rcond=1e-10)[0]
        bs = model.pose(dq)
        jq = model.jq0.copy()
        for k, o in model.joint_of:
            jq[k] += dq[o]
        model.bs0 = bs
        model.jq0 = jq
        from combviz.engine.world import quat_to_matrix

        model.r0 = {i.slot: quat_to_matrix(bs[i.slot, 3:7]) for i in model.infos}
        model._equilibrium_contacts()
        if np.max(np.abs(dq), initial=0.0) < 1e-12:
            break
    model.pose(np.zeros(model.n))
