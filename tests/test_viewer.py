"""combviz serve: the controls -> commands mapping, the scene and results conversions, session
saving and the simulation thread without a server; then the app end to end in a real headless
Chromium (skipped with the reason when no browser is installed, a failure when CI=true)."""

import importlib.util
import json
import math
import os
import re
import shutil
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
from conftest import short_session

from combviz.combustor.spec import CombustorSpec
from combviz.errors import InputError
from combviz.design.load import load_design_dict, load_session
from combviz.viewer import controls as ctl
from combviz.viewer import results as rs
from combviz.viewer import scene as sc
from combviz.viewer import sessions as ss
from combviz.viewer.command_queue import Command, CommandQueue

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"


def _calibrated(key: str) -> float:
    """A calibrated value of the shipped MS9E baseline (it changes when the model is recalibrated)."""
    return tomllib.loads(BASELINE.read_text())["overrides"][key]


@pytest.fixture(scope="module")
def ms9e():
    sess = load_session(BASELINE)
    spec = CombustorSpec.model_validate(sess.raw_design)
    controls = ctl.controls_for(spec, hardness_tables=("hastelloy_x", "haynes_25", "stellite_6"))
    return sess, spec, controls


def _control(controls, key):
    return next(c for c in controls if c.key == key)


# --------------------------------------------------------------------------- controls


def test_controls_cover_the_design_variables(ms9e):
    _, spec, controls = ms9e
    keys = {c.key for c in controls}
    assert len(keys) == len(controls)
    for i in range(spec.stops.count):
        assert f"stops.fore_aft_clearance_m[{i}]" in keys
        assert f"stops.lateral_clearance_m[{i}]" in keys
    for k in ("stops.x_m", "misalignment.liner_tp_offset_m[1]", "misalignment.liner_tp_tilt_rad[0]",
              "misalignment.tp_bore_offset_m[1]", "hula.lost_preload_n", "hula.preload_n",
              "hula.strip_thickness_m", "hula.friction.mu",
              "transition_piece.aft_mount.kz_n_per_m", "transition_piece.aft_mount.ky_n_per_m",
              "transition_piece.aft_mount.breakaway_torque_n_m",
              "operating_point.dynamic_pressure.harmonics[0].peak_to_peak",
              "operating_point.dynamic_pressure.harmonics[0].frequency_hz",
              "operating_point.liner_gas_temperature_k", "operating_point.tp_gas_temperature_k",
              "operating_point.f1_static_n",
              "installation.can_position", "hula.temperature_k",
              "materials.hula_coating.hardness_table"):
        assert k in keys, k
    assert {c.folder for c in controls} == set(ctl.FOLDERS)
    assert ctl.controls_for(None) == []


def test_initial_values_are_the_sessions_in_display_units(ms9e):
    _, _, controls = ms9e
    v = ctl.initial_values(controls, ms9e[1])
    assert v["stops.lateral_clearance_m[0]"] == 250.0  # 2.5e-4 m in µm, no binary noise
    bore_um = 1e6 * _calibrated("misalignment.tp_bore_offset_m.1")
    assert v["misalignment.tp_bore_offset_m[1]"] == pytest.approx(bore_um, rel=1e-6)  # in µm
    kz = v["transition_piece.aft_mount.kz_n_per_m"]
    assert kz == pytest.approx(11.5058, rel=1e-4)  # 65700 lbf/in in N/µm
    p2p = v["operating_point.dynamic_pressure.harmonics[0].peak_to_peak"]
    assert p2p == pytest.approx(12.411, rel=1e-3)  # 1.8 psi in kPa
    assert v["operating_point.liner_gas_temperature_k"] == pytest.approx(1650.0)  # °C
    assert v["hula.temperature_k"] == pytest.approx(550.0)  # °C
    assert v["installation.can_position"] == 1 and isinstance(v["installation.can_position"], int)
    assert v["materials.hula_coating.hardness_table"] == "stellite_6"


@pytest.mark.parametrize("key, value, expect", [
    ("stops.lateral_clearance_m[0]", -1.0, "below the minimum 0"),
    ("stops.lateral_clearance_m[0]", 20000.0, "above the maximum 10000"),
    ("stops.lateral_clearance_m[0]", float("nan"), "not a finite number"),
    ("stops.lateral_clearance_m[0]", "abc", "not a number"),
    ("installation.can_position", 15, "above the maximum 14"),
    ("installation.can_position", 2.5, "not a whole number"),
    ("materials.hula_coating.hardness_table", "unobtainium", "is not one of"),
])
def test_validate_rejects_what_viser_does_not_clamp(ms9e, key, value, expect):
    c = _control(ms9e[2], key)
    with pytest.raises(ctl.ControlError, match=re.escape(expect)):
        ctl.command_for(c, value)
    with pytest.raises(ctl.ControlError, match=re.escape(c.label)):
        ctl.validate(c, value)


@pytest.mark.parametrize("typed, expect", [
    ("1e309", "beyond the largest number"),  # a number input passes it on as 1309
    ("1e300", "above the maximum 10000"),
    ("0x10", "is not a number in µm"),  # a number input passes it on as 10
    ("abc", "is not a number"),
    ("nan", "is not a number"),
    ("inf", "is not a number"),
    ("", "the field is empty"),
    ("   ", "the field is empty"),
    ("1,5", "is not a number in µm"),
    ("3 N", "is not a number in µm"),
    ("-5", "below the minimum 0"),
])
def test_typed_text_that_is_not_a_value_is_refused(ms9e, typed, expect):
    c = _control(ms9e[2], "stops.lateral_clearance_m[0]")
    with pytest.raises(ctl.ControlError, match=re.escape(expect)) as e:
        ctl.parse_typed(c, typed)
    assert c.label in str(e.value)


class _Handle:
    def __init__(self, value):
        self.value = value


def _typing_app(control, monkeypatch):
    """A ViewerApp without a server: the field-typing logic (keystrokes, rests, commits)."""
    from combviz.viewer import app as va
    from combviz.viewer import unitsys as us

    clock = [100.0]
    monkeypatch.setattr(va.time, "monotonic", lambda: clock[0])
    app = va.ViewerApp.__new__(va.ViewerApp)
    app.queue, app.shared = CommandQueue(), type("S", (), {})()
    app.shared.lock, app.shared.values = threading.Lock(), {control.key: 250.0}
    app._typed, app._typed_lock, app._accepted, app.toasts = {}, threading.Lock(), {}, []
    app._controls = {control.key: control}
    app._shown = {control.key: us.control_in(control, us.SI)}
    handle = _Handle("250")
    app._inputs = {control.key: handle}
    app._notify = lambda client, title, body, error=False: app.toasts.append(body)
    cb = app._on_control(control)

    def key(text):  # a keystroke as the browser reports it: the field's whole text
        handle.value = text
        cb(type("E", (), {"client": "browser"})())

    def wait(s):
        clock[0] += s
        app._commit_typed()

    return app, handle, key, wait


from combviz.viewer.app import REFUSE_PAUSE_S  # noqa: E402 - beside the tests that use it


def test_a_field_is_not_rewritten_between_bursts_of_keystrokes(ms9e, monkeypatch):
    """On a loaded machine keystrokes reach the server in bursts: "0." rests past the typing
    pause, then "2 mm" arrives.  The server may queue 0 but must not write "0" into the field
    then (the browser would go on typing after it: "02 mm", 2 µm, was CI's failure); once the
    field has rested it reads 200 and the value applied last is 200 µm."""
    c = _control(ms9e[2], "stops.fore_aft_clearance_m[0]")
    app, handle, key, wait = _typing_app(c, monkeypatch)
    for text in ("", "0", "0."):
        key(text)
    wait(1.0)  # a burst's gap: past TYPING_PAUSE_S (0.8 s), short of REFUSE_PAUSE_S
    assert handle.value == "0."  # not rewritten under the cursor
    for text in ("0.2", "0.2 ", "0.2 m", "0.2 mm"):
        key(text)
    wait(1.0)
    wait(REFUSE_PAUSE_S)
    assert handle.value == "200"
    applied = [cmd.value for cmd in app.queue.drain()]
    assert applied[-1][1] == pytest.approx(200.0) and app.toasts == []
    assert not app._typed  # settled: published values may show in the field again


def test_a_refused_text_is_told_once_after_the_field_rests(ms9e, monkeypatch):
    c = _control(ms9e[2], "stops.fore_aft_clearance_m[0]")
    app, handle, key, wait = _typing_app(c, monkeypatch)
    key("0x10")
    wait(1.0)
    assert app.toasts == [] and handle.value == "0x10"  # a pause mid-way is not told off
    wait(REFUSE_PAUSE_S)
    assert len(app.toasts) == 1 and "'0x10' is not a number in µm" in app.toasts[0]
    assert "restored 250" in app.toasts[0] and handle.value == "250"
    wait(5.0)
    assert len(app.toasts) == 1 and len(app.queue) == 0


@pytest.mark.parametrize("key, typed, value", [
    ("stops.lateral_clearance_m[0]", "250", 250.0),
    ("stops.lateral_clearance_m[0]", " 2.5e2 ", 250.0),
    ("stops.lateral_clearance_m[0]", "0.25 mm", 250.0),  # a unit, converted to the field's
    # a thousandth of an inch, as in a design file (combviz.units reads "mil" as pint's thou;
    # pint alone reads it as an angle): one quantity grammar for both
    ("stops.lateral_clearance_m[0]", "10 mil", 254.0),
    ("hula.temperature_k", "1022 degF", 550.0),  # (1022 - 32) / 1.8
    ("hula.temperature_k", "550", 550.0),
])
def test_typed_values_read_in_the_field_unit(ms9e, key, typed, value):
    c = _control(ms9e[2], key)
    if value is None:
        with pytest.raises(ctl.ControlError):
            ctl.parse_typed(c, typed)
        return
    assert ctl.parse_typed(c, typed) == pytest.approx(value, rel=1e-12)
    assert ctl.parse_typed(c, ctl.display_text(c, value)) == value  # the shown text reads back


def test_command_for_a_valid_value(ms9e):
    c = _control(ms9e[2], "stops.lateral_clearance_m[0]")
    cmd = ctl.command_for(c, 12)
    assert cmd.kind == "set" and cmd.key == "set:stops.lateral_clearance_m[0]"
    assert cmd.value == ("stops.lateral_clearance_m[0]", 12.0) and isinstance(cmd.value[1], float)
    n = ctl.command_for(_control(ms9e[2], "installation.can_position"), 4.0)
    assert n.value == ("installation.can_position", 4) and isinstance(n.value[1], int)


def test_design_overrides_are_whole_lists_of_only_what_changed(ms9e):
    sess, spec, controls = ms9e
    v = ctl.initial_values(controls, spec)
    assert ctl.design_overrides(controls, v, spec) == {}
    v["stops.lateral_clearance_m[0]"] = 20.0
    v["misalignment.tp_bore_offset_m[0]"] = -50.0
    v["operating_point.dynamic_pressure.harmonics[0].peak_to_peak"] = 20.0
    v["hula.temperature_k"] = 600.0
    v["installation.can_position"] = 8
    over = ctl.design_overrides(controls, v, spec)
    assert over["stops.lateral_clearance_m"] == pytest.approx([2e-5, 2.5e-4, 2.5e-4])
    bore = _calibrated("misalignment.tp_bore_offset_m.1")
    assert over["misalignment.tp_bore_offset_m"] == pytest.approx([-5e-5, bore], rel=1e-9)
    h = over["operating_point.dynamic_pressure.harmonics"]
    assert h[0]["peak_to_peak"] == pytest.approx(2e4) and h[0]["frequency_hz"] == 175.0
    assert "amplitude" not in h[0]
    assert over["hula.temperature_k"] == pytest.approx(873.15)
    assert over["installation.can_position"] == 8
    assert set(over) == {"stops.lateral_clearance_m", "misalignment.tp_bore_offset_m",
                         "operating_point.dynamic_pressure.harmonics", "hula.temperature_k",
                         "installation.can_position"}
    design = load_design_dict(ctl.apply_overrides(sess.raw_design, over), file=sess.design_path)
    assert design.contacts["stop_1_lateral_cw"].clearance_m == pytest.approx(2e-5)
    assert design.contacts["stop_2_lateral_cw"].clearance_m == pytest.approx(2.5e-4)
    assert design.contacts["finger_01"].wear.temperature_k == pytest.approx(873.15)
    assert design.meta["can_position"] == 8
    untouched = sess.design.contacts["stop_1_lateral_cw"].clearance_m
    assert untouched == pytest.approx(2.5e-4)


# --------------------------------------------------------------------------- command queue


def test_queue_coalesces_a_burst_by_key_keeping_order():
    q = CommandQueue()
    q.put(Command("set", key="set:a", value=("a", 1.0)))
    q.put(Command("speed", value="1/50 real time"))
    for i in range(500):
        q.put(Command("set", key="set:a", value=("a", float(i))))
    q.put(Command("step", value=1))
    q.put(Command("step", value=2))
    assert len(q) == 3
    out = q.drain()
    assert [c.key for c in out] == ["speed", "set:a", "step"]
    assert out[1].value == ("a", 499.0) and out[2].value == 3
    assert q.drain() == [] and not q.has_restart()


def test_queue_is_bounded_under_concurrent_producers():
    q = CommandQueue()

    def burst(k):
        for i in range(2000):
            q.put(Command("set", key=f"set:c{k % 3}", value=(f"c{k % 3}", float(i))))

    threads = [threading.Thread(target=burst, args=(k,)) for k in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    out = q.drain()
    assert len(out) == 3 and all(c.value[1] == 1999.0 for c in out)
    assert not q.wait(0.01)


# --------------------------------------------------------------------------- results


def _summary(lv=2.0, hours=4000.0):
    return {
        "groups": {
            "liner_stops": {"mean_load_n": 1000.0, "mean_rubbing_velocity_m_s": lv / 1000.0,
                            "mean_lv_w": lv, "wear_depth_mm": 1.5, "hours_to_limit": None,
                            "driver": "load"},
            "floating_seal": {"mean_load_n": 75.0, "mean_rubbing_velocity_m_s": 0.002,
                              "mean_lv_w": 0.15, "wear_depth_mm": 0.9, "hours_to_limit": hours,
                              "driver": "velocity"},
        },
        "inspection_interval_h": hours,
        "interval_set_by": {"junction": "inner_seal_tp", "group": "floating_seal",
                            "component": "floating_seal", "contacts": ["inner_seal_tp_1"],
                            "limit_mm": 0.787},
        "contacts": {"inner_seal_tp_1": {"position_x_m": 1.0, "position_y_m": 0.1,
                                         "position_z_m": -0.1, "wearing_body": "inner_seal"}},
    }


def test_group_table_interval_and_changes_against_a_baseline():
    base = rs.group_rows(_summary())
    rows = rs.group_rows(_summary(lv=2.2, hours=3000.0))
    # (issue 22: the worst junction's depth, the limit and the group's validity flags beside)
    assert rows[0] == {"group": "liner_stops", "label": "Liner stops", "state": "closed",
                       "load_n": 1000.0, "v_mm_s": pytest.approx(2.2),
                       "lv_w": 2.2, "depth_mm": 1.5, "worst_mm": None, "limit_mm": None,
                       "hours_to_limit": None, "worst_junction": None, "driver": "load",
                       "flags": []}
    ch = rs.changes(rows, base)
    assert ch["liner_stops"]["lv_w"] == pytest.approx(10.0)
    assert ch["floating_seal"]["hours_to_limit"] == pytest.approx(-25.0)
    assert ch["liner_stops"]["hours_to_limit"] is None
    html = rs.table_html(rows, baseline=base, service_hours=8000)
    assert "depth at 8,000 service hours (mm)" in html and "+10.0 %" in html and "-25.0 %" in html
    assert "data-group='floating_seal'" in html and "3,000" in html
    assert rs.change_pct(1.0, 0.0) is None and rs.change_pct(None, 1.0) is None
    iv = rs.interval_html(_summary(hours=3000.0), baseline=_summary())
    assert "3,000 h" in iv and "inner_seal_tp" in iv and "-25.0 %" in iv
    assert "no component" in rs.interval_html({"groups": {}})
    text = rs.table_csv(rows, baseline=base, interval_h=3000.0, set_by="inner_seal_tp")
    lines = text.strip().splitlines()
    assert lines[0].startswith(
        "group,load_n,rubbing_velocity_mm_s,lv_w,wear_depth_mm,worst_junction_depth_mm,limit_mm,"
        "hours_to_limit")
    assert lines[1].split(",")[:4] == ["liner_stops", "1000", "2.2", "2.2"]
    assert lines[-1] == "inspection_interval_h,3000,inner_seal_tp"


# --------------------------------------------------------------------------- scene


def _layout(com, rot0=None):
    com0 = np.vstack([np.zeros(3), np.asarray(com, float)])
    rot = np.tile(np.eye(3), (len(com0), 1, 1))
    if rot0 is not None:
        rot[1] = rot0
    return sc.Layout(body_names=("liner",), com0_m=com0, rot0=rot, contact_names=("c1",),
                     contact_groups=("g",), contact_slot_a=np.array([1]))


def _quat_xyzw(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([*(math.sin(angle / 2) * axis), math.cos(angle / 2)])


def test_magnified_pose_is_the_true_pose_at_1x_and_scales_the_motion():
    rot0 = sc.matrix_from_rotvec(np.array([0.3, -0.2, 0.5]))  # principal axes at t = 0
    lay = _layout([0.5, 0.0, 0.0], rot0)
    r_b = sc.matrix_from_rotvec(np.array([1e-5, 2e-5, -3e-5]))  # rotation since t = 0
    p = np.array([0.5 + 2e-6, -1e-6, 3e-6])
    q = _quat_xyzw(*_axis_angle(r_b @ rot0))
    bodies = np.zeros((2, 13))
    bodies[1, :3], bodies[1, 3:7] = p, q
    pos, wxyz, rots = sc.magnified_poses(lay, bodies, 1.0)
    x0 = np.array([0.9, 0.2, -0.1])  # a point of the body at t = 0
    true = r_b @ (x0 - lay.com0_m[1]) + p
    assert pos[1] + rots[1] @ (x0 - lay.com0_m[1]) == pytest.approx(true, abs=1e-12)
    w, x, y, z = wxyz[1]
    assert np.allclose(sc.quat_xyzw_to_matrix([x, y, z, w]), rots[1])  # w first for viser
    pos, _, rots = sc.magnified_poses(lay, bodies, 1000.0)
    assert pos[1] - lay.com0_m[1] == pytest.approx(1000 * (p - lay.com0_m[1]), rel=1e-9)
    magnified = sc.rotvec_from_matrix(rots[1])
    assert magnified == pytest.approx(1000 * sc.rotvec_from_matrix(r_b), rel=1e-6)
    assert pos[0] == pytest.approx(np.zeros(3)) and rots[0] == pytest.approx(np.eye(3))


def _axis_angle(r):
    v = sc.rotvec_from_matrix(r)
    return v / np.linalg.norm(v), float(np.linalg.norm(v))


def test_rotvec_round_trips():
    for v in ([0.0, 0.0, 0.0], [1e-9, 0, 0], [0.4, -0.1, 0.2], [0.0, math.pi - 1e-9, 0.0]):
        v = np.array(v)
        assert sc.rotvec_from_matrix(sc.matrix_from_rotvec(v)) == pytest.approx(v, abs=1e-6)


def test_contact_arrows_start_on_body_a_and_scale_with_force():
    from combviz.engine import kernel as K

    lay = _layout([0.0, 0.0, 0.0])
    co = np.zeros((1, K.NCO))
    co[0, K.CO_N:K.CO_N + 3] = [0, 0, 1]
    co[0, K.CO_FN] = 100.0
    co[0, K.CO_FT:K.CO_FT + 3] = [10.0, 0, 0]
    co[0, K.CO_PA:K.CO_PA + 3] = [1.0, 0.0, 0.2]
    pos = np.zeros((2, 3))
    pos[1] = [0.0, 0.01, 0.0]
    rots = np.tile(np.eye(3), (2, 1, 1))
    pts, idx = sc.contact_arrows(lay, co, pos, rots, scale_m_per_n=1e-3)
    assert idx.tolist() == [0]
    assert pts[0, 0] == pytest.approx([1.0, 0.01, 0.2])
    assert pts[0, 1] - pts[0, 0] == pytest.approx([0.01, 0.0, 0.1])
    co[0, K.CO_FN] = 0.0
    co[0, K.CO_FT:K.CO_FT + 3] = 0.0
    assert len(sc.contact_arrows(lay, co, pos, rots, scale_m_per_n=1e-3)[1]) == 0


def test_colormap_heatmap_and_map_points():
    c = sc.colormap(np.array([0.0, 1.0, 2.0, np.nan]))
    from combviz import colormap

    lo, hi = colormap.rgb_uint8(0.0).tolist(), colormap.rgb_uint8(1.0).tolist()
    assert c.dtype == np.uint8 and c[0].tolist() == lo and c[1].tolist() == hi
    assert c[2].tolist() == c[1].tolist() and c[3].tolist() == c[0].tolist()
    m = {"u_m": np.array([-0.01, 0.0, 0.01]), "v_m": np.array([-0.005, 0.005]),
         "depth_m": np.array([[0.0, 1e-4], [5e-4, 0.0], [0.0, 0.0]]), "body": "liner",
         "origin_m": [1.0, 0.0, 0.2], "u_axis": [0.0, 1.0, 0.0], "v_axis": [1.0, 0.0, 0.0]}
    pts = sc.map_points(m)
    assert pts.shape == (3, 2, 3) and pts[2, 1] == pytest.approx([1.005, 0.01, 0.2])
    per_body, vmax = sc.heatmap({"f": m})
    p, col = per_body["liner"]
    assert vmax == 5e-4 and len(p) == 2 and col[-1].tolist() == hi
    assert sc.heatmap({"f": {**m, "depth_m": np.zeros((3, 2))}}) == ({}, 0.0)
    cyl = {**m, "projection": "cylinder", "axis_point_m": [0.0, 0.0, 0.0],
           "origin_m": [0.0, 0.0, 0.2], "u_axis": [0.0, -1.0, 0.0]}
    r = np.linalg.norm(sc.map_points(cyl)[..., 1:], axis=-1)
    assert r == pytest.approx(np.full((3, 2), 0.2))
    assert "0.5 mm" in sc.legend_html(0.5, title="wear depth")
    assert sc.junction_marker(_summary())[0] == "inner_seal"
    assert sc.junction_marker(_summary())[1] == pytest.approx([1.0, 0.1, -0.1])


def test_combustor_meshes_from_the_design_geometry(ms9e):
    sess, spec, _ = ms9e
    parts = sc.combustor_parts(spec, sess.design)
    names = [p.name for p in parts]
    assert sum(n.startswith("finger_") for n in names) == spec.hula.fingers == 44
    assert {"liner", "tp", "inner_seal", "outer_seal", "fuel_nozzle",
            "first_stage_nozzle"} <= set(names)
    for p in parts:
        assert p.faces.max() < len(p.vertices) and p.vertices.shape[1] == 3
        assert (p.opacity < 1.0) == (p.body == "ground" or p.name in ("tp", "tp_aft")), p.name
        assert p.body in ("ground", *sess.design.bodies)
    # the bent TP: one translucent part per segment on its own body, the aft one ending at the
    # exit after the 13 deg turn (its centreline 91 mm off the inlet's axis)
    assert [p.body for p in parts if p.name.startswith("tp")] == ["tp", "tp_aft"]
    aft = next(p for p in parts if p.name == "tp_aft")
    ring = aft.vertices[-64:] + np.array(sess.design.bodies["tp_aft"].com_m)
    assert ring.mean(axis=0)[2] == pytest.approx(0.0904, abs=2e-3)
    liner = next(p for p in parts if p.name == "liner")
    com = np.array(sess.design.bodies["liner"].com_m)
    r = np.linalg.norm((liner.vertices + com)[:, 1:], axis=1)
    assert r == pytest.approx(np.full(len(r), spec.liner.diameter_m / 2))
    f1 = next(p for p in parts if p.name == "finger_01")  # at the top, touching the TP bore
    top = (f1.vertices + com)[:, 2].max()
    r_bore = spec.liner.diameter_m / 2 + spec.hula.finger_height_m + spec.hula.sphere_radius_m
    assert top == pytest.approx(r_bore, abs=1e-3)
    g = sc.generic_parts(load_session(REPO / "sessions" / "demo.toml").design)
    assert g and all(len(p.vertices) == 8 for p in g)


# --------------------------------------------------------------------------- sessions


@pytest.mark.parametrize("bad", ["", "../evil", "a/b", ".hidden", "-x", "x" * 65, "a b", "a.b",
                                 "/etc/passwd", "c:\\x", "o\nk"])
def test_session_names_never_leave_the_sessions_folder(tmp_path, bad):
    with pytest.raises(InputError):
        ss.session_path(tmp_path, bad)
    assert list(tmp_path.iterdir()) == []


def test_save_session_is_atomic_refuses_to_overwrite_and_lists(tmp_path):
    # (issue 25: "overwrite" replaces only a session the browser saved: its first line)
    head = ss.SAVED_HEAD + " from ms9e\n"
    p = ss.save_session(tmp_path, "my_design", head + "design = 'ms9e'\n")
    assert p == tmp_path.resolve() / "my_design.toml" and \
        p.read_text() == head + "design = 'ms9e'\n"
    with pytest.raises(InputError, match="exists"):
        ss.save_session(tmp_path, "my_design", "x = 1\n")
    ss.save_session(tmp_path, "my_design.toml", "design = 'ms9e_u'\n", overwrite=True)
    assert p.read_text() == "design = 'ms9e_u'\n"
    (tmp_path / "_scratch.toml").write_text("")
    (tmp_path / ".my_design.toml.tmp").write_text("")
    assert ss.list_sessions(tmp_path) == ["my_design"]
    assert [x.name for x in tmp_path.iterdir() if x.name.startswith(".")] == [".my_design.toml.tmp"]


def test_saved_session_reproduces_the_viewers_design(tmp_path):
    """The MS9E-U prediction (overrides taken from the MS9E baseline) with a changed clearance
    and bore offset, saved, loads back to the same design."""
    base = load_session(REPO / "sessions" / "ms9eu_baseline.toml")
    spec = CombustorSpec.model_validate(base.raw_design)
    controls = ctl.controls_for(spec)
    v = ctl.initial_values(controls, spec)
    v["stops.fore_aft_clearance_m[2]"] = 0.0
    v["misalignment.tp_bore_offset_m[1]"] = 50.0
    over = ctl.design_overrides(controls, v, spec)
    design = load_design_dict(ctl.apply_overrides(base.raw_design, over), file=base.design_path)
    merged = ss.merged_overrides(ss.session_overrides(base), over)
    assert "misalignment.tp_bore_offset_m.1" not in merged  # the whole pair replaces the item
    text = ss.session_text(name="u_variant", design=ss.design_reference(base.design_path, tmp_path),
                           overrides=merged, run=dict(base.session.run), note="test")
    p = ss.save_session(tmp_path, "u_variant", text)
    assert tomllib.loads(p.read_text())["design"] == "ms9e_u"
    again = load_session(p)
    assert again.design.model_dump() == design.model_dump()
    assert again.design.contacts["stop_3_fwd_face"].clearance_m == 0.0


# --------------------------------------------------------------------------- simulation thread


def _short_session(tmp_path):
    return short_session(tmp_path)


def _wait(cond, timeout_s=60.0):
    t_end = time.time() + timeout_s
    while time.time() < t_end and not cond():
        time.sleep(0.05)
    assert cond()


def test_sim_thread_applies_commands_between_steps(tmp_path):
    from combviz.viewer.simthread import SimThread

    st = SimThread(load_session(_short_session(tmp_path)), sessions_dir=tmp_path / "sessions",
                   presets={"short": _short_session(tmp_path)}, record_dir=tmp_path / "rec")
    runs = []
    orig = st._new_sim
    st._new_sim = lambda d, s: (runs.append(d), orig(d, s))[1]
    st.start()
    try:
        f0 = st.wait_figures(timeout_s=60)
        assert f0 is not None and f0.kind == "steady" and f0.cause == "start", st.error
        # the viewer's steady figures are those of `combviz run` on the session
        from combviz.engine.sim import simulate
        from combviz.outputs import summary

        sess = load_session(_short_session(tmp_path))
        ref = summary(simulate(sess.design, design_file=str(sess.design_path)))
        assert f0.summary["groups"] == ref["groups"]
        assert f0.summary["inspection_interval_h"] == ref["inspection_interval_h"]
        row0 = {r["group"]: r for r in f0.rows}["liner_stops"]
        c = _control(st.base.controls, "stops.lateral_clearance_m[0]")
        for v in np.linspace(200.0, 0.0, 41):  # a burst: coalesced, not 41 runs
            st.queue.put(ctl.command_for(c, v))
        f1 = st.wait_figures(after_version=f0.version, timeout_s=60)
        assert f1 is not None and f1.cause == "change"
        assert len(runs) <= 3  # the first run, maybe one started mid-burst, the last value's
        assert runs[-1].contacts["stop_1_lateral_cw"].clearance_m == 0.0
        assert st.values["stops.lateral_clearance_m[0]"] == 0.0
        assert {r["group"]: r for r in f1.rows}["liner_stops"]["load_n"] != row0["load_n"]
        # wear data only: the last run is re-analysed, not rerun
        n = len(runs)
        st.queue.put(ctl.command_for(_control(st.base.controls, "hula.temperature_k"), 700.0))
        f2 = st.wait_figures(after_version=f1.version, timeout_s=60)
        assert len(runs) == n and "re-analysed" in f2.note
        assert {r["group"]: r for r in f2.rows}["hula_top"]["depth_mm"] != \
            {r["group"]: r for r in f1.rows}["hula_top"]["depth_mm"]
        # an invalid combination is refused by the template and the values go back
        st.queue.put(ctl.command_for(_control(st.base.controls, "hula.lost_preload_n"), 900.0))
        t_end = time.time() + 30
        while time.time() < t_end and not any("not applied" in t for _, t in st.shared.notices):
            time.sleep(0.05)
        assert any("lost_preload_n" in t for _, t in st.shared.notices)
        assert st.values["hula.lost_preload_n"] == pytest.approx(_calibrated("hula.lost_preload_n"),
                                                                 rel=1e-4)
        # session commands, pin, pause/step
        st.queue.put(Command("pin", value=True))
        st.queue.put(Command("save_session", value=("saved_here", False)))
        st.queue.put(Command("pause"))
        st.queue.put(Command("step", value=3))
        t_end = time.time() + 30
        while time.time() < t_end and not (tmp_path / "sessions" / "saved_here.toml").exists():
            time.sleep(0.05)
        saved = load_session(tmp_path / "sessions" / "saved_here.toml")
        assert saved.design.contacts["stop_1_lateral_cw"].clearance_m == 0.0
        assert st.shared.baseline is not None and st.shared.paused
        if importlib.util.find_spec("combviz.record") is not None:  # recording, when present
            st.queue.put(Command("play"))
            st.queue.put(Command("speed", value="as fast as it runs"))
            st.queue.put(Command("record", value=True))
            _wait(lambda: st.shared.recording is not None)
            rrd = Path(st.shared.recording)
            time.sleep(0.5)
            st.queue.put(Command("record", value=False))
            _wait(lambda: any("recording saved" in t for _, t in st.shared.notices))
            assert rrd.parent == tmp_path / "rec" and rrd.suffix == ".rrd"
            assert rrd.stat().st_size > 10_000
        assert st.error is None
    finally:
        st.stop()
    assert not st.alive


def test_physics_core_and_pure_viewer_layers_do_not_import_viser():
    code = ("import sys; import combviz.engine.sim, combviz.wear, combviz.outputs, combviz.cli; "
            "import combviz.viewer.controls, combviz.viewer.scene, combviz.viewer.results, "
            "combviz.viewer.sessions, combviz.viewer.simthread; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('viser', 'playwright')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_serve_refuses_a_bad_session_with_one_message(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('design = "ms9e"\n[overrides]\n"stops.lateral_clearance_m" = -1\n')
    r = subprocess.run([sys.executable, "-m", "combviz.cli", "serve", str(bad), "--port", "0"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().startswith("combviz: error:") and "bad.toml" in r.stderr


# --------------------------------------------------------------------------- browser, end to end

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--enable-unsafe-swiftshader"]


def _browser_or_skip():
    why = None
    exe = shutil.which("chromium")
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        why = "the Python playwright package is not installed (pip install -e '.[test]')"
    if why is None and exe is None:
        why = "no chromium on PATH (apt-get install -y chromium chromium-driver)"
    if why is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"browser tests must run in CI: {why}")
        pytest.skip(why)
    return exe


@pytest.fixture
def served(tmp_path):
    """`combviz serve` of the MS9E baseline on a free port, as a user starts it."""
    exe = _browser_or_skip()
    # this checkout's combviz in the server (a relative PYTHONPATH would not survive cwd)
    env = {**os.environ, "PYTHONUNBUFFERED": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "combviz.cli", "serve", str(BASELINE), "--port", "0",
         "--sessions", str(tmp_path / "sessions")],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    out: list[str] = []
    found = threading.Event()

    def read() -> None:  # never block the test on the pipe
        for line in proc.stdout:
            out.append(line)
            if re.search(r"open http://127\.0\.0\.1:\d+/", line):
                found.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    if not found.wait(120):
        proc.kill()
        proc.wait(10)
        reader.join(5)
        proc.stdout.close()
        pytest.fail("combviz serve printed no URL:\n" + "".join(out))
    url = next(m.group(1) for ln in out if (m := re.search(r"open (http://127\.0\.0\.1:\d+/)", ln)))
    yield exe, url
    proc.terminate()
    try:
        proc.wait(20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(10)
    reader.join(5)
    proc.stdout.close()
    assert "Traceback" not in "".join(out), "".join(out)


ROW = "#combviz-groups tr[data-group='liner_stops']"
# the value of the field whose label reads l is v (a viser text input has no id its label's
# "for" names: the field is found in the label's row)
FIELD_IS = ("([l, v]) => { const lab = [...document.querySelectorAll('label')].find(x => "
            "x.innerText.trim() === l); const row = lab && lab.closest('.mantine-Flex-root, "
            "div:has(input)'); const e = row && row.querySelector('input'); "
            "return !!e && e.value === v; }")


# every notification the page shows, kept as it appears: a toast closes after 15 s, and on a
# loaded machine a single Playwright action (a fill) can take longer than that
WATCH_TOASTS = ("() => { window.__toasts = new Set(); const keep = () => { for (const e of "
                "document.querySelectorAll('.mantine-Notification-root')) "
                "window.__toasts.add(e.textContent); }; new MutationObserver(keep).observe("
                "document.body, {childList: true, subtree: true, characterData: true}); }")
TOASTS = "() => [...window.__toasts]"
TOAST_SAYS = "([a, b]) => [...window.__toasts].some(t => t.includes(a) && t.includes(b))"


def _field(page, label: str):
    """The input of the control labelled ``label``."""
    return page.locator(f"xpath=//label[normalize-space(.)='{label}']"
                        "/ancestor::div[.//input][1]//input")
CHANGED = ("([sel, before]) => { const r = document.querySelector(sel); "
           "return r && r.innerText !== before; }")


# with the module's other tests (its xdist group, in file order): the module-scoped `live`
# fixture keeps a Playwright running in this process from its first test to the module's end,
# and a second sync_playwright() inside it fails ("Sync API inside the asyncio loop"); this test
# comes before the `live` tests in the file
@pytest.mark.xdist_group("tests/test_viewer.py")
def test_browser_change_a_stop_clearance_and_watch_the_table(served, tmp_path):
    from PIL import Image
    from playwright.sync_api import sync_playwright

    exe, url = served
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            page.goto(url)
            other = browser.new_page(viewport={"width": 1000, "height": 700})  # a second user
            other.goto(url)
            page.wait_for_selector("#combviz-kind[data-kind='steady']", timeout=120_000)
            assert page.locator("text=Share").count() == 0  # no relay share link
            before = page.inner_text(ROW)
            load_before = page.inner_text(f"{ROW} td[data-col='load_n']")
            # the rebound (fore-aft) face: closed to 0 the liner's axial vibration touches it (a
            # lateral face at 0 changes nothing: nothing moves the top can's liner sideways)
            box = _field(page, "fore-aft clearance, stop 1 (µm)")
            assert box.input_value() == "250"
            page.set_default_timeout(90_000)  # software WebGL on a busy machine: slow actions
            box.fill("0")
            box.press("Tab")
            page.wait_for_function(CHANGED, arg=[ROW, before], timeout=120_000)
            # the second browser sees the same state; then it goes away mid-run
            other.wait_for_function(FIELD_IS, arg=["fore-aft clearance, stop 1 (µm)", "0"],
                                    timeout=60_000)
            other.close()
            page.wait_for_selector("#combviz-kind[data-kind='steady']", timeout=120_000)
            after = page.inner_text(ROW)
            load_after = page.inner_text(f"{ROW} td[data-col='load_n']")
            assert after != before
            assert load_after != load_before  # the stops' load moved
            latency = float(page.get_attribute("#combviz-latency", "data-s"))
            print(f"steady figures {latency:.2f} s after the change (server side)")
            # a misalignment: the bore offset moves the interval (read right before the change:
            # a control that does nothing must not pass on the stop change's effect)
            interval_before = page.inner_text("#combviz-interval-h")
            box = _field(page, "TP bore offset z (µm)")
            box.fill("250")
            box.press("Tab")
            page.wait_for_function(
                "b => { const e = document.querySelector('#combviz-interval-h'); const k = "
                "document.querySelector('#combviz-kind'); return e && e.innerText !== b && "
                "k.dataset.kind === 'steady'; }", arg=interval_before, timeout=120_000)
            with page.expect_download(timeout=60_000) as dl:
                page.get_by_role("button", name="Download group table (CSV)").click()
            csv_text = Path(dl.value.path()).read_text()
            assert csv_text.startswith("group,load_n,") and "liner_stops" in csv_text
            assert "inspection_interval_h" in csv_text
            time.sleep(1.0)
            shot = tmp_path / "viewer.png"
            page.screenshot(path=str(shot))
            # the design as changed, saved from the browser (its folder opened first)
            page.get_by_text("Session", exact=True).first.click()
            name = _field(page, "session name")
            name.fill("stop_and_bore")
            name.press("Tab")
            time.sleep(1.0)  # the field's value reaches the server before the click
            page.get_by_role("button", name="Save session").click()
            saved = tmp_path / "sessions" / "stop_and_bore.toml"
            _wait(saved.exists, 60)
        finally:
            browser.close()
    # the browser's table is what `combviz run` of the saved session gives (the same model from
    # the same installed state: within the steady check's 2 %)
    import csv

    from combviz.cli import main

    assert main(["run", str(saved), "--out", str(tmp_path / "run"), "--no-record",
                 "--quiet"]) == 0
    summ = json.loads((tmp_path / "run" / "summary.json").read_text())
    rows = list(csv.reader(csv_text.splitlines()))
    table = {r[0]: r for r in rows[1:] if r and r[0] in summ["groups"]}
    assert set(table) == set(summ["groups"]), (set(table), set(summ["groups"]))
    for g, r in table.items():
        want = summ["groups"][g]
        assert float(r[1]) == pytest.approx(want["mean_load_n"], rel=0.02, abs=0.5), g
        assert float(r[3]) == pytest.approx(want["mean_lv_w"], rel=0.02, abs=1e-4), g
    interval = next(float(r[1]) for r in rows if r and r[0] == "inspection_interval_h")
    assert interval == pytest.approx(summ["inspection_interval_h"], rel=0.02)
    img = np.asarray(Image.open(shot).convert("RGB"), float)
    assert img.std() > 20  # not a blank page
    h, w, _ = img.shape
    middle = img[h // 4: 3 * h // 4, int(0.4 * w): int(0.7 * w)]  # the 3D view between panels
    assert middle.std() > 10 and (np.abs(middle - middle[0, 0]).sum(axis=2) > 60).mean() > 0.02


# with the module's other tests (its xdist group, in file order): the module-scoped `live`
# fixture keeps a Playwright running in this process from its first test to the module's end,
# and a second sync_playwright() inside it fails ("Sync API inside the asyncio loop"); this test
# comes before the `live` tests in the file
@pytest.mark.xdist_group("tests/test_viewer.py")
def test_browser_hostile_typed_values_are_refused_and_the_field_restored(served):
    """What a hostile-but-fair user types into a number field: each is refused with a toast
    naming the field and what was typed, and the field shows its last good value again (a
    browser number input turned "1e309" into 1309 µm and "0x10" into 10, and left "abc",
    "nan" and "" blank)."""
    from playwright.sync_api import sync_playwright

    exe, url = served
    label = "fore-aft clearance, stop 1 (µm)"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1500, "height": 950})
            page.goto(url)
            box = _field(page, label)
            box.wait_for(timeout=120_000)
            page.set_default_timeout(90_000)  # software WebGL on a busy machine: slow actions
            # paused, the server steps nothing and the scene keeps still: a busy software-WebGL
            # page made every fill and keystroke here wait (5-56 s each on a loaded machine).
            # What a field refuses or applies is the same either way (the server checks it).
            page.get_by_role("button", name="pause").click(timeout=120_000)
            assert box.input_value() == "250"
            page.evaluate(WATCH_TOASTS)
            # the two a browser number input mangles, and the empty field (the parser's other
            # refusals, "1e300", "abc", "nan", "inf", "1,5", "3 N", "-5", are the headless
            # test_typed_text_that_is_not_a_value_is_refused: each costs ~15 s here)
            for typed, says in (("1e309", "'1e309' is beyond the largest number"),
                                ("0x10", "'0x10' is not a number in µm"),
                                ("", "the field is empty")):
                box.fill(typed)
                box.press("Tab")
                # the toasts the page kept (WATCH_TOASTS): a toast may close before fill returns
                try:
                    page.wait_for_function(TOAST_SAYS, arg=[f"{label}: {says}", "restored 250"],
                                           timeout=90_000)
                    page.wait_for_function(FIELD_IS, arg=[label, "250"], timeout=90_000)
                except Exception as exc:  # say what the page showed instead
                    texts = page.evaluate(TOASTS)
                    pytest.fail(f"typed {typed!r}: the field reads {box.input_value()!r}, "
                                f"the toasts say {texts} ({type(exc).__name__})")
            # typed key by key (the browser sends every keystroke: "0.2 m" on the way is not
            # refused), a value with its unit is what a person typed: applied, in µm
            refused = "() => [...window.__toasts].filter(t => t.includes('not accepted')).length"
            n_refused = page.evaluate(refused)
            box.select_text()  # as a person replaces a value: select it, type over it
            box.press_sequentially("0.2 mm", delay=60)
            try:
                page.wait_for_function(FIELD_IS, arg=[label, "200"], timeout=90_000)
            except Exception as exc:
                pytest.fail(f"typed '0.2 mm': the field reads {box.input_value()!r}, the toasts "
                            f"say {page.evaluate(TOASTS)} ({type(exc).__name__})")
            assert page.evaluate(refused) == n_refused, page.evaluate(TOASTS)
        finally:
            browser.close()


def test_magnified_pose_starts_from_the_installed_state():
    """With the run's installed start in the layout, a body at its start pose is shown there at
    true size, and its motion since then is magnified."""
    import dataclasses

    rot0 = sc.matrix_from_rotvec(np.array([0.3, -0.2, 0.5]))
    lay = _layout([0.5, 0.0, 0.0], rot0)
    r_s = sc.matrix_from_rotvec(np.array([2e-5, 0.0, 1e-5]))  # installed rotation
    p_s = np.array([0.5 + 1e-4, 0.0, -5e-5])  # installed (sagged) COM
    q_s = _quat_xyzw(*_axis_angle(r_s @ rot0))
    lay_s = dataclasses.replace(lay, start_com_m=np.array([np.zeros(3), p_s]),
                                start_quat=np.array([[0.0, 0.0, 0.0, 1.0], q_s]))
    bodies = np.zeros((2, 13))
    bodies[1, :3], bodies[1, 3:7] = p_s, q_s
    pos, _, rots = sc.magnified_poses(lay_s, bodies, 1000.0)
    assert pos[1] == pytest.approx(p_s, abs=1e-12) and rots[1] == pytest.approx(r_s, abs=1e-9)
    r_v = sc.matrix_from_rotvec(np.array([0.0, 1e-6, 0.0]))  # vibration since the start
    bodies[1, :3] = p_s + 1e-6
    bodies[1, 3:7] = _quat_xyzw(*_axis_angle(r_v @ r_s @ rot0))
    pos, _, rots = sc.magnified_poses(lay_s, bodies, 1000.0)
    assert pos[1] - p_s == pytest.approx(np.full(3, 1e-3), rel=1e-9)
    assert sc.rotvec_from_matrix(rots[1] @ r_s.T) == pytest.approx([0.0, 1e-3, 0.0], abs=1e-9)


# --------------------------------------------------------------------------- issue 13: units,
# camera, guides, arrows, picking (pure), then one in-process server driven by Chromium

def test_unit_switch_converts_controls_both_ways(ms9e):
    from combviz.viewer import unitsys as us

    _, _, controls = ms9e
    c = _control(controls, "stops.fore_aft_clearance_m[0]")
    shown = us.control_in(c, us.US)
    assert shown.label == "fore-aft clearance, stop 1 (in)" and shown.unit == "in"
    assert us.display_text(c, shown, 250.0) == "0.0098425"  # 250 µm / 25,400 µm per inch
    assert us.parse_typed(c, shown, "0.01") == pytest.approx(254.0, rel=1e-12)
    assert us.parse_typed(c, shown, "0.25 mm") == pytest.approx(250.0, rel=1e-12)
    assert us.parse_typed(c, shown, f"{shown.max}") == c.max  # the range's end stays in range
    with pytest.raises(ctl.ControlError, match=r"\(in\).*above the maximum 0.3937"):
        us.parse_typed(c, shown, "0.5")
    t = _control(controls, "hula.temperature_k")
    ts = us.control_in(t, us.US)
    assert ts.unit == "°F" and us.parse_typed(t, ts, "212") == pytest.approx(100.0)
    assert us.display_text(t, ts, 100.0) == "212"
    k = _control(controls, "hula.strip_thickness_m")  # mm -> in
    ks = us.control_in(k, us.US)
    assert us.to_system(k, ks, 1.0) == pytest.approx(1 / 25.4, rel=1e-9)
    assert us.control_in(c, us.SI) is c  # SI: the control as it is


def test_group_table_in_us_units():
    from combviz.viewer import unitsys as us

    rows = rs.group_rows(_summary())
    si = rs.table_html(rows, service_hours=8000)
    usc = rs.table_html(rows, service_hours=8000, system=us.US)
    assert "L (N)" in si and "L (lbf)" in usc and "depth at 8,000 service hours (in)" in usc
    r = rows[0]
    cells = re.findall(r"data-col='load_n'[^>]*>([^<]+)<", usc)
    assert float(cells[0]) == pytest.approx(r["load_n"] / 4.4482216152605, abs=0.006)
    v = re.findall(r"data-col='v_mm_s'[^>]*>([^<]+)<", usc)
    assert float(v[0]) == pytest.approx(r["v_mm_s"] / 25.4, abs=6e-6)
    iv = rs.interval_html(_summary(), system=us.US)
    assert " in)" in iv and " mm)" not in iv


def test_fit_camera_frames_the_bounding_box():
    rng = np.random.default_rng(3)
    pts = rng.uniform([-0.2, -0.4, -0.3], [1.9, 0.4, 0.3], (400, 3))
    for fov, aspect in ((1.309, 1.0), (0.8, 0.55), (1.0, 2.2)):
        pos, look = sc.fit_camera(pts, direction=[-0.12, -0.9, 0.4], fov_y_rad=fov,
                                  aspect=aspect, margin=1.08)
        assert look == pytest.approx(0.5 * (pts.min(0) + pts.max(0)))
        xy = sc.project(pts, position=pos, look_at=look, fov_y_rad=fov, aspect=aspect)
        assert np.isfinite(xy).all()
        # every point inside, the farthest at 1 / margin: framed, not a third of the view
        assert np.abs(xy).max() == pytest.approx(1 / 1.08, rel=1e-6)


def test_label_anchor_runs_towards_the_middle():
    kw = {"position": [0.0, -3.0, 0.0], "look_at": [0.0, 0.0, 0.0], "fov_y_rad": 1.0,
          "aspect": 1.5}
    assert sc.label_anchor([-1.2, 0.0, 0.0], **kw).endswith("left")
    assert sc.label_anchor([1.2, 0.0, 0.0], **kw).endswith("right")
    assert sc.label_anchor([0.0, 0.0, 0.0], **kw) == "bottom-center"


def test_arrow_scale_draws_the_largest_steady_load_at_the_stated_fraction():
    lay = _layout([0.5, 0.0, 0.0])
    summ = {"contacts": {"c1": {"mean_load_n": 1137.0}, "c2": {"mean_load_n": 150.0},
                         "c3": {"mean_load_n": None}}}
    name, load = sc.largest_steady_load(summ)
    assert (name, load) == ("c1", 1137.0)
    size = 2.1
    scale = sc.arrow_scale_m_per_n(load, size)
    from combviz.engine.kernel import CO_FN, CO_N, CO_PA, NCO

    co = np.zeros((1, NCO))
    co[0, CO_FN], co[0, CO_N:CO_N + 3], co[0, CO_PA:CO_PA + 3] = 1137.0, [0, 0, 1], [0.5, 0, 0]
    pos, _, rots = sc.magnified_poses(lay, np.array([[0.0] * 13, [0.5, 0, 0, 0, 0, 0, 1,
                                                                  0, 0, 0, 0, 0, 0]]), 1.0)
    arrows, _ = sc.contact_arrows(lay, co, pos, rots, scale_m_per_n=scale)
    length = np.linalg.norm(arrows[0, 1] - arrows[0, 0])
    assert length == pytest.approx(sc.ARROW_FRACTION * size, rel=1e-12)
    assert 0.1 <= sc.ARROW_FRACTION <= 0.3  # visible, not across the assembly


def test_scale_bar_is_a_round_length():
    from combviz.viewer import unitsys as us

    assert us.nice_length_m(2.1) == pytest.approx(0.5)  # 20 % of 2.1 m -> 500 mm
    assert us.nice_length_m(0.6) == pytest.approx(0.1)
    assert us.nice_length_m(2.1, system=us.US) == pytest.approx(20 * 0.0254)
    segs = sc.scale_bar([0, -1, -1], [2, 1, 1], 0.5)
    assert np.linalg.norm(segs[0, 1] - segs[0, 0]) == pytest.approx(0.5)
    assert segs[0, 0, 2] < -1  # under the assembly


def test_click_picks_the_parts_contacts_or_its_body(ms9e):
    from combviz.viewer import picking as pk

    names = ("finger_01", "finger_10", "stop_1_aft_face", "stop_1_fwd_face", "stop_10_x",
             "collar_fwd", "collar_aft", "outer_seal_tp_1")
    assert pk.pick_for_part("finger_10", "liner", names).contacts == ("finger_10",)
    assert pk.pick_for_part("stop_1_bracket", "liner", names).contacts == (
        "stop_1_aft_face", "stop_1_fwd_face")
    assert pk.pick_for_part("fuel_nozzle", "ground", names).contacts == ("collar_fwd",
                                                                          "collar_aft")
    assert pk.pick_for_part("outer_seal", "outer_seal", names).contacts == ("outer_seal_tp_1",)
    assert pk.pick_for_part("liner", "liner", names) == pk.Pick("body", "liner")
    summ = {"settings": {"service_hours": 8000},
            "contacts": {"finger_10": {"group": "hula_side", "mean_load_n": 135.6,
                                       "mean_rubbing_velocity_m_s": 0.953e-3,
                                       "mean_lv_w": 0.1292, "wear_depth_mm": 1.3339,
                                       "hours_to_limit": 20198.0, "body_a": "liner",
                                       "body_b": "tp"}}}
    html = pk.contacts_html(pk.pick_for_part("finger_10", "liner", names), summ)
    assert re.findall(r"data-col='load_n'>([^<]+)<", html) == ["135.6"]
    assert re.findall(r"data-col='hours_to_limit'>([^<]+)<", html) == ["20,198"]
    sess, _, _ = ms9e
    info = pk.body_info(sess.design)
    body = pk.body_html(pk.Pick("body", "liner"), info, summ)
    assert f"{sess.design.bodies['liner'].mass_kg:.4g} kg" in body and "finger_10" in body


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """An in-process `combviz serve` of a short MS9E session and one Chromium page on it (the
    server's state is read directly: cameras, values, the scene's click handlers)."""
    exe = _browser_or_skip()
    from playwright.sync_api import sync_playwright

    from combviz.viewer.app import serve

    tmp = tmp_path_factory.mktemp("live")
    app, sim = serve(_short_session(tmp), port=0, sessions_dir=tmp / "sessions",
                     record_dir=tmp / "rec", block=False)
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
    try:
        page = browser.new_page(viewport={"width": 1500, "height": 900})
        page.goto(app.url)
        page.wait_for_selector("#combviz-kind[data-kind='steady']", timeout=120_000)
        yield app, sim, page
    finally:
        browser.close()
        pw.stop()
        app.stop()
        sim.stop()
    assert sim.error is None, sim.error


def _client(app):
    _wait(lambda: len(app.server.get_clients()) > 0, 30)
    return next(iter(app.server.get_clients().values()))


def _framing(app, client) -> float:
    """The largest |screen coordinate| of the assembly's vertices in the client's view."""
    cam = client.camera
    xy = sc.project(app._points, position=np.array(cam.position), look_at=np.array(cam.look_at),
                    fov_y_rad=cam.fov, aspect=cam.aspect)
    return float(np.nanmax(np.abs(xy))) if np.isfinite(xy).all() else math.inf


def test_browser_camera_frames_the_assembly_and_fit_view_restores_it(live):
    from combviz.viewer.app import FIT_MARGIN

    app, _, page = live
    client = _client(app)
    _wait(lambda: client.client_id in app._fitted, 30)
    _wait(lambda: abs(_framing(app, client) - 1 / FIT_MARGIN) < 0.02, 30)
    # the user orbits far away; Fit view frames it again
    look = np.array(client.camera.look_at)
    client.camera.position = tuple(look + [0.0, -30.0, 5.0])
    client.camera.look_at = tuple(look)
    _wait(lambda: _framing(app, client) < 0.2, 30)
    _press(page, "Fit view")
    _wait(lambda: abs(_framing(app, client) - 1 / FIT_MARGIN) < 0.02, 30)
    assert page.locator("text=100 mm").count() + page.locator("text=500 mm").count() >= 1 or \
        "mm (" in app._scale_bar[1]


def test_browser_unit_switch_converts_fields_and_table(live):
    app, sim, page = live
    label_si, label_us = "fore-aft clearance, stop 1 (µm)", "fore-aft clearance, stop 1 (in)"
    page.wait_for_function(FIELD_IS, arg=[label_si, "250"], timeout=30_000)
    text_si = page.inner_text(f"{ROW} td[data-col='load_n']").split()[0]
    _select(page, "units", "US customary")
    page.wait_for_function(FIELD_IS, arg=[label_us, "0.0098425"], timeout=30_000)
    page.wait_for_selector("#combviz-groups th:has-text('L (lbf)')", timeout=30_000)
    text_us = page.inner_text(f"{ROW} td[data-col='load_n']").split()[0]

    def half_digit(t: str) -> float:  # half a unit in the last digit the table shows
        return 0.5 * 10.0 ** -(len(t.split(".")[1]) if "." in t else 0)

    # the same load in both units, to the rounding of the two displayed figures
    assert float(text_us) == pytest.approx(float(text_si) / 4.4482216152605,
                                           abs=half_digit(text_us) + half_digit(text_si) / 4.448 + 1e-9)
    assert " in" in page.inner_text("#combviz-arrows")
    # typed in inches, applied in µm
    v0 = sim.shared.figures_version
    box = _field(page, label_us)
    box.fill("0.004")
    box.press("Tab")
    _wait(lambda: sim.values["stops.fore_aft_clearance_m[0]"] == pytest.approx(101.6), 30)
    _wait(lambda: sim.shared.figures_version > v0 and sim.shared.figures.kind == "steady", 60)
    _select(page, "units", "SI")
    page.wait_for_function(FIELD_IS, arg=[label_si, "101.6"], timeout=30_000)


def _select(page, label: str, option: str) -> None:
    """Choose ``option`` in the viser dropdown labelled ``label`` (forced clicks: software
    WebGL on a busy machine draws a frame a second, and the actionability checks wait on
    frames)."""
    box = page.get_by_role("combobox", name=label)
    box.click(force=True, timeout=60_000)
    page.get_by_role("option", name=option).click(force=True, timeout=60_000)


def _press(page, name: str) -> None:
    page.get_by_role("button", name=name).click(force=True, timeout=60_000)


PROGRESS_STATES = """() => { window.__progress = []; const seen = () => {
  const e = document.querySelector('#combviz-progress');
  if (e) { const s = e.dataset.state + ':' + (e.dataset.frac || '');
           if (window.__progress[window.__progress.length - 1] !== s) window.__progress.push(s); } };
  new MutationObserver(seen).observe(document.body, {subtree: true, childList: true,
                                                     attributes: true}); seen(); }"""


def test_browser_progress_shows_while_a_change_runs_and_completes(live):
    app, sim, page = live
    page.wait_for_selector("#combviz-progress[data-state='done']", timeout=60_000)
    page.evaluate(PROGRESS_STATES)
    # a run of a few seconds, as a full design's is (the short session's takes a fraction of
    # one, less than a frame of software WebGL on a busy machine)
    on_sample = sim._on_sample
    sim._on_sample = lambda s, k: (time.sleep(0.02), on_sample(s, k))[1]
    try:
        box = _field(page, "TP bore offset z (µm)")
        box.fill(str(float(sim.values["misalignment.tp_bore_offset_m[1]"]) + 40))
        box.press("Tab")
        page.wait_for_function("() => window.__progress.some(s => s.startsWith('running'))",
                               timeout=60_000)
        page.wait_for_function("() => window.__progress[window.__progress.length - 1]"
                               ".startsWith('done')", timeout=120_000)
    finally:
        sim._on_sample = on_sample
    states = page.evaluate("() => window.__progress")
    running = [float(s.split(":")[1]) for s in states if s.startswith("running")]
    assert all(0.0 <= f < 1.0 for f in running) and running == sorted(running), states
    assert "run finished" in page.inner_text("#combviz-progress")
    took = float(page.get_attribute("#combviz-progress", "data-wall-s"))
    assert 0 < took < 60


def test_browser_click_a_body_or_contact_shows_its_figures(live):
    from viser._scene_handles import SceneNodePointerEvent

    app, sim, page = live
    client = _client(app)
    summ = sim.shared.figures.summary
    # a real click on the liner's shell, in the middle of its projection on the canvas
    _press(page, "Fit view")
    _wait(lambda: abs(_framing(app, client) - 0.926) < 0.02, 30)
    cam = client.camera
    part = next(p for p in sim.shared.parts if p.name == "liner")
    layout = sim.shared.layout
    centre = layout.com0_m[layout.slot("liner")] + part.vertices.mean(0)
    top = centre + [0.0, 0.0, 0.7 * np.ptp(part.vertices[:, 2]) / 2]  # on the shell, not the axis
    x, y = sc.project(top[None], position=np.array(cam.position), look_at=np.array(cam.look_at),
                      fov_y_rad=cam.fov, aspect=cam.aspect)[0]
    canvas = page.locator("canvas").first.bounding_box()
    page.mouse.click(canvas["x"] + (x + 1) / 2 * canvas["width"],
                     canvas["y"] + (1 - y) / 2 * canvas["height"])
    page.wait_for_selector("#combviz-pick-body[data-body='liner']", timeout=30_000)
    mass = sim.design.bodies["liner"].mass_kg
    assert f"{mass:.4g} kg" in page.inner_text("#combviz-pick")
    # a finger, clicked the way viser calls the handler
    handle = next(h for h in app._part_handles if h.name.endswith("/finger_10"))
    ev = SceneNodePointerEvent(client=client, client_id=client.client_id, event="click",
                               target=handle, ray_origin=(0.0, 0.0, 0.0),
                               ray_direction=(0.0, 0.0, 1.0), screen_pos=(0.5, 0.5),
                               instance_index=None, modifier=None)
    for entry in handle._impl.click_cb:
        entry.callback(ev)
    page.wait_for_selector("#combviz-pick-contacts tr[data-contact='finger_10']", timeout=30_000)
    row = summ["contacts"]["finger_10"]
    cell = page.inner_text("#combviz-pick-contacts tr[data-contact='finger_10'] "
                           "td[data-col='load_n']")
    assert cell == rs.fmt(row["mean_load_n"], "load_n")
    v = page.inner_text("#combviz-pick-contacts tr[data-contact='finger_10'] td[data-col='v_mm_s']")
    assert v == rs.fmt(1e3 * row["mean_rubbing_velocity_m_s"], "v_mm_s")
    h = page.inner_text("#combviz-pick-contacts tr[data-contact='finger_10'] "
                        "td[data-col='hours_to_limit']")
    assert h == rs.fmt(row["hours_to_limit"], "hours_to_limit")


def test_browser_force_arrows_state_their_scale(live):
    app, sim, page = live
    note = page.locator("#combviz-arrows")
    size = float(note.get_attribute("data-size-m"))
    m_per_n = float(note.get_attribute("data-m-per-n"))
    _, load = sc.largest_steady_load(sim.shared.figures.summary)
    assert float(note.get_attribute("data-max-n")) == pytest.approx(load, rel=1e-5)
    assert load * m_per_n == pytest.approx(sc.ARROW_FRACTION * size, rel=1e-4)
    assert f"{100 * sc.ARROW_FRACTION:.0f} % of the assembly" in note.inner_text()
    # the arrows drawn in the scene use that scale
    assert app._arrows is not None and app._arrow_key[1] == pytest.approx(m_per_n, rel=1e-5)


def test_charts_follow_the_unit_switch():
    """The load and velocity charts convert with the unit switch (1 lbf = 4.4482216152605 N,
    1 in = 25.4 mm exactly: answers the code did not produce); their caption reads in the
    system shown and keeps the SI values as data attributes."""
    from combviz.viewer import unitsys as us
    from combviz.viewer.app import chart_caption, chart_units

    lf, vf, lt, vt = chart_units(us.US)
    assert lf == pytest.approx(1 / 4.4482216152605, rel=1e-12)
    assert vf == pytest.approx(1 / 25.4, rel=1e-12)
    assert "(lbf)" in lt and "(in/s)" in vt
    assert chart_units(us.SI) == (1.0, 1.0, "load (N)", vt.replace("(in/s)", "(mm/s)"))
    x = np.linspace(-40.0, 0.0, 5)
    cap = chart_caption(("group", "hula_top"), x, np.full(5, 444.82216152605), np.full(5, 25.4),
                        system=us.US)
    assert "L = 100 lbf" in cap and "V = 1 in/s" in cap
    assert "data-load-n='444.822162'" in cap and "data-v-mm-s='25.4'" in cap
    si = chart_caption(("group", "hula_top"), x, np.full(5, 444.82216152605), np.full(5, 25.4))
    assert "L = 444.8 N" in si and "V = 25.4 mm/s" in si
