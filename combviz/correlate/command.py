"""``combviz correlate SESSION --measured FILE [--out DIR]``: run the session (the model),
compare its accelerometers with the measured signals and write the correlation.

Everything that can be checked before the run is (the session, the measured file, its
channels' names, its length against one cycle, the output folder); the output folder is
assembled beside its target and renamed into place at the end, so a failure leaves nothing
half-written.  Folder::

    DIR/correlation.md, correlation.html, correlation.csv, correlation_peaks.csv,
        correlation.json, correlation_*.png
    DIR/model/   the model's run (summary.json, contacts.csv, timeseries.npz, recording.rrd
                 holding the model and measured signals under correlation/<channel>)
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from combviz.correlate.analysis import Options, check_comparable, correlate_signals
from combviz.correlate.measured import read_measured
from combviz.errors import InputError

KIND = "correlate"


def run_correlate(session: str | Path, measured: str | Path, out: str | Path | None = None, *,
                  options: Options | None = None, record: bool = True, quiet: bool = True,
                  say=None) -> dict:
    from combviz.engine.sim import Simulation, design_cycle_s
    from combviz.outdir import (abort_partial, check_dir, clean_debris, commit_dir,
                                default_dir, partial_dir)
    from combviz.outputs import write_outputs
    from combviz.design.load import load_session

    t0 = time.perf_counter()
    say = say or (lambda _m: None)
    opt = options or Options()
    sess = load_session(session)
    meas = read_measured(measured)
    if meas.kind == "rrd":  # decimated unfiltered: decimate the model the same way
        import dataclasses

        opt = dataclasses.replace(opt, antialias=False)
    names = list(sess.design.accelerometers)
    if opt.max_offset_s is not None and not opt.max_offset_s > 0:
        raise InputError("expected a positive number of seconds", key="--max-offset",
                         value=opt.max_offset_s)
    for key, v in (("--tolerance", opt.tolerance), ("--min-assurance", opt.min_assurance)):
        if not (isinstance(v, int | float) and 0 < v <= 1):
            raise InputError("expected a number in (0, 1]", key=key, value=v)
    cyc = design_cycle_s(sess.design)
    if cyc is None:
        raise InputError("the design has no periodic load: no cycle to compare over",
                         file=str(sess.path or sess.design_path))
    check_comparable(list(meas.channels), names, meas.duration_s, cyc, opt, file=str(meas.path))
    out = Path(out) if out else default_dir(f"correlate_{sess.name}",
                                            file=sess.path or sess.design_path)
    out = check_dir(out, KIND)
    clean_debris(out, KIND)
    run = sess.run
    # the model sampled at least as finely as the measurement (interpolating a coarse model
    # record onto the measured instants loses its upper harmonics); a combviz recording's
    # samples fall on time steps: the model is then sampled on the same steps
    from combviz.engine.sim import _default_sample_rate

    rate_m = 1.0 / float(np.median(np.diff(meas.t_s)))
    rate = run.sample_rate_hz or _default_sample_rate(sess.design, run.dt_s)
    rate = rate_m if meas.kind == "rrd" else max(rate, rate_m)
    run = run.model_copy(update={"sample_rate_hz": min(rate, 1.0 / run.dt_s)})
    say(f"{sess.name}: running the model ({run.duration_s:g} s at dt {run.dt_s:g} s)")
    sim = Simulation(sess.design, dt_s=run.dt_s, design_file=str(sess.design_path))
    rec = None
    tmp = None
    try:
        tmp = partial_dir(out, KIND)  # assembled inside DIR (combviz.outdir.Stage)
        if record:
            from combviz.record import start_recording

            # streamed into the assembly folder, moved into DIR/model/
            rec = start_recording(sim, out, sess, path=tmp / ".model-recording.rrd")
        t_run = time.perf_counter()
        import contextlib

        with rec.attach(sim) if rec else contextlib.nullcontext():
            res = sim.run(run)
        run_s = time.perf_counter() - t_run
        if res.interrupted:
            raise KeyboardInterrupt
        model = {n: res.accel_m_s2[:, j] for j, n in enumerate(res.accel_names)}
        t_end = float(res.t_s[-1])
        c = correlate_signals(res.t_s, model, (float(res.window_start_s), t_end), meas.t_s,
                              meas.channels, cycle_s=float(res.cycle_s or cyc),
                              file=str(meas.path), options=opt)
        def add(folder: Path, wear, summ: dict) -> None:
            from combviz.record.measured import log_correlation

            log_correlation(rec, c.t_s, {n: (c.model[n], c.measured[n]) for n in c.model})
            rec.add_files(res)(folder, wear, summ)

        write_outputs(res, tmp / "model", session_name=sess.name,
                      design_file=str(sess.design_path),
                      outputs=["summary", "contacts", "timeseries"],
                      add_files=add if rec else None)
        meta = {"model_samples": len(res.t_s), "model_rate_hz": 1.0 / float(np.median(
            np.diff(res.t_s))), "measured_samples": len(meas.t_s),
            "measured_rate_hz": 1.0 / float(np.median(np.diff(meas.t_s))),
            "measured_kind": "a CSV" if meas.kind == "csv" else "a recording's accelerometers",
            "tolerance": opt.tolerance, "min_assurance": opt.min_assurance,
            "recorded": rec is not None}
        from combviz.correlate.report import as_json, write_files
        from combviz.fileio import atomic_write_text, json_safe

        files = write_files(tmp, c, session=sess.name, measured=str(meas.path), meta=meta)
        wall = time.perf_counter() - t0
        doc = {"session": sess.name, "measured": str(meas.path), "wall_s": wall,
               "model_run_s": run_s, **as_json(c)}
        atomic_write_text(tmp / "correlation.json",
                          json.dumps(json_safe(doc), indent=2) + "\n")
        commit_dir(tmp, out, KIND)
        tmp = None
    except BaseException:
        if rec is not None and (kept := rec.abort()) is not None:
            kept.unlink(missing_ok=True)
        if tmp is not None:
            abort_partial(tmp)
        raise
    finally:
        sim.close()
    return {"out": out, "correlation": c, "files": [*files, "correlation.json", "model/"],
            "wall_s": wall, "model_run_s": run_s}


def print_summary(rep: dict, file=sys.stdout) -> None:
    c = rep["correlation"]
    al = c.offset
    print(f"wrote {rep['out']}/ ({', '.join(rep['files'])})", file=file)
    print(f"  offset: measured time = model time + {al['offset_s'] * 1e3:.3f} ms "
          f"({len(al['agreeing'])} of {len(c.channels)} channels agree"
          + ("; AMBIGUOUS by a cycle" if al["ambiguous"] else "") + ")", file=file)
    if c.missing:
        print(f"  not in the measured file: {', '.join(c.missing)}", file=file)
    print(f"  {'channel':<16} {'RMS model':>10} {'RMS meas':>10} {'TRAC':>6} {'FRAC':>6} "
          f"{'phase':>7}  flag", file=file)
    for ch in c.channels:
        ph = "-" if ch["phase_deg"] is None else f"{ch['phase_deg']:+.1f}"
        print(f"  {ch['channel']:<16} {ch['rms_model_m_s2']:>10.4g} "
              f"{ch['rms_measured_m_s2']:>10.4g} "
              f"{ch['trac']:>6.3f} {ch['frac']:>6.3f} {ph:>7}  "
              f"{'; '.join(ch['why']) or ('not excited' if ch.get('quiet') else 'ok')}",
              file=file)
    print(f"  {len(c.flagged)} of {len(c.channels)} channels flagged; "
          f"{rep['wall_s']:.1f} s (model run {rep['model_run_s']:.1f} s)", file=file)
