"""A disk cache of installed states (``combviz.combustor.install.install``), so a warm
``combviz run`` of a design it has installed before skips the statics and shim solve (about
1.5 s of the MS9E's warm run).

* **Key**: a hash of the built design dict (``build_design``'s output: every value that reaches
  the solve, in canonical JSON with exact float reprs), the design file's name (it is named in
  the solve's error messages) and the code version: the sources of the packages the solve runs
  (``combviz/engine``, ``combviz/combustor``, ``combviz/laws``, ``combviz/design``) and the
  versions of Python, numpy, numba and pybullet.  A changed design, a changed solver or another
  library is a different key: a miss, solved afresh.
* **Where**: ``$XDG_CACHE_HOME/combviz/installed/`` (default ``~/.cache``), or
  ``COMBVIZ_CACHE_DIR/installed/``; never the user's output folder.  ``COMBVIZ_NO_CACHE=1``
  turns it off.  An unwritable cache is no error: the state is solved as without one.
* **Entries** are JSON (Python's float repr round-trips every double exactly, NaN and the
  infinities included) holding the key and a hash of the state; a corrupt, truncated or stale
  entry (unreadable, another key, a hash that does not match) is ignored, solved afresh and
  rewritten atomically (``combviz.fileio.atomic_write_text``).
* The newest ``KEEP`` entries are kept.
* **In memory** too, inside ``in_memory()`` (a study point, ``combviz.studies.evaluate``): a
  worker that installs the same design again takes one of its last ``KEEP_MEMORY`` states from
  memory, kept as the entry's JSON text (each hit is parsed afresh, so no caller shares or
  alters another's dict), without reading or checking the disk entry.  Outside the block only
  the disk is used.  In memory the state is also found by the cheap key ``template_key``: a
  hash of the design's own (template) dict, as the design file and the overrides give it,
  before ``build_design`` expands it (a few kB instead of the built 85 kB; the build is a pure
  function of that dict).  ``remembered(template, design_file)`` is looked up before the
  expansion, so a hit skips building, validating and hashing the built design (about 0.07 s of
  a study point's 0.08 s of loading, see docs/speed.md).
* Only a successful solve is stored: an interference raises as before, every time.
* A hit returns the same values as the solve (tests/test_install_cache.py checks the state bit
  for bit and a run's summary.json against a cold run's); lists where the solve made tuples.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import sys
import threading
from collections import OrderedDict
from pathlib import Path

import numpy as np

from combviz.fileio import plain

VERSION = 1  # of the entry format
KEEP = 500  # entries (about 0.1 MB each for the MS9E): the oldest beyond are removed
KEEP_MEMORY = 32  # states kept in this process's memory (the JSON text, about 0.1 MB each)
_MEMORY: OrderedDict[str, str] = OrderedDict()  # key -> the state's JSON text, newest last
_TEMPLATES: OrderedDict[str, str] = OrderedDict()  # template_key -> its design_key in _MEMORY
_LOCAL = threading.local()  # .memory: inside in_memory()


@contextlib.contextmanager
def in_memory():
    """Inside the block, ``cached_install`` keeps and takes states in this process's memory."""
    before = getattr(_LOCAL, "memory", False)
    _LOCAL.memory = True
    try:
        yield
    finally:
        _LOCAL.memory = before
_PKG = Path(__file__).resolve().parents[1]
_CODE_DIRS = ("engine", "combustor", "laws", "spec")


def cache_dir() -> Path:
    root = os.environ.get("COMBVIZ_CACHE_DIR")
    base = Path(root) if root else (Path(os.environ.get("XDG_CACHE_HOME") or
                                         Path.home() / ".cache") / "combviz")
    return base / "installed"


def enabled() -> bool:
    return os.environ.get("COMBVIZ_NO_CACHE", "").strip() not in ("1", "true", "yes")


def _version(dist: str) -> str:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "-"


@functools.cache
def code_key() -> str:
    """Hash of the sources the installed state depends on and of the libraries' versions."""
    h = hashlib.sha256(f"v{VERSION} {sys.version} np {np.__version__}".encode())
    for dist in ("numba", "pybullet"):
        h.update(f" {dist} {_version(dist)}".encode())
    for d in _CODE_DIRS:
        for f in sorted((_PKG / d).rglob("*.py")):
            h.update(str(f.relative_to(_PKG)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _dumps(x) -> str:
    return json.dumps(plain(x), sort_keys=True, separators=(",", ":"), allow_nan=True)


def design_key(raw: dict, design_file: str) -> str:
    h = hashlib.sha256(code_key().encode())
    h.update(Path(design_file).name.encode())
    h.update(_dumps(raw).encode())
    return h.hexdigest()


def template_key(template: dict, design_file: str) -> str:
    """The cheap in-memory key: the design's template dict (before ``build_design``), the
    design file's name and the code version."""
    h = hashlib.sha256(b"template " + code_key().encode())
    h.update(Path(design_file).name.encode())
    h.update(_dumps(template).encode())
    return h.hexdigest()


def remembered(template: dict, design_file: str) -> tuple[str | None, dict | None]:
    """Inside ``in_memory()``: (the template's cheap key, the installed state this process
    solved or loaded before for the same template dict, parsed afresh, or None); outside it
    (None, None).  The key goes to ``cached_install(..., template_hash=)``, taken before the
    template is built."""
    if not (getattr(_LOCAL, "memory", False) and enabled()):
        return None, None
    tkey = template_key(template, design_file)
    key = _TEMPLATES.get(tkey)
    text = _MEMORY.get(key) if key is not None else None
    if text is None:
        return tkey, None
    _MEMORY.move_to_end(key)
    return tkey, json.loads(text)


def _path(key: str) -> Path:
    return cache_dir() / f"{key[:32]}.json"


def load(key: str) -> dict | None:
    """The cached installed design dict of ``key``, or None (absent, corrupt or stale)."""
    try:
        entry = json.loads(_path(key).read_text(encoding="utf-8"))
        state = entry["state"]
        if (entry.get("version") != VERSION or entry.get("key") != key
                or entry.get("state_sha256") != hashlib.sha256(_dumps(state).encode()).hexdigest()
                or not isinstance(state, dict)):
            return None
        return state
    except (OSError, ValueError, KeyError, TypeError):
        return None


def store(key: str, state: dict) -> None:
    """Write the entry atomically; a cache that cannot be written is skipped."""
    from combviz.fileio import atomic_write_text

    state_plain = plain(state)
    text = json.dumps({"version": VERSION, "key": key,
                       "state_sha256": hashlib.sha256(_dumps(state_plain).encode()).hexdigest(),
                       "state": state_plain}, allow_nan=True)
    try:
        atomic_write_text(_path(key), text)
        entries = sorted(cache_dir().glob("*.json"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-KEEP]:  # a study's hundreds of designs do not pile up
            old.unlink(missing_ok=True)
    except OSError:
        pass


def cached_install(raw: dict, *, design_file: str = "<design>", solve=None,
                   template_hash: str | None = None) -> dict:
    """``install(raw, design_file=...)``, from the cache when this design was installed before
    by this code; a miss solves and stores the state.  ``template_hash``: the cheap key
    (``template_key``, from ``remembered``) of the dict ``raw`` was built from, under which the
    state is also kept in memory."""
    if solve is None:
        from combviz.combustor.install import install as solve
    if not enabled():
        return solve(raw, design_file=design_file)
    key = design_key(raw, design_file)
    memory = getattr(_LOCAL, "memory", False)
    if memory and template_hash is not None:  # the template builds this design
        _TEMPLATES[template_hash] = key
        _TEMPLATES.move_to_end(template_hash)
        while len(_TEMPLATES) > KEEP_MEMORY:
            _TEMPLATES.popitem(last=False)
    text = _MEMORY.get(key) if memory else None
    if text is not None:
        _MEMORY.move_to_end(key)
        return json.loads(text)
    hit = load(key)
    if hit is None:
        hit = solve(raw, design_file=design_file)
        store(key, hit)
    if memory:
        _remember(key, hit)
    return hit


def _remember(key: str, state: dict) -> None:
    """Keep ``state`` (as JSON text, the form a disk hit returns) for this process."""
    _MEMORY[key] = json.dumps(plain(state), allow_nan=True)
    _MEMORY.move_to_end(key)
    while len(_MEMORY) > KEEP_MEMORY:
        _MEMORY.popitem(last=False)
