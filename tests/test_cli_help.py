"""The command line as a newcomer meets it: --version, plain-text --help, whole design
descriptions, and Ctrl-C (SIGINT) honoured even when the parent started combviz with SIGINT
ignored (a shell's `&` does: the ignore is inherited and Python then never raises
KeyboardInterrupt)."""

import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import build_parser, main

REPO = Path(__file__).resolve().parents[1]
RST = re.compile(r"``|`|:(?:func|class|meth|mod|attr|ref):|\.\. \w+::")


def _env():
    return {**os.environ, "PYTHONUNBUFFERED": "1",
            "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "combviz.cli", *args], capture_output=True,
                          text=True, timeout=120, env=_env(), **kw)


def test_version_is_the_pyproject_version():
    version = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["version"]
    r = _cli("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"combviz {version}"


def _all_parsers():
    p = build_parser()
    out = [("combviz", p)]
    sub = next(a for a in p._actions if a.__class__.__name__ == "_SubParsersAction")
    out += [(f"combviz {n}", cp) for n, cp in sub.choices.items()]
    return out


@pytest.mark.parametrize("name", [n for n, _ in _all_parsers()])
def test_help_is_plain_text(name):
    parser = dict(_all_parsers())[name]
    text = parser.format_help()
    assert not RST.search(text), f"{name} --help has markup: {RST.search(text).group(0)!r}"
    assert "usage:" in text
    # every command opens with a sentence saying what it does, and says its exit statuses
    desc = parser.description or ""
    assert desc.strip() and (name == "combviz" or desc.strip()[0].isupper()), name
    assert "130 interrupted" in text


def test_main_help_names_every_command_and_the_quick_start():
    r = _cli("--help")
    assert r.returncode == 0
    assert r.stdout.startswith("usage: combviz")
    assert "combviz run sessions/ms9e_baseline.toml" in r.stdout
    sub = next(a for a in build_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    for n in sub.choices:
        assert re.search(rf"^\s+{re.escape(n)}\b", r.stdout, re.M), n


def _design_blocks(text: str) -> dict[str, str]:
    """`combviz designs` output -> {name: description as printed, lines joined}."""
    blocks: dict[str, list[str]] = {}
    for line in text.splitlines():
        if line[:1].strip():  # a name at column 0 starts a design
            name, _, rest = line.partition(" ")
            blocks[name] = [rest]
        elif line.strip():
            blocks[list(blocks)[-1]].append(line)
    return {k: " ".join(" ".join(v).split()) for k, v in blocks.items()}


def test_designs_prints_the_whole_description_of_every_design(capsys):
    assert main(["designs"]) == 0
    printed = _design_blocks(capsys.readouterr().out)
    files = sorted((REPO / "assets" / "designs").glob("*.toml"))
    assert set(printed) == {f.stem for f in files}
    for f in files:
        raw = tomllib.loads(f.read_text())
        want = " ".join(raw.get("description", "").split())
        assert want, f"{f.name} has no description"
        assert printed[f.stem] == want, f.stem


# ------------------------------------------------------------------ SIGINT under an ignoring parent


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _read_until(stream, needle: str, timeout_s: float = 90.0) -> str:
    seen = []
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        line = stream.readline()
        if not line:
            break
        seen.append(line)
        if needle in line:
            return "".join(seen)
    raise AssertionError(f"{needle!r} not seen in: {''.join(seen)[-2000:]}")


def _stop(p):
    if p.poll() is None:
        p.kill()
    p.communicate()


def test_run_stops_on_sigint_when_started_with_sigint_ignored(tmp_path):
    """`combviz run ... &` from a script: SIGINT still stops the run, which keeps what it
    computed, says so and exits 130."""
    s = tmp_path / "long.toml"
    s.write_text(tomli_w.dumps({"design": "liner_tp_demo",
                                "run": {"duration_s": 100.0, "ramp_s": 0.05,
                                        "steady_window_s": 50.0, "sample_rate_hz": 200.0}}))
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "run", str(s), "--out",
                          str(tmp_path / "out"), "--no-record"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path,
                         preexec_fn=_ignore_sigint)
    try:
        _read_until(p.stderr, "simulating")  # the first progress line: stepping
        time.sleep(0.5)
        p.send_signal(signal.SIGINT)
        try:
            out, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail("combviz run ignored SIGINT (its parent ignored it)")
    finally:
        _stop(p)
    assert p.returncode == 130, err[-2000:]
    assert "interrupted" in out and "Traceback" not in err
    assert (tmp_path / "out" / "summary.json").is_file()


FAKE_VIEWER = """\
import pathlib, sys, time
pathlib.Path(sys.argv[0] + ".started").write_text(" ".join(sys.argv[1:]))
time.sleep(300)
"""


def tiny_recording(path):
    """A real recording of one scalar (rerun's own writer): what `rerun rrd verify` accepts
    and `combviz replay` opens (a file that only begins with RRF2 is refused)."""
    import rerun as rr

    rec = rr.RecordingStream("combviz-test")
    rec.save(str(path))
    rec.log("x", rr.Scalars(1.0))
    rec.flush()
    rec.disconnect()
    return path


REPLAY_FN = "import sys; from combviz.record.replay import replay; sys.exit(replay(sys.argv[1]))"


@pytest.mark.parametrize("ignored, entry", [(True, "cli"), (False, "cli"), (True, "function")],
                         ids=["sigint-ignored", "sigint-default", "function-sigint-ignored"])
def test_replay_stops_on_sigint_even_when_backgrounded(tmp_path, ignored, entry):
    """`combviz replay FILE.rrd &`: SIGINT stops the replay and the viewer it started (a fake
    viewer here, standing in for rerun's binary), with its message and exit status 0; also
    when ``replay()`` is called from Python rather than through ``combviz.cli.main``."""
    viewer = tmp_path / "fake-rerun"
    viewer.write_text(f"#!{sys.executable}\n" + FAKE_VIEWER)
    viewer.chmod(0o755)
    rrd = tiny_recording(tmp_path / "x.rrd")  # replay verifies it first (issue 25)
    env = {**_env(), "RERUN_CLI_PATH": str(viewer), "DISPLAY": ":0"}
    cmd = ["-m", "combviz.cli", "replay"] if entry == "cli" else ["-c", REPLAY_FN]
    p = subprocess.Popen([sys.executable, *cmd, str(rrd)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=_ignore_sigint if ignored else None)
    started = Path(str(viewer) + ".started")
    try:
        _read_until(p.stdout, "Ctrl-C to stop", timeout_s=60)
        t_end = time.monotonic() + 20
        while not started.exists() and time.monotonic() < t_end:
            time.sleep(0.05)
        assert started.read_text() == str(rrd)
        viewer_pids = _pids_running(str(viewer))
        assert viewer_pids
        p.send_signal(signal.SIGINT)
        try:
            _, err = p.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            pytest.fail("combviz replay ignored SIGINT")
    finally:
        _stop(p)
        for pid in _pids_running(str(viewer)):
            os.kill(pid, signal.SIGKILL)
    assert p.returncode == 0, err
    assert "combviz replay: stopped, the viewer is closed" in err and "Traceback" not in err
    t_end = time.monotonic() + 10
    while _pids_running(str(viewer)) and time.monotonic() < t_end:
        time.sleep(0.1)
    assert not _pids_running(str(viewer))  # the viewer went with it


def _pids_running(needle: str) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = next((ln for ln in (d / "status").read_text().splitlines()
                          if ln.startswith("State:")), "")
        except OSError:
            continue
        if needle in cmd and "zombie" not in state:
            out.append(int(d.name))
    return out


# ------------------------------------------------------------------ the help, byte for byte
# tests/data/cli_help/: `combviz --help`, every `combviz CMD --help` and the generated CLI
# reference (docs/_gen/reference.py's cli_md), taken from main at 292a4e3 before issue 24 moved
# each command beside its code. The timings line (combviz/timings.json, rewritten by
# bench-workflows --write-docs) is replaced by TIMINGS so a re-measurement does not change it.
# A deliberate change of a command's help: `python tests/test_cli_help.py` rewrites the
# snapshot (then read its diff).

SNAPSHOT = REPO / "tests" / "data" / "cli_help"
HELP_COLUMNS = "100"  # argparse wraps to the terminal's width ($COLUMNS)
TIMINGS = "<TIMINGS: combviz/timings.json>"


def _timed() -> str:
    import textwrap

    from combviz.timings import help_lines

    return textwrap.fill(help_lines(), 95)


def _snapshot_name(name: str) -> str:
    return name.replace(" ", "_") + ".txt"


def _render_help() -> dict[str, str]:
    """{file name: text} of every command's --help and the CLI reference (COLUMNS fixed)."""
    sys.path.insert(0, str(REPO / "docs" / "_gen"))
    try:
        import reference  # docs/_gen/reference.py
    finally:
        sys.path.remove(str(REPO / "docs" / "_gen"))
    timed = _timed()

    def strip(text: str) -> str:
        return text.replace(timed, TIMINGS) if timed else text

    out = {_snapshot_name(n): strip(p.format_help()) for n, p in _all_parsers()}
    out["cli_reference.md"] = strip(reference.cli_md())
    return out


def test_every_help_and_the_cli_reference_are_the_snapshot_byte_for_byte(monkeypatch):
    monkeypatch.setenv("COLUMNS", HELP_COLUMNS)
    now = _render_help()
    stored = {p.name: p.read_bytes() for p in SNAPSHOT.iterdir() if p.name != "README"}
    assert sorted(now) == sorted(stored), "the commands differ from the snapshot's"
    for fname, text in now.items():
        assert text.encode() == stored[fname], f"{fname} differs from tests/data/cli_help/"


def test_the_command_line_prints_the_snapshot_help():
    """The real command (``python -m combviz.cli``), not only the parser: its --help output."""
    env = {**_env(), "COLUMNS": HELP_COLUMNS}
    timed = _timed()
    for args, fname in ((["--help"], "combviz.txt"), (["run", "--help"], "combviz_run.txt"),
                        (["cans", "--help"], "combviz_cans.txt")):
        r = subprocess.run([sys.executable, "-m", "combviz.cli", *args], capture_output=True,
                           text=True, timeout=120, env=env)
        assert r.returncode == 0, r.stderr
        text = r.stdout.replace(timed, TIMINGS) if timed else r.stdout
        assert text.encode() == (SNAPSHOT / fname).read_bytes(), fname


if __name__ == "__main__":  # rewrite the snapshot (a deliberate change of the help)
    os.environ["COLUMNS"] = HELP_COLUMNS
    SNAPSHOT.mkdir(parents=True, exist_ok=True)
    for fname, text in _render_help().items():
        (SNAPSHOT / fname).write_bytes(text.encode())
    print(f"wrote {SNAPSHOT}")
