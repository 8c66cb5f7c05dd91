"""``combviz bench``: the cost of one step of the product's own model (default the calibrated
MS9E, ``sessions/ms9e_baseline.toml``; ``--design`` a session, a design file or a built-in
design name), one core, at dt = 5e-5 s, as a run steps it, with the breakdown:

- ``read_us``: reading every moving body's state and the joint DOFs' coordinates and speeds
  from PyBullet (one state request per multibody);
- ``kernel_us``: combviz's compiled kernel (contacts, the friction solve, springs, joint
  springs and friction, loads, sensors);
- ``joints_us``: applying the joint DOFs' spring and break-away friction torques the kernel
  computed;
- ``apply_us``: applying one force and one torque per body;
- ``pybullet_step_us``: PyBullet's own step (integration of the bodies and joints);

each timed alone in a compiled loop over PyBullet's C API, the path a run takes (see
``combviz.engine.capi``), every step inside the steady window (``steady_window``: the kernel
adds each step to the window's sums, as a run that stops when steady does from its ramp's
end).  ``step_us`` is the whole loop (what a run pays per step, samples
stored 20 times a 175 Hz cycle); ``python_step_us`` the same step through pybullet's Python
API (the fallback path); ``bare_step_us`` a loop that only reads, applies zero forces and
steps (the floor PyBullet and its API set).  Each figure is the median over 5 blocks.

The whole measurement is repeated ``repeat`` times (default 5, in one process, the model built
once): every figure is the median of the repeats, ``repeats`` lists each repeat's figures and
``spread`` their (min, max), so a figure taken on a loaded machine says how far it wandered."""

from __future__ import annotations

import platform
import statistics
import time
from pathlib import Path

import numba
import numpy as np
import pybullet

from combviz.engine import capi
from combviz.engine import kernel as K
from combviz.engine.sim import Simulation, _step
from combviz.laws._jit import KERNEL_JIT as JIT

DT_S = 5e-5
DEFAULT_DESIGN = "sessions/ms9e_baseline.toml"
TARGET_STEP_US = 17.0  # 3x real time at dt = 5e-5 s
DEFAULT_REPEAT = 5  # "a quiet median of 5" (issue 23)
SPAN_S = 4.0  # the steady window's length: longer than the bench's simulated time (about 1.5 s)
# the figures of one repeat that are medians over the repeats (the rest are facts of the model)
TIMED = ("step_us", "python_step_us", "bare_python_step_us", "read_us", "kernel_us",
         "joints_us", "apply_us", "pybullet_step_us", "parts_sum_us")


def _load(design: str):
    """(design, label, file) of a session file, a design file or a built-in design name."""
    from combviz.design.load import load_design, load_session

    p = Path(design)
    if p.suffix == ".toml" and p.is_file():
        try:
            s = load_session(p)
            return s.design, str(p), str(s.design_path)
        except Exception:  # noqa: BLE001 - not a session: a design file, loaded below
            pass
    d, _, path = load_design(design)
    return d, design, str(path)


def _blocks(fn, steps: int, nblocks: int = 5) -> float:
    """Median over blocks of the time per step (s); fn(n) runs n steps."""
    per = max(1, steps // nblocks)
    times = []
    for _ in range(nblocks):
        t0 = time.perf_counter()
        fn(per)
        times.append((time.perf_counter() - t0) / per)
    return statistics.median(times)


@numba.njit(**JIT)
def _loop_read(n, fn, h, plan, ls, ptrs, bs, juid, jbuf, jd):
    for _ in range(n):
        capi.read_all(fn, h, plan, ls, ptrs, bs, juid, jbuf, jd)


@numba.njit(**JIT)
def _loop_kernel(n, bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
                 ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw):
    for _ in range(n):
        K.step_kernel(bs, rot, cp, ci, cs, co, sp, si, lp, li, csv_t, csv_v, csv_off, lv,
                      ap, ai, aprev, aout, g, sc, status, acc, cyc, w, cw, ymob, yrow, jd, xw)


@numba.njit(**JIT)
def _loop_joints(n, fn, h, juid, jd):
    for _ in range(n):
        if juid.shape[0]:
            capi.apply_joint_torques(fn, h, juid, jd)


@numba.njit(**JIT)
def _loop_apply(n, fn, h, plan, w, bs):
    for _ in range(n):
        capi.apply_wrenches(fn, h, plan, w, bs)


@numba.njit(**JIT)
def _loop_step(n, fn, h):
    for _ in range(n):
        capi.step_world(fn, h)


def summarize(runs: list[dict]) -> dict:
    """The figures of several repeats: each timed figure the median of the repeats, with
    ``repeats`` (each repeat's value, in order) and ``spread`` ((min, max))."""
    keys = [k for k in TIMED if all(k in r for r in runs)]
    out = {k: round(statistics.median(r[k] for r in runs), 2) for k in keys}
    out["repeats"] = {k: [r[k] for r in runs] for k in keys}
    out["spread"] = {k: [min(r[k] for r in runs), max(r[k] for r in runs)] for k in keys}
    return out


def run_bench(*, steps: int = 20000, design: str = DEFAULT_DESIGN,
              repeat: int = DEFAULT_REPEAT) -> dict:
    d, label, dfile = _load(design)
    # every step inside the steady window, as in a run that stops when steady (the MS9E's: its
    # window starts at the ramp's end), so the kernel adds to the window's sums as a run does
    run = d.run.model_copy(update={"dt_s": DT_S, "duration_s": SPAN_S, "ramp_s": 0.0,
                                   "stop_when_steady": False, "steady_window_s": SPAN_S})
    every = max(1, int(round(1.0 / (3500.0 * DT_S))))  # 20 samples per 175 Hz cycle
    sim = Simulation(d, dt_s=DT_S, design_file=dfile)
    out: dict = {"design": label, "contacts": int(sim.co.shape[0]), "bodies": sim.nb - 1,
                 "joint_dofs": len(sim.world.joint_dofs),
                 "joint_torques": int(sum(hi - lo for _, _, lo, hi in sim._joint_torques)),
                 "dt_s": DT_S, "steps": steps, "c_api": sim._c is not None,
                 "steady_window": True,
                 "c_api_reason": sim.capi_reason}
    try:
        sim.configure(run)
        ns = steps // every + 2
        buf = (np.zeros(ns), np.zeros((ns, sim.nb, 13)), np.zeros((ns,) + sim.co.shape),
               np.zeros((ns, len(sim.aout))), np.zeros((ns, len(sim.lv))))

        def run_python(n):
            for i in range(n):
                sim.sc[9] = i % every == 0
                sim.step()

        def run_compiled(n):
            done, _ = capi.run_steps(*sim._c_args(0, n, every, 0, False, 0, buf))
            sim.step_index += done
            sim.t = sim.step_index * DT_S

        run_python(2000)  # past the first transient, everything loaded
        if sim._c is not None:
            run_compiled(200)
        # every repeat starts from this state: the breakdown's last loops step without forces
        # (the assembly falls apart), so PyBullet's state and the kernel's are put back
        sid = pybullet.saveState(physicsClientId=sim._cid)
        keep = [(a, a.copy()) for a in _kernel_state(sim)]
        step0 = sim.step_index
        runs = []
        for r in range(repeat):
            if r:
                pybullet.restoreState(stateId=sid, physicsClientId=sim._cid)
                for a, k in keep:
                    a[:] = k
                sim.step_index = step0
                sim.t = step0 * DT_S
            runs.append(_measure(sim, steps, run_python, run_compiled))
    finally:
        sim.close()

    out.update(summarize(runs))
    step_us = out["step_us"]
    out.update({
        "repeat": repeat,
        "realtime_factor": round(DT_S * 1e6 / step_us, 3),
        "targets": {"step_us_max": TARGET_STEP_US, "realtime_factor_min": 3.0},
        "meets_target": bool(step_us <= TARGET_STEP_US),
        "versions": {"python": platform.python_version(), "numpy": np.__version__,
                     "numba": numba.__version__,
                     "pybullet": getattr(pybullet, "__version__", "3.2.x")},
    })
    return out


def _kernel_state(sim) -> tuple:
    """The arrays a step updates in place, the window's sums included."""
    return (sim.bs, sim.rot, sim.cs, sim.co, sim.aprev, sim.aout, sim.wrench, sim.lv,
            sim.status, sim.jd, sim.cw, sim.xw, sim.sc, sim.acc, sim.cyc)


def _measure(sim, steps: int, run_python, run_compiled) -> dict:
    """One repeat: every figure of the bench (us per step), the model as it is now."""
    out = {}
    if True:
        python_s = _blocks(run_python, max(steps // 4, 1000))
        step_s = python_s
        if sim._c is not None:
            step_s = _blocks(run_compiled, steps)
            # each part alone (last: stepping without forces lets the assembly fall apart)
            c = sim._c
            fn, h = c[0], c[1]
            sim.sc[9] = 0.0
            parts = {
                "read_us": _blocks(lambda n: _loop_read(n, fn, h, c[2], c[5], c[6], sim.bs,
                                                        c[4], c[7], sim.jd.copy()), steps),
                "kernel_us": _blocks(lambda n: _loop_kernel(n, *sim._kargs), steps),
                "joints_us": _blocks(lambda n: _loop_joints(n, fn, h, c[4], sim.jd.copy()), steps),
                "apply_us": _blocks(lambda n: _loop_apply(n, fn, h, c[3], np.zeros_like(sim.wrench),
                                                          sim.bs), steps),
                "pybullet_step_us": _blocks(lambda n: _loop_step(n, fn, h), steps),
            }
            out.update({k: round(v * 1e6, 2) for k, v in parts.items()})
            out["parts_sum_us"] = round(sum(parts.values()) * 1e6, 2)
        cid = sim._cid
        sim.wrench[:] = 0.0

        def bare(n):
            for _ in range(n):
                sim.read_states()
                sim._apply_wrenches()
                _step(cid)

        bare_s = _blocks(bare, max(steps // 4, 1000))
    out.update({"step_us": round(step_s * 1e6, 2), "python_step_us": round(python_s * 1e6, 2),
                "bare_python_step_us": round(bare_s * 1e6, 2)})
    return out
