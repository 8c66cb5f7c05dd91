"""The outputs of ``combviz frequency-sweep``: ``frequency_sweep.csv`` (one row per frequency,
columns in ``combviz.studies.fsweep.sweep_rows``), ``frequency_sweep.json``, a figure per
contact group of L, V and L*V against frequency (``fsweep_<group>.png``), one of the bodies'
amplitudes (``fsweep_bodies.png``), and ``frequency_sweep.md`` / ``.html``: whether the operating
frequency sits near a resonance, where the peaks are and which bodies move most there.

Figures take plain data (rows, the operating frequency, peaks, optional modes) and return a
matplotlib Figure on an Agg canvas, like ``combviz.studies.plots``."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from combviz.studies.fsweep import (
    MIN_STEPS_PER_CYCLE,
    PEAK_PROMINENCE,
    bodies_ranked,
    find_peaks,
    highest_harmonic_hz,
    mode_marks,
    record_at,
    sweep_rows,
)
from combviz.studies.plots import _figure

N_PER_LBF = 4.4482216152605
M_PER_IN = 0.0254
QUANTITY_LABEL = {"rubbing_velocity_m_s": "V", "lv_w": "L·V", "load_n": "L"}


def _col(rows, key):
    return np.array([r.get(key) if isinstance(r.get(key), int | float) else np.nan
                     for r in rows], float)


def _marks(ax, f0: float, marks, *, label: bool) -> None:
    ax.axvline(f0, color="#C44E52", lw=1.6, label="operating frequency" if label else None)
    for i, (f, lab) in enumerate(marks):
        ax.axvline(f, color="#777777", lw=0.9, ls=":",
                   label="modes" if label and i == 0 else None)
        if label:
            ax.annotate(lab, (f, 1.0), xycoords=("data", "axes fraction"), rotation=90,
                        va="top", ha="right", fontsize=7, color="#555555")


def group_figure(rows: list[dict], group: str, *, f0: float, band_pct: float,
                 peaks: list[dict] | None = None, modes=None, title: str = ""):
    """L, V and L*V of ``group`` against frequency (SI left, US customary right), the
    operating frequency and its band shaded, the peaks circled, the modes dotted."""
    marks = mode_marks(modes)
    f = _col(rows, "frequency_hz")
    fig = _figure(8.0, 8.0)
    axes = fig.subplots(3, 1, sharex=True)
    spec = [("load_n", "L  (N)", 1.0, ("lbf", 1 / N_PER_LBF)),
            ("rubbing_velocity_m_s", "V  (mm/s)", 1e3, ("in/s", 1 / M_PER_IN)),
            ("lv_w", "L·V  (W)", 1.0, ("lbf·in/s", 1 / (N_PER_LBF * M_PER_IN)))]
    for k, (ax, (q, ylabel, scale, (us, us_per_si))) in enumerate(zip(axes, spec, strict=True)):
        y = _col(rows, f"groups.{group}.{q}")
        ax.axvspan(f0 * (1 - band_pct / 100), f0 * (1 + band_pct / 100), color="#C44E52",
                   alpha=0.08, lw=0)
        _marks(ax, f0, marks, label=k == 0)
        ax.plot(f, y * scale, "o-", ms=3, lw=1.2, color="#4C72B0")
        for p in peaks or []:
            if p["group"] == group and p["quantity"] == q:
                ax.plot([p["frequency_hz"]], [p["value"] * scale], "o", ms=10, mfc="none",
                        mec="#DD8452", mew=1.8)
                ax.annotate(f"{p['frequency_hz']:.4g} Hz", (p["frequency_hz"], p["value"] * scale),
                            textcoords="offset points", xytext=(6, 4), fontsize=8)
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0.0, top=max(1.08 * float(np.nanmax(y * scale)), 1e-30)
                    if np.isfinite(y).any() else None)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
        f_si = scale
        sec = ax.secondary_yaxis("right", functions=(
            lambda v, s=f_si, c=us_per_si: v / s * c, lambda v, s=f_si, c=us_per_si: v / c * s))
        sec.set_ylabel(us)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("drive frequency (Hz)")
    fig.suptitle(title or f"{group}: load, rubbing velocity and L·V against frequency")
    return fig


def bodies_figure(rows: list[dict], *, f0: float, modes=None, title: str = ""):
    """Each body's vibration amplitude (µm, log scale) and rotation amplitude (µrad) against
    frequency."""
    marks = mode_marks(modes)
    f = _col(rows, "frequency_hz")
    names = sorted({k.split(".")[1] for r in rows for k in r if k.startswith("bodies.")
                    and k.endswith(".amplitude_m")})
    fig = _figure(8.0, 6.0)
    ax, bx = fig.subplots(2, 1, sharex=True)
    def positive(v):  # a log axis shows what moves (a body that does not turn: no line)
        return np.where(v > 0, v, np.nan)

    for n in names:
        ax.plot(f, positive(1e6 * _col(rows, f"bodies.{n}.amplitude_m")), "o-", ms=3, lw=1.2,
                label=n)
        bx.plot(f, positive(1e6 * _col(rows, f"bodies.{n}.rotation_amplitude_rad")), "o-",
                ms=3, lw=1.2, label=n)
    for a in (ax, bx):
        _marks(a, f0, marks, label=a is ax)
        if any(np.isfinite(ln.get_ydata()).any() for ln in a.get_lines()[:len(names)] or []):
            a.set_yscale("log")
        a.grid(alpha=0.3, which="both")
    ax.set_ylabel("COM amplitude (µm)")
    sec = ax.secondary_yaxis("right", functions=(lambda v: v / 25.4, lambda v: v * 25.4))
    sec.set_ylabel("mil")
    bx.set_ylabel("rotation amplitude (µrad)")
    bx.set_xlabel("drive frequency (Hz)")
    ax.legend(fontsize=8, loc="best")
    fig.suptitle(title or "Body vibration amplitudes against frequency")
    return fig


# ------------------------------------------------------------------------------ the report


def _g(x, fmt=".4g", unit=""):
    if not isinstance(x, int | float) or not math.isfinite(x):
        return "-"
    return f"{x:{fmt}}{(' ' + unit) if unit else ''}"


def _um(a: float) -> str:
    """A displacement in µm and mil."""
    return f"{1e6 * a:.3g} ({a / M_PER_IN * 1e3:.3g})"


def _groups(rows):
    return list(dict.fromkeys(k.split(".")[1] for r in rows for k in r
                              if k.startswith("groups.") and k.endswith(".lv_w")))


def verdict(sw, records, peaks) -> dict:
    """Whether f0 sits near a resonance: the strongest peak within the band (by its ratio to
    the value at f0... the nearest first), else the nearest peak outside it."""
    near = [p for p in peaks if p["near_f0"]]
    out = {"near_resonance": bool(near), "band_pct": sw.band_pct, "operating_hz": sw.f0,
           "peak": None}
    pick = min(near or peaks, key=lambda p: (abs(p["offset_pct"]), -p["value"]), default=None)
    if pick is not None:
        rec = record_at(records, pick["frequency_hz"])
        rec0 = record_at(records, sw.f0)
        amp0 = {n: a for n, a, _ in bodies_ranked(rec0)}
        out["peak"] = {**pick, "bodies": [
            {"body": n, "amplitude_m": a, "rotation_amplitude_rad": r,
             "ratio_to_f0": (a / amp0[n]) if amp0.get(n) else None}
            for n, a, r in bodies_ranked(rec)]}
    return out


def _verdict_text(v: dict, f0: float) -> str:
    band = f"±{v['band_pct']:g} % ({f0 * (1 - v['band_pct'] / 100):.4g}-" \
           f"{f0 * (1 + v['band_pct'] / 100):.4g} Hz)"
    p = v["peak"]
    if p is None:
        return (f"**No resonance peak** of any group's V or L·V in the swept range; the operating "
                f"frequency {f0:g} Hz is not near a resonance (band {band}).")
    q = QUANTITY_LABEL[p["quantity"]]
    movers = ", ".join(f"{b['body']} {1e6 * b['amplitude_m']:.3g} µm"
                       + (f" ({b['ratio_to_f0']:.2g}× its amplitude at {f0:g} Hz)"
                          if b.get("ratio_to_f0") else "") for b in p["bodies"][:3])
    mode = (f"; nearest mode: {p['nearest_mode']['label']} at "
            f"{p['nearest_mode']['frequency_hz']:.4g} Hz" if p.get("nearest_mode") else "")
    head = ("**The operating frequency sits near a resonance**" if v["near_resonance"]
            else "**The operating frequency is not near a resonance**")
    where = (f"{q} of `{p['group']}` peaks at {p['frequency_hz']:.4g} Hz "
             f"(±{p['resolution_hz']:.2g} Hz, {p['offset_pct']:+.1f} % from {f0:g} Hz)")
    ratio = (f", {p['ratio_to_f0']:.2g}× its value at {f0:g} Hz" if p.get("ratio_to_f0")
             else "")
    return (f"{head} (band {band}): {where}{ratio}{mode}. There the bodies move most: "
            f"{movers or '-'}.")


def markdown(sw, records, rows, peaks, v, stats, modes, figures) -> str:
    f0 = sw.f0
    ok = [r for r in records if not r["result"].get("error")]
    failed = [r for r in records if r["result"].get("error")]
    unsteady = [r for r in ok if (r["result"].get("steady") or {}).get("steady") is False]
    lines = [f"# Frequency sweep of {sw.name}", "",
             f"The time-domain model driven at {len(records)} frequencies from {sw.f_from:g} to "
             f"{sw.f_to:g} Hz; operating frequency {f0:g} Hz (the design's fundamental).", "",
             "## Verdict", "", _verdict_text(v, f0), ""]
    lines += _interval_lines(records, f0)
    # wear against frequency: per group, L*V at f0 against the sweep's range
    lines += ["## Wear driver against frequency", "",
              "Per contact group: L·V at the operating frequency, its least and largest over the "
              "sweep and where; the peaks found (a local maximum standing "
              f"{100 * PEAK_PROMINENCE:.0f} % or more above both sides, above the value at f0 "
              "or at least a quarter of the curve's largest).", "",
              "| group | L·V at f0 W | V at f0 mm/s | least L·V W (at Hz) "
              "| largest L·V W (at Hz) "
              "| peaks of V / L·V (Hz) |", "|---|---|---|---|---|---|"]
    rec0 = record_at(records, f0)
    for g in _groups(rows):
        f = np.array([r["frequency_hz"] for r in rows], float)
        y = np.array([r.get(f"groups.{g}.lv_w") if isinstance(r.get(f"groups.{g}.lv_w"),
                                                              int | float) else np.nan
                      for r in rows])
        good = np.isfinite(y)
        if not good.any():
            continue
        i_lo = int(np.nanargmin(y))
        i_hi = int(np.nanargmax(y))
        g0 = ((rec0 or {}).get("result", {}).get("groups") or {}).get(g) or {}
        pk = sorted({(QUANTITY_LABEL[p["quantity"]], round(p["frequency_hz"], 2))
                     for p in peaks if p["group"] == g}, key=lambda x: x[1])
        v0 = g0.get("rubbing_velocity_m_s")
        lines.append(f"| `{g}` | {_g(g0.get('lv_w'))} | "
                     f"{_g(None if v0 is None else 1e3 * v0)} | "
                     f"{_g(y[i_lo])} ({f[i_lo]:.4g}) | {_g(y[i_hi])} ({f[i_hi]:.4g}) | "
                     + (", ".join(f"{q} {fr:g}" for q, fr in pk) or "none") + " |")
    lines += [""]
    if peaks:
        lines += ["## Peaks", "", "| group | quantity | frequency Hz | ± Hz | off f0 | value | "
                  "× value at f0 | within band | nearest mode |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for p in peaks:
            unit = 1e3 if p["quantity"] == "rubbing_velocity_m_s" else 1.0
            u = " mm/s" if unit == 1e3 else " W"
            nm = p.get("nearest_mode")
            lines.append(
                f"| `{p['group']}` | {QUANTITY_LABEL[p['quantity']]} | {p['frequency_hz']:.4g} | "
                f"{p['resolution_hz']:.2g} | {p['offset_pct']:+.1f} % | "
                f"{p['value'] * unit:.4g}{u} | "
                f"{_g(p.get('ratio_to_f0'), '.3g')} | {'yes' if p['near_f0'] else 'no'} | "
                + (f"{nm['label']} {nm['frequency_hz']:.4g} Hz" if nm else "-") + " |")
        lines += [""]
    # bodies at f0 and at the verdict's peak
    pk = v.get("peak")
    rec_p = record_at(records, pk["frequency_hz"]) if pk else None
    lines += ["## Bodies", "", "COM amplitude (half peak-to-peak along the body's main direction "
              "of motion over the steady window) and rotation amplitude.", ""]
    head = f"| body | at {f0:g} Hz µm (mil) | rotation µrad |"
    sep = "|---|---|---|"
    if rec_p:
        head += f" at {pk['frequency_hz']:.4g} Hz µm (mil) | rotation µrad |"
        sep += "---|---|"
    lines += [head, sep]
    at_p = {n: (a, r) for n, a, r in bodies_ranked(rec_p)}
    for n, a, r in bodies_ranked(rec0):
        cells = f"| {n} | {_um(a)} | {_g(None if r is None else 1e6 * r, '.3g')} |"
        if rec_p and n in at_p:
            a2, r2 = at_p[n]
            cells += f" {_um(a2)} | {_g(None if r2 is None else 1e6 * r2, '.3g')} |"
        lines.append(cells)
    lines += [""]
    marks = mode_marks(modes)
    note = getattr(sw, "modes_note", None)
    if marks:
        lines += ["## Modes marked", ""]
        if note:
            lines += [f"{note[0].upper()}{note[1:]}. In service the junctions micro-slip, which "
                      "softens the assembly: a resonance peak of the sweep sits at or below "
                      "the stuck mode it belongs to (`combviz modes --release` gives the "
                      "sliding bound).", ""]
        lines += ["| mode | frequency Hz | off f0 |", "|---|---|---|"]
        for f, lab in marks:
            lines.append(f"| {lab} | {f:.4g} | {100 * (f - f0) / f0:+.1f} % |")
        lines += [""]
    elif note:
        lines += [f"{note[0].upper()}{note[1:]}.", ""]
    lines += ["## Figures", ""]
    for name, cap in figures:
        lines += [f"![{cap}]({name})", ""]
    st = sw.stability
    run0 = sw.run_of(f0)
    lines += [
        "## How it was computed", "",
        f"- Drive: every pulsating load moved to the swept frequency, amplitude unchanged; "
        f"harmonics rule `{sw.harmonics}` ("
        + ("every harmonic's frequency multiplied by f / f0" if sw.harmonics == "scale"
           else "only the harmonics at f0 moved") + "); moved: "
        + ", ".join(f"`{k}`" for k in sw.drive.lists) + ".",
        f"- Time step: the session's dt = {sw.dt_s:g} s at every point"
        + (f" (the design's own check: stiffest element {st[0]}, dt·ω = {st[1]:.3g}, limit 2)"
           if st else "")
        + f"; the highest harmonic at {sw.f_to:g} Hz gets "
        f"{1 / (sw.dt_s * highest_harmonic_hz(sw.drive, sw.f_to, sw.harmonics)):.3g} steps per "
        "cycle "
        f"(at least {MIN_STEPS_PER_CYCLE} required).",
        f"- Duration: steady window of {_window_text(sw)}; start-up never shorter than the "
        f"session's in seconds or cycles (the run at f0: {run0['duration_s']:.3g} s"
        + (" at most" if sw.run.stop_when_steady else "") + ").",
        f"- Points: {sw.points} evenly spaced plus f0, then up to {sw.refine} refinement "
        f"rounds halving the spacing beside every group's highest V and L·V and its local "
        f"maximum nearest f0 (finest spacing {sw.min_step_hz:.3g} Hz).",
        f"- Computed {stats.done}, resumed {stats.skipped}, failed {len(failed)}, "
        f"not steady {len(unsteady)}; wall time {stats.wall_s:.1f} s"
        + (" (interrupted: rerun with --resume to finish)" if stats.interrupted else "") + ".",
        ""]
    if unsteady:
        lines += ["Points not steady over their window (their figures are less certain): "
                  + ", ".join(f"{r['params']['frequency_hz']:g} Hz" for r in unsteady[:20]) + ".",
                  ""]
    for r in failed[:10]:
        lines.append(f"- failed at {r['params']['frequency_hz']:g} Hz: {r['result']['error']}")
    return "\n".join(lines).rstrip() + "\n"


def _interval_lines(records: list[dict], f0: float) -> list[str]:
    """The computed inspection interval at f0 and its shortest over the sweep."""
    ok = [r for r in records if not r["result"].get("error")
          and isinstance(r["result"].get("inspection_interval_h"), int | float)]
    if not ok:
        return []
    rec0 = record_at(records, f0)
    worst = min(ok, key=lambda r: r["result"]["inspection_interval_h"])

    def one(r):
        h = r["result"]["inspection_interval_h"]
        by = (r["result"].get("set_by") or {}).get("component") or "-"
        return ("no wear limit reached" if math.isinf(h) else f"{h:,.0f} h") + f" (set by {by})"

    at0 = one(rec0) if rec0 and rec0 in ok else "-"
    return [f"Computed inspection interval: {at0} at {f0:g} Hz; shortest over the sweep "
            f"{one(worst)} at {worst['params']['frequency_hz']:.4g} Hz.", ""]


def _window_text(sw) -> str:
    from combviz.studies.fsweep import window_cycles

    n = window_cycles(sw.run, sw.f0, sw.cycles)
    if sw.run.stop_when_steady:
        return (f"{n} cycles of the drive (two blocks of {n // 2}; each point stops once "
                "steady, as the session does)")
    return f"{n} cycles of the drive"


def write_outputs(sw, records: list[dict], out: Path, stats, *, modes=None) -> dict:
    from combviz.fileio import atomic_save_figure, atomic_write_text
    from combviz.report.html import write_html
    from combviz.studies.tables import write_csv, write_json

    rows = sweep_rows(records)
    write_csv(rows, out / "frequency_sweep.csv")
    peaks = find_peaks(records, sw.f0, sw.band_pct, modes)
    v = verdict(sw, records, peaks)
    figures = []
    ok_rows = [r for r in rows if not r.get("error")]
    if ok_rows:
        for g in _groups(ok_rows):
            name = f"fsweep_{g}.png"
            fig = group_figure(ok_rows, g, f0=sw.f0, band_pct=sw.band_pct, peaks=peaks,
                               modes=modes, title=f"{sw.name}, {g}: L, V and L·V against "
                                                  "drive frequency")
            atomic_save_figure(fig, out / name)
            figures.append((name, f"{g}: L, V and L·V against frequency"))
        fig = bodies_figure(ok_rows, f0=sw.f0, modes=modes,
                            title=f"{sw.name}: body vibration amplitudes against frequency")
        atomic_save_figure(fig, out / "fsweep_bodies.png")
        figures.append(("fsweep_bodies.png", "body amplitudes against frequency"))
    md = markdown(sw, records, rows, peaks, v, stats, modes, figures)
    atomic_write_text(out / "frequency_sweep.md", md)
    write_html(out / "frequency_sweep.md", title=f"Frequency sweep of {sw.name}")
    failed = [r for r in records if r["result"].get("error")]
    rep = {"session": str(sw.session_path), "name": sw.name, "operating_hz": sw.f0,
           "from_hz": sw.f_from, "to_hz": sw.f_to, "points": stats.total,
           "computed": stats.done, "skipped": stats.skipped, "failed": len(failed),
           "interrupted": stats.interrupted, "lost": stats.lost, "wall_s": stats.wall_s,
           "harmonics": sw.harmonics, "band_pct": sw.band_pct, "dt_s": sw.dt_s,
           "moved": list(sw.drive.lists), "verdict": v, "peaks": peaks,
           "modes": [{"frequency_hz": f, "label": lab} for f, lab in mode_marks(modes)],
           "errors": [{"frequency_hz": r["params"]["frequency_hz"], "error": r["result"]["error"]}
                      for r in failed],
           "verdict_text": _verdict_text(v, sw.f0).replace("**", ""),
           "figures": [n for n, _ in figures]}
    write_json(rep, out / "frequency_sweep.json")
    return rep
