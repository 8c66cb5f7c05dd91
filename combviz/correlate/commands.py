"""``combviz correlate``: the model's accelerometers against measured signals (argparse part
and handler; the work is combviz.correlate.command); ``add_parser(subparsers, names)`` adds it."""

from __future__ import annotations

import sys

NAMES = ("correlate",)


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


def _add_correlate(sub) -> None:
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


PARSERS = {"correlate": _add_correlate}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
