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


def reading(basis: str, comp, mean_volume_m3: float, mean_rate_m3_h: float, worst: dict) -> dict:
    """Depth (mm) at the service hours and hours to the limit of a set of junctions of one
    component under ``basis``.

    "component" (the study's reading), for a component with a footprint: the junctions'
    total worn volume over their total footprint (n x the per-junction area), i.e. the mean
    junction volume (``mean_volume_m3``, rate ``mean_rate_m3_h``) over one junction's
    footprint: depth = K <L V> t / (3 H A) with <L V> the junctions' mean.  "worst_junction":
    the worst junction's own depth and hours.  A crowned component keeps its per-junction
    criterion under both ("per_junction"), as does anything without a footprint."""
    mean_ok = comp is not None and comp.footprint_area_m2 is not None
    mean_depth = to_mm(geo.depth_from_volume(mean_volume_m3, comp)) if mean_ok else None
    mean_hours = geo.hours_to_limit(mean_rate_m3_h, comp) if mean_ok else None
    out = {"mean_depth_mm": mean_depth, "mean_hours": mean_hours}
    if basis == "component" and mean_ok:
        return {**out, "applied": "component", "depth_mm": mean_depth, "hours": mean_hours}
    crowned = comp is not None and comp.crown_radius_m is not None
    applied = "per_junction" if crowned and basis == "component" else "worst_junction"
    return {**out, "applied": applied, "depth_mm": worst["wear_depth_mm"],
            "hours": worst["hours_to_limit"]}


def part_status(name: str, c: dict, service_h: float) -> dict:
    """Whether the component's worst junction wears deeper than the part, and the warning for
    a component past its part or without a limit (None when neither)."""
    part, lim = c["part_size_mm"], c["limit_mm"]
    d, wj = c["worst_junction_wear_depth_mm"], c["worst_junction"]
    exceeds = part is not None and d is not None and d > part
    status = None
    if exceeds and lim is None:
        status = (f"{name}: no limit — depth exceeds the part: {d:.3g} mm (junction {wj}) after "
                  f"{service_h:,.0f} h, part {part:.3g} mm")
    elif exceeds:
        h = c["hours_to_limit"]
        status = (f"{name}: depth {d:.3g} mm (junction {wj}) after {service_h:,.0f} h exceeds "
                  f"the part ({part:.3g} mm): worn through; its {lim:.3g} mm limit is reached at "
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
        (c["by_basis"][basis]["hours_to_limit"], n)
        for n, c in comps.items()
        if c["by_basis"][basis]["hours_to_limit"] is not None
    ]
    if not cands:
        return {"hours": None, "set_by": None}
    h, cname = min(cands)
    c = comps[cname]
    r = c["by_basis"][basis]
    jn = c["worst_junction"]
    j = jout[jn]
    if r["applied"] == "component":
        text = (f"component '{cname}' (its {len(c['junctions'])} junctions' total worn volume over "
                f"their footprint; worst junction '{jn}', group '{j['group']}') reaches its "
                f"{c['limit_mm']:.3g} mm limit first")
    else:
        text = (f"junction '{jn}' (group '{j['group']}', component '{cname}') reaches its "
                f"{c['limit_mm']:.3g} mm limit first")
    return {"hours": h, "set_by": {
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
