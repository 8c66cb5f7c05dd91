"""Report figures drawn in forked workers: the same files as drawing them one after the other,
the same error where a job fails, and no fork where it is not safe."""

from __future__ import annotations

import errno
import signal
import threading

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from combviz.report import _render


def _line(seed: int, title: str) -> Figure:
    fig = Figure(figsize=(3, 2), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.plot(np.random.default_rng(seed).normal(size=50) + 120.3)
    ax.set_title(title)
    return fig


def _nothing(*_args, **_kwargs):
    return None


def _full_disk(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, "No space left on device")


def _jobs(tmp, tag):
    return [(tmp / f"{tag}_{i}.png", _line, (i,), {"title": f"figure {i}"}, None)
            for i in range(4)] + [(tmp / f"{tag}_none.png", _nothing, (), {}, None)]


@pytest.fixture(autouse=True)
def no_figure_cache(request, monkeypatch):
    """The drawing itself is tested here: no figure comes from the figure cache (but in the
    cache's own tests, which give it a folder of their own)."""
    if "figure_cache" not in request.fixturenames:
        monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")


@pytest.fixture
def no_other_threads(monkeypatch):
    """The test process as a command's is when it draws its report: one Python thread (earlier
    tests leave servers' and clusters' threads running in pytest's)."""
    monkeypatch.setattr(_render.threading, "active_count", lambda: 1)


def test_parallel_figures_are_the_sequential_ones(tmp_path, monkeypatch, no_other_threads):
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "1")
    assert _render.workers(5) == 1
    seq = _render.render(_jobs(tmp_path, "seq"))
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "2")
    assert _render.workers(5) == 2
    forked = []
    real_pool = _render.multiprocessing.get_context("fork").Pool

    def counting_pool(n, **kw):  # the parallel path really is taken
        forked.append(n)
        return real_pool(n, **kw)

    ctx = _render.multiprocessing.get_context("fork")
    monkeypatch.setattr(type(ctx), "Pool", lambda self, n, **kw: counting_pool(n, **kw))
    par = _render.render(_jobs(tmp_path, "par"))
    assert forked == [2]
    assert seq == par == [True, True, True, True, False]
    for i in range(4):
        assert (tmp_path / f"seq_{i}.png").read_bytes() == (tmp_path / f"par_{i}.png").read_bytes()
    assert not (tmp_path / "seq_none.png").exists() and not (tmp_path / "par_none.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"{t}_{i}.png" for t in ("seq", "par") for i in range(4)])  # no temporary files left


def test_a_failed_figure_raises_its_own_error(tmp_path, monkeypatch, no_other_threads):
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "2")
    assert _render.workers(3) == 2  # drawn in workers
    jobs = _jobs(tmp_path, "f")[:2] + [(tmp_path / "full.png", _full_disk, (), {}, None)]
    with pytest.raises(OSError) as e:
        _render.render(jobs)
    assert e.value.errno == errno.ENOSPC
    assert not (tmp_path / "full.png").exists()


def test_no_fork_while_other_threads_run(monkeypatch):
    monkeypatch.delenv("COMBVIZ_FIGURE_WORKERS", raising=False)
    monkeypatch.setattr(_render.os, "cpu_count", lambda: 8)
    with monkeypatch.context() as m:
        m.setattr(_render.threading, "active_count", lambda: 1)
        assert _render.workers(7) == 4 and _render.workers(2) == 2 and _render.workers(1) == 1
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert _render.workers(7) == 1
    finally:
        stop.set()
        t.join()
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "zero")
    assert _render.workers(7) == 1


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def test_workers_leave_no_traceback_under_a_commands_signal_handlers(
        tmp_path, monkeypatch, no_other_threads, capfd):
    """A command turns SIGTERM into KeyboardInterrupt (combviz.cli); the forked workers inherit
    that, and stopping the pool with SIGTERM printed 'Process ForkPoolWorker-2: Traceback ...'
    at the end of every `combviz run`."""
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "2")
    old = signal.signal(signal.SIGTERM, _interrupt)
    try:
        assert _render.render(_jobs(tmp_path, "q")) == [True, True, True, True, False]
    finally:
        signal.signal(signal.SIGTERM, old)
    err = capfd.readouterr().err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


DRAWN: list[int] = []


def _counted(seed: int, title: str) -> Figure:
    DRAWN.append(seed)
    return _line(seed, title)


@pytest.fixture
def figure_cache(tmp_path, monkeypatch):
    monkeypatch.delenv("COMBVIZ_NO_CACHE", raising=False)
    monkeypatch.setenv("COMBVIZ_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("COMBVIZ_FIGURE_WORKERS", "1")
    DRAWN.clear()
    return tmp_path / "cache" / "figures"


def _counted_jobs(tmp, tag, seeds=(0, 1, 2)):
    return [(tmp / f"{tag}_{i}.png", _counted, (s,), {"title": f"figure {i}"}, None)
            for i, s in enumerate(seeds)]


def test_figure_cache_copies_a_figure_drawn_before_and_draws_what_changed(tmp_path, figure_cache):
    assert _render.render(_counted_jobs(tmp_path, "a")) == [True] * 3
    assert DRAWN == [0, 1, 2] and len(list(figure_cache.glob("*.png"))) == 3
    DRAWN.clear()
    assert _render.render(_counted_jobs(tmp_path, "b")) == [True] * 3
    assert DRAWN == [], "a figure with the same data was drawn again"
    for i in range(3):
        assert (tmp_path / f"a_{i}.png").read_bytes() == (tmp_path / f"b_{i}.png").read_bytes()
    # one figure's data changed: that one is drawn, and is the new data's figure
    assert _render.render(_counted_jobs(tmp_path, "c", seeds=(0, 7, 2))) == [True] * 3
    assert DRAWN == [7]
    assert (tmp_path / "c_1.png").read_bytes() != (tmp_path / "a_1.png").read_bytes()
    _render.render([(tmp_path / "fresh.png", _line, (7,), {"title": "figure 1"}, None)])
    assert (tmp_path / "c_1.png").read_bytes() == (tmp_path / "fresh.png").read_bytes()
    # another title is another figure
    DRAWN.clear()
    _render.render([(tmp_path / "t.png", _counted, (0,), {"title": "other"}, None)])
    assert DRAWN == [0]


def test_a_damaged_figure_entry_is_drawn_again(tmp_path, figure_cache):
    _render.render(_counted_jobs(tmp_path, "a", seeds=(3,)))
    (entry,) = figure_cache.glob("*.png")
    good = entry.read_bytes()
    entry.write_bytes(good[: len(good) // 2])  # truncated
    DRAWN.clear()
    _render.render(_counted_jobs(tmp_path, "b", seeds=(3,)))
    assert DRAWN == [3], "a truncated entry was copied"
    assert (tmp_path / "b_0.png").read_bytes() == good
    (entry,) = figure_cache.glob("*.png")  # rewritten, the damaged one gone
    assert entry.read_bytes() == good


def test_figure_cache_off_and_unpicklable_jobs_draw(tmp_path, figure_cache, monkeypatch):
    _render.render(_counted_jobs(tmp_path, "a", seeds=(4,)))
    monkeypatch.setenv("COMBVIZ_NO_CACHE", "1")
    DRAWN.clear()
    _render.render(_counted_jobs(tmp_path, "b", seeds=(4,)))
    assert DRAWN == [4]
    monkeypatch.delenv("COMBVIZ_NO_CACHE")
    job = (tmp_path / "l.png", lambda: _counted(5, "lambda"), (), {}, None)
    DRAWN.clear()
    assert _render.render([job]) == [True] and _render.render([job]) == [True]
    assert DRAWN == [5, 5]  # a lambda has no stable key: never cached
