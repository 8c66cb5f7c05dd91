"""The wear layer: laws, hardness, depth, junctions/groups, drivers, maps, outputs.

Reference numbers (combustor-data.md, "Wear" and "MS9E results"): Archard K L V / (3 H) with
K = 5e-4, H = 0.78 GPa, 8000 h; fuel nozzle L*V = 37.3 N*cm/s worn over 12.7 mm x 101.6 mm ->
1.78 mm; floating seal L*V = 13.9 N*cm/s over 0.2 x 7.5 in -> 0.034 in (0.86 mm).
"""

import copy
import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from combviz.engine import kernel as K
from combviz.engine.sim import Results, simulate
from combviz.engine.world import matrix_to_quat, principal_frame
from combviz.laws import registry
from combviz.laws import wear as laws
from combviz.outputs import write_outputs
from combviz.design.load import load_design_dict
from combviz.design.model import Component, Material, rpy_matrix
from combviz.wear import (
    DEFAULT_HARDNESS_PA,
    analyse,
    cap_height,
    cap_volume,
    depth_from_volume,
    hours_to_limit,
    load_table,
    read_maps,
    resolve_hardness,
    write_maps,
)
from combviz.wear.hardness import HardnessTable, _load

HOUR = 3600.0
NOZZLE_LV_W = 0.373  # 37.3 N*cm/s
SEAL_LV_W = 0.139  # 13.9 N*cm/s
IN = 0.0254

# --------------------------------------------------------------------------- helpers


def _design(
    contacts: dict,
    components: dict | None = None,
    materials: dict | None = None,
    service_hours=8000.0,
    loads: dict | None = None,
):
    raw = {
        "bodies": {
            "liner": {
                "mass_kg": 20.0,
                "com_m": [0.4, 0.0, 0.0],
                "inertia_kg_m2": {"xx": 0.6, "yy": 4.5, "zz": 4.6},
            }
        },
        "contacts": contacts,
        "components": components or {},
        "materials": materials or {},
        "loads": loads
        if loads is not None
        else {
            "F": {
                "body": "liner",
                "direction": [1.0, 0.0, 0.0],
                "harmonics": [{"amplitude": 1.0, "frequency_hz": 175.0}],
            }
        },
        "run": {"duration_s": 0.2, "dt_s": 1e-4, "service_hours": service_hours},
    }
    return load_design_dict(raw, file=Path("test_wear"))


def _collar(junction="nozzle", group="collar", **wear):
    w = {"side": "a", "component": "nozzle"}
    w.update(wear)
    return {
        "type": "sphere_in_bore",
        "body_a": "ground",
        "body_b": "liner",
        "junction": junction,
        "group": group,
        "a": {"center_m": [0.01, 0.0, 0.0], "radius_m": 0.03},
        "b": {"point_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0], "radius_m": 0.0305},
        "normal": {"law": "linear", "stiffness_n_per_m": 5e7},
        "wear": w,
    }


def _fake(design, t, load, vel, point_a=None, slip=None, window_start=None):
    """A Results whose sampled series are given: load (ns, nc), vel (ns, nc, 3) world, and whose
    exact window sums are those of the same series (every step = every sample)."""
    ns, nc = load.shape
    nb = len(design.bodies) + 1
    bodies = np.zeros((ns, nb, 13))
    bodies[:, 0, 6] = 1.0
    for k, b in enumerate(design.bodies.values()):
        _, rot0 = principal_frame(b.inertia_tensor_assembly())
        bodies[:, k + 1, :3] = b.com_m
        bodies[:, k + 1, 3:7] = matrix_to_quat(rot0)
    co = np.zeros((ns, nc, K.NCO))
    co[:, :, K.CO_FN] = load
    co[:, :, K.CO_V : K.CO_V + 3] = vel
    co[:, :, K.CO_S : K.CO_S + 3] = vel if slip is None else slip
    if point_a is not None:
        co[:, :, K.CO_PA : K.CO_PA + 3] = point_a
        co[:, :, K.CO_PB : K.CO_PB + 3] = point_a
    ws = t[0] if window_start is None else window_start
    m = t >= ws
    acc = np.zeros((nc, K.NAC))
    speed = np.linalg.norm(co[:, :, K.CO_V : K.CO_V + 3], axis=2)
    sspeed = np.linalg.norm(co[:, :, K.CO_S : K.CO_S + 3], axis=2)
    acc[:, K.AC_N] = m.sum()
    acc[:, K.AC_FN] = load[m].sum(0)
    acc[:, K.AC_V] = speed[m].sum(0)
    acc[:, K.AC_S] = sspeed[m].sum(0)
    acc[:, K.AC_FNV] = (load * speed)[m].sum(0)
    acc[:, K.AC_FNS] = (load * sspeed)[m].sum(0)
    dt = float(t[1] - t[0])
    return Results(
        design=design,
        run=design.run,
        dt_s=dt,
        body_names=list(design.bodies),
        contact_names=list(design.contacts),
        contact_groups=[c.group for c in design.contacts.values()],
        load_names=[],
        accel_names=[],
        t_s=t,
        bodies=bodies,
        contacts=co,
        accel_m_s2=np.zeros((ns, 0)),
        loads=np.zeros((ns, 0)),
        acc=acc,
        cycles=np.zeros((1, nc, 3)),
        window_start_s=ws,
        t_end_s=float(t[-1] + dt),
        cycle_s=1 / 175.0,
        steps=ns,
        wall_s=1.0,
    )


def _harmonic(t, mean_speed, f=175.0, direction=(0.0, 1.0, 0.0)):
    """Velocity v(t) = A sin(2 pi f t) d whose sampled mean |v| is mean_speed."""
    s = np.sin(2 * math.pi * f * t)
    return (mean_speed / np.abs(s).mean()) * s[:, None] * np.asarray(direction)[None, :]


T = np.arange(0, 40 / 175.0, 1 / (175.0 * 40))  # 40 whole cycles, 40 samples per cycle

# --------------------------------------------------------------------------- laws


def test_archard_reference_depths():
    """Law + depth formula reproduce the study's two predicted depths."""
    params = {"k": 5e-4, "hardness_pa": 0.78e9}
    load = np.array([162.6])
    v = NOZZLE_LV_W / 162.6
    # the study's V is the sliding velocity: given as the slip (the rubbing velocity, here 0, is
    # not used by default)
    rate = laws.archard(load, np.zeros((1, 2)), np.array([[v * 0.6, v * 0.8]]), params)[0]
    nozzle = Component(footprint_area_m2=0.0127 * 0.1016)
    d = depth_from_volume(rate * 8000 * HOUR, nozzle)
    assert d == pytest.approx(1.78e-3, rel=0.01)
    rate = laws.archard(
        np.array([75.7]), np.zeros((1, 2)), np.array([[SEAL_LV_W / 75.7, 0.0]]), params
    )[0]
    d = depth_from_volume(rate * 8000 * HOUR, Component(footprint_area_m2=(0.2 * IN) * (7.5 * IN)))
    # published 0.034 in = 0.86 mm; with the rounded H = 0.78 GPa it is 0.884 mm
    assert 0.85e-3 <= d <= 0.89e-3


def test_orthotropic_reduces_to_isotropic_and_follows_direction():
    rng = np.random.default_rng(1)
    uv = rng.normal(size=(50, 2)) * 1e-3
    load = rng.uniform(10, 200, 50)
    p = {"k": 5e-4, "hardness_pa": 1e9}
    iso = laws.archard(load, uv, uv, p)
    np.testing.assert_allclose(laws.archard(load, uv, uv, {**p, "k_v": 5e-4}), iso, rtol=1e-15)
    # K(theta) = k_u cos^2 + k_v sin^2: along u -> k_u, along v -> k_v, at 45 deg the mean
    v = np.array([[1e-3, 0.0], [0.0, 1e-3], [1e-3, 1e-3]])
    r = laws.archard(np.full(3, 100.0), v, v, {**p, "k_v": 1e-4})
    speeds = np.linalg.norm(v, axis=1)
    np.testing.assert_allclose(r / (100.0 * speeds / 3e9), [5e-4, 1e-4, 3e-4], rtol=1e-12)


def test_abrasive_and_friction_energy_laws():
    load, uv = np.array([100.0]), np.array([[3e-3, 4e-3]])  # speed 5 mm/s
    theta = math.radians(5)
    r = laws.abrasive(load, uv, uv, {"k": 5e-4, "hardness_pa": 2e9, "roughness_angle_rad": theta})
    assert r[0] == pytest.approx(math.tan(theta) / math.pi * 100 * 5e-3 / 2e9)
    r = laws.abrasive(load, uv, uv, {"k": 5e-4, "hardness_pa": 2e9, "k_abr": 1e-3})
    assert r[0] == pytest.approx(1e-3 * 100 * 5e-3 / 2e9)
    slip = np.array([[0.0, 1e-3]])
    r = laws.friction_energy(load, uv, slip, {"alpha_m3_per_j": 1e-14, "mu": 0.3})
    assert r[0] == pytest.approx(1e-14 * 0.3 * 100 * 1e-3)
    assert {"archard", "abrasive", "friction_energy"} <= set(registry.WEAR_LAWS)


# --------------------------------------------------------------------------- hardness


def test_hardness_tables_interpolate_clamp_and_units(tmp_path):
    hv = 9.80665e6
    t = load_table("hastelloy_x")
    assert t.source and "not" in t.note.lower()  # says the values are approximate
    h, clamped = t.at(293.15)
    assert h == pytest.approx(200 * hv) and not clamped
    # linear between 540 degC (168 HV) and 650 degC (154 HV)
    h, _ = t.at(273.15 + 595.0)
    assert h == pytest.approx(0.5 * (168 + 154) * hv, rel=1e-12)
    h, clamped = t.at(273.15 + 1200)
    assert clamped and h == pytest.approx(41 * hv)
    # the same table in Pa and degF gives the same hardness
    f = tmp_path / "same_in_pa.toml"
    rows = ",".join(
        f"[{float((tk - 273.15) * 9 / 5 + 32)!r}, {float(hp)!r}]"
        for tk, hp in zip(t.temperature_k, t.hardness_pa, strict=True)
    )
    f.write_text(
        f'columns = ["temperature", "hardness"]\nunits = ["degF", "Pa"]\ndata = [{rows}]\n'
        'source = "test"\n'
    )
    t2 = _load(str(f), 0.0)
    assert isinstance(t2, HardnessTable)
    for tk in (400.0, 900.0, 1100.0):
        assert t2.at(tk)[0] == pytest.approx(t.at(tk)[0], rel=1e-9)
    g = tmp_path / "gpa.toml"
    g.write_text(
        'columns = ["hardness", "temperature"]\nunits = ["GPa", "K"]\n'
        "data = [[2.0, 300], [1.0, 1300]]\n"
        'source = "test"\n'
    )
    assert load_table(str(g)).at(800.0)[0] == pytest.approx(1.5e9)


def test_hardness_source_order():
    mats = {
        "hx": {"hardness_table": "hastelloy_x"},
        "fixed": {"hardness_pa": "300 HV"},
        "plain": {},
    }
    base = {
        "type": "sphere_plane",
        "body_a": "liner",
        "body_b": "ground",
        "a": {"center_m": [0.0, 0.0, 0.0], "radius_m": 0.01},
        "b": {"point_m": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]},
        "normal": {"law": "linear", "stiffness_n_per_m": 1e6},
    }
    cs = {
        "own": {
            **base,
            "materials": ["hx", "hx"],
            "wear": {"hardness_pa": "1 GPa", "temperature_k": "800 degC"},
        },
        "table": {**base, "materials": ["hx", "fixed"], "wear": {"temperature_k": "800 degC"}},
        "fixed": {**base, "materials": ["fixed", "hx"], "wear": {}},
        "no_temp": {**base, "materials": ["hx", "hx"], "wear": {}},
        "none": {**base, "wear": {}},
        "plain": {**base, "materials": ["plain", "plain"], "wear": {"side": "b"}},
    }
    d = _design(cs, materials=mats)
    h = {n: resolve_hardness(d, d.contacts[n]) for n in cs}
    assert h["own"].value_pa == 1e9 and "wear.hardness_pa" in h["own"].source
    assert h["table"].value_pa == pytest.approx(load_table("hastelloy_x").at(1073.15)[0])
    assert "hastelloy_x" in h["table"].source
    assert h["fixed"].value_pa == pytest.approx(300 * 9.80665e6)
    for n in ("no_temp", "none", "plain"):
        assert h[n].value_pa == DEFAULT_HARDNESS_PA == 0.78e9
        assert "back-computed" in h[n].source
    assert "temperature_k is not given" in h["no_temp"].source
    with pytest.raises(ValueError, match="not found"):
        Material(hardness_table="no_such_alloy")


# --------------------------------------------------------------------------- depth geometry


def test_crowned_depth_against_spherical_cap():
    r = 0.005
    for h in (1e-5, 2e-4, 1e-3, 4e-3):
        # cap volume by direct integration of the sphere's slices: pi (R^2 - z^2) dz, z in [R-h, R]
        z = np.linspace(r - h, r, 20001)
        vol = np.trapezoid(math.pi * (r * r - z * z), z)
        assert cap_volume(h, r) == pytest.approx(vol, rel=1e-6)
        assert cap_height(vol, r) == pytest.approx(h, rel=1e-6)
        assert depth_from_volume(vol, Component(crown_radius_m=r)) == pytest.approx(h, rel=1e-6)
        # the small-cap form h = sqrt(V / (pi R)) holds while h << R
        assert math.sqrt(vol / (math.pi * r)) == pytest.approx(h, rel=0.6 * h / r + 1e-6)


def test_hours_to_limit_footprint_linear_crown_sqrt():
    rate = 1e-11  # m^3/h
    foot = Component(limit_m=1e-3, footprint_area_m2=1e-4)
    crown = Component(limit_m=2e-4, crown_radius_m=0.01)
    for comp in (foot, crown):
        t_lim = hours_to_limit(rate, comp)
        assert depth_from_volume(rate * t_lim, comp) == pytest.approx(comp.limit_m, rel=1e-9)
    # footprint: depth doubles with hours; crown: quadrupling hours ~doubles depth
    assert depth_from_volume(2 * rate * 100, foot) == pytest.approx(
        2 * depth_from_volume(rate * 100, foot)
    )
    d1, d4 = depth_from_volume(rate * 10, crown), depth_from_volume(rate * 40, crown)
    assert d4 / d1 == pytest.approx(2.0, rel=2e-3)  # exactly 2 for h << R (here h/R ~ 1 %)


# --------------------------------------------------------------------------- analysis


def _nozzle_results(service_hours=8000.0, split=(0.5, 0.5)):
    comps = {"nozzle": {"limit_m": "0.06 in", "footprint_area_m2": 0.0127 * 0.1016}}
    d = _design(
        {"collar_fwd": _collar(), "collar_aft": _collar()}, comps, service_hours=service_hours
    )
    load = np.column_stack([np.full(len(T), 162.6 * s) for s in split])
    vel = np.stack([_harmonic(T, NOZZLE_LV_W / 162.6)] * 2, axis=1)
    return _fake(d, T, load, vel)


def test_analyse_reference_nozzle_junction_and_interval():
    w = analyse(_nozzle_results())
    j = w.junctions["nozzle"]
    assert j["contacts"] == ["collar_fwd", "collar_aft"]
    assert j["mean_load_n"] == pytest.approx(162.6)
    assert j["mean_lv_w"] == pytest.approx(NOZZLE_LV_W, rel=1e-9)
    assert j["mean_rubbing_velocity_m_s"] == pytest.approx(0.23e-2, rel=0.01)
    assert j["wear_depth_mm"] == pytest.approx(1.78, rel=0.01)
    # limit 1.52 mm < 1.78 mm at 8000 h: the interval is shorter, set by this junction
    assert w.inspection_interval_h == pytest.approx(8000 * 1.524 / j["wear_depth_mm"], rel=1e-9)
    assert w.interval_set_by["junction"] == "nozzle" and w.interval_set_by["component"] == "nozzle"
    g = w.groups["collar"]
    for k in (
        "mean_load_n",
        "mean_rubbing_velocity_m_s",
        "mean_lv_w",
        "wear_rate_mm3_per_h",
        "wear_depth_mm",
        "service_hours",
        "limit_mm",
        "hours_to_limit",
        "driver",
    ):
        assert k in g
    assert g["hours_to_limit"] == pytest.approx(w.inspection_interval_h)
    r = w.contact("collar_fwd")
    assert r["rate_method"] == "exact" and abs(r["sampled_rate_rel_diff"]) < 1e-9
    assert "back-computed" in r["hardness_source"]


def test_wear_never_decreases_with_hours():
    prev = None
    for h in (1.0, 100.0, 2000.0, 8000.0, 30000.0):
        w = analyse(_nozzle_results(service_hours=h))
        j = w.junctions["nozzle"]
        cur = (j["wear_volume_mm3"], j["wear_depth_mm"])
        assert w.groups["collar"]["service_hours"] == h
        if prev is not None:
            assert cur[0] >= prev[0] and cur[1] >= prev[1]
        prev = cur
        assert j["hours_to_limit"] == pytest.approx(
            analyse(_nozzle_results()).junctions["nozzle"]["hours_to_limit"]
        )


def test_driver_velocity_vs_load():
    # A: moderate load, fast harmonic rubbing at 175 Hz; B: high load, slow 5 Hz drift
    comps = {"c": {"limit_m": 1e-3, "footprint_area_m2": 1e-4}}
    cs = {n: _collar(junction=n, group=n, component="c") for n in ("a", "b", "c")}
    d = _design(cs, comps)
    load = np.column_stack([np.full(len(T), 50.0), np.full(len(T), 400.0), np.full(len(T), 100.0)])
    vel = np.stack([_harmonic(T, 4e-3), _harmonic(T, 3e-4, f=5.0), _harmonic(T, 1e-3)], axis=1)
    w = analyse(_fake(d, T, load, vel))
    a, b = w.junctions["a"]["driver_basis"], w.junctions["b"]["driver_basis"]
    assert a["driver"] == "velocity" and b["driver"] == "load"
    assert a["dominant_hz"] == pytest.approx(175.0, rel=0.02) and a["harmonic_fraction"] > 0.99
    assert a["load_ratio"] == pytest.approx(0.5) and a["velocity_ratio"] == pytest.approx(
        4.0, rel=1e-6
    )
    assert b["dominant_hz"] < 20 and b["load_ratio"] == pytest.approx(4.0)
    # amplitude of v = A sin(2 pi f t): A / (2 pi f)
    amp_v = 4e-3 / np.abs(np.sin(2 * math.pi * 175 * T)).mean()
    assert a["rubbing_amplitude_m"] == pytest.approx(amp_v / (2 * math.pi * 175), rel=0.02)
    assert w.groups["a"]["driver"] == "velocity" and w.groups["b"]["driver"] == "load"


def test_registered_wear_law_from_design():
    def double_archard(load, rub, slip, params):
        return 2 * laws.archard(load, rub, slip, params)

    registry.register_wear_law("double_archard", double_archard)
    try:
        comps = {"nozzle": {"limit_m": 1e-3, "footprint_area_m2": 1e-3}}
        d = _design({"x": _collar(law="double_archard"), "y": _collar(junction="y")}, comps)
        load = np.full((len(T), 2), 100.0)
        vel = np.stack([_harmonic(T, 1e-3)] * 2, axis=1)
        w = analyse(_fake(d, T, load, vel))
        x, y = w.contact("x"), w.contact("y")
        assert x["rate_method"] == "sampled" and x["law"] == "double_archard"
        assert x["wear_rate_mm3_per_h"] == pytest.approx(2 * y["wear_rate_mm3_per_h"], rel=1e-9)
    finally:
        registry.WEAR_LAWS.pop("double_archard")
    with pytest.raises(Exception, match="unknown wear law"):
        _design({"x": _collar(law="double_archard")})


def test_velocity_taken_in_the_turned_body_frame():
    """A body turned 90 deg about x: world z is its own y (the map's u), world y its -z (v)."""
    cs = {
        n: _collar(junction=n, side="b", k_v=1e-4, map={**_mapped(), "body": "b"}) for n in "pq"
    }
    d = _design(cs, {"nozzle": {"limit_m": 1e-3, "footprint_area_m2": 1e-4}})
    vel = np.stack([_harmonic(T, 1e-3, direction=(0, 0, 1)), _harmonic(T, 1e-3)], axis=1)
    res = _fake(d, T, np.full((len(T), 2), 100.0), vel)
    _, rot0 = principal_frame(d.bodies["liner"].inertia_tensor_assembly())
    res.bodies[:, 1, 3:7] = matrix_to_quat(rpy_matrix((math.pi / 2, 0, 0)) @ rot0)
    w = analyse(res)
    p, q = w.contact("p"), w.contact("q")
    iso = 5e-4 * p["mean_lv_w"] / (3 * p["hardness_pa"]) * HOUR * 1e9
    assert p["wear_rate_mm3_per_h"] == pytest.approx(iso, rel=1e-9)  # along u: k_u = k
    assert q["wear_rate_mm3_per_h"] == pytest.approx(iso / 5, rel=1e-9)  # along v: k_v = k / 5


# --------------------------------------------------------------------------- maps


def _mapped(surface="", origin=(0.0, 0.0, 0.0), **kw):
    m = {
        "body": "a",
        "origin_m": list(origin),
        "u_axis": [0.0, 1.0, 0.0],
        "v_axis": [0.0, 0.0, 1.0],
        "size_m": [0.02, 0.02],
        "cells": [41, 31],
        "surface": surface,
    }
    m.update(kw)
    return m


def test_map_integrates_to_worn_volume_and_shared_surface_adds(tmp_path):
    comps = {"nozzle": {"limit_m": 1e-3, "footprint_area_m2": 1e-4}}
    cs = {
        "p": _collar(junction="p", map=_mapped()),
        "q": _collar(junction="q", map=_mapped(surface="land", patch_radius_m=2e-3)),
        "r": _collar(junction="r", map=_mapped(surface="land", origin=(0.0, 0.1, 0.0))),
    }
    d = _design(cs, comps)
    n = len(T)
    load = np.column_stack([np.full(n, 100.0), np.full(n, 50.0), np.full(n, 80.0)])
    vel = np.stack([_harmonic(T, 1e-3)] * 3, axis=1)
    pts = np.zeros((n, 3, 3))
    pts[:, 0, 1] = 2e-3 * np.sin(2 * math.pi * 175 * T)  # p sweeps +-2 mm along u
    pts[:, 1, 1], pts[:, 1, 2] = -5e-3, 3e-3
    pts[:, 2, 1] = 4e-3
    w = analyse(_fake(d, T, load, vel, point_a=pts))
    vol = {c: w.contact(c)["wear_volume_mm3"] * 1e-9 for c in cs}
    mp, land = w.maps["p"], w.maps["land"]
    cell = lambda m: (m["size_m"][0] / m["cells"][0]) * (m["size_m"][1] / m["cells"][1])  # noqa: E731
    assert mp["depth_m"].shape == (41, 31)
    assert mp["depth_m"].sum() * cell(mp) == pytest.approx(vol["p"], rel=1e-9)
    assert land["contacts"] == ["q", "r"] and land["defined_by"] == "q"
    assert land["depth_m"].sum() * cell(land) == pytest.approx(vol["q"] + vol["r"], rel=1e-9)
    # the patch of p is spread along u around u = 0 (its sweep), centred in v
    prof = mp["depth_m"].sum(axis=1)
    assert prof.argmax() in (0, 1, 2, 38, 39, 40) or abs(np.average(mp["u_m"], weights=prof)) < 1e-4
    f = write_maps(w, tmp_path / "wear_maps.npz")
    back = read_maps(f)
    np.testing.assert_array_equal(back["land"]["depth_m"], land["depth_m"])
    assert back["land"]["body"] == "ground" and back["land"]["contacts"] == ["q", "r"]


def _tripod_raw():
    ball = {
        "type": "sphere_plane",
        "body_a": "plate",
        "body_b": "ground",
        "materials": ["steel", "steel"],
        "b": {"point_m": [0.0, 0.0, -0.005], "normal": [0.0, 0.0, 1.0]},
        "normal": {"law": "hertz", "damping_n_s_per_m": 300.0},
        "friction": {"law": "bristle", "mu_static": 0.3, "stiffness_n_per_m": 1e7},
    }
    c1, c2, c3 = [0.04, 0.0, 0.0], [-0.02, 0.034641, 0.0], [-0.02, -0.034641, 0.0]
    grid = {
        "u_axis": [1.0, 0.0, 0.0],
        "v_axis": [0.0, 1.0, 0.0],
        "size_m": [4e-4, 4e-4],
        "cells": [41, 41],
    }
    return {
        "materials": {"steel": {"youngs_modulus_pa": 200e9, "poisson_ratio": 0.3}},
        "bodies": {
            "plate": {
                "mass_kg": 2.0,
                "com_m": [0.0, 0.0, 0.01],
                "inertia_kg_m2": {"xx": 1.2e-3, "yy": 1.3e-3, "zz": 2.2e-3},
            }
        },
        "contacts": {
            "ball_1": {
                **copy.deepcopy(ball),
                "a": {"center_m": c1, "radius_m": 0.005},
                "wear": {
                    "side": "b",
                    "map": {"body": "b", "origin_m": [0.04, 0.0, -0.005], **grid},
                },
            },
            "ball_2": {
                **copy.deepcopy(ball),
                "a": {"center_m": c2, "radius_m": 0.005},
                "wear": {
                    "side": "a",
                    "k_v": 1e-4,
                    "map": {"body": "a", "origin_m": [-0.02, 0.034641, -0.005], **grid},
                },
            },
            "ball_3": {
                **copy.deepcopy(ball),
                "a": {"center_m": c3, "radius_m": 0.005},
                "wear": {"law": "abrasive", "params": {"roughness_angle_rad": 0.05}},
            },
        },
        "loads": {
            "preload": {
                "body": "plate",
                "direction": [0.0, 0.0, -1.0],
                "frame": "world",
                "static": 30.0,
                "ramp": False,
            },
            "shake": {
                "body": "plate",
                "direction": [1.0, 0.3, 0.0],
                "frame": "world",
                "harmonics": [{"amplitude": 20.0, "frequency_hz": 175.0}],
            },
        },
        "run": {"duration_s": 0.1, "dt_s": 1e-4, "ramp_s": 0.02, "steady_window_s": 0.04},
    }


def _rotate_raw(raw, r):
    rot = lambda v: (r @ np.asarray(v, float)).tolist()  # noqa: E731
    raw["gravity"] = {"vector_m_s2": rot([0.0, 0.0, -9.80665])}
    for b in raw["bodies"].values():
        b["com_m"] = rot(b["com_m"])
        b["inertia_axes_rpy_rad"] = [
            math.atan2(r[2, 1], r[2, 2]),
            -math.asin(r[2, 0]),
            math.atan2(r[1, 0], r[0, 0]),
        ]
    for c in raw["contacts"].values():
        c["a"]["center_m"] = rot(c["a"]["center_m"])
        c["b"]["point_m"] = rot(c["b"]["point_m"])
        c["b"]["normal"] = rot(c["b"]["normal"])
        m = c["wear"].get("map")
        if m:
            for k in ("origin_m", "u_axis", "v_axis"):
                m[k] = rot(m[k])
    for ld in raw["loads"].values():
        ld["direction"] = rot(ld["direction"])
    return raw


def test_map_frame_independence():
    """The same assembly rotated as a whole gives the same wear and the same maps."""
    r = rpy_matrix((0.4, -0.7, 1.1))
    base = analyse(simulate(load_design_dict(_tripod_raw(), file=Path("tripod"))))
    turned = analyse(
        simulate(load_design_dict(_rotate_raw(_tripod_raw(), r), file=Path("tripod_r")))
    )
    for c in ("ball_1", "ball_2", "ball_3"):
        a, b = base.contact(c), turned.contact(c)
        assert a["wear_rate_mm3_per_h"] > 0
        assert b["wear_rate_mm3_per_h"] == pytest.approx(a["wear_rate_mm3_per_h"], rel=1e-6)
    for m in ("ball_1", "ball_2"):
        d0, d1 = base.maps[m]["depth_m"], turned.maps[m]["depth_m"]
        assert d0.max() > 0
        np.testing.assert_allclose(d1, d0, rtol=1e-6, atol=1e-9 * d0.max())  # measured ~1e-12
    # the orthotropic contact (k_u = 5e-4, k_v = 1e-4) is direction dependent: its rate lies
    # between the all-v and the all-u (isotropic k_u) rates
    o = base.contact("ball_2")
    assert o["rate_method"].startswith("exact L*V x")
    iso = 5e-4 * o["mean_lv_w"] / (3 * o["hardness_pa"]) * HOUR * 1e9
    assert 0.2 * iso < o["wear_rate_mm3_per_h"] < 0.99 * iso


# --------------------------------------------------------------------------- outputs


def test_outputs_with_wear(design_raw, tmp_path):
    raw = design_raw("liner_tp_demo")
    raw["run"].update(duration_s=0.05, ramp_s=0.01, steady_window_s=0.03)
    res = simulate(load_design_dict(raw, file=Path("demo")))
    out = tmp_path / "out"
    summ = write_outputs(res, out)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["inspection_interval_h"] == pytest.approx(summ["inspection_interval_h"])
    for k in (
        "inspection_interval_h",
        "interval_set_by",
        "groups",
        "components",
        "junctions",
        "wear_model",
    ):
        assert k in on_disk
    assert "factor 3" in on_disk["wear_model"]["note"]
    keys = {
        "mean_load_n",
        "mean_rubbing_velocity_m_s",
        "mean_lv_w",
        "wear_rate_mm3_per_h",
        "wear_depth_mm",
        "service_hours",
        "limit_mm",
        "hours_to_limit",
        "driver",
    }
    for g in ("finger", "collar", "seal", "stop_axial", "stop_lateral"):
        assert keys <= set(on_disk["groups"][g])
    assert on_disk["groups"]["stop_lateral"]["wear_rate_mm3_per_h"] is None
    assert on_disk["groups"]["finger"]["driver"] in ("load", "velocity")
    assert on_disk["junctions"]["floating_seal"]["contacts"] == [
        f"seal_{i:02d}" for i in range(1, 9)
    ]
    rows = list(csv.DictReader((out / "contacts.csv").read_text().splitlines()))
    assert len(rows) == 60
    f1 = next(r for r in rows if r["contact"] == "finger_01")
    for k in (
        "group",
        "position_x_m",
        "mean_load_n",
        "mean_rubbing_velocity_m_s",
        "mean_slip_velocity_m_s",
        "mean_lv_w",
        "wear_rate_mm3_per_h",
        "wear_volume_mm3",
        "wear_depth_mm",
        "hours_to_limit",
        "driver",
        "hardness_source",
    ):
        assert f1[k] != "", k
    maps = read_maps(out / "wear_maps.npz")
    land = maps["hula_land"]
    assert land["body"] == "tp" and len(land["contacts"]) == 44
    cell = (land["size_m"][0] / land["cells"][0]) * (land["size_m"][1] / land["cells"][1])
    fingers = sum(float(r["wear_volume_mm3"]) for r in rows if r["contact"].startswith("finger"))
    assert land["depth_m"].sum() * cell * 1e9 == pytest.approx(
        fingers, rel=1e-4
    )  # csv has 6 digits
