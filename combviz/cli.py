"""The ``combviz`` command: the argparse parser (``build_parser``), the commands and ``main``.

``main`` maps outcomes to exit statuses (0 done, 2 bad input, 3 a simulation that cannot go on
or an internal error, 4 a run whose figures are not valid (``combviz.verdict.INVALID``), 130
interrupted by Ctrl-C, SIGINT or SIGTERM) and installs the SIGINT handler itself, so a command
started with SIGINT ignored (a shell's ``&``) still stops on it.
The help texts are plain text (``DESCRIPTION``, ``EPILOG``); the CLI reference in docs/ is
generated from this parser.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
from pathlib import Path

from combviz.errors import CombvizError, InputError

EXIT_INPUT = 2
EXIT_SIM = 3
EXIT_INTERRUPTED = 130

DESCRIPTION = """\
combviz: micro-dynamics, contact and Archard wear of gas-turbine combustor assemblies.

Simulates the parts' micron-scale vibration under combustion pressure pulsations (PyBullet
plus combviz's own contact and friction laws), turns every contact's load and rubbing
velocity into wear, maps it on the parts and predicts the inspection interval.

Start with:
  combviz run sessions/ms9e_baseline.toml     the calibrated MS9E top can: runs/ms9e_baseline/
  combviz serve                               the same design live in the browser
  combviz designs                             the built-in designs"""

EPILOG = """\
Run "combviz COMMAND --help" for a command's arguments. Documentation: docs/ (mkdocs serve).

Exit status: 0 done; 2 bad input (one line naming the file, key and value; nothing written);
3 a simulation that cannot go on, or an internal error (its traceback in a log file);
4 (run) the figures are not valid: not steady, time step too coarse or installed state not
settled (outputs written; --allow-invalid: 0);
130 interrupted (Ctrl-C, SIGINT or SIGTERM: a run keeps and writes what it computed)."""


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


def _out_dir(args, sess) -> Path:
    """The run's folder: --out, else runs/<the session's name as a safe slug>; checked (a file,
    or a folder combviz did not write, is refused before anything runs), and combviz's stale
    debris of killed runs beside it removed."""
    from combviz.outdir import check_dir, clean_debris, default_dir

    out = Path(args.out) if args.out else default_dir(sess.name, file=sess.path or
                                                       sess.design_path)
    out = check_dir(out, "run")
    clean_debris(out.parent if str(out.parent) else Path("."))
    return out


def cmd_modes(args) -> int:
    import math

    from combviz.engine.sim import Simulation
    from combviz.modes import compute_modes
    from combviz.modes.outputs import summary_lines, write_modes
    from combviz.outdir import check_dir, clean_debris, default_dir
    from combviz.design.load import load_session

    t0 = time.perf_counter()
    if not (args.max_hz > 0 and math.isfinite(args.max_hz)):
        raise InputError("the frequency limit must be a positive number of Hz", key="--max-hz",
                  value=args.max_hz)
    sess = load_session(args.session)
    release = tuple(n.strip() for n in args.release.split(",") if n.strip())
    known = set(sess.design.contacts) | {c.group for c in sess.design.contacts.values() if c.group}
    for n in release:
        if n not in known:
            raise InputError(f"no contact or contact group '{n}' in the design", key="--release",
                             value=n, expected="names from: " + ", ".join(sorted(
                                 {c.group for c in sess.design.contacts.values() if c.group})
                                 or sorted(sess.design.contacts)[:8]))
    out = Path(args.out) if args.out else default_dir(f"{sess.name}_modes",
                                                       file=sess.path or sess.design_path)
    out = check_dir(out, "modes")
    clean_debris(out.parent if str(out.parent) else Path("."))
    print(f"combviz: {sess.name}: modes of design '{sess.design.name or sess.design_path.stem}' "
          f"below {args.max_hz:g} Hz", file=sys.stderr)
    sim = Simulation(sess.design, dt_s=sess.run.dt_s, design_file=str(sess.design_path))
    try:
        res = compute_modes(sess.design, max_hz=args.max_hz, sim=sim, released=release,
                            design_file=str(sess.design_path))
        files = write_modes(res, out, session=sess.name, design_file=str(sess.design_path),
                            sim=None if args.no_record else sim,
                            wall_s=time.perf_counter() - t0)
    finally:
        sim.close()
    print(f"wrote {out}/ ({', '.join(files)}) in {time.perf_counter() - t0:.1f} s")
    for line in summary_lines(res):
        print(line)
    return 0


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
    sim = Simulation(sess.design, dt_s=run.dt_s, design_file=str(sess.design_path))
    rec = None
    try:
        if not args.no_record:  # DIR/recording.rrd, streamed beside DIR, moved in before commit
            from combviz.record import start_recording

            rec = start_recording(sim, out, sess, rate_hz=args.record_rate,
                                  magnification=args.magnification)
        with rec.attach(sim) if rec else contextlib.nullcontext():
            res = sim.run(run, progress=Progress("simulating", enabled=not args.quiet))
        extra = _run_ensemble(args, ens, res) if ens is not None and not res.interrupted else None
        summ = write_outputs(res, out, session_name=sess.name, design_file=str(sess.design_path),
                             add_files=rec.add_files(res) if rec else None, extra=extra)
    finally:
        sim.close()
        if rec is not None and (kept := rec.abort()) is not None:  # a run that failed:
            kept.unlink(missing_ok=True)  # no hidden half recording is left behind
    st = summ["steady"]
    perf = summ["performance"]
    files = sorted(p.name for p in out.iterdir() if p.suffix != ".png" and p.name[0] != ".")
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
                 figures: bool = False) -> tuple[dict, object, dict | None]:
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
                         design_file=str(sess.design_path))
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
    for f in (fa, fb):  # the runs inside: combviz runs, or new
        check_dir(out / f, "run", key=None)
    clean_debris(out)
    clean_debris(out.parent if str(out.parent) else Path("."))
    ensembles = None
    if args.ensemble:  # both must take the same ensemble: members are paired across A and B
        from combviz.calibration.ensemble import compare_ensembles

        ensembles = compare_ensembles(args.session_a, args.session_b)
    want = ensembles is not None
    summ_a, _, best_a = _run_session(args.session_a, out, quiet=args.quiet, folder=fa,
                                     figures=want)
    summ_b, _, best_b = _run_session(args.session_b, out, quiet=args.quiet, folder=fb,
                                     figures=want)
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


def cmd_check(args) -> int:
    from combviz.engine.world import build_world
    from combviz.design.load import load_session

    sess = load_session(args.session)
    d = sess.design
    w = build_world(d, dt_s=sess.run.dt_s, design_file=str(sess.design_path))
    try:
        worst = max(w.stability, key=lambda s: s[1], default=None)
    finally:
        w.close()
    print(f"{sess.name}: OK - design '{d.name}' from {sess.design_path}")
    print(f"  bodies {len(d.bodies)}, joints {len(d.joints)}, springs {len(d.springs)}, "
          f"contacts {len(d.contacts)}, loads {len(d.loads)}, accelerometers {len(d.accelerometers)}")
    for took in d.meta.get("overrides_from") or []:  # the chain the overrides came through
        print(f"  overrides from {took['file']}: {len(took['keys'])} key(s)")
    r = sess.run
    print(f"  run: {'until steady, at most ' if r.stop_when_steady else ''}{r.duration_s:g} s at "
          f"dt {r.dt_s:g} s ({int(round(r.duration_s / r.dt_s))} steps)")
    from combviz.engine.sim import time_step_note

    accurate, note = time_step_note(worst)
    print(f"  {note}" if accurate else f"  warning: {note}")
    return 0


def cmd_designs(args) -> int:
    """Each built-in design's name and its whole description (the design file's
    ``description``), wrapped to the terminal beside the name."""
    import shutil
    import textwrap

    from combviz.design.load import builtin_designs, load_design

    designs = builtin_designs()
    col = max((len(n) for n in designs), default=0) + 2
    width = max(60, min(120, shutil.get_terminal_size((100, 24)).columns))
    for name, path in designs.items():
        try:
            d, _, _ = load_design(path)
            text = " ".join(d.description.split()) or "(no description)"
        except CombvizError as exc:
            text = f"(invalid: {_one_line(exc)})"
        lines = textwrap.wrap(text, width=width - col, break_on_hyphens=False,
                              break_long_words=False) or [""]
        print(f"{name:<{col}}{lines[0]}")
        for ln in lines[1:]:
            print(" " * col + ln)
    return 0


def cmd_bench(args) -> int:
    from combviz.bench import run_bench

    return _print_result(run_bench(steps=args.steps, design=args.design, repeat=args.repeat),
                         as_json=args.json)


def _print_result(result: dict, *, as_json: bool) -> int:
    """A benchmark's figures: one JSON line, or one aligned line per figure."""
    if as_json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:>24}: {v}")
    return 0


def cmd_replay(args) -> int:
    from combviz.record.replay import replay

    return replay(args.file, web=args.web, web_port=args.port)


def cmd_bench_record(args) -> int:
    from combviz.record.bench import run_record_bench

    result = run_record_bench(args.session, rate_hz=args.record_rate, compare=not args.no_compare,
                              first_frame=args.first_frame)
    return _print_result(result, as_json=args.json)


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
    return _print_result(result, as_json=args.json == "-")


def cmd_calibrate(args) -> int:
    from combviz.calibration.calibrate import DISPLAY, calibrate

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"calibrate: {msg}", file=sys.stderr, flush=True)

    rep = calibrate(args.session, args.targets, args.out, workers=args.workers,
                    ensemble=args.ensemble, progress=say)
    print(rep["identifiability_table"], file=sys.stderr)
    for w in rep["warnings"]:
        print(f"calibrate: warning: {w}", file=sys.stderr)
    print(f"wrote {args.out} ({rep['evaluations']} runs, {rep['wall_s']:.0f} s; {rep['optimizer']})")
    print(f"  {'group':<16} {'quantity':<26} {'target':>11} {'model':>11} {'residual':>9}")
    for r in rep["residuals"]:
        scale, unit = DISPLAY.get(r["quantity"], (1.0, ""))
        model = "-" if r["model"] is None else f"{scale * r['model']:.4g} {unit}"
        print(f"  {r['group']:<16} {r['quantity']:<26} {scale * r['target']:>8.4g} {unit:<3}"
              f"{model:>12} {100 * r['residual']:>8.2f}%")
    for r in rep.get("robust") or []:
        what = ", ".join(f"{k} = {v}" for k, v in r["overrides"].items())
        print(f"  robustness: with {what}: max |residual| {100 * r['max_abs_residual']:.2f}%")
    print(f"  target residuals within {100 * rep['tolerance']:.0f} % at every point: "
          f"{'yes' if rep['within_tolerance'] else 'no'}; prior terms (regularization "
          f"{rep['regularization']:g}) add {rep['prior_sum_of_squares']:.4g} to the target sum "
          f"of squares {rep['target_sum_of_squares']:.4g}")
    print("  fitted parameters (prior sigmas from the prior; posterior/prior sigma ratio):")
    for k, p in rep["parameters"].items():
        flag = ("  (at a bound)" if p["at_bound"] else "") + (
            "  (outside its prior range)" if p["outside_prior"] else "")
        print(f"    {k} = {p['value']:.6g}  [{p['prior_sigmas_from_prior']:+.2f} sigma; "
              f"ratio {p['ratio']:.2f}]{flag}")
    if rep.get("ensemble_search"):
        e = rep["ensemble_search"]
        print(f"  ensemble: {e['found']} of {e['requested']} members with {e['acceptance']} "
              f"({e['runs']} parameter sets tried)"
              + (", written as [[calibration.ensemble]]" if e["found"] else ""))
    return 0


def _ensemble_args(p: argparse.ArgumentParser, help_text: str) -> None:
    p.add_argument("--ensemble", action="store_true", help=help_text)
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="with --ensemble: run the members on this Dask cluster (default: a local "
                        "cluster started and stopped here)")
    from combviz.studies.commands import positive_int

    p.add_argument("--workers", type=positive_int, default=None,
                   help="with --ensemble: workers of the local cluster (default: one per core, "
                        "at most 2)")

# ---------------------------------------------------------------- combviz attribute (issue 10)
def cmd_attribute(args) -> int:
    from combviz.studies.attribute import run_attribute
    from combviz.studies.commands import _done_line, _interrupted

    rep = run_attribute(args.session_a, args.session_b, args.out, groups=args.group,
                        split_acoustics=args.split_acoustics,
                        scheduler=args.scheduler, workers=args.workers, resume=args.resume,
                        quiet=args.quiet)
    print(_done_line(rep, f"attribution {rep['a']['label']} -> {rep['b']['label']}: "
                          f"{len(rep['changes'])} changes, {rep['points']} points"))
    for n in rep["run_notes"]:
        print(f"  {n}")
    for e in rep["errors"][:5]:
        print(f"  failed {e['point']}: {e['error']}")
    rows = rep["rows"]
    print(f"  {'group':<14} {'dLV A->B':>9} {'interact.':>9}  largest change (added to A / "
          f"removed from B, % of A's L*V)")
    for g in dict.fromkeys(r["group"] for r in rows):
        tot = next(r for r in rows if r["group"] == g and r["direction"] == "total")
        inter = next(r for r in rows if r["group"] == g and r["change"] == "interaction")
        mine = [r for r in rows if r["group"] == g and r["direction"] == "add"
                and r["change"] != "interaction" and r["delta_lv_w"] is not None]
        top = max(mine, key=lambda r: abs(r["delta_lv_w"]), default=None)

        def pct(r):
            return "-" if r is None or r["delta_lv_pct_of_a"] is None \
                else f"{r['delta_lv_pct_of_a']:+.1f}%"

        line = f"  {g:<14} {pct(tot):>9} {pct(inter):>9}  "
        if top is not None:
            rm = next(r for r in rows if r["group"] == g and r["change"] == top["change"]
                      and r["direction"] == "remove")
            line += f"{top['change']} ({pct(top)} / {pct(rm)})"
        print(line)
    ia = next(p for p in rep["interval"] if p["point"] == "A")
    ib = next(p for p in rep["interval"] if p["point"] == "B")

    def hours(p):
        return "-" if p["interval_h"] is None else f"{p['interval_h']:,.0f} h"

    print(f"  inspection interval: A {hours(ia)} ({ia['set_by'] or '-'}), "
          f"B {hours(ib)} ({ib['set_by'] or '-'})")
    print(f"  wrote {rep['out']}/attribution.md, attribution.csv, attribution.png, "
          "attribution.json, report.md, report.html")
    return _interrupted(rep)


def _register_attribute(sub) -> None:
    from combviz.studies.commands import _common

    a = sub.add_parser("attribute", help="why the wear changes from design A to B: each "
                                         "difference applied alone to A and removed alone from "
                                         "B, per group dL, dV, dL*V, interval and motion path")
    a.add_argument("session_a", help="session of design A (e.g. sessions/ms9e_baseline.toml)")
    a.add_argument("session_b", help="session of design B (e.g. sessions/ms9eu_baseline.toml)")
    a.add_argument("--group", action="append", metavar="NAME=KEY[,KEY...]",
                   help="apply these differing key paths (or the tables holding them) as one "
                        "change NAME (repeatable; the rest keep the default grouping)")
    a.add_argument("--split-acoustics", action="store_true",
                   help="also split every change that moves the station pressures (F2, F3 "
                        "amplitude ratio and phase of the acoustic model) into its acoustic "
                        "part (the pressures alone) and its structural part (the rest, the "
                        "pressures held)")
    _common(a, out_help="output folder (default runs/attribute_<A>_vs_<B>)")
    a.set_defaults(func=cmd_attribute)


# ---------------------------------------------------------------- combviz correlate (issue 14)
def cmd_correlate(args) -> int:
    from combviz.correlate.analysis import Options
    from combviz.correlate.command import print_summary, run_correlate

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"correlate: {msg}", file=sys.stderr, flush=True)

    rep = run_correlate(args.session, args.measured, args.out, record=not args.no_record,
                        options=Options(max_offset_s=args.max_offset, reference=args.reference,
                                        tolerance=args.tolerance,
                                        min_assurance=args.min_assurance), say=say)
    print_summary(rep)
    return 0


def _register_correlate(sub) -> None:
    co = sub.add_parser("correlate", help="compare the model's accelerometers with measured "
                                          "signals: time offset, time histories, spectra, "
                                          "transfer ratios, RMS error, TRAC/FRAC per channel")
    co.add_argument("session", help="session file (the model) or a design file")
    co.add_argument("--measured", required=True, metavar="FILE",
                    help="measured signals: CSV ('time (s)', one column per channel named "
                         "like an accelerometer, unit in the header: m/s^2, g) or a .rrd")
    co.add_argument("--out", help="output folder (default runs/correlate_<session name>)")
    co.add_argument("--max-offset", type=float, default=None, metavar="S",
                    help="search the time offset within +-S seconds (default: half the "
                         "shorter record)")
    co.add_argument("--reference", metavar="CHANNEL",
                    help="transfer ratios against this channel (default: the first compared)")
    co.add_argument("--tolerance", type=float, default=0.10, metavar="X",
                    help="RMS and peak amplitude ratios flagged beyond 1 +- X (default 0.10)")
    co.add_argument("--min-assurance", type=float, default=0.9, metavar="X",
                    help="TRAC and FRAC flagged below X (default 0.9)")
    co.add_argument("--no-record", action="store_true",
                    help="do not write the model's recording.rrd")
    co.add_argument("--quiet", action="store_true")
    co.set_defaults(func=cmd_correlate)


def build_parser() -> argparse.ArgumentParser:
    from combviz.studies.commands import positive_int

    from combviz import __version__

    import textwrap

    from combviz.timings import help_lines

    timed = textwrap.fill(help_lines(), 95)  # combviz/timings.json, from bench-workflows
    p = argparse.ArgumentParser(prog="combviz", description=DESCRIPTION,
                                epilog=EPILOG + (f"\n\n{timed}" if timed else ""),
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"combviz {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           title="commands")
    r = sub.add_parser("run", help="simulate a session and write its results")
    r.add_argument("session", help="session file (sessions/*.toml) or a design file")
    r.add_argument("--out", help="output folder (default runs/<session name>)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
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
    _ensemble_args(r, "after the run, evaluate the session's calibration ensemble and report "
                      "each group's band (median, spread) beside the best fit")
    r.set_defaults(func=cmd_run)
    mo = sub.add_parser("modes", help="linearized modes of the installed assembly: frequencies, "
                        "mode shapes, body participation, where the operating frequency sits")
    mo.add_argument("session", help="session file (sessions/*.toml) or a design file")
    mo.add_argument("--out", help="output folder (default runs/<session name>_modes)")
    mo.add_argument("--max-hz", type=float, default=500.0, metavar="HZ",
                    help="report the modes below this frequency (default 500)")
    mo.add_argument("--release", default="", metavar="NAMES",
                    help="contacts or contact groups (comma-separated) linearized as sliding "
                         "whatever their equilibrium, e.g. hula_top,hula_side (the modes with "
                         "those junctions slipping)")
    mo.add_argument("--no-record", action="store_true", help="do not write DIR/recording.rrd")
    mo.set_defaults(func=cmd_modes)
    c = sub.add_parser("check", help="validate a session or design file")
    c.add_argument("session")
    c.set_defaults(func=cmd_check)
    d = sub.add_parser("designs", help="list built-in designs")
    d.set_defaults(func=cmd_designs)
    cp = sub.add_parser("compare", help="run two sessions and compare them like the study's design table")
    cp.add_argument("session_a")
    cp.add_argument("session_b")
    cp.add_argument("--out", help="output folder (default runs/compare_A_vs_B)")
    cp.add_argument("--quiet", action="store_true")
    _ensemble_args(cp, "evaluate each calibration-ensemble member on both sessions and report "
                       "the band of its paired change")
    cp.set_defaults(func=cmd_compare)
    k = sub.add_parser("calibrate", help="fit free parameters to target loads and velocities")
    k.add_argument("session")
    k.add_argument("--targets", required=True, help="targets TOML (e.g. assets/targets/ms9e.toml)")
    k.add_argument("--out", required=True, help="calibrated session file to write")
    k.add_argument("--workers", type=positive_int, default=None,
                   help="parallel runs (default: 2)")
    k.add_argument("--ensemble", type=int, default=0, metavar="N",
                   help="also keep N more parameter sets that fit within settings.tolerance")
    k.add_argument("--quiet", action="store_true")
    k.set_defaults(func=cmd_calibrate)
    b = sub.add_parser("bench", help="per-step cost of the MS9E (or a design) with its breakdown")
    b.add_argument("--json", action="store_true", help="print one JSON line")
    b.add_argument("--steps", type=positive_int, default=20000, help="timed steps per loop")
    b.add_argument("--repeat", type=positive_int, default=5,
                   help="repeats of the whole measurement: each figure is their median, with "
                        "each repeat's value and the spread in the JSON (default 5)")
    b.add_argument("--design", default="sessions/ms9e_baseline.toml",
                   help="session, design file or built-in design (default: the MS9E baseline)")
    b.set_defaults(func=cmd_bench)
    from combviz.studies.commands import register as register_studies

    register_studies(sub)  # cans, sweep, optimize, uq, bench-studies (on Dask)
    rp = sub.add_parser("replay", help="open a run's recording.rrd in the rerun viewer")
    rp.add_argument("file", help="a recording (DIR/recording.rrd)")
    rp.add_argument("--web", action="store_true",
                    help="serve the web viewer on 127.0.0.1 and print its URL")
    rp.add_argument("--port", type=int, default=None, help="web viewer port (default: a free one)")
    rp.set_defaults(func=cmd_replay)
    br = sub.add_parser("bench-record",
                        help="recording's share of run time and MB per simulated second")
    br.add_argument("session", nargs="?", default="sessions/ms9e_baseline.toml")
    br.add_argument("--record-rate", type=float, default=None, metavar="HZ")
    br.add_argument("--no-compare", action="store_true", help="skip the run without recording")
    br.add_argument("--first-frame", action="store_true",
                    help="also time the recording's first frame in the rerun web viewer "
                         "(headless Chromium, WebGL on SwiftShader)")
    br.add_argument("--json", action="store_true", help="print one JSON line")
    br.set_defaults(func=cmd_bench_record)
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
    from combviz.viewer.cli import register as register_viewer

    register_viewer(sub)  # serve: the interactive browser design session
    _register_attribute(sub)  # attribute: design-change attribution
    _register_correlate(sub)  # correlate: model accelerometers against a test
    _describe_commands(sub)
    if timed:
        sub.choices["run"].epilog = f"{timed}\n\n{sub.choices['run'].epilog}"
    return p


def _describe_commands(sub) -> None:
    """A command's --help opens with its one-line help (as a sentence) where it has no longer
    description, and lists the exit statuses like the main help."""
    helps = {a.dest: a.help for a in sub._choices_actions}
    for name, cp in sub.choices.items():
        if not cp.description and helps.get(name):
            h = helps[name]
            cp.description = h[0].upper() + h[1:] + ("" if h.endswith(".") else ".")
        if cp.epilog is None:
            cp.epilog = EPILOG.split("\n\n", 1)[1]
            cp.formatter_class = argparse.RawDescriptionHelpFormatter


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _error_log(exc: BaseException) -> Path | None:
    """Write the traceback of an unexpected exception to a log file in the temp folder (not
    among the user's files); its path, or None if even that fails."""
    import tempfile
    import traceback

    try:
        d = Path(tempfile.gettempdir()) / "combviz-errors"
        d.mkdir(parents=True, exist_ok=True)
        stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
        log = d / f"combviz-error-{stamp}-{os.getpid()}.log"
        log.write_text(f"combviz {' '.join(sys.argv[1:])}\n\n"
                       + "".join(traceback.format_exception(exc)), encoding="utf-8")
        return log
    except OSError:
        return None


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    """Run a command: bad input exits 2, a simulation that cannot go on 3, Ctrl-C (SIGINT) or
    SIGTERM 130, each with one line on stderr; an unexpected exception gives one line naming
    the log file that holds its traceback (exit 3), never a bare traceback.

    SIGINT is handled the same whether or not the parent ignored it: a shell starts a
    background job (``&``) with SIGINT ignored, the ignore is inherited across exec and Python
    then never raises KeyboardInterrupt, so Ctrl-C or ``kill -INT`` did nothing. ``main``
    installs Python's own handler explicitly (and SIGTERM's), and restores both on return."""
    import signal
    import threading

    parser = build_parser()
    args = parser.parse_args(argv)
    old_handlers = {}
    if threading.current_thread() is threading.main_thread():
        old_handlers = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
                        signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_interrupt)}
    try:
        return args.func(args)
    except InputError as exc:
        print(f"combviz: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_INPUT
    except CombvizError as exc:
        print(f"combviz: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_SIM
    except KeyboardInterrupt:
        print("combviz: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader of stdout went away (| head): nothing to say
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - no flush error at exit
        return 0
    except OSError as exc:  # a path, a permission, a full disk: the environment, not a bug
        what = f"{exc.filename}: " if exc.filename else ""
        print(f"combviz: error: {what}{_one_line(exc.strerror or exc)} (nothing half-written "
              "is left)", file=sys.stderr)
        return EXIT_INPUT
    except Exception as exc:  # a bug: one line, the traceback in a log file
        log = _error_log(exc)
        print(f"combviz: internal error: {type(exc).__name__}: {_one_line(exc)[:300]}"
              + (f" (traceback in {log})" if log else ""), file=sys.stderr)
        return EXIT_SIM
    finally:
        for sig, old in old_handlers.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def entry() -> None:
    """The ``combviz`` command (console script and ``python -m combviz.cli``): ``main``, then,
    when no other thread runs, the exit handlers and the process's exit without the
    interpreter's teardown (freeing every module of numba, PyBullet, rerun and matplotlib took
    about 1.2 s of a warm ``combviz run``, 2.4 s on the loaded machine). Everything is written
    and flushed by then; ``main`` itself returns normally (for callers in Python)."""
    import atexit
    import threading

    rc = main()
    if threading.active_count() > 1:  # a thread still running: the normal exit waits for it
        sys.exit(rc)
    for f in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):
            f.flush()
    atexit._run_exitfuncs()  # logging's, multiprocessing's, rerun's flush...
    os._exit(rc if isinstance(rc, int) else 1)


if __name__ == "__main__":
    entry()
