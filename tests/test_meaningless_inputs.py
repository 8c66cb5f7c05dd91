"""Inputs that make the numbers meaningless are refused (issue 25, item 5), each with one line
naming the file, the key and what was written, exit 2 and nothing written.

Before: `ramp_s = 1000` in a 0.6 s run reported 79,535 h (1,850x the demo) with exit 0; `true`
was read as 1.0 for `static` and `peak_to_peak`; a negative peak-to-peak was accepted; a seal of
1e-320 kg ran with the note "dt*omega = inf ... It is stable"."""

from __future__ import annotations

import pytest

from combviz.engine.sim import time_step_note


def _session(tmp_path, design: str, body: str):
    p = tmp_path / "s.toml"
    p.write_text(f'name = "u"\ndesign = "{design}"\n{body}\n')
    return p


CASES = [
    ("ramp_longer_than_run", "liner_tp_demo", "[run]\nduration_s = 0.6\nramp_s = 1000",
     "ramp_s = 1000.0 does not fit in duration_s 0.6"),
    ("ramp_equal_to_run", "liner_tp_demo", "[run]\nduration_s = 0.6\nramp_s = 0.6",
     "does not fit in duration_s 0.6"),
    ("window_after_ramp", "liner_tp_demo",
     "[run]\nduration_s = 0.6\nramp_s = 0.5\nsteady_window_s = 0.2",
     "with steady_window_s 0.2 it exceeds duration_s 0.6"),
    ("static_true", "oscillator", '[overrides]\n"loads.drive.static" = true',
     "true is a boolean; expected a number"),
    ("peak_to_peak_true", "oscillator",
     '[overrides]\n"loads.drive.harmonics" = [{ peak_to_peak = true, frequency_hz = 12.0 }]',
     "true is a boolean"),
    ("joint_stiffness_false", "hinge_breakaway",
     '[overrides]\n"joints.hinge.stiffness" = false', "false is a boolean"),
    ("negative_peak_to_peak", "oscillator",
     '[overrides]\n"loads.drive.harmonics" = [{ peak_to_peak = -3, frequency_hz = 12.0 }]',
     "peak_to_peak -3 is negative"),
    ("negative_amplitude_with_unit", "oscillator",
     '[overrides]\n"loads.drive.harmonics" = [{ amplitude = "-10 N", frequency_hz = 12.0 }]',
     "amplitude '-10 N' is negative"),
    ("pulsation_at_0_hz", "ms9e",
     '[overrides]\n"operating_point.dynamic_pressure.harmonics" = '
     '[{ peak_to_peak = "1.8 psi", frequency_hz = 0 }]',
     "frequency_hz = 0.0: a pulsation has a frequency above 0 Hz"),
    ("denormal_mass", "oscillator", '[overrides]\n"bodies.block.mass_kg" = 1e-320',
     "mass_kg 1e-320 is below 1e-06 kg (a milligram)"),
]


@pytest.mark.parametrize("name, design, body, says", CASES, ids=[c[0] for c in CASES])
def test_a_meaningless_input_is_one_line_exit_2(name, design, body, says, tmp_path, run_main):
    p = _session(tmp_path, design, body)
    before = sorted(x.name for x in tmp_path.iterdir())
    r = run_main(["check", str(p)], tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("combviz: error: "), r.stderr
    assert "s.toml:" in lines[0] and says in lines[0], lines[0]
    assert sorted(x.name for x in tmp_path.iterdir()) == before


@pytest.mark.parametrize("design, body", [
    ("liner_tp_demo", "[run]\nduration_s = 0.6\nramp_s = 0.4\nsteady_window_s = 0.2"),
    ("oscillator", '[overrides]\n"loads.drive.harmonics" = [{ amplitude = "0 N", '
                   'frequency_hz = 12.0 }]'),
    ("oscillator", '[overrides]\n"bodies.block.mass_kg" = "1 mg"'),
    ("oscillator", '[overrides]\n"loads.drive.static" = "-5 N"'),  # a static load may pull
])
def test_the_edges_that_still_mean_something_are_accepted(design, body, tmp_path, run_main):
    r = run_main(["check", str(_session(tmp_path, design, body))], tmp_path)
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("w", [2.0, 7.5, float("inf"), float("nan")])
def test_a_time_step_past_the_stability_limit_is_never_called_stable(w):
    accurate, note = time_step_note(("seal", w))
    assert not accurate
    assert "unstable" in note and "It is stable" not in note and "below 2" in note


def test_below_the_limit_the_note_is_unchanged():
    accurate, note = time_step_note(("seal", 0.5))
    assert not accurate and "It is stable (below 2)" in note
    accurate, note = time_step_note(("seal", 0.1))
    assert accurate and "dt*omega = 0.1" in note


@pytest.mark.parametrize("depth, says", [
    (2000, "nested too deep to read"),  # tomllib's own recursion (was exit 3, RecursionError)
    (40, "nested more than 32 deep (at 'a[0][0]"),  # read, then refused before any recursion
])
def test_a_toml_file_nested_too_deep_is_one_line_exit_2(depth, says, tmp_path, run_main):
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * depth + "]" * depth + "\n")
    r = run_main(["check", str(p)], tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "deep.toml" in lines[0] and says in lines[0], r.stderr


def test_combviz_own_files_are_well_inside_the_nesting_bound():
    import tomllib

    from combviz.design.load import MAX_TOML_DEPTH, _nesting_past, repo_root

    files = sorted((repo_root() / "assets").rglob("*.toml")) + sorted(
        (repo_root() / "sessions").glob("*.toml"))
    assert len(files) > 10
    for f in files:
        assert _nesting_past(tomllib.loads(f.read_text()), MAX_TOML_DEPTH // 4) is None, f
