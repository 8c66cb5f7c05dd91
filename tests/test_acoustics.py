"""The 1-D acoustic model of the liner + TP duct (combviz.combustor.acoustics) against closed
forms derived here, not by the code under test: a uniform duct's modes c n / (2 L) (closed-closed)
and (2n - 1) c / (4 L) (closed-open) with cos shapes; a two-segment duct's characteristic equation
Y1 tan(k1 L1) + Y2 tan(k2 L2) = 0 (Y = A / (rho c)) root-found by scipy; the forced response of a
uniform duct with a complex exit reflection; the acoustic power of a lossy exit carried unchanged
across area and temperature steps; the Marble-Candel reflection from the choked nozzle's
condition M' = 0.  Unequal segments everywhere, so a swap of two segments' values shows."""

from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from combviz.combustor import acoustics as ac
from combviz.combustor.acoustics import P_MEAN_PA, Duct

GAMMA, R_GAS = 1.3, 287.0
C1 = math.sqrt(GAMMA * R_GAS * 1923.15)  # liner gas, 1650 degC: 847 m/s
C2 = math.sqrt(GAMMA * R_GAS * 1358.15)  # TP gas, 1085 degC: 712 m/s


def _y(area, c):
    """Y = A / (rho c), rho c = gamma P / c (the tested code's convention of the mean state)."""
    return area * c / (GAMMA * P_MEAN_PA)


def test_uniform_closed_closed_duct_modes_are_c_n_over_2l_with_cos_shapes():
    """Tolerance 1e-6 relative: the bisection converges to 1e-12; the grid only brackets."""
    length, c = 1.7, C1
    duct = Duct(np.array([length]), np.array([0.0995]), np.array([c]), GAMMA)
    modes = ac.natural_frequencies(duct, 1.0, 1000.0)
    expect = [c * n / (2 * length) for n in range(1, 5)]  # 249, 498, 747, 996 Hz
    assert [f.real for f in modes] == pytest.approx(expect, rel=1e-6)
    assert all(abs(f.imag) < 1e-9 for f in modes)
    s = np.linspace(0.0, length, 11)
    for n, f in enumerate(modes, 1):
        assert ac.mode_shape(duct, f, s).real == pytest.approx(np.cos(n * math.pi * s / length), abs=1e-6)


def test_uniform_closed_open_duct_modes_are_odd_quarter_waves():
    length, c = 2.08, C2
    duct = Duct(np.array([length]), np.array([0.08]), np.array([c]), GAMMA)
    modes = ac.natural_frequencies(duct, -1.0, 700.0)
    assert [f.real for f in modes] == pytest.approx([(2 * n - 1) * c / (4 * length) for n in range(1, 5)],
                                                    rel=1e-6)


def _two_segment(l1, a1, c1, l2, a2, c2):
    return Duct(np.array([l1, l2]), np.array([a1, a2]), np.array([c1, c2]), GAMMA)


def _tan_tan_roots(l1, a1, c1, l2, a2, c2, f_max):
    """Roots of Y1 tan(k1 L1) + Y2 tan(k2 L2) = 0, multiplied through by cos cos (no poles),
    bracketed on a 0.5 Hz grid and refined by scipy's brentq."""
    y1, y2 = _y(a1, c1), _y(a2, c2)

    def g(f):
        k1, k2 = 2 * math.pi * f / c1, 2 * math.pi * f / c2
        return y1 * math.sin(k1 * l1) * math.cos(k2 * l2) + y2 * math.sin(k2 * l2) * math.cos(k1 * l1)

    fs = np.arange(0.5, f_max, 0.5)
    gs = [g(f) for f in fs]
    return [brentq(g, fs[i], fs[i + 1], xtol=1e-12) for i in range(len(fs) - 1)
            if gs[i] * gs[i + 1] < 0]


# the MS9E's liner and TP (unequal lengths, areas and gas temperatures)
SEG = dict(l1=1.0, a1=0.0995, c1=C1, l2=0.7, a2=0.0800, c2=C2)


def test_two_segment_closed_closed_duct_against_an_independent_tan_tan_root_find():
    """Tolerance 1e-6 relative (both root finders converge to 1e-12)."""
    truth = _tan_tan_roots(**SEG, f_max=900.0)
    modes = ac.natural_frequencies(_two_segment(**SEG), 1.0, 900.0)
    assert len(truth) >= 3
    assert [f.real for f in modes] == pytest.approx(truth, rel=1e-6)


def test_a_planted_swap_of_the_segment_sound_speeds_or_areas_would_fail_the_tan_tan_test():
    """The test above discriminates: the duct with the two sound speeds (or areas) swapped has
    modes several per cent off the truth (the swap a bug in the duct's assembly would make)."""
    truth = np.array(_tan_tan_roots(**SEG, f_max=900.0))
    swapped_c = ac.natural_frequencies(_two_segment(**{**SEG, "c1": C2, "c2": C1}), 1.0, 900.0)
    swapped_a = ac.natural_frequencies(_two_segment(**{**SEG, "a1": SEG["a2"], "a2": SEG["a1"]}), 1.0,
                                       900.0)
    for bad in (swapped_c, swapped_a):
        n = min(len(bad), len(truth))
        assert np.max(np.abs(np.array([f.real for f in bad[:n]]) / truth[:n] - 1)) > 0.01


def test_two_segment_mode_shape_is_cos_in_each_segment():
    """At the first root of the tan/tan equation p = cos(k1 s) in the liner and
    cos(k1 L1) cos(k2 (L - s)) / cos(k2 L2) in the TP (closed at both ends)."""
    f = _tan_tan_roots(**SEG, f_max=400.0)[0]
    duct = _two_segment(**SEG)
    k1, k2 = 2 * math.pi * f / C1, 2 * math.pi * f / C2
    length = SEG["l1"] + SEG["l2"]
    s = np.linspace(0.0, length, 23)
    expect = np.where(s <= SEG["l1"], np.cos(k1 * s),
                      math.cos(k1 * SEG["l1"]) * np.cos(k2 * (length - s)) / math.cos(k2 * SEG["l2"]))
    assert ac.mode_shape(duct, f, s).real == pytest.approx(expect, abs=1e-6)


@pytest.mark.parametrize("refl", [1.0, -1.0, 0.8 * cmath.exp(0.3j)])
def test_forced_response_of_a_uniform_duct_with_a_source_at_the_head(refl):
    """p(s)/p(0) = (e^{-ik(s-L)} + R e^{ik(s-L)}) / (e^{ikL} + R e^{-ikL}): R = 1 gives
    cos(k(L-s))/cos(kL), R = -1 sin(k(L-s))/sin(kL).  Tolerance 1e-9 (exact matrices)."""
    length, f = 1.7, 175.0
    duct = Duct(np.array([length]), np.array([0.09]), np.array([C1]), GAMMA)
    k = 2 * math.pi * f / C1
    s = np.linspace(0.0, length, 9)
    expect = (np.exp(-1j * k * (s - length)) + refl * np.exp(1j * k * (s - length))) / (
        np.exp(1j * k * length) + refl * np.exp(-1j * k * length))
    got = ac.forced_response(duct, f, refl, 0.0, s)
    assert np.max(np.abs(got - expect)) < 1e-9


def test_forced_response_with_the_source_inside_closed_head_upstream_exit_condition_downstream():
    """Upstream of the source p = cos(k1 s) (U = 0 at the head); downstream the exit's
    incident + reflected waves, p continuous at the source."""
    duct = _two_segment(**SEG)
    xs, f, refl = 0.3, 175.0, 0.9
    s = np.array([0.0, 0.1, 0.3, 0.6, 1.0, 1.4, 1.7])
    k1, k2 = 2 * math.pi * f / C1, 2 * math.pi * f / C2
    # downstream: in the TP p = e^{-ik2(s-L)} + R e^{ik2(s-L)}, Z2 U = e^{-ik2(s-L)} - R e^{ik2(s-L)};
    # into the liner across the step (p, U continuous), then a liner segment's waves
    length = SEG["l1"] + SEG["l2"]
    z1 = GAMMA * P_MEAN_PA / C1 / SEG["a1"]
    z2 = GAMMA * P_MEAN_PA / C2 / SEG["a2"]
    d = SEG["l1"] - length
    p_i = cmath.exp(-1j * k2 * d) + refl * cmath.exp(1j * k2 * d)
    u_i = (cmath.exp(-1j * k2 * d) - refl * cmath.exp(1j * k2 * d)) / z2
    # liner: p = a e^{-ik1(s-L1)} + b e^{ik1(s-L1)}, z1 U = a e^{..} - b e^{..}
    a, b = 0.5 * (p_i + z1 * u_i), 0.5 * (p_i - z1 * u_i)

    def down(x):
        if x >= SEG["l1"]:
            return cmath.exp(-1j * k2 * (x - length)) + refl * cmath.exp(1j * k2 * (x - length))
        return a * cmath.exp(-1j * k1 * (x - SEG["l1"])) + b * cmath.exp(1j * k1 * (x - SEG["l1"]))

    scale = math.cos(k1 * xs) / down(xs)
    expect = np.array([math.cos(k1 * x) if x <= xs else scale * down(x) for x in s])
    assert np.max(np.abs(ac.forced_response(duct, f, refl, xs, s) - expect)) < 1e-9


def test_acoustic_power_into_a_lossy_exit_is_carried_unchanged_across_the_steps():
    """Conservation: downstream of the source the time-averaged power 1/2 Re(p U*) is the same
    at every section (lossless segments, p and U continuous at each step) and equals what the
    exit absorbs, 1/2 (1 - |R|^2) |p+|^2 / Z_exit (p+ = 1 in ``exit_state``).  Tolerance 1e-9."""
    duct = Duct(np.array([0.6, 0.4, 0.5, 0.3]), np.array([0.0995, 0.11, 0.095, 0.08]),
                np.array([C1, C1 * 0.95, C2, C2]), GAMMA)
    refl = 0.93 * cmath.exp(0.1j)
    st = ac.field(duct, 2 * math.pi * 175.0, ac.exit_state(duct, refl), np.linspace(0.0, 1.8, 13),
                  s0_m=1.8)
    power = 0.5 * np.real(st[:, 0] * np.conj(st[:, 1]))
    z_exit = GAMMA * P_MEAN_PA / C2 / 0.08
    assert power == pytest.approx(np.full(13, 0.5 * (1 - abs(refl) ** 2) / z_exit), rel=1e-9)


def test_choked_exit_reflection_from_the_nozzle_condition():
    """Marble & Candel: a compact choked nozzle keeps its inlet Mach number, M' = 0, so
    u'/u = c'/c = (gamma - 1)/2 p'/(gamma p) (isentropic) and rho c u' = M (gamma - 1)/2 p'.
    Solved here as that linear condition on the waves p+ + p- = p', p+ - p- = rho c u'."""
    for mach in (0.05, 0.17, 0.4):
        # (p+ - p-) = m (p+ + p-), p+ = 1 -> p- (1 + m) = 1 - m
        m = mach * (GAMMA - 1) / 2
        r_truth = np.linalg.solve([[1 + m]], [1 - m])[0]
        assert float(ac.choked_exit_reflection(mach, GAMMA)) == pytest.approx(r_truth, rel=1e-12)
    assert float(ac.choked_exit_reflection(0.0, GAMMA)) == 1.0


def test_a_complex_reflection_moves_the_mode_off_the_real_axis_with_decay():
    """|R| < 1: the mode decays (Im f > 0 with e^{i omega t}) and its real part stays near the
    lossless one; the lossless decay-free case has Im f = 0 (test above)."""
    duct = _two_segment(**SEG)
    lossless = ac.natural_frequencies(duct, 1.0, 400.0)[0]
    lossy = ac.natural_frequencies(duct, 0.9, 400.0)[0]
    # uniform-duct estimate of the decay: |R| = e^{-2 alpha L/c_mean}, alpha = 2 pi Im f
    assert lossy.imag > 0
    assert abs(lossy.real / lossless.real - 1) < 0.02


# ------------------------------------------------------------------ wired into the combustor


def _ms9e_raw(**acoustics):
    import copy

    from combviz.design.load import load_session

    raw = copy.deepcopy(load_session("sessions/ms9e_baseline.toml", install=False).raw_design)
    raw.setdefault("operating_point", {}).setdefault("acoustics", {}).update(acoustics)
    return raw


def _build(raw):
    from combviz.combustor.build import build_design
    from combviz.combustor.spec import CombustorSpec

    return build_design(CombustorSpec.model_validate(raw))


HEAD_PP_PA = 1.8 * 6894.757  # 1.8 psi peak-to-peak (reference)


def _pp(h):
    from combviz.units import to_si

    return to_si(h["peak_to_peak"], "Pa")


def test_the_combustor_duct_takes_each_segment_its_own_gas_temperature():
    """Uniform area (a2 = a3 = 1), closed exit: the MS9E's natural frequencies are the tan/tan
    roots of a liner of 1.0 m at the liner gas temperature and a TP of 0.7 m (to the aft frame
    at 1.7 m) at the TP's: c = sqrt(gamma R T) computed here.  A swap of the two temperatures
    (1923 vs 1358 K) moves them by several per cent."""
    from combviz.combustor.spec import CombustorSpec

    raw = _ms9e_raw(exit_condition="closed")
    raw["operating_point"].update(a2_ratio=1.0, a3_ratio=1.0)
    spec = CombustorSpec.model_validate(raw)
    c_l = math.sqrt(1.3 * 287.0 * (1650 + 273.15))
    c_t = math.sqrt(1.3 * 287.0 * (1085 + 273.15))
    truth = _tan_tan_roots(1.0, 0.0995, c_l, 0.7, 0.0995, c_t, 800.0)
    got = ac.natural_frequencies(ac.combustor_duct(spec), ac.exit_reflection(spec), 800.0)
    assert [f.real for f in got] == pytest.approx(truth, rel=1e-6)


def test_the_travelling_model_keeps_the_previous_delays_and_the_head_amplitude():
    """psi = omega x_tp0 / c_liner, xi = omega (x_tp0 / c_liner + L_TP / c_TP), ratio 1."""
    d = _build(_ms9e_raw(model="travelling"))
    w = 2 * math.pi * 175.0
    c_l = math.sqrt(1.3 * 287.0 * 1923.15)
    c_t = math.sqrt(1.3 * 287.0 * 1358.15)
    meta = d["meta"]["pressure_loads"]
    assert meta["psi_rad"] == pytest.approx(w * 0.9 / c_l, rel=1e-9)
    assert meta["xi_rad"] == pytest.approx(w * (0.9 / c_l + 0.8 / c_t), rel=1e-9)
    for name in ("F1", "F2", "F3"):
        assert _pp(d["loads"][name]["harmonics"][0]) == pytest.approx(HEAD_PP_PA, rel=1e-4)


def test_the_standing_model_scales_and_delays_each_station_and_explicit_values_override():
    """F2 = + ratio p(t - psi) on the inlet end, F3 = - ratio p(t - xi) on the aft frame (the
    minus a turn by pi), with (ratio, phase) of the model at the station; psi_rad and
    f3_amplitude_ratio given explicitly win."""
    from combviz.combustor.spec import CombustorSpec

    raw = _ms9e_raw()
    spec = CombustorSpec.model_validate(raw)
    d = _build(raw)
    r2, p2 = ac.station_pressure(spec, 0.9)
    r3, p3 = ac.station_pressure(spec, 1.7)
    assert r3 > 1.5 * r2 > 0  # the exit's pressure differs from the TP inlet's: not one amplitude
    h2, h3 = d["loads"]["F2"]["harmonics"][0], d["loads"]["F3"]["harmonics"][0]
    assert _pp(h2) == pytest.approx(r2 * HEAD_PP_PA, rel=1e-4)
    assert _pp(h3) == pytest.approx(r3 * HEAD_PP_PA, rel=1e-4)
    assert h2["phase_rad"] == pytest.approx(p2, abs=1e-12)
    assert h3["phase_rad"] == pytest.approx(p3 + math.pi, abs=1e-12)
    raw["operating_point"]["psi_rad"] = 0.5
    raw["operating_point"]["acoustics"]["f3_amplitude_ratio"] = 0.7
    d2 = _build(raw)
    assert d2["loads"]["F2"]["harmonics"][0]["phase_rad"] == pytest.approx(0.5)
    assert _pp(d2["loads"]["F2"]["harmonics"][0]) == pytest.approx(r2 * HEAD_PP_PA, rel=1e-4)
    assert _pp(d2["loads"]["F3"]["harmonics"][0]) == pytest.approx(0.7 * HEAD_PP_PA, rel=1e-4)


def test_a_closed_exit_gives_phases_of_zero_or_pi_and_a_lossy_one_does_not():
    """Real end conditions: a standing field, in phase or in anti-phase everywhere; the choked
    exit (R = 0.95) absorbs and the phases move off 0 and pi."""
    from combviz.combustor.spec import CombustorSpec

    for shape in ("forced", "mode"):
        spec = CombustorSpec.model_validate(_ms9e_raw(exit_condition="closed", shape=shape))
        for s in (0.4, 0.9, 1.7):
            phase = ac.station_pressure(spec, s)[1] % (2 * math.pi)
            assert min(abs(phase), abs(phase - math.pi), abs(phase - 2 * math.pi)) < 1e-9
    lossy = CombustorSpec.model_validate(_ms9e_raw())
    phase = ac.station_pressure(lossy, 0.9)[1] % (2 * math.pi)
    assert min(abs(phase), abs(phase - math.pi)) > 0.05


def test_a_flame_source_beyond_the_duct_is_one_clear_error():
    from combviz.errors import InputError
    from combviz.design.load import expand_template

    with pytest.raises(InputError, match="operating_point.acoustics.source_x_m"):
        from pathlib import Path

        expand_template(_ms9e_raw(source_x_m=2.5), file=Path("ms9e.toml"))
