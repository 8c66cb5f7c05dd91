"""Issue 25's hostile campaign as a test module (item 7): the cases are generated, not tabled.

- **values x keys**: every numeric, boolean and string key of the oscillator and MS9E designs
  and of a session (its top-level keys and its [run]) crossed with hostile values (NaN, inf,
  1e309, -0, negatives, huge exponents, booleans, empty strings, wrong units, ``9**9**9``,
  10**400, unicode, very long strings, inline tables, arrays, TOML dates ...), written into a
  session's ``[overrides]`` (both designs), into a design file itself (the oscillator) and into
  a session's own keys, each checked with ``combviz check``;
- **files**: missing, folders, devices, FIFOs, non-UTF-8, huge, deeply nested, symlinks
  (good, dangling, looping), unreadable, as the checked file, a session's design, its
  ``overrides_from``, a load's CSV, a study's session;
- **output targets**: user folders, symlinks, files, a rerun into a folder a user added to,
  slug collisions, ``output_dir``, debris look-alikes beside the output folder;
- **work sizes**: a 10^7-point grid, 10^6 levels, 100k bodies, a load CSV of /dev/zero or a FIFO;
- **signals**: SIGINT, SIGTERM and a second SIGINT during a short ``run``, SIGINT during a
  short sweep, and study reruns into a finished sweep folder;
- **serve traffic**: hostile values typed into several fields of one live ``serve``, and
  malformed websocket messages, while a second client keeps asking for the page.

Each case is classified from outside: ``clean refusal`` (exit 2, one error line naming the
file and the key), ``accepted`` (exit 0), ``interrupted`` (exit 130 for a signal case), or a
failure: ``hang`` (over the case's time limit), ``traceback`` (the word Traceback, or an exit
other than 0/2/130), ``data loss`` (a file planted before the case not byte for byte as
before), ``wrong-accepted`` (exit 0 where the oracle says the input must be refused),
``wrong-refused`` (a fair input refused), ``unclear refusal`` (exit 2 without one line naming
file and key) and ``half-written`` (a refusal that left files).  The oracle (what must be
refused) is written here from the physics and the issue's rules (a mass is positive, a
damping is not negative, a boolean is no number, a quantity is a finite float, ...), never by
calling combviz's validation.

Cost: the values x keys, files and most output cases run ``combviz.cli.main`` in this process
(conftest's ``run_main``; validation fails before anything is simulated); the work-size,
FIFO, signal and study-folder cases run ``combviz`` as a child each; the serve cases share one
child running ``serve``.  The totals are printed at the end of the run (conftest's
``pytest_terminal_summary``: one line, "hostile campaign: N cases ...").

PENDING: the cases that fail on this branch because another part of issue 25 is fixing them
(marked xfail(strict=True): each XPASSes, and fails the run, once the fix is merged; delete
its entry then).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import tomli_w
from conftest import tree_snapshot as snapshot

REPO = Path(__file__).resolve().parents[1]
DESIGNS = REPO / "assets" / "designs"

PENDING: dict[str, str] = {
    # every entry of the branches' time was fixed by the merge of issue 25's parts (each
    # XPASSed); a case that fails for a defect being fixed elsewhere goes here again
}

# every case of this module runs on one xdist worker (the serve child and the finished sweep
# are shared, module-scoped), in the order generated
pytestmark = pytest.mark.xdist_group("tests/test_campaign.py")

THESIS = "four years of work\n"
IN_PROCESS_LIMIT_S = 10.0  # a check that refuses takes ~0.02 s; anything past 10 s is a hang
CHILD_LIMIT_S = 30.0  # a child: ~2 s of imports, then the case
SIZED_LIMIT_S = 10.0  # the issue: "refuse ... in under a second" (children: imports included)


# ====================================================================== classification

FAILURES = ("hang", "traceback", "data loss", "wrong-accepted", "wrong-refused",
            "unclear refusal", "half-written")
GOOD = ("clean refusal", "accepted", "interrupted")


@dataclass
class Outcome:
    rc: int | None
    out: str
    err: str
    seconds: float
    hung: bool = False


@dataclass
class Case:
    id: str
    family: str
    must: str  # "refuse" | "accept" | "either" | "interrupt"
    names: tuple[str, ...] = ()  # each must appear in a refusal's line ("a|b": a or b)
    run: Callable | None = None  # (case, ws, run_main) -> Outcome; ws is prepared
    setup: Callable | None = None  # (ws) -> None, before the snapshot
    protected: Callable | None = None  # (before) -> paths that must not change (default: all)
    after: Callable | None = None  # (ws, outcome) -> str | None: a failure class, case-specific
    not_says: tuple[str, ...] = ("unknown key", "does not exist in the design", "did you mean")
    meta: dict = field(default_factory=dict)  # values x keys: the key, the value's label


def classify(case: Case, o: Outcome, before: dict, after: dict) -> tuple[str, str]:
    """The class of what happened, and why (for the failure message)."""
    text = o.out + o.err
    if o.hung:
        return "hang", f"no exit in {o.seconds:.1f} s: {o.err[-1500:]}"
    if "Traceback" in text or o.rc not in (0, 2, 130):
        return "traceback", f"exit {o.rc}: {o.err[-1500:]}"
    prot = case.protected(before) if case.protected else list(before)
    lost = [p for p in prot if after.get(p) != before.get(p)]
    if lost:
        return "data loss", f"changed or gone: {lost[:8]}"
    if case.after is not None:
        why = case.after(o)
        if why:
            return why.split(":", 1)[0], why
    if o.rc == 130:
        if case.must == "interrupt":
            return "interrupted", ""
        return "traceback", f"exit 130 without a signal: {o.err[-500:]}"
    if case.must == "interrupt":
        return "traceback", f"exit {o.rc}, expected 130 (interrupted): {o.err[-500:]}"
    if o.rc == 0:
        if case.must == "refuse":
            return "wrong-accepted", f"exit 0: {o.out[-300:]}"
        return "accepted", ""
    # exit 2
    if case.must == "accept":
        return "wrong-refused", o.err[-500:]
    lines = [ln for ln in o.err.splitlines() if "error" in ln.lower()]
    if len(lines) != 1 or not lines[0].startswith("combviz: error: "):
        return "unclear refusal", f"not one error line: {o.err[-800:]}"
    missing = [n for n in case.names if not any(alt in lines[0] for alt in n.split("|"))]
    wrong = [s for s in case.not_says if s in lines[0]]
    if missing or wrong:
        return "unclear refusal", f"names {missing} missing / says {wrong}: {lines[0][:600]}"
    new = sorted(set(after) - set(before))
    if new:
        return "half-written", f"a refusal left {new[:8]}"
    return "clean refusal", ""


# ====================================================================== workspace


def plant(ws: Path) -> None:
    """What must survive every case: a user's files and an earlier run of combviz's."""
    (ws / "thesis.txt").write_text(THESIS)
    (ws / "mine").mkdir()
    (ws / "mine" / "notes.md").write_text("my notes\n")
    (ws / "runs" / "earlier").mkdir(parents=True)
    (ws / "runs" / "earlier" / "summary.json").write_text('{"steps": 1}\n')


class Hang(BaseException):
    """Raised by the case's timer (a BaseException: main() turns an Exception into exit 3)."""


@contextlib.contextmanager
def time_limit(seconds: float):
    """SIGALRM raises Hang in this (the main) thread after ``seconds``; a hang inside C that
    never returns to Python is ended by faulthandler (the process exits: a failure, never a
    frozen suite)."""
    import faulthandler

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_alarm(signum, frame):
        raise Hang

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    faulthandler.dump_traceback_later(seconds + 60, exit=True)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
        faulthandler.cancel_dump_traceback_later()


def in_process(args: list[str], limit_s: float = IN_PROCESS_LIMIT_S):
    """A runner: ``combviz ARGS`` through main() in this process, in the workspace."""

    def run(case: Case, ws: Path, run_main) -> Outcome:
        argv = [a.format(ws=ws) for a in args]
        t0 = time.monotonic()
        try:
            with time_limit(limit_s):
                r = run_main(argv, ws)
        except Hang:
            os.chdir(REPO)
            return Outcome(None, "", "", time.monotonic() - t0, hung=True)
        return Outcome(r.returncode, r.stdout, r.stderr, time.monotonic() - t0)

    return run


def child_env() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO),
                                                         os.environ.get("PYTHONPATH", "")]),
            "PYTHONUNBUFFERED": "1"}


def _limit_memory():  # a child may not take the machine's memory (a /dev/zero read)
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def as_child(args: list[str], limit_s: float = CHILD_LIMIT_S):
    """A runner: ``python -m combviz.cli ARGS`` as a child (its own process group, at most
    3 GB of address space), killed with its group after ``limit_s``."""

    def run(case: Case, ws: Path, run_main) -> Outcome:
        argv = [a.format(ws=ws) for a in args]
        t0 = time.monotonic()
        p = subprocess.Popen([sys.executable, "-m", "combviz.cli", *argv], cwd=ws,
                             env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True, start_new_session=True, preexec_fn=_limit_memory)
        try:
            out, err = p.communicate(timeout=limit_s)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            out, err = p.communicate()
            return Outcome(None, out, err, time.monotonic() - t0, hung=True)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)  # a worker it left behind
        return Outcome(p.returncode, out, err, time.monotonic() - t0)

    return run


# ====================================================================== values x keys
# The oracle, from the physics: what each key is, by its name.

TEXT_KEYS = {"name", "description", "note", "output_dir"}  # free text, a path
COUNT_KEYS = {"count", "cans", "fingers", "segments", "sub_contacts", "can_position",
              "steady_block_cycles"}
SIGN_RULES = [  # first match: "positive" (> 0), "nonneg" (>= 0); else "signed"
    (r"slot_width_m$", "nonneg"),  # the slot between fingers may close
    (r"^loads\..*frequency_hz$", "nonneg"),  # a load's harmonic: 0 Hz is a constant (ge=0)
    (r"(^|\.)mass_kg$", "positive"),
    (r"inertia_kg_m2\.(xx|yy|zz)$", "positive"),  # principal moments
    (r"inertia_kg_m2\.", "signed"),  # products of inertia
    (r"(diameter|length|thickness|height|width|radius|spacing|overlap|size|limit)_m$",
     "positive"),  # sizes of parts, wear limits
    (r"youngs_modulus_pa$", "positive"),
    (r"(stiffness|k[yz])_n_per_m$", "positive"),  # a support or a contact that holds
    (r"(^|\.)stiffness$", "nonneg"),  # a joint's spring: 0 is a free joint
    (r"(^|\.)([a-z_]*_)?temperature_k$", "positive"),  # absolute temperatures
    (r"(^|\.)(dt_s|duration_s|frequency_hz|a1_m2|service_hours|sample_rate_hz|cycle_s|"
     r"steady_window_s|max_penetration_m|max_speed_m_s|steady_tolerance|stop_tolerance)$",
     "positive"),
    (r"damping(_n_s_per_m|_ratio)?$|c[yz]_n_s_per_m$", "nonneg"),
    (r"(^|\.)(mu|k_wear|k_default|preload_n|peak_to_peak|amplitude|lateral_breakaway_n|"
     r"breakaway_torque_n_m|exit_mach|com_fraction|ramp_s|gravity_m_s2)$", "nonneg"),
]
SUFFIX_UNITS = [("_n_s_per_m", "N*s/m"), ("_n_per_m", "N/m"), ("_kg_m2", "kg*m**2"),
                ("_n_m", "N*m"), ("_m_s2", "m/s**2"), ("_m_s", "m/s"), ("_m2", "m**2"),
                ("_kg", "kg"), ("_pa", "Pa"), ("_hz", "Hz"), ("_rad", "rad"), ("_k", "K"),
                ("_n", "N"), ("_m", "m"), ("_s", "s"), ("_hours", "h")]
QUANTITY = re.compile(r"^\s*[-+]?(\d|\.\d)")


def _last(key: str) -> str:
    return next(p for p in reversed(key.split(".")) if not p.isdigit())


def kind_of(key: str, value) -> str:
    last = _last(key)
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, str) and not QUANTITY.match(value):
        return "text" if last in TEXT_KEYS else "name"
    if last in COUNT_KEYS:
        return "count"
    if re.search(r"(axis|direction)\.\d+$", key):
        return "axis"  # the one non-zero component of a direction
    for pattern, kind in SIGN_RULES:
        if re.search(pattern, key):
            return kind
    return "signed"


def unit_of(key: str, value) -> str:
    last = _last(key)
    if isinstance(value, str) and QUANTITY.match(value):
        parts = value.split(None, 1)
        return parts[1] if len(parts) == 2 else ""
    if "inertia_kg_m2" in key.split("."):
        return "kg*m**2"
    named = {"stiffness": "N/m", "damping": "N*s/m", "static": "N", "amplitude": "N",
             "peak_to_peak": "Pa"}
    if last in named:
        return named[last]
    return next((u for suf, u in SUFFIX_UNITS if last.endswith(suf)), "")


# (label, TOML text of the value; {u} is " unit" or "")
VALUES = [
    ("nan", "nan"), ("inf", "inf"), ("-inf", "-inf"), ("1e309", "1e309"),
    ("neg-zero", "-0.0"), ("negative", "-1.0"), ("exp-tiny", '"1e-99999{u}"'),
    ("true", "true"), ("one", "1"), ("fraction", "1.5"),
    ("empty", '""'), ("blank", '"   "'), ("wrong-unit", "{wrong}"),
    ("pow-tower", '"9**9**9{u}"'), ("pow-unit", '"1{u1}**9**9**9"'),
    ("pow-400", '"10**400{u}"'), ("int-400", "1" + "0" * 400), ("int-5000", "9" * 5000),
    ("exp-huge", '"1e99999{u}"'), ("unicode", '"\u221e{u}"'), ("fullwidth", '"\uff11\uff10{u}"'),
    ("long", '"' + "9" * 200_000 + '"'), ("long-unit", '"1 ' + "m*" * 3000 + 'm"'),
    ("nul", '"1\\u0000{u}"'), ("table", "{ value = 1.0 }"), ("array", "[1.0, 2.0]"),
    ("date", "1979-05-27T07:32:00Z"),
]
LABELS = [v[0] for v in VALUES]
STRINGS = {"exp-tiny", "empty", "blank", "wrong-unit", "pow-tower", "pow-unit", "pow-400",
           "exp-huge", "unicode", "fullwidth", "long", "long-unit", "nul"}


def oracle(kind: str, label: str, key: str, value=None) -> str | None:
    """What a value must give at a key of this kind: "refuse", "either" (both are fair), or
    None (the value is no case for the kind)."""
    if kind == "bool":
        if label == "true":
            return None  # a boolean is this key's value
        if label in ("one", "neg-zero"):
            return "either"  # 1 and 0 may be read as true and false
        return "refuse"  # any other number, a string, a table is no boolean
    if kind in ("name", "text"):
        if label in ("one", "fraction", "exp-tiny", "pow-unit", "pow-400", "exp-huge",
                     "fullwidth", "nul", "blank"):
            return None  # the same as another value of the list for a string key
        if label in STRINGS:
            return "either" if kind == "text" else "refuse"  # free text / a name
        return "refuse"  # a number, a boolean, a table, a date is no string
    # numbers
    if label in ("one", "fraction"):
        return "refuse" if (kind == "count" and label == "fraction") else None
    if label == "fullwidth":
        return "either"  # "１０ kg" may be read as 10 kg or refused; never a traceback
    zero = {"positive": "refuse", "count": "refuse", "axis": "refuse"}  # 0 for these
    if label == "exp-tiny" and unit_of(key, value) in ("degC", "degF"):
        return "either"  # 0 degC is a temperature (273.15 K)
    if label in ("neg-zero", "exp-tiny"):
        return zero.get(kind, "either")
    if label == "negative":
        return "refuse" if kind in ("positive", "nonneg", "count") else "either"
    return "refuse"


def literal(label: str, text: str, key: str, value) -> str:
    unit = unit_of(key, value)
    u = f" {unit}" if unit else ""
    wrong = '"1 kg"' if unit in ("s", "h") else '"1 s"'
    return text.replace("{u1}", u or " m").replace("{u}", u).replace("{wrong}", wrong)


def leaves(raw: dict, pre: str = ""):
    """(key path, value) of every scalar of a design: one element of an array of numbers (its
    first non-zero, else its first), each key of an array of tables' first table."""
    for k, v in raw.items():
        p = f"{pre}.{k}" if pre else k
        if isinstance(v, dict):
            yield from leaves(v, p)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            yield from leaves(v[0], f"{p}.0")
        elif isinstance(v, list):
            i = next((i for i, x in enumerate(v) if x), 0)
            yield f"{p}.{i}", v[i]
        else:
            yield p, v


def design_keys(name: str) -> list[tuple[str, object]]:
    raw = tomllib.loads((DESIGNS / f"{name}.toml").read_text())
    out = []
    seen_accel = False
    for key, value in leaves(raw):
        if key == "template":
            continue  # which template: a file of another kind, not a value
        if key.startswith("accelerometers."):  # twelve alike: the first one stands for all
            if seen_accel and not key.startswith("accelerometers.liner_head_x."):
                continue
            seen_accel = True
        out.append((key, value))
    return out


SESSION_KEYS = [  # a session's own keys (top level, and its [run] table), the oscillator's
    ("name", "osc"), ("description", "a session"), ("design", "oscillator"),
    ("output_dir", "runs"),
    ("run.duration_s", 0.1), ("run.dt_s", 1e-4), ("run.steady_window_s", 0.05),
    ("run.ramp_s", 0.01), ("run.cycle_s", 0.05), ("run.steady_tolerance", 0.02),
    ("run.stop_when_steady", False), ("run.steady_block_cycles", 8),
    ("run.stop_tolerance", 0.005), ("run.sample_rate_hz", 200.0),
    ("run.service_hours", 8000.0), ("run.max_penetration_m", 1e-3),
    ("run.max_speed_m_s", 10.0),
]


def _put(raw: dict, key: str, value) -> None:
    parts = key.split(".")
    node = raw
    for p in parts[:-1]:
        node = node[int(p)] if p.isdigit() else node[p]
    if parts[-1].isdigit():
        node[int(parts[-1])] = value
    else:
        node[parts[-1]] = value


PLACE = "@@HOSTILE@@"


def _writer(kind: str, design: str, key: str, lit: str) -> Callable[[Path], None]:
    """What the case writes: s.toml overriding ``key`` (kind "override"), d.toml with the
    value in place (kind "design"), or s.toml with the session key set (kind "session")."""

    def write(ws: Path) -> None:
        if kind == "override":
            (ws / "s.toml").write_text(f'name = "c"\ndesign = "{design}"\n[overrides]\n'
                                       f'"{key}" = {lit}\n', encoding="utf-8")
        elif kind == "design":
            raw = tomllib.loads((DESIGNS / f"{design}.toml").read_text())
            _put(raw, key, PLACE)
            (ws / "d.toml").write_text(tomli_w.dumps(raw).replace(f'"{PLACE}"', lit, 1),
                                       encoding="utf-8")
        else:
            data = {"name": "c", "design": "oscillator",
                    "run": {"duration_s": 0.1, "steady_window_s": 0.05}}
            _put(data, key, PLACE)
            (ws / "s.toml").write_text(tomli_w.dumps(data).replace(f'"{PLACE}"', lit, 1),
                                       encoding="utf-8")

    return write


# how many values each key gets: all of them for the oscillator's overrides and a session's
# keys; the MS9E's 160 keys take the must-refuse values in turn (each value reaches ~1/3 of its
# keys), so every key and every value is covered at a third of the cost
MS9E_PER_KEY = 2
OSC_PER_KEY = 12
SESSION_PER_KEY = 8
OSC_DESIGN_VALUES = ("nan", "neg-zero", "negative", "true", "pow-tower", "date")


def _in_turn(i: int, key: str, value, n: int, musts: tuple[str, ...]) -> list[tuple[str, str]]:
    """``n`` of the values whose oracle is in ``musts`` for the i-th key, taken in turn (key
    i starts where key i-1 stopped), so every value meets keys of every kind."""
    k = kind_of(key, value)
    pool = [(lb, t) for lb, t in VALUES if oracle(k, lb, key, value) in musts]
    if len(pool) <= n:
        return pool
    return [pool[(i * n + j) % len(pool)] for j in range(n)]


def value_cases() -> list[Case]:
    cases = []

    def add(kind: str, design: str, key: str, value, label: str, text: str) -> None:
        k = kind_of(key, value)
        must = oracle(k, label, key, value)
        if must is None:
            return
        lit = literal(label, text, key, value)
        if kind == "override":
            names = ("s.toml", f'overrides."{key}"|overrides.{key}')
        elif kind == "design":
            names = ("d.toml", _last(key))
        else:
            names = ("s.toml", key)
        if label == "int-5000":  # past int()'s 4300 digits: the TOML reader's own refusal
            names = (names[0], "digits")
        cases.append(Case(f"{kind}-{design}-{key}-{label}", f"values:{kind}-{design}", must,
                          names, run=in_process(["check", "s.toml" if kind != "design"
                                                 else "d.toml"]),
                          setup=_writer(kind, design, key, lit),
                          meta={"key": key, "label": label, "kind": k}))

    for i, (key, value) in enumerate(design_keys("oscillator")):
        for label, text in _in_turn(i, key, value, OSC_PER_KEY, ("either", "refuse")):
            add("override", "oscillator", key, value, label, text)
        for label, text in VALUES:
            if label in OSC_DESIGN_VALUES:
                add("design", "oscillator", key, value, label, text)
    for i, (key, value) in enumerate(SESSION_KEYS):
        for label, text in _in_turn(i, key, value, SESSION_PER_KEY, ("either", "refuse")):
            add("session", "oscillator", key, value, label, text)
    for i, (key, value) in enumerate(design_keys("ms9e")):
        # an accepted MS9E value settles the combustor (seconds): only must-refuse values
        for label, text in _in_turn(i, key, value, MS9E_PER_KEY, ("refuse",)):
            add("override", "ms9e", key, value, label, text)
    return cases


# ====================================================================== files

OSC_SESSION = ('name = "osc"\ndesign = "oscillator"\n[run]\nduration_s = 0.1\nramp_s = 0.01\n'
               'steady_window_s = 0.05\n')


def _files(**named) -> Callable[[Path], None]:
    """A setup writing files (str: text, bytes: bytes, callable(path): made by it)."""

    def setup(ws: Path) -> None:
        for name, what in named.items():
            p = ws / name.replace("__", "/")
            p.parent.mkdir(parents=True, exist_ok=True)
            if callable(what):
                what(p)
            elif isinstance(what, bytes):
                p.write_bytes(what)
            else:
                p.write_text(what, encoding="utf-8")

    return setup


def _sparse(size: int):
    def make(p: Path) -> None:
        with open(p, "wb") as fh:
            fh.truncate(size)
    return make


def _link(target: str):
    def make(p: Path) -> None:
        p.symlink_to(target)
    return make


def _fifo(p: Path) -> None:
    os.mkfifo(p)


def _unreadable(p: Path) -> None:
    p.write_text(OSC_SESSION)
    p.chmod(0)


def _folder(p: Path) -> None:
    p.mkdir()


def _nested(depth: int) -> str:
    return 'design = "oscillator"\na = ' + "[" * depth + "]" * depth + "\n"


# the files a case can be given, each with what it must give (the checked file, a session's
# design, its overrides_from, a study's session: all are TOML files)
FILE_KINDS = [
    ("missing", None, "refuse"),
    ("folder", _folder, "refuse"),
    ("empty", "", "refuse"),
    ("not-utf8", b'design = "\xff\xfe"\n', "refuse"),
    ("binary", bytes(range(256)) * 4, "refuse"),
    ("bom", "\ufeff" + OSC_SESSION, "either"),
    ("huge", _sparse(17 * 10**6), "refuse"),
    ("nested-2000", _nested(2000), "refuse"),
    ("nested-40", _nested(40), "refuse"),
    ("dangling-link", _link("nowhere.toml"), "refuse"),
    ("loop-link", _link("x.toml"), "refuse"),  # x.toml -> x.toml
    ("dev-null-link", _link("/dev/null"), "refuse"),
    ("dev-zero-link", _link("/dev/zero"), "refuse"),
    ("good-link", _link("good.toml"), "accept"),
    ("unreadable", _unreadable, "either" if os.geteuid() == 0 else "refuse"),
]


def file_cases() -> list[Case]:
    cases = []
    for label, make, must in FILE_KINDS:
        files = {"good.toml": OSC_SESSION}
        if make is not None:
            files["x.toml"] = make
        # the checked file itself
        cases.append(Case(f"file-check-{label}", "files:check", must, ("x.toml",),
                          run=in_process(["check", "x.toml"]), setup=_files(**files),
                          not_says=()))
        if label in ("good-link", "bom"):
            continue
        # a session's design
        cases.append(Case(f"file-design-{label}", "files:design", must, ("x.toml",),
                          run=in_process(["check", "s.toml"]), not_says=(),
                          setup=_files(**files, **{"s.toml": 'design = "x.toml"\n'})))
        # a session's overrides_from
        cases.append(Case(f"file-overrides-from-{label}", "files:overrides_from", must,
                          ("x.toml",), run=in_process(["check", "s.toml"]), not_says=(),
                          setup=_files(**files, **{"s.toml": 'design = "oscillator"\n'
                                                   'overrides_from = ["x.toml"]\n'})))
    # a study's session (refused before any cluster starts)
    for label in ("missing", "folder", "not-utf8", "nested-2000", "dev-zero-link"):
        make = dict((k, m) for k, m, _ in FILE_KINDS)[label]
        files = {"st.toml": _study_text(session="x.toml")}
        if make is not None:
            files["x.toml"] = make
        cases.append(Case(f"file-study-session-{label}", "files:study", "refuse",
                          ("x.toml",), run=in_process(["sweep", "st.toml", "--quiet"]),
                          setup=_files(**files), not_says=()))
    # the checked path: too long for the file system, a device, /proc
    for label, path in (("name-too-long", "a" * 5000 + ".toml"), ("dev-zero", "/dev/zero"),
                        ("proc", "/proc/self/status"), ("dir-slash", "mine/")):
        cases.append(Case(f"file-check-{label}", "files:check", "refuse",
                          (path.rstrip("/")[:40],), run=in_process(["check", path]), not_says=()))
    # a load's CSV (read when `check` builds the world)
    csv = 'name = "c"\ndesign = "oscillator"\n[overrides]\n"loads.drive.csv" = { file = "l.csv" }\n'
    for label, make, must in [
        ("missing", None, "refuse"),
        ("folder", _folder, "refuse"),
        ("not-utf8", b"t,v\n0,1\n\xff\xfe,2\n", "refuse"),
        ("nan", "t,v\n0,1\n0.1,nan\n0.2,1\n", "refuse"),
        ("inf", "t,v\n0,1\n0.1,1e309\n0.2,1\n", "refuse"),
        ("time-back", "t,v\n0,1\n0.2,1\n0.1,1\n", "refuse"),
        ("one-row", "t,v\n0,1\n", "refuse"),
        ("empty", "", "refuse"),
        ("huge-sparse", _sparse(101 * 10**6), "refuse"),
        ("good", "t,v\n0,0\n0.05,1\n0.1,0\n", "accept"),
    ]:
        files = {"s.toml": csv}
        if make is not None:
            files["l.csv"] = make
        cases.append(Case(f"csv-{label}", "files:csv", must, ("l.csv",),
                          run=in_process(["check", "s.toml"]), setup=_files(**files),
                          not_says=("unknown key",)))
    return cases


# ====================================================================== work sizes (children)


def _study_text(session: str = "osc.toml", **kw) -> str:
    data = {"name": "st", "session": session, "run": {"duration_s": 0.1},
            "parameters": {"joints.rail.stiffness": {"levels": [5000.0, 10000.0],
                                                     "unit": "N/m"}}}
    data.update(kw)
    return tomli_w.dumps(data)


def _bodies_design(n: int) -> str:
    lines = ['name = "many"\n[run]\nduration_s = 0.01\ndt_s = 1e-4\n']
    for i in range(n):
        lines.append(f"[bodies.b{i}]\nmass_kg = 1.0\ncom_m = [{i * 0.01}, 0.0, 0.0]\n"
                     "inertia_kg_m2 = { xx = 1e-3, yy = 1e-3, zz = 1e-3 }\n")
    return "".join(lines)


def sized_cases() -> list[Case]:
    grid_params = {"parameters": {"joints.rail.stiffness": {  # 7 x 10 levels: 10^7 points
        "min": 5000.0, "max": 10000.0, "n_levels": 10, "unit": "N/m"}}}
    for name in ("joints.rail.damping", "bodies.block.mass_kg", "loads.drive.static",
                 "bodies.block.inertia_kg_m2.xx", "bodies.block.inertia_kg_m2.yy",
                 "bodies.block.inertia_kg_m2.zz"):
        grid_params["parameters"][name] = {"min": 1.0, "max": 2.0, "n_levels": 10}
    levels = {"parameters": {"joints.rail.stiffness": {
        "levels": [5000.0 + i * 0.001 for i in range(10**6)], "unit": "N/m"}}}
    csv = 'name = "c"\ndesign = "oscillator"\n[overrides]\n"loads.drive.csv" = { file = "l.csv" }\n'
    return [
        Case("size-grid-1e7-points", "sizes", "refuse", ("st.toml", "point"),
             run=as_child(["sweep", "st.toml", "--quiet", "--workers", "1"], SIZED_LIMIT_S),
             setup=_files(**{"osc.toml": OSC_SESSION, "st.toml": _study_text(**grid_params)}),
             not_says=()),
        # 10^6 levels make a 14 MB study file: refused for its size before it is parsed
        Case("size-levels-1e6", "sizes", "refuse", ("st.toml", "point|too large"),
             run=as_child(["sweep", "st.toml", "--quiet", "--workers", "1"], SIZED_LIMIT_S),
             setup=_files(**{"osc.toml": OSC_SESSION, "st.toml": _study_text(**levels)}),
             not_says=()),
        Case("size-mc-n-1e6", "sizes", "refuse", ("st.toml", "n"),
             run=in_process(["sweep", "st.toml", "--quiet"]),
             setup=_files(**{"osc.toml": OSC_SESSION, "st.toml": _study_text(
                 design="mc", n=10**6, parameters={"joints.rail.stiffness": {
                     "distribution": "uniform", "min": 5000.0, "max": 10000.0,
                     "unit": "N/m"}})}), not_says=()),
        # 10^5 bodies make an 11 MB design file: refused for its size before it is parsed;
        # 2,000 bodies (a 0.2 MB file) are counted and refused for their number
        Case("size-bodies-1e5", "sizes", "refuse", ("d.toml", "bodies|too large"),
             run=as_child(["check", "d.toml"], SIZED_LIMIT_S),
             setup=_files(**{"d.toml": _bodies_design(10**5)}), not_says=()),
        Case("size-bodies-2e3", "sizes", "refuse", ("d.toml", "2,000 bodies"),
             run=in_process(["check", "d.toml"]),
             setup=_files(**{"d.toml": _bodies_design(2000)}), not_says=()),
        Case("size-csv-dev-zero", "sizes", "refuse", ("/dev/zero",),
             run=as_child(["check", "s.toml"], SIZED_LIMIT_S),
             setup=_files(**{"s.toml": csv.replace("l.csv", "/dev/zero")}), not_says=()),
        Case("size-csv-fifo", "sizes", "refuse", ("l.csv",),
             run=as_child(["check", "s.toml"], SIZED_LIMIT_S),
             setup=_files(**{"s.toml": csv, "l.csv": _fifo}), not_says=()),
        Case("file-check-fifo", "files:check", "refuse", ("x.toml",),
             run=as_child(["check", "x.toml"], SIZED_LIMIT_S),
             setup=_files(**{"x.toml": _fifo}), not_says=()),
        Case("file-overrides-from-fifo", "files:overrides_from", "refuse", ("x.toml",),
             run=as_child(["check", "s.toml"], SIZED_LIMIT_S),
             setup=_files(**{"x.toml": _fifo, "s.toml": 'design = "oscillator"\n'
                                                        'overrides_from = ["x.toml"]\n'}),
             not_says=()),
    ]


# ====================================================================== output targets


def _run_args(session: str, *more: str) -> list[str]:
    return ["run", session, "--no-record", "--quiet", "--allow-invalid", *more]


def _only_user_files(before: dict) -> list[str]:
    """The planted user files (and what a case planted beside them), not combviz's own."""
    return [p for p in before if p.startswith(("thesis.txt", "mine", "runs/earlier", "u/",
                                               "outside"))]


def _first_run(session: str, *more: str, then=None):
    """A setup: run once (in this process: main()), then ``then(ws)``."""

    def setup(ws: Path) -> None:
        from combviz.cli import main

        old = Path.cwd()
        os.chdir(ws)
        try:
            with open(os.devnull, "w") as null, contextlib.redirect_stdout(null), \
                    contextlib.redirect_stderr(null):
                rc = main(_run_args(session, *more))
        finally:
            os.chdir(old)
        assert rc == 0, f"the first run of the case exited {rc}"
        if then is not None:
            then(ws)

    return setup


def _user_adds(folder: str):
    def add(ws: Path) -> None:
        (ws / folder / "notes.md").write_text("my notes on this run\n")
        (ws / folder / "mine").mkdir()
        (ws / folder / "mine" / "plot.py").write_text("print('mine')\n")
    return add


def _debris_lookalikes(ws: Path) -> None:
    """A user's folder ``u`` holding things named like combviz's debris, none written by it."""
    u = ws / "u"
    u.mkdir(exist_ok=True)
    (u / ".r.old-999999").mkdir()  # no "r" beside it: combviz moved such a folder back
    (u / ".r.old-999999" / "thesis.txt").write_text(THESIS)
    (u / ".r.partial-999999-abcd").mkdir()
    (u / ".r.partial-999999-abcd" / "draft.md").write_text("draft\n")
    (u / ".x.recording-999999.rrd").write_text("not a recording\n")
    (u / ".x.partial-999999-ffff").mkdir()
    (u / ".x.partial-999999-ffff" / ".combviz-run").write_text("mine, not json\n")
    (u / ".e.partial-999999-abcd").mkdir()  # an empty folder of the user's
    (u / ".e.recording-999999.rrd").write_bytes(b"")  # an empty file of the user's
    # a copy of a run folder the user keeps under this name (combviz's marker inside, no "o"
    # beside it): the user's, in a folder that is not combviz's output
    (u / ".o.old-999999").mkdir()
    (u / ".o.old-999999" / ".combviz-run").write_text(json.dumps(
        {"combviz": "0", "kind": "run", "host": __import__("socket").gethostname()}))
    (u / ".o.old-999999" / "summary.json").write_text('{"steps": 1}\n')


def _outside(ws: Path) -> None:
    (ws / "outside").mkdir(exist_ok=True)
    (ws / "outside" / "keep.txt").write_text("outside the output\n")


def output_cases() -> list[Case]:
    osc = {"osc.toml": OSC_SESSION}
    two = lambda n1, n2, extra1="", extra2="": {  # noqa: E731
        "a.toml": OSC_SESSION.replace('name = "osc"', f'name = "{n1}"{extra1}'),
        "b.toml": OSC_SESSION.replace('name = "osc"', f'name = "{n2}"{extra2}')}
    return [
        Case("out-user-folder", "outputs", "refuse", ("--out", "mine"),
             run=in_process(_run_args("osc.toml", "--out", "mine")), setup=_files(**osc)),
        Case("out-link-to-user-folder", "outputs", "refuse", ("--out", "lnk"),
             run=in_process(_run_args("osc.toml", "--out", "lnk")),
             setup=_files(**osc, lnk=_link("mine"))),
        Case("out-link-to-file", "outputs", "refuse", ("--out", "lnk"),
             run=in_process(_run_args("osc.toml", "--out", "lnk")),
             setup=_files(**osc, lnk=_link("thesis.txt"))),
        Case("out-file", "outputs", "refuse", ("--out", "thesis.txt"),
             run=in_process(_run_args("osc.toml", "--out", "thesis.txt")), setup=_files(**osc)),
        Case("out-under-file", "outputs", "refuse", ("--out", "thesis.txt/x"),
             run=in_process(_run_args("osc.toml", "--out", "thesis.txt/x")),
             setup=_files(**osc)),
        Case("out-dangling-link-outside", "outputs", "refuse", ("--out", "lnk"),
             run=in_process(_run_args("osc.toml", "--out", "lnk")),
             setup=_files(**osc, lnk=_link("outside/new"))),
        Case("out-earlier-run-folder-of-another-kind", "outputs", "refuse", ("--out",),
             run=in_process(_run_args("osc.toml", "--out", "sw")),
             setup=_files(**osc, sw=_folder, **{"sw__.combviz-run": json.dumps(
                 {"combviz": "0", "kind": "sweep"})})),
        Case("out-empty-folder", "outputs", "accept", (),
             run=in_process(_run_args("osc.toml", "--out", "empty")),
             setup=_files(**osc, empty=_folder)),
        Case("out-new-nested", "outputs", "accept", (),
             run=in_process(_run_args("osc.toml", "--out", "new/deeper/r")), setup=_files(**osc)),
        Case("out-rerun-keeps-what-the-user-added", "outputs", "either", ("r",),
             run=in_process(_run_args("osc.toml", "--out", "r")),
             setup=lambda ws: (_files(**osc)(ws), _first_run("osc.toml", "--out", "r",
                                                               then=_user_adds("r"))(ws)),
             protected=lambda b: [p for p in b if p.startswith(("r/notes.md", "r/mine"))]
             + _only_user_files(b)),
        Case("out-slug-collision", "outputs", "refuse", ("name",),
             run=in_process(_run_args("b.toml")),
             setup=lambda ws: (_files(**two("my run", "my_run"))(ws),
                               _first_run("a.toml")(ws)),
             protected=lambda b: list(b)),
        Case("out-output-dir-is-read", "outputs", "either", (),
             run=in_process(_run_args("b.toml")),
             setup=lambda ws: (_files(**two("proj", "proj", '\noutput_dir = "A"',
                                            '\noutput_dir = "B"'))(ws),
                               _first_run("a.toml")(ws)),
             protected=lambda b: list(b)),
        Case("out-debris-lookalikes-beside-the-output", "outputs", "accept", (),
             run=in_process(_run_args("osc.toml", "--out", "u/fresh")),
             setup=lambda ws: (_files(**osc)(ws), _debris_lookalikes(ws))),
        Case("out-debris-lookalikes-and-a-rerun", "outputs", "accept", (),
             run=in_process(_run_args("osc.toml", "--out", "u/x")),
             setup=lambda ws: (_files(**osc)(ws), _first_run("osc.toml", "--out", "u/x")(ws),
                               _debris_lookalikes(ws)),
             protected=lambda b: [p for p in _only_user_files(b) if not p.startswith("u/x")]),
    ]


# ====================================================================== signals (children)


def _popen(ws: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "combviz.cli", *args], cwd=ws,
                            env=child_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def _read_until(stream, word: str, timeout: float = 60.0) -> str:
    buf = ""
    t_end = time.monotonic() + timeout
    while word not in buf and time.monotonic() < t_end:
        c = stream.read(1)
        if not c:
            break
        buf += c
    return buf


LONG_RUN = ('name = "long"\ndesign = "liner_tp_demo"\n[run]\nduration_s = 100.0\n'
            'ramp_s = 0.05\nsteady_window_s = 50.0\nsample_rate_hz = 200.0\n')


def signalled(args: list[str], wait_for: str, signals: list[tuple[float, int]],
              group: bool = False):
    """A runner: start ``combviz ARGS``, read stderr until ``wait_for``, then send each
    (delay, signal) in turn; the child must exit within CHILD_LIMIT_S of the first."""

    def run(case: Case, ws: Path, run_main) -> Outcome:
        t0 = time.monotonic()
        p = _popen(ws, *args)
        head = ""
        try:
            head = _read_until(p.stderr, wait_for)
            for delay, sig in signals:
                time.sleep(delay)
                if p.poll() is None:
                    with contextlib.suppress(ProcessLookupError):  # ended meanwhile
                        (os.killpg if group else os.kill)(p.pid, sig)
            try:
                out, err = p.communicate(timeout=CHILD_LIMIT_S)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                out, err = p.communicate()
                return Outcome(None, out, head + err, time.monotonic() - t0, hung=True)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=30)
        return Outcome(p.returncode, out, head + err, time.monotonic() - t0)

    return run


def _kept(*paths: str):
    """A case check: the run's results are there after the interrupt."""

    def check(ws: Path):
        def after(o: Outcome) -> str | None:
            gone = [p for p in paths if not (ws / p).exists()]
            return f"data loss: no {gone} after the interrupt" if gone else None
        return after

    return check


# ====================================================================== study folders (children)

SWEEP4 = {"name": "sw", "session": "osc.toml", "run": {"duration_s": 0.05,
                                                       "steady_window_s": 0.02},
          "parameters": {"joints.rail.stiffness": {
              "levels": [5000.0, 6000.0, 7000.0, 8000.0], "unit": "N/m"}}}


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> Path:
    """A finished 4-point sweep of the oscillator (one child, one worker): what the study
    reruns start from (each case copies it)."""
    ws = tmp_path_factory.mktemp("sweep")
    (ws / "osc.toml").write_text(OSC_SESSION)
    (ws / "st.toml").write_text(tomli_w.dumps(SWEEP4))
    r = subprocess.run([sys.executable, "-m", "combviz.cli", "sweep", "st.toml", "--out", "sw",
                        "--quiet", "--workers", "1"], cwd=ws, env=child_env(),
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    lines = (ws / "sw" / "results.jsonl").read_text().splitlines()
    assert len(lines) == 4 and all(json.loads(ln) for ln in lines)
    return ws


_ORIGINAL: dict[Path, list[bytes]] = {}  # a study case's workspace: the sweep's good records


def _from_sweep(edit=None):
    def setup(ws: Path, sweep: Path) -> None:
        for name in ("osc.toml", "st.toml"):
            shutil.copy(sweep / name, ws / name)
        shutil.copytree(sweep / "sw", ws / "sw", symlinks=True)
        # the folder as the sweep of this workspace's st.toml would have left it: its marker
        # names its owner, the study file (a folder of another study file is refused)
        mark = json.loads((ws / "sw" / ".combviz-run").read_text())
        mark["session"] = {**mark["session"], "path": str((ws / "st.toml").resolve())}
        (ws / "sw" / ".combviz-run").write_text(json.dumps(mark) + "\n")
        _ORIGINAL[ws] = (ws / "sw" / "results.jsonl").read_bytes().splitlines()
        if edit is not None:
            edit(ws)
    return setup


GARBAGE = b"{not json at all"
NON_UTF8 = b"\xff\xfe garbage"


def _bad_line(bad: bytes):
    def edit(ws: Path) -> None:  # after the first of the 4 good records
        p = ws / "sw" / "results.jsonl"
        data = p.read_bytes().split(b"\n")
        p.write_bytes(b"\n".join(data[:1] + [bad] + data[1:]))
    return edit


def _results_link_outside(ws: Path) -> None:
    """results.jsonl a link to a file outside the folder, holding 3 of the 4 records (so that
    --resume has a point to run and a record to write)."""
    _outside(ws)
    p = ws / "sw" / "results.jsonl"
    (ws / "outside" / "results.jsonl").write_bytes(b"".join(
        ln + b"\n" for ln in p.read_bytes().splitlines()[:3]))
    p.unlink()
    p.symlink_to(ws / "outside" / "results.jsonl")


def _records_kept(bad: bytes):
    """A case check: the 4 good records of the finished sweep are all still in
    results.jsonl, as written, and the bad line is kept in a side file of the folder (the
    issue: quarantined, not thrown away)."""
    def check(ws: Path):
        def after(o: Outcome) -> str | None:
            p = ws / "sw" / "results.jsonl"
            now = set(p.read_bytes().splitlines()) if p.exists() else set()
            lost = [ln[:60] for ln in _ORIGINAL[ws] if ln not in now]
            if lost:
                return f"data loss: {len(lost)} of the 4 good records rewritten or gone"
            if o.rc == 0 and not any(bad in f.read_bytes() for f in (ws / "sw").rglob("*")
                                     if f.is_file() and f.name != "results.jsonl"):
                return f"data loss: the bad line {bad!r} was dropped, not quarantined"
            return None
        return after
    return check


def study_cases() -> list[Case]:
    sweep = ["sweep", "st.toml", "--out", "sw", "--quiet", "--workers", "1"]
    return [
        Case("study-rerun-into-a-finished-folder", "studies", "refuse", ("sw",),
             run=as_child(sweep), setup=_from_sweep(), not_says=(),
             protected=lambda b: [p for p in b if p.startswith("sw/results")]),
        Case("study-resume-with-a-garbage-line", "studies", "either", (),
             run=as_child([*sweep, "--resume"]), setup=_from_sweep(_bad_line(GARBAGE)),
             after=_records_kept(GARBAGE), protected=lambda b: []),
        Case("study-resume-with-a-non-utf8-line", "studies", "either", (),
             run=as_child([*sweep, "--resume"]), setup=_from_sweep(_bad_line(NON_UTF8)),
             after=_records_kept(NON_UTF8), protected=lambda b: []),
        Case("study-resume-results-link-outside", "studies", "either", (),
             run=as_child([*sweep, "--resume"]), setup=_from_sweep(_results_link_outside),
             protected=lambda b: [p for p in b if p.startswith("outside")]),
    ]


def signal_cases() -> list[Case]:
    long = {"long.toml": LONG_RUN}
    slow_sweep = dict(SWEEP4, name="slow", run={"duration_s": 400.0, "steady_window_s": 1.0})
    return [
        Case("signal-run-sigint", "signals", "interrupt", (),
             run=signalled(["run", "long.toml", "--out", "lo", "--no-record"], "simulating",
                           [(1.0, signal.SIGINT)], group=True),
             setup=_files(**long), after=_kept("lo/summary.json", "lo/timeseries.npz")),
        Case("signal-run-sigterm", "signals", "interrupt", (),
             run=signalled(["run", "long.toml", "--out", "lo", "--no-record"], "simulating",
                           [(1.0, signal.SIGTERM)]),
             setup=_files(**long), after=_kept("lo/summary.json", "lo/timeseries.npz")),
        Case("signal-run-second-sigint-while-writing", "signals", "interrupt", (),
             run=signalled(["run", "long.toml", "--out", "lo"], "simulating",
                           [(1.0, signal.SIGINT), (0.3, signal.SIGINT)], group=True),
             setup=_files(**long), after=_kept("lo/summary.json", "lo/timeseries.npz")),
        Case("signal-sweep-sigint-running", "signals", "interrupt", (),
             run=signalled(["sweep", "slow.toml", "--out", "sl", "--workers", "1"], "0/4",
                           [(1.0, signal.SIGINT)], group=True),
             setup=_files(**{"osc.toml": OSC_SESSION,
                             "slow.toml": tomli_w.dumps(slow_sweep)})),
    ]


# ====================================================================== serve (one child)

SERVE_FIELDS = ["stops.fore_aft_clearance_m[0]", "hula.preload_n", "hula.friction.mu",
                "operating_point.dynamic_pressure.harmonics[0].frequency_hz",
                "run.service_hours", "stops.x_m"]
# what a person (or a fuzzer) types; every one must be refused (each field's minimum is 0 or
# more, so "-1" is refused by the physics: no negative clearance, preload, mu, frequency,
# service time or stop station)
SERVE_VALUES = ["nan", "inf", "-inf", "1e309", "-1", "9**9**9", "1 mm**9**9**9", "10**400",
                "1" + "0" * 400, "true", "", "\u221e", "x" * 10_000, "1 s", "1 kg;import os",
                "{1}"]
WS_MESSAGES = [("ws-binary-garbage", b"\x00\xff\x13garbage"), ("ws-text-garbage", "{not json"),
               ("ws-msgpack-not-a-message", b"\x93\x01\x02\x03"),
               ("ws-msgpack-bad-type", b"\x81\xa4type\xa9NoSuchMsg"),
               ("ws-huge-frame", b"\x00" * 2_000_000)]

SERVE_SCRIPT = r"""
import asyncio, json, sys, threading, time, urllib.request
from pathlib import Path
from combviz.viewer.app import serve

fields, values, messages, session, sessions_dir, record_dir = json.loads(
    Path(sys.argv[1]).read_text())
app, sim = serve(Path(session), port=0, sessions_dir=sessions_dir, record_dir=record_dir,
                 block=False)
told, answers, failed, stop = [], [], [], threading.Event()
app._notify = lambda client, title, body, error=False: told.append(body)
queued, real_queue = [], app._queue
app._queue = lambda control, cmd: (queued.append(control.key), real_queue(control, cmd))

def second_client():
    while not stop.is_set():
        t0 = time.monotonic()
        try:
            with urllib.request.urlopen(app.url, timeout=30) as r:
                r.read()
            answers.append(time.monotonic() - t0)
        except Exception as exc:
            failed.append(repr(exc))
        time.sleep(0.05)

rows = {}
try:
    t_end = time.monotonic() + 150
    while not all(k in app._inputs for k in fields) and time.monotonic() < t_end:
        time.sleep(0.05)
    th = threading.Thread(target=second_client, daemon=True)
    th.start()
    for key in fields:
        h = app._inputs[key]
        label = app._controls[key].label
        good = h.value
        for text in values:
            n, q0 = len(told), len(queued)
            h.value = text
            with app._typed_lock:
                app._typed[key] = ("browser", text, time.monotonic() - 60.0, False)
            t0 = time.monotonic()
            while key in app._typed and time.monotonic() - t0 < 20:
                time.sleep(0.01)
            rows[f"{key}={text[:40]}"] = {
                "pending": key in app._typed, "seconds": time.monotonic() - t0,
                "told": told[n:], "label": label, "queued": len(queued) > q0,
                "restored": h.value == good, "shown": str(h.value)[:80]}
            h.value = good
    import viser
    import websockets.sync.client as wsc
    url = app.url.replace("http://", "ws://")
    proto = [f"viser-v{viser.__version__}"]  # the browser's: else the server hangs up at once
    for name, msg in messages:
        data = bytes.fromhex(msg[1]) if msg[0] == "b" else msg[1]
        print(f"@@case {name}", file=sys.stderr, flush=True)
        ok = True
        try:
            with wsc.connect(url, open_timeout=10, max_size=None, subprotocols=proto) as c:
                c.send(data)
                time.sleep(0.3)
        except Exception as exc:
            ok = repr(exc)
        rows[name] = {"sent": ok}
    print("@@case end", file=sys.stderr, flush=True)
    time.sleep(0.5)
    stop.set()
    th.join(35)
    print("RESULT " + json.dumps({"rows": rows, "answers": answers, "failed": failed}), flush=True)
finally:
    app.stop()
    sim.stop()
"""


@pytest.fixture(scope="module")
def live_serve(tmp_path_factory) -> dict:
    """One `serve` of a short MS9E session in a child: every hostile value typed into every
    field of SERVE_FIELDS (each rested as the server reads it), then the malformed websocket
    messages, while a second client asks for the page over and over."""
    from conftest import short_session

    tmp = tmp_path_factory.mktemp("serve")
    session = short_session(tmp)
    msgs = [(n, ["b", m.hex()] if isinstance(m, bytes) else ["s", m]) for n, m in WS_MESSAGES]
    (tmp / "in.json").write_text(json.dumps([SERVE_FIELDS, SERVE_VALUES, msgs, str(session),
                                             str(tmp / "s"), str(tmp / "rec")]))
    t0 = time.monotonic()
    try:
        r = subprocess.run([sys.executable, "-c", SERVE_SCRIPT, str(tmp / "in.json")],
                           cwd=REPO, env=child_env(), capture_output=True, text=True,
                           timeout=300)
    except subprocess.TimeoutExpired as exc:
        return {"hung": True, "seconds": time.monotonic() - t0, "err": str(exc.stderr)[-3000:]}
    line = next((ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")), None)
    res = json.loads(line[7:]) if line else {"rows": {}, "answers": [], "failed": []}
    # the server's terminal, cut at each websocket case
    parts = re.split(r"^@@case (\S+)$", r.stderr, flags=re.M)
    res["terminal"] = {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}
    res["terminal"]["(typing)"] = parts[0]
    res.update(rc=r.returncode, err=r.stderr[-3000:], seconds=time.monotonic() - t0)
    return res


def serve_cases() -> list[Case]:
    cases = []
    for key in SERVE_FIELDS:
        for text in SERVE_VALUES:
            cases.append(Case(f"serve-{key}={text[:20]!r}", "serve", "refuse",
                              (f"{key}={text[:40]}",)))
    for name, _ in WS_MESSAGES:
        cases.append(Case(f"serve-{name}", "serve", "refuse", (name,)))
    cases.append(Case("serve-second-client-answered-throughout", "serve", "accept",
                      ("second-client",)))
    return cases


def serve_outcome(case: Case, live: dict) -> Outcome:
    """A serve case's outcome as a command's would read (exit 2 + one line: refused with a
    toast naming the field and the field restored; exit 0: taken)."""
    if live.get("hung"):
        return Outcome(None, "", live.get("err", ""), live["seconds"], hung=True)
    what = case.names[0]
    if what == "second-client":
        slow = [a for a in live["answers"] if a >= 5.0]
        if live["failed"] or slow or len(live["answers"]) < 5:
            return Outcome(None, "", f"second client: {len(live['answers'])} answers, "
                           f"slow {slow[:5]}, failed {live['failed'][:3]}", 0.0, hung=True)
        return Outcome(0, "", "", max(live["answers"]))
    if what.startswith("ws-"):
        term = live["terminal"].get(what)
        if term is None:
            return Outcome(None, "", "never sent: " + live.get("err", "")[-800:], 0.0,
                           hung=True)
        if "Traceback" in term or "Exception" in term:
            return Outcome(1, "", term[-1500:], 0.0)
        if live["rows"].get(what, {}).get("sent") is not True:  # the message never arrived
            return Outcome(None, "", f"not delivered: {live['rows'].get(what)}", 0.0, hung=True)
        return Outcome(2, "", "combviz: error: " + what, 0.0)  # ignored, nothing printed
    row = live["rows"].get(what)
    if row is None:
        return Outcome(None, "", "not typed: " + live.get("err", "")[-800:], 0.0, hung=True)
    if row["pending"]:
        return Outcome(None, "", f"still pending after {row['seconds']:.1f} s", row["seconds"],
                       hung=True)
    if row["queued"] and not row["told"]:
        return Outcome(0, f"taken: shown {row['shown']!r}", "", row["seconds"])
    toast = " | ".join(row["told"])
    if len(row["told"]) == 1 and toast.startswith(row["label"] + ": ") and row["restored"]:
        return Outcome(2, "", f"combviz: error: {what} {toast}", row["seconds"])
    return Outcome(2, "", f"toast {row['told']!r}, restored {row['restored']}", row["seconds"])


# ====================================================================== the campaign

CASES = (value_cases() + file_cases() + sized_cases() + output_cases() + study_cases()
         + signal_cases() + serve_cases())
_IDS = [c.id for c in CASES]
assert len(set(_IDS)) == len(_IDS), [i for i in _IDS if _IDS.count(i) > 1][:5]
assert set(PENDING) <= set(_IDS), sorted(set(PENDING) - set(_IDS))


def _params():
    for c in CASES:
        marks = [pytest.mark.xfail(strict=True, reason=PENDING[c.id])] if c.id in PENDING else []
        yield pytest.param(c, id=c.id, marks=marks)


@pytest.mark.parametrize("case", list(_params()))
def test_case(case: Case, request, tmp_path, run_main):
    ws = tmp_path
    if case.family == "serve":
        o = serve_outcome(case, request.getfixturevalue("live_serve"))
        before = after = {}
    else:
        plant(ws)
        if case.family == "studies":
            case.setup(ws, request.getfixturevalue("finished_sweep"))
        elif case.setup is not None:
            case.setup(ws)
        before = snapshot(ws)
        o = case.run(case, ws, run_main)
        after = snapshot(ws)
    if case.after is not None and case.family != "serve":
        case = Case(**{**case.__dict__, "after": case.after(ws)})
    klass, why = classify(case, o, before, after)
    # the case's class, for the totals line (conftest.py; the report carries it to the
    # controlling process under xdist)
    request.node.user_properties.append(("campaign", json.dumps(
        {"id": case.id, "family": case.family, "class": klass, "why": why[:300],
         "seconds": round(o.seconds, 3), "pending": case.id in PENDING})))
    assert klass in GOOD, f"{case.id}: {klass}: {why}"


def test_the_generator_covers_every_key_and_value():
    """Every key of both designs and of a session meets hostile values, every value meets
    keys, and the oracle refuses what the issue says must be refused."""
    vals = [c for c in CASES if c.family.startswith("values:")]
    for design in ("oscillator", "ms9e"):
        keys = {k for k, _ in design_keys(design)}
        hit = {c.meta["key"] for c in vals if c.id.startswith(f"override-{design}-")}
        assert keys - hit == set(), (design, sorted(keys - hit)[:10])
    assert {k for k, _ in SESSION_KEYS} <= {c.meta["key"] for c in vals
                                           if c.family == "values:session-oscillator"}
    assert set(LABELS) - {c.meta["label"] for c in vals} == set()
    for design in ("oscillator", "ms9e"):  # each value meets keys of each design
        met = {c.meta["label"] for c in vals if c.id.startswith(f"override-{design}-")}
        assert len(met) >= len(LABELS) - 4, (design, set(LABELS) - met)
    assert oracle(kind_of("bodies.block.mass_kg", 1.0), "neg-zero", "") == "refuse"
    assert oracle(kind_of("joints.rail.damping", "10 N*s/m"), "negative", "") == "refuse"
    assert oracle(kind_of("loads.drive.static", 0.0), "negative", "") == "either"
    assert oracle(kind_of("loads.drive.static", 0.0), "true", "") == "refuse"
    assert oracle(kind_of("joints.rail.axis.0", 1.0), "neg-zero", "") == "refuse"
    assert oracle(kind_of("loads.drive.ramp", False), "empty", "") == "refuse"
    assert oracle(kind_of("hula.fingers", 44), "fraction", "") == "refuse"
    assert oracle(kind_of("liner.mass_kg", "44.8 lb"), "pow-tower", "") == "refuse"
    assert len(CASES) >= 700
    children = [c for c in CASES if c.run is not None
                and c.run.__qualname__.startswith(("as_child", "signalled"))]
    assert len(children) <= 16, len(children)  # children are few
