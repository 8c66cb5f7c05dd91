"""Where the shipped files are: the repository, its assets (``COMBVIZ_ASSETS`` overrides),
the built-in designs and the hardness-temperature tables of assets/materials/.  The bottom
layer: the design models check a material's table name here, the wear reads the tables."""

from __future__ import annotations

import os
from pathlib import Path

from combviz.fileio import MAX_TOML_BYTES, input_file_problem


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


def assets_dir() -> Path:
    env = os.environ.get("COMBVIZ_ASSETS")
    return Path(env) if env else repo_root() / "assets"


def builtin_designs() -> dict[str, Path]:
    d = assets_dir() / "designs"
    return {p.stem: p for p in sorted(d.glob("*.toml"))}


def materials_dir() -> Path:
    return assets_dir() / "materials"


def available_tables() -> list[str]:
    d = materials_dir()
    return sorted(p.stem for p in d.glob("*.toml")) if d.is_dir() else []


def find_table(name: str) -> Path:
    """The file of hardness table ``name`` (a stem in assets/materials/ or a path)."""
    p = Path(name)
    if p.suffix == ".toml" and os.path.lexists(p):
        # stat first: a folder, a device, a FIFO or an oversized file is never opened
        problem = input_file_problem(p, max_bytes=MAX_TOML_BYTES)
        if problem is not None:
            raise ValueError(f"hardness table '{name}' {problem}; expected a TOML table file")
        return p
    cand = materials_dir() / f"{name}.toml"
    if cand.is_file():
        return cand
    raise ValueError(
        f"hardness table '{name}' not found; expected one of {available_tables()} "
        "(assets/materials/*.toml) or a path to a .toml table"
    )
