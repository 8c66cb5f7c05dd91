"""Study records as flat tables (one row per point), written as CSV and Parquet atomically.

Columns: ``id``, ``index``, any per-study columns (e.g. ``position``), one column per
parameter (its name, SI), ``error``, ``inspection_interval_h``, ``interval_group``,
``interval_component``, ``steady``, ``steady_max_change``, ``verdict`` (its line),
``valid`` and ``flags`` (the validity flags' codes, with the component where one applies;
``combviz.verdict``), then ``groups.G.Q`` for every contact
group G and quantity Q (lv_w, load_n, rubbing_velocity_m_s, wear_rate_mm3_per_h, wear_depth_mm
(at the service hours), max_wear_depth_mm, limit_mm, hours_to_limit, life_h: the hours to the
limit or to wearing through the part, whichever is first) and
``components.C.Q`` (hours_to_limit, life_h, wear_depth_mm: the worst junction, limit_mm), then
``wall_s``, ``cpu_s`` (the task's CPU time: below wall_s when the machine is shared),
``worker_pid``, ``host``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

from combviz.fileio import atomic_write, atomic_write_text, json_safe

GROUP_QUANTITIES = ["lv_w", "load_n", "slip_velocity_m_s", "rubbing_velocity_m_s",
                    "wear_rate_mm3_per_h",
                    "wear_depth_mm", "max_wear_depth_mm", "limit_mm", "hours_to_limit", "life_h"]
COMPONENT_QUANTITIES = ["hours_to_limit", "life_h", "wear_depth_mm", "limit_mm",
                        "worst_junction_hours_to_limit", "worst_junction_wear_depth_mm"]
_META = ["wall_s", "cpu_s", "worker_pid", "host"]


def flat_row(rec: dict, param_names: list[str]) -> dict:
    r = rec.get("result") or {}
    row: dict = {"id": rec["id"], "index": rec.get("index")}
    for k, v in rec.items():
        if k not in ("id", "index", "params", "result"):
            row[k] = v
    for p in param_names:
        row[p] = (rec.get("params") or {}).get(p)
    sb = r.get("set_by") or {}
    st = r.get("steady") or {}
    v = r.get("verdict") or {}
    row.update({"error": r.get("error"), "inspection_interval_h": r.get("inspection_interval_h"),
                "interval_group": sb.get("group"), "interval_component": sb.get("component"),
                "steady": st.get("steady"), "steady_max_change": st.get("max_change"),
                # the point's verdict and validity flags (combviz.verdict), beside its figures
                "verdict": v.get("line"), "valid": v.get("valid"),
                "flags": flag_cell(v.get("flags"))})
    for g, v in (r.get("groups") or {}).items():
        for q in GROUP_QUANTITIES:
            row[f"groups.{g}.{q}"] = v.get(q)
    for c, v in (r.get("components") or {}).items():
        for q in COMPONENT_QUANTITIES:
            row[f"components.{c}.{q}"] = v.get(q)
    for k in _META:
        row[k] = r.get(k)
    return row


def flag_cell(flags: list[dict] | None) -> str | None:
    """A point's flags as one cell: 'not_steady; worn_through:hula_finger' (None without a
    verdict, '' when it has no flag)."""
    if flags is None:
        return None
    return "; ".join(f["code"] + (f":{f['where']}" if f.get("where") else "") for f in flags)


def flat_rows(records: list[dict], param_names: list[str]) -> list[dict]:
    """Rows with the same columns (the union, in a stable order; missing values None)."""
    rows = [flat_row(r, param_names) for r in records]
    cols: list[str] = []
    seen = set()
    for row in rows:
        for k in row:
            if k not in seen and k not in _META:
                seen.add(k)
                cols.append(k)
    head = [c for c in cols if not c.startswith(("groups.", "components."))]
    tail = sorted(c for c in cols if c.startswith("groups.")) + sorted(
        c for c in cols if c.startswith("components."))
    order = head + tail + _META
    return [{c: row.get(c) for c in order} for row in rows]


def _cell(v) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if math.isinf(v) and v > 0 else f"{v:.8g}"
    if isinstance(v, dict | list):
        return json.dumps(v)
    return str(v)


def write_csv(rows: list[dict], path: Path) -> Path:
    buf = io.StringIO()
    if rows:
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(list(rows[0]))
        for r in rows:
            w.writerow([_cell(v) for v in r.values()])
    return atomic_write_text(path, buf.getvalue())


def write_parquet(rows: list[dict], path: Path) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cols = list(rows[0]) if rows else []
    data = {}
    for c in cols:
        vals = [r.get(c) for r in rows]
        if any(isinstance(v, dict | list) for v in vals):
            vals = [None if v is None else json.dumps(v) for v in vals]
        numeric = all(v is None or (isinstance(v, int | float) and not isinstance(v, bool))
                      for v in vals)
        if numeric and any(isinstance(v, float) for v in vals):
            vals = [None if v is None else float(v) for v in vals]
        data[c] = vals
    table = pa.table(data) if cols else pa.table({})
    return atomic_write(path, lambda tmp: pq.write_table(table, tmp))


def write_json(data: dict, path: Path) -> Path:
    """JSON with NaN as null and infinities as "inf" / "-inf" ('never' is a result here)."""
    return atomic_write_text(path, json.dumps(json_safe(data, inf_as_text=True), indent=2) + "\n")
