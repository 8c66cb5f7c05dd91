"""``report.md`` and its figures for one run, from plain data (a summary dict and arrays)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from combviz.figures import steady_max
from combviz.fileio import atomic_save_figure, atomic_write_text

from . import plots, wearmaps
from ._render import render
from .textcheck import text_layout_path, write_text_layout
from ._util import (
    DASH,
    DRIVER_MEANING,
    KG_PER_LB,
    M_PER_IN,
    MM_PER_IN,
    depth_dual,
    fmt,
    fmt_hours,
    group_label,
    load_dual,
    lv_dual,
    md_table,
    number,
    velocity_dual,
)

# the figure files write_report owns in out_dir (stale ones are removed when not redrawn)
FIGURES = {
    "bars": "hula_finger_wear.png",
    "contour": "worst_finger_map.png",
    "surface": "worst_finger_surface.png",
    "series": "finger1_timeseries.png",
    "zoom": "finger1_timeseries_zoom.png",
}
HTML = "report.html"  # the self-contained copy of report.md (figures embedded)
KG_M2_PER_LB_IN2 = KG_PER_LB * M_PER_IN ** 2
OPEN = "open"  # a velocity of a group or contact that never closes
# the maps shaped like the parts (written when the run has them: combviz.wear.partmaps)
PART_FIGURES = {
    "ring": "hula_ring_map.png",
    "parts": "part_wear_maps.png",
}
# the same figures of a design without hula fingers (the generic report), named for a contact
CONTACT_FIGURES = {
    "contour": "worst_contact_map.png",
    "surface": "worst_contact_surface.png",
    "series": "worst_contact_timeseries.png",
    "zoom": "worst_contact_timeseries_zoom.png",
}
ZOOM_CYCLES = 5  # the zoom shows the last cycles when the record holds many more


def _set_by_group(summary: dict) -> str | None:
    """The group named by ``interval_set_by`` ('nozzle_liner (component nozzle)')."""
    s = summary.get("interval_set_by") or ""
    key = s.split(" (")[0].strip()
    return key if key in (summary.get("groups") or {}) else None


def _headline(summary: dict) -> list[str]:
    """The verdict first (combviz.verdict: one line), the other depth basis below it as a
    sensitivity with its reason, the validity flags, then the interval in words."""
    from combviz import verdict as vd

    v = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else None
    if v is None:
        v = vd.verdict(summary)
    out = [f"**Verdict: {v['line']}**", ""]
    sens = vd.sensitivity_lines(v)
    if sens:
        out += [f"- {s[0].upper()}{s[1:]}" for s in sens] + [""]
    fl = v.get("flags") or []
    if fl:
        out += ["Validity flags:", ""]
        out += [f"- **{'NOT VALID' if not f['valid'] else 'flag'}** `{f['code']}`: {f['message']}"
                for f in fl] + [""]
    interval = number(summary.get("inspection_interval_h"))
    set_by = summary.get("interval_set_by")
    service = number((summary.get("settings") or {}).get("service_hours"))
    if interval is None:
        line = ("Inspection interval (computed): not determined — no component with a wear "
                "limit reaches it in the results.")
    else:
        # plain text: the verdict line above is the one headline that says the interval
        line = (f"Inspection interval (computed): {fmt_hours(interval)}, set by "
                f"{set_by or DASH}.")
        if service is not None:
            if interval < service:
                line += (f" That is less than the **service hours** ({fmt_hours(service)}, the "
                         "assumed period the wear is extrapolated to): this component reaches its "
                         "wear limit first.")
            else:
                line += (" No component reaches its wear limit within the **service hours** "
                         f"({fmt_hours(service)}, the assumed period the wear is extrapolated "
                         "to).")
    basis = summary.get("depth_basis")
    if basis:
        line += f" Depth basis: **{basis}** ({BASIS_MEANING.get(basis, basis)})."
    return out + [line, ""]


BASIS_MEANING = {
    "component": "the study's reading: a component's worn volume over its whole footprint, "
                 "i.e. its junctions' mean L·V; crowned hula fingers per finger",
    "worst_junction": "the deepest junction over its own footprint",
}


def _components_section(summary: dict) -> list[str]:
    """Each wearing component: limit and its source, depth by both bases, part size, status."""
    comps = summary.get("components") or {}
    if not comps:
        return []
    from combviz import verdict as vd

    service = number((summary.get("settings") or {}).get("service_hours"))
    hrs = fmt_hours(service) if service is not None else "the service hours"
    v = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else vd.verdict(summary)
    mine: dict[str, list[dict]] = {}
    for f in v.get("flags") or []:
        if f.get("where") in comps:
            mine.setdefault(f["where"], []).append(f)
    rows = []
    for c, d in comps.items():
        bb = d.get("by_basis") or {}
        comp_b, worst_b = bb.get("component") or {}, bb.get("worst_junction") or {}
        h_c = vd.life({**d, **comp_b})["hours"]  # its limit or its wear-through, the first
        h_w = vd.life({**d, **worst_b, "hours_to_wear_through":
                       d.get("worst_junction_hours_to_wear_through")})["hours"]
        rows.append([
            f"`{c}`", depth_dual(d.get("limit_mm")),
            depth_dual(comp_b.get("wear_depth_mm")) + (
                " (per finger)" if comp_b.get("applied") == "per_junction" else ""),
            fmt_hours(h_c) if h_c is not None else DASH,
            f"{depth_dual(d.get('worst_junction_wear_depth_mm'))} (`{d.get('worst_junction')}`)",
            fmt_hours(h_w) if h_w is not None else DASH,
            depth_dual(d.get("part_size_mm")) if number(d.get("part_size_mm")) is not None
            else "not given",
            _component_status(c, d, mine.get(c) or [])])
    out = ["## Components: limits and life", "",
           f"Depth after {hrs} by both readings: the component's (its junctions' total worn "
           "volume over its footprint: the number of junctions × the per-junction footprint) and "
           "the worst junction's (over its own footprint). The hula fingers are read per finger "
           "under both. The interval follows the selected basis "
           f"(**{summary.get('depth_basis') or 'component'}**).", "",
           md_table(["component", "limit", f"component depth after {hrs}",
                     "component hours to limit", "worst junction depth",
                     "worst junction hours to limit", "part size", "status"], rows),
           "Where each limit comes from:", ""]
    out += [f"- `{c}`: {d.get('limit_source') or d.get('note') or DASH}" for c, d in comps.items()]
    return out + [""]


_STATUS_WORDS = {"worn_through": "**worn through**", "past_limit": "**past its limit**"}


def _component_status(name: str, d: dict, fl: list[dict]) -> str:
    """The Components table's status: the component's flags (never "ok" past its limit or worn
    through), what its life is when its limit is deeper than its part, then its status text;
    "ok" only when none of these."""
    from combviz.verdict import life

    words = list(dict.fromkeys(_STATUS_WORDS[f["code"]] for f in fl
                               if f["code"] in _STATUS_WORDS))
    text = d.get("status")
    if text and text.startswith(f"{name}: "):
        text = text[len(name) + 2:]
    if any(f["code"] == "limit_deeper_than_part" for f in fl):
        words.append(life(d)["note"])
        text = None  # the note says it, with the life
    parts = words + ([text] if text else [])
    return "; ".join(parts) if parts else "ok"


def _calibration_section(summary: dict) -> list[str]:
    """Where the run's values were fitted and how well: the calibration's source, each target's
    residual, whether it is within the calibration's tolerance, whether the optimizer converged,
    which values it set and why this run may be outside it (summary["calibration"])."""
    from combviz import verdict as vd

    cal = summary.get("calibration")
    if not isinstance(cal, dict):
        return []
    tol = number(cal.get("tolerance"))
    rows = []
    for r in cal.get("residuals") or []:
        res = number(r.get("residual"))
        rows.append([group_label(r.get("group") or DASH), f"`{r.get('quantity')}`",
                     fmt(r.get("target"), 4), fmt(r.get("model"), 4),
                     DASH if res is None else f"{100 * res:+.1f} %",
                     DASH if res is None or tol is None else
                     ("within" if abs(res) <= tol else "**outside**")])
    out = ["## Calibration: where the values were fitted, and how well", "",
           (vd.calibration_quality(cal) or "calibration") + ".", ""]
    if cal.get("optimizer"):
        out += [f"Optimizer: {cal['optimizer']}", ""]
    if rows:
        out += [md_table(["group", "quantity", "target", "model", "residual",
                          f"within {fmt(100 * tol) if tol is not None else DASH} %"], rows)]
    keys = cal.get("keys") or []
    if keys:
        out += ["Values the calibration set (the only ones this report calls calibrated): "
                + ", ".join(f"`{k}`" for k in keys) + ".", ""]
    for o in cal.get("outside") or []:
        out += [f"- **Outside the calibration**: {o}."]
    if cal.get("outside"):
        out.append("")
    for w in cal.get("warnings") or []:
        out += [f"- Calibration warning: {w}"]
    return out + ([""] if cal.get("warnings") else [])


def _value(v) -> str:
    """A free-form value: numbers to 4 digits, lists joined, nothing as DASH."""
    if number(v) is not None:
        return fmt(v, 4)
    if isinstance(v, list | tuple):
        return ", ".join(_value(x) for x in v) or DASH
    return DASH if v is None or v == "" else str(v)


def _design_section(summary: dict) -> list[str]:
    st = summary.get("settings") or {}
    rows = [
        ["design", summary.get("design")],
        ["design file", summary.get("design_file")],
        ["session", summary.get("session")],
        ["service hours (assumed period the wear is extrapolated to)",
         fmt_hours(st.get("service_hours"))],
        ["time step", fmt(st.get("dt_s"), unit="s")],
        ["simulated", fmt(st.get("simulated_s", st.get("duration_s")), unit="s")],
    ]
    if number(st.get("window_start_s")) is not None:
        rows.append(["steady window",
                     f"{fmt(st.get('window_start_s'))} – {fmt(st.get('window_end_s'))} s"])
    cyc = number(st.get("cycle_s"))
    if cyc:
        rows.append(["averaging cycle", f"{fmt(cyc * 1e3)} ms ({fmt(1.0 / cyc)} Hz)"])
    stop = st.get("stop") or {}
    if stop:
        blocks = f"{stop.get('block_cycles')}-cycle blocks within {fmt(100 * stop.get('tolerance', 0))} %"
        rows.append(["run length", f"stopped when steady at {fmt(st.get('window_end_s'))} s "
                     f"(two successive {blocks}; at most {fmt(stop.get('max_duration_s'))} s)"
                     if stop.get("stopped") else
                     f"**not steady** by {fmt(st.get('window_end_s'))} s, the longest allowed "
                     f"(block changes {', '.join(fmt(100 * c) + ' %' for c in stop.get('changes', [])[-2:])}"
                     f"; {blocks} needed): figures from the last half of the run"])
    if summary.get("interrupted"):
        rows.append(["**run interrupted**", "results cover only the part computed"])
    out = ["## Design and operating point", "", md_table(["item", "value"], rows)]
    op = summary.get("operating_point") or {}
    if op:
        out += ["Operating point:", ""]
        out += [f"- {k}: {_value(v)}" for k, v in op.items()]
        out.append("")
    return out


def _installed_section(summary: dict) -> list[str]:
    """The static equilibrium the run started from (combviz/combustor/install.py)."""
    from combviz import verdict as vd

    inst = summary.get("installed_state")
    if not inst:
        return []
    out = ["## Installed state", "",
           "The run starts at rest from the static equilibrium under gravity and the static loads "
           f"(damped relaxation, {inst.get('settle_steps', DASH)} steps; largest residual force "
           f"{inst.get('residual_ratio', 0):.1e} of {vd.RESIDUAL_SCALE}"
           + ("" if inst.get("converged") else "; **the stop-gap shims did not converge**")
           + ("" if inst.get("settle_converged", True) else
              "; **the relaxation did not reach its tolerance: the start is not at rest**") + ").",
           "", "| body | transverse displacement | COM displacement x, y, z |", "|---|---|---|"]
    for b, d in inst.get("com_displacement_m", {}).items():
        sag = inst.get("transverse_displacement_m", {}).get(b)
        out.append(f"| {b} | {DASH if sag is None else f'{1e6 * sag:.1f} µm'} | "
                   + ", ".join(f"{1e6 * v:+.1f}" for v in d) + " µm |")
    off = inst.get("hula_offset_m")
    if off:
        out += ["", f"Installed hula offset (TP bore axis from the liner's finger ring, y, z): "
                    f"{1e6 * off[0]:+.1f}, {1e6 * off[1]:+.1f} µm."]
    loads = inst.get("group_loads_n") or {}
    if loads:
        out += ["", "Installed loads (total per group): " + ", ".join(
            f"{g} {v:,.1f} N" for g, v in loads.items() if v > 0) + "."]
    return out + [""]


def _steady_section(summary: dict) -> list[str]:
    s = summary.get("steady")
    out = ["## Steady-window check", ""]
    if not s:
        return out + ["Not checked: the summary holds no steady-window result.", ""]
    tol, ch = number(s.get("tolerance")), number(s.get("max_change"))

    def pct(x):
        return DASH if x is None else f"{100 * x:.2g} %"

    detail = (f"largest change of a contact's mean L·V or L between the last two blocks of "
              f"cycles: {pct(ch)} (tolerance {pct(tol)})")
    if s.get("worst_contact"):
        detail += f", at `{s['worst_contact']}`"
    detail += f"; {s.get('cycles_in_window', DASH)} complete cycles in the window."
    if s.get("steady"):
        out.append(f"**Steady** — {detail} The means are settled; the wear figures stand.")
    else:
        out.append(f"**Not steady** — {detail} The means are still drifting: treat the wear "
                   "figures and the interval as provisional and lengthen the run.")
    if s.get("note"):
        out += ["", f"Note: {s['note']}"]
    st = summary.get("stability") or {}
    if st.get("accurate") is False:
        out += ["", f"**Warning:** {st.get('note')}"]
    elif st.get("note"):
        out += ["", f"Time step: {st['note']}."]
    return out + [""]


def _driver_numbers(dn) -> str:
    if not isinstance(dn, dict) or not dn:
        return ""
    return ", ".join(f"{k} {fmt(v) if number(v) is not None else v}" for k, v in dn.items())


def _group_sections(summary: dict) -> list[str]:
    groups = summary.get("groups") or {}
    if not groups:
        return ["## Contact groups", "", "No contact groups in the results.", ""]
    setter = _set_by_group(summary)
    service = number((summary.get("settings") or {}).get("service_hours"))

    def name(g):
        return f"**{group_label(g)}** ◀" if g == setter else group_label(g)

    loads = [[name(g), _contacts_cell(d), load_dual(d.get("mean_load_n")),
              _velocity_cell(d), lv_dual(d.get("mean_lv_w")),
              _velocity_cell(d, "mean_rubbing_velocity_m_s"), _share_cell(d.get("slip_share")),
              _fretting_cell(d.get("fretting_energy_per_cycle_j")), d.get("driver") or DASH]
             for g, d in groups.items()]
    hrs = fmt_hours(service) if service is not None else "service"
    wear = []
    from combviz.verdict import life

    for g, d in groups.items():
        h = life(d)["hours"]  # to its limit, or to wearing through its part if that is first
        wear.append([name(g), fmt(d.get("wear_rate_mm3_per_h"), unit="mm³/h"),
                     depth_dual(d.get("wear_depth_mm")), depth_dual(d.get("max_wear_depth_mm")),
                     depth_dual(d.get("limit_mm")),
                     fmt_hours(h) if h is not None else
                     (f"{DASH} (no limit given)" if number(d.get("limit_mm")) is None else DASH)])
    out = ["## Contact groups", "",
           "Time means over the steady window, per junction (a junction's load and L·V are the "
           "sums over its sub-contacts, its V = L·V / L) and averaged over the group's junctions, "
           "as in every other output of this run. A contact that never touches in the window is "
           "*open*: it has no velocity. V is the **slip** (sliding) velocity and L·V = L·V_slip "
           "is the wear driver under Archard's law (wear rate = K·L·V / 3H): a contact stuck "
           "over the window has none. The rubbing velocity is the relative velocity of the "
           "contact points (a stuck contact's elastic deflection included: what an "
           "accelerometer-level reading gives), shown beside it, never used for wear. *Slipping* "
           "is the share of the window's steps with gross slip; *fretting* the Mindlin–"
           "Deresiewicz energy dissipated per cycle by partial slip inside the stuck Hertz "
           "contacts (per junction, mean over the junctions; reported beside Archard, not added "
           "to it). ◀ marks the group that sets the inspection interval.", "",
           md_table(["group", "contacts", "mean load", "mean slip velocity V", "L·V",
                     "mean rubbing velocity", "slipping", "fretting per cycle", "driver"],
                    [[c if c is not None else DASH for c in r] for r in loads]),
           f"Wear extrapolated to {hrs}:", "",
           md_table(["group", "wear rate", f"depth after {hrs}", "worst junction depth",
                     "depth limit", "hours to limit"], wear),
           "Depth and hours to limit follow the depth basis: the group's junctions' total volume "
           "over their footprint (component basis), or its worst junction (worst_junction basis, "
           "and always for the per-finger hula criterion).", ""]
    # driver explanation, once per driver kind present
    by_driver: dict[str, list[str]] = {}
    for g, d in groups.items():
        if d.get("driver"):
            by_driver.setdefault(str(d["driver"]), []).append(g)
    if by_driver:
        out += ["### What drives the wear", ""]
        from combviz.verdict import driver_text

        for drv, gs in by_driver.items():
            meaning = DRIVER_MEANING.get(drv.lower())
            out.append(f"- **{drv.capitalize()}-driven** ({', '.join(f'`{g}`' for g in gs)})"
                       + (f": {meaning}." if meaning else "."))
        out += ["", "Each group against the assembly (the median over the run's wearing "
                "junctions: the words follow its own numbers):", ""]
        out += [f"- `{g}`: {driver_text(d)}." for g, d in groups.items() if driver_text(d)]
        details = [(g, _driver_numbers(d.get("driver_numbers"))) for g, d in groups.items()]
        details = [(g, t) for g, t in details if t]
        if details:
            out += ["", "Driver figures:", ""]
            out += [f"- `{g}`: {t}" for g, t in details]
        out.append("")
    return out


def _contacts_cell(d: dict) -> str:
    n, k = d.get("contacts"), d.get("open_contacts")
    if n is None:
        return DASH
    return f"{n} ({k} open)" if k else str(n)


def _share_cell(x) -> str:
    x = number(x)
    return DASH if x is None else f"{100 * x:.1f} %"


def _fretting_cell(x) -> str:
    x = number(x)
    return DASH if x is None else f"{fmt(1e6 * x)} µJ"


def _velocity_cell(d: dict, key: str = "mean_slip_velocity_m_s") -> str:
    v = d.get(key)
    if v is None and d.get("state") == OPEN:
        return f"{OPEN} (never closes)"
    return velocity_dual(v)


def _bodies_section(summary: dict) -> list[str]:
    """Masses and inertias of every body of the design (SI and US customary)."""
    bodies = summary.get("bodies_table") or []
    if not bodies:
        return []
    rows = []
    for b in bodies:
        pm = b.get("principal_kg_m2") or []
        tiny = 1e-12 * max([abs(x) for x in pm] or [1.0])  # rounding noise of the rotation
        i = {k: (0.0 if abs(v) < tiny else v) for k, v in b["inertia_kg_m2"].items()}
        rows.append([f"`{b['body']}`", fmt(b["mass_kg"], 4),
                     fmt(b["mass_kg"] / KG_PER_LB, 4),
                     ", ".join(fmt(x, 3) for x in b["com_m"]),
                     *(fmt(i[k], 4) for k in ("xx", "yy", "zz", "xy", "xz", "yz")),
                     ", ".join(fmt(x / KG_M2_PER_LB_IN2, 4) for x in pm)])
    return ["## Bodies: masses and inertias", "",
            "Inertia about the centre of mass in the assembly axes (kg·m², products I_xy = "
            "−∫xy dm); principal moments in lb·in² (1 kg·m² = 3417 lb·in²).", "",
            md_table(["body", "mass (kg)", "mass (lb)", "COM x, y, z (m)", "Ixx", "Iyy", "Izz",
                      "Ixy", "Ixz", "Iyz", "principal moments (lb·in²)"], rows)]


def _assumption_line(a) -> str:
    if not isinstance(a, dict):
        return f"- {a}"
    reason = (a.get("reason") or DASH).replace(".;", ";").rstrip(". ")
    cal = " *Calibrated*: the session's calibrated value replaces it." if a.get("calibrated") \
        else (" The design file calls it calibrated, but this run's calibration does not set "
              "it: the design's value is used." if a.get("calibrated_claim") else "")
    if a.get("key"):
        return f"- `{a['key']}` = `{a.get('value')}`: {reason}.{cal}"
    return f"- {reason} ({a.get('file') or 'combviz'})."


def _assumptions_section(summary: dict) -> list[str]:
    items = summary.get("assumptions") or []
    if not items:
        return []
    src = {a.get("file") for a in items if isinstance(a, dict) and a.get("key")}
    return (["## Assumptions", "",
             "Every value the design file marks *assumed* (not given by the reference), with its "
             "reason as the design file states it"
             + (f" ({', '.join(sorted(s for s in src if s))})" if src else "")
             + "; then what the template derived from them.", ""]
            + [_assumption_line(a) for a in items] + [""])


def _finisher(png: Path):
    """The touch-up of a figure before it is saved to ``png``: plain tick labels; with
    ``COMBVIZ_FIGURE_TEXT=1`` also its text layout beside it (combviz.report.textcheck)."""
    if os.environ.get("COMBVIZ_FIGURE_TEXT", "").strip() != "1":
        return _no_offsets

    def finish(fig) -> None:
        _no_offsets(fig)
        write_text_layout(fig, png)

    return finish


def _no_offsets(fig) -> None:
    """Plain tick labels on every axis of a figure: no '+1.203e2' offset or 1e-3 multiplier."""
    from matplotlib.ticker import ScalarFormatter

    for ax in fig.get_axes():
        for axis in (ax.xaxis, ax.yaxis, getattr(ax, "zaxis", None)):
            if axis is None:
                continue
            f = axis.get_major_formatter()
            if isinstance(f, ScalarFormatter):
                f.set_useOffset(False)
                f.set_scientific(False)


def _band_cells(b: dict, dual, *, deciles: bool) -> list[str]:
    """best fit, median, 'min to max' (and '10 to 90 %') of one band (calibration.ensemble.band)."""
    if not b or not b.get("n"):
        return [dual(b.get("best") if b else None), DASH, DASH] + ([DASH] if deciles else [])
    cells = [dual(b.get("best")), dual(b["median"]), f"{dual(b['min'])} to {dual(b['max'])}"]
    if deciles:
        cells.append(DASH if b.get("p10") is None else f"{dual(b['p10'])} to {dual(b['p90'])}")
    return cells


def _ensemble_section(summary: dict) -> list[str]:
    """The calibration ensemble's band of each group's L, V, L·V and of the interval
    (``summary["ensemble"]``, written by ``combviz run --ensemble``)."""
    e = summary.get("ensemble")
    if not e:
        return []
    n = e.get("evaluated") or 0
    how = "through `overrides_from`" if e.get("taken_through_overrides_from") else "its own"
    out = ["## Calibration ensemble: prediction band", "",
           f"The session's calibration ensemble ({how}, from `{e.get('source')}`): "
           f"{n} of {e.get('members')} members evaluated, each the session with that member's "
           "parameter values in place of the best fit's. Band: median, min to max"
           + (" and 10–90 %" if n >= 5 else "") + " over the members; the best fit (this run) "
           "beside. The members all fit the calibration targets within tolerance, so the band "
           "is what the calibration leaves undetermined; it does not include model-form error.",
           ""]
    out += [f"- member {f['member']} failed and is left out: {f['error']}"
            for f in e.get("failed") or []]
    rows = []
    for g, q in (e.get("groups") or {}).items():
        for key, label, dual in (("load_n", "mean load", load_dual),
                                 ("slip_velocity_m_s", "mean slip velocity", velocity_dual),
                                 ("rubbing_velocity_m_s", "mean rubbing velocity (relative)",
                                  velocity_dual),
                                 ("lv_w", "L·V_slip", lv_dual)):
            rows.append([group_label(g) if key == "load_n" else " ", label,
                         *_band_cells(q.get(key) or {}, dual, deciles=n >= 5)])
    rows.append(["inspection interval", "", *_band_cells(e.get("inspection_interval_h") or {},
                                                         fmt_hours, deciles=n >= 5)])
    out += [md_table(["group", "quantity", "best fit", "ensemble median", "min to max"]
                     + (["10–90 %"] if n >= 5 else []), rows)]
    sb = e.get("interval_set_by") or {}
    if sb.get("members"):
        out += [f"Interval set by {sb.get('best') or DASH} in the best fit; in the ensemble by "
                + ", ".join(f"{c} ({k} of {n} members)" for c, k in sb["members"].items()) + ".",
                ""]
    return out


def _motion_section(summary: dict) -> list[str]:
    """Which rigid-body motion of each group's two bodies makes its rubbing (combviz.motion)."""
    rm = summary.get("rubbing_motion") or {}
    if not rm:
        return []
    from combviz.motion import COMPONENTS

    rows = []
    for g, e in rm.items():
        parts = e.get("parts_m_s") or {}
        bodies = ", ".join("/".join(p.get("bodies", [])) for p in e.get("pairs", []))
        rows.append([group_label(g), bodies,
                     *[f"{number(parts.get(c)) * 1e3:.3f}" if number(parts.get(c)) is not None else DASH
                       for c in COMPONENTS],
                     e.get("largest") or DASH])
    return ["## What motion makes the rubbing", "",
            "Each contact's rubbing velocity split exactly into the parts made by the relative "
            "translation (x axial, y lateral, z radial) and rotation (roll, pitch, yaw) of its two "
            "bodies about the centroid of all their contacts; load-weighted mean |part|, mm/s. "
            + ("For the hula ring: yaw rubs the side fingers, pitch the top and bottom ones, "
               "axial translation and roll all of them. " if any(str(g).startswith("hula")
                                                                for g in rm) else "")
            + "The largest part names the motion to change.", "",
            md_table(["group", "bodies", "axial x", "lateral y", "radial z", "roll", "pitch", "yaw",
                      "largest"], rows), ""]


def _finger_section(summary: dict, volumes: dict, worst: str, written: dict) -> list[str]:
    contacts = summary.get("contacts") or {}
    out = ["## Hula seal fingers", ""]
    if not volumes:
        return out + ["No per-finger wear volumes in the results.", ""]
    vals = {k: number(v) for k, v in volumes.items()}
    finite = {k: v for k, v in vals.items() if v is not None}
    out.append(f"{len(volumes)} fingers. Worn volume per finger over the service hours"
               + (f"; worst finger **`{worst}`** ({fmt(vals.get(worst))} mm³)." if worst
                  else "."))
    out.append("")
    by_group: dict[str, list[float]] = {}
    for k, v in finite.items():
        by_group.setdefault((contacts.get(k) or {}).get("group") or DASH, []).append(v)
    if by_group:
        rows = [[group_label(g) if g != DASH else DASH, len(v), fmt(min(v)), fmt(np.mean(v)),
                 fmt(max(v))] for g, v in by_group.items()]
        out += [md_table(["group", "fingers", "min volume (mm³)", "mean (mm³)", "max (mm³)"],
                         rows)]
    if "bars" in written:
        out += [f"![Worn volume per hula finger]({written['bars']})", ""]
    return out + _finger_table_lines(summary)


def _mm_s(x) -> str:
    v = number(x)
    return fmt(None if v is None else 1e3 * v)


def _finger_table_lines(summary: dict) -> list[str]:
    """The per-finger slip table (summary["fingers"]): velocities in mm/s."""
    fingers = summary.get("fingers") or {}
    if not fingers:
        return []
    rows = [[f"`{k}`", fmt(f.get("angle_deg")), group_label(f["group"]) if f.get("group") else DASH,
             fmt(f.get("mean_load_n")), _share_cell(f.get("slip_share")),
             _mm_s(f.get("mean_slip_velocity_m_s")),
             _mm_s(f.get("rms_slip_circumferential_m_s")), _mm_s(f.get("rms_slip_axial_m_s")),
             _mm_s(f.get("rms_rubbing_circumferential_m_s")),
             _mm_s(f.get("rms_rubbing_axial_m_s")), f.get("sliding") or DASH]
            for k, f in fingers.items()]
    return ["### Slip per finger", "",
            "Each finger's slip (the sliding velocity, Archard's V) and rubbing (the contact "
            "points' relative velocity, which counts a stuck finger's elastic stroke) over the "
            "steady window, as rms around the ring (circumferential) and along the axis (axial) "
            "in the finger's own frame; a finger that never slips is stuck.", "",
            md_table(["finger", "angle (deg)", "group", "mean load (N)", "slip share",
                      "mean slip speed (mm/s)", "rms slip circumferential (mm/s)",
                      "rms slip axial (mm/s)", "rms rubbing circumferential (mm/s)",
                      "rms rubbing axial (mm/s)", "slides"], rows)]


def _part_maps_lines(wear_maps: dict | None, written: dict) -> list[str]:
    """The maps shaped like the parts: what each shows, its peak against the table's depth,
    the limit as it reads and the sanity errors (a peak deeper than the part)."""
    parts = {k: m["part"] for k, m in (wear_maps or {}).items() if m.get("part")}
    if not parts:
        return []
    out = []
    if "ring" in written:
        out += ["### The hula ring, unwrapped", "",
                "Every finger to scale on its outline (angle around the seal against the axial "
                "position); blue outline: the scar reaches the finger's edges (the limit).", "",
                f"![Hula ring wear map]({written['ring']})", ""]
    if "parts" in written:
        foot = [p for p in parts.values() if p["kind"] == "footprint"]
        res = next((p for p in foot if p.get("samples")), None)
        out += ["### Fuel nozzle, liner stops, floating seals", "",
                "Each junction's wear deposited where its contacts were over the steady window: "
                "per recorded sample the contact point on the part × load × slip (Archard, "
                "dV = K / (3H) L |v_slip| dt), scaled to the engine's every-step volume, over "
                "the contact's patch (the reference's worn width where it gives one, the "
                "sub-contacts' share of the land along a line contact, else the Hertz patch)."
                + (f" Resolution: {res['samples']} samples of the window, one every "
                   f"{fmt(1e6 * res['sample_interval_s'])} µs." if res and
                   res.get("sample_interval_s") else "")
                + " **The map's peak is a local depth, not the table's depth**: the table keeps "
                "the study's reading, the worn volume over the footprint (V / A).", "",
                f"![Footprint wear maps]({written['parts']})", ""]
        out += [f"- {n}" for n in wearmaps.footprint_notes(wear_maps or {})]
        out += [""] if out[-1] != "" else []
    rows = []
    for k, p in parts.items():
        if p["kind"] == "crown" and k != max(
                (kk for kk, pp in parts.items() if pp["kind"] == "crown"),
                key=lambda kk: parts[kk]["peak_depth_m"]):
            continue  # one finger row (the deepest); the ring shows them all
        lim = p.get("limit_m")
        peak = p.get("local_peak_depth_m", p["peak_depth_m"])  # a deposit: unclipped local
        rows.append([f"`{k}`", p["shows"], depth_dual(1e3 * peak),
                     depth_dual(None if p["table_depth_m"] is None else 1e3 * p["table_depth_m"]),
                     depth_dual(None if lim is None else 1e3 * lim),
                     "**reached**" if p["limit_reached"] else "not reached",
                     "; ".join(p.get("errors") or []) or "ok"])
    out += ["What each map shows (the deepest finger, the nozzle, stops and seals):", "",
            md_table(["map", "shows", "map peak (local)", "table depth", "limit",
                      "limit reached", "check"], rows)]
    errs = [e for p in parts.values() for e in p.get("errors") or []]
    if errs:
        out += ["**Wear-map errors** (a peak deeper than the part: the wear model does not hold "
                "there):", ""] + [f"- {e}" for e in errs] + [""]
    return out


def _map_section(summary: dict, worst: str, worst_map, written: dict,
                 wear_maps: dict | None = None) -> list[str]:
    if worst_map is None:
        return _part_maps_lines(wear_maps, written)
    part = worst_map.get("part")
    if part is not None and part["kind"] == "crown":
        out = [f"## Wear maps: the worst finger (`{worst}`)", "",
               part["shows"] + ". " + part["limit_criterion"] + ": "
               + (f"the scar spans {100 * part['scar_share_of_width']:.0f} % of the finger's "
                  "width, " + ("**past the limit**" if part["limit_reached"]
                               else "within the limit") + ".")]
        out += ["", "The 3D view shows the finger after wear: the flat land the TP bore cut "
                "into the crown.", ""]
        for key, alt in (("contour", "Wear map"), ("surface", "Worn crown")):
            if key in written:
                out += [f"![{alt} of {worst}]({written[key]})", ""]
        return out + _part_maps_lines(wear_maps, written)
    d = np.asarray(worst_map["depth_m"], dtype=float)
    u = np.asarray(worst_map["u_m"], dtype=float)
    v = np.asarray(worst_map["v_m"], dtype=float)
    service = number((summary.get("settings") or {}).get("service_hours"))
    dmax_mm = float(np.nanmax(d)) * 1e3 if np.isfinite(d).any() else None
    noun = "finger" if str(worst).startswith("finger_") else "contact"  # a design of one's own
    out = [f"## Wear map of the worst {noun} (`{worst}`)", ""]
    txt = (f"Map {fmt((u.max() - u.min()) * 1e3)} × {fmt((v.max() - v.min()) * 1e3)} mm "
           f"({u.size} × {v.size} points)" if u.size and v.size else "Empty map")
    if dmax_mm is not None:
        txt += (f"; deepest point {fmt(dmax_mm * 1e3)} µm ({fmt(dmax_mm / MM_PER_IN)} in)")
    if service is not None:
        txt += f" after {fmt_hours(service)}"
    group = ((summary.get("contacts") or {}).get(worst) or {}).get("group")
    limit = number(((summary.get("groups") or {}).get(group) or {}).get("limit_mm"))
    if dmax_mm is not None and limit is not None:
        txt += (f"; the {group} depth limit is {depth_dual(limit)}, which the deepest point "
                + ("**exceeds**" if dmax_mm > limit else "does not reach"))
        if dmax_mm > limit:
            txt += " (dashed line on the contour)"
    out += [txt + ".", ""]
    for key, alt in (("contour", "Wear depth contour"), ("surface", "Worn surface")):
        if key in written:
            out += [f"![{alt} of {worst}]({written[key]})", ""]
    return out + _part_maps_lines(wear_maps, written)


def _series_section(series, written: dict, window_s=None) -> list[str]:
    if series is None:
        return []
    name = series.get("name", "finger 1")
    load = np.asarray(series["load_n"], dtype=float)
    vel = np.asarray(series["rubbing_velocity_m_s"], dtype=float)
    if vel.ndim == 2:
        vel = np.linalg.norm(vel, axis=1)
    out = [f"## Load and rubbing velocity of `{name}`", ""]
    t = np.asarray(series.get("t_s", []), dtype=float)
    if load.size:
        sel = (np.ones(load.shape, bool) if window_s is None or t.size != load.size else
               (t >= window_s[0] - 1e-12) & (t <= window_s[1] + 1e-12))
        if not sel.any():
            sel = np.ones(load.shape, bool)
        vmax = steady_max(t, vel, window_s) if t.size == vel.size else None
        where = "over the steady window" if window_s is not None else "over the run"
        out += [f"{where.capitalize()}: load {load_dual(np.min(load[sel]))} to "
                f"{load_dual(np.max(load[sel]))}; rubbing velocity up to "
                f"{velocity_dual(vmax if vmax is not None else np.max(np.abs(vel)))} (the start-up "
                "transient before the window is left out). Shaded: the steady window the means "
                "are taken over.", ""]
    if "series" in written:
        out += [f"![Load and rubbing velocity of {name}]({written['series']})", ""]
    if "zoom" in written:
        out += [f"The last {ZOOM_CYCLES} cycles:", "",
                f"![Last {ZOOM_CYCLES} cycles of {name}]({written['zoom']})", ""]
    return out


def write_report(out_dir: Path, *, summary: dict, finger_volumes_mm3: dict[str, float],
                 worst_finger: str, worst_map: dict | None,
                 finger1_series: dict | None, title: str,
                 wear_maps: dict | None = None) -> Path:
    """Write ``out_dir/report.md`` and its PNG figures beside it; return the report's path.

    ``summary``: a run summary (see combviz.report).  ``finger_volumes_mm3``: finger contact
    name -> worn volume; bars are coloured by ``summary["contacts"][name]["group"]``.
    ``worst_map``: ``{"u_m": (nu,), "v_m": (nv,), "depth_m": (nu, nv)}`` of ``worst_finger``.
    ``finger1_series``: ``{"t_s", "load_n", "rubbing_velocity_m_s" ((n,) or (n, 3)), "name"}``.
    A figure whose data is empty or None is left out (and an old copy of it removed).
    Every file is written to a temporary name in ``out_dir`` and renamed into place.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summary or {}
    contacts = summary.get("contacts") or {}
    settings = summary.get("settings") or {}
    volumes = dict(finger_volumes_mm3 or {})
    written: dict[str, str] = {}

    names = {**FIGURES, **PART_FIGURES}
    if not volumes:  # a design of one's own: its worst contact, not a finger
        names.update(CONTACT_FIGURES)

    jobs: list[tuple[str, tuple]] = []

    def save(key, draw, *args, **kwargs):  # drawn below, all together (in parallel if safe)
        jobs.append((key, (out_dir / names[key], draw, args, kwargs,
                           _finisher(out_dir / names[key]))))

    if wear_maps:  # the maps shaped like the parts (combviz.wear.partmaps); the slowest first
        parts = {k: m for k, m in wear_maps.items() if m.get("part")}
        if any(m["part"]["kind"] == "crown" for m in parts.values()):
            save("ring", wearmaps.ring_map,
                 parts, groups={k: (contacts.get(k) or {}).get("group") for k in parts},
                 title=f"{title}: hula ring wear, unwrapped")
        save("parts", wearmaps.footprint_maps, parts,
             title=f"{title}: nozzle, stop and seal wear, deposited where the contacts were "
                   "(peaks are local depths)")
    if volumes:
        save("bars", plots.finger_bars,
             volumes, {k: (contacts.get(k) or {}).get("group") for k in volumes},
             worst=worst_finger, title=f"{title}: hula seal worn volume per finger")
    if worst_map is not None and np.size(worst_map.get("depth_m", [])):
        group = (contacts.get(worst_finger) or {}).get("group")
        limit = number(((summary.get("groups") or {}).get(group) or {}).get("limit_mm"))
        save("contour", plots.wear_map_contour, worst_map, name=worst_finger, limit_mm=limit,
             title=f"{title}: wear depth of {worst_finger}")
        save("surface", plots.wear_map_surface, worst_map, name=worst_finger,
             title=f"{title}: worn surface of {worst_finger}")
    else:
        worst_map = None
    if finger1_series is not None and np.size(finger1_series.get("t_s", [])):
        win = (number(settings.get("window_start_s")), number(settings.get("window_end_s")))
        name = finger1_series.get("name", "finger_01")
        save("series", plots.contact_series,
             finger1_series["t_s"], finger1_series["load_n"],
             finger1_series["rubbing_velocity_m_s"], name=name,
             window_s=None if None in win else win,
             title=f"{title}: {name} load and rubbing velocity")
        t = np.asarray(finger1_series["t_s"], dtype=float)
        cyc = number(settings.get("cycle_s"))
        if cyc and cyc > 0 and t.size > 1 and (t[-1] - t[0]) > 4 * ZOOM_CYCLES * cyc:
            save("zoom", plots.contact_series,
                 t, finger1_series["load_n"], finger1_series["rubbing_velocity_m_s"], name=name,
                 t_range_s=(t[-1] - ZOOM_CYCLES * cyc, t[-1]),
                 title=f"{title}: {name}, last {ZOOM_CYCLES} cycles")
    else:
        finger1_series = None
    for (key, _), ok in zip(jobs, render([job for _, job in jobs]), strict=True):
        if ok:
            written[key] = names[key]
    for key, fname in names.items():  # an old figure that was not redrawn would mislead
        if key not in written:
            (out_dir / fname).unlink(missing_ok=True)
            text_layout_path(out_dir / fname).unlink(missing_ok=True)

    lines = [f"# {title}", ""]
    lines += _headline(summary)
    lines += _design_section(summary)
    lines += _bodies_section(summary)
    lines += _installed_section(summary)
    lines += _steady_section(summary)
    lines += _group_sections(summary)
    lines += _components_section(summary)
    lines += _calibration_section(summary)
    lines += _ensemble_section(summary)
    lines += _motion_section(summary)
    lines += _finger_section(summary, volumes, worst_finger, written) if volumes else []
    lines += _map_section(summary, worst_finger, worst_map, written, wear_maps)
    win = (number(settings.get("window_start_s")), number(settings.get("window_end_s")))
    lines += _series_section(finger1_series, written, None if None in win else win)
    lines += _assumptions_section(summary)
    text = "\n".join(lines).rstrip() + "\n"
    path = atomic_write_text(out_dir / "report.md", text)
    from .html import write_html

    write_html(path, title=title)  # report.html: the same report, self-contained
    return path
