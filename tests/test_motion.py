"""The split of rubbing velocities into the relative motions that make them (combviz.motion)."""

import numpy as np

from combviz.engine.kernel import CO_N
from combviz.engine.sim import simulate
from combviz.motion import COMPONENTS, group_rubbing_motion, rubbing_part_speeds, rubbing_parts
from combviz.design.load import load_design


def _short_run():
    design, _, _ = load_design("liner_tp_demo")
    run = design.run.model_copy(update={"duration_s": 0.06, "ramp_s": 0.02,
                                        "steady_window_s": 0.03})
    return design, simulate(design, run=run)


def _states(ns, pos=(0, 0, 0), vel=(0, 0, 0), omega=(0, 0, 0)):
    s = np.zeros((ns, 13))
    s[:, 0:3] = pos
    s[:, 6] = 1.0
    s[:, 7:10] = vel
    s[:, 10:13] = omega
    return s


def test_yaw_rubs_side_points_axially_and_not_the_top():
    """Closed form: body a yaws at w about z through the ring centre; on a ring of radius r in
    the y-z plane with radial normals the side point (0, r, 0) rubs at w*r along x, the top
    point (0, 0, r) not at all, and every part but yaw is zero."""
    w, r = 3.0, 0.178
    a = _states(4, omega=(0, 0, w))  # COM at the ring centre
    b = _states(4)
    centre = np.zeros(3)
    pts = np.broadcast_to(np.array([[0, r, 0], [0, 0, r]], float), (4, 2, 3))
    nrm = np.broadcast_to(np.array([[0, 1, 0], [0, 0, 1]], float), (4, 2, 3))
    parts = rubbing_parts(a, b, centre, pts, nrm)
    yaw = COMPONENTS.index("yaw (about z)")
    np.testing.assert_allclose(parts[yaw, :, 0], [[-w * r, 0, 0]] * 4, atol=1e-15)
    np.testing.assert_allclose(parts[yaw, :, 1], 0.0, atol=1e-15)
    others = np.delete(parts, yaw, axis=0)
    np.testing.assert_allclose(others, 0.0, atol=1e-15)


def test_translation_normal_to_a_contact_does_not_rub_it():
    """A relative velocity along a contact's normal is not rubbing; across it, it all is."""
    a = _states(3, vel=(0, 2e-3, 5e-4))
    b = _states(3)
    pts = np.zeros((3, 1, 3))
    nrm = np.broadcast_to(np.array([[0, 1, 0]], float), (3, 1, 3))
    parts = rubbing_parts(a, b, np.zeros(3), pts, nrm)
    np.testing.assert_allclose(parts[1], 0.0, atol=1e-15)  # lateral y is the normal
    np.testing.assert_allclose(parts[2, :, 0], [[0, 0, 5e-4]] * 3, atol=1e-15)


def test_parts_add_up_to_the_kernels_rubbing_velocity():
    """Independent of the kernel's contact geometry: the six parts, summed as vectors, give the
    rubbing velocity the kernel computed for every contact at every sample (to round-off)."""
    design, res = _short_run()
    m = res.window_mask()
    names = ["ground", *res.body_names]
    worst = 0.0
    for i, name in enumerate(res.contact_names):
        c = design.contacts[name]
        pts = res.point_world_m[m][:, [i]]
        nrm = res.contacts[m][:, [i], CO_N:CO_N + 3]
        centre = pts.reshape(-1, 3).mean(axis=0) + np.array([0.01, -0.02, 0.03])  # any point works
        sa = res.bodies[m, names.index(c.body_a)]
        sb = res.bodies[m, names.index(c.body_b)]
        parts = rubbing_parts(sa, sb, centre, pts, nrm)
        v = res.rubbing_velocity_m_s[m][:, [i]]
        scale = max(float(np.abs(v).max()), 1e-6)
        worst = max(worst, float(np.abs(parts.sum(axis=0) - v).max()) / scale)
        speeds = rubbing_part_speeds(sa, sb, centre, pts, nrm)  # the fast path: same sizes
        np.testing.assert_allclose(speeds, np.linalg.norm(parts, axis=-1), rtol=1e-7, atol=1e-12)
    assert worst < 1e-9  # the same float64 arithmetic in another order


def test_group_summary_names_the_largest_part():
    design, res = _short_run()
    rm = group_rubbing_motion(res)
    groups = {c.group or n for n, c in design.contacts.items()}
    assert set(rm) == groups
    for e in rm.values():
        parts = e["parts_m_s"]
        assert set(parts) == set(COMPONENTS)
        assert all(v >= 0 for v in parts.values())
        assert e["largest"] == max(parts, key=parts.get)
        assert e["pairs"] and all(len(p["bodies"]) == 2 for p in e["pairs"])
