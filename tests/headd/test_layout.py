"""The package's shape: one import root, and imports that run one way.

The folders ``drivers/`` and ``sim/`` are installed as ``headd.drivers`` and ``headd.sim``
(pyproject.toml's package-dir). ``headd.drivers`` imports nothing else of headd,
``headd.sim`` only ``headd.drivers``, and nothing under ``drivers/`` names the simulator.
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
FOLDER_OF = {"headd.drivers": ROOT / "drivers", "headd.sim": ROOT / "sim"}
MAY_IMPORT = {"headd.drivers": ("headd.drivers",), "headd.sim": ("headd.drivers", "headd.sim")}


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


# A unit's truth (sim/unit.py) is what headd must find out, never read: outside the
# simulator only `headd sim truth` (headd/cli/sim.py) may import it.
TRUTH_MODULE = "headd.sim.unit"
MAY_READ_TRUTH = {"headd/cli/sim.py"}


def reads_the_truth(source: str) -> bool:
    parent, name = TRUTH_MODULE.rsplit(".", 1)
    named = any(isinstance(node, ast.ImportFrom) and node.module == parent
                and any(a.name == name for a in node.names) for node in ast.walk(ast.parse(source)))
    return named or any(m == TRUTH_MODULE or m.startswith(TRUTH_MODULE + ".")
                        for m in headd_imports(source))


def test_only_sim_truth_reads_a_units_truth():
    assert reads_the_truth("from headd.sim.unit import draw_unit")
    assert reads_the_truth("def f():\n    import headd.sim.unit as u\n")
    assert reads_the_truth("from headd.sim import scene, unit")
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


def test_the_wheel_holds_the_web_page(wheel):
    """headd web's page is package data: every file of headd/web/static/ is in the wheel."""
    names = set(zipfile.ZipFile(wheel).namelist())
    static = sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "headd" / "web" /
                                                             "static").iterdir())
    assert static == ["headd/web/static/index.html", "headd/web/static/page.js"]
    assert set(static) <= names
