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
``combviz.fileio.atomic_save_figure`` under its final name.

**The figure cache.**  A figure is a pure function of its job: the drawing function, its
arguments (the run's numbers) and the code that draws it.  Each job is keyed by a hash of its
pickled function names and arguments, of combviz's sources and of matplotlib's version; a
figure drawn before under the same key is copied from ``$XDG_CACHE_HOME/combviz/figures/``
(``COMBVIZ_CACHE_DIR``; off with ``COMBVIZ_NO_CACHE=1``) instead of drawn again: a warm re-run
of an unchanged session skips most of the report's cost (a changed design draws every figure
whose data changed).  An entry's name carries the hash of its bytes: a damaged entry is
ignored and drawn again; the cache keeps the newest ``FIGURE_CACHE_KEEP`` entries."""

from __future__ import annotations

import functools
import hashlib
import multiprocessing
import os
import pickle
import shutil
import signal
import threading
from collections.abc import Callable
from pathlib import Path

from combviz.fileio import atomic_save_figure, atomic_write

MAX_WORKERS = 4
FIGURE_CACHE_KEEP = 200  # entries (PNG files, ~0.1-0.5 MB each)
_PKG = Path(__file__).resolve().parents[1]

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


def _matplotlib_version() -> str:
    """matplotlib's version without importing it (a run whose figures all come from the
    cache never imports matplotlib): the installed distribution's, else the module's."""
    from importlib import metadata

    try:
        return metadata.version("matplotlib")
    except metadata.PackageNotFoundError:
        import matplotlib

        return matplotlib.__version__


@functools.cache
def _code_key() -> str:
    """combviz's sources and matplotlib's version: what draws a figure besides its data."""
    h = hashlib.sha256(f"matplotlib {_matplotlib_version()}".encode())
    for f in sorted(_PKG.rglob("*.py")):
        h.update(str(f.relative_to(_PKG)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def figure_cache_dir() -> Path | None:
    """Where drawn figures are kept (None: the cache is off)."""
    from combviz.combustor import install_cache

    return install_cache.cache_dir().parent / "figures" if install_cache.enabled() else None


def job_key(job) -> str | None:
    """The cache key of a job (None: its arguments cannot be pickled; drawn every time)."""
    _, draw, args, kwargs, finish = job
    try:
        # functions pickle by module and name: a lambda or a closure (whose captured values
        # would not be in the key) cannot, and is drawn every time
        blob = pickle.dumps((draw, finish, args, sorted(kwargs.items())), protocol=5)
    except Exception:  # noqa: BLE001 - a lambda, a closure or an open file: not cacheable
        return None
    h = hashlib.sha256(_code_key().encode())
    h.update(blob)
    return h.hexdigest()[:40]


def _cached(root: Path, key: str) -> Path | None:
    """The entry of ``key`` whose bytes match the hash in its name, else None."""
    for p in root.glob(f"{key}-*.png"):
        try:
            if hashlib.sha256(p.read_bytes()).hexdigest()[:16] == p.stem.split("-")[-1]:
                return p
        except OSError:
            pass
    return None


def _store(root: Path, key: str, written: Path) -> None:
    """Keep a copy of a drawn figure (atomically; a cache that cannot be written is skipped)."""
    try:
        data = written.read_bytes()
        for old in root.glob(f"{key}-*.png"):  # a damaged entry of the same key
            old.unlink(missing_ok=True)
        atomic_write(root / f"{key}-{hashlib.sha256(data).hexdigest()[:16]}.png",
                     lambda tmp: Path(tmp).write_bytes(data))
        entries = sorted(root.glob("*-*.png"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-FIGURE_CACHE_KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass


def render(jobs: list[tuple[Path, Callable, tuple, dict, Callable | None]]) -> list[bool]:
    """Draw and save every job (path, draw, args, kwargs, finish): ``draw(*args, **kwargs)``
    returns a Figure (or None: nothing to draw, nothing written), ``finish(fig)`` (if given)
    touches it up before it is saved to ``path``.  Returns, per job, whether it wrote its
    file.  A job drawn before (same key: see the module's note) is copied from the cache."""
    root = figure_cache_dir()
    out: list[bool | None] = [None] * len(jobs)
    keys: list[str | None] = [None] * len(jobs)
    if root is not None:
        for i, job in enumerate(jobs):
            keys[i] = job_key(job)
            hit = _cached(root, keys[i]) if keys[i] is not None else None
            if hit is not None:
                atomic_write(job[0], lambda tmp, hit=hit: shutil.copyfile(hit, tmp))
                out[i] = True
    todo = [i for i, o in enumerate(out) if o is None]
    for i, ok in zip(todo, _render([jobs[i] for i in todo]), strict=True):
        out[i] = ok
        if ok and root is not None and keys[i] is not None:
            _store(root, keys[i], Path(jobs[i][0]))
    return [bool(o) for o in out]


def _render(jobs: list[tuple[Path, Callable, tuple, dict, Callable | None]]) -> list[bool]:
    """Draw and save the jobs: in forked workers where that is safe, else here."""
    global _JOBS
    if jobs:  # matplotlib is imported on the first figure drawn: here, once, before any fork
        import matplotlib.backends.backend_agg  # noqa: F401  (so forked workers inherit it)
        import matplotlib.figure  # noqa: F401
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
