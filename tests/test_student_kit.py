"""What `kinegrade release` gives students to install the checker: the wheel (the package alone, no master and no
solution code in it), kit/requirements.txt and check.yml pointing at it or at a pinned URL, no placeholder."""
from __future__ import annotations

import hashlib
import json
import re
import subprocess
import sys
import zipfile

import pytest
import yaml
from helpers import NOTEBOOKS

from grader.course.masters import BEGIN, END
from grader.errors import UsageError
from grader.student_kit import (
    REQUIREMENTS,
    WORKFLOW,
    PackageSource,
    build_wheel,
    kit_files,
    requirements_text,
    wheel_name,
    wheel_problems,
    workflow_text,
)


def _code_lines(text: str) -> list[str]:
    """``text``'s code lines, stripped, whitespace runs as one space, comments and blank lines left out."""
    return [re.sub(r"\s+", " ", line.strip()) for line in text.splitlines()
            if line.strip() and not line.strip().startswith("#")]


def solution_regions(layout) -> list[tuple[str, list[str]]]:
    """Every solution region of the masters, as code lines (see :func:`_code_lines`)."""
    regions = []
    for path in sorted(layout.solutions.glob("*.ipynb")):
        for cell in json.loads(path.read_text(encoding="utf-8"))["cells"]:
            source = "".join(cell["source"])
            for body in re.findall(rf"^[ \t]*{BEGIN}[ \t]*\n(.*?)^[ \t]*{END}", source, re.M | re.S):
                regions.append((path.name, _code_lines(body)))
    return regions


@pytest.fixture(scope="module")
def wheel(tmp_path_factory, layout):
    return build_wheel(layout, tmp_path_factory.mktemp("kit"))


@pytest.mark.slow
def test_the_wheel_is_the_package_alone_with_no_master_and_no_solution_code(wheel, layout):
    assert wheel.name == wheel_name() and wheel_problems(wheel) == []
    with zipfile.ZipFile(wheel) as archive:
        names = archive.namelist()
        texts = {name: archive.read(name).decode("utf-8", "replace") for name in names}
    assert "grader/cli.py" in names and "grader/rubrics/01_rotations.toml" in names
    assert not [n for n in names if n.endswith(".ipynb") or n.split("/")[0] in ("solutions", "examples", "tests")]
    assert not [n for n in names if not n.startswith(("grader/", "kinegrade-"))]
    # No master's solution region is in it whole. (The grader's own math shares single lines with them:
    # grader/kinematics/geometry.py, the course modules' detectors and independent answers.)
    regions = [(name, lines) for name, lines in solution_regions(layout) if len(lines) >= 2]
    assert len(regions) > 40  # the masters' solutions are there to look for
    shipped = "\n".join(line for text in texts.values() for line in _code_lines(text))
    leaked = [name for name, lines in regions if "\n".join(lines) in shipped]
    assert not leaked, f"a master's solution region is in the wheel: {leaked}"
    # the public cases' expected outputs travel in the released data/, not in the package
    assert not [n for n in names if n.endswith((".json", ".bvh"))]


@pytest.mark.slow
def test_the_wheel_is_the_same_for_the_same_source(wheel, layout, tmp_path):
    again = build_wheel(layout, tmp_path)
    assert again.read_bytes() == wheel.read_bytes()  # so the SHA-256 pinned in check.yml holds until the kit changes


def test_a_wheel_with_more_than_the_package_is_refused(tmp_path):
    bad = tmp_path / wheel_name()
    with zipfile.ZipFile(bad, "w") as archive:
        archive.writestr("grader/cli.py", "")
        archive.writestr("solutions/01_rotations.ipynb", "{}")
        archive.writestr("examples/notes.txt", "")
    problems = wheel_problems(bad)
    assert any("notebook" in p and "01_rotations" in p for p in problems)
    assert any("examples/notes.txt" in p for p in problems)


@pytest.mark.parametrize("given,says", [
    ("http://example.org/kit/", "https://"),
    ("ftp://example.org/kit/", "https://"),
    ("https:///kit/", "https://"),
    ("https://github.com/COURSE/kinegrade/releases/download/v1/", "placeholder COURSE"),
    ("https://example.org/kit/kinegrade.whl", "under its own name"),
    ("https://example.org/kit/kinegrade-9.9.9-py3-none-any.whl", "under its own name"),
    ("git+https://github.com/someone/kinegrade", "https://"),
])
def test_a_package_url_that_pip_could_not_use_is_refused(given, says):
    with pytest.raises(UsageError, match=re.escape(says)):
        PackageSource.parse(given)


def test_a_folder_url_gets_the_wheel_name_and_a_file_url_is_kept():
    assert PackageSource.parse(None).url is None
    assert PackageSource.parse("https://example.org/kit/").url == f"https://example.org/kit/{wheel_name()}"
    assert PackageSource.parse(f"https://example.org/{wheel_name()}").url == f"https://example.org/{wheel_name()}"


def test_the_workflow_and_requirements_name_one_place_with_no_placeholder():
    digest = hashlib.sha256(b"a wheel").hexdigest()
    for source in (PackageSource(), PackageSource.parse("https://example.org/kit/")):
        workflow = workflow_text(source, NOTEBOOKS, digest)
        requirements = requirements_text(source, digest)
        assert "COURSE" not in workflow + requirements and "INSTRUCTOR" not in workflow
        package = yaml.safe_load(workflow)["env"]["KINEGRADE_PACKAGE"]
        wanted = [line for line in requirements.splitlines() if line and not line.startswith("#")]
        assert len(wanted) == 1
        with_jupyter = package.replace("kinegrade @", "kinegrade[student] @") if source.url else f"{package}[student]"
        assert wanted == [with_jupyter]  # the checker from the same place, with JupyterLab
        if source.url:  # pinned: pip refuses a wheel at that address with other bytes
            assert package == f"kinegrade @ https://example.org/kit/{wheel_name()}#sha256={digest}"
        else:
            assert package == f"./kit/{wheel_name()}"


def test_a_pinned_url_needs_the_built_wheel(tmp_path):
    with pytest.raises(UsageError, match="pins the wheel"):
        kit_files(tmp_path, PackageSource.parse("https://example.org/kit/"), NOTEBOOKS, None)
    files = kit_files(tmp_path, PackageSource(), NOTEBOOKS, None)
    assert set(files) == {tmp_path / WORKFLOW, tmp_path / REQUIREMENTS, tmp_path / ".gitignore"}
    assert ".venv/" in files[tmp_path / ".gitignore"].splitlines()  # the README makes the venv inside the repository


def test_the_committed_release_ships_the_workflow_requirements_and_gitignore(layout):
    released = layout.assignments
    files = kit_files(released, PackageSource(), NOTEBOOKS, None)
    for path, text in files.items():
        assert path.read_text(encoding="utf-8") == text, f"{path} is stale: run `kinegrade release`"


@pytest.mark.slow
def test_pip_takes_the_pinned_url_only_with_the_wheels_own_bytes(wheel, tmp_path):
    """The requirement check.yml gets with --package-url, as pip reads it (a file:// address stands for the
    instructor's https:// one): it installs the built wheel and refuses one with other bytes."""
    folder = tmp_path / "published"
    folder.mkdir()
    (folder / wheel.name).write_bytes(wheel.read_bytes())
    source = PackageSource.parse(folder.as_uri() + "/")
    digest = hashlib.sha256(wheel.read_bytes()).hexdigest()

    def dry_run(requirement: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "pip", "install", "--dry-run", "--no-deps", "--ignore-installed",
                               "--no-index", requirement], capture_output=True, text=True, timeout=300)

    done = dry_run(source.requirement(digest))
    assert done.returncode == 0 and "Would install kinegrade" in done.stdout, done.stderr
    done = dry_run(source.requirement("0" * 64))
    assert done.returncode != 0 and "hash" in done.stderr.lower()
