"""Read design and session files (TOML), apply overrides, and turn every problem into one
InputError naming the file, key path, value and what was expected."""

from __future__ import annotations

import copy
import os
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from combviz.errors import InputError
from combviz.spec.model import Design, Run, Strict


def repo_root() -> Path:
    return Path(__file__).resolve().parents[2]


def assets_dir() -> Path:
    env = os.environ.get("COMBVIZ_ASSETS")
    return Path(env) if env else repo_root() / "assets"


def builtin_designs() -> dict[str, Path]:
    d = assets_dir() / "designs"
    return {p.stem: p for p in sorted(d.glob("*.toml"))}


def read_toml(path: Path) -> dict[str, Any]:
    path = Path(path)
    if not path.exists():
        raise InputError("file not found", file=str(path), expected="an existing TOML file")
    if path.is_dir():
        raise InputError("is a folder", file=str(path), expected="a TOML file")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc})", file=str(path)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        line = int(m.group(1)) if m else None
        raise InputError(
            f"not valid TOML: {exc}", file=str(path), line=line, expected="TOML syntax"
        ) from None


def _clean_loc(loc: tuple) -> list[str | int]:
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, int):
            out.append(part)
        elif isinstance(part, str) and not (
            "[" in part or part.startswith("function-") or part in {"float", "int", "str", "list", "tuple", "none", "bool", "dict"}
            or part.startswith("tuple") or part.startswith("list")
        ):
            out.append(part)
    return out


def _key_path(parts: list[str | int]) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else (("." if s else "") + p)
    return s


def _find_line(text: str, key: str) -> int | None:
    last = key.split(".")[-1].split("[")[0]
    if not last:
        return None
    pat = re.compile(rf'^\s*"?{re.escape(last)}"?\s*=|\[\s*[\w."]*{re.escape(last)}"?\s*\]')
    for i, line in enumerate(text.splitlines(), 1):
        if pat.search(line):
            return i
    return None


def validation_to_input_error(
    exc: ValidationError, *, file: Path, prefix: str = "", overrides: dict | None = None,
    session_file: Path | None = None,
) -> InputError:
    """The first error of a pydantic ValidationError as one InputError."""
    errs = exc.errors(include_url=False)
    # prefer the most specific error (longest location) among those at the first location: for
    # a value that may be one number or a list, a bad list item is more telling than "not a number"
    head = _clean_loc(errs[0]["loc"])
    same = [e for e in errs if _clean_loc(e["loc"])[:len(head)] == head]
    first = max(same, key=lambda e: len(_clean_loc(e["loc"])))
    parts = _clean_loc(first["loc"])
    key = _key_path(parts)
    if prefix:
        key = f"{prefix}.{key}" if key else prefix
    msg = first["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    etype = first["type"]
    value = first.get("input")
    expected = None
    if etype == "extra_forbidden":
        msg = "unknown key"
        value = None
        expected = "one of the documented keys (check spelling; see README 'Design files')"
    elif etype == "missing":
        msg = "required key is missing"
        value = None
    if isinstance(value, dict | list) and len(repr(value)) > 120:
        value = None
    where = file
    if overrides and session_file is not None:
        for ok in overrides:
            inside = key.startswith((ok + ".", ok + "["))  # an item of the overridden value
            if key == ok or inside or ok.startswith(key + ".") and etype != "missing":
                where = session_file
                if key == ok or inside:
                    key = f"overrides.\"{ok}\"{key[len(ok):]}"
                break
    line = None
    try:
        line = _find_line(Path(where).read_text(encoding="utf-8"), key) if key else None
    except OSError:
        pass
    return InputError(msg, file=str(where), key=key or None, value=value, expected=expected, line=line)


def expand_template(raw: dict[str, Any], *, file: Path, overrides: dict | None = None,
                    session_file: Path | None = None) -> dict[str, Any]:
    """A template design (``template = "combustor"``) becomes a generic design dict."""
    template = raw.get("template")
    if template is None:
        return raw
    if template != "combustor":
        raise InputError("unknown template", file=str(file), key="template", value=template,
                         expected="'combustor' (or no template for a generic design)")
    from combviz.combustor.build import build_design
    from combviz.combustor.spec import CombustorSpec

    try:
        spec = CombustorSpec.model_validate(raw)
    except ValidationError as exc:
        raise validation_to_input_error(
            exc, file=file, overrides=overrides, session_file=session_file
        ) from None
    try:
        return build_design(spec)
    except ValueError as exc:
        raise InputError(str(exc), file=str(file)) from None


def load_design_dict(raw: dict[str, Any], *, file: Path, overrides: dict | None = None,
                     session_file: Path | None = None, install: bool = True) -> Design:
    """The validated design.  A combustor that starts installed is settled here (a second or
    so); ``install=False`` only validates, for callers that check values and run nothing."""
    generated = raw.get("template") is not None
    raw = expand_template(raw, file=file, overrides=overrides, session_file=session_file)
    try:
        design = Design.model_validate(raw)
        if install and generated and raw.get("meta", {}).get("start") == "installed":
            from combviz.combustor.install import install

            design = Design.model_validate(install(raw, design_file=str(file)))
        return design
    except ValidationError as exc:
        err = validation_to_input_error(
            exc, file=file, overrides=overrides, session_file=session_file
        )
        if generated:
            err = InputError(f"{err.detail} (in the design generated from this {raw.get('meta', {}).get('template', '')} file)",
                             file=str(file), key=err.key, value=err.value, expected=err.expected)
        raise err from None


def resolve_design_path(name_or_path: str, *, relative_to: Path | None = None) -> Path:
    builtins = builtin_designs()
    if name_or_path in builtins:
        return builtins[name_or_path]
    p = Path(name_or_path)
    if not p.is_absolute() and relative_to is not None:
        cand = relative_to / p
        if cand.exists():
            return cand
    return p


def deep_merge(base: dict, top: dict) -> dict:
    """``top`` over ``base``: tables merge key by key, every other value replaces."""
    out = copy.deepcopy(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def read_design_raw(path: Path, _seen: tuple = ()) -> dict[str, Any]:
    """A design file's raw dict, with ``extends = "base"`` resolved (the file's tables merged
    over the base design's, so a derived design states only what it changes)."""
    raw = read_toml(path)
    base_name = raw.get("extends")
    if base_name is None:
        _resolve_csv_paths(raw, path.parent)
        return raw
    if not isinstance(base_name, str):
        raise InputError("expected a design name or path", file=str(path), key="extends", value=base_name)
    base_path = resolve_design_path(base_name, relative_to=path.parent)
    if not base_path.exists():
        raise InputError("base design not found", file=str(path), key="extends", value=base_name,
                         expected=f"a built-in design {sorted(builtin_designs())} or a path")
    if base_path.resolve() in _seen:
        raise InputError("designs extend each other in a loop", file=str(path), key="extends",
                         value=base_name)
    base = read_design_raw(base_path, (*_seen, path.resolve()))
    top = {k: v for k, v in raw.items() if k != "extends"}
    _resolve_csv_paths(top, path.parent)
    return deep_merge(base, top)


def load_design(path_or_name: str | Path, *, install: bool = True
                ) -> tuple[Design, dict[str, Any], Path]:
    """Load a design file (or a built-in design by name); returns (design, raw dict, path)."""
    path = resolve_design_path(str(path_or_name))
    if not path.exists():
        raise InputError(
            "no such design file or built-in design",
            file=str(path_or_name),
            expected=f"a path to a design TOML or one of {sorted(builtin_designs())}",
        )
    raw = read_design_raw(path)
    return load_design_dict(raw, file=path, install=install), raw, path


def _resolve_csv_paths(raw: dict, base: Path) -> None:
    for ld in (raw.get("loads") or {}).values():
        if isinstance(ld, dict) and isinstance(ld.get("csv"), dict):
            f = ld["csv"].get("file")
            if isinstance(f, str) and not Path(f).is_absolute():
                ld["csv"]["file"] = str((base / f).resolve())


def set_by_path(raw: dict, key: str, value: Any, *, file: Path) -> None:
    """Set raw[key path] = value; every table on the way must exist (the last key may be new)."""
    parts = key.split(".")
    node: Any = raw
    for i, part in enumerate(parts[:-1]):
        nxt = None
        if isinstance(node, dict) and part in node:
            nxt = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            nxt = node[int(part)]
        if not isinstance(nxt, dict | list):
            upto = ".".join(parts[: i + 1])
            raise InputError(
                f"override path '{key}' does not exist in the design (no table '{upto}')",
                file=str(file), key=f"overrides.\"{key}\"",
                expected="a key path of the design, e.g. 'bodies.liner.mass_kg'",
            )
        node = nxt
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise InputError(f"override index '{last}' is out of range", file=str(file),
                             key=f"overrides.\"{key}\"")
        node[int(last)] = value
    else:
        node[last] = value


class Session(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    name: str = ""
    description: str = ""
    design: str
    overrides: dict[str, Any] = Field(default_factory=dict)
    # sessions (relative paths) whose overrides apply first: e.g. the MS9E-U baseline takes the
    # calibrated MS9E values this way, so the two can never drift apart
    overrides_from: list[str] = Field(default_factory=list)
    run: dict[str, Any] = Field(default_factory=dict)
    output_dir: str | None = None
    calibration: dict[str, Any] | None = None  # written by `combviz calibrate`: how it was fitted


class LoadedSession(Strict):
    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)
    path: Path | None
    design_path: Path
    design: Design
    raw_design: dict
    session: Session

    @property
    def run(self) -> Run:
        return self.design.run

    @property
    def name(self) -> str:
        if self.session.name:
            return self.session.name
        return self.path.stem if self.path else self.design_path.stem


def overrides_from_sessions(path: Path, sess: Session) -> list[tuple[Path, Session]]:
    """The sessions named by ``sess.overrides_from`` (relative to the folder of ``path``, the
    file ``sess`` was read from), validated, in the order their overrides apply (before the
    session's own).  Everything a session takes from another (its overrides, its calibration
    ensemble) is found through this one function."""
    out = []
    for inc in sess.overrides_from:
        ipath = (path.parent / inc) if not Path(inc).is_absolute() else Path(inc)
        if not ipath.exists():
            raise InputError("session not found", file=str(path), key="overrides_from", value=inc,
                             expected="a session file (relative to this session)")
        try:
            other = Session.model_validate(read_toml(ipath))
        except ValidationError as exc:
            raise validation_to_input_error(exc, file=ipath) from None
        out.append((ipath, other))
    return out


def load_session(path: str | Path, *, install: bool = True) -> LoadedSession:
    """Load a session (or, if the file is a design, a session of that design with defaults).
    ``install=False``: validate only, without settling a combustor to its installed state."""
    path = Path(path)
    raw = read_toml(path)
    if "bodies" in raw or "template" in raw:  # a design file given directly
        design, rawd, dpath = load_design(path, install=install)
        return LoadedSession(path=None, design_path=dpath, design=design, raw_design=rawd,
                             session=Session(design=str(dpath)))
    try:
        sess = Session.model_validate(raw)
    except ValidationError as exc:
        raise validation_to_input_error(exc, file=path) from None
    dpath = resolve_design_path(sess.design, relative_to=path.parent)
    if not dpath.exists():
        raise InputError(
            "design not found", file=str(path), key="design", value=sess.design,
            expected=f"a built-in design {sorted(builtin_designs())} or a path relative to the session",
        )
    rawd = copy.deepcopy(read_design_raw(dpath))
    overrides: dict[str, Any] = {}
    for _, other in overrides_from_sessions(path, sess):
        overrides.update(other.overrides)
    overrides.update(sess.overrides)
    for key, value in overrides.items():
        set_by_path(rawd, key, value, file=path)
    if sess.run:
        run = dict(rawd.get("run") or {})
        run.update(sess.run)
        rawd["run"] = run
    ov = {**overrides, **{f"run.{k}": v for k, v in sess.run.items()}}
    design = load_design_dict(rawd, file=dpath, overrides=ov, session_file=path, install=install)
    return LoadedSession(path=path, design_path=dpath, design=design, raw_design=rawd, session=sess)
