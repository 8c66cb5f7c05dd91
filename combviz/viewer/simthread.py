"""The viewer's simulation thread: the only thread that runs physics.

It owns the Simulation (one PyBullet client, used from this thread only) and drains the
:class:`~combviz.viewer.command_queue.CommandQueue` between steps.  What it computes it publishes
in :class:`Shared` (under a lock) for the GUI thread to show.

**How figures follow a change.**  A change of a design value restarts the simulation *from
rest* with the session's run settings (its duration, load ramp, steady window and time step),
exactly as ``combviz run`` computes the figures, so they never depend on the order in which
controls were moved and a run of the saved session reproduces them.  While that run goes the
scene shows it, and once the loads have ramped on and ``PROVISIONAL_AFTER_S`` more have passed,
*provisional* figures (from the last ``PROVISIONAL_CYCLES`` sampled cycles, status
"settling") appear; the *steady* figures (the exact steady-window means, wear, inspection
interval) follow at the end of the run.  A new change aborts a run in progress at the next
sample, so a burst of changes costs one run.  A change that only touches wear data
(temperatures, hardness tables, wear coefficients, service hours) re-analyses the last run
without simulating again.  After the run the simulation keeps going for the picture (at the
chosen speed); its figures stay those of the steady window.

Measured on the 2-core development machine (MS9E, 0.8 s at dt 5e-5, 70 contacts): a run
takes about 0.8-1.0 s and the wear analysis about 0.25 s, so steady figures arrive about
1.1-1.4 s after a change when a core is free (longer when other work shares the cores; each
update's time is shown).  Restarting from the settled state instead was measured and
rejected: the liner stops took ~0.5 s of simulated time to re-settle and ended on a
different, history-dependent state (the collar load of a fresh run differed by up to 100 %);
a larger time step (1e-4) changed the floating-seal velocities by 20-200 % on this model.
"""

from __future__ import annotations

import math
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from combviz.engine import kernel as K
from combviz.errors import CombvizError, InputError
from combviz.viewer import controls as ctl
from combviz.viewer import picking as pk
from combviz.viewer import results as rs
from combviz.viewer import scene as sc
from combviz.viewer import sessions as ss
from combviz.viewer import trace
from combviz.viewer.command_queue import RESTART_KINDS, Command, CommandQueue

SPEEDS = {
    "1/1000 real time": 1e-3,
    "1/200 real time": 5e-3,
    "1/50 real time": 2e-2,
    "1/10 real time": 0.1,
    "real time": 1.0,
    "as fast as it runs": math.inf,
}
DEFAULT_SPEED = "1/200 real time"
PROVISIONAL_AFTER_S = 0.15  # simulated seconds after the ramp before provisional figures
PROVISIONAL_CYCLES = 8
HISTORY_CYCLES = 8
FRAME_EVERY_S = 0.03  # wall seconds between published frames of the live animation
# and while a changed design's run computes its figures: the browser then draws at most
# app.GUI_BUSY_HZ frames a second, and each published frame (its chart history) is the
# solver's own work
RUN_FRAME_EVERY_S = 0.25


class _Abort(Exception):
    """A restarting command arrived: leave the run in progress."""


@dataclass
class Base:
    """What the controls are relative to: a loaded session (or preset) and its template."""

    label: str
    session: Any  # LoadedSession
    spec: Any  # CombustorSpec or None
    controls: list
    values: dict
    overrides: dict  # the session's own overrides (with those it takes from other sessions)


@dataclass
class Figures:
    kind: str  # "provisional" | "steady"
    summary: dict
    rows: list
    wear: Any  # WearResult or None (its maps feed the heat map)
    t_sim_s: float
    after_change_s: float | None
    note: str = ""
    version: int = 0
    cause: str = "change"  # start | change | reset | preset
    work_s: float | None = None  # CPU time of the simulation thread for these figures


@dataclass
class Shared:
    """Published by the simulation thread, read by the GUI thread (hold ``lock``)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    version: int = 0  # bumped on every publish
    layout: sc.Layout | None = None
    parts: list = field(default_factory=list)
    bodies: dict = field(default_factory=dict)  # body -> mass, principal moments, COM (picking)
    parts_version: int = 0
    frame: tuple | None = None  # (t_s, bodies (nb, 13), contacts (nc, NCO))
    frame_version: int = 0
    history: tuple | None = None  # (t (n,), load (n, nc), rubbing speed (n, nc))
    figures: Figures | None = None
    figures_version: int = 0
    baseline: Figures | None = None
    baseline_version: int = 0
    controls: list = field(default_factory=list)
    values: dict = field(default_factory=dict)
    values_version: int = 0
    base_label: str = ""
    status: dict = field(default_factory=dict)
    notices: deque = field(default_factory=lambda: deque(maxlen=50))
    notice_count: int = 0
    timings: list = field(default_factory=list)  # (what, seconds from change to figures)
    recording: str | None = None
    sessions: list = field(default_factory=list)
    sessions_version: int = 0
    paused: bool = False
    # set when new figures are published: the GUI loop shows them without waiting out its
    # frame period (combviz.viewer.app.ViewerApp._loop)
    wake: threading.Event = field(default_factory=threading.Event)


def _physics_key(design) -> dict:
    """The design without what only the wear analysis reads."""
    d = design.model_dump()
    for c in d["contacts"].values():
        c.pop("wear", None)
    for m in d["materials"].values():
        m.pop("hardness_pa", None)
        m.pop("hardness_table", None)
        m.pop("note", None)
    d["run"].pop("service_hours", None)
    for k in ("components", "meta", "name", "description"):
        d.pop(k, None)
    return d


def layout_of(world, design) -> sc.Layout:
    names, com0, rot0, slot = world.initial_frames()
    start_com, start_quat = world.start_poses()
    cts = [design.contacts[n] for n in world.contact_names]
    return sc.Layout(body_names=names, com0_m=com0, rot0=rot0,
                     start_com_m=start_com, start_quat=start_quat,
                     contact_names=tuple(world.contact_names),
                     contact_groups=tuple(c.group or n for c, n in zip(cts, world.contact_names,
                                                                         strict=True)),
                     contact_slot_a=np.array([slot[c.body_a] for c in cts], dtype=np.int64),
                     junctions=tuple(c.junction or n for c, n in zip(cts, world.contact_names,
                                                                     strict=True)))


class _Ring:
    """The last ``n`` samples (time, body states, contact outputs, accelerometers, loads)."""

    def __init__(self, n: int, nb: int, nc: int, na: int, nl: int):
        self.n = n
        self.t = np.zeros(n)
        self.bodies = np.zeros((n, nb, 13))
        self.contacts = np.zeros((n, nc, K.NCO))
        self.accel = np.zeros((n, na))
        self.loads = np.zeros((n, nl))
        self.count = 0

    def add(self, t, bodies, contacts, accel, loads) -> None:
        i = self.count % self.n
        self.t[i] = t
        self.bodies[i] = bodies
        self.contacts[i] = contacts
        self.accel[i] = accel
        self.loads[i] = loads
        self.count += 1

    def last(self, k: int) -> slice | np.ndarray:
        """Indices of the last k samples in time order."""
        k = min(k, self.count, self.n)
        start = self.count - k
        return np.arange(start, self.count) % self.n

    def clear(self) -> None:
        self.count = 0


def provisional_results(res_like: dict, design, run, dt_s: float):
    """A Results over a few sampled cycles whose window sums are those of the samples (so
    summary() and wear analysis work on it): provisional figures while a run settles."""
    from combviz.engine.sim import Results

    co = res_like["contacts"]
    nc = co.shape[1]
    acc = np.zeros((nc, K.NAC))
    fn = co[:, :, K.CO_FN]
    v = np.linalg.norm(co[:, :, K.CO_V:K.CO_V + 3], axis=2)
    s = np.linalg.norm(co[:, :, K.CO_S:K.CO_S + 3], axis=2)
    acc[:, K.AC_FN] = fn.sum(0)
    acc[:, K.AC_V] = v.sum(0)
    acc[:, K.AC_S] = s.sum(0)
    acc[:, K.AC_FNV] = (fn * v).sum(0)
    acc[:, K.AC_FNS] = (fn * s).sum(0)
    acc[:, K.AC_POW] = co[:, :, K.CO_POW].sum(0)
    acc[:, K.AC_DELTA] = co[:, :, K.CO_DELTA].sum(0)
    acc[:, K.AC_N] = len(co)
    t = res_like["t_s"]
    return Results(
        design=design, run=run, dt_s=dt_s, body_names=res_like["body_names"],
        contact_names=list(design.contacts),
        contact_groups=[c.group for c in design.contacts.values()],
        load_names=res_like["load_names"], accel_names=res_like["accel_names"], t_s=t,
        bodies=res_like["bodies"], contacts=co, accel_m_s2=res_like["accel"],
        loads=res_like["loads"],
        acc=acc, cycles=np.zeros((1, nc, K.NAC)), window_start_s=float(t[0]), t_end_s=float(t[-1]),
        cycle_s=res_like["cycle_s"], steps=int(round(float(t[-1]) / dt_s)), wall_s=0.0,
    )


class SimThread:
    """Runs the simulation of the current design, applying queued commands between steps."""

    def __init__(self, session, *, sessions_dir: Path, presets: dict[str, Path] | None = None,
                 queue: CommandQueue | None = None, record_dir: Path | None = None,
                 label: str | None = None):
        self.queue = queue or CommandQueue()
        self.shared = Shared()
        self.sessions_dir = Path(sessions_dir)
        self.record_dir = Path(record_dir) if record_dir else Path("runs") / "recordings"
        self.presets = dict(presets or {})
        self._initial = (session, label)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._main, name="combviz-sim", daemon=True)
        self.sim = None
        self.base: Base | None = None
        self.design = None
        self.values: dict = {}
        self.values_ok: dict = {}
        self._restart: str | None = None
        self._t_change: float | None = None
        self._stash: list[Command] = []
        self._paused = False
        self._steps = 0
        self._speed = SPEEDS[DEFAULT_SPEED]
        self._anchor: tuple[float, float] | None = None
        self._last_res = None
        self._last_frame_wall = 0.0
        self._recorder = None
        self._rec_ctx = None
        self._ring: _Ring | None = None
        self._cause = "start"
        self._cpu0 = time.thread_time()
        self.ready = threading.Event()  # set once the first figures are out
        self.error: str | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimThread:
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        self.queue.put(Command("stop"))
        self._thread.join(timeout_s)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def _main(self) -> None:
        try:
            session, label = self._initial
            self._set_base(self._load(session), label=label)
            self._t_change = time.perf_counter()
            self._restart = "start"
            while not self._stop.is_set():
                cmds, self._stash = self._stash + self.queue.drain(), []
                for c in cmds:
                    self._apply(c)
                if self._stop.is_set():
                    break
                if self._restart is not None:
                    self._restart_run()
                    continue
                if self.sim is None or (self._paused and not self._steps):
                    self.queue.wait(0.05)
                    continue
                self._live_tick()
        except Exception:  # the thread must report, not die silently
            self.error = traceback.format_exc()
            last = self.error.strip().splitlines()[-1]
            self._notice("error", f"the simulation thread stopped: {last}")
            self._status(mode="error", message="simulation thread stopped (see the terminal)")
            print(self.error, flush=True)
        finally:
            self._stop_recording(quiet=True)
            if self.sim is not None:
                self.sim.close()
                self.sim = None
            self.ready.set()

    # ------------------------------------------------------------------ publishing
    def _notice(self, level: str, text: str) -> None:
        with self.shared.lock:
            self.shared.notices.append((level, text))
            self.shared.notice_count += 1
            self.shared.version += 1

    def _stop_on_error(self, exc: Exception) -> None:
        """A run that failed (diverged, bad input): say so and pause until the next change."""
        self._notice("error", str(exc))
        self._status(mode="error", message=str(exc))
        self._paused = True
        with self.shared.lock:
            self.shared.paused = True

    def _status(self, **kw) -> None:
        with self.shared.lock:
            self.shared.status = {**self.shared.status, **kw}
            self.shared.version += 1

    def _publish_values(self) -> None:
        with self.shared.lock:
            self.shared.values = dict(self.values)
            self.shared.values_version += 1
            self.shared.version += 1

    # ------------------------------------------------------------------ sessions and bases
    def _load(self, session):
        from combviz.design.load import load_session

        if isinstance(session, str | Path):
            return load_session(session)
        return session

    def _set_base(self, loaded, *, label: str | None = None) -> None:
        from combviz.combustor.spec import CombustorSpec
        from combviz.wear.hardness import available_tables

        spec = None
        if loaded.raw_design.get("template") == "combustor":
            spec = CombustorSpec.model_validate(loaded.raw_design)
        try:
            tables = tuple(available_tables())
        except Exception:  # no tables: no coating choice
            tables = ()
        controls = ctl.controls_for(spec, hardness_tables=tables)
        values = ctl.initial_values(controls, spec) if spec is not None else {}
        self.base = Base(label or loaded.name, loaded, spec, controls, values,
                         ss.session_overrides(loaded))
        self.design = loaded.design
        self.values = dict(values)
        self.values_ok = dict(values)
        with self.shared.lock:
            self.shared.controls = list(controls)
            self.shared.base_label = self.base.label
            self.shared.sessions = ss.list_sessions(self.sessions_dir)
            self.shared.sessions_version += 1
        self._publish_values()

    # ------------------------------------------------------------------ commands
    def _apply(self, c: Command) -> None:
        k = c.kind
        if k == "set":
            key, value = c.value
            control = next((x for x in self.base.controls if x.key == key), None)
            if control is None:
                return
            try:
                self.values[key] = ctl.validate(control, value)
            except ctl.ControlError as exc:
                self._notice("error", str(exc))
                self._publish_values()
                return
            self._restart = self._restart or "change"
            self._t_change = c.t_wall
        elif k == "reset":
            self._restart = "reset"
            self._t_change = c.t_wall
        elif k in ("preset", "load_session"):
            try:
                if k == "preset":
                    path = self.presets[c.value]
                    label = c.value
                else:
                    path = ss.session_path(self.sessions_dir, c.value)
                    label = f"session {c.value}"
                    if not path.exists():
                        raise InputError("no such session", file=str(path))
                self._set_base(self._load(path), label=label)
            except (CombvizError, KeyError) as exc:
                self._notice("error", f"cannot load {c.value}: {exc}")
                return
            self._restart = "preset"
            self._t_change = c.t_wall
        elif k == "play":
            self._paused = False
            self._anchor = None
            with self.shared.lock:
                self.shared.paused = False
        elif k == "pause":
            self._paused = True
            with self.shared.lock:
                self.shared.paused = True
        elif k == "step":
            if self._paused:
                self._steps += int(c.value or 1)
        elif k == "speed":
            self._speed = SPEEDS.get(c.value, self._speed)
            self._anchor = None
        elif k == "pin":
            with self.shared.lock:
                self.shared.baseline = self.shared.figures if c.value else None
                self.shared.baseline_version += 1
                self.shared.version += 1
        elif k == "save_session":
            name, overwrite = c.value
            self._save_session(name, overwrite=overwrite)
        elif k == "record":
            if c.value:
                self._start_recording()
            else:
                self._stop_recording()

    def overrides(self) -> dict:
        """The viewer's overrides of the base session's template (SI, by key path)."""
        b = self.base
        if b is None or b.spec is None:
            return {}
        return ctl.design_overrides(b.controls, self.values, b.spec)

    def _design_for(self, values: dict):
        """(design, template spec) of the base session with ``values``; InputError if invalid."""
        from combviz.combustor.spec import CombustorSpec
        from combviz.design.load import load_design_dict

        b = self.base
        if b.spec is None:
            return b.session.design, None
        over = ctl.design_overrides(b.controls, values, b.spec)
        if not over:
            return b.session.design, b.spec
        raw = ctl.apply_overrides(b.session.raw_design, over)
        design = load_design_dict(raw, file=b.session.design_path)
        return design, CombustorSpec.model_validate(raw)

    def _save_session(self, name: str, *, overwrite: bool) -> None:
        b = self.base
        try:
            loaded = b.session
            design = ss.design_reference(loaded.design_path, self.sessions_dir)
            over = ss.merged_overrides(b.overrides, self.overrides())
            text = ss.session_text(
                name=ss.check_name(name), design=design, overrides=over,
                run=dict(loaded.session.run),
                description=f"saved from combviz serve (from {b.label})",
                note=f"Saved by `combviz serve` from {b.label}")
            p = ss.save_session(self.sessions_dir, name, text, overwrite=overwrite)
        except (CombvizError, OSError) as exc:
            self._notice("error", f"not saved: {exc}")
            return
        self._notice("info", f"saved {p}")
        with self.shared.lock:
            self.shared.sessions = ss.list_sessions(self.sessions_dir)
            self.shared.sessions_version += 1

    # ------------------------------------------------------------------ recording
    def _start_recording(self) -> None:
        if self._recorder is not None or self.sim is None:
            return
        try:
            from combviz.record import Recorder
        except ImportError as exc:
            self._notice("error", f"recording is not available ({exc})")
            self._status(recording=None)
            return
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.record_dir / f"{ss.check_name(self.base.session.name)}-{stamp}.rrd"
        try:
            rec = Recorder.for_simulation(path, self.sim, raw_design=self.base.session.raw_design)
            ctx = rec.attach(self.sim)
            ctx.__enter__()
        except Exception as exc:
            self._notice("error", f"cannot record: {exc}")
            return
        self._recorder, self._rec_ctx = rec, ctx
        with self.shared.lock:
            self.shared.recording = str(path)
        self._notice("info", f"recording to {path}")

    def _stop_recording(self, *, quiet: bool = False, why: str = "") -> None:
        rec, ctx = self._recorder, self._rec_ctx
        if rec is None:
            return
        self._recorder = self._rec_ctx = None
        try:
            ctx.__exit__(None, None, None)
            fig = self.shared.figures
            if fig is not None and fig.kind == "steady" and self._last_res is not None:
                info = rec.close(results=self._last_res, wear=fig.wear, summary=fig.summary)
            else:
                info = rec.close()
            msg = f"recording saved: {rec.path} ({info['samples']} samples){why}"
        except Exception as exc:
            try:
                rec.abort()
            except Exception:
                pass
            msg = f"recording closed early: {rec.path} ({exc})"
        with self.shared.lock:
            self.shared.recording = None
        if not quiet:
            self._notice("info", msg)

    # ------------------------------------------------------------------ runs
    def _new_sim(self, design, spec):
        from combviz.engine.sim import Simulation

        b = self.base
        old = self.sim
        self._stop_recording(why=" (the simulation restarted)")
        self.sim = None
        if old is not None:
            old.close()
        sim = Simulation(design, dt_s=design.run.dt_s, design_file=str(b.session.design_path))
        self.sim = sim
        layout = layout_of(sim.world, design)
        parts = sc.combustor_parts(spec, design) if spec is not None else sc.generic_parts(design)
        na, nl = len(sim.aout), len(sim.lv)
        self._every = self._sample_every(design, sim.dt_s)
        per_cycle = max(1, int(round(self._cycle_s(design) / (self._every * sim.dt_s))))
        self._ring = _Ring(max(PROVISIONAL_CYCLES, HISTORY_CYCLES) * per_cycle + 1, sim.nb,
                           len(layout.contact_names), na, nl)
        self._per_cycle = per_cycle
        with self.shared.lock:
            old = self.shared.layout
            changed = (old is None or old.body_names != layout.body_names
                       or old.contact_names != layout.contact_names
                       or not _same_parts(self.shared.parts, parts))
            self.shared.layout = layout
            self.shared.bodies = pk.body_info(design)
            if changed:
                self.shared.parts = parts
                self.shared.parts_version += 1
            self.shared.version += 1
        return sim

    @staticmethod
    def _cycle_s(design) -> float:
        from combviz.engine.sim import design_cycle_s

        return design_cycle_s(design) or 0.01

    @staticmethod
    def _sample_every(design, dt_s: float) -> int:
        from combviz.engine.sim import _default_sample_rate

        rate = design.run.sample_rate_hz or _default_sample_rate(design, dt_s)
        return max(1, int(round(1.0 / (rate * dt_s))))

    def _restart_run(self) -> None:
        kind, self._restart = self._restart, None
        t_change = self._t_change or time.perf_counter()
        self._cpu0 = time.thread_time()
        trace.event("restart", kind=kind)
        try:
            design, spec = self._design_for(self.values)
        except (CombvizError, ValueError) as exc:
            self._reject(exc)
            return
        trace.event("installed")
        if (kind == "change" and self._last_res is not None and self.design is not None
                and _physics_key(design) == _physics_key(self.design)):
            # wear data only: analyse the last run again
            self.design = design
            self.values_ok = dict(self.values)
            res = replace(self._last_res, design=design, run=design.run)
            self._last_res = res
            self._cause = kind
            t_run = time.perf_counter()
            self._status(mode="analysing", run_started_s=t_run, message="")
            self._publish_figures(res, "steady", t_change, note="wear re-analysed (no new run)")
            self._status(mode="live", run_wall_s=time.perf_counter() - t_run, run_kind="analysis",
                         run_simulated_s=0.0)
            return
        self._anchor = None
        try:
            sim = self._new_sim(design, spec)
        except (CombvizError, ValueError) as exc:
            self._reject(exc)
            return
        trace.event("sim_built")
        self.design = design
        self.values_ok = dict(self.values)
        self._last_res = None  # until this run completes
        run = design.run
        self._run_t0 = time.perf_counter()
        self._provisional_done = False
        self._t_run_change = t_change
        self._cause = kind
        # the progress of a run: simulated time over the run's duration, from the wall clock
        # of its start (perf_counter, read by the GUI thread in this process)
        self._status(mode="settling", t_s=0.0, duration_s=run.duration_s, ramp_s=run.ramp_s,
                     window_s=run.duration_s - _window_start(run), message="",
                     run_started_s=self._run_t0, run_wall_s=None)
        try:
            res = sim.run(run, on_sample=self._on_sample)
        except _Abort:
            return
        except CombvizError as exc:
            self._stop_on_error(exc)
            return
        self._last_res = res
        self._publish_figures(res, "steady", t_change)
        self._status(mode="live", t_s=sim.t, run_wall_s=time.perf_counter() - self._run_t0,
                     run_kind="run", run_simulated_s=float(res.t_end_s))
        self.ready.set()

    def _reject(self, exc: Exception) -> None:
        msg = str(exc)
        self._notice("error", f"change not applied: {msg}")
        self.values = dict(self.values_ok)
        self._publish_values()

    def _publish_figures(self, res, kind: str, t_change: float | None, *, note: str = "") -> None:
        from combviz.outputs import summary, wear_result

        wear = wear_result(res)
        summ = summary(res, session_name=self.base.session.name,
                       design_file=str(self.base.session.design_path), wear=wear)
        after = time.perf_counter() - t_change if t_change is not None else None
        fig = Figures(kind, summ, rs.group_rows(summ), wear, float(res.t_end_s), after, note,
                      cause=self._cause, work_s=time.thread_time() - self._cpu0)
        with self.shared.lock:
            self.shared.figures_version += 1
            fig.version = self.shared.figures_version
            self.shared.figures = fig
            if after is not None:
                self.shared.timings.append((self._cause, kind, after, fig.work_s))
                del self.shared.timings[:-200]
            self.shared.version += 1
        self.shared.wake.set()
        trace.event("published", kind=kind, version=fig.version)

    def _on_sample(self, sim, k: int) -> None:
        """Called by Simulation.run at every sample: record, publish, check the queue."""
        self._sample(sim, every_s=RUN_FRAME_EVERY_S)
        if len(self.queue):
            cmds = self.queue.drain()
            restart = [c for c in cmds if c.kind in RESTART_KINDS or c.kind == "stop"]
            for c in cmds:
                if c not in restart:
                    self._apply(c)
            if restart or self._stop.is_set():
                self._stash = restart
                raise _Abort
        run = sim.design.run
        if not self._provisional_done and sim.t >= run.ramp_s + PROVISIONAL_AFTER_S \
                and sim.t < _window_start(run) + 0.5 * (run.duration_s - _window_start(run)):
            self._provisional_done = True
            self._provisional(sim)

    def _sample(self, sim, every_s: float = FRAME_EVERY_S) -> None:
        t = sim.t - sim.dt_s  # the forces just computed belong to the state before the step
        ring = self._ring
        ring.add(t, sim.bs, sim.co, sim.aout, sim.lv)
        now = time.perf_counter()
        if now - self._last_frame_wall >= every_s or self._paused:
            self._last_frame_wall = now
            self._publish_frame(sim, t)

    def _publish_frame(self, sim, t: float) -> None:
        ring = self._ring
        idx = ring.last(HISTORY_CYCLES * self._per_cycle)
        co = ring.contacts[idx]
        hist = (ring.t[idx].copy(), co[:, :, K.CO_FN].copy(),
                np.linalg.norm(co[:, :, K.CO_V:K.CO_V + 3], axis=2))
        with self.shared.lock:
            self.shared.frame = (t, sim.bs.copy(), sim.co.copy())
            self.shared.frame_version += 1
            self.shared.history = hist
            st = self.shared.status
            self.shared.status = {**st, "t_s": t}
            self.shared.version += 1

    def _provisional(self, sim) -> None:
        ring = self._ring
        idx = ring.last(PROVISIONAL_CYCLES * self._per_cycle)
        if len(idx) < 2:
            return
        w = sim.world
        data = {"t_s": ring.t[idx].copy(), "bodies": ring.bodies[idx].copy(),
                "contacts": ring.contacts[idx].copy(), "accel": ring.accel[idx].copy(),
                "loads": ring.loads[idx].copy(), "body_names": [b.name for b in w.bodies],
                "load_names": w.load_names, "accel_names": w.accel_names,
                "cycle_s": self._cycle_s(sim.design)}
        res = provisional_results(data, sim.design, sim.design.run, sim.dt_s)
        n_cyc = len(idx) / self._per_cycle
        self._publish_figures(res, "provisional", self._t_run_change,
                              note=f"from the last {n_cyc:.0f} sampled cycles at "
                                   f"t = {sim.t:.2f} s, before the steady window")

    # ------------------------------------------------------------------ live stepping
    def _live_tick(self) -> None:
        sim = self.sim
        a = sim.world.arrays
        every = self._every
        if self._paused:
            n_steps = every * self._steps
            self._steps = 0
        else:
            now = time.perf_counter()
            if self._anchor is None:
                self._anchor = (now, sim.t)
            w0, t0 = self._anchor
            if math.isinf(self._speed):
                target = sim.t + 200 * sim.dt_s
            else:
                target = t0 + self._speed * (now - w0)
                if target - sim.t > 0.05:  # fell behind: catch up no further than this
                    self._anchor = (now, sim.t)
                    target = sim.t + 0.05
            n_steps = int((target - sim.t) / sim.dt_s)
            if n_steps <= 0:
                wait = (sim.t + sim.dt_s - target) / self._speed if self._speed > 0 else 0.05
                self.queue.wait(min(0.02, max(0.001, wait)))
                return
        try:
            for _ in range(n_steps):
                sim.step()
                if (sim.step_index - 1) % every == 0:
                    K.body_frame_points(sim.bs, sim.rot, a["b0"], a["ci"], sim.co)
                    self._sample(sim)
                if len(self.queue):
                    break
        except CombvizError as exc:
            self._stop_on_error(exc)
            return
        if self._paused:
            self._publish_frame(sim, sim.t - sim.dt_s)
        self._status(mode="live", t_s=sim.t)

    # ------------------------------------------------------------------ for tests and the CLI
    def wait_figures(self, *, kind: str = "steady", after_version: int = 0,
                     timeout_s: float = 60.0) -> Figures | None:
        t_end = time.perf_counter() + timeout_s
        while time.perf_counter() < t_end:
            with self.shared.lock:
                f = self.shared.figures
            if f is not None and f.kind == kind and f.version > after_version:
                return f
            if not self.alive:
                return None
            time.sleep(0.02)
        return None


def _window_start(run) -> float:
    window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
    return run.duration_s - window


def _same_parts(a: list, b: list) -> bool:
    if len(a) != len(b):
        return False
    for p, q in zip(a, b, strict=True):
        if (p.name, p.body, p.color, p.opacity) != (q.name, q.body, q.color, q.opacity):
            return False
        if p.vertices.shape != q.vertices.shape or not np.allclose(p.vertices, q.vertices,
                                                                   atol=1e-9):
            return False
    return True


__all__ = ["SPEEDS", "Base", "Figures", "Shared", "SimThread"]
