"""Slip share and fretting energy of every contact of a run, beside (never inside) Archard.

* **slip share**: the share of the steady window's steps in which the contact slid grossly
  (slip speed > 0 under load), counted every step by the engine (``AC_SLIP`` / ``AC_N``).
* **fretting energy per cycle**: inside a contact that stays stuck the Hertz circle still
  micro-slips in an annulus; its dissipation per cycle is Mindlin-Deresiewicz's
  (``combviz.laws.fretting``).  For each cycle of the steady window in which the contact never
  slid (the engine's per-cycle ``AC_SLIP`` is 0), Q* is half the range of its sampled friction
  force along the direction it varies most, N the cycle's mean sampled load, mu the static
  coefficient (the stick limit mu_s N the engine applies), k_t = 8 G* a(N) = ``CP_KTM`` N^(1/3)
  (the contact's own Mindlin stiffness, without the structure in series, which stores energy
  but dissipates none).  The window's figure is the sum over its stuck cycles divided by the
  number of cycles (a cycle with gross slip dissipates mu N V_slip, the friction power, and
  adds nothing here).  Contacts with a fixed stick stiffness (no Hertz contact: CP_KTM = 0)
  have no fretting energy (None).

The force amplitude comes from the sampled series (20 samples per cycle of the highest load
harmonic by default): at 20 samples per cycle half the sampled range of a sine is low by at
most 1 - cos(pi/20) = 1.2 %, W by at most 3.7 % (W ~ Q*^3).  A multi-harmonic force is
taken by its largest loop per cycle (its range), not by a rainflow count of smaller loops.
"""

from __future__ import annotations

import math

import numpy as np

from combviz.engine import kernel as K
from combviz.laws import fretting as fl


_MEMO_INPUTS = ("acc", "cycles", "t_s", "contacts", "contact_params", "dt_s", "cycle_s",
                "window_start_s")


def contact_fretting(res) -> list[dict]:
    """Per contact (in ``res.contact_names`` order): ``slip_share`` (-), ``stuck_cycles``,
    ``window_cycles``, ``fretting_energy_per_cycle_j`` (J per cycle, window mean; None without
    a Mindlin contact), ``fretting_power_w`` (W = J per cycle / cycle_s),
    ``fretting_q_amplitude_n`` (mean Q* over the stuck cycles, N).

    A run's wear analysis and its summary each ask for these (four times for one run's
    figures); they are computed once per Results and remembered on it, as long as every input
    is the same object (a copy of each row is returned, so a caller may change its own)."""
    key = tuple(id(getattr(res, a, None)) for a in _MEMO_INPUTS)
    memo = getattr(res, "__dict__", {}).get("_contact_fretting_memo")
    if memo is not None and memo[0] == key:
        return [dict(r) for r in memo[1]]
    rows = _contact_fretting(res)
    try:
        # the inputs are held beside the key: an id is only unique while its object lives
        res.__dict__["_contact_fretting_memo"] = (
            key, [dict(r) for r in rows], tuple(getattr(res, a, None) for a in _MEMO_INPUTS))
    except AttributeError:  # no instance dict (slots): computed every time
        pass
    return rows


def _contact_fretting(res) -> list[dict]:
    acc = res.acc
    nc = acc.shape[0]
    n = np.maximum(acc[:, K.AC_N], 1.0)
    share = acc[:, K.AC_SLIP] / n if acc.shape[1] > K.AC_SLIP else np.full(nc, np.nan)
    cyc = res.cycles
    ncyc = cyc.shape[0] if cyc.ndim == 3 and cyc.shape[2] > K.AC_SLIP else 0
    cp = getattr(res, "contact_params", None)
    t = np.asarray(res.t_s)
    half = 0.5 * res.dt_s
    # the window's complete cycles (a run's cycle array may hold more slots than it filled)
    steps_per_cycle = res.cycle_s / res.dt_s
    full = [c for c in range(ncyc) if cyc[c, 0, K.AC_N] >= 0.98 * steps_per_cycle] if nc else []
    sel = []
    for c in range(ncyc):
        t0 = res.window_start_s + c * res.cycle_s - half
        sel.append(np.nonzero((t >= t0) & (t < t0 + res.cycle_s))[0])
    ft = res.friction_force_n
    load = res.load_n
    out = []
    for i in range(nc):
        row = {"slip_share": float(share[i]), "stuck_cycles": 0, "window_cycles": len(full),
               "fretting_energy_per_cycle_j": None, "fretting_power_w": None,
               "fretting_q_amplitude_n": None}
        ktm = float(cp[i, K.CP_KTM]) if cp is not None else 0.0
        mu = float(cp[i, K.CP_MUS]) if cp is not None else 0.0
        energies, amps = [], []
        stuck = []  # (cycle, its mean normal load) of the stuck cycles that dissipate
        for c in full:
            if cyc[c, i, K.AC_SLIP] > 0 or len(sel[c]) < 4:
                continue
            ld = load[sel[c], i]
            if not (ld > 0).all():  # lifted off in the cycle: not a stuck Hertz contact
                continue
            row["stuck_cycles"] += 1
            if ktm <= 0.0 or mu <= 0.0:
                continue
            stuck.append((c, float(ld.mean())))
        qs = _cycle_amplitudes([ft[sel[c], i] for c, _ in stuck])
        for (_, nn), q in zip(stuck, qs, strict=True):
            q = min(q, mu * nn * (1.0 - 1e-9))  # stuck at every step: at the limit at most
            energies.append(_md_energy_j(q, nn, mu, ktm * nn ** (1.0 / 3.0)))
            amps.append(q)
        if ktm > 0.0 and mu > 0.0 and full:
            e = float(np.sum(energies)) / len(full) if energies else 0.0
            row["fretting_energy_per_cycle_j"] = e
            row["fretting_power_w"] = e / res.cycle_s
            row["fretting_q_amplitude_n"] = float(np.mean(amps)) if amps else None
        out.append(row)
    return out


def _cycle_amplitudes(forces: list[np.ndarray]) -> list[float]:
    """``fl.cycle_amplitude_n`` of each cycle's force (n, 3), the SVDs of equal-length cycles
    in one stacked call (LAPACK's routine on each matrix, as one call per cycle made it)."""
    out: list[float | None] = [None] * len(forces)
    by_len: dict[int, list[int]] = {}
    for j, f in enumerate(forces):
        if f.ndim != 2 or len(f) < 2:
            out[j] = fl.cycle_amplitude_n(f)
        else:
            by_len.setdefault(f.shape, []).append(j)
    for js in by_len.values():
        d = np.stack([forces[j] - forces[j].mean(axis=0) for j in js])
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        for m, j in enumerate(js):
            p = d[m] @ vt[m, 0]
            out[j] = 0.5 * float(p.max() - p.min())
    return out


def _md_energy_j(q: float, n: float, mu: float, kt: float) -> float:
    """``fl.mindlin_deresiewicz_energy_j`` of one cycle in Python floats (the same operations
    in the same order; numpy's scalar path calls the same libm ``pow``): NaN outside its
    domain, as there."""
    q = abs(q)
    lim = mu * n
    if not (n > 0 and mu > 0 and kt > 0 and q < lim):
        return math.nan
    x = q / lim
    y = 1.0 - x
    bracket = 1.0 - y ** (5.0 / 3.0) - (5.0 * x / 6.0) * (1.0 + y ** (2.0 / 3.0))
    w = 9.0 * lim ** 2 / (10.0 * (kt / 8.0)) * bracket
    return max(w, 0.0)


def combine(subs: list[dict]) -> dict:
    """A junction's (or group's) slip share (mean over its members with one) and fretting
    energy per cycle (sum for a junction's sub-contacts: see ``junction``)."""
    shares = [s["slip_share"] for s in subs if s.get("slip_share") is not None
              and not math.isnan(s["slip_share"])]
    es = [s["fretting_energy_per_cycle_j"] for s in subs
          if s.get("fretting_energy_per_cycle_j") is not None]
    return {"slip_share": float(np.mean(shares)) if shares else None,
            "fretting_energy_per_cycle_j": float(np.sum(es)) if es else None}


def group(junctions: list[dict]) -> dict:
    """A group's figures from its junctions': both means over the junctions (as its L·V)."""
    shares = [j["slip_share"] for j in junctions if j.get("slip_share") is not None]
    es = [j["fretting_energy_per_cycle_j"] for j in junctions
          if j.get("fretting_energy_per_cycle_j") is not None]
    return {"slip_share": float(np.mean(shares)) if shares else None,
            "fretting_energy_per_cycle_j": float(np.mean(es)) if es else None}


def group_fretting(res, contacts: list[dict] | None = None) -> dict[str, dict]:
    """Per contact group of a run: slip share and fretting energy per cycle, by junction
    (``combine`` over its loaded sub-contacts) then by group (``group``), as the L·V."""
    from combviz.figures import design_labels

    rows = contacts if contacts is not None else contact_fretting(res)
    names = list(res.contact_names)
    groups, junctions = design_labels(res.design, names)
    load = res.means()["mean_load_n"]
    by_j: dict[str, list] = {}
    gj: dict[str, str] = {}
    for i, _ in enumerate(names):
        by_j.setdefault(junctions[i], []).append((load[i], rows[i]))
        gj.setdefault(junctions[i], groups[i])
    by_g: dict[str, list] = {}
    for jn, subs in by_j.items():
        loaded = [r for ld, r in subs if ld > 0] or [r for _, r in subs]
        by_g.setdefault(gj[jn], []).append(combine(loaded))
    return {g: group(js) for g, js in by_g.items()}
