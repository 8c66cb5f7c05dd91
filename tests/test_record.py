"""Recording runs to .rrd (combviz.record): conversions without rerun, then recordings read
back with rerun.chunk.RrdReader."""

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import urllib.request
import uuid
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from combviz.cli import main
from combviz.record import convert as cv
from combviz.record import meshes as mh
from combviz.design.load import load_design
from combviz.wear.geometry import Surface

REPO = Path(__file__).resolve().parents[1]
# recordings of a run of the length asked for (the MS9E design stops when steady)
SHORT_RUN = {"duration_s": 0.2, "ramp_s": 0.06, "steady_window_s": 0.06, "stop_when_steady": False}


# --------------------------------------------------------------------------- pure conversions


def test_physics_core_and_conversions_never_import_rerun():
    pat = re.compile(r"^\s*(import rerun|from rerun)", re.M)
    for sub in ("spec", "laws", "engine", "wear", "combustor"):
        for f in (REPO / "combviz" / sub).rglob("*.py"):
            assert not pat.search(f.read_text()), f
    for name in ("convert.py", "meshes.py", "wear_track.py", "bench.py", "replay.py"):
        assert not pat.search((REPO / "combviz" / "record" / name).read_text()), name


def test_families_and_paths():
    groups = ["liner_stops", "nozzle_liner", "hula_top", "hula_side", "floating_seal", "", "pad_a"]
    fam = [cv.family(g, groups=groups, name="c") for g in groups]
    assert fam == ["stops", "nozzle", "hula", "hula", "floating_seal", "c", "pad_a"]
    assert cv.path_part("a b/c") == "a_b_c"


def test_stride_samples_at_least_the_rate():
    for rate, dt in ((1750.0, 5e-5), (1000.0, 1e-4), (3500.0, 5e-5), (1e6, 5e-5)):
        k = cv.stride_steps(rate, dt)
        assert k >= 1 and (k == 1 or 1.0 / (k * dt) >= rate)
        assert 1.0 / ((k + 1) * dt) < rate or k == 1
    assert cv.stride_steps(1750.0, 5e-5) == 11  # 10.4 samples per 175 Hz cycle


def _random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_quaternions_and_rotation_scaling():
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = _random_quat(rng)
        r = cv.quat_to_matrix(q)
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(r), 1.0)
        q2 = cv.matrix_to_quat(r)
        assert np.allclose(cv.quat_to_matrix(q2), r, atol=1e-12)
    axis = np.array([0.0, 0.6, 0.8])
    small = np.concatenate([axis * math.sin(0.5e-5), [math.cos(0.5e-5)]])  # 1e-5 rad
    big = cv.scale_rotation(small, 1000.0)
    angle = 2 * math.atan2(np.linalg.norm(big[:3]), big[3])
    assert angle == pytest.approx(1e-2, rel=1e-9)
    assert np.allclose(big[:3] / np.linalg.norm(big[:3]), axis)


def _layout(rng, nb=3):
    rot0 = np.stack([np.eye(3)] + [cv.quat_to_matrix(_random_quat(rng)) for _ in range(nb)])
    com0 = np.vstack([np.zeros(3), rng.normal(size=(nb, 3))])
    return cv.Layout(body_names=tuple(f"b{i}" for i in range(1, nb + 1)), com0_m=com0, rot0=rot0,
                     contact_names=(), contact_groups=(), contact_body_a=np.zeros(0, int),
                     contact_body_b=np.zeros(0, int), accel_names=(), accel_bodies=())


def _state(rng, lay, moved=True):
    """Body states (nb, 13) of a small rigid motion from the t = 0 pose."""
    st = np.zeros((lay.nb, 13))
    st[0, 6] = 1.0
    q0 = cv.matrix_to_quat(lay.rot0)
    for s in range(1, lay.nb):
        dq = cv.scale_rotation(_random_quat(rng), 1e-5 if moved else 0.0)
        st[s, 3:7] = cv.quat_mul(dq, q0[s])
        st[s, 0:3] = lay.com0_m[s] + (rng.normal(size=3) * 1e-6 if moved else 0.0)
    return st


def test_poses_map_assembly_points_to_world_and_magnify():
    rng = np.random.default_rng(2)
    lay = _layout(rng)
    st = _state(rng, lay)
    pts = rng.normal(size=(lay.nb, 3))  # one assembly-frame point per body
    slots = np.arange(lay.nb)
    r, t = cv.body_poses(st, lay)
    world = np.einsum("nij,nj->ni", r, pts) + t
    assert np.allclose(cv.to_body_points(world, slots, st, lay), pts, atol=1e-12)
    # magnification 1: the true pose; m: displacements of every point m times the true ones
    q1, t1 = cv.magnified_poses(st, lay, 1.0)
    assert np.allclose(np.einsum("nij,nj->ni", cv.quat_to_matrix(q1), pts) + t1, world, atol=1e-12)
    m = 1000.0
    qm, tm = cv.magnified_poses(st, lay, m)
    shown = np.einsum("nij,nj->ni", cv.quat_to_matrix(qm), pts) + tm
    want = m * (world - pts)  # to first order: the rotation's second-order term is (m theta)^2 / 2
    assert np.abs(shown - pts - want).max() < 0.02 * np.abs(want).max()
    q0, t0 = cv.magnified_poses(_state(rng, lay, moved=False), lay, m)
    assert np.allclose(t0, 0.0, atol=1e-12) and np.allclose(np.abs(q0[:, 3]), 1.0)


def test_contact_scalars_and_force():
    from combviz.engine import kernel as K

    co = np.zeros((2, K.NCO))
    co[:, K.CO_FN] = [100.0, 0.0]
    co[1, K.CO_V:K.CO_V + 3] = [1e-3, 2e-3, 0.0]  # apart: the points move, nothing rubs
    co[1, K.CO_S:K.CO_S + 3] = [1e-3, 0.0, 0.0]
    co[0, K.CO_V:K.CO_V + 3] = [3e-3, 4e-3, 0.0]
    co[0, K.CO_S:K.CO_S + 3] = [0.0, 1e-3, 0.0]
    co[0, K.CO_N:K.CO_N + 3] = [0.0, 0.0, 1.0]
    co[0, K.CO_FT:K.CO_FT + 3] = [-2.0, 0.0, 0.0]
    s = cv.contact_scalars(co)
    assert np.allclose(s[0], [100.0, 5.0, 1.0, 0.5]) and np.allclose(s[1], 0.0)
    assert np.allclose(cv.contact_force_on_a(co)[0], [-2.0, 0.0, 100.0])


def test_wear_colours():
    c = cv.unpack_rgba(cv.wear_colors(np.array([0.0, 0.1, 0.5, 1.0, 1.5]), 1.0))
    assert tuple(c[0]) == cv.UNWORN_RGBA and tuple(c[-1]) == cv.OVER_LIMIT_RGBA
    assert len({tuple(x) for x in c[1:4]}) == 3 and np.all(c[:, 3] == 255)


def test_wear_surface_mesh_lies_on_its_map(design_raw):
    from combviz.design.model import WearMap

    plane = WearMap(origin_m=(0.1, 0.2, 0.3), u_axis=(0, 1, 0), v_axis=(0, 0, 1),
                    size_m=(0.04, 0.02), cells=(41, 21))
    cyl = WearMap(origin_m=(0.5, 0.0, 0.2), u_axis=(0, -1, 0), v_axis=(1, 0, 0),
                  size_m=(2 * math.pi * 0.2, 0.05), cells=(64, 9), projection="cylinder",
                  axis_point_m=(0, 0, 0))
    for m in (plane, cyl):
        s = Surface(m)
        data, iu, iv = mh.wear_surface_mesh(s, stride=3)
        u, v = s.cell_centres()
        uv = s.uv(data.vertices.astype(float))
        want = np.stack(np.meshgrid(u[iu], v[iv], indexing="ij"), -1).reshape(-1, 2)
        d = uv - want
        if s.period_u:
            d[:, 0] = (d[:, 0] + 0.5 * s.period_u) % s.period_u - 0.5 * s.period_u
        assert np.abs(d).max() < 1e-6
        assert iu[-1] == m.cells[0] - 1 and iv[-1] == m.cells[1] - 1
        assert data.faces.max() < len(data.vertices)


def test_combustor_meshes():
    from combviz.design.load import load_session

    sess = load_session(REPO / "sessions" / "ms9e_baseline.toml")
    ms = mh.body_meshes(sess.design, sess.raw_design)
    names = {(m.body, m.name) for m in ms}
    assert {("liner", "shell"), ("tp", "shell"), ("liner", "features"),
            ("ground", "features")} <= names
    liner = next(m for m in ms if (m.body, m.name) == ("liner", "shell"))
    r = np.hypot(liner.vertices[:, 1], liner.vertices[:, 2])
    assert np.allclose(r, 0.1778, atol=1e-4)  # 14 in diameter
    d, _, _ = load_design("liner_tp_demo")
    assert mh.body_meshes(d)  # a generic design: features only


# --------------------------------------------------------------------------- recordings


def _baseline_session(tmp_path, name="rec", **run):
    """The calibrated MS9E baseline, shortened."""
    base = (REPO / "sessions" / "ms9e_baseline.toml").read_text()
    import tomllib

    raw = tomllib.loads(base)
    raw.pop("calibration", None)
    raw["name"] = name
    raw["run"] = {**SHORT_RUN, "outputs": ["summary", "contacts"], **run}  # no plots: quicker
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(raw))
    return p


def read_rrd(path) -> dict:
    """{entity: {"static": {component: value}, "t": times (s), component: [rows]}}."""
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for ch in RrdReader(path).stream():
        e = out.setdefault(ch.entity_path, {"static": {}, "t": [], "rows": {}})
        rb = ch.to_record_batch()
        cols = [n for n in rb.schema.names if n not in ("rerun.controls.RowId", "sim_time")]
        if ch.is_static:
            for c in cols:
                e["static"][c] = rb.column(c).to_pylist()[-1]
            continue
        t = rb.column("sim_time").cast("int64").to_numpy() * 1e-9
        e["t"].append(t)
        for c in cols:
            e["rows"].setdefault(c, []).extend(rb.column(c).to_pylist())
    for e in out.values():
        t = np.concatenate(e["t"]) if e["t"] else np.zeros(0)
        order = np.argsort(t, kind="stable")
        e["t"] = t[order]
        e["rows"] = {c: [v[i] for i in order] for c, v in e["rows"].items()}
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rec")
    s = _baseline_session(tmp, outputs=["summary", "contacts", "timeseries"])
    out = tmp / "out"
    # a shortened MS9E need not be steady (exit 4 without --allow-invalid): the recording is
    # the point here
    assert main(["run", str(s), "--out", str(out), "--quiet", "--allow-invalid"]) == 0
    summ = json.loads((out / "summary.json").read_text())
    return out, summ, read_rrd(out / "recording.rrd")


def test_run_writes_a_recording_with_every_contact(recorded):
    out, summ, rrd = recorded
    assert (out / "recording.rrd").is_file() and summ["recording"]["file"] == "recording.rrd"
    assert not list(out.parent.glob(".out.recording-*"))  # the stream file was moved in
    assert not list(out.glob(".combviz-partial-*"))  # (streamed inside the folder: issue 25)
    fingers = [f"/contacts/hula/finger_{k:02d}" for k in range(1, 45)]
    want = fingers + ["/contacts/nozzle/collar_fwd", "/contacts/nozzle/collar_aft",
                      "/contacts/stops/stop_1_aft_face", "/contacts/floating_seal/outer_seal_tp_1",
                      "/world/liner", "/world/tp", "/world/liner/geometry/shell",
                      "/world/tp/geometry/shell", "/world/liner/forces/hula",
                      "/world/liner/wear/finger_01", "/world/ground/wear/nozzle_tip",
                      "/world/outer_seal/wear/outer_seal_tp_face", "/wear/hula", "/accelerometers",
                      "/__properties/combviz", "/__properties/settings", "/__properties/summary"]
    missing = [p for p in want if p not in rrd]
    assert not missing, missing
    assert len([p for p in rrd if p.startswith("/contacts/")]) == 70
    names = rrd["/contacts/hula/finger_07"]["static"]["SeriesLines:names"]
    assert names[0] == "finger_07 load N" and len(names) == 4
    props = rrd["/__properties/summary"]["static"]
    assert props["interrupted"] == [False]
    assert json.loads(props["summary_json"][0])["settings"] == summ["settings"]
    assert rrd["/__properties/combviz"]["static"]["magnification"] == [1000.0]


def _cycles_of(t, summ):
    """The cycle of each time on the run's grid: cycles of settings.cycle_s, one starting at
    the window's start (a run that does not stop when steady counts them from there)."""
    st = summ["settings"]
    return np.floor((np.asarray(t) - st["window_start_s"]) / st["cycle_s"] + 1e-9).astype(int)


def test_rows_are_one_per_cycle_accelerometers_every_sample(recorded):
    out, summ, rrd = recorded
    rec, st = summ["recording"], summ["settings"]
    ts = np.load(out / "timeseries.npz")["t_s"]
    n = rec["samples"]
    assert rec["mode"] == "per_cycle" and n == len(ts)  # the run's own samples, tapped
    assert n == math.ceil(st["steps"] / rec["stride_steps"])
    cycles = np.unique(_cycles_of(ts, summ))
    assert rec["rows"] == len(cycles) < n / 10
    for path in ("/contacts/hula/finger_01", "/contacts/hula/finger_44", "/world/liner",
                 "/world/liner/forces/hula", "/bodies/displacement_um"):
        e = rrd[path]
        assert len(e["t"]) == len(cycles), path
        # a row at each cycle's middle (the last one, cut short, at its last sample)
        assert np.array_equal(np.unique(_cycles_of(e["t"], summ)), cycles), path
        mid = st["window_start_s"] + (cycles[:-1] + 0.5) * st["cycle_s"]
        assert np.allclose(e["t"][:-1], mid, atol=1e-9), path
    acc = rrd["/accelerometers"]
    assert len(acc["t"]) == n and np.allclose(acc["t"], ts, atol=1e-9)
    assert all(len(v) == 4 for v in rrd["/contacts/hula/finger_01"]["rows"]["Scalars:scalars"])
    assert all(len(v) == 44 for v in rrd["/world/liner/forces/hula"]["rows"]["Arrows3D:vectors"])
    props = rrd["/__properties/combviz"]["static"]
    assert props["record_mode"] == ["per_cycle"]


def test_cycle_means_are_those_of_the_runs_samples(recorded):
    """Each contact's logged row is the mean over its cycle of the run's own samples
    (timeseries.npz): load, rubbing and slip speed (zero where the contact is open), L·V."""
    out, summ, rrd = recorded
    z = np.load(out / "timeseries.npz")
    t, names = z["t_s"], list(z["contact_names"])
    load = z["load_n"]
    closed = load > 0
    rub = np.where(closed, np.linalg.norm(z["rubbing_velocity_m_s"], axis=2), 0.0)
    slip = np.where(closed, np.linalg.norm(z["slip_velocity_m_s"], axis=2), 0.0)
    per_sample = np.stack([load, 1e3 * rub, 1e3 * slip, load * rub], axis=-1)
    cyc = _cycles_of(t, summ)
    ks = np.unique(cyc)
    want = np.stack([per_sample[cyc == k].mean(axis=0) for k in ks])  # (cycles, nc, 4)
    checked = 0
    for path, e in rrd.items():
        if not path.startswith("/contacts/") or not len(e["t"]):
            continue
        j = names.index(path.rsplit("/", 1)[1])
        got = np.array(e["rows"]["Scalars:scalars"])
        assert np.allclose(got, want[:, j], rtol=1e-9, atol=1e-9), path
        checked += 1
    assert checked == 70
    # the means move from cycle to cycle (so the check above tells a cycle from its neighbour)
    f1 = want[:, names.index("finger_01"), 0]
    assert np.ptp(f1) > 1e-3 * abs(f1).max()


def test_logged_finger_loads_average_to_the_summary(recorded):
    """The recording samples every 11th step (1818 Hz, 10.4 per 175 Hz cycle); the summary's
    means are over every step of the window.  Over the short window (0.06 s, 10 cycles) they
    agree within 1 % of the load (measured: 0.1 % typical)."""
    _, summ, rrd = recorded
    t0 = summ["settings"]["window_start_s"]
    worst = 0.0
    for k in range(1, 45):
        name = f"finger_{k:02d}"
        e = rrd[f"/contacts/hula/{name}"]
        vals = np.array(e["rows"]["Scalars:scalars"])
        m = e["t"] >= t0 - 1e-12
        mean = vals[m, 0].mean()
        want = summ["contacts"][name]["mean_load_n"]
        worst = max(worst, abs(mean - want) / want)
    assert worst < 0.01


def test_wear_colours_change_and_end_at_the_wear_map(recorded):
    out, summ, rrd = recorded
    e = rrd["/world/liner/wear/finger_01"]
    cols = e["rows"]["Mesh3D:vertex_colors"]
    assert len(cols) >= 3 and e["t"][0] == 0.0
    early, late = np.array(cols[0]), np.array(cols[-1])
    assert np.all(early == cv.wear_colors(np.zeros(1), 1.0)[0])  # unworn grey
    assert (late != early).mean() > 0.05
    assert len({tuple(c) for c in cols}) == len(cols)  # changes frame by frame
    assert e["t"][1] >= summ["settings"]["window_start_s"]  # wear counts in the steady window
    # the last frame is the run's wear map (sampled at the mesh's vertices)
    from combviz.wear import read_maps

    maps = read_maps(out / "wear_maps.npz")
    d = maps["finger_01"]["depth_m"]
    data, iu, iv = mh.wear_surface_mesh(Surface(_wear_map("finger_01", out)), stride=3)
    limit_m = summ["components"]["hula_finger"]["limit_mm"] * 1e-3
    want = cv.wear_colors(mh.sample_grid(d, iu, iv), limit_m)
    assert (late == want).mean() > 0.8
    # numeric depth alongside: the per-contact series ends at the summary's depth
    w = rrd["/wear/hula"]
    names = [n.split()[0] for n in w["static"]["SeriesLines:names"]]
    last = np.array(w["rows"]["Scalars:scalars"][-1])
    for name in ("finger_01", "finger_23"):
        want = summ["contacts"][name]["wear_depth_mm"]
        assert last[names.index(name)] == pytest.approx(want, rel=1e-6)
    peak = rrd["/world/liner/wear/finger_01/peak"]["rows"]["Points3D:labels"]
    assert peak[-1][0].startswith("finger_01: ") and "mm" in peak[-1][0]


def _wear_map(contact, out):
    from combviz.design.load import load_session

    sess = load_session(next(out.parent.glob("*.toml")))
    return sess.design.contacts[contact].wear.map


def _rerun_cli():
    try:
        subprocess.run([sys.executable, "-m", "rerun", "--version"], check=True,
                       capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return [sys.executable, "-m", "rerun"]


def _rrd(command: str, path) -> str:
    """`rerun rrd COMMAND PATH`'s stdout (skipped without the rerun CLI; a non-zero exit fails)."""
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("the rerun CLI (shipped with rerun-sdk: python -m rerun) is not available")
    r = subprocess.run([*cli, "rrd", command, str(path)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr[-2000:]
    return r.stdout


def _verify(path):
    _rrd("verify", path)


def test_interrupted_run_leaves_a_valid_recording(tmp_path):
    """Ctrl-C in the loop (simulated: on_sample raises KeyboardInterrupt, which Simulation.run
    catches) leaves a recording up to that point that `rerun rrd verify` accepts."""
    from combviz.engine.sim import Simulation
    from combviz.outputs import write_outputs
    from combviz.record import start_recording
    from combviz.design.load import load_session

    sess = load_session(_baseline_session(tmp_path, "cut", duration_s=0.3, ramp_s=0.05,
                                          steady_window_s=0.2))
    out = tmp_path / "out"
    sim = Simulation(sess.design, dt_s=sess.run.dt_s)
    rec = start_recording(sim, out, sess)

    def stop(sim_, k):
        if k == 800:  # t = 0.24 s, inside the steady window
            raise KeyboardInterrupt

    with rec.attach(sim):
        res = sim.run(sess.run, on_sample=stop)
    sim.close()
    assert res.interrupted
    summ = write_outputs(res, out, session_name=sess.name, add_files=rec.add_files(res))
    assert summ["interrupted"] and summ["recording"]["interrupted"]
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    _verify(out / "recording.rrd")
    rrd = read_rrd(out / "recording.rrd")
    t = rrd["/contacts/hula/finger_01"]["t"]
    assert len(t) == rec.rows and t[-1] <= res.t_end_s and t[-1] < sess.run.duration_s - 0.01
    assert len(rrd["/accelerometers"]["t"]) == rec.samples  # per cycle: every sample went out
    assert rrd["/__properties/summary"]["static"]["interrupted"] == [True]
    # (the nozzle: the MS9E's fingers stay stuck, and only sliding wears)
    assert len(rrd["/world/ground/wear/nozzle_tip"]["rows"]["Mesh3D:vertex_colors"]) >= 2


def test_ctrl_c_on_the_cli_keeps_the_recording(tmp_path):
    # long enough that it cannot finish before the signal even on a slow, loaded machine (a
    # 20 s run once did, in a full suite); samples at 1 kHz keep the preallocated series small
    s = _baseline_session(tmp_path, "sigint", duration_s=100.0, ramp_s=0.05, steady_window_s=99.0,
                          sample_rate_hz=1000.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "run", str(s), "--out", str(out),
                          "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env=env, cwd=tmp_path)
    try:
        # the loop runs once the stream holds a first block of samples (the static meshes
        # are a few hundred kB, a block of 1024 samples of 70 contacts a few MB)
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and p.poll() is None:
            # streamed in the run's assembly folder inside its output folder (issue 25)
            files = list(out.glob(".combviz-partial-*/recording.rrd"))
            if files and files[0].stat().st_size > 1.5e6:
                break
            time.sleep(0.1)
        p.send_signal(signal.SIGINT)
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stderr[-2000:]
    assert "interrupted" in stdout
    summ = json.loads((out / "summary.json").read_text())
    assert summ["interrupted"] is True and summ["recording"]["samples"] > 0
    _verify(out / "recording.rrd")


def test_no_record_and_replay(tmp_path, capsys):
    s = _baseline_session(tmp_path, "plain", duration_s=0.05, ramp_s=0.01, steady_window_s=0.02)
    out = tmp_path / "out"
    assert main(["run", str(s), "--out", str(out), "--quiet", "--no-record",
                 "--allow-invalid"]) == 0  # 0.05 s: not steady, not the point here
    assert not (out / "recording.rrd").exists() and "recording" not in json.loads(
        (out / "summary.json").read_text())
    bad = tmp_path / "x.rrd"
    bad.write_text("not a recording")
    assert main(["replay", str(bad)]) == 2
    assert "not a rerun recording" in capsys.readouterr().err


def test_replay_web_serves_the_viewer(recorded):
    if _rerun_cli() is None:
        pytest.skip("the rerun CLI (python -m rerun) is not available")
    out, _, _ = recorded
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "replay", str(out / "recording.rrd"),
                          "--web"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    with p:
        try:
            line = p.stdout.readline()
            m = re.search(r"(http://127\.0\.0\.1:\d+/\S*)", line)
            assert m, line
            assert "url=rerun%2Bhttp%3A%2F%2F127.0.0.1" in m.group(1)
            with urllib.request.urlopen(m.group(1).split("?")[0], timeout=10) as r:
                assert r.status == 200
        finally:
            p.send_signal(signal.SIGINT)
            try:
                p.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()


def test_bench_record_reports_share_and_size(tmp_path):
    from combviz.record.bench import run_record_bench

    r = run_record_bench(str(_baseline_session(tmp_path, "b", duration_s=0.1, ramp_s=0.02,
                                               steady_window_s=0.05)), compare=False)
    assert 0 < r["share_of_run"] < 1 and r["mb_per_simulated_s"] > 0
    assert r["samples"] == math.ceil(r["steps"] / r["stride_steps"])


def test_record_options(tmp_path, capsys):
    s = _baseline_session(tmp_path, "opt", duration_s=0.03, ramp_s=0.01, steady_window_s=0.01)
    out = tmp_path / "out"
    assert main(["run", str(s), "--out", str(out), "--quiet", "--magnification", "50",
                 "--record-rate", "500", "--allow-invalid"]) == 0  # 0.03 s: not steady
    rrd = read_rrd(out / "recording.rrd")
    props = rrd["/__properties/combviz"]["static"]
    assert props["magnification"] == [50.0] and props["record_stride_steps"] == [40]
    assert len(rrd["/contacts/hula/finger_01"]["t"]) == math.ceil(600 / 40)
    for bad in (["--record-rate", "0"], ["--magnification", "-1"]):
        assert main(["run", str(s), "--out", str(tmp_path / "bad"), "--quiet", *bad]) == 2
        assert "positive" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists() and not list(tmp_path.glob(".bad.*"))


def _pids_with(arg: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if arg in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                pass
    return pids


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(sys.platform != "linux", reason="parent-death signal is Linux only")
def test_a_killed_replay_takes_its_web_viewer_with_it(recorded, tmp_path):
    """Even a SIGKILL of `combviz replay` (no chance to clean up) stops the viewer it started:
    an orphaned web viewer once kept a core busy for 20 minutes after a test run."""
    if _rerun_cli() is None:
        pytest.skip("the rerun CLI is not available")
    out, _, _ = recorded
    rrd = tmp_path / "own.rrd"  # a path no other process has on its command line
    rrd.write_bytes((out / "recording.rrd").read_bytes())
    with subprocess.Popen([sys.executable, "-m", "combviz.cli", "replay", str(rrd), "--web"],
                          stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True) as p:
        try:
            assert "http://127.0.0.1" in p.stdout.readline()
            viewers = [pid for pid in _pids_with(str(rrd)) if pid != p.pid]
            assert viewers  # the viewer runs
            p.kill()
            p.wait(timeout=10)
            t_end = time.monotonic() + 15
            while time.monotonic() < t_end and any(_running(v) for v in viewers):
                time.sleep(0.1)
            assert not [v for v in viewers if _running(v)]
        finally:
            if p.poll() is None:
                p.kill()
            for v in _pids_with(str(rrd)):
                try:
                    os.kill(v, signal.SIGKILL)
                except ProcessLookupError:
                    pass


def test_poses_magnify_the_motion_from_the_installed_state_not_the_sag():
    """A run settled to its installed state (sag of ~0.1 mm) shows the parts there at true size:
    at the start state the magnified pose is the true pose (a 1000x sag would put the TP 10 cm
    off); motion since the start is magnified."""
    import dataclasses

    rng = np.random.default_rng(5)
    lay = _layout(rng)
    start = _state(rng, lay)  # the installed state: a small static displacement from assembly
    start[1:, 0:3] += 1e-4
    lay_s = dataclasses.replace(lay, start_com_m=start[:, 0:3], start_quat=start[:, 3:7])
    pts = rng.normal(size=(lay.nb, 3))
    r, t = cv.body_poses(start, lay)
    true_start = np.einsum("nij,nj->ni", r, pts) + t
    q, tr = cv.magnified_poses(start, lay_s, 1000.0)
    shown = np.einsum("nij,nj->ni", cv.quat_to_matrix(q), pts) + tr
    assert np.allclose(shown, true_start, atol=1e-12)
    moved = start.copy()
    moved[1:, 0:3] += 2e-6
    q, tr = cv.magnified_poses(moved, lay_s, 1000.0)
    shown = np.einsum("nij,nj->ni", cv.quat_to_matrix(q), pts) + tr
    assert np.allclose((shown - true_start)[1:], 1000 * 2e-6, atol=1e-9)  # slot 0: ground
    # without the start state the same picture magnifies the sag as well
    q, tr = cv.magnified_poses(start, lay, 1000.0)
    shown = np.einsum("nij,nj->ni", cv.quat_to_matrix(q), pts) + tr
    assert np.abs(shown - true_start).max() > 0.05


# --------------------------------------------------------------------------- the blueprint


def read_blueprint(path) -> dict:
    """{blueprint entity: {component: last value}} of a recording's default blueprint: the one
    blueprint in the file (written at close: its time panel selects the steady window)."""
    from rerun.chunk import RrdReader

    r = RrdReader(path)
    stores = []
    for store in r.blueprints():
        out: dict[str, dict] = {}
        for ch in r.stream(store=store):
            rb = ch.to_record_batch()
            e = out.setdefault(ch.entity_path, {})
            for n in rb.schema.names:
                if n not in ("rerun.controls.RowId", "blueprint", "log_time"):
                    e[n] = rb.column(n).to_pylist()[-1]
        stores.append(out)
    assert len(stores) == 1  # one blueprint (issue 22: not a provisional one and a final one)
    assert "TimePanelBlueprint:time_selection" in stores[0].get("/time_panel", {})
    return stores[0]


BLUEPRINT_ENTITIES = ("/container/", "/view/", "/viewport", "/time_panel", "/blueprint_panel",
                      "/selection_panel", "/top_panel")


def chunk_order(path) -> list[str]:
    """The entity of every chunk in the file, in the file's order (`rerun rrd print`)."""
    return [ln.split(" - ")[1].strip() for ln in _rrd("print", path).splitlines()
            if ln.startswith("Chunk(") and " - " in ln]


def tabs_of(bp: dict) -> list[dict]:
    """The blueprint's tabs, in order: {"entity", "kind" (a view's class or a container's kind:
    rerun's ContainerKind 1 tabs, 2 horizontal, 3 vertical), "name", "views": the view entities
    inside it}; asserts that the root is a Tabs container that opens on its first tab."""
    def ent(ref):  # a container's contents name entities without the leading slash
        return "/" + str(ref).lstrip("/")

    root = "/container/" + str(uuid.UUID(bytes=bytes(bp["/viewport"][
        "ViewportBlueprint:root_container"][0])))
    assert bp[root]["ContainerBlueprint:container_kind"] == [1]  # Tabs
    contents = [ent(c) for c in bp[root]["ContainerBlueprint:contents"]]
    assert ent((bp[root].get("ContainerBlueprint:active_tab") or ["?"])[0]) == contents[0]

    def views_in(e):
        if e.startswith("/view/"):
            return [e]
        return [v for sub in bp[e].get("ContainerBlueprint:contents") or []
                for v in views_in(ent(sub))]

    out = []
    for e in contents:
        c = bp[e]
        kind = (c.get("ViewBlueprint:class_identifier")
                or c.get("ContainerBlueprint:container_kind"))[0]
        name = (c.get("ViewBlueprint:display_name")
                or c.get("ContainerBlueprint:display_name") or [None])[0]
        out.append({"entity": e, "kind": kind, "name": name, "views": views_in(e)})
    return out


def _spatial_views(bp: dict) -> dict[str, dict]:
    """3D views by display name: origin and eye (position, look target, up)."""
    out = {}
    for ent, comps in bp.items():
        if comps.get("ViewBlueprint:class_identifier") == ["3D"]:
            eye = bp.get(f"{ent}/EyeControls3D") or {}
            out[comps["ViewBlueprint:display_name"][0]] = {
                "origin": (comps.get("ViewBlueprint:space_origin") or [None])[0],
                **{k: np.array(eye[f"EyeControls3D:{k}"][0], float) if eye.get(
                    f"EyeControls3D:{k}") else None for k in ("position", "look_target", "eye_up")}}
    return out


def _in_view(points, eye, target, up, *, fov_rad, aspect):
    """Camera coordinates of points: (|x| / (tan(fov/2) aspect z), |y| / (tan(fov/2) z)),
    both <= 1 for a point inside the view, and z (along the view axis)."""
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    rel = np.asarray(points, float) - eye
    z = rel @ f
    ty = np.tan(0.5 * fov_rad)
    return np.abs(rel @ r) / (ty * aspect * z), np.abs(rel @ u) / (ty * z), z


def test_blueprint_frames_the_assembly_and_looks_at_the_wear_map_face_on(recorded):
    from combviz.record import blueprint as bpm

    out, summ, rrd = recorded
    views = _spatial_views(read_blueprint(out / "recording.rrd"))
    asm = next(v for n, v in views.items() if n.startswith("assembly"))
    # the assembly's bounding box, from the meshes in the recording
    pts = np.concatenate([np.array(e["static"]["Mesh3D:vertex_positions"]) for p, e in rrd.items()
                          if "/geometry/" in p])
    lo, hi = pts.min(0), pts.max(0)
    assert np.allclose(asm["look_target"], 0.5 * (lo + hi), atol=1e-6)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    cx, cy, z = _in_view(corners, asm["position"], asm["look_target"], asm["eye_up"],
                         fov_rad=bpm.EYE_FOV_RAD, aspect=bpm.ASSEMBLY_ASPECT)
    assert (z > 0).all() and cx.max() <= 1.0 and cy.max() <= 1.0  # all of it in view
    assert max(cx.max(), cy.max()) > 0.7  # and not lost in the distance
    # the wear map in focus: the eye on its normal (the plane of its mesh's vertices)
    wv = next(v for n, v in views.items() if n.startswith("wear map: "))
    mesh = np.array(rrd["/" + wv["origin"].lstrip("/")]["static"]["Mesh3D:vertex_positions"])
    c = mesh - mesh.mean(0)
    normal = np.linalg.svd(c, full_matrices=False)[2][-1]
    axis = wv["position"] - wv["look_target"]
    assert abs(axis @ normal) / np.linalg.norm(axis) > 0.98, wv["origin"]
    mx, my, mz = _in_view(mesh, wv["position"], wv["look_target"], wv["eye_up"],
                          fov_rad=bpm.EYE_FOV_RAD, aspect=bpm.WEAR_ASPECT)
    assert (mz > 0).all() and mx.max() <= 1.0 and my.max() <= 1.0
    assert max(mx.max(), my.max()) > 0.6
    # the one blueprint comes first in the file, ahead of every chunk of data (a viewer lays
    # it out before the data streams in, instead of building views of its own)
    order = chunk_order(out / "recording.rrd")
    is_bp = [e.startswith(BLUEPRINT_ENTITIES) for e in order]
    assert any(is_bp) and not any(is_bp[is_bp.index(False):]), order[:40]


def test_the_first_tab_holds_the_assembly_and_the_wear_map_the_series_behind_it(recorded):
    """What opens is one tab with two 3D views (the assembly, the wear map in focus); behind
    it a tab per contact group (its four quantities, every contact of the group in each), then
    the wear depth, the accelerometers and the body displacements."""
    from combviz.record import blueprint as bpm

    out, summ, rrd = recorded
    bp = read_blueprint(out / "recording.rrd")
    tabs = tabs_of(bp)
    first = tabs[0]
    assert first["name"] == bpm.FIRST_TAB and first["kind"] == 2  # Horizontal
    kinds = [bp[v]["ViewBlueprint:class_identifier"][0] for v in first["views"]]
    names = [bp[v]["ViewBlueprint:display_name"][0] for v in first["views"]]
    assert kinds == ["3D", "3D"], names
    assert names[0].startswith("assembly") and names[1].startswith("wear map: "), names
    groups = {row["group"] for row in summ["contacts"].values()}
    behind = tabs[1:]
    assert {t["name"] for t in behind[:len(groups)]} == groups
    assert [t["name"] for t in behind[len(groups):]] == [
        "wear depth mm (at the service hours)", "accelerometers m/s²",
        "body displacement µm (true)"]
    contacts = {p for p in rrd if p.startswith("/contacts/")}
    assert len(contacts) == 70
    for t in behind[:len(groups)]:
        assert t["kind"] == 3 and len(t["views"]) == len(cv.QUANTITIES), t  # Vertical, 4 plots
        shown = [set(bp[f"{v}/ViewContents"]["ViewContents:query"]) for v in t["views"]]
        assert all(x == shown[0] for x in shown), t["name"]  # each quantity: the same contacts
    # every contact logged is in its group's plots, and no plot lies in the first tab
    shown_all = {q.removeprefix("+ ") for t in behind[:len(groups)] for v in t["views"]
                 for q in bp[f"{v}/ViewContents"]["ViewContents:query"]}
    assert shown_all == contacts
    assert len(_views(bp)) == len(groups) * len(cv.QUANTITIES) + 3


def test_wear_has_a_snapshot_per_steady_block(recorded):
    """The steady check's blocks of the window (combviz.engine.steady: n whole cycles, blocks
    of n // 4 cycles, the last taking what is left), counted from the run's settings."""
    out, summ, rrd = recorded
    st = summ["settings"]
    n = int(np.floor((st["window_end_s"] - st["window_start_s"]) / st["cycle_s"] + 1e-6))
    k = max(1, n // 4)
    blocks = n // k
    assert n >= 8 and blocks >= 4
    assert summ["recording"]["wear_snapshots"] == blocks
    # each block's end; the last block takes the rest of the window (a part cycle here), its
    # snapshot at the window's last sample
    ends = st["window_start_s"] + k * st["cycle_s"] * np.arange(1, blocks + 1)
    ends[-1] = np.load(out / "timeseries.npz")["t_s"][-1]
    for path in ("/world/liner/wear/finger_01", "/world/ground/wear/nozzle_tip"):
        t = rrd[path]["t"]
        assert len(t) == 1 + blocks and t[0] == 0.0, path  # unworn, then a map per block
        assert np.allclose(t[1:], ends, atol=1e-6), path
    w = rrd["/wear/hula"]
    assert len(w["t"]) == blocks and np.allclose(w["t"], ends, atol=1e-6)
    depth = np.array(w["rows"]["Scalars:scalars"])
    assert (np.diff(depth, axis=0) >= -1e-12).all() and (depth[-1] > depth[0]).any()


def _views(bp: dict) -> dict[str, dict]:
    """Time-series views by display name: their contents, axes."""
    out = {}
    for ent, comps in bp.items():
        if comps.get("ViewBlueprint:class_identifier") == ["TimeSeries"]:
            name = comps["ViewBlueprint:display_name"][0]
            out[name] = {"contents": bp.get(f"{ent}/ViewContents", {}).get("ViewContents:query"),
                         "y": (bp.get(f"{ent}/ScalarAxis") or {}).get("ScalarAxis:range"),
                         "x": (bp.get(f"{ent}/TimeAxis") or {}).get("TimeAxis:view_range")}
    return out


def test_blueprint_opens_on_the_steady_window(recorded):
    out, summ, rrd = recorded
    bp = read_blueprint(out / "recording.rrd")
    tp = bp["/time_panel"]
    sel = tp["TimePanelBlueprint:time_selection"][0]
    st = summ["settings"]
    dt_rec = 1.0 / summ["recording"]["rate_hz"]
    assert sel["min"] * 1e-9 == pytest.approx(st["window_start_s"], abs=1e-9)
    assert st["window_end_s"] - dt_rec - 1e-9 <= sel["max"] * 1e-9 <= st["window_end_s"]
    assert tp["TimePanelBlueprint:loop_mode"] == [2]  # loops over the selection
    views = _views(bp)
    x = views["hula_top: load N"]["x"][0]
    assert (x["start"], x["end"]) == (sel["min"], sel["max"])


def test_blueprint_y_ranges_come_from_the_steady_window(recorded):
    out, summ, rrd = recorded
    views = _views(read_blueprint(out / "recording.rrd"))
    t0 = summ["settings"]["window_start_s"]
    spikes = 0
    for group in ("hula_top", "liner_stops", "nozzle_liner", "floating_seal"):
        names = [c for c, row in summ["contacts"].items() if row["group"] == group]
        ents = [p for p in rrd if p.startswith("/contacts/") and p.rsplit("/", 1)[1] in names]
        for k, q in enumerate(("load N", "rubbing velocity mm/s")):
            steady, every = [], []
            for e in ents:
                t = rrd[e]["t"]
                x = np.array([row[k] for row in rrd[e]["rows"]["Scalars:scalars"]])
                steady.append(x[t >= t0 - 1e-12])
                every.append(x)
            lo, hi = np.concatenate(steady).min(), np.concatenate(steady).max()
            y0, y1 = views[f"{group}: {q}"]["y"][0]
            pad = (y1 - y0) * 0.08 / 1.16
            assert y0 == pytest.approx(lo - pad, rel=1e-6, abs=1e-9), (group, q)
            assert y1 == pytest.approx(hi + pad, rel=1e-6, abs=1e-9), (group, q)
            # samples before the window (the start-up) are left out
            whole = np.concatenate(every)
            spikes += bool(whole.max() > hi or whole.min() < lo)
    assert spikes >= 2  # so the test tells the steady range from the whole run's


def test_blueprint_plots_finger_series_by_group_with_names(recorded):
    out, summ, rrd = recorded
    views = _views(read_blueprint(out / "recording.rrd"))
    groups = {row["group"] for row in summ["contacts"].values()}
    for g in ("hula_top", "hula_side", "hula_bottom", "liner_stops"):
        assert g in groups
        names = {c for c, row in summ["contacts"].items() if row["group"] == g}
        for q in ("load N", "rubbing velocity mm/s", "slip velocity mm/s", "L·V W"):
            shown = {c.rsplit("/", 1)[1] for c in views[f"{g}: {q}"]["contents"]}
            assert shown == {f"{n}" for n in names}, (g, q)
    hula = [c for c, row in summ["contacts"].items() if row["group"].startswith("hula")]
    assert len(hula) == 44 and max(
        sum(1 for c in hula if summ["contacts"][c]["group"] == g) for g in groups) < 44
    # every series is named after its contact
    assert rrd["/contacts/hula/finger_07"]["static"]["SeriesLines:names"][0] == "finger_07 load N"


# --------------------------------------------------------------------------- in a browser


def test_the_web_viewer_opens_the_recording_and_draws_it(recorded, tmp_path):
    """combviz.record.browser.first_frame: the rerun web viewer (served as `combviz replay
    --web` serves it) in headless Chromium with WebGL on SwiftShader lays out the recording's
    final blueprint and paints a frame with the assembly in it.  No timing is asserted (the
    bench quotes it)."""
    from combviz.record import browser as brw

    exe, why = brw.browser_or_reason()
    if exe is None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"browser tests must run in CI: {why}")
        pytest.skip(why)
    out, _, _ = recorded
    shot = tmp_path / "first_frame.png"
    r = brw.first_frame(out / "recording.rrd", screenshot=shot)
    names = _views(read_blueprint(out / "recording.rrd"))
    assert r["views"] == len(brw.final_view_names(out / "recording.rrd")) > len(names)
    assert 0 < r["wasm_s"] <= r["recording_s"] <= r["first_frame_s"]
    assert r["views_s"] <= r["first_frame_s"]
    import matplotlib.image as mpimg

    img = (mpimg.imread(shot)[..., :3] * 255).round()
    # the liner's colour (meshes.BODY_COLORS, shaded) is on the page: the assembly is drawn
    liner = np.array([120, 150, 200])
    blue = (np.abs(img - liner * (img.mean(-1, keepdims=True) / liner.mean())) < 20).all(-1)
    blue &= img[..., 2] > img[..., 0] + 30
    assert blue.mean() > 0.01
