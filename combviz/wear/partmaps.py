"""Wear maps shaped like the parts: the worn surface of each junction drawn on its part, from
the design's geometry (``design.meta["wear_parts"]``, written by the combustor template) and
the run's own numbers, so that a map shows what the table says.

Two kinds of part, as the depth models of ``combviz.wear.geometry``:

* **crown** (the hula fingers): the finger is a leaf of width w (pitch - slot) and length L whose
  crown is idealized as a sphere of radius R (the depth model's and the limit's crown).  Worn
  against the TP bore (locally a plane), the crown is cut by that plane: a *flat land* at depth
  h, of radius rho = sqrt(2 R h - h^2), the depth at distance r from its centre
  h - (R - sqrt(R^2 - r^2)) (exact cap geometry, not a paraboloid).  The land is centred on the
  contact and swept along the contact's path over the finger during the steady window (the
  contact point in the finger's frame: the patch swept along its stroke S); the cut depth h
  solves V = pi h^2 (R - h/3) + S A_seg(h), the swept cap's volume (A_seg: the cap's section
  across the path), so the map holds the junction's worn volume.  With S = 0 (the MS9E: the
  finger's contact point moves by microns) h is the table's cap height.  The limit reads
  "wear diamond patterns must not touch": the scar reaching the finger's edges (its extent
  across the finger, u, reaching w), which the map draws as it reads.
* **footprint** (fuel nozzle, floating seals, liner stops): the table's depth is the
  junction's worn volume over its footprint A (the reference's worn area), i.e. a uniform depth
  V / A over that area.  The map draws exactly that: the footprint (its sides from the design)
  centred on the junction's contacts, at depth V / A, so its peak is the table's depth.  The
  rubbing direction and stroke are given beside it.

Every map carries ``part`` (what it shows, the geometry, the scar, the limit, the rubbing
direction and stroke, and ``errors``): a peak deeper than the part (the block's thickness, the
crown's height, the finger's thickness when given) is an error, listed in the run's warnings
and in the report.
"""

from __future__ import annotations

import math

import numpy as np

from combviz.wear.geometry import Surface, cap_height, cap_volume
from combviz.wear.life import to_mm

# --------------------------------------------------------------------------- crown geometry


def crown_drop(r, radius_m: float):
    """Height of a spherical crown of radius R below its top at distance r: R - sqrt(R^2 - r^2)
    (R beyond the sphere's rim)."""
    r = np.asarray(r, float)
    return radius_m - np.sqrt(np.clip(radius_m * radius_m - r * r, 0.0, None))


def land_radius(h_m: float, radius_m: float) -> float:
    """Radius of the flat worn on a sphere of radius R cut to depth h: sqrt(2 R h - h^2)."""
    h = min(max(float(h_m), 0.0), radius_m)
    return math.sqrt(max(2.0 * radius_m * h - h * h, 0.0))


def segment_area(h_m: float, radius_m: float) -> float:
    """Area of the cap of height h's section through its axis (a circular segment):
    R^2 acos((R - h) / R) - (R - h) sqrt(2 R h - h^2)."""
    h = min(max(float(h_m), 0.0), radius_m)
    return radius_m**2 * math.acos((radius_m - h) / radius_m) - (radius_m - h) * land_radius(
        h, radius_m)


def swept_cap_volume(h_m: float, radius_m: float, stroke_m: float) -> float:
    """Volume of a cap of height h swept along a straight path of length S:
    pi h^2 (R - h/3) + S x its section across the path."""
    return cap_volume(h_m, radius_m) + max(stroke_m, 0.0) * segment_area(h_m, radius_m)


def swept_cap_height(volume_m3: float, radius_m: float, stroke_m: float) -> float:
    """Cut depth h whose swept cap holds ``volume_m3`` (bisection; the cap height for S = 0)."""
    if volume_m3 <= 0:
        return 0.0
    if stroke_m <= 0:
        return cap_height(volume_m3, radius_m)
    lo, hi = 0.0, cap_height(volume_m3, radius_m)  # sweeping only spreads the volume
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if swept_cap_volume(mid, radius_m, stroke_m) < volume_m3:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15:
            break
    return 0.5 * (lo + hi)


def segment_distance(uu, vv, centre, direction, stroke_m: float):
    """Distance of the points (uu, vv) from the segment centre +- S/2 along ``direction``."""
    du, dv = np.asarray(uu, float) - centre[0], np.asarray(vv, float) - centre[1]
    s = np.clip(du * direction[0] + dv * direction[1], -0.5 * stroke_m, 0.5 * stroke_m)
    return np.hypot(du - s * direction[0], dv - s * direction[1])


def crown_depth(uu, vv, *, centre, direction, stroke_m: float, cut_m: float, radius_m: float):
    """Worn depth of a crown of radius R cut to ``cut_m`` under a contact moving along the
    segment: max(0, h - (R - sqrt(R^2 - d^2))), d the distance from the contact's path."""
    d = segment_distance(uu, vv, centre, direction, stroke_m)
    return np.clip(cut_m - crown_drop(d, radius_m), 0.0, None)


def crown_surface(uu, vv, *, radius_m: float, height_m: float, centre=(0.0, 0.0)):
    """Height of the unworn crown (0 at its top, negative below): -(R - sqrt(R^2 - r^2)), no
    lower than the crown's foot (-height_m, the liner surface under the arch)."""
    r = np.hypot(np.asarray(uu, float) - centre[0], np.asarray(vv, float) - centre[1])
    return -np.minimum(crown_drop(r, radius_m), height_m)


# --------------------------------------------------------------------------- footprint


def _coverage(centres: np.ndarray, step: float, lo: float, hi: float) -> np.ndarray:
    """Fraction of each cell [c - step/2, c + step/2] inside [lo, hi]."""
    a = np.maximum(centres - 0.5 * step, lo)
    b = np.minimum(centres + 0.5 * step, hi)
    return np.clip(b - a, 0.0, None) / step


def footprint_depth(u_m, v_m, *, centre, size_m, depth_m: float) -> np.ndarray:
    """(nu, nv) depth of a rectangle of ``size_m`` (along u, v) centred at ``centre`` worn
    uniformly to ``depth_m``; cells the rectangle's edge crosses get their covered share (so
    the map's volume is depth x area exactly)."""
    u, v = np.asarray(u_m, float), np.asarray(v_m, float)
    du = float(u[1] - u[0]) if u.size > 1 else 1.0
    dv = float(v[1] - v[0]) if v.size > 1 else 1.0
    cu = _coverage(u, du, centre[0] - 0.5 * size_m[0], centre[0] + 0.5 * size_m[0])
    cv = _coverage(v, dv, centre[1] - 0.5 * size_m[1], centre[1] + 0.5 * size_m[1])
    return depth_m * np.outer(cu, cv)


# --------------------------------------------------------------------------- deposits on a part


def hertz_cdf(t):
    """Share of a line-contact (Hertz) load p ~ sqrt(1 - t^2) on [-1, 1] lying below t:
    (t sqrt(1 - t^2) + asin t) / pi + 1/2 (0 below -1, 1 above 1)."""
    t = np.clip(np.asarray(t, float), -1.0, 1.0)
    return (t * np.sqrt(1.0 - t * t) + np.arcsin(t)) / math.pi + 0.5


def axis_weights(centres, lo: float, hi: float, profile: str) -> np.ndarray:
    """Share of a patch spanning [lo, hi] along one axis that falls in each cell (cell centres
    ``centres``, equally spaced), integrated exactly over the cell: ``profile`` "box" (uniform:
    a worn land of known width, a share of a line contact) or "hertz" (p ~ sqrt(1 - x^2/a^2),
    a = (hi - lo) / 2).  The shares sum to 1 less the part of the patch beyond the grid."""
    c = np.asarray(centres, float)
    step = float(c[1] - c[0]) if c.size > 1 else 1.0
    a_edge, b_edge = c - 0.5 * step, c + 0.5 * step
    width = hi - lo
    if width <= 0:  # a point: the cell holding it
        return ((a_edge <= lo) & (lo < b_edge)).astype(float)
    if profile == "box":
        return np.clip(np.minimum(b_edge, hi) - np.maximum(a_edge, lo), 0.0, None) / width
    mid, half = 0.5 * (lo + hi), 0.5 * width
    return hertz_cdf((b_edge - mid) / half) - hertz_cdf((a_edge - mid) / half)


def contact_hertz_axes(design, contact, load_n: float, surf: Surface) -> tuple | None:
    """(a_u, a_v) semi-axes (m) of the contact's Hertz patch at ``load_n`` on the map's u and
    v axes, from the contact's materials and radii (whatever its normal law: the patch of two
    elastic bodies at that load); None without materials or load.  An elliptical contact
    (sphere in a bore, against a cylinder) has its long axis around the bore: on the map axis
    further from the bore's axis."""
    from combviz.laws.normal import CIRCULAR_TYPES, effective_modulus, hertz_ellipse

    if contact.materials is None or not load_n > 0 or contact.a.radius_m <= 0:
        return None
    ma, mb = (design.materials[m] for m in contact.materials)
    e_star = effective_modulus(ma.youngs_modulus_pa, ma.poisson_ratio, mb.youngs_modulus_pa,
                               mb.poisson_ratio)
    r_b = getattr(contact.b, "radius_m", None)
    if contact.type in CIRCULAR_TYPES:
        a, _ = hertz_ellipse(contact.type, contact.a.radius_m, r_b, e_star).semi_axes_m(load_n)
        return a, a
    long_, short = hertz_ellipse(contact.type, contact.a.radius_m, r_b, e_star).semi_axes_m(
        load_n)
    axis = np.asarray(getattr(contact.b, "axis", None) or [1.0, 0.0, 0.0], float)
    axis = axis / (np.linalg.norm(axis) or 1.0)
    # the short semi-axis lies along the bore's axis
    if abs(float(axis @ surf.u)) > abs(float(axis @ surf.v)):
        return short, long_
    return long_, short


def _tiles(pos: np.ndarray, centre: float, land: float) -> list[tuple[float, float]]:
    """The share of a land [centre - land/2, centre + land/2] each of the points ``pos``
    (along one axis: the sub-contacts of a line contact) carries: equal shares in their order
    along the line (each sub-contact stands for 1/n of the line), so that the depth along the
    land follows each sub-contact's own wear and not the spacing of the discretization."""
    order = np.argsort(pos, kind="stable")
    n = len(pos)
    lo_land = centre - 0.5 * land
    out: list[tuple[float, float]] = [(0.0, 0.0)] * n
    for k, i in enumerate(order):
        out[i] = (lo_land + land * k / n, lo_land + land * (k + 1) / n)
    return out


AXES = ("u", "v")


def contact_patches(design, spec: dict, mapped: list[dict], samples: dict, surf: Surface,
                    centre_uv) -> list[dict]:
    """The patch each of a junction's mapped contacts spreads its wear over, along u and v:

    * the reference's worn width across the land (``spec["worn_width_m"]`` along
      ``spec["worn_width_axis"]``): a box of that width (the nozzle's 12.7 mm, the seals' 0.2 in);
    * a line of sub-contacts tiling the reference's land (``spec["tile_axis"]``: the seal's
      edge, the nozzle's two spheres along its axis): each carries an equal share of the land
      (``footprint_u_m`` / ``footprint_v_m``) in its order along the line, a box;
    * else the contact's Hertz semi-axis at its mean load (``contact_hertz_axes``);
    * else (no materials) the footprint's side, a box, said so.

    Each: contact, offsets (lo, hi) about the contact point per axis (m), profile per axis,
    source per axis."""
    foot = {"u": float(spec["footprint_u_m"]), "v": float(spec["footprint_v_m"])}
    tile = spec.get("tile_axis")
    width_axis = spec.get("worn_width_axis")
    pos = {ax: np.array([r["position_u_m" if ax == "u" else "position_v_m"] for r in mapped])
           for ax in AXES}
    tiles = ({tile: _tiles(pos[tile], float(centre_uv[AXES.index(tile)]), foot[tile])}
             if tile in AXES and len(mapped) > 1 else {})
    out = []
    for k, r in enumerate(mapped):
        ct = design.contacts[r["contact"]]
        hz = contact_hertz_axes(design, ct, float(r["mean_load_n"]), surf)
        p = {"contact": r["contact"], "offsets_m": {}, "profile": {}, "source": {}}
        for i, ax in enumerate(AXES):
            if ax in tiles:
                lo, hi = tiles[ax][k]
                p["offsets_m"][ax] = (lo - pos[ax][k], hi - pos[ax][k])
                p["profile"][ax] = "box"
                p["source"][ax] = (f"its 1/{len(mapped)} of the reference's "
                                   f"{1e3 * foot[ax]:.4g} mm land ({len(mapped)} sub-contacts "
                                   f"along {ax})")
            elif ax == width_axis and spec.get("worn_width_m"):
                w = float(spec["worn_width_m"])
                p["offsets_m"][ax] = (-0.5 * w, 0.5 * w)
                p["profile"][ax] = "box"
                p["source"][ax] = f"the reference's worn width {1e3 * w:.4g} mm"
            elif hz is not None:
                p["offsets_m"][ax] = (-hz[i], hz[i])
                p["profile"][ax] = "hertz"
                p["source"][ax] = (f"Hertz semi-axis {1e3 * hz[i]:.3g} mm at the mean load "
                                   f"{r['mean_load_n']:.4g} N")
            else:
                p["offsets_m"][ax] = (-0.5 * foot[ax], 0.5 * foot[ax])
                p["profile"][ax] = "box"
                p["source"][ax] = (f"the footprint's side {1e3 * foot[ax]:.4g} mm (no Hertz "
                                   "contact, no reference width)")
        out.append(p)
    return out


def deposit_patches(u_m, v_m, patches: list[dict], paths_uv: dict, weights: dict,
                    volumes_m3: dict) -> tuple[np.ndarray, float]:
    """(nu, nv) depth (m) of the contacts' wear deposited where each contact point was: every
    sample i of contact c puts volumes_m3[c] x weights[c][i] / sum(weights[c]) (Archard per
    sample, dV = K / (3 H) L |v_slip| dt, scaled to the contact's exact volume) over the
    contact's patch (``contact_patches``) around its point paths_uv[c][i], integrated exactly
    over the cells.  Returns the depth and the volume that fell beyond the grid (m^3)."""
    u, v = np.asarray(u_m, float), np.asarray(v_m, float)
    du = float(u[1] - u[0]) if u.size > 1 else 1.0
    dv = float(v[1] - v[0]) if v.size > 1 else 1.0
    depth = np.zeros((u.size, v.size))
    lost = 0.0
    q = 1e-3 * min(du, dv)  # points closer than 1e-3 of a cell deposit as one
    for p in patches:
        c = p["contact"]
        vol = float(volumes_m3.get(c, 0.0))
        w = np.clip(np.asarray(weights[c], float), 0.0, None)
        if vol <= 0 or w.sum() <= 0:
            continue
        uv = np.asarray(paths_uv[c], float).reshape(-1, 2)
        key, inv = np.unique(np.round(uv / q).astype(np.int64), axis=0, return_inverse=True)
        wk = np.bincount(inv.ravel(), weights=w, minlength=len(key)) / w.sum()
        (ulo, uhi), (vlo, vhi) = p["offsets_m"]["u"], p["offsets_m"]["v"]
        for (ku, kv), share in zip(key, wk, strict=True):
            pu, pv = ku * q, kv * q
            wu = axis_weights(u, pu + ulo, pu + uhi, p["profile"]["u"])
            wv = axis_weights(v, pv + vlo, pv + vhi, p["profile"]["v"])
            dvol = vol * share
            depth += dvol * np.outer(wu, wv) / (du * dv)
            lost += dvol * (1.0 - wu.sum() * wv.sum())
    return depth, max(lost, 0.0)


# --------------------------------------------------------------------------- motion


def principal_direction(pts: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Unit (2,) direction of the largest spread of (n, 2) points or vectors about their mean
    (u for no spread), sign fixed so its largest component is positive."""
    p = np.asarray(pts, float)
    if len(p) < 2:
        return np.array([1.0, 0.0])
    w = np.ones(len(p)) if weights is None else np.clip(np.asarray(weights, float), 0, None)
    if w.sum() <= 0:
        w = np.ones(len(p))
    c = p - (p * w[:, None]).sum(0) / w.sum()
    cov = (c * w[:, None]).T @ c / w.sum()
    if not np.isfinite(cov).all() or np.trace(cov) <= 0:
        return np.array([1.0, 0.0])
    vals, vecs = np.linalg.eigh(cov)
    d = vecs[:, -1]
    return d if d[np.argmax(np.abs(d))] >= 0 else -d


def stroke_along(pts: np.ndarray, direction: np.ndarray) -> float:
    """Peak-to-peak extent of (n, 2) points along ``direction``."""
    p = np.asarray(pts, float)
    if len(p) < 2:
        return 0.0
    s = p @ np.asarray(direction, float)
    return float(s.max() - s.min())


def slip_stroke(t_s: np.ndarray, v_uv: np.ndarray, direction: np.ndarray) -> float:
    """Peak-to-peak relative displacement along ``direction`` over the window: the integral of
    the (n, 2) rubbing or slip velocity (its mean, a steady drift, removed)."""
    t = np.asarray(t_s, float)
    if len(t) < 2:
        return 0.0
    s = np.asarray(v_uv, float) @ np.asarray(direction, float)
    s = s - s.mean()
    x = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:] + s[:-1]) * np.diff(t))])
    return float(x.max() - x.min())


def direction_name(d_uv, u_name: str, v_name: str) -> str:
    """'along u_name', 'along v_name' or 'NN deg from u_name towards v_name'."""
    ang = math.degrees(math.atan2(d_uv[1], d_uv[0])) % 180.0
    if ang < 10 or ang > 170:
        return f"along {u_name}"
    if abs(ang - 90) < 10:
        return f"along {v_name}"
    return f"{ang:.0f} deg from {u_name} towards {v_name}"


# --------------------------------------------------------------------------- building the maps

AXIS_NAMES = {  # (u, v) of each part's map
    "crown": ("around the ring", "axial"),
    "nozzle": ("around the nozzle tip", "axial"),
    "floating_seal": ("along the seal edge", "across the edge"),
    "liner_stop": ("around the liner", "radial"),
}



def _fmt(x, unit="mm", nd=3):
    return "-" if x is None else f"{x:.{nd}g} {unit}"


def build_part_maps(design, rows: list[dict], jout: dict, maps: dict, samples: dict,
                    t_s: np.ndarray, service_h: float, warnings: list[str]) -> None:
    """Replace the depth of each map that shows a junction of a part in
    ``design.meta["wear_parts"]`` by the part's worn surface and add ``part`` to it (in place).

    ``rows``: the contact rows (``map`` key set), ``jout``: the junctions, ``maps``: the maps
    of ``combviz.wear.analysis``, ``samples``: per contact the sampled window (``map_points``,
    ``rub_uv``, ``slip_uv``, ``load``, ``surf``)."""
    parts = (design.meta or {}).get("wear_parts") or {}
    if not parts:
        return
    by_junction: dict[str, list[dict]] = {}
    for r in rows:
        by_junction.setdefault(r["junction"], []).append(r)
    for jn, subs in by_junction.items():
        j = jout[jn]
        cname = j["component"]
        spec = parts.get(cname)
        mapped = [r for r in subs if r.get("map")]
        if spec is None or not mapped:
            continue
        keys = sorted({r["map"] for r in mapped})
        if len(keys) != 1:
            warnings.append(f"junction {jn}: its contacts map to {keys}: not drawn as one part")
            continue
        key = keys[0]
        m = maps[key]
        if m.get("part") is not None:  # a surface shared by several junctions: leave it
            warnings.append(f"map {key}: shared by junctions {m['part']['junction']} and {jn}: "
                            "drawn as deposits")
            continue
        comp = design.components[cname]
        surf = Surface(design.contacts[m["defined_by"]].wear.map)
        part = _part(design, spec, comp, cname, jn, j, mapped, samples, surf, m, t_s, service_h)
        # the junction's wearing contacts without a map (a stop's rebound and lateral faces):
        # only their volume is known
        part["volume_only"] = {r["contact"]: max(float(r["wear_volume_mm3"]), 0.0) * 1e-9
                               for r in subs if not r.get("map")}
        # the generic deposits' notes on this map no longer apply: the part's map replaces them
        warnings[:] = [w for w in warnings if f"falls outside map '{key}'" not in w]
        m["depth_m"] = part.pop("_depth")
        # worn through: the map clips at the part (its thickness or travel); the errors below
        # name the part it reached
        size = part_limit_m(part)
        part["raw_peak_depth_m"] = float(m["depth_m"].max())
        if size is not None:
            part["part_size_m"] = size if part.get("part_size_m") is None else part["part_size_m"]
            part["worn_through"] = bool(part["raw_peak_depth_m"] >= size)
            if part["kind"] == "footprint":  # the map's peak is local; the table's is V / A
                part["locally_through"] = part["worn_through"]
                part["worn_through"] = bool(part["uniform_depth_m"] >= size)
                part["volume_beyond_part_m3"] = max(
                    part["deposited_volume_m3"]
                    - float(np.minimum(m["depth_m"], size).sum() * m["size_m"][0]
                            / m["cells"][0] * m["size_m"][1] / m["cells"][1]), 0.0)
            m["depth_m"] = np.minimum(m["depth_m"], size)
            for k in ("table_depth_m", "uniform_depth_m", "cut_depth_m"):
                if part.get(k) is not None:
                    part[k] = min(part[k], size)
            if part["worn_through"]:
                h = j.get("worn_through_at_h") or j.get("hours_to_wear_through")
                part["worn_through_text"] = ("worn through at " + (f"{h:,.0f} h" if h is not None
                                             and math.isfinite(h) else "-"))
        du = m["size_m"][0] / m["cells"][0]
        dv = m["size_m"][1] / m["cells"][1]
        m["volume_m3"] = float(m["depth_m"].sum() * du * dv)
        m["max_depth_m"] = float(m["depth_m"].max())
        m["worn_volume_m3"] = part["volume_m3"]
        m["volume_outside_m3"] = max(part["volume_m3"] - m["volume_m3"], 0.0)
        part["peak_depth_m"] = m["max_depth_m"]
        if part["kind"] == "crown":
            for r in mapped:  # the replay's patch: the land's radius
                m["patch_radius_m"][r["contact"]] = max(part["land_radius_m"], 1e-6)
                m["patch_radius_source"][r["contact"]] = "the crown's flat land (partmaps)"
        part["errors"] = _errors(key, part, comp)
        for e in part["errors"]:
            warnings.append("error: " + e)
        if m["volume_outside_m3"] > 1e-3 * max(part["volume_m3"], 1e-30):
            warnings.append(f"map {key}: {m['volume_outside_m3'] / part['volume_m3']:.1%} of the "
                            "worn volume lies beyond the part (the scar is wider than the part: "
                            "the depth model counts material that is not there)")
        m["part"] = part


def _part(design, spec, comp, cname, jn, j, mapped, samples, surf, m, t_s, service_h) -> dict:
    u, v = np.asarray(m["u_m"], float), np.asarray(m["v_m"], float)
    volume = float(j["wear_volume_mm3"]) * 1e-9
    table = None if j["wear_depth_mm"] is None else float(j["wear_depth_mm"]) * 1e-3
    # the contact carrying the most wear orients the path and the rubbing
    lead = max(mapped, key=lambda r: r["wear_volume_mm3"])
    s = samples[lead["contact"]]
    path = surf.uv(s["map_points"])
    wl = np.clip(np.asarray(s["load"], float), 0, None)
    centres = np.array([[r["position_u_m"], r["position_v_m"]] for r in mapped])
    vols = np.array([max(r["wear_volume_mm3"], 0.0) for r in mapped])
    centre = (centres * vols[:, None]).sum(0) / vols.sum() if vols.sum() > 0 else centres.mean(0)
    path_dir = principal_direction(path, wl)
    stroke = stroke_along(path, path_dir)
    rub_dir = principal_direction(s["rub_uv"], wl)
    rub = slip_stroke(t_s, s["rub_uv"], rub_dir)
    slip = slip_stroke(t_s, s["slip_uv"], rub_dir)
    slip_uv = np.asarray(s["slip_uv"], float).reshape(-1, 2)
    rub_uv = np.asarray(s["rub_uv"], float).reshape(-1, 2)
    slip_dir = principal_direction(slip_uv, wl)
    names = AXIS_NAMES["crown"] if spec["kind"] == "crown" else AXIS_NAMES.get(
        cname, ("u", "v"))
    out = {
        "kind": spec["kind"], "component": cname, "junction": jn,
        "contacts": [r["contact"] for r in mapped],
        "u_name": names[0], "v_name": names[1],
        "volume_m3": volume, "service_hours": service_h,
        "table_depth_m": table,
        "limit_m": comp.limit_m,
        "centre_uv_m": [float(centre[0]), float(centre[1])],
        "contact_uv_m": centres.tolist(),
        "path_direction_uv": path_dir.tolist(), "path_stroke_m": stroke,
        "rubbing_direction_uv": rub_dir.tolist(),
        "rubbing": direction_name(rub_dir, *names),
        "rubbing_stroke_m": rub,
        "slip_stroke_m": slip,
        # the lead contact's own sliding over the window: the scar's direction and speed
        "slip_direction_uv": slip_dir.tolist(),
        "rms_slip_m_s": float(np.sqrt(np.mean(np.sum(slip_uv**2, axis=1)))) if len(slip_uv)
        else 0.0,
        "rms_rubbing_m_s": float(np.sqrt(np.mean(np.sum(rub_uv**2, axis=1)))) if len(rub_uv)
        else 0.0,
        "mean_load_n": float(j["mean_load_n"]),
        # the map's time resolution: the recorded samples of the window (run.sample_rate_hz),
        # their wear scaled to the engine's every-step volume
        "samples": int(len(t_s)),
        "sample_interval_s": float(np.median(np.diff(t_s))) if len(t_s) > 1 else None,
        "mean_rubbing_velocity_m_s": j["mean_rubbing_velocity_m_s"],
    }
    if spec["kind"] == "crown":
        out.update(_crown(spec, comp, u, v, out, volume, table))
    else:
        out.update(_footprint(spec, comp, u, v, out, volume, table, design=design,
                              mapped=mapped, samples=samples, surf=surf))
    return out


def _crown(spec, comp, u, v, p, volume, table) -> dict:
    radius = float(comp.crown_radius_m)
    stroke, d = p["path_stroke_m"], np.asarray(p["path_direction_uv"])
    h = swept_cap_height(volume, radius, stroke)
    part = spec.get("thickness_m")
    through = bool(part) and h >= part
    if through:
        h = float(part)  # the scar cannot be deeper than the finger: it is through it
    rho = land_radius(h, radius)
    depth = render_part(spec, comp, u, v, centre=p["centre_uv_m"], direction=d,
                        stroke_m=stroke, volume_m3=volume)
    width = float(spec["width_m"])
    u_extent = 2 * rho + stroke * abs(float(d[0]))
    v_extent = 2 * rho + stroke * abs(float(d[1]))
    # scar edges against the finger's edges (|u| = w / 2 about the finger's centre line, u = 0)
    cu = p["centre_uv_m"][0]
    reach_lo = cu - 0.5 * u_extent <= -0.5 * width
    reach_hi = cu + 0.5 * u_extent >= 0.5 * width
    if through:
        shows = (f"{p['junction']}: the crown (R {_fmt(to_mm(radius))}) cut by the TP bore through "
                 f"the finger's {_fmt(to_mm(h), nd=4)} part (worn through: its worn volume, "
                 f"{1e9 * volume:.4g} mm³ after {p['service_hours']:,.0f} h, exceeds the cap a "
                 "scar that deep holds)")
    else:
        shows = (f"{p['junction']}: the crown (R {_fmt(to_mm(radius))}) cut flat by the TP bore "
                 f"to {_fmt(to_mm(h), nd=4)}: the cap holding the finger's worn volume "
                 f"({1e9 * volume:.4g} mm³ after {p['service_hours']:,.0f} h)")
    if through:
        pass
    elif stroke > 1e-3 * max(rho, 1e-12):
        shows += (f", swept {_fmt(to_mm(stroke))} along the contact's path "
                  f"(the table's cap height, unswept: {_fmt(to_mm(table), nd=4)})")
    else:
        shows += " = the table's depth"
    return {
        "_depth": depth,
        "crown_radius_m": radius, "crown_height_m": spec["crown_height_m"],
        "cut_depth_m": h, "land_radius_m": rho,
        "scar_length_m": 2 * rho + stroke, "scar_width_m": 2 * rho,
        "scar_u_extent_m": u_extent, "scar_v_extent_m": v_extent,
        "finger_width_m": width, "finger_length_m": spec["length_m"],
        "pitch_m": spec["pitch_m"], "slot_m": spec["slot_m"],
        "thickness_m": spec.get("thickness_m"),
        "angle_deg": (spec.get("angles_deg") or {}).get(p["junction"]),
        "bore_radius_m": spec.get("bore_radius_m"),
        "limit_criterion": ("wear diamond patterns must not touch: the scar reaches the finger's "
                            f"edges (spans its width w = {_fmt(to_mm(width), nd=4)}; at the cap "
                            f"depth {_fmt(to_mm(comp.limit_m), nd=4)})"),
        "limit_reached": bool(reach_lo or reach_hi),
        "edges_reached": {"low_u": bool(reach_lo), "high_u": bool(reach_hi)},
        "scar_share_of_width": u_extent / width,
        "shows": shows,
    }


def _footprint(spec, comp, u, v, p, volume, table, *, design=None, mapped=(), samples=None,
               surf=None) -> dict:
    """A footprint part's map: each mapped contact's wear deposited where its contact point
    was over the window (``deposit_patches``), on its patch (``contact_patches``).  The table
    keeps the study's reading, V / A over the footprint (``uniform_depth_m``); the map's peak is
    a local depth."""
    fu, fv = float(spec["footprint_u_m"]), float(spec["footprint_v_m"])
    area = float(comp.footprint_area_m2) if comp.footprint_area_m2 else fu * fv
    if abs(fu * fv / area - 1.0) > 1e-6:  # keep the table's area: the side across u follows
        fv = area / fu
    spec = {**spec, "footprint_u_m": fu, "footprint_v_m": fv}
    depth_m = volume / area
    part_size = comp.part_size_m if comp.part_size_m is not None else spec.get("part_size_m")
    land = np.array([[r["position_u_m"], r["position_v_m"]] for r in mapped]).mean(0)
    patches = contact_patches(design, spec, list(mapped), samples, surf, land)
    paths, weights, vols = {}, {}, {}
    for r in mapped:
        s = samples[r["contact"]]
        paths[r["contact"]] = surf.uv(s["map_points"])
        w = np.clip(np.asarray(s["rate_s"], float), 0.0, None)
        if w.sum() <= 0:  # no sampled wear: spread by load (the generic maps' rule)
            w = np.clip(np.asarray(s["load"], float), 0.0, None)
        weights[r["contact"]] = w
        vols[r["contact"]] = max(float(r["wear_volume_mm3"]), 0.0) * 1e-9
    depth, lost = deposit_patches(u, v, patches, paths, weights, vols)
    mapped_vol = sum(vols.values())
    cell = (float(u[1] - u[0]) if u.size > 1 else 1.0) * (float(v[1] - v[0]) if v.size > 1
                                                          else 1.0)
    local = float(depth.max()) if depth.size else 0.0
    # never a depth beyond the part (issue 21): locally through it, the peak is the part
    through = part_size is not None and local >= part_size
    if through:
        local = float(part_size)
    head = (f"{p['junction']}: the worn volume ({1e9 * volume:.4g} mm³ after "
            f"{p['service_hours']:,.0f} h)")
    if mapped_vol <= 0:
        shows = (head + ": no Archard wear on this face (it never slid in the steady window); "
                 "nothing to map")
    else:
        peak = (f"locally worn through the {_fmt(to_mm(part_size), nd=4)} part (drawn clipped)"
                if through else f"local peak {_fmt(to_mm(local), nd=4)}")
        shows = (head + " deposited where the contact was over the steady window (path x "
                 f"load x slip, {len(mapped)} contact{'s' * (len(mapped) != 1)}); {peak}, "
                 "not the table's depth (the study's reading, V / A "
                 f"over the {_fmt(to_mm(fu), nd=4)} × {_fmt(to_mm(fv), nd=4)} footprint: "
                 f"{_fmt(to_mm(min(depth_m, part_size) if part_size else depth_m), nd=4)})")
    return {
        "_depth": depth, "footprint_m": [fu, fv], "footprint_area_m2": area,
        "uniform_depth_m": depth_m, "part_size_m": part_size,
        "map_kind": "deposit",
        "local_peak_depth_m": local,
        "deposited_volume_m3": float(depth.sum() * cell),
        "mapped_volume_m3": mapped_vol,
        "volume_off_grid_m3": lost,
        "patches": [{"contact": q["contact"],
                     "offsets_m": {ax: list(q["offsets_m"][ax]) for ax in AXES},
                     "profile": q["profile"], "source": q["source"],
                     "volume_m3": vols[q["contact"]]} for q in patches],
        "face_u_m": spec.get("face_u_m"), "footprint_what": spec.get("what", ""),
        "part_what": spec.get("part_what") or ("the part's thickness (part_size_m)"
                                               if comp.part_size_m is not None else None),
        "limit_criterion": (f"depth over the footprint (the table's reading) reaches "
                            f"{_fmt(to_mm(comp.limit_m), nd=4)}" if comp.limit_m else "no limit"),
        "limit_reached": bool(comp.limit_m is not None and depth_m >= comp.limit_m),
        "shows": shows,
    }


def part_limit_m(part: dict) -> float | None:
    """The depth at which the part a map shows is gone: the least of its part size
    (``part_size_m``), a finger's thickness and a crown's height above the liner; None when the
    part gives none."""
    sizes = [part.get("part_size_m")]
    if part["kind"] == "crown":
        sizes += [part.get("thickness_m"), part.get("crown_height_m")]
    sizes = [float(x) for x in sizes if x]
    return min(sizes) if sizes else None


def spec_limit_m(spec: dict, comp) -> float | None:
    """:func:`part_limit_m` of a part described by ``meta["wear_parts"]`` (``spec``) and its
    component (whose ``part_size_m`` comes first): the depth at which the part is gone."""
    size = getattr(comp, "part_size_m", None)
    return part_limit_m({**spec, "part_size_m": size if size is not None
                         else spec.get("part_size_m")})


def _errors(key: str, part: dict, comp) -> list[str]:
    """A (raw, before the clip) peak reaching the part: its thickness, a crown's height above
    the liner.  The map is clipped there: the part is worn through."""
    out = []
    peak = part.get("raw_peak_depth_m", part["peak_depth_m"])
    if part["kind"] == "footprint":  # the table's reading decides; the local peak is a note
        peak = part["uniform_depth_m"]
    sizes = []
    if part.get("part_size_m") is not None:  # the component's part_size_m, else the part's own
        sizes.append((part["part_size_m"], part.get("part_what") or "the part's thickness"))
    if part["kind"] == "crown":
        if part.get("thickness_m"):
            sizes.append((part["thickness_m"], "the finger's thickness"))
        sizes.append((part["crown_height_m"], "the crown's height above the liner"))
    for size, what in sizes:
        if peak >= size:
            out.append(f"wear map {key}: worn through {what} ({1e3 * size:.3g} mm): "
                       + (part.get("worn_through_text") or "worn through")
                       + "; the map is clipped at the part")
            break
    return out


def render_part(spec: dict, comp, u_m, v_m, *, centre, direction, stroke_m: float,
                volume_m3: float) -> np.ndarray:
    """(nu, nv) depth of a part's map holding ``volume_m3``: a crown cut to the swept cap's
    depth, or the footprint at V / A (as :func:`build_part_maps`; the replay's frames use it
    with the volume worn so far)."""
    u, v = np.asarray(u_m, float), np.asarray(v_m, float)
    if spec["kind"] == "crown":
        radius = float(comp.crown_radius_m)
        h = swept_cap_height(volume_m3, radius, stroke_m)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        d = crown_depth(uu, vv, centre=centre, direction=direction, stroke_m=stroke_m,
                        cut_m=h, radius_m=radius)
        # no finger in the slots beside it (|u| > w / 2) nor beyond its ends: nothing to wear
        d[np.abs(u) > 0.5 * float(spec["width_m"]) + 1e-12, :] = 0.0
        d[:, np.abs(v) > 0.5 * float(spec["length_m"]) + 1e-12] = 0.0
        return d
    fu, fv = float(spec["footprint_u_m"]), float(spec["footprint_v_m"])
    area = float(comp.footprint_area_m2) if comp.footprint_area_m2 else fu * fv
    if abs(fu * fv / area - 1.0) > 1e-6:
        fv = area / fu
    return footprint_depth(u, v, centre=centre, size_m=(fu, fv), depth_m=volume_m3 / area)
