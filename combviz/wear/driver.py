"""Is a junction's wear load-driven or velocity-driven?

The reference (GE combustor study) distinguishes **load-driven** wear (rubbing velocities of
small amplitude and low frequency, high loads: fixed by e.g. moving the liner stops) from
**velocity-driven** wear (harmonic rubbing of high amplitude and frequency, moderate loads:
fixed by changing mass, inertia, CG location, spring constants).

combviz makes this quantitative with three tests:

1. ``velocity_ratio > load_ratio``: relative to the assembly (the medians over the wearing
   junctions -- those sliding under load, L*V > 0 (``reference_junctions``) -- of mean load and
   of mean rubbing speed V = L*V / L), the junction's rubbing speed stands out more than its
   load (of the two factors of L*V, the speed is the larger one);
2. ``dominant_hz >= 0.5 * excitation_hz``: the strongest line of the rubbing-velocity spectrum
   (sum of the power of its components, mean removed, Hann window) is at or above about the
   excitation frequency (the lowest load harmonic), not a slow drift;
3. ``harmonic_fraction >= 0.5``: at least half of the rubbing-velocity variance is at the
   excitation frequency and its harmonics (least-squares fit of k * f_exc, k = 1.. up to the
   Nyquist frequency).

driver = "velocity" when all three hold (harmonic, high-frequency rubbing whose speed, rather
than its load, sets L*V), else "load".  Reported with the numbers and each test's outcome,
and ``margin`` = ln(velocity_ratio / load_ratio) (``borderline`` when within +-10 %).
Also reported (not tested): the rubbing displacement amplitude (half the peak-to-peak of the
integrated rubbing velocity along its principal direction, drift removed) and its ratio to
the assembly median.
A junction of several sub-contacts combines their spectra and amplitudes weighted by each
sub-contact's share of the junction's mean load.
"""

from __future__ import annotations

import math

import numpy as np

RULE = (
    "velocity-driven if all of: (1) velocity_ratio > load_ratio (mean rubbing speed and mean "
    "load each relative to the median over the wearing junctions: those sliding under load, "
    "L*V > 0; all junctions when none slides), (2) dominant_hz >= 0.5 * "
    "excitation_hz (peak of the rubbing-velocity spectrum), (3) harmonic_fraction >= 0.5 "
    "(share of rubbing-velocity variance at the excitation frequency and its harmonics); "
    "else load-driven"
)
HARMONIC_MIN = 0.5
FREQ_MIN = 0.5
BORDERLINE = math.log(1.1)  # |margin| below this: load and speed stand out alike (within 10 %)


def velocity_features(t: np.ndarray, v: np.ndarray, f_exc: float | None, *,
                      cache: dict | None = None) -> dict:
    """Spectral features of one contact's rubbing velocity v (n, 3) m/s sampled at t (n,) s.

    Returns dict(power (nf,), freqs (nf,), explained, total (variances, (m/s)^2),
    amplitude_m).  ``cache``: a dict kept over the calls for one ``t`` (the contacts of one
    run), holding the arrays that depend on t and f_exc only (the window, the frequencies, the
    harmonic and drift design matrices), so they are built once (the same arrays: the same
    figures)."""
    t_given = t  # the cache's key (asarray may return another object for the same times)
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    n = len(t)
    out = {
        "freqs": np.zeros(0),
        "power": np.zeros(0),
        "explained": 0.0,
        "total": 0.0,
        "amplitude_m": 0.0,
    }
    if n < 8:
        return out
    key = (id(t_given), n, f_exc)
    arrays = cache.get(key) if cache is not None else None
    if arrays is None or arrays[0] is not t_given:
        arrays = (t_given, *_time_arrays(t, f_exc))
        if cache is not None:
            cache[key] = arrays
    _, dt, w, nfft, freqs, a, a_drift = arrays
    x = v - v.mean(axis=0)
    total = float((x**2).sum(axis=1).mean())
    # spectrum (Hann, zero-padded 4x for the peak position)
    spec = np.fft.rfft(x * w[:, None], n=nfft, axis=0)
    out["power"] = (np.abs(spec) ** 2).sum(axis=1)
    out["freqs"] = freqs.copy()
    # harmonic fit
    explained = 0.0
    if f_exc and f_exc > 0:
        if a is not None:
            coef, *_ = np.linalg.lstsq(a, v, rcond=None)
            fit = a[:, 1:] @ coef[1:]
            explained = float((fit**2).sum(axis=1).mean())
            explained = min(explained, total)
    out["explained"] = explained
    out["total"] = total
    # rubbing displacement: integrate, remove linear drift, principal direction
    d = np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)]
    )
    coef, *_ = np.linalg.lstsq(a_drift, d, rcond=None)
    d = d - a_drift @ coef
    if np.any(d):
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        proj = d @ vt[0]
        out["amplitude_m"] = 0.5 * float(proj.max() - proj.min())
    return out


def _time_arrays(t: np.ndarray, f_exc: float | None) -> tuple:
    """What ``velocity_features`` builds from the sample times alone: (dt, Hann window, nfft,
    frequencies, harmonic design matrix or None, drift design matrix)."""
    n = len(t)
    dt = float(np.median(np.diff(t)))
    w = np.hanning(n)
    nfft = 1 << int(math.ceil(math.log2(4 * n)))
    freqs = np.fft.rfftfreq(nfft, dt)
    a = None
    if f_exc and f_exc > 0:
        kmax = int(min(math.floor(0.5 / dt / f_exc * 0.999), 40, (n - 1) // 2 - 1))
        if kmax >= 1:
            tt = t - t[0]
            cols = [np.ones(n)]
            for k in range(1, kmax + 1):
                ph = 2 * math.pi * k * f_exc * tt
                cols += [np.cos(ph), np.sin(ph)]
            a = np.stack(cols, axis=1)
    tt = t - t.mean()
    a_drift = np.stack([np.ones(n), tt], axis=1)
    return dt, w, nfft, freqs, a, a_drift


def combine(features: list[dict], weights: list[float]) -> dict:
    """Weighted combination of several sub-contacts' features (weights: load shares)."""
    ws = np.asarray(weights, float)
    if ws.sum() <= 0:
        ws = np.ones(len(features))
    ws = ws / ws.sum()
    freqs = next((f["freqs"] for f in features if len(f["freqs"])), np.zeros(0))
    power = np.zeros(len(freqs))
    for f, w in zip(features, ws, strict=True):
        if len(f["power"]) == len(freqs):
            power += w * f["power"]
    return {
        "freqs": freqs,
        "power": power,
        "explained": float(sum(w * f["explained"] for f, w in zip(features, ws, strict=True))),
        "total": float(sum(w * f["total"] for f, w in zip(features, ws, strict=True))),
        "amplitude_m": float(sum(w * f["amplitude_m"] for f, w in zip(features, ws, strict=True))),
    }


def reference_junctions(junctions: dict[str, dict]) -> list[str]:
    """The junctions the driver's medians are taken over: those that wear, i.e. slide under
    load (mean load > 0 and mean wear velocity > 0); every junction when none does.  A stuck
    junction has no sliding speed and no Archard wear: counting it put the median speed at 0
    where most junctions stick (the MS9E's hula fingers), and then no group could be
    velocity-driven, whatever its speed."""
    ref = [n for n, j in junctions.items()
           if j["mean_load_n"] > 0 and j["mean_wear_velocity_m_s"] > 0]
    return ref or list(junctions)


def _ratio(x: float, ref: float) -> float:
    if ref > 0 and math.isfinite(ref):
        return float(x / ref)
    return math.nan


def classify(
    load_n: float,
    speed_m_s: float,
    feat: dict,
    *,
    median_load_n: float,
    median_speed_m_s: float,
    median_amplitude_m: float,
    f_exc: float | None,
    window_s: float,
) -> dict:
    """The driver and the numbers that decided it (see the module docstring for the rule)."""
    power, freqs = feat["power"], feat["freqs"]
    dominant = None
    if len(power) > 1 and power[1:].max() > 0:
        dominant = float(freqs[1 + int(np.argmax(power[1:]))])
    hf = feat["explained"] / feat["total"] if feat["total"] > 0 else 0.0
    lr = _ratio(load_n, median_load_n)
    vr = _ratio(speed_m_s, median_speed_m_s)
    votes = {
        "velocity_ratio_above_load_ratio": bool(vr > lr)
        if math.isfinite(lr) and math.isfinite(vr)
        else False,
        "dominant_at_or_above_excitation": bool(
            dominant is not None and f_exc and dominant >= FREQ_MIN * f_exc
        ),
        "harmonic": bool(hf >= HARMONIC_MIN),
    }
    n_vel = sum(votes.values())
    margin = (
        math.log(vr / lr)
        if (math.isfinite(lr) and math.isfinite(vr) and lr > 0 and vr > 0)
        else None
    )
    notes = []
    if f_exc is None:
        notes.append("no excitation frequency (no load harmonics and no cycle): tests 2, 3 fail")
    elif window_s * f_exc < 4:
        notes.append(
            f"the steady window holds only {window_s * f_exc:.1f} excitation cycles: "
            "spectral numbers are coarse"
        )
    if feat["total"] <= 0:
        notes.append("no rubbing motion in the window")
    return {
        "driver": "velocity" if n_vel == 3 else "load",
        "tests": votes,
        "margin": margin,
        "borderline": bool(margin is not None and abs(margin) < BORDERLINE),
        "load_ratio": lr,
        "velocity_ratio": vr,
        "dominant_hz": dominant,
        "excitation_hz": f_exc,
        "dominant_over_excitation": (dominant / f_exc)
        if (dominant is not None and f_exc)
        else None,
        "harmonic_fraction": float(hf),
        "rubbing_amplitude_m": float(feat["amplitude_m"]),
        "amplitude_ratio": _ratio(feat["amplitude_m"], median_amplitude_m),
        "median_load_n": median_load_n,
        "median_rubbing_velocity_m_s": median_speed_m_s,
        "notes": notes,
    }
