"""Is every text of a figure inside it and clear of the others?  Measured with matplotlib's own
renderer: the figure is drawn, every Text artist that is actually drawn (titles, labels, tick
labels, legend entries, annotations, colour-bar labels) records its window extent, and the
extents are compared with the figure's bounding box and with each other.

``text_layout(fig, dpi)`` returns the drawn texts (pixel boxes at the saved ``dpi``, origin at
the bottom left) and the problems found; ``write_text_layout(fig, path)`` writes it beside a
saved PNG (``NAME.png`` -> ``NAME.text.json``), which ``combviz run`` does when the
environment sets ``COMBVIZ_FIGURE_TEXT=1`` (the figure test in tests/test_figure_text.py).
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from pathlib import Path

# texts closer than this (pixels at the saved size) do not count as touching: anti-aliasing and
# the renderer's rounding, not an overlap an engineer sees
TOLERANCE_PX = 1.0


@contextmanager
def _recording():
    from matplotlib.text import Text  # here: importing this module costs no matplotlib

    drawn: list = []
    orig = Text.draw

    def draw(self, renderer):
        orig(self, renderer)
        if self.get_visible() and self.get_text().strip():
            drawn.append((self, self.get_window_extent(renderer)))

    Text.draw = draw
    try:
        yield drawn
    finally:
        Text.draw = orig


def _box(b) -> list[float]:
    return [float(b.x0), float(b.y0), float(b.x1), float(b.y1)]


def _overlap(a, b) -> float:
    """Overlap (px) of two boxes along the axis where it is smaller (0: apart)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(min(w, h), 0.0)


def text_layout(fig, dpi: float = 120.0) -> dict:
    """The figure drawn at ``dpi``: ``size_px`` (width, height), ``texts`` ([{text, box_px,
    fontsize_pt}]) and ``problems`` (a text reaching beyond the figure, two texts
    overlapping), each a sentence naming the texts."""
    old = fig.dpi
    fig.set_dpi(dpi)
    try:
        with _recording() as drawn:
            fig.canvas.draw()
        w, h = fig.canvas.get_width_height()
    finally:
        fig.set_dpi(old)
    texts, seen = [], set()
    for t, b in drawn:
        if id(t) in seen:
            continue
        seen.add(id(t))
        texts.append({"text": t.get_text(), "box_px": _box(b),
                      "fontsize_pt": float(t.get_fontsize())})
    problems = []
    for t in texts:
        x0, y0, x1, y1 = t["box_px"]
        out = max(-x0, -y0, x1 - w, y1 - h)
        if out > TOLERANCE_PX:
            problems.append(f"clipped: {t['text']!r} reaches {out:.0f} px beyond the figure "
                            f"({w} x {h} px)")
    for i, a in enumerate(texts):
        for b in texts[i + 1:]:
            ov = _overlap(a["box_px"], b["box_px"])
            if ov > TOLERANCE_PX:
                problems.append(f"overlap: {a['text']!r} and {b['text']!r} overlap by "
                                f"{ov:.0f} px")
    return {"size_px": [int(w), int(h)], "dpi": float(dpi), "texts": texts,
            "problems": problems}


def text_layout_path(png: Path) -> Path:
    """Where the layout of a figure saved as ``png`` is written: NAME.text.json."""
    png = Path(png)
    return png.with_name(png.stem + ".text.json")


def write_text_layout(fig, png: Path, dpi: float = 120.0) -> Path:
    """Write :func:`text_layout` of ``fig`` beside its PNG (atomically)."""
    from combviz.fileio import atomic_write_text

    return atomic_write_text(text_layout_path(png), json.dumps(text_layout(fig, dpi), indent=1))
