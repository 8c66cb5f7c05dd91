"""The report's figures, built as matplotlib ``Figure`` objects (Agg canvas, no pyplot).

Each function takes plain data and returns a Figure; nothing global is changed, so they are
safe to call from a CLI, a test or a notebook.  Saving is left to the caller
(``combviz.fileio.atomic_save_figure``).
"""

from __future__ import annotations

import re

import numpy as np

from combviz import colormap as cmap

from ._util import MM_PER_IN, N_PER_LBF, fmt

# hula groups first, in the order an engineer reads the ring; other groups get the cycle
GROUP_COLOURS = {
    "hula_top": "#4C72B0",
    "hula_side": "#DD8452",
    "hula_bottom": "#C44E52",
}
_CYCLE = ["#55A868", "#8172B3", "#937860", "#DA8BC3", "#8C8C8C", "#CCB974", "#64B5CD"]
_NO_GROUP = "#7F7F7F"


def _mpl() -> None:
    """Import the matplotlib names this module draws with, on its first figure: a run
    whose figures all come from the figure cache (combviz.report._render) never imports
    matplotlib (about 1 s of a warm ``combviz run``)."""
    global FigureCanvasAgg, Figure, Patch, MaxNLocator
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch
    from matplotlib.ticker import MaxNLocator


def _figure(w: float, h: float) -> Figure:
    _mpl()
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def finger_number(name: str, fallback: int) -> int:
    """'finger_07' -> 7; a name without a trailing number gets ``fallback``."""
    m = re.search(r"(\d+)\D*$", name)
    return int(m.group(1)) if m else fallback


def finger_order(names) -> list[tuple[int, str]]:
    """(finger number, name) sorted by number."""
    return sorted((finger_number(n, i + 1), n) for i, n in enumerate(names))


def finger_bars(volumes_mm3: dict[str, float], groups: dict[str, str | None],
                *, worst: str | None = None, title: str = "") -> Figure:
    """Bar chart of each finger's worn volume, bars coloured by hula group."""
    _mpl()
    order = finger_order(volumes_mm3)
    nums = [n for n, _ in order]
    vals = np.array([np.nan if volumes_mm3[k] is None else float(volumes_mm3[k])
                     for _, k in order])
    grp = [groups.get(k) for _, k in order]
    colours, extra = {}, iter(_CYCLE)
    for g in grp:
        if g and g not in colours:
            colours[g] = GROUP_COLOURS.get(g) or next(extra, _NO_GROUP)
    fig = _figure(10, 4.2)
    ax = fig.add_subplot()
    bar_c = [colours.get(g, _NO_GROUP) for g in grp]
    ax.bar(nums, np.nan_to_num(vals), color=bar_c, edgecolor="black", linewidth=0.4, width=0.8)
    # legend in ring order: known hula groups first, then the rest as met
    seen = [g for g in GROUP_COLOURS if g in colours] + [g for g in colours
                                                         if g not in GROUP_COLOURS]
    handles = [Patch(facecolor=colours[g], edgecolor="black", linewidth=0.4, label=g)
               for g in seen]
    if None in grp:
        handles.append(Patch(facecolor=_NO_GROUP, edgecolor="black", linewidth=0.4,
                             label="no group"))
    if handles:
        ax.legend(handles=handles, title="hula group", loc="upper left",
                  bbox_to_anchor=(1.01, 1.0), fontsize=8, title_fontsize=8)
    if worst in volumes_mm3 and np.isfinite(vals[[k for _, k in order].index(worst)]):
        i = [k for _, k in order].index(worst)
        # the label leans into the plot near its ends (it ran over the axis' tick labels)
        side = i / max(len(nums) - 1, 1)
        ha, dx = ("left", 6) if side < 0.2 else ("right", -6) if side > 0.8 else ("center", 0)
        ax.annotate(f"worst: {worst}\n{vals[i]:.3g} mm³", xy=(nums[i], vals[i]),
                    xytext=(dx, 14), textcoords="offset points", ha=ha, fontsize=8,
                    arrowprops={"arrowstyle": "-|>", "lw": 0.8})
        top = np.nanmax(vals)
        ax.set_ylim(0, top * 1.35 if top > 0 else 1.0)
    ax.set_xlim(min(nums, default=1) - 0.8, max(nums, default=1) + 0.8)
    ax.set_xticks(nums)
    ax.tick_params(axis="x", labelsize=7)
    ax.set_xlabel("hula finger number")
    ax.set_ylabel("worn volume (mm³)")
    ax.set_title(title or "Hula seal: worn volume per finger")
    ax.grid(axis="y", alpha=0.3)
    ax.set_axisbelow(True)
    return fig


def _map_arrays(worst_map: dict):
    u = np.asarray(worst_map["u_m"], dtype=float) * 1e3
    v = np.asarray(worst_map["v_m"], dtype=float) * 1e3
    d = np.asarray(worst_map["depth_m"], dtype=float) * 1e6
    if d.shape != (u.size, v.size):
        raise ValueError(f"depth_m has shape {d.shape}, expected (len(u_m), len(v_m)) = "
                         f"{(u.size, v.size)}")
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return uu, vv, np.ma.masked_invalid(d)


def _levels(d, n: int = 16) -> np.ndarray:
    """About ``n`` round contour levels covering the data (a flat map gets one band)."""
    _mpl()
    lo = float(d.min()) if d.count() else 0.0
    hi = float(d.max()) if d.count() else 1.0
    if not hi > lo:  # flat map (e.g. unworn): one band around the value
        pad = max(abs(hi) * 0.05, 1e-3)
        return np.array([lo - pad, hi + pad])
    return MaxNLocator(nbins=n).tick_values(lo, hi)


def wear_map_contour(worst_map: dict, *, name: str, limit_mm: float | None = None,
                     title: str = "") -> Figure:
    """A wear map: a map of a part (``part``, combviz.wear.partmaps) drawn on the part
    (combviz.report.wearmaps); any other map as a filled contour (u, v in mm, depth in µm) on
    the wear colour scale (unworn neutral)."""
    _mpl()
    if worst_map.get("part") is not None:
        from .wearmaps import finger_map

        if worst_map["part"]["kind"] == "crown":
            return finger_map(worst_map, title=title)
    uu, vv, d = _map_arrays(worst_map)
    du, dv = np.ptp(uu) if uu.size else 1.0, np.ptp(vv) if vv.size else 1.0
    ratio = du / dv if dv > 0 and du > 0 else 1.0
    wide = ratio > 1.6
    h = 5.0 if not wide else float(np.clip(9.0 / ratio + 2.0, 3.2, 5.0))
    w = float(np.clip(h * 0.9 * ratio + 2.2, 5.0, 11.0)) if not wide else 10.0
    fig = _figure(w, h)
    ax = fig.add_subplot()
    lv = _levels(d, 20)
    if lv[0] > 0 or not d.count():  # the scale starts at unworn (0: neutral)
        lv = np.concatenate([[0.0], lv[lv > 0]]) if (lv > 0).any() else lv
    cs = ax.contourf(uu, vv, d, levels=lv, cmap=cmap.mpl_cmap(over=False))
    cb = fig.colorbar(cs, ax=ax, location="bottom" if wide else "right",
                      shrink=0.8 if wide else 1.0, aspect=40 if wide else 20)
    cb.set_label("wear depth (µm)   [25.4 µm = 0.001 in]")
    if limit_mm is not None and d.count() and d.min() < limit_mm * 1e3 < d.max():
        ax.contour(uu, vv, d, levels=[limit_mm * 1e3], colors="cyan", linewidths=1.5,
                   linestyles="--")
        ax.plot([], [], "c--", label=f"limit {fmt(limit_mm * 1e3)} µm")
        ax.legend(loc="upper right", fontsize=8)
    if d.count():
        i, j = np.unravel_index(np.ma.argmax(d), d.shape)
        ax.plot(uu[i, j], vv[i, j], "k+", ms=10, mew=1.5)
        ax.annotate(f"max {fmt(float(d[i, j]))} µm", (uu[i, j], vv[i, j]), xytext=(6, 6),
                    textcoords="offset points", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "alpha": 0.8, "lw": 0})
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("u (mm)")
    ax.set_ylabel("v (mm)")
    ax.set_title(title or f"Wear map of {name}")
    return fig


def wear_map_surface(worst_map: dict, *, name: str, title: str = "") -> Figure:
    """3D surface of a wear map: a crowned part's map as the part after wear (the crown with
    the flat land cut into it, combviz.report.wearmaps); any other map as its depth drawn
    downwards."""
    _mpl()
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    if (worst_map.get("part") or {}).get("kind") == "crown":
        from .wearmaps import finger_surface

        return finger_surface(worst_map, title=title)

    uu, vv, d = _map_arrays(worst_map)
    fig = _figure(7, 5.5)
    ax = fig.add_subplot(projection="3d")
    lv = _levels(d)
    z = -d.filled(np.nan)
    rs, cs_ = max(1, uu.shape[0] // 80), max(1, uu.shape[1] // 80)
    surf = ax.plot_surface(uu, vv, z, cmap=cmap.mpl_cmap(over=False).reversed(),
                           vmin=-lv[-1], vmax=-max(lv[0], 0.0),
                           rstride=rs, cstride=cs_, linewidth=0, antialiased=True)
    du, dv = float(np.ptp(uu)) or 1.0, float(np.ptp(vv)) or 1.0
    big = max(du, dv)
    ax.set_box_aspect((max(du, 0.35 * big), max(dv, 0.35 * big), 0.45 * big))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=5))
    cb = fig.colorbar(surf, ax=ax, shrink=0.65, pad=0.08)
    cb.set_label("surface height (µm, negative = worn)")
    ax.set_xlabel("u (mm)")
    ax.set_ylabel("v (mm)")
    ax.set_zlabel("height (µm)", labelpad=10)
    ax.view_init(elev=35, azim=-60)
    ax.set_title(title or f"Worn surface of {name}")
    return fig


def load_axis(load_n) -> tuple[float, float, str, str]:
    """How a load series is drawn: (shift, scale, unit, imperial unit) with y = (L - shift) x
    scale.  A load whose oscillation spans under 5 % of its mean is drawn about its mean (the
    mean stated in the label), in mN when it spans under 1 N: its oscillation is then readable
    and never taken for its size; else the load itself in N."""
    x = np.asarray(load_n, float)
    x = x[np.isfinite(x)]
    if not x.size:
        return 0.0, 1.0, "N", "lbf"
    mean, span = float(x.mean()), float(np.ptp(x))
    if mean == 0 or span >= 0.05 * abs(mean):
        return 0.0, 1.0, "N", "lbf"
    if span < 1.0:
        return mean, 1e3, "mN", "mlbf"
    return mean, 1.0, "N", "lbf"


def contact_series(t_s, load_n, rubbing_velocity_m_s, *, name: str,
                   window_s: tuple[float, float] | None = None,
                   t_range_s: tuple[float, float] | None = None, title: str = "") -> Figure:
    """Load (N) above rubbing velocity (mm/s) over time (ms), imperial on the right axes.

    A (n, 3) rubbing velocity is drawn as its magnitude; the steady window is shaded;
    ``t_range_s`` limits the plot to a time span (a zoom on a few cycles)."""
    _mpl()
    t = np.asarray(t_s, dtype=float)
    load = np.asarray(load_n, dtype=float)
    vel = np.asarray(rubbing_velocity_m_s, dtype=float)
    speed = vel.ndim == 2
    if speed:
        vel = np.linalg.norm(vel, axis=1)
    if t_range_s is not None:
        keep = (t >= t_range_s[0]) & (t <= t_range_s[1])
        t, load, vel = t[keep], load[keep], vel[keep]
    t, vel = t * 1e3, vel * 1e3
    fig = _figure(9, 5.5)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    in_win = (np.ones(t.shape, bool) if window_s is None or None in window_s else
              (t >= 1e3 * window_s[0]) & (t <= 1e3 * window_s[1]))
    shift, scale, unit, imp = load_axis(load[in_win] if in_win.any() else load)
    ax1.plot(t, (load - shift) * scale, lw=0.8, color="#4C72B0")
    if shift:  # a small oscillation on a large mean: drawn about the mean, which is stated
        ax1.set_ylabel(f"load − mean ({unit})\nmean {fmt(shift, 4)} N "
                       f"({fmt(shift / N_PER_LBF, 4)} lbf)")
    else:
        ax1.set_ylabel("contact load (N)")
    ax1.secondary_yaxis("right", functions=(lambda x: x / N_PER_LBF, lambda x: x * N_PER_LBF)
                        ).set_ylabel(f"({imp})")
    ax2.plot(t, vel, lw=0.8, color="#C44E52")
    ax2.set_ylabel(("rubbing speed" if speed else "rubbing velocity") + " (mm/s)")
    ax2.secondary_yaxis("right", functions=(lambda x: x / MM_PER_IN, lambda x: x * MM_PER_IN)
                        ).set_ylabel("(in/s)")
    ax2.set_xlabel("time (ms)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if window_s is not None and None not in window_s and t_range_s is None:
            ax.axvspan(window_s[0] * 1e3, window_s[1] * 1e3, color="0.85", zorder=0,
                       label="steady window")
    if window_s is not None and None not in window_s and t_range_s is None:
        ax1.legend(loc="upper right", fontsize=8)
    if t.size > 1:
        ax2.set_xlim(t[0], t[-1])
    ax1.set_title(title or f"{name}: load and rubbing velocity")
    return fig
