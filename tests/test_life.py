"""Life and inspection interval as the study reads them (issue 10, items 6 and 7): component
depth over the component's footprint against the worst junction, limits for every wearing
component, the hula finger limit from the finger geometry, the can ring's gravity reading.

Every expected number here is computed by hand in the test from the closed forms:
Archard depth = K <L V> t / (3 H A); the finger arch R = L^2 / (8 s) + s / 2 and the flat of a
sphere spanning the finger width at h = R - sqrt(R^2 - w^2 / 4); gravity in the can's frame
g (sin c cos theta, -sin theta, -cos c cos theta).
"""

import math
from pathlib import Path

import numpy as np
import pytest
from test_wear import HOUR, IN, T, _collar, _design, _fake, _harmonic

from combviz.report import write_report
from combviz.run_report import report_summary
from combviz.design.load import load_design_dict, read_design_raw, resolve_design_path
from combviz.studies.cans import can_rows, gravity_in_can
from combviz.wear import analyse

K_WEAR = 5e-4
H_PA = 0.78e9
A_SEAL = (0.2 * IN) * (7.5 * IN)  # the reference's floating-seal contact, per junction
LIM_SEAL = 0.031 * IN
SEAL_LOADS = (40.0, 60.0, 80.0, 220.0)  # four junctions, mean 100 N
SPEED = 2e-3  # m/s, every junction
NOZ_LOAD = 100.0


def _noz_speed():
    """Nozzle L*V between the seal's mean and its worst junction's (geometric mean)."""
    lv_mean = np.mean(SEAL_LOADS) * SPEED
    lv_max = max(SEAL_LOADS) * SPEED
    return math.sqrt(lv_mean * lv_max) / NOZ_LOAD


def _life_case(basis=None, service_hours=8000.0):
    """Four floating-seal junctions of one footprint component and one nozzle junction; all
    rubbing at constant load and mean speed (so the exact mean L*V is L * speed)."""
    w = {"k": K_WEAR, "hardness_pa": H_PA}
    cs = {f"seal_{i}": _collar(junction=f"seal_{i}", group="seal", component="seal", **w)
          for i in range(len(SEAL_LOADS))}
    cs["noz"] = _collar(junction="noz", group="noz", component="noz", **w)
    comps = {"seal": {"limit_m": LIM_SEAL, "footprint_area_m2": A_SEAL},
             "noz": {"limit_m": LIM_SEAL, "footprint_area_m2": A_SEAL}}
    d = _design(cs, comps, service_hours=service_hours)
    if basis is not None:
        d = d.model_copy(update={"wear": d.wear.model_copy(update={"depth_basis": basis})})
    loads = [*SEAL_LOADS, NOZ_LOAD]
    speeds = [SPEED] * len(SEAL_LOADS) + [_noz_speed()]
    load = np.column_stack([np.full(len(T), x) for x in loads])
    vel = np.stack([_harmonic(T, v) for v in speeds], axis=1)
    return _fake(d, T, load, vel)


def _depth_mm(lv_w, hours, area_m2=A_SEAL):
    return K_WEAR * lv_w * hours * HOUR / (3 * H_PA * area_m2) * 1e3


def _hours(lv_w, limit_m=LIM_SEAL, area_m2=A_SEAL):
    return limit_m * area_m2 * 3 * H_PA / (K_WEAR * lv_w) / HOUR


def test_component_depth_is_the_mean_lv_over_the_footprint_by_hand():
    w = analyse(_life_case())
    c = w.components["seal"]
    lv = [x * SPEED for x in SEAL_LOADS]
    # the study's reading: the junctions' total volume over 4 x A = the mean L*V over A
    assert c["depth_basis"] == "component" and c["depth_basis_applied"] == "component"
    assert c["wear_depth_mm"] == pytest.approx(_depth_mm(np.mean(lv), 8000), rel=1e-6)
    assert c["component_wear_depth_mm"] == pytest.approx(_depth_mm(np.mean(lv), 8000), rel=1e-6)
    assert c["hours_to_limit"] == pytest.approx(_hours(np.mean(lv)), rel=1e-6)
    assert c["footprint_area_m2"] == pytest.approx(4 * A_SEAL)
    assert c["footprint_area_per_junction_m2"] == pytest.approx(A_SEAL)
    # the worst junction beside it, over its own footprint
    assert c["worst_junction"] == "seal_3"
    assert c["worst_junction_wear_depth_mm"] == pytest.approx(_depth_mm(max(lv), 8000), rel=1e-6)
    assert c["worst_junction_hours_to_limit"] == pytest.approx(_hours(max(lv)), rel=1e-6)
    # the group of the same junctions reads the same way
    g = w.groups["seal"]
    assert g["wear_depth_mm"] == pytest.approx(_depth_mm(np.mean(lv), 8000), rel=1e-6)
    assert g["hours_to_limit"] == pytest.approx(_hours(np.mean(lv)), rel=1e-6)
    assert g["max_wear_depth_mm"] == pytest.approx(_depth_mm(max(lv), 8000), rel=1e-6)
    # per contact: its junction's and its component's depth beside its own
    r = w.contact("seal_0")
    assert r["component_wear_depth_mm"] == pytest.approx(c["wear_depth_mm"])
    assert r["junction_wear_depth_mm"] == pytest.approx(_depth_mm(lv[0], 8000), rel=1e-6)


def test_basis_selects_the_interval_and_its_setter():
    lv_seal_mean = np.mean(SEAL_LOADS) * SPEED
    lv_seal_max = max(SEAL_LOADS) * SPEED
    lv_noz = NOZ_LOAD * _noz_speed()
    h_seal_comp, h_seal_worst, h_noz = _hours(lv_seal_mean), _hours(lv_seal_max), _hours(lv_noz)
    assert h_seal_worst < h_noz < h_seal_comp  # the case is built so the basis decides

    comp = analyse(_life_case())  # default: the component basis
    assert comp.depth_basis == "component"
    assert comp.inspection_interval_h == pytest.approx(h_noz, rel=1e-6)
    assert comp.interval_set_by["component"] == "noz"
    worst = analyse(_life_case("worst_junction"))
    assert worst.depth_basis == "worst_junction"
    assert worst.inspection_interval_h == pytest.approx(h_seal_worst, rel=1e-6)
    sb = worst.interval_set_by
    assert sb["component"] == "seal" and sb["junction"] == "seal_3"
    assert sb["applied"] == "worst_junction" and sb["basis"] == "worst_junction"
    # both intervals are reported under either selection
    for w in (comp, worst):
        assert w.intervals["component"]["hours"] == pytest.approx(h_noz, rel=1e-6)
        assert w.intervals["worst_junction"]["hours"] == pytest.approx(h_seal_worst, rel=1e-6)
        s = w.summary()
        assert set(s["inspection_intervals"]) == {"component", "worst_junction"}
    g = worst.groups["seal"]
    assert g["hours_to_limit"] == pytest.approx(h_seal_worst, rel=1e-6)
    assert g["wear_depth_mm"] == pytest.approx(_depth_mm(lv_seal_max, 8000), rel=1e-6)
    assert worst.components["seal"]["by_basis"]["component"]["hours_to_limit"] == pytest.approx(
        h_seal_comp, rel=1e-6)


def test_basis_from_a_design_file_and_a_bad_value():
    raw = {"bodies": {"b": {"mass_kg": 1.0, "com_m": [0, 0, 0],
                            "inertia_kg_m2": {"xx": 1, "yy": 1, "zz": 1}}},
           "wear": {"depth_basis": "worst_junction"}}
    assert load_design_dict(raw, file=Path("x.toml")).wear.depth_basis == "worst_junction"
    raw["wear"]["depth_basis"] = "mean"
    with pytest.raises(Exception, match="depth_basis"):
        load_design_dict(raw, file=Path("x.toml"))


def _part_case():
    """Three components worn past a 1 mm part: with a limit, without one, and without a part
    size or a limit."""
    w = {"k": K_WEAR, "hardness_pa": H_PA}
    cs = {n: _collar(junction=n, group=n, component=n, **w) for n in ("lim", "nolim", "bare")}
    area = 4e-4  # depth 1.54 mm: just past the 1 mm part
    comps = {"lim": {"limit_m": 2e-4, "footprint_area_m2": area, "part_size_m": 1e-3},
             "nolim": {"footprint_area_m2": area, "part_size_m": 1e-3},
             "bare": {"footprint_area_m2": area}}
    d = _design(cs, comps)
    load = np.full((len(T), 3), 100.0)
    vel = np.stack([_harmonic(T, 1e-3)] * 3, axis=1)
    return _fake(d, T, load, vel), area


def test_depth_past_the_part_and_a_missing_limit_are_flagged(tmp_path):
    res, area = _part_case()
    w = analyse(res)
    depth = _depth_mm(100.0 * 1e-3, 8000, area)
    assert 1.0 < depth < 2.0  # built to exceed the 1 mm part
    lim, nolim, bare = (w.components[n] for n in ("lim", "nolim", "bare"))
    assert lim["exceeds_part"] and nolim["exceeds_part"] and bare["exceeds_part"] is None
    # worn through (issue 21 item 6): the depth shown is the part's, the hour it wears through
    # is the service hours x part / depth (the depth grows linearly over a footprint)
    through = f"worn through at {8000.0 * 1.0 / depth:,.0f} h"
    assert lim["wear_depth_mm"] == pytest.approx(1.0, rel=1e-12)
    assert lim["worst_junction_wear_depth_mm"] == pytest.approx(1.0, rel=1e-12)
    assert lim["status"].startswith(f"lim: {through} (junction lim, its 1 mm part")
    assert nolim["status"].startswith(f"nolim: no limit — {through}")
    assert "no wear limit" in bare["status"]
    assert "deeper than the part" not in lim["status"]
    for c in (lim, nolim, bare):
        assert c["status"] in w.warnings
    assert w.junctions["lim"]["exceeds_part"] is True
    # report.md says so too
    summ = {**w.summary(), "groups": w.groups, "settings": {"service_hours": 8000.0}}
    path = write_report(tmp_path, summary=report_summary(summ, res.design), finger_volumes_mm3={},
                        worst_finger="", worst_map=None, finger1_series=None, title="t")
    text = path.read_text()
    assert "## Components: limits and life" in text
    assert through in text and "no limit — worn through at" in text


def _ms9e(overrides=None):
    from combviz.design.load import set_by_path

    path = resolve_design_path("ms9e")
    raw = read_design_raw(path)
    for k, v in (overrides or {}).items():
        set_by_path(raw, k, v, file=path)
    return load_design_dict(raw, file=path), raw


def test_liner_stop_limit_from_the_block_and_the_design_value():
    d, raw = _ms9e()
    block = 0.025
    assert raw["stops"]["block_thickness_m"] == block
    stop = d.components["liner_stop"]
    assert stop.limit_m == pytest.approx(0.10 * block)  # STOP_WEAR_ALLOWANCE x block thickness
    assert stop.part_size_m == pytest.approx(block)
    assert "10%" in stop.note and "assumed" in stop.note
    d2, _ = _ms9e({"stops.wear_limit_m": "1 mm", "stops.block_thickness_m": 0.03})
    assert d2.components["liner_stop"].limit_m == pytest.approx(1e-3)
    assert d2.components["liner_stop"].part_size_m == pytest.approx(0.03)
    # a limit deeper than the part is flagged
    res, _ = _part_case()
    res.design.components["lim"] = res.design.components["lim"].model_copy(
        update={"limit_m": 2e-3})
    assert "its limit 2 mm is deeper than the part (1 mm)" in analyse(res).components["lim"][
        "status"]
    # every wearing component of the MS9E has a limit
    used = {c.wear.component for c in d.contacts.values() if c.wear is not None}
    assert used == {"nozzle", "floating_seal", "liner_stop", "hula_finger"}
    assert all(d.components[c].limit_m for c in used)


def _finger_limit_by_hand(raw):
    """The hula finger's crown radius and depth limit from the declared geometry."""
    h = raw["hula"]
    r_liner = 14 * IN / 2
    s = h["finger_height_m"] + h["sphere_radius_m"]
    length = 2 * IN if h["finger_length_m"] == "2 in" else float(h["finger_length_m"])
    crown = length**2 / (8 * s) + s / 2
    pitch = 2 * math.pi * (r_liner + s) / h["fingers"]
    width = pitch - h["slot_width_m"]
    return crown, crown - math.sqrt(crown**2 - (width / 2) ** 2)


def test_finger_limit_follows_the_finger_geometry():
    d, raw = _ms9e()
    crown, lim = _finger_limit_by_hand(raw)
    f = d.components["hula_finger"]
    assert f.crown_radius_m == pytest.approx(crown, rel=1e-12)
    assert f.limit_m == pytest.approx(lim, rel=1e-12)
    assert d.meta["hula_finger_limit_m"] == pytest.approx(lim, rel=1e-12)
    # the scar of radius sqrt(2 R h - h^2) spans the finger width at the limit
    width = 2 * math.sqrt(2 * crown * lim - lim**2)
    assert width == pytest.approx(2 * math.pi * (14 * IN / 2 + 0.01) / 44 - 0.002, rel=1e-9)
    # a longer finger: a flatter arch (larger R), a shallower limit; the hours change nothing (its
    # strip thicker too, so its normal rate still carries the preload within the assembly check)
    d2, raw2 = _ms9e({"hula.finger_length_m": 0.07, "hula.strip_thickness_m": 0.0015,
                      "run.service_hours": 16000.0})
    crown2, lim2 = _finger_limit_by_hand(raw2)
    assert d2.components["hula_finger"].crown_radius_m == pytest.approx(crown2, rel=1e-12)
    assert d2.components["hula_finger"].limit_m == pytest.approx(lim2, rel=1e-12)
    assert crown2 > crown and lim2 < lim
    # the design file no longer argues the crown from the hours it gives
    text = resolve_design_path("ms9e").read_text()
    hula = text[text.index("[hula]"):text.index("[floating_seals]")]
    assert "crown_radius_m =" not in hula and "3,900" not in hula


def test_finger_criterion_stays_per_finger_under_the_component_basis():
    """A crowned component keeps its per-junction criterion: its hours are its worst finger's."""
    w = {"k": K_WEAR, "hardness_pa": H_PA}
    cs = {f"f{i}": _collar(junction=f"f{i}", group="fingers", component="finger", **w)
          for i in range(3)}
    d = _design(cs, {"finger": {"limit_m": 1e-3, "crown_radius_m": 0.03}})
    load = np.column_stack([np.full(len(T), x) for x in (50.0, 100.0, 300.0)])
    vel = np.stack([_harmonic(T, 1e-3)] * 3, axis=1)
    out = analyse(_fake(d, T, load, vel))
    c = out.components["finger"]
    assert c["depth_basis_applied"] == "per_junction"
    assert c["worst_junction"] == "f2"
    assert c["hours_to_limit"] == pytest.approx(out.junctions["f2"]["hours_to_limit"])
    # closed form of the cap: pi h^2 (R - h/3) / rate
    rate_m3_h = K_WEAR * 300.0 * 1e-3 / (3 * H_PA) * HOUR
    h, r = 1e-3, 0.03
    assert c["hours_to_limit"] == pytest.approx(math.pi * h * h * (r - h / 3) / rate_m3_h,
                                                rel=1e-6)
    assert out.inspection_interval_h == pytest.approx(c["hours_to_limit"])


def test_gravity_in_the_cans_frame_by_hand():
    g, c = 9.80665, math.radians(13.0)
    for k in range(1, 15):
        th = 2 * math.pi * (k - 1) / 14
        vec = (g * math.sin(c) * math.cos(th), -g * math.sin(th), -g * math.cos(c) * math.cos(th))
        out = gravity_in_can(vec)
        assert out["gravity_axial_m_s2"] == pytest.approx(g * math.sin(c) * math.cos(th))
        across = g * math.sqrt(math.sin(th) ** 2 + (math.cos(c) * math.cos(th)) ** 2)
        assert out["gravity_across_m_s2"] == pytest.approx(across)
        # the clock angle phi names the radial (0, -sin phi, cos phi) along gravity's cross part
        phi = math.radians(out["gravity_across_clock_deg"])
        assert -math.sin(phi) * vec[1] + math.cos(phi) * vec[2] == pytest.approx(across)
    assert gravity_in_can((0.0, 0.0, -g))["gravity_faces"] == "hula_bottom"  # top can: down
    assert gravity_in_can((-2.2, 0.0, 9.55))["gravity_faces"] == "hula_top"  # bottom can
    assert gravity_in_can((0.0, -g, 0.0))["gravity_faces"] == "hula_side"


def test_can_rows_name_the_service_hours_and_carry_the_floating_seal():
    comps = {"hula_finger": {"hours_to_limit": 9000.0, "wear_depth_mm": 1.0},
             "nozzle": {"hours_to_limit": 12000.0, "wear_depth_mm": 1.0},
             "floating_seal": {"hours_to_limit": 7000.0, "wear_depth_mm": 0.9},
             "liner_stop": {"hours_to_limit": 20000.0, "wear_depth_mm": 0.5}}
    rec = {"position": 8, "clock_angle_deg": 180.0, "clock": "6:00",
           "result": {"components": comps, "inspection_interval_h": 7000.0,
                      "set_by": {"component": "floating_seal"}, "depth_basis": "component",
                      "gravity_m_s2": [-2.2, 0.0, 9.55],
                      "groups": {"nozzle_liner": {"load_n": 150.0}}}}
    (row,) = can_rows([rec], 8000.0)
    assert row["service_hours"] == 8000.0 and row["inspection_interval_h"] == 7000.0
    assert row["floating_seal_severity"] == "severe" and row["hula_severity"] == "mild"
    assert row["liner_stop_severity"] == "light" and row["interval_set_by"] == "floating_seal"
    assert row["gravity_faces"] == "hula_top" and row["nozzle_liner_load_n"] == 150.0
