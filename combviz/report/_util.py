"""Formatting, unit conversion and atomic file writing shared by the report writers.

Pure helpers: no simulation imports, nothing global changed.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from combviz.fileio import number  # noqa: F401 - re-exported: the report modules use it

DASH = "—"

# exact definitions (NIST)
N_PER_LBF = 4.4482216152605
M_PER_IN = 0.0254
KG_PER_LB = 0.45359237
MM_PER_IN = 25.4

# readable labels for the contact groups of the MS9E study; other groups show their key
GROUP_LABELS = {
    "nozzle_liner": "Fuel nozzle / liner",
    "hula_top": "Hula seal, top fingers",
    "hula_side": "Hula seal, side fingers",
    "hula_bottom": "Hula seal, bottom fingers",
    "hula_oblique": "Hula seal, oblique fingers",
    "floating_seal": "Floating seal",
    "liner_stops": "Liner stops",
}

# readable names of the MS9E template's contacts and junctions, by pattern (first match wins)
_CONTACT_PATTERNS = (
    (r"stop_(\d+)_aft_face", "liner stop {0}, loaded fore-aft face"),
    (r"stop_(\d+)_fwd_face", "liner stop {0}, rebound fore-aft face"),
    (r"stop_(\d+)_lateral_cw", "liner stop {0}, lateral face (clockwise side)"),
    (r"stop_(\d+)_lateral_ccw", "liner stop {0}, lateral face (counter-clockwise side)"),
    (r"stop_(\d+)", "liner stop {0}"),
    (r"finger_(\d+)", "hula finger {0}"),
    (r"collar_fwd", "fuel-nozzle collar, forward sphere"),
    (r"collar_aft", "fuel-nozzle collar, aft sphere"),
    (r"(outer|inner)_seal_nozzle_(\d+)", "{0} floating seal on the first-stage nozzle, edge {1}"),
    (r"(outer|inner)_seal_tp_(\d+)", "{0} floating seal on the TP aft frame, edge {1}"),
    (r"(outer|inner)_seal_nozzle", "{0} floating seal on the first-stage nozzle"),
    (r"(outer|inner)_seal_tp", "{0} floating seal on the TP aft frame"),
)
DRIVER_MEANING = {
    # what the label means, not what the group's numbers are: those are said per group
    # (combviz.verdict.driver_text), a load-driven group may rub fast too
    "load": ("its load stands out more than its rubbing speed (or its rubbing is not harmonic "
             "at the excitation); reduce the wear by changing where the load goes (move the "
             "liner stops, change the load distribution)"),
    "velocity": ("harmonic rubbing at the excitation whose speed stands out more than its "
                 "load; reduce the wear by changing the dynamics (mass, inertia, CG location, "
                 "spring constants)"),
}


def fmt(x, sig: int = 3, *, unit: str = "") -> str:
    """``sig`` significant digits, plain notation for everyday magnitudes; DASH for no value."""
    v = number(x)
    if v is None:
        return DASH
    if v == 0:
        s = "0"
    elif 1e-4 <= abs(v) < 1e6:
        r = float(f"{v:.{sig - 1}e}")  # round first: 9.996 -> 10.0 has a new magnitude
        s = f"{r:.{max(sig - 1 - math.floor(math.log10(abs(r))), 0)}f}"
    else:
        s = f"{v:.{sig - 1}e}"
    return f"{s} {unit}" if unit else s


def fmt_hours(x) -> str:
    v = number(x)
    return DASH if v is None else f"{v:,.0f} h"


def dual(x, to_imp: Callable[[float], float], unit_si: str, unit_imp: str, sig: int = 3) -> str:
    """'162.6 N (36.6 lbf)'; DASH for no value."""
    v = number(x)
    if v is None:
        return DASH
    return f"{fmt(v, sig)} {unit_si} ({fmt(to_imp(v), sig)} {unit_imp})"


def load_dual(n) -> str:
    return dual(n, lambda v: v / N_PER_LBF, "N", "lbf", 4)


def velocity_dual(m_s) -> str:
    v = number(m_s)
    return DASH if v is None else dual(v * 1e3, lambda mm: mm / MM_PER_IN, "mm/s", "in/s")


def lv_dual(w) -> str:
    return dual(w, lambda v: v / (N_PER_LBF * M_PER_IN), "W", "lbf·in/s")


def depth_dual(mm) -> str:
    return dual(mm, lambda v: v / MM_PER_IN, "mm", "in")


def mass_dual(kg) -> str:
    return dual(kg, lambda v: v / KG_PER_LB, "kg", "lb")


def key_name(key: str) -> str | None:
    """The descriptive name of a group, junction or contact key ('hula_oblique' -> 'Hula seal,
    oblique fingers ...', 'stop_1_fwd_face' -> 'liner stop 1, rebound fore-aft face'); None for a
    key combviz has no name for."""
    import re

    if key in GROUP_LABELS:
        return GROUP_LABELS[key]
    for pat, text in _CONTACT_PATTERNS:
        m = re.fullmatch(pat, key)
        if m:
            parts = [str(int(g)) if g.isdigit() else g for g in m.groups()]
            out = text.format(*parts)
            return out[0].upper() + out[1:]
    return None


def plain_label(key: str) -> str:
    """'Liner stops (liner_stops)' for a known key, else the key (plain text, no markdown)."""
    pretty = key_name(key)
    return f"{pretty} ({key})" if pretty else key


def group_label(key: str) -> str:
    """'Liner stops (`liner_stops`)' for a known group, junction or contact key (markdown)."""
    pretty = key_name(key)
    return f"{pretty} (`{key}`)" if pretty else f"`{key}`"


def md_cell(x) -> str:
    """A value as a markdown table cell (pipes escaped, DASH for nothing)."""
    if x is None or x == "":
        return DASH
    return str(x).replace("|", "\\|").replace("\n", " ")


def md_table(header: list[str], rows: list[list]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(md_cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"

