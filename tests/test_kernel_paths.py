"""The step's faster paths (issue 23 item 1) hold the figures of the path they replaced.

``tests/data/kernel_ref_ms9e.npz`` was recorded from main at 8aa2159 (the commit before the
change: libm ``pow`` for the cube roots, kh^(-2/3) per step, open contacts through the solve's
bookkeeping, the old per-contact work layout) by running the MS9E baseline 0.1 s (ramp 0.02 s,
steady window 0.05 s) through the compiled C-API loop; its ``provenance`` entry says so.  The
same run on today's code must give the same figures to 1e-9 relative (of each quantity's
largest value): the window and per-cycle sums per junction (load, rubbing and slip speeds, L.V,
L.S (Archard's wear), power, indentation, slip share), the means, and in every kept sample the
body poses, the contacts' loads, friction forces, indentations, normals and points.

The sampled *rates* (body and rubbing velocities, slip velocity, friction power, the
accelerometers) are held to 2e-8 of their largest value: the new cube root and libm's
``pow(x, 1/3)`` differ by 1 ulp on half the MS9E's loads, and the stiff stick modes (k_t about
1e7 N/m on kilogram parts) turn a 1-ulp change of k_t into velocity changes of 1e-9 of the
largest velocity (measured: velocities 1.6e-9, slip 5.3e-9, power samples 1.1e-8; the sums
over the window 4.3e-10; positions 3.5e-15 relative).  A real change of the step (a law, a
state left set, a constant off) moves them by orders of magnitude more."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from combviz.engine import capi
from combviz.engine import kernel as K
from combviz.engine.sim import Simulation
from combviz.laws import normal as nl
from combviz.design.load import load_session

REF = Path(__file__).parent / "data" / "kernel_ref_ms9e.npz"
RTOL = 1e-9
RTOL_RATES = 2e-8


def _close(name, got, ref, rtol=RTOL):
    """|got - ref| <= rtol x the quantity's largest |value| (and of |ref| where larger)."""
    got, ref = np.asarray(got, float), np.asarray(ref, float)
    assert got.shape == ref.shape, (name, got.shape, ref.shape)
    scale = np.abs(ref).max() if ref.size else 0.0
    bad = np.abs(got - ref) > rtol * np.maximum(np.abs(ref), scale)
    assert not bad.any(), (f"{name}: {int(bad.sum())} values differ by more than {rtol} relative,"
                           f" worst {np.abs(got - ref).max():.3g} of {scale:.3g}")


@pytest.mark.skipif(capi.functions() is None,
                    reason=f"C path unavailable: {capi.unavailable_reason()}")
def test_ms9e_run_holds_the_figures_recorded_from_the_old_path():
    ref = np.load(REF)
    assert "8aa2159" in str(ref["provenance"])
    s = load_session("sessions/ms9e_baseline.toml")
    d = s.design
    run = d.run.model_copy(update={"duration_s": 0.1, "ramp_s": 0.02, "steady_window_s": 0.05,
                                   "stop_when_steady": False})
    sim = Simulation(d, design_file=str(s.design_path))
    try:
        assert sim._c is not None, sim.capi_reason
        r = sim.run(run)
    finally:
        sim.close()
    assert r.steps == int(ref["steps"]) == 2000
    every = int(ref["sample_every"])  # the reference keeps every 4th sample
    bodies, contacts = r.bodies[::every], r.contacts[::every]
    np.testing.assert_array_equal(r.t_s[::every], ref["t_s"])
    # poses (micron motions) and velocities, each column group on its own scale
    _close("positions", bodies[:, :, :3], ref["bodies"][:, :, :3])
    _close("quaternions", bodies[:, :, 3:7], ref["bodies"][:, :, 3:7])
    _close("velocities", bodies[:, :, 7:10], ref["bodies"][:, :, 7:10], RTOL_RATES)
    _close("angular velocities", bodies[:, :, 10:], ref["bodies"][:, :, 10:], RTOL_RATES)
    cols = {"indentation": (K.CO_DELTA, 1, RTOL), "load": (K.CO_FN, 1, RTOL),
            "normal": (K.CO_N, 3, RTOL), "point": (K.CO_P, 3, RTOL),
            "friction force": (K.CO_FT, 3, RTOL), "point in a": (K.CO_PA, 3, RTOL),
            "point in b": (K.CO_PB, 3, RTOL), "rubbing velocity": (K.CO_V, 3, RTOL_RATES),
            "slip velocity": (K.CO_S, 3, RTOL_RATES),
            "friction power": (K.CO_POW, 1, RTOL_RATES)}
    for name, (c, w, tol) in cols.items():
        _close(name, contacts[:, :, c:c + w], ref["contacts"][:, :, c:c + w], tol)
    assert np.abs(ref["contacts"][:, :, K.CO_FN]).max() > 100  # a loaded assembly
    assert (ref["contacts"][-1, :, K.CO_FN] <= 0).any()  # with open contacts among them
    for k in range(K.NAC):  # window sums per junction (load, speeds, L.V, L.S (wear), ...)
        _close(f"window sum {k}", r.acc[:, k], ref["acc"][:, k])
        _close(f"cycle sums {k}", r.cycles[:, :, k], ref["cycles"][:, :, k])
    _close("accelerometers", r.accel_m_s2[::every], ref["accel"], RTOL_RATES)
    for key, v in r.means().items():
        if f"mean__{key}" in ref:
            _close(key, v, ref[f"mean__{key}"])


def test_cube_root_within_4_ulp_of_numpys():
    """The kernel's own cube root against numpy's (libm's cbrt, within 1 ulp of the root):
    within 4 ulp over 400 decades, exact on perfect cubes; libm's ``pow(x, 1/3)`` for the
    non-positive and out-of-range inputs."""
    rng = np.random.default_rng(23)
    xs = np.concatenate([10.0 ** rng.uniform(-200, 200, 20000), 10.0 ** rng.uniform(-4, 6, 20000),
                         [1.0, 2.0, 3.0, 0.5, 1e-200, 1e200]])
    got = np.array([nl.cbrt_pos(x) for x in xs])
    ulp = np.abs(got - np.cbrt(xs)) / np.spacing(np.cbrt(xs))
    assert ulp.max() <= 4.0, (ulp.max(), xs[ulp.argmax()])
    k = np.arange(1.0, 3000.0)
    assert all(nl.cbrt_pos(c) == x for c, x in zip(k ** 3, k))
    assert nl.cbrt_pos(0.0) == 0.0 and nl.cbrt_pos(-8.0) == 0.0
    assert nl.cbrt_pos(1e305) == pytest.approx(1e305 ** (1 / 3), rel=1e-15)
    assert nl.cbrt_pos(2.6e263) == pytest.approx(2.6e263 ** (1 / 3), rel=1e-15)
    assert nl.cbrt_pos(1e-310) == pytest.approx(np.cbrt(1e-310), rel=1e-12)


def test_hertz_series_with_its_constant_is_the_law():
    """The kernel's Hertz-in-series law with kh^(-2/3) given is the law with kh: the same
    force, and the force solves delta = (F/kh)^(2/3) + F/ks (checked in numpy's powers)."""
    for kh, ks in ((2e10, 1e7), (5e9, 3e8), (1e11, 2e6)):
        for d in (1e-7, 3e-6, 2e-5, 1e-4):
            f = nl.hertz_series_k23(d, 0.0, kh ** (-2.0 / 3.0), ks, 0.0)
            assert f == nl.hertz_series_scalar(d, 0.0, kh, ks, 0.0)
            assert (f / kh) ** (2.0 / 3.0) + f / ks == pytest.approx(d, rel=1e-10)


def test_bench_figures_are_medians_of_the_repeats_with_their_spread():
    from combviz.bench import summarize

    runs = [{"step_us": 30.0, "kernel_us": 9.0}, {"step_us": 20.0, "kernel_us": 12.0},
            {"step_us": 25.0, "kernel_us": 7.0, "read_us": 4.0}, {"step_us": 90.0, "kernel_us": 8.0}]
    out = summarize(runs)
    assert out["step_us"] == 27.5 and out["kernel_us"] == 8.5  # medians, not means or firsts
    assert "read_us" not in out  # a figure not taken in every repeat is not summarized
    assert out["repeats"]["step_us"] == [30.0, 20.0, 25.0, 90.0]
    assert out["spread"] == {"step_us": [20.0, 90.0], "kernel_us": [7.0, 12.0]}


def test_bench_json_reports_every_repeat():
    import json
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "combviz.cli", "bench", "--json", "--steps", "300",
                        "--repeat", "3"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["repeat"] == 3
    keys = ["step_us", "python_step_us", "bare_python_step_us"]
    if data["c_api"]:
        keys += ["read_us", "kernel_us", "joints_us", "apply_us", "pybullet_step_us"]
    for k in keys:
        vals = data["repeats"][k]
        assert len(vals) == 3 and all(v > 0 for v in vals), k
        assert data[k] == round(sorted(vals)[1], 2), k
        assert data["spread"][k] == [min(vals), max(vals)], k
    assert data["realtime_factor"] == round(5e-5 * 1e6 / data["step_us"], 3)
