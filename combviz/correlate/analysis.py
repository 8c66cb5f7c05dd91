"""Compare measured accelerometer signals with the model's (pure numpy/scipy; the command is
combviz.correlate.command).

1. **Map** each measured channel to the model's accelerometer of the same name: a measured
   channel without one is an input error (listing the names there are); an accelerometer the
   file lacks is reported.
2. **Align**: measured time t_m = model time t + ``offset_s``.  Both records are put on a
   uniform grid and cross-correlated, each lag normalized over its overlap.  A periodic
   steady state fixes the offset only modulo a cycle: the whole records (start-up included)
   pick the cycle; each channel's own lag is then found on the model's steady window, and
   the offset is the lag most channels agree on (within 1/180 of a cycle, 2 degrees; when
   fewer than half agree, all of them), refined by a parabola on their summed correlation: a
   channel whose phase the model gets wrong does not pull the clock.  Only channels both the
   model and the test excite take part.  The next-best peak a cycle or more away says how
   sure the offset is.
3. **Resample** both onto one uniform time base over the model's steady window (as far as the
   aligned measurement covers it), at the coarser of the two sample rates; the finer signal is
   low-pass filtered (zero-phase Butterworth at 0.8 x the new Nyquist) before interpolation.
4. **Compare** per channel (fluctuations, the mean removed): RMS of each and of the
   difference, correlation coefficient, TRAC, FRAC, the phase of the measured signal against
   the model's at the model's largest spectral peak, and for each of the model's spectral
   peaks (Welch PSD) the measured peak's frequency and amplitude; between channels, the
   transfer ratio H = P(ref, ch) / P(ref, ref) at that peak, model against measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from combviz.correlate import signals as S
from combviz.errors import InputError

# a channel is flagged when any of these fails (docs/correlation.md)
MIN_ASSURANCE = 0.9  # TRAC and FRAC
TOLERANCE = 0.10  # RMS ratio and peak amplitude ratio within 1 +- 10 %
FREQUENCY_TOLERANCE = 0.02  # a peak's frequency within 2 %
PHASE_TOLERANCE_DEG = 10.0
AGREE_CYCLE_FRACTION = 1.0 / 180.0  # channels agreeing on the offset: within 2 deg
REL_FLOOR = 1e-3  # a channel with both RMS below this x the largest channel's is not excited
ABS_FLOOR_M_S2 = 1e-6
AMBIGUOUS = 0.995  # second peak of the summed correlation above this x the best: ambiguous


@dataclass
class Options:
    max_offset_s: float | None = None  # default: half the shorter record
    reference: str | None = None  # transfer ratios against this channel (default: the first)
    tolerance: float = TOLERANCE
    min_assurance: float = MIN_ASSURANCE
    # low-pass the finer record before resampling (a test's DAQ filters against aliasing); off
    # for a combviz recording, decimated unfiltered: the model is then decimated the same way
    antialias: bool = True


@dataclass
class Correlation:
    offset_s: float
    offset: dict
    t_s: np.ndarray  # the common time base (model time)
    model: dict[str, np.ndarray]
    measured: dict[str, np.ndarray]
    fs_hz: float
    channels: list[dict]
    missing: list[str]  # accelerometers the measured file lacks
    reference: str
    transfer: list[dict]
    spectra: dict[str, dict] = field(default_factory=dict)  # name -> f, model, measured PSD
    window: tuple[float, float] = (0.0, 0.0)

    @property
    def flagged(self) -> list[str]:
        return [c["channel"] for c in self.channels if c["flagged"]]


def map_channels(measured_names, model_names, *, file: str) -> tuple[list[str], list[str]]:
    """(channels in both, in the model's order; model accelerometers the file lacks)."""
    model_names = list(model_names)
    unknown = [n for n in measured_names if n not in model_names]
    if unknown:
        have = ", ".join(model_names) or "(none: the design has no accelerometers)"
        raise InputError(f"measured channel '{unknown[0]}' has no accelerometer of that name in "
                         f"the model", file=file, key="header", value=unknown[0],
                         expected=f"one of the model's accelerometers: {have}")
    both = [n for n in model_names if n in set(measured_names)]
    return both, [n for n in model_names if n not in set(measured_names)]


def _uniform(t: np.ndarray, x: np.ndarray, dt: float, t0: float, n: int) -> np.ndarray:
    return np.interp(t0 + dt * np.arange(n), t, x)


def _lowpass(x: np.ndarray, fs: float, cutoff: float) -> np.ndarray:
    from scipy.signal import butter, sosfiltfilt

    if cutoff >= 0.5 * fs or x.size < 30:
        return x
    sos = butter(6, cutoff / (0.5 * fs), output="sos")
    return sosfiltfilt(sos, x)


def _parabola(y: np.ndarray, k: int) -> float:
    if 0 < k < len(y) - 1:
        a, b, c = y[k - 1], y[k], y[k + 1]
        den = a - 2 * b + c
        if np.isfinite(den) and den < 0:
            return k + 0.5 * (a - c) / den
    return float(k)


def _ncc(x: np.ndarray, m: np.ndarray, min_overlap: int = 1) -> np.ndarray:
    """Normalized cross-correlation of ``m`` against ``x`` at every lag (index l + len(x) - 1:
    m[j + l] ~ x[j]), each lag's value a correlation coefficient over its overlap; lags that
    overlap by fewer than ``min_overlap`` samples get 0 (a few samples correlate by chance)."""
    from scipy.signal import correlate

    nx, nm = len(x), len(m)
    lags = np.arange(-(nx - 1), nm)
    j0 = np.maximum(0, -lags)
    j1 = np.minimum(nx, nm - lags)
    ex = np.concatenate([[0.0], np.cumsum(x * x)])
    em = np.concatenate([[0.0], np.cumsum(m * m)])
    den = np.sqrt((ex[j1] - ex[j0]) * (em[j1 + lags] - em[j0 + lags]))
    num = correlate(m, x, mode="full", method="fft")
    return np.where((den > 0) & (j1 - j0 >= min_overlap), num / np.where(den > 0, den, 1.0), 0.0)


def align(t_x: np.ndarray, model: dict[str, np.ndarray], t_m: np.ndarray,
          measured: dict[str, np.ndarray], *, cycle_s: float, window_start_s: float | None = None,
          max_offset_s: float | None = None) -> dict:
    """The offset of the measured clock: t_m = t_model + offset_s (see the module's text).

    The cycle is chosen on the whole records (their start-ups fix it); each channel's own lag
    within +-half a cycle of that on the model's steady window (its start-up transient left
    out); the offset is then the lag most channels agree on, refined on their sum."""
    names = list(model)
    dt = max(float(np.median(np.diff(t_x))), float(np.median(np.diff(t_m))))
    nx = int((t_x[-1] - t_x[0]) / dt) + 1
    nm = int((t_m[-1] - t_m[0]) / dt) + 1
    span = min(t_x[-1] - t_x[0], t_m[-1] - t_m[0])
    most = 0.5 * span if max_offset_s is None else float(max_offset_s)
    lags = np.arange(-(nx - 1), nm)
    offsets = t_m[0] - t_x[0] + lags * dt
    inside = np.abs(offsets) <= most + 0.5 * dt
    if not inside.any():
        raise InputError("no offset within --max-offset", key="--max-offset", value=most)
    s0 = 0 if window_start_s is None else max(0, min(nx - 8, int(round(
        (window_start_s - t_x[0]) / dt))))
    whole, steady = [], []
    for n in names:
        x = S.fluctuation(_uniform(t_x, model[n], dt, t_x[0], nx))
        m = S.fluctuation(_uniform(t_m, measured[n], dt, t_m[0], nm))
        whole.append(_ncc(x, m))
        xs = S.fluctuation(x[s0:])
        # index l' + len(xs) - 1 with l' = lag + s0; at least a cycle or half the window
        c = _ncc(xs, m, min_overlap=max(int(cycle_s / dt), len(xs) // 2))
        # on the lags of the whole record: lag = l' - s0, index lag + nx - 1
        st = np.full(len(lags), -np.inf)
        lo = max(0, -(len(xs) - 1) - s0 + nx - 1)
        src0 = lo - (nx - 1) + s0 + len(xs) - 1
        k = min(len(lags) - lo, len(c) - src0)
        st[lo:lo + k] = c[src0:src0 + k]
        steady.append(st)
    whole, steady = np.array(whole), np.array(steady)
    total = whole.sum(axis=0)
    # among lags equally good (a record without its start-up repeats every cycle) the smallest
    # offset: a preference of 1e-3 per channel over the whole search range
    prefer = 1e-3 * len(names) * np.abs(offsets) / max(most, dt)
    k0 = int(np.argmax(np.where(inside, total - prefer, -np.inf)))
    half = max(1, int(0.5 * cycle_s / dt))
    lo, hi = max(0, k0 - half), min(len(lags), k0 + half + 1)
    ok = inside[lo:hi]
    own = np.array([lo + int(np.argmax(np.where(ok, c[lo:hi], -np.inf))) for c in steady])
    own_f = np.array([_parabola(c, int(o)) for c, o in zip(steady, own, strict=True)])
    agree_w = max(0.5, AGREE_CYCLE_FRACTION * cycle_s / dt)
    counts = [(int(np.sum(np.abs(own_f - k) <= agree_w)), float(steady[:, int(k)].sum()), k)
              for k in own]
    _, _, kc = max(counts)
    agreeing = np.abs(own_f - kc) <= agree_w
    if agreeing.sum() < max(1, len(names) / 2):  # no majority: every channel's lag counts
        agreeing = np.ones(len(names), bool)
        kc = k0
    sub = steady[agreeing].sum(axis=0)
    lo2, hi2 = max(0, kc - half), min(len(lags), kc + half + 1)
    k = lo2 + int(np.argmax(np.where(inside[lo2:hi2], sub[lo2:hi2], -np.inf)))
    kf = _parabola(sub, k)
    offset = float(t_m[0] - t_x[0] + (kf - (nx - 1)) * dt)
    # the runner-up on the whole records: the best peak at least 0.75 cycle away
    far = inside & (np.abs(np.arange(len(total)) - k) >= 0.75 * cycle_s / dt)
    second = float(np.max(total[far])) if far.any() else None
    best = float(total[k])
    per_channel = {n: float(t_m[0] - t_x[0] + (f - (nx - 1)) * dt - offset)
                   for n, f in zip(names, own_f, strict=True)}
    return {"offset_s": offset, "dt_s": dt, "max_offset_s": most,
            "agreeing": [n for n, a in zip(names, agreeing, strict=True) if a],
            "channel_lag_s": per_channel,
            "peak": best / len(names), "second_peak": None if second is None else
            second / len(names),
            "ambiguous": bool(second is not None and second >= AMBIGUOUS * best)}


def check_comparable(channels: list[str], accelerometers: list[str], duration_s: float,
                     cycle_s: float, opt: Options, *, file: str) -> tuple[list[str], list[str]]:
    """(compared names, accelerometers the file lacks), or InputError: a measured channel with
    no accelerometer of its name, none in common, a reference channel not compared, a record
    shorter than one cycle.  The command checks this before it runs the model."""
    names, missing = map_channels(channels, accelerometers, file=file)
    if not names:
        raise InputError("no measured channel to compare", file=file,
                         expected=f"columns named like the model's accelerometers "
                                  f"({', '.join(accelerometers)})")
    if opt.reference is not None and opt.reference not in names:
        raise InputError("the reference channel is not among the compared channels",
                         key="--reference", value=opt.reference, expected=", ".join(names))
    if duration_s < cycle_s:
        raise InputError(f"the measured record is {duration_s:.4g} s long, shorter than "
                         f"one cycle ({cycle_s:.4g} s)", file=file,
                         expected="a record covering at least one cycle of the fundamental")
    return names, missing


def correlate_signals(t_x: np.ndarray, model: dict[str, np.ndarray], window: tuple[float, float],
                      t_m: np.ndarray, measured: dict[str, np.ndarray], *, cycle_s: float,
                      file: str = "<measured>", options: Options | None = None) -> Correlation:
    """Map, align, resample and compare (see the module's text).  ``model``: every
    accelerometer of the model; ``measured``: the file's channels."""
    opt = options or Options()
    names, missing = check_comparable(list(measured), list(model), float(t_m[-1] - t_m[0]),
                                      cycle_s, opt, file=file)
    # the clock is set by the channels both the model and the test excite (noise against
    # noise, or against a signal, says nothing about it)
    level = {n: (S.rms(model[n]), S.rms(measured[n])) for n in names}
    top = max(max(v) for v in level.values())
    live = [n for n in names if min(level[n]) > REL_FLOOR * top] or names
    al = align(t_x, {n: model[n] for n in live}, t_m, {n: measured[n] for n in live},
               cycle_s=cycle_s, window_start_s=window[0], max_offset_s=opt.max_offset_s)
    for n in names:
        al["channel_lag_s"].setdefault(n, None)
    off = al["offset_s"]
    dt_x = float(np.median(np.diff(t_x)))
    dt_m = float(np.median(np.diff(t_m)))
    dt = max(dt_x, dt_m)
    w0 = max(window[0], t_m[0] - off, t_x[0])
    w1 = min(window[1], t_m[-1] - off, t_x[-1])
    if w1 - w0 < cycle_s * (1 - 1e-9):
        raise InputError(f"the aligned measured record covers {max(0.0, w1 - w0):.4g} s of the "
                         f"model's steady window {window[0]:.4g}-{window[1]:.4g} s (offset "
                         f"{off:.6g} s), less than one cycle ({cycle_s:.4g} s)", file=file,
                         expected="a record spanning at least one cycle of the steady window")
    n = int(math.floor((w1 - w0) / dt + 1e-9)) + 1
    tc = w0 + dt * np.arange(n)
    fs = 1.0 / dt
    mod, mea = {}, {}
    for nm in names:
        x, m = np.asarray(model[nm], float), np.asarray(measured[nm], float)
        if opt.antialias and dt > dt_x * 1.01:
            x = _lowpass(x, 1.0 / dt_x, 0.8 * 0.5 * fs)
        if opt.antialias and dt > dt_m * 1.01:
            m = _lowpass(m, 1.0 / dt_m, 0.8 * 0.5 * fs)
        mod[nm] = np.interp(tc, t_x, x)
        mea[nm] = np.interp(tc + off, t_m, m)
    top = max(max(S.rms(mod[nm]), S.rms(mea[nm])) for nm in names)
    floor = max(ABS_FLOOR_M_S2, REL_FLOOR * top)
    ref = opt.reference or names[0]
    if opt.reference is None:  # the first channel the model excites
        ref = next((nm for nm in names if S.rms(mod[nm]) > floor), names[0])
    chans, spectra = [], {}
    for nm in names:
        x, m = mod[nm], mea[nm]
        f, px = S.welch(x, fs)
        _, pm = S.welch(m, fs)
        spectra[nm] = {"f_hz": f, "model": px, "measured": pm}
        rx, rm = S.rms(x), S.rms(m)
        diff = S.fluctuation(x) - S.fluctuation(m)
        r = float(np.corrcoef(x, m)[0, 1]) if rx > 0 and rm > 0 else math.nan
        peaks = []
        df = float(f[1] - f[0])
        for pk in S.spectral_peaks(f, px):
            pk["frequency_hz"], pk["amplitude"] = S.refine_peak(x, fs, pk["frequency_hz"], df)
            mp = S.matching_peak(f, pm, pk["frequency_hz"])
            if mp is not None:
                mp["frequency_hz"], mp["amplitude"] = S.refine_peak(m, fs, mp["frequency_hz"], df)
            peaks.append({
                "model_frequency_hz": pk["frequency_hz"], "model_amplitude_m_s2": pk["amplitude"],
                "measured_frequency_hz": mp["frequency_hz"] if mp else None,
                "measured_amplitude_m_s2": mp["amplitude"] if mp else None,
                "frequency_error": (mp["frequency_hz"] / pk["frequency_hz"] - 1) if mp else None,
                "amplitude_ratio": (pk["amplitude"] / mp["amplitude"]) if mp and mp["amplitude"]
                else None})
        main = max(peaks, key=lambda p: p["model_amplitude_m_s2"]) if peaks else None
        phase = _phase_deg(x, m, fs, main["model_frequency_hz"]) if main else None
        tr, fr = S.trac(x, m), S.frac(x, m)
        ratio = rx / rm if rm > 0 else math.inf
        why = []
        quiet = rx <= floor and rm <= floor
        if quiet:  # neither signal above the floor: nothing to compare (reported, not judged)
            chans.append({
                "channel": nm, "rms_model_m_s2": rx, "rms_measured_m_s2": rm,
                "rms_error_m_s2": S.rms(diff), "rms_error_relative": S.rms(diff) / rm if rm > 0
                else math.inf, "rms_ratio": ratio, "correlation": r, "trac": tr, "frac": fr,
                "phase_deg": None, "lag_s": al["channel_lag_s"][nm], "peaks": [],
                "flagged": False, "quiet": True,
                "why": [], "note": f"not excited: both RMS below the floor {floor:.3g} m/s² "
                                  "(1e-3 of the largest channel's): not judged"})
            continue
        if rx <= floor:
            why.append("the model does not excite this channel")
        if not tr >= opt.min_assurance:
            why.append(f"TRAC {tr:.3f} < {opt.min_assurance:g}")
        if not fr >= opt.min_assurance:
            why.append(f"FRAC {fr:.3f} < {opt.min_assurance:g}")
        if not abs(ratio - 1) <= opt.tolerance:
            why.append(f"RMS model/measured {ratio:.3f}")
        if phase is not None and abs(phase) > PHASE_TOLERANCE_DEG:
            why.append(f"phase {phase:+.1f} deg")
        for p in peaks:
            if p["measured_frequency_hz"] is None:
                big = p["model_amplitude_m_s2"] >= 0.1 * main["model_amplitude_m_s2"]
                if main is not None and big:
                    why.append(f"no measured peak near {p['model_frequency_hz']:.4g} Hz")
                continue
            if p["model_amplitude_m_s2"] < 0.1 * main["model_amplitude_m_s2"]:
                continue  # a small peak: reported, not judged
            if abs(p["frequency_error"]) > FREQUENCY_TOLERANCE:
                why.append(f"peak {p['model_frequency_hz']:.4g} Hz off by "
                           f"{100 * p['frequency_error']:+.1f} %")
            if p["amplitude_ratio"] is None or abs(p["amplitude_ratio"] - 1) > opt.tolerance:
                why.append(f"peak {p['model_frequency_hz']:.4g} Hz amplitude model/measured "
                           f"{p['amplitude_ratio'] or math.nan:.3f}")
        chans.append({
            "channel": nm, "rms_model_m_s2": rx, "rms_measured_m_s2": rm,
            "rms_error_m_s2": S.rms(diff) if diff.size else math.nan,
            "rms_error_relative": S.rms(diff) / rm if rm > 0 else math.inf,
            "rms_ratio": ratio, "correlation": r, "trac": tr, "frac": fr,
            "phase_deg": phase, "lag_s": al["channel_lag_s"][nm], "peaks": peaks,
            "flagged": bool(why), "quiet": False, "why": why, "note": ""})
    transfer = _transfer(mod, mea, ref, fs, names, chans)
    return Correlation(offset_s=off, offset=al, t_s=tc, model=mod, measured=mea, fs_hz=fs,
                       channels=chans, missing=missing, reference=ref, transfer=transfer,
                       spectra=spectra, window=(w0, w1))


def _phase_deg(x, m, fs, f0) -> float:
    """Phase of the measured signal relative to the model's at ``f0`` (deg, + = measured
    leads), of their tones at f0 over the common time base."""
    return float(np.degrees(np.angle(S.tone(m, fs, f0) / S.tone(x, fs, f0))))


def _transfer(mod, mea, ref, fs, names, chans) -> list[dict]:
    """Per channel, the transfer ratio H = ch / ref at the reference's largest model peak (of
    the tones there: magnitude and phase) in the model and the measurement; and |H(f)| over
    frequency (Welch: P(ref, ch) / P(ref, ref)) for the figure."""
    from scipy.signal import csd, welch

    rc = next(c for c in chans if c["channel"] == ref)
    if not rc["peaks"]:
        return []
    f0 = max(rc["peaks"], key=lambda p: p["model_amplitude_m_s2"])["model_frequency_hz"]
    n = S.nperseg_of(len(mod[ref]))
    kw = dict(fs=fs, window="hann", nperseg=n, noverlap=n // 2)
    out = []
    for nm in names:
        hm = S.tone(mod[nm], fs, f0) / S.tone(mod[ref], fs, f0)
        hx = S.tone(mea[nm], fs, f0) / S.tone(mea[ref], fs, f0)
        curves = {}
        for src, sig in (("model", mod), ("measured", mea)):
            f, prr = welch(S.fluctuation(sig[ref]), **kw)
            _, prc = csd(S.fluctuation(sig[ref]), S.fluctuation(sig[nm]), **kw)
            curves[src] = np.abs(prc) / np.where(prr > 0, prr, np.inf)
        out.append({"channel": nm, "reference": ref, "frequency_hz": float(f0),
                    "model_ratio": float(abs(hm)), "measured_ratio": float(abs(hx)),
                    "model_phase_deg": float(np.degrees(np.angle(hm))),
                    "measured_phase_deg": float(np.degrees(np.angle(hx))),
                    "ratio_of_ratios": float(abs(hm) / abs(hx)) if abs(hx) > 0 else math.inf,
                    "f_hz": f, "model_h": curves["model"], "measured_h": curves["measured"]})
    return out
