"""The browser app (viser): controls that queue commands, and a GUI thread that shows what the
simulation thread publishes.

Threads: viser's event loop and thread pool run the callbacks, which only validate a value and
put a command on the queue (or change a view setting: magnification, arrows, chart choice);
the simulation thread (:mod:`combviz.viewer.simthread`) runs all physics; the GUI thread here
copies the published state into the scene and panels about ten times a second.  Every element
is added through the server (not per client), so every connected browser shows the same state
and a browser that goes away takes nothing with it.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import viser
import viser.uplot

from combviz.viewer import controls as ctl
from combviz.viewer import pacing
from combviz.viewer import picking as pk
from combviz.viewer import results as rs
from combviz.viewer import scene as sc
from combviz.viewer import sessions as ss
from combviz.viewer import trace
from combviz.viewer import unitsys as us
from combviz.viewer.command_queue import Command
from combviz.viewer.simthread import DEFAULT_SPEED, SPEEDS, SimThread

GUI_HZ = 10.0  # scene poses and panels (software WebGL in a busy browser falls behind faster)
# while a changed design's run computes its figures the animation gives the solver the GIL:
# fewer frames, and a sleep after every frame however long it took (combviz.viewer.pacing)
GUI_BUSY_HZ = 4.0
GUI_MIN_SLEEP_S = 0.02
# the 3D scene's frames (poses, arrows): each makes the browser draw its canvas again, which in
# software WebGL is the page's largest cost (combviz.viewer.pacing.SceneGate); fewer while a
# changed design computes, so that the browser's and the solver's share of the 2 cores go to it
SCENE_HZ = 4.0
SCENE_BUSY_HZ = 1.0
# a number field is read once it has rested this long: the browser sends every keystroke, and
# "0.25 m" on the way to "0.25 mm" (or "1e" on the way to "1e2") is not a value to refuse
TYPING_PAUSE_S = 0.8
# and a text that is no value is refused (or a value's text rewritten in the field's unit) only
# after a longer rest: a person clearing a field before typing, or pausing mid-way, is not told
# off, and on a loaded machine keystrokes typed 60 ms apart reached the server 2 s apart
REFUSE_PAUSE_S = 3.0
CHART_HZ = 2.0
# the velocity chart of a group: per junction L(t)·V(t) / mean L, so its mean is the table's V
SPEED_TITLE = "rubbing velocity, load-weighted per junction (mm/s)"
SPEED_TITLE_OPEN = "rubbing velocity: open (never closes), no velocity"
LOAD_TITLE = "load (N)"


def chart_units(system: str) -> tuple[float, float, str, str]:
    """(load factor from N, velocity factor from mm/s, load title, velocity title) of the
    charts in a unit system: the charts follow the unit switch like every other figure."""
    if system == us.US:
        return (1.0 / us.N_PER_LBF, 1e-3 / us.M_PER_IN, "load (lbf)",
                SPEED_TITLE.replace("(mm/s)", "(in/s)"))
    return 1.0, 1.0, LOAD_TITLE, SPEED_TITLE
MAGNIFICATION_LOG10 = 3.0  # 1000x: microns show as millimetres
# a three-quarter view from the head end, above: the long, thin assembly in the portrait canvas
# between the panels spans 93 % of its width and 48 % of its height (a side view: 18 %)
CAMERA_DIRECTION = np.array([-0.72, -0.54, 0.45])
CAMERA_SETTLE_S = 0.5  # a browser's canvas size must hold this long before it is framed
FIT_MARGIN = 1.08  # the assembly's farthest point at 1 / FIT_MARGIN of the view's half-size
SCALE_BAR_FRACTION = 0.2  # the scale bar: a round length near this fraction of the assembly


@dataclass
class ViewState:
    """What only the picture depends on (set by callbacks, read by the GUI thread)."""

    magnification: float = 10 ** MAGNIFICATION_LOG10
    arrows: bool = True
    arrow_scale: float = 1.0  # times the stated scale (largest steady load at ARROW_FRACTION)
    heatmap: bool = True
    chart: str = ""
    units: str = us.SI
    guides: bool = True  # axes triad and scale bar
    dirty: bool = True


# ------------------------------------------------------------------ what browsers send
# A browser's websocket messages reach viser, which casts a GUI update to the type of the
# field's value (float("abc") raised) and runs the callbacks in its thread pool; a failure
# there printed a traceback on the server's terminal (issue 25).  Every handler viser
# registered is wrapped: a malformed message is refused with one line on stderr, the
# connection and the other browsers unaffected.

MAX_MESSAGE_TEXT = 10_000  # characters a text field's value may have (a session name, "2 mm")


def _refused(client_id, what: str, why: str) -> None:
    line = f"combviz serve: refused a message from browser {client_id}: {what}: {why}"
    sys.stderr.write((line if len(line) <= 300 else line[:297] + "...") + "\n")
    sys.stderr.flush()


def _short(v) -> str:
    r = repr(v)
    return r if len(r) <= 40 else r[:37] + "..."


def _finite_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def update_problem(current, value, options=None) -> str | None:
    """Why ``value`` cannot be a GUI field's new value (its present value ``current``, its
    choices ``options`` for a dropdown or a button group), or None: of the field's type,
    finite, a text at most MAX_MESSAGE_TEXT characters, one of the options."""
    if isinstance(value, str) and len(value) > MAX_MESSAGE_TEXT:
        return f"a text of {len(value):,} characters (at most {MAX_MESSAGE_TEXT:,})"
    if isinstance(current, bool):
        return None if isinstance(value, bool) else f"{_short(value)} is not true or false"
    if isinstance(current, int | float):
        return None if _finite_number(value) else f"{_short(value)} is not a finite number"
    if isinstance(current, tuple):
        if not isinstance(value, list | tuple) or len(value) != len(current):
            return f"{_short(value)} is not {len(current)} values"
        for c, v in zip(current, value, strict=True):
            p = update_problem(c, v)
            if p is not None:
                return p
        return None
    if isinstance(current, str) or current is None:
        if not isinstance(value, str):
            return f"{_short(value)} is not a text"
        if options is not None and value not in options:
            return f"{_short(value)} is not one of the choices"
        return None
    return None


def guard_messages(server) -> None:
    """Wrap the handlers viser registered for what browsers send: a GUI update is checked
    first (a known field, only its value, update_problem), and any exception from a handler
    or a callback becomes one line on stderr; so does an exception left on viser's event loop
    or logged by the websocket server (a frame that is not a viser message)."""
    import asyncio
    import inspect
    import logging

    from viser import _gui_api, _messages

    gui = server.gui
    ws = server._websock_server

    def check_update(client_id, msg) -> bool:
        handle = gui._gui_input_handle_from_uuid.get(getattr(msg, "uuid", None))
        if handle is None or handle._impl.removed:
            return True  # viser ignores an unknown or removed field: nothing to say
        updates = getattr(msg, "updates", None)
        props = getattr(handle._impl, "props", None)
        label = getattr(props, "label", None) or type(handle).__name__
        options = getattr(props, "options", None)
        options = tuple(options) if isinstance(options, list | tuple) else None
        if not isinstance(updates, dict) or set(updates) - {"value"}:
            keys = sorted(map(str, updates)) if isinstance(updates, dict) else _short(updates)
            _refused(client_id, f"field '{label}'", f"a browser sets only a value, not {keys}")
            return False
        if "value" not in updates:
            return True
        if getattr(handle._impl, "is_button", False) and options is None:
            ok = updates["value"] is True
            problem = None if ok else f"{_short(updates['value'])} is not a click"
        else:  # a button group's value is the option clicked
            current = handle._impl.value
            problem = update_problem(current if options is None else "", updates["value"],
                                     options)
        if problem is not None:
            _refused(client_id, f"field '{label}'", problem)
            return False
        return True

    def wrap(cls, cb):
        name = cls.__name__

        if inspect.iscoroutinefunction(cb):
            async def guarded(client_id, msg):
                if cls is _messages.GuiUpdateMessage and not check_update(client_id, msg):
                    return
                try:
                    await cb(client_id, msg)
                except Exception as exc:  # noqa: BLE001 - a browser's malformed message
                    _refused(client_id, name, f"{type(exc).__name__}: {exc}")
        else:
            def guarded(client_id, msg):
                try:
                    cb(client_id, msg)
                except Exception as exc:  # noqa: BLE001 - a browser's malformed message
                    _refused(client_id, name, f"{type(exc).__name__}: {exc}")
        return guarded

    for cls, cbs in list(ws._incoming_handlers.items()):
        ws._incoming_handlers[cls] = [wrap(cls, cb) for cb in cbs]

    def callback_errors(future) -> None:  # viser's print_threadpool_errors, in one line
        if future.cancelled():
            return
        exc = future.exception()
        if exc is not None:
            _refused("?", "a field's callback", f"{type(exc).__name__}: {exc}")

    if hasattr(_gui_api, "print_threadpool_errors"):
        _gui_api.print_threadpool_errors = callback_errors

    def loop_errors(loop, context) -> None:
        exc = context.get("exception")
        _refused("?", "the websocket server",
                 f"{type(exc).__name__}: {exc}" if exc else str(context.get("message")))

    loop = getattr(server, "_event_loop", None)
    if isinstance(loop, asyncio.AbstractEventLoop):
        loop.call_soon_threadsafe(loop.set_exception_handler, loop_errors)

    class OneLine(logging.Handler):
        def emit(self, record) -> None:
            exc = record.exc_info[1] if record.exc_info else None
            if record.levelno >= logging.ERROR:
                _refused("?", "the websocket server", f"{record.getMessage()}"
                         + (f" ({type(exc).__name__}: {exc})" if exc else ""))

    for name in ("websockets", "websockets.server", "websockets.asyncio.server"):
        lg = logging.getLogger(name)
        lg.handlers = [OneLine()]
        lg.propagate = False


class ViewerApp:
    def __init__(self, sim: SimThread, *, host: str = "127.0.0.1", port: int = 8080):
        self.sim = sim
        self.queue = sim.queue
        self.shared = sim.shared
        self.view = ViewState()
        self.server = viser.ViserServer(host=host, port=port, label="combviz", verbose=False)
        guard_messages(self.server)
        self.host = host
        self._stop = threading.Event()
        self._seen: dict[str, int] = {}
        self._inputs: dict[str, object] = {}  # control key -> GUI handle
        self._controls: dict[str, ctl.Control] = {}  # control key -> its Control
        self._shown: dict[str, ctl.Control] = {}  # control key -> as shown (the unit system)
        # values queued from the fields since the simulation thread last published its values
        # (a rebuild in other units shows them; published values replace them)
        self._accepted: dict[str, object] = {}
        # control key -> (client, text, time, queued) of a field being typed
        self._typed: dict[str, tuple] = {}
        self._typed_lock = threading.Lock()
        self._control_folders: list = []
        self._body_frames: dict[str, object] = {}
        self._part_handles: list = []
        self._heat_handles: list = []
        self._marker_handles: list = []
        self._arrows = None
        self._arrow_key: tuple = ()
        self._arrow_pts: np.ndarray | None = None  # the arrows last sent
        self._pose_diff = pacing.PoseDiff()  # body transforms last sent: only changes go out
        self._pacer = pacing.FramePacer(GUI_HZ, busy_hz=GUI_BUSY_HZ, min_sleep_s=GUI_MIN_SLEEP_S)
        self._scene_gate = pacing.SceneGate(SCENE_HZ, busy_hz=SCENE_BUSY_HZ)
        self._arrow_m_per_n = sc.arrow_scale_m_per_n(0.0, 1.0)
        self._guide_handles: list = []
        self._points = np.zeros((1, 3))  # the assembly's vertices at t = 0 (fit view)
        self._extent = (np.zeros(3), np.ones(3))  # its bounding box
        # clients whose camera was framed on the assembly: (canvas aspect, camera position)
        self._fitted: dict[int, tuple[float, np.ndarray]] = {}
        self._camera_seen: dict[int, tuple[float, float]] = {}  # first report (time, aspect)
        self._label_dirty = False
        self._fit_requests: list = []  # clients asking for a fit (the button)
        self._scale_bar = (0.0, "hidden")  # (length m, label) of the scale bar shown
        self._pick: pk.Pick | None = None
        self._pick_dirty = False
        self._units_changed = False
        self._last_chart = 0.0
        self._chart_picks: dict[str, tuple[str, str]] = {}
        self._control_notes: dict[str, object] = {}  # control key -> its "no effect" note
        self._gap_contacts: dict[str, list[str]] = {}  # gap control key -> contacts it governs
        self._notices_seen = 0
        self._build_gui()
        self._thread = threading.Thread(target=self._loop, name="combviz-gui", daemon=True)

    # ------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host if self.host not in ("0.0.0.0", "::", "") else "127.0.0.1"
        return f"http://{host}:{self.port}/"

    def start(self) -> ViewerApp:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self.server.stop()

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(show_share_button=False, control_width="large", show_logo=False,
                            brand_color=(196, 128, 60))
        self.server.scene.set_up_direction("+z")
        self.server.scene.add_light_hemisphere("/light", intensity=1.2)
        # ---- results panel (left): status, interval, table, legend, charts
        panel = gui.add_panel()
        with panel.add_tab("Results"):
            self.h_status = gui.add_html("<div id='combviz-status'>starting…</div>")
            self.h_progress = gui.add_progress_bar(0.0, animated=True)
            self.h_run = gui.add_html("<div id='combviz-progress' data-state='waiting'></div>")
            self.h_interval = gui.add_html("<div id='combviz-interval'></div>")
            self.h_table = gui.add_html(rs.table_html([]))
            b_pin = gui.add_button("Pin as baseline", icon=viser.Icon.PIN,
                                   hint="show every figure's change against these in %")
            b_unpin = gui.add_button("Clear baseline", icon=viser.Icon.PINNED_OFF, visible=False)
            b_csv = gui.add_button("Download group table (CSV)", icon=viser.Icon.DOWNLOAD)
            self.h_legend = gui.add_html("")
            self.h_arrow_note = gui.add_html("")
            self.h_pick = gui.add_html("<div id='combviz-pick' style='font-size:11px;"
                                       "color:#777'>click a part in the 3D view to see its "
                                       "figures</div>")
            self.h_chart_pick = gui.add_dropdown("chart of", ("(waiting)",))
            self.h_load_chart = self._chart(LOAD_TITLE, "#c0392b")
            self.h_speed_chart = self._chart(SPEED_TITLE, "#2471a3")
            self.h_chart_mean = gui.add_html("<div id='combviz-chart-mean'></div>")
            self.h_message = gui.add_html("")
        self.b_unpin = b_unpin
        panel.dock_left()
        panel.set_width(470)
        gui.main_panel.dock_right()  # both docked: the 3D view is the space between them
        self.results_panel = panel
        b_pin.on_click(lambda ev: self.queue.put(Command("pin", value=True)))
        b_unpin.on_click(lambda ev: self.queue.put(Command("pin", value=False)))
        b_csv.on_click(self._download_csv)

        @self.h_chart_pick.on_update
        def _(ev) -> None:
            self.view.chart = self.h_chart_pick.value
            self._last_chart = 0.0
            self._seen.pop("history", None)  # redraw now, also while paused (no new frames)

        # ---- main panel (right): simulation, view, design controls, session
        with gui.add_folder("Simulation"):
            row = gui.add_button_group("run", ("play", "pause", "step", "reset"))
            self.h_speed = gui.add_dropdown("speed", tuple(SPEEDS), initial_value=DEFAULT_SPEED,
                                            hint="pace of the picture after the figures are in")
            self.h_mag = gui.add_slider("magnification (log10)", 0.0, 4.0, 0.1,
                                        MAGNIFICATION_LOG10,
                                        marks=((0, "1×"), (1, "10×"), (2, "100×"), (3, "1k×"),
                                               (4, "10k×")),
                                        hint="the motion is magnified, not the parts")
            self.h_arrows = gui.add_checkbox("contact forces", True)
            self.h_arrow_scale = gui.add_slider(
                "force arrow scale", 0.1, 10.0, 0.1, 1.0,
                hint="times the stated scale: the largest steady load drawn at "
                     f"{100 * sc.ARROW_FRACTION:.0f} % of the assembly's size")
            self.h_heat = gui.add_checkbox("wear heat map", True)
        with gui.add_folder("View"):
            self.h_units = gui.add_dropdown("units", us.SYSTEMS, initial_value=us.SI,
                                            hint="every input and figure in SI or US "
                                                 "customary units")
            b_fit = gui.add_button("Fit view", icon=viser.Icon.ARROWS_MAXIMIZE,
                                   hint="frame the whole assembly")
            self.h_guides = gui.add_checkbox("axes and scale bar", True)
        b_fit.on_click(self._on_fit)
        self.h_units.on_update(self._on_units)
        self.h_guides.on_update(self._on_view)
        row.on_click(lambda ev: self._run_button(ev.target.value))
        self.h_speed.on_update(self._on_speed)
        self.h_mag.on_update(self._on_view)
        self.h_arrows.on_update(self._on_view)
        self.h_arrow_scale.on_update(self._on_view)
        self.h_heat.on_update(self._on_view)
        from combviz.viewer.modes import ModesPanel

        self.modes = ModesPanel(self)  # the "Modes" folder: combviz modes, animated
        with gui.add_folder("Design"):
            presets = tuple(self.sim.presets) or ("(loaded session)",)
            self.h_preset = gui.add_dropdown("design preset", presets)
            self.h_preset.on_update(self._on_preset)
        self._design_anchor = gui.add_html("")  # the control folders follow
        with gui.add_folder("Session", expand_by_default=False):
            self.h_name = gui.add_text("session name", "my_design")
            self.h_overwrite = gui.add_checkbox("overwrite", False)
            b_save = gui.add_button("Save session", icon=viser.Icon.DEVICE_FLOPPY)
            self.h_load_pick = gui.add_dropdown("session", ("(none)",))
            b_load = gui.add_button("Load session", icon=viser.Icon.FOLDER_OPEN)
            self.h_record = gui.add_checkbox("record to .rrd", False,
                                             hint="rerun recording of the running simulation")
        b_save.on_click(self._on_save)
        b_load.on_click(self._on_load)
        self.h_record.on_update(self._on_record)

    def _chart(self, title: str, color: str):
        gui = self.server.gui
        x = np.array([-1.0, 0.0])
        return gui.add_uplot(
            (x, np.zeros(2)),
            (viser.uplot.Series(label="ms before now"),
             viser.uplot.Series(label=title, stroke=color, width=1.5)),
            title=title, scales={"x": viser.uplot.Scale(time=False, auto=True)},
            axes=(viser.uplot.Axis(label="ms before now (last 8 cycles)"), viser.uplot.Axis()),
            legend=viser.uplot.Legend(show=False), aspect=2.2)

    def _build_controls(self, controls: list[ctl.Control], values: dict) -> None:
        gui = self.server.gui
        for f in self._control_folders:
            f.remove()
        self._control_folders = []
        self._inputs = {}
        self._controls = {}
        self._shown = {}
        system = self.view.units
        self._control_notes = {}
        base = getattr(self.sim, "base", None)
        try:  # which contacts each gap control governs, from the design
            self._gap_contacts = ctl.gap_contacts(controls, getattr(base, "spec", None))
        except Exception:
            traceback.print_exc()
            self._gap_contacts = {}
        by_folder: dict[str, list] = {}
        for c in controls:
            by_folder.setdefault(c.folder, []).append(c)
        order = self._design_anchor.order
        for k, folder in enumerate([f for f in ctl.FOLDERS if f in by_folder]):
            h = gui.add_folder(folder, order=order + 0.001 * (k + 1),
                               expand_by_default=folder in ("Liner stops", "Misalignment"))
            self._control_folders.append(h)
            with h:
                for c in by_folder[folder]:
                    v = values.get(c.key)
                    shown = us.control_in(c, system)  # its label, unit and range as shown
                    if c.kind == "choice":
                        inp = gui.add_dropdown(c.label, c.options, initial_value=v,
                                               hint=c.hint or None)
                    elif c.kind == "int":
                        inp = gui.add_slider(c.label, int(c.min), int(c.max), 1, int(v),
                                             hint=c.hint or None)
                    else:
                        # a text field, parsed here: a browser number input strips what it
                        # cannot read ("1e309" arrives as 1309, "0x10" as 10), so the server
                        # could not tell a typed value from a mangled one
                        rng = f"{shown.min:.4g} to {shown.max:.4g} {shown.unit}".strip()
                        inp = gui.add_text(shown.label, us.display_text(c, shown, v),
                                           hint=(f"{c.hint}; " if c.hint else "") + rng)
                    inp.on_update(self._on_control(c))
                    self._inputs[c.key] = inp
                    self._controls[c.key] = c
                    self._shown[c.key] = shown
                    if c.key in self._gap_contacts:  # shown after a run when its gap stays open
                        self._control_notes[c.key] = gui.add_html("", visible=False)

    # ------------------------------------------------------------------ callbacks (no physics)
    def _on_control(self, control: ctl.Control):
        def cb(ev) -> None:
            if ev.client is None:  # set from Python (a sync), not by a user
                return
            handle = self._inputs.get(control.key)
            if handle is None:
                return
            if control.kind != "number":  # a slider or a dropdown: a value, at once
                self._take(control, handle, ev.client, handle.value)
                return
            with self._typed_lock:  # read when the field rests (_commit_typed)
                self._typed[control.key] = (ev.client, handle.value, time.monotonic(), False)
            trace.event("key", key=control.key, text=str(handle.value))
        return cb

    def _command(self, control: ctl.Control, value):
        """The command for a value as typed or chosen; raises ControlError.  A number field
        reads in the unit it shows (the unit system's), the command carries the SI value."""
        as_shown = self._shown.get(control.key, control)
        if control.kind == "number":
            return ctl.command_for(control, us.parse_typed(control, as_shown, value))
        return ctl.command_for(control, ctl.parse_typed(control, value))

    def _refuse(self, control: ctl.Control, handle, client, exc: Exception) -> None:
        """Say why a value was refused and show the last good value again."""
        as_shown = self._shown.get(control.key, control)
        with self.shared.lock:
            good = self.shared.values.get(control.key)
        text = None if good is None else us.display_text(control, as_shown, good)
        shown = "" if good is None else f"; restored {text}"
        self._notify(client, "Value not accepted", f"{exc}{shown}", error=True)
        if good is not None:
            handle.value = text

    def _queue(self, control: ctl.Control, cmd: Command) -> None:
        self.queue.put(cmd)
        trace.event("queued", key=control.key)
        self._accepted[control.key] = cmd.value[1]

    def _take(self, control: ctl.Control, handle, client, value) -> None:
        """A slider or dropdown: its value, at once (or refused with a toast)."""
        try:
            cmd = self._command(control, value)
        except ctl.ControlError as exc:
            self._refuse(control, handle, client, exc)
            return
        self._queue(control, cmd)

    def _commit_typed(self) -> None:
        """Read every number field that has rested TYPING_PAUSE_S since its last keystroke: a
        value is queued then; the field's text is rewritten (the value in its unit: "0.2 mm"
        reads 200 µm) or the text refused only once it has rested REFUSE_PAUSE_S.  The server
        never writes into a field sooner: on a loaded machine keystrokes reach it in bursts,
        and a field rewritten between two of them ("0." shown as "0") garbles what follows."""
        now = time.monotonic()
        with self._typed_lock:
            due = [(k, v) for k, v in self._typed.items() if now - v[2] >= TYPING_PAUSE_S]
        for k, (client, text, t, queued) in due:
            c, h = self._controls.get(k), self._inputs.get(k)
            rest_s = now - t
            settled = rest_s >= REFUSE_PAUSE_S
            done = False
            if c is None or h is None or h.value != text:  # rebuilt or changed since: not ours
                done = True
            else:
                try:
                    cmd = self._command(c, text)
                except ctl.ControlError as exc:
                    if settled:
                        self._refuse(c, h, client, exc)
                        done = True
                else:
                    if not queued:
                        self._queue(c, cmd)
                        queued = True
                    if settled:
                        shown = us.display_text(c, self._shown.get(k, c), cmd.value[1])
                        if h.value != shown:
                            h.value = shown
                        done = True
            with self._typed_lock:
                if self._typed.get(k, (None, None, None, None))[2] == t:  # no keystroke since
                    if done:
                        del self._typed[k]
                    else:
                        self._typed[k] = (client, text, t, queued)

    def _run_button(self, which: str) -> None:
        self.queue.put(Command(which, value=1 if which == "step" else None))

    def _on_speed(self, ev) -> None:
        if ev.client is not None:
            self.queue.put(Command("speed", value=self.h_speed.value))

    def _on_view(self, ev) -> None:
        v = self.view
        v.magnification = 10 ** min(4.0, max(0.0, float(self.h_mag.value)))
        v.arrows = bool(self.h_arrows.value)
        v.arrow_scale = min(10.0, max(0.1, float(self.h_arrow_scale.value)))
        v.heatmap = bool(self.h_heat.value)
        v.guides = bool(self.h_guides.value)
        v.dirty = True

    def _on_units(self, ev) -> None:
        system = self.h_units.value
        if system not in us.SYSTEMS or system == self.view.units:
            return
        self.view.units = system
        self._units_changed = True  # the GUI thread rebuilds the fields in the new units
        self._last_chart = 0.0  # and redraws the charts in them
        self.view.dirty = True

    def _on_fit(self, ev) -> None:
        self._fit_requests.append(ev.client)

    def _on_pick(self, part: sc.Part):
        def cb(ev) -> None:
            with self.shared.lock:
                layout = self.shared.layout
            names = layout.contact_names if layout is not None else ()
            self._pick = pk.pick_for_part(part.name, part.body, names)
            self._pick_dirty = True
        return cb

    def _on_preset(self, ev) -> None:
        if ev.client is not None:
            self.queue.put(Command("preset", value=self.h_preset.value))

    def _on_save(self, ev) -> None:
        try:
            name = ss.check_name(self.h_name.value)
        except Exception as exc:
            self._notify(ev.client, "Not saved", str(exc), error=True)
            return
        self.queue.put(Command("save_session", value=(name, bool(self.h_overwrite.value))))

    def _on_load(self, ev) -> None:
        name = self.h_load_pick.value
        if name and name != "(none)":
            self.queue.put(Command("load_session", value=name))

    def _on_record(self, ev) -> None:
        if ev.client is not None:
            self.queue.put(Command("record", value=bool(self.h_record.value)))

    def _download_csv(self, ev) -> None:
        with self.shared.lock:
            fig, base = self.shared.figures, self.shared.baseline
        if fig is None:
            return
        iv = rs.interval(fig.summary)
        text = rs.table_csv(fig.rows, baseline=base.rows if base else None,
                            interval_h=iv["hours"], set_by=iv["junction"])
        try:
            ev.client.send_file_download("combviz_groups.csv", text.encode("utf-8"),
                                         save_immediately=True)
        except Exception:  # the browser went away: nothing to do
            pass

    def _notify(self, client, title: str, body: str, *, error: bool = False) -> None:
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            try:
                c.add_notification(title, body, auto_close_seconds=8.0 if not error else 15.0,
                                   color="red" if error else "blue")
            except Exception:
                pass

    # ------------------------------------------------------------------ the GUI thread
    def _loop(self) -> None:
        while not self._stop.is_set():
            t0 = self._pacer.clock()
            self.shared.wake.clear()  # figures published from here on wake the next wait
            try:
                self._commit_typed()
                self._update()
            except Exception:
                traceback.print_exc()
            busy = (self.shared.status or {}).get("mode") in ("settling", "analysing")
            # new figures wake the loop at once (after the pacer's minimum sleep): a figure is
            # never held back by the frame cap
            wait = self._pacer.wait_s(t0, busy=busy)
            self._stop.wait(min(wait, self._pacer.min_sleep_s))
            if self._stop.is_set():
                break
            self.shared.wake.wait(max(0.0, wait - self._pacer.min_sleep_s))

    def _changed(self, what: str, version: int) -> bool:
        if self._seen.get(what) != version:
            self._seen[what] = version
            return True
        return False

    def _update(self) -> None:
        sh = self.shared
        with sh.lock:
            snap = {
                "controls": sh.controls, "values": dict(sh.values), "values_v": sh.values_version,
                "layout": sh.layout, "parts": sh.parts, "parts_v": sh.parts_version,
                "frame": sh.frame, "frame_v": sh.frame_version, "history": sh.history,
                "figures": sh.figures, "figures_v": sh.figures_version,
                "baseline": sh.baseline, "baseline_v": sh.baseline_version,
                "status": dict(sh.status), "notices": list(sh.notices),
                "n_notices": sh.notice_count,
                "sessions": list(sh.sessions), "sessions_v": sh.sessions_version,
                "base_label": sh.base_label, "recording": sh.recording, "paused": sh.paused,
                "bodies": sh.bodies,
            }
        view_dirty = self.view.dirty
        self.view.dirty = False
        sent_figures = False
        t_frame = time.thread_time()
        with self.server.atomic():
            keys = tuple(c.key for c in snap["controls"])
            units_changed, self._units_changed = self._units_changed, False
            values_changed = self._changed("values", snap["values_v"])
            if values_changed:
                self._accepted = {}  # the simulation thread's values are the truth again
            if self._changed("controls", hash(keys)) or units_changed:
                self._build_controls(snap["controls"], {**snap["values"], **self._accepted})
                values_changed = False  # the fields were built with them
                self._chart_options(snap["layout"])
            if values_changed:
                for k, v in snap["values"].items():
                    h, c = self._inputs.get(k), self._controls.get(k)
                    if k in self._typed:  # being typed: not overwritten under the cursor
                        continue
                    if h is None or c is None:
                        continue
                    text = us.display_text(c, self._shown.get(k, c), v)
                    if h.value != text:
                        h.value = text
            if self._changed("sessions", snap["sessions_v"]):
                opts = tuple(snap["sessions"]) or ("(none)",)
                self.h_load_pick.options = opts
            if snap["base_label"] and snap["base_label"] in self.h_preset.options \
                    and self.h_preset.value != snap["base_label"]:
                self.h_preset.value = snap["base_label"]
            if snap["layout"] is not None and self._changed("parts", snap["parts_v"]):
                self._build_scene(snap["layout"], snap["parts"])
                self._chart_options(snap["layout"])
                view_dirty = True
            if snap["layout"] is not None and (view_dirty or units_changed):
                self._show_guides()
            self._fit_cameras()
            if self._label_dirty:  # a camera was framed: place the labels for that view
                self._label_dirty = False
                self.view.dirty = True
            fig_changed = self._changed("figures", snap["figures_v"])
            base_changed = self._changed("baseline", snap["baseline_v"])
            if (fig_changed or base_changed or view_dirty) and snap["figures"] is not None:
                self._show_figures(snap["figures"], snap["baseline"], snap["layout"],
                                   fig_changed or view_dirty)
                sent_figures = fig_changed
            if snap["figures"] is not None and (fig_changed or self._changed(
                    "notes", id(self._control_notes))):
                self._show_control_notes(snap["figures"])
            frame = self.modes.frame(snap["frame"])  # a mode shape while it is animated
            busy = snap["status"].get("mode") in ("settling", "analysing")
            if snap["layout"] is not None and frame is not None and (
                    self._seen.get("frame") != snap["frame_v"] or view_dirty
                    or self.modes.animating) and self._scene_gate.due(
                        busy=busy, force=view_dirty or snap["paused"] or self.modes.animating):
                self._seen["frame"] = snap["frame_v"]
                self._show_frame(snap["layout"], frame)
            self._show_status(snap)
            if self._pick_dirty or ((fig_changed or units_changed) and self._pick is not None):
                self._pick_dirty = False
                self._show_pick(snap)
            now = time.perf_counter()
            if snap["history"] is not None and now - self._last_chart >= 1.0 / CHART_HZ \
                    and self._changed("history", snap["frame_v"]):
                self._last_chart = now
                self._show_charts(snap["layout"], snap["history"])
            if snap["n_notices"] != self._notices_seen:
                new = snap["n_notices"] - self._notices_seen
                self._notices_seen = snap["n_notices"]
                for level, text in snap["notices"][-min(new, 5):]:
                    self._notify(None, "combviz" if level != "error" else "combviz: problem", text,
                                 error=level == "error")
                level, text = snap["notices"][-1]
                color = "#c0392b" if level == "error" else "#555"
                self.h_message.content = (f"<div id='combviz-message' style='font-size:11px;"
                                          f"color:{color}'>{_esc(text)}</div>")
            rec = snap["recording"]
            if self._changed("recording", hash(rec)) and self.h_record.value != bool(rec):
                self.h_record.value = bool(rec)  # a recording started, stopped or failed
        if sent_figures:
            trace.event("figures_sent", kind=snap["figures"].kind,
                        version=snap["figures"].version, gui_cpu_s=time.thread_time() - t_frame)

    # ------------------------------------------------------------------ scene
    def _build_scene(self, layout: sc.Layout, parts: list[sc.Part]) -> None:
        scene = self.server.scene
        for h in [*self._part_handles, *self._heat_handles, *self._marker_handles,
                  *self._body_frames.values()]:
            try:
                h.remove()
            except Exception:
                pass
        self._part_handles, self._heat_handles, self._marker_handles = [], [], []
        self._body_frames = {}
        self._pose_diff.forget()  # new nodes: every transform is sent again
        for name in ("ground", *layout.body_names):
            s = layout.slot(name)
            self._body_frames[name] = scene.add_frame(f"/assembly/{name}", show_axes=False,
                                                      position=tuple(layout.com0_m[s]))
        for p in parts:
            h = scene.add_mesh_simple(
                f"/assembly/{p.body}/{p.name}", p.vertices.astype(np.float32), p.faces,
                color=p.color, opacity=p.opacity if p.opacity < 1 else None, side="double",
                flat_shading=p.name.startswith(("stop", "finger")), cast_shadow=False,
                receive_shadow=False)
            h.on_click(self._on_pick(p))  # a click shows the part's contacts or its body
            self._part_handles.append(h)
        pts = sc.scene_points(parts, layout)
        self._extent = (pts.min(0), pts.max(0))
        # the view frames the guides under the assembly too
        lo, hi = self._extent
        segs = sc.scale_bar(lo, hi, us.nice_length_m(float(np.linalg.norm(hi - lo)),
                                                     fraction=SCALE_BAR_FRACTION))
        corner, arm = _triad_at(segs, lo, hi)
        self._points = np.concatenate([pts, segs.reshape(-1, 3), corner + arm * np.eye(3),
                                       corner[None]])
        cam = self.server.initial_camera  # for browsers that connect later
        pos, look = sc.fit_camera(self._points, direction=CAMERA_DIRECTION, fov_y_rad=cam.fov,
                                  aspect=16 / 9, margin=FIT_MARGIN)
        cam.look_at, cam.position, cam.up = tuple(look), tuple(pos), (0.0, 0.0, 1.0)
        self._fitted = {}  # a new assembly: every browser's camera is framed on it again

    def _fit_cameras(self) -> None:
        """Frame the assembly in each browser once its camera has reported (its field of view
        and canvas aspect are known then), and again for a Fit view click."""
        if len(self._points) < 2:
            return
        requests, self._fit_requests = self._fit_requests, []
        asked = {c.client_id for c in requests if c is not None}
        now = time.monotonic()
        for cid, client in list(self.server.get_clients().items()):
            cam = client.camera
            try:
                if cam.update_timestamp == 0.0:
                    continue  # not reported yet
                fov, aspect = float(cam.fov), float(cam.aspect)
                done = self._fitted.get(cid)
                if cid not in asked:
                    if done is None:
                        # a browser lays its panels out after its first report: framed once
                        # its canvas has kept its size for a moment
                        first = self._camera_seen.setdefault(cid, (now, aspect))
                        if abs(first[1] - aspect) > 1e-3:
                            self._camera_seen[cid] = (now, aspect)
                            continue
                        if now - first[0] < CAMERA_SETTLE_S:
                            continue
                    elif abs(done[0] - aspect) < 1e-3 or not np.allclose(
                            cam.position, done[1], atol=1e-6):
                        continue  # framed at this size, or the user has moved the camera
                pos, look = sc.fit_camera(self._points, direction=CAMERA_DIRECTION,
                                          fov_y_rad=fov, aspect=aspect, margin=FIT_MARGIN)
                with client.atomic():  # position first: setting it moves look_at along
                    cam.up_direction = (0.0, 0.0, 1.0)
                    cam.position = tuple(pos)
                    cam.look_at = tuple(look)
            except Exception:  # the browser went away
                continue
            self._fitted[cid] = (aspect, np.array(pos))
            self._label_dirty = True  # the interval label's anchor follows the view

    def _camera_view(self) -> tuple:
        """(position, look_at, fov, aspect) of the first browser's camera (else the initial)."""
        for client in list(self.server.get_clients().values()):
            cam = client.camera
            try:
                if cam.update_timestamp != 0.0:
                    return (np.array(cam.position), np.array(cam.look_at), float(cam.fov),
                            float(cam.aspect))
            except Exception:
                continue
        cam = self.server.initial_camera
        return np.array(cam.position), np.array(cam.look_at), float(cam.fov), 16 / 9

    def _show_guides(self) -> None:
        """The axes triad at the assembly's low corner and a scale bar under it, labelled in
        the unit system."""
        for h in self._guide_handles:
            h.remove()
        self._guide_handles = []
        self._scale_bar = (0.0, "hidden")
        if not self.view.guides:
            return
        scene = self.server.scene
        lo, hi = self._extent
        size = float(np.linalg.norm(hi - lo))
        length = us.nice_length_m(size, fraction=SCALE_BAR_FRACTION, system=self.view.units)
        segs = sc.scale_bar(lo, hi, length)
        corner, arm = _triad_at(segs, lo, hi)
        self._guide_handles.append(scene.add_frame(
            "/guides/axes", show_axes=True, axes_length=arm, axes_radius=0.03 * arm,
            origin_radius=0.06 * arm, position=tuple(corner)))
        # the arms read x red, y green, z blue (stated under the legend): no text labels, each
        # of which the browser lays out again at every frame
        self._guide_handles.append(scene.add_line_segments(
            "/guides/scale_bar", segs.astype(np.float32), (40, 40, 40), thickness=4.0,
            thickness_units="screen"))
        other = us.US if self.view.units == us.SI else us.SI
        text = f"{us.length(length, self.view.units)} ({us.length(length, other)})"
        self._guide_handles.append(scene.add_label(
            "/guides/scale_bar_label", text,
            position=tuple(segs[0].mean(0) - [0.0, 0.0, 0.02 * size]),
            anchor="top-center"))
        self._scale_bar = (length, text)

    def _show_frame(self, layout: sc.Layout, frame) -> None:
        t, bodies, contacts = frame
        pos, wxyz, rots = sc.magnified_poses(layout, bodies, self.view.magnification)
        pacing.send_poses(self._body_frames, layout, pos, wxyz, self._pose_diff)  # moved only
        scene = self.server.scene
        if self.view.arrows:
            scale = self._arrow_m_per_n * self.view.arrow_scale
            pts, idx = sc.contact_arrows(layout, contacts, pos, rots, scale_m_per_n=scale)
            key = (tuple(idx.tolist()), scale)
            if self._arrows is not None and key == self._arrow_key:
                pts32 = pts.astype(np.float32)
                if self._arrow_pts is None or not np.array_equal(pts32, self._arrow_pts):
                    self._arrows.points = pts32  # same arrows: move them (when they moved)
                    self._arrow_pts = pts32
            elif len(idx):
                if self._arrows is not None:
                    self._arrows.remove()
                cols = np.array([_group_color(layout.contact_groups[i]) for i in idx], np.uint8)
                # thickness from the assembly's size, so an arrow reads at any zoom that frames it
                size = float(np.linalg.norm(self._extent[1] - self._extent[0]))
                self._arrows = scene.add_arrows("/forces", pts.astype(np.float32), cols,
                                                shaft_radius=0.003 * size,
                                                head_radius=0.008 * size,
                                                head_length=0.016 * size)
                self._arrow_key = key
                self._arrow_pts = pts.astype(np.float32)
            elif self._arrows is not None:  # no contact loaded (a mode shape): no arrows
                self._arrows.remove()
                self._arrows = None
                self._arrow_key = ()
        elif self._arrows is not None:
            self._arrows.remove()
            self._arrows = None

    def _show_figures(self, fig, baseline, layout, scene_too: bool) -> None:
        summ = fig.summary
        sh = summ.get("settings", {}).get("service_hours")
        base_rows = baseline.rows if baseline is not None else None
        system = self.view.units
        # provisional figures say so on the table and the interval themselves (not only in
        # the status line), until the steady ones replace them
        kind = ("<div class='combviz-figures-kind' data-kind='provisional' style='font-size:11px;"
                "color:#b9770e'>⏳ <b>provisional</b> figures (the run is settling): the steady "
                "figures replace them</div>") if fig.kind == "provisional" else ""
        self.h_table.content = kind + rs.table_html(fig.rows, baseline=base_rows,
                                                    service_hours=sh, system=system)
        self.h_interval.content = kind + rs.interval_html(
            summ, baseline=baseline.summary if baseline else None, system=system)
        self.b_unpin.visible = baseline is not None
        self._set_arrow_scale(summ)
        if not scene_too or layout is None:
            return
        scene = self.server.scene
        for h in [*self._heat_handles, *self._marker_handles]:
            h.remove()
        self._heat_handles, self._marker_handles = [], []
        if fig.kind == "provisional" and self.view.heatmap:
            # a provisional map is not drawn: the point clouds are the largest scene messages
            # of a change, and the steady figures' map follows within the run
            self.h_legend.content = ("<div id='combviz-legend' data-kind='provisional' "
                                     "style='font-size:11px;color:#777'>wear heat map: with the "
                                     "steady figures</div>")
        elif fig.wear is not None and fig.wear.maps and self.view.heatmap:
            per_body, vmax = sc.heatmap(fig.wear.maps)
            for body, (pts, cols) in per_body.items():
                if body not in self._body_frames:
                    continue
                c0 = layout.com0_m[layout.slot(body)]
                self._heat_handles.append(scene.add_point_cloud(
                    f"/assembly/{body}/wear", (pts - c0).astype(np.float32), cols,
                    point_size=0.0022, point_shape="circle", precision="float32"))
            hours = f"{sh:,.0f} h" if sh else "the service hours"
            top, unit = us.depth_mm(1e3 * vmax, system)
            self.h_legend.content = sc.legend_html(top, title=f"wear depth at {hours}",
                                                   unit=unit)
        else:
            self.h_legend.content = ""
        mk = sc.junction_marker(summ)
        if mk is not None and mk[0] in self._body_frames:
            body, p = mk
            c0 = layout.com0_m[layout.slot(body)]
            iv = rs.interval(summ)
            self._marker_handles.append(scene.add_icosphere(
                f"/assembly/{body}/interval_marker", radius=0.012, color=(230, 30, 30),
                position=tuple(p - c0), cast_shadow=False))
            # anchored so that its text runs towards the view's middle: never under a panel
            above = p + np.array([0.0, 0.0, 0.03])
            cam_pos, cam_look, fov, aspect = self._camera_view()
            anchor = sc.label_anchor(above, position=cam_pos, look_at=cam_look, fov_y_rad=fov,
                                     aspect=aspect)
            self._marker_handles.append(scene.add_label(
                f"/assembly/{body}/interval_label",
                f"sets the interval: {iv['junction']} ({iv['hours']:,.0f} h)",
                position=tuple(above - c0), anchor=anchor))

    def _set_arrow_scale(self, summ: dict) -> None:
        """Arrow length per newton: the largest steady load at ARROW_FRACTION of the
        assembly's size (times the slider), stated under the legend."""
        lo, hi = self._extent
        size = float(np.linalg.norm(hi - lo))
        name, load = sc.largest_steady_load(summ)
        new = sc.arrow_scale_m_per_n(load, size)
        if not math.isclose(new, self._arrow_m_per_n, rel_tol=1e-9):
            self._arrow_m_per_n = new
            self.view.dirty = True  # once: the arrows are redrawn at the new scale
        system = self.view.units
        m_per_n = self._arrow_m_per_n * self.view.arrow_scale
        ref = 10 ** math.floor(math.log10(max(load, 1.0)))  # a round force: 100 N, 1 kN ...
        ref_text = us.force(ref, system) if system == us.SI else \
            f"{ref:g} N ({us.force(ref, system)})"
        self.h_arrow_note.content = (
            f"<div id='combviz-arrows' style='font-size:11px;color:#555' "
            f"data-m-per-n='{m_per_n:.6g}' data-size-m='{size:.6g}' "
            f"data-max-n='{load:.6g}'>force arrows: {_esc(ref_text)} = "
            f"{_esc(us.length(ref * m_per_n, system))}; the largest steady load, "
            f"{_esc(us.force(load, system))} at {_esc(name or '–')}, is drawn "
            f"{_esc(us.length(load * m_per_n, system))} long = "
            f"{100 * load * m_per_n / size:.0f} % of the assembly's "
            f"{_esc(us.length(size, system))}; axes at the assembly's corner: x red (liner head "
            f"to TP exit), y green, z blue (up); scale bar {_esc(self._scale_bar[1])}</div>")

    def _show_progress(self, st: dict) -> None:
        """The run's progress under the status: fraction of its simulated duration, the wall
        time so far and the time left at that pace; when it is done, how long it took."""
        mode = st.get("mode", "starting")
        t, dur = st.get("t_s", 0.0) or 0.0, st.get("duration_s") or 0.0
        started, took = st.get("run_started_s"), st.get("run_wall_s")
        if mode in ("settling", "analysing") and started is not None:
            frac = min(1.0, max(0.0, t / dur)) if dur and mode == "settling" else 0.0
            el = time.perf_counter() - started
            if frac > 0.02:
                left = f"about {el * (1 - frac) / frac:.1f} s left (at most: a steady run stops early)"
            else:
                left = "estimating the time left"
            what = "wear analysis" if mode == "analysing" else (
                f"run {100 * frac:.0f} % (t = {t:.2f} of {dur:.2f} s simulated)")
            html = (f"<div id='combviz-progress' data-state='running' data-frac='{frac:.4f}' "
                    f"style='font-size:11px;color:#b9770e'>⏳ {what}, {el:.1f} s so far; "
                    f"{left}</div>")
        elif mode == "live" and took is not None:
            sim_s = st.get("run_simulated_s") or 0.0
            what = ("wear re-analysed" if st.get("run_kind") == "analysis"
                    else f"run finished: {sim_s:.2f} s simulated")
            html = (f"<div id='combviz-progress' data-state='done' data-frac='1' "
                    f"data-wall-s='{took:.3f}' style='font-size:11px;color:#1e8449'>✓ {what} "
                    f"in {took:.1f} s</div>")
        elif mode == "error":
            html = "<div id='combviz-progress' data-state='error' style='font-size:11px'></div>"
        else:
            html = "<div id='combviz-progress' data-state='waiting'></div>"
        if self.h_run.content != html:
            self.h_run.content = html

    def _show_pick(self, snap) -> None:
        pick, fig = self._pick, snap["figures"]
        if pick is None:
            return
        system = self.view.units
        summ = fig.summary if fig is not None else None
        if pick.kind == "contacts":
            self.h_pick.content = pk.contacts_html(pick, summ, system=system)
        else:
            self.h_pick.content = pk.body_html(pick, snap["bodies"], summ, system=system)

    def _show_status(self, snap) -> None:
        st, fig = snap["status"], snap["figures"]
        mode = st.get("mode", "starting")
        t = st.get("t_s", 0.0) or 0.0
        dur = st.get("duration_s") or 0.0
        parts = [f"<b>{_esc(snap['base_label'])}</b>"]
        self._show_progress(st)
        if mode == "settling":
            frac = min(1.0, t / dur) if dur else 0.0
            self.h_progress.value = 100.0 * frac
            self.h_progress.visible = True
            parts.append(f"<span style='color:#b9770e'>⏳ settling: run from rest, t = {t:.2f} / "
                         f"{dur:.2f} s (loads ramp on to {st.get('ramp_s', 0):.2f} s, steady "
                         f"window the last {st.get('window_s', 0):.2f} s)</span>")
        else:
            self.h_progress.visible = False
            if mode == "error":
                msg = _esc(st.get("message", ""))
                parts.append(f"<span style='color:#c0392b'>stopped: {msg}</span>")
            else:
                pace = "paused" if snap["paused"] else f"running at {self.h_speed.value}"
                parts.append(f"simulation {pace}, t = {t:.2f} s")
        if fig is not None:
            if fig.kind == "provisional":
                parts.append("<span id='combviz-kind' data-kind='provisional' "
                             f"style='color:#b9770e'>figures: <b>provisional</b>, "
                             f"{_esc(fig.note)}</span>")
            else:
                parts.append(rs.steady_html(fig.summary, fig.note))
            if fig.after_change_s is not None:
                what = "the start" if fig.cause == "start" else "the change"
                parts.append(f"<span id='combviz-latency' data-s='{fig.after_change_s:.3f}'>"
                             f"updated {fig.after_change_s:.1f} s after {what}</span>")
        if snap["recording"]:
            name = _esc(Path(snap["recording"]).name)
            parts.append(f"<span style='color:#c0392b'>● recording {name}</span>")
        html = "<div id='combviz-status' style='font-size:11px'>" + "<br>".join(parts) + "</div>"
        if self.h_status.content != html:
            self.h_status.content = html

    # ------------------------------------------------------------------ charts
    def _chart_options(self, layout) -> None:
        if layout is None:
            return
        self._chart_picks = chart_picks(layout)
        opts = tuple(self._chart_picks)
        if not opts:  # a design without contacts: nothing to chart
            return
        self.h_chart_pick.options = opts
        if self.view.chart not in opts:
            self.view.chart = opts[0]
        self.h_chart_pick.value = self.view.chart

    def _show_charts(self, layout, history) -> None:
        if layout is None:
            return
        data = chart_data(layout, history, self.view.chart or "")
        if data is None:
            return
        x, lv, sv = data
        is_open = not np.isfinite(sv).any()
        lf, vf, load_title, speed_title = chart_units(self.view.units)
        title = SPEED_TITLE_OPEN if is_open else speed_title
        if self.h_speed_chart.title != title:
            self.h_speed_chart.title = title
        if self.h_load_chart.title != load_title:
            self.h_load_chart.title = load_title
        self.h_load_chart.data = (x, lv * lf)
        self.h_speed_chart.data = (x, np.zeros_like(x) * np.nan if is_open else sv * vf)
        caption = chart_caption(self._chart_picks.get(self.view.chart or ""), x, lv, sv,
                                system=self.view.units)
        if self.h_chart_mean.content != caption:
            self.h_chart_mean.content = caption

    # ------------------------------------------------------------------ control hints
    def _show_control_notes(self, fig) -> None:
        """After a run's steady figures: "gap never closes at this design: no effect" under
        each control whose gap governs only contacts that stayed open (hidden otherwise)."""
        if not self._control_notes:
            return
        notes = ctl.no_effect_controls(self._gap_contacts, fig.summary) \
            if fig.kind == "steady" else {}
        for key, h in self._control_notes.items():
            text = notes.get(key)
            visible = text is not None
            if visible:
                html = (f"<div class='combviz-no-effect' data-control='{_esc(key)}' "
                        f"style='font-size:11px;color:#b9770e;margin:-4px 0 4px 8px'>"
                        f"⚠ {_esc(text)}</div>")
                if h.content != html:
                    h.content = html
            if h.visible != visible:
                h.visible = visible


def chart_caption(pick, x, load_n, v_mm_s, *, system: str = us.SI) -> str:
    """The charts' means over the samples shown (for a group: the table's L and V over those
    samples), in the unit system shown, with the SI values as data attributes."""
    kind, key = pick or ("", "")
    span_ms = float(x[-1] - x[0]) if len(x) > 1 else 0.0
    lm = float(np.mean(load_n)) if len(load_n) else math.nan
    finite = np.asarray(v_mm_s)[np.isfinite(v_mm_s)]
    vm = float(np.mean(v_mm_s)) if finite.size == len(v_mm_s) and finite.size else \
        (float(finite.mean()) if finite.size and kind == "contact" else None)
    vt = ("open (never closes): no rubbing velocity" if vm is None
          else f"V = {us.velocity(1e-3 * vm, system)}")
    return (f"<div id='combviz-chart-mean' data-kind='{_esc(kind)}' data-key='{_esc(key)}' "
            f"data-load-n='{lm:.9g}' data-v-mm-s='{'' if vm is None else f'{vm:.9g}'}' "
            f"style='font-size:11px;color:#555'>means over the {span_ms:.0f} ms shown: "
            f"L = {us.force(lm, system)}, {vt}</div>")


def chart_picks(layout) -> dict[str, tuple[str, str]]:
    """The chart's choices: option text -> ("group" | "contact", key); groups as the table has
    them (a contact's group, else its junction), with their descriptive names."""
    from combviz.report._util import plain_label

    out: dict[str, tuple[str, str]] = {}
    for g in dict.fromkeys(chart_groups(layout)):
        out[f"group: {plain_label(g)}"] = ("group", g)
    for c in layout.contact_names:
        out[f"contact: {plain_label(c)}"] = ("contact", c)
    return out


def chart_groups(layout) -> list[str]:
    """Each contact's group as combviz.figures takes it (the group, else the junction)."""
    js = layout.junctions or layout.contact_names
    return [j if g == n else g
            for g, n, j in zip(layout.contact_groups, layout.contact_names, js, strict=True)]


def chart_data(layout, history, pick: str):
    """(x ms before the newest sample, load N, rubbing velocity mm/s) of the chart's pick, from
    the published history (t, load (n, nc), rubbing speed (n, nc)); None with < 2 samples.

    A group: ``combviz.figures.group_series`` (per junction, as the table: its mean over the
    samples is the table's L and V over them); a contact: its own load and speed, the speed
    NaN (no line) while it carries no load.  The velocity of an open group is all NaN."""
    from combviz import figures as fg

    t, load, speed = history
    if len(t) < 2 or not layout.contact_names:  # (a design without contacts has no chart)
        return None
    kind, key = chart_picks(layout).get(pick) or ("group", chart_groups(layout)[0])
    if kind == "contact" and key in layout.contact_names:
        lv, sv = fg.contact_series(load, speed, layout.contact_names.index(key))
    else:
        lv, sv = fg.group_series(load, speed, chart_groups(layout),
                                 layout.junctions or layout.contact_names, key)
    # x: ms before the newest sample, so the axis never jumps when a run restarts (the
    # client keeps the x bounds relative to the data's span)
    x = 1e3 * (np.asarray(t, float) - t[-1])
    return x, lv, 1e3 * sv


def _triad_at(segs: np.ndarray, lo, hi) -> tuple[np.ndarray, float]:
    """The axes triad's origin (left of the scale bar ``segs``, on its line) and arm length."""
    _, arm = sc.axes_triad(lo, hi)
    return segs[0, 0] - np.array([1.6 * arm, 0.0, 0.0]), arm


def _esc(s) -> str:
    import html

    return html.escape(str(s))


_PALETTE = [(230, 80, 60), (60, 130, 230), (40, 170, 90), (200, 120, 30), (150, 70, 200),
            (20, 160, 170), (120, 120, 120)]


def _group_color(group: str) -> tuple[int, int, int]:
    head = group.split("_")[0]
    return _PALETTE[sum(map(ord, head)) % len(_PALETTE)]


def default_presets(session_path: Path | None) -> dict[str, Path]:
    """The design presets: the loaded session, the calibrated MS9E and the MS9E-U prediction."""
    from combviz.design.load import builtin_designs, repo_root

    out: dict[str, Path] = {}
    if session_path is not None:
        out[f"loaded: {Path(session_path).stem}"] = Path(session_path)
    sessions = repo_root() / "sessions"
    for label, fname, design in (("MS9E (calibrated baseline)", "ms9e_baseline.toml", "ms9e"),
                                 ("MS9E-U (prediction)", "ms9eu_baseline.toml", "ms9e_u")):
        p = sessions / fname
        out[label] = p if p.exists() else builtin_designs()[design]
    return out


def serve(session: str | Path | None = None, *, host: str = "127.0.0.1", port: int = 8080,
          sessions_dir: str | Path = "sessions", record_dir: str | Path | None = None,
          block: bool = True, on_ready=None) -> tuple[ViewerApp, SimThread]:
    """Load the session (a bad file raises InputError before anything starts), start the
    simulation thread and the browser app; with ``block`` wait until Ctrl-C."""
    from combviz.design.load import builtin_designs, load_session, repo_root

    if session is None:
        default = repo_root() / "sessions" / "ms9e_baseline.toml"
        session = default if default.exists() else builtin_designs()["ms9e"]
    path = Path(session)
    if not path.exists() and str(session) in builtin_designs():
        path = builtin_designs()[str(session)]
    loaded = load_session(path)
    presets = default_presets(path)
    label = next(iter(presets))
    sim = SimThread(loaded, sessions_dir=Path(sessions_dir), presets=presets,
                    record_dir=Path(record_dir) if record_dir else None, label=label)
    app = ViewerApp(sim, host=host, port=port)
    if on_ready is not None:
        # before the simulation thread starts: building a PyBullet world silences the process's
        # stdout and stderr for a moment (engine.world.quiet_c_output), which would eat the URL
        on_ready(app)
    sim.start()
    app.start()
    app.interrupted = False
    if block:
        try:
            while sim.alive:
                time.sleep(0.5)
        except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (combviz.cli turns it into this)
            app.interrupted = True  # `combviz serve` exits 130, as every command does
        finally:
            app.stop()
            sim.stop()
    return app, sim


__all__ = ["ViewerApp", "default_presets", "serve"]
