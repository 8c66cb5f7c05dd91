"""``combviz replay FILE.rrd``: open a recording in the rerun viewer that ships with
rerun-sdk (its ``rerun_cli`` binary, else ``python -m rerun``) — native where a display
exists, else (or with ``--web``) the web viewer served on 127.0.0.1, whose URL is printed.
Ctrl-C (SIGINT, also when started in the background) or SIGTERM stops the viewer and exits 0."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from urllib.parse import quote

from combviz.children import die_with_parent
from combviz.errors import CombvizError, InputError

RRD_MAGIC = b"RRF2"  # the first bytes of an .rrd stream


def has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def free_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def web_url(host: str, web_port: int, grpc_port: int) -> str:
    proxy = f"rerun+http://{host}:{grpc_port}/proxy"
    return f"http://{host}:{web_port}/?url={quote(proxy, safe='')}"


def _viewer_binary() -> str | None:
    """The rerun viewer binary that rerun-sdk ships (``rerun_cli/rerun``), if present: run
    directly it is one process, which can be tied to ours (``python -m rerun`` is a wrapper
    that starts it as a child)."""
    if os.environ.get("RERUN_CLI_PATH"):
        return os.environ["RERUN_CLI_PATH"]
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")  # located, not imported
    if spec is None or not spec.origin:
        return None
    b = Path(spec.origin).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
    return str(b) if sys.platform != "darwin" and b.is_file() and os.access(b, os.X_OK) else None


def viewer_command(path: Path, *, web: bool, host: str = "127.0.0.1", web_port: int = 0,
                   grpc_port: int = 0) -> list[str]:
    exe = _viewer_binary()
    cmd = [exe, str(path)] if exe else [sys.executable, "-m", "rerun", str(path)]
    if web:
        cmd += ["--web-viewer", "--bind", host, "--web-viewer-port", str(web_port),
                "--port", str(grpc_port)]
    return cmd


def check_rrd(path: Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise InputError("recording not found", file=str(path), expected="an .rrd file")
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head != RRD_MAGIC:
        raise InputError("not a rerun recording", file=str(path), value=head.hex(),
                         expected="an .rrd file (as `combviz run` writes)")
    problem = verify_rrd(path)
    if problem is not None:
        raise InputError(f"rerun cannot read this recording ({problem})", file=str(path),
                         expected="an .rrd file that `rerun rrd verify` accepts (as `combviz "
                                  "run` writes)")
    return path


# `rerun rrd verify` reads a small recording in some 30 ms and a large one in seconds; one
# that takes longer than this is opened unverified (the viewer says what it cannot read)
VERIFY_TIMEOUT_S = 120.0


def _verifier() -> list[str]:
    """rerun's own CLI (the rerun-sdk's ``rerun_cli`` binary, else ``python -m rerun``): not
    RERUN_CLI_PATH, which names the viewer to start (a test's stand-in may be no rerun)."""
    import importlib.util

    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        b = Path(spec.origin).parent / ("rerun.exe" if sys.platform == "win32" else "rerun")
        if b.is_file() and os.access(b, os.X_OK):
            return [str(b)]
    return [sys.executable, "-m", "rerun"]


def verify_rrd(path: Path) -> str | None:
    """Why rerun's reader rejects ``path`` (``rerun rrd verify``'s last error line), or None
    when it accepts it, or when it cannot be asked (no rerun CLI, or no answer within
    VERIFY_TIMEOUT_S)."""
    try:
        r = subprocess.run([*_verifier(), "rrd", "verify", str(path)], capture_output=True,
                           text=True, errors="replace", timeout=VERIFY_TIMEOUT_S,
                           stdin=subprocess.DEVNULL)
    except (OSError, subprocess.TimeoutExpired):
        return None
    if r.returncode == 0:
        # a file of a header and nothing else passes, as "0 files verified": no recording
        return ("it holds no data: `rerun rrd verify` verified 0 files"
                if re.search(r"(^|\s)0 files verified", r.stdout + r.stderr) else None)
    lines = [ln.strip() for ln in (r.stderr + r.stdout).splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith("Error: Verification failed")] or lines
    errs = [ln for ln in lines if ln.startswith("Error")] or lines or [f"exit {r.returncode}"]
    msg = errs[-1]
    return msg if len(msg) <= 300 else msg[:297] + "..."


def replay(path: str | Path, *, web: bool = False, web_port: int | None = None,
           grpc_port: int | None = None, out=None) -> int:
    """Open ``path`` in the viewer and wait until it is closed (or Ctrl-C)."""
    out = out or sys.stdout
    path = check_rrd(Path(path))
    if not web and not has_display():
        print("combviz: no display here (DISPLAY / WAYLAND_DISPLAY unset): serving the web "
              "viewer instead", file=sys.stderr)
        web = True
    host = "127.0.0.1"
    if web:
        web_port = web_port or free_port(host)
        grpc_port = grpc_port or free_port(host)
    cmd = viewer_command(path, web=web, host=host, web_port=web_port or 0,
                         grpc_port=grpc_port or 0)
    # `python -m rerun` starts the viewer binary as its own child: run it in a new session so
    # that stopping the replay stops the whole group, not just the wrapper (which would orphan
    # a viewer serving on its ports)
    # On Linux the viewer also gets SIGTERM when this process dies, however it dies (a SIGKILL
    # leaves no chance to stop the group; an orphaned web viewer once spun a core for 20 min)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL if web else None,
                            stderr=subprocess.DEVNULL if web else None, start_new_session=True,
                            preexec_fn=(die_with_parent(os.getpid()) if sys.platform == "linux"
                                        else None))
    # Ctrl-C or SIGTERM stops the replay and its viewer group. SIGINT's handler is installed
    # here, not inherited: a replay started in the background (a shell's `&`) has SIGINT
    # ignored, and with the ignore in place Python never raises KeyboardInterrupt
    old = {}
    if threading.current_thread() is threading.main_thread():
        old = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
               signal.SIGTERM: signal.signal(signal.SIGTERM, _raise_interrupt)}
    try:
        if web:
            url = web_url(host, web_port, grpc_port)
            _wait_listening(host, web_port, proc)
            print(f"rerun web viewer for {path}: {url}", file=out, flush=True)
        print("(Ctrl-C to stop)", file=out, flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        print("combviz replay: stopped, the viewer is closed", file=sys.stderr, flush=True)
        return 0
    finally:
        _stop_group(proc)
        for sig, handler in old.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def _stop_group(proc) -> None:
    """Terminate the viewer's process group (wrapper and binary), then kill what is left."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            return
        try:
            proc.wait(timeout=5)
            # the wrapper is gone; give the group a moment, then make sure of it
            time.sleep(0.2)
            os.killpg(proc.pid, signal.SIGKILL)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            continue
        return


def _wait_listening(host: str, port: int, proc, timeout_s: float = 20.0) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if proc.poll() is not None:
            raise CombvizError(f"the rerun viewer exited with status {proc.returncode}")
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.1)
    raise CombvizError(
        f"the rerun web viewer did not listen on {host}:{port} within {timeout_s:g} s")
