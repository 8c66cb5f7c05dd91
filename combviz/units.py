"""Unit handling: SI inside, any value may be given as a string with units.

``to_si("65700 lbf/in", "N/m")`` -> 11505771.6...  A plain number is taken as already SI.
"""

from __future__ import annotations

import functools
import math
import os
import re
from pathlib import Path

import pint

_ANGLE_RATE = re.compile(r"rad|rpm|rev|turn|deg|cycle", re.IGNORECASE)
# "mil" is a thousandth of an inch to anyone who measures clearances; pint reads it as an angle
# (the artillery mil) and then as dimensionless. Read as pint's "thou".
_MIL = re.compile(r"(?<![A-Za-z_])mils?(?![A-Za-z_])")
_NUM_UNIT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z_°].*?)\s*$")


def _cache_folder() -> Path | None:
    """Where pint keeps its parsed unit definitions (beside combviz's compiled kernels): parsing
    them is most of a registry's 0.4-0.8 s start-up, reading them back takes 0.06 s."""
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "combviz" / "pint"
    try:
        root.mkdir(parents=True, exist_ok=True)
    except OSError:  # no writable cache: parse the definitions every time
        return None
    return root if os.access(root, os.W_OK) else None


@functools.cache
def registry() -> pint.UnitRegistry:
    folder = _cache_folder()
    try:
        ureg = pint.UnitRegistry(cache_folder=folder) if folder else pint.UnitRegistry()
    except Exception:  # noqa: BLE001 - a torn or foreign cache file: parse afresh
        ureg = pint.UnitRegistry()
    # Vickers hardness as a pressure: HV is kgf/mm^2 (ISO 6507); 1 HV = 9.80665 MPa.
    ureg.define("HV = kilogram_force / millimeter ** 2 = vickers")
    return ureg


@functools.cache
def _target(unit: str):
    return registry().Unit(unit) if unit else registry().dimensionless


def to_si(value: object, unit: str) -> float:
    """Convert ``value`` (number, or string such as ``"37.5 lbf"``) to ``unit`` magnitude.

    Raises ValueError with a message saying what was expected.
    """
    if isinstance(value, bool):
        raise ValueError(f"expected a number or a quantity string in {unit or 'no unit'}")
    if isinstance(value, int | float):
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"{value!r} is not a finite number; expected a number in "
                             f"{unit or 'no unit'}")
        return x
    if isinstance(value, str):
        x = _str_to_si(value, unit)
        if not math.isfinite(x):
            raise ValueError(f"'{value}' is not a finite quantity; expected a finite number in "
                             f"{unit or 'no unit'}")
        return x
    raise ValueError(f"expected a number or a quantity string in {unit or 'no unit'}")


def _str_to_si(value: str, unit: str) -> float:
    """A quantity string's magnitude in ``unit`` (may be non-finite: to_si checks)."""
    ureg = registry()
    value = _MIL.sub("thou", value)
    try:
        m = _NUM_UNIT.match(value)
        # "350 degC": number and unit apart, so offset units (temperatures) work
        q = ureg.Quantity(float(m.group(1)), m.group(2)) if m else ureg.Quantity(value.strip())
    except Exception as exc:  # pint raises many kinds
        raise ValueError(f"cannot read '{value}' as a quantity ({exc})") from None
    target = _target(unit)
    try:
        if isinstance(q, int | float):
            if unit and not ureg.Quantity(1, target).dimensionless:
                raise ValueError(f"'{value}' has no unit; expected a quantity in {unit}")
            return float(q)
        if unit == "Hz" and _ANGLE_RATE.search(value):
            # pint treats the radian as 1: "15 rad/s" or "1 rpm" would come out 2 pi off in Hz
            return float(q.to("radian / second").magnitude) / (2.0 * math.pi)
        return float(q.to(target).magnitude)
    except pint.DimensionalityError:
        raise ValueError(
            f"'{value}' has units of {q.dimensionality}, expected a quantity in {unit or 'no unit'}"
        ) from None


def format_dual(value_si: float, unit_si: str, unit_imperial: str, *, digits: int = 4) -> str:
    """'162.6 N (36.55 lbf)': both unit systems, where engineers read both."""
    ureg = registry()
    imp = ureg.Quantity(value_si, unit_si).to(unit_imperial).magnitude
    return f"{value_si:.{digits}g} {unit_si} ({imp:.{digits}g} {unit_imperial})"
