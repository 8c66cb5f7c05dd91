"""``combviz replay`` (a recording in the rerun viewer) and ``combviz bench-record`` (what
recording costs a run); ``add_parser(subparsers, names)`` adds them."""

from __future__ import annotations

from combviz.console import print_result

NAMES = ("replay", "bench-record")


def cmd_replay(args) -> int:
    from combviz.record.replay import replay

    return replay(args.file, web=args.web, web_port=args.port)


def cmd_bench_record(args) -> int:
    from combviz.record.bench import run_record_bench

    result = run_record_bench(args.session, rate_hz=args.record_rate, compare=not args.no_compare,
                              first_frame=args.first_frame)
    return print_result(result, as_json=args.json)


def _add_replay(sub) -> None:
    rp = sub.add_parser("replay", help="open a run's recording.rrd in the rerun viewer")
    rp.add_argument("file", help="a recording (DIR/recording.rrd)")
    rp.add_argument("--web", action="store_true",
                    help="serve the web viewer on 127.0.0.1 and print its URL")
    rp.add_argument("--port", type=int, default=None, help="web viewer port (default: a free one)")
    rp.set_defaults(func=cmd_replay)


def _add_bench_record(sub) -> None:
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


PARSERS = {"replay": _add_replay, "bench-record": _add_bench_record}


def add_parser(subparsers, names=NAMES) -> None:
    """Add the commands ``names`` (of :data:`NAMES`) to combviz's subparsers."""
    for name in names:
        PARSERS[name](subparsers)
