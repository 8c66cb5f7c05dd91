"""Prediction bands from a calibration ensemble (``combviz run/compare --ensemble``).

A synthetic ensemble on the calibrated MS9E shortened to 0.15 s: three members varying the lost
hula preload and the four floating-seal loads (55, 85, 62 N against the best fit's 73.4 N).
Session B takes A's calibration and ensemble through ``overrides_from`` and sets the inner seal's
loads to 70 N itself, so the floating-seal group load changes by about (70 - s) / 2 per member:
up for members 1 and 3, down for member 2 - a change whose sign depends on the member, known by
construction.

Every band is checked against numbers the ensemble code did not produce: each member written
by hand as a session of its own (overrides expanded, no ensemble, no overrides_from) and run
with plain ``combviz run``, whose summary.json is read back; medians and ranges are taken with
``statistics`` here.
"""

import csv
import json
import statistics
import tomllib
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
SHORT_RUN = {"duration_s": 0.15, "ramp_s": 0.03, "steady_window_s": 0.05}
SEALS = [f"floating_seals.{s}.{d}_load_n" for s in ("outer", "inner") for d in ("axial", "radial")]
B_OWN = {"floating_seals.inner.axial_load_n": 70.0, "floating_seals.inner.radial_load_n": 70.0}
MEMBERS = [  # (lost hula preload N, every floating-seal load N, max |residual|)
    (30.0, 55.0, 0.08), (35.0, 85.0, 0.09), (32.0, 62.0, 0.07)]
# (ensemble key, summary.json group key)
QUANTITIES = [("load_n", "mean_load_n"), ("slip_velocity_m_s", "mean_slip_velocity_m_s"),
              ("rubbing_velocity_m_s", "mean_rubbing_velocity_m_s"), ("lv_w", "mean_lv_w")]


def _member_overrides(pre: float, seal: float) -> dict:
    return {"hula.lost_preload_n": pre, **{k: seal for k in SEALS}}


def _write(path: Path, data: dict) -> Path:
    path.write_text(tomli_w.dumps(data))
    return path


def _session_a(tmp: Path, *, name: str = "ens_a", members=MEMBERS) -> Path:
    raw = tomllib.loads(BASELINE.read_text())
    raw["name"] = name
    raw["run"] = dict(SHORT_RUN)
    raw.setdefault("calibration", {})["ensemble"] = [
        {"max_abs_residual": r, "overrides": _member_overrides(p, s)} for p, s, r in members]
    return _write(tmp / f"{name}.toml", raw)


def _session_b(tmp: Path, a: Path, *, name: str = "ens_b") -> Path:
    return _write(tmp / f"{name}.toml", {
        "name": name, "design": "ms9e", "overrides_from": [a.name], "overrides": B_OWN,
        "run": dict(SHORT_RUN)})


def _run(*args) -> int:
    return main([str(a) for a in args])


def _figures(summary_path: Path) -> dict:
    s = json.loads(summary_path.read_text())
    assert "ensemble" not in s  # a plain run has no band
    return {"groups": {g: {k: v[sk] for k, sk in QUANTITIES} for g, v in s["groups"].items()},
            "interval": s["inspection_interval_h"]}


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    """Sessions A and B, and every member of each run by hand as its own session."""
    tmp = tmp_path_factory.mktemp("ensemble")
    a = _session_a(tmp)
    b = _session_b(tmp, a)
    best = tomllib.loads(BASELINE.read_text())["overrides"]
    indep = {"a": [], "b": []}
    # only summary.json of a member's own run is read: no report, contacts.csv or time series
    # (`run.outputs` chooses files, never figures: combviz/outputs.py computes the summary
    # before it looks at the list)
    run = {**SHORT_RUN, "outputs": ["summary"]}
    for k, (pre, seal, _) in enumerate(MEMBERS, 1):
        ov = _member_overrides(pre, seal)
        sa = _write(tmp / f"indep_a{k}.toml", {"name": f"indep_a{k}", "design": "ms9e",
                                               "overrides": {**best, **ov}, "run": run})
        sb = _write(tmp / f"indep_b{k}.toml", {"name": f"indep_b{k}", "design": "ms9e",
                                               "overrides": {**best, **ov, **B_OWN},
                                               "run": run})
        for side, sess in (("a", sa), ("b", sb)):
            out = tmp / "runs" / sess.stem
            # 0.15 s runs need not be steady (exit 4): their figures are compared here
            assert _run("run", sess, "--out", out, "--no-record", "--quiet",
                        "--allow-invalid") == 0
            indep[side].append(_figures(out / "summary.json"))
    return {"tmp": tmp, "a": a, "b": b, "indep": indep}


@pytest.fixture(scope="module")
def ens_run(setup):
    out = setup["tmp"] / "runs" / "a_ensemble"
    assert _run("run", setup["a"], "--ensemble", "--out", out, "--no-record", "--quiet",
                "--workers", "2", "--allow-invalid") == 0
    return out


@pytest.fixture(scope="module")
def ens_compare(setup):
    out = setup["tmp"] / "runs" / "compare"
    assert _run("compare", setup["a"], setup["b"], "--ensemble", "--out", out, "--quiet",
                "--workers", "2") == 0
    return out


# --------------------------------------------------------------------------- (a) the run band


def test_run_band_equals_the_members_run_one_by_one(setup, ens_run):
    summ = json.loads((ens_run / "summary.json").read_text())
    e = summ["ensemble"]
    indep = setup["indep"]["a"]
    assert e["members"] == e["evaluated"] == len(MEMBERS) and not e["failed"]
    assert not e["taken_through_overrides_from"]
    for g, qs in e["groups"].items():
        for key, skey in QUANTITIES:
            vals = [m["groups"][g][key] for m in indep]
            band = qs[key]
            assert band["median"] == pytest.approx(statistics.median(vals), rel=1e-9, abs=1e-12)
            assert band["min"] == pytest.approx(min(vals), rel=1e-9, abs=1e-12)
            assert band["max"] == pytest.approx(max(vals), rel=1e-9, abs=1e-12)
            assert band["p10"] is None and band["p90"] is None  # fewer than 5 members
            # the best fit beside is this run's own figure
            assert band["best"] == pytest.approx(summ["groups"][g][skey], rel=1e-9, abs=1e-12)
    iv = [m["interval"] for m in indep]
    assert e["inspection_interval_h"]["median"] == pytest.approx(statistics.median(iv), rel=1e-9)
    assert e["inspection_interval_h"]["min"] == pytest.approx(min(iv), rel=1e-9)
    assert e["inspection_interval_h"]["best"] == pytest.approx(summ["inspection_interval_h"])
    # the members really differ where they were told to: floating-seal load follows the preload
    seal = [m["groups"]["floating_seal"]["load_n"] for m in e["per_member"]]
    assert sorted(range(3), key=lambda i: seal[i]) == sorted(range(3), key=lambda i: MEMBERS[i][1])
    assert sum(e["interval_set_by"]["members"].values()) == len(MEMBERS)
    report = (ens_run / "report.md").read_text()
    assert "## Calibration ensemble: prediction band" in report
    assert "model-form error" in report


# ----------------------------------------------------------------------- (b) a paired compare


def _csv_rows(path: Path) -> dict:
    with open(path, newline="") as fh:
        return {(r["quantity"], r["group"]): r for r in csv.DictReader(fh)}


def test_compare_bands_are_of_paired_changes_and_flag_a_sign_flip(setup, ens_compare):
    ia, ib = setup["indep"]["a"], setup["indep"]["b"]
    rows = _csv_rows(ens_compare / "comparison.csv")
    for q, key, scale in (("mean_load", "load_n", 1.0), ("lv", "lv_w", 1.0),
                          ("mean_slip_velocity", "slip_velocity_m_s", 1e3),
                          ("mean_rubbing_velocity", "rubbing_velocity_m_s", 1e3)):
        for g in ia[0]["groups"]:
            if any(a["groups"][g][key] == 0 for a in ia):
                continue  # a stuck group: L·V_slip = V_slip = 0 in A, no relative change
            pct = [100 * (b["groups"][g][key] - a["groups"][g][key]) / a["groups"][g][key]
                   for a, b in zip(ia, ib, strict=True)]
            delta = [scale * (b["groups"][g][key] - a["groups"][g][key])
                     for a, b in zip(ia, ib, strict=True)]
            r = rows[(q, g)]
            assert r["ensemble_members"] == "3"
            assert float(r["ensemble_change_pct_median"]) == pytest.approx(
                statistics.median(pct), rel=1e-5, abs=1e-9)
            assert float(r["ensemble_change_pct_min"]) == pytest.approx(min(pct), rel=1e-5,
                                                                       abs=1e-9)
            assert float(r["ensemble_change_pct_max"]) == pytest.approx(max(pct), rel=1e-5,
                                                                       abs=1e-9)
            assert float(r["ensemble_change_median"]) == pytest.approx(
                statistics.median(delta), rel=1e-5, abs=1e-12)
    # by construction the floating-seal load rises for members 1 and 3 (55, 62 N -> halfway to
    # 70 N) and falls for member 2 (85 N): the sign depends on the calibration, and says so
    fs = rows[("mean_load", "floating_seal")]
    expected = [1 if 70.0 > s else -1 for _, s, _ in MEMBERS]
    assert (fs["ensemble_members_up"], fs["ensemble_members_down"]) == (
        str(expected.count(1)), str(expected.count(-1)))
    assert fs["ensemble_direction"].startswith(
        "sign depends on the calibration: 2 of 3 members higher load, 1 of 3 lower load")
    md = (ens_compare / "comparison.md").read_text()
    assert ("**sign depends on the calibration: 2 of 3 members higher load, 1 of 3 lower "
            "load**") in md
    assert "model-form error" in md
    # and the independent runs agree with the construction, member by member
    got = [1 if b["groups"]["floating_seal"]["load_n"] > a["groups"]["floating_seal"]["load_n"]
           else -1 for a, b in zip(ia, ib, strict=True)]
    assert got == expected


def test_compare_without_ensemble_is_unchanged(setup, ens_compare):
    """The plain compare's CSV has its seven columns; --ensemble only adds columns."""
    out = setup["tmp"] / "runs" / "compare_plain"
    assert _run("compare", setup["a"], setup["b"], "--out", out, "--quiet") == 0
    plain = (out / "comparison.csv").read_text().splitlines()
    ens = (ens_compare / "comparison.csv").read_text().splitlines()
    assert plain[0] == "quantity,group,unit,MS9E (A),MS9E (B),change_pct,conclusion"
    assert len(plain) == len(ens)
    for p, e in zip(plain, ens, strict=True):
        assert e.startswith(p)  # the best fit's comparison is the same
    assert "Calibration ensemble" not in (out / "comparison.md").read_text()


# ------------------------------------------------------------------ (c) through overrides_from


def test_ensemble_is_taken_through_overrides_from_at_its_layer(setup):
    from combviz.calibration.ensemble import find_ensemble, member_session_raw
    from combviz.studies.evaluate import session_from_raw
    from combviz.studies.study import get_by_path

    ens = find_ensemble(setup["b"])
    assert ens is not None and not ens.own
    assert ens.source.resolve() == setup["a"].resolve()
    assert [m.overrides["hula.lost_preload_n"] for m in ens.members] == [p for p, _, _ in MEMBERS]
    assert find_ensemble(setup["a"]).own
    # member 2 applied to B: its values replace the inherited best fit, B's own values stay
    sess = session_from_raw(member_session_raw(setup["b"], ens, ens.members[1]))
    rd = sess.raw_design
    assert get_by_path(rd, "hula.lost_preload_n") == 35.0
    assert get_by_path(rd, "floating_seals.outer.axial_load_n") == 85.0
    assert get_by_path(rd, "floating_seals.inner.axial_load_n") == 70.0  # B's own override
    best = tomllib.loads(BASELINE.read_text())["overrides"]
    key = "transition_piece.forward_support.radial_stiffness_n_per_m"  # not in the member
    assert get_by_path(rd, key) == pytest.approx(best[key])
    # applied to A (its own ensemble): the member replaces A's own overrides
    ea = find_ensemble(setup["a"])
    rd_a = session_from_raw(member_session_raw(setup["a"], ea, ea.members[1])).raw_design
    assert get_by_path(rd_a, "floating_seals.inner.axial_load_n") == 85.0


def test_compare_b_side_members_match_b_members_run_by_hand(setup, ens_compare):
    """B's members (taken through overrides_from) are the hand-expanded B member sessions."""
    rows = _csv_rows(ens_compare / "comparison.csv")
    ia, ib = setup["indep"]["a"], setup["indep"]["b"]
    pct = [100 * (b["interval"] - a["interval"]) / a["interval"]
           for a, b in zip(ia, ib, strict=True)]
    r = rows[("inspection_interval", "")]
    assert float(r["ensemble_change_pct_median"]) == pytest.approx(statistics.median(pct),
                                                                   rel=1e-5, abs=1e-9)
    assert float(r["ensemble_change_pct_max"]) == pytest.approx(max(pct), rel=1e-5, abs=1e-9)


# ------------------------------------------------------------------------ (d), (e) bad input


def _bad_session(tmp: Path, name: str, member: int, key: str, value) -> Path:
    a = _session_a(tmp, name=name)
    raw = tomllib.loads(a.read_text())
    raw["calibration"]["ensemble"][member]["overrides"][key] = value
    return _write(a, raw)


@pytest.mark.parametrize("key, value, expect", [
    ("hula.lost_preload_nn", 30.0, "unknown key"),
    ("nosuch.table.x_m", 1.0, "does not exist in the design"),
    ("hula.lost_preload_n", "thirty", "cannot read"),
    ("hula.lost_preload_n", -5.0, "greater than or equal to 0"),
])
def test_bad_member_is_one_input_error(tmp_path, capsys, key, value, expect):
    bad = _bad_session(tmp_path, "bad", 1, key, value)
    out = tmp_path / "out"
    assert _run("run", bad, "--ensemble", "--out", out, "--quiet") == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert str(bad) in err and "ensemble member 2" in err and expect in err
    assert f'calibration.ensemble[1].overrides."{key}"' in err
    assert not out.exists()


def test_bad_member_taken_through_overrides_from_names_the_file_holding_it(tmp_path, capsys):
    bad = _bad_session(tmp_path, "bad_a", 2, "hula.lost_preload_nn", 30.0)
    b = _session_b(tmp_path, bad)
    out = tmp_path / "out"
    assert _run("compare", bad, b, "--ensemble", "--out", out, "--quiet") == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "ensemble member 3" in err and "lost_preload_nn" in err
    assert not out.exists()


def test_malformed_ensemble_is_an_input_error(tmp_path, capsys):
    a = _session_a(tmp_path)
    raw = tomllib.loads(a.read_text())
    raw["calibration"]["ensemble"][0] = {"max_abs_residual": 0.1}
    _write(a, raw)
    assert _run("run", a, "--ensemble", "--out", tmp_path / "out", "--quiet") == 2
    err = capsys.readouterr().err
    assert "ensemble member 1 has no overrides" in err and "calibration.ensemble[0]" in err


def _plain(tmp: Path, name: str) -> Path:
    raw = tomllib.loads(BASELINE.read_text())
    raw.pop("calibration", None)
    return _write(tmp / f"{name}.toml", {**raw, "name": name})


def test_ensemble_flag_on_a_session_without_one_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    plain, plain_b = _plain(tmp_path, "plain"), _plain(tmp_path, "plain_b")
    taking = _write(tmp_path / "taking.toml", {"design": "ms9e", "overrides_from": [plain.name]})
    for args in (["run", plain, "--ensemble", "--out", out, "--quiet"],
                 ["run", taking, "--ensemble", "--out", out, "--quiet"],
                 ["compare", plain, plain_b, "--ensemble", "--out", out, "--quiet"]):
        assert _run(*args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert "has no calibration ensemble" in err
        assert not out.exists()


def test_compare_refuses_two_different_ensembles(tmp_path, capsys):
    a = _session_a(tmp_path)
    other = _session_a(tmp_path, name="other", members=MEMBERS[:2])
    out = tmp_path / "out"
    assert _run("compare", a, other, "--ensemble", "--out", out, "--quiet") == 2
    assert "different calibration ensembles" in capsys.readouterr().err
    assert not out.exists()


def test_two_ensembles_in_overrides_from_are_ambiguous(tmp_path, capsys):
    a = _session_a(tmp_path)
    a2 = _session_a(tmp_path, name="a2")
    both = _write(tmp_path / "both.toml", {"design": "ms9e", "overrides_from": [a.name, a2.name]})
    assert _run("run", both, "--ensemble", "--out", tmp_path / "out", "--quiet") == 2
    assert "more than one session named in overrides_from" in capsys.readouterr().err


# ------------------------------------------------------------------------------- statistics


def test_band_against_hand_figures():
    from combviz.calibration.ensemble import band

    b = band([3.0, 1.0, 2.0])
    assert (b["median"], b["min"], b["max"], b["p10"], b["n"]) == (2.0, 1.0, 3.0, None, 3)
    # ten members 1..10: the 10 % point lies 0.9 of the way from 1 to 2 (linear between ranks)
    b = band([float(x) for x in range(10, 0, -1)])
    assert b["median"] == 5.5 and b["p10"] == pytest.approx(1.9) and b["p90"] == pytest.approx(9.1)
    assert band([float("inf"), None, 4.0]) == {"n": 1, "median": 4.0, "min": 4.0, "max": 4.0,
                                               "p10": None, "p90": None}


def test_sign_note_needs_a_significant_change_each_way():
    from combviz.report.texts import sign_note
    from combviz.calibration.ensemble import _paired

    p = _paired([100.0, 100.0, 100.0], [110.0, 90.0, 100.1])  # +10 %, -10 %, +0.1 %
    assert (p["members_up"], p["members_down"], p["members_same"]) == (1, 1, 1)
    assert sign_note(p, 3, "higher load", "lower load") == (
        "sign depends on the calibration: 1 of 3 members higher load, 1 of 3 lower load, "
        "1 of 3 no significant change")
    q = _paired([100.0, 100.0], [110.0, 99.9])  # the -0.1 % is noise, not a sign
    assert sign_note(q, 2, "higher load", "lower load") is None


def test_five_members_give_the_10_90_range_in_summary_and_report(tmp_path):
    """run_block and the report section on constructed member figures (no simulation)."""
    from pathlib import Path as P

    from combviz.report.report import _ensemble_section
    from combviz.calibration.ensemble import Ensemble, Member, run_block

    loads = [50.0, 10.0, 40.0, 20.0, 30.0]  # median 30; 10 % point 10 + 0.4 * 10 = 14

    def figs(load, interval, comp):
        return {"groups": {"g": {"load_n": load, "rubbing_velocity_m_s": 1e-3,
                                 "lv_w": load * 1e-3}},
                "inspection_interval_h": interval, "set_by": {"component": comp}}

    ens = Ensemble(P("x.toml"), True, tuple(Member(i, {"k": 1.0}) for i in range(1, 6)))
    members = [figs(v, 1000.0 * v, "nozzle" if v > 20 else "seal") for v in loads]
    block = run_block(ens, figs(33.0, 3300.0, "nozzle"), members)
    b = block["groups"]["g"]["load_n"]
    assert (b["best"], b["median"], b["min"], b["max"]) == (33.0, 30.0, 10.0, 50.0)
    assert b["p10"] == pytest.approx(14.0) and b["p90"] == pytest.approx(46.0)
    assert block["inspection_interval_h"]["median"] == 30000.0
    assert block["interval_set_by"]["members"] == {"nozzle": 3, "seal": 2}
    text = "\n".join(_ensemble_section({"ensemble": block}))
    assert "10–90 %" in text and "14.00 N" in text and "46.00 N" in text
    assert "nozzle (3 of 5 members)" in text
