"""``combviz bench-workflows``: what an engineer waits for, on the MS9E baseline, warm (the
compiled kernels already in the cache: one untimed warm-up first):

- ``run_s``: ``combviz run SESSION --out TMP`` as a command (Python start-up, load and install,
  the run, the outputs with the recording), wall time of the process;
- ``cans_s``: ``combviz cans SESSION --workers 2`` as a command (14 can positions on a local
  Dask cluster of 2 workers, its start-up included);
- ``live_change_s``: in the browser session's simulation thread (``combviz serve`` without the
  browser), from a change of a control (the aft mount's longitudinal stiffness Kz) to the steady
  figures of the changed design; median of 3 changes.

Targets (issue 11): run < 3 s, cans < 10 s on 2 workers, a live change < 1 s server-side."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

DEFAULT_SESSION = "sessions/ms9e_baseline.toml"
TARGETS = {"run_s_max": 3.0, "cans_s_max": 10.0, "live_change_s_max": 1.0}
# a control that changes the figures (the aft mount's longitudinal stiffness); the stop
# clearances never close on the MS9E, so a change of one would time a run whose answer is known
LIVE_CONTROL = "transition_piece.aft_mount.kz_n_per_m"


def _command(args: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "combviz.cli", *args], capture_output=True,
                       text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"combviz {' '.join(args)} failed ({r.returncode}): "
                           f"{(r.stderr or r.stdout).strip().splitlines()[-1:]}")
    return wall


def _live_change(session: str, tmp: Path, say) -> list[float]:
    from combviz.spec.load import load_session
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


def run_workflow_bench(session: str = DEFAULT_SESSION, *, say=None) -> dict:
    say = say or (lambda m: print(m, file=sys.stderr))
    with tempfile.TemporaryDirectory(prefix="combviz-bench-") as d:
        tmp = Path(d)
        say("warm-up run (compiles the kernels if the cache is cold)")
        _command(["run", session, "--out", str(tmp / "warm"), "--quiet"])
        run_s = [_command(["run", session, "--out", str(tmp / f"run{i}"), "--quiet"])
                 for i in range(3)]
        say(f"run: {min(run_s):.2f} s")
        cans_s = _command(["cans", session, "--workers", "2", "--out", str(tmp / "cans")])
        say(f"cans: {cans_s:.2f} s")
        live = _live_change(session, tmp, say)
    out = {
        "session": session,
        "run_s": round(statistics.median(run_s), 2),
        "cans_s": round(cans_s, 2),
        "live_change_s": round(statistics.median(live), 2),
        "live_changes_s": [round(t, 2) for t in live],
        "targets": TARGETS,
        "cpus": os.cpu_count(),
    }
    out["meets_targets"] = {k: out[k.removesuffix("_max")] <= v for k, v in TARGETS.items()}
    return out
