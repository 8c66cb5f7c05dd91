"""Write a run's results: summary.json, contacts.csv, timeseries.npz (and, when the design
has wear maps, wear_maps.npz) — atomically.

The files are assembled in a hidden folder inside the output folder and moved into place
(``combviz.outdir.Stage``): a rerun replaces only the files combviz wrote there, summary.json
last.  An interrupted run (the first Ctrl-C) puts its summary.json, contacts.csv and
timeseries.npz in place first, then the rest (wear maps, report, recording) one by one; a
second Ctrl-C keeps what is in place, the summary's ``incomplete`` and the marker's
``missing`` naming what is not.

Group figures (L, V, L·V) come from ``combviz.figures`` (per junction), the one reduction the
report, the CLI table, the viewer's table and chart and the studies show.

Compatibility (issue 13; no key was renamed or removed):

* ``contacts[name]`` has ``state`` ("open": it never carried load in the steady window, or
  "closed"); an open contact's ``mean_rubbing_velocity_m_s`` and ``mean_slip_velocity_m_s``
  are null (they were the tangential velocity of two surfaces that do not touch).
  ``contacts.csv`` has the ``state`` column after ``group`` and "open" in those two cells.
* ``groups[g]`` of every group is per junction (``averaged_over = "junctions"``; a group
  without wear specs was a mean over its contacts), with ``state``, ``junctions``,
  ``open_junctions``, ``open_contacts``; V is the mean over the closed junctions, null when
  every junction is open.  ``contact_groups`` (per-contact means) averages the velocities over
  the closed contacts only and counts ``open_contacts``.
* ``settings.service_hours`` is the assumed period the wear is extrapolated to (the "service
  hours"), ``inspection_interval_h`` the computed interval: the names were already right.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from combviz import figures as fg
from combviz.engine.sim import ACCURATE_DT_OMEGA, Results, time_step_note
from combviz.fileio import atomic_write, atomic_write_text, json_safe
from combviz.motion import group_rubbing_motion
from combviz.outdir import Stage, check_dir
from combviz.wear.fretting import contact_fretting, group_fretting


def has_wear(res: Results) -> bool:
    return any(c.wear is not None for c in res.design.contacts.values())


def wear_result(res: Results, *, maps: bool = True):
    """combviz.wear.analyse(res) when the design has wear specs, else None (``maps=False``:
    without the wear maps, for a study point)."""
    if not has_wear(res):
        return None
    from combviz.wear import analyse

    return analyse(res, maps=maps)


# per-contact wear columns of contacts.csv (blank for contacts without a wear spec)
WEAR_COLUMNS = [
    "junction", "component", "wear_law", "wearing_body", "position_x_m", "position_y_m",
    "position_z_m", "position_angle_deg", "hardness_pa", "hardness_source", "wear_rate_mm3_per_h",
    "rate_method", "wear_volume_mm3", "wear_depth_mm", "limit_mm", "hours_to_limit", "driver",
    # life readings: the junction's depth, and the component's under the design's depth_basis
    "junction_wear_depth_mm", "depth_basis", "component_wear_depth_mm", "component_hours_to_limit",
]


def contact_rows(res: Results, wear=None, *, quick: bool = False) -> list[dict]:
    """One row per contact: window means, plus the wear columns when ``wear`` (a WearResult)
    is given and not empty."""
    m = res.means()
    # quick: without the fretting figures (an interrupted run's first summary: they take
    # seconds over a long window)
    frets = ([{"slip_share": None, "fretting_energy_per_cycle_j": None}] * len(res.contact_names)
             if quick else contact_fretting(res))
    rows = []
    wrows = None
    if wear is not None and not wear.empty:
        wrows = {r["contact"]: r for r in wear.contacts}
    if wrows is not None:
        mask = res.window_mask()
        pa = res.point_in_a_m[mask]
        ld = res.load_n[mask]
    for i, name in enumerate(res.contact_names):
        ct = res.design.contacts[name]
        state = fg.contact_state(float(m["mean_load_n"][i]))
        closed = state != fg.OPEN  # an open contact (never touched) has no rubbing velocity
        row = {
            "contact": name,
            "group": ct.group,
            "state": state,
            "type": ct.type,
            "body_a": ct.body_a,
            "body_b": ct.body_b,
            "mean_load_n": float(m["mean_load_n"][i]),
            "mean_rubbing_velocity_m_s": (float(m["mean_rubbing_velocity_m_s"][i]) if closed
                                          else None),
            "mean_slip_velocity_m_s": float(m["mean_slip_velocity_m_s"][i]) if closed else None,
            # L·V on the slip (sliding) velocity, Archard's; L·V_rub on the contact points'
            # relative velocity beside it
            "mean_lv_w": float(m["mean_ls_w"][i]),
            "mean_l_slip_w": float(m["mean_ls_w"][i]),
            "mean_l_rubbing_v_w": float(m["mean_lv_w"][i]),
            "slip_share": frets[i]["slip_share"],
            "fretting_energy_per_cycle_j": frets[i]["fretting_energy_per_cycle_j"],
            "mean_friction_power_w": float(m["mean_friction_power_w"][i]),
            "mean_indentation_m": float(m["mean_indentation_m"][i]),
        }
        if wrows is not None:
            w = wrows.get(name)
            if w is not None:
                extra = {k: w.get(k) for k in WEAR_COLUMNS}
                extra["wear_law"] = w["law"]
                row["group"] = w["group"]
            else:
                extra = dict.fromkeys(WEAR_COLUMNS)
                extra["junction"] = ct.junction or name
                if len(ld):  # position: load-weighted mean contact point in body a's frame
                    wl = ld[:, i] if ld[:, i].sum() > 0 else np.ones(len(ld))
                    p = (pa[:, i] * wl[:, None]).sum(0) / wl.sum()
                    extra.update(position_x_m=float(p[0]), position_y_m=float(p[1]),
                                 position_z_m=float(p[2]))
            row.update(extra)
        rows.append(row)
    return rows


def group_means(rows: list[dict]) -> dict[str, dict]:
    """Plain per-contact means of each group ("contact_groups"): load and L·V over all its
    contacts, the velocities over its closed contacts only (an open contact has none)."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["group"] or r["contact"], []).append(r)

    def mean(rs, k):
        vals = [r[k] for r in rs if r[k] is not None]
        return float(np.mean(vals)) if vals else None

    return {g: {"contacts": len(rs), "averaged_over": "contacts",
                "open_contacts": sum(r.get("state") == fg.OPEN for r in rs),
                **{k: mean(rs, k) for k in ("mean_load_n", "mean_rubbing_velocity_m_s",
                                            "mean_slip_velocity_m_s", "mean_lv_w")}}
            for g, rs in groups.items()}


# the keys of a group that combviz.figures computes (per junction), the same in every output
FIGURE_KEYS = ("mean_load_n", "mean_rubbing_velocity_m_s", "mean_lv_w", "mean_slip_velocity_m_s",
               "mean_l_rubbing_v_w", "slip_share", "fretting_energy_per_cycle_j",
               "junctions", "open_junctions", "contacts", "open_contacts", "state",
               "averaged_over")


def table_groups(res: Results, wear=None, *, quick: bool = False) -> dict[str, dict]:
    """The groups of every output (summary "groups", the report, the CLI table, the viewer's
    table, the studies): L, V, L·V per junction from ``combviz.figures.group_values``, and, for
    wearing groups, the wear entries of the wear analysis beside them (None for the others)."""
    plain = fg.group_values(res)
    for g, f in ({} if quick else group_fretting(res)).items():  # slip share, fretting
        if g in plain:
            plain[g].update(f)
    if wear is None or wear.empty:
        return plain
    out: dict[str, dict] = {}
    for g, v in plain.items():
        w = wear.groups.get(g)
        if w is None:
            out[g] = {**v, "wear_rate_mm3_per_h": None, "wear_depth_mm": None,
                      "service_hours": wear.service_hours, "limit_mm": None,
                      "hours_to_limit": None, "driver": None, "wear": False}
        else:
            out[g] = {**w, **{k: v[k] for k in FIGURE_KEYS if k in v}}
    for g, w in wear.groups.items():  # (every wearing group has contacts: kept for safety)
        out.setdefault(g, dict(w))
    return out


def summary(res: Results, *, session_name: str = "", design_file: str = "", wear=None,
            wear_pending: bool = False) -> dict:
    """summary.json content.  With wear specs in the design (``wear``: a WearResult, computed
    here when not given), "groups" holds the wear group entries (and "contact_groups" the
    plain per-contact group means), plus "inspection_interval_h", "interval_set_by",
    "components", "junctions", "wear_model", "wear_maps" (map metadata).  ``wear_pending``:
    without the wear (even when the design has wear specs), the slip shares, fretting energies
    and rubbing motion (null): an interrupted run's first summary, written at once."""
    if wear is None and has_window(res) and not wear_pending:  # no window: no wear either
        wear = wear_result(res)
    rows = contact_rows(res, wear, quick=wear_pending)
    sim_s = res.steps * res.dt_s
    accel = {}
    m = res.window_mask()
    for j, name in enumerate(res.accel_names):
        sig = res.accel_m_s2[m, j]
        accel[name] = {"rms_m_s2": float(np.sqrt(np.mean((sig - sig.mean()) ** 2))) if sig.size else None,
                       "mean_m_s2": float(sig.mean()) if sig.size else None}
    bodies = {}
    for name in res.body_names:
        x = res.body(name)[m, :3]
        bodies[name] = {
            "displacement_peak_to_peak_m": (x.max(0) - x.min(0)).tolist() if len(x) else None,
        }
    worst = max(res.stability, key=lambda s: s[1], default=None)
    accurate, step_note = time_step_note(worst)
    out = {
        "session": session_name,
        "design": res.design.name,
        "design_file": design_file,
        "interrupted": res.interrupted,
        "settings": {
            "dt_s": res.dt_s, "duration_s": res.run.duration_s, "simulated_s": sim_s,
            "steps": res.steps, "window_start_s": res.window_start_s, "window_end_s": res.t_end_s,
            "cycle_s": res.cycle_s, "ramp_s": res.run.ramp_s,
            "service_hours": res.run.service_h,
            "stop": res.stop,
        },
        "steady": res.steady(),
        "performance": {"wall_s": res.wall_s,
                        "realtime_factor": sim_s / res.wall_s if res.wall_s > 0 else None,
                        "step_us": 1e6 * res.wall_s / max(res.steps, 1)},
        "stability": {"worst_element": worst[0] if worst else None,
                      "dt_omega": worst[1] if worst else None,
                      "accurate": accurate, "accurate_dt_omega_max": ACCURATE_DT_OMEGA,
                      "note": step_note},
        "groups": table_groups(res, None, quick=wear_pending),
        "contacts": {r["contact"]: {k: v for k, v in r.items() if k != "contact"} for r in rows},
        "bodies": bodies,
        "accelerometers": accel,
        "rubbing_motion": None if wear_pending else group_rubbing_motion(res),
    }
    if res.design.meta.get("overrides_from"):  # the files the session's values came from
        out["overrides_from"] = res.design.meta["overrides_from"]
    if res.design.meta.get("installed"):  # the static equilibrium the run started from
        out["installed_state"] = res.design.meta["installed"]
    if res.design.meta.get("pressure_loads"):  # areas and phases derived from the geometry
        out["pressure_loads"] = res.design.meta["pressure_loads"]
    if res.design.meta.get("calibration"):  # the calibration the values come from, its quality
        out["calibration"] = res.design.meta["calibration"]
    if wear is not None and not wear.empty:
        out["contact_groups"] = group_means(rows)
        extra = wear.summary()
        extra["groups"] = table_groups(res, wear)
        out.update(extra)
    return with_verdict(json_safe(out))


def with_verdict(summ: dict) -> dict:
    """The summary with its ``verdict`` (combviz.verdict: the one line, the life basis and its
    sensitivity, the validity flags) computed from the summary itself, replacing an old one."""
    from combviz.verdict import verdict

    summ.pop("verdict", None)
    summ["verdict"] = json_safe(verdict(summ))
    return summ


# the velocity columns of contacts.csv that read "open" for a contact that never touched
OPEN_COLUMNS = ("mean_rubbing_velocity_m_s", "mean_slip_velocity_m_s")


def contacts_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    if not rows:
        return ""
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        cells = {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()}
        if r.get("state") == fg.OPEN:  # a contact that never touched: no velocity, "open"
            cells.update({k: fg.OPEN for k in OPEN_COLUMNS if k in cells})
        w.writerow(cells)
    return buf.getvalue()


# zlib level of timeseries.npz: level 1 compresses the MS9E's 13.5 MB of samples to 8.0 MB in
# about 60 % of the CPU time of savez_compressed's level 6 (7.96 MB); the arrays are the same
NPZ_COMPRESSLEVEL = 1


def savez_fast(fh, **arrays) -> None:
    """``numpy.savez_compressed`` at zlib level ``NPZ_COMPRESSLEVEL``: the same .npz (one
    NAME.npy member per array, read by ``numpy.load``), written faster."""
    import zipfile

    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED,
                         compresslevel=NPZ_COMPRESSLEVEL, allowZip64=True) as zf:
        for name, value in arrays.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.asanyarray(value), allow_pickle=False)


def savez_stored(fh, **arrays) -> None:
    """``numpy.savez``: the same .npz as :func:`savez_fast`, its members not compressed."""
    np.savez(fh, **arrays)


def save_timeseries(res: Results, path: Path, *, stored: bool = False) -> None:
    """timeseries.npz; ``stored``: without compression (an interrupted run writes it at once:
    the MS9E's 16 s of samples took 13 s at level 1, 1.6 s stored; the same arrays)."""
    with open(path, "wb") as fh:
        (savez_stored if stored else savez_fast)(
            fh,
            t_s=res.t_s,
            body_names=np.array(res.body_names),
            contact_names=np.array(res.contact_names),
            accel_names=np.array(res.accel_names),
            load_names=np.array(res.load_names),
            bodies_state=res.bodies[:, 1:],
            load_n=res.load_n,
            indentation_m=res.indentation_m,
            rubbing_velocity_m_s=res.rubbing_velocity_m_s,
            slip_velocity_m_s=res.slip_velocity_m_s,
            friction_force_n=res.friction_force_n,
            friction_power_w=res.friction_power_w,
            point_world_m=res.point_world_m,
            point_in_a_m=res.point_in_a_m,
            point_in_b_m=res.point_in_b_m,
            accel_m_s2=res.accel_m_s2,
            loads=res.loads,
        )


def has_window(res: Results) -> bool:
    """Did the run reach its steady window (an interrupted run may stop before it)?"""
    return res.t_end_s > res.window_start_s + 0.5 * res.dt_s


def no_window_note(res: Results) -> str:
    return (f"no steady window: the run stopped at {res.t_end_s:.4g} s of "
            f"{res.run.duration_s:g} s, before the window starts at {res.window_start_s:.4g} s "
            "(no window means, no wear)")


# the files of a run folder whose names are fixed: a user's file at one of them is refused
# before the run starts (combviz.outdir.check_dir's ``writes``)
RUN_FILES = ("summary.json", "contacts.csv", "timeseries.npz", "wear_maps.npz", "recording.rrd",
             "report.md", "report.html")


class _Held:
    """SIGINT and SIGTERM held back (:func:`deferred_interrupts`, :class:`InterruptGuard`):
    how deep, what was caught meanwhile, the handlers to put back."""

    depth = 0
    caught: list[int] = []
    old: dict = {}
    by_guard = False


def _note(signum, frame) -> None:
    _Held.caught.append(signum)


def _hold() -> None:
    import signal

    if _Held.depth == 0:
        _Held.old = {sig: signal.signal(sig, _note) for sig in (signal.SIGINT, signal.SIGTERM)}
        _Held.caught = []
    _Held.depth += 1


def _unhold() -> bool:
    """One level less; at the outermost, the handlers put back.  True when a signal came
    meanwhile (the caller raises KeyboardInterrupt)."""
    import signal

    _Held.depth -= 1
    if _Held.depth > 0:
        return False
    for sig, h in _Held.old.items():
        signal.signal(sig, h if h is not None else signal.SIG_DFL)
    caught, _Held.caught = bool(_Held.caught), []
    return caught


def _main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def deferred_interrupts():
    """Hold SIGINT and SIGTERM back for the block (in the main thread: elsewhere a no-op): a
    Ctrl-C during it is noted and raised as KeyboardInterrupt when the outermost such block
    ends, so the files the block writes and commits are never cut off.  (Python-level
    handlers, not a signal mask: the signal may be delivered to any of the process's
    threads.)"""
    if not _main_thread():
        yield
        return
    _hold()
    try:
        yield
    finally:
        caught = _unhold()
    if caught:
        raise KeyboardInterrupt


class InterruptGuard:
    """``with InterruptGuard():`` around a run and its writing (``combviz run``): the first
    SIGINT or SIGTERM raises KeyboardInterrupt (the simulation stops on it) and holds any
    further one back until :func:`write_outputs` has committed the summary and the time
    series (:meth:`release`), so a quick second Ctrl-C cannot cut them off."""

    def __enter__(self):
        import signal

        self.old = {}
        if _main_thread():
            self.old = {sig: signal.signal(sig, self._first)
                        for sig in (signal.SIGINT, signal.SIGTERM)}
        return self

    def _first(self, signum, frame):
        _hold()
        _Held.by_guard = True
        raise KeyboardInterrupt

    def release(self) -> None:
        """Stop holding back (once the core files are in place): a Ctrl-C that came
        meanwhile is raised now."""
        if _Held.by_guard:
            _Held.by_guard = False
            if _unhold():
                raise KeyboardInterrupt

    def __exit__(self, *exc):
        import signal

        if _Held.by_guard:  # not released (a failure): put everything back, raise nothing
            _Held.by_guard = False
            _Held.depth = 1
            _unhold()
        for sig, h in self.old.items():
            signal.signal(sig, h if h is not None else signal.SIG_DFL)
        self.old = {}
        return False


def write_outputs(res: Results, out_dir: Path, *, session_name: str = "", design_file: str = "",
                  outputs: list[str] | None = None, extra: dict | None = None,
                  add_files: Callable[[Path, object, dict], None] | None = None,
                  owner: dict | None = None, force: bool = False, stage: Stage | None = None,
                  say: Callable[[str], None] | None = None,
                  interrupts: InterruptGuard | None = None) -> dict:
    """Write the outputs into ``out_dir`` (replacing the files an older combviz run wrote
    there, keeping anything else; a folder that is not combviz's, or another session's
    (``owner``, unless ``force``), is refused with an InputError, untouched).

    The files are assembled in ``stage`` (a ``combviz.outdir.Stage`` of ``out_dir``, made here
    when not given) and moved into place.  ``add_files(folder, wear, summary)``, when given,
    is called with the folder being assembled, the WearResult (or None) and the summary dict
    before summary.json is written: it may add files to the folder (the run's recording) and
    keys to the summary.  A run that was interrupted (``res.interrupted``) puts its
    summary.json, contacts.csv and timeseries.npz in place first (a Ctrl-C held back until
    they are), says so (``say``, default stderr), then writes the rest one by one."""
    out_dir = Path(out_dir)
    outputs = outputs or list(res.run.outputs)
    if stage is None:
        out_dir = check_dir(out_dir, "run", key=None, owner=owner, force=force,
                            writes=RUN_FILES)
        stage = Stage(out_dir, "run", owner=owner)
    try:
        # the fretting figures are computed once per Results (remembered on it:
        # combviz.wear.fretting.contact_fretting)
        summ = _write_files(res, stage, outputs, session_name=session_name,
                            design_file=design_file, extra=extra, add_files=add_files,
                            say=say or (lambda m: print(m, file=sys.stderr, flush=True)),
                            interrupts=interrupts)
    except BaseException:
        stage.abort()
        raise
    stage.close()
    return summ


def _write_files(res: Results, st: Stage, outputs: list[str], *, session_name: str,
                 design_file: str, extra: dict | None,
                 add_files: Callable[[Path, object, dict], None] | None,
                 say: Callable[[str], None], interrupts: InterruptGuard | None = None) -> dict:
    """The files of ``write_outputs``: written into ``st.tmp`` and committed, summary.json
    last; returns the summary."""
    tmp = st.tmp
    window = has_window(res)
    # the first Ctrl-C (it stopped the run, or it came while a finished run is written): the
    # summary and the time series are committed at once (Ctrl-C held back meanwhile), the
    # summary before the wear analysis (20 s for 16 s of the MS9E), then the rest one by one
    first = res.interrupted
    ctrl_c_while_writing = False

    def figures(wear, pending: bool) -> tuple[dict, list[dict]]:
        summ = summary(res, session_name=session_name, design_file=design_file, wear=wear,
                       wear_pending=wear is None and pending)
        if extra:
            summ.update(json_safe(extra))
        rows = contact_rows(res, wear, quick=wear is None and pending)
        if not window:
            _blank_means(summ, rows, no_window_note(res))
        if extra or not window:  # the verdict reads the band and the steady check
            with_verdict(summ)
        return summ, rows

    def core(pending: bool):
        wear = wear_result(res) if window and not pending else None
        summ, rows = figures(wear, pending)
        if "contacts" in outputs:
            atomic_write_text(tmp / "contacts.csv", contacts_csv(rows))
        if "timeseries" in outputs and not (tmp / "timeseries.npz").exists():
            # an interrupted run stores it uncompressed, with or without a window (compressing
            # 8 s of MS9E samples took 5-7 s: past the first Ctrl-C's 2 s)
            atomic_write(tmp / "timeseries.npz",
                         lambda p: save_timeseries(res, Path(p), stored=pending or first))
        return wear, summ

    def held_core():
        """The core files of an interrupted run, a further Ctrl-C held back from here until
        they are committed (released below; here only when writing them fails)."""
        held = _main_thread()
        if held:
            _hold()
        try:
            return (*core(window), held)
        except BaseException:
            _unhold()
            raise

    pending = False
    held = False  # Ctrl-C held back from here until the core files are committed
    if first:
        pending = window
        wear, summ, held = held_core()
    else:
        try:
            wear, summ = core(False)
        except KeyboardInterrupt:  # a first Ctrl-C while a finished run is written
            first = ctrl_c_while_writing = True
            pending = window
            wear, summ, held = held_core()
    core_files = [n for n in ("contacts.csv", "timeseries.npz") if (tmp / n).exists()]

    def maps():
        if wear is not None and wear.maps:
            from combviz.wear import write_maps

            atomic_write(tmp / "wear_maps.npz", lambda p: write_maps(wear, Path(p)))

    def full_wear():  # the wear analysis (the interval, contacts.csv's wear columns, the
        # maps), the fretting figures and the rubbing motion
        nonlocal wear
        wear = wear_result(res)
        full, rows = figures(wear, False)
        summ.clear()
        summ.update(full)
        if "contacts" in outputs:
            atomic_write_text(tmp / "contacts.csv", contacts_csv(rows))
        maps()

    def report():
        from combviz.run_report import write_run_report

        write_run_report(tmp, res, wear, summ)

    steps: list[tuple[str, Callable[[], None]]] = []  # the rest, in this order
    if pending:
        steps.append(("wear", full_wear))
    elif wear is not None and wear.maps:
        steps.append(("wear_maps.npz", maps))
    if window and "report" in outputs:  # every design (its own: the generic sections)
        steps.append(("report", report))
    if add_files is not None:
        steps.append(("recording.rrd", lambda: add_files(tmp, wear, summ)))

    def write_summary(data: dict, missing: list[str]) -> None:
        data = dict(data)
        if missing:
            data["incomplete"] = {
                "missing": missing,
                "note": "interrupted while the outputs were written: these are not in the "
                        "folder (wear: the wear figures, the inspection interval, "
                        "contacts.csv's wear columns, the slip shares, fretting energies and "
                        "rubbing motion; report: report.md, report.html and its figures)"}
        atomic_write_text(tmp / "summary.json", json.dumps(data, indent=2) + "\n")

    def step_files(name: str) -> list[str]:
        # the files in the folder being assembled (what is committed is moved out of it; the
        # recording streams there from the start: it is the recording step's)
        return sorted(p.name for p in tmp.iterdir() if not p.name.startswith(".")
                      and p.name != "summary.json"
                      and (p.name != "recording.rrd" or name == "recording.rrd"))

    def commit_core(k: int, done: list[str]) -> None:
        left = [n for n, _ in steps[k:]]
        with deferred_interrupts():
            write_summary(summ, left)
            st.commit(core_files + done + ["summary.json"], missing=left)
        say(f"combviz: interrupted: {st.out}/summary.json"
            + "".join(f", {n}" for n in core_files + done) + " written"
            + (" (without the wear yet)" if pending and k == 0 else "")
            + (f"; now writing {', '.join(left)} (Ctrl-C again stops this and keeps what is "
               "written)" if left else ""))

    done: list[str] = []  # the files of the steps completed (not committed yet)
    k = 0
    try:
        try:
            if first:
                commit_core(0, [])
        finally:
            if held:  # a Ctrl-C held back while the core was written: raised now
                held = False
                if _unhold():
                    raise KeyboardInterrupt
        if interrupts is not None:  # one held back since the first Ctrl-C: raised now
            interrupts.release()
        while k < len(steps):
            name, step = steps[k]
            if first:
                say(f"combviz: writing {name} ({k + 1}/{len(steps)})")
            try:
                step()
            except KeyboardInterrupt:
                if first:
                    raise
                # the first Ctrl-C, while a finished run is written: what is complete is
                # committed at once, then this step again and the rest
                first = ctrl_c_while_writing = True
                commit_core(k, done)
                done = []
                if name != "recording.rrd":  # this step's half: written again
                    for n in step_files(name):
                        _remove_quietly(tmp / n)
                continue
            new = step_files(name)
            k += 1
            if first:  # each step committed as it ends, the summary saying what is left
                left = [n for n, _ in steps[k:]]
                with deferred_interrupts():
                    write_summary(summ, left)
                    st.commit(new + ["summary.json"], missing=left)
            else:
                done = new
        # summary last: its presence marks a complete folder
        with deferred_interrupts() if first else contextlib.nullcontext():
            write_summary(summ, [])
            st.commit(None if not first else ["summary.json"])
    except KeyboardInterrupt:
        # a second Ctrl-C while the rest is written: what is committed is kept, the summary
        # and the marker name what is missing
        left = [n for n, _ in steps[k:]]
        say(f"combviz: interrupted again while writing: {st.out}/ keeps what is written; "
            f"missing: {', '.join(left) or 'nothing'}")
        raise
    if ctrl_c_while_writing:  # everything is written; the Ctrl-C still stops the command
        raise KeyboardInterrupt
    return summ


def _remove_quietly(p: Path) -> None:
    with contextlib.suppress(OSError):
        p.unlink()


def _blank_means(summ: dict, rows: list[dict], note: str) -> None:
    """A run stopped before its steady window has no window means: null, not 0.0."""
    means = [k for k in (rows[0] if rows else {}) if k.startswith("mean_")]
    for r in rows:
        r.update(dict.fromkeys(means))
    for d in (*summ["groups"].values(), *summ["contacts"].values()):
        for k in list(d):
            if k.startswith("mean_"):
                d[k] = None
    for d in summ["accelerometers"].values():
        d.update(dict.fromkeys(d))
    summ["steady"] = {**summ["steady"], "steady": False, "max_change": None, "note": note}
