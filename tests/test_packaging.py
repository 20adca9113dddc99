"""Packaging: every third-party module the kit or its tests import is a declared dependency, the
version is written once, the licence file matches the metadata, and the type marker ships."""
from __future__ import annotations

import ast
import functools
import importlib.metadata
import re
import sys
from pathlib import Path

import pytest

import grader

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
# cmeel wheels install these below cmeel.prefix/, so the metadata maps no top-level module to them.
CMEEL = {"pinocchio": "pin", "example_robot_data": "example-robot-data"}


def imported_modules(files: list[Path]) -> set[str]:
    """Top-level names of every absolute import in ``files``, also those inside functions, but for
    those under ``if TYPE_CHECKING:`` (never run)."""
    names = set()
    for path in files:
        tree = ast.parse(path.read_text(), str(path))
        typing_only = {id(n) for block in ast.walk(tree) if isinstance(block, ast.If)
                       and isinstance(block.test, ast.Name) and block.test.id == "TYPE_CHECKING"
                       for statement in block.body for n in ast.walk(statement)}
        for node in ast.walk(tree):
            if id(node) in typing_only:
                continue
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


@functools.cache
def _installed() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def distributions(module: str) -> set[str]:
    found = _installed().get(module, []) or [CMEEL.get(module, module)]
    return {canonical(d) for d in found}


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def declared(requirements: list[str]) -> set[str]:
    return {canonical(re.split(r"[\s<>=!~;\[]", r, maxsplit=1)[0]) for r in requirements}


def third_party(modules: set[str], local: set[str]) -> set[str]:
    return {m for m in modules if m not in sys.stdlib_module_names and m not in local and m != "__future__"}


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_package_imports_only_declared_dependencies():
    """The dependencies, or a feature extra (``audit``) for an optional import; never the test or lint extra."""
    modules = third_party(imported_modules(sorted((ROOT / "grader").rglob("*.py"))), {"grader"})
    features = [r for extra, reqs in PROJECT["optional-dependencies"].items() if extra not in ("test", "lint")
                for r in reqs]
    deps = declared(PROJECT["dependencies"] + features)
    missing = {m: sorted(distributions(m)) for m in modules if not distributions(m) & deps}
    assert not missing, f"imported but in neither [project] dependencies nor a feature extra: {missing}"
    assert {"jupyter-client", "ipython"} <= declared(PROJECT["dependencies"])


@pytest.mark.slow  # seconds of computing: make test-fast leaves it out
def test_the_tests_import_only_declared_test_dependencies():
    files = sorted((ROOT / "tests").glob("*.py"))
    modules = third_party(imported_modules(files), {"grader"} | {p.stem for p in files})
    # the suite runs where `make install` put the grading extra too (the Pinocchio stack)
    extras = PROJECT["optional-dependencies"]
    deps = declared(PROJECT["dependencies"]) | declared(extras["test"]) | declared(extras["grade"])
    missing = {m: sorted(distributions(m)) for m in modules if not distributions(m) & deps}
    assert not missing, f"imported by the tests but in neither dependencies nor the test or grade extra: {missing}"


def test_the_version_is_written_once():
    assert "version" not in PROJECT and "version" in PROJECT["dynamic"]
    assert importlib.metadata.version("kinegrade") == grader.__version__, "reinstall: make install"


def test_the_licence_file_matches_the_metadata():
    assert PROJECT["license"] == {"text": "MIT"}
    assert (ROOT / "LICENSE").read_text().startswith("MIT License\n")


@pytest.mark.parametrize("marker", ["py.typed"])
def test_the_type_marker_ships_with_the_package(marker):
    assert (ROOT / "grader" / marker).is_file()
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    assert marker in package_data["grader"]
