"""The warm `combviz run` path (issue 22 item 5a): what a warm run no longer imports or
computes again, and that it writes what the slow path writes.

* a warm run of the MS9E (every cache filled) imports neither matplotlib, pint nor trimesh,
  and its summary.json (timing fields apart), report.md, contacts.csv and timeseries.npz
  equal those of a run with every cache off (the figures drawn, the installed state solved,
  every quantity read by pint, every mesh built);
* the conversions kept on disk (combviz.units) are pint's floats, keyed by the string and
  the unit; a damaged file is ignored and rewritten; a string pint refuses still raises;
* the mesh cache (combviz.record.meshes) returns the built meshes bit for bit, follows the
  inputs and rebuilds a damaged entry;
* the fretting figures computed once per Results (remembered on it:
  combviz.wear.fretting.contact_fretting) are the figures computed each time, per Results;
* timeseries.npz at zlib level 1 holds the arrays savez_compressed wrote.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
HEAVY = ("matplotlib", "pint", "trimesh")
# timing fields: measured, not computed (they differ between any two runs)
TIMING = {"performance", "record_s", "close_s", "init_s", "size_mb"}

RUN = """
import json, sys
sys.argv = ["combviz", "run", "sessions/ms9e_baseline.toml", "--out", sys.argv[1], "--quiet"]
from combviz.cli import main
rc = main()
mods = sorted({m.split(".")[0] for m in sys.modules})
print(json.dumps({"rc": rc, "modules": mods}))
"""


def _run(out: Path, env: dict) -> dict:
    r = subprocess.run([sys.executable, "-c", RUN, str(out)], cwd=REPO, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def _untimed(x):
    if isinstance(x, dict):
        return {k: _untimed(v) for k, v in x.items() if k not in TIMING}
    if isinstance(x, list):
        return [_untimed(v) for v in x]
    return x


def test_a_warm_run_imports_no_matplotlib_pint_or_trimesh_and_writes_the_slow_paths_files(
        tmp_path):
    env = {**os.environ, "COMBVIZ_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("COMBVIZ_NO_CACHE", None)
    slow = _run(tmp_path / "slow", {**env, "COMBVIZ_NO_CACHE": "1"})
    assert slow["rc"] == 0
    assert set(HEAVY) <= set(slow["modules"])  # the slow path does use them
    # fills the caches; twice: the ring and part maps' jobs differ (not their pictures) between
    # a run that solved the installed state and one that read it from the cache
    for fill in ("fill1", "fill2"):
        _run(tmp_path / fill, env)
    warm = _run(tmp_path / "warm", env)
    assert warm["rc"] == 0
    assert [m for m in HEAVY if m in warm["modules"]] == []
    a, b = tmp_path / "slow", tmp_path / "warm"
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    assert sa["groups"] and sa["inspection_interval_h"]  # real figures were compared
    assert _untimed(sa) == _untimed(sb)
    for name in ("report.md", "contacts.csv"):
        assert (a / name).read_text() == (b / name).read_text(), name
    assert (b / "recording.rrd").stat().st_size > 0
    with np.load(a / "timeseries.npz") as za, np.load(b / "timeseries.npz") as zb:
        assert sorted(za.files) == sorted(zb.files)
        for k in za.files:
            assert za[k].dtype == zb[k].dtype and np.array_equal(za[k], zb[k]), k
    figs = sorted(p.name for p in a.glob("*.png"))
    assert figs and figs == sorted(p.name for p in b.glob("*.png"))
    for f in figs:  # the cached figures are the drawn ones
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


# ------------------------------------------------------------------ combviz.units on disk
@pytest.fixture
def units_memo(tmp_path, monkeypatch):
    from combviz import units

    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("COMBVIZ_NO_CACHE", raising=False)
    monkeypatch.setattr(units, "_MEMO", None)
    monkeypatch.setattr(units, "_MEMO_DIRTY", False)
    return units


QUANTITIES = [("1 in", "m"), ("1 in", "mm"), ("65700 lbf/in", "N/m"), ("13 deg", "rad"),
              ("2.5 mil", "m"), ("1980 lb*in**2", "kg*m**2")]


def test_kept_conversions_are_pints_floats_keyed_by_string_and_unit(units_memo):
    u = units_memo
    truth = [u._pint_str_to_si(v, t) for v, t in QUANTITIES]
    assert truth[0] * 1e3 == pytest.approx(truth[1])  # the unit is in the key: 1 in = 25.4 mm
    first = [u.to_si(v, t) for v, t in QUANTITIES]
    u._save_memo()
    path = u._memo_path()
    assert path.is_file()
    u._MEMO = None  # a new process: read back from the file
    assert [u.to_si(v, t) for v, t in QUANTITIES] == first == truth
    assert len(json.loads(path.read_text())["values"]) == len(QUANTITIES)
    t = u.convert(800.0, "degC", "K")
    assert t == u.convert(800.0, "degC", "K") == pytest.approx(1073.15)
    assert u.convert(800.0, "degF", "K") != t  # the unit is in the key


def test_a_damaged_or_foreign_units_file_is_ignored_and_rewritten(units_memo):
    u = units_memo
    path = u._memo_path()
    path.parent.mkdir(parents=True)
    for damage in ("{torn", json.dumps({"key": "another", "values": {"m\0" + "1 in": 99.0}}),
                   json.dumps({"key": u._memo_key(), "values": {"m\0" + "1 in": "x"}})):
        path.write_text(damage)
        u._MEMO = None
        assert u.to_si("1 in", "m") == pytest.approx(0.0254)
        u._save_memo()
        d = json.loads(path.read_text())
        assert d["key"] == u._memo_key() and d["values"]["m\0" + "1 in"] == u.to_si("1 in", "m")


def test_a_string_pint_refuses_raises_with_the_memo_and_is_not_kept(units_memo):
    u = units_memo
    u.to_si("1 in", "m")
    for bad, unit in (("12 parsecs per fortnight", "m"), ("3 kg", "m"), ("1 furlongs", "Pa")):
        with pytest.raises(ValueError):
            u.to_si(bad, unit)
    assert list(u._memo()["values"]) == ["m\0" + "1 in"]


def test_a_process_with_every_string_kept_imports_no_pint(tmp_path):
    env = {**os.environ, "COMBVIZ_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("COMBVIZ_NO_CACHE", None)
    code = ("import sys, json; from combviz.units import to_si; "
            "print(json.dumps([to_si('65700 lbf/in', 'N/m'), 'pint' in sys.modules]))")
    outs = [json.loads(subprocess.run([sys.executable, "-c", code], cwd=REPO, env=env,
                                      capture_output=True, text=True, check=True).stdout)
            for _ in range(2)]
    assert outs[0] == [outs[1][0], True]
    assert outs[1][1] is False


# ------------------------------------------------------------------ the mesh cache
@pytest.fixture
def mesh_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.delenv("COMBVIZ_NO_CACHE", raising=False)
    return tmp_path / "cache" / "meshes"


@pytest.fixture(scope="module")
def ms9e():
    from combviz.design.load import load_session

    return load_session(REPO / "sessions" / "ms9e_baseline.toml")


def _same_meshes(a, b) -> bool:
    return len(a) == len(b) and all(
        x.name == y.name and x.body == y.body and x.color == y.color
        and all(np.array_equal(getattr(x, k), getattr(y, k))
                and getattr(x, k).dtype == getattr(y, k).dtype
                for k in ("vertices", "faces", "normals")) for x, y in zip(a, b, strict=True))


def test_cached_meshes_are_the_built_ones_and_follow_the_design(mesh_cache, ms9e):
    from combviz.record import meshes as mh

    built = mh._body_meshes(ms9e.design, None)
    assert _same_meshes(mh.body_meshes(ms9e.design, None), built)  # built and stored
    assert len(list(mesh_cache.glob("*.pkl"))) == 1
    assert _same_meshes(mh.body_meshes(ms9e.design, None), built)  # read back
    moved = copy.deepcopy(ms9e.design)
    name = next(n for n, c in moved.contacts.items() if c.type == "sphere_plane")
    ct = moved.contacts[name]  # a stop's sphere twice as large
    moved.contacts[name] = ct.model_copy(
        update={"a": ct.a.model_copy(update={"radius_m": 2.0 * ct.a.radius_m})})
    other = mh.body_meshes(moved, None)
    assert len(list(mesh_cache.glob("*.pkl"))) == 2  # another key
    assert _same_meshes(other, mh._body_meshes(moved, None))
    assert not _same_meshes(other, built)


def test_cached_wear_surface_mesh_and_a_damaged_entry(mesh_cache, ms9e):
    from combviz.record import meshes as mh
    from combviz.wear.geometry import Surface

    maps = [c.wear.map for c in ms9e.design.contacts.values()
            if c.wear is not None and c.wear.map is not None]
    surfs = [Surface(maps[0]), Surface(maps[-1])]
    for s in surfs:
        d0, iu0, iv0 = mh._wear_surface_mesh(s, stride=3)
        for _ in range(2):
            d, iu, iv = mh.wear_surface_mesh(s, stride=3)
            assert _same_meshes([d], [d0]) and np.array_equal(iu, iu0) and np.array_equal(iv, iv0)
        assert not _same_meshes([mh.wear_surface_mesh(s, stride=1)[0]], [d0])
    assert not _same_meshes([mh.wear_surface_mesh(surfs[0], stride=3)[0]],
                            [mh.wear_surface_mesh(surfs[1], stride=3)[0]])
    for entry in mesh_cache.glob("*.pkl"):  # damaged: rebuilt and rewritten
        data = entry.read_bytes()
        entry.write_bytes(data[:32] + b"\0" + data[33:])
    d, _, _ = mh.wear_surface_mesh(surfs[0], stride=3)
    assert _same_meshes([d], [mh._wear_surface_mesh(surfs[0], stride=3)[0]])
    assert mh.wear_surface_mesh(surfs[0], stride=3)[0].vertices.size


def test_mesh_key_is_the_same_in_another_process(ms9e):
    from combviz.record import meshes as mh

    code = ("import hashlib; from combviz.design.load import load_session; "
            "from combviz.record import meshes as mh; "
            "d = load_session('sessions/ms9e_baseline.toml').design; "
            "print(hashlib.sha256(repr(mh._canon(d)).encode()).hexdigest())")
    keys = {subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                           text=True, check=True).stdout.strip() for _ in range(2)}
    assert len(keys) == 1  # a pickle of the design differs between processes (set order)


# ------------------------------------------------------------------ fretting once per write
@pytest.fixture(scope="module")
def short_ms9e_results(ms9e):
    from combviz.engine.sim import Simulation

    run = ms9e.run.model_copy(update={"duration_s": 0.08, "stop_when_steady": False})
    sim = Simulation(ms9e.design, dt_s=run.dt_s)
    try:
        return sim.run(run)
    finally:
        sim.close()


def test_fretting_reused_within_a_write_is_the_computed_figures_per_results(short_ms9e_results):
    from combviz.wear import fretting as fr

    res = short_ms9e_results
    truth = fr._contact_fretting(res)
    assert any(r["fretting_energy_per_cycle_j"] for r in truth)  # real figures compared
    other = copy.copy(res)  # another Results: half the friction force, other figures
    other.contacts = res.contacts.copy()
    other.contacts[:, :, fr.K.CO_FT:fr.K.CO_FT + 3] *= 0.5
    other_truth = fr._contact_fretting(other)
    assert other_truth != truth
    first = fr.contact_fretting(res)
    first[0]["slip_share"] = -1.0  # a caller changing its copy changes nothing kept
    assert fr.contact_fretting(res) == truth
    assert fr.contact_fretting(other) == other_truth  # another Results: its own figures
    assert fr.contact_fretting(res) == truth
    assert fr.group_fretting(res) == fr.group_fretting(res, truth)
    assert fr.contact_fretting(res) == truth


def test_timeseries_npz_at_level_1_holds_savez_compressed_arrays(tmp_path, short_ms9e_results):
    from combviz import outputs

    fast = tmp_path / "fast.npz"
    outputs.save_timeseries(short_ms9e_results, fast)
    arrays = dict(np.load(fast))
    ref = tmp_path / "ref.npz"
    np.savez_compressed(ref, **arrays)
    with np.load(ref) as zr, np.load(fast) as zf:
        assert sorted(zr.files) == sorted(zf.files)
        assert all(zr[k].dtype == zf[k].dtype and np.array_equal(zr[k], zf[k]) for k in zr.files)
    assert np.array_equal(arrays["load_n"], short_ms9e_results.load_n)
    assert np.array_equal(arrays["t_s"], short_ms9e_results.t_s)
