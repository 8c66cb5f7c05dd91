"""Glue between a run (Results + WearResult + summary) and the report / comparison writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def interval_text(set_by) -> str | None:
    """'nozzle_liner (component nozzle, junction nozzle_liner)' from the wear result's dict."""
    if set_by is None or isinstance(set_by, str):
        return set_by
    group = set_by.get("group") or set_by.get("junction") or "?"
    if set_by.get("applied") == "component":  # the component's depth over its footprint
        n = len(set_by.get("junctions") or [])
        extra = [f"component {set_by.get('component')} over its {n} junctions",
                 f"worst junction {set_by.get('junction')}"]
    else:
        extra = [f"{k} {set_by[k]}" for k in ("component", "junction") if set_by.get(k)]
    return f"{group} ({', '.join(extra)})" if extra else group


def report_summary(summary: dict, design) -> dict:
    """The summary as the report writers read it (interval_set_by as text, masses, assumptions)."""
    s = dict(summary)
    s["interval_set_by"] = interval_text(summary.get("interval_set_by"))
    s["inspection_intervals"] = {
        b: {"hours": iv.get("hours"), "set_by": interval_text(iv.get("set_by"))}
        for b, iv in (summary.get("inspection_intervals") or {}).items()}
    meta = design.meta or {}
    s["masses_kg"] = meta.get("masses_kg") or {n: b.mass_kg for n, b in design.bodies.items()}
    assumptions = list(meta.get("assumptions") or [])
    if meta.get("template") == "combustor":
        assumptions.insert(0, "values not given by the reference are assumed and marked so in the "
                              "design file; see its comments")
    s["assumptions"] = assumptions
    if "can_position" in meta:
        op = dict(s.get("operating_point") or {})
        op["can position"] = f"{meta['can_position']} ({meta.get('clock_angle_deg', 0):.1f} deg clockwise from 12 o'clock)"
        s["operating_point"] = op
    return s


def write_run_report(out_dir: Path, res, wear, summary: dict) -> Path | None:
    """report.md + PNGs for a run whose design has hula fingers (finger_NN contacts)."""
    from combviz.report import write_report

    fingers = [r for r in wear.contacts if r["contact"].startswith("finger_")]
    if not fingers:
        return None
    volumes = {r["contact"]: float(r.get("wear_volume_mm3") or 0.0) for r in fingers}
    worst = max(volumes, key=volumes.get)
    worst_map = None
    for key, m in wear.maps.items():
        if worst in (m.get("contacts") or []) and key.startswith("finger"):
            worst_map = dict(m)  # with its "part" (combviz.wear.partmaps) when it has one
            break
    series = None
    if "finger_01" in res.contact_names:
        i = res.contact_index("finger_01")
        series = {"t_s": res.t_s, "load_n": res.load_n[:, i],
                  "rubbing_velocity_m_s": np.linalg.norm(res.rubbing_velocity_m_s[:, i], axis=1),
                  "name": "finger_01"}
    title = f"{res.design.name or 'combviz'} - {summary.get('session', '')}"
    return write_report(out_dir, summary=report_summary(summary, res.design),
                        finger_volumes_mm3=volumes, worst_finger=worst, worst_map=worst_map,
                        finger1_series=series, title=title, wear_maps=wear.maps)
