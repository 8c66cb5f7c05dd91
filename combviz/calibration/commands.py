"""``combviz calibrate`` (argparse part and handler) and the ``--ensemble`` options of the
commands that evaluate a calibration ensemble; ``add_parser(subparsers, names)`` adds it."""

from __future__ import annotations

import argparse
import sys

from combviz.studies.commands import positive_int

NAMES = ("calibrate",)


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


def ensemble_args(p: argparse.ArgumentParser, help_text: str) -> None:
    """--ensemble, --scheduler, --workers: a command that evaluates the session's calibration
    ensemble (run, compare)."""
    p.add_argument("--ensemble", action="store_true", help=help_text)
    p.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="with --ensemble: run the members on this Dask cluster (default: a local "
                        "cluster started and stopped here)")
    from combviz.studies.commands import positive_int

    p.add_argument("--workers", type=positive_int, default=None,
                   help="with --ensemble: workers of the local cluster (default: one per core, "
                        "at most 2)")


def _add_calibrate(sub) -> None:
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


PARSERS = {"calibrate": _add_calibrate}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
