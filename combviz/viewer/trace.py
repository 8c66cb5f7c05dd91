"""Timestamps of a browser change on the server, for ``combviz bench-workflows``' browser part.

With ``COMBVIZ_VIEWER_TRACE=FILE`` set, ``combviz serve`` appends one JSON line per event to
FILE: ``{"t": wall clock s (time.time(), the page's Date.now()/1e3 on the same machine),
"what": ..., **details}``, with the thread CPU time of the thread that logged it.  Events: a
field's keystroke received (``key``), its value queued (``queued``), the simulation thread's
restart (``restart``), the design built and installed (``installed``), the simulation built
(``sim_built``), the provisional and steady figures published (``published``), and the GUI
thread's messages of those figures sent (``figures_sent``).  Unset (the default) it costs one
attribute test per event.  The file is the bench's own (in its temporary folder)."""

from __future__ import annotations

import json
import os
import threading
import time

_PATH = os.environ.get("COMBVIZ_VIEWER_TRACE") or None
_LOCK = threading.Lock()


def enabled() -> bool:
    return _PATH is not None


def event(what: str, **details) -> None:
    if _PATH is None:
        return
    rec = {"t": time.time(), "what": what, "thread": threading.current_thread().name,
           "thread_cpu_s": time.thread_time(), "process_cpu_s": time.process_time(), **details}
    line = json.dumps(rec, default=str) + "\n"
    with _LOCK:
        with open(_PATH, "a", encoding="utf-8") as fh:
            fh.write(line)


def read(path) -> list[dict]:
    """The events of a trace file (a line that does not parse is skipped)."""
    out = []
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError:
        return out
    for line in text.splitlines():
        try:
            out.append(json.loads(line))
        except ValueError:
            continue
    return out
