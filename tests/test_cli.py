"""Exit statuses and messages of the command line."""
from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys

import pytest
from helpers import FULL_MARKS, MAX_TOTAL, run_in_process

from grader.cli import main
from grader.rubric import DEFAULT_RUBRICS

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10
    import tomli as tomllib


def test_no_command_prints_help_and_exits_2(capsys):
    assert main([]) == 2
    assert "grade" in capsys.readouterr().err


@pytest.mark.parametrize("argv,pattern", [
    (["grade", "/no/such/folder"], "does not exist"),
    (["grade", "examples/submissions", "--jobs", "0"], "--jobs: must be at least 1"),
    (["check", "README.md"], "is not a course notebook"),
])
def test_usage_errors_exit_2_with_what_to_type(argv, pattern, capsys, layout, monkeypatch):
    monkeypatch.chdir(layout.root)
    assert main(argv) == 2
    assert pattern in capsys.readouterr().err


def test_empty_submissions_folder_is_a_usage_error(tmp_path, capsys):
    assert main(["grade", str(tmp_path)]) == 2
    assert "no submissions found" in capsys.readouterr().err


def test_a_broken_rubric_given_on_the_command_line_is_a_usage_error(tmp_path, layout, capsys, sandbox_option):
    rubrics = tmp_path / "rubrics"
    shutil.copytree(layout.root / "grader" / "rubrics", rubrics)
    (rubrics / "02_quaternions.toml").write_text("notebook = [")
    code = main(["grade", str(layout.examples / "ada_complete" / "02_quaternions.ipynb"),
                 "--out", str(tmp_path / "out"), "--rubrics", str(rubrics), *sandbox_option])
    assert code == 2  # checked before any work: nothing was graded
    assert "02_quaternions.toml is not valid TOML" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_check_reports_public_cases_per_function(layout, capsys):
    assert main(["check", str(layout.assignment("02_quaternions"))]) == 0
    out = capsys.readouterr().out  # as released: one line, not one per function
    assert "blank: every graded function still raises NotImplementedError" in out and "FAIL" not in out
    assert main(["check", str(layout.examples / "carla_buggy" / "02_quaternions.ipynb")]) == 0
    out = capsys.readouterr().out
    assert "FAIL quat_mul                 0/4 public cases" in out
    assert main(["check", str(layout.examples / "ada_complete" / "02_quaternions.ipynb")]) == 0
    out = capsys.readouterr().out
    assert "FAIL" not in out and "ok   quat_slerp               7/7 public cases" in out


def test_module_entry_point(layout):
    done = subprocess.run([sys.executable, "-m", "grader", "--version"], capture_output=True, text=True,
                          cwd=layout.root)
    assert done.returncode == 0 and done.stdout.startswith("kinegrade ")


@pytest.mark.slow
def test_check_works_in_a_students_copy_without_solutions(tmp_path, layout, capsys):
    repo = tmp_path / "student-repo"  # what a GitHub Classroom repository holds: notebooks and data/
    shutil.copytree(layout.data, repo / "data")
    for path in (layout.examples / "ada_complete").glob("*.ipynb"):
        shutil.copyfile(path, repo / path.name)
    shutil.copyfile(layout.examples / "carla_buggy" / "02_quaternions.ipynb", repo / "02_quaternions.ipynb")
    kit = tmp_path / "installed-kit"  # no solutions/, no assignments/
    kit.mkdir()
    summary = tmp_path / "summary.md"
    notebooks = sorted(str(p) for p in repo.glob("*.ipynb"))
    assert main(["--root", str(kit), "check", *notebooks, "--summary", str(summary)]) == 0
    out = capsys.readouterr().out
    assert "FAIL quat_mul" in out and "ok   forward_kinematics" in out
    text = summary.read_text()
    assert "| 02_quaternions | `quat_mul` | 0/4 ❌ | 0.00 / 10.00 |" in text
    assert f"{FULL_MARKS - 18:.2f} / {MAX_TOTAL:.2f} points" in text  # ada's full marks (bonus too) but carla's 02
    assert "| 03_forward_kinematics | `forward_kinematics` | 3/3 ✅ | 36.00 / 36.00 |" in text
    assert "points on the public cases" in text


def test_progress_prints_lines_on_a_terminal_without_a_size(monkeypatch, capsys):
    import os

    from grader import cli

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)

    def no_size(fd: int) -> os.terminal_size:
        raise OSError("no size")

    monkeypatch.setattr(os, "get_terminal_size", no_size)
    progress, bar = cli._progress(0.0, 2)
    assert bar is None
    progress("ada", 1, 2)
    assert "[1/2] ada graded" in capsys.readouterr().err


@pytest.mark.slow
def test_check_strict_exits_1_while_a_public_case_fails(layout, capsys):
    buggy = str(layout.examples / "carla_buggy" / "02_quaternions.ipynb")
    assert main(["check", buggy]) == 0  # the default: the notebooks were checked
    assert main(["check", buggy, "--strict"]) == 1
    assert main(["check", str(layout.examples / "ada_complete" / "02_quaternions.ipynb"), "--strict"]) == 0
    out = capsys.readouterr().out
    assert "i j = k (public): the result is off by up to 2" in out and "expected: [0. 0. 0. 1.]" in out


@pytest.mark.parametrize("timeout", [None, "7"])
def test_a_cells_time_limit_is_its_rubrics_unless_timeout_gives_one(tmp_path, layout, timeout):
    """The limit the runner gets for eve's notebook with the endless loop: her rubric's ``cell_timeout`` (read here
    from the TOML file), or --timeout's. (tests/test_cpu_limits.py shows that a kernel's run stops a cell at the
    limit it gets; the tests that grade the examples in kernels do with a shorter --timeout.)"""
    limits = []

    def runner(nb, rubric, *args):
        limits.append(rubric.cell_timeout)  # the loop itself stopped after 1 s: its limit's value decides nothing here
        return run_in_process(nb, dataclasses.replace(rubric, cell_timeout=1), *args)

    notebook = layout.examples / "eve_loops" / "01_rotations.ipynb"
    argv = ["grade", str(notebook), "--out", str(tmp_path / "out"), "--sandbox", "none"]
    assert main([*argv, *(["--timeout", timeout] if timeout else [])], runner=runner) == 0
    rubric = tomllib.loads((DEFAULT_RUBRICS / "01_rotations.toml").read_text())
    assert limits == [float(timeout) if timeout else rubric["cell_timeout"]]
