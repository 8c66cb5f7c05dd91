"""The browser's animation cannot starve the solver (combviz.viewer.pacing): the GUI thread's
frame cap and its sleep after every frame, on a fake clock, and the diffs: only the nodes that
moved are sent."""

from __future__ import annotations

import numpy as np
import pytest

from combviz.viewer import app
from combviz.viewer import pacing as pc


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _frames_in(pacer, clock, seconds, frame_cost_s, busy=False):
    """Frames a GUI loop shaped like app.ViewerApp._loop draws in ``seconds`` of the fake
    clock, each frame costing ``frame_cost_s``; and the total time it slept."""
    end = clock.t + seconds
    frames, slept = 0, 0.0
    while clock.t < end:
        t0 = clock()
        clock.t += frame_cost_s  # the frame's work
        frames += 1
        w = pacer.wait_s(t0, busy=busy)
        slept += w
        clock.t += w
    return frames, slept


def test_frame_rate_is_capped_and_every_frame_is_followed_by_a_sleep():
    clock = FakeClock()
    p = pc.FramePacer(10.0, busy_hz=4.0, min_sleep_s=0.02, clock=clock)
    frames, _ = _frames_in(p, clock, 10.0, 0.001)
    assert frames <= 10 * 10 + 1
    frames, _ = _frames_in(p, clock, 10.0, 0.001, busy=True)  # a run is computing figures
    assert frames <= 4 * 10 + 1
    # a frame slower than its period is still followed by a sleep: the solver gets the GIL
    frames, slept = _frames_in(p, clock, 10.0, 0.3)
    assert slept >= frames * 0.02 - 1e-12
    assert p.wait_s(clock() - 0.3) == pytest.approx(0.02)
    assert p.wait_s(clock()) == pytest.approx(0.1)
    assert p.wait_s(clock(), busy=True) == pytest.approx(0.25)
    with pytest.raises(ValueError):
        pc.FramePacer(0.0)


def test_the_apps_pacer_is_the_capped_one():
    assert app.GUI_BUSY_HZ < app.GUI_HZ <= 30 and app.GUI_MIN_SLEEP_S > 0


class Handle:
    def __init__(self, log, name):
        self.log, self.name = log, name

    def __setattr__(self, k, v):
        if k in ("position", "wxyz"):
            self.log.append((self.name, k))
        object.__setattr__(self, k, v)


class Layout:
    def __init__(self, names):
        self.names = names

    def slot(self, name):
        return self.names.index(name)


def test_only_the_nodes_that_moved_are_sent():
    names = ["ground", "liner", "tp", "outer_seal"]
    log: list = []
    handles = {n: Handle(log, n) for n in names}
    lay = Layout(names)
    diff = pc.PoseDiff()
    pos = np.arange(12, dtype=float).reshape(4, 3)
    wxyz = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    assert pc.send_poses(handles, lay, pos, wxyz, diff) == 4  # the first frame: all
    assert len(log) == 8
    log.clear()
    assert pc.send_poses(handles, lay, pos.copy(), wxyz.copy(), diff) == 0  # nothing moved
    assert log == []
    pos2 = pos.copy()
    pos2[2, 0] += 1e-6  # the TP moved a micron
    q2 = wxyz.copy()
    q2[3] = [np.cos(1e-4), np.sin(1e-4), 0.0, 0.0]  # a seal turned
    assert pc.send_poses(handles, lay, pos2, q2, diff) == 2
    assert sorted({n for n, _ in log}) == ["outer_seal", "tp"]
    assert handles["tp"].position == tuple(pos2[2])
    log.clear()
    diff.forget()  # a new scene: all again
    assert pc.send_poses(handles, lay, pos2, q2, diff) == 4
