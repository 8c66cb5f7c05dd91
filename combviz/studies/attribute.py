"""``combviz attribute SESSION_A SESSION_B``: why the wear changes from design A to design B.

1. **Differences.**  Both sessions are resolved exactly as ``combviz run`` resolves them
   (design, ``extends``, ``overrides_from``, ``overrides``, ``[run]``) and validated by the
   combustor template; the two resolved ``CombustorSpec`` trees (SI, defaults filled in) are
   compared value by value.  A value is a leaf of the tree; a list of numbers (an offset, a
   per-stop clearance) is one value.  Text (``name``, ``description``, ``meta``, every
   ``note``) is not a design value.  The run's numerical settings (``duration_s``, ``dt_s``,
   ``ramp_s``, ``steady_window_s``, ...) are not design values either: every point runs with
   the settings of the session that runs longer (A on a tie) and the smaller ``dt_s`` of the
   two, and the outputs say so.  ``run.service_hours`` is an operating value and a change.
2. **Changes** (what is applied and removed as one): by default every differing value is one
   change named by its key path, except that a part's mass and inertia (``P.mass_kg``,
   ``P.inertia_kg_m2.*``, ``P.products``) are one change "P mass+inertia" (an inertia tensor
   changed without its mass, or half a tensor, is not a design).  ``--group NAME=K1,K2``
   makes the differing values at or under the key paths K1, K2 one change NAME (the rest keep
   the default grouping).
3. **Points**, each one Dask task (``combviz.studies.evaluate.evaluate_point``: the session
   plus extra overrides): A; B; A with each change alone taken from B ("add"); B with each
   change alone reverted to A's value ("remove").  A change's value is set by its key path;
   where the target's design file has no such table (a default), the innermost missing table
   is written whole from the target's own resolved values.  Before anything runs, every point
   is resolved and checked to differ from its reference in exactly that change's values.
4. **Effects** per contact group: add Δ = f(A + c) - f(A); remove Δ = f(B - c) - f(B); total
   = f(B) - f(A); interaction = total - Σ add Δ (at A) and total + Σ remove Δ (at B): zero
   when the changes' effects add up.  f: the group's mean junction load L, rubbing velocity
   V = L·V / L and L·V (``evaluate.group_values``), and the inspection interval with what sets
   it.  A row is load-driven when |d ln L| > |d ln V| (d ln x = ln(x_point / x_reference)),
   else velocity-driven.
5. **Acoustic and structural parts** (``--split-acoustics``).  A change may act both on the
   structure and, through the acoustic model (``operating_point.acoustics``), on the dynamic
   pressure at F2 and F3: the TP's length is its mass and geometry and the duct's length.  For
   every change that moves a station's pressure (``meta.pressure_loads``: F2's and F3's
   amplitude ratio and phase), two more points each way: **acoustic part** - the reference
   with the station pressures (``operating_point.psi_rad``, ``xi_rad``,
   ``acoustics.f2_amplitude_ratio``, ``f3_amplitude_ratio``) pinned to those of the point with
   the change, its structure unchanged; **structural part** - the point with the change, its
   station pressures pinned to the reference's.  Their sum differs from the whole change by
   the interaction of the two.  Exact for a single harmonic; with several, the pinned phase is
   the fundamental's, delayed in proportion for the others, and the ratio the fundamental's.
   Only where neither design states its phases or ratios (the model sets them).  The parts
   are reported beside the changes and left out of the interaction sums.
6. **Physical path**: the group's rubbing velocity splits exactly into the relative
   translations and rotations of its two bodies (``combviz.motion``); the row names the part
   whose load-weighted mean size changed most, and how the same part of each body's own motion
   changed (the part with the other body held still): which body's motion the change acts
   through.

Writes ``results.jsonl`` (as points arrive; ``--resume``), ``attribution.csv`` (one row per
change x direction x group, SI), ``attribution.md``, ``attribution.png`` and
``attribution.json``.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from combviz.errors import InputError
from combviz.studies.evaluate import absolute_session, session_from_raw
from combviz.studies.executor import Job, evaluate_jobs
from combviz.studies.study import Point, get_by_path, key_unit, point_id

# numerical run settings: the same for every point, not attributed
RUN_SETTINGS = ("duration_s", "dt_s", "ramp_s", "steady_window_s", "cycle_s", "steady_tolerance",
                "sample_rate_hz", "max_penetration_m", "max_speed_m_s", "outputs")
_TEXT_TOP = ("name", "description", "meta")
# instruments: where the accelerometers sit changes what is measured, not the dynamics or wear
_INSTRUMENTS = ("accelerometers",)
_MASS_KEYS = ("mass_kg", "inertia_kg_m2", "products")
_ABSENT = "<absent>"
MOTION_WORDS = {"axial x": "axial (x) translation", "lateral y": "lateral (y) translation",
                "radial z": "radial (z) translation", "roll (about x)": "roll (about x)",
                "pitch (about y)": "pitch (about y)", "yaw (about z)": "yaw (about z)"}


# ------------------------------------------------------------------------------- differences


def _plain(x):
    """A model dump as TOML-writable data: tuples as lists, None-valued keys dropped."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items() if v is not None}
    if isinstance(x, list | tuple):
        return [_plain(v) for v in x]
    return x


def resolved_spec(sess, file: str | Path) -> dict:
    """The session's design as the combustor template resolves it (SI, defaults filled in)."""
    from pydantic import ValidationError

    from combviz.combustor.spec import CombustorSpec
    from combviz.design.load import validation_to_input_error

    raw = sess.raw_design
    if raw.get("template") != "combustor":
        raise InputError("not a combustor-template design: attribute compares the values an "
                         "engineer declares in a combustor design", file=str(file),
                         key="design", value=str(sess.design_path),
                         expected='a session of a design with template = "combustor" '
                                  "(e.g. ms9e, ms9e_u)")
    try:
        spec = CombustorSpec.model_validate(raw)
    except ValidationError as exc:  # load_session validated it already; kept for safety
        raise validation_to_input_error(exc, file=Path(file)) from None
    return spec.model_dump(mode="python")


def _same(x, y) -> bool:
    if isinstance(x, bool) or isinstance(y, bool):
        return x is y
    if isinstance(x, int | float) and isinstance(y, int | float):
        return x == y or math.isclose(x, y, rel_tol=1e-12, abs_tol=0.0)
    if isinstance(x, list | tuple) and isinstance(y, list | tuple):
        return len(x) == len(y) and all(_same(a, b) for a, b in zip(x, y, strict=True))
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_same(x[k], y[k]) for k in x)
    return x == y


def _is_note(key: str) -> bool:
    return key.rsplit(".", 1)[-1] == "note"


def differences(ra: dict, rb: dict, _path: str = "") -> dict[str, tuple[Any, Any]]:
    """Every value that differs between two resolved specs: key path -> (A's value, B's).
    Tables are compared key by key, lists of tables item by item (when both are as long);
    any other list is one value.  Text, the instruments (accelerometers) and the run's
    numerical settings are left out."""
    out: dict[str, tuple[Any, Any]] = {}
    for k in list(dict.fromkeys([*ra, *rb])):
        key = f"{_path}.{k}" if _path else str(k)
        if (not _path and k in (*_TEXT_TOP, *_INSTRUMENTS)) or _is_note(key):
            continue
        if key.startswith("run.") and key[4:] in RUN_SETTINGS:
            continue
        va, vb = ra.get(k, _ABSENT), rb.get(k, _ABSENT)
        if isinstance(va, dict) and isinstance(vb, dict):
            out.update(differences(va, vb, key))
        elif (isinstance(va, list | tuple) and isinstance(vb, list | tuple) and len(va) == len(vb)
              and any(isinstance(v, dict) for v in [*va, *vb])):
            out.update(differences(dict(enumerate(va)), dict(enumerate(vb)), key))
        elif not _same(va, vb):
            out[key] = (_plain(va), _plain(vb))
    return out


@dataclass(frozen=True)
class Change:
    """Values applied or removed together: key path -> value in A and in B."""

    name: str
    keys: tuple[str, ...]
    a: dict[str, Any] = field(default_factory=dict)
    b: dict[str, Any] = field(default_factory=dict)


def _default_name(key: str) -> str:
    parts = key.split(".")
    for i, p in enumerate(parts):
        if p in _MASS_KEYS and i > 0:
            return ".".join(parts[:i]) + " mass+inertia"
    return key


def parse_groups(specs: list[str] | None) -> list[tuple[str, list[str]]]:
    """``NAME=key1,key2`` items of ``--group`` as (name, keys)."""
    out: list[tuple[str, list[str]]] = []
    for s in specs or []:
        name, sep, keys = s.partition("=")
        klist = [k.strip() for k in keys.split(",") if k.strip()]
        if not sep or not name.strip() or not klist:
            raise InputError("a change group is NAME=KEY[,KEY...]", key="--group", value=s,
                             expected="e.g. --group 'TP geometry=transition_piece.length_m,"
                                      "transition_piece.forward_support.position'")
        if any(n == name.strip() for n, _ in out):
            raise InputError("two change groups have the same name", key="--group",
                             value=name.strip(), expected="a name per group")
        out.append((name.strip(), klist))
    return out


def make_changes(diffs: dict[str, tuple[Any, Any]],
                 groups: list[tuple[str, list[str]]] | None = None) -> list[Change]:
    """The changes: the user's groups first (a key path names the value or the table it is
    in), then the default grouping of the rest (see the module docstring)."""
    owner: dict[str, str] = {}
    named: dict[str, list[str]] = {}
    for name, keys in groups or []:
        named[name] = []
        for k in keys:
            hit = [d for d in diffs if d == k or d.startswith(k + ".")]
            if not hit:
                raise InputError("this key path is not one of the differences between the two "
                                 "designs", key="--group", value=f"{name}={k}",
                                 expected=f"one of {sorted(diffs)} (or a table holding some)")
            for d in hit:
                if d in owner and owner[d] != name:
                    raise InputError(f"'{d}' is in two change groups ('{owner[d]}' and "
                                     f"'{name}')", key="--group", value=k,
                                     expected="each difference in one group")
                if d not in owner:
                    owner[d] = name
                    named[name].append(d)
    order: dict[str, list[str]] = dict(named)
    for d in diffs:
        if d not in owner:
            order.setdefault(_default_name(d), []).append(d)
    return [Change(name, tuple(keys), {k: diffs[k][0] for k in keys},
                   {k: diffs[k][1] for k in keys}) for name, keys in order.items()]


# ------------------------------------------------------------------------------- run settings


def common_run(run_a: dict, run_b: dict, *, file_a: str, file_b: str) -> tuple[dict, list[str]]:
    """The numerical run settings every point gets (those that differ between A and B): the
    longer-running session's, with the smaller time step; and sentences saying so."""
    longer, which = (run_b, "B") if run_b["duration_s"] > run_a["duration_s"] else (run_a, "A")
    out: dict[str, Any] = {}
    notes: list[str] = []
    for k in RUN_SETTINGS:
        va, vb = run_a.get(k), run_b.get(k)
        if _same(va, vb):
            continue
        v = min(va, vb) if k == "dt_s" else longer.get(k)
        if v is None:
            raise InputError(f"run.{k} is set in one session only and the other leaves it to "
                             "its default, which a point cannot be given",
                             file=file_a if va is not None else file_b, key=f"run.{k}",
                             value=va if va is not None else vb,
                             expected="the same run settings in both, or run." + k + " in both")
        out[k] = _plain(v)
        src = "the smaller" if k == "dt_s" else f"{which}'s (the longer run)"
        notes.append(f"run.{k}: A {_fmt_si(va, k)}, B {_fmt_si(vb, k)}; every point uses {src}, "
                     f"{_fmt_si(v, k)}")
    return out, notes


def _unit(key: str) -> str:
    """The SI unit of a key path: its name's suffix, or its table's (inertia_kg_m2.xx)."""
    parts = key.split(".")
    for i in range(len(parts), 0, -1):
        u = key_unit(".".join(parts[:i]))
        if u is not None:
            return u
    return ""


def _fmt_si(v, key: str) -> str:
    if isinstance(v, float | int) and not isinstance(v, bool):
        unit = _unit(key)
        unit = {"hour": "h", "kg*m**2": "kg·m²"}.get(unit, unit)
        return f"{v:.6g} {unit}".strip()
    return json.dumps(v) if isinstance(v, list | dict) else str(v)


# ------------------------------------------------------------------------------- points


def _set_deep(d: dict, parts: list[str], value, fill) -> None:
    """d[parts] = value; a missing table on the way is ``fill(its index in parts)``."""
    node: Any = d
    for i, p in enumerate(parts[:-1]):
        if isinstance(node, list):
            node = node[int(p)]
            continue
        if not isinstance(node.get(p), dict | list):
            node[p] = fill(i)
        node = node[p]
    last = parts[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


def change_overrides(change: Change, *, values: dict[str, Any], target_raw: dict,
                     target_spec: dict, session_overrides: dict | None = None,
                     file: str | None = None) -> tuple[dict, dict]:
    """Overrides and run settings that give the target session ``values`` at the change's key
    paths.  A key whose table the target's design does not state is written as the innermost
    missing table, taken whole from the target's resolved values.  A key inside a table the
    target session itself overrides as a whole (``"wear" = {...}``) is written into that
    override (a session's overrides are not applied in a guaranteed order after a TOML round
    trip: tables come after plain keys)."""
    overrides: dict[str, Any] = {}
    run: dict[str, Any] = {}
    own = session_overrides or {}

    def resolved(path: str):
        return copy.deepcopy(_plain(get_by_path(target_spec, path)))

    for key in change.keys:
        v = values[key]
        if v == _ABSENT:
            raise InputError("this value exists in one design only: it cannot be applied or "
                             "removed by an override", file=file, key=key,
                             expected="a value both designs have")
        if key.startswith("run."):
            run[key[4:]] = v
            continue
        parts = key.split(".")
        holder = next((k for k, ov in own.items() if isinstance(ov, dict)
                       and key.startswith(k + ".")), None)
        if holder is not None:
            if holder not in overrides:
                overrides[holder] = copy.deepcopy(own[holder])
            n = len(holder.split("."))
            _set_deep(overrides[holder], parts[n:], v,
                      lambda i, n=n, parts=parts: resolved(".".join(parts[:n + i + 1])))
            continue
        cut = len(parts) - 1  # the parent must exist in the target's raw design
        for i in range(1, len(parts)):
            if not isinstance(get_by_path(target_raw, ".".join(parts[:i])), dict | list):
                cut = i - 1
                break
        if cut == len(parts) - 1:
            overrides[key] = v
            continue
        table = ".".join(parts[:cut + 1])
        if table not in overrides:
            overrides[table] = resolved(table)
        _set_deep(overrides[table], parts[cut + 1:], v,
                  lambda i, c=cut, parts=parts: resolved(".".join(parts[:c + i + 2])))
    return overrides, run


@dataclass
class PointDef:
    label: str
    session: str  # "A" or "B"
    change: Change | None
    direction: str  # "base", "add", "remove"
    overrides: dict
    run: dict


def build_points(changes: list[Change], *, raw_a: dict, raw_b: dict, spec_a: dict,
                 spec_b: dict, own_a: dict | None = None, own_b: dict | None = None,
                 file_a: str | None = None, file_b: str | None = None) -> list[PointDef]:
    """A, B, then per change A with it added and B with it removed.  raw_*: the sessions'
    resolved raw designs; spec_*: their resolved specs; own_*: their own overrides."""
    pts = [PointDef("A", "A", None, "base", {}, {}), PointDef("B", "B", None, "base", {}, {})]
    for c in changes:
        o, r = change_overrides(c, values=c.b, target_raw=raw_a, target_spec=spec_a,
                                session_overrides=own_a, file=file_a)
        pts.append(PointDef(f"A + {c.name}", "A", c, "add", o, r))
        o, r = change_overrides(c, values=c.a, target_raw=raw_b, target_spec=spec_b,
                                session_overrides=own_b, file=file_b)
        pts.append(PointDef(f"B - {c.name}", "B", c, "remove", o, r))
    return pts


def check_point(pt: PointDef, sess, *, spec_ref: dict, file: str) -> None:
    """The point's resolved design differs from its reference session's in exactly the
    change's values (and has the other session's values there)."""
    spec = resolved_spec(sess, file)
    got = differences(spec_ref, spec)
    want = {} if pt.change is None else (pt.change.b if pt.direction == "add" else pt.change.a)
    wrong = set(got) ^ set(want)
    if not wrong:
        wrong = {k for k in want if not _same(got[k][1], want[k])}
    if wrong:  # a bug here, not bad input: never run a point that is not what it says
        raise RuntimeError(f"point '{pt.label}' does not differ from {pt.session} in exactly "
                           f"its change: {sorted(wrong)}")


# ------------------------------------------------------------------------------- analysis


def _num(x) -> float | None:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) \
        and math.isfinite(x) else None


def _sub(x, y) -> float | None:
    x, y = _num(x), _num(y)
    return None if x is None or y is None else x - y


def _dln(x, y) -> float | None:
    x, y = _num(x), _num(y)
    return None if x is None or y is None or x <= 0 or y <= 0 else math.log(x / y)


def _interval(figs: dict) -> tuple[float | None, str | None]:
    if figs.get("error"):
        return None, None
    ih = figs.get("inspection_interval_h")
    ih = float(ih) if isinstance(ih, int | float) else None  # inf: no limit reached
    sb = figs.get("set_by") or {}
    who = " / ".join(str(sb[k]) for k in ("component", "group", "junction") if sb.get(k))
    return ih, who or None


def _group_vals(figs: dict, g: str) -> dict:
    v = ((figs.get("groups") or {}).get(g) or {}) if not figs.get("error") else {}
    # V: the slip (sliding) velocity, Archard's (older stores without it: the rubbing one)
    vs = v.get("slip_velocity_m_s", v.get("rubbing_velocity_m_s"))
    return {"load_n": _num(v.get("load_n")), "v": _num(vs),
            "lv": _num(v.get("lv_w"))}


def motion_path(ref: dict, pt: dict, g: str) -> dict:
    """The relative-motion part of group g whose size changed most from ``ref`` to ``pt``,
    and the body whose own motion changed that part most."""
    mr = (ref.get("rubbing_motion") or {}).get(g) or {}
    mp = (pt.get("rubbing_motion") or {}).get(g) or {}
    pr, pp = mr.get("parts_m_s") or {}, mp.get("parts_m_s") or {}
    deltas = {c: _sub(pp.get(c), pr.get(c)) for c in pp if _sub(pp.get(c), pr.get(c)) is not None}
    if not deltas or not any(deltas.values()):
        return {}
    comp = max(deltas, key=lambda c: abs(deltas[c]))
    pairs = mp.get("pairs") or mr.get("pairs") or []
    out = {"motion_part": comp, "delta_motion_part_m_s": deltas[comp],
           "motion_pair": ", ".join("/".join(p["bodies"]) for p in pairs),
           "motion_parts_delta_m_s": deltas}
    orr, op = mr.get("own_parts_m_s") or {}, mp.get("own_parts_m_s") or {}
    own = {b: _sub(op[b].get(comp), (orr.get(b) or {}).get(comp)) for b in op}
    own = {b: d for b, d in own.items() if d is not None}
    if own:
        ranked = sorted(own, key=lambda b: -abs(own[b]))
        out.update(motion_body=ranked[0], delta_motion_body_m_s=own[ranked[0]],
                   motion_own_delta_m_s=own)
        if len(ranked) > 1:
            out.update(motion_other_body=ranked[1], delta_motion_other_body_m_s=own[ranked[1]])
    return out


def _mm_s(x: float) -> str:
    return f"{1e3 * x:+.3g} mm/s"


def path_sentence(g: str, row: dict) -> str:
    """'hula_top: L·V +0.21 W (+25 % of A), velocity-driven (d ln L +0.02, d ln V +0.20);
    V +0.31 mm/s, mostly liner/tp relative lateral (y) translation (+0.25 mm/s; the same part
    of each body's own motion: tp +0.28 mm/s, liner +0.03 mm/s); L +2.1 N'.  A body's own
    part can exceed the relative one when both bodies move together."""
    if row.get("error"):
        return f"{g}: no result ({row['error']})"
    if row.get("delta_lv_w") is None:
        return f"{g}: not in both points"
    if row["delta_lv_w"] == row.get("delta_load_n") == row.get("delta_slip_velocity_m_s") == 0:
        return f"{g}: no effect (L, V and L·V unchanged)"
    s = f"{g}: L·V {row['delta_lv_w']:+.3g} W"
    if row.get("delta_lv_pct_of_a") is not None:
        s += f" ({row['delta_lv_pct_of_a']:+.1f} % of A)"
    dl, dv = row.get("dln_load"), row.get("dln_velocity")
    if row.get("driven_by"):
        s += (f", {row['driven_by']}-driven (d ln L {dl:+.3f}, d ln V {dv:+.3f})")
    if row.get("delta_slip_velocity_m_s") is not None:
        s += f"; V {_mm_s(row['delta_slip_velocity_m_s'])}"
    if row.get("motion_part"):
        part = MOTION_WORDS.get(row["motion_part"], row["motion_part"])
        s += (f", mostly {row['motion_pair']} relative {part}"
              f" ({_mm_s(row['delta_motion_part_m_s'])}")
        if row.get("motion_body"):
            s += (f"; the same part of each body's own motion: {row['motion_body']} "
                  f"{_mm_s(row['delta_motion_body_m_s'])}")
            if row.get("motion_other_body"):
                s += (f", {row['motion_other_body']} "
                      f"{_mm_s(row['delta_motion_other_body_m_s'])}")
        s += ")"
    if row.get("delta_load_n") is not None:
        s += f"; L {row['delta_load_n']:+.3g} N"
    return s


def _row(change: str, keys, direction: str, g: str, ref_label: str, pt_label: str, ref: dict,
         pt: dict, a_vals: dict) -> dict:
    r0, r1 = _group_vals(ref, g), _group_vals(pt, g)
    i0, s0 = _interval(ref)
    i1, s1 = _interval(pt)
    dlv = _sub(r1["lv"], r0["lv"])
    dln_l, dln_v = _dln(r1["load_n"], r0["load_n"]), _dln(r1["v"], r0["v"])
    row = {
        "change": change, "keys": ";".join(keys), "direction": direction, "group": g,
        "reference": ref_label, "point": pt_label,
        "load_ref_n": r0["load_n"], "load_n": r1["load_n"],
        "delta_load_n": _sub(r1["load_n"], r0["load_n"]),
        "slip_velocity_ref_m_s": r0["v"], "slip_velocity_m_s": r1["v"],
        "delta_slip_velocity_m_s": _sub(r1["v"], r0["v"]),
        "lv_ref_w": r0["lv"], "lv_w": r1["lv"], "delta_lv_w": dlv,
        "delta_lv_pct_of_a": None if dlv is None or not a_vals.get("lv") else
        100.0 * dlv / a_vals["lv"],
        "dln_load": dln_l, "dln_velocity": dln_v, "dln_lv": _dln(r1["lv"], r0["lv"]),
        "driven_by": None if dln_l is None or dln_v is None or dln_l == dln_v == 0.0 else
        ("load" if abs(dln_l) > abs(dln_v) else "velocity"),
        "interval_ref_h": i0, "interval_h": i1, "delta_interval_h": _sub(i1, i0),
        "interval_set_by_ref": s0, "interval_set_by": s1,
        "error": ref.get("error") or pt.get("error"),
    }
    mp = motion_path(ref, pt, g)
    for k in ("motion_pair", "motion_part", "delta_motion_part_m_s", "motion_body",
              "delta_motion_body_m_s", "motion_other_body", "delta_motion_other_body_m_s"):
        row[k] = mp.get(k)
    row["path"] = path_sentence(g, row)
    return row


def _sum(vals) -> float | None:
    vals = list(vals)
    return None if any(v is None for v in vals) else float(sum(vals))


def attribution_rows(changes: list[Change], figs: dict[str, dict],
                     parts: list[Change] | None = None) -> list[dict]:
    """One row per change x direction x group, then per group the total A -> B and the
    interactions at A and at B.  ``parts``: the acoustic and structural parts of changes
    (``--split-acoustics``), rows of their own, not in the interaction sums."""
    a, b = figs["A"], figs["B"]
    groups = list(dict.fromkeys([*(a.get("groups") or {}), *(b.get("groups") or {})]))
    rows: list[dict] = []
    for g in groups:
        a_vals = _group_vals(a, g)
        mine, extra = [], []
        for c, out in [*((c, mine) for c in changes), *((c, extra) for c in parts or [])]:
            out.append(_row(c.name, c.keys, "add", g, "A", f"A + {c.name}", a,
                            figs[f"A + {c.name}"], a_vals))
            out.append(_row(c.name, c.keys, "remove", g, "B", f"B - {c.name}", b,
                            figs[f"B - {c.name}"], a_vals))
        total = _row("A -> B total", [], "total", g, "A", "B", a, b, a_vals)
        rows += mine + extra + [total]
        for direction, sign in (("add", 1.0), ("remove", -1.0)):
            sel = [r for r in mine if r["direction"] == direction]
            inter = {"change": "interaction", "keys": "", "direction": direction, "group": g,
                     "reference": "A" if direction == "add" else "B", "point": ""}
            for q in ("delta_load_n", "delta_slip_velocity_m_s", "delta_lv_w",
                      "delta_interval_h"):
                s = _sum(r[q] for r in sel)
                t = total[q]
                inter[q] = None if s is None or t is None else t - sign * s
            inter["delta_lv_pct_of_a"] = (None if inter["delta_lv_w"] is None
                                          or not a_vals.get("lv")
                                          else 100.0 * inter["delta_lv_w"] / a_vals["lv"])
            inter["path"] = (f"{g}: total minus the sum of the changes "
                             + ("added alone to A" if sign > 0
                                else "removed alone from B (their contributions at B)"))
            rows.append(inter)
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    return [{c: r.get(c) for c in cols} for r in rows]


# ------------------------------------------------------------------------------- outputs

def _signed(x, fn) -> str:
    from combviz.report._util import DASH, number

    v = number(x)
    if v is None:
        return DASH
    return ("+" if v > 0 else "") + fn(v)


def _pct(row: dict, none: str, fmt: str = "{}") -> str:
    """A row's ΔL·V in % of A ('+12.3 %'), or ``none``."""
    v = row.get("delta_lv_pct_of_a")
    return none if v is None else fmt.format(f"{v:+.1f} %")


def _value_text(key: str, v) -> str:
    from combviz.report._util import KG_PER_LB, M_PER_IN, mass_dual

    if key.endswith("mass_kg") and isinstance(v, int | float):
        return mass_dual(v)
    if _unit(key) == "kg*m**2" and isinstance(v, int | float):
        return f"{v:.4g} kg·m² ({v / (KG_PER_LB * M_PER_IN**2):,.5g} lb·in²)"
    if isinstance(v, float) and key.endswith("_m") and abs(v) < 10:
        return f"{v:.6g} m ({1e3 * v:.4g} mm, {v / 0.0254:.4g} in)"
    return _fmt_si(v, key)


def attribution_markdown(rep: dict, rows: list[dict]) -> str:
    from combviz.report._util import (
        DASH,
        fmt_hours,
        group_label,
        load_dual,
        lv_dual,
        md_table,
        velocity_dual,
    )

    A, B = rep["a"], rep["b"]
    out = [f"# Design-change attribution: {A['label']} → {B['label']}", "",
           f"A = `{A['session']}`, B = `{B['session']}`. Each change below is applied alone to "
           "A (**added**) and removed alone from B (**removed**, i.e. reverted to A's value); "
           f"{rep['points']} simulations on Dask. Δ of a point is its value minus its "
           "reference's (A for added, B for removed), so for a change whose effect does not "
           "depend on the others, *added* ≈ −*removed*. % are of A's value.", ""]
    for n in rep["run_notes"]:
        out.append(f"* {n}")
    if rep["run_notes"]:
        out.append("")
    if rep["failed"]:
        out += [f"**{rep['failed']} point(s) failed**: "
                + "; ".join(f"{e['point']}: {e['error']}" for e in rep["errors"]), ""]
    out += ["## The changes", ""]
    trows = []
    for c in rep["changes"]:
        for k in c["keys"]:
            trows.append([c["name"], f"`{k}`", _value_text(k, c["a"][k]),
                          _value_text(k, c["b"][k])])
    out += [md_table(["change", "key path", "A", "B"], trows), ""]

    groups = list(dict.fromkeys(r["group"] for r in rows))
    out += ["## A → B by group", ""]
    hrows = []
    for g in groups:
        t = next(r for r in rows if r["group"] == g and r["direction"] == "total")
        ia = next(r for r in rows if r["group"] == g and r["change"] == "interaction"
                  and r["direction"] == "add")
        hrows.append([group_label(g), load_dual(t["load_ref_n"]), load_dual(t["load_n"]),
                      velocity_dual(t["slip_velocity_ref_m_s"]),
                      velocity_dual(t["slip_velocity_m_s"]),
                      lv_dual(t["lv_ref_w"]), lv_dual(t["lv_w"]),
                      _pct(t, DASH), _pct(ia, DASH),
                      t["driven_by"] or DASH])
    out += [md_table(["group", "L (A)", "L (B)", "V_slip (A)", "V_slip (B)", "L·V (A)", "L·V (B)",
                      "ΔL·V", "interaction (at A)", "driven by"], hrows), ""]

    for g in groups:
        mine = [r for r in rows if r["group"] == g and r["direction"] in ("add", "remove")
                and r["change"] != "interaction"]
        names = list(dict.fromkeys(r["change"] for r in mine))

        def get(name, d, mine=mine):
            return next(r for r in mine if r["change"] == name and r["direction"] == d)

        def size(name):
            vals = [abs(get(name, d)["delta_lv_w"] or 0.0) for d in ("add", "remove")]
            return max(vals)

        names.sort(key=lambda n: -size(n))
        out += [f"## {group_label(g)}", ""]
        trows = []
        for i, n in enumerate(names, 1):
            ad, rm = get(n, "add"), get(n, "remove")
            trows.append([
                i, n,
                _signed(ad["delta_lv_w"], lv_dual) + _pct(ad, "", " ({})"),
                _signed(rm["delta_lv_w"], lv_dual) + _pct(rm, "", " ({})"),
                _signed(ad["delta_load_n"], load_dual), _signed(rm["delta_load_n"], load_dual),
                _signed(ad["delta_slip_velocity_m_s"], velocity_dual),
                _signed(rm["delta_slip_velocity_m_s"], velocity_dual),
                f"{ad['driven_by'] or DASH} / {rm['driven_by'] or DASH}"])
        for r in rows:
            if r["group"] == g and r["direction"] == "total":
                trows.append(["", "**A → B total**",
                              _signed(r["delta_lv_w"], lv_dual) + _pct(r, "", " ({})"), DASH,
                              _signed(r["delta_load_n"], load_dual), DASH,
                              _signed(r["delta_slip_velocity_m_s"], velocity_dual), DASH,
                              r["driven_by"] or DASH])
        inter = {r["direction"]: r for r in rows
                 if r["group"] == g and r["change"] == "interaction"}
        ia, ir = inter["add"], inter["remove"]
        trows.append(["", "interaction (total − Σ added; total + Σ removed)",
                      _signed(ia["delta_lv_w"], lv_dual), _signed(ir["delta_lv_w"], lv_dual),
                      _signed(ia["delta_load_n"], load_dual),
                      _signed(ir["delta_load_n"], load_dual),
                      _signed(ia["delta_slip_velocity_m_s"], velocity_dual),
                      _signed(ir["delta_slip_velocity_m_s"], velocity_dual), ""])
        out += [md_table(["rank", "change", "ΔL·V added to A", "ΔL·V removed from B",
                          "ΔL added", "ΔL removed", "ΔV added", "ΔV removed",
                          "driven by (added / removed)"], trows), ""]
        out.append("What each change acts through (the rubbing-motion part of the two bodies "
                   "that changed most, and which body's own motion changed it):")
        out.append("")
        for n in names:
            out.append(f"* **{n}**, added to A: {get(n, 'add')['path']}")
            out.append(f"  removed from B: {get(n, 'remove')['path']}")
        for r in rows:
            if r["group"] == g and r["direction"] == "total":
                out.append(f"* **A → B total**: {r['path']}")
        out.append("")

    out += ["## Inspection interval", ""]
    irows = []
    for p in rep["interval"]:
        irows.append([p["point"], fmt_hours(p["interval_h"]) if p["interval_h"] != math.inf
                      else "no limit reached", p["set_by"] or DASH,
                      p["reference"] or DASH,
                      DASH if p["delta_h"] is None else f"{p['delta_h']:+,.0f} h"])
    out += [md_table(["point", "interval", "set by (component / group / junction)",
                      "reference", "Δ vs reference"], irows), ""]
    out += ["![ΔL·V by change](attribution.png)", ""]
    return "\n".join(out)


def _wrap(name: str, width: int = 22) -> str:
    """A change name on lines of about ``width`` characters, broken after dots or spaces."""
    lines, cur = [], ""
    for tok in name.replace(".", ".\0").replace(" ", " \0").split("\0"):
        if cur and len(cur) + len(tok) > width:
            lines.append(cur.rstrip())
            cur = ""
        cur += tok
    return "\n".join([*lines, cur.rstrip()])


def attribution_figure(rows: list[dict], *, title: str):
    """Per group, ΔL·V in % of A's value by change: added to A and the contribution at B
    (B minus B without the change), side by side; the total A -> B last."""
    import numpy as np

    from combviz.studies.plots import _figure

    groups = list(dict.fromkeys(r["group"] for r in rows))
    names = list(dict.fromkeys(r["change"] for r in rows if r["direction"] in ("add", "remove")
                               and r["change"] != "interaction"))
    n = len(groups)
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    fig = _figure(1.6 + 3.6 * cols, 0.5 + (0.5 * (len(names) + 1) + 1.0) * nrows)
    axes = np.atleast_1d(fig.subplots(nrows, cols, squeeze=False, sharey=True)).ravel()
    y = np.arange(len(names) + 1)
    for ax, g in zip(axes, groups, strict=False):
        def pct(name, d, sign=1.0, g=g):
            r = next((r for r in rows if r["group"] == g and r["change"] == name
                      and r["direction"] == d), None)
            v = None if r is None else r.get("delta_lv_pct_of_a")
            return math.nan if v is None else sign * v

        add = [pct(nm, "add") for nm in names] + [math.nan]
        rem = [pct(nm, "remove", -1.0) for nm in names] + [math.nan]
        tot = [math.nan] * len(names) + [pct("A -> B total", "total")]
        ax.barh(y - 0.2, add, height=0.38, color="#4C72B0", label="added alone to A")
        ax.barh(y + 0.2, rem, height=0.38, color="#DD8452",
                label="removed alone from B (sign: B − B without it)")
        ax.barh(y, tot, height=0.5, color="#555555", label="total A → B")
        ax.axvline(0.0, color="black", lw=0.8)
        ax.set_yticks(y, [*(_wrap(nm) for nm in names), "total A → B"], fontsize=7)
        ax.set_title(g, fontsize=9)
        ax.set_xlabel("ΔL·V, % of A", fontsize=8)
        ax.tick_params(axis="x", labelsize=7)
    axes[0].invert_yaxis()  # shared: once
    for ax in axes[n:]:
        ax.axis("off")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=3, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    return fig


# ------------------------------------------------------------------------------- the command


PIN_KEYS = ("operating_point.psi_rad", "operating_point.xi_rad",
            "operating_point.acoustics.f2_amplitude_ratio",
            "operating_point.acoustics.f3_amplitude_ratio",
            # every other station the pressure acts on: the dead annulus, the TP's cut faces
            "operating_point.acoustics.annulus_amplitude_ratio",
            "operating_point.acoustics.annulus_phase_rad",
            "operating_point.acoustics.cut_amplitude_ratios",
            "operating_point.acoustics.cut_phases_rad")
_PIN_META = ("psi_rad", "xi_rad", "f2_amplitude_ratio", "f3_amplitude_ratio",
             "annulus_amplitude_ratio", "annulus_phase_rad", "cut_amplitude_ratios",
             "cut_phases_rad")


def station_pins(design) -> dict[str, float]:
    """The station pressures a built combustor design applies (its ``meta.pressure_loads``),
    as the values of ``PIN_KEYS`` that reproduce them."""
    meta = (design.meta or {}).get("pressure_loads") or {}
    return {k: ([float(v) for v in meta[m]] if isinstance(meta[m], list) else float(meta[m]))
            for k, m in zip(PIN_KEYS, _PIN_META, strict=True)}


def _pins_differ(x: dict, y: dict) -> bool:
    def differ(a, b) -> bool:
        if isinstance(a, list) or isinstance(b, list):
            return len(a) != len(b) or any(differ(u, v) for u, v in zip(a, b, strict=True))
        return not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return any(differ(x[k], y[k]) for k in PIN_KEYS)


def acoustic_parts(changes: list[Change], pins: dict[str, dict], spec_a: dict, spec_b: dict
                   ) -> tuple[list[Change], list[str]]:
    """The acoustic and structural part of every change that moves the station pressures.
    ``pins``: point label -> station_pins of A, B and every change's add / remove point."""
    notes: list[str] = []
    stated = [k for k in PIN_KEYS for sp in (spec_a, spec_b) if get_by_path(sp, k) is not None]
    if stated:
        return [], [f"--split-acoustics: not applied, the designs state {sorted(set(stated))} "
                    "(the acoustic model does not set them)"]
    parts: list[Change] = []
    for c in changes:
        add, rem = pins[f"A + {c.name}"], pins[f"B - {c.name}"]
        if not (_pins_differ(add, pins["A"]) or _pins_differ(rem, pins["B"])):
            continue
        parts.append(Change(f"{c.name}: acoustic part", PIN_KEYS, dict(rem), dict(add)))
        parts.append(Change(f"{c.name}: structural part", (*c.keys, *PIN_KEYS),
                            {**c.a, **pins["B"]}, {**c.b, **pins["A"]}))
        notes.append(f"'{c.name}' moves the station pressures: F2 ratio / phase "
                     f"{add[PIN_KEYS[2]]:.3f} / {add[PIN_KEYS[0]]:+.3f} rad (A + it) against "
                     f"{pins['A'][PIN_KEYS[2]]:.3f} / {pins['A'][PIN_KEYS[0]]:+.3f} rad (A), F3 "
                     f"{add[PIN_KEYS[3]]:.3f} / {add[PIN_KEYS[1]]:+.3f} against "
                     f"{pins['A'][PIN_KEYS[3]]:.3f} / {pins['A'][PIN_KEYS[1]]:+.3f}")
    if not parts:
        notes.append("--split-acoustics: no change moves the station pressures")
    return parts, notes


def prepare(session_a: str | Path, session_b: str | Path,
            groups: list[str] | None = None, *, split_acoustics: bool = False) -> dict:
    """Load and check both sessions, find the changes, build and check every point.  Raises
    InputError for bad input before anything is written."""
    from combviz.design.load import load_session, read_toml

    pa, pb = Path(session_a), Path(session_b)
    # validation and the resolved specs only: the points settle when they run
    sa, sb = load_session(pa, install=False), load_session(pb, install=False)
    ta, tb = sa.raw_design.get("template"), sb.raw_design.get("template")
    if ta != tb:
        raise InputError("the two sessions use different design templates", file=str(pb),
                         key="design", value=f"{ta or 'none'} (A) vs {tb or 'none'} (B)",
                         expected="two sessions of the same template (e.g. ms9e and ms9e_u)")
    spec_a, spec_b = resolved_spec(sa, pa), resolved_spec(sb, pb)
    diffs = differences(spec_a, spec_b)
    run, notes = common_run(spec_a["run"], spec_b["run"], file_a=str(pa), file_b=str(pb))
    if not diffs:
        only_run = f" (they differ only in run settings: {', '.join(run)})" if run else ""
        raise InputError("the two sessions resolve to the same design: nothing to attribute"
                         + only_run, file=str(pb), expected="two sessions whose designs differ")
    changes = make_changes(diffs, parse_groups(groups))
    raws = {"A": absolute_session(read_toml(pa), pa.parent),
            "B": absolute_session(read_toml(pb), pb.parent)}
    points = build_points(changes, raw_a=sa.raw_design, raw_b=sb.raw_design, spec_a=spec_a,
                          spec_b=spec_b, own_a=raws["A"].get("overrides"),
                          own_b=raws["B"].get("overrides"), file_a=str(pa), file_b=str(pb))
    files = {"A": pa, "B": pb}
    specs = {"A": spec_a, "B": spec_b}
    pins: dict[str, dict] = {}

    def resolve(pts) -> None:  # resolve every point now: a value the design refuses is bad input
        for pt in pts:
            o = {**pt.overrides}
            label = f"{files[pt.session]} ({pt.label})"
            try:
                sess = session_from_raw(raws[pt.session], o, {**run, **pt.run},
                                        name=files[pt.session].stem, label=label, install=False)
            except InputError as exc:
                if pt.change is None:
                    raise
                what = "added alone to A" if pt.direction == "add" else "removed alone from B"
                raise InputError(f"the change '{pt.change.name}' {what} is not a valid design "
                                 f"({exc.detail})", file=exc.file, key=exc.key, value=exc.value,
                                 expected="the values it depends on in one change: --group "
                                          "NAME=KEY,KEY") from None
            check_point(pt, sess, spec_ref=specs[pt.session], file=label)
            pins[pt.label] = station_pins(sess.design)

    resolve(points)
    parts: list[Change] = []
    if split_acoustics:
        parts, split_notes = acoustic_parts(changes, pins, spec_a, spec_b)
        notes = [*notes, *split_notes]
        extra = build_points(parts, raw_a=sa.raw_design, raw_b=sb.raw_design, spec_a=spec_a,
                             spec_b=spec_b, own_a=raws["A"].get("overrides"),
                             own_b=raws["B"].get("overrides"), file_a=str(pa),
                             file_b=str(pb))[2:]
        resolve(extra)
        for c in parts:  # the acoustic part's point has the changed point's station pressures
            if c.name.endswith("acoustic part"):
                base = c.name[: -len(": acoustic part")]
                for d, lab in (("A +", "A + "), ("B -", "B - ")):
                    if _pins_differ(pins[f"{lab}{c.name}"], pins[f"{lab}{base}"]):
                        raise RuntimeError(f"point '{lab}{c.name}' does not reproduce the "
                                           f"station pressures of '{lab}{base}' ({d})")
        points = [*points, *extra]
    token = hashlib.sha1(json.dumps([raws, run, [(c.name, c.keys) for c in changes]],
                                    sort_keys=True, default=str).encode()).hexdigest()[:12]
    jobs = []
    for i, pt in enumerate(points):
        task = {"session": raws[pt.session], "overrides": pt.overrides,
                "run": {**run, **pt.run}, "name": files[pt.session].stem,
                "label": f"{files[pt.session]} ({pt.label})", "rubbing_motion": True}
        p = Point(point_id(token + pt.label, {}, index=i, prefix="a"), i, {})
        jobs.append(Job(p, task, extra={"point": pt.label, "session": pt.session,
                                        "change": pt.change.name if pt.change else None,
                                        "direction": pt.direction}))
    return {"a": sa, "b": sb, "path_a": pa, "path_b": pb, "spec_a": spec_a, "spec_b": spec_b,
            "changes": changes, "parts": parts, "run": run, "run_notes": notes,
            "points": points, "jobs": jobs, "station_pins": pins}


def run_attribute(session_a: str | Path, session_b: str | Path, out_dir: str | Path | None = None,
                  *, groups: list[str] | None = None, scheduler: str | None = None,
                  workers: int | None = None, resume: bool = False, quiet: bool = False,
                  split_acoustics: bool = False, fresh: bool = False,
                  force: bool = False) -> dict:
    from combviz.fileio import atomic_save_figure, atomic_write_text
    from combviz.outdir import check_dir, default_dir, sessions_owner, study_dir
    from combviz.studies.store import check_rerun
    from combviz.studies.tables import write_csv, write_json

    own = {"owner": sessions_owner([session_a, session_b]), "force": force}
    if out_dir:  # refused before the sessions are compared (a few seconds)
        check_rerun(check_dir(out_dir, "attribute", **own) / "results.jsonl", resume=resume,
                    fresh=fresh)
    prep = prepare(session_a, session_b, groups, split_acoustics=split_acoustics)
    sa, sb = prep["a"], prep["b"]
    out = Path(out_dir) if out_dir else default_dir(
        sa.name, sb.name, fmt="attribute_{}_vs_{}", file=f"{session_a} / {session_b}")
    own["owner"]["name"] = f"{sa.name} vs {sb.name}"
    if not out_dir:
        own.update(key="name", file=f"{session_a} / {session_b}")
    out = check_dir(out, "attribute", **own)
    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)
    with study_dir(out, "attribute", **own):
        records, stats = evaluate_jobs(prep["jobs"], out / "results.jsonl", scheduler=scheduler,
                                       workers=workers, resume=resume, fresh=fresh,
                                       label=f"attribute {sa.name} vs {sb.name}", quiet=quiet)
    figs = {r["point"]: r["result"] for r in records}
    missing = [p.label for p in prep["points"] if p.label not in figs]
    for m in missing:  # interrupted or lost: analysed as failed points, finish with --resume
        figs[m] = {"error": "not run (interrupted or lost): rerun with --resume"}
    changes = prep["changes"]
    rows = attribution_rows(changes, figs, prep["parts"])
    interval = []
    for p in prep["points"]:
        ih, who = _interval(figs[p.label])
        ref = None if p.direction == "base" else p.session
        if p.label == "B":
            ref = "A"
        r_ih = _interval(figs[ref])[0] if ref else None
        interval.append({"point": p.label, "interval_h": ih, "set_by": who, "reference": ref,
                         "delta_h": _sub(ih, r_ih), "error": figs[p.label].get("error")})
    errors = [{"point": p.label, "error": figs[p.label]["error"]} for p in prep["points"]
              if figs[p.label].get("error")]
    la, lb = sa.design.name or sa.name, sb.design.name or sb.name
    if la == lb:  # the same design: the sessions tell them apart
        la, lb = sa.name, sb.name
    rep = {
        "a": {"session": str(prep["path_a"]), "label": la, "name": sa.name},
        "b": {"session": str(prep["path_b"]), "label": lb, "name": sb.name},
        "changes": [{"name": c.name, "keys": list(c.keys), "a": c.a, "b": c.b}
                    for c in [*changes, *prep["parts"]]],
        "station_pressures": prep["station_pins"],
        "run": prep["run"], "run_notes": prep["run_notes"],
        "points": len(prep["points"]), "computed": stats.done, "skipped": stats.skipped,
        "failed": len(errors), "errors": errors, "interrupted": stats.interrupted,
        "lost": stats.lost, "wall_s": stats.wall_s,
        "interval": interval,
        "point_results": {p.label: {"overrides": p.overrides, "run": {**prep["run"], **p.run},
                                    "figures": figs[p.label]} for p in prep["points"]},
        "rows": rows,
    }
    write_csv(rows, out / "attribution.csv")
    write_json(rep, out / "attribution.json")
    atomic_write_text(out / "attribution.md", attribution_markdown(rep, rows))
    fig = attribution_figure(rows, title=f"{rep['a']['label']} → {rep['b']['label']}: ΔL·V "
                                         "by change (% of A's group L·V)")
    atomic_save_figure(fig, out / "attribution.png")
    from combviz.report.study_reports import write_attribute_report

    write_attribute_report(out, rep, (out / "attribution.md").read_text(encoding="utf-8"))
    rep["out"] = str(out)
    rep["stats"] = stats
    return rep
