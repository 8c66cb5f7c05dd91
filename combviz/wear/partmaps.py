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
        "mean_rubbing_velocity_m_s": j["mean_rubbing_velocity_m_s"],
    }
    if spec["kind"] == "crown":
        out.update(_crown(spec, comp, u, v, out, volume, table))
    else:
        out.update(_footprint(spec, comp, u, v, out, volume, table))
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


def _footprint(spec, comp, u, v, p, volume, table) -> dict:
    fu, fv = float(spec["footprint_u_m"]), float(spec["footprint_v_m"])
    area = float(comp.footprint_area_m2) if comp.footprint_area_m2 else fu * fv
    if abs(fu * fv / area - 1.0) > 1e-6:  # keep the table's area: the side across u follows
        fv = area / fu
    depth_m = volume / area
    depth = render_part(spec, comp, u, v, centre=p["centre_uv_m"],
                        direction=p["path_direction_uv"], stroke_m=p["path_stroke_m"],
                        volume_m3=volume)
    part_size = comp.part_size_m if comp.part_size_m is not None else spec.get("part_size_m")
    shows = (f"{p['junction']}: the junction's worn volume ({1e9 * volume:.4g} mm³ after "
             f"{p['service_hours']:,.0f} h) over its footprint {_fmt(to_mm(fu), nd=4)} × "
             f"{_fmt(to_mm(fv), nd=4)}, uniform: ")
    if part_size is not None and depth_m >= part_size:  # never a depth beyond the part
        shows += (f"V / A reaches the part ({_fmt(to_mm(part_size), nd=4)}): worn through, "
                  "clipped at the part = the table's depth")
    else:
        shows += f"V / A = {_fmt(to_mm(depth_m), nd=4)} = the table's depth"
    return {
        "_depth": depth, "footprint_m": [fu, fv], "footprint_area_m2": area,
        "uniform_depth_m": depth_m, "part_size_m": part_size,
        "face_u_m": spec.get("face_u_m"), "footprint_what": spec.get("what", ""),
        "part_what": spec.get("part_what") or ("the part's thickness (part_size_m)"
                                               if comp.part_size_m is not None else None),
        "limit_criterion": (f"depth over the footprint reaches {_fmt(to_mm(comp.limit_m), nd=4)}"
                            if comp.limit_m else "no limit"),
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
