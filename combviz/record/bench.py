"""``combviz bench-record``: what recording costs a run — the recorder's share of the run's
time and the recording's size per simulated second — for a session (default the MS9E
baseline).  The session runs twice, as ``combviz run`` runs it (build, simulate, write the
outputs): without the recording, then with it; the recorder also times itself (importing
rerun and trimesh and the static content, buffering and sending in the loop, closing: the
wear frames, properties and blueprint)."""

from __future__ import annotations

import platform
import tempfile
import time
from importlib.metadata import version
from pathlib import Path

DEFAULT_SESSION = "sessions/ms9e_baseline.toml"
TARGETS = {"share_of_run_max": 0.25, "mb_per_simulated_s_max": 10.0}


def _one(sess, out: Path, *, record: bool, rate_hz: float | None) -> dict:
    from combviz.engine.sim import Simulation
    from combviz.outputs import write_outputs
    from combviz.record import start_recording

    t0 = time.perf_counter()
    sim = Simulation(sess.design, dt_s=sess.run.dt_s, design_file=str(sess.design_path))
    rec = start_recording(sim, out, sess, rate_hz=rate_hz) if record else None
    t1 = time.perf_counter()
    try:
        if rec is not None:
            with rec.attach(sim):
                res = sim.run(sess.run)
        else:
            res = sim.run(sess.run)
    finally:
        sim.close()
    t2 = time.perf_counter()
    write_outputs(res, out, session_name=sess.name, design_file=str(sess.design_path),
                  add_files=rec.add_files(res) if rec else None)
    t3 = time.perf_counter()
    r = {"run_s": t3 - t0, "build_s": t1 - t0, "sim_loop_s": t2 - t1, "outputs_s": t3 - t2,
         "simulated_s": res.steps * res.dt_s, "steps": res.steps}
    if rec is not None:
        size = (out / "recording.rrd").stat().st_size
        r.update(record_s=rec.record_s, record_init_s=rec.init_s,
                 record_in_loop_s=rec.record_s - rec.init_s - rec.close_s,
                 record_close_s=rec.close_s, samples=rec.samples, mode=rec.info()["mode"],
                 rows=rec.rows, wear_snapshots=rec.wear_snapshots, rate_hz=1.0 / rec.sample_dt_s,
                 stride_steps=rec.stride, size_mb=size / 1e6)
    return r


def run_record_bench(session: str = DEFAULT_SESSION, *, rate_hz: float | None = None,
                     compare: bool = True, first_frame: bool = False) -> dict:
    """The recorder's costs; with ``first_frame`` also the recording's first frame in the
    rerun web viewer in headless Chromium (combviz.record.browser.first_frame: ``replay``)."""
    from combviz.design.load import load_session

    sess = load_session(session)
    import combviz.run_report  # noqa: F401  (matplotlib: imported once, by neither run alone)

    with tempfile.TemporaryDirectory(prefix="combviz-bench-record-") as d:
        # without first, so that the run with the recording pays for importing rerun and trimesh
        plain = _one(sess, Path(d) / "without", record=False, rate_hz=None) if compare else None
        rec = _one(sess, Path(d) / "with", record=True, rate_hz=rate_hz)
        replay = None
        if first_frame:
            from combviz.record.browser import first_frame as measure

            replay = measure(Path(d) / "with" / "recording.rrd")
    sim_s = rec["simulated_s"]
    out = {
        "session": sess.name,
        "simulated_s": sim_s,
        "steps": rec["steps"],
        "samples": rec["samples"],
        "mode": rec["mode"],
        "rows_per_series": rec["rows"],
        "wear_snapshots": rec["wear_snapshots"],
        "rate_hz": round(rec["rate_hz"], 2),
        "stride_steps": rec["stride_steps"],
        "run_s": round(rec["run_s"], 3),
        "sim_loop_s": round(rec["sim_loop_s"], 3),
        "outputs_s": round(rec["outputs_s"], 3),
        "record_s": round(rec["record_s"], 3),
        "record_init_s": round(rec["record_init_s"], 3),
        "record_in_loop_s": round(rec["record_in_loop_s"], 3),
        "record_close_s": round(rec["record_close_s"], 3),
        # the recorder's own time over the whole `combviz run` (build, simulate, outputs)
        "share_of_run": round(rec["record_s"] / rec["run_s"], 4),
        # ... and its time inside the simulation loop (buffering, sending) over that loop
        "share_of_sim_loop": round(rec["record_in_loop_s"] / rec["sim_loop_s"], 4),
        "size_mb": round(rec["size_mb"], 3),
        "mb_per_simulated_s": round(rec["size_mb"] / sim_s, 3),
        "targets": TARGETS,
    }
    if plain is not None:
        extra = rec["run_s"] - plain["run_s"]
        out["without_recording_run_s"] = round(plain["run_s"], 3)
        out["measured_overhead_s"] = round(extra, 3)
        out["measured_share_of_run"] = round(extra / rec["run_s"], 4)
    out["meets_targets"] = bool(out["share_of_run"] < TARGETS["share_of_run_max"]
                                and out["mb_per_simulated_s"] < TARGETS["mb_per_simulated_s_max"])
    if replay is not None:
        out["replay"] = replay
    out["versions"] = {"python": platform.python_version(), "rerun_sdk": version("rerun-sdk")}
    return out


def replay_first_frame_bench(session: str = "sessions/ms9e_baseline.toml", *,
                             timeout_s: float = 900.0) -> dict:
    """For ``combviz bench-workflows``: run ``session`` as ``combviz run`` does (with its
    recording) and time the recording's first frame in the browser (:func:`first_frame`);
    the figure is ``first_frame_s``."""
    from combviz.record.browser import first_frame
    from combviz.design.load import load_session

    sess = load_session(session)
    with tempfile.TemporaryDirectory(prefix="combviz-replay-bench-") as d:
        out = Path(d) / "run"
        _one(sess, out, record=True, rate_hz=None)
        return {"session": sess.name, **first_frame(out / "recording.rrd", timeout_s=timeout_s)}
