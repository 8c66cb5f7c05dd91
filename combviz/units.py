"""Unit handling: SI inside, any value may be given as a string with units.

``to_si("65700 lbf/in", "N/m")`` -> 11505833.07...  A plain number is taken as already SI.
"""

from __future__ import annotations

import functools
import math
import os
import re
from pathlib import Path

_ANGLE_RATE = re.compile(r"rad|rpm|rev|turn|deg|cycle", re.IGNORECASE)
# "mil" is a thousandth of an inch to anyone who measures clearances; pint reads it as an angle
# (the artillery mil) and then as dimensionless. Read as pint's "thou".
_MIL = re.compile(r"(?<![A-Za-z_])mils?(?![A-Za-z_])")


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
def registry():
    """combviz's pint UnitRegistry (pint is imported here, on first use: about 0.6 s)."""
    import pint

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
        try:
            x = float(value)
        except OverflowError:  # a TOML integer of hundreds of digits (was exit 3)
            raise ValueError(f"an integer of {len(str(abs(value)))} digits is beyond the largest "
                             f"number (about 1.8e308); expected a number in "
                             f"{unit or 'no unit'}") from None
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


# --------------------------------------------------------------- the conversions kept on disk
# A quantity string's value in a unit is a pure function of the two strings, of this module and
# of pint's version: the finite values pint gave are kept in COMBVIZ_CACHE_DIR (or
# $XDG_CACHE_HOME/combviz)/units.json, so a warm run that reads only strings converted before
# never imports pint (about 0.6 s).  An entry is the float pint returned (JSON keeps a float
# exactly); a file of another code key, or torn, is ignored and rewritten atomically; strings
# pint refuses are never kept (they raise again, with pint's message).  COMBVIZ_NO_CACHE=1: off.
_MEMO: dict | None = None  # {"key": code key, "values": {unit + "\0" + value: float}}
_MEMO_DIRTY = False
MEMO_KEEP = 5000  # entries (a design reads about 50 strings)


def _memo_path() -> Path | None:
    if os.environ.get("COMBVIZ_NO_CACHE", "").strip() in ("1", "true", "yes"):
        return None
    root = os.environ.get("COMBVIZ_CACHE_DIR")
    base = Path(root) if root else (Path(os.environ.get("XDG_CACHE_HOME") or
                                         Path.home() / ".cache") / "combviz")
    return base / "units.json"


@functools.cache
def _memo_key() -> str:
    import hashlib
    from importlib import metadata

    try:
        ver = metadata.version("pint")
    except metadata.PackageNotFoundError:
        ver = "-"
    return hashlib.sha256(f"pint {ver}".encode() + Path(__file__).read_bytes()).hexdigest()[:32]


def _memo() -> dict:
    global _MEMO
    if _MEMO is None:
        _MEMO = {"key": _memo_key(), "values": {}}
        path = _memo_path()
        if path is not None:
            import json

            try:
                d = json.loads(path.read_text())
                if (d.get("key") == _MEMO["key"] and isinstance(d.get("values"), dict)
                        and all(isinstance(v, float) for v in d["values"].values())):
                    _MEMO = d
            except (OSError, ValueError, AttributeError):
                pass  # absent, torn or foreign: converted again and rewritten
    return _MEMO


def _save_memo() -> None:
    """Write the conversions (atomically) when this process added any."""
    global _MEMO_DIRTY
    path = _memo_path()
    if not _MEMO_DIRTY or _MEMO is None or path is None:
        return
    import json

    from combviz.fileio import atomic_write_text

    vals = _MEMO["values"]
    if len(vals) > MEMO_KEEP:  # the newest (insertion order: the last added)
        _MEMO["values"] = vals = dict(list(vals.items())[-MEMO_KEEP:])
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, json.dumps(_MEMO))
        _MEMO_DIRTY = False
    except OSError:
        pass  # a cache that cannot be written is skipped


def _str_to_si(value: str, unit: str) -> float:
    """A quantity string's magnitude in ``unit`` (may be non-finite: to_si checks); from the
    conversions kept on disk when this string was converted before."""
    global _MEMO_DIRTY
    if _memo_path() is None:
        return _pint_str_to_si(value, unit)
    k = unit + "\0" + value
    vals = _memo()["values"]
    x = vals.get(k)
    if x is None:
        x = _pint_str_to_si(value, unit)
        if math.isfinite(x):
            vals[k] = x
            if not _MEMO_DIRTY:  # written when the process exits (combviz.cli.entry runs the
                import atexit    # exit handlers before its fast exit)

                atexit.register(_save_memo)
            _MEMO_DIRTY = True
    return x


def convert(x: float, unit: str, target: str) -> float:
    """``x`` in ``unit`` expressed in ``target`` (pint's Quantity(x, unit).to(target), offset
    units such as degC included); from the conversions kept on disk when done before."""
    global _MEMO_DIRTY

    def by_pint() -> float:
        # a unit from a file ("degC", a table's unit) is read by the grammar too, never evaluated
        expr = parse_quantity(f"1 {unit}")[1] if unit.strip() else ""
        return float(registry().Quantity(float(x), expr or "dimensionless").to(target).magnitude)

    if _memo_path() is None:
        return by_pint()
    k = f"{unit}\0>{target}\0{float(x)!r}"
    vals = _memo()["values"]
    y = vals.get(k)
    if y is None:
        y = by_pint()
        if math.isfinite(y):
            vals[k] = y
            if not _MEMO_DIRTY:
                import atexit

                atexit.register(_save_memo)
            _MEMO_DIRTY = True
    return y


# ------------------------------------------------------------------ reading a quantity string
# pint evaluates a string as arithmetic ("9**9**9 kg" builds a huge integer while holding the
# GIL, for minutes; "10**400 kg" overflows), so a string is first read by this grammar and only
# what it accepts reaches pint, as a float and a unit expression:
#
#   quantity := number ["/" decimal] ["/"] [unit]   number := decimal literal, finite as a float
#                                                   (1e309: no); "1/8 in" a fraction, "10 /s"
#   unit     := term { ("*" | "/" | " ") term }
#   term     := atom [ "**" exponent ]     ("^" is read as "**", "·" as "*")
#   atom     := name | "%" | "(" unit ")"  (parentheses MAX_DEPTH deep)
#   exponent := a whole number written out, at most MAX_EXPONENT in size ("in**2", "s**-1")
#
# The reading is one pass over at most MAX_QUANTITY_CHARS characters, so it refuses anything
# else in bounded time (microseconds); the names are then looked up by pint (a name it does not
# know is refused with its message).
MAX_QUANTITY_CHARS = 120
MAX_EXPONENT = 6
MAX_DEPTH = 4
_NUMBER = re.compile(r"[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?")
_NAME = re.compile(r"[A-Za-z_°µμΩÅ][A-Za-z0-9_°µμΩÅ]*")
_EXPONENT = re.compile(r"[-+]?\d+")
_FRACTION = re.compile(r"/\s*(\d+(?:\.\d*)?|\.\d+)(?![\d.eE*])")  # "/8" of "1/8 in"
_EXAMPLES = "such as '0.25 mm', '65700 lbf/in', '15544 lb*in**2' or '700 degC'"


def parse_quantity(text: str) -> tuple[float, str]:
    """``text`` read as (number, unit expression), the unit expression normalised for pint
    ("" when there is none).  Raises ValueError saying what is expected; never evaluates."""
    if not isinstance(text, str):
        raise ValueError(f"expected a quantity string, {_EXAMPLES}")
    if len(text) > MAX_QUANTITY_CHARS:
        raise ValueError(f"cannot read '{text[:40]}…' as a quantity: it is {len(text)} characters "
                         f"long; a quantity is a number "
                         f"and a unit, {_EXAMPLES} (at most {MAX_QUANTITY_CHARS} characters)")
    s = text.replace("·", "*").replace("^", "**").strip()
    m = _NUMBER.match(s)
    if m is None:
        raise ValueError(f"cannot read '{text}' as a quantity: it does not start with a number; a "
                         f"quantity is a number and a "
                         f"unit, {_EXAMPLES}")
    number = float(m.group(0))
    rest = s[m.end():].strip()
    f = _FRACTION.match(rest)
    if f is not None:  # "1/8 in"
        den = float(f.group(1))
        if den == 0.0:
            raise ValueError(f"cannot read '{text}' as a quantity: the fraction divides by zero")
        number /= den
        rest = rest[f.end():].strip()
    if not math.isfinite(number):
        raise ValueError(f"cannot read '{text}' as a quantity: {m.group(0)} is beyond the largest "
                         "number a float holds")
    if not rest:
        return number, ""
    per = rest[0] == "/"  # "10 /s"
    if rest[0] in "*+-" or rest[0].isdigit() or rest.startswith("//"):
        raise ValueError(f"cannot read '{text}' as a quantity: only a number written out (or a "
                         f"fraction, 1/8) is read "
                         f"before the unit, not arithmetic (write 1e9 rather than 10**9); a "
                         f"quantity is a number and a unit, {_EXAMPLES}")
    unit = _MIL.sub("thou", _read_unit(text, rest[1:] if per else rest))
    return number, f"1/({unit})" if per else unit


def _read_unit(text: str, s: str) -> str:
    """The unit expression ``s`` checked against the grammar above and written out for pint
    (implicit products made explicit); ValueError naming what is wrong."""
    out: list[str] = []
    i, n, depth = 0, len(s), 0
    expect_term = True  # a term may start here (after an operator, "(" or at the start)

    def bad(why: str) -> ValueError:
        return ValueError(f"cannot read '{text}' as a quantity: {why}; a quantity is a number "
                          f"and a unit, {_EXAMPLES}")

    while i < n:
        c = s[i]
        if c.isspace():
            i += 1
            continue
        if expect_term:
            if c == "(":
                depth += 1
                if depth > MAX_DEPTH:
                    raise bad(f"parentheses nested more than {MAX_DEPTH} deep")
                out.append("(")
                i += 1
                continue
            if c == "%":
                out.append("percent")
                i += 1
            else:
                m = _NAME.match(s, i)
                if m is None:
                    raise bad(f"'{s[i:i + 12]}' is not a unit name")
                out.append(m.group(0))
                i = m.end()
            expect_term = False
            # closing parentheses and an exponent may follow a term
        else:
            if c == ")":
                if depth == 0:
                    raise bad("a ')' without its '('")
                depth -= 1
                out.append(")")
                i += 1
                continue
            if s.startswith("**", i):
                i += 2
                while i < n and s[i].isspace():
                    i += 1
                m = _EXPONENT.match(s, i)
                if m is None:
                    raise bad("an exponent is a whole number written after '**' (e.g. in**2)")
                e = int(m.group(0)) if len(m.group(0)) <= 4 else MAX_EXPONENT + 1
                if abs(e) > MAX_EXPONENT:
                    raise bad(f"the exponent {m.group(0)} is larger than {MAX_EXPONENT}")
                out.append(f"**{e}")
                i = m.end()
                j = i
                while j < n and s[j].isspace():
                    j += 1
                if s.startswith("**", j):
                    raise bad("an exponent of an exponent ('**' twice) is not a unit")
                continue
            if c in "*/":
                out.append(c)
                i += 1
                expect_term = True
                continue
            if c == "(" or c == "%" or _NAME.match(s, i):  # "lbf in": a product
                out.append("*")
                expect_term = True
                continue
            raise bad(f"'{s[i:i + 12]}' is not a unit, an operator or an exponent")
    if expect_term:
        raise bad("it ends where a unit should follow")
    if depth:
        raise bad("a '(' without its ')'")
    return "".join(out)


def _pint_str_to_si(value: str, unit: str) -> float:
    """A quantity string's magnitude in ``unit``: read by :func:`parse_quantity`, the unit by
    pint."""
    ureg = registry()
    number, expr = parse_quantity(value)
    try:
        # "350 degC": number and unit apart, so offset units (temperatures) work
        q = ureg.Quantity(number, expr) if expr else number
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
    except _pint().DimensionalityError:
        raise ValueError(
            f"'{value}' has units of {q.dimensionality}, expected a quantity in {unit or 'no unit'}"
        ) from None


def _pint():
    import pint

    return pint


def format_dual(value_si: float, unit_si: str, unit_imperial: str, *, digits: int = 4) -> str:
    """'162.6 N (36.55 lbf)': both unit systems, where engineers read both."""
    ureg = registry()
    imp = ureg.Quantity(value_si, unit_si).to(unit_imperial).magnitude
    return f"{value_si:.{digits}g} {unit_si} ({imp:.{digits}g} {unit_imperial})"
