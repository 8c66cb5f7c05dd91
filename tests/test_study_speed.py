"""The per-design cost of a study (issue 23 items 2 and 3) without a change in its figures: a
point from a warm worker (its installed state from the worker's memory, no wear maps) equals
the cold in-process path (no installed-state cache, the full wear analysis with maps); the same
sweep on an external ``dask scheduler`` + 2 ``dask worker`` processes gives the local cluster's
rows; a can's row from the ring's shared pool equals that can run alone."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from combviz.engine import kernel as K
from combviz.laws import fretting as fl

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


# ---------------------------------------------------------------------------- the wear phase
# The wear analysis of a study point before issue 23's work on it (main at 292a4e3), kept here
# as the truth: combviz/wear/driver.py's velocity_features and combviz/wear/fretting.py's
# _contact_fretting as they were, verbatim (they call the law functions of combviz.laws, which
# did not change).  The new code builds the spectral and harmonic design matrices once per run
# (driver._time_arrays), stacks each contact's cycle SVDs, computes the Mindlin energy in
# Python floats and looks each hardness up once.

def old_velocity_features(t: np.ndarray, v: np.ndarray, f_exc: float | None) -> dict:
    """Spectral features of one contact's rubbing velocity v (n, 3) m/s sampled at t (n,) s.

    Returns dict(power (nf,), freqs (nf,), explained, total (variances, (m/s)^2),
    amplitude_m)."""
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    n = len(t)
    out = {
        "freqs": np.zeros(0),
        "power": np.zeros(0),
        "explained": 0.0,
        "total": 0.0,
        "amplitude_m": 0.0,
    }
    if n < 8:
        return out
    dt = float(np.median(np.diff(t)))
    x = v - v.mean(axis=0)
    total = float((x**2).sum(axis=1).mean())
    # spectrum (Hann, zero-padded 4x for the peak position)
    w = np.hanning(n)
    nfft = 1 << int(math.ceil(math.log2(4 * n)))
    spec = np.fft.rfft(x * w[:, None], n=nfft, axis=0)
    out["power"] = (np.abs(spec) ** 2).sum(axis=1)
    out["freqs"] = np.fft.rfftfreq(nfft, dt)
    # harmonic fit
    explained = 0.0
    if f_exc and f_exc > 0:
        kmax = int(min(math.floor(0.5 / dt / f_exc * 0.999), 40, (n - 1) // 2 - 1))
        if kmax >= 1:
            tt = t - t[0]
            cols = [np.ones(n)]
            for k in range(1, kmax + 1):
                ph = 2 * math.pi * k * f_exc * tt
                cols += [np.cos(ph), np.sin(ph)]
            a = np.stack(cols, axis=1)
            coef, *_ = np.linalg.lstsq(a, v, rcond=None)
            fit = a[:, 1:] @ coef[1:]
            explained = float((fit**2).sum(axis=1).mean())
            explained = min(explained, total)
    out["explained"] = explained
    out["total"] = total
    # rubbing displacement: integrate, remove linear drift, principal direction
    d = np.concatenate(
        [np.zeros((1, 3)), np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t)[:, None], axis=0)]
    )
    tt = t - t.mean()
    a = np.stack([np.ones(n), tt], axis=1)
    coef, *_ = np.linalg.lstsq(a, d, rcond=None)
    d = d - a @ coef
    if np.any(d):
        _, _, vt = np.linalg.svd(d, full_matrices=False)
        proj = d @ vt[0]
        out["amplitude_m"] = 0.5 * float(proj.max() - proj.min())
    return out



def old_contact_fretting(res) -> list[dict]:
    acc = res.acc
    nc = acc.shape[0]
    n = np.maximum(acc[:, K.AC_N], 1.0)
    share = acc[:, K.AC_SLIP] / n if acc.shape[1] > K.AC_SLIP else np.full(nc, np.nan)
    cyc = res.cycles
    ncyc = cyc.shape[0] if cyc.ndim == 3 and cyc.shape[2] > K.AC_SLIP else 0
    cp = getattr(res, "contact_params", None)
    t = np.asarray(res.t_s)
    half = 0.5 * res.dt_s
    # the window's complete cycles (a run's cycle array may hold more slots than it filled)
    steps_per_cycle = res.cycle_s / res.dt_s
    full = [c for c in range(ncyc) if cyc[c, 0, K.AC_N] >= 0.98 * steps_per_cycle] if nc else []
    sel = []
    for c in range(ncyc):
        t0 = res.window_start_s + c * res.cycle_s - half
        sel.append(np.nonzero((t >= t0) & (t < t0 + res.cycle_s))[0])
    ft = res.friction_force_n
    load = res.load_n
    out = []
    for i in range(nc):
        row = {"slip_share": float(share[i]), "stuck_cycles": 0, "window_cycles": len(full),
               "fretting_energy_per_cycle_j": None, "fretting_power_w": None,
               "fretting_q_amplitude_n": None}
        ktm = float(cp[i, K.CP_KTM]) if cp is not None else 0.0
        mu = float(cp[i, K.CP_MUS]) if cp is not None else 0.0
        energies, amps = [], []
        for c in full:
            if cyc[c, i, K.AC_SLIP] > 0 or len(sel[c]) < 4:
                continue
            ld = load[sel[c], i]
            if not (ld > 0).all():  # lifted off in the cycle: not a stuck Hertz contact
                continue
            row["stuck_cycles"] += 1
            if ktm <= 0.0 or mu <= 0.0:
                continue
            nn = float(ld.mean())
            q = fl.cycle_amplitude_n(ft[sel[c], i])
            q = min(q, mu * nn * (1.0 - 1e-9))  # stuck at every step: at the limit at most
            energies.append(fl.mindlin_deresiewicz_energy_j(q, nn, mu, ktm * nn ** (1.0 / 3.0)))
            amps.append(q)
        if ktm > 0.0 and mu > 0.0 and full:
            e = float(np.sum(energies)) / len(full) if energies else 0.0
            row["fretting_energy_per_cycle_j"] = e
            row["fretting_power_w"] = e / res.cycle_s
            row["fretting_q_amplitude_n"] = float(np.mean(amps)) if amps else None
        out.append(row)
    return out


def test_wear_phase_equals_the_old_functions_bit_for_bit():
    """On an MS9E run: every contact's velocity features (spectrum, frequencies, harmonic and
    total variance, rubbing amplitude) from the shared-matrix path equal the old function's,
    bit for bit, for the slip and the rubbing velocity; the fretting rows (stuck cycles,
    Mindlin energy, power, Q amplitude) equal the old loop's; each contact's hardness is what
    ``resolve_hardness`` gives it alone."""
    from combviz.engine.sim import simulate
    from combviz.studies.evaluate import session_from_raw
    from combviz.wear import analyse
    from combviz.wear import driver as drv
    from combviz.wear import fretting as fret
    from combviz.wear.analysis import excitation_frequency
    from combviz.wear.hardness import resolve_hardness

    task = _stops_task(20e-6, 0.08)
    sess = session_from_raw(task["session"], task["overrides"], task["run"])
    res = simulate(sess.design, design_file=str(sess.design_path))
    mask = res.window_mask()
    t = res.t_s[mask]
    f_exc, _ = excitation_frequency(res.design, res.cycle_s)
    cache: dict = {}
    checked = 0
    for vel in (res.slip_velocity_m_s[mask], res.rubbing_velocity_m_s[mask]):
        for i in range(vel.shape[1]):
            new = drv.velocity_features(t, vel[:, i], f_exc, cache=cache)
            old = old_velocity_features(t, vel[:, i], f_exc)
            assert list(new) == list(old)
            for k in old:
                assert np.array_equal(np.asarray(new[k]), np.asarray(old[k])), (i, k)
                assert np.asarray(new[k]).tobytes() == np.asarray(old[k]).tobytes(), (i, k)
            checked += old["amplitude_m"] > 0 and old["explained"] > 0
    assert len(cache) == 1 and checked > 10  # one set of matrices; real motion compared
    new_rows, old_rows = fret._contact_fretting(res), old_contact_fretting(res)
    assert json.dumps(new_rows) == json.dumps(old_rows)
    assert sum(r["fretting_energy_per_cycle_j"] or 0.0 for r in old_rows) > 0
    assert sum(r["stuck_cycles"] for r in old_rows) > 100
    wear = analyse(res, maps=False)
    for r in wear.contacts:
        h = resolve_hardness(res.design, res.design.contacts[r["contact"]])
        assert (r["hardness_pa"], r["hardness_source"]) == (h.value_pa, h.source)
