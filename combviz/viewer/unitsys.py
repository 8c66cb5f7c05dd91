"""The viewer's unit systems: SI (the design file's display units) and US customary, as pure
conversions (no viser; tested without a server).

A control keeps its value in its SI display unit (:mod:`combviz.viewer.controls`: µm, mm, N,
kPa, °C ...).  :func:`control_in` gives the same control in another system (label, unit,
range and the SI mapping converted, so :func:`combviz.viewer.controls.parse_typed` reads what
a person types in that system, "0.25 mm" included); :func:`to_system` / :func:`from_system`
move a value between the two.  Factors come from pint (:func:`combviz.units.registry`); the
table's factors are the report's (:mod:`combviz.report._util`), so the viewer, the report and
the CSV agree to the last digit.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

from combviz.report._util import M_PER_IN, MM_PER_IN, N_PER_LBF
from combviz.viewer import controls as ctl

SI = "SI"
US = "US customary"
SYSTEMS = (SI, US)

# SI display unit -> US customary display unit (pint reads both spellings)
US_UNIT = {
    "µm": "in",
    "mm": "in",
    "N": "lbf",
    "N/mm": "lbf/in",
    "N/µm": "lbf/in",
    "kPa": "psi",
    "°C": "°F",
    "N·m": "lbf·in",
}
_PINT = {"µm": "micrometer", "°C": "degC", "°F": "degF", "N·m": "N*m", "lbf·in": "lbf*inch",
         "N/µm": "N/micrometer", "in": "inch"}
US_DIGITS = 5  # significant digits a US field shows (SI fields show the value as stored)


def check_system(system: str) -> str:
    if system not in SYSTEMS:
        raise ValueError(f"unit system {system!r} is not one of {list(SYSTEMS)}")
    return system


@functools.cache
def linear(si_unit: str, us_unit: str) -> tuple[float, float]:
    """(a, b) with us = a * si + b between two display units (b: temperature offsets)."""
    from combviz.units import registry

    ureg = registry()
    q = ureg.Quantity

    def conv(x: float) -> float:
        return float(q(x, _PINT.get(si_unit, si_unit)).to(_PINT.get(us_unit, us_unit)).magnitude)

    b = conv(0.0)
    return conv(1.0) - b, b


def control_in(c: ctl.Control, system: str) -> ctl.Control:
    """``c`` as shown in ``system``: for US customary a control of an SI display unit in
    :data:`US_UNIT` gets the US unit in its label, its range and its SI mapping converted;
    everything else (SI, choices, whole numbers, unitless, mrad, Hz, h) is ``c`` itself."""
    check_system(system)
    if system == SI or c.kind != "number" or c.unit not in US_UNIT:
        return c
    us = US_UNIT[c.unit]
    a, b = linear(c.unit, us)
    # si = disp * scale + offset and disp = (us - b) / a
    scale = c.scale / a
    offset = c.offset - b * c.scale / a
    label = c.label.replace(f"({c.unit})", f"({us})")
    if label == c.label:
        label = f"{c.label} ({us})"

    def cv(x):
        return None if x is None else _tidy(a * x + b)

    return dataclasses.replace(c, label=label, unit=us, scale=scale, offset=offset,
                               min=cv(c.min), max=cv(c.max),
                               step=None if c.step is None else _tidy(a * c.step))


def _tidy(x: float) -> float:
    return float(f"{x:.10g}")


def to_system(c: ctl.Control, shown: ctl.Control, value: Any) -> Any:
    """A value of control ``c`` (its SI display unit) in the unit of ``shown``."""
    if shown is c or c.kind != "number":
        return value
    return shown.from_si(c.to_si(value))


def from_system(c: ctl.Control, shown: ctl.Control, value: Any) -> Any:
    """A value typed in ``shown``'s unit as a value of ``c`` (its SI display unit); a value
    at ``shown``'s range ends that rounding would put past ``c``'s is put on them."""
    if shown is c or c.kind != "number":
        return value
    v = c.from_si(shown.to_si(value))
    for end in (c.min, c.max):
        if end is not None and math.isclose(v, end, rel_tol=1e-9, abs_tol=1e-12):
            v = float(end)
    return v


def display_text(c: ctl.Control, shown: ctl.Control, value: Any) -> Any:
    """What the field of ``c`` shows in ``shown``'s unit for the SI display value ``value``:
    the value as stored in SI; ``US_DIGITS`` significant digits in US units."""
    if shown is c or c.kind != "number":
        return ctl.display_text(c, value)
    return f"{float(to_system(c, shown, value)):.{US_DIGITS}g}"


def parse_typed(c: ctl.Control, shown: ctl.Control, text: Any) -> Any:
    """What a person typed into the field of ``c`` shown as ``shown``, as a value of ``c``
    (validated in both: ControlError quoting the field as shown)."""
    if shown is c:
        return ctl.parse_typed(c, text)
    return ctl.validate(c, from_system(c, shown, ctl.parse_typed(shown, text)))


# --------------------------------------------------------------------------- figures

# table row key -> (SI title, US title, SI -> US factor, US significant digits)
TABLE_US = {
    "load_n": ("L (lbf)", 1.0 / N_PER_LBF, "{:.2f}"),
    "v_mm_s": ("V_rub (in/s)", 1.0 / MM_PER_IN, "{:.5f}"),
    "lv_w": ("L·V_slip (lbf·in/s)", 1.0 / (N_PER_LBF * M_PER_IN), "{:.4g}"),
    "depth_mm": ("wear depth (in)", 1.0 / MM_PER_IN, "{:.5f}"),
    "worst_mm": ("worst junction (in)", 1.0 / MM_PER_IN, "{:.5f}"),
    "limit_mm": ("limit (in)", 1.0 / MM_PER_IN, "{:.5f}"),
}


def table_title(key: str, title: str, system: str) -> str:
    """A group-table column title in ``system`` (``title``: the SI one)."""
    if system == SI or key not in TABLE_US:
        return title
    us_title = TABLE_US[key][0]
    if key == "depth_mm" and title.startswith("depth at"):  # "depth at 8,000 h (mm)"
        return title.replace("(mm)", "(in)")
    return us_title


def table_cell(x: float | None, key: str, system: str, si_fmt) -> str:
    """A group-table figure (row key ``key``, SI display value ``x``) in ``system``;
    ``si_fmt(x, key)`` formats SI figures."""
    if system == SI or key not in TABLE_US or x is None:
        return si_fmt(x, key)
    _, factor, pattern = TABLE_US[key]
    return pattern.format(x * factor)


def length(x_m: float, system: str, *, digits: int = 3) -> str:
    """'100 mm' / '3.94 in': a length in ``system``."""
    if system == US:
        return f"{x_m / M_PER_IN:.{digits}g} in"
    if abs(x_m) >= 1.0:
        return f"{x_m:.{digits}g} m"
    return f"{1e3 * x_m:.{digits}g} mm"


def depth_mm(x_mm: float, system: str) -> tuple[float, str]:
    """A wear depth given in mm as (value, unit) in ``system`` (the legend's scale)."""
    if system == US:
        return x_mm / MM_PER_IN, "in"
    return x_mm, "mm"


def force(x_n: float, system: str) -> str:
    if system == US:
        return f"{x_n / N_PER_LBF:.4g} lbf"
    return f"{x_n:.4g} N"


def velocity(x_m_s: float, system: str) -> str:
    if system == US:
        return f"{x_m_s / M_PER_IN:.4g} in/s"
    return f"{1e3 * x_m_s:.4g} mm/s"


def power(x_w: float, system: str) -> str:
    if system == US:
        return f"{x_w / (N_PER_LBF * M_PER_IN):.4g} lbf·in/s"
    return f"{x_w:.4g} W"


def mass(x_kg: float, system: str) -> str:
    from combviz.report._util import KG_PER_LB

    if system == US:
        return f"{x_kg / KG_PER_LB:.4g} lb"
    return f"{x_kg:.4g} kg"


def inertia(x_kg_m2: float, system: str) -> str:
    from combviz.report._util import KG_PER_LB

    if system == US:
        return f"{x_kg_m2 / (KG_PER_LB * M_PER_IN ** 2):.4g} lb·in²"
    return f"{x_kg_m2:.4g} kg·m²"


def nice_length_m(size_m: float, *, fraction: float = 0.2, system: str = SI) -> float:
    """A round scale-bar length near ``fraction`` of ``size_m``: 1, 2 or 5 times a power of
    ten of the system's unit (mm for SI, inch for US)."""
    unit = M_PER_IN if system == US else 1e-3
    target = max(fraction * size_m / unit, 1e-12)
    p = 10.0 ** math.floor(math.log10(target))
    best = min((m * p for m in (1.0, 2.0, 5.0, 10.0)), key=lambda v: abs(math.log(v / target)))
    return best * unit


__all__ = ["SI", "SYSTEMS", "US", "control_in", "display_text", "from_system", "nice_length_m",
           "parse_typed", "table_cell", "table_title", "to_system"]
