"""The can ring's installed states (issue 23, item 3): a side can, where gravity across the can
puts a moment about the liner's axis that nothing restrains while settling but the open lateral
stops, installs at its declared clearances and in static equilibrium; the top and bottom cans are
solved exactly as before the roll hold existed."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from test_studies import BASELINE

# sha256 of the installed state (combviz.fileio.plain, sorted-key JSON) of cans 1 and 8, recorded
# from main at 292a4e3 (before the roll hold) on this machine's pybullet/numpy/numba
OLD_PATH_SHA256 = {
    1: "81521898e9d570f55d0ea272f41d5b1af8a7cc1974cb8e3ad1b22e23839c4cf4",
    8: "ecc702f3ca2088a9c542c64e0045e36063518a24a3eaaf652700f8d874b72b94",
}


def _installed(k: int, monkeypatch) -> dict:
    """The installed-state dict of can k of the MS9E ring, solved afresh (no cache)."""
    import combviz.combustor.install as inst
    from combviz.studies.evaluate import session_with

    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")
    got = {}
    solve = inst.install

    def capture(raw, **kw):
        got["state"] = solve(raw, **kw)
        return got["state"]

    monkeypatch.setattr(inst, "install", capture)
    session_with(BASELINE, {"installation.can_position": k})
    return got["state"]


def _sha(state: dict) -> str:
    from combviz.fileio import plain

    return hashlib.sha256(json.dumps(plain(state), sort_keys=True, allow_nan=True).encode()
                          ).hexdigest()


@pytest.mark.parametrize("k", [5, 10])
def test_a_side_can_installs_at_its_clearances_in_static_equilibrium(k, monkeypatch):
    """Cans 5 and 10 (3:26 and 7:43) were NOT VALID (flag not_settled): their shims never converged, because the
    liner crept round its axis while settling.  Now: every stop face's installed gap is its
    declared clearance to 0.05 µm, measured in the run's own settled state by the contact law's
    indentation; and the liner is in static equilibrium there, measured by one step from rest
    (a = F/m, alpha = I^-1 M with every law, joint and load of the design): its net force is
    below the settle's tolerance (1e-5 of its scale: the largest of its weight and the static
    loads), its moment across its axis below 1e-4 of its weight x its radius of gyration, and
    its moment about its axis is the moment the hold reports (to 1e-5 of weight x radius of
    gyration), which the hula fingers' friction holds many times over."""
    from combviz.engine import kernel as K
    from combviz.engine.sim import Simulation
    from combviz.design.model import Design

    state = _installed(k, monkeypatch)
    meta = state["meta"]["installed"]
    assert meta["converged"] and meta["settle_converged"], meta
    assert meta.get("roll_held_from_iteration") is not None  # the roll needed holding here
    held = meta["roll_moment_held_n_m"]
    design = Design.model_validate(state)
    g = np.asarray(design.gravity.vector_m_s2, float)
    assert abs(g[1]) > 5.0  # gravity across the can: a side can
    sim = Simulation(design, design_file="ms9e")
    try:
        names = list(state["contacts"])
        sim.read_states()
        sim.compute()
        faces = [n for n, c in state["contacts"].items()
                 if c.get("group") == "liner_stops" and "clearance_m" in c]
        assert len(faces) == 9
        for n in faces:
            gap = -float(sim.co[names.index(n), K.CO_DELTA])
            assert gap == pytest.approx(state["contacts"][n]["clearance_m"], abs=5e-8), n
        hula_n = sum(float(sim.co[i, K.CO_FN]) for i, n in enumerate(names)
                     if str(state["contacts"][n].get("group", "")).startswith("hula"))
        # the settle's own conditions: static loads on, dynamic loads off, the rubbing
        # junctions frictionless (combviz.engine.sim.Simulation.settle)
        cp = sim.world.arrays["cp"]
        off = [i for i, n in enumerate(names)
               if design.contacts[n].group in set(design.settle.frictionless_groups)]
        cp[off, K.CP_MUS] = 0.0
        cp[off, K.CP_MUK] = 0.0
        sim.sc[10], sim.sc[11], sim.sc[2] = 0.0, 1.0, 0.0
        f, _ = sim._residuals()
        info = next(i for i in sim.world.bodies if i.name == "liner")
        weight = info.mass_kg * float(np.linalg.norm(g))
        f_static = max([abs(ld.static_si()) * (ld.area_m2 if ld.kind == "pressure" else 1.0)
                        for ld in design.loads.values() if ld.kind != "torque"] + [1e-3])
        assert f[info.slot] < design.settle.tolerance * max(weight, f_static)
        moment = sim.residual_moment_n_m["liner"]
        axis = sim.roll_axis("liner")
        rg = float(np.sqrt(max(info.moments) / info.mass_kg))
        roll = float(moment @ axis)
        across = np.linalg.norm(moment - roll * axis)
        assert across < 1e-4 * weight * rg
        assert abs(roll - held) < 1e-5 * weight * rg, (roll, held)
        # the held moment against the fingers' friction: 0.1 x their load x a 0.1 m arm
        assert abs(held) < 0.1 * hula_n * 0.1
    finally:
        sim.close()


@pytest.mark.parametrize("k", [1, 8])
def test_top_and_bottom_cans_are_solved_as_before(k, monkeypatch):
    """The top and bottom cans (no moment about the liner's axis, by symmetry) converge before
    the hold is considered: their installed state is the old path's, bit for bit."""
    state = _installed(k, monkeypatch)
    assert "roll_held_from_iteration" not in state["meta"]["installed"]
    assert _sha(state) == OLD_PATH_SHA256[k]
