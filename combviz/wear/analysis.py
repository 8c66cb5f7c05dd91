"""Wear of a run: per contact, per junction, per group and per component; wear maps; the
inspection interval.

``analyse(res)`` works on the contacts that carry a ``wear`` spec:

* **contact**: the wear law is applied to the sampled series of the steady window (load and
  the rubbing / slip velocities expressed in the wearing surface's (u, v) axes, i.e. rotated
  into the body frame of the map's body, or of the wearing side without a map) and averaged.
  For the built-in laws with an isotropic coefficient the rate is linear in the window mean of
  L*V (or L*V_slip), which the engine accumulates exactly at every step: that exact mean gives
  the reported rate (``rate_method = "exact"``), and the sampled estimate is reported beside it
  (``sampled_rate_rel_diff``).  Orthotropic Archard scales the exact isotropic rate by the
  sampled ratio K(theta)-weighted / isotropic; user laws use the sampled mean.  Without a
  map the surface's (u, v) axes are undefined and a law gets the velocity as (speed, 0).
  Volume = rate * service hours; depth from the contact's component (footprint: V / A;
  crown: spherical cap).
* **junction** (contacts sharing ``junction``; by default each contact alone): load = sum of
  the sub-contacts' mean loads, L*V = sum, V = L*V / L, rate and volume = sums, depth over the
  junction's component, hours to the component's limit (linear in hours over a footprint, as
  sqrt(hours) on a crown: computed from the volume at the limit), driver (combviz.wear.driver).
* **group** (contact ``group``; default the junction): means over its junctions of mean load,
  V, L*V and wear rate; the worst junction (first to its limit, else deepest) gives
  ``max_wear_depth_mm``, ``limit_mm``, ``worst_junction_hours_to_limit``; depth and hours to
  limit follow ``design.wear.depth_basis`` (below).
* **component** (``wear.component``): depth and hours to limit under the design's
  ``wear.depth_basis``: "component" (default; the study's reading: the junctions' total worn
  volume over the component's footprint, n_junctions x the per-junction ``footprint_area_m2``
  = the mean junction's K L V t / (3 H A)) or "worst_junction" (the deepest junction over its
  own footprint); both are reported (``by_basis``).  A crowned component (hula fingers)
  keeps its per-junction criterion.  ``part_size_m``: a depth beyond it is flagged; a
  component without a limit or past its part gets a ``status`` warning.
* **inspection interval**: the least hours-to-limit over the components under the selected
  basis, and which component / group / junction sets it; ``intervals`` holds both bases.
* **maps**: each wear map's depth from the sampled contact points (combviz.wear.maps.deposit);
  a map of a part the design describes (``meta["wear_parts"]``: the combustor's fingers,
  nozzle, stops and seals) is then drawn as the part (combviz.wear.partmaps: a crown cut flat,
  a footprint at the table's depth) and carries ``part`` (what it shows, the limit as it
  reads, the rubbing direction and stroke, errors such as a peak deeper than the part).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from combviz.errors import InputError
from combviz.figures import OPEN, is_open
from combviz.figures import combine_junctions as group_figures
from combviz.laws import registry
from combviz.laws import wear as wear_laws
from combviz.wear import driver as drv
from combviz.wear import fretting as fret
from combviz.wear import geometry as geo
from combviz.wear.hardness import DEFAULT_HARDNESS_PA, DEFAULT_HARDNESS_SOURCE, resolve_hardness
from combviz.wear.life import (
    DEPTH_BASES,
    exact_rate,
    check_depths,
    interval,
    life_hours,
    part_status,
    reading,
    through_reading,
    to_mm,
    worst_junction,
)
from combviz.wear.maps import deposit
from combviz.wear.partmaps import build_part_maps

if TYPE_CHECKING:
    from combviz.engine.sim import Results

M3_TO_MM3 = 1e9
DEFAULT_PATCH_RADIUS_M = 1e-3


@dataclass
class WearResult:
    """Wear of one run.  Units in the keys' names (mm, mm^3/h, h, N, m/s, W)."""

    contacts: list[dict] = field(default_factory=list)  # one row per wearing contact
    junctions: dict[str, dict] = field(default_factory=dict)
    groups: dict[str, dict] = field(default_factory=dict)
    components: dict[str, dict] = field(default_factory=dict)
    maps: dict[str, dict] = field(default_factory=dict)  # surface or contact -> map
    inspection_interval_h: float | None = None  # under depth_basis
    interval_set_by: dict | None = None
    depth_basis: str = "component"
    intervals: dict[str, dict] = field(default_factory=dict)  # basis -> {hours, set_by}
    wear_model: dict = field(default_factory=dict)
    excitation_hz: float | None = None
    service_hours: float = 0.0
    warnings: list[str] = field(default_factory=list)
    fingers: dict[str, dict] = field(default_factory=dict)  # crowned fingers: finger_table

    @property
    def empty(self) -> bool:
        return not self.contacts

    def contact(self, name: str) -> dict:
        for r in self.contacts:
            if r["contact"] == name:
                return r
        raise KeyError(name)

    def summary(self) -> dict:
        """The summary.json entries (without the map arrays)."""
        return {
            "inspection_interval_h": self.inspection_interval_h,
            "interval_set_by": self.interval_set_by,
            "depth_basis": self.depth_basis,
            "inspection_intervals": self.intervals,
            "groups": self.groups,
            "components": self.components,
            "junctions": self.junctions,
            "wear_model": self.wear_model,
            "wear_maps": {
                k: {kk: vv for kk, vv in m.items() if kk not in ("u_m", "v_m", "depth_m")}
                for k, m in self.maps.items()
            },
            "wear_warnings": self.warnings,
            "fingers": self.fingers,
        }


# --------------------------------------------------------------------------- helpers


def _quat_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions x, y, z, w -> (n, 3, 3) rotation matrices."""
    x, y, z, w = (q[:, i] for i in range(4))
    n = np.sqrt(x * x + y * y + z * z + w * w)
    n = np.where(n > 0, n, 1.0)
    x, y, z, w = x / n, y / n, z / n, w / n
    r = np.empty((len(q), 3, 3))
    r[:, 0, 0] = 1 - 2 * (y * y + z * z)
    r[:, 0, 1] = 2 * (x * y - z * w)
    r[:, 0, 2] = 2 * (x * z + y * w)
    r[:, 1, 0] = 2 * (x * y + z * w)
    r[:, 1, 1] = 1 - 2 * (x * x + z * z)
    r[:, 1, 2] = 2 * (y * z - x * w)
    r[:, 2, 0] = 2 * (x * z - y * w)
    r[:, 2, 1] = 2 * (y * z + x * w)
    r[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return r


class _Frames:
    """World -> body-frame (assembly axes carried by the body) rotations over the window."""

    def __init__(self, res: Results, mask: np.ndarray):
        from combviz.engine.world import principal_frame

        self.res = res
        self.mask = mask
        self.cache: dict[str, np.ndarray | None] = {}
        self.principal_frame = principal_frame

    def to_body(self, body: str) -> np.ndarray | None:
        """(nw, 3, 3) matrices M with v_body = M v_world; None for the ground (identity)."""
        if body == "ground":
            return None
        if body not in self.cache:
            b = self.res.design.bodies[body]
            _, rot0 = self.principal_frame(b.inertia_tensor_assembly())
            r_t = _quat_matrices(self.res.body(body)[self.mask, 3:7])
            self.cache[body] = np.einsum("ij,nkj->nik", rot0, r_t)  # rot0 @ R(t)^T
        return self.cache[body]


def _rotate(m: np.ndarray | None, v: np.ndarray) -> np.ndarray:
    return v if m is None else np.einsum("nij,nj->ni", m, v)


def uv_velocity(v_body: np.ndarray, tu: np.ndarray | None, tv: np.ndarray | None) -> np.ndarray:
    """Velocity (n, 3) -> (n, 2) in the surface's u, v axes, keeping the tangential speed:
    the direction is that of the projection on (u, v), the length the full norm."""
    speed = np.linalg.norm(v_body, axis=1)
    if tu is None:
        return np.stack([speed, np.zeros_like(speed)], axis=1)
    cu = np.einsum("ij,ij->i", v_body, tu)
    cv = np.einsum("ij,ij->i", v_body, tv)
    norm = np.hypot(cu, cv)
    with np.errstate(invalid="ignore", divide="ignore"):
        cu_n = np.where(norm > 0, cu / norm, 1.0)
        cv_n = np.where(norm > 0, cv / norm, 0.0)
    return np.stack([speed * cu_n, speed * cv_n], axis=1)


def excitation_frequency(design, cycle_s: float | None) -> tuple[float | None, str]:
    """The lowest load-harmonic frequency (Hz), else 1 / the run's cycle."""
    f = [h[1] for ld in design.loads.values() for h in ld.harmonics_si() if h[1] > 0 and h[0] != 0]
    if f:
        return float(min(f)), "lowest load harmonic"
    if cycle_s:
        return 1.0 / cycle_s, "1 / the run's cycle (no load harmonics)"
    return None, "none"


def _first_line(doc: str | None) -> str:
    lines = (doc or "").strip().splitlines()
    return lines[0] if lines else ""



# --------------------------------------------------------------------------- analysis


def analyse(res: Results, *, maps: bool = True) -> WearResult:  # pragma: no mutate block
    """Wear of every contact with a ``wear`` spec, its junctions, groups, components and maps.
    ``maps=False`` (a study point, which keeps no map): the wear maps are not built
    (``out.maps`` stays empty); every other figure is the same (tests/test_study_speed.py)."""
    design = res.design
    names = list(res.contact_names)
    wear_idx = [i for i, n in enumerate(names) if design.contacts[n].wear is not None]
    service_h = float(res.run.service_h)  # hours
    service_s = service_h * 3600.0
    f_exc, f_exc_src = excitation_frequency(design, res.cycle_s)
    out = WearResult(service_hours=service_h, excitation_hz=f_exc)
    out.wear_model = {
        "archard_form": wear_laws.ARCHARD_FORM,
        "note": wear_laws.ARCHARD_NOTE,
        "laws": {n: _first_line(lw.doc or lw.fn.__doc__) for n, lw in registry.WEAR_LAWS.items()},
        "default_hardness_pa": DEFAULT_HARDNESS_PA,
        "default_hardness_source": DEFAULT_HARDNESS_SOURCE,
        "service_hours": service_h,
        "excitation_hz": f_exc,
        "excitation_source": f_exc_src,
        "rate": (
            "time mean over the steady window; built-in isotropic laws use the engine's exact "
            "every-step mean of L*V_slip (or L*V_rub where a contact opts in with "
            "wear.velocity = 'rubbing'), others the sampled series"
        ),
        "velocity": (
            "Archard's V is the slip (sliding) velocity: a contact stuck over the window has "
            "no Archard wear; the elastic deflection of a stick spring is not rubbing. The "
            "contact points' relative velocity is reported beside it as the rubbing velocity "
            "(mean_rubbing_velocity_m_s, mean_l_rubbing_v_w)"
        ),
        "fretting": (
            "partial slip of stuck Hertz contacts, reported separately as Mindlin-Deresiewicz "
            "energy per cycle (fretting_energy_per_cycle_j), never added to Archard"
        ),
        "driver_rule": drv.RULE,
    }
    if not wear_idx:
        return out
    mask = res.window_mask()
    if mask.sum() < 2:
        mask = np.ones(len(res.t_s), bool)
        out.warnings.append(
            "fewer than 2 samples in the steady window: wear sampled over the whole run"
        )
    t = res.t_s[mask]
    window_s = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    dt_sample = float(np.median(np.diff(t))) if len(t) > 1 else res.dt_s
    means = res.means()
    frets = fret.contact_fretting(res)
    frames = _Frames(res, mask)
    load_all = res.load_n[mask]
    rub_all = res.rubbing_velocity_m_s[mask]
    slip_all = res.slip_velocity_m_s[mask]
    pa_all = res.point_in_a_m[mask]
    pb_all = res.point_in_b_m[mask]

    rows: list[dict] = []
    samples: dict[str, dict] = {}
    hardness_of: dict = {}
    harmonics: dict = {}  # drv.velocity_features' design matrices, the same for every contact
    for i in wear_idx:
        name = names[i]
        ct = design.contacts[name]
        w = ct.wear
        key = f"contacts.{name}.wear"
        if w.law not in registry.WEAR_LAWS:
            raise InputError(
                "unknown wear law",
                key=f"{key}.law",
                value=w.law,
                expected=f"one of {sorted(registry.WEAR_LAWS)} or a registered law",
            )
        # one lookup per distinct (materials, side, hardness, temperature): the table's path
        # resolution cost more than the rest of a contact's wear (the same Hardness each time)
        hkey = (ct.materials and tuple(ct.materials), w.side, w.hardness_pa, w.temperature_k)
        hard = hardness_of.get(hkey)
        if hard is None:
            hard = hardness_of[hkey] = resolve_hardness(design, ct)
        if hard.clamped:
            out.warnings.append(
                f"{name}: hardness temperature outside table '{hard.table}' (clamped)"
            )
        wear_body = ct.body_a if w.side == "a" else ct.body_b
        surf = geo.Surface(w.map) if w.map is not None else None
        map_body = map_pts = None
        if w.map is not None:
            map_body = ct.body_a if w.map.body == "a" else ct.body_b
            map_pts = pa_all[:, i] if w.map.body == "a" else pb_all[:, i]
        axes_body = map_body or wear_body
        m_rot = frames.to_body(axes_body)
        v_rub = _rotate(m_rot, rub_all[:, i])
        v_slip = _rotate(m_rot, slip_all[:, i])
        tu, tv = surf.tangent_axes(map_pts) if surf is not None else (None, None)
        rub_uv, slip_uv = uv_velocity(v_rub, tu, tv), uv_velocity(v_slip, tu, tv)
        load = load_all[:, i]
        params: dict = {
            "k": w.k,
            "hardness_pa": hard.value_pa,
            "velocity": w.velocity,
            "mu": ct.friction.mu_k,
        }
        if w.k_v is not None:
            params["k_v"] = w.k_v
        params.update(w.params)
        try:
            rate_s = np.asarray(registry.WEAR_LAWS[w.law].fn(load, rub_uv, slip_uv, params), float)
            rate_s = np.broadcast_to(rate_s, load.shape).astype(float)
        except (KeyError, ValueError) as exc:
            raise InputError(f"wear law '{w.law}' failed: {exc}", key=key) from None
        sampled = float(rate_s.mean()) if len(rate_s) else 0.0
        mean_lv = float(means["mean_lv_w"][i])  # L*V_rub: the contact points' relative velocity
        mean_ls = float(means["mean_ls_w"][i])  # L*V_slip: the sliding velocity
        if w.velocity == "rubbing":
            out.warnings.append(
                f"{name}: {key}.velocity = 'rubbing' (opt-in): its Archard V is the relative "
                "velocity of the contact points, which counts the elastic deflection of a stuck "
                "contact as rubbing; its L*V and wear are not from sliding")
        exact = exact_rate(w.law, params, mean_lv, mean_ls)
        method = "exact" if exact is not None else "sampled"
        rel = None
        if exact is not None and exact > 0:
            rel = (sampled - exact) / exact
            if abs(rel) > 0.05:
                out.warnings.append(
                    f"{name}: the sampled wear rate differs from the exact window mean by "
                    f"{100 * rel:+.1f} % (raise run.sample_rate_hz)"
                )
        rate = exact if exact is not None else sampled
        if exact is None and w.law == "archard" and "k_v" in params:
            # orthotropic Archard: exact isotropic rate x the sampled direction factor
            iso = exact_rate(w.law, {**params, "k_v": None}, mean_lv, mean_ls)
            iso_s = float(
                np.mean(wear_laws.archard(load, rub_uv, slip_uv, {**params, "k_v": None}))
            )
            if iso_s > 0:
                rate = iso * sampled / iso_s
                method = "exact L*V x sampled direction factor"
        volume = rate * service_s
        comp = design.components.get(w.component) if w.component else None
        depth = geo.depth_from_volume(volume, comp)
        rate_h = rate * 3600.0
        hours = geo.hours_to_limit(rate_h, comp)
        thr = through_reading(comp, to_mm(depth), rate_h, service_h)
        # position: load-weighted mean contact point in the wearing body's frame
        pts_wear = pa_all[:, i] if w.side == "a" else pb_all[:, i]
        wl = load if load.sum() > 0 else np.ones_like(load)
        pos = (pts_wear * wl[:, None]).sum(0) / wl.sum()
        row = {
            "contact": name,
            "junction": ct.junction or name,
            "group": ct.group or (ct.junction or name),
            "component": w.component,
            "law": w.law,
            "side": w.side,
            "wearing_body": wear_body,
            "position_x_m": float(pos[0]),
            "position_y_m": float(pos[1]),
            "position_z_m": float(pos[2]),
            "mean_load_n": float(means["mean_load_n"][i]),
            "mean_rubbing_velocity_m_s": float(means["mean_rubbing_velocity_m_s"][i]),
            "mean_slip_velocity_m_s": float(means["mean_slip_velocity_m_s"][i]),
            # L*V as the wear law takes it: on the slip velocity unless the contact opts in to
            # the rubbing velocity (flagged in "wear_velocity" and a warning)
            "mean_lv_w": mean_lv if w.velocity == "rubbing" else mean_ls,
            "mean_l_slip_w": mean_ls,
            "mean_l_rubbing_v_w": mean_lv,
            "wear_velocity": w.velocity,
            # beside Archard, never added to it: gross-slip share and Mindlin partial slip
            "slip_share": frets[i]["slip_share"],
            "fretting_energy_per_cycle_j": frets[i]["fretting_energy_per_cycle_j"],
            "fretting_power_w": frets[i]["fretting_power_w"],
            "fretting_q_amplitude_n": frets[i]["fretting_q_amplitude_n"],
            "stuck_cycles": frets[i]["stuck_cycles"],
            "k": w.k,
            "k_v": w.k_v,
            "hardness_pa": hard.value_pa,
            "hardness_source": hard.source,
            "hardness_clamped": hard.clamped,
            "wear_rate_m3_s": rate,
            "wear_rate_mm3_per_h": rate_h * M3_TO_MM3,
            "rate_method": method,
            "sampled_rate_mm3_per_h": sampled * 3600.0 * M3_TO_MM3,
            "sampled_rate_rel_diff": rel,
            "wear_volume_mm3": volume * M3_TO_MM3,
            "wear_depth_mm": thr["depth_mm"],  # clipped at the part (worn_through)
            "limit_mm": to_mm(comp.limit_m) if comp is not None and comp.limit_m else None,
            "hours_to_limit": hours,
            "worn_through": thr["worn_through"],
            "hours_to_wear_through": thr["hours_to_wear_through"],
            "driver": None,  # the junction's, filled below
        }
        rows.append(row)
        samples[name] = {
            "index": i,
            "rate_s": rate_s,
            "volume": volume,
            "load": load,
            # the driver (load- or velocity-driven) reads the velocity the wear law uses
            "feat": drv.velocity_features(
                t, rub_all[:, i] if w.velocity == "rubbing" else slip_all[:, i], f_exc,
                cache=harmonics),
            "map_body": map_body,
            "surf": surf,
            "map_points": map_pts,
            "rub_uv": rub_uv,
            "slip_uv": slip_uv,
        }

    # ------------------------------------------------------------------ junctions
    junctions: dict[str, dict] = {}
    for r in rows:
        junctions.setdefault(r["junction"], {"contacts": []})["contacts"].append(r)
    jout: dict[str, dict] = {}
    for jn, j in junctions.items():
        subs = j["contacts"]
        comps = sorted({s["component"] for s in subs if s["component"]})
        groups = sorted({s["group"] for s in subs})
        if len(comps) > 1:
            out.warnings.append(
                f"junction {jn}: sub-contacts name components {comps}; using '{comps[0]}'"
            )
        if len(groups) > 1:
            out.warnings.append(
                f"junction {jn}: sub-contacts are in groups {groups}; using '{groups[0]}'"
            )
        cname = comps[0] if comps else ""
        comp = design.components.get(cname) if cname else None
        load = sum(s["mean_load_n"] for s in subs)
        lv = sum(s["mean_lv_w"] for s in subs)  # the wear driver (L*V_slip unless opted in)
        ls = sum(s["mean_l_slip_w"] for s in subs)
        lr = sum(s["mean_l_rubbing_v_w"] for s in subs)
        rate = sum(s["wear_rate_m3_s"] for s in subs)
        vol = sum(s["wear_volume_mm3"] for s in subs) / M3_TO_MM3
        depth = geo.depth_from_volume(vol, comp)
        if (
            comp is not None
            and comp.crown_radius_m is not None
            and depth is not None
            and depth > comp.crown_radius_m
        ):
            out.warnings.append(
                f"junction {jn}: worn {to_mm(depth):.3g} mm deep, past the crown's "
                f"hemisphere (R = {to_mm(comp.crown_radius_m):.3g} mm): the cap model no longer "
                "holds"
            )
        hours = geo.hours_to_limit(rate * 3600.0, comp)
        thr = through_reading(comp, to_mm(depth), rate * 3600.0, service_h)
        feat = drv.combine(
            [samples[s["contact"]]["feat"] for s in subs],
            [max(s["mean_load_n"], 0.0) for s in subs],
        )
        jout[jn] = {
            "group": groups[0],
            "component": cname,
            "contacts": [s["contact"] for s in subs],
            "mean_load_n": load,
            "mean_rubbing_velocity_m_s": lr / load if load > 0 else 0.0,
            "mean_slip_velocity_m_s": ls / load if load > 0 else 0.0,
            "mean_wear_velocity_m_s": lv / load if load > 0 else 0.0,
            "mean_lv_w": lv,
            "mean_l_slip_w": ls,
            "mean_l_rubbing_v_w": lr,
            "wear_velocity": ("rubbing" if any(s["wear_velocity"] == "rubbing" for s in subs)
                              else "slip"),
            **fret.combine([s for s in subs if s["mean_load_n"] > 0] or subs),
            "wear_rate_mm3_per_h": rate * 3600.0 * M3_TO_MM3,
            "wear_volume_mm3": vol * M3_TO_MM3,
            "wear_depth_mm": thr["depth_mm"],  # clipped at the part
            "depth_model": geo.depth_model(comp),
            "limit_mm": to_mm(comp.limit_m) if comp is not None and comp.limit_m else None,
            "hours_to_limit": hours,
            "service_hours": service_h,
            "part_size_mm": thr["part_size_mm"],
            "exceeds_part": thr["worn_through"],  # depth >= part: worn through
            "worn_through": thr["worn_through"],
            "worn_through_at_h": thr["worn_through_at_h"],
            "hours_to_wear_through": thr["hours_to_wear_through"],
            "_feat": feat,
        }
    # driver: medians over the wearing junctions, those that slide under load (L*V > 0): a stuck
    # junction has no speed and no Archard wear; counted, it made the median speed 0 (most MS9E
    # fingers stick) and every group "load-driven" whatever its speed (drv.reference_junctions)
    ref = drv.reference_junctions(jout)
    loads = np.array([jout[n]["mean_load_n"] for n in ref])
    speeds = np.array([jout[n]["mean_wear_velocity_m_s"] for n in ref])
    amps = np.array([jout[n]["_feat"]["amplitude_m"] for n in ref])
    med_l, med_v, med_a = float(np.median(loads)), float(np.median(speeds)), float(np.median(amps))
    for j in jout.values():
        d = drv.classify(
            j["mean_load_n"],
            j["mean_wear_velocity_m_s"],
            j["_feat"],
            median_load_n=med_l,
            median_speed_m_s=med_v,
            median_amplitude_m=med_a,
            f_exc=f_exc,
            window_s=window_s,
        )
        j["driver"] = d["driver"]
        j["driver_basis"] = d
    for r in rows:
        r["driver"] = jout[r["junction"]]["driver"]

    # ------------------------------------------------------------------ groups
    basis = design.wear.depth_basis
    gj: dict[str, list[str]] = {}
    for jn, j in jout.items():
        gj.setdefault(j["group"], []).append(jn)
    gout: dict[str, dict] = {}
    for g, jns in gj.items():
        js = [jout[n] for n in jns]
        depths = [j["wear_depth_mm"] for j in js if j["wear_depth_mm"] is not None]
        worst = worst_junction({n: jout[n] for n in jns})
        wj = jout[worst]
        # L, V, L*V of the group: combviz.figures, the one reduction every output shows
        fig = group_figures([{**j, "mean_rubbing_velocity_m_s": j["mean_rubbing_velocity_m_s"]
                              if j["mean_load_n"] > 0 else None,
                              "mean_slip_velocity_m_s": j["mean_slip_velocity_m_s"]
                              if j["mean_load_n"] > 0 else None} for j in js])
        mean_load = fig["mean_load_n"]
        mean_lv = fig["mean_lv_w"]
        feat = drv.combine([j["_feat"] for j in js], [j["mean_load_n"] for j in js])
        d = drv.classify(
            mean_load,
            mean_lv / mean_load if mean_load > 0 else 0.0,
            feat,
            median_load_n=med_l,
            median_speed_m_s=med_v,
            median_amplitude_m=med_a,
            f_exc=f_exc,
            window_s=window_s,
        )
        counts = {
            "load": sum(j["driver"] == "load" for j in js),
            "velocity": sum(j["driver"] == "velocity" for j in js),
        }
        d["junction_drivers"] = counts
        # the group's own reading (one footprint component): its junctions' total volume over
        # their total footprint, i.e. the mean junction volume over one junction's footprint
        comps = {j["component"] for j in js}
        comp = design.components.get(next(iter(comps))) if len(comps) == 1 else None
        mean_rate_m3_h = float(np.mean([j["wear_rate_mm3_per_h"] for j in js])) / M3_TO_MM3
        mean_vol_m3 = float(np.mean([j["wear_volume_mm3"] for j in js])) / M3_TO_MM3
        rd = reading(basis, comp, mean_vol_m3, mean_rate_m3_h, wj, service_h)
        gout[g] = {
            "mean_load_n": mean_load,
            "mean_rubbing_velocity_m_s": fig["mean_rubbing_velocity_m_s"],
            "mean_lv_w": mean_lv,
            "mean_l_rubbing_v_w": fig["mean_l_rubbing_v_w"],
            "wear_velocity": ("rubbing" if any(j["wear_velocity"] == "rubbing" for j in js)
                              else "slip"),
            **fret.group(js),
            "wear_rate_mm3_per_h": float(np.mean([j["wear_rate_mm3_per_h"] for j in js])),
            "wear_depth_mm": rd["depth_mm"],
            "service_hours": service_h,
            "limit_mm": wj["limit_mm"],
            "hours_to_limit": rd["hours"],
            "worn_through": rd["worn_through"],
            "worn_through_at_h": rd["worn_through_at_h"],
            "hours_to_wear_through": rd["hours_to_wear_through"],
            "worn_through_junctions": sorted(n for n in jns if jout[n]["worn_through"]),
            "driver": d["driver"],
            # extras
            "wear": True,
            "averaged_over": "junctions",
            "depth_basis": basis,
            "depth_basis_applied": rd["applied"],
            "mean_wear_depth_mm": float(np.mean(depths)) if depths else None,
            "mean_basis_hours_to_limit": rd["mean_hours"],
            "worst_junction_hours_to_limit": wj["hours_to_limit"],
            "mean_slip_velocity_m_s": fig["mean_slip_velocity_m_s"],
            "state": fig["state"],
            "open_junctions": fig["open_junctions"],
            "max_wear_depth_mm": max(depths) if depths else None,
            "worst_junction": worst,
            "junctions": len(js),
            "contacts": sum(len(j["contacts"]) for j in js),
            "components": sorted({j["component"] for j in js if j["component"]}),
            "total_wear_rate_mm3_per_h": float(sum(j["wear_rate_mm3_per_h"] for j in js)),
            "driver_basis": d,
        }

    # ------------------------------------------------------------------ components
    cout: dict[str, dict] = {}
    for cname in sorted({j["component"] for j in jout.values() if j["component"]}):
        comp = design.components[cname]
        js = {n: j for n, j in jout.items() if j["component"] == cname}
        n = len(js)
        worst = worst_junction(js)
        wj = jout[worst]
        vol_m3 = sum(j["wear_volume_mm3"] for j in js.values()) / M3_TO_MM3
        rate_m3_h = sum(j["wear_rate_mm3_per_h"] for j in js.values()) / M3_TO_MM3
        # the component's reading: total worn volume over the component's footprint
        # (n junctions x the per-junction footprint) = mean junction volume over one footprint
        rd = reading(basis, comp, vol_m3 / n, rate_m3_h / n, wj, service_h)
        both = {b: reading(b, comp, vol_m3 / n, rate_m3_h / n, wj, service_h)
                for b in DEPTH_BASES}
        foot = comp.footprint_area_m2
        c = {
            "limit_mm": to_mm(comp.limit_m),
            "limit_source": comp.note,
            "footprint_area_per_junction_m2": foot,
            "footprint_area_m2": n * foot if foot is not None else None,
            "footprint_basis": (
                f"per junction: each of the {n} junctions wears its own {foot:.4g} m^2; the "
                f"component's footprint is {n} x that" if foot is not None else None
            ),
            "crown_radius_m": comp.crown_radius_m,
            "part_size_mm": to_mm(comp.part_size_m),
            "depth_model": geo.depth_model(comp),
            "junctions": sorted(js),
            "total_wear_volume_mm3": vol_m3 * M3_TO_MM3,
            "total_wear_rate_mm3_per_h": rate_m3_h * M3_TO_MM3,
            "depth_basis": basis,
            "depth_basis_applied": rd["applied"],
            "wear_depth_mm": rd["depth_mm"],
            "hours_to_limit": rd["hours"],
            "worn_through": rd["worn_through"],
            "worn_through_at_h": rd["worn_through_at_h"],
            "hours_to_wear_through": rd["hours_to_wear_through"],
            "worn_through_junctions": sorted(n for n in js if jout[n]["worn_through"]),
            "component_wear_depth_mm": rd["mean_depth_mm"],
            "component_hours_to_limit": rd["mean_hours"],
            "worst_junction": worst,
            "worst_junction_wear_depth_mm": wj["wear_depth_mm"],
            "worst_junction_hours_to_limit": wj["hours_to_limit"],
            "worst_junction_hours_to_wear_through": wj["hours_to_wear_through"],
            "life_h": life_hours(rd["hours"], rd["hours_to_wear_through"]),
            "max_wear_depth_mm": wj["wear_depth_mm"],
            "by_basis": {
                b: {"wear_depth_mm": r["depth_mm"], "hours_to_limit": r["hours"],
                    "applied": r["applied"], "worn_through": r["worn_through"],
                    "worn_through_at_h": r["worn_through_at_h"],
                    "hours_to_wear_through": r["hours_to_wear_through"]}
                for b, r in both.items()
            },
            "exceeds_limit_within_service": (
                rd["hours"] < service_h if rd["hours"] is not None else None
            ),
            "note": comp.note,
        }
        c.update(part_status(cname, c, service_h))
        if c["status"]:
            out.warnings.append(c["status"])
        cout[cname] = c

    # ------------------------------------------------------------------ inspection interval
    for b in DEPTH_BASES:
        out.intervals[b] = interval(b, cout, jout)
    out.depth_basis = basis
    sel = out.intervals[basis]
    out.inspection_interval_h = sel["hours"]
    out.interval_set_by = sel["set_by"]

    # ------------------------------------------------------------------ maps
    if maps:
        out.maps = _build_maps(design, rows, samples, means, dt_sample, service_h, out.warnings)
        for r in rows:
            w = design.contacts[r["contact"]].wear
            if w.map is not None:
                key = w.map.surface or r["contact"]
                r["map"] = key
        # the maps of the parts the design describes (combustor template): shaped like the parts
        build_part_maps(design, rows, jout, out.maps, samples, t, service_h, out.warnings)
    for r in rows:  # the contact's junction and component readings beside its own depth
        c = cout.get(r["component"]) or {}
        r["junction_wear_depth_mm"] = jout[r["junction"]]["wear_depth_mm"]
        r["depth_basis"] = basis
        r["component_wear_depth_mm"] = c.get("wear_depth_mm")
        r["component_hours_to_limit"] = c.get("hours_to_limit")
    for j in jout.values():
        j.pop("_feat")
    out.fingers = finger_table(design, rows, samples)
    out.contacts = rows
    out.junctions = jout
    out.groups = gout
    out.components = cout
    # the sanity check: no output carries a depth beyond its part (raises DepthBeyondPart)
    check_depths({**out.summary(), "contacts": rows})
    return out


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if x.size else 0.0


def finger_table(design, rows: list[dict], samples: dict) -> dict[str, dict]:
    """Per finger (every contact wearing a crowned part of ``design.meta["wear_parts"]``, whose
    wear map's u runs around the ring and v along the axis): its angle, group, load, slip share,
    mean slip speed, the rms of its slip and rubbing velocity around the ring (circumferential,
    u) and along the axis (axial, v) over the steady window, and which way it slides:
    "open" (it never carried load in the window), "stuck" (it never slipped: no slip at any
    step, or none in the samples), else "mostly circumferential" or "mostly axial" (the larger
    rms slip)."""
    parts = (design.meta or {}).get("wear_parts") or {}
    out: dict[str, dict] = {}
    for r in rows:
        spec = parts.get(r["component"])
        s = samples.get(r["contact"])
        if spec is None or spec.get("kind") != "crown" or s is None or s["surf"] is None:
            continue
        slip_uv = np.asarray(s["slip_uv"], float).reshape(-1, 2)
        rub_uv = np.asarray(s["rub_uv"], float).reshape(-1, 2)
        su, sv = _rms(slip_uv[:, 0]), _rms(slip_uv[:, 1])
        share = r.get("slip_share")
        never = share is not None and not math.isnan(share) and share <= 0.0
        if is_open(r["mean_load_n"]):
            sliding = OPEN  # it never touched: neither stuck nor sliding
        elif never or (su == 0.0 and sv == 0.0):
            sliding = "stuck"
        else:
            sliding = "mostly circumferential" if su >= sv else "mostly axial"
        out[r["contact"]] = {
            "angle_deg": (spec.get("angles_deg") or {}).get(r["contact"]),
            "group": r["group"],
            "mean_load_n": r["mean_load_n"],
            "slip_share": share,
            "mean_slip_velocity_m_s": r["mean_slip_velocity_m_s"],
            "rms_slip_circumferential_m_s": su,
            "rms_slip_axial_m_s": sv,
            "rms_rubbing_circumferential_m_s": _rms(rub_uv[:, 0]),
            "rms_rubbing_axial_m_s": _rms(rub_uv[:, 1]),
            "sliding": sliding,
        }
    return dict(sorted(out.items()))


def _build_maps(design, rows, samples, means, dt_sample, service_h,
                warnings) -> dict[str, dict]:  # pragma: no mutate block
    maps: dict[str, dict] = {}
    defs: dict[str, tuple] = {}
    for r in rows:
        name = r["contact"]
        ct = design.contacts[name]
        w = ct.wear
        if w.map is None:
            continue
        s = samples[name]
        key = w.map.surface or name
        body = s["map_body"]
        own = s["surf"]
        if key not in defs:
            defs[key] = (own, body, name)
            nu, nv = own.cells
            u, v = own.cell_centres()
            maps[key] = {
                "u_m": u,
                "v_m": v,
                "depth_m": np.zeros((nu, nv)),
                "body": body,
                "side": w.map.body,
                "contacts": [],
                "projection": own.projection,
                "origin_m": list(w.map.origin_m),
                "u_axis": list(w.map.u_axis),
                "v_axis": list(w.map.v_axis),
                "size_m": list(own.size),
                "cells": list(own.cells),
                "axis_point_m": list(w.map.axis_point_m) if w.map.axis_point_m else None,
                "defined_by": name,
                "patch_radius_m": {},
                "patch_radius_source": {},
                "volume_m3": 0.0,
                "volume_outside_m3": 0.0,
                "worn_volume_m3": 0.0,
                "service_hours": service_h,
            }
        surf, body0, first = defs[key]
        if body != body0:
            raise InputError(
                f"wear map surface '{key}' is on body '{body0}' (contact {first}) but "
                f"contact {name} puts it on '{body}'",
                key=f"contacts.{name}.wear.map.surface",
            )
        why = surf.same_grid(own)
        if why is not None:
            raise InputError(
                f"wear map surface '{key}' differs from its definition by contact {first}: {why}",
                key=f"contacts.{name}.wear.map",
            )
        m = maps[key]
        # patch radius
        i = s["index"]
        comp = design.components.get(w.component) if w.component else None
        profile = "ellipsoid"
        depth_m = (r.get("wear_depth_mm") or 0.0) * 1e-3
        if w.map.patch_radius_m is not None:
            a, src = w.map.patch_radius_m, "wear.map.patch_radius_m"
        elif comp is not None and comp.crown_radius_m is not None and depth_m > 0:
            # a crowned surface worn flat to depth h has a scar of radius sqrt(2 R h) and a
            # paraboloid depth profile h (1 - r^2/a^2): its volume pi R h^2 is the worn volume
            a = math.sqrt(2.0 * comp.crown_radius_m * depth_m)
            profile = "paraboloid"
            src = "scar of the crowned surface worn flat: a = sqrt(2 R h)"
        elif comp is not None and comp.footprint_area_m2 is not None:
            a = math.sqrt(comp.footprint_area_m2 / math.pi)
            src = "equivalent circle of the component's worn footprint: a = sqrt(A / pi)"
        else:
            a = geo.hertz_radius(design, ct, float(means["mean_load_n"][i]))
            src = "Hertz contact radius at the mean load"
            if a is None:
                a, src = DEFAULT_PATCH_RADIUS_M, "default 1 mm (not a Hertz contact with materials)"
        m["patch_radius_m"][name] = a
        m["patch_radius_source"][name] = src
        m["contacts"].append(name)
        wl = np.clip(s["load"], 0, None)
        wl = wl if wl.sum() > 0 else np.ones_like(wl)
        uv0 = surf.uv((s["map_points"] * wl[:, None]).sum(0)[None, :] / wl.sum())[0]
        r["position_u_m"] = float(uv0[0])
        r["position_v_m"] = float(uv0[1])
        if surf.projection == "cylinder":
            r["position_angle_deg"] = float(np.degrees(uv0[0] / surf.radius))
        weights = np.asarray(s["rate_s"], float) * dt_sample
        vol = s["volume"]
        if vol > 0 and weights.sum() <= 0:
            weights = np.clip(s["load"], 0, None)
            if weights.sum() <= 0:
                weights = np.ones_like(weights)
            warnings.append(
                f"{name}: no sampled wear in the window; map spread by load/time instead"
            )
        if vol <= 0 or weights.sum() <= 0:
            continue
        vols = weights / weights.sum() * vol
        uv = surf.uv(s["map_points"])
        lost = deposit(m["depth_m"], surf, uv, vols, a, profile=profile)
        m["worn_volume_m3"] += vol
        m["volume_outside_m3"] += lost
        if lost > 1e-6 * vol:
            warnings.append(
                f"{name}: {lost / vol:.1%} of its worn volume falls outside map '{key}'"
            )
    for m in maps.values():
        # no depth beyond the part: the map clips at the part size of its contacts' component
        parts = [design.components[c].part_size_m for c in
                 {design.contacts[n].wear.component for n in m["contacts"]} if c
                 and design.components.get(c) is not None
                 and design.components[c].part_size_m is not None]
        if parts:
            m["part_size_m"] = min(parts)
            m["worn_through"] = bool(m["depth_m"].max() >= m["part_size_m"])
            m["depth_m"] = np.minimum(m["depth_m"], m["part_size_m"])
        du = m["size_m"][0] / m["cells"][0]
        dv = m["size_m"][1] / m["cells"][1]
        m["volume_m3"] = float(m["depth_m"].sum() * du * dv)
        m["max_depth_m"] = float(m["depth_m"].max())
    return maps
