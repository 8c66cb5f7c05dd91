"""Design and session files: units, validation, overrides, patterns."""

import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from combviz.errors import InputError
from combviz.design.load import load_design, load_design_dict, load_session
from combviz.units import to_si


def test_units_convert_to_si():
    # reference data pairs (combustor-data.md): 65,700 lb/in = 11,505.8 kN/m (the reference
    # rounds to 11,520), 840 in-lb = 94.9 N*m, 37.5 lb = 166.8 N, 1 lb-in^2 = 2.9264e-4 kg m^2
    assert to_si("65700 lbf/in", "N/m") == pytest.approx(65700 * 4.4482216152605 / 0.0254)
    assert to_si("840 in*lbf", "N*m") == pytest.approx(94.907, rel=1e-4)
    assert to_si("37.5 lbf", "N") == pytest.approx(166.808, rel=1e-5)
    assert to_si("1 lb*in**2", "kg*m**2") == pytest.approx(2.9264e-4, rel=1e-4)
    assert to_si("80 HV", "Pa") == pytest.approx(80 * 9.80665e6)
    assert to_si("13 deg", "rad") == pytest.approx(math.radians(13))
    assert to_si(3.5, "N") == 3.5
    with pytest.raises(ValueError, match="expected a quantity in N"):
        to_si("3 m", "N")
    with pytest.raises(ValueError):
        to_si(True, "N")


def test_builtin_designs_load():
    d, _, _ = load_design("liner_tp_demo")
    assert len(d.contacts) == 60
    assert d.bodies["liner"].mass_kg == pytest.approx(20.32, rel=1e-3)


def test_pattern_rotates_points_and_names(design_raw):
    d, _, _ = load_design("liner_tp_demo")
    fingers = [n for n in d.contacts if n.startswith("finger_")]
    assert fingers[0] == "finger_01" and fingers[-1] == "finger_44" and len(fingers) == 44
    f12 = d.contacts["finger_12"]  # 11 * 360/44 = 90 deg about +x: (0, 0, z) -> (0, -z, 0)
    assert f12.group == "finger"
    np.testing.assert_allclose(f12.a.center_m, [0.78, -0.183, 0.0], atol=1e-12)
    np.testing.assert_allclose(f12.b.axis, [1.0, 0.0, 0.0], atol=1e-12)


def _write(tmp_path: Path, name: str, data: dict) -> Path:
    p = tmp_path / name
    p.write_bytes(tomli_w.dumps(data).encode())
    return p


def _err(raw: dict, tmp_path: Path) -> InputError:
    p = _write(tmp_path, "bad.toml", raw)
    with pytest.raises(InputError) as ei:
        load_design(p)
    return ei.value


def test_unknown_key_names_file_and_key_path(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["mas_kg"] = 2.0
    e = _err(raw, tmp_path)
    assert e.key == "bodies.block.mas_kg" and "unknown key" in str(e) and "bad.toml" in str(e)
    assert e.line is not None


def test_negative_mass(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["mass_kg"] = -1.0
    e = _err(raw, tmp_path)
    assert e.key == "bodies.block.mass_kg" and e.value == -1.0 and "greater than 0" in str(e)


def test_wrong_unit_is_reported(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["mass_kg"] = "3 m"
    e = _err(raw, tmp_path)
    assert e.key == "bodies.block.mass_kg" and "expected a quantity in kg" in str(e)


def test_wrong_type(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["com_m"] = "here"
    e = _err(raw, tmp_path)
    assert e.key == "bodies.block.com_m" and "list of 3" in str(e)


def test_inertia_not_positive_definite(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["inertia_kg_m2"] = {"xx": 1.0, "yy": 1.0, "zz": 1.0, "xy": 2.0}
    e = _err(raw, tmp_path)
    assert e.key == "bodies.block" and "not positive definite" in str(e)


def test_inertia_triangle_inequality(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["inertia_kg_m2"] = {"xx": 1.0, "yy": 1.0, "zz": 3.0}
    assert "triangle inequality" in str(_err(raw, tmp_path))


def test_products_of_inertia_sign_convention(design_raw):
    raw = design_raw("oscillator")
    raw["bodies"]["block"]["inertia_kg_m2"] = {"xx": 2.0, "yy": 3.0, "zz": 4.0, "xy": 0.5}
    t = load_design_dict(raw, file=Path("x")).bodies["block"].inertia_tensor_axes()
    assert t[0, 1] == 0.5
    raw["bodies"]["block"]["products"] = "integral"
    t = load_design_dict(raw, file=Path("x")).bodies["block"].inertia_tensor_axes()
    assert t[0, 1] == -0.5


def test_time_step_out_of_range(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["run"]["dt_s"] = 0.5
    e = _err(raw, tmp_path)
    assert e.key == "run.dt_s" and e.value == 0.5


def test_clearance_out_of_range(design_raw, tmp_path):
    raw = design_raw("liner_tp_demo")
    raw["contacts"]["stop_lateral"]["clearance_m"] = "10 cm"
    e = _err(raw, tmp_path)
    assert "clearance_m" in e.key and "less than or equal to 0.05" in str(e)


def test_unknown_body_reference(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["loads"]["drive"]["body"] = "blok"
    assert "'blok' is not a body" in str(_err(raw, tmp_path))


def test_closed_loop_rejected(design_raw, tmp_path):
    raw = design_raw("oscillator")
    raw["joints"]["rail2"] = dict(raw["joints"]["rail"])
    assert "closed kinematic loops" in str(_err(raw, tmp_path))


def test_toml_syntax_error_has_line(tmp_path):
    p = tmp_path / "broken.toml"
    p.write_text('name = "x"\n[bodies.a\nmass_kg = 1\n')
    with pytest.raises(InputError) as ei:
        load_design(p)
    assert ei.value.line == 2 and "not valid TOML" in str(ei.value)
    assert str(ei.value).startswith(f"{p}:2")


def test_missing_file():
    with pytest.raises(InputError, match="no such design"):
        load_design("does/not/exist.toml")


def test_session_overrides_and_run(tmp_path):
    s = _write(tmp_path, "s.toml", {
        "design": "oscillator",
        "overrides": {"bodies.block.mass_kg": "2 kg", "joints.rail.stiffness": "2e4 N/m"},
        "run": {"duration_s": 0.5},
    })
    sess = load_session(s)
    assert sess.design.bodies["block"].mass_kg == 2.0
    assert sess.design.joints["rail"].dof_values("stiffness") == [2e4]
    assert sess.run.duration_s == 0.5 and sess.run.dt_s == 1e-4
    assert sess.name == "s"


def test_session_bad_override_names_session_file(tmp_path):
    s = _write(tmp_path, "s.toml", {"design": "oscillator", "overrides": {"bodies.blok.mass_kg": 2}})
    with pytest.raises(InputError) as ei:
        load_session(s)
    assert "s.toml" in str(ei.value) and "bodies.blok" in str(ei.value)
    s = _write(tmp_path, "s2.toml", {"design": "oscillator", "overrides": {"bodies.block.mass_kg": -2}})
    with pytest.raises(InputError) as ei:
        load_session(s)
    assert "s2.toml" in str(ei.value) and "greater than 0" in str(ei.value)


def test_session_unknown_design(tmp_path):
    s = _write(tmp_path, "s.toml", {"design": "nope"})
    with pytest.raises(InputError, match="design not found"):
        load_session(s)


def test_mil_is_a_thousandth_of_an_inch():
    """pint's 'mil' is an angle; a clearance of 10 mil is 0.254 mm."""
    assert to_si("10 mil", "m") == pytest.approx(2.54e-4, rel=1e-12)
    assert to_si("4 mils", "m") == pytest.approx(1.016e-4, rel=1e-12)
    assert to_si("3 milliradian", "rad") == pytest.approx(3e-3)  # other units untouched


def test_a_bad_item_of_a_listed_override_is_named(tmp_path):
    """A per-stop list with imperial items works; one bad item is reported as that item of the
    session's override, not as 'expected a number'."""
    good = tmp_path / "good.toml"
    good.write_text(tomli_w.dumps({"design": "ms9e", "overrides": {
        "stops.lateral_clearance_m": ["10 mil", "0.01 in", "0.25 mm"]}}))
    clear = load_session(good).design.contacts["stop_1_lateral_cw"].clearance_m
    assert clear == pytest.approx(2.54e-4, rel=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text(tomli_w.dumps({"design": "ms9e", "overrides": {
        "stops.lateral_clearance_m": ["10 mil", "0.01 in", "-0.2 mm"]}}))
    with pytest.raises(InputError) as e:
        load_session(bad)
    msg = str(e.value)
    assert str(bad) in msg and '"stops.lateral_clearance_m"[2]' in msg and "-0.2 mm" in msg
    assert "greater than or equal to 0" in msg
