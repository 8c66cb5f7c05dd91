"""The hostile-input campaign of issue 12, input half (the output-path half is
tests/test_campaign_outputs.py): every command that reads files, given values a
hostile-but-fair user writes — non-finite numbers, absurd magnitudes, overlapping parts,
override cycles, misspelt keys, device files — must answer with exit status 2 and one line
naming the file (and line), the key and the value, print no traceback and write nothing (the
working folder, its planted ``runs/`` and user files byte for byte as before).

Each case runs the command in a fresh folder (this checkout's code): most in this process,
``combviz.cli.main(argv)`` with the folder as the working directory and file descriptors 1
and 2 captured (conftest's ``run_main``: what a child's pipes would hold, C output included);
the cases marked ``subprocess`` as a real ``python -m combviz.cli`` child, the command's own
entry point and exit status (a server that could block, a device file, a TOML error, a run).
Validation fails before anything is simulated, so the whole table runs in well under a minute.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OSC = REPO / "assets" / "designs" / "oscillator.toml"
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"

# a two-body design written here (both bodies declare mass_kg: an error in the second must be
# reported at the second's line, not the first's)
TWO = """\
name = "two"
[bodies.first]
mass_kg = 1.0
inertia_kg_m2 = { xx = 1e-3, yy = 1e-3, zz = 1e-3 }

[bodies.second]
mass_kg = {second_mass}
com_m = [0.5, 0.0, 0.0]
inertia_kg_m2 = { xx = 1e-3, yy = 1e-3, zz = 1e-3 }

[joints.rail]
type = "slider"
parent = "ground"
child = "first"
origin_m = [0.0, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
stiffness = 1e4

[joints.rail2]
type = "slider"
parent = "first"
child = "second"
origin_m = [0.5, 0.0, 0.0]
axis = [1.0, 0.0, 0.0]
stiffness = 1e4

[run]
duration_s = 0.01
dt_s = 1e-4
"""

SWEEP = """\
session = "good.toml"
design = "grid"
run = {{ duration_s = 0.2 }}
[parameters."hula.lost_preload_n"]
{body}
"""

TARGETS = """\
[targets.nozzle_liner]
mean_load_n = {load}
{weights}
[parameters."hula.lost_preload_n"]
min = 0.0
max = 100.0
prior = {prior}
prior_min = 0.0
prior_max = 60.0
reason = "relaxation of the fingers"
"""


def osc_session(overrides: str = "", run: str = "duration_s = 0.02", extra: str = "") -> str:
    return (f'design = "{OSC}"\n{extra}\n[overrides]\n{overrides}\n[run]\n{run}\n'
            'steady_window_s = 0.01\n')


def ms9e_session(overrides: str, extra: str = "") -> str:
    return (f'design = "ms9e"\n{extra}\n[overrides]\n{overrides}\n'
            "[run]\nduration_s = 0.2\nsteady_window_s = 0.1\n")


def osc_design(edit: tuple[str, str]) -> str:
    text = OSC.read_text()
    assert edit[0] in text, edit
    return text.replace(edit[0], edit[1], 1)


@dataclass
class Case:
    id: str
    args: list[str]  # "{x}" names a file of ``files``
    files: dict[str, str]
    says: tuple[str, ...]  # each must appear in the error line
    line: tuple[str, int] | None = None  # (file, line) the message must point at
    slow: bool = False  # settles a combustor (several seconds)
    extra_files: dict[str, bytes] = field(default_factory=dict)
    subprocess: bool = False  # run as a real child process (else main() in this process)


GOOD = ms9e_session('"hula.lost_preload_n" = 20.0')

CASES = [
    # ------------------------------------------------------------ non-finite numbers (defect 3)
    Case("design-mass-nan", ["check", "{d.toml}"],
         {"d.toml": osc_design(("mass_kg = 1.0", "mass_kg = nan"))},
         ("d.toml", "bodies.block.mass_kg", "finite"), ("d.toml", 11)),
    Case("design-inertia-inf", ["check", "{d.toml}"],
         {"d.toml": osc_design(("xx = 1e-3", "xx = inf"))},
         ("d.toml", "bodies.block.inertia_kg_m2.xx", "finite"), ("d.toml", 13)),
    Case("design-com-nan", ["check", "{d.toml}"],
         {"d.toml": osc_design(("com_m = [0.0, 0.0, 0.0]", "com_m = [nan, 0.0, 0.0]"))},
         ("d.toml", "bodies.block.com_m", "nan")),
    Case("design-gravity-inf", ["check", "{d.toml}"],
         {"d.toml": osc_design(("[0.0, 0.0, -9.80665]", "[0.0, 0.0, -inf]"))},
         ("d.toml", "gravity.vector_m_s2", "inf")),
    Case("design-frequency-nan", ["check", "{d.toml}"],
         {"d.toml": osc_design(("frequency_hz = 12.0", "frequency_hz = nan"))},
         ("d.toml", "loads.drive.harmonics[0].frequency_hz", "finite")),
    Case("design-stiffness-inf-string", ["check", "{d.toml}"],
         {"d.toml": osc_design(('stiffness = "10000 N/m"', 'stiffness = "inf N/m"'))},
         ("d.toml", "joints.rail", "inf N/m")),
    Case("design-static-1e309", ["check", "{d.toml}"],
         {"d.toml": osc_design(("static = 0.0", "static = 1e309"))},
         ("d.toml", "loads.drive.static", "inf")),
    Case("design-initial-joint-nan", ["check", "{d.toml}"],
         {"d.toml": osc_design(("[run]", "[settle]\ninitial_joints = { rail = [nan] }\n[run]"))},
         ("d.toml", "settle.initial_joints.rail[0]", "finite")),
    Case("optimize-mutation-inf", ["optimize", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body="min = 0.0\nmax = 40.0")
          + '[objective]\nquantity = "inspection_interval_h"\n[optimizer]\nmutation = inf\n'},
         ("st.toml", "optimizer.mutation", "finite")),
    Case("session-stiffness-inf", ["check", "{s.toml}"],
         {"s.toml": osc_session('"joints.rail.stiffness" = inf')},
         ("s.toml", 'overrides."joints.rail.stiffness"', "inf", "finite"), ("s.toml", 4)),
    Case("session-mass-1e309", ["check", "{s.toml}"],
         {"s.toml": osc_session('"bodies.block.mass_kg" = 1e309')},
         ("s.toml", 'overrides."bodies.block.mass_kg"', "inf"), ("s.toml", 4)),
    Case("session-mass-nan-string", ["check", "{s.toml}"],
         {"s.toml": osc_session('"bodies.block.mass_kg" = "nan kg"')},
         ("s.toml", 'overrides."bodies.block.mass_kg"', "nan kg")),
    Case("session-run-dt-nan", ["check", "{s.toml}"],
         {"s.toml": osc_session(run="dt_s = nan")},
         ("s.toml", "run.dt_s", "nan"), ("s.toml", 6)),
    Case("session-run-duration-inf", ["check", "{s.toml}"],
         {"s.toml": osc_session(run="duration_s = inf")},
         ("s.toml", "run.duration_s", "inf"), ("s.toml", 6)),
    Case("combustor-offset-nan", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"misalignment.tp_bore_offset_m" = [nan, 0.0]')},
         ("s.toml", 'overrides."misalignment.tp_bore_offset_m"[0]', "nan"), ("s.toml", 4)),
    Case("combustor-preload-inf", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"hula.preload_n" = inf')},
         ("s.toml", 'overrides."hula.preload_n"', "inf")),
    Case("combustor-gamma-nan", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"operating_point.gamma" = nan')},
         ("s.toml", 'overrides."operating_point.gamma"', "nan")),
    Case("combustor-clearance-item-nan", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"stops.fore_aft_clearance_m" = [2.5e-4, nan, 2.5e-4]')},
         ("s.toml", 'overrides."stops.fore_aft_clearance_m"', "nan")),
    Case("run-stiffness-inf", ["run", "{s.toml}", "--no-record"],
         {"s.toml": osc_session('"joints.rail.stiffness" = inf')},
         ("s.toml", 'overrides."joints.rail.stiffness"', "inf"), subprocess=True),
    Case("run-offset-nan", ["run", "{s.toml}", "--no-record", "--quiet"],
         {"s.toml": ms9e_session('"misalignment.tp_bore_offset_m" = [nan, 0.0]')},
         ("s.toml", "misalignment.tp_bore_offset_m", "nan")),
    Case("compare-b-inf", ["compare", "{a.toml}", "{b.toml}", "--quiet"],
         {"a.toml": osc_session(), "b.toml": osc_session('"joints.rail.damping" = -inf')},
         ("b.toml", 'overrides."joints.rail.damping"', "inf")),
    Case("cans-nan", ["cans", "{s.toml}", "--quiet"],
         {"s.toml": ms9e_session('"hula.strip_thickness_m" = nan')},
         ("s.toml", 'overrides."hula.strip_thickness_m"', "nan")),
    Case("attribute-b-nan", ["attribute", "{a.toml}", "{b.toml}", "--quiet"],
         {"a.toml": GOOD, "b.toml": ms9e_session('"hula.lost_preload_n" = nan')},
         ("b.toml", "hula.lost_preload_n", "nan")),
    Case("sweep-level-nan", ["sweep", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body="levels = [10.0, nan]")},
         ("st.toml", "levels[1]", "nan")),
    Case("sweep-level-inf-string", ["sweep", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body='levels = [10.0, "inf N"]')},
         ("st.toml", "levels[1]", "inf N")),
    Case("uq-std-inf", ["uq", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(
             body='distribution = "normal"\nmean = 20.0\nstd = inf').replace(
             'design = "grid"', 'design = "mc"\nn = 4')},
         ("st.toml", "std", "inf")),
    Case("optimize-constraint-nan", ["optimize", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body="min = 0.0\nmax = 40.0")
          + '[objective]\nquantity = "inspection_interval_h"\nsense = "maximize"\n'
            '[[constraints]]\nquantity = "max_lv_w"\nmax = nan\n'},
         ("st.toml", "constraints[0].max", "finite"), ("st.toml", 12)),
    Case("optimize-tol-inf", ["optimize", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body="min = 0.0\nmax = 40.0")
          + '[objective]\nquantity = "inspection_interval_h"\n[optimizer]\ntol = inf\n'},
         ("st.toml", "optimizer.tol", "finite")),
    Case("calibrate-target-inf", ["calibrate", "{good.toml}", "--targets", "{t.toml}",
                                  "--out", "fit.toml", "--quiet"],
         {"good.toml": GOOD, "t.toml": TARGETS.format(load='"inf N"', weights="", prior=30.0)},
         ("t.toml", "targets.nozzle_liner.mean_load_n", "inf N")),
    Case("calibrate-weight-nan", ["calibrate", "{good.toml}", "--targets", "{t.toml}",
                                  "--out", "fit.toml", "--quiet"],
         {"good.toml": GOOD, "t.toml": TARGETS.format(
             load=150.0, weights="weights = { mean_load_n = nan }", prior=30.0)},
         ("t.toml", "weights.mean_load_n", "nan")),
    Case("calibrate-prior-nan", ["calibrate", "{good.toml}", "--targets", "{t.toml}",
                                 "--out", "fit.toml", "--quiet"],
         {"good.toml": GOOD, "t.toml": TARGETS.format(load=150.0, weights="", prior="nan")},
         ("t.toml", 'parameters."hula.lost_preload_n".prior', "nan")),
    # ------------------------------------------------------------ absurd magnitudes (defect 3)
    Case("combustor-mass-1e300", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"liner.mass_kg" = 1e300')},
         ("s.toml", 'overrides."liner.mass_kg"', "1e+300", "1000")),
    Case("run-combustor-mass-1e300", ["run", "{s.toml}", "--no-record", "--quiet"],
         {"s.toml": ms9e_session('"liner.mass_kg" = 1e300')},
         ("s.toml", 'overrides."liner.mass_kg"', "1e+300")),
    Case("design-body-mass-1e7", ["check", "{d.toml}"],
         {"d.toml": TWO.replace("{second_mass}", "1e7")},
         ("d.toml", "bodies.second.mass_kg", "10000000.0", "1000000"), ("d.toml", 7)),
    Case("run-max-penetration-1m", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"misalignment.tp_bore_offset_m.1" = 0.005',
                                 extra="").replace("[run]\n", "[run]\nmax_penetration_m = 1.0\n")},
         ("s.toml", "run.max_penetration_m", "1.0", "0.01"), ("s.toml", 6)),
    Case("combustor-offset-1m", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"misalignment.tp_bore_offset_m" = [0.0, 1.0]')},
         ("s.toml", 'overrides."misalignment.tp_bore_offset_m"', "1 m off", "hula gap"),
         ("s.toml", 4)),
    Case("run-combustor-offset-1m", ["run", "{s.toml}", "--no-record", "--quiet"],
         {"s.toml": ms9e_session('"misalignment.fuel_nozzle_offset_m" = [0.0, "1 m"]')},
         ("s.toml", 'overrides."misalignment.fuel_nozzle_offset_m"', "hula gap")),
    Case("combustor-tilt-half-rad", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"misalignment.liner_tp_tilt_rad" = [0.5, 0.0]')},
         ("s.toml", 'overrides."misalignment.liner_tp_tilt_rad"', "0.5")),
    Case("design-second-mass-negative", ["check", "{d.toml}"],
         {"d.toml": TWO.replace("{second_mass}", "-2.0")},
         ("d.toml", "bodies.second.mass_kg", "-2.0"), ("d.toml", 7)),
    # ------------------------------------------------------------ installed state (defect 3)
    Case("installed-interference-5mm", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"misalignment.tp_bore_offset_m.1" = 0.005')},
         ("s.toml", 'overrides."misalignment.tp_bore_offset_m.1"', "0.005", "interferes by",
          "finger_"), ("s.toml", 4), slow=True),
    Case("installed-heavy-liner", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"liner.mass_kg" = 900.0')},
         ("s.toml", 'overrides."liner.mass_kg"', "900.0", "while settling"), ("s.toml", 4),
         slow=True),
    # ------------------------------------------------------------ overrides_from (defect 4)
    Case("overrides-from-self", ["check", "{s.toml}"],
         {"s.toml": osc_session(extra='overrides_from = ["s.toml"]')},
         ("s.toml", "overrides_from", "cycle", "s.toml -> s.toml"), ("s.toml", 2)),
    Case("overrides-from-a-b-a", ["check", "{a.toml}"],
         {"a.toml": osc_session(extra='overrides_from = ["b.toml"]'),
          "b.toml": osc_session(extra='overrides_from = ["a.toml"]')},
         ("b.toml", "overrides_from", "cycle", "a.toml -> b.toml -> a.toml")),
    Case("run-overrides-from-a-b-a", ["run", "{a.toml}", "--no-record"],
         {"a.toml": osc_session(extra='overrides_from = ["b.toml"]'),
          "b.toml": osc_session(extra='overrides_from = ["a.toml"]')},
         ("overrides_from", "a.toml -> b.toml -> a.toml")),
    Case("sweep-session-cycle", ["sweep", "{st.toml}", "--quiet"],
         {"good.toml": ms9e_session("", extra='overrides_from = ["good.toml"]'),
          "st.toml": SWEEP.format(body="levels = [10.0, 20.0]")},
         ("good.toml", "overrides_from", "cycle")),
    Case("overrides-from-escapes", ["check", "{sub/s.toml}"],
         {"sub/s.toml": osc_session(extra='overrides_from = ["../other.toml"]'),
          "other.toml": osc_session()},
         ("s.toml", "overrides_from", "../other.toml", "leaves")),
    Case("overrides-from-design", ["check", "{s.toml}"],
         {"s.toml": osc_session(extra='overrides_from = ["d.toml"]'),
          "d.toml": OSC.read_text()},
         ("s.toml", "overrides_from", "d.toml", "design")),
    Case("overrides-from-missing", ["check", "{s.toml}"],
         {"s.toml": osc_session(extra='overrides_from = ["nope.toml"]')},
         ("s.toml", "overrides_from", "nope.toml", "not found")),
    Case("overrides-from-device", ["check", "{s.toml}"],
         {"s.toml": osc_session(extra='overrides_from = ["/dev/zero"]')},
         ("s.toml", "overrides_from", "/dev/zero")),
    Case("overrides-from-too-deep", ["check", "{s0.toml}"],
         {f"s{i}.toml": osc_session(extra=f'overrides_from = ["s{i + 1}.toml"]')
          for i in range(9)} | {"s9.toml": osc_session()},
         ("overrides_from", "deeper than 8", "s0.toml -> s1.toml")),
    Case("overrides-from-nested-bad-value", ["check", "{a.toml}"],
         {"a.toml": osc_session(extra='overrides_from = ["b.toml"]'),
          "b.toml": osc_session(extra='overrides_from = ["c.toml"]'),
          "c.toml": osc_session('"bodies.block.mass_kg" = -1.0')},
         ("c.toml", 'overrides."bodies.block.mass_kg"', "-1.0"), ("c.toml", 4)),
    # ------------------------------------------------------------ keys and lines (defect 9)
    Case("run-table-key-line", ["check", "{s.toml}"],
         {"s.toml": osc_session(run="duration_s = 0.02\ndt_s = 1.0")},
         ("s.toml", "key 'run.dt_s'", "1.0"), ("s.toml", 7)),
    Case("run-table-typo", ["check", "{s.toml}"],
         {"s.toml": osc_session(run="duraton_s = 0.02")},
         ("s.toml", "run.duraton_s", "did you mean 'duration_s'"), ("s.toml", 6)),
    Case("run-inline-table", ["check", "{s.toml}"],
         {"s.toml": f'design = "{OSC}"\n\nrun = {{ dt_s = 1.0 }}\n'},
         ("s.toml", "run.dt_s", "1.0"), ("s.toml", 3)),
    Case("override-run-key", ["check", "{s.toml}"],
         {"s.toml": f'design = "{OSC}"\n[overrides]\n"run.dt_s" = 1.0\n'},
         ("s.toml", 'overrides."run.dt_s"', "1.0"), ("s.toml", 3)),
    Case("session-top-typo", ["check", "{s.toml}"],
         {"s.toml": f'design = "{OSC}"\n[overides]\n"run.dt_s" = 1e-4\n'},
         ("s.toml", "overides", "did you mean 'overrides'"), ("s.toml", 2)),
    Case("override-path-typo", ["check", "{s.toml}"],
         {"s.toml": osc_session('"bodies.blok.mass_kg" = 2.0')},
         ("s.toml", "bodies.blok", "did you mean 'block'"), ("s.toml", 4)),
    Case("design-key-typo", ["check", "{d.toml}"],
         {"d.toml": osc_design(("mass_kg = 1.0", "masss_kg = 1.0"))},
         ("d.toml", "bodies.block.masss_kg", "did you mean 'mass_kg'"), ("d.toml", 11)),
    Case("combustor-key-typo", ["check", "{s.toml}"],
         {"s.toml": ms9e_session('"hula.prelod_n" = 100.0')},
         ("s.toml", 'overrides."hula.prelod_n"', "did you mean 'preload_n'"), ("s.toml", 4)),
    Case("design-second-table-line", ["check", "{d.toml}"],
         {"d.toml": TWO.replace("{second_mass}", '"2 kilo"')},
         ("d.toml", "bodies.second.mass_kg", "2 kilo"), ("d.toml", 7)),
    Case("sweep-study-typo", ["sweep", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(body="levls = [10.0, 20.0]")},
         ("st.toml", "levls", "did you mean 'levels'"), ("st.toml", 5)),
    # ------------------------------------------------------------ more commands
    Case("compare-a-cycle", ["compare", "{a.toml}", "{b.toml}", "--quiet"],
         {"a.toml": osc_session(extra='overrides_from = ["a.toml"]'), "b.toml": osc_session()},
         ("a.toml", "overrides_from", "cycle")),
    Case("cans-key-typo", ["cans", "{s.toml}", "--quiet"],
         {"s.toml": ms9e_session('"hula.k_waer" = 1e-4')},
         ("s.toml", 'overrides."hula.k_waer"', "did you mean 'k_wear'"), ("s.toml", 4)),
    Case("attribute-a-escape", ["attribute", "{sub/a.toml}", "{b.toml}", "--quiet"],
         {"sub/a.toml": ms9e_session("", extra='overrides_from = ["../b.toml"]'), "b.toml": GOOD},
         ("a.toml", "overrides_from", "leaves")),
    Case("uq-run-inf", ["uq", "{st.toml}", "--quiet"],
         {"good.toml": GOOD, "st.toml": SWEEP.format(
             body='distribution = "uniform"\nmin = 0.0\nmax = 40.0').replace(
             'design = "grid"', 'design = "mc"\nn = 4').replace(
             "run = { duration_s = 0.2 }", "run = { duration_s = inf }")},
         ("st.toml", "duration_s", "inf")),
    Case("bench-record-nan", ["bench-record", "{s.toml}", "--no-compare"],
         {"s.toml": ms9e_session('"hula.friction.mu" = nan')},
         ("s.toml", 'overrides."hula.friction.mu"', "nan")),
    # ------------------------------------------------------------ files that are no input
    Case("device-file", ["check", "/dev/zero"], {}, ("/dev/zero", "not a regular file"),
         subprocess=True),
    Case("huge-file", ["check", "{big.toml}"], {},
         ("big.toml", "too large"), extra_files={"big.toml": b"# x\n" * 4_500_000}),
    Case("folder", ["check", "{dir}"], {"dir/x.toml": ""}, ("dir", "folder")),
    Case("not-utf8", ["check", "{s.toml}"], {},
         ("s.toml", "cannot read"), extra_files={"s.toml": b'design = "\xff\xfe"\n'}),
    Case("bad-toml", ["check", "{s.toml}"], {"s.toml": 'design = "ms9e"\n[run\n'},
         ("s.toml", "not valid TOML"), ("s.toml", 2), subprocess=True),
    Case("serve-bad-session", ["serve", "{s.toml}", "--port", "0"],
         {"s.toml": ms9e_session('"hula.preload_n" = nan')},
         ("s.toml", 'overrides."hula.preload_n"', "nan"), subprocess=True),
]


def _tree(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        rel = str(p.relative_to(root))
        if p.is_file():
            out[rel] = hashlib.sha1(p.read_bytes()).hexdigest()
        elif p.is_dir():
            out[rel] = "<dir>"
    return out


def _run(case: Case, tmp: Path, run_main) -> tuple[subprocess.CompletedProcess, dict, dict]:
    for name, text in case.files.items():
        (tmp / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp / name).write_text(textwrap.dedent(text))
    for name, data in case.extra_files.items():
        (tmp / name).write_bytes(data)
    # what must survive: an earlier run of combviz's and a user's own files
    (tmp / "runs" / "earlier").mkdir(parents=True)
    (tmp / "runs" / "earlier" / "summary.json").write_text('{"steps": 1}\n')
    (tmp / "thesis.txt").write_text("four years of work\n")
    before = _tree(tmp)
    args = [str(tmp / a[1:-1]) if a.startswith("{") else a for a in case.args]
    if case.subprocess:
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO),
                                                           os.environ.get("PYTHONPATH", "")])}
        r = subprocess.run([sys.executable, "-m", "combviz.cli", *args], cwd=tmp, env=env,
                           capture_output=True, text=True, timeout=240)
    else:
        r = run_main(args, tmp)
    return r, before, _tree(tmp)



@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path, run_main):
    r, before, after = _run(case, tmp_path, run_main)
    err = r.stderr
    assert "Traceback" not in err and "Traceback" not in r.stdout, err
    assert r.returncode == 2, (r.returncode, err, r.stdout)
    lines = [ln for ln in err.splitlines() if "error" in ln.lower()]
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("combviz: error: "), line
    for s in case.says:
        assert s in line, (s, line)
    if case.line is not None:
        name, n = case.line
        assert f"{name}:{n}:" in line, (case.line, line)
    assert after == before, "something was written or changed: " + str(
        sorted(set(after.items()) ^ set(before.items())))
    assert "wrote" not in r.stdout


def test_the_campaign_covers_every_command_that_reads_files():
    from combviz.cli import build_parser

    reads = {"check", "run", "compare", "calibrate", "cans", "sweep", "optimize", "uq",
             "attribute", "serve"}
    commands = set(build_parser()._subparsers._group_actions[0].choices)
    assert reads <= commands
    assert reads <= {c.args[0] for c in CASES}
    assert len(CASES) >= 50
    # a handful run as real child processes (the entry point, its exit status), the rest in
    # this process
    assert 3 <= sum(c.subprocess for c in CASES) <= 8


# ---------------------------------------------------------------- what the fixes give (not errors)


def _write(p: Path, text: str) -> Path:
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text)
    return p


def test_overrides_from_resolves_recursively_and_reports_the_chain(tmp_path):
    """A session taking sessions/ms9eu_baseline.toml (which takes the MS9E calibration) gets
    the calibrated values; load_session and summary.json say which files they came from."""
    import tomllib

    from combviz.design.load import load_session

    cal = tomllib.loads(BASELINE.read_text())["overrides"]
    uprate = REPO / "sessions" / "ms9eu_baseline.toml"
    s = _write(tmp_path / "mine.toml", f'design = "ms9e_u"\noverrides_from = ["{uprate}"]\n'
                                       '[overrides]\n"hula.preload_n" = 150.0\n')
    sess = load_session(s, install=False)
    raw = sess.raw_design
    assert raw["hula"]["lost_preload_n"] == cal["hula.lost_preload_n"]
    assert raw["misalignment"]["tp_bore_offset_m"][1] == cal["misalignment.tp_bore_offset_m.1"]
    assert raw["hula"]["preload_n"] == 150.0  # the session's own on top
    chain = sess.design.meta["overrides_from"]
    assert [Path(c["file"]).name for c in chain] == ["ms9e_baseline.toml",
                                                     "ms9eu_baseline.toml", "mine.toml"]
    assert "hula.lost_preload_n" in chain[0]["keys"] and chain[2]["keys"] == ["hula.preload_n"]


def test_a_diamond_of_overrides_from_applies_each_file_once_in_order(tmp_path):
    from combviz.design.load import load_session

    _write(tmp_path / "d.toml", osc_session('"bodies.block.mass_kg" = 2.0\n'
                                            '"joints.rail.damping" = 5.0'))
    _write(tmp_path / "b.toml", osc_session('"bodies.block.mass_kg" = 3.0',
                                            extra='overrides_from = ["d.toml"]'))
    _write(tmp_path / "c.toml", osc_session(extra='overrides_from = ["d.toml"]'))
    a = _write(tmp_path / "a.toml", osc_session(extra='overrides_from = ["b.toml", "c.toml"]'))
    sess = load_session(a)
    # d, then b (over d), then c (nothing of its own), then a: d applied once, before b
    assert sess.design.bodies["block"].mass_kg == 3.0
    assert sess.design.joints["rail"].dof_values("damping") == [5.0]
    files = [Path(c["file"]).name for c in sess.design.meta["overrides_from"]]
    assert files == ["d.toml", "b.toml", "c.toml", "a.toml"]


def test_find_line_reads_tables_dotted_quoted_inline_and_arrays_of_tables():
    from combviz.design.load import find_line

    text = textwrap.dedent('''\
        name = "x"            # 1
        description = """     # 2
        [bodies.fake]
        mass_kg = 9
        """
        [bodies.a]            # 6
        mass_kg = 1.0
        inertia_kg_m2 = { xx = 1, yy = 1, zz = 1 }
        [bodies."b"]          # 9
        com_m = [
          0.0, 0.0,
          0.0]
        mass_kg = 2.0         # 13
        [overrides]
        "run.dt_s" = 1.0      # 15
        run.duration_s = 2.0
        [[loads.l.harmonics]]
        frequency_hz = 1.0    # 18
        [[loads.l.harmonics]]
        frequency_hz = 2.0    # 20
        ''')
    assert find_line(text, ["bodies", "a", "mass_kg"]) == 7
    assert find_line(text, ["bodies", "b", "mass_kg"]) == 13  # not the first mass_kg, nor the
    assert find_line(text, ["bodies", "fake", "mass_kg"]) is None  # one inside a string
    assert find_line(text, ["bodies", "a", "inertia_kg_m2", "xx"]) == 8
    assert find_line(text, ["bodies", "b", "com_m", 2]) == 10
    assert find_line(text, ["overrides", "run.dt_s"]) == 15
    assert find_line(text, ["overrides", "run", "duration_s"]) == 16
    assert find_line(text, ["loads", "l", "harmonics", 1, "frequency_hz"]) == 20
    assert find_line(text, ["bodies", "a", "com_m"]) == 6  # not written: its table
    assert find_line(text, ["joints", "j"]) is None
