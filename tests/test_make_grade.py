"""`make grade` chooses the sandbox as `kinegrade grade` does (KINEGRADE_SANDBOX, or SANDBOX=...) and, without a
usable bubblewrap, refuses before the big install with the very message `grade` gives."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def _bin_without_bwrap(tmp_path: Path) -> Path:
    """A PATH folder with make and a real Python (not a shim script), but no bwrap."""
    folder = tmp_path / "bin"
    folder.mkdir()
    for tool in ("make", "sh"):
        (folder / tool).symlink_to(shutil.which(tool))
    (folder / "python3").symlink_to(Path(getattr(sys, "_base_executable", sys.executable)).resolve())
    assert shutil.which("bwrap", path=str(folder)) is None
    return folder


def _make(args: list[str], path: Path, **env: str) -> subprocess.CompletedProcess:
    base = {"PATH": str(path), "HOME": os.environ.get("HOME", "/tmp"), "LANG": "C.UTF-8"}
    return subprocess.run(["make", "--no-print-directory", *args], cwd=ROOT, env={**base, **env},
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("how", ["environment", "variable"])
def test_make_grade_passes_the_sandbox_chosen_by_kinegrade_sandbox_or_the_variable(how):
    args = ["-n", "grade", "SANDBOX=none"] if how == "variable" else ["-n", "grade"]
    env = {"KINEGRADE_SANDBOX": "none"} if how == "environment" else {}
    done = _make(args, Path(shutil.which("make")).parent, **env)
    grade = [line for line in done.stdout.splitlines() if " -m grader grade " in line]
    assert done.returncode == 0 and len(grade) == 1, done.stdout + done.stderr
    assert grade[0].endswith("--sandbox none")


def test_make_grade_defaults_to_auto():
    done = _make(["-n", "grade"], Path(shutil.which("make")).parent)
    assert [line for line in done.stdout.splitlines() if line.endswith("--sandbox auto")], done.stdout


def test_make_grade_without_bubblewrap_refuses_before_installing_with_grades_message(tmp_path):
    path = _bin_without_bwrap(tmp_path)
    venv = tmp_path / "venv"  # where `make install` would build: it must not even start
    done = _make(["grade", f"VENV={venv}", f"OUT={tmp_path / 'grades'}"], path)
    assert done.returncode != 0 and not venv.exists()
    assert "pip install" not in done.stdout + done.stderr
    # the same words as `kinegrade grade` says on the same PATH
    grade = subprocess.run([sys.executable, "-m", "grader", "grade", str(ROOT / "examples" / "submissions"),
                            "--out", str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                           env={**os.environ, "PATH": str(path)}, timeout=300)
    refusal = [line for line in grade.stderr.splitlines() if "bubblewrap" in line]
    assert grade.returncode == 1 and len(refusal) == 1
    assert refusal[0] in done.stderr.splitlines()
    assert "not installed" in refusal[0] and "--sandbox none" in refusal[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_an_unknown_mode_is_refused_as_grade_refuses_it(tmp_path):
    done = _make(["grade", "SANDBOX=maybe", f"VENV={tmp_path / 'venv'}"], Path(shutil.which("make")).parent)
    assert done.returncode != 0 and not (tmp_path / "venv").exists()
    assert "kinegrade grade: KINEGRADE_SANDBOX='maybe': expected one of auto, bubblewrap, none" in done.stderr
