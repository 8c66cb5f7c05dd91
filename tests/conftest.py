import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
import traceback
import warnings
from pathlib import Path

import pytest

from combviz.design.load import builtin_designs

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def design_raw():
    """Return a function giving a fresh raw dict of a built-in design."""

    def get(name: str) -> dict:
        return copy.deepcopy(tomllib.loads(builtin_designs()[name].read_text()))

    return get


SHORT_RUN = {"duration_s": 0.12, "ramp_s": 0.02, "steady_window_s": 0.05}


def short_session(tmp_path: Path, run: dict | None = None) -> Path:
    """The calibrated MS9E session as a short, uncalibrated-block-free session file
    (``tmp_path/short.toml``: its design and overrides, no [calibration], a 0.12 s run unless
    ``run`` is given): what the serve and viewer tests start."""
    import tomli_w

    data = tomllib.loads((REPO / "sessions" / "ms9e_baseline.toml").read_text(encoding="utf-8"))
    data.pop("calibration", None)
    data["name"] = "short"
    data["run"] = dict(run or SHORT_RUN)
    p = tmp_path / "short.toml"
    p.write_text(tomli_w.dumps(data))
    return p


@pytest.fixture
def run_main(capfd):
    """A function running ``combviz.cli.main(args)`` in folder ``cwd``, in this process, as the
    command line would (the hostile-input campaigns: a child process per case cost ~2 s of
    imports each): its exit status (argparse's SystemExit included) and everything written to
    file descriptors 1 and 2 meanwhile (``capfd``: Python's and C's output), as a
    CompletedProcess.  An exception escaping main() is written out as the interpreter would
    (a "Traceback"), so the test sees it.  Warnings are shown, not raised: the suite's
    filterwarnings=error is not the command's."""
    from combviz.cli import main

    def run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
        capfd.readouterr()  # what came before is not the command's
        old = Path.cwd()
        os.chdir(cwd)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("default")
                try:
                    rc = main(list(args))
                except SystemExit as exc:
                    rc = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
                except Exception:  # noqa: BLE001 - a bare traceback is what the tests refuse
                    traceback.print_exc()
                    rc = 1
        finally:
            os.chdir(old)
        sys.stdout.flush()
        sys.stderr.flush()
        out, err = capfd.readouterr()
        return subprocess.CompletedProcess(["combviz", *args], rc, out, err)

    return run


# ----------------------------------------------------------------------------- file checks
# (the hostile-input tests' one way to say "nothing of the user's changed")


def tree_snapshot(root: Path) -> dict[str, str]:
    """Every path below ``root`` (links not followed, never read through) with a digest of
    its content: its size and the sha1 of its first 16 MB (a 5 GB sparse file is not read
    whole), "dir", "link:TARGET", or "special" (a FIFO or socket: never opened)."""
    import hashlib
    import os

    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_symlink():
            out[rel] = "link:" + os.readlink(p)
        elif p.is_dir():
            out[rel] = "dir"
        elif p.is_file():
            with open(p, "rb") as fh:
                out[rel] = f"{p.stat().st_size}:{hashlib.sha1(fh.read(1 << 24)).hexdigest()}"
        else:
            out[rel] = "special"
    return out


def files_of(folder: Path) -> dict[str, bytes]:
    """The regular files below ``folder`` (links left out) and their bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.is_symlink()}


def one_line(err: str) -> str:
    """A refusal's stderr: no traceback and exactly one non-empty line, returned."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """In CI (``CI=true``, which `.ci/run` sets) a skipped test is a failure: CI runs every test
    the suite ships, so a missing browser, rerun CLI or compiled path cannot pass silently.
    Expected failures (xfail) stay what they are."""
    outcome = yield
    rep = outcome.get_result()
    if os.environ.get("CI") == "true" and rep.skipped and not hasattr(rep, "wasxfail"):
        reason = rep.longrepr[2] if isinstance(rep.longrepr, tuple) else str(rep.longrepr)
        rep.outcome = "failed"
        rep.longrepr = f"skipped in CI (CI=true runs every shipped test): {reason}"


# ------------------------------------------------------------------ the suite on two workers
# pyproject's addopts run the suite with pytest-xdist (``-n 2 --dist loadgroup``).  Tests are
# independent (tmp_path, port 0), so each goes to whichever worker is free, except:
# - the tests sharing a module-scoped fixture of their file run on one worker, so the fixture
#   (an MS9E run, an ensemble, a server) is computed once, as without xdist;
# - the tests that send signals at a moment or wait on a child process with a deadline
#   (SERIAL) run on one worker, one after the other, so two of them never compete.
SERIAL = (
    "tests/test_campaign_outputs.py::test_ctrl_c_before_the_steady_window_says_so",
    "tests/test_campaign_outputs.py::test_sigkill_keeps_the_earlier_output_and_the_next_run",
    "tests/test_campaign_outputs.py::test_a_killed_assembly_is_cleaned_up",
    "tests/test_campaign_outputs.py::test_ctrl_c_on_a_sweep_is_one_line",
    "tests/test_campaign_outputs.py::test_killing_calibrate_leaves_no_pool_worker",
    "tests/test_campaign_outputs.py::test_serve_fails_fast_on_an_address_it_cannot_bind",
    "tests/test_campaign_outputs.py::test_sigterm_stops_a_run_like_ctrl_c",
    "tests/test_cli_help.py::test_run_stops_on_sigint_when_started_with_sigint_ignored",
    "tests/test_cli_help.py::test_replay_stops_on_sigint_even_when_backgrounded",
    "tests/test_record.py::test_interrupted_run_leaves_a_valid_recording",
    "tests/test_record.py::test_ctrl_c_on_the_cli_keeps_the_recording",
    "tests/test_serve_exit.py::test_serve_stopped_by_a_signal_exits_130",
    "tests/test_study_folders.py::test_an_interrupted_fresh_loses_none_of_the_old_points",
    "tests/test_sizing.py::test_sigterm_during_a_pybullet_build_ends_the_run_at_once",
)


def xdist_group_of(item) -> str | None:
    """The xdist group an item is given (None: any worker): its file's, when it uses a
    module- (or class-, package-, session-) scoped fixture defined in the suite; "serial" for
    SERIAL; else none.  An explicit ``xdist_group`` mark is left as it is."""
    module = item.nodeid.split("::", 1)[0]
    info = getattr(item, "_fixtureinfo", None)
    for name in item.fixturenames if info is not None else ():
        defs = info.name2fixturedefs.get(name) or ()
        for fd in defs[-1:]:
            # baseid "": a plugin's fixture (tmp_path_factory, ...), cheap and per worker
            if fd.scope != "function" and fd.baseid:
                return f"session-{name}" if fd.scope == "session" else module
    if item.nodeid.startswith(SERIAL):
        return "serial"
    return None


# The order the two workers take the suite's units in (a unit: an xdist group, or a test of
# none; pyproject's --no-loadscope-reorder keeps this order).  First the tests that compile no
# numba kernel (EARLY: they run while the warm-up child compiles), then the units longest first,
# so that no long unit starts near the end and leaves the other worker idle.  SLOW_S: seconds a
# unit took in the CI emulation (`bash .ci/run`, --durations: setup and call); any other test
# counts DEFAULT_S.  A stale figure only changes the order, never what runs.
EARLY = (
    "tests/test_campaign_inputs.py",
    "tests/test_docs.py",
    "tests/test_spec.py",
    "tests/test_fileio.py",
    "tests/test_suite_groups.py",
    "tests/test_viewer_pacing.py",
)
# the EARLY files' tests that do compile (the CI emulation's waits: each held its worker until
# the warm-up ended; a probe of Dispatcher.compile sees only a process's first compiling test)
NOT_EARLY = (
    "tests/test_campaign_inputs.py::test_hostile_input_is_one_line_exit_2_and_writes_nothing"
    "[installed-interference-5mm]",
    "tests/test_campaign_inputs.py::test_hostile_input_is_one_line_exit_2_and_writes_nothing"
    "[installed-heavy-liner]",
    "tests/test_docs.py::test_tutorial_check_and_runs",
    # the CI emulation of 43f8c28: waited 70 s for the warm-up (it installs a combustor)
    "tests/test_spec.py::test_a_bad_item_of_a_listed_override_is_named",
)
SLOW_S = {  # the CI emulation of main 292a4e3 (loaded, 15-25; 3,809 s of tests): setup + call
    "tests/test_ensemble.py": 760.0,
    "tests/test_browser_figures.py::test_browser_chart_and_table_agree_for_every_group_and_"
    "dead_controls_say_so": 551.0,
    "tests/test_runfast.py::test_a_warm_run_imports_no_matplotlib_pint_or_trimesh_and_writes_"
    "the_slow_paths_files": 464.0,
    "tests/test_viewer.py::test_browser_hostile_typed_values_are_refused_and_the_field_restored":
        359.0,
    "tests/test_record.py": 300.0,
    "tests/test_fsweep.py": 270.0,
    "tests/test_viewer.py": 250.0,
    "tests/test_study_speed.py::test_a_cans_row_from_the_ring_equals_that_can_run_alone": 190.0,
    "serial": 150.0,
    "tests/test_campaign.py": 120.0,  # one group (its serve and sweep are shared)
    "tests/test_viewer.py::test_browser_change_a_stop_clearance_and_watch_the_table": 140.0,
    "tests/test_worn_through.py::test_the_ms9eu_outputs_show_no_depth_beyond_a_part": 131.0,
    "tests/test_studies.py::test_bench_studies_runs_every_point_on_both_clusters": 128.0,
    "tests/test_figure_text.py": 110.0,
    "tests/test_engine.py::test_registered_laws_run_from_design_and_match_builtins": 106.0,
    "tests/test_install_cache.py::test_run_from_the_cache_writes_the_cold_runs_summary": 105.0,
    "tests/test_docs.py::test_tutorial_check_and_runs": 90.0,
}
DEFAULT_S = 1.0


def is_early(nodeid: str) -> bool:
    return nodeid.split("::", 1)[0] in EARLY and nodeid not in NOT_EARLY


def unit_of(item) -> str:
    """The unit the scheduler hands a worker: the item's xdist group, else the item itself."""
    mark = item.get_closest_marker("xdist_group")
    return mark.args[0] if mark is not None and mark.args else item.nodeid


def unit_order(items) -> list:
    """``items`` in the order described at EARLY and SLOW_S (a unit's items keep their order)."""
    units: dict[str, list[int]] = {}
    for i, item in enumerate(items):
        units.setdefault(unit_of(item), []).append(i)

    def weight(unit: str, idx: list[int]) -> float:
        if unit in SLOW_S:
            return SLOW_S[unit]
        return sum(SLOW_S.get(items[i].nodeid, DEFAULT_S) for i in idx)

    def early(idx: list[int]) -> bool:
        return all(is_early(items[i].nodeid) for i in idx)

    ranked = sorted(units.items(),
                    key=lambda u: (not early(u[1]), -weight(*u) if not early(u[1]) else 0.0,
                                   u[1][0]))
    return [items[i] for _, idx in ranked for i in idx]


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = xdist_group_of(item)
            if group is not None:
                item.add_marker(pytest.mark.xdist_group(group))
    items[:] = unit_order(items)


# numba compiles the kernels once per cache (~100 s; the cache is keyed by the compiled sources,
# combviz/laws/_jit.py).  Two workers meeting a cold cache would both compile them, so the
# controlling process starts a child compiling them, and the workers start meanwhile on the tests
# that need no kernel (EARLY, first in the order below).  A process meeting its first numba
# compilation before the child ends (a worker, or a `combviz` a test started) waits for it
# (COMBVIZ_NUMBA_WARMUP, combviz/laws/_jit.py) and then loads the child's work from the cache.
WARM = """\
from combviz.engine.sim import Simulation
from combviz.design.load import load_design
d, _, path = load_design("ms9e")
sim = Simulation(d, design_file=str(path))
sim.run(d.run.model_copy(update={"duration_s": 20 * sim.dt_s, "ramp_s": 0.0,
                                 "stop_when_steady": False, "steady_window_s": None}))
"""
_warmed: list[str] = []
_warmup: dict = {}


def _watch_warmup(proc: subprocess.Popen, flag: Path, t0: float) -> None:
    """Wait for the warm-up child, say how it went, and create ``flag`` whatever happened (the
    waiting processes go on: a test that needs the kernels then says what is wrong)."""
    try:
        try:
            _, err = proc.communicate(timeout=1800)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        took = time.perf_counter() - t0
        if proc.returncode == 0:
            _warmed.append(f"numba kernels compiled or loaded in a child beside the first "
                           f"tests: {took:.1f} s")
        else:
            tail = " | ".join((err or "").strip().splitlines()[-3:])
            _warmed.append(f"numba warm-up failed (exit {proc.returncode}, {took:.1f} s): {tail}")
    finally:
        tmp = flag.with_name(flag.name + ".tmp")
        tmp.write_text(str(proc.returncode))
        os.replace(tmp, flag)


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    if (hasattr(config, "workerinput") or config.option.collectonly
            or not config.getoption("numprocesses", None)):
        return  # a worker, a collection, or no xdist: the first test compiles what it needs
    folder = Path(tempfile.mkdtemp(prefix="combviz-warmup-"))
    flag = folder / "done"
    env = {k: v for k, v in os.environ.items() if k != "COMBVIZ_NUMBA_WARMUP"}
    proc = subprocess.Popen([sys.executable, "-c", WARM], cwd=REPO, env=env, text=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    # the workers (started after this hook) and what they start inherit it
    os.environ["COMBVIZ_NUMBA_WARMUP"] = str(flag)
    watcher = threading.Thread(target=_watch_warmup, args=(proc, flag, time.perf_counter()),
                               daemon=True)
    watcher.start()
    _warmup.update(proc=proc, folder=folder, flag=flag, watcher=watcher)


def pytest_unconfigure(config):
    proc = _warmup.pop("proc", None)
    if proc is None:
        return
    if proc.poll() is None:  # the run ended first (an interrupt, a collection error)
        proc.kill()
    _warmup["watcher"].join(30)
    os.environ.pop("COMBVIZ_NUMBA_WARMUP", None)
    shutil.rmtree(_warmup["folder"], ignore_errors=True)


def pytest_report_header(config):
    if "proc" in _warmup:
        return ["numba kernels: compiling or loading in a child while the workers start"]
    return []


# the hostile campaign's totals (tests/test_campaign.py records each case's class as the user
# property "campaign"; under xdist the reports carry it to this, the controlling process)
_campaign: dict[str, dict] = {}


def pytest_runtest_logreport(report):
    if report.when == "call":
        for name, value in report.user_properties:
            if name == "campaign":
                row = json.loads(value)
                _campaign[row["id"]] = row


def campaign_totals(rows) -> str:
    """One line: cases, clean refusals, accepted, interrupted and each failure class (the
    failures of PENDING cases counted apart)."""
    from collections import Counter

    done = Counter(r["class"] for r in rows if not r["pending"])
    pend = Counter(r["class"] for r in rows if r["pending"])
    fails = ("hang", "traceback", "data loss", "wrong-accepted", "wrong-refused",
             "unclear refusal", "half-written")
    line = (f"hostile campaign: {len(rows)} cases, {done['clean refusal']} clean refusals, "
            f"{done['accepted']} accepted, {done['interrupted']} interrupted; "
            + ", ".join(f"{done[f]} {f}" for f in fails))
    if pend:
        line += (f"; pending (xfail) {sum(pend.values())}: "
                 + ", ".join(f"{n} {c}" for c, n in sorted(pend.items())))
    return line


def pytest_terminal_summary(terminalreporter):
    if _campaign:
        terminalreporter.write_line(campaign_totals(list(_campaign.values())))
    for line in _warmed:
        terminalreporter.write_line(line)
    if "folder" in _warmup and (_warmup["folder"] / "waits").exists():
        # each line: seconds waited, the function, the test (combviz/laws/_jit.py)
        rows = [ln.split("\t") for ln in (_warmup["folder"] / "waits").read_text().splitlines()]
        rows = sorted((r for r in rows if len(r) == 3), key=lambda r: -float(r[0]))
        total = sum(float(r[0]) for r in rows)
        terminalreporter.write_line(
            f"  {len(rows)} processes waited for it, {total:.0f} s in all; the longest: "
            + "; ".join(f"{r[0]} s {r[2].split(' ')[0]}" for r in rows[:4]))
