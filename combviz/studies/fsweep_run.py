"""``combviz frequency-sweep``'s runner: the checked sweep of a session (``FrequencySweep``:
drive, points, run settings, tasks), its installed modes and ``run_frequency_sweep`` (the Dask
tasks, the refinement rounds, then ``fsweep_report``'s outputs). The drive, the points, the
peaks and the rows, which the report uses too, are in ``combviz.studies.fsweep``."""

from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

from combviz.errors import InputError
from combviz.studies.fsweep import (
    DEFAULT_BAND_PCT,
    DEFAULT_POINTS,
    DEFAULT_REFINE,
    HARMONICS,
    KIND,
    MIN_STEPS_PER_CYCLE,
    SAMPLES_PER_CYCLE,
    _f,
    _hz,
    drive_overrides,
    find_drive,
    highest_harmonic_hz,
    initial_frequencies,
    point_run,
    refine_frequencies,
)

# ------------------------------------------------------------------------------ the sweep


class FrequencySweep:
    """A checked frequency sweep of a session: its drive, points, run settings and tasks."""

    def __init__(self, session_path: str | Path, *, f_from, f_to, points: int = DEFAULT_POINTS,
                 refine: int = DEFAULT_REFINE, band_pct: float = DEFAULT_BAND_PCT,
                 cycles: int | None = None, harmonics: str = "scale"):
        from combviz.engine.world import build_world
        from combviz.design.load import load_session, read_toml
        from combviz.studies.evaluate import absolute_session

        self.session_path = Path(session_path)
        f_lo = _hz(f_from, key="--from")
        f_hi = _hz(f_to, key="--to")
        if not 0 < f_lo < f_hi:
            raise InputError("expected 0 < --from < --to", key="--from",
                             value=f"{f_from} to {f_to}", expected="e.g. --from 50 --to 400")
        if isinstance(points, bool) or not isinstance(points, int) or points < 2:
            raise InputError("a sweep needs at least 2 points", key="--points", value=points,
                             expected="a whole number >= 2")
        from combviz.studies.study import MAX_POINTS

        if points > MAX_POINTS:  # before a frequency is made (docs/studies.md, Sizing)
            raise InputError(f"the sweep would have {points:,} points, more than the limit of "
                             f"{MAX_POINTS:,} (docs/studies.md, Sizing)", key="--points",
                             value=points, expected=f"at most {MAX_POINTS:,} points")
        if isinstance(refine, bool) or not isinstance(refine, int) or not 0 <= refine <= 8:
            raise InputError("expected a whole number of refinement rounds from 0 to 8",
                             key="--refine", value=refine)
        if not (isinstance(band_pct, int | float) and 0 < band_pct < 100):
            raise InputError("expected a band in percent of the operating frequency, "
                             "between 0 and 100", key="--band", value=band_pct)
        if cycles is not None and (isinstance(cycles, bool) or not isinstance(cycles, int)
                                   or cycles < 2):
            raise InputError("expected at least 2 steady cycles", key="--cycles", value=cycles)
        if harmonics not in HARMONICS:
            raise InputError("unknown harmonics rule", key="--harmonics", value=harmonics,
                             expected=" or ".join(HARMONICS))
        if not self.session_path.exists():
            raise InputError("session not found", file=str(self.session_path),
                             expected="a session or design file")
        sess = load_session(self.session_path, install=False)
        self.name = sess.name
        self.file = str(self.session_path)
        self.drive = find_drive(sess.raw_design, sess.design, file=str(sess.design_path))
        self.run = sess.design.run
        self.dt_s = self.run.dt_s
        # the design's own time-step check (combviz check): explicit stability of every element
        world = build_world(sess.design, dt_s=self.dt_s, design_file=str(sess.design_path))
        try:
            self.stability = max(world.stability, key=lambda s: s[1], default=None)
        finally:
            world.close()
        self.f_from, self.f_to = f_lo, f_hi
        self.points, self.refine, self.band_pct = points, refine, float(band_pct)
        self.cycles, self.harmonics = cycles, harmonics
        self.f0 = self.drive.f0_hz
        f_top = highest_harmonic_hz(self.drive, f_hi, harmonics)
        steps = 1.0 / (f_top * self.dt_s)
        if steps < MIN_STEPS_PER_CYCLE:
            most = self.f_to * steps / MIN_STEPS_PER_CYCLE
            raise InputError(
                f"the session's time step dt_s = {self.dt_s:g} s cannot resolve {f_top:g} Hz "
                f"(the highest harmonic at --to): {steps:.3g} steps per cycle, at least "
                f"{MIN_STEPS_PER_CYCLE} needed", key="--to", value=f_to,
                expected=f"--to at most {most:.4g} Hz, or a run.dt_s at most "
                         f"{1.0 / (MIN_STEPS_PER_CYCLE * f_top):.3g} s in the session")
        self.session_raw = absolute_session(read_toml(self.session_path),
                                            self.session_path.parent) \
            if sess.path is not None else {"design": str(sess.design_path)}
        self.token = hashlib.sha1(json.dumps(
            [self.session_raw, harmonics, cycles, MIN_STEPS_PER_CYCLE, SAMPLES_PER_CYCLE],
            sort_keys=True, default=str).encode()).hexdigest()[:12]
        from combviz.design.model import Run

        for f in (f_lo, f_hi):  # the longest and the finest run must be valid runs
            try:
                Run.model_validate({**self.run.model_dump(), **self.run_of(f)})
            except Exception as exc:
                raise InputError(f"the run at {f:g} Hz is not a valid run ({exc})",
                                 key="--from" if f == f_lo else "--to", value=f) from None
        self.min_step_hz = (f_hi - f_lo) / (points - 1) / 2 ** refine

    def run_of(self, f_hz: float) -> dict:
        return point_run(self.run, f_hz, self.f0, highest_harmonic_hz(self.drive, f_hz,
                                                                      self.harmonics),
                         cycles=self.cycles)

    def job(self, f_hz: float, index: int, round_: int):
        from combviz.studies.executor import Job
        from combviz.studies.study import Point, point_id

        values = {"frequency_hz": _f(f_hz)}
        pt = Point(point_id(self.token, values, prefix="f"), index, values)
        task = {"session": self.session_raw, "overrides": drive_overrides(self.drive, f_hz,
                                                                          self.harmonics),
                "run": self.run_of(f_hz), "name": self.session_path.stem,
                "label": f"{self.session_path} (at {f_hz:g} Hz)", "motion_amplitudes": True}
        return Job(pt, task, extra={"round": round_, "highest_harmonic_hz": highest_harmonic_hz(
            self.drive, f_hz, self.harmonics)})


def installed_modes(sw: "FrequencySweep", *, quiet: bool = False):
    """(modes, note): the linearized modes of the session's installed assembly up to the sweep's
    highest frequency, junctions stuck as at rest (``combviz modes``), to mark on the curves; in
    service the junctions micro-slip, so a resonance peak sits at or below its stuck mode.
    (None, why) where they cannot be computed (the sweep goes on without them)."""
    from combviz.errors import CombvizError
    from combviz.modes import compute_modes
    from combviz.design.load import load_session

    try:
        sess = load_session(sw.session_path)
        res = compute_modes(sess.design, max_hz=1.25 * sw.f_to, design_file=str(sess.design_path))
    except CombvizError as exc:
        why = f"modes not computed: {exc}"
        if not quiet:
            print(f"combviz: {why}", file=sys.stderr)
        return None, why
    marks = [(float(f), f"{lab} (junctions stuck)")
             for f, lab in zip(res.frequencies_hz, res.dominant, strict=True) if f > 1.0]
    n = len(marks)
    return marks, (f"{n} mode{'' if n == 1 else 's'} of the installed assembly up to "
                   f"{1.25 * sw.f_to:g} Hz, "
                   "junctions stuck as at rest (combviz modes)")


def run_frequency_sweep(session_path: str | Path, out_dir: str | Path | None = None, *,
                        f_from, f_to, points: int = DEFAULT_POINTS,
                        refine: int = DEFAULT_REFINE, band_pct: float = DEFAULT_BAND_PCT,
                        cycles: int | None = None, harmonics: str = "scale",
                        scheduler: str | None = None, workers: int | None = None,
                        resume: bool = False, quiet: bool = False, modes=None,
                        client=None, fresh: bool = False, force: bool = False) -> dict:
    """Run the sweep and write its outputs to ``out_dir`` (default runs/<session>_fsweep).
    ``client``: an existing distributed.Client to use (else one from ``study_client``).
    ``modes``: optional modes to mark (see ``mode_marks``), or "installed": the installed
    assembly's own (``installed_modes``).  Returns the report dict."""
    import contextlib

    from combviz.outdir import check_dir, default_dir, session_owner, study_dir
    from combviz.studies.executor import RunStats, run_points, study_client
    from combviz.studies.store import ResultStore, check_rerun

    sw = FrequencySweep(session_path, f_from=f_from, f_to=f_to, points=points, refine=refine,
                        band_pct=band_pct, cycles=cycles, harmonics=harmonics)
    out = Path(out_dir) if out_dir else default_dir(sw.name, file=sw.file, fmt="{}_fsweep")
    own = {"owner": session_owner(sw.file, sw.name), "force": force,
           "key": "--out" if out_dir else "name", "file": None if out_dir else sw.file}
    out = check_dir(out, KIND, **own)
    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)  # before the modes' work
    modes_note = None
    if isinstance(modes, str) and modes == "installed":
        modes, modes_note = installed_modes(sw, quiet=quiet)
    sw.modes_note = modes_note
    total = RunStats()
    t0 = time.perf_counter()
    jobs_all = []
    with study_dir(out, KIND, **own), ResultStore(out / "results.jsonl", resume=resume,
                                                    fresh=fresh,
                                                    required={"round": 0,
                                                              "highest_harmonic_hz": 1.0}
                                                    ) as store:
        freqs = initial_frequencies(sw.f_from, sw.f_to, sw.points, sw.f0)
        ctx = contextlib.nullcontext(client) if client is not None else None
        cl = None
        try:
            for rnd in range(sw.refine + 1):
                if rnd > 0:
                    recs = [store.records[j.point.id] for j in jobs_all if j.point.id in store]
                    freqs = refine_frequencies(recs, sw.f0, min_step_hz=sw.min_step_hz)
                    if not freqs:
                        break
                jobs = [sw.job(f, len(jobs_all) + i, rnd) for i, f in enumerate(freqs)]
                jobs_all += jobs
                pending = [j for j in jobs if j.point.id not in store]
                if pending and cl is None:
                    ctx = ctx or study_client(scheduler, workers, quiet=quiet)
                    cl = ctx.__enter__()
                label = f"frequency sweep {sw.name}" + (f", refinement {rnd}" if rnd else "")
                st = run_points(cl, jobs, store, label=label, progress=not quiet)
                total.total += st.total
                total.skipped += st.skipped
                total.done += st.done
                total.lost += st.lost
                if st.interrupted or st.lost:
                    total.interrupted = st.interrupted
                    break
        finally:
            if cl is not None and client is None:
                ctx.__exit__(None, None, None)
        records = []
        seen = set()
        for j in jobs_all:
            if j.point.id in store and j.point.id not in seen:
                seen.add(j.point.id)
                records.append(store.records[j.point.id])
    total.wall_s = time.perf_counter() - t0
    from combviz.studies.fsweep_report import write_outputs

    rep = write_outputs(sw, records, out, total, modes=modes)
    rep["out"] = str(out)
    rep["stats"] = total
    rep["modes_note"] = modes_note
    return rep
