"""The viewer's design controls as data, and the pure mapping from control values to commands
and to design overrides.  No viser, no physics: tested without a server.

A :class:`Control` is one input in the browser: a label and display unit, a range, and the
combustor-template key path it sets (``stops.lateral_clearance_m`` item 0, ...).  Values are
kept in *display units* (µm, mm, N, kPa, °C); ``si = value * scale + offset``.

* :func:`controls_for` lists the controls of a combustor template (three stops give three
  fore-aft and three lateral clearances, ...).
* :func:`initial_values` reads the current display values from a template spec.
* :func:`validate` checks a value against its control (viser does not clamp a number input
  or slider to its range): a :class:`ControlError` quotes the value and the range.
* :func:`parse_typed` reads what a person typed into a number field (a text field: a browser
  number input strips what it cannot parse, so "1e309" would arrive as 1309 and "0x10" as 10):
  a plain decimal number in the display unit, or a number with its unit ("0.25 mm"); anything
  else (hex, "nan", "inf", "1e309", "", words) is a :class:`ControlError`.
  :func:`display_text` is the text a field shows for a value.
* :func:`command_for` turns a browser value into a queued :class:`Command` (validated).
* :func:`design_overrides` turns all current values into the key-path overrides of the
  template (whole lists for per-stop and (y, z) values), only those that differ from the spec.
"""

from __future__ import annotations

import copy
import math
import re
from dataclasses import dataclass
from typing import Any

from combviz.viewer.command_queue import Command

# folders, in the order the browser shows them
FOLDERS = (
    "Liner stops",
    "Misalignment",
    "Hula seal",
    "Aft mount",
    "Loads",
    "Installation",
    "Temperatures and materials",
)


class ControlError(ValueError):
    """A value a control cannot take; the message names the control, value and range."""


@dataclass(frozen=True)
class Control:
    key: str  # unique: the path, plus [i] for a list item, plus .field for an item's field
    label: str  # shown in the browser, with the display unit
    folder: str
    path: str  # template key path the value goes to
    unit: str = ""  # display unit
    scale: float = 1.0  # si = value * scale + offset
    offset: float = 0.0
    min: float | None = None
    max: float | None = None
    step: float | None = None
    kind: str = "number"  # number | int | choice
    options: tuple[str, ...] = ()
    index: int | None = None  # item of a list / (y, z) pair
    field: str | None = None  # field of a list item (a harmonic's frequency_hz)
    hint: str = ""

    def to_si(self, value: Any) -> Any:
        if self.kind == "choice":
            return value
        if self.kind == "int":
            return int(value)
        return float(value) * self.scale + self.offset

    def from_si(self, si: Any) -> Any:
        if self.kind == "choice":
            return si
        if self.kind == "int":
            return int(si)
        return _tidy((float(si) - self.offset) / self.scale)


def _tidy(x: float) -> float:
    """Round away binary noise of a unit conversion (2.5e-4 / 1e-6 = 249.99999999999997)."""
    return float(f"{x:.10g}")


# --------------------------------------------------------------------------- the controls


def controls_for(spec, *, hardness_tables: tuple[str, ...] = ()) -> list[Control]:
    """The controls of a combustor template ``spec`` (a CombustorSpec); [] without one."""
    if spec is None:
        return []
    out: list[Control] = []
    add = out.append
    um, mm = 1e-6, 1e-3
    f = "Liner stops"
    for name, what in (("fore_aft_clearance_m", "fore-aft"), ("lateral_clearance_m", "lateral")):
        for i in range(spec.stops.count):
            add(Control(f"stops.{name}[{i}]", f"{what} clearance, stop {i + 1} (µm)", f,
                        f"stops.{name}", "µm", um, min=0.0, max=10000.0, step=1.0, index=i,
                        hint=f"stop {i + 1}: gap behind its {what} face as installed"))
    add(Control("stops.x_m", "stop location x (mm)", f, "stops.x_m", "mm", mm, min=0.0,
                max=round(1000 * spec.liner.length_m), step=1.0,
                hint="axial position of the stops from the liner head"))
    f = "Misalignment"
    for path, what, rng in (
        ("misalignment.liner_tp_offset_m", "liner-to-TP offset", 2000.0),
        ("misalignment.tp_bore_offset_m", "TP bore offset", 2000.0),
        ("misalignment.fuel_nozzle_offset_m", "fuel-nozzle offset", 2000.0),
    ):
        for i, ax in enumerate("yz"):
            add(Control(f"{path}[{i}]", f"{what} {ax} (µm)", f, path, "µm", um, min=-rng, max=rng,
                        step=1.0, index=i))
    for i, ax in enumerate("yz"):
        add(Control(f"misalignment.liner_tp_tilt_rad[{i}]", f"liner-to-TP tilt about {ax} (mrad)",
                    f, "misalignment.liner_tp_tilt_rad", "mrad", 1e-3, min=-20.0, max=20.0,
                    step=0.01, index=i))
    add(Control("hula.lost_preload_n", "lost hula preload (N)", f, "hula.lost_preload_n", "N",
                min=0.0, max=1000.0, step=0.1, hint="preload lost per finger (relaxation)"))
    f = "Hula seal"
    add(Control("hula.preload_n", "finger preload (N)", f, "hula.preload_n", "N", min=0.0,
                max=1000.0, step=0.1))
    add(Control("hula.strip_thickness_m", "finger strip thickness (mm)", f,
                "hula.strip_thickness_m", "mm", mm, min=0.2, max=3.0, step=0.01,
                hint="thickness of the bowed finger: sets its normal, axial and circumferential "
                     "rates (~t^3)"))
    add(Control("hula.friction.mu", "friction coefficient", f, "hula.friction.mu", "", min=0.0,
                max=2.0, step=0.01))
    if not spec.hula.friction.mindlin:
        add(Control("hula.friction.stiffness_n_per_m", "finger tip stick stiffness (N/µm)", f,
                    "hula.friction.stiffness_n_per_m", "N/µm", 1e6, min=0.01, max=1000.0,
                    step=0.01, hint="the tip's stick spring, in series with the finger's rates"))
    f = "Aft mount"
    add(Control("transition_piece.aft_mount.kz_n_per_m", "Kz, longitudinal (N/µm)", f,
                "transition_piece.aft_mount.kz_n_per_m", "N/µm", 1e6, min=0.01, max=1000.0,
                step=0.01))
    add(Control("transition_piece.aft_mount.ky_n_per_m", "Ky, lateral (N/µm)", f,
                "transition_piece.aft_mount.ky_n_per_m", "N/µm", 1e6, min=0.01, max=1000.0,
                step=0.01))
    add(Control("transition_piece.aft_mount.breakaway_torque_n_m", "break-away torque (N·m)", f,
                "transition_piece.aft_mount.breakaway_torque_n_m", "N·m", min=0.0, max=5000.0,
                step=0.1))
    f = "Loads"
    harm = spec.operating_point.dynamic_pressure.harmonics
    if harm:
        add(Control("operating_point.dynamic_pressure.harmonics[0].peak_to_peak",
                    "dynamic pressure, peak-to-peak (kPa)", f,
                    "operating_point.dynamic_pressure.harmonics", "kPa", 1e3, min=0.0, max=200.0,
                    step=0.01, index=0, field="peak_to_peak", hint="first harmonic"))
        add(Control("operating_point.dynamic_pressure.harmonics[0].frequency_hz",
                    "dynamic pressure, frequency (Hz)", f,
                    "operating_point.dynamic_pressure.harmonics", "Hz", min=1.0, max=2000.0,
                    step=0.1, index=0, field="frequency_hz", hint="first harmonic"))
    deg = math.pi / 180.0
    op = spec.operating_point
    for name, sym in (("psi_rad", "ψ of F2"), ("xi_rad", "ξ of F3")):
        if getattr(op, name) is not None:  # a design that states its phases
            add(Control(f"operating_point.{name}", f"phase lag {sym} (deg)", f,
                        f"operating_point.{name}", "deg", deg, min=-360.0, max=360.0, step=0.1))
    for name, what in (("liner_gas_temperature_k", "liner"), ("tp_gas_temperature_k", "TP")):
        add(Control(f"operating_point.{name}", f"gas temperature, {what} (°C)", f,
                    f"operating_point.{name}", "°C", 1.0, 273.15, min=100.0, max=2500.0, step=1.0,
                    hint="its speed of sound sets the acoustic field at F2 and F3 (amplitude, phase)"))
    for k in (1, 2, 3):
        add(Control(f"operating_point.f{k}_static_n", f"static load F{k} (N)", f,
                    f"operating_point.f{k}_static_n", "N", min=-50000.0, max=50000.0, step=1.0))
    f = "Installation"
    add(Control("installation.can_position", "can position (1 = 12 o'clock)", f,
                "installation.can_position", kind="int", min=1, max=spec.installation.cans, step=1,
                hint="clockwise looking downstream: sets gravity in the combustor frame"))
    f = "Temperatures and materials"
    for path, what in (("stops", "liner stops"), ("collar", "fuel-nozzle collar"),
                       ("hula", "hula fingers"), ("floating_seals", "floating seals")):
        add(Control(f"{path}.temperature_k", f"temperature, {what} (°C)", f,
                    f"{path}.temperature_k", "°C", 1.0, 273.15, min=-50.0, max=1500.0, step=1.0,
                    hint="sets the hardness from the material's hardness-temperature table"))
    mat = spec.hula.material
    if hardness_tables and mat in spec.materials:
        add(Control(f"materials.{mat}.hardness_table", "hula finger coating", f,
                    f"materials.{mat}.hardness_table", kind="choice", options=hardness_tables))
    add(Control("hula.k_wear", "wear coefficient K, hula fingers", f, "hula.k_wear", min=0.0,
                max=0.1, step=1e-5))
    add(Control("wear.k_default", "wear coefficient K, other parts", f, "wear.k_default", min=0.0,
                max=0.1, step=1e-5))
    add(Control("run.service_hours", "service hours (h)", f, "run.service_hours", "h", min=1.0,
                max=200000.0, step=100.0, hint="hours at which the wear depth is reported"))
    return out


# --------------------------------------------------------------------------- values


def _get(obj, path: str):
    for part in path.split("."):
        obj = obj[part] if isinstance(obj, dict) else getattr(obj, part)
    return obj


def base_value(spec, path: str):
    """The template's current SI value at ``path`` as plain data (lists for tuples and per-stop
    values; a list of plain dicts for harmonics)."""
    if path in ("stops.fore_aft_clearance_m", "stops.lateral_clearance_m"):
        return [float(x) for x in spec.stops.per_stop(path.split(".")[1])]
    if path == "operating_point.dynamic_pressure.harmonics":
        return [_harmonic_si(h) for h in spec.operating_point.dynamic_pressure.harmonics]
    v = _get(spec, path)
    if isinstance(v, tuple | list):
        return [float(x) for x in v]
    return v


def _harmonic_si(h) -> dict:
    from combviz.units import to_si

    d = {"frequency_hz": float(h.frequency_hz), "phase_rad": float(h.phase_rad)}
    if h.peak_to_peak is not None:
        d["peak_to_peak"] = to_si(h.peak_to_peak, "Pa")
    else:
        d["amplitude"] = to_si(h.amplitude, "Pa")
    return d


def _si_of(spec, c: Control):
    v = base_value(spec, c.path)
    if c.field is not None:
        item = v[c.index]
        if c.field == "peak_to_peak" and "peak_to_peak" not in item:
            return 2.0 * item["amplitude"]
        return item[c.field]
    if c.index is not None:
        return v[c.index]
    return v


def initial_values(controls: list[Control], spec) -> dict[str, Any]:
    """Display values of every control, read from the template spec."""
    return {c.key: c.from_si(_si_of(spec, c)) for c in controls}


def validate(control: Control, value: Any) -> Any:
    """The value if ``control`` can take it (ints as int, numbers as float), else ControlError."""
    label = control.label
    if control.kind == "choice":
        if value not in control.options:
            raise ControlError(f"{label}: {value!r} is not one of {list(control.options)}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ControlError(f"{label}: {value!r} is not a number") from None
    if not math.isfinite(value):
        raise ControlError(f"{label}: {value!r} is not a finite number")
    if control.kind == "int":
        if value != int(value):
            raise ControlError(f"{label}: {value!r} is not a whole number")
        value = int(value)
    else:
        value = float(value)
    if control.min is not None and value < control.min:
        raise ControlError(f"{label}: {value:g} is below the minimum {control.min:g}")
    if control.max is not None and value > control.max:
        raise ControlError(f"{label}: {value:g} is above the maximum {control.max:g}")
    return value


_DECIMAL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")
_WITH_UNIT = re.compile(r"([+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*([^\d\s.+-].*)")
# display units as pint reads them
_PINT_UNITS = {"°C": "degC", "N·m": "N*m", "h": "hour", "": "dimensionless"}


DISPLAY_DIGITS = 4  # significant figures a number field shows (a calibrated 121.7292922 µm: 121.7)


def display_text(control: Control, value: Any) -> Any:
    """What a control's field shows for ``value``: a number field (text) the value to
    DISPLAY_DIGITS significant figures in plain notation (the value itself is kept exact: only
    a value typed into the field replaces it); a slider or a dropdown the value itself."""
    if control.kind != "number":
        return value
    return f"{float(f'{float(value):.{DISPLAY_DIGITS}g}'):.10g}"  # 121.7 µm, 10000 µm, 0.0005


def parse_typed(control: Control, text: Any) -> Any:
    """The value a person typed into ``control``'s field, validated (see :func:`validate`):
    a decimal number in the control's display unit, or a number with a unit pint converts to
    it ("0.25 mm" into a µm field, "800 degF" into a °C one).  Refused with a ControlError
    naming the field and what was typed: an empty field, words, hexadecimal ("0x10"),
    "nan", "inf", a number too large for a float ("1e309"), a unit of another kind."""
    if control.kind != "number" or not isinstance(text, str):
        return validate(control, text)
    label, typed = control.label, text.strip()
    unit = control.unit or "no unit"
    if not typed:
        raise ControlError(f"{label}: the field is empty; type a number in {unit}")
    if _DECIMAL.fullmatch(typed):
        if not math.isfinite(float(typed)):
            raise ControlError(f"{label}: {typed!r} is beyond the largest number a float holds; "
                               f"type a number in {unit}")
        return validate(control, float(typed))
    m = _WITH_UNIT.fullmatch(typed)
    if m is None:
        raise ControlError(f"{label}: {typed!r} is not a number; type a decimal number in {unit} "
                           "(e.g. 250, 2.5e2) or a value with its unit (e.g. '0.25 mm')")
    from combviz.units import parse_quantity, registry

    try:  # read by the grammar first: pint alone would evaluate "1 mm**9**9**9" (minutes)
        number, expr = parse_quantity(typed)
    except ValueError as exc:
        raise ControlError(f"{label}: {typed!r} is not a number in {unit} ({exc}); type a "
                           f"decimal number in {unit}") from None
    ureg = registry()
    target = _PINT_UNITS.get(control.unit, control.unit)
    try:
        q = ureg.Quantity(number, expr)
        value = float(q.to(target).magnitude)
        if not math.isfinite(value):
            raise ValueError(value)
    except Exception:  # pint raises many kinds (undefined unit, dimensionality...)
        raise ControlError(f"{label}: {typed!r} is not a number in {unit} (nor a value with a "
                           f"unit of the same kind, e.g. '0.25 mm'); type a decimal number "
                           f"in {unit}") from None
    return validate(control, value)


def command_for(control: Control, value: Any) -> Command:
    """The queued command for a browser value (validated; ControlError if invalid).  Commands
    of one control coalesce: only the latest value of a burst is applied."""
    return Command("set", key=f"set:{control.key}", value=(control.key, validate(control, value)))


def _close(a, b) -> bool:
    if isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        return math.isclose(float(a), float(b), rel_tol=1e-9, abs_tol=1e-18)  # display rounding
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_close(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    return a == b


def design_overrides(controls: list[Control], values: dict[str, Any], spec) -> dict[str, Any]:
    """Key-path overrides (SI, plain data) that put ``values`` into the template ``spec``; only
    the paths whose value differs from the spec's."""
    by_path: dict[str, list[Control]] = {}
    for c in controls:
        by_path.setdefault(c.path, []).append(c)
    out: dict[str, Any] = {}
    for path, cs in by_path.items():
        base = base_value(spec, path)
        new = copy.deepcopy(base)
        for c in cs:
            if c.key not in values:
                continue
            si = c.to_si(values[c.key])
            if c.field is not None:
                item = new[c.index]
                if c.field == "peak_to_peak":
                    item.pop("amplitude", None)
                item[c.field] = si
            elif c.index is not None:
                new[c.index] = si
            else:
                new = si
        if not _close(new, base):
            out[path] = new
    return out


def apply_overrides(raw: dict, overrides: dict[str, Any]) -> dict:
    """A copy of the raw template dict with ``overrides`` (whole values by key path) set;
    missing tables on the way are created (the template validates what arrives)."""
    raw = copy.deepcopy(raw)
    for path, value in overrides.items():
        node = raw
        parts = path.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = copy.deepcopy(value)
    return raw


# --------------------------------------------------------------------------- gaps that never close

NO_EFFECT = "gap never closes at this design: no effect"


def is_gap_control(control: Control) -> bool:
    """A control that sets a clearance (a gap behind a contact face)."""
    last = control.path.rsplit(".", 1)[-1]
    return control.kind == "number" and ("clearance" in last or last.startswith("gap"))


def gap_contacts(controls: list[Control], spec) -> dict[str, list[str]]:
    """For each gap control, the contacts of the design whose definition its value changes
    (found from the design itself: the template is built with the control's value and with
    it moved, and the contacts that differ are the ones its gap governs).  Controls that
    govern no contact are left out."""
    import json

    from combviz.combustor.build import build_design
    from combviz.combustor.spec import CombustorSpec

    if spec is None:
        return {}
    gaps = [c for c in controls if is_gap_control(c)]
    if not gaps:
        return {}

    def contacts_of(s) -> dict[str, str]:
        d = build_design(s)
        return {k: json.dumps(v, sort_keys=True, default=str) for k, v in d["contacts"].items()}

    base = contacts_of(spec)
    values = initial_values(controls, spec)
    raw = spec.model_dump()
    out: dict[str, list[str]] = {}
    for c in gaps:
        v = float(values[c.key])
        lo, hi = c.min if c.min is not None else -math.inf, c.max if c.max is not None else math.inf
        moved = v + (abs(v) * 0.1 or 1.0) * (1 if v + 1.0 <= hi else -1)
        moved = min(max(moved, lo), hi)
        ov = design_overrides(controls, {**values, c.key: moved}, spec)
        try:
            other = contacts_of(CombustorSpec.model_validate(apply_overrides(raw, ov)))
        except Exception:  # a value the template refuses: nothing is known of its contacts
            continue
        changed = [k for k in base if other.get(k) != base[k]]
        if changed:
            out[c.key] = changed
    return out


def no_effect_controls(governed: dict[str, list[str]], summary: dict) -> dict[str, str]:
    """control key -> NO_EFFECT for each control whose governed contacts all stayed open over
    the run's steady window (a run summary: ``contacts[name]["state"]``, or a zero mean load)."""
    from combviz.figures import OPEN, is_open

    contacts = summary.get("contacts") or {}
    out: dict[str, str] = {}
    for key, names in governed.items():
        rows = [contacts.get(n) for n in names]
        if not rows or any(r is None for r in rows):
            continue
        if all((r.get("state") == OPEN) if r.get("state") else is_open(r.get("mean_load_n"))
               for r in rows):
            out[key] = NO_EFFECT
    return out
