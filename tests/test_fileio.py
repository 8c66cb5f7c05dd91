"""Atomic saves (combviz.fileio) and the results JSON cleaner."""

import math
import stat

import numpy as np
import pytest

from combviz.fileio import atomic_write, atomic_write_text, json_safe


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    p = tmp_path / "a.txt"
    atomic_write_text(p, "old")

    def boom(tmp):
        with open(tmp, "w") as fh:
            fh.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError):
        atomic_write(p, boom)
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.txt"]


def test_saved_files_are_readable_by_all(tmp_path):
    p = atomic_write_text(tmp_path / "sub" / "b.toml", "x = 1\n")
    assert stat.S_IMODE(p.stat().st_mode) == 0o644 and p.read_text() == "x = 1\n"


def test_json_safe():
    x = {"a": np.float64(1.5), "b": [math.nan, math.inf, -math.inf], "c": (np.int64(2),)}
    assert json_safe(x) == {"a": 1.5, "b": [None, None, None], "c": [2]}
    assert json_safe(x, inf_as_text=True)["b"] == [None, "inf", "-inf"]
