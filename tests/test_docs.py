"""The documentation: it builds with warnings as errors (a broken link or anchor, a missing
snippet or an API docstring mkdocstrings cannot render fails), the generated references list
every key of the models and every command, every key is described, the tutorial's files run
as the tutorial says, and the README's Quick start is still the two commands CI runs."""

import html
import json
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from combviz.cli import main

REPO = Path(__file__).resolve().parents[1]
DOCS = REPO / "docs"
sys.path.insert(0, str(DOCS / "_gen"))
import reference  # noqa: E402  (docs/_gen/reference.py: the generator and mkdocs hook)

sys.path.remove(str(DOCS / "_gen"))

QUICK_START = ['pip install -e . && combviz run sessions/ms9e_baseline.toml',
               'pip install -e ".[test]" && python -m pytest']


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site, built as CI builds it: ``mkdocs build --strict``."""
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1",
           "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir",
                        str(out)], cwd=REPO, capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0, (r.stdout + r.stderr)[-4000:]
    return out


def _page(site, rel: str) -> str:
    return html.unescape((site / rel).read_text(encoding="utf-8"))


def _sections_of(page: str) -> dict[str, str]:
    """{anchor id: the HTML from that heading to the next generated one}."""
    marks = [(m.start(), m.group(1)) for m in re.finditer(r'<h3 id="(keys-[^"]+)"', page)]
    return {a: page[s:(marks[i + 1][0] if i + 1 < len(marks) else len(page))]
            for i, (s, a) in enumerate(marks)}


# ------------------------------------------------------------------ the build and the references


def test_docs_build_strict_and_every_page_is_in_the_nav(site):
    pages = {p.relative_to(DOCS).with_suffix(".html").as_posix() for p in DOCS.rglob("*.md")
             if "_gen" not in p.parts}
    built = {p.relative_to(site).as_posix() for p in site.rglob("*.html")}
    assert pages <= built
    nav = _page(site, "index.html")
    for p in pages - {"index.html"}:
        assert f'href="{p}"' in nav or f'href="./{p}"' in nav, f"{p} is not in the nav"


ALL_SECTIONS = [("reference/design-file.html", reference.design_sections),
                ("reference/session-file.html", reference.session_sections),
                ("reference/combustor-template.html", reference.combustor_sections)]


@pytest.mark.parametrize("page, sections", ALL_SECTIONS, ids=["design", "session", "combustor"])
def test_generated_reference_shows_every_field_with_its_description(site, page, sections):
    """Each model's table on the built page holds every field, described, with its unit."""
    html_sections = _sections_of(_page(site, page))
    for sec in sections():
        anchor = reference._anchor(sec.path)
        assert anchor in html_sections, f"no section {sec.path} on {page}"
        body = html_sections[anchor]
        for name, fi in sec.model.model_fields.items():
            row = re.search(rf"<tr>\s*<td><code>{re.escape(name)}</code></td>(.*?)</tr>", body,
                            re.S)
            assert row, f"{sec.path}.{name} is not on {page}"
            cells = re.findall(r"<td>(.*?)</td>", row.group(1), re.S)
            assert re.sub(r"<[^>]+>", "", cells[4]).strip(), f"{sec.path}.{name} has no description"


def test_every_model_field_is_described_and_no_description_is_stale():
    """Adding a key to a model without documenting it fails here (and keys.toml names only
    real fields); every model of the spec modules is reachable from the documented roots."""
    import pydantic

    from combviz.combustor import spec as cs
    from combviz.design import model as sm

    descs = reference.descriptions()
    documented, missing = set(), []
    models = set()
    for fn in (reference.design_sections, reference.session_sections,
               reference.combustor_sections):
        for sec in fn():
            models.add(sec.model)
            for r in sec.rows:
                documented.add(r.ident)
                if not r.description.strip():
                    missing.append(r.path)
    assert not missing, f"keys without a description in docs/_gen/keys.toml: {missing}"
    stale = [k for k in descs if not k.startswith("*.") and k not in documented]
    assert not stale, f"docs/_gen/keys.toml describes keys no model has: {stale}"
    for mod in (sm, cs):
        for obj in vars(mod).values():
            if isinstance(obj, type) and issubclass(obj, pydantic.BaseModel) \
                    and obj.__module__ == mod.__name__ and obj.model_fields:
                shared = obj in (sm.Run, sm.Harmonic, sm.Inertia)
                covered = any(issubclass(m, obj) for m in models)  # a base: via its subclasses
                assert covered or shared, f"{obj.__name__} is in no reference page"


def test_units_ranges_and_defaults_come_from_the_models():
    rows = {r.path: r for s in reference.design_sections() for r in s.rows}
    assert rows["bodies.NAME.mass_kg"].unit == "kg"
    assert rows["bodies.NAME.mass_kg"].default == "required"
    assert rows["bodies.NAME.mass_kg"].range == "> 0, ≤ 1e+06"
    assert rows["run.dt_s"].unit == "s" and rows["run.dt_s"].default == "`5e-05`"
    assert rows["contacts.NAME.friction.stiffness_n_per_m"].unit == "N/m"
    assert rows["gravity.vector_m_s2"].unit == "m/s²"
    comb = {r.path: r for s in reference.combustor_sections() for r in s.rows}
    assert comb["stops.fore_aft_clearance_m"].range == "≥ 0, ≤ 0.01"
    ms9e = reference.ms9e_values()
    kz = ms9e["transition_piece.aft_mount.kz_n_per_m"]["text"]
    assert kz.startswith('`"65700 lbf/in"`: reference')


def test_cli_reference_lists_every_command_and_option(site):
    page = _page(site, "reference/cli.html")
    for name, parser in reference.cli_commands():
        anchor = reference._cli_anchor(name)
        start = page.find(f'id="{anchor}"')
        assert start >= 0, f"{name} has no section"
        nxt = page.find('id="cli-', start + 10)
        body = page[start:nxt if nxt > 0 else len(page)]
        for a in parser._actions:
            for opt in a.option_strings:
                if opt not in ("-h", "--help"):
                    assert f"<code>{opt}</code>" in body, f"{name} {opt}"
            if not a.option_strings and a.help:
                assert html.unescape(a.help) in body or a.dest == "command", f"{name} {a.dest}"


def test_verification_page_lists_every_verification_test():
    page = (DOCS / "verification.md").read_text(encoding="utf-8")
    files = ["test_verification.py", "test_verification_friction.py", "test_hertz.py",
             "test_regime.py", "test_modes.py", "test_fsweep.py"]
    for f in files:
        assert f"tests/{f}" in page
        for name in re.findall(r"^def (test_\w+)", (REPO / "tests" / f).read_text(), re.M):
            assert f"`{name}`" in page, f"{f}::{name} is not in docs/verification.md"


# ------------------------------------------------------------------ the tutorial


NUMBER = re.compile(r"^[-+]?\d[\d,]*(?:\.\d+)?(?:e[-+]?\d+)?$")


def _figures(out: str, groups) -> dict:
    """The figures `combviz run` prints: {group: the numbers on its row of the group table
    (the first is the load)}, "interval": the inspection interval in hours, "set_by": what
    sets it. Tolerant of the table's exact columns: it reads the numbers on each row."""
    rows = {}
    for line in out.splitlines():
        parts = line.split()
        if parts and parts[0] in groups:
            rows[parts[0]] = [float(x.replace(",", "")) for x in parts[1:] if NUMBER.match(x)]
    # the verdict line says the interval, once: "verdict: inspect at N h — set by C/J …"
    m = re.search(r"^verdict: inspect at ([\d,]+(?:\.\d+)?) h — set by (\w+)", out, re.M)
    assert m, out
    assert out.count("inspect at ") == 1 and "inspection interval, computed" not in out, out
    rows["interval"] = float(m.group(1).replace(",", ""))
    rows["set_by"] = m.group(2)
    return rows


def test_tutorial_check_and_runs(tmp_path, capsys):
    """The tutorial's commands on its files (docs/tutorial/), as the page shows them: check,
    run the design, run the session; the figures it prints are there and finite."""
    design = DOCS / "tutorial" / "wear_rig.toml"
    session = DOCS / "tutorial" / "heavier_press.toml"
    page = (DOCS / "tutorial.md").read_text(encoding="utf-8")
    for cmd in ("combviz check docs/tutorial/wear_rig.toml",
                "combviz run docs/tutorial/wear_rig.toml --out runs/wear_rig",
                "combviz run docs/tutorial/heavier_press.toml --out runs/wear_rig_heavier_press"):
        assert cmd in page
    assert '--8<-- "docs/tutorial/wear_rig.toml"' in page  # the page shows the file itself

    assert main(["check", str(design)]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "bodies 2, joints 1, springs 1, contacts 4, loads 2" in out

    figs = {}
    for name, path in (("rig", design), ("press", session)):
        assert main(["run", str(path), "--out", str(tmp_path / name), "--quiet",
                     "--no-record"]) == 0
        figs[name] = f = _figures(capsys.readouterr().out, ("foot", "pad"))
        summ = json.loads((tmp_path / name / "summary.json").read_text())
        for group in ("foot", "pad"):  # load, V, L*V, V_rub, slip %, fretting, depth, ... hours
            # (the fretting energy is 0 for contacts that slide in every cycle)
            assert len(f[group]) >= 5 and all(math.isfinite(x) and x >= 0 for x in f[group]), f
            assert f[group][0] > 0 and f[group][1] > 0 and f[group][-1] > 0, f
            assert f[group][0] == pytest.approx(summ["groups"][group]["mean_load_n"], abs=0.01)
        assert math.isfinite(f["interval"]) and f["interval"] > 0
        assert f["interval"] == pytest.approx(summ["inspection_interval_h"], abs=0.5)
        assert f["set_by"] in ("foot", "pad")
        # its report (a design of one's own: the generic sections), as the page says
        report = (tmp_path / name / "report.md").read_text(encoding="utf-8")
        assert f"{round(summ['inspection_interval_h']):,d} h" in report.split("\n\n")[1]
        assert (tmp_path / name / "report.html").is_file()
    # what the page says about them: the pad carries the press and the weight, the heavier
    # press loads the pad more, slides it less and shortens the interval
    g = 9.80665
    assert figs["rig"]["pad"][0] == pytest.approx(40 + 2 * g, rel=0.02)
    assert 3 * figs["rig"]["foot"][0] == pytest.approx(40 + 4 * g, rel=0.02)
    assert figs["press"]["pad"][0] == pytest.approx(80 + 2 * g, rel=0.02)
    assert figs["press"]["pad"][1] < figs["rig"]["pad"][1]
    assert figs["press"]["interval"] < figs["rig"]["interval"]


# ------------------------------------------------------------------ the README


def _quick_start(text: str) -> list[str]:
    sec = re.search(r"^## Quick start\n(.*?)(?=^## |\Z)", text, re.S | re.M)
    assert sec, "no Quick start section"
    blocks = re.findall(r"```bash\n(.*?)```", sec.group(1), re.S)
    assert len(blocks) == 1, "the Quick start has one command block"
    return [ln.strip() for ln in blocks[0].splitlines() if ln.strip()]


def test_readme_quick_start_is_two_commands_and_ci_runs_the_second():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    cmds = _quick_start(readme)
    assert cmds == QUICK_START
    ci = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()
          if ln.strip() and not ln.startswith("#")]
    assert ci[-1] == cmds[1]
    # the docs' Quick start is the same
    assert _quick_start((DOCS / "getting-started.md").read_text(encoding="utf-8")) == QUICK_START


def test_readme_is_short_and_its_links_exist():
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    assert len(readme.splitlines()) < 120
    links = re.findall(r"\]\(((?:docs/)[^)#]+)(?:#[^)]*)?\)", readme)
    assert len(links) >= 8
    for link in links:
        assert (REPO / link).is_file(), link


def test_pyproject_test_extra_has_what_the_docs_build_needs():
    extra = tomllib.loads((REPO / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["test"]
    names = {re.split(r"[<>=\[ ]", e, maxsplit=1)[0] for e in extra}
    assert {"mkdocs", "mkdocs-material", "mkdocstrings"} <= names
    assert any(e.startswith("mkdocstrings[python]") for e in extra)


def test_api_page_example_names_what_exists():
    """The Python API page's example: its imports resolve and its calls bind to the real
    signatures (running it is the MS9E run the Quick start already makes)."""
    import inspect

    from combviz.engine.sim import Simulation
    from combviz.outputs import write_outputs

    code = re.search(r"```python\n(.*?)```", (DOCS / "reference" / "api.md").read_text(),
                     re.S).group(1)
    compile(code, "api.md", "exec")
    for line in code.splitlines():
        if line.startswith(("from ", "import ")):
            exec(line, {})
    inspect.signature(Simulation).bind("design", dt_s=5e-5, design_file="x")
    inspect.signature(write_outputs).bind("res", Path("out"), session_name="s", design_file="x")
    assert "sim.close()" in code


# ------------------------------------------------------------------ the stated timings


def test_stated_timings_are_the_ones_bench_workflows_wrote(capsys):
    """README, docs and --help quote combviz/timings.json (written by bench-workflows
    --write-docs): every marked figure and date is the file's, the Quick start's pages quote
    the warm, cold and suite times, and --help states the same."""
    from combviz import timings

    data = timings.load()
    for key, f in data["figures"].items():
        assert isinstance(f["value"], int | float) and f["value"] > 0, key
        assert re.fullmatch(r"\d{4}-\d{2}-\d{2}", f["measured"]), key
        assert f.get("by"), key
    found: dict[str, set[str]] = {}
    for path in timings.doc_files(REPO):
        md = path.read_text(encoding="utf-8")
        for kind, key, written in timings.quoted(md):
            assert key in data["figures"], f"{path.name}: no timing '{key}' in timings.json"
            want = timings.text(key, data) if kind == "value" else timings.date(key, data)
            assert written == want, f"{path.name}: {key} is quoted as {written!r}, not {want!r}"
            found.setdefault(path.name, set()).add(key)
        assert timings.rewrite(md, data) == md, path.name
    for page in ("README.md", "getting-started.md"):
        assert {"run_warm_s", "run_cold_s", "suite_s"} <= found.get(page, set()), page
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert timings.help_lines(data) in out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert timings.text("run_warm_s", data) in " ".join(capsys.readouterr().out.split())


def test_write_docs_rewrites_every_marked_timing():
    from combviz import timings

    data = {"figures": {"run_warm_s": {"value": 2.345, "measured": "2031-01-02"},
                        "suite_s": {"value": 600.0, "measured": "2031-01-03"}}}
    md = ("warm 9.8 s<!--t:run_warm_s--> (2026-12-24<!--t:date:run_warm_s-->), suite "
          "16 min<!--t:suite_s-->, 2026-12-24<!--t:date:suite_s-->; untouched 5 s")
    assert timings.rewrite(md, data) == (
        "warm 2.3 s<!--t:run_warm_s--> (2031-01-02<!--t:date:run_warm_s-->), suite "
        "10 min<!--t:suite_s-->, 2031-01-03<!--t:date:suite_s-->; untouched 5 s")
