"""Report and design comparison: pure functions of plain data, no simulation needed."""

import copy
import csv
import re
import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib.image import imread

from combviz.report import write_comparison, write_report
from combviz.report._util import fmt, load_dual, lv_dual, velocity_dual
from combviz.report.compare import change_pct, conclusion
from combviz.report.report import FIGURES

N_FINGERS = 44


def _finger_group(i: int) -> str:
    """Finger i (1-based) around the ring from 12 o'clock: top / side / bottom quadrants."""
    ang = (i - 1) * 360.0 / N_FINGERS
    if ang <= 45 or ang >= 315:
        return "hula_top"
    if 135 <= ang <= 225:
        return "hula_bottom"
    return "hula_side"


def _group(load, vel_m_s, rate, depth, limit, hours, driver):
    return {"contacts": 1, "mean_load_n": load, "mean_rubbing_velocity_m_s": vel_m_s,
            "mean_lv_w": load * vel_m_s, "wear_rate_mm3_per_h": rate, "wear_depth_mm": depth,
            "service_hours": 8000.0, "limit_mm": limit, "hours_to_limit": hours,
            "driver": driver, "driver_numbers": {"load_ratio": 1.2, "velocity_ratio": 0.8}}


@pytest.fixture
def ms9e():
    """MS9E-like summary from the reference's field-matched table."""
    groups = {
        "nozzle_liner": _group(162.6, 0.0023, 0.287, 1.78, 1.52, 6830.0, "load"),
        "hula_top": _group(110.4, 0.0007, 0.011, 0.21, 0.5, 19000.0, "load"),
        "hula_side": _group(134.9, 0.0024, 0.047, 0.45, 0.5, 8900.0, "velocity"),
        "hula_bottom": _group(159.4, 0.00065, 0.015, 0.30, 0.5, 13300.0, "load"),
        "floating_seal": _group(75.7, 0.0018, 0.082, 0.86, 0.79, 7350.0, "velocity"),
        "liner_stops": _group(300.0, 0.0001, 0.002, None, None, None, "load"),
    }
    groups["nozzle_liner"]["mean_lv_w"] = 0.373
    groups["hula_side"]["contacts"] = 24
    contacts = {}
    for i in range(1, N_FINGERS + 1):
        g = _finger_group(i)
        contacts[f"finger_{i:02d}"] = {"group": g, "mean_load_n": groups[g]["mean_load_n"],
                                       "wear_volume_mm3": 10.0 + 5 * np.sin(i / 3.0) + i / 4}
    contacts["collar_fwd"] = {"group": "nozzle_liner", "mean_load_n": 162.6}
    return {
        "session": "ms9e_baseline", "design": "MS9E", "design_file": "assets/designs/ms9e.toml",
        "inspection_interval_h": 6830.0, "interval_set_by": "nozzle_liner (component nozzle)",
        "settings": {"dt_s": 5e-5, "duration_s": 0.6, "simulated_s": 0.6,
                     "window_start_s": 0.3, "window_end_s": 0.6, "cycle_s": 1 / 175,
                     "service_hours": 8000.0},
        "steady": {"steady": True, "max_change": 0.004, "tolerance": 0.02,
                   "worst_contact": "finger_23 (L*V)", "cycles_in_window": 20},
        "operating_point": {"firing temperature": "1085 °C", "pulsation_hz": 175.0,
                            "pulsation_peak_to_peak_kpa": 12.4},
        "groups": groups,
        "contacts": contacts,
        "assumptions": ["Static pressure drop 20 kPa (not given in the study).",
                        "Hardness 0.78 GPa back-computed from the study's own numbers."],
    }


def _inputs(summary):
    vols = {k: v["wear_volume_mm3"] for k, v in summary["contacts"].items()
            if k.startswith("finger_")}
    worst = max(vols, key=vols.get)
    u = np.linspace(-3e-3, 3e-3, 31)
    v = np.linspace(-6e-3, 6e-3, 41)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    depth = 300e-6 * np.clip(1 - np.abs(uu) / 3e-3 - np.abs(vv) / 6e-3, 0, None)  # a diamond
    t = np.arange(0, 0.6, 2e-4)
    series = {"t_s": t, "load_n": 167 + 20 * np.sin(2 * np.pi * 175 * t),
              "rubbing_velocity_m_s": 2e-3 * np.cos(2 * np.pi * 175 * t), "name": "finger_01"}
    return dict(finger_volumes_mm3=vols, worst_finger=worst,
                worst_map={"u_m": u, "v_m": v, "depth_m": depth}, finger1_series=series)


def _assert_png_ok(path):
    img = imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 200
    assert float(np.var(img[..., :3])) > 1e-4, f"{path.name} is blank"


def test_report_files_and_content(tmp_path, ms9e):
    backend = matplotlib.get_backend()
    p = write_report(tmp_path, summary=ms9e, title="MS9E baseline", **_inputs(ms9e))
    assert p == tmp_path / "report.md"
    assert matplotlib.get_backend() == backend  # nothing global changed
    text = p.read_text(encoding="utf-8")
    pngs = sorted(tmp_path.glob("*.png"))
    assert {x.name for x in pngs} == set(FIGURES.values())
    for png in pngs:
        _assert_png_ok(png)
        assert f"]({png.name})" in text
    assert not list(tmp_path.glob(".*"))  # no temporary files left
    # headline: interval and the component that sets it
    head = text.split("## ")[0]
    assert "6,830 h" in head and "nozzle_liner (component nozzle)" in head
    # both unit systems, imperial as the study gave them
    assert "162.6 N (36.55 lbf)" in text
    assert "2.30 mm/s (0.0906 in/s)" in text
    assert "0.373 W (3.30 lbf·in/s)" in text
    assert "1.78 mm (0.0701 in)" in text and "1.52 mm (0.0598 in)" in text
    # driver explanations, the steady check, nulls and assumptions
    assert "move the liner stops" in text and "mass, inertia, CG" in text
    assert "**Steady**" in text and "0.4 %" in text and "20 complete cycles" in text
    assert "no limit given" in text
    assert "## Assumptions" in text and "0.78 GPa back-computed" in text
    assert "firing temperature: 1085 °C" in text
    # every table row has as many cells as its header
    for block in re.findall(r"((?:^\|.*\|\n)+)", text, flags=re.M):
        widths = {len(re.split(r"(?<!\\)\|", ln)) for ln in block.strip().splitlines()}
        assert len(widths) == 1, block


def test_report_tolerates_missing_data(tmp_path, ms9e):
    s = copy.deepcopy(ms9e)
    s["inspection_interval_h"] = None
    s["interval_set_by"] = None
    s["steady"] = {"steady": False, "max_change": None, "tolerance": 0.02,
                   "worst_contact": None, "cycles_in_window": 1,
                   "note": "fewer than 2 complete cycles"}
    s["groups"]["hula_top"].update(mean_load_n=None, wear_depth_mm=float("nan"))
    del s["assumptions"], s["operating_point"]
    inp = _inputs(s)
    # an old figure from an earlier run must not survive when it is not redrawn
    (tmp_path / FIGURES["series"]).write_bytes(b"stale")
    inp["finger1_series"] = None
    flat = dict(inp["worst_map"], depth_m=np.zeros_like(inp["worst_map"]["depth_m"]))
    write_report(tmp_path, summary=s, title="partial", **dict(inp, worst_map=flat))
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "not determined" in text and "**Not steady**" in text and "—" in text
    assert "Assumptions" not in text
    assert not (tmp_path / FIGURES["series"]).exists()
    for png in tmp_path.glob("*.png"):
        assert f"]({png.name})" in text
    _assert_png_ok(tmp_path / FIGURES["bars"])
    # a bare summary still gives a report
    write_report(tmp_path / "bare", summary={}, finger_volumes_mm3={}, worst_finger="",
                 worst_map=None, finger1_series=None, title="bare")
    assert (tmp_path / "bare" / "report.md").exists()
    assert not list((tmp_path / "bare").glob("*.png"))


def test_vector_velocity_series(tmp_path, ms9e):
    inp = _inputs(ms9e)
    ser = inp["finger1_series"]
    ser["rubbing_velocity_m_s"] = np.stack([ser["rubbing_velocity_m_s"]] * 3, axis=1)
    write_report(tmp_path, summary=ms9e, title="vec", **inp)
    _assert_png_ok(tmp_path / FIGURES["series"])


def test_formatting():
    assert fmt(None) == "—" and fmt(float("nan")) == "—" and fmt(9.996) == "10.0"
    assert load_dual(None) == "—" and velocity_dual(None) == "—" and lv_dual(None) == "—"
    assert fmt(1.5e-7) == "1.50e-07"


def test_change_and_conclusion_words():
    p = change_pct(0.373, 0.261)
    assert p == pytest.approx(-30.03, abs=0.01)
    assert conclusion(p, "more wear", "less wear") == "30 % less wear"
    assert conclusion(change_pct(1.0, 1.12), "more wear", "less wear") == "12 % more wear"
    assert conclusion(change_pct(1.0, 1.0), "more wear", "less wear") == "no change"
    assert change_pct(None, 1.0) is None and change_pct(0.0, 1.0) is None
    assert conclusion(None, "m", "l", a=None, b=2.0) == "only in B"


def _read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_comparison(tmp_path, ms9e):
    a = copy.deepcopy(ms9e)
    a["masses_kg"] = {"liner": 20.3, "tp": 37.2, "inner_seal": 0.45}
    b = copy.deepcopy(ms9e)
    b.update(session="ms9eu", design="MS9E-U", inspection_interval_h=9750.0,
             interval_set_by="floating_seal (component outer_seal)")
    b["masses_kg"] = {"liner": 31.3, "tp": 53.5, "inner_seal": 0.45}
    b["groups"]["nozzle_liner"]["mean_lv_w"] = 0.261
    b["groups"]["hula_side"]["mean_lv_w"] *= 1.12
    del b["groups"]["liner_stops"]                 # missing in B
    b["groups"]["new_group"] = _group(50.0, 0.001, 0.01, 0.1, 1.0, 80000.0, "load")
    md, cs = write_comparison(tmp_path, a=a, b=b, name_a="MS9E", name_b="MS9E-U")
    assert md == tmp_path / "comparison.md" and cs == tmp_path / "comparison.csv"
    rows = _read_csv(cs)
    assert list(rows[0]) == ["quantity", "group", "unit", "MS9E", "MS9E-U", "change_pct",
                             "conclusion"]
    by = {(r["quantity"], r["group"]): r for r in rows}
    # masses first, in kg
    assert [r["quantity"] for r in rows[:3]] == ["mass"] * 3
    assert by[("mass", "liner")]["conclusion"] == "54 % heavier"
    assert by[("mass", "inner_seal")]["conclusion"] == "no change"
    lv = by[("lv", "nozzle_liner")]
    assert float(lv["MS9E"]) == pytest.approx(0.373) and float(lv["MS9E-U"]) == pytest.approx(0.261)
    assert float(lv["change_pct"]) == pytest.approx(-30.03, abs=0.01)
    assert lv["conclusion"] == "30 % less wear"
    assert by[("lv", "hula_side")]["conclusion"] == "12 % more wear"
    assert by[("mean_rubbing_velocity", "nozzle_liner")]["unit"] == "mm/s"
    assert float(by[("mean_rubbing_velocity", "nozzle_liner")]["MS9E"]) == pytest.approx(2.3)
    # missing groups on either side
    stops = by[("lv", "liner_stops")]
    assert stops["MS9E-U"] == "" and stops["change_pct"] == ""
    assert stops["conclusion"] == "group only in A"
    assert by[("lv", "new_group")]["MS9E"] == "" and "only in B" in by[("lv", "new_group")][
        "conclusion"]
    # intervals last, with the component that sets each
    assert [r["quantity"] for r in rows[-2:]] == ["inspection_interval", "interval_set_by"]
    assert by[("inspection_interval", "")]["conclusion"] == "43 % longer interval"
    assert by[("interval_set_by", "")]["MS9E-U"] == "floating_seal (component outer_seal)"
    text = md.read_text(encoding="utf-8")
    assert "20.3 kg (44.8 lb)" in text and "30 % less wear" in text
    assert "6,830 h" in text and "9,750 h" in text
    assert "nozzle_liner (component nozzle)" in text and "group only in A" in text
    assert text.index("Moving masses") < text.index("Contact groups") < text.index(
        "Inspection interval\n")


def test_comparison_same_names_and_empty(tmp_path):
    md, cs = write_comparison(tmp_path, a={}, b={}, name_a="x", name_b="x")
    rows = _read_csv(cs)
    assert list(rows[0])[3:5] == ["x (A)", "x (B)"]
    assert "—" in md.read_text(encoding="utf-8")


def test_physics_core_does_not_import_report():
    code = ("import sys, combviz.engine.sim, combviz.design.load, combviz.laws; "
            "sys.exit(any(m.startswith('combviz.report') for m in sys.modules))")
    assert subprocess.run([sys.executable, "-c", code], timeout=120).returncode == 0
