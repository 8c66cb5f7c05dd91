"""``combviz sweep``: a full-factorial grid, Latin hypercube or Monte Carlo design over any
design or operating values (by key path), each point one Dask task.

Writes ``results.jsonl`` (as points arrive; ``--resume`` continues it), ``sweep.csv`` and
``sweep.parquet`` (one row per point, columns in ``combviz.studies.tables``),
``effects.csv`` and ``tornado.png`` (each parameter's effect on L*V and on hours to limit per
contact group) and ``sweep.json``.

Effect of a parameter on a quantity: on a grid, the mean of the quantity over the points at
the parameter's lowest level and over those at its highest (main effects: averaged over every
other parameter); on an lhs or mc design, a linear least-squares fit of the quantity on all
parameters (each scaled to 0..1 over its range) evaluated at the parameter's two ends with the
others at their means.  Both are shown as % of the quantity's mean over the sweep.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from combviz.outdir import check_dir, default_dir, study_dir
from combviz.studies.executor import Job, evaluate_jobs
from combviz.studies.store import check_rerun
from combviz.studies.study import Study, load_study, study_owner
from combviz.studies.tables import flat_rows, write_csv, write_json, write_parquet

QUANTITIES = ("lv_w", "hours_to_limit")


def study_jobs(study: Study, points=None) -> list[Job]:
    points = study.points() if points is None else points
    return [Job(p, study.task(study.overrides_of(p.values))) for p in points]


def _num(x) -> float:
    return float(x) if isinstance(x, int | float) and not isinstance(x, bool) else math.nan


def effects(study: Study, records: list[dict], *, design: str | None = None) -> list[dict]:
    """Low- and high-end effect of every parameter on L*V and hours to limit of every group."""
    design = design or study.design
    ok = [r for r in records if not r["result"].get("error")]
    groups: list[str] = []
    for r in ok:
        for g in r["result"].get("groups") or {}:
            if g not in groups:
                groups.append(g)
    out = []
    if not ok:
        return out
    X = np.array([[_num(r["params"].get(p.name)) for p in study.parameters] for r in ok])
    for g in groups:
        for q in QUANTITIES:
            y = np.array([_num((r["result"]["groups"].get(g) or {}).get(q)) for r in ok])
            good = np.isfinite(y)
            if good.sum() < 2:
                continue
            mean = float(np.mean(y[good]))
            if design == "grid":
                lows, highs = _main_effects(study, X[good], y[good])
            else:
                lows, highs = _linear_effects(study, X[good], y[good])
            for j, (p, lo, hi) in enumerate(zip(study.parameters, lows, highs, strict=True)):
                scale = abs(mean) if mean != 0 else 1.0
                col = X[good][:, j]
                span = f"{_fmt(np.nanmin(col), p.unit)} to {_fmt(np.nanmax(col), p.unit)}"
                tick = f"{p.label}\n{span}"
                out.append({"group": g, "quantity": q, "parameter": p.name, "label": p.label,
                            "tick": tick, "points": int(good.sum()),
                            "mean": mean, "low": lo, "high": hi,
                            "low_pct": None if lo is None else 100 * (lo - mean) / scale,
                            "high_pct": None if hi is None else 100 * (hi - mean) / scale,
                            "change_pct": None if lo is None or hi is None
                            else 100 * (hi - lo) / scale})
    return out


def _fmt(x: float, unit: str) -> str:
    """A parameter value for a chart: lengths in mm, angles in deg, else SI."""
    if unit == "m":
        return f"{1e3 * x:.3g} mm"
    if unit == "rad":
        return f"{math.degrees(x):.3g} deg"
    return f"{x:.3g} {unit}".strip()


def _main_effects(study, X, y):
    lows, highs = [], []
    for j, _p in enumerate(study.parameters):
        col = X[:, j]
        lo_v, hi_v = np.nanmin(col), np.nanmax(col)
        if lo_v == hi_v:
            lows.append(None)
            highs.append(None)
            continue
        lows.append(float(np.mean(y[np.isclose(col, lo_v)])))
        highs.append(float(np.mean(y[np.isclose(col, hi_v)])))
    return lows, highs


def _linear_effects(study, X, y):
    lo = np.nanmin(X, axis=0)
    hi = np.nanmax(X, axis=0)
    span = np.where(hi > lo, hi - lo, 1.0)
    U = (X - lo) / span
    A = np.column_stack([np.ones(len(U)), U])
    beta, *_ = np.linalg.lstsq(A, y, rcond=None)
    um = U.mean(axis=0)
    base = beta[0] + float(beta[1:] @ um)
    lows, highs = [], []
    for j in range(U.shape[1]):
        if hi[j] == lo[j]:
            lows.append(None)
            highs.append(None)
            continue
        lows.append(float(base + beta[j + 1] * (0.0 - um[j])))
        highs.append(float(base + beta[j + 1] * (1.0 - um[j])))
    return lows, highs


def best_point(records: list[dict]) -> dict | None:
    ok = [r for r in records if not r["result"].get("error")
          and isinstance(r["result"].get("inspection_interval_h"), int | float)]
    return max(ok, key=lambda r: r["result"]["inspection_interval_h"], default=None)


def run_sweep(study_path: str | Path, out_dir: str | Path | None = None, *,
              scheduler: str | None = None, workers: int | None = None, resume: bool = False,
              quiet: bool = False, fresh: bool = False, force: bool = False) -> dict:
    from combviz.fileio import atomic_save_figure
    from combviz.studies.plots import tornado

    study = load_study(study_path)
    out = Path(out_dir) if out_dir else default_dir(study.name, file=study.path)
    own = study_owner(study, out_dir, force=force)
    out = check_dir(out, "sweep", **own)
    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)
    jobs = study_jobs(study)
    with study_dir(out, "sweep", **own):
        records, stats = evaluate_jobs(jobs, out / "results.jsonl", scheduler=scheduler,
                                       workers=workers, resume=resume, fresh=fresh,
                                       label=f"sweep {study.name}", quiet=quiet)
    names = [p.name for p in study.parameters]
    rows = flat_rows(records, names)
    write_csv(rows, out / "sweep.csv")
    write_parquet(rows, out / "sweep.parquet")
    eff = effects(study, records)
    write_csv(eff, out / "effects.csv")
    groups = list(dict.fromkeys(e["group"] for e in eff))
    if eff:
        n_ok = sum(1 for r in records if not r["result"].get("error"))
        fig = tornado(eff, groups=groups, points=n_ok,
                      title=f"{study.name}: effect of each parameter ({study.design}, "
                            f"{len(records)} points)")
        atomic_save_figure(fig, out / "tornado.png")
    best = best_point(records)
    failed = [r for r in records if r["result"].get("error")]
    report = {
        "study": str(study.path), "session": str(study.session_path), "design": study.design,
        "parameters": {p.name: {"keys": list(p.keys), "label": p.label, "unit": p.unit,
                                "levels": list(p.levels) if p.levels else None,
                                "min": p.lo, "max": p.hi} for p in study.parameters},
        "run": study.run, "points": stats.total, "computed": stats.done,
        "skipped": stats.skipped, "failed": len(failed), "interrupted": stats.interrupted,
        "lost": stats.lost,
        "wall_s": stats.wall_s,
        "throughput_points_per_s": stats.done / stats.wall_s if stats.wall_s > 0 else None,
        "best_interval": None if best is None else {
            "id": best["id"], "params": best["params"],
            "inspection_interval_h": best["result"]["inspection_interval_h"],
            "set_by": best["result"].get("set_by")},
        "errors": [{"id": r["id"], "params": r["params"], "error": r["result"]["error"]}
                   for r in failed],
        "effects": eff,
    }
    write_json(report, out / "sweep.json")
    from combviz.report.study_reports import write_sweep_report

    write_sweep_report(out, report, records)  # report.md, report.html
    report["out"] = str(out)
    report["stats"] = stats
    return report
