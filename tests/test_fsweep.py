"""``combviz frequency-sweep`` against answers combviz did not produce: a single-DOF oscillator
in the combustor's regime (a 2.5 kg part, dt = 5e-5 s, drive amplitude 4 N as in
tests/test_verification_friction.py) swept through its resonance.

* **friction zero** (a frictionless pad, the slider's viscous damper at zeta = 0.05): the
  linear frequency response X = (P0/k) / sqrt((1 - b^2)^2 + (2 zeta b)^2), and the pad's
  rubbing velocity V = mean |v| = 4 f X (the block travels 4 X per cycle), within 2 % at every
  point; the refined V peak at the natural frequency (the velocity resonance is at fn exactly,
  whatever the damping).
* **Coulomb friction** (rigid stiction pad, F0 = r P0, no viscous damping): Den Hartog's
  (1931) closed-form non-stop amplitude and V = 4 f X within 2 % wherever his solution holds
  (r below the bound of continuous motion, b != 1).

The sweeps run on an in-process Dask cluster (one worker thread): a few seconds each."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]
M = 2.5  # kg
P0 = 4.0  # N
DT = 5e-5


def _design(path, *, k, f0, mu=0.0, preload=10.0, damping=0.0, duration=0.3, window_cycles=20,
            dt=DT):
    friction = {"law": "stiction", "mu_static": mu} if mu > 0 else {"law": "none"}
    raw = {
        "name": path.stem,
        "gravity": {"vector_m_s2": [0.0, 0.0, 0.0]},
        "bodies": {"block": {"mass_kg": M, "com_m": [0.0, 0.0, 0.0],
                             "inertia_kg_m2": {"xx": 1e-3, "yy": 1e-3, "zz": 1e-3}}},
        "joints": {"rail": {"type": "slider", "parent": "ground", "child": "block",
                            "origin_m": [0.0, 0.0, 0.0], "axis": [1.0, 0.0, 0.0],
                            "stiffness": k, "damping": damping}},
        # the slider holds the block's height: the pad's load stays its preload
        "contacts": {"pad": {"type": "sphere_plane", "body_a": "block", "body_b": "ground",
                             "a": {"center_m": [0.0, 0.0, 0.0], "radius_m": 0.01},
                             "b": {"point_m": [0.0, 0.0, -0.01], "normal": [0.0, 0.0, 1.0]},
                             "preload_n": preload,
                             "normal": {"law": "linear", "stiffness_n_per_m": 1e8},
                             "friction": friction}},
        "loads": {"drive": {"body": "block", "direction": [1.0, 0.0, 0.0], "frame": "world",
                            "ramp": False,
                            "harmonics": [{"amplitude": P0, "frequency_hz": f0,
                                           "phase_rad": -math.pi / 2}]}},
        "run": {"duration_s": duration, "dt_s": dt, "steady_window_s": window_cycles / f0},
    }
    path.write_text(tomli_w.dumps(raw))
    return path


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1,
                      dashboard_address=None) as lc, Client(lc) as c:
        yield c


def _rows(out):
    import csv

    return list(csv.DictReader((out / "frequency_sweep.csv").read_text().splitlines()))


# ------------------------------------------------------------------------- the references

FN_LIN = 100.0
K_LIN = M * (2 * math.pi * FN_LIN) ** 2
ZETA = 0.05


def _linear_amplitude(f):
    b = f / FN_LIN
    return P0 / K_LIN / math.sqrt((1 - b * b) ** 2 + (2 * ZETA * b) ** 2)


def _dh_u(b):
    return math.sin(math.pi / b) / (b * (1 + math.cos(math.pi / b)))


def _dh_amplitude(b, r):
    return math.sqrt(1 / (1 - b**2) ** 2 - r**2 * _dh_u(b) ** 2)


def _dh_bound(b):
    return ((1 - b**2) ** 2 * _dh_u(b) ** 2 + ((1 - b**2) / b**2) ** 2) ** -0.5


# ------------------------------------------------------------------------- resonance curves


def test_linear_frequency_response_and_its_peak(tmp_path, client):
    """Friction zero: every point's amplitude and V within 2 % of the closed form (measured
    within 0.9 %); three refinement rounds put the V peak at fn = 100 Hz within their
    resolution; the operating frequency 105 Hz is within 10 % of it: near a resonance."""
    from combviz.studies.fsweep_run import run_frequency_sweep

    c = 2 * ZETA * math.sqrt(K_LIN * M)
    sess = _design(tmp_path / "linear.toml", k=K_LIN, f0=105.0, damping=c, duration=0.4,
                   window_cycles=12)
    out = tmp_path / "out"
    rep = run_frequency_sweep(sess, out, f_from=60, f_to=300, points=13, refine=3,
                              client=client, quiet=True, modes="installed")
    assert rep["failed"] == 0 and not rep["interrupted"]
    # the installed assembly's own mode (combviz modes): sqrt(k/m)/2pi = 100 Hz, marked and
    # named beside the peak it causes
    (mode,) = rep["modes"]
    assert mode["frequency_hz"] == pytest.approx(FN_LIN, rel=5e-3)
    assert "junctions stuck" in mode["label"] and "junctions stuck" in rep["modes_note"]
    rows = _rows(out)
    fs = [float(r["frequency_hz"]) for r in rows]
    assert 105.0 in fs and fs == sorted(fs) and len(rows) > 14  # f0 and refined points
    for r in rows:
        f = float(r["frequency_hz"])
        x = _linear_amplitude(f)
        assert float(r["bodies.block.amplitude_m"]) == pytest.approx(x, rel=0.02), f
        assert float(r["groups.pad.rubbing_velocity_m_s"]) == pytest.approx(4 * f * x,
                                                                            rel=0.02), f
        assert float(r["groups.pad.load_n"]) == pytest.approx(10.0, rel=1e-6)
        assert float(r["groups.pad.lv_w"]) == pytest.approx(40.0 * f * x, rel=0.02), f
    # the point at the operating frequency is the session's own run (same figures)
    from combviz.studies.evaluate import evaluate_point

    own = evaluate_point({"session": {"design": str(sess)}, "overrides": {}, "run": {}})
    (at_f0,) = [r for r in rows if float(r["frequency_hz"]) == 105.0]
    assert float(at_f0["groups.pad.lv_w"]) == pytest.approx(own["groups"]["pad"]["lv_w"],
                                                            rel=1e-7)
    v_peaks = [p for p in rep["peaks"] if p["quantity"] == "rubbing_velocity_m_s"]
    assert len(v_peaks) == 1
    (pk,) = v_peaks
    assert pk["resolution_hz"] <= 1.25  # 20 Hz / 2^3 / 2
    assert abs(pk["frequency_hz"] - FN_LIN) <= pk["resolution_hz"]
    assert pk["nearest_mode"]["frequency_hz"] == pytest.approx(FN_LIN, rel=5e-3)
    v = rep["verdict"]
    assert v["near_resonance"] and v["peak"]["bodies"][0]["body"] == "block"
    md = (out / "frequency_sweep.md").read_text()
    assert "sits near a resonance" in md and "peaks at 100 Hz" in md
    assert (out / "fsweep_pad.png").stat().st_size > 0
    assert (out / "fsweep_bodies.png").stat().st_size > 0
    assert (out / "frequency_sweep.html").read_text().startswith("<!DOCTYPE html>")


def test_den_hartog_coulomb_resonance_curve(tmp_path, client):
    """Coulomb friction F0 = 0.4 P0 on the verification's soft support (k = 4e5 N/m: fn =
    63.7 Hz), swept from b = 0.63 to 2.5: amplitude and V = 4 f X within 2 % of Den Hartog
    wherever his non-stop solution holds (measured: within 1.5 %); the operating frequency
    175 Hz is far from the peak: not near a resonance."""
    from combviz.studies.fsweep_run import run_frequency_sweep

    k = 4e5
    fn = math.sqrt(k / M) / (2 * math.pi)
    r = 0.4
    mu = 0.5
    sess = _design(tmp_path / "dh.toml", k=k, f0=175.0, mu=mu, preload=r * P0 / mu,
                   duration=0.45, window_cycles=12)
    out = tmp_path / "out"
    rep = run_frequency_sweep(sess, out, f_from=40, f_to=160, points=13, refine=0,
                              client=client, quiet=True)
    assert rep["failed"] == 0
    compared = 0
    for row in _rows(out):
        f = float(row["frequency_hz"])
        b = f / fn
        if abs(b - 1) < 0.05 or r >= _dh_bound(b):
            continue
        x = _dh_amplitude(b, r) * P0 / k
        assert float(row["bodies.block.amplitude_m"]) == pytest.approx(x, rel=0.02), f
        assert float(row["groups.pad.rubbing_velocity_m_s"]) == pytest.approx(4 * f * x,
                                                                            rel=0.02), f
        compared += 1
    assert compared >= 12
    assert not rep["verdict"]["near_resonance"]
    assert rep["verdict"]["peak"]["frequency_hz"] < 80


# ------------------------------------------------------------------------- resume


def test_resume_completes_without_recomputing_done_points(tmp_path, client):
    """A sweep cut short (its store holds 3 points and a torn line) is completed by --resume:
    the 3 are not recomputed (their lines stay as they were), the rest are, and the result is
    the full sweep."""
    from combviz.studies.fsweep_run import run_frequency_sweep
    from combviz.studies.store import read_records

    c = 2 * ZETA * math.sqrt(K_LIN * M)
    sess = _design(tmp_path / "lin.toml", k=K_LIN, f0=175.0, damping=c, duration=0.2,
                   window_cycles=8)
    out = tmp_path / "out"
    kw = dict(f_from=60, f_to=180, points=5, refine=1, client=client, quiet=True)
    full = run_frequency_sweep(sess, out, **kw)
    n = full["points"]
    assert full["computed"] == n and n > 6  # 5 + f0 + the refinement beside the peak
    store = out / "results.jsonl"
    lines = store.read_text().splitlines()
    store.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])
    again = run_frequency_sweep(sess, out, resume=True, **kw)
    assert again["skipped"] == 3 and again["computed"] == n - 3 and again["points"] == n
    assert store.read_text().splitlines()[:3] == lines[:3]
    recs = read_records(store)
    assert len({r["id"] for r in recs}) == len(recs) == n
    assert json.loads((out / "frequency_sweep.json").read_text())["points"] == n


# ------------------------------------------------------------------------- the drive


def test_harmonics_rules_and_the_combustor_drive():
    """scale moves every harmonic with the fundamental, fundamental only those at f0;
    amplitudes and phases are kept.  The MS9E's drive is its dynamic pressure: at 350 Hz
    F1-F3 pulsate at 350 Hz with each station's amplitude ratio and phase of the acoustic
    model at 350 Hz (the standing field is re-solved at the moved frequency)."""
    from combviz.combustor import acoustics
    from combviz.combustor.spec import CombustorSpec
    from combviz.design.load import load_session, read_toml
    from combviz.studies.evaluate import absolute_session, session_from_raw
    from combviz.studies.fsweep import find_drive, moved_harmonics

    hs = [{"amplitude": "2 N", "frequency_hz": 100.0, "phase_rad": 0.3},
          {"amplitude": 1.0, "frequency_hz": "200 Hz"}, {"amplitude": 0.5, "frequency_hz": 50}]
    sc = moved_harmonics(hs, 150.0, 50.0, "scale")
    assert [h["frequency_hz"] for h in sc] == pytest.approx([300.0, 600.0, 150.0])
    assert sc[0]["amplitude"] == "2 N" and sc[0]["phase_rad"] == 0.3
    fu = moved_harmonics(hs, 150.0, 50.0, "fundamental")
    assert [float(str(h["frequency_hz"]).split()[0]) for h in fu] == [100.0, 200.0, 150.0]

    base = str(REPO / "sessions" / "ms9e_baseline.toml")
    sess = load_session(base, install=False)
    drive = find_drive(sess.raw_design, sess.design, file=base)
    assert list(drive.lists) == ["operating_point.dynamic_pressure.harmonics"]
    assert drive.f0_hz == 175.0
    moved = {k: moved_harmonics(v, 350.0, 175.0, "scale") for k, v in drive.lists.items()}
    raw = absolute_session(read_toml(base), sess.path.parent)
    at350 = session_from_raw(raw, moved, install=False).design
    spec = CombustorSpec.model_validate(sess.raw_design)
    head = sess.design.loads["F1"].harmonics_si()[0][0]
    for name, s_m, turn in (("F1", 0.0, math.pi), ("F2", 0.9, 0.0), ("F3", 1.7, math.pi)):
        (a0, f_0, ph0), = sess.design.loads[name].harmonics_si()
        (a1, f_1, ph1), = at350.loads[name].harmonics_si()
        assert f_0 == 175.0 and f_1 == 350.0
        for f, a, ph in ((175.0, a0, ph0), (350.0, a1, ph1)):
            ratio, delay = acoustics.station_pressure(spec, s_m, f)
            assert a == pytest.approx(ratio * head, rel=1e-9)
            assert math.remainder(ph - delay - turn, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("args, expect", [
    (["--from", "400", "--to", "50"], "expected 0 < --from < --to"),
    (["--from", "100", "--to", "100"], "expected 0 < --from < --to"),
    (["--points", "1"], "at least 2 points"),
    (["--points", "many"], "at least 2 points"),
    (["--from", "fast"], "key '--from'"),
    (["--harmonics", "odd"], "unknown harmonics rule"),
    (["--to", "300"], "cannot resolve 300 Hz"),  # dt 2e-4 s: 16.7 steps per cycle
])
def test_bad_input_one_line_exit_2(tmp_path, capsys, args, expect):
    sess = _design(tmp_path / "coarse.toml", k=K_LIN, f0=50.0, damping=10.0, duration=1.0,
                   window_cycles=4, dt=2e-4)
    out = tmp_path / "out"
    argv = ["frequency-sweep", str(sess), "--out", str(out), "--quiet", "--from", "20",
            "--to", "200", *args]
    assert main(argv) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("combviz: error:"), err
    assert expect in err[0]
    assert not out.exists()


def test_a_design_without_pulsation_is_refused(tmp_path, capsys):
    sess = _design(tmp_path / "still.toml", k=K_LIN, f0=100.0, damping=10.0)
    raw = sess.read_text().replace("amplitude = 4.0", "amplitude = 0.0")
    sess.write_text(raw)
    assert main(["frequency-sweep", str(sess), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no load of the design pulsates" in err[0]


# ------------------------------------------------------------------------- peaks and modes


def test_peaks_bands_and_modes_on_given_points():
    """Pure functions on hand-made points: a resonance at 190 Hz (8.6 % above f0 = 175 Hz) is
    a peak near f0 with a 10 % band and not with 5 %; a 10 % bump is no peak; the nearest of
    the given modes is named (pairs or an object with frequencies_hz and dominant) and every
    mode is drawn on the group's figure."""
    from types import SimpleNamespace

    from combviz.studies.fsweep import find_peaks, mode_marks
    from combviz.studies.fsweep_report import group_figure

    def rec(f):
        v = 1e-3 / math.sqrt((1 - (f / 190) ** 2) ** 2 + (0.1 * f / 190) ** 2)
        bump = 1.0 + (0.1 if abs(f - 300) < 1 else 0.0)
        return {"id": f"f{f}", "params": {"frequency_hz": f},
                "result": {"error": None, "groups": {"g": {
                    "load_n": 100.0, "rubbing_velocity_m_s": v * bump,
                    "lv_w": 100.0 * v * bump}}}}

    recs = [rec(float(f)) for f in range(100, 401, 5)]
    modes = SimpleNamespace(frequencies_hz=[120.0, 188.0], dominant=["liner pitch", "tp bounce"])
    assert mode_marks(modes) == [(120.0, "mode 1 liner pitch"), (188.0, "mode 2 tp bounce")]
    peaks = find_peaks(recs, 175.0, 10.0, modes)
    assert {(p["quantity"], p["frequency_hz"]) for p in peaks} == {
        ("rubbing_velocity_m_s", 190.0), ("lv_w", 190.0)}
    assert all(p["near_f0"] and p["nearest_mode"]["label"] == "mode 2 tp bounce" for p in peaks)
    assert not any(p["near_f0"] for p in find_peaks(recs, 175.0, 5.0, [(120.0, "m")]))
    rows = [{"frequency_hz": r["params"]["frequency_hz"],
             **{f"groups.g.{q}": v for q, v in r["result"]["groups"]["g"].items()}}
            for r in recs]
    fig = group_figure(rows, "g", f0=175.0, band_pct=10.0, peaks=peaks,
                       modes=[(120.0, "a"), (188.0, "b")])
    dotted = [ln for ln in fig.axes[0].get_lines() if ln.get_linestyle() == ":"]
    assert sorted(ln.get_xdata()[0] for ln in dotted) == [120.0, 188.0]
