"""Wear maps shaped like the parts (combviz.wear.partmaps, combviz.report.wearmaps) and the wear
colour scale (combviz.colormap).

The expected numbers come from the geometry, solved here independently of the code: a sphere of
radius R cut by a plane to depth h leaves a flat land of radius sqrt(2 R h - h^2), its depth at
r from the centre h - (R - sqrt(R^2 - r^2)), its volume pi h^2 (R - h/3); swept along a path of
length S the cap adds S x its section R^2 acos((R - h)/R) - (R - h) sqrt(2 R h - h^2).
"""

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import brentq

from combviz import colormap
from combviz.engine import kernel as K
from combviz.engine.sim import Results, simulate
from combviz.engine.world import matrix_to_quat, principal_frame
from combviz.design.load import load_design_dict, load_session

REPO = Path(__file__).resolve().parents[1]
IN = 0.0254
T = np.arange(0.0, 0.04, 1.0 / 175.0 / 40.0)  # 7 cycles at 175 Hz, 40 samples per cycle
R_CROWN = 0.03
WIDTH, PITCH, LENGTH = 0.020, 0.022, 0.040


# --------------------------------------------------------------------------- synthetic parts


def _design(crown_map_body="a", part_size=None):
    """One crowned finger and one footprint pad, each on its own map, with wear_parts."""
    def contact(junction, component, origin, size, cells):
        return {
            "type": "sphere_plane", "body_a": "liner", "body_b": "ground", "junction": junction,
            "group": junction,
            "a": {"center_m": [0.5, 0.0, 0.1], "radius_m": 0.005},
            "b": {"point_m": [0.5, 0.0, 0.095], "normal": [0.0, 0.0, 1.0]},
            "normal": {"law": "linear", "stiffness_n_per_m": 1e6},
            "wear": {"law": "archard", "k": 5e-4, "hardness_pa": 7.8e8, "side": "a",
                     "component": component,
                     "map": {"body": crown_map_body, "origin_m": origin, "u_axis": [0, 1, 0],
                             "v_axis": [1, 0, 0], "size_m": size, "cells": cells}},
        }
    raw = {
        "bodies": {"liner": {"mass_kg": 20.0, "com_m": [0.4, 0.0, 0.0],
                             "inertia_kg_m2": {"xx": 0.6, "yy": 4.5, "zz": 4.6}}},
        "contacts": {
            "finger": contact("finger", "crown", [0.5, 0.0, 0.095], [PITCH, LENGTH], [111, 201]),
            "pad": contact("pad", "pad", [0.5, 0.0, 0.095], [0.03, 0.03], [61, 61]),
        },
        "components": {
            "crown": {"limit_m": R_CROWN - math.sqrt(R_CROWN**2 - WIDTH**2 / 4),
                      "crown_radius_m": R_CROWN},
            "pad": {"limit_m": 1e-3, "footprint_area_m2": 0.02 * 0.01,
                    **({"part_size_m": part_size} if part_size else {})},
        },
        "loads": {"F": {"body": "liner", "direction": [1.0, 0.0, 0.0],
                        "harmonics": [{"amplitude": 1.0, "frequency_hz": 175.0}]}},
        "run": {"duration_s": 0.05, "dt_s": 1e-4, "service_hours": 8000.0},
        "meta": {"wear_parts": {
            "crown": {"kind": "crown", "count": 1, "pitch_m": PITCH, "width_m": WIDTH,
                      "slot_m": PITCH - WIDTH, "length_m": LENGTH, "crown_radius_m": R_CROWN,
                      "crown_height_m": 0.008, "thickness_m": None, "bore_radius_m": 0.2,
                      "limit_m": None, "angles_deg": {"finger": 0.0}},
            "pad": {"kind": "footprint", "footprint_u_m": 0.02, "footprint_v_m": 0.01},
        }},
    }
    return load_design_dict(raw, file=Path("parts"))


def _results(design, *, load_n, speed_m_s, path_m, direction=(0.0, 1.0, 0.0)):
    """Results with the sampled series given: both contacts at ``load_n`` rubbing harmonically
    along ``direction`` with mean speed ``speed_m_s``, the contact point moving along it by
    ``path_m`` peak to peak (on the map's surface)."""
    ns, nc = len(T), 2
    d = np.asarray(direction, float)
    w = 2 * math.pi * 175.0
    amp = speed_m_s * math.pi / 2  # mean |A sin| = 2A/pi
    vel = amp * np.sin(w * T)[:, None] * d[None, :]
    pos = np.array([0.5, 0.0, 0.095]) + 0.5 * path_m * np.sin(w * T)[:, None] * d[None, :]
    nb = len(design.bodies) + 1
    bodies = np.zeros((ns, nb, 13))
    bodies[:, 0, 6] = 1.0
    for k, b in enumerate(design.bodies.values()):
        _, rot0 = principal_frame(b.inertia_tensor_assembly())
        bodies[:, k + 1, :3] = b.com_m
        bodies[:, k + 1, 3:7] = matrix_to_quat(rot0)
    co = np.zeros((ns, nc, K.NCO))
    co[:, :, K.CO_FN] = load_n
    for c in range(nc):
        co[:, c, K.CO_V:K.CO_V + 3] = vel
        co[:, c, K.CO_S:K.CO_S + 3] = vel
        co[:, c, K.CO_PA:K.CO_PA + 3] = pos
        co[:, c, K.CO_PB:K.CO_PB + 3] = pos
    acc = np.zeros((nc, K.NAC))
    speed = np.linalg.norm(co[:, :, K.CO_V:K.CO_V + 3], axis=2)
    acc[:, K.AC_N] = ns
    acc[:, K.AC_FN] = co[:, :, K.CO_FN].sum(0)
    acc[:, K.AC_V] = speed.sum(0)
    acc[:, K.AC_S] = speed.sum(0)
    acc[:, K.AC_FNV] = (co[:, :, K.CO_FN] * speed).sum(0)
    acc[:, K.AC_FNS] = (co[:, :, K.CO_FN] * speed).sum(0)
    dt = float(T[1] - T[0])
    return Results(design=design, run=design.run, dt_s=dt, body_names=list(design.bodies),
                   contact_names=list(design.contacts),
                   contact_groups=[c.group for c in design.contacts.values()], load_names=[],
                   accel_names=[], t_s=T, bodies=bodies, contacts=co,
                   accel_m_s2=np.zeros((ns, 0)), loads=np.zeros((ns, 0)), acc=acc,
                   cycles=np.zeros((1, nc, 3)), window_start_s=float(T[0]),
                   t_end_s=float(T[-1] + dt), cycle_s=1 / 175.0, steps=ns, wall_s=1.0)


def _archard_volume(row) -> float:
    """K L V t / (3 H) from the row's own mean L*V (m^3)."""
    return 5e-4 * row["mean_lv_w"] / (3 * 7.8e8) * 8000.0 * 3600.0


def _cap_h(volume, radius, stroke=0.0):
    """The cut depth whose (swept) cap holds the volume, solved here."""
    def vol(h):
        seg = radius**2 * math.acos((radius - h) / radius) - (radius - h) * math.sqrt(
            2 * radius * h - h * h)
        return math.pi * h * h * (radius - h / 3) + stroke * seg
    return brentq(lambda h: vol(h) - volume, 1e-15, radius, xtol=1e-16, rtol=1e-14)


def _analysed(path_m=0.0, **kw):
    from combviz.wear import analyse

    d = _design(**kw)
    return analyse(_results(d, load_n=10.0, speed_m_s=2e-3, path_m=path_m))


def test_worn_crown_is_a_crown_cut_by_a_plane():
    """No sweep: the map is the closed-form cap; the surface after wear is flat where worn."""
    w = _analysed(path_m=0.0)
    m = w.maps["finger"]
    p = m["part"]
    vol = _archard_volume(w.contact("finger"))
    assert w.contact("finger")["wear_volume_mm3"] * 1e-9 == pytest.approx(vol, rel=1e-9)
    h = _cap_h(vol, R_CROWN)
    assert 0.2e-3 < h < 2e-3  # a visible scar, inside the finger
    uu, vv = np.meshgrid(m["u_m"], m["v_m"], indexing="ij")
    r = np.hypot(uu - p["centre_uv_m"][0], vv - p["centre_uv_m"][1])
    crown = -(R_CROWN - np.sqrt(R_CROWN**2 - r**2))  # unworn height below the top
    want = np.clip(h + crown, 0.0, None)
    np.testing.assert_allclose(m["depth_m"], want, rtol=0, atol=1e-9 * h)
    worn = m["depth_m"] > 0
    after = crown - m["depth_m"]
    assert np.ptp(after[worn]) < 1e-12  # flat: one plane at -h
    assert after[worn].mean() == pytest.approx(-h, rel=1e-9)
    assert m["max_depth_m"] == pytest.approx(w.junctions["finger"]["wear_depth_mm"] * 1e-3,
                                             rel=1e-6)  # = the table's cap height
    assert p["land_radius_m"] == pytest.approx(math.sqrt(2 * R_CROWN * h - h * h), rel=1e-9)
    # the grid holds the worn volume (to its cells)
    cell = (m["size_m"][0] / m["cells"][0]) * (m["size_m"][1] / m["cells"][1])
    assert m["depth_m"].sum() * cell == pytest.approx(vol, rel=2e-3)


def test_scar_length_is_the_patch_plus_the_stroke():
    """The contact moving 6 mm (peak to peak) over the finger along u: the land swept along it,
    its length 2 rho + S, its width 2 rho, with h from the swept cap's volume."""
    stroke = 6e-3
    w = _analysed(path_m=stroke)
    m = w.maps["finger"]
    p = m["part"]
    vol = _archard_volume(w.contact("finger"))
    s_sampled = float(np.ptp(0.5 * stroke * np.sin(2 * math.pi * 175.0 * T)))
    h = _cap_h(vol, R_CROWN, s_sampled)
    rho = math.sqrt(2 * R_CROWN * h - h * h)
    assert p["path_stroke_m"] == pytest.approx(s_sampled, rel=1e-9)
    assert p["scar_length_m"] == pytest.approx(2 * rho + s_sampled, rel=1e-9)
    assert p["scar_width_m"] == pytest.approx(2 * rho, rel=1e-9)
    assert abs(p["path_direction_uv"][0]) == pytest.approx(1.0, abs=1e-9)  # along u
    assert p["rubbing"] == "along around the ring"
    # measured on the grid: the worn cells along u through the centre, across along v
    du = m["size_m"][0] / m["cells"][0]
    dv = m["size_m"][1] / m["cells"][1]
    j0 = int(np.argmin(np.abs(np.asarray(m["v_m"]) - p["centre_uv_m"][1])))
    i0 = int(np.argmin(np.abs(np.asarray(m["u_m"]) - p["centre_uv_m"][0])))
    along = (m["depth_m"][:, j0] > 0).sum() * du
    across = (m["depth_m"][i0, :] > 0).sum() * dv
    assert along == pytest.approx(2 * rho + s_sampled, abs=2 * du)
    assert across == pytest.approx(2 * rho, abs=2 * dv)
    cell = du * dv
    assert m["depth_m"].sum() * cell == pytest.approx(vol, rel=3e-3)
    assert m["max_depth_m"] == pytest.approx(h, rel=1e-9)  # shallower than the unswept cap
    assert h < w.junctions["finger"]["wear_depth_mm"] * 1e-3


def test_footprint_map_is_the_table_depth_and_a_part_too_thin_is_an_error():
    w = _analysed()
    m = w.maps["pad"]
    j = w.junctions["pad"]
    assert m["part"]["kind"] == "footprint"
    assert m["max_depth_m"] == pytest.approx(j["wear_depth_mm"] * 1e-3, rel=1e-12)
    cell = (m["size_m"][0] / m["cells"][0]) * (m["size_m"][1] / m["cells"][1])
    assert m["depth_m"].sum() * cell == pytest.approx(j["wear_volume_mm3"] * 1e-9, rel=1e-9)
    assert not m["part"]["errors"]
    # a 0.1 mm part worn ~deeper: worn through; the map clips at the part (issue 21 item 6),
    # and says so in the map, the run's warnings and the report
    thin = _analysed(part_size=1e-4)
    assert thin.maps["pad"]["max_depth_m"] == pytest.approx(1e-4, rel=1e-12)
    assert thin.maps["pad"]["part"]["raw_peak_depth_m"] > 1e-4
    assert thin.junctions["pad"]["worn_through"] is True
    assert thin.junctions["pad"]["wear_depth_mm"] == pytest.approx(0.1, rel=1e-12)
    errs = thin.maps["pad"]["part"]["errors"]
    assert errs and "worn through the part's thickness" in errs[0]
    assert "worn through at" in errs[0] and "clipped at the part" in errs[0]
    assert any(x.startswith("error: wear map pad") for x in thin.warnings)
    from combviz.report.report import _part_maps_lines

    text = "\n".join(_part_maps_lines(thin.maps, {}))
    assert "Wear-map errors" in text and "worn through the part's thickness" in text


# --------------------------------------------------------------------------- the MS9E


@pytest.fixture(scope="module")
def ms9e():
    """A short MS9E baseline run and its wear (the maps' shapes do not need a steady run)."""
    from combviz.wear import analyse

    ls = load_session(REPO / "sessions" / "ms9e_baseline.toml")
    run = ls.design.run.model_copy(update={"duration_s": 0.08, "stop_when_steady": False,
                                           "steady_window_s": 0.03})
    res = simulate(ls.design, run=run)
    return ls, res, analyse(res)


def _raw_ms9e():
    return tomllib.loads((REPO / "assets" / "designs" / "ms9e.toml").read_text())


def test_finger_outline_is_the_designs_finger(ms9e):
    ls, _, w = ms9e
    h = _raw_ms9e()["hula"]
    s = h["finger_height_m"] + h["sphere_radius_m"]
    pitch = 2 * math.pi * (14 * IN / 2 + s) / h["fingers"]  # the finger as its limit reads it
    width = pitch - h["slot_width_m"]
    length = 2 * IN
    spec = ls.design.meta["wear_parts"]["hula_finger"]
    assert spec["width_m"] == pytest.approx(width, rel=1e-12)
    m = w.maps["finger_01"]
    p = m["part"]
    assert p["finger_width_m"] == pytest.approx(width, rel=1e-12)
    assert p["finger_length_m"] == pytest.approx(length, rel=1e-12)
    assert m["size_m"] == pytest.approx([pitch, length], rel=1e-12)  # the finger and its slots
    # the limit drawn as it reads: the land at the limit depth spans exactly the finger's width
    lim, crown = ls.design.components["hula_finger"].limit_m, p["crown_radius_m"]
    assert 2 * math.sqrt(2 * crown * lim - lim**2) == pytest.approx(width, rel=1e-9)
    assert p["limit_reached"] == (p["scar_u_extent_m"] >= width)
    # the figure draws that outline
    from matplotlib.patches import Rectangle

    from combviz.report.wearmaps import finger_map

    fig = finger_map(m)
    outlines = [a for a in fig.axes[0].patches
                if isinstance(a, Rectangle) and not a.get_fill()]
    assert any(abs(r.get_width() - 1e3 * width) < 1e-9 and
               abs(r.get_height() - 1e3 * length) < 1e-9 for r in outlines)


def test_ring_map_has_44_fingers_at_their_design_angles(ms9e):
    ls, _, w = ms9e
    d = ls.design
    crowns = {k: m for k, m in w.maps.items() if (m.get("part") or {}).get("kind") == "crown"}
    assert len(crowns) == 44
    for k, m in crowns.items():
        c = np.asarray(d.contacts[k].a.center_m)
        phi = math.degrees(math.atan2(-c[1], c[2])) % 360.0  # from +z, clockwise downstream
        assert m["part"]["angle_deg"] == pytest.approx(phi, abs=1e-9)
        assert m["part"]["angle_deg"] == pytest.approx(360.0 * (int(k[-2:]) - 1) / 44, abs=1e-9)
    from matplotlib.patches import Rectangle

    from combviz.report.wearmaps import ring_map

    fig = ring_map(w.maps, groups={r["contact"]: r["group"] for r in w.contacts})
    outlines = [r for ax in fig.axes[:2] for r in ax.patches
                if isinstance(r, Rectangle) and not r.get_fill()]
    assert len(outlines) == 44
    centres = sorted(r.get_x() + 0.5 * r.get_width() for r in outlines)
    assert centres == pytest.approx([360.0 * k / 44 for k in range(44)], abs=1e-9)


def test_stop_and_seal_maps_exist_and_hold_their_table_volume(ms9e):
    """Issue 22: the maps are deposits where the contacts were (their peak a local depth); the
    table keeps V / A (``uniform_depth_m``) and each map holds its junction's worn volume."""
    _, _, w = ms9e
    stops = [f"stop_{i}_block" for i in (1, 2, 3)]
    seals = [f"{s}_seal_{f}_face" for s in ("inner", "outer") for f in ("tp", "nozzle")]
    for key in stops + seals:
        m = w.maps[key]
        jn = m["part"]["junction"]
        table = w.junctions[jn]["wear_depth_mm"] * 1e-3
        # the MS9E's stops stay stuck (no slip, no Archard wear): their maps are flat at 0
        assert table > 0 or (key in stops and table == 0.0), key
        assert m["part"]["uniform_depth_m"] == pytest.approx(table, rel=1e-12, abs=0.0), key
        cell = (m["size_m"][0] / m["cells"][0]) * (m["size_m"][1] / m["cells"][1])
        assert m["depth_m"].sum() * cell == pytest.approx(
            w.junctions[jn]["wear_volume_mm3"] * 1e-9, rel=1e-9, abs=1e-18), key
    for g, keys in (("liner_stops", stops), ("floating_seal", seals)):
        assert max(w.maps[k]["part"]["uniform_depth_m"] for k in keys) == pytest.approx(
            w.groups[g]["max_wear_depth_mm"] * 1e-3, rel=1e-12)  # the table's "worst" column
    assert all(w.maps[k]["body"] == "ground" for k in stops)  # on the block


def test_nozzle_table_and_map_agree(ms9e):
    """Issue 13 item 4: one nozzle map for the junction at the table's depth (the study's
    reading: the junction's volume over the 12.7 x 101.6 mm footprint)."""
    _, _, w = ms9e
    nozzle = [k for k, m in w.maps.items() if (m.get("part") or {}).get("component") == "nozzle"]
    assert nozzle == ["nozzle_tip"]
    m = w.maps["nozzle_tip"]
    g = w.groups["nozzle_liner"]
    comp = w.components["nozzle"]
    p = m["part"]  # issue 22: the table's reading is V / A; the map a deposit (local depth)
    assert p["uniform_depth_m"] == pytest.approx(g["wear_depth_mm"] * 1e-3, rel=1e-12)
    assert p["uniform_depth_m"] == pytest.approx(comp["wear_depth_mm"] * 1e-3, rel=1e-12)
    vol = w.junctions["nozzle_liner"]["wear_volume_mm3"] * 1e-9
    assert p["uniform_depth_m"] == pytest.approx(vol / (0.5 * IN * 4 * IN), rel=1e-9)
    assert p["deposited_volume_m3"] == pytest.approx(vol, rel=1e-9)
    assert sorted(m["contacts"]) == ["collar_aft", "collar_fwd"]
    # its wall is the part a depth is checked against: (OD - ID) / 2 of the nozzle tube
    col = _raw_ms9e()["collar"]
    wall = 0.5 * (col["nozzle_outer_diameter_m"] - col["nozzle_inner_diameter_m"])
    assert m["part"]["part_size_m"] == pytest.approx(wall, rel=1e-12)
    assert (p["uniform_depth_m"] > wall) == bool(m["part"]["errors"])


def test_replay_frames_end_at_the_part_map(ms9e):
    """The recording's wear frames of a part's map grow to the run's final map."""
    from combviz.record.convert import Layout
    from combviz.record.wear_track import WearTrack

    from combviz.engine.sim import Simulation

    ls, res, w = ms9e
    d = res.design
    sim = Simulation(d, dt_s=res.dt_s)
    try:
        lay = Layout.from_world(sim.world, d)
    finally:
        sim.close()
    track = WearTrack(d, lay, window_start_s=res.window_start_s, frame_s=0.01)
    track.add(res.t_s, res.bodies, res.contacts, float(np.median(np.diff(res.t_s))))
    vols = {r["contact"]: r["wear_volume_mm3"] * 1e-9 for r in w.contacts}
    frames = list(track.frames(volumes_m3=vols))
    last: dict[str, np.ndarray] = {}
    for fr in frames:
        last.update(fr.maps)
    for key in ("finger_12", "stop_1_block"):  # stuck on the MS9E: nothing deposited
        assert w.maps[key]["depth_m"].max() == 0.0
        assert key not in last or last[key].max() == 0.0, key
    for key in ("nozzle_tip", "inner_seal_tp_face"):  # these slide
        # the replay still draws a footprint at V / A (combviz.wear.partmaps.render_part);
        # the report's map deposits where the contacts were (issue 22): the replay's last frame
        # holds the table's depth and, where the map is not clipped at the part, its volume
        p = w.maps[key]["part"]
        got = last[key]
        assert got.max() == pytest.approx(p["uniform_depth_m"], rel=1e-6), key
        cell = (w.maps[key]["size_m"][0] / w.maps[key]["cells"][0]) * (
            w.maps[key]["size_m"][1] / w.maps[key]["cells"][1])
        assert got.sum() * cell == pytest.approx(p["deposited_volume_m3"], rel=1e-6), key


# --------------------------------------------------------------------------- colours


def test_colour_scale_unworn_is_neutral_and_uniform():
    from combviz.record import convert as cv
    from combviz.viewer import scene as sc

    lab = colormap.srgb_to_lab(colormap.rgb_float(np.linspace(0.0, 1.0, 129)))
    assert lab[0, 0] > 90 and math.hypot(lab[0, 1], lab[0, 2]) < 1.0  # light, no hue
    assert np.all(np.diff(lab[:, 0]) < 0)  # darker with depth, monotonic
    de = np.linalg.norm(np.diff(lab, axis=0), axis=1)
    assert de.max() / de.min() < 1.05  # equal steps, equal colour differences
    raw = colormap._table()
    assert raw.min() >= 0.0 and raw.max() <= 1.0  # inside the sRGB gamut
    # the viewer's heat map, its legend and the replay's colours use it
    c0 = sc.colormap(np.array([0.0]))[0].astype(float) / 255
    assert math.hypot(*colormap.srgb_to_lab(c0)[1:]) < 1.5
    assert sc.colormap(np.array([1.0]))[0].tolist() == colormap.rgb_uint8(1.0).tolist()
    r, g, b = colormap.rgb_uint8(0.0)
    assert f"rgb({r},{g},{b}) 0%" in sc.legend_html(1.0, title="wear")
    px = cv.unpack_rgba(cv.wear_colors(np.array([0.0, 0.5e-3, 2e-3]), 1e-3))
    assert math.hypot(*colormap.srgb_to_lab(px[0, :3] / 255)[1:]) < 1.5  # unworn: neutral
    assert px[1, :3].tolist() == colormap.rgb_uint8(0.5).tolist()
    assert tuple(px[2]) == cv.OVER_LIMIT_RGBA  # past the limit: off the ramp
    over = colormap.srgb_to_lab(np.array(colormap.OVER_RGB) / 255)
    assert math.degrees(math.atan2(over[2], over[1])) < -60  # blue, not the ramp's red


# --------------------------------------------------------------------------- deposits (issue 22)


def _engine_volume(res, name: str, k: float, hardness_pa: float) -> float:
    """K / (3 H) x the engine's every-step window mean of L*V_slip x the service time (m^3),
    from the accumulators alone (not the wear analysis)."""
    i = res.contact_index(name)
    n = max(res.acc[i, K.AC_N], 1.0)
    return k / (3 * hardness_pa) * res.acc[i, K.AC_FNS] / n * float(res.run.service_h) * 3600.0


def test_footprint_map_follows_the_contact_path():
    """The pad's contact moves 10 mm (peak to peak) along u: the wear lies where it was, each
    sample's L |v_slip| at its point, over the pad's patch (no materials, no reference width:
    the footprint's 20 x 10 mm, said so).  The scar's length is the footprint plus the path, its
    centroid the Archard-weighted mean of the path, its integral the Archard volume; the peak is
    a local depth, not the table's V / A."""
    from combviz.wear import analyse

    stroke = 0.01
    d = _design()
    res = _results(d, load_n=10.0, speed_m_s=2e-3, path_m=stroke)
    w = analyse(res)
    m, p = w.maps["pad"], w.maps["pad"]["part"]
    vol = _engine_volume(res, "pad", 5e-4, 7.8e8)
    u = np.asarray(m["u_m"])
    du = m["size_m"][0] / m["cells"][0]
    dv = m["size_m"][1] / m["cells"][1]
    assert m["depth_m"].sum() * du * dv == pytest.approx(vol, rel=1e-9)
    assert p["deposited_volume_m3"] == pytest.approx(vol, rel=1e-9)
    # where it was: samples weighted by L |v| (the synthetic series: |sin| of the same phase as
    # the path), the position 0.5 S sin(wt) along u
    ph = 2 * math.pi * 175.0 * T
    wgt = 10.0 * np.abs(np.sin(ph))
    pos = 0.5 * stroke * np.sin(ph)
    centroid = float((m["depth_m"].sum(1) * u).sum() / m["depth_m"].sum())
    assert centroid == pytest.approx(float((wgt * pos).sum() / wgt.sum()), abs=0.05 * du)
    worn = u[m["depth_m"].sum(1) > 1e-12 * m["depth_m"].max()]
    assert worn.max() - worn.min() == pytest.approx(0.02 + float(np.ptp(pos)), abs=2 * du)
    table = w.junctions["pad"]["wear_depth_mm"] * 1e-3
    assert p["uniform_depth_m"] == pytest.approx(table, rel=1e-12)  # the table's reading kept
    # the 20 mm box swept +-5 mm: its middle is always covered (V / A there); 12 mm from the
    # centre it is covered only while the contact is beyond +2 mm: V / A x that share of wear
    j0 = int(np.argmin(np.abs(np.asarray(m["v_m"]))))
    i0 = int(np.argmin(np.abs(u)))
    assert m["depth_m"][i0, j0] == pytest.approx(table, rel=1e-6)
    i12 = int(np.argmin(np.abs(u - 0.012)))
    share = float(wgt[pos > u[i12] - 0.01].sum() / wgt.sum())
    assert 0.05 < share < 0.95
    assert m["depth_m"][i12, j0] == pytest.approx(table * share, rel=0.1)
    assert "no Hertz contact" in p["patches"][0]["source"]["u"]


def test_seal_map_each_sub_contact_holds_its_own_archard_volume(ms9e):
    """The floating seal's edge is a line of sub-contacts: each stands for 1/n of the
    reference's 7.5 in land, 0.2 in wide, and holds its own K L V_slip t / (3 H) (engine
    accumulators); the whole map holds the junction's volume.  The MS9E's sub-contacts load
    alike (the model has no tilt along the edge), so one of them is planted here with twice
    its load (its series and the engine's sums): its share of the edge must be twice as deep."""
    import copy

    from combviz.wear import analyse

    ls, res0, _ = ms9e
    res = copy.deepcopy(res0)
    i = res.contact_index("inner_seal_tp_1")
    res.contacts[:, i, K.CO_FN] *= 2.0
    for a in (K.AC_FN, K.AC_FNV, K.AC_FNS):
        res.acc[i, a] *= 2.0
    w = analyse(res)
    d = res.design
    for key, jn in (("inner_seal_tp_face", "inner_seal_tp"), ("outer_seal_tp_face",
                                                               "outer_seal_tp")):
        m, p = w.maps[key], w.maps[key]["part"]
        names = sorted(m["contacts"])
        vols = {n: _engine_volume(res, n, d.contacts[n].wear.k, w.contact(n)["hardness_pa"])
                for n in names}
        du = m["size_m"][0] / m["cells"][0]
        dv = m["size_m"][1] / m["cells"][1]
        assert m["depth_m"].sum() * du * dv == pytest.approx(sum(vols.values()), rel=1e-9)
        assert sum(vols.values()) == pytest.approx(
            w.junctions[jn]["wear_volume_mm3"] * 1e-9, rel=1e-9)
        # the tiles: equal thirds of the 7.5 in land, in the sub-contacts' order along the edge
        u = np.asarray(m["u_m"])
        v = np.asarray(m["v_m"])
        pos = np.array([w.contact(n)["position_u_m"] for n in names])
        order = np.argsort(pos)
        land = 7.5 * IN
        edges = [-0.5 * land + land * k / len(names) for k in range(len(names) + 1)]
        col = m["depth_m"].sum(1) * du * dv
        for k, j in enumerate(order):
            inside = (u > edges[k] + du) & (u < edges[k + 1] - du)  # away from the boundaries
            share = col[inside].sum()
            interior = inside.sum() * du / (edges[k + 1] - edges[k])
            assert share == pytest.approx(vols[names[j]] * interior, rel=1e-6), (key, names[j])
        # 0.2 in across the edge, centred on the contacts
        across = v[m["depth_m"].sum(0) > 0]
        assert across.max() - across.min() == pytest.approx(0.2 * IN, abs=2 * dv)
        assert p["uniform_depth_m"] == pytest.approx(w.junctions[jn]["wear_depth_mm"] * 1e-3,
                                                     rel=1e-12)
    vi = {n: w.contact(n)["wear_volume_mm3"] for n in ("inner_seal_tp_1", "inner_seal_tp_2")}
    assert vi["inner_seal_tp_1"] == pytest.approx(2 * vi["inner_seal_tp_2"], rel=1e-3)


def test_nozzle_map_is_where_the_spheres_touch_and_says_it_is_local(ms9e):
    """The two collar spheres touch the nozzle tip at one place each: their wear lies there,
    12.7 mm wide along the axis (the reference's worn width, shared by the two spheres) and
    their Hertz patch around the tip.  Locally that is through the tube's wall (the model's
    contact does not move as the tip wears): drawn clipped, said so, and not an error of the
    table, which keeps V / A over the 4 x 0.5 in land."""
    _, res, w = ms9e
    d = res.design
    m, p = w.maps["nozzle_tip"], w.maps["nozzle_tip"]["part"]
    vol = sum(_engine_volume(res, n, d.contacts[n].wear.k, w.contact(n)["hardness_pa"])
              for n in ("collar_fwd", "collar_aft"))
    assert p["deposited_volume_m3"] == pytest.approx(vol, rel=1e-9)
    assert p["uniform_depth_m"] == pytest.approx(vol / (0.5 * IN * 4 * IN), rel=1e-9)
    v = np.asarray(m["v_m"])
    dv = m["size_m"][1] / m["cells"][1]
    worn_v = v[m["depth_m"].sum(0) > 0]
    assert worn_v.max() - worn_v.min() == pytest.approx(0.5 * IN, abs=2 * dv)
    wall = p["part_size_m"]
    assert p["raw_peak_depth_m"] > wall and p["locally_through"]
    # never a depth beyond the part in what is shown (issue 21): the local peak is the wall
    assert p["local_peak_depth_m"] == pytest.approx(wall, rel=1e-12)
    assert f"{1e3 * p['raw_peak_depth_m']:.4g} mm" not in p["shows"]
    assert "locally worn through" in p["shows"]
    assert m["max_depth_m"] == pytest.approx(wall, rel=1e-12)  # drawn clipped at the wall
    assert not p["errors"]  # the table's V / A is inside the wall
    assert "not the table's depth" in p["shows"]


def test_ring_scars_follow_each_fingers_own_slip(ms9e):
    """Each finger's arrow on the ring follows its own slip from the run: black for a finger
    that wears, along its slip direction, grey for a stuck one; the line below counts them as
    the finger table (a different reduction of the same samples) reads them."""
    from matplotlib.patches import FancyArrowPatch

    from combviz.report.wearmaps import ring_map

    _, _, w = ms9e
    crowns = {k: m for k, m in w.maps.items() if (m.get("part") or {}).get("kind") == "crown"}
    worn = [k for k, m in crowns.items() if m["part"]["volume_m3"] > 0]
    # a finger can wear (the engine's every-step slip) with no slip caught in the samples:
    # its direction is not known
    sampled = [k for k in worn if w.fingers[k]["rms_slip_axial_m_s"] > 0
               or w.fingers[k]["rms_slip_circumferential_m_s"] > 0]
    assert len(sampled) >= 6
    for k in sampled:  # its slip direction is the finger table's dominant rms slip component
        f = w.fingers[k]
        d = crowns[k]["part"]["slip_direction_uv"]
        axial = f["rms_slip_axial_m_s"] > f["rms_slip_circumferential_m_s"]
        assert (abs(d[1]) > abs(d[0])) == axial, k
    fig = ring_map(w.maps, groups={r["contact"]: r["group"] for r in w.contacts})
    arrows = [a for ax in fig.axes[:2] for a in ax.patches if isinstance(a, FancyArrowPatch)]
    black = [a for a in arrows if tuple(a.get_edgecolor()[:3]) == (0.0, 0.0, 0.0)]
    assert len(black) == len(sampled)
    # each black arrow sits on its finger, along its slip, as long as its rms slip speed
    bore_mm = 1e3 * next(iter(crowns.values()))["part"]["bore_radius_m"]
    deg_per_mm = 180.0 / (math.pi * bore_mm)
    by_angle = {round(crowns[k]["part"]["angle_deg"], 3): k for k in sampled}
    lengths = {}
    for a in black:
        (x0, y0), (x1, y1) = a._posA_posB
        k = by_angle[round(0.5 * (x0 + x1), 3)]
        f = w.fingers[k]
        du, dv = (x1 - x0) / deg_per_mm, y1 - y0
        axial = f["rms_slip_axial_m_s"] > f["rms_slip_circumferential_m_s"]
        assert (abs(dv) > abs(du)) == axial, k
        lengths[k] = math.hypot(du, dv)
    rms = {k: math.hypot(w.fingers[k]["rms_slip_axial_m_s"],
                         w.fingers[k]["rms_slip_circumferential_m_s"]) for k in lengths}
    fastest = max(rms, key=rms.get)
    for k in lengths:
        assert lengths[k] / lengths[fastest] == pytest.approx(rms[k] / rms[fastest], rel=0.02), k
    n_axial = sum(1 for k in sampled if w.fingers[k]["rms_slip_axial_m_s"]
                  > w.fingers[k]["rms_slip_circumferential_m_s"])
    label = fig.axes[1].get_xlabel()
    assert f"{len(worn)} of {len(crowns)} fingers wear" in label
    assert f"{len(sampled) - n_axial} around the ring, {n_axial} along the axis" in label
    if len(worn) > len(sampled):
        assert f"{len(worn) - len(sampled)} with no slip in the samples" in label
    stuck = sum(1 for k in crowns if k not in worn)
    assert (f"{stuck} stuck" in label) == (stuck > 0)


def test_footprint_figure_says_what_has_no_map(ms9e):
    """The MS9E's stops never slide: no rectangle is drawn for them, one line says so; the
    drawn panels are the faces with wear."""
    from combviz.report.wearmaps import footprint_maps

    _, _, w = ms9e
    fig = footprint_maps(w.maps)
    titles = [ax.get_title() for ax in fig.axes if ax.get_visible() and ax.get_title()]
    drawn = [t.split(":")[0] for t in titles]
    assert not any(t.startswith("stop_") for t in drawn)
    assert "nozzle_tip" in drawn and "inner_seal_tp_face" in drawn
    note = fig.get_supxlabel()
    assert "stop_1, stop_2, stop_3: no Archard wear on any face" in note
