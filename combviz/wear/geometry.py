"""Geometry of wear: depth from worn volume, time to a depth limit, contact-patch radius, and
the (u, v) coordinates of a wear map's surface."""

from __future__ import annotations

import math

import numpy as np

from combviz.laws.normal import CIRCULAR_TYPES, effective_modulus, equivalent_radius, hertz_ellipse

# --------------------------------------------------------------------------- depth <-> volume


def cap_volume(h_m: float, radius_m: float) -> float:
    """Volume of a spherical cap of height h on a sphere of radius R: pi h^2 (R - h/3)."""
    return math.pi * h_m * h_m * (radius_m - h_m / 3.0)


def cap_height(volume_m3: float, radius_m: float) -> float:
    """Height h of the spherical cap of volume V worn off a crown of radius R: solves
    V = pi h^2 (R - h/3) (exact; h = sqrt(V / (pi R)) when h << R).  Up to the whole sphere
    (h <= 2R); a larger volume returns 2R."""
    v = float(volume_m3)
    if v <= 0.0:
        return 0.0
    r = float(radius_m)
    # small-cap guess (an upper bound of the root); a volume past the sphere's ends at h = 2R,
    # where f' = 0 stops the iteration
    h = min(math.sqrt(v / (math.pi * r)), 2.0 * r)
    for _ in range(60):  # Newton on f(h) = pi h^2 (R - h/3) - V, f' = pi h (2R - h) > 0
        f = cap_volume(h, r) - v
        fp = math.pi * h * (2.0 * r - h)
        if fp <= 0:
            break
        step = f / fp
        h = min(max(h - step, 0.0), 2.0 * r)
        if abs(step) <= 1e-15 * max(h, 1e-30):
            break
    return h


def depth_from_volume(volume_m3: float, component) -> float | None:
    """Wear depth (m) of ``component`` after losing ``volume_m3``: V / footprint_area_m2, or the
    spherical-cap height for crown_radius_m; None when the component gives neither."""
    if component is None:
        return None
    if component.footprint_area_m2 is not None:
        return float(volume_m3) / component.footprint_area_m2
    if component.crown_radius_m is not None:
        return cap_height(volume_m3, component.crown_radius_m)
    return None


def volume_for_depth(depth_m: float, component) -> float | None:
    """Worn volume (m^3) at which ``component`` reaches ``depth_m`` (inverse of
    :func:`depth_from_volume`)."""
    if component is None:
        return None
    if component.footprint_area_m2 is not None:
        return depth_m * component.footprint_area_m2
    if component.crown_radius_m is not None:
        return cap_volume(min(depth_m, 2 * component.crown_radius_m), component.crown_radius_m)
    return None


def hours_to_limit(rate_m3_per_h: float, component) -> float | None:
    """Hours of running at a constant volume rate until the component's limit depth.

    The volume grows linearly with time; the depth does too over a fixed footprint
    (t = A * limit / rate) but only as sqrt(t) on a small crowned cap
    (t = pi R limit^2 (1 - limit/(3R)) / rate).  None without a limit or a depth model;
    inf when nothing wears."""
    if component is None or component.limit_m is None:
        return None
    v_lim = volume_for_depth(component.limit_m, component)
    if v_lim is None:
        return None
    if rate_m3_per_h <= 0:
        return math.inf
    return v_lim / rate_m3_per_h


def depth_model(component) -> str | None:
    if component is None:
        return None
    if component.footprint_area_m2 is not None:
        return "footprint: depth = V / A (grows linearly with hours)"
    if component.crown_radius_m is not None:
        return (
            "crown: spherical cap V = pi h^2 (R - h/3), h ~ sqrt(V / (pi R)) (grows as sqrt(hours))"
        )
    return None


# --------------------------------------------------------------------------- contact patch


def hertz_radius(design, contact, load_n: float) -> float | None:  # pragma: no mutate block
    """Hertz contact radius a = (3 F R / (4 E*))^(1/3) (Johnson 1985 eq. 4.22) at ``load_n``,
    for a contact whose normal law is hertz and which names materials; else None.  An
    elliptical contact (``normal.hertz_geometry = "elliptical"``): the radius sqrt(a b) of the
    circle of the same area as its ellipse."""
    if contact.normal.law != "hertz" or contact.materials is None or load_n <= 0:
        return None
    ma, mb = (design.materials[m] for m in contact.materials)
    e_star = effective_modulus(
        ma.youngs_modulus_pa, ma.poisson_ratio, mb.youngs_modulus_pa, mb.poisson_ratio
    )
    if contact.a.radius_m <= 0:
        return None
    if contact.type not in CIRCULAR_TYPES and contact.normal.hertz_geometry == "elliptical":
        a, b = hertz_ellipse(contact.type, contact.a.radius_m, contact.b.radius_m,
                             e_star).semi_axes_m(load_n)
        return math.sqrt(a * b)
    r = equivalent_radius(contact.type, contact.a.radius_m, contact.b.radius_m)
    return (3.0 * load_n * r / (4.0 * e_star)) ** (1.0 / 3.0)


# --------------------------------------------------------------------------- surface coordinates


class Surface:  # pragma: no mutate block
    """The (u, v) coordinates of a WearMap's surface, in its body's frame (assembly coords)."""

    def __init__(self, m):
        self.map = m
        self.origin = np.asarray(m.origin_m, float)
        self.u = np.asarray(m.u_axis, float)
        self.v = np.asarray(m.v_axis, float)
        self.projection = m.projection
        self.size = (float(m.size_m[0]), float(m.size_m[1]))
        self.cells = (int(m.cells[0]), int(m.cells[1]))
        self.period_u = None
        if m.projection == "cylinder":
            self.axis_point = np.asarray(m.axis_point_m, float)
            r = self.origin - self.axis_point
            r = r - np.dot(r, self.v) * self.v
            self.radius = float(np.linalg.norm(r))
            self.e1 = r / self.radius
            self.e2 = np.cross(self.v, self.e1)
            self.sense = 1.0 if float(np.dot(self.u, self.e2)) >= 0 else -1.0
            circ = 2 * math.pi * self.radius
            if abs(self.size[0] / circ - 1.0) < 1e-3:
                self.period_u = self.size[0]

    def uv(self, p: np.ndarray) -> np.ndarray:
        """(n, 3) points in the body frame -> (n, 2) surface coordinates (m)."""
        p = np.atleast_2d(np.asarray(p, float))
        d = p - self.origin
        if self.projection == "plane":
            return np.stack([d @ self.u, d @ self.v], axis=1)
        r = p - self.axis_point
        r = r - np.outer(r @ self.v, self.v)
        phi = np.arctan2(r @ self.e2, r @ self.e1)
        return np.stack([self.sense * self.radius * phi, d @ self.v], axis=1)

    def tangent_axes(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit u and v directions (n, 3) of the surface at body-frame points p (n, 3)."""
        p = np.atleast_2d(np.asarray(p, float))
        n = len(p)
        if self.projection == "plane":
            return np.tile(self.u, (n, 1)), np.tile(self.v, (n, 1))
        r = p - self.axis_point
        r = r - np.outer(r @ self.v, self.v)
        nr = np.linalg.norm(r, axis=1, keepdims=True)
        rh = np.where(nr > 0, r / np.where(nr > 0, nr, 1.0), self.e1)
        tu = self.sense * np.cross(self.v, rh)
        return tu, np.tile(self.v, (n, 1))

    def same_grid(self, other: Surface) -> str | None:
        """None if ``other`` defines the same grid (size, cells, projection), else why not."""
        if other.projection != self.projection:
            return f"projection {other.projection} != {self.projection}"
        if other.cells != self.cells:
            return f"cells {other.cells} != {self.cells}"
        if not np.allclose(other.size, self.size, rtol=1e-9, atol=1e-12):
            return f"size_m {other.size} != {self.size}"
        return None

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        nu, nv = self.cells
        du, dv = self.size[0] / nu, self.size[1] / nv
        u = -0.5 * self.size[0] + (np.arange(nu) + 0.5) * du
        v = -0.5 * self.size[1] + (np.arange(nv) + 0.5) * dv
        return u, v
