"""Design comparison (``comparison.md`` + ``comparison.csv``), laid out like the study's
design-comparison table: masses, then per contact group load, velocity and L·V of both
designs with the change, then both inspection intervals."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from combviz.fileio import atomic_write_text

from ._util import (
    DASH,
    fmt_hours,
    group_label,
    load_dual,
    lv_dual,
    mass_dual,
    md_table,
    number,
    velocity_dual,
)

# (summary key, CSV quantity, CSV unit, SI -> CSV unit, markdown formatter, words for +/-)
GROUP_QUANTITIES = [
    ("mean_load_n", "mean_load", "N", 1.0, load_dual, ("higher load", "lower load")),
    ("mean_slip_velocity_m_s", "mean_slip_velocity", "mm/s", 1e3, velocity_dual,
     ("faster sliding", "slower sliding")),
    ("mean_rubbing_velocity_m_s", "mean_rubbing_velocity", "mm/s", 1e3, velocity_dual,
     ("faster rubbing", "slower rubbing")),
    # L·V on the slip velocity (Archard's V); the rubbing velocity above is the contact points'
    # relative velocity, elastic stick deflection included
    ("mean_lv_w", "lv", "W", 1.0, lv_dual, ("more wear", "less wear")),
    ("slip_share", "slip_share", "%", 100.0, lambda x: DASH if x is None else f"{100 * x:.1f} %",
     ("more slipping", "less slipping")),
    ("fretting_energy_per_cycle_j", "fretting_energy_per_cycle", "uJ", 1e6,
     lambda x: DASH if x is None else f"{1e6 * x:.4g} µJ", ("more fretting", "less fretting")),
    ("hours_to_limit", "hours_to_limit", "h", 1.0, fmt_hours,
     ("longer to the limit", "sooner to the limit")),
]


def change_pct(a, b) -> float | None:
    """(b - a) / a in %, None when either is missing or a is zero."""
    va, vb = number(a), number(b)
    if va is None or vb is None or va == 0:
        return None
    return 100.0 * (vb - va) / abs(va)


def conclusion(pct: float | None, more: str, less: str, *, a=None, b=None) -> str:
    """'30 % less wear' / '12 % more wear' / 'no change'; why not, when not computable."""
    if pct is None:
        va, vb = number(a), number(b)
        if va is None and vb is None:
            return DASH
        if va is None:
            return "only in B"
        if vb is None:
            return "only in A"
        return DASH if vb == 0 else "A is zero: no relative change"
    if round(pct) == 0:
        return f"{pct:+.1f} % no significant change" if abs(pct) >= 0.05 else "no change"
    # the word carries the sign: "30 % less wear", never "-30 % less wear" (a double negative)
    return f"{abs(pct):.0f} % {more if pct > 0 else less}"


def _union(*keys_lists) -> list[str]:
    out: list[str] = []
    for ks in keys_lists:
        out += [k for k in ks if k not in out]
    return out


def _csv_value(x) -> str:
    v = number(x)
    if v is None:
        return "" if x is None else str(x)
    return f"{v:.6g}"


def _unique_names(name_a: str, name_b: str) -> tuple[str, str]:
    if name_a == name_b:
        return f"{name_a} (A)", f"{name_b} (B)"
    return name_a, name_b


def _through(group: dict) -> str:
    """'; worn through at N h' for a group whose part is worn through, else ''."""
    if not group.get("worn_through"):
        return ""
    from combviz.wear.life import through_text

    return "; " + through_text(group.get("worn_through_at_h"))


def comparison_rows(a: dict, b: dict) -> list[dict]:
    """One row per compared quantity: quantity, group, unit, a, b, change_pct, conclusion
    (values in the CSV unit), plus the markdown strings a_md, b_md."""
    rows: list[dict] = []
    ma, mb = a.get("masses_kg") or {}, b.get("masses_kg") or {}
    for body in _union(ma, mb):
        va, vb = number(ma.get(body)), number(mb.get(body))
        p = change_pct(va, vb)
        rows.append({"quantity": "mass", "group": body, "unit": "kg", "a": va, "b": vb,
                     "change_pct": p, "a_md": mass_dual(va), "b_md": mass_dual(vb),
                     "conclusion": conclusion(p, "heavier", "lighter", a=va, b=vb)})
    ga, gb = a.get("groups") or {}, b.get("groups") or {}
    for g in _union(ga, gb):
        da, db = ga.get(g) or {}, gb.get(g) or {}
        for key, q, unit, scale, md, (more, less) in GROUP_QUANTITIES:
            va, vb = number(da.get(key)), number(db.get(key))
            if key == "hours_to_limit":  # the life: its limit, or wearing through if first
                from combviz.verdict import life

                va, vb = life(da)["hours"], life(db)["hours"]
            if key == "hours_to_limit" and va is None and vb is None:
                continue  # a group without a wear limit: nothing to compare
            p = change_pct(va, vb)
            word = conclusion(p, more, less, a=va, b=vb)
            if g not in ga or g not in gb:
                word = "group only in " + ("B" if g not in ga else "A")
            a_md, b_md = md(va), md(vb)
            if key == "hours_to_limit":  # a part worn through says so, with its hour
                a_md, b_md = a_md + _through(da), b_md + _through(db)
            rows.append({"quantity": q, "group": g, "unit": unit,
                         "a": None if va is None else va * scale,
                         "b": None if vb is None else vb * scale,
                         "change_pct": p, "a_md": a_md, "b_md": b_md, "conclusion": word})
    ia, ib = number(a.get("inspection_interval_h")), number(b.get("inspection_interval_h"))
    p = change_pct(ia, ib)
    rows.append({"quantity": "inspection_interval", "group": "", "unit": "h", "a": ia, "b": ib,
                 "change_pct": p, "a_md": fmt_hours(ia), "b_md": fmt_hours(ib),
                 "conclusion": conclusion(p, "longer interval", "shorter interval", a=ia, b=ib)})
    sa, sb = a.get("interval_set_by") or None, b.get("interval_set_by") or None
    if sa is None and sb is None:
        word = DASH
    elif sa == sb:
        word = "same component sets the interval"
    else:
        word = f"interval set by {sb or DASH} instead of {sa or DASH}"
    rows.append({"quantity": "interval_set_by", "group": "", "unit": "", "a": sa, "b": sb,
                 "change_pct": None, "a_md": sa or DASH, "b_md": sb or DASH,
                 "conclusion": word})
    return rows


_MD_QUANTITY = {"mean_load": "mean load", "mean_slip_velocity": "mean slip velocity",
                "mean_rubbing_velocity": "mean rubbing velocity (relative, elastic included)",
                "lv": "L·V_slip", "slip_share": "share of the window slipping",
                "fretting_energy_per_cycle": "fretting energy per cycle",
                "hours_to_limit": "hours to limit"}


def _pct_md(p) -> str:
    return DASH if p is None else f"{p:+.1f} %"


def verdict_markdown(a: dict, b: dict, name_a: str, name_b: str) -> list[str]:
    """Each side's own verdict line, its sensitivity, validity flags and calibration quality
    (combviz.verdict): a comparison carries both runs' flags, never only the changes."""
    from combviz import verdict as vd

    out = []
    for label, name, s in (("A", name_a, a), ("B", name_b, b)):
        v = s.get("verdict") if isinstance(s.get("verdict"), dict) else vd.verdict(s)
        out += [f"**{label} = {name}: {v['line']}**", ""]
        out += [f"- {x}" for x in vd.sensitivity_lines(v)]
        out += [f"- **{'NOT VALID' if not f['valid'] else 'flag'}** `{f['code']}`: "
                f"{f['message']}" for f in v.get("flags") or []]
        q = vd.calibration_quality(s.get("calibration"))
        if q and not any(f["code"] == "calibration_off" for f in v.get("flags") or []):
            out.append(f"- {q}")
        if out[-1] != "":
            out.append("")
    return out


def comparison_markdown(rows: list[dict], a: dict, b: dict, name_a: str, name_b: str) -> str:
    lines = [f"# Design comparison: {name_a} → {name_b}", ""]
    lines += verdict_markdown(a, b, name_a, name_b)
    ia, ib = number(a.get("inspection_interval_h")), number(b.get("inspection_interval_h"))
    lines += [f"**Inspection interval (computed): {fmt_hours(ia)} ({name_a}, set by "
              f"{a.get('interval_set_by') or DASH}) → {fmt_hours(ib)} ({name_b}, set by "
              f"{b.get('interval_set_by') or DASH}).**", "",
              f"A = {name_a} (design {a.get('design') or DASH}, session "
              f"{a.get('session') or DASH}); B = {name_b} (design {b.get('design') or DASH}, "
              f"session {b.get('session') or DASH}). Change = (B − A) / A.", ""]
    mass = [r for r in rows if r["quantity"] == "mass"]
    if mass:
        lines += ["## Moving masses", "",
                  md_table(["body", name_a, name_b, "change", "conclusion"],
                           [[f"`{r['group']}`", r["a_md"], r["b_md"], _pct_md(r["change_pct"]),
                             r["conclusion"]] for r in mass])]
    grp = [r for r in rows if r["quantity"] in _MD_QUANTITY]
    lv = [r for r in grp if r["quantity"] == "lv"]
    if lv:
        lines += ["## Wear change at a glance", ""]
        lines += [f"- {group_label(r['group'])}: {r['conclusion']}" for r in lv]
        lines.append("")
    if grp:
        lines += ["## Contact groups", "",
                  "Wear ∝ L·V under Archard's law (same wear coefficient and hardness), so "
                  "the change of L·V is the change of wear rate. V is the slip (sliding) "
                  "velocity: a stuck contact has L·V = 0. The rubbing velocity is the contact "
                  "points' relative velocity (a stuck contact's elastic deflection included), "
                  "shown beside it, never used for wear; the fretting energy is the "
                  "Mindlin–Deresiewicz partial-slip dissipation of the stuck cycles, beside "
                  "Archard, not added to it.", ""]
        table, last = [], None
        for r in grp:
            cell = group_label(r["group"]) if r["group"] != last else ""
            last = r["group"]
            q = _MD_QUANTITY[r["quantity"]]
            if r["quantity"] == "lv":
                q = f"**{q}**"
            table.append([cell or " ", q, r["a_md"], r["b_md"], _pct_md(r["change_pct"]),
                          f"**{r['conclusion']}**" if r["quantity"] == "lv" else r["conclusion"]])
        lines += [md_table(["group", "quantity", name_a, name_b, "change", "conclusion"], table)]
    tail = [r for r in rows if r["quantity"] in ("inspection_interval", "interval_set_by")]
    lines += ["## Inspection interval", "",
              md_table(["", name_a, name_b, "change", "conclusion"],
                       [["inspection interval" if r["quantity"] == "inspection_interval"
                         else "set by", r["a_md"], r["b_md"], _pct_md(r["change_pct"]),
                         r["conclusion"]] for r in tail])]
    st = [(n, (s.get("steady") or {})) for n, s in ((name_a, a), (name_b, b))]
    unsteady = [n for n, s in st if s and not s.get("steady")]
    if unsteady:
        lines += [f"**Caution:** the steady-window check failed for {', '.join(unsteady)}; "
                  "its means are still drifting, so the changes above are provisional.", ""]
    return "\n".join(lines).rstrip() + "\n"


# the ensemble's paired-change entry of each compared quantity: (key in the block's groups,
# SI -> CSV unit); see combviz.calibration.ensemble.paired_block
_ENSEMBLE_KEYS = {"mean_load": ("load_n", 1.0), "mean_slip_velocity": ("slip_velocity_m_s", 1e3),
                  "mean_rubbing_velocity": ("rubbing_velocity_m_s", 1e3), "lv": ("lv_w", 1.0)}
_WORDS = {q[1]: q[5] for q in GROUP_QUANTITIES}
_WORDS["inspection_interval"] = ("longer interval", "shorter interval")
ENSEMBLE_CSV_COLUMNS = [
    "ensemble_members", "ensemble_change_pct_median", "ensemble_change_pct_min",
    "ensemble_change_pct_max", "ensemble_change_pct_p10", "ensemble_change_pct_p90",
    "ensemble_change_median", "ensemble_change_min", "ensemble_change_max",
    "ensemble_members_up", "ensemble_members_down", "ensemble_direction"]


def attach_ensemble(rows: list[dict], ensemble: dict | None) -> None:
    """Give each group quantity row and the interval row its paired-change band
    (``row["ensemble"]``: the block's entry, plus ``scale`` SI -> CSV unit and ``sign``, the
    'sign depends on the calibration' note or None)."""
    if not ensemble:
        return
    from combviz.report.texts import direction_text, sign_note

    n = ensemble.get("evaluated") or 0
    for r in rows:
        if r["quantity"] == "inspection_interval":
            p, scale = ensemble.get("inspection_interval_h"), 1.0
        elif r["quantity"] in _ENSEMBLE_KEYS:
            key, scale = _ENSEMBLE_KEYS[r["quantity"]]
            p = ((ensemble.get("groups") or {}).get(r["group"]) or {}).get(key)
        else:
            continue
        if p:
            more, less = _WORDS[r["quantity"]]
            r["ensemble"] = {**p, "scale": scale, "sign": sign_note(p, n, more, less),
                             "direction": direction_text(p, n, more, less)}


def _ensemble_csv(r: dict, n: int) -> list[str]:
    e = r.get("ensemble")
    if not e:
        return [""] * len(ENSEMBLE_CSV_COLUMNS)
    pct, d, sc = e["change_pct"], e["delta"], e["scale"]
    scaled = [None if d[k] is None else d[k] * sc for k in ("median", "min", "max")]
    return [str(n), *(_csv_value(pct[k]) for k in ("median", "min", "max", "p10", "p90")),
            *(_csv_value(x) for x in scaled), str(e["members_up"]), str(e["members_down"]),
            e["direction"]]


def comparison_csv(rows: list[dict], name_a: str, name_b: str,
                   ensemble: dict | None = None) -> str:
    col_a, col_b = _unique_names(name_a, name_b)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    extra = ENSEMBLE_CSV_COLUMNS if ensemble else []
    w.writerow(["quantity", "group", "unit", col_a, col_b, "change_pct", "conclusion", *extra])
    n = (ensemble or {}).get("evaluated") or 0
    for r in rows:
        p = r["change_pct"]
        w.writerow([r["quantity"], r["group"], r["unit"], _csv_value(r["a"]),
                    _csv_value(r["b"]), "" if p is None else f"{p:.3f}", r["conclusion"],
                    *(_ensemble_csv(r, n) if ensemble else [])])
    return buf.getvalue()


def _pct_band_md(b: dict) -> tuple[str, str, str]:
    """median, 'min to max', '10 to 90 %' of a band of % changes."""
    if not b.get("n"):
        return DASH, DASH, DASH
    dec = DASH if b.get("p10") is None else f"{b['p10']:+.1f} to {b['p90']:+.1f} %"
    return f"{b['median']:+.1f} %", f"{b['min']:+.1f} to {b['max']:+.1f} %", dec


def ensemble_markdown(rows: list[dict], ensemble: dict) -> list[str]:
    """The comparison's 'Calibration ensemble' section."""
    n, total = ensemble.get("evaluated") or 0, ensemble.get("members") or 0
    lines = ["## Calibration ensemble: prediction band of each change", "",
             f"Each of the {total} members of the calibration ensemble ({ensemble.get('source')}) "
             "is run on both designs; the band is of each member's own change (B − A) / A, "
             f"over the {n} members evaluated on both: median, min to max"
             + (" and 10–90 %" if n >= 5 else "") + ". The best fit's change (the tables above) "
             "is beside it. The band spans parameter sets that all fit the calibration targets "
             "within tolerance; it does not include model-form error.", ""]
    for f in ensemble.get("failed") or []:
        lines.append(f"- member {f['member']} failed and is left out: {f['error']}")
    if ensemble.get("failed"):
        lines.append("")
    table, last = [], None
    for r in rows:
        e = r.get("ensemble")
        if not e:
            continue
        if r["quantity"] == "inspection_interval":
            cell = "inspection interval"
            q = ""
        else:
            cell = group_label(r["group"]) if r["group"] != last else " "
            q = _MD_QUANTITY[r["quantity"]]
        last = r["group"]
        med, rng, dec = _pct_band_md(e["change_pct"])
        word = f"**{e['sign']}**" if e["sign"] else e["direction"]
        table.append([cell, q, _pct_md(r["change_pct"]), med, rng, *([dec] if n >= 5 else []),
                      word])
    lines += [md_table(["group", "quantity", "best fit", "ensemble median", "min to max",
                        *(["10–90 %"] if n >= 5 else []), "direction"], table)]
    sb = ensemble.get("interval_set_by") or {}
    for side, label in (("a", "A"), ("b", "B")):
        if sb.get(side):
            lines.append(f"- interval of {label} set by: " + ", ".join(
                f"{c} in {k} of {n} members" for c, k in sb[side].items()))
    return lines + [""]


def write_comparison(out_dir: Path, *, a: dict, b: dict, name_a: str, name_b: str,
                     ensemble: dict | None = None) -> tuple[Path, Path]:
    """Write ``out_dir/comparison.md`` and ``out_dir/comparison.csv`` comparing run summaries
    ``a`` and ``b`` (each with an extra ``"masses_kg": {body: kg}``); return both paths.

    Changes are (b - a) / a.  The L·V change is reported as the change of wear ("30 % less
    wear"), Archard's wear rate being proportional to L·V.  Missing values and groups show
    as "—" (empty in the CSV).

    ``ensemble``: the paired calibration-ensemble block (``calibration.ensemble.paired_block``):
    adds a section to the markdown and the band columns to the CSV."""
    out_dir = Path(out_dir)
    a, b = a or {}, b or {}
    rows = comparison_rows(a, b)
    attach_ensemble(rows, ensemble)
    text = comparison_markdown(rows, a, b, name_a, name_b)
    if ensemble:
        text = text + "\n" + "\n".join(ensemble_markdown(rows, ensemble)).rstrip() + "\n"
    md = atomic_write_text(out_dir / "comparison.md", text)
    cs = atomic_write_text(out_dir / "comparison.csv",
                           comparison_csv(rows, name_a, name_b, ensemble))
    from .html import write_html

    write_html(md, title=f"Design comparison: {name_a} → {name_b}")  # comparison.html
    return md, cs
