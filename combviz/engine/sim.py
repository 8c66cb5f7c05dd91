"""Time stepping: read body states from PyBullet, run the kernel, apply one force and one
torque per body, step.  Collects sampled time series and steady-window averages."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from combviz.engine import capi
from combviz.engine import kernel as K
from combviz.engine.steady import group_block_change, steady_check
from combviz.engine.world import (World, build_world, matrix_to_quat, pb, quat_to_matrix,
                                  signals_end_at_once)
from combviz.errors import InputError, SimulationError
from combviz.laws import registry
from combviz.design.model import Design, Run

_gbpo = pb.getBasePositionAndOrientation
_gbv = pb.getBaseVelocity
_gls = pb.getLinkStates
_aef = pb.applyExternalForce
_aet = pb.applyExternalTorque
_gjs = pb.getJointStates
_rjs = pb.resetJointState
_rbpo = pb.resetBasePositionAndOrientation
_rbv = pb.resetBaseVelocity
_sjmca = pb.setJointMotorControlArray
_step = pb.stepSimulation
_sjmc = pb.setJointMotorControlArray
_WF = pb.WORLD_FRAME
_TORQUE = pb.TORQUE_CONTROL

# the implicit friction solve (engine.kernel.friction_solve): at most this many projected
# Gauss-Seidel sweeps per step, fewer once no friction force changes by more than FRICTION_TOL of
# its limit mu N in a sweep (warm-started from the last step's forces)
# the longest a compiled call of the run loop lasts (seconds, about): a signal's Python
# handler runs only between two calls, so a large design's 1 % of a run (minutes) is cut into
# calls of this length; the steps are the same, only where the loop returns to Python moves
SEGMENT_S = 0.5
FRICTION_SWEEPS = 12
FRICTION_TOL = 1e-5


# The largest dt*omega of the stiffest explicit element at which a run's group figures are
# converged in the time step: measured on the MS9E and MS9E-U (tests/test_regime.py), halving
# dt moves the groups' mean load and L*V by at most 0.65 % (MS9E) and 3.4 % (MS9E-U's stuck
# liner stops) at dt*omega = 0.235 (dt 5e-5 s), but by 6.6-11 % at 0.47 (dt 1e-4 s) and 14-23 %
# at 0.94 (dt 2e-4 s), which still runs and reports itself steady.  Above this a run warns.
ACCURATE_DT_OMEGA = 0.35


def time_step_note(worst: tuple[str, float] | None) -> tuple[bool, str]:
    """(accurate, note) for the stiffest element ``(label, dt*omega)`` of a run's world."""
    if worst is None:
        return True, "no explicit springs or contacts limit the time step"
    label, w = worst
    if not w < 2.0:  # past the explicit stability limit (or not a number): never "stable"
        return False, (f"time step unstable: the stiffest element {label} has dt*omega = "
                       f"{w:.3g}, at or above 2, the explicit stability limit: reduce run.dt_s "
                       "below 2/omega (aim for 0.2/omega)")
    if w <= ACCURATE_DT_OMEGA:
        return True, (f"stiffest element {label}: dt*omega = {w:.3g} (stable below 2; at most "
                      f"{ACCURATE_DT_OMEGA:g} keeps the group figures converged in the step)")
    return False, (f"time step too coarse for accuracy: the stiffest element {label} has "
                   f"dt*omega = {w:.3g}, above {ACCURATE_DT_OMEGA:g}. It is stable (below 2), but "
                   "on the MS9E halving dt_s moved the group figures by 6.6-11 % at 0.47 and "
                   "14-23 % at 0.94: halve run.dt_s and compare before trusting the figures")

@dataclass
class Results:
    """What a run gives.  Sampled series are (ns, ...) at times ``t_s``; window means are over
    the steady-state window [window_start_s, t_end_s]."""

    design: Design
    run: Run
    dt_s: float
    body_names: list[str]
    contact_names: list[str]
    contact_groups: list[str]
    load_names: list[str]
    accel_names: list[str]
    t_s: np.ndarray
    bodies: np.ndarray  # (ns, nb, 13): COM pos, quat xyzw, vel, angvel (world)
    contacts: np.ndarray  # (ns, nc, NCO) kernel contact outputs
    accel_m_s2: np.ndarray  # (ns, na)
    loads: np.ndarray  # (ns, nl) load values (N, N*m)
    acc: np.ndarray  # (nc, NAC) window sums
    cycles: np.ndarray  # (ncyc, nc, NAC) per-cycle sums, columns as acc (AC_*)
    window_start_s: float
    t_end_s: float
    cycle_s: float
    steps: int
    wall_s: float
    interrupted: bool = False
    stability: list[tuple[str, float]] = field(default_factory=list)
    stop: dict | None = None  # a run that stopped when steady: when, the block changes
    # (nc, NCP) the kernel's contact parameters (K.CP_*: Mindlin coefficient, mu_s, ...)
    contact_params: np.ndarray | None = None

    # ----------------------------------------------------------------- contact views
    def _col(self, col: int, width: int = 1) -> np.ndarray:
        return self.contacts[:, :, col] if width == 1 else self.contacts[:, :, col:col + width]

    @property
    def load_n(self) -> np.ndarray:
        return self._col(K.CO_FN)

    @property
    def indentation_m(self) -> np.ndarray:
        return self._col(K.CO_DELTA)

    @property
    def rubbing_velocity_m_s(self) -> np.ndarray:
        return self._col(K.CO_V, 3)

    @property
    def slip_velocity_m_s(self) -> np.ndarray:
        return self._col(K.CO_S, 3)

    @property
    def rubbing_speed_m_s(self) -> np.ndarray:
        return np.linalg.norm(self.rubbing_velocity_m_s, axis=2)

    @property
    def slip_speed_m_s(self) -> np.ndarray:
        return np.linalg.norm(self.slip_velocity_m_s, axis=2)

    @property
    def friction_force_n(self) -> np.ndarray:
        return self._col(K.CO_FT, 3)

    @property
    def friction_power_w(self) -> np.ndarray:
        return self._col(K.CO_POW)

    @property
    def point_world_m(self) -> np.ndarray:
        return self._col(K.CO_P, 3)

    @property
    def point_in_a_m(self) -> np.ndarray:
        return self._col(K.CO_PA, 3)

    @property
    def point_in_b_m(self) -> np.ndarray:
        return self._col(K.CO_PB, 3)

    def slot(self, name: str) -> int:
        """Index of a body (or "ground", slot 0) in ``bodies``."""
        return 0 if name == "ground" else self.body_names.index(name) + 1

    def body(self, name: str) -> np.ndarray:
        return self.bodies[:, self.slot(name)]

    def contact_index(self, name: str) -> int:
        return self.contact_names.index(name)

    def window_mask(self) -> np.ndarray:
        return self.t_s >= self.window_start_s

    # ----------------------------------------------------------------- averages
    def means(self) -> dict[str, np.ndarray]:
        """Time averages over the steady window (every step, not only samples), per contact."""
        a = self.acc
        n = np.maximum(a[:, K.AC_N], 1.0)
        return {
            "mean_load_n": a[:, K.AC_FN] / n,
            "mean_rubbing_velocity_m_s": a[:, K.AC_V] / n,
            "mean_slip_velocity_m_s": a[:, K.AC_S] / n,
            "mean_lv_w": a[:, K.AC_FNV] / n,
            "mean_ls_w": a[:, K.AC_FNS] / n,
            "mean_friction_power_w": a[:, K.AC_POW] / n,
            "mean_indentation_m": a[:, K.AC_DELTA] / n,
            # share of the window's steps with gross slip under load
            "slip_share": (a[:, K.AC_SLIP] / n if a.shape[1] > K.AC_SLIP
                           else np.full(a.shape[0], np.nan)),
        }

    def steady(self) -> dict:
        """Is the steady window steady?  ``combviz.engine.steady.steady_check`` of this run's
        per-cycle means, at the run's ``steady_tolerance``."""
        return steady_check(self.cycles, self.means(), self.contact_names, self.cycle_s,
                            self.dt_s, self.run.steady_tolerance)


class Simulation:
    """One PyBullet world and the kernel state.  ``step()`` advances by dt."""

    def __init__(self, design: Design, *, dt_s: float | None = None, design_file: str = "<design>"):
        self.design = design
        self.dt_s = float(dt_s if dt_s is not None else design.run.dt_s)
        self.design_file = design_file
        # the build and the first measurement of the mobility (a PyBullet step per velocity
        # row) write nothing: a signal there ends the process at once (signals_end_at_once)
        with signals_end_at_once():
            self._build(design, design_file)
        # the compiled loop over PyBullet's C API (None: the Python path, see capi_reason)
        self.taps: list[tuple[int, Callable[[], None]]] = []  # (stride, fn): recorders
        self._c: tuple | None = None
        self.capi_reason: str | None = None
        self._setup_capi()
        self._warm_up()
        self.installed: dict | None = None
        if design.settle.enabled:
            self.installed = self.settle()
            self.measure_mobility()  # at the installed state the run starts from

    def _build(self, design: Design, design_file: str) -> None:
        self.world: World = build_world(design, dt_s=self.dt_s, design_file=design_file)
        w = self.world
        a = w.arrays
        self.nb = len(w.bodies) + 1
        self.bs = np.zeros((self.nb, 13))
        self.bs[0, 6] = 1.0
        self.rot = np.zeros((self.nb, 3, 3))
        nc = a["cp"].shape[0]
        self.cs = np.zeros((nc, 4))
        self.cs[:, 3] = 1.0  # start stuck
        self.co = np.zeros((nc, K.NCO))
        self.lv = np.zeros(a["lp"].shape[0])
        na = a["ap"].shape[0]
        self.aprev = np.zeros((na, 3))
        self.aout = np.zeros(na)
        self.status = np.zeros(2, dtype=np.int64)
        self.wrench = np.zeros((self.nb, 6))
        self.acc = np.zeros((nc, K.NAC))
        self.cyc = np.zeros((1, nc, K.NAC))
        self.sc = np.zeros(K.NSC)
        self.sc[K.SC_SWEEPS] = FRICTION_SWEEPS
        self.sc[K.SC_TOL] = FRICTION_TOL
        self.sc[1] = self.dt_s
        self.sc[6] = 1.0
        self.sc[7] = math.inf
        self.sc[8] = 1.0
        self.sc[9] = 1.0  # store the contact outputs (the run loop stores only sample steps)
        self.sc[10] = 1.0  # dynamic loads on (0 while settling to the installed state)
        self.sc[11] = 0.0  # static loads ramp with the dynamic ones (1: already on, installed)
        self.step_index = 0
        self.t = 0.0
        self._settling = False  # True inside settle(): see _diverged
        self.configure(design.run)
        cid = w.cid
        self._cid = cid
        # readers: free bases, then multibodies (base and/or links), in slot order
        self._free: list[int] = []
        self._mb_links: list[tuple[int, bool, list[int]]] = []
        mbs: dict[int, list] = {}
        for info in w.bodies:
            mbs.setdefault(info.mb, []).append(info)
        for mb, infos in mbs.items():
            has_base = any(i.link == -1 for i in infos)
            links = sorted(i.link for i in infos if i.link >= 0)
            if has_base and not links:
                self._free.append(mb)
            else:
                self._mb_links.append((mb, has_base, links))
        self._apply = [(i.mb, i.link, i.slot) for i in w.bodies]
        # joint DOFs (jd rows in world.joint_dofs order; one multibody's DOFs are consecutive):
        # read every step, and those with a spring or break-away friction driven by a torque
        nj = len(w.joint_dofs)
        self.jd = np.zeros((nj, K.NJD))
        for k, d in enumerate(w.joint_dofs):
            self.jd[k, [K.JD_K, K.JD_C, K.JD_REST, K.JD_BREAK]] = (d.stiffness, d.damping, d.rest,
                                                                   d.breakaway)
        self._joints: list[tuple[int, list[int], int, int]] = []  # (mb, pb indices, jd lo, hi)
        self._joint_torques: list[tuple[int, list[int], int, int]] = []
        for k, d in enumerate(w.joint_dofs):
            if self._joints and self._joints[-1][0] == d.mb:
                mb, idx, lo, _ = self._joints[-1]
                self._joints[-1] = (mb, idx + [d.pb_index], lo, k + 1)
            else:
                self._joints.append((d.mb, [d.pb_index], k, k + 1))
        for mb, idx, lo, hi in self._joints:
            if np.any(self.jd[lo:hi, [K.JD_K, K.JD_C, K.JD_BREAK]]):
                self._joint_torques.append((mb, idx, lo, hi))
        self._init_mobility()
        self._custom = w.custom_contacts
        self._custom_names = [w.contact_names[i] for i in self._custom]
        self._fused = len(self._custom) == 0
        self._bs_flat = self.bs.reshape(-1)  # a view
        self._bind()
        self.read_states()
        self.jd[:, K.JD_ANCHOR] = self.jd[:, K.JD_Q]
        self.measure_mobility()

    def _setup_capi(self) -> None:
        """Plans for the compiled loop: which body/link fills which slot, where each joint
        DOF's coordinate and speed are and whether it takes a torque; checked against the
        Python reading."""
        if not self._fused:
            self.capi_reason = "a contact uses a law registered from Python"
            return
        fn = capi.functions()
        if fn is None:
            self.capi_reason = capi.unavailable_reason()
            return
        h = capi.client_handle(self._cid)
        if not h:
            self.capi_reason = "no C handle for this PyBullet client"
            return
        capi.batch_forces(h)  # every body's force and torque in one command, where it can
        slot_of = {(mb, link): slot for mb, link, slot in self._apply}
        rows = []
        for mb in self._free:
            rows.append((mb, -1, slot_of[(mb, -1)], 1, 0))
        for mb, has_base, links in self._mb_links:
            first = 1
            if has_base:
                rows.append((mb, -1, slot_of[(mb, -1)], 1, 1))
                first = 0
            for li in links:
                rows.append((mb, li, slot_of[(mb, li)], first, 1))
                first = 0
        rplan = np.array(rows, dtype=np.int64).reshape(-1, 5)
        aplan = np.array(self._apply, dtype=np.int64).reshape(-1, 3)
        # joint DOFs in jd order: (uid, q index, u index, torque applied)
        torqued = {k for _, _, lo, hi in self._joint_torques for k in range(lo, hi)}
        jrows = []
        for k, d in enumerate(self.world.joint_dofs):
            info = pb.getJointInfo(d.mb, d.pb_index, physicsClientId=self._cid)
            jrows.append((d.mb, info[3], info[4], int(k in torqued)))
        juid = np.array(jrows, dtype=np.int64).reshape(-1, 4)
        c = (fn, np.uint64(h), rplan, aplan, juid, np.zeros(capi.LS_DOUBLES),
             np.zeros(2, dtype=np.uint64), np.zeros(1))
        # the same states through both APIs, or the Python path
        bs = np.zeros_like(self.bs)
        bs[0, 6] = 1.0
        jd = self.jd.copy()
        capi.read_all(c[0], c[1], rplan, c[5], c[6], bs, juid, c[7], jd)
        if not (np.array_equal(bs, self.bs) and np.array_equal(jd, self.jd)):
            self.capi_reason = "pybullet's C API read back different states"
            return
        self._c = c

    def _c_args(self, n0: int, nsteps: int, every: int, tap: int, each_sample: bool, k0: int,
                out) -> tuple:
        return (*self._c, *self._kargs, self.world.arrays["b0"], self.step_index, n0, nsteps,
                every, tap, each_sample, k0, *out)

    def _warm_up(self) -> None:
        """Load (or compile) the kernels now, on copies, so the first step is not slow (and a
        Ctrl-C during a run never lands in numba's compiler, which can swallow it)."""
        if self._c is not None:  # the compiled run loop, for no steps
            e = np.zeros(0)
            out = (e, np.zeros((0, self.nb, 13)), np.zeros((0,) + self.co.shape),
                   np.zeros((0, len(self.aout))), np.zeros((0, len(self.lv))))
            capi.run_steps(*self._c_args(0, 0, 1, 0, False, 0, out))
            settle_c = self._settle_c_args([], [], 1.0)  # and the compiled settle
            if settle_c is not None:
                capi.settle_steps(*settle_c, 0, 0)
        keep = [x.copy() for x in (self.cs, self.co, self.aprev, self.aout, self.acc, self.cyc,
                                   self.wrench, self.lv, self.status, self.rot, self.jd, self.cw,
                                   self.xw, self.sc)]
        self.compute()
        a = self.world.arrays
        K.body_frame_points(self.bs, self.rot, a["b0"], a["ci"], self.co)
        (self.cs[:], self.co[:], self.aprev[:], self.aout[:], self.acc[:], self.cyc[:],
         self.wrench[:], self.lv[:], self.status[:], self.rot[:], self.jd[:], self.cw[:],
         self.xw[:], self.sc[:]) = keep

    # ----------------------------------------------------------------- effective masses
    def _init_mobility(self) -> None:
        """Velocity rows of the friction solve: 6 per body slot (linear and angular velocity of
        its COM, world), 1 per joint DOF; a group = the rows of one PyBullet multibody (a free
        body: its own 6).  Allocates the solve's arrays (see engine.kernel.friction_solve)."""
        w = self.world
        nb, nj = self.nb, len(w.joint_dofs)
        self._nrows = 6 * (nb - 1) + nj
        groups: dict[int, list[int]] = {}
        own: dict[int, list[int]] = {}  # entity (slot, or nb + k) -> its own rows
        mb_of: dict[int, int] = {}
        for info in w.bodies:
            own[info.slot] = list(range(6 * (info.slot - 1), 6 * info.slot))
            mb_of[info.slot] = info.mb
        for k, d in enumerate(w.joint_dofs):
            own[nb + k] = [6 * (nb - 1) + k]
            mb_of[nb + k] = d.mb
        # rows the friction impulses update: bodies, and the joint DOFs with break-away friction
        # (a DOF with only a spring needs no velocity row of its own, only its response)
        for e, rows in own.items():
            if e < nb or w.joint_dofs[e - nb].breakaway > 0:
                groups.setdefault(mb_of[e], []).extend(rows)
        self._rows_of: dict[int, list[int]] = {}
        for e, rows in own.items():
            self._rows_of[e] = rows + [r for r in groups.get(mb_of[e], []) if r not in rows]
        maxr = max([len(r) for r in self._rows_of.values()] + [6])
        self.yrow = np.zeros((nb + nj, maxr + 1), dtype=np.int64)
        for e, allr in self._rows_of.items():
            self.yrow[e, 0] = len(allr)
            self.yrow[e, 1:1 + len(allr)] = allr
        self.ymob = np.zeros((nb + nj, maxr, 6))
        self.xw = np.zeros((2, max(self._nrows, 1)))
        nc = self.world.arrays["cp"].shape[0]
        self.cw = np.zeros((nc, K.ncw(maxr)))

    def measure_mobility(self) -> np.ndarray:
        """The mobility Y (inverse mass, rows x rows: velocity change per second per unit force,
        torque or joint torque) of every group, at the present state, measured from PyBullet's
        own step: one step from the present state per unit load, less a step without it, with
        gravity off (and one with gravity only, for its share of the free velocity).  For a free
        body that is diag(1/m, I_world^-1); for bodies on joints J M^-1 J^T (the joints'
        constraint forces included), and the joint DOFs' rows M^-1.  At the micron amplitudes
        combviz deals with it is constant: measured once when the world is built and again at
        the installed state the run starts from.  Fills ymob, yrow's groups and xw[1]; returns Y."""
        cid = self._cid
        w = self.world
        nb, n = self.nb, self._nrows
        dt = self.dt_s
        g = list(self.design.gravity.vector_m_s2)
        sid = pb.saveState(physicsClientId=cid)
        zeros = {mb: [0.0] * len(idx) for mb, idx, _, _ in self._joints}

        def probe(load=None) -> np.ndarray:
            pb.restoreState(stateId=sid, physicsClientId=cid)
            for mb, idx, _, _ in self._joints:
                _sjmc(mb, idx, _TORQUE, forces=zeros[mb], physicsClientId=cid)
            if load is not None:
                load()
            _step(cid)
            self.read_states()
            return np.concatenate([self.bs[1:, 7:13].ravel(), self.jd[:, K.JD_QD]])

        y = np.zeros((n, n))
        try:
            pb.setGravity(0.0, 0.0, 0.0, physicsClientId=cid)
            ref = probe()
            for info in w.bodies:
                for k in range(6):
                    e = np.zeros(3)
                    e[k % 3] = 1.0
                    if k < 3:
                        def load(info=info, e=e):
                            p = self.bs[info.slot, :3].tolist()
                            _aef(info.mb, info.link, e.tolist(), p, _WF, cid)
                    else:
                        def load(info=info, e=e):
                            _aet(info.mb, info.link, e.tolist(), _WF, cid)
                    y[:, 6 * (info.slot - 1) + k] = (probe(load) - ref) / dt
            for k, d in enumerate(w.joint_dofs):
                def load(d=d):
                    _sjmc(d.mb, [d.pb_index], _TORQUE, forces=[1.0], physicsClientId=cid)
                y[:, 6 * (nb - 1) + k] = (probe(load) - ref) / dt
            pb.setGravity(*g, physicsClientId=cid)
            grav = (probe() - ref) / dt
        finally:
            pb.restoreState(stateId=sid, physicsClientId=cid)
            pb.removeState(sid, physicsClientId=cid)
            pb.setGravity(*g, physicsClientId=cid)
        self.read_states()
        y = 0.5 * (y + y.T)  # symmetric up to rounding (J M^-1 J^T)
        self.ymob[:] = 0.0
        for e, rows in self._rows_of.items():
            cols = rows[:6] if e < nb else rows[:1]
            self.ymob[e, :len(rows), :len(cols)] = y[np.ix_(rows, cols)]
        self.xw[1, :n] = grav
        self.cw[:, K.CW_CACHED] = 0.0  # the contacts' solve geometry uses Y: recompute it
        return y

    # ----------------------------------------------------------------- installed state
    def _set_state(self, bodies: np.ndarray, joint_q: list[float], scale_v: float) -> None:
        """Put every body at the given COM poses (free bodies) / joint positions (multibodies),
        with velocities scaled by ``scale_v`` (0: at rest)."""
        cid = self._cid
        for info in self.world.bodies:
            if info.link == -1:  # a free body or the base of a multibody
                b = bodies[info.slot]
                _rbpo(info.mb, b[:3].tolist(), b[3:7].tolist(), physicsClientId=cid)
                _rbv(info.mb, (b[7:10] * scale_v).tolist(), (b[10:13] * scale_v).tolist(),
                     physicsClientId=cid)
        for d, q in zip(self.world.joint_dofs, joint_q, strict=True):
            qd = _gjs(d.mb, [d.pb_index], physicsClientId=cid)[0][1]
            _rjs(d.mb, d.pb_index, q, qd * scale_v, physicsClientId=cid)

    def _joint_q(self) -> list[float]:
        cid = self._cid
        return [_gjs(d.mb, [d.pb_index], physicsClientId=cid)[0][0] for d in self.world.joint_dofs]

    def _residuals(self) -> tuple[np.ndarray, np.ndarray]:
        """Net force (N) and torque (N*m) on each body at rest in the current state: one step from
        rest gives a = F/m exactly (semi-implicit Euler), the state is then put back."""
        self.read_states()
        bodies = self.bs.copy()
        bodies[:, 7:] = 0.0
        q = self._joint_q()
        self._set_state(bodies, q, 0.0)
        keep = [x.copy() for x in (self.cs, self.jd, self.cw)]
        self.read_states()
        self.compute()
        self._apply_wrenches()
        _step(self._cid)
        self.read_states()
        f = np.zeros(self.nb)
        tq = np.zeros(self.nb)
        self.residual_moment_n_m: dict[str, np.ndarray] = {}
        for info in self.world.bodies:
            a = self.bs[info.slot, 7:10] / self.dt_s
            alpha = self.bs[info.slot, 10:13] / self.dt_s
            r = self.rot[info.slot]
            inertia = r @ np.diag(info.moments) @ r.T
            f[info.slot] = info.mass_kg * float(np.linalg.norm(a))
            tq[info.slot] = float(np.linalg.norm(inertia @ alpha))
            self.residual_moment_n_m[info.name] = inertia @ alpha  # its vector (world)
        self.cs[:], self.jd[:], self.cw[:] = keep
        self._set_state(bodies, q, 0.0)
        self.read_states()
        return f, tq

    def settle(self) -> dict:
        """Relax to the installed state (see ``combviz.design.model.Settle``); returns what it did:
        steps, time, the largest residual force over the body's weight (or the largest static load,
        if larger) ``residual_ratio``, per-body residual force (N) and
        torque (N*m) and COM displacement from the assembly position (m)."""
        st = self.design.settle
        w = self.world
        a = w.arrays
        cp = a["cp"]
        cid = self._cid
        names = list(self.design.contacts)
        off = [i for i, n in enumerate(names) if self.design.contacts[n].group in set(st.frictionless_groups)]
        mu = cp[off, K.CP_MUS].copy(), cp[off, K.CP_MUK].copy()
        cp[off, K.CP_MUS] = 0.0
        cp[off, K.CP_MUK] = 0.0
        if st.initial or st.initial_joints:
            self._initial_state(st)
        self.sc[10] = 0.0  # dynamic loads off
        self.sc[11] = 1.0  # static loads on at once
        self.sc[2] = 0.0
        self.sc[7] = math.inf  # no window accumulation
        decay = math.exp(-st.damping_rate_per_s * self.dt_s)
        # a body's residual is measured against its weight, or the largest static load where that
        # is larger (a design without gravity)
        g = float(np.linalg.norm(self.design.gravity.vector_m_s2))
        f_static = max([abs(ld.static_si()) * (ld.area_m2 if ld.kind == "pressure" else 1.0)
                        for ld in self.design.loads.values() if ld.kind != "torque"] + [1e-3])
        scale = np.array([max(i.mass_kg * g, f_static) for i in sorted(w.bodies, key=lambda i: i.slot)])
        n_max = int(math.ceil(st.max_duration_s / self.dt_s))
        wall0 = time.perf_counter()
        bases = [i.mb for i in w.bodies if i.link == -1]  # free bodies and multibody bases
        dofs = [(d.mb, d.pb_index) for d in w.joint_dofs]
        # held rolls: the body's angular velocity about its own axis is removed each step (the
        # roll moves by at most a*dt^2 a step: no creep along a mode nothing else restrains)
        held = [(i.mb, i.slot, i.rot0) for i in w.bodies
                if i.name in set(st.hold_roll) and i.link == -1]
        ratio = math.inf
        n = 0
        self._settling = True
        settle_c = self._settle_c_args(bases, dofs, decay)
        try:
            while n < n_max:
                if settle_c is not None and not held:  # compiled: to the next residual
                    m = min(n_max, (n // 100 + 1) * 100) - n  # check (capi.settle_steps)
                    done = capi.settle_steps(*settle_c, self.step_index, m)
                    n += done
                    self.step_index += done
                    self.t = self.step_index * self.dt_s
                    if done < m:
                        self._diverged()
                else:  # the Python loop (no compiled run loop, or a roll held: _hold_roll)
                    self.step()
                    n += 1
                    for mb in bases:  # every velocity decays: damped relaxation
                        v, om = _gbv(mb, cid)
                        _rbv(mb, [x * decay for x in v], [x * decay for x in om],
                             physicsClientId=cid)
                    for mb, j in dofs:
                        q, qd = _gjs(mb, [j], physicsClientId=cid)[0][:2]
                        _rjs(mb, j, q, qd * decay, physicsClientId=cid)
                    for mb, slot, rot0 in held:
                        self._hold_roll(mb, rot0, cid)
                if n % 100 == 0:
                    f, tq = self._residuals()
                    ratio = float(np.max(f[1:] / scale))
                    if ratio < st.tolerance:
                        break
            f, tq = self._residuals()
            ratio = float(np.max(f[1:] / scale))
        finally:
            cp[off, K.CP_MUS], cp[off, K.CP_MUK] = mu
            self._settling = False
        self.read_states()
        bodies = self.bs.copy()
        bodies[:, 7:] = 0.0
        self._set_state(bodies, self._joint_q(), 0.0)
        self.read_states()
        w.start_state = self.bs.copy()
        self.step_index = 0
        self.t = 0.0
        self.sc[6] = 1.0
        self.sc[10] = 1.0
        self.aprev[:] = 0.0
        _, com0, _, _ = w.initial_frames()
        disp = self.bs[:, :3] - com0
        return {
            "steps": n, "wall_s": time.perf_counter() - wall0,
            "converged": ratio < st.tolerance, "residual_ratio": ratio,
            "residual_force_n": {i.name: float(f[i.slot]) for i in w.bodies},
            "residual_torque_n_m": {i.name: float(tq[i.slot]) for i in w.bodies},
            "com_displacement_m": {i.name: disp[i.slot].tolist() for i in w.bodies},
        }

    def _settle_c_args(self, bases: list[int], dofs: list[tuple[int, int]],
                       decay: float) -> tuple | None:
        """``capi.settle_steps``' arguments (before step0, nsteps), or None: the Python loop
        (no compiled run loop, or no pose commands in this pybullet)."""
        pfn = capi.pose_functions() if self._c is not None else None
        if pfn is None:
            return None
        qu = {(int(r[0]), int(d.pb_index)): (int(r[1]), int(r[2]))
              for r, d in zip(self._c[4], self.world.joint_dofs, strict=True)}
        rows = [(mb, j, *qu[(mb, j)]) for mb, j in dofs]
        fn, h, rplan, aplan, juid, ls, ptrs, jbuf = self._c
        return (fn, pfn, h, rplan, aplan, juid, ls, ptrs, jbuf, *self._kargs,
                np.array(bases, dtype=np.int64),
                np.array(rows, dtype=np.int64).reshape(-1, 4), float(decay), np.zeros(6))

    def roll_axis(self, name: str) -> np.ndarray:
        """World direction of the body's own axis (the assembly x axis carried by the body)."""
        r, _ = self.body_frame(name)
        return r[:, 0] / np.linalg.norm(r[:, 0])

    def _hold_roll(self, mb: int, rot0: np.ndarray, cid: int) -> None:
        pos, q = _gbpo(mb, cid)
        r = quat_to_matrix(q) @ rot0.T
        ax = r[:, 0] / np.linalg.norm(r[:, 0])
        v, om = _gbv(mb, cid)
        om = np.asarray(om, float)
        om = om - float(om @ ax) * ax
        _rbv(mb, list(v), om.tolist(), physicsClientId=cid)

    def _initial_state(self, st) -> None:
        w = self.world
        bodies = self.bs.copy()
        for info in w.bodies:
            ib = st.initial.get(info.name)
            if ib is not None and info.link == -1:
                r_body = quat_to_matrix(ib.quaternion_xyzw)
                bodies[info.slot, :3] = ib.com_m
                bodies[info.slot, 3:7] = matrix_to_quat(r_body @ info.rot0)
        q = self._joint_q()
        for k, d in enumerate(w.joint_dofs):
            vals = st.initial_joints.get(d.joint)
            if vals is not None:
                q[k] = vals[d.dof]
        self._set_state(bodies, q, 0.0)
        self.read_states()
        self.jd[:, K.JD_ANCHOR] = self.jd[:, K.JD_Q]

    def state_of_bodies(self) -> tuple[dict[str, dict], dict[str, list[float]]]:
        """The current state as ``Settle.initial`` / ``initial_joints`` entries."""
        self.read_states()
        out = {}
        for info in self.world.bodies:
            if info.link == -1:  # bodies on joints are placed by their joint positions
                r_body = self.rot_of(info.slot) @ info.rot0.T
                out[info.name] = {"com_m": self.bs[info.slot, :3].tolist(),
                                  "quaternion_xyzw": list(matrix_to_quat(r_body))}
        joints: dict[str, list[float]] = {}
        q = self._joint_q()
        for d, v in zip(self.world.joint_dofs, q, strict=True):
            joints.setdefault(d.joint, []).append(float(v))
        return out, joints

    def rot_of(self, slot: int) -> np.ndarray:
        """Principal-frame rotation matrix of the body in ``slot`` (current state)."""
        return quat_to_matrix(self.bs[slot, 3:7])

    def body_frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(R, p0): the body frame's rotation from the assembly frame and the world position of
        the assembly-frame origin carried by the body, so p_world = p0 + R @ p_assembly."""
        info = next(i for i in self.world.bodies if i.name == name)
        r = self.rot_of(info.slot) @ info.rot0.T
        return r, self.bs[info.slot, :3] - r @ info.com_m

    # ----------------------------------------------------------------- pybullet I/O
    def read_states(self) -> None:
        cid = self._cid  # positional client id: measurably cheaper than the keyword
        jd = self.jd
        for mb, idx, lo, hi in self._joints:
            st = _gjs(mb, idx, physicsClientId=cid)
            jd[lo:hi, K.JD_Q] = [s[0] for s in st]
            jd[lo:hi, K.JD_QD] = [s[1] for s in st]
        vals: list[float] = []
        for mb in self._free:
            p, q = _gbpo(mb, cid)
            v, om = _gbv(mb, cid)
            vals += p + q + v + om
        for mb, has_base, links in self._mb_links:
            if has_base:
                p, q = _gbpo(mb, cid)
                v, om = _gbv(mb, cid)
                vals += p + q + v + om
            for s in _gls(mb, links, computeLinkVelocity=1, computeForwardKinematics=1,
                          physicsClientId=cid):
                vals += s[0] + s[1] + s[6] + s[7]
        self._bs_flat[13:] = vals  # one conversion; slot 0 (ground) stays at rest

    def _apply_wrenches(self) -> None:
        """One force (at the COM) and one torque per body, summed over everything."""
        cid = self._cid
        wl = self.wrench.tolist()
        bl = self.bs.tolist()
        for mb, link, slot in self._apply:
            w = wl[slot]
            _aef(mb, link, w[:3], bl[slot][:3], _WF, cid)
            _aet(mb, link, w[3:], _WF, cid)
        # joint torques computed by the kernel: springs and break-away friction (jd[:, JD_TAU])
        tau = self.jd[:, K.JD_TAU]
        for mb, idx, lo, hi in self._joint_torques:
            _sjmca(mb, idx, _TORQUE, forces=tau[lo:hi].tolist(), physicsClientId=cid)

    def _bind(self) -> None:
        """The fused kernel's arguments, bound once (they are updated in place every step)."""
        a = self.world.arrays
        self._kargs = (self.bs, self.rot, a["cp"], a["ci"], self.cs, self.co, a["sp"], a["si"],
                       a["lp"], a["li"], a["csv_t"], a["csv_v"], a["csv_off"], self.lv, a["ap"],
                       a["ai"], self.aprev, self.aout, a["g"], self.sc, self.status, self.acc,
                       self.cyc, self.wrench, self.cw, self.ymob, self.yrow, self.jd, self.xw)

    # ----------------------------------------------------------------- one step
    def compute(self) -> None:
        """Forces for the current state (no stepping)."""
        self.sc[0] = self.t
        if self._fused:
            K.step_kernel(*self._kargs)
            return
        a = self.world.arrays
        K.rotations(self.bs, self.rot)
        self.wrench[:] = 0.0
        K.contact_geometry(self.bs, self.rot, a["cp"], a["ci"], self.co)
        K.contact_forces(a["cp"], a["ci"], self.cs, self.co, self.dt_s)
        self._custom_forces()
        K.assemble_contacts(self.bs, a["ci"], self.co, self.wrench)
        K.spring_forces(self.bs, self.rot, a["sp"], a["si"], self.wrench)
        K.load_forces(self.bs, self.rot, self.t, self.sc[2], self.sc[10], self.sc[11] > 0.5,
                      a["lp"], a["li"], a["csv_t"],
                      a["csv_v"], a["csv_off"], self.lv, self.wrench)
        K.joint_springs(self.jd)
        K.implicit_from_outputs(self.bs, a["cp"], a["ci"], self.cs, self.co, self.cw, self.ymob,
                                self.yrow, self.dt_s)
        K.friction_solve(self.bs, a["cp"], a["ci"], self.cs, self.cw, self.ymob, self.yrow,
                         self.jd, self.xw, self.wrench, self.sc)
        K.implicit_to_outputs(a["ci"], self.cw, self.co)
        K.accelerometers(self.bs, self.rot, a["ap"], a["ai"], self.aprev, a["g"], self.dt_s,
                         self.sc[6] > 0.5, self.aout)
        K.check_state(self.bs, self.co, self.sc[3], self.sc[4], self.sc[5], self.status)
        K.accumulate_window(self.co, self.acc, self.cyc, self.t, self.sc[7], self.sc[8])
        self.sc[6] = 0.0

    def _custom_forces(self) -> None:
        idx = self._custom
        w = self.world
        cts = [w.design.contacts[n] for n in self._custom_names]
        co = self.co
        delta = co[idx, K.CO_DELTA]
        drate = co[idx, K.CO_DRATE]
        groups: dict[str, list[int]] = {}
        for j, ct in enumerate(cts):
            groups.setdefault(ct.normal.law, []).append(j)
        fn = np.zeros(len(idx))
        for law, js in groups.items():
            params = _stack([w.custom_params[self._custom_names[j]]["normal"] for j in js])
            fn[js] = np.maximum(registry.NORMAL_LAWS[law].fn(delta[js], drate[js], params), 0.0)
        co[idx, K.CO_FN] = fn
        groups = {}
        for j, ct in enumerate(cts):
            groups.setdefault(ct.friction.law, []).append(j)
        v = co[idx, K.CO_V:K.CO_V + 3]
        nrm = co[idx, K.CO_N:K.CO_N + 3]
        for law, js in groups.items():
            params = _stack([w.custom_params[self._custom_names[j]]["friction"] for j in js])
            rows = idx[js]
            f, s, st = registry.FRICTION_LAWS[law].fn(fn[js], v[js], nrm[js], self.cs[rows],
                                                      self.dt_s, params)
            co[rows, K.CO_FT:K.CO_FT + 3] = f
            co[rows, K.CO_S:K.CO_S + 3] = s
            co[rows, K.CO_POW] = -np.einsum("ij,ij->i", f, s)  # dissipated: on the slip
            self.cs[rows] = st

    def step(self) -> None:
        self.read_states()
        self.compute()
        if self.status[0] != K.ST_OK:
            self._diverged()
        self._apply_wrenches()
        _step(self._cid)
        self.step_index += 1
        self.t = self.step_index * self.dt_s

    def _diverged(self) -> None:
        code, idx = int(self.status[0]), int(self.status[1])
        w = self.world
        worst = max(w.stability, key=lambda x: x[1], default=None)
        hint = f"try a smaller time step (dt_s = {self.dt_s / 4:.3g} s)"
        if worst is not None:
            hint += f"; the stiffest element is {worst[0]} with dt*omega = {worst[1]:.2f} (stable below 2)"
        if code == K.ST_PENETRATION and self.step_index == 0 and self.installed is None:
            # before anything has moved: the geometry as declared interferes, not a time step
            raise InputError(
                f"contact '{w.contact_names[idx]}' interferes by "
                f"{1e3 * self.co[idx, K.CO_DELTA]:.3g} mm in the assembly as declared (more than "
                f"max_penetration_m {1e3 * self.sc[3]:.3g} mm before anything moves)",
                file=self.design_file, key=f"contacts.{w.contact_names[idx]}",
                expected="clearances, offsets and preloads that leave the parts touching, "
                         "not overlapping, at assembly")
        if code == K.ST_PENETRATION and self._settling and (worst is None or worst[1] < 2.0):
            # a stable step that still overruns while relaxing under the static loads: the parts
            # as declared cannot carry them (a mass, load or preload), not a time-step problem
            raise InputError(
                f"contact '{w.contact_names[idx]}' penetrates {1e3 * self.co[idx, K.CO_DELTA]:.3g}"
                f" mm while settling to the installed state under gravity and the static loads "
                f"(more than max_penetration_m {1e3 * self.sc[3]:.3g} mm; the time step is stable, "
                f"dt*omega {worst[1] if worst else 0.0:.2f} < 2)",
                file=self.design_file, key=f"contacts.{w.contact_names[idx]}",
                expected="masses, static loads and preloads its junctions can carry")
        if code == K.ST_PENETRATION:
            what = (f"contact '{w.contact_names[idx]}': penetration "
                    f"{self.co[idx, K.CO_DELTA]:.3g} m exceeds max_penetration_m "
                    f"{self.sc[3]:.3g} m")
        else:
            body = w.bodies[idx - 1].name
            if code == K.ST_NAN:
                what = f"body '{body}': state is not finite (NaN/inf)"
            else:
                v = float(np.linalg.norm(self.bs[idx, 7:10]))
                om = float(np.linalg.norm(self.bs[idx, 10:13]))
                what = (f"body '{body}': speed {v:.3g} m/s or angular speed {om:.3g} rad/s "
                        f"exceeds the runaway limit ({self.sc[4]:.3g} m/s, {self.sc[5]:.3g} rad/s)")
        raise SimulationError(f"the run diverged at t = {self.t:.6g} s: {what}; {hint}")

    def close(self) -> None:
        self.world.close()

    # ----------------------------------------------------------------- a whole run
    def configure(self, run: Run) -> tuple[float, float]:
        """Apply run settings (limits, ramp, steady window from now); returns (t_window, cycle).
        A run that stops when steady accumulates cycles from the end of its ramp on."""
        window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
        if run.stop_when_steady:
            window = run.duration_s - run.ramp_s
        t_win = run.duration_s - window
        cycle = run.cycle_s or _fundamental_period(self.design) or window / 4
        ncyc = int(math.ceil(window / cycle)) + 2
        self.cyc = np.zeros((ncyc, self.co.shape[0], K.NAC))
        self.acc[:] = 0.0
        self.sc[2] = run.ramp_s
        self.sc[3] = run.max_penetration_m
        self.sc[4] = run.max_speed_m_s
        self.sc[5] = run.max_speed_m_s / 0.01  # runaway spin: rim speed of a 10 mm radius
        self.sc[7] = self.t + t_win - 0.5 * self.dt_s
        self.sc[8] = cycle
        if hasattr(self, "_kargs"):
            self._bind()
        return t_win, cycle

    def _steps_python(self, n0, m, every, k, out, on_sample) -> int:
        """The Python twin of ``capi.run_steps`` (same sampling and early returns)."""
        t_s, bodies, contacts, accel, loads = out
        ns = t_s.shape[0]
        b0 = self.world.arrays["b0"]
        ci = self.world.arrays["ci"]
        sc = self.sc
        for s in range(m):
            sample = (n0 + s) % every == 0
            sc[9] = sample  # the kernel stores the contact outputs on sample steps only
            self.step()
            if sample and k < ns:
                # the forces just computed belong to time t - dt (state before the step)
                t_s[k] = self.t - self.dt_s
                K.body_frame_points(self.bs, self.rot, b0, ci, self.co)
                bodies[k] = self.bs
                contacts[k] = self.co
                accel[k] = self.aout
                loads[k] = self.lv
                k += 1
                self._samples_done = k
                if on_sample is not None:
                    on_sample(self, k - 1)
        return k

    def _drive(self, run: Run, n_steps: int, every: int, out, progress, on_sample) -> int:
        """Step the run in segments: to the next progress report (1 % of the run), the next
        steady check of a run that stops when steady, each sample when ``on_sample`` wants
        them, each recorder tap.  Compiled over PyBullet's C API where available."""
        report_every = max(1, n_steps // 100)
        check = self._stop_check(run) if run.stop_when_steady else None
        tap = math.gcd(*(t for t, _ in self.taps)) if self.taps else 0
        n = k = 0
        step0 = self.step_index
        seg = report_every  # the steps of one compiled call: a signal waits for its end
        while n < n_steps:
            end = min(n_steps, (n // report_every + 1) * report_every)
            if check is not None:
                end = min(end, max(n + 1, check.next_step - step0))
            if self._c is not None:
                end = min(end, n + seg)
                t0 = time.perf_counter()
                done, k2 = capi.run_steps(*self._c_args(n, end - n, every, tap,
                                                            on_sample is not None, k, out))
                wall = time.perf_counter() - t0
                if done > 0 and wall > 0:  # a call of at most SEGMENT_S: Ctrl-C, SIGTERM
                    seg = max(1, min(report_every, int(SEGMENT_S * done / wall)))
                n += done
                self.step_index += done
                self.t = self.step_index * self.dt_s
                if self.status[0] != K.ST_OK:
                    self._diverged()
                for j in range(k, k2):
                    self._samples_done = j + 1
                    if on_sample is not None:
                        on_sample(self, j)
                k = k2
                for stride, fn in self.taps:
                    if (self.step_index - 1) % stride == 0:
                        fn()
            else:
                k = self._steps_python(n, end - n, every, k, out, on_sample)
                n = end
            self._samples_done = k
            if progress is not None and n % report_every == 0:
                progress(n / n_steps)
            if check is not None and self.step_index >= check.next_step and check(self):
                break
        return k

    def _stop_check(self, run: Run) -> _SteadyStop:
        return _SteadyStop(self, run)

    def run(
        self,
        run: Run | None = None,
        *,
        progress: Callable[[float], None] | None = None,
        on_sample: Callable[[Simulation, int], None] | None = None,
    ) -> Results:
        run = run or self.design.run
        dt = self.dt_s
        n_steps = int(round(run.duration_s / dt))
        t_win, cycle = self.configure(run)
        rate = run.sample_rate_hz or _default_sample_rate(self.design, dt)
        every = max(1, int(round(1.0 / (rate * dt))))
        ns = n_steps // every + 1
        nb, nc = self.nb, self.co.shape[0]
        t_s = np.zeros(ns)
        bodies = np.zeros((ns, nb, 13))
        contacts = np.zeros((ns, nc, K.NCO))
        accel = np.zeros((ns, len(self.aout)))
        loads = np.zeros((ns, len(self.lv)))
        self._samples_done = 0
        self._steady_stop: dict | None = None
        interrupted = False
        wall0 = time.perf_counter()
        stop = None
        try:
            k = self._drive(run, n_steps, every, (t_s, bodies, contacts, accel, loads),
                            progress, on_sample)
        except KeyboardInterrupt:
            interrupted = True
            k = self._samples_done
        acc, cycles = self.window_sums(), self.cyc.copy()
        if run.stop_when_steady:
            stop, t_win, acc, cycles = self._stop_window(run, t_win, cycle)
        self.sc[9] = 1.0
        wall = time.perf_counter() - wall0
        if progress is not None and not interrupted:
            progress(1.0)
        return Results(
            design=self.design, run=run, dt_s=dt,
            body_names=[b.name for b in self.world.bodies],
            contact_names=self.world.contact_names,
            contact_groups=[c.group for c in self.design.contacts.values()],
            load_names=self.world.load_names, accel_names=self.world.accel_names,
            t_s=t_s[:k], bodies=bodies[:k], contacts=contacts[:k], accel_m_s2=accel[:k],
            loads=loads[:k], acc=acc, cycles=cycles,
            window_start_s=t_win, t_end_s=self.t, cycle_s=cycle, steps=self.step_index,
            wall_s=wall, interrupted=interrupted, stability=list(self.world.stability),
            stop=stop, contact_params=self.world.arrays["cp"].copy(),
        )

    def window_sums(self) -> np.ndarray:
        """The steady window's sums per contact (columns AC_*): the kernel adds each step to its
        cycle's row of ``cyc`` only (``acc`` holds the steps past the last cycle)."""
        return self.acc + self.cyc.sum(axis=0)

    def _stop_window(self, run: Run, t_win: float, cycle: float):
        """(stop report, window start, window sums, window cycles) of a run that stops when
        steady: the window is the two blocks the last check compared, or, if no check
        passed, the last half of the cycles (reported as not converged)."""
        st = self._steady_stop or {}
        blocks = run.steady_block_cycles
        if st.get("stopped"):
            last = st["cycles"]
            first = last - 2 * blocks
        else:
            counts = self.cyc[:, 0, K.AC_N] if self.cyc.shape[1] else np.zeros(0)
            full = counts >= 0.98 * cycle / self.dt_s
            last = int(np.argmin(full)) if not full.all() else len(full)
            first = last // 2
        sel = self.cyc[first:last]
        report = {"stop_when_steady": True, "stopped": bool(st.get("stopped")),
                  "t_s": self.t, "block_cycles": blocks, "tolerance": run.stop_tolerance,
                  "changes": st.get("changes", []), "max_duration_s": run.duration_s,
                  "window_cycles": int(sel.shape[0])}
        acc = sel.sum(axis=0) if sel.shape[0] else self.window_sums()
        return report, t_win + first * cycle, acc, sel.copy()


class _SteadyStop:
    """The early-stop test of a run with ``stop_when_steady``: after every block of
    ``steady_block_cycles`` complete cycles, each contact group's mean L*V and L (the figures
    a run reports; a contact without a group counts alone) over the last block against the
    block before it, relative to the larger of the two and floored at 0.1 % of the largest
    group's; steady, and the run stops, when two successive comparisons are both within
    ``stop_tolerance`` (one can pass by chance mid-drift).  Single contacts that barely
    carry load keep jittering by about 1 % per block in a steady MS9E-U; the groups settle."""

    def __init__(self, sim: Simulation, run: Run):
        self.blocks = run.steady_block_cycles
        self.tol = run.stop_tolerance
        self.t0 = sim.sc[7]  # window (cycle 0) start, minus half a step
        self.cycle = sim.sc[8]
        self.passes = 0
        self.changes: list[float] = []
        self.nblocks = 2
        self.next_step = self._step_of(sim, self.nblocks)
        names = [c.group or f"contact:{n}" for n, c in sim.design.contacts.items()]
        groups = list(dict.fromkeys(names))
        self.members = np.array([[nm == g for nm in names] for g in groups], dtype=float)

    def _step_of(self, sim: Simulation, nblocks: int) -> int:
        """First step index at which nblocks blocks of cycles are complete."""
        return int(math.ceil((self.t0 + nblocks * self.blocks * self.cycle) / sim.dt_s)) + 1

    def __call__(self, sim: Simulation) -> bool:
        k = self.blocks
        n = self.nblocks * k
        cyc = sim.cyc[:n]
        self.nblocks += 1
        self.next_step = self._step_of(sim, self.nblocks)
        if cyc.shape[1] == 0 or cyc.shape[0] < n:
            return False
        worst = group_block_change(cyc, self.members, k)
        self.changes.append(worst)
        self.passes = self.passes + 1 if worst <= self.tol else 0
        done = self.passes >= 2
        sim._steady_stop = {"stopped": done, "cycles": n, "changes": [round(c, 6) for c in self.changes]}
        return done


def _stack(dicts: list[dict]) -> dict[str, np.ndarray]:
    keys = dicts[0].keys()
    return {k: np.array([d.get(k, 0.0) for d in dicts]) for k in keys}


def load_frequencies(design: Design) -> list[float]:
    return [h[1] for ld in design.loads.values() for h in ld.harmonics_si() if h[1] > 0 and h[0] != 0]


def _fundamental_period(design: Design) -> float | None:
    f = load_frequencies(design)
    return 1.0 / min(f) if f else None


def design_cycle_s(design: Design) -> float | None:
    """The design's cycle: ``run.cycle_s``, else the period of its lowest load harmonic (None
    without periodic loads)."""
    return design.run.cycle_s or _fundamental_period(design)


def _default_sample_rate(design: Design, dt: float) -> float:
    """20 samples per cycle of the highest load harmonic (2 kHz without harmonics), <= 1/dt."""
    f = load_frequencies(design)
    rate = 20.0 * max(f) if f else 2000.0
    return min(rate, 1.0 / dt)


def simulate(design: Design, *, run: Run | None = None, dt_s: float | None = None,
             progress: Callable[[float], None] | None = None, design_file: str = "<design>") -> Results:
    """Build, run and close a simulation of ``design``."""
    run = run or design.run
    sim = Simulation(design, dt_s=dt_s if dt_s is not None else run.dt_s, design_file=design_file)
    try:
        return sim.run(run, progress=progress)
    finally:
        sim.close()
