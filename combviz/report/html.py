"""A self-contained HTML copy of a Markdown report: the same text rendered (Python-Markdown,
tables), every figure it links embedded as a base64 data URI (PNG, SVG), a small style sheet
inline -- no external file, script or font, so it can be mailed or archived alone."""

from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from combviz.fileio import atomic_write_text

MIME = {".png": "image/png", ".svg": "image/svg+xml", ".jpg": "image/jpeg",
        ".jpeg": "image/jpeg", ".gif": "image/gif"}

STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; max-width: 72rem;
       margin: 2rem auto; padding: 0 1rem; color: #222; line-height: 1.45; }
h1 { font-size: 1.6rem; border-bottom: 2px solid #c4803c; padding-bottom: .3rem; }
h2 { font-size: 1.25rem; margin-top: 2rem; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: .6rem 0 1rem; font-size: .88rem; }
th, td { border: 1px solid #ccc; padding: .25rem .5rem; vertical-align: top; }
th { background: #f4f1ec; text-align: left; }
td { text-align: right; } td:first-child { text-align: left; }
code { background: #f3f3f3; padding: 0 .2rem; border-radius: 3px; font-size: .9em; }
img { max-width: 100%; height: auto; display: block; margin: .5rem 0; }
"""

_SRC = re.compile(r'(<img\b[^>]*?\bsrc=")([^"]+)(")')


def embed_images(body: str, folder: Path) -> str:
    """``body`` with every ``<img src="file">`` (relative to ``folder``) replaced by a data URI;
    an image file that is missing or of an unknown type is left out (its alt text shown)."""

    def sub(m: re.Match) -> str:
        src = html.unescape(m.group(2))
        if src.startswith("data:"):
            return m.group(0)
        path = (folder / src)
        mime = MIME.get(path.suffix.lower())
        if mime is None or not path.is_file():
            return f'{m.group(1)}data:,{m.group(3)}'
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        return f"{m.group(1)}data:{mime};base64,{data}{m.group(3)}"

    return _SRC.sub(sub, body)


def markdown_to_html(text: str, *, folder: Path, title: str) -> str:
    """A complete HTML document of the Markdown ``text`` with its figures (files in
    ``folder``) embedded."""
    import markdown

    body = markdown.markdown(text, extensions=["tables", "sane_lists"], output_format="html")
    body = embed_images(body, Path(folder))
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>{html.escape(title)}</title>\n<style>{STYLE}</style>\n</head>\n<body>\n"
            f"{body}\n</body>\n</html>\n")


def write_html(md_path: Path, *, title: str) -> Path:
    """Write ``<md_path without .md>.html`` beside a Markdown report (atomically)."""
    md_path = Path(md_path)
    text = md_path.read_text(encoding="utf-8")
    out = md_path.with_suffix(".html")
    return atomic_write_text(out, markdown_to_html(text, folder=md_path.parent, title=title))
