"""``report.md`` + ``report.html`` of the commands other than ``combviz run``: the can ring
(``cans``), ``compare``, the sweep and the tolerance Monte Carlo (``uq``).

Each report is written into the command's own output folder (atomically, beside the files
the command already writes there), in the look of the run report: the Markdown is rendered
by ``combviz.report.html`` with its figures (the PNGs the command already draws) embedded,
so ``report.html`` is one self-contained file.  Every report opens with the verdict line
(``_verdict_line``) and lists the validity flags (``_flags``) before its tables; both are one
small local function each, taking a run-like summary (``inspection_interval_h``,
``interval_set_by``, ``components``, ``groups``, ``steady``, ``stability``), so the verdict's
wording is changed in one place.  Numbers come from the command's own results (the same
dicts its JSON and CSV are written from), never recomputed here.
"""

from __future__ import annotations

import math
from pathlib import Path

from combviz.fileio import atomic_write_text

from ._util import (
    DASH,
    depth_dual,
    fmt,
    fmt_hours,
    group_label,
    lv_dual,
    md_table,
    number,
)

REPORT = "report.md"  # and report.html beside it


# ----------------------------------------------------------------- verdict and flags


def _verdict_line(summary: dict) -> str:
    """The opening line of a report: the run's one verdict (``combviz.verdict.verdict_line``:
    "inspect at N h — set by <component>/<junction> — margin … — band …"), from a run-like
    summary; a study point's own verdict when it carries one."""
    from combviz.verdict import verdict_line

    return f"**{verdict_line(summary)}**."


def _flags(summary: dict) -> list[str]:
    """The validity flags a run-like summary carries (``combviz.verdict.flags``: not steady, a
    time step too coarse, not settled, interrupted, worn through, past the limit, outside the
    calibration), as messages; a study point's own flags when it carries them."""
    from combviz.verdict import flags

    v = summary.get("verdict") if isinstance(summary, dict) else None
    fl = v.get("flags") if isinstance(v, dict) and v.get("flags") is not None else flags(summary)
    return [str(f.get("message")) for f in fl]


def point_summary(result: dict) -> dict:
    """A study point's figures (``studies.evaluate.point_figures``) as a run-like summary."""
    sb = result.get("set_by")
    if isinstance(sb, dict) and sb.get("applied") == "component" and not sb.get("junctions"):
        sb = {k: v for k, v in sb.items() if k != "applied"}  # a point keeps no junction list
    return {"inspection_interval_h": result.get("inspection_interval_h"),
            "interval_set_by": sb,
            "components": result.get("components") or {},
            "groups": result.get("groups") or {},
            "steady": result.get("steady") or {},
            "depth_basis": result.get("depth_basis"),
            "verdict": result.get("verdict")}


def _flag_lines(flags: list[str]) -> list[str]:
    if not flags:
        return ["## Validity", "", "No warnings: every result is steady, within its time step, "
                "and no part is worn through.", ""]
    return ["## Validity", "", *[f"- {f}" for f in flags], ""]


def _write(out_dir: Path, title: str, lines: list[str]) -> Path:
    """report.md (the lines under the title) and report.html, atomically, in ``out_dir``."""
    from .html import write_html

    text = "\n".join([f"# {title}", "", *lines]).rstrip() + "\n"
    path = atomic_write_text(Path(out_dir) / REPORT, text)
    write_html(path, title=title)
    return path


def _figure(out_dir: Path, name: str, alt: str) -> list[str]:
    return [f"![{alt}]({name})", ""] if (Path(out_dir) / name).is_file() else []


def _h(x) -> str:
    """Hours with 'never' for a limit never reached (inf)."""
    v = x if isinstance(x, int | float) and not isinstance(x, bool) else None
    if v is not None and math.isinf(v):
        return "never"
    return fmt_hours(v)


# ----------------------------------------------------------------- cans

# (column prefix, label) of the parts reported per can (combviz.studies.cans.COMPONENTS)
_CAN_PARTS = (("hula", "hula seal (worst finger)"), ("floating_seal", "floating seal"),
              ("nozzle", "fuel nozzle"), ("liner_stop", "liner stops"))


def write_cans_report(out_dir: Path, report: dict, records: list[dict]) -> Path:
    """The can ring's report: the worst can's verdict, every position's table (part lives
    and severities, the interval and what sets it), the rankings, the ring figure (with its
    bar chart of life per can per part), the warnings and the settings.  ``report``: what
    ``run_cans`` writes to cans.json; ``records``: its points (for each can's flags)."""
    rows = report.get("cans_table") or []
    ok = [r for r in rows if not r.get("error")]
    by_pos = {rec.get("position"): rec.get("result") or {} for rec in records}
    timed = [r for r in ok if number(r.get("inspection_interval_h")) is not None]
    worst = min(timed, key=lambda r: r["inspection_interval_h"], default=None)
    lines = []
    if worst is not None:
        lines += [_verdict_line(point_summary(by_pos.get(worst["position"]) or {}))
                  + f" At the worst can: **can {worst['position']}** ({worst['clock']}) of "
                  f"{report.get('cans')}.", ""]
    else:
        lines += [_verdict_line({}) + " (at no can)", ""]
    flags = [f"**can {r['position']} failed**: {r['error']}" for r in rows if r.get("error")]
    for pos in sorted(p for p in by_pos if p is not None):
        mine = [] if by_pos[pos].get("error") else _flags(point_summary(by_pos[pos]))
        if mine:
            flags.append(f"**can {pos}**: " + "; ".join(mine))
    if report.get("interrupted"):
        flags.insert(0, "**interrupted**: not every can was computed (rerun with --resume)")
    lines += _flag_lines(flags)
    service = number(report.get("service_hours"))
    head = ["can", "clock"]
    for _, label in _CAN_PARTS:
        head += [f"{label}: life", f"{label}: severity"]
    head += ["computed inspection interval", "set by", "rank"]
    rank = {r["position"]: k + 1 for k, r in enumerate(
        sorted(timed, key=lambda r: r["inspection_interval_h"]))}
    table = []
    for r in rows:
        if r.get("error"):
            table.append([str(r["position"]), r.get("clock"), f"failed: {r['error']}",
                          *[DASH] * (len(head) - 3)])
            continue
        cells = [str(r["position"]), r.get("clock")]
        for prefix, _ in _CAN_PARTS:
            life = _h(r.get(f"{prefix}_life_h"))
            if r.get(f"{prefix}_worn_through_at_h") is not None:
                life += f"; worn through at {_h(r[f'{prefix}_worn_through_at_h'])}"
            cells += [life, r.get(f"{prefix}_severity") or DASH]
        cells += [_h(r.get("inspection_interval_h")), r.get("interval_set_by") or DASH,
                  str(rank.get(r["position"], DASH))]
        table.append(cells)
    lines += ["## Every can position", "",
              f"Each can is the session run with gravity turned to its position (can 1 at 12 "
              f"o'clock, clockwise looking downstream). A part's *life* is its hours to its "
              f"wear limit, or to wearing through the part if sooner; severity against the "
              f"service hours S = {fmt_hours(service)}: "
              + str(report.get("severity_rule") or "").split(":\n", 1)[-1]
              + ". Rank 1 is the can with the shortest computed interval.", "",
              md_table(head, table)]
    rankings = [("computed inspection interval", "by_interval"),
                ("hula seal life", "by_hula_hours"),
                ("floating seal life", "by_floating_seal_hours"),
                ("fuel nozzle life", "by_nozzle_hours"),
                ("liner stop life", "by_liner_stop_hours")]
    lines += ["## Rankings (shortest first)", ""]
    lines += [f"- {label}: cans {', '.join(str(p) for p in report.get(key) or []) or DASH}"
              for label, key in rankings]
    lines += ["", "Why each can wears as it does (the gravity in its frame against the loads): "
              "`cans.md`; every figure per can: `cans.csv`, `cans.json`.", ""]
    lines += ["## Around the ring", ""]
    lines += _figure(out_dir, "can_ring.png", "Severity per can and hours to limit per can "
                                              "and part")
    lines += ["## Settings", "", md_table(["item", "value"], [
        ["session", f"`{report.get('session')}`"], ["cans", report.get("cans")],
        ["service hours S (the hours the wear is extrapolated to)", fmt_hours(service)],
        ["points", f"{report.get('computed', 0)} computed, {report.get('skipped', 0)} resumed, "
                   f"{report.get('failed', 0)} failed of {report.get('points')}"],
        ["wall time", fmt(report.get("wall_s"), unit="s")]])]
    return _write(out_dir, f"{Path(str(report.get('session'))).stem}: wear around the ring of "
                           f"{report.get('cans')} cans", lines)


# ----------------------------------------------------------------- compare


def write_compare_report(out_dir: Path, *, a: dict, b: dict, name_a: str, name_b: str,
                         ensemble: dict | None = None) -> Path:
    """The comparison's report: both sides' verdicts on the opening line, both sides' flags,
    then the design table of comparison.md (masses, per-group changes, the intervals and what
    sets them; the ensemble's band when one ran) and each side's settings.  ``a``, ``b``: the
    two run summaries as ``combviz compare`` passes them to ``write_comparison``."""
    from .compare import (
        attach_ensemble,
        comparison_markdown,
        comparison_rows,
        ensemble_markdown,
    )

    if name_a == name_b:  # two sessions of one design: their sessions' names tell them apart
        sa, sb = a.get("session"), b.get("session")
        name_a, name_b = (sa, sb) if sa and sb and sa != sb else (f"{name_a} (A)", f"{name_b} (B)")
    rows = comparison_rows(a, b)
    attach_ensemble(rows, ensemble)
    body = comparison_markdown(rows, a, b, name_a, name_b).split("\n", 1)[1].lstrip("\n")
    if ensemble:
        body += "\n" + "\n".join(ensemble_markdown(rows, ensemble))
    lines = [f"A = {name_a}: {_verdict_line(a)} B = {name_b}: {_verdict_line(b)}", ""]
    flags = ([f"**{name_a} (A)**: {f}" for f in _flags(a)]
             + [f"**{name_b} (B)**: {f}" for f in _flags(b)])
    lines += _flag_lines(flags)
    lines += [body.split("\n", 1)[1] if body.startswith("**Inspection interval") else body, ""]
    lines += _group_pair_lines(a, b, name_a, name_b)
    lines += ["## Settings", ""]
    lines += [md_table(["", name_a, name_b], _settings_rows(a, b))]
    return _write(out_dir, f"Design comparison: {name_a} → {name_b}", lines)


def _group_pair_lines(a: dict, b: dict, name_a: str, name_b: str) -> list[str]:
    """Each side's wear per group: depth, limit, hours (the run report's wear table, side by
    side)."""
    ga, gb = a.get("groups") or {}, b.get("groups") or {}
    names = list(dict.fromkeys([*ga, *gb]))
    rows = []
    for g in names:
        da, db = ga.get(g) or {}, gb.get(g) or {}
        if number(da.get("limit_mm")) is None and number(db.get("limit_mm")) is None:
            continue
        rows.append([group_label(g), depth_dual(da.get("wear_depth_mm")),
                     depth_dual(db.get("wear_depth_mm")), depth_dual(da.get("limit_mm")),
                     depth_dual(db.get("limit_mm")), _h(da.get("hours_to_limit")),
                     _h(db.get("hours_to_limit")), lv_dual(da.get("mean_lv_w")),
                     lv_dual(db.get("mean_lv_w"))])
    if not rows:
        return []
    return ["## Wear per group, both designs", "",
            md_table(["group", f"depth {name_a}", f"depth {name_b}", f"limit {name_a}",
                      f"limit {name_b}", f"hours to limit {name_a}",
                      f"hours to limit {name_b}", f"L·V {name_a}", f"L·V {name_b}"], rows)]


def _settings_rows(a: dict, b: dict) -> list[list]:
    sa, sb = a.get("settings") or {}, b.get("settings") or {}
    return [["design", a.get("design"), b.get("design")],
            ["session", a.get("session"), b.get("session")],
            ["design file", a.get("design_file"), b.get("design_file")],
            ["time step", fmt(sa.get("dt_s"), unit="s"), fmt(sb.get("dt_s"), unit="s")],
            ["simulated", fmt(sa.get("simulated_s"), unit="s"),
             fmt(sb.get("simulated_s"), unit="s")],
            ["service hours", fmt_hours(sa.get("service_hours")),
             fmt_hours(sb.get("service_hours"))],
            ["depth basis", a.get("depth_basis"), b.get("depth_basis")]]


# ----------------------------------------------------------------- studies


def _param_cell(x, unit: str | None) -> str:
    v = number(x)
    if v is None:
        return DASH
    if unit == "m":
        return f"{fmt(1e3 * v, 4)} mm ({fmt(1e3 * v / 25.4, 4)} in)"
    if unit == "rad":
        return f"{fmt(math.degrees(v), 4)} deg"
    return f"{fmt(v, 4)} {unit or ''}".strip()


def _study_flags(records: list[dict]) -> list[str]:
    flags = []
    for rec in records:
        r = rec.get("result") or {}
        if r.get("error"):
            flags.append(f"**point {rec.get('id')} failed**: {r['error']}")
            continue
        mine = _flags(point_summary(r))
        if mine:
            flags.append(f"**point {rec.get('id')}**: " + "; ".join(mine))
    return flags


def write_sweep_report(out_dir: Path, report: dict, records: list[dict]) -> Path:
    """The sweep's report: the best point's verdict, the warnings of every point, the table
    of points (parameters, interval, what sets it, each limited group's hours to limit), the
    largest effects, the tornado chart and the settings.  ``report``: sweep.json's content."""
    params = report.get("parameters") or {}
    ok = [r for r in records if not (r.get("result") or {}).get("error")]
    timed = [r for r in ok if number(r["result"].get("inspection_interval_h")) is not None]
    best = max(timed, key=lambda r: r["result"]["inspection_interval_h"], default=None)
    lines = []
    if best is not None:
        at = ", ".join(f"{(params.get(k) or {}).get('label') or k} = "
                       f"{_param_cell(v, (params.get(k) or {}).get('unit'))}"
                       for k, v in best["params"].items())
        lines += [_verdict_line(point_summary(best["result"]))
                  + f" The longest of the sweep, at {at} (point `{best['id']}`).", ""]
    else:
        lines += [_verdict_line({}), ""]
    flags = _study_flags(records)
    if report.get("interrupted"):
        flags.insert(0, "**interrupted**: not every point was computed (rerun with --resume)")
    lines += _flag_lines(flags)
    lines += _points_table(records, params)
    eff = sorted((e for e in report.get("effects") or [] if number(e.get("change_pct"))
                  is not None), key=lambda e: -abs(e["change_pct"]))[:12]
    if eff:
        lines += ["## Largest effects", "",
                  "Each parameter's effect, low to high end of its range, as % of the "
                  "quantity's mean over the sweep (sweep.json's effects; all in effects.csv).",
                  "", md_table(["parameter", "group", "quantity", "at the low end",
                                "at the high end", "change"],
                               [[e.get("label") or e.get("parameter"), group_label(e["group"]),
                                 {"lv_w": "L·V", "hours_to_limit": "hours to limit"}.get(
                                     e["quantity"], e["quantity"]),
                                 *(_effect_cell(e.get(end), e["quantity"])
                                   for end in ("low", "high")),
                                 f"{e['change_pct']:+.1f} %"] for e in eff])]
    lines += _figure(out_dir, "tornado.png", "Effect of each parameter")
    lines += _study_settings(report, params)
    return _write(out_dir, f"Sweep {Path(str(report.get('study'))).stem} "
                           f"({report.get('design')}, {report.get('points')} points)", lines)


def _effect_cell(x, quantity: str) -> str:
    return (lv_dual(x) if quantity == "lv_w" else _h(x) if quantity == "hours_to_limit"
            else fmt(x, 4))


def _points_table(records: list[dict], params: dict) -> list[str]:
    groups: list[str] = []
    for rec in records:
        for g, v in ((rec.get("result") or {}).get("groups") or {}).items():
            if number((v or {}).get("limit_mm")) is not None and g not in groups:
                groups.append(g)
    head = ["point", *[(params.get(k) or {}).get("label") or k for k in params],
            "inspection interval", "set by", "steady", *[f"{g}: hours to limit" for g in groups]]
    rows = []
    for rec in records:
        r = rec.get("result") or {}
        cells = [f"`{rec.get('id')}`", *[_param_cell((rec.get("params") or {}).get(k),
                                                     (params.get(k) or {}).get("unit"))
                                         for k in params]]
        if r.get("error"):
            rows.append(cells + [f"failed: {r['error']}"] + [DASH] * (len(head) - len(cells) - 1))
            continue
        sb = r.get("set_by") or {}
        st = (r.get("steady") or {}).get("steady")
        cells += [_h(r.get("inspection_interval_h")), sb.get("component") or sb.get("group")
                  or DASH, DASH if st is None else ("yes" if st else "**no**")]
        cells += [_h(((r.get("groups") or {}).get(g) or {}).get("hours_to_limit"))
                  for g in groups]
        rows.append(cells)
    return ["## Points", "", "One row per point (sweep.csv holds every figure of each).", "",
            md_table(head, rows)]


def _study_settings(report: dict, params: dict) -> list[str]:
    rows = [["study file", f"`{report.get('study')}`"],
            ["session", f"`{report.get('session')}`"]]
    if report.get("design"):
        rows.append(["design of the study", report.get("design")])
    for k, p in params.items():
        if p.get("levels"):
            what = "levels " + ", ".join(_param_cell(v, p.get("unit")) for v in p["levels"])
        elif p.get("distribution"):
            what = (f"{p['distribution']}: " + ", ".join(
                f"{q} {_param_cell(p.get(q), p.get('unit'))}" for q in
                ("mean", "std", "min", "mode", "max") if p.get(q) is not None)
                + (" (a deviation from the session's value)" if p.get("deviation") else ""))
        else:
            what = (f"{_param_cell(p.get('min'), p.get('unit'))} to "
                    f"{_param_cell(p.get('max'), p.get('unit'))}")
        keys = ", ".join(f"`{x}`" for x in p.get("keys") or [k])
        rows.append([f"parameter {p.get('label') or k}", f"{what} ({keys})"])
    run = report.get("run") or {}
    if run:
        rows.append(["run settings", ", ".join(f"{k} = {v}" for k, v in run.items())])
    rows.append(["points", f"{report.get('computed', 0)} computed, {report.get('skipped', 0)} "
                           f"resumed, {report.get('failed', 0)} failed"])
    rows.append(["wall time", fmt(report.get("wall_s"), unit="s")])
    return ["## Settings", "", md_table(["item", "value"], rows)]


def write_uq_report(out_dir: Path, summary: dict, records: list[dict]) -> Path:
    """The tolerance Monte Carlo's report: the median interval and its spread on the opening
    line, the warnings of every sample, the table of each component's and group's hours to
    limit (P of reaching it before the interval I, its 95 % interval, P5, P50, P95), what sets
    the interval, the histograms and the settings.  ``summary``: uq.json's content."""
    iv = summary.get("inspection_interval") or {}
    set_by = summary.get("interval_set_by") or {}
    top = max(set_by, key=set_by.get) if set_by else None
    I = number(summary.get("interval_h"))  # noqa: E741 - the interval, as in the docs
    p = number(iv.get("p_exceed"))
    lines = [_verdict_line({"inspection_interval_h": iv.get("p50_h"), "interval_set_by": top})
             + f" Median of {summary.get('ran')} samples; P5 to P95 {_h(iv.get('p5_h'))} to "
             f"{_h(iv.get('p95_h'))}; P(a limit before {fmt_hours(I)}) = "
             + (DASH if p is None else f"{p:.3f}") + ".", ""]
    flags = _study_flags(records)
    if summary.get("interrupted"):
        flags.insert(0, "**interrupted**: not every sample was computed (rerun with --resume)")
    lines += _flag_lines(flags)

    def row(name, d):
        ci = d.get("ci95") or [None, None]
        pe = number(d.get("p_exceed"))
        return [name, d.get("samples"), DASH if pe is None else f"{pe:.3f}",
                DASH if ci[0] is None else f"{ci[0]:.3f} to {ci[1]:.3f}", _h(d.get("p5_h")),
                _h(d.get("p50_h")), _h(d.get("p95_h")), d.get("never", 0)]

    head = ["", "samples", f"P(limit < {fmt_hours(I)})", "95 % interval of P", "P5", "P50",
            "P95", "never reached"]
    rows = [row(f"`{c}`", d) for c, d in (summary.get("components") or {}).items()]
    rows.append(row("**inspection interval (first limit)**", iv))
    lines += ["## Hours to limit per component", "",
              "P is the share of the samples whose hours to limit fall below the interval I; "
              "its 95 % interval is the Wilson score interval (sampling error only, not model "
              "error).", "", md_table(head, rows)]
    grows = [row(group_label(g), d) for g, d in (summary.get("groups") or {}).items()]
    if grows:
        lines += ["## Hours to limit per contact group", "", md_table(head, grows)]
    if set_by:
        lines += ["Interval set by: " + ", ".join(f"`{c}` in {k} of {summary.get('ran')} "
                                                  "samples" for c, k in set_by.items()) + ".", ""]
    lines += _figure(out_dir, "uq_hist.png", "Hours to wear limit over the samples")
    lines += _study_settings({**summary, "design": "mc"}, summary.get("parameters") or {})
    return _write(out_dir, f"Tolerance Monte Carlo {Path(str(summary.get('study'))).stem} "
                           f"({summary.get('samples')} samples)", lines)


def write_optimize_report(out_dir: Path, report: dict, records: list[dict]) -> Path:
    """The optimizer's report: the best design's verdict, the warnings of the baseline, the
    best design and every evaluation (counted), the baseline against the best (objective,
    interval, what sets it, parameters, constraints), the convergence figure and the
    settings.  ``report``: optimize.json's content; ``records``: its evaluations."""
    best, base = report.get("best"), report.get("baseline") or {}
    obj = report.get("objective") or {}
    by_id = {rec.get("id"): rec for rec in records}
    params = list(((best or {}).get("params") or base.get("params") or {}))
    if best is not None:
        imp = number(best.get("improvement_pct"))
        lines = [_verdict_line(point_summary((by_id.get(best["id"]) or {}).get("result") or {}))
                 + f" The best feasible design of {report.get('evaluations')} evaluated "
                 f"(point `{best['id']}`): {obj.get('quantity')} = {fmt(best.get('objective'), 4)}"
                 + ("" if imp is None else f", {imp:+.1f} % against the baseline") + ".", ""]
    else:
        lines = [_verdict_line({}) + " No feasible design was found.", ""]
    flags = []
    if report.get("interrupted"):
        flags.append("**interrupted**: the optimizer stopped early (rerun with --resume)")
    for label, rid in (("best", (best or {}).get("id")),
                       ("baseline", records[0].get("id") if records else None)):
        r = (by_id.get(rid) or {}).get("result") or {}
        mine = _flags(point_summary(r)) if rid and not r.get("error") else []
        if mine:
            flags.append(f"**{label}** (`{rid}`): " + "; ".join(mine))
    others = [rec for rec in records if _flags(point_summary(rec.get("result") or {}))
              or (rec.get("result") or {}).get("error")]
    if others:
        flags.append(f"{len(others)} of {len(records)} evaluations carry a warning or failed "
                     "(optimize.csv: `error`, `steady`)")
    lines += _flag_lines(flags)
    rows = [["objective " + f"({obj.get('sense')} {obj.get('quantity')})",
             fmt(base.get("objective"), 4), fmt((best or {}).get("objective"), 4)],
            ["inspection interval", _h(base.get("inspection_interval_h")),
             _h((best or {}).get("inspection_interval_h"))],
            ["set by", (base.get("set_by") or {}).get("component") or DASH,
             ((best or {}).get("set_by") or {}).get("component") or DASH],
            ["feasible", "yes" if base.get("feasible") else "**no**",
             "yes" if best is not None else DASH]]
    rows += [[f"`{k}`", fmt((base.get("params") or {}).get(k), 6),
              fmt(((best or {}).get("params") or {}).get(k), 6)] for k in params]
    rows += [[f"constraint {k}", DASH, fmt(v, 4)]
             for k, v in ((best or {}).get("constraints") or {}).items()]
    lines += ["## Baseline and best design", "", md_table(["", "baseline", "best"], rows)]
    if report.get("session_file"):
        lines += [f"The best design is written as a session: `{report['session_file']}`.", ""]
    lines += _figure(out_dir, "convergence.png", "Convergence of the optimizer")
    lines += ["## Settings", "", md_table(["item", "value"], [
        ["study file", f"`{report.get('study')}`"], ["session", f"`{report.get('session')}`"],
        ["optimizer", report.get("optimizer")],
        ["constraints", "; ".join(", ".join(f"{k} {v}" for k, v in c.items() if v is not None)
                                  for c in report.get("constraints") or []) or DASH],
        ["evaluations", f"{report.get('computed', 0)} computed, {report.get('skipped', 0)} "
                        f"resumed, {report.get('failed', 0)} failed"],
        ["wall time", fmt(report.get("wall_s"), unit="s")]])]
    return _write(out_dir, f"Optimization {Path(str(report.get('study'))).stem}", lines)


def write_attribute_report(out_dir: Path, rep: dict, attribution_md: str) -> Path:
    """The attribution's report: A's and B's verdicts on the opening line, the warnings of
    A and B and the failed points, then attribution.md (the changes, their ΔL, ΔV, ΔL·V,
    interval and motion path, the figure).  ``rep``: attribution.json's content."""
    pts = {p["point"]: p for p in rep.get("interval") or []}
    figs = {k: (v or {}).get("figures") or {} for k, v in (rep.get("point_results") or {}).items()}
    la, lb = (rep.get("a") or {}).get("label"), (rep.get("b") or {}).get("label")
    line = []
    for side, label in (("A", la), ("B", lb)):
        p = pts.get(side) or {}
        line.append(f"{side} = {label}: " + _verdict_line(
            {"inspection_interval_h": p.get("interval_h"), "interval_set_by": p.get("set_by")}))
    flags = [f"**point {e['point']} failed**: {e['error']}" for e in rep.get("errors") or []]
    for side, label in (("A", la), ("B", lb)):
        mine = [] if figs.get(side, {}).get("error") else _flags(point_summary(figs.get(side, {})))
        if mine:
            flags.append(f"**{label} ({side})**: " + "; ".join(mine))
    if rep.get("interrupted"):
        flags.insert(0, "**interrupted**: not every point was computed (rerun with --resume)")
    body = attribution_md.split("\n", 1)[1] if attribution_md.startswith("# ") else attribution_md
    return _write(out_dir, f"Design-change attribution: {la} → {lb}",
                  [" ".join(line), "", *_flag_lines(flags), body.strip(), ""])
