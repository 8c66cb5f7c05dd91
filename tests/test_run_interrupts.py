"""Issue 25, item 3 (the run side): interrupts on ``run`` never lose computed work.

A real child process (``python -m combviz.cli run``) and real SIGINTs on a short run of the
liner_tp_demo (60 contacts with wear specs; its steady window starts at 0.5 s, so an
interruption a few seconds in has window means and wear to compute): the first SIGINT puts
summary.json, contacts.csv and timeseries.npz in place at once and says so; a second SIGINT
while the rest (wear, report, recording) is written keeps what is in place, the summary and
the marker naming what is missing, exit 130."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _read_until(stream, word: str, timeout: float = 180.0) -> str:
    buf = ""
    t_end = time.monotonic() + timeout
    while word not in buf and time.monotonic() < t_end:
        c = stream.read(1)
        if not c:
            break
        buf += c
    return buf


def _start(cwd: Path, out: Path, *args: str) -> subprocess.Popen:
    """``combviz run lt.toml --out OUT`` as a child in its own process group (signals go to
    the group), its stderr read as it comes."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "combviz.cli", "run", "lt.toml", "--out",
                             str(out), *args], cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)


def _reap(p: subprocess.Popen) -> None:
    """The child gone and its pipes closed, also when an assertion failed early (an open pipe's
    ResourceWarning fails the worker's next test)."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    p.wait(timeout=60)
    for fh in (p.stdout, p.stderr):
        fh.close()


def test_a_second_ctrl_c_while_the_rest_is_written_keeps_the_summary(tmp_path):
    (tmp_path / "lt.toml").write_text(
        'name = "lt"\ndesign = "liner_tp_demo"\n[run]\nduration_s = 30.0\nramp_s = 0.05\n'
        "steady_window_s = 29.5\n")  # long enough to be interrupted (~1.4 GB: within the limit)
    out = tmp_path / "lt_out"
    p = _start(tmp_path, out)
    try:
        err = _read_until(p.stderr, "simulating")
        # past the window's start (0.5 s of simulated time at about 1x real time, loaded)
        time.sleep(4.0)
        os.killpg(p.pid, signal.SIGINT)
        t_first = time.monotonic()
        err += _read_until(p.stderr, "combviz: writing ")
        # the "within 2 s", as a generous bound: the summary is in place
        assert (out / "summary.json").is_file(), err
        assert time.monotonic() - t_first < 10.0, err
        first = json.loads((out / "summary.json").read_text())
        assert first["interrupted"] is True and first["incomplete"]["missing"], first.keys()
        assert "interrupted: " in err and "summary.json" in err and "timeseries.npz" in err
        os.killpg(p.pid, signal.SIGINT)  # the second, while the rest is written
        more_out, more_err = p.communicate(timeout=120)
    finally:
        _reap(p)
    err += more_err
    assert p.returncode == 130, err
    assert "Traceback" not in err + more_out
    summ = json.loads((out / "summary.json").read_text())
    assert summ["interrupted"] is True and summ["settings"]["steps"] > 0
    missing = summ["incomplete"]["missing"]
    assert missing and set(missing) <= {"wear", "report", "recording.rrd"}
    files = sorted(x.name for x in out.iterdir() if not x.name.startswith("."))
    assert {"summary.json", "contacts.csv", "timeseries.npz"} <= set(files)
    mark = json.loads((out / ".combviz-run").read_text())
    assert mark["files"] == files and mark["missing"] == missing
    if "report" in missing:
        assert "report.md" not in files
    if "recording.rrd" in missing:
        assert "recording.rrd" not in files
    assert "interrupted again while writing" in err
    assert not list(out.glob(".combviz-partial-*"))  # nothing half-written left
    # the time series is there and whole (numpy reads every array of the steps written)
    import numpy as np

    with np.load(out / "timeseries.npz") as ts:
        assert len(ts["t_s"]) > 0 and ts["load_n"].shape[0] == len(ts["t_s"])


def test_a_second_ctrl_c_while_the_summary_is_written_waits_for_it(tmp_path):
    """A second SIGINT while the first's summary and time series are being written (seen as
    its files appear in the assembly folder) is held back until they are committed, then
    stops the rest: nothing is lost.
    (Two SIGINTs sent closer together reach Python as one while a numba block runs.)
    30 s preallocated at 2 kHz: 0.8 GB, a tenth of it used."""
    (tmp_path / "lt.toml").write_text(
        'name = "lt"\ndesign = "liner_tp_demo"\n[run]\nduration_s = 30.0\nramp_s = 0.05\n'
        "steady_window_s = 29.5\nsample_rate_hz = 2000.0\n")
    out = tmp_path / "lt_out"
    p = _start(tmp_path, out, "--no-record")
    try:
        err = _read_until(p.stderr, "simulating")
        time.sleep(3.0)
        os.killpg(p.pid, signal.SIGINT)
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and p.poll() is None and not (
                list(out.glob(".combviz-partial-*/contacts.csv"))
                or list(out.glob(".combviz-partial-*/.timeseries.npz.*"))
                or (out / "summary.json").exists()):
            time.sleep(0.005)
        os.killpg(p.pid, signal.SIGINT)
        more_out, more_err = p.communicate(timeout=120)
    finally:
        _reap(p)
    err += more_err
    assert p.returncode == 130, err
    assert "Traceback" not in err + more_out
    summ = json.loads((out / "summary.json").read_text())
    assert summ["interrupted"] is True and summ["incomplete"]["missing"], err
    files = sorted(x.name for x in out.iterdir() if not x.name.startswith("."))
    assert {"summary.json", "contacts.csv", "timeseries.npz"} <= set(files)
    assert json.loads((out / ".combviz-run").read_text())["files"] == files
    assert "interrupted again while writing" in err
