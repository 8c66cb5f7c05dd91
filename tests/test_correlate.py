"""combviz correlate and the accelerometer targets of combviz calibrate (issue 14, items 1-3).

The synthetic test: four independent forced oscillators a-d with an accelerometer each.  The
"measured" record is a run of the same design with a known change -- block a's support
stiffness +20 %, block b's drive lagging 30 degrees -- on a clock 137 ms late, sampled at
2 kHz with a 50 ms pre-trigger, 5 % noise added, c_x written in g and time in ms.  Correlated
against the unchanged model, a_x and b_x must be flagged (and for the right reason), c_x and
d_x not, and the offset recovered; calibrated against the measured RMS and peak amplitude,
the stiffness must come back within 5 %.  Expected values are from the construction of the
data (the change made, the clock shift applied), not from combviz.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from combviz.cli import main
from combviz.correlate import signals as S
from combviz.correlate.analysis import align
from combviz.errors import InputError

OFFSET_S = 0.137
STIFFNESS = 10000.0
CHANGED_STIFFNESS = 1.2 * STIFFNESS
LAG_DEG = 30.0
FS_MEASURED = 2000.0


def _design_text() -> str:
    out = ['name = "four_oscillators"',
           'description = "four independent forced damped oscillators (tests/test_correlate.py)"',
           "", "[gravity]", "vector_m_s2 = [0.0, 0.0, -9.80665]", ""]
    for i, b in enumerate("abcd"):
        y = 0.5 * i
        out += [f"[bodies.{b}]", "mass_kg = 1.0", f"com_m = [0.0, {y}, 0.0]",
                "inertia_kg_m2 = { xx = 1e-3, yy = 1e-3, zz = 1e-3 }", "",
                f"[joints.rail_{b}]", 'type = "slider"', 'parent = "ground"', f'child = "{b}"',
                f"origin_m = [0.0, {y}, 0.0]", "axis = [1.0, 0.0, 0.0]",
                f"stiffness = {STIFFNESS}", 'damping = "40 N*s/m"', "",
                f"[loads.drive_{b}]", f'body = "{b}"', "direction = [1.0, 0.0, 0.0]",
                'frame = "world"', "static = 0.0", "ramp = false",
                'harmonics = [{ amplitude = "10 N", frequency_hz = 12.0, phase_rad = 0.0 }, '
                '{ amplitude = "3 N", frequency_hz = 36.0, phase_rad = 0.0 }]', "",
                f"[accelerometers.{b}_x]", f'body = "{b}"', f"point_m = [0.0, {y}, 0.0]",
                "direction = [1.0, 0.0, 0.0]", ""]
    out += ["[run]", "duration_s = 1.0", "dt_s = 2e-4", "steady_window_s = 0.5",
            "sample_rate_hz = 2000.0", 'outputs = ["summary"]']
    return "\n".join(out) + "\n"


def _write_csv(path: Path, t_s, cols: dict[str, np.ndarray], units: dict[str, str]) -> None:
    hdr = "time (ms)," + ",".join(f"{n} ({units.get(n, 'm/s^2')})" for n in cols)
    np.savetxt(path, np.column_stack([t_s * 1e3, *cols.values()]), delimiter=",", header=hdr,
               comments="")


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    from combviz.engine.sim import simulate
    from combviz.design.load import load_session

    d = tmp_path_factory.mktemp("correlate")
    (d / "four.toml").write_text(_design_text())
    (d / "model.toml").write_text('name = "model"\ndesign = "four.toml"\n')
    (d / "changed.toml").write_text(
        'name = "changed"\ndesign = "four.toml"\n[overrides]\n'
        f'"joints.rail_a.stiffness" = {CHANGED_STIFFNESS}\n'
        # a phase lag of the drive of b (phase_rad is a lag: sin(w t - phase))
        f'"loads.drive_b.harmonics.0.phase_rad" = {math.radians(LAG_DEG)}\n'
        f'"loads.drive_b.harmonics.1.phase_rad" = {3 * math.radians(LAG_DEG)}\n')
    res = simulate(load_session(d / "changed.toml").design)
    rng = np.random.default_rng(7)
    tm = np.arange(-0.05, 1.0, 1.0 / FS_MEASURED)  # the test's clock, a 50 ms pre-trigger
    cols = {}
    for j, n in enumerate(res.accel_names):
        x = res.accel_m_s2[:, j] - res.accel_m_s2[:, j].mean()
        y = np.interp(tm - OFFSET_S, res.t_s, x, left=0.0, right=0.0)
        y = y + 0.05 * np.std(y) * rng.standard_normal(tm.size)
        cols[n] = y / 9.80665 if n == "c_x" else y
    _write_csv(d / "measured.csv", tm, cols, {"c_x": "g"})
    return d


@pytest.fixture(scope="module")
def correlated(synthetic):
    out = synthetic / "corr"
    assert main(["correlate", str(synthetic / "model.toml"), "--measured",
                 str(synthetic / "measured.csv"), "--out", str(out), "--quiet"]) == 0
    return out, json.loads((out / "correlation.json").read_text())


# --------------------------------------------------------------------------- 1. instrumentation


@pytest.mark.parametrize("name", ["ms9e", "ms9e_u"])
def test_combustor_designs_carry_the_tests_twelve_accelerometers(name):
    from combviz.combustor.build import build_design
    from combviz.combustor.spec import CombustorSpec
    from combviz.design.load import builtin_designs, load_design, read_design_raw

    design, _, _ = load_design(name, install=False)
    acc = design.accelerometers
    want = {f"{s}_{a}" for s in ("liner_head", "liner_aft", "tp_inlet", "tp_aft") for a in "xyz"}
    assert set(acc) == want
    assert sum(a.body == "liner" for a in acc.values()) == 6
    # on the bent TP's two segments: the inlet station on "tp", the aft frame's on "tp_aft"
    assert sum(a.body == "tp" for a in acc.values()) == 3
    assert sum(a.body == "tp_aft" for a in acc.values()) == 3
    for n, a in acc.items():
        assert len(a.note) > 40, n  # the reason beside each
        axis = "xyz".index(n[-1])
        assert a.direction[axis] == 1.0 and sum(abs(v) for v in a.direction) == 1.0
    # the explicit entries are where the combustor's placement rules put them (within 1 mm)
    raw = read_design_raw(builtin_designs()[name])
    raw.pop("accelerometers")
    rule = build_design(CombustorSpec.model_validate(raw))["accelerometers"]
    assert set(rule) == want
    for n in want:
        assert np.allclose(acc[n].point_m, rule[n]["point_m"], atol=1e-3), n
    # the aft frame station moves with the TP's length (the MS9E-U's is 381 mm longer) along
    # its bent centreline (a 13 deg arc from the inlet at x = 0.9 m): 30 mm ahead of the exit
    # along the machine axis, half the 0.20 m frame out along the machine radial
    c, big_l = math.radians(13), (0.80 if name == "ms9e" else 0.80 + 0.381)
    x_aft = acc["tp_aft_z"].point_m[0]
    assert x_aft == pytest.approx(0.9 + big_l * math.sin(c) / c - 0.03 * math.cos(c)
                                  - 0.1 * math.sin(c), abs=1e-4)


def test_accelerometers_are_overridable_from_a_session(tmp_path):
    from combviz.design.load import load_session

    s = tmp_path / "s.toml"
    s.write_text('design = "ms9e"\n[overrides]\n"accelerometers.liner_aft_z.point_m.0" = 0.7\n'
                 '"accelerometers.tp_aft_y.direction" = [0.0, 0.6, 0.8]\n'
                 '"accelerometers.tp_aft_y.body" = "liner"\n')
    d = load_session(s, install=False).design
    assert d.accelerometers["liner_aft_z"].point_m[0] == pytest.approx(0.7)
    assert d.accelerometers["tp_aft_y"].body == "liner"
    assert np.allclose(d.accelerometers["tp_aft_y"].direction, [0.0, 0.6, 0.8])
    s.write_text('design = "ms9e"\n[overrides]\n"accelerometers.liner_aft_q.point_m.0" = 0.7\n')
    with pytest.raises(InputError, match="liner_aft"):
        load_session(s, install=False)


# --------------------------------------------------------------------------- the measures


def test_trac_frac_and_features_on_known_signals():
    fs, f0 = 2000.0, 12.0
    t = np.arange(0, 0.5, 1 / fs)
    x = 3.0 * np.sin(2 * np.pi * f0 * t)
    assert S.trac(x, 2.5 * x + 7.0) == pytest.approx(1.0, abs=1e-12)  # shape, not scale or mean
    assert S.trac(x, 3.0 * np.cos(2 * np.pi * f0 * t)) == pytest.approx(0.0, abs=2e-3)
    # 30 degrees out of phase: TRAC = cos^2(30 deg)
    y = 3.0 * np.sin(2 * np.pi * f0 * t - math.radians(30))
    assert S.trac(x, y) == pytest.approx(math.cos(math.radians(30)) ** 2, abs=5e-3)
    assert S.frac(x, 0.5 * x) == pytest.approx(1.0, abs=1e-12)
    # FRAC compares spectral shapes: |sum conj(X) M|^2 / (sum |X|^2 sum |M|^2) of two tones
    w3 = 2 * np.pi * 3 * f0 * t
    two = x / 3.0 + np.sin(w3)
    assert S.frac(two, x / 3.0 + 2 * np.sin(w3)) == pytest.approx(9 / 10, abs=0.01)
    assert S.frac(two, x / 3.0 + np.sin(w3 - math.pi / 2)) == pytest.approx(0.5, abs=0.01)
    assert S.frac(x, y) == pytest.approx(1.0, abs=1e-3)  # one tone: a phase shift is global
    assert S.frac(x, 3.0 * np.sin(2 * np.pi * 3 * f0 * t)) < 0.01
    f = S.features(t, 2.0 + x + 0.5 * np.sin(2 * np.pi * 36.0 * t))
    assert f["rms_m_s2"] == pytest.approx(math.sqrt(4.5 + 0.125), rel=2e-3)
    assert f["peak_frequency_hz"] == pytest.approx(f0, rel=1e-3)
    assert f["peak_amplitude_m_s2"] == pytest.approx(3.0, rel=0.01)
    assert np.degrees(np.angle(S.tone(y, fs, f0) / S.tone(x, fs, f0))) == pytest.approx(
        -30.0, abs=0.5)  # measured lagging: negative


def test_align_recovers_a_clock_offset_of_either_sign():
    t = np.arange(0, 1.0, 1 / 2000.0)

    def sig(tt):
        return np.where(tt >= 0, np.sin(2 * np.pi * 12 * tt) * np.clip(tt / 0.05, 0, 1), 0.0)

    for off in (0.0213, -0.0313, 0.137):
        tm = np.arange(-0.05, 1.0, 1 / 1500.0)
        al = align(t, {"a": sig(t)}, tm, {"a": sig(tm - off)}, cycle_s=1 / 12,
                   window_start_s=0.5)
        assert al["offset_s"] == pytest.approx(off, abs=2e-4), off


def test_a_channel_neither_signal_excites_is_reported_not_judged():
    from combviz.correlate.analysis import correlate_signals

    rng = np.random.default_rng(2)
    t = np.arange(0, 1.0, 1 / 2000.0)
    x = np.sin(2 * np.pi * 12 * t)
    model = {"a": x, "lateral": 1e-7 * rng.standard_normal(t.size)}
    meas = {"a": x + 0.01 * rng.standard_normal(t.size),
            "lateral": 1e-7 * rng.standard_normal(t.size)}
    c = correlate_signals(t, model, (0.5, 1.0), t, meas, cycle_s=1 / 12)
    ch = {d["channel"]: d for d in c.channels}
    assert ch["lateral"]["quiet"] and not ch["lateral"]["flagged"]  # noise against noise
    assert not ch["a"]["flagged"] and c.flagged == []
    # the measurement excites it, the model does not: flagged
    meas["lateral"] = 0.1 * np.sin(2 * np.pi * 36 * t)
    c = correlate_signals(t, model, (0.5, 1.0), t, meas, cycle_s=1 / 12)
    assert c.flagged == ["lateral"]
    assert "does not excite" in c.channels[1]["why"][0]


# --------------------------------------------------------------------------- 2. correlate


def test_correlate_flags_the_changed_channels_and_recovers_the_offset(correlated):
    out, rep = correlated
    assert rep["offset"]["offset_s"] == pytest.approx(OFFSET_S, abs=2e-4)  # 0.4 sample at 2 kHz
    assert not rep["offset"]["ambiguous"]
    ch = {c["channel"]: c for c in rep["channels"]}
    assert set(rep["flagged"]) == {"a_x", "b_x"}
    # a: stiffer support -> smaller response below resonance; the RMS and the 12 Hz peak say so
    assert ch["a_x"]["rms_ratio"] > 1.15
    assert any("RMS" in w for w in ch["a_x"]["why"])
    # b: the drive lags 30 deg: same RMS, the phase and TRAC (cos^2 30 = 0.75 at 12 Hz) say so
    assert ch["b_x"]["rms_ratio"] == pytest.approx(1.0, abs=0.03)
    assert ch["b_x"]["phase_deg"] == pytest.approx(-LAG_DEG, abs=2.0)
    assert ch["b_x"]["trac"] < 0.85
    for n in ("c_x", "d_x"):  # unchanged (c_x measured in g): the model matches
        assert ch[n]["trac"] > 0.99 and ch[n]["frac"] > 0.99, n
        assert ch[n]["rms_ratio"] == pytest.approx(1.0, abs=0.02), n
        assert abs(ch[n]["phase_deg"]) < 1.0, n
        p = max(ch[n]["peaks"], key=lambda q: q["model_amplitude_m_s2"])
        assert p["model_frequency_hz"] == pytest.approx(12.0, rel=2e-3)
        assert p["amplitude_ratio"] == pytest.approx(1.0, abs=0.02)
    # transfer ratios against a_x at 12 Hz: c/a is 1 in the model (identical oscillators) and
    # the 12 Hz amplitude ratio of a's change in the measurement
    tr = {t["channel"]: t for t in rep["transfer"]}
    assert tr["c_x"]["reference"] == "a_x" and tr["c_x"]["model_ratio"] == pytest.approx(1.0, 1e-3)
    a12 = max(ch["a_x"]["peaks"], key=lambda q: q["model_amplitude_m_s2"])["amplitude_ratio"]
    assert tr["c_x"]["measured_ratio"] == pytest.approx(a12, rel=0.03)
    assert tr["b_x"]["measured_phase_deg"] == pytest.approx(tr["b_x"]["model_phase_deg"]
                                                            - LAG_DEG - ch["a_x"]["phase_deg"],
                                                            abs=3.0)
    for f in ("correlation.md", "correlation.html", "correlation.csv", "correlation_peaks.csv",
              "correlation_time.png", "correlation_psd.png", "correlation_transfer.png",
              "correlation_targets.toml", "model/summary.json", "model/recording.rrd"):
        assert (out / f).is_file(), f
    html = (out / "correlation.html").read_text()
    assert 'src="correlation_' not in html and html.count("data:image/png;base64,") == 3
    head = (out / "correlation.csv").read_text().splitlines()[0].split(",")
    assert head[:3] == ["channel", "flagged", "rms_model_m_s2"]
    md = (out / "correlation.md").read_text()
    assert "137.0" in md and "a_x" in md


def test_correlate_logs_both_signals_and_reads_a_recording_back(correlated, synthetic, tmp_path):
    from combviz.record.measured import read_accelerometers
    from rerun.chunk import RrdReader

    out, rep = correlated
    rrd = out / "model" / "recording.rrd"
    ents = {ch.entity_path.strip("/") for ch in RrdReader(str(rrd)).stream()}
    assert {f"correlation/{n}_x" for n in "abcd"} <= ents
    names, t, v = read_accelerometers(rrd)
    assert names == ["a_x", "b_x", "c_x", "d_x"] and v.shape == (len(t), 4)
    # the model against its own recording: no offset, nothing flagged
    o2 = tmp_path / "self"
    assert main(["correlate", str(synthetic / "model.toml"), "--measured", str(rrd), "--out",
                 str(o2), "--quiet", "--no-record"]) == 0
    rep2 = json.loads((o2 / "correlation.json").read_text())
    assert abs(rep2["offset"]["offset_s"]) < 1e-4
    assert rep2["flagged"] == []


def _bad(synthetic, tmp_path, capsys, text: str | None, *, name="bad.csv"):
    f = tmp_path / name
    if text is not None:
        f.write_text(text)
    out = tmp_path / "o"
    code = main(["correlate", str(synthetic / "model.toml"), "--measured", str(f), "--out",
                 str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() and not any(p.name.startswith(".o.") for p in tmp_path.iterdir())
    return err


def test_correlate_bad_input_is_one_line_and_writes_nothing(synthetic, tmp_path, capsys):
    rows = "\n".join(f"{k * 0.5:g}, {math.sin(k):.4f}" for k in range(600))
    assert "not found" in _bad(synthetic, tmp_path, capsys, None, name="nope.csv")
    assert "no time column" in _bad(synthetic, tmp_path, capsys,
                                    "clock (s), a_x (m/s^2)\n" + rows)
    assert "furlong" in _bad(synthetic, tmp_path, capsys, "time (ms), a_x (furlong)\n" + rows)
    assert "no unit" in _bad(synthetic, tmp_path, capsys, "time (ms), a_x\n" + rows)
    assert "not increasing" in _bad(synthetic, tmp_path, capsys,
                                    "time (s), a_x (g)\n0, 1\n0.1, 2\n0.1, 3\n0.2, 1\n0.3, 2\n")
    assert "shorter than one cycle" in _bad(
        synthetic, tmp_path, capsys,
        "time (ms), a_x (g)\n" + "\n".join(f"{k * 0.5:g}, {k % 3}" for k in range(100)))
    err = _bad(synthetic, tmp_path, capsys, "time (ms), a_x (g), liner_q (g)\n"
               + "\n".join(f"{k * 0.5:g}, 1, 2" for k in range(600)))
    assert "liner_q" in err and "a_x, b_x, c_x, d_x" in err


def test_correlate_reports_channels_the_file_lacks(synthetic, tmp_path):
    lines = (synthetic / "measured.csv").read_text().splitlines()
    cut = [",".join(ln.split(",")[:4]) for ln in lines]  # time, a_x, b_x, c_x: no d_x
    f = tmp_path / "three.csv"
    f.write_text("\n".join(cut) + "\n")
    out = tmp_path / "o"
    assert main(["correlate", str(synthetic / "model.toml"), "--measured", str(f), "--out",
                 str(out), "--quiet", "--no-record"]) == 0
    rep = json.loads((out / "correlation.json").read_text())
    assert rep["missing"] == ["d_x"]
    assert [c["channel"] for c in rep["channels"]] == ["a_x", "b_x", "c_x"]
    assert "d_x" in (out / "correlation.md").read_text()


# --------------------------------------------------------------------------- 3. calibrate


def test_calibrate_recovers_the_stiffness_from_the_measured_accelerometers(correlated,
                                                                          synthetic, tmp_path):
    from combviz.calibration.calibrate import calibrate, read_targets

    out, _ = correlated
    measured = tomllib.loads((out / "correlation_targets.toml").read_text())["accelerometers"]
    targets = {
        "name": "from the test",
        "accelerometers": {
            "a_x": {"rms_m_s2": measured["a_x"]["rms_m_s2"],
                    "peak_amplitude_m_s2": f"{measured['a_x']['peak_amplitude_m_s2'] / 9.80665} g",
                    "weights": {"rms_m_s2": 2.0}},
            "c_x": {"rms_m_s2": measured["c_x"]["rms_m_s2"]}},
        "parameters": {"joints.rail_a.stiffness": {
            "min": 5000.0, "max": 20000.0, "prior": 10000.0, "prior_min": 7000.0,
            "prior_max": 14000.0, "log": True, "unit": "N/m",
            "reason": "block a's support stiffness, +-40 % (a test value)"}},
        "settings": {"max_evaluations": 30}}
    tf = tmp_path / "targets.toml"
    tf.write_text(tomli_w.dumps(targets))
    tg = read_targets(tf)
    assert tg.weights[("a_x", "rms_m_s2")] == 2.0
    assert tg.values[("a_x", "peak_amplitude_m_s2")] == pytest.approx(
        measured["a_x"]["peak_amplitude_m_s2"], rel=1e-9)  # g read as standard gravity
    rep = calibrate(synthetic / "model.toml", tf, tmp_path / "fitted.toml", workers=1)
    k = rep["parameters"]["joints.rail_a.stiffness"]["value"]
    assert k == pytest.approx(CHANGED_STIFFNESS, rel=0.05)
    rows = {(r["group"], r["quantity"]): r for r in rep["residuals"]}
    assert set(rows) == {("a_x", "rms_m_s2"), ("a_x", "peak_amplitude_m_s2"), ("c_x", "rms_m_s2")}
    assert abs(rows[("a_x", "rms_m_s2")]["residual"]) < 0.05
    fitted = tomllib.loads((tmp_path / "fitted.toml").read_text())
    assert fitted["overrides"]["joints.rail_a.stiffness"] == pytest.approx(k)
    assert {r["quantity"] for r in fitted["calibration"]["residuals"]} >= {"rms_m_s2"}
    # an accelerometer the design does not have is refused before any run
    targets["accelerometers"]["liner_q"] = {"rms_m_s2": 1.0}
    tf.write_text(tomli_w.dumps(targets))
    with pytest.raises(InputError, match="liner_q"):
        calibrate(synthetic / "model.toml", tf, tmp_path / "fitted2.toml", workers=1)
