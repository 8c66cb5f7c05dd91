"""The steady check and the early stop's comparison on per-cycle sums built by hand.

Each case constructs the accumulators a run would hold (per cycle: the number of steps and the
sums of L and L*V over them) so that the expected change is known by arithmetic, not by
running the engine: a check that always says "steady", compares the wrong cycles, forgets the
floor or the tolerance's edge fails one of these."""

from __future__ import annotations

import numpy as np
import pytest

from combviz.engine import kernel as K
from combviz.engine.steady import group_block_change, steady_check

DT = 1e-3
CYCLE = 0.02  # 20 steps a cycle
STEPS = 20


def _cyc(lv: np.ndarray, load: np.ndarray, steps=None) -> np.ndarray:
    """(cycles, contacts, NAC) sums from per-step means lv, load (cycles, contacts)."""
    lv, load = np.asarray(lv, float), np.asarray(load, float)
    n = np.full(lv.shape, float(STEPS)) if steps is None else np.asarray(steps, float)
    cyc = np.zeros(lv.shape + (K.NAC,))
    cyc[:, :, K.AC_N] = n
    cyc[:, :, K.AC_FNV] = lv * n
    cyc[:, :, K.AC_FN] = load * n
    return cyc


def _means(lv, load):
    return {"mean_lv_w": np.asarray(lv, float), "mean_load_n": np.asarray(load, float)}


NAMES = ["c0", "c1"]


def test_constant_cycles_are_steady():
    cyc = _cyc([[2.0, 1.0]] * 3, [[5.0, 3.0]] * 3)
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.02)
    assert st["steady"] is True and st["max_change"] == 0.0
    assert st["cycles_in_window"] == 3 and st["block_cycles"] == 1
    assert st["worst_contact"] is None  # nothing changed: no contact to name
    assert st["cycle_s"] == CYCLE and set(st) == {
        "tolerance", "cycle_s", "cycles_in_window", "steady", "max_change", "worst_contact",
        "block_cycles"}


def test_two_complete_cycles_are_enough_and_one_contact_works():
    cyc = _cyc([[2.0], [2.5]], [[5.0], [5.0]])
    st = steady_check(cyc, _means([2.0], [5.0]), ["only"], CYCLE, DT, 0.3)
    assert st["cycles_in_window"] == 2 and st["steady"] is True and st["block_cycles"] == 1
    assert st["max_change"] == 0.25 and st["worst_contact"] == "only (L*V)"


def test_seven_cycles_still_compare_single_cycles():
    lv = np.ones((7, 2))
    lv[5, 0] = 1.5  # cycle 6 against 5: 0.5 / 1; in blocks of 2 it would read 0.25
    st = steady_check(_cyc(lv, np.full((7, 2), 4.0)), _means([1.0, 1.0], [4.0, 4.0]), NAMES,
                      CYCLE, DT, 0.9)
    assert st["block_cycles"] == 1 and st["max_change"] == 0.5


def test_the_floor_scales_with_small_means():
    """All means below 1 W: the floor is 0.1 % of the largest (1e-6 W here), not of 1 W."""
    lv = [[1e-3, 1e-9], [1e-3, 1e-9], [1e-3, 2e-9]]
    st = steady_check(_cyc(lv, [[5.0, 3.0]] * 3), _means([1e-3, 1e-9], [5.0, 3.0]), NAMES,
                      CYCLE, DT, 0.02)
    assert st["max_change"] == pytest.approx(1e-9 / 1e-6, rel=1e-9, abs=0)


def test_a_contact_without_steps_in_a_block_does_not_decide():
    """A contact with no steps counted (0/0) has no change; the others still decide."""
    cyc = _cyc([[2.0, 1.0], [2.0, 1.0], [2.5, 1.0]], [[5.0, 3.0]] * 3)
    cyc[:, 1, :] = 0.0
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.3)
    assert st["max_change"] == 0.25 and st["worst_contact"] == "c0 (L*V)" and st["steady"]
    cyc[:, 0, K.AC_FNV] = 0.0  # and when no contact changes, none is named
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.3)
    assert st["max_change"] == 0.0 and st["worst_contact"] is None


@pytest.mark.parametrize(("tol", "steady"), [(0.2, False), (0.25, True), (0.2499, False)])
def test_last_cycle_against_the_one_before_relative_to_the_window_mean(tol, steady):
    """c0's L*V goes 2.0 -> 2.0 -> 2.5 over three cycles; the window mean given is 2.0: the
    change is |2.5 - 2.0| / 2.0 = 0.25 exactly (binary fractions), steady only when
    tol >= 0.25."""
    cyc = _cyc([[2.0, 1.0], [2.0, 1.0], [2.5, 1.0]], [[5.0, 3.0]] * 3)
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, tol)
    assert st["max_change"] == 0.25
    assert st["steady"] is steady
    assert st["worst_contact"] == "c0 (L*V)"
    assert st["tolerance"] == tol


def test_the_load_is_checked_too_and_named():
    cyc = _cyc([[2.0, 1.0]] * 3, [[5.0, 3.0], [5.0, 3.0], [5.0, 3.3]])
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.05)
    assert st["max_change"] == pytest.approx(0.1, rel=1e-12, abs=0)  # 0.3 / 3.0
    assert st["worst_contact"] == "c1 (L)" and st["steady"] is False


def test_a_change_before_the_last_two_cycles_does_not_count():
    """Only the last cycle against the one before it (n < 8): a jump in the first cycle is the
    start-up, not unsteadiness."""
    cyc = _cyc([[9.0, 1.0], [2.0, 1.0], [2.0, 1.0]], [[5.0, 3.0]] * 3)
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.02)
    assert st["steady"] is True and st["max_change"] == 0.0


def test_incomplete_cycles_are_left_out():
    """A cycle holds >= 98 % of cycle_s / dt_s steps to count (20 here: 19.6). The last cycle,
    cut short at 19 steps with a different mean, is not compared; with it gone only two
    complete cycles remain, which agree."""
    lv = [[2.0, 1.0], [2.0, 1.0], [2.0, 1.0], [3.0, 1.0]]
    steps = [[20, 20], [20, 20], [20, 20], [19, 19]]
    cyc = _cyc(lv, [[5.0, 3.0]] * 4, steps)
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.02)
    assert st["cycles_in_window"] == 3 and st["steady"] is True
    # 19.6 steps is the edge: a cycle of exactly 0.98 * 20 counts
    steps[3] = [19.6, 19.6]
    st = steady_check(_cyc(lv, [[5.0, 3.0]] * 4, steps), _means([2.0, 1.0], [5.0, 3.0]), NAMES,
                      CYCLE, DT, 0.02)
    assert st["cycles_in_window"] == 4 and st["steady"] is False
    assert st["max_change"] == pytest.approx(0.5, rel=1e-12, abs=0)


@pytest.mark.parametrize("complete", [0, 1])
def test_fewer_than_two_complete_cycles_cannot_be_steady(complete):
    steps = [[20, 20]] * complete + [[5, 5]] * (3 - complete)
    cyc = _cyc([[2.0, 1.0]] * 3, [[5.0, 3.0]] * 3, steps)
    st = steady_check(cyc, _means([2.0, 1.0], [5.0, 3.0]), NAMES, CYCLE, DT, 0.02)
    assert st["steady"] is False and st["max_change"] is None
    assert st["cycles_in_window"] == complete and st["block_cycles"] == 0
    assert st["worst_contact"] is None
    assert st["note"] == "fewer than 2 complete cycles in the steady window: lengthen the run"


def test_eight_cycles_or_more_compare_blocks_of_a_quarter():
    """n = 8: blocks of 2 cycles, cycles 6-7 against 4-5.  c0's L*V is 1.0 except 1.3 in cycle 5
    and 1.1 in cycle 7: a = (1.0 + 1.1) / 2 = 1.05, b = (1.0 + 1.3) / 2 = 1.15, change 0.1
    over the window mean 1.0.  (Cycle by cycle, 7 against 6, it would read 0.1 too but from
    other cycles: cycle 3's 5.0 would enter a block of the wrong size.)"""
    lv = np.ones((8, 2))
    lv[5, 0], lv[7, 0], lv[3, 0] = 1.3, 1.1, 5.0
    cyc = _cyc(lv, np.full((8, 2), 4.0))
    st = steady_check(cyc, _means([1.0, 1.0], [4.0, 4.0]), NAMES, CYCLE, DT, 0.5)
    assert st["block_cycles"] == 2 and st["cycles_in_window"] == 8
    assert st["max_change"] == pytest.approx(0.1, rel=1e-12, abs=0)
    # twelve cycles: blocks of 3 (cycles 9-11 against 6-8)
    lv = np.ones((12, 2))
    lv[8, 1] = 1.6  # b of c1 = (1 + 1 + 1.6) / 3 = 1.2
    st = steady_check(_cyc(lv, np.full((12, 2), 4.0)), _means([1.0, 1.0], [4.0, 4.0]), NAMES,
                      CYCLE, DT, 0.5)
    assert st["block_cycles"] == 3
    assert st["max_change"] == pytest.approx(0.2, rel=1e-12, abs=0)
    assert st["worst_contact"] == "c1 (L*V)"


def test_an_idle_contact_is_measured_against_the_floor():
    """c1 barely carries load (mean 1e-6 W against c0's 10 W): its L*V doubling is measured
    against 0.1 % of the largest mean (0.01 W), a change of 1e-4, not 100 %."""
    lv = [[10.0, 1e-6], [10.0, 1e-6], [10.0, 2e-6]]
    cyc = _cyc(lv, [[5.0, 3.0]] * 3)
    st = steady_check(cyc, _means([10.0, 1e-6], [5.0, 3.0]), NAMES, CYCLE, DT, 0.02)
    assert st["max_change"] == pytest.approx(1e-6 / 1e-2, rel=1e-9, abs=0)
    assert st["steady"] is True


def test_no_contacts_is_steady():
    st = steady_check(np.zeros((3, 0, K.NAC)), _means([], []), [], CYCLE, DT, 0.02)
    assert st["steady"] is True and st["max_change"] == 0.0 and st["worst_contact"] is None
    assert st["block_cycles"] == 0 and st["note"] == "no contacts"
    assert st["cycles_in_window"] == 0 and st["tolerance"] == 0.02


# ------------------------------------------------------------------ the early stop's comparison
GROUPS = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0]])  # contacts 0 and 1 one group, 2 alone


def test_group_change_is_the_groups_not_the_contacts():
    """Contacts 0 and 1 trade 0.5 W between the blocks: each changes by 50 %, their group by
    none; contact 2's group rises from 1.0 to 1.1: 0.1 / 1.1 (relative to the larger)."""
    lv = np.array([[1.0, 1.0, 1.0], [1.5, 0.5, 1.1]])
    cyc = _cyc(lv, np.full((2, 3), 2.0))
    assert group_block_change(cyc, GROUPS, 1) == pytest.approx(0.1 / 1.1, rel=1e-12, abs=0)


def test_group_change_compares_the_last_two_blocks():
    """k = 2 over 5 cycles: cycles 3-4 against 1-2; cycle 0 is outside both.  Load of group 0
    (contacts 0 + 1) in the blocks: 2 x 2.0 against 2 x 2.5 per contact: 4.0 vs 5.0 -> 0.2."""
    load = np.full((5, 3), 2.0)
    load[0, :] = 50.0
    load[1:3, 0:2] = 2.5
    cyc = _cyc(np.ones((5, 3)), load)
    assert group_block_change(cyc, GROUPS, 2) == pytest.approx(1.0 / 5.0, rel=1e-12, abs=0)


def test_group_change_floor_and_non_finite():
    """An idle group (1e-9 W next to 100 W) doubling is measured against 0.1 W; a NaN sum
    counts as no change."""
    lv = np.array([[50.0, 50.0, 1e-9], [50.0, 50.0, 2e-9]])
    cyc = _cyc(lv, np.full((2, 3), 2.0))
    assert group_block_change(cyc, GROUPS, 1) == pytest.approx(1e-9 / 0.1, rel=1e-9, abs=0)
    cyc[1, 2, K.AC_FNV] = np.nan
    assert group_block_change(cyc, GROUPS, 1) == 0.0
    # all groups below 1 W: the floor is 0.1 % of the largest, not of 1 W
    lv = np.array([[5e-4, 5e-4, 1e-9], [5e-4, 5e-4, 2e-9]])
    cyc = _cyc(lv, np.full((2, 3), 2.0))
    assert group_block_change(cyc, GROUPS, 1) == pytest.approx(1e-9 / 1e-6, rel=1e-9, abs=0)
