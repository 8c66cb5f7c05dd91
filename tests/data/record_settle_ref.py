"""Record ``settle_ref_ms9e.json``: the installed state (``combviz.combustor.install.install``,
no cache) of three MS9E designs of ``sessions/stops_sweep.toml``'s span, as the Python settle
loop solved it before the compiled one (``capi.settle_steps``) existed.  Run with the old code:

    python tests/data/record_settle_ref.py tests/data/settle_ref_ms9e.json

The file holds, per design, its overrides and the installed ``settle.initial``,
``settle.initial_joints`` and ``meta.installed`` (JSON: Python's float repr round-trips every
double), and the commit it was recorded from."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

# (stops.fore_aft_clearance_m = stops.lateral_clearance_m, stops.x_m): the sweep's corners and
# middle, so the shims, the contacts that touch and the settle's length differ
DESIGNS = {"tight_fore": (5e-6, 0.06), "middle": (0.1e-3, 0.12), "wide_aft": (0.25e-3, 0.2)}


def design_raw(clearance_m: float, x_m: float) -> tuple[dict, str]:
    from combviz.design.load import builtin_designs, expand_template, read_design_raw, set_by_path

    path = builtin_designs()["ms9e"]
    raw = read_design_raw(path)
    for key in ("stops.fore_aft_clearance_m", "stops.lateral_clearance_m"):
        set_by_path(raw, key, clearance_m, file=path)
    set_by_path(raw, "stops.x_m", x_m, file=path)
    return expand_template(raw, file=path), str(path)


def installed(clearance_m: float, x_m: float) -> dict:
    from combviz.combustor.install import install
    from combviz.fileio import plain

    raw, path = design_raw(clearance_m, x_m)
    out = install(raw, design_file=path)
    return json.loads(json.dumps(plain({"initial": out["settle"]["initial"],
                                        "initial_joints": out["settle"]["initial_joints"],
                                        "installed": out["meta"]["installed"]}),
                                 allow_nan=True))


def main(dest: str) -> None:
    import combviz

    repo = Path(combviz.__file__).resolve().parents[1]  # the code that solved it
    commit = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                            text=True, check=True).stdout.strip()
    ref = {"recorded_from": commit,
           "designs": {name: {"clearance_m": c, "x_m": x, **installed(c, x)}
                       for name, (c, x) in DESIGNS.items()}}
    Path(dest).write_text(json.dumps(ref, indent=1, allow_nan=True) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])
