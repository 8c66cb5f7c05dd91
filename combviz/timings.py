"""The stated timings: one file, ``combviz/timings.json``, written by ``combviz bench-workflows
--write-docs`` (the suite's time, which no bench measures, is kept there with its own date and
how it was measured).  The README, the docs (a figure followed by ``<!--t:KEY-->``, a date by
``<!--t:date:KEY-->``) and ``combviz --help`` quote it; ``tests/test_docs.py`` checks that
every quoted figure is the file's."""

from __future__ import annotations

import json
import re
from pathlib import Path

FILE = Path(__file__).with_name("timings.json")
# the result of bench-workflows -> the stated figure
FROM_BENCH = {
    "run_warm_s": ("run_s", "`combviz run sessions/ms9e_baseline.toml`, warm (caches filled), "
                            "the report included"),
    "run_changed_s": ("run_changed_s", "the same run with one design value changed (the "
                                       "installed state solved, every figure drawn)"),
    "run_warm_cpu_s": ("run_cpu_s", "the CPU time (user + system) of that warm run and its "
                                    "children: its wall time on an idle machine, about"),
    "run_changed_cpu_s": ("run_changed_cpu_s", "the CPU time of the run after a change"),
    "run_cold_s": ("cold_run_s", "the first run after installing (numba compiles the kernels)"),
    "cans_s": ("cans_s", "`combviz cans` (14 cans, 2 workers)"),
    "live_change_s": ("live_change_s", "a live change in `combviz serve`, server side, to the "
                                       "steady figures"),
    "browser_provisional_s": ("browser.provisional_s", "a field edit in the browser to the "
                                                       "provisional figures shown, animation "
                                                       "running"),
    "browser_steady_s": ("browser.steady_s", "a field edit in the browser to the steady figures "
                                             "shown, animation running"),
    "replay_first_frame_s": ("replay_first_frame_s", "the MS9E recording opened in the rerun web "
                                                     "viewer (headless Chromium, WebGL on "
                                                     "SwiftShader) to its first frame drawn"),
}
MARK = re.compile(r"(\d[\d.,]*(?: s| min))<!--t:(\w+)-->")
DATE_MARK = re.compile(r"(\d{4}-\d{2}-\d{2})<!--t:date:(\w+)-->")


def load(path: Path = FILE) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def text(key: str, data: dict | None = None) -> str:
    """A timing as the texts state it: '2.9 s', '42 s', '16 min'."""
    v = float((data or load())["figures"][key]["value"])
    if v < 10:
        return f"{v:.1f} s"
    if v < 120:
        return f"{v:.0f} s"
    return f"{v / 60:.0f} min"


def date(key: str, data: dict | None = None) -> str:
    return (data or load())["figures"][key]["measured"]


def help_lines(data: dict | None = None) -> str:
    """The timings ``combviz --help`` states (empty when the file is missing)."""
    try:
        d = data or load()
        return (f"Timings (2 cores, measured {date('run_warm_s', d)} by combviz bench-workflows):"
                f" run of the MS9E {text('run_warm_s', d)} warm ({text('run_warm_cpu_s', d)} of "
                f"CPU on a shared machine), {text('run_changed_s', d)} "
                f"with a changed design, {text('run_cold_s', d)} the first time; a browser "
                f"change {text('browser_steady_s', d)} to steady figures.")
    except (OSError, ValueError, KeyError):
        return ""


def update(result: dict, path: Path = FILE) -> dict:
    """timings.json with the figures a bench-workflows ``result`` measured (the others kept)."""
    from combviz.fileio import atomic_write_text

    data = load(path) if path.exists() else {"schema": 1, "figures": {}}
    for key, (src, what) in FROM_BENCH.items():
        v = result
        for part in src.split("."):
            v = v.get(part) if isinstance(v, dict) else None
        if isinstance(v, int | float):
            data["figures"][key] = {"value": v, "measured": result["date"], "what": what,
                                    "by": "combviz bench-workflows",
                                    "load_average": result.get("load_average"),
                                    "cpus": result.get("cpus")}
    atomic_write_text(path, json.dumps(data, indent=2) + "\n")
    return data


def rewrite(md: str, data: dict) -> str:
    """A Markdown text with every marked figure and date set from ``data``."""
    md = MARK.sub(lambda m: f"{text(m.group(2), data)}<!--t:{m.group(2)}-->", md)
    return DATE_MARK.sub(lambda m: f"{date(m.group(2), data)}<!--t:date:{m.group(2)}-->", md)


def quoted(md: str) -> list[tuple[str, str, str]]:
    """(kind 'value' or 'date', key, the text as written) of every mark in a Markdown text."""
    return ([("value", m.group(2), m.group(1)) for m in MARK.finditer(md)]
            + [("date", m.group(2), m.group(1)) for m in DATE_MARK.finditer(md)])


def doc_files(repo: Path) -> list[Path]:
    return [repo / "README.md", *sorted((repo / "docs").rglob("*.md"))]
