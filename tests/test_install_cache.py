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


SETTLE_REF = REPO / "tests" / "data" / "settle_ref_ms9e.json"


def close_state(a, b, where="", scale=0.0, rel=1e-9) -> list[str]:
    """Where two nested states differ: numbers to ``rel`` of the largest magnitude among their
    siblings (a position's coordinates, a group's loads: a lateral coordinate that is zero by
    symmetry, 1e-16 m of round-off, is not held to its own digits), everything else exactly."""
    if isinstance(a, dict) and isinstance(b, dict):
        if list(a) != list(b):
            return [f"{where}: keys {sorted(set(a) ^ set(b))}"]
        s = max([abs(v) for v in (*a.values(), *b.values()) if isinstance(v, float)], default=0.0)
        return [d for k in a for d in close_state(a[k], b[k], f"{where}.{k}", s, rel)]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: length {len(a)} != {len(b)}"]
        s = max([abs(v) for v in (*a, *b) if isinstance(v, float)], default=0.0)
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in close_state(x, y, f"{where}[{i}]", s, rel)]
    if isinstance(a, float) and isinstance(b, float):
        ok = a == b or abs(a - b) <= rel * max(scale, abs(a), abs(b))
        return [] if ok else [f"{where}: {a!r} != {b!r}"]
    return [] if (type(a) is type(b) and a == b) else [f"{where}: {a!r} != {b!r}"]


def test_compiled_settle_equals_the_python_settle_recorded_from_main(monkeypatch):
    """``Simulation.settle`` steps in the compiled loop (``capi.settle_steps``): the installed
    state of three MS9E designs (stop clearance and location at the sweep's corners and
    middle) equals, bit for bit, what the Python settle loop solved before the compiled one
    existed (``tests/data/settle_ref_ms9e.json``, recorded from main by
    ``tests/data/record_settle_ref.py`` in the test venv, the commit in the file): the settled
    poses, the joint positions, the shims, the residual, each group's installed load to 1e-9
    of their largest sibling (measured: bit for bit in the venv; a Python 3.11 with other numpy
    builds moves coordinates that are zero by symmetry by 1e-16 m, on either loop), the
    settle's steps and the shim iterations exactly."""
    import importlib.util

    from combviz.engine import capi

    if capi.pose_functions() is None:
        pytest.fail(f"the compiled settle is unavailable: {capi.unavailable_reason()}")
    spec = importlib.util.spec_from_file_location("record_settle_ref",
                                                  REPO / "tests" / "data" / "record_settle_ref.py")
    rec = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rec)
    ref = json.loads(SETTLE_REF.read_text())
    assert set(ref["designs"]) == set(rec.DESIGNS)
    calls = []
    real = capi.settle_steps

    def counted(*args):
        calls.append(args[-1])
        return real(*args)

    monkeypatch.setattr(capi, "settle_steps", counted)
    steps = set()
    for name, want in ref["designs"].items():
        calls.clear()
        got = rec.installed(want["clearance_m"], want["x_m"])
        assert sum(calls) >= got["installed"]["settle_steps"] > 0, "the Python loop settled"
        diffs = close_state(got, {k: want[k] for k in ("initial", "initial_joints",
                                                       "installed")}, name)
        assert diffs == [], diffs[:5]
        steps.add(got["installed"]["settle_steps"])
    assert len(steps) > 1  # three designs that settle differently


def test_a_study_worker_finds_a_design_by_its_template_without_building_it(tmp_path,
                                                                           monkeypatch):
    """Inside ``in_memory()`` a design loaded before is found by the hash of its template dict
    (``install_cache.template_key``): the second load of the same session neither builds nor
    hashes the built design and gives the same Design; a session whose override changes one
    value of the template is built and installed afresh (its own state, not the first's);
    outside the block nothing is remembered by template."""
    from combviz.combustor import build
    from combviz.design.load import load_session

    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("COMBVIZ_NO_CACHE", raising=False)
    builds = []
    real = build.build_design

    def counted(spec):
        builds.append(1)
        return real(spec)

    monkeypatch.setattr(build, "build_design", counted)

    def session(clearance: str) -> Path:
        p = tmp_path / f"s_{clearance.replace(' ', '')}.toml"
        p.write_text(f'design = "ms9e"\n[overrides]\n'
                     f'"stops.fore_aft_clearance_m" = "{clearance}"\n')
        return p

    a, b = session("0.1 mm"), session("0.05 mm")
    ic._MEMORY.clear()
    ic._TEMPLATES.clear()
    cold = load_session(a).design  # outside in_memory(): disk cache only
    assert len(builds) == 1 and not ic._TEMPLATES
    with ic.in_memory():
        first = load_session(a).design
        assert len(builds) == 2 and len(ic._TEMPLATES) == 1
        with monkeypatch.context() as m:
            m.setattr(ic, "design_key", lambda *a: pytest.fail("hashed the built design"))
            again = load_session(a).design
        assert len(builds) == 2, "the design was built again"
        other = load_session(b).design
        assert len(builds) == 3, "another clearance was taken from memory"
    assert first == cold and again == cold
    assert other != cold
    assert (other.meta["installed"]["face_shims_m"] != cold.meta["installed"]["face_shims_m"])
