"""Drawing a report's figures, in parallel where that is safe.

Each figure of a run report is independent and costs 0.3-1.5 s of matplotlib layout and
rendering; the MS9E's seven were about half of a warm ``combviz run``.  ``render`` draws and
saves them in forked worker processes (the data is inherited, nothing is pickled but the
job's index and its outcome) and falls back to drawing them here, one after the other, where a
fork is not safe: one worker or one figure, no ``fork``, other Python threads running (the
browser app, a Dask worker's threads), or a daemonic process (multiprocessing's workers may
not have children).  A figure whose job failed in a worker is drawn again here, so the error
is the one a sequential run raises (a full disk, an interrupted run).  ``COMBVIZ_FIGURE_WORKERS``
sets the number of workers (1: always sequential).

The files are the same either way: each is written atomically by
``combviz.fileio.atomic_save_figure`` under its final name."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from collections.abc import Callable
from pathlib import Path

from combviz.fileio import atomic_save_figure

MAX_WORKERS = 4

# (path, draw, args, kwargs, finish) of the jobs of the render in progress, inherited by the
# forked workers
_JOBS: list[tuple[Path, Callable, tuple, dict, Callable | None]] = []


def workers(n_jobs: int) -> int:
    """How many processes draw ``n_jobs`` figures (1: here, one after the other)."""
    env = os.environ.get("COMBVIZ_FIGURE_WORKERS", "").strip()
    if env:
        try:
            want = max(1, int(env))
        except ValueError:
            want = 1
    else:
        want = min(MAX_WORKERS, os.cpu_count() or 1)
    want = min(want, n_jobs)
    if (want <= 1 or "fork" not in multiprocessing.get_all_start_methods()
            or threading.active_count() > 1 or multiprocessing.current_process().daemon):
        return 1
    return want


def _draw(job) -> bool:
    path, draw, args, kwargs, finish = job
    fig = draw(*args, **kwargs)
    if fig is None:
        return False
    if finish is not None:
        finish(fig)
    atomic_save_figure(fig, path)
    return True


def _worker_signals() -> None:
    """A worker leaves Ctrl-C to the command (which stops the pool) and dies quietly when the
    pool is terminated: the handlers a command installs (SIGTERM raising KeyboardInterrupt) are
    inherited through the fork and printed a worker's traceback at every `combviz run`."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _worker(i: int) -> tuple[int, bool, bool]:
    """(index, written, failed) of job i, drawn in a forked worker."""
    try:
        return i, _draw(_JOBS[i]), False
    except Exception:  # noqa: BLE001 - drawn again in the parent, which raises it
        return i, False, True


def render(jobs: list[tuple[Path, Callable, tuple, dict, Callable | None]]) -> list[bool]:
    """Draw and save every job (path, draw, args, kwargs, finish): ``draw(*args, **kwargs)``
    returns a Figure (or None: nothing to draw, nothing written), ``finish(fig)`` (if given)
    touches it up before it is saved to ``path``.  Returns, per job, whether it wrote its
    file."""
    global _JOBS
    n = workers(len(jobs))
    if n <= 1:
        return [_draw(j) for j in jobs]
    _JOBS = list(jobs)
    pool = multiprocessing.get_context("fork").Pool(n, initializer=_worker_signals)
    try:
        results = pool.map(_worker, range(len(jobs)), chunksize=1)
        pool.close()  # done: the workers exit by themselves (no SIGTERM)
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()
        _JOBS = []
    out = [False] * len(jobs)
    for i, ok, failed in results:
        out[i] = _draw(jobs[i]) if failed else ok
    return out
