"""The ``combviz`` command exits without the interpreter's teardown (combviz.cli.entry): its
exit status, everything printed (also into a pipe) and the exit handlers are kept."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROG = ("import atexit, sys\n"
        "atexit.register(lambda: print('exit handler ran', flush=True))\n"
        "sys.argv = ['combviz', *sys.argv[1:]]\n"
        "from combviz.cli import entry\n"
        "entry()\n")


def _combviz(*args):
    return subprocess.run([sys.executable, "-c", PROG, *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_entry_keeps_output_status_and_exit_handlers():
    r = _combviz("designs")
    assert r.returncode == 0, r.stderr
    assert "ms9e" in r.stdout and r.stdout.rstrip().endswith("exit handler ran")
    bad = _combviz("run", "no_such_session.toml")
    assert bad.returncode == 2
    assert "no_such_session.toml" in bad.stderr and "exit handler ran" in bad.stdout
    # python -m combviz.cli is the same command
    m = subprocess.run([sys.executable, "-m", "combviz.cli", "designs"], cwd=REPO,
                       capture_output=True, text=True, timeout=300)
    assert m.returncode == 0 and m.stdout == r.stdout.replace("exit handler ran\n", "")
