"""Record a run to a rerun .rrd file: one explicit ``rerun.RecordingStream`` per recording;
samples are buffered in blocks and sent as columns, streamed to the file.  At close the file
is rewritten with the default blueprint first (one blueprint, ahead of the data, so that a
viewer lays out only its views and never builds views of its own for the entities as they
stream in) and the data behind it, its chunks compacted (fewer, larger chunks: a viewer
ingests them one at a time).

What a recording holds (timeline ``sim_time``, a duration in seconds):

* ``world/<body>`` the body's pose with its motion since t = 0 magnified
  (``magnification``, stored in the ``combviz`` property), ``world/<body>/geometry/*`` its
  meshes (static, assembly frame), ``world/<body>/forces/<family>`` the contact forces on it as
  arrows (``force_scale_m_per_n``), ``world/<body>/wear/<surface>`` each wear map's surface mesh
  (geometry static, per-vertex colours on the timeline) with its numeric depth (``depth``
  component, and a labelled ``peak`` point);
* ``contacts/<family>/<contact>`` four scalars per contact: normal load N, rubbing and slip
  speed mm/s, L·V W (one entity per contact; ``contacts/hula/finger_01`` ...);
* ``wear/<family>/<contact>`` the contact's wear depth (mm, at the service hours, from the
  deposits so far); ``accelerometers/<body>``; ``bodies/<body>/displacement_um`` (COM, true);
* recording properties: ``combviz`` (recording settings), ``settings`` and ``summary`` of the
  run, ``group_<name>`` per contact group.

Use it from a run loop (``with rec.attach(sim): sim.run(...)``) or on demand
(``rec.log_sample(t, bodies, contacts, accel)`` after the steps a viewer chooses), then
``rec.close(results=..., wear=..., summary=...)``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import time
import uuid
from pathlib import Path

import numpy as np

from combviz.engine import kernel as K
from combviz.errors import InputError
from combviz.record import convert as cv
from combviz.record import meshes as mh
from combviz.record.wear_track import WearTrack

TIMELINE = "sim_time"
DEFAULT_MAGNIFICATION = 1000.0
DEFAULT_FORCE_SCALE_M_PER_N = 2e-4
FAMILY_COLORS = [(230, 80, 60, 255), (60, 130, 230, 255), (40, 170, 90, 255),
                 (200, 120, 30, 255), (150, 70, 200, 255), (20, 160, 170, 255)]


@contextlib.contextmanager
def _sigint_deferred():
    """Hold Ctrl-C (SIGINT) back while a block is being sent, so an interruption never leaves
    half a block in the file; it is delivered right after."""
    can = (hasattr(signal, "pthread_sigmask")
           and threading.current_thread() is threading.main_thread())
    if not can:
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class Recorder:
    """A rerun recording of one run (or of what a viewer chooses to record)."""

    def __init__(
        self,
        path: str | Path,
        design,
        layout: cv.Layout,
        *,
        dt_s: float,
        raw_design: dict | None = None,
        rate_hz: float | None = None,
        per_cycle: bool | None = None,
        magnification: float = DEFAULT_MAGNIFICATION,  # of the 3D motion (stored as a property)
        force_scale_m_per_n: float = DEFAULT_FORCE_SCALE_M_PER_N,
        window_start_s: float | None = None,
        wear_frame_s: float | None = None,
        wear_mesh_stride: int = 3,
        wear_frames: int = 12,
        block_samples: int = 1024,
        application_id: str = "combviz",
        recording_name: str | None = None,
        properties: dict | None = None,
    ):
        t0 = time.perf_counter()
        import rerun as rr

        self._rr = rr
        self.path = Path(path)
        self.design = design
        self.layout = layout
        self.dt_s = float(dt_s)
        if rate_hz is not None and not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise InputError("the recording rate must be a positive number of Hz",
                             key="--record-rate", value=rate_hz)
        run = design.run
        # per cycle (the default without a rate): the contacts' series, the poses and the
        # forces are logged as one mean per load cycle of the samples the run itself takes
        # (timeseries.npz's steps); with a rate, every sample at that rate
        self.per_cycle = (rate_hz is None) if per_cycle is None else bool(per_cycle)
        self.cycle_origin_s, self.cycle_s = cv.cycle_grid(run, design)
        if self.per_cycle:
            self.stride = cv.run_sample_stride(run, design, self.dt_s)
            self.rate_hz = 1.0 / (self.stride * self.dt_s)
        else:
            self.rate_hz = float(rate_hz) if rate_hz else cv.default_rate_hz(design)
            self.stride = cv.stride_steps(self.rate_hz, self.dt_s)
        self.sample_dt_s = self.stride * self.dt_s
        if not (magnification > 0 and math.isfinite(magnification)):
            raise InputError("the magnification must be a positive number", key="--magnification",
                             value=magnification)
        self.magnification = float(magnification)
        self.force_scale = float(force_scale_m_per_n)
        self.window_start_s = cv.window_start_s(run) if window_start_s is None else window_start_s
        # wear deposits are binned per cycle of the run's cycle grid (a frame per cycle) and
        # shown per block of the steady check (close); given a frame length, per frame of it
        # from the window's start, as before
        self.wear_blocks = wear_frame_s is None
        if wear_frame_s is None:
            wear_origin_s, wear_frame_s = self.cycle_origin_s, self.cycle_s
        else:
            wear_origin_s = self.window_start_s
        self.wear_frame_s = float(wear_frame_s)
        self.wear_snapshots = 0  # wear frames logged (close)
        self.wear_mesh_stride = int(wear_mesh_stride)
        self.block = int(block_samples)
        self.samples = 0
        self.closed = False
        self.record_s = 0.0  # time spent recording (buffering, sending, closing)
        self.close_s = 0.0
        self.paths = cv.contact_paths(layout)
        self.families = cv.contact_families(layout)
        nb, nc, na = layout.nb, len(layout.contact_names), len(layout.accel_names)
        self._t = np.zeros(self.block)
        self._bodies = np.zeros((self.block, nb, 13))
        self._contacts = np.zeros((self.block, nc, K.NCO))
        self._accel = np.zeros((self.block, na))
        self._n = 0
        # per contact and quantity: the smallest and largest sample of the steady window (the
        # blueprint's y-ranges: the start-up spike left out)
        self.steady_range = np.tile([np.inf, -np.inf], (nc, len(cv.QUANTITIES), 1))
        self.wear_legend: dict | None = None  # the wear-map colour scale shown (blueprint)
        self._origins_sent = False
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.wear = WearTrack(design, layout, window_start_s=wear_origin_s,
                              frame_s=self.wear_frame_s)
        # per-cycle mode: the cycle being averaged (carried over blocks), the rows sent
        self._cyc: dict | None = None
        self._pending: list[tuple] = []  # cycle rows not sent yet
        self._cyc_rows_t: list[np.ndarray] = []
        self._cyc_rows_scal: list[np.ndarray] = []
        self.rows = 0  # rows per contact series logged
        # arrow groups: (body slot, family) -> contact indices
        self._arrow_groups: dict[tuple[int, str], list[int]] = {}
        slots_a = layout.contact_body_a.tolist()
        for i, (slot, fam) in enumerate(zip(slots_a, self.families, strict=True)):
            self._arrow_groups.setdefault((slot, fam), []).append(i)

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.application_id = application_id
        self.rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
        self.rec.save(self.path)  # streamed (a run killed mid-way leaves what was sent)
        if recording_name:
            self.rec.send_recording_name(recording_name)
        self._static(raw_design, properties or {})
        self.init_s = time.perf_counter() - t0  # importing rerun and trimesh, static content
        self.record_s += self.init_s

    @classmethod
    def for_simulation(cls, path, sim, *, raw_design: dict | None = None, **kw) -> Recorder:
        """A recorder for an engine Simulation (its world's bodies, contacts, time step)."""
        layout = cv.Layout.from_world(sim.world, sim.design)
        return cls(path, sim.design, layout, dt_s=sim.dt_s, raw_design=raw_design, **kw)

    # ------------------------------------------------------------------ static content
    def _entity_body(self, slot: int) -> str:
        return f"world/{cv.path_part(self.layout.slot_name(slot))}"

    def _static(self, raw_design, properties: dict) -> None:
        rr, rec, lay = self._rr, self.rec, self.layout
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.bounds_m = None  # of the assembly's meshes at t = 0 (the blueprint's camera)
        for m in mh.body_meshes(self.design, raw_design):
            lo, hi = m.vertices.min(0), m.vertices.max(0)
            if self.bounds_m is not None:
                lo, hi = np.minimum(lo, self.bounds_m[0]), np.maximum(hi, self.bounds_m[1])
            self.bounds_m = (lo, hi)
            rec.log(f"world/{cv.path_part(m.body)}/geometry/{m.name}",
                    rr.Mesh3D(vertex_positions=m.vertices, triangle_indices=m.faces,
                              vertex_normals=m.normals, albedo_factor=m.color,
                              face_rendering=rr.components.MeshFaceRendering.DoubleSided),
                    static=True)
        table = {}
        for k, (path, name) in enumerate(zip(self.paths, lay.contact_names, strict=True)):
            ct = self.design.contacts[name]
            rec.log(path, rr.SeriesLines(names=[f"{name} {q}" for q in cv.QUANTITY_LABELS]),
                    static=True)
            table[name] = {"entity": path, "group": ct.group, "family": self.families[k],
                           "type": ct.type, "body_a": ct.body_a, "body_b": ct.body_b}
        fams = sorted(set(self.families))
        for (slot, fam), idx in self._arrow_groups.items():
            color = FAMILY_COLORS[fams.index(fam) % len(FAMILY_COLORS)]
            rec.log(f"{self._entity_body(slot)}/forces/{fam}",
                    rr.Arrows3D.from_fields(colors=[color] * len(idx), radii=[0.0015] * len(idx),
                                            labels=[lay.contact_names[i] for i in idx],
                                            show_labels=False), static=True)
        if lay.accel_names:
            rec.log("accelerometers", rr.SeriesLines(names=[f"{a} m/s²" for a in lay.accel_names]),
                    static=True)
        rec.log("bodies/displacement_um",
                rr.SeriesLines(names=[f"{b} {a} µm" for b in lay.body_names for a in "xyz"]),
                static=True)
        # wear surfaces: geometry static, colours later on the timeline
        self._wear_meshes: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}
        for key, surf in self.wear.surfaces.items():
            body = self.wear.map_body[key]
            ent = f"world/{cv.path_part(body)}/wear/{cv.path_part(key)}"
            data, iu, iv = mh.wear_surface_mesh(surf, stride=self.wear_mesh_stride)
            rec.log(ent, rr.Mesh3D(vertex_positions=data.vertices, triangle_indices=data.faces,
                                   face_rendering=rr.components.MeshFaceRendering.DoubleSided),
                    static=True)
            self._wear_meshes[key] = (ent, iu, iv)
        # family -> tracked contacts with a depth model
        self._wear_groups: dict[str, list[int]] = {}
        for j, tr in enumerate(self.wear.tracked):
            if tr.component is not None:
                self._wear_groups.setdefault(self.families[tr.index], []).append(j)
        for fam, js in self._wear_groups.items():
            rec.log(f"wear/{fam}", rr.SeriesLines(
                names=[f"{self.wear.tracked[j].name} wear depth mm" for j in js]), static=True)
        props = {
            "application": "combviz",
            "timeline": TIMELINE,
            "magnification": self.magnification,
            "magnification_note": ("the 3D view shows each body's displacement and rotation "
                                   "since t = 0 multiplied by this factor; scalar series are true"),
            "force_scale_m_per_n": self.force_scale,
            "record_mode": "per_cycle" if self.per_cycle else "full_rate",
            "record_mode_note": ("contacts, poses, forces and displacements: one mean per load "
                                 "cycle (sim_time at the cycle's middle) of the samples at "
                                 "record_rate_hz; accelerometers every sample"
                                 if self.per_cycle else "every sample at record_rate_hz"),
            "cycle_s": self.cycle_s,
            "cycle_origin_s": self.cycle_origin_s,
            "record_rate_hz": 1.0 / self.sample_dt_s,
            "record_rate_requested_hz": self.rate_hz,
            "record_stride_steps": self.stride,
            "dt_s": self.dt_s,
            "wear_frame_s": self.wear_frame_s,
            "wear_mesh_stride": self.wear_mesh_stride,
            "window_start_s": self.window_start_s,
            "quantities": ",".join(cv.QUANTITIES),
            "quantity_labels": ",".join(cv.QUANTITY_LABELS),
            **properties,
        }
        self._property("combviz", props)
        self._property("contacts", {"table_json": table})

    def _property(self, name: str, values: dict) -> None:
        clean = {}
        for k, v in values.items():
            if v is None:
                continue
            if isinstance(v, bool | int | float | str):
                clean[cv.path_part(str(k))] = v
            elif isinstance(v, np.generic):
                clean[cv.path_part(str(k))] = v.item()
            else:
                clean[cv.path_part(str(k))] = json.dumps(v, default=str)
        if clean:
            self.rec.send_property(cv.path_part(name), self._rr.AnyValues(**clean))

    # ------------------------------------------------------------------ samples
    def log_sample(self, t_s: float, bodies: np.ndarray, contacts: np.ndarray,
                   accel_m_s2: np.ndarray | None = None) -> None:
        """Buffer one sample: body states (nb, 13), kernel contact outputs (nc, NCO),
        accelerometers (na,) at simulated time ``t_s``.  Sent in blocks."""
        if self.closed:
            raise RuntimeError("the recording is closed")
        t0 = time.perf_counter()
        n = self._n
        self._t[n] = t_s
        self._bodies[n] = bodies
        self._contacts[n] = contacts
        if accel_m_s2 is not None and self._accel.shape[1]:
            self._accel[n] = accel_m_s2
        self._n = n + 1  # last: an interruption above leaves the sample out, whole
        if self.t_first is None:
            self.t_first = float(t_s)
        self.t_last = float(t_s)
        self.samples += 1
        if self._n == self.block:
            self.flush()
        self.record_s += time.perf_counter() - t0

    @contextlib.contextmanager
    def attach(self, sim):
        """Record ``sim`` every ``stride`` steps while the block runs (for example around
        ``sim.run(...)``).  Simulation.run reports samples only at the run's own sampling
        stride (``on_sample``), so the recorder taps the steps: it registers a tap that the
        compiled run loop calls every ``stride`` steps, and wraps this instance's ``step``
        for callers that step by hand; both are undone on exit."""
        step = sim.step
        every = self.stride
        log = self.log_sample

        def tap():
            # like Results: the forces just computed belong to the state before the step
            log(sim.t - sim.dt_s, sim.bs, sim.co, sim.aout)

        def recorded_step():
            step()
            if (sim.step_index - 1) % every == 0:
                tap()

        # the compiled run loop calls the taps; direct callers of step() get the wrapper
        entry = (every, tap)
        sim.taps.append(entry)
        sim.step = recorded_step
        try:
            yield self
        finally:
            del sim.step
            sim.taps.remove(entry)

    def flush(self, *, final: bool = False) -> None:
        """Send the buffered samples as columns (per cycle: the cycles completed so far, all
        of them when ``final``)."""
        n = self._n
        if n == 0 and not (final and self._cyc is not None):
            return
        with _sigint_deferred():
            self._send_block(n, final=final)
            self._n = 0

    def _cycle_means(self, t, scal, bodies, force, *, final: bool):
        """The means of the cycles completed by this block of samples (and the one carried
        over from the block before): (row times at each cycle's middle, scalars (m, nc, 4),
        body states (m, nb, 13), forces on a (m, nc, 3)).  The cycle still running is carried
        to the next block (sent when ``final``)."""
        rows: list[dict] = []
        if len(t):
            k = cv.cycle_index(t, self.cycle_origin_s, self.cycle_s)
            cuts = np.flatnonzero(np.diff(k)) + 1
            for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(t)], strict=True):
                c = int(k[a])
                acc = self._cyc
                if acc is not None and acc["k"] != c:
                    rows.append(acc)
                    acc = None
                if acc is None:
                    acc = {"k": c, "n": 0, "scal": 0.0, "bodies": 0.0, "force": 0.0,
                           "qref": bodies[a, :, 3:7].copy(), "t_last": 0.0}
                st = bodies[a:b].copy()
                # quaternions on the first one's side before averaging (q and -q: one rotation)
                sign = np.where(np.sum(st[:, :, 3:7] * acc["qref"], axis=-1) < 0, -1.0, 1.0)
                st[:, :, 3:7] *= sign[..., None]
                acc["n"] += b - a
                acc["scal"] = acc["scal"] + scal[a:b].sum(axis=0)
                acc["bodies"] = acc["bodies"] + st.sum(axis=0)
                acc["force"] = acc["force"] + force[a:b].sum(axis=0)
                acc["t_last"] = float(t[b - 1])
                self._cyc = acc
        if final and self._cyc is not None:
            rows.append(self._cyc)
            self._cyc = None
        if not rows:
            return None
        m = np.array([r["n"] for r in rows], float)
        tm = np.array([min(self.cycle_origin_s + (r["k"] + 0.5) * self.cycle_s, r["t_last"])
                       for r in rows])
        sc = np.stack([r["scal"] for r in rows]) / m[:, None, None]
        bs = np.stack([r["bodies"] for r in rows]) / m[:, None, None]
        qn = np.linalg.norm(bs[:, :, 3:7], axis=-1, keepdims=True)
        bs[:, :, 3:7] /= np.where(qn > 0, qn, 1.0)
        fo = np.stack([r["force"] for r in rows]) / m[:, None, None]
        return tm, sc, bs, fo

    def _send_block(self, n: int, *, final: bool = False) -> None:
        rr, rec, lay = self._rr, self.rec, self.layout
        t = self._t[:n].copy()
        bodies = self._bodies[:n]
        contacts = self._contacts[:n]
        if n and not self._origins_sent:
            self._send_origins(contacts[0], bodies[0])
        na = self._accel.shape[1]
        if na and n:  # every sample, in either mode (combviz correlate reads them back)
            rec.send_columns("accelerometers", indexes=[rr.TimeColumn(TIMELINE, duration=t)],
                             columns=rr.Scalars.columns(scalars=self._accel[:n].ravel()
                                                        ).partition(np.full(n, na)))
        if n:
            self.wear.add(t, bodies, contacts, self.sample_dt_s)
        scal = cv.contact_scalars(contacts)
        force = cv.contact_force_on_a(contacts)
        if self.per_cycle:
            got = self._cycle_means(t, scal, bodies, force, final=final)
            if got is not None:
                self._cyc_rows_t.append(got[0])
                self._cyc_rows_scal.append(got[1])
                self._pending.append(got)
            # the rows go out in few chunks (a viewer ingests a chunk per entity at a time)
            if self._pending and (final or sum(len(g[0]) for g in self._pending) >= 512):
                rows = [np.concatenate(x) for x in zip(*self._pending, strict=True)]
                self._pending = []
                self._send_rows(*rows)
            return
        self._send_rows(t, scal, bodies, force)

    def _send_origins(self, contacts0: np.ndarray, bodies0: np.ndarray) -> None:
        """The force arrows' origins: static, at the contact points of the first sample."""
        rr, lay = self._rr, self.layout
        pts = cv.to_body_points(contacts0[:, K.CO_P:K.CO_P + 3], lay.contact_body_a, bodies0, lay)
        for (slot, fam), idx in self._arrow_groups.items():
            self.rec.log(f"{self._entity_body(slot)}/forces/{fam}",
                         rr.Arrows3D.from_fields(origins=pts[idx].astype(np.float32)),
                         static=True)
        self._origins_sent = True

    def _send_rows(self, t: np.ndarray, scal: np.ndarray, bodies: np.ndarray,
                   force: np.ndarray) -> None:
        """Rows at times t: contact scalars (n, nc, 4), body states (n, nb, 13), contact
        forces on body a (n, nc, 3), world frame."""
        rr, rec, lay = self._rr, self.rec, self.layout
        n = len(t)
        self.rows += n
        times = [rr.TimeColumn(TIMELINE, duration=t)]
        steady = t >= self.window_start_s - 1e-12
        if steady.any():
            r = self.steady_range
            r[:, :, 0] = np.minimum(r[:, :, 0], scal[steady].min(axis=0))
            r[:, :, 1] = np.maximum(r[:, :, 1], scal[steady].max(axis=0))
        four = np.full(n, 4)
        for i, path in enumerate(self.paths):
            rec.send_columns(path, indexes=times,
                             columns=rr.Scalars.columns(scalars=scal[:, i].ravel()).partition(four))
        # body poses (magnified) and true COM displacement
        q, tr = cv.magnified_poses(bodies, lay, self.magnification)
        for slot in range(1, lay.nb):
            name = cv.path_part(lay.slot_name(slot))
            rec.send_columns(f"world/{name}", indexes=times,
                             columns=rr.Transform3D.columns(translation=tr[:, slot],
                                                            quaternion=q[:, slot]))
        disp = 1e6 * (bodies[:, 1:, 0:3] - lay.com0_m[1:])
        rec.send_columns("bodies/displacement_um", indexes=times,
                         columns=rr.Scalars.columns(scalars=disp.ravel()).partition(
                             np.full(n, disp.shape[1] * 3)))
        # contact forces: arrows on body a, origins static at the contact points
        for (slot, fam), idx in self._arrow_groups.items():
            vec = cv.rotate_into(q[:, slot, None, :], force[:, idx]) * self.force_scale
            rec.send_columns(f"{self._entity_body(slot)}/forces/{fam}", indexes=times,
                             columns=rr.Arrows3D.columns(
                                 vectors=vec.reshape(-1, 3).astype(np.float32)
                             ).partition(np.full(n, len(idx))))

    # ------------------------------------------------------------------ closing
    def close(self, *, results=None, wear=None, summary: dict | None = None) -> dict:
        """Send what is buffered, the wear maps over time, the run's settings and summary as
        properties and the default blueprint; close the file.  ``results`` (engine Results),
        ``wear`` (its WearResult) and ``summary`` (summary.json content) are optional: without
        ``wear`` the maps are projected from the recorded samples alone.  Returns what was
        recorded (samples, rate, size, time spent)."""
        if self.closed:
            return self.info()
        t0 = time.perf_counter()
        if results is not None and getattr(results, "window_start_s", None) is not None:
            # the run's own window (a run that stops when steady ends it where it stopped)
            self.window_start_s = float(results.window_start_s)
        self.flush(final=True)
        if self.per_cycle and self._cyc_rows_t:  # the y-ranges of the rows, in that window
            t = np.concatenate(self._cyc_rows_t)
            scal = np.concatenate(self._cyc_rows_scal)
            steady = t >= self.window_start_s - 1e-12
            self.steady_range = np.tile([np.inf, -np.inf], (len(self.paths), len(cv.QUANTITIES), 1))
            if steady.any():
                self.steady_range[:, :, 0] = scal[steady].min(axis=0)
                self.steady_range[:, :, 1] = scal[steady].max(axis=0)
        with _sigint_deferred():
            worst = self._send_wear(results, wear, summary)
            if summary is not None:
                self._send_summary(summary)
            self._save(wear_focus=worst)
            self.closed = True
        self.close_s = time.perf_counter() - t0
        self.record_s += self.close_s
        return self.info()

    def add_files(self, results, *, name: str = "recording.rrd"):
        """A ``write_outputs(add_files=...)`` hook: close the recording with the run's
        results, wear and summary, move the file into the output folder being assembled and
        note it in the summary (``summary["recording"]``)."""

        def add(folder: Path, wear, summ: dict) -> None:
            info = self.close(results=results, wear=wear, summary=summ)
            dst = Path(folder) / name
            os.replace(self.path, dst)
            self.path = dst
            summ["recording"] = {**info, "file": name, "interrupted": bool(summ.get("interrupted"))}

        return add

    def abort(self) -> Path | None:
        """Close the file with what was sent so far (a valid .rrd, without the wear maps and
        the summary); a no-op once closed.  Returns the file's path when it was aborted."""
        if self.closed:
            return None
        try:
            self.flush(final=True)
        finally:
            self.rec.flush()
            self.rec.disconnect()
            self.closed = True
            with contextlib.suppress(Exception):  # else the file as streamed (no blueprint)
                self._rewrite()
        return self.path

    def _save(self, *, wear_focus: str | None = None) -> None:
        """Close the stream and rewrite the file with the blueprint first (:meth:`_rewrite`)."""
        self.rec.flush()
        self.rec.disconnect()
        self._rewrite(wear_focus=wear_focus)

    def _rewrite(self, *, wear_focus: str | None = None) -> None:
        """Rewrite the streamed file (atomically): the default blueprint (the steady window,
        the y-ranges, the wear map ``wear_focus`` in focus) ahead of the recording's chunks,
        compacted as rerun's chunk store compacts them on insert (per entity, the chunks of
        the run's blocks joined)."""
        from rerun.chunk import RrdReader

        from combviz.fileio import atomic_write
        from combviz.record.blueprint import default_blueprint

        rr = self._rr
        bp = default_blueprint(self, wear_focus=wear_focus)
        store = RrdReader(str(self.path)).stream().collect()

        def write(tmp: str) -> None:
            # the recording's store first (a file that opens with a blueprint store is not
            # opened by the web viewer served as `replay --web` serves it), then the blueprint,
            # then the data; the properties are the recording's own (in the chunks)
            out = rr.RecordingStream(self.application_id,
                                     recording_id=self.rec.get_recording_id(),
                                     send_properties=False)
            out.save(tmp)
            out.send_blueprint(bp, make_active=True, make_default=True)
            out.flush()  # written before the data (send_chunks queues behind it)
            out.send_chunks(store)
            out.flush()
            out.disconnect()

        atomic_write(self.path, write)

    def info(self) -> dict:
        size = self.path.stat().st_size if self.closed and self.path.exists() else None
        return {
            "file": self.path.name,
            "samples": self.samples,
            "mode": "per_cycle" if self.per_cycle else "full_rate",
            "rows": self.rows,  # of each contact's series (per cycle: one per cycle)
            "wear_snapshots": self.wear_snapshots,
            "rate_hz": 1.0 / self.sample_dt_s,
            "stride_steps": self.stride,
            "magnification": self.magnification,
            "wear_frame_s": self.wear_frame_s,
            "record_s": self.record_s,
            "init_s": self.init_s,
            "close_s": self.close_s,
            "size_mb": None if size is None else size / 1e6,
        }

    def wear_blocks_frames(self, results=None, summary: dict | None = None
                           ) -> tuple[float, list[tuple[int, int]]] | None:
        """(window start s, the steady check's blocks as cycle ranges from it) for the wear
        snapshots: the blocks of ``summary["steady"]`` (block_cycles, cycles_in_window), else
        those combviz.engine.steady would make of the window's whole cycles.  None when the
        wear is not binned per cycle or the window holds no whole cycle."""
        if not self.wear_blocks:
            return None
        t0 = self.window_start_s
        t_end = getattr(results, "t_end_s", None) if results is not None else None
        st = (summary or {}).get("steady") or {}
        n, k = st.get("cycles_in_window"), st.get("block_cycles")
        if not n:
            end = t_end if t_end is not None else (self.t_last or t0)
            n = int(math.floor((end - t0) / self.cycle_s + 1e-6))
            k = None
        blocks = cv.steady_blocks(int(n), int(k) if k else None)
        return (t0, blocks) if blocks else None

    def _send_wear(self, results, wear, summary: dict | None = None) -> str | None:
        """Wear frames: colours of every map surface on the timeline, its peak depth, each
        wearing contact's depth.  Returns the entity of the deepest surface (relative to its
        colour scale), for the blueprint."""
        rr, rec = self._rr, self.rec
        track = self.wear
        if track.empty or self.samples == 0:
            return None
        whole = None
        if results is not None:
            whole = bool(results.window_mask().sum() < 2)
        bl = self.wear_blocks_frames(results, summary)
        by_block = {} if bl is None else {"window_s": bl[0], "blocks": bl[1]}
        if wear is not None and not wear.empty:
            volumes = {r["contact"]: r["wear_volume_mm3"] * 1e-9 for r in wear.contacts}
            radii = {}
            for m in wear.maps.values():
                radii.update(m.get("patch_radius_m", {}))
            frames = list(track.frames(volumes_m3=volumes, patch_radii_m=radii, whole_run=whole,
                                       **by_block))
        else:
            frames = list(track.frames(service_hours=self.design.run.service_h,
                                       dt_s=self.sample_dt_s, whole_run=whole, **by_block))
        self.wear_snapshots = len(frames)
        if not frames:
            return None
        # colour scale: the component's wear limit, else the surface's final peak depth
        final: dict[str, np.ndarray] = {}
        for fr in frames:
            final.update(fr.maps)
        scale: dict[str, float] = {}
        scale_what: dict[str, str] = {}
        for key in track.surfaces:
            comps = [tr.component for tr in track.tracked if tr.map_key == key and tr.component]
            lim = next((c.limit_m for c in comps if c.limit_m), None)
            peak = float(final[key].max()) if key in final else 0.0
            scale[key] = lim or peak or 1e-6
            scale_what[key] = "limit" if lim else "final peak"
        cols: dict[str, list] = {k: [] for k in track.surfaces}
        peaks: dict[str, list] = {k: [] for k in track.surfaces}
        for key, (_, iu, iv) in self._wear_meshes.items():
            zero = mh.sample_grid(np.zeros(track.surfaces[key].cells), iu, iv)
            cols[key].append((0.0, cv.wear_colors(zero, scale[key])))
        for fr in frames:
            for key, depth in fr.maps.items():
                ent, iu, iv = self._wear_meshes[key]
                vertex_depth = mh.sample_grid(depth, iu, iv)
                cols[key].append((fr.t_s, cv.wear_colors(vertex_depth, scale[key])))
                d, (i, j) = mh.max_over_cells(depth)
                peaks[key].append((fr.t_s, d, mh.cell_point(track.surfaces[key], i, j)))
        worst, worst_f = None, -1.0
        for key, (ent, _, _) in self._wear_meshes.items():
            rows = cols[key]
            tcol = [rr.TimeColumn(TIMELINE, duration=[r[0] for r in rows])]
            colors = np.concatenate([r[1] for r in rows])
            rec.send_columns(ent, indexes=tcol, columns=rr.Mesh3D.columns(
                vertex_colors=colors).partition([len(r[1]) for r in rows]))
            pk = peaks[key]
            if not pk:
                continue
            # the numeric depth beside the colours: a labelled point at the deepest cell
            depth_mm = np.array([1e3 * p[1] for p in pk])
            frac = depth_mm / (1e3 * scale[key])
            n = len(pk)
            tp = [rr.TimeColumn(TIMELINE, duration=[p[0] for p in pk])]
            rec.send_columns(f"{ent}/peak", indexes=tp, columns=rr.Points3D.columns(
                positions=np.array([p[2] for p in pk], np.float32),
                labels=[f"{key}: {d:.3f} mm ({100 * f:.0f} % of {scale_what[key]})"
                        for d, f in zip(depth_mm, frac, strict=True)],
                radii=np.full(n, 0.0008, np.float32),
                # a dark point: its label is drawn on the point's colour, light text on it
                colors=np.tile(np.array([[35, 35, 35, 255]], np.uint8), (n, 1)),
            ))  # labels shown in the wear-map view, hidden in the assembly (view defaults)
            if frac[-1] > worst_f:
                worst, worst_f = ent, float(frac[-1])
        if worst is not None:
            key = next(k for k, (e, _, _) in self._wear_meshes.items() if e == worst)
            self._send_wear_legend(worst, key, scale[key], scale_what[key])
        self._property("wear_colour_scale", {
            "note": ("wear colours: depth at the service hours over the colour scale (the "
                     "component's wear limit, else the map's final peak); grey unworn, red "
                     "past the scale"),
            "service_hours": self.design.run.service_h,
            "scale_mm_json": {k: 1e3 * v for k, v in scale.items()},
        })
        tcol = [rr.TimeColumn(TIMELINE, duration=[fr.t_s for fr in frames])]
        for fam, js in self._wear_groups.items():
            names = [track.tracked[j].name for j in js]
            d = np.array([[fr.depth_m.get(nm) or 0.0 for nm in names] for fr in frames])
            rec.send_columns(f"wear/{fam}", indexes=tcol, columns=rr.Scalars.columns(
                scalars=1e3 * d.ravel()).partition(np.full(len(frames), len(names))))
        return worst

    def _send_wear_legend(self, ent: str, key: str, scale_m: float, what: str) -> None:
        """A colour bar beside the wear map ``ent``: a strip coloured as the map's depths 0 ..
        ``scale_m`` (the same colour function), labelled at 0, half and full scale."""
        rr = self._rr
        strip = mh.colour_bar(self.wear.surfaces[key], n=32)
        depths = np.linspace(0.0, scale_m, 33)
        colours = cv.wear_colors(np.repeat(depths, 2), scale_m)
        self.rec.log(f"{ent}/legend", rr.Mesh3D(
            vertex_positions=strip.vertices, triangle_indices=strip.faces,
            vertex_colors=colours,
            face_rendering=rr.components.MeshFaceRendering.DoubleSided), static=True)
        ends = strip.vertices[[0, 32, 64]]
        mm = 1e3 * scale_m
        labels = ["0 (unworn)", f"{0.5 * mm:.3g} mm", f"{mm:.3g} mm ({what})"]
        self.rec.log(f"{ent}/legend/labels", rr.Points3D(
            ends.astype(np.float32), labels=labels, radii=np.full(3, 0.0004, np.float32),
            colors=np.tile(np.array([[35, 35, 35, 255]], np.uint8), (3, 1))), static=True)
        self.wear_legend = {"entity": f"{ent}/legend", "scale_mm": mm, "what": what,
                            "labels": labels}

    def _send_summary(self, summ: dict) -> None:
        self._property("settings", {**summ.get("settings", {}), "session": summ.get("session"),
                                    "design": summ.get("design"),
                                    "design_file": summ.get("design_file")})
        st = summ.get("steady", {})
        perf = summ.get("performance", {})
        iv = summ.get("interval_set_by") or {}
        self._property("summary", {
            "interrupted": bool(summ.get("interrupted")),
            "steady": st.get("steady"),
            "steady_max_change": st.get("max_change"),
            "steady_worst_contact": st.get("worst_contact"),
            "inspection_interval_h": summ.get("inspection_interval_h"),
            "interval_set_by": iv.get("text") if isinstance(iv, dict) else str(iv),
            "wall_s": perf.get("wall_s"),
            "realtime_factor": perf.get("realtime_factor"),
            # the whole summary but its per-contact table (contacts.csv; the series hold it)
            "summary_json": json.dumps({k: v for k, v in summ.items() if k != "contacts"},
                                       default=str),
        })
        for g, v in (summ.get("groups") or {}).items():
            self._property(f"group_{g}", {k: x for k, x in v.items()
                                          if isinstance(x, bool | int | float | str)})


def start_recording(sim, out_dir: Path, sess, *, rate_hz: float | None = None,
                    path: Path | None = None, **kw) -> Recorder:
    """The recorder ``combviz run`` uses: streams to ``path`` (the run's assembly folder inside
    the output folder; default :func:`temp_recording_path`), with the session's names as
    properties."""
    props = {"session": sess.name, "design": sess.design.name,
             "design_file": str(sess.design_path),
             "session_file": str(sess.path) if sess.path else None}
    return Recorder.for_simulation(path or temp_recording_path(out_dir), sim,
                                   raw_design=sess.raw_design,
                                   rate_hz=rate_hz, recording_name=f"combviz {sess.name}",
                                   properties=props, **kw)


def temp_recording_path(out_dir: Path) -> Path:
    """Where a run streams its recording before the output folder is committed: a hidden file
    beside the folder (same file system, so it can be renamed into the folder)."""
    out_dir = Path(out_dir)
    return out_dir.parent / f".{out_dir.name}.recording-{os.getpid()}.rrd"
