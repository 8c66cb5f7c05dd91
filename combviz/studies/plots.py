"""Figures of the studies (matplotlib ``Figure`` objects on an Agg canvas, no pyplot state):
the machine's ring of cans, the sweep's tornado chart, the Monte Carlo histograms and the
optimizer's convergence.  Each takes plain data and returns a Figure."""

from __future__ import annotations

import math

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch, Wedge
from matplotlib.ticker import NullFormatter

SEVERITY_COLOURS = {"worn through": "#6B1F24", "severe": "#C44E52", "mild": "#E8A33D", "light": "#55A868", "n/a": "#BBBBBB"}


def _figure(w: float, h: float, layout: str | None = "constrained") -> Figure:
    fig = Figure(figsize=(w, h), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _hours(h) -> str:
    if h is None or (isinstance(h, float) and math.isnan(h)):
        return "-"
    if math.isinf(h):
        return "no wear"
    if h >= 1e6:
        return f"{h / 1e6:.3g}M h"
    return f"{h / 1000:.1f}k h" if h >= 1000 else f"{h:.0f} h"


# (column prefix, label, bar colour, letter) of the components shown per can: every
# component that can set a can's inspection interval
RING_COMPONENTS = (("hula", "hula seal (worst finger)", "#4C72B0", "H"),
                   ("floating_seal", "floating seal", "#8172B3", "F"),
                   ("nozzle", "fuel nozzle", "#DD8452", "N"),
                   ("liner_stop", "liner stops", "#937860", "S"))


def ring_components(rows: list[dict]) -> list[tuple[str, str, str, str]]:
    """The components the ring shows: those with an hours-to-limit at some can, or that set
    some can's interval (all of RING_COMPONENTS when no row says)."""
    shown = [c for c in RING_COMPONENTS
             if any(isinstance(r.get(f"{c[0]}_hours_to_limit"), int | float)
                    or r.get(f"{c[0]}_severity") not in (None, "n/a") for r in rows)]
    return shown or list(RING_COMPONENTS)


def can_ring(rows: list[dict], *, service_h: float, thresholds: str, title: str = "") -> Figure:
    """The ring of cans looking downstream (can 1 at 12 o'clock, numbered clockwise): each can
    a set of concentric bands, one per component that can set its inspection interval (hula
    seal outside, then floating seal, fuel nozzle, liner stops at the centre), each coloured
    by that component's severity against the service hours S; the component that sets the
    can's computed interval is named under it; beside it the hours to limit of each
    component per can, with S, 2 S and each can's computed inspection interval."""
    fig = _figure(13.0, 6.8)
    ax, bx = fig.subplots(1, 2, width_ratios=[1.05, 1.0])
    ax.set_aspect("equal")
    ax.axis("off")
    n = max((r["position"] for r in rows), default=14)
    R = 1.0
    comps = ring_components(rows)
    ax.add_patch(Circle((0, 0), R + 0.28, fill=False, lw=1.0, color="#888888"))
    ax.add_patch(Circle((0, 0), R - 0.28, fill=False, lw=1.0, color="#888888"))
    ax.add_patch(Circle((0, 0), 0.25, color="#DDDDDD"))
    ax.text(0, 0, "shaft", ha="center", va="center", fontsize=8, color="#555555")
    r_can = min(0.2, 0.42 * math.pi * R / n * 2)
    band = r_can / len(comps)
    by_name = {"hula_finger": "hula", "nozzle": "nozzle", "floating_seal": "floating_seal",
               "liner_stop": "liner_stop"}
    for row in rows:
        th = math.radians(row["clock_angle_deg"])
        x, y = R * math.sin(th), R * math.cos(th)
        for k, (prefix, _, _, _) in enumerate(comps):  # outside in
            colour = SEVERITY_COLOURS[row.get(f"{prefix}_severity") or "n/a"]
            outer = r_can - k * band
            if k == len(comps) - 1:
                ax.add_patch(Circle((x, y), outer, color=colour, lw=0))
            else:
                ax.add_patch(Wedge((x, y), outer, 0, 360, width=band, color=colour, lw=0))
        ax.add_patch(Circle((x, y), r_can, fill=False, lw=0.8, color="black"))
        if row.get("error"):
            ax.text(x, y, "x", ha="center", va="center", fontsize=14, color="black")
        lx, ly = (R + 0.43) * math.sin(th), (R + 0.43) * math.cos(th)
        ax.text(lx, ly, f"{row['position']}", ha="center", va="center", fontsize=11,
                fontweight="bold")
        rt = R + 0.72 + 0.16 * abs(math.sin(th))  # side labels are wide
        tx, ty = rt * math.sin(th), rt * math.cos(th)
        setter = by_name.get(row.get("interval_set_by") or "", None)
        lines = [f"{c[3]} {_hours(row.get(f'{c[0]}_hours_to_limit'))}"
                 + (" ◀" if c[0] == setter else "") for c in comps]
        ax.text(tx, ty, "\n".join(lines), ha="center", va="center", fontsize=5.6,
                color="#333333")
    ax.set_xlim(-2.1, 2.1)
    ax.set_ylim(-2.75, 2.15)  # room for the legend below the ring
    ax.text(0, 2.07, "top (12 o'clock)", ha="center", fontsize=8, color="#555555")
    ax.text(0, -2.07, "bottom", ha="center", fontsize=8, color="#555555")
    handles = [Patch(color=SEVERITY_COLOURS[s], label=s) for s in ("worn through", "severe", "mild", "light")]
    order = "; ".join(f"{'outer band' if k == 0 else 'centre' if k == len(comps) - 1 else 'next'}: "
                      f"{label} ({ch})" for k, (_, label, _, ch) in enumerate(comps))
    ax.legend(handles=handles, loc="lower center", fontsize=8, frameon=False, ncols=3,
              title=f"{order}\n◀ sets the can's computed inspection interval",
              title_fontsize=7.0)
    ax.set_title("looking downstream, cans numbered clockwise\n" + thresholds, fontsize=9)

    pos = np.array([r["position"] for r in rows])
    top = 4.0 * service_h  # bars beyond 4 S are cut and labelled with their value
    shown = comps
    width = 0.8 / max(len(shown), 1)
    for k, (prefix, label, colour, _) in enumerate(shown):
        off = (k - (len(shown) - 1) / 2) * width
        key = f"{prefix}_hours_to_limit"
        h = np.array([np.nan if r.get(key) is None else r[key] for r in rows], float)
        bx.bar(pos + off, np.minimum(h, top), width=0.95 * width, color=colour, label=label)
        for p, v in zip(pos, h, strict=True):
            if np.isfinite(v) and v > top or np.isinf(v):
                bx.text(p + off, 0.985 * top, _hours(float(v)), rotation=90, ha="center",
                        va="top", fontsize=6.0, color="white")
    ii = np.array([np.nan if r.get("inspection_interval_h") is None
                   else min(r["inspection_interval_h"], top) for r in rows], float)
    bx.plot(pos, ii, "k_", ms=14, mew=2.0, label="computed inspection interval (per can)")
    bx.axhline(service_h, color="#C44E52", ls="--", lw=1.0,
               label=f"service hours S = {service_h:,.0f} h")
    bx.axhline(2 * service_h, color="#E8A33D", ls=":", lw=1.2, label="2 S")
    bx.set_ylim(0, top)
    bx.set_xticks(pos)
    bx.set_xlabel("can position (1 = top, clockwise looking downstream)")
    bx.set_ylabel("hours to wear limit")
    bx.legend(fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.11), ncols=3,
              frameon=False)
    bx.grid(axis="y", alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def tornado(effects: list[dict], *, groups: list[str], title: str = "",
            points: int | None = None) -> Figure:
    """Per group (rows) the effect of each parameter on L*V and on hours to limit (columns):
    bars from the sweep mean to the value at the parameter's low and high end, in %."""
    metrics = [("lv_w", "L*V"), ("hours_to_limit", "hours to limit")]
    n = max(1, len(groups))
    n_par = len({e["parameter"] for e in effects}) or 1
    fig = _figure(10.0, 0.5 + n * (0.45 + 0.32 * n_par))
    axes = np.atleast_2d(fig.subplots(n, 2, squeeze=False))
    for i, g in enumerate(groups or [""]):
        for j, (q, qlabel) in enumerate(metrics):
            ax = axes[i, j]
            es = [e for e in effects if e["group"] == g and e["quantity"] == q
                  and e.get("low_pct") is not None]
            ax.axvline(0, color="black", lw=0.8)
            if not es:
                ax.text(0.5, 0.5, "no limit / no data", transform=ax.transAxes, ha="center",
                        va="center", fontsize=8, color="#777777")
                ax.set_yticks([])
            else:
                es.sort(key=lambda e: abs(e["high_pct"] - e["low_pct"]))
                y = np.arange(len(es))
                ax.barh(y + 0.17, [e["low_pct"] for e in es], color="#4C72B0", height=0.34,
                        label="parameter at its low end")
                ax.barh(y - 0.17, [e["high_pct"] for e in es], color="#C44E52", height=0.34,
                        label="parameter at its high end")
                ax.set_yticks(y, [e.get("tick") or e["label"] for e in es], fontsize=8)
                lim = max(1.0, max(abs(v) for e in es for v in (e["low_pct"], e["high_pct"])))
                ax.set_xlim(-1.15 * lim, 1.15 * lim)
                mean = es[0]["mean"]
                unit = " W" if q == "lv_w" else " h"
                used = max(e.get("points") or 0 for e in es)
                note = (f", {used} of {points} points finite" if points and used < points
                        else "")
                ax.set_title(f"{g}: {qlabel} (mean {mean:.4g}{unit}{note})", fontsize=9)
            if i == 0 and j == 0 and es:
                fig.legend(handles=[Patch(color="#4C72B0", label="parameter at its low end"),
                                    Patch(color="#C44E52", label="parameter at its high end")],
                           loc="outside lower center", fontsize=8, ncols=2, frameon=False)
            if i == n - 1:
                ax.set_xlabel("change from the sweep mean, %", fontsize=8)
            ax.tick_params(labelsize=8)
            ax.grid(axis="x", alpha=0.3)
    if title:
        fig.suptitle(title)
    return fig


def histograms(panels: list[dict], *, interval_h: float, title: str = "") -> Figure:
    """One histogram per panel ({"label", "hours": [...], "p_exceed", "ci"}) of hours to limit,
    the assumed period (the study's ``interval_h``, by default the service hours: not the
    computed inspection interval) marked and the probability of reaching the limit before it."""
    n = max(1, len(panels))
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig = _figure(5.2 * cols, 3.3 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    for ax, p in zip(axes, panels, strict=False):
        h = np.array([x for x in p["hours"] if x is not None and math.isfinite(x)], float)
        if len(h):
            lo, hi = max(h.min(), 1.0), max(h.max(), interval_h * 1.05)
            bins = np.geomspace(min(lo, interval_h * 0.9), hi * 1.05, 25) if hi / lo > 8 else 25
            ax.hist(h, bins=bins, color="#4C72B0", alpha=0.85)
            if not isinstance(bins, int):
                ax.set_xscale("log")
                ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axvline(interval_h, color="#C44E52", ls="--", lw=1.2,
                   label=f"assumed period (service hours) {interval_h:,.0f} h")
        ci = p.get("ci") or (None, None)
        ptxt = ("-" if p.get("p_exceed") is None else
                f"{p['p_exceed']:.2f} (95% {ci[0]:.2f}-{ci[1]:.2f})")
        never = sum(1 for x in p["hours"] if x is not None and math.isinf(x))
        ntxt = f"; {never} never reach it" if never else ""
        ax.set_title(f"{p['label']}{ntxt}\nP(limit before {interval_h:,.0f} h) = {ptxt}",
                     fontsize=9)
        ax.set_xlabel("hours to wear limit", fontsize=8)
        ax.set_ylabel("samples", fontsize=8)
        ax.tick_params(labelsize=8)
    for ax in axes[len(panels):]:
        ax.axis("off")
    if title:
        fig.suptitle(title)
    return fig


def convergence(values: list[float | None], best: list[float | None], *, baseline: float | None,
                label: str, title: str = "") -> Figure:
    fig = _figure(7.0, 3.8)
    ax = fig.subplots()
    x = np.arange(1, len(values) + 1)
    v = np.array([np.nan if a is None else a for a in values], float)
    b = np.array([np.nan if a is None else a for a in best], float)
    ax.plot(x, v, "o", ms=3, color="#8C8C8C", label="evaluations (feasible)")
    ax.plot(x, b, "-", color="#C44E52", lw=1.5, label="best so far")
    if baseline is not None:
        ax.axhline(baseline, color="#4C72B0", ls="--", lw=1.0, label="baseline")
    ax.set_xlabel("evaluation")
    ax.set_ylabel(label)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    return fig
