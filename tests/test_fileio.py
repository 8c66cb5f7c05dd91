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


def test_plain_gives_json_types_and_keeps_non_finite_floats():
    """fileio.plain (the install cache's hash and store, the wear maps' meta through
    json_safe): numpy and paths to JSON's types, keys as text, inf and nan kept."""
    import json
    from pathlib import Path

    from combviz.fileio import plain

    x = {1: (np.float64(0.5), np.int64(3)), "a": np.array([[1.0, np.inf], [np.nan, 2.0]]),
         "p": Path("/x/y.toml"), "s": "t", "n": None}
    p = plain(x)
    assert list(p) == ["1", "a", "p", "s", "n"]
    assert p["1"] == [0.5, 3] and type(p["1"][0]) is float and type(p["1"][1]) is int
    assert p["a"][0] == [1.0, float("inf")] and np.isnan(p["a"][1][0]) and p["a"][1][1] == 2.0
    assert p["p"] == "/x/y.toml" and p["s"] == "t" and p["n"] is None
    json.dumps(p, allow_nan=True)  # every value is of JSON's types
    strict = json_safe(p)
    assert strict["a"] == [[1.0, None], [None, 2.0]]
    json.dumps(strict, allow_nan=False)
