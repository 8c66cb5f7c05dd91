"""The compiled run loop over PyBullet's C API against the Python loop, and runs that stop
when steady against the full-length run.

The two loops must be the same simulation: the C loop reads the same states, applies the same
wrenches and joint torques and steps the same world, so every sampled state and every window
mean agrees to round-off (the joint-spring torque is evaluated with fused multiply-adds in the
compiled code: ~1e-19 m in the TP pose after 5 steps).  The reference is the Python loop, which
is pybullet's own documented API and does not share the C loop's code."""

import numpy as np
import pytest

from combviz.engine import capi
from combviz.engine.sim import Simulation
from combviz.design.load import load_session

pytestmark = pytest.mark.skipif(capi.functions() is None,
                                reason=f"C path unavailable: {capi.unavailable_reason()}")


def _pair(design, monkeypatch):
    fast = Simulation(design)
    with monkeypatch.context() as m:
        m.setenv("COMBVIZ_PYBULLET_CAPI", "0")
        saved = dict(capi._STATE)
        capi._STATE.clear()
        try:
            slow = Simulation(design)
        finally:
            capi._STATE.clear()
            capi._STATE.update(saved)
    return fast, slow


def test_compiled_loop_is_the_python_loop_on_the_ms9e(monkeypatch):
    """The product's own model: 3 free bodies, the TP as a 4-link chain with joint springs on
    its sliders, 70 contacts.  0.1 s (12 cycles at 175 Hz, from the installed state)."""
    d = load_session("sessions/ms9e_baseline.toml").design
    run = d.run.model_copy(update={"duration_s": 0.1, "ramp_s": 0.02, "steady_window_s": 0.05,
                                   "stop_when_steady": False})
    fast, slow = _pair(d, monkeypatch)
    try:
        assert fast._c is not None and slow._c is None, (fast.capi_reason, slow.capi_reason)
        rf, rs = fast.run(run), slow.run(run)
    finally:
        fast.close()
        slow.close()
    assert rf.steps == rs.steps == 2000
    np.testing.assert_allclose(rf.t_s, rs.t_s, rtol=0, atol=1e-15)
    # micron motions: positions to 1e-12 m, velocities to 1e-9 m/s
    np.testing.assert_allclose(rf.bodies[:, :, :7], rs.bodies[:, :, :7], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rf.bodies[:, :, 7:], rs.bodies[:, :, 7:], rtol=0, atol=1e-9)
    mf, ms = rf.means(), rs.means()
    for k in ("mean_load_n", "mean_lv_w", "mean_rubbing_velocity_m_s"):
        np.testing.assert_allclose(mf[k], ms[k], rtol=1e-7, atol=1e-12 * np.abs(ms[k]).max())
    assert np.abs(mf["mean_load_n"]).max() > 100  # the comparison is of a loaded assembly


def test_compiled_loop_calls_taps_and_on_sample_like_the_python_loop(monkeypatch):
    d = load_session("sessions/ms9e_baseline.toml").design
    run = d.run.model_copy(update={"duration_s": 0.01, "ramp_s": 0.0, "stop_when_steady": False})
    fast, slow = _pair(d, monkeypatch)
    seen = {"fast": [], "slow": []}
    try:
        for sim, key in ((fast, "fast"), (slow, "slow")):
            taps = []
            sim.taps.append((7, lambda s=sim, t=taps: t.append((s.step_index, s.bs[1, 2]))))
            samples = []
            if key == "slow":  # the Python loop taps through a wrapped step (the recorder's way)
                step = sim.step

                def tapped(step=step, s=sim, t=taps):
                    step()
                    if (s.step_index - 1) % 7 == 0:
                        t.append((s.step_index, s.bs[1, 2]))
                sim.step = tapped
            sim.run(run, on_sample=lambda s, k, out=samples: out.append((k, s.step_index)))
            seen[key] = (taps, samples)
    finally:
        fast.close()
        slow.close()
    (tf, sf), (ts, ss) = seen["fast"], seen["slow"]
    assert [s for s, _ in tf] == [s for s, _ in ts] and len(tf) == 29
    np.testing.assert_allclose([z for _, z in tf], [z for _, z in ts], rtol=0, atol=1e-12)
    assert sf == ss and len(sf) > 10


def test_bullet_force_command_holds_one_entry():
    """Why apply_wrenches rewrites each entry at element 3i (capi._force_layout): through the
    API's own layout, two entries in one command overwrite each other (PyBullet 3.2.x).  If
    this starts failing, a newer pybullet fixed its layout (the round-trip check then finds
    the batched layout as it is)."""
    import ctypes

    import pybullet as pb

    fn = capi.functions()
    lib = capi._STATE["lib"]
    u64 = ctypes.c_uint64
    init, force, torque = capi._force_fns()  # the bindings combviz uses
    submit = lib.b3SubmitClientCommandAndWaitStatus
    submit.restype, submit.argtypes = u64, [u64, u64]
    cid = pb.connect(pb.DIRECT)
    try:
        pb.setGravity(0, 0, 0, physicsClientId=cid)
        pb.setPhysicsEngineParameter(fixedTimeStep=1e-3, numSubSteps=0, physicsClientId=cid)
        b = pb.createMultiBody(baseMass=2.0, physicsClientId=cid)
        pb.changeDynamics(b, -1, localInertiaDiagonal=[0.1, 0.1, 0.1], linearDamping=0,
                          angularDamping=0, physicsClientId=cid)
        h = capi.client_handle(cid)
        f = np.array([1.0, 2.0, 3.0])
        t = np.array([0.1, 0.2, 0.3])
        p = np.zeros(3)
        cmd = init(h)
        force(cmd, b, -1, f.ctypes.data, p.ctypes.data, capi.EF_WORLD_FRAME)
        torque(cmd, b, -1, t.ctypes.data, capi.EF_WORLD_FRAME)
        submit(h, cmd)
        pb.stepSimulation(physicsClientId=cid)
        v = np.array(pb.getBaseVelocity(b, physicsClientId=cid)[0]) * 2.0 / 1e-3
        assert fn is not None
        assert not np.allclose(v, f), "one command now carries two entries: batch the apply"
    finally:
        pb.disconnect(cid)


@pytest.mark.parametrize("session, by_s", [("sessions/ms9e_baseline.toml", 0.4),
                                           ("sessions/ms9eu_baseline.toml", 0.4)])
def test_run_stopping_when_steady_matches_the_full_length_run(session, by_s):
    """Both designs stop within 0.4 s simulated, and every group's mean L*V and L is within 1 %
    of a 1.2 s run's last 0.6 s (the figures the early stop claims to have reached)."""
    d = load_session(session).design
    long = d.run.model_copy(update={"duration_s": 1.2, "steady_window_s": 0.6,
                                    "stop_when_steady": False})
    early = d.run.model_copy(update={"duration_s": 0.8, "stop_when_steady": True})
    res = {}
    for key, run in (("long", long), ("early", early)):
        sim = Simulation(d)
        try:
            res[key] = sim.run(run)
        finally:
            sim.close()
    e, lg = res["early"], res["long"]
    assert e.stop["stopped"] and e.t_end_s <= by_s, e.stop
    assert e.stop["window_cycles"] == 2 * e.stop["block_cycles"]
    groups = np.array(e.contact_groups)
    for key in ("mean_lv_w", "mean_load_n"):
        a = np.array([e.means()[key][groups == g].sum() for g in dict.fromkeys(groups)])
        b = np.array([lg.means()[key][groups == g].sum() for g in dict.fromkeys(groups)])
        np.testing.assert_allclose(a, b, rtol=0.01)
    assert e.steady()["steady"]


def test_run_that_never_settles_says_so():
    """A tolerance no run can meet: the run goes its whole duration and reports no stop."""
    d = load_session("sessions/ms9e_baseline.toml").design
    run = d.run.model_copy(update={"duration_s": 0.2, "stop_when_steady": True,
                                   "stop_tolerance": 1e-9})
    sim = Simulation(d)
    try:
        r = sim.run(run)
    finally:
        sim.close()
    assert not r.stop["stopped"] and r.t_end_s == pytest.approx(0.2)
    assert len(r.stop["changes"]) >= 2 and min(r.stop["changes"]) > 1e-9
    assert r.window_start_s > run.ramp_s  # the last half of the complete cycles


def _steps_from(sim, sid, keep, n, every=10):
    """n steps of the compiled run loop from the saved state: (states, samples)."""
    sim.world.client.restoreState(stateId=sid)
    for a, k in keep:
        a[:] = k
    ns = n // every + 2
    out = (np.zeros(ns), np.zeros((ns, sim.nb, 13)), np.zeros((ns,) + sim.co.shape),
           np.zeros((ns, len(sim.aout))), np.zeros((ns, len(sim.lv))))
    done, k = capi.run_steps(*sim._c_args(0, n, every, 0, False, 0, out))
    assert done == n and k > 10
    return [sim.bs.copy(), sim.co.copy(), sim.jd.copy(), sim.wrench.copy()], out


def test_batched_wrenches_step_as_one_command_per_entry():
    """apply_wrenches sends every body's force and torque in one command (each entry's vector
    and position written again where PyBullet's server reads it).  From the same state, 400
    steps of the MS9E give the same states and samples, bit for bit, as one command per entry
    (the path before, and pybullet's Python API)."""
    d = load_session("sessions/ms9e_baseline.toml").design
    sim = Simulation(d)
    try:
        assert sim._c is not None, sim.capi_reason
        fn = sim._c[0]
        layout = int(fn[capi.F_OFF_VECTORS]), int(fn[capi.F_OFF_POSITIONS])
        assert layout[0] > 0 and layout[1] > layout[0], "batching is off on this pybullet"
        sid = sim.world.client.saveState()
        keep = [(a, a.copy()) for a in (sim.bs, sim.rot, sim.cs, sim.co, sim.aprev, sim.aout,
                                        sim.wrench, sim.lv, sim.status, sim.jd, sim.cw, sim.xw,
                                        sim.sc, sim.acc, sim.cyc)]
        step0 = sim.step_index
        batched = _steps_from(sim, sid, keep, 400)
        sim.step_index = step0
        try:
            fn[capi.F_OFF_VECTORS] = fn[capi.F_OFF_POSITIONS] = 0
            single = _steps_from(sim, sid, keep, 400)
        finally:
            fn[capi.F_OFF_VECTORS], fn[capi.F_OFF_POSITIONS] = layout
    finally:
        sim.close()
    assert np.abs(batched[0][3]).max() > 10.0  # real forces were applied
    for a, b in zip(batched[0] + list(batched[1]), single[0] + list(single[1])):
        assert np.array_equal(a, b)


def test_batched_force_layout_is_checked_by_a_round_trip():
    """The round trip that switches batching on refuses a layout one double off."""
    assert capi.functions() is not None
    d = load_session("sessions/ms9e_baseline.toml").design
    Simulation(d).close()  # finds the layout
    of, op = capi._STATE["layout"]
    assert capi._check_batched((of, op))
    assert not capi._check_batched((of + 8, op))
    assert not capi._check_batched((of, op + 8))
