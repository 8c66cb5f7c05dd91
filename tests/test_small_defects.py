"""Issue 25, item 6's rows: malformed websocket messages never print a traceback on `serve`'s
terminal (one line per refusal); refusals caused by a session's value name the session file
and its key, not the built-in design; `replay` verifies a recording with rerun's own reader
before starting a viewer."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from test_cli_help import _env, tiny_recording


# ------------------------------------------------------------------ websocket messages
def _serve(tmp_path):
    s = tmp_path / "osc.toml"
    s.write_text('design = "oscillator"\n[run]\nduration_s = 0.5\nsteady_window_s = 0.2\n')
    p = subprocess.Popen([sys.executable, "-m", "combviz.cli", "serve", str(s), "--port", "0",
                          "--sessions", str(tmp_path / "sessions")], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, env=_env(), cwd=tmp_path)
    err: list[str] = []
    reader = threading.Thread(target=lambda: err.extend(iter(p.stderr.readline, "")),
                              daemon=True)
    reader.start()
    p.reader = reader
    t_end = time.monotonic() + 120
    url = None
    while time.monotonic() < t_end:
        line = p.stdout.readline()
        if not line:
            break
        m = re.search(r"combviz serve: open (http://[\d.:]+)", line)
        if m:
            url = m.group(1)
            break
    if url is None:
        p.kill()
        pytest.fail("combviz serve printed no URL: " + "".join(err)[-2000:])
    return p, url, err


def _connect(url):
    import viser
    from websockets.sync.client import connect

    return connect(url.replace("http://", "ws://"), subprotocols=[f"viser-v{viser.__version__}"],
                   max_size=None)


def _fields(ws, seconds: float = 20.0, *, enough: int | None = None
            ) -> dict[str, tuple[str, object]]:
    """The GUI inputs the server sends a new browser: uuid -> (message type, label), read
    from viser's frames (16-byte header, zstd msgpack) until ``enough`` of them came, or
    none came for 1.5 s after the first, or ``seconds`` passed."""
    import msgspec
    import zstandard

    dz = zstandard.ZstdDecompressor()
    out: dict[str, tuple[str, object]] = {}
    t_end = time.monotonic() + seconds
    last_new = math.inf
    while time.monotonic() < t_end and time.monotonic() - last_new < 1.5 and not (
            enough and len(out) >= enough):
        try:
            raw = ws.recv(timeout=0.5)
        except TimeoutError:
            continue
        n, c = int.from_bytes(raw[:8], "little"), int.from_bytes(raw[8:16], "little")
        for m in msgspec.msgpack.decode(dz.decompress(raw[16:16 + c], max_output_size=n)
                                        )["messages"]:
            t = m.get("type", "")
            if t.startswith("Gui") and t.endswith("Message") and "uuid" in m and t not in (
                    "GuiUpdateMessage", "GuiRemoveMessage") and "value" in m:
                if m["uuid"] not in out:
                    last_new = time.monotonic()
                out[m["uuid"]] = (t, (m.get("props") or {}).get("label"))
    return out


BAD_VALUES = ["abc", math.nan, math.inf, None, {"a": 1}, [1, 2], "x" * 100_000]


def test_malformed_websocket_messages_are_one_line_each_and_no_traceback(tmp_path):
    """A client sends every GUI input of `serve` (the oscillator: no contacts) values of the
    wrong type, NaN, inf, None, containers and a 100,000-character string, plus a property
    a browser never sets: each is refused with exactly one line on the server's stderr, no
    traceback; unknown ids and frames that are no viser message print nothing; the server
    still serves a second browser afterwards."""
    import msgspec

    p, url, err = _serve(tmp_path)
    try:
        ws = _connect(url)
        fields = _fields(ws)
        assert len(fields) >= 5, fields  # speed, units, run buttons, checkboxes, sliders...
        sent = 0
        for uuid, (kind, _) in fields.items():
            for bad in BAD_VALUES:
                if kind == "GuiTextMessage" and bad == "abc":  # a text field's good value
                    continue
                ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid,
                                                "updates": {"value": bad}}))
                sent += 1
            ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": uuid,
                                            "updates": {"visible": False}}))
            sent += 1
        ws.send(msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": "no-such-id",
                                        "updates": {"value": 1}}))
        t_end = time.monotonic() + 60
        while sum("refused a message" in ln for ln in err) < sent and time.monotonic() < t_end:
            time.sleep(0.2)
        for frame in (msgspec.msgpack.encode({"type": "NoSuchMessage"}), b"\xff\x00junk"):
            w = _connect(url)
            w.send(frame)
            w.close()
        ws2 = _connect(url)  # a second browser is still served
        assert _fields(ws2, enough=1)
        ws2.close()
        ws.close()
        time.sleep(0.5)
    finally:
        p.terminate()
        try:
            p.wait(timeout=30)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        p.reader.join(timeout=10)
        p.stdout.close()
        p.stderr.close()
    text = "".join(err)
    assert "Traceback" not in text, text[-3000:]
    refused = [ln for ln in err if "refused a message" in ln]
    on_fields = [ln for ln in refused if ": field '" in ln]
    assert len(on_fields) == sent, (len(on_fields), sent, text[-3000:])
    # the frames that are no viser message: one line each at most (the connection ends)
    assert len(refused) - len(on_fields) <= 2, refused[len(on_fields):]
    assert all(ln.startswith("combviz serve: refused a message from browser") for ln in refused)
    assert all(len(ln) <= 301 for ln in refused)  # one bounded line, not the 100 kB string
    others = [ln for ln in err if ln.strip() and "refused a message" not in ln]
    assert all(ln.startswith("combviz serve") for ln in others), others


def test_a_good_value_is_still_taken():
    """The check in front of viser takes what a browser sends: a number for a slider, a
    choice for a dropdown, a click for a button (update_problem is None)."""
    from combviz.viewer.app import update_problem

    assert update_problem(1.0, 2) is None and update_problem(3, 4.0) is None
    assert update_problem("SI", "US", ("SI", "US")) is None
    assert update_problem(True, False) is None
    assert update_problem((1.0, 2.0), [3.0, 4.0]) is None
    assert update_problem("SI", "xx", ("SI", "US")) is not None
    assert update_problem(1.0, True) is not None  # a bool is no number


# ------------------------------------------------------------------ refusals name the session
SESSION_CASES = [
    ("ms9e", "hula.slot_width_m", 1e12, "does not fit its crown"),
    ("ms9e", "hula.preload_n", 1e12, "less than or equal to 10000000"),
    ("ms9e", "hula.k_wear", 1e12, "less than or equal to 1"),
    ("ms9e", "collar.material", "abc", "not among materials"),
    ("ms9e", "collar.radial_clearance_m", 0, "must exceed the sphere radius"),
    ("ms9e", "liner.inertia_kg_m2.xx", 1e12, "triangle inequality"),
    ("ms9e", "liner.length_m", 1e12, "outside the duct"),
    ("ms9e", "transition_piece.overlap_m", 1e12, "TP ends before"),
    ("ms9e", "operating_point.acoustics.source_x_m", 1e12, "beyond the duct's exit"),
    ("oscillator", "bodies.block.mass_kg", -1, "greater than 0"),
    ("oscillator", "joints.rail.stiffness", "abc", "rail"),
]


def _toml_value(v) -> str:
    return f'"{v}"' if isinstance(v, str) else repr(v)


@pytest.mark.parametrize("design, key, value, says", SESSION_CASES,
                         ids=[f"{d}-{k}" for d, k, _, _ in SESSION_CASES])
def test_a_refusal_names_the_session_where_the_value_was_written(tmp_path, run_main, design,
                                                                  key, value, says):
    """A bad override in sessions/x.toml over a built-in design is refused naming x.toml, its
    line and the override's key, even when the template expands it into another key of the
    generated design (these named assets/designs/ms9e.toml before)."""
    s = tmp_path / "x.toml"
    s.write_text(f'name = "x"\ndesign = "{design}"\n\n[overrides]\n'
                 f'"{key}" = {_toml_value(value)}\n')
    r = run_main(["check", str(s)], tmp_path)
    assert r.returncode == 2, r.stderr + r.stdout
    assert "Traceback" not in r.stderr + r.stdout
    assert f"{s}:5: key 'overrides.\"{key}\"'" in r.stderr, r.stderr
    assert says in r.stderr, r.stderr
    assert "assets/designs" not in r.stderr.split(": key")[0]


def test_a_refusal_names_the_session_of_the_overrides_from_chain(tmp_path, run_main):
    """The value written in a session another one takes its overrides from: that session."""
    (tmp_path / "a.toml").write_text('design = "ms9e"\n[overrides]\n'
                                     '"hula.slot_width_m" = 1e12\n')
    (tmp_path / "b.toml").write_text('design = "ms9e"\noverrides_from = ["a.toml"]\n')
    r = run_main(["check", str(tmp_path / "b.toml")], tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{tmp_path / 'a.toml'}:3: key 'overrides.\"hula.slot_width_m\"'" in r.stderr, r.stderr


# ------------------------------------------------------------------ replay verifies first
def test_replay_refuses_a_file_that_only_begins_with_rrf2(tmp_path, run_main, monkeypatch):
    """`replay` on a file that begins with RRF2 but that rerun's reader rejects: exit 2,
    naming the file, before any viewer starts (< 5 s: "well under a second" for a small
    file), also for a header with nothing after it (rerun verifies "0 files").  The viewer
    it would start is a stand-in that exits at once (a viewer started is exit 0)."""
    viewer = tmp_path / "fake-rerun"
    viewer.write_text(f"#!{sys.executable}\nimport sys; sys.exit(0)\n")
    viewer.chmod(0o755)
    monkeypatch.setenv("RERUN_CLI_PATH", str(viewer))
    monkeypatch.setenv("DISPLAY", ":0")
    for name, data in (("junk.rrd", b"RRF2" + bytes(64)), ("empty.rrd", b"RRF2")):
        f = tmp_path / name
        f.write_bytes(data)
        t0 = time.monotonic()
        r = run_main(["replay", str(f)], tmp_path)
        assert time.monotonic() - t0 < 5.0
        assert r.returncode == 2, r.stderr + r.stdout
        assert name in r.stderr and "rerun cannot read this recording" in r.stderr
        assert "Traceback" not in r.stderr and "viewer" not in r.stdout
        assert len(r.stderr.strip().splitlines()) == 1


def test_replay_takes_a_real_recording(tmp_path):
    """A real small recording passes the check (the viewer is not started here; the
    fake-viewer replay test in test_cli_help.py replays one end to end)."""
    from combviz.record.replay import check_rrd

    f = tiny_recording(tmp_path / "ok.rrd")
    assert check_rrd(Path(f)) == Path(f)
