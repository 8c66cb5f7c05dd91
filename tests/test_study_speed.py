"""The per-design cost of a study (issue 23 items 2 and 3) without a change in its figures: a
point from a warm worker (its installed state from the worker's memory, no wear maps) equals
the cold in-process path (no installed-state cache, the full wear analysis with maps); the same
sweep on an external ``dask scheduler`` + 2 ``dask worker`` processes gives the local cluster's
rows; a can's row from the ring's shared pool equals that can run alone."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import tomli_w

from test_studies import BASELINE, SHORT_RUN, Cluster

REPO = Path(__file__).resolve().parents[1]
TIMING = ("wall_s", "cpu_s", "worker_pid", "host")  # of the process that ran the point


def _old_path_figures(task: dict) -> dict:
    """A point's figures as before the study speed work: the session loaded and installed with
    no installed-state cache, simulated, and the full wear analysis (maps included)."""
    from combviz.engine.sim import simulate
    from combviz.outputs import wear_result
    from combviz.studies.evaluate import point_figures, session_from_raw

    sess = session_from_raw(task["session"], task.get("overrides"), task.get("run"),
                            name=task.get("name", ""), label=task.get("label", ""))
    res = simulate(sess.design, design_file=str(sess.design_path))
    wear = wear_result(res)
    assert wear.maps, "the old path builds the wear maps"
    return json.loads(json.dumps(point_figures(res, wear)))


def _figures(result: dict) -> dict:
    out = {k: v for k, v in result.items() if k not in TIMING}
    assert out.pop("error") is None
    return json.loads(json.dumps(out))


def _stops_task(clearance_m: float, x_m: float) -> dict:
    from combviz.design.load import read_toml
    from combviz.studies.evaluate import absolute_session

    raw = absolute_session(read_toml(BASELINE), BASELINE.parent)
    return {"session": raw, "name": BASELINE.stem, "label": "stops point", "run": SHORT_RUN,
            "overrides": {"stops.fore_aft_clearance_m": clearance_m,
                          "stops.lateral_clearance_m": clearance_m, "stops.x_m": x_m}}


def test_warm_worker_point_equals_the_cold_old_path(tmp_path, monkeypatch):
    """A stops_sweep point evaluated three times in one process: cold (solved, stored), warm
    (the installed state from memory) and with the disk entry damaged (memory is used, not the
    disk) equals, bit for bit, the cold old path's figures; a second design does not get the
    first one's state from memory."""
    from combviz.combustor import install_cache as ic
    from combviz.studies.evaluate import evaluate_point

    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")
    a, b = _stops_task(20e-6, 0.08), _stops_task(0.2e-3, 0.15)
    truth_a, truth_b = _old_path_figures(a), _old_path_figures(b)
    assert truth_a["groups"]["liner_stops"]["load_n"] != truth_b["groups"]["liner_stops"]["load_n"]
    monkeypatch.delenv("COMBVIZ_NO_CACHE")
    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    ic._MEMORY.clear()
    cold = evaluate_point(a)
    assert len(ic._MEMORY) == 1
    for entry in (tmp_path / "cache" / "installed").glob("*.json"):
        entry.write_text("damaged")  # a warm worker reads its memory, not this
    warm = evaluate_point(a)
    other = evaluate_point(b)
    assert len(ic._MEMORY) == 2
    assert _figures(cold) == truth_a
    assert _figures(warm) == truth_a
    assert _figures(other) == truth_b
    # asked for, the maps are built (the point's figures stay the same)
    assert _figures(evaluate_point({**a, "maps": True})) == truth_a


def _sweep_study(tmp_path: Path) -> Path:
    p = tmp_path / "stops.toml"
    p.write_text(tomli_w.dumps({
        "session": str(BASELINE), "run": SHORT_RUN, "design": "lhs", "n": 3, "seed": 5,
        "parameters": {"stops.fore_aft_clearance_m": {
            "keys": ["stops.fore_aft_clearance_m", "stops.lateral_clearance_m"],
            "min": "0.005 mm", "max": "0.25 mm"},
            "stops.x_m": {"min": "60 mm", "max": "200 mm"}}}))
    return p


def _rows(out: Path) -> list[dict]:
    rows = list(csv.DictReader((out / "sweep.csv").read_text().splitlines()))
    for r in rows:
        for k in TIMING:
            r.pop(k, None)
    return sorted(rows, key=lambda r: r["id"])


def test_sweep_on_an_external_scheduler_gives_the_local_clusters_rows(tmp_path):
    """``combviz sweep --scheduler tcp://...`` on a ``dask scheduler`` with 2 ``dask worker``
    processes started here, against ``--workers 2`` on a local cluster: the same rows, every
    column but the worker's timing and pid, character for character."""
    from combviz.cli import main

    study = _sweep_study(tmp_path)
    (tmp_path / "dask").mkdir()
    cl = Cluster(tmp_path / "dask")
    try:
        assert main(["sweep", str(study), "--out", str(tmp_path / "ext"), "--scheduler",
                     cl.address, "--quiet"]) == 0
    finally:
        cl.close()
    assert main(["sweep", str(study), "--out", str(tmp_path / "local"), "--workers", "2",
                 "--quiet"]) == 0
    ext, local = _rows(tmp_path / "ext"), _rows(tmp_path / "local")
    assert len(ext) == 3 and all(r["error"] == "" for r in ext)
    assert len({r["groups.liner_stops.load_n"] for r in ext}) == 3  # three designs, three loads
    assert ext == local


def test_a_cans_row_from_the_ring_equals_that_can_run_alone(tmp_path, monkeypatch):
    """The ring's rows come from one warm pool; cans 1 and 8, each run alone by the cold old
    path (no installed-state cache, maps built), give the same row, bit for bit."""
    from combviz.studies.cans import can_jobs, can_rows, run_cans


    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    rep = run_cans(BASELINE, tmp_path / "ring", workers=2, quiet=True, run=SHORT_RUN)
    assert rep["computed"] == 14 and rep["failed"] == 0
    records = {r["position"]: r for r in map(json.loads, (tmp_path / "ring" / "results.jsonl")
                                              .read_text().splitlines())}
    jobs, _, service_h = can_jobs(BASELINE, run=SHORT_RUN)
    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")
    for k in (1, 8):
        job = jobs[k - 1]
        truth = _old_path_figures(job.task)
        assert _figures(records[k]["result"]) == truth, f"can {k}"
        (alone,) = can_rows([{"position": k, **job.extra, "result": truth}], service_h)
        (row,) = can_rows([records[k]], service_h)
        assert json.dumps(row) == json.dumps(alone), f"can {k}"
    assert records[1]["result"]["gravity_m_s2"] != records[8]["result"]["gravity_m_s2"]


def test_lhs_values_are_a_latin_hypercube_over_the_levels_span():
    """``bench-studies --lhs`` draws over stops_sweep's levels' span: each parameter's values
    fall one in each of the n equal strata between its lowest and highest level."""
    from combviz.studies.bench import lhs_values
    from combviz.studies.study import load_study

    study = load_study(REPO / "sessions" / "stops_sweep.toml")
    n = 8
    vals = lhs_values(study, n)
    assert len(vals) == n
    for p in study.parameters:
        lo, hi = min(p.levels), max(p.levels)
        assert lo < hi
        strata = sorted(int((v[p.name] - lo) / (hi - lo) * n) for v in vals)
        assert strata == list(range(n)), p.name
    assert lhs_values(study, n) == vals  # reproducible (the study's seed)


def test_bench_lhs_times_every_design_with_its_breakdown():
    """At a toy size: every design runs, points per minute is points over the batch's wall time,
    and the breakdown names the parts of a point (each took CPU time)."""
    from combviz.studies.bench import bench_lhs

    rep = bench_lhs(points=2, workers=2)
    assert rep["computed"] == 2 and rep["failed"] == 0 and rep["workers"] == 2
    assert rep["points_per_min"] == pytest.approx(60 * 2 / rep["wall_s"])
    parts = rep["cpu_s_per_point_breakdown"]
    assert set(parts) == {"load_install_s", "simulate_s", "wear_s", "figures_s"}
    assert all(v > 0 for v in parts.values())
