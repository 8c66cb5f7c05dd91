"""``combviz calibrate``: fit declared free parameters of a session to target loads and
rubbing velocities (scipy.optimize.least_squares), and write the calibrated session.

Targets file (TOML)::

    [targets.nozzle_liner]            # a contact group of the design
    mean_load_n = "36.5 lbf"
    mean_rubbing_velocity_m_s = "0.091 in/s"
    weights = { mean_rubbing_velocity_m_s = 2.0 }   # optional, default 1

    [parameters."hula.lost_preload_n"]     # any design key path (list items: ".1")
    min = 0.0
    max = 80.0
    initial = 20.0                      # optional: default the session's value
    log = false                         # optional: fit log(value) (stiffnesses)

    [settings]
    max_evaluations = 200               # local least-squares runs
    global_samples = 0                  # optional Latin-hypercube runs first (seeded, reproducible)
    global_radius = 0.25                # their half-width in the unit box of the bounds
    robust = [{ "operating_point.dynamic_pressure.harmonics.0.frequency_hz" = 174.0 }]
                                        # optional perturbed operating points: residuals at each
                                        # count too, so the fit is not a knife-edge (stick-slip)
    select = "sum_of_squares"           # or "max": keep the parameter set with the smallest
                                        # largest |residual| (least squares still searches)
    fd_step = 0.03                      # finite-difference step in the unit box
    run = { duration_s = 0.3, ramp_s = 0.08, steady_window_s = 0.1 }   # runs during the fit

Group values are those of the run summary: a junction's load is the sum over its
sub-contacts, its rubbing velocity L*V / L; a group's value is the mean over its junctions.
Residuals are relative: (model - target) / target.  The calibrated session has the fitted
values as overrides (on top of the session's own) and the fit residuals in [calibration].
"""

from __future__ import annotations

import copy
import math
import os
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import tomli_w

from combviz.errors import CombvizError, InputError
from combviz.fileio import atomic_write_text
from combviz.spec.load import load_session, read_toml, set_by_path
from combviz.studies.evaluate import group_values
from combviz.studies.evaluate import session_with as _session_with
from combviz.studies.study import get_by_path
from combviz.units import to_si

QUANTITIES = {"mean_load_n": "N", "mean_rubbing_velocity_m_s": "m/s"}


@dataclass(frozen=True)
class Parameter:
    key: str
    keys: tuple[str, ...]  # the design key paths the value is written to
    lo: float
    hi: float
    initial: float
    log: bool

    def to_unit(self, x: float) -> float:
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, float(u)))
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)


@dataclass(frozen=True)
class Targets:
    values: dict[tuple[str, str], float]  # (group, quantity) -> SI value
    parameters: list[Parameter]
    max_evaluations: int
    run: dict
    path: Path
    weights: dict | None = None
    global_samples: int = 0
    global_radius: float = 0.25
    seed: int = 1
    fd_step: float = 0.03
    # perturbed operating points (extra overrides each); the fit minimises the residuals at the
    # nominal point and at every one of these, so it cannot settle on a stick-slip cliff
    robust: tuple[dict, ...] = ()
    select: str = "sum_of_squares"  # or "max": how the best parameter set seen is chosen


def read_targets(path: Path, session_raw: dict | None = None) -> Targets:
    path = Path(path)
    raw = read_toml(path)
    unknown = set(raw) - {"targets", "parameters", "settings", "name", "description", "source"}
    if unknown:
        raise InputError("unknown key", file=str(path), key=sorted(unknown)[0],
                         expected="targets, parameters, settings, name, description, source")
    values = {}
    weights = {}
    for group, qs in (raw.get("targets") or {}).items():
        if not isinstance(qs, dict):
            raise InputError("expected a table of quantities", file=str(path), key=f"targets.{group}")
        qs = dict(qs)
        for q, w in (qs.pop("weights", None) or {}).items():
            if q not in QUANTITIES or not isinstance(w, int | float) or w <= 0:
                raise InputError("a weight is a positive number per target quantity", file=str(path),
                                 key=f"targets.{group}.weights.{q}", value=w)
            weights[(group, q)] = float(w)
        for q, v in qs.items():
            if q not in QUANTITIES:
                raise InputError("unknown target quantity", file=str(path), key=f"targets.{group}.{q}",
                                 expected=f"one of {sorted(QUANTITIES)}")
            try:
                val = to_si(v, QUANTITIES[q])
            except ValueError as exc:
                raise InputError(str(exc), file=str(path), key=f"targets.{group}.{q}", value=v) from None
            if val <= 0:
                raise InputError("a target must be positive", file=str(path), key=f"targets.{group}.{q}",
                                 value=v)
            values[(group, q)] = val
    if not values:
        raise InputError("no targets", file=str(path), key="targets", expected="[targets.GROUP] tables")
    params = []
    for key, spec in (raw.get("parameters") or {}).items():
        k = f"parameters.\"{key}\""
        if not isinstance(spec, dict) or "min" not in spec or "max" not in spec:
            raise InputError("a parameter needs min and max", file=str(path), key=k)
        extra = set(spec) - {"min", "max", "initial", "log", "unit", "note", "keys"}
        if extra:
            raise InputError("unknown key", file=str(path), key=f"{k}.{sorted(extra)[0]}",
                             expected="min, max, initial, log, unit, note, keys")
        keys = spec.get("keys", [key])
        if not isinstance(keys, list) or not keys or not all(isinstance(x, str) for x in keys):
            raise InputError("keys must be a list of design key paths", file=str(path), key=f"{k}.keys")
        unit = spec.get("unit", "")
        try:
            lo, hi = (to_si(spec[b], unit) for b in ("min", "max"))
            init = spec.get("initial")
            if init is None and session_raw is not None:
                cur = get_by_path(session_raw, keys[0])
                init = cur if isinstance(cur, int | float | str) else None
            init = to_si(init, unit) if init is not None else 0.5 * (lo + hi)
        except ValueError as exc:
            raise InputError(str(exc), file=str(path), key=k) from None
        log = bool(spec.get("log", False))
        if not lo < hi or (log and lo <= 0):
            raise InputError("expected min < max (and min > 0 for log)", file=str(path), key=k,
                             value=[lo, hi])
        params.append(Parameter(key, tuple(keys), lo, hi, min(max(init, lo), hi), log))
    if not params:
        raise InputError("no free parameters", file=str(path), key="parameters",
                         expected='[parameters."key.path"] tables with min and max')
    st = raw.get("settings") or {}
    robust = st.get("robust", [])
    if not isinstance(robust, list) or not all(isinstance(r, dict) and r for r in robust):
        raise InputError("robust is a list of override tables (design key path = value)",
                         file=str(path), key="settings.robust", value=robust,
                         expected='[{ "operating_point.dynamic_pressure.harmonics.0.frequency_hz" = 174.0 }]')
    select = st.get("select", "sum_of_squares")
    if select not in ("sum_of_squares", "max"):
        raise InputError("unknown selection", file=str(path), key="settings.select", value=select,
                         expected='"sum_of_squares" (default) or "max"')
    free = {k for p in params for k in p.keys}
    for j, member in enumerate(robust):  # whether each key applies is checked by calibrate()
        for key in member:
            if key in free:
                raise InputError("a robust point may not set a free parameter", file=str(path),
                                 key=f"settings.robust.{j}.{key}")
    return Targets(values, params, int(st.get("max_evaluations", 200)), dict(st.get("run") or {}), path,
                   weights={k: weights.get(k, 1.0) for k in values},
                   global_samples=int(st.get("global_samples", 0)),
                   global_radius=float(st.get("global_radius", 0.25)), seed=int(st.get("seed", 1)),
                   fd_step=float(st.get("fd_step", 0.03)), robust=tuple(dict(r) for r in robust),
                   select=select)


def _evaluate(args) -> dict:
    """Run one parameter set (in a worker process); returns group values or an error."""
    session_path, overrides, run = args
    from combviz.engine.sim import simulate

    try:
        sess = _session_with(session_path, overrides, run)
        res = simulate(sess.design, design_file=str(sess.design_path))
        return {"groups": group_values(res), "steady": res.steady()}
    except CombvizError as exc:
        return {"error": str(exc)}


def calibrate(session_path: str | Path, targets_path: str | Path, out_path: str | Path, *,
              workers: int | None = None, progress: Callable[[str], None] | None = None) -> dict:
    from scipy.optimize import least_squares

    session_path = Path(session_path)
    sess = load_session(session_path)
    raw_session = read_toml(session_path)
    tg = read_targets(targets_path, sess.raw_design)
    for p in tg.parameters:  # every table on each key path must exist in the session's design
        for key in p.keys:
            set_by_path(copy.deepcopy(sess.raw_design), key, p.initial, file=Path(targets_path))
    for j, mb in enumerate(tg.robust):  # a bad robust point is an input error now, not a failed run
        try:
            _session_with(session_path, mb, tg.run)
        except InputError as exc:
            raise InputError(f"this override does not apply to {session_path}: {exc}",
                             file=str(targets_path), key=f"settings.robust.{j}", value=mb) from None
    base_over = dict(raw_session.get("overrides") or {})
    keys = list(tg.values)
    target = np.array([tg.values[k] for k in keys])
    weight = np.array([(tg.weights or {}).get(k, 1.0) for k in keys])
    workers = workers or min(2, os.cpu_count() or 1)
    evals = {"n": 0}
    history = []
    t0 = time.perf_counter()

    def over_of(u) -> dict:
        o = dict(base_over)
        for p, ui in zip(tg.parameters, u, strict=True):
            for key in p.keys:
                o[key] = p.from_unit(ui)
        return o

    def residual_of(result) -> np.ndarray:
        if "error" in result:
            return np.full(len(keys), 10.0)
        g = result["groups"]
        model = np.array([g.get(grp, {}).get(q, 0.0) for grp, q in keys])
        return (model - target) / target

    pool = ProcessPoolExecutor(max_workers=workers) if workers > 1 else None

    members = [{}, *tg.robust]  # the nominal point first
    weight = np.tile(weight, len(members))

    def score(res: np.ndarray):
        """How good a residual vector is: the weighted sum of squares, or with select = "max"
        the largest weighted |residual| first (the criterion 'every target within x %')."""
        ss = float(np.sum((res * weight) ** 2))
        return (float(np.max(np.abs(res * weight))), ss) if tg.select == "max" else ss

    def run_many(us: list) -> list[np.ndarray]:
        args = [(session_path, {**over_of(u), **mb}, tg.run) for u in us for mb in members]
        results = list(pool.map(_evaluate, args)) if pool else [_evaluate(a) for a in args]
        out = []
        for j, u in enumerate(us):
            rs = results[j * len(members):(j + 1) * len(members)]
            evals["n"] += len(members)
            res = np.concatenate([residual_of(r) for r in rs])
            history.append((np.array(u), res, rs[0]))
            out.append(res)
        if progress:
            best = min(history, key=lambda h: score(h[1]))
            progress(f"evaluation {evals['n']}: max |residual| now {np.max(np.abs(out[-1])) * 100:.1f} %, "
                     f"best {np.max(np.abs(best[1])) * 100:.1f} % ({time.perf_counter() - t0:.0f} s)")
        return out

    cache: dict[bytes, np.ndarray] = {}

    def fun(u):
        k = np.round(u, 12).tobytes()
        if k not in cache:
            cache[k] = run_many([u])[0]
        return cache[k] * weight

    step = tg.fd_step

    def jac(u):
        f0 = fun(u)
        pts = []
        for i in range(len(u)):
            up = np.array(u, float)
            up[i] = up[i] + step if up[i] + step <= 1.0 else up[i] - step
            pts.append(up)
        cols = run_many(pts)
        j = np.zeros((len(f0), len(u)))
        for i, (p, f) in enumerate(zip(pts, cols, strict=True)):
            j[:, i] = (f * weight - f0) / (p[i] - u[i])
        return j

    u0 = np.array([p.to_unit(p.initial) for p in tg.parameters])
    if tg.global_samples:
        # global stage: a Latin hypercube around the start (half-width global_radius in the unit
        # box), then the local fit from the best point found
        from scipy.stats import qmc

        lhs = qmc.LatinHypercube(d=len(u0), seed=tg.seed).random(tg.global_samples)
        pts = [np.clip(u0 + tg.global_radius * (2 * x - 1), 0.0, 1.0) for x in lhs]
        run_many([u0, *pts])
        u0 = min(history, key=lambda h: score(h[1]))[0]
    try:
        sol = least_squares(fun, u0, jac=jac, bounds=(0.0, 1.0), x_scale=1.0,
                            max_nfev=max(2, tg.max_evaluations // ((len(u0) + 1) * len(members))),
                            xtol=1e-3, ftol=1e-4)
        # the best parameter set seen (the optimizer's end point is one of them)
        fun(sol.x)
        u_best = min(history, key=lambda h: score(h[1]))[0]
        message = sol.message
    finally:
        if pool:
            pool.shutdown()
    final = _evaluate((session_path, over_of(u_best), tg.run))
    res = residual_of(final)
    robust_res = [residual_of(_evaluate((session_path, {**over_of(u_best), **mb}, tg.run)))
                  for mb in tg.robust]
    robust_table = [{"overrides": mb, "max_abs_residual": float(np.max(np.abs(r)))}
                    for mb, r in zip(tg.robust, robust_res, strict=True)]
    fitted = {key: p.from_unit(ui) for p, ui in zip(tg.parameters, u_best, strict=True) for key in p.keys}
    table = []
    for (grp, q), r in zip(keys, res, strict=True):
        model = final.get("groups", {}).get(grp, {}).get(q)
        table.append({"group": grp, "quantity": q, "target": tg.values[(grp, q)], "model": model,
                      "residual": float(r)})
    report = {
        "session": str(session_path), "targets": str(targets_path), "evaluations": evals["n"],
        "wall_s": time.perf_counter() - t0, "optimizer": f"scipy least_squares (trf): {message}",
        "max_abs_residual": float(np.max(np.abs(res))), "rms_residual": float(np.sqrt(np.mean(res**2))),
        "parameters": {p.key: {"keys": list(p.keys), "value": fitted[p.keys[0]], "min": p.lo,
                               "max": p.hi, "initial": p.initial,
                               "at_bound": bool(min(p.to_unit(fitted[p.keys[0]]),
                                                    1 - p.to_unit(fitted[p.keys[0]])) < 1e-3)}
                       for p in tg.parameters},
        "residuals": table, "steady": final.get("steady"), "error": final.get("error"),
        "robust": robust_table,
    }
    out_path = Path(out_path)
    if tg.run:  # the session runs as the fit did, so its figures are the fitted ones
        raw_session = {**raw_session, "run": {**(raw_session.get("run") or {}), **tg.run}}
    write_calibrated_session(raw_session, session_path, out_path, fitted, report)
    return report


def write_calibrated_session(raw_session: dict, session_path: Path, out_path: Path, fitted: dict,
                             report: dict) -> None:
    out = copy.deepcopy(raw_session)
    design = out.get("design", "")
    dpath = session_path.parent / design
    if dpath.suffix == ".toml" and dpath.exists():  # keep a relative design path valid from out_path
        out["design"] = os.path.relpath(dpath.resolve(), out_path.resolve().parent)
    out.setdefault("overrides", {}).update({k: float(v) for k, v in fitted.items()})
    out["name"] = out_path.stem
    out["calibration"] = {
        "from_session": str(session_path), "targets": report["targets"],
        "max_abs_residual": report["max_abs_residual"], "rms_residual": report["rms_residual"],
        "evaluations": report["evaluations"], "optimizer": report["optimizer"],
        "residuals": [{k: (v if v is not None else "none") for k, v in r.items()} for r in report["residuals"]],
    }
    if report.get("robust"):
        out["calibration"]["robust"] = report["robust"]
    header = (f"# Calibrated by `combviz calibrate` from {session_path} against {report['targets']}\n"
              f"# max |residual| {100 * report['max_abs_residual']:.2f} %, rms "
              f"{100 * report['rms_residual']:.2f} % after {report['evaluations']} runs\n")
    atomic_write_text(out_path, header + tomli_w.dumps(out))
