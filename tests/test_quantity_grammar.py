"""Quantity strings are read by a grammar, never evaluated (issue 25, item 1).

pint evaluates a quantity string as arithmetic: "9**9**9 kg" builds a huge integer while
holding the GIL (``combviz check`` never returned; in ``serve`` one typed string froze the page
for every browser), and "10**400 kg" overflowed (exit 3).  ``combviz.units.parse_quantity``
reads a number and a unit expression by the grammar in combviz/units.py and hands pint only a
float and a checked unit expression.

Truth here is not combviz's: the accepted strings' SI values are computed from the unit
definitions (NIST SP 811: 1 lbf = 4.4482216152605 N, 1 in = 0.0254 m, 1 lb = 0.45359237 kg,
1 thou = 25.4 µm, 0 °C = 273.15 K).  The hostile strings run in one child process with a
time limit, so a string the grammar lets through to pint's evaluator fails the test instead of
freezing the suite.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from combviz import units as u

REPO = Path(__file__).resolve().parents[1]
LBF, INCH, LB, THOU = 4.4482216152605, 0.0254, 0.45359237, 25.4e-6


@pytest.mark.parametrize("text, unit, si", [
    ("0.25 mm", "m", 0.25e-3),
    ("65700 lbf/in", "N/m", 65700 * LBF / INCH),
    ("15544 lb*in**2", "kg*m**2", 15544 * LB * INCH**2),
    ("-2375 lb*in**2", "kg*m**2", -2375 * LB * INCH**2),
    ("3 in^2", "m**2", 3 * INCH**2),  # "^" read as "**"
    ("840 in*lbf", "N*m", 840 * INCH * LBF),
    ("1 lbf in", "N*m", LBF * INCH),  # a space is a product
    ("1 kg·m/s**2", "N", 1.0),  # "·" read as "*"
    ("2 N/(m*s)", "kg/s**3", 2.0),  # N/(m s) = kg/s**3
    ("1/8 in", "m", INCH / 8),  # a fraction before the unit
    ("10 /s", "Hz", 10.0),
    ("5 mil", "m", 5 * THOU),  # a thousandth of an inch (pint alone: an angle)
    ("700 degC", "K", 973.15),  # an offset unit: the number and the unit apart
    ("5mm", "m", 5e-3),
    (" 1.5e-3 m ", "m", 1.5e-3),
    ("12.4 kPa", "Pa", 12.4e3),
    ("20 %", "", 0.2),
    ("7", "", 7.0),
])
def test_what_engineers_write_is_read_as_its_si_value(text, unit, si, monkeypatch):
    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")  # pint's conversion, not a kept value
    assert u.to_si(text, unit) == pytest.approx(si, rel=1e-12)


# 50 strings a hostile-but-fair user (or a fuzzer) writes where a quantity belongs, each with
# what the refusal must say.  The first four are the reproductions.
HOSTILE = [
    ("9**9**9 kg", "not arithmetic"),
    ("1 kg**9**9**9", "larger than 6"),
    ("10**400 kg", "not arithmetic"),
    ("1e309 kg", "beyond the largest number"),
    ("-1e309 kg", "beyond the largest number"),
    ("1e99999 kg", "beyond the largest number"),
    ("nan kg", "does not start with a number"),
    ("inf kg", "does not start with a number"),
    ("NaN", "does not start with a number"),
    ("kg", "does not start with a number"),
    ("", "does not start with a number"),
    ("   ", "does not start with a number"),
    ("1 kg;import os", "is not a unit, an operator"),
    ("__import__('os').system('true')", "does not start with a number"),
    ("1 __import__('os')", "is not a unit name"),
    ("1 kg.to('g')", "is not a unit, an operator"),
    ("1 (kg", "without its ')'"),
    ("1 kg)", "without its '('"),
    ("1 ((((((kg))))))", "nested more than 4 deep"),
    ("1 kg*", "ends where a unit should follow"),
    ("1 kg/", "ends where a unit should follow"),
    ("1 kg 2", "is not a unit, an operator"),
    ("1 kg**", "an exponent is a whole number"),
    ("1 kg**-99", "larger than 6"),
    ("1 kg**99999999999999999999", "larger than 6"),
    ("1 kg**1.5", "is not a unit, an operator"),
    ("1 kg**(2)", "an exponent is a whole number"),
    ("1 kg^^2", "an exponent is a whole number"),
    ("1 kg**2**2", "an exponent of an exponent"),
    ("1 kg ** 2 ** 2", "an exponent of an exponent"),
    ("2*3 kg", "not arithmetic"),
    ("1+1 kg", "not arithmetic"),
    ("1/0 kg", "divides by zero"),
    ("1 //kg", "not arithmetic"),
    ("1" + "0" * 400 + " kg", "characters long"),
    ("1 " + "kg*" * 60 + "kg", "characters long"),
    ("1 kg" + " " * 200, "characters long"),
    ("1 m", "has units of [length]"),
    ("1 lbf", "has units of"),
    ("1 degC", "has units of"),
    ("1 foo", "'foo' is not defined"),
    ("1 Kg", "'Kg' is not defined"),
    ("1_000 kg", "'_000' is not defined"),
    ("0x10 kg", "'x10' is not defined"),
    ("1 kg\\x00", "is not a unit, an operator"),
    ("1 kg # more", "is not a unit, an operator"),
    ("{1} kg", "does not start with a number"),
    ("[1] kg", "does not start with a number"),
    ("1 kg\\n2", "is not a unit, an operator"),
    ("lambda: 1", "does not start with a number"),
]


def test_the_hostile_list_is_fifty_distinct_strings():
    assert len(HOSTILE) == 50 and len({t for t, _ in HOSTILE}) == 50


def test_each_hostile_string_is_refused_saying_why():
    """Each is refused with ValueError saying why (strings the grammar passes, "1 foo" or
    "1 m" for a mass, are refused by pint's unit lookup or by their dimension); all 50 in one
    child process under one time limit."""
    texts = [t.replace("\\x00", "\x00").replace("\\n", "\n") for t, _ in HOSTILE]
    out = _in_child_with_time_limit(f"""
        import json
        from combviz import units as u
        said = []
        for t in {texts!r}:
            try:
                u.to_si(t, "kg")
            except ValueError as exc:
                said.append(str(exc))
            else:
                said.append("ACCEPTED")
        print(json.dumps(said))
    """, lambda out: out.strip().startswith("["), "50 strings into to_si")
    for (text, says), got in zip(HOSTILE, json.loads(out), strict=True):
        assert says in got and got != "ACCEPTED", (text, got)


def _in_child_with_time_limit(code: str, ok, what: str, timeout_s: float = 60.0) -> str:
    """Run ``code`` in a child Python (pint's evaluator holds the GIL: a hang in this process
    could not be stopped) and check its output with ``ok``."""
    try:
        r = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO,
                           capture_output=True, text=True, timeout=timeout_s,
                           env={**__import__("os").environ, "COMBVIZ_NO_CACHE": "1"})
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what!r}: no answer in {timeout_s:.0f} s (evaluated, not parsed?)")
    assert r.returncode == 0 and "Traceback" not in r.stderr, (what, r.stderr)
    assert ok(r.stdout), (what, r.stdout)
    return r.stdout


def test_fifty_hostile_overrides_into_check_are_one_line_exit_2(tmp_path):
    """The issue's reproduction for each string: a session overriding the oscillator's mass
    with it, checked by `combviz check` (main() in one child process, all 50 in turn, under one
    time limit).  Each: exit 2, one error line naming the file, the line, the key and what was
    written; no traceback; nothing written beside the session."""
    cases = []
    for i, (text, _) in enumerate(HOSTILE):
        t = text.replace("\\x00", "\x00").replace("\\n", "\n")  # JSON/TOML escape them
        p = tmp_path / f"p{i:02d}.toml"
        value = json.dumps(t)  # a TOML basic string is a JSON string for these
        p.write_text(f'name = "u{i}"\ndesign = "oscillator"\n[overrides]\n'
                     f'"bodies.block.mass_kg" = {value}\n')
        cases.append(str(p))
    before = sorted(x.name for x in tmp_path.iterdir())
    out = _in_child_with_time_limit(f"""
        import contextlib, io, json, sys
        from combviz.cli import main
        rows = []
        for path in {cases!r}:
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                try:
                    rc = main(["check", path])
                except SystemExit as exc:
                    rc = exc.code
            rows.append([rc, err.getvalue()])
        print(json.dumps(rows))
    """, lambda out: out.strip().startswith("["), "50 overrides into check", timeout_s=180)
    rows = json.loads(out)
    assert len(rows) == 50
    for (text, says), path, (rc, err) in zip(HOSTILE, map(Path, cases), rows, strict=True):
        assert rc == 2 and "Traceback" not in err, (text, rc, err)
        lines = [ln for ln in err.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("combviz: error: "), (text, err)
        assert f"{path.name}:4: key 'overrides.\"bodies.block.mass_kg\"'" in lines[0], (text, err)
        assert says in lines[0], (text, lines[0])
    assert sorted(x.name for x in tmp_path.iterdir()) == before


def test_a_browser_field_reads_by_the_same_grammar():
    """What a person types into a number field of `serve` goes through parse_quantity: the
    issue's "1 mm**9**9**9" is refused at once, naming the field; a fair value still reads."""
    _in_child_with_time_limit("""
        from combviz.viewer import controls as ctl
        c = ctl.Control(key="k", label="fore-aft clearance (µm)", folder="Liner stops",
                        path="p", unit="µm", scale=1e-6, min=0.0, max=5000.0)
        for typed in ("1 mm**9**9**9", "9**9**9 mm", "1 mm**99", "1e309 mm", "1 mm;x"):
            try:
                ctl.parse_typed(c, typed)
            except ctl.ControlError as exc:
                print("REFUSED", str(exc).startswith("fore-aft clearance (µm): "))
            else:
                print("ACCEPTED")
        print("VALUE", ctl.parse_typed(c, "0.25 mm"), ctl.parse_typed(c, "10 mil"))
    """, lambda out: out.count("REFUSED True") == 5 and "ACCEPTED" not in out
         and "VALUE 250.0 254.0" in out, "typed into a field")


def test_a_live_serve_answers_a_second_client_while_fifty_hostile_values_are_typed(tmp_path):
    """`combviz serve` (in a child process, a short MS9E session) while one browser types the
    50 hostile strings into the stop-1 fore-aft field, each rested as the server reads it:
    every one is refused with a toast naming the field, and a second client's page requests
    (a new connection each, as a second browser opening the page) are all answered meanwhile.
    Before the grammar, "1 kg**9**9**9" held the GIL and no connection was answered."""
    from conftest import short_session

    session = short_session(tmp_path)
    texts = [t.replace("\\x00", "\x00").replace("\\n", "\n") for t, _ in HOSTILE]
    out = _in_child_with_time_limit(f"""
        import json, threading, time, urllib.request
        from pathlib import Path
        from combviz.viewer.app import serve

        app, sim = serve(Path({str(session)!r}), port=0, sessions_dir={str(tmp_path / "s")!r},
                         record_dir={str(tmp_path / "rec")!r}, block=False)
        key = "stops.fore_aft_clearance_m[0]"
        told, answers, failed, stop = [], [], [], threading.Event()
        app._notify = lambda client, title, body, error=False: told.append(body)

        def second_client():
            while not stop.is_set():
                t0 = time.monotonic()
                try:
                    with urllib.request.urlopen(app.url, timeout=10) as r:
                        r.read()
                    answers.append(time.monotonic() - t0)
                except Exception as exc:
                    failed.append(repr(exc))
                time.sleep(0.05)

        try:
            t_end = time.monotonic() + 120  # the controls appear once the design is loaded
            while key not in app._inputs and time.monotonic() < t_end:
                time.sleep(0.05)
            th = threading.Thread(target=second_client, daemon=True)
            th.start()
            h = app._inputs[key]
            label = app._controls[key].label
            for text in {texts!r}:
                h.value = text  # what the browser's keystrokes left in the field
                with app._typed_lock:  # as the field's callback records it, rested
                    app._typed[key] = ("browser", text, time.monotonic() - 60.0, False)
                t_end = time.monotonic() + 20
                while key in app._typed and time.monotonic() < t_end:
                    time.sleep(0.01)
            stop.set()
            th.join(15)
            print("RESULT " + json.dumps({{"told": told, "label": label, "answers": answers,
                              "failed": failed, "pending": list(app._typed)}}))
        finally:
            app.stop()
            sim.stop()
    """, lambda out: "RESULT {" in out, "50 hostile values into a live serve", timeout_s=240)
    r = json.loads(next(ln for ln in out.splitlines() if ln.startswith("RESULT "))[7:])
    assert r["pending"] == [] and len(r["told"]) == 50, r
    assert all(t.startswith(r["label"] + ": ") for t in r["told"]), r["told"]
    assert all("restored 250" in t for t in r["told"]), r["told"]
    assert r["failed"] == [] and len(r["answers"]) >= 5, r
    print(f"second client: {len(r['answers'])} answers, slowest {max(r['answers']):.3f} s")


def test_a_temperature_and_a_tables_unit_are_read_by_the_grammar_too(monkeypatch):
    """`units.convert` (a temperature string's unit, a hardness table's unit) reads the unit by
    the same grammar: "800 degC**9**9**9" is refused at once (pint alone evaluates it)."""
    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")
    assert u.convert(800.0, "degC", "K") == pytest.approx(1073.15, rel=1e-12)
    assert u.convert(1450.0, "degF", "K") == pytest.approx((1450 - 32) / 1.8 + 273.15, rel=1e-12)
    _in_child_with_time_limit("""
        from combviz import units as u
        from combviz.design.model import _temperature_k
        for unit in ("degC**9**9**9", "degC**99", "(degC", "degC;x"):
            try:
                u.convert(800.0, unit, "K")
            except ValueError as exc:
                print("REFUSED", "cannot read" in str(exc) or "larger than" in str(exc))
        try:
            _temperature_k("800 degC**9**9**9")
        except ValueError as exc:
            print("TEMPERATURE", "is not a temperature" in str(exc))
    """, lambda out: out.count("REFUSED True") == 4 and "TEMPERATURE True" in out, "convert")
