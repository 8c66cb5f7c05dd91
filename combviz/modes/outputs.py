"""What ``combviz modes`` writes: modes.md, modes.csv, modes.png (mode shapes) and a recording
(recording.rrd) animating each mode in turn."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np

from combviz.fileio import atomic_save_figure, atomic_write_text

ANIM_SEGMENT_S = 1.0  # each mode's stretch of the recording's timeline
ANIM_CYCLES = 2  # cycles of the mode shown in it (slowed down: the timeline is not real time)
ANIM_FRAMES_PER_CYCLE = 24
ANIM_AMPLITUDE_M = 1e-5  # the largest body-point displacement, true (the recording magnifies)
_DOF = ("x", "y", "z", "rx", "ry", "rz")


def summary_lines(res) -> list[str]:
    """The lines the command prints: each mode, and where the operating frequency sits."""
    out = []
    for k, (f, d) in enumerate(zip(res.frequencies_hz, res.dominant, strict=True)):
        out.append(f"  mode {k + 1:2d}  {f:8.1f} Hz  {d}")
    if not len(res.frequencies_hz):
        out.append(f"  no mode below {res.max_hz:g} Hz")
    out.append("  " + operating_text(res))
    return out


def operating_text(res) -> str:
    f = res.operating_hz
    if f is None:
        return "operating frequency: the design has no harmonic load"
    near = res.nearest()
    if not near:
        return f"operating frequency {f:g} Hz: no elastic mode below {res.max_hz:g} Hz"
    parts = [f"mode {n['mode']} at {n['frequency_hz']:.1f} Hz ({n['separation_pct']:+.1f} %, "
             f"{n['dominant']})" for n in near]
    return f"operating frequency {f:g} Hz sits between " + " and ".join(parts) if len(near) == 2 \
        else f"operating frequency {f:g} Hz: nearest {parts[0]}"


def modes_csv(res) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["mode", "frequency_hz", "dominant_body", "dominant_dof", "dominant",
                *[f"participation_{b}" for b in res.body_names], "separation_from_operating_pct"])
    for k, f in enumerate(res.frequencies_hz):
        b = int(np.argmax(res.participation[k]))
        j = int(np.argmax(res.participation_dof[k, b]))
        sep = "" if not res.operating_hz else f"{100 * (f - res.operating_hz) / res.operating_hz:.3f}"
        w.writerow([k + 1, f"{f:.6g}", res.body_names[b], _DOF[j], res.dominant[k],
                    *[f"{p:.4f}" for p in res.participation[k]], sep])
    return buf.getvalue()


def modes_md(res, *, session: str, design_file: str, wall_s: float) -> str:
    L = [f"# Modes of {session}", "",
         f"Design `{res.design_name}` ({design_file}): the linearized modes of the "
         f"{'installed assembly about its static equilibrium (the settled state a run starts from)' if res.installed else 'assembly about its static equilibrium (relaxed from the declared assembly)'}"
         f", below {res.max_hz:g} Hz.", "",
         f"**{operating_text(res)}**", ""]
    L += ["| mode | frequency (Hz) | dominant | " + " | ".join(res.body_names) + " |",
          "|---:|---:|---|" + "---:|" * len(res.body_names)]
    for k, f in enumerate(res.frequencies_hz):
        L.append(f"| {k + 1} | {f:.1f} | {res.dominant[k]} | "
                 + " | ".join(f"{100 * p:.0f} %" for p in res.participation[k]) + " |")
    if not len(res.frequencies_hz):
        L.append(f"| — | — | no mode below {res.max_hz:g} Hz | " + " | ".join("" for _ in res.body_names) + " |")
    higher = [f for f in (res.all_frequencies_hz if res.all_frequencies_hz is not None else [])
              if f >= res.max_hz][:5]
    if higher:
        L += ["", "Next modes above the limit: " + ", ".join(f"{f:.0f} Hz" for f in sorted(higher)) + "."]
    L += ["", "Participation: each body's share of the mode's kinetic energy. Dominant: the body "
          "with the largest share and its largest degree of freedom (assembly axes).", ""]
    L += ["## How it was linearized", "",
          "- Mass matrix: each moving body's mass and inertia at its equilibrium pose, in the "
          "generalized coordinates below (free bodies and multibody bases: COM displacement and a "
          "small rotation, world axes; joints: their own coordinates), through PyBullet's "
          "kinematics" + (f"; against PyBullet's calculateMassMatrix: {res.mass_check:.1e} "
                          "largest relative difference" if res.mass_check is not None else "") + ".",
          "- Stiffness matrix: central differences of the generalized forces combviz's own kernel "
          "computes (contacts, spring elements, static loads, joint springs, gravity) about the "
          f"equilibrium, perturbation {res.perturbation_m:.0e} m / rad; repeated at 4x that "
          f"perturbation, the matrix changed by {res.perturbation_check:.1e} of its largest "
          f"entry. Antisymmetric part (friction held along the slip, the equilibrium's residual): "
          f"{res.asymmetry:.1e} of the largest entry (the symmetric part is solved). Generalized "
          f"force residual at the equilibrium: {res.equilibrium_residual_n:.3g} N (N·m).",
          f"- Coordinates ({len(res.dof_labels)}): " + ", ".join(res.dof_labels) + "."]
    if res.locked_dofs:
        L.append("- Joint DOFs with break-away friction are stuck at rest (rigid stick at the "
                 "anchor): locked: " + ", ".join(res.locked_dofs) + ".")
    L += ["- Each contact: stuck (Hertz/linear normal stiffness and the bristle's stick "
          "stiffness, its stick displacement moving with the contact point), sliding (friction at "
          "its kinetic limit: released tangentially, the force held), frictionless (no stick "
          "spring), or open (nothing).", ""]
    L += ["## Contacts", "",
          "| contact | group | state | load (N) | k normal (N/m) | k stick (N/m) |",
          "|---|---|---|---:|---:|---:|"]
    for c in res.contacts:
        L.append(f"| {c.name} | {c.group or '—'} | {c.state} | {c.load_n:.1f} | "
                 f"{c.normal_stiffness_n_per_m:.3g} | {c.stick_stiffness_n_per_m:.3g} |")
    counts: dict[tuple[str, str], int] = {}
    for c in res.contacts:
        counts[(c.group or c.name, c.state)] = counts.get((c.group or c.name, c.state), 0) + 1
    L += ["", "By group: " + "; ".join(f"{g}: {n} {s}" for (g, s), n in sorted(counts.items())) + ".",
          "", f"Computed in {wall_s:.1f} s. Files: modes.csv, modes.png (mode shapes), "
          "recording.rrd (each mode animated in turn, `combviz replay`).", ""]
    return "\n".join(L)


def mode_figure(res, path: Path, *, max_modes: int = 9) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = [k for k in range(len(res.frequencies_hz)) if not res.rigid[k]][:max_modes]
    n = len(shown)
    nb = len(res.body_names)
    cols = 3
    rows = 1 + max(1, math.ceil(n / cols))
    fig = plt.figure(figsize=(4.2 * cols, 2.6 * rows), constrained_layout=True)
    gs = fig.add_gridspec(rows, cols)
    ax = fig.add_subplot(gs[0, :])
    fr = res.frequencies_hz
    ax.vlines(fr, 0, 1, color="tab:blue")
    for k in shown:
        ax.text(fr[k], 1.02, str(k + 1), ha="center", fontsize=8)
    if res.operating_hz:
        ax.axvline(res.operating_hz, color="tab:red", ls="--", label=f"operating {res.operating_hz:g} Hz")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlim(0, res.max_hz)
    ax.set_ylim(0, 1.15)
    ax.set_yticks([])
    ax.set_xlabel("frequency (Hz)")
    ax.set_title(f"{res.design_name}: modes below {res.max_hz:g} Hz")
    x = np.arange(6)
    width = 0.8 / max(nb, 1)
    for panel, k in enumerate(shown):
        a = fig.add_subplot(gs[1 + panel // cols, panel % cols])
        for b in range(nb):
            sh = res.body_shapes[k, b]
            a.bar(x + (b - (nb - 1) / 2) * width, np.concatenate([sh[:3], sh[3:] * 0.1]), width,
                  label=f"{res.body_names[b]} ({100 * res.participation[k, b]:.0f} %)")
        a.axhline(0, color="0.5", lw=0.5)
        a.set_xticks(x, ["x", "y", "z", "rx·0.1 m", "ry·0.1 m", "rz·0.1 m"], fontsize=7)
        a.set_title(f"mode {k + 1}: {fr[k]:.1f} Hz\n{res.dominant[k]}", fontsize=8)
        if panel % cols == 0:  # the shape's scale: its largest point displacement is 1
            a.set_ylabel("shape (largest\ndisplacement = 1)", fontsize=7)
        a.legend(fontsize=6, loc="best")
        a.tick_params(labelsize=7)
    if n == 0:
        a = fig.add_subplot(gs[1, :])
        a.axis("off")
        a.text(0.5, 0.5, f"no elastic mode below {res.max_hz:g} Hz", ha="center")
    try:
        return atomic_save_figure(fig, path)
    finally:
        plt.close(fig)


def record_modes(res, path: Path, sim, *, properties: dict | None = None,
                 amplitude_m: float = ANIM_AMPLITUDE_M) -> Path:
    """Each mode animated in turn on the recording's timeline (``ANIM_SEGMENT_S`` each,
    ``ANIM_CYCLES`` cycles, slowed down), the bodies at their true mode shape scaled to
    ``amplitude_m`` and magnified like a run's recording; ``modes/current`` names the mode."""
    from combviz.engine import kernel as K
    from combviz.record import convert as cv
    from combviz.record.recorder import TIMELINE, Recorder

    layout = cv.Layout.from_world(sim.world, sim.design)
    nf = ANIM_CYCLES * ANIM_FRAMES_PER_CYCLE
    dt = ANIM_SEGMENT_S / nf
    rec = Recorder(path, sim.design, layout, dt_s=dt, rate_hz=1.0 / dt,
                   recording_name=f"combviz modes {res.design_name}",
                   properties={"kind": "modes", "modes_amplitude_m": amplitude_m,
                               "modes_segment_s": ANIM_SEGMENT_S, **(properties or {})},
                   window_start_s=0.0, wear_frame_s=1e9)
    rr = rec._rr
    nc = len(layout.contact_names)
    co = np.zeros((nc, K.NCO))
    co[:, K.CO_P:K.CO_P + 3] = res.contact_points_m
    try:
        for k, f in enumerate(res.frequencies_hz):
            t0 = k * ANIM_SEGMENT_S
            rec.rec.set_time(TIMELINE, duration=t0)
            rec.rec.log("modes/current", rr.TextDocument(
                f"mode {k + 1}: {f:.1f} Hz, {res.dominant[k]} (animation slowed down; "
                f"amplitude {amplitude_m * 1e6:g} µm true, magnified)"))
            for j in range(nf):
                s = math.sin(2 * math.pi * j / ANIM_FRAMES_PER_CYCLE)
                rec.log_sample(t0 + j * dt, res.mode_state(k, amplitude_m * s), co)
    finally:
        rec.close()
    return path


def write_modes(res, out_dir: Path, *, session: str, design_file: str, sim=None,
                wall_s: float = 0.0, record: bool = True) -> list[str]:
    """Assemble the output folder beside ``out_dir`` and put it in place; returns the files."""
    from combviz.outdir import abort_partial, commit_dir, partial_dir

    tmp = partial_dir(out_dir, "modes")
    try:
        atomic_write_text(tmp / "modes.md", modes_md(res, session=session,
                                                     design_file=design_file, wall_s=wall_s))
        atomic_write_text(tmp / "modes.csv", modes_csv(res))
        mode_figure(res, tmp / "modes.png")
        if record and sim is not None:
            record_modes(res, tmp / "recording.rrd", sim,
                         properties={"session": session, "design_file": design_file})
        commit_dir(tmp, out_dir, "modes")
    except BaseException:
        abort_partial(tmp)
        raise
    return sorted(p.name for p in Path(out_dir).iterdir() if not p.name.startswith("."))
