"""The "Modes" folder of the browser app: compute the current design's linearized modes
(``combviz.modes.compute_modes``, on a thread of its own with its own PyBullet world: the live
simulation is not touched) and animate one of them in the 3D view.

While "animate" is on, the GUI thread draws the bodies at the chosen mode shape, scaled to the
amplitude (true microns, magnified by the view's magnification like the live motion) and
swinging at a slowed-down pace; the simulation goes on behind it and shows again when the
animation is switched off."""

from __future__ import annotations

import math
import threading
import time

import numpy as np

ANIM_PERIOD_S = 1.5  # one swing of the animation (slowed down: the modes are 100s of Hz)
NO_MODES = "(compute first)"


class ModesPanel:
    def __init__(self, app):
        self.app = app
        gui = app.server.gui
        self.result = None
        self._design = None  # the design the modes are of
        self._busy = False
        self._lock = threading.Lock()
        self._t0 = time.monotonic()
        with gui.add_folder("Modes", expand_by_default=False):
            self.h_compute = gui.add_button("Compute modes",
                                            hint="linearized modes of the current design about "
                                                 "its installed state (combviz modes)")
            self.h_max = gui.add_number("below (Hz)", 500.0, min=1.0, max=1e5, step=10.0)
            self.h_mode = gui.add_dropdown("mode", (NO_MODES,))
            self.h_amp = gui.add_slider("amplitude (µm)", 0.1, 50.0, 0.1, 5.0,
                                        hint="largest displacement of a body point, true size "
                                             "(the view magnifies it)")
            self.h_anim = gui.add_checkbox("animate", False,
                                           hint="draw the bodies at the mode shape instead of "
                                                "the live simulation")
            self.h_info = gui.add_html("<div id='combviz-modes' style='font-size:11px;"
                                       "color:#777'>no modes computed</div>")
        self.h_compute.on_click(self._on_compute)
        self.h_anim.on_update(self._on_anim)
        self.h_mode.on_update(self._on_anim)

    # ------------------------------------------------------------------ callbacks
    def _on_anim(self, ev) -> None:
        self._t0 = time.monotonic()
        self.app.view.dirty = True  # redraw the live frame when switched off

    def _on_compute(self, ev) -> None:
        with self._lock:
            if self._busy:
                return
            self._busy = True
        design = self.app.sim.design
        max_hz = float(self.h_max.value)
        self._info("computing modes…")
        threading.Thread(target=self._compute, args=(design, max_hz), daemon=True,
                         name="combviz-modes").start()

    def _compute(self, design, max_hz: float) -> None:
        from combviz.modes import compute_modes

        try:
            if design is None:
                raise ValueError("no design loaded yet")
            res = compute_modes(design, max_hz=max_hz)
        except Exception as exc:  # shown, never raised into the GUI
            self._info(f"modes not computed: {exc}", error=True)
            with self._lock:
                self._busy = False
            return
        self.result, self._design = res, design
        opts = tuple(f"{k + 1}: {f:.1f} Hz — {d}" for k, (f, d) in
                     enumerate(zip(res.frequencies_hz, res.dominant, strict=True))) or ("(none)",)
        self.h_mode.options = opts
        self.h_mode.value = next((o for o, r in zip(opts, res.rigid, strict=False) if not r),
                                 opts[0])
        from combviz.modes.outputs import operating_text

        self._info(f"{len(res.frequencies_hz)} modes below {max_hz:g} Hz in {res.wall_s:.1f} s; "
                   f"{operating_text(res)}")
        with self._lock:
            self._busy = False

    def _info(self, text: str, *, error: bool = False) -> None:
        import html

        color = "#c0392b" if error else "#555"
        self.h_info.content = (f"<div id='combviz-modes' style='font-size:11px;color:{color}'>"
                               f"{html.escape(text)}</div>")

    # ------------------------------------------------------------------ drawing
    def mode_index(self) -> int | None:
        res = self.result
        v = self.h_mode.value
        if res is None or not v or not v[0].isdigit():
            return None
        k = int(v.split(":", 1)[0]) - 1
        return k if 0 <= k < len(res.frequencies_hz) else None

    def frame(self, live):
        """The frame to draw: the animated mode (t, bodies, contacts) while animating a mode of
        the design the simulation runs, else ``live``."""
        res = self.result
        k = self.mode_index()
        if (not self.h_anim.value or res is None or k is None or live is None
                or self._design is not self.app.sim.design
                or res.equilibrium_bs.shape != live[1].shape):
            return live
        s = math.sin(2 * math.pi * (time.monotonic() - self._t0) / ANIM_PERIOD_S)
        bodies = res.mode_state(k, 1e-6 * float(self.h_amp.value) * s)
        from combviz.engine import kernel as K

        contacts = np.array(live[2], copy=True)
        contacts[:, K.CO_FN] = 0.0  # no forces drawn on a mode shape
        contacts[:, K.CO_FT:K.CO_FT + 3] = 0.0
        return (live[0], bodies, contacts)

    @property
    def animating(self) -> bool:
        return bool(self.h_anim.value) and self.result is not None
