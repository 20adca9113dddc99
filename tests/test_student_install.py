"""A student's install, as the README says it, from a released folder alone: `kinegrade release` run on a copy of
the kit, the released assignments/ made a fresh repository (no kit, no solutions/), a fresh virtual environment
with nothing but the README's student steps, run literally; then Jupyter runs a notebook and `kinegrade check`
checks one. And the released workflow's steps, run as GitHub's runner would from a fresh clone of that repository.

Slow (pip installs from the package index); the machine's pip configuration is used as it is."""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from helpers import NOTEBOOKS

# one process releases the kit and installs the student once (the module fixtures) for all three tests
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("student_install")]

ROOT = Path(__file__).resolve().parent.parent
#: The checker with JupyterLab: at most this much in the student's virtual environment (its files' sizes).
MAX_VENV_MB = 400


def _kit_copy(target: Path) -> Path:
    """The kit as an instructor has it: its package, masters, assignments and examples."""
    for folder in ("grader", "solutions", "assignments", "examples"):
        shutil.copytree(ROOT / folder, target / folder, symlinks=True,
                        ignore=shutil.ignore_patterns("__pycache__", "*.whl", "kinegrade-check.md"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copyfile(ROOT / name, target / name)
    return target


def _student_path(tmp: Path) -> str:
    """A PATH with a plain `python` (the base interpreter, as a student's), git and the system's tools."""
    folder = tmp / "bin"
    folder.mkdir(exist_ok=True)
    python = Path(getattr(sys, "_base_executable", sys.executable)).resolve()
    for name in ("python", "python3"):
        if not (folder / name).exists():
            (folder / name).symlink_to(python)
    return f"{folder}:/usr/bin:/bin"


def _env(tmp: Path, **extra: str) -> dict[str, str]:
    """Nothing of this session's: no KINEGRADE_*, PYTHONPATH or VIRTUAL_ENV; pip's own configuration kept."""
    keep = {k: v for k, v in os.environ.items() if k.startswith("PIP_") or k in ("LANG", "SSL_CERT_FILE")}
    home = tmp / "home"
    home.mkdir(exist_ok=True)
    return {**keep, "PATH": _student_path(tmp), "HOME": str(home), "LANG": "C.UTF-8", **extra}


def _run(command: str, cwd: Path, env: dict[str, str], timeout: int = 1800) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-e", "-o", "pipefail", "-c", command], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _git(repo: Path, *args: str) -> None:
    subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.org", *args], cwd=repo, check=True,
                   capture_output=True)


@pytest.fixture(scope="module")
def released(tmp_path_factory) -> Path:
    """`kinegrade release` on a copy of the kit: its assignments/, the wheel built now."""
    kit = _kit_copy(tmp_path_factory.mktemp("kit") / "kit")
    done = subprocess.run([sys.executable, "-m", "grader", "--root", str(kit), "release"], capture_output=True,
                          text=True, timeout=1200)
    assert done.returncode == 0, done.stderr
    assert (kit / "assignments" / "kit").is_dir(), done.stdout
    return kit / "assignments"


@pytest.fixture(scope="module")
def template(released, tmp_path_factory) -> Path:
    """The template repository: the released folder's contents at its root, committed (the wheel too)."""
    repo = tmp_path_factory.mktemp("template") / "template"
    shutil.copytree(released, repo)
    _git(repo, "init", "-q", "-b", "main")
    _git(repo, "add", "-A")
    _git(repo, "commit", "-q", "-m", "assignments")
    tracked = subprocess.run(["git", "ls-files"], cwd=repo, capture_output=True, text=True, check=True).stdout.split()
    assert any(re.fullmatch(r"kit/kinegrade-.*\.whl", name) for name in tracked)
    assert not [name for name in tracked if name.startswith("solutions/") or "BEGIN SOLUTION" in name]
    return repo


def readme_student_steps() -> list[str]:
    """The shell lines of the README's student block, as written."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text[text.index("**Installing and checking.**"):]
    block = re.search(r"```sh\n(.*?)```", section, re.S).group(1)
    return [line for line in block.splitlines() if line.strip()]


@pytest.fixture(scope="module")
def student(template, tmp_path_factory) -> tuple[Path, dict[str, str]]:
    """A student's clone of the template, with the README's steps run in it, literally, in one shell."""
    tmp = tmp_path_factory.mktemp("student")
    repo = tmp / "repo"
    subprocess.run(["git", "clone", "-q", str(template), str(repo)], check=True, capture_output=True)
    env = _env(tmp)
    steps = readme_student_steps()
    assert steps[0].startswith("python -m venv") and steps[-1].startswith("kinegrade check")
    done = _run("\n".join(steps), repo, env)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "blank: every graded function still raises NotImplementedError" in done.stdout  # the untouched notebook
    return repo, {**env, "PATH": f"{repo / '.venv' / 'bin'}:{env['PATH']}", "VIRTUAL_ENV": str(repo / ".venv")}


def _size_mb(folder: Path) -> float:
    return sum(p.lstat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink()) / 2**20


def test_the_readme_steps_install_the_checker_and_jupyter_from_the_released_folder(student):
    repo, env = student
    where = subprocess.run(["python", "-c", "import grader, sys; print(grader.__file__); print(sys.prefix)"],
                           cwd=repo, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert where[0].startswith(str(repo / ".venv")) and where[1] == str(repo / ".venv")  # the wheel, not a checkout
    size = _size_mb(repo / ".venv")
    assert size < MAX_VENV_MB, f"the student's environment holds {size:.0f} MB"
    status = subprocess.run(["git", "status", "--porcelain"], cwd=repo, env=env, capture_output=True, text=True)
    assert status.stdout == "", "the venv and check's feedback file are left out of commits"
    # Jupyter opens and runs a notebook: a finished one, run by nbconvert as JupyterLab's kernel runs it
    done = subprocess.run(["jupyter", "lab", "--version"], cwd=repo, env=env, capture_output=True, text=True)
    assert done.returncode == 0 and re.match(r"\d+\.", done.stdout), done.stderr
    shutil.copyfile(ROOT / "examples" / "submissions" / "ada_complete" / "01_rotations.ipynb", repo / "01_rotations.ipynb")
    done = subprocess.run(["jupyter", "nbconvert", "--to", "notebook", "--execute", "--output", "ran.ipynb",
                           "01_rotations.ipynb"], cwd=repo, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0 and (repo / "ran.ipynb").is_file(), done.stderr


def test_check_in_the_students_environment(student, tmp_path):
    repo, env = student
    shutil.copyfile(ROOT / "assignments" / "03_forward_kinematics.ipynb", repo / "03_forward_kinematics.ipynb")
    done = subprocess.run(["kinegrade", "check", "03_forward_kinematics.ipynb"], cwd=repo, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    assert len(lines) <= 20 and any("blank: every graded function still raises" in line for line in lines), done.stdout
    assert "kinegrade release" not in done.stdout + done.stderr and "Traceback" not in done.stderr
    # a student's own mistakes, at the student's line
    shutil.copyfile(ROOT / "examples" / "submissions" / "carla_buggy" / "02_quaternions.ipynb", repo / "02_quaternions.ipynb")
    done = subprocess.run(["kinegrade", "check", "02_quaternions.ipynb"], cwd=repo, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0 and "FAIL quat_mul" in done.stdout and "hint:" in done.stdout, done.stdout
    assert (repo / "kinegrade-check.md").is_file()
    # without data/ beside the notebooks: what to copy, exit 2
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    shutil.copyfile(repo / "02_quaternions.ipynb", elsewhere / "02_quaternions.ipynb")
    done = subprocess.run(["kinegrade", "check", "02_quaternions.ipynb"], cwd=elsewhere, env=env, capture_output=True,
                          text=True)
    assert done.returncode == 2 and "copy the data/ folder of the assignments next to your notebooks" in done.stderr
    assert "release" not in done.stderr
    done = subprocess.run(["kinegrade", "check", "nothere.ipynb"], cwd=repo, env=env, capture_output=True, text=True)
    assert done.returncode == 2 and "nothere.ipynb: no such file" in done.stderr


def test_the_released_workflow_runs_from_a_fresh_student_repository(template, tmp_path):
    """check.yml's steps in order, as the runner does them: checkout (a fresh clone of the student's repository),
    setup-python (a fresh Python on PATH: a new virtual environment), then each `run` in bash with the workflow's
    env and GITHUB_STEP_SUMMARY; every step succeeds on the first push, and the summary has every notebook."""
    workflow = yaml.safe_load((template / ".github" / "workflows" / "check.yml").read_text())
    (job,) = workflow["jobs"].values()
    workspace = tmp_path / "workspace"
    runner = tmp_path / "runner"
    summary = tmp_path / "summary.md"
    env = _env(tmp_path, GITHUB_STEP_SUMMARY=str(summary), GITHUB_WORKSPACE=str(workspace), CI="true",
               **{k: str(v) for k, v in workflow.get("env", {}).items()})
    for step in job["steps"]:
        uses = step.get("uses", "")
        if uses.startswith("actions/checkout@"):
            subprocess.run(["git", "clone", "-q", str(template), str(workspace)], check=True, capture_output=True)
        elif uses.startswith("actions/setup-python@"):
            subprocess.run([env["PATH"].split(":")[0] + "/python", "-m", "venv", str(runner)], check=True)
            env["PATH"] = f"{runner / 'bin'}:{env['PATH']}"
        elif "run" in step:
            done = _run(step["run"], workspace, {**env, **{k: str(v) for k, v in step.get("env", {}).items()}})
            assert done.returncode == 0, f"step {step.get('name')!r} failed: {done.stdout}{done.stderr}"
        else:
            pytest.fail(f"a step this emulation does not know: {step}")
    text = summary.read_text(encoding="utf-8")
    assert all(f"| {name} |" in text for name in NOTEBOOKS), text
    assert "points on the public cases" in text
