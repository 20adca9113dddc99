"""The layers point down, and `make lint` says so: lint-imports keeps the contracts of pyproject.toml, every
module of the package is in a layer, and an upward import added to a copy of the package breaks the lint."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
LINT_IMPORTS = [str(Path(sys.executable).with_name("lint-imports")), "--no-logo", "--no-cache"]


def contracts() -> list[dict]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["importlinter"]["contracts"]


def test_every_module_of_the_package_is_in_exactly_one_layer():
    (layers,) = [c["layers"] for c in contracts() if c["type"] == "layers"]
    named = [m.strip() for line in layers for m in line.split("|")]
    package = ROOT / "grader"
    modules = {f"grader.{p.stem}" for p in package.glob("*.py") if p.stem not in ("__init__", "__main__")}
    modules |= {f"grader.{p.name}" for p in package.iterdir() if (p / "__init__.py").is_file()}
    assert sorted(named) == sorted(modules)


def test_the_architecture_page_draws_the_contract():
    """docs/architecture.md's picture of the layers: the contract's lines, top to bottom, with their modules."""
    (layers,) = [c["layers"] for c in contracts() if c["type"] == "layers"]
    page = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    picture = page.split("## Layers")[1].split("```")[1].strip().splitlines()
    drawn = [sorted(m.strip() for m in re.split(r"\s{2,}", line)[0].split("|")) for line in picture]
    assert drawn == [sorted(m.strip().removeprefix("grader.") for m in line.split("|")) for line in layers]


def test_every_subpackage_is_a_package():
    """A folder of modules without __init__.py is left out of the wheel and out of the contracts."""
    for folder in (ROOT / "grader").rglob("*"):
        if folder.is_dir() and folder.name != "__pycache__" and any(folder.glob("*.py")):
            assert (folder / "__init__.py").is_file(), f"{folder} has no __init__.py"


def lint_copy(tmp_path: Path, module: str = "", line: str = "") -> subprocess.CompletedProcess[str]:
    """lint-imports on a copy of the package with ``line`` appended to ``module`` (a path below the root)."""
    shutil.copytree(ROOT / "grader", tmp_path / "grader", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copyfile(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    if module:
        with (tmp_path / module).open("a", encoding="utf-8") as f:
            f.write(f"\n{line}\n")
    # the copy first on the path (the kit's own editable install is found after it)
    return subprocess.run(LINT_IMPORTS, cwd=tmp_path, env={"PYTHONPATH": str(tmp_path), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)


@pytest.mark.slow
def test_the_package_keeps_its_contracts(tmp_path):
    done = lint_copy(tmp_path)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"Contracts: {len(contracts())} kept, 0 broken." in done.stdout


@pytest.mark.slow
@pytest.mark.parametrize("module,line,contract,importer", [
    ("grader/model/results.py", "from ..reports import words", "Layers point down", "grader.model.results"),
    ("grader/kinematics/tree.py", "from ..judge import compare", "Layers point down", "grader.kinematics.tree"),
    ("grader/rubric.py", "from .judge import compare", "Layers point down", "grader.rubric"),
    ("grader/judge/score.py", "from ..engine import harness", "The judge is pure functions", "grader.judge.score"),
    ("grader/engine/execute.py", "from ..judge import compare", "The engine runs cases as data", "grader.engine.execute"),
    ("grader/engine/harness.py", "from ..course import registry", "The engine runs cases as data", "grader.engine.harness"),
    ("grader/reports/feedback.py", "from ..course import registry", "Reports read model values only",
     "grader.reports.feedback"),
])
def test_an_upward_import_fails_the_lint(tmp_path, module, line, contract, importer):
    done = lint_copy(tmp_path, module, line)
    assert done.returncode == 1, done.stdout + done.stderr
    broken = done.stdout.split("Broken contracts")[-1]
    assert contract in broken and re.search(rf"^-\s+{re.escape(importer)} -> ", broken, flags=re.M), broken
