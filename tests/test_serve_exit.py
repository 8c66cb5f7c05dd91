"""`combviz serve` stopped by Ctrl-C (SIGINT) or SIGTERM exits 130, as its --help and every other
command say (issue 25, item 6: it exited 0)."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
import urllib.request

import pytest
from conftest import short_session
from test_cli_help import _env, _read_until, _stop


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_serve_stopped_by_a_signal_exits_130(tmp_path, sig):
    session = short_session(tmp_path)
    port = _free_port()
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "serve", str(session), "--port",
                          str(port), "--sessions", str(tmp_path / "s")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(),
                         cwd=tmp_path)
    try:
        _read_until(p.stdout, "Ctrl-C to stop", timeout_s=120)
        # serving: the page answers (a signal before that stops the start-up instead, which
        # exits 130 by another path)
        t_end = time.monotonic() + 120
        while time.monotonic() < t_end:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5):
                    break
            except OSError:
                time.sleep(0.2)
        time.sleep(1.0)  # inside serve's wait loop
        p.send_signal(sig)
        try:
            _, err = p.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            pytest.fail(f"combviz serve ignored {sig.name}")
    finally:
        _stop(p)
    assert p.returncode == 130, (p.returncode, err)
    assert "Traceback" not in err
