"""Options of every compiled (numba) kernel: cached on disk so a second process starts fast;
numpy's error model (no Python zero-division checks: every division is guarded) and fast math
without nnan/ninf, so the NaN and runaway checks of the engine stay honest (~8 % faster).

The disk cache is keyed by the sources of every compiled function. numba's own cache checks only
the timestamp of the file a function is defined in, so the engine's kernel, which inlines the
laws of ``combviz/laws/``, kept running a stale copy of a law that had changed (found when a
deliberately broken Hertz-in-series law did not change a single result). Unless the user sets
``NUMBA_CACHE_DIR``, the cache lives in ``$XDG_CACHE_HOME/combviz/numba/<hash of the sources>``
(default ``~/.cache``): a changed law is a new directory, compiled afresh."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

JIT = dict(cache=True, error_model="numpy", fastmath={"nsz", "arcp", "contract", "afn", "reassoc"})

# The per-step kernel and the compiled run loop allocate nothing, so they run without numba's
# reference counting (NRT): with it, every array handed to an inlined helper took an atomic
# incref/decref pair, and on the MS9E those ``lock incq/decq`` were a third of the kernel's
# cycles (found with ``perf``; 27.5 -> 18.5 us per kernel call on a loaded machine, results
# bit-identical).  A kernel that allocates fails to compile with this option, loudly.
KERNEL_JIT = dict(JIT, _nrt=False)

_PKG = Path(__file__).resolve().parents[1]
# every file defining or inlining a compiled function
_SOURCES = (*sorted((_PKG / "laws").glob("*.py")), _PKG / "engine" / "kernel.py",
            _PKG / "engine" / "capi.py", _PKG / "bench.py")


def sources_key() -> str:
    """Hash of the compiled functions' sources (and of numba's version)."""
    h = hashlib.sha256(numba.__version__.encode())
    for f in _SOURCES:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


if not os.environ.get("NUMBA_CACHE_DIR"):
    _root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "combviz" / "numba"
    try:
        (_root / sources_key()).mkdir(parents=True, exist_ok=True)
        numba.config.CACHE_DIR = str(_root / sources_key())
    except OSError:  # no writable home: numba's default (beside the sources, or its own)
        pass


# The test suite compiles the kernels once, in a child process, while its workers start on the
# tests that need none (tests/conftest.py).  It names a file in COMBVIZ_NUMBA_WARMUP that the
# child's end creates; a process that meets a first compilation before then (a worker, or a
# `combviz` a test started) waits for it and then loads the child's work from the disk cache,
# instead of compiling the same kernels a second time on the same cores.
WARMUP_WAIT_S = 1800.0


def wait_for_warmup(flag: Path, timeout_s: float = WARMUP_WAIT_S) -> bool:
    """Wait until ``flag`` exists (True) or ``timeout_s`` passed (False)."""
    import time

    deadline = time.monotonic() + timeout_s
    while not flag.exists():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.1)
    return True


def _install_warmup_wait(flag: Path) -> None:
    from numba.core.dispatcher import Dispatcher

    first = Dispatcher.compile

    def compile(self, sig):  # the first compilation of this process (a cache load included)
        Dispatcher.compile = first
        if not flag.exists():
            import time

            t0 = time.monotonic()
            wait_for_warmup(flag)
            # who waited and how long (the suite's summary counts them); the folder is the
            # suite's own
            try:
                with open(flag.with_name("waits"), "a") as f:
                    f.write(f"{time.monotonic() - t0:.1f}\t{self.py_func.__qualname__}\t"
                            f"{os.environ.get('PYTEST_CURRENT_TEST', '')}\n")
            except OSError:
                pass
        return first(self, sig)

    Dispatcher.compile = compile


if os.environ.get("COMBVIZ_NUMBA_WARMUP"):
    _install_warmup_wait(Path(os.environ["COMBVIZ_NUMBA_WARMUP"]))
