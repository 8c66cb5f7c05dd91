"""The wear colour map: one perceptually uniform sequential scale, unworn = neutral.

Used by every wear figure (the report's maps, the browser viewer's heat map, the recording's
wear colours), so a depth reads the same everywhere.  Built in CIELAB (D65): lightness falls
linearly from a neutral near-white (L* 96, chroma 0: an unworn surface is light grey, not a
colour) to a dark red-brown (L* 22) while the chroma rises and the hue turns from orange to
red; the path is re-parametrized by its length in CIELAB, so equal steps of depth are equal
colour differences (ΔE*ab) along the whole scale.  Every colour is inside the sRGB gamut (no
clipping).  A depth past the scale (e.g. past a wear limit) gets a colour off the ramp
(:data:`OVER_RGB`, blue), never the ramp's own dark end.
"""

from __future__ import annotations

import numpy as np

L_START, L_END = 96.0, 22.0
_N = 257  # table size of the ramp
OVER_RGB = (40, 90, 210)  # past the scale (wear limit): off the ramp's hues
NAME = "combviz wear (CIELAB uniform, unworn neutral)"


def _path(t: np.ndarray) -> np.ndarray:
    """(n,) parameter -> (n, 3) CIELAB points of the ramp (before the arc-length step)."""
    t = np.asarray(t, float)
    lum = L_START + (L_END - L_START) * t
    chroma = 62.0 * np.sin(0.5 * np.pi * t) ** 1.1 * (1.0 - 0.25 * t**3)
    hue = np.radians(72.0 - 42.0 * t)
    return np.stack([lum, chroma * np.cos(hue), chroma * np.sin(hue)], axis=-1)


def lab_to_srgb(lab: np.ndarray) -> np.ndarray:
    """CIELAB (D65) -> sRGB in [0, 1] (not clipped: out-of-gamut values fall outside)."""
    lab = np.asarray(lab, float)
    fy = (lab[..., 0] + 16.0) / 116.0
    fx = fy + lab[..., 1] / 500.0
    fz = fy - lab[..., 2] / 200.0
    d = 6.0 / 29.0

    def finv(f):
        return np.where(f > d, f**3, 3 * d * d * (f - 4.0 / 29.0))

    xyz = np.stack([0.95047 * finv(fx), 1.0 * finv(fy), 1.08883 * finv(fz)], axis=-1)
    m = np.array([[3.2404542, -1.5371385, -0.4985314],
                  [-0.9692660, 1.8760108, 0.0415560],
                  [0.0556434, -0.2040259, 1.0572252]])
    lin = xyz @ m.T
    return np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * np.abs(lin) ** (1 / 2.4) - 0.055)


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB in [0, 1] -> CIELAB (D65)."""
    c = np.asarray(rgb, float)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124564, 0.3575761, 0.1804375],
                  [0.2126729, 0.7151522, 0.0721750],
                  [0.0193339, 0.1191920, 0.9503041]])
    xyz = lin @ m.T / np.array([0.95047, 1.0, 1.08883])
    d = 6.0 / 29.0
    f = np.where(xyz > d**3, np.cbrt(xyz), xyz / (3 * d * d) + 4.0 / 29.0)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], axis=-1)


def _table() -> np.ndarray:
    """(N, 3) sRGB floats of the ramp at equal CIELAB arc-length steps."""
    t = np.linspace(0.0, 1.0, 4001)
    lab = _path(t)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(lab, axis=0), axis=1))])
    ts = np.interp(np.linspace(0.0, s[-1], _N), s, t)
    return lab_to_srgb(_path(ts))


_RGB = _table()


def rgb_float(x) -> np.ndarray:
    """Fractions of the scale (0 = unworn, 1 = the scale's top; clipped, NaN -> 0) -> (..., 3)
    sRGB floats in [0, 1]."""
    x = np.nan_to_num(np.clip(np.asarray(x, float), 0.0, 1.0))
    f = x * (_N - 1)
    i = np.minimum(f.astype(int), _N - 2)
    w = (f - i)[..., None]
    return _RGB[i] * (1 - w) + _RGB[i + 1] * w


def rgb_uint8(x) -> np.ndarray:
    """As :func:`rgb_float`, as uint8 0-255."""
    return np.round(np.clip(rgb_float(x), 0.0, 1.0) * 255.0).astype(np.uint8)


def css_stops(n: int = 9) -> str:
    """``rgb(...) 0%, ..., rgb(...) 100%``: the ramp as a CSS linear-gradient's stops."""
    c = rgb_uint8(np.linspace(0.0, 1.0, n))
    return ", ".join(f"rgb({r},{g},{b}) {100 * k / (n - 1):.0f}%" for k, (r, g, b) in enumerate(c))


def mpl_cmap(*, over: bool = True):
    """The ramp as a matplotlib colormap (``over``: depths past vmax in :data:`OVER_RGB`)."""
    from matplotlib.colors import ListedColormap

    cm = ListedColormap(np.clip(_RGB, 0, 1), name="combviz_wear")
    if over:
        cm = cm.with_extremes(over=np.array(OVER_RGB) / 255.0)
    return cm
