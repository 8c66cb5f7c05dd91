"""The life readings (``combviz.wear.life``) on figures built by hand: the exact wear rate
against the study's own numbers, the worst junction, a component's reading under each depth
basis, its status against its part, and the inspection interval with what sets it.

Expected values come from the reference data or from arithmetic written out here, not from
combviz: a rate without the 3 of K L V / (3 H), a basis that reads the wrong junction, an
interval that takes the largest hours, a part check with the wrong comparison fail here."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from combviz.wear import life

IN = 0.0254
HOUR = 3600.0


# --------------------------------------------------------------------------- the exact rate
def test_archard_rate_gives_the_studys_nozzle_depth():
    """The study's nozzle (reference data): L*V = 37.3 N cm/s, K = 5e-4, H = 0.78 GPa, worn over
    a 90 degree arc about 4 in long and 0.50 in wide, predicted 0.07 in (1.78 mm) after 8000 h.
    K <L V> / (3 H) * 8000 h over that footprint: 1.78 mm within 2 % (the table's L*V is given
    to 3 figures, the arc as "about 4 in")."""
    params = {"k": 5e-4, "hardness_pa": 0.78e9}
    rate = life.exact_rate("archard", params, 0.0, 0.373)  # the study's V: the sliding one
    depth = rate * 8000 * HOUR / (4 * IN * 0.50 * IN)
    assert depth == pytest.approx(0.07 * IN, rel=0.02, abs=0)


def test_exact_rate_of_each_law_and_the_slip_product():
    """Archard and abrasion on <L V_slip> by default (<L V_rub> only with the opt-in
    velocity = "rubbing"; abrasion without the 3: K L V / H), friction energy on <L V_slip>
    with alpha mu; an orthotropic Archard (k_v != k) has no exact rate (its K depends
    on the direction), nor has a law that is not built in."""
    h = 2.0e9
    assert life.exact_rate("archard", {"k": 3e-4, "hardness_pa": h}, 2.0, 5.0) == pytest.approx(
        3e-4 * 5.0 / (3 * h), rel=1e-12, abs=0)
    assert life.exact_rate("archard", {"k": 3e-4, "hardness_pa": h, "velocity": "rubbing"}, 2.0,
                           5.0) == pytest.approx(3e-4 * 2.0 / (3 * h), rel=1e-12, abs=0)
    assert life.exact_rate("archard", {"k": 3e-4, "k_v": 3e-4, "hardness_pa": h}, 2.0, 5.0) == \
        pytest.approx(2.5e-13, rel=1e-12, abs=0)
    assert life.exact_rate("archard", {"k": 3e-4, "k_v": 6e-4, "hardness_pa": h}, 2.0, 5.0) is None
    assert life.exact_rate("abrasive", {"k_abr": 1e-3, "hardness_pa": h}, 2.0, 5.0) == \
        pytest.approx(1e-3 * 5.0 / h, rel=1e-12, abs=0)
    assert life.exact_rate("friction_energy", {"alpha_m3_per_j": 1e-14, "mu": 0.5}, 2.0, 5.0) == \
        pytest.approx(1e-14 * 0.5 * 5.0, rel=1e-12, abs=0)
    assert life.exact_rate("my_law", {"k": 1.0, "hardness_pa": h}, 2.0, 5.0) is None


# --------------------------------------------------------------------------- junctions
def _j(hours, depth, rate):
    return {"hours_to_limit": hours, "wear_depth_mm": depth, "wear_rate_mm3_per_h": rate}


def test_worst_junction_is_first_to_its_limit_else_deepest_else_fastest():
    js = {"a": _j(900.0, 0.1, 1.0), "b": _j(500.0, 0.05, 0.5), "c": _j(None, 0.9, 9.0)}
    assert life.worst_junction(js) == "b"  # first to its limit, though not the deepest
    js = {"a": _j(None, 0.1, 5.0), "b": _j(None, 0.3, 1.0), "c": _j(None, None, 9.0)}
    assert life.worst_junction(js) == "b"  # no limit reached: the deepest
    js = {"a": _j(None, None, 2.0), "b": _j(None, None, 3.0)}
    assert life.worst_junction(js) == "b"  # neither: the fastest wearing


# --------------------------------------------------------------------------- readings
def _comp(area=1e-4, limit=1e-3, crown=None):
    return SimpleNamespace(footprint_area_m2=area, limit_m=limit, crown_radius_m=crown,
                           part_size_m=None)


WORST = {"wear_depth_mm": 0.8, "hours_to_limit": 3000.0}


def test_component_basis_reads_the_mean_junction_over_its_footprint():
    """Mean junction volume 2e-8 m^3 over 1e-4 m^2: 0.2 mm; rate 1e-12 m^3/h to a 1 mm limit
    (1e-7 m^3): 1e5 h."""
    r = life.reading("component", _comp(), 2e-8, 1e-12, WORST)
    assert r["applied"] == "component"
    assert r["depth_mm"] == pytest.approx(0.2, rel=1e-12, abs=0)
    assert r["hours"] == pytest.approx(1e5, rel=1e-12, abs=0)
    assert (r["mean_depth_mm"], r["mean_hours"]) == (r["depth_mm"], r["hours"])


def test_worst_junction_basis_reads_the_worst_junction():
    r = life.reading("worst_junction", _comp(), 2e-8, 1e-12, WORST)
    assert r["applied"] == "worst_junction"
    assert (r["depth_mm"], r["hours"]) == (0.8, 3000.0)
    assert r["mean_depth_mm"] == pytest.approx(0.2, rel=1e-12, abs=0)  # reported beside it


def test_a_crown_or_no_footprint_keeps_the_per_junction_criterion():
    crowned = _comp(area=None, crown=5e-3)
    r = life.reading("component", crowned, 2e-8, 1e-12, WORST)
    assert r["applied"] == "per_junction" and (r["depth_mm"], r["hours"]) == (0.8, 3000.0)
    assert r["mean_depth_mm"] is None and r["mean_hours"] is None
    r = life.reading("component", None, 2e-8, 1e-12, WORST)
    assert r["applied"] == "worst_junction" and r["depth_mm"] == 0.8
    r = life.reading("component", _comp(area=None), 2e-8, 1e-12, WORST)
    assert r["applied"] == "worst_junction" and r["hours"] == 3000.0


# --------------------------------------------------------------------------- part status
def _c(part, lim, d, hours=1234.0, depth=None, through=5678.0):
    return {"part_size_mm": part, "limit_mm": lim, "worst_junction_wear_depth_mm": d,
            "worst_junction": "j7", "hours_to_limit": hours, "hours_to_wear_through": through,
            "wear_depth_mm": d if depth is None else depth}


def test_a_depth_at_the_part_is_worn_through_with_its_hour():
    """A depth reaching the part (the analysis passes it clipped: = part) is worn through, and
    the status names the hour it wears through, never the depth past the part."""
    s = life.part_status("stop", _c(25.0, 1.5, 25.0), 8000.0)
    assert s["exceeds_part"] is True
    assert s["status"].startswith("stop: worn through at 5,678 h (junction j7, its 25 mm part")
    assert "1.5 mm limit is reached at 1,234 h" in s["status"]
    s = life.part_status("stop", _c(25.0, 1.5, 25.0, hours=math.inf), 8000.0)
    assert s["status"].endswith("reached at -")


def test_within_the_part_no_status_and_the_edge_is_worn_through():
    assert life.part_status("nozzle", _c(6.0, 1.52, 1.2), 8000.0) == {"exceeds_part": False,
                                                                        "status": None}
    # reaching the wall is wearing through it (>=, not >)
    assert life.part_status("nozzle", _c(6.0, 1.52, 6.0), 8000.0)["exceeds_part"] is True
    assert life.part_status("nozzle", _c(6.0, 1.52, 5.999), 8000.0)["exceeds_part"] is False


def test_no_limit_and_no_part():
    s = life.part_status("seal", _c(None, None, 0.4), 8000.0)
    assert s["exceeds_part"] is None
    assert s["status"] == ("seal: no wear limit — depth 0.4 mm after 8,000 h is not checked "
                           "against a limit or a part size")
    s = life.part_status("seal", _c(3.0, None, 0.4), 8000.0)
    assert s["status"].endswith("not checked against a limit") and s["exceeds_part"] is False
    s = life.part_status("seal", _c(3.0, None, 3.0), 8000.0)
    assert s["status"].startswith("seal: no limit — worn through at 5,678 h (junction j7; part 3 mm")
    s = life.part_status("seal", _c(None, None, None, depth=None), 8000.0)
    assert "depth unknown" in s["status"]


def test_a_limit_deeper_than_the_part_is_said():
    s = life.part_status("lug", _c(2.0, 3.0, 0.5), 8000.0)
    assert s["status"] == "lug: its limit 3 mm is deeper than the part (2 mm)"
    s = life.part_status("lug", _c(2.0, 2.0, 0.5), 8000.0)
    assert s["status"] is None
    s = life.part_status("lug", _c(2.0, 3.0, 2.0), 8000.0)  # both: worn through, limit too deep
    assert s["status"].startswith("lug: worn through at 5,678 h (junction j7, its 2 mm part")
    assert s["status"].endswith("; its limit 3 mm is deeper than the part (2 mm)")


# --------------------------------------------------------------------------- interval
def _comps():
    def comp(h_comp, h_worst, applied, jn, junctions):
        return {"by_basis": {"component": {"hours_to_limit": h_comp, "applied": applied,
                                           "wear_depth_mm": 0.5},
                             "worst_junction": {"hours_to_limit": h_worst,
                                                "applied": "worst_junction",
                                                "wear_depth_mm": 0.9}},
                "worst_junction": jn, "junctions": junctions, "limit_mm": 1.5}
    comps = {"nozzle": comp(6800.0, 4900.0, "component", "n1", ["n1", "n2"]),
             "seal": comp(7000.0, 4000.0, "component", "s1", ["s1", "s2"]),
             "hula": comp(None, None, "per_junction", "f3", ["f1", "f3"])}
    jout = {n: {"group": g, "contacts": [n + "_c"]}
            for n, g in (("n1", "nozzle_liner"), ("n2", "nozzle_liner"), ("s1", "floating_seal"),
                         ("s2", "floating_seal"),
                         ("f1", "hula_top"), ("f3", "hula_side"))}
    return comps, jout


def test_interval_is_the_least_hours_and_names_what_sets_it():
    comps, jout = _comps()
    iv = life.interval("component", comps, jout)
    assert iv["hours"] == 6800.0
    sb = iv["set_by"]
    assert (sb["component"], sb["junction"], sb["group"]) == ("nozzle", "n1", "nozzle_liner")
    assert sb["junctions"] == ["n1", "n2"] and sb["applied"] == "component"
    assert sb["limit_mm"] == 1.5 and sb["wear_depth_mm_at_service_hours"] == 0.5
    assert sb["contacts"] == ["n1_c"] and sb["basis"] == "component"
    assert "component 'nozzle' (its 2 junctions' total worn volume" in sb["text"]
    # the other basis: the seal's worst junction comes first
    iv = life.interval("worst_junction", comps, jout)
    assert iv["hours"] == 4000.0 and iv["set_by"]["junction"] == "s1"
    assert iv["set_by"]["junctions"] == ["s1"]
    assert iv["set_by"]["text"].startswith("junction 's1' (group 'floating_seal', component "
                                           "'seal') reaches its 1.5 mm limit first")


def test_no_component_reaches_a_limit():
    comps, jout = _comps()
    for c in comps.values():
        for b in c["by_basis"].values():
            b["hours_to_limit"] = None
    assert life.interval("component", comps, jout) == {"hours": None, "set_by": None}


def test_depth_bases():
    assert life.DEPTH_BASES == ("component", "worst_junction")
    assert np.isclose(life.to_mm(1.5e-3), 1.5) and life.to_mm(None) is None
