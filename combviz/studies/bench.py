"""Throughput of study points on Dask: the same points on a local cluster of 1 worker and on
one of 2 (or any list).  Both clusters are started and warmed up first (a short task on every
worker: imports and the compiled kernel's cache load are not counted), then timed batches
alternate between them ``repeat`` times, so a load that other processes put on the machine
falls on both alike; the best and the median batch of each are reported, with the share of a
core each worker actually had (CPU time of its points over the batch's wall time): on a machine
shared with other work the 2-worker speedup is bounded by the cores left free.  Each run gives
points per second and per minute, the CPU seconds a point costs and their breakdown (median
over the points: load and install, simulate, wear, figures).  ``combviz bench-studies``.

``bench_lhs`` (``combviz bench-studies --lhs [STUDY] --points 1000``): a Latin hypercube of
``points`` designs over a study's parameters (each between its min and max, or its levels'
lowest and highest: ``sessions/stops_sweep.toml`` by default, every point a new geometry and so
a new installed state) on one warmed local cluster, timed as one batch."""

from __future__ import annotations

import contextlib
import math
import statistics
import tempfile
from pathlib import Path

from combviz.design.load import repo_root
from combviz.studies.evaluate import absolute_session, evaluate_point
from combviz.studies.executor import Job, run_points, study_client
from combviz.studies.store import ResultStore
from combviz.studies.study import Point, point_id


def bench_studies(*, session: str | Path | None = None, points: int = 12, duration_s: float = 0.4,
                  workers: tuple[int, ...] = (1, 2), repeat: int = 2,
                  quiet: bool = True) -> dict:
    from combviz.design.load import read_toml

    session = Path(session) if session else repo_root() / "sessions" / "ms9e_baseline.toml"
    raw = absolute_session(read_toml(session), session.parent)
    run = {"duration_s": duration_s, "ramp_s": min(0.08, 0.2 * duration_s),
           "steady_window_s": 0.4 * duration_s}

    def task(i: int) -> dict:
        return {"session": raw, "overrides": {"hula.lost_preload_n": 20.0 + 0.5 * i}, "run": run,
                "name": session.stem, "label": f"{session} (bench point {i})", "phases": True}

    warm = task(-1)
    warm["run"] = {"duration_s": 0.05, "ramp_s": 0.01, "steady_window_s": 0.02}
    out: dict = {"session": str(session), "points": points, "duration_s": duration_s,
                 "repeat": repeat, "runs": []}
    walls: dict[int, list[float]] = {n: [] for n in workers}
    cpu: dict[int, list[float]] = {n: [] for n in workers}  # CPU seconds of the points
    errors: dict[int, list[str]] = {n: [] for n in workers}
    phases: dict[int, list[dict]] = {n: [] for n in workers}
    sizes: dict[int, int] = {}
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="combviz-bench-")))
        clients = {}
        for n in workers:
            c = stack.enter_context(study_client(None, n, quiet=quiet))
            c.run(evaluate_point, warm)  # every worker imports and loads the kernels
            clients[n] = c
            sizes[n] = len(c.scheduler_info()["workers"])
        for r in range(repeat):
            for n in workers:
                jobs = [Job(Point(point_id(f"bench{n}-{r}", {"i": i}, index=i), i,
                                  {"i": float(i)}), task(i)) for i in range(points)]
                with ResultStore(tmp / f"results-{n}-{r}.jsonl") as store:
                    st = run_points(clients[n], jobs, store, label=f"bench {n} worker(s)",
                                    progress=not quiet)
                    errors[n] += [rec["result"]["error"] for rec in store.records.values()
                                  if rec["result"].get("error")]
                    cpu[n].append(sum(rec["result"].get("cpu_s") or 0.0
                                      for rec in store.records.values()))
                    phases[n] += [rec["result"]["phases_cpu_s"] for rec in store.records.values()
                                  if rec["result"].get("phases_cpu_s")]
                walls[n].append(st.wall_s)
    for n in workers:
        best, med = min(walls[n]), statistics.median(walls[n])
        # the share of a core each worker had: below 1 when other processes load the machine
        share = [c / (w * sizes[n]) for c, w in zip(cpu[n], walls[n], strict=True) if w > 0]
        out["runs"].append({"workers": sizes[n], "requested_workers": n, "wall_s": walls[n],
                            "points_per_s": points / best, "points_per_s_median": points / med,
                            "points_per_min": 60.0 * points / best,
                            "points_per_min_median": 60.0 * points / med,
                            "cpu_s_per_point": statistics.median(cpu[n]) / points,
                            "cpu_s_per_point_breakdown": breakdown(phases[n]),
                            "core_share_per_worker": share, "errors": errors[n][:3]})
    tp = {r["requested_workers"]: r for r in out["runs"]}
    if 1 in tp and 2 in tp:
        out["speedup_2_vs_1"] = tp[2]["points_per_s"] / tp[1]["points_per_s"]
        out["speedup_2_vs_1_median"] = (tp[2]["points_per_s_median"]
                                        / tp[1]["points_per_s_median"])
    return out


def breakdown(phases: list[dict]) -> dict[str, float]:
    """Median CPU seconds of each part over the points (their ``phases_cpu_s``)."""
    keys = list(dict.fromkeys(k for p in phases for k in p))
    return {k: statistics.median(p[k] for p in phases if k in p) for k in keys}


def lhs_values(study, points: int, seed: int | None = None) -> list[dict[str, float]]:
    """``points`` Latin-hypercube values of the study's parameters, each between its min and max
    (or its levels' lowest and highest), reproducible by ``seed`` (the study's own)."""
    from scipy.stats import qmc

    from combviz.errors import InputError

    spans = []
    for p in study.parameters:
        lo, hi = p.lo, p.hi
        if (lo is None or hi is None) and p.levels:
            lo, hi = min(p.levels), max(p.levels)
        if lo is None or hi is None:
            raise InputError("a Latin hypercube needs min and max (or levels)",
                             file=str(study.path), key=f'parameters."{p.name}"')
        spans.append((p.name, float(lo), float(hi), bool(p.log) and lo > 0))
    u = qmc.LatinHypercube(d=len(spans), seed=study.seed if seed is None else seed).random(points)
    out = []
    for row in u:
        vals = {}
        for (name, lo, hi, log), x in zip(spans, row, strict=True):
            vals[name] = (math.exp(math.log(lo) + x * (math.log(hi) - math.log(lo))) if log
                          else lo + x * (hi - lo))
        out.append(vals)
    return out


def bench_lhs(study_path: str | Path | None = None, *, points: int = 1000, workers: int = 2,
              quiet: bool = True) -> dict:
    """Wall time of a ``points``-design Latin hypercube of the study on ``workers`` local
    workers, warmed first (imports and the kernels' load are not counted); points per minute,
    CPU seconds per point and their breakdown."""
    from combviz.studies.study import load_study

    study = load_study(Path(study_path) if study_path
                       else repo_root() / "sessions" / "stops_sweep.toml")
    values = lhs_values(study, points)
    jobs = []
    for i, v in enumerate(values):
        task = {**study.task(study.overrides_of(v)), "phases": True}
        jobs.append(Job(study.point(i, v, prefix="lhs"), task))
    warm = {**study.task(study.overrides), "run": {**(study.run or {}), "duration_s": 0.05,
                                                   "ramp_s": 0.01, "steady_window_s": 0.02}}
    with contextlib.ExitStack() as stack:
        tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="combviz-bench-")))
        c = stack.enter_context(study_client(None, workers, quiet=quiet))
        c.run(evaluate_point, warm)
        size = len(c.scheduler_info()["workers"])
        with ResultStore(tmp / "results.jsonl") as store:
            st = run_points(c, jobs, store, label=f"lhs {points} designs", progress=not quiet)
            res = [rec["result"] for rec in store.records.values()]
    cpu = sum(r.get("cpu_s") or 0.0 for r in res)
    done = len(res)
    return {"study": str(study.path), "design": "lhs", "points": points, "workers": size,
            "run": study.run, "parameters": {p.name: list(p.keys) for p in study.parameters},
            "wall_s": st.wall_s, "computed": done,
            "failed": sum(1 for r in res if r.get("error")),
            "errors": [r["error"] for r in res if r.get("error")][:3],
            "points_per_min": 60.0 * done / st.wall_s if st.wall_s > 0 else None,
            "cpu_s_per_point": cpu / done if done else None,
            "cpu_s_per_point_breakdown": breakdown([r["phases_cpu_s"] for r in res
                                                    if r.get("phases_cpu_s")]),
            "core_share_per_worker": cpu / (st.wall_s * size) if st.wall_s > 0 else None,
            "wall_s_per_1000_points": 1000.0 * st.wall_s / done if done else None}
