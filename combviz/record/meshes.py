"""Meshes of an assembly from its design geometry, with trimesh (no rerun import).

Every mesh is in its body's assembly frame (coordinates at t = 0), so the body's pose carries
it.  A combustor design (``template = "combustor"``) gets the liner and the transition piece
as open shells of revolution from the combustor geometry (liner diameter and length; TP from
the hula bore at its inlet to the aft frame's height at its exit); every body also gets simple
shapes around its contact features (spheres as spheres, very large "flat" spheres and planes as
small plates, bores as short tubes).  Wear surfaces are grids of the wear maps' cells.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from combviz.wear.geometry import Surface

BIG_SPHERE_M = 0.06  # a sphere larger than this is drawn as a small plate ("a flat")
PLATE_M = (0.04, 0.04, 0.004)
POINT_RADIUS_M = 0.0015
TUBE_LENGTH_M = 0.03

BODY_COLORS = {
    "ground": (150, 150, 150, 255),
    "liner": (120, 150, 200, 255),
    "tp": (215, 150, 90, 255),
    "tp_mid": (200, 135, 80, 255),  # the bent TP's segments in shades of the TP's colour
    "tp_aft": (190, 125, 70, 255),
}
_OTHER_COLORS = [(110, 180, 120, 255), (180, 120, 190, 255), (200, 190, 90, 255),
                 (90, 180, 190, 255)]


@dataclass
class MeshData:
    """A triangle mesh on a body: vertices (n, 3) m (body assembly frame), faces (m, 3),
    vertex normals (n, 3), one colour (RGBA 0-255)."""

    name: str
    body: str
    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray
    color: tuple[int, int, int, int]


def body_color(body: str, bodies: list[str]) -> tuple[int, int, int, int]:
    if body in BODY_COLORS:
        return BODY_COLORS[body]
    others = [b for b in bodies if b not in BODY_COLORS]
    k = others.index(body) if body in others else 0
    return _OTHER_COLORS[k % len(_OTHER_COLORS)]


def _data(name: str, body: str, mesh: trimesh.Trimesh, color) -> MeshData:
    return MeshData(name=name, body=body, vertices=np.asarray(mesh.vertices, np.float32),
                    faces=np.asarray(mesh.faces, np.uint32),
                    normals=np.asarray(mesh.vertex_normals, np.float32), color=tuple(color))


def _frame(z_axis: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """4x4 transform taking +z to ``z_axis`` and the origin to ``origin``."""
    import trimesh  # here: a recording whose meshes are cached never imports it

    z = np.asarray(z_axis, float)
    z = z / np.linalg.norm(z)
    t = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], z)
    t[:3, 3] = origin
    return t


def shell_of_revolution(profile_rz: list[tuple[float, float]], *, axis_origin, axis,
                        sections: int = 64) -> trimesh.Trimesh:
    """An open surface of revolution: ``profile_rz`` (radius, distance along ``axis`` from
    ``axis_origin``) revolved about the axis."""
    import trimesh  # here: a recording whose meshes are cached never imports it

    m = trimesh.creation.revolve(np.asarray(profile_rz, float), sections=sections)
    m.apply_transform(_frame(np.asarray(axis, float), np.asarray(axis_origin, float)))
    return m


# --------------------------------------------------------------------------- combustor shells


def combustor_shells(raw_design: dict | None) -> list[tuple[str, str, trimesh.Trimesh]]:
    """(name, body, mesh) of the liner and TP of a combustor-template design, [] otherwise."""
    if not raw_design or raw_design.get("template") != "combustor":
        return []
    from combviz.combustor.spec import CombustorSpec

    try:
        spec = CombustorSpec.model_validate(raw_design)
    except Exception:  # an invalid template never got this far; draw features only
        return []
    L, T, hula = spec.liner, spec.transition_piece, spec.hula
    r_liner = L.diameter_m / 2
    x_axis = np.array([1.0, 0.0, 0.0])
    liner = shell_of_revolution([(r_liner, 0.0), (r_liner, L.length_m)], axis_origin=[0, 0, 0],
                                axis=x_axis)
    r_in = r_liner + hula.finger_height_m + hula.sphere_radius_m  # the hula bore
    r_out = T.aft_frame_height_m / 2
    # the bent TP (combustor.build.tp_centreline): a cone frustum per rigid segment, on the
    # chord of its arc, attached to that segment's body
    from combviz.combustor.build import tp_centreline, tp_segment_names

    out = [("shell", "liner", liner)]
    names = tp_segment_names(T.segments)
    for i, body in enumerate(names):
        s0, s1 = i * T.length_m / len(names), (i + 1) * T.length_m / len(names)
        p0, p1 = tp_centreline(spec, s0)[0], tp_centreline(spec, s1)[0]
        rad = lambda s: r_in + (r_out - r_in) * max(0.0, s - T.overlap_m) / (T.length_m - T.overlap_m)  # noqa: E731
        seg = shell_of_revolution([(rad(s0), 0.0), (rad(s1), float(np.linalg.norm(p1 - p0)))],
                                  axis_origin=p0, axis=p1 - p0)
        out.append(("shell", body, seg))
    return out


# --------------------------------------------------------------------------- contact features


def _sphere(center, radius) -> trimesh.Trimesh:
    import trimesh  # here: a recording whose meshes are cached never imports it

    m = trimesh.creation.icosphere(subdivisions=1 if radius < 0.01 else 2, radius=radius)
    m.apply_translation(center)
    return m


def _plate(point, normal) -> trimesh.Trimesh:
    import trimesh  # here: a recording whose meshes are cached never imports it

    m = trimesh.creation.box(extents=PLATE_M)
    m.apply_transform(_frame(normal, point))
    return m


def _tube(point, axis, radius, half_length, near) -> trimesh.Trimesh:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    p = np.asarray(point, float)
    # centred on the feature's point, or on the other feature's projection onto the axis
    c = p + np.dot(np.asarray(near, float) - p, axis) * axis if half_length is None else p
    h = TUBE_LENGTH_M / 2 if half_length is None else min(half_length, 0.05)
    return shell_of_revolution([(radius, -h), (radius, h)], axis_origin=c, axis=axis, sections=48)


def _sphere_feature(center, radius, toward) -> trimesh.Trimesh:
    c = np.asarray(center, float)
    if radius <= 0:
        return _sphere(c, POINT_RADIUS_M)
    if radius <= BIG_SPHERE_M:
        return _sphere(c, radius)
    d = np.asarray(toward, float) - c
    n = d / np.linalg.norm(d) if np.linalg.norm(d) > 0 else np.array([0.0, 0.0, 1.0])
    return _plate(c + radius * n, n)


def feature_meshes(design, *, skip_bores_on: set[str] = frozenset()) -> dict[str, trimesh.Trimesh]:
    """One merged mesh per body of simple shapes around its contact features (deduplicated:
    44 fingers sharing one bore draw it once).  Bores on bodies in ``skip_bores_on`` (drawn by
    their shell) are left out."""
    import trimesh  # here: a recording whose meshes are cached never imports it

    parts: dict[str, list[trimesh.Trimesh]] = {}
    seen: set[tuple] = set()

    def add(body, key, make):
        if key in seen:
            return
        seen.add(key)
        parts.setdefault(body, []).append(make())

    r6 = lambda v: tuple(round(float(x), 6) for x in np.atleast_1d(v))  # noqa: E731
    for ct in design.contacts.values():
        a, b = ct.a, ct.b
        b_ref = b.center_m if b.center_m is not None else b.point_m
        add(ct.body_a, ("s", ct.body_a, r6(a.center_m), r6(a.radius_m)),
            lambda a=a, b_ref=b_ref: _sphere_feature(a.center_m, a.radius_m, b_ref))
        if ct.type == "sphere_sphere":
            add(ct.body_b, ("s", ct.body_b, r6(b.center_m), r6(b.radius_m)),
                lambda a=a, b=b: _sphere_feature(b.center_m, b.radius_m, a.center_m))
        elif ct.type == "sphere_plane":
            add(ct.body_b, ("p", ct.body_b, r6(b.point_m), r6(b.normal)),
                lambda b=b: _plate(b.point_m, b.normal))
        elif ct.body_b not in skip_bores_on:
            key = ("t", ct.body_b, r6(b.point_m), r6(b.axis), r6(b.radius_m),
                   r6(b.half_length_m or 0.0))
            if ct.type == "sphere_cylinder" and b.radius_m == 0:
                add(ct.body_b, key, lambda a=a, b=b: _tube(b.point_m, b.axis, POINT_RADIUS_M,
                                                           b.half_length_m, a.center_m))
            else:
                add(ct.body_b, key, lambda a=a, b=b: _tube(b.point_m, b.axis, b.radius_m,
                                                           b.half_length_m, a.center_m))
    return {body: trimesh.util.concatenate(ms) for body, ms in parts.items()}


def _body_meshes(design, raw_design: dict | None = None) -> list[MeshData]:
    """Every mesh of the assembly: combustor shells (when the design is a combustor template)
    and each body's contact features."""
    bodies = ["ground", *design.bodies]
    shells = combustor_shells(raw_design)
    out = [_data(name, body, m, body_color(body, bodies)) for name, body, m in shells]
    feats = feature_meshes(design, skip_bores_on={body for _, body, _ in shells})
    for body, m in feats.items():
        out.append(_data("features", body, m, body_color(body, bodies)))
    return out


# --------------------------------------------------------------------------- wear surfaces


def grid_indices(n: int, stride: int) -> np.ndarray:
    """Every ``stride``-th of n cells, always including the last."""
    idx = np.arange(0, n, max(1, stride))
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def surface_points(surface: Surface, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Body-frame points (len(u), len(v), 3) of surface coordinates u (nu,), v (nv,) m: the
    inverse of Surface.uv (plane: origin + u U + v V; cylinder: arc length u about the axis)."""
    uu, vv = np.meshgrid(u, v, indexing="ij")
    o = surface.origin
    if surface.projection == "plane":
        return o + uu[..., None] * surface.u + vv[..., None] * surface.v
    r = surface.radius
    phi = uu / (surface.sense * r)
    radial = np.cos(phi)[..., None] * surface.e1 + np.sin(phi)[..., None] * surface.e2
    return o - r * surface.e1 + r * radial + vv[..., None] * surface.v


def _wear_surface_mesh(surface: Surface, *, stride: int = 1
                       ) -> tuple[MeshData, np.ndarray, np.ndarray]:
    """The mesh of a wear map's surface: one vertex per selected cell centre (every
    ``stride``-th cell along u and v), two triangles per quad.  Returns (mesh, iu, iv): the map
    cells the vertices sample, so depth[iu][:, iv].ravel() colours the vertices."""
    import trimesh  # here: a recording whose meshes are cached never imports it

    nu, nv = surface.cells
    su, sv = surface.size
    iu, iv = grid_indices(nu, stride), grid_indices(nv, stride)
    u = -0.5 * su + (iu + 0.5) * su / nu
    v = -0.5 * sv + (iv + 0.5) * sv / nv
    pts = surface_points(surface, u, v).reshape(-1, 3)
    a, b = len(iu), len(iv)
    k = np.arange(a * b).reshape(a, b)
    q0, q1, q2, q3 = k[:-1, :-1].ravel(), k[1:, :-1].ravel(), k[1:, 1:].ravel(), k[:-1, 1:].ravel()
    faces = np.concatenate([np.stack([q0, q1, q2], 1), np.stack([q0, q2, q3], 1)])
    m = trimesh.Trimesh(vertices=pts, faces=faces, process=False)
    data = _data("wear", "", m, (255, 255, 255, 255))
    return data, iu, iv


def sample_grid(depth: np.ndarray, iu: np.ndarray, iv: np.ndarray) -> np.ndarray:
    """The depths at the mesh's vertices (flattened like wear_surface_mesh's vertices)."""
    return np.asarray(depth)[np.ix_(iu, iv)].ravel()


def max_over_cells(depth: np.ndarray) -> tuple[float, tuple[int, int]]:
    d = np.asarray(depth)
    k = int(np.argmax(d))
    i, j = divmod(k, d.shape[1])
    return float(d[i, j]), (i, j)


def cell_point(surface: Surface, i: int, j: int) -> np.ndarray:
    nu, nv = surface.cells
    su, sv = surface.size
    u = -0.5 * su + (i + 0.5) * su / nu
    v = -0.5 * sv + (j + 0.5) * sv / nv
    return surface_points(surface, np.array([u]), np.array([v]))[0, 0]


def _colour_bar(surface: Surface, *, n: int = 32, gap: float = 0.12, width: float = 0.08
                ) -> MeshData:
    """A strip beside a wear map's surface (past its low-v edge, along u, the map's full
    length) for its colour legend: vertices (n + 1, 2) in u-major order, so vertex 2 k + j sits
    at fraction k / n of the scale; ``gap`` and ``width`` are fractions of the map's v size."""
    import trimesh  # here: a recording whose meshes are cached never imports it

    su, sv = surface.size
    u = np.linspace(-0.5 * su, 0.5 * su, n + 1)
    v = -0.5 * sv - np.array([gap, gap + width]) * sv
    pts = surface_points(surface, u, v).reshape(-1, 3)
    k = np.arange(2 * (n + 1)).reshape(n + 1, 2)
    q0, q1, q2, q3 = k[:-1, 0], k[1:, 0], k[1:, 1], k[:-1, 1]
    faces = np.concatenate([np.stack([q0, q1, q2], 1), np.stack([q0, q2, q3], 1)])
    m = trimesh.Trimesh(vertices=pts, faces=faces, process=False)
    return _data("wear_legend", "", m, (255, 255, 255, 255))


# --------------------------------------------------------------------------- the mesh cache
# A mesh is a pure function of its inputs (the design, a wear surface) and of the code that
# builds it (this module, combviz.wear.geometry, trimesh's version): a recording of a design
# meshed before reads its meshes from COMBVIZ_CACHE_DIR (or $XDG_CACHE_HOME/combviz)/meshes/
# instead of building them, and never imports trimesh (about 0.5-0.9 s of a warm `combviz run`).
# An entry carries the hash of its bytes: a damaged one is ignored, built again and rewritten
# atomically; inputs that cannot be pickled are built every time; the newest MESH_CACHE_KEEP
# entries are kept.  COMBVIZ_NO_CACHE=1: off.
MESH_CACHE_KEEP = 200


def _mesh_cache_dir():
    from combviz.combustor import install_cache

    return install_cache.cache_dir().parent / "meshes" if install_cache.enabled() else None


def _mesh_code_key() -> str:
    global _MESH_CODE_KEY
    if _MESH_CODE_KEY is None:
        import hashlib
        from importlib import metadata
        from pathlib import Path

        try:
            ver = metadata.version("trimesh")
        except metadata.PackageNotFoundError:
            ver = "-"
        h = hashlib.sha256(f"trimesh {ver} numpy {np.__version__}".encode())
        here = Path(__file__).resolve()
        for f in (here, here.parents[1] / "wear" / "geometry.py"):
            h.update(f.read_bytes())
        _MESH_CODE_KEY = h.hexdigest()
    return _MESH_CODE_KEY


_MESH_CODE_KEY: str | None = None


def _canon(x):
    """A process-independent picture of a mesh's inputs for its key (a pickle is not: a pydantic
    model pickles the set of its fields set, in hash order): models and dataclasses by class
    and fields, arrays by dtype, shape and bytes, sets sorted, floats exactly."""
    import dataclasses

    if x is None or isinstance(x, bool | int | str | bytes):
        return x
    if isinstance(x, float):
        return ("f", float(x).hex())
    if isinstance(x, np.ndarray):
        return ("a", x.dtype.str, x.shape, np.ascontiguousarray(x).tobytes())
    if isinstance(x, np.generic):
        return _canon(x.item())
    if isinstance(x, dict):
        return ("d", sorted(((repr(_canon(k)), _canon(v)) for k, v in x.items())))
    if isinstance(x, list | tuple):
        return (type(x).__name__, [_canon(v) for v in x])
    if isinstance(x, set | frozenset):
        return ("s", sorted(repr(_canon(v)) for v in x))
    if isinstance(x, Surface):  # derived from its wear map alone (combviz.wear.geometry)
        return ("Surface", _canon(x.map))
    if hasattr(x, "__pydantic_fields__"):  # a pydantic model: every field, and its extras
        fields = {k: getattr(x, k) for k in type(x).__pydantic_fields__}
        fields["__extra__"] = getattr(x, "__pydantic_extra__", None)
        fields["__private__"] = getattr(x, "__pydantic_private__", None)
        return ("m", type(x).__module__, type(x).__qualname__, _canon(fields))
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return ("c", type(x).__module__, type(x).__qualname__,
                _canon({f.name: getattr(x, f.name) for f in dataclasses.fields(x)}))
    raise TypeError(f"no mesh-cache key for {type(x).__name__}")


def _cached_build(kind: str, build, *args, **kwargs):
    """``build(*args, **kwargs)``, from the mesh cache when built before under the same key."""
    import hashlib
    import pickle
    from pathlib import Path

    root = _mesh_cache_dir()
    if root is None:
        return build(*args, **kwargs)
    try:
        blob = repr(_canon((kind, args, sorted(kwargs.items())))).encode()
    except TypeError:  # an input of a kind _canon does not know: built every time
        return build(*args, **kwargs)
    key = hashlib.sha256(_mesh_code_key().encode() + blob).hexdigest()[:40]
    path = root / f"{key}.pkl"
    try:
        data = path.read_bytes()
        if len(data) > 32 and hashlib.sha256(data[32:]).digest() == data[:32]:
            return pickle.loads(data[32:])
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError):
        pass  # absent or damaged: built again and rewritten
    out = build(*args, **kwargs)
    try:
        from combviz.fileio import atomic_write

        payload = pickle.dumps(out, protocol=5)
        root.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda tmp: Path(tmp).write_bytes(
            hashlib.sha256(payload).digest() + payload))
        entries = sorted(root.glob("*.pkl"), key=lambda p: p.stat().st_mtime)
        for old in entries[:-MESH_CACHE_KEEP]:
            old.unlink(missing_ok=True)
    except OSError:
        pass  # a cache that cannot be written is skipped
    return out


def body_meshes(design, raw_design: dict | None = None) -> list[MeshData]:
    """Every mesh of the assembly: combustor shells (when the design is a combustor template)
    and each body's contact features (built by ``_body_meshes``, or from the mesh cache)."""
    return _cached_build("body_meshes", _body_meshes, design, raw_design)


def wear_surface_mesh(surface: Surface, *, stride: int = 1
                      ) -> tuple[MeshData, np.ndarray, np.ndarray]:
    """The mesh of a wear map's surface and the map cells its vertices sample
    (``_wear_surface_mesh``, or from the mesh cache)."""
    return _cached_build("wear_surface_mesh", _wear_surface_mesh, surface, stride=stride)


def colour_bar(surface: Surface, *, n: int = 32, gap: float = 0.12, width: float = 0.08
               ) -> MeshData:
    """The colour-legend strip beside a wear map's surface (``_colour_bar``, or from the mesh
    cache)."""
    return _cached_build("colour_bar", _colour_bar, surface, n=n, gap=gap, width=width)
