"""The installed-state cache (combviz.combustor.install_cache): a hit returns the solved state
bit for bit, a changed design misses, a corrupt or stale entry is solved again and rewritten,
and a run from the cache writes the same summary.json as a run that solved the state."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from combviz.combustor import install_cache as ic
from combviz.combustor.install import install
from combviz.design.load import builtin_designs, expand_template, read_design_raw
from combviz.design.model import Design

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(d))
    monkeypatch.delenv("COMBVIZ_NO_CACHE", raising=False)
    return d / "installed"


@pytest.fixture(scope="module")
def raw_ms9e():
    path = builtin_designs()["ms9e"]
    return expand_template(read_design_raw(path), file=path), str(path)


class Counting:
    """The real solve, counted."""

    def __init__(self):
        self.calls = 0

    def __call__(self, raw, *, design_file):
        self.calls += 1
        return install(raw, design_file=design_file)


def same_bits(a, b, where="") -> list[str]:
    """Where two nested states differ: floats compared by their 64 bits (NaN included), lists
    and tuples alike."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return [f"{where}: keys {sorted(set(a) ^ set(b))}"]
        return [d for k in a for d in same_bits(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        if len(a) != len(b):
            return [f"{where}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b)) for d in same_bits(x, y, f"{where}[{i}]")]
    if isinstance(a, float) or isinstance(b, float):
        if not (isinstance(a, float) and isinstance(b, float)):
            return [f"{where}: {type(a).__name__} != {type(b).__name__}"]
        return [] if struct.pack("<d", a) == struct.pack("<d", b) else [f"{where}: {a!r} != {b!r}"]
    return [] if (type(a) is type(b) and a == b) else [f"{where}: {a!r} != {b!r}"]


def test_hit_equals_the_solve_bit_for_bit_and_a_changed_design_misses(cache, raw_ms9e):
    raw, file = raw_ms9e
    solve = Counting()
    cold = ic.cached_install(raw, design_file=file, solve=solve)
    assert solve.calls == 1 and len(list(cache.glob("*.json"))) == 1
    warm = ic.cached_install(raw, design_file=file, solve=solve)
    assert solve.calls == 1, "the second install of the same design was solved again"
    assert warm is not cold
    assert same_bits(cold, warm) == []
    assert Design.model_validate(cold) == Design.model_validate(warm)
    # every float of the shims and the settled state survives (not only the printed digits)
    assert any(isinstance(v, float) and v != round(v, 12)
               for v in cold["meta"]["installed"]["face_shims_m"].values())

    changed = json.loads(json.dumps(raw))
    changed["bodies"]["liner"]["mass_kg"] = raw["bodies"]["liner"]["mass_kg"] * 1.05
    other = ic.cached_install(changed, design_file=file, solve=solve)
    assert solve.calls == 2, "a heavier liner was taken from the cache"
    assert len(list(cache.glob("*.json"))) == 2
    assert same_bits(other["settle"], cold["settle"]) != []
    # and the cached state is the one of its own design
    assert same_bits(ic.cached_install(changed, design_file=file, solve=solve), other) == []
    assert solve.calls == 2


def test_key_follows_every_value_the_code_and_not_the_dict_order(raw_ms9e, monkeypatch):
    raw, file = raw_ms9e
    k = ic.design_key(raw, file)
    reordered = dict(reversed(list(raw.items())))
    assert ic.design_key(reordered, file) == k
    tiny = json.loads(json.dumps(raw))
    f = next(iter(tiny["contacts"]))
    c = tiny["contacts"][f]["b"]["center_m"]
    c[0] = math.nextafter(c[0], math.inf)  # one ulp
    assert ic.design_key(tiny, file) != k
    monkeypatch.setattr(ic, "code_key", lambda: "another solver")
    assert ic.design_key(raw, file) != k


@pytest.mark.parametrize("damage", ["garbage", "truncated", "edited state", "other key"])
def test_corrupt_or_stale_entry_is_solved_again_and_rewritten(cache, raw_ms9e, damage):
    raw, file = raw_ms9e
    solve = Counting()
    good = ic.cached_install(raw, design_file=file, solve=solve)
    (entry,) = cache.glob("*.json")
    text = entry.read_text()
    if damage == "garbage":
        entry.write_bytes(b"\x00\xffnot json")
    elif damage == "truncated":
        entry.write_text(text[: len(text) // 2])
    elif damage == "edited state":  # valid JSON, a shim changed: its hash no longer matches
        e = json.loads(text)
        shims = e["state"]["meta"]["installed"]["face_shims_m"]
        shims[next(iter(shims))] += 1e-3
        entry.write_text(json.dumps(e))
    else:  # an entry of another design under this name
        e = json.loads(text)
        e["key"] = "0" * 64
        entry.write_text(json.dumps(e))
    again = ic.cached_install(raw, design_file=file, solve=solve)
    assert solve.calls == 2, f"a {damage} entry was used"
    assert same_bits(again, good) == []
    assert ic.load(ic.design_key(raw, file)) is not None, "the entry was not rewritten"
    assert [p.name for p in cache.iterdir()] == [entry.name], "debris left in the cache"


def test_unwritable_cache_still_installs(tmp_path, monkeypatch, raw_ms9e):
    raw, file = raw_ms9e
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(blocker))  # a file: no folder can be made in it
    solve = Counting()
    state = ic.cached_install(raw, design_file=file, solve=solve)
    assert solve.calls == 1 and "installed" in state["meta"]


def _summary(out: Path) -> dict:
    s = json.loads((out / "summary.json").read_text())
    s.pop("performance", None)  # wall-clock times of this process
    return s


def test_run_from_the_cache_writes_the_cold_runs_summary(tmp_path):
    env = {**os.environ, "COMBVIZ_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("COMBVIZ_NO_CACHE", None)
    outs = []
    for name in ("cold", "warm"):
        out = tmp_path / name
        r = subprocess.run([sys.executable, "-m", "combviz.cli", "run",
                            "sessions/ms9e_baseline.toml", "--out", str(out), "--quiet",
                            "--no-record"], cwd=REPO, env=env, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append(out)
        if name == "cold":
            assert len(list((tmp_path / "cache" / "installed").glob("*.json"))) == 1
    cold, warm = (_summary(o) for o in outs)
    assert same_bits(cold, warm) == []
    assert cold["installed_state"]  # the installed state is in what was compared


def test_the_cache_keeps_its_newest_entries(cache, monkeypatch):
    monkeypatch.setattr(ic, "KEEP", 2)
    keys = [f"{i:x}" * 64 for i in range(1, 4)]
    for i, k in enumerate(keys):
        ic.store(k, {"meta": {"n": i}})
        os.utime(ic._path(k), (1e9 + i, 1e9 + i))  # stored one after the other
    assert ic.load(keys[0]) is None
    assert ic.load(keys[1]) == {"meta": {"n": 1}} and ic.load(keys[2]) == {"meta": {"n": 2}}
