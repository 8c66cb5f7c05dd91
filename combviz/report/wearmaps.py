"""Wear-map figures shaped like the parts (maps with a ``part`` entry, built by
``combviz.wear.partmaps``): a hula finger's map on its outline with its crown, the scar and
the limit as it reads; its worn crown in 3D (a flat land cut into the arch); the unwrapped ring
of every finger; the nozzle, stop and floating-seal footprints.  One colour scale everywhere
(``combviz.colormap``: perceptually uniform, unworn = neutral light grey, past the limit blue).

Plain data in, a matplotlib ``Figure`` out (Agg canvas, no pyplot).
"""

from __future__ import annotations

import math
import textwrap

import numpy as np

from combviz import colormap as cmap
from combviz.wear.partmaps import crown_surface

from ._util import MM_PER_IN, fmt

SLOT_FACE = "#d9d9d9"


def _mpl() -> None:
    """Import the matplotlib names this module draws with, on its first figure: a run
    whose figures all come from the figure cache (combviz.report._render) never imports
    matplotlib (about 1 s of a warm ``combviz run``)."""
    global FigureCanvasAgg, ScalarMappable, Normalize, Figure, Circle, FancyArrowPatch, Rectangle
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, FancyArrowPatch, Rectangle


def _figure(w: float, h: float) -> Figure:
    _mpl()
    fig = Figure(figsize=(w, h), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges of equally spaced cell centres."""
    c = np.asarray(c, float)
    if c.size < 2:
        return np.array([c[0] - 0.5, c[0] + 0.5]) if c.size else np.array([0.0, 1.0])
    d = c[1] - c[0]
    return np.concatenate([c - 0.5 * d, [c[-1] + 0.5 * d]])


def _grid_image(ax, x_edges, y_edges, values_xy, **kw):
    """A map on a regular grid as one image (cells x_edges x y_edges, values indexed [x, y]):
    the same picture as pcolormesh, drawn in a fraction of the time (one bitmap, not one path
    per cell; the part-map figure of the MS9E took 5.8 s with pcolormesh)."""
    x_edges, y_edges = np.asarray(x_edges, float), np.asarray(y_edges, float)
    return ax.imshow(np.asarray(values_xy).T, origin="lower", interpolation="nearest",
                     extent=(x_edges[0], x_edges[-1], y_edges[0], y_edges[-1]), aspect="auto",
                     **kw)


def _norm(limit_mm: float | None, peak_mm: float) -> Normalize:
    _mpl()
    top = limit_mm if limit_mm else (peak_mm if peak_mm > 0 else 1.0)
    return Normalize(0.0, top)


def _depth_bar(fig, mappable, ax, *, limit_mm, **kw):
    _mpl()
    cb = fig.colorbar(mappable, ax=ax, extend="max" if limit_mm else "neither", **kw)
    cb.set_label("wear depth (mm)" + (f"; blue: past the {fmt(limit_mm)} mm limit"
                                      if limit_mm else "")
                 + f"   [1 mm = {1 / MM_PER_IN:.4f} in]")
    return cb


def _arrow(ax, xy, d, length, text, color="black"):
    _mpl()
    x0, y0 = xy
    ax.add_patch(FancyArrowPatch((x0 - 0.5 * length * d[0], y0 - 0.5 * length * d[1]),
                                 (x0 + 0.5 * length * d[0], y0 + 0.5 * length * d[1]),
                                 arrowstyle="<|-|>", mutation_scale=9, lw=1.0, color=color))
    ax.annotate(text, (x0, y0 - 0.5 * length), xytext=(0, -4), textcoords="offset points",
                ha="center", va="top", fontsize=7, color=color,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.85, "lw": 0})


def _stroke_text(p: dict) -> str:
    return (f"rubbing {p['rubbing']}, stroke {fmt(1e6 * p['rubbing_stroke_m'])} µm "
            f"(slip {fmt(1e6 * p['slip_stroke_m'])} µm; contact path on this face "
            f"{fmt(1e6 * p['path_stroke_m'])} µm)")


# --------------------------------------------------------------------------- one finger


def scar_outline(centre, direction, stroke: float, radius: float, n: int = 181):
    """(u, v) of the edge of a disc of ``radius`` swept along ``stroke`` (a stadium)."""
    d = np.asarray(direction, float)
    d = d / (np.linalg.norm(d) or 1.0)
    ang0 = math.atan2(d[1], d[0])
    a1 = np.linspace(-0.5 * math.pi, 0.5 * math.pi, n) + ang0
    a2 = a1 + math.pi
    c1 = np.asarray(centre, float) + 0.5 * stroke * d
    c2 = np.asarray(centre, float) - 0.5 * stroke * d
    pts = np.concatenate([c1 + radius * np.c_[np.cos(a1), np.sin(a1)],
                          c2 + radius * np.c_[np.cos(a2), np.sin(a2)]])
    pts = np.vstack([pts, pts[:1]])
    return pts[:, 0], pts[:, 1]



def finger_map(m: dict, *, title: str = "") -> Figure:
    """A hula finger's wear map on the finger: outline (width, length, the slots to its
    neighbours), the unworn crown's height contours, the flat land worn into it (colour: depth),
    the limit as it reads (the scar reaching the finger's edges), the rubbing direction."""
    _mpl()
    p = m["part"]
    u = np.asarray(m["u_m"], float) * 1e3
    v = np.asarray(m["v_m"], float) * 1e3
    d = np.asarray(m["depth_m"], float) * 1e3
    w, L = 1e3 * p["finger_width_m"], 1e3 * p["finger_length_m"]
    lim = None if p["limit_m"] is None else 1e3 * p["limit_m"]
    fig = _figure(6.4, 7.6)
    ax = fig.add_subplot()
    cm = cmap.mpl_cmap()
    pc = _grid_image(ax, _edges(u), _edges(v), d, cmap=cm, norm=_norm(lim, float(d.max())))
    _depth_bar(fig, pc, ax, limit_mm=lim, location="bottom", shrink=0.9, aspect=35)
    # slots: beyond the finger's edges
    half_pitch = 0.5 * (u[-1] - u[0] + (u[1] - u[0]))
    for x0 in (-half_pitch, 0.5 * w):
        ax.add_patch(Rectangle((x0, -0.5 * L), half_pitch - 0.5 * w, L, facecolor=SLOT_FACE,
                               edgecolor="none", hatch="///", zorder=2))
    ax.add_patch(Rectangle((-0.5 * w, -0.5 * L), w, L, fill=False, lw=1.4, edgecolor="black",
                           zorder=4, label=f"finger outline {w:.2f} × {L:.1f} mm (slots hatched)"))
    # the unworn crown's height below its top
    uu, vv = np.meshgrid(u, v, indexing="ij")
    z0 = -1e3 * crown_surface(uu * 1e-3, vv * 1e-3, radius_m=p["crown_radius_m"],
                              height_m=p["crown_height_m"])
    lv = [x for x in (0.5, 1, 2, 4, 6, 8) if x < 1e3 * p["crown_height_m"]]
    cs = ax.contour(uu, vv, z0, levels=lv, colors="0.45", linewidths=0.6, linestyles=":",
                    zorder=3)
    ax.clabel(cs, fmt=lambda x: f"{x:g}", fontsize=7, inline=True)
    ax.plot([], [], ls=":", color="0.45", lw=0.8,
            label=f"unworn crown, mm below its top (R {fmt(1e3 * p['crown_radius_m'])} mm)")
    c = np.asarray(p["centre_uv_m"]) * 1e3
    if d.max() > 0:  # the scar's edge: the land (radius rho) swept along the contact's path
        su, sv = scar_outline(c, np.asarray(p["path_direction_uv"]), 1e3 * p["path_stroke_m"],
                              1e3 * p["land_radius_m"])
        ax.plot(su, sv, color="black", lw=1.0, zorder=5,
                label=f"scar: flat land {1e3 * p['scar_u_extent_m']:.2f} mm wide "
                      f"({100 * p['scar_share_of_width']:.0f} % of the finger's width)")
    reached = p["limit_reached"]
    edge_col = np.array(cmap.OVER_RGB) / 255.0
    ax.add_patch(Circle(c, 0.5 * w, fill=False, ls="--", lw=1.0, edgecolor=edge_col, zorder=5))
    ax.plot([], [], ls="--", color=edge_col, lw=1.0,
            label=f"limit: scar reaching the edges (depth {fmt(lim)} mm)")
    for side, x in (("low_u", -0.5 * w), ("high_u", 0.5 * w)):
        if p["edges_reached"][side]:
            ax.plot([x, x], [-0.5 * L, 0.5 * L], color=edge_col, lw=3.0, zorder=6)
    # the rubbing direction, and the deepest point's reading in the legend (text inside the
    # map would sit on the crown's contour labels)
    x0, y0 = 0.0, -0.5 * L + 0.17 * L
    dr = np.asarray(p["rubbing_direction_uv"], float)
    ln = 0.25 * w
    ax.add_patch(FancyArrowPatch((x0 - 0.5 * ln * dr[0], y0 - 0.5 * ln * dr[1]),
                                 (x0 + 0.5 * ln * dr[0], y0 + 0.5 * ln * dr[1]),
                                 arrowstyle="<|-|>", mutation_scale=9, lw=1.0, color="black",
                                 zorder=6))
    ax.plot([], [], marker=r"$\leftrightarrow$", ls="none", color="black", ms=10,
            label=f"rubbing {p['rubbing']}, stroke {fmt(1e6 * p['rubbing_stroke_m'])} µm "
                  "(arrow not to scale)")
    peak = float(d.max())
    if peak > 0:
        same = (p["table_depth_m"] is not None
                and abs(peak - 1e3 * p["table_depth_m"]) <= 1e-3 * max(peak, 1e-9))
        i, j = np.unravel_index(int(np.argmax(d)), d.shape)
        ax.plot([u[i]], [v[j]], "k+", ms=8, mew=1.2, zorder=7,
                label=f"deepest {fmt(peak)} mm ({fmt(peak / MM_PER_IN)} in)"
                      + (" = the table's depth (the cap height)" if same else
                         f"; table {fmt(1e3 * (p['table_depth_m'] or 0))} mm"))
    ax.set_xlim(u[0] - 0.5 * (u[1] - u[0]), u[-1] + 0.5 * (u[1] - u[0]))
    ax.set_ylim(-0.5 * L, 0.5 * L)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{p['u_name']} (mm; 0 = the finger's centre line)")
    ax.set_ylabel(f"{p['v_name']} (mm; 0 = the crown, + downstream)")
    verdict = ("the scar reaches the finger's edges: past the limit" if reached else
               f"the scar spans {100 * p['scar_share_of_width']:.0f} % of the finger's width: "
               "within the limit")
    ax.set_title((title or f"Wear of {p['junction']}") + f"\n{verdict}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.11), fontsize=7, frameon=False)
    return fig


def finger_surface(m: dict, *, title: str = "") -> Figure:
    """The finger's crown after wear, in 3D to scale: the arch of radius R over the finger
    (width x length) with the flat land the bore cut into it, coloured by depth (unworn
    neutral); the unworn crown's centre lines dashed."""
    _mpl()
    from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the 3d projection)

    p = m["part"]
    u = np.asarray(m["u_m"], float)
    v = np.asarray(m["v_m"], float)
    d = np.asarray(m["depth_m"], float)
    w = p["finger_width_m"]
    keep = np.abs(u) <= 0.5 * w + 1e-12
    u, d = u[keep], d[keep]
    uu, vv = np.meshgrid(u, v, indexing="ij")
    z0 = crown_surface(uu, vv, radius_m=p["crown_radius_m"], height_m=p["crown_height_m"])
    z = z0 - d
    lim = p["limit_m"] or max(float(d.max()), 1e-9)
    cols = cmap.mpl_cmap()(np.where(d > lim, 1.5, d / lim))
    fig = _figure(7.2, 6.0)
    ax = fig.add_subplot(projection="3d")
    rs, cs_ = max(1, uu.shape[0] // 60), max(1, uu.shape[1] // 90)
    ax.plot_surface(1e3 * uu, 1e3 * vv, 1e3 * z, facecolors=cols, rstride=rs, cstride=cs_,
                    linewidth=0, antialiased=False, shade=True)
    i0 = int(np.argmin(np.abs(u)))
    ax.plot(np.zeros_like(v), 1e3 * v, 1e3 * z0[i0], "k--", lw=0.7, zorder=10)
    j0 = int(np.argmin(np.abs(v)))
    ax.plot(1e3 * u, np.zeros_like(u), 1e3 * z0[:, j0], "k--", lw=0.7, zorder=10)
    ax.set_box_aspect((1e3 * w, 1e3 * (v[-1] - v[0]), 1e3 * p["crown_height_m"] * 1.6))
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(nbins=4))
    ax.tick_params(labelsize=7)
    ax.set_xlabel(f"{p['u_name']} (mm)", fontsize=8, labelpad=10)
    ax.set_ylabel(f"{p['v_name']} (mm)", fontsize=8, labelpad=24)
    ax.set_zlabel("height (mm)", fontsize=8, labelpad=6)
    ax.view_init(elev=28, azim=-58)
    sm = cmap.mpl_cmap()
    from matplotlib.cm import ScalarMappable

    mappable = ScalarMappable(norm=Normalize(0.0, 1e3 * lim), cmap=sm)
    _depth_bar(fig, mappable, ax, limit_mm=1e3 * p["limit_m"] if p["limit_m"] else None,
               shrink=0.6, pad=0.1)
    ax.set_title((title or f"Worn crown of {p['junction']}")
                 + f"\nflat land {fmt(1e3 * p['scar_u_extent_m'])} mm wide, "
                   f"{fmt(1e3 * p['cut_depth_m'])} mm deep (dashed: the unworn crown)",
                 fontsize=10)
    return fig


# --------------------------------------------------------------------------- the ring


def ring_spread(fingers: list[tuple[str, dict]]) -> str:
    """One line on how the fingers differ: how many wear, their worn volumes and loads (min to
    max), how many slide mostly around the ring or along the axis, how many stay stuck."""
    parts = [m["part"] for _, m in fingers]
    worn = [p for p in parts if p["volume_m3"] > 0]
    # slip caught in the samples (the engine counts every step: a finger can slip between)
    seen = [p for p in worn if p.get("rms_slip_m_s", 0.0) > 0]
    loads = [p.get("mean_load_n") for p in parts if p.get("mean_load_n") is not None]
    around = sum(1 for p in seen
                 if abs(p["slip_direction_uv"][0]) >= abs(p["slip_direction_uv"][1]))
    text = f"{len(worn)} of {len(parts)} fingers wear"
    if worn:
        vols = [1e9 * p["volume_m3"] for p in worn]
        text += (f" ({fmt(min(vols))} to {fmt(max(vols))} mm³; sliding {around} around the "
                 f"ring, {len(seen) - around} along the axis"
                 + (f", {len(worn) - len(seen)} with no slip in the samples" if len(seen)
                    < len(worn) else "") + ")")
    if len(worn) < len(parts):
        text += (f"; {len(parts) - len(worn)} stuck (no slip: no Archard wear, grey: elastic "
                 "rubbing)")
    if loads:
        text += f"; loads {fmt(min(loads))} to {fmt(max(loads))} N"
    return text


def ring_map(maps: dict, *, groups: dict[str, str] | None = None, title: str = "") -> Figure:
    """Every finger of the hula ring unwrapped in one image, to scale (1 mm around = 1 mm
    axially), in two rows (0-180 and 180-360 deg): angle around the seal (from the top,
    clockwise looking downstream) against the axial position; each finger's outline and the
    slots between them, its scar (the crown cut flat, where its contact was) coloured by depth
    on one scale, and its own sliding from the run: an arrow along its slip direction, as long
    as its rms slip speed (black), or, for a finger that never slid, its elastic rubbing (grey,
    no Archard wear); the fingers whose scar reaches their edges (past the limit) outlined in
    blue.  One line below says how the fingers differ."""
    _mpl()
    fingers = sorted(((k, m) for k, m in maps.items()
                      if (m.get("part") or {}).get("kind") == "crown"
                      and m["part"].get("angle_deg") is not None),
                     key=lambda km: km[1]["part"]["angle_deg"])
    fig = _figure(12.0, 4.8)
    if not fingers:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no hula fingers", ha="center", transform=ax.transAxes)
        return fig
    axes = fig.subplots(2, 1)
    p0 = fingers[0][1]["part"]
    r_mm = 1e3 * p0["bore_radius_m"]
    lim = None if p0["limit_m"] is None else 1e3 * p0["limit_m"]
    peak = max(float(np.max(m["depth_m"])) for _, m in fingers) * 1e3
    norm = _norm(lim, peak)
    cm = cmap.mpl_cmap()
    edge_col = np.array(cmap.OVER_RGB) / 255.0
    L = 1e3 * p0["finger_length_m"]
    half_pitch_deg = math.degrees(0.5 * p0["pitch_m"] / p0["bore_radius_m"])
    deg_per_mm = 180.0 / (math.pi * r_mm)
    # arrow lengths: the fastest finger's rms speed (slip or rubbing) spans 80 % of a finger
    vmax = max(max(m["part"].get("rms_slip_m_s", 0.0), m["part"].get("rms_rubbing_m_s", 0.0))
               for _, m in fingers) or 1.0
    full_mm = 0.8 * 1e3 * p0["finger_width_m"]
    pc = None
    n_reached = 0
    for row, ax in enumerate(axes):
        lo, hi = 180.0 * row - half_pitch_deg, 180.0 * (row + 1) - half_pitch_deg
        ax.set_facecolor(SLOT_FACE)
        for k, m in fingers:
            p = m["part"]
            phi = p["angle_deg"]
            if not lo <= phi < hi:
                continue
            u = np.asarray(m["u_m"], float)
            v = np.asarray(m["v_m"], float) * 1e3
            ang = phi + np.degrees(_edges(u) / p["bore_radius_m"])
            pc = _grid_image(ax, ang, _edges(v), 1e3 * np.asarray(m["depth_m"]), cmap=cm,
                             norm=norm)
            half = math.degrees(0.5 * p["finger_width_m"] / p["bore_radius_m"])
            reached = p["limit_reached"]
            n_reached += reached
            ax.add_patch(Rectangle((phi + half, -0.5 * L), 2 * (half_pitch_deg - half), L,
                                   facecolor=SLOT_FACE, edgecolor="none", zorder=2.5))
            ax.add_patch(Rectangle((phi - half, -0.5 * L), 2 * half, L, fill=False,
                                   edgecolor=edge_col if reached else "black",
                                   lw=2.2 if reached else 0.6, zorder=3))
            # its own sliding: slip (black) or, stuck, its elastic rubbing (grey)
            slid = p["volume_m3"] > 0 and p.get("rms_slip_m_s", 0.0) > 0
            speed = p.get("rms_slip_m_s", 0.0) if slid else p.get("rms_rubbing_m_s", 0.0)
            d = np.asarray(p["slip_direction_uv"] if slid else p["rubbing_direction_uv"], float)
            if speed > 0:
                ln = full_mm * speed / vmax
                c = np.asarray(p["centre_uv_m"]) * 1e3
                x0 = phi + deg_per_mm * c[0]
                ax.add_patch(FancyArrowPatch(
                    (x0 - 0.5 * ln * d[0] * deg_per_mm, c[1] - 0.5 * ln * d[1]),
                    (x0 + 0.5 * ln * d[0] * deg_per_mm, c[1] + 0.5 * ln * d[1]),
                    arrowstyle="<|-|>", mutation_scale=6, lw=0.9, zorder=4,
                    color="black" if slid else "0.55"))
            lab = k.split("_")[-1]
            g = (groups or {}).get(k)
            if g:
                lab += " " + g.replace("hula_", "")[:1].upper()
            ax.text(phi, 0.5 * L + 1.0, lab, ha="center", va="bottom", fontsize=6.5,
                    rotation=90)
        ax.set_xlim(lo, hi)
        ax.set_ylim(-0.5 * L, 0.5 * L)
        ax.set_aspect(deg_per_mm)  # 1 mm around the ring = 1 mm axially
        ax.set_xticks(np.arange(180 * row, 180 * (row + 1) + 1, 22.5))
        ax.tick_params(labelsize=7)
        ax.set_ylabel("axial (mm)", fontsize=8)
    axes[-1].set_xlabel("angle around the seal (deg from the top, clockwise looking "
                        "downstream); to scale: 1 mm around = 1 mm axially\n"
                        + ring_spread(fingers), fontsize=8)
    cb = fig.colorbar(pc, ax=list(axes), location="right", shrink=0.9, aspect=20,
                      extend="max" if lim else "neither")
    cb.set_label("wear depth (mm)" + (f"\nblue: past the {fmt(lim)} mm limit" if lim else "")
                 + f"\n1 mm = {1 / MM_PER_IN:.4f} in", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    fig.suptitle((title or "Hula ring wear, unwrapped")
                 + f": {len(fingers)} fingers, {n_reached} with the scar reaching their edges "
                   "(blue outline)\narrows: each finger's own slip from the run (black, length "
                   "= rms slip speed) or elastic rubbing when stuck (grey)"
                 + ("; letters: T top, S side, B bottom, O oblique" if groups else ""),
                 fontsize=9)
    return fig


# --------------------------------------------------------------------------- footprints


def _mm_in(x_mm: float) -> str:
    return f"{fmt(x_mm)} mm ({fmt(x_mm / MM_PER_IN)} in)"


def footprint_notes(maps: dict) -> list[str]:
    """One line for the footprint maps that have nothing to draw (no Archard wear on their face)
    and per junction whose other faces' wear is only a volume (no map: a stop's rebound and
    lateral faces): said in words instead of drawn as a flat rectangle.  Junctions that read
    alike share a line."""
    lines: dict[str, list[str]] = {}
    for k, m in sorted(maps.items()):
        p = m.get("part") or {}
        if p.get("kind") != "footprint" or p.get("map_kind") != "deposit":
            continue
        only = p.get("volume_only") or {}
        vol = sum(only.values())
        faces = len(only)
        if not p.get("mapped_volume_m3") and not vol:
            text = ("no Archard wear on any face (none slid in the steady window): nothing to "
                    "map" + (f" ({faces + 1} faces each)" if faces else ""))
            lines.setdefault(text, []).append(p["junction"])
            continue
        if not p.get("mapped_volume_m3"):
            lines.setdefault("no Archard wear on the mapped face: not drawn", []).append(
                p["junction"])
        if faces:
            lines.setdefault(f"{faces} face{'s' * (faces != 1)} without a map: only a volume "
                             f"is known ({fmt(1e9 * vol)} mm³)", []).append(p["junction"])
    return [f"{', '.join(js)}: {text}" for text, js in lines.items()]


def footprint_maps(maps: dict, *, title: str = "") -> Figure | None:
    """The footprint parts' maps (fuel nozzle, liner stops, floating seals): each junction's
    wear deposited where its contacts were over the window (combviz.wear.partmaps), on its face
    with the reference's worn land dashed, coloured on one scale as a fraction of its own limit
    (the map's peak is a local depth; the table's is V / A over the footprint).  Faces with no
    wear and faces known only by a volume are listed in words, not drawn."""
    _mpl()
    items = [(k, m) for k, m in maps.items() if (m.get("part") or {}).get("kind") == "footprint"]
    if not items:
        return None
    notes = footprint_notes(maps)
    drawn = [(k, m) for k, m in items if m["part"].get("mapped_volume_m3")
             or m["part"].get("map_kind") != "deposit"]
    order = {"nozzle": 0, "liner_stop": 1, "floating_seal": 2}
    drawn.sort(key=lambda km: (order.get(km[1]["part"]["component"], 9), km[0]))
    n = len(drawn)
    ncol = 2 if n > 1 else 1
    nrow = max(math.ceil(n / ncol), 1)
    fig = _figure(12.0, 2.9 * nrow + 1.5 + 0.2 * len(notes))
    cm = cmap.mpl_cmap()
    norm = Normalize(0.0, 1.0)
    pc = ScalarMappable(norm=norm, cmap=cm)
    if n:
        axes = fig.subplots(nrow, ncol, squeeze=False)
    else:
        axes = np.empty((0, 0), dtype=object)
    for ax, (k, m) in zip(axes.flat, drawn, strict=False):
        p = m["part"]
        u = np.asarray(m["u_m"], float) * 1e3
        v = np.asarray(m["v_m"], float) * 1e3
        d = np.asarray(m["depth_m"], float)
        lim = p["limit_m"]
        frac = d / lim if lim else d / max(float(d.max()), 1e-30)
        img = np.where(frac > 1.0, 2.0, frac)  # past the limit: the over colour
        _grid_image(ax, _edges(u), _edges(v), img, cmap=cm, norm=norm)
        fu, fv = (1e3 * x for x in p["footprint_m"])
        c = np.asarray(p["centre_uv_m"]) * 1e3
        ax.add_patch(Rectangle((c[0] - 0.5 * fu, c[1] - 0.5 * fv), fu, fv, fill=False,
                               lw=0.9, ls="--", edgecolor="black"))
        pts = np.asarray(p["contact_uv_m"]) * 1e3
        ax.plot(pts[:, 0], pts[:, 1], "kx", ms=4, mew=0.8)
        peak = 1e3 * float(p.get("local_peak_depth_m", p.get("peak_depth_m", 0.0)))
        table = 1e3 * p["uniform_depth_m"]
        if p.get("locally_through"):  # drawn clipped at the part, never deeper
            line1 = (f"{k}: locally worn through the {fmt(1e3 * p['part_size_m'])} mm part "
                     "(drawn clipped: the model's contact does not move as the part wears)")
        else:
            line1 = f"{k}: local peak {_mm_in(peak)}"
        line2 = f"table (V / A over the land) {fmt(table)} mm"
        if lim:
            line2 += f", limit {fmt(1e3 * lim)} mm" + (" — past it" if p["limit_reached"]
                                                        else "")
        line3 = (f"rubbing {p['rubbing']}, stroke {fmt(1e6 * p['rubbing_stroke_m'])} µm; "
                 f"contact path {fmt(1e6 * p['path_stroke_m'])} µm")
        vols = [q["volume_m3"] for q in p.get("patches") or []]
        if len(vols) > 1 and max(vols) > 0:  # do its sub-contacts differ?
            spread = (max(vols) - min(vols)) / max(vols)
            line2 += (f"; its {len(vols)} contacts wear " + ("alike" if spread < 0.01 else
                      f"{fmt(1e9 * min(vols))} to {fmt(1e9 * max(vols))} mm³")
                      + " (spread " + ("< 0.01 %)" if spread < 1e-4 else
                                       f"{100 * spread:.2g} %)"))
        ax.set_title("\n".join(textwrap.wrap(line1, 95) + [line2, line3]), fontsize=7.5)
        if p.get("errors"):
            ax.text(0.5, 0.5, "ERROR: the table's depth is through the part",
                    transform=ax.transAxes, ha="center", color="red", fontsize=8,
                    weight="bold")
        ax.set_xlabel(f"{p['u_name']} (mm)", fontsize=7)
        ax.set_ylabel(f"{p['v_name']} (mm)", fontsize=7)
        ax.tick_params(labelsize=6.5)
        ax.set_aspect("equal" if p["component"] != "floating_seal" else "auto")
    for ax in list(axes.flat)[n:]:
        ax.set_visible(False)
    if n:
        cb = fig.colorbar(pc, ax=axes, location="bottom", shrink=0.6, aspect=40, extend="max")
        cb.set_label("local wear depth / the component's wear limit (blue: past it); unworn: "
                     "light grey; dashed: the reference's worn land; x: the contacts",
                     fontsize=8)
        cb.ax.tick_params(labelsize=7)
    if notes:  # below everything, in the layout
        fig.supxlabel("\n".join(notes), x=0.01, ha="left", fontsize=7.5)
    fig.suptitle(title or "Wear of the footprint parts: deposited where the contacts were",
                 fontsize=10)
    return fig
