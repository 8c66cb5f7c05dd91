"""Issue 25, item 4 (design side): a design is sized before it is built and refused above the
documented limits (docs/reference/limits.md) with the estimate and the key to change, in
under a second (asserted as < 10 s); SIGTERM during a PyBullet build ends the process at once
with nothing written; a load CSV (and every other file combviz reads from a user path) that
is a device, a FIFO, a folder or too large is refused before it is opened."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_cli_help import _env

OSC_BODY = '{ mass_kg = 1.0, inertia_kg_m2 = { xx = 1e-3, yy = 1e-3, zz = 1e-3 } }'


def _bodies(path: Path, n: int, *, run: str = "duration_s = 0.01\ndt_s = 1e-4\n") -> Path:
    """A generic design of ``n`` free bodies (no joints, no contacts)."""
    lines = ['name = "many"', "[run]", run, "[bodies]"]
    lines += [f"b{i} = {OSC_BODY}" for i in range(n)]
    path.write_text("\n".join(lines) + "\n")
    return path


@contextlib.contextmanager
def _deadline(s: int):
    """Fail (not hang) if the block takes longer than ``s`` seconds: SIGALRM also interrupts
    a blocking open() of a FIFO, which a planted regression would sit in."""
    def boom(signum, frame):
        raise TimeoutError(f"still running after {s} s")
    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(s)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _refused(r, *needles) -> str:
    assert r.returncode == 2, r.stderr + r.stdout
    err = r.stderr
    assert "Traceback" not in err + r.stdout
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err
    for n in needles:
        assert n in err, err
    return err


# ------------------------------------------------------------------ 1. sized before it is built
def test_a_design_past_the_body_limit_is_refused_with_the_estimate(tmp_path, run_main):
    """1,001 free bodies (the limit is 1,000): refused by `check` before any validation or
    PyBullet build, naming the file, the key `bodies`, the count, the memory and time
    estimate; in well under a second (asserted < 10 s)."""
    d = _bodies(tmp_path / "many.toml", 1001)
    t0 = time.monotonic()
    with _deadline(60):
        r = run_main(["check", str(d)], tmp_path)
    dt = time.monotonic() - t0
    err = _refused(r, "many.toml", "key 'bodies'", "1,001 bodies", "1,000")
    assert re.search(r"~[\d.]+ [MGT]B and ~[\d.]+ s \(PyBullet ~[\d.]+ s a step\)", err), err
    assert dt < 10.0, dt


def test_a_100k_body_design_file_is_refused_before_it_is_parsed(tmp_path, run_main):
    """The issue's reproduction: a 100,000-body design (8 MB of TOML; tomllib alone takes
    seconds) is refused by its size, before it is read (< 10 s)."""
    d = _bodies(tmp_path / "huge.toml", 100_000)
    assert d.stat().st_size > 4e6
    t0 = time.monotonic()
    with _deadline(60):
        r = run_main(["check", str(d)], tmp_path)
    _refused(r, "huge.toml", "too large", "at most 2 MB")
    assert time.monotonic() - t0 < 10.0


PATTERN = ('[contacts.c{i}]\ntype = "sphere_plane"\nbody_a = "block"\nbody_b = "ground"\n'
           'a = {{ center_m = [0.0, 0.0, 0.0], radius_m = 0.01 }}\n'
           'b = {{ point_m = [0.0, 0.0, -0.02], normal = [0.0, 0.0, 1.0] }}\n'
           'normal = {{ law = "linear", stiffness_n_per_m = 1e5 }}\n'
           'pattern = {{ count = {count}, axis = [0.0, 0.0, 1.0] }}\n')


def _patterned(tmp_path: Path, n_tables: int, count: int) -> Path:
    """A design (the oscillator and ``n_tables`` patterned contacts) and a session of it."""
    d = tmp_path / "pat.toml"
    d.write_text('extends = "oscillator"\n' + "".join(PATTERN.format(i=i, count=count)
                                                      for i in range(n_tables)))
    s = tmp_path / "pats.toml"
    s.write_text('design = "pat.toml"\n')
    return s


def test_contacts_past_the_limit_name_the_pattern_count(tmp_path, run_main):
    """101 contact tables of 1,000 copies each = 101,000 contacts (the limit 100,000): the
    key to change is the largest pattern's count."""
    d = _patterned(tmp_path, 101, 1000)
    with _deadline(60):
        r = run_main(["check", str(d)], tmp_path)
    _refused(r, "pat.toml", "101,000 contacts", "100,000", "pattern.count")


def test_a_count_set_by_a_session_names_the_session(tmp_path, run_main):
    """The same limit passed by a session's override names the session and its key."""
    _patterned(tmp_path, 101, 10)
    s = tmp_path / "big.toml"
    s.write_text('design = "pat.toml"\n[overrides]\n"contacts.c0.pattern.count" = 1000\n'
                 + "".join(f'"contacts.c{i}.pattern.count" = 1000\n' for i in range(1, 101)))
    with _deadline(60):
        r = run_main(["check", str(s)], tmp_path)
    _refused(r, "big.toml:", "overrides.", "101,000 contacts")


def test_a_joint_tree_past_pybullets_link_limit_is_refused(tmp_path, run_main):
    """128 slider joints on the ground make one PyBullet multibody of 128 links: PyBullet
    fails ("Joint index out-of-range", exit 3 before); refused as the key `joints`."""
    lines = ['name = "chain"', "[run]", "duration_s = 0.01", "dt_s = 1e-4", "[bodies]"]
    lines += [f"b{i} = {OSC_BODY}" for i in range(128)]
    lines += ["[joints]"] + [f'j{i} = {{ type = "slider", parent = "ground", child = "b{i}", '
                             'origin_m = [0.0, 0.0, 0.0], axis = [1.0, 0.0, 0.0] }'
                             for i in range(128)]
    d = tmp_path / "chain.toml"
    d.write_text("\n".join(lines) + "\n")
    with _deadline(60):
        r = run_main(["check", str(d)], tmp_path)
    _refused(r, "chain.toml", "key 'joints'", "128 links", "127")


def test_a_run_whose_time_series_would_not_fit_names_the_duration(tmp_path, run_main):
    """The oscillator for 500 s at dt 1e-5 s sampled every step: 5e7 samples of its time
    series (~11 GB) is refused before the build, naming the session's [run] key."""
    s = tmp_path / "long.toml"
    s.write_text('design = "oscillator"\n[run]\nduration_s = 500\ndt_s = 1e-5\n'
                 'sample_rate_hz = 1e5\nsteady_window_s = 1.0\n')
    with _deadline(60):
        r = run_main(["check", str(s)], tmp_path)
    _refused(r, "long.toml:", "key 'run.duration_s'", "50,000,000 steps", "GB")


def test_the_counts_from_the_file_are_the_validated_designs():
    """What sizing counts from a raw design dict (patterns multiplied out, templates
    expanded) is what the validated model holds, for every built-in design: the MS9E's
    70 contacts come from patterns of the template."""
    from combviz.design import sizing
    from combviz.design.load import builtin_designs, expand_template, load_design

    for name, path in builtin_designs().items():
        design, raw, _ = load_design(path, install=False)
        n = sizing.counts(expand_template(raw, file=path))
        assert n["bodies"] == len(design.bodies), name
        assert n["contacts"] == len(design.contacts), name
        dofs = sum(len(j.dof_axes()) if j.type != "fixed" else 0 for j in design.joints.values())
        assert n["joint_dofs"] == dofs, name
        assert sizing.design_counts(design)["contacts"] == len(design.contacts)


def test_check_says_the_size(tmp_path, run_main):
    """`check` prints the estimate it held to the limits."""
    r = run_main(["check", str(_bodies(tmp_path / "few.toml", 10))], tmp_path)
    assert r.returncode == 0, r.stderr
    assert re.search(r"size: ~[\d.]+ [kMG]B and under a second to build, ~[\d.]+ [kMG]B for "
                     r"the run", r.stdout), r.stdout


# ------------------------------------------------------------------ 2. SIGTERM in a build
def test_sigterm_during_a_pybullet_build_ends_the_run_at_once(tmp_path):
    """A run of 1,000 free bodies (allowed: its mobility measurement is 6,000 PyBullet steps,
    about a minute and a half) gets SIGTERM while the world is built and measured: the process
    is gone within a few seconds (< 10 s asserted), killed by the signal (its default action:
    a handler cannot run inside PyBullet's C code), and nothing is written: no output folder,
    no debris beside it."""
    d = _bodies(tmp_path / "many.toml", 1000)
    before = sorted(p.name for p in tmp_path.iterdir())
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "run", str(d), "--out",
                          str(tmp_path / "out")], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
    try:
        t_end = time.monotonic() + 120
        head = ""
        while "1000 bodies" not in head and time.monotonic() < t_end:
            line = p.stderr.readline()  # printed just before the world is built
            if not line:
                break
            head += line
        assert "1000 bodies" in head, head
        time.sleep(1.0)  # inside the build and the mobility measurement
        p.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail("combviz run ignored SIGTERM inside the PyBullet build")
        gone_s = time.monotonic() - t0
        err = head + p.stderr.read()
    finally:
        if p.poll() is None:
            p.kill()
        p.communicate()
    assert p.returncode == -signal.SIGTERM, (p.returncode, err)
    assert gone_s < 10.0, gone_s
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing half-written


def test_the_run_loop_returns_to_python_often_and_the_results_do_not_change(monkeypatch):
    """A compiled call of the run loop lasts at most about SEGMENT_S (a signal's handler runs
    only between calls; a large design's 1 % of a run took minutes): with SEGMENT_S tiny the
    oscillator's run is cut into a call every step or so, and every sample is the same, bit
    for bit, as in 1 % segments."""
    import numpy as np

    from combviz.design.load import load_session
    from combviz.engine import capi
    from combviz.engine import sim as S

    sess = load_session(Path(__file__).parents[1] / "assets" / "designs" / "oscillator.toml")
    run = sess.run.model_copy(update={"duration_s": 0.2, "steady_window_s": 0.1})
    calls = []
    real = capi.run_steps

    def counted(*a):
        calls.append(1)
        return real(*a)

    monkeypatch.setattr(capi, "run_steps", counted)
    res = {}
    for seg in (S.SEGMENT_S, 1e-9):
        monkeypatch.setattr(S, "SEGMENT_S", seg)
        calls.clear()
        sim = S.Simulation(sess.design, dt_s=run.dt_s)
        try:
            if sim._c is None:
                pytest.skip(f"no compiled loop here: {sim.capi_reason}")
            res[seg] = (sim.run(run), len(calls))
        finally:
            sim.close()
    (a, n_a), (b, n_b) = res.values()
    steps = int(round(run.duration_s / run.dt_s))
    assert n_a <= 110 and n_b >= steps // 2, (n_a, n_b, steps)
    for x, y in ((a.t_s, b.t_s), (a.bodies, b.bodies), (a.loads, b.loads)):
        assert np.array_equal(x, y)


# ------------------------------------------------------------------ 3. load CSVs, other inputs
def _csv_session(tmp_path: Path, csv: str) -> Path:
    d = tmp_path / "csvd.toml"
    d.write_text('extends = "oscillator"\n[loads.drive]\nbody = "block"\n'
                 'direction = [1.0, 0.0, 0.0]\nframe = "world"\nramp = false\n'
                 f'harmonics = []\ncsv = {{ file = "{csv}" }}\n')
    s = tmp_path / "csvs.toml"
    s.write_text('design = "csvd.toml"\n')
    return s


@pytest.fixture
def fifo(tmp_path):
    f = tmp_path / "pipe.csv"
    os.mkfifo(f)
    return f


@pytest.mark.parametrize("kind", ["dev-zero", "fifo", "folder", "over-100-MB"])
def test_a_load_csv_that_is_not_a_regular_file_or_too_large_is_refused_unread(
        tmp_path, run_main, kind, request):
    """/dev/zero (grew to 2.18 GB, then exit 3), a FIFO (blocked forever), a folder and a
    101 MB file (sparse: nothing is written to disk) are refused by stat before they are
    opened: exit 2 naming the key `loads.drive.csv.file` and the file (< 10 s)."""
    if kind == "dev-zero":
        csv = "/dev/zero"
    elif kind == "fifo":
        csv = str(request.getfixturevalue("fifo"))
    elif kind == "folder":
        (tmp_path / "adir").mkdir()
        csv = str(tmp_path / "adir")
    else:
        big = tmp_path / "big.csv"
        with open(big, "wb") as fh:
            fh.truncate(101 * 10**6)
        csv = str(big)
    d = _csv_session(tmp_path, csv)
    t0 = time.monotonic()
    with _deadline(30):
        r = run_main(["check", str(d)], tmp_path)
    why = {"dev-zero": "character device", "fifo": "FIFO", "folder": "is a folder",
           "over-100-MB": "too large"}[kind]
    _refused(r, "key 'loads.drive.csv.file'", Path(csv).name, why)
    assert time.monotonic() - t0 < 10.0


@pytest.mark.parametrize("what", ["session", "design", "overrides_from", "hardness-table"])
def test_every_input_toml_from_a_user_path_is_stat_checked(tmp_path, run_main, fifo, what):
    """A FIFO given as the session, as the design, in overrides_from, or as a material's
    hardness table is refused before it is opened (no hang), exit 2 naming it."""
    f = str(fifo.with_suffix(".toml"))
    fifo.rename(f)
    s = tmp_path / "s.toml"
    if what == "session":
        s = Path(f)
    elif what == "design":
        s.write_text(f'design = "{f}"\n')
    elif what == "overrides_from":
        s.write_text(f'design = "oscillator"\noverrides_from = ["{Path(f).name}"]\n')
    else:
        s.write_text('design = "oscillator"\n[overrides]\n'
                     f'"materials" = {{ m = {{ hardness_table = "{f}" }} }}\n')
    with _deadline(30):
        r = run_main(["check", str(s)], tmp_path)
    _refused(r, "pipe.toml")
    assert "not a regular file" in r.stderr or "not found" not in r.stderr, r.stderr
