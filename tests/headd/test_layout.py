"""The package's shape: one import root, and imports that run one way.

The folders ``drivers/`` and ``sim/`` are installed as ``headd.drivers`` and ``headd.sim``
(pyproject.toml's package-dir). ``headd.drivers`` imports nothing else of headd,
``headd.sim`` only ``headd.drivers``, the configuration (``headd.config``, the ground floor
every feature reads its settings from) only ``headd.drivers``; nothing under ``drivers/``
names the simulator, and no module imports, through others, itself.
"""

from __future__ import annotations

import ast
import pathlib
import re
import shutil
import subprocess
import sys
import zipfile

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
FOLDER_OF = {"headd.drivers": ROOT / "drivers", "headd.sim": ROOT / "sim",
             "headd.config": ROOT / "headd" / "config"}
MAY_IMPORT = {"headd.drivers": ("headd.drivers",), "headd.sim": ("headd.drivers", "headd.sim"),
              "headd.config": ("headd.drivers", "headd.config")}


def headd_imports(source: str) -> list[str]:
    """The modules of headd a source file imports (absolute imports; relative ones are
    not used in this project and are reported as such)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.split(".")[0] in ("headd", "drivers",
                                                                             "sim")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                found.append("." * node.level + (node.module or ""))
            elif node.module and node.module.split(".")[0] in ("headd", "drivers", "sim"):
                found.append(node.module)
    return found


def forbidden_imports(package: str, source: str) -> list[str]:
    allowed = MAY_IMPORT[package]
    return [m for m in headd_imports(source)
            if not any(m == a or m.startswith(a + ".") for a in allowed)]


def names_the_simulator(source: str) -> list[str]:
    """String constants (docstrings too) that name the simulator's package."""
    return [node.value[:60] for node in ast.walk(ast.parse(source))
            if isinstance(node, ast.Constant) and isinstance(node.value, str)
            and re.search(r"\bsim\b", node.value)]


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_imports_run_one_way(package):
    offenders = {str(p.relative_to(ROOT)): bad for p in sorted(FOLDER_OF[package].rglob("*.py"))
                 if (bad := forbidden_imports(package, p.read_text()))}
    assert offenders == {}


def test_nothing_under_drivers_names_the_simulator():
    offenders = {str(p.relative_to(ROOT)): bad for p in sorted((ROOT / "drivers").rglob("*.py"))
                 if (bad := names_the_simulator(p.read_text()))}
    assert offenders == {}


def test_the_checks_catch_what_they_are_for():
    assert forbidden_imports("headd.drivers", "from headd.sim.mechanics import SimHead") == [
        "headd.sim.mechanics"]
    assert forbidden_imports("headd.drivers", "import headd.bus") == ["headd.bus"]
    assert forbidden_imports("headd.sim", "from headd.explorer import Explorer") == [
        "headd.explorer"]
    assert forbidden_imports("headd.sim", "from drivers.model import KIEL") == ["drivers.model"]
    assert forbidden_imports("headd.sim", "from ..drivers import model") == ["..drivers"]
    assert forbidden_imports("headd.sim", "from headd.drivers import pmac") == []
    assert names_the_simulator('TABLE = {"x": ("sim.backend", "SimController")}') != []


# The import graph of the whole package, from the source: a module's edges are every
# import it makes, at module level, inside a function and under TYPE_CHECKING alike. A
# function-level import only defers a circle to the first call (and hides it from a
# reader), and a TYPE_CHECKING one is the same dependency for the type checker and for
# whoever reads the module: each is one way two modules lean on each other. An edge goes
# to the module named (``from P import n``: P.n if that is a module, else P); the parent
# packages an import runs first are no edge, or every package would import itself.
def module_files() -> dict[str, pathlib.Path]:
    """Every module of the one import root, by its name (a package by its __init__)."""
    found = {}
    for root, folder in (("headd", ROOT / "headd"), ("headd.drivers", ROOT / "drivers"),
                         ("headd.sim", ROOT / "sim")):
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            parts = parts[:-1] if parts[-1] == "__init__" else parts
            found[".".join((root, *parts))] = path
    return found


def imported_modules(name: str, source: str, modules: set[str]) -> set[str]:
    """The modules of ``modules`` that module ``name`` imports, anywhere in its source."""
    is_package = any(m.startswith(name + ".") for m in modules)
    package = name if is_package else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base]) if base else ".".join(up)
            found |= {f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                      for a in node.names}
    return (found & modules) - {name}


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    """Each module's imports among ``sources`` (module name -> its source)."""
    modules = set(sources)
    return {name: imported_modules(name, source, modules) for name, source in sources.items()}


def import_cycles(graph: dict[str, set[str]]) -> list[tuple[list[str], list[str]]]:
    """Each knot of modules that import each other (a strongly connected component,
    Tarjan's): one shortest circle through it, [a, b, ..., a], and all its modules."""
    order: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    knots: list[set[str]] = []

    def visit(v: str) -> None:
        order[v] = low[v] = len(order)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in order:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], order[w])
        if low[v] == order[v]:
            knot = {stack.pop()}
            while v not in knot:
                knot.add(stack.pop())
            if len(knot) > 1:
                knots.append(knot)

    for v in sorted(graph):
        if v not in order:
            visit(v)
    return sorted((_shortest_circle(graph, knot), sorted(knot)) for knot in knots)


def _shortest_circle(graph: dict[str, set[str]], knot: set[str]) -> list[str]:
    start = min(knot)
    paths = {start: [start]}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & knot):
                if w == start:
                    return [*paths[v], start]
                if w not in paths:
                    paths[w] = [*paths[v], w]
                    nxt.append(w)
        frontier = nxt
    raise AssertionError(f"{sorted(knot)} is no knot")


def test_no_module_imports_itself_through_others():
    sources = {name: path.read_text() for name, path in module_files().items()}
    assert {"headd.config", "headd.backends", "headd.drivers.model", "headd.sim.scene",
            "headd.daemon.state"} <= set(sources)
    cycles = [f"{' -> '.join(circle)} (the knot: {', '.join(knot)})"
              for circle, knot in import_cycles(import_graph(sources))]
    assert not cycles, "modules that import themselves through others:\n" + "\n".join(cycles)


def test_the_cycle_check_catches_what_it_is_for():
    sources = {
        "headd.a": "from headd.b import x\n",
        "headd.b": "def f():\n    import headd.c\n",
        "headd.c": "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                   "    from headd import a\n",
        "headd.p": "", "headd.p.q": "from headd.p import r\n",   # a package, its modules
        "headd.p.r": "from . import q\n",
        "headd.d": "import headd.p.q\nfrom headd.e import y\n", "headd.e": "import os\n",
    }
    graph = import_graph(sources)
    assert graph["headd.d"] == {"headd.p.q", "headd.e"}
    assert import_cycles(graph) == [
        (["headd.a", "headd.b", "headd.c", "headd.a"], ["headd.a", "headd.b", "headd.c"]),
        (["headd.p.q", "headd.p.r", "headd.p.q"], ["headd.p.q", "headd.p.r"])]


def test_the_configuration_loads_no_feature_and_no_simulator():
    """``import headd.config`` (every command reads a config first) pulls in neither
    OpenCV nor the simulator: the config names backends, scenes and ROS names without
    importing what they name."""
    code = ("import headd.config, sys; "
            "print(' '.join(sorted(m for m in sys.modules if m == 'cv2' or "
            "m.startswith(('cv2.', 'headd.')))))")   # cv2, and headd's own below the root
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            timeout=60, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    loaded = result.stdout.split()
    assert "headd.config" in loaded
    assert [m for m in loaded if m == "cv2" or m.startswith("cv2.")] == []
    assert [m for m in loaded if m == "headd.sim" or m.startswith("headd.sim.")] == []
    assert [m for m in loaded if not m.startswith(("headd.config", "headd.drivers"))] == []


# A unit's truth (sim/unit.py, printed by sim/truth.py) is what headd must find out, never
# read: outside the simulator only `headd sim truth` (headd/cli/sim.py) may import it.
TRUTH_MODULES = ("headd.sim.unit", "headd.sim.truth")
MAY_READ_TRUTH = {"headd/cli/sim.py"}


def reads_the_truth(source: str) -> bool:
    for module in TRUTH_MODULES:
        parent, name = module.rsplit(".", 1)
        if any(isinstance(node, ast.ImportFrom) and node.module == parent
               and any(a.name == name for a in node.names)
               for node in ast.walk(ast.parse(source))):
            return True
    return any(m == t or m.startswith(t + ".") for m in headd_imports(source)
               for t in TRUTH_MODULES)


def test_only_sim_truth_reads_a_units_truth():
    assert reads_the_truth("from headd.sim.unit import draw_unit")
    assert reads_the_truth("def f():\n    import headd.sim.unit as u\n")
    assert reads_the_truth("from headd.sim import scene, unit")
    assert reads_the_truth("from headd.sim.truth import truth_json")
    assert not reads_the_truth("from headd.sim.backend import SimStereoCamera")
    readers = {str(p.relative_to(ROOT)) for folder in ("headd", "drivers")
               for p in (ROOT / folder).rglob("*.py") if reads_the_truth(p.read_text())}
    assert readers == MAY_READ_TRUTH


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> pathlib.Path:
    # Built from a copy: setuptools leaves a build/ folder in the tree it builds.
    tree, out = tmp_path_factory.mktemp("tree"), tmp_path_factory.mktemp("wheel")
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, tree / name)
    for folder in ("headd", "drivers", "sim"):
        shutil.copytree(ROOT / folder, tree / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out),
                    str(tree)], check=True, capture_output=True, timeout=300)
    return next(out.glob("headd-*.whl"))


@pytest.mark.parametrize("suffix", [".py", ".toml"])
def test_the_wheel_holds_every_module_under_the_one_root(wheel, suffix):
    """Every module, and every data file (the TRC controller's built-in dialect,
    drivers/pmac.toml), where the tree has it."""
    names = {n for n in zipfile.ZipFile(wheel).namelist() if n.endswith(suffix)}
    expected = set()
    for folder, root in (("headd", "headd"), ("drivers", "headd/drivers"), ("sim", "headd/sim")):
        for p in (ROOT / folder).rglob(f"*{suffix}"):
            expected.add(f"{root}/{p.relative_to(ROOT / folder).as_posix()}")
    assert names == expected and expected
    assert not any(n.split("/")[0] in ("drivers", "sim") for n in names)


def test_installed_there_is_no_top_level_drivers_or_sim(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True, timeout=300)
    code = ("import importlib.util as u, headd.drivers, headd.sim; "
            "from headd.drivers.dialect import builtin_dialect; "
            "print(headd.drivers.__file__.startswith(sys.argv[1]), "
            "u.find_spec('drivers'), u.find_spec('sim'), builtin_dialect().format_line([]) == '')")
    result = subprocess.run([sys.executable, "-P", "-c", "import sys; " + code, str(target)],
                            capture_output=True, text=True, cwd=tmp_path, timeout=60,
                            env={"PYTHONPATH": str(target)})
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["True", "None", "None", "True"]   # the dialect loads


def test_ci_runs_the_readmes_test_command():
    """One command to check the tree: what .ci/run runs is what the README tells you to."""
    ci = [line for line in (ROOT / ".ci" / "run").read_text().splitlines()
          if "pytest" in line and not line.startswith("#")]
    assert len(ci) == 1, ci
    assert "ruff check ." in ci[0]
    readme = [line.strip() for line in (ROOT / "README.md").read_text().splitlines()]
    assert ci[0].strip() in readme


README_MAX_LINES = 250


def test_the_readme_starts_short_and_reaches_every_doc():
    """The README is what headd is, the two set-up commands, a tour and links (at most
    250 lines); every file of docs/ is reachable from it, link by link, and every link
    between them leads to a file of the tree."""
    readme = ROOT / "README.md"
    assert len(readme.read_text().splitlines()) <= README_MAX_LINES
    reached, todo = {readme}, [readme]
    while todo:
        page = todo.pop()
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", page.read_text()):
            if "://" in target:
                continue
            path = (page.parent / target).resolve()
            assert path.exists(), f"{page.relative_to(ROOT)} links to {target}: no such file"
            if path.suffix == ".md" and path not in reached:
                reached.add(path)
                todo.append(path)
    docs = {p.resolve() for p in (ROOT / "docs").iterdir() if p.suffix in (".md", ".png")}
    linked = reached | {(page.parent / t).resolve() for page in reached
                        for t in re.findall(r"\]\(([^)#\s]+\.png)\)", page.read_text())}
    assert sorted(p.name for p in docs - linked) == []


def test_the_wheel_holds_the_web_page(wheel):
    """headd web's page is package data: every file of headd/web/static/ is in the wheel."""
    names = set(zipfile.ZipFile(wheel).namelist())
    static = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "headd" / "web" /
                                                             "static").iterdir())
    assert static == ["headd/web/static/index.html", "headd/web/static/page.js"]
    assert set(static) <= names


@pytest.mark.parametrize("args", [("status", "--help"), ("stop", "--connect", "PORT")])
def test_a_client_command_starts_without_numpy_or_opencv(args):
    """``headd status`` or ``stop`` (a client's start and its failure, no daemon there)
    loads neither numpy nor OpenCV: they were half a client's start-up, for the images and
    the sight lines only some commands have."""
    from tests.conftest import free_port

    args = tuple(f"tcp/127.0.0.1:{free_port()}" if a == "PORT" else a for a in args)
    result = subprocess.run([sys.executable, "-X", "importtime", "-m", "headd", *args],
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    loaded = [line.rsplit("|", 1)[-1].strip() for line in result.stderr.splitlines()
              if line.startswith("import time:")]
    assert "headd.cli" in loaded and "zenoh" in loaded, result.stderr[-2000:]
    assert [m for m in loaded if m.split(".")[0] in ("numpy", "cv2")] == []
    if args[0] == "stop":
        assert result.returncode == 1 and "cannot reach the daemon" in result.stderr
