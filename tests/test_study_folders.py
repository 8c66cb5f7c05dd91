"""A study's folder on a rerun (issue 25, items 3, 4 and 6): a folder holding results is refused
without --resume or --fresh; --fresh keeps the old results aside, even when it is interrupted;
--resume keeps every valid record and quarantines the bad lines byte for byte; the results file
is never followed through a link; a study is sized from its file before anything is built.

One real oscillator sweep (3 points, module fixture) makes the finished folder; every other
case runs in this process (``run_main``) and needs no cluster, or fails fast at a scheduler
address that is not one, except the Ctrl-C (a child) and the sizing (a child whose peak memory
is measured)."""

import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import files_of as _files
from conftest import one_line as _one_line

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
BASELINE_U = REPO / "sessions" / "ms9eu_baseline.toml"
NO_SCHEDULER = "tcp://127.0.0.1:nonsense"  # refused at once (an unreachable one waits 15 s)
LEVELS = [9000.0, 10000.0, 11000.0]


def _write_inputs(d: Path) -> None:
    (d / "osc.toml").write_text('name = "osc"\ndesign = "oscillator"\n'
                                "[run]\nduration_s = 0.05\nsteady_window_s = 0.02\n")
    (d / "st.toml").write_text('session = "osc.toml"\n[parameters."joints.rail.stiffness"]\n'
                               f'unit = "N/m"\nlevels = {LEVELS}\n')


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """(inputs folder, a finished 3-point sweep folder of st.toml in it)."""
    from combviz.studies.sweep import run_sweep

    d = tmp_path_factory.mktemp("inputs")
    _write_inputs(d)
    rep = run_sweep(d / "st.toml", d / "done", workers=1, quiet=True)
    assert rep["computed"] == 3 and rep["failed"] == 0
    (d / "done" / "results.jsonl.lock").unlink()
    return d, d / "done"


def _copy(finished, name: str = "sw") -> Path:
    d, done = finished
    out = d / name
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(done, out, symlinks=True)
    return out


# ------------------------------------------------------------------ a rerun without a flag


def test_a_rerun_into_a_finished_sweep_folder_refuses_and_keeps_everything(finished, run_main):
    """The issue's reproduction: a rerun without --resume deleted results.jsonl at its start.
    Now exit 2 before any work, saying how many results are there and naming both flags;
    every file of the folder as it was."""
    d, _ = finished
    out = _copy(finished)
    before = _files(out)
    r = run_main(["sweep", "st.toml", "--out", "sw", "--quiet"], cwd=d)
    assert r.returncode == 2, r.stderr
    line = _one_line(r.stderr)
    assert "3 result lines" in line and "--resume" in line and "--fresh" in line
    assert "results.jsonl" in line
    assert _files(out) == before
    r = run_main(["sweep", "st.toml", "--out", "sw", "--resume", "--fresh"], cwd=d)
    assert r.returncode == 2 and "not allowed with" in r.stderr
    assert _files(out) == before


def _marked(folder: Path, kind: str, content: bytes) -> Path:
    """A folder of ``kind`` (its marker as combviz writes it) holding ``content`` as results."""
    folder.mkdir()
    (folder / ".combviz-run").write_text(json.dumps({"combviz": "0", "kind": kind}) + "\n")
    (folder / "results.jsonl").write_bytes(content)
    return folder


def _kind_cases(d: Path) -> dict[str, tuple[str, list[str]]]:
    (d / "lhs.toml").write_text('session = "osc.toml"\ndesign = "lhs"\nn = 3\n'
                                '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
                                "min = 9000\nmax = 11000\n")
    (d / "mc.toml").write_text('session = "osc.toml"\ndesign = "mc"\nn = 3\n'
                               '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
                               'distribution = "uniform"\nmin = 9000\nmax = 11000\n')
    (d / "opt.toml").write_text('session = "osc.toml"\n[parameters."joints.rail.stiffness"]\n'
                                'unit = "N/m"\nmin = 9000\nmax = 11000\n[objective]\n'
                                'quantity = "inspection_interval_h"\n'
                                "[optimizer]\npopsize = 2\nmaxiter = 1\n")
    return {
        "lhs": ("sweep", ["sweep", "lhs.toml"]),
        "uq": ("uq", ["uq", "mc.toml"]),
        "optimize": ("optimize", ["optimize", "opt.toml"]),
        "frequency-sweep": ("frequency-sweep", ["frequency-sweep", "osc.toml", "--no-modes",
                                                "--points", "3", "--refine", "0"]),
        "cans": ("cans", ["cans", str(BASELINE)]),
        "attribute": ("attribute", ["attribute", str(BASELINE), str(BASELINE_U)]),
    }


@pytest.mark.parametrize("case", ["lhs", "uq", "optimize", "frequency-sweep", "cans",
                                  "attribute"])
def test_every_study_kind_refuses_a_rerun_and_fresh_keeps_the_old_results(finished, run_main,
                                                                          case):
    """Every command that writes a results.jsonl: without a flag, refused (exit 2) before any
    work with the folder untouched; with --fresh the old file is moved aside, byte for byte,
    before anything else (here the scheduler is then refused: an interruption at once)."""
    d, done = finished
    kind, args = _kind_cases(d)[case]
    old = (done / "results.jsonl").read_bytes()
    out = d / f"k-{case}"
    shutil.rmtree(out, ignore_errors=True)
    _marked(out, kind, old)
    before = _files(out)
    r = run_main([*args, "--out", out.name, "--quiet"], cwd=d)
    assert r.returncode == 2, r.stderr
    line = _one_line(r.stderr)
    assert "3 result lines" in line and "--resume" in line and "--fresh" in line
    assert _files(out) == before
    r = run_main([*args, "--out", out.name, "--quiet", "--fresh", "--scheduler", NO_SCHEDULER],
                 cwd=d)
    assert r.returncode == 2 and "--scheduler" in r.stderr and "Traceback" not in r.stderr
    (aside,) = out.glob("results.replaced-*.jsonl")
    assert aside.read_bytes() == old
    assert aside.name in r.stderr
    assert not (out / "results.jsonl").exists() or not (out / "results.jsonl").read_bytes()


# ------------------------------------------------------------------ --fresh interrupted


def test_an_interrupted_fresh_loses_none_of_the_old_points(tmp_path):
    """The issue's reproduction: an interrupted rerun left 2 of 24 points.  A --fresh sweep
    (its points take a while) into a sweep folder holding 24 results, Ctrl-C once its first
    new point is stored: exit 130, every old line kept aside byte for byte, the new points in
    results.jsonl."""
    d = tmp_path
    _write_inputs(d)
    old = b"".join(json.dumps({"id": f"p{i:05d}-0123456789", "index": i,
                               "params": {"joints.rail.stiffness": 1000.0 * i},
                               "result": {"error": None, "inspection_interval_h": 100.0 + i}}
                              ).encode() + b"\n" for i in range(24))
    out = _marked(d / "fresh", "sweep", old)
    (d / "slow.toml").write_text(
        'session = "osc.toml"\nrun = { duration_s = 10.0, steady_window_s = 1.0 }\n'
        '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
        "levels = [5000.0, 6000.0, 7000.0, 8000.0, 9000.0, 10000.0]\n")
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "sweep", "slow.toml", "--out",
                          "fresh", "--fresh", "--workers", "1", "--quiet"], cwd=d, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    store = out / "results.jsonl"
    try:
        t_end = time.monotonic() + 240
        while time.monotonic() < t_end and p.poll() is None:
            if list(out.glob("results.replaced-*.jsonl")) and store.exists() \
                    and store.read_bytes().count(b"\n") >= 1:  # a new point stored
                break
            time.sleep(0.05)
        assert p.poll() is None, p.communicate()
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    (aside,) = out.glob("results.replaced-*.jsonl")
    assert aside.read_bytes() == old and aside.name in err
    new = [json.loads(ln) for ln in store.read_text().splitlines()]
    assert 1 <= len(new) < 6
    assert {r["params"]["joints.rail.stiffness"] for r in new} <= {
        5000.0, 6000.0, 7000.0, 8000.0, 9000.0, 10000.0}


# ------------------------------------------------------------------ --resume quarantine


def test_resume_keeps_every_valid_record_and_quarantines_the_bad_lines(finished, run_main):
    """The issue's reproduction: one garbage line in the middle threw away the results after
    it.  Every kind of bad line between and after the 3 good records: all 3 are resumed (no
    point recomputed: no cluster is started), the bad lines are in the quarantine file byte
    for byte, results.jsonl holds the good lines, one stderr line says how many and where."""
    d, _ = finished
    out = _copy(finished, "res")
    good = (out / "results.jsonl").read_bytes().splitlines(keepends=True)
    assert len(good) == 3
    bad = [b"garbage {\n",  # not JSON
           b'\xff\xfe{"id": "p00001"}\n',  # not UTF-8
           b'{"a": 1}\n',  # JSON, not a record
           b"[1, 2]\n",
           b"[" * 100_000 + b"\n",  # nested past the JSON reader's recursion
           b'{"id": "p00009-x", "index": 9, "params": {}, "result": "not a table"}\n',
           good[2][:40]]  # a torn last line: no end of line
    typed = json.loads(good[0])  # a record whose figure is not a number stopped the tables
    typed["result"]["wall_s"] = "abc"
    bad.insert(5, json.dumps(typed).encode() + b"\n")
    extra = json.loads(good[1])  # a field combviz never writes (it would become a column)
    extra["mine"] = [1, "a"]
    bad.insert(6, json.dumps(extra).encode() + b"\n")
    (out / "results.jsonl").write_bytes(
        good[0] + bad[0] + bad[1] + good[1] + bad[2] + bad[3] + bad[4] + bad[5] + bad[6]
        + good[2] + bad[7] + bad[8])
    r = run_main(["sweep", "st.toml", "--out", "res", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 0, r.stderr
    assert "0 computed, 3 resumed from earlier" in r.stdout
    line = _one_line(r.stderr)
    (q,) = out.glob("results.quarantine-*.jsonl")
    assert q.read_bytes() == b"".join(bad)
    assert "9 bad lines" in line and q.name in line and "3 results kept" in line
    for words in ("not JSON: lines 2, 7", "not UTF-8: line 3", "not a result record: lines 5, "
                  "6, 8, 9, 11", "cut short (no end of line): line 12"):
        assert words in line, line
    assert (out / "results.jsonl").read_bytes() == b"".join(good)
    assert len((out / "sweep.csv").read_text().splitlines()) == 4
    # and the next resume finds a clean file: nothing more quarantined, nothing said
    r = run_main(["sweep", "st.toml", "--out", "res", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    assert len(list(out.glob("results.quarantine-*.jsonl"))) == 1


# ------------------------------------------------------------------ links and odd files


def test_resume_never_follows_a_symlinked_results_file(finished, run_main, tmp_path):
    """A results.jsonl (or its lock) that is a link to a file outside the folder is refused
    with every flag (exit 2); the file outside is not written; a FIFO is refused, not read."""
    d, done = finished
    out = _copy(finished, "lnk")
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    target = outside / "results.jsonl"
    lines = (done / "results.jsonl").read_bytes().splitlines(keepends=True)
    target.write_bytes(lines[0] + b"garbage\n" + lines[1])  # a resume would rewrite it
    (outside / "notes.txt").write_text("mine\n")
    (out / "results.jsonl").unlink()
    (out / "results.jsonl").symlink_to(target)
    snap = _files(outside)
    for flags in ([], ["--resume"], ["--fresh"]):
        r = run_main(["sweep", "st.toml", "--out", "lnk", "--quiet", *flags], cwd=d)
        assert r.returncode == 2, (flags, r.stderr)
        assert "symbolic link" in _one_line(r.stderr)
        assert (out / "results.jsonl").is_symlink()
        assert _files(outside) == snap
    (out / "results.jsonl").unlink()
    shutil.copy(done / "results.jsonl", out / "results.jsonl")
    (out / "results.jsonl.lock").symlink_to(outside / "notes.txt")  # opened for writing
    r = run_main(["sweep", "st.toml", "--out", "lnk", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 2 and "symbolic link" in _one_line(r.stderr)
    assert _files(outside) == snap
    (out / "results.jsonl.lock").unlink()
    (out / "results.jsonl").unlink()
    os.mkfifo(out / "results.jsonl")
    r = run_main(["sweep", "st.toml", "--out", "lnk", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 2 and "not a regular file" in _one_line(r.stderr)
    (out / "results.jsonl").unlink()
    with open(out / "results.jsonl", "wb") as fh:  # 5 GB of nothing (sparse): not read
        fh.truncate(5 * 10**9)
    r = run_main(["sweep", "st.toml", "--out", "lnk", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 2 and "too large" in _one_line(r.stderr)
    assert (out / "results.jsonl").stat().st_size == 5 * 10**9
    assert not list(out.glob("results.quarantine-*"))


# ------------------------------------------------------------------ sizing

SIZING_CHILD = textwrap.dedent("""
    import io, json, sys, time, contextlib
    from combviz.cli import main

    def peak_kb():  # this process's own high-water RSS (VmHWM starts afresh at exec; the
        # getrusage figure keeps the forking parent's, a large pytest worker's)
        with open("/proc/self/status") as fh:
            return next(int(ln.split()[1]) for ln in fh if ln.startswith("VmHWM:"))

    out = []
    for args in json.loads(sys.argv[1]):
        err = io.StringIO()
        t0 = time.monotonic()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            try:
                rc = main(args)
            except SystemExit as exc:
                rc = exc.code
        out.append({"rc": rc, "s": time.monotonic() - t0, "err": err.getvalue(),
                    "peak_kb": peak_kb()})
    print(json.dumps(out))
""")


def _limit_memory():  # a safety net for the machine when the sizing is broken: 4 GB at most
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))


def test_a_study_is_sized_from_its_file_before_anything_is_built(tmp_path):
    """The issue's reproductions: a 10^7-point grid reached 1.95 GB before anything was written;
    10^6 explicit levels 752 MB.  Each is refused (exit 2, the estimate and the key to change)
    in under a second (asserted as < 10 s) with the child's peak memory bounded; so are too many
    optimizer evaluations, too much work (points x steps x contacts), too much memory held (a
    large session), too many frequencies or benchmark points, and levels past the limit in a
    small file."""
    d = tmp_path
    _write_inputs(d)
    grid = "".join(f'[parameters."p{i}"]\nkeys = ["joints.rail.stiffness"]\nunit = "N/m"\n'
                   "min = 9000\nmax = 11000\nn_levels = 10\n" for i in range(7))
    (d / "grid7.toml").write_text('session = "osc.toml"\n' + grid)
    (d / "levels6.toml").write_text(
        'session = "osc.toml"\n[parameters."joints.rail.stiffness"]\nunit = "N/m"\nlevels = ['
        + ", ".join(str(9000 + i % 2000) for i in range(10**6)) + "]\n")
    (d / "levels_small.toml").write_text(  # 110,001 levels in 220 kB
        'session = "osc.toml"\n[parameters."joints.rail.stiffness"]\nunit = "N/m"\nlevels = ['
        + ",".join("9" for _ in range(110_001)) + "]\n")
    (d / "optbig.toml").write_text(
        'session = "osc.toml"\n[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
        'min = 9000\nmax = 11000\n[parameters."joints.rail.damping"]\nunit = "N*s/m"\n'
        'min = 5\nmax = 20\n[objective]\nquantity = "inspection_interval_h"\n'
        "[optimizer]\npopsize = 100\nmaxiter = 1000\n")
    (d / "long.toml").write_text('design = "oscillator"\n[run]\nduration_s = 3600.0\n')
    (d / "work.toml").write_text('session = "long.toml"\ndesign = "lhs"\nn = 100000\n'
                                 '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
                                 "min = 9000\nmax = 11000\n")
    (d / "fat.toml").write_text('design = "oscillator"\ndescription = "' + "x" * 50_000
                                + '"\n[run]\nduration_s = 0.05\nsteady_window_s = 0.02\n')
    (d / "mem.toml").write_text('session = "fat.toml"\ndesign = "lhs"\nn = 100000\n'
                                '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
                                "min = 9000\nmax = 11000\n")
    cases = [  # (args, words the refusal must hold)
        (["sweep", "grid7.toml"], ["10,000,000 points", "100,000", "n_levels"]),
        (["sweep", "levels6.toml"], ["too large for a study file", "250,000 bytes"]),
        (["sweep", "levels_small.toml"], ["110,001 points", "levels"]),
        (["optimize", "optbig.toml"], ["200,201 evaluations", "optimizer.maxiter"]),
        (["sweep", "work.toml"], ["100,000 points x 36,000,000 steps", "contact-steps",
                                  "run.duration_s", "'n'"]),
        (["uq", "work.toml"], ["contact-steps"]),
        (["sweep", "mem.toml"], ["GB", "limit is 4 GB", "'n'"]),
        (["frequency-sweep", "osc.toml", "--points", "10000000"], ["10,000,000", "--points"]),
        (["bench-studies", "--lhs", "st.toml", "--points", "10000000"], ["10,000,000",
                                                                        "--points"]),
    ]
    argv = [[*a, "--out", f"sz{i}", "--quiet"] if a[0] != "bench-studies" else a
            for i, (a, _) in enumerate(cases)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    r = subprocess.run([sys.executable, "-c", SIZING_CHILD, json.dumps(argv)], cwd=d, env=env,
                       capture_output=True, text=True, timeout=120, preexec_fn=_limit_memory)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout.strip().splitlines()[-1])
    for (args, words), got in zip(cases, res, strict=True):
        assert got["rc"] == 2, (args, got)
        line = _one_line(got["err"])
        for w in words:
            assert w in line, (args, w, line)
        assert got["s"] < 10.0, (args, got["s"])  # the "in under a second"
    # the interpreter, combviz's imports and a 8 MB file read: far below the GB they reached
    assert res[-1]["peak_kb"] < 400_000, [g["peak_kb"] for g in res]
    assert not any((d / f"sz{i}").exists() for i in range(len(cases)))
