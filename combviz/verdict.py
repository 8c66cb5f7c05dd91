"""One verdict per run and the validity flags that travel with its figures.

Pure functions of a run's summary (``combviz.outputs.summary``, ``summary.json``) or of a
study point's figures (``combviz.studies.evaluate.point_figures``): every output (the CLI's
``run``, ``compare`` and ``cans``, report.md, the studies' tables, the browser) shows the line
:func:`verdict_line` makes and the flags :func:`flags` finds, so they cannot disagree.

The verdict follows the life basis of the run (``depth_basis``; the default "component" is the
study's reading: component depth for the nozzle and the floating seal, the per-finger criterion
for the hula).  The other basis (the worst junction over its own footprint) is a *sensitivity*
shown below it with its reason, never a second headline.  A part's life is the earlier of
reaching its limit and wearing through (``combviz.wear.life.life_hours``).

Flags (``code``: what, and whether the figures are valid with it):

* ``interrupted`` -- the run was stopped before its end: **not valid**.
* ``not_steady`` -- the steady-window check (each contact's mean L*V and L between the last two
  blocks of cycles) failed, or the early stop found no two steady blocks by the longest run
  allowed; the message says why the two checks disagree when one passed: **not valid**.
* ``coarse_dt`` -- the time step is too coarse for accuracy (``summary["stability"]``): **not
  valid**.
* ``not_settled`` -- the installed state did not settle (the run does not start at rest):
  **not valid**.
* ``shims_not_converged`` -- the bodies settled, but the stop-shim solve did not bring every
  stop face's installed gap to its declared clearance (``combviz.combustor.install``): **not
  valid**.
* ``worn_through`` -- a component wears through its part within the service hours: a valid,
  important result (past the wear-through the wear model no longer holds for that part, but
  the hours up to it do).
* ``past_limit`` -- a component is past its wear limit at the service hours: a valid result.
* ``limit_deeper_than_part`` -- a limit deeper than the part: the life is the wear-through hour.
* ``outside_calibration`` -- the run is not the calibrated design (another design, or values
  the calibration did not fit): a prediction, valid as one.
* ``calibration_off`` -- the calibration missed its own tolerance or did not converge: its
  quality is stated; the figures stand as the calibrated model's.

``combviz run`` exits with ``EXIT_INVALID`` (4) when a flag of :data:`INVALID` is raised,
unless ``--allow-invalid``.
"""

from __future__ import annotations

import math

from combviz.fileio import number as _num

INVALID = ("interrupted", "not_steady", "coarse_dt", "not_settled", "shims_not_converged")
EXIT_INVALID = 4

BASIS_REASON = {
    "worst_junction": ("the deepest junction over its own footprint instead of the component's "
                       "worn volume over its whole footprint: how unevenly the junctions wear, "
                       "not the interval (the study reads the component's depth)"),
    "component": ("the component's worn volume over its whole footprint (the study's reading) "
                  "instead of the selected basis"),
}


def _hours(x) -> str:
    v = _num(x)
    return "-" if v is None else f"{v:,.0f} h"


def _service_hours(summary: dict) -> float | None:
    s = _num((summary.get("settings") or {}).get("service_hours"))
    return s if s is not None else _num(summary.get("service_hours"))


def life(entry: dict) -> dict:
    """A group's or component's life: {"hours", "by" ("limit" | "worn_through" | None),
    "hours_to_limit", "hours_to_wear_through", "note"} -- the earlier of its limit and its
    wear-through hour; ``note`` says when the part wears through first or its limit is deeper
    than the part."""
    h_lim = _num(entry.get("hours_to_limit"))
    h_thr = _num(entry.get("hours_to_wear_through"))
    hs = [h for h in (h_lim, h_thr) if h is not None]
    hours = min(hs) if hs else None
    by = None
    if hours is not None:
        by = "worn_through" if h_thr is not None and (h_lim is None or h_thr < h_lim) else "limit"
    note = None
    lim, part = _num(entry.get("limit_mm")), _num(entry.get("part_size_mm"))
    if lim is not None and part is not None and lim > part:
        note = (f"its {lim:.3g} mm limit is deeper than the {part:.3g} mm part: the life is the "
                f"wear-through hour ({_hours(h_thr)})")
    elif by == "worn_through":
        note = f"wears through at {_hours(h_thr)}, before its limit ({_hours(h_lim)})"
    return {"hours": hours, "by": by, "hours_to_limit": h_lim, "hours_to_wear_through": h_thr,
            "note": note}


def _set_by(summary: dict, basis: str | None = None) -> dict:
    if basis is not None:
        sb = ((summary.get("inspection_intervals") or {}).get(basis) or {}).get("set_by")
    else:
        sb = summary.get("interval_set_by")
        if not isinstance(sb, dict):
            sb = summary.get("set_by")
    return sb if isinstance(sb, dict) else {}


def _where(sb: dict) -> str:
    c, j = sb.get("component"), sb.get("junction")
    if c and j:
        return f"{c}/{j}"
    return c or j or sb.get("group") or "-"


def _band(summary: dict) -> dict | None:
    e = summary.get("ensemble") or {}
    b = e.get("inspection_interval_h") if isinstance(e, dict) else None
    if not isinstance(b, dict) or not b.get("n"):
        return None
    return {k: b.get(k) for k in ("n", "median", "min", "max", "p10", "p90")}


# --------------------------------------------------------------------------- flags


def _flag(code: str, message: str, where: str | None = None) -> dict:
    return {"code": code, "valid": code not in INVALID, "message": message, "where": where}


def _steady_flag(summary: dict) -> dict | None:
    st = summary.get("steady") or {}
    stop = (summary.get("settings") or {}).get("stop") or summary.get("stop") or {}
    ok = st.get("steady")
    ch, tol = _num(st.get("max_change")), _num(st.get("tolerance"))
    check = (f"the window check finds a {100 * ch:.2f} % change of a contact's mean L*V or L "
             f"between the last two blocks of cycles"
             + (f" at {st['worst_contact']}" if st.get("worst_contact") else "")
             + (f" (tolerance {100 * tol:.3g} %)" if tol is not None else "")
             if ch is not None else (st.get("note") or "the window check has no result"))
    if stop and stop.get("stop_when_steady") and not stop.get("stopped"):
        changes = ", ".join(f"{100 * c:.2f} %" for c in (stop.get("changes") or [])[-2:]) or "-"
        return _flag("not_steady",
                     f"not steady: the early stop found no two steady blocks by "
                     f"{_num(stop.get('t_s')) or 0:.3f} s, the longest allowed (last group "
                     f"changes {changes}, tolerance {100 * (_num(stop.get('tolerance')) or 0):.1f}"
                     f" %); {check}: the figures are provisional, lengthen the run")
    if ok is False:
        why = ""
        if stop and stop.get("stopped"):
            changes = ", ".join(f"{100 * c:.2f} %" for c in (stop.get("changes") or [])[-2:])
            why = (f"; the early stop judged the run steady (each group's mean, block changes "
                   f"{changes} within {100 * (_num(stop.get('tolerance')) or 0):.1f} %) but "
                   "it compares the groups' means, the window check every contact's: a "
                   "contact is still drifting")
        return _flag("not_steady", f"not steady: {check}{why}: the figures are provisional, "
                                   "lengthen the run", st.get("worst_contact"))
    return None


def _calibration_flags(summary: dict) -> list[dict]:
    cal = summary.get("calibration")
    if not isinstance(cal, dict):
        return []
    out = []
    q = calibration_quality(cal)
    if q and (cal.get("within_tolerance") is False or cal.get("converged") is False):
        out.append(_flag("calibration_off", q))
    outside = cal.get("outside") or []
    if outside:
        out.append(_flag("outside_calibration",
                         "outside the calibration: " + "; ".join(outside)
                         + " (a prediction with the calibrated values, not a fitted result)"))
    return out


def flags(summary: dict) -> list[dict]:
    """The validity flags of a run: [{code, valid, message, where}] (see the module's list);
    ``valid`` False for the flags that make the figures not valid (:data:`INVALID`)."""
    out: list[dict] = []
    if summary.get("interrupted"):
        out.append(_flag("interrupted", "interrupted: the figures cover the run up to the "
                                        "interruption only"))
    f = _steady_flag(summary)
    if f:
        out.append(f)
    stab = summary.get("stability") or {}
    if stab.get("accurate") is False:
        out.append(_flag("coarse_dt", str(stab.get("note") or "time step too coarse for "
                                                                "accuracy"),
                         stab.get("worst_element")))
    inst = summary.get("installed_state") or {}
    if inst and not inst.get("settle_converged", True):
        out.append(_flag("not_settled",
                         "installed state not settled (residual "
                         f"{_num(inst.get('residual_ratio')) or float('nan'):.1e} of {RESIDUAL_SCALE}"
                         "; stop shims "
                         + ("converged" if inst.get("converged", True) else "not converged")
                         + "): the run does not start at rest"))
    elif inst and not inst.get("converged", True):  # at rest, but not at the declared clearances
        out.append(_flag("shims_not_converged",
                         "stop shims not converged (worst installed gap "
                         f"{1e6 * (_num(inst.get('worst_error_m')) or float('nan')):.3f} µm from "
                         f"its clearance after {inst.get('iterations')} iterations; the bodies "
                         "settled, residual "
                         f"{_num(inst.get('residual_ratio')) or float('nan'):.1e} of "
                         f"{RESIDUAL_SCALE}): the stops are not installed as declared"))
    service = _service_hours(summary)
    for cname, c in (summary.get("components") or {}).items():
        lf = life(c)
        wj = c.get("worst_junction")
        part = _num(c.get("part_size_mm"))
        if c.get("worn_through") or (lf["by"] == "worn_through" and service is not None
                                     and lf["hours"] is not None and lf["hours"] < service):
            out.append(_flag("worn_through",
                             f"{cname} worn through at {_hours(lf['hours_to_wear_through'])}"
                             + (f" (junction {wj}" if wj else " (")
                             + (f", its {part:.3g} mm part" if part is not None else "")
                             + (f"; service {service:,.0f} h)" if service is not None else ")")
                             + ": past it the wear model no longer holds for this part", cname))
        h_lim = lf["hours_to_limit"]
        past = c.get("exceeds_limit_within_service")
        if past is None and h_lim is not None and service is not None:
            past = h_lim < service
        if past:
            d, lim = _num(c.get("wear_depth_mm")), _num(c.get("limit_mm"))
            out.append(_flag("past_limit",
                             f"{cname} past its limit: "
                             + (f"{d:.3g} mm against {lim:.3g} mm " if d is not None
                                and lim is not None else "")
                             + f"at the service hours (limit reached at {_hours(h_lim)})", cname))
        if lf["note"] and "deeper than" in lf["note"]:
            out.append(_flag("limit_deeper_than_part", f"{cname}: {lf['note']}", cname))
    out += _calibration_flags(summary)
    return out


def is_valid(fl: list[dict]) -> bool:
    return all(f["valid"] for f in fl)


def flag_codes(fl: list[dict]) -> list[str]:
    return list(dict.fromkeys(f["code"] for f in fl))


def calibration_quality(cal: dict | None) -> str | None:
    """'calibration (sessions/ms9e_baseline.toml): worst residual 100 % (hula_side
    mean_slip_velocity_m_s), rms 45 %, outside its 10 % tolerance; optimizer converged (...)'."""
    if not isinstance(cal, dict) or not cal:
        return None
    res = [r for r in cal.get("residuals") or [] if _num(r.get("residual")) is not None]
    parts = []
    if res:
        worst = max(res, key=lambda r: abs(r["residual"]))
        parts.append(f"worst residual {100 * abs(worst['residual']):.0f} % "
                     f"({worst.get('group')} {worst.get('quantity')})")
    rms = _num(cal.get("rms_residual"))
    if rms is not None:
        parts.append(f"rms {100 * rms:.0f} %")
    tol = _num(cal.get("tolerance"))
    wt = cal.get("within_tolerance")
    if wt is not None:
        parts.append(("within" if wt else "outside") + " its "
                     + (f"{100 * tol:.0f} % " if tol is not None else "") + "tolerance")
    conv = cal.get("converged")
    if conv is not None:
        parts.append("optimizer " + ("converged" if conv else "did not converge"))
    src = cal.get("source")
    return (f"calibration ({src})" if src else "calibration") + ": " + ", ".join(parts)


# --------------------------------------------------------------------------- verdict


# what a settle's residual_ratio is a fraction of (engine.sim.Simulation.settle)
RESIDUAL_SCALE = "a body's weight or the largest static load, whichever is larger"


def verdict(summary: dict) -> dict:
    """The run's one verdict: {"hours", "basis", "set_by" {component, junction, group, by},
    "service_hours", "margin_h", "margin_pct", "band", "sensitivity" [{basis, hours, set_by,
    reason}], "flags", "valid", "invalid", "line"}."""
    summary = summary or {}
    basis = summary.get("depth_basis") or "component"
    hours = _num(summary.get("inspection_interval_h"))
    sb = _set_by(summary)
    service = _service_hours(summary)
    by = sb.get("set_by")
    if by is None and sb.get("component"):
        c = (summary.get("components") or {}).get(sb["component"]) or {}
        by = life(c)["by"]
    out: dict = {
        "hours": hours, "basis": basis,
        "set_by": {"component": sb.get("component"), "junction": sb.get("junction"),
                   "group": sb.get("group"), "by": by} if sb else None,
        "service_hours": service,
        "margin_h": hours - service if hours is not None and service is not None else None,
        "margin_pct": (100.0 * (hours - service) / service
                       if hours is not None and service else None),
        "band": _band(summary),
        "sensitivity": [],
    }
    for b, iv in (summary.get("inspection_intervals") or {}).items():
        if b == basis or not isinstance(iv, dict):
            continue
        h = _num(iv.get("hours"))
        if h is None and iv.get("hours") is None and hours is None:
            continue
        osb = iv.get("set_by") if isinstance(iv.get("set_by"), dict) else {}
        if not osb and iv.get("component"):
            osb = {"component": iv.get("component")}
        out["sensitivity"].append({"basis": b, "hours": h, "set_by": _where(osb) if osb else None,
                                   "reason": BASIS_REASON.get(b, b)})
    fl = flags(summary)
    out["flags"] = fl
    out["valid"] = is_valid(fl)
    out["invalid"] = [f["code"] for f in fl if not f["valid"]]
    out["line"] = _line(out)
    return out


def _line(v: dict) -> str:
    if v["hours"] is None:
        line = "no inspection interval: no component reaches a wear limit or wears through"
    else:
        sb = v["set_by"] or {}
        line = f"inspect at {v['hours']:,.0f} h — set by {_where(sb)}"
        if sb.get("by") == "worn_through":
            line += " (worn through)"
        if v["margin_h"] is not None:
            m, p = v["margin_h"], v["margin_pct"]
            line += (f" — margin {m:+,.0f} h ({p:+.0f} %) against the "
                     f"{v['service_hours']:,.0f} h service")
    b = v["band"]
    if b and b.get("min") is not None:
        line += (f" — band {b['min']:,.0f}–{b['max']:,.0f} h (median {b['median']:,.0f} h, "
                 f"{b['n']} members)")
    if v["invalid"]:
        line += " — NOT VALID: " + ", ".join(dict.fromkeys(v["invalid"]))
    return line


def verdict_line(summary: dict) -> str:
    """The line "inspect at N h — set by <component>/<junction> — margin … — band …" (the band
    when an ensemble ran; "— NOT VALID: codes" when a flag makes the figures not valid)."""
    v = summary.get("verdict") if isinstance(summary, dict) else None
    if isinstance(v, dict) and v.get("line"):
        return v["line"]
    return verdict(summary)["line"]


def sensitivity_lines(v: dict) -> list[str]:
    """'sensitivity (worst_junction depth): 4,967 h, set by floating_seal/inner_seal_tp — the
    deepest junction ... (not the interval)' per other basis."""
    out = []
    head = v.get("hours")
    where = _where(v.get("set_by") or {}) if v.get("set_by") else None
    for s in v.get("sensitivity") or []:
        if s["hours"] is not None and head is not None and round(s["hours"]) == round(head) \
                and s.get("set_by") == where:
            out.append(f"sensitivity ({s['basis']} depth): the same {_hours(s['hours'])}, set "
                       f"by {s['set_by']} (that component reads the same under both bases)")
            continue
        out.append(f"sensitivity ({s['basis']} depth): {_hours(s['hours'])}"
                   + (f", set by {s['set_by']}" if s.get("set_by") else "")
                   + f" — {s['reason']}")
    return out


def flag_lines(fl: list[dict]) -> list[str]:
    """One line per flag: 'NOT VALID not_steady: ...' or 'flag worn_through: ...'."""
    return [("NOT VALID " if not f["valid"] else "flag ") + f"{f['code']}: {f['message']}"
            for f in fl]


# --------------------------------------------------------------------------- driver words


def driver_text(group: dict) -> str | None:
    """What the group's driver means, in words that follow its own numbers: 'load-driven: its
    load is 7.5x the assembly median and stands out more than its rubbing speed (1.2x the
    median, faster than most)'.  The label is the wear analysis's (combviz.wear.driver, from
    the numbers); the words "slow"/"fast" and "light"/"high" compare the group's speed and load
    with the median over the run's wearing junctions (ratio 1): the study's words are relative
    and give no numbers, so the assembly's own median is the reference, the same one the label
    is decided on."""
    d = group.get("driver")
    if not d:
        return None
    basis = group.get("driver_basis") or group.get("driver_numbers") or {}
    lr, vr = _num(basis.get("load_ratio")), _num(basis.get("velocity_ratio"))
    hf = _num(basis.get("harmonic_fraction"))
    if lr is None:
        return f"{d}-driven"
    if not vr:
        return (f"{d}-driven by default: it does not slide in the window (no sliding speed, no "
                f"Archard wear to drive; load {lr:.2g}x the median)")
    speed = (f"rubbing speed {vr:.3g}x the assembly median ("
             + ("faster" if vr >= 1 else "slower") + " than the median junction)")
    load = f"load {lr:.3g}x the median (" + ("higher" if lr >= 1 else "lighter") + ")"
    harm = "" if hf is None else f", {100 * hf:.0f} % of its rubbing harmonic at the excitation"
    if d == "velocity":
        return f"velocity-driven: its {speed} stands out more than its {load}{harm}"
    why = (f"its {load} stands out more than its {speed}" if lr >= vr
           else f"its rubbing is not harmonic, high-frequency rubbing ({speed}, {load}{harm})")
    return f"load-driven: {why}" + (harm if lr >= vr else "")


def report_lines(summary: dict, *, indent: str = "  ") -> list[str]:
    """The verdict block every text output opens with: the verdict line, the sensitivity of
    the other depth basis, each flag, the calibration's quality (when the run's values come
    from a calibration)."""
    v = summary.get("verdict") if isinstance(summary.get("verdict"), dict) else verdict(summary)
    out = [f"verdict: {v['line']}"]
    out += [indent + s for s in sensitivity_lines(v)]
    out += [indent + s for s in flag_lines(v.get("flags") or [])]
    q = calibration_quality(summary.get("calibration"))
    if q and not any(f["code"] == "calibration_off" for f in v.get("flags") or []):
        out.append(indent + q)
    return out
