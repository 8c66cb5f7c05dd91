"""The steady check of a run's window: are its last cycles' means those of the cycles before?

Kept apart from the engine (a pure function of the per-cycle accumulators) so that it is tested
and mutation-tested on its own (``tests/test_steady.py``)."""

from __future__ import annotations

import numpy as np

from combviz.engine import kernel as K


def steady_check(cyc: np.ndarray, means: dict[str, np.ndarray], contact_names: list[str],
                 cycle_s: float, dt_s: float, tol: float) -> dict:
    """Compare each contact's mean L*V and L over the last block of complete cycles with the
    block before it, relative to the window mean (floored at 0.1 % of the largest contact's
    mean, so idle contacts do not dominate).

    ``cyc`` (cycles, contacts, K.NAC) holds the per-cycle sums of the window (K.AC_N: steps);
    a cycle is complete when it holds at least 98 % of ``cycle_s / dt_s`` steps.  A block is one
    cycle, or n // 4 cycles when the window holds n >= 8 (averaging out the jitter of a cycle
    that is not a whole number of steps).  Steady when the largest change is within ``tol``."""
    out = {"tolerance": tol, "cycle_s": cycle_s, "cycles_in_window": 0}
    if cyc.shape[1] == 0:
        out.update(steady=True, max_change=0.0, worst_contact=None, block_cycles=0,
                   note="no contacts")
        return out
    counts = cyc[:, 0, K.AC_N]
    expected = cycle_s / dt_s
    complete = [i for i in range(cyc.shape[0]) if counts[i] >= 0.98 * expected]
    n = len(complete)
    out["cycles_in_window"] = n
    if n < 2:
        out.update(steady=False, max_change=None, worst_contact=None, block_cycles=0,
                   note="fewer than 2 complete cycles in the steady window: lengthen the run")
        return out
    k = max(1, n // 4)  # one cycle below 8
    last, prev = complete[n - k:], complete[n - 2 * k:n - k]
    worst, worst_c = 0.0, None
    for q, col, ref in (("L*V", K.AC_FNV, means["mean_lv_w"]),
                        ("L", K.AC_FN, means["mean_load_n"])):
        with np.errstate(invalid="ignore", divide="ignore"):  # a contact with no steps: 0/0
            a = cyc[last, :, col].sum(0) / cyc[last, :, K.AC_N].sum(0)
            b = cyc[prev, :, col].sum(0) / cyc[prev, :, K.AC_N].sum(0)
            scale = np.maximum(np.abs(ref), 1e-3 * max(np.abs(ref).max(), 1e-30))
            ch = np.abs(a - b) / scale
        ch[~np.isfinite(ch)] = 0.0
        j = int(np.argmax(ch))
        if ch[j] > worst:
            worst, worst_c = float(ch[j]), f"{contact_names[j]} ({q})"
    out.update(steady=bool(worst <= tol), max_change=worst, worst_contact=worst_c,
               block_cycles=k)
    return out


def group_block_change(cyc: np.ndarray, members: np.ndarray, k: int) -> float:
    """The early stop's comparison: the largest relative change of a contact group's mean L*V
    or L between the last ``k`` cycles of ``cyc`` (cycles, contacts, K.NAC) and the ``k``
    before them.  ``members`` (groups, contacts) sums contacts into groups.  Relative to the
    larger of the two means, floored at 0.1 % of the largest group's (an idle group does not
    decide); a change that is not finite counts as none."""
    n = cyc.shape[0]
    last, prev = cyc[n - k:n], cyc[n - 2 * k:n - k]
    worst = 0.0
    for col in (K.AC_FNV, K.AC_FN):
        a = members @ (last[:, :, col].sum(0) / np.maximum(last[:, :, K.AC_N].sum(0), 1.0))
        b = members @ (prev[:, :, col].sum(0) / np.maximum(prev[:, :, K.AC_N].sum(0), 1.0))
        ref = np.maximum(np.abs(a), np.abs(b))
        scale = np.maximum(ref, 1e-3 * max(ref.max(), 1e-30))
        ch = np.abs(a - b) / scale
        worst = max(worst, float(np.max(np.where(np.isfinite(ch), ch, 0.0))))
    return worst
