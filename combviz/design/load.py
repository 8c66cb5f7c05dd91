"""Read design and session files (TOML), apply overrides, and turn every problem into one
InputError naming the file, key path, value and what was expected."""

from __future__ import annotations

import copy
import difflib
import os
import re
import tomllib
import typing
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from combviz.design.assets import assets_dir, builtin_designs, repo_root  # noqa: F401
from combviz.design.model import Design, Run, Strict
from combviz import fileio
from combviz.design import sizing
from combviz.errors import InputError


# the largest input file read: designs and sessions are kilobytes, a calibrated session with
# its ensemble some tens of kilobytes (a study may list many levels: the general limit)
MAX_TOML_BYTES = fileio.MAX_TOML_BYTES
# a design or a session: the largest combviz ships is 28 kB and a design of MAX_BODIES bodies
# takes some 200 kB, so a design file of many megabytes is refused before it is parsed
# (tomllib takes seconds for 8 MB: a 100,000-body design)
MAX_DESIGN_BYTES = 2 * 10**6


def read_toml(path: Path, *, max_bytes: int = MAX_TOML_BYTES) -> dict[str, Any]:
    path = Path(path)
    # stat first (combviz.fileio): a folder, a device or a pipe (/dev/zero would be read
    # forever, a FIFO blocks its reader) or an oversized file is refused before it is opened
    problem = fileio.input_file_problem(path, max_bytes=max_bytes)
    if problem is not None:
        what = "TOML file" if max_bytes == MAX_TOML_BYTES else "design or session file"
        raise InputError(problem, file=str(path),
                         expected=f"an existing {what} of at most {max_bytes / 10**6:g} MB")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file ({exc})", file=str(path)) from None
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        line = int(m.group(1)) if m else None
        raise InputError(
            f"not valid TOML: {exc}", file=str(path), line=line, expected="TOML syntax"
        ) from None
    except RecursionError:  # tomllib reads nested arrays and tables recursively
        raise InputError("arrays or tables nested too deep to read", file=str(path),
                         expected=f"a design or session nested at most {MAX_TOML_DEPTH} deep"
                         ) from None
    except ValueError as exc:  # an integer of more than 4300 digits (int()'s limit)
        raise InputError(f"not valid TOML: {exc}", file=str(path),
                         expected="numbers of at most 308 digits") from None
    deep = _nesting_past(raw, MAX_TOML_DEPTH)
    if deep is not None:
        raise InputError(f"arrays or tables nested more than {MAX_TOML_DEPTH} deep (at '{deep}')",
                         file=str(path),
                         expected=f"a design or session nested at most {MAX_TOML_DEPTH} deep")
    return raw


# the deepest nesting of tables and arrays a design or session may have: the deepest in combviz's
# own files is 6 (sessions/ms9e_baseline.toml); later steps (validation, overrides,
# copies) recurse too, so depth is bounded where the file is read
MAX_TOML_DEPTH = 32


def _nesting_past(obj, limit: int) -> str | None:
    """The key path of the first value nested deeper than ``limit``, or None (no recursion)."""
    stack = [(obj, 0, "")]
    while stack:
        v, d, where = stack.pop()
        if d > limit:
            return where or "(top)"
        if isinstance(v, dict):
            stack.extend((x, d + 1, f"{where}.{k}" if where else str(k)) for k, x in v.items())
        elif isinstance(v, list):
            stack.extend((x, d + 1, f"{where}[{i}]") for i, x in enumerate(v))
    return None


def _clean_loc(loc: tuple) -> list[str | int]:
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, int):
            out.append(part)
        elif isinstance(part, str) and not (
            "[" in part or part.startswith(("function-", "constrained-", "tuple", "list"))
            or part in {"float", "int", "str", "list", "tuple", "none", "bool", "dict"}
        ):
            out.append(part)
    return out


def _key_path(parts: list[str | int]) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else (("." if s else "") + p)
    return s


_BARE = r"[A-Za-z0-9_-]+"
_QUOTED = r'"(?:[^"\\]|\\.)*"' + r"|'[^']*'"
_KEY = rf"(?:{_BARE}|{_QUOTED})"
_DOTTED = rf"{_KEY}(?:\s*\.\s*{_KEY})*"
_HEADER = re.compile(rf"^\s*(\[\[?)\s*({_DOTTED})\s*\]\]?\s*(?:#.*)?$")
_KEYVAL = re.compile(rf"^\s*({_DOTTED})\s*=(.*)$")
_PART = re.compile(_KEY)
_ML_QUOTES = ('"' * 3, "'" * 3)


def _split_dotted(text: str) -> list[str]:
    out = []
    for m in _PART.finditer(text):
        k = m.group(0)
        out.append(k[1:-1] if k[0] in "\"'" else k)
    return out


def _open_brackets(value: str, state: dict) -> None:
    """Track, across lines, whether a value continues (an open array or a multi-line string)."""
    i = 0
    while i < len(value):
        ml = state.get("ml")
        if ml:
            end = value.find(ml, i)
            if end < 0:
                return
            state["ml"] = None
            i = end + 3
            continue
        c = value[i]
        if value.startswith(_ML_QUOTES, i):
            state["ml"] = value[i:i + 3]
            i += 3
        elif c in "\"'":
            end = value.find(c, i + 1)
            while c == '"' and end > 0 and value[end - 1] == "\\":
                end = value.find(c, end + 1)
            i = len(value) if end < 0 else end + 1
        elif c == "#":
            return
        else:
            state["depth"] += (c in "[{") - (c in "]}")
            i += 1


def find_line(text: str, parts: list[str | int]) -> int | None:
    """The line (1-based) of ``text`` (TOML) that sets the key path ``parts``, or else the
    line of its nearest enclosing key or table as written (``[run]`` then ``dt_s = ...``,
    ``run.dt_s = ...``, ``run = { dt_s = ... }``, ``[[harmonics]]`` items, quoted keys such as
    ``"run.dt_s"`` under ``[overrides]``).  tomllib keeps no positions: this scans the text."""
    target = list(parts)
    table: list[str | int] = []
    counts: dict[tuple, int] = {}
    state = {"depth": 0, "ml": None}
    best, best_len = None, 0
    for n, line in enumerate(text.splitlines(), 1):
        if state["depth"] > 0 or state["ml"]:
            _open_brackets(line, state)
            continue
        m = _HEADER.match(line)
        if m:
            path = _split_dotted(m.group(2))
            if m.group(1) == "[[":
                counts[tuple(path)] = counts.get(tuple(path), -1) + 1
                table = [*path, counts[tuple(path)]]
            else:
                table = list(path)
            full = table
        else:
            m = _KEYVAL.match(line)
            if not m:
                continue
            full = [*table, *_split_dotted(m.group(1))]
            _open_brackets(m.group(2), state)
        k = len(full)
        if k > best_len and target[:k] == full:
            best, best_len = n, k
            if k == len(target):
                break
    return best


def _written(parts: list[str | int]) -> str:
    """A key path as TOML writes it: a key with dots or other characters quoted."""
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            q = p if re.fullmatch(_BARE, p) else '"' + p.replace('"', '\\"') + '"'
            out += ("." if out else "") + q
    return out


def _line_in(file: Path | str, parts: list[str | int]) -> int | None:
    try:
        return find_line(Path(file).read_text(encoding="utf-8"), parts) if parts else None
    except (OSError, UnicodeDecodeError):
        return None


def allowed_keys(model: type[BaseModel] | None, parts: list[str | int]) -> list[str]:
    """The keys a model accepts at the table ``parts`` (descending through nested models,
    dicts of models and lists of models); [] when that is not a model's table."""
    node: Any = model
    i = 0
    while True:
        while True:  # unwrap Optional / unions / containers down to a model
            origin = typing.get_origin(node)
            args = [a for a in typing.get_args(node) if a is not type(None)]
            if origin is None or not args:
                break
            if origin is dict:
                if i >= len(parts):
                    return []
                node, i = args[-1], i + 1
            elif origin in (list, tuple):
                if i >= len(parts):
                    return []
                node, i = args[0], i + 1
            elif origin is typing.Annotated:
                node = args[0]
            else:
                models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
                node = models[0] if models else args[0]
        if not (isinstance(node, type) and issubclass(node, BaseModel)):
            return []
        if i >= len(parts):
            return list(node.model_fields)
        f = node.model_fields.get(str(parts[i]))
        if f is None:
            return []
        node, i = f.annotation, i + 1


def did_you_mean(word: str, allowed) -> str:
    """' (did you mean 'x'?)' for a near miss among ``allowed``, else ''."""
    close = difflib.get_close_matches(str(word), [str(a) for a in allowed], n=2, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(f"'{c}'" for c in close) + "?)"


# a model-level check (no field location) names its key first: "misalignment.x_m = ...",
# "contacts.a.materials names ...", "loads.k.body: ..."
_LEADING_KEY = re.compile(r"^([A-Za-z_]\w*(?:\.[\w-]+)+)(?:\[(\d+)\])?(?: = |: | names )")
_TYPE_ONLY = ("_type", "_parsing", "union_tag_invalid")


def validation_to_input_error(
    exc: ValidationError, *, file: Path, prefix: str = "",
    origins: dict[str, tuple[Path, list]] | None = None, model: type[BaseModel] | None = None,
) -> InputError:
    """The first error of a pydantic ValidationError as one InputError: the file and line, the
    key as the user wrote it, the value and what was expected.  ``origins`` maps a design key
    path set from outside the design (a session's overrides or ``[run]``) to the file and the
    key parts as written there; an error inside such a value is reported there.  ``model``
    (the validated model) lets an unknown key get a "did you mean"."""
    errs = exc.errors(include_url=False)
    # a misspelt key is reported both as unknown and (its right name) as missing: name the
    # misspelling, with its "did you mean"
    extra = [e for e in errs if e["type"] == "extra_forbidden"]
    for e in errs:
        if e["type"] == "missing":
            near = [x for x in extra if _clean_loc(x["loc"])[:-1] == _clean_loc(e["loc"])[:-1]]
            if near:
                errs = [near[0], *[x for x in errs if x is not near[0]]]
                break
    # prefer the most specific error (longest location) among those at the first location: for
    # a value that may be one number or a list, a bad list item is more telling than "not a
    # number"; among a union's alternatives, a real complaint over "not a string"
    head = _clean_loc(errs[0]["loc"])
    same = [e for e in errs if _clean_loc(e["loc"])[:len(head)] == head]
    first = max(same, key=lambda e: (len(_clean_loc(e["loc"])),
                                     not e["type"].endswith(_TYPE_ONLY)))
    parts = _clean_loc(first["loc"])
    msg = first["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    m = _LEADING_KEY.match(msg)
    if m and parts == []:
        parts = [*m.group(1).split("."), *([int(m.group(2))] if m.group(2) else [])]
    if prefix:
        parts = [*prefix.split("."), *parts]
    etype = first["type"]
    value = first.get("input")
    expected = None
    if etype == "extra_forbidden":
        msg = "unknown key" + did_you_mean(parts[-1], allowed_keys(model, parts[:-1]))
        value = None
        expected = "one of the documented keys (see README 'Design files')"
    elif etype == "missing":
        msg = "required key is missing"
        value = None
    elif etype == "finite_number":
        expected = "a finite number"
    if isinstance(value, dict | list) and len(repr(value)) > 120:
        value = None
    where, shown = Path(file), list(parts)
    flat = [str(p) for p in parts]
    for ok in sorted(origins or {}, key=len, reverse=True):
        okp = ok.split(".")
        inside = flat[:len(okp)] == okp  # the override's value, or an item of it
        deeper = okp[:len(flat)] == flat and etype != "missing"  # a check of its table
        if inside or deeper:
            where, written = origins[ok]
            shown = [*written, *(parts[len(okp):] if inside else [])]
            break
    return InputError(msg, file=str(where), key=_written(shown) or None, value=value,
                      expected=expected, line=_line_in(where, shown))


def expand_template(raw: dict[str, Any], *, file: Path,
                    origins: dict[str, tuple[Path, list]] | None = None) -> dict[str, Any]:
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
        raise validation_to_input_error(exc, file=file, origins=origins,
                                        model=CombustorSpec) from None
    try:
        return build_design(spec)
    except ValueError as exc:
        raise InputError(str(exc), file=str(file)) from None


def _get_path(raw: Any, key: str) -> Any:
    for part in key.split("."):
        if isinstance(raw, dict) and part in raw:
            raw = raw[part]
        elif isinstance(raw, list) and part.isdigit() and int(part) < len(raw):
            raw = raw[int(part)]
        else:
            return None
    return raw


def _blame(err: InputError, *, spec_raw: dict, built: dict, file: Path,
           origins: dict[str, tuple[Path, list]]) -> InputError:
    """An interference of a generated contact (``contacts.finger_07``: a name the user never
    wrote) reported against the key that placed or loaded it: a session's override of one of
    the contact group's keys, else a non-zero misalignment or the group's table in the design."""
    from combviz.combustor.install import cause_keys

    name = (err.key or "")[len("contacts."):]
    contact = (built.get("contacts") or {}).get(name)
    if not isinstance(contact, dict):
        return err
    keys = cause_keys(contact, settling="while settling" in err.detail)
    found: list[tuple[Path, list, Any]] = []
    for ok in sorted(origins):
        if any(ok == k or ok.startswith(k + ".") for k in keys):
            found.append((*origins[ok], _get_path(spec_raw, ok)))
    if not found:
        for k in keys:
            v = _get_path(spec_raw, k)
            items = v if isinstance(v, list) else [v]
            if v is None or (k.startswith("misalignment.") and not any(
                    isinstance(x, int | float) and x != 0 for x in items)):
                continue
            found.append((file, k.split("."), None if isinstance(v, dict) else v))
    if not found:
        return err
    where, written, value = found[0]
    also = ", ".join(_written(w) + ("" if Path(f) == Path(where) else f" ({f})")
                     for f, w, _ in found[1:4])
    return InputError(err.detail + (f"; placed also by {also}" if also else ""), file=str(where),
                      key=_written(written), value=value, expected=err.expected,
                      line=_line_in(where, written))


def load_design_dict(raw: dict[str, Any], *, file: Path,
                     origins: dict[str, tuple[Path, list]] | None = None,
                     install: bool = True) -> Design:
    """The validated design.  A combustor that starts installed is settled here (a second or
    so); ``install=False`` only validates, for callers that check values and run nothing.
    ``origins``: design key paths set by a session (see ``validation_to_input_error``)."""
    generated = raw.get("template") is not None
    tkey = None
    if install and generated:  # a study's worker that installed this very design before
        from combviz.combustor.install_cache import remembered

        tkey, hit = remembered(raw, str(file))
        if hit is not None:
            return Design.model_validate(hit)
    spec_raw = raw
    raw = expand_template(raw, file=file, origins=origins)
    _check_size(sizing.check_counts(raw), file=file, origins=origins, generated=generated)
    try:
        design = Design.model_validate(raw)
        _check_size(_run_size(raw, design), file=file, origins=origins, generated=generated)
        if install and generated and raw.get("meta", {}).get("start") == "installed":
            from combviz.combustor.install_cache import cached_install

            try:  # from the installed-state cache when this design was solved before
                installed = cached_install(raw, design_file=str(file), template_hash=tkey)
            except InputError as exc:
                if not (exc.key or "").startswith("contacts."):
                    raise
                raise _blame(exc, spec_raw=spec_raw, built=raw, file=file,
                             origins=origins or {}) from None
            design = Design.model_validate(installed)
        return design
    except ValidationError as exc:
        err = validation_to_input_error(exc, file=file, origins=origins, model=Design)
        if generated:
            err = InputError(f"{err.detail} (in the design generated from this "
                             f"{raw.get('meta', {}).get('template', '')} file)",
                             file=err.file, key=err.key, value=err.value, expected=err.expected,
                             line=err.line)
        raise err from None


def sample_rate_hz(design: Design) -> float:
    """The sample rate engine.sim uses: ``run.sample_rate_hz``, else 20 samples per cycle of
    the highest load harmonic (2 kHz without), at most 1/dt."""
    run = design.run
    freqs = [h[1] for ld in design.loads.values() for h in ld.harmonics_si()
             if h[1] > 0 and h[0] != 0]
    return run.sample_rate_hz or min(20.0 * max(freqs) if freqs else 2000.0, 1.0 / run.dt_s)


def _run_size(raw: dict, design: Design) -> sizing.Over | None:
    """The run's size (sizing.check_run) at the sample rate engine.sim uses."""
    run = design.run
    rate = sample_rate_hz(design)
    return sizing.check_run(sizing.counts(raw), n_loads=len(design.loads),
                            n_accels=len(design.accelerometers), duration_s=run.duration_s,
                            dt_s=run.dt_s, sample_rate_hz=rate)


def _check_size(over: sizing.Over | None, *, file: Path,
                origins: dict[str, tuple[Path, list]] | None, generated: bool) -> None:
    """A design past a limit of combviz.design.sizing, refused before it is built: the key
    to change named where it was written (a session's override or [run], else the design)."""
    if over is None:
        return
    where, shown = Path(file), over.key.split(".")
    for ok in sorted(origins or {}, key=len, reverse=True):
        if ok == over.key or over.key.startswith(ok + "."):
            where, written = (origins or {})[ok]
            shown = list(written)
            break
    detail = over.what + (" (in the design generated from this file)"
                          if generated and where == Path(file) else "")
    raise InputError(detail, file=str(where), key=_written(shown), expected=over.expected,
                     line=_line_in(where, shown))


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
    raw = read_toml(path, max_bytes=MAX_DESIGN_BYTES)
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
    """Set raw[key path] = value; every table on the way must exist (the last key may be new;
    a missing table gets a "did you mean")."""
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
            near = did_you_mean(part, list(node) if isinstance(node, dict) else [])
            raise InputError(
                f"override path '{key}' does not exist in the design (no table '{upto}'){near}",
                file=str(file), key=f"overrides.\"{key}\"",
                line=_line_in(file, ["overrides", key]),
                expected="a key path of the design, e.g. 'bodies.liner.mass_kg'",
            )
        node = nxt
    last = parts[-1]
    if isinstance(node, list):
        if not last.isdigit() or int(last) >= len(node):
            raise InputError(f"override index '{last}' is out of range", file=str(file),
                             key=f"overrides.\"{key}\"", line=_line_in(file, ["overrides", key]),
                             expected=f"an index below {len(node)}")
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


# a session taking another's overrides, which takes a third's...: deeper than this is a mistake
MAX_OVERRIDES_DEPTH = 8


def _short(p: Path) -> str:
    try:
        rel = os.path.relpath(p)
    except ValueError:
        return str(p)
    return str(p) if rel.startswith("..") else rel


def _included_path(path: Path, inc: str) -> Path:
    """Where a session's ``overrides_from`` entry points: a relative path is relative to the
    session's folder and must stay inside it (a session folder copied elsewhere keeps its
    chain); an absolute path is taken as given.  Either must be an existing .toml session."""
    key = dict(file=str(path), key="overrides_from", value=inc,
               line=_line_in(path, ["overrides_from"]))
    p = Path(inc)
    if not inc.strip() or str(inc).startswith("~"):
        raise InputError("not a session path", expected="a session file relative to this one",
                         **key)
    if p.is_absolute():
        cand = p
    else:
        base = path.parent.resolve()
        try:
            cand = (base / p).resolve()
        except (RuntimeError, OSError) as exc:  # a symbolic link to itself (a loop)
            raise InputError(f"cannot follow the path ({exc})",
                             expected="a session file, not a loop of symbolic links", **key
                             ) from None
        if not cand.is_relative_to(base):
            raise InputError("the path leaves this session's folder",
                             expected="a session file in this session's folder or below it, or "
                                      "an absolute path", **key)
    if cand.suffix.lower() != ".toml":
        raise InputError("not a TOML session file", expected="a path ending in .toml", **key)
    if not cand.exists():
        raise InputError("session not found", expected="a session file (relative to this session)",
                         **key)
    return cand


def overrides_from_sessions(path: Path, sess: Session, _stack: tuple[Path, ...] = ()
                            ) -> list[tuple[Path, Session]]:
    """The sessions whose overrides ``sess`` (read from ``path``) takes, in the order their
    overrides apply (before the session's own): each session named by ``overrides_from``
    (relative to the folder of the file naming it) after the sessions *it* takes from,
    recursively; a file reached twice (A takes B and C, both take D) applies once, at its first
    place.  A cycle (A takes B takes A, or A takes A) or a chain deeper than
    MAX_OVERRIDES_DEPTH is an input error naming the chain.  Everything a session takes from
    another (its overrides, its calibration ensemble) is found through this one function."""
    here = Path(path).resolve()
    stack = (*_stack, here)
    out: list[tuple[Path, Session]] = []
    for inc in sess.overrides_from:
        ipath = _included_path(Path(path), inc)
        key = dict(file=str(path), key="overrides_from", value=inc,
                   line=_line_in(path, ["overrides_from"]))
        if ipath.resolve() in stack:
            chain = " -> ".join(_short(p) for p in (*stack, ipath.resolve()))
            raise InputError(f"overrides_from forms a cycle: {chain}",
                             expected="sessions that take overrides without coming back", **key)
        if len(stack) >= MAX_OVERRIDES_DEPTH:
            chain = " -> ".join(_short(p) for p in (*stack, ipath.resolve()))
            raise InputError(f"overrides_from nests deeper than {MAX_OVERRIDES_DEPTH} sessions: "
                             f"{chain}", expected="a shorter chain of sessions", **key)
        raw = read_toml(ipath, max_bytes=MAX_DESIGN_BYTES)
        if "bodies" in raw or "template" in raw:
            raise InputError("names a design file, not a session",
                             expected="a session file (design = ..., overrides = ...)", **key)
        try:
            other = Session.model_validate(raw)
        except ValidationError as exc:
            raise validation_to_input_error(exc, file=ipath, model=Session) from None
        seen = {p.resolve() for p, _ in out}
        for p, s in [*overrides_from_sessions(ipath, other, stack), (ipath, other)]:
            if p.resolve() not in seen:
                out.append((p, s))
                seen.add(p.resolve())
    return out


def resolve_overrides(path: Path, sess: Session
                      ) -> tuple[dict[str, Any], dict[str, tuple[Path, list]], list[Path]]:
    """A session's overrides as they apply (those of its ``overrides_from`` chain, then its
    own), where each was written (file, key parts) and the chain of files (the session last)."""
    chain = overrides_from_sessions(path, sess)
    overrides: dict[str, Any] = {}
    origins: dict[str, tuple[Path, list]] = {}
    for p, s in [*chain, (Path(path), sess)]:
        for k, v in s.overrides.items():
            overrides[k] = v
            origins[k] = (p, ["overrides", k])
    return overrides, origins, [p for p, _ in chain] + [Path(path)]


def load_session(path: str | Path, *, install: bool = True) -> LoadedSession:
    """Load a session (or, if the file is a design, a session of that design with defaults).
    ``install=False``: validate only, without settling a combustor to its installed state."""
    path = Path(path)
    raw = read_toml(path, max_bytes=MAX_DESIGN_BYTES)
    if "bodies" in raw or "template" in raw:  # a design file given directly
        design, rawd, dpath = load_design(path, install=install)
        return LoadedSession(path=None, design_path=dpath, design=design, raw_design=rawd,
                             session=Session(design=str(dpath)))
    try:
        sess = Session.model_validate(raw)
    except ValidationError as exc:
        raise validation_to_input_error(exc, file=path, model=Session) from None
    dpath = resolve_design_path(sess.design, relative_to=path.parent)
    if not dpath.exists():
        raise InputError(
            "design not found", file=str(path), key="design", value=sess.design,
            line=_line_in(path, ["design"]),
            expected=f"a built-in design {sorted(builtin_designs())} or a path relative to the "
                     "session")
    if not dpath.is_file():  # "" (the session's own folder), a folder, a device
        raise InputError(
            "names a folder or a device, not a design file", file=str(path), key="design",
            value=sess.design, line=_line_in(path, ["design"]),
            expected=f"a built-in design {sorted(builtin_designs())} or a design file")
    base = read_design_raw(dpath)
    overrides, origins, chain = resolve_overrides(path, sess)

    def applied(skip: str | None = None) -> dict:
        out = copy.deepcopy(base)
        for key, value in overrides.items():
            if key != skip:
                set_by_path(out, key, value, file=origins[key][0])
        if sess.run:
            run = dict(out.get("run") or {})
            run.update({k: v for k, v in sess.run.items() if f"run.{k}" != skip})
            out["run"] = run
        return out

    rawd = applied()
    origins.update({f"run.{k}": (path, ["run", k]) for k in sess.run})
    try:
        design = load_design_dict(rawd, file=dpath, origins=origins, install=install)
    except InputError as err:
        raise _blame_session(err, dpath=dpath, origins=origins, applied=applied) from None
    if len(chain) > 1:  # say where the values came from (summary.json, `combviz check`)
        took = [{"file": str(p), "keys": sorted(k for k, (f, _) in origins.items() if f == p)}
                for p in chain]
        design = design.model_copy(update={"meta": {**design.meta, "overrides_from": took}})
    cal = calibration_meta(path, sess, overrides)
    if cal is not None:  # the calibration this run's values come from (summary "calibration")
        design = design.model_copy(update={"meta": {**design.meta, "calibration": cal}})
    return LoadedSession(path=path, design_path=dpath, design=design, raw_design=rawd, session=sess)


def _blame_session(err: InputError, *, dpath: Path, origins: dict[str, tuple[Path, list]],
                   applied) -> InputError:
    """A refusal that names the design file although a session's value caused it (a template
    expanded from an overridden key: "hula: the finger width ... does not fit", a generated
    contact out of range) names the session and its key instead: the one override without
    which the design validates.  Only for what validation refuses (``install=False``); a value
    no single override explains keeps the design's refusal.  Error path only: at most one
    validation per override."""
    if err.file is None or Path(err.file).resolve() != dpath.resolve():
        return err
    mine = [k for k, (f, _) in origins.items() if Path(f).resolve() != dpath.resolve()]
    if not mine:
        return err

    def fails(raw: dict) -> bool:
        try:
            load_design_dict(raw, file=dpath, origins=origins, install=False)
        except InputError:
            return True
        return False

    if not fails(applied()):  # refused while settling, not by validation: kept
        return err
    for key in reversed(mine):  # the last applied first
        if not fails(applied(skip=key)):
            where, written = origins[key]
            detail = err.detail.replace(" (in the design generated from this ",
                                        f" (in the design generated from {dpath.name}, a ")
            shown = (f"{err.key}: " if err.key and err.key != _written(written)
                     and not detail.startswith(err.key) else "")
            value = _get_path(applied(), key)
            return InputError(f"{shown}{detail}", file=str(where), key=_written(written),
                              value=value if not isinstance(value, dict | list) else None,
                              expected=err.expected, line=_line_in(where, written))
    return err


def calibration_meta(path: Path, sess: Session, overrides: dict[str, Any]) -> dict | None:
    """The calibration a session's values come from (its own ``[calibration]``, else that of
    the last session of its ``overrides_from`` chain that has one), as summary.json carries it:
    the source, its quality (per-target residuals, tolerance and whether it is met, the
    optimizer's message and whether it converged), ``keys`` (the values the calibrated session
    sets: the only ones an output may call calibrated) and ``outside`` (why this run is not
    the calibrated design: another design, values the calibration did not fit or changed);
    None when no session of the chain is calibrated."""
    try:
        chain = [*overrides_from_sessions(path, sess), (Path(path), sess)]
    except InputError:  # (already reported by resolve_overrides)
        return None
    idx = [i for i, (_, s) in enumerate(chain) if isinstance(s.calibration, dict)
           and ("residuals" in s.calibration or "within_tolerance" in s.calibration)]
    if not idx:
        return None
    i = idx[-1]
    cpath, csess = chain[i]
    c = csess.calibration or {}
    keys = set(csess.overrides)
    base = c.get("from_session")
    if isinstance(base, str) and base.endswith(".toml"):  # the values the fit started from
        for cand in (Path(base), Path(cpath).parent / Path(base).name):
            try:
                if cand.is_file():
                    keys -= set((read_toml(cand).get("overrides") or {}))
                    break
            except (InputError, OSError):
                break
    outside = []
    if sess.design != csess.design and Path(sess.design).stem != Path(csess.design).stem:
        outside.append(f"design {Path(sess.design).stem}, calibrated on {Path(csess.design).stem}")
    later = {}
    for _, s in chain[i + 1:]:
        later.update(s.overrides)
    changed = sorted(k for k, v in later.items() if k not in csess.overrides
                     or csess.overrides[k] != v)
    if changed:
        outside.append("values the calibration did not fit: " + ", ".join(changed[:6])
                       + (f" and {len(changed) - 6} more" if len(changed) > 6 else ""))
    opt = c.get("optimizer")
    res = [{k: r.get(k) for k in ("group", "quantity", "target", "model", "residual")}
           for r in c.get("residuals") or [] if isinstance(r, dict)]
    src = _short(Path(cpath))
    if Path(cpath).name.startswith(".combviz-point-"):  # a study point's temporary session
        src = f"{csess.name or 'the study session'} (a study point)"
    return {
        "source": src, "own": i == len(chain) - 1,
        "targets": c.get("targets"), "tolerance": c.get("tolerance"),
        "within_tolerance": c.get("within_tolerance"),
        "max_abs_residual": c.get("max_abs_residual"), "rms_residual": c.get("rms_residual"),
        "optimizer": opt,
        "converged": ("termination condition is satisfied" in opt) if isinstance(opt, str)
        else None,
        "residuals": res, "keys": sorted(keys), "outside": outside,
        "warnings": list(c.get("warnings") or []),
    }
