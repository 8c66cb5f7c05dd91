"""Signal measures shared by ``combviz correlate`` and the accelerometer targets of
``combviz calibrate``: RMS, Welch spectra and their peaks, TRAC and FRAC.  Pure numpy/scipy.

Every measure is of the signal's fluctuation: the mean is removed first (a test's piezoelectric
accelerometers are AC-coupled; the model's read the specific force a - g, whose gravity part
is a constant).
"""

from __future__ import annotations

import math

import numpy as np

PEAK_HALF_BINS = 2  # a Hann window's main lobe: the peak's power is summed over +-2 bins
PEAK_PROMINENCE = 0.01  # a spectral peak stands out by at least 1 % of the largest
MAX_PEAKS = 5


def fluctuation(x) -> np.ndarray:
    x = np.asarray(x, float)
    return x - x.mean() if x.size else x


def rms(x) -> float:
    x = fluctuation(x)
    return float(np.sqrt(np.mean(x * x))) if x.size else math.nan


def trac(model, measured) -> float:
    """Time-response assurance criterion of two time histories on the same time base:
    (x . m)^2 / ((x . x)(m . m)); 1 = the same shape (any scale), 0 = orthogonal.  Of the
    fluctuations, so it equals the squared correlation coefficient."""
    x, m = fluctuation(model), fluctuation(measured)
    den = float(np.dot(x, x) * np.dot(m, m))
    return float(np.dot(x, m) ** 2 / den) if den > 0 else math.nan


def frac(model, measured) -> float:
    """Frequency-response assurance criterion of two records on the same time base: of their
    complex one-sided spectra X, M (Hann-windowed FFT, every bin above 0 Hz),
    |sum conj(X) M|^2 / (sum |X|^2 sum |M|^2); 1 = the same spectrum in amplitude shape and
    phase, 0 = nothing in common."""
    x, m = fluctuation(model), fluctuation(measured)
    w = np.hanning(x.size)
    fx, fm = np.fft.rfft(x * w)[1:], np.fft.rfft(m * w)[1:]
    den = float(np.sum(np.abs(fx) ** 2) * np.sum(np.abs(fm) ** 2))
    return float(np.abs(np.sum(np.conj(fx) * fm)) ** 2 / den) if den > 0 else math.nan


def nperseg_of(n: int) -> int:
    """Welch segment length: half the record (three half-overlapping segments)."""
    return max(8, n // 2)


def welch(x, fs_hz: float, nperseg: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD ((unit)^2/Hz) of the fluctuation, Hann window, half overlap."""
    from scipy.signal import welch as _welch

    x = fluctuation(x)
    n = nperseg or nperseg_of(x.size)
    f, p = _welch(x, fs=fs_hz, window="hann", nperseg=min(n, x.size), noverlap=min(n, x.size) // 2,
                  detrend="constant", scaling="density")
    return f, p


def peak_at(f: np.ndarray, p: np.ndarray, k: int) -> tuple[float, float]:
    """(frequency, amplitude) of the spectral peak at bin ``k``: the frequency from a parabola
    through the log PSD at k-1, k, k+1; the amplitude of the sinusoid holding the peak's power
    (the PSD summed over +-PEAK_HALF_BINS bins): sqrt(2 P)."""
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    freq = float(f[k])
    if 0 < k < len(p) - 1 and min(p[k - 1], p[k], p[k + 1]) > 0:
        a, b, c = np.log(p[k - 1]), np.log(p[k]), np.log(p[k + 1])
        den = a - 2 * b + c
        if den < 0:
            freq += 0.5 * (a - c) / den * df
    lo, hi = max(0, k - PEAK_HALF_BINS), min(len(p), k + PEAK_HALF_BINS + 1)
    power = float(np.sum(p[lo:hi]) * df)
    return freq, math.sqrt(2.0 * power)


def spectral_peaks(f: np.ndarray, p: np.ndarray, *, most: int = MAX_PEAKS) -> list[dict]:
    """The ``most`` largest peaks of a PSD (prominence at least PEAK_PROMINENCE of the largest),
    in order of frequency: bin, frequency_hz, amplitude."""
    from scipy.signal import find_peaks

    if p.size < 3 or not np.any(p > 0):
        return []
    ks, props = find_peaks(p, prominence=PEAK_PROMINENCE * float(p.max()))
    if not len(ks):
        ks = np.array([int(np.argmax(p[1:]) + 1)])
    ks = sorted(sorted(ks, key=lambda k: -p[k])[:most])
    out = []
    for k in ks:
        fr, amp = peak_at(f, p, int(k))
        out.append({"bin": int(k), "frequency_hz": fr, "amplitude": amp})
    return out


def matching_peak(f: np.ndarray, p: np.ndarray, freq_hz: float) -> dict | None:
    """The largest local maximum of ``p`` within +-max(2 bins, 5 %) of ``freq_hz``."""
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    span = max(2 * df, 0.05 * freq_hz)
    idx = np.nonzero((f >= freq_hz - span) & (f <= freq_hz + span))[0]
    idx = idx[(idx > 0) & (idx < len(p) - 1)]
    if not idx.size:
        return None
    k = int(idx[np.argmax(p[idx])])
    fr, amp = peak_at(f, p, k)
    return {"bin": k, "frequency_hz": fr, "amplitude": amp}


def uniform_rate(t_s: np.ndarray) -> float:
    d = np.diff(np.asarray(t_s, float))
    return 1.0 / float(np.median(d))


def tone(x, fs_hz: float, f_hz: float) -> complex:
    """The complex amplitude of the sinusoid at ``f_hz`` in ``x`` (Hann-windowed DFT at that
    one frequency, coherent gain removed): |tone| is its amplitude, angle its phase (cosine,
    at the record's first sample)."""
    x = fluctuation(x)
    w = np.hanning(x.size)
    t = np.arange(x.size) / fs_hz
    return complex(2.0 * np.sum(x * w * np.exp(-2j * np.pi * f_hz * t)) / np.sum(w))


def refine_peak(x, fs_hz: float, f_guess_hz: float, df_hz: float) -> tuple[float, float]:
    """(frequency, amplitude) of the tone near ``f_guess_hz``: |tone(f)| maximized over
    f_guess +- df (a fine grid, then a parabola)."""
    fs_grid = np.linspace(max(1e-9, f_guess_hz - df_hz), f_guess_hz + df_hz, 41)
    mags = np.array([abs(tone(x, fs_hz, f)) for f in fs_grid])
    k = int(np.argmax(mags))
    f = float(fs_grid[k])
    if 0 < k < len(mags) - 1:
        a, b, c = mags[k - 1], mags[k], mags[k + 1]
        den = a - 2 * b + c
        if den < 0:
            f += 0.5 * (a - c) / den * float(fs_grid[1] - fs_grid[0])
    return f, abs(tone(x, fs_hz, f))


def features(t_s, x) -> dict:
    """An accelerometer's figures over a record (the steady window): RMS of the fluctuation
    (m/s^2), and its largest spectral peak's frequency (Hz) and amplitude (m/s^2)."""
    t_s, x = np.asarray(t_s, float), np.asarray(x, float)
    if x.size < 8:
        return {"rms_m_s2": None, "peak_frequency_hz": None, "peak_amplitude_m_s2": None}
    fs = uniform_rate(t_s)
    f, p = welch(x, fs)
    k = int(np.argmax(p[1:]) + 1)
    fr, amp = refine_peak(x, fs, float(f[k]), float(f[1] - f[0]))
    return {"rms_m_s2": rms(x), "peak_frequency_hz": fr, "peak_amplitude_m_s2": amp}
