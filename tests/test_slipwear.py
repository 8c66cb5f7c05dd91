"""Wear follows sliding (issue 21, item 1), on real simulations.

A preloaded steel sphere on a flat (a block on a slider, the contact's Hertz normal law and
its Mindlin stick spring from two unequal materials) under an oscillating tangential force
below mu N stays stuck: it has no gross slip, hence no Archard wear, while its contact points
still move relative to each other by the stick spring's elastic deflection (a non-zero
rubbing velocity).  Its partial-slip dissipation is Mindlin-Deresiewicz's, computed here from
the textbook a and G*, not from the product's Mindlin coefficient.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from combviz.engine.sim import simulate
from combviz.outputs import summary, table_groups
from combviz.design.load import load_design, load_design_dict
from combviz.wear.analysis import analyse

# a tungsten-carbide ball on a gold flat: moduli and Poisson ratios far apart, so that a
# two-body formula with its bodies swapped ((2 - nu1)/G2 + (2 - nu2)/G1) moves G* by ~10 %
E_BALL, NU_BALL = 600e9, 0.22
E_FLAT, NU_FLAT = 79e9, 0.42
R_M, N_N, MU, F_HZ = 0.01, 100.0, 0.5, 20.0


def _design(amplitude_n: float, *, velocity: str | None = None):
    _, raw, path = load_design("den_hartog")
    raw = copy.deepcopy(raw)
    raw["materials"] = {"ball": {"youngs_modulus_pa": E_BALL, "poisson_ratio": NU_BALL,
                                 "hardness_pa": 2e9},
                        "flat": {"youngs_modulus_pa": E_FLAT, "poisson_ratio": NU_FLAT,
                                 "hardness_pa": 1e9}}
    pad = raw["contacts"]["pad"]
    pad["materials"] = ["ball", "flat"]
    pad["preload_n"] = N_N
    pad["normal"] = {"law": "hertz"}
    pad["friction"] = {"law": "bristle", "mu_static": MU, "mu_kinetic": MU,
                       "tangential_stiffness": "mindlin",
                       # ~0.2 of critical for the block on its ~3e7 N/m stick spring, so the
                       # start-up's ~900 Hz free vibration has died out in the window
                       "damping_n_s_per_m": 2000.0}
    pad["wear"] = {"law": "archard", "k": 5e-4, "side": "b", "hardness_pa": 1e9}
    if velocity is not None:
        pad["wear"]["velocity"] = velocity
    raw["loads"]["drive"]["harmonics"] = [{"amplitude": amplitude_n, "frequency_hz": F_HZ}]
    raw["run"] = {"duration_s": 0.3, "dt_s": 1e-4, "steady_window_s": 0.1,
                  "sample_rate_hz": 4000, "ramp_s": 0.05}
    return load_design_dict(raw, file=path)


def _mindlin_a_gstar():
    e_star = 1 / ((1 - NU_BALL ** 2) / E_BALL + (1 - NU_FLAT ** 2) / E_FLAT)
    g_b, g_f = E_BALL / (2 * (1 + NU_BALL)), E_FLAT / (2 * (1 + NU_FLAT))
    g_star = 1 / ((2 - NU_BALL) / g_b + (2 - NU_FLAT) / g_f)
    return (3 * N_N * R_M / (4 * e_star)) ** (1 / 3), g_star


@pytest.fixture(scope="module")
def stuck():
    res = simulate(_design(0.2 * MU * N_N))
    return res, analyse(res)


def test_stuck_contact_has_zero_archard_wear(stuck):
    """Q* = 0.2 mu N: the contact never slides.  Slip share 0, L·V_slip 0, Archard volume 0,
    while the rubbing (elastic) velocity is non-zero: a V taken from the rubbing velocity
    would give wear."""
    res, wear = stuck
    m = res.means()
    assert m["slip_share"][0] == 0.0
    assert m["mean_slip_velocity_m_s"][0] == 0.0
    # the elastic stroke: x = Q*/k_t = 10 N / ~1.9e8 N/m = 50 nm at 20 Hz -> ~4 um/s mean speed
    assert m["mean_rubbing_velocity_m_s"][0] > 1e-6
    c = wear.contacts[0]
    assert c["slip_share"] == 0.0 and c["mean_lv_w"] == 0.0
    assert c["wear_volume_mm3"] == 0.0 and c["wear_rate_mm3_per_h"] == 0.0
    assert c["mean_l_rubbing_v_w"] > 1e-4
    g = table_groups(res, wear)["pad"]
    assert g["mean_lv_w"] == 0.0 and g["slip_share"] == 0.0
    assert g["mean_rubbing_velocity_m_s"] > 1e-6


def test_rubbing_opt_in_is_explicit_and_flagged():
    """wear.velocity = 'rubbing' makes the elastic stroke wear: only as an opt-in, flagged
    in the row and in a warning."""
    res = simulate(_design(0.2 * MU * N_N, velocity="rubbing"))
    wear = analyse(res)
    c = wear.contacts[0]
    assert c["wear_velocity"] == "rubbing" and c["wear_volume_mm3"] > 0
    assert any("velocity = 'rubbing' (opt-in)" in w for w in wear.warnings)


def test_stuck_contact_fretting_energy_is_mindlin_deresiewicz(stuck):
    """The run's fretting energy per cycle against W of Johnson eq. 7.60 built here from
    Q* = P0 k_t/(k_t + k_s - m w^2) (the quasi-static force through the contact; 20 Hz is far
    below the block's ~2 kHz stick mode) and the textbook a, G*: within 2 % (the force
    amplitude is taken from 200 samples per cycle, < 0.02 % low; the block's inertia and
    the slider spring move Q* by 0.1 %)."""
    res, wear = stuck
    a, g = _mindlin_a_gstar()
    q = 0.2 * MU * N_N
    x = q / (MU * N_N)
    w_ref = 9 * MU ** 2 * N_N ** 2 / (10 * a * g) * (
        1 - (1 - x) ** (5 / 3) - 5 * x / 6 * (1 + (1 - x) ** (2 / 3)))
    c = wear.contacts[0]
    assert c["stuck_cycles"] >= 2  # the 0.1 s window holds 2 cycles of 20 Hz, both stuck
    assert c["fretting_q_amplitude_n"] == pytest.approx(q, rel=0.01)
    assert c["fretting_energy_per_cycle_j"] == pytest.approx(w_ref, rel=0.02)


def test_sliding_contact_wears_and_has_no_fretting():
    """P0 = 1.5 mu N: the block slides every cycle.  L·V = L·V_slip > 0, Archard wear > 0,
    slip share between 0 and 1, and no stuck cycle, hence no fretting energy."""
    res = simulate(_design(1.5 * MU * N_N))
    wear = analyse(res)
    c = wear.contacts[0]
    assert 0.2 < c["slip_share"] < 1.0
    assert c["mean_lv_w"] == pytest.approx(c["mean_l_slip_w"], rel=1e-12)
    assert c["mean_lv_w"] < c["mean_l_rubbing_v_w"]  # the stick phases rub elastically
    assert c["wear_volume_mm3"] > 0
    assert c["stuck_cycles"] == 0 and c["fretting_energy_per_cycle_j"] == 0.0


def test_summary_and_report_carry_slip_share_fretting_and_lv_slip(stuck, tmp_path):
    """summary.json's groups and contacts and report.md's group table carry the slip share
    and the fretting energy; their L·V is L·V_slip (0 here), the rubbing velocity beside."""
    from combviz.report.report import write_report

    res, wear = stuck
    s = json.loads(json.dumps(summary(res, wear=wear), default=float))
    g = s["groups"]["pad"]
    assert g["slip_share"] == 0.0 and g["fretting_energy_per_cycle_j"] > 0
    assert g["mean_lv_w"] == 0.0 and g["mean_l_rubbing_v_w"] > 0
    row = s["contacts"]["pad"]
    assert row["mean_lv_w"] == 0.0 and row["slip_share"] == 0.0
    assert row["fretting_energy_per_cycle_j"] > 0
    md = write_report(tmp_path, summary=s, finger_volumes_mm3={}, worst_finger="",
                      worst_map=None, finger1_series=None, title="stuck pad")
    text = md.read_text()
    head = next(line for line in text.splitlines() if line.startswith("| group | contacts"))
    assert "mean slip velocity V" in head and "slipping" in head and "fretting" in head
    line = next(x for x in text.splitlines() if "`pad`" in x and "%" in x)
    assert "0.0 %" in line and "µJ" in line
    assert np.isfinite(g["mean_rubbing_velocity_m_s"])
