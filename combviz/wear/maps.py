"""Wear maps: worn depth on a grid of a body's surface, from the sampled contact points.

Each sampled instant of the steady window deposits its wear (rate * dt) over a contact patch
around the contact point (projected on the surface's u, v), with a Hertz-like elliptical
pressure distribution p ~ sqrt(1 - r^2/a^2) of radius a.  Each deposit is normalized on the
grid's own cell spacing (so a patch that lies inside the grid adds exactly its volume, however
coarse the cells); a patch smaller than a cell goes to the nearest cell; the part of a patch
off the grid is lost and reported (``volume_outside_m3``).  The contact's deposits are scaled
so that they total the contact's worn volume after the service hours; the map stores depth
(m) = volume per cell / cell area.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from combviz.fileio import json_safe, plain
from combviz.wear.geometry import Surface


def deposit(
    depth: np.ndarray, surface: Surface, uv: np.ndarray, volume: np.ndarray, radius_m: float,
    *, profile: str = "ellipsoid",
) -> float:
    """Add volumes ``volume`` (n,) m^3 at surface points ``uv`` (n, 2) m to ``depth`` (nu, nv)
    as depth (m), each spread over a patch of radius ``radius_m`` with the ``profile``
    "ellipsoid" (Hertz-like, sqrt(1 - r^2/a^2)) or "paraboloid" (1 - r^2/a^2: a crowned surface
    worn flat).  Returns the volume that fell off the grid (m^3)."""
    nu, nv = surface.cells
    su, sv = surface.size
    du, dv = su / nu, sv / nv
    area = du * dv
    uv = np.asarray(uv, float)
    vol = np.asarray(volume, float)
    keep = vol > 0
    uv, vol = uv[keep], vol[keep]
    if len(vol) == 0:
        return 0.0
    period = surface.period_u
    if period is not None:
        uv = uv.copy()
        uv[:, 0] = (uv[:, 0] + 0.5 * period) % period - 0.5 * period
    # merge instants at (nearly) the same point: 1e-3 of a cell changes nothing visible
    q = 1e-3 * min(du, dv)
    key = np.round(uv / q).astype(np.int64)
    key, inv = np.unique(key, axis=0, return_inverse=True)
    vol = np.bincount(inv.ravel(), weights=vol, minlength=len(key))
    pts = key * q
    a = float(radius_m)
    outside = 0.0
    for (u, v), w in zip(pts, vol, strict=True):
        # virtual cell indices around the patch (may extend beyond the grid)
        fi0 = (u + 0.5 * su) / du - 0.5
        fj0 = (v + 0.5 * sv) / dv - 0.5
        i = np.arange(math.floor(fi0 - a / du) - 1, math.ceil(fi0 + a / du) + 2)
        j = np.arange(math.floor(fj0 - a / dv) - 1, math.ceil(fj0 + a / dv) + 2)
        uc = -0.5 * su + (i + 0.5) * du
        vc = -0.5 * sv + (j + 0.5) * dv
        r2 = ((uc - u) ** 2)[:, None] + ((vc - v) ** 2)[None, :]
        p = np.clip(1.0 - r2 / (a * a), 0.0, None)
        if profile != "paraboloid":
            p = np.sqrt(p)
        s = p.sum()
        if s <= 0.0:  # patch smaller than a cell and between centres: nearest cell
            i = np.array([int(round(fi0))])
            j = np.array([int(round(fj0))])
            p = np.ones((1, 1))
            s = 1.0
        cell_vol = w * p / s
        if period is not None:
            i = i % nu
        iin = (i >= 0) & (i < nu)
        jin = (j >= 0) & (j < nv)
        inside = cell_vol[np.ix_(iin, jin)]
        outside += float(w - inside.sum())
        if inside.size:
            np.add.at(depth, np.ix_(i[iin], j[jin]), inside / area)
    return max(outside, 0.0)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


def write_maps(result, path) -> Path:
    """Save ``result.maps`` (a WearResult, or its maps dict) to an .npz: for each map name N
    (a surface or a contact) arrays ``N__u_m`` (nu,), ``N__v_m`` (nv,), ``N__depth_m`` (nu, nv);
    ``names`` lists the map names, ``meta`` is a JSON string of each map's other fields (body,
    contacts, projection, origin and axes, volumes, patch radii)."""
    maps = result.maps if hasattr(result, "maps") else result
    path = Path(path)
    arrays: dict[str, np.ndarray] = {}
    meta = {}
    keys = []
    for name, m in maps.items():
        k = _safe(name)
        base = k
        n = 1
        while k in keys:
            n += 1
            k = f"{base}_{n}"
        keys.append(k)
        arrays[f"{k}__u_m"] = np.asarray(m["u_m"])
        arrays[f"{k}__v_m"] = np.asarray(m["v_m"])
        arrays[f"{k}__depth_m"] = np.asarray(m["depth_m"])
        meta[name] = {
            "key": k,
            **{kk: vv for kk, vv in m.items() if kk not in ("u_m", "v_m", "depth_m")},
        }
    arrays["names"] = np.array(list(maps), dtype=str)
    arrays["meta"] = np.array(json.dumps(json_safe(plain(meta))))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def read_maps(path) -> dict[str, dict]:
    """Load maps written by :func:`write_maps` back into {name: dict(u_m, v_m, depth_m, ...)}."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        out = {}
        for name in z["names"]:
            info = dict(meta[str(name)])
            k = info.pop("key")
            out[str(name)] = {
                "u_m": z[f"{k}__u_m"],
                "v_m": z[f"{k}__v_m"],
                "depth_m": z[f"{k}__depth_m"],
                **info,
            }
    return out
