import copy
import os
import subprocess
import sys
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
    "tests/test_campaign_outputs.py::test_a_killed_assembly_and_a_killed_replace_are_cleaned_up",
    "tests/test_campaign_outputs.py::test_ctrl_c_on_a_sweep_is_one_line",
    "tests/test_campaign_outputs.py::test_killing_calibrate_leaves_no_pool_worker",
    "tests/test_campaign_outputs.py::test_serve_fails_fast_on_an_address_it_cannot_bind",
    "tests/test_campaign_outputs.py::test_sigterm_stops_a_run_like_ctrl_c",
    "tests/test_cli_help.py::test_run_stops_on_sigint_when_started_with_sigint_ignored",
    "tests/test_cli_help.py::test_replay_stops_on_sigint_even_when_backgrounded",
    "tests/test_record.py::test_interrupted_run_leaves_a_valid_recording",
    "tests/test_record.py::test_ctrl_c_on_the_cli_keeps_the_recording",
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


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            group = xdist_group_of(item)
            if group is not None:
                item.add_marker(pytest.mark.xdist_group(group))


# numba compiles the kernels once per cache (~100 s; the cache is keyed by the compiled sources,
# combviz/laws/_jit.py).  Two workers meeting a cold cache would both compile them, so the
# controlling process compiles them first, in a child process, before the workers start.
WARM = """\
from combviz.engine.sim import Simulation
from combviz.design.load import load_design
d, _, path = load_design("ms9e")
sim = Simulation(d, design_file=str(path))
sim.run(d.run.model_copy(update={"duration_s": 20 * sim.dt_s, "ramp_s": 0.0,
                                 "stop_when_steady": False, "steady_window_s": None}))
"""
_warmed: list[str] = []


@pytest.hookimpl(trylast=True)
def pytest_configure(config):
    if (hasattr(config, "workerinput") or config.option.collectonly
            or not config.getoption("numprocesses", None)):
        return  # a worker, a collection, or no xdist: the first test compiles what it needs
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", WARM], cwd=REPO, capture_output=True, text=True,
                       timeout=1800)
    took = time.perf_counter() - t0
    if r.returncode == 0:
        _warmed.append(f"numba kernels compiled or loaded before the workers: {took:.1f} s")
    else:  # the tests that need the kernels will say what is wrong
        tail = " | ".join(r.stderr.strip().splitlines()[-3:])
        _warmed.append(f"numba warm-up failed (exit {r.returncode}, {took:.1f} s): {tail}")


def pytest_report_header(config):
    return list(_warmed)
