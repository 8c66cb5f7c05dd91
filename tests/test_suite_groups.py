"""How tests/conftest.py spreads the suite over the xdist workers: a test sharing a
module-scoped fixture of its file is kept with its file (the fixture computed once), a test of
none goes to any worker, and every SERIAL entry names a test that exists; the units run in the
order unit_order gives (the kernel-free ones first, then the longest first); and a process
meeting a numba compilation while the suite's warm-up child compiles waits for it
(combviz/laws/_jit.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest
from conftest import EARLY, NOT_EARLY, REPO, SERIAL, SLOW_S, is_early, unit_of, unit_order


@pytest.fixture(scope="module")
def shared():
    return object()


def test_a_test_sharing_a_module_fixture_runs_with_its_file(shared, request):
    mark = request.node.get_closest_marker("xdist_group")
    assert mark is not None and mark.args[0] == "tests/test_suite_groups.py"


def test_a_test_of_no_shared_fixture_goes_to_any_worker(request, tmp_path):
    # tmp_path (and tmp_path_factory, session-scoped, a plugin's) does not bind a test
    assert request.node.get_closest_marker("xdist_group") is None


def test_every_serial_entry_names_a_test_and_its_group_is_serial(request):
    for entry in SERIAL:
        file, name = entry.split("::", 1)
        text = (REPO / file).read_text()
        assert f"def {name}" in text, f"SERIAL names no test: {entry}"
    for item in request.session.items:  # the selected ones: kept serial, or with their file
        if item.nodeid.startswith(SERIAL):
            mark = item.get_closest_marker("xdist_group")
            assert mark is not None, item.nodeid
            assert mark.args[0] in ("serial", item.nodeid.split("::", 1)[0]), item.nodeid


class _Item:
    """What unit_order reads of a pytest item: its node id and its xdist_group mark."""

    def __init__(self, nodeid: str, group: str | None = None):
        self.nodeid = nodeid
        self.group = group

    def get_closest_marker(self, name):
        assert name == "xdist_group"
        return pytest.mark.xdist_group(self.group).mark if self.group else None


def test_unit_order_puts_the_kernel_free_units_first_then_the_longest(monkeypatch):
    import conftest

    monkeypatch.setattr(conftest, "EARLY", ("tests/test_e.py",))
    monkeypatch.setattr(conftest, "NOT_EARLY", ("tests/test_e.py::test_compiles",))
    monkeypatch.setattr(conftest, "SLOW_S", {"tests/test_a.py::test_slow": 50.0, "big": 80.0})
    monkeypatch.setattr(conftest, "DEFAULT_S", 1.0)
    items = [
        _Item("tests/test_a.py::test_quick"),                   # 1 s
        _Item("tests/test_a.py::test_slow"),                    # 50 s
        _Item("tests/test_b.py::test_1", "tests/test_b.py"),    # a group of three: 3 s
        _Item("tests/test_b.py::test_2", "tests/test_b.py"),
        _Item("tests/test_e.py::test_compiles"),                # in EARLY's file, not early
        _Item("tests/test_e.py::test_free"),                    # early
        _Item("tests/test_b.py::test_3", "tests/test_b.py"),
        _Item("tests/test_c.py::test_x", "big"),                # a group named in SLOW_S: 80 s
        _Item("tests/test_e.py::test_free2"),                   # early
    ]
    got = [i.nodeid for i in unit_order(items)]
    assert got == [
        "tests/test_e.py::test_free", "tests/test_e.py::test_free2",
        "tests/test_c.py::test_x",
        "tests/test_a.py::test_slow",
        "tests/test_b.py::test_1", "tests/test_b.py::test_2", "tests/test_b.py::test_3",
        "tests/test_a.py::test_quick", "tests/test_e.py::test_compiles",
    ]


def test_this_sessions_items_are_in_unit_order(request):
    items = request.session.items
    assert [i.nodeid for i in items] == [i.nodeid for i in unit_order(items)]
    flags = [is_early(i.nodeid) for i in items]
    assert flags == sorted(flags, reverse=True)  # no early test after a later one
    seen: list[str] = []  # a unit's tests are together
    for item in items:
        u = unit_of(item)
        if not seen or seen[-1] != u:
            assert u not in seen, f"unit {u} split"
            seen.append(u)


def test_every_early_slow_and_not_early_entry_names_what_exists():
    for file in EARLY:
        assert (REPO / file).is_file(), file
    for entry in (*SLOW_S, *NOT_EARLY):
        file, _, name = entry.partition("::")
        if entry == "serial":
            continue
        assert (REPO / file).is_file(), entry
        if name:
            assert f"def {name.split('[', 1)[0]}" in (REPO / file).read_text(), entry
            if "[" in name:  # a parameter id: that case exists
                assert name.split("[", 1)[1].rstrip("]") in (REPO / file).read_text(), entry


CHILD = """\
import sys
import combviz.laws._jit  # noqa: F401  (installs the wait)
import numba

@numba.njit
def twice(x):
    return 2 * x

print("ready", flush=True)
print(twice(21), flush=True)
"""


def test_a_first_compilation_waits_for_the_warmup_flag(tmp_path):
    flag = tmp_path / "done"
    env = {**os.environ, "COMBVIZ_NUMBA_WARMUP": str(flag), "NUMBA_CACHE_DIR": str(tmp_path)}
    p = subprocess.Popen([sys.executable, "-c", CHILD], env=env, cwd=REPO, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(3.0)  # no flag yet: the compilation has not started
        assert p.poll() is None
        assert not (tmp_path / "waits").exists()
        flag.write_text("0")
        out, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert out.strip() == "42"
    waited = (tmp_path / "waits").read_text().splitlines()
    assert len(waited) == 1 and waited[0].split("\t")[1] == "twice"


def test_no_wait_without_the_variable_or_once_the_flag_exists(tmp_path):
    flag = tmp_path / "done"
    flag.write_text("0")
    for env_extra in ({}, {"COMBVIZ_NUMBA_WARMUP": str(flag)}):
        env = {k: v for k, v in os.environ.items() if k != "COMBVIZ_NUMBA_WARMUP"}
        env.update(env_extra, NUMBA_CACHE_DIR=str(tmp_path))
        r = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=REPO, text=True,
                           capture_output=True, timeout=300)
        assert r.returncode == 0, r.stderr
        assert r.stdout.split() == ["ready", "42"]
    assert not (tmp_path / "waits").exists()
