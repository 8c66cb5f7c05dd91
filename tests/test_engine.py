"""Engine behaviour: pluggable laws, divergence, interruption, outputs."""

import json
from pathlib import Path

import numpy as np
import pytest

from combviz.engine import kernel as K
from combviz.engine.sim import Simulation, simulate
from combviz.errors import InputError, SimulationError
from combviz.laws import friction, normal, registry
from combviz.outputs import write_outputs
from combviz.design.load import load_design, load_design_dict


def _short(raw, **run):
    raw["run"].update(run)
    return load_design_dict(raw, file=Path("test"))


@pytest.fixture
def custom_laws():
    calls = {"normal": 0, "friction": 0}

    def my_linear(delta, rate, params):
        calls["normal"] += 1
        return normal.linear(delta, rate, params)

    def my_bristle(fn, v, n, state, dt, params):
        calls["friction"] += 1
        return friction.bristle(fn, v, n, state, dt, params)

    registry.register_normal_law("my_linear", my_linear)
    registry.register_friction_law("my_bristle", my_bristle)
    yield calls
    registry.NORMAL_LAWS.pop("my_linear")
    registry.FRICTION_LAWS.pop("my_bristle")


def test_registered_laws_run_from_design_and_match_builtins(design_raw, custom_laws):
    raw = design_raw("liner_tp_demo")
    raw["run"].update(duration_s=0.06, ramp_s=0.02, steady_window_s=0.02)
    # friction.bristle is the explicit law (the built-in "bristle" is solved implicitly)
    raw["contacts"]["finger"]["friction"]["law"] = "bristle_explicit"
    ref = simulate(load_design_dict(raw, file=Path("t")))
    raw["contacts"]["finger"]["normal"]["law"] = "my_linear"
    raw["contacts"]["finger"]["friction"]["law"] = "my_bristle"
    res = simulate(load_design_dict(raw, file=Path("t")))
    assert custom_laws["normal"] > 1000 and custom_laws["friction"] > 1000
    m0, m1 = ref.means(), res.means()
    # same equations through the Python path: identical up to round-off
    np.testing.assert_allclose(m1["mean_load_n"], m0["mean_load_n"], rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(m1["mean_lv_w"], m0["mean_lv_w"], rtol=1e-5, atol=1e-9)


def test_builtin_law_cannot_be_replaced():
    with pytest.raises(ValueError, match="built-in"):
        registry.register_normal_law("hertz", normal.linear)


def test_divergence_names_contact_and_suggests_smaller_step(design_raw):
    raw = design_raw("liner_tp_demo")
    # collar contacts (no preload, so not caught before the run) 1e4x stiffer at dt = 1e-3:
    # dt*omega >> 2 once they engage; explicit integration blows up
    for c in ("collar_fwd", "collar_aft"):
        raw["contacts"][c]["normal"]["stiffness_n_per_m"] = 5e11
    d = _short(raw, duration_s=0.2, dt_s=1e-3, ramp_s=0.0, steady_window_s=0.05)
    with pytest.raises(SimulationError) as ei:
        simulate(d)
    msg = str(ei.value)
    assert "diverged" in msg and "smaller time step" in msg and "collar_" in msg


def test_time_step_beyond_stability_limit_rejected_before_running(design_raw):
    raw = design_raw("liner_tp_demo")
    raw["contacts"]["finger"]["normal"]["stiffness_n_per_m"] = 2e11  # preloaded: always engaged
    d = _short(raw, dt_s=1e-3)
    with pytest.raises(InputError) as ei:
        simulate(d)
    assert ei.value.key == "run.dt_s" and "finger_01" in str(ei.value)
    assert "dt_s below" in str(ei.value)


def test_interrupted_run_keeps_results(design_raw):
    raw = design_raw("oscillator")
    d = _short(raw, duration_s=1.0)
    sim = Simulation(d)

    def stop(s, k):
        if k == 50:
            raise KeyboardInterrupt

    res = sim.run(progress=None, on_sample=stop)
    sim.close()
    assert res.interrupted and len(res.t_s) == 51 and res.steps < 10000


def test_outputs_written_atomically(design_raw, tmp_path):
    raw = design_raw("liner_tp_demo")
    d = _short(raw, duration_s=0.06, ramp_s=0.02, steady_window_s=0.02)
    res = simulate(d)
    out = tmp_path / "run1"
    summ = write_outputs(res, out, session_name="t")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run1"]  # no leftovers
    data = json.loads((out / "summary.json").read_text())
    assert data["groups"]["finger"]["contacts"] == 44
    assert data == json.loads(json.dumps(summ))
    rows = (out / "contacts.csv").read_text().splitlines()
    assert len(rows) == 61 and rows[0].startswith("contact,group")
    ts = np.load(out / "timeseries.npz")
    assert ts["load_n"].shape == (len(res.t_s), 60)
    # writing again replaces the folder
    write_outputs(res, out, session_name="t2")
    assert json.loads((out / "summary.json").read_text())["session"] == "t2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run1"]


def test_window_means_match_sampled_series(design_raw):
    """Averages accumulated every step agree with the sampled series (sampled at 1/dt)."""
    raw = design_raw("liner_tp_demo")
    raw["run"].update(duration_s=0.06, ramp_s=0.02, steady_window_s=0.02, dt_s=1e-4,
                      sample_rate_hz=1e4)
    res = simulate(load_design_dict(raw, file=Path("t")))
    # the window from the design's own numbers (the last 0.02 s of 0.06), not from the run's
    # own mask: a window started at the end of the ramp (0.02 s) would average the transient
    m = res.t_s >= 0.06 - 0.02 - 0.5e-4
    assert res.window_start_s == pytest.approx(0.04, abs=1e-4)
    np.testing.assert_allclose(res.load_n[m].mean(0), res.means()["mean_load_n"], rtol=1e-3, atol=1e-6)
    lv = (res.load_n * res.rubbing_speed_m_s)[m].mean(0)
    np.testing.assert_allclose(lv, res.means()["mean_lv_w"], rtol=1e-3, atol=1e-9)


def test_contact_points_in_body_frames(design_raw):
    """A contact point expressed in each body's frame is where the features touch."""
    d, _, _ = load_design("liner_tp_demo")
    res = simulate(d, run=d.run.model_copy(update={"duration_s": 0.02, "ramp_s": 0.01,
                                                  "steady_window_s": 0.01}))
    i = res.contact_index("finger_01")
    pa = res.point_in_a_m[-1, i]
    pb = res.point_in_b_m[-1, i]
    # finger 1 at the top: the sphere (r 5 mm at z = 0.183) touches the bore at z = 0.188
    np.testing.assert_allclose(pa, [0.78, 0.0, 0.188], atol=2e-5)
    np.testing.assert_allclose(pb, pa, atol=2e-5)


def test_csv_load_matches_the_harmonic_it_samples(design_raw, tmp_path):
    """A measured-signal load (CSV, periodic) of a sampled sine drives the oscillator like the
    harmonic itself: amplitudes within 0.5 % (linear interpolation of 400 points per cycle)."""
    import math

    f, amp = 12.0, 10.0
    t = np.linspace(0.0, 1.0 / f, 401)
    csv = tmp_path / "drive.csv"
    csv.write_text("time_s,force_lbf\n" + "\n".join(
        f"{ti:.9f},{amp * math.sin(2 * math.pi * f * ti) / 4.4482216152605:.9f}" for ti in t))
    ref = simulate(_short(design_raw("oscillator"), duration_s=1.5, steady_window_s=0.5))
    raw = design_raw("oscillator")
    raw["loads"]["drive"].pop("harmonics")
    raw["loads"]["drive"]["csv"] = {"file": str(csv), "unit": "lbf", "periodic": True}
    res = simulate(_short(raw, duration_s=1.5, steady_window_s=0.5))
    m = ref.window_mask()
    x_ref = ref.body("block")[m, 0]
    x_csv = res.body("block")[res.window_mask(), 0]
    assert np.ptp(x_csv) == pytest.approx(np.ptp(x_ref), rel=5e-3)


def test_accelerometer_reads_specific_force(design_raw):
    """On the slider block: along x it reads the block's acceleration (second difference of the
    sampled position, sampled every step here); along z, where the slider holds the block
    against gravity, it reads +g (specific force a - g with a = 0)."""
    raw = design_raw("oscillator")
    raw["accelerometers"] = {
        "ax": {"body": "block", "point_m": [0.0, 0.0, 0.0], "direction": [1.0, 0.0, 0.0]},
        "az": {"body": "block", "point_m": [0.0, 0.0, 0.0], "direction": [0.0, 0.0, 1.0]},
    }
    raw["run"].update(duration_s=0.3, steady_window_s=0.1, sample_rate_hz=1e4)
    res = simulate(load_design_dict(raw, file=Path("t")))
    dt = res.dt_s
    x = res.body("block")[:, 0]
    v = res.body("block")[:, 7]
    a_fd = np.diff(v) / dt  # semi-implicit Euler: v_{n+1} - v_n = a_n dt
    ax = res.accel_m_s2[1:, res.accel_names.index("ax")]
    np.testing.assert_allclose(ax, a_fd, atol=1e-6 * np.abs(a_fd).max() + 1e-9)
    assert np.abs(x).max() > 1e-4  # it did move
    np.testing.assert_allclose(res.accel_m_s2[:, res.accel_names.index("az")], 9.80665, rtol=1e-9)


def test_kernel_interpolation_is_numpys():
    """The run loop's allocation-free interpolation of CSV load signals against np.interp (an
    answer it did not produce): inside, at and beyond both ends, at repeated abscissae, and on
    a window of a longer array (the kernel stores every signal in one)."""
    from combviz.engine.kernel import _interp

    rng = np.random.default_rng(3)
    xs = np.concatenate([[-5.0], np.sort(rng.uniform(0.0, 1.0, 40)), [0.5, 0.5], [9.0]])
    xs[1:-1] = np.sort(xs[1:-1])
    ys = rng.normal(size=xs.size)
    s0, n = 1, xs.size - 2  # the window leaves out the first and the last sample
    win_x, win_y = xs[s0:s0 + n], ys[s0:s0 + n]
    probes = np.concatenate([rng.uniform(-0.5, 1.5, 300), win_x, [win_x[0], win_x[-1], 0.5]])
    for x in probes:
        want = np.interp(x, win_x, win_y)
        got = _interp(float(x), xs, ys, s0, n)
        if x == 0.5:  # a repeated abscissa: either side's value is a right answer
            assert got in (win_y[win_x == 0.5].tolist() + [want])
        else:
            assert got == pytest.approx(want, rel=1e-12, abs=1e-12), x


@pytest.mark.parametrize("periods, steady", [(4, False), (14, True)])
def test_a_run_too_short_for_its_transient_is_not_steady(design_raw, periods, steady):
    """Den Hartog's block started from rest: friction (no damping) takes the start-up transient
    away over about 5 forcing periods, so after 4 the last two periods' L*V still differ by
    about 9 % (tolerance 2 %): not steady, and the check names the contact; after 14 they
    agree within 0.1 %.  (A steady check that always says yes passes the second case only.)"""
    raw = design_raw("den_hartog")
    period_s = 1.0 / raw["loads"]["drive"]["harmonics"][0]["frequency_hz"]
    res = simulate(_short(raw, duration_s=periods * period_s, steady_window_s=2 * period_s))
    st = res.steady()
    assert st["cycles_in_window"] == 2 and st["steady"] is steady
    if steady:
        assert st["max_change"] < 0.002
    else:
        assert st["max_change"] > 2 * st["tolerance"] and st["worst_contact"] == "pad (L*V)"


def test_a_window_of_one_cycle_cannot_say_it_is_steady(design_raw):
    raw = design_raw("den_hartog")
    period_s = 1.0 / raw["loads"]["drive"]["harmonics"][0]["frequency_hz"]
    st = simulate(_short(raw, duration_s=3 * period_s, steady_window_s=1.5 * period_s)).steady()
    assert st["steady"] is False and st["cycles_in_window"] == 1
    assert "fewer than 2 complete cycles" in st["note"]


def test_the_lean_broadphase_steps_as_pybullets_default_world(monkeypatch):
    """engine.world builds PyBullet's world with the simple broadphase and no collision pairs
    (its bodies' collision objects are empty: combviz computes every contact).  The MS9E's
    installed state and 0.03 s of its run are the same, bit for bit, as in PyBullet's default
    world (the tree broadphase, pairs allowed: the world every run used before)."""
    from combviz.engine import world as W
    from combviz.design.load import load_session

    assert W.RESET_FLAGS and W.NO_COLLISION_PAIRS
    d = load_session("sessions/ms9e_baseline.toml").design
    run = d.run.model_copy(update={"duration_s": 0.03, "ramp_s": 0.01, "steady_window_s": 0.01,
                                   "stop_when_steady": False})
    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")  # the installed state solved in each world
    got = []
    for flags, no_pairs in ((0, False), (W.RESET_FLAGS, True)):
        monkeypatch.setattr(W, "RESET_FLAGS", flags)
        monkeypatch.setattr(W, "NO_COLLISION_PAIRS", no_pairs)
        sim = Simulation(d)
        try:
            start = sim.bs.copy()
            r = sim.run(run)
        finally:
            sim.close()
        got.append((start, r.bodies, r.contacts, r.accel_m_s2, r.acc, r.cycles))
    assert np.abs(got[0][2][:, :, K.CO_FN]).max() > 100  # a loaded assembly
    for a, b in zip(*got):
        assert np.array_equal(a, b)
