"""The life readings of a wear analysis: the exact wear rate of a contact, the worst junction
of a set, a component's depth and hours to its limit under a depth basis, its status against
its part, and the inspection interval with what sets it.

Pure functions of the analysis's per-junction and per-component figures (``combviz.wear.
analysis`` builds those), kept apart so that they are tested, and mutation-tested, on figures
built by hand (``tests/test_life_readings.py``)."""

from __future__ import annotations

import math

import numpy as np

from combviz.laws import wear as wear_laws
from combviz.wear import geometry as geo


def to_mm(x):
    """Metres to millimetres, None kept."""
    return None if x is None else x * 1e3


def exact_rate(law: str, params: dict, mean_lv: float, mean_ls: float) -> float | None:
    """Rate from the exact every-step window means, for built-in laws linear in L*V: the law's
    own function (one code path per formula) with a unit load and the mean products as speeds,
    K <L V> / (3 H) for Archard.  None for an orthotropic Archard law (K depends on direction)."""
    if law not in ("archard", "abrasive", "friction_energy"):
        return None
    if law == "archard" and params.get("k_v") is not None and params["k_v"] != params["k"]:
        return None
    fn = {"archard": wear_laws.archard, "abrasive": wear_laws.abrasive,
          "friction_energy": wear_laws.friction_energy}[law]
    one = np.ones(1)
    return float(fn(one, np.array([mean_lv]), np.array([mean_ls]), params)[0])



DEPTH_BASES = ("component", "worst_junction")


def worst_junction(js: dict[str, dict]) -> str:
    """The junction first to its limit, else the deepest, else the fastest wearing."""
    hrs = [(j["hours_to_limit"], n) for n, j in js.items() if j["hours_to_limit"] is not None]
    if hrs:
        return min(hrs)[1]
    depths = [(j["wear_depth_mm"], n) for n, j in js.items() if j["wear_depth_mm"] is not None]
    if depths:
        return max(depths)[1]
    return max((j["wear_rate_mm3_per_h"], n) for n, j in js.items())[1]


def reading(basis: str, comp, mean_volume_m3: float, mean_rate_m3_h: float, worst: dict,
            service_h: float | None = None) -> dict:
    """Depth (mm) at the service hours and hours to the limit of a set of junctions of one
    component under ``basis``.

    "component" (the study's reading), for a component with a footprint: the junctions'
    total worn volume over their total footprint (n x the per-junction area), i.e. the mean
    junction volume (``mean_volume_m3``, rate ``mean_rate_m3_h``) over one junction's
    footprint: depth = K <L V> t / (3 H A) with <L V> the junctions' mean.  "worst_junction":
    the worst junction's own depth and hours.  A crowned component keeps its per-junction
    criterion under both ("per_junction"), as does anything without a footprint.

    Worn through (a part with ``part_size_m``): the depths are clipped at the part
    (:func:`clip_depth`), ``worn_through`` says whether the applied depth reached it and
    ``hours_to_wear_through`` when it does (rate-based: the mean junction's rate under
    "component", the worst junction's own under the others)."""
    mean_ok = comp is not None and comp.footprint_area_m2 is not None
    mean = (through_reading(comp, to_mm(geo.depth_from_volume(mean_volume_m3, comp)),
                            mean_rate_m3_h, service_h) if mean_ok else None)
    mean_depth = mean["depth_mm"] if mean else None
    mean_hours = geo.hours_to_limit(mean_rate_m3_h, comp) if mean_ok else None
    out = {"mean_depth_mm": mean_depth, "mean_hours": mean_hours}
    if basis == "component" and mean_ok:
        return {**out, "applied": "component", "depth_mm": mean_depth, "hours": mean_hours,
                "worn_through": mean["worn_through"],
                "worn_through_at_h": mean["worn_through_at_h"],
                "hours_to_wear_through": mean["hours_to_wear_through"]}
    crowned = comp is not None and comp.crown_radius_m is not None
    applied = "per_junction" if crowned and basis == "component" else "worst_junction"
    part_mm = to_mm(comp.part_size_m) if comp is not None and comp.part_size_m is not None else None
    return {**out, "applied": applied, "depth_mm": clip_depth(worst["wear_depth_mm"], part_mm),
            "hours": worst["hours_to_limit"],
            "worn_through": worst.get("worn_through"),
            "worn_through_at_h": worst.get("worn_through_at_h"),
            "hours_to_wear_through": worst.get("hours_to_wear_through")}


def part_status(name: str, c: dict, service_h: float) -> dict:
    """Whether the component's worst junction wears deeper than the part, and the warning for
    a component past its part or without a limit (None when neither)."""
    part, lim = c["part_size_mm"], c["limit_mm"]
    d, wj = c["worst_junction_wear_depth_mm"], c["worst_junction"]
    exceeds = worn_through(d, part) is True  # d is already clipped: reaching the part
    status = None
    h_thr = c.get("hours_to_wear_through")
    if exceeds and h_thr is None:  # the worst junction's own hour when the basis gives none
        h_thr = c.get("worst_junction_hours_to_wear_through")
    if exceeds and lim is None:
        status = (f"{name}: no limit — {through_text(h_thr)} (junction {wj}; part "
                  f"{part:.3g} mm, service {service_h:,.0f} h)")
    elif exceeds:
        h = c["hours_to_limit"]
        status = (f"{name}: {through_text(h_thr)} (junction {wj}, its {part:.3g} mm part; "
                  f"service {service_h:,.0f} h); its {lim:.3g} mm limit is reached at "
                  + (f"{h:,.0f} h" if h is not None and math.isfinite(h) else "-"))
    elif lim is None:
        dd = c["wear_depth_mm"]
        status = (f"{name}: no wear limit — depth "
                  + (f"{dd:.3g} mm" if dd is not None else "unknown")
                  + f" after {service_h:,.0f} h is not checked against a limit"
                  + ("" if part is not None else " or a part size"))
    if lim is not None and part is not None and lim > part:
        status = ((status + "; ") if status else f"{name}: ") + (
            f"its limit {lim:.3g} mm is deeper than the part ({part:.3g} mm)")
    return {"exceeds_part": exceeds if part is not None else None, "status": status}


def interval(basis: str, comps: dict[str, dict], jout: dict[str, dict]) -> dict:
    """The least hours to limit over the components under ``basis`` and what sets it."""
    cands = [
        (life_hours(c["by_basis"][basis]["hours_to_limit"],
                    c["by_basis"][basis].get("hours_to_wear_through")), n)
        for n, c in comps.items()
    ]
    cands = [(h, n) for h, n in cands if h is not None]
    if not cands:
        return {"hours": None, "set_by": None}
    h, cname = min(cands)
    c = comps[cname]
    r = c["by_basis"][basis]
    jn = c["worst_junction"]
    j = jout[jn]
    h_lim, h_thr = r["hours_to_limit"], r.get("hours_to_wear_through")
    by_through = h_thr is not None and (h_lim is None or h_thr < h_lim)
    if by_through:
        text = (f"component '{cname}' (worst junction '{jn}', group '{j['group']}') wears "
                f"through its {c['part_size_mm']:.3g} mm part first: {through_text(h_thr)}")
    elif r["applied"] == "component":
        text = (f"component '{cname}' (its {len(c['junctions'])} junctions' total worn volume over "
                f"their footprint; worst junction '{jn}', group '{j['group']}') reaches its "
                f"{c['limit_mm']:.3g} mm limit first")
    else:
        text = (f"junction '{jn}' (group '{j['group']}', component '{cname}') reaches its "
                f"{c['limit_mm']:.3g} mm limit first")
    if r.get("worn_through") and not by_through:
        text += f"; the part is {through_text(h_thr)}"
    return {"hours": h, "set_by": {
        "set_by": "worn_through" if by_through else "limit",
        "worn_through": bool(r.get("worn_through")),
        "worn_through_at_h": r.get("worn_through_at_h"),
        "hours_to_wear_through": h_thr,
        "part_size_mm": c.get("part_size_mm"),
        "basis": basis,
        "applied": r["applied"],
        "component": cname,
        "group": j["group"],
        "junction": jn,
        "junctions": c["junctions"] if r["applied"] == "component" else [jn],
        "contacts": j["contacts"],
        "limit_mm": c["limit_mm"],
        "wear_depth_mm_at_service_hours": r["wear_depth_mm"],
        "text": text,
    }}


# --------------------------------------------------------------------------- worn through


def worn_through(depth_mm: float | None, part_mm: float | None) -> bool | None:
    """Whether a depth has reached its part's thickness or travel: depth >= part (reaching the
    part ends it: a stop block worn to its full 25 mm no longer stops).  None without a part
    size or a depth."""
    if depth_mm is None or part_mm is None:
        return None
    return bool(depth_mm >= part_mm)


def clip_depth(depth_mm: float | None, part_mm: float | None) -> float | None:
    """The depth as it can be read on the part: min(depth, part).  A part worn through has no
    material left past its thickness, so no output shows a deeper figure."""
    if depth_mm is None or part_mm is None:
        return depth_mm
    return min(depth_mm, part_mm)


def hours_to_wear_through(rate_m3_per_h: float | None, component,
                          volume_per_rate: float = 1.0) -> float | None:
    """Hours of running at the constant volume rate ``rate_m3_per_h`` until the component's
    depth reaches its part size (``part_size_m``): t = V(part) / rate, with V(part) the volume
    at that depth (footprint A part; crown pi h^2 (R - h/3)) -- the same depth model as the
    limit (``geometry.hours_to_limit``).  None without a part size or a depth model; inf when
    nothing wears."""
    if component is None or getattr(component, "part_size_m", None) is None or rate_m3_per_h is None:
        return None
    v_part = geo.volume_for_depth(component.part_size_m, component)
    if v_part is None:
        return None
    if rate_m3_per_h <= 0:
        return math.inf
    return v_part / rate_m3_per_h


def life_hours(hours_to_limit_h: float | None, hours_through_h: float | None) -> float | None:
    """A part's life: the earlier of reaching its limit and wearing through, min over the two
    that are known; None when neither is."""
    hs = [h for h in (hours_to_limit_h, hours_through_h) if h is not None]
    return min(hs) if hs else None


def through_reading(comp, depth_mm: float | None, rate_m3_per_h: float | None,
                    service_h: float) -> dict:
    """The worn-through reading of one depth of ``comp`` (its raw depth at the service hours and
    its volume rate): the depth clipped at the part, whether it is worn through at the service
    hours, and the hour it wears through (rate-based, at the part size)."""
    part_mm = to_mm(comp.part_size_m) if comp is not None and comp.part_size_m is not None else None
    h = hours_to_wear_through(rate_m3_per_h, comp)
    wt = worn_through(depth_mm, part_mm)
    return {"depth_mm": clip_depth(depth_mm, part_mm), "worn_through": wt,
            "worn_through_at_h": h if wt else None, "hours_to_wear_through": h,
            "part_size_mm": part_mm}


def through_text(hours: float | None) -> str:
    """The words every output shows for a part worn through."""
    return "worn through at " + (f"{hours:,.0f} h" if hours is not None and math.isfinite(hours)
                                 else "-")


class DepthBeyondPart(AssertionError):
    """An output carries a depth deeper than its part: a bug in the clipping."""


_DEPTH_KEYS_MM = ("wear_depth_mm", "max_wear_depth_mm", "mean_wear_depth_mm",
                  "component_wear_depth_mm", "worst_junction_wear_depth_mm",
                  "junction_wear_depth_mm", "wear_depth_mm_at_service_hours")


def check_depths(summary: dict) -> None:
    """The sanity check: raise :class:`DepthBeyondPart` when any depth in a wear summary
    (contacts, junctions, groups, components and their ``by_basis``, the intervals' set_by, the
    maps' peaks) exceeds its part's size.  Compared with a relative slack of 1e-9 so that the
    clipped value itself (= part) passes."""
    comps = summary.get("components") or {}

    def part_of(cname) -> float | None:
        c = comps.get(cname) if cname else None
        return number_or_none(c.get("part_size_mm")) if c else None

    def check(where: str, d: dict, part_mm: float | None) -> None:
        if part_mm is None:
            return
        for k in _DEPTH_KEYS_MM:
            v = number_or_none(d.get(k))
            if v is not None and v > part_mm * (1 + 1e-9):
                raise DepthBeyondPart(f"{where}.{k} = {v:.6g} mm is deeper than its part "
                                      f"({part_mm:.6g} mm)")

    for n, c in comps.items():
        p = part_of(n)
        check(f"components.{n}", c, p)
        for b, r in (c.get("by_basis") or {}).items():
            check(f"components.{n}.by_basis.{b}", r, p)
    for n, j in (summary.get("junctions") or {}).items():
        check(f"junctions.{n}", j, part_of(j.get("component")))
    for g, r in (summary.get("groups") or {}).items():
        cs = r.get("components") or []
        ps = [p for p in (part_of(c) for c in cs) if p is not None]
        check(f"groups.{g}", r, max(ps) if ps and len(ps) == len(cs) else None)
    cts = summary.get("contacts") or []  # a list of rows, or summary.json's {name: row}
    for n, r in (cts.items() if isinstance(cts, dict) else ((r.get("contact"), r) for r in cts)):
        check(f"contacts.{n}", r, part_of(r.get("component")))
    for b, iv in (summary.get("inspection_intervals") or {}).items():
        sb = (iv or {}).get("set_by") or {}
        check(f"inspection_intervals.{b}.set_by", sb, part_of(sb.get("component")))
    for k, m in (summary.get("wear_maps") or {}).items():
        ps = [x for x in ((m.get("part") or {}).get("part_size_m"), m.get("part_size_m"))
              if x is not None]
        p = min(ps) if ps else None
        peak = number_or_none(m.get("max_depth_m"))
        if p is not None and peak is not None and peak > p * (1 + 1e-9):
            raise DepthBeyondPart(f"wear_maps.{k}.max_depth_m = {peak:.6g} m is deeper than its "
                                  f"part ({p:.6g} m)")


def number_or_none(x) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else None
