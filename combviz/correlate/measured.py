"""Measured accelerometer signals for ``combviz correlate``: a CSV with a time column and one
column per channel, units in the header, or the accelerometer entities of a ``.rrd``
recording (combviz's own: ``accelerometers`` on the ``sim_time`` timeline).

CSV::

    time (s), liner_head_x (m/s^2), tp_aft_z (g)
    0.0000, 0.013, -0.0021
    ...

The time column is named ``time`` or ``t`` (any time unit: s, ms); a channel's unit is any
acceleration pint reads (``m/s^2``, ``m/s**2``, ``ft/s^2``, ``in/s^2``) or ``g`` (standard
gravity, 9.80665 m/s^2; pint alone reads ``g`` as a gram).  Lines starting with ``#`` are
comments.  Everything is converted to SI (s, m/s^2) on reading.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from combviz.errors import InputError
from combviz.outdir import RRD_MAGIC
from combviz.units import to_si

_HEADER = re.compile(r"^\s*(?P<name>[^()\[\]]+?)\s*[(\[]\s*(?P<unit>[^()\[\]]+?)\s*[)\]]\s*$")
G_WORD = re.compile(r"(?<![A-Za-z_])(g|gn|g0|G)(?![A-Za-z_])")  # standard gravity
TIME_NAMES = ("time", "t")
MAX_BYTES = 512 * 10**6


@dataclass
class Measured:
    """Measured channels on one time base (SI)."""

    path: Path
    t_s: np.ndarray
    channels: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)  # each channel's unit as written
    kind: str = "csv"

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if self.t_s.size > 1 else 0.0


def accel_factor(unit: str, *, file: Path, column: str) -> float:
    """m/s^2 per ``unit`` (``g`` is standard gravity)."""
    text = G_WORD.sub("standard_gravity", unit.replace("^", "**"))
    try:
        return to_si(f"1 {text}", "m/s**2")
    except ValueError as exc:
        raise InputError(f"unknown or non-acceleration unit '{unit}' ({exc})", file=str(file),
                         key=f"column {column}", value=unit,
                         expected="an acceleration: m/s^2, g, ft/s^2, in/s^2") from None


def read_measured(path: str | Path) -> Measured:
    path = Path(path)
    if not path.exists():
        raise InputError("measured file not found", file=str(path), key="--measured",
                         expected="a CSV (time + one column per channel) or a .rrd recording")
    if not path.is_file():
        raise InputError("is not a regular file", file=str(path), key="--measured",
                         expected="a CSV or a .rrd recording")
    if path.stat().st_size > MAX_BYTES:
        raise InputError(f"is {path.stat().st_size / 1e6:.0f} MB, too large", file=str(path),
                         key="--measured", expected=f"at most {MAX_BYTES // 10**6} MB")
    with path.open("rb") as fh:
        head = fh.read(4)
    m = read_rrd(path) if head == RRD_MAGIC or path.suffix == ".rrd" else read_csv(path)
    check_time(m.t_s, path)
    return m


def check_time(t: np.ndarray, path: Path) -> None:
    if t.size < 4:
        raise InputError(f"only {t.size} samples", file=str(path),
                         expected="a record of at least a few cycles")
    d = np.diff(t)
    bad = np.nonzero(d <= 0)[0]
    if bad.size:
        i = int(bad[0])
        raise InputError(f"time is not increasing: sample {i + 2} ({t[i + 1]:.6g} s) follows "
                         f"{t[i]:.6g} s", file=str(path), key="time",
                         expected="strictly increasing times")


def read_csv(path: Path) -> Measured:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the measured file ({exc})", file=str(path)) from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise InputError("empty measured file", file=str(path),
                         expected="a header 'time (s), CHANNEL (m/s^2), ...' and rows")
    rows = list(csv.reader(lines))
    header = [h.strip() for h in rows[0]]
    names, units = [], []
    for h in header:
        mt = _HEADER.match(h)
        if not mt:
            raise InputError(f"column '{h}' has no unit in the header", file=str(path),
                             key="header", value=h,
                             expected="NAME (UNIT), e.g. 'time (s)', 'liner_head_x (m/s^2)'")
        names.append(mt.group("name").strip())
        units.append(mt.group("unit").strip())
    tcol = [i for i, n in enumerate(names) if n.lower() in TIME_NAMES]
    if not tcol:
        raise InputError("no time column", file=str(path), key="header", value=",".join(header),
                         expected="a column named 'time (s)' (or 't (s)', any time unit)")
    ti = tcol[0]
    try:
        t_factor = to_si(f"1 {units[ti]}", "s")
    except ValueError as exc:
        raise InputError(f"unknown time unit '{units[ti]}' ({exc})", file=str(path),
                         key=f"column '{header[ti]}'", value=units[ti],
                         expected="a time unit: s, ms") from None
    chans = [i for i in range(len(names)) if i != ti]
    if not chans:
        raise InputError("no channel columns", file=str(path), key="header",
                         expected="one column per accelerometer besides time")
    seen = set()
    for i in chans:
        if names[i] in seen:
            raise InputError("a channel appears twice", file=str(path), key="header",
                             value=names[i])
        seen.add(names[i])
    factors = {i: accel_factor(units[i], file=path, column=header[i]) for i in chans}
    data = np.empty((len(rows) - 1, len(names)))
    for r, row in enumerate(rows[1:]):
        if len(row) != len(names):
            raise InputError(f"row {r + 2} has {len(row)} values, the header {len(names)}",
                             file=str(path), line=None)
        try:
            vals = [float(v) for v in row]
        except ValueError:
            raise InputError(f"row {r + 2} holds a value that is not a number", file=str(path),
                             value=",".join(row)[:80]) from None
        if not all(math.isfinite(v) for v in vals):
            raise InputError(f"row {r + 2} holds a value that is not finite", file=str(path),
                             value=",".join(row)[:80])
        data[r] = vals
    return Measured(path=path, t_s=data[:, ti] * t_factor,
                    channels={names[i]: data[:, i] * factors[i] for i in chans},
                    units={names[i]: units[i] for i in chans}, kind="csv")


def read_rrd(path: Path) -> Measured:
    """The ``accelerometers`` entity of a recording: its series names (``NAME m/s²``, static)
    and its rows (one scalar per accelerometer) on the ``sim_time`` timeline."""
    from combviz.record.measured import read_accelerometers

    try:
        names, t, values = read_accelerometers(path)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a torn or foreign file
        raise InputError(f"cannot read the recording ({type(exc).__name__}: {exc})",
                         file=str(path), expected="a rerun .rrd recording") from None
    if not names:
        raise InputError("the recording holds no accelerometers entity", file=str(path),
                         expected="a combviz recording of a design with accelerometers")
    return Measured(path=path, t_s=t, channels={n: values[:, i] for i, n in enumerate(names)},
                    units={n: "m/s^2" for n in names}, kind="rrd")
