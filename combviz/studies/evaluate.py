"""One design point of a study: a session with extra overrides, run and turned into wear
figures.  Shared by calibration, the can ring, sweeps, optimization and Monte Carlo.

``session_with(session_path, overrides, run)`` is the session with extra overrides and run
settings, validated exactly as ``combviz run`` validates a session file.  ``evaluate_point``
is what one Dask task (or one calibration worker) runs: it never raises, a point that fails
(bad value, divergence) comes back with its error so a study goes on.
"""

from __future__ import annotations

import copy
import math
import os
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import tomli_w

from combviz.design.load import builtin_designs, load_session, read_toml

# one simulation at a time per process: a worker run with several threads still never has two
# PyBullet clients stepping at once in one process
_SIM_LOCK = threading.Lock()


def absolute_session(raw: dict, base_dir: Path) -> dict:
    """A session's raw dict with its relative design and overrides_from paths made absolute, so
    it loads the same from anywhere (a temporary file, another process)."""
    out = copy.deepcopy(raw)
    base_dir = Path(base_dir).resolve()
    d = out.get("design")
    if isinstance(d, str) and d not in builtin_designs() and not Path(d).is_absolute():
        if (base_dir / d).exists():
            out["design"] = str(base_dir / d)
    inc = out.get("overrides_from")
    if isinstance(inc, list):
        out["overrides_from"] = [
            str(base_dir / p) if isinstance(p, str) and not Path(p).is_absolute() else p
            for p in inc]
    return out


def session_from_raw(raw: dict, overrides: dict | None = None, run: dict | None = None, *,
                     name: str = "", label: str = "", install: bool = True):
    """Load (validate) a session given as a raw dict with absolute paths, plus extra overrides
    and run settings.  Errors name ``label`` (e.g. the session file and point) instead of the
    temporary file used to validate it.  ``install=False``: validate only (no settle)."""
    from combviz.errors import InputError

    raw = copy.deepcopy(raw)
    if overrides:
        raw.setdefault("overrides", {}).update(overrides)
    if run:
        raw.setdefault("run", {}).update(run)
    if name and not raw.get("name"):
        raw["name"] = name
    fd, tmp = tempfile.mkstemp(prefix=".combviz-point-", suffix=".toml")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(tomli_w.dumps(raw).encode())
        return load_session(tmp, install=install)
    except InputError as exc:
        if label and exc.file == tmp:
            raise InputError(exc.detail, file=label, key=exc.key, value=exc.value,
                             expected=exc.expected) from None
        raise
    finally:
        Path(tmp).unlink(missing_ok=True)


def session_with(session_path: str | Path, overrides: dict, run: dict | None = None, *,
                 install: bool = True):
    """The session with extra overrides and run settings, validated (``install=False``: without
    settling a combustor, for a check that runs nothing)."""
    session_path = Path(session_path)
    raw = absolute_session(read_toml(session_path), session_path.parent)
    return session_from_raw(raw, overrides, run, name=session_path.stem,
                            label=f"{session_path} (with overrides {overrides})", install=install)


def group_values(res) -> dict[str, dict]:
    """Per group: mean over junctions of junction load (sum over sub-contacts), L*V_slip (sum)
    and slip velocity (L*V_slip / L, None for an open group), rubbing velocity beside it: ``combviz.figures.group_values``, the
    figures every output shows."""
    from combviz.figures import group_values as figures_group_values

    return figures_group_values(res)


def _finite(x) -> float | None:
    if isinstance(x, int | float) and math.isfinite(x):
        return float(x)
    if isinstance(x, int | float) and math.isinf(x):
        return math.inf
    return None


def point_figures(res, wear) -> dict:
    """The small dict a study keeps of one run: per group L*V, load, velocity, wear rate, depth
    at the service hours, limit and hours to limit; per component its depth and hours under
    the design's depth basis and the worst junction's beside them; the inspection interval
    (both bases) and what sets it; the steady-window check."""
    groups: dict[str, dict] = {}
    for g, v in group_values(res).items():
        # lv_w is L·V_slip (Archard's V, the sliding velocity); the rubbing velocity (relative,
        # elastic stick deflection included) beside it
        groups[g] = {"lv_w": v["mean_lv_w"], "load_n": v["mean_load_n"],
                     "slip_velocity_m_s": v["mean_slip_velocity_m_s"],
                     "rubbing_velocity_m_s": v["mean_rubbing_velocity_m_s"]}
    from combviz.verdict import life

    components: dict[str, dict] = {}
    out: dict[str, Any] = {"groups": groups, "components": components,
                           "inspection_interval_h": None, "set_by": None}
    if wear is not None and not wear.empty:
        for g, w in wear.groups.items():
            groups.setdefault(g, {}).update({
                "wear_rate_mm3_per_h": _finite(w.get("wear_rate_mm3_per_h")),
                "wear_depth_mm": _finite(w.get("wear_depth_mm")),
                "max_wear_depth_mm": _finite(w.get("max_wear_depth_mm")),
                "limit_mm": _finite(w.get("limit_mm")),
                "hours_to_limit": _finite(w.get("hours_to_limit")),
                # the life: to the limit, or to wearing through the part if that is first
                "life_h": _finite(life(w)["hours"]),
                "driver": w.get("driver"),
                "worn_through": w.get("worn_through"),
                "worn_through_at_h": _finite(w.get("worn_through_at_h")),
            })
        for c, w in wear.components.items():
            components[c] = {"hours_to_limit": _finite(w.get("hours_to_limit")),
                             # its life (limit or wear-through, the first): the cans' severity
                             "life_h": _finite(w.get("life_h")),
                             "wear_depth_mm": _finite(w.get("wear_depth_mm")),
                             "limit_mm": _finite(w.get("limit_mm")),
                             "worst_junction": w.get("worst_junction"),
                             "worst_junction_wear_depth_mm": _finite(
                                 w.get("worst_junction_wear_depth_mm")),
                             "worst_junction_hours_to_limit": _finite(
                                 w.get("worst_junction_hours_to_limit")),
                             "exceeds_part": w.get("exceeds_part"), "status": w.get("status"),
                             "part_size_mm": _finite(w.get("part_size_mm")),
                             "worn_through": w.get("worn_through"),
                             "worn_through_at_h": _finite(w.get("worn_through_at_h")),
                             "hours_to_wear_through": _finite(w.get("hours_to_wear_through"))}
        out["inspection_interval_h"] = _finite(wear.inspection_interval_h)
        out["depth_basis"] = wear.depth_basis
        sb = wear.interval_set_by or {}
        out["set_by"] = ({k: sb.get(k) for k in ("group", "component", "junction", "applied")}
                         if sb else None)
        out["intervals"] = {b: {"hours": _finite(iv["hours"]),
                                "component": (iv["set_by"] or {}).get("component")}
                            for b, iv in wear.intervals.items()}
        out["service_hours"] = wear.service_hours
    out["gravity_m_s2"] = [float(v) for v in res.design.gravity.vector_m_s2]
    st = res.steady()
    out["steady"] = {"steady": st.get("steady"), "max_change": _finite(st.get("max_change"))}
    out["verdict"] = point_verdict(res, wear, st)
    return out


def point_verdict(res, wear, steady: dict) -> dict:
    """A study point's verdict (combviz.verdict, the same as its run's summary would carry):
    line, valid, and its flags [{code, valid, message, where}]."""
    from combviz.engine.sim import time_step_note
    from combviz.fileio import json_safe
    from combviz.verdict import verdict

    worst = max(res.stability, key=lambda s: s[1], default=None)
    accurate, note = time_step_note(worst)
    meta = res.design.meta or {}
    summ: dict[str, Any] = {
        "steady": steady, "interrupted": res.interrupted,
        "settings": {"stop": res.stop, "service_hours": float(res.run.service_h)},
        "stability": {"accurate": accurate, "note": note,
                      "worst_element": worst[0] if worst else None},
        "installed_state": meta.get("installed"), "calibration": meta.get("calibration"),
    }
    if wear is not None and not wear.empty:
        summ.update(components=wear.components, inspection_interval_h=wear.inspection_interval_h,
                    interval_set_by=wear.interval_set_by, inspection_intervals=wear.intervals,
                    depth_basis=wear.depth_basis)
    v = verdict(json_safe(summ))
    return {"line": v["line"], "valid": v["valid"], "invalid": v["invalid"], "flags": v["flags"]}


def evaluate_point(task: dict) -> dict:
    """Run one point.  ``task``: {"session": raw session dict (absolute paths), "label": str,
    "name": str, "overrides": {key path: value}, "run": {run settings}, optionally
    "rubbing_motion": true, "motion_amplitudes": true, "maps": true (build the wear maps,
    which no point figure reads), "phases": true (the CPU seconds of each part in
    "phases_cpu_s": load and install, simulate, wear, figures)}.  Returns the point's figures (see
    ``point_figures``; with "rubbing_motion", also ``combviz.motion.group_rubbing_motion`` with
    each body's own parts; with "motion_amplitudes", the bodies' and accelerometers' amplitudes
    and the run's settings, ``combviz.studies.fsweep``)
    with "error" None, or {"error": message}; never raises for a failing simulation."""
    from combviz.engine.sim import simulate
    from combviz.errors import CombvizError
    from combviz.outputs import wear_result

    t0, c0 = time.perf_counter(), time.process_time()
    info = {"worker_pid": os.getpid(), "host": os.uname().nodename}
    try:
        from combviz.combustor.install_cache import in_memory

        # a design installed before in this worker is taken from its memory (install_cache)
        phases: dict[str, float] = {}  # CPU seconds of each part (with "phases": true)
        clock = [c0]

        def lap(name: str) -> None:
            now = time.process_time()
            phases[name] = now - clock[0]
            clock[0] = now

        with _SIM_LOCK:
            with in_memory():
                sess = session_from_raw(task["session"], task.get("overrides"), task.get("run"),
                                        name=task.get("name", ""), label=task.get("label", ""))
            lap("load_install_s")
            res = simulate(sess.design, design_file=str(sess.design_path))
            lap("simulate_s")
        # a study keeps no wear map: none is built unless the task asks ("maps": true)
        wear = wear_result(res, maps=bool(task.get("maps")))
        lap("wear_s")
        figs = point_figures(res, wear)
        lap("figures_s")
        if task.get("phases"):
            figs["phases_cpu_s"] = phases
        if task.get("rubbing_motion"):
            from combviz.motion import group_rubbing_motion

            figs["rubbing_motion"] = group_rubbing_motion(res, own_parts=True)
        if task.get("motion_amplitudes"):  # a frequency sweep's point
            from combviz.motion import motion_amplitudes, run_settings

            figs.update(motion_amplitudes(res))
            figs["run"] = run_settings(res)
        figs["error"] = None
    except CombvizError as exc:
        figs = {"error": str(exc)}
    except Exception as exc:  # a point that breaks anything else is recorded, the study goes on
        figs = {"error": f"{type(exc).__name__}: {exc}"}
    figs.update(info, wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0)
    return figs
