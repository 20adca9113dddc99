"""The light student install: `kinegrade check` works in an environment without Pinocchio and
example-robot-data, on a student's copy (notebooks and data/ only), and without bubblewrap (as on macOS
and Windows) it says so in one quiet line.

The environment is built from this machine's own installed files, so the test is fast and needs no
network: a fresh venv whose site-packages holds (hard links to) exactly the distributions that the
kit's core dependencies in pyproject.toml pull in, and the kit's package. Nothing of the grading extra
is there, so anything that imports it fails, as it would for a student."""
from __future__ import annotations

import importlib.metadata as metadata
import os
import re
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent
GRADING_EXTRA = {"pin", "example-robot-data", "example-robot-data-loaders"}


def project() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def test_the_pinocchio_stack_is_an_extra_not_a_dependency():
    core = {canonicalize_name(Requirement(r).name) for r in project()["dependencies"]}
    extra = {canonicalize_name(Requirement(r).name) for r in project()["optional-dependencies"]["grade"]}
    assert not core & GRADING_EXTRA
    assert extra - {"setuptools"} == GRADING_EXTRA  # setuptools: release builds the students' wheel


def closure(requirements: list[str]) -> set[str]:
    """The installed distributions that ``requirements`` need, transitively (markers evaluated here,
    extras not requested)."""
    seen: set[str] = set()
    todo = [Requirement(r) for r in requirements]
    while todo:
        req = todo.pop()
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        name = canonicalize_name(req.name)
        if name in seen:
            continue
        seen.add(name)
        todo += [Requirement(r) for r in metadata.distribution(name).requires or ()]
    return seen


def link_tree(source: Path, target: Path) -> None:
    shutil.copytree(source, target, copy_function=os.link, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__"))


@pytest.fixture(scope="module")
def light_python(tmp_path_factory) -> Path:
    env = tmp_path_factory.mktemp("light") / "venv"
    subprocess.run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", "--without-pip", str(env)],
                   check=True)
    python = env / "bin" / "python"
    site = Path(subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                               capture_output=True, text=True, check=True).stdout.strip())
    here = Path(sysconfig.get_path("purelib"))
    needed = closure(project()["dependencies"])
    assert not needed & GRADING_EXTRA
    for name in sorted(needed):
        dist = metadata.distribution(name)
        tops = {Path(str(f)).parts[0] for f in dist.files or () if not str(f).startswith("..")} - {"__pycache__"}
        for top in tops:
            source = here / top
            if source.is_dir():
                link_tree(source, site / top)
            elif source.is_file() and not (site / top).exists():
                os.link(source, site / top)
    link_tree(ROOT / "grader", site / "grader")
    # the kit's own metadata, as `pip install kinegrade` leaves it (its `kernel` extra is the allowlist)
    kit = metadata.distribution("kinegrade")
    info = site / f"kinegrade-{kit.version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: kinegrade\nVersion: {kit.version}\n"
                                   + "".join(f"Requires-Dist: {r}\n" for r in kit.requires or ()))
    done = subprocess.run([str(python), "-c", "import pinocchio"], capture_output=True, text=True)
    assert done.returncode != 0 and "No module named 'pinocchio'" in done.stderr
    done = subprocess.run([str(python), "-c", "import example_robot_data"], capture_output=True, text=True)
    assert done.returncode != 0
    return python


@pytest.fixture
def students_copy(tmp_path) -> Path:
    """What GitHub Classroom gives a student: the released notebooks and data/, no kit, no solutions/."""
    repo = tmp_path / "repo"
    shutil.copytree(ROOT / "assignments" / "data", repo / "data")
    for name in ("01_rotations", "02_quaternions"):
        shutil.copyfile(ROOT / "assignments" / f"{name}.ipynb", repo / f"{name}.ipynb")
    # a finished FK notebook: its public cases use the shipped robot trees and stored expectations; a finished
    # IK notebook: its public cases read the course's clips from data/bvh/ beside the notebooks
    for name in ("03_forward_kinematics", "05_inverse_kinematics"):
        shutil.copyfile(ROOT / "examples" / "submissions" / "ada_complete" / f"{name}.ipynb", repo / f"{name}.ipynb")
    return repo


@pytest.mark.slow
def test_check_runs_in_the_light_environment_without_bubblewrap(light_python, students_copy, tmp_path):
    empty_kit = tmp_path / "kit"  # no solutions/, no assignments/: like a pip-installed kit
    empty_kit.mkdir()
    no_bwrap = tmp_path / "bin"  # a PATH with Python but no bwrap, as on macOS or Windows
    no_bwrap.mkdir()
    env = {"PATH": f"{no_bwrap}", "HOME": str(tmp_path), "LANG": "C.UTF-8"}
    notebooks = sorted(p.name for p in students_copy.glob("*.ipynb"))
    done = subprocess.run([str(light_python), "-m", "grader", "--root", str(empty_kit), "check", *notebooks,
                           "--timeout", "120"], capture_output=True, text=True, cwd=students_copy, env=env,
                          timeout=600)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert "Traceback" not in done.stderr
    stderr = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(stderr) == 1 and stderr[0].startswith("note: running without a sandbox") and "warning" not in stderr[0], stderr
    out = done.stdout
    for name in ("01_rotations", "02_quaternions"):  # as released: blank, said once per notebook
        assert f"{name}.ipynb: blank: every graded function still raises NotImplementedError" in out
    assert re.search(r"ok   forward_kinematics +3/3 public cases", out)
    for name in ("03_forward_kinematics", "05_inverse_kinematics"):
        assert f"{name}.ipynb: 100.00 / 100.00 points on the public cases" in out
    assert re.search(r"ok   pin_foot +\d+/\d+ public cases", out)


@pytest.mark.slow
def test_grading_without_the_extra_names_it(light_python, tmp_path):
    done = subprocess.run([str(light_python), "-m", "grader", "grade", str(ROOT / "examples" / "submissions"),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "pip install 'kinegrade[grade]'" in done.stderr
    assert not (tmp_path / "out").exists()
