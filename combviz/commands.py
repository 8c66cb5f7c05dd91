"""The commands of combviz's top-level modules: ``run`` and ``compare`` (a session's run and
its outputs: combviz.outputs, combviz.run_report), ``bench`` (combviz.bench, the step) and
``bench-workflows`` (combviz.bench_workflows). ``add_parser(subparsers, names)`` adds them to
the main parser (combviz.cli composes every package's commands)."""

from __future__ import annotations

import contextlib
import sys
import time
from pathlib import Path

from combviz.calibration.commands import ensemble_args
from combviz.console import print_result
from combviz.errors import InputError
from combviz.studies.commands import positive_int

NAMES = ("run", "compare", "bench", "bench-workflows")


class Progress:
    """A one-line progress bar with ETA on stderr (only when stderr is a terminal, or forced)."""

    def __init__(self, label: str, *, enabled: bool = True):
        self.label = label
        self.enabled = enabled
        self.t0 = time.perf_counter()
        self.last = -1.0
        self.tty = sys.stderr.isatty()

    def __call__(self, frac: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if frac < 1.0 and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        el = now - self.t0
        eta = f"{el * (1 - frac) / frac:5.1f} s" if frac > 0 else "  -- s"
        bar = "#" * int(30 * frac)
        msg = f"{self.label} [{bar:<30}] {100 * frac:5.1f}%  {el:6.1f} s elapsed, ETA {eta}"
        if self.tty:
            sys.stderr.write("\r" + msg + ("\n" if frac >= 1.0 else ""))
        else:
            sys.stderr.write(msg + "\n")
        sys.stderr.flush()


def session_out_dir(sess) -> Path:
    """A session's run folder without --out: its ``output_dir`` (a relative one read from the
    session file's folder, as the session's other paths are), else runs/<the session's name
    as a safe slug> (relative to the current folder)."""
    from combviz.outdir import default_dir

    where = sess.path or sess.design_path
    od = sess.session.output_dir
    if od is not None:
        if not str(od).strip():
            raise InputError("output_dir is empty", file=str(where), key="output_dir",
                             value=od, expected="a folder path, e.g. 'runs/proj_a'")
        path = Path(od).expanduser()
        if not path.is_absolute() and sess.path is not None:
            path = Path(sess.path).parent / path
        return path
    return default_dir(sess.name, file=where)


def session_owner(sess) -> dict:
    """Whose a run folder is (combviz.outdir.session_owner): the session file, or the design
    file run directly."""
    from combviz.outdir import session_owner as owner

    return owner(sess.path or sess.design_path, sess.name)


def _out_dir(args, sess) -> Path:
    """The run's folder: --out, else the session's (:func:`session_out_dir`); checked (a
    file, a folder combviz did not write, another session's folder without --force, or a
    user's file at a name the run writes is refused before anything runs), and combviz's
    stale debris of killed runs inside it removed."""
    from combviz.outdir import check_dir, clean_debris
    from combviz.outputs import RUN_FILES

    out = Path(args.out) if args.out else session_out_dir(sess)
    key = "--out" if args.out else ("output_dir" if sess.session.output_dir is not None
                                    else "name")
    out = check_dir(out, "run", key=key, owner=session_owner(sess), force=args.force,
                    writes=RUN_FILES, file=None if args.out else (sess.path or sess.design_path))
    clean_debris(out, "run")
    return out


def cmd_run(args) -> int:
    from combviz.engine.sim import Simulation
    from combviz.outputs import write_outputs
    from combviz.design.load import load_session

    sess = load_session(args.session)
    out = _out_dir(args, sess)
    ens = None
    if args.ensemble:  # checked before anything runs: a session without one is refused
        from combviz.calibration.ensemble import session_ensemble

        ens = session_ensemble(args.session)
    run = sess.run
    print(f"combviz: {sess.name}: design '{sess.design.name or sess.design_path.stem}' "
          f"({len(sess.design.bodies)} bodies, {len(sess.design.contacts)} contacts), "
          f"{'until steady, at most ' if run.stop_when_steady else ''}{run.duration_s:g} s "
          f"at dt {run.dt_s:g} s", file=sys.stderr)
    from combviz.outdir import Stage
    from combviz.outputs import InterruptGuard

    sim = Simulation(sess.design, dt_s=run.dt_s, design_file=str(sess.design_path))
    rec = None
    stage = None
    guard = InterruptGuard()
    try:
        # the files are assembled in DIR/.combviz-partial-PID-*/ (the recording streamed
        # there from the start) and moved into DIR at the end
        stage = Stage(out, "run", owner=session_owner(sess))
        if not args.no_record:
            from combviz.record import start_recording

            rec = start_recording(sim, out, sess, rate_hz=args.record_rate,
                                  magnification=args.magnification,
                                  path=stage.tmp / "recording.rrd")
        with guard:  # a second Ctrl-C soon after the first waits for the core files
            with rec.attach(sim) if rec else contextlib.nullcontext():
                res = sim.run(run, progress=Progress("simulating", enabled=not args.quiet))
            if not res.interrupted:
                guard.release()
                guard.__exit__(None, None, None)
            extra = (_run_ensemble(args, ens, res) if ens is not None and not res.interrupted
                     else None)
            summ = write_outputs(res, out, session_name=sess.name,
                                 design_file=str(sess.design_path),
                                 add_files=rec.add_files(res) if rec else None, extra=extra,
                                 stage=stage, interrupts=guard if res.interrupted else None)
    except BaseException:
        if rec is not None:  # a run that failed: no hidden half recording is left behind
            with contextlib.suppress(Exception):
                rec.abort()
        if stage is not None:
            stage.abort()
        raise
    finally:
        sim.close()
    st = summ["steady"]
    perf = summ["performance"]
    from combviz.outdir import read_marker

    # the files this run wrote (the marker's list: a user's files in the folder are not)
    files = sorted(n for n in (read_marker(out) or {}).get("files") or []
                   if not n.endswith(".png"))
    files = [f"{n} {summ['recording']['size_mb']:.2f} MB" if n == "recording.rrd" and (
        summ.get("recording") or {}).get("size_mb") is not None else n for n in files]
    lines = [
        f"wrote {out}/ ({', '.join(files)})",
        f"  {res.steps} steps in {perf['wall_s']:.2f} s ({perf['realtime_factor']:.2f}x real time)",
        "  steady window: " + (
            f"{'steady' if st['steady'] else 'NOT steady'} (max cycle-to-cycle change "
            f"{100 * st['max_change']:.2f} % at {st['worst_contact']}, tolerance "
            f"{100 * st['tolerance']:.1f} %)" if st.get("max_change") is not None else st.get("note", "")),
    ]
    if res.stop is not None:
        lines.insert(2, f"  stopped when steady at {res.t_end_s:.3f} s (window: the last "
                        f"{res.stop['window_cycles']} cycles)" if res.stop["stopped"] else
                     f"  not steady by {res.t_end_s:.3f} s (the longest this run may take): "
                     f"last block changes {', '.join(f'{100 * c:.2f} %' for c in res.stop['changes'][-2:])}"
                     f", tolerance {100 * res.stop['tolerance']:.1f} %")
    if res.interrupted:
        lines.insert(0, "interrupted: results cover the run up to the interruption")
    from combviz.outputs import has_window

    window = has_window(res)
    if not window:  # nothing to average: no table of zeros
        lines[-1] = (f"  {st.get('note')}; simulated {res.steps} steps "
                     f"({res.steps * res.dt_s:.4g} s), time series in {out}/")
    inst = summ.get("installed_state") or {}
    groups = summ["groups"] if window else {}
    wear = window and summ.get("inspection_interval_h", "absent") != "absent"
    from combviz import verdict as vd

    lines[:0] = vd.report_lines(summ)  # the verdict first, its sensitivity, flags, calibration
    if wear:  # the interval is the verdict's line above: no second headline here
        sh = (summ.get("settings") or {}).get("service_hours")
        if sh is not None:
            lines.append(f"  service hours (the assumed period the wear is extrapolated to): "
                         f"{sh:,.0f} h")
        flagged = {f.get("where") for f in vd.flags(summ)}  # said once, by its flag
        lines += [f"  warning: {c['status']}" for n, c in (summ.get("components") or {}).items()
                  if c.get("status") and n not in flagged]
    if groups:
        # V is the slip (sliding) velocity, Archard's; V_rub the contact points' relative
        # velocity (elastic stick deflection included); slip % the share of the window slipping;
        # fret the Mindlin partial-slip energy per cycle of the stuck cycles (beside Archard)
        head = (f"  {'group':<16} {'load N':>9} {'V mm/s':>8} {'L*V W':>9} {'V_rub mm/s':>10}"
                f" {'slip %':>6} {'fret uJ/cyc':>11}")
        if wear:
            head += f" {'depth mm':>9} {'worst mm':>9} {'limit mm':>9} {'to limit h':>11} {'driver':>8}"
        lines.append(head)
        from combviz.report._util import fmt as sig

        for g, v in groups.items():
            vel = v.get("mean_slip_velocity_m_s")  # None: the group never closes
            vrub = v.get("mean_rubbing_velocity_m_s")
            share = v.get("slip_share")
            fe = v.get("fretting_energy_per_cycle_j")
            row = (f"  {g:<16} {v['mean_load_n']:>9.2f} "
                   f"{'open' if vel is None else f'{1e3 * vel:.3f}':>8} "
                   f"{v['mean_lv_w']:>9.4g} "
                   f"{'open' if vrub is None else f'{1e3 * vrub:.3f}':>10} "
                   f"{'-' if share is None else f'{100 * share:.1f}':>6} "
                   f"{'-' if fe is None else f'{1e6 * fe:.4g}':>11}")
            if wear:
                def f(x, fmt):
                    width = int(fmt.split(".")[0].rstrip(","))
                    return format(x, fmt) if isinstance(x, int | float) else "-".rjust(width)

                def d3(x):  # a depth to 3 significant figures
                    return f"{sig(x, 3) if isinstance(x, int | float) else '-':>9}"
                lf = vd.life(v)  # its limit or its wear-through hour, whichever is first
                row += (f" {d3(v.get('wear_depth_mm'))} {d3(v.get('max_wear_depth_mm'))}"
                        f" {f(v.get('limit_mm'), '9.3f')}"
                        f" {f(lf['hours'], '11,.0f')} {v.get('driver') or '-':>8}")
                if v.get("worn_through"):  # the depth above is clipped at the part
                    from combviz.wear.life import through_text

                    row += "  " + through_text(v.get("worn_through_at_h"))
                elif lf["by"] == "worn_through":
                    row += f"  {lf['note']}"
                elif v.get("worn_through_junctions"):
                    row += f"  {len(v['worn_through_junctions'])} junction(s) worn through"
            lines.append(row)
    if summ.get("ensemble"):
        from combviz.calibration.ensemble import run_lines

        lines += run_lines(summ["ensemble"])
    if (out / "report.md").exists():
        lines.append(f"  report: {out / 'report.md'}")
    print("\n".join(lines))
    if res.interrupted or (ens is not None and extra is None):
        return 130
    v = summ.get("verdict") or {}
    if v.get("invalid") and not args.allow_invalid:
        print(f"combviz: the figures are not valid ({', '.join(v['invalid'])}): exit status "
              f"{vd.EXIT_INVALID}; the outputs are written (--allow-invalid: exit 0)",
              file=sys.stderr)
        return vd.EXIT_INVALID
    return 0


def _run_ensemble(args, ens, res) -> dict | None:
    """{"ensemble": block} of ``combviz run --ensemble`` (None when interrupted: the run is
    written without it)."""
    from combviz.outputs import wear_result
    from combviz.calibration.ensemble import run_ensemble
    from combviz.studies.evaluate import point_figures

    block = run_ensemble(args.session, ens, point_figures(res, wear_result(res)),
                         scheduler=args.scheduler, workers=args.workers, quiet=args.quiet)
    if block is None:
        print("combviz: ensemble interrupted: the run is written without its band",
              file=sys.stderr)
        return None
    return {"ensemble": block}


def _run_session(path: str, out: Path, *, quiet: bool, folder: str,
                 figures: bool = False, force: bool = False) -> tuple[dict, object, dict | None]:
    """Run and write one session of a comparison (to ``out/folder``); with ``figures`` also the
    run's study figures (``evaluate.point_figures``, as an ensemble member's are computed)."""
    from combviz.engine.sim import Simulation
    from combviz.outdir import claim_dir
    from combviz.outputs import write_outputs
    from combviz.design.load import load_session

    sess = load_session(path)
    sim = Simulation(sess.design, dt_s=sess.run.dt_s, design_file=str(sess.design_path))
    try:
        res = sim.run(sess.run, progress=Progress(f"simulating {sess.name}", enabled=not quiet))
    finally:
        sim.close()
    if res.interrupted:  # half a comparison is not one: nothing more is written
        raise KeyboardInterrupt
    claim_dir(out, "compare")
    summ = write_outputs(res, out / folder, session_name=sess.name,
                         design_file=str(sess.design_path), owner=session_owner(sess),
                         force=force)
    if not figures:
        return summ, sess, None
    from combviz.outputs import wear_result
    from combviz.studies.evaluate import point_figures

    return summ, sess, point_figures(res, wear_result(res))


def cmd_compare(args) -> int:
    from combviz.outdir import check_dir, clean_debris, default_dir, safe_name
    from combviz.report import write_comparison
    from combviz.report.study_reports import write_compare_report
    from combviz.run_report import report_summary
    from combviz.design.load import load_session

    sa, sb = load_session(args.session_a), load_session(args.session_b)  # validate both first
    fa = safe_name(sa.name, file=sa.path or sa.design_path)
    fb = safe_name(sb.name, file=sb.path or sb.design_path)
    if fa == fb:
        raise InputError("the two sessions have the same name", file=str(args.session_b),
                         key="name", value=sb.name, expected="two different sessions")
    out = Path(args.out) if args.out else default_dir(fa, fb, fmt="compare_{}_vs_{}")
    out = check_dir(out, "compare")
    from combviz.outputs import RUN_FILES

    for f, s in ((fa, sa), (fb, sb)):  # the runs inside: combviz runs of these sessions, or new
        check_dir(out / f, "run", key=None, owner=session_owner(s), force=args.force,
                  writes=RUN_FILES)
    clean_debris(out, "compare")
    for f in (fa, fb):
        clean_debris(out / f, "run")
    ensembles = None
    if args.ensemble:  # both must take the same ensemble: members are paired across A and B
        from combviz.calibration.ensemble import compare_ensembles

        ensembles = compare_ensembles(args.session_a, args.session_b)
    want = ensembles is not None
    summ_a, _, best_a = _run_session(args.session_a, out, quiet=args.quiet, folder=fa,
                                     figures=want, force=args.force)
    summ_b, _, best_b = _run_session(args.session_b, out, quiet=args.quiet, folder=fb,
                                     figures=want, force=args.force)
    a = report_summary(summ_a, sa.design)
    b = report_summary(summ_b, sb.design)
    block = None
    if ensembles is not None:
        from combviz.calibration.ensemble import compare_ensemble

        block = compare_ensemble(args.session_a, args.session_b, best_a, best_b,
                                 ensembles=ensembles, scheduler=args.scheduler,
                                 workers=args.workers, quiet=args.quiet)
        if block is None:
            print("combviz: ensemble interrupted: the comparison is written without its band",
                  file=sys.stderr)
    md, csv_path = write_comparison(out, a=a, b=b, name_a=sa.design.name or sa.name,
                                    name_b=sb.design.name or sb.name, ensemble=block)
    write_compare_report(out, a=a, b=b, name_a=sa.design.name or sa.name,  # report.md, .html
                         name_b=sb.design.name or sb.name, ensemble=block)
    print(f"wrote {md} and {csv_path} (runs in {out}/{fa}/, {out}/{fb}/)")
    from combviz import verdict as vd

    for name, s in ((sa.design.name, a), (sb.design.name, b)):
        # each side's own verdict and flags first (the MS9E-U's worn-through parts...)
        # (the verdict line is the interval: no second headline, as in `run`)
        print("\n".join(f"  {name}: {ln}" if i == 0 else f"  {ln}"
                        for i, ln in enumerate(vd.report_lines(s))))
    if block is not None:
        from combviz.calibration.ensemble import compare_lines

        print("\n".join(compare_lines(block)))
    return 130 if ensembles is not None and block is None else 0


def cmd_bench(args) -> int:
    from combviz.bench import run_bench

    return print_result(run_bench(steps=args.steps, design=args.design, repeat=args.repeat),
                         as_json=args.json)


def cmd_bench_workflows(args) -> int:
    from combviz.bench_workflows import run_workflow_bench, write_json

    if args.repeats < 1:
        raise InputError("at least one repeat", key="--repeats", value=args.repeats)
    result = run_workflow_bench(args.session, repeats=args.repeats, cans=not args.no_cans,
                                live=not args.no_live, browser=not args.no_browser,
                                replay=not args.no_replay,
                                cold=args.cold, run=not args.no_run)
    if args.json not in (None, "-"):
        print(f"wrote {write_json(result, Path(args.json))}", file=sys.stderr)
    if args.write_docs:
        from combviz import timings

        data = timings.update(result)
        repo = Path(__file__).resolve().parents[1]
        for f in timings.doc_files(repo):
            if f.is_file():
                old = f.read_text(encoding="utf-8")
                new = timings.rewrite(old, data)
                if new != old:
                    from combviz.fileio import atomic_write_text

                    atomic_write_text(f, new)
                    print(f"updated {f}", file=sys.stderr)
    return print_result(result, as_json=args.json == "-")


def force_arg(p) -> None:
    p.add_argument("--force", action="store_true",
                   help="write into a run folder that belongs to another session (its marker "
                        "names another session file): that session's files there are "
                        "replaced (a user's files are still kept)")


def _add_run(sub) -> None:
    r = sub.add_parser("run", help="simulate a session and write its results")
    r.add_argument("session", help="session file (sessions/*.toml) or a design file")
    r.add_argument("--out", help="output folder (default runs/<session name>)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    force_arg(r)
    r.add_argument("--no-record", action="store_true", help="do not write DIR/recording.rrd")
    r.add_argument("--record-rate", type=float, default=None, metavar="HZ",
                   help="log every sample at this rate (default: one mean per load cycle of the "
                        "run's own samples)")
    r.add_argument("--magnification", type=float, default=1000.0, metavar="X",
                   help="the recording's 3D motion magnification (default 1000: 1 um shows as 1 mm)")
    r.add_argument("--allow-invalid", action="store_true",
                   help="exit 0 even when a validity flag makes the figures not valid (not "
                        "steady, time step too coarse, installed state not settled); without "
                        "it such a run exits 4 (its outputs are written either way)")
    ensemble_args(r, "after the run, evaluate the session's calibration ensemble and report "
                      "each group's band (median, spread) beside the best fit")
    r.set_defaults(func=cmd_run)


def _add_compare(sub) -> None:
    cp = sub.add_parser("compare", help="run two sessions and compare them like the study's design table")
    cp.add_argument("session_a")
    cp.add_argument("session_b")
    cp.add_argument("--out", help="output folder (default runs/compare_A_vs_B)")
    cp.add_argument("--quiet", action="store_true")
    force_arg(cp)
    ensemble_args(cp, "evaluate each calibration-ensemble member on both sessions and report "
                       "the band of its paired change")
    cp.set_defaults(func=cmd_compare)


def _add_bench(sub) -> None:
    b = sub.add_parser("bench", help="per-step cost of the MS9E (or a design) with its breakdown")
    b.add_argument("--json", action="store_true", help="print one JSON line")
    b.add_argument("--steps", type=positive_int, default=20000, help="timed steps per loop")
    b.add_argument("--repeat", type=positive_int, default=5,
                   help="repeats of the whole measurement: each figure is their median, with "
                        "each repeat's value and the spread in the JSON (default 5)")
    b.add_argument("--design", default="sessions/ms9e_baseline.toml",
                   help="session, design file or built-in design (default: the MS9E baseline)")
    b.set_defaults(func=cmd_bench)


def _add_bench_workflows(sub) -> None:
    bw = sub.add_parser("bench-workflows",
                        help="wall time of a run, the can ring and a live browser change (warm)")
    bw.add_argument("session", nargs="?", default="sessions/ms9e_baseline.toml")
    bw.add_argument("--json", nargs="?", const="-", default=None, metavar="FILE",
                    help="write the dated result to FILE as JSON (no FILE: print one JSON line)")
    bw.add_argument("--write-docs", action="store_true",
                    help="also write combviz/timings.json and the timings the README and docs "
                         "quote")
    bw.add_argument("--cold", action="store_true",
                    help="also time a first run with empty caches (numba compiles: minutes)")
    bw.add_argument("--repeats", type=int, default=3, metavar="N",
                    help="runs and changes timed (median; default 3)")
    bw.add_argument("--no-run", action="store_true",
                    help="skip the timed runs (warm and changed; the warm-up still runs)")
    bw.add_argument("--no-cans", action="store_true", help="skip the can ring")
    bw.add_argument("--no-live", action="store_true", help="skip the server-side live change")
    bw.add_argument("--no-browser", action="store_true", help="skip the browser (Playwright)")
    bw.add_argument("--no-replay", action="store_true",
                    help="skip the replay's first frame in the rerun web viewer (Chromium)")
    bw.set_defaults(func=cmd_bench_workflows)


PARSERS = {"run": _add_run, "compare": _add_compare, "bench": _add_bench,
           "bench-workflows": _add_bench_workflows}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
