"""``combviz optimize``: minimize (or maximize) an objective over bounded parameters with
constraints, by ``scipy.optimize.differential_evolution`` whose every generation is one batch
of parallel Dask tasks.

Constraints (``min <= quantity <= max``) act through the ranking: a feasible design always
beats an infeasible one, infeasible designs rank by their total relative violation, a failed
run ranks last.  The baseline (the session's own values) is evaluated first; the best
feasible design found (baseline included) is written as a session file and compared with the
baseline.  Every evaluation is stored under a hash of its values, so ``--resume`` replays a
stopped optimization without rerunning what was done (the seeded optimizer retraces its path).

Writes ``results.jsonl``, ``optimize.csv`` / ``.parquet`` (every evaluation with its score),
``optimize.json``, ``convergence.png`` and the best session (``<study>_best.toml``).
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import tomli_w

from combviz.errors import CombvizError, InputError
from combviz.fileio import atomic_write_text
from combviz.outdir import check_dir, check_file, default_dir, safe_name, study_dir
from combviz.design.load import builtin_designs
from combviz.studies.executor import Job, RunStats, run_points, study_client
from combviz.studies.store import ResultStore, check_rerun
from combviz.studies.study import (
    Point,
    Study,
    check_quantity,
    check_size,
    load_study,
    point_id,
    quantity,
    study_owner,
)
from combviz.studies.tables import flat_rows, write_csv, write_json, write_parquet

_INFEASIBLE = 1e15  # added to the violation of an infeasible design: worse than any feasible
_FAILED = 1e30


def check_optimize(study: Study) -> None:  # pragma: no mutate block
    if study.objective is None:
        raise InputError("an optimization needs an objective", file=str(study.path),
                         key="objective",
                         expected='[objective] with quantity and sense, e.g. quantity = '
                                  '"inspection_interval_h", sense = "maximize"')
    check_quantity(study, study.objective.quantity, "objective.quantity")
    for i, c in enumerate(study.constraints):
        check_quantity(study, c.quantity, f"constraints[{i}].quantity")
        if c.min is None and c.max is None:
            raise InputError("a constraint needs min or max", file=str(study.path),
                             key=f"constraints[{i}]")
    for p in study.parameters:
        if p.lo is None or p.hi is None:
            raise InputError("an optimized parameter needs min and max", file=str(study.path),
                             key=f'parameters."{p.name}"')
    opt = study.optimizer  # sized before the optimizer starts (docs/studies.md, Sizing)
    evaluations = 1 + opt.popsize * len(study.parameters) * (opt.maxiter + 1)
    check_size(evaluations, file=study.path, key="optimizer.maxiter", how="evaluations",
               **study.sizing)


def violation(study: Study, figs: dict) -> float | None:
    """Total relative constraint violation (0 = feasible); None if a quantity is missing."""
    total = 0.0
    for c in study.constraints:
        v = quantity(figs, c.quantity, c.groups)
        if v is None:
            return None
        if c.min is not None and v < c.min:
            total += (c.min - v) / max(abs(c.min), 1e-12)
        if c.max is not None and v > c.max:
            total += (v - c.max) / max(abs(c.max), 1e-12)
    return total


def score(study: Study, figs: dict) -> tuple[float, float | None, float | None]:
    """(score to minimize, objective value, violation)."""
    obj = study.objective
    assert obj is not None
    value = quantity(figs, obj.quantity, obj.groups)
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return _FAILED, None, None
    viol = violation(study, figs)
    if viol is None:
        return _FAILED, value, None
    signed = -value if obj.sense == "maximize" else value
    if math.isinf(signed):
        signed = math.copysign(1e14, signed)
    if viol > 0:
        return _INFEASIBLE + viol, value, viol
    return signed, value, 0.0


def relocate_session(raw_abs: dict, out_file: Path) -> dict:  # pragma: no mutate block
    """A session dict with absolute paths, with its paths relative to ``out_file``'s folder."""
    out = copy.deepcopy(raw_abs)
    base = out_file.resolve().parent
    d = out.get("design")
    if isinstance(d, str) and d not in builtin_designs() and Path(d).is_absolute():
        out["design"] = os.path.relpath(d, base)
    if isinstance(out.get("overrides_from"), list):
        out["overrides_from"] = [os.path.relpath(p, base) if Path(p).is_absolute() else p
                                 for p in out["overrides_from"]]
    return out


BEST_HEADER = "# Written by `combviz optimize"  # the first line of a best-design session


def write_best_session(study: Study, best: dict, base: dict,
                       out_file: Path) -> Path:  # pragma: no mutate block
    obj = study.objective
    raw = relocate_session(study.session_raw, out_file)
    raw["name"] = out_file.stem
    over = dict(raw.get("overrides") or {})
    over.update(study.overrides_of(best["params"]))
    raw["overrides"] = over
    if study.run:  # the session runs as the optimization evaluated it
        raw["run"] = {**(raw.get("run") or {}), **study.run}
    raw.pop("calibration", None)
    raw["description"] = (f"Best design of `combviz optimize {study.path}` ({obj.sense} "
                          f"{obj.quantity}), from {study.session_path.name}")
    lines = [f"{BEST_HEADER} {study.path}`: {obj.sense} {obj.quantity}"]
    bv, xv = base.get("value"), best.get("value")
    if bv is not None and xv is not None:
        change = 100 * (xv - bv) / abs(bv) if bv else float("nan")
        lines.append(f"# baseline {bv:.6g} -> best {xv:.6g} ({change:+.1f} %)")
    for p in study.parameters:
        b = base["params"].get(p.name)
        was = "-" if b is None else f"{b:.6g}"
        lines.append(f"# {p.name}: {was} -> {best['params'][p.name]:.6g}"
                     f" (bounds {p.lo:.6g} .. {p.hi:.6g})")
    atomic_write_text(out_file, "\n".join(lines) + "\n" + tomli_w.dumps(raw))
    return out_file


def run_optimize(study_path: str | Path, out_dir: str | Path | None = None, *,
                 scheduler: str | None = None, workers: int | None = None, resume: bool = False,
                 quiet: bool = False, fresh: bool = False,
                 session_out: str | Path | None = None,
                 force: bool = False) -> dict:  # pragma: no mutate block
    from scipy.optimize import differential_evolution

    from combviz.fileio import atomic_save_figure
    from combviz.studies.plots import convergence

    study = load_study(study_path)
    check_optimize(study)
    out = Path(out_dir) if out_dir else default_dir(study.name, file=study.path)
    own = study_owner(study, out_dir, force=force)
    out = check_dir(out, "optimize", **own)
    check_rerun(out / "results.jsonl", resume=resume, fresh=fresh)
    session_out = (Path(session_out) if session_out
                   else out / f"{safe_name(study.name, file=study.path)}_best.toml")
    check_file(session_out, key="--session-out", ours=BEST_HEADER)
    obj = study.objective
    assert obj is not None
    params = study.parameters
    order: list[str] = []  # evaluation order (ids) as the optimizer asked for them
    total = RunStats()
    opt = study.optimizer

    with study_dir(out, "optimize", **own), ResultStore(out / "results.jsonl", resume=resume,
                                                   fresh=fresh) as store, \
            study_client(scheduler, workers, quiet=quiet) as client:

        def evaluate(values_list: list[dict], label: str) -> list[dict]:
            jobs = []
            for v in values_list:
                pt = Point(point_id(study.token, v, prefix="x"), len(order),
                           {k: float(x) for k, x in v.items()})
                order.append(pt.id)
                jobs.append(Job(pt, study.task(study.overrides_of(v))))
            st = run_points(client, jobs, store, label=label, progress=not quiet)
            total.done += st.done
            total.skipped += st.skipped
            total.failed += st.failed
            total.wall_s += st.wall_s
            if st.interrupted:
                raise KeyboardInterrupt
            if st.lost:
                raise CombvizError(f"{st.lost} evaluations got no result (the scheduler was "
                                   "lost?); rerun with --resume to go on from what is stored")
            return [store.records[j.point.id]["result"] for j in jobs]

        base_values = study.baseline_values() or {}
        base_fig = evaluate([base_values], "baseline")[0]
        base_score, base_value, base_viol = score(study, base_fig)
        gen = {"n": 0}

        def mapper(_func, population):
            gen["n"] += 1
            vals = [{p.name: p.from_unit(u) for p, u in zip(params, x, strict=True)}
                    for x in population]
            figs = evaluate(vals, f"generation {gen['n']}")
            return [score(study, f)[0] for f in figs]

        interrupted = False
        try:
            sol = differential_evolution(
                lambda x: 0.0, bounds=[(0.0, 1.0)] * len(params), workers=mapper,
                updating="deferred", popsize=opt.popsize, maxiter=opt.maxiter, tol=opt.tol,
                seed=opt.seed, mutation=opt.mutation, recombination=opt.recombination,
                init="latinhypercube", polish=False)
            message = str(sol.message)
        except KeyboardInterrupt:
            interrupted = True
            message = "interrupted"
        records = [store.records[i] for i in dict.fromkeys(order) if i in store]

    # every evaluation with its score; the best feasible one (baseline included)
    scored = []
    for rec in records:
        s, v, viol = score(study, rec["result"])
        scored.append((rec, s, v, viol))
    feasible = [t for t in scored if t[3] == 0.0]
    best = min(feasible, key=lambda t: t[1], default=None)
    base_rec = records[0] if records else None
    names = [p.name for p in params]
    rows = flat_rows(records, names)
    for row, (_rec, s, v, viol) in zip(rows, scored, strict=True):
        row["objective"] = v
        row["violation"] = viol
        row["feasible"] = viol == 0.0
        row["score"] = s
    write_csv(rows, out / "optimize.csv")
    write_parquet(rows, out / "optimize.parquet")
    base = {"params": base_values, "value": base_value, "violation": base_viol,
            "figures": base_fig}
    report = {
        "study": str(study.path), "session": str(study.session_path),
        "objective": {"quantity": obj.quantity, "sense": obj.sense, "groups": obj.groups},
        "constraints": [c.model_dump() for c in study.constraints],
        "optimizer": f"scipy differential_evolution (popsize {opt.popsize}, maxiter "
                     f"{opt.maxiter}, seed {opt.seed}): {message}",
        "evaluations": len(records), "computed": total.done, "skipped": total.skipped,
        "failed": total.failed, "wall_s": total.wall_s, "interrupted": interrupted,
        "baseline": {"params": base_values, "objective": base_value,
                     "feasible": base_viol == 0.0,
                     "inspection_interval_h": base_fig.get("inspection_interval_h"),
                     "set_by": base_fig.get("set_by")},
        "best": None, "session_file": None,
    }
    if best is not None:
        rec, s, v, _ = best
        improvement = None
        if base_value is not None and base_value != 0 and v is not None:
            improvement = 100 * (v - base_value) / abs(base_value)
        report["best"] = {"id": rec["id"], "params": rec["params"], "objective": v,
                          "improvement_pct": improvement,
                          "is_baseline": rec["id"] == (base_rec or {}).get("id"),
                          "inspection_interval_h": rec["result"].get("inspection_interval_h"),
                          "set_by": rec["result"].get("set_by"),
                          "constraints": {c.quantity: quantity(rec["result"], c.quantity, c.groups)
                                          for c in study.constraints}}
        write_best_session(study, {"params": rec["params"], "value": v}, base, session_out)
        report["session_file"] = str(session_out)
    write_json(report, out / "optimize.json")
    vals, bests = [], []
    run_best = None
    for _rec, s, v, viol in scored:
        ok = viol == 0.0 and v is not None
        vals.append(v if ok else None)
        if ok and (run_best is None or s < run_best[0]):
            run_best = (s, v)
        bests.append(run_best[1] if run_best else None)
    if scored:
        fig = convergence(vals, bests, baseline=base_value, label=f"{obj.quantity} ({obj.sense})",
                          title=f"{study.name}: differential evolution")
        atomic_save_figure(fig, out / "convergence.png")
    from combviz.report.study_reports import write_optimize_report

    write_optimize_report(out, report, records)  # report.md, report.html
    report["out"] = str(out)
    return report

