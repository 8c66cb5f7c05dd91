"""Commands from the browser to the simulation thread, and the queue that coalesces them.

GUI callbacks never run physics: they put a :class:`Command` on a :class:`CommandQueue`, and
the simulation thread drains the queue between steps.  Commands with the same ``key``
coalesce: a burst of changes to one control keeps only the latest value (moved to the end, so
the order of different controls is kept), and repeated "step" presses add up.  The queue can
hold at most one command per key, so it never backs up.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field, replace
from typing import Any

# commands that start a new simulation (their figures are recomputed from rest)
RESTART_KINDS = frozenset({"set", "reset", "preset", "load_session"})
MAX_STEPS = 1000


@dataclass(frozen=True)
class Command:
    kind: str  # set, play, pause, step, reset, speed, preset, load_session, save_session, ...
    key: str = ""  # coalescing key (default: the kind)
    value: Any = None
    t_wall: float = field(default_factory=time.perf_counter)  # when the browser asked

    def __post_init__(self):
        if not self.key:
            object.__setattr__(self, "key", self.kind)


class CommandQueue:
    """Thread-safe, coalescing by ``Command.key``."""

    def __init__(self) -> None:
        self._items: OrderedDict[str, Command] = OrderedDict()
        self._cond = threading.Condition()

    def put(self, cmd: Command) -> None:
        with self._cond:
            old = self._items.pop(cmd.key, None)
            if old is not None and cmd.kind == "step" == old.kind:
                cmd = replace(cmd, value=min(MAX_STEPS, int(old.value or 1) + int(cmd.value or 1)))
            self._items[cmd.key] = cmd
            self._cond.notify_all()

    def drain(self) -> list[Command]:
        with self._cond:
            out = list(self._items.values())
            self._items.clear()
            return out

    def wait(self, timeout_s: float) -> bool:
        """Block until a command is queued (True) or ``timeout_s`` passes (False)."""
        with self._cond:
            if self._items:
                return True
            self._cond.wait(timeout_s)
            return bool(self._items)

    def has_restart(self) -> bool:
        with self._cond:
            return any(c.kind in RESTART_KINDS for c in self._items.values())

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)
