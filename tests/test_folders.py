"""Issue 25, item 2: a folder combviz writes holds only what it wrote and says whose it is.

Every case runs ``combviz run`` in this process (conftest's ``run_main``) on a 1 kg oscillator
for 0.1 s without a recording, in a workspace of its own; the truths (the session file's
sha256, the user's bytes, the folder listing) are computed here from the files, not by
combviz."""

from __future__ import annotations

import hashlib
import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import tomli_w
from conftest import tree_snapshot as _tree

REPO = Path(__file__).resolve().parents[1]
TINY_RUN = {"duration_s": 0.1, "ramp_s": 0.01, "steady_window_s": 0.05}
PRECIOUS = "four years of work\n"


def _session(path: Path, name: str | None, **extra) -> Path:
    data = {"design": "oscillator", "run": dict(TINY_RUN)}
    if name is not None:
        data["name"] = name
    data.update(extra)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomli_w.dumps(data))
    return path


def _run(run_main, ws: Path, *args: str):
    return run_main(["run", *args, "--no-record", "--quiet"], cwd=ws)


def _marker(folder: Path) -> dict:
    return json.loads((folder / ".combviz-run").read_text())


def _one_error(r) -> str:
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("combviz: error")]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0]


def test_the_marker_says_whose_folder_and_which_files(tmp_path, run_main):
    ws = tmp_path
    s = _session(ws / "osc.toml", "osc")
    assert _run(run_main, ws, "osc.toml").returncode == 0
    out = ws / "runs" / "osc"
    m = _marker(out)
    assert m["kind"] == "run" and m["name"] == "osc"
    assert m["session"] == {"path": str(s.resolve()),
                            "sha256": hashlib.sha256(s.read_bytes()).hexdigest()}
    listed = sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    assert m["files"] == listed and "summary.json" in listed
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".")) == [".combviz-run"]


def test_a_rerun_replaces_only_what_combviz_wrote(tmp_path, run_main):
    """The user's notes.md and mine/ survive a rerun byte for byte; combviz's files are the
    new run's; a file of the earlier run that this one does not write (report.md, once the
    session drops the report) is removed, being combviz's."""
    ws = tmp_path
    s = _session(ws / "osc.toml", "osc")
    assert _run(run_main, ws, "osc.toml").returncode == 0
    out = ws / "runs" / "osc"
    assert (out / "report.md").exists()
    (out / "notes.md").write_text(PRECIOUS)
    (out / "mine").mkdir()
    (out / "mine" / "data.csv").write_text("1,2\n")
    (out / "mine" / "report.md").write_text(PRECIOUS)  # combviz's name, in the user's folder
    theirs = {k: v for k, v in _tree(out).items() if k == "notes.md" or k.startswith("mine")}
    # the session edited (its content hash changes, its owner does not): the normal rerun
    _session(s, "osc", run={**TINY_RUN, "duration_s": 0.12,
                            "outputs": ["summary", "contacts", "timeseries"]})
    r = _run(run_main, ws, "osc.toml")
    assert r.returncode == 0, r.stderr
    assert {k: v for k, v in _tree(out).items() if k in theirs} == theirs
    summ = json.loads((out / "summary.json").read_text())
    assert summ["settings"]["duration_s"] == 0.12
    assert not (out / "report.md").exists() and not (out / "report.html").exists()
    m = _marker(out)
    assert m["session"]["sha256"] == hashlib.sha256(s.read_bytes()).hexdigest()
    assert m["files"] == ["contacts.csv", "summary.json", "timeseries.npz"]


def test_a_users_file_at_a_name_combviz_writes_is_refused(tmp_path, run_main):
    """report.md put by the user into a run folder whose marker does not list it: the run
    that would write report.md is refused before it starts (exit 2, naming it), the file
    untouched."""
    ws = tmp_path
    _session(ws / "osc.toml", "osc", run={**TINY_RUN, "outputs": ["summary", "contacts"]})
    assert _run(run_main, ws, "osc.toml").returncode == 0
    out = ws / "runs" / "osc"
    (out / "report.md").write_text(PRECIOUS)
    _session(ws / "osc.toml", "osc")  # now with the report
    before = _tree(ws)
    r = _run(run_main, ws, "osc.toml")
    assert r.returncode == 2 and "report.md" in _one_error(r)
    assert _tree(ws) == before


def test_another_sessions_folder_and_a_slug_collision_are_refused(tmp_path, run_main):
    """name = "my run" and name = "my_run" in two files both give runs/my_run/: the second is
    refused naming the first's session file; --force takes the folder (the user's file in it
    still kept)."""
    ws = tmp_path
    a = _session(ws / "a.toml", "my run")
    _session(ws / "b.toml", "my_run")
    assert _run(run_main, ws, "a.toml").returncode == 0
    out = ws / "runs" / "my_run"
    (out / "notes.md").write_text(PRECIOUS)
    before = _tree(ws)
    r = _run(run_main, ws, "b.toml")
    assert r.returncode == 2
    err = _one_error(r)
    assert str(a.resolve()) in err and "--force" in err and "b.toml" in err
    assert _tree(ws) == before
    assert json.loads((out / "summary.json").read_text())["session"] == "my run"
    assert _run(run_main, ws, "b.toml", "--force").returncode == 0
    assert json.loads((out / "summary.json").read_text())["session"] == "my_run"
    assert _marker(out)["session"]["path"] == str((ws / "b.toml").resolve())
    assert (out / "notes.md").read_text() == PRECIOUS


def test_output_dir_is_read_from_the_session_files_folder(tmp_path, run_main):
    """Two sessions named proj with different output_dir write two folders; a relative
    output_dir is read from the session file's folder, whatever the current folder."""
    ws = tmp_path / "ws"
    _session(tmp_path / "p1" / "proj.toml", "proj", output_dir="out")
    _session(tmp_path / "p2" / "proj.toml", "proj", output_dir="../elsewhere/proj")
    ws.mkdir()
    assert _run(run_main, ws, "../p1/proj.toml").returncode == 0
    assert _run(run_main, ws, str(tmp_path / "p2" / "proj.toml")).returncode == 0
    one, two = tmp_path / "p1" / "out", tmp_path / "elsewhere" / "proj"
    for folder, sess in ((one, "p1"), (two, "p2")):
        m = _marker(folder)
        assert m["session"]["path"] == str((tmp_path / sess / "proj.toml").resolve())
        assert json.loads((folder / "summary.json").read_text())["session"] == "proj"
    assert not (ws / "runs").exists() and not list(ws.iterdir())
    # --out still wins over output_dir
    assert _run(run_main, ws, "../p1/proj.toml", "--out", "mine").returncode == 0
    assert (ws / "mine" / "summary.json").exists()


def _dead_pid() -> int:
    p = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                       capture_output=True, text=True, check=True)
    return int(p.stdout)


def _fake_partial(folder: Path, name: str, **marker) -> Path:
    d = folder / name
    d.mkdir(parents=True)
    (d / "summary.json").write_text("{")
    if marker:
        (d / ".combviz-run").write_text(json.dumps({"combviz": "0", **marker}))
    return d


def test_debris_cleanup_touches_only_its_own_debris_in_the_output_folder(tmp_path, run_main):
    """The issue's case: a user folder as parent of --out holding debris-named files (one
    without a marker, one with combviz's marker) keeps every byte and name; inside the output
    folder only the assembly folder of a dead process of this host with a run marker goes."""
    ws = tmp_path
    _session(ws / "osc.toml", "osc")
    user = ws / "user"
    dead = _dead_pid()
    host = socket.gethostname()
    mark = {"kind": "run", "host": host, "pid": dead, "partial": True}
    _fake_partial(user, f".r.partial-{dead}-abcd")  # no marker
    _fake_partial(user, f".r.old-{dead}", kind="run")
    (user / f".r.recording-{dead}.rrd").write_bytes(b"RRF2" + b"\0" * 16)
    _fake_partial(user, f".combviz-partial-{dead}-abcd", **mark)  # in the parent: not ours
    (user / "thesis.txt").write_text(PRECIOUS)
    theirs = _tree(user)
    assert _run(run_main, ws, "osc.toml", "--out", "user/r").returncode == 0
    out = user / "r"
    assert {k: v for k, v in _tree(user).items() if not k.startswith("r")} == theirs
    gone = _fake_partial(out, f".combviz-partial-{dead}-gone", **mark)
    kept = [_fake_partial(out, f".combviz-partial-{dead}-nomark"),
            _fake_partial(out, f".combviz-partial-{dead}-sweep", **{**mark, "kind": "sweep"}),
            _fake_partial(out, f".combviz-partial-{dead}-host", **{**mark, "host": "elsewhere"}),
            _fake_partial(out, f".combviz-partial-{os.getpid()}-alive",
                          **{**mark, "pid": os.getpid()})]
    r = _run(run_main, ws, "osc.toml", "--out", "user/r")
    assert r.returncode == 0, r.stderr
    assert not gone.exists() and gone.name in r.stderr
    assert all((k / "summary.json").read_text() == "{" for k in kept)
    assert {k: v for k, v in _tree(user).items() if not k.startswith("r")} == theirs


def test_no_file_operation_follows_a_link_out_of_the_folder(tmp_path, run_main):
    """summary.json and report.md of a run folder made links to the user's files, a link to
    the user's folder beside them, a linked marker: nothing is written through a link."""
    ws = tmp_path
    _session(ws / "osc.toml", "osc")
    assert _run(run_main, ws, "osc.toml").returncode == 0
    out = ws / "runs" / "osc"
    victim = ws / "victim"
    victim.mkdir()
    (victim / "summary.json").write_text(PRECIOUS)
    (victim / "report.md").write_text(PRECIOUS)
    (victim / "keep").mkdir()
    (victim / "keep" / "x.txt").write_text(PRECIOUS)
    for n in ("summary.json", "report.md"):
        (out / n).unlink()
        (out / n).symlink_to(victim / n)
    (out / "linked").symlink_to(victim / "keep")
    before = _tree(victim)
    assert _run(run_main, ws, "osc.toml").returncode == 0
    assert _tree(victim) == before
    for n in ("summary.json", "report.md"):  # the links themselves replaced by files
        assert not (out / n).is_symlink() and (out / n).stat().st_size > len(PRECIOUS)
    assert (out / "linked").is_symlink()  # the user's link: kept, not followed
    # a link at a name combviz writes that the marker does not list: refused
    (out / "contacts.csv").unlink()
    (out / "contacts.csv").symlink_to(victim / "summary.json")
    m = _marker(out)
    m["files"].remove("contacts.csv")
    (out / ".combviz-run").write_text(json.dumps(m))
    r = _run(run_main, ws, "osc.toml")
    assert r.returncode == 2 and "contacts.csv" in _one_error(r)
    # a linked marker is no marker: the folder is not combviz's
    (out / ".combviz-run").unlink()
    (victim / "marker").write_text(json.dumps(m))
    (out / ".combviz-run").symlink_to(victim / "marker")
    r = _run(run_main, ws, "osc.toml")
    assert r.returncode == 2 and "not a combviz run folder" in _one_error(r)
    assert _tree(victim) == {**before, "marker": _tree(victim)["marker"]}


def test_the_browser_save_never_replaces_a_session_it_did_not_write(tmp_path):
    """The issue's case: "Save session" with overwrite ticked replaced the calibrated session
    (11 kB -> 914 B): a calibrated session, a hand-written one and a link are refused, byte
    for byte unchanged; a session the browser saved is replaced."""
    from combviz.errors import InputError
    from combviz.viewer import sessions as ss

    cal = tmp_path / "ms9e_baseline.toml"
    cal.write_bytes((REPO / "sessions" / "ms9e_baseline.toml").read_bytes())
    assert "[calibration]" in cal.read_text()
    own = tmp_path / "mine.toml"
    own.write_text("# my notes\nname = 'mine'\ndesign = 'ms9e'\n")
    (tmp_path / "elsewhere").mkdir()
    outside = tmp_path / "elsewhere" / "x.toml"
    outside.write_text(PRECIOUS)
    text = ss.session_text(name="x", design="ms9e", overrides={}, run={},
                           note="Saved by `combviz serve` from ms9e")
    (tmp_path / "sessions").mkdir()
    (tmp_path / "sessions" / "target.toml").write_text(text)  # a browser's, behind a link
    (tmp_path / "sessions" / "linked.toml").symlink_to("target.toml")
    (tmp_path / "sessions" / "out.toml").symlink_to(tmp_path / "mine.toml")
    before = _tree(tmp_path)
    with pytest.raises(InputError, match="calibrat"):
        ss.save_session(tmp_path, "ms9e_baseline", text, overwrite=True)
    with pytest.raises(InputError, match="not saved from the browser"):
        ss.save_session(tmp_path, "mine", text, overwrite=True)
    with pytest.raises(InputError, match="link"):
        ss.save_session(tmp_path / "sessions", "linked", text + "# more\n", overwrite=True)
    with pytest.raises(InputError, match="link|sessions folder"):
        ss.save_session(tmp_path / "sessions", "out", text, overwrite=True)
    assert _tree(tmp_path) == before
    p = ss.save_session(tmp_path, "saved", text)
    ss.save_session(tmp_path, "saved", text.replace("design = \"ms9e\"", "design = \"ms9e_u\""),
                    overwrite=True)
    assert "ms9e_u" in p.read_text() and p.read_text().startswith(ss.SAVED_HEAD)
