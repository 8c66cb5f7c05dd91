"""Reference pages generated from the code, as an MkDocs hook (mkdocs.yml ``hooks:``).

A page holds a marker line ``<!-- generated: NAME -->``; ``on_page_markdown`` replaces it with
the generated Markdown:

* ``design-keys``: every key of a design file, walked from the pydantic models of
  ``combviz.design.model`` (``Design`` down): type, unit (from the ``Q(unit)`` / vector
  annotations), range (the fields' ``gt``/``ge``/``lt``/``le``), default, description.
* ``session-keys``: the session file (``combviz.design.load.Session``).
* ``combustor-keys``: the combustor template (``combviz.combustor.spec.CombustorSpec``), with
  the MS9E's value and its note from ``assets/designs/ms9e.toml`` beside each key.
* ``cli``: every command, argument and option of ``combviz.cli.build_parser()``.
* ``layout``: the code's layers, top to bottom (pyproject.toml's import-linter "layers"
  contract), each module or package with the first sentence of its docstring.

Descriptions come from a field's own ``Field(description=...)`` or else from ``keys.toml``
beside this file (``"Model.field" = "..."``); ``tests/test_docs.py`` requires one for every
field, so a key added to a model without documentation fails the tests.
"""

from __future__ import annotations

import argparse
import re
import sys
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic.functional_validators import BeforeValidator

HERE = Path(__file__).resolve().parent
if str(HERE.parents[1]) not in sys.path:  # document this checkout's combviz
    sys.path.insert(0, str(HERE.parents[1]))

REPO = HERE.parents[1]
KEYS_FILE = HERE / "keys.toml"
MARKER = re.compile(r"^<!-- generated: ([a-z-]+) -->$", re.M)


# --------------------------------------------------------------------------- model walking


@dataclass
class Row:
    key: str  # the key's name in its table
    path: str  # full key path, NAME for user-chosen table names
    type: str
    unit: str
    range: str
    default: str
    description: str
    ident: str  # "Model.field": where its description lives


@dataclass
class Section:
    path: str  # e.g. "bodies.NAME"
    model: type[BaseModel]
    rows: list[Row] = field(default_factory=list)
    doc: str = ""


def descriptions() -> dict[str, str]:
    return tomllib.loads(KEYS_FILE.read_text(encoding="utf-8"))


def _pretty_unit(u: str) -> str:
    if u == "":
        return "1 (dimensionless)"
    u = {"hour": "h", "1/s": "1/s"}.get(u, u)
    sup = {"2": "²", "3": "³"}
    u = re.sub(r"\*\*(\d(?:\.\d)?)", lambda m: sup.get(m.group(1), "^" + m.group(1)), u)
    return u.replace("*", "·")


def _unit_from_meta(meta) -> str | None:
    from combviz.design import model as sm

    for m in meta:
        if isinstance(m, BeforeValidator):
            f = m.func
            if f is sm._direction:
                return "direction (normalized)"
            if f.__name__ == "_temperature_k":
                return "K (or '800 degC')"
            for cell in f.__closure__ or ():
                if isinstance(cell.cell_contents, str):
                    return _pretty_unit(cell.cell_contents)
    return None


def _range_from_meta(meta) -> list[str]:
    return list(dict.fromkeys(_ranges(meta)))


def _ranges(meta) -> list[str]:
    out = []
    for m in meta:
        if isinstance(m, FieldInfo):
            out += _ranges(m.metadata)
        elif isinstance(m, at.Gt):
            out.append(f"> {m.gt:g}")
        elif isinstance(m, at.Ge):
            out.append(f"≥ {m.ge:g}")
        elif isinstance(m, at.Lt):
            out.append(f"< {m.lt:g}")
        elif isinstance(m, at.Le):
            out.append(f"≤ {m.le:g}")
    return out


@dataclass
class TypeInfo:
    text: str
    unit: str | None = None
    ranges: list[str] = field(default_factory=list)
    models: list[tuple[str, type[BaseModel]]] = field(default_factory=list)  # (suffix, model)


def _is_model(t) -> bool:
    return isinstance(t, type) and issubclass(t, BaseModel)


def type_info(ann, meta=()) -> TypeInfo:
    """What a field's annotation means to someone writing the file."""
    origin = typing.get_origin(ann)
    args = typing.get_args(ann)
    if origin is typing.Annotated:
        inner = type_info(args[0], args[1:])
        unit = _unit_from_meta(args[1:])
        return TypeInfo(inner.text, unit or inner.unit,
                        list(dict.fromkeys(inner.ranges + _range_from_meta(args[1:]))),
                        inner.models)
    unit = _unit_from_meta(meta)
    ranges = _range_from_meta(meta)
    if origin in (typing.Union, types.UnionType):
        parts = [type_info(a) for a in args if a is not type(None)]
        texts = list(dict.fromkeys(p.text for p in parts))
        if {"number", "integer", "text"} <= set(texts):  # Scalarish: a value or "12 lbf"
            i = texts.index("number")
            texts = [t for t in texts if t not in ("integer", "text")]
            texts[i] = "number or quantity string"
        ti = TypeInfo(" or ".join(texts), unit or next((p.unit for p in parts if p.unit), None),
                      list(dict.fromkeys(ranges + next((p.ranges for p in parts if p.ranges),
                                                       []))))
        ti.models = [m for p in parts for m in p.models]
        return ti
    if origin is typing.Literal:
        return TypeInfo(" \\| ".join(f'`"{a}"`' if isinstance(a, str) else f"`{a}`" for a in args),
                        unit, ranges)
    if origin is tuple:
        parts = [type_info(a) for a in args if a is not Ellipsis]
        kind = parts[0].text if len({p.text for p in parts}) == 1 else "value"
        plural = {"number": "numbers", "integer": "integers"}.get(kind, kind)
        return TypeInfo(f"list of {len(parts)} {plural}", unit or parts[0].unit,
                        ranges + parts[0].ranges)
    if origin is list:
        inner = type_info(args[0])
        if inner.models:
            return TypeInfo("array of tables", inner.unit, ranges,
                            [("[]" + s, m) for s, m in inner.models])
        return TypeInfo(f"list of {inner.text}", unit or inner.unit, ranges + inner.ranges)
    if origin is dict:
        inner = type_info(args[1])
        if inner.models:
            return TypeInfo("tables by name", None, ranges,
                            [(".NAME" + s, m) for s, m in inner.models])
        if args[1] is typing.Any or args[1] is object:
            return TypeInfo("table", unit, ranges)
        if args[1] is dict:
            return TypeInfo("tables by name", unit, ranges)
        return TypeInfo(f"table of {inner.text}", unit or inner.unit, ranges)
    if _is_model(ann):
        return TypeInfo("table", None, ranges, [("", ann)])
    simple = {float: "number", int: "integer", bool: "true/false", str: "text",
              typing.Any: "any", object: "any", dict: "table"}
    return TypeInfo(simple.get(ann, getattr(ann, "__name__", str(ann))), unit, ranges)


def _fmt_default(fi: FieldInfo) -> str:
    if fi.is_required():
        return "required"
    v = fi.get_default(call_default_factory=True)
    if v is None:
        return "none"
    if isinstance(v, BaseModel):
        return "(table below)"
    if isinstance(v, bool):
        return f"`{str(v).lower()}`"
    if isinstance(v, float | int):
        return f"`{v:g}`"
    if isinstance(v, str):
        return f'`"{v}"`' if v else '`""`'
    if isinstance(v, tuple | list):
        return "`[" + ", ".join(f'"{x}"' if isinstance(x, str) else f"{x:g}" for x in v) + "]`" \
            if v else "`[]`"
    if isinstance(v, dict):
        return "`{}`" if not v else f"`{v}`"
    return f"`{v}`"


def _first_paragraph(doc: str | None) -> str:
    if not doc:
        return ""
    return " ".join(doc.strip().split("\n\n")[0].split())


def walk(root: type[BaseModel], root_path: str = "", *, descs: dict[str, str] | None = None,
         skip: tuple[str, ...] = (), external: dict[type, str] | None = None) -> list[Section]:
    """The root model and every model reachable from its fields, each once (at the first path
    it is met), breadth first.  ``external``: models documented on another page (a link to it
    instead of a section here)."""
    external = external or {}
    descs = descriptions() if descs is None else descs
    sections: list[Section] = []
    seen: dict[type, str] = {}
    queue = [(root_path, root)]
    planned: dict[type, str] = {root: root_path}
    while queue:
        path, model = queue.pop(0)
        if model in seen:
            continue
        seen[model] = path
        sec = Section(path, model, doc=_doc(model))
        for name, fi in model.model_fields.items():
            if name in skip and model is root:
                continue
            ti = type_info(fi.annotation, fi.metadata)
            full = f"{path}.{name}" if path else name
            text = ti.text
            for suffix, m in ti.models:
                sub = full + suffix
                if m in external:
                    text += f" ({external[m]})"
                    continue
                if m not in planned:  # documented once, where it is first met
                    planned[m] = sub
                    queue.append((sub, m))
                text += f" ([{_table_title(planned[m])}](#{_anchor(planned[m])}))"
            owner = next(c for c in model.__mro__ if name in c.__dict__.get("__annotations__", {}))
            ident = f"{owner.__name__}.{name}"
            desc = fi.description or descs.get(ident) or descs.get(f"*.{name}", "")
            sec.rows.append(Row(name, full, text, ti.unit or "", ", ".join(ti.ranges),
                                _fmt_default(fi), desc, ident))
        sections.append(sec)
    return sections


def _doc(model) -> str:
    own = model.__dict__.get("__doc__")
    if not own or own == BaseModel.__doc__:
        return ""
    return " ".join(own.strip().split())


def _table_title(path: str) -> str:
    return path or "top level"


def _anchor(path: str) -> str:
    return "keys-" + (re.sub(r"[^a-z0-9]+", "-", path.lower()).strip("-") or "top")


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ") if "\\|" not in text else text


def sections_markdown(sections: list[Section], *, extra: dict[str, dict[str, str]] | None = None,
                      extra_head: str = "") -> str:
    out = []
    for sec in sections:
        title = f"`[{sec.path}]`" if sec.path else "Top level"
        out.append(f'### {title} {{ #{_anchor(sec.path)} }}\n')
        if sec.doc:
            out.append(sec.doc + "\n")
        head = "| key | type | unit | range | default | description |"
        rule = "|---|---|---|---|---|---|"
        if extra is not None:
            head += f" {extra_head} |"
            rule += "---|"
        out += [head, rule]
        for r in sec.rows:
            line = (f"| `{r.key}` | {r.type} | {_cell(r.unit)} | {r.range} | {r.default} | "
                    f"{_cell(r.description)} |")
            if extra is not None:
                ex = extra.get(r.path, {})
                line += f" {_cell(ex.get('text', ''))} |"
            out.append(line)
        out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------- the pages


def design_sections(descs=None) -> list[Section]:
    from combviz.design.model import Design, Pattern

    secs = walk(Design, descs=descs)
    # contacts.NAME.pattern is expanded before validation (it is not a Contact field)
    secs += walk(Pattern, "contacts.NAME.pattern", descs=descs)
    return secs


def session_sections(descs=None) -> list[Section]:
    from combviz.design.load import Session

    return walk(Session, "", descs=descs)


def combustor_sections(descs=None) -> list[Section]:
    from combviz.combustor.spec import CombustorSpec
    from combviz.design import model as sm

    # the tables shared with design files are documented on the design-file page
    where = {s.model: s.path for s in design_sections(descs={})}
    external = {m: f"[as a design's `[{where[m]}]`](design-file.md#{_anchor(where[m])})"
                for m in (sm.Run, sm.Harmonic, sm.Inertia)}
    return walk(CombustorSpec, descs=descs, external=external)


def design_keys_md() -> str:
    return sections_markdown(design_sections())


def session_keys_md() -> str:
    return sections_markdown(session_sections())


def combustor_keys_md() -> str:
    ms9e = ms9e_values()
    return sections_markdown(combustor_sections(), extra=ms9e, extra_head="MS9E (ms9e.toml)")


def ms9e_values(path: Path | None = None) -> dict[str, dict[str, str]]:
    """{key path: {"text": "value: note"}} of the MS9E design, read line by line so that each
    key keeps its comment (the reference / assumed note beside it)."""
    path = path or REPO / "assets" / "designs" / "ms9e.toml"
    out: dict[str, dict[str, str]] = {}
    table = ""
    last_key = None
    above: list[str] = []
    for line in path.read_text(encoding="utf-8").splitlines():
        s = line.strip()
        if m := re.fullmatch(r"\[([A-Za-z0-9_.]+)\]", s):
            table, last_key, above = m.group(1), None, []
            continue
        if s.startswith("#"):
            text = s.lstrip("#").strip()
            if line.startswith(" ") and last_key and not above:  # a continued inline note
                out[last_key]["text"] += " " + text
            else:
                above.append(text)
            continue
        if not s:
            above = []
            continue
        m = re.match(r'^([A-Za-z0-9_]+)\s*=\s*(.*)$', s)
        if not m or table.startswith("materials"):
            last_key = None
            continue
        key, rest = m.groups()
        value, note = _split_comment(rest)
        if value.startswith('"""'):
            last_key = None
            continue
        full = f"{table}.{key}" if table else key
        if table.startswith("floating_seals.inner") or table.startswith("floating_seals.outer"):
            full = full.replace("floating_seals.inner", "floating_seals.inner").replace(
                "floating_seals.outer", "floating_seals.outer")
        text = f"`{value}`"
        notes = [n for n in ((" ".join(above) if table else ""), note) if n]
        if notes:
            text += ": " + " ".join(notes)
        out[full] = {"text": text}
        last_key, above = full, []
    return out


def _split_comment(rest: str) -> tuple[str, str]:
    """``value  # note`` -> (value, note), ignoring # inside strings: the report's own reader of
    design-file comments (one reading of the file's notes for the report and the docs)."""
    from combviz.run_report import _split_value_comment

    value, note = _split_value_comment(rest)
    return value, note or ""


# --------------------------------------------------------------------------- the CLI


def cli_commands() -> list[tuple[str, argparse.ArgumentParser]]:
    from combviz.cli import build_parser

    p = build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return [("combviz", p)] + [(f"combviz {n}", cp) for n, cp in sub.choices.items()]


def cli_md() -> str:
    out = []
    for name, p in cli_commands():
        out.append(f"## `{name}` {{ #{_cli_anchor(name)} }}\n")
        if p.description:
            if name == "combviz":
                out.append("```text\n" + p.description + "\n```\n")
            else:
                out.append(p.description + "\n")
        usage = p.format_usage().strip()
        usage = usage[len("usage: "):] if usage.startswith("usage: ") else usage
        out.append("```text\n" + usage + "\n```\n")
        rows = []
        for a in p._actions:
            if isinstance(a, argparse._HelpAction):
                continue
            if isinstance(a, argparse._SubParsersAction):
                for ch in a._choices_actions:
                    rows.append((f"[`{ch.dest}`](#{_cli_anchor('combviz ' + ch.dest)})",
                                 ch.help or ""))
                continue
            if a.option_strings:
                names = ", ".join(f"`{o}`" for o in a.option_strings)
                if a.nargs != 0:
                    names += f" `{a.metavar or a.dest.upper()}`"
            else:
                names = f"`{a.metavar or a.dest}`" + (" (optional)" if a.nargs == "?" else "")
            helptext = a.help or ""
            if isinstance(a, argparse._VersionAction):
                helptext = "print the version and exit"
            extra = []
            if a.required and a.option_strings:
                extra.append("required")
            if a.default not in (None, False, argparse.SUPPRESS) and a.nargs != 0 \
                    and "default" not in helptext:
                extra.append(f"default `{a.default}`")
            if a.choices and not isinstance(a, argparse._SubParsersAction):
                extra.append("one of " + ", ".join(f"`{c}`" for c in a.choices))
            if extra:
                helptext += (" (" if helptext else "(") + "; ".join(extra) + ")"
            rows.append((names, helptext))
        if rows:
            out += ["| argument | meaning |", "|---|---|"]
            out += [f"| {n} | {_cell(h)} |" for n, h in rows]
            out.append("")
    return "\n".join(out)


def _cli_anchor(name: str) -> str:
    return "cli-" + name.replace(" ", "-")


# --------------------------------------------------------------------------- the layout


def layers() -> list[list[str]]:
    """The layers of pyproject.toml's import-linter "layers" contract, top first: each a list
    of module names."""
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))
    contract = next(c for c in cfg["tool"]["importlinter"]["contracts"]
                    if c["type"] == "layers")
    return [[m.strip() for m in re.split(r"[:|]", line)] for line in contract["layers"]]


def module_file(name: str) -> Path:
    """combviz.x.y -> combviz/x/y.py or combviz/x/y/__init__.py (read, never imported)."""
    base = REPO.joinpath(*name.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def first_sentence(doc: str) -> str:
    """A docstring's first sentence (of its first paragraph), its ``code`` as Markdown's."""
    para = " ".join(_first_paragraph(doc).split())
    m = re.search(r"(?<!e\.g)(?<!i\.e)\.(\s|$)", para)
    text = para[:m.start() + 1] if m else para
    text = text[:-1] + "." if text.endswith(":") else text
    return re.sub(r"``([^`]+)``", r"`\1`", text).replace(":func:", "").replace(":class:", "")


def layout_md() -> str:
    import ast

    rows = []
    for i, layer in enumerate(layers(), 1):
        for name in layer:
            f = module_file(name)
            doc = ast.get_docstring(ast.parse(f.read_text(encoding="utf-8"))) or ""
            if not doc.strip():
                raise ValueError(f"{f.relative_to(REPO)} has no docstring for the layout")
            shown = str(f.relative_to(REPO).parent if f.name == "__init__.py"
                        else f.relative_to(REPO)) + ("/" if f.name == "__init__.py" else "")
            rows.append(f"| {i} | `{shown}` | {_cell(first_sentence(doc))} |")
    return "\n".join(["| layer | module | what it holds |", "|---|---|---|", *rows, ""])


# --------------------------------------------------------------------------- the hook

GENERATORS = {
    "design-keys": design_keys_md,
    "session-keys": session_keys_md,
    "combustor-keys": combustor_keys_md,
    "cli": cli_md,
    "layout": layout_md,
}


def render(markdown: str) -> str:
    def sub(m: re.Match) -> str:
        gen = GENERATORS.get(m.group(1))
        if gen is None:
            raise ValueError(f"unknown generated section '{m.group(1)}'")
        return gen()

    return MARKER.sub(sub, markdown)


def on_page_markdown(markdown, page, config, files):  # mkdocs hook
    return render(markdown) if "<!-- generated: " in markdown else markdown
