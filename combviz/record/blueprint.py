"""The default blueprint of a recording (rerun.blueprint; imported only by the recorder).

What opens is one tab: the assembly in 3D and the wear map in focus face-on with its colour
bar.  A software-rendered viewer (no GPU) pays for every view it lays out and draws, so the
time series (a tab per contact group: hula_top, hula_side ... each with its load, rubbing
velocity, slip velocity and L·V, every series named after its contact; then wear depth,
accelerometers, body displacements) sit in the tabs behind it, laid out only when shown.

:func:`plan` lays the time series out as plain data (tested without rerun's viewer): each
quantity's plot showing the steady window (time axis) with the y-range of the steady window's
samples (the start-up spike left out); the time panel selects the steady window and loops
over it.  :func:`default_blueprint` builds the rerun blueprint from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from combviz.record import convert as cv

LEGEND_MAX = 12  # a plot with more series than this hides its legend (hover names them)
Y_PAD = 0.08  # of the steady range, above and below
EYE_DIRECTION = np.array([0.3, -1.1, 0.55])  # from the assembly's middle: front, above
EYE_FOV_RAD = np.radians(60.0)  # rerun's 3D view's vertical field of view (a close bound)
# the first tab's two views side by side, columns 3 : 2 (FIRST_TAB_SHARES)
FIRST_TAB_SHARES = (3, 2)
FIRST_TAB = "assembly and wear map"
# width / height of the first tab's views (side panels collapsed, the tab bar above and the time
# panel below): the assembly's view about 1.1 on a 1280 x 800 window, the wear map's about 0.75;
# a little narrower, so that a smaller window still frames them
ASSEMBLY_ASPECT = 0.95
WEAR_ASPECT = 0.62
LEGEND_V = (0.12 + 0.08)  # the colour bar's strip past the map's low-v edge (meshes.colour_bar)


def _only(k: int) -> list[bool]:
    return [j == k for j in range(len(cv.QUANTITIES))]


@dataclass(frozen=True)
class SeriesPlot:
    name: str
    quantity: int  # index into cv.QUANTITIES
    contents: tuple[str, ...]  # entity paths, one per contact (its series named after it)
    y_range: tuple[float, float] | None  # from the steady window's samples
    legend: bool


@dataclass(frozen=True)
class Plan:
    window_s: tuple[float, float] | None  # the steady window (time selection, x axes)
    tabs: dict[str, list[SeriesPlot]] = field(default_factory=dict)  # group -> its plots


def y_range(lo: np.ndarray, hi: np.ndarray, *, pad: float = Y_PAD
            ) -> tuple[float, float] | None:
    """The y-range of plots whose series span [lo, hi] each over the steady window (None
    without samples there), padded by ``pad`` of its height."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    ok = np.isfinite(lo) & np.isfinite(hi)
    if not ok.any():
        return None
    a, b = float(lo[ok].min()), float(hi[ok].max())
    h = b - a if b > a else (abs(b) or 1.0)  # a constant series: a band around it
    return a - pad * h, b + pad * h


def plan(recorder) -> Plan:
    """The blueprint's layout as data: a tab per contact group, in the order of the groups'
    size (the fingers' groups first) then name; the steady window and y-ranges."""
    groups: dict[str, list[int]] = {}
    for i, g in enumerate(recorder.layout.contact_groups):
        groups.setdefault(g or recorder.layout.contact_names[i], []).append(i)
    order = sorted(groups, key=lambda g: (-len(groups[g]), g))
    rng = recorder.steady_range
    tabs = {}
    for g in order:
        idx = groups[g]
        paths = tuple(recorder.paths[i] for i in idx)
        tabs[g] = [SeriesPlot(name=f"{g}: {label}", quantity=k, contents=paths,
                              y_range=y_range(rng[idx, k, 0], rng[idx, k, 1]),
                              legend=len(idx) <= LEGEND_MAX)
                   for k, label in enumerate(cv.QUANTITY_LABELS)]
    window = None
    if recorder.t_last is not None and recorder.t_last > recorder.window_start_s:
        window = (float(recorder.window_start_s), float(recorder.t_last))
    return Plan(window_s=window, tabs=tabs)


def _time_axis(window) -> rrb.TimeAxis | None:
    if window is None:
        return None
    return rrb.TimeAxis(view_range=rrb.TimeRange(
        start=rrb.TimeRangeBoundary.absolute(seconds=window[0]),
        end=rrb.TimeRangeBoundary.absolute(seconds=window[1])))


def time_selection(window) -> rrb.components.AbsoluteTimeRange | None:
    if window is None:
        return None
    return rrb.components.AbsoluteTimeRange(min=rr.TimeInt(seconds=window[0]),
                                            max=rr.TimeInt(seconds=window[1]))


def default_blueprint(recorder, *, wear_focus: str | None = None) -> rrb.Blueprint:
    """First tab (what opens): the assembly (motion magnified, contact forces, wear colours)
    and the wear map of ``wear_focus`` (the surface closest to its limit, with its colour bar)
    or every wear surface.  Behind it, a tab per contact group with its load, rubbing velocity,
    slip velocity and L·V (its contacts' series named after them), then wear depth,
    accelerometers and body displacements.  The time panel opens on the steady window and
    loops over it."""
    p = plan(recorder)
    axis_x = _time_axis(p.window_s)
    tabs = []
    for g, plots in p.tabs.items():
        views = [
            rrb.TimeSeriesView(
                name=sp.name, origin="contacts", contents=[f"+ /{c}" for c in sp.contents],
                # one view default (not an override per entity: those cost a blueprint chunk
                # each) shows only this quantity of every contact's four series
                defaults=[rr.SeriesLines.from_fields(visible_series=_only(sp.quantity))],
                plot_legend=rrb.PlotLegend(visible=sp.legend),
                axis_x=axis_x,
                axis_y=rrb.ScalarAxis(range=sp.y_range) if sp.y_range else None,
            )
            for sp in plots
        ]
        tabs.append(rrb.Vertical(*views, name=g))
    tabs.append(rrb.TimeSeriesView(name="wear depth mm (at the service hours)", origin="wear"))
    tabs.append(rrb.TimeSeriesView(name="accelerometers m/s²", origin="accelerometers",
                                   axis_x=axis_x))
    tabs.append(rrb.TimeSeriesView(name="body displacement µm (true)", origin="bodies",
                                   axis_x=axis_x))
    mag = f"{recorder.magnification:g}"
    labels_on = rr.Points3D.from_fields(show_labels=True)  # the peak depth labels
    if wear_focus is not None:
        surf = _surface_of(recorder, wear_focus)
        eye = None
        if surf is not None:  # face-on: the eye on the map's normal, u across, v up
            pos, target, up = face_on_eye(surf, aspect=WEAR_ASPECT)
            eye = rrb.EyeControls3D(position=pos, look_target=target, eye_up=up)
        wear_view = rrb.Spatial3DView(name=f"wear map: {wear_focus.rsplit('/', 1)[-1]}",
                                      origin=wear_focus, defaults=[labels_on], eye_controls=eye)
    else:
        bodies = sorted({p.split("/")[1] for p in _wear_entities(recorder)})
        wear_view = rrb.Spatial3DView(name="wear maps", origin="world",
                                      contents=[f"+ /world/{b}/wear/**" for b in bodies]
                                      or ["+ /world/**"], defaults=[labels_on])
    first = rrb.Horizontal(
        rrb.Spatial3DView(name=f"assembly (motion x{mag}, forces)", origin="world",
                          defaults=[rr.Points3D.from_fields(show_labels=False)],
                          eye_controls=_eye(recorder.bounds_m, aspect=ASSEMBLY_ASPECT)),
        wear_view,
        column_shares=list(FIRST_TAB_SHARES),
        name=FIRST_TAB,
    )
    return rrb.Blueprint(
        rrb.Tabs(first, *tabs, active_tab=0),
        # 1 % of real time: the 175 Hz motion plays at 1.75 Hz, looping over the steady window
        rrb.TimePanel(timeline="sim_time", playback_speed=0.01,
                      time_selection=time_selection(p.window_s),
                      loop_mode="selection" if p.window_s else None,
                      play_state="playing" if p.window_s else None),
        # the views get the window's width (the side panels open with a click)
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def eye_position(bounds_m, *, fov_rad: float = EYE_FOV_RAD, aspect: float = 1.0,
                 margin: float = 1.1) -> tuple[np.ndarray, np.ndarray]:
    """(eye position, look target) of a camera in front of and above the assembly, far enough
    for the bounding box's every corner to be in view (vertical field of view ``fov_rad``,
    width / height ``aspect``)."""
    lo, hi = (np.asarray(b, float) for b in bounds_m)
    c = 0.5 * (lo + hi)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                        for z in (lo[2], hi[2])])
    d = EYE_DIRECTION / np.linalg.norm(EYE_DIRECTION)
    f = -d
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    rel = corners - c
    ty = np.tan(0.5 * fov_rad) / margin
    tx = ty * aspect
    dist = float(np.max(np.maximum(np.abs(rel @ r) / tx, np.abs(rel @ u) / ty) - rel @ f))
    return c + dist * d, c


def _eye(bounds_m, *, aspect: float = ASSEMBLY_ASPECT) -> rrb.EyeControls3D | None:
    """A camera beside the assembly, looking at its middle (z up), the whole assembly in view
    (the 3D view is taller than wide in the default layout)."""
    if bounds_m is None:
        return None
    pos, c = eye_position(bounds_m, aspect=aspect)
    return rrb.EyeControls3D(position=pos, look_target=c, eye_up=[0.0, 0.0, 1.0])


def face_on_eye(surface, *, fov_rad: float = EYE_FOV_RAD, aspect: float = WEAR_ASPECT,
                margin: float = 1.15) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(eye position, look target, eye up) that look at a wear map's surface face-on (its
    body frame, the frame of the map's entity): the eye on the surface's normal u x v through
    the middle of the map and its colour bar, u across the view and v up, far enough for the
    map (u size by v size, the bar below it) to fill the view (vertical field of view
    ``fov_rad``, width / height ``aspect``)."""
    from combviz.record.meshes import surface_points

    su, sv = surface.size
    v_mid = -0.5 * LEGEND_V * sv  # the map spans v in [-sv / 2, sv / 2], its bar below
    c = surface_points(surface, np.array([0.0]), np.array([v_mid]))[0, 0]
    tu, tv = surface.tangent_axes(c[None, :])
    tu, tv = tu[0] / np.linalg.norm(tu[0]), tv[0] / np.linalg.norm(tv[0])
    n = np.cross(tu, tv)
    n /= np.linalg.norm(n)
    half_u, half_v = 0.5 * su, 0.5 * (1.0 + LEGEND_V) * sv
    ty = np.tan(0.5 * fov_rad)
    dist = margin * max(half_v / ty, half_u / (ty * aspect))
    return c + dist * n, c, tv


def _surface_of(recorder, ent: str):
    """The wear map's Surface shown by entity ``ent``."""
    for key, (e, _, _) in recorder._wear_meshes.items():
        if e == ent:
            return recorder.wear.surfaces[key]
    return None


def _wear_entities(recorder) -> list[str]:
    return [ent for ent, _, _ in recorder._wear_meshes.values()]
