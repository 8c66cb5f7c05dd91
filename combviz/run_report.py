"""Glue between a run (Results + WearResult + summary) and the report / comparison writers."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np


def interval_text(set_by) -> str | None:
    """'nozzle_liner (component nozzle, junction nozzle_liner)' from the wear result's dict."""
    if set_by is None or isinstance(set_by, str):
        return set_by
    group = set_by.get("group") or set_by.get("junction") or "?"
    if set_by.get("applied") == "component":  # the component's depth over its footprint
        n = len(set_by.get("junctions") or [])
        extra = [f"component {set_by.get('component')} over its {n} junction{'s' * (n != 1)}",
                 f"worst junction {set_by.get('junction')}"]
    else:
        extra = [f"{k} {set_by[k]}" for k in ("component", "junction") if set_by.get(k)]
    text = f"{group} ({', '.join(extra)})" if extra else group
    if set_by.get("worn_through") or set_by.get("set_by") == "worn_through":
        from combviz.wear.life import through_text

        text += "; " + through_text(set_by.get("worn_through_at_h")
                                    or set_by.get("hours_to_wear_through"))
    return text


def report_summary(summary: dict, design) -> dict:
    """The summary as the report writers read it (interval_set_by as text, masses, assumptions)."""
    s = dict(summary)
    s["interval_set_by"] = interval_text(summary.get("interval_set_by"))
    s["inspection_intervals"] = {
        b: {"hours": iv.get("hours"), "set_by": interval_text(iv.get("set_by"))}
        for b, iv in (summary.get("inspection_intervals") or {}).items()}
    meta = design.meta or {}
    s["masses_kg"] = meta.get("masses_kg") or {n: b.mass_kg for n, b in design.bodies.items()}
    s["bodies_table"] = bodies_table(design)
    # each assumption with its reason: the design file's "assumed" values, then what combviz
    # derived from them while building the design (the template's own notes)
    assumptions: list = design_assumptions(summary.get("design_file"))
    mark_calibrated(assumptions, summary.get("calibration"))
    assumptions += [{"key": None, "value": None, "reason": str(a), "calibrated": False,
                     "file": "derived by the combustor template"}
                    for a in meta.get("assumptions") or []]
    s["assumptions"] = assumptions
    if "can_position" in meta:
        op = dict(s.get("operating_point") or {})
        op["can position"] = f"{meta['can_position']} ({meta.get('clock_angle_deg', 0):.1f} deg clockwise from 12 o'clock)"
        s["operating_point"] = op
    return s


def mark_calibrated(assumptions: list[dict], calibration: dict | None) -> None:
    """An assumption is "calibrated" only when the run's calibration sets it (its key, or an
    element of it: ``misalignment.tp_bore_offset_m.1``); one the design file calls calibrated
    that the calibration does not set says so (``calibrated_claim``) and is not calibrated."""
    keys = set((calibration or {}).get("keys") or [])
    for a in assumptions:
        k = a.get("key")
        if not k:
            continue
        sets = any(c == k or c.startswith(k + ".") for c in keys)
        if a.get("calibrated") and not sets:
            a["calibrated_claim"] = True
        a["calibrated"] = sets


def bodies_table(design) -> list[dict]:
    """Every body of the design: mass, centre of mass, the inertia tensor about the COM in
    assembly axes (kg m^2, I_xy = -integral of x y dm) and its principal moments."""
    import numpy as np

    out = []
    for name, b in design.bodies.items():
        t = np.asarray(b.inertia_tensor_assembly(), float)
        out.append({"body": name, "mass_kg": float(b.mass_kg),
                    "com_m": [float(x) for x in b.com_m],
                    "inertia_kg_m2": {"xx": t[0, 0], "yy": t[1, 1], "zz": t[2, 2],
                                      "xy": t[0, 1], "xz": t[0, 2], "yz": t[1, 2]},
                    "principal_kg_m2": [float(x) for x in np.linalg.eigvalsh(t)],
                    "note": b.note or ""})
    return out


def write_run_report(out_dir: Path, res, wear, summary: dict) -> Path | None:
    """report.md + report.html + PNGs of a run: the combustor sections for a design with hula
    fingers (finger_NN contacts), the generic ones for any other design (``wear`` None: a
    design without wear specs)."""
    from combviz.report import write_report

    fingers = [r for r in (wear.contacts if wear is not None else [])
               if r["contact"].startswith("finger_")]
    if not fingers:
        return write_design_report(out_dir, res, wear, summary)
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


def write_design_report(out_dir: Path, res, wear, summary: dict) -> Path:
    """The generic report of a design of one's own (no hula fingers): what ran, the installed
    state when there is one, bodies, the group table (load, slip velocity, L·V, depth, limit,
    hours), the components and what sets the interval, the wear maps the design has (the
    deepest contact's), the load and rubbing velocity of the contact that wears most (of the
    most loaded one when nothing wears), the assumptions and the warnings.  Without wear specs
    no figure is drawn (nothing to map; the report stays text, and cheap)."""
    from combviz.report import write_report

    worst, worst_map, series, map_contact = None, None, None, None
    if wear is not None and not wear.empty:
        vols = {r["contact"]: float(r.get("wear_volume_mm3") or 0.0) for r in wear.contacts}
        worst = max(vols, key=vols.get) if vols else None
        maps = {k: m for k, m in wear.maps.items() if not m.get("part") and np.size(m["depth_m"])}
        if maps:  # the deepest map the design has, named by the contact on it that wears most
            key = max(maps, key=lambda k: float(np.nanmax(maps[k]["depth_m"])))
            worst_map = dict(maps[key])
            on = [c for c in worst_map.get("contacts") or [] if c in vols] or [key]
            map_contact = max(on, key=lambda c: vols.get(c, 0.0))
        if worst in res.contact_names:
            i = res.contact_index(worst)
            series = {"t_s": res.t_s, "load_n": res.load_n[:, i], "name": worst,
                      "rubbing_velocity_m_s": np.linalg.norm(res.rubbing_velocity_m_s[:, i],
                                                             axis=1)}
    title = f"{res.design.name or 'combviz'} - {summary.get('session', '')}"
    return write_report(out_dir, summary=report_summary(summary, res.design),
                        finger_volumes_mm3={}, worst_finger=map_contact or worst or "",
                        worst_map=worst_map,
                        finger1_series=series, title=title,
                        wear_maps=wear.maps if wear is not None else None)


# --------------------------------------------------------------------------- assumptions

_KEY_LINE = re.compile(r"^\s*([A-Za-z0-9_\"'.-]+)\s*=\s*(.*?)\s*(?:#\s*(.*))?$")
_TABLE = re.compile(r"^\s*\[+\s*([^\]]+?)\s*\]+\s*(?:#.*)?$")
NO_REASON = "no reason stated in the design file"


def _split_value_comment(rest: str) -> tuple[str, str | None]:
    """'"44.8 lb"  # reference (20.3 kg)' -> ('"44.8 lb"', 'reference (20.3 kg)'), minding
    '#' inside strings."""
    quote = None
    for i, ch in enumerate(rest):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            return rest[:i].strip(), rest[i + 1:].strip()
    return rest.strip(), None


def _file_assumptions(path: Path) -> tuple[dict[str, dict], str | None]:
    """key path -> {key, value, reason, calibrated} of every line of a design file marked
    "assumed" in its comment, and the design it extends (or None)."""
    out: dict[str, dict] = {}
    table = ""
    extends = None
    block: list[str] = []  # the comment lines just above a key (its derivation)
    last: dict | None = None  # the entry a continuation comment belongs to
    for raw in path.read_text(encoding="utf-8").splitlines():
        line = raw.strip()
        if not line:
            block, last = [], None
            continue
        if line.startswith("#"):
            text = line.lstrip("#").strip()
            if last is not None and raw.startswith((" ", "\t")):  # a continued comment
                last["reason"] = f"{last['reason']} {text}".strip()
            else:
                block.append(text)
                last = None
            continue
        m = _TABLE.match(line)
        if m and "=" not in line.split("]")[0]:
            table, block, last = m.group(1).strip(), [], None
            continue
        if "=" not in line:
            continue
        key, rest = line.split("=", 1)
        key = key.strip().strip("\"'")
        value, comment = _split_value_comment(rest)
        if not table and key == "extends":
            extends = value.strip("\"'")
        last = None
        if comment and re.search(r"\bassumed\b", comment, re.I):
            head = re.match(r"^(.*?)\bassumed\b\s*[:;,]?\s*(.*)$", comment, re.I | re.S)
            # "assumed: why" -> why; "mu assumed; ..." keeps its subject: the whole comment
            reason = head.group(2) if not head.group(1).strip() else comment
            calibrated = bool(re.search(r"\bcalibrated\b", reason, re.I))
            if re.search(r"derivation above", reason, re.I) and block:
                reason = re.sub(r"\(?derivation above\)?[;,]?\s*", "", reason, flags=re.I).strip()
                reason = (" ".join(block) + (f"; {reason}" if reason else "")).strip()
            if not reason or reason.lower().startswith(("(", ";")) and len(reason) < 3:
                reason = ""
            if comment.lower().startswith("reference") and not reason:
                continue
            full = f"{table}.{key}" if table else key
            last = out[full] = {"key": full, "value": value if len(value) <= 60 else
                                value[:57] + "...", "reason": reason or NO_REASON,
                                "calibrated": calibrated}
        if not comment:
            block = []
        elif not re.search(r"derivation above", comment, re.I):
            block = []
    return out, extends


def design_assumptions(design_file: str | Path | None) -> list[dict]:
    """The assumptions a design file states: every value marked "assumed", with its reason
    from the file (the comment beside it, the derivation above it, a continued comment), the
    value as written and whether a calibration replaces it; a design that ``extends`` another
    takes the base's assumptions it does not restate.  [] when the file cannot be read."""
    from combviz.design.load import builtin_designs

    if not design_file:
        return []
    path = Path(design_file)
    seen: set[Path] = set()
    layers: list[dict[str, dict]] = []
    while path is not None and path.is_file() and path.resolve() not in seen:
        seen.add(path.resolve())
        entries, ext = _file_assumptions(path)
        for e in entries.values():
            e["file"] = path.name
        layers.append(entries)
        if ext is None:
            break
        nxt = builtin_designs().get(ext)
        path = nxt if nxt is not None else (path.parent / ext if ext.endswith(".toml")
                                            else path.parent / f"{ext}.toml")
    merged: dict[str, dict] = {}
    for entries in reversed(layers):  # the base first, what extends it on top
        merged.update(entries)
    return list(merged.values())
