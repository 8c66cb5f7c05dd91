"""The browser loop's speed levers hold the figures (issue 22 item 5b): behaviour, never timing.

* A run's per-contact fretting figures are computed once per Results and remembered on it
  (``combviz.wear.fretting.contact_fretting``): the remembered rows equal a fresh computation,
  a changed input is computed again, and a caller changing its rows changes nothing.
* The trace ``combviz bench-workflows`` reads (``combviz.viewer.trace``) and its breakdown of a
  change's seconds.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from combviz.wear import fretting as fr

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def ms9e_results():
    from combviz.engine.sim import Simulation
    from combviz.design.load import load_session

    ls = load_session(REPO / "sessions" / "ms9e_baseline.toml")
    d = ls.design
    sim = Simulation(d, dt_s=d.run.dt_s, design_file=str(ls.design_path))
    try:
        return sim.run(d.run)
    finally:
        sim.close()


def _same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for ra, rb in zip(a, b, strict=True):
        assert ra.keys() == rb.keys()
        for k in ra:  # bit for bit: the same numbers, None where None
            x, y = ra[k], rb[k]
            assert (x is None and y is None) or x == y or (
                isinstance(x, float) and math.isnan(x) and math.isnan(y)), (k, x, y)


def test_fretting_rows_are_computed_once_and_equal_a_fresh_computation(ms9e_results, monkeypatch):
    res = replace(ms9e_results)  # a new Results: nothing remembered yet
    fresh = fr._contact_fretting(copy.copy(res))
    calls = []
    real = fr._contact_fretting
    monkeypatch.setattr(fr, "_contact_fretting", lambda r: calls.append(1) or real(r))
    first = fr.contact_fretting(res)
    again = fr.contact_fretting(res)
    assert len(calls) == 1  # the second ask is answered from the memo
    _same_rows(first, fresh)
    _same_rows(again, fresh)
    # some contacts carry a fretting energy on the MS9E: the rows are not trivially empty
    assert any(r["fretting_energy_per_cycle_j"] for r in fresh)
    # a caller that changes its rows does not change the next caller's
    again[0]["slip_share"] = -1.0
    _same_rows(fr.contact_fretting(res), fresh)
    assert len(calls) == 1


def test_fretting_rows_follow_a_changed_input(ms9e_results):
    res = replace(ms9e_results)
    before = fr.contact_fretting(res)
    # another friction force series (the cycle amplitudes change): computed again
    co = res.contacts.copy()
    from combviz.engine import kernel as K

    co[..., K.CO_FT:K.CO_FT + 3] *= 0.5  # another friction force (the Q* amplitudes)
    res.contacts = co
    after = fr.contact_fretting(res)
    _same_rows(after, fr._contact_fretting(res))
    e0 = [r["fretting_energy_per_cycle_j"] for r in before]
    e1 = [r["fretting_energy_per_cycle_j"] for r in after]
    assert e0 != e1
    # the window's sums replaced: the slip shares follow
    acc = res.acc.copy()
    acc[:, K.AC_SLIP] = acc[:, K.AC_N]  # every step sliding
    res.acc = acc
    assert all(r["slip_share"] == 1.0 for r in fr.contact_fretting(res)
               if not math.isnan(r["slip_share"]))


def test_the_wear_figures_and_summary_with_the_memo_equal_those_without(ms9e_results,
                                                                         monkeypatch):
    """summary.json's figures from a run analysed with the memo equal those computed with the
    memo turned off (every call computing afresh): the memo changes no figure."""
    from combviz import outputs

    def figures(res):
        w = outputs.wear_result(res)
        s = outputs.summary(res, session_name="t", design_file="d", wear=w)
        s.pop("timing", None)
        return json.dumps(s, sort_keys=True, default=str)

    with_memo = figures(replace(ms9e_results))
    monkeypatch.setattr(fr, "contact_fretting", lambda r: fr._contact_fretting(r))
    without = figures(replace(ms9e_results))
    assert with_memo == without


def test_trace_breakdown_names_each_phase_of_a_change(tmp_path, monkeypatch):
    from combviz import bench_workflows as bw
    from combviz.viewer import trace

    path = tmp_path / "t.jsonl"
    monkeypatch.setattr(trace, "_PATH", str(path))
    t = [100.0]

    def at(s, what, **kw):
        t[0] = 100.0 + s
        monkeypatch.setattr(trace.time, "time", lambda: t[0])
        trace.event(what, **kw)

    at(0.5, "key", key="k")
    at(0.6, "key", key="k")
    at(1.0, "queued", key="k")
    at(1.1, "restart", kind="change")
    at(1.6, "installed")
    at(1.7, "sim_built")
    at(2.2, "published", kind="provisional", version=3)
    at(2.3, "figures_sent", kind="provisional", version=3)
    at(3.0, "published", kind="steady", version=4)
    at(3.05, "figures_sent", kind="steady", version=4)
    ev = trace.read(path)
    assert [e["what"] for e in ev][:3] == ["key", "key", "queued"]
    page = {"armEpoch": 100.0, "provEpoch": 102.5, "steadyEpoch": 103.25}
    b = bw.breakdown(ev, page)
    assert b["first_keystroke"] == pytest.approx(0.5)
    assert b["last_keystroke"] == pytest.approx(0.1)
    assert b["queued"] == pytest.approx(0.4)
    assert b["restart"] == pytest.approx(0.1)
    assert b["installed"] == pytest.approx(0.5)
    assert b["sim_built"] == pytest.approx(0.1)
    assert b["provisional_published"] == pytest.approx(0.5)
    assert b["provisional_sent"] == pytest.approx(0.1)
    assert b["provisional_shown"] == pytest.approx(0.2)
    assert b["steady_published"] == pytest.approx(0.5)
    assert b["steady_sent"] == pytest.approx(0.05)
    assert b["steady_shown"] == pytest.approx(0.2)
    # the phases add up to the page's time to the steady figures
    total = sum(v for k, v in b.items() if k.endswith(("keystroke", "queued", "restart",
                                                          "installed", "built", "published",
                                                          "sent", "shown")))
    assert total == pytest.approx(3.25)
    assert np.isfinite(b["server_cpu_s"])


class FakeClock:
    def __init__(self):
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def test_the_scene_is_sent_at_its_own_capped_rate_fewer_while_a_change_computes():
    """The GUI loop ticks at its own rate (panels, figures); the 3D scene, whose every message
    makes a software-WebGL browser draw its canvas again, goes out at most SCENE_HZ a second and
    SCENE_BUSY_HZ while a changed design computes; a forced frame (a view change, paused
    stepping) always goes."""
    from combviz.viewer import app
    from combviz.viewer import pacing as pc

    clock = FakeClock()
    gate = pc.SceneGate(4.0, busy_hz=1.0, clock=clock)

    def frames(seconds, busy=False, tick_s=0.0625):  # 16 GUI ticks a second (exact in binary)
        n, end = 0, clock.t + seconds
        while clock.t < end - 1e-9:
            n += gate.due(busy=busy)
            clock.t += tick_s
        return n

    assert frames(10.0) == 40  # 4 scene frames a second
    assert frames(10.0, busy=True) == 10
    assert frames(10.0, tick_s=0.5) == 20  # a slower loop is not held back further
    assert gate.due(force=True) and gate.due(force=True)
    assert not gate.due()  # a forced frame counts as sent
    with pytest.raises(ValueError):
        pc.SceneGate(0.0)
    assert app.SCENE_BUSY_HZ < app.SCENE_HZ < app.GUI_HZ


def test_published_figures_wake_the_gui_loop(ms9e_results, tmp_path):
    """A figure is never held back by the GUI's frame cap: publishing sets Shared.wake."""
    from types import SimpleNamespace

    from combviz.design.load import load_session
    from combviz.viewer.simthread import SimThread

    ls = load_session(REPO / "sessions" / "ms9e_baseline.toml")
    st = SimThread(ls, sessions_dir=tmp_path / "s", record_dir=tmp_path / "r")
    st.base = SimpleNamespace(session=ls)
    assert not st.shared.wake.is_set()
    st._publish_figures(replace(ms9e_results), "steady", None)
    assert st.shared.wake.is_set()
    assert st.shared.figures.kind == "steady"


def test_provisional_figures_say_so_on_the_table_and_interval(ms9e_results, tmp_path):
    """Until the steady figures come, the table and the interval carry the provisional mark
    (and no wear heat map is drawn from them); the steady figures carry none."""
    from types import SimpleNamespace

    from combviz.outputs import summary, wear_result
    from combviz.viewer import app as A
    from combviz.viewer import results as rs
    from combviz.viewer.simthread import Figures

    res = replace(ms9e_results)
    wear = wear_result(res)
    summ = summary(res, session_name="t", design_file="d", wear=wear)
    viewer = A.ViewerApp.__new__(A.ViewerApp)  # only the panels _show_figures writes
    for h in ("h_table", "h_interval", "h_legend", "h_arrow_note"):
        setattr(viewer, h, SimpleNamespace(content=""))
    viewer.b_unpin = SimpleNamespace(visible=False)
    viewer.view = A.ViewState()
    viewer._extent = (np.zeros(3), np.ones(3))
    viewer._arrow_m_per_n = 1.0
    viewer._scale_bar = (0.0, "hidden")
    for kind in ("provisional", "steady"):
        fig = Figures(kind, summ, rs.group_rows(summ), wear, 0.3, 1.0)
        viewer._show_figures(fig, None, None, False)
        marked = "data-kind='provisional'" in viewer.h_table.content
        assert marked == (kind == "provisional")
        assert ("data-kind='provisional'" in viewer.h_interval.content) == marked
        assert rs.table_html(fig.rows, service_hours=summ["settings"].get("service_hours"),
                             system=viewer.view.units) in viewer.h_table.content


def test_a_change_while_a_change_computes_supersedes_it(tmp_path):
    """A second change queued while the first one's run goes aborts that run: the first value's
    run publishes no steady figures, and the steady figures that come are the second value's
    (its design, and its figures differ from the first change's provisional ones)."""
    import time

    from combviz.design.load import load_session
    from combviz.viewer import controls as ctl
    from combviz.viewer.simthread import SimThread

    from conftest import short_session

    # the built-in ms9e design with the session's overrides
    p = short_session(tmp_path, {"duration_s": 0.3, "ramp_s": 0.02, "steady_window_s": 0.05})
    st = SimThread(load_session(p), sessions_dir=tmp_path / "s", record_dir=tmp_path / "r")
    designs = []
    orig = st._new_sim
    st._new_sim = lambda d, s: (designs.append(d), orig(d, s))[1]
    st.start()
    try:
        f0 = st.wait_figures(timeout_s=300)
        assert f0 is not None, st.error
        key = "transition_piece.aft_mount.kz_n_per_m"
        c = next(c for c in st.base.controls if c.key == key)
        v0 = st.values[key]
        st.queue.put(ctl.command_for(c, 0.5 * v0))
        t_end = time.time() + 300
        while time.time() < t_end and not (len(designs) == 2 and st.shared.status.get("mode")
                                           == "settling" and st.shared.status.get("t_s", 0) > 0):
            time.sleep(0.005)
        assert len(designs) == 2  # the first change's run is going
        seen = []
        st.queue.put(ctl.command_for(c, 0.8 * v0))
        t_end = time.time() + 300
        f = None
        while time.time() < t_end:
            with st.shared.lock:
                g = st.shared.figures
            if g is not None and g.version > f0.version and (not seen or seen[-1] is not g):
                seen.append(g)
                if g.kind == "steady":
                    f = g
                    break
            time.sleep(0.005)
        assert f is not None, st.error
        assert len(designs) == 3  # one run per change: the second started afresh
        kz = [d.model_dump()["contacts"] for d in designs]
        assert kz[1] != kz[2]
        # every steady figure since the first change is the second value's: its run's
        assert [g.kind for g in seen].count("steady") == 1
        assert st.values[key] == pytest.approx(0.8 * v0)
        assert st.design is designs[2]
        assert st.error is None
    finally:
        st.stop()
