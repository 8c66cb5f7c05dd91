"""``combviz modes``: the linearized modes of the installed assembly (argparse part and
handler); ``add_parser(subparsers, names)`` adds it."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from combviz.errors import InputError

NAMES = ("modes",)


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
    clean_debris(out, "modes")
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


def _add_modes(sub) -> None:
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


PARSERS = {"modes": _add_modes}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
