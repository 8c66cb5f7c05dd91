"""Wear maps over time, from per-sample deposits (pure numpy; no rerun).

Every recorded sample deposits its wear on the contact's map: the wear law's rate at that
instant (load, rubbing and slip velocity in the surface's u, v axes, as
``combviz.wear.analyse`` evaluates it) times the recording interval, at the contact point
projected on the map's (u, v).  Deposits are binned by *frame* (``frame_s`` of simulated time,
bins aligned on the start of the steady window) and by position (quantized to
``quant_cells`` of a map cell, far below the contact patch, so a frame holds a few points per
contact instead of every sample).

``frames()`` replays the bins in time order and spreads each over the contact patch with
``combviz.wear.maps.deposit`` — the same patch radius and profile as the final map — giving the
map as accumulated up to the end of each frame.  Like ``analyse``, only the steady window
counts (the whole run when it holds fewer than 2 samples), and each contact's deposits are
scaled so that they total its worn volume after the service hours: the map at the end of the
window is the run's final wear map (to within the recording's sampling), and the map at time t
is the share of it deposited by the samples up to t.  Each contact's numeric depth at t is its
component's depth model applied to the volume so far (the crowned fingers' cap height grows as
sqrt(volume)); the map's patch keeps the final radius throughout (the map's shape is the final
scar's, its depth grows with the deposits).  A map of a part the design describes
(``meta["wear_parts"]``: the combustor's fingers, nozzle, stops, seals) is drawn in every frame
as ``combviz.wear.partmaps`` draws the final map, at the junction's volume so far: a finger's
crown cut flat to the cap of that volume (the land grows), a footprint at V / A.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np

from combviz.engine import kernel as K
from combviz.laws import registry
from combviz.record.convert import Layout, quat_to_matrix
from combviz.wear import geometry as geo
from combviz.wear.analysis import uv_velocity
from combviz.wear.hardness import resolve_hardness
from combviz.wear.maps import deposit
from combviz.wear.partmaps import principal_direction, render_part, spec_limit_m, stroke_along

DEFAULT_PATCH_RADIUS_M = 1e-3


def _apply(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Matrices (..., 3, 3) times vectors (..., 3)."""
    return (m @ v[..., None])[..., 0]


@dataclass
class _Tracked:
    index: int  # contact index
    name: str
    law: str
    params: dict
    component: object | None
    # the body whose frame orients the law's velocities (the map's, else the wearing one)
    wear_slot: int
    map_key: str | None = None
    map_slot: int = 0
    own_surf: geo.Surface | None = None
    def_surf: geo.Surface | None = None
    quant_m: float = 0.0
    crown: bool = False
    patch_radius_m: float | None = None  # wear.map.patch_radius_m when given


@dataclass
class Frame:
    """The wear up to ``t_s``: depth grids (m) of the maps that changed in this frame, and every
    tracked contact's worn volume (m^3) and component depth (m, None without a depth model)."""

    t_s: float
    maps: dict[str, np.ndarray] = field(default_factory=dict)
    volume_m3: dict[str, float] = field(default_factory=dict)
    depth_m: dict[str, float | None] = field(default_factory=dict)


class WearTrack:
    """Accumulates per-sample wear deposits of every contact with a wear spec."""

    def __init__(self, design, layout: Layout, *, window_start_s: float, frame_s: float,
                 quant_cells: float = 0.05):
        self.design = design
        self.layout = layout
        self.window_start_s = float(window_start_s)
        self.frame_s = float(frame_s)
        self.tracked: list[_Tracked] = []
        defs: dict[str, geo.Surface] = {}
        for i, name in enumerate(layout.contact_names):
            ct = design.contacts[name]
            w = ct.wear
            if w is None or w.law not in registry.WEAR_LAWS:
                continue
            hard = resolve_hardness(design, ct)
            params = {"k": w.k, "hardness_pa": hard.value_pa, "velocity": w.velocity,
                      "mu": ct.friction.mu_k}
            if w.k_v is not None:
                params["k_v"] = w.k_v
            params.update(w.params)
            comp = design.components.get(w.component) if w.component else None
            wear_body = ct.body_a if w.side == "a" else ct.body_b
            tr = _Tracked(index=i, name=name, law=w.law, params=params, component=comp,
                          wear_slot=layout.slot(wear_body))
            if w.map is not None:
                key = w.map.surface or name
                own = geo.Surface(w.map)
                defs.setdefault(key, own)
                surf = defs[key]
                body = ct.body_a if w.map.body == "a" else ct.body_b
                su, sv = surf.size
                nu, nv = surf.cells
                tr.map_key, tr.map_slot = key, layout.slot(body)
                tr.wear_slot = tr.map_slot
                tr.own_surf, tr.def_surf = own, surf
                tr.quant_m = quant_cells * min(su / nu, sv / nv)
                tr.crown = comp is not None and comp.crown_radius_m is not None
                tr.patch_radius_m = w.map.patch_radius_m
            self.tracked.append(tr)
        self.surfaces = defs  # map key -> defining Surface
        self.map_body = {t.map_key: layout.slot_name(t.map_slot) for t in self.tracked if t.map_key}
        self._idx = np.array([t.index for t in self.tracked], dtype=np.int64)
        self._slots = np.array([t.wear_slot for t in self.tracked], dtype=np.int64)
        # bins: frame index -> tracked position -> {(ku, kv): weight}  (weight = rate * dt, m^3)
        self._bins: dict[int, dict[int, dict[tuple[int, int], float]]] = {}
        self._samples: dict[int, int] = {}  # samples per frame
        self._load_sum = np.zeros(len(self.tracked))  # for the Hertz patch fallback
        self._load_n = 0
        self.t_last = -math.inf

    @property
    def empty(self) -> bool:
        return not self.tracked

    def frame_of(self, t_s: np.ndarray) -> np.ndarray:
        x = (np.asarray(t_s) - self.window_start_s) / self.frame_s
        return np.floor(x + 1e-9).astype(np.int64)

    def add(self, t_s: np.ndarray, bodies: np.ndarray, contacts: np.ndarray, dt_s: float) -> None:
        """Deposit a block of samples: times (B,), body states (B, nb, 13), kernel contact
        outputs (B, nc, NCO), each sample standing for ``dt_s`` of simulated time."""
        if self.empty or len(t_s) == 0:
            return
        t_s = np.asarray(t_s, float)
        self.t_last = max(self.t_last, float(t_s[-1]))
        b = self.frame_of(t_s)
        for fb, n in zip(*np.unique(b, return_counts=True), strict=True):
            self._samples[int(fb)] = self._samples.get(int(fb), 0) + int(n)
        co = contacts[:, self._idx]
        load = co[..., K.CO_FN]
        self._load_sum += load.sum(axis=0)
        self._load_n += len(load)
        # world -> body frame (assembly axes) of each tracked contact's body, once per block:
        # M = rot0 R(q)^T (the ground's state is the identity pose)
        slots = self._slots
        st = bodies[:, slots]  # (B, n, 13)
        rq = quat_to_matrix(st[..., 3:7])
        m = self.layout.rot0[slots] @ np.swapaxes(rq, -1, -2)
        v_rub = _apply(m, co[..., K.CO_V:K.CO_V + 3])
        v_slip = _apply(m, co[..., K.CO_S:K.CO_S + 3])
        pts = self.layout.com0_m[slots] + _apply(m, co[..., K.CO_P:K.CO_P + 3] - st[..., 0:3])
        for j, tr in enumerate(self.tracked):
            if tr.own_surf is not None:
                tu, tv = tr.own_surf.tangent_axes(pts[:, j])
            else:
                tu = tv = None
            rub_uv = uv_velocity(v_rub[:, j], tu, tv)
            slip_uv = uv_velocity(v_slip[:, j], tu, tv)
            rate = np.asarray(registry.WEAR_LAWS[tr.law].fn(load[:, j], rub_uv, slip_uv, tr.params),
                              float)
            wgt = np.broadcast_to(rate, load[:, j].shape) * dt_s
            if tr.def_surf is not None:
                uv = tr.def_surf.uv(pts[:, j])
                if tr.def_surf.period_u is not None:
                    p = tr.def_surf.period_u
                    uv[:, 0] = (uv[:, 0] + 0.5 * p) % p - 0.5 * p
                key = np.rint(uv / tr.quant_m).astype(np.int64)
            else:
                key = np.zeros((len(b), 2), dtype=np.int64)
            # one int64 per (frame, ku, kv) for a fast 1-D unique
            lo = np.array([b.min(), key[:, 0].min(), key[:, 1].min()])
            span = np.array([b.max(), key[:, 0].max(), key[:, 1].max()]) - lo + 1
            code = ((b - lo[0]) * span[1] + (key[:, 0] - lo[1])) * span[2] + (key[:, 1] - lo[2])
            codes, inv = np.unique(code, return_inverse=True)
            sums = np.bincount(inv.ravel(), weights=wgt, minlength=len(codes))
            kv = codes % span[2] + lo[2]
            rest = codes // span[2]
            ku = rest % span[1] + lo[1]
            fb = rest // span[1] + lo[0]
            for f, u, v, s in zip(fb.tolist(), ku.tolist(), kv.tolist(), sums.tolist(),
                                  strict=True):
                if s <= 0.0:
                    continue
                cell = self._bins.setdefault(f, {}).setdefault(j, {})
                cell[(u, v)] = cell.get((u, v), 0.0) + s

    # ------------------------------------------------------------------ replay
    def counted_frames(self, *, whole_run: bool | None = None, first: int = 0) -> list[int]:
        """Frames that count: the steady window's (index >= ``first``, the window's first
        frame), or every frame when the window holds fewer than 2 samples (as
        combviz.wear.analyse falls back to the whole run)."""
        if whole_run is None:
            whole_run = sum(n for f, n in self._samples.items() if f >= first) < 2
        return sorted(f for f in self._samples if whole_run or f >= first)

    def frames(self, *, volumes_m3: dict[str, float] | None = None,
               patch_radii_m: dict[str, float] | None = None, service_hours: float | None = None,
               dt_s: float | None = None, whole_run: bool | None = None,
               window_s: float | None = None, blocks: list[tuple[int, int]] | None = None
               ) -> Iterator[Frame]:
        """Replay the counted frames in time order (see the module docstring).

        ``window_s``: the start of the window that counts (default the frames' origin);
        ``blocks``: frame ranges [a, b) from the window's first frame (the steady check's
        blocks of cycles, with a frame per cycle): one Frame per block, at its end, the frames
        past the last block in the last, those before the window (a whole-run fallback) in the
        first.

        ``volumes_m3``: each contact's worn volume after the service hours (a WearResult's
        rows); without it the sampled deposits are projected: volume = sum of rate * dt x
        service time / counted time (``service_hours``, ``dt_s`` then needed).
        ``patch_radii_m``: each map contact's patch radius (a WearResult's maps); without it
        the rule of combviz.wear.analyse is applied to the projected depth."""
        f0 = 0 if window_s is None else int(self.frame_of(np.array([window_s]))[0])
        frames = self.counted_frames(whole_run=whole_run, first=f0)
        if not frames:
            return
        totals = np.zeros(len(self.tracked))
        for f in frames:
            for j, cell in self._bins.get(f, {}).items():
                totals[j] += sum(cell.values())
        scale = np.zeros(len(self.tracked))
        if volumes_m3 is None:
            if service_hours is None or dt_s is None:
                raise ValueError("frames() needs volumes_m3, or service_hours and dt_s")
            counted_s = sum(self._samples[f] for f in frames) * dt_s
            factor = service_hours * 3600.0 / counted_s if counted_s > 0 else 0.0
            vols = totals * factor
        else:
            vols = np.array([volumes_m3.get(t.name, 0.0) for t in self.tracked])
        ok = totals > 0
        scale[ok] = vols[ok] / totals[ok]
        radii, profiles = self._patches(vols, patch_radii_m)
        depth = {k: np.zeros(s.cells) for k, s in self.surfaces.items()}
        parts = self._part_surfaces(frames)
        vol_so_far = np.zeros(len(self.tracked))
        groups = [[f] for f in frames]
        if blocks:
            starts = np.array([a for a, _ in blocks])
            b_of = np.clip(np.searchsorted(starts, np.array(frames) - f0, side="right") - 1,
                           0, len(blocks) - 1)
            groups = [[f for f, b in zip(frames, b_of, strict=True) if b == k]
                      for k in range(len(blocks))]
            groups = [g for g in groups if g]
        for group in groups:
            changed: set[str] = set()
            merged: dict[int, dict[tuple[int, int], float]] = {}  # the group's deposits
            for f in group:
                for j, cell in self._bins.get(f, {}).items():
                    m = merged.setdefault(j, {})
                    for key, w in cell.items():
                        m[key] = m.get(key, 0.0) + w
            for j, cell in merged.items():
                tr = self.tracked[j]
                w = np.array(list(cell.values())) * scale[j]
                vol_so_far[j] += w.sum()
                if tr.map_key is None or w.sum() <= 0 or tr.map_key in parts:
                    continue
                uv = np.array(list(cell.keys()), dtype=float) * tr.quant_m
                deposit(depth[tr.map_key], tr.def_surf, uv, w, radii[j], profile=profiles[j])
                changed.add(tr.map_key)
            for key, pt in parts.items():  # a part's map: its shape at the volume so far
                v_now = float(sum(vol_so_far[j] for j in pt["members"]))
                if v_now <= pt["last"]:
                    continue
                pt["last"] = v_now
                depth[key] = render_part(pt["spec"], pt["component"], *pt["uv"],
                                         centre=pt["centre"], direction=pt["direction"],
                                         stroke_m=pt["stroke"], volume_m3=v_now)
                lim = spec_limit_m(pt["spec"], pt["component"])
                if lim is not None:  # worn through: the replay's map clips at the part too
                    np.minimum(depth[key], lim, out=depth[key])
                changed.add(key)
            f = group[-1]
            if blocks:  # at the block's end (its last cycle's, past any cycle left out)
                k = int(b_of[frames.index(f)])
                f = max(f, f0 + blocks[k][1] - 1)
            t = min(self.window_start_s + (f + 1) * self.frame_s, self.t_last)
            yield Frame(
                t_s=t,
                maps={k: depth[k].copy() for k in sorted(changed)},
                volume_m3={tr.name: float(vol_so_far[j]) for j, tr in enumerate(self.tracked)},
                depth_m={tr.name: _clipped(geo.depth_from_volume(float(vol_so_far[j]),
                                                                 tr.component), tr.component)
                         for j, tr in enumerate(self.tracked)},
            )

    def _part_surfaces(self, frames: list[int]) -> dict[str, dict]:
        """Map surfaces that show one junction of a part the design describes
        (``meta["wear_parts"]``, combviz.wear.partmaps): drawn in every frame as the part's worn
        surface at the junction's volume so far (all its wearing contacts, mapped or not),
        centred on the deposits, swept along their path, as ``analyse`` draws the final map."""
        specs = (self.design.meta or {}).get("wear_parts") or {}
        if not specs:
            return {}
        junction = [self.design.contacts[t.name].junction or t.name for t in self.tracked]
        out: dict[str, dict] = {}
        for key, surf in self.surfaces.items():
            mapped = [j for j, t in enumerate(self.tracked) if t.map_key == key]
            comps = {self.design.contacts[self.tracked[j].name].wear.component for j in mapped}
            juncs = {junction[j] for j in mapped}
            if len(comps) != 1 or len(juncs) != 1:
                continue
            cname = comps.pop()
            spec = specs.get(cname)
            if spec is None:
                continue
            jn = juncs.pop()
            pts, wts, cen = [], [], []
            for j in mapped:
                q = self.tracked[j].quant_m
                pj = [(np.array(k, float) * q, w) for f in frames
                      for k, w in self._bins.get(f, {}).get(j, {}).items()]
                if not pj:
                    continue
                p = np.array([a for a, _ in pj])
                w = np.array([b for _, b in pj])
                pts.append(p)
                wts.append(w)
                cen.append(((p * w[:, None]).sum(0) / w.sum(), w.sum()))
            if not cen:
                continue
            centre = sum(c * w for c, w in cen) / sum(w for _, w in cen)
            lead = int(np.argmax([w.sum() for w in wts]))
            d = principal_direction(pts[lead], wts[lead])
            out[key] = {"spec": spec, "component": self.design.components[cname],
                        "members": [j for j in range(len(self.tracked)) if junction[j] == jn],
                        "uv": surf.cell_centres(), "centre": centre, "direction": d,
                        "stroke": stroke_along(pts[lead], d), "last": 0.0}
        return out

    def _patches(self, vols: np.ndarray, given: dict[str, float] | None):
        """Patch radius and profile of each tracked contact, by combviz.wear.analyse's rule."""
        radii, profiles = [], []
        for j, tr in enumerate(self.tracked):
            crown = tr.crown and tr.patch_radius_m is None
            profiles.append("paraboloid" if crown else "ellipsoid")
            if given is not None and tr.name in given:
                radii.append(float(given[tr.name]))
                continue
            comp = tr.component
            depth = geo.depth_from_volume(float(vols[j]), comp) or 0.0
            if tr.patch_radius_m is not None:
                a = tr.patch_radius_m
            elif crown and depth > 0:
                a = math.sqrt(2.0 * comp.crown_radius_m * depth)
            elif comp is not None and comp.footprint_area_m2 is not None:
                a = math.sqrt(comp.footprint_area_m2 / math.pi)
            else:
                ct = self.design.contacts[tr.name]
                mean_load = self._load_sum[j] / max(self._load_n, 1)
                a = geo.hertz_radius(self.design, ct, mean_load) or DEFAULT_PATCH_RADIUS_M
            radii.append(a)
        return radii, profiles


def _clipped(depth_m, comp):
    """A depth as the part can show it: at most the component's ``part_size_m`` (worn through)."""
    size = getattr(comp, "part_size_m", None)
    return depth_m if depth_m is None or size is None else min(depth_m, size)
