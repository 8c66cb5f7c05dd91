"""The correlation's files: ``correlation.md`` and a self-contained ``correlation.html``,
``correlation.csv`` (one row per channel), ``correlation_peaks.csv`` (one row per spectral
peak) and the figures (time histories, spectra, transfer ratios)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from combviz.correlate.analysis import (
    FREQUENCY_TOLERANCE,
    PHASE_TOLERANCE_DEG,
    Correlation,
)
from combviz.fileio import atomic_save_figure, atomic_write_text
from combviz.report._util import md_table

G0 = 9.80665
MODEL_COLOUR, MEASURED_COLOUR = "#4C72B0", "#C44E52"
FIGURES = {"time": "correlation_time.png", "psd": "correlation_psd.png",
           "transfer": "correlation_transfer.png"}
CSV_FIELDS = ["channel", "flagged", "rms_model_m_s2", "rms_measured_m_s2", "rms_error_m_s2",
              "rms_error_relative", "rms_ratio", "correlation", "trac", "frac", "phase_deg",
              "lag_s", "peak_model_frequency_hz", "peak_measured_frequency_hz",
              "peak_frequency_error", "peak_model_amplitude_m_s2", "peak_measured_amplitude_m_s2",
              "peak_amplitude_ratio", "transfer_reference", "transfer_model_ratio",
              "transfer_measured_ratio", "why"]
PEAK_FIELDS = ["channel", "model_frequency_hz", "measured_frequency_hz", "frequency_error",
               "model_amplitude_m_s2", "measured_amplitude_m_s2", "amplitude_ratio"]


def _g(x, sig=4):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{sig}g}"


def _acc(x):
    """m/s^2 with g beside it."""
    return "-" if x is None else f"{x:.4g} m/s² ({x / G0:.3g} g)"


def main_peak(ch: dict) -> dict | None:
    return max(ch["peaks"], key=lambda p: p["model_amplitude_m_s2"]) if ch["peaks"] else None


def rows(c: Correlation) -> list[dict]:
    tr = {t["channel"]: t for t in c.transfer}
    out = []
    for ch in c.channels:
        p = main_peak(ch) or {}
        t = tr.get(ch["channel"], {})
        out.append({
            **{k: ch[k] for k in ("channel", "flagged", "rms_model_m_s2", "rms_measured_m_s2",
                                  "rms_error_m_s2", "rms_error_relative", "rms_ratio",
                                  "correlation", "trac", "frac", "phase_deg", "lag_s")},
            "peak_model_frequency_hz": p.get("model_frequency_hz"),
            "peak_measured_frequency_hz": p.get("measured_frequency_hz"),
            "peak_frequency_error": p.get("frequency_error"),
            "peak_model_amplitude_m_s2": p.get("model_amplitude_m_s2"),
            "peak_measured_amplitude_m_s2": p.get("measured_amplitude_m_s2"),
            "peak_amplitude_ratio": p.get("amplitude_ratio"),
            "transfer_reference": t.get("reference"), "transfer_model_ratio": t.get("model_ratio"),
            "transfer_measured_ratio": t.get("measured_ratio"),
            "why": "; ".join(ch["why"]) or ch.get("note", "")})
    return out


def _csv(fields, data) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in data:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in fields})
    return buf.getvalue()


def _grid(n: int) -> tuple[Figure, list]:
    cols = min(3, n)
    nrows = math.ceil(n / cols)
    h = 2.3 * nrows + 0.6
    fig = Figure(figsize=(4.2 * cols, h))  # a fixed layout: constrained layout costs seconds
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.08 if cols > 1 else 0.16, right=0.98, bottom=0.55 / h,
                        top=1 - 0.55 / h, hspace=0.75, wspace=0.32)
    axes = fig.subplots(nrows, cols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, list(axes[:n])


def figure_time(c: Correlation) -> Figure:
    fig, axes = _grid(len(c.channels))
    for ax, ch in zip(axes, c.channels, strict=True):
        nm = ch["channel"]
        x, m = c.model[nm], c.measured[nm]
        ax.plot(c.t_s, m - m.mean(), color=MEASURED_COLOUR, lw=0.9, label="measured")
        ax.plot(c.t_s, x - x.mean(), color=MODEL_COLOUR, lw=0.9, label="model")
        ax.set_title(f"{nm}{'  (flagged)' if ch['flagged'] else ''}  TRAC {ch['trac']:.2f}",
                     fontsize=9)
        ax.set_xlabel("model time (s)", fontsize=8)
        ax.set_ylabel("m/s²", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Time histories over the steady window (measured shifted by "
                 f"{c.offset_s * 1e3:+.3f} ms)", fontsize=10)
    return fig


def figure_psd(c: Correlation) -> Figure:
    fig, axes = _grid(len(c.channels))
    for ax, ch in zip(axes, c.channels, strict=True):
        sp = c.spectra[ch["channel"]]
        f = sp["f_hz"][1:]
        ax.semilogy(f, sp["measured"][1:], color=MEASURED_COLOUR, lw=0.9, label="measured")
        ax.semilogy(f, sp["model"][1:], color=MODEL_COLOUR, lw=0.9, label="model")
        for p in ch["peaks"]:
            ax.axvline(p["model_frequency_hz"], color="#999999", lw=0.5, ls=":")
        ax.set_title(f"{ch['channel']}  FRAC {ch['frac']:.2f}", fontsize=9)
        ax.set_xlabel("frequency (Hz)", fontsize=8)
        ax.set_ylabel("PSD (m/s²)²/Hz", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle("Welch spectra (Hann, half overlap); dotted: the model's peaks", fontsize=10)
    return fig


def figure_transfer(c: Correlation) -> Figure:
    fig, axes = _grid(max(1, len(c.transfer)))
    for ax, t in zip(axes, c.transfer, strict=False):
        f = t["f_hz"][1:]
        ax.semilogy(f, t["measured_h"][1:], color=MEASURED_COLOUR, lw=0.9, label="measured")
        ax.semilogy(f, t["model_h"][1:], color=MODEL_COLOUR, lw=0.9, label="model")
        ax.axvline(t["frequency_hz"], color="#999999", lw=0.5, ls=":")
        ax.set_title(f"{t['channel']} / {t['reference']}", fontsize=9)
        ax.set_xlabel("frequency (Hz)", fontsize=8)
        ax.set_ylabel("|H|", fontsize=8)
        ax.tick_params(labelsize=7)
    if c.transfer:
        axes[0].legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Transfer ratios |P(ref, ch) / P(ref, ref)| against {c.reference}",
                 fontsize=10)
    return fig


def markdown(c: Correlation, *, session: str, measured: str, meta: dict) -> str:
    al = c.offset
    lines = [f"# Correlation: {session} against {measured}", ""]
    n_flag = len(c.flagged)
    lines += [
        f"**{n_flag} of {len(c.channels)} channels flagged**"
        + (f": {', '.join(c.flagged)}." if n_flag else ": the model matches every channel within "
           "the criteria."), "",
        f"- Time offset: measured time = model time + **{al['offset_s'] * 1e3:.3f} ms** "
        f"({al['offset_s']:.6f} s), the lag "
        f"{len(al['agreeing'])} of {len(c.channels)} channels agree on "
        f"({', '.join(al['agreeing'])}); searched within +-{al['max_offset_s']:.4g} s; "
        f"correlation at the offset {al['peak']:.3f}"
        + (f", next-best peak {al['second_peak']:.3f}" if al["second_peak"] is not None else "")
        + (" — **ambiguous**: the records do not fix the offset to one cycle (include the "
           "start-up, or limit --max-offset)" if al["ambiguous"] else "") + ".",
        f"- Compared over the model's steady window {c.window[0]:.4g}–{c.window[1]:.4g} s "
        f"(model time), {len(c.t_s)} samples at {c.fs_hz:.5g} Hz (the coarser of the two "
        f"records; the finer low-pass filtered first).",
        f"- Model: {meta.get('model_samples')} samples at {meta.get('model_rate_hz', 0):.5g} Hz; "
        f"measured: {meta.get('measured_samples')} samples at "
        f"{meta.get('measured_rate_hz', 0):.5g} Hz, {meta.get('measured_kind')}.",
    ]
    if c.missing:
        lines.append(f"- Accelerometers of the model the measured file lacks (not compared): "
                     f"{', '.join(c.missing)}.")
    lines += ["", "Criteria (a channel is flagged when one fails): TRAC and FRAC at least "
              f"{meta['min_assurance']:g}; RMS and each main spectral peak's amplitude, model / "
              f"measured, within 1 ± {meta['tolerance']:g}; peak frequency within "
              f"{100 * FREQUENCY_TOLERANCE:g} %; phase at the main peak within "
              f"±{PHASE_TOLERANCE_DEG:g}°. All measures are of the fluctuation (mean removed: "
              "test accelerometers are AC-coupled, the model's read a − g). A channel whose "
              "model and measured RMS are both below 1e-3 of the largest channel's is not "
              "excited (a lateral channel of a symmetric can): reported, not judged.", "",
              "## Channels", ""]
    hdr = ["channel", "RMS model", "RMS measured", "RMS error", "model/measured", "r", "TRAC",
           "FRAC", "phase (°)", "flag"]
    tab = []
    for ch in c.channels:
        tab.append([ch["channel"], _acc(ch["rms_model_m_s2"]), _acc(ch["rms_measured_m_s2"]),
                    f"{_acc(ch['rms_error_m_s2'])}, {100 * ch['rms_error_relative']:.1f} %",
                    _g(ch["rms_ratio"], 3), _g(ch["correlation"], 3), _g(ch["trac"], 3),
                    _g(ch["frac"], 3),
                    "-" if ch["phase_deg"] is None else f"{ch['phase_deg']:+.1f}",
                    "; ".join(ch["why"]) or ch.get("note") or "ok"])
    lines += [md_table(hdr, tab), "", "## Spectral peaks", "",
              "The model's peaks (Welch PSD, up to five, each refined on the record's tone) and "
              "the measured peak within ±max(2 bins, 5 %) of each.", ""]
    ptab = []
    for ch in c.channels:
        for p in ch["peaks"]:
            ptab.append([ch["channel"], _g(p["model_frequency_hz"]), _g(p["measured_frequency_hz"]),
                         "-" if p["frequency_error"] is None else
                         f"{100 * p['frequency_error']:+.2f} %",
                         _acc(p["model_amplitude_m_s2"]), _acc(p["measured_amplitude_m_s2"]),
                         _g(p["amplitude_ratio"], 3)])
    lines += [md_table(["channel", "model f (Hz)", "measured f (Hz)", "f error", "model amplitude",
                        "measured amplitude", "model/measured"], ptab), ""]
    if c.transfer:
        t0 = c.transfer[0]
        lines += ["## Transfer ratios", "",
                  f"Each channel over the reference {c.reference} at {t0['frequency_hz']:.4g} Hz "
                  "(the reference's main model peak): magnitude and phase of ch / ref.", ""]
        lines += [md_table(["channel", "model |H|", "measured |H|", "model/measured",
                            "model phase (°)", "measured phase (°)"],
                           [[t["channel"], _g(t["model_ratio"]), _g(t["measured_ratio"]),
                             _g(t["ratio_of_ratios"], 3), f"{t['model_phase_deg']:+.1f}",
                             f"{t['measured_phase_deg']:+.1f}"] for t in c.transfer]), ""]
    lines += ["## Figures", "",
              f"![time histories]({FIGURES['time']})", "",
              f"![spectra]({FIGURES['psd']})", ""]
    if c.transfer:
        lines += [f"![transfer ratios]({FIGURES['transfer']})", ""]
    lines += ["Files: correlation.csv (one row per channel, SI), correlation_peaks.csv (one row "
              "per peak), correlation_targets.toml (the measured figures as accelerometer targets "
              "of combviz calibrate), model/ (the model's run: summary.json, contacts.csv, "
              "timeseries.npz"
              + (", recording.rrd with both signals under correlation/<channel>"
                 if meta.get("recorded") else "") + ").", ""]
    return "\n".join(lines)


def write_files(folder: Path, c: Correlation, *, session: str, measured: str, meta: dict
                ) -> list[str]:
    """Write every correlation file into ``folder`` (atomically each); their names."""
    from combviz.report.html import write_html

    folder = Path(folder)
    atomic_write_text(folder / "correlation.csv", _csv(CSV_FIELDS, rows(c)))
    atomic_write_text(folder / "correlation_peaks.csv", _csv(
        PEAK_FIELDS, [{"channel": ch["channel"], **p} for ch in c.channels for p in ch["peaks"]]))
    atomic_save_figure(figure_time(c), folder / FIGURES["time"])
    atomic_save_figure(figure_psd(c), folder / FIGURES["psd"])
    names = ["correlation.csv", "correlation_peaks.csv", FIGURES["time"], FIGURES["psd"]]
    if c.transfer:
        atomic_save_figure(figure_transfer(c), folder / FIGURES["transfer"])
        names.append(FIGURES["transfer"])
    atomic_write_text(folder / "correlation_targets.toml", targets_toml(c, measured=measured))
    names.append("correlation_targets.toml")
    md = folder / "correlation.md"
    atomic_write_text(md, markdown(c, session=session, measured=measured, meta=meta))
    write_html(md, title=f"combviz correlation: {session}")
    return [*names, "correlation.md", "correlation.html"]


def targets_toml(c: Correlation, *, measured: str) -> str:
    """The measured channels' figures over the compared window as accelerometer targets of
    ``combviz calibrate`` (add [parameters] and, if wanted, the group targets)."""
    import tomli_w

    from combviz.correlate.signals import features

    acc = {}
    for nm in c.measured:
        f = features(c.t_s, c.measured[nm])
        acc[nm] = {k: float(v) for k, v in f.items() if v is not None}
    head = (f"# Accelerometer targets measured in {measured} over model time "
            f"{c.window[0]:.4g}-{c.window[1]:.4g} s (written by combviz correlate): RMS of the\n"
            "# fluctuation, the largest spectral peak's frequency and amplitude, SI. Add the\n"
            "# [parameters.\"key.path\"] to fit and run: combviz calibrate SESSION --targets "
            "THIS --out FITTED.toml\n")
    return head + tomli_w.dumps({"source": f"combviz correlate of {measured}",
                                 "accelerometers": acc})


def as_json(c: Correlation) -> dict:
    """The correlation without its arrays (for correlation.json)."""
    return {"offset": c.offset, "window_s": list(c.window), "fs_hz": c.fs_hz,
            "reference": c.reference, "missing": c.missing, "flagged": c.flagged,
            "channels": c.channels,
            "transfer": [{k: v for k, v in t.items() if not isinstance(v, np.ndarray)}
                         for t in c.transfer]}
