"""Studies on Dask: a real scheduler and workers (``dask scheduler`` / ``dask worker`` on
127.0.0.1), a worker killed mid-sweep, resume, failed points, the can ring, optimize, uq, bad
study files.  Every run is the calibrated MS9E shortened to 0.12 s."""

import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w

from combviz.cli import main
from test_reports_everywhere import check_report, first_number, hours, md_table, opening

REPO = Path(__file__).resolve().parents[1]
BASELINE = REPO / "sessions" / "ms9e_baseline.toml"
SHORT_RUN = {"duration_s": 0.12, "ramp_s": 0.03, "steady_window_s": 0.05}


# ------------------------------------------------------------------------- a real cluster


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask_cmd() -> list[str]:
    # the tests' own interpreter: a `dask` found on PATH may belong to another Python, whose
    # workers import another combviz (or none) and compute nothing
    return [sys.executable, "-m", "dask"]


class Cluster:
    """A ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, each in its own
    process group (a worker is its nanny and the worker process it spawns)."""

    def __init__(self, tmp: Path, n_workers: int = 2):
        self.tmp = tmp
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen] = []
        self.scheduler = self._spawn("scheduler", ["scheduler", "--host", "127.0.0.1", "--port",
                                                   str(self.port), "--no-dashboard",
                                                   "--dashboard-address", "127.0.0.1:0"])
        self._wait_port()
        self.workers = [self.add_worker(i) for i in range(n_workers)]
        self.wait_workers(n_workers)

    def _spawn(self, name: str, args: list[str]) -> subprocess.Popen:
        log = open(self.tmp / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen([*_dask_cmd(), *args], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, start_new_session=True)
        log.close()
        self.procs.append(p)
        return p

    def add_worker(self, i: int) -> subprocess.Popen:
        d = self.tmp / f"worker{i}"
        d.mkdir(exist_ok=True)
        return self._spawn(f"worker{i}", [
            "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1",
            "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--name", f"w{i}",
            "--local-directory", str(d),
            "--death-timeout", "60"])

    def _wait_port(self, timeout: float = 60.0) -> None:
        t0 = time.time()
        while time.time() - t0 < timeout:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    return
            except OSError:
                time.sleep(0.1)
        log = (self.tmp / "scheduler.log").read_text()
        raise RuntimeError(f"dask scheduler did not start: {log}")

    def n_workers(self) -> int:
        from distributed import Client

        with Client(self.address, timeout="10s") as c:
            return len(c.scheduler_info()["workers"])

    def wait_workers(self, n: int, timeout: float = 90.0) -> None:
        from distributed import Client

        with Client(self.address, timeout="10s") as c:
            c.wait_for_workers(n, timeout=timeout)

    @staticmethod
    def pids(proc: subprocess.Popen) -> list[int]:
        """The processes of a ``dask worker``: its nanny and the worker it spawned."""
        import psutil

        try:
            p = psutil.Process(proc.pid)
            return [p.pid] + [c.pid for c in p.children(recursive=True)]
        except psutil.NoSuchProcess:
            return []

    def kill(self, proc: subprocess.Popen) -> None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def close(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    continue
        for p in reversed(self.procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    c = Cluster(tmp_path_factory.mktemp("dask"))
    yield c
    c.close()


def _study(tmp_path: Path, name: str = "study", **kw) -> Path:
    data = {"session": str(BASELINE), "run": SHORT_RUN}
    data.update(kw)
    p = tmp_path / f"{name}.toml"
    p.write_text(tomli_w.dumps(data))
    return p


def _preload_sweep(tmp_path: Path, levels: list, name: str = "sweep") -> Path:
    return _study(tmp_path, name, design="grid",
                  parameters={"hula.lost_preload_n": {"levels": levels}})


# ------------------------------------------------------------------------- fault tolerance


def test_killed_worker_loses_no_point_and_none_twice(tmp_path):
    """Kill one of two workers (its whole process group) after results have arrived: every
    point is still present exactly once, none failed, and the survivor finished the study."""
    from combviz.studies.store import read_records
    from combviz.studies.study import load_study
    from combviz.studies.sweep import run_sweep

    (tmp_path / "dask").mkdir()
    cl = Cluster(tmp_path / "dask")
    try:
        study = _preload_sweep(tmp_path, [20.0 + i for i in range(16)])
        expected = {p.id for p in load_study(study).points()}
        out = tmp_path / "out"
        box: dict = {}

        def run():
            try:
                box["rep"] = run_sweep(study, out, scheduler=cl.address, quiet=True)
            except BaseException as exc:  # pragma: no cover - reported below
                box["exc"] = exc

        victim = cl.workers[0]
        th = threading.Thread(target=run)
        th.start()
        store = out / "results.jsonl"
        t0 = time.time()
        while time.time() - t0 < 120 and th.is_alive():  # results from both, the victim's too
            recs = read_records(store) if store.exists() else []
            if len(recs) >= 3 and set(cl.pids(victim)) & {r["result"]["worker_pid"] for r in recs}:
                break
            time.sleep(0.05)
        killed_pids = set(cl.pids(victim))
        at_kill = len(read_records(store))
        assert 3 <= at_kill < 16, "the sweep must be mid-run when the worker is killed"
        cl.kill(victim)
        th.join(timeout=240)
        assert not th.is_alive() and "exc" not in box, box.get("exc")
        recs = read_records(store)
        ids = [r["id"] for r in recs]
        assert len(ids) == len(set(ids)) == 16
        assert set(ids) == expected
        assert not [r for r in recs if r["result"]["error"]]
        pids = [r["result"]["worker_pid"] for r in recs]
        assert len(set(pids)) == 2 and killed_pids & set(pids)  # both worked
        survivor = pids[-1]  # and after the kill (and what was in flight) only the survivor
        assert survivor not in killed_pids and all(p == survivor for p in pids[at_kill + 2:])
        assert cl.n_workers() == 1
        rep = box["rep"]
        assert rep["computed"] == 16 and rep["failed"] == 0
        rows = (out / "sweep.csv").read_text().splitlines()
        assert len(rows) == 17
    finally:
        cl.close()


# ------------------------------------------------------------------------- on one cluster


def test_resume_skips_done_points_and_repairs_a_torn_line(tmp_path, cluster):
    from combviz.studies.store import read_records
    from combviz.studies.sweep import run_sweep

    study = _preload_sweep(tmp_path, [20.0, 25.0, 30.0, 35.0])
    out = tmp_path / "out"
    rep = run_sweep(study, out, scheduler=cluster.address, quiet=True)
    assert rep["computed"] == 4
    store = out / "results.jsonl"
    lines = store.read_text().splitlines()
    kept = lines[:2]
    store.write_text("\n".join(kept) + "\n" + lines[2][: len(lines[2]) // 2])  # torn last line
    rep = run_sweep(study, out, scheduler=cluster.address, quiet=True, resume=True)
    assert rep["skipped"] == 2 and rep["computed"] == 2
    recs = read_records(store)
    assert len(recs) == 4 and len({r["id"] for r in recs}) == 4
    assert store.read_text().splitlines()[:2] == kept  # done points were not rerun
    # nothing left to do: no cluster needed at all
    rep = run_sweep(study, out, scheduler="tcp://127.0.0.1:1", quiet=True, resume=True)
    assert rep["skipped"] == 4 and rep["computed"] == 0
    # without --resume the study starts over: with --fresh (issue 25: without either flag a
    # folder holding results is refused, tests/test_study_folders.py), the old file kept aside
    before = store.read_bytes()
    rep = run_sweep(study, out, scheduler=cluster.address, quiet=True, fresh=True)
    assert rep["computed"] == 4 and len(read_records(store)) == 4
    (aside,) = out.glob("results.replaced-*.jsonl")
    assert aside.read_bytes() == before


def test_failed_point_is_recorded_and_the_sweep_goes_on(tmp_path, cluster):
    import pyarrow.parquet as pq

    from combviz.studies.sweep import run_sweep

    study = _study(tmp_path, design="grid",
                   parameters={"hula.preload_n": {"levels": ["37.5 lbf", "-5 N", "30 lbf"]}})
    rep = run_sweep(study, tmp_path / "out", scheduler=cluster.address, quiet=True)
    assert rep["computed"] == 3 and rep["failed"] == 1
    (err,) = rep["errors"]
    assert err["params"]["hula.preload_n"] == -5.0
    assert "hula.preload_n" in err["error"] and "greater than" in err["error"]
    t = pq.read_table(tmp_path / "out" / "sweep.parquet").to_pylist()
    assert [r["error"] is not None for r in t] == [False, True, False]
    ok = [r for r in t if r["error"] is None]
    assert all(r["groups.nozzle_liner.lv_w"] > 0 for r in ok)  # a group that slides
    assert (tmp_path / "out" / "tornado.png").stat().st_size > 0


def test_cans_cover_the_ring_with_gravity_turning(tmp_path, cluster, capsys):
    import csv

    from combviz.studies.evaluate import session_with

    g1 = session_with(BASELINE, {"installation.can_position": 1}).design.gravity.vector_m_s2
    g8 = session_with(BASELINE, {"installation.can_position": 8}).design.gravity.vector_m_s2
    assert g1[2] < -9 and g8[2] > 9  # top can: gravity inward (-z); bottom can: outward
    sess = tmp_path / "short.toml"
    sess.write_text(tomli_w.dumps({"design": "ms9e", "overrides_from": [str(BASELINE)],
                                   "run": SHORT_RUN}))
    out = tmp_path / "cans"
    assert main(["cans", str(sess), "--out", str(out), "--scheduler", cluster.address,
                 "--quiet"]) == 0
    rows = list(csv.DictReader((out / "cans.csv").read_text().splitlines()))
    assert [int(r["position"]) for r in rows] == list(range(1, 15))
    # each can ran with gravity turned exactly to its position: theta = (k - 1) 360/14, the
    # 13 deg cant; axial g sin(c) cos(theta), across g sqrt(sin^2 theta + cos^2 c cos^2 theta)
    # (the CSV keeps 8 significant digits)
    g, c = 9.80665, math.radians(13.0)
    for r in rows:
        theta = 2 * math.pi * (int(r["position"]) - 1) / 14
        assert float(r["clock_angle_deg"]) == pytest.approx(math.degrees(theta), rel=1e-7)
        assert float(r["gravity_axial_m_s2"]) == pytest.approx(
            g * math.sin(c) * math.cos(theta), rel=1e-7, abs=1e-7)
        assert float(r["gravity_across_m_s2"]) == pytest.approx(
            g * math.hypot(math.sin(theta), math.cos(c) * math.cos(theta)), rel=1e-7)
    assert float(rows[3]["clock_angle_deg"]) == pytest.approx(360 * 3 / 14)
    assert rows[7]["clock"] == "6:00"
    classes = {"worn through", "severe", "mild", "light"}
    for r in rows:
        assert r["hula_severity"] in classes
        assert r["nozzle_severity"] in classes
        assert r["floating_seal_severity"] in classes
        assert float(r["service_hours"]) == 8000  # the service hours S, not the interval
        assert not r["error"]
    hula = [float(r["hula_hours_to_limit"]) for r in rows]
    assert max(hula) / min(hula) > 1.02  # the positions differ
    assert rows[0]["nozzle_wear_depth_mm"] != rows[7]["nozzle_wear_depth_mm"]
    rep = json.loads((out / "cans.json").read_text())
    assert "severe < S" in rep["severity_rule"] and rep["service_hours"] == 8000
    assert (out / "can_ring.png").stat().st_size > 0
    assert "Which cans wear most, and why" in (out / "cans.md").read_text()
    printed = capsys.readouterr().out
    assert "most hula wear at cans" in printed
    # the cans whose figures do not stand are named beside the rankings (their verdict says so)
    invalid = [int(r["position"]) for r in rows if "NOT VALID" in r["verdict"]]
    assert rep["not_valid"] == invalid
    assert (f"NOT VALID at cans {invalid}" in printed) == bool(invalid), printed
    assert "stops mm" in printed  # every component that can set the interval is printed
    # report.md / report.html (issue 22): every can's row is that can's (cans.csv), the
    # verdict line the can with the shortest interval, the ring figure embedded
    md, html = check_report(out)
    table = {int(r["can"]): r for r in md_table(md, "can")}
    assert sorted(table) == list(range(1, 15))
    for r in rows:
        k = int(r["position"])
        assert table[k]["computed inspection interval"] == hours(float(r["inspection_interval_h"]))
        assert table[k]["set by"] == r["interval_set_by"]
        assert table[k]["fuel nozzle: life"].startswith(hours(float(r["nozzle_life_h"])))
        assert table[k]["hula seal (worst finger): severity"] == r["hula_severity"]
        assert table[k]["floating seal: severity"] == r["floating_seal_severity"]
    worst = min(rows, key=lambda r: float(r["inspection_interval_h"]))
    assert hours(float(worst["inspection_interval_h"])) in opening(md)
    assert f"can {worst['position']}**" in opening(md)
    assert "![" in md and "can_ring.png" in md and html.count("data:image/png;base64,") == 1


def test_optimize_writes_the_best_session_and_resumes(tmp_path, cluster):
    from combviz.design.load import load_session
    from combviz.studies.optimize import run_optimize

    study = _study(tmp_path, "opt", parameters={"stops.x_m": {"min": 0.05, "max": 0.2}},
                   objective={"quantity": "inspection_interval_h", "sense": "maximize"},
                   constraints=[{"quantity": "groups.liner_stops.lv_w", "max": 100.0}],
                   optimizer={"popsize": 2, "maxiter": 1, "seed": 3})
    out = tmp_path / "out"
    rep = run_optimize(study, out, scheduler=cluster.address, quiet=True)
    assert rep["evaluations"] >= 3 and rep["failed"] == 0
    best = rep["best"]
    assert best["objective"] >= rep["baseline"]["objective"]
    assert best["improvement_pct"] == pytest.approx(
        100 * (best["objective"] - rep["baseline"]["objective"]) / rep["baseline"]["objective"])
    sess = load_session(rep["session_file"])
    assert sess.design.run.duration_s == pytest.approx(SHORT_RUN["duration_s"])
    assert sess.session.overrides["stops.x_m"] == pytest.approx(best["params"]["stops.x_m"])
    assert "hula.lost_preload_n" in sess.session.overrides  # the baseline's calibration kept
    assert (out / "convergence.png").exists() and (out / "optimize.parquet").exists()
    # report.md / report.html (issue 22): the baseline and the best as optimize.json has them
    md, _ = check_report(out)
    table = {r[""]: r for r in md_table(md, "")}
    objective = next(v for k, v in table.items() if k.startswith("objective"))
    assert first_number(objective["best"]) == pytest.approx(best["objective"], rel=1e-3)
    assert first_number(objective["baseline"]) == pytest.approx(rep["baseline"]["objective"],
                                                                rel=1e-3)
    assert table["inspection interval"]["best"] == hours(best["inspection_interval_h"])
    assert hours(best["inspection_interval_h"]) in opening(md) and best["id"] in opening(md)
    assert "convergence.png" in md
    again = run_optimize(study, out, scheduler=cluster.address, quiet=True, resume=True)
    assert again["computed"] == 0 and again["best"]["params"] == best["params"]


def test_optimize_strictly_beats_a_baseline_at_the_wrong_end(tmp_path, cluster):
    """A known answer: a side finger's mean load is its preload less the lost preload (the
    pulsation only modulates it), so over lost preload in [baseline, 60 N] every other design
    carries less load, by one newton per newton.  The optimizer must find one strictly better
    than the baseline (which sits at the bound), and its load must fall by its lost preload's
    rise (within 5 %: the dynamic part of the load moves a little with the preload)."""
    from combviz.studies.optimize import run_optimize

    lost = tomllib.loads(BASELINE.read_text())["overrides"]["hula.lost_preload_n"]
    study = _study(tmp_path, "opt_known", parameters={"hula.lost_preload_n": {"min": lost,
                                                                              "max": 60.0}},
                   objective={"quantity": "groups.hula_side.load_n", "sense": "minimize"},
                   optimizer={"popsize": 2, "maxiter": 1, "seed": 1})
    rep = run_optimize(study, tmp_path / "out", scheduler=cluster.address, quiet=True)
    base, best = rep["baseline"], rep["best"]
    assert best["params"]["hula.lost_preload_n"] > lost + 1.0
    assert best["objective"] < base["objective"] - 1.0
    drop = base["objective"] - best["objective"]
    assert drop == pytest.approx(best["params"]["hula.lost_preload_n"] - lost, rel=0.05)


def test_uq_gives_probabilities_of_exceeding_each_limit(tmp_path, cluster):
    from combviz.studies.uq import run_uq

    study = _study(tmp_path, "uq", design="mc", n=6, seed=2, interval_h=8000, parameters={
        "hula.lost_preload_n": {"distribution": "triangular", "min": 10, "mode": 31, "max": 60},
        "misalignment.fuel_nozzle_offset_m.1": {"distribution": "normal", "mean": 0,
                                                "std": "0.02 mm", "deviation": True},
    })
    rep = run_uq(study, tmp_path / "out", scheduler=cluster.address, quiet=True)
    assert rep["ran"] == 6 and rep["failed"] == 0
    assert {"nozzle", "hula_finger", "floating_seal"} <= set(rep["components"])
    for d in [*rep["components"].values(), rep["inspection_interval"]]:
        assert 0.0 <= d["p_exceed"] <= 1.0 and d["samples"] == 6
        assert d["ci95"][0] <= d["p_exceed"] <= d["ci95"][1]
    offs = [json.loads(line)["params"]["misalignment.fuel_nozzle_offset_m.1"]
            for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    calibrated = tomllib.loads((REPO / "sessions" / "ms9e_baseline.toml").read_text())[
        "overrides"]["misalignment.fuel_nozzle_offset_m.1"]
    assert all(abs(o - calibrated) < 1.5e-4 for o in offs)  # drawn about the calibrated value
    assert (tmp_path / "out" / "uq_hist.png").stat().st_size > 0
    # report.md / report.html (issue 22): each component's row is its own (uq.json)
    md, _ = check_report(tmp_path / "out")
    table = {r[""].strip("`*"): r for r in md_table(md, "")}
    saved = json.loads((tmp_path / "out" / "uq.json").read_text())
    for c, d in [*saved["components"].items(),
                 ("inspection interval (first limit)", saved["inspection_interval"])]:
        assert table[c]["P(limit < 8,000 h)"] == f"{d['p_exceed']:.3f}", c
        assert table[c]["P50"] == (hours(d["p50_h"]) if d["p50_h"] is not None else "—"), c
    assert hours(saved["inspection_interval"]["p50_h"]) in opening(md)


def test_uq_probability_known_answers():
    """P(hours to limit < I) on hours whose answer is known by counting, and the Wilson score
    interval against its textbook values (0 of 10: upper bound z^2 / (n + z^2) = 0.2775; 5 of
    10: 0.2366 to 0.7634).  A limit never reached (inf) is never an exceedance."""
    from combviz.studies.uq import distribution, wilson

    hours = [1000.0, 2000.0, 3000.0, math.inf]
    assert distribution(hours, 2500.0)["exceed"] == 2  # 1000 and 2000 come before 2500 h
    assert distribution(hours, 2500.0)["p_exceed"] == 0.5
    assert distribution(hours, 500.0)["p_exceed"] == 0.0  # the interval before every sample
    assert distribution(hours[:3], 1e9)["p_exceed"] == 1.0  # after every sample
    d = distribution(hours, 1e9)
    assert d["exceed"] == 3 and d["never"] == 1 and d["min_h"] == 1000.0
    assert d["p50_h"] == 2000.0  # percentiles over the finite hours
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.27753, abs=5e-5)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.23659, abs=5e-5), pytest.approx(0.76341, abs=5e-5))
    assert wilson(10, 10)[1] == pytest.approx(1.0) and wilson(10, 10)[0] == pytest.approx(1 - 0.27753, abs=5e-5)


# ------------------------------------------------------------------------- a local cluster


def test_sweep_on_a_local_cluster_from_the_command_line(tmp_path, capsys):
    study = _preload_sweep(tmp_path, [20.0, 40.0])
    out = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "2 computed" in printed
    for f in ("sweep.csv", "sweep.parquet", "effects.csv", "tornado.png", "sweep.json"):
        assert (out / f).exists(), f
    rep = json.loads((out / "sweep.json").read_text())
    assert {e["parameter"] for e in rep["effects"]} == {"hula.lost_preload_n"}
    # report.md / report.html (issue 22): each point's row is its own (sweep.csv); the
    # verdict line the point with the longest interval
    import csv

    md, _ = check_report(out)
    table = {r["point"].strip("`"): r for r in md_table(md, "point")}
    rows = list(csv.DictReader((out / "sweep.csv").read_text().splitlines()))
    assert set(table) == {r["id"] for r in rows}
    for r in rows:
        assert table[r["id"]]["inspection interval"] == hours(float(r["inspection_interval_h"]))
        assert table[r["id"]]["hula.lost_preload_n"].startswith(
            f"{float(r['hula.lost_preload_n']):.2f} N")
    best = max(rows, key=lambda r: float(r["inspection_interval_h"]))
    assert hours(float(best["inspection_interval_h"])) in opening(md) and best["id"] in opening(md)
    assert "tornado.png" in md


# ------------------------------------------------------------------------- bad study files


@pytest.mark.parametrize("data, command, expect", [
    ({"design": "grid", "parameters": {"stops.x_mm": {"levels": [0.1]}}}, "sweep",
     "not a usable key path"),
    ({"design": "grid", "parameters": {"stops.x_m": {"levels": ["3 kg"]}}}, "sweep",
     "expected a quantity in m"),
    ({"design": "grid", "bogus": 1, "parameters": {"stops.x_m": {"levels": [0.1]}}}, "sweep",
     "unknown key"),
    ({"design": "lhs", "parameters": {"stops.x_m": {"min": 0.1, "max": 0.2}}}, "sweep",
     "key 'n'"),
    ({"design": "mc", "n": 3, "parameters": {"stops.x_m": {"distribution": "normal",
                                                           "mean": 0.1}}}, "uq",
     "mean and std"),
    ({"parameters": {"stops.x_m": {"min": 0.1, "max": 0.2}}}, "optimize", "needs an objective"),
    ({"parameters": {"stops.x_m": {"min": 0.1, "max": 0.2}},
      "objective": {"quantity": "groups.hula_side.colour"}}, "optimize", "unknown quantity"),
])
def test_bad_study_file_one_message(tmp_path, capsys, data, command, expect):
    study = _study(tmp_path, "bad", **data)
    out = tmp_path / "out"
    assert main([command, str(study), "--out", str(out), "--quiet"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("combviz: error:") and "bad.toml" in err[0]
    assert expect in err[0]
    assert not out.exists()


def test_bad_study_file_no_traceback(tmp_path):
    study = tmp_path / "bad.toml"
    study.write_text('session = "nowhere.toml"\n[parameters."stops.x_m"]\nlevels = [0.1]\n')
    r = subprocess.run([sys.executable, "-m", "combviz.cli", "sweep", str(study)],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "session not found" in r.stderr and "key 'session'" in r.stderr
    assert not (tmp_path / "runs").exists()


# ------------------------------------------------------------------------- benchmark


def test_bench_studies_runs_every_point_on_both_clusters():
    """`combviz bench-studies` at a toy size (CI runs it: no test is left to an environment
    variable): every point runs on each cluster, the clusters have the workers asked for, the
    throughput is points over the best batch's wall time, and each point's CPU time is its own
    (a worker's share of a core cannot exceed 1)."""
    from combviz.studies.bench import bench_studies

    rep = bench_studies(points=2, duration_s=0.05, repeat=1)
    runs = {r["requested_workers"]: r for r in rep["runs"]}
    assert set(runs) == {1, 2} and runs[2]["workers"] == 2
    for r in runs.values():
        assert not r["errors"] and len(r["wall_s"]) == 1
        assert r["points_per_s"] == pytest.approx(2 / min(r["wall_s"]))
        assert r["cpu_s_per_point"] > 0
        assert all(0 < share <= 1.05 for share in r["core_share_per_worker"])
    assert rep["speedup_2_vs_1"] == pytest.approx(runs[2]["points_per_s"]
                                                  / runs[1]["points_per_s"])
