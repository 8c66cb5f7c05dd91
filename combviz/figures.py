"""One source of truth for the figures of a contact group: L, V, L·V per junction, then per
group, from the contacts' window means -- and the same reduction applied to sampled time series
(the browser chart), so that a chart's mean over a window is the table's value over it.

* **junction** (the contacts sharing ``junction``; by default a contact alone): load = the sum
  of its sub-contacts' mean loads, L·V = the sum of their mean L·V_slip (``mean_lv_w``: V is
  the **slip** (sliding) velocity, Archard's V; a stuck contact adds 0),
  V_slip = L·V / L (``mean_slip_velocity_m_s``, the load-weighted sliding velocity: the speed
  that, times the load, gives the junction's wear driver).  Beside it, clearly named, the
  relative velocity of the contact points (elastic stick deflection included, what an
  accelerometer-level reading gives): ``mean_l_rubbing_v_w`` = sum of L·V_rub and
  ``mean_rubbing_velocity_m_s`` = L·V_rub / L.
  A junction whose sub-contacts never carry load in the window is **open**: it has no rubbing
  velocity (None), only a gap.
* **group** (contact ``group``; default the junction): the means over its junctions of L,
  L·V (= L·V_slip) and L·V_rub (an open junction counts with L = L·V = 0: it shares none of the load); V is the mean over
  its closed junctions (None when every junction is open: the group is open).
* **contact**: a contact that never carries load in the window is open (``contact_state``):
  the tangential velocity of two surfaces that do not touch is no rubbing velocity, and is
  shown nowhere.

``group_series`` is the chart's reduction of sampled per-contact load and rubbing speed:
per junction L_j(t) = sum of its contacts' loads and (L V)_j(t) = sum of L_i(t) |v_i(t)|; the
group's load series is the mean of L_j(t) over the junctions and its velocity series the mean
over the closed junctions of (L V)_j(t) / mean_t L_j -- the load-weighted rubbing velocity,
whose time mean over the chart's samples is exactly the table's V computed from those samples.

Pure functions of arrays and names: no simulation imports.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

OPEN = "open"
CLOSED = "closed"
# the state a contact or junction has when it carried load at some time of the window


def is_open(mean_load_n) -> bool:
    """A contact (or junction) that never carried load over the window: its mean load is 0
    (loads are never negative, so a zero mean is zero at every step)."""
    return mean_load_n is None or not (float(mean_load_n) > 0.0)


def contact_state(mean_load_n) -> str:
    return OPEN if is_open(mean_load_n) else CLOSED


def junction_values(names: Sequence[str], groups: Sequence[str], junctions: Sequence[str],
                    mean_load_n, mean_lv_w, mean_ls_w=None) -> dict[str, dict]:
    """Per junction (in first-seen order): group, contacts, open contacts, mean load (sum),
    state, and from the contacts' mean L·V_rub (``mean_lv_w``, the engine's L·V on the rubbing
    velocity) and mean L·V_slip (``mean_ls_w``; when None, taken equal to L·V_rub):
    ``mean_lv_w`` = sum of L·V_slip (the wear driver), ``mean_l_slip_w`` the same,
    ``mean_l_rubbing_v_w`` = sum of L·V_rub, V_slip = L·V_slip / L and V_rub = L·V_rub / L
    (None when open)."""
    mean_ls_w = mean_lv_w if mean_ls_w is None else mean_ls_w
    out: dict[str, dict] = {}
    for i, name in enumerate(names):
        j = out.setdefault(junctions[i], {"group": groups[i], "contacts": [],
                                          "open_contacts": [], "mean_load_n": 0.0,
                                          "mean_lv_w": 0.0, "mean_l_slip_w": 0.0,
                                          "mean_l_rubbing_v_w": 0.0})
        j["contacts"].append(name)
        load = float(mean_load_n[i])
        if is_open(load):
            j["open_contacts"].append(name)
        j["mean_load_n"] += max(load, 0.0)
        j["mean_lv_w"] += float(mean_ls_w[i])
        j["mean_l_slip_w"] += float(mean_ls_w[i])
        j["mean_l_rubbing_v_w"] += float(mean_lv_w[i])
    for j in out.values():
        load = j["mean_load_n"]
        closed = not is_open(load)
        j["state"] = CLOSED if closed else OPEN
        j["mean_rubbing_velocity_m_s"] = j["mean_l_rubbing_v_w"] / load if closed else None
        j["mean_slip_velocity_m_s"] = j["mean_l_slip_w"] / load if closed else None
    return out


def combine_junctions(js: Sequence[dict]) -> dict:
    """A group's L, V, L·V (and slip velocity) from its junctions' (see the module doc)."""
    closed = [j for j in js if not is_open(j["mean_load_n"])]
    n_contacts = sum(len(j.get("contacts") or [1]) for j in js)
    n_open = sum(len(j.get("open_contacts") or ()) for j in js)

    def vmean(key):
        vals = [j[key] for j in closed if j.get(key) is not None]
        return float(np.mean(vals)) if vals else None

    return {
        "mean_load_n": float(np.mean([max(j["mean_load_n"], 0.0) for j in js])) if js else 0.0,
        "mean_rubbing_velocity_m_s": vmean("mean_rubbing_velocity_m_s"),
        "mean_lv_w": float(np.mean([j["mean_lv_w"] for j in js])) if js else 0.0,
        "mean_slip_velocity_m_s": vmean("mean_slip_velocity_m_s"),
        "mean_l_rubbing_v_w": (float(np.mean([j.get("mean_l_rubbing_v_w", j["mean_lv_w"])
                                              for j in js])) if js else 0.0),
        "junctions": len(js),
        "open_junctions": len(js) - len(closed),
        "contacts": n_contacts,
        "open_contacts": n_open,
        "state": OPEN if not closed else CLOSED,
        "averaged_over": "junctions",
    }


def group_values_of(names: Sequence[str], groups: Sequence[str], junctions: Sequence[str],
                    mean_load_n, mean_lv_w, mean_ls_w=None) -> dict[str, dict]:
    """Per group (in first-seen order): see the module doc."""
    js = junction_values(names, groups, junctions, mean_load_n, mean_lv_w, mean_ls_w)
    by_group: dict[str, list[dict]] = {}
    for j in js.values():
        by_group.setdefault(j["group"], []).append(j)
    return {g: combine_junctions(v) for g, v in by_group.items()}


def design_labels(design, names: Sequence[str]) -> tuple[list[str], list[str]]:
    """(group, junction) of each contact, as the wear analysis and the table take them."""
    groups, junctions = [], []
    for n in names:
        c = design.contacts[n]
        junctions.append(c.junction or n)
        groups.append(c.group or (c.junction or n))
    return groups, junctions


def group_values(res) -> dict[str, dict]:
    """Per group L, V, L·V of a run (``Results``) over its steady window, from the engine's
    exact every-step window means."""
    m = res.means()
    names = list(res.contact_names)
    groups, junctions = design_labels(res.design, names)
    return group_values_of(names, groups, junctions, m["mean_load_n"], m["mean_lv_w"],
                           m["mean_ls_w"])


def group_series(load_n: np.ndarray, speed_m_s: np.ndarray, groups: Sequence[str],
                 junctions: Sequence[str], group: str) -> tuple[np.ndarray, np.ndarray]:
    """The chart's (load (n,), velocity (n,)) series of ``group`` from sampled per-contact
    load (n, nc) and rubbing speed (n, nc) (see the module doc).  The velocity series is all
    NaN (no velocity to show) when every junction of the group is open over the samples."""
    load_n = np.asarray(load_n, float)
    speed = np.asarray(speed_m_s, float)
    idx = [i for i, g in enumerate(groups) if g == group]
    n = load_n.shape[0]
    if not idx:
        return np.full(n, np.nan), np.full(n, np.nan)
    by_j: dict[str, list[int]] = {}
    for i in idx:
        by_j.setdefault(junctions[i], []).append(i)
    lj = np.stack([np.clip(load_n[:, c], 0, None).sum(axis=1) for c in by_j.values()], axis=1)
    lvj = np.stack([(np.clip(load_n[:, c], 0, None) * speed[:, c]).sum(axis=1)
                    for c in by_j.values()], axis=1)
    mean_l = lj.mean(axis=0)
    closed = mean_l > 0
    load = lj.mean(axis=1)
    if not closed.any():
        return load, np.full(n, np.nan)
    vel = (lvj[:, closed] / mean_l[closed]).mean(axis=1)
    return load, vel


def contact_series(load_n: np.ndarray, speed_m_s: np.ndarray, index: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """One contact's (load, rubbing speed) series; the speed is NaN where the contact carries
    no load (open: two surfaces that do not touch do not rub)."""
    load = np.asarray(load_n, float)[:, index]
    speed = np.asarray(speed_m_s, float)[:, index]
    return load, np.where(load > 0, speed, np.nan)


def steady_max(t_s, values, window_s) -> float | None:
    """The largest |value| inside the steady window (t0, t1) (not the start-up transient);
    None when no sample lies in it."""
    t = np.asarray(t_s, float)
    v = np.abs(np.asarray(values, float))
    if v.ndim == 2:
        v = np.linalg.norm(v, axis=1)
    if window_s is None:
        sel = np.ones(t.shape, bool)
    else:
        sel = (t >= window_s[0] - 1e-12) & (t <= window_s[1] + 1e-12)
    v = v[sel]
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else None
