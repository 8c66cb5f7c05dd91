"""``combviz attribute``: the differences between two resolved designs, one-at-a-time points
both ways, cases with known answers, bad input.  Simulations are the calibrated MS9E
shortened to 0.3 s on one 2-worker local Dask cluster for the module."""

import csv
import json
import math
import tomllib
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
MS9EU = REPO / "sessions" / "ms9eu_baseline.toml"
SHORT_RUN = {"duration_s": 0.3, "ramp_s": 0.05, "steady_window_s": 0.1}
LB = 0.45359237  # kg
LB_IN2 = LB * 0.0254**2  # kg m^2


@pytest.fixture(scope="module")
def scheduler():
    import logging

    from distributed import LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                           scheduler_kwargs={"dashboard": False})
    yield cluster.scheduler_address
    cluster.close()


def _session(tmp_path: Path, name: str, overrides: dict | None = None, run: dict | None = None,
             **kw) -> Path:
    data = {"name": name, "design": "ms9e", "overrides_from": [str(BASELINE)],
            "run": {**SHORT_RUN, **(run or {})}, **kw}
    if overrides:
        data["overrides"] = overrides
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(data))
    return p


# ------------------------------------------------------------------------- the differences


def test_ms9e_vs_ms9eu_differences_are_the_references_changes():
    """The MS9E-U changes exactly what the reference says the uprate changes (liner mass and
    inertia, thicker liner wall, TP mass and inertia, TP 15 in longer, forward support at the
    inner radius), with the reference's numbers (combustor-data.md, "Moving bodies": reference
    y = our radial z, reference Ixy = our xz).  The run settings differ too (0.5 s vs 0.8 s),
    are not design changes, and every point runs B's longer settings."""
    from combviz.studies.attribute import prepare

    prep = prepare(BASELINE, MS9EU)
    want = {
        "liner.mass_kg": (44.8 * LB, 69 * LB),
        "liner.inertia_kg_m2.xx": (1980 * LB_IN2, 3167 * LB_IN2),
        "liner.inertia_kg_m2.yy": (15544 * LB_IN2, 20454 * LB_IN2),
        "liner.inertia_kg_m2.zz": (15544 * LB_IN2, 19558 * LB_IN2),
        "liner.inertia_kg_m2.xz": (0.0, 168 * LB_IN2),
        "transition_piece.mass_kg": (82.0 * LB, 117.9 * LB),
        "transition_piece.inertia_kg_m2.xx": (7663 * LB_IN2, 14791 * LB_IN2),
        "transition_piece.inertia_kg_m2.yy": (18675 * LB_IN2, 29042 * LB_IN2),
        "transition_piece.inertia_kg_m2.zz": (15492 * LB_IN2, 21052 * LB_IN2),
        "transition_piece.inertia_kg_m2.xz": (-2375 * LB_IN2, 2067 * LB_IN2),
        "transition_piece.length_m": (0.80, 0.80 + 15 * 0.0254),
        "transition_piece.forward_support.position": ("outer", "inner"),
        # the gas in the TP is at the firing temperature: 1085 C (MS9E), 1124 C (MS9E-U)
        "operating_point.tp_gas_temperature_k": (1085 + 273.15, 1124 + 273.15),
    }
    got = {k: (c.a[k], c.b[k]) for c in prep["changes"] for k in c.keys}
    thickness = got.pop("liner.wall_thickness_m")  # not given by the reference: only thicker
    assert thickness[1] > thickness[0]
    assert set(got) == set(want)
    for k, (a, b) in want.items():
        if isinstance(a, str):
            assert got[k] == (a, b), k
        else:
            assert got[k][0] == pytest.approx(a, rel=2e-3, abs=1e-9), k
            assert got[k][1] == pytest.approx(b, rel=2e-3, abs=1e-9), k
    names = {c.name: set(c.keys) for c in prep["changes"]}
    assert names == {
        "liner mass+inertia": {k for k in want if k.startswith("liner.")},
        "liner.wall_thickness_m": {"liner.wall_thickness_m"},
        "transition_piece mass+inertia": {k for k in want if k.startswith(
            ("transition_piece.mass", "transition_piece.inertia"))},
        "transition_piece.length_m": {"transition_piece.length_m"},
        "transition_piece.forward_support.position": {"transition_piece.forward_support.position"},
        "operating_point.tp_gas_temperature_k": {"operating_point.tp_gas_temperature_k"},
    }
    assert prep["run"] == {"duration_s": 0.8, "steady_window_s": 0.4}
    assert any("run.duration_s" in n and "0.8 s" in n for n in prep["run_notes"])
    assert len(prep["points"]) == 2 + 2 * 6
    add = next(p for p in prep["points"] if p.label == "A + transition_piece.length_m")
    assert add.overrides == {"transition_piece.length_m": pytest.approx(1.181)}
    rem = next(p for p in prep["points"] if p.label == "B - transition_piece.length_m")
    assert rem.overrides == {"transition_piece.length_m": pytest.approx(0.80)}


def test_user_groups_and_their_errors():
    from combviz.errors import InputError
    from combviz.studies.attribute import prepare

    prep = prepare(BASELINE, MS9EU, ["TP geometry=transition_piece.length_m,"
                                     "transition_piece.forward_support"])
    names = [c.name for c in prep["changes"]]
    assert names[0] == "TP geometry" and len(names) == 5
    assert set(prep["changes"][0].keys) == {"transition_piece.length_m",
                                            "transition_piece.forward_support.position"}
    with pytest.raises(InputError, match="not one of the differences"):
        prepare(BASELINE, MS9EU, ["x=stops.x_m"])
    with pytest.raises(InputError, match="in two change groups"):
        prepare(BASELINE, MS9EU, ["a=liner", "b=liner.mass_kg"])
    with pytest.raises(InputError, match="NAME=KEY"):
        prepare(BASELINE, MS9EU, ["liner.mass_kg"])


def test_a_table_the_design_leaves_to_defaults_is_written_whole(tmp_path):
    """A's design file has no [wear] table (all defaults); B overrides the whole table.
    Adding the change to A writes the table from A's resolved values with k_default from B;
    removing it from B writes A's value into B's own table override (a separate key override
    could be applied before that table after the session's TOML round trip)."""
    from combviz.studies.attribute import prepare

    raw = tomllib.loads((REPO / "assets" / "designs" / "ms9e.toml").read_text())
    default_k = raw.pop("wear")["k_default"]
    design = tmp_path / "nowear.toml"
    design.write_text(tomli_w.dumps(raw))
    a = tmp_path / "a.toml"
    a.write_text(tomli_w.dumps({"design": str(design)}))
    b = tmp_path / "b.toml"
    b.write_text(tomli_w.dumps({"design": str(design), "overrides": {"wear": {"k_default": 6e-4}}}))
    prep = prepare(a, b)
    (change,) = prep["changes"]
    assert change.keys == ("wear.k_default",)
    assert change.a == {"wear.k_default": pytest.approx(default_k)}  # the template's default
    add = next(p for p in prep["points"] if p.direction == "add")
    # hardness_default_pa: None, left out; depth_basis: A's resolved default
    assert add.overrides == {"wear": {"depth_basis": "component", "k_default": 6e-4}}
    rem = next(p for p in prep["points"] if p.direction == "remove")
    assert rem.overrides == {"wear": {"k_default": pytest.approx(default_k)}}


# ------------------------------------------------------------------------- known answers


def _rows(out: Path) -> list[dict]:
    return list(csv.DictReader((out / "attribution.csv").read_text().splitlines()))


def _f(x: str) -> float:
    return float(x) if x not in ("", None) else math.nan


def test_a_value_that_changes_no_load_or_motion_is_attributed_nothing(tmp_path, scheduler,
                                                                      capsys):
    """B = A with less lost hula preload AND half the service hours.  The service hours only
    scale the wear at the end of the service (Archard: depth proportional to hours); they
    change no load and no motion.  So: the service-hours change has exactly zero ΔL, ΔV,
    ΔL·V in every group, both ways; the preload change added to A gives exactly the total
    (A + preload runs the same dynamics as B); the interaction is zero; and the nozzle depth
    of A + service hours is half of A's (the change was applied, not lost)."""
    a = _session(tmp_path, "short_a")
    b = _session(tmp_path, "short_b", {"hula.lost_preload_n": 10.0}, run={"service_hours": 4000})
    out = tmp_path / "out"
    assert main(["attribute", str(a), str(b), "--out", str(out), "--scheduler", scheduler,
                 "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "2 changes, 6 points" in printed and "inspection interval" in printed
    rows = _rows(out)
    groups = {r["group"] for r in rows}
    assert {"nozzle_liner", "hula_side", "hula_top", "floating_seal"} <= groups
    for g in groups:
        mine = {(r["change"], r["direction"]): r for r in rows if r["group"] == g}
        tot = mine[("A -> B total", "total")]
        # the preload changes every group's load; L·V (on the slip velocity) only where the
        # group slides: the stuck finger groups have L·V_slip = 0 in A and in B
        assert _f(tot["delta_load_n"]) != 0.0, g
        if g in ("nozzle_liner", "floating_seal"):
            assert _f(tot["delta_lv_w"]) != 0.0, g
        for d in ("add", "remove"):
            s = mine[("run.service_hours", d)]
            for q in ("delta_load_n", "delta_slip_velocity_m_s", "delta_lv_w"):
                assert _f(s[q]) == 0.0, (g, d, q)
            assert "no effect" in s["path"]
            assert _f(mine[("interaction", d)]["delta_lv_w"]) == 0.0
        p = mine[("hula.lost_preload_n", "add")]
        for q in ("delta_load_n", "delta_slip_velocity_m_s", "delta_lv_w"):
            assert _f(p[q]) == _f(tot[q]), (g, q)
            assert _f(mine[("hula.lost_preload_n", "remove")][q]) == -_f(tot[q]), (g, q)
    rep = json.loads((out / "attribution.json").read_text())
    figs = {k: v["figures"] for k, v in rep["point_results"].items()}
    assert not any(f["error"] for f in figs.values())
    depth = figs["A"]["groups"]["nozzle_liner"]["wear_depth_mm"]
    assert depth > 0
    assert figs["A + run.service_hours"]["groups"]["nozzle_liner"]["wear_depth_mm"] == \
        pytest.approx(depth * 4000 / 8000, rel=1e-9)
    assert figs["B - run.service_hours"]["groups"]["nozzle_liner"]["wear_depth_mm"] == \
        pytest.approx(figs["B"]["groups"]["nozzle_liner"]["wear_depth_mm"] * 2, rel=1e-9)
    # the rubbing-motion parts came back with each body's own share
    rm = figs["A"]["rubbing_motion"]["hula_side"]
    assert set(rm["own_parts_m_s"]) == {"liner", "tp"} and rm["parts_m_s"]["yaw (about z)"] > 0
    # against the ground (the fuel nozzle) the liner's own motion is the relative motion
    noz = figs["A"]["rubbing_motion"]["nozzle_liner"]
    assert [sorted(p["bodies"]) for p in noz["pairs"]] == [["ground", "liner"]]
    assert noz["own_parts_m_s"] == {"liner": noz["parts_m_s"]}
    md = (out / "attribution.md").read_text()
    assert "## Inspection interval" in md and "hula.lost_preload_n" in md
    assert (out / "attribution.png").stat().st_size > 10000


def test_one_change_add_equals_total_equals_minus_remove(tmp_path, scheduler):
    """With a single change, A + change is B and B - change is A: add = total = -remove
    exactly, for L, V, L·V and the interval, and the motion path names the same part."""
    from combviz.studies.attribute import run_attribute

    a = _session(tmp_path, "one_a")
    # (a stop-bracket stiffness: the lateral damper used before acts on nothing in the laterally
    # symmetric, physically loaded model)
    b = _session(tmp_path, "one_b", {"stops.bracket_stiffness_n_per_m": 5.0e7})
    rep = run_attribute(a, b, tmp_path / "out", scheduler=scheduler, quiet=True)
    assert [c["name"] for c in rep["changes"]] == ["stops.bracket_stiffness_n_per_m"]
    assert rep["points"] == 4 and rep["failed"] == 0
    rows = rep["rows"]
    moved = 0
    for g in {r["group"] for r in rows}:
        mine = {r["direction"]: r for r in rows if r["group"] == g and r["change"] != "interaction"}
        for q in ("delta_load_n", "delta_slip_velocity_m_s", "delta_lv_w", "delta_interval_h"):
            assert mine["add"][q] == mine["total"][q] == -mine["remove"][q], (g, q)
        assert mine["add"]["motion_part"] == mine["remove"]["motion_part"]
        moved += mine["total"]["delta_lv_w"] != 0
    # the bracket changes the wear of the sliding groups (nozzle, seals; the stuck stops and
    # fingers have L·V_slip = 0 both ways): the equalities are not 0 == 0
    assert moved >= 2
    # report.md / report.html (issue 22): A's then B's interval (attribution.json) open it
    from test_reports_everywhere import check_report, hours, opening

    md, _ = check_report(tmp_path / "out")
    saved = {p["point"]: p for p in json.loads(
        (tmp_path / "out" / "attribution.json").read_text())["interval"]}
    line = opening(md)
    ia, ib = hours(saved["A"]["interval_h"]), hours(saved["B"]["interval_h"])
    assert line.index("A = ") < line.index(ia) < line.index("B = ") <= line.rindex(ib)
    assert "attribution.png" in md and "## The changes" in md


def test_split_acoustics_separates_what_moves_the_station_pressures():
    """--split-acoustics on the MS9E -> MS9E-U: the TP's length, its gas temperature and the
    liner wall (the TP inlet bore's area) move the station pressures and get an acoustic and a
    structural part; the masses and the forward support do not.  The acoustic part's points
    apply the changed point's station pressures (F2, F3 ratio and phase) and nothing else, the
    structural part's the change with the reference's pressures held."""
    from combviz.studies.attribute import PIN_KEYS, prepare

    prep = prepare(BASELINE, MS9EU, split_acoustics=True)
    names = {c.name for c in prep["parts"]}
    split = {"transition_piece.length_m", "operating_point.tp_gas_temperature_k",
             "liner.wall_thickness_m"}
    assert names == {f"{n}: {w} part" for n in split for w in ("acoustic", "structural")}
    pins = prep["station_pins"]
    n = "transition_piece.length_m"
    for lab, ref in (("A + ", "A"), ("B - ", "B")):
        for k in PIN_KEYS:
            assert pins[f"{lab}{n}: acoustic part"][k] == pytest.approx(pins[f"{lab}{n}"][k], abs=1e-12)
            assert pins[f"{lab}{n}: structural part"][k] == pytest.approx(pins[ref][k], abs=1e-12)
    ac = next(p for p in prep["points"] if p.label == f"A + {n}: acoustic part")
    assert set(ac.overrides) <= {*PIN_KEYS, "operating_point.acoustics"}
    st = next(p for p in prep["points"] if p.label == f"A + {n}: structural part")
    assert st.overrides["transition_piece.length_m"] == pytest.approx(1.181)
    # the longer TP moves F3's pressure (amplitude ratio, phase) differently from F2's
    assert pins[f"A + {n}"][PIN_KEYS[3]] != pytest.approx(pins["A"][PIN_KEYS[3]], rel=1e-3)
    assert len(prep["points"]) == 2 + 2 * 6 + 4 * 3


def test_split_acoustics_of_a_purely_acoustic_change(tmp_path, scheduler):
    """A change of the exit's Mach number acts only through the station pressures: its
    structural part (the change with A's pressures held) is A itself, zero, and its acoustic
    part (A with the changed pressures) equals the whole change, both to 1e-5 of A's value
    (the pinned phase is the model's, a rounding apart: harmonic phase psi f / f0 with f = f0;
    the stick-slip run carries a 1e-16 difference to ~1e-8 of a load)."""
    from combviz.studies.attribute import run_attribute

    a = _session(tmp_path, "ac_a")
    b = _session(tmp_path, "ac_b", {"operating_point.acoustics.exit_mach": 0.30})
    rep = run_attribute(a, b, tmp_path / "out", scheduler=scheduler, quiet=True,
                        split_acoustics=True)
    assert rep["points"] == 4 + 4 and rep["failed"] == 0
    c = "operating_point.acoustics.exit_mach"
    moved = 0
    for g in {r["group"] for r in rep["rows"]}:
        mine = {(r["change"], r["direction"]): r for r in rep["rows"] if r["group"] == g}
        for q, ref in (("delta_load_n", "load_ref_n"),
                       ("delta_slip_velocity_m_s", "slip_velocity_ref_m_s"),
                       ("delta_lv_w", "lv_ref_w")):
            for d in ("add", "remove"):
                assert mine[(f"{c}: structural part", d)][q] == pytest.approx(
                    0.0, abs=1e-5 * abs(mine[(c, "add")][ref])), (g, q, d)
                assert mine[(f"{c}: acoustic part", d)][q] == pytest.approx(
                    mine[(c, d)][q], abs=1e-5 * abs(mine[(c, "add")][ref])), (g, q, d)
            # the parts are not in the interaction: one change, add = total
            assert mine[("interaction", "add")][q] == 0.0
        moved += mine[(c, "add")]["delta_lv_w"] != 0
    assert moved >= 3


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("case, expect", [
    ("missing", "file not found"),
    ("templates", "different design templates"),
    ("generic", "not a combustor-template design"),
    ("same", "nothing to attribute"),
    ("only_run", "differ only in run settings"),
    ("bad_group", "not one of the differences"),
    ("bad_value", "'hula.preload_n' added alone to A is not a valid design"),
])
def test_bad_input_one_message_nothing_written(tmp_path, capsys, case, expect):
    a = _session(tmp_path, "a")
    extra: list[str] = []
    if case == "missing":
        b = tmp_path / "nowhere.toml"
    elif case == "templates":
        b = REPO / "sessions" / "demo.toml"
    elif case == "generic":
        a, b = REPO / "sessions" / "demo.toml", REPO / "assets" / "designs" / "liner_tp_demo.toml"
    elif case == "same":
        b = _session(tmp_path, "b")
    elif case == "only_run":
        b = _session(tmp_path, "b", run={"duration_s": 0.4})
    elif case == "bad_group":
        b = _session(tmp_path, "b", {"hula.lost_preload_n": 10.0})
        extra = ["--group", "x=stops.x_m"]
    else:  # B's preload alone in A is less than A's lost preload: refused before any run
        a = _session(tmp_path, "a", {"hula.lost_preload_n": 5.0})
        b = _session(tmp_path, "b", {"hula.preload_n": 3.0, "hula.lost_preload_n": 2.0})
    out = tmp_path / "out"
    assert main(["attribute", str(a), str(b), "--out", str(out), "--quiet", *extra]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("combviz: error:"), err
    assert expect in err[0]
    assert not out.exists()
