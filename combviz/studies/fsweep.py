"""``combviz frequency-sweep``: the session's time-domain model driven at each frequency of a
range, one Dask task per frequency (the studies' executor, result store and ``--resume``).

**The drive.** Every pulsating load of the design (every load with harmonics; for a combustor
template its ``operating_point.dynamic_pressure``, from which F1, F2 and F3 are built) is moved
to the swept frequency f, amplitudes and static parts unchanged.  The design's operating
frequency f0 is its fundamental, the lowest driven harmonic.  Harmonics (``--harmonics``):
``scale`` (default) multiplies every harmonic's frequency by f / f0, so overtones stay
overtones of the moved fundamental; ``fundamental`` moves only the harmonics at f0 and leaves
the others where they are (an excitation of fixed frequency).  Phases are kept; a combustor's
acoustic delays (psi, xi: omega x / c when the design does not fix them) follow the moved
frequency, as the template computes them.  A measured (CSV) signal cannot be moved: refused.

**Time step and duration.** Every point runs at the session's own ``dt_s``, the step the
design's own check (``combviz check``: dt*omega of its stiffest element) accepted, so the point
at f0 is the session's run.  The sweep refuses a range whose highest harmonic gets fewer than
``MIN_STEPS_PER_CYCLE`` steps per cycle.  The steady window is a fixed number of cycles of f
(the session's: its steady window, or the two blocks of ``steady_block_cycles`` of a run that
stops when steady, in cycles of f0; ``--cycles`` sets it); the start-up before it is never
shorter than the session's, in seconds or in cycles of f.  Samples: ``SAMPLES_PER_CYCLE`` per
cycle of the highest harmonic (at most one per step), for the body amplitudes.

**Points.** ``--points`` evenly spaced from ``--from`` to ``--to`` plus f0 when it is inside;
then ``--refine`` rounds each halve the spacing on both sides of every peak (the highest point
of each group's V and L*V, and its local maximum nearest f0): three rounds resolve a peak to
1/8 of the first spacing (1.25 Hz for 36 points from 50 to 400 Hz).

**Per point**: the steady figures of every contact group (L, V, L*V from
``combviz.figures``, wear rate and hours to the limit), the inspection interval, per body its
vibration amplitude (half the peak-to-peak of its COM displacement along its main direction of
motion over the steady window, and the same of its rotation), per accelerometer its amplitude.

**Resonance.** A peak is a local maximum of a group's V or L*V standing out by at least
``PEAK_PROMINENCE`` of its value on both sides (scipy.signal.find_peaks prominence) and either
above its value at f0 or at least ``MINOR_PEAK`` of the curve's largest value; the
operating frequency sits near a resonance when a peak lies within +-band (``--band``, default
10 %, a common separation margin) of f0.  Modes (frequency, label) given to
``run_frequency_sweep`` / the figures are marked and the nearest is named beside each peak.

This module holds the drive, the points, the peaks and the rows (what the sweep's runner,
``combviz.studies.fsweep_run``, and its report, ``combviz.studies.fsweep_report``, both use).
"""

from __future__ import annotations

import copy
import math

import numpy as np

from combviz.errors import InputError

MIN_STEPS_PER_CYCLE = 20  # omega dt <= 0.31 at the highest harmonic
SAMPLES_PER_CYCLE = 32  # of the highest harmonic: half peak-to-peak within 0.5 %
PEAK_PROMINENCE = 0.2
MINOR_PEAK = 0.25
DEFAULT_POINTS = 36
DEFAULT_REFINE = 3
DEFAULT_BAND_PCT = 10.0
HARMONICS = ("scale", "fundamental")
KIND = "frequency-sweep"


# ------------------------------------------------------------------------------ the drive


def _hz(value, *, key: str, file=None) -> float:
    from combviz.units import to_si

    if isinstance(value, str):
        try:
            value = float(value)  # a bare number on the command line is in Hz
        except ValueError:
            pass
    try:
        f = to_si(value, "Hz")
    except (ValueError, TypeError) as exc:
        raise InputError(str(exc), file=file, key=key, value=value,
                         expected="a frequency, e.g. 50 or '50 Hz'") from None
    if not math.isfinite(f):
        raise InputError("expected a finite frequency", file=file, key=key, value=value)
    return f


class Drive:
    """Where a design's pulsation is written (key path -> raw harmonics list) and its
    fundamental f0 (Hz) and highest harmonic (Hz)."""

    def __init__(self, lists: dict[str, list[dict]], f0_hz: float, f_high_hz: float):
        self.lists = lists
        self.f0_hz = f0_hz
        self.f_high_hz = f_high_hz

    def frequencies(self) -> list[float]:
        return sorted({_hz(h["frequency_hz"], key=k) for k, hs in self.lists.items() for h in hs})


def find_drive(raw_design: dict, design, *, file: str) -> Drive:
    """The pulsating loads of a design (its raw dict after the session's overrides, and the
    validated design built from it)."""
    from combviz.engine.sim import load_frequencies

    lists: dict[str, list[dict]] = {}
    if raw_design.get("template") is not None:
        dyn = (raw_design.get("operating_point") or {}).get("dynamic_pressure") or {}
        if dyn.get("csv"):
            raise InputError("a measured pressure signal cannot be moved to another frequency",
                             file=file, key="operating_point.dynamic_pressure.csv",
                             expected="harmonics for a frequency sweep")
        if dyn.get("harmonics"):
            lists["operating_point.dynamic_pressure.harmonics"] = list(dyn["harmonics"])
    else:
        for name, ld in (raw_design.get("loads") or {}).items():
            if not isinstance(ld, dict):
                continue
            if ld.get("csv") and ld.get("harmonics"):
                raise InputError("a measured signal cannot be moved to another frequency",
                                 file=file, key=f"loads.{name}.csv",
                                 expected="harmonics only on the pulsating loads")
            if ld.get("harmonics"):
                lists[f"loads.{name}.harmonics"] = list(ld["harmonics"])
    freqs = load_frequencies(design)
    if not lists or not freqs:
        raise InputError("no load of the design pulsates: nothing to move in frequency",
                         file=file, key="loads" if raw_design.get("template") is None
                         else "operating_point.dynamic_pressure.harmonics",
                         expected="a load with harmonics (amplitude and frequency_hz > 0)")
    return Drive(lists, min(freqs), max(freqs))


def moved_harmonics(harmonics: list[dict], f_hz: float, f0_hz: float, mode: str) -> list[dict]:
    """``harmonics`` (raw dicts) with the fundamental moved to ``f_hz``: ``scale`` multiplies
    every frequency by f / f0, ``fundamental`` moves only the harmonics at f0.  Amplitudes
    and phases are kept."""
    out = []
    for h in harmonics:
        h2 = copy.deepcopy(h)
        f = _hz(h["frequency_hz"], key="frequency_hz")
        if f > 0 and (mode == "scale" or math.isclose(f, f0_hz, rel_tol=1e-9)):
            h2["frequency_hz"] = f * f_hz / f0_hz
        out.append(h2)
    return out


def drive_overrides(drive: Drive, f_hz: float, mode: str) -> dict[str, list[dict]]:
    return {k: moved_harmonics(v, f_hz, drive.f0_hz, mode) for k, v in drive.lists.items()}


def highest_harmonic_hz(drive: Drive, f_hz: float, mode: str) -> float:
    if mode == "scale":
        return drive.f_high_hz * f_hz / drive.f0_hz
    others = [f for f in drive.frequencies() if f > 0 and not math.isclose(f, drive.f0_hz,
                                                                            rel_tol=1e-9)]
    return max([f_hz, *others])


def point_run(run, f_hz: float, f0_hz: float, f_high_hz: float, *,
              cycles: int | None = None) -> dict:
    """The run settings of the point at ``f_hz`` (see the module doc)."""
    dt = run.dt_s
    rate = min(1.0 / dt, SAMPLES_PER_CYCLE * f_high_hz)
    out: dict = {"cycle_s": 1.0 / f_hz, "sample_rate_hz": rate}
    if run.stop_when_steady:
        block = run.steady_block_cycles if cycles is None else max(1, math.ceil(cycles / 2))
        post = run.duration_s - run.ramp_s
        post_f = max(post, post * f0_hz / f_hz, 4 * block / f_hz)
        out.update(duration_s=run.ramp_s + post_f, steady_block_cycles=block)
        return out
    window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
    n = cycles if cycles is not None else max(2, round(window * f0_hz))
    settle = run.duration_s - window
    settle_f = max(settle, settle * f0_hz / f_hz, run.ramp_s)
    out.update(duration_s=settle_f + n / f_hz, steady_window_s=n / f_hz)
    return out


def window_cycles(run, f0_hz: float, cycles: int | None) -> int:
    if run.stop_when_steady:
        return 2 * (run.steady_block_cycles if cycles is None else max(1, math.ceil(cycles / 2)))
    window = run.steady_window_s or 0.5 * (run.duration_s - run.ramp_s)
    return cycles if cycles is not None else max(2, round(window * f0_hz))


# ------------------------------------------------------------------------------ points


def _f(x: float) -> float:
    return round(float(x), 6)


def initial_frequencies(f_from: float, f_to: float, points: int, f0: float) -> list[float]:
    fs = {_f(x) for x in np.linspace(f_from, f_to, points)}
    if f_from <= f0 <= f_to:
        fs.add(_f(f0))
    return sorted(fs)


def _curves(records: list[dict]) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
    """(group, quantity) -> (frequencies, values) over the points that have a value."""
    ok = sorted((r for r in records if not r["result"].get("error")),
                key=lambda r: r["params"]["frequency_hz"])
    groups: list[str] = []
    for r in ok:
        for g in r["result"].get("groups") or {}:
            if g not in groups:
                groups.append(g)
    out = {}
    for g in groups:
        for q in ("rubbing_velocity_m_s", "lv_w"):
            pts = [(r["params"]["frequency_hz"], (r["result"]["groups"].get(g) or {}).get(q))
                   for r in ok]
            pts = [(f, v) for f, v in pts if isinstance(v, int | float) and math.isfinite(v)]
            if len(pts) >= 3:
                out[(g, q)] = (np.array([p[0] for p in pts]), np.array([p[1] for p in pts]))
    return out


def refine_frequencies(records: list[dict], f0: float, *, min_step_hz: float) -> list[float]:
    """New frequencies halving the spacing on both sides of each curve's highest point and of
    its local maximum nearest f0 (none closer than ``min_step_hz`` to a neighbour)."""
    done = sorted({_f(r["params"]["frequency_hz"]) for r in records})
    tops: set[float] = set()
    for f, y in _curves(records).values():
        tops.add(float(f[int(np.argmax(y))]))
        loc = [i for i in range(1, len(y) - 1) if y[i] >= y[i - 1] and y[i] >= y[i + 1]
               and (y[i] > y[i - 1] or y[i] > y[i + 1])]
        if loc:
            tops.add(float(f[min(loc, key=lambda i: abs(f[i] - f0))]))
    new = set()
    for t in tops:
        i = done.index(_f(t)) if _f(t) in done else None
        if i is None:
            continue
        for j in (i - 1, i + 1):
            if 0 <= j < len(done) and abs(done[j] - done[i]) >= 2 * min_step_hz * (1 - 1e-9):
                new.add(_f(0.5 * (done[i] + done[j])))
    return sorted(new - set(done))


# ------------------------------------------------------------------------------ peaks


def mode_marks(modes) -> list[tuple[float, str]]:
    """Modes to mark, as (frequency Hz, label): a list of pairs, or an object with
    ``frequencies_hz`` and ``dominant`` (``combviz.modes.compute_modes``)."""
    if modes is None:
        return []
    if hasattr(modes, "frequencies_hz"):
        fs = list(modes.frequencies_hz)
        labels = list(getattr(modes, "dominant", None) or [""] * len(fs))
        return [(float(f), f"mode {i + 1} {lab}".strip())
                for i, (f, lab) in enumerate(zip(fs, labels, strict=False))]
    return [(float(f), str(lab)) for f, lab in modes]


def find_peaks(records: list[dict], f0: float, band_pct: float, modes=None) -> list[dict]:
    """Every peak of every group's V and L*V (see the module doc), highest first per curve."""
    from scipy.signal import find_peaks as scipy_peaks

    marks = mode_marks(modes)
    peaks = []
    for (g, q), (f, y) in _curves(records).items():
        top = float(np.max(y))
        if top <= 0:
            continue
        idx, props = scipy_peaks(y, prominence=0.0)
        at_f0 = float(np.interp(f0, f, y)) if f[0] <= f0 <= f[-1] else None
        for i, prom in zip(idx, props["prominences"], strict=True):
            if prom < PEAK_PROMINENCE * y[i]:
                continue
            # a peak that matters for the wear: above the value at f0 or within MINOR of the
            # curve's largest (a ripple far below both is no resonance of concern)
            if y[i] < MINOR_PEAK * top and (at_f0 is None or y[i] < at_f0):
                continue
            fi = float(f[i])
            step = 0.5 * min(f[i] - f[i - 1], f[i + 1] - f[i])
            near = min(marks, key=lambda m: abs(m[0] - fi), default=None)
            peaks.append({
                "group": g, "quantity": q, "frequency_hz": fi, "resolution_hz": float(step),
                "value": float(y[i]), "prominence": float(prom),
                "value_at_f0": at_f0, "ratio_to_f0": (float(y[i]) / at_f0) if at_f0 else None,
                "offset_pct": 100.0 * (fi - f0) / f0,
                "near_f0": abs(fi - f0) <= band_pct / 100.0 * f0,
                "nearest_mode": None if near is None else {"frequency_hz": near[0],
                                                           "label": near[1]},
            })
    peaks.sort(key=lambda p: (abs(p["offset_pct"]), -p["value"]))
    return peaks


def record_at(records: list[dict], f_hz: float) -> dict | None:
    ok = [r for r in records if not r["result"].get("error")]
    return min(ok, key=lambda r: abs(r["params"]["frequency_hz"] - f_hz), default=None)


def bodies_ranked(rec: dict | None) -> list[tuple[str, float, float | None]]:
    """(body, amplitude m, rotation amplitude rad) of a point, largest translation first."""
    if rec is None:
        return []
    b = rec["result"].get("bodies") or {}
    rows = [(n, v.get("amplitude_m"), v.get("rotation_amplitude_rad")) for n, v in b.items()
            if v.get("amplitude_m") is not None]
    return sorted(rows, key=lambda x: -x[1])


# ------------------------------------------------------------------------------ tables


def sweep_rows(records: list[dict]) -> list[dict]:
    """One row per frequency (ascending): the point, the groups' L, V, L*V, wear rate and hours
    to limit, the components' hours, the bodies' and accelerometers' amplitudes."""
    recs = sorted(records, key=lambda r: r["params"]["frequency_hz"])
    rows = []
    for rec in recs:
        r = rec["result"]
        st = r.get("steady") or {}
        run = r.get("run") or {}
        row = {"frequency_hz": rec["params"]["frequency_hz"],
               "highest_harmonic_hz": rec.get("highest_harmonic_hz"),
               "round": rec.get("round"), "id": rec["id"], "error": r.get("error"),
               "steady": st.get("steady"), "steady_max_change": st.get("max_change"),
               "duration_s": run.get("duration_s"), "window_s": run.get("window_s"),
               "inspection_interval_h": r.get("inspection_interval_h"),
               "interval_component": (r.get("set_by") or {}).get("component")}
        for g, v in (r.get("groups") or {}).items():
            for q in ("load_n", "rubbing_velocity_m_s", "lv_w", "wear_rate_mm3_per_h",
                      "hours_to_limit"):
                row[f"groups.{g}.{q}"] = v.get(q)
        for c, v in (r.get("components") or {}).items():
            row[f"components.{c}.hours_to_limit"] = v.get("hours_to_limit")
        for b, v in (r.get("bodies") or {}).items():
            row[f"bodies.{b}.amplitude_m"] = v.get("amplitude_m")
            row[f"bodies.{b}.rotation_amplitude_rad"] = v.get("rotation_amplitude_rad")
        for a, v in (r.get("accelerometers") or {}).items():
            row[f"accelerometers.{a}.amplitude_m_s2"] = v
        row["wall_s"] = r.get("wall_s")
        row["cpu_s"] = r.get("cpu_s")
        rows.append(row)
    cols: list[str] = []
    for row in rows:
        for k in row:
            if k not in cols:
                cols.append(k)
    return [{c: row.get(c) for c in cols} for row in rows]
