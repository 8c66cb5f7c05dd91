"""Save the viewer's state as a session file, list and find sessions.  Pure apart from the
atomic write; never touches a path outside the sessions folder."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import tomli_w

from combviz.errors import InputError
from combviz.fileio import atomic_write_text

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def check_name(name: str) -> str:
    """A session name: letters, digits, '_' and '-', starting with a letter or digit, at most
    64 characters (so never a path, a hidden file or '..')."""
    name = (name or "").strip()
    if name.endswith(".toml"):
        name = name[:-5]
    if not NAME_RE.fullmatch(name):
        raise InputError("not a valid session name", key="session name", value=name,
                         expected="1-64 letters, digits, '_' or '-', starting with a letter "
                                  "or digit")
    return name


def session_path(sessions_dir: Path, name: str) -> Path:
    """sessions_dir/<name>.toml, checked to lie inside ``sessions_dir``."""
    name = check_name(name)
    root = Path(sessions_dir).resolve()
    p = (root / f"{name}.toml").resolve()
    if p.parent != root:
        raise InputError("a session must be saved in the sessions folder", value=str(p),
                         expected=str(root))
    return p


def list_sessions(sessions_dir: Path) -> list[str]:
    """Names of the session files in ``sessions_dir`` (not hidden or temporary ones)."""
    d = Path(sessions_dir)
    if not d.is_dir():
        return []
    return sorted(p.stem for p in d.glob("*.toml") if NAME_RE.fullmatch(p.stem))


def design_reference(design_path: Path, sessions_dir: Path) -> str:
    """How a session in ``sessions_dir`` names its design: a built-in design by name, else a
    path relative to the sessions folder."""
    from combviz.design.load import builtin_designs

    design_path = Path(design_path).resolve()
    for name, p in builtin_designs().items():
        if p.resolve() == design_path:
            return name
    return os.path.relpath(design_path, Path(sessions_dir).resolve())


def merged_overrides(base_overrides: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    """``extra`` over ``base_overrides``: a base key under (or equal to) an extra key path is
    dropped, so a whole list set by the viewer replaces the base's item overrides."""
    out = {k: v for k, v in base_overrides.items()
           if not any(k == e or k.startswith(e + ".") for e in extra)}
    out.update(extra)
    return out


def session_text(*, name: str, design: str, overrides: dict[str, Any], run: dict[str, Any],
                 description: str = "", note: str = "") -> str:
    data: dict[str, Any] = {"name": name}
    if description:
        data["description"] = description
    data["design"] = design
    if run:
        data["run"] = dict(run)
    data["overrides"] = dict(overrides)
    head = f"# {note}\n" if note else ""
    return head + tomli_w.dumps(data)


# the first line of a session the browser saved (simthread's note): only such a file is
# replaced by a later save with "overwrite" ticked
SAVED_HEAD = "# Saved by `combviz serve`"


def save_session(sessions_dir: Path, name: str, text: str, *, overwrite: bool = False) -> Path:
    """Write ``text`` atomically to sessions_dir/<name>.toml; refuses to replace an existing
    file unless ``overwrite``, and even then one the browser did not write (its first line is
    not :data:`SAVED_HEAD`: a hand-written or calibrated session, a link) or one holding a
    ``[calibration]`` block (read-only here)."""
    p = session_path(sessions_dir, name)
    link = Path(sessions_dir).resolve() / f"{check_name(name)}.toml"
    if link.is_symlink():
        raise InputError("a session of that name is a symbolic link: it is not replaced",
                         file=str(link), expected="another name")
    if p.exists():
        if not overwrite:
            raise InputError("a session of that name exists (tick 'overwrite' to replace it)",
                             file=str(p))
        try:
            old = p.read_text(encoding="utf-8", errors="replace")
        except OSError as exc:
            raise InputError(f"cannot read the session there: {exc.strerror or exc}",
                             file=str(p)) from None
        if _calibrated(old):
            raise InputError("a calibrated session (it has a [calibration] block) is read-only "
                             "here: it is not replaced", file=str(p),
                             expected="another name")
        if not old.startswith(SAVED_HEAD):
            raise InputError("this session was not saved from the browser: it is not replaced",
                             file=str(p), expected="another name")
    atomic_write_text(p, text)
    return p


def _calibrated(text: str) -> bool:
    import tomllib

    try:
        return "calibration" in tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return bool(re.search(r"(?m)^\s*\[\s*calibration\b", text))


def session_overrides(loaded) -> dict[str, Any]:
    """A loaded session's overrides as load_session applied them: those of the sessions it
    takes them from (``overrides_from``, recursively), then its own."""
    from combviz.design.load import resolve_overrides

    if loaded.path is None:
        return {}
    return resolve_overrides(Path(loaded.path), loaded.session)[0]
