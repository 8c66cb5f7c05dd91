"""``combviz cans``: the session at every can position of the machine's ring (gravity turns with
the can: ``installation.can_position`` 1..cans, 1 = 12 o'clock, clockwise looking
downstream), each position one Dask task.

Writes ``cans.csv`` (one row per can: position, clock angle, hula-seal and fuel-nozzle wear
depth at the service hours and hours to limit, their severity, the can's inspection interval
and what sets it), ``cans.parquet``, ``cans.json`` (with the thresholds) and ``can_ring.png``.

Severity of a component at a can, by its hours to the wear limit against the inspection
interval I (the session's service hours, 8000 h for the MS9E): **severe** below I (the limit
is reached before the inspection), **mild** from I to 2 I (the next interval), **light** from
2 I on.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from combviz.errors import InputError
from combviz.studies.evaluate import absolute_session
from combviz.studies.executor import Job, evaluate_jobs
from combviz.studies.study import Point, get_by_path, point_id
from combviz.studies.tables import flat_rows, write_csv, write_json, write_parquet

HULA = "hula_finger"
NOZZLE = "nozzle"
SEVERITY_RULE = ("severity by hours to the wear limit against the inspection interval "
                 "I = {i:,.0f} h:\nsevere < I, mild I to 2 I ({i2:,.0f} h), light > 2 I")


def severity(hours: float | None, interval_h: float) -> str:
    if hours is None:
        return "n/a"
    if hours < interval_h:
        return "severe"
    if hours < 2 * interval_h:
        return "mild"
    return "light"


def clock_angle_deg(position: int, cans: int) -> float:
    """Clockwise from 12 o'clock looking downstream."""
    return 360.0 * (position - 1) / cans


def clock_text(angle_deg: float) -> str:
    minutes = round(angle_deg / 360.0 * 12 * 60) % (12 * 60)
    h, m = divmod(minutes, 60)
    return f"{h or 12}:{m:02d}"


def can_jobs(session_path: Path, *, run: dict | None = None) -> tuple[list[Job], int, float]:
    from combviz.spec.load import load_session, read_toml

    session_path = Path(session_path)
    sess = load_session(session_path)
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


def can_rows(records: list[dict], interval_h: float) -> list[dict]:
    rows = []
    for rec in sorted(records, key=lambda r: r["position"]):
        r = rec["result"]
        comps = r.get("components") or {}
        hula, noz = comps.get(HULA) or {}, comps.get(NOZZLE) or {}
        sb = r.get("set_by") or {}
        row = {
            "position": rec["position"], "clock_angle_deg": rec["clock_angle_deg"],
            "clock": rec["clock"],
            "hula_wear_depth_mm": hula.get("wear_depth_mm"),
            "hula_worst_finger": hula.get("worst_junction"),
            "hula_hours_to_limit": hula.get("hours_to_limit"),
            "hula_severity": severity(hula.get("hours_to_limit"), interval_h),
            "nozzle_wear_depth_mm": noz.get("wear_depth_mm"),
            "nozzle_hours_to_limit": noz.get("hours_to_limit"),
            "nozzle_severity": severity(noz.get("hours_to_limit"), interval_h),
            "hula_limit_mm": hula.get("limit_mm"), "nozzle_limit_mm": noz.get("limit_mm"),
            "inspection_interval_h": r.get("inspection_interval_h"),
            "interval_set_by": sb.get("component"),
            "severity": severity(r.get("inspection_interval_h"), interval_h),
            "error": r.get("error"),
        }
        for side in ("hula", "nozzle"):
            if row[f"{side}_severity"] == "n/a" and not r.get("error"):
                row[f"{side}_severity"] = "light"  # no limit reached at all: nothing wears
        rows.append(row)
    return rows


def run_cans(session_path: str | Path, out_dir: str | Path, *, scheduler: str | None = None,
             workers: int | None = None, resume: bool = False, quiet: bool = False,
             run: dict | None = None) -> dict:
    from combviz.fileio import atomic_save_figure
    from combviz.studies.plots import can_ring

    session_path = Path(session_path)
    out = Path(out_dir)
    jobs, cans, interval_h = can_jobs(session_path, run=run)
    records, stats = evaluate_jobs(jobs, out / "results.jsonl", scheduler=scheduler,
                                   workers=workers, resume=resume, label="cans", quiet=quiet)
    rows = can_rows(records, interval_h)
    write_csv(rows, out / "cans.csv")
    write_parquet(flat_rows(records, []), out / "cans.parquet")
    rule = SEVERITY_RULE.format(i=interval_h, i2=2 * interval_h)
    ok = [r for r in rows if not r["error"]]

    def worst(key):
        vals = [r for r in ok if isinstance(r.get(key), int | float)]
        return [r["position"] for r in sorted(vals, key=lambda r: r[key])]

    report = {
        "session": str(session_path), "cans": cans, "interval_h": interval_h,
        "severity_rule": rule, "points": stats.total, "computed": stats.done,
        "skipped": stats.skipped, "failed": sum(1 for r in rows if r["error"]),
        "interrupted": stats.interrupted, "wall_s": stats.wall_s, "lost": stats.lost,
        "by_hula_hours": worst("hula_hours_to_limit"),
        "by_nozzle_hours": worst("nozzle_hours_to_limit"),
        "by_interval": worst("inspection_interval_h"),
        "cans_table": rows,
    }
    write_json(report, out / "cans.json")
    if rows:
        fig = can_ring(rows, interval_h=interval_h, thresholds=rule,
                       title=f"{session_path.stem}: hula-seal and fuel-nozzle wear around the ring")
        atomic_save_figure(fig, out / "can_ring.png")
    report["stats"] = stats
    return report

