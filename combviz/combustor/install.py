"""The installed state of a combustor: where its parts sit under gravity and the static loads.

Before the dynamics the assembly is settled (``Simulation.settle``: damped relaxation to the
static equilibrium under gravity and the static loads), so each design's own sag — a heavier TP
on its supports, a liner resting on the fuel nozzle and hanging in its hula fingers — is part of
its physics, and the run starts from rest in that state. What the declared geometry means:

* **misalignment offsets are geometric**, in the assembly frame, as the drawings and the casing
  give them: the TP bore against the TP's own support points (``tp_bore_offset_m``, a feature of
  the TP), the fuel nozzle against the stops (``fuel_nozzle_offset_m``, both on the casing), the
  TP against the first-stage nozzle at the aft mount. They are not relative to any part's sag,
  so one number is one physical misalignment in every design. The *installed* hula offset (TP
  bore axis from the liner's finger-ring centre, the concentricity a field check sees) is an
  outcome: it carries the liner's aft weight on the fingers and cannot be chosen. It is
  reported (``meta.installed.hula_offset_m``), as are the installed loads of every contact
  group (``group_loads_n``: the fuel nozzle's, the stops'...).
* **stop clearances are installed gaps**: the fore-aft (rebound) and lateral clearances are set
  and checked with the liner in place, so each stop face is shimmed until its installed gap is
  the declared clearance (to 0.05 µm); a face the sag would close is opened to its clearance.

While settling, the junctions that rub in service are frictionless (the 175 Hz micro-slip
relieves their friction of the static loads, so the static loads go where the stiffnesses send
them, not where the assembly order left them); the floating seals keep their friction (pressed on
by static pressure, it is their only restraint along the seal at a side can).
"""

from __future__ import annotations

import math

import numpy as np

HULA_GROUPS = ("hula_top", "hula_side", "hula_bottom", "hula_oblique")
# while settling, junctions that rub in service (175 Hz micro-slip relieves their friction of the
# static loads) are frictionless; the floating seals, pressed on by static pressure and sliding
# little, keep theirs (without it a seal has no lateral restraint at a side can)
FRICTIONLESS_GROUPS = ("liner_stops", "nozzle_liner", *HULA_GROUPS)
TOL_M = 5e-8
MAX_ITER = 8
# Shim iterations before the liner's roll is held (when its roll moment is what stays unbalanced):
# at a side can gravity's part across the liner puts a moment about its axis on it (the
# frictionless supports' lines of action miss the axis by the misalignments), and while settling
# nothing restrains that roll but the lateral stops, which the shims open: the liner creeps round
# at the rate the settle's damping allows and the shims chase it (no installed state exists with
# every face at its clearance).  In service the rubbing junctions' friction holds that moment (a
# few mN m against their N m of friction capacity), so the solve holds the roll and reports the
# moment held (``roll_moment_held_n_m``).  Cans that converge before (on the MS9E the top and
# bottom cans, where the moment vanishes by symmetry, and cans 2, 3, 13, 14, in 2 or 3
# iterations) and cans whose unbalanced moment is not mostly a roll are solved exactly as
# without the hold.
HOLD_AFTER = 2
ROLL_BODY = "liner"
# the template keys that place each contact group: an interference of a generated contact, as
# assembled or while settling, is reported against these (the user never wrote 'finger_07')
GROUP_KEYS = {
    "hula": ("misalignment.liner_tp_offset_m", "misalignment.tp_bore_offset_m",
             "misalignment.liner_tp_tilt_rad", "hula"),
    "nozzle_liner": ("misalignment.fuel_nozzle_offset_m", "collar"),
    "liner_stops": ("stops",),
    "floating_seal": ("misalignment.tp_nozzle_offset_m", "misalignment.tp_nozzle_tilt_rad",
                      "floating_seals"),
}
# and what loads them while settling: the weights of the bodies it joins, the static loads
BODY_KEYS = {"liner": "liner.mass_kg", "tp": "transition_piece.mass_kg",
             "tp_mid": "transition_piece.mass_kg", "tp_aft": "transition_piece.mass_kg",
             **{f"tp_{k}": "transition_piece.mass_kg" for k in (2, 3)},
             "outer_seal": "floating_seals.outer.mass_kg",
             "inner_seal": "floating_seals.inner.mass_kg"}


def cause_keys(contact: dict, *, settling: bool) -> list[str]:
    """Template key paths that can cause an interference of the generated ``contact`` (raw):
    those placing it and, while settling, those loading it."""
    g = str(contact.get("group") or "")
    keys = list(GROUP_KEYS.get("hula" if g.startswith("hula") else g, ()))
    if settling:
        keys += [BODY_KEYS[b] for b in (contact.get("body_a"), contact.get("body_b"))
                 if b in BODY_KEYS]
        keys += [f"operating_point.f{k}_static_n" for k in (1, 2, 3)]
    return keys


def _faces(raw: dict) -> list[str]:
    return [n for n, c in raw["contacts"].items()
            if c.get("group") == "liner_stops" and "clearance_m" in c]


def _fingers(raw: dict) -> list[str]:
    return [n for n, c in raw["contacts"].items() if c.get("group") in HULA_GROUPS]


def apply_shims(raw: dict, face_shim_m: dict[str, float]) -> dict:
    """A copy of the design dict with each stop face's ground sphere moved away from the liner's
    by its shim (the gap grows by the shim)."""
    out = dict(raw)
    contacts = {n: dict(c) for n, c in raw["contacts"].items()}
    for n, s in face_shim_m.items():
        a = np.asarray(contacts[n]["a"]["center_m"], float)
        b = dict(contacts[n]["b"])
        cb = np.asarray(b["center_m"], float)
        b["center_m"] = (cb - s * (a - cb) / np.linalg.norm(a - cb)).tolist()
        contacts[n]["b"] = b
    out["contacts"] = contacts
    return out


def hula_offset_m(sim, raw: dict) -> np.ndarray:
    """Installed offset (y, z) of the TP bore axis from the liner's finger-ring centre, in the
    hula plane, in the liner's frame."""
    f = raw["contacts"][_fingers(raw)[0]]
    ring = np.array([raw["meta"]["hula_plane_x_m"], 0.0, 0.0])
    r_l, p_l = sim.body_frame("liner")
    r_t, p_t = sim.body_frame("tp")
    ring_w = p_l + r_l @ ring
    bp_w = p_t + r_t @ np.asarray(f["b"]["point_m"], float)
    ax_w = r_t @ np.asarray(f["b"]["axis"], float)
    ax_w /= np.linalg.norm(ax_w)
    closest = bp_w + ax_w * float((ring_w - bp_w) @ ax_w)
    rel = r_l.T @ (closest - ring_w)
    return rel[1:]


def installed_contacts(sim, raw: dict) -> tuple[dict[str, float], dict[str, float]]:
    """The installed gap of every stop face with a clearance (negative: closed), and each contact
    group's total normal load (N)."""
    from combviz.engine import kernel as K

    sim.read_states()
    sim.compute()
    names = list(raw["contacts"])
    gaps = {n: -float(sim.co[names.index(n), K.CO_DELTA]) for n in _faces(raw)}
    loads: dict[str, float] = {}
    for i, n in enumerate(names):
        g = raw["contacts"][n].get("group") or n
        loads[g] = loads.get(g, 0.0) + float(sim.co[i, K.CO_FN])
    return gaps, loads


def install(raw: dict, *, design_file: str = "<design>") -> dict:
    """The design dict (raw, from ``build_design``) with its stop faces shimmed so that the
    installed gaps are the declared clearances, and ``settle`` set to start from that state.
    ``meta.installed`` records the shims, the residual, each body's sag, the installed hula
    offset and each contact group's installed load (e.g. the fuel nozzle's)."""
    from combviz.engine.sim import Simulation
    from combviz.design.model import Design

    clearances_m = {n: float(raw["contacts"][n]["clearance_m"]) for n in _faces(raw)}
    faces = {n: 0.0 for n in _faces(raw)}
    present = {c.get("group") for c in raw["contacts"].values()}
    settle = {**raw.get("settle", {}), "enabled": True,
              "frictionless_groups": [g for g in FRICTIONLESS_GROUPS if g in present]}
    history = []
    state = None
    held_at = None
    roll = 0.0
    for it in range(MAX_ITER + HOLD_AFTER):
        cur = apply_shims(raw, faces)
        cur["settle"] = {**settle, **(state or {})}
        sim = Simulation(Design.model_validate(cur), design_file=design_file)
        try:
            off = hula_offset_m(sim, cur)
            gaps, loads = installed_contacts(sim, cur)
            info = sim.installed
            bodies, joints = sim.state_of_bodies()
            moment = sim.residual_moment_n_m.get(ROLL_BODY)
            if moment is not None:
                axis = sim.roll_axis(ROLL_BODY)
                roll = float(moment @ axis)
        finally:
            sim.close()
        state = {"initial": bodies, "initial_joints": joints}
        err_f = {n: clearances_m[n] - g for n, g in gaps.items()}
        worst = max([abs(e) for e in err_f.values()], default=0.0)
        history.append(worst)
        if worst < TOL_M:
            break
        if held_at is None and it + 1 == HOLD_AFTER and moment is not None \
                and abs(roll) >= 0.5 * float(np.linalg.norm(moment)):
            held_at = it + 1  # the roll is what stays unbalanced: hold it from here on
            settle["hold_roll"] = [ROLL_BODY]
        for n, e in err_f.items():
            faces[n] += e
        if held_at is None and it + 1 >= MAX_ITER:
            break
    cur["settle"] = {**settle, **state}
    disp = info["com_displacement_m"]
    cur["meta"] = {**cur["meta"], "installed": {
        "iterations": len(history), "worst_error_m": history[-1], "converged": history[-1] < TOL_M,
        "hula_offset_m": off.tolist(), "group_loads_n": loads,
        "face_shims_m": faces, "residual_ratio": info["residual_ratio"],
        "settle_converged": info["converged"],
        "settle_steps": info["steps"],
        "com_displacement_m": disp,
        "transverse_displacement_m": {b: float(math.hypot(*v[1:])) for b, v in disp.items()},
    }}
    if held_at is not None:  # the liner's roll held from this shim iteration on, and the
        # moment about its axis that the hold carries (N m)
        cur["meta"]["installed"].update({"roll_held_from_iteration": held_at,
                                         "roll_moment_held_n_m": roll})
    return cur
