"""PyBullet's C API called from compiled code: the whole step loop without Python.

Every ``pybullet`` call from Python costs about 1 µs of interpreter and argument work, and a
step of the MS9E needs 13 of them (read 4 bodies, apply 8 wrench halves, joint springs, step):
more than the contact kernel itself.  The pybullet extension module exports its C client API
(``b3...`` functions, the same ones its Python wrappers call), so a numba loop can read the
states, run the kernel, apply the forces and step the world with plain C calls.

What this needs from the installed wheel, checked once and refused otherwise (the Python path
is then used, with the reason in ``unavailable_reason()``):

- the exported C API symbols (``nm -D`` lists them in every pybullet wheel since 2.x);
- the module's table of client handles, ``sPhysicsClients1`` (a local symbol: its offset is
  read from the ELF symbol table of the module file), to turn a Python ``physicsClientId`` into
  the C handle the Python wrappers use;
- a round trip that reads a body back through both APIs and compares (``_verify``).

Function addresses are passed to the compiled code as integers and called through
``ccall_*`` intrinsics, so the compiled loop caches on disk like the rest of the kernel
(numba refuses to cache code that embeds ctypes function pointers).

A command is submitted with ``b3SubmitClientCommand`` and its status taken with
``b3ProcessServerStatus`` (what ``b3SubmitClientCommandAndWaitStatus`` does, without its
timeout clock): a World's client is DIRECT, so the command has run when the submit returns.
All bodies' forces and torques go in one command (``apply_wrenches``, ``batch_forces``).

Set ``COMBVIZ_PYBULLET_CAPI=0`` to force the Python path.
"""

from __future__ import annotations

import ctypes
import os
import struct

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

from combviz.engine.kernel import JD_Q, JD_QD, JD_TAU, body_frame_points, step_kernel
from combviz.laws._jit import KERNEL_JIT as JIT

# function table indices (F_*)
(F_REQ_STATE, F_COMP_VEL, F_COMP_FK, F_SUBMIT, F_ACTUAL_STATE, F_LINK_STATE, F_STEP_INIT,
 F_FORCE_INIT, F_FORCE, F_TORQUE, F_JOINT_INIT, F_JOINT_TORQUE, F_MEMCPY) = range(13)
# two more entries of the table, not addresses: where an apply-force command keeps entry 0's
# vector and position (bytes from the command's start; 0: unknown, one command per entry)
F_OFF_VECTORS, F_OFF_POSITIONS = 13, 14
# b3SubmitClientCommand and b3ProcessServerStatus: what b3SubmitClientCommandAndWaitStatus
# calls, without its clock (3 gettimeofday a command): a DIRECT client (every World's) has
# processed the command and holds its status when the submit returns
F_SUBMIT_ONLY, F_PROCESS_STATUS = 15, 16
BATCH_BODIES = 200  # bodies per apply-force command (PyBullet 3.2.x holds 512 entries)
_NAMES = (
    "b3RequestActualStateCommandInit", "b3RequestActualStateCommandComputeLinkVelocity",
    "b3RequestActualStateCommandComputeForwardKinematics", "b3SubmitClientCommandAndWaitStatus",
    "b3GetStatusActualState", "b3GetLinkState", "b3InitStepSimulationCommand",
    "b3ApplyExternalForceCommandInit", "b3ApplyExternalForce", "b3ApplyExternalTorque",
    "b3JointControlCommandInit2", "b3JointControlSetDesiredForceTorque",
)
# the pose commands settle's damping sends (``settle_steps``): a table of their own
(P_POSE_INIT, P_BASE_LIN_VEL, P_BASE_ANG_VEL, P_JOINT_POS, P_JOINT_VEL) = range(5)
_POSE_NAMES = (
    "b3CreatePoseCommandInit", "b3CreatePoseCommandSetBaseLinearVelocity",
    "b3CreatePoseCommandSetBaseAngularVelocity", "b3CreatePoseCommandSetJointPosition",
    "b3CreatePoseCommandSetJointVelocity",
)
EF_WORLD_FRAME = 2
CONTROL_MODE_TORQUE = 1
# struct b3LinkState: doubles; COM position 0:3, COM orientation 3:7, ..., velocities 21:27
LS_DOUBLES = 64  # room to spare (the struct has 33)
LS_POS, LS_ORN, LS_VEL, LS_OMEGA = 0, 3, 21, 24


# ----------------------------------------------------------------------------- intrinsics
def _lltype(ty):
    if isinstance(ty, types.Integer):
        return ir.IntType(ty.bitwidth)
    if ty == types.float64:
        return ir.DoubleType()
    raise TypeError(f"ccall: unsupported argument type {ty}")


def _make_ccall(ret):
    @intrinsic
    def ccall(typingctx, addr, args):
        """Call the C function at integer address ``addr`` with the tuple ``args``
        (int32/int64/uint64/float64 scalars; pointers as uint64)."""
        if not isinstance(addr, types.Integer) or not isinstance(args, types.BaseTuple):
            return None
        sig = ret(addr, args)

        def codegen(context, builder, signature, llargs):
            a, tup = llargs
            vals = [builder.extract_value(tup, i) for i in range(len(args.types))]
            fnty = ir.FunctionType(ir.VoidType() if ret == types.void else _lltype(ret),
                                   [_lltype(t) for t in args.types])
            r = builder.call(builder.inttoptr(a, fnty.as_pointer()), vals)
            return context.get_dummy_value() if ret == types.void else r

        return sig, codegen

    return ccall


ccall_u64 = _make_ccall(types.uint64)
ccall_i32 = _make_ccall(types.int32)
ccall_void = _make_ccall(types.void)


# ----------------------------------------------------------------------------- discovery
_STATE: dict = {}


def _elf_symbols(path: str, wanted: tuple[bytes, ...]) -> dict[bytes, int]:
    """st_value of each wanted symbol from the ELF64 .symtab (locals included)."""
    with open(path, "rb") as f:
        data = f.read()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise OSError("not a little-endian ELF64 file")
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    _, shnum, _ = struct.unpack_from("<HHH", data, 0x3A)
    shdt = np.dtype([("name", "<u4"), ("type", "<u4"), ("flags", "<u8"), ("addr", "<u8"),
                     ("offset", "<u8"), ("size", "<u8"), ("link", "<u4"), ("info", "<u4"),
                     ("align", "<u8"), ("entsize", "<u8")])
    symdt = np.dtype([("name", "<u4"), ("info", "u1"), ("other", "u1"), ("shndx", "<u2"),
                      ("value", "<u8"), ("size", "<u8")])
    sh = np.frombuffer(data, dtype=shdt, count=shnum, offset=shoff)
    found: dict[bytes, int] = {}
    for s in sh:
        if s["type"] not in (2, 11):  # SHT_SYMTAB, SHT_DYNSYM
            continue
        syms = np.frombuffer(data, dtype=symdt, count=int(s["size"]) // 24, offset=int(s["offset"]))
        strtab = sh[s["link"]]
        lo, hi = int(strtab["offset"]), int(strtab["offset"] + strtab["size"])
        for name in wanted:
            if name in found:
                continue
            key = b"\0" + name + b"\0"
            i = data.find(key, lo - 1, hi)
            while i >= 0:
                m = np.nonzero(syms["name"] == i + 1 - lo)[0]
                m = [j for j in m if syms["value"][j] != 0]
                if m:
                    found[name] = int(syms["value"][m[0]])
                    break
                i = data.find(key, i + 1, hi)
    return found


def _discover() -> dict:
    import pybullet

    path = pybullet.__file__
    lib = ctypes.CDLL(path)
    addrs = []
    for n in _NAMES:
        addrs.append(ctypes.cast(getattr(lib, n), ctypes.c_void_p).value)
    libc = ctypes.CDLL(None)
    addrs.append(ctypes.cast(libc.memcpy, ctypes.c_void_p).value)
    addrs += [0, 0]  # F_OFF_VECTORS, F_OFF_POSITIONS: set by _force_layout on a client
    for n in ("b3SubmitClientCommand", "b3ProcessServerStatus"):
        addrs.append(ctypes.cast(getattr(lib, n), ctypes.c_void_p).value)
    syms = _elf_symbols(path, (b"sPhysicsClients1", b"b3ConnectPhysicsDirect"))
    if b"sPhysicsClients1" not in syms or b"b3ConnectPhysicsDirect" not in syms:
        raise OSError("the client table sPhysicsClients1 is not in the module's symbol table")
    base = ctypes.cast(lib.b3ConnectPhysicsDirect, ctypes.c_void_p).value - syms[b"b3ConnectPhysicsDirect"]
    pose = [ctypes.cast(getattr(lib, n), ctypes.c_void_p).value for n in _POSE_NAMES]
    return {"fn": np.array(addrs, dtype=np.uint64), "clients": base + syms[b"sPhysicsClients1"],
            "lib": lib, "pose_fn": np.array(pose, dtype=np.uint64)}


def functions() -> np.ndarray | None:
    """The C function table (uint64 addresses), or None where the C path is unavailable."""
    if "fn" not in _STATE and "reason" not in _STATE:
        if os.environ.get("COMBVIZ_PYBULLET_CAPI", "1") == "0":
            _STATE["reason"] = "switched off by COMBVIZ_PYBULLET_CAPI=0"
        else:
            try:
                _STATE.update(_discover())
            except (OSError, AttributeError, ValueError) as e:
                _STATE["reason"] = f"pybullet's C API is not reachable: {e}"
    return _STATE.get("fn")


def pose_functions() -> np.ndarray | None:
    """The pose-command table (``P_*``, uint64 addresses) ``settle_steps`` needs, or None."""
    functions()
    return _STATE.get("pose_fn")


def unavailable_reason() -> str | None:
    functions()
    return _STATE.get("reason")


def client_handle(cid: int) -> int:
    """The C client handle behind a Python physicsClientId (0 if none)."""
    if functions() is None or not 0 <= cid < 1024:
        return 0
    return ctypes.c_uint64.from_address(_STATE["clients"] + 8 * cid).value


def _force_fns():
    lib = _STATE["lib"]
    u64, i32 = ctypes.c_uint64, ctypes.c_int
    init = lib.b3ApplyExternalForceCommandInit
    init.restype, init.argtypes = u64, [u64]
    force = lib.b3ApplyExternalForce
    force.restype, force.argtypes = None, [u64, i32, i32, u64, u64, i32]
    torque = lib.b3ApplyExternalTorque
    torque.restype, torque.argtypes = None, [u64, i32, i32, u64, i32]
    return init, force, torque


def _force_layout(h: int) -> tuple[int, int]:
    """(offset of entry 0's vector, offset of its position) in an apply-force command of client
    ``h``, found by writing marked values through the API and looking for them (the command is
    not submitted); (0, 0) when they are not where one entry of three doubles puts them."""
    init, force, torque = _force_fns()
    f = np.array([1.0 + 2.0 ** -40, -3.0 - 2.0 ** -38, 5.0 + 2.0 ** -37]) * 1e-123
    p = f * 7.0
    t = f * 11.0
    cmd = init(h)
    if not cmd:
        return 0, 0
    force(cmd, -1, -1, f.ctypes.data, p.ctypes.data, EF_WORLD_FRAME)
    torque(cmd, -1, -1, t.ctypes.data, EF_WORLD_FRAME)
    mem = ctypes.string_at(cmd, 20000)  # the command holds 3 x 512 doubles of each (28 kB)
    # entry 1 (the torque) is written one double after entry 0 (PyBullet 3.2.x) or three
    of = mem.find(f[:1].tobytes() + t.tobytes())
    if of < 0:
        of = mem.find(f.tobytes() + t.tobytes())
    op = mem.find(p.tobytes())
    if of <= 0 or op <= 0 or of % 8 or op % 8 or mem.count(p.tobytes()) != 1:
        return 0, 0
    return of, op


def batch_forces(h: int) -> bool:
    """Let apply_wrenches send all bodies' forces and torques in one command (it writes each
    entry's vector and position where the server reads them, see apply_wrenches), after a round
    trip on a scratch client: a force and a torque sent that way move a free body as one command
    each does.  False (one command per entry) when anything is not as expected."""
    fn = functions()
    if fn is None:
        return False
    if fn[F_OFF_VECTORS] == 0 and "layout" not in _STATE:
        _STATE["layout"] = _force_layout(h)
        if _STATE["layout"][0] and _check_batched(_STATE["layout"]):
            fn[F_OFF_VECTORS], fn[F_OFF_POSITIONS] = _STATE["layout"]
    return bool(fn[F_OFF_VECTORS])


def _check_batched(layout) -> bool:
    import pybullet as pb

    cid = pb.connect(pb.DIRECT)
    try:
        h = client_handle(cid)
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        pb.setPhysicsEngineParameter(fixedTimeStep=1e-3, numSubSteps=0, physicsClientId=cid)
        got = []
        for k in range(2):
            b = pb.createMultiBody(baseMass=2.0, basePosition=[0.3, -0.2, 0.1],
                                   physicsClientId=cid)
            pb.changeDynamics(b, -1, localInertiaDiagonal=[0.1, 0.2, 0.4], linearDamping=0,
                              angularDamping=0, physicsClientId=cid)
        plan = np.array([[0, -1, 1], [1, -1, 2]], dtype=np.int64)
        w = np.array([[0.0] * 6, [1.0, 2.0, 3.0, 0.1, 0.2, 0.3], [-4.0, 5.0, -6.0, 0.7, -0.8, 0.9]])
        bs = np.zeros((3, 13))
        for uid in (0, 1):
            pos, _ = pb.getBasePositionAndOrientation(uid, physicsClientId=cid)
            bs[uid + 1, :3] = pos
        fn = functions().copy()
        fn[F_OFF_VECTORS], fn[F_OFF_POSITIONS] = layout
        apply_wrenches(fn, np.uint64(h), plan, w, bs)
        pb.stepSimulation(physicsClientId=cid)
        for uid in (0, 1):
            v, om = pb.getBaseVelocity(uid, physicsClientId=cid)
            got.append(np.r_[np.array(v) * 2.0, np.array(om) * [0.1, 0.2, 0.4]] / 1e-3)
        return bool(np.allclose(np.array(got), w[1:], rtol=1e-9, atol=1e-12))
    finally:
        pb.disconnect(cid)


# ----------------------------------------------------------------------------- compiled I/O
@numba.njit(inline="always", **JIT)
def _submit(fn, h, cmd):
    """Submit a command of the DIRECT client h and return its status handle."""
    ccall_i32(fn[F_SUBMIT_ONLY], (h, cmd))
    return ccall_u64(fn[F_PROCESS_STATUS], (h,))


@numba.njit(inline="always", **JIT)
def _joints_from(fn, status, uid, juid, jbuf, ptrs, jd):
    """jd[:, JD_Q], jd[:, JD_QD] of uid's joint DOFs, from the actual-state status of uid."""
    p_addr = ptrs.ctypes.data
    b_addr = jbuf.ctypes.data
    got = False
    for r in range(juid.shape[0]):
        if juid[r, 0] != uid:
            continue
        if not got:
            ccall_i32(fn[F_ACTUAL_STATE], (status, np.uint64(0), np.uint64(0), np.uint64(0),
                                           np.uint64(0), p_addr, p_addr + np.uint64(8), np.uint64(0)))
            got = True
        ccall_u64(fn[F_MEMCPY], (b_addr, ptrs[0] + np.uint64(8 * juid[r, 1]), np.uint64(8)))
        jd[r, JD_Q] = jbuf[0]
        ccall_u64(fn[F_MEMCPY], (b_addr, ptrs[1] + np.uint64(8 * juid[r, 2]), np.uint64(8)))
        jd[r, JD_QD] = jbuf[0]


@numba.njit(**JIT)
def read_all(fn, h, plan, ls, ptrs, bs, juid, jbuf, jd):
    """Fill bs[slot] (COM position, quaternion xyzw, velocity, angular velocity) for every row
    of plan (uid, link, slot, first_of_uid, has_links) and jd[:, JD_Q], jd[:, JD_QD] of the
    joint DOFs (juid rows: uid, q index, u index, torqued), one state request per uid: a
    multibody's joint DOFs come from the request that reads its links (the MS9E's TP chain: one
    request a step fewer than reading them apart).  DOFs of a uid no body row reads get their
    own request."""
    ls_addr = ls.ctypes.data
    p_addr = ptrs.ctypes.data
    bs_addr = bs.ctypes.data
    status = np.uint64(0)
    for r in range(plan.shape[0]):
        uid = plan[r, 0]
        link = plan[r, 1]
        slot = plan[r, 2]
        if plan[r, 3] == 1:
            cmd = ccall_u64(fn[F_REQ_STATE], (h, np.int32(uid)))
            if plan[r, 4] == 1:
                ccall_i32(fn[F_COMP_VEL], (cmd, np.int32(1)))
                ccall_i32(fn[F_COMP_FK], (cmd, np.int32(1)))
            status = _submit(fn, h, cmd)
            _joints_from(fn, status, uid, juid, jbuf, ptrs, jd)
        dst = bs_addr + np.uint64(slot * 13 * 8)
        if link < 0:
            ccall_i32(fn[F_ACTUAL_STATE], (status, np.uint64(0), np.uint64(0), np.uint64(0),
                                           np.uint64(0), p_addr, p_addr + np.uint64(8), np.uint64(0)))
            ccall_u64(fn[F_MEMCPY], (dst, ptrs[0], np.uint64(7 * 8)))
            ccall_u64(fn[F_MEMCPY], (dst + np.uint64(7 * 8), ptrs[1], np.uint64(6 * 8)))
        else:
            ccall_i32(fn[F_LINK_STATE], (h, status, np.int32(link), ls_addr))
            for k in range(7):
                bs[slot, k] = ls[k]
            for k in range(3):
                bs[slot, 7 + k] = ls[LS_VEL + k]
                bs[slot, 10 + k] = ls[LS_OMEGA + k]
    last = -1
    for r in range(juid.shape[0]):
        uid = juid[r, 0]
        if uid == last:
            continue
        last = uid
        read = False
        for q in range(plan.shape[0]):
            if plan[q, 0] == uid:
                read = True
                break
        if not read:
            cmd = ccall_u64(fn[F_REQ_STATE], (h, np.int32(uid)))
            _joints_from(fn, _submit(fn, h, cmd), uid, juid, jbuf, ptrs, jd)


@numba.njit(**JIT)
def apply_wrenches(fn, h, plan, w, bs):
    """One force at the COM and one torque per body (world frame): all in one command when the
    command's layout is known (``batch_forces``), else one command each.

    b3ApplyExternalForce/Torque store entry i of a command at element i of its vector and
    position arrays while the server reads element 3 i (PyBullet 3.2.x), so a second entry
    overwrites the first one's y and z (measured: a force (1, 2, 3) and a torque (0.1, 0.2,
    0.3) in one command arrive as (1, 0.1, 0.2) and (0.3, 0, 0)).  pybullet's own Python
    wrappers send one entry per command.  Here the entries are added through the API (body,
    link, flags and count), then every entry's vector and position is written again where the
    server reads it (element 3 i), and the command is submitted once: 1 submit a step instead
    of 2 per body.  The server adds the same vectors in the same order (a body's force, the zero
    torque of a force at its COM, its torque), so the states are bit-identical
    (``tests/test_capi.py``)."""
    w_addr = w.ctypes.data
    bs_addr = bs.ctypes.data
    off_v = fn[F_OFF_VECTORS]
    if off_v != 0:
        off_p = fn[F_OFF_POSITIONS]
        n = plan.shape[0]
        lo = 0
        while lo < n:
            hi = min(n, lo + BATCH_BODIES)
            cmd = ccall_u64(fn[F_FORCE_INIT], (h,))
            for r in range(lo, hi):
                slot = plan[r, 2]
                wa = w_addr + np.uint64(slot * 6 * 8)
                pa = bs_addr + np.uint64(slot * 13 * 8)
                ccall_void(fn[F_FORCE], (cmd, np.int32(plan[r, 0]), np.int32(plan[r, 1]), wa, pa,
                                         np.int32(EF_WORLD_FRAME)))
                ccall_void(fn[F_TORQUE], (cmd, np.int32(plan[r, 0]), np.int32(plan[r, 1]),
                                          wa + np.uint64(24), np.int32(EF_WORLD_FRAME)))
            for r in range(lo, hi):
                slot = plan[r, 2]
                wa = w_addr + np.uint64(slot * 6 * 8)
                e = np.uint64(2 * (r - lo) * 24)  # entry 2 (r - lo): the force; +1 the torque
                ccall_u64(fn[F_MEMCPY], (cmd + off_v + e, wa, np.uint64(24)))
                ccall_u64(fn[F_MEMCPY], (cmd + off_v + e + np.uint64(24), wa + np.uint64(24),
                                         np.uint64(24)))
                ccall_u64(fn[F_MEMCPY], (cmd + off_p + e, bs_addr + np.uint64(slot * 13 * 8),
                                         np.uint64(24)))
            _submit(fn, h, cmd)
            lo = hi
        return
    for r in range(plan.shape[0]):
        uid = np.int32(plan[r, 0])
        link = np.int32(plan[r, 1])
        slot = plan[r, 2]
        wa = w_addr + np.uint64(slot * 6 * 8)
        cmd = ccall_u64(fn[F_FORCE_INIT], (h,))
        ccall_void(fn[F_FORCE], (cmd, uid, link, wa, bs_addr + np.uint64(slot * 13 * 8),
                                 np.int32(EF_WORLD_FRAME)))
        _submit(fn, h, cmd)
        cmd = ccall_u64(fn[F_FORCE_INIT], (h,))
        ccall_void(fn[F_TORQUE], (cmd, uid, link, wa + np.uint64(24), np.int32(EF_WORLD_FRAME)))
        _submit(fn, h, cmd)


@numba.njit(**JIT)
def apply_joint_torques(fn, h, juid, jd):
    """jd[:, JD_TAU] on the DOFs that take a torque, one torque command per uid."""
    n = juid.shape[0]
    r = 0
    while r < n:
        uid = juid[r, 0]
        cmd = np.uint64(0)
        while r < n and juid[r, 0] == uid:
            if juid[r, 3] == 1:
                if cmd == 0:
                    cmd = ccall_u64(fn[F_JOINT_INIT], (h, np.int32(uid), np.int32(CONTROL_MODE_TORQUE)))
                ccall_i32(fn[F_JOINT_TORQUE], (cmd, np.int32(juid[r, 2]), jd[r, JD_TAU]))
            r += 1
        if cmd != 0:
            _submit(fn, h, cmd)


@numba.njit(**JIT)
def step_world(fn, h):
    _submit(fn, h, ccall_u64(fn[F_STEP_INIT], (h,)))


@numba.njit(inline="always", **JIT)
def _store_sample(bodies, contacts, accel, loads, k, bs, co, aout, lv):
    """bodies[k] = bs etc., as loops (an array assignment needs numba's reference counting,
    which the run loop runs without)."""
    for i in range(bs.shape[0]):
        for j in range(bs.shape[1]):
            bodies[k, i, j] = bs[i, j]
    for i in range(co.shape[0]):
        for j in range(co.shape[1]):
            contacts[k, i, j] = co[i, j]
    for i in range(aout.shape[0]):
        accel[k, i] = aout[i]
    for i in range(lv.shape[0]):
        loads[k, i] = lv[i]


@numba.njit(**JIT)
def run_steps(fn, h, rplan, aplan, juid, ls, ptrs, jbuf,
              bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
              ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw,
              b0, step0, n0, nsteps, every, tap, each_sample, k0, t_s, bodies, contacts, accel, loads):
    """Up to ``nsteps`` steps of a run, exactly as ``Simulation.step`` in the run loop: read
    the states (bodies, joint DOFs), the fused kernel (its joint torques in jd), apply, step
    PyBullet; on every run step n (counted from ``n0``) with n % every == 0 the contact outputs
    are stored and the sample k is written (t, body states, contacts, accelerometers, loads).

    Stops early after a step whose index (after it) s satisfies (s - 1) % tap == 0 when
    tap > 0 (a recorder's stride), after a sample when ``each_sample``, or before stepping
    when the kernel's status is not OK.  Returns (steps done, samples)."""
    dt = sc[1]
    k = k0
    ns = t_s.shape[0]
    nj = juid.shape[0]
    for s in range(nsteps):
        n = n0 + s
        sample = n % every == 0
        sc[9] = 1.0 if sample else 0.0
        read_all(fn, h, rplan, ls, ptrs, bs, juid, jbuf, jd)
        sc[0] = (step0 + s) * dt
        step_kernel(bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
                    ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw)
        if status[0] != 0:
            return s, k
        apply_wrenches(fn, h, aplan, w, bs)
        if nj > 0:
            apply_joint_torques(fn, h, juid, jd)
        step_world(fn, h)
        if sample and k < ns:
            t_s[k] = (step0 + s) * dt  # the state before the step (Python: t - dt, to round-off)
            body_frame_points(bs, rot, b0, ci, co)
            _store_sample(bodies, contacts, accel, loads, k, bs, co, aout, lv)
            k += 1
            if each_sample:
                return s + 1, k
        if tap > 0 and (step0 + s) % tap == 0:
            return s + 1, k
    return nsteps, k


@numba.njit(**JIT)
def settle_steps(fn, pfn, h, rplan, aplan, juid, ls, ptrs, jbuf,
                 bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
                 ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw,
                 bases, dofs, decay, vbuf, step0, nsteps):
    """Up to ``nsteps`` steps of ``Simulation.settle``'s damped relaxation, exactly as its
    Python loop does them: a step (``Simulation.step``: read, the fused kernel, apply, step
    PyBullet), then every base's velocity (``bases``: uids) and every joint DOF's speed
    (``dofs`` rows: uid, joint index, q index, u index) read back and reset times ``decay``,
    one state request and one pose command each, in the Python loop's order
    (``getBaseVelocity``/``resetBaseVelocity``, ``getJointStates``/``resetJointState`` send
    the same C commands).  Returns the steps done: fewer than ``nsteps`` when the kernel's
    status is not OK (that step's forces were computed, nothing was applied)."""
    dt = sc[1]
    nj = juid.shape[0]
    p_addr = ptrs.ctypes.data
    v_addr = vbuf.ctypes.data
    b_addr = jbuf.ctypes.data
    for s in range(nsteps):
        read_all(fn, h, rplan, ls, ptrs, bs, juid, jbuf, jd)
        sc[0] = (step0 + s) * dt
        step_kernel(bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
                    ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw)
        if status[0] != 0:
            return s
        apply_wrenches(fn, h, aplan, w, bs)
        if nj > 0:
            apply_joint_torques(fn, h, juid, jd)
        step_world(fn, h)
        for r in range(bases.shape[0]):
            uid = np.int32(bases[r])
            st = ccall_u64(fn[F_SUBMIT], (h, ccall_u64(fn[F_REQ_STATE], (h, uid))))
            ccall_i32(fn[F_ACTUAL_STATE], (st, np.uint64(0), np.uint64(0), np.uint64(0),
                                           np.uint64(0), p_addr, p_addr + np.uint64(8),
                                           np.uint64(0)))
            ccall_u64(fn[F_MEMCPY], (v_addr, ptrs[1], np.uint64(6 * 8)))
            for k in range(6):
                vbuf[k] = vbuf[k] * decay
            cmd = ccall_u64(pfn[P_POSE_INIT], (h, uid))
            ccall_i32(pfn[P_BASE_LIN_VEL], (cmd, v_addr))
            ccall_i32(pfn[P_BASE_ANG_VEL], (cmd, v_addr + np.uint64(24)))
            ccall_u64(fn[F_SUBMIT], (h, cmd))
        for r in range(dofs.shape[0]):
            uid = np.int32(dofs[r, 0])
            st = ccall_u64(fn[F_SUBMIT], (h, ccall_u64(fn[F_REQ_STATE], (h, uid))))
            ccall_i32(fn[F_ACTUAL_STATE], (st, np.uint64(0), np.uint64(0), np.uint64(0),
                                           np.uint64(0), p_addr, p_addr + np.uint64(8),
                                           np.uint64(0)))
            ccall_u64(fn[F_MEMCPY], (b_addr, ptrs[0] + np.uint64(8 * dofs[r, 2]), np.uint64(8)))
            q = jbuf[0]
            ccall_u64(fn[F_MEMCPY], (b_addr, ptrs[1] + np.uint64(8 * dofs[r, 3]), np.uint64(8)))
            qd = jbuf[0]
            cmd = ccall_u64(pfn[P_POSE_INIT], (h, uid))
            ccall_i32(pfn[P_JOINT_POS], (h, cmd, np.int32(dofs[r, 1]), q))
            ccall_i32(pfn[P_JOINT_VEL], (h, cmd, np.int32(dofs[r, 1]), qd * decay))
            ccall_u64(fn[F_SUBMIT], (h, cmd))
    return nsteps
