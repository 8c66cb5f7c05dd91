"""How tests/conftest.py spreads the suite over the xdist workers: a test sharing a
module-scoped fixture of its file is kept with its file (the fixture computed once), a test of
none goes to any worker, and every SERIAL entry names a test that exists."""

from __future__ import annotations

import pytest
from conftest import REPO, SERIAL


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
