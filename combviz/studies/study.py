"""Study files: which session, which design or operating values (by key path) vary and how,
and, for ``combviz optimize``, what to minimize or maximize under which constraints.

A study (TOML)::

    name = "stops_sweep"                 # optional (default: the file's stem)
    description = "..."
    session = "ms9e_baseline.toml"       # relative to the study file
    design = "grid"                      # grid (full factorial) | lhs (Latin hypercube) | mc
    n = 20                               # points of an lhs or mc design
    seed = 1                             # lhs and mc draws are reproducible
    run = { duration_s = 0.4 }           # run settings of every evaluation (over the session's)
    overrides = { "hula.lost_preload_n" = 30.0 }   # fixed overrides of every evaluation

    [parameters."stops.x_m"]             # any key path of the session's design
    levels = [0.06, 0.10, "16 cm"]       # grid levels (or min, max and n_levels)
    min = 0.05                           # bounds: lhs, optimize (and n_levels for a grid)
    max = 0.25
    log = false                          # levels / samples evenly spaced in log(value)
    keys = ["stops.x_m"]                 # the value is written to each of these key paths
    label = "liner-stop axial location"  # for tables and charts
    distribution = "normal"              # mc: normal | uniform | triangular
    mean = 0.0                           # normal: mean, std (min, max truncate it)
    std = 1e-4                           # triangular: min, mode, max; uniform: min, max
    deviation = false                    # mc: the draw is added to the session's value

    [objective]                          # optimize
    quantity = "inspection_interval_h"   # or max_lv_w, max_wear_rate_mm3_per_h, max_depth_ratio,
    sense = "maximize"                   # min_hours_to_limit, groups.G.Q, components.C.Q
    groups = ["nozzle_liner"]            # optional: the groups a max_* aggregate runs over

    [[constraints]]                      # optimize: feasible when min <= quantity <= max
    quantity = "groups.liner_stops.lv_w"
    max = 3.0

    [optimizer]                          # scipy.optimize.differential_evolution
    popsize = 4                          # population = popsize x parameters, evaluated in parallel
    maxiter = 4
    seed = 1

    interval_h = 8000                    # uq: inspection interval the probabilities are taken at

A bare number is SI in the unit the key's name states (``_m``, ``_n``, ``_rad``...); a string
may carry any unit ("0.25 mm", "13 deg", "37.5 lbf"), or give ``unit`` for the key.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from combviz.errors import InputError
from combviz.design.load import (
    load_session,
    read_toml,
    set_by_path,
    validation_to_input_error,
)
from combviz.studies.evaluate import absolute_session, session_from_raw
from combviz.units import to_si

Number = float | str

# ---------------------------------------------------------------------- sizing (issue 25)
# A study is sized from its file before anything is built: the file's bytes before it is
# parsed, the points from the parsed TOML before a level is converted, then the work (points x
# steps x contacts) and the memory of the parent process (every point's task is held twice,
# pickled, by the Dask client and the scheduler, and its record once) from the first point.
MAX_STUDY_BYTES = 250_000  # a study file (the shipped ones are under 2 kB; read in < 1 s)
MAX_POINTS = 100_000  # points (grid: the product of the level counts; lhs, mc: n; optimize:
#                       1 + popsize x parameters x (maxiter + 1) evaluations)
MAX_CONTACT_STEPS = 1e12  # points x time steps of a point x contacts of the design
MAX_MEMORY_BYTES = 4e9  # points x (2 x the pickled task + RECORD_BYTES)
RECORD_BYTES = 8_000  # a stored record (the MS9E's is about 5 kB) with its Python objects


def _count(x) -> int | None:
    return x if isinstance(x, int) and not isinstance(x, bool) and x >= 0 else None


def raw_points(raw: dict) -> tuple[int, str]:
    """(points, the key that sets them) of a parsed study file, from its level counts or n
    alone (nothing converted or materialized); shapes pydantic will refuse count as 1."""
    params = raw.get("parameters") if isinstance(raw.get("parameters"), dict) else {}
    for name, spec in params.items():
        levels = spec.get("levels") if isinstance(spec, dict) else None
        if isinstance(levels, list) and len(levels) > MAX_POINTS:
            return len(levels), f'parameters."{name}".levels'
    design = raw.get("design", "grid")
    if design in ("lhs", "mc"):
        return _count(raw.get("n")) or 1, "n"
    total, most, key = 1, 0, "parameters"
    for name, spec in params.items():
        if not isinstance(spec, dict):
            continue
        levels = spec.get("levels")
        k = len(levels) if isinstance(levels, list) else (_count(spec.get("n_levels")) or 1)
        total *= max(k, 1)
        if k > most:
            most, key = k, f'parameters."{name}".' + (
                "levels" if isinstance(levels, list) else "n_levels")
    return total, key


def _size_error(file, what: str, key: str, expected: str) -> InputError:
    return InputError(what, file=str(file), key=key, expected=expected)


def check_points(points: int, key: str, *, file, how: str = "points") -> None:
    if points > MAX_POINTS:
        raise _size_error(file, f"the study has {points:,} {how}, more than the limit of "
                                f"{MAX_POINTS:,} (docs/studies.md, Sizing)", key,
                          f"at most {MAX_POINTS:,} {how}: change {key}")


def check_size(points: int, *, steps: int, contacts: int, task_bytes: int, file,
               key: str, how: str = "points") -> dict:
    """Refuse a study whose points, work or memory exceed the limits; returns the estimate."""
    check_points(points, key, file=file, how=how)
    work = float(points) * steps * contacts
    mem = float(points) * (2 * task_bytes + RECORD_BYTES)
    est = {"points": points, "steps_per_point": steps, "contacts": contacts,
           "contact_steps": work, "memory_bytes": mem}
    line = (f"{points:,} {how} x {steps:,} steps x {contacts} contacts = {work:.3g} "
            f"contact-steps, about {mem / 1e9:.2g} GB held by the study's process")
    if work > MAX_CONTACT_STEPS:
        raise _size_error(file, f"the study is too large: {line}; the limit is "
                                f"{MAX_CONTACT_STEPS:.0e} contact-steps (docs/studies.md, Sizing)",
                          key, f"fewer {how} ({key}) or a shorter run (run.duration_s)")
    if mem > MAX_MEMORY_BYTES:
        raise _size_error(file, f"the study is too large: {line}; the limit is "
                                f"{MAX_MEMORY_BYTES / 1e9:.0f} GB (docs/studies.md, Sizing)",
                          key, f"fewer {how} ({key})")
    return est

# unit of a key from its name's suffix (the README convention), longest suffix first
_SUFFIX_UNITS = [
    ("_n_s_per_m", "N*s/m"), ("_n_m_per_rad", "N*m/rad"), ("_n_per_m", "N/m"),
    ("_kg_m2", "kg*m**2"), ("_m_s2", "m/s**2"), ("_m_s", "m/s"), ("_n_m", "N*m"),
    ("_m2", "m**2"), ("_rad", "rad"), ("_kg", "kg"), ("_pa", "Pa"), ("_hz", "Hz"),
    ("_m", "m"), ("_n", "N"), ("_s", "s"), ("_k", "K"), ("_ratio", ""), ("_fraction", ""),
    ("_hours", "hour"), ("_h", "hour"),
]


def key_unit(key: str) -> str | None:
    """The SI unit a key path's name states (None when its name states none)."""
    parts = [p for p in key.split(".") if not p.isdigit()]
    last = parts[-1] if parts else key
    for suffix, unit in _SUFFIX_UNITS:
        if last.endswith(suffix):
            return unit
    return None


class _Strict(BaseModel):
    # no NaN or infinite float anywhere in a study (as in a design: combviz.design.model.Strict)
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ParameterSpec(_Strict):
    levels: list[Number] | None = None
    min: Number | None = None
    max: Number | None = None
    n_levels: int | None = Field(None, ge=2, le=100)
    log: bool = False
    keys: list[str] | None = None
    label: str = ""
    unit: str | None = None
    note: str = ""
    distribution: Literal["normal", "uniform", "triangular"] | None = None
    mean: Number | None = None
    std: Number | None = None
    mode: Number | None = None
    deviation: bool = False


class ObjectiveSpec(_Strict):
    quantity: str
    sense: Literal["minimize", "maximize"] = "minimize"
    groups: list[str] | None = None
    note: str = ""


class ConstraintSpec(_Strict):
    quantity: str
    min: float | None = None
    max: float | None = None
    groups: list[str] | None = None
    note: str = ""


class OptimizerSpec(_Strict):
    method: Literal["differential_evolution"] = "differential_evolution"
    popsize: int = Field(4, ge=2, le=100)
    maxiter: int = Field(4, ge=1, le=1000)
    seed: int = 1
    tol: float = Field(0.01, ge=0)
    mutation: float | tuple[float, float] = (0.5, 1.0)
    recombination: float = Field(0.7, ge=0, le=1)


class StudySpec(_Strict):
    name: str = ""
    description: str = ""
    session: str
    design: Literal["grid", "lhs", "mc"] = "grid"
    n: int | None = Field(None, ge=1, le=100000)
    seed: int = 1
    run: dict[str, Any] = Field(default_factory=dict)
    overrides: dict[str, Any] = Field(default_factory=dict)
    parameters: dict[str, ParameterSpec]
    objective: ObjectiveSpec | None = None
    constraints: list[ConstraintSpec] = Field(default_factory=list)
    optimizer: OptimizerSpec = OptimizerSpec()
    interval_h: float | None = Field(None, gt=0)


@dataclass(frozen=True)
class Parameter:
    """One varied value, in SI."""

    name: str
    keys: tuple[str, ...]
    label: str
    unit: str
    levels: tuple[float, ...] | None
    lo: float | None
    hi: float | None
    log: bool
    distribution: str | None
    mean: float | None
    std: float | None
    mode: float | None
    deviation: bool
    base: float | None  # the session's value (for deviations and the baseline)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, float(u)))
        assert self.lo is not None and self.hi is not None
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    def to_unit(self, x: float) -> float:
        assert self.lo is not None and self.hi is not None
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)


@dataclass(frozen=True)
class Point:
    id: str
    index: int
    values: dict[str, float]  # parameter name -> SI value


@dataclass
class Study:
    path: Path
    name: str
    description: str
    session_path: Path
    session_raw: dict  # absolute paths
    design: str
    n: int | None
    seed: int
    run: dict
    overrides: dict
    parameters: list[Parameter]
    objective: ObjectiveSpec | None
    constraints: list[ConstraintSpec]
    optimizer: OptimizerSpec
    interval_h: float
    token: str = ""
    spec: StudySpec | None = field(default=None, repr=False)
    sizing: dict = field(default_factory=dict)  # steps, contacts, task_bytes (check_size)

    # ------------------------------------------------------------------ points
    def overrides_of(self, values: dict[str, float]) -> dict:
        o = dict(self.overrides)
        for p in self.parameters:
            if p.name in values:
                for k in p.keys:
                    o[k] = values[p.name]
        return o

    def point(self, index: int, values: dict[str, float], prefix: str = "p") -> Point:
        return Point(point_id(self.token, values, index=index, prefix=prefix), index,
                     {k: float(v) for k, v in values.items()})

    def task(self, overrides: dict) -> dict:
        return {"session": self.session_raw, "overrides": overrides, "run": self.run,
                "name": self.session_path.stem,
                "label": f"{self.session_path} (point of study {self.path})"}

    def points(self, design: str | None = None) -> list[Point]:
        """The points of the study's design (grid, lhs or mc)."""
        design = design or self.design
        if design == "grid":
            levels = []
            for p in self.parameters:
                if p.levels is None:
                    raise InputError("a grid needs levels (or min, max and n_levels)",
                                     file=str(self.path), key=f'parameters."{p.name}".levels')
                levels.append(p.levels)
            rows = list(itertools.product(*levels))
        elif design == "lhs":
            from scipy.stats import qmc

            for p in self.parameters:
                if p.lo is None or p.hi is None:
                    raise InputError("a Latin hypercube needs min and max", file=str(self.path),
                                     key=f'parameters."{p.name}"')
            u = qmc.LatinHypercube(d=len(self.parameters), seed=self.seed).random(self._n())
            rows = [tuple(p.from_unit(x) for p, x in zip(self.parameters, r, strict=True))
                    for r in u]
        else:
            rows = self._mc_rows()
        return [self.point(i, dict(zip((p.name for p in self.parameters), r, strict=True)))
                for i, r in enumerate(rows)]

    def _n(self) -> int:
        if self.n is None:
            raise InputError(f"a {self.design} design needs the number of points",
                             file=str(self.path), key="n", expected="n = a positive integer")
        return self.n

    def _mc_rows(self) -> list[tuple]:
        from scipy import stats

        n = self._n()
        rng = np.random.default_rng(self.seed)
        cols = []
        for p in self.parameters:
            if p.distribution == "normal":
                lo = -np.inf if p.lo is None else (p.lo - p.mean) / p.std
                hi = np.inf if p.hi is None else (p.hi - p.mean) / p.std
                x = stats.truncnorm.rvs(lo, hi, loc=p.mean, scale=p.std, size=n, random_state=rng)
            elif p.distribution == "uniform":
                x = rng.uniform(p.lo, p.hi, size=n)
            elif p.distribution == "triangular":
                x = rng.triangular(p.lo, p.mode, p.hi, size=n)
            else:
                raise InputError("a Monte Carlo design needs a distribution for every parameter",
                                 file=str(self.path), key=f'parameters."{p.name}".distribution',
                                 expected="normal, uniform or triangular")
            if p.deviation:
                x = x + (p.base or 0.0)
            cols.append(np.asarray(x, float))
        return [tuple(float(c[i]) for c in cols) for i in range(n)]

    def baseline_values(self) -> dict[str, float] | None:
        """The session's own value of every parameter (None if one has no numeric value)."""
        vals = {}
        for p in self.parameters:
            if p.base is None:
                return None
            vals[p.name] = p.base
        return vals


def point_id(token: str, values: dict[str, float], *, index: int | None = None,
             prefix: str = "p") -> str:
    """A point's id: its index (when it has one) and a hash of the study and the values, so a
    changed study never reuses a stored result."""
    h = hashlib.sha1((token + json.dumps({k: float(v) for k, v in sorted(values.items())},
                                         sort_keys=True)).encode()).hexdigest()[:10]
    return f"{prefix}{index:05d}-{h}" if index is not None else f"{prefix}-{h}"


def get_by_path(raw: dict, key: str):
    node: Any = raw
    for part in key.split("."):
        if isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        elif isinstance(node, dict) and part in node:
            node = node[part]
        else:
            return None
    return node


def _si(value, unit: str | None, *, file: Path, key: str) -> float:
    if isinstance(value, str) and unit is None:
        raise InputError("cannot tell the unit of this key from its name", file=str(file), key=key,
                         value=value, expected="a plain SI number, or give unit = \"...\"")
    try:
        x = to_si(value, unit or "")
    except ValueError as exc:
        raise InputError(str(exc), file=str(file), key=key, value=value) from None
    if not math.isfinite(x):
        raise InputError("expected a finite number", file=str(file), key=key, value=value)
    return x


def _base_value(cur, unit: str | None) -> float | None:
    """The session's value of a key as one number (a list of equal values, e.g. the same
    clearance on every stop, counts as that value)."""
    if isinstance(cur, list) and cur and all(c == cur[0] for c in cur):
        cur = cur[0]
    if isinstance(cur, int | float | str) and not isinstance(cur, bool):
        try:
            return to_si(cur, unit or "")
        except ValueError:
            return None
    return None


def _parameter(name: str, spec: ParameterSpec, *, file: Path, design_raw: dict,
               task_base: dict) -> Parameter:
    k = f'parameters."{name}"'
    keys = tuple(spec.keys or [name])
    if not keys or not all(isinstance(x, str) and x for x in keys):
        raise InputError("keys must be a list of design key paths", file=str(file), key=f"{k}.keys")
    unit = spec.unit if spec.unit is not None else key_unit(keys[0])

    def conv(attr):
        v = getattr(spec, attr)
        return None if v is None else _si(v, unit, file=file, key=f"{k}.{attr}")

    lo, hi, mean, std, mode = (conv(a) for a in ("min", "max", "mean", "std", "mode"))
    levels = None
    if spec.levels is not None:
        if not spec.levels:
            raise InputError("levels is empty", file=str(file), key=f"{k}.levels")
        levels = tuple(_si(v, unit, file=file, key=f"{k}.levels[{i}]")
                       for i, v in enumerate(spec.levels))
    if lo is not None and hi is not None and not lo < hi:
        raise InputError("expected min < max", file=str(file), key=k, value=[spec.min, spec.max])
    if spec.log and ((lo is not None and lo <= 0) or (levels and min(levels) <= 0)):
        raise InputError("a log parameter needs positive values", file=str(file), key=k)
    if levels is None and spec.n_levels and lo is not None and hi is not None:
        levels = tuple(np.geomspace(lo, hi, spec.n_levels) if spec.log
                       else np.linspace(lo, hi, spec.n_levels))
    d = spec.distribution
    if d == "normal" and (mean is None or std is None or std <= 0):
        raise InputError("a normal distribution needs mean and std > 0", file=str(file), key=k)
    if d in ("uniform", "triangular") and (lo is None or hi is None):
        raise InputError(f"a {d} distribution needs min and max", file=str(file), key=k)
    if d == "triangular" and (mode is None or not lo <= mode <= hi):
        raise InputError("a triangular distribution needs min <= mode <= max", file=str(file),
                         key=k)
    if d == "normal" and lo is not None and hi is not None and not lo < hi:
        raise InputError("expected min < max", file=str(file), key=k)
    # the key paths must exist in the session's design: set, or accepted by the loader
    base = None
    for key in keys:
        cur = get_by_path(design_raw, key)
        if cur is None:
            trial = levels[0] if levels else next(
                (x for x in (lo, mean, hi) if x is not None), None)
            if trial is None:
                raise InputError("give levels, min and max, or a distribution", file=str(file),
                                 key=k)
            try:
                set_by_path(copy.deepcopy(design_raw), key, trial, file=file)
                session_from_raw(task_base, {key: trial}, None, label=str(file), install=False)
            except InputError as exc:
                raise InputError(f"not a usable key path of the session's design ({exc.detail})",
                                 file=str(file), key=k, value=key,
                                 expected="a design key path, e.g. 'stops.x_m' or "
                                          "'misalignment.tp_bore_offset_m.1'") from None
        elif base is None:
            base = _base_value(cur, unit)
    if base is None and spec.deviation:
        raise InputError("deviation = true needs a numeric value of the key in the session",
                         file=str(file), key=f"{k}.deviation")
    return Parameter(name, keys, spec.label or name, unit or "", levels, lo, hi, spec.log, d, mean,
                     std, mode, spec.deviation, base)


def load_study(path: str | Path) -> Study:
    """Read and check a study file: every problem is one InputError naming the file and key."""
    path = Path(path)
    try:
        size = path.stat().st_size if path.is_file() else None
    except OSError:
        size = None
    if size is not None and size > MAX_STUDY_BYTES:  # before it is parsed
        raise InputError(f"is {size:,} bytes, too large for a study file", file=str(path),
                         expected=f"a study file of at most {MAX_STUDY_BYTES:,} bytes (give "
                                  "levels as min, max and n_levels, or an lhs design)")
    raw = read_toml(path)
    n_raw, n_key = raw_points(raw)
    check_points(n_raw, n_key, file=path)  # before any level is converted or a point made
    try:
        spec = StudySpec.model_validate(raw)
    except ValidationError as exc:
        raise validation_to_input_error(exc, file=path, model=StudySpec) from None
    spath = Path(spec.session)
    if not spath.is_absolute():
        spath = path.parent / spath
    if not spath.exists():
        raise InputError("session not found", file=str(path), key="session", value=spec.session,
                         expected="a session file (relative to the study file)")
    sess = load_session(spath, install=False)  # validation only: the points settle when they run
    sraw = absolute_session(read_toml(spath), spath.parent)
    if not spec.parameters:
        raise InputError("no parameters", file=str(path), key="parameters",
                         expected='[parameters."key.path"] tables')
    task_base = copy.deepcopy(sraw)
    if spec.run:
        task_base.setdefault("run", {}).update(spec.run)
    try:  # the study's run settings and fixed overrides must give a valid session
        point_sess = session_from_raw(task_base, spec.overrides, None, label=str(path),
                                      install=False)
    except InputError as exc:
        raise InputError(exc.detail, file=str(path), key=exc.key, value=exc.value,
                         expected=exc.expected) from None
    params = [_parameter(n, s, file=path, design_raw=sess.raw_design,
                         task_base=task_base) for n, s in spec.parameters.items()]
    if spec.design in ("lhs", "mc") and spec.n is None:
        raise InputError(f"a {spec.design} design needs the number of points", file=str(path),
                         key="n", expected="n = a positive integer")
    token = hashlib.sha1(json.dumps([sraw, spec.run, spec.overrides, [p.keys for p in params]],
                                    sort_keys=True, default=str).encode()).hexdigest()[:12]
    interval = spec.interval_h if spec.interval_h is not None else float(sess.run.service_h)
    import pickle

    task = {"session": sraw, "overrides": dict(spec.overrides), "run": dict(spec.run)}
    sizing = {"steps": max(1, math.ceil(point_sess.run.duration_s / point_sess.run.dt_s)),
              "contacts": max(1, len(point_sess.design.contacts)),
              "task_bytes": len(pickle.dumps(task))}
    check_size(n_raw, file=path, key=n_key, **sizing)
    return Study(sizing=sizing, path=path, name=spec.name or path.stem,
                 description=spec.description,
                 session_path=spath, session_raw=sraw, design=spec.design, n=spec.n,
                 seed=spec.seed, run=dict(spec.run), overrides=dict(spec.overrides),
                 parameters=params, objective=spec.objective, constraints=list(spec.constraints),
                 optimizer=spec.optimizer, interval_h=interval, token=token, spec=spec)


# ---------------------------------------------------------------------- quantities


def quantity(figs: dict, name: str, groups: list[str] | None = None) -> float | None:
    """A number from a point's figures: a path ("inspection_interval_h",
    "groups.hula_side.hours_to_limit", "components.nozzle.wear_depth_mm") or an aggregate over
    groups (max_lv_w, max_wear_rate_mm3_per_h, min_hours_to_limit) or components
    (max_depth_ratio: the largest depth at the service hours over its limit, depth under the
    design's wear.depth_basis)."""
    if figs.get("error"):
        return None
    gs = {g: v for g, v in (figs.get("groups") or {}).items() if groups is None or g in groups}

    def agg(fn, vals):
        vals = [v for v in vals if isinstance(v, int | float) and not math.isnan(v)]
        return fn(vals) if vals else None

    if name == "max_lv_w":
        return agg(max, [v.get("lv_w") for v in gs.values()])
    if name == "max_wear_rate_mm3_per_h":
        return agg(max, [v.get("wear_rate_mm3_per_h") for v in gs.values()])
    if name == "min_hours_to_limit":
        return agg(min, [v.get("hours_to_limit") for v in gs.values()])
    if name == "max_depth_ratio":
        return agg(max, [c["wear_depth_mm"] / c["limit_mm"]
                         for c in (figs.get("components") or {}).values()
                         if c.get("limit_mm") and c.get("wear_depth_mm") is not None])
    v = get_by_path(figs, name)
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None


QUANTITY_HELP = ("inspection_interval_h, max_lv_w, max_wear_rate_mm3_per_h, min_hours_to_limit, "
                 "max_depth_ratio, groups.GROUP.(lv_w|load_n|slip_velocity_m_s|"
                 "rubbing_velocity_m_s|"
                 "wear_rate_mm3_per_h|wear_depth_mm|hours_to_limit), "
                 "components.COMPONENT.(hours_to_limit|wear_depth_mm|"
                 "worst_junction_hours_to_limit|worst_junction_wear_depth_mm)")

_AGGREGATES = {"inspection_interval_h", "max_lv_w", "max_wear_rate_mm3_per_h",
               "min_hours_to_limit", "max_depth_ratio"}
_GROUP_Q = {"lv_w", "load_n", "slip_velocity_m_s", "rubbing_velocity_m_s", "wear_rate_mm3_per_h",
            "wear_depth_mm",
            "max_wear_depth_mm", "limit_mm", "hours_to_limit"}
_COMP_Q = {"hours_to_limit", "wear_depth_mm", "limit_mm", "worst_junction_wear_depth_mm",
           "worst_junction_hours_to_limit"}


def check_quantity(study: Study, name: str, key: str) -> None:
    parts = name.split(".")
    ok = name in _AGGREGATES or (
        len(parts) == 3 and ((parts[0] == "groups" and parts[2] in _GROUP_Q)
                             or (parts[0] == "components" and parts[2] in _COMP_Q)))
    if not ok:
        raise InputError("unknown quantity", file=str(study.path), key=key, value=name,
                         expected=QUANTITY_HELP)


def study_owner(study, out_dir, *, force: bool = False) -> dict:
    """check_dir's arguments for the folder of ``study`` (a sweep's, an optimization's, a
    Monte Carlo's): its owner is the study file; without --out the folder comes from the
    study's ``name``."""
    from combviz.outdir import session_owner

    return {"owner": session_owner(study.path, study.name, role="study file"),
            "force": force, "key": "--out" if out_dir else "name",
            "file": None if out_dir else study.path}
