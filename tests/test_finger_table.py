"""The MS9E per-finger slip table (issue 21): summary.json ``fingers[name]`` and its table in
report.md, checked against the raw time series.

The test's own reading of each finger's frame is independent of the product's (which rotates
into the liner's body frame and the finger's wear-map axes): from the world-frame contact
outputs, the circumferential direction is normal x axis (as tests/test_validation.py's
``_finger_frames`` does for the rubbing velocity), the axial one the can axis x.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"


@pytest.fixture(scope="module")
def baseline():
    """The shipped calibrated MS9E, run once (as tests/test_validation.py): (Results, summary)."""
    from combviz.engine.sim import simulate
    from combviz.outputs import summary
    from combviz.design.load import load_session

    sess = load_session(BASELINE)
    res = simulate(sess.design, run=sess.run)
    return res, summary(res, session_name=sess.name)


def _rms(a) -> float:
    return float(np.sqrt(np.mean(np.asarray(a, float) ** 2)))


def _raw(res) -> dict[str, dict]:
    """Per finger over the steady window, from the raw series in world axes: the rms of the slip
    and rubbing velocity around the ring (along normal x axis) and along the axis (x)."""
    from combviz.engine.kernel import CO_N

    m = res.window_mask()
    slip = res.slip_velocity_m_s[m]
    rub = res.rubbing_velocity_m_s[m]
    n = res.contacts[m][:, :, CO_N:CO_N + 3]
    out = {}
    for i, name in enumerate(res.contact_names):
        if not name.startswith("finger_"):
            continue
        nn = n[:, i].mean(0)
        nn /= np.linalg.norm(nn)
        t = np.cross(nn, [1.0, 0.0, 0.0])
        t /= np.linalg.norm(t)
        out[name] = {"slip_circ": _rms(slip[:, i] @ t), "slip_axial": _rms(slip[:, i, 0]),
                     "rub_circ": _rms(rub[:, i] @ t), "rub_axial": _rms(rub[:, i, 0]),
                     "slip_max": float(np.abs(slip[:, i]).max())}
    return out


def test_every_finger_has_a_row(baseline):
    res, summ = baseline
    f = summ["fingers"]
    assert sorted(f) == [f"finger_{k:02d}" for k in range(1, 45)]
    for k, row in f.items():
        assert row["group"] == summ["contacts"][k]["group"]
        assert row["mean_load_n"] == summ["contacts"][k]["mean_load_n"]
        assert row["slip_share"] == summ["contacts"][k]["slip_share"]
        assert row["angle_deg"] == pytest.approx(360.0 * (int(k[-2:]) - 1) / 44)
        assert row["sliding"] in ("mostly circumferential", "mostly axial", "stuck")


def test_slip_and_rubbing_per_finger_match_the_raw_series(baseline):
    """Circumferential and axial rms slip and rubbing of each finger equal the test's own from
    the raw series (to 1 % of the finger's larger component: the product reads them in the liner's
    moving frame, the test in world axes), and the check has teeth: on the sliding fingers with
    the most distinct components, u and v differ by far more than the tolerance, so a swap of
    circumferential and axial fails."""
    res, summ = baseline
    raw = _raw(res)
    f = summ["fingers"]
    for kind, col in (("slip", "slip"), ("rub", "rubbing")):
        for k, r in raw.items():
            c, a = r[f"{kind}_circ"], r[f"{kind}_axial"]
            tol = 0.01 * max(c, a) + 1e-9
            assert f[k][f"rms_{col}_circumferential_m_s"] == pytest.approx(c, abs=tol), (k, kind)
            assert f[k][f"rms_{col}_axial_m_s"] == pytest.approx(a, abs=tol), (k, kind)
    # teeth: sliding fingers whose two slip components differ by more than 10 % exist, and
    # rubbing fingers too, so the comparison above would catch a u/v swap in either
    sliding = [k for k, r in raw.items() if r["slip_max"] > 0]
    assert sliding, "no finger slips in the MS9E: the slip columns would not be tested"
    distinct = [k for k in sliding
                if abs(raw[k]["slip_circ"] - raw[k]["slip_axial"])
                > 0.1 * max(raw[k]["slip_circ"], raw[k]["slip_axial"])]
    assert distinct, sliding
    assert any(abs(r["rub_circ"] - r["rub_axial"]) > 0.1 * max(r["rub_circ"], r["rub_axial"])
               for r in raw.values())
    for k in sliding:  # the direction word follows the larger rms slip
        r = raw[k]
        want = "mostly circumferential" if r["slip_circ"] >= r["slip_axial"] else "mostly axial"
        if abs(r["slip_circ"] - r["slip_axial"]) > 0.02 * max(r["slip_circ"], r["slip_axial"]):
            assert f[k]["sliding"] == want, k


def test_stuck_fingers_read_stuck_with_zero_slip(baseline):
    """A finger that never slips (no slip velocity in the raw series, no slipping step) reads
    "stuck", not a direction, with zero slip; a finger that slips never reads stuck."""
    res, summ = baseline
    raw = _raw(res)
    f = summ["fingers"]
    stuck = [k for k, r in raw.items() if r["slip_max"] == 0.0]
    assert stuck, "the calibrated MS9E has stuck fingers (side and bottom)"
    for k in stuck:
        assert f[k]["sliding"] == "stuck", k
        assert f[k]["rms_slip_circumferential_m_s"] == 0.0
        assert f[k]["rms_slip_axial_m_s"] == 0.0
        assert f[k]["mean_slip_velocity_m_s"] == pytest.approx(0.0, abs=1e-12)
        assert f[k]["slip_share"] == 0.0
        # stuck is not still: the rubbing (elastic stroke) is there
        assert f[k]["rms_rubbing_circumferential_m_s"] + f[k]["rms_rubbing_axial_m_s"] > 0
    for k, r in raw.items():
        if r["slip_max"] > 0 and f[k]["slip_share"] > 0:
            assert f[k]["sliding"] != "stuck", k


def test_report_carries_the_finger_table(baseline, tmp_path):
    """report.md (as `combviz run` writes it) has the table: one row per finger, in mm/s."""
    from combviz.run_report import write_run_report
    from combviz.wear.analysis import analyse

    res, summ = baseline
    write_run_report(tmp_path, res, analyse(res), summ)
    text = (tmp_path / "report.md").read_text(encoding="utf-8")
    assert "### Slip per finger" in text
    head = text.split("### Slip per finger", 1)[1].split("\n#", 1)[0]  # up to the next heading
    assert ("| finger | angle (deg) | group | mean load (N) | slip share | mean slip speed (mm/s) "
            "| rms slip circumferential (mm/s) | rms slip axial (mm/s) "
            "| rms rubbing circumferential (mm/s) | rms rubbing axial (mm/s) | slides |") in head
    rows = {ln.split("|")[1].strip().strip("`"): [c.strip() for c in ln.split("|")[1:-1]]
            for ln in head.splitlines() if ln.startswith("| `finger_")}
    assert sorted(rows) == sorted(summ["fingers"])
    for k, f in summ["fingers"].items():
        cells = rows[k]
        assert cells[-1] == f["sliding"]
        for col, key in ((6, "rms_slip_circumferential_m_s"), (7, "rms_slip_axial_m_s"),
                         (8, "rms_rubbing_circumferential_m_s"), (9, "rms_rubbing_axial_m_s")):
            assert float(cells[col]) == pytest.approx(1e3 * f[key], rel=0.01, abs=1e-9), (k, col)
    assert math.isfinite(float(rows["finger_01"][3]))


def test_finger_table_reads_open_stuck_and_each_direction():
    """finger_table on planted series (no run): u is around the ring, v axial; the direction is
    the larger rms slip; no slip at any step reads "stuck" (the rubbing still reported); a
    finger without load reads "open"; a contact of a part that is not a crown is left out."""
    from types import SimpleNamespace

    from combviz.wear.analysis import finger_table

    t = np.linspace(0, 1, 201)
    wave = np.sin(2 * np.pi * 5 * t)
    design = SimpleNamespace(meta={"wear_parts": {
        "hula_finger": {"kind": "crown", "angles_deg": {"f_u": 0.0, "f_v": 90.0}},
        "nozzle": {"kind": "footprint"}}})

    def row(name, comp, share, load=100.0):
        return {"contact": name, "component": comp, "group": "g", "mean_load_n": load,
                "slip_share": share, "mean_slip_velocity_m_s": 1e-3 if share else 0.0}

    def sample(slip_u, slip_v, rub_u, rub_v):
        return {"surf": object(), "slip_uv": np.stack([slip_u * wave, slip_v * wave], 1),
                "rub_uv": np.stack([rub_u * wave, rub_v * wave], 1)}

    rows = [row("f_u", "hula_finger", 0.5), row("f_v", "hula_finger", 0.5),
            row("f_stuck", "hula_finger", 0.0), row("f_open", "hula_finger", 0.0, load=0.0),
            row("collar", "nozzle", 0.5)]
    samples = {"f_u": sample(2e-3, 1e-3, 4e-3, 0.0), "f_v": sample(1e-3, 3e-3, 0.0, 5e-3),
               "f_stuck": sample(0.0, 0.0, 1e-3, 2e-3), "f_open": sample(0.0, 0.0, 0.0, 0.0),
               "collar": sample(1e-3, 0.0, 1e-3, 0.0)}
    f = finger_table(design, rows, samples)
    assert sorted(f) == ["f_open", "f_stuck", "f_u", "f_v"]
    r2 = math.sqrt(0.5)  # the rms of a sine over whole periods
    assert f["f_u"]["rms_slip_circumferential_m_s"] == pytest.approx(2e-3 * r2, rel=1e-2)
    assert f["f_u"]["rms_slip_axial_m_s"] == pytest.approx(1e-3 * r2, rel=1e-2)
    assert f["f_u"]["rms_rubbing_circumferential_m_s"] == pytest.approx(4e-3 * r2, rel=1e-2)
    assert f["f_u"]["rms_rubbing_axial_m_s"] == 0.0
    assert f["f_u"]["sliding"] == "mostly circumferential" and f["f_u"]["angle_deg"] == 0.0
    assert f["f_v"]["rms_slip_axial_m_s"] == pytest.approx(3e-3 * r2, rel=1e-2)
    assert f["f_v"]["rms_rubbing_axial_m_s"] == pytest.approx(5e-3 * r2, rel=1e-2)
    assert f["f_v"]["sliding"] == "mostly axial" and f["f_v"]["angle_deg"] == 90.0
    assert f["f_stuck"]["sliding"] == "stuck"
    assert f["f_stuck"]["rms_slip_circumferential_m_s"] == f["f_stuck"]["rms_slip_axial_m_s"] == 0
    assert f["f_stuck"]["rms_rubbing_axial_m_s"] == pytest.approx(2e-3 * r2, rel=1e-2)
    assert f["f_open"]["sliding"] == "open"
