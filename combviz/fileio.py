"""Saved files are written atomically: to a temporary file beside the target, renamed into
place (readable by all, 0644), and removed again if the write fails.  Plus the one JSON
cleaner for results (numpy scalars to Python, non-finite floats to null or text), and the one
check of a file combviz is asked to read (:func:`input_file_problem`: stat first, never open a
pipe or a device)."""

from __future__ import annotations

import math
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np


# the largest file a user path may name for combviz to read, by kind (docs/reference/limits.md):
# a load or measured time series (CSV), a design, session or study (TOML: kilobytes, a
# calibrated session with its ensemble some tens of kilobytes), a hardness table
MAX_CSV_BYTES = 100 * 10**6
MAX_TOML_BYTES = 16 * 10**6

_KINDS = ((stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def input_file_problem(path: str | Path, *, max_bytes: int | None = None) -> str | None:
    """What keeps ``path`` from being read as an input file, found with ``stat`` alone (nothing
    is opened: a FIFO blocks its reader, ``/dev/zero`` never ends): "file not found", "is a
    folder", "is not a regular file (a named pipe (FIFO))", "is 230 MB, too large (at most 100 MB)";
    None for a regular file of at most ``max_bytes``.  A symlink is judged by its target."""
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return "file not found"
    except (OSError, ValueError) as exc:  # permission, a name too long, a NUL in the path
        return f"cannot read file ({getattr(exc, 'strerror', None) or exc})"
    if stat.S_ISDIR(st.st_mode):
        return "is a folder"
    if not stat.S_ISREG(st.st_mode):
        kind = next((name for test, name in _KINDS if test(st.st_mode)), "not a file")
        return f"is not a regular file ({kind})"
    if max_bytes is not None and st.st_size > max_bytes:
        return f"is {st.st_size / 1e6:.0f} MB, too large (at most {max_bytes / 1e6:.0f} MB)"
    return None


def atomic_write(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(tmp_path)`` for a temporary file beside ``path``, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8", newline=""))


def atomic_save_figure(fig, path: str | Path, *, dpi: int = 120) -> Path:
    """Save a matplotlib Figure as PNG."""
    return atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=dpi))


def number(x) -> float | None:
    """A finite float, or None for None / NaN / inf / anything that is not a number."""
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def plain(x):
    """``x`` in JSON's types, non-finite floats kept: dict keys as text, tuples as lists,
    numpy arrays and scalars as lists and Python numbers, paths as text (for hashing and
    storing; :func:`json_safe` then makes it strict JSON)."""
    if isinstance(x, dict):
        return {str(k): plain(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist())
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    return x


def json_safe(x, *, inf_as_text: bool = False):
    """``x`` with numpy scalars as Python numbers and NaN as None; infinities as None, or as
    "inf" / "-inf" with ``inf_as_text`` (study tables, where 'never' is a result)."""
    if isinstance(x, dict):
        return {k: json_safe(v, inf_as_text=inf_as_text) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v, inf_as_text=inf_as_text) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        if math.isnan(x) or not inf_as_text:
            return None
        return "inf" if x > 0 else "-inf"
    return x
