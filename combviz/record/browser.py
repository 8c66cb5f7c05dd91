"""How long a recording takes to open in the rerun web viewer: headless Chromium with WebGL
on the software rasterizer (SwiftShader: no GPU), the viewer served from the installed
rerun-sdk exactly as ``combviz replay --web`` serves it (its wasm from the package, the file
through its gRPC proxy on 127.0.0.1; nothing else is fetched).

The page is polled for the viewer's own state (``WebHandle.viewer_state()``, the encoded
``GetStateResponse`` of rerun's viewer-control API; only the fields counted here are read:
3 a recording, 5 a view and its name).  Times are from the page's navigation:

* ``wasm_s``: the viewer app started;
* ``recording_s``: the recording is open;
* ``views_s``: the views of the recording's blueprint are known to the viewer (those of its
  first tab laid out; the tabs behind it are laid out when shown).  The blueprint comes first
  in the file, ahead of the data: the views are there, empty;
* ``first_frame_s``: the first frame seen with the assembly drawn in its 3D view (page
  screenshots of that view, polled, until the liner's colour covers part of it): the data has
  arrived and is drawn.  An upper bound by up to one screenshot's time (``shot_s``, slow on a
  busy software rasterizer).

Used by ``combviz bench-record --first-frame`` and offered to ``combviz bench-workflows``
(``combviz.record.bench.replay_first_frame_bench``)."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from combviz.errors import CombvizError

CHROMIUM_ARGS = ["--no-sandbox", "--use-gl=angle", "--use-angle=swiftshader",
                 "--enable-unsafe-swiftshader", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]
TARGET_FIRST_FRAME_S = 20.0  # issue 22: the MS9E recording's first frame, no GPU

# polls the viewer's state every 100 ms; window.__cv holds the first time of each stage
_POLL_JS = r"""
(want) => {
  const cv = window.__cv = {names: []};
  const t = () => performance.now() / 1000;
  function varint(b, p) { let r = 0, s = 0, c; do { c = b[p.i++]; r += (c & 0x7f) * 2 ** s; s += 7; } while (c >= 0x80); return r; }
  function fields(b) {  // [field, wire type, bytes | number] of one protobuf message
    const out = [], p = {i: 0};
    while (p.i < b.length) {
      const key = varint(b, p), f = Math.floor(key / 8), wt = key & 7;
      if (wt === 0) out.push([f, varint(b, p)]);
      else if (wt === 2) { const n = varint(b, p); out.push([f, b.subarray(p.i, p.i + n)]); p.i += n; }
      else if (wt === 1) p.i += 8; else if (wt === 5) p.i += 4; else break;
    }
    return out;
  }
  const dec = new TextDecoder();
  const timer = setInterval(() => {
    if (!window._handle) return;
    if (cv.wasm_s === undefined) cv.wasm_s = t();
    let top;
    try { top = fields(window._handle.viewer_state()); } catch (e) { return; }
    if (cv.recording_s === undefined && top.some(([f]) => f === 3)) cv.recording_s = t();
    const names = top.filter(([f]) => f === 5)
      .map(([, v]) => fields(v).filter(([f]) => f === 3).map(([, s]) => dec.decode(s))[0] || "");
    cv.names = names;
    const have = new Set(names);
    if (want.length && want.every((n) => have.has(n)) && names.length >= want.length) {
      cv.views_s = t();
      clearInterval(timer);
      requestAnimationFrame(() => { cv.frame_s = t(); });
    }
  }, 100);
}
"""


def final_view_names(path: str | Path) -> list[str]:
    """The view names of a recording's final blueprint: the one whose time panel has a time
    selection (sent at close), else the last one read."""
    from rerun.chunk import RrdReader

    r = RrdReader(str(path))
    best: list[str] = []
    for store in r.blueprints():
        names, final = [], False
        for ch in r.stream(store=store):
            rb = ch.to_record_batch()
            if "ViewBlueprint:display_name" in rb.schema.names:
                names += [v[0] for v in rb.column("ViewBlueprint:display_name").to_pylist() if v]
            if "TimePanelBlueprint:time_selection" in rb.schema.names:
                final = True
        if final or not best:
            best = names
        if final:
            break
    return best


def assembly_fraction(png: bytes) -> float:
    """The share of a screenshot's pixels in the liner's colour (meshes.BODY_COLORS, shaded):
    blue-grey, blue well above red."""
    import io

    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(io.BytesIO(png))[..., :3] * 255.0
    liner = np.array([120.0, 150.0, 200.0])
    shade = img.mean(-1, keepdims=True) / liner.mean()
    near = (np.abs(img - liner * shade) < 20).all(-1) & (img[..., 2] > img[..., 0] + 30)
    return float(near.mean())


def browser_or_reason() -> tuple[str | None, str | None]:
    """(chromium's path, None), or (None, why the measurement cannot run here)."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return None, "the Python playwright package is not installed (pip install -e '.[test]')"
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        return None, "no chromium on PATH"
    return exe, None


def first_frame(path: str | Path, *, timeout_s: float = 900.0, width: int = 1280,
                height: int = 800, screenshot: str | Path | None = None) -> dict:
    """Open ``path`` in the rerun web viewer in headless Chromium (WebGL on SwiftShader) and
    time it (see the module docstring).  ``screenshot``: a PNG of the page once the first
    frame is painted.  Raises CombvizError when the views do not come within ``timeout_s``."""
    from playwright.sync_api import sync_playwright

    from combviz.record.blueprint import FIRST_TAB_SHARES
    from combviz.record.replay import (
        _stop_group,
        _wait_listening,
        check_rrd,
        free_port,
        viewer_command,
        web_url,
    )

    path = check_rrd(Path(path))
    exe, why = browser_or_reason()
    if exe is None:
        raise CombvizError(f"cannot measure the replay in a browser: {why}")
    want = final_view_names(path)
    host = "127.0.0.1"
    wp, gp = free_port(host), free_port(host)
    t_start = time.perf_counter()
    proc = subprocess.Popen(viewer_command(path, web=True, host=host, web_port=wp, grpc_port=gp),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        _wait_listening(host, wp, proc, timeout_s=60.0)
        serve_s = time.perf_counter() - t_start
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": width, "height": height})
                page.goto(web_url(host, wp, gp))
                page.evaluate(_POLL_JS, want)
                t_end = time.monotonic() + timeout_s
                cv: dict = {}
                drawn_s = shot_s = None
                # the assembly's view: the first tab's left column, below the top and tab bars
                share = FIRST_TAB_SHARES[0] / sum(FIRST_TAB_SHARES)
                clip = {"x": 8, "y": 80, "width": int(share * width) - 16,
                        "height": int(0.65 * height)}
                while time.monotonic() < t_end:
                    # the page's main thread is busy drawing: an evaluation may wait for it
                    cv = page.evaluate("() => window.__cv")
                    if cv.get("views_s") is not None:
                        t0 = time.monotonic()
                        png = page.screenshot(clip=clip, timeout=300_000)
                        now = page.evaluate("() => performance.now() / 1000")
                        if assembly_fraction(png) > 0.01:
                            drawn_s, shot_s = now, time.monotonic() - t0
                            break
                    time.sleep(0.5)
                if drawn_s is None:
                    raise CombvizError(
                        f"the rerun web viewer did not draw {path.name} within {timeout_s:g} s "
                        f"(views shown: {len(cv.get('names', []))} of {len(want)})")
                if screenshot is not None:
                    page.screenshot(path=str(screenshot), timeout=300_000)
                version = browser.version
            finally:
                browser.close()
    finally:
        _stop_group(proc)
    r = {k: round(float(cv[k]), 3) for k in ("wasm_s", "recording_s", "views_s")
         if cv.get(k) is not None}
    return {
        **r,
        "first_frame_s": round(float(drawn_s), 3),
        "shot_s": round(float(shot_s), 3),
        "viewer_start_s": round(serve_s, 3),
        "views": len(want),  # in the blueprint (what opens: its first tab's two)
        "size_mb": round(path.stat().st_size / 1e6, 3),
        "target_first_frame_s": TARGET_FIRST_FRAME_S,
        "browser": f"chromium {version}, headless, WebGL on SwiftShader (no GPU), "
                   f"{width}x{height}",
        # the machine's load while measuring (a shared machine's figures are not a quiet one's)
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
    }
