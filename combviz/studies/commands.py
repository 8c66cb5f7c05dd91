"""The study subcommands of ``combviz`` (cans, sweep, optimize, uq, bench-studies):
argparse setup and printing.  ``register(sub)`` adds them to the main parser."""

from __future__ import annotations

import argparse
import json
import sys


def positive_int(text: str) -> int:
    """An argparse type: a whole number >= 1 (a worker count, a number of steps or points)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}")
    return n


def _int(text: str):
    """An argparse type that keeps a bad value for the command to refuse in one line."""
    try:
        return int(text)
    except ValueError:
        return text


def _float(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def _study_kw(args) -> dict:
    """The keywords every study's runner takes from the flags :func:`_common` adds."""
    return {"scheduler": args.scheduler, "workers": args.workers, "resume": args.resume,
            "quiet": args.quiet, "fresh": args.fresh, "force": args.force}


def _common(p: argparse.ArgumentParser, *, out_help: str) -> None:
    p.add_argument("--out", help=out_help)
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="run on this existing Dask cluster (default: a local cluster started "
                        "and stopped here)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="workers of the local cluster (default: one per core, at most 2)")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="keep the results in the output folder and run only the points not "
                            "done (lines that are not results are moved to "
                            "results.quarantine-<UTC>.jsonl)")
    again.add_argument("--fresh", action="store_true",
                       help="start over in an output folder that holds results: the old "
                            "results.jsonl is kept aside as results.replaced-<UTC>.jsonl "
                            "(without --resume or --fresh such a folder is refused)")
    p.add_argument("--force", action="store_true",
                   help="write into a study folder that belongs to another study (its marker "
                        "names another study file; for cans and frequency-sweep another "
                        "session, for attribute another pair of sessions): with --resume its "
                        "results there are reused, with --fresh kept aside")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _h(x) -> str:
    if x is None:
        return "-"
    if x == float("inf"):
        return "never"
    return f"{x:,.0f}"


def _done_line(rep: dict, what: str) -> str:
    s = rep.get("stats")
    parts = [f"{rep.get('computed', 0)} computed"]
    if rep.get("skipped"):
        parts.append(f"{rep['skipped']} resumed from earlier")
    if rep.get("failed"):
        parts.append(f"{rep['failed']} failed (recorded with their errors)")
    wall = rep.get("wall_s") or (s.wall_s if s else 0.0)
    return f"{what}: {', '.join(parts)} in {wall:.1f} s"


def _interrupted(rep: dict) -> int:
    if rep.get("interrupted"):
        print("interrupted: the results so far are written; rerun with --resume to finish",
              file=sys.stderr)
        return 130
    if rep.get("lost"):
        print(f"combviz: {rep['lost']} points got no result (the scheduler was lost?); the "
              "results so far are written: rerun with --resume to finish", file=sys.stderr)
        return 3
    return 0


def _mm(x) -> str:
    return "-" if x is None else f"{x:.3f}"


def cmd_cans(args) -> int:
    from combviz.outdir import default_dir
    from combviz.design.load import load_session
    from combviz.studies.cans import run_cans

    out = args.out
    if out is None:  # the session's name names the folder (the cans settle, not this)
        sess = load_session(args.session, install=False)
        out = default_dir(sess.name, file=sess.path or sess.design_path, fmt="{}_cans")
    rep = run_cans(args.session, out, **_study_kw(args),
                   named=args.out is None)
    print(_done_line(rep, f"{rep['cans']} can positions"))
    print(f"  {'can':>3} {'clock':>5} {'hula mm':>8} {'hula h':>9} {'hula':>7} {'seal mm':>8} "
          f"{'seal h':>9} {'seal':>7} {'nozzle mm':>9} {'nozzle h':>9} {'nozzle':>7} "
          f"{'stops mm':>8} {'stops h':>9} {'stops':>7} {'interval h':>10}  set by")
    for r in rep["cans_table"]:
        if r["error"]:
            print(f"  {r['position']:>3} {r['clock']:>5}  failed: {r['error']}")
            continue
        print(f"  {r['position']:>3} {r['clock']:>5} {_mm(r['hula_wear_depth_mm']):>8} "
              f"{_h(r['hula_life_h']):>9} {r['hula_severity']:>7} "
              f"{_mm(r['floating_seal_wear_depth_mm']):>8} "
              f"{_h(r['floating_seal_life_h']):>9} {r['floating_seal_severity']:>7} "
              f"{_mm(r['nozzle_wear_depth_mm']):>9} {_h(r['nozzle_life_h']):>9} "
              f"{r['nozzle_severity']:>7} {_mm(r['liner_stop_wear_depth_mm']):>8} "
              f"{_h(r['liner_stop_life_h']):>9} {r['liner_stop_severity']:>7} "
              f"{_h(r['inspection_interval_h']):>10}  "
              f"{r['interval_set_by'] or '-'}")
        print(f"        verdict: {r.get('verdict') or '-'}"
              + (f"; flags: {r['flags']}" if r.get("flags") else ""))
    print("  " + rep["severity_rule"].replace("\n", " "))
    print(f"  most hula wear at cans {rep['by_hula_hours'][:3]}, most floating-seal wear at cans "
          f"{rep['by_floating_seal_hours'][:3]}, most nozzle wear at cans "
          f"{rep['by_nozzle_hours'][:3]}, shortest computed interval at cans "
          f"{rep['by_interval'][:3]}")
    if rep.get("not_valid"):  # ranked above with the rest: say which figures do not stand
        print(f"  NOT VALID at cans {rep['not_valid']} ({len(rep['not_valid'])} of "
              f"{rep['computed']}): their figures do not stand, see each can's verdict; a ranking "
              "among them is not a finding")
    print(f"  wrote {out}/cans.csv, cans.parquet, cans.json, cans.md (why), can_ring.png, "
          "report.md, report.html")
    return _interrupted(rep)


def cmd_sweep(args) -> int:
    from combviz.studies.sweep import run_sweep

    rep = run_sweep(args.study, args.out, **_study_kw(args))
    print(_done_line(rep, f"sweep of {rep['points']} points ({rep['design']})"))
    b = rep.get("best_interval")
    if b:
        vals = ", ".join(f"{k} = {v:.4g}" for k, v in b["params"].items())
        print(f"  longest inspection interval {b['inspection_interval_h']:,.0f} h at {vals}")
    big = sorted((e for e in rep["effects"] if e.get("change_pct") is not None),
                 key=lambda e: -abs(e["change_pct"]))[:6]
    if big:
        print("  largest effects (low -> high end of the parameter, % of the sweep mean):")
        for e in big:
            print(f"    {e['label']:<28} {e['group']:<14} {e['quantity']:<15} "
                  f"{e['change_pct']:+8.1f} %")
    for e in rep["errors"][:5]:
        print(f"  failed {e['id']}: {e['error']}")
    print(f"  wrote {rep['out']}/sweep.csv, sweep.parquet, effects.csv, tornado.png, sweep.json, "
          "report.md, report.html")
    return _interrupted(rep)


def cmd_optimize(args) -> int:
    from combviz.studies.optimize import run_optimize

    rep = run_optimize(args.study, args.out, **_study_kw(args),
                       session_out=args.session_out)
    o = rep["objective"]
    print(f"{o['sense']} {o['quantity']}: {rep['evaluations']} designs ({rep['computed']} run, "
          f"{rep['skipped']} resumed, {rep['failed']} failed) in {rep['wall_s']:.1f} s; "
          f"{rep['optimizer']}")
    b0 = rep["baseline"]
    bval = "-" if b0["objective"] is None else f"{b0['objective']:.6g}"
    print(f"  baseline: {o['quantity']} = {bval} "
          f"({'feasible' if b0['feasible'] else 'violates a constraint'})")
    best = rep["best"]
    if best is None:
        print("  no feasible design found")
    else:
        imp = best["improvement_pct"]
        print(f"  best:     {o['quantity']} = {best['objective']:.6g}"
              + (f" ({imp:+.1f} % against the baseline)" if imp is not None else "")
              + (" (the baseline itself)" if best["is_baseline"] else ""))
        for k, v in best["params"].items():
            print(f"    {k} = {v:.6g}")
        for k, v in best["constraints"].items():
            print(f"    constraint {k} = {'-' if v is None else f'{v:.6g}'}")
        print(f"  wrote {rep['session_file']}")
    print(f"  wrote {rep['out']}/optimize.csv, optimize.parquet, optimize.json, convergence.png, "
          "report.md, report.html")
    return _interrupted(rep)


def cmd_uq(args) -> int:
    from combviz.studies.uq import run_uq

    rep = run_uq(args.study, args.out, **_study_kw(args))
    print(f"{rep['samples']} samples: {rep['ran']} ran, {rep['failed']} failed "
          f"({rep['computed']} computed, {rep['skipped']} resumed) in {rep['wall_s']:.1f} s")
    print(f"  {'component':<34} {'P(limit < ' + _h(rep['interval_h']) + ' h)':>20} {'95 % CI':>13}"
          f" {'P5 h':>8} {'P50 h':>8} {'P95 h':>8}")
    rows = list(rep["components"].items()) + [("inspection interval (first limit)",
                                                rep["inspection_interval"])]
    for name, d in rows:
        ci = d["ci95"] or [float("nan")] * 2
        p = "-" if d["p_exceed"] is None else f"{d['p_exceed']:.3f}"
        print(f"  {name:<34} {p:>20} {ci[0]:6.3f}-{ci[1]:.3f} {_h(d['p5_h']):>8} "
              f"{_h(d['p50_h']):>8} {_h(d['p95_h']):>8}")
    print(f"  interval set by: {rep['interval_set_by']}")
    print(f"  wrote {rep['out']}/uq.csv, uq.parquet, uq.json, uq_hist.png, report.md, "
          "report.html")
    return _interrupted(rep)


def cmd_frequency_sweep(args) -> int:
    from combviz.studies.fsweep_run import run_frequency_sweep

    rep = run_frequency_sweep(args.session, args.out, f_from=args.f_from, f_to=args.f_to,
                              points=args.points, refine=args.refine, band_pct=args.band,
                              cycles=args.cycles, harmonics=args.harmonics,
                              **_study_kw(args),
                              modes=None if args.no_modes else "installed")
    print(_done_line(rep, f"frequency sweep of {rep['points']} frequencies "
                          f"({rep['from_hz']:g}-{rep['to_hz']:g} Hz)"))
    print("  " + rep["verdict_text"])
    if rep.get("modes"):
        print("  modes of the installed assembly (junctions stuck): " + "; ".join(
            f"{m['frequency_hz']:.4g} Hz {m['label'].replace(' (junctions stuck)', '')}"
            for m in rep["modes"][:6]))
    elif rep.get("modes_note"):
        print("  " + rep["modes_note"])
    for p in rep["peaks"][:8]:
        q = {"rubbing_velocity_m_s": "V", "lv_w": "L*V"}[p["quantity"]]
        print(f"  peak of {q:<3} {p['group']:<14} at {p['frequency_hz']:8.4g} Hz "
              f"({p['offset_pct']:+6.1f} % from {rep['operating_hz']:g} Hz)"
              + (f", {p['ratio_to_f0']:.3g}x its value at {rep['operating_hz']:g} Hz"
                 if p.get("ratio_to_f0") else ""))
    for e in rep["errors"][:5]:
        print(f"  failed at {e['frequency_hz']:g} Hz: {e['error']}")
    print(f"  wrote {rep['out']}/frequency_sweep.md, .html, .csv, .json, "
          f"{len(rep['figures'])} figures")
    return _interrupted(rep)


def cmd_bench_studies(args) -> int:
    from combviz.errors import InputError
    from combviz.studies.bench import bench_lhs, bench_studies
    from combviz.studies.study import MAX_POINTS

    if args.points > MAX_POINTS:  # sized before a point is made (docs/studies.md, Sizing)
        raise InputError(f"{args.points:,} points is more than the limit of {MAX_POINTS:,} "
                         "(docs/studies.md, Sizing)", key="--points", value=args.points,
                         expected=f"at most {MAX_POINTS:,} points")
    if args.lhs is not None:
        rep = bench_lhs(args.lhs or None, points=args.points, workers=max(args.workers_list),
                        quiet=not args.progress)
        if args.json:
            print(json.dumps(rep))
            return 0
        b = ", ".join(f"{k} {v:.3f}" for k, v in rep["cpu_s_per_point_breakdown"].items())
        print(f"Latin hypercube of {rep['points']} designs of {rep['study']} on "
              f"{rep['workers']} worker(s): {rep['wall_s']:.1f} s, "
              f"{rep['points_per_min']:.0f} points/min, {rep['cpu_s_per_point']:.3f} CPU s a "
              f"point ({b}); {rep['failed']} failed")
        return 0
    rep = bench_studies(points=args.points, duration_s=args.duration,
                        workers=tuple(args.workers_list), repeat=args.repeat,
                        quiet=not args.progress)
    if args.json:
        print(json.dumps(rep))
        return 0
    print(f"{rep['points']} points of {rep['duration_s']:g} s each, best and median of "
          f"{rep['repeat']} alternating batches ({rep['session']})")
    for r in rep["runs"]:
        walls = ", ".join(f"{w:.1f}" for w in r["wall_s"])
        share = ", ".join(f"{x:.2f}" for x in r["core_share_per_worker"])
        b = ", ".join(f"{k} {v:.3f}" for k, v in r["cpu_s_per_point_breakdown"].items())
        print(f"  {r['workers']} worker(s): {r['points_per_s']:.3f} points/s best "
              f"({r['points_per_min']:.0f}/min), {r['points_per_s_median']:.3f} median "
              f"(batches {walls} s; share of a core per worker {share}); "
              f"{r['cpu_s_per_point']:.3f} CPU s a point ({b})"
              + (f"  errors: {r['errors']}" if r["errors"] else ""))
    if "speedup_2_vs_1" in rep:
        print(f"  2 workers against 1: {rep['speedup_2_vs_1']:.2f}x (best), "
              f"{rep['speedup_2_vs_1_median']:.2f}x (median)")
    return 0


def register(sub) -> None:
    """Add the study subcommands to ``sub`` (the main parser's subparsers)."""
    c = sub.add_parser("cans", help="run a session at every can position of the ring "
                                    "(hula and nozzle wear per can, severity, ring figure)")
    c.add_argument("session",
                   help="session of a combustor design (e.g. sessions/ms9e_baseline.toml)")
    _common(c, out_help="output folder (default runs/<session>_cans)")
    c.set_defaults(func=cmd_cans)
    s = sub.add_parser("sweep", help="grid / Latin-hypercube sweep of a study file "
                                     "(CSV, Parquet, tornado chart)")
    s.add_argument("study", help="study file (e.g. sessions/stops_sweep.toml)")
    _common(s, out_help="output folder (default runs/<study name>)")
    s.set_defaults(func=cmd_sweep)
    o = sub.add_parser("optimize", help="optimize a study's objective under its constraints "
                                        "(differential evolution, parallel)")
    o.add_argument("study", help="study file with [objective] (e.g. sessions/stops_optimize.toml)")
    _common(o, out_help="output folder (default runs/<study name>)")
    o.add_argument("--session-out", help="best design's session file "
                                         "(default OUT/<study name>_best.toml)")
    o.set_defaults(func=cmd_optimize)
    u = sub.add_parser("uq", help="tolerance Monte Carlo of a study file (hours to limit, "
                                  "probability of exceeding each limit)")
    u.add_argument("study",
                   help="study file with design = \"mc\" (e.g. sessions/tolerance_uq.toml)")
    _common(u, out_help="output folder (default runs/<study name>)")
    u.set_defaults(func=cmd_uq)
    fs = sub.add_parser("frequency-sweep",
                        help="drive the session at each frequency of a range: L, V, L*V per "
                             "group and body amplitudes against frequency, and whether the "
                             "operating frequency sits near a resonance")
    fs.add_argument("session", help="session or design (e.g. sessions/ms9e_baseline.toml)")
    fs.add_argument("--from", dest="f_from", default="50", metavar="HZ",
                    help="lowest drive frequency (default 50 Hz; '50 Hz' also)")
    fs.add_argument("--to", dest="f_to", default="400", metavar="HZ",
                    help="highest drive frequency (default 400 Hz)")
    fs.add_argument("--points", type=_int, default=36,
                    help="evenly spaced frequencies before refinement (default 36)")
    fs.add_argument("--refine", type=_int, default=3,
                    help="rounds halving the spacing beside each peak (default 3)")
    fs.add_argument("--band", type=_float, default=10.0, metavar="PCT",
                    help="a peak within this many percent of the operating frequency is near "
                         "it (default 10)")
    fs.add_argument("--cycles", type=_int, default=None,
                    help="steady cycles per point (default: the session's)")
    fs.add_argument("--harmonics", default="scale", metavar="scale|fundamental",
                    help="scale: every harmonic moves with the fundamental (default); "
                         "fundamental: only the harmonics at the operating frequency move")
    fs.add_argument("--no-modes", action="store_true",
                    help="do not compute the installed assembly's modes to mark on the curves "
                         "(combviz modes, junctions stuck; a few seconds)")
    _common(fs, out_help="output folder (default runs/<session>_fsweep)")
    fs.set_defaults(func=cmd_frequency_sweep)
    b = sub.add_parser("bench-studies", help="study throughput on 1 and 2 local Dask workers")
    b.add_argument("--points", type=positive_int, default=12, help="points per run (default 12)")
    b.add_argument("--duration", type=float, default=0.4, help="simulated seconds per point")
    b.add_argument("--workers-list", type=positive_int, nargs="+", default=[1, 2],
                   help="cluster sizes to time (default 1 2)")
    b.add_argument("--repeat", type=positive_int, default=2,
                   help="timed batches per cluster size, alternating (default 2)")
    b.add_argument("--lhs", nargs="?", const="", default=None, metavar="STUDY",
                   help="time one Latin hypercube of --points designs over the study's "
                        "parameters (default sessions/stops_sweep.toml) on the largest "
                        "--workers-list size, e.g. --lhs --points 1000")
    b.add_argument("--json", action="store_true", help="print one JSON line")
    b.add_argument("--progress", action="store_true", help="show progress bars")
    b.set_defaults(func=cmd_bench_studies)


# ---------------------------------------------------------------- combviz attribute (issue 10)
def cmd_attribute(args) -> int:
    from combviz.studies.attribute import run_attribute

    rep = run_attribute(args.session_a, args.session_b, args.out, groups=args.group,
                        split_acoustics=args.split_acoustics,
                        **_study_kw(args))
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


def _add_attribute(sub) -> None:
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


# register() adds these, in this order; attribute is added on its own (after serve in --help)
STUDY_COMMANDS = ("cans", "sweep", "optimize", "uq", "frequency-sweep", "bench-studies")
NAMES = (*STUDY_COMMANDS, "attribute")


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers: the study
    commands come together (``register``)."""
    if any(n in STUDY_COMMANDS for n in names):
        register(subparsers)
    if "attribute" in names:
        _add_attribute(subparsers)
