"""``combviz calibrate``: fit declared free parameters of a session to target loads and
rubbing velocities (scipy.optimize.least_squares), regularized toward physical priors, report
which parameter combinations the targets determine, optionally keep an ensemble of parameter
sets that all fit, and write the calibrated session.

Targets file (TOML)::

    [targets.nozzle_liner]            # a contact group of the design
    mean_load_n = "36.5 lbf"
    mean_slip_velocity_m_s = "0.091 in/s"   # the study's "mean rubbing velocity" (its Archard V)
    weights = { mean_slip_velocity_m_s = 2.0 }   # optional, default 1
    # quantities: mean_load_n; mean_slip_velocity_m_s (the model's L*V_slip / L per junction,
    # the sliding velocity Archard's law takes); mean_rubbing_velocity_m_s (the model's
    # relative velocity of the contact points, elastic stick deflection included: an
    # accelerometer-level reading, not a wear velocity)

    [accelerometers.liner_aft_z]      # an accelerometer of the design: a test's channel
    rms_m_s2 = "0.8 g"                  # RMS of its fluctuation over the steady window
    peak_frequency_hz = 175.0           # its largest spectral peak (Welch, refined on the tone)
    peak_amplitude_m_s2 = "9.5 m/s^2"   # ... and that peak's amplitude (0-to-peak)
    weights = { rms_m_s2 = 2.0 }        # optional, default 1 (g = standard gravity)

    [parameters."hula.lost_preload_n"]     # any design key path (list items: ".1")
    min = 0.0                           # hard bounds of the search
    max = 100.0
    prior = 30.0                        # the physically expected value ...
    prior_min = 10.0                    # ... and range, read as prior +- 2 sigma (a 95 % range;
    prior_max = 50.0                    #     log parameters: in log space, a factor range)
    reason = "the study's 110-159 N imply preload lost from 167 N"   # why (`note` is an alias)
    initial = 20.0                      # optional: default the session's value
    log = false                         # optional: fit log(value) (stiffnesses)
    unit = ""                           # optional unit of min, max, initial, prior*

    [settings]
    max_evaluations = 200               # local least-squares runs (0: no fit, only the report
                                        # at the start values, e.g. of a calibrated session)
    regularization = 0.1                # weight of the prior terms (x - prior) / sigma_prior in
                                        # the residual vector; 0 disables them
    tolerance = 0.10                    # the fit criterion: every |target residual| <= 10 %;
                                        # also the target uncertainty of the identifiability report
    allow_at_bound = false              # true: a parameter fitted within 1 % of a hard bound is a
                                        # warning (recorded) instead of a refusal
    singular_threshold = 0.01           # singular values below this x the largest: numerically 0
    ensemble_budget = 0                 # --ensemble N: parameter sets tried (0: 6 N)
    ensemble_min_distance = 0.5         # members differ by at least this (Euclidean, prior sigmas)
    ensemble_margin = 0.05              # optional: a model that cannot meet the tolerance keeps
                                        # members as good as the best fit target by target:
                                        # |r_i| <= max(tolerance, |r_i of the best fit| + margin)
    global_samples = 0                  # optional Latin-hypercube runs first (seeded, reproducible)
    global_radius = 0.25                # their half-width in the unit box of the bounds
    robust = [{ "operating_point.dynamic_pressure.harmonics.0.frequency_hz" = 174.0 }]
                                        # optional perturbed operating points: residuals at each
                                        # count too, so the fit is not a knife-edge (stick-slip)
    select = "sum_of_squares"           # or "max": keep the parameter set with the smallest
                                        # largest |residual| (least squares still searches)
    fd_step = 0.03                      # finite-difference step in the unit box
    run = { duration_s = 0.3, ramp_s = 0.08, steady_window_s = 0.1 }   # runs during the fit

    [drawn."operating_point.acoustics.exit_mach"]   # an uncertain input, not fitted:
    min = 0.10                          # each --ensemble candidate draws it uniformly in min..max
    max = 0.30                          # (seeded); the best fit keeps the design's value
    reason = "Mach number entering the first-stage nozzle (ms9e.toml)"
    unit = ""                           # optional unit of min, max

Drawn inputs are the uncertain inputs the targets cannot determine and the model does not fit
(the acoustic model's exit reflection, flame position, gas temperatures): the ensemble carries
their uncertainty.  A candidate member is the best fit stepped along the weakly determined
directions and a fresh draw of every drawn input; it is kept only if it still meets the targets
(its run decides: the linear screen sees only the free parameters), and its overrides hold both.
A drawn input may not also be a free parameter or a robust point's key.

Accelerometer values are those of ``combviz correlate`` (combviz.correlate.signals.features):
the mean removed, over the steady window; their residuals are relative like the others and
they are weighted, reported and written the same way (``group`` = the accelerometer's name).
Group values are those of the run summary: a junction's load is the sum over its
sub-contacts, its rubbing velocity L*V / L; a group's value is the mean over its junctions.
Residuals are relative: (model - target) / target.  The least-squares residual vector is the
weighted target residuals (at the nominal point and every robust point) followed by one prior
term per parameter, regularization * (x - prior) / sigma_prior (log parameters: of ln x).

Identifiability, at the solution: J = d(weighted target residuals) / d(parameter in prior
sigmas) (finite differences with fd_step, or the optimizer's last Jacobian at that point).
Its singular values and right singular vectors say which parameter combinations the targets
determine; with the targets known to +- tolerance, the posterior-like covariance in prior-sigma
units is C = (J^T J / tolerance^2 + I)^-1, each parameter's "ratio" sqrt(C_ii) is its posterior
sigma over its prior sigma (1: the targets say nothing about it; < 0.5: determined), and C gives
the parameter correlations.  A direction is determined when its posterior sigma is below half its
prior sigma (s > sqrt(3) tolerance) and s is above singular_threshold x the largest.

The calibrated session has the fitted values as overrides (on top of the session's own), and in
[calibration] the target residuals, the prior terms (reported apart: the tolerance applies to
the target residuals only), [calibration.identifiability] and, with --ensemble N, one
[[calibration.ensemble]] table per extra member (max_abs_residual and its overrides, every free
parameter's key paths, as in [overrides]).
"""

from __future__ import annotations

import contextlib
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

from combviz.children import pool_worker_init
from combviz.errors import CombvizError, InputError
from combviz.fileio import atomic_write_text
from combviz.outdir import check_file
from combviz.design.load import load_session, read_toml, set_by_path
from combviz.studies.evaluate import group_values
from combviz.studies.evaluate import session_with as _session_with
from combviz.studies.study import get_by_path
from combviz.units import to_si

QUANTITIES = {"mean_load_n": "N", "mean_slip_velocity_m_s": "m/s",
              "mean_rubbing_velocity_m_s": "m/s"}
# of an accelerometer ([accelerometers.NAME] in a targets file): combviz.correlate.signals
ACCEL_QUANTITIES = {"rms_m_s2": "m/s**2", "peak_frequency_hz": "Hz",
                    "peak_amplitude_m_s2": "m/s**2"}
# how the command prints each quantity: (factor from SI, unit)
DISPLAY = {"mean_load_n": (1.0, "N"), "mean_slip_velocity_m_s": (1e3, "mm/s"),
           "mean_rubbing_velocity_m_s": (1e3, "mm/s"),
           "rms_m_s2": (1.0, "m/s²"), "peak_frequency_hz": (1.0, "Hz"),
           "peak_amplitude_m_s2": (1.0, "m/s²")}
PARAMETER_KEYS = ("min", "max", "initial", "log", "unit", "keys", "prior", "prior_min",
                  "prior_max", "reason", "note")
SETTINGS = ("max_evaluations", "regularization", "tolerance", "allow_at_bound",
            "singular_threshold", "ensemble_budget", "ensemble_min_distance", "ensemble_margin",
            "global_samples",
            "global_radius", "seed", "robust", "select", "fd_step", "run")
CALIBRATED_HEADER = "# Calibrated by `combviz calibrate`"  # a calibrated session's first line
AT_BOUND_FRACTION = 0.01  # within 1 % of the range of a hard bound: "at the bound"
DETERMINED_RATIO = 0.5  # posterior sigma / prior sigma below this: the targets determine it
STRONG_CORRELATION = 0.9


@dataclass(frozen=True)
class Parameter:
    key: str
    keys: tuple[str, ...]  # the design key paths the value is written to
    lo: float
    hi: float
    initial: float
    log: bool
    prior: float = 0.0
    prior_lo: float = 0.0  # the prior range (prior +- 2 sigma; for log parameters in ln)
    prior_hi: float = 0.0
    reason: str = ""

    def to_unit(self, x: float) -> float:
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)

    def from_unit(self, u: float) -> float:
        u = min(1.0, max(0.0, float(u)))
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    @property
    def prior_sigma_unit(self) -> float:
        """The prior's sigma in the unit box of the bounds: a quarter of the prior range."""
        return 0.25 * (self.to_unit(self.prior_hi) - self.to_unit(self.prior_lo))

    @property
    def prior_sigma(self) -> float:
        """The prior's sigma in the parameter's SI unit (log parameters: of ln x)."""
        if self.log:
            return 0.25 * (math.log(self.prior_hi) - math.log(self.prior_lo))
        return 0.25 * (self.prior_hi - self.prior_lo)


@dataclass(frozen=True)
class Drawn:
    """An uncertain input drawn uniformly in lo..hi (SI) by each ensemble candidate."""
    key: str
    lo: float
    hi: float
    reason: str = ""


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
    regularization: float = 0.1  # weight of the prior terms; 0 disables them
    tolerance: float = 0.10  # every |target residual| within this: the fit criterion
    allow_at_bound: bool = False
    singular_threshold: float = 0.01
    ensemble_budget: int = 0  # parameter sets tried for --ensemble N (0: 6 N)
    ensemble_min_distance: float = 0.5  # Euclidean distance between members, in prior sigmas
    ensemble_margin: float | None = None  # members within the best fit's residuals + this
    drawn: tuple[Drawn, ...] = ()  # uncertain inputs each ensemble candidate draws


def _number(st: dict, key: str, default, path: Path, *, kind=float, lo=None, hi=None,
            lo_open=False):
    v = st.get(key, default)
    ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
    if ok and kind is int:
        ok = float(v).is_integer()
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = (f"{'>' if lo_open else '>='} {lo}" if lo is not None else "") + (
            f", <= {hi}" if hi is not None else "")
        raise InputError("bad setting", file=str(path), key=f"settings.{key}", value=v,
                         expected=f"{'an integer' if kind is int else 'a number'} {rng}".strip())
    return kind(v)


def _read_parameter(key: str, spec, path: Path, session_raw: dict | None) -> Parameter:
    k = f"parameters.\"{key}\""
    if not isinstance(spec, dict) or "min" not in spec or "max" not in spec:
        raise InputError("a parameter needs min and max", file=str(path), key=k)
    extra = set(spec) - set(PARAMETER_KEYS)
    if extra:
        raise InputError("unknown key", file=str(path), key=f"{k}.{sorted(extra)[0]}",
                         expected=", ".join(PARAMETER_KEYS))
    keys = spec.get("keys", [key])
    if not isinstance(keys, list) or not keys or not all(isinstance(x, str) for x in keys):
        raise InputError("keys must be a list of design key paths", file=str(path), key=f"{k}.keys")
    for what in ("prior", "prior_min", "prior_max"):
        if what not in spec:
            raise InputError(f"every free parameter needs a physical prior ({what} missing)",
                             file=str(path), key=f"{k}.{what}",
                             expected="prior, prior_min and prior_max (the prior range, read as "
                                      "prior +- 2 sigma) in the parameter's unit")
    if "reason" in spec and "note" in spec:
        raise InputError("give reason or its alias note, not both", file=str(path), key=f"{k}.note")
    reason = spec.get("reason", spec.get("note"))
    if not isinstance(reason, str) or not reason.strip():
        raise InputError("every free parameter needs a reason (why its prior range is physical)",
                         file=str(path), key=f"{k}.reason", value=reason,
                         expected="a non-empty string (note is accepted as an alias)")
    unit = spec.get("unit", "")
    vals = {}
    for what in ("min", "max", "prior", "prior_min", "prior_max"):
        try:
            vals[what] = to_si(spec[what], unit)
        except ValueError as exc:
            raise InputError(str(exc), file=str(path), key=f"{k}.{what}",
                             value=spec[what]) from None
    lo, hi = vals["min"], vals["max"]
    try:
        init = spec.get("initial")
        if init is None and session_raw is not None:
            cur = get_by_path(session_raw, keys[0])
            init = cur if isinstance(cur, int | float | str) else None
        init = to_si(init, unit) if init is not None else vals["prior"]
    except ValueError as exc:
        raise InputError(f"{exc} (the start value: initial, or the session's {keys[0]}; "
                         "give initial, or unit for the session's value)", file=str(path),
                         key=f"{k}.initial") from None
    log = bool(spec.get("log", False))
    if not lo < hi or (log and lo <= 0):
        raise InputError("expected min < max (and min > 0 for log)", file=str(path), key=k,
                         value=[lo, hi])
    p, plo, phi = vals["prior"], vals["prior_min"], vals["prior_max"]
    if not plo < phi or not plo <= p <= phi or (log and plo <= 0):
        raise InputError("expected prior_min <= prior <= prior_max, prior_min < prior_max "
                         "(and prior_min > 0 for log)", file=str(path), key=f"{k}.prior",
                         value=[plo, p, phi])
    if not lo <= p <= hi:
        raise InputError("the prior lies outside the hard bounds min..max", file=str(path),
                         key=f"{k}.prior", value=p, expected=f"{lo} <= prior <= {hi}")
    return Parameter(key, tuple(keys), lo, hi, min(max(init, lo), hi), log, p, plo, phi,
                     reason.strip())


def _target_si(value, unit: str) -> float:
    """A target in SI; an acceleration may be given in g (standard gravity)."""
    if unit == "m/s**2" and isinstance(value, str):
        from combviz.correlate.measured import G_WORD

        value = G_WORD.sub("standard_gravity", value.replace("^", "**"))
    return to_si(value, unit)


def accelerometer_values(res) -> dict[str, dict]:
    """Per accelerometer, its figures over the steady window (combviz.correlate.signals)."""
    from combviz.correlate.signals import features

    w = res.window_mask()
    return {n: features(res.t_s[w], res.accel_m_s2[w, j])
            for j, n in enumerate(res.accel_names)}


def model_value(result: dict, group: str, quantity: str) -> float | None:
    """A run's value of a target: an accelerometer's or a contact group's."""
    if quantity in ACCEL_QUANTITIES:
        return (result.get("accelerometers") or {}).get(group, {}).get(quantity)
    return (result.get("groups") or {}).get(group, {}).get(quantity)


def read_targets(path: Path, session_raw: dict | None = None) -> Targets:
    path = Path(path)
    raw = read_toml(path)
    unknown = set(raw) - {"targets", "accelerometers", "parameters", "settings", "name",
                          "description", "source", "drawn"}
    if unknown:
        raise InputError("unknown key", file=str(path), key=sorted(unknown)[0],
                         expected="targets, accelerometers, parameters, drawn, settings, name, "
                                  "description, source")
    values = {}
    weights = {}
    for table, quantities in (("targets", QUANTITIES), ("accelerometers", ACCEL_QUANTITIES)):
        for group, qs in (raw.get(table) or {}).items():
            if not isinstance(qs, dict):
                raise InputError("expected a table of quantities", file=str(path),
                                 key=f"{table}.{group}")
            qs = dict(qs)
            for q, w in (qs.pop("weights", None) or {}).items():
                if (q not in quantities or not isinstance(w, int | float)
                        or isinstance(w, bool) or not math.isfinite(w) or w <= 0):
                    raise InputError("a weight is a positive number per target quantity",
                                     file=str(path),
                                     key=f"{table}.{group}.weights.{q}", value=w)
                weights[(group, q)] = float(w)
            for q, v in qs.items():
                if q not in quantities:
                    raise InputError("unknown target quantity", file=str(path),
                                     key=f"{table}.{group}.{q}",
                                     expected=f"one of {sorted(quantities)}")
                try:
                    val = _target_si(v, quantities[q])
                except ValueError as exc:
                    raise InputError(str(exc), file=str(path), key=f"{table}.{group}.{q}",
                                     value=v) from None
                if val <= 0:
                    raise InputError("a target must be positive", file=str(path),
                                     key=f"{table}.{group}.{q}",
                                     value=v)
                if (group, q) in values:
                    raise InputError("a name is both a contact group and an accelerometer",
                                     file=str(path), key=f"{table}.{group}")
                values[(group, q)] = val
    if not values:
        raise InputError("no targets", file=str(path), key="targets",
                         expected="[targets.GROUP] or [accelerometers.NAME] tables")
    params = [_read_parameter(key, spec, path, session_raw)
              for key, spec in (raw.get("parameters") or {}).items()]
    if not params:
        raise InputError("no free parameters", file=str(path), key="parameters",
                         expected='[parameters."key.path"] tables with min, max, prior, '
                                  'prior_min, prior_max and reason')
    st = raw.get("settings") or {}
    extra = set(st) - set(SETTINGS)
    if extra:
        raise InputError("unknown setting", file=str(path), key=f"settings.{sorted(extra)[0]}",
                         expected=", ".join(SETTINGS))
    robust = st.get("robust", [])
    if not isinstance(robust, list) or not all(isinstance(r, dict) and r for r in robust):
        raise InputError("robust is a list of override tables (design key path = value)",
                         file=str(path), key="settings.robust", value=robust,
                         expected='[{ "operating_point.dynamic_pressure.harmonics.0.'
                                  'frequency_hz" = 174.0 }]')
    select = st.get("select", "sum_of_squares")
    if select not in ("sum_of_squares", "max"):
        raise InputError("unknown selection", file=str(path), key="settings.select", value=select,
                         expected='"sum_of_squares" (default) or "max"')
    allow = st.get("allow_at_bound", False)
    if not isinstance(allow, bool):
        raise InputError("expected true or false", file=str(path), key="settings.allow_at_bound",
                         value=allow)
    free = {k for p in params for k in p.keys}
    for j, member in enumerate(robust):  # whether each key applies is checked by calibrate()
        for key in member:
            if key in free:
                raise InputError("a robust point may not set a free parameter", file=str(path),
                                 key=f"settings.robust.{j}.{key}")
    drawn = _read_drawn(raw.get("drawn") or {}, path, free | {k for r in robust for k in r})
    return Targets(values, params, _number(st, "max_evaluations", 200, path, kind=int, lo=0),
                   dict(st.get("run") or {}), path,
                   weights={k: weights.get(k, 1.0) for k in values},
                   global_samples=_number(st, "global_samples", 0, path, kind=int, lo=0),
                   global_radius=_number(st, "global_radius", 0.25, path, lo=0.0, lo_open=True),
                   seed=_number(st, "seed", 1, path, kind=int),
                   fd_step=_number(st, "fd_step", 0.03, path, lo=0.0, lo_open=True, hi=0.5),
                   robust=tuple(dict(r) for r in robust), select=select,
                   regularization=_number(st, "regularization", 0.1, path, lo=0.0),
                   tolerance=_number(st, "tolerance", 0.10, path, lo=0.0, lo_open=True),
                   allow_at_bound=allow,
                   singular_threshold=_number(st, "singular_threshold", 0.01, path, lo=0.0, hi=1.0),
                   ensemble_budget=_number(st, "ensemble_budget", 0, path, kind=int, lo=0),
                   ensemble_min_distance=_number(st, "ensemble_min_distance", 0.5, path, lo=0.0),
                   ensemble_margin=(None if st.get("ensemble_margin") is None else
                                    _number(st, "ensemble_margin", 0.05, path, lo=0.0)),
                   drawn=drawn)


def _read_drawn(tables: dict, path: Path, taken: set) -> tuple[Drawn, ...]:
    """The [drawn."key"] tables: min < max (in ``unit``), a reason; not a free parameter.
    Whether each key applies to the session is checked when a member is applied
    (calibration.ensemble)."""
    if not isinstance(tables, dict):
        raise InputError("expected [drawn.\"key.path\"] tables", file=str(path), key="drawn")
    out = []
    for key, spec in tables.items():
        k = f'drawn."{key}"'
        if not isinstance(spec, dict):
            raise InputError("expected a table with min, max and reason", file=str(path), key=k)
        extra = set(spec) - {"min", "max", "unit", "reason", "note"}
        if extra:
            raise InputError("unknown key", file=str(path), key=f"{k}.{sorted(extra)[0]}",
                             expected="min, max, unit, reason")
        if key in taken:
            raise InputError("a drawn input may not also be a free parameter or a robust "
                             "point's key", file=str(path), key=k)
        unit = spec.get("unit", "")
        vals = {}
        for what in ("min", "max"):
            if what not in spec:
                raise InputError(f"a drawn input needs its range ({what} missing)",
                                 file=str(path), key=f"{k}.{what}", expected="min < max")
            try:
                vals[what] = to_si(spec[what], unit)
            except (TypeError, ValueError) as exc:
                raise InputError(str(exc), file=str(path), key=f"{k}.{what}",
                                 value=spec[what]) from None
        if not (math.isfinite(vals["min"]) and math.isfinite(vals["max"])
                and vals["min"] < vals["max"]):
            raise InputError("expected min < max", file=str(path), key=f"{k}.min",
                             value=[vals["min"], vals["max"]])
        reason = str(spec.get("reason", spec.get("note", "")))
        if len(reason) < 10:
            raise InputError("every drawn input needs a reason (why its range is physical)",
                             file=str(path), key=f"{k}.reason")
        out.append(Drawn(key, vals["min"], vals["max"], reason))
    return tuple(out)


def identifiability(j_targets: np.ndarray, sigma_unit: np.ndarray, names: list[str], *,
                    tolerance: float, singular_threshold: float = 0.01) -> dict:
    """Which parameter combinations the targets determine.

    ``j_targets``: (n_residuals, n_params) Jacobian of the weighted target residuals with
    respect to the parameters in the unit box of their bounds; ``sigma_unit``: (n_params,) the
    prior sigmas in the same unit box.  J_n = J diag(sigma) is the Jacobian per prior sigma;
    with the targets known to +- ``tolerance`` the posterior-like covariance in prior sigmas is
    C = (J_n^T J_n / tolerance^2 + I)^-1 (the prior precision is I in these units).  Returns the
    singular values s_k of J_n (n_params of them, zeros where n_residuals < n_params), the
    right singular vectors (rows of ``directions``), per parameter the ratio posterior sigma /
    prior sigma = sqrt(C_ii), the correlation matrix C_ij / sqrt(C_ii C_jj), the strongly
    correlated pairs (|r| > 0.9), and which directions are determined (posterior sigma along
    v_k, 1 / sqrt(1 + s_k^2 / tolerance^2), below 0.5, and s_k >= singular_threshold s_max).
    """
    j = np.asarray(j_targets, float)
    sig = np.asarray(sigma_unit, float)
    n = len(names)
    jn = j * sig[None, :]
    _, s, vt = np.linalg.svd(jn, full_matrices=True)
    s_full = np.zeros(n)
    s_full[:len(s)] = s
    cov = np.linalg.inv(jn.T @ jn / tolerance**2 + np.eye(n))
    ratio = np.sqrt(np.diag(cov))
    corr = cov / np.outer(ratio, ratio)
    s_max = float(s_full.max()) if n else 0.0
    post_dir = 1.0 / np.sqrt(1.0 + (s_full / tolerance) ** 2)
    determined_dir = ((post_dir < DETERMINED_RATIO) & (s_full >= singular_threshold * s_max)
                      & (s_full > 0))
    pairs = [{"a": names[a], "b": names[b], "r": float(corr[a, b])}
             for a in range(n) for b in range(a + 1, n) if abs(corr[a, b]) > STRONG_CORRELATION]
    pairs.sort(key=lambda d: -abs(d["r"]))
    return {
        "tolerance": tolerance, "singular_threshold": singular_threshold,
        "singular_values": s_full.tolist(), "directions": vt, "direction_sigma": post_dir.tolist(),
        "determined_directions": int(determined_dir.sum()),
        "direction_determined": determined_dir.tolist(),
        "ratio": {nm: float(r) for nm, r in zip(names, ratio, strict=True)},
        "determined": {nm: bool(r < DETERMINED_RATIO) for nm, r in zip(names, ratio, strict=True)},
        "covariance": cov, "correlation": corr, "correlated": pairs,
    }


def identifiability_table(ident: dict, names: list[str]) -> str:
    """A readable report of ``identifiability`` (for stderr)."""
    lines = [f"identifiability (targets known to +-{100 * ident['tolerance']:.0f} %; ratio = "
             f"posterior sigma / prior sigma, < {DETERMINED_RATIO} = determined by the targets):"]
    w = max(len(n) for n in names)
    for nm in names:
        r = ident["ratio"][nm]
        what = "determined" if r < DETERMINED_RATIO else "-"
        lines.append(f"  {nm:<{w}}  ratio {r:5.2f}  {what}")
    s = ident["singular_values"]
    lines.append(f"  singular values (per prior sigma): {', '.join(f'{x:.3g}' for x in s)}")
    lines.append(f"  the targets determine {ident['determined_directions']} of {len(names)} "
                 "parameter directions:")
    for k, (sk, v) in enumerate(zip(s, ident["directions"], strict=True)):
        if not ident["direction_determined"][k]:
            continue
        top = sorted(range(len(v)), key=lambda i: -abs(v[i]))[:4]
        comb = " ".join(f"{v[i]:+.2f} {names[i]}" for i in top if abs(v[i]) >= 0.1)
        lines.append(f"    s = {sk:.3g}: {comb}")
    for p in ident["correlated"]:
        lines.append(f"  strongly correlated: {p['a']} ~ {p['b']} (r = {p['r']:+.2f})")
    return "\n".join(lines)


def _evaluate(args) -> dict:
    """Run one parameter set (in a worker process); returns group values or an error."""
    session_path, overrides, run = args
    from combviz.engine.sim import simulate

    try:
        sess = _session_with(session_path, overrides, run)
        res = simulate(sess.design, design_file=str(sess.design_path))
        return {"groups": group_values(res), "accelerometers": accelerometer_values(res),
                "steady": res.steady()}
    except CombvizError as exc:
        return {"error": str(exc)}


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for pr in procs:
        with contextlib.suppress(Exception):
            pr.kill()
    for pr in procs:
        with contextlib.suppress(Exception):
            pr.join(5)


def calibrate(session_path: str | Path, targets_path: str | Path, out_path: str | Path, *,
              workers: int | None = None, ensemble: int = 0,
              progress: Callable[[str], None] | None = None) -> dict:
    from scipy.optimize import least_squares

    session_path = Path(session_path)
    # the calibrated session file: refused now (a folder, a file combviz did not write), not
    # after the whole fit
    out_path = check_file(out_path, key="--out", ours=CALIBRATED_HEADER)
    sess = load_session(session_path, install=False)  # its design's key paths; the runs settle
    raw_session = read_toml(session_path)
    tg = read_targets(targets_path, sess.raw_design)
    if not isinstance(ensemble, int) or ensemble < 0:
        raise InputError("expected a whole number >= 0", key="--ensemble", value=ensemble)
    have = list(sess.design.accelerometers)
    for grp, q in tg.values:  # an accelerometer target names one of the design's
        if q in ACCEL_QUANTITIES and grp not in have:
            raise InputError("no accelerometer of that name in the session's design",
                             file=str(targets_path), key=f"accelerometers.{grp}", value=grp,
                             expected=f"one of {', '.join(have) or '(none)'}")
    for p in tg.parameters:  # every table on each key path must exist in the session's design
        for key in p.keys:
            set_by_path(copy.deepcopy(sess.raw_design), key, p.initial, file=Path(targets_path))
    for j, mb in enumerate(tg.robust):  # a bad robust point is an input error now, not a failed run
        try:
            _session_with(session_path, mb, tg.run, install=False)
        except InputError as exc:
            raise InputError(f"this override does not apply to {session_path}: {exc}",
                             file=str(targets_path), key=f"settings.robust.{j}", value=mb) from None
    say = progress or (lambda _msg: None)
    warnings: list[str] = []

    def warn(msg: str) -> None:  # printed by the command with the report
        warnings.append(msg)

    base_over = dict(raw_session.get("overrides") or {})
    keys = list(tg.values)
    names = [p.key for p in tg.parameters]
    target = np.array([tg.values[k] for k in keys])
    if len(tg.parameters) > len(keys):
        warn(f"{len(tg.parameters)} free parameters for {len(keys)} targets (robust points are "
             "not extra targets): the targets cannot determine every parameter; see the "
             "identifiability report for the directions they do determine")
    workers = workers or min(2, os.cpu_count() or 1)
    evals = {"n": 0}
    history = []  # (u, unweighted target residuals over all members, results of all members)
    t0 = time.perf_counter()
    u_prior = np.array([p.to_unit(p.prior) for p in tg.parameters])
    sig_u = np.array([p.prior_sigma_unit for p in tg.parameters])
    reg = tg.regularization

    def over_of(u) -> dict:
        o = dict(base_over)
        for p, ui in zip(tg.parameters, u, strict=True):
            for key in p.keys:
                o[key] = p.from_unit(ui)
        return o

    def free_of(u) -> dict:
        """The free parameters' key paths and values (as written to [overrides])."""
        return {key: float(p.from_unit(ui)) for p, ui in zip(tg.parameters, u, strict=True)
                for key in p.keys}

    def residual_of(result) -> np.ndarray:
        if "error" in result:
            return np.full(len(keys), 10.0)
        model = np.array([model_value(result, grp, q) or 0.0 for grp, q in keys])  # open: no V
        return (model - target) / target

    def prior_terms(u) -> np.ndarray:
        """regularization * (x - prior) / sigma_prior per parameter (linear in the unit box)."""
        return reg * (np.asarray(u, float) - u_prior) / sig_u

    # workers ignore Ctrl-C (the parent stops them) and die with the parent, even a SIGKILLed one
    pool = ProcessPoolExecutor(max_workers=workers, initializer=pool_worker_init,
                               initargs=(os.getpid(),)) if workers > 1 else None

    members = [{}, *tg.robust]  # the nominal point first
    weight = np.tile(np.array([(tg.weights or {}).get(k, 1.0) for k in keys]), len(members))

    def score(h):
        """How good a parameter set is: the weighted sum of squares of its target residuals plus
        its prior terms (the least-squares objective), or with select = "max" the largest
        weighted |target residual| first (the criterion 'every target within x %')."""
        u, res = h[0], h[1]
        ss = float(np.sum((res * weight) ** 2) + np.sum(prior_terms(u) ** 2))
        return (float(np.max(np.abs(res * weight))), ss) if tg.select == "max" else ss

    # every fit point runs its full duration: a run that stops when steady ends on a block
    # boundary that can move with a parameter step, a jump of ~0.1 % in the finite differences
    fit_run = {"stop_when_steady": False, **(tg.run or {})}

    def run_many(us: list, extras: list[dict] | None = None) -> list[np.ndarray]:
        """Run each parameter set (with its drawn inputs ``extras``, ensemble candidates)."""
        ex = extras or [{}] * len(us)
        args = [(session_path, {**over_of(u), **e, **mb}, fit_run)
                for u, e in zip(us, ex, strict=True) for mb in members]
        results = list(pool.map(_evaluate, args)) if pool else [_evaluate(a) for a in args]
        out = []
        for j, u in enumerate(us):
            rs = results[j * len(members):(j + 1) * len(members)]
            evals["n"] += len(members)
            res = np.concatenate([residual_of(r) for r in rs])
            history.append((np.array(u, float), res, rs))
            out.append(res)
        if progress:
            best = min(history, key=score)
            progress(f"evaluation {evals['n']}: max |residual| now "
                     f"{np.max(np.abs(out[-1])) * 100:.1f} %, best "
                     f"{np.max(np.abs(best[1])) * 100:.1f} % ({time.perf_counter() - t0:.0f} s)")
        return out

    cache: dict[bytes, np.ndarray] = {}
    jac_cache: dict[bytes, np.ndarray] = {}
    jac_failures: dict[bytes, list[str]] = {}

    def key_of(u) -> bytes:
        return np.round(np.asarray(u, float), 12).tobytes()

    def fun_targets(u) -> np.ndarray:
        k = key_of(u)
        if k not in cache:
            cache[k] = run_many([u])[0]
        return cache[k] * weight

    def fun(u):
        f = fun_targets(u)
        return np.concatenate([f, prior_terms(u)]) if reg > 0 else f

    step = tg.fd_step

    def jac_targets(u) -> np.ndarray:
        """Forward differences of the weighted target residuals in the unit box (the points in
        parallel); the prior terms' Jacobian is diag(regularization / sigma), exactly."""
        k = key_of(u)
        if k in jac_cache:
            return jac_cache[k]
        f0 = fun_targets(u)
        pts = []
        for i in range(len(u)):
            up = np.array(u, float)
            up[i] = up[i] + step if up[i] + step <= 1.0 else up[i] - step
            pts.append(up)
        cols = run_many(pts)
        failed = [names[i] for i, h in enumerate(history[-len(pts):])
                  if any("error" in r for r in h[2])]
        if failed:  # a failed run's residuals are a placeholder: its column means nothing
            jac_failures[k] = failed
        j = np.zeros((len(f0), len(u)))
        for i, (p, f) in enumerate(zip(pts, cols, strict=True)):
            j[:, i] = (f * weight - f0) / (p[i] - u[i])
        jac_cache[k] = j
        return j

    def jac(u):
        jt = jac_targets(u)
        return np.vstack([jt, np.diag(reg / sig_u)]) if reg > 0 else jt

    u0 = np.array([p.to_unit(p.initial) for p in tg.parameters])
    try:
        if tg.global_samples:
            # global stage: a Latin hypercube around the start (half-width global_radius in the
            # unit box), then the local fit from the best point found
            from scipy.stats import qmc

            lhs = qmc.LatinHypercube(d=len(u0), seed=tg.seed).random(tg.global_samples)
            pts = [np.clip(u0 + tg.global_radius * (2 * x - 1), 0.0, 1.0) for x in lhs]
            run_many([u0, *pts])
            u0 = min(history, key=score)[0]
        if tg.max_evaluations > 0:
            sol = least_squares(fun, u0, jac=jac, bounds=(0.0, 1.0), x_scale=1.0,
                                max_nfev=max(2, tg.max_evaluations
                                             // ((len(u0) + 1) * len(members))),
                                xtol=1e-3, ftol=1e-4)
            # the best parameter set seen (the optimizer's end point is one of them)
            fun(sol.x)
            u_best, res_all, results_best = min(history, key=score)
            message = f"scipy least_squares (trf): {sol.message}"
        else:  # no fit: the report (identifiability, bounds, ensemble) at the start values
            fun(u0)
            u_best, res_all, results_best = history[-1]
            message = "none (settings.max_evaluations = 0): the start values as given"
        fitted_by_param = {p.key: p.from_unit(ui)
                           for p, ui in zip(tg.parameters, u_best, strict=True)}
        at_bound, outside_prior = [], []
        for p, ui in zip(tg.parameters, u_best, strict=True):
            x = fitted_by_param[p.key]
            side = ("min" if ui < AT_BOUND_FRACTION else
                    "max" if ui > 1 - AT_BOUND_FRACTION else None)
            if side:
                bound = p.lo if side == "min" else p.hi
                if not tg.allow_at_bound:
                    raise InputError(
                        f"the fit put this parameter at {x:.6g}, within 1 % of its hard bound "
                        f"{side} = {bound:.6g}: the targets push it out of its range. Widen the "
                        "bound if that is physical, fix the parameter, or set "
                        "settings.allow_at_bound = true to accept (the session was not written)",
                        file=str(targets_path), key=f"parameters.\"{p.key}\".{side}", value=x)
                at_bound.append(p.key)
                warn(f"{p.key} = {x:.6g} is within 1 % of its hard bound {side} = {bound:.6g} "
                     "(allowed by settings.allow_at_bound)")
            if not p.prior_lo <= x <= p.prior_hi:
                outside_prior.append(p.key)
                warn(f"{p.key} = {x:.6g} is outside its prior range "
                     f"{p.prior_lo:.6g}..{p.prior_hi:.6g} "
                     f"({p.reason})")
        say("identifiability: the Jacobian at the solution"
            + (" (from the fit)" if key_of(u_best) in jac_cache else
               f" ({len(u_best)} finite-difference runs, fd_step {step})"))
        j_best = jac_targets(u_best)
        ident = identifiability(j_best, sig_u, names, tolerance=tg.tolerance,
                                singular_threshold=tg.singular_threshold)
        if jac_failures.get(key_of(u_best)):
            warn("the identifiability report is unreliable: the finite-difference run of "
                 f"{', '.join(jac_failures[key_of(u_best)])} failed")
        ens, ens_search = [], None
        if ensemble:
            def predict(u):  # the linearized residuals (unweighted) at u
                return res_all + (j_best @ (np.asarray(u) - u_best)) / weight

            # what a member must meet, per residual: the tolerance, or (ensemble_margin) the
            # best fit's own residual plus the margin where that is larger
            limit = np.full(len(res_all), tg.tolerance)
            if tg.ensemble_margin is not None:
                limit = np.maximum(limit, np.abs(res_all) + tg.ensemble_margin)
            ens, ens_search = _ensemble(ensemble, tg, u_best, sig_u, ident, run_many, free_of,
                                        workers, say, predict=predict, limit=limit)
            if len(ens) < ensemble:
                worst = float(np.max(np.abs(res_all)))
                what = (f"{100 * tg.tolerance:.0f} %" if tg.ensemble_margin is None else
                        f"the best fit's residuals + {100 * tg.ensemble_margin:.0f} points")
                warn(f"--ensemble {ensemble}: found {len(ens)} members within "
                     f"{what} in {ens_search['runs']} parameter sets"
                     + (f" (the best fit itself is not: max |residual| {100 * worst:.1f} % over "
                        "all points)" if worst > tg.tolerance else ""))
    except BaseException:  # Ctrl-C or a failure: stop the runs in flight, not wait for them
        if pool:
            _stop_pool(pool)
        raise
    finally:
        if pool:
            pool.shutdown()
    final = results_best[0]
    res = res_all[:len(keys)]
    robust_table = [{"overrides": mb, "max_abs_residual": float(np.max(np.abs(
        res_all[(j + 1) * len(keys):(j + 2) * len(keys)])))} for j, mb in enumerate(tg.robust)]
    fitted = free_of(u_best)
    table = []
    for (grp, q), r in zip(keys, res, strict=True):
        model = model_value(final, grp, q)
        table.append({"group": grp, "quantity": q, "target": tg.values[(grp, q)], "model": model,
                      "residual": float(r)})
    pt = prior_terms(u_best)
    z = (u_best - u_prior) / sig_u  # in prior sigmas
    report = {
        "session": str(session_path), "targets": str(targets_path), "evaluations": evals["n"],
        "wall_s": time.perf_counter() - t0, "optimizer": message,
        "max_abs_residual": float(np.max(np.abs(res))),
        "rms_residual": float(np.sqrt(np.mean(res**2))),
        "max_abs_residual_all_points": float(np.max(np.abs(res_all))),
        "within_tolerance": bool(np.max(np.abs(res_all)) <= tg.tolerance),
        "tolerance": tg.tolerance, "regularization": reg,
        "target_sum_of_squares": float(np.sum((res_all * weight) ** 2)),
        "prior_sum_of_squares": float(np.sum(pt**2)) if reg > 0 else 0.0,
        "parameters": {p.key: {"keys": list(p.keys), "value": fitted_by_param[p.key], "min": p.lo,
                               "max": p.hi, "initial": p.initial, "prior": p.prior,
                               "prior_min": p.prior_lo, "prior_max": p.prior_hi,
                               "prior_sigmas_from_prior": float(zi),
                               "prior_term": float(pti) if reg > 0 else 0.0,
                               "ratio": ident["ratio"][p.key],
                               "at_bound": p.key in at_bound,
                               "outside_prior": p.key in outside_prior,
                               "reason": p.reason}
                       for p, zi, pti in zip(tg.parameters, z, pt, strict=True)},
        "residuals": table, "steady": final.get("steady"), "error": final.get("error"),
        "robust": robust_table, "identifiability": ident, "identifiability_table":
            identifiability_table(ident, names),
        "n_targets": len(keys), "at_bound": at_bound, "outside_prior": outside_prior,
        "warnings": warnings, "ensemble": ens, "ensemble_search": ens_search,
    }
    out_path = Path(out_path)
    if tg.run:  # the session runs as the fit did, so its figures are the fitted ones
        raw_session = {**raw_session, "run": {**(raw_session.get("run") or {}), **tg.run}}
    write_calibrated_session(raw_session, session_path, out_path, fitted, report)
    return report


def _ensemble(n: int, tg: Targets, u_best: np.ndarray, sig_u: np.ndarray, ident: dict,
              run_many, free_of, workers: int, say, *,
              predict: Callable[[np.ndarray], np.ndarray] | None = None,
              limit: np.ndarray | None = None) -> tuple[list[dict], dict]:
    """N parameter sets besides the best fit whose every target residual (nominal and robust
    points) is within the tolerance (or within ``limit``, per residual).  Candidates step from the best fit along the directions the
    targets do not determine (right singular vectors v_k, or all of them if every direction is
    determined), each by a normal draw times the posterior sigma along it, 1/sqrt(1 + s_k^2/tol^2)
    prior sigmas, times a scale that halves after a batch with no success; clipped to the hard
    bounds.  A candidate closer than ensemble_min_distance (Euclidean, in prior sigmas) to the
    best fit or to any kept or queued candidate is not run, so members differ; nor is one whose
    linearized residuals (``predict``: the best fit's plus J du) already exceed the tolerance.
    Batches run in parallel; the search stops at N members or after the budget of parameter sets
    (settings.ensemble_budget, default 6 N)."""
    budget = tg.ensemble_budget or 6 * n
    lim = tg.tolerance if limit is None else np.asarray(limit)
    n_par = len(u_best)
    vt = np.asarray(ident["directions"])
    sig_dir = np.asarray(ident["direction_sigma"])
    weak = [k for k in range(n_par) if not ident["direction_determined"][k]] or list(range(n_par))
    basis = vt[weak].T * sig_dir[weak][None, :]  # (n_par, n_weak): one posterior sigma each
    dmin = tg.ensemble_min_distance
    rng = np.random.default_rng(tg.seed)
    typical = math.sqrt(float(np.sum(basis**2)))  # expected step length at scale 1
    floor = min(1.0, 1.5 * dmin / typical) if typical > 0 else 1.0
    scale = 1.0
    kept_z: list[np.ndarray] = []
    members: list[dict] = []
    runs = screened = 0
    say(f"ensemble: sampling {len(weak)} weakly determined directions for {n} members "
        f"(budget {budget} parameter sets, members >= {dmin} prior sigma apart)")

    def dist(a) -> float:
        return float(np.linalg.norm(a))

    drawn = tuple(tg.drawn)
    draw_rng = np.random.default_rng([tg.seed, 21])  # its own stream: the steps stay as they were
    while len(members) < n and runs < budget:
        size = min(budget - runs, max(workers, 2 * (n - len(members))))
        batch, batch_z, batch_x, attempts = [], [], [], 0
        while len(batch) < size and attempts < 200 * size:
            attempts += 1
            u = np.clip(u_best + scale * (basis @ rng.standard_normal(len(weak))) * sig_u, 0.0, 1.0)
            zc = (u - u_best) / sig_u
            if not all(dist(zc - o) >= dmin for o in [np.zeros(n_par), *kept_z, *batch_z]):
                continue
            if predict is not None and np.any(np.abs(predict(u)) > lim):
                screened += 1
                continue
            batch.append(u)
            batch_z.append(zc)
            batch_x.append({d.key: float(draw_rng.uniform(d.lo, d.hi)) for d in drawn})
        if not batch:
            if scale > floor:  # nothing distinct and predicted to fit at this scale: smaller steps
                scale = max(floor, 0.5 * scale)
                continue
            break
        results = run_many(batch, batch_x) if drawn else run_many(batch)
        runs += len(batch)
        ok = 0
        for u, zc, x, res in zip(batch, batch_z, batch_x, results, strict=True):
            worst = float(np.max(np.abs(res)))
            if bool(np.all(np.abs(res) <= lim)) and len(members) < n:
                members.append({"max_abs_residual": worst, "overrides": {**free_of(u), **x}})
                kept_z.append(zc)
                ok += 1
        say(f"ensemble: {len(members)} of {n} members after {runs} parameter sets "
            f"(scale {scale:.2g})")
        if not ok:
            scale = max(floor, 0.5 * scale)
    dists = [dist(a - b) for i, a in enumerate(kept_z) for b in kept_z[i + 1:]]
    search = {"requested": n, "found": len(members), "runs": runs, "budget": budget,
              "screened_by_linear_prediction": screened,
              "acceptance": ("every residual within the tolerance" if tg.ensemble_margin is None
                             else f"every residual within max(tolerance, the best fit's + "
                                  f"{tg.ensemble_margin:g})"),
              "weak_directions": len(weak), "min_distance_prior_sigma": dmin,
              "drawn": {d.key: [d.lo, d.hi] for d in drawn},
              "closest_pair_prior_sigma": min(dists) if dists else None,
              "closest_to_best_prior_sigma": min((dist(z) for z in kept_z), default=None)}
    return members, search


def _session_identifiability(report: dict) -> dict:
    """The [calibration.identifiability] table of the calibrated session."""
    ident = report["identifiability"]
    names = list(report["parameters"])
    dirs = []
    for k, (s, v) in enumerate(zip(ident["singular_values"], ident["directions"], strict=True)):
        comps = {nm: float(c) for nm, c in zip(names, v, strict=True) if abs(c) >= 0.1}
        dirs.append({"singular_value": float(s),
                     "determined": bool(ident["direction_determined"][k]),
                     "posterior_sigma": float(ident["direction_sigma"][k]), "components": comps})
    out = {
        "tolerance": ident["tolerance"], "free_parameters": len(names),
        "targets": report["n_targets"], "determined_directions": ident["determined_directions"],
        "singular_threshold": ident["singular_threshold"],
        "singular_values": [float(s) for s in ident["singular_values"]],
        "ratio": dict(ident["ratio"]),
        "determined": [nm for nm in names if ident["determined"][nm]],
        "correlated": [dict(p) for p in ident["correlated"]],
        "directions": dirs,
        "at_bound": list(report["at_bound"]), "outside_prior": list(report["outside_prior"]),
    }
    return out


def write_calibrated_session(raw_session: dict, session_path: Path, out_path: Path, fitted: dict,
                             report: dict) -> None:
    out = copy.deepcopy(raw_session)
    design = out.get("design", "")
    dpath = session_path.parent / design
    # keep a relative design path valid from out_path
    if dpath.suffix == ".toml" and dpath.exists():
        out["design"] = os.path.relpath(dpath.resolve(), out_path.resolve().parent)
    out.setdefault("overrides", {}).update({k: float(v) for k, v in fitted.items()})
    out["name"] = out_path.stem
    out["calibration"] = {
        "from_session": str(session_path), "targets": report["targets"],
        "max_abs_residual": report["max_abs_residual"], "rms_residual": report["rms_residual"],
        "max_abs_residual_all_points": report["max_abs_residual_all_points"],
        "tolerance": report["tolerance"], "within_tolerance": report["within_tolerance"],
        "evaluations": report["evaluations"], "optimizer": report["optimizer"],
        "regularization": report["regularization"],
        "target_sum_of_squares": report["target_sum_of_squares"],
        "prior_sum_of_squares": report["prior_sum_of_squares"],
        "warnings": list(report.get("warnings") or []),
        "residuals": [{k: (v if v is not None else "none") for k, v in r.items()}
                      for r in report["residuals"]],
        # regularization * (x - prior) / sigma_prior per parameter: not target residuals
        "prior_terms": {k: p["prior_term"] for k, p in report["parameters"].items()},
    }
    if report.get("robust"):
        out["calibration"]["robust"] = report["robust"]
    if report.get("identifiability"):
        out["calibration"]["identifiability"] = _session_identifiability(report)
    if report.get("ensemble_search"):
        out["calibration"]["ensemble_search"] = {
            k: ("none" if v is None else v) for k, v in report["ensemble_search"].items()}
    if report.get("ensemble"):
        out["calibration"]["ensemble"] = [
            {"max_abs_residual": float(m["max_abs_residual"]),
             "overrides": {k: float(v) for k, v in m["overrides"].items()}}
            for m in report["ensemble"]]
    header = (f"{CALIBRATED_HEADER} from {session_path} against "
              f"{report['targets']}\n"
              f"# max |residual| {100 * report['max_abs_residual']:.2f} %, rms "
              f"{100 * report['rms_residual']:.2f} % after {report['evaluations']} runs\n")
    atomic_write_text(out_path, header + tomli_w.dumps(out))
