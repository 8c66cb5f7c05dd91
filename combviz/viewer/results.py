"""Run figures -> what the viewer shows: the group table (HTML and CSV), the inspection
interval, changes against a pinned baseline.  Pure functions of a run summary
(``combviz.outputs.summary``); no viser, tested without a server."""

from __future__ import annotations

import csv
import html
import io
import math
from typing import Any

# (row key, column title, summary key, factor to the display unit, better when lower?)
COLUMNS = (
    ("load_n", "L (N)", "mean_load_n", 1.0, True),
    # V_rub: the contact points' relative velocity (what the live chart plots); L·V is on the
    # slip velocity, Archard's (a stuck group has V_rub > 0 and L·V = 0)
    ("v_mm_s", "V_rub (mm/s)", "mean_rubbing_velocity_m_s", 1e3, True),
    ("lv_w", "L·V_slip (W)", "mean_lv_w", 1.0, True),
    ("depth_mm", "wear depth (mm)", "wear_depth_mm", 1.0, True),
    # the worst junction's depth (the sensitivity of the verdict) and the limit beside them
    ("worst_mm", "worst junction (mm)", "max_wear_depth_mm", 1.0, True),
    ("limit_mm", "limit (mm)", "limit_mm", 1.0, False),
    # the group's life: hours to its limit, or to wearing through its part if that is first
    ("hours_to_limit", "hours to limit", "hours_to_limit", 1.0, False),
)


OPEN = "open"  # what a velocity cell of a group that never closes reads


def group_rows(summary: dict) -> list[dict[str, Any]]:
    """One row per group: L, V, L·V, wear depth at the service hours, hours to the limit, driver
    (the summary's groups: combviz.figures, per junction); ``state`` "open" for a group none of
    whose junctions ever closes (its V is None and reads "open")."""
    from combviz.report._util import key_name
    from combviz.verdict import life, verdict

    v_all = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else None
    if v_all is None and summary.get("groups"):
        v_all = verdict(summary)
    fl = (v_all or {}).get("flags") or []
    rows = []
    for g, v in (summary.get("groups") or {}).items():
        row: dict[str, Any] = {"group": g, "label": key_name(g) or g,
                               "state": v.get("state") or "closed"}
        for key, _, skey, factor, _ in COLUMNS:
            x = life(v)["hours"] if key == "hours_to_limit" else v.get(skey)
            row[key] = None if x is None else float(x) * factor
        row["worst_junction"] = v.get("worst_junction")
        row["driver"] = v.get("driver")
        comps = set(v.get("components") or [])  # its components' flags (past limit, worn ...)
        row["flags"] = [f["code"] for f in fl if f.get("where") in comps]
        rows.append(row)
    return rows


def _cell(r: dict, key: str, system: str = "SI") -> str:
    if key == "v_mm_s" and r[key] is None and r.get("state") == OPEN:
        return OPEN
    from combviz.viewer import unitsys as us

    return us.table_cell(r[key], key, system, fmt)


def interval(summary: dict) -> dict[str, Any]:
    """The inspection interval (h or None), and what sets it (junction, group, component)."""
    by = summary.get("interval_set_by") or {}
    return {"hours": summary.get("inspection_interval_h"), "junction": by.get("junction"),
            "group": by.get("group"), "component": by.get("component"),
            "contacts": list(by.get("contacts") or []), "limit_mm": by.get("limit_mm")}


def change_pct(value: float | None, base: float | None) -> float | None:
    """(value - base) / |base| in %; None when either is missing or the base is zero."""
    if value is None or base is None or not math.isfinite(value) or not math.isfinite(base):
        return None
    if base == 0:
        return None
    return 100.0 * (value - base) / abs(base)


def changes(rows: list[dict], baseline: list[dict]) -> dict[str, dict[str, float | None]]:
    """Per group and column, the change against the baseline rows in %."""
    base = {r["group"]: r for r in baseline}
    out: dict[str, dict[str, float | None]] = {}
    for r in rows:
        b = base.get(r["group"])
        out[r["group"]] = {k: (change_pct(r[k], b[k]) if b else None) for k, *_ in COLUMNS}
    return out


def fmt(x: float | None, key: str) -> str:
    if x is None:
        return "–"
    if key == "hours_to_limit":
        return f"{x:,.0f}"
    if key == "load_n":
        return f"{x:.1f}"
    if key == "v_mm_s":
        return f"{x:.3f}"
    if key in ("depth_mm", "worst_mm", "limit_mm"):  # 3 significant figures (not to a micron)
        from combviz.report._util import fmt as sig

        return sig(x, 3)
    return f"{x:.4g}"


def fmt_pct(p: float | None) -> str:
    if p is None:
        return ""
    if abs(p) < 0.05:
        return "±0.0 %"
    return f"{p:+.1f} %"


def _pct_html(p: float | None, lower_is_better: bool) -> str:
    if p is None:
        return ""
    worse = (p > 0) == lower_is_better
    color = "#9aa0a6" if abs(p) < 0.05 else ("#c0392b" if worse else "#1e8449")
    return f"<br><span style='color:{color};font-size:10px'>{fmt_pct(p)}</span>"


def table_html(rows: list[dict], *, baseline: list[dict] | None = None,
               service_hours: float | None = None, system: str = "SI") -> str:
    """The group table as HTML (a change line under each figure when a baseline is pinned),
    its figures in the unit ``system`` (combviz.viewer.unitsys: "SI" or "US customary")."""
    from combviz.viewer import unitsys as us

    ch = changes(rows, baseline) if baseline else {}
    depth_title = (f"depth at {service_hours:,.0f} service hours (mm)" if service_hours
                   else "wear depth (mm)")
    heads = ["group", *(us.table_title(k, depth_title if k == "depth_mm" else t, system)
                        for k, t, *_ in COLUMNS), "driver", "flags"]
    th = "".join(f"<th style='padding:2px 4px;text-align:{'left' if i == 0 else 'right'}'>"
                 f"{html.escape(h)}</th>" for i, h in enumerate(heads))
    body = []
    for r in rows:
        label = r.get("label") or r["group"]
        cells = [f"<td style='padding:2px 4px' title='{html.escape(r['group'])}'>"
                 f"{html.escape(label)}</td>"]
        for key, _, _, _, lower in COLUMNS:
            p = ch.get(r["group"], {}).get(key) if ch else None
            val = "" if r[key] is None else f"{r[key]:.9g}"  # SI, whatever is shown
            tip = (f" title='{html.escape(str(r.get('worst_junction')))}'"
                   if key == "worst_mm" and r.get("worst_junction") else "")
            cells.append(f"<td style='padding:2px 4px;text-align:right' data-col='{key}' "
                         f"data-value='{val}'{tip}>{_cell(r, key, system)}"
                         f"{_pct_html(p, lower)}</td>")
        driver = html.escape(r["driver"] or "–")
        cells.append(f"<td style='padding:2px 4px;text-align:right'>{driver}</td>")
        flags = r.get("flags") or []
        cells.append(f"<td style='padding:2px 4px;text-align:right;color:#c0392b' "
                     f"data-col='flags'>{html.escape(', '.join(flags).replace('_', ' '))}</td>")
        body.append(f"<tr data-group='{html.escape(r['group'])}'>{''.join(cells)}</tr>")
    return ("<table id='combviz-groups' style='border-collapse:collapse;font-size:11px;width:100%'>"
            f"<thead><tr style='border-bottom:1px solid #ccc'>{th}</tr></thead>"
            f"<tbody>{''.join(body)}</tbody></table>")


def verdict_html(summary: dict) -> str:
    """The verdict line (combviz.verdict) and each validity flag, red when it makes the figures
    not valid: what the browser shows first."""
    from combviz.verdict import calibration_quality, sensitivity_lines, verdict

    v = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else None
    if v is None:
        if not summary.get("groups"):
            return ""
        v = verdict(summary)
    color = "#1e8449" if v.get("valid") else "#c0392b"
    items = "".join(
        f"<li data-code='{html.escape(f['code'])}' data-valid='{str(f['valid']).lower()}' "
        f"style='color:{'#b9770e' if f['valid'] else '#c0392b'}'>"
        f"{html.escape(f['message'])}</li>" for f in v.get("flags") or [])
    sens = "".join(f"<div style='font-size:10px;color:#555'>{html.escape(x)}</div>"
                   for x in sensitivity_lines(v))
    q = calibration_quality(summary.get("calibration"))
    if q and not any(f["code"] == "calibration_off" for f in v.get("flags") or []):
        sens += (f"<div id='combviz-calibration' style='font-size:10px;color:#555'>"
                 f"{html.escape(q)}</div>")
    return (f"<div id='combviz-verdict' data-valid='{str(bool(v.get('valid'))).lower()}' "
            f"style='font-size:12px;color:{color}'><b>{html.escape(v['line'])}</b></div>{sens}"
            + (f"<ul id='combviz-flags' style='font-size:10px;margin:2px 0;padding-left:14px'>"
               f"{items}</ul>" if items else ""))


def interval_html(summary: dict, *, baseline: dict | None = None, system: str = "SI") -> str:
    """The verdict first (:func:`verdict_html`), then 'Inspection interval (computed): 3,898 h,
    set by junction inner_seal_tp (...)', and the service hours (the assumed period the wear
    depths are given at) beside it; the limit in the unit ``system``."""
    return verdict_html(summary) + _interval_html(summary, baseline=baseline, system=system)


def _interval_html(summary: dict, *, baseline: dict | None = None, system: str = "SI") -> str:
    iv = interval(summary)
    sh = (summary.get("settings") or {}).get("service_hours")
    service = ("" if sh is None else
               f"<br><span id='combviz-service-hours' style='font-size:11px'>service hours "
               f"(assumed period, depths at): {sh:,.0f} h</span>")
    if iv["hours"] is None:
        text = "no component reaches a wear limit"
        return (f"<div id='combviz-interval'><b>Inspection interval (computed):</b> {text}"
                f"{service}</div>")
    pct = ""
    if baseline is not None:
        p = change_pct(iv["hours"], interval(baseline)["hours"])
        pct = _pct_html(p, False).replace("<br>", " ")
    return ("<div id='combviz-interval' style='font-size:13px'><b>Inspection interval (computed): "
            f"<span id='combviz-interval-h'>{iv['hours']:,.0f} h</span></b>{pct}<br>"
            f"<span style='font-size:11px'>set by {html.escape(str(iv['component']))} at junction "
            f"<b>{html.escape(str(iv['junction']))}</b> (group {html.escape(str(iv['group']))}, "
            f"limit {_limit(iv['limit_mm'], system)})</span>{service}</div>")


def _limit(limit_mm, system: str) -> str:
    from combviz.viewer import unitsys as us

    return "–" if limit_mm is None else us.length(1e-3 * limit_mm, system)


def table_csv(rows: list[dict], *, baseline: list[dict] | None = None,
              interval_h: float | None = None, set_by: str | None = None) -> str:
    """The group table as CSV (and, with a baseline, the change of each figure in %)."""
    buf = io.StringIO()
    keys = [k for k, *_ in COLUMNS]
    head = ["group", "load_n", "rubbing_velocity_mm_s", "lv_w", "wear_depth_mm",
            "worst_junction_depth_mm", "limit_mm", "hours_to_limit", "driver", "flags"]
    ch = changes(rows, baseline) if baseline else None
    if ch is not None:
        head += [f"change_{k}_pct" for k in head[1:1 + len(keys)]]
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(head)
    for r in rows:
        line = [r["group"], *(OPEN if k == "v_mm_s" and r[k] is None and r.get("state") == OPEN
                              else "" if r[k] is None else f"{r[k]:.6g}" for k in keys),
                r["driver"] or "", " ".join(r.get("flags") or [])]
        if ch is not None:
            line += ["" if ch[r["group"]][k] is None else f"{ch[r['group']][k]:.3f}" for k in keys]
        w.writerow(line)
    if interval_h is not None:
        w.writerow([])
        w.writerow(["inspection_interval_h", f"{interval_h:.6g}", set_by or ""])
    return buf.getvalue()


def steady_html(summary: dict, note: str | None = None) -> str:
    """The status line of a run's steady figures, coloured by the window check's own verdict
    (green within the tolerance, red above it or when the early stop disagrees: the message
    of the not_steady flag says why)."""
    from combviz.verdict import flags

    stdy = summary.get("steady") or {}
    ch = stdy.get("max_change")
    ok = stdy.get("steady") is not False
    flag = next((f for f in flags({k: summary.get(k) for k in ("steady", "settings")})
                 if f["code"] == "not_steady"), None)
    ok = ok and flag is None
    chk = ("" if ch is None else
           f"; max cycle-to-cycle change {100 * ch:.1f} % "
           f"({'within' if stdy.get('steady') else 'above'} "
           f"{100 * (stdy.get('tolerance') or 0):.0f} %)")
    word = "steady" if ok else "NOT steady"
    why = "" if flag is None else f"<br>{html.escape(flag['message'])}"
    return (f"<span id='combviz-kind' data-kind='steady' data-steady='{str(ok).lower()}' "
            f"style='color:{'#1e8449' if ok else '#c0392b'}'>figures: <b>{word}</b> window{chk}"
            f"{'; ' + html.escape(note) if note else ''}{why}</span>")
