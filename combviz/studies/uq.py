"""``combviz uq``: Monte Carlo over tolerances (misalignment, clearances, lost preload...,
each a distribution in the study file), each sample one Dask task.

For every component with a wear limit (and every contact group with one) it gives the
distribution of hours to the limit and the probability that the limit is reached before the
inspection interval I (the study's ``interval_h``, default the session's service hours):
P = (samples with hours to limit < I) / (samples that ran), with a 95 % Wilson score interval
(the sampling error of P from a finite number of samples, not a model error).  The same for the
inspection interval itself (the first limit of any component).

Writes ``results.jsonl``, ``uq.csv`` / ``uq.parquet`` (one row per sample), ``uq.json`` and
``uq_hist.png``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from combviz.errors import InputError
from combviz.outdir import check_dir, default_dir, study_dir
from combviz.studies.executor import evaluate_jobs
from combviz.studies.store import check_rerun
from combviz.studies.study import load_study, study_owner
from combviz.studies.sweep import study_jobs
from combviz.studies.tables import flat_rows, write_csv, write_json, write_parquet

INTERVAL = "inspection interval (first limit)"


def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion k / n."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def distribution(hours: list[float], interval_h: float) -> dict:
    h = np.array([x for x in hours if x is not None], float)
    n = len(h)
    k = int(np.sum(h < interval_h))
    fin = h[np.isfinite(h)]

    def pct(q: float) -> float | None:
        return float(np.percentile(fin, q)) if len(fin) else None

    return {"samples": n, "exceed": k, "p_exceed": k / n if n else None,
            "ci95": list(wilson(k, n)) if n else None,
            "p5_h": pct(5), "p50_h": pct(50), "p95_h": pct(95),
            "mean_h": float(np.mean(fin)) if len(fin) else None,
            "min_h": float(np.min(h)) if n else None, "never": int(np.sum(np.isinf(h)))}


def run_uq(study_path: str | Path, out_dir: str | Path | None = None, *,
           scheduler: str | None = None, workers: int | None = None, resume: bool = False,
           quiet: bool = False, fresh: bool = False,
           force: bool = False) -> dict:  # pragma: no mutate block
    from combviz.fileio import atomic_save_figure
    from combviz.studies.plots import histograms

    study = load_study(study_path)
    if study.design != "mc":
        raise InputError("a Monte Carlo study needs design = \"mc\"", file=str(study.path),
                         key="design", value=study.design,
                         expected='"mc" with a distribution for every parameter')
    out = Path(out_dir) if out_dir else default_dir(study.name, file=study.path)
    own = study_owner(study, out_dir, force=force)
    out = check_dir(out, "uq", **own)
    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)
    points = study.points("mc")
    with study_dir(out, "uq", **own):
        records, stats = evaluate_jobs(study_jobs(study, points), out / "results.jsonl",
                                       scheduler=scheduler, workers=workers, resume=resume,
                                       fresh=fresh,
                                       label=f"uq {study.name}", quiet=quiet)
    names = [p.name for p in study.parameters]
    rows = flat_rows(records, names)
    write_csv(rows, out / "uq.csv")
    write_parquet(rows, out / "uq.parquet")
    ok = [r["result"] for r in records if not r["result"].get("error")]
    I = study.interval_h  # noqa: E741 - the interval, as in the docs
    comps: dict[str, list] = {}
    groups: dict[str, list] = {}
    for f in ok:
        for c, v in (f.get("components") or {}).items():
            if v.get("limit_mm") is not None:
                comps.setdefault(c, []).append(v.get("hours_to_limit"))
        for g, v in (f.get("groups") or {}).items():
            if v.get("limit_mm") is not None:
                groups.setdefault(g, []).append(v.get("hours_to_limit"))
    interval = [f.get("inspection_interval_h") if f.get("inspection_interval_h") is not None
                else math.inf for f in ok]
    set_by: dict[str, int] = {}
    for f in ok:
        c = (f.get("set_by") or {}).get("component") or "none"
        set_by[c] = set_by.get(c, 0) + 1
    summary = {
        "study": str(study.path), "session": str(study.session_path), "interval_h": I,
        "samples": len(points), "ran": len(ok), "failed": len(records) - len(ok),
        "computed": stats.done, "skipped": stats.skipped, "interrupted": stats.interrupted,
        "lost": stats.lost,
        "wall_s": stats.wall_s,
        "parameters": {p.name: {"keys": list(p.keys), "unit": p.unit,
                                "distribution": p.distribution,
                                "mean": p.mean, "std": p.std, "min": p.lo, "max": p.hi,
                                "mode": p.mode, "deviation": p.deviation, "session_value": p.base}
                       for p in study.parameters},
        "components": {c: distribution(h, I) for c, h in comps.items()},
        "groups": {g: distribution(h, I) for g, h in groups.items()},
        "inspection_interval": distribution(interval, I),
        "interval_set_by": set_by,
        "note": "P = fraction of samples whose hours to limit are below the interval; ci95 is "
                "the Wilson score interval of that fraction (sampling error only)",
    }
    write_json(summary, out / "uq.json")
    panels = [{"label": c, "hours": h, "p_exceed": summary["components"][c]["p_exceed"],
               "ci": summary["components"][c]["ci95"]} for c, h in comps.items()]
    panels.append({"label": INTERVAL, "hours": interval,
                   "p_exceed": summary["inspection_interval"]["p_exceed"],
                   "ci": summary["inspection_interval"]["ci95"]})
    if ok:
        fig = histograms(panels, interval_h=I,
                         title=f"{study.name}: hours to wear limit over {len(ok)} samples")
        atomic_save_figure(fig, out / "uq_hist.png")
    from combviz.report.study_reports import write_uq_report

    write_uq_report(out, summary, records)  # report.md, report.html
    summary["out"] = str(out)
    return summary
