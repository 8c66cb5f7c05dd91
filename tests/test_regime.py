"""Convergence in the product's own regime: the MS9E and MS9E-U themselves, not a stand-in.

The combustors' contacts stick and slip over ~1-2 µm at 175 Hz with the fingers' Mindlin stick
springs at their physical stiffness and the stiffest element (the floating seals' normal
springs) at dt*omega = 0.235 at dt = 5e-5 s: that is where a time-step error shows (a tripod
sliding 16 µm strokes hides it).  The reference is the same model at half the step.

Richardson: with an error C dt^p, the change from dt to dt/2 is C dt^p (1 - 2^-p), so the error
at dt is the change times 2^p/(2^p - 1): the change itself for p = 1, 4/3 of it for p = 2.
Measured on the MS9E-U's liner stops against dt = 1.25e-5 s: 15.35 %, 4.55 %, 1.17 % at dt =
1e-4, 5e-5, 2.5e-5 s (successive ratios 3.4 and 3.9: second order), and the change 5e-5 ->
2.5e-5 s of 3.41 % times 4/3 is the 4.55 % error.

A dt too large for the product is detected by the same comparison (``test_too_large_dt_...``),
and the test's own closed forms check the friction element and the springs at the product's
step (``test_jenkins_...``, ``test_stiff_spring_...``)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from combviz.engine.sim import Simulation, simulate
from combviz.errors import InputError
from combviz.design.load import load_design, load_design_dict, load_session

# the study's figures are read to ~10 %; the finest distinction combviz reports is a design
# change of a few % (e.g. the stops moving L*V by 15-20 %): 3 % keeps the step's own error
# well under both
TOL = 0.03

MS9E = "sessions/ms9e_baseline.toml"
MS9EU = "sessions/ms9eu_baseline.toml"
# the MS9E settles in 0.3 s (window 0.2 s); the MS9E-U, 4-14 % below its first mode, needs its
# session's 0.8 s with a 0.4 s window (the session's note: 0.4 % cycle to cycle at 0.8 s).
# Both run with a fixed window, not stop_when_steady: two steps must average the same cycles.
RUNS = {MS9E: (0.3, 0.2), MS9EU: (0.8, 0.4)}

# Per-group tolerances where 3 % cannot hold, each with its physical reason:
# MS9E-U nozzle, L*V (on the slip velocity since issue 21): the predicted MS9E-U nozzle barely
# slides (slip share 38 % of the window, L*V_slip 0.013 W, 3 % of the MS9E's), so its L*V is the
# small sliding part of a stick-slip cycle whose onset moves by a step: measured 0.05 % between 1e-4
# and 5e-5 s but 4.19 % between 5e-5 and 2.5e-5 s, not first or second order in dt (a noise of the
# slip onset, not a time-step error). 5 %: the measured change with a margin. It does not set
# the MS9E-U's interval (a bottom finger does, its L*V within 0.02 %).
GROUP_TOL = {(MS9EU, "mean_lv_w", "nozzle_liner"): 0.05}

_CACHE: dict = {}


def _groups(res):
    g = np.array(res.contact_groups)
    m = res.means()
    names = list(dict.fromkeys(g))
    return names, {k: np.array([m[k][g == n].sum() for n in names])
                   for k in ("mean_lv_w", "mean_load_n")}


def _run(session: str, dt: float):
    """Each contact group's window means of the session at time step dt (cached: the too-large
    dt test reuses the convergence test's runs)."""
    key = (session, dt)
    if key not in _CACHE:
        d = load_session(session).design
        dur, win = RUNS[session]
        run = d.run.model_copy(update={"dt_s": dt, "duration_s": dur, "ramp_s": 0.05,
                                       "steady_window_s": win, "stop_when_steady": False})
        res = simulate(d, run=run)
        # the run took the step it was given (a step not applied would compare a run with itself)
        assert res.dt_s == dt and res.steps == int(round(dur / dt))
        assert res.steady()["steady"], f"{session} at dt {dt}: {res.steady()}"
        _CACHE[key] = _groups(res)
    return _CACHE[key]


def _changes(session: str, dt: float) -> tuple[list[str], dict[str, np.ndarray]]:
    """|group mean at dt - at dt/2| / (at dt/2), floored at 0.1 % of the largest group."""
    names, a = _run(session, dt)
    _, b = _run(session, dt / 2)
    out = {}
    for key in ("mean_lv_w", "mean_load_n"):
        scale = np.maximum(np.abs(b[key]), 1e-3 * np.abs(b[key]).max())
        out[key] = np.abs(a[key] - b[key]) / scale
    return names, out


@pytest.mark.parametrize("session", [MS9E, MS9EU])
def test_time_step_convergence_on_the_ms9e(session):
    """Measured changes 5e-5 -> 2.5e-5 s (L*V; every load is within 0.1 %):
    MS9E: liner stops 0.03 %, nozzle 0.06 %, fingers <= 0.05 %, floating seal 0.7 %;
    MS9E-U: liner stops 3.41 %, nozzle 0.10 %, fingers <= 0.19 %, floating seal 0.73 %."""
    names, change = _changes(session, 5e-5)
    for key, ch in change.items():
        for i, n in enumerate(names):
            tol = GROUP_TOL.get((session, key, n), TOL)
            assert ch[i] < tol, f"{key} of {n} moves {100 * ch[i]:.2f} % (tolerance {tol:.0%})"


def test_too_large_dt_is_detected_by_the_same_comparison():
    """At twice the product's step the same dt-vs-dt/2 comparison fails on the MS9E: its nozzle
    L*V moves 10.1 % from 1e-4 to 5e-5 s (its liner stops 5.9 %, the fingers up to 3.6 %; at
    5e-5 s every group is within 2.7 %).  At 2e-4 s (dt*omega 1.28 on the TP's beam bushing) the
    run no longer settles: its own window check says NOT steady (12 % block to block).  At 4e-4 s
    the build refuses the step, naming the element past the explicit limit and a step to use.  (The MS9E-U
    converges within 2.3 % already at 1e-4 s: its groups are stuck or barely slide.)"""
    names, change = _changes(MS9E, 1e-4)
    assert change["mean_lv_w"][names.index("nozzle_liner")] > 2 * TOL
    d = load_session(MS9E).design
    run = d.run.model_copy(update={"dt_s": 2e-4, "duration_s": RUNS[MS9E][0], "ramp_s": 0.05,
                                   "steady_window_s": RUNS[MS9E][1], "stop_when_steady": False})
    res = simulate(d, run=run)
    assert not res.steady()["steady"]
    # at 4e-4 s the TP's beam bushing is past the explicit limit (dt*omega 2.57 >= 2): refused
    # before a step is taken, naming the element and a step to use
    with pytest.raises(InputError, match=r"time step too large for springs\.tp_beam_1.*expected dt_s below"):
        Simulation(d, dt_s=4e-4)


@pytest.mark.parametrize(("session", "dt", "accurate"), [
    (MS9E, 5e-5, True), (MS9E, 1e-4, False), (MS9E, 2e-4, False), (MS9EU, 5e-5, True),
    (MS9EU, 1e-4, False)])
def test_a_run_warns_at_the_steps_the_comparison_rejects(session, dt, accurate):
    """The steps the dt-vs-dt/2 comparison above rejects (1e-4 and 2e-4 s) are flagged as not
    accurate by the run itself (``time_step_note`` on the world's stiffest element, shown in
    the summary, the report and on the command line); the product's 5e-5 s, which converges,
    is not.  (Before, the note said "aim for < 0.2" at the default's own 0.235, and 2e-4 s ran
    without a word.)"""
    from combviz.engine.sim import ACCURATE_DT_OMEGA, time_step_note
    from combviz.engine.world import build_world

    d = load_session(session).design
    w = build_world(d, dt_s=dt)
    try:
        worst = max(w.stability, key=lambda x: x[1])
    finally:
        w.close()
    ok, note = time_step_note(worst)
    assert ok is accurate
    assert (worst[1] <= ACCURATE_DT_OMEGA) is accurate
    assert worst[0] in note and ("halve run.dt_s" in note) is (not accurate)


# --------------------------------------------------------------------------- Jenkins loop

F_HZ = 175.0  # the combustor's tone
DT = 5e-5  # the product's step: omega dt = 0.055 rad, 114.3 steps per cycle
KT = 1.5e7  # N/m, a finger's Mindlin stick spring
N_LOAD, MU_K = 50.0, 0.3  # F = mu_k N = 15 N, F / k_t = 1 µm
M_DRIVER = 1e6  # kg: the friction force moves it by F/(M w^2) = 1e-11 m, nothing


def _jenkins_loop(ratio: float, mus_over_muk: float = 1.0, damping: float = 0.0, cycles=10):
    """A bristle contact (k_t, N, mu) whose tangential displacement is prescribed: a driver of
    1e6 kg on a slider (no spring), pushed by P cos(w t) so x = X (1 - cos w t), X = ratio F/k_t,
    from rest.  The load's phase is advanced by atan(w dt / 2): with the load taken at the start
    of each step, the impulse sum would otherwise leave the driver a mean velocity P dt/(2M)
    (a drift of 1.4 X over the window).  damping 0: the kernel's fast path of a resolved stick
    spring (bristle_scalar); damping > 0: the same contact through the implicit friction solve.
    Returns, sampled every step over the last 8 cycles: the driver's displacement x, the
    friction force on it, the slipping mask; and the results."""
    _, raw, path = load_design("den_hartog")
    raw = copy.deepcopy(raw)
    w = 2 * math.pi * F_HZ
    x_amp = ratio * MU_K * N_LOAD / KT
    raw["bodies"]["block"]["mass_kg"] = M_DRIVER
    raw["bodies"]["block"]["inertia_kg_m2"] = {k: M_DRIVER * 1e-3 for k in ("xx", "yy", "zz")}
    raw["joints"]["rail"]["stiffness"] = "0 N/m"
    raw["contacts"]["pad"]["preload_n"] = N_LOAD
    raw["contacts"]["pad"]["friction"] = {
        "law": "bristle", "mu_static": MU_K * mus_over_muk, "mu_kinetic": MU_K,
        "stiffness_n_per_m": KT, "damping_n_s_per_m": damping}
    raw["loads"]["drive"]["harmonics"] = [{
        "amplitude": M_DRIVER * w * w * x_amp, "frequency_hz": F_HZ,
        "phase_rad": -math.pi / 2 - math.atan(w * DT / 2)}]
    raw["run"] = {"duration_s": cycles / F_HZ, "dt_s": DT, "steady_window_s": 8 / F_HZ,
                  "sample_rate_hz": 1 / DT}
    res = simulate(load_design_dict(raw, file=path))
    win = res.window_mask()
    assert win.sum() == pytest.approx(8 / (F_HZ * DT), abs=2)
    x = res.body("block")[win, 0]
    f = res.friction_force_n[win, 0, 0]  # on the driver (body a)
    assert np.abs(res.load_n[win, 0] - N_LOAD).max() < 1e-6 * N_LOAD  # the slider holds N
    return x, f, res.slip_speed_m_s[win, 0] > 0, res


PATHS = {"fast path": 0.0, "implicit solve": 1e-9}


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("ratio,mus_over_muk", [(2.0, 1.0), (4.0, 1.0), (4.0, 1.2)])
def test_jenkins_element_displacement_driven_hysteresis_loop(ratio, mus_over_muk, path):
    """Closed forms of the elastic-perfectly-plastic element (stick spring k_t in series with a
    slider: breaks away at F_s = mu_s N, slides at F_k = mu_k N), driven between two reversals
    2X apart: after a reversal it sticks until the displacement has changed by
    d = (F_k + F_s)/k_t, so the stuck fraction of a cycle is arccos(1 - d/X)/pi; the loop's
    force reaches F_s and slides at exactly F_k; its area (the dissipation per cycle) is
    4 F_k X - d (3 F_k - F_s), i.e. 4 F (X - F/k_t) for F_s = F_k = F.  X from the driver's
    measured range (within 0.03 % of the set X).  Measured at dt = 5e-5: area within 0.08 %,
    stuck fraction 0.9-1.1 steps per cycle short, sliding force to 4e-15 N."""
    x, f, slipping, res = _jenkins_loop(ratio, mus_over_muk, PATHS[path])
    fk = MU_K * N_LOAD
    fs = mus_over_muk * fk
    x_amp = 0.5 * (x.max() - x.min())
    d = (fk + fs) / KT
    # sliding: exactly the kinetic force (the spring slid back to |k_t z| = mu_k N)
    assert slipping.any() and np.abs(np.abs(f[slipping]) - fk).max() < 1e-9 * fk
    # the peak is the break-away force, reached within one step's spring increment
    # k_t X w dt sin(theta) (< 6 % of F_s here): measured 0.1 % below F_s
    assert fs * (1 - 0.01) < np.abs(f).max() <= fs * (1 + 1e-9)
    # loop area: the law is exact at every step (the spring follows the prescribed increments,
    # clipped at the limit), so the only error is the trapezoid's over the step that spans each
    # stick-slip corner, <= k_t (X w dt)^2 / 2 each, two per cycle: ratio (w dt)^2 / 4 of the
    # area (0.3 % at ratio 4).  0.5 %.
    area = -np.trapezoid(f, x) / 8
    area_cf = 4 * fk * x_amp - d * (3 * fk - fs)
    assert area == pytest.approx(area_cf, rel=5e-3)
    # stuck fraction: a discrete step resolves each stick/slip switch to one step, two
    # switches per cycle: 2 f dt = 0.0175 of the cycle
    stuck_cf = math.acos(1 - d / x_amp) / math.pi
    assert (~slipping).mean() == pytest.approx(stuck_cf, abs=2 * F_HZ * DT)


@pytest.mark.parametrize("path", PATHS)
def test_jenkins_element_below_breakaway_is_a_spring(path):
    """k_t 2X < F (the driver moves 0 -> 2X from the anchor, here 0.8 F / k_t): stuck all the
    time, force -k_t x exactly (to rounding: the law adds each step's increment), no loop."""
    x, f, slipping, res = _jenkins_loop(0.4, 1.0, PATHS[path])
    fk = MU_K * N_LOAD
    assert not slipping.any()
    assert np.abs(f + KT * x).max() < 1e-9 * fk
    assert abs(np.trapezoid(f, x)) / 8 < 1e-5 * fk * (x.max() - x.min())
    # nothing slides, so nothing is dissipated: the reported friction power is zero (it read
    # the stick spring's elastic power one step off, 2.1e-7 J a cycle, before it was taken on
    # the slip)
    assert res.means()["mean_friction_power_w"][0] == 0.0


@pytest.mark.parametrize("path", PATHS)
def test_jenkins_reported_friction_power_is_the_loop_area(path):
    """The reported friction power is what the element dissipates: over a cycle, the loop's
    area (within 0.5 %).  Taken on the rubbing velocity it counted the stick spring's elastic
    power one step off (+4.3 % on the fast path, -4.4 % through the solve)."""
    x, f, _, res = _jenkins_loop(2.0, 1.0, PATHS[path])
    area = -np.trapezoid(f, x) / 8
    assert res.means()["mean_friction_power_w"][0] / F_HZ == pytest.approx(area, rel=5e-3)


# --------------------------------------------------------------------------- stiff springs


def _spring_run(raw: dict, path, duration_s: float):
    raw["run"] = {"duration_s": duration_s, "dt_s": DT, "sample_rate_hz": 1 / DT}
    res = simulate(load_design_dict(raw, file=path))
    assert np.allclose(np.diff(res.t_s), DT)  # every step sampled: sample n is the state x_n
    return res, np.rint(res.t_s / DT)


def test_stiff_bushing_at_the_products_omega_dt_is_exact_symplectic_euler():
    """The spring tests in test_verification run at omega dt <= 0.01; the product's elements
    reach 0.235 at dt = 5e-5 s (the seals' normal springs) and 0.47-0.94 at the too-large steps
    above.  A bushing (1 kg, k = (omega dt / dt)^2 m on three axes: 3.6e7, 1e8, 1.96e8 N/m, the
    combustor's stiffnesses) launched at v0 = omega x 1 µm.  PyBullet's step is semi-implicit
    Euler (v += dt F(x)/m, then x += dt v) with the spring force at the start of the step, whose
    solution from x_0 = 0, v_0 = v0 is exactly x_n = (dt v0 / sin th) sin(n th),
    cos th = 1 - (omega dt)^2 / 2: 1.0 %, 3.3 %, 6.8 % larger and 0.4 %, 1.1 %, 2.1 % faster
    than the continuous v0/omega sin(omega t).  The engine reproduces it to rounding (measured
    1e-13 - 6e-10 of the amplitude), so a spring force taken anywhere but at x_n, a stiffness
    off by 1e-6 or a half-step load shift fails; 1e-7 of the amplitude.  The continuous
    solution misses by 57 % - 890 % of the amplitude over the 0.05 s (its phase drifts)."""
    _, raw, path = load_design("spring_elements")
    raw = copy.deepcopy(raw)
    wdt = np.array([0.3, 0.5, 0.7])
    w = wdt / DT
    m = raw["bodies"]["puck"]["mass_kg"]
    v0 = w * 1e-6
    raw["springs"]["mount"]["stiffness_n_per_m"] = (m * w * w).tolist()
    raw["bodies"]["puck"]["velocity_m_s"] = v0.tolist()
    del raw["springs"]["tie"], raw["bodies"]["bob"]
    res, n = _spring_run(raw, path, 0.05)
    u = res.body("puck")[:, :3] - np.asarray(raw["springs"]["mount"]["point_b_m"])
    for i in range(3):
        th = math.acos(1 - wdt[i] ** 2 / 2)
        amp = DT * v0[i] / math.sin(th)
        assert np.abs(u[:, i] - amp * np.sin(n * th)).max() < 1e-7 * amp, f"axis {i}"
        assert np.abs(u[:, i] - v0[i] / w[i] * np.sin(n * wdt[i])).max() > 0.5 * amp


def test_stiff_damped_axial_spring_at_omega_dt_0_5_decays_as_the_discrete_scheme():
    """An axial spring-damper (0.5 kg, k = 5e7 N/m, omega dt = 0.5, zeta = 0.05) released 1 µm
    from its free length.  Semi-implicit Euler with the damper at the start-of-step velocity,
    a = (omega dt)^2, b = c dt / m: y_n = r^n (y_0 cos n th + D sin n th), r = sqrt(1 - b),
    cos th = (2 - a - b) / (2 r) (the step matrix's trace 2 - a - b, determinant 1 - b), D from
    y_1 = (1 - a) y_0: per step it decays by 0.97468 (continuous exp(-zeta omega dt) = 0.97531)
    and turns 0.5114 rad (continuous 0.4994).  Measured within 2e-11 of y_0; 1e-7."""
    _, raw, path = load_design("spring_elements")
    raw = copy.deepcopy(raw)
    m = raw["bodies"]["bob"]["mass_kg"]
    w, zeta, y0 = 0.5 / DT, 0.05, 1e-6
    k = m * w * w
    c = 2 * zeta * math.sqrt(k * m)
    length = float(np.linalg.norm(np.subtract(raw["springs"]["tie"]["point_b_m"],
                                              raw["springs"]["tie"]["point_a_m"])))
    raw["springs"]["tie"].update(stiffness_n_per_m=k, damping_n_s_per_m=c,
                                 free_length_m=length - y0)
    del raw["springs"]["mount"], raw["bodies"]["puck"]
    res, n = _spring_run(raw, path, 0.01)
    y = res.body("bob")[:, 0] + y0  # from the free length (the spring pulls the bob toward a)
    a, b = (w * DT) ** 2, c * DT / m
    r = math.sqrt(1 - b)
    th = math.acos((2 - a - b) / (2 * r))
    dd = ((1 - a) * y0 / r - y0 * math.cos(th)) / math.sin(th)
    y_cf = r**n * (y0 * np.cos(n * th) + dd * np.sin(n * th))
    assert np.abs(y - y_cf).max() < 1e-7 * y0
    # the continuous damped oscillator is not what a step of 0.5 rad gives
    wd = w * math.sqrt(1 - zeta**2)
    t = n * DT
    y_cont = y0 * np.exp(-zeta * w * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                           * np.sin(wd * t))
    assert np.abs(y - y_cont).max() > 0.05 * y0
