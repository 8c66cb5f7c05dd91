"""Hardness of a wearing surface: hardness-temperature tables and the reference default.

A table is a TOML file in ``assets/materials/`` (named by its stem in
``materials.NAME.hardness_table``, or given as a path)::

    name = "Hastelloy X ..."
    columns = ["temperature", "hardness"]
    units = ["degC", "HV"]          # any pint temperature unit; HV or any pressure unit
    data = [[20, 200], [540, 168], ...]
    source = "..."                  # where the numbers come from (required)
    note = "..."

The hardness at a temperature is interpolated linearly in temperature; outside the table it
is clamped to the end value and flagged (``clamped``).

Which hardness a contact's wear uses (the first that applies), always reported as
``hardness_source``:

1. ``wear.hardness_pa`` of the contact;
2. the wearing side's material ``hardness_table`` at ``wear.temperature_k``;
3. the material's fixed ``hardness_pa``;
4. the default H = 0.78 GPa (~80 HV), back-computed from the reference's nozzle and
   floating-seal numbers (Archard K L V / (3 H) with K = 5e-4, 8000 h and the stated worn
   areas reproduces both predicted depths with this H).
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from combviz.design.assets import available_tables, find_table, materials_dir  # noqa: F401
from combviz.units import convert, to_si

DEFAULT_HARDNESS_PA = 0.78e9
DEFAULT_HARDNESS_SOURCE = (
    "default 0.78 GPa (~80 HV): back-computed from the reference's nozzle and floating-seal "
    "numbers (~80 HV)"
)


@dataclass(frozen=True)
class HardnessTable:
    name: str
    file: str
    temperature_k: np.ndarray  # increasing
    hardness_pa: np.ndarray
    source: str
    note: str = ""

    def at(self, temperature_k: float) -> tuple[float, bool]:
        """(hardness Pa, clamped) at ``temperature_k``: linear in temperature, clamped to the
        end values outside the table (clamped = True)."""
        t = float(temperature_k)
        lo, hi = self.temperature_k[0], self.temperature_k[-1]
        clamped = bool(t < lo or t > hi)
        return float(np.interp(t, self.temperature_k, self.hardness_pa)), clamped


@dataclass(frozen=True)
class Hardness:
    """The hardness a contact's wear uses and where it came from."""

    value_pa: float
    source: str
    clamped: bool = False
    table: str | None = None
    temperature_k: float | None = None


def _temperature_to_k(x, unit: str) -> float:
    if isinstance(x, str):
        from combviz.design.model import _temperature_k

        return _temperature_k(x)
    return convert(float(x), unit, "K")


def _hardness_to_pa(x, unit: str) -> float:
    if isinstance(x, str):
        return to_si(x, "Pa")
    return to_si(f"{float(x)!r} {unit}", "Pa")


@functools.lru_cache(maxsize=64)
def _load(path: str, mtime: float) -> HardnessTable:
    raw = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    where = f"hardness table {path}"
    cols = [str(c).lower() for c in raw.get("columns", ["temperature", "hardness"])]
    if "temperature" not in cols or "hardness" not in cols:
        raise ValueError(f"{where}: columns must include 'temperature' and 'hardness', got {cols}")
    units = list(raw.get("units", ["K", "Pa"]))
    if len(units) != len(cols):
        raise ValueError(f"{where}: {len(units)} units for {len(cols)} columns")
    it, ih = cols.index("temperature"), cols.index("hardness")
    data = raw.get("data", [])
    if len(data) < 1:
        raise ValueError(f"{where}: no data rows")
    if not raw.get("source"):
        raise ValueError(f"{where}: needs a 'source' saying where the values come from")
    try:
        t = np.array([_temperature_to_k(row[it], units[it]) for row in data])
        h = np.array([_hardness_to_pa(row[ih], units[ih]) for row in data])
    except (ValueError, IndexError, TypeError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    order = np.argsort(t)
    t, h = t[order], h[order]
    if np.any(np.diff(t) <= 0):
        raise ValueError(f"{where}: temperatures must be distinct")
    if np.any(h <= 0):
        raise ValueError(f"{where}: hardness must be > 0")
    return HardnessTable(
        name=str(raw.get("name", Path(path).stem)),
        file=str(path),
        temperature_k=t,
        hardness_pa=h,
        source=str(raw["source"]).strip(),
        note=str(raw.get("note", "")).strip(),
    )


def load_table(name: str) -> HardnessTable:
    """Read (cached) hardness table ``name`` (stem in assets/materials/ or a path)."""
    p = find_table(name)
    return _load(str(p.resolve()), p.stat().st_mtime)


def resolve_hardness(design, contact) -> Hardness:
    """The hardness the wear of ``contact`` (a Contact with a ``wear`` spec) uses."""
    w = contact.wear
    if w.hardness_pa is not None:
        return Hardness(w.hardness_pa, "contact wear.hardness_pa")
    mat_name = None
    if contact.materials is not None:
        mat_name = contact.materials[0 if w.side == "a" else 1]
    if mat_name is None:
        return Hardness(
            DEFAULT_HARDNESS_PA, DEFAULT_HARDNESS_SOURCE + "; the contact names no materials"
        )
    mat = design.materials[mat_name]
    skipped = ""
    if mat.hardness_table is not None:
        if w.temperature_k is not None:
            tab = load_table(mat.hardness_table)
            h, clamped = tab.at(w.temperature_k)
            src = (
                f"table '{mat.hardness_table}' ({tab.name}) at {w.temperature_k - 273.15:.0f} degC"
                f"{' (clamped: outside the table)' if clamped else ''}; "
                "approximate literature values"
            )
            return Hardness(h, src, clamped, mat.hardness_table, w.temperature_k)
        skipped = (
            f"; material '{mat_name}' has table '{mat.hardness_table}' but "
            "wear.temperature_k is not given"
        )
    if mat.hardness_pa is not None:
        return Hardness(mat.hardness_pa, f"material '{mat_name}' hardness_pa{skipped}")
    return Hardness(
        DEFAULT_HARDNESS_PA,
        DEFAULT_HARDNESS_SOURCE + (skipped or f"; material '{mat_name}' gives no hardness"),
    )
