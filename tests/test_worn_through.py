"""Worn through is a result (issue 21 item 6): a depth that reaches its part's thickness or
travel ends the part's life at that hour, every depth shown is clipped at the part, and the
interval is the least over the parts of (hours to the limit, hours to wear through).

The truths are arithmetic written out here (a footprint wears V / A, so it reaches a part of
thickness s after A s / rate hours; a crown of radius R reaches a cap height h at
pi h^2 (R - h/3) / rate), not combviz's figures.  Planted bugs these catch: the clip dropped
(depth > part passes through), ">" instead of ">=" (a depth exactly at the part is not worn
through), the wear-through hour taken at the limit instead of the part, the interval taking
only the limit hours, and a check that does not look at a table's depths."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from combviz.wear import life

HOUR = 3600.0


def _foot(area=4e-4, limit=1.5e-3, part=25e-3):
    return SimpleNamespace(footprint_area_m2=area, limit_m=limit, crown_radius_m=None,
                           part_size_m=part)


def test_a_depth_reaching_the_part_is_worn_through_and_clipped():
    assert life.worn_through(25.0, 25.0) is True        # at the part: worn through (>=)
    assert life.worn_through(24.999, 25.0) is False
    assert life.worn_through(127.0, 25.0) is True
    assert life.worn_through(3.0, None) is None and life.worn_through(None, 25.0) is None
    assert life.clip_depth(127.0, 25.0) == 25.0          # the MS9E-U's worst stop, on its block
    assert life.clip_depth(3.0, 25.0) == 3.0
    assert life.clip_depth(127.0, None) == 127.0         # no part: nothing to clip against


def test_hours_to_wear_through_a_footprint_and_a_crown():
    """Footprint 4 cm^2, 25 mm block, 1e-7 m^3/h: A s / rate = 4e-4 * 0.025 / 1e-7 = 100 h
    (the limit, 1.5 mm, would give 6 h: a bug reading the limit shows).  Crown R = 37.3 mm,
    a 0.5 mm coating: pi h^2 (R - h/3) / rate."""
    assert life.hours_to_wear_through(1e-7, _foot()) == pytest.approx(100.0, rel=1e-12)
    assert life.hours_to_wear_through(0.0, _foot()) == math.inf
    assert life.hours_to_wear_through(1e-7, _foot(part=None)) is None
    crown = SimpleNamespace(footprint_area_m2=None, limit_m=0.2e-3, crown_radius_m=37.3e-3,
                            part_size_m=0.5e-3)
    h, r = 0.5e-3, 37.3e-3
    assert life.hours_to_wear_through(1e-10, crown) == pytest.approx(
        math.pi * h * h * (r - h / 3) / 1e-10, rel=1e-12)


def test_through_reading_of_a_stop_worn_past_its_block():
    """The MS9E-U's liner stop: 127 mm 'worn' on a 25 mm block after 8000 h means a rate of
    127 mm x A per 8000 h: it wears through at 8000 x 25 / 127 = 1575 h; shown at 25 mm."""
    comp = _foot()
    rate = 127e-3 * comp.footprint_area_m2 / 8000.0
    r = life.through_reading(comp, 127.0, rate, 8000.0)
    assert r["depth_mm"] == 25.0 and r["worn_through"] is True
    assert r["worn_through_at_h"] == pytest.approx(8000.0 * 25.0 / 127.0, rel=1e-12)
    assert r["part_size_mm"] == pytest.approx(25.0, rel=1e-12)
    r = life.through_reading(comp, 3.0, rate, 8000.0)  # not yet through: its hour still known
    assert r["worn_through"] is False and r["worn_through_at_h"] is None
    assert r["hours_to_wear_through"] == pytest.approx(1575.0, rel=1e-3)


def test_the_component_reading_clips_and_flags():
    """Mean junction volume 2e-5 m^3 over 4e-4 m^2: 50 mm raw on a 25 mm block -> 25 mm, worn
    through at A s / rate = 4e-4 * 0.025 / 2.5e-9 = 4000 h."""
    worst = {"wear_depth_mm": 60.0, "hours_to_limit": 100.0, "worn_through": True,
             "worn_through_at_h": 3000.0, "hours_to_wear_through": 3000.0}
    r = life.reading("component", _foot(), 2e-5, 2.5e-9, worst, 8000.0)
    assert r["depth_mm"] == 25.0 and r["mean_depth_mm"] == 25.0 and r["worn_through"] is True
    assert r["hours_to_wear_through"] == pytest.approx(4000.0, rel=1e-12)
    r = life.reading("worst_junction", _foot(), 2e-5, 2.5e-9, worst, 8000.0)
    assert r["depth_mm"] == 25.0 and r["worn_through_at_h"] == 3000.0


def _comps(limit_h, through_h, part=25.0, lim=1.5):
    bb = {"hours_to_limit": limit_h, "hours_to_wear_through": through_h, "applied": "component",
          "wear_depth_mm": part,
          "worn_through": through_h is not None and through_h < 8000.0,
          "worn_through_at_h": through_h if through_h is not None and through_h < 8000.0
          else None}
    comps = {"stop": {"by_basis": {"component": bb, "worst_junction": bb}, "worst_junction": "s1",
                      "junctions": ["s1"], "limit_mm": lim, "part_size_mm": part},
             "nozzle": {"by_basis": {"component": {"hours_to_limit": 6000.0, "applied": "component",
                                                   "hours_to_wear_through": None,
                                                   "wear_depth_mm": 1.0}},
                        "worst_junction": "n1", "junctions": ["n1"], "limit_mm": 1.52,
                        "part_size_mm": None}}
    comps["nozzle"]["by_basis"]["worst_junction"] = comps["nozzle"]["by_basis"]["component"]
    jout = {"s1": {"group": "liner_stops", "contacts": ["s1"]},
            "n1": {"group": "nozzle_liner", "contacts": ["n1"]}}
    return comps, jout


def test_interval_is_the_least_of_limit_and_wear_through():
    """A limit deeper than the part (4 mm limit, 2 mm part): the part wears through (500 h)
    before the limit (1000 h): the interval is 500 h and says 'worn through at 500 h'."""
    comps, jout = _comps(1000.0, 500.0, part=2.0, lim=4.0)
    iv = life.interval("component", comps, jout)
    assert iv["hours"] == 500.0
    assert iv["set_by"]["set_by"] == "worn_through" and "worn through at 500 h" in \
        iv["set_by"]["text"]
    # limit first (the usual case): the limit sets it, and the text still says worn through
    comps, jout = _comps(182.0, 1575.0)
    iv = life.interval("component", comps, jout)
    assert iv["hours"] == 182.0 and iv["set_by"]["set_by"] == "limit"
    assert iv["set_by"]["worn_through"] is True and "worn through at 1,575 h" in \
        iv["set_by"]["text"]
    # nothing worn through before the nozzle's limit
    comps, jout = _comps(9000.0, 1e5)
    iv = life.interval("component", comps, jout)
    assert iv["hours"] == 6000.0 and iv["set_by"]["component"] == "nozzle"
    assert "worn through" not in iv["set_by"]["text"]


def test_the_check_fails_loudly_on_any_depth_beyond_its_part():
    """A summary whose every depth is at most its part passes; one table cell past it (a
    group's max, a contact row, a component's by_basis, a map peak) raises."""
    good = {
        "components": {"stop": {"part_size_mm": 25.0, "wear_depth_mm": 25.0,
                                "worst_junction_wear_depth_mm": 25.0,
                                "by_basis": {"component": {"wear_depth_mm": 25.0}}},
                       "seal": {"part_size_mm": None, "wear_depth_mm": 80.0}},
        "junctions": {"s1": {"component": "stop", "wear_depth_mm": 25.0}},
        "groups": {"liner_stops": {"components": ["stop"], "wear_depth_mm": 25.0,
                                   "max_wear_depth_mm": 25.0, "mean_wear_depth_mm": 20.0}},
        "contacts": [{"contact": "s1", "component": "stop", "wear_depth_mm": 25.0}],
        "wear_maps": {"stop_1": {"max_depth_m": 0.025, "part": {"part_size_m": 0.025}}},
    }
    life.check_depths(good)
    for path in (("groups", "liner_stops", "max_wear_depth_mm"),
                 ("components", "stop", "by_basis", "component", "wear_depth_mm"),
                 ("junctions", "s1", "wear_depth_mm")):
        bad = _deep(good)
        d = bad
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = 25.1
        with pytest.raises(life.DepthBeyondPart, match=path[1]):
            life.check_depths(bad)
    bad = _deep(good)
    bad["contacts"][0]["wear_depth_mm"] = 110.0
    with pytest.raises(life.DepthBeyondPart, match="contacts.s1"):
        life.check_depths(bad)
    bad = _deep(good)
    bad["wear_maps"]["stop_1"]["max_depth_m"] = 0.127
    with pytest.raises(life.DepthBeyondPart, match="wear_maps"):
        life.check_depths(bad)


def _deep(d):
    import copy

    return copy.deepcopy(d)


def test_a_part_map_is_clipped_at_the_part():
    """partmaps.part_limit_m: the least of part size, a finger's thickness and a crown's
    height; np.minimum clips the map there."""
    from combviz.wear.partmaps import part_limit_m

    assert part_limit_m({"kind": "footprint", "part_size_m": 0.025}) == 0.025
    assert part_limit_m({"kind": "crown", "part_size_m": None, "thickness_m": 5e-4,
                         "crown_height_m": 0.01}) == 5e-4
    assert part_limit_m({"kind": "crown", "thickness_m": None, "crown_height_m": 0.01}) == 0.01
    assert part_limit_m({"kind": "footprint"}) is None
    assert np.minimum(np.array([0.1, 0.02]), part_limit_m({"kind": "footprint",
                                                           "part_size_m": 0.025})).max() == 0.025


# --------------------------------------------------------------------------- the MS9E-U's outputs
REPO = __import__("pathlib").Path(__file__).resolve().parents[1]


def _raw_depths_mm(summ: dict) -> list[float]:
    """The unclipped depths of every worn-through junction and component, computed here from
    the (unclipped) worn volumes over the footprints: V / A.  None of them may be printed."""
    import math

    from scipy.optimize import brentq

    out = []
    for cname, c in (summ.get("components") or {}).items():
        a = c.get("footprint_area_per_junction_m2")
        part = c.get("part_size_mm")
        if part is not None and c.get("crown_radius_m"):
            # a crowned finger: the cap of depth h holds V = pi h^2 (R - h/3), solved here
            r = 1e3 * c["crown_radius_m"]
            for j in c["junctions"]:
                v = summ["junctions"][j]["wear_volume_mm3"]
                if v > 0:
                    h = brentq(lambda x, v=v: math.pi * x * x * (r - x / 3) - v, 0.0, 2 * r)
                    if h > part:
                        out.append(h)
            continue
        if not a or part is None:
            continue
        n = len(c["junctions"])
        mine = [c["total_wear_volume_mm3"] / n / (a * 1e6)]  # the component reading
        mine += [summ["junctions"][j]["wear_volume_mm3"] / (a * 1e6) for j in c["junctions"]]
        out += [d for d in mine if d > part]  # each component against its own part
    return out


def _printed(d: float) -> set[str]:
    from combviz.report._util import fmt

    return {f"{fmt(d, 3)} mm", f"{fmt(d, 4)} mm", f"{d:.3g} mm", f"{d:.4g} mm", f"{d:.1f} mm",
            f"{d:.2f} mm"}


def _shows(s: str, text: str) -> bool:
    """``s`` ('127 mm') in ``text`` as a number of its own (not the tail of '2.127 mm')."""
    import re

    return re.search(r"(?<![\d.])" + re.escape(s), text) is not None


def test_the_ms9eu_outputs_show_no_depth_beyond_a_part(tmp_path, capsys):
    """The MS9E-U with a finger part planted thinner than its 8000 h scar (a 0.4 mm wearable
    thickness at the crown, hula.finger_thickness_m, against the bottom fingers' ~0.9 mm) wears
    its fingers through within the service hours (the calibrated MS9E-U itself wears nothing
    through since issue 21).  Its stdout, summary.json, report.md and `combviz compare` against
    the MS9E carry 'worn through at N h' and none of the unclipped depths (computed here from
    the worn volumes); the sanity check passes on the summary.  Dropping the clip anywhere shows
    a raw depth and fails."""
    import tomli_w

    from combviz.cli import main

    out = tmp_path / "u"
    sess = tmp_path / "ms9eu_thin_finger.toml"
    sess.write_text(tomli_w.dumps({
        "name": "ms9eu_thin_finger", "design": "ms9e_u",
        "overrides_from": [str(REPO / "sessions" / "ms9e_baseline.toml")],
        "run": {"duration_s": 0.8, "ramp_s": 0.05, "steady_window_s": 0.4},
        "overrides": {"hula.finger_thickness_m": 0.0004}}))
    assert main(["run", str(sess), "--out", str(out), "--quiet"]) == 0
    stdout = capsys.readouterr().out
    summ = __import__("json").loads((out / "summary.json").read_text())
    report = (out / "report.md").read_text()
    life.check_depths(summ)
    raws = _raw_depths_mm(summ)
    assert raws, "the MS9E-U no longer wears a part through: this test needs a worn-through part"
    worn = [c for c in summ["components"].values() if c.get("worn_through")]
    assert worn and all(c["wear_depth_mm"] == pytest.approx(c["part_size_mm"], rel=1e-12)
                        for c in worn)
    for text, where in ((stdout, "stdout"), (report, "report.md"),
                        ((out / "summary.json").read_text(), "summary.json")):
        assert "worn through at" in text, where
        for d in raws:
            for s in _printed(d):
                assert not _shows(s, text), f"{where} shows the unclipped depth {s}"
    # the interval names the wear-through hour, the status never reads ok for the part
    assert "worn through at" in summ["inspection_intervals"]["component"]["set_by"]["text"]
    for c in worn:
        assert "worn through at" in (c.get("status") or "")
    # combviz compare: MS9E against the MS9E-U
    cmp_out = tmp_path / "cmp"
    assert main(["compare", str(REPO / "sessions" / "ms9e_baseline.toml"), str(sess),
                 "--out", str(cmp_out), "--quiet"]) == 0
    texts = {p.name: p.read_text() for p in cmp_out.glob("*") if p.suffix in (".md", ".json",
                                                                            ".csv")}
    texts["stdout"] = capsys.readouterr().out
    assert any("worn through at" in t for t in texts.values()), list(texts)
    # stdout: each side's interval once, in its verdict line (no second headline)
    assert texts["stdout"].count(": verdict: inspect at ") == 2, texts["stdout"]
    assert "inspection interval (computed)" not in texts["stdout"], texts["stdout"]
    # the comparison's report carries the MS9E-U's own warning, named as B's (issue 22)
    validity = texts["report.md"].split("## Validity", 1)[1].split("\n## ", 1)[0]
    assert any("(B)**:" in ln and "worn through at" in ln for ln in validity.splitlines())
    for name, t in texts.items():
        for d in raws:
            for s in _printed(d):
                assert not _shows(s, t), f"compare {name} shows the unclipped depth {s}"


def test_the_replay_clips_at_the_part_too():
    """The recording's wear frames (record.wear_track): a part's map and a contact's depth at
    the volume so far are clipped at the part (the component's part_size_m first, else the
    part's own)."""
    from combviz.record.wear_track import _clipped
    from combviz.wear.partmaps import spec_limit_m

    stop = SimpleNamespace(part_size_m=0.025)
    assert spec_limit_m({"kind": "footprint", "part_size_m": 0.030}, stop) == 0.025
    assert spec_limit_m({"kind": "footprint", "part_size_m": 0.005},
                        SimpleNamespace(part_size_m=None)) == 0.005
    assert _clipped(0.127, stop) == 0.025 and _clipped(0.003, stop) == 0.003
    assert _clipped(0.127, SimpleNamespace(part_size_m=None)) == 0.127
    assert _clipped(None, stop) is None
