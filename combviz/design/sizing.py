"""Size a design before anything is built: its bodies, joint degrees of freedom, links per
PyBullet multibody, contacts (patterns expanded) and wear-map cells counted from the raw
design dict, then the memory and time a run of the validated design needs (the mobility
measurement, PyBullet's step, the sampled time series), each held to a documented limit
(docs/reference/limits.md).  Counting reads the dict only: a 100,000-body design is refused in
milliseconds instead of validating for a minute and sticking inside PyBullet."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

# ---- the limits (docs/reference/limits.md); each message names the key to change
MAX_BODIES = 1_000
MAX_JOINT_DOFS = 3_000
MAX_CONTACTS = 100_000
MAX_MAP_CELLS = 20_000_000  # wear-map cells over all contacts (one 512 x 512 map is 262,144)
MAX_LINKS_PER_TREE = 127  # PyBullet's multibody: a 128th link is "Joint index out-of-range"
MAX_RUN_BYTES = 4 * 10**9  # the estimated memory of a run (or of building the design)

# ---- what the estimate charges (measured on PyBullet 3.2 DIRECT, simple broadphase, this
# machine class; rough by design: the limits sit far from the designs combviz ships)
PYBULLET_STEP_S_PER_BODY_PAIR = 1.6e-8  # 3,000 free bodies: 0.11 s a step, 10,000: 1.6 s
BYTES_PER_BODY = 12_000  # PyBullet's body and its saved state, the validated model
BYTES_PER_CONTACT = 8_000  # the validated contact model, its kernel rows and outputs
BYTES_PER_MAP_CELL = 40  # wear maps: depth, load and slip accumulators per cell

_DOFS = {"fixed": 0, "pin": 1, "slider": 1, "cylindrical": 2, "universal": 2, "planar": 3,
         "spherical": 3}
_LINKS = {"fixed": 1, "pin": 1, "slider": 1, "cylindrical": 2, "universal": 2, "planar": 3,
          "spherical": 3}


@dataclass(frozen=True)
class Over:
    """A limit a design passes: what, the estimate, the limit and the key path to change."""

    what: str
    key: str
    expected: str


def _table(raw: dict, name: str) -> dict:
    t = raw.get(name)
    return t if isinstance(t, dict) else {}


def _int(v: Any, default: int) -> int:
    return v if isinstance(v, int) and not isinstance(v, bool) else default


def _copies(c: Any) -> int:
    """How many contacts a raw contact table stands for (a pattern's count, else 1)."""
    if isinstance(c, dict) and isinstance(c.get("pattern"), dict):
        return max(1, _int(c["pattern"].get("count"), 1))
    return 1


def _cells(c: Any) -> int:
    if not isinstance(c, dict) or not isinstance(c.get("wear"), dict):
        return 0
    m = c["wear"].get("map")
    if not isinstance(m, dict):
        return 0
    cells = m.get("cells", (41, 41))
    if isinstance(cells, list | tuple) and len(cells) == 2:
        return _int(cells[0], 41) * _int(cells[1], 41)
    return 41 * 41


def _joint_links(j: Any) -> tuple[int, int]:
    """(PyBullet links, degrees of freedom) of a raw joint table."""
    if not isinstance(j, dict):
        return 1, 0
    if j.get("type") == "chain":
        n = len(j.get("chain")) if isinstance(j.get("chain"), list) else 1
        return max(1, n), n
    t = j.get("type", "pin")
    if not isinstance(t, str):  # a table, a list: the validation's to refuse
        return 1, 0
    return _LINKS.get(t, 1), _DOFS.get(t, 1)


def _fmt(n: float) -> str:
    if isinstance(n, int):  # a count may be any integer TOML holds (10**400: no float)
        return f"{n:,}" if n < 10**15 else f"more than 10^{len(str(n)) - 1}"
    return f"{n:,.0f}"


def _bytes(b: float) -> str:
    for unit, f in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{b / 1e3:.3g} kB"


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.2g} s"
    if s < 7200:
        return f"{s / 60:.3g} min"
    return f"{s / 3600:.3g} h"


def counts(raw: dict) -> dict[str, int]:
    """Bodies, joint DOFs, contacts (patterns expanded), wear-map cells and the links of the
    largest joint tree of a raw (template-expanded) design dict; nothing is validated."""
    bodies = _table(raw, "bodies")
    joints = _table(raw, "joints")
    contacts = _table(raw, "contacts")
    dofs = 0
    links_under: dict[str, int] = {}
    parent_of: dict[str, str] = {}
    for j in joints.values():
        nl, nd = _joint_links(j)
        dofs += nd
        if isinstance(j, dict) and isinstance(j.get("child"), str):
            links_under[j["child"]] = nl
            if isinstance(j.get("parent"), str):
                parent_of[j["child"]] = j["parent"]
    # the links of each tree: a child's links go to the root its parents lead to (a loop is
    # the validation's to refuse: followed at most len(joints) steps)
    tree: dict[str, int] = {}
    for child, nl in links_under.items():
        root, steps = child, 0
        while root in parent_of and steps <= len(parent_of):
            root, steps = parent_of[root], steps + 1
        tree[root] = tree.get(root, 0) + nl
    biggest = max(tree.items(), key=lambda kv: kv[1], default=("", 0))
    return {
        "bodies": len(bodies), "joint_dofs": dofs, "contacts": sum(map(_copies,
                                                                         contacts.values())),
        "map_cells": sum(_copies(c) * _cells(c) for c in contacts.values()),
        "tree_links": biggest[1], "tree_root": biggest[0],
        "springs": len(_table(raw, "springs")),
    }


def _largest_pattern(raw: dict) -> str:
    contacts = _table(raw, "contacts")
    name = max(contacts, key=lambda k: _copies(contacts[k]), default=None)
    if name is not None and _copies(contacts[name]) > 1:
        return f"contacts.{name}.pattern.count"
    return "contacts"


def mobility_rows(n_bodies: int, n_dofs: int) -> int:
    """The rows of the friction solve's mobility (engine.sim: 6 a body, 1 a joint DOF)."""
    return 6 * n_bodies + n_dofs


def build_estimate(n_bodies: int, n_dofs: int, n_contacts: int, map_cells: int
                   ) -> tuple[float, float, float]:
    """(bytes, seconds to build and measure, seconds of PyBullet a step) of a world: the dense
    mobility matrix (rows x rows, three copies while it is symmetrized), one PyBullet step per
    row to measure it (the simple broadphase's step grows with the square of the bodies)."""
    # an estimate: counts past 1e15 (any integer TOML holds) are taken as 1e15, which keeps the
    # float arithmetic finite and is past every limit anyway
    n_bodies, n_dofs, n_contacts, map_cells = (min(int(v), 10**15) for v in (
        n_bodies, n_dofs, n_contacts, map_cells))
    rows = mobility_rows(n_bodies, n_dofs)
    step_s = PYBULLET_STEP_S_PER_BODY_PAIR * n_bodies ** 2
    mem = (24.0 * rows ** 2 + BYTES_PER_BODY * n_bodies + BYTES_PER_CONTACT * n_contacts
           + BYTES_PER_MAP_CELL * map_cells)
    return mem, (rows + 3) * step_s, step_s


def check_counts(raw: dict) -> Over | None:
    """The first limit a raw design dict passes, or None; counting only (milliseconds)."""
    n = counts(raw)
    mem, build_s, step_s = build_estimate(n["bodies"], n["joint_dofs"], n["contacts"],
                                          n["map_cells"])
    est = (f"building it would take ~{_bytes(mem)} and "
           f"{'under a second' if build_s < 1 else '~' + _duration(build_s)} "
           f"(PyBullet {'under a millisecond' if step_s < 1e-3 else '~' + _duration(step_s)}"
           " a step)")
    if n["bodies"] > MAX_BODIES:
        return Over(f"the design has {_fmt(n['bodies'])} bodies, more than the "
                    f"{_fmt(MAX_BODIES)} combviz builds; {est}", "bodies",
                    f"at most {_fmt(MAX_BODIES)} bodies (docs/reference/limits.md)")
    if n["joint_dofs"] > MAX_JOINT_DOFS:
        return Over(f"the joints have {_fmt(n['joint_dofs'])} degrees of freedom, more than "
                    f"{_fmt(MAX_JOINT_DOFS)}; {est}", "joints",
                    f"at most {_fmt(MAX_JOINT_DOFS)} joint degrees of freedom")
    if n["tree_links"] > MAX_LINKS_PER_TREE:
        return Over(f"the joints below '{n['tree_root']}' make one PyBullet multibody of "
                    f"{_fmt(n['tree_links'])} links, more than PyBullet's "
                    f"{MAX_LINKS_PER_TREE}", "joints",
                    f"at most {MAX_LINKS_PER_TREE} links (joint degrees of freedom, a fixed "
                    "joint one) below one root body or the ground")
    if n["contacts"] > MAX_CONTACTS:
        return Over(f"the design has {_fmt(n['contacts'])} contacts (patterns expanded), more "
                    f"than {_fmt(MAX_CONTACTS)}; {est}", _largest_pattern(raw),
                    f"at most {_fmt(MAX_CONTACTS)} contacts (docs/reference/limits.md)")
    if n["map_cells"] > MAX_MAP_CELLS:
        return Over(f"the wear maps have {_fmt(n['map_cells'])} cells (patterns expanded), "
                    f"more than {_fmt(MAX_MAP_CELLS)}", _largest_pattern(raw),
                    f"at most {_fmt(MAX_MAP_CELLS)} wear-map cells in all (fewer 'cells')")
    if mem > MAX_RUN_BYTES:
        return Over(f"building the design would take ~{_bytes(mem)}, more than the "
                    f"{_bytes(MAX_RUN_BYTES)} combviz allows; {est}", "bodies",
                    f"an estimate of at most {_bytes(MAX_RUN_BYTES)} (fewer bodies or "
                    "contacts)")
    return None


def run_estimate(n_bodies: int, n_dofs: int, n_contacts: int, map_cells: int, *,
                 n_loads: int, n_accels: int, steps: int, every: int) -> tuple[float, float]:
    """(bytes, seconds of PyBullet) of a run of ``steps`` steps sampled every ``every``: the
    world (build_estimate) and the sampled time series (engine.sim: per sample 13 values a
    body, 28 a contact, one a load and an accelerometer)."""
    mem, build_s, step_s = build_estimate(n_bodies, n_dofs, n_contacts, map_cells)
    samples = steps // max(1, every) + 1
    series = 8.0 * samples * (13 * (n_bodies + 1) + 28 * n_contacts + n_loads + n_accels + 1)
    return mem + series, build_s + steps * step_s


def check_run(n: dict[str, int], *, n_loads: int, n_accels: int, duration_s: float,
              dt_s: float, sample_rate_hz: float) -> Over | None:
    """The run's memory against MAX_RUN_BYTES (the time series grows with duration x sample
    rate x contacts); None when it fits."""
    steps = int(round(duration_s / dt_s))
    every = max(1, int(round(1.0 / (sample_rate_hz * dt_s)))) if sample_rate_hz > 0 else 1
    mem, run_s = run_estimate(n["bodies"], n["joint_dofs"], n["contacts"], n["map_cells"],
                              n_loads=n_loads, n_accels=n_accels, steps=steps, every=every)
    if mem <= MAX_RUN_BYTES or not math.isfinite(mem):
        return None
    samples = steps // every + 1
    return Over(f"a run of {_fmt(steps)} steps sampled {_fmt(samples)} times over "
                f"{_fmt(n['contacts'])} contacts and {_fmt(n['bodies'])} bodies would take "
                f"~{_bytes(mem)}, more than the {_bytes(MAX_RUN_BYTES)} combviz allows",
                "run.duration_s",
                f"a run of at most {_bytes(MAX_RUN_BYTES)}: a shorter duration_s, a lower "
                "sample_rate_hz or fewer contacts")


def design_counts(design) -> dict[str, int]:
    """counts() of a validated Design (a template already expanded)."""
    raw = {"bodies": dict.fromkeys(design.bodies, {}),
           "joints": {k: {"type": j.type, "chain": list(j.chain), "parent": j.parent,
                          "child": j.child} for k, j in design.joints.items()},
           "contacts": {k: ({"wear": {"map": {"cells": list(c.wear.map.cells)}}}
                            if c.wear is not None and c.wear.map is not None else {})
                        for k, c in design.contacts.items()},
           "springs": dict.fromkeys(design.springs, {})}
    return counts(raw)


def summary_line(design, *, sample_rate_hz: float) -> str:
    """What `combviz check` says of a design's size: the build's and the run's estimates."""
    n = design_counts(design)
    run = design.run
    steps = int(round(run.duration_s / run.dt_s))
    every = max(1, int(round(1.0 / (sample_rate_hz * run.dt_s))))
    mem_b, build_s, step_s = build_estimate(n["bodies"], n["joint_dofs"], n["contacts"],
                                            n["map_cells"])
    mem_r, _ = run_estimate(n["bodies"], n["joint_dofs"], n["contacts"], n["map_cells"],
                            n_loads=len(design.loads), n_accels=len(design.accelerometers),
                            steps=steps, every=every)
    took = "under a second" if build_s < 1 else f"~{_duration(build_s)}"
    return (f"size: ~{_bytes(mem_b)} and {took} to build, ~{_bytes(mem_r)} for "
            f"the run (limits {_bytes(MAX_RUN_BYTES)}, {_fmt(MAX_BODIES)} bodies, "
            f"{_fmt(MAX_CONTACTS)} contacts)")
