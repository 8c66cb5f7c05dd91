"""``combviz serve``: the interactive browser design session (argparse part; imports nothing
heavy until the command runs)."""

from __future__ import annotations

import errno
import os
import sys

LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


def register(sub) -> None:
    """Add the ``serve`` subcommand to combviz's subparsers."""
    s = sub.add_parser(
        "serve", help="interactive design session in the browser (viser)",
        description="Start a browser app: change stop clearances, misalignment, seal, mount and "
                    "load values live and watch loads, wear and the inspection interval respond.")
    s.add_argument("session", nargs="?", default=None,
                   help="session or design file (default sessions/ms9e_baseline.toml)")
    s.add_argument("--host", default="127.0.0.1",
                   help="interface to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=8080, help="port (default 8080; 0 = any free port)")
    s.add_argument("--sessions", default="sessions",
                   help="folder that 'Save session' writes to and 'Load session' lists "
                        "(default sessions/)")
    s.add_argument("--record-dir", default=None,
                   help="folder for .rrd recordings (default runs/recordings/)")
    s.set_defaults(func=cmd_serve)


def check_bind(host: str, port: int) -> None:
    """Refuse, before anything starts, an address the server cannot listen on: a host name
    that does not resolve to an address of this machine, or a port in use (viser would try
    the next thousand ports and, when none binds, wait forever)."""
    import socket

    from combviz.errors import InputError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError, ValueError) as exc:
        raise InputError(f"cannot resolve the address ({exc})", key="--host", value=host,
                         expected="an address of this machine, e.g. 127.0.0.1 or 0.0.0.0"
                         ) from None
    errors = []
    for family, kind, proto, _, addr in infos:
        with socket.socket(family, kind, proto) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            try:
                s.bind(addr)
                return
            except OSError as exc:
                errors.append(exc)
    exc = errors[0] if errors else OSError("no address")
    if getattr(exc, "errno", None) == errno.EADDRINUSE:
        raise InputError(f"port {port} is in use", key="--port", value=port,
                         expected="a free port, or 0 for any free port")
    raise InputError(f"cannot listen on {host}:{port} ({exc.strerror or exc})", key="--host",
                     value=host, expected="an address of this machine, e.g. 127.0.0.1")


def cmd_serve(args) -> int:
    # one BLAS thread: the viewer's work is one simulation thread, and OpenBLAS's spinning
    # threads made the wear analysis ~8x slower on a busy 2-core machine (must precede numpy)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    from combviz.errors import InputError

    if not 0 <= args.port <= 65535:
        raise InputError("not a port number", key="--port", value=args.port, expected="0-65535")
    for key, folder in (("--sessions", args.sessions), ("--record-dir", args.record_dir)):
        if folder is not None and os.path.exists(folder) and not os.path.isdir(folder):
            raise InputError("is a file, not a folder", key=key, value=folder,
                             expected="a folder (created when first written)")
    check_bind(args.host, args.port)
    if args.host not in LOCAL_HOSTS:
        print(f"combviz: warning: binding to {args.host}: the app is reachable from other "
              "machines, without any authentication; anyone who reaches it can change the "
              "session and write session files (use --host 127.0.0.1 to keep it local)",
              file=sys.stderr)
    from combviz.viewer.app import serve

    def ready(app) -> None:
        print(f"combviz serve: open {app.url} in a browser (Ctrl-C to stop)", flush=True)

    app, sim = serve(args.session, host=args.host, port=args.port, sessions_dir=args.sessions,
                     record_dir=args.record_dir, block=True, on_ready=ready)
    if sim.error:
        print(f"combviz: error: the simulation thread stopped:\n{sim.error}", file=sys.stderr)
        return 3
    return 130 if app.interrupted else 0


NAMES = ("serve",)


def add_parser(subparsers, names=NAMES) -> None:
    """Add ``serve`` (the only command of the viewer) to combviz's subparsers."""
    if "serve" in names:
        register(subparsers)
