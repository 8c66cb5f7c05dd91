import copy
import os
import tomllib
from pathlib import Path

import pytest

from combviz.spec.load import builtin_designs

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def design_raw():
    """Return a function giving a fresh raw dict of a built-in design."""

    def get(name: str) -> dict:
        return copy.deepcopy(tomllib.loads(builtin_designs()[name].read_text()))

    return get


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
