"""``combviz cans``: the session at every can position of the machine's ring (gravity turns with
the can: ``installation.can_position`` 1..cans, 1 = 12 o'clock, clockwise looking
downstream), each position one Dask task.

Writes ``cans.csv`` (one row per can: position, clock angle, gravity in the can's frame, the
groups' mean loads, per wearing component (hula fingers, fuel nozzle, floating seal, liner
stops) its wear depth after the service hours, hours to its limit and severity, the can's
computed inspection interval and what sets it), ``cans.parquet``, ``cans.json`` (with the
severity rule), ``cans.md`` (which cans wear most and why) and ``can_ring.png``.

Names: the **service hours** S are the hours the wear is extrapolated to (the session's
``run.service_hours``: 8000 h for the MS9E, the field's present inspection interval); the
**computed inspection interval** of a can is the least hours to a wear limit at that can.
Severity of a component at a can, by its life (hours to the wear limit, or to wearing through
its part if sooner) against S: **severe** below
S (the limit is reached within the service hours), **mild** from S to 2 S, **light** from
2 S on (or nothing wears).

Gravity in a can's frame (combviz.combustor.build.gravity_vector): with the cant c and the
clock angle theta, g = g (sin c cos theta, -sin theta, -cos c cos theta) in (x along the liner
axis downstream, y, z the can's outward radial).  Its axial part pushes the liner onto the
loaded stop faces (+, downstream) or off them; its part across the axis hangs the liner's
collar on the fuel-nozzle spheres and presses the liner's aft end against the hula fingers
that face it (the can-frame clock angle of that direction names the hula group).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

from combviz.errors import InputError
from combviz.studies.evaluate import absolute_session
from combviz.studies.executor import Job, evaluate_jobs
from combviz.studies.study import Point, get_by_path, point_id
from combviz.studies.tables import flag_cell, flat_rows, write_csv, write_json, write_parquet

HULA = "hula_finger"
NOZZLE = "nozzle"
# (column prefix, component, label) of the wearing components reported per can
COMPONENTS = (
    ("hula", HULA, "hula seal (worst finger)"),
    ("nozzle", NOZZLE, "fuel nozzle"),
    ("floating_seal", "floating_seal", "floating seal"),
    ("liner_stop", "liner_stop", "liner stops"),
)
# groups whose mean load is reported per can
LOAD_GROUPS = ("nozzle_liner", "hula_top", "hula_side", "hula_bottom", "hula_oblique",
               "floating_seal", "liner_stops")
SEVERITY_RULE = ("severity by the part's life (hours to its wear limit, or to wearing through "
                 "the part if sooner; 'worn through' within S) against the service hours "
                 "S = {s:,.0f} h:\nsevere < S, mild S to 2 S ({s2:,.0f} h), light > 2 S")


def severity(hours: float | None, service_h: float) -> str:
    if hours is None:
        return "n/a"
    if hours < service_h:
        return "severe"
    if hours < 2 * service_h:
        return "mild"
    return "light"


def clock_angle_deg(position: int, cans: int) -> float:
    """Clockwise from 12 o'clock looking downstream."""
    return 360.0 * (position - 1) / cans


def clock_text(angle_deg: float) -> str:
    minutes = round(angle_deg / 360.0 * 12 * 60) % (12 * 60)
    h, m = divmod(minutes, 60)
    return f"{h or 12}:{m:02d}"


def gravity_in_can(g_m_s2) -> dict:
    """Gravity (x, y, z) in the can's frame -> its axial part (+ downstream, onto the loaded
    stop faces), its part across the liner axis and that part's clock angle in the can's
    frame (0 = the can's outward radial, clockwise looking downstream), with the hula group
    facing it."""
    from combviz.combustor.build import hula_group

    gx, gy, gz = (float(v) for v in g_m_s2)
    across = math.hypot(gy, gz)
    # radial(phi) = (0, -sin phi, cos phi): the direction (gy, gz) is at phi = atan2(-gy, gz)
    phi = math.atan2(-gy, gz) if across > 1e-9 else 0.0
    return {"gravity_axial_m_s2": gx, "gravity_across_m_s2": across,
            "gravity_across_clock_deg": math.degrees(phi) % 360.0,
            "gravity_faces": hula_group(phi) if across > 1e-9 else None}


def can_jobs(session_path: Path, *,
             run: dict | None = None) -> tuple[list[Job], int, float]:  # pragma: no mutate block
    from combviz.design.load import load_session, read_toml

    session_path = Path(session_path)
    sess = load_session(session_path, install=False)  # each can installs in its own task
    inst = sess.raw_design.get("installation")
    if sess.raw_design.get("template") != "combustor" or not isinstance(inst, dict):
        raise InputError("not a combustor session: the can ring needs a combustor template design "
                         "with [installation]", file=str(session_path),
                         expected="a session of a combustor design (e.g. ms9e)")
    cans = get_by_path(sess.raw_design, "installation.cans")
    cans = int(cans) if isinstance(cans, int) else 14
    raw = absolute_session(read_toml(session_path), session_path.parent)
    token = hashlib.sha1(json.dumps([raw, run or {}], sort_keys=True, default=str).encode()
                         ).hexdigest()[:12]
    jobs = []
    for k in range(1, cans + 1):
        values = {"installation.can_position": float(k)}
        pt = Point(point_id(token, values, index=k, prefix="can"), k, values)
        task = {"session": raw, "overrides": {"installation.can_position": k}, "run": run or {},
                "name": session_path.stem, "label": f"{session_path} (can {k})"}
        ang = clock_angle_deg(k, cans)
        jobs.append(Job(pt, task, extra={"position": k, "clock_angle_deg": ang,
                                         "clock": clock_text(ang)}))
    service_h = float(sess.run.service_h)
    return jobs, cans, service_h


def can_rows(records: list[dict], service_h: float) -> list[dict]:
    rows = []
    for rec in sorted(records, key=lambda r: r["position"]):
        r = rec["result"]
        comps = r.get("components") or {}
        groups = r.get("groups") or {}
        sb = r.get("set_by") or {}
        row = {"position": rec["position"], "clock_angle_deg": rec["clock_angle_deg"],
               "clock": rec["clock"]}
        g = r.get("gravity_m_s2")
        row.update(gravity_in_can(g) if g else dict.fromkeys(
            ("gravity_axial_m_s2", "gravity_across_m_s2", "gravity_across_clock_deg",
             "gravity_faces")))
        for grp in LOAD_GROUPS:
            row[f"{grp}_load_n"] = (groups.get(grp) or {}).get("load_n")
        for prefix, cname, _ in COMPONENTS:
            c = comps.get(cname) or {}
            row[f"{prefix}_wear_depth_mm"] = c.get("wear_depth_mm")
            if prefix == "hula":
                row["hula_worst_finger"] = c.get("worst_junction")
            row[f"{prefix}_hours_to_limit"] = c.get("hours_to_limit")
            # its life: the hours to its limit or to wearing through its part, whichever is first
            row[f"{prefix}_life_h"] = c.get("life_h", c.get("hours_to_limit"))
            row[f"{prefix}_severity"] = severity(row[f"{prefix}_life_h"], service_h)
            # the depth above is clipped at the part; a part worn through says when
            row[f"{prefix}_worn_through_at_h"] = (c.get("worn_through_at_h")
                                                  if c.get("worn_through") else None)
            if c.get("worn_through"):
                row[f"{prefix}_severity"] = "worn through"
            row[f"{prefix}_limit_mm"] = c.get("limit_mm")
        v = r.get("verdict") or {}
        row.update({
            "service_hours": service_h,
            "depth_basis": r.get("depth_basis"),
            "inspection_interval_h": r.get("inspection_interval_h"),
            "interval_set_by": sb.get("component"),
            "severity": severity(r.get("inspection_interval_h"), service_h),
            "error": r.get("error"),
            # the can's own verdict and validity flags (combviz.verdict)
            "verdict": v.get("line"), "valid": v.get("valid"), "flags": flag_cell(v.get("flags")),
        })
        for prefix, cname, _ in COMPONENTS:
            if row[f"{prefix}_severity"] == "n/a" and not r.get("error") and cname in comps:
                row[f"{prefix}_severity"] = "light"  # no limit reached at all: nothing wears
        rows.append(row)
    return rows


def _pct(x: float | None, ref: float | None) -> str:  # pragma: no mutate block
    if x is None or ref is None or ref == 0:
        return "-"
    return f"{100 * (x - ref) / abs(ref):+.0f} %"


def explain(rows: list[dict], service_h: float) -> list[str]:  # pragma: no mutate block
    """cans.md: per can the gravity in its frame against the loads; which cans wear most and
    why (the groups whose load departs most from the ring mean at those cans)."""
    ok = [r for r in rows if not r.get("error")]
    lines = ["# Wear around the ring of cans", "",
             f"Service hours S = {service_h:,.0f} h (the hours the wear is extrapolated to); "
             "the computed inspection interval of a can is its least hours to a wear limit.", ""]
    if not ok:
        return [*lines, "No can computed.", ""]
    mean = {grp: _mean([r.get(f"{grp}_load_n") for r in ok]) for grp in LOAD_GROUPS}
    head = ["can", "clock", "g axial m/s² (+ onto the stops)", "g across m/s²",
            "g across faces", *[f"{g} load N" for g in LOAD_GROUPS if mean[g] is not None],
            "computed inspection interval h", "set by", "flags"]
    lines += ["## Gravity in each can's frame and the loads", "",
              "Gravity's part along the liner axis adds to (+) or takes from (−) the pressure "
              "load on the loaded stop faces; its part across the axis hangs the collar on the "
              "fuel-nozzle spheres and presses the liner's aft end on the hula fingers facing "
              "it (named by their group; the TP sagging onto the liner presses on the opposite "
              "ones).", "",
              "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in ok:
        cells = [str(r["position"]), r["clock"], _num(r.get("gravity_axial_m_s2"), ".2f"),
                 _num(r.get("gravity_across_m_s2"), ".2f"),
                 f"{r.get('gravity_faces') or '-'} "
                 f"({_num(r.get('gravity_across_clock_deg'), '.0f')}°)"]
        cells += [f"{_num(r.get(f'{g}_load_n'), '.1f')} ({_pct(r.get(f'{g}_load_n'), mean[g])})"
                  for g in LOAD_GROUPS if mean[g] is not None]
        cells += [_num(r.get("inspection_interval_h"), ",.0f"), r.get("interval_set_by") or "-",
                  r.get("flags") or "-"]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", "Loads: the group's mean load at the can (change from the ring mean).", ""]
    lines += verdict_lines(ok)
    lines += ["## Which cans wear most, and why", ""]
    for prefix, _cname, label in COMPONENTS:
        vals = [r for r in ok if isinstance(r.get(f"{prefix}_life_h"), int | float)]
        if not vals:
            continue
        vals.sort(key=lambda r: r[f"{prefix}_life_h"])
        worst, best = vals[0], vals[-1]
        lines.append(
            f"- **{label}**: shortest life at can {worst['position']} ({worst['clock']}, "
            f"{_num(worst[f'{prefix}_life_h'], ',.0f')} h), longest at can "
            f"{best['position']} ({best['clock']}, {_num(best[f'{prefix}_life_h'], ',.0f')}"
            f"{'' if math.isinf(best[f'{prefix}_life_h']) else ' h'}). "
            f"At can {worst['position']}: {_why(worst, mean)}.")
    short = sorted((r for r in ok if isinstance(r.get("inspection_interval_h"), int | float)),
                   key=lambda r: r["inspection_interval_h"])
    if short:
        lines += ["", "Cans by computed inspection interval (shortest first): "
                  + ", ".join(f"{r['position']} ({_num(r['inspection_interval_h'], ',.0f')} h, "
                              f"{r.get('interval_set_by') or '-'})" for r in short) + "."]
    return [*lines, ""]


def verdict_lines(rows: list[dict]) -> list[str]:
    """cans.md's verdict of each can (combviz.verdict: its line and its validity flags)."""
    out = ["## Verdict of each can", ""]
    for r in rows:
        out.append(f"- can {r['position']} ({r['clock']}): {r.get('verdict') or '-'}"
                   + (f"; flags: {r['flags']}" if r.get("flags") else ""))
    return [*out, ""]


def _why(r: dict, mean: dict) -> str:  # pragma: no mutate block
    g = (f"gravity {_num(r.get('gravity_axial_m_s2'), '+.2f')} m/s² along the liner axis and "
         f"{_num(r.get('gravity_across_m_s2'), '.2f')} m/s² across it towards the "
         f"{r.get('gravity_faces') or '-'} fingers")
    moves = []
    for grp in LOAD_GROUPS:
        x, ref = r.get(f"{grp}_load_n"), mean.get(grp)
        if x is None or not ref:
            continue
        moves.append(((x - ref) / abs(ref), grp))
    moves.sort(key=lambda m: -abs(m[0]))
    parts = [f"{grp} load {'rises' if d > 0 else 'falls'} {100 * abs(d):.0f} %"
             for d, grp in moves[:3] if abs(d) >= 0.005]
    return g + ("; against the ring mean, " + ", ".join(parts) if parts
                else "; the loads stay within 0.5 % of the ring mean")


def _mean(vals) -> float | None:  # pragma: no mutate block
    v = [x for x in vals if isinstance(x, int | float)]
    return sum(v) / len(v) if v else None


def _num(x, fmt: str) -> str:  # pragma: no mutate block
    if isinstance(x, int | float) and math.isinf(x):
        return "never"
    return format(x, fmt) if isinstance(x, int | float) and math.isfinite(x) else "-"


def _import_plots() -> None:  # pragma: no mutate block
    import contextlib

    with contextlib.suppress(Exception):  # an import that fails here fails again where used
        import combviz.studies.plots  # noqa: F401


def session_file_owner(path: str | Path) -> dict:
    """The owner of a study folder made from one session file (cans, frequency-sweep): the
    file (outdir.session_owner), named by its ``name`` (read without loading the design; a
    file that is not a readable table is refused later, where it is loaded)."""
    from combviz.design.load import read_toml
    from combviz.errors import CombvizError
    from combviz.outdir import session_owner

    try:
        name = read_toml(Path(path)).get("name") or ""
    except (CombvizError, OSError, AttributeError):
        name = ""
    return session_owner(path, str(name))


def run_cans(session_path: str | Path, out_dir: str | Path, *, scheduler: str | None = None,
             workers: int | None = None, resume: bool = False, quiet: bool = False,
             run: dict | None = None, fresh: bool = False,
             force: bool = False, named: bool = False) -> dict:  # pragma: no mutate block
    import threading

    from combviz.fileio import atomic_write, atomic_write_text
    from combviz.outdir import check_dir, study_dir

    session_path = Path(session_path)
    own = {"owner": session_file_owner(session_path), "force": force}
    if named:  # out_dir came from the session's name (cmd_cans), not from --out
        own.update(key="name", file=session_path)
    out = check_dir(out_dir, "cans", **own)
    from combviz.studies.store import check_rerun

    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)
    jobs, cans, service_h = can_jobs(session_path, run=run)
    # the ring figure's imports (matplotlib, about 1 s) while the cans compute, not after
    plots_import = threading.Thread(target=_import_plots, daemon=True)
    plots_import.start()
    with study_dir(out, "cans", **own):
        records, stats = evaluate_jobs(jobs, out / "results.jsonl", scheduler=scheduler,
                                       workers=workers, resume=resume, fresh=fresh,
                                       label="cans",
                                       quiet=quiet)
    plots_import.join()
    from combviz.studies.plots import can_ring
    rows = can_rows(records, service_h)
    write_csv(rows, out / "cans.csv")
    write_parquet(flat_rows(records, []), out / "cans.parquet")
    rule = SEVERITY_RULE.format(s=service_h, s2=2 * service_h)
    ok = [r for r in rows if not r["error"]]

    def worst(key):
        vals = [r for r in ok if isinstance(r.get(key), int | float)]
        return [r["position"] for r in sorted(vals, key=lambda r: r[key])]

    report = {
        "session": str(session_path), "cans": cans, "service_hours": service_h,
        "severity_rule": rule, "points": stats.total, "computed": stats.done,
        "skipped": stats.skipped, "failed": sum(1 for r in rows if r["error"]),
        "interrupted": stats.interrupted, "wall_s": stats.wall_s, "lost": stats.lost,
        "by_hula_hours": worst("hula_life_h"),
        "by_nozzle_hours": worst("nozzle_life_h"),
        "by_floating_seal_hours": worst("floating_seal_life_h"),
        "by_liner_stop_hours": worst("liner_stop_life_h"),
        "by_interval": worst("inspection_interval_h"),
        # the rankings hold every computed can; these cans' figures do not stand (their flags)
        "not_valid": [r["position"] for r in ok if r.get("valid") is False],
        "cans_table": rows,
    }
    write_json(report, out / "cans.json")
    atomic_write_text(out / "cans.md", "\n".join(explain(rows, service_h)))
    if rows:
        fig = can_ring(rows, service_h=service_h, thresholds=rule,
                       title=f"{session_path.stem}: wear of every component that can set the "
                             "inspection interval, around the ring")
        # zlib level 1: the same pixels, a third of the level-6 default's CPU
        atomic_write(out / "can_ring.png", lambda tmp: fig.savefig(
            tmp, format="png", dpi=120, pil_kwargs={"compress_level": 1}))
    from combviz.report.study_reports import write_cans_report

    write_cans_report(out, report, records)  # report.md, report.html
    report["stats"] = stats
    return report
