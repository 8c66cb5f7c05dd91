"""The import layers (docs/development.md, issue 24): ``lint-imports`` keeps every contract of
pyproject.toml (``[tool.importlinter]``), the module graph has no cycle (not even inside a
package), every module sits in a layer, and a planted back arrow breaks the contracts."""

import os
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp
import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["importlinter"]
LINT = ("import sys; from importlinter.cli import lint_imports; "
        "sys.exit(lint_imports(config_filename='pyproject.toml', no_cache=True, no_logo=True))")


def _lint(root: Path) -> subprocess.CompletedProcess:
    """``lint-imports`` on the combviz package found first on the path in ``root``."""
    env = {**os.environ, "PYTHONPATH": str(root), "COLUMNS": "200"}
    return subprocess.run([sys.executable, "-c", LINT], cwd=root, capture_output=True,
                          text=True, timeout=300, env=env)


def _layer_modules() -> list[str]:
    layers = next(c for c in CONFIG["contracts"] if c["type"] == "layers")["layers"]
    return [m.strip() for line in layers for m in re.split(r"[:|]", line)]


def test_lint_imports_keeps_every_contract():
    r = _lint(REPO)
    assert r.returncode == 0, r.stdout[-4000:] + r.stderr[-2000:]
    n = len(CONFIG["contracts"])
    assert f"Contracts: {n} kept, 0 broken." in r.stdout, r.stdout[-2000:]


def _cycles(graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    mods = sorted(m for m in graph.modules if m.split(".")[0] == "combviz")
    adj = {m: sorted(i for i in graph.find_modules_directly_imported_by(m)
                     if i.split(".")[0] == "combviz") for m in mods}
    index, low, on, stack, out, n = {}, {}, set(), [], [], 0
    for root in mods:
        if root in index:
            continue
        work = [(root, iter(adj[root]))]
        index[root] = low[root] = n
        n += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = n
                    n += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(adj[w])))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return out


def test_the_module_graph_has_no_cycle():
    """Not even inside a package, and not through a function-level (lazy) import: grimp sees
    every import statement."""
    assert _cycles(grimp.build_graph("combviz", cache_dir=None)) == []


def test_the_cycle_finder_finds_a_planted_cycle():
    g = grimp.ImportGraph()
    for m in ("combviz", "combviz.a", "combviz.b", "combviz.c", "combviz.d"):
        g.add_module(m)
    g.add_import(importer="combviz.a", imported="combviz.b")
    g.add_import(importer="combviz.b", imported="combviz.c")
    g.add_import(importer="combviz.c", imported="combviz.a")
    g.add_import(importer="combviz.d", imported="combviz.a")
    assert _cycles(g) == [["combviz.a", "combviz.b", "combviz.c"]]


def test_every_module_sits_in_a_layer():
    """A new top-level module or package must be given its layer (pyproject.toml); a package
    split across layers (combviz.design) keeps an __init__ that imports nothing of combviz."""
    layered = _layer_modules()
    graph = grimp.build_graph("combviz", cache_dir=None)
    loose = []
    for m in sorted(graph.modules):
        if m == "combviz" or any(m == x or m.startswith(x + ".") for x in layered):
            continue
        if any(x.startswith(m + ".") for x in layered):  # a split package's __init__
            assert not [i for i in graph.find_modules_directly_imported_by(m)
                        if i.startswith("combviz")], f"{m} imports combviz modules"
            continue
        loose.append(m)
    assert not loose, f"modules in no layer of pyproject.toml's contract: {loose}"


def test_a_planted_back_arrow_breaks_the_contracts(tmp_path):
    """A copy of the package with a back arrow or forbidden import planted for each contract:
    lint-imports fails and names each planted import."""
    shutil.copytree(REPO / "combviz", tmp_path / "combviz",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    shutil.copy(REPO / "pyproject.toml", tmp_path / "pyproject.toml")
    plants = {
        "report/compare.py": "from combviz.studies import ensemble",  # issue 24's own example
        "report/plots.py": "from combviz.calibration import ensemble",
        "studies/fsweep.py": "from combviz.studies import fsweep_run",  # fsweep_run imports it
        "laws/normal.py": "import pybullet",
        "wear/maps.py": "import rerun",
        "record/convert.py": "import viser",
    }
    for rel, line in plants.items():
        f = tmp_path / "combviz" / rel
        f.write_text(f.read_text() + f"\n{line}  # planted\n")
    r = _lint(tmp_path)
    out = " ".join(r.stdout.split())
    assert r.returncode == 1, out[-3000:]
    assert f"Contracts: 0 kept, {len(CONFIG['contracts'])} broken." in out, out[-3000:]
    for needle in ("combviz.report.compare -> combviz.studies",
                   "combviz.report.plots -> combviz.calibration",
                   "No cycles are allowed in combviz.studies", ".fsweep -> .fsweep_run",
                   "combviz.laws.normal -> pybullet", "combviz.wear.maps -> rerun",
                   "combviz.record.convert -> viser"):
        assert needle in out, f"{needle!r} not reported: {out[-3000:]}"


@pytest.mark.parametrize("module", ["combviz.design.load", "combviz.design.model"])
def test_no_spec_package_remains(module):
    """combviz/spec/ is combviz/design/, without a compatibility shim."""
    assert not (REPO / "combviz" / "spec").exists()
    import importlib

    importlib.import_module(module)
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("combviz.spec")


def test_the_generated_layout_lists_every_layer_module_in_its_layer():
    """docs/development.md's table (docs/_gen/reference.py's ``layout``): one row a module of
    the contract, numbered by its layer, in the contract's order."""
    sys.path.insert(0, str(REPO / "docs" / "_gen"))
    try:
        import reference
    finally:
        sys.path.remove(str(REPO / "docs" / "_gen"))
    rows = [r.split("|")[1:3] for r in reference.layout_md().splitlines()[2:] if r]
    layers = next(c for c in CONFIG["contracts"] if c["type"] == "layers")["layers"]
    want = []
    for i, line in enumerate(layers, 1):
        for m in re.split(r"[:|]", line):
            f = REPO.joinpath(*m.strip().split("."))
            shown = f"{f.relative_to(REPO)}/" if f.is_dir() else f"{f.relative_to(REPO)}.py"
            want.append([f" {i} ", f" `{shown}` "])
    assert rows == want
