"""The calibrated MS9E: a regression snapshot, and validation against what the fit did not use.

The MS9E calibration (sessions/ms9e_baseline.toml) fits all five groups' mean load and mean
rubbing velocity of the study's table (assets/targets/ms9e.toml).  So a comparison of those ten
numbers (or of anything they imply: the groups' L*V, the velocity ratios between groups) with the
reference table is circular: it shows how well the fit converged, not that the model is right.
This file keeps the two apart:

1. **Regression snapshot** (``test_regression_snapshot_*``): the calibrated baseline's figures
   against numbers recorded from the code at the time of writing, with tight tolerances.  It
   catches an unintended change of the model; it validates nothing.  A deliberate change of the
   physics updates the numbers (rerun, paste, say why in the commit).
2. **Validation against what was not fitted**: the reference's predicted wear depths with a
   hardness from the material tables instead of the H back-computed from those same depths; the
   rubbing direction of top/bottom vs side hula fingers (a geometric consequence of vertical
   relative motion); each finger's own load (the reference: all 44 distinct); the bottom can's
   wear against the top can's (field observation).
   Where the model misses, the test is a strict xfail with the measured value in its reason:
   a finding, not a parameter to adjust.

Not validated here, and why:
- Velocity ratios between groups (e.g. side/top fingers): each group's velocity is a fitted
  target, so their ratios are fitted too (and tests/test_combustor.py already holds the side
  fingers' 3.4x as a strict xfail).
- "Changing the liner stops ... moved L*V at every contact by 15-20 %": the reference does not
  say what change of the stops (position, clearance, bracket, count), so no model change can be
  compared with it; choosing one to produce 15-20 % would be inventing the test's answer.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
HV_PA = 9.80665e6  # 1 HV = 1 kgf/mm^2


def _run(session) -> tuple:
    """(Results, summary dict as summary.json) of a session, run in-process like `combviz run`."""
    from combviz.engine.sim import simulate
    from combviz.outputs import summary

    res = simulate(session.design, run=session.run)
    return res, summary(res, session_name=session.name)


@pytest.fixture(scope="module")
def baseline():
    """The shipped calibrated MS9E, run once for this module (0.23 s simulated, < 1 s wall once
    the kernels are compiled): (session, Results, summary)."""
    from combviz.design.load import load_session

    sess = load_session(BASELINE)
    res, summ = _run(sess)
    return sess, res, summ


# ======================================================================= 1. regression snapshot
# Recorded from the code of issue 21 (2026-12-23: wear from slip, structural fingers, the bent
# flexible TP, the standing-wave acoustics, recalibrated) on x86-64, python 3.11, numba's kernels:
# per group (mean load N, mean rubbing velocity m/s, mean L*V_slip W) over the steady window, and the
# inspection interval (h).  NOT a validation: the ten load/velocity numbers of the five study groups
# are fit results (assets/targets/ms9e.toml).  To re-record after a deliberate change of the
# model: `PYTHONPATH=. python tests/test_validation.py` prints these tables from the current code.
SNAPSHOT_GROUPS = {
    "liner_stops": (1011.8216628684968, 0.0011055256274866243, 0.0),
    "nozzle_liner": (155.59398810826724, 0.0026024441290002837, 0.37197699770092163),
    "hula_top": (122.72023233457567, 0.0033031580020093333, 0.08209241525545544),
    "hula_oblique": (124.42086850340642, 0.002209267569992597, 0.011073242088107919),
    "hula_side": (124.42091439396343, 0.0018748344830602527, 0.0),
    "hula_bottom": (126.12141289112746, 0.0017676994963948724, 0.0),
    "floating_seal": (75.31754556180597, 0.002443449204737282, 0.13546518880926472),
}
SNAPSHOT_INTERVAL_H = 6872.419530778063
SNAPSHOT_STEPS = 6487  # the run stops when steady: the step it stopped at is part of the snapshot
# Tolerance, relative, for every figure:
# - run to run on one machine the run is deterministic: two runs give bit-identical figures
#   (measured), so any tolerance above 0 holds there;
# - on another platform (CPU with/without FMA, libm, numba/LLVM version) results differ in the
#   last bits of single operations (~1e-16), carried through 4658 steps.  Measured amplification:
#   a 1e-12 relative change of the static head-end force moves every figure by <= 5e-11 (x50),
#   so last-bit differences stay far below 1e-9;
# - 1e-6 keeps three orders of margin over that and is still 3000x finer than the smallest change
#   worth catching (hula finger normal stiffness x1.1 moves the nozzle load by 0.45 %, the
#   interval by 0.36 %, the side fingers' velocity by 0.008 %).
SNAPSHOT_REL = 1e-6


@pytest.mark.parametrize("group", list(SNAPSHOT_GROUPS))
def test_regression_snapshot_of_the_calibrated_ms9e_groups(baseline, group):
    """Regression snapshot (not validation): the calibrated baseline's mean load, mean rubbing
    velocity and L*V of each group equal the recorded numbers within 1e-6 (see SNAPSHOT_REL)."""
    _, _, summ = baseline
    g = summ["groups"][group]
    load, v, lv = SNAPSHOT_GROUPS[group]
    assert g["mean_load_n"] == pytest.approx(load, rel=SNAPSHOT_REL)
    assert g["mean_rubbing_velocity_m_s"] == pytest.approx(v, rel=SNAPSHOT_REL)
    assert g["mean_lv_w"] == pytest.approx(lv, rel=SNAPSHOT_REL)


def test_regression_snapshot_of_the_calibrated_ms9e_interval(baseline):
    """Regression snapshot (not validation): the inspection interval, what sets it, and the step
    the run stopped at (stop when steady) as recorded."""
    _, res, summ = baseline
    assert summ["steady"]["steady"]
    assert res.steps == SNAPSHOT_STEPS
    assert summ["inspection_interval_h"] == pytest.approx(SNAPSHOT_INTERVAL_H, rel=SNAPSHOT_REL)
    assert summ["interval_set_by"]["component"] == "nozzle"


# ======================================================================= 2. wear with a table H
# The study's predicted depths after 8000 h (nozzle 1.78 mm, floating seal 0.86 mm) are not fit
# targets, but the default H = 0.78 GPa was back-computed from exactly those depths, so a depth
# check with that H is circular.  In the shipped design neither part has a hardness table: the
# nozzle's material 'nozzle_alloy' (400 degC) and the seals' 'seal_alloy' (700 degC) are elastic
# constants only (combustor/build.py) and both take the default H.  The check below gives each
# the table that assets/materials/ names for that part (its `use` line): HAYNES 25 / L-605
# "fuel-nozzle tip" (the wearing side of the nozzle junction is the nozzle, on the ground) and
# Hastelloy X "floating seals", read at the design's own temperature of the part.
TABLE_FOR = {  # material in the built design -> (table, part, group, the study's depth mm)
    "nozzle_alloy": ("haynes_25", "collar", "nozzle_liner", 1.78),
    "seal_alloy": ("hastelloy_x", "floating_seals", "floating_seal", 0.86),
}


def _table_hv(table: str, temperature_c: float) -> float:
    """The table's hardness (HV) at a temperature, read here from the raw file (linear)."""
    raw = tomllib.loads((REPO / "assets" / "materials" / f"{table}.toml").read_text())
    assert raw["units"] == ["degC", "HV"]
    t, hv = np.array(raw["data"], float).T
    assert t[0] <= temperature_c <= t[-1]  # inside the table: no clamping
    return float(np.interp(temperature_c, t, hv))


def _part_temperature_c(part: str) -> float:
    """The part's operating temperature as assets/designs/ms9e.toml states it (degC)."""
    raw = tomllib.loads((REPO / "assets" / "designs" / "ms9e.toml").read_text())
    s = raw[part]["temperature_k"]
    assert s.endswith(" degC")
    return float(s.split()[0])


@pytest.fixture(scope="module")
def table_hardness(baseline):
    """The baseline with each part's material given its hardness table (same elastic constants:
    the dynamics are unchanged, only H moves): (session, Results, summary)."""
    from combviz.studies.evaluate import session_with

    sess0 = baseline[0]
    overrides = {}
    for mat, (table, *_rest) in TABLE_FOR.items():
        m = sess0.design.materials[mat]
        overrides[f"materials.{mat}"] = {"youngs_modulus_pa": m.youngs_modulus_pa,
                                         "poisson_ratio": m.poisson_ratio,
                                         "hardness_table": table}
    sess = session_with(BASELINE, overrides)
    res, summ = _run(sess)
    return sess, res, summ


@pytest.mark.parametrize("material", list(TABLE_FOR))
def test_table_hardness_is_read_at_the_part_temperature(baseline, table_hardness, material):
    """With its table, each wearing contact of the part uses H = the table at the part's
    temperature (interpolated here from the raw file), says so, and its depth scales as 1/H
    from the default-H run (Archard: depth ~ K L V t / (3 H A)); the loads and motion are the
    baseline's exactly (only the hardness changed)."""
    table, part, group, _ = TABLE_FOR[material]
    _, _, s0 = baseline
    sess, _, s1 = table_hardness
    t_c = _part_temperature_c(part)
    h_expect = _table_hv(table, t_c) * HV_PA
    wearing = [n for n, c in sess.design.contacts.items()
               if c.wear is not None and c.group == group]
    assert wearing
    for n in wearing:
        c0, c1 = s0["contacts"][n], s1["contacts"][n]
        assert c0["hardness_pa"] == pytest.approx(0.78e9)
        assert c0["hardness_source"].startswith("default")
        assert c1["hardness_pa"] == pytest.approx(h_expect, rel=1e-9), n
        assert f"table '{table}'" in c1["hardness_source"]
        assert f"{t_c:.0f} degC" in c1["hardness_source"]
        assert c1["mean_load_n"] == c0["mean_load_n"]
        assert c1["mean_lv_w"] == c0["mean_lv_w"]
    g0, g1 = s0["groups"][group], s1["groups"][group]
    assert g1["wear_depth_mm"] == pytest.approx(g0["wear_depth_mm"] * 0.78e9 / h_expect, rel=1e-9)


# the band a table-H depth must fall in to agree with the study: the study and the model use the
# same K (5e-4) and the same worn areas (reference), so K's own scatter cancels; the model's L*V of
# the two groups is within 1 % of the study's (fitted); what is left is H: the tables state
# +-20 % (Haynes 25, Hastelloy X, "or more"), and the parts' temperatures are assumed (400, 700
# degC): +-50 degC moves H by 2 % (Haynes 25 at 400) and 10 % (Hastelloy X at 700).  Root sum
# square ~23 %; the band is +-35 % (1.5 x that).
DEPTH_BAND = 1.35


@pytest.mark.xfail(strict=True, reason=(
    "finding: with H from the material tables the depths are far below the study's: nozzle "
    "0.650 mm vs 1.78 (ratio 0.365; Haynes 25 at 400 degC: 220 HV = 2.16 GPa), floating seal "
    "0.477 mm vs 0.86 (ratio 0.555; Hastelloy X at 700 degC: 140 HV = 1.37 GPa). The study's "
    "depths need H ~ 80 HV (0.78 GPa), which these alloys reach only near 850 (Hastelloy X) "
    "and 945 degC (Haynes 25), or an "
    "Archard form without the 3 (then the nozzle agrees to 10 % but the seal is 1.66x too deep): "
    "no one hardness reading reproduces both"))
@pytest.mark.parametrize("material", list(TABLE_FOR))
def test_wear_depth_with_table_hardness_against_the_study(table_hardness, material):
    """Validation: the 8000 h depth with H from the part's hardness table (not the H
    back-computed from these depths) within the band DEPTH_BAND of the study's predicted
    depth (nozzle 1.78 mm, floating seal 0.86 mm)."""
    _, _, group, study_mm = TABLE_FOR[material]
    g = table_hardness[2]["groups"][group]
    assert g["service_hours"] == 8000
    ratio = g["wear_depth_mm"] / study_mm
    assert 1 / DEPTH_BAND <= ratio <= DEPTH_BAND, f"{group}: depth ratio {ratio:.3f}"


# ======================================================================= 3. hula rubbing direction
# Geometry: a vertical relative motion v_z of liner and TP at the hula plane is, at a finger at
# angle phi from the top, (-sin phi) v_z along the finger's circumferential tangent and cos phi v_z
# along its normal.  So at the top and bottom fingers vertical motion presses and releases the
# finger (load), at the side fingers it rubs it around the ring: the circumferential part of the
# rubbing grows as |sin phi| whatever the amplitude.  Not fitted: the fit sees only the groups'
# mean speeds, never a direction.  Directions are taken here in each finger's own frame built from
# the kernel's contact normal n (inward) and the combustor axis x: tangent t = n x x.


def _finger_frames(res) -> dict[str, dict]:
    """Per finger, from the run's contact outputs over the steady window: phi (from the contact
    point), and the rubbing velocity's circumferential (t) and axial (x) parts per sample."""
    from combviz.engine.kernel import CO_N

    m = res.window_mask()
    v = res.rubbing_velocity_m_s[m]
    n = res.contacts[m][:, :, CO_N:CO_N + 3]
    p = res.point_world_m[m]
    load = res.load_n[m]
    out = {}
    for i, name in enumerate(res.contact_names):
        if not name.startswith("finger_"):
            continue
        nn = n[:, i].mean(0)
        nn /= np.linalg.norm(nn)
        t = np.cross(nn, [1.0, 0.0, 0.0])
        t /= np.linalg.norm(t)
        pc = p[:, i].mean(0)
        # clockwise from the top, looking downstream
        phi = math.atan2(-pc[1], pc[2]) % (2 * math.pi)
        out[name] = {"phi": phi, "vt": v[:, i] @ t, "vx": v[:, i, 0], "vn": v[:, i] @ nn,
                     "load": load[:, i]}
    return out


def test_circumferential_rubbing_follows_sin_phi(baseline):
    """Validation (geometry, not fitted): the circumferential part of each finger's rubbing
    (the rms of its circumferential relative velocity) grows as |sin phi|: it vanishes at the top
    and bottom fingers (vertical motion is normal there), is largest at the side fingers, and
    correlates with |sin phi| over the ring.  (Its share of the axial part no longer does: the
    flexible TP pitches, which adds axial rubbing varying as cos phi.)  The rubbing velocity is
    tangential (no part along the normal)."""
    _, res, _ = baseline
    f = _finger_frames(res)
    assert len(f) == 44
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))  # noqa: E731
    share = {k: rms(d["vt"]) for k, d in f.items()}
    sin = {k: abs(math.sin(d["phi"])) for k, d in f.items()}
    for k, d in f.items():
        assert rms(d["vn"]) < 1e-3 * math.hypot(rms(d["vt"]), rms(d["vx"])), k
    top_bottom = [k for k in f if sin[k] < 0.15]  # fingers 1, 2, 22-24, 44: ~9 deg of top/bottom
    sides = [k for k in f if sin[k] > 0.98]       # within ~11 deg of 3 and 9 o'clock
    assert len(top_bottom) >= 4 and len(sides) >= 4
    assert max(share[k] for k in top_bottom) < 0.2 * min(share[k] for k in sides)
    keys = sorted(f)
    r = np.corrcoef([share[k] for k in keys], [sin[k] for k in keys])[0, 1]
    assert r > 0.95, r


def test_reported_rubbing_direction_per_finger_matches_the_contact_outputs(baseline):
    """The product's rubbing direction of each finger (wear maps: u around the ring, v axial)
    is the principal direction of the rubbing velocity in the finger's own frame computed here
    from the contact outputs: the same circumferential component (to 3 % of the largest side
    value) and axial component, and the read-out names that direction."""
    from combviz.wear.partmaps import direction_name

    _, res, summ = baseline
    f = _finger_frames(res)
    mine = {}
    for k, d in f.items():
        pts = np.stack([d["vt"], d["vx"]], axis=1)
        w = np.clip(d["load"], 0, None)
        c = pts - (pts * w[:, None]).sum(0) / w.sum()
        cov = (c * w[:, None]).T @ c / w.sum()
        e = np.linalg.eigh(cov)[1][:, -1]
        mine[k] = e
    scale = max(abs(e[0]) for e in mine.values())
    assert scale > 1e-3  # the side fingers do have a circumferential part
    for k, e in mine.items():
        part = summ["wear_maps"][k]["part"]
        assert part["u_name"] == "around the ring" and part["v_name"] == "axial"
        d = np.asarray(part["rubbing_direction_uv"])
        if float(d @ e) < 0:  # a principal direction is an axis: its sign is a convention
            e = -e
        assert d[0] == pytest.approx(e[0], abs=0.03 * scale), k
        assert d[1] == pytest.approx(e[1], abs=1e-4), k
        assert part["rubbing"] == direction_name(np.asarray(e), "around the ring", "axial"), k


def test_side_fingers_rub_mostly_around_the_ring(baseline):
    """The study's field samples: the side fingers rub laterally (around the ring).  Validation
    (the direction was not fitted): the side fingers' rubbing direction, the principal direction
    of their relative velocity, is mostly circumferential since issue 21 (structural fingers,
    the bent flexible TP; before, every finger rubbed axially, 0.6 % circumferential).  It is the
    rubbing of the contact points: the calibrated side fingers stay stuck (no slip), so this is
    their elastic stroke's direction, not a sliding scar's (tests/test_combustor.py)."""
    _, _, summ = baseline
    for k in ("finger_12", "finger_34"):  # 3 and 9 o'clock
        d = summ["wear_maps"][k]["part"]["rubbing_direction_uv"]
        assert abs(d[0]) > abs(d[1]), (k, d)


@pytest.mark.xfail(strict=True, reason=(
    "finding: the model is laterally symmetric: the 44 fingers' mean loads come in 21 mirror "
    "pairs (finger k and 46-k) equal to 1e-7 N, 23 distinct values; the calibration's "
    "misalignments are vertical only (tp_bore_offset_m and fuel_nozzle_offset_m along z, their "
    "lateral entries 0), so nothing skews the ring left/right"))
def test_each_hula_finger_sees_a_distinct_load(baseline):
    """Reference (not fitted: the fit sees group means): "each of the 44 fingers sees a distinct
    load and rubbing velocity", and field hula wear was skewed despite the nominal symmetry.
    No two fingers share a mean load to 1e-6 relative (the run is deterministic to the bit)."""
    _, _, summ = baseline
    loads = sorted(v["mean_load_n"] for k, v in summ["contacts"].items() if k.startswith("finger_"))
    assert len(loads) == 44
    gaps = np.diff(loads) / np.asarray(loads[1:])
    assert gaps.min() > 1e-6, f"{int((gaps <= 1e-6).sum())} coincident pairs"


# ======================================================================= 4. bottom vs top can
# Reference: "The most severe field wear was on cans at the bottom of the machine"; per-can fuel
# nozzle and hula wear were classified severe/mild/light.  Not fitted (the fit is the top can, 1).
# Gravity flips relative to the can between top (1) and bottom (8): a physical, unfitted change.


@pytest.fixture(scope="module")
def bottom_can():
    from combviz.studies.evaluate import session_with

    return _run(session_with(BASELINE, {"installation.can_position": 8}))[1]


def test_bottom_can_hula_wears_more_than_the_top_can(baseline, bottom_can):
    """Validation (field observation, not fitted): the bottom can's worst hula finger is worn
    deeper than the top can's (by more than 1 %, well above the run's 0.15 % steadiness)."""
    top = baseline[2]["components"]["hula_finger"]["worst_junction_wear_depth_mm"]
    bottom = bottom_can["components"]["hula_finger"]["worst_junction_wear_depth_mm"]
    assert bottom > 1.01 * top, (top, bottom)


@pytest.mark.xfail(strict=True, reason=(
    "finding: the bottom can's fuel nozzle does not wear at all (0.00 mm vs 1.77 mm at the top "
    "can): with gravity reversed the liner's head lifts off the nozzle, whose offset was fitted "
    "at the top can (misalignment.fuel_nozzle_offset_m = 0.45 mm); the field's most severe "
    "nozzle wear was at the bottom"))
def test_bottom_can_nozzle_wears_more_than_the_top_can(baseline, bottom_can):
    """Validation (field observation, not fitted): the bottom can's nozzle wears at least as
    much as the top can's."""
    top = baseline[2]["groups"]["nozzle_liner"]["wear_depth_mm"]
    bottom = bottom_can["groups"]["nozzle_liner"]["wear_depth_mm"]
    assert bottom >= top, (top, bottom)


def _print_snapshot() -> None:
    """Print SNAPSHOT_GROUPS, SNAPSHOT_INTERVAL_H and SNAPSHOT_STEPS from the current code."""
    from combviz.design.load import load_session

    res, summ = _run(load_session(BASELINE))
    print("SNAPSHOT_GROUPS = {")
    for g, v in summ["groups"].items():
        print(f'    "{g}": ({v["mean_load_n"]!r}, {v["mean_rubbing_velocity_m_s"]!r}, '
              f'{v["mean_lv_w"]!r}),')
    print("}")
    print(f"SNAPSHOT_INTERVAL_H = {summ['inspection_interval_h']!r}")
    print(f"SNAPSHOT_STEPS = {res.steps}")


if __name__ == "__main__":
    _print_snapshot()
