"""Whose a study folder is (issue 25, item 2, for the study commands): its marker records its
owner — a sweep's, an optimization's or a Monte Carlo's study file, a can ring's or a frequency
sweep's session file, an attribution's two session files (resolved path and sha256) — and a
study folder owned by another file is refused before any work (exit 2, naming that file and its
name) unless --force.  An older marker without an owner is accepted as before.

The reproduction: two study files whose names give one slug ("my study", "my_study") shared
runs/my_study/, and with --resume the second mixed its points into the first's results.jsonl.

One real 3-point oscillator sweep (module fixture) makes a finished folder; every other case
runs in this process (``run_main``) and is refused before a cluster is started, resumes every
point (no cluster), or fails fast at a scheduler address that is not one."""

import hashlib
import json
import shutil
from pathlib import Path

import pytest
from conftest import files_of as _files
from conftest import one_line as _one_line

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
BASELINE_U = REPO / "sessions" / "ms9eu_baseline.toml"
NO_SCHEDULER = "tcp://127.0.0.1:nonsense"  # refused at once
STUDY = ('session = "osc.toml"\n[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
         "levels = [9000.0, 10000.0, 11000.0]\n")


def _marker(folder: Path) -> dict:
    return json.loads((folder / ".combviz-run").read_text())


@pytest.fixture(scope="module")
def first(tmp_path_factory):
    """(inputs folder, a folder as the study file "my study" (a.toml) left it, finished with 3
    points; copied to runs/my_study/ by each test).  b.toml is the same study named
    "my_study": the same folder name."""
    from combviz.studies.sweep import run_sweep

    d = tmp_path_factory.mktemp("owners")
    (d / "osc.toml").write_text('name = "osc"\ndesign = "oscillator"\n'
                                "[run]\nduration_s = 0.05\nsteady_window_s = 0.02\n")
    (d / "a.toml").write_text('name = "my study"\n' + STUDY)
    (d / "b.toml").write_text('name = "my_study"\n' + STUDY)
    rep = run_sweep(d / "a.toml", d / "done", workers=1, quiet=True)
    assert rep["computed"] == 3 and rep["failed"] == 0
    (d / "done" / "results.jsonl.lock").unlink()
    return d, d / "done"


def _copy(first, name: str) -> Path:
    d, done = first
    out = d / "runs" / name
    shutil.rmtree(out, ignore_errors=True)
    shutil.copytree(done, out, symlinks=True)
    return out


def test_the_marker_of_a_study_folder_names_its_study_file(first):
    """The sweep's marker records the study file: its resolved path, the sha256 of its bytes,
    what it is, and the study's name."""
    d, done = first
    mark = _marker(done)
    assert mark["kind"] == "sweep"
    assert mark["session"] == {"path": str((d / "a.toml").resolve()),
                               "sha256": hashlib.sha256((d / "a.toml").read_bytes()).hexdigest(),
                               "role": "study file"}
    assert mark["name"] == "my study"


def test_a_slug_collision_of_two_study_files_is_refused_naming_the_first(first, run_main):
    """The issue's reproduction: "my_study" with --resume mixed its points into the results of
    "my study".  Refused (exit 2) before any work, with and without --resume or --fresh,
    naming the first study file and its name; nothing in the folder changed.  The same study
    file rerun with --resume still resumes every point."""
    d, _ = first
    out = _copy(first, "my_study")
    before = _files(out)
    for flags in (["--resume"], [], ["--fresh"]):
        r = run_main(["sweep", "b.toml", "--quiet", *flags], cwd=d)
        assert r.returncode == 2, (flags, r.stderr)
        line = _one_line(r.stderr)
        assert line.startswith("combviz: error: b.toml: key 'name': "), line
        assert str((d / "a.toml").resolve()) in line and "'my study'" in line, line
        assert "--force" in line
        assert _files(out) == before
    r = run_main(["sweep", "a.toml", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 0, r.stderr
    assert "0 computed, 3 resumed from earlier" in r.stdout
    assert _marker(out)["session"]["path"] == str((d / "a.toml").resolve())
    assert (out / "results.jsonl").read_bytes() == before["results.jsonl"]


def test_force_takes_the_folder_of_another_study_file(first, run_main):
    """--force writes the second study into the first's folder (here resuming its 3 identical
    points: no cluster): the marker then names the second file, and the first is refused."""
    d, _ = first
    out = _copy(first, "my_study")
    r = run_main(["sweep", "b.toml", "--resume", "--force", "--quiet"], cwd=d)
    assert r.returncode == 0, r.stderr
    assert "0 computed, 3 resumed from earlier" in r.stdout
    mark = _marker(out)
    assert mark["session"]["path"] == str((d / "b.toml").resolve())
    assert mark["session"]["sha256"] == hashlib.sha256((d / "b.toml").read_bytes()).hexdigest()
    assert mark["name"] == "my_study"
    r = run_main(["sweep", "a.toml", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 2
    line = _one_line(r.stderr)
    assert str((d / "b.toml").resolve()) in line and "'my_study'" in line


def test_an_older_marker_without_an_owner_is_accepted_and_then_records_it(first, run_main):
    """A study folder whose marker was written before owners were recorded is taken as before
    (here by the second file, with --resume) and its marker then names that file."""
    d, _ = first
    out = _copy(first, "my_study")
    (out / ".combviz-run").write_text(json.dumps({"combviz": "0", "kind": "sweep"}) + "\n")
    r = run_main(["sweep", "b.toml", "--resume", "--quiet"], cwd=d)
    assert r.returncode == 0, r.stderr
    assert "0 computed, 3 resumed from earlier" in r.stdout
    assert _marker(out)["session"]["path"] == str((d / "b.toml").resolve())


def _kinds(d: Path) -> dict[str, tuple[str, list[str], list[Path]]]:
    """Each study command: (kind, its arguments, the files that own its folder)."""
    (d / "mc.toml").write_text('session = "osc.toml"\ndesign = "mc"\nn = 3\n'
                               '[parameters."joints.rail.stiffness"]\nunit = "N/m"\n'
                               'distribution = "uniform"\nmin = 9000\nmax = 11000\n')
    (d / "opt.toml").write_text('session = "osc.toml"\n[parameters."joints.rail.stiffness"]\n'
                                'unit = "N/m"\nmin = 9000\nmax = 11000\n[objective]\n'
                                'quantity = "inspection_interval_h"\n'
                                "[optimizer]\npopsize = 2\nmaxiter = 1\n")
    return {
        "sweep": ("sweep", ["sweep", "a.toml"], [d / "a.toml"]),
        "uq": ("uq", ["uq", "mc.toml"], [d / "mc.toml"]),
        "optimize": ("optimize", ["optimize", "opt.toml"], [d / "opt.toml"]),
        "frequency-sweep": ("frequency-sweep", ["frequency-sweep", "osc.toml", "--no-modes",
                                                "--points", "3", "--refine", "0"],
                            [d / "osc.toml"]),
        "cans": ("cans", ["cans", str(BASELINE)], [BASELINE]),
        "attribute": ("attribute", ["attribute", str(BASELINE), str(BASELINE_U)],
                      [BASELINE, BASELINE_U]),
    }


@pytest.mark.parametrize("case", ["sweep", "uq", "optimize", "frequency-sweep", "cans",
                                  "attribute"])
def test_every_study_kind_refuses_a_folder_of_another_file_unless_force(first, run_main,
                                                                       tmp_path, case):
    """Every study command: a folder of its kind whose marker names another file is refused
    (exit 2, naming that file and its name) before any work, the folder untouched; with
    --force the owner check passes (the next refusal is the rerun's: results there need
    --resume or --fresh); its own files' folder passes too."""
    d, done = first
    kind, args, owners = _kinds(d)[case]
    out = d / f"other-{case}"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()
    other = tmp_path / "elsewhere" / "other.toml"  # need not exist: the marker names it
    (out / ".combviz-run").write_text(json.dumps(
        {"combviz": "0", "kind": kind, "name": "theirs",
         "session": {"path": str(other), "sha256": "0" * 64, "role": "study file"}}) + "\n")
    shutil.copy(done / "results.jsonl", out / "results.jsonl")
    before = _files(out)
    r = run_main([*args, "--out", out.name, "--quiet"], cwd=d)
    assert r.returncode == 2, r.stderr
    line = _one_line(r.stderr)
    assert str(other) in line and "'theirs'" in line and "--force" in line, line
    assert "result lines" not in line
    assert _files(out) == before
    r = run_main([*args, "--out", out.name, "--quiet", "--force"], cwd=d)
    assert r.returncode == 2
    line = _one_line(r.stderr)
    assert "3 result lines" in line and str(other) not in line, line
    assert _files(out) == before
    # the folder of these very files: the owner check passes as well
    mine = [str(p.resolve()) for p in owners]
    mark = json.loads(before[".combviz-run"])
    mark["session"]["path"] = mine[0] if len(mine) == 1 else mine
    (out / ".combviz-run").write_text(json.dumps(mark) + "\n")
    r = run_main([*args, "--out", out.name, "--quiet"], cwd=d)
    assert r.returncode == 2 and "3 result lines" in _one_line(r.stderr), r.stderr


@pytest.mark.parametrize("case", ["frequency-sweep", "cans", "attribute"])
def test_a_study_without_a_study_file_records_its_session_files(first, run_main, case):
    """A frequency sweep's and a can ring's folder is its session file's; an attribution's the
    pair of session files (A, B in that order).  The marker is written before the first point
    (here the scheduler is then refused: an interruption at once, the folder kept as it
    existed)."""
    d, _ = first
    kind, args, owners = _kinds(d)[case]
    out = d / f"new-{case}"
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir()  # an empty folder that exists: kept when the study stops
    r = run_main([*args, "--out", out.name, "--quiet", "--scheduler", NO_SCHEDULER], cwd=d)
    assert r.returncode == 2 and "--scheduler" in r.stderr and "Traceback" not in r.stderr
    sess = _marker(out)["session"]
    paths = [str(p.resolve()) for p in owners]
    shas = [hashlib.sha256(p.read_bytes()).hexdigest() for p in owners]
    if case == "attribute":
        assert sess == {"path": paths, "sha256": shas, "role": "session files"}
    else:
        assert sess["path"] == paths[0] and sess["sha256"] == shas[0]
    if case == "attribute":  # B -> A is another attribution
        r = run_main(["attribute", str(BASELINE_U), str(BASELINE), "--out", out.name,
                      "--quiet"], cwd=d)
        assert r.returncode == 2 and " and ".join(paths) in _one_line(r.stderr), r.stderr


def test_a_can_ring_in_its_default_folder_names_the_session_key(first, run_main):
    """cans without --out writes runs/<session name>_cans: another owner's folder there is
    refused naming the session file and its key 'name' (before the ring is built)."""
    d, done = first
    out = d / "runs" / "ms9e_baseline_cans"  # the MS9E baseline's name = "ms9e_baseline"
    out.mkdir(parents=True, exist_ok=True)
    (out / ".combviz-run").write_text(json.dumps(
        {"combviz": "0", "kind": "cans", "name": "theirs",
         "session": {"path": "/elsewhere/theirs.toml", "sha256": None}}) + "\n")
    r = run_main(["cans", str(BASELINE), "--quiet"], cwd=d)
    assert r.returncode == 2
    line = _one_line(r.stderr)
    assert line.startswith(f"combviz: error: {BASELINE}: key 'name': "), line
    assert "/elsewhere/theirs.toml" in line and "'theirs'" in line
