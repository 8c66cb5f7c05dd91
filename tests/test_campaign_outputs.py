"""The hostile-but-fair campaign of issue 12, output half (tests/test_campaign_inputs.py holds
the input half): output paths, names from files that point elsewhere, folders combviz did not
write, bind failures, worker counts, interrupts, kills and a full disk, across every command.

Each table case runs ``combviz`` in a fresh workspace holding a user's
``precious/thesis.txt`` and a plain file ``afile``, and asserts the exit status, one line on
stderr naming the key and the value, no traceback, and (for a refusal) that nothing at all was
written or changed anywhere in the workspace or beside it; a case that succeeds may write only
inside its output folder.  Every run is a 1 kg oscillator for 0.1 s (no contacts, no
recording) or is refused before it starts.  The table's cases run ``combviz.cli.main(argv)`` in
this process (conftest's ``run_main``: the workspace as working directory, file descriptors 1
and 2 captured), except those of SUBPROCESS, which run ``python -m combviz.cli`` as a child: a
server that binds (and could block) and a Dask client; the faults (signals, kills) are children.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import tomli_w
from conftest import tree_snapshot as snapshot

REPO = Path(__file__).resolve().parents[1]
SESSIONS = REPO / "sessions"
TARGETS = REPO / "assets" / "targets" / "ms9e.toml"
TINY_RUN = {"duration_s": 0.1, "ramp_s": 0.01, "steady_window_s": 0.05}
THESIS = "four years of work\n"


# ------------------------------------------------------------------------------ workspace


def _session(ws: Path, fname: str, name: str | None = None, design: str = "oscillator",
             run: dict | None = None) -> Path:
    data = {"design": design, "run": run or TINY_RUN}
    if name is not None:
        data["name"] = name
    p = ws / fname
    p.write_text(tomli_w.dumps(data))
    return p


def _study(ws: Path, fname: str, **kw) -> Path:
    data = {"session": "osc.toml",
            "parameters": {"joints.rail.stiffness": {"levels": [5000.0, 10000.0], "min": 5000.0,
                                                     "max": 10000.0, "unit": "N/m"}}}
    data.update(kw)
    p = ws / fname
    p.write_text(tomli_w.dumps(data))
    return p


def make_workspace(root: Path) -> Path:
    """root/ws: the user's files and the sessions and studies of the campaign."""
    ws = root / "ws"
    (ws / "precious").mkdir(parents=True)
    (ws / "precious" / "thesis.txt").write_text(THESIS)
    (ws / "afile").write_text("a user's file\n")
    (ws / "link").symlink_to(ws / "precious")
    (ws / "emptydir").mkdir()
    (ws / "sweepdir").mkdir()  # a combviz sweep folder (marker of another kind)
    (ws / "sweepdir" / ".combviz-run").write_text(json.dumps({"combviz": "0", "kind": "sweep"}))
    (ws / "fakemark").mkdir()  # a folder whose "marker" is not combviz's
    (ws / "fakemark" / ".combviz-run").write_text("not json\n")
    (ws / "fakemark" / "notes.txt").write_text("mine\n")
    _session(ws, "osc.toml", "osc")
    _session(ws, "name_abs.toml", str(ws / "precious"))
    _session(ws, "name_up.toml", "../../escaped")
    _session(ws, "name_up2.toml", "../precious")
    _session(ws, "name_home.toml", "~/x")
    _session(ws, "name_mid.toml", "runs/../../precious")
    _session(ws, "name_dots.toml", "...")
    _session(ws, "name_slash.toml", "a/b")
    _session(ws, "name_space.toml", "my run #1")
    _session(ws, "name_x1.toml", "x y")
    _session(ws, "name_x2.toml", "x_y")
    _session(ws, "osc2.toml", "osc2")
    _study(ws, "st.toml", name="st")
    _study(ws, "st_abs.toml", name=str(ws / "precious"))
    _study(ws, "st_up.toml", name="../../escaped")
    _study(ws, "opt.toml", name="opt",
           objective={"quantity": "inspection_interval_h", "sense": "maximize"})
    _study(ws, "mc.toml", name="mc", design="mc", n=2,
           parameters={"joints.rail.stiffness": {"distribution": "uniform", "min": 5000.0,
                                                 "max": 10000.0, "unit": "N/m"}})
    return ws


def combviz(ws: Path, *args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", "combviz.cli", *args], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _busy_port() -> socket.socket:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen()
    return s


# ------------------------------------------------------------------------------ the table
# (id, argv, exit status, words the message must hold, folder a success may write)
# argv: "{ws}" is the workspace, "{port}" a port in use, "{repo}" this checkout.
ARGPARSE = "argparse"  # the message is argparse's: usage lines, then one error line

CASES = [
    # ---- run: names from the session file
    ("run-name-abs", ["run", "name_abs.toml", "--no-record"], 2, ["name", "precious", "path"]),
    ("run-name-up", ["run", "name_up.toml", "--no-record"], 2, ["name", "../../escaped"]),
    ("run-name-up2", ["run", "name_up2.toml", "--no-record"], 2, ["name", "../precious"]),
    ("run-name-home", ["run", "name_home.toml", "--no-record"], 2, ["name", "~/x"]),
    ("run-name-mid", ["run", "name_mid.toml", "--no-record"], 2, ["name", "runs/../../precious"]),
    ("run-name-dots", ["run", "name_dots.toml", "--no-record"], 2, ["name", "'...'"]),
    ("run-name-abs-record", ["run", "name_abs.toml"], 2, ["name", "precious"]),
    # ---- run: --out
    ("run-out-userdir", ["run", "osc.toml", "--no-record", "--out", "precious"], 2,
     ["--out", "precious", "not a combviz run folder"]),
    ("run-out-userdir-abs", ["run", "osc.toml", "--no-record", "--out", "{ws}/precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("run-out-userdir-dotdot", ["run", "osc.toml", "--no-record", "--out",
                                "runs/../precious"], 2, ["--out", "not a combviz run folder"]),
    ("run-out-file", ["run", "osc.toml", "--no-record", "--out", "afile"], 2,
     ["--out", "afile", "not a folder"]),
    ("run-out-under-file", ["run", "osc.toml", "--no-record", "--out", "afile/sub"], 2,
     ["--out", "afile/sub", "is a file"]),
    ("run-out-under-file-record", ["run", "osc.toml", "--out", "afile/sub"], 2,
     ["--out", "is a file"]),
    ("run-out-proc-file", ["run", "osc.toml", "--no-record", "--out", "/proc/version/x"], 2,
     ["--out", "/proc/version"]),
    ("run-out-proc", ["run", "osc.toml", "--no-record", "--out", "/proc/combviz_x"], 2,
     ["--out", "/proc"]),
    ("run-out-sys", ["run", "osc.toml", "--out", "/sys/combviz_x"], 2, ["--out", "/sys"]),
    ("run-out-dot", ["run", "osc.toml", "--no-record", "--out", "."], 2, ["--out", "'.'"]),
    ("run-out-dotdot", ["run", "osc.toml", "--no-record", "--out", ".."], 2, ["--out", "'..'"]),
    ("run-out-root", ["run", "osc.toml", "--no-record", "--out", "/"], 2, ["--out", "'/'"]),
    ("run-out-cwd-abs", ["run", "osc.toml", "--no-record", "--out", "{ws}"], 2,
     ["--out", "current folder"]),
    ("run-out-link", ["run", "osc.toml", "--no-record", "--out", "link"], 2,
     ["--out", "symbolic link"]),
    ("run-out-other-kind", ["run", "osc.toml", "--no-record", "--out", "sweepdir"], 2,
     ["--out", "combviz sweep folder, not a run folder"]),
    ("run-out-fake-marker", ["run", "osc.toml", "--no-record", "--out", "fakemark"], 2,
     ["--out", "not a combviz run folder"]),
    ("run-workers-0", ["run", "osc.toml", "--ensemble", "--workers", "0"], 2,
     [ARGPARSE, "--workers", "'0'"]),
    ("run-workers-neg", ["run", "osc.toml", "--ensemble", "--workers", "-3"], 2,
     [ARGPARSE, "--workers", "'-3'"]),
    ("run-workers-text", ["run", "osc.toml", "--workers", "two"], 2,
     [ARGPARSE, "--workers", "'two'"]),
    # ---- run: what succeeds, and writes only its folder
    ("run-name-slash-slug", ["run", "name_slash.toml", "--no-record", "--quiet"], 0, [],
     "runs/a_b"),
    ("run-name-space-slug", ["run", "name_space.toml", "--no-record", "--quiet"], 0, [],
     "runs/my_run_1"),
    ("run-out-nested-new", ["run", "osc.toml", "--no-record", "--quiet", "--out",
                            "new/deeper/out"], 0, [], "new"),
    ("run-out-empty-dir", ["run", "osc.toml", "--no-record", "--quiet", "--out", "emptydir"],
     0, [], "emptydir"),
    # ---- compare
    ("compare-name-abs", ["compare", "name_abs.toml", "osc.toml"], 2, ["name", "precious"]),
    ("compare-name-up", ["compare", "osc.toml", "name_up.toml"], 2, ["name", "../../escaped"]),
    ("compare-out-userdir", ["compare", "osc.toml", "osc2.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("compare-out-file", ["compare", "osc.toml", "osc2.toml", "--out", "afile"], 2,
     ["--out", "not a folder"]),
    ("compare-out-under-file", ["compare", "osc.toml", "osc2.toml", "--out", "afile/c"], 2,
     ["--out", "is a file"]),
    ("compare-out-dot", ["compare", "osc.toml", "osc2.toml", "--out", "."], 2, ["--out"]),
    ("compare-out-proc", ["compare", "osc.toml", "osc2.toml", "--out", "/proc/version/c"], 2,
     ["--out", "/proc/version"]),
    ("compare-out-run-kind", ["compare", "osc.toml", "osc2.toml", "--out", "sweepdir"], 2,
     ["--out", "combviz sweep folder"]),
    ("compare-same-slug", ["compare", "name_x1.toml", "name_x2.toml"], 2,
     ["name", "same name"]),
    ("compare-workers-0", ["compare", "osc.toml", "osc2.toml", "--ensemble", "--workers", "0"],
     2, [ARGPARSE, "--workers"]),
    # ---- sweep
    ("sweep-out-file", ["sweep", "st.toml", "--out", "afile"], 2, ["--out", "not a folder"]),
    ("sweep-out-under-file", ["sweep", "st.toml", "--out", "afile/sub"], 2,
     ["--out", "is a file"]),
    ("sweep-out-userdir", ["sweep", "st.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("sweep-out-dot", ["sweep", "st.toml", "--out", "."], 2, ["--out"]),
    ("sweep-out-proc", ["sweep", "st.toml", "--out", "/proc/version/x"], 2,
     ["--out", "/proc/version"]),
    ("sweep-out-sys", ["sweep", "st.toml", "--out", "/sys/combviz_x"], 2, ["--out", "/sys"]),
    ("sweep-out-link", ["sweep", "st.toml", "--out", "link"], 2, ["--out", "symbolic link"]),
    ("sweep-name-abs", ["sweep", "st_abs.toml"], 2, ["name", "precious"]),
    ("sweep-name-up", ["sweep", "st_up.toml"], 2, ["name", "../../escaped"]),
    ("sweep-workers-0", ["sweep", "st.toml", "--workers", "0"], 2, [ARGPARSE, "--workers"]),
    ("sweep-workers-neg", ["sweep", "st.toml", "--workers", "-1"], 2, [ARGPARSE, "--workers"]),
    ("sweep-bad-scheduler", ["sweep", "st.toml", "--out", "sw", "--scheduler",
                             "tcp://127.0.0.1:9"], 2, ["--scheduler", "tcp://127.0.0.1:9"]),
    # ---- cans, optimize, uq, attribute
    ("cans-out-under-file", ["cans", "osc.toml", "--out", "afile/sub"], 2, ["--out"]),
    ("cans-out-userdir", ["cans", "osc.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("cans-out-dot", ["cans", "osc.toml", "--out", "."], 2, ["--out"]),
    ("cans-name-abs", ["cans", "name_abs.toml"], 2, ["name", "precious"]),
    ("cans-workers-0", ["cans", "osc.toml", "--workers", "0"], 2, [ARGPARSE, "--workers"]),
    ("optimize-out-userdir", ["optimize", "opt.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("optimize-out-file", ["optimize", "opt.toml", "--out", "afile"], 2, ["--out"]),
    ("optimize-session-out-file", ["optimize", "opt.toml", "--out", "o",
                                   "--session-out", "afile"], 2,
     ["--session-out", "afile", "not written by combviz"]),
    ("optimize-session-out-dir", ["optimize", "opt.toml", "--out", "o",
                                  "--session-out", "precious"], 2,
     ["--session-out", "precious", "folder"]),
    ("optimize-workers-0", ["optimize", "opt.toml", "--workers", "0"], 2,
     [ARGPARSE, "--workers"]),
    ("uq-out-userdir", ["uq", "mc.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("uq-out-under-file", ["uq", "mc.toml", "--out", "afile/u"], 2, ["--out", "is a file"]),
    ("attribute-out-userdir", ["attribute", "{repo}/sessions/ms9e_baseline.toml",
                               "{repo}/sessions/ms9eu_baseline.toml", "--out", "precious"], 2,
     ["--out", "not a combviz run folder"]),
    ("attribute-out-file", ["attribute", "{repo}/sessions/ms9e_baseline.toml",
                            "{repo}/sessions/ms9eu_baseline.toml", "--out", "afile"], 2,
     ["--out", "not a folder"]),
    # ---- calibrate: refused before the fit
    ("calibrate-out-dir", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml", "--targets",
                           "{repo}/assets/targets/ms9e.toml", "--out", "precious"], 2,
     ["--out", "precious", "folder"]),
    ("calibrate-out-userfile", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml",
                                "--targets", "{repo}/assets/targets/ms9e.toml", "--out",
                                "afile"], 2, ["--out", "afile", "not written by combviz"]),
    ("calibrate-out-under-file", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml",
                                  "--targets", "{repo}/assets/targets/ms9e.toml", "--out",
                                  "afile/c.toml"], 2, ["--out", "is a file"]),
    ("calibrate-out-proc", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml", "--targets",
                            "{repo}/assets/targets/ms9e.toml", "--out", "/proc/version/c.toml"],
     2, ["--out", "/proc/version"]),
    ("calibrate-out-link", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml", "--targets",
                            "{repo}/assets/targets/ms9e.toml", "--out", "link"], 2,
     ["--out", "symbolic link"]),
    ("calibrate-workers-0", ["calibrate", "{repo}/sessions/ms9e_uncalibrated.toml", "--targets",
                             "{repo}/assets/targets/ms9e.toml", "--out", "c.toml", "--workers",
                             "0"], 2, [ARGPARSE, "--workers"]),
    # ---- serve: fail fast, never hang
    ("serve-host-bad", ["serve", "osc.toml", "--host", "300.1.1.1"], 2,
     ["--host", "300.1.1.1"]),
    ("serve-host-foreign", ["serve", "osc.toml", "--host", "192.0.2.1"], 2,
     ["--host", "192.0.2.1"]),
    ("serve-host-name", ["serve", "osc.toml", "--host", "no-such-host.invalid"], 2,
     ["--host", "no-such-host.invalid"]),
    ("serve-port-busy", ["serve", "osc.toml", "--port", "{port}"], 2,
     ["--port", "in use"]),
    ("serve-port-range", ["serve", "osc.toml", "--port", "70000"], 2, ["--port", "70000"]),
    ("serve-port-neg", ["serve", "osc.toml", "--port", "-1"], 2, ["--port", "-1"]),
    ("serve-sessions-file", ["serve", "osc.toml", "--sessions", "afile"], 2,
     ["--sessions", "afile"]),
    ("serve-record-dir-file", ["serve", "osc.toml", "--record-dir", "afile"], 2,
     ["--record-dir", "afile"]),
    # ---- replay, check, bench
    ("replay-not-rrd", ["replay", "afile"], 2, ["afile"]),
    ("replay-missing", ["replay", "missing.rrd"], 2, ["missing.rrd"]),
    ("replay-folder", ["replay", "precious"], 2, ["precious"]),
    ("check-folder", ["check", "precious"], 2, ["precious"]),
    ("bench-steps-0", ["bench", "--steps", "0"], 2, [ARGPARSE, "--steps"]),
    ("bench-studies-workers-0", ["bench-studies", "--workers-list", "0"], 2,
     [ARGPARSE, "--workers-list"]),
    ("bench-studies-points-0", ["bench-studies", "--points", "0"], 2, [ARGPARSE, "--points"]),
]


# the table's cases run as a child process (the rest in this process): a server binding its
# address (one that could block would hang the test process), a client of a Dask scheduler
SUBPROCESS = ("serve-", "sweep-bad-scheduler")


def _one_line_of(err: str, *, argparse_style: bool) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if argparse_style:
        return lines[-1]
    assert len(lines) == 1, f"expected one line on stderr, got:\n{err}"
    return lines[0]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_campaign_case(case, tmp_path, run_main):
    cid, argv, status, words, *rest = case
    allowed = rest[0] if rest else None
    ws = make_workspace(tmp_path)
    busy = _busy_port()
    try:
        args = [a.format(ws=ws, repo=REPO, port=busy.getsockname()[1]) for a in argv]
        before = snapshot(tmp_path)
        r = combviz(ws, *args) if cid.startswith(SUBPROCESS) else run_main(args, ws)
    finally:
        busy.close()
    assert "Traceback" not in r.stderr + r.stdout, r.stderr[-3000:]
    assert r.returncode == status, f"{cid}: exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    after = snapshot(tmp_path)
    assert (ws / "precious" / "thesis.txt").read_text() == THESIS
    assert (ws / "afile").read_text() == "a user's file\n"
    if status != 0:
        line = _one_line_of(r.stderr, argparse_style=ARGPARSE in words)
        for w in words:
            if w != ARGPARSE:
                assert w in line, f"{cid}: {w!r} not in {line!r}"
        assert after == before, f"{cid}: a refused command changed files: " + str(
            sorted(set(after.items()) ^ set(before.items())))
    else:
        changed = {k for k in set(after) | set(before) if after.get(k) != before.get(k)}
        top = f"ws/{allowed}"
        assert changed and all(k == top or k.startswith(top + "/") or top.startswith(k + "/")
                               for k in changed), (cid, sorted(changed))
        assert not [k for k in after if ".partial-" in k or ".recording-" in k or ".old-" in k]
        assert (ws / allowed).exists()


def test_a_combviz_run_folder_is_replaced_and_a_user_folder_never(tmp_path):
    """The rule itself: the same --out twice replaces combviz's files there (no debris), and
    (issue 25) keeps a file the user added; another session's folder needs --force; a user's
    folder beside it, even one holding a summary.json of its own, is refused untouched."""
    ws = make_workspace(tmp_path)
    assert combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "r").returncode == 0
    first = json.loads((ws / "r" / ".combviz-run").read_text())
    assert first["kind"] == "run" and first["pid"] > 0
    (ws / "r" / "stale.txt").write_text("from the first run\n")
    r = combviz(ws, "run", "osc2.toml", "--no-record", "--quiet", "--out", "r")
    assert r.returncode == 2 and "osc.toml" in r.stderr  # osc's folder: --force to take it
    assert combviz(ws, "run", "osc2.toml", "--no-record", "--quiet", "--out", "r",
                   "--force").returncode == 0
    assert json.loads((ws / "r" / "summary.json").read_text())["session"] == "osc2"
    assert (ws / "r" / "stale.txt").read_text() == "from the first run\n"  # the user's: kept
    assert sorted(p.name for p in ws.iterdir() if p.name.startswith(".")) == []
    assert sorted(p.name for p in (ws / "r").iterdir() if p.name.startswith(".")) == [
        ".combviz-run"]
    (ws / "mine").mkdir()
    (ws / "mine" / "summary.json").write_text("{}")
    r = combviz(ws, "run", "osc.toml", "--no-record", "--out", "mine")
    assert r.returncode == 2 and "not a combviz run folder" in r.stderr
    assert (ws / "mine" / "summary.json").read_text() == "{}"


# ------------------------------------------------------------------------------ faults


def _wait_for(pred, timeout: float = 120.0, step: float = 0.1) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(step)
    return False


def _popen(ws: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen([sys.executable, "-m", "combviz.cli", *args], cwd=ws, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _reap(p: subprocess.Popen) -> None:
    """Kill ``p``'s process group if it still runs; close its pipes."""
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGKILL)
    for stream in (p.stdout, p.stderr):
        if stream is not None and not stream.closed:
            stream.close()
    p.wait(timeout=60)


def _read_until(stream, word: str, timeout: float = 180.0) -> str:
    """Read ``stream`` (a text pipe) until ``word`` appears; what was read."""
    buf = ""
    t_end = time.monotonic() + timeout
    while word not in buf and time.monotonic() < t_end:
        c = stream.read(1)
        if not c:
            break
        buf += c
    return buf


def _long_contact_session(ws: Path, name: str = "long") -> Path:
    """60 contacts, a window that starts at 50 s: any interruption comes before it."""
    return _session(ws, f"{name}.toml", name, design="liner_tp_demo",
                    run={"duration_s": 100.0, "ramp_s": 0.05, "steady_window_s": 50.0,
                         "sample_rate_hz": 200.0})


def test_ctrl_c_before_the_steady_window_says_so(tmp_path):
    """Ctrl-C (SIGINT to the process group, as a terminal sends it) before the window: the
    run says there is no steady window and what was simulated; no table of zero loads, and
    summary.json holds null window means (0.0 would read as 'no load')."""
    ws = make_workspace(tmp_path)
    _long_contact_session(ws)
    p = _popen(ws, "run", "long.toml", "--out", "lo", "--no-record")
    try:
        head = _read_until(p.stderr, "simulating")  # the first progress line: stepping
        time.sleep(1.0)
        os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        _reap(p)
    err = head + err
    assert p.returncode == 130, err
    assert "Traceback" not in err + out
    assert "no steady window" in out and "simulated" in out
    assert "load N" not in out  # the group table is not printed
    summ = json.loads((ws / "lo" / "summary.json").read_text())
    assert summ["interrupted"] is True and summ["steady"]["steady"] is False
    assert "no steady window" in summ["steady"]["note"]
    assert summ["groups"]["finger"]["mean_load_n"] is None
    assert "inspection_interval_h" not in summ  # no wear from a run without a window
    assert summ["settings"]["simulated_s"] < summ["settings"]["window_start_s"]


def test_sigkill_keeps_the_earlier_output_and_the_next_run_cleans_its_debris(tmp_path):
    """SIGKILL mid-run with a good output in place: the good output survives byte for byte;
    the streamed recording is left in the run's assembly folder inside it
    (.combviz-partial-PID-*, issue 25) and the next run into that folder removes it (and says
    so), but not a look-alike that is not combviz's, nor anything beside the folder."""
    ws = make_workspace(tmp_path)
    _long_contact_session(ws)
    assert combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "lo").returncode == 0

    def ours():
        return {k: v for k, v in snapshot(ws / "lo").items()
                if ".combviz-partial-" not in k and not k.endswith(".combviz-run")}

    good = ours()
    p = _popen(ws, "run", "long.toml", "--out", "lo", "--quiet", "--force")
    try:
        assert _wait_for(lambda: any(f.stat().st_size > 0 for f in
                                     (ws / "lo").glob(".combviz-partial-*/recording.rrd")))
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate(timeout=60)
    finally:
        _reap(p)
    assert ours() == good
    debris = list((ws / "lo").glob(".combviz-partial-*"))
    assert [d.name.split("-")[2] for d in debris] == [str(p.pid)]
    # look-alikes of a dead PID that combviz did not write: kept
    (ws / "lo" / ".combviz-partial-999999-abcd").mkdir()
    (ws / "lo" / ".combviz-partial-999999-abcd" / "thesis.txt").write_text(THESIS)
    (ws / ".lo.recording-999999.rrd").write_text("not a recording\n")
    r = combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "other")
    assert r.returncode == 0 and debris[0].exists()  # another folder: not touched
    r = combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "lo")
    assert r.returncode == 0, r.stderr
    assert "cleaned up after an earlier killed run" in r.stderr and debris[0].name in r.stderr
    assert not debris[0].exists()
    assert (ws / "lo" / ".combviz-partial-999999-abcd" / "thesis.txt").read_text() == THESIS
    assert (ws / ".lo.recording-999999.rrd").exists()


def test_a_killed_assembly_is_cleaned_up(tmp_path):
    """A process SIGKILLed while it assembles a folder (combviz.outdir.partial_dir) leaves
    .combviz-partial-PID-* inside it: the next run into that folder removes it; the folder's
    good files are untouched meanwhile."""
    ws = make_workspace(tmp_path)
    assert combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "keep").returncode == 0
    good = snapshot(ws / "keep")
    code = ("import os, signal; from pathlib import Path; from combviz import outdir;"
            "t = outdir.partial_dir(Path('keep'), 'run'); (t / 'summary.json').write_text('{');"
            "os.kill(os.getpid(), signal.SIGKILL)")
    k = subprocess.run([sys.executable, "-c", code], cwd=ws, env={**os.environ,
                                                                 "PYTHONPATH": str(REPO)})
    assert k.returncode == -signal.SIGKILL
    half = list((ws / "keep").glob(".combviz-partial-*"))
    assert len(half) == 1 and json.loads((ws / "keep" / "summary.json").read_text())
    assert {k: v for k, v in snapshot(ws / "keep").items() if ".combviz-partial-" not in k} \
        == good
    r = combviz(ws, "run", "osc.toml", "--no-record", "--quiet", "--out", "keep")
    assert r.returncode == 0, r.stderr
    assert not half[0].exists() and half[0].name in r.stderr


def test_a_diverged_run_leaves_no_hidden_recording(tmp_path):
    ws = make_workspace(tmp_path)
    _session(ws, "div.toml", "div", design="liner_tp_demo",
             run={"duration_s": 0.2, "dt_s": 1e-3, "ramp_s": 0.01, "steady_window_s": 0.1})
    before = snapshot(tmp_path)
    r = combviz(ws, "run", "div.toml", "--out", "dv", "--quiet")
    assert r.returncode == 3 and "diverged" in r.stderr and "Traceback" not in r.stderr
    assert len([ln for ln in r.stderr.splitlines() if ln.startswith("combviz: error")]) == 1
    assert snapshot(tmp_path) == before  # no folder, no .dv.recording-*.rrd


def _spawned_children(pid: int) -> list[int]:
    import psutil

    try:
        return [c.pid for c in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


def _alive(pids: list[int]) -> list[int]:
    import psutil

    out = []
    for q in pids:
        try:
            if psutil.Process(q).status() != psutil.STATUS_ZOMBIE:
                out.append(q)
        except psutil.NoSuchProcess:
            pass
    return out


def _slow_sweep(ws: Path, name: str = "slow") -> Path:
    """Six points of 400 s of the oscillator (about 20 s each on 2 cores since the kernel runs
    without reference counting; 100 s took that long before): a sweep that is mid-run."""
    return _study(ws, f"{name}.toml", name=name, run={"duration_s": 400.0,
                                                       "steady_window_s": 1.0},
                  parameters={"joints.rail.stiffness": {
                      "levels": [5000.0, 6000.0, 7000.0, 8000.0, 9000.0, 10000.0],
                      "unit": "N/m"}})


@pytest.mark.parametrize("when", ["starting", "running"])
def test_ctrl_c_on_a_sweep_is_one_line(tmp_path, when):
    """SIGINT to the whole process group (the terminal's Ctrl-C reaches every worker too):
    while the local cluster starts (nothing is written) or while points run (the results so
    far are written): exit 130, no worker traceback, no worker left."""
    ws = make_workspace(tmp_path)
    _slow_sweep(ws)
    p = _popen(ws, "sweep", "slow.toml", "--out", "sw", "--workers", "2")
    kids: list[int] = []
    try:
        if when == "starting":  # the workers are spawned and still importing
            assert _wait_for(lambda: len(_spawned_children(p.pid)) >= 3, timeout=60, step=0.02)
        else:
            _read_until(p.stderr, "0/6")
            time.sleep(1.0)
        kids = _spawned_children(p.pid)
        os.killpg(p.pid, signal.SIGINT)
        # a Ctrl-C in the fraction of a second while the workers are spawned (SIGINT ignored,
        # so that they inherit it ignored) is not seen: a user presses again, and again
        for _ in range(10):
            if when != "starting" or _wait_for(lambda: p.poll() is not None, timeout=3):
                break
            os.killpg(p.pid, signal.SIGINT)
        out, err = p.communicate(timeout=120)
        assert _wait_for(lambda: not _alive(kids), timeout=30)
    finally:
        _reap(p)
    assert p.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err[-3000:]
    assert "interrupted" in err
    if when == "running":
        assert (ws / "sw" / "sweep.json").exists()


def test_killing_calibrate_leaves_no_pool_worker(tmp_path):
    """SIGKILL of calibrate (no chance to clean up) takes its process-pool workers with it."""
    ws = make_workspace(tmp_path)
    p = _popen(ws, "calibrate", str(SESSIONS / "ms9e_uncalibrated.toml"), "--targets",
               str(TARGETS), "--out", "cal.toml", "--workers", "2", "--quiet")
    try:
        assert _wait_for(lambda: len(_spawned_children(p.pid)) >= 2, timeout=180, step=0.2), \
            p.stderr.read() if p.poll() is not None else "no pool workers started"
        kids = _spawned_children(p.pid)
        os.kill(p.pid, signal.SIGKILL)  # the parent only: its workers must go by themselves
        p.communicate(timeout=60)
        assert _wait_for(lambda: not _alive(kids), timeout=30), _alive(kids)
    finally:
        _reap(p)
    assert not (ws / "cal.toml").exists()


def test_serve_fails_fast_on_an_address_it_cannot_bind(tmp_path):
    """viser tries the next ports and, when none binds, waits forever: serve must refuse
    first (here: a port in use and an address of no interface), within seconds."""
    ws = make_workspace(tmp_path)
    busy = _busy_port()
    try:
        for args in (["--port", str(busy.getsockname()[1])], ["--host", "192.0.2.1"]):
            r = combviz(ws, "serve", "osc.toml", *args, timeout=120)
            assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
            assert len(r.stderr.strip().splitlines()) == 1
    finally:
        busy.close()


# ------------------------------------------------------------------------------ in process


def test_a_full_disk_leaves_nothing_half_written(tmp_path, monkeypatch, capsys):
    """ENOSPC while a file of the run folder is written (faked in fileio.atomic_write, after
    half the bytes): one line, exit 2, no folder, no partial folder, no temporary file."""
    from combviz import fileio, outputs
    from combviz.cli import main

    ws = make_workspace(tmp_path)
    real = fileio.atomic_write
    calls = []

    def full(path, write):
        def half(tmp):
            write(tmp)
            calls.append(Path(path).name)
            if Path(path).name == "timeseries.npz":
                with open(tmp, "r+b") as fh:
                    fh.truncate(fh.seek(0, 2) // 2)
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))

        return real(path, half)

    monkeypatch.setattr(fileio, "atomic_write", full)
    monkeypatch.setattr(outputs, "atomic_write", full)  # its own binding, once imported
    monkeypatch.chdir(ws)
    before = snapshot(tmp_path)
    assert main(["run", "osc.toml", "--no-record", "--quiet", "--out", "full"]) == 2
    err = capsys.readouterr().err
    assert "timeseries.npz" in calls
    lines = [ln for ln in err.splitlines() if "error" in ln]  # besides the run's header line
    assert len(lines) == 1 and "No space left on device" in lines[0], err
    assert "Traceback" not in err
    assert snapshot(tmp_path) == before


def test_an_unexpected_error_is_one_line_and_a_log(tmp_path, monkeypatch, capsys):
    """A bug (here: an exception planted in the loader) gives one line naming a log file
    that holds the traceback; exit 3."""
    import combviz.design.load as load
    from combviz.cli import main

    def boom(*a, **k):
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(load, "load_session", boom)
    monkeypatch.chdir(make_workspace(tmp_path))
    assert main(["check", "osc.toml"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error: ZeroDivisionError: planted" in err
    log = Path(err.split("traceback in ")[1].rstrip(")"))
    text = log.read_text()
    assert "Traceback" in text and "planted" in text and "boom" in text
    log.unlink()


def test_sigterm_stops_a_run_like_ctrl_c(tmp_path):
    """SIGTERM (a batch system's stop) is handled as Ctrl-C: the results so far written,
    exit 130, nothing left behind (no partial folder, no recording debris)."""
    ws = make_workspace(tmp_path)
    _long_contact_session(ws)
    p = _popen(ws, "run", "long.toml", "--out", "lo")
    try:
        head = _read_until(p.stderr, "simulating")
        time.sleep(1.0)
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=120)
    finally:
        _reap(p)
    assert p.returncode == 130, head + err
    assert "Traceback" not in err and "no steady window" in out
    assert (ws / "lo" / "recording.rrd").exists()
    assert not [x for x in ws.iterdir() if x.name.startswith(".lo.")]
    assert not list((ws / "lo").glob(".combviz-partial-*"))
