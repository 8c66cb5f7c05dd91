"""Run study points on Dask distributed.

``study_client(scheduler=None, workers=None)`` gives a client: on an existing cluster
(``tcp://HOST:PORT``, used as it is) or on a local cluster sized to the machine (one
single-threaded worker process per core, at most ``workers``), started and stopped here.

``run_points(client, jobs, store)`` submits every point not in the store as one independent
task (``combviz.studies.evaluate.evaluate_point``), writes each result to the store as it
arrives and shows done/total with an ETA.  A worker that dies mid-study loses nothing: the
scheduler reruns its tasks elsewhere, and the store keeps each point once.  A task that fails
even so (its workers died ``distributed.scheduler.allowed-failures`` times) is recorded with
its error, like a point whose simulation failed.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

from combviz.errors import CombvizError, InputError
from combviz.studies.evaluate import evaluate_point
from combviz.studies.store import ResultStore
from combviz.studies.study import Point


def default_workers() -> int:
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    return max(1, min(2, cpus))


@contextlib.contextmanager
def study_client(scheduler: str | None = None, workers: int | None = None, *,
                 quiet: bool = False, wait_s: float = 120.0) -> Iterator:
    """A distributed.Client, closed (with its local cluster) on exit."""
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            client = Client(scheduler, timeout="15s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise InputError(f"cannot connect to the Dask scheduler ({exc})", key="--scheduler",
                             value=scheduler, expected="the address of a running scheduler, "
                                                       "e.g. tcp://127.0.0.1:8786") from None
        try:
            if not client.scheduler_info().get("workers"):
                if not quiet:
                    print(f"combviz: waiting for workers at {scheduler}", file=sys.stderr)
                try:
                    client.wait_for_workers(1, timeout=wait_s)
                except TimeoutError:
                    raise CombvizError(
                        f"no Dask worker joined {scheduler} in {wait_s:.0f} s") from None
            yield client
        finally:
            client.close()
        return
    if workers is not None and workers < 1:
        raise InputError("expected a whole number >= 1", key="--workers", value=workers)
    n = workers or default_workers()
    # a Ctrl-C while the cluster starts or stops is held until it is up (then raised here,
    # cleanly) or down: raised inside distributed it leaves half-closed clients and noise
    with _sigint_held() as held:
        # workers log only what is CRITICAL: a task's failure comes back with its result, and
        # their shutdown after an interrupt (heartbeats to a closed scheduler) is noise
        cluster = LocalCluster(n_workers=0, threads_per_worker=1, processes=True,
                               host="127.0.0.1", silence_logs=logging.CRITICAL,
                               # no dashboard; the scheduler's plain HTTP routes on a free
                               # loopback port (its default 8787 may be taken)
                               dashboard_address="127.0.0.1:0",
                               scheduler_kwargs={"dashboard": False})
        try:
            _spawn_workers(cluster, n)
            client = Client(cluster)
            t_end = time.monotonic() + wait_s
            while not held:
                try:
                    client.wait_for_workers(n, timeout=0.5)
                    break
                except TimeoutError:
                    if time.monotonic() > t_end:
                        raise CombvizError(f"the local Dask workers did not start in "
                                           f"{wait_s:.0f} s") from None
        except BaseException:
            _close_quietly(locals().get("client"), cluster)
            raise
        if held:
            _close_quietly(client, cluster)
    if held:
        raise KeyboardInterrupt
    try:
        yield client
    finally:
        with _sigint_held():
            _close_quietly(client, cluster)


def _close_quietly(client, cluster) -> None:
    with _quiet_logs():  # a stopped worker's shutdown noise is not for the user
        if client is not None:
            with contextlib.suppress(Exception):
                client.close()
        with contextlib.suppress(Exception):
            cluster.close()


@contextlib.contextmanager
def _sigint_held():
    """Inside the block SIGINT only sets a flag (the yielded list gets an entry); the caller
    decides what to do once the block is through.  Off the main thread: nothing held."""
    import signal
    import threading

    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    old = signal.signal(signal.SIGINT, lambda sig, frame: held.append(sig))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, old)


def _spawn_workers(cluster, n: int, timeout_s: float = 60.0) -> None:
    """Start the local cluster's ``n`` worker processes with SIGINT ignored (inherited across
    their exec), so a Ctrl-C in the terminal, sent to the whole process group, stops the study
    here (cancelling its tasks) instead of raising KeyboardInterrupt in every worker.  Only
    while the processes are spawned (a fraction of a second) is a Ctrl-C not seen."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        cluster.scale(n)
        return
    before = _worker_children()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        cluster.scale(n)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and len(_worker_children() - before) < n:
            time.sleep(0.01)
    finally:
        signal.signal(signal.SIGINT, old)


def _worker_children() -> set[int]:
    """PIDs of this process's children started by multiprocessing's spawn (Dask's workers)."""
    import psutil

    out = set()
    for k in psutil.Process().children():
        try:
            if "spawn_main" in " ".join(k.cmdline()):
                out.add(k.pid)
        except psutil.Error:
            continue
    return out


@contextlib.contextmanager
def _quiet_logs():
    log = logging.getLogger("distributed")
    level = log.level
    log.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        log.setLevel(level)


class StudyProgress:
    """done/total, a bar and the ETA on stderr (redrawn on a terminal, a line every few
    seconds otherwise)."""

    def __init__(self, label: str, total: int, *, done: int = 0, enabled: bool = True,
                 stream=None):
        self.label = label
        self.total = total
        self.start_done = done
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.t0 = time.perf_counter()
        self.last = -1e9

    def __call__(self, done: int, failed: int = 0, *, final: bool = False) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if not final and now - self.last < (0.2 if self.tty else 5.0):
            return
        self.last = now
        el = now - self.t0
        new = done - self.start_done
        left = self.total - done
        eta = f"{el / new * left:5.0f} s" if new > 0 else "    ? s"
        frac = done / self.total if self.total else 1.0
        bar = "#" * int(30 * frac)
        fail = f", {failed} failed" if failed else ""
        msg = (f"{self.label} {done}/{self.total} [{bar:<30}] {100 * frac:5.1f}%  "
               f"{el:6.1f} s, ETA {eta}{fail}")
        if self.tty:
            self.stream.write("\r" + msg + ("\n" if final else ""))
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()


@dataclass
class Job:
    point: Point
    task: dict
    extra: dict = field(default_factory=dict)  # kept in the record (e.g. the can position)


@dataclass
class RunStats:
    total: int = 0
    skipped: int = 0
    done: int = 0
    failed: int = 0
    wall_s: float = 0.0
    interrupted: bool = False
    lost: int = 0  # tasks that ended without a result (cancelled, scheduler lost): not stored


def record_of(job: Job, result: dict) -> dict:
    return {"id": job.point.id, "index": job.point.index, "params": job.point.values,
            **job.extra, "result": result}


def run_points(client, jobs: list[Job], store: ResultStore, *, label: str = "study",
               progress: bool = True, on_record: Callable[[dict], None] | None = None,
               fn: Callable[[dict], dict] = evaluate_point) -> RunStats:
    """Evaluate every job whose point is not in ``store``; results go to the store as they
    arrive.  Returns counts; on Ctrl-C cancels what is left and returns (interrupted)."""
    from distributed import KilledWorker, as_completed

    unique: dict[str, Job] = {}
    for j in jobs:
        unique.setdefault(j.point.id, j)
    todo = [j for pid, j in unique.items() if pid not in store]
    stats = RunStats(total=len(unique), skipped=len(unique) - len(todo))
    stats.failed = sum(1 for pid in unique
                       if pid in store and store.records[pid]["result"].get("error"))
    bar = StudyProgress(label, stats.total, done=stats.skipped, enabled=progress)
    t0 = time.perf_counter()
    if not todo:
        bar(stats.skipped, stats.failed, final=True)
        return stats
    by_key = {}
    futures = []
    for j in todo:
        key = f"combviz-{j.point.id}"
        by_key[key] = j
        futures.append(client.submit(fn, j.task, key=key, pure=False))
    done = stats.skipped
    bar(done, stats.failed)
    ac = as_completed(futures)
    try:
        for fut in ac:
            job = by_key[fut.key]
            try:
                result = fut.result()
            except KilledWorker as exc:  # the point took down every worker it was tried on
                result = {"error": f"task failed: {type(exc).__name__}: {exc}"}
            except Exception:  # cancelled, scheduler lost: not the point's doing, not stored
                stats.lost += 1
                fut.release()
                continue
            fut.release()
            rec = record_of(job, result)
            if store.add(rec):
                stats.done += 1
                done += 1
                if result.get("error"):
                    stats.failed += 1
                if on_record:
                    on_record(rec)
            bar(done, stats.failed)
    except KeyboardInterrupt:
        stats.interrupted = True
        with contextlib.suppress(Exception):
            client.cancel(futures)
    finally:
        stats.wall_s = time.perf_counter() - t0
    bar(done, stats.failed, final=True)
    return stats


def evaluate_jobs(jobs: list[Job], store_path, *, scheduler: str | None = None,
                  workers: int | None = None, resume: bool = False, fresh: bool = False,
                  label: str = "study",
                  quiet: bool = False) -> tuple[list[dict], RunStats]:
    """Open the store and a client, run every job not done, close both.  Returns the records of
    ``jobs`` (in job order; a point not done, after an interrupt, is missing) and the counts.
    ``resume`` / ``fresh``: what to do with results already there (``ResultStore``)."""
    required = dict(jobs[0].extra) if jobs else {}  # every record carries these
    with ResultStore(store_path, resume=resume, fresh=fresh, required=required) as store:
        pending = [j for j in jobs if j.point.id not in store]
        if pending:
            with study_client(scheduler, workers, quiet=quiet) as client:
                stats = run_points(client, jobs, store, label=label, progress=not quiet)
        else:
            stats = run_points(None, jobs, store, label=label, progress=not quiet)
        seen = set()
        records = []
        for j in jobs:
            if j.point.id in store and j.point.id not in seen:
                seen.add(j.point.id)
                records.append(store.records[j.point.id])
    return records, stats
