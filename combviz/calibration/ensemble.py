"""Prediction bands from a calibration ensemble (``combviz run --ensemble``,
``combviz compare --ensemble``).

``combviz calibrate --ensemble N`` writes into the calibrated session, beside the best fit (the
session's ``[overrides]``), N further parameter sets that fit the targets within tolerance::

    [[calibration.ensemble]]
    max_abs_residual = 0.081
    [calibration.ensemble.overrides]
    "hula.lost_preload_n" = 30.1          # key paths of the design, as in [overrides]

A session takes the ensemble of its own calibration, or else the one of a session it names in
``overrides_from`` (found through ``design.load.overrides_from_sessions``, like the overrides):
the MS9E-U prediction takes the MS9E's.  A member applied is the session with the member's
values in place of the best fit's, at the layer the ensemble came from: over the session's own
overrides when the ensemble is its own, over the inherited ones (and under the session's own)
when it came through ``overrides_from``.

Each member is one point evaluated by ``evaluate.evaluate_point`` as an independent Dask task
(``executor.evaluate_jobs``).  The band of a quantity is the median of the members with their
minimum and maximum and, for five members or more, the 10-90 % range; the best fit is shown
beside it.  The band spans parameter sets that all fit the calibration targets equally well:
it does not include model-form error.  In a comparison each member is run on both designs and
the band is of the member's own change (the paired difference), so the spread shows what the
calibration leaves open about the change itself; a change whose sign differs between members
says so.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from combviz.errors import CombvizError, InputError
from combviz.report.texts import direction_text
from combviz.design.load import Session, overrides_from_sessions, read_toml, set_by_path
from combviz.design.load import validation_to_input_error as _validation_error
from combviz.studies.evaluate import absolute_session, session_from_raw
from combviz.studies.executor import Job, evaluate_jobs
from combviz.studies.study import Point, point_id

NOTE = ("band over parameter sets that all fit the calibration targets within tolerance (the "
        "calibration ensemble); it does not include model-form error")
MIN_MEMBERS_FOR_DECILES = 5
# a member's change smaller than this (in % of A) has no sign: the comparison's own rule
# (report.compare.conclusion calls a change that rounds to 0 % "no significant change")
SIGNIFICANT_PCT = 0.5

# (point_figures group key, short label, SI -> display unit, unit)
QUANTITIES = [
    ("load_n", "load L", 1.0, "N"),
    ("slip_velocity_m_s", "slip velocity V", 1e3, "mm/s"),
    ("rubbing_velocity_m_s", "rubbing velocity (relative)", 1e3, "mm/s"),
    ("lv_w", "L*V", 1.0, "W"),
]
INTERVAL_KEY = "inspection_interval_h"


@dataclass(frozen=True)
class Member:
    index: int  # 1-based, in file order
    overrides: dict[str, Any]
    max_abs_residual: float | None = None


@dataclass(frozen=True)
class Ensemble:
    source: Path  # the session file holding [[calibration.ensemble]]
    own: bool  # the session's own calibration (else taken through overrides_from)
    members: tuple[Member, ...]

    def same_as(self, other: Ensemble) -> bool:
        return [m.overrides for m in self.members] == [m.overrides for m in other.members]


def _member_key(i: int, key: str | None = None) -> str:
    base = f"calibration.ensemble[{i - 1}]"
    return f"{base}.overrides.\"{key}\"" if key is not None else base


def read_members(calibration: dict | None, *, file: Path) -> tuple[Member, ...] | None:
    """The ensemble of a session's ``[calibration]`` table (None when it has none), checked for
    shape: a list of tables, each with a non-empty ``overrides`` table of key path -> value."""
    if not isinstance(calibration, dict) or "ensemble" not in calibration:
        return None
    raw = calibration["ensemble"]
    if not isinstance(raw, list) or not raw:
        raise InputError("expected a non-empty array of tables [[calibration.ensemble]]",
                         file=str(file), key="calibration.ensemble",
                         expected="one [[calibration.ensemble]] table per member")
    members = []
    for i, m in enumerate(raw, 1):
        if not isinstance(m, dict):
            raise InputError(f"ensemble member {i} is not a table", file=str(file),
                             key=_member_key(i), value=m,
                             expected="a [[calibration.ensemble]] table")
        ov = m.get("overrides")
        if not isinstance(ov, dict) or not ov:
            raise InputError(f"ensemble member {i} has no overrides", file=str(file),
                             key=f"{_member_key(i)}.overrides",
                             expected="a table [calibration.ensemble.overrides] of "
                                      "key path = value")
        res = m.get("max_abs_residual")
        if res is not None and (isinstance(res, bool) or not isinstance(res, int | float)):
            raise InputError(f"ensemble member {i}: expected a number", file=str(file),
                             key=f"{_member_key(i)}.max_abs_residual", value=res)
        members.append(Member(i, dict(ov), None if res is None else float(res)))
    return tuple(members)


def find_ensemble(session_path: str | Path) -> Ensemble | None:
    """The calibration ensemble a session takes: its own, or else the one of a session named by
    its ``overrides_from`` (one of them at most).  None when there is none (or the file is a
    design, not a session)."""
    path = Path(session_path)
    raw = read_toml(path)
    if "bodies" in raw or "template" in raw:
        return None
    try:
        sess = Session.model_validate(raw)
    except ValidationError as exc:  # the same message load_session gives
        raise _validation_error(exc, file=path) from None
    own = read_members(sess.calibration, file=path)
    if own is not None:
        return Ensemble(path, True, own)
    found = [(p, read_members(s.calibration, file=p))
             for p, s in overrides_from_sessions(path, sess)]
    found = [(p, m) for p, m in found if m is not None]
    if len(found) > 1:
        raise InputError("more than one session named in overrides_from carries a calibration "
                         f"ensemble ({', '.join(str(p) for p, _ in found)})", file=str(path),
                         key="overrides_from", expected="one calibration ensemble to take")
    if found:
        return Ensemble(found[0][0], False, found[0][1])
    return None


def member_session_raw(session_path: str | Path, ens: Ensemble, member: Member) -> dict:
    """The session's raw dict (absolute paths) with ``member`` applied: the member's values in
    place of the best fit's, at the layer the ensemble came from."""
    session_path = Path(session_path)
    raw = absolute_session(read_toml(session_path), session_path.parent)
    own = dict(raw.get("overrides") or {})
    raw["overrides"] = {**own, **member.overrides} if ens.own else {**member.overrides, **own}
    return raw


def _check_member(session_path: Path, ens: Ensemble, member: Member, raw_design: dict) -> None:
    """One member applied loads as a session; any problem is an input error naming the file
    holding the ensemble, the member and the key.  ``raw_design``: the session's design."""
    for key, value in member.overrides.items():
        try:
            set_by_path(copy.deepcopy(raw_design), key, value, file=ens.source)
        except InputError as exc:
            raise InputError(f"ensemble member {member.index}: {exc.detail}", file=str(ens.source),
                             key=_member_key(member.index, key),
                             expected="a key path of the design, e.g. 'hula.lost_preload_n'"
                             ) from None
    try:
        session_from_raw(member_session_raw(session_path, ens, member),
                         label=str(ens.source), install=False)  # checked; settled when run
    except InputError as exc:
        key = exc.key or ""
        bad = next((k for k in member.overrides
                    if key == f'overrides."{k}"' or key.startswith(f'overrides."{k}"')), None)
        if bad is None:
            raise InputError(f"ensemble member {member.index} (applied to {session_path}): "
                             f"{exc.detail}", file=exc.file, key=exc.key, value=exc.value,
                             expected=exc.expected) from None
        raise InputError(f"ensemble member {member.index}: {exc.detail}", file=str(ens.source),
                         key=_member_key(member.index, bad) + key[len(f'overrides."{bad}"'):],
                         value=exc.value, expected=exc.expected) from None


def session_ensemble(session_path: str | Path) -> Ensemble:
    """The session's ensemble with every member checked; an input error when it has none."""
    session_path = Path(session_path)
    ens = find_ensemble(session_path)
    if ens is None:
        raise InputError("--ensemble: this session has no calibration ensemble (none of its own "
                         "and none in a session named by overrides_from)", file=str(session_path),
                         key="calibration.ensemble",
                         expected="a session written by `combviz calibrate --ensemble N`, or one "
                                  "taking its overrides_from such a session")
    from combviz.design.load import load_session

    raw_design = load_session(session_path, install=False).raw_design
    for m in ens.members:
        _check_member(session_path, ens, m, raw_design)
    return ens


# ----------------------------------------------------------------------------- evaluation


def ensemble_jobs(session_path: str | Path, ens: Ensemble, *, side: str = "") -> list[Job]:
    """One job per member applied to the session."""
    session_path = Path(session_path)
    jobs = []
    for m in ens.members:
        raw = member_session_raw(session_path, ens, m)
        token = hashlib.sha1(json.dumps([side, raw], sort_keys=True, default=str).encode()
                             ).hexdigest()[:12]
        values = {k: float(v) for k, v in m.overrides.items()
                  if isinstance(v, int | float) and not isinstance(v, bool)}
        pt = Point(point_id(token, values, index=m.index, prefix=f"ens{side}"), m.index, values)
        task = {"session": raw, "overrides": {}, "run": {}, "name": session_path.stem,
                "label": f"{session_path} (ensemble member {m.index})"}
        jobs.append(Job(pt, task, extra={"member": m.index, "side": side}))
    return jobs


def evaluate_members(sessions: list[tuple[str | Path, Ensemble]], *,
                     scheduler: str | None = None, workers: int | None = None,
                     quiet: bool = False) -> tuple[list[list[dict]], bool]:
    """Evaluate every member on every session (one Dask task each, all at once); returns per
    session the members' figures in member order and whether the evaluation was interrupted.
    A member whose simulation failed comes back as {"error": message}."""
    jobs: list[Job] = []
    for k, (path, ens) in enumerate(sessions):
        jobs += ensemble_jobs(path, ens, side=chr(ord("a") + k))
    with tempfile.TemporaryDirectory(prefix="combviz-ensemble-") as tmp:
        records, stats = evaluate_jobs(jobs, Path(tmp) / "results.jsonl", scheduler=scheduler,
                                       workers=workers, label="ensemble", quiet=quiet)
    by_id = {r["id"]: r["result"] for r in records}
    out = []
    for k in range(len(sessions)):
        side = [j for j in jobs if j.extra["side"] == chr(ord("a") + k)]
        out.append([by_id.get(j.point.id, {"error": "not evaluated (interrupted)"})
                    for j in side])
    return out, stats.interrupted or bool(stats.lost)


# ------------------------------------------------------------------------------ statistics


def band(values: list[float]) -> dict:
    """median, min, max of the finite values (and p10, p90 from five of them on); n."""
    v = np.array([x for x in values if isinstance(x, int | float) and math.isfinite(x)], float)
    out: dict[str, Any] = {"n": int(v.size), "median": None, "min": None, "max": None,
                           "p10": None, "p90": None}
    if v.size:
        out.update(median=float(np.median(v)), min=float(v.min()), max=float(v.max()))
        if v.size >= MIN_MEMBERS_FOR_DECILES:
            p10, p90 = np.percentile(v, [10, 90])
            out.update(p10=float(p10), p90=float(p90))
    return out


def _group(figs: dict, g: str, key: str):
    return ((figs.get("groups") or {}).get(g) or {}).get(key)


def _set_by(figs: dict) -> str | None:
    sb = figs.get("set_by") or {}
    return sb.get("component") or sb.get("group")


def _counts(names: list) -> dict[str, int]:
    out: dict[str, int] = {}
    for n in names:
        key = n or "none (no limit reached)"
        out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items(), key=lambda kv: -kv[1]))


def _members_info(ens: Ensemble, figs: list[dict]) -> list[dict]:
    return [{"member": m.index, "max_abs_residual": m.max_abs_residual, "error": f.get("error")}
            for m, f in zip(ens.members, figs, strict=True)]


def run_block(ens: Ensemble, best: dict, figs: list[dict]) -> dict:
    """summary.json's "ensemble": per group the band of load, velocity and L·V over the members
    with the best fit beside, the interval's band, which component sets it in how many members,
    and each member's own figures."""
    ok = [f for f in figs if not f.get("error")]
    groups: dict[str, dict] = {}
    for g in best.get("groups") or {}:
        groups[g] = {key: {"best": _group(best, g, key), **band([_group(f, g, key) for f in ok])}
                     for key, *_ in QUANTITIES}
    return {
        "note": NOTE,
        "source": str(ens.source),
        "taken_through_overrides_from": not ens.own,
        "members": len(ens.members),
        "evaluated": len(ok),
        "failed": [{"member": i["member"], "error": i["error"]}
                   for i in _members_info(ens, figs) if i["error"]],
        "groups": groups,
        "inspection_interval_h": {"best": best.get("inspection_interval_h"),
                                  **band([f.get("inspection_interval_h") for f in ok])},
        "interval_set_by": {"best": _set_by(best),
                            "members": _counts([_set_by(f) for f in ok])},
        "per_member": [
            {**i, "inspection_interval_h": f.get("inspection_interval_h"),
             "interval_set_by": _set_by(f),
             "groups": {g: {key: _group(f, g, key) for key, *_ in QUANTITIES}
                        for g in (f.get("groups") or {})}}
            for i, f in zip(_members_info(ens, figs), figs, strict=True)],
    }


def _direction(a: float, b: float) -> int:
    """+1 / -1 / 0: a significant rise, fall, or none (|change| below SIGNIFICANT_PCT of a)."""
    if a == 0:
        return (b > 0) - (b < 0)
    pct = 100.0 * (b - a) / abs(a)
    return 0 if abs(pct) < SIGNIFICANT_PCT else (1 if pct > 0 else -1)


def _paired(a_vals: list, b_vals: list) -> dict:
    """Band of the paired changes b - a of the members (absolute, and relative in % of a) and
    how many members give a significant rise, a significant fall, no significant change."""
    delta, pct, dirs = [], [], []
    for a, b in zip(a_vals, b_vals, strict=True):
        if not all(isinstance(x, int | float) and math.isfinite(x) for x in (a, b)):
            continue
        delta.append(b - a)
        dirs.append(_direction(a, b))
        if a != 0:
            pct.append(100.0 * (b - a) / abs(a))
    return {"delta": band(delta), "change_pct": band(pct),
            "members_up": dirs.count(1), "members_down": dirs.count(-1),
            "members_same": dirs.count(0)}


def paired_block(ens: Ensemble, best_a: dict, best_b: dict, figs_a: list[dict],
                 figs_b: list[dict]) -> dict:
    """The comparison's "ensemble": per group and quantity the band of the paired changes (each
    member on A against the same member on B), the best fit's change beside."""
    pairs = [(fa, fb) for fa, fb in zip(figs_a, figs_b, strict=True)
             if not fa.get("error") and not fb.get("error")]
    ga, gb = best_a.get("groups") or {}, best_b.get("groups") or {}
    groups: dict[str, dict] = {}
    for g in [*ga, *[k for k in gb if k not in ga]]:
        groups[g] = {}
        for key, *_ in QUANTITIES:
            p = _paired([_group(fa, g, key) for fa, _ in pairs],
                        [_group(fb, g, key) for _, fb in pairs])
            a0, b0 = _group(best_a, g, key), _group(best_b, g, key)
            p["best_delta"] = b0 - a0 if a0 is not None and b0 is not None else None
            groups[g][key] = p
    ik = INTERVAL_KEY
    interval = _paired([fa.get(ik) for fa, _ in pairs], [fb.get(ik) for _, fb in pairs])
    failed = [{"member": m.index, "error": fa.get("error") or fb.get("error")}
              for m, fa, fb in zip(ens.members, figs_a, figs_b, strict=True)
              if fa.get("error") or fb.get("error")]
    return {
        "note": NOTE + "; each member is run on both designs and the band is of its own change",
        "source": str(ens.source), "members": len(ens.members), "evaluated": len(pairs),
        "failed": failed, "groups": groups, "inspection_interval_h": interval,
        "interval_set_by": {"a": _counts([_set_by(fa) for fa, _ in pairs]),
                            "b": _counts([_set_by(fb) for _, fb in pairs])},
        "per_member": [
            {"member": m.index,
             "a": {"inspection_interval_h": fa.get(ik), "groups": fa.get("groups"),
                   "error": fa.get("error")},
             "b": {"inspection_interval_h": fb.get(ik), "groups": fb.get("groups"),
                   "error": fb.get("error")}}
            for m, fa, fb in zip(ens.members, figs_a, figs_b, strict=True)],
    }


def run_ensemble(session_path: str | Path, ens: Ensemble, best: dict, *,
                 scheduler: str | None = None, workers: int | None = None,
                 quiet: bool = False) -> dict | None:
    """Evaluate the members of ``session_path`` and return the run's "ensemble" block (None when
    interrupted: a band of some members only would mislead)."""
    (figs,), interrupted = evaluate_members([(session_path, ens)], scheduler=scheduler,
                                            workers=workers, quiet=quiet)
    if interrupted:
        return None
    if not any(not f.get("error") for f in figs):
        raise CombvizError("every ensemble member failed: " + "; ".join(
            f"member {m.index}: {f.get('error')}" for m, f in zip(ens.members, figs, strict=True)))
    return run_block(ens, best, figs)


def compare_ensemble(path_a: str | Path, path_b: str | Path, best_a: dict, best_b: dict, *,
                     ensembles: tuple[Ensemble, Ensemble], scheduler: str | None = None,
                     workers: int | None = None, quiet: bool = False) -> dict | None:
    """Evaluate every member on both sessions and return the paired block (None when
    interrupted)."""
    ea, eb = ensembles
    (fa, fb), interrupted = evaluate_members([(path_a, ea), (path_b, eb)], scheduler=scheduler,
                                             workers=workers, quiet=quiet)
    if interrupted:
        return None
    return paired_block(ea, best_a, best_b, fa, fb)


def compare_ensembles(path_a: str | Path, path_b: str | Path) -> tuple[Ensemble, Ensemble]:
    """Both sessions' ensembles, checked to be the same one (the pairing is by member)."""
    ea, eb = session_ensemble(path_a), session_ensemble(path_b)
    if not ea.same_as(eb):
        raise InputError(f"--ensemble: the two sessions take different calibration ensembles "
                         f"({ea.source}, {len(ea.members)} members, and {eb.source}, "
                         f"{len(eb.members)} members)", file=str(path_b),
                         key="calibration.ensemble",
                         expected="two sessions taking the same ensemble (e.g. the MS9E-U "
                                  "session takes the MS9E's through overrides_from)")
    return ea, eb


# ------------------------------------------------------------------------------ text output


def _num(x, scale: float = 1.0, fmt: str = ".4g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float) and math.isinf(x):
        return "never"
    return format(scale * x, fmt)


def band_text(b: dict, *, scale: float = 1.0, fmt: str = ".4g", unit: str = "") -> str:
    """'158.2 (151.0-163.9; 10-90 % 152.1-163.0) N' ; '-' without members."""
    if not b.get("n"):
        return "-"
    u = f" {unit}" if unit else ""
    s = (f"{_num(b['median'], scale, fmt)} "
         f"({_num(b['min'], scale, fmt)} to {_num(b['max'], scale, fmt)}")
    if b.get("p10") is not None:
        s += f"; 10-90 %: {_num(b['p10'], scale, fmt)} to {_num(b['p90'], scale, fmt)}"
    return s + ")" + u


def run_lines(block: dict) -> list[str]:
    """The run's ensemble table for the terminal."""
    lines = [f"  ensemble: {block['evaluated']} of {block['members']} members of "
             f"{block['source']} (median (min to max"
             + ("; 10-90 %" if block["evaluated"] >= MIN_MEMBERS_FOR_DECILES else "")
             + ")), best fit beside"]
    for f in block["failed"]:
        lines.append(f"    member {f['member']} failed: {f['error']}")
    lines.append(f"  {'group':<16} {'quantity':<10} {'best fit':>10}  band")
    for g, qs in block["groups"].items():
        for key, label, scale, unit in QUANTITIES:
            q = qs[key]
            lines.append(f"  {g:<16} {label:<10} "
                         f"{_num(q['best'], scale):>10}  {band_text(q, scale=scale, unit=unit)}")
    ih = block["inspection_interval_h"]
    sb = block["interval_set_by"]
    lines.append(f"  inspection interval: best fit {_num(ih['best'], fmt=',.0f')} h (set by "
                 f"{sb['best'] or '-'}); ensemble {band_text(ih, fmt=',.0f', unit='h')}, set by "
                 + ", ".join(f"{c} in {k} of {block['evaluated']}"
                             for c, k in sb["members"].items()))
    return lines


def compare_lines(block: dict) -> list[str]:
    """The comparison's paired ensemble changes for the terminal."""
    from combviz.report.compare import GROUP_QUANTITIES

    words = {q[0]: q[5] for q in GROUP_QUANTITIES}
    words["rubbing_velocity_m_s"] = words["mean_rubbing_velocity_m_s"]
    words["slip_velocity_m_s"] = words["mean_slip_velocity_m_s"]
    words["load_n"], words["lv_w"] = words["mean_load_n"], words["mean_lv_w"]
    n = block["evaluated"]
    lines = [f"  ensemble: paired change B vs A over {n} of {block['members']} members of "
             f"{block['source']}: median % (min to max)"]
    for f in block["failed"]:
        lines.append(f"    member {f['member']} failed: {f['error']}")
    for g, qs in block["groups"].items():
        for key, label, *_ in QUANTITIES:
            p = qs[key]
            more, less = words[key]
            lines.append(f"  {g:<16} {label:<10} "
                         f"{band_text(p['change_pct'], fmt='+.1f', unit='%'):<26}  "
                         f"{direction_text(p, n, more, less)}")
    p = block["inspection_interval_h"]
    lines.append(f"  inspection interval: {band_text(p['change_pct'], fmt='+.1f', unit='%')}  "
                 f"{direction_text(p, n, 'longer interval', 'shorter interval')}")
    return lines
