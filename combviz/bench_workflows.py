"""``combviz bench-workflows``: what an engineer waits for, on the MS9E baseline, warm (the
compiled kernels already in the cache: one untimed warm-up first):

- ``run_s``: ``combviz run SESSION --out TMP`` as a command (Python start-up, load and install,
  the run, the outputs with the recording and the report), wall time of the process, the
  session unchanged (the installed state and the report's figures come from their caches);
  median of 3.  ``run_changed_s``: the same with one design value changed each time (the aft
  mount's Kz, a value no run had before: the installed state is solved and every figure
  drawn), median of 3.  Each with the CPU time (user + system) of the process and its children.
- ``cans_s``: ``combviz cans SESSION --workers 2`` as a command (14 can positions on a local
  Dask cluster of 2 workers, its start-up included);
- ``live_change_s``: in the browser session's simulation thread (``combviz serve`` without the
  browser), from a change of a control (the aft mount's Kz) to the steady figures of the
  changed design; median of 3 changes.
- ``browser``: ``combviz serve`` as a command driven by a headless Chromium (Playwright), the
  animation running: from typing a new Kz into its field (and Tab) to the page showing the
  provisional figures (``provisional_s``) and the steady figures (``steady_s``) of the changed
  design; median of 3 changes.  ``phases``: per change, the wall seconds from the page's edit
  through the server's events (``combviz.viewer.trace``: keystroke received, value queued,
  restart, installed, simulation built, provisional/steady figures published and sent) to the
  page showing them, with the server's CPU seconds.  Left out (with the reason) where
  Playwright or Chromium is missing.
- ``replay_first_frame_s``: the run's recording opened in the rerun web viewer in a headless
  Chromium (WebGL on SwiftShader, no GPU), from loading the page to the first screenshot with
  the assembly drawn (``combviz.record.browser.first_frame``); ``--no-replay`` leaves it out.
- ``cold_run_s`` (``--cold``): ``combviz run`` with empty caches (numba's compiled kernels, the
  installed state and the figures), as the first run after installing.

``--json FILE`` writes the result (dated, with the machine's core count and load average)
atomically; ``--write-docs`` also writes ``docs/_gen/timings.json``, the one place the README,
the docs and ``--help`` take their stated timings from (``combviz.timings``), and rewrites the
figures quoted in the README and docs (``<!--t:KEY-->`` marks).  Timings are wall times on a
machine that may be shared: the load average is recorded beside them."""

from __future__ import annotations

import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

DEFAULT_SESSION = "sessions/ms9e_baseline.toml"
TARGETS = {"run_s_max": 3.0, "cans_s_max": 10.0, "live_change_s_max": 1.0,
           "browser_provisional_s_max": 1.5, "browser_steady_s_max": 2.5,
           "replay_first_frame_s_max": 20.0}
# a control that changes the figures (the aft mount's longitudinal stiffness); the stop
# clearances never close on the MS9E, so a change of one would time a run whose answer is known
LIVE_CONTROL = "transition_piece.aft_mount.kz_n_per_m"
LIVE_LABEL = "Kz, longitudinal (N/µm)"  # its field in the browser
SCHEMA = 1


def _command(args: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process and its children) of ``combviz ARGS``."""
    t0 = time.perf_counter()
    c0 = os.times()
    r = subprocess.run([sys.executable, "-m", "combviz.cli", *args], capture_output=True,
                       text=True, env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
    wall = time.perf_counter() - t0
    c1 = os.times()
    if r.returncode != 0:
        raise RuntimeError(f"combviz {' '.join(args)} failed ({r.returncode}): "
                           f"{(r.stderr or r.stdout).strip().splitlines()[-1:]}")
    cpu = (c1.children_user - c0.children_user) + (c1.children_system - c0.children_system)
    return wall, cpu


def changed_session(session: str, tmp: Path, factor: float) -> Path:
    """A copy of ``session`` in ``tmp`` with the aft mount's Kz times ``factor`` (a design no
    run had before: nothing of it is in a cache)."""
    import tomllib

    import tomli_w

    from combviz.design.load import builtin_designs, load_session

    src = Path(session)
    raw = tomllib.loads(src.read_text(encoding="utf-8"))
    sess = load_session(session)
    if not (isinstance(raw.get("design"), str) and raw["design"] in builtin_designs()):
        raw["design"] = str(Path(sess.design_path).resolve())
    raw.pop("calibration", None)  # bookkeeping of how the values were found; paths relative
    v0 = _get(sess, raw, LIVE_CONTROL)
    raw.setdefault("overrides", {})[LIVE_CONTROL] = v0 * factor
    raw["name"] = f"{raw.get('name', src.stem)}_kz{factor:.6f}".replace(".", "_")
    out = tmp / f"{raw['name']}.toml"
    out.write_text(tomli_w.dumps(raw), encoding="utf-8")
    return out


def _get(sess, raw: dict, key: str) -> float:
    """The SI value of a template key: the session's override, else the design's."""
    if key in (raw.get("overrides") or {}):
        return float(raw["overrides"][key])
    from combviz.combustor.spec import CombustorSpec

    v = CombustorSpec.model_validate(sess.raw_design)
    for part in key.split("."):
        v = getattr(v, part)
    return float(v)


def _live_change(session: str, tmp: Path, say) -> list[float]:
    from combviz.design.load import load_session
    from combviz.viewer import controls as ctl
    from combviz.viewer.simthread import SimThread

    st = SimThread(load_session(session), sessions_dir=tmp / "sessions", record_dir=tmp / "rec")
    st.start()
    times = []
    try:
        f = st.wait_figures(timeout_s=120)
        if f is None:
            raise RuntimeError(f"the session's first figures did not come: {st.error}")
        c = next(c for c in st.base.controls if c.key == LIVE_CONTROL)
        v0 = st.values[LIVE_CONTROL]
        for i, v in enumerate((0.5 * v0, 0.8 * v0, v0)):
            t0 = time.perf_counter()
            st.queue.put(ctl.command_for(c, v))
            f = st.wait_figures(after_version=f.version, timeout_s=120)
            if f is None:
                raise RuntimeError(f"no figures after change {i + 1}: {st.error}")
            times.append(time.perf_counter() - t0)
            say(f"live change {i + 1}/3: {times[-1]:.2f} s")
    finally:
        st.stop()
    return times


# the page's status line: which figures it shows, and how long after which change
_WATCH = """() => {
  window.__cv = {arm: null, prov: null, steady: null, before: null,
                 armEpoch: null, provEpoch: null, steadyEpoch: null};
  const read = () => {
    const k = document.querySelector('#combviz-kind');
    const l = document.querySelector('#combviz-latency');
    return [k ? k.dataset.kind : null, l ? l.dataset.s : null];
  };
  window.__cvRead = read;
  new MutationObserver(() => {
    const w = window.__cv;
    if (w.arm === null) return;
    const [kind, lat] = read();
    if (lat === w.before) return;  // still the figures from before the edit
    const now = performance.now();
    if (kind === 'provisional' && w.prov === null) {
      w.prov = now - w.arm; w.provEpoch = Date.now() / 1e3; }
    if (kind === 'steady' && w.steady === null) {
      w.steady = now - w.arm; w.steadyEpoch = Date.now() / 1e3; }
  }).observe(document.body, {subtree: true, childList: true, characterData: true,
                              attributes: true});
}"""
_ARM = """() => { const w = window.__cv; w.prov = null; w.steady = null;
  w.provEpoch = null; w.steadyEpoch = null;
  w.before = window.__cvRead()[1]; w.arm = performance.now(); w.armEpoch = Date.now() / 1e3; }"""


def breakdown(events: list[dict], page: dict) -> dict:
    """Where one browser change's seconds went: the page's times (``armEpoch``: the edit
    begins, ``provEpoch``/``steadyEpoch``: the figures seen) against the server's trace
    (``combviz.viewer.trace``) between them.  Each phase is the wall seconds from the previous
    mark; ``server_cpu_s`` is the serve process's CPU time over the change."""
    t0 = page.get("armEpoch")
    t_end = page.get("steadyEpoch")
    if t0 is None or t_end is None:
        return {}
    ev = [e for e in events if t0 - 0.05 <= e["t"] <= t_end + 0.05]

    def first(what, after=t0, **kw):
        for e in ev:
            if e["what"] == what and e["t"] >= after and all(e.get(k) == v for k, v in kw.items()):
                return e
        return None

    keys = [e for e in ev if e["what"] == "key"]
    marks = [("first_keystroke", keys[0] if keys else None),
             ("last_keystroke", keys[-1] if keys else None)]
    q = first("queued", keys[-1]["t"] if keys else t0)
    marks.append(("queued", q))
    r = first("restart", q["t"] if q else t0, kind="change")
    marks.append(("restart", r))
    after = r["t"] if r else t0
    for what in ("installed", "sim_built"):
        e = first(what, after)
        marks.append((what, e))
        after = e["t"] if e else after
    for kind in ("provisional", "steady"):
        p = first("published", after, kind=kind)
        s_ = first("figures_sent", p["t"] if p else after, kind=kind)
        marks += [(f"{kind}_published", p), (f"{kind}_sent", s_)]
        seen = page.get("provEpoch" if kind == "provisional" else "steadyEpoch")
        marks.append((f"{kind}_shown", {"t": seen} if seen else None))
        after = seen or (s_ or p or {"t": after})["t"]
    out, last = {}, t0
    for name, e in marks:
        if e is None:
            out[name] = None
            continue
        out[name] = round(e["t"] - last, 3)
        last = e["t"]
    cpu = [e["process_cpu_s"] for e in ev if "process_cpu_s" in e]
    out["server_cpu_s"] = round(cpu[-1] - cpu[0], 3) if len(cpu) > 1 else None
    sim = [e for e in ev if e.get("thread") == "combviz-sim"]
    out["sim_thread_cpu_s"] = (round(sim[-1]["thread_cpu_s"] - sim[0]["thread_cpu_s"], 3)
                               if len(sim) > 1 else None)
    gui = [e.get("gui_cpu_s", 0.0) for e in ev if e["what"] == "figures_sent"]
    out["gui_figures_cpu_s"] = round(sum(gui), 3)
    return out


def browser_unavailable() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python playwright package is not installed (pip install -e '.[test]')"
    if shutil.which("chromium") is None:
        return "no chromium on PATH"
    return None


def _serve(session: str, tmp: Path) -> tuple[subprocess.Popen, str, list[str]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "combviz.cli", "serve", str(Path(session).resolve()), "--port",
         "0", "--sessions", str(tmp / "sessions")], cwd=tmp, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1",
             "COMBVIZ_VIEWER_TRACE": str(tmp / "viewer-trace.jsonl")})
    out: list[str] = []
    found = threading.Event()
    url: list[str] = []

    def read() -> None:
        for line in proc.stdout:
            out.append(line)
            m = re.search(r"open (http://127\.0\.0\.1:\d+/)", line)
            if m and not url:
                url.append(m.group(1))
                found.set()

    threading.Thread(target=read, daemon=True).start()
    if not found.wait(180):
        proc.kill()
        proc.wait(10)
        raise RuntimeError("combviz serve did not start: " + "".join(out[-5:]))
    return proc, url[0], out


def _browser_changes(session: str, tmp: Path, say, *, changes: int = 3) -> dict:
    """Typing a new Kz in the page, the animation running: seconds to the provisional and to
    the steady figures shown."""
    from playwright.sync_api import sync_playwright

    from combviz.viewer import trace

    proc, url, _ = _serve(session, tmp)
    prov, steady, phases = [], [], []
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=shutil.which("chromium"),
                                        args=["--no-sandbox", "--disable-gpu",
                                              "--enable-unsafe-swiftshader"])
            try:
                page = browser.new_page(viewport={"width": 1500, "height": 950})
                page.goto(url)
                page.wait_for_selector("#combviz-kind[data-kind='steady']", timeout=240_000)
                page.evaluate(_WATCH)
                # the aft mount's folder starts closed: open it (a hidden field takes no typing)
                page.get_by_text("Aft mount", exact=True).first.click(timeout=120_000)
                box = page.locator(f"xpath=//label[normalize-space(.)='{LIVE_LABEL}']"
                                   "/ancestor::div[.//input][1]//input")
                v0 = float(box.input_value(timeout=60_000))
                for i, f in enumerate((0.5, 0.8, 1.0)[:changes]):
                    page.evaluate(_ARM)
                    box.fill(f"{v0 * f:g}", timeout=120_000)
                    box.press("Tab", timeout=120_000)
                    page.wait_for_function("() => window.__cv.steady !== null",
                                           timeout=240_000, polling=50)
                    w = page.evaluate("() => window.__cv")
                    prov.append(None if w["prov"] is None else w["prov"] / 1e3)
                    steady.append(w["steady"] / 1e3)
                    phases.append(breakdown(trace.read(tmp / "viewer-trace.jsonl"), w))
                    say(f"browser change {i + 1}/{changes}: provisional "
                        f"{'-' if prov[-1] is None else f'{prov[-1]:.2f} s'}, steady "
                        f"{steady[-1]:.2f} s")
            finally:
                browser.close()
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
    shown = [x for x in prov if x is not None]
    return {"provisional_s": round(statistics.median(shown), 2) if shown else None,
            "steady_s": round(statistics.median(steady), 2),
            "provisional_changes_s": [None if x is None else round(x, 2) for x in prov],
            "steady_changes_s": [round(x, 2) for x in steady],
            "animation": "running (the session's default speed)",
            # per change: wall seconds of each phase (the page's edit to the server's events to
            # the page's figures) and the server's CPU seconds (combviz.viewer.trace)
            "phases": phases}


def run_workflow_bench(session: str = DEFAULT_SESSION, *, say=None, repeats: int = 3,
                       cans: bool = True, live: bool = True, browser: bool = True,
                       cold: bool = False, run: bool = True, replay: bool = True) -> dict:
    say = say or (lambda m: print(m, file=sys.stderr))
    t_start = datetime.now(UTC)
    load0 = os.getloadavg()
    out: dict = {"schema": SCHEMA, "session": session,
                 "measured": t_start.strftime("%Y-%m-%dT%H:%M:%SZ"),
                 "date": t_start.strftime("%Y-%m-%d"), "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory(prefix="combviz-bench-") as d:
        tmp = Path(d)
        if cold:  # before the warm-up: nothing of this run is in a cache
            env = {"NUMBA_CACHE_DIR": str(tmp / "numba"), "COMBVIZ_CACHE_DIR": str(tmp / "c")}
            say("cold run (empty caches: numba compiles the kernels)")
            w, c = _command(["run", session, "--out", str(tmp / "cold"), "--quiet"], env)
            out["cold_run_s"], out["cold_run_cpu_s"] = round(w, 2), round(c, 2)
            say(f"cold run: {w:.2f} s")
        say("warm-up run (compiles the kernels if the cache is cold)")
        _command(["run", session, "--out", str(tmp / "warm"), "--quiet"])
        if run:
            runs = [_command(["run", session, "--out", str(tmp / f"run{i}"), "--quiet"])
                    for i in range(repeats)]
            out["run_s"] = round(statistics.median(w for w, _ in runs), 2)
            out["run_cpu_s"] = round(statistics.median(c for _, c in runs), 2)
            out["runs_s"] = [round(w, 2) for w, _ in runs]
            say(f"run: {out['run_s']:.2f} s")
            stamp = time.time_ns() % 997  # a value no earlier bench ran: nothing cached
            try:
                files = [changed_session(session, tmp, 1.0 + 0.01 * (i + 1) + 1e-6 * stamp)
                         for i in range(repeats)]
            except (AttributeError, KeyError, ValueError, TypeError) as exc:  # no aft mount's Kz
                out["run_changed"] = {"skipped": f"the design has no {LIVE_CONTROL} ({exc!r:.80})"}
                files = []
            if files:
                changed = [_command(["run", str(f), "--out", str(tmp / f"changed{i}"), "--quiet"])
                           for i, f in enumerate(files)]
                out["run_changed_s"] = round(statistics.median(w for w, _ in changed), 2)
                out["run_changed_cpu_s"] = round(statistics.median(c for _, c in changed), 2)
                out["runs_changed_s"] = [round(w, 2) for w, _ in changed]
                say(f"run of a changed design: {out['run_changed_s']:.2f} s")
        if cans:
            w, _ = _command(["cans", session, "--workers", "2", "--out", str(tmp / "cans")])
            out["cans_s"] = round(w, 2)
            say(f"cans: {w:.2f} s")
        if live:
            lv = _live_change(session, tmp, say)
            out["live_change_s"] = round(statistics.median(lv), 2)
            out["live_changes_s"] = [round(t, 2) for t in lv]
        if browser:
            why = browser_unavailable()
            try:
                out["browser"] = ({"skipped": why} if why else
                                  _browser_changes(session, tmp, say, changes=repeats))
            except Exception as exc:  # noqa: BLE001 - the other figures are still measured
                out["browser"] = {"failed": f"{type(exc).__name__}: {str(exc)[:300]}"}
                say(f"browser: failed: {out['browser']['failed']}")
        if replay:
            why = browser_unavailable()
            try:
                if why:
                    out["replay"] = {"skipped": why}
                else:
                    from combviz.record.bench import replay_first_frame_bench

                    say("replay: the recording's first frame in the rerun web viewer")
                    out["replay"] = replay_first_frame_bench(session)
                    out["replay_first_frame_s"] = out["replay"].get("first_frame_s")
                    say(f"replay first frame: {out['replay_first_frame_s']} s")
            except Exception as exc:  # noqa: BLE001 - the other figures are still measured
                out["replay"] = {"failed": f"{type(exc).__name__}: {str(exc)[:300]}"}
                say(f"replay: failed: {out['replay']['failed']}")
    load1 = os.getloadavg()
    out["load_average"] = {"start": [round(x, 2) for x in load0],
                           "end": [round(x, 2) for x in load1]}
    out["targets"] = TARGETS
    flat = {**out, **{f"browser_{k}": v for k, v in (out.get("browser") or {}).items()}}
    out["meets_targets"] = {k: flat[k.removesuffix("_max")] <= v for k, v in TARGETS.items()
                            if isinstance(flat.get(k.removesuffix("_max")), int | float)}
    return out


def write_json(result: dict, path: Path) -> Path:
    from combviz.fileio import atomic_write_text

    return atomic_write_text(path, json.dumps(result, indent=2) + "\n")
