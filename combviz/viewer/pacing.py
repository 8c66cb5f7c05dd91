"""The browser's animation, kept from starving the solver: a frame cap and diffs.

* ``FramePacer``: the GUI thread draws at most ``hz`` frames a second, fewer (``busy_hz``) while
  a run of a changed design is computing its figures, and after every frame it sleeps at least
  ``min_sleep_s`` even when the frame took longer than its period (a frame's Python work holds
  the GIL; without the floor a slow frame was followed by the next one at once, and the
  simulation thread waited for the GIL between its samples).
* ``SceneGate``: the 3D scene (body poses, force arrows) is sent at most ``hz`` times a second,
  ``busy_hz`` while a changed design computes, however often the GUI loop runs.  Every scene
  message makes the browser draw the canvas again, and in a browser without a GPU (software
  WebGL) that draw is the page's largest cost: at 10 scene frames a second on the loaded 2-core
  machine the page's main thread was busy 99 % of the time, drew 0.3 frames a second, and a
  typed value reached the server 15-18 s after it was typed.  The panels (status, figures,
  charts) do not wait for the gate: figures are shown at the next GUI frame after they are
  published (the simulation thread wakes the GUI loop).
* ``PoseDiff``: a node's transform is sent to the browser only when it changed (beyond
  ``tol``): a body at rest, the ground and every body while paused cost no message, and a
  frame sends only the bodies that moved.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


class FramePacer:
    def __init__(self, hz: float, *, busy_hz: float | None = None, min_sleep_s: float = 0.02,
                 clock: Callable[[], float] = time.perf_counter):
        if not hz > 0:
            raise ValueError("a frame rate must be positive")
        self.hz = float(hz)
        self.busy_hz = float(busy_hz) if busy_hz else self.hz
        self.min_sleep_s = float(min_sleep_s)
        self.clock = clock

    def wait_s(self, frame_start: float, *, busy: bool = False) -> float:
        """How long to sleep after a frame that began at ``frame_start`` (clock seconds)."""
        period = 1.0 / (self.busy_hz if busy else self.hz)
        return max(self.min_sleep_s, period - (self.clock() - frame_start))


class SceneGate:
    def __init__(self, hz: float, *, busy_hz: float | None = None,
                 clock: Callable[[], float] = time.perf_counter):
        if not hz > 0 or (busy_hz is not None and not busy_hz > 0):
            raise ValueError("a frame rate must be positive")
        self.hz = float(hz)
        self.busy_hz = float(busy_hz) if busy_hz else self.hz
        self.clock = clock
        self._last = -float("inf")

    def due(self, *, busy: bool = False, force: bool = False) -> bool:
        """Whether a scene frame may be sent now (and, if so, it counts as sent)."""
        now = self.clock()
        if force or now - self._last >= 1.0 / (self.busy_hz if busy else self.hz):
            self._last = now
            return True
        return False


class PoseDiff:
    """The last transform sent of each node; ``changed`` says whether a new one differs."""

    def __init__(self, tol: float = 1e-9):
        self.tol = tol
        self._sent: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    def changed(self, name: str, position, wxyz) -> bool:
        p = np.asarray(position, float)
        q = np.asarray(wxyz, float)
        last = self._sent.get(name)
        if last is not None and np.allclose(last[0], p, rtol=0.0, atol=self.tol) \
                and np.allclose(last[1], q, rtol=0.0, atol=self.tol):
            return False
        self._sent[name] = (p.copy(), q.copy())
        return True

    def forget(self) -> None:
        """A new scene: every node is sent again."""
        self._sent.clear()


def send_poses(handles: dict, layout, pos: np.ndarray, wxyz: np.ndarray, diff: PoseDiff) -> int:
    """Set the transforms of the nodes that moved; returns how many were sent."""
    n = 0
    for name, h in handles.items():
        s = layout.slot(name)
        if diff.changed(name, pos[s], wxyz[s]):
            h.position = tuple(pos[s])
            h.wxyz = tuple(wxyz[s])
            n += 1
    return n
